//! Angles: wrapping differences to (−π, π] and unwrapping a measured angle
//! into a continuous one.

use std::f64::consts::{PI, TAU};

/// Wraps an angle to the half-open interval (−π, π].
///
/// Every difference of two angles in this crate goes through here (notes,
/// item 6): θ_i − σ and θ_{i+1} − θ_i are only meaningful modulo 2π.
#[inline]
pub fn wrap_to_pi(angle_rad: f64) -> f64 {
    // Fast path: most differences are already in range.
    if angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    let wrapped = angle_rad - TAU * ((angle_rad + PI) / TAU).floor();
    // `wrapped` is in [−π, π); move −π to +π to keep the interval half-open on the left.
    if wrapped <= -PI {
        wrapped + TAU
    } else {
        wrapped
    }
}

/// Turns a sequence of wrapped angle samples into a continuous angle.
///
/// Each new sample is taken to differ from the previous one by less than π,
/// which holds when the angle is sampled faster than it can turn half a
/// revolution. Proportional navigation needs this (docs/laws.md).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Unwrapper {
    last_rad: Option<f64>,
}

impl Unwrapper {
    /// An unwrapper that has seen no sample yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds one sample and returns the continuous angle.
    pub fn update(&mut self, sample_rad: f64) -> f64 {
        let next = match self.last_rad {
            None => sample_rad,
            Some(last) => last + wrap_to_pi(sample_rad - last),
        };
        self.last_rad = Some(next);
        next
    }

    /// The last continuous angle, if any sample was seen.
    pub fn last(&self) -> Option<f64> {
        self.last_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_half_open_interval() {
        assert_eq!(wrap_to_pi(0.0), 0.0);
        assert_eq!(wrap_to_pi(PI), PI);
        assert!((wrap_to_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_to_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_to_pi(TAU + 0.5) - 0.5).abs() < 1e-12);
        assert!((wrap_to_pi(-TAU - 0.5) + 0.5).abs() < 1e-12);
        for k in -50..50 {
            let a = wrap_to_pi(0.37 * f64::from(k));
            assert!(a > -PI && a <= PI, "{a}");
        }
    }

    #[test]
    fn unwrapper_follows_a_spinning_angle() {
        let mut u = Unwrapper::new();
        let mut truth = 0.0_f64;
        for _ in 0..1000 {
            truth += 0.3;
            let out = u.update(wrap_to_pi(truth));
            assert!((out - truth).abs() < 1e-9);
        }
    }
}
