//! The fault campaign (`armbus faults`): every fault class of [`crate::sim::faults`] injected into a
//! bus-rate run (the `bus-fd-1khz` scenario on the timed in-process bus: firmware master, seven
//! drives, the arm), one run per class, and what the system did — the table of `docs/faults.md`.
//!
//! For each run: the fault starts `ONSET_S` after the first operational cycle; **detection** is the
//! first cycle at or after the fault's first effect in which the master counts an anomaly (missing
//! or stale reply, malformed frame, law error, drive fault) or leaves operational; the **state
//! reached** is the master's phase and the drives' states at the end; the **largest torque** is
//! the largest |command| decoded from the cycle frames on the bus after the onset; **non-finite**
//! counts commands on the bus and in the master that are not finite numbers; **recovery** says
//! whether the run rode the fault through (the hold of `hold_cycles`) or ended in the safe stop.

use std::fmt::Write as _;

use armbus_firmware::runtime::{Diagnostics, Phase};
use serde::Serialize;

use crate::formats::faults::FaultSpec;
use crate::formats::scenario::Scenario;
use crate::rig::assemble::builtin_chain;
use crate::rig::assemble::{layout_for_kind, rig_for};
use crate::rig::Rig;
use crate::sim::faults::FaultStats;
use crate::Error;

/// Fault onset after the first operational cycle, s.
pub const ONSET_S: f64 = 0.5;
/// Length of a run after the first operational cycle, s.
pub const RUN_S: f64 = 1.5;

/// One case of the campaign.
#[derive(Debug, Clone)]
pub struct Case {
    /// Short name (the table's first column).
    pub name: &'static str,
    /// The faults.
    pub faults: Vec<FaultSpec>,
    /// A start configuration other than the scenario's.
    pub start: Option<[f64; 7]>,
    /// Simulated on the SocketCAN transport only (not in process): reported as not run here.
    pub socketcan_only: bool,
}

/// What one case did.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// The case.
    pub fault: String,
    /// Cycles from the fault's first effect to its detection (1: the same cycle); `None`: never.
    pub detected_after_cycles: Option<u64>,
    /// What the master noticed first.
    pub detected_by: String,
    /// The master's phase at the end.
    pub master_phase: String,
    /// Why it stopped.
    pub stop_reason: Option<String>,
    /// The drives' states at the end (compressed: "7 × SafeState").
    pub drive_states: String,
    /// Largest |torque command| on the bus after the onset, N·m.
    pub max_torque_on_bus_nm: f64,
    /// Non-finite torque commands on the bus and in the master's output.
    pub non_finite_torques: u64,
    /// Ride-through or safe stop.
    pub recovery: String,
    /// What the injector did.
    pub injected: FaultStats,
    /// Cycles run after the first operational one.
    pub cycles: u64,
    /// After the master left operational: the largest |q̇_j| / velocity limit_j of any joint
    /// (`None` while it rode through). Below 1: every drive held its joint in its safe state.
    pub max_speed_after_stop: Option<f64>,
}

/// The rate faults on the bus, 0.5 s each from the onset: drop, corruption, delay by 1.5 periods
/// (`delay_us`), duplication (shared with the CiA 402 campaign).
pub fn bus_cases(delay_us: u64) -> Vec<Case> {
    let c = |name, faults: Vec<FaultSpec>| Case { name, faults, start: None, socketcan_only: false };
    let d = |mut f: FaultSpec| {
        f.duration_s = Some(0.5);
        f
    };
    vec![
        c("frame drop 1 %", vec![d(FaultSpec { rate: Some(0.01), ..spec("drop") })]),
        c("frame drop 10 %", vec![d(FaultSpec { rate: Some(0.10), ..spec("drop") })]),
        c("corruption 1 % (bit flip past the CAN CRC)", vec![d(FaultSpec { rate: Some(0.01), ..spec("corrupt") })]),
        c(
            "delay 1 % by 1.5 periods",
            vec![d(FaultSpec { rate: Some(0.01), delay_us: Some(delay_us), ..spec("delay") })],
        ),
        c("duplication 5 %", vec![d(FaultSpec { rate: Some(0.05), ..spec("duplicate") })]),
    ]
}

