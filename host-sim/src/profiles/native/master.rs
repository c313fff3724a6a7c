//! The firmware's native [`Master`] as the host's loops and rigs drive it
//! ([`crate::bus::master::HostMaster`]): it has no stopped phase (its safe stop cycles on).

use armbus_firmware::runtime::{Master, Phase};

crate::bus::master::impl_host_master!(Master,
    failed: Phase::Failed,
    finished: Phase::Failed,
    operational: Phase::Operational,
    stopped: Phase::SafeStop | Phase::Failed,
    missing: |d| u32::try_from(d.missing_replies).unwrap_or(u32::MAX));
