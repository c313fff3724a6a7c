//! One axis: the time-optimal jerk-limited profile from any state `(p₀, v₀, a₀)` to a target
//! `(p_f, v_f, 0)` under `|v| ≤ v_max`, `|a| ≤ a_max`, `|j| ≤ j_max`.
//!
//! The profile has seven phases of constant jerk. In its "up" form (the target lies beyond where
//! the fastest change of velocity to `v_f` would stop, [`fastest_change`]) the jerks are
//! `+J, 0, −J, 0, −J, 0, +J`: a *push* (jerk +J until `a_max`, then constant acceleration) of length
//! `u`, then the fastest change of velocity to `v_f` (−J, constant deceleration, +J), with a cruise
//! at `v_max` in the middle when the push reaches it. The "down" form is its mirror image. Rest to
//! rest this is the classical seven-phase profile (phases may have zero length).
//!
//! Rest to rest the phases are the classical closed form. Otherwise the push length `u` is the
//! one unknown: the position reached grows with `u`, so it is found by
//! bracketed root finding (false position with the Illinois step, bounded iterations) between the
//! shortest push (the fastest change itself) and the push whose peak velocity is `v_max` (beyond
//! it the cruise's length is solved in closed form). Every phase is then exact closed form.
//!
//! A state from which `v_max` cannot be kept (`|v₀ + a₀|a₀|/(2 J)| > v_max`: even jerking the
//! acceleration to zero at once overshoots the speed limit), or with `|a₀| > a_max` or
//! `|v₀| > v_max`, is **refused** ([`PlanError::StateBeyondLimits`]); nothing brakes it first.

use nalgebra::RealField;

/// The number of phases of a profile.
pub const PHASES: usize = 7;

/// The largest number of root-finding steps for the push length (false position converges in
/// about ten; bisection alone would need 60 for `f64`).
const MAX_ITERATIONS: usize = 100;

/// A state of one axis, in its unit (m, rad) and its derivatives per second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State<S> {
    /// Position.
    pub position: S,
    /// Velocity, per s.
    pub velocity: S,
    /// Acceleration, per s².
    pub acceleration: S,
}

impl<S: RealField + Copy> State<S> {
    /// At rest at `position`.
    pub fn rest(position: S) -> Self {
        Self { position, velocity: S::zero(), acceleration: S::zero() }
    }

    /// The state after `t` seconds of constant `jerk`.
    pub fn after(&self, jerk: S, t: S) -> Self {
        let half: S = nalgebra::convert(0.5);
        let sixth: S = nalgebra::convert(1.0 / 6.0);
        Self {
            position: self.position + t * (self.velocity + t * (half * self.acceleration + sixth * jerk * t)),
            velocity: self.velocity + t * (self.acceleration + half * jerk * t),
            acceleration: self.acceleration + jerk * t,
        }
    }

    /// Whether position, velocity and acceleration are finite.
    pub fn is_finite(&self) -> bool {
        self.position.is_finite() && self.velocity.is_finite() && self.acceleration.is_finite()
    }
}

/// A sampled point of a profile: its state and the jerk at that time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<S> {
    /// Position.
    pub position: S,
    /// Velocity, per s.
    pub velocity: S,
    /// Acceleration, per s².
    pub acceleration: S,
    /// Jerk, per s³.
    pub jerk: S,
}

/// The limits of one axis (all positive): `|v| ≤ velocity`, `|a| ≤ acceleration`, `|j| ≤ jerk`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits<S> {
    /// Largest speed, per s.
    pub velocity: S,
    /// Largest acceleration, per s².
    pub acceleration: S,
    /// Largest jerk, per s³.
    pub jerk: S,
}

impl<S: RealField + Copy> Limits<S> {
    /// Whether every limit is finite and above zero.
    pub fn is_valid(&self) -> bool {
        let ok = |x: S| x.is_finite() && x > S::zero();
        ok(self.velocity) && ok(self.acceleration) && ok(self.jerk)
    }

    /// Whether every limit is at most `max`'s.
    pub fn within(&self, max: &Self) -> bool {
        self.velocity <= max.velocity && self.acceleration <= max.acceleration && self.jerk <= max.jerk
    }

