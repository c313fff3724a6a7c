//! What a scenario file's fields are checked against, shared by the scenario format
//! ([`super::scenario`]) and its fault tables ([`super::faults`]), below both: the error naming a
//! field that cannot be used, and the limits of the values.

/// A scenario that cannot be used, naming the field.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The field (dotted path) or the file.
    pub field: String,
    /// Why.
    pub reason: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for ScenarioError {}

/// The error of `field`, saying why.
pub(crate) fn err(field: &str, reason: impl Into<String>) -> ScenarioError {
    ScenarioError { field: field.into(), reason: reason.into() }
}

/// The limits a scenario's values are checked against when it is loaded (`docs/runtime.md`,
/// Validation): what a drive accepts, and beyond that what no run needs, so that an absurd value
/// is refused with its field named rather than found out later as an overflow, a hang or NaN.
pub mod limits {
    /// Longest run, s (a day of simulated time; the soak is an hour).
    pub const MAX_DURATION_S: f64 = 86_400.0;
    /// Longest scenario name (it names the output folder).
    pub const NAME_MAX_LEN: usize = 64;
    /// Largest |gravity| component, m/s².
    pub const MAX_GRAVITY_M_S2: f64 = 100.0;
    /// Highest natural frequency of the simulated joints' end stops, rad/s (ω·dt ≤ 0.5 at the
    /// plant's 0.1 ms steps).
    pub const MAX_END_STOP_FREQUENCY_RAD_S: f64 = 5_000.0;
    /// Slowest bit rate, bit/s.
    pub const MIN_BIT_RATE_BPS: u32 = 10_000;
    /// Fastest nominal (arbitration) bit rate, bit/s (ISO 11898-1).
    pub const MAX_NOMINAL_BPS: u32 = 1_000_000;
    /// Fastest CAN FD data bit rate, bit/s.
    pub const MAX_DATA_BPS: u32 = 10_000_000;
    /// Largest |force| or |torque| component of a scripted wrench, N or N·m.
    pub const MAX_WRENCH: f64 = 10_000.0;
    /// Highest frequency of a sine force, Hz.
    pub const MAX_FREQUENCY_HZ: f64 = 10_000.0;
    /// Largest |gain| entry (stiffness N/m, N·m/rad; damping N·s/m, N·m·s/rad).
    pub const MAX_GAIN: f64 = 1.0e6;
    /// Longest torque lag of a drive, s.
    pub const MAX_TORQUE_LAG_S: f64 = 1.0;
    /// Largest friction or power-stage saturation of a drive, N·m or N·m·s/rad.
    pub const MAX_DRIVE_NM: f64 = 10_000.0;
    /// Largest noise standard deviation, rad or rad/s.
    pub const MAX_NOISE: f64 = 1_000.0;
    /// Largest velocity filter cut-off, Hz.
    pub const MAX_FILTER_HZ: f64 = 1.0e6;
    /// Largest |wall offset|, m.
    pub const MAX_WALL_OFFSET_M: f64 = 100.0;
    /// Stiffest wall, N/m.
    pub const MAX_WALL_STIFFNESS_N_M: f64 = 1.0e8;
    /// Largest wall damping, N·s/m.
    pub const MAX_WALL_DAMPING_N_S_M: f64 = 1.0e6;
    /// Longest delay of a `delay` fault, µs.
    pub const MAX_FAULT_DELAY_US: u64 = 1_000_000;

    /// The control periods a drive accepts, µs: the range of its `control_period` parameter.
    pub fn period_range_us() -> (u32, u32) {
        armbus_protocol::params::spec(armbus_protocol::params::ParamId::ControlPeriodUs as u8)
            .map_or((50, 100_000), |s| (s.min as u32, s.max as u32))
    }

    /// A name: 1..=[`NAME_MAX_LEN`] ASCII letters, digits, `-` or `_`.
    pub fn is_identifier(s: &str) -> bool {
        (1..=NAME_MAX_LEN).contains(&s.len()) && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    }
}
