//! The CiA 402 bring-up: NMT reset and every drive's boot-up, the SDO steps of [`super::steps`]
//! (each drive in step, one expedited SDO a cycle), NMT start and the 402 walk to operation
//! enabled, with the gain check at the measured pose before the walk.

use armbus_protocol::canopen::cia402::PROFILE_402;
use armbus_protocol::canopen::cia402::{
    command, controlword_towards, mapping_entry, supported_mode_bit, Object, State,
};
use armbus_protocol::canopen::nmt::{NmtCommand, NmtRepr};
use armbus_protocol::canopen::sdo::{Data, SdoRequest, SdoResponse};
use armbus_protocol::fixed::Real;
use nalgebra::RealField;

use crate::runtime::check::EnableCheck;
use crate::runtime::profile::Profile;
use crate::runtime::shared::Core;
use crate::runtime::vocabulary::BringUp;

use super::steps::{a, step_of, Step, Value, CONFIG_STEPS, CONFIG_STEPS_CSV, STEPS, STEPS_CSV};
use super::{Cia402, Cia402Phase, Cia402Stop, Queue};

impl<S: RealField + Copy + Real, const N: usize> Cia402<S, N> {
    /// Bring-up step `i` of the master's path.
    fn step(&self, i: u8) -> Option<Step> {
        step_of(if self.config.damping_path { &STEPS_CSV } else { &STEPS }, usize::from(i))
    }

    /// Number of bring-up steps of the master's path.
    fn steps(&self) -> u8 {
        if self.config.damping_path {
            CONFIG_STEPS_CSV
        } else {
            CONFIG_STEPS
        }
    }

    /// The max torque of joint `k`, per mille of its drive's rated torque (its model's limit capped
    /// at the drive's peak, rounded down, at least 1).
    fn max_torque_permille(&self, core: &Core<S, N, Queue>, k: usize) -> u16 {
        let (rated, peak) = self.drives.get(k).map_or((1, 1), |d| (d.rated_torque_mnm.max(1), d.peak_permille.max(1)));
        let limit = core.controller.model().joints.get(k).map_or_else(S::zero, |j| j.torque_limit_nm);
        let pm = limit * <S as Real>::from_i64(1_000_000) / <S as Real>::from_i64(i64::from(rated));
        if pm.is_finite() && pm >= S::one() {
            let cap = i64::from(peak.min(i16::MAX as u16));
            u16::try_from(pm.trunc_i64().min(cap)).unwrap_or(1)
        } else {
            1
        }
    }

    fn value(&self, core: &Core<S, N, Queue>, k: usize, v: Value) -> u32 {
        let node = u32::from(self.node(k));
        match v {
            Value::Const(x) => x,
            Value::Cob(base, invalid) => (u32::from(base) + node) | if invalid { 0x8000_0000 } else { 0 },
            Value::Map(obj) => mapping_entry(obj),
            Value::Heartbeat => u32::from(self.config.heartbeat_ms),
            Value::Consumer => {
                (u32::from(self.config.master_node) << 16) | (u32::from(self.config.heartbeat_ms) * 3).min(0xFFFF)
            }
            Value::Period => self.config.period_us,
            Value::MaxTorque => u32::from(self.max_torque_permille(core, k)),
            Value::VelocityGain => self.velocity_gains.ok().and_then(|g| g.get(k).copied()).unwrap_or(0),
        }
    }

    fn request(&self, core: &Core<S, N, Queue>, k: usize, step: u8) -> Option<SdoRequest> {
        Some(match self.step(step)? {
            Step::Read(obj) => SdoRequest::Upload(a(obj.index, obj.sub)),
            Step::Write(at, v, len) => SdoRequest::Download(at, Data::of(self.value(core, k, v), len)),
        })
    }

