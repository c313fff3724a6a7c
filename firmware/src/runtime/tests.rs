//! The shared runtime over a toy profile: the hold and then the stop's sequence, the safety pins,
//! the gain check's refusal at bring-up. The toy's drives answer with whatever the test puts in
//! `replies`; its stop reasons are the shared anomalies themselves.

use armbus_protocol::RawFrame;
use embedded_hal::digital::{ErrorType, InputPin, OutputPin};
use nalgebra::SVector;

use super::check::EnableCheck;
use super::*;
use crate::kinematics::Data;
use crate::law::{Command, Controller, Gains, Law, Measured, Reference};
use crate::model::Model;

/// A profile of nothing but the seam: frames counted, not built.
#[derive(Debug, Default)]
struct Toy {
    replies: [Option<(f64, f64)>; 7],
    gain_check: bool,
    encoded: u32,
    /// The drives' share of the velocity gain (drive-local damping), if any.
    fraction: Option<f64>,
    /// The last command's torques and its drive-local damping.
    torque_nm: Option<(SVector<f64, 7>, Option<SVector<f64, 7>>)>,
    stop_frames: u32,
    finals: u32,
    /// What the bus's own watchdogs say at each deadline (a lost heartbeat, say).
    watchdog: Option<Anomaly>,
}

impl Profile<f64, 7> for Toy {
    type Queue = FrameQueue<4>;
    type Phase = Stage;
    type Stop = Anomaly;
    type Diagnostics = Counts;

    fn phase_of(&self, stage: Stage) -> Stage {
        stage
    }
    fn stop_for(&self, anomaly: Anomaly) -> Anomaly {
        anomaly
    }
    fn diagnostics(&self, core: &Core<f64, 7, Self::Queue>) -> Counts {
        core.counts
    }
    fn damping_fraction(&self) -> Option<f64> {
        self.fraction
    }
    fn joint_of(&self, why: &Anomaly) -> Option<u8> {
        match *why {
            Anomaly::MissingReply { joint } | Anomaly::Limit { joint } => Some(joint),
            _ => None,
        }
    }
    fn check_replies_before(&mut self, _: &mut Core<f64, 7, Self::Queue>, _: u64) -> Result<(), Anomaly> {
        self.watchdog.map_or(Ok(()), Err)
    }
    fn handle_frame(&mut self, _: &mut Core<f64, 7, Self::Queue>, _: u64, _: &RawFrame) -> Option<Anomaly> {
        None
    }
    fn begin_cycle(&mut self, _: &mut Core<f64, 7, Self::Queue>, _: u64) -> Result<bool, Anomaly> {
        Ok(true)
    }
    fn bringup_start(&mut self, _: &mut Core<f64, 7, Self::Queue>, _: u64) {}
    fn bringup_end(&mut self, core: &mut Core<f64, 7, Self::Queue>, _: u64) -> BringUp<Anomaly> {
        core.last_valid = self.replies;
        let how = EnableCheck {
            period_us: 1000,
            delayed: true,
            local_damping: false,
            gain_check: self.gain_check,
            hold_measured_pose: false,
        };
        match core.check_at_measured(&how) {
            Ok(()) => BringUp::Operational { hold_pose: false, check_replies: true },
            Err(a) => BringUp::Fail(a),
        }
    }
    fn send_commands(&mut self, _: &mut Core<f64, 7, Self::Queue>) {}
    fn send_stop(&mut self, _: &mut Core<f64, 7, Self::Queue>) {
        self.stop_frames += 1;
    }
    fn joint_reply(&mut self, _: &mut Core<f64, 7, Self::Queue>, j: usize) -> Reply<f64, Anomaly> {
        match self.replies.get(j).copied().flatten() {
            Some((q, qd)) => Reply::State(q, qd),
            None => Reply::Missing,
        }
    }
    fn encode(
        &mut self,
        _: &mut Core<f64, 7, Self::Queue>,
        command: &Command<f64, 7>,
        local: Option<&SVector<f64, 7>>,
        _: &Measured<f64, 7>,
    ) -> Result<(), Anomaly> {
        self.encoded += 1;
        self.torque_nm = Some((command.torque_nm, local.copied()));
        Ok(())
    }
    fn enter_stop(&mut self, _: &mut Core<f64, 7, Self::Queue>, _: &Anomaly) -> bool {
        true
    }
    fn send_final(&mut self, _: &mut Core<f64, 7, Self::Queue>) {
        self.finals += 1;
    }
}

