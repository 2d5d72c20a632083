//! The report of a sweep (`convoy sweep`): for each swept key, the
//! convoy-wide metrics against its values, one line per setting of the other
//! swept keys, as PNG and SVG, and an `index.html` with the figures and the
//! table of every point.

use crate::figures::{color, span, tick_label, Drawn, OrString, FONT};
use crate::{ReportError, Result};
use convoy_core::MetricsFile;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A swept key and its values, as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The dotted launch-file key.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<String>,
}

/// One point of the grid and its run's metrics.
#[derive(Debug, Clone)]
pub struct SweepPoint {
    /// The index of each axis's value.
    pub indices: Vec<usize>,
    /// The run's metrics.json.
    pub metrics: MetricsFile,
}

/// The convoy-wide columns of sweep.csv, in the order [`summary`] gives.
pub const SUMMARY_COLUMNS: [&str; 15] = [
    "spacing_error_rms_m_max",
    "spacing_error_rms_m_last",
    "spacing_error_max_m",
    "path_error_rms_m_max",
    "worst_l2_ratio",
    "worst_linf_ratio",
    "head_to_tail_l2",
    "strictly_stable",
    "saturated_commands",
    "tail_peak_speed_mps",
    "peak_speed_mps_max",
    "min_gap_m",
    "speed_gain_max",
    "spacing_gain_max",
    "tail_speed_gain",
];

/// The convoy-wide metrics of a run: the largest spacing RMS over the
/// followers, the last follower's, the largest spacing error, the largest path
/// RMS, the worst string-stability ratios, head to tail, strict stability
/// (1 or 0), the saturated commands of all followers, the last follower's
/// peak speed, the largest peak speed of any follower, and the closest any
/// follower came to its predecessor, and under a sine of speed the largest
/// gain |Γ| of speed and of spacing error from one follower to the next, and
/// the last follower's speed amplitude over the leader's (the product of
/// every follower's speed gain).
pub fn summary(m: &MetricsFile) -> [Option<f64>; 15] {
    let f = &m.followers;
    let max = |g: fn(&convoy_core::FollowerMetrics) -> f64| f.iter().map(g).reduce(f64::max);
    let ss = &m.string_stability;
    [
        max(|x| x.spacing_error_rms_m),
        f.last().map(|x| x.spacing_error_rms_m),
        max(|x| x.spacing_error_max_m),
        max(|x| x.path_error_rms_m),
        ss.worst_l2_ratio(),
        ss.linf_ratios.iter().flatten().copied().reduce(f64::max),
        ss.head_to_tail_l2,
        Some(if ss.strictly_stable { 1.0 } else { 0.0 }),
        Some(f.iter().map(|x| x.saturated_commands as f64).sum()),
        f.last().map(|x| x.peak_speed_mps),
        max(|x| x.peak_speed_mps),
        f.iter().map(|x| x.min_gap_m).reduce(f64::min),
        f.iter().filter_map(|x| x.speed_gain).reduce(f64::max),
        f.iter().filter_map(|x| x.spacing_gain).reduce(f64::max),
        f.iter().map(|x| x.speed_gain).product::<Option<f64>>().filter(|_| !f.is_empty()),
    ]
}

/// The metrics the figures plot: (column in [`summary`], axis label).
const PLOTTED: [(usize, &str); 2] = [(0, "largest spacing-error RMS (m)"), (4, "worst L2 string-stability ratio")];

/// Under a sine of speed the right-hand chart is the frequency response:
/// the largest gain of speed from one follower to the next.
const GAIN: (usize, &str) = (12, "largest speed gain |Γ(jω)|, follower over predecessor");

/// Whether the points were driven by a sine of speed (they carry gains).
fn excited(points: &[SweepPoint]) -> bool {
    points.iter().any(|p| summary(&p.metrics)[GAIN.0].is_some())
}

/// Writes one figure per swept key with several values, and index.html;
/// returns the files written.
pub fn write_sweep_report(title: &str, axes: &[Axis], points: &[SweepPoint], out: &Path) -> Result<Vec<PathBuf>> {
    crate::figures::register_font();
    let mut written = Vec::new();
    let mut stems = Vec::new();
    for (a, axis) in axes.iter().enumerate() {
        if axis.values.len() < 2 {
            continue;
        }
        let stem = format!("sweep_{}", axis.key.replace('.', "_"));
        let fail = |reason: String| ReportError::Draw { figure: stem.clone(), reason };
        let svg = out.join(format!("{stem}.svg"));
        {
            let root = SVGBackend::new(&svg, (1500, 560)).into_drawing_area();
            root.fill(&WHITE).s().map_err(fail)?;
            figure(&root, axes, points, a).map_err(fail)?;
            root.present().s().map_err(fail)?;
        }
        let png = out.join(format!("{stem}.png"));
        {
            let root = BitMapBackend::new(&png, (1500, 560)).into_drawing_area();
            root.fill(&WHITE).s().map_err(fail)?;
            figure(&root, axes, points, a).map_err(fail)?;
            root.present().s().map_err(fail)?;
        }
        written.push(svg);
        written.push(png);
        stems.push((stem, axis.key.clone()));
    }
    let page = out.join("index.html");
    std::fs::write(&page, html(title, axes, points, &stems))
        .map_err(|source| ReportError::Io { path: page.clone(), source })?;
    written.push(page);
    Ok(written)
}

