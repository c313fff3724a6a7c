//! The firmware's [`Cia402Master`] as the host's loops and rigs drive it
//! ([`crate::bus::master::HostMaster`]).

use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};

crate::bus::master::impl_host_master!(Cia402Master,
    failed: Cia402Phase::Failed,
    finished: Cia402Phase::Stopped | Cia402Phase::Failed,
    operational: Cia402Phase::Operational,
    stopped: Cia402Phase::SafeStop { .. } | Cia402Phase::Stopped | Cia402Phase::Failed,
    missing: |d| d.missing_tpdos);