    /// Every limit times `k`.
    pub fn scaled(&self, k: S) -> Self {
        Self { velocity: self.velocity * k, acceleration: self.acceleration * k, jerk: self.jerk * k }
    }
}

/// Why a profile cannot be planned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PlanError {
    /// The start, the target or a limit is NaN or infinite.
    NotFinite,
    /// A limit is zero or negative.
    LimitsNotPositive,
    /// The start cannot be kept within the limits: `|a₀| > a_max`, `|v₀| > v_max`, or
    /// `|v₀ + a₀|a₀|/(2 j_max)| > v_max`.
    StateBeyondLimits,
    /// The target velocity is above the velocity limit.
    TargetVelocityBeyondLimit,
}

/// One phase: constant jerk for a duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phase<S> {
    /// Jerk, per s³.
    pub jerk: S,
    /// Duration, s (≥ 0).
    pub duration_s: S,
}

impl<S: RealField + Copy> Phase<S> {
    const fn new(jerk: S, duration_s: S) -> Self {
        Self { jerk, duration_s }
    }

    fn empty() -> Self {
        Self::new(S::zero(), S::zero())
    }
}

/// A planned profile: the start state and seven phases; after the last phase the axis keeps the
/// target velocity (zero acceleration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile<S> {
    phases: [Phase<S>; PHASES],
    /// The state at the start of each phase, then at the end.
    knots: [State<S>; PHASES + 1],
    duration_s: S,
}

impl<S: RealField + Copy> Profile<S> {
    /// At rest at `position` (zero duration).
    pub fn rest(position: S) -> Self {
        Self::from_phases(State::rest(position), [Phase::empty(); PHASES], State::rest(position))
    }

    /// The profile through `phases` from `start`; the end knot is set to `end` exactly (the
    /// integrated end differs from it by rounding only).
    fn from_phases(start: State<S>, phases: [Phase<S>; PHASES], end: State<S>) -> Self {
        let mut knots = [start; PHASES + 1];
        let mut s = start;
        let mut duration_s = S::zero();
        for (k, ph) in knots.iter_mut().zip(phases.iter()) {
            *k = s;
            s = s.after(ph.jerk, ph.duration_s);
            duration_s += ph.duration_s;
        }
        if let Some(last) = knots.last_mut() {
            *last = end;
        }
        Self { phases, knots, duration_s }
    }

    /// The duration, s.
    pub fn duration_s(&self) -> S {
        self.duration_s
    }

    /// The seven phases.
    pub fn phases(&self) -> &[Phase<S>; PHASES] {
        &self.phases
    }

    /// The start state.
    pub fn start(&self) -> State<S> {
        self.knots[0]
    }

    /// The end state (the target).
    pub fn end(&self) -> State<S> {
        self.knots[PHASES]
    }

    /// Whether the profile starts and ends at rest.
    pub fn is_rest_to_rest(&self) -> bool {
        let z = S::zero();
        let (s, e) = (self.start(), self.end());
        s.velocity == z && s.acceleration == z && e.velocity == z && e.acceleration == z
    }

    /// The state and jerk at time `t` s (clamped to 0 below; after the end the target velocity
    /// continues, with zero acceleration).
    pub fn at(&self, t: S) -> Sample<S> {
        let mut t0 = S::zero();
        for (ph, k) in self.phases.iter().zip(self.knots.iter()) {
            let t1 = t0 + ph.duration_s;
            if t < t1 {
                let s = k.after(ph.jerk, (t - t0).max(S::zero()));
                return Sample {
                    position: s.position,
                    velocity: s.velocity,
                    acceleration: s.acceleration,
                    jerk: ph.jerk,
                };
            }
            t0 = t1;
        }
        let e = self.end();
        Sample {
            position: e.position + e.velocity * (t - self.duration_s).max(S::zero()),
            velocity: e.velocity,
            acceleration: S::zero(),
            jerk: S::zero(),
        }
    }

