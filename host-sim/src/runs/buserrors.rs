//! Error frames and bus-off on a real SocketCAN interface (`armbus faults --socketcan IFACE`): the
//! fault classes that only a CAN controller produces, which the in-process campaign
//! ([`crate::runs::campaign`]) cannot.
//!
//! One run per case, all in this program, on the interface: the simulated drives and arm
//! (`armbus sim`'s side, real time), the firmware master (`armbus control`'s side, real time), a
//! monitor socket recording every frame, and an injector socket. A virtual interface has no
//! controller, so the injector writes the error frames a controller would report (Linux
//! `can/error.h`: class bits in the identifier with `CAN_ERR_FLAG`, details in the data); every
//! socket on the interface with error reporting on receives them, as the host's own controller's
//! reports. On a real controller the same frames come from the hardware.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use armbus_protocol::node::NodeState;
use armbus_protocol::{BusKind, Layout, Message};
use serde::Serialize;
use serde_json::Value;

use armbus_protocol::RawFrame;

use crate::bus::transport::{SocketCanBus, Transport, TransportError};
use crate::formats::marker::Marker;
use crate::formats::scenario::Scenario;
use crate::rig::profile::Profiles;
use crate::rig::twoproc::{control, simulate, ControlOptions, Pace, SimOptions};
use crate::Error;

/// `CAN_ERR_CRTL`: controller problems (detail in data byte 1).
const CAN_ERR_CRTL: u32 = 0x0000_0004;
/// `CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING`: error counters past 96.
const CRTL_WARNINGS: u8 = 0x04 | 0x08;
/// `CAN_ERR_BUSOFF`.
const CAN_ERR_BUSOFF: u32 = 0x0000_0040;

/// What the injector writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Injection {
    /// The row's name.
    pub name: &'static str,
    /// Error class bits.
    pub class: u32,
    /// Data byte 1 (the controller-problem detail).
    pub detail: u8,
    /// How many error frames (one per control period).
    pub count: u32,
}

/// The cases: a baseline without error frames (what the run does by itself), controller warnings
/// (the error counters high: the bus is degraded, frames still get through) and bus-off.
pub const CASES: [Injection; 3] = [
    Injection { name: "baseline: no error frame", class: CAN_ERR_CRTL, detail: 0, count: 0 },
    Injection {
        name: "error frames (controller RX/TX warning), 100 over 1 s",
        class: CAN_ERR_CRTL,
        detail: CRTL_WARNINGS,
        count: 100,
    },
    Injection { name: "bus-off (one report)", class: CAN_ERR_BUSOFF, detail: 0, count: 1 },
];

/// The run's scenario, its length and when the error frames start (simulated time).
const SCENARIO: &str = "bus-classic-100hz";
const RUN: Duration = Duration::from_secs(4);
// Bring-up at 100 Hz takes about 2 s of the simulated clock (7 drives × 22 parameter exchanges):
// the error frames start well inside operation.
const ONSET: Duration = Duration::from_secs(3);

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// The case.
    pub name: &'static str,
    /// Cycle frames (SYNCs) the master sent after the onset before its stop command; `None`
    /// without a stop.
    pub detected_after_cycles: Option<usize>,
    /// The master's stop reason, if any.
    pub stop_reason: Option<String>,
    /// The master's phase at the end.
    pub phase: String,
    /// The drives' states in their last replies (state, count).
    pub drive_states: Vec<(String, usize)>,
    /// Error frames the master's transport counted.
    pub error_frames: u64,
    /// 1 if the master stopped for a bus-off report.
    pub bus_off_reports: u64,
    /// Largest |torque command| on the bus after the onset, N·m.
    pub max_torque_after_nm: f64,
    /// Largest |torque command| on the bus before the onset, N·m.
    pub max_torque_before_nm: f64,
    /// Non-finite torque values decoded from the bus.
    pub non_finite: usize,
    /// Operational cycles the master ran.
    pub commanded_cycles: u64,
    /// Error frames were written.
    pub injected: bool,
}

fn error_frame(case: Injection) -> Result<socketcan::CanErrorFrame, Error> {
    let mut data = [0u8; 8];
    data[1] = case.detail;
    socketcan::CanErrorFrame::new_error(case.class, &data).map_err(|e| Error::run(format!("error frame: {e}")))
}

/// What the monitor recorded: every frame, and where in that record the first error frame went.
struct Record {
    frames: Vec<RawFrame>,
    onset: Option<usize>,
}

