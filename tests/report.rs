//! `convoy analyze` as a user runs it: on every shipped example (through
//! `convoy sim --bag`), on a trajectory.csv, and on bad input. The figures must
//! decode and show something; the page must load in headless Chromium with
//! every figure and no console error.

mod common;

use common::{convoy, launch_configs, stderr, stdout};
use std::path::Path;

/// Decodes a PNG and returns (width, height, fraction of pixels that are not white).
fn png_ink(path: &Path) -> (u32, u32, f64) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).expect("png")));
    let mut reader = decoder.read_info().expect("a PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a decodable PNG");
    let channels = info.color_type.samples();
    let pixels = &buf[..info.buffer_size()];
    let inked = pixels.chunks(channels).filter(|p| p.iter().take(3).any(|&c| c < 200)).count();
    (info.width, info.height, inked as f64 / (pixels.len() / channels) as f64)
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("file")).expect("json")
}

/// Simulates one example into a bag, analyses the bag, and checks the
/// figures and that the bag's metrics are the simulator's.
fn example_analysed_from_its_bag(tmp: &Path, cfg: &Path) {
    let name = cfg.file_stem().expect("stem").to_string_lossy().into_owned();
    let (sim, bag, report) = (tmp.join(format!("{name}-sim")), tmp.join(&name), tmp.join(format!("{name}-report")));
    let out = convoy(
        tmp,
        &[
            "sim",
            cfg.to_str().expect("utf8"),
            "-q",
            "--out",
            sim.to_str().expect("utf8"),
            "--bag",
            bag.to_str().expect("utf8"),
        ],
    );
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    let out = convoy(tmp, &["analyze", bag.to_str().expect("utf8"), "--out", report.to_str().expect("utf8")]);
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    assert!(stdout(&out).contains("spacing rms"), "{name}: no table");

    let text = std::fs::read_to_string(cfg).expect("cfg");
    let noisy = text.contains("noise:");
    let mut figures = vec!["paths", "orientation", "spacing_error"];
    // String stability compares followers: drawn where there are two or more.
    if !text.lines().any(|l| l.trim() == "robots: 2") {
        figures.push("string_stability");
    }
    if noisy {
        figures.push("noise");
    }
    for fig in &figures {
        let (w, h, ink) = png_ink(&report.join(format!("{fig}.png")));
        assert!(w >= 1000 && h >= 500, "{name}/{fig}.png is {w}x{h}");
        assert!(ink > 0.01, "{name}/{fig}.png is blank ({:.4} inked)", ink);
        let svg = std::fs::read_to_string(report.join(format!("{fig}.svg"))).expect("svg");
        assert!(svg.starts_with("<svg") && svg.contains("<polyline"), "{name}/{fig}.svg draws no line");
    }
    // The bag holds what the simulator computed: the same metrics, to the digit.
    let (from_bag, from_sim) = (json(&report.join("metrics.json")), json(&sim.join("metrics.json")));
    let (b, s) =
        (from_bag["followers"].as_array().expect("followers"), from_sim["followers"].as_array().expect("followers"));
    assert_eq!(b.len(), s.len(), "{name}");
    for (b, s) in b.iter().zip(s) {
        for key in [
            "spacing_error_rms_m",
            "spacing_error_max_m",
            "heading_error_rms_rad",
            "path_error_rms_m",
            "saturated_commands",
        ] {
            let (x, y) = (b[key].as_f64().expect(key), s[key].as_f64().expect(key));
            assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "{name} R{}: {key} from the bag {x}, sim {y}", b["robot"]);
        }
        assert_eq!(b["steady_state_radius_m"].is_null(), s["steady_state_radius_m"].is_null());
        assert_eq!(b["gaps"], 0, "{name}: a simulated bag has no gaps");
    }
    let page = std::fs::read_to_string(report.join("index.html")).expect("html");
    for fig in &figures {
        assert!(page.contains(&format!("src=\"{fig}.png\"")), "{name}: index.html lacks {fig}");
    }
}

/// Every shipped example, on two threads: the test holds both of the
/// suite's slots (.config/nextest.toml), and each example is a process
/// that keeps one core busy, so one after another left a core idle for
/// 90 s (2026-12-21).
#[test]
fn every_example_analysed_from_its_bag_yields_the_figures_and_the_simulators_metrics() {
    let tmp = common::workdir();
    let configs = launch_configs();
    std::thread::scope(|scope| {
        for first in 0..2 {
            let (configs, dir) = (&configs, tmp.path());
            scope.spawn(move || {
                configs.iter().skip(first).step_by(2).for_each(|cfg| example_analysed_from_its_bag(dir, cfg))
            });
        }
    });
}

