//! Whole frames: the [`Message`] enum over every frame of the protocol, parsed from and emitted to
//! identifier + payload, and conversion to and from any [`embedded_can::Frame`] (classic) or
//! [`FdFrame`] (CAN FD) implementor.

use embedded_can::{Id, StandardId};

use crate::id::{FrameId, NodeId, Target};
use crate::layout::{fd_dlc, Layout};
use crate::node::NodeCommand;
use crate::wire::acyclic::{
    parse_command, EmergencyStopFrame, EmergencyStopRepr, FaultFrame, FaultRepr, HeartbeatFrame, HeartbeatRepr,
    NodeCommandFrame,
};
use crate::wire::cycle::{CycleFrame, CycleRepr};
use crate::wire::param::{ParamRequestFrame, ParamRequestRepr, ParamResponseFrame, ParamResponseRepr};
use crate::wire::state::{StateFrame, StateRepr};
use crate::Error;

/// Longest payload (CAN FD).
pub const MAX_PAYLOAD: usize = 64;

/// A CAN FD frame, for the platforms' FD controllers (embedded-can has no FD trait).
pub trait FdFrame: Sized {
    /// A data frame; `fd` selects the FD format (payload up to 64 bytes of a valid FD length),
    /// otherwise classic (up to 8 bytes). `None` if the payload does not fit.
    fn new_frame(id: Id, data: &[u8], fd: bool, brs: bool) -> Option<Self>;
    /// The identifier.
    fn id(&self) -> Id;
    /// The payload.
    fn data(&self) -> &[u8];
    /// `true` for an FD-format frame.
    fn is_fd(&self) -> bool;
    /// `true` if the bit-rate switch is set.
    fn is_brs(&self) -> bool;
    /// `true` for a classic remote frame.
    fn is_remote(&self) -> bool {
        false
    }
}

/// An owned frame of either format; implements both [`embedded_can::Frame`] and [`FdFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RawFrame {
    id: u32,
    extended: bool,
    remote: bool,
    fd: bool,
    brs: bool,
    len: u8,
    data: [u8; MAX_PAYLOAD],
}

impl RawFrame {
    /// A classic or FD data frame with an 11-bit identifier.
    pub fn new_standard(id: u16, data: &[u8], fd: bool, brs: bool) -> Option<Self> {
        let sid = StandardId::new(id)?;
        <Self as FdFrame>::new_frame(Id::Standard(sid), data, fd, brs)
    }

    /// The raw identifier (11 or 29 bits).
    pub const fn raw_id(&self) -> u32 {
        self.id
    }

    /// `true` for a 29-bit identifier.
    pub const fn is_extended(&self) -> bool {
        self.extended
    }

    /// The payload.
    pub fn payload(&self) -> &[u8] {
        self.data.get(..usize::from(self.len)).unwrap_or(&[])
    }

    /// `true` for FD format.
    pub const fn fd(&self) -> bool {
        self.fd
    }

    /// `true` if the bit-rate switch is set.
    pub const fn brs(&self) -> bool {
        self.brs
    }

    fn id_of(id: Id) -> (u32, bool) {
        match id {
            Id::Standard(s) => (u32::from(s.as_raw()), false),
            Id::Extended(e) => (e.as_raw(), true),
        }
    }

    fn make_id(&self) -> Id {
        if self.extended {
            embedded_can::ExtendedId::new(self.id).map(Id::Extended)
        } else {
            StandardId::new(self.id as u16).map(Id::Standard)
        }
        .unwrap_or(Id::Standard(StandardId::ZERO))
    }
}

impl FdFrame for RawFrame {
    fn new_frame(id: Id, data: &[u8], fd: bool, brs: bool) -> Option<Self> {
        let ok = if fd { fd_dlc(data.len()).is_some() } else { data.len() <= 8 };
        if !ok {
            return None;
        }
        let (raw, extended) = Self::id_of(id);
        let mut d = [0u8; MAX_PAYLOAD];
        d.get_mut(..data.len())?.copy_from_slice(data);
        Some(Self { id: raw, extended, remote: false, fd, brs: fd && brs, len: data.len() as u8, data: d })
    }
    fn id(&self) -> Id {
        self.make_id()
    }
    fn data(&self) -> &[u8] {
        self.payload()
    }
    fn is_fd(&self) -> bool {
        self.fd
    }
    fn is_brs(&self) -> bool {
        self.brs
    }
    fn is_remote(&self) -> bool {
        self.remote
    }
}

