//! `armbus sim` and `armbus control`: one law of a scenario with the simulator and the controller
//! as separate programs on a [`Transport`] (SocketCAN, or the in-process [`crate::bus::transport::pair`]
//! in tests), in lockstep or in real time ([`crate::bus::lockstep`]).
//!
//! * The simulator writes `<out>/<scenario>/<law>/trajectory.csv` (the columns of `armbus demo`)
//!   and `sim.json` (the simulator's part of `summary.json` plus the lockstep counters).
//! * The controller writes `<out>/<scenario>/<law>/control.json` (the master's counters) and, in
//!   real time, the cycle statistics to the `--stats` file.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use armbus_firmware::runtime::{Master, RuntimeConfig};
use serde_json::{json, Value};

use armbus_protocol::BusKind;

use crate::bus::lockstep::{serve_lockstep, Direct, Played};
use crate::bus::realtime::{control_realtime, serve_realtime};
use armbus_protocol::RawFrame;

use crate::bus::transport::{Transport, TransportError, TransportStats};
use crate::formats::scenario::Scenario;
use crate::formats::urdf::Chain;
use crate::rig::assemble::{setup, setup_on, Setup};
use crate::rig::profile::{HostProfile, OnProfile, Profiles};
use crate::rig::summary::{runtime_json, sim_summary};
use crate::sim::node::SimulatedNode;
use crate::Error;

/// Lockstep or real time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Marker-synchronised, deterministic, as fast as both sides go.
    Lockstep,
    /// The controller's clock paces the cycle for this long.
    Realtime(Duration),
}

/// A change to the master under test: the hook through which the master conformance suite's
/// broken doubles ([`crate::conformance::doubles`]) reach `armbus control`. Nothing on the
/// production path implements it.
pub trait MasterTamper: std::fmt::Debug + Send + Sync {
    /// Changes the master's configuration; returns the period of the clock that paces its cycle,
    /// µs (the configured period unless the tamper makes the clock wrong).
    fn configure(&self, config: &mut RuntimeConfig) -> u64;

    /// A filter on the frames of a run (`None`: the frames are untouched); `clock_us` is the
    /// period the master's clock runs at.
    fn frames(&self, clock_us: u64) -> Option<Box<dyn FrameTamper>>;

    /// Its name, for `control.json`.
    fn name(&self) -> String;
}

/// A filter on the frames a master sends and receives (a [`MasterTamper`]'s part on the bus).
pub trait FrameTamper: Send {
    /// A frame the master sends, as it goes on the bus, and how long it is held back first, µs.
    fn outgoing(&mut self, frame: &RawFrame) -> (RawFrame, u64);

    /// A frame on the bus as the master reads it (`None`: it does not see it).
    fn incoming(&mut self, frame: RawFrame) -> Option<RawFrame>;
}

/// A transport whose frames pass through a [`FrameTamper`] (a hold-back is a sleep).
pub struct TamperedTransport<'a> {
    inner: &'a mut dyn Transport,
    frames: Box<dyn FrameTamper>,
}

impl<'a> TamperedTransport<'a> {
    /// `inner` with its frames through `frames`.
    pub fn new(inner: &'a mut dyn Transport, frames: Box<dyn FrameTamper>) -> Self {
        Self { inner, frames }
    }
}

impl Transport for TamperedTransport<'_> {
    fn send(&mut self, frame: &RawFrame) -> Result<(), TransportError> {
        let (f, delay_us) = self.frames.outgoing(frame);
        if delay_us > 0 {
            std::thread::sleep(Duration::from_micros(delay_us));
        }
        self.inner.send(&f)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<RawFrame>, TransportError> {
        let t0 = std::time::Instant::now();
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            match self.inner.recv(left)? {
                Some(f) => {
                    if let Some(g) = self.frames.incoming(f) {
                        return Ok(Some(g));
                    }
                }
                None => return Ok(None),
            }
            if t0.elapsed() >= timeout {
                return Ok(None);
            }
        }
    }

    fn stats(&self) -> TransportStats {
        self.inner.stats()
    }

    fn now(&self) -> Duration {
        self.inner.now()
    }
}

