//! Inverse kinematics: joint configurations that put points, axes and frames of links on targets,
//! within the joint limits.
//!
//! [`solve`] minimises the weighted squared residuals of any number of [`Constraint`]s (point to
//! point, two points = an axis, three points = a frame, full pose, orientation only, axis
//! direction only) by damped Gauss–Newton (Levenberg–Marquardt) on the analytic Jacobian, with
//! Nielsen's adaptive damping, a backtracking line search, step clamping, projection onto the
//! limits with an active set (joints pressed against a limit are frozen for the step), and seeded
//! random restarts when a descent stalls. [`IkMode::Nearby`] stays close to the start (restarts
//! perturb it, and the solution is moved along the constraints' null space towards it). The
//! budget is counted in iterations and restarts (the core has no clock); everything runs in f64
//! on stack buffers, and the iteration loop does not allocate.

use std::borrow::Cow;

use glam::{DAffine3, DMat3, DQuat, DVec3};
use serde::Serialize;
use thiserror::Error;

use crate::math::Pose;
use crate::robot::chain::FkStep;
use crate::robot::{JointKind, ReachSphere, RobotError, RobotModel, SplitMix64, affine_from_pose};

/// The largest number of configuration variables the solver handles (its stack buffers' size).
pub const MAX_DOF: usize = 16;

/// Residual rows of one constraint (three points: 9).
const MAX_ROWS: usize = 9;
/// Largest change of any joint in one step (rad or m); longer steps are scaled down. Nearby
/// mode takes shorter steps, so that the descent follows a path close to the start.
const MAX_STEP: f64 = 1.5;
const MAX_STEP_NEARBY: f64 = 0.6;
/// Initial damping relative to the largest diagonal entry of JᵀJ.
const DAMPING_INIT: f64 = 1e-1;
/// Smallest and largest damping; above the largest, the descent is stuck and restarts.
const DAMPING_MIN: f64 = 1e-12;
const DAMPING_MAX: f64 = 1e8;
/// A descent that has not halved its cost within this many iterations restarts.
const STALL_ITERATIONS: usize = 8;
/// A joint within this of a limit counts as on it.
const LIMIT_EPS: f64 = 1e-10;
/// Nearby mode: restart perturbation radius per restart (rad or m).
const NEARBY_RADIUS_STEP: f64 = 0.2;
/// Nearby mode: null-space moves towards the start, and correction iterations after each.
const POLISH_STEPS: usize = 12;
const POLISH_CORRECTION_ITERATIONS: usize = 10;

/// What a [`Constraint`] asks of its link. Points are in the link frame (m), targets in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConstraintKind {
    /// A point of the link reaches a world point (3 of 6 degrees of freedom).
    Point {
        /// The point in the link frame.
        point_in_link: DVec3,
        /// Where it should be.
        target_in_world: DVec3,
    },
    /// Two points of the link reach two world points: the line through them is placed and the
    /// rotation about it is left free (5 DOF; e.g. two fingertips on a round object). The two
    /// distances must agree.
    TwoPoints {
        /// The points in the link frame.
        points_in_link: [DVec3; 2],
        /// Where they should be.
        targets_in_world: [DVec3; 2],
    },
    /// Three non-collinear points of the link reach three world points: the whole frame is fixed
    /// (6 DOF). The pairwise distances must agree.
    ThreePoints {
        /// The points in the link frame.
        points_in_link: [DVec3; 3],
        /// Where they should be.
        targets_in_world: [DVec3; 3],
    },
    /// A frame fixed to the link reaches a world pose (6 DOF).
    Pose {
        /// The constrained frame in the link frame (identity: the link frame itself).
        link_from_frame: DAffine3,
        /// Where it should be.
        world_from_target: DAffine3,
    },
    /// A frame fixed to the link takes a world orientation; its position is free (3 DOF).
    Orientation {
        /// The constrained frame's rotation in the link frame.
        link_from_frame: DQuat,
        /// The wanted world orientation.
        world_from_target: DQuat,
    },
    /// A direction fixed in the link points along a world direction (2 DOF; e.g. link7's z
    /// straight down).
    AxisDirection {
        /// The direction in the link frame (any non-zero length).
        axis_in_link: DVec3,
        /// The wanted world direction (any non-zero length).
        direction_in_world: DVec3,
    },
}

/// One weighted constraint on one link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraint {
    /// Index of the constrained link (see [`RobotModel::link_index`]).
    pub link: usize,
    /// What is asked.
    pub kind: ConstraintKind,
    /// Relative weight (> 0) of its squared residuals; tolerances apply regardless.
    pub weight: f64,
}

impl Constraint {
    fn new(link: usize, kind: ConstraintKind) -> Self {
        Self {
            link,
            kind,
            weight: 1.0,
        }
    }

    /// Point `point_in_link` of `link` at `target_in_world`.
    pub fn point(link: usize, point_in_link: DVec3, target_in_world: DVec3) -> Self {
        Self::new(
            link,
            ConstraintKind::Point {
                point_in_link,
                target_in_world,
            },
        )
    }

    /// Two points of `link` at two world points (rotation about their line free).
    pub fn two_points(
        link: usize,
        points_in_link: [DVec3; 2],
        targets_in_world: [DVec3; 2],
    ) -> Self {
        Self::new(
            link,
            ConstraintKind::TwoPoints {
                points_in_link,
                targets_in_world,
            },
        )
    }

    /// Three points of `link` at three world points (a full frame).
    pub fn three_points(
        link: usize,
        points_in_link: [DVec3; 3],
        targets_in_world: [DVec3; 3],
    ) -> Self {
        Self::new(
            link,
            ConstraintKind::ThreePoints {
                points_in_link,
                targets_in_world,
            },
        )
    }

    /// The frame of `link` at `world_from_target` (a rigid transform).
    pub fn pose(link: usize, world_from_target: DAffine3) -> Self {
        Self::frame_pose(link, DAffine3::IDENTITY, world_from_target)
    }

    /// The frame of `link` at the shared f32 [`Pose`] `world_from_target`.
    pub fn from_pose(link: usize, world_from_target: &Pose) -> Self {
        Self::pose(link, affine_from_pose(world_from_target))
    }

    /// The frame `link_from_frame` fixed to `link` (e.g. a tool centre point) at `world_from_target`.
    pub fn frame_pose(link: usize, link_from_frame: DAffine3, world_from_target: DAffine3) -> Self {
        Self::new(
            link,
            ConstraintKind::Pose {
                link_from_frame,
                world_from_target,
            },
        )
    }

    /// The orientation of `link`'s frame (position free).
    pub fn orientation(link: usize, world_from_target: DQuat) -> Self {
        Self::new(
            link,
            ConstraintKind::Orientation {
                link_from_frame: DQuat::IDENTITY,
                world_from_target,
            },
        )
    }

    /// Direction `axis_in_link` of `link` along `direction_in_world`.
    pub fn axis_direction(link: usize, axis_in_link: DVec3, direction_in_world: DVec3) -> Self {
        Self::new(
            link,
            ConstraintKind::AxisDirection {
                axis_in_link,
                direction_in_world,
            },
        )
    }

    /// The same constraint with another weight.
    pub fn with_weight(mut self, weight: f64) -> Self {
        self.weight = weight;
        self
    }
}

/// How restarts and the final solution relate to the start configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IkMode {
    /// Any solution: the first descent starts at the start, restarts anywhere within the limits.
    #[default]
    Global,
    /// A solution close to the start: restarts are growing perturbations of it, and the solution
    /// found is moved towards the start along the constraints' null space.
    Nearby,
}

/// Tolerances, budget and mode of a solve.
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Success needs every position error (points, frame origins) at most this (m).
    pub position_tolerance_m: f64,
    /// Success needs every rotation error (orientations, axis directions) at most this (rad).
    pub rotation_tolerance_rad: f64,
    /// Iterations per descent (one linearisation and linear solve each).
    pub max_iterations: usize,
    /// Descents after the first, from random configurations.
    pub max_restarts: usize,
    /// Seed of the restarts' random generator: same seed and inputs, same result.
    pub seed: u64,
    /// Global or nearby.
    pub mode: IkMode,
    /// Length (m) that weighs one radian of rotation error against one metre of position error.
    pub rotation_scale_m: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tolerance_m: 1e-5,
            rotation_tolerance_rad: 1e-4,
            max_iterations: 60,
            max_restarts: 100,
            seed: 0,
            mode: IkMode::Global,
            rotation_scale_m: 0.3,
        }
    }
}

/// A configuration found by [`solve`] and how well it meets the constraints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IkSolution {
    /// The configuration (within the joint limits).
    pub q: Vec<f64>,
    /// Largest position error over all constraints (m).
    pub position_error_m: f64,
    /// Largest rotation error over all constraints (rad).
    pub rotation_error_rad: f64,
    /// Iterations used, over all descents.
    pub iterations: usize,
    /// Restarts used (0: the first descent succeeded; for a failure, all of them).
    pub restarts: usize,
}