/// Records every frame on `iface` until `stop`; writes the case's error frames, one per control
/// period (at each of the controller's period markers) from [`ONSET`] on.
fn monitor(
    mut mon: SocketCanBus,
    inj: socketcan::CanSocket,
    case: Injection,
    stop: &AtomicBool,
) -> Result<Record, Error> {
    use socketcan::Socket as _;
    let frame = error_frame(case)?;
    let mut rec = Record { frames: Vec::new(), onset: None };
    let mut written = 0;
    let onset_us = ONSET.as_micros() as u64;
    while !stop.load(Ordering::Relaxed) {
        let f = match mon.recv(Duration::from_millis(5)) {
            Ok(Some(f)) => f,
            Ok(None) | Err(TransportError::BusOff) => continue,
            Err(e) => return Err(e.into()),
        };
        rec.frames.push(f);
        if let Some((Marker::MasterDone, t_us, _)) = Marker::parse(&f) {
            if t_us >= onset_us && written < case.count {
                inj.write_frame(&frame).map_err(|e| Error::run(format!("writing an error frame: {e}")))?;
                rec.onset.get_or_insert(rec.frames.len());
                written += 1;
            }
        }
    }
    Ok(rec)
}

/// Runs one case on `iface` (classic CAN), the scenario's profile picked by `profiles`.
///
/// # Errors
/// An interface that cannot be opened, a side that fails, as text.
pub fn run_case(profiles: impl Profiles + Copy + Send + 'static, iface: &str, case: Injection) -> Result<Row, Error> {
    let mut scenario = Scenario::load_with(SCENARIO, profiles.catalog())?;
    scenario.duration_s = RUN.as_secs_f64();
    let chain = crate::rig::assemble::builtin_chain();
    let law = "gauss";
    let out = std::env::temp_dir().join(format!("armbus-buserrors-{}", std::process::id()));
    let open = || SocketCanBus::open(iface, false).map_err(|e| Error::run(format!("{iface}: {e}")));
    let stop = Arc::new(AtomicBool::new(false));

    let (mon, stop_m) = (open()?, Arc::clone(&stop));
    let inj = {
        use socketcan::Socket as _;
        socketcan::CanSocket::open(iface).map_err(|e| Error::run(format!("{iface}: {e}")))?
    };
    let recorder = std::thread::spawn(move || monitor(mon, inj, case, &stop_m));
    let mut sim_bus = open()?;
    let (s2, c2, o2) = (scenario.clone(), chain.clone(), out.clone());
    let sim = std::thread::spawn(move || {
        simulate::<_, 7>(&profiles, &mut sim_bus, &s2, &c2, law, &o2, Pace::Lockstep, SimOptions::default())
    });
    let mut bus = open()?;
    let opts = ControlOptions { fd: false, ..Default::default() };
    let report = control::<_, 7>(&profiles, &mut bus, &scenario, &chain, law, None, Pace::Lockstep, &opts);
    let sim_result = sim.join().map_err(|_| Error::run("simulator panicked"))?;
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let rec = recorder.join().map_err(|_| Error::run("monitor panicked"))??;
    let _ = std::fs::remove_dir_all(&out);
    let sim_result = sim_result.map_err(|e| Error::run(format!("{}: simulator: {e}", case.name)));
    let mut report =
        report.map_err(|e| Error::run(format!("{}: controller: {e}; {:?}", case.name, sim_result.as_ref().err())))?;
    sim_result?;
    if let Some(o) = report.as_object_mut() {
        o.insert("master_transport".into(), serde_json::json!(bus.stats()));
    }
    Ok(row(case, &report, &rec))
}

