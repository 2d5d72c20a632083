//! `convoy sweep CONFIG --set KEY=V1,V2,... [--set ...] --out DIR`: the
//! offline simulator over a grid of launch-file settings, in parallel on every
//! core. Each `--set` names a dotted launch-file path (`network.latency_secs`,
//! `followers.law`, `followers.predict`); a key with several values is an axis
//! of the grid, a key with one value a fixed change. Every point is validated
//! before anything runs, so a bad key or value is refused with the key's
//! allowed range. Writes `DIR/sweep.csv` (one row per point: its values, then
//! every metric) and `DIR/index.html` with, for each axis, the metrics against
//! its values, one line per setting of the other axes.

use anyhow::{bail, Context as _, Result};
use convoy_config::LaunchConfig;
use convoy_core::MetricsFile;
use convoy_report::sweep::{Axis, SweepPoint};
use serde_yaml::Value;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Arguments of `convoy sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The launch file every point starts from.
    pub config: PathBuf,
    /// KEY=V1,V2,...: a dotted launch-file key and its values (repeatable).
    #[arg(long = "set", value_name = "KEY=V1,V2,...", required = true)]
    pub sets: Vec<String>,
    /// Where to write sweep.csv and the report.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Runs at once; default: one per core.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// One `--set`: a key and its values as YAML scalars.
#[derive(Debug, Clone)]
struct Setting {
    key: String,
    values: Vec<Value>,
}

fn parse_setting(text: &str) -> Result<Setting> {
    let (key, values) = text
        .split_once('=')
        .with_context(|| format!("--set {text:?}: expected KEY=V1,V2,... (e.g. network.loss=0,0.1)"))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        bail!("--set {text:?}: the key must be a dotted launch-file path such as network.latency_secs");
    }
    let values = values
        .split(',')
        .map(|v| {
            let v = v.trim();
            if v.is_empty() {
                bail!("--set {text:?}: an empty value");
            }
            serde_yaml::from_str::<Value>(v).with_context(|| format!("--set {key}: {v:?} is not a YAML value"))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Setting { key: key.to_owned(), values })
}

/// Puts `value` at the dotted `key` of `doc`, making the maps on the way.
fn set_path(doc: &mut Value, key: &str, value: Value) -> Result<()> {
    let mut node = doc;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        if node.is_null() {
            *node = Value::Mapping(serde_yaml::Mapping::new());
        }
        let map = node
            .as_mapping_mut()
            .with_context(|| format!("--set {key}: {} is not a section of the launch file", parts[..i].join(".")))?;
        let k = Value::String((*part).to_owned());
        if i + 1 == parts.len() {
            map.insert(k, value);
            return Ok(());
        }
        node = map.entry(k).or_insert(Value::Null);
    }
    Ok(())
}

/// A value as the CSV and the figures show it.
fn show(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => serde_yaml::to_string(other).map_or_else(|_| format!("{other:?}"), |s| s.trim().to_owned()),
    }
}

/// Every point of the grid: the values of each axis, in order (the last
/// setting varies fastest).
fn grid(settings: &[Setting]) -> Vec<Vec<usize>> {
    let mut points = vec![Vec::new()];
    for s in settings {
        points = points
            .into_iter()
            .flat_map(|p| {
                (0..s.values.len()).map(move |k| {
                    let mut q = p.clone();
                    q.push(k);
                    q
                })
            })
            .collect();
    }
    points
}

pub fn run(args: &SweepArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.config).with_context(|| format!("reading {}", args.config.display()))?;
    let base: Value = serde_yaml::from_str(&text).with_context(|| format!("{}: not YAML", args.config.display()))?;
    // Fails early on a launch file that is already bad.
    LaunchConfig::from_yaml_str(&text, &args.config)?;
    let settings = args.sets.iter().map(|s| parse_setting(s)).collect::<Result<Vec<_>>>()?;
    for (i, s) in settings.iter().enumerate() {
        if settings[..i].iter().any(|o| o.key == s.key) {
            bail!("--set {}: given twice", s.key);
        }
    }
    let points = grid(&settings);
    // Stage two for every point before any runs: the launch file's own
    // validation names the key and its allowed range.
    let mut configs = Vec::with_capacity(points.len());
    for p in &points {
        let mut doc = base.clone();
        for (s, k) in settings.iter().zip(p) {
            set_path(&mut doc, &s.key, s.values[*k].clone())?;
        }
        let yaml = serde_yaml::to_string(&doc)?;
        let point: Vec<String> =
            settings.iter().zip(p).map(|(s, k)| format!("{}={}", s.key, show(&s.values[*k]))).collect();
        let cfg = LaunchConfig::from_yaml_str(&yaml, &args.config)
            .with_context(|| format!("sweep point {}", point.join(" ")))?;
        cfg.convoy_spec()?;
        configs.push(cfg);
    }
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    if !args.quiet {
        eprintln!("convoy sweep: {} points on {jobs} threads", configs.len());
    }
    let started = std::time::Instant::now();
    let results = run_all(&configs, jobs, !args.quiet)?;
    let elapsed = started.elapsed().as_secs_f64();

    let axes: Vec<Axis> =
        settings.iter().map(|s| Axis { key: s.key.clone(), values: s.values.iter().map(show).collect() }).collect();
    let sweep_points: Vec<SweepPoint> =
        points.iter().zip(results).map(|(p, metrics)| SweepPoint { indices: p.clone(), metrics }).collect();
    let csv = args.out.join("sweep.csv");
    std::fs::write(&csv, sweep_csv(&axes, &sweep_points)).with_context(|| format!("writing {}", csv.display()))?;
    let title = format!("{} ({})", configs[0].name, args.config.display());
    let written = convoy_report::sweep::write_sweep_report(&title, &axes, &sweep_points, &args.out)?;
    if !args.quiet {
        println!(
            "convoy sweep: {} points in {elapsed:.1} s on {jobs} threads; wrote {} and {} more files to {}",
            sweep_points.len(),
            csv.display(),
            written.len(),
            args.out.display()
        );
    }
    Ok(())
}

/// Runs every configuration on `jobs` threads; results in input order.
fn run_all(configs: &[LaunchConfig], jobs: usize, progress: bool) -> Result<Vec<MetricsFile>> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<MetricsFile>>>> = Mutex::new((0..configs.len()).map(|_| None).collect());
    let bar = Mutex::new(crate::progress::Progress::new("sweeping", configs.len() as u64, progress));
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(configs.len()) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(cfg) = configs.get(k) else { break };
                let r = crate::offline::simulate(cfg, |_, _| Ok(()));
                if let Ok(mut all) = results.lock() {
                    all[k] = Some(r);
                }
                let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Ok(mut b) = bar.lock() {
                    b.tick(d as u64);
                }
            });
        }
    });
    if let Ok(b) = bar.lock() {
        b.done();
    }
    let all = results.into_inner().map_err(|_| anyhow::anyhow!("a sweep thread panicked"))?;
    all.into_iter().enumerate().map(|(k, r)| r.with_context(|| format!("sweep point {k} did not run"))?).collect()
}

/// The CSV: the point's values, the convoy-wide metrics, then every
/// follower's metrics.
fn sweep_csv(axes: &[Axis], points: &[SweepPoint]) -> String {
    let mut out = String::new();
    let followers = points.first().map_or(0, |p| p.metrics.followers.len());
    let mut header: Vec<String> = axes.iter().map(|a| a.key.clone()).collect();
    header.extend(convoy_report::sweep::SUMMARY_COLUMNS.iter().map(|c| (*c).to_owned()));
    for i in 1..=followers {
        for c in FOLLOWER_COLUMNS {
            header.push(format!("R{i}.{c}"));
        }
    }
    let _ = writeln!(out, "{}", header.join(","));
    let num = |v: Option<f64>| v.map_or_else(String::new, |v| format!("{v}"));
    for p in points {
        let mut row: Vec<String> = axes.iter().zip(&p.indices).map(|(a, k)| csv_field(&a.values[*k])).collect();
        row.extend(convoy_report::sweep::summary(&p.metrics).iter().map(|v| num(*v)));
        for f in &p.metrics.followers {
            row.extend([
                num(Some(f.spacing_error_rms_m)),
                num(Some(f.spacing_error_max_m)),
                num(Some(f.spacing_error_l2_m)),
                num(Some(f.heading_error_rms_rad)),
                num(Some(f.heading_error_max_rad)),
                num(Some(f.path_error_rms_m)),
                num(Some(f.path_error_max_m)),
                num(f.steady_state_radius_m),
                num(f.closed_form_radius_m),
                num(Some(f.saturated_commands as f64)),
                num(Some(f.peak_speed_mps)),
                num(Some(f.min_gap_m)),
            ]);
        }
        let _ = writeln!(out, "{}", row.join(","));
    }
    out
}

const FOLLOWER_COLUMNS: [&str; 12] = [
    "spacing_error_rms_m",
    "spacing_error_max_m",
    "spacing_error_l2_m",
    "heading_error_rms_rad",
    "heading_error_max_rad",
    "path_error_rms_m",
    "path_error_max_m",
    "steady_state_radius_m",
    "closed_form_radius_m",
    "saturated_commands",
    "peak_speed_mps",
    "min_gap_m",
];

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// Used by tests: the grid's size for `settings` texts.
#[cfg(test)]
fn grid_size(sets: &[&str]) -> Result<usize> {
    let s = sets.iter().map(|t| parse_setting(t)).collect::<Result<Vec<_>>>()?;
    Ok(grid(&s).len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_make_a_grid() {
        assert_eq!(grid_size(&["network.loss=0,0.1,0.2", "followers.predict=true,false"]).expect("valid"), 6);
        assert!(parse_setting("network.loss").is_err());
        assert!(parse_setting("network..loss=1").is_err());
        assert!(parse_setting("network.loss=0,").is_err());
    }

    #[test]
    fn set_path_makes_missing_sections() {
        let mut doc: Value = serde_yaml::from_str("name: x\nfollowers: {law: velocity_pursuit}\n").expect("yaml");
        set_path(&mut doc, "network.latency_secs", Value::from(0.05)).expect("set");
        set_path(&mut doc, "followers.law", Value::from("deviated_pursuit")).expect("set");
        assert_eq!(doc["network"]["latency_secs"], Value::from(0.05));
        assert_eq!(doc["followers"]["law"], Value::from("deviated_pursuit"));
        assert!(set_path(&mut doc, "name.x", Value::from(1)).is_err());
    }

    #[test]
    fn points_vary_the_last_setting_fastest() {
        let s = vec![
            Setting { key: "a".into(), values: vec![Value::from(1), Value::from(2)] },
            Setting { key: "b".into(), values: vec![Value::from(1), Value::from(2), Value::from(3)] },
        ];
        let g = grid(&s);
        assert_eq!(g[0], vec![0, 0]);
        assert_eq!(g[1], vec![0, 1]);
        assert_eq!(g[3], vec![1, 0]);
    }

    #[test]
    fn fields_with_commas_are_quoted() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
