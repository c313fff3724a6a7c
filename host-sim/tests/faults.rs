//! The fault campaign (`armbus faults`): the committed `docs/faults.md` is what the command
//! produces, and the goals hold — detection within 2 cycles, the safe state whenever the fault is
//! not ridden through, never a non-finite torque on the bus.

use armbus_sim::runs::campaign::{run_all, table, write_doc};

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
    let dir = std::env::temp_dir().join(format!("armbus-faults-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("faults.md");
    write_doc(&path, &table(&outs, &cases)).unwrap();
    let want = std::fs::read_to_string(&path).unwrap();
    let have = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/faults.md")).unwrap_or_default();
    assert!(have == want, "docs/faults.md is stale: cargo run -p armbus-sim -- faults --out docs/faults.md");
    let _ = std::fs::remove_dir_all(&dir);
}
