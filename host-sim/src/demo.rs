//! `armbus demo`: a scenario's laws run with the firmware master, the simulated drives and the arm
//! in one process on the ideal in-process bus (lockstep, the delay collapsed: [`Latch::EndOfPeriod`]).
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

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use armbus_firmware::kinematics::Data;
use armbus_firmware::law::{Controller, Reference};
use armbus_firmware::pose::rotation_log;
use armbus_firmware::runtime::{Phase, RuntimeConfig};
use armbus_protocol::{BusKind, Layout, RawFrame};
use nalgebra::{SVector, Vector3, Vector6};
use serde_json::{json, Value};

use crate::drive::{DriveOptions, Latch};
use crate::faults::FaultInjector;
use crate::inproc::{BusMode, InProcessBus};
use crate::rig::Rig;
use crate::scenario::{law, Scenario};
use crate::sim::{Recorder, SimNode};
use crate::urdf::Chain;

/// One candump log line.
pub fn candump_line(t_us: u64, iface: &str, f: &RawFrame) -> String {
    let mut s = format!("({}.{:06}) {iface} {:03X}", t_us / 1_000_000, t_us % 1_000_000, f.raw_id());
    if f.fd() {
        let _ = write!(s, "##{}", if f.brs() { 1 } else { 0 });
    } else {
        s.push('#');
    }
    for b in f.payload() {
        let _ = write!(s, "{b:02X}");
    }
    s
}

/// The CAN FD bus layout for N joints: the default arm's torque scales for 7, 2⁻⁸ N·m otherwise.
pub fn layout_for(n: usize) -> Result<Layout, String> {
    layout_for_kind(n, BusKind::Fd { brs: true })
}

/// The layout of a bus kind for N joints.
pub fn layout_for_kind(n: usize, kind: BusKind) -> Result<Layout, String> {
    if n == 7 {
        Ok(Layout::r2(kind))
    } else {
        Layout::uniform(kind, n, -8).map_err(|e| e.to_string())
    }
}

/// The timing model's load for a scenario's bus (None on the ideal bus).
fn bus_load(s: &Scenario, n: usize) -> Value {
    use armbus_protocol::timing::{budget, BitRates, BudgetConfig};
    if !s.bus.real_timing() {
        return Value::Null;
    }
    let kind = if s.bus.kind == "classic" { BusKind::Classic } else { BusKind::Fd { brs: true } };
    let cfg = BudgetConfig {
        kind,
        joints: n,
        rates: BitRates { nominal_bps: s.bus.nominal_bps, data_bps: s.bus.data_bps },
        rate_hz: (1_000_000 / s.control.period_us.max(1)).max(1),
        compute_us: 100,
        drive_latency_us: 50,
        master_jitter_us: 10,
        heartbeat_ms: 100,
    };
    match budget(&cfg) {
        Ok(b) => json!({"worst_case_load": b.worst_case_load, "typical_load": b.typical_load, "feasible": b.feasible,
            "source": "worst_case_load and typical_load: timing model (armbus budget); measured_load: the exact bit time (stuff bits included) of every frame this run put on the in-process bus, over the operational time"}),
        Err(e) => json!({"error": e.to_string()}),
    }
}

/// The external wrench of a scenario at time t (s since the first operational cycle).
pub fn wrench(s: &Scenario, t: f64) -> Vector6<f64> {
    let mut w = Vector6::zeros();
    for f in &s.forces {
        w += Vector6::from_column_slice(&f.wrench) * f.factor(t);
    }
    w
}