fn figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, axes: &[Axis], points: &[SweepPoint], a: usize) -> Drawn {
    let (w, _) = root.dim_in_pixel();
    let (left, right) = root.split_horizontally(w / 2);
    chart(&left, axes, points, a, PLOTTED[0])?;
    chart(&right, axes, points, a, if excited(points) { GAIN } else { PLOTTED[1] })
}

/// For each setting of the axes other than `a`, the largest speed gain over
/// `a`'s values: sup_ω |Γ| where `a` sweeps the sine's period.
fn sup_gains(axes: &[Axis], points: &[SweepPoint], a: usize) -> Vec<(String, Option<f64>)> {
    let mut out: Vec<(Vec<usize>, String, Option<f64>)> = Vec::new();
    for p in points {
        let others = other_indices(p, a);
        let gain = summary(&p.metrics)[GAIN.0];
        match out.iter_mut().find(|(o, _, _)| *o == others) {
            Some((_, _, g)) => {
                *g = match (*g, gain) {
                    (Some(x), Some(y)) => Some(x.max(y)),
                    (x, y) => x.or(y),
                }
            }
            None => {
                let name: Vec<String> = axes
                    .iter()
                    .zip(&p.indices)
                    .enumerate()
                    .filter(|(k, (axis, _))| *k != a && axis.values.len() > 1)
                    .map(|(_, (axis, v))| format!("{} = {}", axis.key, axis.values[*v]))
                    .collect();
                out.push((others, if name.is_empty() { "every point".into() } else { name.join(", ") }, gain));
            }
        }
    }
    out.into_iter().map(|(_, n, g)| (n, g)).collect()
}

/// x positions of an axis's values: the numbers themselves, or 0, 1, 2, …
/// when any value is not a number.
fn positions(axis: &Axis) -> (Vec<f64>, bool) {
    let nums: Option<Vec<f64>> = axis.values.iter().map(|v| v.parse::<f64>().ok()).collect();
    match nums {
        // A sine's periods are drawn as a Bode plot is: frequency, on a log scale.
        Some(n) if is_period(axis) && n.iter().all(|t| *t > 0.0) => (n.iter().map(|t| -t.log10()).collect(), true),
        Some(n) => (n, true),
        None => ((0..axis.values.len()).map(|k| k as f64).collect(), false),
    }
}

/// A point's value indices on every axis but `a`: the setting it shares
/// with the other points on its line.
fn other_indices(p: &SweepPoint, a: usize) -> Vec<usize> {
    p.indices.iter().enumerate().filter(|(k, _)| *k != a).map(|(_, v)| *v).collect()
}

/// Whether `axis` sweeps a sine speed profile's period.
fn is_period(axis: &Axis) -> bool {
    axis.key.ends_with("speed_profile.period_secs")
}

/// One line of a sweep chart: the other axes' value indices and its points.
type Line = (Vec<usize>, Vec<(f64, f64)>);

