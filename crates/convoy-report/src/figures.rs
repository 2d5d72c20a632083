//! The figures, each drawn once for SVG and once for PNG from the same code.

use std::path::Path;
use std::sync::Once;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{ReportError, Result, Run};
use convoy_core::MetricsFile;

/// A figure written as `stem.png` and `stem.svg`.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    pub stem: String,
    pub title: String,
    pub caption: String,
}

/// Longest series drawn; longer ones are thinned evenly (the PNG cannot show more).
/// Series are drawn one pixel wide: plotters' bitmap backend overshoots steep
/// segments of wider lines.
const MAX_POINTS: usize = 2_000;
pub(crate) const FONT: &str = "sans-serif";

static FONT_ONCE: Once = Once::new();

/// The bitmap backend draws text with this embedded font (DejaVu Sans; see
/// assets/DejaVuSans.LICENSE), so figures look the same on every machine.
pub(crate) fn register_font() {
    FONT_ONCE.call_once(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, bytes);
    });
}

pub(crate) type Drawn = std::result::Result<(), String>;

pub(crate) trait OrString<T> {
    fn s(self) -> std::result::Result<T, String>;
}

impl<T, E: std::fmt::Display> OrString<T> for std::result::Result<T, E> {
    fn s(self) -> std::result::Result<T, String> {
        self.map_err(|e| e.to_string())
    }
}

/// Draws `$draw` (a closure over a drawing area) into `$stem.svg` and `$stem.png`.
macro_rules! render {
    ($out:expr, $stem:expr, $size:expr, $draw:expr) => {{
        let fail = |reason: String| ReportError::Draw { figure: $stem.to_owned(), reason };
        let svg = $out.join(format!("{}.svg", $stem));
        {
            let root = SVGBackend::new(&svg, $size).into_drawing_area();
            root.fill(&WHITE).s().map_err(fail)?;
            ($draw)(&root).map_err(fail)?;
            root.present().s().map_err(fail)?;
        }
        let png = $out.join(format!("{}.png", $stem));
        {
            let root = BitMapBackend::new(&png, $size).into_drawing_area();
            root.fill(&WHITE).s().map_err(fail)?;
            ($draw)(&root).map_err(fail)?;
            root.present().s().map_err(fail)?;
        }
    }};
}

pub(crate) fn draw_all(run: &Run, metrics: &MetricsFile, out: &Path) -> Result<Vec<Figure>> {
    register_font();
    let mut figures = Vec::new();
    render!(out, "paths", (1400, 760), |a| paths(a, run));
    figures.push(Figure {
        stem: "paths".into(),
        title: "Paths of the convoy".into(),
        caption: "Every robot's path in the plane (R0 leads); the right panel enlarges the boxed region around \
                  R0 and R1 at the end of the run (cf. the paper's Figs 5, 6, 8, 9, 11-16)."
            .into(),
    });
    render!(out, "orientation", (1200, 600), |a| orientation(a, run));
    figures.push(Figure {
        stem: "orientation".into(),
        title: "Orientation against time".into(),
        caption: "Each robot's heading θ_i(t), unwrapped (cf. Fig. 10).".into(),
    });
    render!(out, "spacing_error", (1200, 600), |a| spacing(a, run));
    figures.push(Figure {
        stem: "spacing_error".into(),
        title: "Spacing error against time".into(),
        caption: "r_i(t) − d for each follower: the distance to its leader minus the desired spacing.".into(),
    });
    if metrics.followers.len() >= 2 {
        render!(out, "string_stability", (1200, 600), |a| string_stability(a, run, metrics));
        figures.push(Figure {
            stem: "string_stability".into(),
            title: "String stability".into(),
            caption: "The L2 norm √Σ(r_i − d)² and the L∞ norm max|r_i − d| of each follower's spacing error over \
                      the metrics window, against its index i. Strict string stability asks that neither norm grows \
                      down the convoy."
                .into(),
        });
    }
    if run.has_noise() {
        render!(out, "noise", (1400, 640), |a| noise(a, run));
        figures.push(Figure {
            stem: "noise".into(),
            title: "Sensor noise and the path under it".into(),
            caption: "Left: the line-of-sight noise n(t) of each noisy follower (cf. Fig. 17). Right: the paths \
                      under that noise (cf. Figs 18-19)."
                .into(),
        });
    }
    Ok(figures)
}

fn thin<T: Copy>(points: &[T]) -> Vec<T> {
    let stride = points.len().div_ceil(MAX_POINTS).max(1);
    let mut out: Vec<T> = points.iter().step_by(stride).copied().collect();
    if let (Some(last), true) = (points.last(), !(points.len() - 1).is_multiple_of(stride)) {
        out.push(*last);
    }
    out
}

pub(crate) fn color(i: usize) -> PaletteColor<Palette99> {
    Palette99::pick(i)
}