/// Why a target cannot be reached, found before iterating.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum UnreachableReason {
    /// A target point lies outside the sphere the link point can reach.
    #[error(
        "a target is {distance_m:.4} m from the arm's fixed centre, beyond its reach of {reach_m:.4} m"
    )]
    OutOfReach {
        /// Distance of the target from the reach sphere's centre (m).
        distance_m: f64,
        /// Radius of the reach sphere (m).
        reach_m: f64,
    },
    /// Points fixed in one link cannot reach targets at other distances from each other.
    #[error(
        "points {link_distance_m:.4} m apart on the link cannot reach targets {target_distance_m:.4} m apart"
    )]
    InconsistentPoints {
        /// Distance between the link points (m).
        link_distance_m: f64,
        /// Distance between their targets (m).
        target_distance_m: f64,
    },
}

/// Why [`solve`] found no configuration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum IkError {
    /// The problem is malformed (bad link index, start length, non-finite data, too many joints…).
    #[error("invalid IK problem: {0}")]
    InvalidProblem(String),
    /// A constraint cannot be met by any configuration (detected before iterating).
    #[error("constraint {constraint} is unreachable: {reason}")]
    Unreachable {
        /// Index of the constraint.
        constraint: usize,
        /// Why.
        reason: UnreachableReason,
    },
    /// The best descent ended with joints pressed against their limits.
    #[error(
        "joint limits block the solution (configuration variables {variables:?} at a limit); best position error {:.3e} m, rotation error {:.3e} rad after {} iterations and {} restarts",
        .best.position_error_m, .best.rotation_error_rad, .best.iterations, .best.restarts
    )]
    JointLimits {
        /// The best configuration found.
        best: Box<IkSolution>,
        /// Configuration indices pressed against a limit there.
        variables: Vec<usize>,
    },
    /// The budget ran out without meeting the tolerances.
    #[error(
        "IK did not converge: best position error {:.3e} m, rotation error {:.3e} rad after {} iterations and {} restarts",
        .best.position_error_m, .best.rotation_error_rad, .best.iterations, .best.restarts
    )]
    NotConverged {
        /// The best configuration found.
        best: Box<IkSolution>,
    },
}

impl IkError {
    /// The best configuration found, for failures after iterating.
    pub fn best(&self) -> Option<&IkSolution> {
        match self {
            IkError::JointLimits { best, .. } | IkError::NotConverged { best } => Some(best),
            IkError::InvalidProblem(_) | IkError::Unreachable { .. } => None,
        }
    }

    /// A short machine-readable name: `invalid`, `unreachable`, `joint_limits`, `not_converged`.
    pub fn kind_name(&self) -> &'static str {
        match self {
            IkError::InvalidProblem(_) => "invalid",
            IkError::Unreachable { .. } => "unreachable",
            IkError::JointLimits { .. } => "joint_limits",
            IkError::NotConverged { .. } => "not_converged",
        }
    }
}

/// Solves `constraints` on `robot` starting from `start` (one value per configuration variable;
/// moved into the limits first). Joints that move none of the constrained links keep their start
/// values. Deterministic: the same inputs and `options.seed` give a bit-identical result.
pub fn solve(
    robot: &RobotModel,
    constraints: &[Constraint],
    start: &[f64],
    options: &IkOptions,
) -> Result<IkSolution, IkError> {
    Solver::new(robot, constraints, start, options)?.run()
}

/// Position error (m) and rotation error (rad, the angle of the relative rotation) of a frame
/// `world_from_frame` against `world_from_target` (both rigid).
pub fn pose_error(world_from_frame: &DAffine3, world_from_target: &DAffine3) -> (f64, f64) {
    let position = (world_from_frame.translation - world_from_target.translation).length();
    let relative = world_from_frame.matrix3 * world_from_target.matrix3.transpose();
    (position, rotation_log(&relative).length())
}

// ---------------------------------------------------------------------------------------------

type Vector = [f64; MAX_DOF];
type Matrix = [[f64; MAX_DOF]; MAX_DOF];

#[derive(Debug, Clone, Copy)]
enum Prepared {
    /// 1–3 link points on world targets.
    Points {
        count: usize,
        local: [DVec3; 3],
        target: [DVec3; 3],
    },
    Pose {
        local: DVec3,
        /// `link_from_frame` rotation, `None` when it is the identity.
        link_rotation: Option<DMat3>,
        target: DVec3,
        /// Transpose of the target rotation.
        target_rotation_t: DMat3,
    },
    Orientation {
        link_rotation: Option<DMat3>,
        target_rotation_t: DMat3,
    },
    Axis {
        local: DVec3,
        target: DVec3,
    },
}

#[derive(Debug, Clone, Copy)]
struct PreparedConstraint {
    link: usize,
    /// Configuration variables that move the link, as a list.
    vars: [usize; MAX_DOF],
    var_count: usize,
    /// √weight for position rows, √weight · rotation scale for rotation rows.
    position_scale: f64,
    rotation_scale: f64,
    kind: Prepared,
}

/// The residual of one constraint and what its Jacobian rows need.
#[derive(Debug, Clone, Copy)]
struct Residual {
    rows: usize,
    r: [f64; MAX_ROWS],
    position_error: f64,
    rotation_error: f64,
    /// World points (Points: each; Pose: the frame origin) or, for Axis, the world axis in [0].
    points: [DVec3; 3],
    /// Rotation-vector error (Pose, Orientation) and cot(|rotation|/2).
    rotation: DVec3,
    half_cot: f64,
}

const EMPTY_RESIDUAL: Residual = Residual {
    rows: 0,
    r: [0.0; MAX_ROWS],
    position_error: 0.0,
    rotation_error: 0.0,
    points: [DVec3::ZERO; 3],
    rotation: DVec3::ZERO,
    half_cot: 0.0,
};

#[derive(Debug, Clone, Copy)]
struct Eval {
    cost: f64,
    position_error: f64,
    rotation_error: f64,
    converged: bool,
}

#[derive(Debug, Clone, Copy)]
struct Outcome {
    eval: Eval,
    converged: bool,
    blocked: u32,
}

struct Solver<'a> {
    robot: &'a RobotModel,
    options: &'a IkOptions,
    steps: Cow<'a, [FkStep]>,
    constraints: Vec<PreparedConstraint>,
    n: usize,
    /// Variables that move some constrained link.
    active: u32,
    lower: Vector,
    upper: Vector,
    var_child: [usize; MAX_DOF],
    var_axis: [DVec3; MAX_DOF],
    prismatic: u32,
    start: Vector,
    link_count: usize,
    /// Link frames (`world_from_link`) at two configurations, the current one and a trial one:
    /// two halves of `link_count` frames; `current` (0 or 1) says which half is current.
    frames: Vec<DAffine3>,
    /// Constraint residuals at the same two configurations (two halves, as `frames`).
    residuals: Vec<Residual>,
    current: usize,
    h: Matrix,
    g: Vector,
    /// Scratch for the factorisation.
    scratch: Matrix,
}

#[cold]
#[inline(never)]
fn invalid(detail: impl Into<String>) -> IkError {
    IkError::InvalidProblem(detail.into())
}

// Error messages are built out of line, so that the checks stay small (WebAssembly engines
// compile what a function contains, cold branches included).

/// "constraint {index}: {what} {problem}".
#[cold]
#[inline(never)]
fn constraint_error(index: usize, what: &str, problem: &str) -> IkError {
    invalid(format!("constraint {index}: {what} {problem}"))
}

#[cold]
#[inline(never)]
fn link_out_of_range(index: usize, link: usize, link_count: usize) -> IkError {
    invalid(format!(
        "constraint {index}: link index {link} out of range ({link_count} links)"
    ))
}

#[cold]
#[inline(never)]
fn too_many_joints(n: usize) -> IkError {
    invalid(format!(
        "the robot has {n} joints; the solver handles up to {MAX_DOF}"
    ))
}

#[cold]
#[inline(never)]
fn bad_start(error: RobotError) -> IkError {
    invalid(format!("start configuration: {error}"))
}

#[cold]
#[inline(never)]
fn robot_error(error: RobotError) -> IkError {
    invalid(error.to_string())
}

fn finite_vec(v: DVec3, what: &str, index: usize) -> Result<DVec3, IkError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(constraint_error(index, what, "is not finite"))
    }
}

fn unit_vec(v: DVec3, what: &str, index: usize) -> Result<DVec3, IkError> {
    let length = finite_vec(v, what, index)?.length();
    if length < 1e-12 {
        return Err(constraint_error(index, what, "has zero length"));
    }
    Ok(v / length)
}

