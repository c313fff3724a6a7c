//! URDF → [`Model`]: serial chains of revolute joints with a named tip frame, fixed joints merged.
//!
//! * The chain is the path from the root link to the tip link (`tip`, or the only leaf when the
//!   tree has one). Revolute and continuous joints on it become the model's joints, in order;
//!   fixed joints on it are folded into the next joint's placement (or the tip's).
//! * Links hanging off the chain through fixed joints are merged into the body they hang from.
//!   A movable joint off the chain is an error ([`UrdfError::Branch`]) unless it is named in
//!   `fixed` (e.g. the fingers of a hand), which freezes it at 0.
//! * Each body's mass, centre of mass and inertia are the composite of every link rigidly attached
//!   to that joint. A link without `<inertial>` is massless (the URDF meaning); a chain whose moving
//!   links are all massless, a negative mass or an inertia that is not physical (not positive
//!   semi-definite, or violating the triangle inequality) is an error.
//! * Joint `<dynamics damping friction>` become the joint's viscous and Coulomb friction; `effort`
//!   the torque limit (0 or absent: unlimited); continuous joints have no position limits.
//! * Prismatic, floating and planar joints on the chain are refused ([`UrdfError::UnsupportedJoint`]).

use std::collections::HashMap;
use std::path::Path;

use armbus_firmware::model::{Body, Friction, Joint, Model};
use nalgebra::{Matrix3, Rotation3, Vector3};
use urdf_rs::{JointType, Pose, Robot};

/// The names of the built-in arms (`[arm] builtin = ...`; the rig builds them).
pub const BUILT_IN_ARMS: [&str; 2] = ["r2", "openarm"];

/// What the loader cannot take.
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfError {
    /// The file could not be read or parsed.
    Parse(String),
    /// No link without a parent, or more than one.
    Root(String),
    /// The tip link does not exist.
    NoSuchTip(String),
    /// The tree branches and no tip was named, or a link has two parents.
    Ambiguous(String),
    /// A movable joint is not on the chain to the tip.
    Branch {
        /// The joint.
        joint: String,
    },
    /// A joint type on the chain that the model cannot represent.
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint named in `fixed` does not exist.
    NoSuchJoint(String),
    /// An inertial that is not physical.
    BadInertial {
        /// The link.
        link: String,
        /// Why.
        reason: String,
    },
    /// No moving link has any mass.
    NoInertia,
    /// A joint moves no mass at all (every link beyond it lacks an `<inertial>`): M would have a
    /// zero row and column for it at every configuration.
    MasslessSubtree {
        /// The joint.
        joint: String,
    },
    /// The chain has a different number of joints than asked for.
    JointCount {
        /// Joints found.
        found: usize,
        /// Joints asked for.
        expected: usize,
    },
    /// A zero-length joint axis.
    BadAxis(String),
    /// A number of a joint or link that is NaN or infinite.
    NotFinite {
        /// The joint or link.
        element: String,
        /// Which of its values.
        what: String,
    },
    /// A part of the tree not connected to the rest: a second root, or a joint naming a link that
    /// does not exist.
    Detached(String),
    /// A tip or a joint to fix asked of the built-in arm, which has neither.
    BuiltIn(String),
}

impl std::fmt::Display for UrdfError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            UrdfError::Parse(e) => write!(f, "cannot read the URDF: {e}"),
            UrdfError::Root(e) => write!(f, "no single root link: {e}"),
            UrdfError::NoSuchTip(t) => write!(f, "tip frame `{t}` is not a link of this URDF"),
            UrdfError::Ambiguous(e) => write!(f, "{e}"),
            UrdfError::Branch { joint } => write!(
                f,
                "movable joint `{joint}` is not on the chain to the tip (a branch); freeze it with --fix {joint} or pick another --tip"
            ),
            UrdfError::UnsupportedJoint { joint, kind } => {
                write!(f, "joint `{joint}` is {kind}; only revolute, continuous and fixed joints are supported on the chain")
            }
            UrdfError::NoSuchJoint(j) => write!(f, "joint `{j}` (to fix) is not in this URDF"),
            UrdfError::BadInertial { link, reason } => write!(f, "link `{link}`: {reason}"),
            UrdfError::NoInertia => write!(f, "no moving link has an <inertial>: the mass matrix would be zero"),
            UrdfError::MasslessSubtree { joint } => write!(
                f,
                "joint `{joint}` moves no mass (no link beyond it has an <inertial>): its row of M would be zero"
            ),
            UrdfError::JointCount { found, expected } => {
                write!(f, "the chain has {found} movable joints, {expected} expected")
            }
            UrdfError::BadAxis(j) => write!(f, "joint `{j}` has a zero-length axis"),
            UrdfError::NotFinite { element, what } => write!(f, "{element}: {what} is not a finite number"),
            UrdfError::Detached(e) | UrdfError::BuiltIn(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for UrdfError {}

/// A loaded chain, of any length (convert with [`Chain::model`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The joints, base first.
    pub joints: Vec<Joint<f64>>,
    /// Their names.
    pub joint_names: Vec<String>,
    /// Tool point in the last joint's frame, m.
    pub tip_translation_m: Vector3<f64>,
    /// Tool rotation in the last joint's frame.
    pub tip_rotation: Matrix3<f64>,
    /// Name of the tip link.
    pub tip: String,
    /// Links without mass (informational).
    pub massless_links: Vec<String>,
}

