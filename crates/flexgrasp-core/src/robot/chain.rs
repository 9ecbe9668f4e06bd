//! The kinematic model: a tree of named links joined by URDF-style joints, forward kinematics of
//! every link frame and the analytic geometric Jacobian of any point on any link.
//!
//! A [`RobotModel`] keeps links and joints in the order they were given (a URDF loader can push
//! them in file order) and checks that they form one tree; each moving joint owns one entry of the
//! configuration vector `q` (in joint order). Frames follow URDF: a joint's frame is
//! `parent_from_joint` in its parent link, it moves about/along its `axis` (given in the joint
//! frame), and the child link's frame is the joint frame after the motion. Link geometry
//! (collision shapes, grippers) is meant to live next to the model, indexed by link.

use glam::{DAffine3, DMat3, DVec3};
use thiserror::Error;

use super::{SplitMix64, pose_from_affine};
use crate::math::Pose;

/// How a joint moves its child link relative to its parent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Rotation about the axis within position limits (rad).
    Revolute,
    /// Rotation about the axis without position limits (rad).
    Continuous,
    /// Translation along the axis within position limits (m).
    Prismatic,
    /// No motion: the child is rigidly attached to the parent.
    Fixed,
}

impl JointKind {
    /// Whether the joint has a configuration variable (everything but `Fixed`).
    pub fn is_moving(self) -> bool {
        self != JointKind::Fixed
    }

    /// Whether the joint rotates (`Revolute` or `Continuous`).
    pub fn is_rotational(self) -> bool {
        matches!(self, JointKind::Revolute | JointKind::Continuous)
    }
}

/// Limits of a moving joint: position in rad (m for prismatic joints), velocity in rad/s (m/s).
/// Continuous joints have infinite position limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position.
    pub lower: f64,
    /// Highest position.
    pub upper: f64,
    /// Largest speed (non-negative; 0 when unknown).
    pub velocity: f64,
}

impl JointLimits {
    /// Limits from a position range and a velocity limit.
    pub const fn new(lower: f64, upper: f64, velocity: f64) -> Self {
        Self {
            lower,
            upper,
            velocity,
        }
    }

    /// Whether `value` lies within the position limits, allowing `tolerance` either side.
    pub fn contains(&self, value: f64, tolerance: f64) -> bool {
        value >= self.lower - tolerance && value <= self.upper + tolerance
    }

    /// `value` moved into the position limits.
    pub fn clamp(&self, value: f64) -> f64 {
        value.max(self.lower).min(self.upper)
    }
}

/// A rigid body of the robot, known by its name; its frame is `world_from_link` in the model's
/// forward kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Unique name (as in URDF `<link name="..">`).
    pub name: String,
}

impl Link {
    /// A link called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        Self { name: name.into() }
    }
}

/// A joint between two links, as in URDF.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Unique name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Index of the parent link in the model's link list.
    pub parent: usize,
    /// Index of the child link in the model's link list.
    pub child: usize,
    /// The joint frame in the parent link frame (URDF `<origin>`, see
    /// [`origin_from_xyz_rpy`](super::origin_from_xyz_rpy)); must be rigid.
    pub parent_from_joint: DAffine3,
    /// Unit rotation or translation axis in the joint frame (unused by fixed joints).
    pub axis: DVec3,
    /// Position and velocity limits (unused by fixed joints).
    pub limits: JointLimits,
}

impl Joint {
    /// A revolute joint rotating about `axis` within `limits` (rad, rad/s).
    pub fn revolute(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
        axis: DVec3,
        limits: JointLimits,
    ) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Revolute,
            parent,
            child,
            parent_from_joint,
            axis,
            limits,
        }
    }

    /// A continuous (unlimited revolute) joint with a velocity limit (rad/s).
    pub fn continuous(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
        axis: DVec3,
        velocity: f64,
    ) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Continuous,
            parent,
            child,
            parent_from_joint,
            axis,
            limits: JointLimits::new(f64::NEG_INFINITY, f64::INFINITY, velocity),
        }
    }

    /// A prismatic joint sliding along `axis` within `limits` (m, m/s).
    pub fn prismatic(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
        axis: DVec3,
        limits: JointLimits,
    ) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Prismatic,
            parent,
            child,
            parent_from_joint,
            axis,
            limits,
        }
    }

    /// A fixed joint: the child sits at `parent_from_joint` in the parent.
    pub fn fixed(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
    ) -> Self {
        Self {
            name: name.into(),
            kind: JointKind::Fixed,
            parent,
            child,
            parent_from_joint,
            axis: DVec3::Z,
            limits: JointLimits::new(0.0, 0.0, 0.0),
        }
    }

    /// The child link frame in the parent link frame at joint position `value` (rad or m).
    pub fn parent_from_child(&self, value: f64) -> DAffine3 {
        let motion = match self.kind {
            JointKind::Fixed => return self.parent_from_joint,
            JointKind::Revolute | JointKind::Continuous => {
                DAffine3::from_axis_angle(self.axis, value)
            }
            JointKind::Prismatic => DAffine3::from_translation(self.axis * value),
        };
        self.parent_from_joint * motion
    }
}

