//! The bus layout: how many joints, classic or FD, and each joint's torque scale.
//!
//! Everything that depends on the number of joints (which cycle frames exist, how long they are,
//! where each joint's torque sits) is answered here, so the codecs, the timing model and the DBC
//! generator agree by construction.

#[cfg(test)]
use crate::bits::BitField;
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

/// Bits after CRC and counter in a classic cycle frame.
const CLASSIC_FIELD_BITS: usize = 48;

/// Width of a damping code, bits: 8 on CAN FD, 4 on classic CAN (§3.4).
pub const fn damping_code_bits(fd: bool) -> usize {
    if fd {
        8
    } else {
        4
    }
}

/// The most joints a layout with drive-local damping holds: 20 on CAN FD (`2 + 3N ≤ 64` bytes),
/// 26 on classic CAN (11 cycle frames).
pub const fn max_damped_joints(fd: bool) -> usize {
    if fd {
        20
    } else {
        26
    }
}

/// The damping LSB exponent of every joint by default: `2^-1` N·m·s/rad on FD (0..127.5), `2^3` on
/// classic (0..120).
pub const DEFAULT_DAMPING_LSB_EXP: i8 = -1;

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
    /// `Some(e_d)` per joint when the cycle frames carry damping codes (§3.4).
    damping_lsb_exp: Option<[i8; MAX_NODES]>,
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
        Ok(Self { joints: n as u8, kind, torque_lsb_exp: exps, damping_lsb_exp: None })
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
        Self { joints: 7, kind, torque_lsb_exp: exps, damping_lsb_exp: None }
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

    /// This layout with drive-local damping: every joint's damping code in the cycle frames, LSB
    /// `2^e_d` N·m·s/rad on FD and `2^(e_d+4)` on classic, `e_d` in −8..=4 per joint (§3.4).
    ///
    /// # Errors
    /// [`Error::BadLayout`] for another number of exponents, one out of range, or more joints than
    /// [`max_damped_joints`].
    pub fn with_local_damping(mut self, damping_lsb_exp: &[i8]) -> Result<Self, Error> {
        let n = self.joints();
        if damping_lsb_exp.len() != n
            || n > max_damped_joints(self.is_fd())
            || damping_lsb_exp.iter().any(|e| !(-8..=4).contains(e))
        {
            return Err(Error::BadLayout);
        }
        let mut exps = [0i8; MAX_NODES];
        for (d, s) in exps.iter_mut().zip(damping_lsb_exp) {
            *d = *s;
        }
        self.damping_lsb_exp = Some(exps);
        Ok(self)
    }

    /// `true` when the cycle frames carry damping codes.
    pub const fn local_damping(&self) -> bool {
        self.damping_lsb_exp.is_some()
    }

    /// The damping LSB exponents `e_d`, J1 first (empty without local damping).
    pub fn damping_lsb_exps(&self) -> &[i8] {
        match &self.damping_lsb_exp {
            Some(e) => e.get(..self.joints()).unwrap_or(&[]),
            None => &[],
        }
    }

    /// Frames that carry torques (classic: `ceil(joints / 3)`).
    const fn torque_frames(&self) -> usize {
        match self.kind {
            BusKind::Fd { .. } => 1,
            BusKind::Classic => (self.joints as usize).div_ceil(CLASSIC_TORQUES_PER_FRAME),
        }
    }

    /// Damping codes that fit behind the torques of the last torque frame (classic).
    const fn codes_in_last_torque_frame(&self) -> usize {
        let torques = self.joints as usize - (self.torque_frames() - 1) * CLASSIC_TORQUES_PER_FRAME;
        (CLASSIC_FIELD_BITS - 16 * torques) / damping_code_bits(false)
    }

    /// Number of cycle frames per cycle: 1 on FD; on classic `ceil(joints / 3)` frames of torques,
    /// then with local damping as many frames as the codes that do not fit behind the last torque
    /// need (12 codes a frame).
    pub const fn cycle_frames(&self) -> usize {
        match self.kind {
            BusKind::Fd { .. } => 1,
            BusKind::Classic => {
                let t = self.torque_frames();
                if self.damping_lsb_exp.is_none() {
                    return t;
                }
                let rest = (self.joints as usize).saturating_sub(self.codes_in_last_torque_frame());
                t + rest.div_ceil(CLASSIC_FIELD_BITS / 4)
            }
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
        self.frame_joints(k).len()
    }

    /// The joints (0-based indices) whose torques cycle frame `k` carries, slot 0 first (empty for
    /// a frame the layout does not have, or one of damping codes only).
    pub fn frame_joints(&self, k: usize) -> core::ops::Range<usize> {
        let n = self.joints();
        match self.kind {
            BusKind::Fd { .. } if k == 0 => 0..n,
            BusKind::Classic if k < self.torque_frames() => {
                let first = k * CLASSIC_TORQUES_PER_FRAME;
                first..(first + CLASSIC_TORQUES_PER_FRAME).min(n)
            }
            _ => 0..0,
        }
    }

    /// The joints whose damping codes cycle frame `k` carries, after its torques (empty without
    /// local damping).
    #[inline(never)]
    pub fn frame_damping_joints(&self, k: usize) -> core::ops::Range<usize> {
        let n = self.joints();
        if self.damping_lsb_exp.is_none() || k >= self.cycle_frames() {
            return 0..0;
        }
        match self.kind {
            BusKind::Fd { .. } => 0..n,
            BusKind::Classic => {
                let t = self.torque_frames();
                let last = self.codes_in_last_torque_frame().min(n);
                if k + 1 < t {
                    0..0
                } else if k + 1 == t {
                    0..last
                } else {
                    let per = CLASSIC_FIELD_BITS / damping_code_bits(false);
                    let first = last + (k - t) * per;
                    first.min(n)..(first + per).min(n)
                }
            }
        }
    }

    /// Width of the damping codes in this layout's cycle frames, bits (0 without local damping).
    pub const fn damping_bits(&self) -> usize {
        if self.damping_lsb_exp.is_some() {
            damping_code_bits(self.is_fd())
        } else {
            0
        }
    }

    /// Payload length of cycle frame `k` in bytes: `2 + 2·m` for `m` torques, plus its damping
    /// codes rounded up to whole bytes, rounded up to an FD length on FD.
    pub fn cycle_frame_len(&self, k: usize) -> usize {
        let bits = 16 * self.torques_in_frame(k) + self.damping_bits() * self.frame_damping_joints(k).len();
        let n = cycle::HEADER_LEN + bits.div_ceil(8);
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

    /// `(frame index, slot among the frame's damping codes)` of `node`'s damping code (`None`
    /// without local damping).
    #[inline(never)]
    pub fn damping_slot(&self, node: NodeId) -> Option<(usize, usize)> {
        let j = node.index();
        (0..self.cycle_frames()).find_map(|k| {
            let r = self.frame_damping_joints(k);
            r.contains(&j).then(|| (k, j - r.start))
        })
    }

    /// Encoding of `node`'s torque command inside its cycle frame.
    pub fn command_torque(&self, node: NodeId) -> Fixed {
        let (_, slot) = self.cycle_slot(node);
        Fixed::new(cycle::torque_field(slot), self.torque_lsb_exp(node))
    }

    /// Encoding of `node`'s damping code inside its cycle frame (`None` without local damping):
    /// unsigned, LSB `2^e_d` N·m·s/rad (FD) or `2^(e_d+4)` (classic), quantised downward by the
    /// master ([`Fixed::encode_down`]).
    #[inline(never)]
    pub fn command_damping(&self, node: NodeId) -> Option<Fixed> {
        let exps = self.damping_lsb_exp.as_ref()?;
        let e = *exps.get(node.index())?;
        let (k, slot) = self.damping_slot(node)?;
        let width = self.damping_bits();
        let field = cycle::damping_field(self.torques_in_frame(k), slot, width);
        let shift = if self.is_fd() { 0 } else { 4 };
        Some(Fixed::new(field, e + shift))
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
            [0..3, 3..6, 6..7, 0..0]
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

    #[test]
    fn damping_codes_follow_the_torques() {
        let exps = [DEFAULT_DAMPING_LSB_EXP; 7];
        // Classic, 7 joints: the seven 4-bit codes fit behind J7's torque in frame 2 (8 bytes).
        let c = Layout::r2(BusKind::Classic).with_local_damping(&exps).unwrap();
        assert_eq!(c.cycle_frames(), 3);
        assert_eq!([c.cycle_frame_len(0), c.cycle_frame_len(1), c.cycle_frame_len(2)], [8, 8, 8]);
        assert_eq!(
            [c.frame_damping_joints(0), c.frame_damping_joints(1), c.frame_damping_joints(2)],
            [0..0, 0..0, 0..7]
        );
        let j1 = NodeId::new(1).unwrap();
        assert_eq!(c.damping_slot(j1), Some((2, 0)));
        let f = c.command_damping(j1).unwrap();
        assert_eq!((f.field, f.lsb_exp), (BitField::unsigned(32, 4), 3));
        // FD, 7 joints: 2 + 14 + 7 = 23 bytes → 24.
        let fd = Layout::r2(BusKind::Fd { brs: true }).with_local_damping(&exps).unwrap();
        assert_eq!((fd.cycle_frames(), fd.cycle_frame_len(0)), (1, 24));
        let j7 = NodeId::new(7).unwrap();
        assert_eq!(fd.command_damping(j7).map(|f| (f.field, f.lsb_exp)), Some((BitField::unsigned(128 + 48, 8), -1)));
        // Classic, 6 joints: two full frames, the codes in a third of their own.
        let six = Layout::uniform(BusKind::Classic, 6, -8).unwrap().with_local_damping(&[0; 6]).unwrap();
        assert_eq!((six.cycle_frames(), six.cycle_frame_len(2), six.frame_joints(2)), (3, 5, 0..0));
        // The largest layouts, and one joint too many.
        let c26 = Layout::uniform(BusKind::Classic, 26, -8).unwrap().with_local_damping(&[0; 26]).unwrap();
        assert_eq!(c26.cycle_frames(), 11);
        assert!((0..26).all(|j| c26.damping_slot(NodeId::from_index(j).unwrap()).is_some()));
        assert!(Layout::uniform(BusKind::Classic, 27, -8).unwrap().with_local_damping(&[0; 27]).is_err());
        let f20 = Layout::uniform(BusKind::Fd { brs: true }, 20, -8).unwrap().with_local_damping(&[0; 20]).unwrap();
        assert_eq!(f20.cycle_frame_len(0), 64);
        assert!(Layout::uniform(BusKind::Fd { brs: true }, 21, -8).unwrap().with_local_damping(&[0; 21]).is_err());
        assert!(Layout::r2(BusKind::Classic).with_local_damping(&[5; 7]).is_err());
    }
}
