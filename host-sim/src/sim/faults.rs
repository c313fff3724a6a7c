//! Seeded fault injection on the in-process bus and in the simulated drives: the faults of a
//! scenario ([`crate::formats::faults`]) applied to frames and sensors, each from its own
//! [`SplitMix64`] stream, so a run is reproducible.

use armbus_protocol::node::FaultCode;
use armbus_protocol::RawFrame;

use crate::formats::faults::FaultSpec;
use crate::sim::rand::SplitMix64;

/// Frames a babbling node sends per period on the ideal bus (which has no bus time to fill).
pub const IDEAL_BABBLE_FRAMES: usize = 8;

/// What a drive's sensors read under a fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// NaN position and speed.
    Nan,
    /// ±1e6 rad and rad/s.
    Extreme,
}

/// Counters of what the injector did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FaultStats {
    /// Frames lost (drop, silent).
    pub dropped: u64,
    /// Frames with a flipped bit.
    pub corrupted: u64,
    /// Frames held back.
    pub delayed: u64,
    /// Frames delivered twice.
    pub duplicated: u64,
    /// State frames replaced by the previous one.
    pub stale: u64,
    /// Frames a babbling node sent.
    pub babbled: u64,
}

/// The faults of a run, with their random streams.
#[derive(Debug, Clone)]
pub struct FaultInjector {
    faults: Vec<(FaultSpec, SplitMix64)>,
    last_state: Vec<Option<RawFrame>>,
    /// What was done so far.
    pub stats: FaultStats,
    /// Time origin: the first operational cycle, µs (faults are inactive before it).
    pub t0_us: Option<u64>,
    /// The identifier of drive j's state frame is this + j + 1, the one a stale fault repeats (each
    /// profile's node sets its own state reply's base).
    pub state_id_base: u32,
}

impl FaultInjector {
    /// An injector for `faults` on a bus of `joints` drives.
    pub fn new(faults: &[FaultSpec], joints: usize) -> Self {
        Self {
            faults: faults.iter().map(|f| (f.clone(), SplitMix64::new(f.seed))).collect(),
            last_state: vec![None; joints],
            stats: FaultStats::default(),
            t0_us: None,
            state_id_base: 0x100,
        }
    }