/// Why a model or a configuration was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RobotError {
    /// The model has no links.
    #[error("robot has no links")]
    NoLinks,
    /// Two links share a name.
    #[error("two links are named '{0}'")]
    DuplicateLink(String),
    /// Two joints share a name.
    #[error("two joints are named '{0}'")]
    DuplicateJoint(String),
    /// A joint names a link index that does not exist.
    #[error("joint '{joint}' refers to link index {index}, but the robot has {links} links")]
    LinkIndex {
        /// The joint's name.
        joint: String,
        /// The bad index.
        index: usize,
        /// Number of links.
        links: usize,
    },
    /// The links and joints are not one tree (several roots, a cycle, a link with two parents).
    #[error("links and joints do not form one tree: {0}")]
    NotATree(String),
    /// A joint has a bad origin, axis or limits.
    #[error("joint '{joint}': {detail}")]
    InvalidJoint {
        /// The joint's name.
        joint: String,
        /// What is wrong.
        detail: String,
    },
    /// A configuration has the wrong number of values or a non-finite value.
    #[error("configuration has {got} values, but the robot has {expected} joints")]
    ConfigurationLength {
        /// The robot's degrees of freedom.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A configuration value is NaN or infinite.
    #[error("configuration value {index} is not a finite number")]
    NonFinite {
        /// Index in `q`.
        index: usize,
    },
    /// A link index is out of range.
    #[error("link index {index} is out of range: the robot has {links} links")]
    NoSuchLink {
        /// The bad index.
        index: usize,
        /// Number of links.
        links: usize,
    },
}

/// A ball that contains every position a point on a link can reach, whatever the configuration
/// (joint limits ignored): targets outside it are unreachable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachSphere {
    /// Centre in the world frame (m): a point no joint can move, e.g. the shoulder.
    pub center: DVec3,
    /// Radius (m).
    pub radius: f64,
}

impl ReachSphere {
    /// Whether `point_in_world` is within the radius plus `tolerance` of the centre.
    pub fn contains(&self, point_in_world: DVec3, tolerance: f64) -> bool {
        (point_in_world - self.center).length() <= self.radius + tolerance
    }
}

/// The motion of one forward-kinematics step, with its configuration index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Motion {
    Fixed,
    /// Rotation about the joint frame's z axis (`sign` = ±1), the common URDF case.
    RevoluteZ {
        variable: usize,
        sign: f64,
    },
    Revolute {
        variable: usize,
        axis: DVec3,
    },
    Prismatic {
        variable: usize,
        axis: DVec3,
    },
}

/// One joint in forward-kinematics order: `world_from_child = world_from_parent * origin * motion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FkStep {
    pub(crate) parent: usize,
    pub(crate) child: usize,
    pub(crate) origin: DAffine3,
    pub(crate) motion: Motion,
}

impl FkStep {
    /// `world_from_child` for the configuration `q`.
    #[inline]
    pub(crate) fn apply(&self, world_from_parent: &DAffine3, q: &[f64]) -> DAffine3 {
        let origin = &self.origin;
        match self.motion {
            Motion::Fixed => *world_from_parent * *origin,
            Motion::RevoluteZ { variable, sign } => {
                let (s, c) = q[variable].sin_cos();
                let s = s * sign;
                let m = &origin.matrix3;
                let local = DMat3::from_cols(
                    m.x_axis * c + m.y_axis * s,
                    m.y_axis * c - m.x_axis * s,
                    m.z_axis,
                );
                DAffine3 {
                    matrix3: world_from_parent.matrix3 * local,
                    translation: world_from_parent.transform_point3(origin.translation),
                }
            }
            Motion::Revolute { variable, axis } => DAffine3 {
                matrix3: world_from_parent.matrix3
                    * (origin.matrix3 * DMat3::from_axis_angle(axis, q[variable])),
                translation: world_from_parent.transform_point3(origin.translation),
            },
            Motion::Prismatic { variable, axis } => DAffine3 {
                matrix3: world_from_parent.matrix3 * origin.matrix3,
                translation: world_from_parent
                    .transform_point3(origin.translation + origin.matrix3 * (axis * q[variable])),
            },
        }
    }
}

