//! Stops under gravity (docs/runtime.md, "Stop categories"): with one drive silent, the safe stop
//! (SS1) drops the default arm; the hold (SS2) keeps its tool where it was. And the hold where the
//! master lives, on every profile, for every single-drive fault a scenario can inject: the tool's
//! sag 1 s and 10 s after the fault, the largest excursion past a joint limit, the largest joint
//! speed (of its limit) once the arm is at rest. Lockstep, on the simulator's virtual clock.

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::LoadScenario as _;

/// When the fault starts, s.
const FAULT_S: f64 = 1.0;

/// A copy of the built-in scenario `name` with gravity on, no forces, `duration_s` long, drive
/// `node` with the fault `kind` from [`FAULT_S`], and `stop` as its `[stop]` table's lines.
fn under_gravity(name: &str, kind: &str, node: u8, stop: &str, duration_s: f64) -> Scenario {
    let text = armbus_sim::profiles::built_in_text(name).expect("built in");
    let text = text.replace("gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, 0.0, -9.81]");
    let text = text.replacen("duration_s = 5.0", &format!("duration_s = {duration_s}"), 1);
    let cut = text.find("[[force]]").unwrap_or(text.len());
    let text =
        format!("{}[[fault]]\nkind = \"{kind}\"\nt_s = {FAULT_S}\nnode = {node}\n[stop]\n{stop}\n", &text[..cut]);
    Scenario::parse(&text, None).expect("the scenario loads")
}

/// What a run under gravity with a fault shows.
#[derive(Debug)]
struct After {
    /// The tool's displacement from where it was at the fault, 1 s and 10 s (or 4 s) after, m.
    sag_1s_m: f64,
    sag_late_m: f64,
    /// The largest excursion of any joint past its position limits, rad.
    past_limit_rad: f64,
    /// The largest |q̇_j| / limit_j from 1 s after the fault to the end (the arm at rest).
    speed_at_rest: f64,
    /// `summary.json` → `runtime`: `stop_category`, `stop_reason`, `holding`.
    category: Option<String>,
    reason: Option<String>,
    holding: serde_json::Value,
}

