//! The kinematic model: a tree of named links joined by URDF-style joints, forward kinematics of
//! every link frame and the analytic geometric Jacobian of any point on any link.
//!
//! A [`RobotModel`] keeps links and joints in the order they were given (a URDF loader can push
//! them in file order) and checks that they form one tree; each moving joint owns one entry of the
//! configuration vector `q` (in joint order). Frames follow URDF: a joint's frame is
//! `parent_from_joint` in its parent link, it moves about/along its `axis` (given in the joint
//! frame), and the child link's frame is the joint frame after the motion. Link geometry
//! (collision shapes, grippers) is meant to live next to the model, indexed by link.

use std::borrow::Cow;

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
    /// The one constructor behind the named ones below.
    fn with_kind(
        name: impl Into<String>,
        kind: JointKind,
        (parent, child): (usize, usize),
        parent_from_joint: DAffine3,
        axis: DVec3,
        limits: JointLimits,
    ) -> Self {
        Self {
            name: name.into(),
            kind,
            parent,
            child,
            parent_from_joint,
            axis,
            limits,
        }
    }

    /// A revolute joint rotating about `axis` within `limits` (rad, rad/s).
    pub fn revolute(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
        axis: DVec3,
        limits: JointLimits,
    ) -> Self {
        Self::with_kind(
            name,
            JointKind::Revolute,
            (parent, child),
            parent_from_joint,
            axis,
            limits,
        )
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
        let limits = JointLimits::new(f64::NEG_INFINITY, f64::INFINITY, velocity);
        Self::with_kind(
            name,
            JointKind::Continuous,
            (parent, child),
            parent_from_joint,
            axis,
            limits,
        )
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
        Self::with_kind(
            name,
            JointKind::Prismatic,
            (parent, child),
            parent_from_joint,
            axis,
            limits,
        )
    }

    /// A fixed joint: the child sits at `parent_from_joint` in the parent.
    pub fn fixed(
        name: impl Into<String>,
        parent: usize,
        child: usize,
        parent_from_joint: DAffine3,
    ) -> Self {
        let limits = JointLimits::new(0.0, 0.0, 0.0);
        Self::with_kind(
            name,
            JointKind::Fixed,
            (parent, child),
            parent_from_joint,
            DVec3::Z,
            limits,
        )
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
    /// A home configuration lies outside a joint's limits.
    #[error("home: joint '{joint}' at {value} is outside its limits [{lower}, {upper}]")]
    HomeOutOfLimits {
        /// The joint's name.
        joint: String,
        /// The value given.
        value: f64,
        /// Its lowest position.
        lower: f64,
        /// Its highest position.
        upper: f64,
    },
    /// A configuration value is NaN or infinite.
    #[error("configuration value {index} (counting from 0) is not a finite number")]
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

/// The rotation of a joint origin, as forward kinematics applies it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum OriginRotation {
    /// Column `j` is exactly `sign · e_axis` for `[(axis, sign); 3][j]` (URDF rpy in multiples
    /// of π/2, which [`rotation_from_rpy`](super::rotation_from_rpy) snaps): composing with it
    /// picks and negates columns, giving the very values of the full product without its
    /// arithmetic.
    Permutation([(usize, f64); 3]),
    General,
}

impl OriginRotation {
    fn of(m: &DMat3) -> Self {
        let mut columns = [(0, 0.0); 3];
        let mut used = [false; 3];
        for (column, out) in m.to_cols_array_2d().iter().zip(&mut columns) {
            let Some(axis) = column.iter().position(|x| x.abs() == 1.0) else {
                return Self::General;
            };
            let unit = (0..3).all(|i| i == axis || column[i] == 0.0);
            if !unit || used[axis] {
                return Self::General;
            }
            used[axis] = true;
            *out = (axis, column[axis]);
        }
        Self::Permutation(columns)
    }
}

/// The translation of a joint origin: often zero or along one axis (then its product with the
/// parent rotation is one column times a number, the same value as the full product).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum OriginOffset {
    Zero,
    Axis(usize, f64),
    General(DVec3),
}

