//! Stops under gravity (docs/runtime.md, "Stop categories"): with one drive silent, the safe stop
//! (SS1) drops the default arm; the hold (SS2) keeps its tool where it was.

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::LoadScenario as _;

/// `paper-sim2-fd-1khz` with gravity, drive 4 silent from 1 s, `[stop] missing_reply = category`.
fn silent_drive_under_gravity(category: &str) -> Scenario {
    let text = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").expect("built in");
    let text = text.replace("gravity = [0.0, 0.0, 0.0]", "gravity = [0.0, 0.0, -9.81]");
    let cut = text.find("[[force]]").unwrap_or(text.len());
    let text = format!(
        "{}[[fault]]\nkind = \"silent\"\nt_s = 1.0\nnode = 4\n[stop]\nmissing_reply = \"{category}\"\n",
        &text[..cut]
    );
    Scenario::parse(&text, None).expect("the scenario loads")
}

/// The tool's displacement (m) 1 s and 4 s after t = 1 s, the stop's category, and the stop reason.
fn sag(category: &str) -> (f64, f64, Option<String>, Option<String>) {
    let s = silent_drive_under_gravity(category);
    let out = std::env::temp_dir().join(format!("armbus-stops-{category}-{}", std::process::id()));
    let chain = armbus_sim::runs::scenario_arm(&s).expect("the arm");
    armbus_sim::runs::demo::run::<7>(&armbus_sim::profiles::Registry, &s, &chain, "gauss", &out, false)
        .expect("the run");
    let dir = out.join(&s.name).join("gauss");
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> =
        csv.lines().skip(1).map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect()).collect();
    let at = |t: f64| {
        rows.iter().min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs())).map(|r| [r[1], r[2], r[3]]).unwrap()
    };
    let p0 = at(1.0);
    let dist = |p: [f64; 3]| ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let runtime = &summary["runtime"];
    let name = |k: &str| runtime[k].as_str().map(str::to_string);
    let r = (dist(at(2.0)), dist(at(5.0)), name("stop_category"), name("stop_reason"));
    let _ = std::fs::remove_dir_all(&out);
    r
}

#[test]
fn the_hold_keeps_a_brakeless_arm_up_where_the_safe_stop_drops_it() {
    let (ss1_1s, ss1_4s, ss1_category, ss1_reason) = sag("SS1");
    let (ss2_1s, ss2_4s, ss2_category, ss2_reason) = sag("SS2");
    eprintln!(
        "drive 4 silent under gravity: SS1 {:.1} / {:.1} mm, SS2 {:.3} / {:.3} mm 1 s / 4 s after ({ss2_reason:?})",
        ss1_1s * 1e3,
        ss1_4s * 1e3,
        ss2_1s * 1e3,
        ss2_4s * 1e3
    );
    assert_eq!(ss1_category.as_deref(), Some("SS1"));
    assert_eq!(ss2_category.as_deref(), Some("SS2"));
    assert_eq!(ss1_reason, ss2_reason, "the same fault found the same way");
    assert!(ss1_1s > 0.1, "the safe stop's damping alone lets the arm fall: {ss1_1s} m");
    assert!(ss2_1s < 0.005 && ss2_4s < 0.005, "the hold keeps the tool within 5 mm: {ss2_1s} m, {ss2_4s} m");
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