/// A fault of `kind` at the onset, seeded.
pub fn spec(kind: &str) -> FaultSpec {
    FaultSpec { t_s: ONSET_S, seed: 20261213, ..FaultSpec::new(kind) }
}

/// The campaign's cases: every class the issue lists.
pub fn cases() -> Vec<Case> {
    let c = |name, faults: Vec<FaultSpec>| Case { name, faults, start: None, socketcan_only: false };
    let d = |mut f: FaultSpec, s: f64| {
        f.duration_s = Some(s);
        f
    };
    let mut all = bus_cases(1500);
    all.extend([
        c("stale counter (drive 3 repeats its state)", vec![d(FaultSpec { node: Some(3), ..spec("stale") }, 0.5)]),
        c("babbling node on 0x001", vec![d(FaultSpec { id: Some(0x001), ..spec("babble") }, 0.5)]),
        c("drive 4 goes silent", vec![FaultSpec { node: Some(4), ..spec("silent") }]),
        c("drive 2 fault (over-temperature)", vec![FaultSpec { node: Some(2), code: Some(6), ..spec("drive-fault") }]),
        c("drive 5 sensor reads NaN", vec![FaultSpec { node: Some(5), ..spec("sensor-nan") }]),
        c("drive 6 sensor reads ±1e6", vec![FaultSpec { node: Some(6), ..spec("sensor-extreme") }]),
        Case {
            name: "singular configuration (elbow straight, 20 N push)",
            faults: Vec::new(),
            start: Some([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            socketcan_only: false,
        },
        Case { name: "error frames and bus-off", faults: Vec::new(), start: None, socketcan_only: true },
    ]);
    all
}

fn anomalies(d: &Diagnostics) -> [(u64, &'static str); 5] {
    [
        (d.missing_replies, "missing reply"),
        (d.stale_replies, "stale reply"),
        (d.malformed_frames, "malformed frame"),
        (d.law_errors, "law error"),
        (d.drive_faults, "drive fault frame"),
    ]
}

fn injected_total(s: &FaultStats) -> u64 {
    s.dropped + s.corrupted + s.delayed + s.duplicated + s.stale + s.babbled
}

/// Runs one case.
///
/// # Errors
/// Setup failures, as text.
pub fn run(case: &Case) -> Result<Outcome, Error> {
    let mut s = Scenario::load("bus-fd-1khz")?;
    s.duration_s = RUN_S;
    s.faults = case.faults.clone();
    if let Some(q) = case.start {
        s.start.q = q.to_vec();
    }
    let chain = builtin_chain();
    let mut rig: Rig<7> = rig_for(&s, &chain, "gauss")?;
    let layout = layout_for_kind(7, armbus_protocol::BusKind::Fd { brs: true })?;
    rig.sim.recorder = None;
    rig.bus.log = Some(Vec::new());
    let period_us = s.period().clock_us();

    let mut steps = 0;
    while rig.braked() {
        if steps > 10_000 || matches!(rig.master.phase(), Phase::Failed | Phase::SafeStop) {
            let why = format!("refused before enabling: {:?}", rig.master.stop_reason());
            // Let the go-safe command reach the drives.
            for _ in 0..3 {
                rig.step()?;
            }
            let m = Measured {
                latency: Some(0),
                by: why,
                max_tau: 0.0,
                non_finite: 0,
                cycles: 0,
                max_speed_after_stop: Some(speed_fraction(&rig.sim.plant)),
            };
            return Ok(outcome(case, &rig, m));
        }
        rig.step()?;
        steps += 1;
    }
    let t0 = rig.sim.t0_us.unwrap_or(0);
    let onset_us = t0 + (ONSET_S * 1e6) as u64;
    let cycles = (RUN_S * 1e6 / period_us as f64) as u64;
    let node_fault = case.faults.iter().any(|f| {
        matches!(f.kind.as_str(), "silent" | "drive-fault" | "sensor-nan" | "sensor-extreme" | "babble" | "stale")
    }) || case.start.is_some();
    let mut first_effect: Option<u64> = None;
    let mut detected: Option<(u64, String)> = None;
    let mut max_tau = 0.0f64;
    let mut non_finite = 0u64;
    let mut before = anomalies(&rig.master.diagnostics()).map(|a| a.0);
    let mut after_stop: Option<f64> = None;
    for k in 0..cycles {
        let t = rig.t_us();
        if let Err(e) = rig.step() {
            detected.get_or_insert((k, format!("the arm's dynamics failed: {e}")));
            break;
        }
        let effect_now = if node_fault { t >= onset_us } else { injected_total(&rig.bus.faults.stats) > 0 };
        if effect_now && first_effect.is_none() {
            first_effect = Some(k);
        }
        let now = anomalies(&rig.master.diagnostics());
        if let (Some(_), None) = (first_effect, &detected) {
            let left = !matches!(rig.master.phase(), Phase::Operational);
            let counted = now.iter().zip(before.iter()).find(|((n, _), b)| n > *b).map(|((_, what), _)| *what);
            if let Some(what) = counted {
                detected = Some((k, what.to_string()));
            } else if left {
                detected = Some((k, format!("{:?}", rig.master.stop_reason())));
            }
        }
        before = now.map(|a| a.0);
        if rig.master.phase() != Phase::Operational {
            let s = speed_fraction(&rig.sim.plant);
            after_stop = Some(after_stop.map_or(s, |m: f64| m.max(s)));
        }

        if let Some(c) = rig.master.last_command() {
            non_finite += c.torque_nm.iter().filter(|x| !x.is_finite()).count() as u64;
        }
        for (tf, f) in rig.bus.log.as_mut().map(std::mem::take).unwrap_or_default() {
            if tf < onset_us {
                continue;
            }
            for (_, tau) in crate::formats::candump::cycle_torques(&layout, &f) {
                if tau.is_finite() {
                    max_tau = max_tau.max(tau.abs());
                } else {
                    non_finite += 1;
                }
            }
        }
    }
    let latency = match (first_effect, &detected) {
        (Some(f), Some((d, _))) => Some(d.saturating_sub(f) + 1),
        _ => None,
    };
    let by = detected.map(|d| d.1).unwrap_or_else(|| "—".into());
    let m = Measured { latency, by, max_tau, non_finite, cycles, max_speed_after_stop: after_stop };
    Ok(outcome(case, &rig, m))
}

/// The largest |q̇_j| / velocity limit_j of the arm now.
pub fn speed_fraction<const N: usize>(plant: &crate::sim::plant::Plant<N>) -> f64 {
    plant
        .qd_rad_s
        .iter()
        .zip(plant.model.joints.iter())
        .map(|(qd, j)| qd.abs() / j.velocity_limit_rad_s)
        .fold(0.0, f64::max)
}

/// What a run measured, for [`outcome`].
struct Measured {
    latency: Option<u64>,
    by: String,
    max_tau: f64,
    non_finite: u64,
    cycles: u64,
    max_speed_after_stop: Option<f64>,
}

fn outcome(case: &Case, rig: &Rig<7>, m: Measured) -> Outcome {
    let Measured { latency, by, max_tau, non_finite, cycles, max_speed_after_stop } = m;
    let mut states: Vec<(String, usize)> = Vec::new();
    for d in &rig.sim.drives {
        let s = if d.fault() == armbus_protocol::node::FaultCode::None {
            format!("{:?}", d.state())
        } else {
            format!("{:?} ({})", d.state(), d.fault().name())
        };
        match states.iter_mut().find(|(n, _)| *n == s) {
            Some((_, c)) => *c += 1,
            None => states.push((s, 1)),
        }
    }
    let drive_states = states.iter().map(|(s, c)| format!("{c} × {s}")).collect::<Vec<_>>().join(", ");
    let d = rig.master.diagnostics();
    let recovery = if rig.master.phase() == Phase::Operational {
        format!("rode through ({} held states)", d.held_states)
    } else {
        "safe stop; drives hold safe state until an operator reset (§6.2)".into()
    };
    Outcome {
        fault: case.name.into(),
        detected_after_cycles: latency,
        detected_by: by,
        master_phase: format!("{:?}", rig.master.phase()),
        stop_reason: rig.master.stop_reason().map(|r| format!("{r:?}")),
        drive_states,
        max_torque_on_bus_nm: max_tau,
        non_finite_torques: non_finite,
        recovery,
        injected: rig.bus.faults.stats,
        cycles,
        max_speed_after_stop,
    }
}

/// The campaign as a Markdown table (the body of `docs/faults.md`).
pub fn table(outcomes: &[Result<Outcome, Error>], cases: &[Case]) -> String {
    let mut s = String::new();
    s.push_str("| fault | detected after (cycles) | detected by | state reached | largest \\|τ\\| on the bus after onset (N·m) | non-finite torques | recovery | largest \\|q̇\\|/limit after the stop |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for (o, c) in outcomes.iter().zip(cases) {
        match o {
            Ok(o) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | master {}{}; drives {} | {:.3} | {} | {} | {} |",
                    o.fault,
                    o.detected_after_cycles.map(|c| c.to_string()).unwrap_or_else(|| "not detected".into()),
                    o.detected_by,
                    o.master_phase,
                    o.stop_reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default(),
                    o.drive_states,
                    o.max_torque_on_bus_nm,
                    o.non_finite_torques,
                    o.recovery,
                    o.max_speed_after_stop
                        .map(|f| format!("{f:.3}{}", if f < 1.0 { " (held)" } else { " (a limit reached)" }))
                        .unwrap_or_else(|| "—".into())
                );
            }
            Err(e) => {
                let _ = writeln!(s, "| {} | — | {e} | — | — | — | — | — |", c.name);
            }
        }
    }
    s
}

/// Runs every case.
pub fn run_all() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    let cases = cases();
    let outs = cases
        .iter()
        .map(|c| {
            if c.socketcan_only {
                Err(Error::run(
                    "SocketCAN only (a CAN controller's reports): run on vcan0 by `armbus faults --socketcan vcan0`, \
                     table in docs/faults-socketcan.md",
                ))
            } else {
                run(c)
            }
        })
        .collect();
    (cases, outs)
}

