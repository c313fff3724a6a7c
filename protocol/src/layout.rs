//! The bus layout: how many joints, classic or FD, and each joint's torque scale.
//!
//! Everything that depends on the number of joints (which cycle frames exist, how long they are,
//! where each joint's torque sits) is answered here, so the codecs, the timing model and the DBC
//! generator agree by construction.

use crate::fixed::Fixed;
use crate::id::{FrameId, NodeId, MAX_NODES};
use crate::wire::{cycle, state};
use crate::Error;

/// Which CAN the cyclic frames use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BusKind {
    /// Classic CAN (ISO 11898-1 CBFF): at most 8 bytes a frame.
    Classic,
    /// CAN FD (FBFF): one cycle frame for all joints; `brs` switches to the data bit rate.
    Fd {
        /// Bit-rate switch on the cyclic frames.
        brs: bool,
    },
}

impl BusKind {
    /// The value of parameter `bus_mode`.
    pub const fn param_value(self) -> u32 {
        match self {
            BusKind::Classic => 0,
            BusKind::Fd { brs: false } => 1,
            BusKind::Fd { brs: true } => 2,
        }
    }

    /// From parameter `bus_mode`.
    pub const fn from_param(v: u32) -> Option<Self> {
        match v {
            0 => Some(BusKind::Classic),
            1 => Some(BusKind::Fd { brs: false }),
            2 => Some(BusKind::Fd { brs: true }),
            _ => None,
        }
    }
}

/// Torque LSB exponents of the default 7-joint arm, J1..J7: `2^-8` N·m (±128 N·m) at the shoulder
/// down to `2^-12` N·m (±8 N·m) at the wrist.
pub const R2_TORQUE_LSB_EXP: [i8; 7] = [-8, -8, -9, -9, -10, -12, -12];

/// Torques per classic cycle frame (3 × 16 bits after CRC and counter).
pub const CLASSIC_TORQUES_PER_FRAME: usize = 3;

/// Smallest CAN FD payload length (0..=8, 12, 16, 20, 24, 32, 48, 64) that holds `n` bytes; `None`
/// above 64.
pub const fn fd_len(n: usize) -> Option<usize> {
    match n {
        0..=8 => Some(n),
        9..=12 => Some(12),
        13..=16 => Some(16),
        17..=20 => Some(20),
        21..=24 => Some(24),
        25..=32 => Some(32),
        33..=48 => Some(48),
        49..=64 => Some(64),
        _ => None,
    }
}

/// The DLC code of an FD payload length (`None` if the length is not one FD can carry).
pub const fn fd_dlc(len: usize) -> Option<u8> {
    match len {
        0..=8 => Some(len as u8),
        12 => Some(9),
        16 => Some(10),
        20 => Some(11),
        24 => Some(12),
        32 => Some(13),
        48 => Some(14),
        64 => Some(15),
        _ => None,
    }
}

/// A bus layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Layout {
    joints: u8,
    kind: BusKind,
    torque_lsb_exp: [i8; MAX_NODES],
}

impl Layout {
    /// A layout for `torque_lsb_exp.len()` joints (1..=31), each exponent in −16..=0.
    ///
    /// # Errors
    /// [`Error::BadLayout`] otherwise.
    pub fn new(kind: BusKind, torque_lsb_exp: &[i8]) -> Result<Self, Error> {
        let n = torque_lsb_exp.len();
        if n == 0 || n > MAX_NODES || torque_lsb_exp.iter().any(|e| !(-16..=0).contains(e)) {
            return Err(Error::BadLayout);
        }
        let mut exps = [0i8; MAX_NODES];
        for (d, s) in exps.iter_mut().zip(torque_lsb_exp) {
            *d = *s;
        }
        Ok(Self { joints: n as u8, kind, torque_lsb_exp: exps })
    }

    /// `joints` joints that all use torque LSB `2^exp`.
    ///
    /// # Errors
    /// [`Error::BadLayout`] for a joint count outside 1..=31 or an exponent outside −16..=0.
    pub fn uniform(kind: BusKind, joints: usize, exp: i8) -> Result<Self, Error> {
        let all = [exp; MAX_NODES];
        Self::new(kind, all.get(..joints).ok_or(Error::BadLayout)?)
    }

    /// The default 7-joint arm with [`R2_TORQUE_LSB_EXP`].
    pub fn r2(kind: BusKind) -> Self {
        let mut exps = [0i8; MAX_NODES];
        for (d, s) in exps.iter_mut().zip(R2_TORQUE_LSB_EXP) {
            *d = s;
        }
        Self { joints: 7, kind, torque_lsb_exp: exps }
    }

    /// Number of joints (= drives, node ids 1..=joints).
    pub const fn joints(&self) -> usize {
        self.joints as usize
    }

    /// Classic or FD.
    pub const fn kind(&self) -> BusKind {
        self.kind
    }

    /// `true` for CAN FD.
    pub const fn is_fd(&self) -> bool {
        matches!(self.kind, BusKind::Fd { .. })
    }

    /// `true` if the cyclic frames switch bit rate.
    pub const fn brs(&self) -> bool {
        matches!(self.kind, BusKind::Fd { brs: true })
    }

