//! The hold of a stop of category 2 (SS2), written once: the torque that keeps the arm where it
//! stopped, `τ = g(q) + K (q_hold − q) − D q̇`, each joint clamped to the model's torque limit
//! ([`hold_torque`]), with gains sized from the arm at the pose ([`HoldGains::sized_for`]: the
//! mass matrix itself, `K = ω² M`, `D = 2 ζ ω M`, so every mode of the arm, not only each joint
//! alone, has the one frequency and damping ratio), as the
//! command a profile encodes ([`hold_command`]), and what the hold gives the affected joint's drive
//! ([`AffectedHold`], [`AffectedDrive`]). Pure: no state, no profile; the master feeds it the last
//! valid states.

use nalgebra::{RealField, SMatrix, SVector};

use crate::dynamics::{crba, gravity};
use crate::kinematics::{forward_kinematics, Data};
use crate::law::{Command, LawError};
use crate::linalg::all_finite;
use crate::model::Model;

/// The natural frequency [`HoldGains::for_arm`] sizes the hold for, rad/s: stiff enough that a
/// 20 N push at the tool of the default arm moves it less than 20 mm (the tool's compliance is
/// `J M⁻¹ Jᵀ / ω²`: 19.5 mm at ω = 50, `host-sim/tests/push_after_stop.rs`), well below the
/// control rate (1 kHz: `2ζω·T` = 0.12 for the coupled damper; 256 Hz: 0.47), so the bus's one
/// period of delay does not matter.
pub const HOLD_NATURAL_FREQUENCY_RAD_S: f64 = 60.0;

/// The damping ratio [`HoldGains::for_arm`] sizes the hold for: critical, no overshoot.
pub const HOLD_DAMPING_RATIO: f64 = 1.0;

/// How far the hold bears further anomalies (`BusMaster::set_hold_limits`): a short gap in a
/// healthy drive's replies is ridden through, a drive lost for good joins the affected joints,
/// and the hold ends (SS1, `HoldLoss` in the stop reason) only when it cannot be kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct HoldLimits {
    /// In the hold, deadlines in a row a healthy joint's last valid state may stand in for its
    /// missing reply (a lost frame, a late one) before its drive counts as lost and joins the
    /// affected joints (in operation the profile's `hold_cycles` rules). Default 10: 10 ms at
    /// 1 kHz, short against the hold's own time scale (1/ω = 17 ms), and ten frames lost in a row
    /// at a 10 % loss rate happen once in 10¹⁰.
    pub gap_cycles: u8,
    /// Affected joints the hold carries at most: one more lost, faulted or reading nonsense ends
    /// it (SS1, `HoldLoss::TooManyAffected`). Default 3 of the default arm's 7: more than that
    /// lost at once says the bus itself is gone, and each drive's own safe state is the better
    /// stop.
    pub max_affected_joints: u8,
    /// Deadlines in a row a healthy joint's hold torque may stay at its torque limit before the
    /// hold counts as not carrying the arm (SS1, `HoldLoss::Saturated`); 0: never. Default 200
    /// (0.2 s at 1 kHz: a push or a settling transient clips for a few periods, a load the joint
    /// cannot carry for good).
    pub saturation_cycles: u16,
}

impl Default for HoldLimits {
    fn default() -> Self {
        Self { gap_cycles: 10, max_affected_joints: 3, saturation_cycles: 200 }
    }
}

/// What a master latched when it entered the hold ([`super::Stage::Holding`]), and the joints
/// that joined it since.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Latched<S: RealField + Copy, const N: usize> {
    /// The first affected joint (the hold's cause, [`super::Stage::Holding`]'s).
    pub(crate) joint: usize,
    /// Every affected joint (bit `j`): the first, and each drive lost, faulted or reading
    /// nonsense since (`HoldLimits`).
    pub(crate) affected: u32,
    /// The pose held: every joint's last valid position at the stop, rad.
    pub(crate) q_hold_rad: SVector<S, N>,
    /// The gains, sized at that pose ([`HoldGains::for_arm`]), their coupled spring and damper
    /// those of the healthy joints with the affected ones free ([`HoldGains::without`]).
    pub(crate) gains: HoldGains<S, N>,
    /// The mass matrix at the pose held, every joint's (what [`HoldGains::without`] reduces).
    pub(crate) mass_kg_m2: SMatrix<S, N, N>,
    /// What each affected joint's drive was last commanded to do ([`AffectedDrive`]).
    pub(crate) drives: [AffectedDrive; N],
    /// Deadlines in a row each healthy joint's hold torque has been at its torque limit.
    pub(crate) saturated: [u16; N],
}

