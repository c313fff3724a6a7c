//! The CiA 402 drive profile (IEC 61800-7-201) as armbus uses it: the objects, controlword and
//! statusword, and the power drive state machine as pure functions, the drive's side
//! ([`next_state`]) and the master's ([`controlword_towards`]).
//!
//! ```text
//! Not ready to switch on ─(1, automatic)─► Switch on disabled ─(2 shutdown)─► Ready to switch on
//!   ─(3 switch on)─► Switched on ─(4 enable operation)─► Operation enabled ─(11 quick stop)─►
//!   Quick stop active ─(12 disable voltage, or automatic)─► Switch on disabled
//! any ─(13 fault)─► Fault reaction active ─(14, automatic)─► Fault ─(15 fault reset, rising edge)─►
//!   Switch on disabled
//! ```

use crate::macros::code_enum;

/// An object of the dictionary armbus uses: address, type, access, unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Object {
    /// Index.
    pub index: u16,
    /// Subindex.
    pub sub: u8,
    /// Name (CiA 402 / CiA 301).
    pub name: &'static str,
    /// Data type.
    pub ty: DataType,
    /// Access.
    pub access: Access,
    /// Unit of the value, as armbus reads it.
    pub unit: &'static str,
}

/// The CANopen data types of the objects used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DataType {
    /// INTEGER8.
    I8,
    /// UNSIGNED8.
    U8,
    /// INTEGER16.
    I16,
    /// UNSIGNED16.
    U16,
    /// INTEGER32.
    I32,
    /// UNSIGNED32.
    U32,
}

impl DataType {
    /// Its size, bytes.
    pub const fn size_bytes(self) -> u8 {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 => 4,
        }
    }

    /// `true` for a signed type.
    pub const fn signed(self) -> bool {
        matches!(self, Self::I8 | Self::I16 | Self::I32)
    }
}

/// Access of an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Access {
    /// Read only.
    Ro,
    /// Read and write.
    Rw,
}

const fn obj(index: u16, sub: u8, name: &'static str, ty: DataType, access: Access, unit: &'static str) -> Object {
    Object { index, sub, name, ty, access, unit }
}

/// The objects armbus relies on (`docs/cia402.md`).
pub mod objects {
    use super::{obj, Access::*, DataType::*, Object};

