//! Which discovered topics `convoy record` takes, as `ros2 bag record`
//! chooses them: a topic is taken if `--all` is given, or it is named, or its
//! type is one of `--topic-types`, or its whole name matches `--regex`; and
//! then left out if it is one of `--exclude-topics`, its type one of
//! `--exclude-topic-types`, or its whole name matches `--exclude-regex`.
//! The exclusions win over every way of taking a topic, a named one too.
//! Also [`check_cut`]: the cut of a bag's time that `convoy play` and
//! `convoy bag convert` take.

use anyhow::{Context, Result};
use regex::Regex;
use std::collections::BTreeSet;

/// The recorder's choice of topics.
#[derive(Debug, Clone, Default)]
pub struct TopicFilter {
    all: bool,
    topics: BTreeSet<String>,
    types: BTreeSet<String>,
    regex: Option<Regex>,
    exclude_topics: BTreeSet<String>,
    exclude_types: BTreeSet<String>,
    exclude_regex: Option<Regex>,
}

/// What the command line gives the filter.
#[derive(Debug, Clone, Default)]
pub struct FilterArgs<'a> {
    /// `--all`.
    pub all: bool,
    /// The topics named.
    pub topics: &'a [String],
    /// `--topic-types`.
    pub types: &'a [String],
    /// `--regex`.
    pub regex: Option<&'a str>,
    /// `--exclude-topics`.
    pub exclude_topics: &'a [String],
    /// `--exclude-topic-types`.
    pub exclude_types: &'a [String],
    /// `--exclude-regex`.
    pub exclude_regex: Option<&'a str>,
}

/// The filter's flags as `convoy record` and `convoy bag convert` both take
/// them (beside their own topic list and `--all`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct FilterFlags {
    /// Also take every topic whose whole name matches this regular expression.
    #[arg(long, short = 'e', value_name = "REGEX")]
    pub regex: Option<String>,
    /// Also take every topic of these types (nav_msgs/msg/Odometry).
    #[arg(long, num_args = 1.., value_name = "TYPE")]
    pub topic_types: Vec<String>,
    /// Leave out the topics whose whole name matches this regular expression (even named ones).
    #[arg(long, value_name = "REGEX")]
    pub exclude_regex: Option<String>,
    /// Leave out these topics.
    #[arg(long, num_args = 1.., value_name = "TOPIC")]
    pub exclude_topics: Vec<String>,
    /// Leave out the topics of these types.
    #[arg(long, num_args = 1.., value_name = "TYPE")]
    pub exclude_topic_types: Vec<String>,
}

impl FilterFlags {
    /// Whether these flags choose topics themselves (a regex or types).
    pub fn choose(&self) -> bool {
        self.regex.is_some() || !self.topic_types.is_empty()
    }

    /// The filter of these flags with `all` and the `topics` named.
    pub fn filter(&self, all: bool, topics: &[String]) -> Result<TopicFilter> {
        TopicFilter::new(&FilterArgs {
            all,
            topics,
            types: &self.topic_types,
            regex: self.regex.as_deref(),
            exclude_topics: &self.exclude_topics,
            exclude_types: &self.exclude_topic_types,
            exclude_regex: self.exclude_regex.as_deref(),
        })
    }
}

/// A regular expression that must match a whole topic name, as rosbag2's
/// `std::regex_match` does (`/robot1` does not match `/robot1/odom`).
fn whole(flag: &str, pattern: &str) -> Result<Regex> {
    Regex::new(&format!("^(?:{pattern})$")).with_context(|| format!("{flag} {pattern:?} is not a regular expression"))
}

/// `pkg/msg/Type` for `pkg/Type` or `pkg/msg/Type`; an error naming the
/// flag for anything else.
fn type_name(flag: &str, name: &str) -> Result<String> {
    let parts: Vec<&str> = name.split('/').collect();
    let ok = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    match parts.as_slice() {
        [pkg, ty] if ok(pkg) && ok(ty) => Ok(format!("{pkg}/msg/{ty}")),
        [pkg, "msg", ty] if ok(pkg) && ok(ty) => Ok(name.to_string()),
        _ => anyhow::bail!("{flag} {name:?}: give a message type as pkg/msg/Type (nav_msgs/msg/Odometry)"),
    }
}

fn topic_names(flag: &str, names: &[String]) -> Result<BTreeSet<String>> {
    names
        .iter()
        .map(|t| {
            anyhow::ensure!(t.starts_with('/'), "{flag} {t:?}: give the absolute name (starting with /)");
            Ok(t.clone())
        })
        .collect()
}

impl TopicFilter {
    /// The filter of a command line; an error naming the flag that is wrong.
    pub fn new(args: &FilterArgs) -> Result<Self> {
        let chooses = args.all || !args.topics.is_empty() || !args.types.is_empty() || args.regex.is_some();
        anyhow::ensure!(chooses, "name the topics to record, or pass --all, --regex or --topic-types");
        let types =
            |flag: &str, names: &[String]| names.iter().map(|n| type_name(flag, n)).collect::<Result<BTreeSet<_>>>();
        Ok(Self {
            all: args.all,
            topics: topic_names("topic", args.topics)?,
            types: types("--topic-types", args.types)?,
            regex: args.regex.map(|r| whole("--regex", r)).transpose()?,
            exclude_topics: topic_names("--exclude-topics", args.exclude_topics)?,
            exclude_types: types("--exclude-topic-types", args.exclude_types)?,
            exclude_regex: args.exclude_regex.map(|r| whole("--exclude-regex", r)).transpose()?,
        })
    }

