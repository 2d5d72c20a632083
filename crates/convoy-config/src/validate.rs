//! Stage two: from the raw launch file to the core's validated parameters.
//! Every check names the key it refuses and the allowed range.

use crate::raw::{
    RawBurst, RawConfig, RawFilter, RawFollowers, RawGains, RawJitter, RawLaw, RawLeader, RawLimits, RawLosNoise,
    RawNetwork, RawNoise, RawProfileKind, RawSpacingPolicy, RawSpeedProfile, RawTopology, RawTrajectory,
};
use crate::{ConfigError, LaunchConfig, Result};
use convoy_core::{
    Burst, ClockParams, CoreError, FilterParams, FollowerParams, Gains, Jitter, Law, LawParams, Limits, LinkParams,
    LosNoise, NetworkParams, NoiseParams, Pose, Segment, SpacingPolicy, SpeedProfile, SpeedStep, Topology, Trajectory,
    DEFAULT_STALE_TIMEOUT_SECS,
};
use std::path::Path;

/// The most robots a launch file may ask for.
pub const MAX_ROBOTS: i64 = 100_000;

struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid { file: self.file.into(), key: key.into(), message: message.into() }
    }

    /// Maps a core error onto the key it came from.
    fn core(&self, prefix: &str, e: CoreError) -> ConfigError {
        match e {
            CoreError::OutOfRange { name, value, allowed } if !value.is_finite() => {
                self.err(format!("{prefix}{name}"), format!("{value} is not a finite number; allowed {allowed}"))
            }
            CoreError::OutOfRange { name, value, allowed } => {
                self.err(format!("{prefix}{name}"), format!("{value} is out of range; allowed {allowed}"))
            }
            other => self.err(prefix.trim_end_matches('.'), other.to_string()),
        }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(key, format!("{v} is not a finite number")))
        }
    }

    fn range(&self, key: &str, v: f64, lo: f64, hi: f64, open_low: bool, allowed: &str) -> Result<f64> {
        let v = self.finite(key, v)?;
        let low_ok = if open_low { v > lo } else { v >= lo };
        if low_ok && v <= hi {
            Ok(v)
        } else {
            Err(self.err(key, format!("{v} is out of range; allowed {allowed}")))
        }
    }

    /// Refuses a key given (`given`: each key and whether it is there) that
    /// the chosen `kind` (`trajectory `circle``, `profile `sine``) does not
    /// take; `prefix` is the section's path.
    fn only_keys(&self, prefix: &str, kind: &str, allowed: &[&str], given: &[(&str, bool)]) -> Result<()> {
        match given.iter().find(|(key, present)| *present && !allowed.contains(key)) {
            None => Ok(()),
            Some((key, _)) => Err(self
                .err(format!("{prefix}{key}"), format!("does not apply to {kind} (its keys: {})", allowed.join(", ")))),
        }
    }

    fn required<T: Copy>(&self, key: &str, v: Option<T>, why: &str) -> Result<T> {
        v.ok_or_else(|| self.err(key, format!("missing: required {why}")))
    }
}

