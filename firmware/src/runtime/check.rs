//! The checks every profile's master makes with the law, written once: the gain check and one
//! law step at the measured pose before enabling ([`check_before_enable`]), the joint limits before
//! each law step ([`outside_limits`]), and the law's input from the joints' last valid states
//! ([`measured`]).

use armbus_protocol::fixed::Real;
use nalgebra::{RealField, SVector};

use crate::kinematics::Data;
use crate::law::{Controller, LawError, Measured, Reference, Terms};
use crate::model::Model;

use super::vocabulary::bit;

/// The law's input from each joint's last valid position and velocity (`state(j)`, rad and rad/s).
#[inline(always)]
pub(crate) fn measured<S: RealField + Copy + Real, const N: usize>(state: impl Fn(usize) -> (S, S)) -> Measured<S, N> {
    let q = SVector::<S, N>::from_fn(|i, _| state(i).0);
    let qd = SVector::<S, N>::from_fn(|i, _| state(i).1);
    Measured::state(q, qd)
}

/// The first joint outside its position or velocity limits at `m`, or whose drive reported a field
/// at the end of its range (bit `j` of `saturated`: "at least this far", beyond any limit); the
/// joints of `ignored` (bit `j`) are not checked.
#[inline(always)]
pub(crate) fn outside_limits<S: RealField + Copy + Real, const N: usize>(
    model: &Model<S, N>,
    m: &Measured<S, N>,
    saturated: u32,
    ignored: u32,
) -> Option<u8> {
    for (j, joint) in model.joints.iter().enumerate() {
        if ignored & bit(j) != 0 {
            continue;
        }
        let (q, qd) =
            (m.q_rad.get(j).copied().unwrap_or_else(S::zero), m.qd_rad_s.get(j).copied().unwrap_or_else(S::zero));
        let (lo, hi) = joint.position_limits_rad;
        if saturated & bit(j) != 0 || q < lo || q > hi || qd.abs() > joint.velocity_limit_rad_s {
            return Some(u8::try_from(j).unwrap_or(u8::MAX));
        }
    }
    None
}

/// Why a master refuses to enable at the measured pose ([`check_before_enable`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// The gain check failed there.
    GainCheck,
    /// The law gave no torque there.
    Law(LawError),
}

/// How a master runs [`check_before_enable`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct EnableCheck {
    /// The control period, µs.
    pub period_us: u32,
    /// The gain check models the one-period command delay.
    pub delayed: bool,
    /// The drives damp in their own loops (drive-local damping).
    pub local_damping: bool,
    /// Run the gain check at all.
    pub gain_check: bool,
    /// The law's reference is the measured pose (`hold_enabled_pose`), not the configured one.
    pub hold_measured_pose: bool,
}

/// What every master checks once at the measured pose `m` before it enables a drive: with
/// `gain_check` the gain check must say stable, or with drive-local damping, whose fast modes are
/// the drives' own and which the host's exact discrete-time check judges before the master is
/// configured, at least have its modes (M positive definite, the task regular: Λ defined); then
/// one step of the law at `reference` (or at `m` with `hold_measured_pose`) must give a torque,
/// and with `gain_check` without the damping of its singularity robustness (a pose that near a
/// singularity is refused). An error there would stop the first operational cycle, so it refuses
/// the enable instead; on a host the step also brings the law's code and data into memory before
/// the first cycle that has a deadline.
pub(crate) fn check_before_enable<S: RealField + Copy + Real, const N: usize>(
    controller: &Controller<S, N>,
    data: &mut Data<S, N>,
    terms: &mut Terms<S, N>,
    m: &Measured<S, N>,
    reference: &Reference<S, N>,
    how: &EnableCheck,
) -> Result<(), Refusal> {
    let c = controller;
    if how.gain_check {
        let period_s = <S as Real>::from_i64(i64::from(how.period_us)) / <S as Real>::from_i64(1_000_000);
        let ok = matches!(
            crate::stability::check_gains_delayed(c.model(), &c.law, &c.gains, period_s, how.delayed, [&m.q_rad]),
            Ok(r) if r.verdict == crate::stability::Verdict::Stable || how.local_damping
        );
        if !ok {
            return Err(Refusal::GainCheck);
        }
    }
    let held;
    let reference = if how.hold_measured_pose {
        held = Reference::hold(c.model(), data, &m.q_rad);
        &held
    } else {
        reference
    };
    let command = c.step_in(data, terms, m, reference).map_err(Refusal::Law)?;
    // Near a singularity the law runs damped least squares (its damping above zero), which the
    // check does not model, and whether Λ factors there at all is round-off: refused as well.
    if how.gain_check && command.damping > S::zero() {
        return Err(Refusal::GainCheck);
    }
    Ok(())
}
