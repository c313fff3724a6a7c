//! The CiA 402 profile put together (`docs/cia402.md`): the firmware's [`Cia402Master`], simulated
//! CiA 402 drives on nodes 1..=N ([`Cia402Node`]) and the arm, on the in-process bus, in lockstep,
//! as [`super::damiao::DamiaoRig`] is for Damiao motors.
//!
//! One period of [`Cia402Rig::step`] at time t: the drives' time-driven frames (heartbeats) and a
//! row of the recording ([`Cia402Node::poll`]); the master reads what is left, starts the cycle
//! (SYNC, one RPDO1 per drive, its heartbeat; or a bring-up SDO per drive) and puts its frames on
//! the bus, where they and the drives' answers (the TPDOs after the SYNC) are arbitrated and timed;
//! the arm moves to t + T; at its deadline (t + T − 100 µs) the master reads the TPDOs that have
//! arrived and runs the law; its RPDOs go out after the next SYNC.

use armbus_firmware::bus::CanBus;
use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Reference};
use armbus_firmware::runtime::cia402::{Cia402Config, Cia402Drive, Cia402Master};

use crate::bus::inproc::InProcessBus;
use crate::formats::scenario::{law, Scenario};
use crate::formats::urdf::Chain;
use crate::rig::assemble::{bus_for, check_against_arm, recorder_for, wall_of, wrench_fn};
use crate::rig::damiao::deadline_us;
use crate::rig::inproc::MasterPort;
use crate::sim::drive::cia402::dictionary::PEAK_PERMILLE;
use crate::sim::drive::cia402::Cia402Options;
use crate::sim::drives402::Cia402Node;
use crate::sim::faults::FaultInjector;
use crate::sim::plant::{Plant, PlantError};
use crate::Error;

/// A drive's rated torque where the scenario gives none, N·m.
pub const DEFAULT_RATED_NM: f64 = 10.0;

/// Master, drives and arm.
pub struct Cia402Rig<const N: usize> {
    /// The bus master on the CiA 402 profile.
    pub master: Cia402Master<f64, N>,
    /// The drives and the arm.
    pub sim: Cia402Node<N>,
    /// The in-process bus.
    pub bus: InProcessBus,
    /// The master's bus port.
    pub port: MasterPort,
}

/// The rated torque of each joint's drive, mN·m (`[drive] rated_torque_nm`, default 10 N·m).
///
/// # Errors
/// A list of another length than the arm's joints.
pub fn rated_mnm<const N: usize>(scenario: &Scenario) -> Result<[u32; N], Error> {
    let r = &scenario.drive.rated_torque_nm;
    if !r.is_empty() && r.len() != N {
        return Err(Error::invalid("drive.rated_torque_nm", format!("{} values for {N} joints", r.len())));
    }
    Ok(core::array::from_fn(|j| (r.get(j).copied().unwrap_or(DEFAULT_RATED_NM) * 1000.0).round() as u32))
}

impl<const N: usize> Cia402Rig<N> {
    fn read(&mut self, t: u64) {
        self.port.now_us = t;
        while let Ok(f) = self.port.receive() {
            self.master.handle_frame(t, &f);
        }
    }

    /// One control period (see the module docs).
    ///
    /// # Errors
    /// When the arm's dynamics fail (a singular M, a diverged state).
    pub fn step(&mut self) -> Result<(), PlantError> {
        let t = self.sim.t_us;
        let period = self.sim.period_us;
        self.bus.faults.t0_us = self.sim.t0_us;
        for (j, f) in self.sim.poll() {
            self.bus.send(t, Some(j), f);
        }
        self.read(t);
        self.master.start_cycle(t);
        self.master.flush(&mut self.port);
        for f in std::mem::take(&mut self.port.sent) {
            self.bus.send(t, None, f);
        }
        let until = if self.bus.timed() { t + period } else { t };
        self.bus.run(until, &mut self.sim, &mut self.port.inbox);
        let deadline = deadline_us(&self.bus, t, period);
        self.sim.advance()?;
        self.read(deadline);
        self.master.end_cycle(deadline);
        Ok(())
    }
}

/// The CiA 402 master of one law of a scenario with its gains times `gain_scale`.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_master_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<Cia402Master<f64, N>, Error> {
    cia402_master_holding::<N>(scenario, chain, law_name, gain_scale, false)
}

/// [`cia402_master_for`], with `hold_enabled_pose`: it holds the pose the arm is in at enable, not
/// the scenario's start pose (a real arm).
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_master_holding<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
    hold_enabled_pose: bool,
) -> Result<Cia402Master<f64, N>, Error> {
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
    let config = Cia402Config {
        period_us: scenario.control.period_us,
        hold_enabled_pose,
        damping_path: scenario.drive.local_damping,
        damping_fraction_permille: (scenario.drive.damping_fraction.clamp(0.0, 1.0) * 1000.0).round() as u16,
        ..Default::default()
    };
    let rated = rated_mnm::<N>(scenario)?;
    let drives: [Cia402Drive; N] = core::array::from_fn(|j| Cia402Drive {
        node: j as u8 + 1,
        rated_torque_mnm: rated[j],
        peak_permille: PEAK_PERMILLE,
    });
    Ok(Cia402Master::new(controller, reference, config, drives))
}

/// The simulated drives of a scenario on the CiA 402 profile and the arm at its start pose, with
/// its wall, forces, sensor faults and recorder.
///
/// # Errors
/// An arm or start pose that does not fit N joints.
pub fn cia402_node_for<const N: usize>(scenario: &Scenario, chain: &Chain) -> Result<Cia402Node<N>, Error> {
    let model = chain.model::<N>(scenario.gravity_m_s2())?;
    let q0 = scenario.start::<N>()?;
    check_against_arm(scenario, &model, &q0)?;
    let options = Cia402Options { loop_hz: f64::from(scenario.motor_loop_hz()), ..Default::default() };
    let mut sim =
        Cia402Node::new(Plant::new(model, q0), &rated_mnm::<N>(scenario)?, options, scenario.period().clock_us());
    sim.plant.wall = wall_of(scenario);
    sim.wrench = wrench_fn(scenario);
    sim.faults = FaultInjector::new(&scenario.faults, N);
    sim.recorder = Some(recorder_for(scenario, q0));
    Ok(sim)
}

/// A rig ready to run one law of a scenario on the CiA 402 profile with its gains times
/// `gain_scale`.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn cia402_rig_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<Cia402Rig<N>, Error> {
    let master = cia402_master_for::<N>(scenario, chain, law_name, gain_scale)?;
    let sim = cia402_node_for::<N>(scenario, chain)?;
    let mut bus = bus_for(scenario, sim.drives.len());
    // A stale fault repeats a drive's TPDO2 (position and velocity: CANopen has no counter on it).
    bus.faults.state_id_base = 0x280;
    Ok(Cia402Rig { master, sim, bus, port: MasterPort::default() })
}