impl OriginOffset {
    fn of(t: DVec3) -> Self {
        let mut nonzero = (0..3).filter(|&i| t[i] != 0.0);
        match (nonzero.next(), nonzero.next()) {
            (None, _) => Self::Zero,
            (Some(axis), None) => Self::Axis(axis, t[axis]),
            _ => Self::General(t),
        }
    }

    /// `world_from_parent.transform_point3(offset)`.
    #[inline(always)]
    fn placed(&self, world_from_parent: &DAffine3) -> DVec3 {
        match *self {
            Self::Zero => world_from_parent.translation,
            Self::Axis(axis, d) => {
                column(&world_from_parent.matrix3, axis) * d + world_from_parent.translation
            }
            Self::General(t) => world_from_parent.transform_point3(t),
        }
    }
}

#[inline(always)]
fn column(m: &DMat3, axis: usize) -> DVec3 {
    match axis {
        0 => m.x_axis,
        1 => m.y_axis,
        _ => m.z_axis,
    }
}

/// `m * origin_rotation` for a permutation origin.
#[inline(always)]
fn permuted(m: &DMat3, columns: &[(usize, f64); 3]) -> [DVec3; 3] {
    columns.map(|(axis, sign)| column(m, axis) * sign)
}

/// One joint in forward-kinematics order: `world_from_child = world_from_parent * origin * motion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FkStep {
    pub(crate) parent: usize,
    pub(crate) child: usize,
    pub(crate) origin: DAffine3,
    pub(crate) motion: Motion,
    pub(crate) rotation: OriginRotation,
    pub(crate) offset: OriginOffset,
}

impl FkStep {
    fn new(parent: usize, child: usize, origin: DAffine3, motion: Motion) -> Self {
        Self {
            parent,
            child,
            origin,
            motion,
            rotation: OriginRotation::of(&origin.matrix3),
            offset: OriginOffset::of(origin.translation),
        }
    }

    /// `world_from_child` for the configuration `q`.
    #[inline]
    pub(crate) fn apply(&self, world_from_parent: &DAffine3, q: &[f64]) -> DAffine3 {
        // The common cases inline (URDF arms: joints about z, origins rotated by multiples of
        // π/2), the rest out of line, where WebAssembly engines compile it only when used.
        let OriginRotation::Permutation(columns) = &self.rotation else {
            return self.apply_general(world_from_parent, q);
        };
        let [x, y, z] = permuted(&world_from_parent.matrix3, columns);
        let matrix3 = match self.motion {
            Motion::Fixed => DMat3::from_cols(x, y, z),
            Motion::RevoluteZ { variable, sign } => {
                // (parent · origin) · Rz: the first two columns turn, the third stays.
                let (s, c) = sin_cos(q[variable]);
                let s = s * sign;
                DMat3::from_cols(x * c + y * s, y * c - x * s, z)
            }
            _ => return self.apply_general(world_from_parent, q),
        };
        DAffine3 {
            matrix3,
            translation: self.offset.placed(world_from_parent),
        }
    }

