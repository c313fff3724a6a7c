//! A scenario's targets in a run ([`TargetRun`]): the generator configured on the master from
//! `[motion]`, each `[[target]]` sent to the master's one entry point (`set_target`) at its time on
//! the run's virtual clock (lockstep), and what `summary.json` gains: `targets` (accepted, refused
//! with their reasons, the time each took), `tracking` (the tool against the reference, during
//! moves and at rest) and `reference_peaks` (the reference's speed, acceleration and jerk against
//! the limits). A scenario without `[motion]` runs as before, its summary unchanged.
//!
//! In: the rig after each period ([`crate::rig::ScenarioRig`]: its master's generator and
//! reference, the simulated tool's pose). Out: the targets sent, and JSON.

use armbus_firmware::motion::generator::{Config, Refusal, Target};
use armbus_firmware::pose::rotation_log;
use armbus_firmware::runtime::TargetError;
use nalgebra::{Matrix3, SVector, Vector3};
use serde_json::{json, Value};

use crate::formats::scenario::Scenario;
use crate::rig::ScenarioRig;
use crate::Error;

/// The tool is at rest (for `tracking.at_rest`) once its reference has stood still this long, s:
/// the law's transient after the reference stops is part of the move.
pub const REST_AFTER_S: f64 = 0.25;
/// A tool target is reached when the tool is and stays this close to it, m.
pub const REACHED_M: f64 = 1e-4;
/// ... and this close in orientation, rad.
pub const REACHED_RAD: f64 = 1e-3;
/// A posture target is reached when every joint is and stays this close to it, rad.
pub const REACHED_JOINT_RAD: f64 = 1e-3;

/// Largest and root-mean-square of a series of errors.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    max: f64,
    sum_sq: f64,
    n: u64,
}

impl Errors {
    fn add(&mut self, e: f64) {
        self.max = self.max.max(e);
        self.sum_sq += e * e;
        self.n += 1;
    }
    fn json(&self, unit: &str) -> Value {
        let rms = if self.n > 0 { (self.sum_sq / self.n as f64).sqrt() } else { 0.0 };
        json!({ format!("max_{unit}"): self.max, format!("rms_{unit}"): rms })
    }
}

/// The tool's position and orientation errors of one phase (moving, at rest), and the largest
/// joint error of the joints with joint stiffness.
#[derive(Debug, Clone, Copy, Default)]
struct Tracking {
    position: Errors,
    orientation: Errors,
    joints: Errors,
}

impl Tracking {
    fn json(&self) -> Value {
        json!({
            "cycles": self.position.n,
            "position": self.position.json("m"),
            "orientation": self.orientation.json("rad"),
            "posture_joints_with_stiffness": self.joints.json("rad"),
        })
    }
}

/// What became of one `[[target]]`.
#[derive(Debug, Clone)]
struct Sent<const N: usize> {
    /// Its place in the scenario file.
    index: usize,
    target: Target<f64, N>,
    t_s: f64,
    kind: &'static str,
    result: Result<(), TargetError>,
    /// The plan's duration, s (accepted targets).
    duration_s: f64,
    /// The last time the tool (or posture) was outside the reach tolerance, s.
    last_outside_s: f64,
    /// Where it was at the run's end, or at the next target.
    reached_s: Option<f64>,
}

/// The targets of one run, and what it measures of them.
pub struct TargetRun<const N: usize> {
    /// Time, place in the file, target; in time order.
    targets: Vec<(f64, usize, Target<f64, N>)>,
    next: usize,
    config: Config<f64, N>,
    sent: Vec<Sent<N>>,
    moving: Tracking,
    at_rest: Tracking,
    /// Largest |v|, |a|, |j| of the tool's reference (linear), then angular.
    tool_peaks: [f64; 6],
    /// Largest |q̇*|, |q̈*|, |q⃛*| per joint.
    joint_peaks: [[f64; 3]; N],
    /// Scenario time the reference last moved, s.
    last_moving_s: f64,
    /// The joints the posture error is taken over: those with joint stiffness (all if none has).
    stiff: SVector<bool, N>,
}

