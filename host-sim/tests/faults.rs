//! The fault campaign (`armbus faults`): the committed `docs/faults.md` is what the command
//! produces, and the goals hold — detection within 2 cycles, the safe state whenever the fault is
//! not ridden through, never a non-finite torque on the bus. Each profile's campaign also runs
//! under gravity (`armbus_sim::runs::gravity`, the docs' second table): every case runs, with the
//! master gone too, and is measured 10 s past its stop.

use armbus_sim::profiles::native::campaign::{run_all, run_all_under_gravity, write_doc};
use armbus_sim::runs::campaign::{table, Case, Outcome};
use armbus_sim::runs::gravity::{self, AFTER_STOP_S};
use armbus_sim::Error;

/// The campaign under gravity: its table, after checking that every case ran, that a stop with
/// the master alive reports its category, and that each stop was measured for 10 s.
fn under_gravity(cases: &[Case], outs: &[Result<Outcome, Error>]) -> String {
    assert!(cases.last().is_some_and(|c| c.master_gone), "the master gone is the last case");
    for (c, o) in cases.iter().zip(outs) {
        let o = o.as_ref().unwrap_or_else(|e| panic!("under gravity, {}: {e}", c.name));
        if o.detected_by.starts_with("refused") {
            continue;
        }
        let a = o.under_gravity.unwrap_or_else(|| panic!("under gravity, {}: not measured", c.name));
        eprintln!("under gravity, {}: {:?} {:?}", o.fault, o.stop_categories, a);
        assert_eq!(o.non_finite_torques, 0, "under gravity, {}", o.fault);
        let stopped = c.master_gone || (o.master_phase != "Operational" && !o.detected_by.starts_with("refused"));
        if stopped {
            assert!(c.master_gone || o.stop_category.is_some(), "under gravity, {}: no stop category", o.fault);
            let sag =
                a.sag_10s_mm.unwrap_or_else(|| panic!("under gravity, {}: not {AFTER_STOP_S} s past the stop", c.name));
            assert!(sag.is_finite() && a.max_past_limit_rad.is_finite(), "under gravity, {}: {a:?}", o.fault);
        }
    }
    gravity::table(outs, cases)
}

