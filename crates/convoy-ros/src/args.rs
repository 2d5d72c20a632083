//! `--ros-args`: the part of a ROS 2 command line after `--ros-args`.
//! Supported: `-p name:=value` / `--param name:=value` (values parse as
//! YAML scalars do: `true`, `3`, `0.1`, anything else a string) and
//! `--log-level LEVEL`. Anything else is refused with a clear message.

use crate::{Result, RosError};
use ros2_client::ParameterValue;

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p` parameters, in order.
    pub params: Vec<(String, ParameterValue)>,
    /// `--log-level`, if given.
    pub log_level: Option<String>,
}

/// Splits a command line into what comes before `--ros-args` and the ROS
/// arguments after it (up to an optional `--`).
pub fn split_ros_args(argv: Vec<String>) -> Result<(Vec<String>, RosArgs)> {
    let Some(at) = argv.iter().position(|a| a == "--ros-args") else {
        return Ok((argv, RosArgs::default()));
    };
    let mut ours: Vec<String> = argv[..at].to_vec();
    let mut ros = RosArgs::default();
    let mut it = argv[at + 1..].iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--" => {
                ours.extend(it.cloned());
                break;
            }
            "-p" | "--param" => {
                let kv = it.next().ok_or_else(|| RosError::RosArgs(format!("{a} needs name:=value")))?;
                ros.params.push(parse_param(kv)?);
            }
            "--log-level" => {
                let level = it.next().ok_or_else(|| RosError::RosArgs("--log-level needs a level".into()))?;
                ros.log_level = Some(level.clone());
            }
            other => {
                return Err(RosError::RosArgs(format!(
                    "{other:?} is not supported (supported: -p name:=value, --log-level LEVEL)"
                )))
            }
        }
    }
    Ok((ours, ros))
}

/// Parses `name:=value`.
pub fn parse_param(kv: &str) -> Result<(String, ParameterValue)> {
    let (name, value) =
        kv.split_once(":=").ok_or_else(|| RosError::RosArgs(format!("{kv:?} is not of the form name:=value")))?;
    if name.is_empty() {
        return Err(RosError::RosArgs(format!("{kv:?} has no parameter name")));
    }
    Ok((name.to_string(), parse_value(value)))
}

fn parse_value(v: &str) -> ParameterValue {
    match v {
        "true" | "True" => ParameterValue::Boolean(true),
        "false" | "False" => ParameterValue::Boolean(false),
        _ => {
            if let Ok(i) = v.parse::<i64>() {
                ParameterValue::Integer(i)
            } else if let Ok(d) = v.parse::<f64>() {
                ParameterValue::Double(d)
            } else {
                ParameterValue::String(v.trim_matches(|c| c == '"' || c == '\'').to_string())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn splits_and_parses() {
        let (ours, ros) = split_ros_args(argv(
            "convoy follower --robot 2 --ros-args -p alpha_rad:=0.1 -p law:=deviated_pursuit -p filter_enabled:=true",
        ))
        .expect("ok");
        assert_eq!(ours, argv("convoy follower --robot 2"));
        assert_eq!(ros.params[0], ("alpha_rad".into(), ParameterValue::Double(0.1)));
        assert_eq!(ros.params[1], ("law".into(), ParameterValue::String("deviated_pursuit".into())));
        assert_eq!(ros.params[2], ("filter_enabled".into(), ParameterValue::Boolean(true)));
    }

    #[test]
    fn refuses_what_it_does_not_know() {
        assert!(split_ros_args(argv("x --ros-args -r __node:=other")).is_err());
        assert!(split_ros_args(argv("x --ros-args -p alpha")).is_err());
        assert!(split_ros_args(argv("x --ros-args -p")).is_err());
    }
}