    /// [`apply`](Self::apply) for any origin and motion.
    #[inline(never)]
    fn apply_general(&self, world_from_parent: &DAffine3, q: &[f64]) -> DAffine3 {
        let origin = &self.origin;
        match self.motion {
            Motion::Fixed => *world_from_parent * *origin,
            Motion::RevoluteZ { variable, sign } => {
                let (s, c) = sin_cos(q[variable]);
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
            Motion::Revolute { variable, axis } => {
                revolute(world_from_parent, origin, axis, q[variable])
            }
            Motion::Prismatic { variable, axis } => {
                prismatic(world_from_parent, origin, axis, q[variable])
            }
        }
    }
}

/// [`FkStep::apply`] for a revolute joint about a general axis (out of line: the common z axis
/// stays small and fast).
#[inline(never)]
fn revolute(world_from_parent: &DAffine3, origin: &DAffine3, axis: DVec3, angle: f64) -> DAffine3 {
    // `DMat3::from_axis_angle`, term for term, with this module's `sin_cos`.
    let (sin, cos) = sin_cos(angle);
    let (xsin, ysin, zsin) = (axis * sin).into();
    let (x, y, z) = axis.into();
    let (x2, y2, z2) = (axis * axis).into();
    let omc = 1.0 - cos;
    let xyomc = x * y * omc;
    let xzomc = x * z * omc;
    let yzomc = y * z * omc;
    let motion = DMat3::from_cols(
        DVec3::new(x2 * omc + cos, xyomc + zsin, xzomc - ysin),
        DVec3::new(xyomc - zsin, y2 * omc + cos, yzomc + xsin),
        DVec3::new(xzomc + ysin, yzomc - xsin, z2 * omc + cos),
    );
    DAffine3 {
        matrix3: world_from_parent.matrix3 * (origin.matrix3 * motion),
        translation: world_from_parent.transform_point3(origin.translation),
    }
}

/// [`FkStep::apply`] for a prismatic joint.
#[inline(never)]
fn prismatic(world_from_parent: &DAffine3, origin: &DAffine3, axis: DVec3, value: f64) -> DAffine3 {
    DAffine3 {
        matrix3: world_from_parent.matrix3 * origin.matrix3,
        translation: world_from_parent
            .transform_point3(origin.translation + origin.matrix3 * (axis * value)),
    }
}

/// `(sin x, cos x)`. Natively the platform's `sin_cos`; in WebAssembly, where `sin` and `cos` are
/// software (compiler-builtins' libm, each reducing the argument itself), one shared argument
/// reduction and both kernels: bit-identical to libm's `sin` and `cos` (the same FreeBSD
/// algorithm, step for step) at about half the cost. Forward kinematics calls it once per joint.
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    #[cfg(target_arch = "wasm32")]
    {
        wasm_sin_cos::sin_cos(x)
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        x.sin_cos()
    }
}

/// A port of libm's `sin`/`cos` (FreeBSD msun: `__rem_pio2` for |x| < 2²⁰·π/2, `__sin`, `__cos`)
/// sharing the argument reduction; larger and non-finite arguments go to libm itself.
#[cfg(any(target_arch = "wasm32", test))]
mod wasm_sin_cos {
    const TO_INT: f64 = 1.5 / f64::EPSILON;
    const INV_PIO2: f64 = f64::from_bits(0x3fe45f306dc9c883);
    const PIO2_1: f64 = f64::from_bits(0x3ff921fb54400000);
    const PIO2_1T: f64 = f64::from_bits(0x3dd0b4611a626331);
    const PIO2_2: f64 = f64::from_bits(0x3dd0b4611a600000);
    const PIO2_2T: f64 = f64::from_bits(0x3ba3198a2e037073);
    const PIO2_3: f64 = f64::from_bits(0x3ba3198a2e000000);
    const PIO2_3T: f64 = f64::from_bits(0x397b839a252049c1);

    const S1: f64 = f64::from_bits(0xbfc5555555555549);
    const S2: f64 = f64::from_bits(0x3f8111111110f8a6);
    const S3: f64 = f64::from_bits(0xbf2a01a019c161d5);
    const S4: f64 = f64::from_bits(0x3ec71de357b1fe7d);
    const S5: f64 = f64::from_bits(0xbe5ae5e68a2b9ceb);
    const S6: f64 = f64::from_bits(0x3de5d93a5acfd57c);

    const C1: f64 = f64::from_bits(0x3fa555555555554c);
    const C2: f64 = f64::from_bits(0xbf56c16c16c15177);
    const C3: f64 = f64::from_bits(0x3efa01a019cb1590);
    const C4: f64 = f64::from_bits(0xbe927e4f809c52ad);
    const C5: f64 = f64::from_bits(0x3e21ee9ebdb4b1c4);
    const C6: f64 = f64::from_bits(0xbda8fae9be8838d4);

