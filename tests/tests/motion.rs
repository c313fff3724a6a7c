//! The reference generator against Ruckig (docs/motion.md): every case of
//! `tests/motion/ruckig_cases.json` (written by `tools/ruckig/cases.py` with the PyPI `ruckig`)
//! planned by the firmware's `motion::sync::plan_synchronised`.
//!
//! * rest to rest (single axis, synchronised 3 and 7 axes): the duration within 1e-6 relative of
//!   Ruckig's, and every axis exactly that long;
//! * from moving states (to rest, or arriving with a velocity): no sample above a limit (each
//!   profile sampled at 20 000 points and at its phase boundaries, 1e-9 relative slack), the end
//!   at the target, and the duration within 5 % of Ruckig's.

use armbus_firmware::motion::profile::{Limits, Profile, State};
use armbus_firmware::motion::sync::{plan_synchronised, AxisTarget};
use serde_json::Value;

/// One case: its kind, axes `[p0, v0, a0, pf, vf, vmax, amax, jmax]` and Ruckig's duration.
struct Case {
    kind: String,
    axes: Vec<[f64; 8]>,
    ruckig_s: f64,
}

fn cases() -> Vec<Case> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/motion/ruckig_cases.json");
    let text = std::fs::read_to_string(path).expect("tests/motion/ruckig_cases.json");
    let v: Value = serde_json::from_str(&text).expect("JSON");
    let cols: Vec<&str> = v["axis_columns"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert_eq!(cols, ["p0", "v0", "a0", "pf", "vf", "vmax", "amax", "jmax"]);
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| Case {
            kind: c["kind"].as_str().unwrap().to_string(),
            axes: c["axes"]
                .as_array()
                .unwrap()
                .iter()
                .map(|a| {
                    let a = a.as_array().unwrap();
                    core::array::from_fn(|i| a[i].as_f64().unwrap())
                })
                .collect(),
            ruckig_s: c["ruckig_duration_s"].as_f64().unwrap(),
        })
        .collect()
}

/// Plans a case: the profiles and the move's duration.
fn plan_case(c: &Case) -> (Vec<Profile<f64>>, Vec<Limits<f64>>, f64) {
    let starts: Vec<_> = c.axes.iter().map(|a| State { position: a[0], velocity: a[1], acceleration: a[2] }).collect();
    let targets: Vec<_> = c.axes.iter().map(|a| AxisTarget { position: a[3], velocity: a[4] }).collect();
    let limits: Vec<_> = c.axes.iter().map(|a| Limits { velocity: a[5], acceleration: a[6], jerk: a[7] }).collect();
    let mut out = vec![Profile::rest(0.0); c.axes.len()];
    let d = plan_synchronised(&starts, &targets, &limits, &mut out).unwrap_or_else(|e| panic!("{e:?}: {:?}", c.axes));
    (out, limits, d)
}

/// The largest value over the limit, relative (≤ 0 within), sampling `p` finely and at its phase
/// boundaries (just before and after each).
fn worst_excess(p: &Profile<f64>, l: &Limits<f64>) -> f64 {
    let t_end = p.duration_s();
    let mut times: Vec<f64> = (0..=20_000).map(|i| t_end * i as f64 / 20_000.0).collect();
    let mut t0 = 0.0;
    for ph in p.phases() {
        t0 += ph.duration_s;
        times.extend([t0 * (1.0 - 1e-12), t0, t0 * (1.0 + 1e-12)]);
    }
    let mut worst = f64::NEG_INFINITY;
    for t in times {
        let s = p.at(t);
        worst = worst
            .max(s.velocity.abs() / l.velocity - 1.0)
            .max(s.acceleration.abs() / l.acceleration - 1.0)
            .max(s.jerk.abs() / l.jerk - 1.0);
    }
    worst
}

#[test]
fn rest_to_rest_durations_equal_ruckig() {
    let all = cases();
    let rest: Vec<_> = all.iter().filter(|c| c.kind == "rest").collect();
    assert!(rest.len() >= 1000, "{} rest-to-rest cases", rest.len());
    let mut worst = 0.0f64;
    for c in &rest {
        let (profiles, limits, d) = plan_case(c);
        let rel = (d - c.ruckig_s).abs() / c.ruckig_s;
        worst = worst.max(rel);
        assert!(rel <= 1e-6, "duration {d} vs ruckig {} ({rel:e}): {:?}", c.ruckig_s, c.axes);
        for ((p, l), a) in profiles.iter().zip(&limits).zip(&c.axes) {
            assert!((p.duration_s() - d).abs() <= 1e-12 * d, "axis not synchronised: {:?}", c.axes);
            assert!(worst_excess(p, l) <= 1e-9, "limit exceeded: {a:?}");
            let end = p.at(d);
            assert!((end.position - a[3]).abs() <= 1e-9 * (1.0 + a[3].abs()));
        }
    }
    println!("rest to rest: {} cases, max relative duration error {worst:.3e}", rest.len());
}

#[test]
fn moving_states_stay_within_limits_near_ruckig() {
    let all = cases();
    let moving: Vec<_> = all.iter().filter(|c| c.kind == "moving").collect();
    assert!(moving.len() >= 300, "{} moving cases", moving.len());
    let (mut worst_rel, mut worst_excess_seen, mut mean) = (0.0f64, f64::NEG_INFINITY, 0.0);
    for c in &moving {
        let (profiles, limits, d) = plan_case(c);
        let rel = (d - c.ruckig_s) / c.ruckig_s;
        worst_rel = worst_rel.max(rel.abs());
        mean += rel.abs() / moving.len() as f64;
        assert!(rel.abs() <= 0.05, "duration {d} vs ruckig {} ({:+.2} %): {:?}", c.ruckig_s, 100.0 * rel, c.axes);
        for ((p, l), a) in profiles.iter().zip(&limits).zip(&c.axes) {
            let end = p.at(p.duration_s());
            assert!((end.position - a[3]).abs() <= 1e-9 * (1.0 + a[3].abs()) && (end.velocity - a[4]).abs() <= 1e-12);
            let e = worst_excess(p, l);
            worst_excess_seen = worst_excess_seen.max(e);
            assert!(e <= 1e-9, "limit exceeded by {e:e}: {:?}", c.axes);
        }
    }
    println!(
        "moving: {} cases, max relative duration difference {worst_rel:.3e}, mean {mean:.3e}, worst excess over a limit {worst_excess_seen:.3e}",
        moving.len()
    );
}