const Q0: [f64; 7] = [0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0];

fn toy(stiffness: f64, damping: f64, gain_check: bool) -> BusMaster<Toy, f64, 7> {
    let q0 = SVector::<f64, 7>::from_column_slice(&Q0);
    let ctl = Controller::new(Model::<f64, 7>::r2(), Law::Gauss, Gains::isotropic(stiffness, damping, 0.05));
    let reference = Reference::hold(ctl.model(), &mut Data::default(), &q0);
    let mut profile = Toy { gain_check, ..Toy::default() };
    for (r, q) in profile.replies.iter_mut().zip(Q0) {
        *r = Some((q, 0.0));
    }
    BusMaster::with_profile(
        ctl,
        reference,
        profile,
        FrameQueue::new(),
        Sequence { hold_cycles: 1, stop_cycles: Some(3) },
    )
}

fn cycle(m: &mut BusMaster<Toy, f64, 7>, t: u64) {
    m.start_cycle(t);
    m.end_cycle(t + 500);
}

#[test]
fn a_missing_reply_is_held_then_stops_and_the_stop_runs_its_cycles() {
    let mut m = toy(50.0, 0.2, false);
    cycle(&mut m, 0);
    assert_eq!(m.stage(), Stage::Operational);
    cycle(&mut m, 1000);
    assert_eq!(m.profile.encoded, 2);
    m.profile.replies[2] = None;
    cycle(&mut m, 2000);
    assert_eq!(m.stage(), Stage::Operational, "one missing reply is held");
    assert_eq!((m.diagnostics().held_states, m.diagnostics().missing_replies), (1, 1));
    assert_eq!(m.profile.encoded, 3);
    cycle(&mut m, 3000);
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 2 }));
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    for t in 4..7 {
        cycle(&mut m, t * 1000);
    }
    assert_eq!(m.stage(), Stage::Stopped);
    assert_eq!((m.profile.stop_frames, m.profile.finals), (3, 1));
    assert_eq!(m.diagnostics().commanded_cycles, 3);
}

#[test]
fn a_joint_outside_its_limits_stops() {
    let mut m = toy(50.0, 0.2, false);
    cycle(&mut m, 0);
    m.profile.replies[1] = Some((0.0, 1.0e3));
    cycle(&mut m, 1000);
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint: 1 }));
    assert_eq!(m.diagnostics().limit_violations, 1);
}

#[test]
fn the_gain_check_refuses_to_enable() {
    let mut m = toy(1.0e7, 1.0e5, true);
    cycle(&mut m, 0);
    assert_eq!(m.stage(), Stage::Failed);
    assert_eq!(m.stop_reason(), Some(Anomaly::GainCheck));
    assert_eq!(m.profile.encoded, 0);
    let mut ok = toy(50.0, 0.2, true);
    cycle(&mut ok, 0);
    assert_eq!(ok.stage(), Stage::Operational);
}

/// A pin that reads or records a level.
#[derive(Debug, Default)]
struct Pin {
    high: bool,
}

impl ErrorType for Pin {
    type Error = core::convert::Infallible;
}

impl InputPin for Pin {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(self.high)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.high)
    }
}

impl OutputPin for Pin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.high = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.high = true;
        Ok(())
    }
}