    /// Device type: low 16 bits the profile (402), high 16 bits its type.
    pub const DEVICE_TYPE: Object = obj(0x1000, 0, "device type", U32, Ro, "");
    /// Error register.
    pub const ERROR_REGISTER: Object = obj(0x1001, 0, "error register", U8, Ro, "");
    /// Communication cycle period.
    pub const CYCLE_PERIOD: Object = obj(0x1006, 0, "communication cycle period", U32, Rw, "µs");
    /// Consumer heartbeat time 1: `node << 16 | time_ms`.
    pub const CONSUMER_HEARTBEAT: Object = obj(0x1016, 1, "consumer heartbeat time 1", U32, Rw, "ms");
    /// Producer heartbeat time.
    pub const PRODUCER_HEARTBEAT: Object = obj(0x1017, 0, "producer heartbeat time", U16, Rw, "ms");
    /// RPDO1 communication parameter: COB-ID.
    pub const RPDO1_COB_ID: Object = obj(0x1400, 1, "RPDO1 COB-ID", U32, Rw, "");
    /// RPDO1 transmission type (0..=240 synchronous, 254/255 event).
    pub const RPDO1_TRANSMISSION: Object = obj(0x1400, 2, "RPDO1 transmission type", U8, Rw, "");
    /// RPDO1 mapping: number of mapped objects (subindex 0); entries at 1.. as `index << 16 |
    /// sub << 8 | bits`.
    pub const RPDO1_MAPPING_COUNT: Object = obj(0x1600, 0, "RPDO1 mapping count", U8, Rw, "");
    /// TPDO1 communication parameter: COB-ID.
    pub const TPDO1_COB_ID: Object = obj(0x1800, 1, "TPDO1 COB-ID", U32, Rw, "");
    /// TPDO1 transmission type (1: every SYNC).
    pub const TPDO1_TRANSMISSION: Object = obj(0x1800, 2, "TPDO1 transmission type", U8, Rw, "");
    /// TPDO1 mapping count.
    pub const TPDO1_MAPPING_COUNT: Object = obj(0x1A00, 0, "TPDO1 mapping count", U8, Rw, "");
    /// Controlword.
    pub const CONTROLWORD: Object = obj(0x6040, 0, "controlword", U16, Rw, "");
    /// Statusword.
    pub const STATUSWORD: Object = obj(0x6041, 0, "statusword", U16, Ro, "");
    /// Modes of operation.
    pub const MODES_OF_OPERATION: Object = obj(0x6060, 0, "modes of operation", I8, Rw, "");
    /// Modes of operation display.
    pub const MODES_DISPLAY: Object = obj(0x6061, 0, "modes of operation display", I8, Ro, "");
    /// Position actual value.
    pub const POSITION_ACTUAL: Object = obj(0x6064, 0, "position actual value", I32, Ro, "inc");
    /// Velocity actual value.
    pub const VELOCITY_ACTUAL: Object = obj(0x606C, 0, "velocity actual value", I32, Ro, "inc/s");
    /// Target torque, per mille of the rated torque.
    pub const TARGET_TORQUE: Object = obj(0x6071, 0, "target torque", I16, Rw, "‰ of 0x6076");
    /// Max torque, per mille of the rated torque.
    pub const MAX_TORQUE: Object = obj(0x6072, 0, "max torque", U16, Rw, "‰ of 0x6076");
    /// Rated torque.
    pub const RATED_TORQUE: Object = obj(0x6076, 0, "motor rated torque", U32, Rw, "mN·m");
    /// Torque actual value, per mille of the rated torque.
    pub const TORQUE_ACTUAL: Object = obj(0x6077, 0, "torque actual value", I16, Ro, "‰ of 0x6076");
    /// Torque offset, per mille of the rated torque (added in CSP/CSV).
    pub const TORQUE_OFFSET: Object = obj(0x60B2, 0, "torque offset", I16, Rw, "‰ of 0x6076");
    /// Target velocity (CSV).
    pub const TARGET_VELOCITY: Object = obj(0x60FF, 0, "target velocity", I32, Rw, "inc/s");
    /// Error code: the last fault's (CiA 402; 0: none).
    pub const ERROR_CODE: Object = obj(0x603F, 0, "error code", U16, Ro, "");
    /// Position encoder resolution: increments per [`ENCODER_REVOLUTIONS`] motor revolutions.
    pub const ENCODER_INCREMENTS: Object = obj(0x608F, 1, "encoder increments", U32, Ro, "inc");
    /// Position encoder resolution: motor revolutions.
    pub const ENCODER_REVOLUTIONS: Object = obj(0x608F, 2, "motor revolutions", U32, Ro, "rev");
    /// Supported drive modes: bit `m − 1` for mode `m` (CSP 0x80, CSV 0x100, CST 0x200).
    pub const SUPPORTED_MODES: Object = obj(0x6502, 0, "supported drive modes", U32, Ro, "");
    /// Store parameters, all (write the signature [`super::SAVE_SIGNATURE`], "save").
    pub const STORE_ALL: Object = obj(0x1010, 1, "save all parameters", U32, Rw, "");
    /// Identity: vendor id.
    pub const VENDOR_ID: Object = obj(0x1018, 1, "vendor-ID", U32, Ro, "");
    /// The velocity loop's proportional gain of a drive that offers the damping path
    /// (`docs/cia402.md` §7). Manufacturer-specific: this is where armbus' simulated drive keeps it;
    /// a real drive's is elsewhere, in its own unit.
    pub const VELOCITY_GAIN: Object = obj(0x2000, 0, "velocity loop gain", U32, Rw, "µN·m·s/rad");

    /// Every object above.
    pub const ALL: [Object; 30] = [
        DEVICE_TYPE,
        ERROR_REGISTER,
        CYCLE_PERIOD,
        CONSUMER_HEARTBEAT,
        PRODUCER_HEARTBEAT,
        RPDO1_COB_ID,
        RPDO1_TRANSMISSION,
        RPDO1_MAPPING_COUNT,
        TPDO1_COB_ID,
        TPDO1_TRANSMISSION,
        TPDO1_MAPPING_COUNT,
        CONTROLWORD,
        STATUSWORD,
        MODES_OF_OPERATION,
        MODES_DISPLAY,
        POSITION_ACTUAL,
        VELOCITY_ACTUAL,
        TARGET_TORQUE,
        MAX_TORQUE,
        RATED_TORQUE,
        TORQUE_ACTUAL,
        TORQUE_OFFSET,
        TARGET_VELOCITY,
        ERROR_CODE,
        ENCODER_INCREMENTS,
        ENCODER_REVOLUTIONS,
        SUPPORTED_MODES,
        STORE_ALL,
        VENDOR_ID,
        VELOCITY_GAIN,
    ];
}

