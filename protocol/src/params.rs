//! The typed parameter table of a joint drive (`docs/protocol.md` §7).
//!
//! Parameters travel as 32 bits (`u32`, `i32` two's complement, or `f32` IEEE 754) in the
//! parameter request and response frames. [`PARAMS`] is the single definition the drive, the
//! master, the documentation and the DBC value tables use.

use crate::macros::code_enum;
use crate::node::NodeState;

/// How a parameter's 32 bits are to be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ParamType {
    /// Unsigned integer.
    U32,
    /// Two's-complement signed integer.
    I32,
    /// IEEE 754 single precision; NaN and infinities are always refused.
    F32,
}

/// When a parameter may be written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Access {
    /// Never (status `read_only`).
    ReadOnly,
    /// In any state except `Boot`.
    ReadWrite,
    /// In `PreOperational` only (status `wrong_state` otherwise): parameters that change the meaning of
    /// the cyclic frames or the timing.
    PreOperationalOnly,
}

/// A typed parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ParamValue {
    /// An unsigned value.
    U32(u32),
    /// A signed value.
    I32(i32),
    /// A floating-point value.
    F32(f32),
}

impl ParamValue {
    /// The 32 bits on the wire.
    pub fn to_bits(self) -> u32 {
        match self {
            ParamValue::U32(v) => v,
            ParamValue::I32(v) => v as u32,
            ParamValue::F32(v) => v.to_bits(),
        }
    }

    /// Reads 32 wire bits as `ty`.
    pub fn from_bits(ty: ParamType, bits: u32) -> Self {
        match ty {
            ParamType::U32 => ParamValue::U32(bits),
            ParamType::I32 => ParamValue::I32(bits as i32),
            ParamType::F32 => ParamValue::F32(f32::from_bits(bits)),
        }
    }

    /// The value as `f64` (for range checks and reports).
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::U32(v) => f64::from(v),
            ParamValue::I32(v) => f64::from(v),
            ParamValue::F32(v) => f64::from(v),
        }
    }
}

code_enum! {
    /// Result of a parameter access, carried in the response frame.
    pub enum ParamStatus: u8 {
        /// Done; the response carries the (new) value.
        Ok = 0,
        /// No parameter with this index.
        UnknownParam = 1,
        /// The parameter cannot be written.
        ReadOnly = 2,
        /// The value is outside the parameter's range, or not finite.
        OutOfRange = 3,
        /// The parameter cannot be written in the drive's current state.
        WrongState = 4,
    }
}

