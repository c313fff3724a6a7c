//! `armbus demo`: a scenario's laws run with the firmware master, the simulated drives and the arm
//! in one process on the ideal in-process bus (lockstep, the delay collapsed: [`crate::sim::drive::Latch::EndOfPeriod`]).
//!
//! Each run writes into `<out>/<scenario>/<law>/` (stable names, other tools read them):
//!
//! * `trajectory.csv`: header row, then one row per control period or per millisecond, whichever is
//!   coarser: `t`, `x`, `y`, `z` (tip position, m), `rx`, `ry`, `rz` (tip rotation vector, rad),
//!   `q1`..`qN` (rad), `qd1`..`qdN` (rad/s), `tau1`..`tauN` (commanded torques, N·m), `fx`, `fy`,
//!   `fz` (external force at the tip, scripted plus wall contact, N). Time 0 is the first
//!   operational cycle.
//! * `bus.log`: every frame in candump's log format, `(t) vcan0 ID#DATA`, FD frames `ID##FDATA`
//!   (F = flags: 1 = bit-rate switch), t in simulated seconds.
//! * `summary.json`: the run's settings, final and peak values, bus and runtime counters, the stop
//!   reason if any.

use std::io::Write as _;
use std::path::Path;

use serde_json::{json, Value};

use crate::formats::candump::candump_line;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::played::profile_rig_for;
use crate::rig::profile::{HostProfile, OnProfile, Profiles};
use crate::rig::summary::sim_summary;
use crate::rig::ScenarioRig;
use crate::Error;

/// Runs one law of a scenario on its profile (which `profiles` picks) and writes its folder.
/// Returns the summary.
pub fn run<const N: usize>(
    profiles: &impl Profiles,
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    out: &Path,
    progress: bool,
) -> Result<Value, Error> {
    // Written into a partial folder that replaces `<out>/<scenario>/<law>/` only when the run is
    // complete: a failed run leaves the previous complete folder (or none), never a mix.
    let dir = out.join(&scenario.name).join(format!(".{law_name}.partial"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let result = profiles.on::<N, _>(&scenario.bus.profile, DemoRun { scenario, chain, law_name, dir: &dir, progress });
    let done = out.join(&scenario.name).join(law_name);
    match result {
        Ok(summary) => {
            let _ = std::fs::remove_dir_all(&done);
            std::fs::rename(&dir, &done).map_err(|e| Error::io(&done, e))?;
            Ok(summary)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&dir);
            Err(e)
        }
    }
}

/// The run of [`run`] on one profile, into `dir`.
struct DemoRun<'a> {
    scenario: &'a Scenario,
    chain: &'a Chain,
    law_name: &'a str,
    dir: &'a Path,
    progress: bool,
}

impl<const N: usize> OnProfile<N> for DemoRun<'_> {
    type Out = Result<Value, Error>;

    fn native<P: HostProfile<N>>(self) -> Self::Out {
        let Self { scenario, chain, law_name, dir, progress } = self;
        // armbus' own drives run each law at its gains as written.
        profile_rig_for::<P, N>(scenario, chain, law_name, 1.0)
            .and_then(|rig| record::<N, _>(rig, scenario, chain, law_name, dir, progress))
    }

    fn played<P: HostProfile<N>>(self) -> Self::Out {
        let Self { scenario, chain, law_name, dir, progress } = self;
        // The played profiles run each law only after its gain check at the bus rate.
        gain_verdict::<P, N>(scenario, chain, law_name).and_then(|(scale, check)| {
            let rig = profile_rig_for::<P, N>(scenario, chain, law_name, scale)?;
            let mut summary = record::<N, _>(rig, scenario, chain, law_name, dir, progress)?;
            if let Some(o) = summary.as_object_mut() {
                o.insert("gain_check".into(), check);
            }
            std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary).unwrap_or_default())
                .map_err(|e| Error::io("summary.json", e))?;
            Ok(summary)
        })
    }
}