impl embedded_can::Frame for RawFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        <Self as FdFrame>::new_frame(id.into(), data, false, false)
    }
    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        if dlc > 8 {
            return None;
        }
        let (raw, extended) = Self::id_of(id.into());
        Some(Self { id: raw, extended, remote: true, fd: false, brs: false, len: dlc as u8, data: [0; MAX_PAYLOAD] })
    }
    fn is_extended(&self) -> bool {
        self.extended
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> Id {
        self.make_id()
    }
    fn dlc(&self) -> usize {
        usize::from(self.len)
    }
    fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            self.payload()
        }
    }
}

/// Any frame of the protocol, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// Emergency-stop broadcast.
    EmergencyStop(EmergencyStopRepr),
    /// Cycle frame `index` (always 0 on FD) with its torques.
    Cycle {
        /// Frame index in the cycle.
        index: u8,
        /// Counter and raw torques.
        repr: CycleRepr,
    },
    /// State reply of a drive.
    State(NodeId, StateRepr),
    /// Fault frame of a drive.
    Fault(NodeId, FaultRepr),
    /// Node command.
    NodeCommand(Target, NodeCommand),
    /// Parameter request to a drive.
    ParamRequest(NodeId, ParamRequestRepr),
    /// Parameter response of a drive.
    ParamResponse(NodeId, ParamResponseRepr),
    /// Heartbeat of a drive.
    Heartbeat(NodeId, HeartbeatRepr),
}

impl Message {
    /// The frame's identifier under `layout`.
    pub fn frame_id(&self, layout: &Layout) -> FrameId {
        match *self {
            Message::EmergencyStop(_) => FrameId::EmergencyStop,
            Message::Cycle { index, .. } => {
                if layout.is_fd() {
                    FrameId::CycleFd
                } else {
                    FrameId::CycleClassic { index }
                }
            }
            Message::State(n, _) => FrameId::State(n),
            Message::Fault(n, _) => FrameId::Fault(n),
            Message::NodeCommand(t, _) => FrameId::NodeCommand(t),
            Message::ParamRequest(n, _) => FrameId::ParamRequest(n),
            Message::ParamResponse(n, _) => FrameId::ParamResponse(n),
            Message::Heartbeat(n, _) => FrameId::Heartbeat(n),
        }
    }

    /// Decodes identifier `id` and payload `data` of a frame received in format `fd`, for the bus
    /// `layout`. Checks identifier, format, length, CRC and every field; counters are checked by the
    /// receiver's [`crate::e2e::SequenceChecker`], which keeps the history.
    ///
    /// # Errors
    /// Every [`Error`] a frame can have; never panics, whatever the bytes.
    pub fn parse(layout: &Layout, id: u16, data: &[u8], fd: bool) -> Result<Self, Error> {
        let fid = FrameId::from_raw(id)?;
        if fid.is_cyclic() && fd != layout.is_fd() {
            return Err(Error::WrongFormat { id, fd_required: layout.is_fd() });
        }
        // Acyclic frames are classic on either bus (§5): an FD one is malformed.
        if !fid.is_cyclic() && fd {
            return Err(Error::WrongFormat { id, fd_required: false });
        }
        let node_ok = |n: NodeId| if layout.has_node(n) { Ok(n) } else { Err(Error::UnknownId { id }) };
        // A frame of one node: the node on this bus, the view's length check, the Repr's fields.
        macro_rules! node_frame {
            ($n:expr, $message:ident, $frame:ident, $repr:ident) => {{
                let n = node_ok($n)?;
                Ok(Message::$message(n, $repr::parse(&$frame::new_checked(data, id)?, id)?))
            }};
        }
        match fid {
            FrameId::EmergencyStop => {
                let f = EmergencyStopFrame::new_checked(data, id)?;
                Ok(Message::EmergencyStop(EmergencyStopRepr::parse(&f, id)?))
            }
            FrameId::CycleFd | FrameId::CycleClassic { .. } => {
                let index = match fid {
                    FrameId::CycleClassic { index } => index,
                    _ => 0,
                };
                if layout.cycle_frame_id(usize::from(index)) != Some(fid) {
                    return Err(Error::UnknownId { id });
                }
                let k = usize::from(index);
                let f = CycleFrame::new_checked(data, id, layout.cycle_frame_len(k))?;
                let dampings = layout.frame_damping_joints(k).len();
                let repr =
                    CycleRepr::parse_damped(&f, id, layout.torques_in_frame(k), dampings, layout.damping_bits())?;
                Ok(Message::Cycle { index, repr })
            }
            FrameId::State(n) => node_frame!(n, State, StateFrame, StateRepr),
            FrameId::Fault(n) => node_frame!(n, Fault, FaultFrame, FaultRepr),
            FrameId::NodeCommand(t) => {
                if let Target::Node(n) = t {
                    node_ok(n)?;
                }
                let f = NodeCommandFrame::new_checked(data, id)?;
                Ok(Message::NodeCommand(t, parse_command(&f, id)?))
            }
            FrameId::ParamRequest(n) => node_frame!(n, ParamRequest, ParamRequestFrame, ParamRequestRepr),
            FrameId::ParamResponse(n) => node_frame!(n, ParamResponse, ParamResponseFrame, ParamResponseRepr),
            FrameId::Heartbeat(n) => node_frame!(n, Heartbeat, HeartbeatFrame, HeartbeatRepr),
        }
    }

