//! `convoy sim` and `convoy check` as a user runs them: only what crosses the
//! process boundary (files written, exit codes, messages) is tested here; the
//! laws themselves are tested in convoy-core.

mod common;

use common::{convoy, launch_config, launch_configs, stderr, stdout};

#[test]
fn every_launch_file_runs_and_writes_its_outputs() {
    let tmp = tempfile::tempdir().expect("tmp");
    for cfg in launch_configs() {
        let name = cfg.file_stem().expect("stem").to_string_lossy().into_owned();
        let out_dir = tmp.path().join(&name);
        let out = convoy(tmp.path(), &["sim", cfg.to_str().expect("utf8"), "--out", out_dir.to_str().expect("utf8")]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        assert!(stdout(&out).contains("spacing rms"), "{name}: no summary table");

        let csv = std::fs::read_to_string(out_dir.join("trajectory.csv")).expect("csv");
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("t,robot,x,y,theta,v,omega"));
        let metrics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out_dir.join("metrics.json")).expect("json"))
                .expect("valid json");
        let robots = metrics["robots"].as_u64().expect("robots") as usize;
        let steps =
            (metrics["duration_secs"].as_f64().expect("d") * metrics["rate_hz"].as_f64().expect("r")).round() as usize;
        assert_eq!(csv.lines().count(), 1 + robots * (steps + 1), "{name}: one row per robot per step");
        for line in csv.lines().skip(1).step_by(997) {
            let fields: Vec<f64> = line.split(',').map(|f| f.parse().expect("number")).collect();
            assert_eq!(fields.len(), 7);
            assert!(fields.iter().all(|f| f.is_finite()), "{name}: {line}");
        }
        let followers = metrics["followers"].as_array().expect("followers");
        assert_eq!(followers.len(), robots - 1);
        for f in followers {
            for key in [
                "spacing_error_rms_m",
                "spacing_error_max_m",
                "heading_error_rms_rad",
                "path_error_rms_m",
                "path_error_max_m",
            ] {
                assert!(f[key].as_f64().expect(key).is_finite(), "{name}: {key}");
            }
        }
    }
}

#[test]
fn two_runs_write_byte_identical_files() {
    let tmp = tempfile::tempdir().expect("tmp");
    let cfg = launch_config("example7-noise-filtered.yaml");
    let cfg = cfg.to_str().expect("utf8");
    for run in ["a", "b"] {
        let out = convoy(tmp.path(), &["sim", cfg, "--out", run, "--quiet"]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    for file in ["trajectory.csv", "metrics.json"] {
        let a = std::fs::read(tmp.path().join("a").join(file)).expect("a");
        let b = std::fs::read(tmp.path().join("b").join(file)).expect("b");
        assert!(a == b, "{file} differs between two runs");
    }
    // Another seed gives another noisy run.
    let out = convoy(tmp.path(), &["sim", cfg, "--out", "c", "--quiet", "--seed", "99"]);
    assert!(out.status.success());
    let a = std::fs::read(tmp.path().join("a/trajectory.csv")).expect("a");
    let c = std::fs::read(tmp.path().join("c/trajectory.csv")).expect("c");
    assert!(a != c);
}

#[test]
fn bad_launch_files_exit_non_zero_naming_file_and_key() {
    let tmp = tempfile::tempdir().expect("tmp");
    let good = std::fs::read_to_string(launch_config("example1-circle-velocity-pursuit.yaml")).expect("read");
    let cases = [
        ("unknown-key.yaml", good.replace("rate_hz: 100", "rate_hz: 100\nrate: 5"), "unknown field `rate`"),
        ("missing-key.yaml", good.replace("robots: 6\n", ""), "missing field `robots`"),
        ("nan.yaml", good.replace("spacing_m: 0.5", "spacing_m: .nan"), "spacing_m"),
        (
            "alpha.yaml",
            good.replace("law: velocity_pursuit", "law: deviated_pursuit\n  alpha_rad: 0.5"),
            "followers.alpha_rad",
        ),
        ("k.yaml", good.replace("law: velocity_pursuit", "law: proportional_navigation\n  k: 1.5"), "followers.k"),
        ("robots.yaml", good.replace("robots: 6", "robots: 1"), "robots"),
        ("spacing.yaml", good.replace("spacing_m: 0.5", "spacing_m: 0.0"), "spacing_m"),
    ];
    for (file, text, needle) in cases {
        std::fs::write(tmp.path().join(file), text).expect("write");
        for cmd in ["sim", "check"] {
            let out = convoy(tmp.path(), &[cmd, file]);
            assert!(!out.status.success(), "{cmd} {file} succeeded");
            let err = stderr(&out);
            assert!(err.contains(file) && err.contains(needle), "{cmd} {file}: {err}");
        }
    }
    let out = convoy(tmp.path(), &["sim", "no-such-file.yaml"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("no-such-file.yaml"));
}

#[test]
fn an_external_leader_cannot_be_simulated_offline() {
    let tmp = tempfile::tempdir().expect("tmp");
    let good = std::fs::read_to_string(launch_config("example1-circle-velocity-pursuit.yaml")).expect("read");
    let text = good.replace("{trajectory: circle, v_mps: 1.0, omega_radps: -0.518534}", "{trajectory: external}");
    std::fs::write(tmp.path().join("ext.yaml"), text).expect("write");
    let out = convoy(tmp.path(), &["sim", "ext.yaml"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("external"), "{}", stderr(&out));
}

#[test]
fn every_subcommand_explains_itself() {
    let tmp = tempfile::tempdir().expect("tmp");
    let commands: &[&[&str]] = &[
        &["sim"],
        &["check"],
        &["launch"],
        &["plant"],
        &["leader"],
        &["follower"],
        &["bench"],
        &["record"],
        &["play"],
        &["analyze"],
        &["bag", "info"],
        &["bag", "reindex"],
    ];
    for cmd in commands {
        let args: Vec<&str> = cmd.iter().copied().chain(["--help"]).collect();
        let out = convoy(tmp.path(), &args);
        assert!(out.status.success(), "{cmd:?} --help: {}", stderr(&out));
        assert!(stdout(&out).contains("Usage:"), "{cmd:?} --help");
    }
}

#[test]
fn launch_nodes_names_the_nodes_a_file_has() {
    let tmp = tempfile::tempdir().expect("tmp");
    let cfg = launch_config("compose-circle.yaml");
    let out =
        convoy(tmp.path(), &["launch", cfg.to_str().expect("utf8"), "--nodes", "plant,nosuch", "--duration", "1"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("\"nosuch\"") && err.contains("follower_4"), "{err}");
}
