//! Message definitions carried by convoy (the `.msg` files in the workspace's `msgs/`), the
//! full definition text rosbag2 stores in a bag's schema, and the RIHS01 type hash.
//!
//! The full text follows rosbag2's `LocalMessageDefinitionSource`: the root type's `.msg`
//! text, then every dependency once, depth first, in the sorted order of the names as the
//! fields write them, each after a line of 80 `=` and a line `MSG: pkg/Type`.

use std::collections::BTreeSet;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};

/// `(type name, .msg text)` for every message type convoy carries.
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", include_str!("../../../msgs/builtin_interfaces/msg/Time.msg")),
    ("diagnostic_msgs/msg/DiagnosticArray", include_str!("../../../msgs/diagnostic_msgs/msg/DiagnosticArray.msg")),
    ("diagnostic_msgs/msg/DiagnosticStatus", include_str!("../../../msgs/diagnostic_msgs/msg/DiagnosticStatus.msg")),
    ("diagnostic_msgs/msg/KeyValue", include_str!("../../../msgs/diagnostic_msgs/msg/KeyValue.msg")),
    ("geometry_msgs/msg/Point", include_str!("../../../msgs/geometry_msgs/msg/Point.msg")),
    ("geometry_msgs/msg/Pose", include_str!("../../../msgs/geometry_msgs/msg/Pose.msg")),
    ("geometry_msgs/msg/PoseWithCovariance", include_str!("../../../msgs/geometry_msgs/msg/PoseWithCovariance.msg")),
    ("geometry_msgs/msg/Quaternion", include_str!("../../../msgs/geometry_msgs/msg/Quaternion.msg")),
    ("geometry_msgs/msg/Transform", include_str!("../../../msgs/geometry_msgs/msg/Transform.msg")),
    ("geometry_msgs/msg/TransformStamped", include_str!("../../../msgs/geometry_msgs/msg/TransformStamped.msg")),
    ("geometry_msgs/msg/Twist", include_str!("../../../msgs/geometry_msgs/msg/Twist.msg")),
    ("geometry_msgs/msg/TwistStamped", include_str!("../../../msgs/geometry_msgs/msg/TwistStamped.msg")),
    ("geometry_msgs/msg/TwistWithCovariance", include_str!("../../../msgs/geometry_msgs/msg/TwistWithCovariance.msg")),
    ("geometry_msgs/msg/Vector3", include_str!("../../../msgs/geometry_msgs/msg/Vector3.msg")),
    ("nav_msgs/msg/Odometry", include_str!("../../../msgs/nav_msgs/msg/Odometry.msg")),
    ("rosgraph_msgs/msg/Clock", include_str!("../../../msgs/rosgraph_msgs/msg/Clock.msg")),
    ("service_msgs/msg/ServiceEventInfo", include_str!("../../../msgs/service_msgs/msg/ServiceEventInfo.msg")),
    ("std_msgs/msg/Header", include_str!("../../../msgs/std_msgs/msg/Header.msg")),
    ("tf2_msgs/msg/TFMessage", include_str!("../../../msgs/tf2_msgs/msg/TFMessage.msg")),
];

/// `(type name, .srv text)` for every service type convoy serves or calls.
const SERVICES: &[(&str, &str)] = &[
    ("rosbag2_interfaces/srv/IsPaused", include_str!("../../../msgs/rosbag2_interfaces/srv/IsPaused.srv")),
    ("rosbag2_interfaces/srv/Pause", include_str!("../../../msgs/rosbag2_interfaces/srv/Pause.srv")),
    ("rosbag2_interfaces/srv/PlayNext", include_str!("../../../msgs/rosbag2_interfaces/srv/PlayNext.srv")),
    ("rosbag2_interfaces/srv/Resume", include_str!("../../../msgs/rosbag2_interfaces/srv/Resume.srv")),
    ("rosbag2_interfaces/srv/Snapshot", include_str!("../../../msgs/rosbag2_interfaces/srv/Snapshot.srv")),
    ("rosbag2_interfaces/srv/SplitBagfile", include_str!("../../../msgs/rosbag2_interfaces/srv/SplitBagfile.srv")),
    ("rosbag2_interfaces/srv/TogglePaused", include_str!("../../../msgs/rosbag2_interfaces/srv/TogglePaused.srv")),
    ("std_srvs/srv/Empty", include_str!("../../../msgs/std_srvs/srv/Empty.srv")),
];

/// The service types convoy carries, as `pkg/srv/Type`.
pub fn known_services() -> impl Iterator<Item = &'static str> {
    SERVICES.iter().map(|(name, _)| *name)
}

/// A `.srv` text's request and response parts, either side of its `---` line.
fn srv_parts(text: &'static str) -> (&'static str, &'static str) {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.trim() == "---" {
            return (&text[..at], &text[at + line.len()..]);
        }
        at += line.len();
    }
    (text, "")
}