/// The profile number in the low 16 bits of the device type (0x1000).
pub const PROFILE_402: u16 = 402;

/// The signature that 0x1010 (store parameters) takes: "save" as a little-endian u32.
pub const SAVE_SIGNATURE: u32 = u32::from_le_bytes(*b"save");

/// A supported-drive-modes (0x6502) bit of mode `m` (1..=32; 0 otherwise).
pub const fn supported_mode_bit(m: Mode) -> u32 {
    let k = m as u32;
    if k == 0 || k > 32 {
        0
    } else {
        1 << (k - 1)
    }
}

/// A PDO mapping entry: `index << 16 | sub << 8 | bits`.
pub const fn mapping_entry(o: &Object) -> u32 {
    ((o.index as u32) << 16) | ((o.sub as u32) << 8) | (o.ty.size_bytes() as u32 * 8)
}

code_enum! {
    /// Modes of operation (0x6060 / 0x6061) armbus names.
    pub enum Mode: u8 {
        /// Profile position.
        ProfilePosition = 1,
        /// Profile velocity.
        ProfileVelocity = 3,
        /// Homing.
        Homing = 6,
        /// Cyclic synchronous position.
        CyclicPosition = 8,
        /// Cyclic synchronous velocity (with the torque offset: the damping path of
        /// `docs/cia402.md`).
        CyclicVelocity = 9,
        /// Cyclic synchronous torque.
        CyclicTorque = 10,
    }
}

/// The states of the power drive state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum State {
    /// Not ready to switch on (initialising).
    NotReadyToSwitchOn,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    ReadyToSwitchOn,
    /// Switched on (power, no torque).
    SwitchedOn,
    /// Operation enabled (torque).
    OperationEnabled,
    /// Quick stop active.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
}

/// Statusword bits beyond the state's.
pub mod status_bits {
    /// Voltage enabled.
    pub const VOLTAGE_ENABLED: u16 = 1 << 4;
    /// Warning.
    pub const WARNING: u16 = 1 << 7;
    /// Remote (the drive takes commands from the bus).
    pub const REMOTE: u16 = 1 << 9;
    /// Target reached / in CST: the target torque is applied.
    pub const TARGET_REACHED: u16 = 1 << 10;
    /// Internal limit active (a torque or speed limit clamps the command).
    pub const INTERNAL_LIMIT: u16 = 1 << 11;
}

impl State {
    /// The state a statusword says (bits 0..=3, 5, 6; CiA 402 Table 30); `None` for a pattern that
    /// is none.
    pub const fn from_statusword(sw: u16) -> Option<Self> {
        Some(if sw & 0x4F == 0x00 {
            Self::NotReadyToSwitchOn
        } else if sw & 0x4F == 0x40 {
            Self::SwitchOnDisabled
        } else if sw & 0x6F == 0x21 {
            Self::ReadyToSwitchOn
        } else if sw & 0x6F == 0x23 {
            Self::SwitchedOn
        } else if sw & 0x6F == 0x27 {
            Self::OperationEnabled
        } else if sw & 0x6F == 0x07 {
            Self::QuickStopActive
        } else if sw & 0x4F == 0x0F {
            Self::FaultReactionActive
        } else if sw & 0x4F == 0x08 {
            Self::Fault
        } else {
            return None;
        })
    }

    /// The state's bits of a statusword (a drive ORs in the others).
    pub const fn statusword(self) -> u16 {
        match self {
            Self::NotReadyToSwitchOn => 0x00,
            Self::SwitchOnDisabled => 0x40,
            Self::ReadyToSwitchOn => 0x21,
            Self::SwitchedOn => 0x23,
            Self::OperationEnabled => 0x27,
            Self::QuickStopActive => 0x07,
            Self::FaultReactionActive => 0x0F,
            Self::Fault => 0x08,
        }
    }