fn unit_quat(q: DQuat, what: &str, index: usize) -> Result<DMat3, IkError> {
    let length = q.length();
    if !length.is_finite() || length < 1e-12 {
        return Err(constraint_error(
            index,
            what,
            "is not a non-zero finite quaternion",
        ));
    }
    Ok(DMat3::from_quat(q / length))
}

fn rigid(t: &DAffine3, what: &str, index: usize) -> Result<(), IkError> {
    let m = t.matrix3;
    if !t.is_finite()
        || !(m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, 1e-6)
        || m.determinant() < 0.0
    {
        return Err(constraint_error(
            index,
            what,
            "is not a finite rigid transform",
        ));
    }
    Ok(())
}

fn non_identity(m: DMat3) -> Option<DMat3> {
    (m != DMat3::IDENTITY).then_some(m)
}

/// Checks that rigid point sets can match (pairwise distances agree).
fn check_distances(
    local: &[DVec3],
    target: &[DVec3],
    tolerance: f64,
    index: usize,
) -> Result<(), IkError> {
    for i in 0..local.len() {
        for j in i + 1..local.len() {
            let link_distance_m = local[i].distance(local[j]);
            let target_distance_m = target[i].distance(target[j]);
            if (link_distance_m - target_distance_m).abs() > 2.0 * tolerance {
                return Err(IkError::Unreachable {
                    constraint: index,
                    reason: UnreachableReason::InconsistentPoints {
                        link_distance_m,
                        target_distance_m,
                    },
                });
            }
        }
    }
    Ok(())
}

/// `a.max(b)` (the other one if either is NaN) by comparison: in WebAssembly `f64::max` is a
/// call into compiler-builtins.
#[inline(always)]
fn max(a: f64, b: f64) -> f64 {
    if b > a || a.is_nan() { b } else { a }
}

fn bits(mut mask: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        if mask == 0 {
            return None;
        }
        let v = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        Some(v)
    })
}

/// The rotation vector `e` with `exp([e]×) = m` (|e| ≤ π).
fn rotation_log(m: &DMat3) -> DVec3 {
    rotation_log_and_half_cot(m).0
}

/// [`rotation_log`] and cot(|e|/2), which [`left_jacobian_inverse`] needs (from the quaternion's
/// parts, so without further trigonometry; 0 when |e| is tiny, where it is not used).
fn rotation_log_and_half_cot(m: &DMat3) -> (DVec3, f64) {
    let q = DQuat::from_mat3(m);
    let (v, w) = if q.w < 0.0 {
        (-DVec3::new(q.x, q.y, q.z), -q.w)
    } else {
        (DVec3::new(q.x, q.y, q.z), q.w)
    };
    let s = v.length();
    if s < 1e-12 {
        return (2.0 * v, 0.0);
    }
    (v * (2.0 * s.atan2(w) / s), w / s)
}

/// Inverse of the left Jacobian of SO(3) at `e`: d log(exp([ω]×) exp([e]×)) / dω at ω = 0;
/// `half_cot` is cot(|e|/2) (see [`rotation_log_and_half_cot`]).
fn left_jacobian_inverse(e: DVec3, half_cot: f64) -> DMat3 {
    let theta2 = e.length_squared();
    let k = DMat3::from_cols(
        DVec3::new(0.0, e.z, -e.y),
        DVec3::new(-e.z, 0.0, e.x),
        DVec3::new(e.y, -e.x, 0.0),
    );
    let c = if theta2 < 1e-8 {
        1.0 / 12.0 + theta2 / 720.0
    } else {
        // 1/θ² − cos(θ/2) / (2θ sin(θ/2)).
        1.0 / theta2 - half_cot / (2.0 * theta2.sqrt())
    };
    DMat3::IDENTITY - k * 0.5 + (k * k) * c
}

/// Checks constraint `index` and turns it into the solver's form (targets, scales, the
/// variables that move its link, root first).
#[inline(never)]
fn prepare(
    robot: &RobotModel,
    c: &Constraint,
    index: usize,
    options: &IkOptions,
) -> Result<PreparedConstraint, IkError> {
    let link_count = robot.links().len();
    if c.link >= link_count {
        return Err(link_out_of_range(index, c.link, link_count));
    }
    if !c.weight.is_finite() || c.weight <= 0.0 {
        return Err(constraint_error(
            index,
            "weight",
            "must be a positive finite number",
        ));
    }
    let sphere = robot
        .reach_sphere(c.link, DVec3::ZERO)
        .map_err(robot_error)?;
    let reach = Reach {
        sphere,
        tolerance: options.position_tolerance_m,
        index,
    };
    // One function per kind: only the kinds in use get compiled (in WebAssembly, lazily).
    let kind = match &c.kind {
        ConstraintKind::Point {
            point_in_link,
            target_in_world,
        } => prepare_points(&[*point_in_link], &[*target_in_world], &reach)?,
        ConstraintKind::TwoPoints {
            points_in_link,
            targets_in_world,
        } => prepare_points(points_in_link, targets_in_world, &reach)?,
        ConstraintKind::ThreePoints {
            points_in_link,
            targets_in_world,
        } => prepare_three_points(points_in_link, targets_in_world, &reach)?,
        ConstraintKind::Pose {
            link_from_frame,
            world_from_target,
        } => prepare_pose(link_from_frame, world_from_target, &reach)?,
        ConstraintKind::Orientation {
            link_from_frame,
            world_from_target,
        } => prepare_orientation(*link_from_frame, *world_from_target, index)?,
        ConstraintKind::AxisDirection {
            axis_in_link,
            direction_in_world,
        } => prepare_axis(*axis_in_link, *direction_in_world, index)?,
    };
    // The variables from the link up to the root, then reversed: root first.
    let mut vars = [0; MAX_DOF];
    let mut var_count = 0;
    let mut link = c.link;
    while let Some(j) = robot.parent_joint(link) {
        if let Some(v) = robot.joint_variable(j) {
            if var_count == MAX_DOF {
                return Err(invalid("inconsistent robot model"));
            }
            vars[var_count] = v;
            var_count += 1;
        }
        link = robot.joints()[j].parent;
    }
    vars[..var_count].reverse();
    let position_scale = c.weight.sqrt();
    Ok(PreparedConstraint {
        link: c.link,
        vars,
        var_count,
        position_scale,
        rotation_scale: position_scale * options.rotation_scale_m,
        kind,
    })
}

/// The reach test of one constraint's link.
struct Reach {
    sphere: ReachSphere,
    tolerance: f64,
    index: usize,
}

impl Reach {
    /// Whether the point `local` of the link can reach `target`.
    fn check(&self, local: DVec3, target: DVec3) -> Result<(), IkError> {
        let distance_m = (target - self.sphere.center).length();
        let reach_m = self.sphere.radius + local.length();
        if distance_m > reach_m + self.tolerance {
            return Err(IkError::Unreachable {
                constraint: self.index,
                reason: UnreachableReason::OutOfReach {
                    distance_m,
                    reach_m,
                },
            });
        }
        Ok(())
    }
}

#[inline(never)]
fn prepare_points(local: &[DVec3], target: &[DVec3], reach: &Reach) -> Result<Prepared, IkError> {
    let index = reach.index;
    let mut l = [DVec3::ZERO; 3];
    let mut t = [DVec3::ZERO; 3];
    for (k, (&p, &q)) in local.iter().zip(target).enumerate() {
        l[k] = finite_vec(p, "point", index)?;
        t[k] = finite_vec(q, "target", index)?;
        reach.check(p, q)?;
    }
    check_distances(local, target, reach.tolerance, index)?;
    Ok(Prepared::Points {
        count: local.len(),
        local: l,
        target: t,
    })
}

#[inline(never)]
fn prepare_three_points(
    local: &[DVec3; 3],
    target: &[DVec3; 3],
    reach: &Reach,
) -> Result<Prepared, IkError> {
    let [a, b, p] = *local;
    if (b - a).cross(p - a).length() < 1e-9 {
        return Err(constraint_error(
            reach.index,
            "the three link points",
            "are collinear",
        ));
    }
    prepare_points(local, target, reach)
}

#[inline(never)]
fn prepare_axis(
    axis_in_link: DVec3,
    direction_in_world: DVec3,
    index: usize,
) -> Result<Prepared, IkError> {
    Ok(Prepared::Axis {
        local: unit_vec(axis_in_link, "axis_in_link", index)?,
        target: unit_vec(direction_in_world, "direction_in_world", index)?,
    })
}

