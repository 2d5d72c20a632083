//! index.html: one page, no external resources. Its one inline script checks,
//! once the page has loaded, that every figure decoded, marks the result on
//! `<body data-figures=…>` and reports a missing one on the console.

use std::fmt::Write as _;

use convoy_core::MetricsFile;

use crate::figures::Figure;
use crate::Run;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_owned(), |r| format!("{r:.4}"))
}

/// The metrics table, a row a follower.
fn metrics_table(h: &mut String, metrics: &[convoy_core::FollowerMetrics]) {
    h.push_str(
        "<h2>Metrics</h2>\n<table id=\"metrics\">\n<tr><th>robot</th><th>law</th><th>spacing RMS (m)</th>\
         <th>spacing median |e| (m)</th><th>spacing max (m)</th><th>heading RMS (rad)</th><th>path RMS (m)</th><th>path max (m)</th>\
         <th>radius (m)</th><th>closed form (m)</th><th>saturated</th></tr>\n",
    );
    for m in metrics {
        let _ = writeln!(
            *h,
            "<tr><td>R{}</td><td>{}</td><td>{:.5}</td><td>{:.5}</td><td>{:.5}</td><td>{:.5}</td><td>{:.5}</td><td>{:.5}</td>\
             <td>{}</td><td>{}</td><td>{}</td></tr>",
            m.robot,
            escape(m.law),
            m.spacing_error_rms_m,
            m.spacing_error_median_m,
            m.spacing_error_max_m,
            m.heading_error_rms_rad,
            m.path_error_rms_m,
            m.path_error_max_m,
            opt(m.steady_state_radius_m),
            opt(m.closed_form_radius_m),
            m.saturated_commands
        );
    }
    h.push_str("</table>\n");
}

pub(crate) fn page(run: &Run, file: &MetricsFile, figures: &[Figure]) -> String {
    let metrics = &file.followers;
    let mut h = String::new();
    let title = escape(&run.name);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>convoy report: {title}</title>\n\
         <style>body{{font-family:sans-serif;margin:2em;max-width:1400px}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #999;padding:4px 8px;text-align:right}}th{{background:#eee}}\
         td:first-child,td:nth-child(2){{text-align:left}}figure{{margin:2em 0}}img{{max-width:100%;border:1px solid #ccc}}</style>\n\
         </head>\n<body>\n<h1>convoy report: {title}</h1>\n"
    );
    let duration = run.t_secs.last().copied().unwrap_or(0.0) - run.t_secs.first().copied().unwrap_or(0.0);
    let _ = writeln!(
        h,
        "<p>Source: {}. {} robots, d = {} m, {:.1} s, {} samples, {} gaps in the data.</p>",
        escape(&run.source),
        run.robots(),
        run.spacing_m,
        duration,
        run.t_secs.len(),
        run.gaps.len()
    );
    metrics_table(&mut h, metrics);
    let ss = &file.string_stability;
    let ratios = |r: &[Option<f64>]| r.iter().map(|v| opt(*v)).collect::<Vec<_>>().join(", ");
    let _ = writeln!(
        h,
        "<h2>String stability</h2>\n<p id=\"string-stability\">‖e_i‖/‖e_(i−1)‖ for R2 … R{}: L2 {}; L∞ {}. \
         Head to tail (L2): {}. Strictly string stable: {}.</p>",
        metrics.len(),
        ratios(&ss.l2_ratios),
        ratios(&ss.linf_ratios),
        opt(ss.head_to_tail_l2),
        if ss.strictly_stable { "yes" } else { "no" }
    );
    if !run.gaps.is_empty() {
        h.push_str("<h2>Gaps in the data</h2>\n<table id=\"gaps\">\n<tr><th>topic</th><th>from (s)</th><th>for (s)</th></tr>\n");
        for g in &run.gaps {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{:.3}</td><td>{:.3}</td></tr>",
                escape(&g.topic),
                g.start_secs,
                g.duration_secs
            );
        }
        h.push_str("</table>\n");
    }
    for f in figures {
        let _ = writeln!(
            h,
            "<figure id=\"{0}\">\n<h2>{1}</h2>\n<a href=\"{0}.svg\"><img src=\"{0}.png\" alt=\"{1}\"></a>\n<figcaption>{2} \
             (<a href=\"{0}.svg\">SVG</a>)</figcaption>\n</figure>",
            f.stem,
            escape(&f.title),
            escape(&f.caption)
        );
    }
    h.push_str(
        "<script>\nwindow.addEventListener('load', () => {\n  const missing = [...document.images].filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute('src'));\n  document.body.dataset.figures = missing.length ? 'missing ' + missing.join(' ') : 'loaded ' + document.images.length;\n  for (const m of missing) console.error('figure did not load: ' + m);\n});\n</script>\n",
    );
    h.push_str("</body>\n</html>\n");
    h
}
