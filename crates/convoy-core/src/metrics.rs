//! Per-follower metrics of a convoy run: spacing error, heading error, path
//! error and, on circles, the steady-state radius next to its closed form.
//!
//! The accumulator takes one sample of every robot per step, so it serves the
//! offline simulator and, later, a recorded run alike.

use crate::angle::wrap_to_pi;
use crate::law::spacing_error_m;
use crate::unicycle::{Command, Pose};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// One robot at one instant: where it is and what it applied.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RobotSample {
    /// Its pose.
    pub pose: Pose,
    /// The command applied from this instant on (after limits).
    pub command: Command,
    /// Whether the limits clamped the requested command.
    pub saturated: bool,
}

/// What the metrics need to know of the run.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    /// d, metres.
    pub spacing_m: f64,
    /// Samples before this time are the transient and are not counted, seconds.
    pub transient_secs: f64,
    /// On a circle, the leader's radius |v/ω| and turn rate ω, rad/s (its
    /// sign is the turn direction).
    pub leader_circle: Option<(f64, f64)>,
    /// Each follower's time headway h, seconds (0 at constant distance): its
    /// spacing error is r − (d + h·v), v its own speed.
    pub headways_secs: Vec<f64>,
    /// Each follower's C₁/k_r, seconds: how far the convoy leader's speed
    /// fed forward moves its steady range (0 when it hears its predecessor
    /// alone): r = d + h·v + (C₁/k_r)(v − v₀). Empty: 0 for every follower.
    pub leader_feed_forward_secs: Vec<f64>,
    /// The frequency at which the leader's speed is driven (a sine speed
    /// profile), Hz: each follower's gain at it is measured. `None`: none.
    pub excitation_hz: Option<f64>,
    /// Each follower's deviation from the line of sight if it is a pursuit
    /// (0 or α), `None` for proportional navigation: the closed-form radius
    /// exists only for pursuits.
    pub pursuit_deviations_rad: Vec<Option<f64>>,
    /// The law names, one per follower, for the report.
    pub law_names: Vec<&'static str>,
    /// Where the robots started (the path is taken to include the line behind).
    pub initial: Vec<Pose>,
}

/// The metrics of one follower.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FollowerMetrics {
    /// The follower's index i (its leader is i − 1).
    pub robot: usize,
    /// Its law.
    pub law: &'static str,
    /// RMS of the spacing error e = r − (d + h·v) after the transient
    /// (r − d at constant distance), metres.
    pub spacing_error_rms_m: f64,
    /// Largest |e| after the transient, metres: the L∞ norm of the spacing
    /// error.
    pub spacing_error_max_m: f64,
    /// The L2 norm of e after the transient, √Σe² over every sample, metres
    /// (the string-stability measure).
    pub spacing_error_l2_m: f64,
    /// The median of |e| after the transient, metres, to within 0.5 % (or
    /// 0.5 µm below 1 µm): the steady spacing error, which a disturbance
    /// that lasts less than half the window (a stalled host, a burst of
    /// loss) barely moves, where the RMS and the maximum count it whole.
    pub spacing_error_median_m: f64,
    /// The follower's largest |v| over the whole run, m/s.
    pub peak_speed_mps: f64,
    /// Its closest approach to its predecessor over the whole run, metres.
    pub min_gap_m: f64,
    /// Under a sine speed profile, |Γ(jω)| of speed: the amplitude of this
    /// follower's speed at the profile's frequency over its predecessor's,
    /// after the transient. `null` without a sine.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_gain: Option<f64>,
    /// Likewise for the spacing error, over its predecessor's (from R₂ on).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spacing_gain: Option<f64>,
    /// RMS of wrap(θ_i − θ_{i−1}) after the transient, radians.
    pub heading_error_rms_rad: f64,
    /// Largest |wrap(θ_i − θ_{i−1})| after the transient, radians.
    pub heading_error_max_rad: f64,
    /// RMS distance from the follower to its leader's travelled path, metres.
    pub path_error_rms_m: f64,
    /// Largest such distance, metres.
    pub path_error_max_m: f64,
    /// On circles, the radius of the circle fitted to the follower's path
    /// after the transient, metres.
    pub steady_state_radius_m: Option<f64>,
    /// On circles under pursuit, the closed-form steady radius (docs/string-stability.md),
    /// metres.
    pub closed_form_radius_m: Option<f64>,
    /// Commands the limits clamped, over the whole run.
    pub saturated_commands: u64,
    /// Samples counted after the transient.
    pub samples: u64,
    /// Gaps in this follower's data (a recording's topics going quiet).
    pub gaps: u64,
    /// Their total length, seconds.
    pub gap_secs: f64,
}

/// A stretch of time in which a topic delivered nothing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Gap {
    /// The topic (or source) that went quiet.
    pub topic: String,
    /// When the gap began, seconds from the start of the run.
    pub start_secs: f64,
    /// How long it lasted, seconds.
    pub duration_secs: f64,
}

