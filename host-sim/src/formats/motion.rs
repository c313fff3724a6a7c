//! A scenario's `[motion]` (the reference generator's limits, the tool's box, the joints' margin)
//! and `[[target]]` entries (poses and postures sent to the master's `set_target` at a time):
//! parsed with the scenario ([`super::scenario::Scenario`]), each field checked here with a
//! [`ScenarioError`] naming it; turned into the firmware's [`Config`] and [`Target`] once the arm
//! is known ([`MotionSpec::config`], [`TargetSpec::target`]).
//!
//! ```toml
//! [motion]
//! max_velocity_m_s = 0.25
//! max_acceleration_m_s2 = 1.0
//! max_jerk_m_s3 = 10.0
//! max_angular_velocity_rad_s = 1.0
//! max_angular_acceleration_rad_s2 = 4.0
//! max_angular_jerk_rad_s3 = 40.0
//! max_joint_velocity_rad_s = 1.0          # one for every joint, or a list, one per joint
//! max_joint_acceleration_rad_s2 = 5.0
//! max_joint_jerk_rad_s3 = 50.0
//! box_min_m = [-0.8, -0.8, -0.2]          # the tool position's box, base frame
//! box_max_m = [0.8, 0.8, 1.2]
//! joint_margin_rad = 0.05                 # a posture stays this far inside the joint limits
//!
//! [[target]]
//! t_s = 0.5                               # s after the first operational cycle
//! pose = [0.5, 0.1, 0.3, 0.0, 1.5708, 0.0] # x, y, z (m), rotation vector (rad), base frame
//! # velocity = [vx, vy, vz, wx, wy, wz]   # to arrive with (default at rest)
//! [[target]]
//! t_s = 3.0
//! posture = [0.0, 0.0, 0.5, 1.5708, 0.0, 0.0, 0.0]   # q, rad; velocity: q̇ at arrival
//! ```
//!
//! A target the generator refuses at run time (outside the box, beyond a joint limit less the
//! margin) is sent all the same and counted with its reason in `summary.json` → `targets`.

use armbus_firmware::model::Model;
use armbus_firmware::motion::generator::{Config, PostureTarget, Target, ToolLimits, ToolTarget};
use armbus_firmware::motion::profile::Limits;
use nalgebra::{SVector, Vector3};
use serde::Deserialize;

use crate::formats::field::{err, ScenarioError};

/// The largest limit `[motion]` takes (m/s, m/s², m/s³, rad/s, ...): beyond what any arm does.
pub const MAX_LIMIT: f64 = 1.0e4;
/// The largest |coordinate| of the box and of a pose, m; of a rotation vector, rad.
pub const MAX_COORDINATE: f64 = 100.0;
/// The largest joint margin, rad.
pub const MAX_JOINT_MARGIN_RAD: f64 = 1.0;

/// One value for every joint, or one per joint.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum PerJoint {
    /// The same for every joint.
    Scalar(f64),
    /// One per joint.
    Joints(Vec<f64>),
}

impl PerJoint {
    fn values(&self) -> Vec<f64> {
        match self {
            Self::Scalar(x) => vec![*x],
            Self::Joints(v) => v.clone(),
        }
    }

    fn for_joint<const N: usize>(&self, field: &str) -> Result<[f64; N], ScenarioError> {
        match self {
            Self::Scalar(x) => Ok([*x; N]),
            Self::Joints(v) => v
                .as_slice()
                .try_into()
                .map_err(|_| err(field, format!("has {} values, the arm has {N} joints", v.len()))),
        }
    }
}

fn joint_velocity() -> PerJoint {
    PerJoint::Scalar(1.0)
}
fn joint_acceleration() -> PerJoint {
    PerJoint::Scalar(5.0)
}
fn joint_jerk() -> PerJoint {
    PerJoint::Scalar(50.0)
}

/// `[motion]`: the largest limits a target may ask for (every target of a scenario takes them),
/// the tool's box and the joints' margin.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSpec {
    /// The tool's linear speed, m/s.
    pub max_velocity_m_s: f64,
    /// Its linear acceleration, m/s².
    pub max_acceleration_m_s2: f64,
    /// Its linear jerk, m/s³.
    pub max_jerk_m_s3: f64,
    /// Its angular speed, rad/s.
    pub max_angular_velocity_rad_s: f64,
    /// Its angular acceleration, rad/s².
    pub max_angular_acceleration_rad_s2: f64,
    /// Its angular jerk, rad/s³.
    pub max_angular_jerk_rad_s3: f64,
    /// Each joint's speed, rad/s (default 1).
    #[serde(default = "joint_velocity")]
    pub max_joint_velocity_rad_s: PerJoint,
    /// Each joint's acceleration, rad/s² (default 5).
    #[serde(default = "joint_acceleration")]
    pub max_joint_acceleration_rad_s2: PerJoint,
    /// Each joint's jerk, rad/s³ (default 50).
    #[serde(default = "joint_jerk")]
    pub max_joint_jerk_rad_s3: PerJoint,
    /// The box's lower corner for the tool position, m (base frame).
    pub box_min_m: Vec<f64>,
    /// Its upper corner, m.
    pub box_max_m: Vec<f64>,
    /// How far inside its limits a posture target must stay, rad (default 0).
    #[serde(default)]
    pub joint_margin_rad: f64,
}