#[inline(never)]
fn prepare_pose(
    link_from_frame: &DAffine3,
    world_from_target: &DAffine3,
    reach: &Reach,
) -> Result<Prepared, IkError> {
    rigid(link_from_frame, "link_from_frame", reach.index)?;
    rigid(world_from_target, "world_from_target", reach.index)?;
    reach.check(link_from_frame.translation, world_from_target.translation)?;
    Ok(Prepared::Pose {
        local: link_from_frame.translation,
        link_rotation: non_identity(link_from_frame.matrix3),
        target: world_from_target.translation,
        target_rotation_t: world_from_target.matrix3.transpose(),
    })
}

#[inline(never)]
fn prepare_orientation(
    link_from_frame: DQuat,
    world_from_target: DQuat,
    index: usize,
) -> Result<Prepared, IkError> {
    Ok(Prepared::Orientation {
        link_rotation: non_identity(unit_quat(link_from_frame, "link_from_frame", index)?),
        target_rotation_t: unit_quat(world_from_target, "world_from_target", index)?.transpose(),
    })
}

impl<'a> Solver<'a> {
    #[inline(never)]
    fn new(
        robot: &'a RobotModel,
        constraints: &[Constraint],
        start: &[f64],
        options: &'a IkOptions,
    ) -> Result<Self, IkError> {
        let n = robot.dof();
        if n > MAX_DOF {
            return Err(too_many_joints(n));
        }
        robot.check_configuration(start).map_err(bad_start)?;
        let tolerances_ok = options.position_tolerance_m.is_finite()
            && options.position_tolerance_m > 0.0
            && options.rotation_tolerance_rad.is_finite()
            && options.rotation_tolerance_rad > 0.0
            && options.rotation_scale_m.is_finite()
            && options.rotation_scale_m > 0.0;
        if !tolerances_ok {
            return Err(invalid(
                "tolerances and rotation scale must be positive finite numbers",
            ));
        }

        let mut lower = [0.0; MAX_DOF];
        let mut upper = [0.0; MAX_DOF];
        let mut var_child = [0; MAX_DOF];
        let mut var_axis = [DVec3::ZERO; MAX_DOF];
        let mut prismatic = 0u32;
        let mut start_q = [0.0; MAX_DOF];
        for v in 0..n {
            let Some(j) = robot.variable_joint(v) else {
                return Err(invalid("inconsistent robot model"));
            };
            let joint = &robot.joints()[j];
            lower[v] = joint.limits.lower;
            upper[v] = joint.limits.upper;
            var_child[v] = joint.child;
            var_axis[v] = joint.axis;
            if joint.kind == JointKind::Prismatic {
                prismatic |= 1 << v;
            }
            start_q[v] = joint.limits.clamp(start[v]);
        }

        let link_count = robot.links().len();
        let mut prepared = Vec::with_capacity(constraints.len());
        let mut active = 0u32;
        for (index, c) in constraints.iter().enumerate() {
            let p = prepare(robot, c, index, options)?;
            for &v in &p.vars[..p.var_count] {
                active |= 1 << v;
            }
            prepared.push(p);
        }
        let steps = robot.steps_for_links(prepared.iter().map(|c| c.link));
        Ok(Self {
            robot,
            options,
            steps,
            n,
            active,
            lower,
            upper,
            var_child,
            var_axis,
            prismatic,
            start: start_q,
            link_count,
            frames: vec![DAffine3::IDENTITY; 2 * link_count],
            residuals: vec![EMPTY_RESIDUAL; 2 * prepared.len()],
            constraints: prepared,
            current: 0,
            h: [[0.0; MAX_DOF]; MAX_DOF],
            g: [0.0; MAX_DOF],
            scratch: [[0.0; MAX_DOF]; MAX_DOF],
        })
    }

    fn run(&mut self) -> Result<IkSolution, IkError> {
        let start = self.start;
        let mut rng = SplitMix64::new(self.options.seed);
        let mut iterations = 0;
        let mut best: Option<(Vector, Outcome)> = None;
        let attempts = if self.active == 0 {
            1
        } else {
            self.options.max_restarts + 1
        };
        for attempt in 0..attempts {
            let mut q = if attempt == 0 {
                start
            } else {
                self.restart_configuration(attempt, &mut rng)
            };
            let budget = if self.active == 0 {
                0
            } else {
                self.options.max_iterations
            };
            let outcome = self.descend(&mut q, budget, &mut iterations);
            if outcome.converged {
                let mut eval = outcome.eval;
                if self.options.mode == IkMode::Nearby {
                    self.polish(&mut q, &mut eval, &mut iterations);
                }
                return Ok(self.solution(&q, &eval, iterations, attempt));
            }
            if best
                .as_ref()
                .is_none_or(|(_, b)| outcome.eval.cost < b.eval.cost)
            {
                best = Some((q, outcome));
            }
        }
        let Some((q, outcome)) = best else {
            return Err(invalid("no descent ran"));
        };
        // Every restart was used.
        Err(self.failure(&q, &outcome, iterations, attempts - 1))
    }

    #[cold]
    #[inline(never)]
    fn failure(
        &self,
        q: &Vector,
        outcome: &Outcome,
        iterations: usize,
        restarts: usize,
    ) -> IkError {
        let best = Box::new(self.solution(q, &outcome.eval, iterations, restarts));
        if outcome.blocked != 0 {
            IkError::JointLimits {
                best,
                variables: bits(outcome.blocked).collect(),
            }
        } else {
            IkError::NotConverged { best }
        }
    }

    fn solution(&self, q: &Vector, eval: &Eval, iterations: usize, restarts: usize) -> IkSolution {
        IkSolution {
            q: q[..self.n].to_vec(),
            position_error_m: eval.position_error,
            rotation_error_rad: eval.rotation_error,
            iterations,
            restarts,
        }
    }

    /// The start of restart `attempt` (≥ 1): random within the limits, or near the start.
    #[inline(never)]
    fn restart_configuration(&self, attempt: usize, rng: &mut SplitMix64) -> Vector {
        let mut q = self.start;
        for v in bits(self.active) {
            let (low, high) = (self.lower[v], self.upper[v]);
            q[v] = match self.options.mode {
                IkMode::Global if low.is_finite() && high.is_finite() => rng.uniform(low, high),
                IkMode::Global => rng.uniform(-std::f64::consts::PI, std::f64::consts::PI),
                IkMode::Nearby => {
                    let radius = NEARBY_RADIUS_STEP * attempt as f64;
                    (self.start[v] + rng.uniform(-radius, radius)).clamp(low, high)
                }
            };
        }
        q
    }

    /// Frames, residuals and errors at `q`, into half `slot` of the buffers.
    fn evaluate(&mut self, q: &Vector, slot: usize) -> Eval {
        let (links, count) = (self.link_count, self.constraints.len());
        let frames = &mut self.frames[slot * links..(slot + 1) * links];
        self.robot.fk_steps(&self.steps, &q[..self.n], frames);
        let residuals = &mut self.residuals[slot * count..(slot + 1) * count];
        let mut eval = Eval {
            cost: 0.0,
            position_error: 0.0,
            rotation_error: 0.0,
            converged: false,
        };
        for (c, res) in self.constraints.iter().zip(residuals.iter_mut()) {
            eval.cost += residual(c, &frames[c.link], res);
            eval.position_error = max(eval.position_error, res.position_error);
            eval.rotation_error = max(eval.rotation_error, res.rotation_error);
        }
        eval.converged = eval.position_error <= self.options.position_tolerance_m
            && eval.rotation_error <= self.options.rotation_tolerance_rad;
        eval
    }

    /// JᵀJ and Jᵀr at the current state, into `self.h` (symmetric) and `self.g`.
    fn linearize(&mut self) {
        let n = self.n;
        for row in self.h.iter_mut().take(n) {
            row[..n].fill(0.0);
        }
        self.g[..n].fill(0.0);
        let (links, count) = (self.link_count, self.constraints.len());
        let slot = self.current;
        let frames = &self.frames[slot * links..(slot + 1) * links];
        let residuals = &self.residuals[slot * count..(slot + 1) * count];
        let mut joints = Joints {
            axes: [DVec3::ZERO; MAX_DOF],
            origins: [DVec3::ZERO; MAX_DOF],
            prismatic: self.prismatic,
        };
        for v in bits(self.active) {
            let frame = &frames[self.var_child[v]];
            let axis = self.var_axis[v];
            // The usual ±z joint axis picks a column (the same value as the product).
            joints.axes[v] = if axis == DVec3::Z {
                frame.matrix3.z_axis
            } else if axis == DVec3::NEG_Z {
                -frame.matrix3.z_axis
            } else {
                frame.matrix3 * axis
            };
            joints.origins[v] = frame.translation;
        }
        let mut block = [[0.0; MAX_ROWS]; MAX_DOF];
        for (c, res) in self.constraints.iter().zip(residuals) {
            let vars = &c.vars[..c.var_count];
            match c.kind {
                Prepared::Points { count, .. } => {
                    points_block(&joints, vars, res, count, c.position_scale, &mut block);
                }
                Prepared::Pose { .. } => pose_block(&joints, vars, res, c, &mut block),
                Prepared::Orientation { .. } => {
                    orientation_block(&joints, vars, res, c.rotation_scale, &mut block);
                }
                Prepared::Axis { .. } => {
                    axis_block(&joints, vars, res, c.rotation_scale, &mut block);
                }
            }
            let (h, g) = (&mut self.h, &mut self.g);
            match res.rows {
                3 => accumulate_normal_equations::<3>(h, g, vars, &block, &res.r),
                6 => accumulate_normal_equations::<6>(h, g, vars, &block, &res.r),
                _ => accumulate_normal_equations::<9>(h, g, vars, &block, &res.r),
            }
        }
    }