/// Strict L2 and L∞ string stability of the spacing error (Ploeg, van de
/// Wouw and Nijmeijer, IEEE TCST 22(2), 2014): ‖e_i‖ ≤ ‖e_{i−1}‖ for every
/// follower, the error shrinking down the convoy.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StringStability {
    /// ‖e_i‖₂ / ‖e_{i−1}‖₂ for followers 2 … N−1, in order; `null` where
    /// both norms are zero.
    pub l2_ratios: Vec<Option<f64>>,
    /// ‖e_i‖∞ / ‖e_{i−1}‖∞ likewise.
    pub linf_ratios: Vec<Option<f64>>,
    /// ‖e_{N−1}‖₂ / ‖e_1‖₂; `null` where both are zero.
    pub head_to_tail_l2: Option<f64>,
    /// Every ratio of both norms is at most 1 (and no error appears behind
    /// a follower whose error is zero).
    pub strictly_stable: bool,
}

impl StringStability {
    /// The measure over `followers` (R₁ first).
    pub fn of(followers: &[FollowerMetrics]) -> Self {
        let mut stable = true;
        let mut ratio = |a: f64, b: f64| -> Option<f64> {
            if b > 0.0 {
                let r = a / b;
                stable &= r <= 1.0;
                Some(r)
            } else {
                // Nothing ahead to amplify: stable only if nothing appears.
                stable &= a == 0.0;
                None
            }
        };
        let l2_ratios = followers.windows(2).map(|w| ratio(w[1].spacing_error_l2_m, w[0].spacing_error_l2_m)).collect();
        let linf_ratios =
            followers.windows(2).map(|w| ratio(w[1].spacing_error_max_m, w[0].spacing_error_max_m)).collect();
        let head_to_tail_l2 = match (followers.first(), followers.last()) {
            (Some(h), Some(t)) if h.spacing_error_l2_m > 0.0 => Some(t.spacing_error_l2_m / h.spacing_error_l2_m),
            _ => None,
        };
        Self { l2_ratios, linf_ratios, head_to_tail_l2, strictly_stable: stable }
    }

    /// The largest L2 ratio, if any is defined.
    pub fn worst_l2_ratio(&self) -> Option<f64> {
        self.l2_ratios.iter().flatten().copied().reduce(f64::max)
    }
}

/// metrics.json: the one schema that `convoy sim`, `convoy launch --out` and
/// `convoy analyze` write.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MetricsFile {
    /// The launch file's `name`.
    pub name: String,
    /// The launch file's path.
    pub config: String,
    /// Where the data came from (`convoy sim`, `convoy launch`, `bag DIR`, `trajectory FILE`).
    pub source: String,
    /// Robots, leader included.
    pub robots: usize,
    /// The plant's rate, Hz.
    pub rate_hz: f64,
    /// The time the sample sets span, seconds.
    pub duration_secs: f64,
    /// Samples before this are not counted, seconds.
    pub transient_secs: f64,
    /// d, metres.
    pub spacing_m: f64,
    /// The noise seed.
    pub seed: u64,
    /// The leader's trajectory.
    pub leader: String,
    /// Complete sample sets (every robot at one stamp).
    pub samples: u64,
    /// Per follower, R₁ first.
    pub followers: Vec<FollowerMetrics>,
    /// String stability over the metrics window.
    pub string_stability: StringStability,
    /// Gaps in the data.
    pub gaps: Vec<Gap>,
    /// The report's figures (empty outside `convoy analyze`).
    pub figures: Vec<String>,
}

/// The closed-form steady radius of a pursuer under a time headway
/// `headway_secs` whose leader circles at `leader_radius_m`, the whole convoy
/// turning at `turn_rate_radps`. In the steady state every robot circles the
/// same centre at the same rate Ω; the follower at c₁ aims α off the line of
/// sight to its leader at c₀, which closes the triangle
/// c₀² = c₁² + r² + 2 s c₁ r sin α, with r = d + h|Ω|c₁ its range. That is a
/// quadratic in c₁; its positive root is returned. h = 0 gives
/// [`pursuit_circle_radius_m`] exactly. `None` when the circle is too small.
///
/// Any range linear in the follower's radius, r = d' + h'|Ω|c₁, closes the
/// same triangle: under leader information the steady range is
/// r = d + h|Ω|c₁ + (C₁/k_r)(|Ω|c₁ − v₀), so d' = d − (C₁/k_r)v₀ and
/// h' = h + C₁/k_r (docs/string-stability.md).
pub fn pursuit_headway_circle_radius_m(
    leader_radius_m: f64,
    turn_rate_radps: f64,
    alpha_rad: f64,
    spacing_m: f64,
    headway_secs: f64,
) -> Option<f64> {
    let s = turn_rate_radps.signum();
    if headway_secs == 0.0 {
        return pursuit_circle_radius_m(leader_radius_m, s, alpha_rad, spacing_m);
    }
    let (d, hw, sin_a) = (spacing_m, headway_secs * turn_rate_radps.abs(), s * alpha_rad.sin());
    let a = 1.0 + hw * hw + 2.0 * sin_a * hw;
    let half_b = d * (hw + sin_a);
    let c = d * d - leader_radius_m * leader_radius_m;
    let disc = half_b * half_b - a * c;
    (disc >= 0.0 && a > 0.0).then(|| (-half_b + disc.sqrt()) / a).filter(|r| *r > 0.0)
}

