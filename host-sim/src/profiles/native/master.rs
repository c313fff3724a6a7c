//! The firmware's native [`Master`] as the host's loops and rigs drive it
//! ([`crate::bus::master::HostMaster`]): it has no stopped phase (its safe stop cycles on); it
//! reads a period's replies stamped with the period's start, stops on bus-off, and says why a
//! two-program run failed in its own words.

use armbus_firmware::runtime::{Master, Phase};

crate::bus::master::impl_host_master!(Master,
failed: Phase::Failed,
finished: Phase::Failed,
operational: Phase::Operational,
stopped: Phase::SafeStop | Phase::Failed,
missing: |d| u32::try_from(d.missing_replies).unwrap_or(u32::MAX),
own: {
    const REPLIES_AT_PERIOD_START: bool = true;
    fn bus_off(&mut self) {
        Master::bus_off(self);
    }
    fn all_replied(&self) -> bool {
        self.replies_received() == N
    }
    fn run_failure(&self, periods: u64, exhausted: bool) -> String {
        if exhausted {
            format!("{periods} periods without a complete run; master in {:?} ({:?})", self.phase(), self.stop_reason())
        } else {
            format!("master failed: {:?}", self.stop_reason())
        }
    }
});