impl<S: RealField + Copy, const N: usize> Latched<S, N> {
    /// What joint `j`'s drive was last commanded to do in the hold ([`AffectedDrive::Nothing`]
    /// for a healthy joint or before its first command).
    pub(crate) fn drive(&self, j: usize) -> AffectedDrive {
        self.drives.get(j).copied().unwrap_or(AffectedDrive::Nothing)
    }
}

/// What the affected joint's drive does in the hold, as its profile commands it
/// (`Profile::hold_affected`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AffectedDrive {
    /// Nothing: zero torque (a drive that cannot be reached, or whose reading is nonsense).
    Nothing,
    /// Its drive-local damping (zero torque, `−d q̇` in the drive's own loop).
    Damping,
    /// Its own position hold at the latched position, with gravity feedforward (a Damiao motor's
    /// MIT PD on its own sensor: a motor that stopped answering may still listen; a native drive's
    /// safe state with the `safe_stiffness` written at bring-up, entered by `go_safe`).
    PositionHold,
    /// Its stop (quick stop), then torque off with its holding brake where the joint has one (a
    /// CiA 402 drive: that node only).
    StopAndBrake,
}

/// What the hold gives the affected joint, for its profile to command what its drive can still do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AffectedHold<S> {
    /// The joint (0-based).
    pub joint: usize,
    /// Its latched position, rad.
    pub q_hold_rad: S,
    /// The hold's stiffness at the joint ([`HoldGains`]), N·m/rad.
    pub stiffness_nm_rad: S,
    /// The hold's damping at the joint, N·m·s/rad.
    pub damping_nm_s_rad: S,
    /// The hold's torque at the joint, N·m: its gravity (the others where they are, this one at
    /// its latched position) and the others' coupled spring and damper through the mass matrix
    /// ([`hold_torque`]), clamped to its torque limit: the feedforward of its own hold.
    pub feedforward_nm: S,
}

/// Gains of the hold: a spring and a damper coupled as the arm's inertia is (`K = ω² M`,
/// `D = 2 ζ ω M`, [`hold_torque`]), and their diagonals for what a drive runs on its own joint
/// (its drive-local damping, a Damiao motor's PD).
///
/// A diagonal damper `2 ζ ω M_jj` run by the master at the bus rate is unstable on the arm's
/// fast coupled modes (`M⁻¹` has eigenvalues far above `1/M_jj`: tried on `bus-fd-1khz`, it
/// drove two joints past their speed limits); the coupled one gives every mode `2 ζ ω`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldGains<S: RealField + Copy, const N: usize> {
    /// Each joint's stiffness alone (the diagonal of `K`), N·m/rad.
    pub stiffness_nm_rad: SVector<S, N>,
    /// Each joint's damping alone (the diagonal of `D`), N·m·s/rad.
    pub damping_nm_s_rad: SVector<S, N>,
    /// The mass matrix at the hold pose, kg·m².
    pub mass_kg_m2: SMatrix<S, N, N>,
    /// ω, rad/s.
    pub natural_frequency_rad_s: S,
    /// ζ of the coupled damper (0: no damper in the master's torque, the drives run it).
    pub damping_ratio: S,
}

