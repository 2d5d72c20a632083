//! What `convoy bench` makes of its runs: the medians of each
//! configuration, the goals measured, and the markdown tables.

use super::measure::median;
use super::one::{Figures, Run};
use super::Impl;
use serde::Serialize;

/// The medians of one configuration's runs.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Summary {
    pub(super) imp: Impl,
    robots: usize,
    rate_hz: f64,
    runs: usize,
    latency_p50_ms: f64,
    latency_p99_ms: f64,
    latency_max_ms: f64,
    #[serde(flatten)]
    figures: Figures,
    /// Runs that failed (their reasons are in the runs).
    failed_runs: usize,
    /// Runs in which a process had to be killed after SIGINT.
    unclean_runs: usize,
}

pub(super) fn summarise(runs: &[Run]) -> Summary {
    let m = |f: fn(&Run) -> f64| median(runs.iter().map(f).collect());
    Summary {
        imp: runs[0].imp,
        robots: runs[0].robots,
        rate_hz: runs[0].rate_hz,
        runs: runs.len(),
        latency_p50_ms: m(|r| r.latency_ms.p50),
        latency_p99_ms: m(|r| r.latency_ms.p99),
        latency_max_ms: m(|r| r.latency_ms.max),
        figures: Figures::median_of(runs),
        failed_runs: runs.iter().filter(|r| r.error.is_some()).count(),
        unclean_runs: runs.iter().filter(|r| !r.killed.is_empty()).count(),
    }
}

/// A goal, measured.
#[derive(Debug, Clone, Serialize)]
pub(super) struct Goal {
    pub(super) goal: String,
    pub(super) measured: String,
    pub(super) met: Option<bool>,
}

/// Whether a configuration's convoy held: every run produced figures and
/// shut down cleanly, the
/// last follower travelled at least 90 % of the leader's distance (a convoy
/// that never moved also rests at d), and its spacing error RMS is under `rms_m`.
fn held(s: &Summary, rms_m: f64) -> bool {
    s.failed_runs == 0
        && s.unclean_runs == 0
        && s.figures.last_travelled_fraction >= 0.9
        && s.figures.last_spacing_rms_m < rms_m
}

pub(super) fn goals(summaries: &[Summary]) -> Vec<Goal> {
    let find =
        |imp: Impl, n: usize, hz: f64| summaries.iter().find(|s| s.imp == imp && s.robots == n && s.rate_hz == hz);
    let not_run = |goal: &str| Goal { goal: goal.into(), measured: "not run".into(), met: None };
    let mut out = Vec::new();
    let goal = "at N = 25, 100 Hz: p99 loop latency ≤ 1.5 ms, follower CPU ≤ 1.0 % of a core, peak RSS ≤ 12 MB";
    out.push(match find(Impl::Rust, 25, 100.0) {
        Some(s) => Goal {
            goal: goal.into(),
            measured: format!(
                "{:.3} ms, {:.2} %, {:.1} MB",
                s.latency_p99_ms, s.figures.follower_cpu_pct, s.figures.follower_rss_mb
            ),
            met: Some(
                s.latency_p99_ms <= 1.5 && s.figures.follower_cpu_pct <= 1.0 && s.figures.follower_rss_mb <= 12.0,
            ),
        },
        None => not_run(goal),
    });
    let goal = "≥ 5× less CPU per follower than the rclpy peer with identical QoS, at N = 6 and N = 25";
    let mut ratios = Vec::new();
    for n in [6, 25] {
        for hz in [50.0, 100.0] {
            if let (Some(r), Some(p)) = (find(Impl::Rust, n, hz), find(Impl::Rclpy, n, hz)) {
                ratios.push((n, hz, p.figures.follower_cpu_pct / r.figures.follower_cpu_pct));
            }
        }
    }
    out.push(if ratios.is_empty() {
        not_run(goal)
    } else {
        Goal {
            goal: goal.into(),
            measured: ratios
                .iter()
                .map(|(n, hz, x)| format!("{x:.1}× at N = {n}, {hz} Hz"))
                .collect::<Vec<_>>()
                .join("; "),
            met: Some(ratios.iter().all(|r| r.2 >= 5.0)),
        }
    });
    let goal = "DDS Security at N = 6, 100 Hz: p99 latency and follower CPU within 1.5× of unsecured";
    out.push(match (find(Impl::Rust, 6, 100.0), find(Impl::RustSecured, 6, 100.0)) {
        (Some(r), Some(s)) => {
            let (p99, cpu) =
                (s.latency_p99_ms / r.latency_p99_ms, s.figures.follower_cpu_pct / r.figures.follower_cpu_pct);
            Goal {
                goal: goal.into(),
                measured: format!("p99 {p99:.2}×, CPU {cpu:.2}×"),
                met: Some(s.failed_runs == 0 && p99 <= 1.5 && cpu <= 1.5),
            }
        }
        _ => not_run(goal),
    });
    for n in [50, 100] {
        let goal = format!(
            "N = {n}, 100 Hz: every run held (every follower answering, the last one travelled ≥ 90 % of the leader's distance, spacing RMS < 1 cm, a clean shutdown)"
        );
        out.push(match find(Impl::Rust, n, 100.0) {
            Some(s) => Goal {
                goal,
                measured: format!(
                    "{} of {} runs failed, {} unclean; travelled {:.0} % of the leader's {:.0} m; {:.2} mm",
                    s.failed_runs,
                    s.runs,
                    s.unclean_runs,
                    s.figures.last_travelled_fraction * 100.0,
                    s.figures.leader_travelled_m,
                    s.figures.last_spacing_rms_m * 1000.0
                ),
                met: Some(held(s, 0.01)),
            },
            None => Goal { goal, measured: "not run".into(), met: None },
        });
    }
    out
}

