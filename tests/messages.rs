//! The `.msg` files in `msgs/` are the definitions the installed ROS 2
//! packages ship, and convoy's Rust types mirror them field by field.

mod common;

use common::{root, venv_python, DISTROS};
use convoy_ros::msg;
use std::path::{Path, PathBuf};

fn msg_files() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).expect("msgs/").flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root().join("msgs"), &mut out);
    out.sort();
    out
}

/// A definition without its comments and blank lines: what the type is.
fn definition(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|l| !l.is_empty())
        .collect()
}

/// tf2_msgs is not on PyPI, so no venv installs it: its one type is checked
/// against the definitions the `rosbags` reader carries for each distro.
const NOT_ON_PYPI: &str = "tf2_msgs";

/// rosbag2_interfaces is neither on PyPI nor in `rosbags`' stores: its
/// `.srv` files are the text of rosbag2's jazzy branch, which nothing here
/// can check; their hashes come from the algorithm that
/// [`service_type_hashes_equal_the_installed_interfaces_of_both_distros`]
/// checks on std_srvs, and the Rust types from their fields.
const NO_INSTALLED_COPY: &str = "rosbag2_interfaces";

/// What `rosbags` knows of a type in a distro's store: its definition (the
/// first part of the full text rosbag2 writes) and its RIHS01 hash.
fn rosbags_type(distro: &str, type_name: &str) -> (String, String) {
    let script = format!(
        "from rosbags.typesys import Stores, get_typestore\n\
         ts = get_typestore(Stores.ROS2_{})\n\
         print(ts.hash_rihs01('{type_name}'))\n\
         print(ts.generate_msgdef('{type_name}')[0].split('=' * 80)[0], end='')\n",
        distro.to_uppercase()
    );
    let out = std::process::Command::new(venv_python("kilted")).args(["-c", &script]).output().expect("python");
    assert!(out.status.success(), "rosbags: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).expect("utf8");
    let (hash, definition) = text.split_once('\n').expect("two parts");
    (hash.to_owned(), definition.to_owned())
}

/// `msgs/` holds Kilted's text exactly. Jazzy ships the same definitions, but
/// some comments differ (builtin_interfaces/Time explains negative times in
/// Kilted only), so against Jazzy the definitions are compared without comments.
#[test]
fn every_msgs_file_matches_the_installed_definition_of_both_distros() {
    let files = msg_files();
    assert!(files.len() >= 18, "msgs/ holds {} files", files.len());
    for distro in DISTROS {
        let share = venv_python(distro).parent().and_then(Path::parent).expect("venv").join("share");
        for f in &files {
            let rel = f.strip_prefix(root().join("msgs")).expect("under msgs/");
            if rel.starts_with(NO_INSTALLED_COPY) {
                let text = std::fs::read_to_string(f).expect("srv");
                assert_eq!(text.lines().filter(|l| l.trim() == "---").count(), 1, "msgs/{}", rel.display());
                continue;
            }
            if rel.starts_with(NOT_ON_PYPI) {
                let name = rel.with_extension("").display().to_string();
                let (_, theirs) = rosbags_type(distro, &name);
                let ours = std::fs::read_to_string(f).expect("ours");
                assert_eq!(definition(&ours), definition(&theirs), "{distro}: msgs/{} against rosbags", rel.display());
                continue;
            }
            let installed = share.join(rel);
            let ours = std::fs::read_to_string(f).expect("ours");
            let theirs = std::fs::read_to_string(&installed)
                .unwrap_or_else(|e| panic!("{distro}: {}: {e}", installed.display()));
            if distro == "kilted" {
                assert_eq!(ours, theirs, "{distro}: msgs/{} differs from {}", rel.display(), installed.display());
            }
            assert_eq!(definition(&ours), definition(&theirs), "{distro}: msgs/{} defines another type", rel.display());
        }
    }
}

/// The field names of a `.msg` file, in order (comments and constants skipped).
fn fields(rel: &str) -> Vec<String> {
    let text = std::fs::read_to_string(root().join("msgs").join(rel)).expect("msg");
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.contains('='))
        .map(|l| l.split_whitespace().nth(1).expect("type name").to_string())
        .collect()
}

/// The field names serde writes for a Rust type, in order.
fn rust_fields(v: impl serde::Serialize) -> Vec<String> {
    match serde_json::to_value(v).expect("serialises") {
        serde_json::Value::Object(m) => m.keys().cloned().collect(),
        other => panic!("not a struct: {other}"),
    }
}