/// Runs `scenario`'s law `gauss` and measures [`After`], the late sag `late_s` after the fault.
fn measure(s: &Scenario, late_s: f64) -> After {
    let out = std::env::temp_dir().join(format!("armbus-stops-{}-{}", s.name, std::process::id()));
    let chain = armbus_sim::runs::scenario_arm(s).expect("the arm");
    let model = chain.model::<7>(s.gravity_m_s2()).expect("the model");
    armbus_sim::runs::demo::run::<7>(&armbus_sim::profiles::Registry, s, &chain, "gauss", &out, false)
        .expect("the run");
    let dir = out.join(&s.name).join("gauss");
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
    let at = |t: f64| {
        rows.iter().min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs())).map(|r| [r[1], r[2], r[3]]).unwrap()
    };
    let p0 = at(FAULT_S);
    let dist = |p: [f64; 3]| ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt();
    // Columns: t, x, y, z, rx, ry, rz, q1..q7, qd1..qd7, ...
    let (mut past_limit_rad, mut speed_at_rest) = (0.0f64, 0.0f64);
    for r in &rows {
        for (j, joint) in model.joints.iter().enumerate() {
            let (lo, hi) = joint.position_limits_rad;
            let (q, qd) = (r[7 + j], r[14 + j]);
            past_limit_rad = past_limit_rad.max(q - hi).max(lo - q);
            if r[0] >= FAULT_S + 1.0 {
                speed_at_rest = speed_at_rest.max(qd.abs() / joint.velocity_limit_rad_s);
            }
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let runtime = &summary["runtime"];
    let name = |k: &str| runtime[k].as_str().map(str::to_string);
    let after = After {
        sag_1s_m: dist(at(FAULT_S + 1.0)),
        sag_late_m: dist(at(FAULT_S + late_s)),
        past_limit_rad,
        speed_at_rest,
        category: name("stop_category"),
        reason: name("stop_reason"),
        holding: runtime["holding"].clone(),
    };
    let _ = std::fs::remove_dir_all(&out);
    after
}

/// `paper-sim2-fd-1khz` with gravity, drive 4 silent, `[stop]` with `category` for every class a
/// drive can cause (with SS1 everywhere the master writes no safe-state hold to the drives: their
/// safe state damps only, `docs/protocol.md` §6.3): the tool's displacement 1 s and 4 s after, the
/// stop's category and reason.
fn sag(category: &str) -> After {
    let stop = format!(
        "missing_reply = \"{category}\"\nlimit = \"{category}\"\ndrive_fault = \"{category}\"\nlaw = \"{category}\""
    );
    measure(&under_gravity("paper-sim2-fd-1khz", "silent", 4, &stop, 5.0), 4.0)
}

#[test]
fn the_hold_keeps_a_brakeless_arm_up_where_the_safe_stop_drops_it() {
    let ss1 = sag("SS1");
    let ss2 = sag("SS2");
    eprintln!(
        "drive 4 silent under gravity: SS1 {:.1} / {:.1} mm, SS2 {:.3} / {:.3} mm 1 s / 4 s after ({:?})",
        ss1.sag_1s_m * 1e3,
        ss1.sag_late_m * 1e3,
        ss2.sag_1s_m * 1e3,
        ss2.sag_late_m * 1e3,
        ss2.reason
    );
    assert_eq!(ss1.category.as_deref(), Some("SS1"));
    assert_eq!(ss2.category.as_deref(), Some("SS2"));
    assert_eq!(ss1.reason, ss2.reason, "the same fault found the same way");
    assert!(ss1.sag_1s_m > 0.1, "the safe stop's damping alone lets the arm fall: {} m", ss1.sag_1s_m);
    assert!(
        ss2.sag_1s_m < 0.005 && ss2.sag_late_m < 0.005,
        "the hold keeps the tool within 5 mm: {} m, {} m",
        ss2.sag_1s_m,
        ss2.sag_late_m
    );
}

/// The bounds where the master lives: ≤ 5 mm at 10 s, no joint past its limits, ≤ 0.05
/// of a speed limit at rest.
const SAG_M: f64 = 0.005;
const PAST_LIMIT_RAD: f64 = 1e-3;
const SPEED_AT_REST: f64 = 0.05;

/// Every single-drive fault a scenario injects on `scenario`'s profile, drive 4, with `stop` as
/// the `[stop]` lines (none: the arm's default policy): the measurements, printed as the table's
/// rows.
fn every_fault(scenario: &str, kinds: &[&str], stop: &str) -> Vec<(String, After)> {
    kinds
        .iter()
        .map(|kind| {
            let a = measure(&under_gravity(scenario, kind, 4, stop, FAULT_S + 10.5), 10.0);
            eprintln!(
                "\n{scenario} [{}] {kind}: {:?} {:?} holding {}: sag {:.3} / {:.3} mm 1 s / 10 s, past a limit {:.4} rad, at rest {:.4} of a speed limit",
                stop.replace('\n', ", "),
                a.category,
                a.reason,
                a.holding,
                a.sag_1s_m * 1e3,
                a.sag_late_m * 1e3,
                a.past_limit_rad,
                a.speed_at_rest
            );
            (kind.to_string(), a)
        })
        .collect()
}

fn assert_held(scenario: &str, kind: &str, a: &After) {
    assert!(a.sag_1s_m <= SAG_M && a.sag_late_m <= SAG_M, "{scenario} {kind}: the tool within 5 mm: {a:?}");
    assert!(a.past_limit_rad <= PAST_LIMIT_RAD, "{scenario} {kind}: no joint past its limits: {a:?}");
    assert!(a.speed_at_rest <= SPEED_AT_REST, "{scenario} {kind}: at rest: {a:?}");
}

#[test]
fn native_drives_hold_the_arm_for_every_single_drive_fault() {
    let scenario = "paper-sim2-fd-1khz";
    for (kind, a) in every_fault(scenario, &["silent", "stale", "drive-fault", "sensor-nan", "sensor-extreme"], "") {
        assert_eq!(a.category.as_deref(), Some("SS2"), "{kind}: a brakeless arm's default is the hold");
        assert_eq!(a.holding["joint"], 4, "{kind}: the hold names drive 4's joint: {a:?}");
        // The affected drive is sent `go_safe`: its safe state holds its joint at the position it
        // latched, with the stiffness the master wrote at bring-up (`docs/protocol.md` §6.3);
        // after an encoder fault it damps only, and the others' coupled hold keeps the arm.
        assert_eq!(a.holding["affected_drive"], "position hold", "{kind}: {a:?}");
        assert_held(scenario, &kind, &a);
    }
}

#[test]
fn the_openarm_is_held_where_its_motor_still_listens() {
    let scenario = "openarm-fd";
    for (kind, a) in every_fault(scenario, &["silent", "stale", "sensor-nan", "sensor-extreme"], "") {
        match kind.as_str() {
            "silent" => {
                // A motor whose replies are lost still takes its commands: its own position hold.
                assert_eq!(a.category.as_deref(), Some("SS2"), "{kind}: a brakeless arm's default is the hold");
                assert_eq!(a.holding["joint"], 4, "{kind}: {a:?}");
                assert_eq!(a.holding["affected_drive"], "position hold", "{kind}: {a:?}");
                assert_held(scenario, &kind, &a);
            }
            "stale" => {
                // A repeated reply has no counter to tell it (`docs/damiao.md`): no stop, and the
                // law, on the repeated state, keeps the arm up.
                assert_eq!(a.category, None, "{kind}: {a:?}");
                assert_held(scenario, &kind, &a);
            }
            _ => {
                // The motor's own sensor is what failed: its loop cannot hold (NaN: no reply and no
                // torque; ±1e6: its gravity feedforward alone, no gains), and with no brake its joint
                // falls: the figure only.
                assert!(a.category.is_some(), "{kind}: found: {a:?}");
            }
        }
    }
}

#[test]
fn the_cia402_arm_stops_then_brakes_by_default_and_holds_under_ss2() {
    let scenario = "cia402-classic-damped";
    for (kind, a) in every_fault(scenario, &["silent", "stale", "sensor-nan", "sensor-extreme"], "") {
        if kind == "stale" {
            // A repeated TPDO has no counter to tell it (`docs/cia402.md`): no stop.
            assert_eq!(a.category, None, "{kind}: {a:?}");
        } else {
            assert_eq!(a.category.as_deref(), Some("SS1"), "{kind}: an arm with brakes: SS1, then the brakes");
        }
        assert_held(scenario, &kind, &a);
    }
    let ss2 = "missing_reply = \"SS2\"\nlimit = \"SS2\"\ndrive_fault = \"SS2\"";
    for (kind, a) in every_fault(scenario, &["silent", "sensor-nan", "sensor-extreme"], ss2) {
        // The hold: the healthy drives hold the arm, the affected node alone is quick-stopped and
        // braked, and its lost heartbeat or its EMCY no longer end the hold.
        assert_eq!(a.category.as_deref(), Some("SS2"), "{kind}: {a:?}");
        assert_eq!(a.holding["joint"], 4, "{kind}: {a:?}");
        assert_eq!(a.holding["affected_drive"], "stop and brake", "{kind}: {a:?}");
        assert_held(scenario, &kind, &a);
    }
}

#[test]
fn a_stop_category_that_does_not_exist_or_an_emergency_hold_is_refused() {
    let base = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").unwrap();
    for (stop, field) in [
        ("missing_reply = \"SS3\"", "stop.missing_reply"),
        ("emergency_stop_input = \"SS2\"", "stop.emergency_stop_input"),
    ] {
        let e = Scenario::parse(&format!("{base}\n[stop]\n{stop}\n"), None).unwrap_err();
        assert!(e.to_string().contains(field), "{stop}: {e}");
    }
}
