//! The hardware boundary of the runtime: a CAN (FD) controller and a monotonic clock, as small
//! traits (embassy style). One thin adapter per platform implements them.
//!
//! * [`CanBus`] is the runtime's view: transmit with `nb` semantics (a frame of lower priority may
//!   be displaced from a full mailbox and handed back, as `embedded_can::nb::Can::transmit` does),
//!   receive without blocking. CAN FD controllers implement it directly (embedded-can has no FD
//!   frame type).
//! * [`ClassicCan`] adapts any `embedded_can::nb::Can` (classic frames only).
//! * [`Clock`]: microseconds since an arbitrary origin, injected rather than read from a global.

use armbus_protocol::{FdFrame, RawFrame};

/// Why the bus refused a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BusError {
    /// The controller reported an error (error passive, bus-off, …).
    Controller,
    /// The frame cannot be sent on this controller (an FD frame on a classic-only one).
    Unsupported,
}

/// A CAN or CAN FD controller.
pub trait CanBus {
    /// Queues `frame`. `Ok(Some(f))`: `f`, of lower priority, was displaced from the mailbox and
    /// must be queued again; `Err(nb::Error::WouldBlock)`: no room now.
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError>;
    /// A received frame, or `WouldBlock` when none is waiting.
    fn receive(&mut self) -> nb::Result<RawFrame, BusError>;
}

/// A monotonic time source.
pub trait Clock {
    /// Microseconds since an arbitrary origin; never decreases.
    fn now_us(&mut self) -> u64;
}

/// [`CanBus`] over an `embedded_can::nb::Can` (classic CAN).
#[derive(Debug)]
pub struct ClassicCan<C>(pub C);

impl<C> CanBus for ClassicCan<C>
where
    C: embedded_can::nb::Can,
{
    fn transmit(&mut self, frame: &RawFrame) -> nb::Result<Option<RawFrame>, BusError> {
        if frame.fd() {
            return Err(nb::Error::Other(BusError::Unsupported));
        }
        let f = <C::Frame as embedded_can::Frame>::new(FdFrame::id(frame), frame.payload())
            .ok_or(nb::Error::Other(BusError::Unsupported))?;
        match self.0.transmit(&f) {
            Ok(None) => Ok(None),
            Ok(Some(displaced)) => Ok(to_raw(&displaced)),
            Err(nb::Error::WouldBlock) => Err(nb::Error::WouldBlock),
            Err(nb::Error::Other(_)) => Err(nb::Error::Other(BusError::Controller)),
        }
    }

    fn receive(&mut self) -> nb::Result<RawFrame, BusError> {
        match self.0.receive() {
            Ok(f) => {
                // Remote and extended frames still reach the protocol decoder, which refuses them.
                let raw = to_raw(&f);
                raw.ok_or(nb::Error::WouldBlock)
            }
            Err(nb::Error::WouldBlock) => Err(nb::Error::WouldBlock),
            Err(nb::Error::Other(_)) => Err(nb::Error::Other(BusError::Controller)),
        }
    }
}

fn to_raw<F: embedded_can::Frame>(f: &F) -> Option<RawFrame> {
    if f.is_remote_frame() {
        return <RawFrame as embedded_can::Frame>::new_remote(f.id(), f.dlc());
    }
    <RawFrame as FdFrame>::new_frame(f.id(), f.data(), false, false)
}