impl Chain {
    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// `true` when there is no movable joint.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The model with `N` joints and the given gravity.
    pub fn model<const N: usize>(&self, gravity_m_s2: Vector3<f64>) -> Result<Model<f64, N>, UrdfError> {
        let joints: [Joint<f64>; N] = self
            .joints
            .clone()
            .try_into()
            .map_err(|_| UrdfError::JointCount { found: self.joints.len(), expected: N })?;
        Ok(Model { joints, tip_translation_m: self.tip_translation_m, tip_rotation: self.tip_rotation, gravity_m_s2 })
    }
}

/// A rigid transform.
#[derive(Debug, Clone, Copy)]
struct Iso {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Iso {
    fn identity() -> Self {
        Self { r: Matrix3::identity(), p: Vector3::zeros() }
    }
    fn from_pose(pose: &Pose) -> Self {
        let [roll, pitch, yaw] = pose.rpy.0;
        // URDF: R = Rz(yaw) Ry(pitch) Rx(roll).
        let r = Rotation3::from_euler_angles(roll, pitch, yaw).into_inner();
        Self { r, p: Vector3::from(pose.xyz.0) }
    }
    fn then(&self, b: &Iso) -> Iso {
        Iso { r: self.r * b.r, p: self.p + self.r * b.p }
    }
}

/// Mass, first moment and inertia about the frame origin, accumulated.
#[derive(Debug, Clone, Copy)]
struct Composite {
    mass: f64,
    first: Vector3<f64>,
    inertia_o: Matrix3<f64>,
}

impl Composite {
    fn zero() -> Self {
        Self { mass: 0.0, first: Vector3::zeros(), inertia_o: Matrix3::zeros() }
    }
    fn add(&mut self, mass: f64, com: Vector3<f64>, inertia_c: Matrix3<f64>) {
        let cx = com.cross_matrix();
        self.mass += mass;
        self.first += com * mass;
        self.inertia_o += inertia_c - cx * cx * mass;
    }
    fn body(&self) -> Body<f64> {
        if self.mass <= 0.0 {
            return Body { mass_kg: 0.0, com_m: Vector3::zeros(), inertia_kgm2: self.inertia_o };
        }
        let com = self.first / self.mass;
        let cx = com.cross_matrix();
        let ic = self.inertia_o + cx * cx * self.mass;
        Body { mass_kg: self.mass, com_m: com, inertia_kgm2: (ic + ic.transpose()) * 0.5 }
    }
}

fn check_inertial(link: &urdf_rs::Link) -> Result<(f64, Matrix3<f64>), UrdfError> {
    let i = &link.inertial.inertia;
    let m = link.inertial.mass.value;
    let tensor = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let bad = |reason: String| UrdfError::BadInertial { link: link.name.clone(), reason };
    if !m.is_finite() || m < 0.0 {
        return Err(bad(format!("mass {m} kg is not a non-negative number")));
    }
    if tensor.iter().any(|x| !x.is_finite()) {
        return Err(bad("inertia is not finite".into()));
    }
    let eig = tensor.symmetric_eigenvalues();
    let scale = eig.amax().max(1e-300);
    if eig.iter().any(|&e| e < -1e-9 * scale) {
        return Err(bad(format!("inertia is not positive semi-definite (eigenvalues {eig:?})")));
    }
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    let tol = 1e-9 * scale;
    if a + b < c - tol || a + c < b - tol || b + c < a - tol {
        return Err(bad(format!("principal inertias {a}, {b}, {c} violate the triangle inequality")));
    }
    if m == 0.0 && scale > 1e-300 && eig.amax() > 0.0 {
        return Err(bad("zero mass with a non-zero inertia".into()));
    }
    Ok((m, tensor))
}

/// Largest URDF file the loader reads, bytes.
pub const MAX_FILE_BYTES: u64 = 16 << 20;
/// Deepest XML element nesting the loader parses (a URDF needs four: robot, link, inertial, mass).
pub const MAX_XML_DEPTH: usize = 32;

/// The deepest element nesting of XML `text`, counted without parsing (tags, not their content:
/// comments, processing instructions, declarations and self-closing tags do not nest). Stops
/// counting past `limit`.
pub fn xml_depth(text: &str, limit: usize) -> usize {
    let b = text.as_bytes();
    let (mut depth, mut max, mut i) = (0usize, 0usize, 0usize);
    while let Some(off) = b.get(i..).and_then(|rest| rest.iter().position(|&c| c == b'<')) {
        i += off + 1;
        match b.get(i) {
            Some(b'/') => depth = depth.saturating_sub(1),
            Some(b'!') | Some(b'?') => {}
            Some(_) => {
                let end = b.get(i..).and_then(|rest| rest.iter().position(|&c| c == b'>')).map_or(b.len(), |e| i + e);
                if b.get(end.saturating_sub(1)) != Some(&b'/') {
                    depth += 1;
                    max = max.max(depth);
                    if max > limit {
                        return max;
                    }
                }
            }
            None => break,
        }
    }
    max
}

/// Loads `path`. `tip`: the tip link (default: the only leaf); `fixed`: movable joints to freeze.
pub fn load(path: &Path, tip: Option<&str>, fixed: &[String]) -> Result<Chain, UrdfError> {
    let parse = |e: String| UrdfError::Parse(format!("{}: {e}", path.display()));
    let size = std::fs::metadata(path).map_err(|e| parse(e.to_string()))?.len();
    if size > MAX_FILE_BYTES {
        return Err(parse(format!("{size} bytes; at most {MAX_FILE_BYTES} are read")));
    }
    let text = std::fs::read_to_string(path).map_err(|e| parse(e.to_string()))?;
    load_str(&text, tip, fixed).map_err(|e| match e {
        UrdfError::Parse(m) => parse(m),
        other => other,
    })
}

/// Loads URDF text (see [`load`]).
pub fn load_str(text: &str, tip: Option<&str>, fixed: &[String]) -> Result<Chain, UrdfError> {
    let depth = xml_depth(text, MAX_XML_DEPTH);
    if depth > MAX_XML_DEPTH {
        return Err(UrdfError::Parse(format!("XML nested deeper than {MAX_XML_DEPTH} elements")));
    }
    let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
    from_robot(&robot, tip, fixed)
}

/// Every number the model takes from a joint or a link is finite; every joint joins two links.
fn check_numbers(robot: &Robot) -> Result<(), UrdfError> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let bad = |joint: &str, what: &str| UrdfError::NotFinite { element: format!("joint `{joint}`"), what: what.into() };
    let names: std::collections::HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    for j in &robot.joints {
        if !finite(&j.origin.xyz.0) || !finite(&j.origin.rpy.0) {
            return Err(bad(&j.name, "origin"));
        }
        if !finite(&j.axis.xyz.0) {
            return Err(bad(&j.name, "axis"));
        }
        let l = &j.limit;
        if !finite(&[l.lower, l.upper, l.effort, l.velocity]) {
            return Err(bad(&j.name, "limit"));
        }
        if let Some(d) = &j.dynamics {
            if !(d.damping.is_finite() && d.damping >= 0.0 && d.friction.is_finite() && d.friction >= 0.0) {
                return Err(bad(&j.name, "dynamics (damping and friction must be finite and ≥ 0)"));
            }
        }
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !names.contains(link.as_str()) {
                return Err(UrdfError::Detached(format!(
                    "joint `{}` names {role} link `{link}`, which does not exist",
                    j.name
                )));
            }
        }
    }
    for l in &robot.links {
        let o = &l.inertial.origin;
        if !finite(&o.xyz.0) || !finite(&o.rpy.0) {
            return Err(UrdfError::NotFinite { element: format!("link `{}`", l.name), what: "inertial origin".into() });
        }
    }
    Ok(())
}

