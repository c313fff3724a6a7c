//! `armbus dynamics` and `armbus gains`: looking at a model and a set of gains before the arm moves.
//!
//! `armbus dynamics --json` keys (stable): `tip_position` (3), `tip_rotation` (3×3 row-major), `M`
//! (N×N), `C_qd` (N), `g` (N), `J` (6×N, linear rows first, world-aligned axes at the tip), `Jdot_qd`
//! (6), `Lambda` (6×6, or `null` when M is not positive definite or J has lost rank), all nested
//! arrays of numbers in SI units; also `joints` (names), `tip` (frame name), `errors` (strings).

use std::fmt::Write as _;

use armbus_firmware::dynamics::{crba, TaskInertia};
use armbus_firmware::kinematics::{forward_kinematics, jacobian, jdot_qd, Data};
use armbus_firmware::law::{Controller, Gains};
use armbus_firmware::linalg::Cholesky;
use armbus_firmware::stability::{check_gains_delayed, GainReport, Space, Verdict};
use armbus_protocol::BusKind;
use nalgebra::{SMatrix, SVector, Vector3};
use serde_json::{json, Value};

use crate::formats::scenario::{law, DriveRule, Scenario, ScenarioError};
use crate::formats::urdf::Chain;
use crate::Error;

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Value {
    Value::Array((0..R).map(|i| Value::Array((0..C).map(|j| json!(m[(i, j)])).collect())).collect())
}

fn vecj<const R: usize>(v: &SVector<f64, R>) -> Value {
    Value::Array(v.iter().map(|x| json!(x)).collect())
}

/// The `armbus dynamics` report at `(q, q̇)` for gravity `gravity`.
pub fn dynamics_report<const N: usize>(
    chain: &Chain,
    gravity: Vector3<f64>,
    q: &[f64],
    qd: &[f64],
) -> Result<Value, Error> {
    let model = chain.model::<N>(gravity)?;
    let q = SVector::<f64, N>::from_column_slice(q);
    let qd = SVector::<f64, N>::from_column_slice(qd);
    let mut d = Data::<f64, N>::default();
    forward_kinematics(&model, &mut d, &q);
    let j = jacobian(&d);
    let m = crba(&model, &d);
    let cqd = armbus_firmware::dynamics::coriolis(&model, &d, &qd);
    let g = armbus_firmware::dynamics::gravity(&model, &d);
    let mut errors = Vec::new();
    let lambda = match Cholesky::new(&m) {
        Ok(c) => match TaskInertia::new(&c, &j).lambda() {
            Ok(l) => rows(&l),
            Err(_) => {
                errors.push("J has lost rank here: Λ = (J M⁻¹ Jᵀ)⁻¹ does not exist".to_string());
                Value::Null
            }
        },
        Err(e) => {
            errors.push(format!(
                "M is not positive definite here (Cholesky pivot {} of joint {}): M⁻¹, Λ and forward dynamics do not exist",
                e.pivot,
                chain.joint_names.get(e.pivot).map(String::as_str).unwrap_or("?")
            ));
            Value::Null
        }
    };
    Ok(json!({
        "joints": chain.joint_names,
        "tip": chain.tip,
        "q": vecj(&q),
        "qd": vecj(&qd),
        "gravity": [gravity.x, gravity.y, gravity.z],
        "tip_position": vecj(&d.tip_m),
        "tip_rotation": rows(&d.tip_rotation),
        "M": rows(&m),
        "C_qd": vecj(&cqd),
        "g": vecj(&g),
        "J": rows(&j),
        "Jdot_qd": vecj(&jdot_qd(&d, &qd)),
        "Lambda": lambda,
        "errors": errors,
    }))
}

fn fmt_matrix(out: &mut String, name: &str, v: &Value) {
    let _ = writeln!(out, "{name}:");
    match v {
        Value::Array(r) if r.first().is_some_and(|x| x.is_array()) => {
            for row in r {
                let cells: Vec<String> = row
                    .as_array()
                    .map(|c| c.iter().map(|x| format!("{:>12.6}", x.as_f64().unwrap_or(f64::NAN))).collect())
                    .unwrap_or_default();
                let _ = writeln!(out, "  {}", cells.join(" "));
            }
        }
        Value::Array(c) => {
            let cells: Vec<String> = c.iter().map(|x| format!("{:>12.6}", x.as_f64().unwrap_or(f64::NAN))).collect();
            let _ = writeln!(out, "  {}", cells.join(" "));
        }
        _ => {
            let _ = writeln!(out, "  (none)");
        }
    }
}

