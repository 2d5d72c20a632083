//! `convoy sim` and `convoy check` as a user runs them: only what crosses the
//! process boundary (files written, exit codes, messages) is tested here; the
//! laws themselves are tested in convoy-core.

mod common;

use common::{convoy, launch_config, launch_configs, stderr, stdout};

#[test]
fn every_launch_file_runs_and_writes_its_outputs() {
    let tmp = common::workdir();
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
    let tmp = common::workdir();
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
    let tmp = common::workdir();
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
    let tmp = common::workdir();
    let good = std::fs::read_to_string(launch_config("example1-circle-velocity-pursuit.yaml")).expect("read");
    let text = good.replace("{trajectory: circle, v_mps: 1.0, omega_radps: -0.518534}", "{trajectory: external}");
    std::fs::write(tmp.path().join("ext.yaml"), text).expect("write");
    let out = convoy(tmp.path(), &["sim", "ext.yaml"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("external"), "{}", stderr(&out));
}

#[test]
fn every_subcommand_explains_itself() {
    let tmp = common::workdir();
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

/// `convoy-node`, what `convoy launch` starts the nodes from, takes the same
/// arguments as `convoy plant`, `leader` and `follower`, refuses the same
/// bad ones and runs nothing else.
#[test]
fn convoy_node_runs_the_node_subcommands_with_the_same_arguments() {
    let tmp = common::workdir();
    let node = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_convoy-node"))
            .args(args)
            .current_dir(tmp.path())
            .output()
            .expect("convoy-node runs")
    };
    for cmd in ["plant", "leader", "follower"] {
        let (full, lean) = (convoy(tmp.path(), &[cmd, "--help"]), node(&[cmd, "--help"]));
        assert!(lean.status.success(), "{cmd} --help: {}", stderr(&lean));
        // The same options, whichever binary (only the program's name differs).
        assert_eq!(
            stdout(&lean).replace("convoy-node", "convoy"),
            stdout(&full),
            "{cmd} --help differs between convoy-node and convoy"
        );
    }
    let (full, lean) = (convoy(tmp.path(), &["follower", "--robot", "0"]), node(&["follower", "--robot", "0"]));
    assert_eq!(lean.status.code(), Some(2), "{}", stderr(&lean));
    assert_eq!(stderr(&lean), stderr(&full));
    assert!(stderr(&lean).contains("--robot: 0 is out of range; allowed 1 or more"), "{}", stderr(&lean));
    let other = node(&["sim", "--help"]);
    assert!(!other.status.success(), "convoy-node ran sim");
}

/// `convoy-node` is linked position-dependent on Linux (build.rs) and
/// `convoy` is not, and both carry OpenSSL inside on the layouts
/// `.cargo/config.toml` names: BENCHMARKS.md's memory figures rest on it.
/// The ELF header's type says which (2, an executable at a fixed address;
/// 3, a position-independent one); a binary that loads `libcrypto.so` names
/// it among the libraries it needs.
#[cfg(target_os = "linux")]
#[test]
fn convoy_node_is_position_dependent_and_both_carry_openssl() {
    let elf_type = |path: &str| {
        // The header, and the dynamic string table, sit in the file's first pages.
        use std::io::Read as _;
        let mut head = Vec::new();
        std::fs::File::open(path).expect("opens").take(1 << 20).read_to_end(&mut head).expect("the binary reads");
        assert_eq!(&head[..4], b"\x7fELF", "{path} is not ELF");
        if cfg!(all(target_env = "gnu", any(target_arch = "x86_64", target_arch = "aarch64"))) {
            assert!(!head.windows(12).any(|w| w == b"libcrypto.so"), "{path} loads libcrypto.so");
        }
        u16::from_le_bytes([head[16], head[17]])
    };
    // The same test as build.rs's.
    if !std::env::var_os("CONVOY_NODE_PIE").is_some_and(|v| !v.is_empty() && v != "0") {
        assert_eq!(elf_type(env!("CARGO_BIN_EXE_convoy-node")), 2, "convoy-node is position-independent");
    }
    assert_eq!(elf_type(env!("CARGO_BIN_EXE_convoy")), 3, "convoy is not position-independent");
}

#[test]
fn launch_nodes_names_the_nodes_a_file_has() {
    let tmp = common::workdir();
    let cfg = launch_config("compose-circle.yaml");
    let out =
        convoy(tmp.path(), &["launch", cfg.to_str().expect("utf8"), "--nodes", "plant,nosuch", "--duration", "1"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("\"nosuch\"") && err.contains("follower_4"), "{err}");
}

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

/// The L2 and L∞ norms of each follower's spacing error over the metrics
/// window, computed here from trajectory.csv alone.
fn norms_from_csv(csv: &str, robots: usize, spacing_m: f64, transient_secs: f64) -> Vec<(f64, f64)> {
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').map(|f| f.parse().expect("number")).collect()).collect();
    let mut sq = vec![0.0; robots - 1];
    let mut max = vec![0.0_f64; robots - 1];
    for set in rows.chunks(robots) {
        if set[0][0] < transient_secs {
            continue;
        }
        for i in 1..robots {
            let e = (set[i][2] - set[i - 1][2]).hypot(set[i][3] - set[i - 1][3]) - spacing_m;
            sq[i - 1] += e * e;
            max[i - 1] = max[i - 1].max(e.abs());
        }
    }
    sq.into_iter().map(f64::sqrt).zip(max).collect()
}

#[test]
fn string_stability_in_metrics_json_matches_the_trajectory() {
    let tmp = common::workdir();
    for name in ["example2-sinusoid-velocity-pursuit.yaml", "example5-complex-path.yaml"] {
        let cfg = launch_config(name);
        let out_dir = tmp.path().join(name);
        let out =
            convoy(tmp.path(), &["sim", cfg.to_str().expect("utf8"), "-q", "--out", out_dir.to_str().expect("utf8")]);
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let m = json(&out_dir.join("metrics.json"));
        let robots = m["robots"].as_u64().expect("robots") as usize;
        let norms = norms_from_csv(
            &std::fs::read_to_string(out_dir.join("trajectory.csv")).expect("csv"),
            robots,
            m["spacing_m"].as_f64().expect("d"),
            m["transient_secs"].as_f64().expect("transient"),
        );
        let ss = &m["string_stability"];
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1e-12);
        let (l2, linf) = (ss["l2_ratios"].as_array().expect("l2"), ss["linf_ratios"].as_array().expect("linf"));
        assert_eq!(l2.len(), robots - 2, "{name}: followers 2 … N−1");
        let mut stable = true;
        for i in 1..robots - 1 {
            let (want_l2, want_linf) = (norms[i].0 / norms[i - 1].0, norms[i].1 / norms[i - 1].1);
            stable &= want_l2 <= 1.0 && want_linf <= 1.0;
            assert!(
                close(l2[i - 1].as_f64().expect("ratio"), want_l2),
                "{name} R{}: {} vs {want_l2}",
                i + 1,
                l2[i - 1]
            );
            assert!(close(linf[i - 1].as_f64().expect("ratio"), want_linf), "{name} R{}: {}", i + 1, linf[i - 1]);
            let f = &m["followers"][i];
            assert!(close(f["spacing_error_l2_m"].as_f64().expect("l2"), norms[i].0), "{name} R{}", i + 1);
        }
        let h2t = norms[robots - 2].0 / norms[0].0;
        assert!(close(ss["head_to_tail_l2"].as_f64().expect("h2t"), h2t), "{name}");
        assert_eq!(ss["strictly_stable"].as_bool(), Some(stable), "{name}");
    }
}

/// Example 2 with a network section appended.
fn with_network(dir: &std::path::Path, network: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(launch_config("example2-sinusoid-velocity-pursuit.yaml")).expect("cfg");
    let path = dir.join("net.yaml");
    std::fs::write(&path, format!("{text}{network}")).expect("write");
    path
}

#[test]
fn the_network_model_is_deterministic_and_hurts_as_it_should() {
    let tmp = common::workdir();
    let cfg = with_network(
        tmp.path(),
        "network:\n  latency_secs: 0.1\n  jitter_secs: 0.01\n  loss: 0.1\n  burst: {enter: 0.01, leave: 0.3, loss: 0.8}\n  \
         odom_rate_hz: 50\n  overrides:\n    - {robot: 3, latency_secs: 0.2, clock_offset_secs: 0.05, clock_drift_ppm: 200}\n",
    );
    let run = |out: &str, extra: &[&str]| {
        let mut args = vec!["sim", cfg.to_str().expect("utf8"), "-q", "--out", out];
        args.extend(extra);
        let o = convoy(tmp.path(), &args);
        assert!(o.status.success(), "{}", stderr(&o));
        (
            std::fs::read(tmp.path().join(out).join("trajectory.csv")).expect("csv"),
            json(&tmp.path().join(out).join("metrics.json")),
        )
    };
    let (a, ma) = run("a", &[]);
    let (b, _) = run("b", &[]);
    assert_eq!(a, b, "the same file and seed give the same bytes");
    let (c, _) = run("c", &["--seed", "99"]);
    assert_ne!(a, c, "another seed, another draw of loss and jitter");
    let plain = tmp.path().join("plain");
    let o = convoy(
        tmp.path(),
        &[
            "sim",
            launch_config("example2-sinusoid-velocity-pursuit.yaml").to_str().expect("utf8"),
            "-q",
            "--out",
            plain.to_str().expect("utf8"),
        ],
    );
    assert!(o.status.success());
    let mp = json(&plain.join("metrics.json"));
    // 100 ms of delay, loss and bursts (200 ms and a clock 50 ms ahead for
    // R3) leave errors prediction cannot remove; a perfect network leaves
    // almost none.
    let rms = |m: &serde_json::Value, i: usize| m["followers"][i]["spacing_error_rms_m"].as_f64().expect("rms");
    for i in 0..5 {
        assert!(rms(&ma, i) > 3.0 * rms(&mp, i), "R{}: {} vs {}", i + 1, rms(&ma, i), rms(&mp, i));
    }
}

#[test]
fn prediction_sees_the_delay_beyond_the_minimum_and_min_delay_adds_the_rest() {
    let tmp = common::workdir();
    let cfg = with_network(tmp.path(), "network: {latency_secs: 0.1}\n");
    let out = tmp.path().join("sweep");
    let o = convoy(
        tmp.path(),
        &[
            "sweep",
            cfg.to_str().expect("utf8"),
            "-q",
            "--set",
            "followers.predict=true,false",
            "--set",
            "followers.min_delay_secs=0,0.1",
            "--out",
            out.to_str().expect("utf8"),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name} in {header:?}"));
    let (p, d, r1) = (col("followers.predict"), col("followers.min_delay_secs"), col("R1.spacing_error_rms_m"));
    let rms = |predict: &str, delay: &str| {
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .find(|row| row[p] == predict && row[d] == delay)
            .map(|row| row[r1].parse::<f64>().expect("number"))
            .unwrap_or_else(|| panic!("no row {predict}, {delay}"))
    };
    // A constant 100 ms is all minimum delay: the clock-independent estimate
    // cannot see it, so prediction alone changes nothing...
    assert_eq!(rms("true", "0"), rms("false", "0"));
    // ...and followers.min_delay_secs puts it back: R1 follows the scripted
    // leader, whose motion constant-velocity prediction extrapolates well.
    assert!(rms("true", "0.1") < 0.2 * rms("false", "0.1"), "{} vs {}", rms("true", "0.1"), rms("false", "0.1"));
}

#[test]
fn sweep_writes_a_row_per_point_and_a_report_and_refuses_bad_keys_first() {
    let tmp = common::workdir();
    let cfg = launch_config("example2-sinusoid-velocity-pursuit.yaml");
    let out = tmp.path().join("sweep");
    let o = convoy(
        tmp.path(),
        &[
            "sweep",
            cfg.to_str().expect("utf8"),
            "--set",
            "network.latency_secs=0,0.05,0.1",
            "--set",
            "followers.law=velocity_pursuit,deviated_pursuit",
            "--set",
            "followers.alpha_rad=0.05",
            "--set",
            "duration_secs=15",
            "--out",
            out.to_str().expect("utf8"),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).expect("csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 6, "a header and a row per point");
    assert!(lines[0]
        .starts_with("network.latency_secs,followers.law,followers.alpha_rad,duration_secs,spacing_error_rms_m_max"));
    assert!(lines[0].contains(",R5.spacing_error_rms_m,"), "every follower's metrics");
    assert!(lines[1].starts_with("0,velocity_pursuit,0.05,15,") && lines[6].starts_with("0.1,deviated_pursuit,"));
    let page = std::fs::read_to_string(out.join("index.html")).expect("html");
    for stem in ["sweep_network_latency_secs", "sweep_followers_law"] {
        assert!(page.contains(&format!("src=\"{stem}.png\"")), "index.html lacks {stem}");
        assert!(std::fs::metadata(out.join(format!("{stem}.png"))).expect("png").len() > 10_000);
    }
    // A bad key or value is refused, naming the key and its range, and nothing runs.
    for (set, says) in [
        ("network.latncy_secs=0,0.1", "unknown field `latncy_secs`"),
        ("network.loss=0,1.5", "network.loss: 1.5 is out of range; allowed [0, 1]"),
        ("network.odom_rate_hz=500", "allowed (0, 100] Hz"),
        ("followers.law=teleport", "unknown variant `teleport`"),
    ] {
        let bad = tmp.path().join("bad");
        let o = convoy(
            tmp.path(),
            &["sweep", cfg.to_str().expect("utf8"), "--set", set, "--out", bad.to_str().expect("utf8")],
        );
        assert!(!o.status.success(), "{set}");
        assert!(stderr(&o).contains(says), "{set}: {}", stderr(&o));
        assert!(!bad.exists(), "{set}: nothing runs before every point is valid");
    }
}

/// `convoy play`'s numbers are checked before it opens the bag or joins a
/// domain: each bad one is named with its allowed range.
#[test]
fn play_refuses_a_bad_rate_delay_or_wait_naming_the_flag_and_its_range() {
    let tmp = common::workdir();
    for (args, said) in [
        (&["--rate", "0"][..], "--rate = 0 is out of range: allowed (0, 1000]"),
        (&["--delay=-1"][..], "--delay = -1 is out of range: allowed ≥ 0 s"),
        (&["--wait-for-subscribers", "NaN"][..], "--wait-for-subscribers = NaN is out of range: allowed 0 to 3600 s"),
        (&["--wait-for-subscribers", "4000"][..], "--wait-for-subscribers = 4000 is out of range: allowed 0 to 3600 s"),
    ] {
        let mut all = vec!["play", "no-such-bag"];
        all.extend_from_slice(args);
        let out = convoy(tmp.path(), &all);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(stderr(&out).contains(said), "{args:?}: {}", stderr(&out));
    }
}