/// `[[target]]`: a pose of the tool or a posture of the joints, sent at `t_s`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// When it is sent, s after the first operational cycle.
    pub t_s: f64,
    /// The tool's pose: position (m) and rotation vector (rad), base frame.
    pub pose: Option<Vec<f64>>,
    /// The joints' positions, rad.
    pub posture: Option<Vec<f64>>,
    /// The velocity to arrive with: the tool's twist (m/s, rad/s) or the joints' speeds (rad/s).
    pub velocity: Option<Vec<f64>>,
}

fn finite_within(v: &[f64], max: f64) -> bool {
    v.iter().all(|x| x.is_finite() && x.abs() <= max)
}

impl MotionSpec {
    /// Every field's value and length, as far as they can be checked without the arm.
    ///
    /// # Errors
    /// The first field that cannot be used.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let limits = [
            ("motion.max_velocity_m_s", self.max_velocity_m_s),
            ("motion.max_acceleration_m_s2", self.max_acceleration_m_s2),
            ("motion.max_jerk_m_s3", self.max_jerk_m_s3),
            ("motion.max_angular_velocity_rad_s", self.max_angular_velocity_rad_s),
            ("motion.max_angular_acceleration_rad_s2", self.max_angular_acceleration_rad_s2),
            ("motion.max_angular_jerk_rad_s3", self.max_angular_jerk_rad_s3),
        ];
        let joints = [
            ("motion.max_joint_velocity_rad_s", &self.max_joint_velocity_rad_s),
            ("motion.max_joint_acceleration_rad_s2", &self.max_joint_acceleration_rad_s2),
            ("motion.max_joint_jerk_rad_s3", &self.max_joint_jerk_rad_s3),
        ];
        let positive = |x: &f64| x.is_finite() && *x > 0.0 && *x <= MAX_LIMIT;
        for (field, v) in limits.iter().map(|(f, v)| (*f, vec![*v])).chain(joints.iter().map(|(f, j)| (*f, j.values())))
        {
            if v.is_empty() || !v.iter().all(positive) {
                return Err(err(field, format!("must be a limit in (0, {MAX_LIMIT}] (one, or one per joint)")));
            }
        }
        for (field, b) in [("motion.box_min_m", &self.box_min_m), ("motion.box_max_m", &self.box_max_m)] {
            if b.len() != 3 {
                return Err(err(field, format!("has {} values: x, y, z (m) expected", b.len())));
            }
            if !finite_within(b, MAX_COORDINATE) {
                return Err(err(field, format!("must be finite, each within ±{MAX_COORDINATE} m")));
            }
        }
        if self.box_min_m.iter().zip(&self.box_max_m).any(|(lo, hi)| lo > hi) {
            return Err(err("motion.box_max_m", "must be at or above box_min_m in every coordinate"));
        }
        if !(self.joint_margin_rad.is_finite() && (0.0..=MAX_JOINT_MARGIN_RAD).contains(&self.joint_margin_rad)) {
            return Err(err("motion.joint_margin_rad", format!("must be in [0, {MAX_JOINT_MARGIN_RAD}] rad")));
        }
        Ok(())
    }

    /// The generator's configuration for the arm `model` (its joint position limits).
    ///
    /// # Errors
    /// A per-joint list whose length is not the arm's joint count; the joint limits less the
    /// margin leave no room.
    pub fn config<const N: usize>(&self, model: &Model<f64, N>) -> Result<Config<f64, N>, ScenarioError> {
        let v = self.max_joint_velocity_rad_s.for_joint::<N>("motion.max_joint_velocity_rad_s")?;
        let a = self.max_joint_acceleration_rad_s2.for_joint::<N>("motion.max_joint_acceleration_rad_s2")?;
        let j = self.max_joint_jerk_rad_s3.for_joint::<N>("motion.max_joint_jerk_rad_s3")?;
        let vec3 = |v: &[f64]| Vector3::from_iterator(v.iter().copied().chain(core::iter::repeat(0.0)).take(3));
        let config = Config {
            tool_max: ToolLimits {
                linear: Limits {
                    velocity: self.max_velocity_m_s,
                    acceleration: self.max_acceleration_m_s2,
                    jerk: self.max_jerk_m_s3,
                },
                angular: Limits {
                    velocity: self.max_angular_velocity_rad_s,
                    acceleration: self.max_angular_acceleration_rad_s2,
                    jerk: self.max_angular_jerk_rad_s3,
                },
            },
            joint_max: core::array::from_fn(|i| Limits { velocity: v[i], acceleration: a[i], jerk: j[i] }),
            box_min_m: vec3(&self.box_min_m),
            box_max_m: vec3(&self.box_max_m),
            q_min_rad: SVector::zeros(),
            q_max_rad: SVector::zeros(),
            joint_margin_rad: self.joint_margin_rad,
        }
        .with_model_joint_limits(model);
        config.check().map_err(|r| err("motion", format!("the generator refuses it: {}", r.name())))?;
        Ok(config)
    }
}