    /// The same rest-to-rest path stretched in time to last `duration_s` (≥ this profile's):
    /// `p(t · T₀/T)`, so velocity, acceleration and jerk scale by `k = T₀/T ≤ 1`, `k²`, `k³` and
    /// every limit still holds. `None` if the profile does not start and end at rest, or
    /// `duration_s` is shorter or not finite.
    pub fn stretched(&self, duration_s: S) -> Option<Self> {
        if !self.is_rest_to_rest() || !duration_s.is_finite() || duration_s < self.duration_s {
            return None;
        }
        if self.duration_s <= S::zero() || duration_s == self.duration_s {
            return Some(*self);
        }
        let k = self.duration_s / duration_s;
        let mut phases = self.phases;
        for ph in phases.iter_mut() {
            ph.jerk *= k * k * k;
            ph.duration_s /= k;
        }
        let mut p = Self::from_phases(self.start(), phases, self.end());
        p.duration_s = duration_s;
        Some(p)
    }
}

/// `v + a|a|/(2J)`: the velocity reached by bringing the acceleration to zero at once.
fn stop_velocity<S: RealField + Copy>(v: S, a: S, jerk: S) -> S {
    v + a * a.abs() / (jerk + jerk)
}

/// The fastest change from `(v₀, a₀)` to `(v_t, 0)` in direction `dir` (+1: jerk +J first, the
/// acceleration rising to at most `a_max`; −1 the mirror): three phases (ramp, constant, ramp).
fn change_in<S: RealField + Copy>(v0: S, a0: S, vt: S, dir: S, lim: &Limits<S>) -> [Phase<S>; 3] {
    let (j, am) = (lim.jerk, lim.acceleration);
    let two: S = nalgebra::convert(2.0);
    let b0 = (dir * a0).min(am);
    let dv = dir * (vt - v0);
    let peak2 = j * dv + b0 * b0 / two;
    let (peak, flat) = if peak2 > am * am {
        (am, ((dv - (two * am * am - b0 * b0) / (two * j)) / am).max(S::zero()))
    } else {
        (peak2.max(S::zero()).sqrt(), S::zero())
    };
    [Phase::new(dir * j, ((peak - b0) / j).max(S::zero())), Phase::new(S::zero(), flat), Phase::new(-dir * j, peak / j)]
}

/// The fastest change of velocity from `(v₀, a₀)` to `(v_t, 0)`, ignoring the velocity limit.
pub fn fastest_change<S: RealField + Copy>(v0: S, a0: S, vt: S, lim: &Limits<S>) -> [Phase<S>; 3] {
    let dir = if vt >= stop_velocity(v0, a0, lim.jerk) { S::one() } else { -S::one() };
    change_in(v0, a0, vt, dir, lim)
}

/// The push of length `u` from acceleration `a₀`: jerk +J until `a_max`, then constant.
fn push<S: RealField + Copy>(a0: S, u: S, lim: &Limits<S>) -> [Phase<S>; 2] {
    let ramp = ((lim.acceleration - a0) / lim.jerk).max(S::zero()).min(u);
    [Phase::new(lim.jerk, ramp), Phase::new(S::zero(), (u - ramp).max(S::zero()))]
}

/// The shortest push from `(v₀, a₀)` after which the stop velocity is `target` (0 if it already is
/// at least `target`).
fn push_time_to<S: RealField + Copy>(v0: S, a0: S, target: S, lim: &Limits<S>) -> S {
    let (j, am) = (lim.jerk, lim.acceleration);
    let two: S = nalgebra::convert(2.0);
    let vs0 = stop_velocity(v0, a0, j);
    if target <= vs0 {
        return S::zero();
    }
    // While a < 0 the stop velocity stays vs0; from a ≥ 0 it is vs + (2a² − as²)/(2J).
    let (a_s, v_s, t0) = if a0 < S::zero() { (S::zero(), vs0, -a0 / j) } else { (a0.min(am), v0, S::zero()) };
    let a2 = j * (target - v_s) + a_s * a_s / two;
    if a2 <= am * am {
        t0 + ((a2.max(S::zero()).sqrt() - a_s) / j).max(S::zero())
    } else {
        let v_at_max = v_s + (two * am * am - a_s * a_s) / (two * j);
        t0 + ((am - a_s) / j).max(S::zero()) + ((target - v_at_max) / am).max(S::zero())
    }
}

