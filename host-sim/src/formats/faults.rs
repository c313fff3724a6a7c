//! The `[[fault]]` tables of a scenario: seeded faults for the in-process bus and the simulated
//! drives (injected by [`crate::sim::faults`]).
//!
//! A scenario lists faults as `[[fault]]` tables; each is active from `t_s` (seconds after the first
//! operational cycle) for `duration_s` (default: to the end of the run):
//!
//! ```toml
//! [[fault]]
//! kind = "drop"        # see the table below
//! t_s = 1.0
//! duration_s = 0.5
//! rate = 0.01          # drop, corrupt, delay, duplicate: probability per frame
//! node = 3             # silent, stale, babble (the babbler's id), drive-fault, sensor-nan, sensor-extreme
//! delay_us = 1500      # delay
//! seed = 7
//! ```
//!
//! | kind | what happens |
//! |---|---|
//! | `drop` | each frame on the bus is lost with probability `rate` (for every receiver) |
//! | `corrupt` | each frame gets one random payload bit flipped with probability `rate` (an error the CAN CRC missed; the protocol's CRC must catch it) |
//! | `delay` | each frame is held back `delay_us` with probability `rate` |
//! | `duplicate` | each frame is delivered twice with probability `rate` |
//! | `stale` | drive `node` repeats its previous state frame instead of the fresh one (a stuck sender) |
//! | `babble` | a node floods identifier `id` (default `0x001`, above every cyclic frame) back to back |
//! | `silent` | drive `node` sends nothing (its frames are lost) |
//! | `master-silent` | the master sends nothing (its frames are lost, as when its process dies): the drives' watchdogs fire and their safe states take over |
//! | `drive-fault` | drive `node` detects an internal fault (`code`, default over-temperature) |
//! | `sensor-nan` | drive `node`'s position and speed read NaN |
//! | `sensor-extreme` | drive `node`'s position and speed read ±1e6 |
//!
//! Everything is drawn from one seeded random stream per fault, so a run is reproducible.

use armbus_protocol::node::FaultCode;
use serde::Deserialize;

use crate::formats::field::{limits, ScenarioError};

/// The fault kinds a scenario may name.
pub const FAULT_KINDS: [&str; 11] = [
    "drop",
    "corrupt",
    "delay",
    "duplicate",
    "stale",
    "babble",
    "silent",
    "drive-fault",
    "sensor-nan",
    "sensor-extreme",
    "master-silent",
];

/// `[[fault]]`: one injected fault.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// One of [`FAULT_KINDS`].
    pub kind: String,
    /// Start, s after the first operational cycle.
    #[serde(default)]
    pub t_s: f64,
    /// How long it lasts, s (absent: to the end).
    pub duration_s: Option<f64>,
    /// Probability per frame (drop, corrupt, delay, duplicate).
    pub rate: Option<f64>,
    /// The drive concerned (1-based).
    pub node: Option<u8>,
    /// Delay, µs.
    pub delay_us: Option<u64>,
    /// Identifier a babbling node floods (default `0x001`).
    pub id: Option<u16>,
    /// Fault code a `drive-fault` reports (default 6, over-temperature).
    pub code: Option<u8>,
    /// Seed of this fault's random stream.
    #[serde(default = "one")]
    pub seed: u64,
}

fn one() -> u64 {
    1
}

impl FaultSpec {
    /// A fault of `kind` from time 0 to the end, no rate, node, delay or identifier set, seed 1.
    pub fn new(kind: &str) -> Self {
        Self {
            kind: kind.into(),
            t_s: 0.0,
            duration_s: None,
            rate: None,
            node: None,
            delay_us: None,
            id: None,
            code: None,
            seed: 1,
        }
    }

    /// Checks the fields a kind needs; the error names the field within the `[[fault]]` table.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let err = |field: &str, reason: String| ScenarioError { field: field.into(), reason };
        if !FAULT_KINDS.contains(&self.kind.as_str()) {
            return Err(err("kind", format!("unknown fault `{}`; known: {}", self.kind, FAULT_KINDS.join(", "))));
        }
        let max_s = limits::MAX_DURATION_S;
        if !(self.t_s.is_finite() && (0.0..=max_s).contains(&self.t_s)) {
            return Err(err("t_s", format!("must be a time in [0, {max_s}] s")));
        }
        if self.duration_s.is_some_and(|d| !(d.is_finite() && d > 0.0 && d <= max_s)) {
            return Err(err("duration_s", format!("must be a time in (0, {max_s}] s")));
        }
        let rated = matches!(self.kind.as_str(), "drop" | "corrupt" | "delay" | "duplicate");
        match self.rate {
            Some(r) if !(0.0..=1.0).contains(&r) => return Err(err("rate", "must be a probability in [0, 1]".into())),
            None if rated => return Err(err("rate", format!("a `{}` fault needs a rate", self.kind))),
            _ => {}
        }
        let per_node =
            matches!(self.kind.as_str(), "stale" | "silent" | "drive-fault" | "sensor-nan" | "sensor-extreme");
        match self.node {
            Some(0) => return Err(err("node", "drives are numbered from 1".into())),
            None if per_node => return Err(err("node", format!("a `{}` fault needs a node", self.kind))),
            _ => {}
        }
        let max_delay = limits::MAX_FAULT_DELAY_US;
        match self.delay_us {
            None if self.kind == "delay" => return Err(err("delay_us", "a `delay` fault needs delay_us".into())),
            Some(d) if d > max_delay => return Err(err("delay_us", format!("must be at most {max_delay} µs"))),
            _ => {}
        }
        if self.id.is_some_and(|id| id > 0x7FF) {
            return Err(err("id", "must be an 11-bit identifier".into()));
        }
        if let Some(c) = self.code {
            if FaultCode::from_raw(c).is_none_or(|f| f == FaultCode::None) {
                return Err(err("code", "must be a fault code 1..=11 of docs/protocol.md §5.2".into()));
            }
        }
        Ok(())
    }

    /// Whether the fault is active at `t_s` (s after the first operational cycle).
    pub fn active(&self, t_s: f64) -> bool {
        t_s >= self.t_s && self.duration_s.is_none_or(|d| t_s < self.t_s + d)
    }
}