/// Validates a parsed launch file.
pub fn validate(raw: &RawConfig, file: &Path) -> Result<LaunchConfig> {
    let c = Checker { file };
    if raw.name.trim().is_empty() {
        return Err(c.err("name", "must not be empty"));
    }
    let duration_secs = c.range("duration_secs", raw.duration_secs, 0.0, 1.0e6, true, "(0, 1e6] s")?;
    let rate_hz = c.range("rate_hz", raw.rate_hz, 0.0, 10_000.0, true, "(0, 10000] Hz")?;
    if !(2..=MAX_ROBOTS).contains(&raw.robots) {
        return Err(
            c.err("robots", format!("{} is out of range; allowed 2 to {MAX_ROBOTS} (R0 is the leader)", raw.robots))
        );
    }
    let spacing_m = c.range("spacing_m", raw.spacing_m, 0.0, 1000.0, true, "(0, 1000] m")?;
    let transient_secs = match raw.transient_secs {
        Some(t) => c.range("transient_secs", t, 0.0, duration_secs, false, "[0, duration_secs] s")?,
        None => duration_secs / 3.0,
    };
    let initial = Pose::new(
        c.range("initial.x_m", raw.initial.x_m, -1.0e6, 1.0e6, false, "[-1e6, 1e6] m")?,
        c.range("initial.y_m", raw.initial.y_m, -1.0e6, 1.0e6, false, "[-1e6, 1e6] m")?,
        c.range("initial.theta_rad", raw.initial.theta_rad, -1.0e3, 1.0e3, false, "[-1000, 1000] rad")?,
    );
    let leader = leader(&c, &raw.leader)?;
    let leader_speed = match &raw.leader.speed_profile {
        None => SpeedProfile::Constant,
        Some(p) => speed_profile(&c, p, leader.as_ref())?,
    };
    let leader_limits = limits(&c, "leader.limits.", &raw.leader.limits.unwrap_or_default())?;

    let f = &raw.followers;
    let follower_count = (raw.robots - 1) as usize;
    check_overrides(&c, f, raw.robots)?;
    let followers = (1..=follower_count).map(|robot| follower(&c, f, robot, spacing_m)).collect::<Result<Vec<_>>>()?;
    let stale_timeout_secs = match f.stale_timeout_secs {
        Some(t) => c.range("followers.stale_timeout_secs", t, 0.0, 10.0, true, "(0, 10] s")?,
        None => DEFAULT_STALE_TIMEOUT_SECS,
    };
    let network = match &raw.network {
        None => None,
        Some(n) => Some(network(&c, n, follower_count, rate_hz)?),
    };

    Ok(LaunchConfig {
        file: file.into(),
        name: raw.name.clone(),
        description: raw.description.clone(),
        duration_secs,
        rate_hz,
        transient_secs,
        spacing_m,
        seed: raw.seed.unwrap_or(0),
        respawn: raw.respawn.unwrap_or(false),
        respawn_delay_secs: match raw.respawn_delay_secs {
            Some(d) => c.range("respawn_delay_secs", d, 0.0, 60.0, false, "[0, 60] s")?,
            None => 1.0,
        },
        initial,
        leader,
        leader_speed,
        leader_limits,
        followers,
        predict: f.predict.unwrap_or(true),
        min_delay_secs: match f.min_delay_secs {
            Some(d) => c.range("followers.min_delay_secs", d, 0.0, 1.0, false, "[0, 1] s")?,
            None => 0.0,
        },
        clocks_synchronized: clocks_synchronized(&c, f, network.as_ref())?,
        stale_timeout_secs,
        own_from_commands: own_from_commands(&c, f)?,
        network,
    })
}

/// `followers.own_prediction`: whether a follower predicts its own pose
/// from its commands (`commands`) rather than its odometry (`odometry`, the
/// default).
fn own_from_commands(c: &Checker, f: &RawFollowers) -> Result<bool> {
    match f.own_prediction.as_deref() {
        None | Some("odometry") => Ok(false),
        Some("commands") => Ok(true),
        Some(other) => {
            Err(c.err("followers.own_prediction", format!("{other:?} is not allowed; allowed odometry or commands")))
        }
    }
}

/// Refuses a follower override of a robot that is no follower, or of one
/// overridden twice.
fn check_overrides(c: &Checker, f: &RawFollowers, robots: i64) -> Result<()> {
    let mut seen = vec![false; robots as usize];
    for (n, o) in f.overrides.iter().enumerate() {
        let key = format!("followers.overrides[{n}].robot");
        if o.robot < 1 || o.robot >= robots {
            return Err(c.err(key, format!("{} is out of range; allowed 1 to {} (a follower)", o.robot, robots - 1)));
        }
        if std::mem::replace(&mut seen[o.robot as usize], true) {
            return Err(c.err(key, format!("robot {} is overridden twice", o.robot)));
        }
    }
    Ok(())
}

