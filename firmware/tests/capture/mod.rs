//! A CAN controller double for the runtime tests: it keeps every frame the master transmits and
//! never has one to receive (the tests hand the master its frames themselves).

use armbus_firmware::bus::{BusError, CanBus};
use armbus_protocol::RawFrame;

/// Every frame transmitted, in order.
#[derive(Default)]
pub struct Capture(pub Vec<RawFrame>);

impl CanBus for Capture {
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        self.0.push(*frame);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        Err(nb::Error::WouldBlock)
    }
}