/// Position reached from `(0, v₀, a₀)` through `phases`.
fn reach<S: RealField + Copy>(v0: S, a0: S, phases: &[Phase<S>]) -> State<S> {
    let mut s = State { position: S::zero(), velocity: v0, acceleration: a0 };
    for ph in phases {
        s = s.after(ph.jerk, ph.duration_s);
    }
    s
}

/// The up form without cruise: the push of length `u`, then the fastest change down to `v_f`.
fn up_without_cruise<S: RealField + Copy>(v0: S, a0: S, vf: S, u: S, lim: &Limits<S>) -> [Phase<S>; PHASES] {
    let [p0, p1] = push(a0, u, lim);
    let s = reach(v0, a0, &[p0, p1]);
    let [b0, b1, b2] = change_in(s.velocity, s.acceleration, vf, -S::one(), lim);
    [p0, p1, b0, Phase::empty(), Phase::new(b0.jerk, S::zero()), b1, b2]
}

/// The up form from `(0, v₀, a₀)` to `(d, v_f, 0)`, `d` at least where the fastest change to `v_f`
/// ends. `|stop velocity| ≤ v_max`, `|v_f| ≤ v_max`.
fn plan_up<S: RealField + Copy>(v0: S, a0: S, d: S, vf: S, lim: &Limits<S>) -> [Phase<S>; PHASES] {
    let vm = lim.velocity;
    let u_min = push_time_to(v0, a0, vf, lim);
    let u_cruise = push_time_to(v0, a0, vm, lim).max(u_min);
    // At u_cruise: the push, jerk −J to a = 0 at v_max, cruise, the fastest change to v_f.
    let [p0, p1] = push(a0, u_cruise, lim);
    let s = reach(v0, a0, &[p0, p1]);
    let down = Phase::new(-lim.jerk, (s.acceleration / lim.jerk).max(S::zero()));
    let top = s.after(down.jerk, down.duration_s);
    let [b0, b1, b2] = change_in(top.velocity, S::zero(), vf, -S::one(), lim);
    let no_cruise = reach(v0, a0, &[p0, p1, down, b0, b1, b2]).position;
    if d >= no_cruise && top.velocity > S::zero() {
        let cruise = Phase::new(S::zero(), (d - no_cruise) / top.velocity);
        return [p0, p1, down, cruise, b0, b1, b2];
    }
    // The push length in [u_min, u_cruise] that reaches d.
    let f = |u: S| reach(v0, a0, &up_without_cruise(v0, a0, vf, u, lim)).position - d;
    // The position to a few units in the last place (the end is set to the target exactly).
    let tolerance = (d.abs() + no_cruise.abs()) * S::default_epsilon() * nalgebra::convert(8.0);
    let u = solve_increasing(f, u_min, u_cruise, tolerance);
    up_without_cruise(v0, a0, vf, u, lim)
}

/// `∛x` for `x ≥ 0` by Newton's iteration from above (monotone, at most 80 steps; no call into
/// libm, whose `cbrtf` works in `f64`, in software on a single-precision FPU).
fn cube_root<S: RealField + Copy>(x: S) -> S {
    if !(x > S::zero()) {
        return S::zero();
    }
    let three: S = nalgebra::convert(3.0);
    let mut y = x.max(S::one());
    for _ in 0..80 {
        let next = y - (y * y * y - x) / (three * y * y);
        if !(next < y) {
            break;
        }
        y = next;
    }
    y
}