pub(super) fn machine() -> String {
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cores} cores, {model}")
}

pub(super) fn table(summaries: &[Summary]) -> String {
    let mut t = String::from(
        "| N | rate | follower | latency p50 / p99 / max (ms) | follower CPU (% core) | plant CPU | follower peak RSS (MB) | plant RSS | follower threads, switches per cycle, CPU outside the main thread | start-up (s) | last spacing RMS (mm) | travelled: leader (m), last follower |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for s in summaries {
        t.push_str(&format!(
            "| {} | {} Hz | {}{} | {:.3} / {:.3} / {:.3} | {:.2} (max {:.2}) | {:.1} | {:.1} | {:.1} | {:.0}, {:.1}, {:.0} % | {:.2} | {:.3} | {:.0}, {:.0} % |\n",
            s.robots, s.rate_hz, s.imp.name(), if s.failed_runs + s.unclean_runs > 0 { format!(" ({} of {} runs failed, {} unclean)", s.failed_runs, s.runs, s.unclean_runs) } else { String::new() }, s.latency_p50_ms, s.latency_p99_ms, s.latency_max_ms, s.figures.follower_cpu_pct, s.figures.follower_cpu_pct_max,
            s.figures.plant_cpu_pct, s.figures.follower_rss_mb, s.figures.plant_rss_mb, s.figures.follower_threads, s.figures.follower_switches_per_cycle, s.figures.follower_middleware_cpu_share * 100.0, s.figures.startup_secs, s.figures.last_spacing_rms_m * 1000.0,
            s.figures.leader_travelled_m, s.figures.last_travelled_fraction * 100.0
        ));
    }
    let cpu = |s: &Summary| s.figures.follower_cpu_pct;
    let p99 = |s: &Summary| s.latency_p99_ms;
    let startup = |s: &Summary| s.figures.startup_secs;
    let rss = |s: &Summary| s.figures.follower_rss_mb;
    t.push_str(&ratio_table(
        summaries,
        Impl::Rclpy,
        1,
        &[
            ("CPU per follower, rclpy / Rust", &cpu),
            ("p99 latency, rclpy / Rust", &p99),
            ("start-up, rclpy / Rust", &startup),
        ],
    ));
    t.push_str(&ratio_table(
        summaries,
        Impl::RustSecured,
        2,
        &[
            ("secured / unsecured: p99 latency", &p99),
            ("CPU per follower", &cpu),
            ("follower RSS", &rss),
            ("start-up", &startup),
        ],
    ));
    t
}

/// One figure of a summary.
type Figure<'a> = &'a dyn Fn(&Summary) -> f64;

/// `other`'s figures over Rust's, for each size and rate both ran, with
/// `digits` decimals; empty if there is none.
fn ratio_table(summaries: &[Summary], other: Impl, digits: usize, columns: &[(&str, Figure)]) -> String {
    let rows: Vec<String> = summaries
        .iter()
        .filter(|s| s.imp == Impl::Rust)
        .filter_map(|r| {
            let o = summaries.iter().find(|s| s.imp == other && s.robots == r.robots && s.rate_hz == r.rate_hz)?;
            let cells: Vec<String> = columns.iter().map(|(_, f)| format!("{:.digits$}×", f(o) / f(r))).collect();
            Some(format!("| {} | {} Hz | {} |\n", r.robots, r.rate_hz, cells.join(" | ")))
        })
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let names: Vec<&str> = columns.iter().map(|(n, _)| *n).collect();
    format!(
        "\n| N | rate | {} |\n| --- | --- |{}\n{}",
        names.join(" | "),
        " --- |".repeat(columns.len()),
        rows.concat()
    )
}