/// A range that holds every value, padded, never empty.
pub(crate) fn span(values: impl Iterator<Item = f64>, pad_frac: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * pad_frac).max(1e-6);
    (lo - pad, hi + pad)
}

/// Widens the shorter side of a box so that one metre is as long on both axes.
fn equal_aspect((x0, x1): (f64, f64), (y0, y1): (f64, f64), px: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let want = f64::from(px.0.max(1)) / f64::from(px.1.max(1));
    let (w, h) = (x1 - x0, y1 - y0);
    if w / h < want {
        let extra = (h * want - w) / 2.0;
        ((x0 - extra, x1 + extra), (y0, y1))
    } else {
        let extra = (w / want - h) / 2.0;
        ((x0, x1), (y0 - extra, y1 + extra))
    }
}

fn plane<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run,
    robots: &[usize],
    title: &str,
    window: Option<((f64, f64), (f64, f64))>,
    mark: Option<((f64, f64), (f64, f64))>,
) -> Drawn {
    let (w, h) = area.dim_in_pixel();
    let (xr, yr) = window.unwrap_or_else(|| {
        let xs = span(robots.iter().flat_map(|&i| run.poses[i].iter().map(|p| p.x_m)), 0.05);
        let ys = span(robots.iter().flat_map(|&i| run.poses[i].iter().map(|p| p.y_m)), 0.05);
        (xs, ys)
    });
    let (xr, yr) = equal_aspect(xr, yr, (w.saturating_sub(70), h.saturating_sub(90)));
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .s()?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").label_style((FONT, 14)).draw().s()?;
    let inside = |&(x, y): &(f64, f64)| x >= xr.0 && x <= xr.1 && y >= yr.0 && y <= yr.1;
    for &i in robots {
        let pts: Vec<(f64, f64)> = thin(&run.poses[i]).iter().map(|p| (p.x_m, p.y_m)).collect();
        // Only the stretches inside the window: plotters would pin the rest to its edges.
        let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
        for p in pts {
            if inside(&p) {
                if let Some(r) = runs.last_mut() {
                    r.push(p);
                }
            } else if runs.last().is_some_and(|r| !r.is_empty()) {
                runs.push(Vec::new());
            }
        }
        for (k, stretch) in runs.into_iter().filter(|r| !r.is_empty()).enumerate() {
            let drawn = chart.draw_series(LineSeries::new(stretch, color(i).stroke_width(1))).s()?;
            if k == 0 {
                drawn
                    .label(format!("R{i}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color(i).stroke_width(3)));
            }
        }
        if let Some(last) = run.poses[i].last().filter(|p| inside(&(p.x_m, p.y_m))) {
            chart.draw_series(std::iter::once(Circle::new((last.x_m, last.y_m), 5, color(i).filled()))).s()?;
        }
    }
    if let Some(((x0, x1), (y0, y1))) = mark {
        chart.draw_series(std::iter::once(Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1)))).s()?;
    }
    legend(&mut chart)
}

/// The legend, upper right, on a translucent box.
pub(crate) fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(chart: &mut ChartContext<'a, DB, CT>) -> Drawn {
    legend_at(chart, SeriesLabelPosition::UpperRight)
}

/// The legend at `position`, on a translucent box.
pub(crate) fn legend_at<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Drawn {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .s()
}

/// The region around the final positions of the leader and its first
/// follower, padded by one spacing: where the spacing and the follower's
/// offset from its leader's path can be seen.
fn final_region(run: &Run) -> ((f64, f64), (f64, f64)) {
    let last = || run.poses.iter().take(2).filter_map(|p| p.last());
    let pad = run.spacing_m.max(1e-3);
    let xs = span(last().map(|p| p.x_m), 0.0);
    let ys = span(last().map(|p| p.y_m), 0.0);
    ((xs.0 - pad, xs.1 + pad), (ys.0 - pad, ys.1 + pad))
}

fn paths<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> Drawn {
    let (w, _) = root.dim_in_pixel();
    let (left, right) = root.split_horizontally(w * 60 / 100);
    let all: Vec<usize> = (0..run.robots()).collect();
    let region = final_region(run);
    plane(&left, run, &all, &format!("{}: paths", run.name), None, Some(region))?;
    plane(&right, run, &all, "enlarged: R0 and R1 at the end", Some(region), None)
}

/// A chart of plain x and y ranges under `caption`, with the margins and
/// label areas every figure here uses.
pub(crate) fn xy_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
    caption_size: u32,
    y_label_area: u32,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
) -> std::result::Result<ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>, String> {
    ChartBuilder::on(root)
        .caption(caption, (FONT, caption_size))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(y_label_area)
        .build_cartesian_2d(x0..x1, y0..y1)
        .s()
}

/// A labelled series: its legend, its colour index and its (t, value) points.
type Series = (String, usize, Vec<(f64, f64)>);