/// The closed-form steady radius of a pursuer whose leader circles at
/// `leader_radius_m`: c₁ = −s d sin α + √(d² sin²α + c₀² − d²), with s the
/// turn direction. α = 0 gives √(c₀² − d²) (docs/laws.md); α = −s·asin(d/2c₀)
/// gives c₀ (docs/laws.md). `None` when the circle is too small for d.
pub fn pursuit_circle_radius_m(leader_radius_m: f64, turn_sign: f64, alpha_rad: f64, spacing_m: f64) -> Option<f64> {
    let d = spacing_m;
    let b = turn_sign * d * alpha_rad.sin();
    let disc = b * b + leader_radius_m * leader_radius_m - d * d;
    (disc >= 0.0).then(|| -b + disc.sqrt())
}

/// Linear least squares in three unknowns, one row at a time: the normal
/// equations AᵀA x = Aᵀb, accumulated.
#[derive(Debug, Clone, Default)]
struct LeastSquares3 {
    ata: Matrix3<f64>,
    atb: Vector3<f64>,
}

impl LeastSquares3 {
    fn push(&mut self, row: Vector3<f64>, b: f64) {
        self.ata += row * row.transpose();
        self.atb += row * b;
    }
    fn solve(&self) -> Option<Vector3<f64>> {
        self.ata.lu().solve(&self.atb)
    }
}

/// A least-squares fit of x(t) ≈ a + b cos ωt + c sin ωt, for the amplitude
/// √(b² + c²) at ω whatever the window's length (no leakage from the mean).
#[derive(Debug, Clone, Default)]
struct SineFit(LeastSquares3);

impl SineFit {
    fn push(&mut self, (cos, sin): (f64, f64), x: f64) {
        self.0.push(Vector3::new(1.0, cos, sin), x);
    }
    fn amplitude(&self) -> Option<f64> {
        let sol = self.0.solve()?;
        let a = sol[1].hypot(sol[2]);
        a.is_finite().then_some(a)
    }
}

/// The median of |x| over a stream, in memory that does not grow with the
/// stream (a live monitor runs for hours): a histogram of |x| whose bins
/// below 1 µm are one, and above it grow by 1 % each, up to 10⁶. The median
/// is the geometric middle of its bin: within 0.5 % of the exact one (half
/// a bin), or 0.5 µm below 1 µm.
#[derive(Debug, Clone, Default)]
struct AbsMedian {
    /// Samples per bin, up to the highest bin a sample reached.
    counts: Vec<u32>,
}

impl AbsMedian {
    const FLOOR: f64 = 1e-6;
    const GROWTH: f64 = 1.01;
    /// Bin 0 below `FLOOR`; bin k ≥ 1 from FLOOR·GROWTH^(k−1) to FLOOR·GROWTH^k; the last one above 10⁶.
    const BINS: usize = 2779;

    fn push(&mut self, x: f64) {
        let a = x.abs();
        let k = if a < Self::FLOOR {
            0
        } else {
            let above = (a / Self::FLOOR).ln() / Self::GROWTH.ln();
            // Beyond the last bin, and NaN, count in the last one.
            if above < (Self::BINS - 2) as f64 {
                above as usize + 1
            } else {
                Self::BINS - 1
            }
        };
        if self.counts.len() <= k {
            self.counts.resize(k + 1, 0);
        }
        self.counts[k] = self.counts[k].saturating_add(1);
    }

    /// How many samples it holds.
    fn len(&self) -> u64 {
        self.counts.iter().map(|&c| u64::from(c)).sum()
    }

    /// The lower median (the ⌈n/2⌉-th smallest |x|), 0 without samples.
    fn median(&self) -> f64 {
        let rank = self.len().div_ceil(2);
        let mut seen = 0u64;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= rank && c > 0 {
                return if k == 0 { 0.5 * Self::FLOOR } else { Self::FLOOR * Self::GROWTH.powf(k as f64 - 0.5) };
            }
        }
        0.0
    }
}

#[derive(Debug, Clone, Default)]
struct Sums {
    sq: f64,
    max: f64,
    n: u64,
}

impl Sums {
    fn push(&mut self, e: f64) {
        self.sq += e * e;
        self.max = self.max.max(e.abs());
        self.n += 1;
    }
    fn l2(&self) -> f64 {
        self.sq.sqrt()
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sq / self.n as f64).sqrt()
        }
    }
}

/// A least-squares (Kåsa) circle fit, in coordinates relative to the first point.
#[derive(Debug, Clone, Default)]
struct CircleFit {
    origin: Option<(f64, f64)>,
    fit: LeastSquares3,
}