/// The report as text.
pub fn dynamics_text(r: &Value) -> String {
    let mut out = String::new();
    let names: Vec<&str> =
        r["joints"].as_array().map(|a| a.iter().filter_map(|x| x.as_str()).collect()).unwrap_or_default();
    let _ = writeln!(out, "joints: {}   tip frame: {}", names.join(" "), r["tip"].as_str().unwrap_or("?"));
    for (key, label) in [
        ("tip_position", "tip position, m"),
        ("tip_rotation", "tip rotation"),
        ("M", "M, kg·m²"),
        ("C_qd", "C q̇, N·m"),
        ("g", "g, N·m"),
        ("J", "J (rows vx vy vz wx wy wz)"),
        ("Jdot_qd", "J̇ q̇ (m/s², rad/s²)"),
        ("Lambda", "Λ (kg, kg·m, kg·m²)"),
    ] {
        fmt_matrix(&mut out, label, &r[key]);
    }
    if let Some(errs) = r["errors"].as_array() {
        for e in errs {
            let _ = writeln!(out, "note: {}", e.as_str().unwrap_or(""));
        }
    }
    out
}

/// `armbus gains`: the gain check of every law of a scenario at its period (or `period_us`).
pub fn gains_report<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    period_us: Option<u32>,
    delay_periods: Option<u8>,
) -> Result<Value, Error> {
    gains_report_with::<N>(scenario, chain, period_us, delay_periods, &GainOverrides::default())
}

/// What `armbus gains` may set instead of the scenario's `[drive]`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GainOverrides {
    /// `--local-damping on|off`.
    pub local_damping: Option<bool>,
    /// `--local-loop-hz`.
    pub local_loop_hz: Option<u32>,
    /// `--damping-fraction`.
    pub damping_fraction: Option<f64>,
    /// `--extra-delay-us`: delay beyond the whole periods, µs (the exact model's; the modal check
    /// takes whole periods only).
    pub extra_delay_us: Option<f64>,
}

/// The drives' loops of a scenario for the exact model, with `o` over its `[drive]`.
pub fn drive_loop(scenario: &Scenario, o: &GainOverrides) -> crate::reports::discrete::DriveLoop {
    let d = &scenario.drive;
    let rule = scenario.bus.rules().drive;
    if let DriveRule::MotorKd { kd_max, .. } = rule {
        // The motors' kd is the drive-local damping, clamped at KD_MAX (the remainder stays in the
        // bus loop); their loop at its own rate.
        return crate::reports::discrete::DriveLoop {
            local_damping: o.local_damping.unwrap_or(true),
            local_loop_hz: f64::from(o.local_loop_hz.unwrap_or(scenario.motor_loop_hz())),
            damping_fraction: o.damping_fraction.unwrap_or(d.damping_fraction),
            damping_max: kd_max(),
            encoder_counts_per_rev: 0,
            velocity_filter_hz: 0.0,
            torque_lag_s: 0.0,
            fixed_at_start: false,
        };
    }
    if matches!(rule, DriveRule::GainAtBringUp { .. }) {
        // The damping path: CSV, the drives' velocity gain (0x2000) fixed at bring-up from the
        // law's diagonal at the start pose; their loop at its own rate, the exact speed.
        return crate::reports::discrete::DriveLoop {
            local_damping: o.local_damping.unwrap_or(d.local_damping),
            local_loop_hz: f64::from(o.local_loop_hz.unwrap_or(scenario.motor_loop_hz())),
            damping_fraction: o.damping_fraction.unwrap_or(d.damping_fraction),
            damping_max: f64::from(u32::MAX) * 1e-6,
            fixed_at_start: true,
            ..Default::default()
        };
    }
    crate::reports::discrete::DriveLoop {
        local_damping: o.local_damping.unwrap_or(d.local_damping),
        local_loop_hz: f64::from(o.local_loop_hz.unwrap_or(if d.local_loop_hz > 0 { d.local_loop_hz } else { 20_000 })),
        damping_fraction: o.damping_fraction.unwrap_or(d.damping_fraction),
        damping_max: d.damping_max_nm_s_rad.unwrap_or(1000.0),
        encoder_counts_per_rev: d.encoder_counts_per_rev,
        velocity_filter_hz: d.velocity_filter_hz,
        torque_lag_s: d.torque_lag_s,
        fixed_at_start: false,
    }
}