fn time_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    y_desc: &str,
    series: &[Series],
) -> Drawn {
    let xs = span(series.iter().flat_map(|(_, _, s)| s.iter().map(|p| p.0)), 0.0);
    let ys = span(series.iter().flat_map(|(_, _, s)| s.iter().map(|p| p.1)), 0.08);
    let mut chart = xy_chart(root, title, 22, 70, xs, ys)?;
    let tick = (ys.1 - ys.0) / 10.0;
    let y_fmt = move |v: &f64| tick_label(*v, tick);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 14))
        .draw()
        .s()?;
    for (label, c, pts) in series {
        let c = *c;
        chart
            .draw_series(LineSeries::new(thin(pts), color(c).stroke_width(1)))
            .s()?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color(c).stroke_width(3)));
    }
    legend(&mut chart)
}

/// A tick label with as many decimals as ticks `step` apart need.
pub(crate) fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 { (-step.log10().floor()).clamp(0.0, 9.0) as usize } else { 3 };
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    format!("{v:.decimals$}")
}

fn orientation<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> Drawn {
    let series: Vec<_> = (0..run.robots())
        .map(|i| {
            let pts = run.t_secs.iter().zip(&run.poses[i]).map(|(t, p)| (*t, p.theta_rad)).collect();
            (format!("θ{i}"), i, pts)
        })
        .collect();
    time_chart(root, &format!("{}: orientation", run.name), "θ (rad)", &series)
}

fn spacing<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> Drawn {
    let series: Vec<_> = (1..run.robots())
        .map(|i| {
            let pts = run.t_secs.iter().copied().zip(run.spacing_error_m(i)).collect();
            (format!("R{i}: r{i} − d"), i, pts)
        })
        .collect();
    time_chart(root, &format!("{}: spacing error", run.name), "r − d (m)", &series)
}

fn string_stability<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run, m: &MetricsFile) -> Drawn {
    let l2: Vec<(f64, f64)> = m.followers.iter().map(|f| (f.robot as f64, f.spacing_error_l2_m)).collect();
    let linf: Vec<(f64, f64)> = m.followers.iter().map(|f| (f.robot as f64, f.spacing_error_max_m)).collect();
    let xs = (0.5, m.followers.len() as f64 + 0.5);
    let ys = span(l2.iter().chain(&linf).map(|p| p.1).chain([0.0]), 0.08);
    let mut chart = xy_chart(root, &format!("{}: spacing-error norms down the convoy", run.name), 22, 80, xs, ys)?;
    let tick = (ys.1 - ys.0) / 10.0;
    let y_fmt = move |v: &f64| tick_label(*v, tick);
    let x_fmt = |v: &f64| format!("R{}", v.round());
    chart
        .configure_mesh()
        .x_desc("follower i")
        .y_desc("‖r_i − d‖ (m)")
        .x_labels(m.followers.len().min(20))
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 14))
        .draw()
        .s()?;
    for (label, c, pts) in [("L2 norm √Σe²", 0usize, l2), ("L∞ norm max|e|", 1, linf)] {
        chart
            .draw_series(LineSeries::new(pts.clone(), color(c).stroke_width(1)))
            .s()?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color(c).stroke_width(3)));
        chart.draw_series(pts.iter().map(|p| Circle::new(*p, 4, color(c).filled()))).s()?;
    }
    legend(&mut chart)
}

fn noise<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, run: &Run) -> Drawn {
    let (w, _) = root.dim_in_pixel();
    let (left, right) = root.split_horizontally(w * 55 / 100);
    let series: Vec<_> = run
        .noise
        .iter()
        .enumerate()
        .filter(|(_, n)| n.iter().any(|(_, v)| *v != 0.0))
        .map(|(k, n)| {
            (format!("n{}(t), R{}", k + 1, k + 1), k + 1, n.iter().map(|(t, v)| (*t, v.to_degrees())).collect())
        })
        .collect();
    time_chart(&left, "line-of-sight noise", "n (deg)", &series)?;
    let all: Vec<usize> = (0..run.robots()).collect();
    plane(&right, run, &all, "paths under noise", None, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_both_ends() {
        let v: Vec<usize> = (0..10_001).collect();
        let t = thin(&v);
        assert!(t.len() <= MAX_POINTS + 1);
        assert_eq!((t[0], *t.last().expect("non-empty")), (0, 10_000));
    }

    #[test]
    fn tick_labels_resolve_their_step() {
        assert_eq!(tick_label(-0.00002, 0.00001), "-0.00002");
        assert_eq!(tick_label(1.5, 0.5), "1.5");
        assert_eq!(tick_label(1e-12, 0.1), "0.0");
    }

    #[test]
    fn equal_aspect_widens_the_short_side() {
        let ((x0, x1), (y0, y1)) = equal_aspect((0.0, 1.0), (0.0, 1.0), (200, 100));
        assert!(((x1 - x0) / (y1 - y0) - 2.0).abs() < 1e-12);
    }
}