    /// Variables on a limit that the gradient pushes outwards.
    fn blocked(&self, q: &Vector) -> u32 {
        let mut blocked = 0;
        for v in bits(self.active) {
            let g = self.g[v];
            if (q[v] <= self.lower[v] + LIMIT_EPS && g > 0.0)
                || (q[v] >= self.upper[v] - LIMIT_EPS && g < 0.0)
            {
                blocked |= 1 << v;
            }
        }
        blocked
    }

    /// Solves `(H + λI) x = rhs` over the active, unblocked variables (others get 0).
    fn damped_step(&mut self, lambda: f64, blocked: u32, rhs: &Vector) -> Option<Vector> {
        let free = self.active & !blocked;
        let m = free.count_ones() as usize;
        if free == (1 << m) - 1 {
            // Variables 0..m (the usual case): H's leading block, no index mapping.
            let a = &mut self.scratch;
            for (row, h) in a.iter_mut().zip(&self.h).take(m) {
                row.copy_from_slice(h);
            }
            for (i, row) in a.iter_mut().enumerate().take(m) {
                row[i] += lambda;
            }
            let mut b: Vector = [0.0; MAX_DOF];
            b[..m].copy_from_slice(&rhs[..m]);
            // Entries past m stay 0.
            return ldlt_solve(a, &mut b, m).then_some(b);
        }
        self.damped_step_on(free, lambda, rhs)
    }

    /// [`damped_step`](Self::damped_step) over the variables in the mask `free`.
    #[inline(never)]
    fn damped_step_on(&mut self, free: u32, lambda: f64, rhs: &Vector) -> Option<Vector> {
        let mut free_list = [0usize; MAX_DOF];
        let mut m = 0;
        for v in bits(free) {
            free_list[m] = v;
            m += 1;
        }
        let free = &free_list[..m];
        let a = &mut self.scratch;
        let mut b: Vector = [0.0; MAX_DOF];
        for (i, &vi) in free.iter().enumerate() {
            let row = &self.h[vi];
            // The lower triangle is all the factorisation reads.
            for (entry, &vj) in a[i][..=i].iter_mut().zip(free) {
                *entry = row[vj];
            }
            a[i][i] += lambda;
            b[i] = rhs[vi];
        }
        if !ldlt_solve(a, &mut b, m) {
            return None;
        }
        let mut step = [0.0; MAX_DOF];
        for (&v, &x) in free.iter().zip(&b) {
            step[v] = x;
        }
        Some(step)
    }

    fn max_diagonal(&self) -> f64 {
        bits(self.active).map(|v| self.h[v][v]).fold(0.0, max)
    }

    /// `g·d` and `dᵀ H d` for a step `d` over the active variables.
    fn model_terms(&self, d: &Vector) -> (f64, f64) {
        let mut gd = 0.0;
        let mut dhd = 0.0;
        for v in bits(self.active) {
            gd += self.g[v] * d[v];
            let row: f64 = self.h[v][..self.n]
                .iter()
                .zip(&d[..self.n])
                .map(|(h, d)| h * d)
                .sum();
            dhd += d[v] * row;
        }
        (gd, dhd)
    }

    fn project(&self, q: &Vector, step: &Vector, scale: f64) -> Vector {
        let mut out = *q;
        for v in bits(self.active) {
            out[v] = (q[v] + scale * step[v]).clamp(self.lower[v], self.upper[v]);
        }
        out
    }

    /// `q` moved by `scale · step` and projected onto the limits, evaluated into the trial half.
    #[inline(never)]
    fn try_step(&mut self, q: &Vector, step: &Vector, scale: f64) -> (Vector, Eval) {
        let q_try = self.project(q, step, scale);
        let eval = self.evaluate(&q_try, 1 - self.current);
        (q_try, eval)
    }

    /// One Levenberg–Marquardt descent from `q` (updated in place) with at most `budget`
    /// iterations; ends converged, stalled or out of budget. Leaves the current state at `q`.
    fn descend(&mut self, q: &mut Vector, budget: usize, iterations: &mut usize) -> Outcome {
        let mut eval = self.evaluate(q, self.current);
        if eval.converged || budget == 0 {
            return Outcome {
                eval,
                converged: eval.converged,
                blocked: 0,
            };
        }
        self.linearize();
        let mut lambda = max(DAMPING_INIT * self.max_diagonal(), DAMPING_MIN);
        let mut nu = 2.0;
        let mut mark_cost = eval.cost;
        let mut mark_iteration = 0;
        for iteration in 0..budget {
            *iterations += 1;
            let blocked = self.blocked(q);
            let mut rhs = [0.0; MAX_DOF];
            for v in bits(self.active) {
                rhs[v] = -self.g[v];
            }
            let Some(mut step) = self.damped_step(lambda, blocked, &rhs) else {
                lambda *= 10.0;
                continue;
            };
            let longest = bits(self.active).map(|v| step[v].abs()).fold(0.0, max);
            let max_step = match self.options.mode {
                IkMode::Global => MAX_STEP,
                IkMode::Nearby => MAX_STEP_NEARBY,
            };
            if longest > max_step {
                let s = max_step / longest;
                for x in step.iter_mut() {
                    *x *= s;
                }
            }
            let mut accepted = false;
            // Full step, then half of it (a backtracking line search along the projected path).
            for scale in [1.0, 0.5] {
                let (q_try, eval_try) = self.try_step(q, &step, scale);
                if eval_try.cost < eval.cost {
                    if scale == 1.0 {
                        let mut d = [0.0; MAX_DOF];
                        for v in bits(self.active) {
                            d[v] = q_try[v] - q[v];
                        }
                        let (gd, dhd) = self.model_terms(&d);
                        let predicted = -(2.0 * gd + dhd);
                        if predicted > 0.0 {
                            let rho = (eval.cost - eval_try.cost) / predicted;
                            let t = 2.0 * rho - 1.0;
                            lambda *= max(1.0 / 3.0, 1.0 - t * t * t);
                            lambda = max(lambda, DAMPING_MIN);
                        }
                    }
                    nu = 2.0;
                    *q = q_try;
                    eval = eval_try;
                    self.current = 1 - self.current;
                    accepted = true;
                    break;
                }
            }
            if !accepted {
                lambda *= nu;
                nu *= 2.0;
                if lambda > DAMPING_MAX {
                    break;
                }
                continue;
            }
            if eval.converged {
                return Outcome {
                    eval,
                    converged: true,
                    blocked: 0,
                };
            }
            self.linearize();
            if eval.cost < 0.5 * mark_cost {
                mark_cost = eval.cost;
                mark_iteration = iteration;
            } else if iteration - mark_iteration >= STALL_ITERATIONS {
                break;
            }
        }
        Outcome {
            eval,
            converged: false,
            blocked: self.blocked(q),
        }
    }

    /// Nearby mode: moves a converged `q` towards the start along the constraints' null space,
    /// keeping only moves that stay converged and get closer.
    #[inline(never)]
    fn polish(&mut self, q: &mut Vector, eval: &mut Eval, iterations: &mut usize) {
        let active = self.active;
        let distance = |a: &Vector, start: &Vector| -> f64 {
            bits(active).map(|v| (a[v] - start[v]).powi(2)).sum::<f64>()
        };
        let start = self.start;
        let mut gain = 1.0;
        for _ in 0..POLISH_STEPS {
            let current = distance(q, &start);
            if current < 1e-12 {
                break;
            }
            self.evaluate(q, self.current);
            self.linearize();
            // z: towards the start; its null-space part is z - (H + εI)⁻¹ H z.
            let mut z = [0.0; MAX_DOF];
            for v in bits(self.active) {
                z[v] = start[v] - q[v];
                // Joints on a limit with z pushing outwards stay put.
                if (q[v] <= self.lower[v] + LIMIT_EPS && z[v] < 0.0)
                    || (q[v] >= self.upper[v] - LIMIT_EPS && z[v] > 0.0)
                {
                    z[v] = 0.0;
                }
            }
            let mut hz = [0.0; MAX_DOF];
            for v in bits(self.active) {
                hz[v] = self.h[v][..self.n]
                    .iter()
                    .zip(&z[..self.n])
                    .map(|(h, z)| h * z)
                    .sum();
            }
            let epsilon = (1e-6 * self.max_diagonal()).max(1e-12);
            let Some(range_part) = self.damped_step(epsilon, 0, &hz) else {
                break;
            };
            let mut null = [0.0; MAX_DOF];
            for v in bits(self.active) {
                null[v] = z[v] - range_part[v];
            }
            let mut candidate = self.project(q, &null, gain);
            let outcome = self.descend(&mut candidate, POLISH_CORRECTION_ITERATIONS, iterations);
            if outcome.converged && distance(&candidate, &start) < current - 1e-12 {
                *q = candidate;
                *eval = outcome.eval;
            } else {
                gain *= 0.5;
                if gain < 0.05 {
                    break;
                }
            }
        }
    }
}