    /// A bring-up period's frames.
    pub(super) fn bringup_frames(&mut self, core: &mut Core<S, N, Queue>) {
        match self.bring {
            Cia402Phase::WaitBoot { cycles: 0 } => {
                Self::queue(core, 0x000, &NmtRepr { command: NmtCommand::ResetCommunication, node: 0 }.emit());
            }
            Cia402Phase::Configure { step } => {
                // One request per drive and step; the answer is waited for (not asked again).
                for k in 0..N {
                    if self.state.get(k).is_some_and(|s| s.asked) {
                        continue;
                    }
                    if let Some(r) = self.request(core, k, step) {
                        Self::queue(core, 0x600 + u16::from(self.node(k)), &r.emit());
                    }
                    if let Some(s) = self.state.get_mut(k) {
                        s.asked = true;
                    }
                }
            }
            Cia402Phase::Enable { .. } => {
                self.sync(core);
                for k in 0..N {
                    let s = self.state.get(k).copied().unwrap_or_default();
                    let state = State::from_statusword(s.statusword).unwrap_or(State::NotReadyToSwitchOn);
                    // Until the gains are checked at the measured pose, the drives stay disabled.
                    let cw = if self.walk {
                        controlword_towards(state, State::OperationEnabled, s.prev_cw).unwrap_or(s.prev_cw)
                    } else {
                        command::DISABLE_VOLTAGE
                    };
                    self.rpdo1(core, k, cw, 0, 0);
                }
            }
            _ => {}
        }
    }

    pub(super) fn end_boot(&mut self, cycles: u16) -> BringUp<Cia402Stop> {
        if let Err(e) = self.velocity_gains {
            return BringUp::Fail(Cia402Stop::Law(e));
        }
        if self.state.iter().all(|s| s.booted) {
            self.bring = Cia402Phase::Configure { step: 0 };
            return BringUp::Stay;
        }
        if cycles >= self.config.boot_cycles {
            let k = self.state.iter().position(|s| !s.booted).unwrap_or(0);
            return BringUp::Fail(Cia402Stop::NoBoot { node: self.node(k) });
        }
        self.bring = Cia402Phase::WaitBoot { cycles: cycles + 1 };
        BringUp::Stay
    }

    pub(super) fn end_configure(&mut self, core: &mut Core<S, N, Queue>, step: u8) -> BringUp<Cia402Stop> {
        let Some(want) = self.step(step) else { return BringUp::Stay };
        let addr = match want {
            Step::Read(obj) => a(obj.index, obj.sub),
            Step::Write(at, ..) => at,
        };
        if self.state.iter().any(|s| s.answer.is_none()) {
            self.waited = self.waited.saturating_add(1);
            if self.waited > self.config.answer_cycles {
                let k = self.state.iter().position(|s| s.answer.is_none()).unwrap_or(0);
                return BringUp::Fail(Cia402Stop::NoAnswer { node: self.node(k), index: addr.index, sub: addr.sub });
            }
            return BringUp::Stay;
        }
        self.waited = 0;
        for k in 0..N {
            let node = self.node(k);
            let answer = self.state.get_mut(k).and_then(|s| {
                s.asked = false;
                s.answer.take()
            });
            let mismatch = Cia402Stop::Mismatch { node, index: addr.index, sub: addr.sub };
            match (want, answer) {
                (_, Some(SdoResponse::Abort(at, code))) if at == addr => {
                    return BringUp::Fail(Cia402Stop::Abort { node, index: addr.index, sub: addr.sub, code });
                }
                (Step::Write(..), Some(SdoResponse::Download(at))) if at == addr => {}
                (Step::Read(obj), Some(SdoResponse::Upload(at, v))) if at == addr => {
                    if !self.accept(k, obj, v.value()) {
                        return BringUp::Fail(mismatch);
                    }
                }
                _ => return BringUp::Fail(mismatch),
            }
        }
        if step + 1 < self.steps() {
            self.bring = Cia402Phase::Configure { step: step + 1 };
        } else {
            self.compute_scales(core);
            Self::queue(core, 0x000, &NmtRepr { command: NmtCommand::Start, node: 0 }.emit());
            for s in &mut self.state {
                s.heartbeat_age = 0;
            }
            self.bring = Cia402Phase::Enable { cycles: 0 };
        }
        BringUp::Stay
    }