/// Options of the controller's side.
#[derive(Debug, Clone)]
pub struct ControlOptions {
    /// Where to write the real-time cycle statistics (JSON).
    pub stats: Option<PathBuf>,
    /// The transport carries CAN FD (see [`control`]).
    pub fd: bool,
    /// Cycles a missing reply may be bridged by the last valid state (the runtime's k, default 1).
    pub hold_cycles: u8,
    /// A broken master, for testing the conformance suite (real time only; default none).
    pub tamper: Option<Arc<dyn MasterTamper>>,
    /// On a profile whose bus the simulator plays: hold the pose the arm is in at enable instead
    /// of the scenario's start pose (a real arm).
    pub hold_enabled_pose: bool,
}

impl Default for ControlOptions {
    fn default() -> Self {
        Self { stats: None, fd: true, hold_cycles: 1, tamper: None, hold_enabled_pose: false }
    }
}

/// Options of the simulator's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Largest RK4 step of the arm, s (default 0.1 ms; a real-time run on a slow or emulated
    /// machine may need a coarser one to keep up).
    pub max_step_s: f64,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self { max_step_s: 1e-4 }
    }
}

/// How long either side waits for the other before giving up.
pub const IDLE: Duration = Duration::from_secs(10);

fn run_dir(out: &Path, scenario: &Scenario, law: &str) -> Result<PathBuf, Error> {
    let dir = out.join(&scenario.name).join(law);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    Ok(dir)
}

/// The simulator's side: drives and arm on `bus`, on the scenario's profile (which `profiles`
/// picks). Returns `sim.json`'s content.
///
/// # Errors
/// Setup, transport, lockstep or file errors, as text.
#[allow(clippy::too_many_arguments)]
pub fn simulate<T: Transport, const N: usize>(
    profiles: &impl Profiles,
    bus: &mut T,
    scenario: &Scenario,
    chain: &Chain,
    law: &str,
    out: &Path,
    pace: Pace,
    options: SimOptions,
) -> Result<Value, Error> {
    profiles.on::<N, _>(&scenario.bus.profile, Simulate { bus, scenario, chain, law, out, pace, options })
}

/// The arguments of [`simulate`], for the profile's path.
struct Simulate<'a, T> {
    bus: &'a mut T,
    scenario: &'a Scenario,
    chain: &'a Chain,
    law: &'a str,
    out: &'a Path,
    pace: Pace,
    options: SimOptions,
}

impl<T: Transport, const N: usize> OnProfile<N> for Simulate<'_, T> {
    type Out = Result<Value, Error>;
    fn native<P: HostProfile<N>>(self) -> Self::Out {
        simulate_native::<P, T, N>(self)
    }
    fn played<P: HostProfile<N>>(self) -> Self::Out {
        simulate_played::<P, T, N>(self)
    }
}

/// [`simulate`] on armbus' own drives (profile `P`), which are on the bus themselves
/// ([`Direct`]); in real time they run as [`HostProfile::node_in_real_time`] says.
fn simulate_native<P: HostProfile<N>, T: Transport, const N: usize>(run: Simulate<'_, T>) -> Result<Value, Error> {
    let Simulate { bus, scenario, chain, law, out, pace, options } = run;
    // The law and its gains are checked as the controller's side will take them.
    setup::<N>(scenario, chain, law)?;
    let mut sim = match pace {
        Pace::Lockstep => P::node_for(scenario, chain)?,
        Pace::Realtime(_) => P::node_in_real_time(scenario, chain)?,
    };
    sim.plant_mut().max_step_s = options.max_step_s;
    let outcome = match pace {
        Pace::Lockstep => serve_lockstep(bus, &mut sim, &mut Direct, IDLE),
        Pace::Realtime(d) => serve_realtime(bus, &mut sim, d + IDLE, Duration::from_secs(2)),
    }?;
    let dir = run_dir(out, scenario, law)?;
    let rec = sim.take_recorder().ok_or_else(|| Error::run("no recorder"))?;
    std::fs::write(dir.join("trajectory.csv"), &rec.csv).map_err(|e| Error::io("trajectory.csv", e))?;
    let mut summary = sim_summary(scenario, law, chain, &rec, P::faults_json(&sim), None);
    if let Some(o) = summary.as_object_mut() {
        o.insert("lockstep".into(), json!(outcome));
        o.insert("transport".into(), json!(bus.stats()));
        o.insert("pace".into(), json!(format!("{pace:?}")));
        o.insert("max_step_s".into(), json!(options.max_step_s));
    }
    std::fs::write(dir.join("sim.json"), serde_json::to_string_pretty(&summary).unwrap_or_default())
        .map_err(|e| Error::io("sim.json", e))?;
    Ok(summary)
}

