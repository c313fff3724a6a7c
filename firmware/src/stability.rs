//! The gain check: is the sampled loop of a law, its gains, the arm and the control period T stable?
//!
//! The law is linearised about rest at each configuration in use, with the command held constant
//! over each period (zero-order hold, as on the bus). By the priority construction the closed loop
//! splits into
//!
//! * six **task modes**, along the eigenvectors e of the desired Cartesian inertia Ω (Λ for Eq 17,
//!   19, 20): inertia `λ = eᵀΩe`, damping `b = eᵀBe`, stiffness `k = eᵀKe`;
//! * N − 6 **null-space modes**, along the eigenvectors e (in the null space of J) of the projected
//!   weighting `P W P` (`P` the orthogonal projector onto null(J)): rates
//!   `β' = eᵀ W Ω_j⁻¹ B_j e / eᵀ W e` and `κ' = eᵀ W Ω_j⁻¹ K_j e / eᵀ W e` (for W = Ω_j = M,
//!   `eᵀB_je / eᵀMe`).
//!
//! These are exact for one null direction (the 7-joint arm) and for gains that are multiples of the
//! identity; otherwise a Rayleigh-quotient approximation. Each mode `ẍ = −β' ẋ − κ' x` held over T
//! is the map `[x, v] ← [[1 − κ/2, T(1 − β/2)], [−κ/T, 1 − β]] [x, v]` with `β = T β'`,
//! `κ = T² κ'`, characteristic polynomial `z² − (2 − β − κ/2) z + (1 − β + κ/2)`. By Jury's test it
//! is asymptotically stable iff `κ > 0` and `κ/2 < β < 2`; with no stiffness (`κ = 0`) it has the
//! neutral eigenvalue 1 (free drift) and is stable in speed iff `0 < β < 2`.
//!
//! Both β and κ scale with the gains, so the largest stable scale of all gains is `min 2/β`
//! ([`GainReport::max_gain_scale`]), and the largest stable period for the given gains
//! `min(2/β', 2β'/κ')` ([`GainReport::max_period_s`]).

// Every index below is a loop counter bounded by the const dimension it indexes.
#![allow(clippy::indexing_slicing)]

use nalgebra::{Matrix6, RealField, SMatrix, SVector};

use crate::kinematics::Data;
use crate::law::{CartesianInertia, Gains, JointInertia, Law, LawError, Terms, Weighting};
use crate::linalg::{symmetric_eigen, Cholesky};
use crate::model::Model;

/// Which part of the closed loop a mode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Space {
    /// First priority: the Cartesian impedance at the tool.
    Task,
    /// Second priority: the joint impedance in the null space.
    Null,
}

/// One mode of the linearised loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode<S: RealField + Copy> {
    /// Task or null space.
    pub space: Space,
    /// Index of the configuration it was found at.
    pub configuration: usize,
    /// Damping rate β' = b/λ, 1/s.
    pub damping_rate: S,
    /// Stiffness rate κ' = k/λ, 1/s².
    pub stiffness_rate: S,
    /// Spectral radius of the mode's sampled map.
    pub spectral_radius: S,
}

/// Verdict of the check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Verdict {
    /// Every mode is stable at this period.
    Stable,
    /// At least one mode is unstable: the arm would diverge.
    Unstable,
}

/// The result of [`check_gains`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainReport<S: RealField + Copy> {
    /// Stable or not.
    pub verdict: Verdict,
    /// The largest spectral radius over all modes and configurations (> 1: unstable; a neutral
    /// free-drift mode counts as 1).
    pub spectral_radius: S,
    /// The mode with the largest spectral radius (ties: the fastest).
    pub worst: Mode<S>,
    /// The fastest mode (largest damping rate): it sets the period.
    pub fastest: Mode<S>,
    /// All gains multiplied by any factor below this are stable at this period (if also the
    /// stiffness condition holds, see [`GainReport::stiffness_ok`]).
    pub max_gain_scale: S,
    /// The largest stable control period for these gains, s.
    pub max_period_s: S,
    /// `κ/2 < β` in every mode (stiffness not too large for the damping at this period).
    pub stiffness_ok: bool,
    /// Number of configurations checked.
    pub configurations: usize,
    /// Number of neutral (zero-stiffness) modes seen.
    pub neutral_modes: usize,
}

