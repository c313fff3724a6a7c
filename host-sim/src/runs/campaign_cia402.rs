//! The fault campaign on the CiA 402 profile (`armbus faults --profile cia402`, `docs/faults-cia402.md`):
//! the native campaign's fault classes ([`super::campaign`]) injected into `cia402-classic` (the
//! firmware's CiA 402 master, seven simulated CiA 402 drives, the arm, CANopen on the timed
//! in-process bus at 288 Hz), one run per class, with the CiA 402 drive's own fault (an EMCY and
//! the statusword's fault bit) for the native drive fault. The same columns as the native table.
//!
//! What differs from the native profile is the protocol's contract (`docs/cia402.md` §5): PDOs
//! carry no CRC and no counter beyond the SYNC's, so a flipped bit in a TPDO reaches the master as
//! a valid value and a repeated TPDO2 is the same as a joint at rest. The master catches what
//! changes the statusword, leaves a joint's limits or jumps further than its speed allows; the
//! rest it cannot see, and the table says so.

use armbus_firmware::runtime::cia402::{Cia402Diagnostics, Cia402Phase};
use armbus_protocol::canopen::{CobId, Function};

use super::campaign::{bus_cases, spec, speed_fraction, Case, Outcome, ONSET_S, RUN_S};
use crate::formats::faults::FaultSpec;
use crate::formats::scenario::Scenario;
use crate::rig::assemble::builtin_chain;
use crate::rig::cia402::{cia402_rig_for, Cia402Rig};
use crate::Error;

/// The scenario the campaign runs.
pub const SCENARIO: &str = "cia402-classic";

/// The EMCY code of the injected drive fault: excess temperature of the device (CiA 301 Table 21).
pub const DRIVE_FAULT_CODE: u16 = armbus_protocol::canopen::emcy::code::OVER_TEMPERATURE;

/// One case: the native campaign's [`Case`], and on this profile the drive (0-based) that faults
/// with [`DRIVE_FAULT_CODE`] at the onset.
#[derive(Debug, Clone)]
pub struct Cia402Case {
    /// The faults of the scenario, or the start pose.
    pub case: Case,
    /// A drive's own fault at the onset (EMCY, statusword fault).
    pub drive_fault: Option<usize>,
}

/// The campaign's cases.
pub fn cases() -> Vec<Cia402Case> {
    let c = |name, faults: Vec<FaultSpec>| Cia402Case {
        case: Case { name, faults, start: None, socketcan_only: false },
        drive_fault: None,
    };
    let d = |mut f: FaultSpec, s: f64| {
        f.duration_s = Some(s);
        f
    };
    // 1.5 periods of 3 472 µs.
    let mut all: Vec<Cia402Case> =
        bus_cases(5208).into_iter().map(|case| Cia402Case { case, drive_fault: None }).collect();
    all.extend([
        c("stale TPDO2 (drive 3 repeats its position)", vec![d(FaultSpec { node: Some(3), ..spec("stale") }, 0.5)]),
        c("babbling node on 0x001", vec![d(FaultSpec { id: Some(0x001), ..spec("babble") }, 0.5)]),
        c("drive 4 goes silent", vec![FaultSpec { node: Some(4), ..spec("silent") }]),
        Cia402Case {
            case: Case {
                name: "drive 2 fault (EMCY 0x4210, over-temperature)",
                faults: Vec::new(),
                start: None,
                socketcan_only: false,
            },
            drive_fault: Some(1),
        },
        c("drive 5 sensor reads NaN", vec![FaultSpec { node: Some(5), ..spec("sensor-nan") }]),
        c("drive 6 sensor reads ±1e6", vec![FaultSpec { node: Some(6), ..spec("sensor-extreme") }]),
        Cia402Case {
            case: Case {
                name: "singular configuration (elbow straight, 10 N push)",
                faults: Vec::new(),
                start: Some([0.0; 7]),
                socketcan_only: false,
            },
            drive_fault: None,
        },
    ]);
    all
}