    /// Node ids on this bus, 1..=joints.
    pub fn nodes(&self) -> impl Iterator<Item = NodeId> {
        (0..self.joints()).filter_map(NodeId::from_index)
    }

    /// `true` if `node` is a drive of this layout.
    pub fn has_node(&self, node: NodeId) -> bool {
        node.index() < self.joints()
    }

    /// Torque LSB exponent of `node`'s joint.
    pub fn torque_lsb_exp(&self, node: NodeId) -> i8 {
        self.torque_lsb_exp.get(node.index()).copied().unwrap_or(0)
    }

    /// All torque LSB exponents, J1 first.
    pub fn torque_lsb_exps(&self) -> &[i8] {
        self.torque_lsb_exp.get(..self.joints()).unwrap_or(&[])
    }

    /// Number of cycle frames per cycle: 1 on FD, `ceil(joints / 3)` on classic.
    pub const fn cycle_frames(&self) -> usize {
        match self.kind {
            BusKind::Fd { .. } => 1,
            BusKind::Classic => (self.joints as usize).div_ceil(CLASSIC_TORQUES_PER_FRAME),
        }
    }

    /// Identifier of cycle frame `k` (`None` if the layout has no such frame).
    pub fn cycle_frame_id(&self, k: usize) -> Option<FrameId> {
        if k >= self.cycle_frames() {
            return None;
        }
        Some(match self.kind {
            BusKind::Fd { .. } => FrameId::CycleFd,
            BusKind::Classic => FrameId::CycleClassic { index: k as u8 },
        })
    }

    /// How many torques cycle frame `k` carries.
    pub fn torques_in_frame(&self, k: usize) -> usize {
        match self.kind {
            BusKind::Fd { .. } if k == 0 => self.joints(),
            BusKind::Classic if k < self.cycle_frames() => {
                (self.joints() - k * CLASSIC_TORQUES_PER_FRAME).min(CLASSIC_TORQUES_PER_FRAME)
            }
            _ => 0,
        }
    }

    /// The joints (0-based indices) whose torques cycle frame `k` carries, slot 0 first (empty for
    /// a frame the layout does not have).
    pub fn frame_joints(&self, k: usize) -> core::ops::Range<usize> {
        let first = match self.kind {
            BusKind::Fd { .. } => 0,
            BusKind::Classic => k * CLASSIC_TORQUES_PER_FRAME,
        };
        first..first + self.torques_in_frame(k)
    }

    /// Payload length of cycle frame `k` in bytes: `2 + 2·m` for `m` torques, rounded up to an FD
    /// length on FD.
    pub fn cycle_frame_len(&self, k: usize) -> usize {
        let n = cycle::HEADER_LEN + 2 * self.torques_in_frame(k);
        match self.kind {
            BusKind::Fd { .. } => fd_len(n).unwrap_or(64),
            BusKind::Classic => n,
        }
    }

    /// `(frame index, slot within the frame)` of `node`'s torque command.
    pub fn cycle_slot(&self, node: NodeId) -> (usize, usize) {
        match self.kind {
            BusKind::Fd { .. } => (0, node.index()),
            BusKind::Classic => (node.index() / CLASSIC_TORQUES_PER_FRAME, node.index() % CLASSIC_TORQUES_PER_FRAME),
        }
    }

    /// Encoding of `node`'s torque command inside its cycle frame.
    pub fn command_torque(&self, node: NodeId) -> Fixed {
        let (_, slot) = self.cycle_slot(node);
        Fixed::new(cycle::torque_field(slot), self.torque_lsb_exp(node))
    }

    /// Encoding of `node`'s measured torque in its state frame (LSB 16 × the command LSB).
    pub fn measured_torque(&self, node: NodeId) -> Fixed {
        Fixed::new(state::TORQUE, self.torque_lsb_exp(node) + state::TORQUE_LSB_SHIFT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_joints_cover_every_joint_once() {
        let c = Layout::r2(BusKind::Classic);
        assert_eq!(
            [c.frame_joints(0), c.frame_joints(1), c.frame_joints(2), c.frame_joints(3)],
            [0..3, 3..6, 6..7, 9..9]
        );
        let f = Layout::r2(BusKind::Fd { brs: true });
        assert_eq!((f.frame_joints(0), f.frame_joints(1)), (0..7, 0..0));
    }

    #[test]
    fn classic_frames() {
        let l = Layout::r2(BusKind::Classic);
        assert_eq!(l.cycle_frames(), 3);
        assert_eq!([l.cycle_frame_len(0), l.cycle_frame_len(1), l.cycle_frame_len(2)], [8, 8, 4]);
        assert_eq!(l.cycle_frame_len(3), 2);
        assert_eq!(l.cycle_slot(NodeId::new(7).unwrap()), (2, 0));
        let f = Layout::r2(BusKind::Fd { brs: true });
        assert_eq!((f.cycle_frames(), f.cycle_frame_len(0)), (1, 16));
        let big = Layout::uniform(BusKind::Fd { brs: true }, 31, -8).unwrap();
        assert_eq!(big.cycle_frame_len(0), 64);
        assert!(Layout::uniform(BusKind::Classic, 32, -8).is_err());
        assert!(Layout::uniform(BusKind::Classic, 0, -8).is_err());
        assert!(Layout::new(BusKind::Classic, &[1]).is_err());
    }
}
