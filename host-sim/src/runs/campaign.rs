//! The fault campaign (`armbus faults`): every fault class of [`crate::sim::faults`] injected into a
//! bus-rate run of a profile, one run per class, and what the system did — the tables of
//! `docs/faults*.md`. One runner for every profile: a profile gives its cases, its rig (as a
//! [`CampaignRig`]: what its master and drives are doing) and the text around its table, as a
//! [`Campaign`]; the cases of each profile are in `crate::profiles::<name>::campaign`. A profile
//! the simulator plays gives only what is its own ([`PlayedCampaign`]): its rig ([`PlayedRig`],
//! over [`ProfileRig`]) and its [`Campaign`] are written here once.
//!
//! For each run: the fault starts [`ONSET_S`] after the first operational cycle; **detection** is
//! the first cycle at or after the fault's first effect (its onset for a node's fault, else the
//! first frame the injector touched) in which the master counts an anomaly or leaves operational;
//! the **state reached** is the master's phase and the drives' states at the end; the **largest
//! torque** is the largest |command| decoded from the master's frames on the bus after the onset;
//! **non-finite** counts commands on the bus and in the master that are not finite numbers;
//! **recovery** says how the run ended, in the profile's words; the last column is the largest
//! joint speed over its limit while the stop commands the drives.

use std::fmt::Write as _;

use armbus_protocol::RawFrame;
use serde::Serialize;

use crate::bus::inproc::InProcessBus;
use crate::bus::inproc::MasterInbox;
use crate::bus::master::HostMaster;
use crate::formats::faults::FaultSpec;
use crate::formats::scenario::{stop_category_name, Catalog, Scenario};
use crate::rig::played::{profile_rig_for, ProfileRig};
use crate::rig::profile::{HostProfile, PlayedNode};
use crate::rig::ScenarioRig;
pub use crate::runs::after_stop::speed_fraction;
pub use crate::runs::after_stop::AfterStop;
use crate::runs::after_stop::{AfterStopProbe, UnderGravity, AFTER_STOP_S, GRAVITY_M_S2};
use crate::sim::faults::FaultStats;
use crate::sim::node::SimulatedNode;
use crate::sim::plant::{Plant, PlantError};
use crate::Error;

/// Fault onset after the first operational cycle, s.
pub const ONSET_S: f64 = 0.5;
/// Length of a run after the first operational cycle, s.
pub const RUN_S: f64 = 1.5;

/// One case of the campaign.
#[derive(Debug, Clone)]
pub struct Case {
    /// Short name (the table's first column).
    pub name: &'static str,
    /// The faults.
    pub faults: Vec<FaultSpec>,
    /// A start configuration other than the scenario's.
    pub start: Option<[f64; 7]>,
    /// Simulated on the SocketCAN transport only (not in process): reported as not run here.
    pub socketcan_only: bool,
    /// A drive (0-based) that has the profile's own kind of drive fault at the onset
    /// ([`CampaignRig::drive_fault`]), beside the injected `faults`.
    pub drive_fault: Option<usize>,
    /// The campaign under gravity ([`crate::runs::gravity`], [`crate::runs::after_stop`]): gravity on, no push, its stop
    /// categories, and the run lasts [`crate::runs::after_stop::AFTER_STOP_S`] past the stop.
    pub under_gravity: Option<UnderGravity>,
    /// The master stops answering at the onset (its process died): from then on it neither
    /// reads nor sends, while the drives and the arm run on ([`step_without_master`]).
    pub master_gone: bool,
}

impl Case {
    /// A case of `faults` from the scenario's start.
    pub fn of(name: &'static str, faults: Vec<FaultSpec>) -> Self {
        Self {
            name,
            faults,
            start: None,
            socketcan_only: false,
            drive_fault: None,
            under_gravity: None,
            master_gone: false,
        }
    }
}