impl CircleFit {
    fn push(&mut self, x: f64, y: f64) {
        let (ox, oy) = *self.origin.get_or_insert((x, y));
        let (x, y) = (x - ox, y - oy);
        self.fit.push(Vector3::new(x, y, 1.0), -(x * x + y * y));
    }
    fn radius(&self) -> Option<f64> {
        let sol = self.fit.solve()?;
        let (dc, ec, fc) = (sol[0], sol[1], sol[2]);
        let r2 = 0.25 * (dc * dc + ec * ec) - fc;
        (r2 > 0.0 && r2.is_finite()).then(|| r2.sqrt())
    }
}

/// A robot's travelled path, thinned to points at least `min_step_m` apart,
/// and the distance from a point to its most recent `window_m` metres.
///
/// That distance is the minimum over about a thousand segments (20 spacings
/// at a hundredth of a spacing each, or one per step), for every follower on
/// every step. So the segments are kept in blocks of [`PathHistory::BLOCK`],
/// and the blocks in groups of [`PathHistory::GROUP`], each with a ball that
/// holds all its points: a ball farther than the best segment so far cannot
/// hold a nearer one, and is skipped with everything in it. The search starts
/// from the block that was nearest last time, so nearly every ball is
/// skipped. Balls are compared in squared distances, and a segment is
/// measured exactly only where it may be the nearest, so the result is the
/// same minimum, bit for bit, that a scan of every segment finds.
///
/// The path behind the window can never be in a later window (the walk back
/// starts from the newest point, and the path only grows), so it is dropped,
/// whole groups at a time: the memory is a window's, however long the run.
#[derive(Debug, Clone)]
struct PathHistory {
    points: Vec<(f64, f64)>,
    /// `walked[k]`: the path's length from its start to `points[k]`.
    walked: Vec<f64>,
    /// Block j holds segments jB … jB + B − 1, that is points jB … (j + 1)B.
    blocks: Vec<Ball>,
    /// Group g holds blocks gG … gG + G − 1.
    groups: Vec<Ball>,
    /// The block of the nearest segment last time.
    cursor: usize,
    /// Where the window began last time: the first point whose walked
    /// length is not below `beyond` (see [`PathHistory::distance`]).
    split: usize,
    min_step_m: f64,
    window_m: f64,
}

/// A ball that holds every point of a block or group: its centre (the first
/// point while it grows), and the farthest point's distance from it.
#[derive(Debug, Clone, Copy)]
struct Ball {
    x: f64,
    y: f64,
    r2: f64,
    r: f64,
}

impl Ball {
    fn at((x, y): (f64, f64)) -> Self {
        Self { x, y, r2: 0.0, r: 0.0 }
    }

    /// A ball about the middle of `points`' bounding box: about half the
    /// radius of one about an end, so that fewer balls near a query pass.
    fn around(points: &[(f64, f64)]) -> Self {
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for &(x, y) in points {
            (lo, hi) = ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y)));
        }
        let mut ball = Self::at((0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1)));
        points.iter().for_each(|&p| ball.grow(p));
        ball
    }

    fn grow(&mut self, (x, y): (f64, f64)) {
        let (dx, dy) = (x - self.x, y - self.y);
        let d2 = dx * dx + dy * dy;
        if d2 > self.r2 {
            (self.r2, self.r) = (d2, d2.sqrt());
        }
    }

    /// Whether a point of the ball may be within `best` of (x, y). The 1e-9 m
    /// of slack is far more than rounding can take from a distance, so a ball
    /// that holds the minimum never looks farther.
    fn may_hold(&self, x: f64, y: f64, best: f64) -> bool {
        let (dx, dy) = (x - self.x, y - self.y);
        let reach = best + self.r + 1e-9;
        dx * dx + dy * dy <= reach * reach
    }
}

impl PathHistory {
    /// Segments per block.
    const BLOCK: usize = 16;
    /// Blocks per group.
    const GROUP: usize = 16;
    /// Points per group.
    const GROUP_POINTS: usize = Self::BLOCK * Self::GROUP;

    fn new(start: (f64, f64), min_step_m: f64, window_m: f64) -> Self {
        let mut p = Self {
            points: Vec::new(),
            walked: Vec::new(),
            blocks: Vec::new(),
            groups: Vec::new(),
            cursor: 0,
            split: 0,
            min_step_m,
            window_m,
        };
        p.append(start);
        p
    }

    fn push(&mut self, x: f64, y: f64) {
        let Some(&(lx, ly)) = self.points.last() else { return self.append((x, y)) };
        // Squared lengths decide all but a sliver around the step, where the
        // exact length does (so the same points are kept as by it alone).
        let (dx, dy) = (x - lx, y - ly);
        let (d2, step2) = (dx * dx + dy * dy, self.min_step_m * self.min_step_m);
        let short = if (d2 - step2).abs() > 1e-12 * step2 { d2 < step2 } else { dx.hypot(dy) < self.min_step_m };
        if !short {
            self.append((x, y));
        }
    }