impl<S: RealField + Copy, const N: usize> HoldGains<S, N> {
    /// Gains sized from the arm at the pose `q_rad`: `K = ω² M(q)`, `D = 2 ζ ω M(q)` give every
    /// mode of the arm the natural frequency `natural_frequency_rad_s` (ω) and the damping ratio
    /// `damping_ratio` (ζ); joint `j` alone, the others held, is a mass `M_jj` on the spring
    /// `K_j = M_jj ω²` with the damper `D_j = 2 ζ ω M_jj` (the diagonals). `data` is the
    /// kinematics' workspace (overwritten).
    ///
    /// # Errors
    /// [`LawError::NonFiniteInput`] for a non-finite pose, frequency or ratio;
    /// [`LawError::NonFiniteOutput`] if the gains come out non-finite.
    pub fn sized_for(
        model: &Model<S, N>,
        data: &mut Data<S, N>,
        q_rad: &SVector<S, N>,
        natural_frequency_rad_s: S,
        damping_ratio: S,
    ) -> Result<Self, LawError> {
        if !all_finite(q_rad) || !natural_frequency_rad_s.is_finite() || !damping_ratio.is_finite() {
            return Err(LawError::NonFiniteInput);
        }
        forward_kinematics(model, data, q_rad);
        let m = crba(model, data);
        let w = natural_frequency_rad_s;
        let two: S = nalgebra::convert(2.0);
        let diagonal = m.diagonal();
        let gains = Self {
            stiffness_nm_rad: diagonal * (w * w),
            damping_nm_s_rad: diagonal * (two * damping_ratio * w),
            mass_kg_m2: m,
            natural_frequency_rad_s: w,
            damping_ratio,
        };
        if all_finite(&gains.stiffness_nm_rad) && all_finite(&gains.damping_nm_s_rad) && all_finite(&gains.mass_kg_m2) {
            Ok(gains)
        } else {
            Err(LawError::NonFiniteOutput)
        }
    }

    /// The gains of the hold when the joints of `affected` (bit `j`) are not the master's: the
    /// coupled spring and damper (`mass_kg_m2`) over the inertia the healthy joints feel with
    /// the affected ones free, the Schur complement `M_hh − M_ha M_aa⁻¹ M_ah` (zero in the
    /// affected rows and columns); the diagonals stay each joint's own (what an affected drive
    /// runs on its own joint).
    ///
    /// The affected joints are not rigid: their drives hold them on their own (a native drive's
    /// safe-state hold, a Damiao motor's PD) or not at all, and a mode in which a healthy and an
    /// affected joint turn against each other (two axes nearly aligned: the default arm's J1 and
    /// J3) has far less inertia than the healthy joint alone. Sized on `M_hh`, the master's
    /// damper, sampled at the bus rate with its one period of delay, drove that mode unstable
    /// (the campaign's stale-counter row: the affected J3 against J1, then the wrist, 48 mm);
    /// sized on the complement, every mode of the healthy joints has ω and ζ at whatever the
    /// affected ones do.
    ///
    /// # Errors
    /// [`LawError::MassNotPositiveDefinite`] if a pivot of the elimination is not positive (the mass
    /// matrix is not positive definite); [`LawError::NonFiniteOutput`] if the result is not finite.
    #[inline(never)]
    pub fn without(&self, affected: u32) -> Result<Self, LawError> {
        let mut m = self.mass_kg_m2;
        for a in 0..N {
            if affected & (1u32 << (a & 31)) == 0 {
                continue;
            }
            let pivot = m.get((a, a)).copied().unwrap_or_else(S::zero);
            if !(pivot > S::zero()) {
                return Err(LawError::MassNotPositiveDefinite { pivot: a });
            }
            let col = m.column(a).into_owned();
            let row = m.row(a).into_owned();
            m -= col * row / pivot;
            m.column_mut(a).fill(S::zero());
            m.row_mut(a).fill(S::zero());
        }
        if !all_finite(&m) {
            return Err(LawError::NonFiniteOutput);
        }
        Ok(Self { mass_kg_m2: m, ..*self })
    }

    /// [`HoldGains::sized_for`] at [`HOLD_NATURAL_FREQUENCY_RAD_S`] and [`HOLD_DAMPING_RATIO`].
    ///
    /// # Errors
    /// As [`HoldGains::sized_for`].
    pub fn for_arm(model: &Model<S, N>, data: &mut Data<S, N>, q_rad: &SVector<S, N>) -> Result<Self, LawError> {
        Self::sized_for(
            model,
            data,
            q_rad,
            nalgebra::convert(HOLD_NATURAL_FREQUENCY_RAD_S),
            nalgebra::convert(HOLD_DAMPING_RATIO),
        )
    }
}