/// What one case did.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// The case.
    pub fault: String,
    /// Cycles from the fault's first effect to its detection (1: the same cycle); `None`: never.
    pub detected_after_cycles: Option<u64>,
    /// What the master noticed first.
    pub detected_by: String,
    /// The master's phase at the end.
    pub master_phase: String,
    /// Why it stopped.
    pub stop_reason: Option<String>,
    /// The drives' states at the end (compressed: "7 × SafeState").
    pub drive_states: String,
    /// Largest |torque command| on the bus after the onset, N·m.
    pub max_torque_on_bus_nm: f64,
    /// Non-finite torque commands on the bus and in the master's output.
    pub non_finite_torques: u64,
    /// Ride-through or safe stop.
    pub recovery: String,
    /// What the injector did.
    pub injected: FaultStats,
    /// Cycles run after the first operational one.
    pub cycles: u64,
    /// After the master left operational: the largest |q̇_j| / velocity limit_j of any joint
    /// (`None` while it rode through). Below 1: every drive held its joint in its safe state.
    pub max_speed_after_stop: Option<f64>,
    /// The category of the stop the master ran at the end (`"SS1"`, `"SS2"`, `"STO"`; `None`: no
    /// stop).
    pub stop_category: Option<String>,
    /// Every category it ran, in order (`["SS2", "SS1"]`: the hold, then a further anomaly's stop).
    pub stop_categories: Vec<String>,
    /// Under gravity ([`Case::under_gravity`]): the tool's sag and the joints after the stop.
    pub under_gravity: Option<AfterStop>,
}

/// The rate faults on the bus, 0.5 s each from the onset: drop, corruption, delay by 1.5 periods
/// (`delay_us`), duplication: the first rows of every profile's campaign.
pub fn bus_cases(delay_us: u64) -> Vec<Case> {
    let c = Case::of;
    let d = |f: FaultSpec| lasting(f, 0.5);
    vec![
        c("frame drop 1 %", vec![d(FaultSpec { rate: Some(0.01), ..spec("drop") })]),
        c("frame drop 10 %", vec![d(FaultSpec { rate: Some(0.10), ..spec("drop") })]),
        c("corruption 1 % (bit flip past the CAN CRC)", vec![d(FaultSpec { rate: Some(0.01), ..spec("corrupt") })]),
        c(
            "delay 1 % by 1.5 periods",
            vec![d(FaultSpec { rate: Some(0.01), delay_us: Some(delay_us), ..spec("delay") })],
        ),
        c("duplication 5 %", vec![d(FaultSpec { rate: Some(0.05), ..spec("duplicate") })]),
    ]
}

/// `f`, ending `s` seconds after its start.
pub fn lasting(mut f: FaultSpec, s: f64) -> FaultSpec {
    f.duration_s = Some(s);
    f
}

/// A fault of `kind` at the onset, seeded.
pub fn spec(kind: &str) -> FaultSpec {
    FaultSpec { t_s: ONSET_S, seed: 20261213, ..FaultSpec::new(kind) }
}

/// Where a profile's master is, as the campaign reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Bringing the drives up (nothing commanded yet).
    BringUp,
    /// The law commands the drives.
    Operational,
    /// The stop is commanding the drives' safe behaviour (a safe state, a quick stop, damping).
    Stopping,
    /// The stop is over: the drives are off (disabled), or bring-up failed.
    Off,
}

/// What the campaign reads of a rig beside its steps: its master and its arm; and a period of
/// its drives and arm without the master ([`step_without_master`]).
pub trait RigParts {
    /// The master.
    type Master: HostMaster;
    /// The master.
    fn master(&self) -> &Self::Master;
    /// The arm.
    fn plant(&self) -> &Plant<7>;
    /// One control period with the master gone ([`step_without_master`] on its drives, bus and
    /// the master's inbox).
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn step_drives_only(&mut self) -> Result<(), PlantError>;
}

impl<P: HostProfile<7>> RigParts for ProfileRig<P, 7> {
    type Master = P::Master;
    fn master(&self) -> &Self::Master {
        &self.master
    }
    fn plant(&self) -> &Plant<7> {
        PlayedNode::plant(&self.sim)
    }
    fn step_drives_only(&mut self) -> Result<(), PlantError> {
        step_without_master(&mut self.sim, &mut self.bus, &mut self.port.inbox)
    }
}