/// A robot: links, joints, their configuration variables and forward kinematics.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    root: usize,
    link_parent_joint: Vec<Option<usize>>,
    joint_variable: Vec<Option<usize>>,
    variable_joint: Vec<usize>,
    steps: Vec<FkStep>,
    home: Vec<f64>,
    world_from_base: DAffine3,
    /// Reach sphere of each link's origin, in the base frame.
    link_reach: Vec<ReachSphere>,
}

/// Tolerance for "the origin lies on that axis" and rigid-rotation checks.
const GEOMETRY_EPS: f64 = 1e-9;

impl RobotModel {
    /// Checks and builds a model. The joints must connect the links into one tree (one root link,
    /// the base, every other link the child of exactly one joint); moving joints need a non-zero
    /// finite axis (normalised here) and, unless continuous, finite limits with `lower <= upper`.
    /// The configuration variables are the moving joints in the order given. The home
    /// configuration starts as zeros moved into the limits; the base sits at the world origin.
    pub fn new(
        name: impl Into<String>,
        links: Vec<Link>,
        mut joints: Vec<Joint>,
    ) -> Result<Self, RobotError> {
        if links.is_empty() {
            return Err(RobotError::NoLinks);
        }
        for (i, link) in links.iter().enumerate() {
            if links[..i].iter().any(|other| other.name == link.name) {
                return Err(RobotError::DuplicateLink(link.name.clone()));
            }
        }
        let mut link_parent_joint = vec![None; links.len()];
        for (j, joint) in joints.iter_mut().enumerate() {
            check_joint(joint, links.len())?;
            if link_parent_joint[joint.child].is_some() {
                return Err(RobotError::NotATree(format!(
                    "link '{}' is the child of more than one joint",
                    links[joint.child].name
                )));
            }
            link_parent_joint[joint.child] = Some(j);
        }
        for (j, joint) in joints.iter().enumerate() {
            if joints[..j].iter().any(|other| other.name == joint.name) {
                return Err(RobotError::DuplicateJoint(joint.name.clone()));
            }
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|&l| link_parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => return Err(RobotError::NotATree("no root link (a cycle)".into())),
            _ => {
                let names: Vec<&str> = roots.iter().map(|&l| links[l].name.as_str()).collect();
                return Err(RobotError::NotATree(format!(
                    "several root links: {}",
                    names.join(", ")
                )));
            }
        };

        let mut joint_variable = vec![None; joints.len()];
        let mut variable_joint = Vec::new();
        for (j, joint) in joints.iter().enumerate() {
            if joint.kind.is_moving() {
                joint_variable[j] = Some(variable_joint.len());
                variable_joint.push(j);
            }
        }

        // Breadth-first from the root: parents before children.
        let mut order = Vec::with_capacity(joints.len());
        let mut frontier = vec![root];
        while let Some(link) = frontier.pop() {
            for (j, joint) in joints.iter().enumerate() {
                if joint.parent == link {
                    order.push(j);
                    frontier.push(joint.child);
                }
            }
        }
        if order.len() != joints.len() {
            return Err(RobotError::NotATree(
                "some links are not connected to the root (a cycle)".into(),
            ));
        }
        let steps = order
            .iter()
            .map(|&j| {
                let joint = &joints[j];
                let motion = match (joint.kind, joint_variable[j]) {
                    (JointKind::Fixed, _) | (_, None) => Motion::Fixed,
                    (JointKind::Prismatic, Some(variable)) => Motion::Prismatic {
                        variable,
                        axis: joint.axis,
                    },
                    (_, Some(variable)) if joint.axis == DVec3::Z => Motion::RevoluteZ {
                        variable,
                        sign: 1.0,
                    },
                    (_, Some(variable)) if joint.axis == DVec3::NEG_Z => Motion::RevoluteZ {
                        variable,
                        sign: -1.0,
                    },
                    (_, Some(variable)) => Motion::Revolute {
                        variable,
                        axis: joint.axis,
                    },
                };
                FkStep {
                    parent: joint.parent,
                    child: joint.child,
                    origin: joint.parent_from_joint,
                    motion,
                }
            })
            .collect();

        let home = variable_joint
            .iter()
            .map(|&j| joints[j].limits.clamp(0.0))
            .collect();
        let mut robot = Self {
            name: name.into(),
            links,
            joints,
            root,
            link_parent_joint,
            joint_variable,
            variable_joint,
            steps,
            home,
            world_from_base: DAffine3::IDENTITY,
            link_reach: Vec::new(),
        };
        let frames = robot.forward_kinematics(&robot.home)?;
        robot.link_reach = (0..robot.links.len())
            .map(|link| robot.compute_reach(&frames, link))
            .collect();
        Ok(robot)
    }

