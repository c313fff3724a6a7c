//! The reference generator of the two priorities: the tool (position and orientation) and the
//! posture (N joints). Each is re-targetable in any cycle from its current reference state, so
//! position, velocity and acceleration stay continuous; a refused target leaves the reference as it
//! was, and is counted with its [`Refusal`].
//!
//! * The tool **at rest** moves along the straight line to the target position and along the
//!   geodesic to the target orientation: one profile of the distance along the line and one of the
//!   angle about the fixed axis `log(R_f R₀ᵀ)`, the faster stretched to the slower's duration; the
//!   limits apply to the norms of the linear and angular velocity, acceleration and jerk.
//! * The tool **moving** (a re-target during a move, or a target with a velocity): one profile per
//!   coordinate, the three of the position and the three of the rotation vector `ρ` relative to
//!   the orientation `R₀` where the tool last started from rest ([`super::so3`]; the plan's own
//!   `ρ, ρ̇, ρ̈` are the start, so no change of coordinates). Each coordinate is within the limits
//!   (a box: the norm within √3 times them; the angular velocity `J(ρ) ρ̇` is no longer than `ρ̇`).
//!   The move lasts as long as its slowest coordinate.
//! * The posture: one profile per joint, rest to rest stretched to the slowest joint's duration.
//! * A move that ends with a velocity (a streamed target's) is followed by the fastest stop, unless a
//!   new target comes first ([`Generator::auto_stops`] counts them).

use nalgebra::{Matrix3, RealField, SVector, Vector3, Vector6};

use super::profile::{fastest_change, plan, Limits, PlanError, Profile, Sample, State};
use super::so3;
use super::sync::synchronise;
use crate::law::Reference;
use crate::model::Model;
use crate::pose::rotation_log;

/// The tool's limits: linear (m/s, m/s², m/s³) and angular (rad/s, rad/s², rad/s³).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolLimits<S> {
    /// Linear velocity, acceleration, jerk.
    pub linear: Limits<S>,
    /// Angular velocity, acceleration, jerk.
    pub angular: Limits<S>,
}

impl<S: RealField + Copy> ToolLimits<S> {
    fn is_valid(&self) -> bool {
        self.linear.is_valid() && self.angular.is_valid()
    }
    fn within(&self, max: &Self) -> bool {
        self.linear.within(&max.linear) && self.angular.within(&max.angular)
    }
}

/// What the generator allows: the largest limits a target may ask for (and the limits of a target
/// that names none), the tool's workspace box and the joints' position bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config<S: RealField + Copy, const N: usize> {
    /// The tool's largest limits.
    pub tool_max: ToolLimits<S>,
    /// Each joint's largest limits (rad/s, rad/s², rad/s³).
    pub joint_max: [Limits<S>; N],
    /// The box's lower corner for the tool position, m (base frame).
    pub box_min_m: Vector3<S>,
    /// The box's upper corner, m.
    pub box_max_m: Vector3<S>,
    /// Each joint's lower position limit, rad.
    pub q_min_rad: SVector<S, N>,
    /// Each joint's upper position limit, rad.
    pub q_max_rad: SVector<S, N>,
    /// A posture target must stay this far inside the joint limits, rad.
    pub joint_margin_rad: S,
}

impl<S: RealField + Copy, const N: usize> Config<S, N> {
    /// The joint position limits of `model`, the other fields as given.
    pub fn with_model_joint_limits(mut self, model: &Model<S, N>) -> Self {
        for (i, j) in model.joints.iter().enumerate() {
            if let (Some(lo), Some(hi)) = (self.q_min_rad.get_mut(i), self.q_max_rad.get_mut(i)) {
                (*lo, *hi) = j.position_limits_rad;
            }
        }
        self
    }

    /// Whether every field is finite, every limit above zero, the box and the bounds not empty.
    ///
    /// # Errors
    /// The first problem, as a [`Refusal`].
    pub fn check(&self) -> Result<(), Refusal> {
        let finite = self.box_min_m.iter().chain(self.box_max_m.iter()).all(|x| x.is_finite())
            && self.q_min_rad.iter().chain(self.q_max_rad.iter()).all(|x| x.is_finite())
            && self.joint_margin_rad.is_finite();
        if !finite {
            return Err(Refusal::NotFinite);
        }
        if !self.tool_max.is_valid()
            || !self.joint_max.iter().all(Limits::is_valid)
            || self.joint_margin_rad < S::zero()
        {
            return Err(Refusal::LimitsNotPositive);
        }
        if self.box_min_m.iter().zip(self.box_max_m.iter()).any(|(lo, hi)| !(lo <= hi)) {
            return Err(Refusal::OutsideBox);
        }
        let m = self.joint_margin_rad;
        if self.q_min_rad.iter().zip(self.q_max_rad.iter()).any(|(lo, hi)| !(*lo + m <= *hi - m)) {
            return Err(Refusal::BeyondJointLimit);
        }
        Ok(())
    }
}

