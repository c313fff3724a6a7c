//! What a run of the campaign under gravity measures after the stop ([`AfterStop`], by
//! [`AfterStopProbe`], period by period): the tool's sag 1 s and 10 s after it, the largest joint
//! excursion past a position limit, how fast any joint moves once the arm has come to rest; and
//! how a profile's campaign runs under gravity ([`UnderGravity`]: its stop categories, its bound
//! with the master gone).
//!
//! In: the arm ([`Plant`]) at the end of each period and whether the master has stopped. Out: the
//! figures, which [`crate::runs::campaign`] reports and [`crate::runs::gravity`] tabulates.

use nalgebra::Vector3;
use serde::Serialize;

use crate::formats::scenario::StopSpec;
use crate::sim::plant::Plant;

/// Gravity in the campaign under gravity, m/s² (world axes).
pub const GRAVITY_M_S2: [f64; 3] = [0.0, 0.0, -9.81];
/// How long a run lasts past the stop, s.
pub const AFTER_STOP_S: f64 = 10.0;
/// The arm counts as come to rest this long after the stop, s: the speeds after it are the
/// goal's "after the arm comes to rest" (an arm still sinking slowly then shows in the sag).
pub const REST_AFTER_S: f64 = 1.0;
/// Issue 38's goal with the master alive: the tool's sag 10 s after the stop, mm.
pub const SAG_GOAL_MM: f64 = 5.0;
/// Issue 38's goal: no joint faster than this fraction of its velocity limit after rest.
pub const REST_SPEED_GOAL: f64 = 0.05;

/// How a profile's campaign runs under gravity.
#[derive(Debug, Clone, PartialEq)]
pub struct UnderGravity {
    /// The stop categories (`[stop]`).
    pub stop: StopSpec,
    /// Issue 38's bound on the tool's sag 10 s after the master is gone, mm (`None`: measured
    /// only, what the drives allow).
    pub master_gone_goal_mm: Option<f64>,
}

impl UnderGravity {
    /// A brakeless arm: SS2 (stop, then hold) for a missing reply, a limit and a drive's fault.
    pub fn brakeless(master_gone_goal_mm: Option<f64>) -> Self {
        let ss2 = || Some("SS2".to_string());
        Self {
            stop: StopSpec { missing_reply: ss2(), limit: ss2(), drive_fault: ss2(), ..StopSpec::default() },
            master_gone_goal_mm,
        }
    }

    /// An arm with holding brakes: SS1 for every class (the profile's stop, then torque off and
    /// the brakes).
    pub fn braked(master_gone_goal_mm: Option<f64>) -> Self {
        Self { stop: StopSpec::default(), master_gone_goal_mm }
    }
}

/// What a run under gravity measured after the stop (the master's stop, or the master gone).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct AfterStop {
    /// The tool's distance from where it was at the stop, 1 s after it, mm (`None`: no stop, or
    /// the run ended before).
    pub sag_1s_mm: Option<f64>,
    /// The same 10 s after the stop, mm.
    pub sag_10s_mm: Option<f64>,
    /// The largest excursion of any joint past its position limits over the run, rad (0: none).
    pub max_past_limit_rad: f64,
    /// The largest |q̇_j| / velocity limit_j from [`REST_AFTER_S`] after the stop to the end.
    pub max_speed_after_rest: Option<f64>,
}

impl AfterStop {
    /// Issue 38's goals for a stop with the master alive that this run misses, in words (empty:
    /// all met): the sag at 10 s within [`SAG_GOAL_MM`], no joint past its limits, at rest and
    /// then no joint above [`REST_SPEED_GOAL`] of its limit.
    pub fn missed_goals(&self, sag_goal_mm: f64) -> Vec<String> {
        let mut missed = Vec::new();
        match self.sag_10s_mm {
            Some(s) if s <= sag_goal_mm => {}
            Some(s) => missed.push(format!("sag {s:.1} mm > {sag_goal_mm} mm")),
            None => missed.push("no sag at 10 s".into()),
        }
        if self.max_past_limit_rad > 0.0 {
            missed.push(format!("{:.3} rad past a limit", self.max_past_limit_rad));
        }
        match self.max_speed_after_rest {
            Some(f) if f > REST_SPEED_GOAL => missed.push(format!("{f:.3} of a speed limit after rest")),
            Some(_) => {}
            None => missed.push("no speed after rest".into()),
        }
        missed
    }
}