/// Follower `robot`'s parameters: the `followers` section, with its
/// override's keys over it where it has one; errors name the key where it
/// was given (`followers.` or `followers.overrides[N].`).
fn follower(c: &Checker, f: &RawFollowers, robot: usize, spacing_m: f64) -> Result<FollowerParams> {
    let found = f.overrides.iter().enumerate().find(|(_, o)| o.robot as usize == robot);
    let (prefix, law, alpha, k, pn_max, (policy, headway), topology, gains, noise, filter, lim) = match found {
        None => (
            "followers.".to_string(),
            f.law,
            f.alpha_rad,
            f.k,
            f.pn_max_deviation_rad,
            (f.spacing_policy, f.headway_secs),
            (f.topology, f.leader_weight),
            f.gains.unwrap_or_default(),
            f.noise.unwrap_or_default(),
            f.filter.unwrap_or_default(),
            f.limits.unwrap_or_default(),
        ),
        Some((n, o)) => (
            format!("followers.overrides[{n}]."),
            o.law.unwrap_or(f.law),
            o.alpha_rad.or(f.alpha_rad),
            o.k.or(f.k),
            o.pn_max_deviation_rad.or(f.pn_max_deviation_rad),
            (o.spacing_policy.or(f.spacing_policy), o.headway_secs.or(f.headway_secs)),
            (o.topology.or(f.topology), o.leader_weight.or(f.leader_weight)),
            f.gains.unwrap_or_default().merged(&o.gains.unwrap_or_default()),
            f.noise.unwrap_or_default().merged(&o.noise.unwrap_or_default()),
            f.filter.unwrap_or_default().merged(&o.filter.unwrap_or_default()),
            f.limits.unwrap_or_default().merged(&o.limits.unwrap_or_default()),
        ),
    };
    let law = match law {
        RawLaw::VelocityPursuit => Law::VelocityPursuit,
        RawLaw::DeviatedPursuit => Law::DeviatedPursuit {
            alpha_rad: c.required(
                &format!("{prefix}alpha_rad"),
                alpha,
                "for deviated_pursuit, in [-0.17453, 0.17453] rad",
            )?,
        },
        RawLaw::ProportionalNavigation => Law::ProportionalNavigation {
            k: c.required(&format!("{prefix}k"), k, "for proportional_navigation, in (1, 1.1]")?,
        },
    };
    let policy = match policy.unwrap_or(RawSpacingPolicy::ConstantDistance) {
        RawSpacingPolicy::ConstantDistance => SpacingPolicy::ConstantDistance,
        RawSpacingPolicy::TimeHeadway => SpacingPolicy::TimeHeadway {
            headway_secs: c.required(&format!("{prefix}headway_secs"), headway, "for time_headway, in [0, 60] s")?,
        },
    };
    let mut law_params = LawParams {
        law,
        spacing_m,
        gains: gains_of(&gains),
        pn_max_deviation_rad: LawParams::DEFAULT_PN_MAX_DEVIATION_RAD,
        policy,
        topology: topology_of(c, &prefix, topology)?,
    };
    if let Some(m) = pn_max {
        law_params.pn_max_deviation_rad = m;
    }
    law_params.validate().map_err(|e| c.core(&gain_prefix(&prefix, &e), e))?;
    let noise = noise_of(c, &format!("{prefix}noise."), &noise)?;
    let filter = filter_of(c, &format!("{prefix}filter."), &filter, &noise)?;
    let limits = limits(c, &format!("{prefix}limits."), &lim)?;
    Ok(FollowerParams { law: law_params, noise, filter, limits })
}

/// `followers.clocks`: whether the robots' clocks are synchronised, which
/// the network model must not contradict with a follower's clock offset or
/// drift.
fn clocks_synchronized(c: &Checker, f: &RawFollowers, network: Option<&NetworkParams>) -> Result<bool> {
    match f.clocks.as_deref() {
        None | Some("independent") => Ok(false),
        Some("synchronized") => {
            if let Some(k) = network.and_then(|n| {
                n.followers.iter().position(|(_, clock)| clock.offset_secs != 0.0 || clock.drift_ppm != 0.0)
            }) {
                return Err(c.err(
                    "followers.clocks",
                    format!(
                        "synchronized contradicts the network model, which gives follower {}'s clock an offset or drift; allowed independent there",
                        k + 1
                    ),
                ));
            }
            Ok(true)
        }
        Some(other) => {
            Err(c.err("followers.clocks", format!("{other:?} is not allowed; allowed independent or synchronized")))
        }
    }
}