#[test]
fn rust_types_mirror_the_definitions_field_by_field() {
    let cases: Vec<(&str, Vec<String>)> = vec![
        ("builtin_interfaces/msg/Time.msg", rust_fields(msg::Time::default())),
        ("std_msgs/msg/Header.msg", rust_fields(msg::Header::default())),
        ("geometry_msgs/msg/Vector3.msg", rust_fields(msg::Vector3::default())),
        ("geometry_msgs/msg/Point.msg", rust_fields(msg::Point::default())),
        ("geometry_msgs/msg/Quaternion.msg", rust_fields(msg::Quaternion::default())),
        ("geometry_msgs/msg/Pose.msg", rust_fields(msg::PoseMsg::default())),
        ("geometry_msgs/msg/Twist.msg", rust_fields(msg::Twist::default())),
        ("geometry_msgs/msg/TwistStamped.msg", rust_fields(msg::TwistStamped::default())),
        ("geometry_msgs/msg/PoseWithCovariance.msg", rust_fields(msg::PoseWithCovariance::default())),
        ("geometry_msgs/msg/TwistWithCovariance.msg", rust_fields(msg::TwistWithCovariance::default())),
        ("nav_msgs/msg/Odometry.msg", rust_fields(msg::Odometry::default())),
        ("rosgraph_msgs/msg/Clock.msg", rust_fields(msg::Clock::default())),
        ("geometry_msgs/msg/Transform.msg", rust_fields(msg::Transform::default())),
        ("geometry_msgs/msg/TransformStamped.msg", rust_fields(msg::TransformStamped::default())),
        ("tf2_msgs/msg/TFMessage.msg", rust_fields(msg::TfMessage::default())),
        ("diagnostic_msgs/msg/KeyValue.msg", rust_fields(msg::KeyValue::default())),
        ("diagnostic_msgs/msg/DiagnosticStatus.msg", rust_fields(msg::DiagnosticStatus::default())),
        ("diagnostic_msgs/msg/DiagnosticArray.msg", rust_fields(msg::DiagnosticArray::default())),
    ];
    for (rel, ours) in cases {
        assert_eq!(ours, fields(rel), "{rel}");
    }
    // A 36-element covariance, as float64[36].
    let cov = serde_json::to_value(msg::Covariance::default()).expect("serialises");
    assert_eq!(cov.as_array().map(Vec::len), Some(36));
    // std_srvs/Empty has no fields; ROS gives each empty structure one byte.
    let srv = std::fs::read_to_string(root().join("msgs/std_srvs/srv/Empty.srv")).expect("srv");
    assert_eq!(srv.trim(), "---");
    assert_eq!(rust_fields(msg::EmptyRequest::default()), vec!["structure_needs_at_least_one_member"]);
    // The recorder's and the player's answers: rosbag2_interfaces' responses.
    let response = |srv: &str| -> Vec<String> {
        let text = std::fs::read_to_string(root().join("msgs/rosbag2_interfaces/srv").join(srv)).expect("srv");
        let after = text.split("---").nth(1).expect("a response part").to_owned();
        after
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty() && !l.contains('='))
            .map(|l| l.split_whitespace().nth(1).expect("name").to_string())
            .collect()
    };
    assert_eq!(rust_fields(msg::IsPausedResponse::default()), response("IsPaused.srv"));
    assert_eq!(rust_fields(msg::SuccessResponse::default()), response("Snapshot.srv"));
    assert_eq!(rust_fields(msg::SuccessResponse::default()), response("PlayNext.srv"));
    for empty in ["Pause.srv", "Resume.srv", "TogglePaused.srv", "SplitBagfile.srv"] {
        assert!(response(empty).is_empty(), "{empty}");
    }
}

/// A service's RIHS01 hash covers the service, its request, response and
/// event types and what they reference. convoy computes them for
/// std_srvs/srv/Empty equal, digit for digit, to every hash the installed
/// `share/std_srvs/srv/Empty.json` of both distros lists; the same code gives
/// rosbag2_interfaces' hashes, which no package here ships.
#[test]
fn service_type_hashes_equal_the_installed_interfaces_of_both_distros() {
    for distro in DISTROS {
        let share = venv_python(distro).parent().and_then(Path::parent).expect("venv").join("share");
        let json = share.join("std_srvs/srv/Empty.json");
        let doc: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
        let listed = doc["type_hashes"].as_array().expect("type_hashes");
        assert!(listed.len() >= 6, "{distro}: {} lists {} hashes", json.display(), listed.len());
        for h in listed {
            let name = h["type_name"].as_str().expect("type_name");
            let ours = convoy_bag::msgdef::type_hash(name).unwrap_or_else(|e| panic!("{distro}: {name}: {e}"));
            assert_eq!(ours, h["hash_string"].as_str().expect("hash"), "{distro}: {name}");
        }
    }
    for name in convoy_bag::msgdef::known_services() {
        let hash = convoy_bag::msgdef::type_hash(name).expect("hash");
        assert!(hash.starts_with("RIHS01_") && hash.len() == 71, "{name}: {hash}");
    }
}

/// The RIHS01 type hashes convoy writes into bags (rosbag2's
/// `type_description_hash`) equal, digit for digit, the hashes the installed
/// interfaces of both distros ship in `share/<pkg>/msg/<Type>.json`.
#[test]
fn type_hashes_equal_the_installed_interfaces_of_both_distros() {
    for distro in DISTROS {
        let share = venv_python(distro).parent().and_then(Path::parent).expect("venv").join("share");
        let mut checked = 0;
        for name in convoy_bag::msgdef::known_types() {
            let canonical = convoy_bag::msgdef::canonical_type_name(name);
            let json = share.join(format!("{canonical}.json"));
            if canonical.starts_with(NOT_ON_PYPI) {
                let (theirs, _) = rosbags_type(distro, &canonical);
                assert_eq!(
                    convoy_bag::msgdef::type_hash(name).expect("hash"),
                    theirs,
                    "{distro}: {canonical} (rosbags)"
                );
                checked += 1;
                continue;
            }
            if !json.exists() {
                // Services ship no .msg JSON; they are not message types in a bag.
                assert!(canonical.contains("/srv/"), "{distro}: {} is missing", json.display());
                continue;
            }
            let doc: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
            let theirs = doc["type_hashes"]
                .as_array()
                .expect("type_hashes")
                .iter()
                .find(|h| h["type_name"] == canonical.as_str())
                .and_then(|h| h["hash_string"].as_str())
                .unwrap_or_else(|| panic!("{distro}: {} has no hash of {canonical}", json.display()))
                .to_owned();
            let ours = convoy_bag::msgdef::type_hash(name).expect("hash");
            assert_eq!(ours, theirs, "{distro}: {canonical}");
            checked += 1;
        }
        assert!(checked >= 18, "{distro}: only {checked} types checked");
    }
}