/// A target for the tool: a pose (position and rotation vector, base frame), optionally a
/// velocity to arrive with, and optionally its own limits (else the configured maxima).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolTarget<S> {
    /// Position, m.
    pub position_m: Vector3<S>,
    /// Orientation as a rotation vector (axis · angle, rad): `R = exp([r]×)`.
    pub rotation_vector: Vector3<S>,
    /// Linear velocity at arrival, m/s (zero: arrive at rest).
    pub velocity_m_s: Vector3<S>,
    /// Angular velocity at arrival, rad/s.
    pub angular_velocity_rad_s: Vector3<S>,
    /// This move's limits (each at most the configured maximum).
    pub limits: Option<ToolLimits<S>>,
}

impl<S: RealField + Copy> ToolTarget<S> {
    /// A pose to arrive at at rest, with the configured limits.
    pub fn at_rest(position_m: Vector3<S>, rotation_vector: Vector3<S>) -> Self {
        Self {
            position_m,
            rotation_vector,
            velocity_m_s: Vector3::zeros(),
            angular_velocity_rad_s: Vector3::zeros(),
            limits: None,
        }
    }
}

/// A target for the posture: joint positions, optionally velocities and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PostureTarget<S: RealField + Copy, const N: usize> {
    /// Joint positions, rad.
    pub q_rad: SVector<S, N>,
    /// Joint speeds at arrival, rad/s.
    pub qd_rad_s: SVector<S, N>,
    /// This move's limits per joint.
    pub limits: Option<[Limits<S>; N]>,
}

impl<S: RealField + Copy, const N: usize> PostureTarget<S, N> {
    /// Joint positions to arrive at at rest, with the configured limits.
    pub fn at_rest(q_rad: SVector<S, N>) -> Self {
        Self { q_rad, qd_rad_s: SVector::zeros(), limits: None }
    }
}

/// A target of either priority: what [`Generator::set_target`] takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target<S: RealField + Copy, const N: usize> {
    /// The tool's pose.
    Tool(ToolTarget<S>),
    /// The joints.
    Posture(PostureTarget<S, N>),
}

/// Why a target is refused (the reference is kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Refusal {
    /// A value of the target or its limits is NaN or infinite.
    NotFinite,
    /// A limit is zero or negative.
    LimitsNotPositive,
    /// A limit is above the configured maximum.
    LimitsAboveMaximum,
    /// The tool position is outside the configured box.
    OutsideBox,
    /// A joint position is beyond its limits less the margin.
    BeyondJointLimit,
    /// The target velocity is above the velocity limit.
    TargetVelocityBeyondLimit,
    /// The current reference state cannot be kept within the target's (lower) limits.
    StateBeyondLimits,
}

impl Refusal {
    /// Every reason, in [`Refusal::index`] order.
    pub const ALL: [Self; 7] = [
        Self::NotFinite,
        Self::LimitsNotPositive,
        Self::LimitsAboveMaximum,
        Self::OutsideBox,
        Self::BeyondJointLimit,
        Self::TargetVelocityBeyondLimit,
        Self::StateBeyondLimits,
    ];

    /// Its place in [`Refusal::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// A short name (`snake_case`), for reports.
    pub const fn name(self) -> &'static str {
        match self {
            Self::NotFinite => "not_finite",
            Self::LimitsNotPositive => "limits_not_positive",
            Self::LimitsAboveMaximum => "limits_above_maximum",
            Self::OutsideBox => "outside_box",
            Self::BeyondJointLimit => "beyond_joint_limit",
            Self::TargetVelocityBeyondLimit => "target_velocity_beyond_limit",
            Self::StateBeyondLimits => "state_beyond_limits",
        }
    }
}

impl From<PlanError> for Refusal {
    fn from(e: PlanError) -> Self {
        match e {
            PlanError::NotFinite => Self::NotFinite,
            PlanError::LimitsNotPositive => Self::LimitsNotPositive,
            PlanError::StateBeyondLimits => Self::StateBeyondLimits,
            PlanError::TargetVelocityBeyondLimit => Self::TargetVelocityBeyondLimit,
        }
    }
}

/// The tool's reference at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolState<S: RealField + Copy> {
    /// Position, m.
    pub position_m: Vector3<S>,
    /// Linear velocity, m/s.
    pub velocity_m_s: Vector3<S>,
    /// Linear acceleration, m/s².
    pub acceleration_m_s2: Vector3<S>,
    /// Linear jerk, m/s³.
    pub jerk_m_s3: Vector3<S>,
    /// Orientation.
    pub rotation: Matrix3<S>,
    /// Angular velocity, rad/s (world axes).
    pub angular_velocity_rad_s: Vector3<S>,
    /// Angular acceleration, rad/s².
    pub angular_acceleration_rad_s2: Vector3<S>,
    /// The rotation vector's third derivative, rad/s³ (the angular jerk along a geodesic).
    pub angular_jerk_rad_s3: Vector3<S>,
}