    /// Encodes into `buf`; returns the payload length. Cyclic frames get their CRC.
    ///
    /// # Errors
    /// [`Error::BufferTooSmall`], [`Error::OutOfRange`] for raw values that do not fit their fields,
    /// [`Error::BadLayout`] for a cycle frame or node the layout does not have.
    pub fn emit(&self, layout: &Layout, buf: &mut [u8]) -> Result<usize, Error> {
        let id = self.frame_id(layout).raw();
        let len = self.payload_len(layout)?;
        let out = buf.get_mut(..len).ok_or(Error::BufferTooSmall)?;
        out.fill(0);
        match self {
            Message::EmergencyStop(r) => r.emit(&mut EmergencyStopFrame::new_unchecked(out)),
            Message::Cycle { repr, .. } => repr.emit(&mut CycleFrame::new_unchecked(out), id)?,
            Message::State(_, r) => r.emit(&mut StateFrame::new_unchecked(out), id)?,
            Message::Fault(_, r) => r.emit(&mut FaultFrame::new_unchecked(out)),
            Message::NodeCommand(_, c) => {
                NodeCommandFrame::new_unchecked(out).set_command(*c as i64);
            }
            Message::ParamRequest(_, r) => r.emit(&mut ParamRequestFrame::new_unchecked(out)),
            Message::ParamResponse(_, r) => r.emit(&mut ParamResponseFrame::new_unchecked(out)),
            Message::Heartbeat(_, r) => r.emit(&mut HeartbeatFrame::new_unchecked(out)),
        }
        Ok(len)
    }

    fn payload_len(&self, layout: &Layout) -> Result<usize, Error> {
        let node_ok = |n: &NodeId| if layout.has_node(*n) { Ok(()) } else { Err(Error::BadLayout) };
        Ok(match self {
            Message::EmergencyStop(_) => EmergencyStopFrame::<&[u8]>::LEN,
            Message::Cycle { index, repr } => {
                let k = usize::from(*index);
                if k >= layout.cycle_frames()
                    || repr.torques().len() != layout.torques_in_frame(k)
                    || repr.dampings().len() != layout.frame_damping_joints(k).len()
                    || (!repr.dampings().is_empty() && repr.damping_width() != layout.damping_bits())
                {
                    return Err(Error::BadLayout);
                }
                layout.cycle_frame_len(k)
            }
            Message::State(n, _) => node_ok(n).map(|()| StateFrame::<&[u8]>::LEN)?,
            Message::Fault(n, _) => node_ok(n).map(|()| FaultFrame::<&[u8]>::LEN)?,
            Message::NodeCommand(t, _) => {
                if let Target::Node(n) = t {
                    node_ok(n)?;
                }
                NodeCommandFrame::<&[u8]>::LEN
            }
            Message::ParamRequest(n, _) => node_ok(n).map(|()| ParamRequestFrame::<&[u8]>::LEN)?,
            Message::ParamResponse(n, _) => node_ok(n).map(|()| ParamResponseFrame::<&[u8]>::LEN)?,
            Message::Heartbeat(n, _) => node_ok(n).map(|()| HeartbeatFrame::<&[u8]>::LEN)?,
        })
    }