    /// Replaces the home configuration (checked for length and finiteness, moved into the limits).
    pub fn with_home(mut self, home: &[f64]) -> Result<Self, RobotError> {
        self.check_configuration(home)?;
        let mut home = home.to_vec();
        self.clamp_to_limits(&mut home);
        self.home = home;
        Ok(self)
    }

    /// Places the robot's base (root link) in the world (default: identity).
    pub fn with_world_from_base(mut self, world_from_base: DAffine3) -> Self {
        self.world_from_base = world_from_base;
        self
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// All links, indexed as in the joints' `parent` and `child`.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints, in the order given.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the root (base) link.
    pub fn root(&self) -> usize {
        self.root
    }

    /// Number of configuration variables (moving joints).
    pub fn dof(&self) -> usize {
        self.variable_joint.len()
    }

    /// The home configuration (a sensible start for IK).
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// Where the base (root link) sits in the world.
    pub fn world_from_base(&self) -> DAffine3 {
        self.world_from_base
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|link| link.name == name)
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|joint| joint.name == name)
    }

    /// The joint whose child `link` is (`None` for the root or an out-of-range index).
    pub fn parent_joint(&self, link: usize) -> Option<usize> {
        self.link_parent_joint.get(link).copied().flatten()
    }

    /// The configuration index of joint `joint` (`None` for fixed joints).
    pub fn joint_variable(&self, joint: usize) -> Option<usize> {
        self.joint_variable.get(joint).copied().flatten()
    }

    /// The joint that configuration index `variable` drives.
    pub fn variable_joint(&self, variable: usize) -> Option<usize> {
        self.variable_joint.get(variable).copied()
    }

    /// Limits of configuration variable `variable` (`None` if out of range).
    pub fn variable_limits(&self, variable: usize) -> Option<JointLimits> {
        self.variable_joint(variable).map(|j| self.joints[j].limits)
    }

    /// The joints from the root down to `link`, root first (empty for the root).
    pub fn chain_joints(&self, link: usize) -> Vec<usize> {
        let mut chain = Vec::new();
        let mut current = link;
        while let Some(j) = self.parent_joint(current) {
            chain.push(j);
            current = self.joints[j].parent;
        }
        chain.reverse();
        chain
    }

    /// Checks that `q` has one finite value per configuration variable.
    pub fn check_configuration(&self, q: &[f64]) -> Result<(), RobotError> {
        if q.len() != self.dof() {
            return Err(RobotError::ConfigurationLength {
                expected: self.dof(),
                got: q.len(),
            });
        }
        match q.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(RobotError::NonFinite { index }),
            None => Ok(()),
        }
    }

    fn check_link(&self, link: usize) -> Result<(), RobotError> {
        if link < self.links.len() {
            Ok(())
        } else {
            Err(RobotError::NoSuchLink {
                index: link,
                links: self.links.len(),
            })
        }
    }

    /// Whether every value of `q` is within its joint's position limits (± `tolerance`).
    pub fn within_limits(&self, q: &[f64], tolerance: f64) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(&self.variable_joint)
                .all(|(&v, &j)| self.joints[j].limits.contains(v, tolerance))
    }

    /// Moves every value of `q` into its joint's position limits.
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for (v, &j) in q.iter_mut().zip(&self.variable_joint) {
            *v = self.joints[j].limits.clamp(*v);
        }
    }

    /// A configuration drawn uniformly within the limits (continuous joints in `[-π, π)`).
    pub fn random_configuration(&self, rng: &mut SplitMix64) -> Vec<f64> {
        let mut q = vec![0.0; self.dof()];
        self.random_configuration_into(rng, &mut q);
        q
    }

    /// Like [`random_configuration`](Self::random_configuration), into `q` (up to its length).
    pub fn random_configuration_into(&self, rng: &mut SplitMix64, q: &mut [f64]) {
        for (v, &j) in q.iter_mut().zip(&self.variable_joint) {
            let (low, high) = sample_range(&self.joints[j]);
            *v = rng.uniform(low, high);
        }
    }

    /// The world frame of every link, `world_from_link`, indexed like [`links`](Self::links).
    pub fn forward_kinematics(&self, q: &[f64]) -> Result<Vec<DAffine3>, RobotError> {
        let mut frames = vec![DAffine3::IDENTITY; self.links.len()];
        self.forward_kinematics_into(q, &mut frames)?;
        Ok(frames)
    }

    /// Like [`forward_kinematics`](Self::forward_kinematics) into a caller buffer of one frame
    /// per link (no allocation).
    pub fn forward_kinematics_into(
        &self,
        q: &[f64],
        world_from_links: &mut [DAffine3],
    ) -> Result<(), RobotError> {
        self.check_configuration(q)?;
        if world_from_links.len() != self.links.len() {
            return Err(RobotError::NoSuchLink {
                index: world_from_links.len(),
                links: self.links.len(),
            });
        }
        self.fk_steps(&self.steps, q, world_from_links);
        Ok(())
    }

    /// Runs `steps` (a parent-first subset of the model's steps) for a checked `q`.
    #[inline]
    pub(crate) fn fk_steps(&self, steps: &[FkStep], q: &[f64], world_from_links: &mut [DAffine3]) {
        world_from_links[self.root] = self.world_from_base;
        for step in steps {
            world_from_links[step.child] = step.apply(&world_from_links[step.parent], q);
        }
    }

    /// The forward-kinematics steps (parent first) needed for the frames of `links`.
    pub(crate) fn steps_for_links(&self, links: &[usize]) -> Vec<FkStep> {
        let mut needed = vec![false; self.links.len()];
        for &link in links {
            let mut current = link;
            while let Some(j) = self.parent_joint(current) {
                if needed[current] {
                    break;
                }
                needed[current] = true;
                current = self.joints[j].parent;
            }
        }
        self.steps
            .iter()
            .filter(|step| needed[step.child])
            .copied()
            .collect()
    }

    /// The world frame of one link at `q`.
    pub fn world_from_link(&self, q: &[f64], link: usize) -> Result<DAffine3, RobotError> {
        self.check_link(link)?;
        Ok(self.forward_kinematics(q)?[link])
    }

    /// The world pose of one link at `q`, as the shared f32 [`Pose`].
    pub fn link_pose(&self, q: &[f64], link: usize) -> Result<Pose, RobotError> {
        Ok(pose_from_affine(&self.world_from_link(q, link)?))
    }

    /// The geometric Jacobian at `q` of the point `point_in_link` fixed in `link`: one column per
    /// configuration variable, `[vx, vy, vz, wx, wy, wz]` = the world-frame linear velocity of the
    /// point and angular velocity of the link per unit joint speed (zero for joints that do not
    /// move the link). Analytic, not finite differences.
    pub fn jacobian(
        &self,
        q: &[f64],
        link: usize,
        point_in_link: DVec3,
    ) -> Result<Vec<[f64; 6]>, RobotError> {
        self.check_link(link)?;
        let frames = self.forward_kinematics(q)?;
        let mut columns = vec![[0.0; 6]; self.dof()];
        self.jacobian_from_frames(&frames, link, point_in_link, &mut columns)?;
        Ok(columns)
    }

    /// Like [`jacobian`](Self::jacobian), from frames already computed by
    /// [`forward_kinematics_into`](Self::forward_kinematics_into), into one column per variable.
    pub fn jacobian_from_frames(
        &self,
        world_from_links: &[DAffine3],
        link: usize,
        point_in_link: DVec3,
        columns: &mut [[f64; 6]],
    ) -> Result<(), RobotError> {
        self.check_link(link)?;
        if world_from_links.len() != self.links.len() || columns.len() != self.dof() {
            return Err(RobotError::ConfigurationLength {
                expected: self.dof(),
                got: columns.len(),
            });
        }
        columns.fill([0.0; 6]);
        let point = world_from_links[link].transform_point3(point_in_link);
        let mut current = link;
        while let Some(j) = self.parent_joint(current) {
            let joint = &self.joints[j];
            if let Some(v) = self.joint_variable[j] {
                let frame = &world_from_links[joint.child];
                let axis = frame.matrix3 * joint.axis;
                let (linear, angular) = if joint.kind == JointKind::Prismatic {
                    (axis, DVec3::ZERO)
                } else {
                    (axis.cross(point - frame.translation), axis)
                };
                columns[v] = [
                    linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
                ];
            }
            current = joint.parent;
        }
        Ok(())
    }

    /// A ball containing every reachable position of `point_in_link` on `link` (limits ignored):
    /// centred on the first point along the chain that no joint can move (for the iiwa the
    /// shoulder, where the axes of joints 1 and 2 meet), with the sum of the remaining link
    /// lengths, prismatic travel and the point's offset as radius. Precomputed: cheap.
    pub fn reach_sphere(
        &self,
        link: usize,
        point_in_link: DVec3,
    ) -> Result<ReachSphere, RobotError> {
        self.check_link(link)?;
        let sphere = self.link_reach[link];
        Ok(ReachSphere {
            center: self.world_from_base.transform_point3(sphere.center),
            radius: sphere.radius + point_in_link.length(),
        })
    }

    /// The reach sphere of `link`'s origin, from frames at any configuration (base at identity).
    fn compute_reach(&self, frames: &[DAffine3], link: usize) -> ReachSphere {
        let chain = self.chain_joints(link);
        let Some(first) = chain.iter().position(|&j| self.joints[j].kind.is_moving()) else {
            return ReachSphere {
                center: frames[link].translation,
                radius: 0.0,
            };
        };
        // The joint frame origin (before the motion).
        let joint_origin = |j: usize| {
            let joint = &self.joints[j];
            frames[joint.parent].transform_point3(joint.parent_from_joint.translation)
        };
        // Move the centre down the chain while the next joint's origin lies on every axis so far
        // (then no joint before it can move it).
        let mut center_index = first;
        let mut axes: Vec<(DVec3, DVec3)> = Vec::new();
        for (index, &j) in chain.iter().enumerate().skip(first) {
            let joint = &self.joints[j];
            if !joint.kind.is_moving() {
                continue;
            }
            let origin = joint_origin(j);
            let on_all_axes = axes
                .iter()
                .all(|&(point, axis)| (origin - point).cross(axis).length() < GEOMETRY_EPS);
            if index != first && !(joint.kind.is_rotational() && on_all_axes) {
                break;
            }
            center_index = index;
            if !joint.kind.is_rotational() {
                break;
            }
            let axis =
                frames[joint.parent].matrix3 * (joint.parent_from_joint.matrix3 * joint.axis);
            axes.push((origin, axis));
        }
        let center = joint_origin(chain[center_index]);
        let mut radius = 0.0;
        for (index, &j) in chain.iter().enumerate().skip(center_index) {
            let joint = &self.joints[j];
            if index > center_index {
                radius += joint.parent_from_joint.translation.length();
            }
            if joint.kind == JointKind::Prismatic {
                radius += joint.limits.lower.abs().max(joint.limits.upper.abs());
            }
        }
        ReachSphere { center, radius }
    }
}

