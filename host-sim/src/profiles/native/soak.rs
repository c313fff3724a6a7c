//! `armbus soak`: a long run at bus rate (`bus-fd-1khz`: Gauss law, 1 kHz, the timed CAN FD
//! in-process bus, firmware master, seven drives, the arm) under random wrench disturbances, to
//! show no divergence, no spurious fault and bounded energy over simulated hours.
//!
//! The disturbance is a seeded sequence of force steps at the tool: every 0.2–2 s a new force of
//! 0–20 N in a random direction (and, one time in four, a 0.05 s impulse of up to 20 N on top).
//! `--scenario paper-sim2-fd-1khz --max-impulse-n 40` soaks the paper's own gains with drive-local
//! damping (issue 17) under impulses of up to 40 N.

use armbus_firmware::runtime::Phase;
use nalgebra::{Vector3, Vector6};
use serde::Serialize;

use crate::sim::rand::SplitMix64;
use crate::Error;

/// What a soak run found.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SoakReport {
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall time it took, s.
    pub wall_s: f64,
    /// The seed.
    pub seed: u64,
    /// Disturbance changes applied.
    pub disturbances: u64,
    /// The master still operational at the end.
    pub operational: bool,
    /// Why it stopped, if it did.
    #[serde(serialize_with = "as_text")]
    pub stop_reason: Option<armbus_firmware::runtime::StopReason>,
    /// Missed replies, stale replies, malformed frames, law errors, drive faults (all should be 0).
    pub anomalies: u64,
    /// Largest distance of the tip from its start, m.
    pub max_tip_excursion_m: f64,
    /// Largest kinetic energy, J.
    pub max_kinetic_j: f64,
    /// Largest |torque command|, N·m.
    pub max_torque_nm: f64,
    /// Tip distance from the start at the end, m (the last force still acting).
    pub final_tip_excursion_m: f64,
}

fn as_text<S: serde::Serializer>(r: &Option<armbus_firmware::runtime::StopReason>, s: S) -> Result<S::Ok, S::Error> {
    match r {
        Some(r) => s.serialize_str(&format!("{r:?}")),
        None => s.serialize_none(),
    }
}

struct Disturbance {
    rng: SplitMix64,
    next_s: f64,
    force: Vector3<f64>,
    impulse: Option<(f64, Vector3<f64>)>,
    changes: u64,
    max_force_n: f64,
    max_impulse_n: f64,
}

impl Disturbance {
    fn direction(&mut self) -> Vector3<f64> {
        let v = Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal());
        let n = v.norm();
        if n > 1e-9 {
            v / n
        } else {
            Vector3::z()
        }
    }

    fn at(&mut self, t: f64) -> Vector6<f64> {
        while t >= self.next_s {
            let mag = self.max_force_n * self.rng.uniform();
            self.force = self.direction() * mag;
            if self.rng.uniform() < 0.25 {
                let d = self.direction() * self.max_impulse_n * self.rng.uniform();
                self.impulse = Some((self.next_s + 0.05, d));
            }
            self.next_s += 0.2 + 1.8 * self.rng.uniform();
            self.changes += 1;
        }
        let mut f = self.force;
        if let Some((until, d)) = self.impulse {
            if t < until {
                f += d;
            } else {
                self.impulse = None;
            }
        }
        Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0)
    }
}

/// Runs `simulated_s` seconds with disturbances from `seed`.
///
/// # Errors
/// Setup failures or the arm's dynamics failing (a divergence), as text.
pub fn run(simulated_s: f64, seed: u64) -> Result<SoakReport, Error> {
    run_on(simulated_s, seed, "bus-fd-1khz", 20.0, 20.0)
}