/// World axes and origins of the joints of the configuration variables, at the current state.
struct Joints {
    axes: [DVec3; MAX_DOF],
    origins: [DVec3; MAX_DOF],
    prismatic: u32,
}

impl Joints {
    fn is_prismatic(&self, v: usize) -> bool {
        self.prismatic & (1 << v) != 0
    }
}

/// Jacobian columns (one per variable in `vars`, into `block[v]`) of `count` link points.
#[inline(never)]
fn points_block(
    joints: &Joints,
    vars: &[usize],
    res: &Residual,
    count: usize,
    ps: f64,
    block: &mut [[f64; MAX_ROWS]; MAX_DOF],
) {
    for &v in vars {
        let axis = joints.axes[v];
        for k in 0..count {
            let col = if joints.is_prismatic(v) {
                axis
            } else {
                axis.cross(res.points[k] - joints.origins[v])
            } * ps;
            block[v][3 * k..3 * k + 3].copy_from_slice(&col.to_array());
        }
    }
}

/// Jacobian columns of a pose: the frame origin's velocity, then the rotation error's rate.
#[inline(never)]
fn pose_block(
    joints: &Joints,
    vars: &[usize],
    res: &Residual,
    c: &PreparedConstraint,
    block: &mut [[f64; MAX_ROWS]; MAX_DOF],
) {
    let ps = c.position_scale;
    let jinv = left_jacobian_inverse(res.rotation, res.half_cot) * c.rotation_scale;
    for &v in vars {
        let axis = joints.axes[v];
        let (linear, angular) = if joints.is_prismatic(v) {
            (axis, DVec3::ZERO)
        } else {
            (axis.cross(res.points[0] - joints.origins[v]), jinv * axis)
        };
        block[v][..3].copy_from_slice(&(linear * ps).to_array());
        block[v][3..6].copy_from_slice(&angular.to_array());
    }
}

/// Jacobian columns of an orientation's rotation error.
#[inline(never)]
fn orientation_block(
    joints: &Joints,
    vars: &[usize],
    res: &Residual,
    rs: f64,
    block: &mut [[f64; MAX_ROWS]; MAX_DOF],
) {
    let jinv = left_jacobian_inverse(res.rotation, res.half_cot) * rs;
    for &v in vars {
        let angular = if joints.is_prismatic(v) {
            DVec3::ZERO
        } else {
            jinv * joints.axes[v]
        };
        block[v][..3].copy_from_slice(&angular.to_array());
    }
}

/// Jacobian columns of a world axis direction.
#[inline(never)]
fn axis_block(
    joints: &Joints,
    vars: &[usize],
    res: &Residual,
    rs: f64,
    block: &mut [[f64; MAX_ROWS]; MAX_DOF],
) {
    for &v in vars {
        let col = if joints.is_prismatic(v) {
            DVec3::ZERO
        } else {
            joints.axes[v].cross(res.points[0]) * rs
        };
        block[v][..3].copy_from_slice(&col.to_array());
    }
}

/// `Σ x[i]²` over the first `R` entries, summed in order.
#[inline(always)]
fn sum_of_squares<const R: usize>(x: &[f64; MAX_ROWS]) -> f64 {
    let mut s = -0.0;
    for x in &x[..R] {
        s += x * x;
    }
    s
}

/// `Σ x[i]·y[i]` over the first `R` entries, summed in order.
#[inline(always)]
fn dot_rows<const R: usize>(x: &[f64; MAX_ROWS], y: &[f64; MAX_ROWS]) -> f64 {
    let mut s = -0.0;
    for (x, y) in x[..R].iter().zip(&y[..R]) {
        s += x * y;
    }
    s
}

/// Adds `Bᵀ B` and `Bᵀ r` of one constraint's Jacobian block `B` (rows `R`, columns `vars`) to
/// `h` and `g`.
#[inline(never)]
fn accumulate_normal_equations<const R: usize>(
    h: &mut Matrix,
    g: &mut Vector,
    vars: &[usize],
    block: &[[f64; MAX_ROWS]; MAX_DOF],
    r: &[f64; MAX_ROWS],
) {
    for (a, &v) in vars.iter().enumerate() {
        let bv = &block[v];
        g[v] += dot_rows::<R>(bv, r);
        for &u in &vars[..=a] {
            let s = dot_rows::<R>(bv, &block[u]);
            h[v][u] += s;
            if u != v {
                h[u][v] += s;
            }
        }
    }
}

/// The residual rows and errors of `c` with the link at `world_from_link`, into `out` (whose
/// rows past the constraint's stay zero); returns the sum of the squared rows.
#[inline]
fn residual(c: &PreparedConstraint, world_from_link: &DAffine3, out: &mut Residual) -> f64 {
    let ps = c.position_scale;
    let rs = c.rotation_scale;
    match &c.kind {
        Prepared::Points {
            count,
            local,
            target,
        } => points_residual(&local[..*count], target, ps, world_from_link, out),
        Prepared::Pose {
            local,
            link_rotation,
            target,
            target_rotation_t,
        } => pose_residual(
            *local,
            link_rotation.as_ref(),
            *target,
            target_rotation_t,
            (ps, rs),
            world_from_link,
            out,
        ),
        Prepared::Orientation {
            link_rotation,
            target_rotation_t,
        } => orientation_residual(
            link_rotation.as_ref(),
            target_rotation_t,
            rs,
            world_from_link,
            out,
        ),
        Prepared::Axis { local, target } => {
            axis_residual(*local, *target, rs, world_from_link, out)
        }
    }
}

#[inline(never)]
fn axis_residual(
    local: DVec3,
    target: DVec3,
    rs: f64,
    world_from_link: &DAffine3,
    out: &mut Residual,
) -> f64 {
    let a = world_from_link.matrix3 * local;
    out.points[0] = a;
    out.r[..3].copy_from_slice(&((a - target) * rs).to_array());
    out.rows = 3;
    out.rotation_error = a.cross(target).length().atan2(a.dot(target));
    sum_of_squares::<3>(&out.r)
}

#[inline(never)]
fn points_residual(
    local: &[DVec3],
    target: &[DVec3; 3],
    ps: f64,
    world_from_link: &DAffine3,
    out: &mut Residual,
) -> f64 {
    out.position_error = 0.0;
    for (k, (l, t)) in local.iter().zip(target).enumerate() {
        let p = world_from_link.transform_point3(*l);
        let d = p - *t;
        out.points[k] = p;
        out.r[3 * k..3 * k + 3].copy_from_slice(&(d * ps).to_array());
        out.position_error = max(out.position_error, d.length());
    }
    out.rows = 3 * local.len();
    match out.rows {
        3 => sum_of_squares::<3>(&out.r),
        6 => sum_of_squares::<6>(&out.r),
        _ => sum_of_squares::<9>(&out.r),
    }
}

#[inline(never)]
fn pose_residual(
    local: DVec3,
    link_rotation: Option<&DMat3>,
    target: DVec3,
    target_rotation_t: &DMat3,
    (ps, rs): (f64, f64),
    world_from_link: &DAffine3,
    out: &mut Residual,
) -> f64 {
    let p = world_from_link.transform_point3(local);
    let d = p - target;
    let rotation = match link_rotation {
        Some(m) => world_from_link.matrix3 * *m,
        None => world_from_link.matrix3,
    };
    let (e, half_cot) = rotation_log_and_half_cot(&(rotation * *target_rotation_t));
    out.points[0] = p;
    out.rotation = e;
    out.half_cot = half_cot;
    out.r[..3].copy_from_slice(&(d * ps).to_array());
    out.r[3..6].copy_from_slice(&(e * rs).to_array());
    out.rows = 6;
    out.position_error = d.length();
    out.rotation_error = e.length();
    sum_of_squares::<6>(&out.r)
}