/// The range random configurations are drawn from.
fn sample_range(joint: &Joint) -> (f64, f64) {
    match joint.kind {
        JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
        _ => (joint.limits.lower, joint.limits.upper),
    }
}

fn check_joint(joint: &mut Joint, link_count: usize) -> Result<(), RobotError> {
    let name = joint.name.clone();
    let invalid = |detail: &str| RobotError::InvalidJoint {
        joint: name.clone(),
        detail: detail.to_string(),
    };
    for index in [joint.parent, joint.child] {
        if index >= link_count {
            return Err(RobotError::LinkIndex {
                joint: joint.name.clone(),
                index,
                links: link_count,
            });
        }
    }
    if joint.parent == joint.child {
        return Err(invalid("parent and child are the same link"));
    }
    let origin = joint.parent_from_joint;
    if !origin.is_finite() {
        return Err(invalid("origin is not finite"));
    }
    let m = origin.matrix3;
    if !(m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, 1e-6) || m.determinant() < 0.0 {
        return Err(invalid("origin rotation is not a rotation matrix"));
    }
    if !joint.kind.is_moving() {
        return Ok(());
    }
    let length = joint.axis.length();
    if !length.is_finite() || length < 1e-9 {
        return Err(invalid("axis must be a non-zero finite vector"));
    }
    joint.axis /= length;
    // Snap axes that are ±z up to rounding, so the fast path applies.
    for exact in [DVec3::Z, DVec3::NEG_Z] {
        if (joint.axis - exact).length() < 1e-12 {
            joint.axis = exact;
        }
    }
    let limits = joint.limits;
    if !limits.velocity.is_finite() || limits.velocity < 0.0 {
        return Err(invalid("velocity limit must be finite and non-negative"));
    }
    if joint.kind == JointKind::Continuous {
        joint.limits.lower = f64::NEG_INFINITY;
        joint.limits.upper = f64::INFINITY;
    } else if !limits.lower.is_finite() || !limits.upper.is_finite() || limits.lower > limits.upper
    {
        return Err(invalid(
            "position limits must be finite with lower <= upper",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{iiwa14, origin_from_xyz_rpy};
    use glam::DQuat;

    /// A planar-ish test chain: revolute about x (general axis), prismatic, continuous about -z, a
    /// fixed tool, and a side branch.
    fn mixed_robot() -> RobotModel {
        let links = ["base", "a", "b", "c", "tool", "side"]
            .into_iter()
            .map(Link::new)
            .collect();
        let joints = vec![
            Joint::revolute(
                "ja",
                0,
                1,
                origin_from_xyz_rpy([0.0, 0.0, 0.3], [0.0, 0.0, 0.2]),
                DVec3::new(1.0, 0.5, 0.0),
                JointLimits::new(-2.0, 2.0, 1.0),
            ),
            Joint::prismatic(
                "jb",
                1,
                2,
                origin_from_xyz_rpy([0.0, 0.2, 0.0], [0.3, 0.0, 0.0]),
                DVec3::Z,
                JointLimits::new(0.0, 0.5, 0.2),
            ),
            Joint::continuous(
                "jc",
                2,
                3,
                origin_from_xyz_rpy([0.1, 0.0, 0.1], [0.0, 0.4, 0.0]),
                DVec3::NEG_Z,
                2.0,
            ),
            Joint::fixed(
                "jtool",
                3,
                4,
                origin_from_xyz_rpy([0.0, 0.0, 0.05], [0.0, 0.0, 0.0]),
            ),
            Joint::revolute(
                "jside",
                1,
                5,
                origin_from_xyz_rpy([0.1, 0.0, 0.0], [0.0, 0.0, 0.0]),
                DVec3::Y,
                JointLimits::new(-1.0, 1.0, 1.0),
            ),
        ];
        match RobotModel::new("mixed", links, joints) {
            Ok(robot) => robot,
            Err(e) => panic!("mixed robot: {e}"),
        }
    }

    fn finite_difference_jacobian(
        robot: &RobotModel,
        q: &[f64],
        link: usize,
        point: DVec3,
    ) -> Vec<[f64; 6]> {
        let h = 1e-6;
        (0..robot.dof())
            .map(|v| {
                let mut plus = q.to_vec();
                let mut minus = q.to_vec();
                plus[v] += h;
                minus[v] -= h;
                let fp = robot.world_from_link(&plus, link).expect("fk");
                let fm = robot.world_from_link(&minus, link).expect("fk");
                let linear = (fp.transform_point3(point) - fm.transform_point3(point)) / (2.0 * h);
                // Angular velocity from dR/dq · Rᵀ (skew part).
                let dr = (fp.matrix3 - fm.matrix3) * (1.0 / (2.0 * h));
                let w = dr * fp.matrix3.transpose();
                let angular = DVec3::new(
                    0.5 * (w.y_axis.z - w.z_axis.y),
                    0.5 * (w.z_axis.x - w.x_axis.z),
                    0.5 * (w.x_axis.y - w.y_axis.x),
                );
                [
                    linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
                ]
            })
            .collect()
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn jacobian_matches_finite_differences() {
        let mut rng = SplitMix64::new(7);
        for robot in [iiwa14::model(), mixed_robot()] {
            for _ in 0..10 {
                let q = robot.random_configuration(&mut rng);
                for link in 0..robot.links().len() {
                    let point = DVec3::new(
                        rng.uniform(-0.2, 0.2),
                        rng.uniform(-0.2, 0.2),
                        rng.uniform(-0.2, 0.2),
                    );
                    let analytic = robot.jacobian(&q, link, point).expect("jacobian");
                    let numeric = finite_difference_jacobian(&robot, &q, link, point);
                    for (a, n) in analytic.iter().zip(&numeric) {
                        for k in 0..6 {
                            assert!(
                                (a[k] - n[k]).abs() < 1e-6,
                                "{} link {link}: {a:?} vs {n:?}",
                                robot.name()
                            );
                        }
                    }
                }
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn forward_kinematics_matches_joint_transforms() {
        let robot = mixed_robot();
        let q = [0.7, 0.3, -2.5, 0.4];
        let frames = robot.forward_kinematics(&q).expect("fk");
        let joints = robot.joints();
        let value = |j: usize| robot.joint_variable(j).map_or(0.0, |v| q[v]);
        let mut expected = [DAffine3::IDENTITY; 6];
        for (j, joint) in joints.iter().enumerate() {
            expected[joint.child] = expected[joint.parent] * joint.parent_from_child(value(j));
        }
        for (frame, want) in frames.iter().zip(&expected) {
            assert!(frame.abs_diff_eq(*want, 1e-12));
        }
        // The prismatic joint moves link b along its z axis by q.
        let b = robot.link_index("b").expect("b");
        let a = robot.link_index("a").expect("a");
        let a_from_b = frames[a].inverse() * frames[b];
        let origin = joints[1].parent_from_joint;
        assert!((a_from_b.translation - origin.transform_point3(DVec3::Z * 0.3)).length() < 1e-12);
        // The base can be placed in the world.
        let placed = mixed_robot().with_world_from_base(DAffine3::from_translation(DVec3::X));
        let moved = placed.forward_kinematics(&q).expect("fk");
        assert!((moved[4].translation - frames[4].translation - DVec3::X).length() < 1e-12);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn model_checks_structure() {
        let links = || vec![Link::new("a"), Link::new("b"), Link::new("c")];
        let fixed =
            |name: &str, parent, child| Joint::fixed(name, parent, child, DAffine3::IDENTITY);
        let two_roots = RobotModel::new("r", links(), vec![fixed("j", 0, 1)]);
        assert!(matches!(two_roots, Err(RobotError::NotATree(_))));
        let two_parents = RobotModel::new("r", links(), vec![fixed("j", 0, 1), fixed("k", 2, 1)]);
        assert!(matches!(two_parents, Err(RobotError::NotATree(_))));
        let cycle = RobotModel::new(
            "r",
            links(),
            vec![fixed("j", 0, 1), fixed("k", 2, 0), fixed("l", 1, 2)],
        );
        assert!(matches!(cycle, Err(RobotError::NotATree(_))));
        let bad_index = RobotModel::new("r", links(), vec![fixed("j", 0, 5)]);
        assert!(matches!(bad_index, Err(RobotError::LinkIndex { .. })));
        let same_name = RobotModel::new("r", links(), vec![fixed("j", 0, 1), fixed("j", 1, 2)]);
        assert!(matches!(same_name, Err(RobotError::DuplicateJoint(_))));
        let zero_axis = Joint::revolute(
            "j",
            0,
            1,
            DAffine3::IDENTITY,
            DVec3::ZERO,
            JointLimits::new(-1.0, 1.0, 1.0),
        );
        let result = RobotModel::new("r", links(), vec![zero_axis, fixed("k", 1, 2)]);
        assert!(matches!(result, Err(RobotError::InvalidJoint { .. })));
        let inverted = Joint::prismatic(
            "j",
            0,
            1,
            DAffine3::IDENTITY,
            DVec3::X,
            JointLimits::new(1.0, -1.0, 1.0),
        );
        let result = RobotModel::new("r", links(), vec![inverted, fixed("k", 1, 2)]);
        assert!(matches!(result, Err(RobotError::InvalidJoint { .. })));
        // Links may come in any order; the root need not be first.
        let ok =
            RobotModel::new("r", links(), vec![fixed("j", 1, 0), fixed("k", 0, 2)]).expect("tree");
        assert_eq!(ok.root(), 1);
        assert_eq!(ok.dof(), 0);
        let robot = iiwa14::model();
        assert!(matches!(
            robot.forward_kinematics(&[0.0; 6]),
            Err(RobotError::ConfigurationLength {
                expected: 7,
                got: 6
            })
        ));
        assert!(matches!(
            robot.jacobian(&[0.0; 7], 99, DVec3::ZERO),
            Err(RobotError::NoSuchLink { .. })
        ));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn reach_sphere_bounds_random_configurations() {
        let mut rng = SplitMix64::new(3);
        for robot in [iiwa14::model(), mixed_robot()] {
            for link in 0..robot.links().len() {
                let point = DVec3::new(0.05, -0.02, 0.1);
                let sphere = robot.reach_sphere(link, point).expect("sphere");
                for _ in 0..50 {
                    let q = robot.random_configuration(&mut rng);
                    let p = robot
                        .world_from_link(&q, link)
                        .expect("fk")
                        .transform_point3(point);
                    assert!(sphere.contains(p, 1e-9), "{} link {link}", robot.name());
                }
            }
        }
        let robot = iiwa14::model();
        let flange = robot.link_index("flange").expect("flange");
        let sphere = robot.reach_sphere(flange, DVec3::ZERO).expect("sphere");
        assert!((sphere.center - DVec3::new(0.0, 0.0, 0.36)).length() < 1e-12);
        assert!((sphere.radius - 0.946).abs() < 1e-12);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn limits_sampling_and_clamping() {
        let robot = mixed_robot();
        let mut rng = SplitMix64::new(11);
        for _ in 0..100 {
            let q = robot.random_configuration(&mut rng);
            assert!(robot.within_limits(&q, 0.0));
            assert!(q[2].abs() <= std::f64::consts::PI);
        }
        let mut q = vec![5.0, -1.0, 100.0, -3.0];
        robot.clamp_to_limits(&mut q);
        assert_eq!(q, vec![2.0, 0.0, 100.0, -1.0]);
        let home = robot
            .clone()
            .with_home(&[3.0, 0.1, 0.2, 0.0])
            .expect("home");
        assert_eq!(home.home(), &[2.0, 0.1, 0.2, 0.0]);
        let pose = robot.link_pose(&[0.0; 4], 4).expect("pose");
        let back = crate::robot::affine_from_pose(&pose);
        let frame = robot.world_from_link(&[0.0; 4], 4).expect("fk");
        assert!(back.abs_diff_eq(frame, 1e-6));
        assert!(DQuat::from_mat3(&frame.matrix3).is_normalized());
    }
}