    fn append(&mut self, p: (f64, f64)) {
        let n = self.points.len();
        let walked = match self.points.last() {
            Some(&(lx, ly)) => self.walked[n - 1] + (p.0 - lx).hypot(p.1 - ly),
            None => 0.0,
        };
        if n > 0 {
            // p ends segment n − 1.
            self.blocks[(n - 1) / Self::BLOCK].grow(p);
            self.groups[(n - 1) / Self::GROUP_POINTS].grow(p);
        }
        self.points.push(p);
        self.walked.push(walked);
        if n.is_multiple_of(Self::BLOCK) {
            // p completes the block before (whose ball then shrinks to fit)
            // and starts the next.
            if let Some(j) = (n / Self::BLOCK).checked_sub(1) {
                self.blocks[j] = Ball::around(&self.points[j * Self::BLOCK..=n]);
            }
            self.blocks.push(Ball::at(p));
        }
        if n.is_multiple_of(Self::GROUP_POINTS) {
            if let Some(g) = (n / Self::GROUP_POINTS).checked_sub(1) {
                self.groups[g] = Ball::around(&self.points[g * Self::GROUP_POINTS..=n]);
            }
            self.groups.push(Ball::at(p));
            self.drop_behind();
        }
    }

    /// Drops the groups of points that no window can reach again: every walk back from now on passes the window's
    /// length at or after the newest point whose walked length is below the
    /// newest point's minus `window_m`.
    fn drop_behind(&mut self) {
        let Some(&newest) = self.walked.last() else { return };
        let dead = self.walked.partition_point(|&w| w < newest - self.window_m).saturating_sub(1);
        let groups = dead / Self::GROUP_POINTS;
        if groups == 0 {
            return;
        }
        self.points.drain(..groups * Self::GROUP_POINTS);
        self.walked.drain(..groups * Self::GROUP_POINTS);
        self.blocks.drain(..groups * Self::GROUP);
        self.groups.drain(..groups);
        self.cursor = self.cursor.saturating_sub(groups * Self::GROUP);
        self.split = self.split.saturating_sub(groups * Self::GROUP_POINTS);
    }

    /// Distance from (x, y) to the path's most recent `window_m` metres,
    /// from `head` (where the robot is now) back: every segment up to and
    /// including the one that takes the walk back past `window_m`.
    ///
    /// Candidates are compared by squared distance; the exact distance (a
    /// `hypot`, many times dearer) is taken only of those that may be the
    /// nearest, usually one.
    fn distance(&mut self, x: f64, y: f64, head: (f64, f64)) -> f64 {
        let q = (x, y);
        let mut best = f64::INFINITY;
        let (hx, hy) = (x - head.0, y - head.1);
        let Some(&newest) = self.points.last() else { return hx.hypot(hy) };
        let last = self.points.len() - 1;
        // The walk back passes `window_m` at the newest point whose walked
        // length is below `beyond`; segments from there on count. The square
        // root stands in for the exact length unless a walked length lies
        // so close to `beyond` that the two could disagree.
        let beyond_at = |to_newest: f64| self.walked[last] + to_newest - self.window_m;
        let (nx, ny) = (head.0 - newest.0, head.1 - newest.1);
        let mut beyond = beyond_at((nx * nx + ny * ny).sqrt());
        let mut split = self.split_from(self.split, beyond);
        let close = |k: usize| self.walked.get(k).is_some_and(|w| (w - beyond).abs() <= 1e-9 * (1.0 + w.abs()));
        if close(split) || split.checked_sub(1).is_some_and(close) {
            beyond = beyond_at(nx.hypot(ny));
            split = self.split_from(split, beyond);
        }
        self.split = split;
        let first = split.saturating_sub(1);
        let blocks = (first < last).then(|| (first / Self::BLOCK, (last - 1) / Self::BLOCK));
        // The block nearest last time first, for a small best early.
        let cursor = blocks.map_or(0, |(lo, hi)| self.cursor.clamp(lo, hi));
        let mut nearest = cursor;
        if blocks.is_some() && self.scan(cursor, first, last, q, &mut best) {
            nearest = cursor;
        }
        consider(hx * hx + hy * hy, || hx.hypot(hy), &mut best);
        consider(point_segment_distance_sq(q, newest, head), || point_segment_distance(q, newest, head), &mut best);
        if let Some((lo_block, hi_block)) = blocks {
            for g in (lo_block / Self::GROUP..=hi_block / Self::GROUP).rev() {
                if !self.groups[g].may_hold(x, y, best) {
                    continue;
                }
                let blocks = (g * Self::GROUP).max(lo_block)..((g + 1) * Self::GROUP).min(hi_block + 1);
                for j in blocks.rev().filter(|&j| j != cursor) {
                    if self.scan(j, first, last, q, &mut best) {
                        nearest = j;
                    }
                }
            }
            self.cursor = nearest;
        }
        best
    }

    /// The first point whose walked length is not below `beyond` (what
    /// `partition_point` finds), walked to from `from`: the window moves on
    /// about a point per step, so this is a step or two, where a binary
    /// search would touch a dozen places of a long path.
    fn split_from(&self, from: usize, beyond: f64) -> usize {
        let w = &self.walked;
        let mut k = from.min(w.len());
        while k < w.len() && w[k] < beyond {
            k += 1;
        }
        while k > 0 && w[k - 1] >= beyond {
            k -= 1;
        }
        k
    }

