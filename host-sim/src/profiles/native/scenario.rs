//! What the scenario format is told of the native profile ([`RULES`]) and its built-in scenarios
//! ([`SCENARIOS`], `host-sim/scenarios/`), for the registry's catalog (`crate::profiles::CATALOG`).

use crate::formats::scenario::{DriveRule, ProfileRules};

/// The native profile's row: `[drive]` as written (drive-local damping on `local_damping`), any
/// bus kind, no gripper.
pub const RULES: ProfileRules = ProfileRules {
    name: "armbus",
    budget: armbus_protocol::timing::budget::Profile::Armbus,
    gripper: false,
    classic_only: None,
    drive: DriveRule::Written,
};

/// The built-in scenarios on armbus' own drives: name, text (included at compile time).
pub const SCENARIOS: [(&str, &str); 11] = [
    ("paper-sim1", include_str!("../../../scenarios/paper-sim1.toml")),
    ("paper-sim2", include_str!("../../../scenarios/paper-sim2.toml")),
    ("wall-contact", include_str!("../../../scenarios/wall-contact.toml")),
    ("bus-fd-1khz", include_str!("../../../scenarios/bus-fd-1khz.toml")),
    ("bus-classic-500hz", include_str!("../../../scenarios/bus-classic-500hz.toml")),
    ("bus-classic-100hz", include_str!("../../../scenarios/bus-classic-100hz.toml")),
    ("paper-sim1-fd-1khz", include_str!("../../../scenarios/paper-sim1-fd-1khz.toml")),
    ("paper-sim2-fd-1khz", include_str!("../../../scenarios/paper-sim2-fd-1khz.toml")),
    ("paper-sim2-classic-500hz", include_str!("../../../scenarios/paper-sim2-classic-500hz.toml")),
    ("bus-fd-1khz-real-drive", include_str!("../../../scenarios/bus-fd-1khz-real-drive.toml")),
    ("track-waypoints-fd-1khz", include_str!("../../../scenarios/track-waypoints-fd-1khz.toml")),
];