/// Spectral radius of the held mode (β = Tβ', κ = T²κ').
pub fn mode_spectral_radius<S: RealField + Copy>(beta: S, kappa: S) -> S {
    if kappa == S::zero() {
        // Eigenvalues 1 (free drift) and 1 − β, exactly.
        return (S::one() - beta).abs().max(S::one());
    }
    let half: S = nalgebra::convert(0.5);
    // z² − t z + d with t = 2 − β − κ/2, d = 1 − β + κ/2.
    let t = nalgebra::convert::<f64, S>(2.0) - beta - kappa * half;
    let d = S::one() - beta + kappa * half;
    quadratic_radius(-t, d)
}

/// The modes of the linearised loop at one configuration (at most 6 + (N − 6) ≤ 32).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Modes<S: RealField + Copy> {
    modes: [Option<Mode<S>>; 32],
    len: usize,
}

impl<S: RealField + Copy> Modes<S> {
    fn push(&mut self, m: Mode<S>) {
        if let Some(slot) = self.modes.get_mut(self.len) {
            *slot = Some(m);
            self.len += 1;
        }
    }

    /// The modes, task modes first.
    pub fn iter(&self) -> impl Iterator<Item = &Mode<S>> {
        self.modes.iter().flatten()
    }
}

/// The task and null-space modes of `law` with `gains` at configuration `q` (index `configuration`
/// is recorded in each mode), for period `period_s`.
///
/// # Errors
/// [`LawError::TaskSingular`] where J has lost rank (Λ undefined), or M's and the law's
/// inertias' errors: the loop has no modes there.
pub fn modes_at<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    law: &Law<S, N>,
    gains: &Gains<S, N>,
    period_s: S,
    q: &SVector<S, N>,
    configuration: usize,
) -> Result<Modes<S>, LawError> {
    let mut data = Data::<S, N>::default();
    // Filled in place: `Terms::compute`'s returned value would be a second copy in this frame.
    let mut terms = Terms::zeroed();
    terms.update(model, &mut data, q, &SVector::zeros(), None)?;
    let mut out = Modes { modes: [None; 32], len: 0 };
    let make = |space, b: S, k: S| Mode {
        space,
        configuration,
        damping_rate: b,
        stiffness_rate: k,
        spectral_radius: mode_spectral_radius(b * period_s, k * period_s * period_s),
    };
    // Task modes.
    let omega: Matrix6<S> = match law {
        Law::General { omega: CartesianInertia::Matrix(om), .. } => *om,
        _ => terms.task.lambda().map_err(|_| LawError::TaskSingular)?,
    };
    let (_, ev) = symmetric_eigen(&omega, 30);
    for i in 0..6 {
        let e = ev.column(i);
        let lam = (e.transpose() * omega * e)[0];
        let b = (e.transpose() * gains.damping * e)[0];
        let k = (e.transpose() * gains.stiffness * e)[0];
        out.push(make(Space::Task, b / lam, k / lam));
    }
    if N <= 6 {
        return Ok(out);
    }
    // Null-space modes: orthogonal projector onto null(J) from JᵀJ's (numerically) zero eigenvalues.
    let (jw, jv) = symmetric_eigen(&(terms.jacobian.transpose() * terms.jacobian), 30);
    let scale = jw[N - 1].max(S::one());
    let mut p = SMatrix::<S, N, N>::zeros();
    for i in 0..N {
        if jw[i] < scale * nalgebra::convert(1e-9) {
            let z = jv.column(i);
            p += z * z.transpose();
        }
    }
    let w = match law.weighting() {
        Weighting::Identity => SMatrix::<S, N, N>::identity(),
        Weighting::Inertia => terms.mass,
        Weighting::Matrix(w) => w,
    };
    let omega_j_inv = |x: SMatrix<S, N, N>| -> Result<SMatrix<S, N, N>, LawError> {
        match law {
            Law::General { omega_joint: JointInertia::Matrix(oj), .. } => {
                Ok(Cholesky::new(oj).map_err(|_| LawError::InertiaNotPositiveDefinite)?.solve_matrix(&x))
            }
            _ => Ok(terms.mass_chol.solve_matrix(&x)),
        }
    };
    let wb = w * omega_j_inv(gains.joint_damping)?;
    let wk = w * omega_j_inv(gains.joint_stiffness)?;
    let (pw, pv) = symmetric_eigen(&(p * w * p), 30);
    let pscale = pw.iter().fold(S::zero(), |m, x| m.max(x.abs()));
    for i in 0..N {
        if pw[i] > pscale * nalgebra::convert(1e-9) {
            let e = pv.column(i);
            let ewe = (e.transpose() * w * e)[0];
            let b = (e.transpose() * wb * e)[0] / ewe;
            let k = (e.transpose() * wk * e)[0] / ewe;
            out.push(make(Space::Null, b, k));
        }
    }
    Ok(out)
}

