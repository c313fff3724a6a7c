//! What every drive checker does on its bus, whatever the profile: a frame out, and the frames that
//! come back within a window, by the transport's clock ([`crate::bus::transport::Transport::now`]:
//! the wall clock on SocketCAN, a virtual one in process).

use std::time::Duration;

use armbus_protocol::RawFrame;

use crate::bus::transport::Transport;
use crate::Error;

/// Sends a classic frame with a standard identifier.
///
/// # Errors
/// The frame cannot be built (a payload over 8 bytes), or the transport failed.
pub fn send_standard<T: Transport>(bus: &mut T, id: u16, payload: &[u8]) -> Result<(), Error> {
    let f = RawFrame::new_standard(id, payload, false, false).ok_or_else(|| Error::run("frame"))?;
    Ok(bus.send(&f)?)
}

/// Waits up to `window` for frames, each given to `on` with its time since the wait began and the
/// transport's time; returns what `on` first returns, or `None` when the window is over.
///
/// # Errors
/// A transport failure.
pub fn wait<T: Transport, R>(
    bus: &mut T,
    window: Duration,
    mut on: impl FnMut(Duration, Duration, RawFrame) -> Option<R>,
) -> Result<Option<R>, Error> {
    let t0 = bus.now();
    loop {
        let left = (t0 + window).saturating_sub(bus.now());
        if left.is_zero() {
            return Ok(None);
        }
        if let Some(f) = bus.recv(left)? {
            let now = bus.now();
            if let Some(r) = on(now.saturating_sub(t0), now, f) {
                return Ok(Some(r));
            }
        }
    }
}

/// The frames `keep` is true of within `window`, each with its time since the window began.
///
/// # Errors
/// A transport failure.
pub fn collect<T: Transport>(
    bus: &mut T,
    window: Duration,
    keep: impl Fn(&RawFrame) -> bool,
) -> Result<Vec<(Duration, RawFrame)>, Error> {
    let mut got = Vec::new();
    wait(bus, window, |at, _, f| {
        if keep(&f) {
            got.push((at, f));
        }
        None::<()>
    })?;
    Ok(got)
}