#[test]
fn the_emergency_stop_input_stops_any_profile_and_engages_the_brake() {
    let mut m = toy(50.0, 0.2, false);
    let mut io = SafetyIo::new(Some((Pin::default(), ActiveLevel::High)), Some((Pin::default(), ActiveLevel::High)));
    assert!(io.state().engaged, "engaged until the master runs");
    cycle(&mut m, 0);
    assert!(!io.poll(&mut m).engaged, "released in operation");
    assert!(!io.poll(&mut m).engaged);
    let mut pressed =
        SafetyIo::new(Some((Pin::default(), ActiveLevel::High)), Some((Pin { high: true }, ActiveLevel::High)));
    let s = pressed.poll(&mut m);
    assert!(s.estop_pressed && s.engaged);
    assert_eq!(m.stop_reason(), Some(Anomaly::EmergencyStopInput));
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    assert!(io.poll(&mut m).engaged, "a stopped master keeps the brake engaged");
}

#[test]
fn the_default_stop_policy_is_ss1_for_every_class_and_reports_it() {
    let p = StopPolicy::default();
    for class in [
        StopClass::MissingReply,
        StopClass::Limit,
        StopClass::Law,
        StopClass::DriveFault,
        StopClass::Requested,
        StopClass::EmergencyStopInput,
    ] {
        assert_eq!(p.category_for(class), StopCategory::StopThenTorqueOff);
    }
    let mut m = toy(50.0, 0.2, false);
    assert_eq!(m.stop_policy(), p);
    cycle(&mut m, 0);
    assert_eq!(m.stop_category(), None, "no stop yet");
    m.profile.replies[2] = None;
    cycle(&mut m, 1000);
    cycle(&mut m, 2000);
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 2 }));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
}

#[test]
fn the_policy_looks_up_each_class_and_an_emergency_stop_never_holds() {
    let p = StopPolicy::brakeless_arm();
    assert_eq!(p.category_for(StopClass::of(&Anomaly::MissingReply { joint: 2 })), StopCategory::StopThenHold);
    assert_eq!(p.category_for(StopClass::of(&Anomaly::Limit { joint: 0 })), StopCategory::StopThenHold);
    assert_eq!(p.category_for(StopClass::DriveFault), StopCategory::StopThenHold);
    assert_eq!(p.category_for(StopClass::of(&Anomaly::Requested)), StopCategory::StopThenTorqueOff);
    assert_eq!(p.category_for(StopClass::of(&Anomaly::GainCheck)), StopCategory::StopThenTorqueOff);
    let all_hold = StopPolicy::uniform(StopCategory::StopThenHold);
    assert_eq!(all_hold.category_for(StopClass::EmergencyStopInput), StopCategory::StopThenTorqueOff);
    assert_eq!(all_hold.category_for(StopClass::Law), StopCategory::StopThenHold);
    let off = StopPolicy { limit: StopCategory::TorqueOff, ..StopPolicy::default() };
    assert_eq!(off.category_for(StopClass::Limit), StopCategory::TorqueOff);
    assert_eq!(off.category_for(StopClass::MissingReply), StopCategory::StopThenTorqueOff);
}

#[test]
fn torque_off_runs_ss1_for_now_and_a_hold_elsewhere_changes_nothing_here() {
    let ss1_on_missing = StopPolicy { missing_reply: StopCategory::StopThenTorqueOff, ..StopPolicy::brakeless_arm() };
    for policy in [ss1_on_missing, StopPolicy::uniform(StopCategory::TorqueOff)] {
        let mut m = toy(50.0, 0.2, false);
        m.set_stop_policy(policy);
        assert_eq!(m.stop_policy(), policy);
        cycle(&mut m, 0);
        m.profile.replies[2] = None;
        cycle(&mut m, 1000);
        cycle(&mut m, 2000);
        assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
        assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff), "what runs is reported");
        for t in 3..6 {
            cycle(&mut m, t * 1000);
        }
        assert_eq!(m.stage(), Stage::Stopped);
        assert_eq!((m.profile.stop_frames, m.profile.finals), (3, 1));
    }
}

#[test]
fn a_bring_up_failure_has_no_stop_category() {
    let mut m = toy(1.0e7, 1.0e5, true);
    cycle(&mut m, 0);
    assert_eq!(m.stage(), Stage::Failed);
    assert_eq!(m.stop_category(), None);
}

