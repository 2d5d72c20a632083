//! `convoy bench` works end to end: a short smoke run with a Rust follower,
//! a Rust follower under DDS Security and an rclpy follower. It checks that
//! every figure is produced, not how fast.

mod common;

use common::{root, serial, venv_python};

#[test]
fn a_short_benchmark_run_measures_every_follower() {
    let _serial = serial();
    let dir = common::workdir();
    let out = dir.path().join("bench");
    let md = dir.path().join("BENCHMARKS.md");
    std::fs::write(&md, "# Benchmarks\n\nProse that the command keeps.\n").expect("write");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_convoy"))
        .args(["bench", "--sizes", "3", "--rates", "50", "--runs", "1", "--window-secs", "1.5", "--settle-secs", "2"])
        .args(["--domain-base", "60", "--out", out.to_str().expect("utf8"), "--markdown", md.to_str().expect("utf8")])
        .args(["--impls", "rust,rust-secured,rclpy"])
        .arg("--python")
        .arg(venv_python("kilted"))
        .arg("--rclpy-follower")
        .arg(root().join("benches/rclpy_follower.py"))
        .current_dir(root())
        .status()
        .expect("bench runs");
    assert!(status.success());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("benchmarks.json")).expect("json")).expect("valid");
    let summaries = json["summaries"].as_array().expect("summaries");
    assert_eq!(summaries.len(), 3, "Rust, Rust secured and rclpy");
    assert_eq!(summaries[1]["imp"], "rust-secured", "{}", summaries[1]);
    for s in summaries {
        for key in [
            "latency_p50_ms",
            "latency_p99_ms",
            "follower_cpu_pct",
            "follower_rss_mb",
            "plant_rss_mb",
            "startup_secs",
            "follower_threads",
            "follower_switches_per_cycle",
        ] {
            let v = s[key].as_f64().unwrap_or(f64::NAN);
            assert!(v.is_finite() && v > 0.0, "{key} = {v} in {s}");
        }
        assert!(s["last_spacing_rms_m"].as_f64().expect("spacing") < 0.05, "{s}");
    }
    for s in summaries {
        // The convoy moved: the probe saw the leader drive and the last follower follow.
        assert!(s["leader_travelled_m"].as_f64().expect("travelled") > 1.0, "{s}");
        assert!(s["last_travelled_fraction"].as_f64().expect("fraction") > 0.5, "{s}");
    }
    // Every process of convoy's exited on SIGINT: all of a Rust run's, and
    // the plant and the leader of the rclpy run. An rclpy follower that
    // rclpy or Fast DDS keeps from exiting within 10 s (seen twice in this
    // project's runs) is reported as unclean by the bench, and not failed here.
    for run in json["runs"].as_array().expect("runs") {
        let killed: Vec<&str> =
            run["killed"].as_array().expect("killed").iter().map(|k| k.as_str().expect("a name")).collect();
        if run["imp"] == "rclpy" {
            assert!(killed.iter().all(|k| k.starts_with("follower ")), "convoy's node killed: {run}");
        } else {
            assert!(killed.is_empty(), "killed after SIGINT: {killed:?} in {run}");
        }
    }
    // Every echo counts: 50 Hz × 2 followers × 1.5 s = 150 in the window (a
    // third may go missing on a busy machine), each timed from its stamp to
    // its DDS source timestamp, never before the stamp.
    for run in json["runs"].as_array().expect("runs") {
        assert_eq!(run["latency_before_stamp"], 0, "{run}");
        assert_eq!(run["latency_without_source"], 0, "{run}");
        if run["imp"] != "rclpy" {
            assert!(run["latency_samples"].as_u64().expect("samples") >= 100, "{run}");
        }
        let plant = run["plant_tf_written_late_ms"]["p50"].as_f64().unwrap_or(f64::NAN);
        assert!(plant.is_finite() && plant >= 0.0, "{run}");
    }
    assert_eq!(json["goals"].as_array().expect("goals").len(), 5);
    let text = std::fs::read_to_string(&md).expect("markdown");
    assert!(text.starts_with("# Benchmarks\n\nProse that the command keeps."));
    assert!(text.contains("<!-- convoy bench: begin -->") && text.contains("| 3 | 50 Hz | Rust |"), "{text}");
    assert!(text.contains("| 3 | 50 Hz | Rust, DDS Security |") && text.contains("secured / unsecured"), "{text}");
}