impl<const N: usize> TargetRun<N> {
    /// The targets of `scenario` (`None` without `[motion]`), the generator configured on `rig`'s
    /// master for the arm `model`.
    ///
    /// # Errors
    /// A `[motion]` or target that does not fit the arm, or that the generator refuses.
    pub fn start<R: ScenarioRig<N>>(
        scenario: &Scenario,
        model: &armbus_firmware::model::Model<f64, N>,
        rig: &mut R,
    ) -> Result<Option<Self>, Error> {
        let Some(m) = &scenario.motion else {
            return Ok(None);
        };
        let config = m.config::<N>(model)?;
        rig.targets()
            .set_motion(config, scenario.control.period_us)
            .map_err(|r| Error::invalid("motion", format!("the generator refuses it: {}", r.name())))?;
        let mut targets = Vec::with_capacity(scenario.targets.len());
        for (i, t) in scenario.targets.iter().enumerate() {
            targets.push((t.t_s, i, t.target::<N>(i)?));
        }
        // In time order, those of one time in the file's.
        targets.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let kj = scenario.gains::<N>()?.joint_stiffness.diagonal();
        let any = kj.iter().any(|k| *k != 0.0);
        let stiff = kj.map(|k| k != 0.0 || !any);
        Ok(Some(Self {
            targets,
            next: 0,
            config,
            sent: Vec::new(),
            moving: Tracking::default(),
            at_rest: Tracking::default(),
            tool_peaks: [0.0; 6],
            joint_peaks: [[0.0; 3]; N],
            last_moving_s: 0.0,
            stiff,
        }))
    }

    /// After one period of `rig` at scenario time `t_s` (the end of the period): the tracking of
    /// the reference the law used at this deadline, then the targets due sent.
    pub fn after_step<R: ScenarioRig<N>>(&mut self, rig: &mut R, t_s: f64) {
        let (q, p, r) = rig.arm_pose();
        let reference = *rig.targets().law_reference();
        let g = rig.targets().generator().copied();
        let moving = g.is_some_and(|g| g.tool_time_left_s() > 0.0 || g.posture_time_left_s() > 0.0);
        if moving {
            self.last_moving_s = t_s;
        }
        let e_p = (p - reference.position_m).norm();
        let e_r = rotation_log(&(r * reference.rotation.transpose())).norm();
        let e_q = (q - reference.q_rad).zip_map(&self.stiff, |e, k| if k { e.abs() } else { 0.0 }).max();
        let phase =
            if moving || t_s - self.last_moving_s < REST_AFTER_S { &mut self.moving } else { &mut self.at_rest };
        phase.position.add(e_p);
        phase.orientation.add(e_r);
        phase.joints.add(e_q);
        if let Some(g) = &g {
            let s = g.tool_state();
            let peaks = [
                s.velocity_m_s.norm(),
                s.acceleration_m_s2.norm(),
                s.jerk_m_s3.norm(),
                s.angular_velocity_rad_s.norm(),
                s.angular_acceleration_rad_s2.norm(),
                s.angular_jerk_rad_s3.norm(),
            ];
            for (m, v) in self.tool_peaks.iter_mut().zip(peaks) {
                *m = m.max(v);
            }
            for (m, j) in self.joint_peaks.iter_mut().zip(g.posture_state()) {
                for (m, v) in m.iter_mut().zip([j.velocity, j.acceleration, j.jerk]) {
                    *m = m.max(v.abs());
                }
            }
        }
        if let Some(last) = self.sent.last_mut() {
            if !near(&last.target, &p, &r, &q) {
                last.last_outside_s = t_s;
            }
        }
        while let Some((at, index, target)) = self.targets.get(self.next).copied() {
            if at > t_s + 1e-9 {
                break;
            }
            self.finish_last(t_s);
            let result = rig.targets().set_target(&target);
            let g = rig.targets().generator();
            let duration_s = match (&result, g, &target) {
                (Ok(()), Some(g), Target::Tool(_)) => g.tool_duration_s(),
                (Ok(()), Some(g), Target::Posture(_)) => g.posture_time_left_s(),
                _ => 0.0,
            };
            let kind = if matches!(target, Target::Tool(_)) { "pose" } else { "posture" };
            self.sent.push(Sent { index, target, t_s, kind, result, duration_s, last_outside_s: t_s, reached_s: None });
            self.next += 1;
        }
    }

    /// The last target sent is over (another comes, or the run ends at `t_s`): reached if the
    /// tool was within the tolerance at the end.
    fn finish_last(&mut self, t_s: f64) {
        if let Some(last) = self.sent.last_mut() {
            if last.result.is_ok() && last.last_outside_s < t_s {
                last.reached_s = Some(last.last_outside_s - last.t_s);
            }
        }
    }