/// One follower's link and clock as the file gives them, shared or
/// overridden, before they are checked; `prefix` is where they stand.
struct RawLink {
    prefix: String,
    latency_secs: Option<f64>,
    jitter_secs: Option<f64>,
    jitter: Option<RawJitter>,
    loss: Option<f64>,
    burst: Option<RawBurst>,
    odom_rate_hz: Option<f64>,
    clock_offset_secs: Option<f64>,
    clock_drift_ppm: Option<f64>,
}

/// Robot `robot`'s link: its override's values where it has them, the shared ones elsewhere.
fn raw_link(n: &RawNetwork, robot: usize) -> RawLink {
    match n.overrides.iter().enumerate().find(|(_, o)| o.robot as usize == robot) {
        None => RawLink {
            prefix: "network.".to_string(),
            latency_secs: n.latency_secs,
            jitter_secs: n.jitter_secs,
            jitter: n.jitter,
            loss: n.loss,
            burst: n.burst,
            odom_rate_hz: n.odom_rate_hz,
            clock_offset_secs: None,
            clock_drift_ppm: None,
        },
        Some((k, o)) => RawLink {
            prefix: format!("network.overrides[{k}]."),
            latency_secs: o.latency_secs.or(n.latency_secs),
            jitter_secs: o.jitter_secs.or(n.jitter_secs),
            jitter: o.jitter.or(n.jitter),
            loss: o.loss.or(n.loss),
            burst: o.burst.or(n.burst),
            odom_rate_hz: o.odom_rate_hz.or(n.odom_rate_hz),
            clock_offset_secs: o.clock_offset_secs,
            clock_drift_ppm: o.clock_drift_ppm,
        },
    }
}

/// A follower's link, checked against its ranges (the odometry rate's
/// bound is the plant's `rate_hz`).
fn link(c: &Checker, raw: &RawLink, rate_hz: f64) -> Result<LinkParams> {
    let key = |k: &str| format!("{}{k}", raw.prefix);
    Ok(LinkParams {
        latency_secs: c.range(&key("latency_secs"), raw.latency_secs.unwrap_or(0.0), 0.0, 10.0, false, "[0, 10] s")?,
        jitter_secs: c.range(&key("jitter_secs"), raw.jitter_secs.unwrap_or(0.0), 0.0, 10.0, false, "[0, 10] s")?,
        jitter: match raw.jitter.unwrap_or(RawJitter::Normal) {
            RawJitter::Normal => Jitter::Normal,
            RawJitter::Uniform => Jitter::Uniform,
        },
        loss: c.range(&key("loss"), raw.loss.unwrap_or(0.0), 0.0, 1.0, false, "[0, 1]")?,
        burst: match raw.burst {
            None => None,
            Some(b) => Some(Burst {
                enter: c.range(&key("burst.enter"), b.enter, 0.0, 1.0, false, "[0, 1]")?,
                leave: c.range(&key("burst.leave"), b.leave, 0.0, 1.0, true, "(0, 1]")?,
                loss: c.range(&key("burst.loss"), b.loss, 0.0, 1.0, false, "[0, 1]")?,
            }),
        },
        odom_rate_hz: match raw.odom_rate_hz {
            None => None,
            Some(r) => {
                Some(c.range(&key("odom_rate_hz"), r, 0.0, rate_hz, true, &format!("(0, {rate_hz}] Hz (rate_hz)"))?)
            }
        },
    })
}

