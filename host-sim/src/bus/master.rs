//! The master's side of a bus as the host's loops drive it ([`HostMaster`]): the lockstep and
//! real-time loops of [`crate::bus::lockstep`] and [`crate::bus::realtime`] and the in-process
//! rigs run any firmware master through it. Each profile implements it for its firmware master
//! (in `crate::profiles`); a firmware master generic over its profile takes one blanket
//! implementation.

use armbus_firmware::bus::CanBus;
use armbus_protocol::RawFrame;

/// A firmware bus master, as the host drives it.
pub trait HostMaster {
    /// The start of a period at `now_us`.
    fn start_cycle(&mut self, now_us: u64);
    /// A frame from the bus at `now_us`.
    fn handle_frame(&mut self, now_us: u64, f: &RawFrame);
    /// The period's deadline at `now_us`: the law runs on what has arrived.
    fn end_cycle(&mut self, now_us: u64);
    /// Its queued frames onto `bus`.
    fn flush<B: CanBus>(&mut self, bus: &mut B);
    /// Stops as after an anomaly (the operator's stop).
    fn request_stop(&mut self);
    /// `true` once its bring-up failed.
    fn failed(&self) -> bool;
    /// `true` once it is done: stopped after a stop, or failed.
    fn finished(&self) -> bool;
    /// `true` while the law commands the drives.
    fn operational(&self) -> bool;
    /// Its count of missing answers so far.
    fn missing(&self) -> u32;
    /// Its phase, for the statistics (`{:?}`).
    fn phase_name(&self) -> String;
    /// Its stop reason, for the statistics (`{:?}`).
    fn stop_name(&self) -> Option<String>;
    /// Its phase and stop reason, for a message: `phase (reason)`.
    fn describe(&self) -> String {
        format!("{} ({})", self.phase_name(), self.stop_name().map_or_else(|| "None".to_string(), |s| format!("Some({s})")))
    }
    /// Why it can no longer bring the drives up (it stopped or failed), if so: `phase: reason`.
    fn bring_up_stopped(&self) -> Option<String>;
}
