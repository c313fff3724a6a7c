//! The fault campaign's run on a profile whose drives the simulator plays (CiA 402, Damiao MIT):
//! one loop over a [`PlayedRig`], which says what its master and drives are doing; the profiles'
//! campaigns ([`super::campaign_cia402`], [`super::campaign_damiao`]) give their cases, rigs and
//! the text of their table.
//!
//! Detection, the largest torque and the speed after the stop are measured as in the native
//! campaign ([`super::campaign`]): from the fault's first effect (its onset for a node's fault,
//! else the first frame the injector touched) to the first cycle in which the master counts an
//! anomaly or leaves operational.

use armbus_protocol::RawFrame;

use super::campaign::{speed_fraction, Case, Outcome, ONSET_S, RUN_S};
use crate::bus::inproc::InProcessBus;
use crate::sim::plant::{Plant, PlantError};
use crate::Error;

/// Where the master of a played profile is, as the campaign reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Bringing the drives up (nothing commanded yet).
    BringUp,
    /// The law commands the drives.
    Operational,
    /// The stop is commanding the drives' safe behaviour (a quick stop, damping).
    Stopping,
    /// The stop is over: the drives are off (disabled), or bring-up failed.
    Off,
}

/// What the campaign needs of a rig of a played profile.
pub trait PlayedRig {
    /// One control period.
    ///
    /// # Errors
    /// When the arm's dynamics fail.
    fn step(&mut self) -> Result<(), PlantError>;
    /// `true` while the brakes hold the arm (not every drive enabled yet).
    fn braked(&self) -> bool;
    /// The master's stage.
    fn stage(&self) -> Stage;
    /// Simulated time at the start of the present period, µs.
    fn t_us(&self) -> u64;
    /// The first period with every drive enabled, µs.
    fn t0_us(&self) -> Option<u64>;
    /// Drive `j` (0-based) has its own fault now (the profile's kind of drive fault).
    fn drive_fault(&mut self, j: usize);
    /// The master's anomaly counters, each with what it counts.
    fn anomalies(&self) -> [(u64, &'static str); 3];
    /// Why the master stopped, as text.
    fn stop_reason(&self) -> String;
    /// The arm.
    fn plant(&self) -> &Plant<7>;
    /// The bus.
    fn bus(&mut self) -> &mut InProcessBus;
    /// The torque a master's frame commands, N·m (`None`: no torque command).
    fn torque_nm(&self, f: &RawFrame) -> Option<f64>;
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
    /// Cycles run after the first operational one.
    pub cycles: u64,
    /// The largest |q̇|/limit while the stop commands ([`Stage::Stopping`], or after a stop
    /// without that stage).
    pub while_stopping: Option<f64>,
    /// The largest |q̇|/limit once the drives are off after a stop ([`Stage::Off`]).
    pub when_off: Option<f64>,
}

/// Runs `case` on `rig` (built for it) with control period `period_us`; `drive_fault` is the drive
/// that has its own fault at the onset. `off_is_stopping`: the profile's drives hold the arm once
/// off (brakes), so the speed there counts as the stop's.
///
/// # Errors
/// The arm's dynamics failed during bring-up.
pub fn run<R: PlayedRig>(
    rig: &mut R,
    case: &Case,
    drive_fault: Option<usize>,
    period_us: u64,
    off_is_stopping: bool,
) -> Result<Measured, Error> {
    let mut steps = 0;
    while rig.braked() {
        if steps > 10_000 || !matches!(rig.stage(), Stage::BringUp | Stage::Operational) {
            return Ok(Measured {
                latency: Some(0),
                by: format!("refused before enabling: {}", rig.stop_reason()),
                while_stopping: Some(speed_fraction(rig.plant())),
                ..Default::default()
            });
        }
        rig.step()?;
        steps += 1;
    }
    let onset_us = rig.t0_us().unwrap_or(0) + (ONSET_S * 1e6) as u64;
    let cycles = (RUN_S * 1e6 / period_us as f64) as u64;
    let node_fault = drive_fault.is_some()
        || case.start.is_some()
        || case
            .faults
            .iter()
            .any(|f| matches!(f.kind.as_str(), "silent" | "sensor-nan" | "sensor-extreme" | "babble" | "stale"));
    let mut m = Measured { cycles, ..Default::default() };
    let (mut first_effect, mut detected): (Option<u64>, Option<(u64, String)>) = (None, None);
    let mut before = rig.anomalies().map(|a| a.0);
    let mut faulted = false;
    for k in 0..cycles {
        let t = rig.t_us();
        if let (Some(j), false) = (drive_fault, faulted) {
            if t >= onset_us {
                rig.drive_fault(j);
                faulted = true;
            }
        }
        if let Err(e) = rig.step() {
            detected.get_or_insert((k, format!("the arm's dynamics failed: {e}")));
            break;
        }
        let injected = {
            let i = &rig.bus().faults.stats;
            i.dropped + i.corrupted + i.delayed + i.duplicated + i.stale + i.babbled
        };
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
        before = now.map(|a| a.0);
        let f = speed_fraction(rig.plant());
        let slot = match rig.stage() {
            Stage::Stopping => Some(&mut m.while_stopping),
            Stage::Off if off_is_stopping => Some(&mut m.while_stopping),
            Stage::Off => Some(&mut m.when_off),
            Stage::BringUp | Stage::Operational => None,
        };
        if let Some(slot) = slot {
            *slot = Some(slot.map_or(f, |x: f64| x.max(f)));
        }
        for (tf, f) in rig.bus().log.as_mut().map(std::mem::take).unwrap_or_default() {
            if tf >= onset_us {
                if let Some(tau) = rig.torque_nm(&f) {
                    m.max_tau = m.max_tau.max(tau.abs());
                }
            }
        }
    }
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

/// The campaign's row of a run: `m` with the profile's words for the end.
#[allow(clippy::too_many_arguments)]
pub fn outcome(
    case: &Case,
    m: Measured,
    master_phase: String,
    stop_reason: Option<String>,
    drive_states: String,
    recovery: String,
    bus: &InProcessBus,
) -> Outcome {
    Outcome {
        fault: case.name.into(),
        detected_after_cycles: m.latency,
        detected_by: m.by,
        master_phase,
        stop_reason,
        drive_states,
        max_torque_on_bus_nm: m.max_tau,
        // Both profiles carry their torques as integer codes: a non-finite value cannot go out.
        non_finite_torques: 0,
        recovery,
        injected: bus.faults.stats,
        cycles: m.cycles,
        max_speed_after_stop: m.while_stopping,
    }
}
