//! Statistics of real-time runs: percentiles of a sample and the cycle statistics (`--stats FILE`).

use serde::Serialize;

/// The `q` quantile (0..=1) of `v`, sorted in place: the nearest rank, `v[round((n − 1) q)]`;
/// NaN when `v` is empty.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    if !v.is_sorted_by(|a, b| a.total_cmp(b).is_le()) {
        v.sort_by(f64::total_cmp);
    }
    let i = ((v.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    v.get(i).copied().unwrap_or(f64::NAN)
}

/// Percentiles of a sample, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

impl Percentiles {
    /// Of `v` (sorted in place); zeros when empty.
    pub fn of(v: &mut [f64]) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        let p50 = quantile(v, 0.5);
        Self { p50, p99: quantile(v, 0.99), max: quantile(v, 1.0), min: quantile(v, 0.0) }
    }
}

/// Cycle statistics of a real-time run (`--stats FILE`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleStats {
    /// The measurement's caveat.
    pub note: String,
    /// Control period, µs.
    pub period_us: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles in which not every state reply arrived before the deadline.
    pub missed_cycles: u64,
    /// Cycles that ran past the next release (the releases missed are skipped, not caught up).
    pub overruns: u64,
    /// Interval between consecutive cycle frames minus the period, µs.
    pub cycle_period_jitter_us: Percentiles,
    /// From sending the cycle frame(s) to the last state reply of the cycle, µs.
    pub reply_latency_us: Percentiles,
    /// From sending the cycle frame to the torque command computed from its replies (sent with
    /// the next cycle frame), µs.
    pub command_latency_us: Percentiles,
    /// The master's phase at the end.
    pub phase: String,
    /// Why it stopped, if it did.
    pub stop_reason: Option<String>,
    /// Bus-off reports from the CAN controller (each made the master stop; the run went on).
    pub bus_off_reports: u64,
    /// Transport counters.
    pub transport: crate::bus::transport::TransportStats,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank() {
        let mut v = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        let p = Percentiles::of(&mut v);
        assert_eq!((p.min, p.p50, p.p99, p.max), (1.0, 3.0, 5.0, 5.0));
        assert!(quantile(&mut [], 0.5).is_nan());
        assert_eq!(Percentiles::of(&mut []), Percentiles::default());
    }
}
