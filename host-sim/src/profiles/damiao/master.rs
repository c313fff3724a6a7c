//! The firmware's [`DamiaoMaster`] as the host's loops and rigs drive it
//! ([`crate::bus::master::HostMaster`]).

use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};

crate::bus::master::impl_host_master!(DamiaoMaster,
    failed: DamiaoPhase::Failed,
    finished: DamiaoPhase::Stopped | DamiaoPhase::Failed,
    operational: DamiaoPhase::Operational,
    stopped: DamiaoPhase::SafeStop { .. } | DamiaoPhase::Stopped | DamiaoPhase::Failed,
    missing: |d| d.missing_replies);