/// The hold's torque at the state `q_rad`, `qd_rad_s` toward `q_hold_rad`:
/// `τ = g(q) + M (ω² (q_hold − q) − 2 ζ ω q̇)` with `M`, ω and ζ from `gains` (the mass matrix at
/// the hold pose), gravity from the model's dynamics at `q`, each joint clamped to
/// `±torque_limit_nm`. `data` is the kinematics' workspace (overwritten).
///
/// # Errors
/// [`LawError::NonFiniteInput`] for a non-finite position, speed, hold pose or gain (or a NaN or
/// negative torque limit in the model);
/// [`LawError::NonFiniteOutput`] if the torque comes out non-finite (never a NaN torque).
pub fn hold_torque<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &mut Data<S, N>,
    q_hold_rad: &SVector<S, N>,
    q_rad: &SVector<S, N>,
    qd_rad_s: &SVector<S, N>,
    gains: &HoldGains<S, N>,
) -> Result<SVector<S, N>, LawError> {
    if !(all_finite(q_hold_rad)
        && all_finite(q_rad)
        && all_finite(qd_rad_s)
        && all_finite(&gains.mass_kg_m2)
        && gains.natural_frequency_rad_s.is_finite()
        && gains.damping_ratio.is_finite())
    {
        return Err(LawError::NonFiniteInput);
    }
    forward_kinematics(model, data, q_rad);
    let w = gains.natural_frequency_rad_s;
    let two: S = nalgebra::convert(2.0);
    let accel = (q_hold_rad - q_rad) * (w * w) - qd_rad_s * (two * gains.damping_ratio * w);
    let mut tau = gravity(model, data) + gains.mass_kg_m2 * accel;
    for (t, joint) in tau.iter_mut().zip(model.joints.iter()) {
        let limit = joint.torque_limit_nm;
        if !(limit >= S::zero()) {
            // A NaN or negative limit: no torque this joint could be trusted with.
            return Err(LawError::NonFiniteInput);
        }
        *t = t.min(limit).max(-limit);
    }
    if all_finite(&tau) {
        Ok(tau)
    } else {
        Err(LawError::NonFiniteOutput)
    }
}

/// The hold's command at the state `q_rad`, `qd_rad_s` (each affected joint's taken at its
/// latched position and at rest: its reading is not trusted), as a law's command for the profile
/// to encode: `torque_nm` = `u_nm` = [`hold_torque`] with the latched gains (their coupled spring
/// and damper over the healthy joints, the affected ones free: [`HoldGains::without`]; the
/// drives' diagonal local damping, `2 ζ ω M_jj` each, let a 20 N push at the tool of the default
/// arm grow into a wrist oscillation past a speed limit), each affected joint's its feedforward
/// (its hold's torque at its latched position: a drive that still listens and holds its joint in
/// its safe state latches it as the torque it holds with), the rest zero. What each affected
/// joint's drive is given: [`affected_hold`].
///
/// # Errors
/// As [`hold_torque`].
pub(crate) fn hold_command<S: RealField + Copy, const N: usize>(
    model: &Model<S, N>,
    data: &mut Data<S, N>,
    latched: &Latched<S, N>,
    q_rad: &SVector<S, N>,
    qd_rad_s: &SVector<S, N>,
) -> Result<Command<S, N>, LawError> {
    let l = latched;
    let (mut q, mut qd) = (*q_rad, *qd_rad_s);
    for (j, ((x, v), h)) in q.iter_mut().zip(qd.iter_mut()).zip(l.q_hold_rad.iter()).enumerate() {
        if l.affected & (1u32 << (j & 31)) != 0 {
            *x = *h;
            *v = S::zero();
        }
    }
    let tau = hold_torque(model, data, &l.q_hold_rad, &q, &qd, &l.gains)?;
    let mut saturated = [false; N];
    for ((s, t), joint) in saturated.iter_mut().zip(tau.iter()).zip(model.joints.iter()) {
        *s = t.abs() >= joint.torque_limit_nm;
    }
    Ok(Command {
        torque_nm: tau,
        saturated,
        u_nm: tau,
        eta_nm: SVector::zeros(),
        pose_error: nalgebra::Vector6::zeros(),
        damping: S::zero(),
        mass_damping: S::zero(),
    })
}