/// The exact model's largest spectral radius over `configs`, the command delayed by `delay_s`.
fn exact_radius<const N: usize>(
    controller: &Controller<f64, N>,
    configs: &[SVector<f64, N>],
    period_s: f64,
    delay_s: f64,
    drive: &crate::reports::discrete::DriveLoop,
    layout: Option<&armbus_protocol::Layout>,
) -> Result<f64, Error> {
    let mut worst = 0.0f64;
    let Some(start) = configs.first() else { return Ok(worst) };
    for q in configs {
        let delay = delay_s / period_s;
        let r = crate::reports::discrete::check_at_fixed(controller, q, period_s, delay, drive, layout, start)
            .map_err(|e| ScenarioError { field: "start".into(), reason: format!("gain check impossible: {e}") })?;
        worst = worst.max(r.spectral_radius);
    }
    Ok(worst)
}

/// The largest `x` in `(lo, hi]` with `stable(x)`, by bisection (assuming stability below the edge
/// found); `lo` if none, `hi` if `hi` is stable.
fn bisect(lo: f64, hi: f64, mut stable: impl FnMut(f64) -> bool) -> f64 {
    if stable(hi) {
        return hi;
    }
    let (mut a, mut b) = (lo, hi);
    for _ in 0..24 {
        let m = 0.5 * (a + b);
        if stable(m) {
            a = m;
        } else {
            b = m;
        }
    }
    a
}