#[test]
fn the_report_page_loads_in_headless_chromium_with_every_figure_and_no_console_error() {
    let tmp = common::workdir();
    let cfg = common::launch_config("example7-noise-random.yaml");
    let (bag, report) = (tmp.path().join("bag"), tmp.path().join("report"));
    let out = convoy(
        tmp.path(),
        &["sim", cfg.to_str().expect("utf8"), "-q", "--out", "sim", "--bag", bag.to_str().expect("utf8")],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let out =
        convoy(tmp.path(), &["analyze", bag.to_str().expect("utf8"), "--out", report.to_str().expect("utf8"), "-q"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let chromium = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| std::process::Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()))
        .expect("chromium is missing: tests/run.sh installs Debian's chromium");
    let url = format!("file://{}", report.join("index.html").display());
    let out = std::process::Command::new(chromium)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0"])
        .args(["--virtual-time-budget=5000", "--dump-dom", &url])
        .env("HOME", tmp.path())
        .output()
        .expect("chromium runs");
    assert!(out.status.success(), "chromium failed: {}", stderr(&out));
    let dom = stdout(&out);
    assert!(dom.contains("data-figures=\"loaded 4\""), "not every figure loaded: {}", &dom[..dom.len().min(2000)]);
    assert!(dom.contains("<table id=\"metrics\">") && dom.contains("<td>R1</td>"), "no metrics table");
    let log = stderr(&out);
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).map(str::trim).collect();
    assert!(console.is_empty(), "console messages: {console:#?}");
}

