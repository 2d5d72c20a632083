//! Reports of convoy runs, in the spirit of the paper's section VI: from a
//! [`Run`] (every robot's poses over time, however they were obtained: a bag,
//! a trajectory.csv or the simulator) and its metrics (the one metrics.json
//! schema, [`MetricsFile`]), [`write_report`] writes
//!
//! - `metrics.json`: the metrics, string stability, the gaps in the data and
//!   the figure list;
//! - figures as PNG and SVG: the paths with an enlarged region (Figs 5-16),
//!   orientation against time (Fig. 10), spacing error against time, the
//!   spacing-error norms against follower index (string stability), and,
//!   when the sensor is noisy, the noise and the path under it (Figs 17-19);
//! - `index.html`, one self-contained page with the table and every figure.
//!
//! ```
//! use convoy_core::{MetricsFile, Pose};
//! use convoy_report::{Run, write_report};
//!
//! let t: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
//! let leader: Vec<Pose> = t.iter().map(|&t| Pose::new(t, 0.0, 0.0)).collect();
//! let follower: Vec<Pose> = t.iter().map(|&t| Pose::new(t - 0.5, 0.0, 0.0)).collect();
//! let run = Run::new("line", "doc example", 0.5, vec!["velocity pursuit".into()], t, vec![leader, follower]);
//! let dir = tempfile::tempdir()?;
//! let files = write_report(&run, MetricsFile::default(), dir.path())?;
//! assert!(files.iter().any(|f| f.ends_with("paths.png")));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod figures;
mod html;
mod metrics_file;
pub mod sweep;
pub mod trajectory_csv;

pub use metrics_file::{metrics_file, metrics_table, write_metrics_file};

use std::path::{Path, PathBuf};

use convoy_core::{MetricsFile, Pose};

/// What can go wrong writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("drawing {figure}: {reason}")]
    Draw {
        /// The figure's file name.
        figure: String,
        /// What plotters said.
        reason: String,
    },
    /// The run holds nothing to analyse.
    #[error("the run holds no samples (robots: {robots})")]
    Empty {
        /// Robots in the run.
        robots: usize,
    },
}

/// The report crate's result.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

pub use convoy_core::Gap;

/// A convoy run as a report sees it.
#[derive(Debug, Clone)]
pub struct Run {
    /// The run's name (the launch file's `name`).
    pub name: String,
    /// Where the data came from.
    pub source: String,
    /// d, metres.
    pub spacing_m: f64,
    /// Each follower's law, R₁ first.
    pub laws: Vec<String>,
    /// Sample times, seconds from the start.
    pub t_secs: Vec<f64>,
    /// `poses[robot][k]`: robot's pose at `t_secs[k]` (heading unwrapped).
    pub poses: Vec<Vec<Pose>>,
    /// `speeds_mps[robot][k]`: its speed then, m/s; may be empty where no
    /// follower keeps a time headway.
    pub speeds_mps: Vec<Vec<f64>>,
    /// Each follower's time headway h, seconds, R₁ first; empty: all at
    /// constant distance.
    pub headways_secs: Vec<f64>,
    /// Per follower (R₁ first), the line-of-sight noise n(t) in radians, as
    /// `(t_secs, n)`; empty when the sensor is noise-free.
    pub noise: Vec<Vec<(f64, f64)>>,
    /// Gaps in the data.
    pub gaps: Vec<Gap>,
}

impl Run {
    /// A run without noise or gaps.
    pub fn new(
        name: &str,
        source: &str,
        spacing_m: f64,
        laws: Vec<String>,
        t_secs: Vec<f64>,
        poses: Vec<Vec<Pose>>,
    ) -> Self {
        Run {
            name: name.to_owned(),
            source: source.to_owned(),
            spacing_m,
            laws,
            t_secs,
            poses,
            speeds_mps: Vec::new(),
            headways_secs: Vec::new(),
            noise: Vec::new(),
            gaps: Vec::new(),
        }
    }

    /// Number of robots.
    pub fn robots(&self) -> usize {
        self.poses.len()
    }

    /// Follower `i`'s (1-based) spacing error r_i(t) − (d + h_i·v_i(t)), per
    /// sample: r_i(t) − d at constant distance.
    pub fn spacing_error_m(&self, i: usize) -> Vec<f64> {
        let h = self.headways_secs.get(i - 1).copied().unwrap_or(0.0);
        let speeds = self.speeds_mps.get(i).map(Vec::as_slice).unwrap_or_default();
        self.poses[i]
            .iter()
            .zip(&self.poses[i - 1])
            .enumerate()
            .map(|(k, (f, l))| {
                convoy_core::spacing_error_m(f.distance_to(l), self.spacing_m, h, speeds.get(k).copied().unwrap_or(0.0))
            })
            .collect()
    }

    /// Whether any follower's sensor is noisy.
    pub fn has_noise(&self) -> bool {
        self.noise.iter().any(|n| n.iter().any(|(_, v)| *v != 0.0))
    }
}

/// Writes metrics.json (`file`, with the figure list filled in), the figures
/// (PNG and SVG) and index.html into `out`; returns every file written.
pub fn write_report(run: &Run, mut file: MetricsFile, out: &Path) -> Result<Vec<PathBuf>> {
    if run.t_secs.is_empty() || run.robots() == 0 {
        return Err(ReportError::Empty { robots: run.robots() });
    }
    std::fs::create_dir_all(out).map_err(|source| ReportError::Io { path: out.to_owned(), source })?;
    let figures = figures::draw_all(run, &file, out)?;
    let mut written: Vec<PathBuf> = Vec::new();
    file.figures = figures.iter().map(|f| f.stem.clone()).collect();
    for f in &figures {
        written.push(out.join(format!("{}.png", f.stem)));
        written.push(out.join(format!("{}.svg", f.stem)));
    }
    written.push(write_metrics_file(out, &file)?);
    let page = out.join("index.html");
    std::fs::write(&page, html::page(run, &file, &figures))
        .map_err(|source| ReportError::Io { path: page.clone(), source })?;
    written.push(page);
    Ok(written)
}
