//! The errors of the core.

use thiserror::Error;

/// Everything the core can refuse.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreError {
    /// A parameter is outside its allowed range or is not finite.
    #[error("{name} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// The parameter's name, with its unit.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// The follower sits on its leader: the line of sight is undefined.
    #[error("range to the leader is {range_m} m, below {min_m} m: the line of sight is undefined")]
    RangeTooSmall {
        /// The measured range, metres.
        range_m: f64,
        /// The smallest usable range, metres.
        min_m: f64,
    },
    /// Proportional navigation's deviation M(σ − σ₀) grew past its limit, so
    /// cos(M(σ − σ₀)) in (61) is about to get small (docs/laws.md).
    #[error(
        "proportional navigation: deviation M·(σ − σ₀) = {deviation_rad:.4} rad exceeds the limit \
         {limit_rad:.4} rad (the line of sight has turned {turned_rad:.3} rad since the start); \
         use a smaller K, a shorter run, or pursuit for a convoy that keeps turning"
    )]
    PnDeviationExceeded {
        /// The current deviation M(σ − σ₀), radians.
        deviation_rad: f64,
        /// The configured limit, radians.
        limit_rad: f64,
        /// How far the line of sight has turned since the law started, radians.
        turned_rad: f64,
    },
    /// A follower's law failed during a run.
    #[error("follower R{robot} at t = {time_secs:.3} s: {source}")]
    InFollower {
        /// The follower's index.
        robot: usize,
        /// When, seconds.
        time_secs: f64,
        /// What went wrong.
        source: Box<CoreError>,
    },
    /// A measurement reached the core with a non-finite value.
    #[error("{what} is not finite")]
    NonFinite {
        /// What was not finite.
        what: &'static str,
    },
}

/// The core's result type.
pub type Result<T, E = CoreError> = std::result::Result<T, E>;

/// Checks that `value` is finite and within `[lo, hi]` (or `(lo, hi]` when
/// `open_low`), naming the parameter in the error.
pub(crate) fn check_range(
    name: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    open_low: bool,
    allowed: &'static str,
) -> Result<f64> {
    let low_ok = if open_low { value > lo } else { value >= lo };
    if value.is_finite() && low_ok && value <= hi {
        Ok(value)
    } else {
        Err(CoreError::OutOfRange { name, value, allowed })
    }
}