#[test]
fn a_trajectory_csv_is_analysed_with_the_launch_file_its_metrics_json_names() {
    let tmp = common::workdir();
    let cfg = common::launch_config("example1-circle-deviated-pursuit.yaml");
    let out = convoy(tmp.path(), &["sim", cfg.to_str().expect("utf8"), "-q", "--out", "sim"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = convoy(tmp.path(), &["analyze", "sim/trajectory.csv", "--out", "report"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (report, sim) = (json(&tmp.path().join("report/metrics.json")), json(&tmp.path().join("sim/metrics.json")));
    for (r, s) in report["followers"].as_array().expect("f").iter().zip(sim["followers"].as_array().expect("f")) {
        let (a, b) = (
            r["steady_state_radius_m"].as_f64().expect("radius"),
            s["steady_state_radius_m"].as_f64().expect("radius"),
        );
        // The CSV rounds nothing away that matters: radii agree to a micrometre.
        assert!((a - b).abs() < 1e-6, "R{}: {a} vs {b}", r["robot"]);
    }
    assert!(tmp.path().join("report/paths.png").exists());
}

#[test]
fn bad_input_gives_a_clear_error_and_no_panic() {
    let tmp = common::workdir();
    let run = |args: &[&str]| {
        let out = convoy(tmp.path(), args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = stderr(&out);
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        err
    };
    assert!(run(&["analyze", "no-such-bag", "--out", "r"]).contains("no-such-bag: no such bag directory"));
    assert!(run(&["bag", "info", "no-such-bag"]).contains("no such bag directory"));
    assert!(run(&["play", "no-such-bag"]).contains("no such bag directory"));

    // A truncated file: the bag is refused until reindexed.
    let cfg = common::launch_config("example2-sinusoid-velocity-pursuit.yaml");
    let out = convoy(
        tmp.path(),
        &["sim", cfg.to_str().expect("utf8"), "-q", "--out", "s", "--duration", "5", "--bag", "cut"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let file = tmp.path().join("cut/cut_0.mcap");
    let bytes = std::fs::read(&file).expect("mcap");
    std::fs::write(&file, &bytes[..bytes.len() / 2]).expect("truncate");
    let err = run(&["analyze", "cut", "--out", "r"]);
    assert!(err.contains("cut_0.mcap") && err.contains("truncated") && err.contains("reindex"), "{err}");
    let out = convoy(tmp.path(), &["bag", "reindex", "cut"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("recovered"), "{}", stdout(&out));

    // Not a bag at all.
    std::fs::create_dir(tmp.path().join("junk")).expect("dir");
    std::fs::write(tmp.path().join("junk/metadata.yaml"), "rosbag2_bagfile_information:\n  version: 9\n")
        .expect("write");
    assert!(run(&["bag", "info", "junk"]).contains("junk/metadata.yaml: not rosbag2 metadata"));
    std::fs::write(tmp.path().join("junk/junk_0.mcap"), b"\x89MCAP0\r\nthis is not").expect("write");
    assert!(run(&["bag", "reindex", "junk"]).contains("junk_0.mcap"));

    // A trajectory.csv with a bad row names the line and the field.
    std::fs::create_dir(tmp.path().join("csv")).expect("dir");
    std::fs::write(tmp.path().join("csv/trajectory.csv"), "t,robot,x,y,theta,v,omega\n0.0,0,1,2,oops,0,0\n")
        .expect("write");
    let err = run(&["analyze", "csv/trajectory.csv", "--out", "r", "--config", cfg.to_str().expect("utf8")]);
    assert!(err.contains("line 2") && err.contains("field 5"), "{err}");
}

/// A recording of one plant, logged as late as a secured recorder on a busy
/// machine logged it: `tests/data/secured-recording-lags.txt` holds, per
/// step and robot, how long after its stamp each sample of a failing run's
/// bag was logged (0.05 ms to 1.3 s, rising and falling, robot by robot,
/// with the samples it lost). Example 1 from `convoy sim --bag`, logged with
/// those lags and those losses, in log order, with the record of writers a
/// recorder writes (one participant wrote every robot's odometry):
/// `convoy analyze` groups the robots by stamp and finds the simulator's
/// spacing (at most 0.25 µm here, still settling) within 10 % on the sets
/// the recording kept, and its radii to a micrometre. Before the bag named its
/// writers, the first samples' lags (spread by 3 ms across robots) made the
/// analysis take one plant for six clocks: R1's spacing RMS came out at
/// 0.15 m over the failing run's whole bag, and at 8.7 mm on these 20 s,
/// from 955 sets.
#[test]
fn a_recording_of_one_plant_is_grouped_by_stamp_however_late_it_was_logged() {
    let tmp = common::workdir();
    let text = std::fs::read_to_string(common::launch_config("example1-circle-velocity-pursuit.yaml")).expect("cfg");
    let text =
        text.replace("duration_secs: 60", "duration_secs: 20").replace("transient_secs: 30", "transient_secs: 10");
    let cfg = tmp.path().join("example1-20s.yaml");
    std::fs::write(&cfg, &text).expect("write");
    let out = convoy(tmp.path(), &["sim", cfg.to_str().expect("utf8"), "-q", "--out", "sim", "--bag", "sim-bag"]);
    assert!(out.status.success(), "{}", stderr(&out));

    // Per 10 ms step, each robot's lag in ns, or None where it was lost.
    let trace = std::fs::read_to_string(common::root().join("tests/data/secured-recording-lags.txt")).expect("trace");
    let lags: Vec<Vec<Option<u64>>> = trace
        .lines()
        .filter(|l| !l.starts_with('#'))
        .enumerate()
        .map(|(k, l)| {
            let f: Vec<&str> = l.split(' ').collect();
            assert_eq!(f[0].parse::<usize>().expect("step"), k, "one line per step");
            f[1..].iter().map(|v| v.parse::<u64>().ok().map(|tenths_ms| tenths_ms * 100_000)).collect()
        })
        .collect();
    assert_eq!(lags.len(), 2000);

    let sim = convoy_bag::Bag::open(tmp.path().join("sim-bag")).expect("sim bag");
    let mut relogged: Vec<convoy_bag::BagMessage> = Vec::new();
    for mut m in sim.read_messages(|_, _| {}).expect("messages") {
        let robot: usize =
            m.topic.name["/robot".len()..].split('/').next().and_then(|i| i.parse().ok()).expect("robot");
        // Simulated time is the stamp and the log time: step k at k · 10 ms.
        let Some(Some(lag)) = lags.get((m.log_time_ns / 10_000_000) as usize).map(|step| step[robot]) else { continue };
        m.log_time_ns += lag;
        relogged.push(m);
    }
    relogged.sort_by_key(|m| m.log_time_ns);
    let config = sim.metadata_record("convoy").expect("read").expect("the launch file's record");
    let options = convoy_bag::WriterOptions { extra_metadata: vec![("convoy".into(), config)], ..Default::default() };
    let mut bag = convoy_bag::BagWriter::create(tmp.path().join("recorded"), options).expect("bag");
    let mut ids = std::collections::BTreeMap::new();
    for t in &sim.metadata().topics_with_message_count {
        let t = &t.topic_metadata;
        let spec = convoy_bag::TopicSpec {
            name: t.name.clone(),
            type_name: t.type_name.clone(),
            offered_qos_profiles: t.offered_qos_profiles.clone(),
        };
        ids.insert(t.name.clone(), bag.add_topic(&spec).expect("topic"));
    }
    let plant = "010f5e7a9c3d4b2a00000001".to_string();
    let writers = ids.keys().map(|t| (t.clone(), plant.clone())).collect();
    bag.update_metadata("convoy_writers", writers).expect("record");
    for m in &relogged {
        bag.write(ids[&m.topic.name], m.log_time_ns, m.publish_time_ns, &m.data).expect("write");
    }
    bag.finish().expect("finish");

    let out = convoy(tmp.path(), &["analyze", "recorded", "--out", "report"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stderr(&out).contains("clocks disagree"), "{}", stderr(&out));
    let (report, sim) = (json(&tmp.path().join("report/metrics.json")), json(&tmp.path().join("sim/metrics.json")));
    let sets = report["samples"].as_u64().expect("samples");
    assert!(sets > 1500, "{sets} sample sets of 2000 steps, some lost by the recorder");
    for (r, s) in report["followers"].as_array().expect("f").iter().zip(sim["followers"].as_array().expect("f")) {
        let (spacing, simulated) =
            (r["spacing_error_rms_m"].as_f64().expect("rms"), s["spacing_error_rms_m"].as_f64().expect("rms"));
        assert!(
            (spacing - simulated).abs() <= 0.1 * simulated,
            "R{}: spacing RMS {spacing} m from the late-logged recording, {simulated} m simulated",
            r["robot"]
        );
        let (a, b) = (
            r["steady_state_radius_m"].as_f64().expect("radius"),
            s["steady_state_radius_m"].as_f64().expect("radius"),
        );
        assert!((a - b).abs() < 1e-6, "R{}: radius {a} vs the simulator's {b}", r["robot"]);
    }
}
