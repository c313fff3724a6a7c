//! Scenario → rig: everything a run needs, built from a scenario file and an arm.
//!
//! The arm ([`arm`]: a URDF or the built-in one), the bus layout ([`layout_for_kind`]), the
//! controller with its law, gains and reference and the master's configuration ([`setup_on`]),
//! the simulated drives' options ([`drive_options`]), the in-process bus with its faults
//! ([`bus_for`]) and the simulator's wall, forces and recorder ([`wall_of`], [`wrench_fn`],
//! [`recorder_for`]); each profile's rig puts them together ([`crate::rig::played::profile_rig_for`]
//! over its [`crate::rig::profile::HostProfile`]). The demo, the fault campaign, fuzz, soak, the
//! two programs and the conformance suite all assemble their runs here.

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Reference};
use armbus_firmware::model::Model;
use armbus_firmware::runtime::RuntimeConfig;
use armbus_protocol::{BusKind, Layout};
use nalgebra::{SVector, Vector3, Vector6};

use crate::bus::inproc::{BusMode, InProcessBus};
use crate::formats::scenario::{law, Scenario};
use crate::formats::urdf::{self, Chain, UrdfError};
use crate::sim::drive::{DriveOptions, Latch};
use crate::sim::faults::FaultInjector;
use crate::sim::node::Recorder;
use crate::Error;

pub use crate::MAX_JOINTS;

/// The built-in arm as a [`Chain`].
pub fn builtin_chain() -> Chain {
    let m = Model::<f64, 7>::r2();
    Chain {
        joints: m.joints.to_vec(),
        joint_names: (1..=7).map(|i| format!("J{i}")).collect(),
        tip_translation_m: m.tip_translation_m,
        tip_rotation: m.tip_rotation,
        tip: "tip".into(),
        massless_links: vec![],
    }
}

/// The OpenArm v1.0 arm's URDF (`host-sim/arms/openarm/`, Apache-2.0, Enactic).
pub const OPENARM_URDF: &str = include_str!("../../arms/openarm/openarm_v10_arm.urdf");
/// Its tip frame.
pub const OPENARM_TIP: &str = "openarm_tool";
/// The names of the built-in arms (`[arm] builtin = ...`), kept with the arm format below the rig.
pub use crate::formats::urdf::BUILT_IN_ARMS;

/// A built-in arm by name: `r2` (the default arm) or `openarm` (the OpenArm v1.0 arm, tip
/// `openarm_tool` unless `tip` names another frame of it; its joints may be fixed like a URDF's).
///
/// # Errors
/// An unknown name, or a `tip`/`fix` the arm does not have.
pub fn builtin_arm(name: &str, tip: Option<&str>, fix: &[String]) -> Result<Chain, UrdfError> {
    match name {
        "openarm" => urdf::load_str(OPENARM_URDF, Some(tip.unwrap_or(OPENARM_TIP)), fix),
        "r2" => arm(None, tip, fix),
        other => {
            Err(UrdfError::BuiltIn(format!("unknown built-in arm `{other}`; built-in: {}", BUILT_IN_ARMS.join(", "))))
        }
    }
}

/// The arm a command names: a URDF or the built-in arm (whose tip is `tip` and whose joints
/// `J1`..`J7` cannot be frozen: a tip or a joint to fix that it does not have is an error).
///
/// # Errors
/// The URDF's, or a `tip`/`fix` the built-in arm does not have.
pub fn arm(urdf_path: Option<&std::path::Path>, tip: Option<&str>, fix: &[String]) -> Result<Chain, UrdfError> {
    match urdf_path {
        Some(p) => urdf::load(p, tip, fix),
        None => {
            let chain = builtin_chain();
            if let Some(t) = tip.filter(|t| *t != chain.tip) {
                return Err(UrdfError::BuiltIn(format!(
                    "tip frame `{t}`: the built-in arm's tip is `{}` (give --urdf for another arm)",
                    chain.tip
                )));
            }
            if let Some(f) = fix.first() {
                return Err(UrdfError::BuiltIn(format!(
                    "joint `{f}` to fix: the built-in arm's joints cannot be frozen (give --urdf)"
                )));
            }
            Ok(chain)
        }
    }
}

/// The torque LSB exponent of every joint with drive-local damping: `2^-8` N·m, ±128 N·m.
pub const LOCAL_DAMPING_TORQUE_LSB_EXP: i8 = -8;

/// The layout of a bus kind for N joints with drive-local damping, as the master sets it up
/// ([`LOCAL_DAMPING_TORQUE_LSB_EXP`], the default damping scale).
///
/// # Errors
/// A joint count the damped layout does not hold.
pub fn damped_layout_for_kind(n: usize, kind: BusKind) -> Result<Layout, Error> {
    let exps = [armbus_protocol::layout::DEFAULT_DAMPING_LSB_EXP; armbus_protocol::id::MAX_NODES];
    Ok(Layout::uniform(kind, n, LOCAL_DAMPING_TORQUE_LSB_EXP)?.with_local_damping(exps.get(..n).unwrap_or(&[]))?)
}

