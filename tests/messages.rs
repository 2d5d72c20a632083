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

/// `msgs/` holds Kilted's text exactly. Jazzy ships the same definitions, but
/// some comments differ (builtin_interfaces/Time explains negative times in
/// Kilted only), so against Jazzy the definitions are compared without comments.
#[test]
fn every_msgs_file_matches_the_installed_definition_of_both_distros() {
    let files = msg_files();
    assert!(files.len() >= 12, "msgs/ holds {} files", files.len());
    for distro in DISTROS {
        let share = venv_python(distro).parent().and_then(Path::parent).expect("venv").join("share");
        for f in &files {
            let rel = f.strip_prefix(root().join("msgs")).expect("under msgs/");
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
        assert!(checked >= 12, "{distro}: only {checked} types checked");
    }
}