/// The text of a type for its type description: a message's `.msg`; a
/// service's request or response part of its `.srv`; and for the service
/// itself and its `_Event`, the fields rosidl gives them (REP 2011).
fn description_text(type_name: &str) -> Result<std::borrow::Cow<'static, str>> {
    use std::borrow::Cow;
    if let Ok(text) = definition(type_name) {
        return Ok(Cow::Borrowed(text));
    }
    let srv = |name: &str| SERVICES.iter().find(|(n, _)| *n == name).map(|(_, t)| *t);
    let part = |suffix: &str| type_name.strip_suffix(suffix).and_then(|base| srv(base).map(|t| (base, t)));
    if let Some((_, text)) = part("_Request") {
        return Ok(Cow::Borrowed(srv_parts(text).0));
    }
    if let Some((_, text)) = part("_Response") {
        return Ok(Cow::Borrowed(srv_parts(text).1));
    }
    if let Some((base, _)) = part("_Event") {
        return Ok(Cow::Owned(format!(
            "service_msgs/ServiceEventInfo info\n{base}_Request[<=1] request\n{base}_Response[<=1] response\n"
        )));
    }
    if srv(type_name).is_some() {
        return Ok(Cow::Owned(format!(
            "{type_name}_Request request_message\n{type_name}_Response response_message\n{type_name}_Event event_message\n"
        )));
    }
    definition(type_name).map(Cow::Borrowed)
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string", "wstring",
];

/// The message types convoy can record, play and analyse, as `pkg/msg/Type`.
pub fn known_types() -> impl Iterator<Item = &'static str> {
    DEFINITIONS.iter().map(|(name, _)| *name)
}

/// Turns `pkg/Type` or `pkg/msg/Type` into `pkg/msg/Type`.
pub fn canonical_type_name(name: &str) -> String {
    match name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        _ => name.to_owned(),
    }
}

/// The `.msg` text of one type.
pub fn definition(type_name: &str) -> Result<&'static str> {
    let wanted = canonical_type_name(type_name);
    DEFINITIONS.iter().find(|(name, _)| *name == wanted).map(|(_, text)| *text).ok_or_else(|| Error::UnknownType {
        type_name: type_name.to_owned(),
        known: known_types().collect::<Vec<_>>().join(", "),
    })
}

/// The field types a `.msg` text names that are not primitive, as the fields spell them,
/// qualified with the package when they are bare, sorted (rosbag2's `std::set`).
fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|line| {
            let line = line.trim_start();
            let end = line.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/'))?;
            let rest = &line[end..];
            // A type token followed by an optional array suffix and whitespace.
            let rest = if rest.starts_with('[') { &rest[rest.find(']')? + 1..] } else { rest };
            if end == 0 || !rest.starts_with(char::is_whitespace) {
                return None;
            }
            let ty = &line[..end];
            if PRIMITIVES.contains(&ty) {
                None
            } else if ty.contains('/') {
                Some(ty.to_owned())
            } else {
                Some(format!("{package}/{ty}"))
            }
        })
        .collect()
}

fn package_of(type_name: &str) -> &str {
    type_name.split('/').next().unwrap_or(type_name)
}

/// The full definition text rosbag2 writes into a schema record of encoding `ros2msg`.
pub fn full_text(type_name: &str) -> Result<String> {
    let root = canonical_type_name(type_name);
    let mut seen = BTreeSet::new();
    let mut out = String::new();
    append(&root, &mut seen, &mut out)?;
    Ok(out)
}

fn append(type_name: &str, seen: &mut BTreeSet<String>, out: &mut String) -> Result<()> {
    let text = definition(type_name)?;
    out.push_str(text);
    for dep in dependencies(text, package_of(type_name)) {
        if seen.insert(canonical_type_name(&dep)) {
            out.push('\n');
            out.push_str(&"=".repeat(80));
            let _ = writeln!(out, "\nMSG: {dep}");
            append(&dep, seen, out)?;
        }
    }
    Ok(())
}

/// One field of a type description (REP 2011).
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested: String,
}

