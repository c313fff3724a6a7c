//! The fault campaigns under gravity (issue 38, `docs/faults*.md`, second table): every case of a
//! profile's campaign ([`crate::runs::campaign`], the same runner) again with gravity on
//! ([`GRAVITY_M_S2`]), no push, the stop categories the profile's arm calls for
//! ([`UnderGravity`]: SS2 for a brakeless arm, SS1 and the brakes for an arm with holding brakes),
//! plus "the master stops answering" ([`crate::runs::campaign::Case::master_gone`]); each run lasts
//! [`AFTER_STOP_S`] past the stop. What it measures ([`AfterStop`], by [`crate::runs::after_stop::AfterStopProbe`]): the
//! tool's sag 1 s and 10 s after the stop, the largest joint excursion past a position limit, how
//! fast any joint moved from [`REST_AFTER_S`] after the stop on, and every stop category the master
//! ran; the table ([`table`]) says which of issue 38's goals each row meets.
//!
//! In: a profile's [`Campaign`]. Out: its cases under gravity and what each did, and the table.
//! What a run measures is in [`crate::runs::after_stop`].

use std::fmt::Write as _;

pub use crate::runs::after_stop::{
    AfterStop, UnderGravity, AFTER_STOP_S, GRAVITY_M_S2, REST_AFTER_S, REST_SPEED_GOAL, SAG_GOAL_MM,
};
use crate::runs::campaign::{self, Campaign, Case, Outcome};
use crate::Error;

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