/// The largest x > 0 with `stable(x)`, by doubling then bisection, for a quantity whose natural
/// scale is `1/rate` (0 when nothing is stable or the rate is 0).
fn largest<S: RealField + Copy>(stable: impl Fn(S) -> bool, rate: S) -> S {
    if !(rate > S::zero()) {
        return S::zero();
    }
    let mut hi = S::one() / rate;
    let mut lo = S::zero();
    // Find an unstable upper end.
    for _ in 0..60 {
        if !stable(hi) {
            break;
        }
        lo = hi;
        hi *= nalgebra::convert(2.0);
    }
    for _ in 0..80 {
        let mid = (lo + hi) * nalgebra::convert(0.5);
        if stable(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Largest root modulus of the monic quadratic `z² + p z + q`.
fn quadratic_radius<S: RealField + Copy>(p: S, q: S) -> S {
    let half: S = nalgebra::convert(0.5);
    let disc = p * p - q * nalgebra::convert(4.0);
    if disc >= S::zero() {
        let r = disc.sqrt();
        ((-p + r) * half).abs().max(((-p - r) * half).abs())
    } else {
        q.abs().sqrt()
    }
}

/// Spectral radius of the held mode when the command also arrives one period late (the bus
/// runtime's transport delay, `docs/protocol.md` §3.3): the map of `(x, T v, T² a_prev)` is
/// `[[1, 1, ½], [0, 1, 1], [−κ, −β, 0]]`, characteristic polynomial
/// `z³ − 2z² + (1 + β + κ/2) z + (κ/2 − β)`.
pub fn delayed_mode_spectral_radius<S: RealField + Copy>(beta: S, kappa: S) -> S {
    let half: S = nalgebra::convert(0.5);
    let two: S = nalgebra::convert(2.0);
    // z³ + a z² + b z + c
    let a = -two;
    let b = S::one() + beta + kappa * half;
    let c = kappa * half - beta;
    if kappa == S::zero() {
        // (z − 1)(z² − z + β): the free-drift root 1 and the speed loop.
        return quadratic_radius(-S::one(), beta).max(S::one());
    }
    // One real root by bisection inside the Cauchy bound, then deflate.
    let f = |z: S| ((z + a) * z + b) * z + c;
    let bound = S::one() + a.abs().max(b.abs()).max(c.abs());
    let (mut lo, mut hi) = (-bound, bound);
    for _ in 0..200 {
        let mid = (lo + hi) * half;
        if f(lo) * f(mid) <= S::zero() {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let r = (lo + hi) * half;
    let p = a + r;
    let q = b + r * p;
    r.abs().max(quadratic_radius(p, q))
}

/// Stability of the delayed mode; a neutral mode (κ = 0) counts as stable when its speed loop is.
fn delayed_mode_stable<S: RealField + Copy>(beta: S, kappa: S) -> bool {
    if kappa == S::zero() {
        return beta > S::zero() && quadratic_radius(-S::one(), beta) < S::one();
    }
    delayed_mode_spectral_radius(beta, kappa) < S::one()
}

/// Checks `law` with `gains` at period `period_s` over `configurations` (joint positions, rad).
///
/// Errors when M is not positive definite or J loses rank at a configuration (the check needs Λ),
/// and ([`LawError::NonFiniteInput`]) when no configuration is given.
pub fn check_gains<'a, S: RealField + Copy + 'a, const N: usize>(
    model: &Model<S, N>,
    law: &Law<S, N>,
    gains: &Gains<S, N>,
    period_s: S,
    configurations: impl IntoIterator<Item = &'a SVector<S, N>>,
) -> Result<GainReport<S>, LawError> {
    check_gains_delayed(model, law, gains, period_s, false, configurations)
}

/// [`check_gains`], optionally with the command applied one period late (`delayed`), as the bus
/// runtime does (`docs/protocol.md` §3.3): per mode [`delayed_mode_spectral_radius`]; the largest
/// stable scale and period are then found by bisection.
pub fn check_gains_delayed<'a, S: RealField + Copy + 'a, const N: usize>(
    model: &Model<S, N>,
    law: &Law<S, N>,
    gains: &Gains<S, N>,
    period_s: S,
    delayed: bool,
    configurations: impl IntoIterator<Item = &'a SVector<S, N>>,
) -> Result<GainReport<S>, LawError> {
    let two: S = nalgebra::convert(2.0);
    let mut report: Option<GainReport<S>> = None;
    let mut count = 0usize;
    for (c, q) in configurations.into_iter().enumerate() {
        count += 1;
        let modes = modes_at(model, law, gains, period_s, q, c)?;
        for m in modes.iter() {
            let mut m = *m;
            let beta = m.damping_rate * period_s;
            let kappa = m.stiffness_rate * period_s * period_s;
            let (scale, t_max, stiff_ok) = if delayed {
                m.spectral_radius = delayed_mode_spectral_radius(beta, kappa);
                let stable = |s: S| delayed_mode_stable(beta * s, kappa * s);
                let stable_t = |t: S| delayed_mode_stable(m.damping_rate * t, m.stiffness_rate * t * t);
                // The stiffness/damping balance is part of ρ here.
                (largest(stable, beta), largest(stable_t, m.damping_rate), true)
            } else {
                let scale = if beta > S::zero() { two / beta } else { S::zero() };
                let mut t_max = if m.damping_rate > S::zero() { two / m.damping_rate } else { S::zero() };
                if m.stiffness_rate > S::zero() {
                    t_max = t_max.min(two * m.damping_rate / m.stiffness_rate);
                }
                (scale, t_max, kappa * nalgebra::convert(0.5) < beta)
            };
            let m = &m;
            let neutral = usize::from(m.stiffness_rate == S::zero());
            let rho = if neutral == 1 { m.spectral_radius.max(S::one()) } else { m.spectral_radius };
            report = Some(match report {
                None => GainReport {
                    verdict: Verdict::Stable,
                    spectral_radius: rho,
                    worst: *m,
                    fastest: *m,
                    max_gain_scale: scale,
                    max_period_s: t_max,
                    stiffness_ok: stiff_ok,
                    configurations: 0,
                    neutral_modes: neutral,
                },
                Some(mut r) => {
                    if rho > r.spectral_radius {
                        r.spectral_radius = rho;
                        r.worst = *m;
                    }
                    if m.damping_rate > r.fastest.damping_rate {
                        r.fastest = *m;
                    }
                    r.max_gain_scale = r.max_gain_scale.min(scale);
                    r.max_period_s = r.max_period_s.min(t_max);
                    r.stiffness_ok &= stiff_ok;
                    r.neutral_modes += neutral;
                    r
                }
            });
        }
    }
    let mut r = report.ok_or(LawError::NonFiniteInput)?;
    r.configurations = count;
    let unstable = !(r.spectral_radius <= S::one()) || !r.stiffness_ok || !(r.max_gain_scale > S::one());
    r.verdict = if unstable { Verdict::Unstable } else { Verdict::Stable };
    Ok(r)
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    #[test]
    fn jury_conditions() {
        // Pure damping: stable iff 0 < β < 2, neutral eigenvalue 1.
        assert!((mode_spectral_radius(1.0f64, 0.0) - 1.0).abs() < 1e-12);
        assert!(mode_spectral_radius(2.1, 0.0) > 1.0);
        // Stiff and damped: inside the triangle.
        assert!(mode_spectral_radius(0.5, 0.1) < 1.0);
        assert!(mode_spectral_radius(1.99, 0.5) < 1.0);
        assert!(mode_spectral_radius(2.01, 0.5) > 1.0);
        // κ/2 > β: unstable even with small β.
        assert!(mode_spectral_radius(0.1, 0.3) > 1.0);
    }

    #[test]
    fn papers_gains_need_a_fast_loop() {
        let model = Model::<f64, 7>::r2();
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
        let gains = Gains::<f64, 7>::paper_sim2();
        for law in [Law::MinAcceleration, Law::Gauss] {
            let slow = check_gains(&model, &law, &gains, 1e-3, [&q0]).unwrap();
            assert_eq!(slow.verdict, Verdict::Unstable, "{slow:?}");
            assert!(slow.spectral_radius > 5.0);
            let fast = check_gains(&model, &law, &gains, 1e-4, [&q0]).unwrap();
            assert_eq!(fast.verdict, Verdict::Stable, "{fast:?}");
            // The fastest mode is the wrist's rotation: 80 N·m·s/rad over Λ's 0.00564 kg·m².
            assert_eq!(fast.fastest.space, Space::Task);
            assert!((fast.fastest.damping_rate - 80.0 / 0.00564).abs() < 1.0, "{:?}", fast.fastest);
            assert!((fast.max_period_s - 2.0 * 0.00564 / 80.0).abs() < 1e-7);
            // The scale that makes 1 kHz stable is the period ratio's inverse.
            assert!((slow.max_gain_scale - fast.max_gain_scale / 10.0).abs() < 1e-9);
            let scaled = check_gains(&model, &law, &gains.scaled(0.9 * slow.max_gain_scale), 1e-3, [&q0]).unwrap();
            assert_eq!(scaled.verdict, Verdict::Stable, "{scaled:?}");
        }
    }

    #[test]
    fn one_period_of_delay_halves_the_damping_margin() {
        // Pure damping with a one-period delay: v ← v − β v_prev, stable iff β < 1.
        assert!(delayed_mode_spectral_radius(0.99f64, 0.0) <= 1.0 + 1e-12);
        assert!(delayed_mode_spectral_radius(1.01f64, 0.0) > 1.0);
        // Small gains: both maps agree to first order.
        let (a, b) = (delayed_mode_spectral_radius(1e-3f64, 1e-6), mode_spectral_radius(1e-3f64, 1e-6));
        assert!((a - b).abs() < 1e-5, "{a} {b}");
        // Check against the companion matrix' powers: ρ = lim ‖Aᵏ‖^(1/k).
        for (beta, kappa) in [(0.5f64, 0.05), (0.9, 0.3), (1.2, 0.1), (0.3, 0.5)] {
            let a = nalgebra::Matrix3::new(1.0, 1.0, 0.5, 0.0, 1.0, 1.0, -kappa, -beta, 0.0);
            let mut p = a;
            let mut log = 0.0;
            for _ in 0..40 {
                p = p * p;
                let n = p.norm();
                log = 2.0 * log + n.ln();
                p /= n;
            }
            let rho = (log / 2f64.powi(40)).exp();
            let ours = delayed_mode_spectral_radius(beta, kappa);
            assert!((rho - ours).abs() < 1e-6, "{beta} {kappa}: {rho} vs {ours}");
        }
        // The paper's gains at 10 kHz pass without delay and fail with it (β = 1.42 on the wrist).
        let model = Model::<f64, 7>::r2();
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
        let g = Gains::<f64, 7>::paper_sim2();
        let r = check_gains_delayed(&model, &Law::Gauss, &g, 1e-4, true, [&q0]).unwrap();
        assert_eq!(r.verdict, Verdict::Unstable);
        assert!((r.max_period_s - 0.00564 / 80.0).abs() < 2e-6, "{}", r.max_period_s);
        let scaled = check_gains_delayed(&model, &Law::Gauss, &g.scaled(0.95 * r.max_gain_scale), 1e-4, true, [&q0]);
        assert_eq!(scaled.unwrap().verdict, Verdict::Stable);
    }

    #[test]
    fn null_mode_of_the_gauss_law_is_its_inertia_ratio() {
        let model = Model::<f64, 7>::r2();
        let q0 = SVector::<f64, 7>::from_column_slice(&[0.0, 0.0, 0.0, core::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
        // n = (1, 0, −1, 0, 0, 0, 0)/√2: nᵀB_jn = 13.5, nᵀK_jn = 100, nᵀMn = 0.0041 (MODEL.md §1).
        let modes = modes_at(&model, &Law::Gauss, &Gains::paper_sim2(), 1e-4, &q0, 0).unwrap();
        let null: Vec<_> = modes.iter().filter(|m| m.space == Space::Null).collect();
        assert_eq!(null.len(), 1);
        assert!((null[0].damping_rate - 13.5 / 0.0041).abs() < 1e-6, "{:?}", null[0]);
        assert!((null[0].stiffness_rate - 100.0 / 0.0041).abs() < 1e-6);
        assert_eq!(modes.iter().filter(|m| m.space == Space::Task).count(), 6);
        // Min acceleration: rates nᵀM⁻¹B_jn and nᵀM⁻¹K_jn.
        let mut data = Data::default();
        let terms = Terms::compute(&model, &mut data, &q0, &SVector::zeros(), None).unwrap();
        let n = SVector::<f64, 7>::from_column_slice(&[1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0]) / 2f64.sqrt();
        let g = Gains::<f64, 7>::paper_sim2();
        let want = (n.transpose() * terms.mass.try_inverse().unwrap() * g.joint_damping * n)[0];
        let modes = modes_at(&model, &Law::MinAcceleration, &g, 1e-4, &q0, 0).unwrap();
        let null: Vec<_> = modes.iter().filter(|m| m.space == Space::Null).collect();
        assert!((null[0].damping_rate - want).abs() < 1e-6 * want, "{:?} vs {want}", null[0]);
        let r = check_gains(&model, &Law::Gauss, &g, 1e-4, [&q0, &q0]).unwrap();
        assert_eq!(r.configurations, 2);
        assert_eq!(r.neutral_modes, 0);
        let sim1 = check_gains(&model, &Law::Gauss, &Gains::paper_sim1(), 1e-4, [&q0]).unwrap();
        assert_eq!(sim1.neutral_modes, 1);
        assert_eq!(sim1.verdict, Verdict::Stable);
    }
}
