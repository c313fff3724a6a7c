//! The firmware's [`DamiaoMaster`] as the host's loops and rigs drive it ([`HostMaster`]).

use armbus_firmware::bus::CanBus;
use armbus_firmware::runtime::damiao::{DamiaoMaster, DamiaoPhase};
use armbus_protocol::RawFrame;

use crate::bus::master::HostMaster;

impl<const N: usize> HostMaster for DamiaoMaster<f64, N> {
    fn start_cycle(&mut self, now_us: u64) {
        DamiaoMaster::start_cycle(self, now_us);
    }
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame) {
        DamiaoMaster::handle_frame(self, now_us, f);
    }
    fn end_cycle(&mut self, now_us: u64) {
        DamiaoMaster::end_cycle(self, now_us);
    }
    fn flush<B: CanBus>(&mut self, bus: &mut B) {
        DamiaoMaster::flush(self, bus);
    }
    fn request_stop(&mut self) {
        DamiaoMaster::request_stop(self);
    }
    fn failed(&self) -> bool {
        matches!(self.phase(), DamiaoPhase::Failed)
    }
    fn finished(&self) -> bool {
        matches!(self.phase(), DamiaoPhase::Stopped | DamiaoPhase::Failed)
    }
    fn operational(&self) -> bool {
        self.phase() == DamiaoPhase::Operational
    }
    fn missing(&self) -> u32 {
        self.diagnostics().missing_replies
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
        matches!(self.phase(), DamiaoPhase::SafeStop { .. } | DamiaoPhase::Stopped | DamiaoPhase::Failed)
            .then(|| format!("{:?}: {:?}", self.phase(), self.stop_reason()))
    }
}