    /// `true` where the drive applies torque (operation enabled; quick stop active brakes).
    pub const fn torque(self) -> bool {
        matches!(self, Self::OperationEnabled | Self::QuickStopActive | Self::FaultReactionActive)
    }
}

/// The controlword commands (CiA 402 Table 28), as the master sends them.
pub mod command {
    /// Shutdown: to ready to switch on.
    pub const SHUTDOWN: u16 = 0x0006;
    /// Switch on: to switched on.
    pub const SWITCH_ON: u16 = 0x0007;
    /// Switch on and enable operation (from ready to switch on, transitions 3 + 4).
    pub const ENABLE_OPERATION: u16 = 0x000F;
    /// Disable voltage: to switch on disabled.
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    /// Quick stop.
    pub const QUICK_STOP: u16 = 0x0002;
    /// Disable operation: from operation enabled to switched on.
    pub const DISABLE_OPERATION: u16 = 0x0007;
    /// Fault reset (bit 7, acted on at its rising edge).
    pub const FAULT_RESET: u16 = 0x0080;
}

/// The command a controlword is (Table 28's masks, fault reset first).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Command {
    /// `0xxx x110`.
    Shutdown,
    /// `0xxx 0111`.
    SwitchOn,
    /// `0xxx 1111`.
    EnableOperation,
    /// `0xxx xx0x`.
    DisableVoltage,
    /// `0xxx x01x`.
    QuickStop,
    /// `1xxx xxxx`.
    FaultReset,
}

impl Command {
    /// The command of a controlword.
    pub const fn of(cw: u16) -> Self {
        if cw & 0x80 != 0 {
            Self::FaultReset
        } else if cw & 0x02 == 0 {
            Self::DisableVoltage
        } else if cw & 0x06 == 0x02 {
            Self::QuickStop
        } else if cw & 0x07 == 0x06 {
            Self::Shutdown
        } else if cw & 0x0F == 0x07 {
            Self::SwitchOn
        } else {
            Self::EnableOperation
        }
    }
}

/// The drive's side: the state after `state` receives controlword `cw` (the previous controlword
/// `prev` gives fault reset its rising edge); `fault` true when the drive detects a fault now.
/// Automatic transitions (0, 1, 14; quick stop's end, 12) are [`settle`]'s.
pub const fn next_state(state: State, prev: u16, cw: u16, fault: bool) -> State {
    use State::*;
    if fault && !matches!(state, FaultReactionActive | Fault) {
        return FaultReactionActive;
    }
    match (state, Command::of(cw)) {
        (Fault, Command::FaultReset) if prev & 0x80 == 0 && !fault => SwitchOnDisabled,
        (Fault | FaultReactionActive | NotReadyToSwitchOn, _) => state,
        (_, Command::FaultReset) => state,
        (SwitchOnDisabled, Command::Shutdown) => ReadyToSwitchOn,
        (SwitchOnDisabled, _) => SwitchOnDisabled,
        (ReadyToSwitchOn, Command::SwitchOn) => SwitchedOn,
        (ReadyToSwitchOn, Command::EnableOperation) => OperationEnabled,
        (ReadyToSwitchOn, Command::DisableVoltage | Command::QuickStop) => SwitchOnDisabled,
        (ReadyToSwitchOn, Command::Shutdown) => ReadyToSwitchOn,
        (SwitchedOn, Command::EnableOperation) => OperationEnabled,
        (SwitchedOn, Command::Shutdown) => ReadyToSwitchOn,
        (SwitchedOn, Command::DisableVoltage | Command::QuickStop) => SwitchOnDisabled,
        (SwitchedOn, Command::SwitchOn) => SwitchedOn,
        (OperationEnabled, Command::SwitchOn) => SwitchedOn,
        (OperationEnabled, Command::Shutdown) => ReadyToSwitchOn,
        (OperationEnabled, Command::DisableVoltage) => SwitchOnDisabled,
        (OperationEnabled, Command::QuickStop) => QuickStopActive,
        (OperationEnabled, Command::EnableOperation) => OperationEnabled,
        (QuickStopActive, Command::DisableVoltage) => SwitchOnDisabled,
        (QuickStopActive, Command::EnableOperation) => OperationEnabled,
        (QuickStopActive, _) => QuickStopActive,
    }
}

