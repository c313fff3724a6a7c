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

use armbus_firmware::runtime::Phase;
use serde_json::{json, Value};

use crate::formats::candump::candump_line;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::rig_for;
use crate::rig::summary::{runtime_json, sim_summary};
use crate::rig::Rig;
use crate::Error;

/// Runs one law of a scenario and writes its folder. Returns the summary.
pub fn run<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    out: &Path,
    progress: bool,
) -> Result<Value, Error> {
    let mut rig = rig_for::<N>(scenario, chain, law_name)?;
    rig.bus.log = Some(Vec::new());

    // Written into a partial folder that replaces `<out>/<scenario>/<law>/` only when the run is
    // complete: a failed run leaves the previous complete folder (or none), never a mix.
    let dir = out.join(&scenario.name).join(format!(".{law_name}.partial"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let result = record::<N>(rig, scenario, chain, law_name, &dir, progress);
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

/// The run of [`run`], writing into `dir`.
fn record<const N: usize>(
    mut rig: Rig<N>,
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    dir: &Path,
    progress: bool,
) -> Result<Value, Error> {
    let mut log =
        std::io::BufWriter::new(std::fs::File::create(dir.join("bus.log")).map_err(|e| Error::io("bus.log", e))?);
    let mut write_log = |rig: &mut Rig<N>| -> Result<(), Error> {
        if let Some(frames) = rig.bus.log.as_mut() {
            for (t, f) in frames.drain(..) {
                writeln!(log, "{}", candump_line(t, "vcan0", &f)).map_err(|e| Error::io("bus.log", e))?;
            }
        }
        Ok(())
    };

    let cycles = rig.sim.recorder.as_ref().map(|r| r.cycles()).unwrap_or(0);
    let mut steps = 0u64;
    let mut last_pct = 0;
    let mut bus0_ns = None;
    while !rig.sim.recording_done() {
        if rig.braked() && (matches!(rig.master.phase(), Phase::SafeStop | Phase::Failed) || steps > 100_000) {
            return Err(Error::run(format!(
                "bring-up stopped in {:?}: {:?}",
                rig.master.phase(),
                rig.master.stop_reason()
            )));
        }
        let t = rig.sim.t0_us.map(|t0| (rig.t_us() - t0) as f64 * 1e-6).unwrap_or(0.0);
        rig.step().map_err(|e| Error::run(format!("the arm's dynamics failed at t = {t:.4} s: {e}")))?;
        if bus0_ns.is_none() && !rig.braked() {
            bus0_ns = Some(rig.bus.stats.bus_time_ns);
        }
        write_log(&mut rig)?;
        steps += 1;
        let rows = rig.sim.recorder.as_ref().map(|r| r.rows).unwrap_or(0);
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
    let rec = rig.sim.recorder.take().ok_or_else(|| Error::run("no recorder"))?;
    std::fs::write(dir.join("trajectory.csv"), &rec.csv).map_err(|e| Error::io("trajectory.csv", e))?;
    let mut summary = sim_summary(scenario, law_name, chain, &rec, &rig.sim, Some(&rig.bus));
    let d = rig.master.diagnostics();
    if let (Some(o), Some(b0)) = (summary.get_mut("bus_load").and_then(|v| v.as_object_mut()), bus0_ns) {
        let elapsed_ns = cycles as f64 * scenario.control.period_us as f64 * 1e3;
        o.insert("measured_load".into(), json!((rig.bus.stats.bus_time_ns - b0) as f64 / elapsed_ns.max(1.0)));
    }
    if let Some(o) = summary.as_object_mut() {
        o.insert("bring_up_cycles".into(), json!(steps - rec.rows));
        o.insert("runtime".into(), runtime_json(&rig.master));
        let _ = d;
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