/// One control period of the drives and arm `sim` on `bus` without their master, as when the
/// master's process has died: the drives' timers run (their watchdogs), their frames go on the
/// bus, the arm moves to the period's end and the drives reply; nothing reaches the master (what
/// arrives for it, `inbox`, is discarded) and it sends nothing. The same for every profile.
///
/// # Errors
/// When the arm's dynamics fail.
pub fn step_without_master<S: SimulatedNode<7>>(
    sim: &mut S,
    bus: &mut InProcessBus,
    inbox: &mut MasterInbox,
) -> Result<(), PlantError> {
    let (t, period) = (sim.t_us(), sim.period_us());
    bus.faults.t0_us = sim.t0_us();
    for (j, f) in sim.poll() {
        bus.send(t, Some(j), f);
    }
    bus.run(if bus.timed() { t + period } else { t }, sim, inbox);
    let replies = sim.advance()?;
    let t1 = sim.t_us();
    for (j, f) in replies {
        bus.send(t1, Some(j), f);
    }
    if !bus.timed() {
        bus.run(t1, sim, inbox);
    }
    inbox.clear();
    Ok(())
}

/// What the campaign needs of a profile's rig: the rig itself (a [`ScenarioRig`], which steps
/// it and tells its time and bus, and its [`RigParts`]), and what its master and drives are doing.
pub trait CampaignRig {
    /// The drives hold the arm once off (brakes): the speed there counts as the stop's.
    const HELD_WHEN_OFF: bool;
    /// The rig.
    type Inner: ScenarioRig<7> + RigParts;
    /// The rig.
    fn inner(&self) -> &Self::Inner;
    /// The rig, to step it.
    fn inner_mut(&mut self) -> &mut Self::Inner;
    /// One control period.
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn step(&mut self) -> Result<(), PlantError> {
        self.inner_mut().step()
    }
    /// One control period with the master gone ([`step_without_master`]).
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn step_without_master(&mut self) -> Result<(), PlantError> {
        self.inner_mut().step_drives_only()
    }
    /// `true` while the brakes hold the arm (not every drive enabled yet).
    fn braked(&self) -> bool {
        self.inner().braked()
    }
    /// Simulated time at the start of the present period, µs.
    fn t_us(&self) -> u64 {
        self.inner().t_us()
    }
    /// The first period with every drive enabled, µs.
    fn t0_us(&self) -> Option<u64> {
        self.inner().t0_us()
    }
    /// The bus.
    fn bus(&mut self) -> &mut InProcessBus {
        self.inner_mut().bus_mut()
    }
    /// The master's stage.
    fn stage(&self) -> Stage;
    /// Drive `j` (0-based) has its own fault now (the profile's kind of drive fault).
    fn drive_fault(&mut self, _j: usize) {}
    /// The master's anomaly counters, each with what it counts.
    fn anomalies(&self) -> Vec<(u64, &'static str)>;
    /// Why the master stopped, as text (`Some(reason)` or `None`).
    fn stop_reason(&self) -> String {
        match self.inner().master().stop_name() {
            Some(r) => format!("Some({r})"),
            None => "None".into(),
        }
    }
    /// The arm.
    fn plant(&self) -> &Plant<7> {
        self.inner().plant()
    }
    /// Each torque a master's frame commands, N·m, given to `each`.
    fn torques(&self, f: &RawFrame, each: &mut dyn FnMut(f64));
    /// Non-finite torques in the master's last command (0 where the profile's codes cannot be).
    fn non_finite_commands(&self) -> u64 {
        0
    }
    /// After bring-up was refused: let the stop's commands reach the drives.
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn after_refusal(&mut self) -> Result<(), PlantError> {
        Ok(())
    }
    /// The master's phase at the end, as the table says it.
    fn master_phase(&self) -> String {
        self.inner().master().phase_name()
    }
    /// The drives' states at the end ([`count_states`]).
    fn drive_states(&self) -> String;
    /// How the run ended, ride-through or which stop, in the profile's words.
    fn recovery(&self, m: &Measured, period_us: u64) -> String;
    /// How the run ended, in the profile's words: [`Self::master_phase`], the master's stop
    /// reason, [`Self::drive_states`], [`Self::recovery`].
    fn ending(&self, m: &Measured, period_us: u64) -> Ending {
        Ending {
            master_phase: self.master_phase(),
            stop_reason: self.inner().master().stop_name(),
            drive_states: self.drive_states(),
            recovery: self.recovery(m, period_us),
        }
    }
}

/// How a run ended, in the profile's words (the table's state and recovery columns).
#[derive(Debug, Clone)]
pub struct Ending {
    /// The master's phase.
    pub master_phase: String,
    /// Why it stopped.
    pub stop_reason: Option<String>,
    /// The drives' states ([`count_states`]).
    pub drive_states: String,
    /// Ride-through or which stop.
    pub recovery: String,
}

/// A profile's fault campaign: its cases, the rig of a case, the text around its table.
pub trait Campaign {
    /// The profile's rig, as the runner reads it.
    type Rig: CampaignRig;
    /// The cases, in the table's order.
    fn cases(&self) -> Vec<Case>;
    /// The rig of `case`, ready to run, and its control period, µs.
    ///
    /// # Errors
    /// Setup failures.
    fn rig(&self, case: &Case) -> Result<(Self::Rig, u64), Error>;
    /// How its cases run under gravity ([`crate::runs::gravity`]).
    fn under_gravity(&self) -> UnderGravity;
    /// Writes the campaign's document: how the table was made, then the table, then the
    /// campaign under gravity ([`crate::runs::gravity::doc_section`] around `gravity_table`).
    ///
    /// # Errors
    /// The file cannot be written.
    fn write_doc(&self, path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error>;
}

/// A profile's fault campaign on a bus the simulator plays ([`HostProfile`]): what is its own —
/// its scenario and cases, how its master's stage and anomalies read, its drives' own fault, how a
/// master's frame commands torque, its words for how a run ended, the text around its table. The
/// rig the runner reads ([`PlayedRig`]) and the [`Campaign`] are written once over it.
pub trait PlayedCampaign {
    /// The profile.
    type Profile: HostProfile<7>;
    /// What decodes the torques of the master's frames (each drive's scale), read off the rig.
    type Decoder;
    /// The scenario the campaign runs.
    const SCENARIO: &'static str;
    /// Where that scenario is found (the registry's catalog).
    const CATALOG: &'static Catalog;
    /// The drives hold the arm once off ([`CampaignRig::HELD_WHEN_OFF`]).
    const HELD_WHEN_OFF: bool;
    /// The cases, in the table's order ([`Campaign::cases`]).
    fn cases() -> Vec<Case>;
    /// How its cases run under gravity ([`Campaign::under_gravity`]).
    fn under_gravity() -> UnderGravity;
    /// Writes the campaign's document ([`Campaign::write_doc`]).
    ///
    /// # Errors
    /// The file cannot be written.
    fn write_doc(path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error>;
    /// The decoder of a rig just built.
    fn decoder(rig: &ProfileRig<Self::Profile, 7>) -> Self::Decoder;
    /// The torque a master's frame commands, N·m (`None`: no torque command).
    fn torque_nm(decoder: &Self::Decoder, f: &RawFrame) -> Option<f64>;
    /// The master's stage ([`CampaignRig::stage`]).
    fn stage(rig: &ProfileRig<Self::Profile, 7>) -> Stage;
    /// Drive `j` (0-based) has its own fault now ([`CampaignRig::drive_fault`]).
    fn drive_fault(rig: &mut ProfileRig<Self::Profile, 7>, j: usize);
    /// The master's anomaly counters ([`CampaignRig::anomalies`]).
    fn anomalies(rig: &ProfileRig<Self::Profile, 7>) -> Vec<(u64, &'static str)>;
    /// The master's phase at the end ([`CampaignRig::master_phase`]).
    fn master_phase(rig: &ProfileRig<Self::Profile, 7>) -> String;
    /// The drives' states at the end ([`CampaignRig::drive_states`]).
    fn drive_states(rig: &ProfileRig<Self::Profile, 7>) -> String;
    /// How the run ended ([`CampaignRig::recovery`]).
    fn recovery(rig: &ProfileRig<Self::Profile, 7>, m: &Measured, period_us: u64) -> String;
}

/// The rig of a case on a profile the simulator plays, as the runner reads it: the profile's
/// [`ProfileRig`] and what decodes its master's torques.
pub struct PlayedRig<C: PlayedCampaign> {
    rig: ProfileRig<C::Profile, 7>,
    decoder: C::Decoder,
}

impl<C: PlayedCampaign> CampaignRig for PlayedRig<C> {
    const HELD_WHEN_OFF: bool = C::HELD_WHEN_OFF;
    type Inner = ProfileRig<C::Profile, 7>;
    fn inner(&self) -> &Self::Inner {
        &self.rig
    }
    fn inner_mut(&mut self) -> &mut Self::Inner {
        &mut self.rig
    }
    fn stage(&self) -> Stage {
        C::stage(&self.rig)
    }
    fn drive_fault(&mut self, j: usize) {
        C::drive_fault(&mut self.rig, j);
    }
    fn anomalies(&self) -> Vec<(u64, &'static str)> {
        C::anomalies(&self.rig)
    }
    fn torques(&self, f: &RawFrame, each: &mut dyn FnMut(f64)) {
        if let Some(tau) = C::torque_nm(&self.decoder, f) {
            each(tau);
        }
    }
    fn master_phase(&self) -> String {
        C::master_phase(&self.rig)
    }
    fn drive_states(&self) -> String {
        C::drive_states(&self.rig)
    }
    fn recovery(&self, m: &Measured, period_us: u64) -> String {
        C::recovery(&self.rig, m, period_us)
    }
}

/// The campaign of a profile the simulator plays: its cases, and the rig of a case: the profile's
/// rig of the scenario as the case runs it ([`scenario`]) on its arm, the Gauss law at its gains,
/// without the recorder, the bus logging its frames.
impl<C: PlayedCampaign> Campaign for C {
    type Rig = PlayedRig<C>;
    fn cases(&self) -> Vec<Case> {
        <C as PlayedCampaign>::cases()
    }
    fn rig(&self, case: &Case) -> Result<(PlayedRig<C>, u64), Error> {
        let s = scenario(C::CATALOG, C::SCENARIO, case)?;
        let chain = crate::runs::scenario_arm(&s)?;
        let mut rig = profile_rig_for::<C::Profile, 7>(&s, &chain, "gauss", 1.0)?;
        drop(rig.sim.take_recorder());
        rig.bus.log = Some(Vec::new());
        let decoder = C::decoder(&rig);
        Ok((PlayedRig { rig, decoder }, s.period().clock_us()))
    }
    fn under_gravity(&self) -> UnderGravity {
        <C as PlayedCampaign>::under_gravity()
    }
    fn write_doc(&self, path: &std::path::Path, table: &str, gravity_table: &str) -> Result<(), Error> {
        <C as PlayedCampaign>::write_doc(path, table, gravity_table)
    }
}

/// What one run measured.
#[derive(Debug, Clone, Default)]
pub struct Measured {
    /// Cycles from the first effect to the detection (1: the same cycle); `None`: not detected.
    pub latency: Option<u64>,
    /// What the master noticed first.
    pub by: String,
    /// The largest |torque| commanded on the bus after the onset, N·m.
    pub max_tau: f64,
    /// Non-finite torque commands on the bus and in the master's output.
    pub non_finite: u64,
    /// Cycles run after the first operational one.
    pub cycles: u64,
    /// The largest |q̇|/limit while the stop commands ([`Stage::Stopping`], or once off where
    /// the drives hold the arm).
    pub while_stopping: Option<f64>,
    /// The largest |q̇|/limit once the drives are off after a stop ([`Stage::Off`]), where they
    /// do not hold the arm.
    pub when_off: Option<f64>,
    /// Under gravity: the tool and the joints after the stop.
    pub after_stop: Option<AfterStop>,
    /// Every stop category the master ran, in order.
    pub stop_categories: Vec<String>,
}

/// The scenario `name` of `catalog` as a case runs it: [`RUN_S`] long, with the case's faults and
/// start.
///
/// # Errors
/// The scenario's.
pub fn scenario(catalog: &Catalog, name: &str, case: &Case) -> Result<Scenario, Error> {
    let mut s = Scenario::load_with(name, catalog)?;
    s.duration_s = RUN_S;
    s.faults = case.faults.clone();
    // The campaigns' tables are the safe stop's (SS1 for every class), whatever the arm's default.
    s.stop = crate::formats::scenario::StopSpec::all("SS1");
    if let Some(q) = case.start {
        s.start.q = q.to_vec();
    }
    if let Some(how) = &case.under_gravity {
        s.arm.gravity = Some(GRAVITY_M_S2);
        s.forces.clear();
        s.stop = how.stop.clone();
        s.duration_s = RUN_S + AFTER_STOP_S;
    }
    Ok(s)
}

/// The injector's touches so far.
fn injected_total(s: &FaultStats) -> u64 {
    s.dropped + s.corrupted + s.delayed + s.duplicated + s.stale + s.babbled
}

/// Runs `case` of `campaign`.
///
/// # Errors
/// Setup failures, or the arm's dynamics failing during bring-up.
pub fn run<C: Campaign>(campaign: &C, case: &Case) -> Result<Outcome, Error> {
    let (mut rig, period_us) = campaign.rig(case)?;
    let m = measure(&mut rig, case, period_us)?;
    let end = rig.ending(&m, period_us);
    Ok(Outcome {
        fault: case.name.into(),
        detected_after_cycles: m.latency,
        detected_by: m.by,
        master_phase: end.master_phase,
        stop_reason: end.stop_reason,
        drive_states: end.drive_states,
        max_torque_on_bus_nm: m.max_tau,
        non_finite_torques: m.non_finite,
        recovery: end.recovery,
        injected: rig.bus().faults.stats,
        cycles: m.cycles,
        max_speed_after_stop: m.while_stopping,
        stop_category: rig.inner().master().stop_category().map(|c| stop_category_name(c).to_string()),
        stop_categories: m.stop_categories,
        under_gravity: m.after_stop,
    })
}

/// Runs every case of `campaign`: the cases, and what each did (a SocketCAN-only case: not run).
pub fn run_all<C: Campaign>(campaign: &C) -> (Vec<Case>, Vec<Result<Outcome, Error>>) {
    let cases = campaign.cases();
    let outs = cases
        .iter()
        .map(|c| {
            if c.socketcan_only {
                Err(Error::run(
                    "SocketCAN only (a CAN controller's reports): run on vcan0 by `armbus faults --socketcan vcan0`, \
                     table in docs/faults-socketcan.md",
                ))
            } else {
                run(campaign, c)
            }
        })
        .collect();
    (cases, outs)
}

/// Runs `case` on `rig` (built for it) with control period `period_us`.
///
/// # Errors
/// The arm's dynamics failed during bring-up.
pub fn measure<R: CampaignRig>(rig: &mut R, case: &Case, period_us: u64) -> Result<Measured, Error> {
    let mut steps = 0;
    while rig.braked() {
        if steps > 10_000 || !matches!(rig.stage(), Stage::BringUp | Stage::Operational) {
            let by = format!("refused before enabling: {}", rig.stop_reason());
            rig.after_refusal()?;
            return Ok(Measured {
                latency: Some(0),
                by,
                while_stopping: Some(speed_fraction(rig.plant())),
                ..Default::default()
            });
        }
        rig.step()?;
        steps += 1;
    }
    let onset_us = rig.t0_us().unwrap_or(0) + (ONSET_S * 1e6) as u64;
    let cycles = (RUN_S * 1e6 / period_us as f64) as u64;
    let node_fault = case.drive_fault.is_some()
        || case.master_gone
        || case.start.is_some()
        || case.faults.iter().any(|f| {
            matches!(f.kind.as_str(), "silent" | "drive-fault" | "sensor-nan" | "sensor-extreme" | "babble" | "stale")
        });
    let mut m = Measured { cycles, ..Default::default() };
    let (mut first_effect, mut detected): (Option<u64>, Option<(u64, String)>) = (None, None);
    let mut before: Vec<u64> = rig.anomalies().iter().map(|a| a.0).collect();
    let mut faulted = false;
    let mut probe = case.under_gravity.as_ref().map(|_| AfterStopProbe::default());
    let (mut k, mut end) = (0, cycles);
    while k < end {
        let t = rig.t_us();
        if let (Some(j), false) = (case.drive_fault, faulted) {
            if t >= onset_us {
                rig.drive_fault(j);
                faulted = true;
            }
        }
        let gone = case.master_gone && t >= onset_us;
        let stepped = if gone { rig.step_without_master() } else { rig.step() };
        if let Err(e) = stepped {
            detected.get_or_insert((k, format!("the arm's dynamics failed: {e}")));
            break;
        }
        if let Some(p) = probe.as_mut() {
            let stopped = gone || !matches!(rig.stage(), Stage::BringUp | Stage::Operational);
            if p.observe(rig.t_us(), stopped, rig.plant()) {
                end = k + 2 + (AFTER_STOP_S * 1e6 / period_us as f64).ceil() as u64;
            }
        }
        let injected = injected_total(&rig.bus().faults.stats);
        if (if node_fault { t >= onset_us } else { injected > 0 }) && first_effect.is_none() {
            first_effect = Some(k);
        }
        let now = rig.anomalies();
        if let (Some(_), None) = (first_effect, &detected) {
            let counted = now.iter().zip(before.iter()).find(|((n, _), b)| n > *b).map(|((_, what), _)| *what);
            if let Some(what) = counted {
                detected = Some((k, what.to_string()));
            } else if rig.stage() != Stage::Operational {
                detected = Some((k, rig.stop_reason()));
            }
        }
        before = now.iter().map(|a| a.0).collect();
        if let Some(c) = rig.inner().master().stop_category().map(stop_category_name) {
            if m.stop_categories.last().is_none_or(|l| l != c) {
                m.stop_categories.push(c.to_string());
            }
        }
        let f = speed_fraction(rig.plant());
        let slot = match rig.stage() {
            Stage::Stopping => Some(&mut m.while_stopping),
            Stage::Off if R::HELD_WHEN_OFF => Some(&mut m.while_stopping),
            Stage::Off => Some(&mut m.when_off),
            Stage::BringUp | Stage::Operational => None,
        };
        if let Some(slot) = slot {
            *slot = Some(slot.map_or(f, |x: f64| x.max(f)));
        }
        m.non_finite += rig.non_finite_commands();
        for (tf, f) in rig.bus().log.as_mut().map(std::mem::take).unwrap_or_default() {
            if tf >= onset_us {
                rig.torques(&f, &mut |tau| {
                    if tau.is_finite() {
                        m.max_tau = m.max_tau.max(tau.abs());
                    } else {
                        m.non_finite += 1;
                    }
                });
            }
        }
        k += 1;
    }
    m.cycles = end;
    m.after_stop = probe.map(|p| p.figures());
    m.latency = match (first_effect, &detected) {
        (Some(f), Some((d, _))) => Some(d.saturating_sub(f) + 1),
        _ => None,
    };
    m.by = detected.map(|d| d.1).unwrap_or_else(|| "—".into());
    Ok(m)
}

/// `n × state` for each state among `states`, in the order they first appear.
pub fn count_states(states: impl IntoIterator<Item = String>) -> String {
    let mut seen: Vec<(String, usize)> = Vec::new();
    for s in states {
        match seen.iter_mut().find(|(n, _)| *n == s) {
            Some((_, c)) => *c += 1,
            None => seen.push((s, 1)),
        }
    }
    seen.iter().map(|(s, c)| format!("{c} × {s}")).collect::<Vec<_>>().join(", ")
}

/// The campaign as a Markdown table (the body of `docs/faults.md`).
pub fn table(outcomes: &[Result<Outcome, Error>], cases: &[Case]) -> String {
    let mut s = String::new();
    s.push_str("| fault | detected after (cycles) | detected by | state reached | largest \\|τ\\| on the bus after onset (N·m) | non-finite torques | recovery | largest \\|q̇\\|/limit after the stop |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for (o, c) in outcomes.iter().zip(cases) {
        match o {
            Ok(o) => {
                let _ = writeln!(
                    s,
                    "| {} | {} | {} | master {}{}; drives {} | {:.3} | {} | {} | {} |",
                    o.fault,
                    o.detected_after_cycles.map(|c| c.to_string()).unwrap_or_else(|| "not detected".into()),
                    o.detected_by,
                    o.master_phase,
                    o.stop_reason.as_ref().map(|r| format!(" ({r})")).unwrap_or_default(),
                    o.drive_states,
                    o.max_torque_on_bus_nm,
                    o.non_finite_torques,
                    o.recovery,
                    o.max_speed_after_stop
                        .map(|f| format!("{f:.3}{}", if f < 1.0 { " (held)" } else { " (a limit reached)" }))
                        .unwrap_or_else(|| "—".into())
                );
            }
            Err(e) => {
                let _ = writeln!(s, "| {} | — | {e} | — | — | — | — | — |", c.name);
            }
        }
    }
    s
}
