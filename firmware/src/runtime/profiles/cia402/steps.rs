//! The CiA 402 bring-up as tables (`docs/cia402.md` §11): the checks, the PDO mappings of both
//! paths (cyclic synchronous torque, and velocity with the torque offset on the damping path), the
//! watchdogs and the mode, one expedited SDO a step. In: nothing; out: the steps the master walks.

use armbus_protocol::canopen::cia402::{objects as o, Mode, Object};
use armbus_protocol::canopen::sdo::Address;

/// One bring-up step: read an object (and check it), or write a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Step {
    /// Read an object (a reference: the steps' tables stay small in flash).
    Read(&'static Object),
    /// Write the value the master computes for the object and node.
    Write(Address, Value, u8),
}

/// A value written at bring-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Value {
    /// A constant.
    Const(u32),
    /// A COB-ID base + node, with the invalid bit or not.
    Cob(u16, bool),
    /// A mapping entry.
    Map(&'static Object),
    /// The drive's heartbeat period.
    Heartbeat,
    /// The consumer heartbeat of the master (three master periods).
    Consumer,
    /// The cycle period.
    Period,
    /// The max torque of the joint, per mille.
    MaxTorque,
    /// The drive's velocity gain, µN·m·s/rad (the damping path).
    VelocityGain,
}

pub(super) const fn a(index: u16, sub: u8) -> Address {
    Address { index, sub }
}

const fn w(index: u16, sub: u8, v: Value, len: u8) -> Step {
    Step::Write(a(index, sub), v, len)
}

/// The first bring-up steps of both paths: the checks.
static CHECKS: [Step; 5] = [
    Step::Read(&o::DEVICE_TYPE),
    Step::Read(&o::SUPPORTED_MODES),
    Step::Read(&o::RATED_TORQUE),
    Step::Read(&o::ENCODER_INCREMENTS),
    Step::Read(&o::ENCODER_REVOLUTIONS),
];

/// RPDO1 in cyclic synchronous torque: controlword + target torque, applied on arrival (type 255).
static RPDO_CST: [Step; 7] = [
    w(0x1400, 1, Value::Cob(0x200, true), 4),
    w(0x1600, 0, Value::Const(0), 1),
    w(0x1600, 1, Value::Map(&o::CONTROLWORD), 4),
    w(0x1600, 2, Value::Map(&o::TARGET_TORQUE), 4),
    w(0x1600, 0, Value::Const(2), 1),
    w(0x1400, 2, Value::Const(255), 1),
    w(0x1400, 1, Value::Cob(0x200, false), 4),
];

/// RPDO1 on the damping path: controlword + target velocity + torque offset, applied on arrival.
static RPDO_CSV: [Step; 8] = [
    w(0x1400, 1, Value::Cob(0x200, true), 4),
    w(0x1600, 0, Value::Const(0), 1),
    w(0x1600, 1, Value::Map(&o::CONTROLWORD), 4),
    w(0x1600, 2, Value::Map(&o::TARGET_VELOCITY), 4),
    w(0x1600, 3, Value::Map(&o::TORQUE_OFFSET), 4),
    w(0x1600, 0, Value::Const(3), 1),
    w(0x1400, 2, Value::Const(255), 1),
    w(0x1400, 1, Value::Cob(0x200, false), 4),
];

/// The TPDOs and the watchdogs, the same on both paths.
static TPDOS: [Step; 19] = [
    // TPDO1: statusword + torque actual + mode display, every SYNC.
    w(0x1800, 1, Value::Cob(0x180, true), 4),
    w(0x1A00, 0, Value::Const(0), 1),
    w(0x1A00, 1, Value::Map(&o::STATUSWORD), 4),
    w(0x1A00, 2, Value::Map(&o::TORQUE_ACTUAL), 4),
    w(0x1A00, 3, Value::Map(&o::MODES_DISPLAY), 4),
    w(0x1A00, 0, Value::Const(3), 1),
    w(0x1800, 2, Value::Const(1), 1),
    w(0x1800, 1, Value::Cob(0x180, false), 4),
    // TPDO2: position + velocity actual, every SYNC.
    w(0x1801, 1, Value::Cob(0x280, true), 4),
    w(0x1A01, 0, Value::Const(0), 1),
    w(0x1A01, 1, Value::Map(&o::POSITION_ACTUAL), 4),
    w(0x1A01, 2, Value::Map(&o::VELOCITY_ACTUAL), 4),
    w(0x1A01, 0, Value::Const(2), 1),
    w(0x1801, 2, Value::Const(1), 1),
    w(0x1801, 1, Value::Cob(0x280, false), 4),
    w(0x1017, 0, Value::Heartbeat, 2),
    w(0x1016, 1, Value::Consumer, 4),
    w(0x1006, 0, Value::Period, 4),
    w(0x6072, 0, Value::MaxTorque, 2),
];

/// The last steps in cyclic synchronous torque: target torque 0, the mode, read back.
static TAIL_CST: [Step; 3] = [
    w(0x6071, 0, Value::Const(0), 2),
    w(0x6060, 0, Value::Const(Mode::CyclicTorque as u32), 1),
    Step::Read(&o::MODES_DISPLAY),
];

/// The last steps of the damping path: the velocity gain, zero offset and velocity, the mode.
static TAIL_CSV: [Step; 5] = [
    w(o::VELOCITY_GAIN.index, o::VELOCITY_GAIN.sub, Value::VelocityGain, 4),
    w(0x60B2, 0, Value::Const(0), 2),
    w(0x60FF, 0, Value::Const(0), 4),
    w(0x6060, 0, Value::Const(Mode::CyclicVelocity as u32), 1),
    Step::Read(&o::MODES_DISPLAY),
];

/// The bring-up steps in cyclic synchronous torque, for every drive in step (one SDO per drive
/// per cycle), as the parts both paths share.
pub(super) static STEPS: [&[Step]; 4] = [&CHECKS, &RPDO_CST, &TPDOS, &TAIL_CST];

/// The bring-up steps of the damping path (cyclic synchronous velocity with the torque offset).
pub(super) static STEPS_CSV: [&[Step]; 4] = [&CHECKS, &RPDO_CSV, &TPDOS, &TAIL_CSV];

/// Step `i` of the parts `parts`, one after the other.
pub(super) fn step_of(parts: &[&[Step]], i: usize) -> Option<Step> {
    let mut i = i;
    for p in parts {
        match p.get(i) {
            Some(s) => return Some(*s),
            None => i -= p.len(),
        }
    }
    None
}

/// Number of bring-up steps in cyclic synchronous torque.
pub const CONFIG_STEPS: u8 = (CHECKS.len() + RPDO_CST.len() + TPDOS.len() + TAIL_CST.len()) as u8;

/// Number of bring-up steps on the damping path.
pub const CONFIG_STEPS_CSV: u8 = (CHECKS.len() + RPDO_CSV.len() + TPDOS.len() + TAIL_CSV.len()) as u8;