    /// `true` if there is nothing to inject.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    fn rel_s(&self, t_us: u64) -> Option<f64> {
        self.t0_us.map(|t0| t_us.saturating_sub(t0) as f64 * 1e-6).filter(|_| self.t0_us.is_some_and(|t0| t_us >= t0))
    }

    fn active<'a>(&'a self, t_us: u64, kind: &'a str) -> impl Iterator<Item = usize> + 'a {
        let t = self.rel_s(t_us);
        self.faults
            .iter()
            .enumerate()
            .filter(move |(_, (f, _))| f.kind == kind && t.is_some_and(|t| f.active(t)))
            .map(|(i, _)| i)
    }

    /// The first time (s after the first operational cycle) any fault becomes active.
    pub fn onset_s(&self) -> Option<f64> {
        self.faults.iter().map(|(f, _)| f.t_s).reduce(f64::min)
    }

    /// A frame sent at `t_us` by `from` (`None`: the master; `Some(j)`: drive `j`, 0-based) goes
    /// through the faults: returns the copies that reach the bus, each with its extra delay (µs).
    pub fn on_send(&mut self, t_us: u64, from: Option<usize>, frame: RawFrame) -> Vec<(u64, RawFrame)> {
        let mut f = frame;
        if from.is_none() && self.active(t_us, "master-silent").next().is_some() {
            self.stats.dropped += 1;
            return Vec::new();
        }
        if let Some(j) = from {
            let node = j + 1;
            let is_state = !f.is_extended() && f.raw_id() == self.state_id_base + node as u32;
            if self.active(t_us, "silent").any(|i| self.faults[i].0.node == Some(node as u8)) {
                self.stats.dropped += 1;
                return Vec::new();
            }
            if is_state {
                let stale = self.active(t_us, "stale").any(|i| self.faults[i].0.node == Some(node as u8));
                let prev = self.last_state.get(j).copied().flatten();
                if let Some(slot) = self.last_state.get_mut(j) {
                    if !stale || slot.is_none() {
                        *slot = Some(f);
                    }
                }
                if let (true, Some(p)) = (stale, prev) {
                    self.stats.stale += 1;
                    f = p;
                }
            }
        }
        let rated: Vec<usize> = ["drop", "corrupt", "delay", "duplicate"]
            .iter()
            .flat_map(|k| self.active(t_us, k).collect::<Vec<_>>())
            .collect();
        let mut delay_us = 0;
        let mut copies = 1;
        for i in rated {
            let (spec, rng) = &mut self.faults[i];
            let hit = rng.uniform() < spec.rate.unwrap_or(0.0);
            if !hit {
                continue;
            }
            match spec.kind.as_str() {
                "drop" => {
                    self.stats.dropped += 1;
                    return Vec::new();
                }
                "corrupt" => {
                    let len = f.payload().len();
                    if len > 0 {
                        let bit = (rng.next_u64() % (8 * len as u64)) as usize;
                        let mut data = [0u8; 64];
                        data[..len].copy_from_slice(f.payload());
                        data[bit / 8] ^= 1 << (bit % 8);
                        if let Some(c) = RawFrame::new_standard(f.raw_id() as u16, &data[..len], f.fd(), f.brs()) {
                            f = c;
                            self.stats.corrupted += 1;
                        }
                    }
                }
                "delay" => {
                    delay_us += spec.delay_us.unwrap_or(0);
                    self.stats.delayed += 1;
                }
                _ => {
                    copies = 2;
                    self.stats.duplicated += 1;
                }
            }
        }
        vec![(delay_us, f); copies]
    }

    /// The identifier a babbling node floods at `t_us`, if one babbles: the timed bus gives it
    /// every idle moment it wins; the ideal bus delivers [`IDEAL_BABBLE_FRAMES`] per period.
    pub fn babble_id(&self, t_us: u64) -> Option<u16> {
        self.active(t_us, "babble").next().map(|i| self.faults[i].0.id.unwrap_or(0x001))
    }

    /// The sensor fault of drive `j` (0-based) at `t_us`, if any.
    pub fn sensor(&self, t_us: u64, j: usize) -> Option<SensorFault> {
        if self.is_empty() {
            return None;
        }
        let node = Some(j as u8 + 1);
        if self.active(t_us, "sensor-nan").any(|i| self.faults[i].0.node == node) {
            Some(SensorFault::Nan)
        } else if self.active(t_us, "sensor-extreme").any(|i| self.faults[i].0.node == node) {
            Some(SensorFault::Extreme)
        } else {
            None
        }
    }

    /// The internal fault drive `j` (0-based) detects at `t_us`, if any.
    pub fn drive_fault(&self, t_us: u64, j: usize) -> Option<FaultCode> {
        if self.is_empty() {
            return None;
        }
        let node = Some(j as u8 + 1);
        self.active(t_us, "drive-fault")
            .find(|&i| self.faults[i].0.node == node)
            .map(|i| self.faults[i].0.code.and_then(FaultCode::from_raw).unwrap_or(FaultCode::OverTemperature))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: &str, rate: f64) -> FaultSpec {
        FaultSpec { rate: Some(rate), node: Some(2), delay_us: Some(300), seed: 3, ..FaultSpec::new(kind) }
    }

    fn frame(id: u16) -> RawFrame {
        RawFrame::new_standard(id, &[1, 2, 3, 4, 5, 6, 7, 8], false, false).unwrap()
    }

    #[test]
    fn rates_are_seeded_and_close_to_the_spec() {
        let mut a = FaultInjector::new(&[spec("drop", 0.1)], 7);
        a.t0_us = Some(0);
        let mut b = a.clone();
        let n = 100_000;
        let lost_a = (0..n).filter(|&t| a.on_send(t, None, frame(0x80)).is_empty()).count();
        let lost_b = (0..n).filter(|&t| b.on_send(t, None, frame(0x80)).is_empty()).count();
        assert_eq!(lost_a, lost_b, "same seed, same losses");
        assert!((lost_a as f64 / n as f64 - 0.1).abs() < 0.005, "{lost_a}");
    }

    #[test]
    fn corrupt_flips_one_bit_and_silent_and_stale_act_on_one_node() {
        let mut c = FaultInjector::new(&[spec("corrupt", 1.0)], 7);
        c.t0_us = Some(0);
        let out = c.on_send(0, None, frame(0x80));
        let flipped: u32 =
            out[0].1.payload().iter().zip(frame(0x80).payload()).map(|(a, b)| (a ^ b).count_ones()).sum();
        assert_eq!(flipped, 1);

        let mut s = FaultInjector::new(&[spec("silent", 0.0)], 7);
        s.t0_us = Some(0);
        assert!(s.on_send(0, Some(1), frame(0x102)).is_empty());
        assert_eq!(s.on_send(0, Some(0), frame(0x101)).len(), 1);

        let mut m = FaultInjector::new(&[FaultSpec { t_s: 0.001, ..FaultSpec::new("master-silent") }], 7);
        m.t0_us = Some(0);
        assert!(FaultSpec::new("master-silent").validate().is_ok(), "no node, no rate");
        assert_eq!(m.on_send(0, None, frame(0x80)).len(), 1, "before its start");
        assert!(m.on_send(1000, None, frame(0x80)).is_empty(), "the master's frames are lost");
        assert_eq!(m.on_send(1000, Some(0), frame(0x101)).len(), 1, "the drives' are not");

        let mut st = FaultInjector::new(&[FaultSpec { t_s: 0.001, ..spec("stale", 0.0) }], 7);
        st.t0_us = Some(0);
        let first = RawFrame::new_standard(0x102, &[9; 8], false, false).unwrap();
        assert_eq!(st.on_send(0, Some(1), first)[0].1, first);
        let out = st.on_send(2000, Some(1), frame(0x102));
        assert_eq!(out[0].1, first, "the previous state frame is repeated");
    }

    #[test]
    fn nothing_before_the_first_operational_cycle_or_after_the_end() {
        let mut d = FaultInjector::new(&[FaultSpec { t_s: 0.5, duration_s: Some(0.1), ..spec("drop", 1.0) }], 7);
        assert_eq!(d.on_send(10, None, frame(0x80)).len(), 1, "no time origin yet");
        d.t0_us = Some(1_000_000);
        assert_eq!(d.on_send(1_400_000, None, frame(0x80)).len(), 1);
        assert!(d.on_send(1_550_000, None, frame(0x80)).is_empty());
        assert_eq!(d.on_send(1_650_000, None, frame(0x80)).len(), 1);
    }

    #[test]
    fn validation_names_the_field() {
        assert_eq!(FaultSpec { rate: None, ..spec("drop", 0.0) }.validate().unwrap_err().field, "rate");
        assert_eq!(FaultSpec { node: None, ..spec("silent", 0.0) }.validate().unwrap_err().field, "node");
        assert_eq!(spec("fire", 0.0).validate().unwrap_err().field, "kind");
        assert_eq!(FaultSpec { code: Some(0), ..spec("drive-fault", 0.0) }.validate().unwrap_err().field, "code");
    }
}
