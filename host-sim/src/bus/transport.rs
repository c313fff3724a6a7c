//! Transports between the controller and the simulated drives when they are separate programs or
//! threads: one trait, [`Transport`], with a SocketCAN implementation ([`SocketCanBus`], classic
//! or FD, e.g. `vcan0`, `can0`) and an in-process one ([`pair`], two ends of a lossless channel,
//! for tests and for users without SocketCAN). The deterministic in-process *bus* with timing and
//! faults, which needs no second thread, is [`crate::bus::inproc`].

use std::sync::mpsc;
use std::time::{Duration, Instant};

use armbus_protocol::RawFrame;

/// What can go wrong on a transport.
#[derive(Debug)]
pub enum TransportError {
    /// The operating system refused (the interface does not exist, is down, has no CAN...).
    Io(std::io::Error),
    /// The transmit queue stayed full (`ENOBUFS`) for longer than the retry budget.
    TxQueueFull {
        /// How long it was retried.
        waited: Duration,
    },
    /// The controller reported bus-off in an error frame.
    BusOff,
    /// The other end is gone (in-process transport).
    Closed,
    /// A frame that the interface cannot carry (an FD frame on a classic socket, a payload too
    /// long).
    Unsupported(&'static str),
}

impl std::fmt::Display for TransportError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "{e}"),
            Self::TxQueueFull { waited } => write!(f, "transmit queue full (ENOBUFS) for {waited:?}"),
            Self::BusOff => write!(f, "bus-off reported by the CAN controller"),
            Self::Closed => write!(f, "the other end closed"),
            Self::Unsupported(why) => write!(f, "unsupported frame: {why}"),
        }
    }
}

impl std::error::Error for TransportError {}

impl From<std::io::Error> for TransportError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// Counters every transport keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct TransportStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames received.
    pub received: u64,
    /// Transmissions retried because the queue was full (`ENOBUFS`).
    pub enobufs_retries: u64,
    /// Error frames received (SocketCAN).
    pub error_frames: u64,
    /// The error class bits of the last error frame (`linux/can/error.h`).
    pub last_error_class: u32,
}

/// A CAN transport: send a frame, wait for one.
pub trait Transport {
    /// Sends a frame (retrying a full transmit queue within a bounded time).
    ///
    /// # Errors
    /// See [`TransportError`].
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError>;

    /// The next frame, or `None` if none arrives within `timeout`. Error frames are counted in
    /// [`Transport::stats`] and skipped; bus-off is an error.
    ///
    /// # Errors
    /// See [`TransportError`].
    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError>;

    /// The counters.
    fn stats(&self) -> TransportStats;

    /// The transport's clock: the time since the process started on a real transport (the
    /// default), the virtual time of a simulated one. Whoever measures timing through a
    /// transport (the conformance checker) reads it here, so that the same checks run on the
    /// wall clock and on a virtual one.
    fn now(&self) -> Duration {
        static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
        START.get_or_init(Instant::now).elapsed()
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        (**self).send(frame)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        (**self).recv(timeout)
    }

    fn stats(&self) -> TransportStats {
        (**self).stats()
    }

    fn now(&self) -> Duration {
        (**self).now()
    }
}

/// One end of an in-process transport (see [`pair`]).
#[derive(Debug)]
pub struct ChannelEnd {
    tx: mpsc::Sender<RawFrame>,
    rx: mpsc::Receiver<RawFrame>,
    stats: TransportStats,
}

/// Two connected ends: what one sends, the other receives, in order, losslessly.
pub fn pair() -> (ChannelEnd, ChannelEnd) {
    let (a_tx, b_rx) = mpsc::channel();
    let (b_tx, a_rx) = mpsc::channel();
    (
        ChannelEnd { tx: a_tx, rx: a_rx, stats: TransportStats::default() },
        ChannelEnd { tx: b_tx, rx: b_rx, stats: TransportStats::default() },
    )
}

impl Transport for ChannelEnd {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        self.tx.send(*frame).map_err(|_| TransportError::Closed)?;
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        match self.rx.recv_timeout(timeout) {
            Ok(f) => {
                self.stats.received += 1;
                Ok(Some(f))
            }
            Err(mpsc::RecvTimeoutError::Timeout) => Ok(None),
            Err(mpsc::RecvTimeoutError::Disconnected) => Err(TransportError::Closed),
        }
    }

    fn stats(&self) -> TransportStats {
        self.stats
    }
}

