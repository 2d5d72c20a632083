//! The launcher's terminal: child log lines prefixed with their node name,
//! as `ros2 launch` does, and one live status line.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;

/// Serialises output so a status line and log lines never interleave.
#[derive(Debug)]
pub struct Console {
    state: Mutex<Option<String>>,
    tty: bool,
}

impl Console {
    /// A console on this process's stdout and stderr.
    pub fn new() -> Self {
        Self { state: Mutex::new(None), tty: std::io::stderr().is_terminal() }
    }

    /// Whether the status line redraws in place.
    pub fn is_tty(&self) -> bool {
        self.tty
    }

    /// One log line of node `name`, to stdout or stderr as the node wrote it.
    pub fn line(&self, name: &str, text: &str, to_stderr: bool) {
        let status = self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut err = std::io::stderr().lock();
        if self.tty && status.is_some() {
            let _ = write!(err, "\r\x1b[2K");
        }
        if to_stderr {
            let _ = writeln!(err, "[{name}] {text}");
        } else {
            let _ = writeln!(std::io::stdout().lock(), "[{name}] {text}");
        }
        if let (true, Some(s)) = (self.tty, status.as_ref()) {
            let _ = write!(err, "{s}");
        }
        let _ = err.flush();
    }

    /// Replaces the live status line (on a terminal), or prints it as a line.
    pub fn status(&self, text: String) {
        let mut status = self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if self.tty {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K{text}");
            let _ = err.flush();
            *status = Some(text);
        } else {
            let _ = writeln!(std::io::stdout().lock(), "[launch] {text}");
        }
    }

    /// Ends the live status line before the final output.
    pub fn finish(&self) {
        let mut status = self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if self.tty && status.take().is_some() {
            let _ = writeln!(std::io::stderr().lock());
        }
    }
}
