//! What every profile's master holds below the profile seam, written once: the controller and its
//! workspace, the stage, each joint's last valid state and hold, the counters the runtime keeps
//! ([`Counts`]) and the transmit path (queued frames out to the controller, [`FrameQueue`]).
//! Nothing here knows a profile; a profile's code reaches all of it through [`Core`].

use armbus_protocol::fixed::Real;
use armbus_protocol::RawFrame;
use heapless::Deque;
use nalgebra::RealField;

use crate::bus::CanBus;
use crate::kinematics::Data;
use crate::law::{Controller, Measured, Reference, Terms};

use super::check::{check_before_enable, measured, EnableCheck, Refusal};
use super::hold::{HoldLimits, Latched};
use super::vocabulary::{Anomaly, HoldLoss, Stage, StopCategory, StopPolicy};

/// What one flush of the frame queue counted ([`Outbox::flush`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TxCount {
    /// Frames the controller displaced to send ours (queued again).
    pub displaced: u32,
    /// Frames lost because the queue was full.
    pub dropped: u32,
    /// Frames the controller refused.
    pub errors: u32,
}

/// Moves `outbox` to the bus controller in order, honouring a displaced frame and stopping when
/// the controller is full (what is left stays queued): the transmit path of every profile's master.
fn flush_outbox<const C: usize>(outbox: &mut Deque<RawFrame, C>, bus: &mut impl CanBus) -> TxCount {
    let mut t = TxCount::default();
    while let Some(f) = outbox.pop_front() {
        match bus.transmit(&f) {
            Ok(None) => {}
            Ok(Some(displaced)) => {
                t.displaced += 1;
                if outbox.push_front(displaced).is_err() {
                    t.dropped += 1;
                }
            }
            Err(nb::Error::WouldBlock) => {
                if outbox.push_front(f).is_err() {
                    t.dropped += 1;
                }
                break;
            }
            Err(nb::Error::Other(_)) => t.errors += 1,
        }
    }
    t
}

/// A master's queue of frames to send.
pub trait Outbox {
    /// Queues `frame` at the back; `false` when the queue is full (the frame is lost).
    fn push(&mut self, frame: RawFrame) -> bool;
    /// Moves queued frames to the controller ([`FrameQueue::flush`]).
    fn flush<B: CanBus>(&mut self, bus: &mut B) -> TxCount;
}

/// A queue of at most `C` frames to send.
#[derive(Debug)]
pub struct FrameQueue<const C: usize>(Deque<RawFrame, C>);

impl<const C: usize> FrameQueue<C> {
    /// An empty queue.
    pub const fn new() -> Self {
        Self(Deque::new())
    }
}

impl<const C: usize> Default for FrameQueue<C> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const C: usize> Outbox for FrameQueue<C> {
    #[inline]
    fn push(&mut self, frame: RawFrame) -> bool {
        self.0.push_back(frame).is_ok()
    }

    /// Moves the queue to the bus controller in order, honouring a displaced frame and stopping
    /// when the controller is full (what is left stays queued).
    fn flush<B: CanBus>(&mut self, bus: &mut B) -> TxCount {
        flush_outbox(&mut self.0, bus)
    }
}

/// The counters the shared runtime keeps (each profile shows them in its own diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Operational cycles whose commands came from the law.
    pub commanded_cycles: u64,
    /// Replies missing at a deadline.
    pub missing_replies: u64,
    /// Times a last valid state stood in for a reply.
    pub held_states: u64,
    /// Law errors (and commands that could not be encoded).
    pub law_errors: u64,
    /// Position or velocity limit violations.
    pub limit_violations: u64,
    /// Frames lost because the queue was full.
    pub tx_dropped: u64,
    /// Frames the controller displaced to send ours (queued again).
    pub tx_displaced: u64,
    /// Frames the controller refused.
    pub tx_errors: u64,
}

/// How long the shared runtime holds a missing reply and runs a stop, as a profile's settings say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sequence {
    /// Deadlines a joint's last valid state may stand in for a missing reply.
    pub hold_cycles: u8,
    /// Deadlines of the stop's commands before its final frames; `None`: the stop lasts.
    pub stop_cycles: Option<u16>,
}

