//! metrics.json, the one schema every command writes its metrics in, and
//! the table of them that the commands print.

use crate::{ReportError, Result};
use convoy_config::LaunchConfig;
use convoy_core::{FollowerMetrics, Gap, MetricsFile, StringStability};
use std::path::{Path, PathBuf};

/// metrics.json of a run of `cfg`, in the one schema every command writes.
pub fn metrics_file(
    cfg: &LaunchConfig,
    source: &str,
    duration_secs: f64,
    samples: u64,
    followers: Vec<FollowerMetrics>,
    gaps: Vec<Gap>,
) -> MetricsFile {
    MetricsFile {
        name: cfg.name.clone(),
        config: cfg.file.display().to_string(),
        source: source.to_owned(),
        robots: cfg.robots(),
        rate_hz: cfg.rate_hz,
        duration_secs,
        transient_secs: cfg.transient_secs,
        spacing_m: cfg.spacing_m,
        seed: cfg.seed,
        leader: cfg.leader.as_ref().map_or("external", |t| t.name()).to_owned(),
        samples,
        string_stability: StringStability::of(&followers),
        followers,
        gaps,
        figures: Vec::new(),
    }
}

/// Writes `file` as `dir/metrics.json` (pretty JSON, a newline at the end);
/// returns its path.
pub fn write_metrics_file(dir: &Path, file: &MetricsFile) -> Result<PathBuf> {
    let path = dir.join("metrics.json");
    let mut json = serde_json::to_string_pretty(file)
        .map_err(|e| ReportError::Io { path: path.clone(), source: std::io::Error::other(e) })?;
    json.push('\n');
    std::fs::write(&path, json).map_err(|source| ReportError::Io { path: path.clone(), source })?;
    Ok(path)
}

/// The per-follower metrics as a table, a line each (the header first),
/// as `convoy sim`, `convoy launch` and `convoy analyze` print it.
pub fn metrics_table(followers: &[FollowerMetrics]) -> String {
    let mut table = format!(
        "{:<5} {:<24} {:>12} {:>12} {:>12} {:>10} {:>10} {:>9} {:>11} {:>9}",
        "robot",
        "law",
        "spacing rms",
        "spacing max",
        "heading rms",
        "path rms",
        "path max",
        "radius",
        "closed form",
        "saturated"
    );
    table.push('\n');
    let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |r| format!("{r:.4}"));
    for m in followers {
        table += &format!(
            "R{:<4} {:<24} {:>10.5} m {:>10.5} m {:>8.5} rad {:>8.5} m {:>8.5} m {:>9} {:>11} {:>9}",
            m.robot,
            m.law,
            m.spacing_error_rms_m,
            m.spacing_error_max_m,
            m.heading_error_rms_rad,
            m.path_error_rms_m,
            m.path_error_max_m,
            opt(m.steady_state_radius_m),
            opt(m.closed_form_radius_m),
            m.saturated_commands
        );
        table.push('\n');
    }
    table
}