    #[inline(always)]
    fn k_sin(x: f64, y: f64, iy: bool) -> f64 {
        let z = x * x;
        let w = z * z;
        let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
        let v = z * x;
        if iy {
            x - ((z * (0.5 * y - v * r) - y) - v * S1)
        } else {
            x + v * (S1 + z * r)
        }
    }

    #[inline(always)]
    fn k_cos(x: f64, y: f64) -> f64 {
        let z = x * x;
        let w = z * z;
        let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        w + (((1.0 - w) - hz) + (z * r - x * y))
    }

    /// `x` minus the nearest multiple `n` of π/2, as `(n, y0, y1)` with `y0 + y1` the remainder.
    fn medium(x: f64, ix: u32) -> (i32, f64, f64) {
        let f_n = (x * INV_PIO2 + TO_INT) - TO_INT;
        let n = f_n as i32;
        let mut r = x - f_n * PIO2_1;
        let mut w = f_n * PIO2_1T;
        let mut y0 = r - w;
        let ex = (ix >> 20) as i32;
        let ey = (y0.to_bits() >> 52) as i32 & 0x7ff;
        if ex - ey > 16 {
            let t = r;
            w = f_n * PIO2_2;
            r = t - w;
            w = f_n * PIO2_2T - ((t - r) - w);
            y0 = r - w;
            let ey = (y0.to_bits() >> 52) as i32 & 0x7ff;
            if ex - ey > 49 {
                let t = r;
                w = f_n * PIO2_3;
                r = t - w;
                w = f_n * PIO2_3T - ((t - r) - w);
                y0 = r - w;
            }
        }
        (n, y0, (r - y0) - w)
    }

    /// `__rem_pio2` for |x| < 2²⁰·π/2 (high word `ix` < 0x413921fb), branch for branch: the
    /// multiples k = ±1…±4 of π/2 that it subtracts in one round, else `medium`.
    fn rem_pio2(x: f64, ix: u32) -> (i32, f64, f64) {
        let k = if ix <= 0x400f_6a7a {
            if (ix & 0xfffff) == 0x921fb {
                0
            } else if ix <= 0x4002_d97c {
                1
            } else {
                2
            }
        } else if ix <= 0x401c_463b {
            if ix <= 0x4015_fdbc {
                if ix == 0x4012_d97c { 0 } else { 3 }
            } else if ix == 0x4019_21fb {
                0
            } else {
                4
            }
        } else {
            0
        };
        if k == 0 {
            return medium(x, ix);
        }
        let k = if x.is_sign_negative() { -k } else { k };
        let kf = f64::from(k);
        let z = x - kf * PIO2_1;
        let y0 = z - kf * PIO2_1T;
        (k, y0, (z - y0) - kf * PIO2_1T)
    }