/// The exact gain check of one law at the scenario's bus rate (`armbus gains`): the scale its
/// gains run with (1 when stable; with `[gain_check] fit`, 0.9 × the largest stable scale) and
/// the check's figures for `summary.json` → `gain_check` (on profile `P`, whose loop the check
/// models as [`HostProfile::gain_check_source`] says).
///
/// # Errors
/// The law is unstable at this rate and the scenario does not let the check fit its gains.
pub fn gain_verdict<P: HostProfile<N>, const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
) -> Result<(f64, Value), Error> {
    let mut one = scenario.clone();
    one.control.laws = vec![law_name.to_string()];
    let r = crate::reports::inspect::gains_report_with::<N>(&one, chain, None, None, &Default::default())?;
    let l = &r["laws"][0];
    let rho = l["spectral_radius"].as_f64().unwrap_or(f64::NAN);
    let max_scale = l["max_gain_scale"].as_f64().unwrap_or(0.0);
    let stable = l["stable"].as_bool() == Some(true);
    let scale = if stable {
        1.0
    } else if scenario.gain_check.fit && max_scale > 0.0 {
        0.9 * max_scale
    } else {
        return Err(Error::run(format!(
            "gain check: {law_name} is unstable at {} µs on this bus (spectral radius {rho:.4}); the largest stable scale of every gain is {max_scale:.4}: lower the gains, or let the check fit them ([gain_check] fit = true)",
            scenario.control.period_us
        )));
    };
    let check = json!({
        "spectral_radius": rho,
        "stable": stable,
        "max_gain_scale": max_scale,
        "gain_scale": scale,
        "source": P::gain_check_source(scenario),
    });
    Ok((scale, check))
}

/// The run of [`run`], writing into `dir`.
fn record<const N: usize, R: ScenarioRig<N>>(
    mut rig: R,
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    dir: &Path,
    progress: bool,
) -> Result<Value, Error> {
    let mut log =
        std::io::BufWriter::new(std::fs::File::create(dir.join("bus.log")).map_err(|e| Error::io("bus.log", e))?);
    rig.bus_mut().log = Some(Vec::new());
    let mut write_log = |rig: &mut R| -> Result<(), Error> {
        if let Some(frames) = rig.bus_mut().log.as_mut() {
            for (t, f) in frames.drain(..) {
                writeln!(log, "{}", candump_line(t, "vcan0", &f)).map_err(|e| Error::io("bus.log", e))?;
            }
        }
        Ok(())
    };

    let model = chain.model::<N>(scenario.gravity_m_s2())?;
    let mut targets = crate::runs::targets::TargetRun::<N>::start(scenario, &model, &mut rig)?;
    let cycles = rig.recorder().map(|r| r.cycles()).unwrap_or(0);
    let mut steps = 0u64;
    let mut last_pct = 0;
    let mut bus0_ns = None;
    while !rig.recorder().is_some_and(|r| r.done()) {
        if rig.braked() {
            if let Some(why) = rig.bring_up_stopped() {
                return Err(Error::run(format!("bring-up stopped in {why}")));
            }
            if steps > 100_000 {
                return Err(Error::run("bring-up did not finish in 100 000 cycles"));
            }
        }
        let t = rig.t0_us().map(|t0| (rig.t_us() - t0) as f64 * 1e-6).unwrap_or(0.0);
        rig.step().map_err(|e| Error::run(format!("the arm's dynamics failed at t = {t:.4} s: {e}")))?;
        if let (Some(run), Some(t0)) = (targets.as_mut(), rig.t0_us()) {
            let t_s = rig.t_us().saturating_sub(t0) as f64 * 1e-6;
            run.after_step(&mut rig, t_s);
        }
        if bus0_ns.is_none() && !rig.braked() {
            bus0_ns = Some(rig.bus().stats.bus_time_ns);
        }
        write_log(&mut rig)?;
        steps += 1;
        let rows = rig.recorder().map(|r| r.rows).unwrap_or(0);
        if progress && cycles > 0 {
            let pct = (rows.saturating_mul(100) / cycles.saturating_add(1)) as usize;
            if pct >= last_pct + 5 {
                last_pct = pct;
                eprint!("\r  {}/{}: [{:<20}] {pct:3}%", scenario.name, law_name, "#".repeat(pct / 5));
            }
        }
    }
    if progress {
        eprintln!();
    }
    let rec = rig.take_recorder().ok_or_else(|| Error::run("no recorder"))?;
    std::fs::write(dir.join("trajectory.csv"), &rec.csv).map_err(|e| Error::io("trajectory.csv", e))?;
    let mut summary = sim_summary(scenario, law_name, chain, &rec, rig.faults_json(), Some(rig.bus()));
    if let (Some(o), Some(b0)) = (summary.get_mut("bus_load").and_then(|v| v.as_object_mut()), bus0_ns) {
        let elapsed_ns = cycles as f64 * scenario.control.period_us as f64 * 1e3;
        o.insert("measured_load".into(), json!((rig.bus().stats.bus_time_ns - b0) as f64 / elapsed_ns.max(1.0)));
    }
    if let Some(o) = summary.as_object_mut() {
        o.insert("bring_up_cycles".into(), json!(steps - rec.rows));
        o.insert("runtime".into(), rig.runtime_json());
    }
    if let Some(run) = targets {
        let t_s = rig.t0_us().map_or(0.0, |t0| rig.t_us().saturating_sub(t0) as f64 * 1e-6);
        run.finish(&mut summary, t_s);
    }
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary).unwrap_or_default())
        .map_err(|e| Error::io("summary.json", e))?;
    Ok(summary)
}

