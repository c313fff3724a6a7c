//! The fault campaigns under gravity (issue 38, `docs/faults*.md`, second table): every case of a
//! profile's campaign ([`crate::runs::campaign`], the same runner) again with gravity on
//! ([`GRAVITY_M_S2`]), no push, the stop categories the profile's arm calls for
//! ([`UnderGravity`]: SS2 for a brakeless arm, SS1 and the brakes for an arm with holding brakes),
//! plus "the master stops answering" ([`crate::runs::campaign::Case::master_gone`]); each run lasts
//! [`AFTER_STOP_S`] past the stop. What it measures ([`AfterStop`], by [`AfterStopProbe`]): the
//! tool's sag 1 s and 10 s after the stop, the largest joint excursion past a position limit, how
//! fast any joint moved from [`REST_AFTER_S`] after the stop on, and every stop category the master
//! ran; the table ([`table`]) says which of issue 38's goals each row meets.
//!
//! In: a profile's [`Campaign`]. Out: its cases under gravity and what each did, and the table.

use std::fmt::Write as _;

use nalgebra::Vector3;
use serde::Serialize;

use crate::formats::scenario::StopSpec;
use crate::runs::campaign::{self, speed_fraction, Campaign, Case, Outcome};
use crate::sim::plant::Plant;
use crate::Error;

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

/// The cases under gravity: each of `cases` run on the in-process bus, under `how`, then the
/// master gone at the onset.
pub fn cases(cases: Vec<Case>, how: &UnderGravity) -> Vec<Case> {
    let mut all: Vec<Case> = cases
        .into_iter()
        .filter(|c| !c.socketcan_only)
        .map(|c| Case { under_gravity: Some(how.clone()), ..c })
        .collect();
    all.push(Case {
        under_gravity: Some(how.clone()),
        master_gone: true,
        ..Case::of("the master stops answering (its process dies)", Vec::new())
    });
    all
}

/// Runs every case of `campaign` under gravity: the cases, and what each did.
pub fn run_all<C: Campaign>(campaign: &C) -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    let cases = cases(campaign.cases(), &campaign.under_gravity());
    let outs = cases.iter().map(|c| campaign::run(campaign, c)).collect();
    (cases, outs)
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

/// A figure with `digits` decimals, or `—`.
fn or_dash(x: Option<f64>, digits: usize) -> String {
    x.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "—".into())
}

/// The campaign under gravity as a Markdown table (the second table of `docs/faults*.md`).
pub fn table(outcomes: &[Result<Outcome, Error>], cases: &[Case]) -> String {
    let mut s = String::new();
    s.push_str(
        "| fault | detected after (cycles) | detected by | stop category | state reached | tool's sag 1 s after the stop (mm) | \
         10 s after (mm) | largest excursion past a limit (rad) | largest \\|q̇\\|/limit from 1 s after the stop | \
         issue 38's goals |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|\n");
    for (o, c) in outcomes.iter().zip(cases) {
        let o = match o {
            Ok(o) => o,
            Err(e) => {
                let _ = writeln!(s, "| {} | — | {e} | — | — | — | — | — | — | — |", c.name);
                continue;
            }
        };
        let a = o.under_gravity.unwrap_or_default();
        let goal_mm = if c.master_gone {
            c.under_gravity.as_ref().and_then(|g| g.master_gone_goal_mm)
        } else {
            Some(SAG_GOAL_MM)
        };
        let goals = match (o.under_gravity, goal_mm) {
            _ if o.detected_by.starts_with("refused") => "refused before enabling".to_string(),
            (None, _) => "—".into(),
            (Some(_), _) if o.master_phase == "Operational" && !c.master_gone => "rode through".into(),
            (Some(a), Some(g)) => {
                let missed = a.missed_goals(g);
                if missed.is_empty() {
                    format!("met (≤ {g} mm)")
                } else {
                    format!("missed: {}", missed.join("; "))
                }
            }
            (Some(a), None) => format!("measured only (sag {} mm at 10 s)", or_dash(a.sag_10s_mm, 1)),
        };
        let (detected_after, detected_by, category, master) = if c.master_gone {
            ("—".to_string(), "— (the master is gone)".to_string(), "— (the drives' own)".to_string(), "gone".into())
        } else {
            (
                o.detected_after_cycles.map(|c| c.to_string()).unwrap_or_else(|| "not detected".into()),
                o.detected_by.clone(),
                if o.stop_categories.is_empty() { "—".into() } else { o.stop_categories.join(" → ") },
                format!("{}{}", o.master_phase, o.stop_reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default()),
            )
        };
        let _ = writeln!(
            s,
            "| {} | {detected_after} | {detected_by} | {category} | master {master}; drives {} | {} | {} | {:.3} | {} | {goals} |",
            o.fault,
            o.drive_states,
            or_dash(a.sag_1s_mm, 2),
            or_dash(a.sag_10s_mm, 2),
            a.max_past_limit_rad,
            or_dash(a.max_speed_after_rest, 3),
        );
    }
    s
}

/// The section of a campaign's document under gravity: how it was made (scenario `scenario`),
/// then `table`.
pub fn doc_section(scenario: &str, how: &UnderGravity, table: &str) -> String {
    let categories: Vec<String> = [
        ("missing reply", &how.stop.missing_reply),
        ("limit", &how.stop.limit),
        ("drive fault", &how.stop.drive_fault),
    ]
    .iter()
    .map(|(k, v)| format!("{k} {}", v.as_deref().unwrap_or("SS1")))
    .collect();
    let gone = match how.master_gone_goal_mm {
        Some(g) => format!("within {g} mm for 10 s"),
        None => "the measured result, whatever the drives allow".into(),
    };
    format!(
        "## Under gravity\n\n\
         The same cases on `{scenario}` with gravity on ({:?} m/s²), without the scenario's push, the stop \
         categories `[stop]` {} (the others SS1), each run lasting {AFTER_STOP_S} s past the stop; and one more: \
         the master stops answering at the onset (its process dies: it neither reads nor sends, the drives and the \
         arm run on). Definitions in `host-sim/src/runs/gravity.rs`. The sag is the tool's distance from where it \
         was when the master left operational (or died); the excursion is the largest of any joint past its \
         position limits over the run; the arm counts as at rest from {REST_AFTER_S} s after the stop; the stop \
         category column lists every category the master ran, in order (SS2 → SS1: the hold, then a further \
         anomaly's safe stop). Issue 38's goals: with the master alive, a sag ≤ {SAG_GOAL_MM} mm at 10 s, no joint past its \
         limits, no joint above {REST_SPEED_GOAL} of its speed limit after rest; the master gone: {gone}.\n\n{table}",
        GRAVITY_M_S2,
        categories.join(", ")
    )
}