/// How the tool's current move is planned.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ToolPlan<S: RealField + Copy> {
    /// From rest: along the line from `start_m` in `direction`, about the fixed `axis`.
    Path { start_m: Vector3<S>, direction: Vector3<S>, axis: Vector3<S>, linear: Profile<S>, angular: Profile<S> },
    /// Per coordinate: the position's and the rotation vector's (relative to the origin).
    Axes { linear: [Profile<S>; 3], rotation: [Profile<S>; 3] },
}

impl<S: RealField + Copy> ToolPlan<S> {
    fn duration_s(&self) -> S {
        match self {
            Self::Path { linear, angular, .. } => linear.duration_s().max(angular.duration_s()),
            Self::Axes { linear, rotation } => {
                linear.iter().chain(rotation.iter()).fold(S::zero(), |d, p| d.max(p.duration_s()))
            }
        }
    }

    /// Whether `f` holds for any profile of the plan.
    fn any(&self, f: impl Fn(&Profile<S>) -> bool) -> bool {
        match self {
            Self::Path { linear, angular, .. } => f(linear) || f(angular),
            Self::Axes { linear, rotation } => linear.iter().chain(rotation.iter()).any(f),
        }
    }

    /// Position, velocity, acceleration, jerk of the position, then of the rotation vector.
    fn at(&self, t: S) -> ([Vector3<S>; 4], [Vector3<S>; 4]) {
        let v4 = |s: Sample<S>, d: &Vector3<S>| [d * s.position, d * s.velocity, d * s.acceleration, d * s.jerk];
        match self {
            Self::Path { start_m, direction, axis, linear, angular } => {
                let mut p = v4(linear.at(t), direction);
                p[0] += start_m;
                (p, v4(angular.at(t), axis))
            }
            Self::Axes { linear, rotation } => (axes_at(linear, t), axes_at(rotation, t)),
        }
    }
}

/// Three profiles sampled at `t`: position, velocity, acceleration, jerk.
fn axes_at<S: RealField + Copy>(profiles: &[Profile<S>; 3], t: S) -> [Vector3<S>; 4] {
    let [x, y, z] = [profiles[0].at(t), profiles[1].at(t), profiles[2].at(t)];
    [
        Vector3::new(x.position, y.position, z.position),
        Vector3::new(x.velocity, y.velocity, z.velocity),
        Vector3::new(x.acceleration, y.acceleration, z.acceleration),
        Vector3::new(x.jerk, y.jerk, z.jerk),
    ]
}

/// The online reference generator of the tool and the posture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Generator<S: RealField + Copy, const N: usize> {
    config: Config<S, N>,
    tool: ToolPlan<S>,
    /// The orientation at the tool's (re)plan: `R = exp([ρ]×) R₀`.
    tool_origin: Matrix3<S>,
    tool_t_s: S,
    joints: [Profile<S>; N],
    posture_t_s: S,
    accepted: u32,
    refused: [u32; 7],
    auto_stops: u32,
}