/// The toy under the brakeless arm's policy, two operational cycles in, then joint 2 silent until
/// the master holds.
fn holding_after_joint_2_is_lost() -> BusMaster<Toy, f64, 7> {
    holding_after_joint_2_is_lost_with(HoldLimits::default())
}

/// The hold of one joint only, gaps held as in operation: a further anomaly ends it (SS1).
const ONE_JOINT: HoldLimits = HoldLimits { gap_cycles: 1, max_affected_joints: 1, saturation_cycles: 0 };

/// [`holding_after_joint_2_is_lost`] with the hold's `limits`.
fn holding_after_joint_2_is_lost_with(limits: HoldLimits) -> BusMaster<Toy, f64, 7> {
    let mut m = toy(50.0, 0.2, false);
    m.set_stop_policy(StopPolicy::brakeless_arm());
    m.set_hold_limits(limits);
    cycle(&mut m, 0);
    cycle(&mut m, 1000);
    m.profile.replies[2] = None;
    cycle(&mut m, 2000);
    assert_eq!(m.stage(), Stage::Operational, "one missing reply is held");
    cycle(&mut m, 3000);
    m
}

/// The hold's torque, computed apart from the master: toward `Q0`, joint 2 (the affected one)
/// taken at `Q0` at rest.
fn expected_hold_nm(q: &SVector<f64, 7>, qd: &SVector<f64, 7>) -> SVector<f64, 7> {
    let model = Model::<f64, 7>::r2();
    let mut data = Data::default();
    let q_hold = SVector::<f64, 7>::from_column_slice(&Q0);
    let gains = HoldGains::for_arm(&model, &mut data, &q_hold).unwrap();
    let (mut q, mut qd) = (*q, *qd);
    q[2] = Q0[2];
    qd[2] = 0.0;
    hold_torque(&model, &mut data, &q_hold, &q, &qd, &gains).unwrap()
}

#[test]
fn under_the_hold_policy_a_lost_joint_makes_the_healthy_joints_hold_until_an_operator_stops() {
    let mut m = holding_after_joint_2_is_lost();
    assert_eq!(m.stage(), Stage::Holding { joint: 2 });
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 2 }));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenHold));
    assert_eq!(m.profile.stop_frames, 0, "no drive-local stop");
    let q0 = SVector::<f64, 7>::from_column_slice(&Q0);
    let (tau, local) = m.profile.torque_nm.unwrap();
    assert_eq!(local, None);
    let g = expected_hold_nm(&q0, &SVector::zeros());
    assert!((tau - g).amax() < 1e-9, "at the latched pose: gravity ({tau} vs {g})");
    assert!(g.amax() > 1.0, "the pose loads the arm");

    // The arm sags at joint 3 and moves at joint 1: the spring pulls back, the damper brakes.
    m.profile.replies[3] = Some((Q0[3] - 0.01, 0.0));
    m.profile.replies[1] = Some((Q0[1], 0.2));
    m.profile.replies[2] = Some((1.0e3, 1.0e3)); // the lost drive reads nonsense: not used
    cycle(&mut m, 4000);
    let mut q = q0;
    q[3] -= 0.01;
    let mut qd = SVector::<f64, 7>::zeros();
    qd[1] = 0.2;
    let expected = expected_hold_nm(&q, &qd);
    let (tau, _) = m.profile.torque_nm.unwrap();
    assert!((tau - expected).amax() < 1e-9, "{tau} vs {expected}");
    assert!(tau[3] > g[3] + 0.1 && tau[1] < g[1] - 0.1);
    // The affected joint: the hold's torque at its latched position (its feedforward).
    assert!((tau[2] - expected[2]).abs() < 1e-9 && tau[2] != 0.0, "the affected joint: its feedforward {}", tau[2]);

    m.profile.replies[2] = None;
    for t in 5..1005 {
        cycle(&mut m, t * 1000);
        assert_eq!(m.stage(), Stage::Holding { joint: 2 });
    }
    assert_eq!((m.profile.stop_frames, m.profile.finals), (0, 0));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenHold));

    m.request_stop();
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 }, "the operator lowers the arm: SS1");
    assert_eq!(m.stop_reason(), Some(Anomaly::Requested));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
    for t in 1005..1008 {
        cycle(&mut m, t * 1000);
    }
    assert_eq!(m.stage(), Stage::Stopped);
    assert_eq!((m.profile.stop_frames, m.profile.finals), (3, 1));
}