/// The layout of a bus kind for N joints.
pub fn layout_for_kind(n: usize, kind: BusKind) -> Result<Layout, Error> {
    if n == 7 {
        Ok(Layout::r2(kind))
    } else {
        Ok(Layout::uniform(kind, n, -8)?)
    }
}

/// What a run of one law needs: the bus layout, the controller, its reference and configuration,
/// the start pose.
pub struct Setup<const N: usize> {
    /// Bus layout.
    pub layout: Layout,
    /// The law with its gains and the arm model.
    pub controller: Controller<f64, N>,
    /// The reference: hold the start pose.
    pub reference: Reference<f64, N>,
    /// The master's configuration.
    pub config: RuntimeConfig,
    /// Start pose.
    pub q0: SVector<f64, N>,
}

/// The setup of one law of a scenario.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn setup<const N: usize>(scenario: &Scenario, chain: &Chain, law_name: &str) -> Result<Setup<N>, Error> {
    setup_on::<N>(scenario, chain, law_name, None)
}

/// The setup of one law of a scenario on a bus kind (`None`: the scenario's; the ideal bus is FD).
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn setup_on<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    kind: Option<BusKind>,
) -> Result<Setup<N>, Error> {
    let gravity = scenario.gravity_m_s2();
    let model = chain.model::<N>(gravity)?;
    let l = law::<N>(law_name).ok_or_else(|| Error::invalid("law", format!("unknown law {law_name}")))?;
    let gains = scenario.gains::<N>()?;
    let q0 = scenario.start::<N>()?;
    check_against_arm(scenario, &model, &q0)?;
    let controller = Controller::new(model, l, gains);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let config = runtime_config(scenario);
    let layout = layout_of::<N>(scenario, kind)?;
    Ok(Setup { layout, controller, reference, config, q0 })
}

/// The firmware master's configuration of a scenario (its period, command delay and timing, the
/// gain check, the drives' damping fraction).
pub fn runtime_config(scenario: &Scenario) -> RuntimeConfig {
    RuntimeConfig {
        period_us: scenario.control.period_us,
        command_delay_periods: scenario.delay_periods(),
        command_timing: scenario.control.command_timing,
        gain_check: true,
        damping_fraction_permille: (scenario.drive.damping_fraction * 1000.0).round() as u16,
        ..Default::default()
    }
}

/// The bus layout of a scenario for N joints on a bus kind (`None`: the scenario's; the ideal bus
/// is FD), with drive-local damping if its drives have it.
///
/// # Errors
/// A joint count the layout does not hold.
pub fn layout_of<const N: usize>(scenario: &Scenario, kind: Option<BusKind>) -> Result<Layout, Error> {
    let kind =
        kind.unwrap_or(if scenario.bus.kind == "classic" { BusKind::Classic } else { BusKind::Fd { brs: true } });
    if scenario.drive.local_damping {
        // τ_ff = τ + d q̇ grows with the speed (d ≈ 100 N·m·s/rad moves it by 100 N·m per rad/s):
        // every joint gets the shoulder's ±128 N·m (docs/control.md).
        damped_layout_for_kind(N, kind)
    } else {
        layout_for_kind(N, kind)
    }
}

/// What can only be checked once the arm is known: the start pose within the joint limits,
/// every fault's node one of the arm's drives, `[motion]`'s per-joint limits and the targets'
/// postures of the arm's joint count.
///
/// # Errors
/// The field, as a [`crate::formats::scenario::ScenarioError`].
pub fn check_against_arm<const N: usize>(
    scenario: &Scenario,
    model: &armbus_firmware::model::Model<f64, N>,
    q0: &SVector<f64, N>,
) -> Result<(), Error> {
    use crate::formats::scenario::ScenarioError;
    for (j, (q, joint)) in q0.iter().zip(model.joints.iter()).enumerate() {
        let (lo, hi) = joint.position_limits_rad;
        if !(lo..=hi).contains(q) {
            let reason = format!("{q} rad is outside joint {}'s limits [{lo}, {hi}] rad", j + 1);
            return Err(ScenarioError { field: format!("start.q[{j}]"), reason }.into());
        }
    }
    for (i, f) in scenario.faults.iter().enumerate() {
        if f.node.is_some_and(|n| usize::from(n) > N) {
            let reason = format!("the arm has {N} drives (nodes 1..={N})");
            return Err(ScenarioError { field: format!("fault[{i}].node"), reason }.into());
        }
    }
    if let Some(m) = &scenario.motion {
        m.config::<N>(model)?;
    }
    for (i, t) in scenario.targets.iter().enumerate() {
        t.target::<N>(i)?;
    }
    Ok(())
}

/// The controller of one law of a scenario and the reference holding its start pose, as the
/// masters of the profiles the simulator plays take them ([`scaled_controller`]).
pub type ScaledLaw<const N: usize> = (Controller<f64, N>, Reference<f64, N>);

