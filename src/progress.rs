//! Progress on stderr for long jobs (a simulation, decoding a bag): a live
//! line on a terminal, a line per 10 % otherwise, nothing for short jobs.

use std::io::IsTerminal;

/// A job of `total` units, reported as "LABEL:  40%".
#[derive(Debug)]
pub struct Progress {
    label: &'static str,
    total: u64,
    enabled: bool,
    tty: bool,
    next_tenth: u64,
}

impl Progress {
    /// Progress of `total` units; silent unless `enabled`.
    pub fn new(label: &'static str, total: u64, enabled: bool) -> Self {
        Self { label, total: total.max(1), enabled, tty: std::io::stderr().is_terminal(), next_tenth: 1 }
    }

    /// `done` units are done.
    pub fn tick(&mut self, done: u64) {
        if !self.enabled {
            return;
        }
        let tenth = done * 10 / self.total;
        if tenth >= self.next_tenth {
            self.next_tenth = tenth + 1;
            if self.tty {
                eprint!("\r{}: {:>3}%", self.label, tenth * 10);
            } else {
                eprintln!("{}: {:>3}%", self.label, tenth * 10);
            }
        }
    }

    /// The job is over: end the live line.
    pub fn done(&self) {
        if self.enabled && self.tty {
            eprintln!("\r{}: 100%", self.label);
        }
    }
}