/// Rest to rest over `d ≥ 0`, in closed form: the classical seven phases (jerk `J` for `t_j`,
/// constant acceleration for `t_a`, `−J` for `t_j`, cruise, then the mirror image).
fn rest_to_rest<S: RealField + Copy>(d: S, lim: &Limits<S>) -> [Phase<S>; PHASES] {
    let (v, a, j) = (lim.velocity, lim.acceleration, lim.jerk);
    let (two, four): (S, S) = (nalgebra::convert(2.0), nalgebra::convert(4.0));
    let z = S::zero();
    // Accelerating to v_max and back to zero acceleration: t_j, t_a and the time t_j + t_a + t_j.
    let (tj_v, ta_v) = if v * j >= a * a { (a / j, v / a - a / j) } else { ((v / j).sqrt(), z) };
    let t_acc = two * tj_v + ta_v;
    let (tj, ta, cruise) = if d >= v * t_acc {
        (tj_v, ta_v, (d - v * t_acc) / v)
    } else if d <= two * a * a * a / (j * j) {
        // Neither limit reached: d = 2 J t_j³.
        (cube_root(d / (two * j)), z, z)
    } else {
        // a_max reached, v_max not: d = v_p²/a + v_p a/J.
        let vp = (-a * a / j + (a * a * a * a / (j * j) + four * d * a).sqrt()) / two;
        (a / j, (vp / a - a / j).max(z), z)
    };
    [
        Phase::new(j, tj),
        Phase::new(z, ta),
        Phase::new(-j, tj),
        Phase::new(z, cruise),
        Phase::new(-j, tj),
        Phase::new(z, ta),
        Phase::new(j, tj),
    ]
}

/// A root of the increasing `f` in `[lo, hi]` (`f(lo) ≤ 0 ≤ f(hi)`, else the nearer end):
/// false position with the Illinois step, at most [`MAX_ITERATIONS`] steps, until `|f| ≤ tolerance`.
fn solve_increasing<S: RealField + Copy>(f: impl Fn(S) -> S, mut lo: S, mut hi: S, tolerance: S) -> S {
    let half: S = nalgebra::convert(0.5);
    let mut f_lo = f(lo);
    if !(f_lo < S::zero()) {
        return lo;
    }
    let mut f_hi = f(hi);
    if !(f_hi > S::zero()) {
        return hi;
    }
    let mut side = 0i8;
    for _ in 0..MAX_ITERATIONS {
        let mut m = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        if !(m > lo && m < hi) {
            m = half * (lo + hi);
            if !(m > lo && m < hi) {
                break;
            }
        }
        let fm = f(m);
        if !(fm.abs() > tolerance) {
            return m;
        }
        if fm < S::zero() {
            lo = m;
            f_lo = fm;
            if side == -1 {
                f_hi *= half;
            }
            side = -1;
        } else {
            hi = m;
            f_hi = fm;
            if side == 1 {
                f_lo *= half;
            }
            side = 1;
        }
    }
    if -f_lo < f_hi {
        lo
    } else {
        hi
    }
}