/// `write` puts the campaign's document into a file; it must be `docs/{name}`, which `command`
/// writes.
fn doc_is_current(name: &str, command: &str, write: impl FnOnce(&std::path::Path)) {
    let dir = std::env::temp_dir().join(format!("armbus-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    write(&path);
    let want = std::fs::read_to_string(&path).unwrap();
    let have = std::fs::read_to_string(format!("{}/../docs/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap_or_default();
    assert!(have == want, "docs/{name} is stale: cargo run -p armbus-sim -- {command}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn campaign_meets_the_goals_and_docs_are_current() {
    let (cases, outs) = run_all();
    for (c, o) in cases.iter().zip(&outs) {
        let Ok(o) = o else {
            assert!(c.socketcan_only, "{}: {o:?}", c.name);
            continue;
        };
        eprintln!(
            "{}: detected after {:?} by {}; {} {:?}",
            o.fault, o.detected_after_cycles, o.detected_by, o.master_phase, o.stop_reason
        );
        assert_eq!(o.non_finite_torques, 0, "{}", o.fault);
        assert!(o.max_torque_on_bus_nm.is_finite() && o.max_torque_on_bus_nm < 100.0, "{}", o.fault);
        if o.master_phase == "Operational" {
            // Ridden through: only a fault the protocol absorbs (duplicates are rejected by the
            // counters or harmless) may leave the arm under control.
            assert!(c.name.starts_with("duplication"), "{}: still operational", o.fault);
        } else {
            assert_eq!(o.master_phase, "SafeStop", "{}", o.fault);
            let d = o.detected_after_cycles.expect("detected");
            assert!(d <= 2, "{}: detected after {d} cycles", o.fault);
            assert!(!o.drive_states.contains("× Operational"), "{}: {}", o.fault, o.drive_states);
            // The safe state holds the arm: no joint reaches its velocity limit after the stop.
            let held = o.max_speed_after_stop.expect("measured after the stop");
            assert!(held < 0.1, "{}: {held} of a velocity limit after the stop", o.fault);
            assert!(!o.drive_states.contains("velocity_limit"), "{}: {}", o.fault, o.drive_states);
        }
    }
    let (g_cases, g_outs) = run_all_under_gravity();
    let g_table = under_gravity(&g_cases, &g_outs);
    doc_is_current("faults.md", "faults --out docs/faults.md", |p| {
        write_doc(p, &table(&outs, &cases), &g_table).unwrap();
    });
}

/// The campaign on the CiA 402 profile (`armbus faults --profile cia402`): `docs/faults-cia402.md`
/// is what the command produces; every fault CANopen lets the master see is detected within 2
/// cycles and ends with the drives out of their torque states and the arm held; the two that
/// CANopen's PDOs cannot show (a bit flipped past the CAN CRC, a repeated TPDO2) are detected late
/// but stop in the end; duplicates are ridden through.
#[test]
fn cia402_campaign_meets_what_canopen_allows_and_docs_are_current() {
    use armbus_sim::profiles::cia402::campaign as campaign_cia402;
    let (cases, outs) = campaign_cia402::run_all();
    assert_eq!(cases.len(), 12);
    for (c, o) in cases.iter().zip(&outs) {
        let o = o.as_ref().unwrap_or_else(|e| panic!("{}: {e}", c.name));
        eprintln!(
            "{}: detected after {:?} by {}; {} {:?}",
            o.fault, o.detected_after_cycles, o.detected_by, o.master_phase, o.stop_reason
        );
        assert_eq!(o.non_finite_torques, 0);
        if c.name.starts_with("duplication") {
            assert_eq!(o.master_phase, "Operational", "{}", o.fault);
            continue;
        }
        assert_ne!(o.master_phase, "Operational", "{}: still operational", o.fault);
        assert!(!o.drive_states.contains("OperationEnabled"), "{}: {}", o.fault, o.drive_states);
        let d = o.detected_after_cycles.expect("detected");
        if c.name.starts_with("corruption") || c.name.starts_with("stale") {
            continue;
        }
        assert!(d <= 2, "{}: detected after {d} cycles", o.fault);
        assert!(o.max_torque_on_bus_nm < 120.0, "{}: {}", o.fault, o.max_torque_on_bus_nm);
        let held = o.max_speed_after_stop.expect("measured after the stop");
        assert!(held < 0.1, "{}: {held} of a velocity limit after the stop", o.fault);
    }
    let (g_cases, g_outs) = campaign_cia402::run_all_under_gravity();
    let g_table = under_gravity(&g_cases, &g_outs);
    doc_is_current("faults-cia402.md", "faults --profile cia402 --out docs/faults-cia402.md", |p| {
        campaign_cia402::write_doc(p, &table(&outs, &cases), &g_table).unwrap();
    });
}

/// The campaign on the Damiao profile (`armbus faults --profile damiao`): `docs/faults-damiao.md`
/// is what the command produces; every fault the replies show is detected within 1 cycle and ends
/// with no motor enabled; while the stop damps, the joints stay well below their speed limits
/// (unless the bus itself is starved, or a motor without its sensor is limp); a repeated reply is
/// not seen (no counter); delays, duplicates and single corrupted replies (each taken as missing:
/// a reply that would stop stops only when the next says the same) are ridden through; the
/// singular pose is refused before any motor is enabled.
#[test]
fn damiao_campaign_meets_what_the_mit_protocol_allows_and_docs_are_current() {
    use armbus_sim::profiles::damiao::campaign as campaign_damiao;
    let (cases, outs) = campaign_damiao::run_all();
    assert_eq!(cases.len(), 12);
    for (c, o) in cases.iter().zip(&outs) {
        let o = o.as_ref().unwrap_or_else(|e| panic!("{}: {e}", c.name));
        eprintln!(
            "{}: detected after {:?} by {}; {} {:?}; {:?}",
            o.fault, o.detected_after_cycles, o.detected_by, o.master_phase, o.stop_reason, o.max_speed_after_stop
        );
        assert_eq!(o.non_finite_torques, 0);
        if c.name.starts_with("duplication")
            || c.name.starts_with("delay")
            || c.name.starts_with("stale")
            || c.name.starts_with("corruption")
        {
            assert_eq!(o.master_phase, "Operational", "{}", o.fault);
            continue;
        }
        assert!(!o.drive_states.contains("Enabled"), "{}: {}", o.fault, o.drive_states);
        if c.name.starts_with("singular") {
            // Refused before any enable (the gain check at the pose of the disable replies).
            assert_eq!((o.master_phase.as_str(), o.stop_reason.as_deref()), ("Failed", Some("GainCheck")));
            continue;
        }
        assert_eq!(o.master_phase, "Stopped", "{}: {}", o.fault, o.master_phase);
        let d = o.detected_after_cycles.expect("detected");
        assert!(d <= 1, "{}: detected after {d} cycles", o.fault);
        assert!(o.max_torque_on_bus_nm < 10.0, "{}: {}", o.fault, o.max_torque_on_bus_nm);
        let damped = o.max_speed_after_stop.expect("measured while the stop damps");
        let allowed = if c.name.starts_with("babbling") {
            f64::INFINITY
        } else if c.name.contains("NaN") {
            1.05
        } else {
            // The arm falls onto its joints' end stops while the stop damps (docs/control.md);
            // the knock of a stop moves the joints next to it (0.58 of a limit for motor 6's
            // sensor at ±1e6 since a reading at the range end is confirmed by a second reply and
            // the limp joint reaches its end stop one period later; 0.42 before, 0.31 before the
            // stops). Raised from 0.45: the one-reply confirmation that rides through corruption.
            if c.name.contains("±1e6") {
                0.6
            } else {
                0.45
            }
        };
        assert!(damped < allowed, "{}: {damped} of a velocity limit while the stop damps", o.fault);
        assert!(o.recovery.contains("falls"), "{}: {}", o.fault, o.recovery);
    }
    let stale = outs.iter().zip(&cases).find(|(_, c)| c.name.starts_with("stale")).map(|(o, _)| o);
    assert_eq!(stale.and_then(|o| o.as_ref().ok()).map(|o| o.detected_after_cycles), Some(None));
    let (g_cases, g_outs) = campaign_damiao::run_all_under_gravity();
    let g_table = under_gravity(&g_cases, &g_outs);
    doc_is_current("faults-damiao.md", "faults --profile damiao --out docs/faults-damiao.md", |p| {
        campaign_damiao::write_doc(p, &table(&outs, &cases), &g_table).unwrap();
    });
}