    /// `targets`, `tracking` and `reference_peaks` into `summary`, the run having ended at `t_s`.
    pub fn finish(mut self, summary: &mut Value, t_s: f64) {
        self.finish_last(t_s);
        let mut refused = serde_json::Map::new();
        for why in Refusal::ALL {
            let n = self.sent.iter().filter(|s| s.result == Err(TargetError::Refused(why))).count();
            if n > 0 {
                refused.insert(why.name().into(), json!(n));
            }
        }
        let count = |e: TargetError| self.sent.iter().filter(|s| s.result == Err(e)).count();
        let list: Vec<Value> = self
            .sent
            .iter()
            .map(|s| {
                json!({
                    "target": s.index,
                    "t_s": s.t_s,
                    "kind": s.kind,
                    "result": result_name(&s.result),
                    "planned_duration_s": s.duration_s,
                    "reached_after_s": s.reached_s,
                })
            })
            .collect();
        let c = &self.config;
        let against =
            |peak: f64, limit: f64| json!({"peak": peak, "limit": limit, "within": peak <= limit * (1.0 + 1e-9)});
        let tp = self.tool_peaks;
        let joints: Vec<Value> = self
            .joint_peaks
            .iter()
            .zip(c.joint_max.iter())
            .map(|(p, l)| {
                json!({
                    "velocity_rad_s": against(p[0], l.velocity),
                    "acceleration_rad_s2": against(p[1], l.acceleration),
                    "jerk_rad_s3": against(p[2], l.jerk),
                })
            })
            .collect();
        if let Some(o) = summary.as_object_mut() {
            o.insert(
                "targets".into(),
                json!({
                    "sent": self.sent.len(),
                    "accepted": self.sent.iter().filter(|s| s.result.is_ok()).count(),
                    "refused": refused,
                    "not_operational": count(TargetError::NotOperational),
                    "reach_tolerance": {"position_m": REACHED_M, "orientation_rad": REACHED_RAD, "joint_rad": REACHED_JOINT_RAD},
                    "list": list,
                }),
            );
            o.insert(
                "tracking".into(),
                json!({
                    "source": "the simulated tool's pose at each deadline against the reference the law used there; at rest: the reference still for at least rest_after_s",
                    "rest_after_s": REST_AFTER_S,
                    "during_moves": self.moving.json(),
                    "at_rest": self.at_rest.json(),
                }),
            );
            o.insert(
                "reference_peaks".into(),
                json!({
                    "source": "every operational cycle's reference (norms of the tool's linear and angular vectors; each joint's)",
                    "linear_velocity_m_s": against(tp[0], c.tool_max.linear.velocity),
                    "linear_acceleration_m_s2": against(tp[1], c.tool_max.linear.acceleration),
                    "linear_jerk_m_s3": against(tp[2], c.tool_max.linear.jerk),
                    "angular_velocity_rad_s": against(tp[3], c.tool_max.angular.velocity),
                    "angular_acceleration_rad_s2": against(tp[4], c.tool_max.angular.acceleration),
                    "angular_jerk_rad_s3": against(tp[5], c.tool_max.angular.jerk),
                    "joints": joints,
                }),
            );
        }
    }
}

/// Whether the tool (or the joints) is within the reach tolerance of `target`.
fn near<const N: usize>(target: &Target<f64, N>, p: &Vector3<f64>, r: &Matrix3<f64>, q: &SVector<f64, N>) -> bool {
    match target {
        Target::Tool(t) => {
            let goal = armbus_firmware::motion::so3::exp(&t.rotation_vector);
            (p - t.position_m).norm() <= REACHED_M && rotation_log(&(r * goal.transpose())).norm() <= REACHED_RAD
        }
        Target::Posture(t) => (q - t.q_rad).amax() <= REACHED_JOINT_RAD,
    }
}

/// A target's result as `summary.json` names it.
fn result_name(r: &Result<(), TargetError>) -> &'static str {
    match r {
        Ok(()) => "accepted",
        Err(TargetError::NotConfigured) => "not_configured",
        Err(TargetError::NotOperational) => "not_operational",
        Err(TargetError::Refused(why)) => why.name(),
    }
}
