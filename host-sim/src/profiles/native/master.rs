//! The firmware's native [`Master`] as the host's loops and rigs drive it ([`HostMaster`]).

use armbus_firmware::bus::CanBus;
use armbus_firmware::runtime::{Master, Phase};
use armbus_protocol::RawFrame;

use crate::bus::master::HostMaster;

impl<const N: usize> HostMaster for Master<f64, N> {
    fn start_cycle(&mut self, now_us: u64) {
        Master::start_cycle(self, now_us);
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        Master::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        Master::end_cycle(self, now_us);
    }
    fn flush<B: CanBus>(&mut self, bus: &mut B) {
        Master::flush(self, bus);
    }
    fn request_stop(&mut self) {
        Master::request_stop(self);
    }
    fn failed(&self) -> bool {
        matches!(self.phase(), Phase::Failed)
    }
    fn finished(&self) -> bool {
        matches!(self.phase(), Phase::Failed)
    }
    fn operational(&self) -> bool {
        self.phase() == Phase::Operational
    }
    fn missing(&self) -> u32 {
        u32::try_from(self.diagnostics().missing_replies).unwrap_or(u32::MAX)
    }
    fn phase_name(&self) -> String {
        format!("{:?}", self.phase())
    }
    fn stop_name(&self) -> Option<String> {
        self.stop_reason().map(|s| format!("{s:?}"))
    }
    fn describe(&self) -> String {
        format!("{:?} ({:?})", self.phase(), self.stop_reason())
    }
    fn bring_up_stopped(&self) -> Option<String> {
        matches!(self.phase(), Phase::SafeStop | Phase::Failed)
            .then(|| format!("{:?}: {:?}", self.phase(), self.stop_reason()))
    }
}