/// A follower's clock, checked against its ranges.
fn clock(c: &Checker, raw: &RawLink) -> Result<ClockParams> {
    let key = |k: &str| format!("{}{k}", raw.prefix);
    Ok(ClockParams {
        offset_secs: c.range(
            &key("clock_offset_secs"),
            raw.clock_offset_secs.unwrap_or(0.0),
            -1.0e6,
            1.0e6,
            false,
            "[-1e6, 1e6] s",
        )?,
        drift_ppm: c.range(
            &key("clock_drift_ppm"),
            raw.clock_drift_ppm.unwrap_or(0.0),
            -1.0e5,
            1.0e5,
            false,
            "[-100000, 100000] ppm",
        )?,
    })
}

/// The network model, resolved to one link and clock per follower.
fn network(c: &Checker, n: &RawNetwork, followers: usize, rate_hz: f64) -> Result<NetworkParams> {
    let mut seen = vec![false; followers + 1];
    for (k, o) in n.overrides.iter().enumerate() {
        let key = format!("network.overrides[{k}].robot");
        if o.robot < 1 || o.robot as usize > followers {
            return Err(c.err(key, format!("{} is out of range; allowed 1 to {followers} (a follower)", o.robot)));
        }
        if std::mem::replace(&mut seen[o.robot as usize], true) {
            return Err(c.err(key, format!("robot {} is overridden twice", o.robot)));
        }
    }
    let mut out = Vec::with_capacity(followers);
    for robot in 1..=followers {
        let raw = raw_link(n, robot);
        out.push((link(c, &raw, rate_hz)?, clock(c, &raw)?));
    }
    Ok(NetworkParams { followers: out })
}

/// Gains live one level down in the file.
fn gain_prefix(prefix: &str, e: &CoreError) -> String {
    match e {
        CoreError::OutOfRange { name, .. } if name.starts_with("k_") => format!("{prefix}gains."),
        CoreError::OutOfRange { name: "spacing_m", .. } => String::new(),
        _ => prefix.to_string(),
    }
}

/// The topology a follower's keys give: `leader_weight` is checked
/// whenever it is given, and used under leader_predecessor.
fn topology_of(c: &Checker, prefix: &str, (topology, weight): (Option<RawTopology>, Option<f64>)) -> Result<Topology> {
    let weight = match weight {
        Some(w) => {
            c.range(&format!("{prefix}leader_weight"), w, 0.0, 1.0, false, "[0, 1] (C₁, the convoy leader's share)")?
        }
        None => Topology::DEFAULT_LEADER_WEIGHT,
    };
    Ok(match topology.unwrap_or(RawTopology::Predecessor) {
        RawTopology::Predecessor => Topology::Predecessor,
        RawTopology::LeaderPredecessor => Topology::LeaderPredecessor { leader_weight: weight },
    })
}

fn gains_of(g: &RawGains) -> Gains {
    Gains {
        k_theta_per_s: g.k_theta_per_s.unwrap_or(Gains::DEFAULT.k_theta_per_s),
        k_r_per_s: g.k_r_per_s.unwrap_or(Gains::DEFAULT.k_r_per_s),
    }
}