    /// Lowers `best` to the nearest of block j's segments from `first` to
    /// `last` if one is nearer; whether one was.
    fn scan(&self, j: usize, first: usize, last: usize, q: (f64, f64), best: &mut f64) -> bool {
        if !self.blocks[j].may_hold(q.0, q.1, *best) {
            return false;
        }
        let from = (j * Self::BLOCK).max(first);
        let to = ((j + 1) * Self::BLOCK).min(last);
        let mut squares = [0.0; Self::BLOCK];
        let mut least = f64::INFINITY;
        for (sq, k) in squares.iter_mut().zip(from..to) {
            *sq = point_segment_distance_sq(q, self.points[k], self.points[k + 1]);
            least = least.min(*sq);
        }
        // Rounding moves a square by far less than this: whichever segment
        // is exactly nearest is among those within it of the least square.
        let near = least * (1.0 + 1e-12) + f64::MIN_POSITIVE;
        let mut found = false;
        for (&sq, k) in squares.iter().zip(from..to) {
            if sq <= near {
                let (a, b) = (self.points[k], self.points[k + 1]);
                found |= consider(sq, || point_segment_distance(q, a, b), best);
            }
        }
        found
    }
}

/// Lowers `best` to a candidate's exact distance if it is nearer, where its
/// squared distance `d2` says it may be; whether it was.
fn consider(d2: f64, exact: impl FnOnce() -> f64, best: &mut f64) -> bool {
    // The 1e-9 m of slack is far more than rounding moves a square root.
    let near = *best + 1e-9;
    if d2 > near * near {
        return false;
    }
    let d = exact();
    let nearer = d < *best;
    if nearer {
        *best = d;
    }
    nearer
}

/// The foot of q on the segment ab: the vector from it to q.
fn from_segment(q: (f64, f64), a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let (abx, aby) = (b.0 - a.0, b.1 - a.1);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 { (((q.0 - a.0) * abx + (q.1 - a.1) * aby) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (q.0 - a.0 - t * abx, q.1 - a.1 - t * aby)
}

fn point_segment_distance(q: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ex, ey) = from_segment(q, a, b);
    ex.hypot(ey)
}

fn point_segment_distance_sq(q: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ex, ey) = from_segment(q, a, b);
    ex * ex + ey * ey
}

#[derive(Debug, Clone)]
struct FollowerAccum {
    spacing: Sums,
    spacing_median: AbsMedian,
    heading: Sums,
    path: Sums,
    circle: CircleFit,
    saturated: u64,
    peak_speed_mps: f64,
    min_gap_m: f64,
    speed_fit: SineFit,
    spacing_fit: SineFit,
}

impl Default for FollowerAccum {
    fn default() -> Self {
        Self {
            spacing: Sums::default(),
            spacing_median: AbsMedian::default(),
            heading: Sums::default(),
            path: Sums::default(),
            circle: CircleFit::default(),
            saturated: 0,
            peak_speed_mps: 0.0,
            min_gap_m: f64::INFINITY,
            speed_fit: SineFit::default(),
            spacing_fit: SineFit::default(),
        }
    }
}

/// Collects the metrics of a run, one step at a time.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    config: MetricsConfig,
    paths: Vec<PathHistory>,
    followers: Vec<FollowerAccum>,
    /// The leader's speed at the excitation frequency.
    leader_fit: SineFit,
}

impl MetricsAccumulator {
    /// How far back along the leader's path the path error looks, in spacings.
    const WINDOW_SPACINGS: f64 = 20.0;

    /// An accumulator for a convoy of `config.initial.len()` robots.
    pub fn new(config: MetricsConfig) -> Self {
        let n = config.initial.len();
        let min_step_m = config.spacing_m / 100.0;
        let window_m = Self::WINDOW_SPACINGS * config.spacing_m;
        let behind = config.spacing_m * n as f64;
        let paths = config
            .initial
            .iter()
            .map(|p| {
                let (s, c) = p.theta_rad.sin_cos();
                PathHistory::new((p.x_m - behind * c, p.y_m - behind * s), min_step_m, window_m)
            })
            .collect();
        Self {
            paths,
            followers: vec![FollowerAccum::default(); n.saturating_sub(1)],
            leader_fit: SineFit::default(),
            config,
        }
    }

