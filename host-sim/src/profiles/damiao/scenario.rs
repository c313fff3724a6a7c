//! What the scenario format is told of the Damiao profile ([`RULES`]) and its built-in scenarios
//! ([`SCENARIOS`], `host-sim/scenarios/`), for the registry's catalog (`crate::profiles::CATALOG`).

use crate::formats::scenario::{DriveRule, ProfileRules};

/// The smallest `kd` limit of the OpenArm v1.0 arm's motors, N·m·s/rad.
fn openarm_kd_max() -> f64 {
    armbus_protocol::damiao::OPENARM_V10.iter().map(|m| m.kind.ranges().kd_max_nm_s_rad).fold(f64::INFINITY, f64::min)
}

/// The Damiao profile's row: the motors' MIT `kd` is the drive-local damping, a gripper motor may
/// be added.
pub const RULES: ProfileRules = ProfileRules {
    name: "damiao",
    budget: armbus_protocol::timing::budget::Profile::Damiao,
    gripper: true,
    classic_only: None,
    drive: DriveRule::MotorKd {
        kd_max: openarm_kd_max,
        refusal: "with profile = \"damiao\" the motors' kd is the drive-local damping: leave local_damping out",
    },
};

/// The built-in scenarios on the OpenArm arm's Damiao motors: name, text.
pub const SCENARIOS: [(&str, &str); 2] = [
    ("openarm-fd", include_str!("../../../scenarios/openarm-fd.toml")),
    ("openarm-classic", include_str!("../../../scenarios/openarm-classic.toml")),
];
