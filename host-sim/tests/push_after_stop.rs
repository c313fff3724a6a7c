//! A push that continues after the stop (issue 38; docs/runtime.md, "Stop categories"): on the
//! default arm without gravity (`paper-sim2-fd-1khz`, drive-local damping), drive 4 falls silent
//! at 1 s and a 20 N push up at the tool starts with it and lasts 1 s. Under SS1 only the drives'
//! safe damping resists it; under SS2 the hold's stiffness does: the tool moves less than 20 mm.
//! Lockstep on the in-process bus, simulated time only.

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::native::rig::{rig_for, Rig};
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::rig::ScenarioRig;

/// The fault, and the push's start, s after the first operational cycle.
const FAULT_S: f64 = 1.0;
/// How long the push lasts, s.
const PUSH_S: f64 = 1.0;

/// The scenario with `[stop]` `category` for every class of stop a drive can cause (SS1
/// everywhere: the master writes no safe-state hold, the drives' safe state damps only).
fn scenario(category: &str) -> Scenario {
    let text = armbus_sim::profiles::built_in_text("paper-sim2-fd-1khz").expect("built in");
    let cut = text.find("[[force]]").unwrap_or(text.len());
    let text = format!(
        "{}[[force]]\nkind = \"impulse\"\nt_s = {FAULT_S}\nduration_s = {PUSH_S}\nwrench = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]\n\
         [[fault]]\nkind = \"silent\"\nt_s = {FAULT_S}\nnode = 4\n[stop]\nmissing_reply = \"{category}\"\nlimit = \"{category}\"\ndrive_fault = \"{category}\"\nlaw = \"{category}\"\n",
        &text[..cut]
    );
    Scenario::parse(&text, None).expect("the scenario loads")
}

/// The tool's position, m.
fn tool_m(rig: &Rig<7>) -> nalgebra::Vector3<f64> {
    armbus_firmware::kinematics::tool_pose(&rig.sim.plant.model, &rig.sim.plant.q_rad).0
}

/// The largest distance of the tool from where it was when the push began, over the push, m; and
/// the master's stop category and reason at its end.
fn pushed(category: &str) -> (f64, Option<String>, Option<String>) {
    let s = scenario(category);
    let chain = armbus_sim::runs::scenario_arm(&s).expect("the arm");
    let mut rig = rig_for::<7>(&s, &chain, "gauss").expect("the rig");
    rig.sim.recorder = None;
    for _ in 0..10_000 {
        if !rig.braked() {
            break;
        }
        rig.step().expect("bring-up");
    }
    let t0 = rig.t0_us().expect("operational");
    let (start, end) = (t0 + (FAULT_S * 1e6) as u64, t0 + ((FAULT_S + PUSH_S) * 1e6) as u64);
    while rig.t_us() < start {
        rig.step().expect("the run");
    }
    let p0 = tool_m(&rig);
    let mut moved = 0.0_f64;
    while rig.t_us() < end {
        rig.step().expect("the run");
        moved = moved.max((tool_m(&rig) - p0).norm());
    }
    let runtime = rig.runtime_json();
    let name = |k: &str| runtime[k].as_str().map(str::to_string);
    (moved, name("stop_category"), name("stop_reason"))
}

#[test]
fn the_safe_stops_damping_alone_gives_way_to_a_push_that_continues() {
    let (moved_m, category, reason) = pushed("SS1");
    eprintln!("20 N for {PUSH_S} s from the stop, no gravity, SS1: {:.1} mm ({reason:?})", moved_m * 1e3);
    assert_eq!(category.as_deref(), Some("SS1"));
    assert!(moved_m > 0.1, "the safe stop's damping alone gives way: {moved_m} m");
}

/// Issue 38's goal: the hold's stiffness (`K = ω² M`, ω = 60 rad/s) keeps the pushed tool
/// within 20 mm (13.6 mm measured).
#[test]
fn the_hold_resists_a_push_that_continues_after_the_stop() {
    let (moved_m, category, reason) = pushed("SS2");
    eprintln!("20 N for {PUSH_S} s from the stop, no gravity, SS2: {:.2} mm ({reason:?})", moved_m * 1e3);
    assert_eq!(category.as_deref(), Some("SS2"), "still holding at the push's end: {reason:?}");
    assert!(moved_m < 0.020, "the hold keeps the pushed tool within 20 mm: {moved_m} m");
}