/// Indices of the parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum ParamId {
    /// Largest torque magnitude the drive applies, N·m (`f32`).
    TorqueLimit = 0x01,
    /// Exponent `e` of the torque LSB `2^e` N·m of this joint (`i32`): the per-joint scale factor.
    TorqueLsbExp = 0x02,
    /// Watchdog: cycles without a valid command before `SafeState` (`u32`).
    WatchdogCycles = 0x03,
    /// Control period, µs (`u32`).
    ControlPeriodUs = 0x04,
    /// Safe behaviour: 0 zero torque, 1 damping (`u32`).
    SafeMode = 0x05,
    /// Damping in the safe state, N·m·s/rad (`f32`).
    SafeDamping = 0x06,
    /// Heartbeat period, ms; 0 turns the heartbeat off (`u32`).
    HeartbeatPeriodMs = 0x07,
    /// Number of joints on the bus, which fixes the cycle frames' layout (`u32`).
    JointCount = 0x08,
    /// Joint speed limit, rad/s (`f32`).
    VelocityLimit = 0x09,
    /// Lower joint position limit, rad (`f32`).
    PositionMin = 0x0A,
    /// Upper joint position limit, rad (`f32`).
    PositionMax = 0x0B,
    /// When a command takes effect: 0 on receipt, 1 at the next cycle frame (`u32`).
    CommandTiming = 0x0C,
    /// Bus mode of the cyclic frames: 0 classic, 1 CAN FD, 2 CAN FD with bit-rate switch (`u32`).
    BusMode = 0x0D,
    /// End-to-end errors in a row before fault `end_to_end` (`u32`).
    E2eErrorLimit = 0x0E,
    /// Protocol version implemented by the drive (`u32`, read-only).
    ProtocolVersion = 0x10,
    /// Node id of the drive (`u32`, read-only).
    NodeIdParam = 0x11,
    /// Malformed frames received and dropped since boot (`u32`, read-only).
    MalformedCount = 0x12,
    /// Active fault code, 0 if none (`u32`, read-only).
    ActiveFault = 0x13,
    /// End-to-end errors (CRC, counter, stale) since boot (`u32`, read-only).
    E2eErrorCount = 0x14,
    /// Cycles lost: SYNC counters skipped by an accepted SYNC (one behind the other, §4), since
    /// boot (`u32`, read-only).
    LostCycles = 0x15,
    /// Drive-local damping: 0 off (the cycle frames carry torques only), 1 on (they also carry each
    /// joint's damping code and the drive runs `τ = τ_ff − d q̇` at `local_loop_hz`, §3.4) (`u32`).
    LocalDamping = 0x16,
    /// Exponent `e_d` of the damping LSB of this joint (`i32`): `2^e_d` N·m·s/rad on CAN FD (8-bit
    /// code), `2^(e_d+4)` on classic CAN (4-bit code).
    DampingLsbExp = 0x17,
    /// Largest damping the drive's own loop takes, N·m·s/rad (`f32`): a command above it is
    /// refused (§3.4). Set by whoever integrates the drive; the master reads it.
    DampingMax = 0x18,
    /// Rate of the drive's local damping loop, Hz (`u32`); the torque is held between its ticks.
    LocalLoopHz = 0x19,
    /// Stiffness of the safe state's position hold, N·m/rad (`f32`): with `safe_mode` 1 and a
    /// value above 0 the safe behaviour is `τ = τ_ff + k (q_e − q) − d q̇` around the position
    /// `q_e` latched on entry (§6.3); 0, the default, is damping only.
    SafeStiffness = 0x1A,
    /// Standstill window of the safe state, rad (`f32`): a joint that moves further than this
    /// from the position latched on entry puts the drive in fault `standstill` with the torque
    /// off (§6.3); 0, the default, monitors nothing.
    StandstillWindow = 0x1B,
}

/// One row of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ParamSpec {
    /// Index on the wire.
    pub id: ParamId,
    /// Name in `docs/protocol.md`, snake case.
    pub name: &'static str,
    /// Unit, SI.
    pub unit: &'static str,
    /// Type of the 32 bits.
    pub ty: ParamType,
    /// When it may be written.
    pub access: Access,
    /// Smallest value allowed.
    pub min: f64,
    /// Largest value allowed.
    pub max: f64,
    /// Value after boot (for the read-only counters, the value at boot).
    pub default: ParamValue,
}

#[allow(clippy::too_many_arguments)] // one row of the table, positional for readability
const fn p(
    id: ParamId,
    name: &'static str,
    unit: &'static str,
    ty: ParamType,
    access: Access,
    min: f64,
    max: f64,
    default: ParamValue,
) -> ParamSpec {
    ParamSpec { id, name, unit, ty, access, min, max, default }
}

/// Version of this protocol, as read from [`ParamId::ProtocolVersion`].
pub const PROTOCOL_VERSION: u32 = 3;