    /// Takes every robot's sample at `t_secs`, leader first.
    pub fn push(&mut self, t_secs: f64, samples: &[RobotSample]) {
        let counted = t_secs >= self.config.transient_secs;
        let phase =
            self.config.excitation_hz.filter(|_| counted).map(|f| (std::f64::consts::TAU * f * t_secs).sin_cos());
        if let (Some((sin, cos)), Some(leader)) = (phase, samples.first()) {
            self.leader_fit.push((cos, sin), leader.command.v_mps);
        }
        for (i, acc) in self.followers.iter_mut().enumerate() {
            let (leader, me) = (&samples[i], &samples[i + 1]);
            if me.saturated {
                acc.saturated += 1;
            }
            let (l, f) = (leader.pose, me.pose);
            let range_m = f.distance_to(&l);
            acc.peak_speed_mps = acc.peak_speed_mps.max(me.command.v_mps.abs());
            acc.min_gap_m = acc.min_gap_m.min(range_m);
            if !counted {
                continue;
            }
            let h = self.config.headways_secs.get(i).copied().unwrap_or(0.0);
            let error = spacing_error_m(range_m, self.config.spacing_m, h, me.command.v_mps);
            acc.spacing.push(error);
            acc.spacing_median.push(error);
            if let Some((sin, cos)) = phase {
                acc.speed_fit.push((cos, sin), me.command.v_mps);
                acc.spacing_fit.push((cos, sin), error);
            }
            acc.heading.push(wrap_to_pi(f.theta_rad - l.theta_rad));
            acc.path.push(self.paths[i].distance(f.x_m, f.y_m, (l.x_m, l.y_m)));
            if self.config.leader_circle.is_some() {
                acc.circle.push(f.x_m, f.y_m);
            }
        }
        for (path, s) in self.paths.iter_mut().zip(samples) {
            path.push(s.pose.x_m, s.pose.y_m);
        }
    }

