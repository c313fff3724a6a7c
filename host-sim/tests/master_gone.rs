//! The master gone under gravity (docs/protocol.md §6.3, docs/runtime.md "Stop categories"): the
//! default arm on native drives, every frame of the master lost from t = 1 s (`kind =
//! "master-silent"`, as when its process dies). The drives' watchdogs fire and their safe states
//! take over: with the hold the master configured at bring-up (its stop policy holds the arm,
//! SS2, the default of a brakeless arm) they keep the tool up; with damping only (`[stop]` SS1
//! everywhere) the arm sinks.
//! Lockstep on the virtual clock.

mod common;

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::LoadScenario as _;
use common::{out_dir, summary, Csv};

/// A `[stop]` table of SS1 for every class of stop a drive can cause: the drives damp only.
const SS1: &str = "[stop]\nmissing_reply = \"SS1\"\nlimit = \"SS1\"\ndrive_fault = \"SS1\"\nlaw = \"SS1\"\n";

/// When the master's frames stop, s.
const GONE_S: f64 = 1.0;

/// `paper-sim2-fd-1khz` with gravity and without its push, 11.5 s long, the master silent from
/// [`GONE_S`], with `stop` as its `[stop]` table (empty: none, the arm's default).
fn master_gone_under_gravity(stop: &str) -> Scenario {
    let text = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").expect("built in");
    let text = text.replace("gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, 0.0, -9.81]");
    let text = text.replace("duration_s = 5.0", "duration_s = 11.5");
    let cut = text.find("[[force]]").unwrap_or(text.len());
    let text = format!("{}[[fault]]\nkind = \"master-silent\"\nt_s = {GONE_S}\n{stop}", &text[..cut]);
    Scenario::parse(&text, None).expect("the scenario loads")
}

/// The tool's distance (m) from where it was at [`GONE_S`], 1 s and 10 s later, and the run's
/// summary.
fn displacement(stop: &str, tag: &str) -> (f64, f64, serde_json::Value) {
    let s = master_gone_under_gravity(stop);
    let out = out_dir(&format!("master-gone-{tag}"));
    let chain = armbus_sim::runs::scenario_arm(&s).expect("the arm");
    armbus_sim::runs::demo::run::<7>(&armbus_sim::profiles::Registry, &s, &chain, "gauss", &out, false)
        .expect("the run");
    let dir = out.join(&s.name).join("gauss");
    let csv = Csv::read(&dir.join("trajectory.csv"));
    let from = |t: f64| ["x", "y", "z"].iter().map(|k| (csv.at(k, t) - csv.at(k, GONE_S)).powi(2)).sum::<f64>().sqrt();
    let r = (from(GONE_S + 1.0), from(GONE_S + 10.0), summary(&dir));
    let _ = std::fs::remove_dir_all(&out);
    r
}

#[test]
fn with_the_master_gone_the_drives_hold_the_tool_within_10_mm_for_10_s() {
    let hold = "[stop]\nmissing_reply = \"SS2\"\nlimit = \"SS2\"\ndrive_fault = \"SS2\"\n";
    let (hold_1s, hold_10s, hold_summary) = displacement(hold, "ss2");
    let (damp_1s, damp_10s, _) = displacement(SS1, "ss1");
    let (default_1s, default_10s, _) = displacement("", "default");
    eprintln!(
        "master silent from {GONE_S} s under gravity: drives' hold {:.3} / {:.3} mm, damping only {:.1} / {:.1} mm, \
         1 s / 10 s after",
        hold_1s * 1e3,
        hold_10s * 1e3,
        damp_1s * 1e3,
        damp_10s * 1e3
    );
    assert!(
        hold_1s < 0.010 && hold_10s < 0.010,
        "the drives' hold keeps the tool within 10 mm: {hold_1s} m, {hold_10s} m"
    );
    assert!(damp_1s > 0.1, "damping alone lets the arm fall: {damp_1s} m");
    assert!(
        default_1s < 0.010 && default_10s < 0.010,
        "a brakeless arm's default policy is SS2, so its drives hold: {default_1s} m, {default_10s} m"
    );
    // The master saw its drives go quiet (their replies stop with its SYNCs): it stopped too.
    assert!(hold_summary["runtime"]["stop_reason"].is_string(), "{}", hold_summary["runtime"]);
}

#[test]
fn the_hold_is_written_and_read_back_only_when_the_stop_policy_holds() {
    use armbus_firmware::runtime::Phase;
    use armbus_protocol::params::{ParamId, ParamValue};
    for (stop, holds) in [("[stop]\nmissing_reply = \"SS2\"\n", true), ("", true), (SS1, false)] {
        let s = master_gone_under_gravity(stop);
        let chain = armbus_sim::runs::scenario_arm(&s).expect("the arm");
        let mut r = armbus_sim::profiles::native::rig::rig_for::<7>(&s, &chain, "gauss").expect("the rig");
        let (d, hold) = (r.master.safe_damping(), r.master.safe_hold());
        assert_eq!(hold.is_some(), holds, "{stop:?}");
        while r.master.phase() != Phase::Operational {
            r.step().unwrap();
            assert!(r.t_us() < 1_000_000, "brought up within a second");
        }
        let (k, window) = hold.unwrap_or(([0.0; 7], 0.0));
        if holds {
            eprintln!("safe stiffness at the start pose, N·m/rad: {k:?}; standstill window {window} rad");
            assert_eq!(window, 0.05);
            // The stiffness for which the written damping is critical: ω = d / (2 M) = 50 rad/s.
            for (j, (kj, dj)) in k.iter().zip(d).enumerate() {
                let omega = 2.0 * f64::from(*kj) / f64::from(dj);
                assert!((omega - 50.0).abs() < 0.5, "joint {}: k {kj}, d {dj}: ω {omega}", j + 1);
            }
        }
        for (drive, kj) in r.sim.drives.iter().zip(k) {
            assert_eq!(drive.params().get(ParamId::SafeStiffness), ParamValue::F32(kj));
            assert_eq!(drive.params().get(ParamId::StandstillWindow), ParamValue::F32(window));
        }
    }
}