/// What the hold gives affected joint `j` ([`AffectedHold`]) with the hold's torque `tau_nm`
/// ([`hold_command`]'s): its latched position, its own stiffness and damping (the diagonals),
/// its feedforward.
pub(crate) fn affected_hold<S: RealField + Copy, const N: usize>(
    latched: &Latched<S, N>,
    j: usize,
    tau_nm: &SVector<S, N>,
) -> AffectedHold<S> {
    let at = |v: &SVector<S, N>| v.get(j).copied().unwrap_or_else(S::zero);
    AffectedHold {
        joint: j,
        q_hold_rad: at(&latched.q_hold_rad),
        stiffness_nm_rad: at(&latched.gains.stiffness_nm_rad),
        damping_nm_s_rad: at(&latched.gains.damping_nm_s_rad),
        feedforward_nm: at(tau_nm),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Q: [f64; 7] = [0.1, -0.4, 0.2, 1.5, -0.3, 0.6, 0.2];
    /// ω² of the hold, 1/s².
    const W2: f64 = HOLD_NATURAL_FREQUENCY_RAD_S * HOLD_NATURAL_FREQUENCY_RAD_S;
    /// 2ζω of the hold, 1/s.
    const W2Z: f64 = 2.0 * HOLD_DAMPING_RATIO * HOLD_NATURAL_FREQUENCY_RAD_S;

    fn at_rest() -> (Model<f64, 7>, SVector<f64, 7>) {
        (Model::r2(), SVector::from_column_slice(&Q))
    }

    #[test]
    fn at_the_hold_pose_and_at_rest_the_torque_is_gravity() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        let tau = hold_torque(&model, &mut data, &q, &q, &SVector::zeros(), &gains).unwrap();
        forward_kinematics(&model, &mut data, &q);
        let g = gravity(&model, &data);
        assert!((tau - g).amax() < 1e-12, "{tau} vs {g}");
        assert!(g.amax() > 1.0, "the pose loads the arm");
    }

    #[test]
    fn the_spring_pulls_toward_the_hold_pose_and_the_damper_brakes() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        forward_kinematics(&model, &mut data, &q);
        let g = gravity(&model, &data);
        let mut q_hold = q;
        q_hold[3] += 0.001;
        let mut qd = SVector::zeros();
        qd[1] = 0.05;
        let tau = hold_torque(&model, &mut data, &q_hold, &q, &qd, &gains).unwrap();
        // τ = g + M (ω² Δq − 2ζω q̇), ω = 50, ζ = 1: coupled as the inertia is.
        let m = gains.mass_kg_m2;
        for j in 0..7 {
            let expected = g[j] + W2 * m[(j, 3)] * 0.001 - W2Z * m[(j, 1)] * 0.05;
            assert!((tau[j] - expected).abs() < 1e-12, "joint {j}: {} vs {expected}", tau[j]);
        }
        // Each joint alone: its own spring and damper, the diagonals.
        assert!((gains.stiffness_nm_rad[3] - W2 * m[(3, 3)]).abs() < 1e-12);
        assert!((tau[0] - g[0]).abs() > 1e-6, "joint 0 feels the others' spring and damper through M");
    }

    #[test]
    fn gains_are_sized_from_the_mass_matrix_for_60_rad_s_critically_damped() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        forward_kinematics(&model, &mut data, &q);
        let m = crba(&model, &data);
        for j in 0..7 {
            assert!(m[(j, j)] > 0.0);
            assert!((gains.stiffness_nm_rad[j] - W2 * m[(j, j)]).abs() < 1e-9);
            assert!((gains.damping_nm_s_rad[j] - W2Z * m[(j, j)]).abs() < 1e-9);
            // ω = √(K/M), ζ = D / (2 √(K M)).
            let w = (gains.stiffness_nm_rad[j] / m[(j, j)]).sqrt();
            let zeta = gains.damping_nm_s_rad[j] / (2.0 * (gains.stiffness_nm_rad[j] * m[(j, j)]).sqrt());
            assert!((w - 60.0).abs() < 1e-9 && (zeta - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn each_joint_is_clamped_to_its_torque_limit() {
        let (mut model, q) = at_rest();
        for joint in &mut model.joints {
            joint.torque_limit_nm = 2.0;
        }
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        let q_hold = q.add_scalar(1.0);
        let tau = hold_torque(&model, &mut data, &q_hold, &q, &SVector::zeros(), &gains).unwrap();
        assert!(tau.amax() <= 2.0);
        assert_eq!(tau[3], 2.0);
        let tau = hold_torque(&model, &mut data, &q, &q_hold, &SVector::zeros(), &gains).unwrap();
        assert_eq!(tau[3], -2.0);
    }

    #[test]
    fn a_non_finite_input_is_an_error_never_a_nan_torque() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        let zero = SVector::<f64, 7>::zeros();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut x = q;
            x[2] = bad;
            assert_eq!(hold_torque(&model, &mut data, &x, &q, &zero, &gains), Err(LawError::NonFiniteInput));
            assert_eq!(hold_torque(&model, &mut data, &q, &x, &zero, &gains), Err(LawError::NonFiniteInput));
            assert_eq!(hold_torque(&model, &mut data, &q, &q, &x, &gains), Err(LawError::NonFiniteInput));
            let mut g = gains;
            g.mass_kg_m2[(4, 2)] = bad;
            assert_eq!(hold_torque(&model, &mut data, &q, &q, &zero, &g), Err(LawError::NonFiniteInput));
            let mut g = gains;
            g.natural_frequency_rad_s = bad;
            assert_eq!(hold_torque(&model, &mut data, &q, &q, &zero, &g), Err(LawError::NonFiniteInput));
            let mut g = gains;
            g.damping_ratio = bad;
            assert_eq!(hold_torque(&model, &mut data, &q, &q, &zero, &g), Err(LawError::NonFiniteInput));
            assert_eq!(HoldGains::for_arm(&model, &mut data, &x), Err(LawError::NonFiniteInput));
            assert_eq!(HoldGains::sized_for(&model, &mut data, &q, bad, 1.0), Err(LawError::NonFiniteInput));
        }
        let mut broken = model;
        broken.joints[1].torque_limit_nm = f64::NAN;
        assert_eq!(
            hold_torque(&broken, &mut data, &q, &q, &zero, &gains),
            Err(LawError::NonFiniteInput),
            "a NaN limit gives an error, not a NaN torque"
        );
    }

    /// A latched hold at `q` with the joints of `affected` not the master's.
    fn latched_at(model: &Model<f64, 7>, q: &SVector<f64, 7>, first: usize, affected: u32) -> Latched<f64, 7> {
        let full = HoldGains::for_arm(model, &mut Data::default(), q).unwrap();
        let gains = full.without(affected).unwrap();
        Latched {
            joint: first,
            affected,
            q_hold_rad: *q,
            gains,
            mass_kg_m2: full.mass_kg_m2,
            drives: [AffectedDrive::Nothing; 7],
            saturated: [0; 7],
        }
    }

    #[test]
    fn the_hold_command_gives_the_affected_joint_its_gravity_and_the_others_their_coupled_hold() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let latched = latched_at(&model, &q, 3, 1 << 3);
        let m = latched.gains.mass_kg_m2;
        let mut q_now = q;
        q_now[3] = 9.0; // the affected joint's reading is not used
        q_now[1] += 0.001;
        let mut qd = SVector::zeros();
        qd[3] = 100.0;
        let cmd = hold_command(&model, &mut data, &latched, &q_now, &qd).unwrap();
        let a = affected_hold(&latched, 3, &cmd.torque_nm);
        let mut at = q;
        at[1] += 0.001;
        forward_kinematics(&model, &mut data, &at);
        let g = gravity(&model, &data);
        assert_eq!(cmd.torque_nm[3], a.feedforward_nm, "the affected joint's feedforward");
        assert_eq!(cmd.torque_nm, cmd.u_nm);
        // The affected joint is free in the healthy joints' spring: its feedforward is its gravity
        // (the others where they are, it at its latched position).
        assert!((a.feedforward_nm - g[3]).abs() < 1e-9, "{} vs {}", a.feedforward_nm, g[3]);
        assert_eq!((a.joint, a.q_hold_rad), (3, q[3]));
        let full = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        assert_eq!((a.stiffness_nm_rad, a.damping_nm_s_rad), (full.stiffness_nm_rad[3], full.damping_nm_s_rad[3]));
        // The others feel only their own displacement, through the complement.
        for j in [0, 1, 2, 4, 5, 6] {
            let expected = g[j] - W2 * m[(j, 1)] * 0.001;
            assert!((cmd.torque_nm[j] - expected).abs() < 1e-9, "joint {j}: {} vs {expected}", cmd.torque_nm[j]);
        }
    }

    #[test]
    fn without_the_affected_joints_the_mass_matrix_is_the_healthy_joints_inertia_with_those_free() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        let affected = (1 << 0) | (1 << 2) | (1 << 5);
        let s = gains.without(affected).unwrap();
        // The Schur complement M_hh − M_ha M_aa⁻¹ M_ah is the inverse of (M⁻¹)_hh: the inertia the
        // healthy joints feel when the affected ones take no torque.
        let inv = gains.mass_kg_m2.try_inverse().unwrap();
        let healthy = [1usize, 3, 4, 6];
        let sub = nalgebra::SMatrix::<f64, 4, 4>::from_fn(|r, c| inv[(healthy[r], healthy[c])]);
        let want = sub.try_inverse().unwrap();
        for (r, &hr) in healthy.iter().enumerate() {
            for (c, &hc) in healthy.iter().enumerate() {
                assert!((s.mass_kg_m2[(hr, hc)] - want[(r, c)]).abs() < 1e-9, "({hr}, {hc})");
            }
        }
        for a in [0, 2, 5] {
            assert!(s.mass_kg_m2.row(a).amax() == 0.0 && s.mass_kg_m2.column(a).amax() == 0.0);
        }
        // Lighter than the healthy joints alone, and the diagonals stay each joint's own.
        assert!(s.mass_kg_m2[(1, 1)] < gains.mass_kg_m2[(1, 1)]);
        assert_eq!((s.stiffness_nm_rad, s.damping_nm_s_rad), (gains.stiffness_nm_rad, gains.damping_nm_s_rad));
        assert_eq!(gains.without(0).unwrap(), gains);
        let mut bad = gains;
        bad.mass_kg_m2[(2, 2)] = -1.0;
        assert_eq!(bad.without(1 << 2), Err(LawError::MassNotPositiveDefinite { pivot: 2 }));
    }

    #[test]
    fn the_f32_hold_matches_the_f64_one() {
        let (model, q) = at_rest();
        let mut data = Data::default();
        let gains = HoldGains::for_arm(&model, &mut data, &q).unwrap();
        let q_hold = q.add_scalar(0.01);
        let qd = SVector::<f64, 7>::repeat(0.1);
        let tau = hold_torque(&model, &mut data, &q_hold, &q, &qd, &gains).unwrap();
        let model32 = Model::<f32, 7>::r2();
        let mut data32 = Data::default();
        let (q32, q_hold32, qd32) = (q.cast::<f32>(), q_hold.cast::<f32>(), qd.cast::<f32>());
        let gains32 = HoldGains::for_arm(&model32, &mut data32, &q32).unwrap();
        let tau32 = hold_torque(&model32, &mut data32, &q_hold32, &q32, &qd32, &gains32).unwrap();
        assert!((tau32.cast::<f64>() - tau).amax() < 1e-3 * (1.0 + tau.amax()), "{tau32} vs {tau}");
    }
}