    /// Checks a value read at bring-up (and keeps the encoder's resolution).
    fn accept(&mut self, k: usize, obj: &Object, v: u32) -> bool {
        let rated = self.drives.get(k).map_or(0, |d| d.rated_torque_mnm);
        let mode = self.mode();
        let Some(s) = self.state.get_mut(k) else { return false };
        match (obj.index, obj.sub) {
            (0x1000, 0) => v & 0xFFFF == u32::from(PROFILE_402),
            (0x6502, 0) => v & supported_mode_bit(mode) != 0,
            (0x6076, 0) => v == rated && v > 0,
            (0x608F, 1) => {
                s.increments = v;
                v > 0
            }
            (0x608F, 2) => {
                s.revolutions = v;
                v > 0
            }
            (0x6061, 0) => v as u8 == mode as u8,
            _ => true,
        }
    }

    pub(super) fn end_enable(&mut self, core: &mut Core<S, N, Queue>, cycles: u16) -> BringUp<Cia402Stop> {
        if let Some(why) = self.watch(None) {
            return BringUp::Stop(why);
        }
        if !self.walk {
            // The first cycle with every drive's TPDO2: the measured pose.
            if self.state.iter().all(|s| s.tpdo2.is_some()) {
                self.take_all(core);
                // The gain check and one step of the law at the measured pose, before any drive
                // is enabled.
                let how = EnableCheck {
                    period_us: self.config.period_us,
                    delayed: true,
                    local_damping: self.config.damping_path,
                    gain_check: self.config.gain_check,
                    hold_measured_pose: self.config.hold_enabled_pose,
                };
                if let Err(a) = core.check_at_measured(&how) {
                    return BringUp::Fail(self.stop_for(a));
                }
                self.walk = true;
            }
            if cycles >= self.config.enable_cycles {
                return BringUp::Fail(Cia402Stop::NotEnabled { node: self.node(0) });
            }
            self.bring = Cia402Phase::Enable { cycles: cycles + 1 };
            return BringUp::Stay;
        }
        let all = self
            .state
            .iter()
            .all(|s| s.tpdo1.is_some_and(|(sw, _)| State::from_statusword(sw) == Some(State::OperationEnabled)));
        if all && self.state.iter().all(|s| s.tpdo2.is_some()) {
            self.take_all(core);
            return BringUp::Operational { hold_pose: self.config.hold_enabled_pose, check_replies: false };
        }
        if cycles >= self.config.enable_cycles {
            let k = self
                .state
                .iter()
                .position(|s| State::from_statusword(s.statusword) != Some(State::OperationEnabled))
                .unwrap_or(0);
            return BringUp::Stop(Cia402Stop::NotEnabled { node: self.node(k) });
        }
        self.bring = Cia402Phase::Enable { cycles: cycles + 1 };
        BringUp::Stay
    }

    /// The per-drive scales of the cycle, once bring-up has read the encoders.
    fn compute_scales(&mut self, core: &Core<S, N, Queue>) {
        for k in 0..N {
            let s = self.state.get(k).copied().unwrap_or_default();
            let rated = self.drives.get(k).map_or(1, |d| d.rated_torque_mnm.max(1));
            let rad = <S as Real>::from_f64(core::f64::consts::TAU)
                * <S as Real>::from_i64(i64::from(s.revolutions.max(1)))
                / <S as Real>::from_i64(i64::from(s.increments.max(1)));
            let max = self.max_torque_permille(core, k);
            if let Some(slot) = self.scales.get_mut(k) {
                *slot = (
                    rad,
                    <S as Real>::from_i64(1_000_000) / <S as Real>::from_i64(i64::from(rated)),
                    <S as Real>::from_i64(i64::from(max)),
                );
            }
        }
    }
}
