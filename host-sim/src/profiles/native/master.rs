//! The firmware's native [`Master`] as the host's loops and rigs drive it
//! ([`crate::bus::master::HostMaster`]): it has no stopped phase (its safe stop cycles on); it
//! reads a period's replies stamped with the period's start, stops on bus-off, and says why a
//! two-program run failed in its own words; in real time it counts its replies (a period's wait
//! ends once all are in), sends what a frame's handling queued at once, and does not stop at the
//! run's end.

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
    fn runs_cycle(&self, sent: &[armbus_protocol::RawFrame]) -> bool {
        // SYNC (0x080) or the torque frames that start a cycle (0x081..).
        sent.iter().any(|f| !f.is_extended() && (0x080..0x100).contains(&f.raw_id()))
    }
    fn is_reply(&self, f: &armbus_protocol::RawFrame) -> bool {
        !f.is_extended() && (0x101..0x180).contains(&f.raw_id())
    }
    const FLUSH_EACH_FRAME: bool = true;
    const STOP_AT_END: bool = false;
    fn missed_replies(&self, cycling: bool, replied: bool, _missing_before: u32) -> bool {
        cycling && !replied
    }
    fn run_failure(&self, periods: u64, exhausted: bool) -> String {
        if exhausted {
            format!("{periods} periods without a complete run; master in {:?} ({:?})", self.phase(), self.stop_reason())
        } else {
            format!("master failed: {:?}", self.stop_reason())
        }
    }
});