    /// The metrics of every follower, in order.
    pub fn finish(&self) -> Vec<FollowerMetrics> {
        let cfg = &self.config;
        let mut closed = cfg.leader_circle.map(|(r, _)| r);
        let excited = cfg.excitation_hz.is_some();
        let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) if excited && b > 0.0 => Some(a / b),
            _ => None,
        };
        let speed_amplitudes: Vec<Option<f64>> = std::iter::once(self.leader_fit.amplitude())
            .chain(self.followers.iter().map(|f| f.speed_fit.amplitude()))
            .collect();
        let spacing_amplitudes: Vec<Option<f64>> = self.followers.iter().map(|f| f.spacing_fit.amplitude()).collect();
        self.followers
            .iter()
            .enumerate()
            .map(|(i, acc)| {
                let h = cfg.headways_secs.get(i).copied().unwrap_or(0.0);
                let w = cfg.leader_feed_forward_secs.get(i).copied().unwrap_or(0.0);
                closed = match (closed, cfg.leader_circle, cfg.pursuit_deviations_rad.get(i).copied().flatten()) {
                    // With w = 0 the shifted d' and h' are d and h exactly.
                    (Some(c), Some((leader_radius, omega)), Some(alpha)) => {
                        let v0 = leader_radius * omega.abs();
                        pursuit_headway_circle_radius_m(c, omega, alpha, cfg.spacing_m - w * v0, h + w)
                    }
                    _ => None,
                };
                FollowerMetrics {
                    robot: i + 1,
                    law: cfg.law_names.get(i).copied().unwrap_or("unknown"),
                    spacing_error_rms_m: acc.spacing.rms(),
                    spacing_error_max_m: acc.spacing.max,
                    spacing_error_l2_m: acc.spacing.l2(),
                    spacing_error_median_m: acc.spacing_median.median(),
                    peak_speed_mps: acc.peak_speed_mps,
                    min_gap_m: if acc.min_gap_m.is_finite() { acc.min_gap_m } else { 0.0 },
                    speed_gain: ratio(speed_amplitudes[i + 1], speed_amplitudes[i]),
                    spacing_gain: if i == 0 { None } else { ratio(spacing_amplitudes[i], spacing_amplitudes[i - 1]) },
                    heading_error_rms_rad: acc.heading.rms(),
                    heading_error_max_rad: acc.heading.max,
                    path_error_rms_m: acc.path.rms(),
                    path_error_max_m: acc.path.max,
                    steady_state_radius_m: cfg.leader_circle.and_then(|_| acc.circle.radius()),
                    closed_form_radius_m: closed,
                    saturated_commands: acc.saturated,
                    samples: acc.spacing.n,
                    gaps: 0,
                    gap_secs: 0.0,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_abs_is_within_half_a_percent_of_the_exact_one() {
        // A spread of magnitudes, signs and counts, from a fixed generator.
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in [1usize, 2, 3, 10, 101, 10_000] {
            for scale in [3e-6, 1e-3, 0.5, 40.0] {
                let xs: Vec<f64> = (0..n).map(|_| scale * (2.0 * next() - 1.0) * (1.0 + 10.0 * next())).collect();
                let mut m = AbsMedian::default();
                xs.iter().for_each(|&x| m.push(x));
                let mut abs: Vec<f64> = xs.iter().map(|x| x.abs()).collect();
                abs.sort_by(f64::total_cmp);
                let exact = abs[n.div_ceil(2) - 1];
                let got = m.median();
                let tolerance = if exact < AbsMedian::FLOOR { 0.5 * AbsMedian::FLOOR } else { 0.005 * exact };
                assert!((got - exact).abs() <= tolerance, "n {n}, scale {scale}: {got} against {exact}");
            }
        }
        assert_eq!(AbsMedian::default().median(), 0.0);
        // A short disturbance leaves it alone: 49 % of the samples at 1 m.
        let mut m = AbsMedian::default();
        (0..51).for_each(|_| m.push(1e-3));
        (0..49).for_each(|_| m.push(1.0));
        assert!((m.median() - 1e-3).abs() <= 5e-6);
        // Beyond the last bin, and not a number, it still counts them.
        m.push(f64::INFINITY);
        m.push(f64::NAN);
        assert_eq!(m.len(), 102);
    }

    #[test]
    fn closed_forms_of_the_notes() {
        let vp = pursuit_circle_radius_m(1.0, 1.0, 0.0, 0.1).expect("fits");
        assert!((vp - 0.99499).abs() < 1e-5);
        let alpha = -(0.1_f64 / 2.0).asin();
        let dp = pursuit_circle_radius_m(1.0, 1.0, alpha, 0.1).expect("fits");
        assert!((dp - 1.0).abs() < 1e-12);
        // Clockwise turn flips the sign of the correcting α.
        let dp = pursuit_circle_radius_m(1.0, -1.0, -alpha, 0.1).expect("fits");
        assert!((dp - 1.0).abs() < 1e-12);
        assert!(pursuit_circle_radius_m(0.1, 1.0, 0.0, 0.5).is_none());
    }

    #[test]
    fn circle_fit_recovers_radius() {
        let mut f = CircleFit::default();
        for k in 0..100 {
            let a = 0.05 * f64::from(k);
            f.push(3.0 + 2.0 * a.cos(), -1.0 + 2.0 * a.sin());
        }
        assert!((f.radius().expect("fit") - 2.0).abs() < 1e-9);
    }

    #[test]
    fn path_distance_to_a_polyline() {
        let mut p = PathHistory::new((0.0, 0.0), 0.01, 10.0);
        for k in 1..=10 {
            p.push(f64::from(k) * 0.1, 0.0);
        }
        assert!((p.distance(0.55, 0.3, (1.0, 0.0)) - 0.3).abs() < 1e-12);
    }

    /// What the balls stand in for: every segment of the window, newest
    /// first, from every point the path ever kept.
    fn distance_by_scanning(points: &[(f64, f64)], x: f64, y: f64, window_m: f64, head: (f64, f64)) -> f64 {
        let mut best = (x - head.0).hypot(y - head.1);
        let mut prev = head;
        let mut walked = 0.0;
        for &pt in points.iter().rev() {
            best = best.min(point_segment_distance((x, y), pt, prev));
            walked += (prev.0 - pt.0).hypot(prev.1 - pt.1);
            if walked > window_m {
                break;
            }
            prev = pt;
        }
        best
    }

    #[test]
    fn the_balls_find_the_minimum_a_scan_of_every_segment_finds() {
        // A weaving, looping path, queried from points on it, beside it and
        // far from it, with windows shorter and longer than the path.
        let mut rng = crate::noise::Rng::seeded(7);
        let windows = [0.5, 10.0, 1e4];
        let mut paths = windows.map(|w| PathHistory::new((0.0, 0.0), 0.005, w));
        let mut kept = vec![(0.0, 0.0)];
        let (mut x, mut y, mut th) = (0.0_f64, 0.0_f64, 0.0_f64);
        for step in 0..20_000 {
            th += 0.02 * (f64::from(step) * 0.003).sin() + 0.01 * rng.standard_normal();
            x += 0.004 * th.cos();
            y += 0.004 * th.sin();
            paths.iter_mut().for_each(|p| p.push(x, y));
            let newest = *paths[0].points.last().expect("a point");
            if kept.last() != Some(&newest) {
                kept.push(newest);
            }
            if step % 37 == 0 {
                for (dx, dy) in [(0.0, 0.0), (0.3, -0.2), (-2.0, 1.5), (25.0, 0.0)] {
                    let (qx, qy) = (x - 0.5 * th.cos() + dx, y - 0.5 * th.sin() + dy);
                    for (p, window) in paths.iter_mut().zip(windows) {
                        let fast = p.distance(qx, qy, (x + 0.001, y));
                        let slow = distance_by_scanning(&kept, qx, qy, window, (x + 0.001, y));
                        assert_eq!(fast, slow, "step {step}, query ({qx}, {qy}), window {window}");
                    }
                }
            }
        }
        // 80 m of path, about 10,000 points: the short windows keep what
        // they can reach and at most two groups more, the longest all.
        assert_eq!(paths[2].points.len(), kept.len());
        assert!(kept.len() > 9_000);
        for (p, window) in paths.iter().zip(windows).take(2) {
            let reach = (window / 0.005) as usize + 2 * PathHistory::GROUP_POINTS;
            assert!(p.points.len() <= reach, "window {window}: {} points", p.points.len());
            assert_eq!((p.walked.len(), p.blocks.len()), (p.points.len(), p.points.len().div_ceil(PathHistory::BLOCK)));
        }
    }
}