/// Watches a run under gravity, period by period ([`AfterStopProbe::observe`]), for [`AfterStop`].
#[derive(Debug, Clone, Default)]
pub struct AfterStopProbe {
    /// When the stop began, µs, and where the tool was then.
    stop: Option<(u64, Vector3<f64>)>,
    figures: AfterStop,
}

/// The tool's position, m.
fn tool_m(plant: &Plant<7>) -> Vector3<f64> {
    armbus_firmware::kinematics::tool_pose(&plant.model, &plant.q_rad).0
}

/// The largest excursion of any joint past its position limits now, rad (0: none).
pub fn past_limit_rad(plant: &Plant<7>) -> f64 {
    plant.q_rad.iter().zip(plant.model.joints.iter()).fold(0.0, |m: f64, (q, j)| {
        let (lo, hi) = j.position_limits_rad;
        m.max(q - hi).max(lo - q)
    })
}

impl AfterStopProbe {
    /// The arm at the end of a period that ends at `t_us`; `stopped`: the master has left
    /// operational (or is gone). `true` at the first period of the stop.
    pub fn observe(&mut self, t_us: u64, stopped: bool, plant: &Plant<7>) -> bool {
        let f = &mut self.figures;
        f.max_past_limit_rad = f.max_past_limit_rad.max(past_limit_rad(plant));
        let Some((t_stop, p0)) = self.stop else {
            if stopped {
                self.stop = Some((t_us, tool_m(plant)));
                return true;
            }
            return false;
        };
        let after_us = t_us.saturating_sub(t_stop);
        let sag_mm = || (tool_m(plant) - p0).norm() * 1e3;
        if after_us >= 1_000_000 && f.sag_1s_mm.is_none() {
            f.sag_1s_mm = Some(sag_mm());
        }
        if after_us >= (AFTER_STOP_S * 1e6) as u64 && f.sag_10s_mm.is_none() {
            f.sag_10s_mm = Some(sag_mm());
        }
        if after_us >= (REST_AFTER_S * 1e6) as u64 {
            let speed = speed_fraction(plant);
            f.max_speed_after_rest = Some(f.max_speed_after_rest.map_or(speed, |m| m.max(speed)));
        }
        false
    }

    /// What it measured.
    pub fn figures(&self) -> AfterStop {
        self.figures
    }
}

/// The largest |q̇_j| / velocity limit_j of the arm now.
pub fn speed_fraction<const N: usize>(plant: &Plant<N>) -> f64 {
    plant
        .qd_rad_s
        .iter()
        .zip(plant.model.joints.iter())
        .map(|(qd, j)| qd.abs() / j.velocity_limit_rad_s)
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A joint past its limit counts by how far; the sag counts from where the tool was at the
    /// stop, the speeds from [`REST_AFTER_S`] after it; an arm held still meets every goal.
    #[test]
    fn the_probe_measures_from_the_stop_and_the_goals_name_what_is_missed() {
        let model = armbus_firmware::model::Model::<f64, 7>::r2();
        let q = nalgebra::SVector::<f64, 7>::from([0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0]);
        let mut plant = Plant::new(model, q);
        assert_eq!(past_limit_rad(&plant), 0.0);
        let mut probe = AfterStopProbe::default();
        assert!(!probe.observe(1_000, false, &plant), "no stop yet");
        assert!(probe.observe(2_000, true, &plant), "the stop's first period");
        for k in 1..=(AFTER_STOP_S * 1e3) as u64 {
            assert!(!probe.observe(2_000 + k * 1_000, true, &plant));
        }
        let held = probe.figures();
        assert_eq!((held.sag_1s_mm, held.sag_10s_mm, held.max_speed_after_rest), (Some(0.0), Some(0.0), Some(0.0)));
        assert!(held.missed_goals(SAG_GOAL_MM).is_empty(), "{:?}", held.missed_goals(SAG_GOAL_MM));

        let hi = plant.model.joints[1].position_limits_rad.1;
        plant.q_rad[1] = hi + 0.25;
        assert!((past_limit_rad(&plant) - 0.25).abs() < 1e-12);
        let fallen =
            AfterStop { sag_10s_mm: Some(12.0), max_past_limit_rad: 0.25, max_speed_after_rest: Some(0.2), ..held };
        let missed = fallen.missed_goals(SAG_GOAL_MM);
        assert_eq!(missed.len(), 3, "{missed:?}");
        assert!(missed[0].contains("12.0 mm") && missed[1].contains("0.250 rad") && missed[2].contains("0.200"));
    }
}