/// The parameter table.
pub const PARAMS: [ParamSpec; 26] = {
    use Access::*;
    use ParamId::*;
    use ParamType::*;
    use ParamValue as V;
    [
        p(TorqueLimit, "torque_limit", "N*m", F32, ReadWrite, 0.0, 1.0e4, V::F32(10.0)),
        p(TorqueLsbExp, "torque_lsb_exp", "", I32, PreOperationalOnly, -16.0, 0.0, V::I32(-8)),
        p(WatchdogCycles, "watchdog_cycles", "cycles", U32, PreOperationalOnly, 1.0, 255.0, V::U32(3)),
        p(ControlPeriodUs, "control_period", "us", U32, PreOperationalOnly, 50.0, 100_000.0, V::U32(1000)),
        p(SafeMode, "safe_mode", "", U32, ReadWrite, 0.0, 1.0, V::U32(1)),
        p(SafeDamping, "safe_damping", "N*m*s/rad", F32, ReadWrite, 0.0, 1.0e3, V::F32(1.0)),
        p(HeartbeatPeriodMs, "heartbeat_period", "ms", U32, ReadWrite, 0.0, 60_000.0, V::U32(100)),
        p(JointCount, "joint_count", "", U32, PreOperationalOnly, 1.0, 31.0, V::U32(7)),
        p(VelocityLimit, "velocity_limit", "rad/s", F32, ReadWrite, 0.0, 16.0, V::F32(10.0)),
        p(PositionMin, "position_min", "rad", F32, ReadWrite, -8.0, 8.0, V::F32(-core::f32::consts::TAU)),
        p(PositionMax, "position_max", "rad", F32, ReadWrite, -8.0, 8.0, V::F32(core::f32::consts::TAU)),
        p(CommandTiming, "command_timing", "", U32, PreOperationalOnly, 0.0, 1.0, V::U32(0)),
        p(BusMode, "bus_mode", "", U32, PreOperationalOnly, 0.0, 2.0, V::U32(0)),
        p(E2eErrorLimit, "e2e_error_limit", "frames", U32, ReadWrite, 1.0, 255.0, V::U32(3)),
        p(ProtocolVersion, "protocol_version", "", U32, ReadOnly, 0.0, 4.0e9, V::U32(PROTOCOL_VERSION)),
        p(NodeIdParam, "node_id", "", U32, ReadOnly, 1.0, 31.0, V::U32(0)),
        p(MalformedCount, "malformed_count", "frames", U32, ReadOnly, 0.0, 4.3e9, V::U32(0)),
        p(ActiveFault, "active_fault", "", U32, ReadOnly, 0.0, 255.0, V::U32(0)),
        p(E2eErrorCount, "e2e_error_count", "frames", U32, ReadOnly, 0.0, 4.3e9, V::U32(0)),
        p(LostCycles, "lost_cycles", "cycles", U32, ReadOnly, 0.0, 4.3e9, V::U32(0)),
        p(LocalDamping, "local_damping", "", U32, PreOperationalOnly, 0.0, 1.0, V::U32(0)),
        p(DampingLsbExp, "damping_lsb_exp", "", I32, PreOperationalOnly, -8.0, 4.0, V::I32(-1)),
        p(DampingMax, "damping_max", "N*m*s/rad", F32, ReadWrite, 0.0, 1.0e4, V::F32(1000.0)),
        p(LocalLoopHz, "local_loop_hz", "Hz", U32, PreOperationalOnly, 1000.0, 100_000.0, V::U32(20_000)),
        p(SafeStiffness, "safe_stiffness", "N*m/rad", F32, ReadWrite, 0.0, 1.0e5, V::F32(0.0)),
        p(StandstillWindow, "standstill_window", "rad", F32, ReadWrite, 0.0, 8.0, V::F32(0.0)),
    ]
};

/// The table row of wire index `index`.
pub fn spec(index: u8) -> Option<&'static ParamSpec> {
    PARAMS.get(slot_of(index)?)
}

/// The position in [`PARAMS`] of each wire index (`u8::MAX`: none), built from [`PARAMS`] at
/// compile time so that a lookup is one load rather than a search.
// Evaluated by the compiler: an index out of range would fail the build, not run.
#[allow(clippy::indexing_slicing)]
const SLOTS: [u8; 256] = {
    let mut table = [u8::MAX; 256];
    let mut i = 0;
    while i < PARAMS.len() {
        table[PARAMS[i].id as usize] = i as u8;
        i += 1;
    }
    table
};