fn row(case: Injection, report: &Value, rec: &Record) -> Row {
    let layout = Layout::r2(BusKind::Classic);
    let onset = rec.onset.unwrap_or(rec.frames.len());
    let msgs: Vec<(usize, Message)> = rec
        .frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| Message::from_fd_frame(&layout, f).ok().map(|m| (k, m)))
        .collect();
    let stop_at = msgs.iter().find_map(|(k, m)| {
        (*k >= onset
            && matches!(
                m,
                Message::EmergencyStop(_) | Message::NodeCommand(_, armbus_protocol::node::NodeCommand::GoSafe)
            ))
        .then_some(*k)
    });
    let is_sync = |m: &Message| matches!(m, Message::Cycle { index: 0, .. });
    let detected = stop_at.map(|ks| msgs.iter().filter(|(k, m)| *k >= onset && *k < ks && is_sync(m)).count());
    let (mut after, mut before, mut non_finite) = (0f64, 0f64, 0);
    for (k, f) in rec.frames.iter().enumerate() {
        for (_, nm) in crate::formats::candump::cycle_torques(&layout, f) {
            if !nm.is_finite() {
                non_finite += 1;
            } else if k >= onset {
                after = after.max(nm.abs());
            } else {
                before = before.max(nm.abs());
            }
        }
    }
    let mut last = [None; 7];
    for (_, m) in &msgs {
        if let Message::State(n, s) = m {
            if let Some(x) = last.get_mut(usize::from(n.get()) - 1) {
                *x = Some(s.state);
            }
        }
    }
    let mut states: Vec<(String, usize)> = Vec::new();
    for s in last.iter().map(|s| s.map_or("no reply".to_string(), |s: NodeState| format!("{s:?}"))) {
        match states.iter_mut().find(|(k, _)| *k == s) {
            Some((_, c)) => *c += 1,
            None => states.push((s, 1)),
        }
    }
    let rt = &report["runtime"];
    Row {
        name: case.name,
        detected_after_cycles: detected,
        stop_reason: rt["stop_reason"].as_str().map(String::from),
        phase: rt["phase"].as_str().unwrap_or("?").to_string(),
        drive_states: states,
        error_frames: report["master_transport"]["error_frames"].as_u64().unwrap_or(0),
        bus_off_reports: u64::from(rt["stop_reason"].as_str() == Some("BusOff")),
        max_torque_after_nm: after,
        max_torque_before_nm: before,
        non_finite,
        commanded_cycles: rt["commanded_cycles"].as_u64().unwrap_or(0),
        injected: rec.onset.is_some(),
    }
}

/// Every case on `iface`.
///
/// # Errors
/// As [`run_case`].
pub fn run_all(profiles: impl Profiles + Copy + Send + 'static, iface: &str) -> Result<Vec<Row>, Error> {
    CASES.iter().map(|c| run_case(profiles, iface, *c)).collect()
}

/// The table (markdown), with how it was made.
pub fn table(iface: &str, rows: &[Row]) -> String {
    let mut s = format!(
        "# Bus errors on SocketCAN\n\nProduced by `armbus faults --socketcan {iface} --out docs/faults-socketcan.md` \
         (in CI: `tests/vcan/run.sh`, on `vcan0` in a VM; definitions in `host-sim/src/runs/buserrors.rs`). Each row is one \
         run of `{SCENARIO}` (Gauss law, 100 Hz, classic CAN, a 5 N push from 0.5 s) for {} s of simulated time, in \
         lockstep (`armbus sim` and `armbus control`'s pacing, so that the outcome does not depend on an emulated \
         machine's timing): the firmware master, the seven simulated drives and the arm, a monitor and an injector, \
         each on its own socket on the interface. From {} s of the simulated clock on (bring-up included, about \
         2 s) the injector writes one error frame per control period. A virtual interface has no controller: the injector writes the error frames a controller would \
         report, and the master's socket receives them as its own controller's.\n\n\
         | fault | detected after (cycles) | state reached | largest \\|τ\\| on the bus after onset (before) (N·m) | non-finite torques | recovery |\n\
         |---|---|---|---|---|---|\n",
        RUN.as_secs(),
        ONSET.as_secs()
    );
    for r in rows {
        let drives = r.drive_states.iter().map(|(k, n)| format!("{n} × {k}")).collect::<Vec<_>>().join(", ");
        let (detected, recovery) = match (&r.stop_reason, r.detected_after_cycles) {
            (Some(reason), Some(k)) => (
                format!("{k}"),
                format!(
                    "stop `{reason}`: `go_safe` to all, zero torques; {} bus-off report(s), {} error frames counted; no torque resumes",
                    r.bus_off_reports, r.error_frames
                ),
            ),
            (None, _) if r.error_frames == 0 => (
                "—".to_string(),
                format!("no fault: master {} ({} commanded cycles)", r.phase, r.commanded_cycles),
            ),
            (None, _) => (
                "counted on arrival; rode through".to_string(),
                format!("{} error frames counted by the master's transport; master {} ({} commanded cycles)", r.error_frames, r.phase, r.commanded_cycles),
            ),
            (Some(reason), None) => ("—".to_string(), format!("stop `{reason}` without a stop command on the bus")),
        };
        s.push_str(&format!(
            "| {} | {detected} | master {}{}; drives {drives} | {} ({:.3}) | {} | {recovery} |\n",
            r.name,
            r.phase,
            r.stop_reason.as_ref().map(|x| format!(" ({x})")).unwrap_or_default(),
            if r.injected { format!("{:.3}", r.max_torque_after_nm) } else { "—".into() },
            r.max_torque_before_nm,
            r.non_finite,
        ));
    }
    s
}