#[inline(never)]
fn orientation_residual(
    link_rotation: Option<&DMat3>,
    target_rotation_t: &DMat3,
    rs: f64,
    world_from_link: &DAffine3,
    out: &mut Residual,
) -> f64 {
    let rotation = match link_rotation {
        Some(m) => world_from_link.matrix3 * *m,
        None => world_from_link.matrix3,
    };
    let (e, half_cot) = rotation_log_and_half_cot(&(rotation * *target_rotation_t));
    out.rotation = e;
    out.half_cot = half_cot;
    out.r[..3].copy_from_slice(&(e * rs).to_array());
    out.rows = 3;
    out.rotation_error = e.length();
    sum_of_squares::<3>(&out.r)
}

/// Solves `A x = b` for the symmetric positive definite leading `n`×`n` block of `a` (lower
/// triangle read, overwritten by the unit lower factor of `A = L D Lᵀ`); `b` becomes `x`. False
/// if not definite (a pivot of `D`, the squares of Cholesky's diagonal, not positive and finite).
/// No square roots; row by row, with dot products accumulated in registers.
fn ldlt_solve(a: &mut Matrix, b: &mut Vector, n: usize) -> bool {
    let n = n.min(MAX_DOF);
    let mut inverse_pivot = [0.0; MAX_DOF];
    for j in 0..n {
        let (done, rest) = a.split_at_mut(j);
        let row = &mut rest[0];
        // Entries k < j of row j: first u_k = L[j][k] D[k], ...
        for (k, row_k) in done.iter().enumerate() {
            let mut s = row[k];
            for (u, l) in row[..k].iter().zip(&row_k[..k]) {
                s -= u * l;
            }
            row[k] = s;
        }
        // ... then L[j][k], and the pivot D[j].
        let mut d = row[j];
        for (entry, inverse) in row[..j].iter_mut().zip(&inverse_pivot) {
            let u = *entry;
            let l = u * inverse;
            d -= u * l;
            *entry = l;
        }
        if !d.is_finite() || d <= 0.0 {
            return false;
        }
        inverse_pivot[j] = 1.0 / d;
    }
    // L y = b, D z = y, Lᵀ x = z.
    for i in 0..n {
        let mut s = b[i];
        for (l, y) in a[i][..i].iter().zip(&b[..i]) {
            s -= l * y;
        }
        b[i] = s;
    }
    for (x, inverse) in b[..n].iter_mut().zip(&inverse_pivot) {
        *x *= inverse;
    }
    for k in (0..n).rev() {
        let x = b[k];
        for (entry, &l) in b[..k].iter_mut().zip(&a[k][..k]) {
            *entry -= l * x;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::iiwa14;

    const LINK4: usize = 4;
    const LINK7: usize = 7;
    const FLANGE: usize = 8;

    fn frames_at(robot: &RobotModel, q: &[f64]) -> Vec<DAffine3> {
        robot.forward_kinematics(q).expect("fk")
    }

    /// Solves and checks success, limits and the reported errors against an independent FK.
    fn solve_ok(
        robot: &RobotModel,
        constraints: &[Constraint],
        start: &[f64],
        options: &IkOptions,
    ) -> IkSolution {
        let solution = match solve(robot, constraints, start, options) {
            Ok(s) => s,
            Err(e) => panic!("IK failed: {e}"),
        };
        assert!(robot.within_limits(&solution.q, 0.0), "{:?}", solution.q);
        assert!(solution.position_error_m <= options.position_tolerance_m);
        assert!(solution.rotation_error_rad <= options.rotation_tolerance_rad);
        solution
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn rotation_log_and_jacobian_are_consistent() {
        let e = DVec3::new(0.4, -1.1, 2.0);
        let m = DMat3::from_axis_angle(e.normalize(), e.length());
        assert!((rotation_log(&m) - e).length() < 1e-12);
        assert!(rotation_log(&DMat3::IDENTITY).length() < 1e-15);
        // d log(exp(ω) M)/dω ≈ J_l⁻¹(e) by central differences.
        let (_, half_cot) = rotation_log_and_half_cot(&m);
        assert!((half_cot - 1.0 / (0.5 * e.length()).tan()).abs() < 1e-12);
        let jinv = left_jacobian_inverse(e, half_cot);
        let h = 1e-6;
        for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
            let plus = rotation_log(&(DMat3::from_axis_angle(axis, h) * m));
            let minus = rotation_log(&(DMat3::from_axis_angle(axis, -h) * m));
            let numeric = (plus - minus) / (2.0 * h);
            assert!((numeric - jinv * axis).length() < 1e-6);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn full_pose_targets_from_random_configurations() {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(1);
        let options = IkOptions::default();
        for _ in 0..30 {
            let q_target = robot.random_configuration(&mut rng);
            let target = frames_at(&robot, &q_target)[LINK7];
            let solution = solve_ok(
                &robot,
                &[Constraint::pose(LINK7, target)],
                &iiwa14::HOME,
                &options,
            );
            let reached = frames_at(&robot, &solution.q)[LINK7];
            assert!((reached.translation - target.translation).length() < 1e-5);
            let angle = rotation_log(&(reached.matrix3 * target.matrix3.transpose())).length();
            assert!(angle < 1e-4);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn every_constraint_kind_is_solved() {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(2);
        let options = IkOptions::default();
        let tool = DAffine3::from_rotation_translation(
            DQuat::from_rotation_y(0.3),
            DVec3::new(0.0, 0.02, 0.1),
        );
        let a = DVec3::new(0.04, 0.0, 0.1);
        let b = DVec3::new(-0.04, 0.0, 0.1);
        let c = DVec3::new(0.0, 0.05, 0.0);
        for case in 0..8 {
            let q_target = robot.random_configuration(&mut rng);
            let frames = frames_at(&robot, &q_target);
            let f7 = frames[LINK7];
            let world = |p: DVec3| f7.transform_point3(p);
            let rotation = DQuat::from_mat3(&f7.matrix3);
            let cases = [
                vec![Constraint::point(
                    FLANGE,
                    DVec3::ZERO,
                    frames[FLANGE].translation,
                )],
                vec![Constraint::two_points(LINK7, [a, b], [world(a), world(b)])],
                vec![Constraint::three_points(
                    LINK7,
                    [a, b, c],
                    [world(a), world(b), world(c)],
                )],
                vec![Constraint::frame_pose(LINK7, tool, f7 * tool)],
                vec![Constraint::orientation(LINK7, rotation)],
                vec![Constraint::axis_direction(
                    LINK7,
                    DVec3::Z,
                    f7.matrix3 * DVec3::Z,
                )],
                // Several at once on different links, weighted.
                vec![
                    Constraint::point(LINK4, DVec3::ZERO, frames[LINK4].translation)
                        .with_weight(0.5),
                    Constraint::axis_direction(LINK7, DVec3::Z, f7.matrix3 * DVec3::Z),
                    Constraint::point(FLANGE, DVec3::ZERO, frames[FLANGE].translation)
                        .with_weight(2.0),
                ],
            ];
            for (kind, constraints) in cases.iter().enumerate() {
                let solution = solve_ok(&robot, constraints, &iiwa14::HOME, &options);
                let reached = frames_at(&robot, &solution.q);
                let r7 = reached[LINK7];
                let check = |local: DVec3, link: usize, target: DVec3| {
                    let p = reached[link].transform_point3(local);
                    assert!((p - target).length() < 1e-5, "case {case} kind {kind}");
                };
                match kind {
                    0 => check(DVec3::ZERO, FLANGE, frames[FLANGE].translation),
                    1 => {
                        check(a, LINK7, world(a));
                        check(b, LINK7, world(b));
                    }
                    2 => {
                        for p in [a, b, c] {
                            check(p, LINK7, world(p));
                        }
                        assert!(r7.matrix3.abs_diff_eq(f7.matrix3, 1e-3));
                    }
                    3 => {
                        let got = r7 * tool;
                        let want = f7 * tool;
                        assert!(got.abs_diff_eq(want, 2e-4), "case {case}");
                    }
                    4 => assert!(r7.matrix3.abs_diff_eq(f7.matrix3, 2e-4)),
                    5 => {
                        let z = r7.matrix3 * DVec3::Z;
                        assert!(z.angle_between(f7.matrix3 * DVec3::Z) < 1e-4);
                    }
                    _ => {
                        check(DVec3::ZERO, LINK4, frames[LINK4].translation);
                        check(DVec3::ZERO, FLANGE, frames[FLANGE].translation);
                    }
                }
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn vertical_axis_on_the_last_link() {
        let robot = iiwa14::model();
        let solution = solve_ok(
            &robot,
            &[
                Constraint::axis_direction(LINK7, DVec3::Z, DVec3::NEG_Z),
                Constraint::point(FLANGE, DVec3::ZERO, DVec3::new(0.5, 0.2, 0.3)),
            ],
            &iiwa14::HOME,
            &IkOptions::default(),
        );
        let frames = frames_at(&robot, &solution.q);
        assert!((frames[LINK7].matrix3 * DVec3::Z - DVec3::NEG_Z).length() < 1e-4);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn limits_are_never_violated() {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(9);
        let options = IkOptions {
            max_restarts: 5,
            ..IkOptions::default()
        };
        for i in 0..20 {
            // Targets anywhere in a box around the arm, reachable or not; starts outside limits.
            let target = DVec3::new(
                rng.uniform(-1.2, 1.2),
                rng.uniform(-1.2, 1.2),
                rng.uniform(-0.5, 1.5),
            );
            let rotation = DQuat::from_rotation_x(rng.uniform(-3.0, 3.0))
                * DQuat::from_rotation_y(rng.uniform(-3.0, 3.0));
            let start = [4.0, -3.0, 0.0, 2.5, 0.0, -4.0, 3.1];
            let constraint = if i % 2 == 0 {
                Constraint::pose(LINK7, DAffine3::from_rotation_translation(rotation, target))
            } else {
                Constraint::point(FLANGE, DVec3::ZERO, target)
            };
            match solve(&robot, &[constraint], &start, &options) {
                Ok(solution) => assert!(robot.within_limits(&solution.q, 0.0)),
                Err(e) => {
                    if let Some(best) = e.best() {
                        assert!(robot.within_limits(&best.q, 0.0));
                    }
                }
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn same_seed_gives_bit_identical_results() {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(4);
        for _ in 0..5 {
            let q_target = robot.random_configuration(&mut rng);
            let target = frames_at(&robot, &q_target)[LINK7];
            let constraints = [Constraint::pose(LINK7, target)];
            let options = IkOptions {
                seed: 77,
                ..IkOptions::default()
            };
            let first = solve(&robot, &constraints, &iiwa14::HOME, &options);
            let second = solve(&robot, &constraints, &iiwa14::HOME, &options);
            assert_eq!(first, second);
            if let (Ok(a), Ok(b)) = (&first, &second) {
                let bits_a: Vec<u64> = a.q.iter().map(|x| x.to_bits()).collect();
                let bits_b: Vec<u64> = b.q.iter().map(|x| x.to_bits()).collect();
                assert_eq!(bits_a, bits_b);
            }
        }
        // Restarts depend on the seed: a hard target (start pushed against limits) with
        // different seeds may take different paths, but each is reproducible.
        let target = frames_at(&robot, &[2.5, 1.5, -2.0, -1.8, 2.0, 1.5, -2.5])[LINK7];
        let start = [-2.9, -2.0, 2.9, 2.0, -2.9, -2.0, 3.0];
        for seed in [1, 2] {
            let options = IkOptions {
                seed,
                ..IkOptions::default()
            };
            let constraints = [Constraint::pose(LINK7, target)];
            assert_eq!(
                solve(&robot, &constraints, &start, &options),
                solve(&robot, &constraints, &start, &options)
            );
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn unreachable_targets_fail_fast() {
        let robot = iiwa14::model();
        let options = IkOptions::default();
        let far = DVec3::new(0.0, 0.0, 0.36 + 0.95);
        let result = solve(
            &robot,
            &[Constraint::point(FLANGE, DVec3::ZERO, far)],
            &iiwa14::HOME,
            &options,
        );
        match result {
            Err(IkError::Unreachable {
                constraint: 0,
                reason: UnreachableReason::OutOfReach { reach_m, .. },
            }) => assert!((reach_m - 0.946).abs() < 1e-9),
            other => panic!("expected unreachable, got {other:?}"),
        }
        // Just inside reach (arm stretched straight up) is fine.
        let top = DVec3::new(0.0, 0.0, 1.306 - 1e-3);
        assert!(
            solve(
                &robot,
                &[Constraint::point(FLANGE, DVec3::ZERO, top)],
                &iiwa14::HOME,
                &options
            )
            .is_ok()
        );
        // A pose beyond reach, the second of two constraints.
        let pose = DAffine3::from_translation(DVec3::new(2.0, 0.0, 0.5));
        let result = solve(
            &robot,
            &[
                Constraint::axis_direction(LINK7, DVec3::Z, DVec3::NEG_Z),
                Constraint::pose(LINK7, pose),
            ],
            &iiwa14::HOME,
            &options,
        );
        assert!(matches!(
            result,
            Err(IkError::Unreachable { constraint: 1, .. })
        ));
        // Two points 0.1 m apart on the link cannot reach targets 0.3 m apart.
        let result = solve(
            &robot,
            &[Constraint::two_points(
                LINK7,
                [DVec3::ZERO, DVec3::new(0.0, 0.0, 0.1)],
                [DVec3::new(0.5, 0.0, 0.5), DVec3::new(0.5, 0.0, 0.8)],
            )],
            &iiwa14::HOME,
            &options,
        );
        assert!(matches!(
            result,
            Err(IkError::Unreachable {
                reason: UnreachableReason::InconsistentPoints { .. },
                ..
            })
        ));
        let message = result.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(message.contains("unreachable"), "{message}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn failures_carry_a_typed_reason() {
        let robot = iiwa14::model();
        // Within the reach sphere but behind the base and below the floor of the workspace that
        // the limits allow: the point right under the shoulder, inside link 1.
        let inside = DVec3::new(0.0, 0.0, 0.2);
        let options = IkOptions {
            max_restarts: 3,
            ..IkOptions::default()
        };
        let result = solve(
            &robot,
            &[Constraint::point(FLANGE, DVec3::ZERO, inside)],
            &iiwa14::HOME,
            &options,
        );
        match &result {
            Err(e @ (IkError::JointLimits { .. } | IkError::NotConverged { .. })) => {
                let best = e.best().expect("best");
                assert!(best.position_error_m > 1e-3);
                assert_eq!(best.restarts, 3);
                assert!(robot.within_limits(&best.q, 0.0));
            }
            other => panic!("expected a failure after iterating, got {other:?}"),
        }
        // Bad inputs are refused before iterating.
        let bad = [
            solve(&robot, &[], &[0.0; 6], &options),
            solve(
                &robot,
                &[Constraint::point(42, DVec3::ZERO, DVec3::ZERO)],
                &iiwa14::HOME,
                &options,
            ),
            solve(
                &robot,
                &[Constraint::point(FLANGE, DVec3::ZERO, DVec3::ZERO).with_weight(0.0)],
                &iiwa14::HOME,
                &options,
            ),
            solve(
                &robot,
                &[Constraint::axis_direction(LINK7, DVec3::ZERO, DVec3::Z)],
                &iiwa14::HOME,
                &options,
            ),
            solve(
                &robot,
                &[Constraint::point(FLANGE, DVec3::NAN, DVec3::ZERO)],
                &iiwa14::HOME,
                &options,
            ),
        ];
        for result in bad {
            assert!(
                matches!(result, Err(IkError::InvalidProblem(_))),
                "{result:?}"
            );
        }
        // No constraints: the (clamped) start is the answer.
        let solution =
            solve(&robot, &[], &[9.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &options).expect("trivial");
        assert!((solution.q[0] - 170f64.to_radians()).abs() < 1e-12);
        assert_eq!(solution.iterations, 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn nearby_mode_stays_closer_to_the_start() {
        let robot = iiwa14::model();
        let mut rng = SplitMix64::new(12);
        let nearby_options = IkOptions {
            mode: IkMode::Nearby,
            ..IkOptions::default()
        };
        let (mut nearby_total, mut plain_total) = (0.0, 0.0);
        for case in 0..12 {
            let start = robot.random_configuration(&mut rng);
            let distance = |q: &[f64]| -> f64 {
                q.iter()
                    .zip(&start)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt()
            };
            let mut shifted = start.clone();
            for x in shifted.iter_mut() {
                *x += rng.uniform(-0.8, 0.8);
            }
            robot.clamp_to_limits(&mut shifted);
            let frames = frames_at(&robot, &shifted);
            // A point (4-D null space) or a pose (1-D null space) reached from the start.
            let constraint = if case % 2 == 0 {
                Constraint::point(FLANGE, DVec3::ZERO, frames[FLANGE].translation)
            } else {
                Constraint::pose(LINK7, frames[LINK7])
            };
            let plain = solve_ok(&robot, &[constraint], &start, &IkOptions::default());
            let nearby = solve_ok(&robot, &[constraint], &start, &nearby_options);
            assert!(
                distance(&nearby.q) <= distance(&plain.q) + 1e-9,
                "case {case}"
            );
            nearby_total += distance(&nearby.q);
            plain_total += distance(&plain.q);
        }
        assert!(
            nearby_total < plain_total,
            "{nearby_total} vs {plain_total}"
        );
    }
}