fn primitive_id(base: &str) -> Option<u8> {
    Some(match base {
        "int8" => 2,
        // ROS 2 reads a .msg `char` as uint8 (rosidl's msg → IDL).
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

fn fields(type_name: &str) -> Result<Vec<Field>> {
    let text = description_text(type_name)?;
    let package = package_of(type_name);
    let bad = |line: &str| Error::BadDefinition { type_name: type_name.to_owned(), line: line.to_owned() };
    let mut out = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut tokens = line.split_whitespace();
        let (Some(ty), Some(name)) = (tokens.next(), tokens.next()) else { return Err(bad(raw)) };
        if name.contains('=') || tokens.clone().next().is_some_and(|t| t.starts_with('=')) {
            continue; // a constant
        }
        let (base, array) = match ty.find('[') {
            Some(i) => (&ty[..i], Some(ty[i + 1..].trim_end_matches(']'))),
            None => (ty, None),
        };
        let (base, string_capacity) = match base.split_once("<=") {
            Some((b, n)) => (b, n.parse::<u64>().map_err(|_| bad(raw))?),
            None => (base, 0),
        };
        let (mut type_id, nested) = match primitive_id(base) {
            Some(id) if string_capacity > 0 => (if id == 17 { 21 } else { 22 }, String::new()),
            Some(id) => (id, String::new()),
            None if base.contains('/') => (1, canonical_type_name(base)),
            None => (1, format!("{package}/msg/{base}")),
        };
        let mut capacity = 0;
        match array {
            None => {}
            Some("") => type_id += 144,
            Some(bound) if bound.starts_with("<=") => {
                type_id += 96;
                capacity = bound[2..].parse().map_err(|_| bad(raw))?;
            }
            Some(n) => {
                type_id += 48;
                capacity = n.parse().map_err(|_| bad(raw))?;
            }
        }
        out.push(Field { name: name.to_owned(), type_id, capacity, string_capacity, nested });
    }
    if out.is_empty() {
        // rosidl gives every empty structure one member.
        out.push(Field {
            name: "structure_needs_at_least_one_member".to_owned(),
            type_id: 3,
            capacity: 0,
            string_capacity: 0,
            nested: String::new(),
        });
    }
    Ok(out)
}

fn describe(type_name: &str, json: &mut String) -> Result<()> {
    let _ = write!(json, "{{\"type_name\": \"{type_name}\", \"fields\": [");
    for (i, f) in fields(type_name)?.iter().enumerate() {
        if i > 0 {
            json.push_str(", ");
        }
        let _ = write!(
            json,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested
        );
    }
    json.push_str("]}");
    Ok(())
}

fn referenced(type_name: &str, into: &mut BTreeSet<String>) -> Result<()> {
    for f in fields(type_name)? {
        if !f.nested.is_empty() && into.insert(f.nested.clone()) {
            referenced(&f.nested, into)?;
        }
    }
    Ok(())
}

/// The RIHS01 type hash of a type (REP 2011), as rosbag2 stores it in `type_description_hash`:
/// SHA-256 of the type description's canonical JSON (no default values, referenced types
/// sorted by name).
pub fn type_hash(type_name: &str) -> Result<String> {
    let root = canonical_type_name(type_name);
    let mut refs = BTreeSet::new();
    referenced(&root, &mut refs)?;
    let mut json = String::from("{\"type_description\": ");
    describe(&root, &mut json)?;
    json.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in refs.iter().enumerate() {
        if i > 0 {
            json.push_str(", ");
        }
        describe(r, &mut json)?;
    }
    json.push_str("]}");
    let digest = Sha256::digest(json.as_bytes());
    let mut out = String::from("RIHS01_");
    for b in digest.iter() {
        let _ = write!(out, "{b:02x}");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odometry_full_text_lists_each_dependency_once_in_rosbag2_order() {
        let text = full_text("nav_msgs/msg/Odometry").expect("known");
        let deps: Vec<&str> = text.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
        assert_eq!(
            deps,
            [
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
                "std_msgs/Header",
                "builtin_interfaces/Time",
            ]
        );
        let separators = text.lines().filter(|l| *l == "=".repeat(80)).count();
        assert_eq!(separators, deps.len());
        assert!(text.starts_with(definition("nav_msgs/msg/Odometry").expect("known")));
    }

    #[test]
    fn twist_has_one_dependency_and_time_none() {
        let twist = full_text("geometry_msgs/Twist").expect("known");
        assert_eq!(twist.matches("MSG: ").count(), 1);
        assert_eq!(
            full_text("builtin_interfaces/msg/Time").expect("known"),
            definition("builtin_interfaces/msg/Time").expect("known")
        );
    }

    #[test]
    fn unknown_type_names_the_known_ones() {
        let err = full_text("sensor_msgs/msg/Imu").expect_err("unknown");
        let msg = err.to_string();
        assert!(msg.contains("sensor_msgs/msg/Imu") && msg.contains("nav_msgs/msg/Odometry"), "{msg}");
    }

    #[test]
    fn covariance_is_a_fixed_array_of_doubles() {
        let f = fields("geometry_msgs/msg/PoseWithCovariance").expect("parses");
        assert_eq!(f[1].name, "covariance");
        assert_eq!((f[1].type_id, f[1].capacity), (59, 36));
        assert_eq!(f[0].nested, "geometry_msgs/msg/Pose");
    }
}
