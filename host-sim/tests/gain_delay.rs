//! The exact gain check with a command delay beyond whole periods (`armbus gains
//! --extra-delay-us`, `docs/control.md`): what a real-time loop adds between a sample and its
//! command taking effect.

use armbus_sim::formats::scenario::Scenario;
use armbus_sim::profiles::built_in_text;
use armbus_sim::profiles::LoadScenario as _;
use armbus_sim::reports::inspect::{gains_report_with, GainOverrides};
use armbus_sim::rig::assemble::builtin_chain;

/// Each law's (spectral radius, stable) with `extra_us` (and `delay_periods` if given).
fn check(s: &Scenario, delay_periods: Option<u8>, extra_us: Option<f64>) -> Vec<(f64, bool)> {
    let o = GainOverrides { extra_delay_us: extra_us, ..Default::default() };
    let r = gains_report_with::<7>(s, &builtin_chain(), None, delay_periods, &o).unwrap();
    r["laws"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| (l["spectral_radius"].as_f64().unwrap(), l["stable"].as_bool().unwrap()))
        .collect()
}

fn scenario(name: &str, edit: impl Fn(String) -> String) -> Scenario {
    Scenario::parse(&edit(built_in_text(name).unwrap().to_string()), None).unwrap()
}

#[test]
fn no_extra_delay_is_the_whole_period_model_and_the_delay_grows_into_the_next_period() {
    let s = scenario("cia402-classic", |t| t);
    assert_eq!(check(&s, None, Some(0.0)), check(&s, None, None));
    // One period less a microsecond of extra delay is (nearly) two whole periods.
    let period_us = f64::from(s.control.period_us);
    let near = check(&s, None, Some(period_us - 1.0));
    let two = check(&s, Some(2), None);
    for ((a, _), (b, _)) in near.iter().zip(&two) {
        assert!((a - b).abs() < 2e-3, "{a} against {b}");
    }
}

/// cia402-classic once had the full Cartesian damping of bus-classic-500hz (gain margin 1.26 at
/// one period's delay), and a real-time run of it went unstable in the wrist: the check with the
/// real-time loop's extra delay refuses it, and keeps the shipped gains (margin 2.48) and the
/// damping path (the drives damp in their own loop).
#[test]
fn the_check_refuses_what_a_real_time_loop_cannot_carry() {
    let full = scenario("cia402-classic", |t| {
        t.replace("B = [40.0, 40.0, 40.0, 0.25, 0.25, 0.25]", "B = [80.0, 80.0, 80.0, 0.5, 0.5, 0.5]")
    });
    assert!(check(&full, None, None).iter().all(|l| l.1), "stable at one period");
    let late = check(&full, None, Some(2000.0));
    assert!(late.iter().all(|l| !l.1 && l.0 > 1.0), "{late:?}");
    let shipped = scenario("cia402-classic", |t| t);
    assert!(check(&shipped, None, Some(2000.0)).iter().all(|l| l.1));
    let damped = scenario("cia402-classic-damped", |t| t);
    assert!(check(&damped, None, Some(1500.0)).iter().all(|l| l.1));
}

#[test]
fn an_extra_delay_out_of_range_is_refused() {
    let s = scenario("cia402-classic", |t| t);
    for bad in [-1.0, f64::NAN, f64::INFINITY, 1e9] {
        let o = GainOverrides { extra_delay_us: Some(bad), ..Default::default() };
        let e = gains_report_with::<7>(&s, &builtin_chain(), None, None, &o).unwrap_err();
        assert!(e.to_string().contains("--extra-delay-us"), "{bad}: {e}");
    }
}