/// Writes `docs/faults.md`: a header saying how the table was made, then the table.
///
/// # Errors
/// The file cannot be written.
pub fn write_doc(path: &std::path::Path, table: &str) -> Result<(), Error> {
    let text = format!(
        "# Fault campaign\n\n\
         Produced by `armbus faults --out docs/faults.md` (do not edit by hand; `tests/faults.rs` checks \
         that this file is what the command prints). Each row is one run of `bus-fd-1khz` (Gauss law, \
         1 kHz, CAN FD 1/5 Mbit/s on the timed in-process bus, firmware master, seven simulated drives, \
         the arm), the fault from {ONSET_S} s after the first operational cycle (0.5 s long for the \
         rate faults, the babbler and the stale counter; to the end for the others), {RUN_S} s in all. \
         Seeded (seed 20261213): the same table every time. Definitions in `host-sim/src/runs/campaign.rs`; \
         the runtime's reactions in `docs/runtime.md`. The last column is the largest joint speed, as a \
         fraction of that joint's velocity limit, from the moment the master left operational to the \
         end: the drives' safe damping, sized by the master from the arm's inertia at the held pose \
         (`safe_damping = M_jj(q*) / 10 ms`, docs/runtime.md), holds the arm under the scenario's \
         20 N push (with the drives' old fixed 1 N·m·s/rad, five of the seven reached their velocity \
         limit after the stop).\n\n{table}"
    );
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