/// `armbus gains` with the drives' loops of `o` over the scenario's.
///
/// # Errors
/// As [`gains_report`].
pub fn gains_report_with<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    period_us: Option<u32>,
    delay_periods: Option<u8>,
    o: &GainOverrides,
) -> Result<Value, Error> {
    let gravity = scenario.gravity_m_s2();
    let model = chain.model::<N>(gravity).map_err(|e| ScenarioError { field: "arm".into(), reason: e.to_string() })?;
    let gains: Gains<f64, N> = scenario.gains::<N>()?;
    let configs = scenario.configurations::<N>()?;
    if let Some(q0) = configs.first() {
        crate::rig::assemble::check_against_arm(scenario, &model, q0)?;
    }
    if let Some(p) = period_us {
        let (lo, hi) = crate::formats::scenario::limits::period_range_us();
        if !(lo..=hi).contains(&p) {
            return Err(Error::invalid(
                "--period-us",
                format!("{p} µs: a drive accepts {lo}..={hi} µs (parameter control_period)"),
            ));
        }
    }
    let period_s = period_us
        .map(|p| armbus_firmware::period::Period::from_us(p).seconds_f64())
        .unwrap_or_else(|| scenario.period_s());
    let delay = delay_periods.unwrap_or(scenario.delay_periods());
    if delay > 3 {
        return Err(Error::invalid("--delay-periods", "must be 0..=3 (a scenario's runtime: 0 or 1)"));
    }
    let extra_us = o.extra_delay_us.unwrap_or(0.0);
    let max = crate::reports::discrete::MAX_DELAY_PERIODS - f64::from(delay);
    if !(extra_us.is_finite() && extra_us >= 0.0 && extra_us * 1e-6 <= max * period_s) {
        return Err(Error::invalid(
            "--extra-delay-us",
            format!("{extra_us} µs: must be 0..={:.0} µs ({max} periods) at this period", max * period_s * 1e6),
        ));
    }
    // From the sample to the command taking effect, s (the exact model's; the modal check below
    // counts the whole period only).
    let delay_s = f64::from(delay) * period_s + extra_us * 1e-6;
    let mut laws = Vec::new();
    for name in &scenario.control.laws {
        let l = law::<N>(name).ok_or_else(|| ScenarioError { field: "control.laws".into(), reason: name.clone() })?;
        let r: GainReport<f64> = check_gains_delayed(&model, &l, &gains, period_s, delay >= 1, configs.iter())
            .map_err(|e| ScenarioError { field: "start".into(), reason: format!("gain check impossible: {e:?}") })?;
        let space = |s: Space| if s == Space::Task { "task" } else { "null" };
        // The exact discrete-time model of the loop as it runs: its verdict. With the drives' loops
        // on, the largest period, gain scale and damping fraction come from it by bisection; off,
        // the modal bounds stand (they are exact there for 7 joints and isotropic gains).
        let drive = drive_loop(scenario, o);
        let controller = Controller::new(model, l, gains);
        let layout = if drive.local_damping && matches!(scenario.bus.rules().drive, DriveRule::Written) {
            let kind = if scenario.bus.kind == "classic" { BusKind::Classic } else { BusKind::Fd { brs: true } };
            // The layout the rig runs (the codes' quantisation is part of the loop).
            Some(crate::rig::assemble::damped_layout_for_kind(N, kind)?)
        } else {
            None
        };
        let rho = exact_radius(&controller, &configs, period_s, delay_s, &drive, layout.as_ref())?;
        let stable = rho < 1.0;
        // At another period the delay keeps its whole periods and its extra time.
        let radius_with = |c: &Controller<f64, N>, t: f64, d: &crate::reports::discrete::DriveLoop| {
            let delay_t = f64::from(delay) * t + extra_us * 1e-6;
            exact_radius(c, &configs, t, delay_t, d, layout.as_ref()).map(|r| r < 1.0).unwrap_or(false)
        };
        // With an extra delay the modal bounds (whole periods only) do not hold: bisection too.
        let (max_gain_scale, max_period_s, max_fraction) = if drive.local_damping || extra_us > 0.0 {
            let scaled = |k: f64| {
                let mut c = controller;
                c.gains.stiffness *= k;
                c.gains.damping *= k;
                c.gains.joint_stiffness *= k;
                c.gains.joint_damping *= k;
                c
            };
            let scale = bisect(0.0, 4.0, |k| radius_with(&scaled(k), period_s, &drive));
            let tick = if drive.local_damping { 1.0 / drive.local_loop_hz } else { 1e-5 };
            let period = bisect(tick, 0.1, |t| radius_with(&controller, (t / tick).round().max(1.0) * tick, &drive));
            // Stable fractions form a band (too little leaves the bus loop too fast, too much the
            // drives' loops): the largest, from above in steps of 0.02, then refined.
            let at = |f: f64| {
                let mut d = drive;
                d.damping_fraction = f;
                radius_with(&controller, period_s, &d)
            };
            let fraction = (0..=50)
                .filter(|_| drive.local_damping)
                .map(|i| 1.0 - 0.02 * f64::from(i))
                .find(|f| at(*f))
                .map(|f| if f >= 1.0 { 1.0 } else { bisect(f, f + 0.02, at) });
            (scale, period, fraction)
        } else {
            (r.max_gain_scale, r.max_period_s, None)
        };
        let suggested = 0.9 * max_gain_scale;
        laws.push(json!({
            "law": name,
            "stable": stable,
            "spectral_radius": rho,
            "modal_spectral_radius": r.spectral_radius,
            "modal_stable": r.verdict == Verdict::Stable,
            "local_damping": drive.local_damping,
            "damping_fixed_at_start": drive.local_damping && drive.fixed_at_start,
            "local_loop_hz": drive.local_loop_hz,
            "damping_fraction": drive.damping_fraction,
            "max_damping_fraction": max_fraction,
            "worst_mode": {"space": space(r.worst.space), "damping_rate_per_s": r.worst.damping_rate,
                "stiffness_rate_per_s2": r.worst.stiffness_rate, "configuration": r.worst.configuration},
            "fastest_mode": {"space": space(r.fastest.space), "damping_rate_per_s": r.fastest.damping_rate,
                "stiffness_rate_per_s2": r.fastest.stiffness_rate, "configuration": r.fastest.configuration},
            "max_gain_scale": max_gain_scale,
            "max_period_s": max_period_s,
            "stiffness_ok": r.stiffness_ok,
            "neutral_modes": r.neutral_modes,
            "suggested_scale": suggested,
            "suggested_K_max": (gains.stiffness * suggested).amax(),
            "suggested_B_max": (gains.damping * suggested).amax(),
        }));
    }
    Ok(json!({
        "scenario": scenario.name,
        "period_s": period_s,
        "delay_periods": delay,
        "extra_delay_us": extra_us,
        "configurations": configs.len(),
        "laws": laws,
    }))
}