    /// `true` if this message is sent as an FD frame on `layout` (the cyclic frames of an FD bus).
    pub fn is_fd_on(&self, layout: &Layout) -> bool {
        layout.is_fd() && self.frame_id(layout).is_cyclic()
    }

    /// Encodes into an owned frame in the format the layout prescribes.
    ///
    /// # Errors
    /// As [`Message::emit`].
    pub fn to_raw(&self, layout: &Layout) -> Result<RawFrame, Error> {
        let mut buf = [0u8; MAX_PAYLOAD];
        let len = self.emit(layout, &mut buf)?;
        let fd = self.is_fd_on(layout);
        RawFrame::new_standard(self.frame_id(layout).raw(), buf.get(..len).unwrap_or(&[]), fd, layout.brs())
            .ok_or(Error::BadLayout)
    }

    /// Decodes any classic [`embedded_can::Frame`].
    ///
    /// # Errors
    /// [`Error::ExtendedId`], [`Error::RemoteFrame`], or as [`Message::parse`].
    pub fn from_frame<F: embedded_can::Frame>(layout: &Layout, frame: &F) -> Result<Self, Error> {
        let id = standard_id(frame.id())?;
        if frame.is_remote_frame() {
            return Err(Error::RemoteFrame { id });
        }
        Self::parse(layout, id, frame.data(), false)
    }

    /// Encodes into any classic [`embedded_can::Frame`].
    ///
    /// # Errors
    /// [`Error::WrongFormat`] for a frame that must be FD on this layout, or as [`Message::emit`].
    pub fn to_frame<F: embedded_can::Frame>(&self, layout: &Layout) -> Result<F, Error> {
        let fid = self.frame_id(layout);
        if self.is_fd_on(layout) {
            return Err(Error::WrongFormat { id: fid.raw(), fd_required: true });
        }
        let mut buf = [0u8; MAX_PAYLOAD];
        let len = self.emit(layout, &mut buf)?;
        let sid = StandardId::new(fid.raw()).ok_or(Error::UnknownId { id: fid.raw() })?;
        F::new(sid, buf.get(..len).unwrap_or(&[])).ok_or(Error::BufferTooSmall)
    }

    /// Decodes any [`FdFrame`].
    ///
    /// # Errors
    /// As [`Message::from_frame`].
    pub fn from_fd_frame<F: FdFrame>(layout: &Layout, frame: &F) -> Result<Self, Error> {
        let id = standard_id(frame.id())?;
        if frame.is_remote() {
            return Err(Error::RemoteFrame { id });
        }
        Self::parse(layout, id, frame.data(), frame.is_fd())
    }

    /// Encodes into any [`FdFrame`], FD format for the cyclic frames of an FD layout.
    ///
    /// # Errors
    /// As [`Message::emit`].
    pub fn to_fd_frame<F: FdFrame>(&self, layout: &Layout) -> Result<F, Error> {
        let fid = self.frame_id(layout);
        let mut buf = [0u8; MAX_PAYLOAD];
        let len = self.emit(layout, &mut buf)?;
        let sid = StandardId::new(fid.raw()).ok_or(Error::UnknownId { id: fid.raw() })?;
        F::new_frame(Id::Standard(sid), buf.get(..len).unwrap_or(&[]), self.is_fd_on(layout), layout.brs())
            .ok_or(Error::BufferTooSmall)
    }
}

fn standard_id(id: Id) -> Result<u16, Error> {
    match id {
        Id::Standard(s) => Ok(s.as_raw()),
        Id::Extended(e) => Err(Error::ExtendedId { id: e.as_raw() }),
    }
}