impl<S: RealField + Copy, const N: usize> Generator<S, N> {
    /// At rest at `reference`'s pose and joint positions (its velocities are ignored).
    ///
    /// # Errors
    /// A `config` that [`Config::check`] refuses, or a non-finite `reference`.
    pub fn new(config: Config<S, N>, reference: &Reference<S, N>) -> Result<Self, Refusal> {
        config.check()?;
        let p = reference.position_m;
        if !(p.iter().all(|x| x.is_finite())
            && reference.rotation.iter().all(|x| x.is_finite())
            && reference.q_rad.iter().all(|x| x.is_finite()))
        {
            return Err(Refusal::NotFinite);
        }
        Ok(Self {
            config,
            tool: ToolPlan::Axes {
                linear: [Profile::rest(p.x), Profile::rest(p.y), Profile::rest(p.z)],
                rotation: [Profile::rest(S::zero()); 3],
            },
            tool_origin: reference.rotation,
            tool_t_s: S::zero(),
            joints: core::array::from_fn(|i| Profile::rest(reference.q_rad.get(i).copied().unwrap_or_else(S::zero))),
            posture_t_s: S::zero(),
            accepted: 0,
            refused: [0; 7],
            auto_stops: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config<S, N> {
        &self.config
    }

    /// Targets accepted so far.
    pub fn accepted(&self) -> u32 {
        self.accepted
    }

    /// Targets refused so far with `reason`.
    pub fn refused(&self, reason: Refusal) -> u32 {
        self.refused.get(reason.index()).copied().unwrap_or(0)
    }

    /// Moves that ended with a velocity and were followed by the fastest stop.
    pub fn auto_stops(&self) -> u32 {
        self.auto_stops
    }

    /// The one entry point: a new target for the tool or the posture, planned from the current
    /// reference state. Refused targets are counted and change nothing.
    ///
    /// # Errors
    /// Why the target is refused.
    pub fn set_target(&mut self, target: &Target<S, N>) -> Result<(), Refusal> {
        let r = match target {
            Target::Tool(t) => self.plan_tool(t),
            Target::Posture(t) => self.plan_posture(t),
        };
        match r {
            Ok(()) => self.accepted = self.accepted.saturating_add(1),
            Err(e) => {
                if let Some(c) = self.refused.get_mut(e.index()) {
                    *c = c.saturating_add(1);
                }
            }
        }
        r
    }

    /// Time left in the tool's move, s (0 at rest).
    pub fn tool_time_left_s(&self) -> S {
        (self.tool.duration_s() - self.tool_t_s).max(S::zero())
    }

    /// Time left in the posture's move, s.
    pub fn posture_time_left_s(&self) -> S {
        let d = self.joints.iter().fold(S::zero(), |d, p| d.max(p.duration_s()));
        (d - self.posture_t_s).max(S::zero())
    }

    /// The duration of the tool's current move, s (from its last plan).
    pub fn tool_duration_s(&self) -> S {
        self.tool.duration_s()
    }

    /// One cycle of `period_s` later. A move that has ended with a velocity is followed by the
    /// fastest stop.
    pub fn advance(&mut self, period_s: S) {
        let dt = if period_s.is_finite() { period_s.max(S::zero()) } else { S::zero() };
        self.tool_t_s += dt;
        self.posture_t_s += dt;
        let ends_moving = |p: &Profile<S>| p.end().velocity != S::zero();
        if self.tool_t_s >= self.tool.duration_s() && self.tool.any(ends_moving) && self.stop_tool().is_ok() {
            self.auto_stops = self.auto_stops.saturating_add(1);
        }
        if self.posture_t_s >= self.joints.iter().fold(S::zero(), |d, p| d.max(p.duration_s()))
            && self.joints.iter().any(ends_moving)
            && self.stop_posture().is_ok()
        {
            self.auto_stops = self.auto_stops.saturating_add(1);
        }
    }

    /// The tool's reference now.
    pub fn tool_state(&self) -> ToolState<S> {
        let (p, r) = self.tool.at(self.tool_t_s);
        let (e, w, wd) = match self.tool {
            // Along the geodesic ρ̇ ∥ ρ: ω = ρ̇, ω̇ = ρ̈.
            ToolPlan::Path { .. } => (so3::exp(&r[0]), r[1], r[2]),
            ToolPlan::Axes { .. } => so3::exp_with_rates(&r[0], &r[1], &r[2]),
        };
        let rotation = e * self.tool_origin;
        ToolState {
            position_m: p[0],
            velocity_m_s: p[1],
            acceleration_m_s2: p[2],
            jerk_m_s3: p[3],
            rotation,
            angular_velocity_rad_s: w,
            angular_acceleration_rad_s2: wd,
            angular_jerk_rad_s3: r[3],
        }
    }

    /// The joints' reference now: one sample per joint.
    pub fn posture_state(&self) -> [Sample<S>; N] {
        let t = self.posture_t_s;
        core::array::from_fn(|i| {
            self.joints.get(i).map_or(
                Sample { position: S::zero(), velocity: S::zero(), acceleration: S::zero(), jerk: S::zero() },
                |p| p.at(t),
            )
        })
    }

    /// Writes the current reference into `reference`: pose, twist, acceleration, q*, q̇*.
    pub fn fill(&self, reference: &mut Reference<S, N>) {
        let s = self.tool_state();
        reference.position_m = s.position_m;
        reference.rotation = s.rotation;
        reference.twist = twist(&s.velocity_m_s, &s.angular_velocity_rad_s);
        reference.acceleration = twist(&s.acceleration_m_s2, &s.angular_acceleration_rad_s2);
        for (i, j) in self.posture_state().iter().enumerate() {
            if let (Some(q), Some(qd)) = (reference.q_rad.get_mut(i), reference.qd_rad_s.get_mut(i)) {
                *q = j.position;
                *qd = j.velocity;
            }
        }
    }

    /// Validates and plans a tool target from the current reference state.
    fn plan_tool(&mut self, target: &ToolTarget<S>) -> Result<(), Refusal> {
        let limits = target.limits.unwrap_or(self.config.tool_max);
        let mut values = target
            .position_m
            .iter()
            .chain(target.rotation_vector.iter())
            .chain(target.velocity_m_s.iter())
            .chain(target.angular_velocity_rad_s.iter());
        if !values.all(|x| x.is_finite()) || !limits_finite(&limits.linear) || !limits_finite(&limits.angular) {
            return Err(Refusal::NotFinite);
        }
        if !limits.is_valid() {
            return Err(Refusal::LimitsNotPositive);
        }
        if !limits.within(&self.config.tool_max) {
            return Err(Refusal::LimitsAboveMaximum);
        }
        let inside = target
            .position_m
            .iter()
            .zip(self.config.box_min_m.iter().zip(self.config.box_max_m.iter()))
            .all(|(x, (lo, hi))| lo <= x && x <= hi);
        if !inside {
            return Err(Refusal::OutsideBox);
        }
        let now = self.tool_state();
        let goal = so3::exp(&target.rotation_vector);
        let at_rest =
            [now.velocity_m_s, now.acceleration_m_s2, now.angular_velocity_rad_s, now.angular_acceleration_rad_s2]
                .iter()
                .chain([target.velocity_m_s, target.angular_velocity_rad_s].iter())
                .all(|v| v.iter().all(|x| *x == S::zero()));
        if at_rest {
            self.tool = path_plan(&now, &target.position_m, &goal, &limits)?;
            self.tool_origin = now.rotation;
        } else {
            // The rotation vector continues relative to the same origin: its state is the plan's
            // own (ρ, ρ̇, ρ̈), within the per-coordinate limits, with no change of coordinates.
            let (p, r) = self.tool.at(self.tool_t_s);
            let rho_f = rotation_log(&(goal * self.tool_origin.transpose()));
            let rho_dot_f = so3::left_jacobian_inv_mul(&rho_f, &target.angular_velocity_rad_s);
            self.tool = axes_plan(&p, &r, &[target.position_m, target.velocity_m_s], &[rho_f, rho_dot_f], &limits)?;
        }
        self.tool_t_s = S::zero();
        Ok(())
    }

    /// The fastest stop of the tool, per coordinate (a move that ended with a velocity).
    fn stop_tool(&mut self) -> Result<(), Refusal> {
        let l = self.config.tool_max;
        let (p, r) = self.tool.at(self.tool_t_s);
        let stop = |x: &Vector3<S>, v: &Vector3<S>, lim: &Limits<S>| -> Vector3<S> {
            Vector3::from_fn(|i, _| {
                let (x, v) = (x.get(i).copied().unwrap_or_else(S::zero), v.get(i).copied().unwrap_or_else(S::zero));
                x + stop_distance(v, lim)
            })
        };
        let z = Vector3::zeros();
        self.tool = axes_plan(&p, &r, &[stop(&p[0], &p[1], &l.linear), z], &[stop(&r[0], &r[1], &l.angular), z], &l)?;
        self.tool_t_s = S::zero();
        Ok(())
    }

    /// Validates and plans a posture target from the current reference state.
    fn plan_posture(&mut self, target: &PostureTarget<S, N>) -> Result<(), Refusal> {
        let limits = target.limits.unwrap_or(self.config.joint_max);
        if !target.q_rad.iter().chain(target.qd_rad_s.iter()).all(|x| x.is_finite())
            || !limits.iter().all(limits_finite)
        {
            return Err(Refusal::NotFinite);
        }
        if !limits.iter().all(Limits::is_valid) {
            return Err(Refusal::LimitsNotPositive);
        }
        if !limits.iter().zip(self.config.joint_max.iter()).all(|(l, m)| l.within(m)) {
            return Err(Refusal::LimitsAboveMaximum);
        }
        let m = self.config.joint_margin_rad;
        let inside = target
            .q_rad
            .iter()
            .zip(self.config.q_min_rad.iter().zip(self.config.q_max_rad.iter()))
            .all(|(q, (lo, hi))| *lo + m <= *q && *q <= *hi - m);
        if !inside {
            return Err(Refusal::BeyondJointLimit);
        }
        let now = self.posture_state();
        let mut next = self.joints;
        let mut duration = S::zero();
        for (i, (p, s)) in next.iter_mut().zip(now.iter()).enumerate() {
            let start = State { position: s.position, velocity: s.velocity, acceleration: s.acceleration };
            let (q, qd) = (target.q_rad.get(i), target.qd_rad_s.get(i));
            let (Some(q), Some(qd), Some(l)) = (q, qd, limits.get(i)) else { continue };
            *p = plan(start, *q, *qd, l)?;
            duration = duration.max(p.duration_s());
        }
        synchronise(&mut next, duration);
        self.joints = next;
        self.posture_t_s = S::zero();
        Ok(())
    }

    /// The fastest stop of the joints (a posture move that ended with a velocity).
    fn stop_posture(&mut self) -> Result<(), Refusal> {
        let now = self.posture_state();
        let mut next = self.joints;
        for ((p, s), l) in next.iter_mut().zip(now.iter()).zip(self.config.joint_max.iter()) {
            let start = State { position: s.position, velocity: s.velocity, acceleration: s.acceleration };
            *p = plan(start, s.position + stop_distance(s.velocity, l), S::zero(), l)?;
        }
        self.joints = next;
        self.posture_t_s = S::zero();
        Ok(())
    }
}

/// `[linear; angular]`.
fn twist<S: RealField + Copy>(linear: &Vector3<S>, angular: &Vector3<S>) -> Vector6<S> {
    Vector6::new(linear.x, linear.y, linear.z, angular.x, angular.y, angular.z)
}

fn limits_finite<S: RealField + Copy>(l: &Limits<S>) -> bool {
    l.velocity.is_finite() && l.acceleration.is_finite() && l.jerk.is_finite()
}

/// The distance of the fastest stop from velocity `v` at zero acceleration.
fn stop_distance<S: RealField + Copy>(v: S, l: &Limits<S>) -> S {
    let mut s = State { position: S::zero(), velocity: v, acceleration: S::zero() };
    for ph in fastest_change(v, S::zero(), S::zero(), l) {
        s = s.after(ph.jerk, ph.duration_s);
    }
    s.position
}

/// Rest to rest: the line from `now` to `p_f` and the geodesic to `r_f`, synchronised.
fn path_plan<S: RealField + Copy>(
    now: &ToolState<S>,
    p_f: &Vector3<S>,
    r_f: &Matrix3<S>,
    l: &ToolLimits<S>,
) -> Result<ToolPlan<S>, Refusal> {
    let dp = p_f - now.position_m;
    let length = dp.norm();
    let rho = rotation_log(&(r_f * now.rotation.transpose()));
    let angle = rho.norm();
    let unit = |v: Vector3<S>, n: S| if n > S::zero() { v / n } else { Vector3::zeros() };
    let mut profiles = [
        plan(State::rest(S::zero()), length, S::zero(), &l.linear)?,
        plan(State::rest(S::zero()), angle, S::zero(), &l.angular)?,
    ];
    let duration = profiles[0].duration_s().max(profiles[1].duration_s());
    synchronise(&mut profiles, duration);
    let [linear, angular] = profiles;
    Ok(ToolPlan::Path { start_m: now.position_m, direction: unit(dp, length), axis: unit(rho, angle), linear, angular })
}

/// From a moving state: one profile per coordinate. `lin` and `rot` are the position's and the
/// rotation vector's position, velocity, acceleration (and jerk, unused); the targets are position
/// and velocity of each.
fn axes_plan<S: RealField + Copy>(
    lin: &[Vector3<S>; 4],
    rot: &[Vector3<S>; 4],
    lin_f: &[Vector3<S>; 2],
    rot_f: &[Vector3<S>; 2],
    l: &ToolLimits<S>,
) -> Result<ToolPlan<S>, Refusal> {
    let g = |v: &Vector3<S>, i: usize| v.get(i).copied().unwrap_or_else(S::zero);
    let mut linear = [Profile::rest(S::zero()); 3];
    let mut rotation = [Profile::rest(S::zero()); 3];
    for (i, (pl, pr)) in linear.iter_mut().zip(rotation.iter_mut()).enumerate() {
        let start = State { position: g(&lin[0], i), velocity: g(&lin[1], i), acceleration: g(&lin[2], i) };
        *pl = plan(start, g(&lin_f[0], i), g(&lin_f[1], i), &l.linear)?;
        let start = State { position: g(&rot[0], i), velocity: g(&rot[1], i), acceleration: g(&rot[2], i) };
        *pr = plan(start, g(&rot_f[0], i), g(&rot_f[1], i), &l.angular)?;
    }
    Ok(ToolPlan::Axes { linear, rotation })
}

#[cfg(test)]
mod tests {
    use super::*;

    const N: usize = 7;

    fn lim(v: f64, a: f64, j: f64) -> Limits<f64> {
        Limits { velocity: v, acceleration: a, jerk: j }
    }

    fn config() -> Config<f64, N> {
        Config {
            tool_max: ToolLimits { linear: lim(0.25, 1.0, 10.0), angular: lim(1.0, 4.0, 40.0) },
            joint_max: [lim(1.0, 5.0, 50.0); N],
            box_min_m: Vector3::new(-0.5, -0.5, 0.0),
            box_max_m: Vector3::new(0.5, 0.5, 1.0),
            q_min_rad: SVector::repeat(-2.0),
            q_max_rad: SVector::repeat(2.0),
            joint_margin_rad: 0.1,
        }
    }

    fn start() -> Reference<f64, N> {
        Reference {
            position_m: Vector3::new(0.3, 0.0, 0.5),
            rotation: so3::exp(&Vector3::new(0.0, 2.0, 0.0)),
            twist: Vector6::zeros(),
            acceleration: Vector6::zeros(),
            q_rad: SVector::repeat(0.2),
            qd_rad_s: SVector::zeros(),
        }
    }

    /// Runs `g` at 1 kHz for `seconds`, checking the limits of `l` on every cycle (on the norms if
    /// `norm`, else per coordinate) and the continuity of position, velocity, acceleration.
    fn run(g: &mut Generator<f64, N>, seconds: f64, l: &ToolLimits<f64>, norm: bool) -> ToolState<f64> {
        let dt = 1e-3;
        let k = if norm { 1.0 } else { 3f64.sqrt() };
        let slack = 1.0 + 1e-9;
        let mut last = g.tool_state();
        for _ in 0..(seconds / dt).round() as usize {
            g.advance(dt);
            let s = g.tool_state();
            assert!(s.velocity_m_s.norm() <= k * l.linear.velocity * slack, "v {}", s.velocity_m_s.norm());
            assert!(s.acceleration_m_s2.norm() <= k * l.linear.acceleration * slack);
            assert!(s.jerk_m_s3.norm() <= k * l.linear.jerk * slack);
            assert!(s.angular_velocity_rad_s.norm() <= k * l.angular.velocity * 1.01);
            assert!(s.angular_acceleration_rad_s2.norm() <= k * l.angular.acceleration * 1.01);
            // Continuity: each step changes the acceleration by at most jerk · dt.
            let da = (s.acceleration_m_s2 - last.acceleration_m_s2).norm();
            assert!(da <= k * l.linear.jerk * dt * slack + 1e-12, "acceleration jump {da}");
            assert!((s.velocity_m_s - last.velocity_m_s).norm() <= k * l.linear.acceleration * dt * slack + 1e-12);
            let dw = (s.angular_acceleration_rad_s2 - last.angular_acceleration_rad_s2).norm();
            // ω̇ = J(ρ) ρ̈ + J̇(ρ) ρ̇: off the geodesic its rate exceeds ρ⃛ by terms in |ρ| |ρ̇|².
            assert!(dw <= k * l.angular.jerk * dt * 1.05, "angular acceleration jump {dw}");
            last = s;
        }
        last
    }

    #[test]
    fn a_tool_move_from_rest_follows_the_line_and_the_geodesic() {
        let c = config();
        let r0 = start();
        let mut g = Generator::new(c, &r0).unwrap();
        let goal_r = Vector3::new(1.2, 0.3, -0.4);
        let goal_p = Vector3::new(-0.1, 0.2, 0.3);
        g.set_target(&Target::Tool(ToolTarget::at_rest(goal_p, goal_r))).unwrap();
        let d = g.tool_duration_s();
        let rho = rotation_log(&(so3::exp(&goal_r) * r0.rotation.transpose()));
        let dir = (goal_p - r0.position_m).normalize();
        for i in 0..=100 {
            g.tool_t_s = d * i as f64 / 100.0;
            let s = g.tool_state();
            let off = s.position_m - r0.position_m;
            assert!((off - dir * off.dot(&dir)).norm() < 1e-12, "off the line");
            let rel = rotation_log(&(s.rotation * r0.rotation.transpose()));
            assert!(rel.cross(&rho).norm() < 1e-9, "off the geodesic");
            assert!(s.angular_velocity_rad_s.cross(&rho).norm() < 1e-9);
        }
        g.tool_t_s = 0.0;
        let end = run(&mut g, d + 0.01, &c.tool_max, true);
        assert!((end.position_m - goal_p).norm() < 1e-12);
        assert!(rotation_log(&(end.rotation * so3::exp(&goal_r).transpose())).norm() < 1e-9);
        assert_eq!(end.velocity_m_s, Vector3::zeros());
        assert_eq!(g.accepted(), 1);
    }

    #[test]
    fn re_targets_keep_the_reference_continuous() {
        let c = config();
        let mut g = Generator::new(c, &start()).unwrap();
        g.set_target(&Target::Tool(ToolTarget::at_rest(Vector3::new(0.0, 0.2, 0.4), Vector3::new(0.0, 1.0, 0.0))))
            .unwrap();
        run(&mut g, 0.4, &c.tool_max, true);
        // Re-target every 37 ms while moving: a streamed target, with and without velocity.
        for k in 0..40 {
            let t = k as f64 * 0.037;
            let p = Vector3::new(0.1 * (3.0 * t).cos(), 0.1 * (3.0 * t).sin(), 0.45);
            let mut target = ToolTarget::at_rest(p, Vector3::new(0.1 * t, 1.5, 0.0));
            if k % 2 == 1 {
                target.velocity_m_s = Vector3::new(-0.05, 0.05, 0.0);
                target.angular_velocity_rad_s = Vector3::new(0.1, 0.0, 0.0);
            }
            g.set_target(&Target::Tool(target)).unwrap();
            run(&mut g, 0.037, &c.tool_max, false);
        }
        // The last target carried a velocity: the move ends, then the fastest stop.
        let end = run(&mut g, 5.0, &c.tool_max, false);
        assert!(g.auto_stops() >= 1);
        assert_eq!(end.velocity_m_s, Vector3::zeros());
        assert_eq!(end.angular_velocity_rad_s, Vector3::zeros());
        assert_eq!(g.accepted(), 41);
    }

    #[test]
    fn refused_targets_keep_the_reference_and_are_counted() {
        let c = config();
        let mut g = Generator::new(c, &start()).unwrap();
        g.set_target(&Target::Tool(ToolTarget::at_rest(Vector3::new(0.0, 0.2, 0.4), Vector3::zeros()))).unwrap();
        run(&mut g, 0.3, &c.tool_max, true);
        let before = g;
        let ok = Vector3::new(0.1, 0.1, 0.5);
        let cases = [
            (ToolTarget::at_rest(Vector3::new(f64::NAN, 0.0, 0.5), Vector3::zeros()), Refusal::NotFinite),
            (ToolTarget::at_rest(ok, Vector3::new(0.0, f64::INFINITY, 0.0)), Refusal::NotFinite),
            (ToolTarget::at_rest(Vector3::new(0.6, 0.0, 0.5), Vector3::zeros()), Refusal::OutsideBox),
            (
                ToolTarget {
                    limits: Some(ToolLimits { linear: lim(0.5, 1.0, 10.0), ..c.tool_max }),
                    ..ToolTarget::at_rest(ok, Vector3::zeros())
                },
                Refusal::LimitsAboveMaximum,
            ),
            (
                ToolTarget {
                    limits: Some(ToolLimits { linear: lim(0.1, 0.0, 10.0), ..c.tool_max }),
                    ..ToolTarget::at_rest(ok, Vector3::zeros())
                },
                Refusal::LimitsNotPositive,
            ),
            // Moving at up to 0.25 m/s: limits of 0.01 m/s cannot hold the current state.
            (
                ToolTarget {
                    limits: Some(ToolLimits { linear: lim(0.01, 1.0, 10.0), ..c.tool_max }),
                    ..ToolTarget::at_rest(ok, Vector3::zeros())
                },
                Refusal::StateBeyondLimits,
            ),
            (
                ToolTarget { velocity_m_s: Vector3::new(0.3, 0.0, 0.0), ..ToolTarget::at_rest(ok, Vector3::zeros()) },
                Refusal::TargetVelocityBeyondLimit,
            ),
        ];
        for (t, why) in cases {
            assert_eq!(g.set_target(&Target::Tool(t)), Err(why));
            assert_eq!(g.tool_state(), before.tool_state());
        }
        let mut q = SVector::repeat(0.0);
        q[3] = 1.95;
        assert_eq!(g.set_target(&Target::Posture(PostureTarget::at_rest(q))), Err(Refusal::BeyondJointLimit));
        q[3] = f64::NAN;
        assert_eq!(g.set_target(&Target::Posture(PostureTarget::at_rest(q))), Err(Refusal::NotFinite));
        assert_eq!(g.posture_state(), before.posture_state());
        assert_eq!(g.refused(Refusal::NotFinite), 3);
        assert_eq!(g.refused(Refusal::OutsideBox), 1);
        assert_eq!(g.refused(Refusal::BeyondJointLimit), 1);
        assert_eq!(g.refused(Refusal::StateBeyondLimits), 1);
        assert_eq!(g.accepted(), 1);
        let mut bad = c;
        bad.box_min_m.x = 1.0;
        assert_eq!(Generator::new(bad, &start()).err(), Some(Refusal::OutsideBox));
    }

    #[test]
    fn the_posture_arrives_together_and_fills_the_reference() {
        let c = config();
        let mut g = Generator::new(c, &start()).unwrap();
        let q = SVector::from_fn(|i, _| -1.0 + 0.3 * i as f64);
        g.set_target(&Target::Posture(PostureTarget::at_rest(q))).unwrap();
        let d = g.posture_time_left_s();
        for p in &g.joints {
            assert!((p.duration_s() - d).abs() < 1e-12 || p.duration_s() == 0.0);
        }
        let mut r = start();
        g.advance(0.5 * d);
        g.fill(&mut r);
        assert!(r.qd_rad_s.iter().all(|v| v.abs() <= 1.0 + 1e-9));
        assert_eq!(r.position_m, start().position_m);
        g.advance(d);
        g.fill(&mut r);
        assert!((r.q_rad - q).norm() < 1e-12);
        assert_eq!(r.qd_rad_s, SVector::<f64, N>::zeros());
        assert_eq!(r.twist, Vector6::zeros());
    }

    #[test]
    fn runs_in_f32() {
        let c = Config::<f32, 7> {
            tool_max: ToolLimits {
                linear: Limits { velocity: 0.25, acceleration: 1.0, jerk: 10.0 },
                angular: Limits { velocity: 1.0, acceleration: 4.0, jerk: 40.0 },
            },
            joint_max: [Limits { velocity: 1.0, acceleration: 5.0, jerk: 50.0 }; 7],
            box_min_m: Vector3::new(-0.5, -0.5, 0.0),
            box_max_m: Vector3::new(0.5, 0.5, 1.0),
            q_min_rad: SVector::repeat(-2.0),
            q_max_rad: SVector::repeat(2.0),
            joint_margin_rad: 0.1,
        };
        let r = Reference::<f32, 7> {
            position_m: Vector3::new(0.3, 0.0, 0.5),
            rotation: Matrix3::identity(),
            twist: Vector6::zeros(),
            acceleration: Vector6::zeros(),
            q_rad: SVector::zeros(),
            qd_rad_s: SVector::zeros(),
        };
        let mut g = Generator::new(c, &r).unwrap();
        g.set_target(&Target::Tool(ToolTarget::at_rest(
            Vector3::new(0.1, 0.1, 0.4),
            Vector3::new(0.0, 0.0, 1.5707964),
        )))
        .unwrap();
        for _ in 0..3000 {
            g.advance(1e-3);
            let s = g.tool_state();
            assert!(s.velocity_m_s.norm() <= 0.25 * 1.0001);
        }
        let s = g.tool_state();
        assert!((s.position_m - Vector3::new(0.1, 0.1, 0.4)).norm() < 1e-6);
        assert!((s.rotation.m21 - 1.0).abs() < 1e-5);
    }
}