/// [`simulate`] on a profile whose bus the simulator plays (`P`): its node and its bus model, in
/// lockstep ([`serve_lockstep`] on [`Played`]) or in real time; then
/// `trajectory.csv` and `sim.json` (with the drives that ended in a fault).
fn simulate_played<P: HostProfile<N>, T: Transport, const N: usize>(run: Simulate<'_, T>) -> Result<Value, Error> {
    let Simulate { bus, scenario, chain, law, out, pace, options } = run;
    let mut sim = P::node_for(scenario, chain)?;
    sim.plant_mut().max_step_s = options.max_step_s;
    let mut model = crate::rig::assemble::bus_for(scenario, P::drives(&sim));
    let outcome = match pace {
        Pace::Lockstep => serve_lockstep(bus, &mut sim, &mut Played::new(&mut model), IDLE)?,
        Pace::Realtime(d) => serve_realtime(bus, &mut sim, d + IDLE, Duration::from_secs(2))?,
    };
    let dir = run_dir(out, scenario, law)?;
    let rec = sim.take_recorder().ok_or_else(|| Error::run("no recorder"))?;
    std::fs::write(dir.join("trajectory.csv"), &rec.csv).map_err(|e| Error::io("trajectory.csv", e))?;
    let mut summary = sim_summary(scenario, law, chain, &rec, P::faults_json(&sim), Some(&model));
    if let Some(o) = summary.as_object_mut() {
        o.insert("lockstep".into(), json!(outcome));
        o.insert("transport".into(), json!(bus.stats()));
        o.insert("pace".into(), json!(format!("{pace:?}")));
    }
    std::fs::write(dir.join("sim.json"), serde_json::to_string_pretty(&summary).unwrap_or_default())
        .map_err(|e| Error::io("sim.json", e))?;
    Ok(summary)
}

/// [`control`] on a profile whose bus the simulator plays (`P`): its firmware master with the gains
/// the gain check gives at the bus rate (`(scale, check)`, as `armbus demo`), in lockstep or in
/// real time.
fn control_played<P: HostProfile<N>, Pr, T: Transport, const N: usize>(
    run: Control<'_, Pr, T>,
    (scale, check): (f64, Value),
) -> Result<Value, Error> {
    let Control { bus, scenario, chain, law, out, pace, options, .. } = run;
    let mut master = P::master_for(scenario, chain, law, scale, options.hold_enabled_pose)?;
    let period_us = scenario.period().clock_us();
    let run = match pace {
        Pace::Lockstep => {
            let model = crate::rig::assemble::bus_for(scenario, 0);
            let offset = crate::bus::inproc::deadline_us(&model, 0, period_us);
            let o =
                crate::bus::lockstep::control_played_lockstep(bus, &mut master, period_us, offset, IDLE, 10_000_000)?;
            ("lockstep", json!(o))
        }
        Pace::Realtime(d) => {
            let stop = P::stop_cycles() + 20;
            let s = control_realtime(bus, &mut master, period_us, d, stop)?;
            let v = json!(s);
            if let Some(p) = &options.stats {
                std::fs::write(p, serde_json::to_string_pretty(&v).unwrap_or_default()).map_err(|e| Error::io(p, e))?;
            }
            ("cycle_stats", v)
        }
    };
    let mut report = json!({
        "scenario": scenario.name,
        "law": law,
        "gain_check": check,
        "runtime": P::runtime_json(&master),
        "transport": bus.stats(),
        "hold_enabled_pose": options.hold_enabled_pose,
    });
    report[run.0] = run.1;
    if let Some(out) = out {
        let dir = run_dir(out, scenario, law)?;
        std::fs::write(dir.join("control.json"), serde_json::to_string_pretty(&report).unwrap_or_default())
            .map_err(|e| Error::io("control.json", e))?;
    }
    Ok(report)
}

/// The firmware master of `controller`'s side for one law of a scenario, with `options`' hold and
/// tamper applied; and the period its clock runs at, µs.
///
/// # Errors
/// Setup errors, or a layout the master refuses.
pub fn build_master<const N: usize>(
    scenario: &Scenario,
    chain: &Chain,
    law: &str,
    options: &ControlOptions,
) -> Result<(Master<f64, N>, u64), Error> {
    let kind =
        (scenario.bus.kind == "ideal").then_some(if options.fd { BusKind::Fd { brs: true } } else { BusKind::Classic });
    let Setup { layout, controller, reference, mut config, .. } = setup_on::<N>(scenario, chain, law, kind)?;
    config.hold_cycles = options.hold_cycles;
    let clock_us = match &options.tamper {
        Some(t) => t.configure(&mut config),
        None => config.period().clock_us(),
    };
    let mut master = Master::new(layout, controller, reference, config)?;
    master.set_stop_policy(scenario.stop.policy_for_arm(false));
    Ok((master, clock_us))
}