#[test]
fn in_the_hold_of_one_joint_only_a_further_anomaly_on_a_healthy_joint_runs_ss1() {
    let mut m = holding_after_joint_2_is_lost_with(ONE_JOINT);
    assert_eq!(m.stage(), Stage::Holding { joint: 2 });
    m.profile.replies[4] = None;
    cycle(&mut m, 4000);
    assert_eq!(m.stage(), Stage::Holding { joint: 2 }, "held as in operation");
    cycle(&mut m, 5000);
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 4 }));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));

    let mut m = holding_after_joint_2_is_lost_with(ONE_JOINT);
    m.profile.replies[5] = Some((0.0, 1.0e3));
    cycle(&mut m, 4000);
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint: 5 }));
    assert_eq!(m.hold_loss(), Some(HoldLoss::TooManyAffected { joint: 5 }));
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });

    let mut m = holding_after_joint_2_is_lost();
    m.emergency_stop_input();
    assert_eq!(m.stop_reason(), Some(Anomaly::EmergencyStopInput));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
}

#[test]
fn in_the_hold_the_affected_joints_own_watchdog_no_longer_stops_and_with_one_joint_only_a_second_joints_does() {
    let mut m = holding_after_joint_2_is_lost_with(ONE_JOINT);
    assert_eq!(m.holding(), Some((2, AffectedDrive::Nothing)), "no drive-local damping: nothing");
    // The lost drive's own watchdog (its heartbeat, as the profile maps it to its joint).
    m.profile.watchdog = Some(Anomaly::MissingReply { joint: 2 });
    for t in 4..50 {
        cycle(&mut m, t * 1000);
    }
    assert_eq!(m.stage(), Stage::Holding { joint: 2 }, "the hold lasts");
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 2 }));
    // Another drive's: a second lost joint, SS1.
    m.profile.watchdog = Some(Anomaly::MissingReply { joint: 5 });
    cycle(&mut m, 50_000);
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 5 }));
    assert_eq!(m.holding(), None);

    // The operator's stop (lower) ends the hold with SS1.
    let mut m = holding_after_joint_2_is_lost();
    m.request_stop();
    assert_eq!((m.stage(), m.stop_category()), (Stage::Stopping { cycles: 0 }, Some(StopCategory::StopThenTorqueOff)));
}

#[test]
fn under_the_hold_policy_a_joint_outside_its_limits_is_the_affected_one() {
    let mut m = toy(50.0, 0.2, false);
    m.set_stop_policy(StopPolicy::brakeless_arm());
    cycle(&mut m, 0);
    m.profile.replies[1] = Some((0.0, 1.0e3));
    cycle(&mut m, 1000);
    assert_eq!(m.stage(), Stage::Holding { joint: 1 });
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint: 1 }));
    for t in 2..100 {
        cycle(&mut m, t * 1000);
    }
    assert_eq!(m.stage(), Stage::Holding { joint: 1 }, "its readings no longer stop anything");
    let (tau, _) = m.profile.torque_nm.unwrap();
    assert_eq!(tau[1], 0.0);
    assert!(tau.iter().all(|t| t.is_finite()));
}

#[test]
fn the_hold_is_not_entered_in_bring_up_nor_by_a_requested_stop() {
    let mut m = toy(50.0, 0.2, false);
    m.set_stop_policy(StopPolicy::uniform(StopCategory::StopThenHold));
    cycle(&mut m, 0);
    m.request_stop();
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 }, "a requested stop names no joint: SS1");
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
}