/// Runs one law of a scenario and writes its folder. Returns the summary.
pub fn run<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    out: &Path,
    progress: bool,
) -> Result<Value, String> {
    let mut rig = rig_for::<N>(scenario, chain, law_name)?;
    rig.bus.log = Some(Vec::new());

    let dir = out.join(&scenario.name).join(law_name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut log =
        std::io::BufWriter::new(std::fs::File::create(dir.join("bus.log")).map_err(|e| format!("bus.log: {e}"))?);
    let mut write_log = |rig: &mut Rig<N>| -> Result<(), String> {
        if let Some(frames) = rig.bus.log.as_mut() {
            for (t, f) in frames.drain(..) {
                writeln!(log, "{}", candump_line(t, "vcan0", &f)).map_err(|e| format!("bus.log: {e}"))?;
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
            return Err(format!("bring-up stopped in {:?}: {:?}", rig.master.phase(), rig.master.stop_reason()));
        }
        let t = rig.sim.t0_us.map(|t0| (rig.t_us() - t0) as f64 * 1e-6).unwrap_or(0.0);
        rig.step().map_err(|e| format!("the arm's dynamics failed at t = {t:.4} s: {e}"))?;
        if bus0_ns.is_none() && !rig.braked() {
            bus0_ns = Some(rig.bus.stats.bus_time_ns);
        }
        write_log(&mut rig)?;
        steps += 1;
        let rows = rig.sim.recorder.as_ref().map(|r| r.rows).unwrap_or(0);
        if progress && cycles > 0 {
            let pct = (100 * rows / (cycles + 1)) as usize;
            if pct >= last_pct + 5 {
                last_pct = pct;
                eprint!("\r  {}/{}: [{:<20}] {pct:3}%", scenario.name, law_name, "#".repeat(pct / 5));
            }
        }
    }
    if progress {
        eprintln!();
    }
    let rec = rig.sim.recorder.take().ok_or("no recorder")?;
    std::fs::write(dir.join("trajectory.csv"), &rec.csv).map_err(|e| format!("trajectory.csv: {e}"))?;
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
        .map_err(|e| format!("summary.json: {e}"))?;
    Ok(summary)
}

/// What a run of one law needs: the bus layout, the controller, its reference and configuration,
/// the start pose.
pub struct Setup<const N: usize> {
    /// Bus layout.
    pub layout: Layout,
    /// The law with its gains and the arm model.
    pub controller: Controller<f64, N>,
    /// The reference: hold the start pose.
    pub reference: Reference<f64, N>,
    /// The master's configuration.
    pub config: RuntimeConfig,
    /// Start pose.
    pub q0: SVector<f64, N>,
}

/// The setup of one law of a scenario.
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn setup<const N: usize>(scenario: &Scenario, chain: &Chain, law_name: &str) -> Result<Setup<N>, String> {
    setup_on::<N>(scenario, chain, law_name, None)
}

/// The setup of one law of a scenario on a bus kind (`None`: the scenario's; the ideal bus is FD).
///
/// # Errors
/// An arm, law or gains that do not fit N joints.
pub fn setup_on<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law_name: &str,
    kind: Option<BusKind>,
) -> Result<Setup<N>, String> {
    let gravity = scenario.arm.gravity.map(Vector3::from).unwrap_or(Vector3::new(0.0, 0.0, -9.81));
    let model = chain.model::<N>(gravity).map_err(|e| e.to_string())?;
    let l = law::<N>(law_name).ok_or_else(|| format!("unknown law {law_name}"))?;
    let gains = scenario.gains::<N>().map_err(|e| e.to_string())?;
    let q0 = scenario.start::<N>().map_err(|e| e.to_string())?;
    let controller = Controller::new(model, l, gains);
    let reference = Reference::hold(&model, &mut Data::default(), &q0);
    let config = RuntimeConfig {
        period_us: scenario.control.period_us,
        command_delay_periods: scenario.delay_periods(),
        command_timing: scenario.control.command_timing,
        gain_check: true,
        ..Default::default()
    };
    let kind =
        kind.unwrap_or(if scenario.bus.kind == "classic" { BusKind::Classic } else { BusKind::Fd { brs: true } });
    let layout = layout_for_kind(N, kind)?;
    Ok(Setup { layout, controller, reference, config, q0 })
}

/// A rig ready to run one law of a scenario: master, drives with the scenario's options, arm with
/// its wall, forces, faults and recorder, on the scenario's in-process bus.
///
/// # Errors
/// Setup failures, as text.
pub fn rig_for<const N: usize>(scenario: &Scenario, chain: &Chain, law_name: &str) -> Result<Rig<N>, String> {
    let Setup { layout, controller, reference, config, q0 } = setup::<N>(scenario, chain, law_name)?;
    let mut rig = Rig::with_drives(layout, controller, reference, config, q0, drive_options(scenario))
        .map_err(|e| e.to_string())?;
    configure_sim(&mut rig.sim, scenario, q0);
    rig.bus = bus_for(scenario, N);
    Ok(rig)
}

/// The drives' options of a scenario: the `[drive]` non-idealities, and the latch of its bus (the
/// collapsed delay on the ideal bus, replies latched at SYNC on the timed ones).
pub fn drive_options(s: &Scenario) -> DriveOptions {
    let d = &s.drive;
    DriveOptions {
        torque_lag_s: d.torque_lag_s,
        encoder_counts_per_rev: d.encoder_counts_per_rev,
        boot_us: 0,
        latch: if s.bus.real_timing() { Latch::OnSync } else { Latch::EndOfPeriod },
        torque_saturation_nm: d.torque_saturation_nm.unwrap_or(0.0),
        viscous_nm_s_rad: d.viscous_nm_s_rad,
        coulomb_nm: d.coulomb_nm,
        noise_position_rad: d.noise_position_rad,
        noise_velocity_rad_s: d.noise_velocity_rad_s,
        seed: d.seed,
    }
}

/// The in-process bus of a scenario: ideal, or timed at its bit rates; with its faults.
pub fn bus_for(s: &Scenario, joints: usize) -> InProcessBus {
    let mode = if s.bus.real_timing() {
        BusMode::Timed { rates: bit_rates(s), drive_latency_us: DRIVE_LATENCY_US }
    } else {
        BusMode::Ideal
    };
    let mut bus = InProcessBus::new(mode, joints);
    bus.faults = FaultInjector::new(&s.faults, joints);
    bus
}

/// The simulated drives' latency from a SYNC to queueing the reply on the timed bus, µs (the
/// protocol allows 50, §3.3).
pub const DRIVE_LATENCY_US: u64 = 20;

fn bit_rates(s: &Scenario) -> armbus_protocol::timing::BitRates {
    armbus_protocol::timing::BitRates { nominal_bps: s.bus.nominal_bps, data_bps: s.bus.data_bps }
}

/// Sets up a scenario's simulator side: wall, forces, sensor and drive faults, the recorder.
pub fn configure_sim<const N: usize>(sim: &mut SimNode<N>, s: &Scenario, q0: SVector<f64, N>) {
    if let Some(w) = &s.wall {
        let n = Vector3::from(w.normal);
        sim.plant.wall = Some(crate::plant::Wall {
            normal: n / n.norm(),
            offset_m: w.offset_m,
            stiffness_n_m: w.stiffness_n_m,
            damping_n_s_m: w.damping_n_s_m,
        });
    }
    let forces = s.clone();
    sim.wrench = Box::new(move |t| wrench(&forces, t));
    sim.faults = FaultInjector::new(&s.faults, N);
    let period_us = u64::from(s.control.period_us);
    let cycles = (s.duration_s * 1e6 / period_us as f64).round() as u64;
    sim.recorder = Some(Recorder::new(period_us, cycles, q0));
}

/// The master's counters as JSON (`summary.json` → `runtime`).
pub fn runtime_json<const N: usize>(m: &armbus_firmware::runtime::Master<f64, N>) -> Value {
    let d = m.diagnostics();
    json!({
        "phase": format!("{:?}", m.phase()),
        "stop_reason": m.stop_reason().map(|s| format!("{s:?}")),
        "cycles": d.cycles,
        "commanded_cycles": d.commanded_cycles,
        "missed_cycles": d.missing_replies,
        "held_states": d.held_states,
        "stale_replies": d.stale_replies,
        "malformed_frames": d.malformed_frames,
        "saturated_torques": d.saturated_torques,
        "law_errors": d.law_errors,
    })
}

/// The simulator's part of `summary.json`: settings, final and peak values, energy, bus, faults.
pub fn sim_summary<const N: usize>(
    scenario: &Scenario,
    law_name: &str,
    chain: &Chain,
    rec: &Recorder<N>,
    sim: &SimNode<N>,
    bus: Option<&InProcessBus>,
) -> Value {
    let period_us = u64::from(scenario.control.period_us);
    let last = rec.last;
    let v = |x: Option<Vec<f64>>| x.unwrap_or_default();
    let load = bus_load(scenario, N);
    json!({
        "scenario": scenario.name,
        "law": law_name,
        "period_s": period_us as f64 * 1e-6,
        "duration_s": scenario.duration_s,
        "joints": chain.joint_names,
        "bus": if scenario.bus.real_timing() {
            format!("{} (in-process, lockstep, timed: bit-exact frame times, arbitration; replies latched at SYNC, one period of command delay)", scenario.bus.kind)
        } else {
            "ideal (in-process, lockstep; command delay collapsed)".to_string()
        },
        "bus_load": load,
        "bus_stats": bus.map(|b| b.stats),
        "energy": {
            "kinetic_potential_change_j": last.map(|l| l.energy_change_j),
            "actuator_work_j": last.map(|l| l.energy.actuator_work_j),
            "external_work_j": last.map(|l| l.energy.external_work_j),
            "friction_loss_j": last.map(|l| l.energy.friction_loss_j),
        },
        "final": {
            "tip_position": v(last.map(|l| l.tip_m.iter().copied().collect())),
            "tip_rotvec": v(last.map(|l| rotation_log(&l.tip_rotation).iter().copied().collect())),
            "q": v(last.map(|l| l.q_rad.iter().copied().collect())),
            "qd": v(last.map(|l| l.qd_rad_s.iter().copied().collect())),
        },
        "peak": {
            "tip_displacement_m": rec.peak_displacement_m,
            "torque_nm": rec.peak_torque_nm.to_vec(),
            "joint_displacement_rad": rec.peak_joint_rad.to_vec(),
        },
        "injected": bus.map(|b| b.faults.stats),
        "faults": sim.drives.iter().filter(|d| d.fault() != armbus_protocol::node::FaultCode::None)
            .map(|d| json!({"node": d.node().get(), "fault": d.fault().name()})).collect::<Vec<_>>(),
    })
}

/// (t, value) pairs of one curve.
type Points = Vec<(f64, f64)>;

/// Columns of a `trajectory.csv`, by name.
fn read_columns(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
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
pub fn figures(out: &Path, scenario: &str, laws: &[String]) -> Result<(), String> {
    use crate::plot::{write, Panel, Series};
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
