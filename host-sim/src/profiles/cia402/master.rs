//! The firmware's [`Cia402Master`] as the host's loops and rigs drive it ([`HostMaster`]).

use armbus_firmware::bus::CanBus;
use armbus_firmware::runtime::cia402::{Cia402Master, Cia402Phase};
use armbus_protocol::RawFrame;

use crate::bus::master::HostMaster;

impl<const N: usize> HostMaster for Cia402Master<f64, N> {
    fn start_cycle(&mut self, now_us: u64) {
        Cia402Master::start_cycle(self, now_us);
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        Cia402Master::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        Cia402Master::end_cycle(self, now_us);
    }
    fn flush<B: CanBus>(&mut self, bus: &mut B) {
        Cia402Master::flush(self, bus);
    }
    fn request_stop(&mut self) {
        Cia402Master::request_stop(self);
    }
    fn failed(&self) -> bool {
        matches!(self.phase(), Cia402Phase::Failed)
    }
    fn finished(&self) -> bool {
        matches!(self.phase(), Cia402Phase::Stopped | Cia402Phase::Failed)
    }
    fn operational(&self) -> bool {
        self.phase() == Cia402Phase::Operational
    }
    fn missing(&self) -> u32 {
        self.diagnostics().missing_tpdos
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
        matches!(self.phase(), Cia402Phase::SafeStop { .. } | Cia402Phase::Stopped | Cia402Phase::Failed)
            .then(|| format!("{:?}: {:?}", self.phase(), self.stop_reason()))
    }
}