/// The drive's automatic transitions: initialisation done (1), fault reaction done (14), quick
/// stop done (12, with `stopped`: the drive came to rest).
pub const fn settle(state: State, stopped: bool) -> State {
    match state {
        State::NotReadyToSwitchOn => State::SwitchOnDisabled,
        State::FaultReactionActive => State::Fault,
        State::QuickStopActive if stopped => State::SwitchOnDisabled,
        s => s,
    }
}

/// The master's side: the controlword that moves a drive in `state` one step towards `target`
/// (operation enabled, or switch on disabled to stop); `None` when it is there (or cannot get
/// there by command: not ready to switch on, fault reaction active). From fault the step is a
/// fault reset (the master alternates it with 0 for the rising edge: `prev`).
pub const fn controlword_towards(state: State, target: State, prev: u16) -> Option<u16> {
    use State::*;
    if matches!((state, target), (OperationEnabled, OperationEnabled) | (SwitchOnDisabled, SwitchOnDisabled)) {
        return None;
    }
    match (state, target) {
        (NotReadyToSwitchOn | FaultReactionActive, _) => None,
        (Fault, _) => Some(if prev & 0x80 != 0 { 0 } else { command::FAULT_RESET }),
        (_, SwitchOnDisabled) => Some(command::DISABLE_VOLTAGE),
        (SwitchOnDisabled, _) => Some(command::SHUTDOWN),
        (ReadyToSwitchOn, _) => Some(command::SWITCH_ON),
        (SwitchedOn | QuickStopActive, _) => Some(command::ENABLE_OPERATION),
        (OperationEnabled, _) => None,
    }
}

/// Per mille of a rated torque (0x6071, 0x6077, 0x60B2) to N·m: `‰ · rated_mnm / 10⁶`.
pub fn permille_to_nm(permille: i16, rated_mnm: u32) -> f64 {
    f64::from(permille) * f64::from(rated_mnm) * 1e-6
}