/// What every master holds whatever its profile: the controller and its workspace, the stage, the
/// joints' last valid states and holds, the counters and the frames to send.
#[derive(Debug)]
pub struct Core<S: RealField + Copy + Real, const N: usize, Q> {
    pub(crate) controller: Controller<S, N>,
    pub(crate) reference: Reference<S, N>,
    pub(crate) data: Data<S, N>,
    /// The law's workspace (kept so that a step neither clears nor copies it).
    pub(crate) terms: Terms<S, N>,
    pub(crate) stage: Stage,
    /// Each joint's last valid position and velocity (`None` before its first).
    pub(crate) last_valid: [Option<(S, S)>; N],
    /// Consecutive deadlines each joint's last valid state stood in for its reply.
    pub(crate) held: [u8; N],
    pub(crate) counts: Counts,
    pub(crate) outbox: Q,
    pub(crate) sequence: Sequence,
    /// Which stop category each class of stop runs (beside [`Sequence`]: every profile's master
    /// has it, the default today's SS1).
    pub(crate) stop_policy: StopPolicy,
    /// The category of the current stop (`None` before any, or after a bring-up failure).
    pub(crate) stop_category: Option<StopCategory>,
    /// The hold's latched pose and gains, in [`Stage::Holding`].
    pub(crate) latched: Option<Latched<S, N>>,
    /// How far the hold bears further anomalies.
    pub(crate) hold_limits: HoldLimits,
    /// Why the last hold could not be kept, if it could not.
    pub(crate) hold_loss: Option<HoldLoss>,
}

impl<S: RealField + Copy + Real, const N: usize, Q: Outbox> Core<S, N, Q> {
    /// A core in bring-up, with no joint state yet.
    pub(crate) fn new(controller: Controller<S, N>, reference: Reference<S, N>, outbox: Q, sequence: Sequence) -> Self {
        Self {
            controller,
            reference,
            data: Data::default(),
            terms: Terms::zeroed(),
            stage: Stage::BringUp,
            last_valid: [None; N],
            held: [0; N],
            counts: Counts::default(),
            outbox,
            sequence,
            stop_policy: StopPolicy::default(),
            stop_category: None,
            latched: None,
            hold_limits: HoldLimits::default(),
            hold_loss: None,
        }
    }

    /// The joints affected in the hold (bit `j`; 0 outside it): their drives get what they can
    /// still do (`Profile::hold_affected`), their readings are not the master's.
    #[inline]
    pub(crate) fn affected_joints(&self) -> u32 {
        match self.stage {
            Stage::Holding { .. } => self.latched.map_or(0, |l| l.affected),
            _ => 0,
        }
    }

    /// Queues `frame`; a full queue counts it as dropped.
    #[inline]
    pub(crate) fn push(&mut self, frame: RawFrame) {
        if !self.outbox.push(frame) {
            self.counts.tx_dropped += 1;
        }
    }

    /// The law's input: each joint's last valid state (zeros before its first).
    #[inline]
    pub(crate) fn measured(&self) -> Measured<S, N> {
        measured(|i| self.last_valid.get(i).copied().flatten().unwrap_or((S::zero(), S::zero())))
    }

    /// The gain check and one law step at the measured pose, before enabling
    /// ([`check_before_enable`]).
    pub(crate) fn check_at_measured(&mut self, how: &EnableCheck) -> Result<(), Anomaly> {
        let m = self.measured();
        check_before_enable(&self.controller, &mut self.data, &mut self.terms, &m, &self.reference, how).map_err(|r| {
            match r {
                Refusal::GainCheck => Anomaly::GainCheck,
                Refusal::Law(e) => Anomaly::Law(e),
            }
        })
    }

    /// The reference becomes the measured pose and joint posture.
    pub(crate) fn hold_pose(&mut self) {
        let q = self.measured().q_rad;
        self.reference = Reference::hold(self.controller.model(), &mut self.data, &q);
    }

    /// Moves queued frames to the controller and counts what happened.
    pub(crate) fn flush(&mut self, bus: &mut impl CanBus) {
        let t = self.outbox.flush(bus);
        self.counts.tx_displaced += u64::from(t.displaced);
        self.counts.tx_dropped += u64::from(t.dropped);
        self.counts.tx_errors += u64::from(t.errors);
    }
}
