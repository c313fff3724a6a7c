//! The master's side of the in-process bus ([`crate::bus::inproc`]): [`MasterPort`], the port a
//! rig's firmware master sends and receives through at the rig's present, and the record of its
//! life for replaying it elsewhere ([`MasterEvent`]). Used by every profile's rig
//! ([`crate::rig::played::ProfileRig`]).

use armbus_firmware::bus::{BusError, CanBus};
use armbus_protocol::RawFrame;

use crate::bus::inproc::MasterInbox;

/// The master's side of the in-process bus.
#[derive(Debug, Default)]
pub struct MasterPort {
    /// Frames the master sent, not yet delivered.
    pub sent: Vec<RawFrame>,
    /// Frames delivered to the master, with their reception time (µs).
    pub inbox: MasterInbox,
    /// Everything the master saw and did, in order, when enabled (for replay on the MCU).
    pub trace: Option<Vec<MasterEvent>>,
    /// The master's present, µs: what has arrived by then is received.
    pub now_us: u64,
}

/// One event of the master's life, for replaying it elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MasterEvent {
    /// A frame handed to the master at a time (µs).
    Rx(u64, RawFrame),
    /// `start_cycle` at a time.
    Start(u64),
    /// A frame the master transmitted.
    Tx(RawFrame),
    /// `end_cycle` at a time.
    End(u64),
}

impl CanBus for MasterPort {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.sent.push(*frame);
        if let Some(t) = self.trace.as_mut() {
            t.push(MasterEvent::Tx(*frame));
        }
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        // Only what has arrived by the master's present.
        if self.inbox.front().is_none_or(|(t, _)| *t > self.now_us) {
            return Err(nb::Error::WouldBlock);
        }
        let (_, f) = self.inbox.pop_front().ok_or(nb::Error::WouldBlock)?;
        if let Some(t) = self.trace.as_mut() {
            t.push(MasterEvent::Rx(self.now_us, f));
        }
        Ok(f)
    }
}

impl MasterPort {
    /// Records `e` in the trace, when tracing.
    pub fn event(&mut self, e: MasterEvent) {
        if let Some(t) = self.trace.as_mut() {
            t.push(e);
        }
    }
}

pub use crate::bus::inproc::LoggedFrame;

pub use crate::bus::COMPUTE_US;