/// The time-optimal profile from `start` to position `target` with velocity `target_velocity` (zero
/// acceleration) within `limits`.
///
/// # Errors
/// Non-finite input, non-positive limits, a start that cannot be kept within the limits, or a
/// target velocity above the velocity limit ([`PlanError`]).
pub fn plan<S: RealField + Copy>(
    start: State<S>,
    target: S,
    target_velocity: S,
    limits: &Limits<S>,
) -> Result<Profile<S>, PlanError> {
    if !start.is_finite() || !target.is_finite() || !target_velocity.is_finite() {
        return Err(PlanError::NotFinite);
    }
    if !(limits.velocity.is_finite() && limits.acceleration.is_finite() && limits.jerk.is_finite()) {
        return Err(PlanError::NotFinite);
    }
    if !limits.is_valid() {
        return Err(PlanError::LimitsNotPositive);
    }
    // A relative slack of 1e-9 (f64) for states sampled from a profile at its limits.
    let slack = S::one() + S::default_epsilon() * nalgebra::convert(4096.0);
    let (v0, a0) = (start.velocity, start.acceleration);
    let vm = limits.velocity;
    if v0.abs() > vm * slack
        || a0.abs() > limits.acceleration * slack
        || stop_velocity(v0, a0, limits.jerk).abs() > vm * slack
    {
        return Err(PlanError::StateBeyondLimits);
    }
    if target_velocity.abs() > vm {
        return Err(PlanError::TargetVelocityBeyondLimit);
    }
    let a0 = a0.max(-limits.acceleration).min(limits.acceleration);
    let d = target - start.position;
    let end = State { position: target, velocity: target_velocity, acceleration: S::zero() };
    let fastest = fastest_change(v0, a0, target_velocity, limits);
    let reached = reach(v0, a0, &fastest).position;
    let at_rest = v0 == S::zero() && a0 == S::zero() && target_velocity == S::zero();
    let phases = if at_rest && d == S::zero() {
        [Phase::empty(); PHASES]
    } else if at_rest {
        let mut p = rest_to_rest(d.abs(), limits);
        if d < S::zero() {
            for ph in p.iter_mut() {
                ph.jerk = -ph.jerk;
            }
        }
        p
    } else if d >= reached {
        plan_up(v0, a0, d, target_velocity, limits)
    } else {
        let mut p = plan_up(-v0, -a0, -d, -target_velocity, limits);
        for ph in p.iter_mut() {
            ph.jerk = -ph.jerk;
        }
        p
    };
    Ok(Profile::from_phases(start, phases, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim(v: f64, a: f64, j: f64) -> Limits<f64> {
        Limits { velocity: v, acceleration: a, jerk: j }
    }

    /// Samples `p` every `dt` and checks the limits (relative slack 1e-9) and the end.
    fn check(p: &Profile<f64>, l: &Limits<f64>, target: f64, vf: f64) {
        let n = 2000;
        let slack = 1.0 + 1e-9;
        for i in 0..=n {
            let t = p.duration_s() * i as f64 / n as f64;
            let s = p.at(t);
            assert!(s.velocity.abs() <= l.velocity * slack, "v {} at {t} of {p:?}", s.velocity);
            assert!(s.acceleration.abs() <= l.acceleration * slack, "a {} at {t}", s.acceleration);
            assert!(s.jerk.abs() <= l.jerk * slack);
        }
        for ph in p.phases() {
            assert!(ph.duration_s >= 0.0);
        }
        let e = p.at(p.duration_s() * (1.0 - 1e-12));
        let scale = 1.0 + target.abs();
        assert!((e.position - target).abs() < 1e-6 * scale, "end {} vs {target}: {p:?}", e.position);
        assert!((e.velocity - vf).abs() < 1e-6 * (1.0 + l.velocity));
        assert!(e.acceleration.abs() < 1e-6 * (1.0 + l.acceleration));
    }

    /// The classical rest-to-rest duration in closed form.
    fn rest_to_rest_duration(d: f64, l: &Limits<f64>) -> f64 {
        let (v, a, j) = (l.velocity, l.acceleration, l.jerk);
        let d = d.abs();
        // Accelerating to v and back: time and distance.
        let (ta, da) = if v * j >= a * a {
            (v / a + a / j, v * (v / a + a / j))
        } else {
            (2.0 * (v / j).sqrt(), v * 2.0 * (v / j).sqrt())
        };
        if d >= da {
            return ta + (d - da) / v + ta;
        }
        if d <= 2.0 * a * a * a / (j * j) {
            let vp = (d * j.sqrt() / 2.0).powf(2.0 / 3.0);
            2.0 * 2.0 * (vp / j).sqrt()
        } else {
            let vp = (-a * a / j + (a.powi(4) / (j * j) + 4.0 * d * a).sqrt()) / 2.0;
            2.0 * (vp / a + a / j)
        }
    }

    #[test]
    fn rest_to_rest_matches_the_closed_form() {
        let l = lim(1.0, 2.0, 10.0);
        for d in [0.0, 1e-6, 0.01, 0.1, 0.5, 1.0, 3.0, -2.0] {
            let p = plan(State::rest(0.3), 0.3 + d, 0.0, &l).unwrap();
            let t = rest_to_rest_duration(d, &l);
            assert!((p.duration_s() - t).abs() <= 1e-9 * t.max(1e-9), "{d}: {} vs {t}", p.duration_s());
            check(&p, &l, 0.3 + d, 0.0);
        }
        // Acceleration limit never reached (v j < a²).
        let l = lim(0.2, 5.0, 10.0);
        for d in [0.001, 0.05, 1.0] {
            let p = plan(State::rest(0.0), d, 0.0, &l).unwrap();
            let t = rest_to_rest_duration(d, &l);
            assert!((p.duration_s() - t).abs() <= 1e-9 * t, "{d}: {} vs {t}", p.duration_s());
            check(&p, &l, d, 0.0);
        }
    }

    #[test]
    fn cube_root_is_exact_to_rounding() {
        for x in [0.0, 1e-12, 1e-6, 0.3, 1.0, 8.0, 1e6] {
            let y: f64 = cube_root(x);
            assert!((y - x.cbrt()).abs() <= 4.0 * f64::EPSILON * x.cbrt(), "{x}: {y}");
        }
        assert!((cube_root(2e-9f32) - 2e-9f32.cbrt()).abs() <= 4.0 * f32::EPSILON * 2e-9f32.cbrt());
    }

    #[test]
    fn the_general_path_agrees_with_the_closed_form_at_rest() {
        let l = lim(1.0, 2.0, 10.0);
        for d in [1e-4, 0.05, 0.3, 0.5, 3.0] {
            let general = plan_up(0.0, 0.0, d, 0.0, &l);
            let closed = rest_to_rest(d, &l);
            let (tg, tc): (f64, f64) =
                (general.iter().map(|p| p.duration_s).sum(), closed.iter().map(|p| p.duration_s).sum());
            assert!((tg - tc).abs() <= 1e-9 * tc, "{d}: {tg} vs {tc}");
            assert!((reach(0.0, 0.0, &general).position - d).abs() < 1e-12);
            assert!((reach(0.0, 0.0, &closed).position - d).abs() < 1e-12);
        }
    }

    #[test]
    fn moving_states_stay_within_limits() {
        let l = lim(1.0, 2.0, 10.0);
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut planned = 0;
        for _ in 0..3000 {
            let s = State { position: rnd(), velocity: rnd(), acceleration: 2.0 * rnd() };
            let target = 2.0 * rnd();
            let vf = if planned % 3 == 0 { 0.5 * rnd() } else { 0.0 };
            match plan(s, target, vf, &l) {
                Ok(p) => {
                    check(&p, &l, target, vf);
                    planned += 1;
                }
                Err(e) => {
                    assert_eq!(e, PlanError::StateBeyondLimits);
                    assert!(stop_velocity(s.velocity, s.acceleration, l.jerk).abs() > l.velocity);
                }
            }
        }
        assert!(planned > 2000);
    }

    #[test]
    fn refusals() {
        let l = lim(1.0, 2.0, 10.0);
        assert_eq!(plan(State::rest(0.0), f64::NAN, 0.0, &l), Err(PlanError::NotFinite));
        assert_eq!(plan(State::rest(0.0), 1.0, 0.0, &lim(1.0, f64::INFINITY, 1.0)), Err(PlanError::NotFinite));
        assert_eq!(plan(State::rest(0.0), 1.0, 0.0, &lim(1.0, 0.0, 1.0)), Err(PlanError::LimitsNotPositive));
        let s = State { position: 0.0, velocity: 0.99, acceleration: 1.9 };
        assert_eq!(plan(s, 1.0, 0.0, &l), Err(PlanError::StateBeyondLimits));
        assert_eq!(plan(State::rest(0.0), 1.0, 1.5, &l), Err(PlanError::TargetVelocityBeyondLimit));
    }

    #[test]
    fn stretched_keeps_the_path_and_the_limits() {
        let l = lim(1.0, 2.0, 10.0);
        let p = plan(State::rest(0.0), 0.7, 0.0, &l).unwrap();
        let q = p.stretched(2.0 * p.duration_s()).unwrap();
        assert_eq!(q.duration_s(), 2.0 * p.duration_s());
        check(&q, &l, 0.7, 0.0);
        assert!((q.at(q.duration_s() * 0.5).position - 0.35).abs() < 1e-12);
        assert!(p.stretched(0.5 * p.duration_s()).is_none());
    }

    #[test]
    fn builds_and_plans_in_f32() {
        let l = Limits { velocity: 0.25f32, acceleration: 1.0, jerk: 10.0 };
        let p = plan(State::rest(0.0f32), 0.3, 0.0, &l).unwrap();
        let e = p.at(p.duration_s());
        assert!((e.position - 0.3).abs() < 1e-6);
        let s = p.at(0.5 * p.duration_s());
        assert!(s.velocity <= 0.25 * (1.0 + 1e-6));
    }
}