fn anomalies(d: &Cia402Diagnostics) -> [(u64, &'static str); 3] {
    [
        (u64::from(d.missing_tpdos), "missing TPDO"),
        (u64::from(d.emcy_frames), "EMCY"),
        (u64::from(d.unexpected_frames), "unexpected frame"),
    ]
}

fn operational(rig: &Cia402Rig<7>) -> bool {
    rig.master.phase() == Cia402Phase::Operational
}

/// Runs one case.
///
/// # Errors
/// Setup failures.
pub fn run(case: &Cia402Case) -> Result<Outcome, Error> {
    let mut s = Scenario::load(SCENARIO)?;
    s.duration_s = RUN_S;
    s.faults = case.case.faults.clone();
    if let Some(q) = case.case.start {
        s.start.q = q.to_vec();
    }
    let chain = builtin_chain();
    let mut rig = cia402_rig_for::<7>(&s, &chain, "gauss", 1.0)?;
    rig.sim.recorder = None;
    rig.bus.log = Some(Vec::new());
    let period_us = s.period().clock_us();
    let rated: Vec<f64> = rig.master.drives().iter().map(|d| f64::from(d.rated_torque_mnm) * 1e-3).collect();
    let mut steps = 0;
    while rig.sim.braked() {
        if steps > 10_000
            || !matches!(
                rig.master.phase(),
                Cia402Phase::WaitBoot { .. } | Cia402Phase::Configure { .. } | Cia402Phase::Enable { .. }
            )
        {
            let why = format!("refused before enabling: {:?}", rig.master.stop_reason());
            return Ok(outcome(case, &rig, Some(0), why, 0.0, 0, Some(speed_fraction(&rig.sim.plant))));
        }
        rig.step()?;
        steps += 1;
    }
    let t0 = rig.sim.t0_us.unwrap_or(0);
    let onset_us = t0 + (ONSET_S * 1e6) as u64;
    let cycles = (RUN_S * 1e6 / period_us as f64) as u64;
    let node_fault = case.drive_fault.is_some()
        || case.case.start.is_some()
        || case
            .case
            .faults
            .iter()
            .any(|f| matches!(f.kind.as_str(), "silent" | "sensor-nan" | "sensor-extreme" | "babble" | "stale"));
    let (mut first_effect, mut detected): (Option<u64>, Option<(u64, String)>) = (None, None);
    let mut max_tau = 0.0f64;
    let mut before = anomalies(&rig.master.diagnostics()).map(|a| a.0);
    let mut after_stop: Option<f64> = None;
    let mut faulted = false;
    for k in 0..cycles {
        let t = rig.sim.t_us;
        if let (Some(j), false) = (case.drive_fault, faulted) {
            if t >= onset_us {
                if let Some(d) = rig.sim.drives.get_mut(j) {
                    d.fault(DRIVE_FAULT_CODE);
                }
                faulted = true;
            }
        }
        if let Err(e) = rig.step() {
            detected.get_or_insert((k, format!("the arm's dynamics failed: {e}")));
            break;
        }
        let injected = {
            let i = &rig.bus.faults.stats;
            i.dropped + i.corrupted + i.delayed + i.duplicated + i.stale + i.babbled
        };
        if (if node_fault { t >= onset_us } else { injected > 0 }) && first_effect.is_none() {
            first_effect = Some(k);
        }
        let now = anomalies(&rig.master.diagnostics());
        if let (Some(_), None) = (first_effect, &detected) {
            let counted = now.iter().zip(before.iter()).find(|((n, _), b)| n > *b).map(|((_, what), _)| *what);
            if let Some(what) = counted {
                detected = Some((k, what.to_string()));
            } else if !operational(&rig) {
                detected = Some((k, format!("{:?}", rig.master.stop_reason())));
            }
        }
        before = now.map(|a| a.0);
        if !operational(&rig) {
            let f = speed_fraction(&rig.sim.plant);
            after_stop = Some(after_stop.map_or(f, |m: f64| m.max(f)));
        }
        for (tf, f) in rig.bus.log.as_mut().map(std::mem::take).unwrap_or_default() {
            let Some(c) = CobId::classify(f.raw_id() as u16) else { continue };
            if tf < onset_us || c.function != Function::Rpdo(1) || f.is_extended() {
                continue;
            }
            if let (Some(b), Some(r)) = (f.payload().get(2..4), rated.get(usize::from(c.node).wrapping_sub(1))) {
                let permille = i16::from_le_bytes([b[0], b[1]]);
                max_tau = max_tau.max((f64::from(permille) * r * 1e-3).abs());
            }
        }
    }
    let latency = match (first_effect, &detected) {
        (Some(f), Some((d, _))) => Some(d.saturating_sub(f) + 1),
        _ => None,
    };
    let by = detected.map(|d| d.1).unwrap_or_else(|| "—".into());
    Ok(outcome(case, &rig, latency, by, max_tau, cycles, after_stop))
}

fn outcome(
    case: &Cia402Case,
    rig: &Cia402Rig<7>,
    latency: Option<u64>,
    by: String,
    max_tau: f64,
    cycles: u64,
    max_speed_after_stop: Option<f64>,
) -> Outcome {
    let mut states: Vec<(String, usize)> = Vec::new();
    for d in &rig.sim.drives {
        let s = format!("{:?}", d.state());
        match states.iter_mut().find(|(n, _)| *n == s) {
            Some((_, c)) => *c += 1,
            None => states.push((s, 1)),
        }
    }
    let drive_states = states.iter().map(|(s, c)| format!("{c} × {s}")).collect::<Vec<_>>().join(", ");
    let d = rig.master.diagnostics();
    let recovery = if operational(rig) {
        format!("rode through ({} missing TPDOs held)", d.missing_tpdos)
    } else if rig.master.phase() == Cia402Phase::Failed {
        "refused before enabling (nothing enabled)".into()
    } else {
        "quick stop, then disable voltage (§11)".into()
    };
    Outcome {
        fault: case.case.name.into(),
        detected_after_cycles: latency,
        detected_by: by,
        master_phase: match rig.master.phase() {
            Cia402Phase::SafeStop { .. } => "SafeStop".into(),
            p => format!("{p:?}"),
        },
        stop_reason: rig.master.stop_reason().map(|r| format!("{r:?}")),
        drive_states,
        max_torque_on_bus_nm: max_tau,
        // Target torques go over the bus as per-mille integers: a non-finite value cannot.
        non_finite_torques: 0,
        recovery,
        injected: rig.bus.faults.stats,
        cycles,
        max_speed_after_stop,
    }
}

/// Runs every case.
pub fn run_all() -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    let cases = cases();
    let outs = cases.iter().map(run).collect();
    (cases.into_iter().map(|c| c.case).collect(), outs)
}