/// The position in [`PARAMS`] of wire index `index`.
fn slot_of(index: u8) -> Option<usize> {
    match SLOTS.get(usize::from(index)) {
        Some(&s) if s != u8::MAX => Some(usize::from(s)),
        _ => None,
    }
}

impl ParamSpec {
    /// Checks a write of `bits` in drive state `state`: `Ok` with the typed value, or the status the
    /// drive answers with.
    pub fn check_write(&self, bits: u32, state: NodeState) -> Result<ParamValue, ParamStatus> {
        match self.access {
            Access::ReadOnly => return Err(ParamStatus::ReadOnly),
            Access::PreOperationalOnly if state != NodeState::PreOperational => return Err(ParamStatus::WrongState),
            Access::ReadWrite if state == NodeState::Boot => return Err(ParamStatus::WrongState),
            _ => {}
        }
        let v = ParamValue::from_bits(self.ty, bits);
        let x = v.as_f64();
        if !x.is_finite() || x < self.min || x > self.max {
            return Err(ParamStatus::OutOfRange);
        }
        Ok(v)
    }
}

/// A drive's parameter values, one 32-bit word per table row, starting at the defaults.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamStore {
    bits: [u32; PARAMS.len()],
}

impl Default for ParamStore {
    fn default() -> Self {
        let mut bits = [0u32; PARAMS.len()];
        for (b, s) in bits.iter_mut().zip(PARAMS.iter()) {
            *b = s.default.to_bits();
        }
        Self { bits }
    }
}

impl ParamStore {
    fn slot(id: ParamId) -> Option<usize> {
        slot_of(id as u8)
    }

    /// The typed value of `id`.
    pub fn get(&self, id: ParamId) -> ParamValue {
        match Self::slot(id).and_then(|i| Some((PARAMS.get(i)?, *self.bits.get(i)?))) {
            Some((s, b)) => ParamValue::from_bits(s.ty, b),
            None => ParamValue::U32(0),
        }
    }

    /// The raw 32 bits of `id`.
    pub fn get_bits(&self, id: ParamId) -> u32 {
        self.get(id).to_bits()
    }

    /// Sets `id` without any check (for the drive's own read-only counters).
    pub fn set_internal(&mut self, id: ParamId, value: ParamValue) {
        if let Some(b) = Self::slot(id).and_then(|i| self.bits.get_mut(i)) {
            *b = value.to_bits();
        }
    }

    /// Reads wire index `index`: `(status, value bits)` as the drive answers.
    pub fn read(&self, index: u8) -> (ParamStatus, u32) {
        match spec(index) {
            Some(s) => (ParamStatus::Ok, self.get_bits(s.id)),
            None => (ParamStatus::UnknownParam, 0),
        }
    }

    /// Writes wire index `index` in drive state `state`: `(status, value bits after the request)`.
    pub fn write(&mut self, index: u8, bits: u32, state: NodeState) -> (ParamStatus, u32) {
        let Some(s) = spec(index) else {
            return (ParamStatus::UnknownParam, 0);
        };
        match s.check_write(bits, state) {
            Ok(v) if !self.consistent_with(s.id, v) => (ParamStatus::OutOfRange, self.get_bits(s.id)),
            Ok(v) => {
                self.set_internal(s.id, v);
                (ParamStatus::Ok, v.to_bits())
            }
            Err(st) => (st, self.get_bits(s.id)),
        }
    }

    /// The most joints a layout with damping codes holds on this drive's `bus_mode`.
    fn max_damped_joints(&self) -> f64 {
        crate::layout::max_damped_joints(self.get(ParamId::BusMode).as_f64() != 0.0) as f64
    }