/// The controller's side: the firmware bus master on `bus`. Returns `control.json`'s content
/// (with the cycle statistics in real time, also written to `options.stats` if given).
///
/// `options.fd` says whether the transport carries CAN FD: a scenario on the ideal bus (which has no frame
/// format of its own) then uses the FD layout, otherwise the classic one; the drives follow the
/// master's `bus_mode` parameter. Either gives the same values on the bus, so the same run.
///
/// The scenario's profile is the one `profiles` picks.
///
/// # Errors
/// Setup, transport, lockstep or file errors, as text.
#[allow(clippy::too_many_arguments)]
pub fn control<T: Transport, const N: usize>(
    profiles: &impl Profiles,
    bus: &mut T,
    scenario: &Scenario,
    chain: &Chain,
    law: &str,
    out: Option<&Path>,
    pace: Pace,
    options: &ControlOptions,
) -> Result<Value, Error> {
    profiles.on::<N, _>(&scenario.bus.profile, Control { profiles, bus, scenario, chain, law, out, pace, options })
}

/// The arguments of [`control`], for the profile's path.
struct Control<'a, Pr, T> {
    profiles: &'a Pr,
    bus: &'a mut T,
    scenario: &'a Scenario,
    chain: &'a Chain,
    law: &'a str,
    out: Option<&'a Path>,
    pace: Pace,
    options: &'a ControlOptions,
}

impl<Pr: Profiles, T: Transport, const N: usize> OnProfile<N> for Control<'_, Pr, T> {
    type Out = Result<Value, Error>;
    fn native<P: HostProfile<N>>(self) -> Self::Out {
        control_native::<Pr, T, N>(self)
    }
    fn played<P: HostProfile<N>>(self) -> Self::Out {
        let gain = self.profiles.gain_verdict::<P, N>(self.scenario, self.chain, self.law)?;
        control_played::<P, _, _, N>(self, gain)
    }
}

/// [`control`] on armbus' own drives.
fn control_native<Pr, T: Transport, const N: usize>(run: Control<'_, Pr, T>) -> Result<Value, Error> {
    let Control { bus, scenario, chain, law, out, pace, options, .. } = run;
    let (mut master, clock_us) = build_master::<N>(scenario, chain, law, options)?;
    let period_us = master.config().period().clock_us();
    let mut report = match pace {
        Pace::Lockstep => {
            let o = crate::bus::lockstep::control_played_lockstep(
                bus,
                &mut master,
                period_us,
                period_us,
                IDLE,
                10_000_000,
            )?;
            json!({ "lockstep": o })
        }
        Pace::Realtime(d) => {
            let s = match options.tamper.as_ref().and_then(|t| t.frames(clock_us)) {
                Some(frames) => control_realtime(&mut TamperedTransport::new(bus, frames), &mut master, clock_us, d, 0),
                None => control_realtime(bus, &mut master, clock_us, d, 0),
            }?;
            let v = json!(s);
            if let Some(p) = &options.stats {
                std::fs::write(p, serde_json::to_string_pretty(&v).unwrap_or_default()).map_err(|e| Error::io(p, e))?;
            }
            json!({ "cycle_stats": v })
        }
    };
    if let Some(o) = report.as_object_mut() {
        o.insert("scenario".into(), json!(scenario.name));
        o.insert("law".into(), json!(law));
        o.insert("runtime".into(), runtime_json(&master));
        o.insert("transport".into(), json!(bus.stats()));
        o.insert("hold_cycles".into(), json!(options.hold_cycles));
        if let Some(t) = &options.tamper {
            o.insert("quirk".into(), json!(t.name()));
        }
    }
    if let Some(out) = out {
        let dir = run_dir(out, scenario, law)?;
        std::fs::write(dir.join("control.json"), serde_json::to_string_pretty(&report).unwrap_or_default())
            .map_err(|e| Error::io("control.json", e))?;
    }
    Ok(report)
}