/// The controller of one law of a scenario with its gains times `gain_scale`, checked against the
/// arm, and the reference holding the start pose (the masters of the profiles the simulator plays).
///
/// # Errors
/// An arm, law, gains or start pose that do not fit N joints.
pub fn scaled_controller<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<ScaledLaw<N>, Error> {
    let model = chain.model::<N>(scenario.gravity_m_s2())?;
    let l = law::<N>(law_name).ok_or_else(|| Error::invalid("law", format!("unknown law {law_name}")))?;
    let mut gains = scenario.gains::<N>()?;
    gains.stiffness *= gain_scale;
    gains.damping *= gain_scale;
    gains.joint_stiffness *= gain_scale;
    gains.joint_damping *= gain_scale;
    let q0 = scenario.start::<N>()?;
    check_against_arm(scenario, &model, &q0)?;
    let controller = Controller::new(model, l, gains);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    Ok((controller, reference))
}

/// Checks a scenario against its arm before anything runs (see [`check_against_arm`]).
///
/// # Errors
/// The arm's model, the start pose, or a field that does not fit the arm.
pub fn check_scenario<const N: usize>(scenario: &Scenario, chain: &Chain) -> Result<(), Error> {
    let gravity = scenario.gravity_m_s2();
    let model = chain.model::<N>(gravity)?;
    scenario.gains::<N>()?;
    check_against_arm(scenario, &model, &scenario.start::<N>()?)
}

/// The drives' options of a scenario: the `[drive]` non-idealities, and the latch of its bus (the
/// collapsed delay on the ideal bus, replies latched at SYNC on the timed ones).
pub fn drive_options(s: &Scenario) -> DriveOptions {
    let d = &s.drive;
    DriveOptions {
        torque_lag_s: d.torque_lag_s,
        encoder_counts_per_rev: d.encoder_counts_per_rev,
        boot_us: 0,
        latch: if s.bus.real_timing() { Latch::OnSync } else { Latch::EndOfPeriod },
        torque_saturation_nm: d.torque_saturation_nm.unwrap_or(0.0),
        viscous_nm_s_rad: d.viscous_nm_s_rad,
        coulomb_nm: d.coulomb_nm,
        noise_position_rad: d.noise_position_rad,
        noise_velocity_rad_s: d.noise_velocity_rad_s,
        seed: d.seed,
        velocity_filter_hz: d.velocity_filter_hz,
        local_loop_hz: d.local_loop_hz,
        damping_max_nm_s_rad: d.damping_max_nm_s_rad.unwrap_or(0.0),
    }
}

/// The in-process bus of a scenario: ideal, or timed at its bit rates; with its faults.
pub fn bus_for(s: &Scenario, joints: usize) -> InProcessBus {
    let mode = if s.bus.real_timing() {
        BusMode::Timed { rates: bit_rates(s), drive_latency_us: DRIVE_LATENCY_US }
    } else {
        BusMode::Ideal
    };
    let mut bus = InProcessBus::new(mode, joints);
    bus.faults = FaultInjector::new(&s.faults, joints);
    bus
}

/// The simulated drives' latency from a SYNC to queueing the reply on the timed bus, µs (the
/// protocol allows 50, §3.3).
pub const DRIVE_LATENCY_US: u64 = 20;

fn bit_rates(s: &Scenario) -> armbus_protocol::timing::BitRates {
    armbus_protocol::timing::BitRates { nominal_bps: s.bus.nominal_bps, data_bps: s.bus.data_bps }
}

/// A scenario's `[arm] end_stops` and `end_stop_frequency_rad_s` on a plant at its start pose
/// `q0` (nothing said: the plant's default stops stay).
pub fn set_end_stops<const N: usize>(plant: &mut crate::sim::plant::Plant<N>, s: &Scenario, q0: &SVector<f64, N>) {
    use crate::sim::plant::EndStops;
    if s.arm.end_stops == Some(false) {
        plant.end_stops = None;
    } else if let Some(w) = s.arm.end_stop_frequency_rad_s {
        plant.end_stops = Some(EndStops::with_frequency(&plant.model, q0, w));
    }
}

/// A scenario's `[wall]`, if any.
pub fn wall_of(s: &Scenario) -> Option<crate::sim::plant::Wall> {
    s.wall.as_ref().map(|w| {
        let n = Vector3::from(w.normal);
        crate::sim::plant::Wall {
            normal: n / n.norm(),
            offset_m: w.offset_m,
            stiffness_n_m: w.stiffness_n_m,
            damping_n_s_m: w.damping_n_s_m,
        }
    })
}

/// A scenario's forces as the simulator's wrench ([`wrench`]).
pub fn wrench_fn(s: &Scenario) -> crate::sim::node::WrenchFn {
    let forces = s.clone();
    Box::new(move |t| wrench(&forces, t))
}

/// The recorder of a scenario's run from `q0`.
pub fn recorder_for<const N: usize>(s: &Scenario, q0: SVector<f64, N>) -> Recorder<N> {
    Recorder::new(s.period().clock_us(), s.period().cycles_in(s.duration_s), q0)
}

/// The external wrench of a scenario at time t (s since the first operational cycle).
pub fn wrench(s: &Scenario, t: f64) -> Vector6<f64> {
    let mut w = Vector6::zeros();
    for f in &s.forces {
        w += Vector6::from_column_slice(&f.wrench) * f.factor(t);
    }
    w
}
