//! The parts of a run's `summary.json` (and `sim.json`, `control.json`): the master's counters and
//! the simulator's record (final state, bus statistics, energy).

use armbus_firmware::pose::rotation_log;
use armbus_protocol::BusKind;
use serde_json::{json, Value};

use crate::bus::inproc::InProcessBus;
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::sim::node::Recorder;

/// The master's counters as JSON (`summary.json` → `runtime`).
pub fn runtime_json<const N: usize>(m: &armbus_firmware::runtime::Master<f64, N>) -> Value {
    let d = m.diagnostics();
    json!({
        "phase": format!("{:?}", m.phase()),
        "stop_reason": m.stop_reason().map(|s| format!("{s:?}")),
        "stop_category": m.stop_category().map(crate::formats::scenario::stop_category_name),
        "holding": crate::bus::master::holding_json(m.holding()),
        "cycles": d.cycles,
        "commanded_cycles": d.commanded_cycles,
        "missed_cycles": d.missing_replies,
        "held_states": d.held_states,
        "stale_replies": d.stale_replies,
        "malformed_frames": d.malformed_frames,
        "saturated_torques": d.saturated_torques,
        "limited_replies": d.limited_replies,
        "limit_violations": d.limit_violations,
        "law_errors": d.law_errors,
    })
}

/// The simulator's part of `summary.json`: settings, final and peak values, energy, bus, faults.
pub fn sim_summary<const N: usize>(
    scenario: &Scenario,
    law_name: &str,
    chain: &Chain,
    rec: &Recorder<N>,
    faults: Vec<Value>,
    bus: Option<&InProcessBus>,
) -> Value {
    let last = rec.last;
    let v = |x: Option<Vec<f64>>| x.unwrap_or_default();
    let motors = scenario.bus.motors(N);
    let load = bus_load(scenario, motors);
    json!({
        "scenario": scenario.name,
        "law": law_name,
        "period_s": scenario.period_s(),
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
        "faults": faults,
    })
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
        local_damping: s.drive.local_damping,
        profile: s.bus.rules().budget,
    };
    match budget(&cfg) {
        Ok(b) => json!({"worst_case_load": b.worst_case_load, "typical_load": b.typical_load, "feasible": b.feasible,
            "source": "worst_case_load and typical_load: timing model (armbus budget); measured_load: the exact bit time (stuff bits included) of every frame this run put on the in-process bus, over the operational time"}),
        Err(e) => json!({"error": e.to_string()}),
    }
}