/// N·m to per mille of a rated torque, rounded to the nearest and saturated at ±`limit_permille`
/// (the drive's max torque 0x6072, at most 32 767); `None` for NaN, an infinity or a rated torque
/// of 0, and the flag `true` when the value was clamped.
pub fn nm_to_permille(nm: f64, rated_mnm: u32, limit_permille: u16) -> Option<(i16, bool)> {
    if !nm.is_finite() || rated_mnm == 0 {
        return None;
    }
    let x = nm * 1e6 / f64::from(rated_mnm);
    let lim = f64::from(limit_permille.min(i16::MAX as u16));
    let clamped = x.clamp(-lim, lim);
    let r = if clamped >= 0.0 { (clamped + 0.5) as i64 } else { -((-clamped + 0.5) as i64) };
    Some((r.clamp(-i64::from(i16::MAX), i64::from(i16::MAX)) as i16, clamped != x))
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATES: [State; 8] = [
        State::NotReadyToSwitchOn,
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::FaultReactionActive,
        State::Fault,
    ];

    #[test]
    fn statuswords_both_ways() {
        for s in STATES {
            // With the other bits set as a drive would (voltage, remote, target reached, warning).
            for extra in [0, status_bits::REMOTE | status_bits::TARGET_REACHED | status_bits::WARNING] {
                assert_eq!(State::from_statusword(s.statusword() | extra), Some(s), "{s:?}");
            }
        }
        // Real drives' words: 0x0250 switch on disabled (remote, voltage), 0x1637 operation enabled.
        assert_eq!(State::from_statusword(0x0250), Some(State::SwitchOnDisabled));
        assert_eq!(State::from_statusword(0x1637), Some(State::OperationEnabled));
        assert_eq!(State::from_statusword(0x0218), Some(State::Fault));
        // Every word decodes or not without a panic; 0x0001 is no state.
        assert_eq!(State::from_statusword(0x0001), None);
        assert!((0..=u16::MAX).filter_map(State::from_statusword).count() > 0);
    }

    #[test]
    fn the_master_walks_a_drive_to_operation_enabled_and_back() {
        for start in [State::SwitchOnDisabled, State::ReadyToSwitchOn, State::SwitchedOn, State::QuickStopActive] {
            let (mut s, mut prev) = (start, 0u16);
            let mut steps = 0;
            while let Some(cw) = controlword_towards(s, State::OperationEnabled, prev) {
                s = next_state(s, prev, cw, false);
                prev = cw;
                steps += 1;
                assert!(steps < 5, "{start:?} stuck at {s:?}");
            }
            assert_eq!(s, State::OperationEnabled, "{start:?}");
            let cw = controlword_towards(s, State::SwitchOnDisabled, prev).unwrap();
            assert_eq!(next_state(s, prev, cw, false), State::SwitchOnDisabled);
        }
        // From fault: reset at a rising edge only.
        let mut s = settle(next_state(State::OperationEnabled, 0x0F, 0x0F, true), false);
        assert_eq!(s, State::Fault);
        let mut prev = 0x0F;
        let mut steps = 0;
        while let Some(cw) = controlword_towards(s, State::OperationEnabled, prev) {
            s = next_state(s, prev, cw, false);
            prev = cw;
            steps += 1;
            assert!(steps < 8);
        }
        assert_eq!(s, State::OperationEnabled);
        // A held fault-reset bit resets once.
        assert_eq!(next_state(State::Fault, 0x80, 0x80, false), State::Fault);
    }

    #[test]
    fn transitions_of_the_table() {
        use command::*;
        let t = |s, cw| next_state(s, 0, cw, false);
        assert_eq!(t(State::SwitchOnDisabled, SHUTDOWN), State::ReadyToSwitchOn); // 2
        assert_eq!(t(State::ReadyToSwitchOn, SWITCH_ON), State::SwitchedOn); // 3
        assert_eq!(t(State::SwitchedOn, ENABLE_OPERATION), State::OperationEnabled); // 4
        assert_eq!(t(State::OperationEnabled, DISABLE_OPERATION), State::SwitchedOn); // 5
        assert_eq!(t(State::SwitchedOn, SHUTDOWN), State::ReadyToSwitchOn); // 6
        assert_eq!(t(State::ReadyToSwitchOn, QUICK_STOP), State::SwitchOnDisabled); // 7
        assert_eq!(t(State::OperationEnabled, SHUTDOWN), State::ReadyToSwitchOn); // 8
        assert_eq!(t(State::OperationEnabled, DISABLE_VOLTAGE), State::SwitchOnDisabled); // 9
        assert_eq!(t(State::SwitchedOn, DISABLE_VOLTAGE), State::SwitchOnDisabled); // 10
        assert_eq!(t(State::OperationEnabled, QUICK_STOP), State::QuickStopActive); // 11
        assert_eq!(t(State::QuickStopActive, DISABLE_VOLTAGE), State::SwitchOnDisabled); // 12
        assert_eq!(settle(State::QuickStopActive, true), State::SwitchOnDisabled); // 12, automatic
        assert_eq!(next_state(State::SwitchedOn, 0, SWITCH_ON, true), State::FaultReactionActive); // 13
        assert_eq!(settle(State::FaultReactionActive, false), State::Fault); // 14
        assert_eq!(t(State::Fault, FAULT_RESET), State::SwitchOnDisabled); // 15
        assert_eq!(t(State::QuickStopActive, ENABLE_OPERATION), State::OperationEnabled); // 16
        assert_eq!(settle(State::NotReadyToSwitchOn, false), State::SwitchOnDisabled); // 1
                                                                                       // Every state and controlword gives a state without a panic.
        for s in STATES {
            for cw in 0..=0xFFu16 {
                let n = next_state(s, 0, cw, false);
                assert!(STATES.contains(&n));
            }
        }
    }

    #[test]
    fn torque_in_per_mille() {
        // A 2.39 N·m rated motor: 1000 ‰ = 2.39 N·m.
        assert_eq!(nm_to_permille(2.39, 2390, 3000), Some((1000, false)));
        assert_eq!(nm_to_permille(-1.0, 2390, 3000), Some((-418, false)));
        assert_eq!(nm_to_permille(100.0, 2390, 3000), Some((3000, true)));
        assert_eq!(nm_to_permille(f64::NAN, 2390, 3000), None);
        assert_eq!(nm_to_permille(1.0, 0, 3000), None);
        assert!((permille_to_nm(-418, 2390) + 0.999_02).abs() < 1e-9);
        assert_eq!(mapping_entry(&objects::TARGET_TORQUE), 0x6071_0010);
        assert_eq!(mapping_entry(&objects::POSITION_ACTUAL), 0x6064_0020);
        assert_eq!(Mode::from_raw(10), Some(Mode::CyclicTorque));
    }
}