    pub(super) fn sin_cos(x: f64) -> (f64, f64) {
        let ix = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
        if ix <= 0x3fe9_21fb {
            // |x| ≲ π/4: no reduction (tiny arguments as libm: sin x = x, cos x = 1).
            let s = if ix < 0x3e50_0000 {
                x
            } else {
                k_sin(x, 0.0, false)
            };
            let c = if ix < 0x3e46_a09e { 1.0 } else { k_cos(x, 0.0) };
            return (s, c);
        }
        if ix >= 0x4139_21fb {
            return (x.sin(), x.cos());
        }
        let (n, y0, y1) = rem_pio2(x, ix);
        let s = k_sin(y0, y1, true);
        let c = k_cos(y0, y1);
        match n & 3 {
            0 => (s, c),
            1 => (c, -s),
            2 => (-s, -c),
            _ => (-c, s),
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
                FkStep::new(joint.parent, joint.child, joint.parent_from_joint, motion)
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

    /// Replaces the home configuration, checked for length, finiteness and limits (values
    /// within 1e-9 of a limit are moved onto it): a home out of the limits is refused, not
    /// moved, since the plans would start and end elsewhere than asked.
    pub fn with_home(mut self, home: &[f64]) -> Result<Self, RobotError> {
        self.check_configuration(home)?;
        for (&value, &j) in home.iter().zip(&self.variable_joint) {
            let joint = &self.joints[j];
            if !joint.limits.contains(value, 1e-9) {
                return Err(RobotError::HomeOutOfLimits {
                    joint: joint.name.clone(),
                    value,
                    lower: joint.limits.lower,
                    upper: joint.limits.upper,
                });
            }
        }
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

    /// The forward-kinematics steps (parent first) needed for the frames of `links`: borrowed
    /// when they are a prefix of the model's steps (a serial chain up to the deepest link), as
    /// for most IK problems, so that preparing a solve does not allocate.
    pub(crate) fn steps_for_links(&self, links: impl Iterator<Item = usize>) -> Cow<'_, [FkStep]> {
        if self.links.len() > u64::BITS as usize {
            return Cow::Owned(self.steps_for_many_links(links));
        }
        let mut needed = 0u64;
        for link in links {
            let mut current = link;
            while let Some(j) = self.parent_joint(current) {
                if needed & (1 << current) != 0 {
                    break;
                }
                needed |= 1 << current;
                current = self.joints[j].parent;
            }
        }
        let is_needed = |step: &FkStep| needed & (1 << step.child) != 0;
        let prefix = self.steps.iter().rposition(is_needed).map_or(0, |i| i + 1);
        if prefix == needed.count_ones() as usize {
            Cow::Borrowed(&self.steps[..prefix])
        } else {
            Cow::Owned(
                self.steps
                    .iter()
                    .filter(|s| is_needed(s))
                    .copied()
                    .collect(),
            )
        }
    }

    /// [`steps_for_links`](Self::steps_for_links) for models with more links than a mask holds.
    #[inline(never)]
    fn steps_for_many_links(&self, links: impl Iterator<Item = usize>) -> Vec<FkStep> {
        let mut needed = vec![false; self.links.len()];
        for link in links {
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
        if self.links.len() > u64::BITS as usize {
            return Ok(self.forward_kinematics(q)?[link]);
        }
        self.check_configuration(q)?;
        // Only the steps from the root down to the link, each on the previous one's frame (the
        // same products as `forward_kinematics`, without a frame per link).
        let mut chain = 0u64;
        let mut current = link;
        while let Some(j) = self.parent_joint(current) {
            chain |= 1 << current;
            current = self.joints[j].parent;
        }
        let mut frame = self.world_from_base;
        for step in &self.steps {
            if chain & (1 << step.child) != 0 {
                frame = step.apply(&frame, q);
            }
        }
        Ok(frame)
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
            .with_home(&[2.0 + 1e-12, 0.1, 0.2, 0.0])
            .expect("home");
        assert_eq!(home.home(), &[2.0, 0.1, 0.2, 0.0]);
        let e = robot
            .clone()
            .with_home(&[3.0, 0.1, 0.2, 0.0])
            .expect_err("beyond the limit");
        assert!(
            matches!(&e, RobotError::HomeOutOfLimits { value, upper, .. } if *value == 3.0 && *upper == 2.0),
            "{e}"
        );
        let pose = robot.link_pose(&[0.0; 4], 4).expect("pose");
        let back = crate::robot::affine_from_pose(&pose);
        let frame = robot.world_from_link(&[0.0; 4], 4).expect("fk");
        assert!(back.abs_diff_eq(frame, 1e-6));
        assert!(DQuat::from_mat3(&frame.matrix3).is_normalized());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn fused_sin_cos_matches_libm() {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
        let mut rng = SplitMix64::new(3);
        let mut inputs: Vec<f64> = (0..20_000).map(|_| rng.uniform(-12.0, 12.0)).collect();
        for k in -16..=16 {
            let x = f64::from(k) * FRAC_PI_4;
            for ulps in -3i64..=3 {
                inputs.push(f64::from_bits((x.to_bits() as i64 + ulps) as u64));
            }
        }
        inputs.extend([
            0.0,
            -0.0,
            1e-300,
            -1e-20,
            1e-9,
            3e-8,
            FRAC_PI_2,
            PI,
            1e6,
            -3e7,
            1e300,
            f64::INFINITY,
            f64::NAN,
        ]);
        for x in inputs {
            let (s, c) = wasm_sin_cos::sin_cos(x);
            let (want_s, want_c) = (x.sin(), x.cos());
            if cfg!(target_arch = "wasm32") {
                // The same algorithm as libm's sin and cos: the same bits.
                assert_eq!(s.to_bits(), want_s.to_bits(), "sin {x:e}");
                assert_eq!(c.to_bits(), want_c.to_bits(), "cos {x:e}");
            } else if x.is_finite() {
                // Against the platform's libm: within rounding.
                assert!((s - want_s).abs() <= 4e-16, "sin {x:e}: {s} vs {want_s}");
                assert!((c - want_c).abs() <= 4e-16, "cos {x:e}: {c} vs {want_c}");
            } else {
                assert!(s.is_nan() && c.is_nan());
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn single_link_frames_match_full_forward_kinematics() {
        let placed = mixed_robot().with_world_from_base(DAffine3::from_rotation_translation(
            DQuat::from_rotation_z(0.4),
            DVec3::new(0.1, -0.2, 0.3),
        ));
        let mut rng = SplitMix64::new(8);
        for robot in [iiwa14::model(), mixed_robot(), placed] {
            for _ in 0..20 {
                let q = robot.random_configuration(&mut rng);
                let frames = robot.forward_kinematics(&q).expect("fk");
                for (link, frame) in frames.iter().enumerate() {
                    let single = robot.world_from_link(&q, link).expect("fk");
                    assert_eq!(single, *frame, "link {link}");
                }
                // The iiwa's origins are axis permutations (the fast path): the same frames as
                // composing the joints' own transforms.
                let mut expected = vec![robot.world_from_base(); robot.links().len()];
                for (j, joint) in robot.joints().iter().enumerate() {
                    let value = robot.joint_variable(j).map_or(0.0, |v| q[v]);
                    expected[joint.child] = expected[joint.parent] * joint.parent_from_child(value);
                }
                for (frame, want) in frames.iter().zip(&expected) {
                    assert!(frame.abs_diff_eq(*want, 1e-12));
                }
            }
            assert!(robot.world_from_link(&[0.0], 1).is_err());
            assert!(robot.world_from_link(robot.home(), 99).is_err());
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn permuted_origins_give_the_general_products_exactly() {
        let robot = iiwa14::model();
        assert!(
            robot
                .steps
                .iter()
                .all(|s| matches!(s.rotation, OriginRotation::Permutation(_)))
        );
        let mut rng = SplitMix64::new(21);
        for _ in 0..200 {
            let q = robot.random_configuration(&mut rng);
            let parent = DAffine3::from_rotation_translation(
                DQuat::from_euler(
                    glam::EulerRot::ZYX,
                    rng.uniform(-3.0, 3.0),
                    rng.uniform(-1.5, 1.5),
                    rng.uniform(-3.0, 3.0),
                ),
                DVec3::new(
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                    rng.uniform(-1.0, 1.0),
                ),
            );
            for step in &robot.steps {
                assert_eq!(step.apply(&parent, &q), step.apply_general(&parent, &q));
            }
        }
        let general = [
            origin_from_xyz_rpy([0.1, 0.2, 0.3], [0.3, 0.0, 0.0]).matrix3,
            DMat3::from_cols(DVec3::X, DVec3::X, DVec3::Z),
            DMat3::from_diagonal(DVec3::new(1.0, 1.0, 0.5)),
        ];
        for m in general {
            assert_eq!(OriginRotation::of(&m), OriginRotation::General);
        }
        assert_eq!(OriginOffset::of(DVec3::ZERO), OriginOffset::Zero);
        assert_eq!(
            OriginOffset::of(DVec3::new(0.0, -0.2, 0.0)),
            OriginOffset::Axis(1, -0.2)
        );
        let t = DVec3::new(0.1, 0.0, 0.2);
        assert_eq!(OriginOffset::of(t), OriginOffset::General(t));
    }
}