/// [`run`] on `scenario` (its arm, gains, bus and drives; its forces replaced by the
/// disturbances), with force steps of up to `max_force_n` and impulses of up to `max_impulse_n`.
///
/// # Errors
/// As [`run`]; a force outside (0, 1000] N.
pub fn run_on(
    simulated_s: f64,
    seed: u64,
    scenario: &str,
    max_force_n: f64,
    max_impulse_n: f64,
) -> Result<SoakReport, Error> {
    for (flag, f) in [("--max-force-n", max_force_n), ("--max-impulse-n", max_impulse_n)] {
        if !(f.is_finite() && f > 0.0 && f <= 1000.0) {
            return Err(Error::invalid(flag, format!("{f}: a force in (0, 1000] N")));
        }
    }
    let max_s = crate::formats::scenario::limits::MAX_DURATION_S;
    if !(simulated_s.is_finite() && simulated_s > 0.0 && simulated_s <= max_s) {
        return Err(Error::invalid("--seconds", format!("{simulated_s}: a number of seconds in (0, {max_s}]")));
    }
    let t_wall = std::time::Instant::now();
    let mut s = <crate::formats::scenario::Scenario as crate::profiles::LoadScenario>::load(scenario)?;
    s.forces.clear();
    s.duration_s = simulated_s;
    let chain = crate::rig::assemble::builtin_chain();
    let mut rig: super::rig::Rig<7> = super::rig::rig_for(&s, &chain, "gauss")?;
    rig.sim.recorder = None;
    let dist = std::sync::Mutex::new(Disturbance {
        rng: SplitMix64::new(seed),
        next_s: 0.5,
        force: Vector3::zeros(),
        impulse: None,
        changes: 0,
        max_force_n,
        max_impulse_n,
    });
    let dist = std::sync::Arc::new(dist);
    let d2 = dist.clone();
    rig.sim.wrench = Box::new(move |t| d2.lock().map(|mut d| d.at(t)).unwrap_or_else(|_| Vector6::zeros()));
    while rig.braked() {
        if rig.t_us() > 10_000_000 || matches!(rig.master.phase(), Phase::SafeStop | Phase::Failed) {
            return Err(Error::run(format!("bring-up failed: {:?}", rig.master.stop_reason())));
        }
        rig.step()?;
    }
    let p0 = rig.sim.plant.tip().0;
    let mut rep = SoakReport { seed, ..Default::default() };
    let cycles = (simulated_s * 1e6 / rig.sim.period_us as f64) as u64;
    for k in 0..cycles {
        rig.step().map_err(|e| Error::run(format!("the arm's dynamics failed after {:.3} s: {e}", k as f64 * 1e-3)))?;
        if k % 10 == 0 {
            let (p, _) = rig.sim.plant.tip();
            rep.max_tip_excursion_m = rep.max_tip_excursion_m.max((p - p0).norm());
            let (kin, _) = rig.sim.plant.kinetic_potential_j();
            rep.max_kinetic_j = rep.max_kinetic_j.max(kin);
        }
        if let Some(c) = rig.master.last_command() {
            rep.max_torque_nm = rep.max_torque_nm.max(c.torque_nm.amax());
        }
        if rig.master.phase() != Phase::Operational {
            break;
        }
    }
    let d = rig.master.diagnostics();
    rep.anomalies = d.missing_replies + d.stale_replies + d.malformed_frames + d.law_errors + d.drive_faults;
    rep.operational = rig.master.phase() == Phase::Operational;
    rep.stop_reason = rig.master.stop_reason();
    rep.simulated_s = (rig.t_us() - rig.sim.t0_us.unwrap_or(0)) as f64 * 1e-6;
    rep.final_tip_excursion_m = (rig.sim.plant.tip().0 - p0).norm();
    rep.disturbances = dist.lock().map(|d| d.changes).unwrap_or(0);
    rep.wall_s = t_wall.elapsed().as_secs_f64();
    Ok(rep)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_minute_under_disturbances_is_clean() {
        let r = super::run(60.0, 3).unwrap();
        eprintln!("{r:?}");
        assert!(r.operational, "{r:?}");
        assert_eq!(r.anomalies, 0);
        assert!(r.disturbances > 30);
        // 20 N on 200 N/m (plus impulses): a few tenths of a metre at most.
        assert!(r.max_tip_excursion_m < 0.5 && r.max_kinetic_j < 50.0, "{r:?}");
    }
}