fn leader(c: &Checker, l: &RawLeader) -> Result<Option<Trajectory>> {
    let name = match l.trajectory {
        RawTrajectory::Circle => "circle",
        RawTrajectory::Sinusoid => "sinusoid",
        RawTrajectory::Spiral => "spiral",
        RawTrajectory::Segments => "segments",
        RawTrajectory::External => "external",
    };
    let allowed: &[&str] = match l.trajectory {
        RawTrajectory::Circle => &["v_mps", "omega_radps"],
        RawTrajectory::Sinusoid => &["v_mps", "amplitude_rad", "period_secs"],
        RawTrajectory::Spiral => &["v_mps", "curvature_per_m", "curvature_rate_per_s"],
        RawTrajectory::Segments => &["v_mps", "segments"],
        RawTrajectory::External => &[],
    };
    let given = [
        ("v_mps", l.v_mps.is_some()),
        ("omega_radps", l.omega_radps.is_some()),
        ("amplitude_rad", l.amplitude_rad.is_some()),
        ("period_secs", l.period_secs.is_some()),
        ("curvature_per_m", l.curvature_per_m.is_some()),
        ("curvature_rate_per_s", l.curvature_rate_per_s.is_some()),
        ("segments", l.segments.is_some()),
    ];
    c.only_keys("leader.", &format!("trajectory `{name}`"), allowed, &given)?;
    let need = |key: &str, v: Option<f64>| c.required(&format!("leader.{key}"), v, &format!("for trajectory `{name}`"));
    let tr = match l.trajectory {
        RawTrajectory::External => return Ok(None),
        RawTrajectory::Circle => {
            Trajectory::Circle { v_mps: need("v_mps", l.v_mps)?, omega_radps: need("omega_radps", l.omega_radps)? }
        }
        RawTrajectory::Sinusoid => Trajectory::Sinusoid {
            v_mps: need("v_mps", l.v_mps)?,
            amplitude_rad: need("amplitude_rad", l.amplitude_rad)?,
            period_secs: need("period_secs", l.period_secs)?,
        },
        RawTrajectory::Spiral => Trajectory::Spiral {
            v_mps: need("v_mps", l.v_mps)?,
            curvature_per_m: need("curvature_per_m", l.curvature_per_m)?,
            curvature_rate_per_s: need("curvature_rate_per_s", l.curvature_rate_per_s)?,
        },
        RawTrajectory::Segments => {
            let raw = l
                .segments
                .as_ref()
                .ok_or_else(|| c.err("leader.segments", "missing: required for trajectory `segments`"))?;
            let mut segments = Vec::with_capacity(raw.len());
            for (n, s) in raw.iter().enumerate() {
                let key = format!("leader.segments[{n}]");
                let seg = match (s.line_m, s.arc_radius_m, s.arc_angle_rad) {
                    (Some(length_m), None, None) => Segment::Line { length_m },
                    (None, Some(radius_m), Some(angle_rad)) => Segment::Arc { radius_m, angle_rad },
                    _ => return Err(c.err(key, "a segment is either {line_m} or {arc_radius_m, arc_angle_rad}")),
                };
                let one = Trajectory::Segments { v_mps: 1.0, segments: vec![seg] };
                one.validate().map_err(|e| c.core(&format!("{key}."), e))?;
                segments.push(seg);
            }
            Trajectory::Segments { v_mps: need("v_mps", l.v_mps)?, segments }
        }
    };
    tr.validate().map_err(|e| c.core("leader.", e))?;
    Ok(Some(tr))
}

fn speed_profile(c: &Checker, p: &RawSpeedProfile, path: Option<&Trajectory>) -> Result<SpeedProfile> {
    let (name, allowed): (&str, &[&str]) = match p.profile {
        RawProfileKind::Constant => ("constant", &[]),
        RawProfileKind::Sine => ("sine", &["amplitude_mps", "period_secs"]),
        RawProfileKind::Steps => ("steps", &["accel_mps2", "steps"]),
    };
    let given = [
        ("amplitude_mps", p.amplitude_mps.is_some()),
        ("period_secs", p.period_secs.is_some()),
        ("accel_mps2", p.accel_mps2.is_some()),
        ("steps", p.steps.is_some()),
    ];
    c.only_keys("leader.speed_profile.", &format!("profile `{name}`"), allowed, &given)?;
    let need = |key: &str, v: Option<f64>| {
        c.required(&format!("leader.speed_profile.{key}"), v, &format!("for profile `{name}`"))
    };
    let profile = match p.profile {
        RawProfileKind::Constant => return Ok(SpeedProfile::Constant),
        RawProfileKind::Sine => SpeedProfile::Sine {
            amplitude_mps: need("amplitude_mps", p.amplitude_mps)?,
            period_secs: need("period_secs", p.period_secs)?,
        },
        RawProfileKind::Steps => {
            let accel = need("accel_mps2", p.accel_mps2)?;
            let raw = p
                .steps
                .as_ref()
                .ok_or_else(|| c.err("leader.speed_profile.steps", "missing: required for profile `steps`"))?;
            let steps: Vec<SpeedStep> = raw.iter().map(|s| SpeedStep { t_secs: s.t_secs, v_mps: s.v_mps }).collect();
            // The acceleration first, then step by step, to name the step a
            // bad value sits in.
            let v0 = path.map_or(1.0, Trajectory::speed_mps);
            let mut built =
                SpeedProfile::steps(v0, accel, Vec::new()).map_err(|e| c.core("leader.speed_profile.", e))?;
            for n in 0..steps.len() {
                built = SpeedProfile::steps(v0, accel, steps[..=n].to_vec())
                    .map_err(|e| c.core(&format!("leader.speed_profile.steps[{n}]."), e))?;
            }
            built
        }
    };
    let Some(path) = path else {
        return Err(c.err("leader.speed_profile", "applies to a scripted trajectory, not `external`"));
    };
    profile.validate(path.speed_mps()).map_err(|e| match e {
        CoreError::OutOfRange { name: "v_mps", .. } => c.core("leader.", e),
        e => c.core("leader.speed_profile.", e),
    })?;
    Ok(profile)
}