#[test]
fn a_hold_of_one_joint_whose_first_command_finds_a_healthy_joint_outside_its_limits_runs_ss1_with_that_reason() {
    let mut m = toy(50.0, 0.2, false);
    m.set_stop_policy(StopPolicy::brakeless_arm());
    m.set_hold_limits(ONE_JOINT);
    cycle(&mut m, 0);
    m.profile.replies[2] = None;
    cycle(&mut m, 1000);
    m.profile.replies[1] = Some((0.0, 1.0e3));
    cycle(&mut m, 2000);
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint: 1 }));
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
}

/// With drive-local damping too, the hold's damper is in the bus torque, coupled through the mass
/// matrix (the drives' diagonal one let the arm oscillate): the drives' local damping is zero.
#[test]
fn a_profile_with_drive_local_damping_damps_the_hold_in_the_bus_torque() {
    let mut m = toy(50.0, 0.2, false);
    m.profile.fraction = Some(0.5);
    m.set_stop_policy(StopPolicy::brakeless_arm());
    cycle(&mut m, 0);
    m.profile.replies[1] = Some((Q0[1], 0.3));
    cycle(&mut m, 1000);
    let (_, local) = m.profile.torque_nm.unwrap();
    assert!(local.unwrap().amax() > 0.0, "in operation the drives damp");
    m.profile.replies[2] = None;
    cycle(&mut m, 2000);
    cycle(&mut m, 3000);
    assert_eq!(m.stage(), Stage::Holding { joint: 2 });
    let (tau, local) = m.profile.torque_nm.unwrap();
    let model = Model::<f64, 7>::r2();
    let q_hold = SVector::<f64, 7>::from_column_slice(&Q0);
    let gains = HoldGains::for_arm(&model, &mut Data::default(), &q_hold).unwrap();
    assert_eq!(local, Some(SVector::zeros()), "no damping in the drives in the hold");
    assert!(gains.damping_nm_s_rad.amax() > 0.0);
    // The bus torque: gravity, the spring and the coupled damper (joint 2 moves at 0.3 rad/s).
    let mut qd = SVector::<f64, 7>::zeros();
    qd[1] = 0.3;
    let with_damper = expected_hold_nm(&q_hold, &qd);
    let without = expected_hold_nm(&q_hold, &SVector::zeros());
    assert!((tau - with_damper).amax() < 1e-9, "{tau} vs {with_damper}");
    assert!((with_damper - without)[1].abs() > 1e-3, "the damper acts on joint 2");
}