/// The gain report of `scenario` as text.
pub fn gains_text(r: &Value, scenario: &Scenario) -> String {
    let fixed_by = match scenario.bus.rules().drive {
        DriveRule::GainAtBringUp { mode } => mode,
        _ => "",
    };
    let mut out = String::new();
    let period = r["period_s"].as_f64().unwrap_or(0.0);
    let _ = writeln!(
        out,
        "gain check: scenario {}, period {:.1} µs ({:.0} Hz), command delay {} period(s){}, {} configuration(s)",
        r["scenario"].as_str().unwrap_or("?"),
        period * 1e6,
        1.0 / period,
        r["delay_periods"],
        match r["extra_delay_us"].as_f64() {
            Some(us) if us > 0.0 => format!(" + {us:.0} µs"),
            _ => String::new(),
        },
        r["configurations"]
    );
    for l in r["laws"].as_array().into_iter().flatten() {
        let stable = l["stable"].as_bool().unwrap_or(false);
        let f = |k: &str| l[k].as_f64().unwrap_or(f64::NAN);
        let _ = writeln!(out, "\n  law {}:", l["law"].as_str().unwrap_or("?"));
        let _ = writeln!(out, "    spectral radius      {:.6} (exact discrete-time model)", f("spectral_radius"));
        if l["local_damping"].as_bool() == Some(true) {
            let _ = writeln!(
                out,
                "    drive-local damping  on, {:.0} Hz, fraction {:.3} (stable up to {:.3}){}",
                f("local_loop_hz"),
                f("damping_fraction"),
                l["max_damping_fraction"].as_f64().unwrap_or(f64::NAN),
                if l["damping_fixed_at_start"].as_bool() == Some(true) {
                    format!("; the drives' velocity gain fixed at bring-up from the start pose ({fixed_by})")
                } else {
                    String::new()
                }
            );
        } else {
            let _ = writeln!(out, "    modal bound          {:.6}", f("modal_spectral_radius"));
        }
        let _ = writeln!(
            out,
            "    fastest mode         {} space, damping rate {:.1} 1/s (needs T < {:.1} µs)",
            l["fastest_mode"]["space"].as_str().unwrap_or("?"),
            l["fastest_mode"]["damping_rate_per_s"].as_f64().unwrap_or(f64::NAN),
            f("max_period_s") * 1e6
        );
        let _ = writeln!(out, "    largest stable scale {:.4} of every gain", f("max_gain_scale"));
        if stable {
            let _ = writeln!(out, "    verdict: STABLE at this period");
        } else {
            let _ = writeln!(out, "    verdict: UNSTABLE at this period: the arm would diverge");
            if l["stiffness_ok"].as_bool() == Some(false) {
                let _ = writeln!(out, "    stiffness too large for the damping at this period (κ/2 ≥ β in some mode)");
            }
            let _ = writeln!(
                out,
                "    try: all gains × {:.4} (K up to {:.3}, B up to {:.3}), or a period below {:.1} µs",
                f("suggested_scale"),
                f("suggested_K_max"),
                f("suggested_B_max"),
                f("max_period_s") * 1e6
            );
        }
    }
    out
}

/// Parses `v1,v2,...` given as `what` (a flag, for the error).
///
/// # Errors
/// A value that is not a finite number, named with `what`.
pub fn parse_list(s: &str, what: &str) -> Result<Vec<f64>, Error> {
    s.split(',')
        .map(|x| match x.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(Error::invalid(what, "values must be finite")),
            Err(e) => Err(Error::invalid(what, format!("`{x}` is not a number ({e})"))),
        })
        .collect()
}