fn noise_of(c: &Checker, prefix: &str, n: &RawNoise) -> Result<NoiseParams> {
    let kind = n.los.unwrap_or(RawLosNoise::None);
    let key = |k: &str| format!("{prefix}{k}");
    let los = match kind {
        RawLosNoise::None => {
            for (k, v) in [("los_std_rad", n.los_std_rad), ("los_factor", n.los_factor)] {
                if v.is_some() {
                    return Err(c.err(key(k), "given but `los` is none; set `los: random` or `los: proportional`"));
                }
            }
            LosNoise::None
        }
        RawLosNoise::Random => LosNoise::Random {
            std_rad: c.range(
                &key("los_std_rad"),
                c.required(&key("los_std_rad"), n.los_std_rad, "for `los: random`")?,
                0.0,
                1.0,
                false,
                "[0, 1] rad",
            )?,
        },
        RawLosNoise::Proportional => LosNoise::Proportional {
            factor: c.range(
                &key("los_factor"),
                c.required(&key("los_factor"), n.los_factor, "for `los: proportional`")?,
                -1.0,
                1.0,
                false,
                "[-1, 1]",
            )?,
        },
    };
    Ok(NoiseParams {
        los,
        speed_std_mps: c.range(
            &key("speed_std_mps"),
            n.speed_std_mps.unwrap_or(0.0),
            0.0,
            10.0,
            false,
            "[0, 10] m/s",
        )?,
        heading_std_rad: c.range(
            &key("heading_std_rad"),
            n.heading_std_rad.unwrap_or(0.0),
            0.0,
            1.0,
            false,
            "[0, 1] rad",
        )?,
    })
}

fn filter_of(c: &Checker, prefix: &str, f: &RawFilter, noise: &NoiseParams) -> Result<Option<FilterParams>> {
    if !f.enabled.unwrap_or(false) {
        return Ok(None);
    }
    let mut p = FilterParams::for_noise(noise);
    if let Some(q) = f.process_noise_m2ps3 {
        p.process_noise_m2ps3 = q;
    }
    if let Some(r) = f.range_std_m {
        p.range_std_m = r;
    }
    p.validate().map_err(|e| c.core(prefix, e))?;
    Ok(Some(p))
}

fn limits(c: &Checker, prefix: &str, l: &RawLimits) -> Result<Limits> {
    let one = |k: &str, v: Option<f64>, hi: f64, allowed: &str| -> Result<f64> {
        match v {
            None => Ok(f64::INFINITY),
            Some(v) => c.range(&format!("{prefix}{k}"), v, 0.0, hi, true, allowed),
        }
    };
    Ok(Limits {
        v_max_mps: one("v_max_mps", l.v_max_mps, 100.0, "(0, 100] m/s")?,
        omega_max_radps: one("omega_max_radps", l.omega_max_radps, 100.0, "(0, 100] rad/s")?,
        accel_max_mps2: one("accel_max_mps2", l.accel_max_mps2, 1000.0, "(0, 1000] m/s²")?,
        angular_accel_max_radps2: one(
            "angular_accel_max_radps2",
            l.angular_accel_max_radps2,
            1000.0,
            "(0, 1000] rad/s²",
        )?,
    })
}
