//! The master's counters of every anomaly.

/// Counters of every anomaly, readable by the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Diagnostics {
    /// Cycles started.
    pub cycles: u64,
    /// Operational cycles whose torques came from the law.
    pub commanded_cycles: u64,
    /// Replies missing (or late, corrupt, stale) at a deadline.
    pub missing_replies: u64,
    /// Replies rejected as stale (counter of another cycle).
    pub stale_replies: u64,
    /// Frames that failed to decode (§10).
    pub malformed_frames: u64,
    /// Times a last valid state stood in for a reply.
    pub held_states: u64,
    /// Fault frames received.
    pub drive_faults: u64,
    /// Law errors.
    pub law_errors: u64,
    /// Position or velocity limit violations.
    pub limit_violations: u64,
    /// Frames dropped because the outbox was full.
    pub tx_dropped: u64,
    /// Frames handed back by the controller and queued again.
    pub tx_displaced: u64,
    /// Controller transmit errors.
    pub tx_errors: u64,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// Frames only another master would send (cycle, commands, parameter requests).
    pub foreign_frames: u64,
    /// Torques that were clipped to a joint's limit.
    pub saturated_torques: u64,
    /// Damping codes clipped to a drive's `damping_max` or to the code's range (drive-local
    /// damping): the rest of that joint's damping stays in the bus loop.
    pub saturated_dampings: u64,
    /// Operational replies with the `limit` bit: the drive clamped its torque (or a field).
    pub limited_replies: u64,
    /// `go_safe` sent again to a drive that still answered operational after it was sent one
    /// (a lost frame).
    pub go_safe_resent: u64,
}
