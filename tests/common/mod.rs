//! The one small harness of the process-level tests: run the built `convoy`
//! binary in a temporary directory and look at what it wrote.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A launch file shipped in `launch_configs/`.
pub fn launch_config(name: &str) -> PathBuf {
    root().join("launch_configs").join(name)
}

/// Every shipped launch file, sorted.
pub fn launch_configs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("launch_configs"))
        .expect("launch_configs")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("yaml"))
        .collect();
    v.sort();
    v
}

/// Runs `convoy ARGS` in `dir` and returns its output.
pub fn convoy(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy")).args(args).current_dir(dir).output().expect("convoy runs")
}

/// Text of a process's stderr.
pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Text of a process's stdout.
pub fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}