    /// Whether the topic `name` is left out whatever its type.
    fn excluded_by_name(&self, name: &str) -> bool {
        self.exclude_topics.contains(name) || self.exclude_regex.as_ref().is_some_and(|r| r.is_match(name))
    }

    /// Whether to record the topic `name` of type `type_name` (`pkg/msg/Type`).
    pub fn takes(&self, name: &str, type_name: &str) -> bool {
        let chosen = self.all
            || self.topics.contains(name)
            || self.types.contains(type_name)
            || self.regex.as_ref().is_some_and(|r| r.is_match(name));
        chosen && !self.excluded_by_name(name) && !self.exclude_types.contains(type_name)
    }

    /// The topics named on the command line and not excluded by name: those
    /// the recorder subscribes to at once, before discovery, where their type
    /// is known by convoy's convention (the type exclusions apply then).
    pub fn named(&self) -> impl Iterator<Item = &String> {
        self.topics.iter().filter(|t| !self.excluded_by_name(t))
    }

    /// Whether `name` was named on the command line (to say once why it is not recorded).
    pub fn names(&self, name: &str) -> bool {
        self.topics.contains(name)
    }
}

/// Checks a cut of a bag's time, as `convoy play` and `convoy bag convert`
/// take it: `--start-offset` ≥ 0 s, and the cut's length (given as
/// `duration_flag`) > 0 s.
pub fn check_cut(start_offset_secs: f64, duration_flag: &str, duration_secs: Option<f64>) -> Result<()> {
    anyhow::ensure!(
        start_offset_secs.is_finite() && start_offset_secs >= 0.0,
        "--start-offset = {start_offset_secs} is out of range: allowed ≥ 0 s"
    );
    if let Some(d) = duration_secs {
        anyhow::ensure!(d.is_finite() && d > 0.0, "{duration_flag} = {d} is out of range: allowed > 0 s");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    const ODOM: &str = "nav_msgs/msg/Odometry";
    const TWIST: &str = "geometry_msgs/msg/Twist";

    #[test]
    fn topics_are_taken_by_any_choice_and_left_out_by_any_exclusion() {
        let (topics, types) = (strings(&["/robot1/cmd_vel"]), strings(&["nav_msgs/Odometry"]));
        let (ex_topics, ex_types) = (strings(&["/robot2/odom"]), strings(&["tf2_msgs/msg/TFMessage"]));
        let f = TopicFilter::new(&FilterArgs {
            topics: &topics,
            types: &types,
            regex: Some("/diag.*"),
            exclude_topics: &ex_topics,
            exclude_types: &ex_types,
            exclude_regex: Some(".*/robot1/.*"),
            ..FilterArgs::default()
        })
        .expect("valid");
        assert!(f.takes("/robot3/odom", ODOM), "by type");
        assert!(f.takes("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"), "by regex");
        assert!(!f.takes("/robot3/cmd_vel", TWIST), "not chosen");
        assert!(!f.takes("/robot2/odom", ODOM), "excluded by name");
        assert!(!f.takes("/robot1/odom", ODOM), "excluded by regex");
        assert!(!f.takes("/robot1/cmd_vel", TWIST), "named, and excluded by regex: the exclusion wins");
        assert_eq!(f.named().count(), 0);
        // The regex matches whole names only.
        let f = TopicFilter::new(&FilterArgs { regex: Some("/robot1"), ..FilterArgs::default() }).expect("valid");
        assert!(f.takes("/robot1", TWIST) && !f.takes("/robot1/odom", ODOM));
        // --all with exclusions, and with a topic list (which it covers).
        let (topics, ex) = (strings(&["/tf"]), strings(&["/clock"]));
        let all = FilterArgs { all: true, topics: &topics, exclude_topics: &ex, ..FilterArgs::default() };
        let f = TopicFilter::new(&all).expect("valid");
        assert!(f.takes("/robot0/odom", ODOM) && f.takes("/tf", "tf2_msgs/msg/TFMessage"));
        assert!(!f.takes("/clock", "rosgraph_msgs/msg/Clock"));
        let f = TopicFilter::new(&FilterArgs { exclude_types: &strings(&[TWIST]), ..all }).expect("valid");
        assert!(!f.takes("/robot0/cmd_vel", TWIST));
    }

    #[test]
    fn bad_filters_are_refused_naming_the_flag() {
        let refused = |args: FilterArgs, says: &str| {
            let e = format!("{:#}", TopicFilter::new(&args).expect_err(says));
            assert!(e.contains(says), "{e}");
        };
        refused(FilterArgs::default(), "name the topics to record, or pass --all, --regex or --topic-types");
        refused(FilterArgs { regex: Some("(unclosed"), ..FilterArgs::default() }, "--regex \"(unclosed\"");
        refused(FilterArgs { all: true, exclude_regex: Some("*"), ..FilterArgs::default() }, "--exclude-regex");
        let bad = strings(&["Odometry"]);
        refused(FilterArgs { types: &bad, ..FilterArgs::default() }, "--topic-types \"Odometry\": give a message type");
        let bad = strings(&["robot1/odom"]);
        refused(FilterArgs { all: true, exclude_topics: &bad, ..FilterArgs::default() }, "--exclude-topics");
        refused(FilterArgs { topics: &bad, ..FilterArgs::default() }, "give the absolute name");
    }
}