#[test]
fn in_the_hold_a_healthy_joints_short_gap_is_ridden_through_and_a_drive_lost_for_good_joins_it() {
    let mut m = holding_after_joint_2_is_lost();
    let gap = HoldLimits::default().gap_cycles;
    assert_eq!(m.affected_joints(), 1 << 2);
    // Joint 4's replies go missing: held for `gap_cycles` deadlines, the hold going on.
    m.profile.replies[4] = None;
    let held_before = m.diagnostics().held_states;
    for t in 0..u64::from(gap) {
        cycle(&mut m, 4000 + t * 1000);
        assert_eq!((m.stage(), m.affected_joints()), (Stage::Holding { joint: 2 }, 1 << 2), "deadline {t}");
    }
    assert_eq!(m.diagnostics().held_states - held_before, u64::from(gap));
    // One more: lost for good, it joins the hold; the hold goes on over the others.
    cycle(&mut m, 20_000);
    assert_eq!(m.stage(), Stage::Holding { joint: 2 });
    assert_eq!(m.affected_joints(), (1 << 2) | (1 << 4));
    assert_eq!(m.stop_reason(), Some(Anomaly::MissingReply { joint: 2 }), "the hold's cause");
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenHold));
    assert_eq!(m.affected_drive(4), Some(AffectedDrive::Nothing));
    assert_eq!(m.affected_drive(3), None);
    // Its replies back, a short gap on joint 6 again: ridden through.
    m.profile.replies[4] = Some((9.0, 9.0)); // an affected joint's reading is not used
    m.profile.replies[6] = None;
    for t in 0..u64::from(gap) {
        cycle(&mut m, 21_000 + t * 1000);
    }
    m.profile.replies[6] = Some((Q0[6], 0.0));
    for t in 0..100 {
        cycle(&mut m, 40_000 + t * 1000);
    }
    assert_eq!((m.stage(), m.affected_joints()), (Stage::Holding { joint: 2 }, (1 << 2) | (1 << 4)));
    // The hold's torque: the healthy joints' coupled hold with joints 2 and 4 free, each affected
    // joint its gravity.
    let model = Model::<f64, 7>::r2();
    let mut data = Data::default();
    let q_hold = SVector::<f64, 7>::from_column_slice(&Q0);
    let gains = HoldGains::for_arm(&model, &mut data, &q_hold).unwrap();
    let (tau, _) = m.profile.torque_nm.unwrap();
    let g = hold_torque(&model, &mut data, &q_hold, &q_hold, &SVector::zeros(), &gains).unwrap();
    assert!((tau - g).amax() < 1e-9, "at the hold pose: gravity ({tau} vs {g})");
    assert!(tau.iter().all(|t| t.is_finite()));

    // A further joint outside its limits joins too, up to `max_affected_joints` (3); one more
    // ends the hold, and says so.
    m.profile.replies[5] = Some((0.0, 1.0e3));
    cycle(&mut m, 200_000);
    assert_eq!((m.stage(), m.affected_joints()), (Stage::Holding { joint: 2 }, (1 << 2) | (1 << 4) | (1 << 5)));
    m.profile.replies[0] = Some((0.0, 1.0e3));
    cycle(&mut m, 201_000);
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    assert_eq!(m.hold_loss(), Some(HoldLoss::TooManyAffected { joint: 0 }));
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint: 0 }), "the toy's reason: the one too many");
    assert_eq!(m.stop_category(), Some(StopCategory::StopThenTorqueOff));
    assert_eq!(m.affected_joints(), 0);
}

#[test]
fn in_the_hold_a_second_drives_own_watchdog_makes_it_affected_and_the_operator_still_lowers() {
    let mut m = holding_after_joint_2_is_lost();
    m.profile.watchdog = Some(Anomaly::MissingReply { joint: 5 });
    cycle(&mut m, 4000);
    assert_eq!((m.stage(), m.affected_joints()), (Stage::Holding { joint: 2 }, (1 << 2) | (1 << 5)));
    for t in 5..50 {
        cycle(&mut m, t * 1000);
    }
    assert_eq!(m.stage(), Stage::Holding { joint: 2 }, "its watchdog no longer stops anything");
    m.request_stop();
    assert_eq!((m.stage(), m.stop_category()), (Stage::Stopping { cycles: 0 }, Some(StopCategory::StopThenTorqueOff)));
    assert_eq!(m.stop_reason(), Some(Anomaly::Requested));
    assert_eq!(m.hold_loss(), None);
}

#[test]
fn a_hold_whose_torque_stays_at_a_limit_too_long_ends_in_ss1_and_says_so() {
    let mut m = holding_after_joint_2_is_lost_with(HoldLimits { saturation_cycles: 5, ..HoldLimits::default() });
    // Joint 3 sags far (within its limits): the spring wants more than the torque limits.
    m.profile.replies[3] = Some((Q0[3] - 0.8, 0.0));
    for t in 0..5 {
        cycle(&mut m, 4000 + t * 1000);
        assert_eq!(m.stage(), Stage::Holding { joint: 2 }, "deadline {t}: a few at the limit are borne");
    }
    cycle(&mut m, 9000);
    assert_eq!(m.stage(), Stage::Stopping { cycles: 0 });
    // The first joint at its limit (coupled through M: joint 3's sag loads joint 1 too).
    let Some(HoldLoss::Saturated { joint }) = m.hold_loss() else { panic!("{:?}", m.hold_loss()) };
    assert_eq!(m.stop_reason(), Some(Anomaly::Limit { joint }));
    assert_ne!(joint, 2, "not the affected joint");
}