    /// The rules between parameters (`docs/protocol.md` §7): `position_min < position_max`, a
    /// `joint_count` that leaves the drive its own slot (at least its node id), and with
    /// `local_damping` on, a `joint_count` whose cycle frames fit ([`crate::layout::max_damped_joints`]).
    fn consistent_with(&self, id: ParamId, v: ParamValue) -> bool {
        let x = v.as_f64();
        match id {
            ParamId::PositionMin => x < self.get(ParamId::PositionMax).as_f64(),
            ParamId::PositionMax => x > self.get(ParamId::PositionMin).as_f64(),
            ParamId::JointCount => {
                x >= self.get(ParamId::NodeIdParam).as_f64()
                    && (self.get(ParamId::LocalDamping).as_f64() == 0.0 || x <= self.max_damped_joints())
            }
            ParamId::LocalDamping => x == 0.0 || self.get(ParamId::JointCount).as_f64() <= self.max_damped_joints(),
            ParamId::BusMode => {
                self.get(ParamId::LocalDamping).as_f64() == 0.0
                    || self.get(ParamId::JointCount).as_f64() <= crate::layout::max_damped_joints(x != 0.0) as f64
            }
            _ => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_table_is_the_search() {
        for index in 0..=u8::MAX {
            assert_eq!(slot_of(index), PARAMS.iter().position(|s| s.id as u8 == index), "{index:#x}");
        }
    }

    #[test]
    fn table_is_consistent() {
        for (i, s) in PARAMS.iter().enumerate() {
            assert_eq!(spec(s.id as u8), Some(s));
            assert!(PARAMS.iter().skip(i + 1).all(|t| t.id as u8 != s.id as u8 && t.name != s.name));
            let d = s.default.as_f64();
            if s.access != Access::ReadOnly {
                assert!(d >= s.min && d <= s.max, "{} default out of range", s.name);
            }
        }
    }

    #[test]
    fn writes() {
        let mut st = ParamStore::default();
        let pre = NodeState::PreOperational;
        assert_eq!(st.write(0x03, 5, pre), (ParamStatus::Ok, 5));
        assert_eq!(st.write(0x03, 0, pre), (ParamStatus::OutOfRange, 5));
        assert_eq!(st.write(0x03, 4, NodeState::Operational), (ParamStatus::WrongState, 5));
        assert_eq!(st.write(0x10, 4, pre).0, ParamStatus::ReadOnly);
        assert_eq!(st.write(0x7F, 4, pre).0, ParamStatus::UnknownParam);
        assert_eq!(st.write(0x01, f32::NAN.to_bits(), pre).0, ParamStatus::OutOfRange);
        assert_eq!(st.write(0x01, 2.5f32.to_bits(), NodeState::Operational), (ParamStatus::Ok, 2.5f32.to_bits()));
        assert_eq!(st.get(ParamId::TorqueLimit), ParamValue::F32(2.5));
        assert_eq!(st.write(0x02, (-12i32) as u32, pre).0, ParamStatus::Ok);
        assert_eq!(st.get(ParamId::TorqueLsbExp), ParamValue::I32(-12));
    }

    #[test]
    fn the_safe_hold_is_off_by_default_and_writable_in_operation() {
        let mut st = ParamStore::default();
        assert_eq!(st.get(ParamId::SafeStiffness), ParamValue::F32(0.0));
        assert_eq!(st.get(ParamId::StandstillWindow), ParamValue::F32(0.0));
        let op = NodeState::Operational;
        assert_eq!(st.write(0x1A, 1500.0f32.to_bits(), op), (ParamStatus::Ok, 1500.0f32.to_bits()));
        assert_eq!(st.write(0x1A, (-1.0f32).to_bits(), op).0, ParamStatus::OutOfRange);
        assert_eq!(st.write(0x1A, 2.0e5f32.to_bits(), op).0, ParamStatus::OutOfRange);
        assert_eq!(st.write(0x1B, 0.05f32.to_bits(), NodeState::SafeState), (ParamStatus::Ok, 0.05f32.to_bits()));
        assert_eq!(st.write(0x1B, 9.0f32.to_bits(), op).0, ParamStatus::OutOfRange);
        assert_eq!(st.write(0x1B, f32::INFINITY.to_bits(), op).0, ParamStatus::OutOfRange);
        assert_eq!(st.write(0x1B, 0.1f32.to_bits(), NodeState::Boot).0, ParamStatus::WrongState);
    }
}