fn is_fixed(j: &urdf_rs::Joint, fixed: &[String]) -> bool {
    matches!(j.joint_type, JointType::Fixed) || fixed.iter().any(|f| f == &j.name)
}

fn from_robot(robot: &Robot, tip: Option<&str>, fixed: &[String]) -> Result<Chain, UrdfError> {
    check_numbers(robot)?;
    for f in fixed {
        if !robot.joints.iter().any(|j| &j.name == f) {
            return Err(UrdfError::NoSuchJoint(f.clone()));
        }
    }
    let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        if parent_joint.insert(j.child.link.as_str(), j).is_some() {
            return Err(UrdfError::Ambiguous(format!("link `{}` has two parent joints", j.child.link)));
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let roots: Vec<&str> =
        robot.links.iter().map(|l| l.name.as_str()).filter(|n| !parent_joint.contains_key(n)).collect();
    let [root] = roots.as_slice() else {
        if roots.len() > 1 {
            return Err(UrdfError::Detached(format!(
                "{} links have no parent joint ({}): only one may be the root; the others are detached parts",
                roots.len(),
                roots.iter().take(8).copied().collect::<Vec<_>>().join(", ")
            )));
        }
        return Err(UrdfError::Root(format!("candidates {roots:?}")));
    };
    let tip_name = match tip {
        Some(t) => {
            if !links.contains_key(t) {
                return Err(UrdfError::NoSuchTip(t.into()));
            }
            t.to_string()
        }
        None => {
            let leaves: Vec<&str> =
                robot.links.iter().map(|l| l.name.as_str()).filter(|n| !children.contains_key(n)).collect();
            match leaves.as_slice() {
                [one] => one.to_string(),
                _ => {
                    return Err(UrdfError::Ambiguous(format!(
                        "the tree has several leaves {leaves:?}: name the tip frame (--tip)"
                    )))
                }
            }
        }
    };
    // Path root → tip, as the joints crossed.
    let mut path: Vec<&urdf_rs::Joint> = Vec::new();
    let mut at = tip_name.as_str();
    while let Some(j) = parent_joint.get(at) {
        path.push(j);
        at = j.parent.link.as_str();
        if path.len() > robot.joints.len() {
            return Err(UrdfError::Ambiguous("the joints form a loop".into()));
        }
    }
    path.reverse();
    let on_path: Vec<&str> = path.iter().map(|j| j.name.as_str()).collect();

    // Walk the chain. `frame` = transform from the current body frame (the last movable joint's,
    // or the base) to the link being visited; `body` collects what is rigid with that frame.
    let mut joints = Vec::new();
    let mut names = Vec::new();
    let mut massless = Vec::new();
    let mut body = Composite::zero();
    let mut frame = Iso::identity();
    let mut pending_origin = Iso::identity();
    let mut moving_mass = 0.0;
    let mut before_first = true;

    // Adds `link` (at `at` from the body frame) and its off-chain fixed subtrees, depth first in
    // document order, with an explicit stack (a file's tree depth is not the program's stack depth).
    struct Tree<'a> {
        links: &'a HashMap<&'a str, &'a urdf_rs::Link>,
        children: &'a HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
        on_path: &'a [&'a str],
        fixed: &'a [String],
    }
    impl Tree<'_> {
        fn attach(
            &self,
            link: &str,
            at: Iso,
            body: &mut Composite,
            massless: &mut Vec<String>,
        ) -> Result<(), UrdfError> {
            let mut stack: Vec<(&str, Iso)> = vec![(link, at)];
            while let Some((link, at)) = stack.pop() {
                if let Some(l) = self.links.get(link) {
                    let (m, tensor) = check_inertial(l)?;
                    if m > 0.0 {
                        let o = at.then(&Iso::from_pose(&l.inertial.origin));
                        body.add(m, o.p, o.r * tensor * o.r.transpose());
                    } else {
                        massless.push(l.name.clone());
                    }
                }
                let kids = self.children.get(link).map(|v| v.as_slice()).unwrap_or(&[]);
                let off_chain = || kids.iter().filter(|j| !self.on_path.contains(&j.name.as_str()));
                if let Some(j) = off_chain().find(|j| !is_fixed(j, self.fixed)) {
                    return Err(UrdfError::Branch { joint: j.name.clone() });
                }
                // Pushed in reverse, so that they are visited in document order.
                let next: Vec<_> =
                    off_chain().map(|j| (j.child.link.as_str(), at.then(&Iso::from_pose(&j.origin)))).collect();
                stack.extend(next.into_iter().rev());
            }
            Ok(())
        }
    }
    let tree = Tree { links: &links, children: &children, on_path: &on_path, fixed };

    tree.attach(root, Iso::identity(), &mut body, &mut massless)?;
    for j in &path {
        let origin = Iso::from_pose(&j.origin);
        if is_fixed(j, fixed) {
            frame = frame.then(&origin);
            pending_origin = pending_origin.then(&origin);
            tree.attach(&j.child.link, frame, &mut body, &mut massless)?;
            continue;
        }
        match j.joint_type {
            JointType::Revolute | JointType::Continuous => {}
            ref other => {
                return Err(UrdfError::UnsupportedJoint {
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                })
            }
        }
        // Close the body of the previous joint.
        if !before_first {
            if let Some(last) = joints.last_mut() {
                let last: &mut Joint<f64> = last;
                last.body = body.body();
                moving_mass += body.mass;
            }
        }
        before_first = false;
        body = Composite::zero();
        let axis = Vector3::from(j.axis.xyz.0);
        let n = axis.norm();
        if n.is_nan() || n <= 1e-12 {
            return Err(UrdfError::BadAxis(j.name.clone()));
        }
        let continuous = matches!(j.joint_type, JointType::Continuous);
        let lim = &j.limit;
        let effort = if lim.effort > 0.0 { lim.effort } else { f64::INFINITY };
        let velocity = if lim.velocity > 0.0 { lim.velocity } else { f64::INFINITY };
        let limits = if continuous || lim.lower >= lim.upper {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            (lim.lower, lim.upper)
        };
        let friction = match &j.dynamics {
            Some(d) => Friction { viscous_nm_s_rad: d.damping, coulomb_nm: d.friction, coulomb_velocity_rad_s: 0.01 },
            None => Friction::none(),
        };
        let placed = pending_origin.then(&origin);
        joints.push(Joint {
            origin_rotation: placed.r,
            origin_translation_m: placed.p,
            axis: axis / n,
            body: Body { mass_kg: 0.0, com_m: Vector3::zeros(), inertia_kgm2: Matrix3::zeros() },
            position_limits_rad: limits,
            velocity_limit_rad_s: velocity,
            torque_limit_nm: effort,
            friction,
        });
        names.push(j.name.clone());
        frame = Iso::identity();
        pending_origin = Iso::identity();
        tree.attach(&j.child.link, frame, &mut body, &mut massless)?;
    }
    if let Some(last) = joints.last_mut() {
        last.body = body.body();
        moving_mass += body.mass;
    }
    if joints.is_empty() || moving_mass <= 0.0 {
        return Err(UrdfError::NoInertia);
    }
    // The most distal joints must carry something, or M is singular everywhere.
    if let Some((k, _)) =
        joints.iter().enumerate().rev().find(|(_, j)| j.body.mass_kg > 0.0 || j.body.inertia_kgm2 != Matrix3::zeros())
    {
        if let Some(name) = names.get(k + 1) {
            return Err(UrdfError::MasslessSubtree { joint: name.clone() });
        }
    }
    Ok(Chain {
        joints,
        joint_names: names,
        tip_translation_m: frame.p,
        tip_rotation: frame.r,
        tip: tip_name,
        massless_links: massless,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/r2-arm").join(name)
    }

    #[test]
    fn r2_urdf_is_the_built_in_model() {
        let chain = load(&data("r2_arm.urdf"), None, &[]).unwrap();
        assert_eq!(chain.tip, "tip");
        assert_eq!(chain.joint_names, ["J1", "J2", "J3", "J4", "J5", "J6", "J7"]);
        let m = chain.model::<7>(Vector3::new(0.0, 0.0, -9.81)).unwrap();
        let r2 = Model::<f64, 7>::r2();
        for (a, b) in m.joints.iter().zip(&r2.joints) {
            assert!((a.origin_translation_m - b.origin_translation_m).norm() < 1e-15);
            assert!((a.origin_rotation - b.origin_rotation).norm() < 1e-15);
            assert!((a.axis - b.axis).norm() < 1e-15);
            assert!((a.body.mass_kg - b.body.mass_kg).abs() < 1e-15);
            assert!((a.body.com_m - b.body.com_m).norm() < 1e-15);
            assert!((a.body.inertia_kgm2 - b.body.inertia_kgm2).norm() < 1e-15);
            assert_eq!(a.torque_limit_nm, b.torque_limit_nm);
            assert_eq!(a.position_limits_rad, b.position_limits_rad);
        }
        assert!((m.tip_translation_m - r2.tip_translation_m).norm() < 1e-15);
        assert!(chain.model::<6>(Vector3::zeros()).is_err());
    }

    const BRANCHED: &str = r#"<robot name="b">
      <link name="base"/>
      <joint name="a" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
      <link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
      <link name="l2"><inertial><origin xyz="0 0 0.2"/><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="finger" type="prismatic"><parent link="l2"/><child link="f"/><origin xyz="0 0 0.4"/><axis xyz="1 0 0"/>
        <limit lower="0" upper="0.04" effort="10" velocity="1"/></joint>
      <link name="f"><inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="tool" type="fixed"><parent link="l2"/><child link="tcp"/><origin xyz="0 0 0.3" rpy="0 0 1.5707963267948966"/></joint>
      <link name="tcp"/>
    </robot>"#;

    #[test]
    fn branches_need_a_tip_and_movable_side_joints_must_be_fixed() {
        assert!(matches!(load_str(BRANCHED, None, &[]), Err(UrdfError::Ambiguous(_))));
        assert_eq!(load_str(BRANCHED, Some("tcp"), &[]), Err(UrdfError::Branch { joint: "finger".into() }));
        let chain = load_str(BRANCHED, Some("tcp"), &["finger".into()]).unwrap();
        assert_eq!(chain.len(), 2);
        // The finger (0.5 kg at z = 0.4) is merged into l2 (2 kg at z = 0.2).
        let b = chain.joints[1].body;
        assert!((b.mass_kg - 2.5).abs() < 1e-12);
        assert!((b.com_m - Vector3::new(0.0, 0.0, (2.0 * 0.2 + 0.5 * 0.4) / 2.5)).norm() < 1e-12);
        assert!((chain.tip_translation_m - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
        assert!((chain.tip_rotation[(1, 0)] - 1.0).abs() < 1e-12);
        assert_eq!(
            load_str(BRANCHED, Some("f"), &[]).unwrap_err(),
            UrdfError::UnsupportedJoint { joint: "finger".into(), kind: "prismatic".into() }
        );
        assert_eq!(load_str(BRANCHED, Some("tcp"), &["nope".into()]), Err(UrdfError::NoSuchJoint("nope".into())));
        assert_eq!(load_str(BRANCHED, Some("nowhere"), &[]), Err(UrdfError::NoSuchTip("nowhere".into())));
    }

    #[test]
    fn unphysical_or_missing_inertia_is_refused() {
        let bad = BRANCHED.replace(r#"<mass value="2"/>"#, r#"<mass value="-2"/>"#);
        assert!(matches!(load_str(&bad, Some("tcp"), &["finger".into()]), Err(UrdfError::BadInertial { .. })));
        let bad = BRANCHED.replace(
            r#"<mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1""#,
            r#"<mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.1""#,
        );
        let e = load_str(&bad, Some("tcp"), &["finger".into()]).unwrap_err();
        assert!(e.to_string().contains("triangle"), "{e}");
        let none = r#"<robot name="n"><link name="a"/><joint name="j" type="continuous"><parent link="a"/><child link="b"/>
            <axis xyz="0 0 1"/></joint><link name="b"/></robot>"#;
        assert_eq!(load_str(none, None, &[]), Err(UrdfError::NoInertia));
        // The last link lacks its inertial: the last joint moves nothing.
        let tail = r#"<robot name="t"><link name="a"/>
            <joint name="j1" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
            <link name="b"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
            <joint name="j2" type="continuous"><parent link="b"/><child link="c"/><axis xyz="0 1 0"/></joint>
            <link name="c"/></robot>"#;
        assert_eq!(load_str(tail, None, &[]), Err(UrdfError::MasslessSubtree { joint: "j2".into() }));
        assert!(matches!(load_str("<robot", None, &[]), Err(UrdfError::Parse(_))));
    }
}
