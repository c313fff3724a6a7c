//! What the scenario format is told of the CiA 402 profile ([`RULES`]) and its built-in scenarios
//! ([`SCENARIOS`], `host-sim/scenarios/`), for the registry's catalog (`crate::profiles::CATALOG`).

use crate::formats::scenario::{DriveRule, ProfileRules};

/// The CiA 402 profile's row: classic CAN only, the drives' velocity gain set at bring-up (CSV).
pub const RULES: ProfileRules = ProfileRules {
    name: "cia402",
    budget: armbus_protocol::timing::budget::Profile::Cia402,
    gripper: false,
    classic_only: Some("CANopen (CiA 301) runs on classic CAN: kind = \"classic\""),
    drive: DriveRule::GainAtBringUp { mode: "CiA 402 CSV" },
};

/// The built-in scenarios on CiA 402 drives: name, text.
pub const SCENARIOS: [(&str, &str); 2] = [
    ("cia402-classic", include_str!("../../../scenarios/cia402-classic.toml")),
    ("cia402-classic-damped", include_str!("../../../scenarios/cia402-classic-damped.toml")),
];