/// How long a send retries a full transmit queue before giving up.
pub const ENOBUFS_BUDGET: Duration = Duration::from_millis(20);

const ENOBUFS: i32 = 105;
const CAN_ERR_BUSOFF: u32 = 0x0000_0040;

enum Socket {
    Classic(socketcan::CanSocket),
    Fd(socketcan::CanFdSocket),
}

/// A SocketCAN interface (`vcan0`, `can0`, ...), classic or FD.
///
/// Error frames are enabled and counted; bus-off is reported as [`TransportError::BusOff`].
/// `ENOBUFS` (the kernel's transmit queue full, which the `socketcan` crate returns as an error
/// and does not retry) is retried with a growing pause for up to [`ENOBUFS_BUDGET`].
pub struct SocketCanBus {
    socket: Socket,
    stats: TransportStats,
    iface: String,
}

impl std::fmt::Debug for SocketCanBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SocketCanBus").field("iface", &self.iface).field("stats", &self.stats).finish()
    }
}

impl SocketCanBus {
    /// Opens `iface`; `fd` opens a CAN FD socket (the interface needs MTU 72).
    ///
    /// # Errors
    /// When the interface cannot be opened (no such interface, no CAN in the kernel, no FD).
    pub fn open(iface: &str, fd: bool) -> Result<Self, TransportError> {
        use socketcan::{Socket as _, SocketOptions as _};
        let socket = if fd {
            let s = socketcan::CanFdSocket::open(iface)?;
            s.set_error_filter_accept_all()?;
            s.set_nonblocking(true)?;
            Socket::Fd(s)
        } else {
            let s = socketcan::CanSocket::open(iface)?;
            s.set_error_filter_accept_all()?;
            s.set_nonblocking(true)?;
            Socket::Classic(s)
        };
        Ok(Self { socket, stats: TransportStats::default(), iface: iface.to_string() })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The next frame: a non-blocking read first (one system call when frames are queued, which
    /// matters under emulation), else waits up to `timeout` with `ppoll` (nanosecond timeout:
    /// `SO_RCVTIMEO` and `poll` round to jiffies or milliseconds, too coarse for a 1 kHz cycle)
    /// and reads.
    fn read_once(&mut self, timeout: Duration) -> std::io::Result<Option<Result<RawFrame, u32>>> {
        use nix::poll::{ppoll, PollFd, PollFlags};
        use std::os::fd::AsFd as _;
        match self.read_now() {
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            other => return other,
        }
        let fd = match &self.socket {
            Socket::Classic(s) => s.as_fd(),
            Socket::Fd(s) => s.as_fd(),
        };
        let mut fds = [PollFd::new(fd, PollFlags::POLLIN)];
        let ready = ppoll(&mut fds, Some(nix::sys::time::TimeSpec::from_duration(timeout)), None)
            .map_err(std::io::Error::from)?;
        if ready == 0 {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        self.read_now()
    }

    /// One non-blocking read.
    fn read_now(&mut self) -> std::io::Result<Option<Result<RawFrame, u32>>> {
        use socketcan::{EmbeddedFrame as _, Socket as _};
        Ok(match &self.socket {
            Socket::Classic(s) => match s.read_frame()? {
                socketcan::CanFrame::Error(e) => Some(Err(e.error_bits())),
                other => raw_from(other.id(), other.data(), false, false).map(Ok),
            },
            Socket::Fd(s) => match s.read_frame()? {
                socketcan::CanAnyFrame::Error(e) => Some(Err(e.error_bits())),
                socketcan::CanAnyFrame::Fd(f) => raw_from(f.id(), f.data(), true, f.is_brs()).map(Ok),
                socketcan::CanAnyFrame::Normal(f) => raw_from(f.id(), f.data(), false, false).map(Ok),
                socketcan::CanAnyFrame::Remote(_) => None,
            },
        })
    }

    fn write_once(&self, frame: &RawFrame) -> Result<(), TransportError> {
        use socketcan::{EmbeddedFrame as _, Socket as _};
        let id = embedded_id(frame);
        match &self.socket {
            Socket::Fd(s) => {
                if frame.fd() {
                    let flags = if frame.brs() { socketcan::id::FdFlags::BRS } else { socketcan::id::FdFlags::empty() };
                    let f = socketcan::CanFdFrame::with_flags(id, frame.payload(), flags)
                        .ok_or(TransportError::Unsupported("FD payload length"))?;
                    s.write_frame(&f)?;
                } else {
                    let f = socketcan::CanFrame::new(id, frame.payload())
                        .ok_or(TransportError::Unsupported("classic payload over 8 bytes"))?;
                    s.write_frame(&f)?;
                }
            }
            Socket::Classic(s) => {
                if frame.fd() {
                    return Err(TransportError::Unsupported("an FD frame on a classic socket (use --fd)"));
                }
                let f = socketcan::CanFrame::new(id, frame.payload())
                    .ok_or(TransportError::Unsupported("classic payload over 8 bytes"))?;
                s.write_frame(&f)?;
            }
        }
        Ok(())
    }
}

fn embedded_id(frame: &RawFrame) -> socketcan::Id {
    use socketcan::{ExtendedId, Id, StandardId};
    if frame.is_extended() {
        ExtendedId::new(frame.raw_id()).map(Id::Extended).unwrap_or(Id::Standard(StandardId::ZERO))
    } else {
        StandardId::new(frame.raw_id() as u16).map(Id::Standard).unwrap_or(Id::Standard(StandardId::ZERO))
    }
}

fn raw_from(id: socketcan::Id, data: &[u8], fd: bool, brs: bool) -> Option<RawFrame> {
    use armbus_protocol::FdFrame as _;
    RawFrame::new_frame(id, data, fd, brs)
}

impl Transport for SocketCanBus {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        let start = Instant::now();
        let mut pause = Duration::from_micros(20);
        loop {
            match self.write_once(frame) {
                Ok(()) => {
                    self.stats.sent += 1;
                    return Ok(());
                }
                // ENOBUFS: the interface queue is full; EAGAIN: the socket's send buffer is.
                Err(TransportError::Io(e))
                    if e.raw_os_error() == Some(ENOBUFS) || e.kind() == std::io::ErrorKind::WouldBlock =>
                {
                    self.stats.enobufs_retries += 1;
                    if start.elapsed() > ENOBUFS_BUDGET {
                        return Err(TransportError::TxQueueFull { waited: start.elapsed() });
                    }
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_millis(1));
                }
                Err(e) => return Err(e),
            }
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.read_once(left) {
                Ok(Some(Ok(f))) => {
                    self.stats.received += 1;
                    return Ok(Some(f));
                }
                Ok(None) => {}
                Ok(Some(Err(class))) => {
                    self.stats.error_frames += 1;
                    self.stats.last_error_class = class;
                    if class & CAN_ERR_BUSOFF != 0 {
                        return Err(TransportError::BusOff);
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::WouldBlock => {
                    return Ok(None)
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }

    fn stats(&self) -> TransportStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_is_ordered_and_reports_closure() {
        let (mut a, mut b) = pair();
        for id in [0x80u16, 0x101, 0x102] {
            a.send(&RawFrame::new_standard(id, &[1, 2], false, false).unwrap()).unwrap();
        }
        let ids: Vec<u32> = (0..3).map(|_| b.recv(Duration::from_millis(10)).unwrap().unwrap().raw_id()).collect();
        assert_eq!(ids, [0x80, 0x101, 0x102]);
        assert!(b.recv(Duration::from_millis(1)).unwrap().is_none());
        assert_eq!((a.stats().sent, b.stats().received), (3, 3));
        drop(a);
        assert!(matches!(b.recv(Duration::from_millis(1)), Err(TransportError::Closed)));
    }

    #[test]
    fn opening_a_missing_interface_is_a_clear_error() {
        // No interface of this name exists anywhere (and this kernel may have no CAN at all).
        let e = SocketCanBus::open("nocan-armbus9", false).unwrap_err();
        assert!(matches!(e, TransportError::Io(_)), "{e}");
    }
}