fn chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    axes: &[Axis],
    points: &[SweepPoint],
    a: usize,
    (column, label): (usize, &str),
) -> Drawn {
    let (xs, numeric) = positions(&axes[a]);
    // One line per setting of the other axes.
    let mut lines: Vec<Line> = Vec::new();
    for p in points {
        let others = other_indices(p, a);
        let Some(y) = summary(&p.metrics)[column].filter(|y| y.is_finite()) else { continue };
        let x = xs[p.indices[a]];
        match lines.iter_mut().find(|(o, _)| *o == others) {
            Some((_, pts)) => pts.push((x, y)),
            None => lines.push((others, vec![(x, y)])),
        }
    }
    for (_, pts) in &mut lines {
        pts.sort_by(|p, q| p.0.total_cmp(&q.0));
    }
    let x_range = span(xs.iter().copied(), 0.05);
    let y_range = span(lines.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)).chain([0.0]), 0.08);
    let mut chart = crate::figures::xy_chart(root, label, 20, 80, x_range, y_range)?;
    let tick = (y_range.1 - y_range.0) / 10.0;
    let y_fmt = move |v: &f64| tick_label(*v, tick);
    let values = axes[a].values.clone();
    let period = is_period(&axes[a]);
    let x_fmt = move |v: &f64| {
        if numeric && period {
            // log10 of the frequency, labelled in Hz.
            let t = format!("{:.3}", 10f64.powf(*v));
            t.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else if numeric {
            // Shortest of up to four decimals: 0.15, not 0.15000000000000002.
            let t = format!("{v:.4}");
            t.trim_end_matches('0').trim_end_matches('.').to_owned()
        } else {
            values.get(v.round() as usize).filter(|_| (v - v.round()).abs() < 1e-6).cloned().unwrap_or_default()
        }
    };
    let x_desc = if period {
        format!("frequency of the leader's speed sine, Hz (log scale; {})", axes[a].key)
    } else {
        axes[a].key.clone()
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x_desc.as_str()).y_label_formatter(&y_fmt).x_label_formatter(&x_fmt).label_style((FONT, 14));
    if !numeric {
        mesh.x_labels(axes[a].values.len());
    }
    mesh.draw().s()?;
    for (n, (others, pts)) in lines.iter().enumerate() {
        // Keys with one value are the same on every line: only the others name it.
        let name: Vec<String> = axes
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != a)
            .zip(others)
            .filter(|((_, ax), _)| ax.values.len() > 1)
            .map(|((_, ax), v)| format!("{}={}", ax.key.rsplit('.').next().unwrap_or(&ax.key), ax.values[*v]))
            .collect();
        let name = if name.is_empty() { "run".to_owned() } else { name.join(" ") };
        chart
            .draw_series(LineSeries::new(pts.clone(), color(n).stroke_width(1)))
            .s()?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color(n).stroke_width(3)));
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 3, color(n).filled()))).s()?;
    }
    // The metrics mostly grow with the swept value: the upper left is emptiest;
    // gains fall from 1 with frequency, leaving the lower left.
    let corner = if column == GAIN.0 { SeriesLabelPosition::LowerLeft } else { SeriesLabelPosition::UpperLeft };
    crate::figures::legend_at(&mut chart, corner)
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn html(title: &str, axes: &[Axis], points: &[SweepPoint], stems: &[(String, String)]) -> String {
    let mut h = String::new();
    let t = escape(title);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>convoy sweep: {t}</title>\n\
         <style>body{{font-family:sans-serif;margin:2em;max-width:1600px}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #999;padding:3px 6px;text-align:right}}th{{background:#eee}}\
         img{{max-width:100%;border:1px solid #ccc}}</style>\n</head>\n<body>\n<h1>convoy sweep: {t}</h1>\n\
         <p>{} offline runs. Each figure shows, for one swept key, the largest spacing-error RMS over the \
         followers and the worst L2 string-stability ratio ‖e_i‖₂/‖e_(i−1)‖₂ against the key's values, one line \
         per setting of the other swept keys. sweep.csv holds every metric of every point.</p>\n",
        points.len()
    );
    for (stem, key) in stems {
        let _ = writeln!(
            h,
            "<figure id=\"{stem}\">\n<h2>{k}</h2>\n<a href=\"{stem}.svg\"><img src=\"{stem}.png\" alt=\"{k}\"></a>\n</figure>",
            k = escape(key)
        );
    }
    if let Some(a) = axes.iter().position(|x| is_period(x) && x.values.len() > 1) {
        if excited(points) {
            h.push_str(
                "<h2>Frequency response</h2>\n<p>sup over the swept periods of the largest speed gain \
                 |Γ(jω)| from one follower to the next; at most 1 is string stable at every frequency swept.</p>\n\
                 <table id=\"sup-gain\">\n<tr><th>setting</th><th>sup |Γ|</th><th>string stable</th></tr>\n",
            );
            for (name, g) in sup_gains(axes, points, a) {
                let (gain, stable) = match g {
                    Some(g) => (format!("{g:.4}"), if g <= 1.0 { "yes" } else { "no" }),
                    None => ("-".into(), "-"),
                };
                let _ = writeln!(h, "<tr><td>{}</td><td>{gain}</td><td>{stable}</td></tr>", escape(&name));
            }
            h.push_str("</table>\n");
        }
    }
    h.push_str("<h2>Every point</h2>\n<table id=\"points\">\n<tr>");
    for a in axes {
        let _ = write!(h, "<th>{}</th>", escape(&a.key));
    }
    for c in SUMMARY_COLUMNS {
        let _ = write!(h, "<th>{c}</th>");
    }
    h.push_str("</tr>\n");
    for p in points {
        h.push_str("<tr>");
        for (a, k) in axes.iter().zip(&p.indices) {
            let _ = write!(h, "<td>{}</td>", escape(&a.values[*k]));
        }
        for v in summary(&p.metrics) {
            let _ = write!(h, "<td>{}</td>", v.map_or_else(|| "-".to_owned(), |v| format!("{v:.5}")));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n</body>\n</html>\n");
    h
}