impl TargetSpec {
    /// Its time within the run of `duration_s`, one of `pose` or `posture`, the pose's and the
    /// velocity's length and values (a posture's length is the arm's: [`TargetSpec::target`]).
    ///
    /// # Errors
    /// The first field (`target[i].…`) that cannot be used.
    pub fn validate(&self, i: usize, duration_s: f64) -> Result<(), ScenarioError> {
        let field = |k: &str| format!("target[{i}].{k}");
        if !(self.t_s.is_finite() && (0.0..=duration_s).contains(&self.t_s)) {
            return Err(err(&field("t_s"), format!("must be a time within the run, [0, {duration_s}] s")));
        }
        match (&self.pose, &self.posture) {
            (Some(_), Some(_)) => return Err(err(&field("pose"), "give either pose or posture, not both")),
            (None, None) => return Err(err(&field("pose"), "give a pose = [x, y, z, rx, ry, rz] or a posture")),
            (Some(p), None) => {
                if p.len() != 6 {
                    return Err(err(&field("pose"), format!("has {} values: x, y, z (m), rx, ry, rz (rad)", p.len())));
                }
                if !finite_within(p, MAX_COORDINATE) {
                    return Err(err(&field("pose"), format!("must be finite, each within ±{MAX_COORDINATE}")));
                }
                if let Some(v) = &self.velocity {
                    if v.len() != 6 {
                        return Err(err(&field("velocity"), format!("has {} values: the tool's twist, 6", v.len())));
                    }
                }
            }
            (None, Some(q)) => {
                if !finite_within(q, MAX_COORDINATE) {
                    return Err(err(&field("posture"), "must be finite joint positions, rad"));
                }
            }
        }
        if self.velocity.as_ref().is_some_and(|v| !finite_within(v, MAX_LIMIT)) {
            return Err(err(&field("velocity"), format!("must be finite, each within ±{MAX_LIMIT}")));
        }
        Ok(())
    }

    /// The firmware's target for N joints (the i-th of the scenario).
    ///
    /// # Errors
    /// A posture or a velocity whose length is not the arm's joint count.
    pub fn target<const N: usize>(&self, i: usize) -> Result<Target<f64, N>, ScenarioError> {
        let field = |k: &str| format!("target[{i}].{k}");
        let joints = |v: &[f64], k: &str| -> Result<SVector<f64, N>, ScenarioError> {
            if v.len() != N {
                return Err(err(&field(k), format!("has {} values, the arm has {N} joints", v.len())));
            }
            Ok(SVector::from_column_slice(v))
        };
        match (&self.pose, &self.posture) {
            (Some(p), _) if p.len() == 6 => {
                let mut t = ToolTarget::at_rest(Vector3::new(p[0], p[1], p[2]), Vector3::new(p[3], p[4], p[5]));
                if let Some(v) = self.velocity.as_deref().filter(|v| v.len() == 6) {
                    t.velocity_m_s = Vector3::new(v[0], v[1], v[2]);
                    t.angular_velocity_rad_s = Vector3::new(v[3], v[4], v[5]);
                }
                Ok(Target::Tool(t))
            }
            (_, Some(q)) => {
                let mut t = PostureTarget::at_rest(joints(q, "posture")?);
                if let Some(v) = &self.velocity {
                    t.qd_rad_s = joints(v, "velocity")?;
                }
                Ok(Target::Posture(t))
            }
            _ => Err(err(&field("pose"), "give a pose = [x, y, z, rx, ry, rz] or a posture")),
        }
    }
}

/// `[motion]` and `[[target]]` of a scenario of `duration_s`: each checked, and targets only
/// with a `[motion]`.
///
/// # Errors
/// The first field that cannot be used.
pub fn validate(motion: Option<&MotionSpec>, targets: &[TargetSpec], duration_s: f64) -> Result<(), ScenarioError> {
    if let Some(m) = motion {
        m.validate()?;
    } else if !targets.is_empty() {
        return Err(err("target[0]", "targets need a [motion] table (the generator's limits and box)"));
    }
    for (i, t) in targets.iter().enumerate() {
        t.validate(i, duration_s)?;
    }
    Ok(())
}
