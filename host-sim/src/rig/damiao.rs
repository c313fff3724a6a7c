//! The Damiao profile put together (`docs/damiao.md`): the firmware's
//! [`DamiaoMaster`], the simulated motors of the OpenArm arm ([`MotorNode`]) and the arm, on the
//! in-process bus, in lockstep, as [`super::Rig`] is for armbus' own drives.
//!
//! One period of [`DamiaoRig::step`] at time t:
//!
//! 1. the motor node's period begins ([`MotorNode::poll`]: the brakes, a row of the recording);
//! 2. the master reads what is left, starts the cycle (one MIT command per motor, or a bring-up
//!    request) and puts its frames on the bus; on the timed bus they and the motors' immediate
//!    answers are arbitrated and timed, and each motor sees its command at the frame's end (the
//!    arm moved there first), on the ideal bus all of it happens at t;
//! 3. the arm moves to t + T ([`MotorNode::advance`]);
//! 4. at its deadline (t + T − 100 µs timed, t + T ideal) the master reads the replies that have
//!    arrived and runs the law ([`DamiaoMaster::end_cycle`]); its commands go out at t + T.
//!
//! A command thus acts one period after the replies it was computed from, on either bus.

use armbus_firmware::bus::CanBus;
use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Reference};
use armbus_firmware::runtime::damiao::{DamiaoConfig, DamiaoMaster};
use armbus_protocol::damiao::{Motor, OPENARM_V10};

use crate::bus::inproc::InProcessBus;
use crate::formats::scenario::{law, Scenario};
use crate::formats::urdf::Chain;
use crate::rig::assemble::{bus_for, check_against_arm, recorder_for, wall_of, wrench_fn};
use crate::rig::inproc::{MasterPort, COMPUTE_US};
use crate::sim::drive::damiao::DamiaoOptions;
use crate::sim::faults::FaultInjector;
use crate::sim::motors::MotorNode;
use crate::sim::plant::{Plant, PlantError};
use crate::Error;

/// The gripper's hold (`kp` N·m/rad, `kd` N·m·s/rad): openarm_ros2's defaults for it.
pub const GRIPPER_HOLD: (f64, f64) = (5.0, 0.1);

/// Master, motors and arm.
pub struct DamiaoRig<const N: usize> {
    /// The bus master on the Damiao profile.
    pub master: DamiaoMaster<f64, N>,
    /// The motors and the arm.
    pub sim: MotorNode<N>,
    /// The in-process bus.
    pub bus: InProcessBus,
    /// The master's bus port.
    pub port: MasterPort,
}

/// The motors of N joints on the Damiao profile: the OpenArm v1.0 table's first N, then with a
/// gripper its eighth.
///
/// # Errors
/// More joints than the table has.
pub fn motors_for(n: usize, gripper: bool) -> Result<Vec<Motor>, Error> {
    let joints = OPENARM_V10.len() - 1;
    if n > joints {
        return Err(Error::invalid(
            "bus.profile",
            format!(
                "the Damiao profile has the OpenArm v1.0 motor table: {joints} joint motors, the arm has {n} joints"
            ),
        ));
    }
    let mut m: Vec<Motor> = OPENARM_V10.iter().take(n).copied().collect();
    if gripper {
        m.extend(OPENARM_V10.last().copied());
    }
    Ok(m)
}

impl<const N: usize> DamiaoRig<N> {
    /// Simulated time, µs.
    pub fn t_us(&self) -> u64 {
        self.sim.t_us
    }

    /// `true` while the brakes hold the arm (not every motor enabled yet).
    pub fn braked(&self) -> bool {
        self.sim.braked()
    }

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
        self.sim.poll();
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

/// The Damiao master of one law of a scenario with its gains times `gain_scale` (and the
/// gripper's hold if the scenario has one); with `hold_enabled_pose` it holds the pose the arm is
/// in at enable, not the scenario's start pose.
///
/// # Errors
/// An arm, law or gains that do not fit N joints or the motor table.
pub fn damiao_master_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
    hold_enabled_pose: bool,
) -> Result<DamiaoMaster<f64, N>, Error> {
    let motors = motors_for(N, scenario.bus.gripper)?;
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
    let config = DamiaoConfig {
        period_us: scenario.control.period_us,
        damping_fraction_permille: (scenario.drive.damping_fraction * 1000.0).round() as u16,
        fd_brs: scenario.bus.kind == "fd",
        hold_enabled_pose,
        ..Default::default()
    };
    let joint_motors: [Motor; N] = core::array::from_fn(|k| motors.get(k).copied().unwrap_or(OPENARM_V10[0]));
    let mut master = DamiaoMaster::new(controller, reference, config, joint_motors);
    if let Some(g) = motors.get(N) {
        master = master.with_gripper(*g, GRIPPER_HOLD.0, GRIPPER_HOLD.1);
    }
    Ok(master)
}

/// The simulated motors of a scenario on the Damiao profile and the arm at its start pose, with
/// its wall, forces, sensor faults and recorder.
///
/// # Errors
/// An arm or start pose that does not fit N joints or the motor table.
pub fn motor_node_for<const N: usize>(scenario: &Scenario, chain: &Chain) -> Result<MotorNode<N>, Error> {
    let motors = motors_for(N, scenario.bus.gripper)?;
    let model = chain.model::<N>(scenario.gravity_m_s2())?;
    let q0 = scenario.start::<N>()?;
    check_against_arm(scenario, &model, &q0)?;
    let fd = scenario.bus.kind == "fd";
    let options = DamiaoOptions { loop_hz: f64::from(scenario.motor_loop_hz()), fd_brs: fd, ..Default::default() };
    let mut sim = MotorNode::new(Plant::new(model, q0), &motors, options, scenario.period().clock_us());
    sim.plant.wall = wall_of(scenario);
    sim.wrench = wrench_fn(scenario);
    sim.faults = FaultInjector::new(&scenario.faults, N);
    sim.recorder = Some(recorder_for(scenario, q0));
    Ok(sim)
}

/// A rig ready to run one law of a scenario on the Damiao profile with its gains times
/// `gain_scale`: [`damiao_master_for`], [`motor_node_for`], on the scenario's in-process bus.
///
/// # Errors
/// An arm, law or gains that do not fit N joints or the motor table.
pub fn damiao_rig_for<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    gain_scale: f64,
) -> Result<DamiaoRig<N>, Error> {
    let master = damiao_master_for::<N>(scenario, chain, law_name, gain_scale, false)?;
    let sim = motor_node_for::<N>(scenario, chain)?;
    let mut bus = bus_for(scenario, sim.motors.len());
    // A stale fault repeats motor j's state reply, 0x11 + j (`docs/damiao.md`).
    bus.faults.state_id_base = 0x10;
    Ok(DamiaoRig { master, sim, bus, port: MasterPort::default() })
}

/// The master's deadline in the period starting at `t_us`: `COMPUTE_US` before its end on the
/// timed bus, its end on the ideal one.
pub fn deadline_us(bus: &InProcessBus, t_us: u64, period_us: u64) -> u64 {
    if bus.timed() {
        t_us + period_us - COMPUTE_US.min(period_us / 2)
    } else {
        t_us + period_us
    }
}