/// Writes `docs/faults-cia402.md`: how the table was made, then the table.
///
/// # Errors
/// The file cannot be written.
pub fn write_doc(path: &std::path::Path, table: &str) -> Result<(), Error> {
    let text = format!(
        "# Fault campaign on the CiA 402 profile\n\n\
         Produced by `armbus faults --profile cia402 --out docs/faults-cia402.md` (do not edit by hand; \
         `host-sim/tests/faults.rs` checks that this file is what the command prints). Each row is one run of \
         `{SCENARIO}` (Gauss law, 288 Hz, CANopen on classic CAN at 1 Mbit/s on the timed in-process bus, the \
         firmware's CiA 402 master, seven simulated CiA 402 drives, the arm), the fault from {ONSET_S} s after the \
         first operational cycle (0.5 s long for the rate faults, the babbler and the stale TPDO; to the end for \
         the others), {RUN_S} s in all. Seeded (seed 20261213): the same table every time. The drive fault is the \
         CiA 402 drive's own: an EMCY and the statusword's fault bit. Definitions in \
         `host-sim/src/runs/campaign_cia402.rs`; the master's reactions in `docs/cia402.md` §11; what CANopen \
         cannot show the master (a bit flipped in a PDO's data, a repeated TPDO) in §5 and below the table. The \
         largest torque is decoded from the RPDO1 target torques on the bus (per mille of each drive's rated \
         torque); they are integers, so none can be non-finite. The simulated joints have holding brakes that \
         hold a joint once its drive leaves its torque states (docs/cia402.md §18).\n\n{table}\n\
         What the rows say about CANopen's contract (docs/cia402.md §5, §18):\n\n\
         - **Corruption past the CAN CRC** (a residual error the CAN CRC misses, here at a rate no real bus has): \
         a PDO carries no CRC of its own, so a flipped bit is a valid value to its receiver. A flipped target \
         torque reaches the drive (which clamps it at its max torque, 0x6072: the largest |τ| column is the \
         decoded frame, not what the joint got); a flipped position or velocity reaches the law. The master \
         stops only when a flip changes the statusword or makes a position jump further than the joint's \
         speed allows.\n\
         - **Stale TPDO2**: CANopen has no counter on a PDO, and a repeated position and velocity is what a \
         joint at rest sends. The master cannot tell; the law acts on the frozen joint until a joint leaves \
         its limits. Against both, a drive would have to put a counter or a time stamp (0x1013) into its \
         TPDOs, which CiA 402 does not ask of it: not built.\n"
    );
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