/// (t, value) pairs of one curve.
type Points = Vec<(f64, f64)>;

/// Columns of a `trajectory.csv`, by name.
fn read_columns(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), Error> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(String::from).collect();
    let mut cols = vec![Vec::new(); header.len()];
    for l in lines {
        for (c, v) in cols.iter_mut().zip(l.split(',')) {
            c.push(v.parse::<f64>().unwrap_or(f64::NAN));
        }
    }
    Ok((header, cols))
}

/// The figures of a scenario, from its runs' `trajectory.csv`: `<scenario>/fig2_tip_xyz`,
/// `<scenario>/fig3_j3` (every law on one plot) and `<scenario>/<law>/torques`, each `.png` and
/// `.svg`.
pub fn figures(out: &Path, scenario: &str, laws: &[String]) -> Result<(), Error> {
    use crate::formats::plot::{write, Panel, Series};
    let dir = out.join(scenario);
    let mut runs = Vec::new();
    for law in laws {
        let (h, c) = read_columns(&dir.join(law).join("trajectory.csv"))?;
        runs.push((law.clone(), h, c));
    }
    let col = |h: &[String], c: &[Vec<f64>], name: &str| -> Vec<(f64, f64)> {
        let t = h.iter().position(|x| x == "t");
        let i = h.iter().position(|x| x == name);
        match (t, i) {
            (Some(t), Some(i)) => c[t].iter().copied().zip(c[i].iter().copied()).collect(),
            _ => Vec::new(),
        }
    };
    let data: Vec<(String, [Points; 4])> = runs
        .iter()
        .map(|(l, h, c)| (l.clone(), [col(h, c, "x"), col(h, c, "y"), col(h, c, "z"), col(h, c, "q3")]))
        .collect();
    let panels: Vec<Panel<'_>> = ["x", "y", "z"]
        .iter()
        .enumerate()
        .map(|(k, axis)| Panel {
            title: format!("{scenario}: tip {axis}"),
            y_label: format!("{axis} (m)"),
            series: data.iter().map(|(l, d)| Series { label: l.clone(), points: &d[k] }).collect(),
        })
        .collect();
    write(&dir.join("fig2_tip_xyz"), &panels)?;
    let j3 = [Panel {
        title: format!("{scenario}: J3"),
        y_label: "q3 (rad)".into(),
        series: data.iter().map(|(l, d)| Series { label: l.clone(), points: &d[3] }).collect(),
    }];
    write(&dir.join("fig3_j3"), &j3)?;
    for (law, h, c) in &runs {
        let taus: Vec<(String, Vec<(f64, f64)>)> =
            h.iter().filter(|n| n.starts_with("tau")).map(|n| (n.clone(), col(h, c, n))).collect();
        let panel = [Panel {
            title: format!("{scenario}/{law}: commanded joint torques"),
            y_label: "torque (N·m)".into(),
            series: taus.iter().map(|(n, p)| Series { label: n.clone(), points: p }).collect(),
        }];
        write(&dir.join(law).join("torques"), &panel)?;
    }
    Ok(())
}
