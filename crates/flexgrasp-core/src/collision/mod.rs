//! Collision checking for motion planning: a [`CollisionWorld`] built once from a resolved
//! [`Scene`], answering "is configuration `q` of the active robot free?"
//! in a few microseconds, for single configurations, straight joint-space edges and paths.
//!
//! **Bodies.** The active robot's links are their convex collision shapes
//! ([`RobotGeometry`]); the gripper's body, fingers and pads ([`Gripper::shapes`]) sit on its mount
//! link (the flange). Obstacles are parry3d primitives (box, ball, cylinder, half-space) or meshes:
//! a closed convex mesh becomes its convex polyhedron, any other a triangle mesh (its surface;
//! a body that is wholly inside a non-convex closed mesh is not detected, edges are sampled
//! finely enough to catch it entering). Movable objects are their convex hull against the arm, the
//! obstacles and each other, and their exact triangle mesh against the gripper, where contacts
//! matter. Other robots of the scene stand still at their configuration and are obstacles.
//!
//! **Pairs** ([`PairFilter`]): robot self-collision (minus the geometry's ignored pairs; the
//! gripper against every link not rigidly fixed to its mount), robot–obstacle, robot–object,
//! robot–robot, and, for the held object, object–obstacle and object–object (off while
//! stacking). Links that no joint moves (the base) are never tested against the static world:
//! their verdict cannot change, and a base standing on its floor or table touches it by design.
//! [`CollisionWorld::allow_touch`] lets two groups touch (the fingers and the object they close on;
//! the gripper and the held object are always allowed).
//!
//! **Forbidden faces** of every object are collision zones for the whole gripper at every stage:
//! any gripper shape within the padding of a red face collides ("pad left vs forbidden face 123
//! of bottle"), whatever touches are allowed (unless [`PairFilter::forbidden_faces`] is off).
//!
//! **Padding.** Every body has a padding (m); two bodies collide when they are closer than the
//! sum of theirs. The robot's bodies (links, gripper, held object) get the scene's padding;
//! obstacles and objects add their own (none by default). Pairs within the robot use
//! [`CollisionOptions::self_padding`] instead (default 0: the link shapes already carry margins).
//!
//! **Grasping.** [`CollisionWorld::attach_at`] fixes an object to the TCP: it moves with the
//! gripper from then on (and the gripper's verdict on its forbidden faces is computed once, since
//! it no longer changes); [`CollisionWorld::detach_at`] leaves it where the gripper put it, a
//! static body again (an obstacle for the robot and for the next held object).
//!
//! **Speed.** Per check: forward kinematics, one pose per shape, a bounding-sphere test per pair
//! (against a precomputed AABB for static bodies, a plane test for half-spaces), and the exact
//! parry3d query (GJK, or a BVH walk for meshes) only for pairs that pass. The pair lists are
//! rebuilt whenever something changes (attach, filter, padding, …), never during a check.
//! [`CollisionWorld::collision_checks`] counts configuration checks for the planners' statistics.
//!
//! **Edges** are sampled at a joint-space resolution (max-norm, default
//! [`DEFAULT_EDGE_RESOLUTION_RAD`]) in bisection order — midpoint first, then the quarter
//! points, … — so that a collision in the middle of an edge is found after few checks.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::fmt;

use glam::{DAffine3, Mat3, Vec3};
use parry3d::math::Pose as ParryPose;
use thiserror::Error;

use crate::gripper::{Gripper, GripperPart};
use crate::math::Pose;
use crate::robot::geometry::{RobotGeometry, parry_pose};
use crate::robot::{RobotError, RobotModel, affine_from_pose, pose_from_affine};
use crate::scene::{ResolvedScene, RobotModelRef, Scene, SceneRobot};

mod bodies;
mod narrow;
#[cfg(test)]
mod tests;

use bodies::{
    Mover, ObjectBody, StaticBody, mover, object_body, obstacle_body, other_robot_bodies,
};
use narrow::{Bound, boxes_overlap, mesh_within, static_within, within};

/// The default joint-space resolution (rad, max-norm) of edge checks.
pub const DEFAULT_EDGE_RESOLUTION_RAD: f64 = 0.02;

/// The finest edge resolution (rad) and displacement step (m) a world accepts: finer ones make
/// a single edge check take minutes (a 6 rad edge at 1e-7 rad is 60 million checks), longer
/// than any planning budget, which is only looked at between checks of whole edges.
pub const MIN_EDGE_STEP: f64 = 1e-4;

/// How far (rad or m) a joint value may lie outside its limits and still count as within them.
pub const JOINT_LIMIT_TOLERANCE: f64 = 1e-9;

/// Which kinds of pairs are checked. All on by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PairFilter {
    /// Links against links, the gripper against links, the held object against links.
    pub robot_self: bool,
    /// Links and gripper against obstacles.
    pub robot_obstacle: bool,
    /// Links and gripper against the objects that are not held.
    pub robot_object: bool,
    /// The robot against the other robots of the scene.
    pub robot_robot: bool,
    /// The held object against obstacles.
    pub object_obstacle: bool,
    /// The held object against the other objects (off while stacking).
    pub object_object: bool,
    /// The gripper against the forbidden faces of every object.
    pub forbidden_faces: bool,
}

impl PairFilter {
    /// Every pair checked.
    pub const ALL: PairFilter = PairFilter {
        robot_self: true,
        robot_obstacle: true,
        robot_object: true,
        robot_robot: true,
        object_obstacle: true,
        object_object: true,
        forbidden_faces: true,
    };
}

impl Default for PairFilter {
    fn default() -> Self {
        Self::ALL
    }
}

/// Settings of a [`CollisionWorld`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionOptions {
    /// Which pairs are checked.
    pub filter: PairFilter,
    /// Padding (m) between two bodies of the robot (links, gripper, held object).
    pub self_padding: f64,
    /// Joint-space resolution (rad, max-norm) of [`CollisionWorld::check_path`].
    pub edge_resolution: f64,
    /// Whether configurations outside the joint limits are refused (as invalid).
    pub check_joint_limits: bool,
    /// Conservative edges: when set, edge samples are also close enough that no point of the
    /// robot (gripper and held object included) moves more than this (m) between two of them,
    /// by a bound from the joints' reach. With a padding of at least half of it, a path whose
    /// samples are all free never lets the unpadded bodies touch an obstacle between samples,
    /// however thin it is. `None` (the default): the joint-space resolution alone.
    pub max_step_m: Option<f64>,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        Self {
            filter: PairFilter::ALL,
            self_padding: 0.0,
            edge_resolution: DEFAULT_EDGE_RESOLUTION_RAD,
            check_joint_limits: true,
            max_step_m: None,
        }
    }
}

/// The kind of a colliding pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PairKind {
    /// Two bodies of the robot (links, gripper).
    SelfCollision,
    /// The robot and an obstacle.
    RobotObstacle,
    /// The robot and an object (one not held, or the held one against a link).
    RobotObject,
    /// The robot and another robot.
    RobotRobot,
    /// The held object and an obstacle.
    ObjectObstacle,
    /// The held object and another object.
    ObjectObject,
    /// The gripper and a forbidden face.
    ForbiddenFace,
}

/// One body (or part of one) a collision names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// A link of the active robot, by index in [`RobotModel::links`].
    Link(usize),
    /// A shape of the active robot's gripper.
    Gripper {
        /// Which part.
        part: GripperPart,
    },
    /// A scene obstacle, by index.
    Obstacle(usize),
    /// A scene object, by index.
    Object(usize),
    /// A forbidden face of an object.
    ForbiddenFace {
        /// The object's index.
        object: usize,
        /// The face, as an index into the object's mesh.
        face: usize,
    },
    /// A link (or the gripper, on its mount link) of another robot.
    OtherRobot {
        /// The robot's index in the world's robot list.
        robot: usize,
        /// The link's index.
        link: usize,
    },
}

/// A group of bodies, for allowed touches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    /// One link of the active robot.
    Link(usize),
    /// The whole gripper of the active robot.
    Gripper,
    /// One obstacle.
    Obstacle(usize),
    /// One object.
    Object(usize),
    /// Another robot (all its bodies).
    OtherRobot(usize),
}

/// A colliding pair, with the bodies' names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Collision {
    /// What kind of pair.
    pub kind: PairKind,
    /// The first body (always a robot body or the held object).
    pub a: Body,
    /// The second body.
    pub b: Body,
    /// The first body's name (`link4`, `pad left`, `bottle`).
    pub a_name: String,
    /// The second body's name (`wall`, `forbidden face 123 of bottle`).
    pub b_name: String,
}

impl fmt::Display for Collision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} vs {}", self.a_name, self.b_name)
    }
}

/// Why a configuration could not be checked.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigurationError {
    /// Wrong length or a non-finite value.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// A value outside its joint's limits.
    #[error("joint value {variable} is {value}, outside its limits [{lower}, {upper}]")]
    OutsideLimits {
        /// The configuration variable.
        variable: usize,
        /// Its value.
        value: f64,
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
}

/// The verdict on one configuration: free when nothing collides and the configuration is valid.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CollisionReport {
    /// The colliding pairs found (the first one only, from [`CollisionWorld::check`]).
    pub collisions: Vec<Collision>,
    /// Set when the configuration could not be checked (it then counts as not free).
    pub invalid: Option<ConfigurationError>,
}

impl CollisionReport {
    /// Whether the configuration is valid and collides with nothing.
    pub fn is_free(&self) -> bool {
        self.invalid.is_none() && self.collisions.is_empty()
    }

    /// The first colliding pair, if any.
    pub fn first(&self) -> Option<&Collision> {
        self.collisions.first()
    }
}

impl fmt::Display for CollisionReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(invalid) = &self.invalid {
            return write!(f, "invalid configuration: {invalid}");
        }
        if self.collisions.is_empty() {
            return f.write_str("free");
        }
        let pairs: Vec<String> = self.collisions.iter().map(ToString::to_string).collect();
        f.write_str(&pairs.join(", "))
    }
}

/// Where a straight edge first collides: at `q = a + t (b − a)`.
#[derive(Debug, Clone, PartialEq)]
pub struct EdgeCollision {
    /// The fraction along the edge, in [0, 1].
    pub t: f64,
    /// The configuration there.
    pub q: Vec<f64>,
    /// What collides there.
    pub report: CollisionReport,
}

impl fmt::Display for EdgeCollision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at t = {:.4}: {}", self.t, self.report)
    }
}

/// Where a path first collides: on segment `segment` (from waypoint `segment` to the next), at
/// fraction `t` of it.
#[derive(Debug, Clone, PartialEq)]
pub struct PathCollision {
    /// The segment's index (its first waypoint).
    pub segment: usize,
    /// The fraction along the segment, in [0, 1].
    pub t: f64,
    /// The configuration there.
    pub q: Vec<f64>,
    /// What collides there.
    pub report: CollisionReport,
}

impl fmt::Display for PathCollision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "segment {} at t = {:.4}: {}",
            self.segment, self.t, self.report
        )
    }
}

/// Why a collision world could not be built or changed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CollisionError {
    /// The scene has no robot, or the active index is out of range.
    #[error("no robot {index}: the world has {robots}")]
    NoSuchRobot {
        /// The index asked for.
        index: usize,
        /// How many robots there are.
        robots: usize,
    },
    /// A robot of the scene cannot be built in the core.
    #[error("robot '{robot}': {detail}")]
    Robot {
        /// The robot's name.
        robot: String,
        /// What is wrong.
        detail: String,
    },
    /// An object index is out of range.
    #[error("no object {index}: the scene has {objects}")]
    NoSuchObject {
        /// The index asked for.
        index: usize,
        /// How many objects there are.
        objects: usize,
    },
    /// An obstacle index is out of range.
    #[error("no obstacle {index}: the scene has {obstacles}")]
    NoSuchObstacle {
        /// The index asked for.
        index: usize,
        /// How many obstacles there are.
        obstacles: usize,
    },
    /// The resolved scene's mesh lists do not match its bodies.
    #[error("the resolved scene has {meshes} meshes for {bodies} {what}")]
    MeshCount {
        /// "obstacles" or "objects".
        what: &'static str,
        /// Meshes given.
        meshes: usize,
        /// Bodies in the scene.
        bodies: usize,
    },
    /// A body's shape cannot be used for queries.
    #[error("body '{body}': {detail}")]
    Shape {
        /// The body's name.
        body: String,
        /// What is wrong.
        detail: String,
    },
    /// The active robot has no gripper.
    #[error("the robot has no gripper")]
    NoGripper,
    /// The gripper has no such mode.
    #[error("the gripper has no mode {mode} (it has {modes})")]
    NoSuchMode {
        /// The mode asked for.
        mode: usize,
        /// How many modes there are.
        modes: usize,
    },
    /// An object is already held.
    #[error("object '{0}' is already held: detach it first")]
    AlreadyHolding(String),
    /// Nothing is held.
    #[error("no object is held")]
    NotHolding,
    /// A padding or resolution is negative or not finite.
    #[error("{what} must be a non-negative finite number, got {value}")]
    BadValue {
        /// What was set.
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A resolution or step is so fine that one edge check would take minutes.
    #[error(
        "{what} {value} is too fine: it must be at least {min} (one edge check would take minutes)"
    )]
    TooFine {
        /// What was set.
        what: &'static str,
        /// The value given.
        value: f64,
        /// The finest accepted.
        min: f64,
    },
    /// The configuration given is unusable.
    #[error(transparent)]
    Configuration(#[from] ConfigurationError),
}

/// A robot as the collision world needs it: kinematics (with its base pose), link geometry, an
/// optional gripper on its mount link, and the configuration it stands still at when it is not
/// the active robot.
#[derive(Debug, Clone)]
pub struct CollisionRobot {
    /// Name, for reports of other robots ("kuka/link3").
    pub name: String,
    /// Kinematics, with `world_from_base` set.
    pub model: RobotModel,
    /// Link shapes and ignored pairs.
    pub geometry: RobotGeometry,
    /// The gripper, if any.
    pub gripper: Option<Gripper>,
    /// The link the gripper is mounted on (its frame is the gripper's flange frame).
    pub mount_link: usize,
    /// Where the robot stands when it is not the active one (its home by default).
    pub configuration: Vec<f64>,
}

impl CollisionRobot {
    /// A robot with its gripper on the link called `flange`, or on the last link when there is
    /// none; standing still at its home.
    pub fn new(
        name: impl Into<String>,
        model: RobotModel,
        geometry: RobotGeometry,
        gripper: Option<Gripper>,
    ) -> Self {
        let mount_link = model
            .link_index("flange")
            .unwrap_or(model.links().len().saturating_sub(1));
        let configuration = model.home().to_vec();
        Self {
            name: name.into(),
            model,
            geometry,
            gripper,
            mount_link,
            configuration,
        }
    }

    /// A robot of a scene from a model and geometry the caller loaded (a URDF): the scene's base
    /// pose, home and built-in gripper are applied.
    pub fn from_scene_robot(
        robot: &SceneRobot,
        model: RobotModel,
        geometry: RobotGeometry,
    ) -> Result<Self, CollisionError> {
        let fail = |detail: String| CollisionError::Robot {
            robot: robot.name.clone(),
            detail,
        };
        let mut model = model.with_world_from_base(affine_from_pose(&robot.base));
        if let Some(home) = &robot.home {
            model = model.with_home(home).map_err(|e| fail(e.to_string()))?;
        }
        let gripper = match &robot.gripper {
            Some(name) => Some(
                Gripper::builtin(name).ok_or_else(|| fail(format!("unknown gripper '{name}'")))?,
            ),
            None => None,
        };
        if geometry.links.len() != model.links().len() {
            return Err(fail(format!(
                "the geometry has {} links, the model {}",
                geometry.links.len(),
                model.links().len()
            )));
        }
        Ok(Self::new(robot.name.clone(), model, geometry, gripper))
    }

    /// Robot `index` of `resolved`: a built-in model, or a URDF robot that
    /// [`ResolvedScene::load_urdf_robots`] has read.
    ///
    /// A URDF names no link pairs to skip in self-collision checks beyond adjacent ones (that is
    /// an SRDF's job), and rough collision shapes often overlap a link two joints away. As
    /// MoveIt's setup assistant does by default, link pairs already in contact at the robot's
    /// home are skipped too (at home they would make every check fail).
    pub fn from_resolved(resolved: &ResolvedScene, index: usize) -> Result<Self, CollisionError> {
        let (Some(robot), Some(Some((model, geometry)))) = (
            resolved.scene.robots.get(index),
            resolved.robot_models.get(index),
        ) else {
            return Self::from_scene(&resolved.scene, index);
        };
        let mut loaded = Self::from_scene_robot(robot, model.clone(), geometry.clone())?;
        let home = loaded.model.home().to_vec();
        let alone = CollisionWorld::new(
            resolved,
            vec![loaded.clone()],
            0,
            CollisionOptions::default(),
        )?;
        for collision in alone.check_all(&home).collisions {
            if let (PairKind::SelfCollision, Body::Link(a), Body::Link(b)) =
                (collision.kind, collision.a, collision.b)
            {
                loaded.geometry.ignore_pair(a, b);
            }
        }
        Ok(loaded)
    }

    /// Robot `index` of `scene`, for built-in models (URDF robots: see
    /// [`CollisionRobot::from_resolved`]).
    pub fn from_scene(scene: &Scene, index: usize) -> Result<Self, CollisionError> {
        let robot = scene.robots.get(index).ok_or(CollisionError::NoSuchRobot {
            index,
            robots: scene.robots.len(),
        })?;
        match &robot.model {
            RobotModelRef::Builtin(name) => {
                let model = crate::robot::builtin(name).ok_or_else(|| CollisionError::Robot {
                    robot: robot.name.clone(),
                    detail: format!("unknown built-in robot '{name}'"),
                })?;
                let geometry = match name.as_str() {
                    crate::robot::iiwa14::NAME => crate::robot::iiwa14::geometry(),
                    _ => RobotGeometry::empty(model.links().len()),
                };
                Self::from_scene_robot(robot, model, geometry)
            }
            RobotModelRef::Urdf(file) => Err(CollisionError::Robot {
                robot: robot.name.clone(),
                detail: format!(
                    "its URDF '{file}' was not read (this program takes built-in robots only)"
                ),
            }),
        }
    }
}
/// What a static pair tests the mover against.
#[derive(Debug, Clone, Copy)]
enum Target {
    Obstacle(usize),
    ObjectHull(usize),
    /// The hull first, then the exact mesh.
    ObjectExact(usize),
    Forbidden(usize),
}

#[derive(Debug, Clone, Copy)]
struct SelfPair {
    a: usize,
    b: usize,
    margin: f32,
    kind: PairKind,
}

#[derive(Debug, Clone, Copy)]
struct StaticPair {
    mover: usize,
    target: Target,
    margin: f32,
    kind: PairKind,
}

/// What the checks run: rebuilt on every change.
#[derive(Debug, Clone, Default)]
struct Plan {
    movers: Vec<Mover>,
    self_pairs: Vec<SelfPair>,
    static_pairs: Vec<StaticPair>,
    /// Collisions that do not depend on the configuration (the held object's forbidden faces
    /// under the gripper).
    constant: Vec<Collision>,
    /// Per configuration variable: how far (m) any point of a moving body can be from the
    /// joint (its displacement per radian bound; 1 for prismatic joints).
    reach_m: Vec<f64>,
}

/// Buffers reused by every check.
#[derive(Debug, Clone, Default)]
struct Scratch {
    frames: Vec<DAffine3>,
    link_poses: Vec<ParryPose>,
    poses: Vec<ParryPose>,
    centers: Vec<Vec3>,
    axes: Vec<Mat3>,
}

/// A hit found by a check, resolved into a [`Collision`] only for reports.
#[derive(Debug, Clone, Copy)]
enum Hit {
    Constant(usize),
    SelfPair(usize),
    Static { pair: usize, face: Option<usize> },
}

/// The held object: which, and where in the TCP frame.
#[derive(Debug, Clone, Copy)]
struct Held {
    object: usize,
    tcp_from_object: DAffine3,
}

/// The collision world of one active robot (see the module documentation). Checks take `&self`
/// (a check counter and scratch buffers live in cells, so it is not `Sync`); clone it to check
/// from several places at once.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    robot: CollisionRobot,
    link_movers: Vec<Mover>,
    gripper_movers: Vec<Mover>,
    gripper_mode: usize,
    gripper_travels: Vec<f64>,
    /// Links rigidly fixed to the mount link (the gripper and held object are not checked
    /// against them).
    mount_group: Vec<usize>,
    obstacles: Vec<StaticBody>,
    scene_obstacles: usize,
    objects: Vec<ObjectBody>,
    held: Option<Held>,
    allowed: Vec<(Group, Group)>,
    padding: f64,
    options: CollisionOptions,
    plan: Plan,
    scratch: RefCell<Scratch>,
    checks: Cell<u64>,
}

impl CollisionWorld {
    /// The world of `resolved` with its robots ([`CollisionRobot::from_resolved`]); the first
    /// robot is the active one.
    pub fn from_scene(
        resolved: &ResolvedScene,
        options: CollisionOptions,
    ) -> Result<Self, CollisionError> {
        let robots = (0..resolved.scene.robots.len())
            .map(|i| CollisionRobot::from_resolved(resolved, i))
            .collect::<Result<Vec<_>, _>>()?;
        Self::new(resolved, robots, 0, options)
    }

    /// The world of `resolved` with `robots` (one per scene robot, or any others), robot
    /// `active` moving and the rest standing still at their configuration.
    pub fn new(
        resolved: &ResolvedScene,
        mut robots: Vec<CollisionRobot>,
        active: usize,
        options: CollisionOptions,
    ) -> Result<Self, CollisionError> {
        let scene = &resolved.scene;
        check_value("edge resolution", options.edge_resolution)?;
        check_value("self padding", options.self_padding)?;
        check_value("padding", scene.padding)?;
        if options.edge_resolution <= 0.0 {
            return Err(CollisionError::BadValue {
                what: "edge resolution",
                value: options.edge_resolution,
            });
        }
        if options.edge_resolution < MIN_EDGE_STEP {
            return Err(CollisionError::TooFine {
                what: "edge resolution (rad)",
                value: options.edge_resolution,
                min: MIN_EDGE_STEP,
            });
        }
        if let Some(step) = options.max_step_m {
            check_value("max step", step)?;
            if step < MIN_EDGE_STEP {
                return Err(CollisionError::TooFine {
                    what: "max step (m)",
                    value: step,
                    min: MIN_EDGE_STEP,
                });
            }
        }
        if active >= robots.len() {
            return Err(CollisionError::NoSuchRobot {
                index: active,
                robots: robots.len(),
            });
        }
        for (what, meshes, bodies) in [
            (
                "obstacles",
                resolved.obstacle_meshes.len(),
                scene.obstacles.len(),
            ),
            ("objects", resolved.object_meshes.len(), scene.objects.len()),
        ] {
            if meshes != bodies {
                return Err(CollisionError::MeshCount {
                    what,
                    meshes,
                    bodies,
                });
            }
        }
        let mut obstacles = Vec::with_capacity(scene.obstacles.len());
        for (i, (body, mesh)) in scene
            .obstacles
            .iter()
            .zip(&resolved.obstacle_meshes)
            .enumerate()
        {
            obstacles.push(obstacle_body(i, body, mesh.as_ref())?);
        }
        let scene_obstacles = obstacles.len();
        let robot = robots.remove(active);
        for (k, other) in robots.iter().enumerate() {
            obstacles.extend(other_robot_bodies(k, other)?);
        }
        let objects = scene
            .objects
            .iter()
            .zip(&resolved.object_meshes)
            .map(|(body, mesh)| object_body(body, mesh))
            .collect::<Result<Vec<_>, _>>()?;

        let model = &robot.model;
        let moves = |link: usize| {
            model
                .chain_joints(link)
                .iter()
                .any(|&j| model.joints()[j].kind.is_moving())
        };
        let mut link_movers = Vec::new();
        for (link, shapes) in robot.geometry.links.iter().enumerate() {
            for shape in &shapes.collision {
                let Some((link_from_parry, parry)) = shape.parry() else {
                    continue;
                };
                link_movers.push(mover(
                    model.links()[link].name.clone(),
                    Body::Link(link),
                    Group::Link(link),
                    link,
                    *link_from_parry,
                    parry.clone(),
                    moves(link),
                ));
            }
        }
        // Links rigidly fixed to the mount link: walk fixed joints up and down from it.
        let mut mount_group = vec![robot.mount_link];
        loop {
            let before = mount_group.len();
            for joint in model.joints() {
                if joint.kind.is_moving() {
                    continue;
                }
                let (p, c) = (joint.parent, joint.child);
                if mount_group.contains(&p) && !mount_group.contains(&c) {
                    mount_group.push(c);
                } else if mount_group.contains(&c) && !mount_group.contains(&p) {
                    mount_group.push(p);
                }
            }
            if mount_group.len() == before {
                break;
            }
        }
        let mut world = Self {
            padding: scene.padding,
            link_movers,
            gripper_movers: Vec::new(),
            gripper_mode: 0,
            gripper_travels: Vec::new(),
            mount_group,
            obstacles,
            scene_obstacles,
            objects,
            held: None,
            allowed: Vec::new(),
            options,
            plan: Plan::default(),
            scratch: RefCell::new(Scratch::default()),
            checks: Cell::new(0),
            robot,
        };
        world.build_gripper_movers();
        world.rebuild();
        Ok(world)
    }

    /// The link the gripper is mounted on (its frame is the flange).
    pub fn mount_link(&self) -> usize {
        self.robot.mount_link
    }

    /// Object `object`'s exact triangle mesh as the world holds it, when it is not convex (a
    /// convex object is held as its hull).
    pub fn object_trimesh(&self, object: usize) -> Option<&parry3d::shape::TriMesh> {
        self.objects.get(object)?.exact.as_ref()?.as_trimesh()
    }

    /// The active robot's kinematics.
    pub fn robot(&self) -> &RobotModel {
        &self.robot.model
    }

    /// The active robot's gripper.
    pub fn gripper(&self) -> Option<&Gripper> {
        self.robot.gripper.as_ref()
    }

    /// The gripper's current mode and finger travels.
    pub fn gripper_state(&self) -> (usize, &[f64]) {
        (self.gripper_mode, &self.gripper_travels)
    }

    /// The settings.
    pub fn options(&self) -> &CollisionOptions {
        &self.options
    }

    /// Which pairs are checked.
    pub fn filter(&self) -> PairFilter {
        self.options.filter
    }

    /// Changes which pairs are checked.
    pub fn set_filter(&mut self, filter: PairFilter) {
        self.options.filter = filter;
        self.rebuild();
    }

    /// The robot's padding (m).
    pub fn padding(&self) -> f64 {
        self.padding
    }

    /// Sets the robot's padding (m): the clearance its links, gripper and held object keep from
    /// everything else.
    pub fn set_padding(&mut self, padding: f64) -> Result<(), CollisionError> {
        check_value("padding", padding)?;
        self.padding = padding;
        self.rebuild();
        Ok(())
    }

    /// Sets the padding (m) between bodies of the robot.
    pub fn set_self_padding(&mut self, padding: f64) -> Result<(), CollisionError> {
        check_value("self padding", padding)?;
        self.options.self_padding = padding;
        self.rebuild();
        Ok(())
    }

    /// Sets the own padding (m) of scene obstacle `index`.
    pub fn set_obstacle_padding(
        &mut self,
        index: usize,
        padding: f64,
    ) -> Result<(), CollisionError> {
        check_value("padding", padding)?;
        if index >= self.scene_obstacles {
            return Err(CollisionError::NoSuchObstacle {
                index,
                obstacles: self.scene_obstacles,
            });
        }
        self.obstacles[index].padding = padding as f32;
        self.rebuild();
        Ok(())
    }

    /// Sets the own padding (m) of object `index`.
    pub fn set_object_padding(&mut self, index: usize, padding: f64) -> Result<(), CollisionError> {
        check_value("padding", padding)?;
        self.object_mut(index)?.padding = padding as f32;
        self.rebuild();
        Ok(())
    }

    /// Sets the gripper's mode and finger travels (m from open, as [`Gripper::close`] gives them
    /// in [`crate::gripper::Closure::travels`]).
    pub fn set_gripper(&mut self, mode: usize, travels: &[f64]) -> Result<(), CollisionError> {
        let gripper = self
            .robot
            .gripper
            .as_ref()
            .ok_or(CollisionError::NoGripper)?;
        if mode >= gripper.mode_count() {
            return Err(CollisionError::NoSuchMode {
                mode,
                modes: gripper.mode_count(),
            });
        }
        self.gripper_mode = mode;
        self.gripper_travels = travels.to_vec();
        self.build_gripper_movers();
        self.rebuild();
        Ok(())
    }

    /// Lets `a` and `b` touch (either order): their pair is no longer checked. Forbidden faces
    /// still count.
    pub fn allow_touch(&mut self, a: Group, b: Group) {
        if !self.is_allowed(a, b) {
            self.allowed.push((a, b));
            self.rebuild();
        }
    }

    /// Undoes [`CollisionWorld::allow_touch`].
    pub fn disallow_touch(&mut self, a: Group, b: Group) {
        self.allowed
            .retain(|&(x, y)| !((x == a && y == b) || (x == b && y == a)));
        self.rebuild();
    }

    /// Forgets every allowed touch (the gripper and the held object stay allowed).
    pub fn clear_allowed_touches(&mut self) {
        self.allowed.clear();
        self.rebuild();
    }

    /// Whether `a` and `b` may touch.
    pub fn is_allowed(&self, a: Group, b: Group) -> bool {
        let held = self.held.map(|h| Group::Object(h.object));
        let gripper_and_held = |x: Group, y: Group| x == Group::Gripper && Some(y) == held;
        gripper_and_held(a, b)
            || gripper_and_held(b, a)
            || self
                .allowed
                .iter()
                .any(|&(x, y)| (x == a && y == b) || (x == b && y == a))
    }

    /// The TCP frame at `q` (the mount link's frame when there is no gripper).
    pub fn world_from_tcp(&self, q: &[f64]) -> Result<DAffine3, ConfigurationError> {
        let mount = self.robot.model.world_from_link(q, self.robot.mount_link)?;
        Ok(match &self.robot.gripper {
            Some(gripper) => gripper.world_from_tcp(&mount),
            None => mount,
        })
    }

    /// Attaches object `index` to the gripper at `tcp_from_object` (where it sits in the TCP
    /// frame): from now on it moves with the gripper.
    pub fn attach(
        &mut self,
        index: usize,
        tcp_from_object: DAffine3,
    ) -> Result<(), CollisionError> {
        self.object_mut(index)?;
        if let Some(held) = self.held {
            return Err(CollisionError::AlreadyHolding(
                self.objects[held.object].name.clone(),
            ));
        }
        self.held = Some(Held {
            object: index,
            tcp_from_object,
        });
        self.rebuild();
        Ok(())
    }

    /// Attaches object `index` where it is now, relative to the gripper at `q` (the grasp);
    /// returns `tcp_from_object`.
    pub fn attach_at(&mut self, index: usize, q: &[f64]) -> Result<DAffine3, CollisionError> {
        let world_from_tcp = self.world_from_tcp(q)?;
        let world_from_object = self.object_mut(index)?.world_from_object;
        let tcp_from_object = world_from_tcp.inverse() * world_from_object;
        self.attach(index, tcp_from_object)?;
        Ok(tcp_from_object)
    }

    /// Leaves the held object where the gripper holds it at `q` (the placement): it becomes a
    /// static body again. Returns its new pose.
    pub fn detach_at(&mut self, q: &[f64]) -> Result<Pose, CollisionError> {
        let held = self.held.ok_or(CollisionError::NotHolding)?;
        let world_from_object = self.world_from_tcp(q)? * held.tcp_from_object;
        self.held = None;
        self.place_object(held.object, world_from_object);
        self.rebuild();
        Ok(pose_from_affine(&world_from_object))
    }

    /// The held object and where it sits in the TCP frame.
    pub fn held(&self) -> Option<(usize, DAffine3)> {
        self.held.map(|h| (h.object, h.tcp_from_object))
    }

    /// Where object `index` is (the pose it was left at, for a held object).
    pub fn object_pose(&self, index: usize) -> Option<Pose> {
        self.objects
            .get(index)
            .map(|o| pose_from_affine(&o.world_from_object))
    }

    /// Moves object `index` (not while it is held).
    pub fn set_object_pose(&mut self, index: usize, pose: Pose) -> Result<(), CollisionError> {
        self.object_mut(index)?;
        if self.held.is_some_and(|h| h.object == index) {
            return Err(CollisionError::AlreadyHolding(
                self.objects[index].name.clone(),
            ));
        }
        self.place_object(index, affine_from_pose(&pose));
        self.rebuild();
        Ok(())
    }

    /// The name of a body as reports give it.
    pub fn body_name(&self, body: Body) -> String {
        match body {
            Body::Link(link) => self
                .robot
                .model
                .links()
                .get(link)
                .map_or_else(|| format!("link {link}"), |l| l.name.clone()),
            Body::Gripper { part } => self.part_name(part),
            Body::Obstacle(i) => self
                .obstacles
                .get(i)
                .map_or_else(|| format!("obstacle {i}"), |o| o.name.clone()),
            Body::Object(i) => self.object_name(i),
            Body::ForbiddenFace { object, face } => {
                format!("forbidden face {face} of {}", self.object_name(object))
            }
            Body::OtherRobot { robot, link } => self
                .obstacles
                .iter()
                .find(|o| o.body == body)
                .map_or_else(|| format!("robot {robot} link {link}"), |o| o.name.clone()),
        }
    }

    /// The obstacle (name) that object `index`, put at `world_from_object`, would reach deepest
    /// into, and how deep (m), when deeper than `tolerance_m`: a goal that sinks the object into
    /// the table. The object's convex hull against each of the scene's obstacles and other
    /// robots; pairs parry cannot measure are skipped. `None` for an unknown object.
    pub fn sunk_into(
        &self,
        index: usize,
        world_from_object: &DAffine3,
        tolerance_m: f64,
    ) -> Option<(String, f64)> {
        let object = self.objects.get(index)?;
        let pose = parry_pose(world_from_object);
        let mut deepest: Option<(String, f64)> = None;
        for obstacle in &self.obstacles {
            let depth = if let narrow::Bound::Plane { normal, offset } = obstacle.bound {
                // A half-space: how far the hull's lowest point along its normal is below it.
                let Some(support) = object.hull.as_support_map() else {
                    continue;
                };
                let deepest = support.support_point(&pose, -normal);
                f64::from(offset - normal.dot(deepest))
            } else {
                let Ok(Some(contact)) = parry3d::query::contact(
                    &pose,
                    &*object.hull,
                    &obstacle.pose,
                    &*obstacle.shape,
                    0.0,
                ) else {
                    continue;
                };
                -f64::from(contact.dist)
            };
            if depth > tolerance_m && deepest.as_ref().is_none_or(|(_, d)| depth > *d) {
                deepest = Some((obstacle.name.clone(), depth));
            }
        }
        deepest
    }

    /// The distance (m) from `point` to the nearest static body: the scene's obstacles (planes
    /// included), other robots, and every object but `except` (the one being grasped). For
    /// ordering grasps by clearance; infinite when there is nothing.
    pub fn clearance_m(&self, point: glam::DVec3, except: Option<usize>) -> f64 {
        let p = point.as_vec3();
        let obstacles = self
            .obstacles
            .iter()
            .map(|o| o.shape.distance_to_point(&o.pose, p, true));
        let objects = self
            .objects
            .iter()
            .enumerate()
            .filter(|(i, _)| Some(*i) != except && self.held.is_none_or(|h| h.object != *i))
            .map(|(_, o)| o.hull.distance_to_point(&o.pose, p, true));
        obstacles
            .chain(objects)
            .map(f64::from)
            .fold(f64::INFINITY, f64::min)
    }

    /// How many configuration checks ran (including those of edges and paths).
    pub fn collision_checks(&self) -> u64 {
        self.checks.get()
    }

    /// Sets the check count back to 0.
    pub fn reset_collision_checks(&self) {
        self.checks.set(0);
    }

    /// Checks `q` and reports the first colliding pair found.
    pub fn check(&self, q: &[f64]) -> CollisionReport {
        self.report(q, false)
    }

    /// Checks `q` and reports every colliding pair (one face per gripper shape and object for
    /// forbidden faces).
    pub fn check_all(&self, q: &[f64]) -> CollisionReport {
        self.report(q, true)
    }

    /// Whether `q` is valid and collides with nothing (the fast path: no names are built).
    pub fn is_free(&self, q: &[f64]) -> bool {
        let mut free = true;
        let valid = self.evaluate(q, &mut |_| {
            free = false;
            false
        });
        valid.is_ok() && free
    }

    /// Checks the straight joint-space edge from `a` to `b`: both ends, then points at most
    /// `resolution` apart (max-norm, rad) in bisection order. Reports the first collision found
    /// (not necessarily the one nearest to `a`).
    pub fn check_edge(&self, a: &[f64], b: &[f64], resolution: f64) -> Result<(), EdgeCollision> {
        match self.first_edge_collision(a, b, resolution, true) {
            None => Ok(()),
            Some(t) => Err(self.edge_collision(a, b, t)),
        }
    }

    /// Whether the edge from `a` to `b` is free ([`CollisionWorld::check_edge`] without the
    /// report).
    pub fn is_edge_free(&self, a: &[f64], b: &[f64], resolution: f64) -> bool {
        self.first_edge_collision(a, b, resolution, true).is_none()
    }

    /// Whether the inside of the edge from `a` to `b` is free, its ends taken as already checked
    /// (the planners' edge test: they check every new configuration on its own first).
    pub fn is_edge_interior_free(&self, a: &[f64], b: &[f64], resolution: f64) -> bool {
        self.first_edge_collision(a, b, resolution, false).is_none()
    }

    /// Checks a path of waypoints at [`CollisionOptions::edge_resolution`]: every waypoint once,
    /// then the inside of every segment (each in bisection order). A colliding waypoint `k > 0`
    /// is reported as the end (`t = 1`) of segment `k − 1`.
    pub fn check_path<Q: AsRef<[f64]>>(&self, path: &[Q]) -> Result<(), PathCollision> {
        for (k, q) in path.iter().enumerate() {
            let q = q.as_ref();
            if !self.is_free(q) {
                // Waypoint k ends segment k - 1 (the first one starts segment 0).
                let (segment, t) = if k == 0 { (0, 0.0) } else { (k - 1, 1.0) };
                return Err(PathCollision {
                    segment,
                    t,
                    q: q.to_vec(),
                    report: self.check(q),
                });
            }
        }
        let resolution = self.options.edge_resolution;
        for (segment, pair) in path.windows(2).enumerate() {
            let (a, b) = (pair[0].as_ref(), pair[1].as_ref());
            if let Some(t) = self.first_edge_collision(a, b, resolution, false) {
                let EdgeCollision { t, q, report } = self.edge_collision(a, b, t);
                return Err(PathCollision {
                    segment,
                    t,
                    q,
                    report,
                });
            }
        }
        Ok(())
    }

    /// How many configurations an edge check from `a` to `b` tests, ends included.
    pub fn edge_samples(&self, a: &[f64], b: &[f64], resolution: f64) -> usize {
        self.edge_steps(a, b, resolution) + 1
    }

    /// Per configuration variable, the bound (m per rad, or 1 for prismatic joints) on how far
    /// any point of the robot moves when that variable changes ([`CollisionOptions::max_step_m`]).
    pub fn reach_m(&self) -> &[f64] {
        &self.plan.reach_m
    }

    /// Steps of an edge: the joint-space resolution, and the displacement bound if set.
    fn edge_steps(&self, a: &[f64], b: &[f64], resolution: f64) -> usize {
        let steps = edge_steps(a, b, resolution);
        match self.options.max_step_m {
            Some(step) if step.is_finite() && step > 0.0 => {
                let moved: f64 = a
                    .iter()
                    .zip(b)
                    .zip(&self.plan.reach_m)
                    .map(|((a, b), r)| (b - a).abs() * r)
                    .sum();
                if moved.is_finite() {
                    steps.max((moved / step).ceil() as usize)
                } else {
                    steps
                }
            }
            _ => steps,
        }
    }

    /// Upper bounds on the distance from each moving joint to any point of `movers` moved by
    /// it: the lengths of the joint origins down the chain, plus the body's bounding sphere.
    fn reach_bounds(&self, movers: &[Mover]) -> Vec<f64> {
        let model = &self.robot.model;
        let mut reach = vec![0.0f64; model.dof()];
        for m in movers {
            let chain = model.chain_joints(m.link);
            let body = f64::from(m.center_in_link.length() + m.radius);
            // Walking from the body up the chain, `below` sums the joint offsets passed.
            let mut below = body;
            for &j in chain.iter().rev() {
                let joint = &model.joints()[j];
                if let Some(v) = model.joint_variable(j) {
                    let r = match joint.kind {
                        crate::robot::JointKind::Prismatic => 1.0,
                        _ => below,
                    };
                    reach[v] = reach[v].max(r);
                }
                below += joint.parent_from_joint.translation.length();
            }
        }
        reach
    }

    // -----------------------------------------------------------------------------------------
    // Internals

    fn object_name(&self, index: usize) -> String {
        self.objects
            .get(index)
            .map_or_else(|| format!("object {index}"), |o| o.name.clone())
    }

    fn part_name(&self, part: GripperPart) -> String {
        let finger = |f: usize| {
            self.robot
                .gripper
                .as_ref()
                .and_then(|g| g.spec().modes.get(self.gripper_mode))
                .and_then(|m| m.fingers.get(f))
                .map_or_else(|| f.to_string(), |spec| spec.name.clone())
        };
        match part {
            GripperPart::Body => "gripper body".into(),
            GripperPart::Pad { finger: f } => format!("pad {}", finger(f)),
            GripperPart::Finger { finger: f } => format!("finger {}", finger(f)),
        }
    }

    fn object_mut(&mut self, index: usize) -> Result<&mut ObjectBody, CollisionError> {
        let objects = self.objects.len();
        self.objects
            .get_mut(index)
            .ok_or(CollisionError::NoSuchObject { index, objects })
    }

    fn place_object(&mut self, index: usize, world_from_object: DAffine3) {
        if let Some(object) = self.objects.get_mut(index) {
            object.world_from_object = world_from_object;
            object.pose = parry_pose(&world_from_object);
            object.bound = Bound::Aabb(object.hull.compute_aabb(&object.pose));
        }
    }

    /// The gripper's shapes on the mount link, at the current mode and travels.
    fn build_gripper_movers(&mut self) {
        let Some(gripper) = &self.robot.gripper else {
            self.gripper_movers.clear();
            return;
        };
        let mount_from_tcp = gripper.flange_from_tcp();
        let movers = gripper
            .shapes(self.gripper_mode, &self.gripper_travels)
            .into_iter()
            .filter_map(|shape| {
                let (shape_from_parry, parry) = shape.geometry.parry_shape()?;
                Some(mover(
                    self.part_name(shape.part),
                    Body::Gripper { part: shape.part },
                    Group::Gripper,
                    self.robot.mount_link,
                    parry_pose(&(mount_from_tcp * shape.tcp_from_shape)) * shape_from_parry,
                    parry,
                    true,
                ))
            })
            .collect();
        self.gripper_movers = movers;
    }

    /// Rebuilds the pair lists after a change.
    fn rebuild(&mut self) {
        let filter = self.options.filter;
        let robot_padding = self.padding as f32;
        let self_margin = self.options.self_padding as f32;
        let mut plan = Plan {
            movers: self.link_movers.clone(),
            ..Plan::default()
        };
        let first_gripper = plan.movers.len();
        plan.movers.extend(self.gripper_movers.iter().cloned());
        let held_mover = self.held.map(|held| {
            let object = &self.objects[held.object];
            let mount_from_tcp = self
                .robot
                .gripper
                .as_ref()
                .map_or(DAffine3::IDENTITY, Gripper::flange_from_tcp);
            plan.movers.push(mover(
                object.name.clone(),
                Body::Object(held.object),
                Group::Object(held.object),
                self.robot.mount_link,
                parry_pose(&(mount_from_tcp * held.tcp_from_object)),
                object.hull.clone(),
                true,
            ));
            (plan.movers.len() - 1, held)
        });

        // Within the robot.
        if filter.robot_self {
            for (a, b) in self.robot.geometry.checked_pairs() {
                for (i, mi) in plan.movers[..first_gripper].iter().enumerate() {
                    if mi.body != Body::Link(a) {
                        continue;
                    }
                    for (j, mj) in plan.movers[..first_gripper].iter().enumerate() {
                        if mj.body == Body::Link(b) {
                            plan.self_pairs.push(SelfPair {
                                a: i,
                                b: j,
                                margin: self_margin,
                                kind: PairKind::SelfCollision,
                            });
                        }
                    }
                }
            }
            for g in first_gripper..first_gripper + self.gripper_movers.len() {
                for (l, link_mover) in plan.movers[..first_gripper].iter().enumerate() {
                    let Body::Link(link) = link_mover.body else {
                        continue;
                    };
                    if !self.mount_group.contains(&link)
                        && !self.is_allowed(Group::Gripper, Group::Link(link))
                    {
                        plan.self_pairs.push(SelfPair {
                            a: g,
                            b: l,
                            margin: self_margin,
                            kind: PairKind::SelfCollision,
                        });
                    }
                }
            }
        }
        if let Some((h, held)) = held_mover
            && filter.robot_object
        {
            for (l, link_mover) in plan.movers[..first_gripper].iter().enumerate() {
                let Body::Link(link) = link_mover.body else {
                    continue;
                };
                if !self.mount_group.contains(&link)
                    && !self.is_allowed(Group::Object(held.object), Group::Link(link))
                {
                    plan.self_pairs.push(SelfPair {
                        a: h,
                        b: l,
                        margin: self_margin,
                        kind: PairKind::RobotObject,
                    });
                }
            }
        }

        // Against the static world.
        for (m, mover) in plan.movers.iter().enumerate() {
            if !mover.moves {
                continue;
            }
            let is_held = held_mover.is_some_and(|(h, _)| h == m);
            let own_padding = if is_held {
                robot_padding + held_mover.map_or(0.0, |(_, h)| self.objects[h.object].padding)
            } else {
                robot_padding
            };
            for (o, obstacle) in self.obstacles.iter().enumerate() {
                let other_robot = matches!(obstacle.body, Body::OtherRobot { .. });
                let (enabled, kind) = match (is_held, other_robot) {
                    (true, _) => (filter.object_obstacle, PairKind::ObjectObstacle),
                    (false, true) => (filter.robot_robot, PairKind::RobotRobot),
                    (false, false) => (filter.robot_obstacle, PairKind::RobotObstacle),
                };
                if enabled && !self.is_allowed(mover.group, obstacle.group) {
                    plan.static_pairs.push(StaticPair {
                        mover: m,
                        target: Target::Obstacle(o),
                        margin: own_padding + obstacle.padding,
                        kind,
                    });
                }
            }
            for (k, object) in self.objects.iter().enumerate() {
                if self.held.is_some_and(|h| h.object == k) {
                    continue;
                }
                let margin = own_padding + object.padding;
                let is_gripper = mover.group == Group::Gripper;
                if is_gripper && filter.forbidden_faces && object.forbidden.is_some() {
                    plan.static_pairs.push(StaticPair {
                        mover: m,
                        target: Target::Forbidden(k),
                        margin,
                        kind: PairKind::ForbiddenFace,
                    });
                }
                let (enabled, kind) = if is_held {
                    (filter.object_object, PairKind::ObjectObject)
                } else {
                    (filter.robot_object, PairKind::RobotObject)
                };
                if enabled && !self.is_allowed(mover.group, Group::Object(k)) {
                    let target = if is_gripper && object.exact.is_some() {
                        Target::ObjectExact(k)
                    } else {
                        Target::ObjectHull(k)
                    };
                    plan.static_pairs.push(StaticPair {
                        mover: m,
                        target,
                        margin,
                        kind,
                    });
                }
            }
        }

        // The held object's forbidden faces under the gripper: fixed while it is held.
        if let Some((h, held)) = held_mover
            && filter.forbidden_faces
            && let Some((forbidden, faces)) = &self.objects[held.object].forbidden
            && let Some(mesh) = forbidden.as_trimesh()
        {
            let object_pose = plan.movers[h].link_from_shape;
            let margin = robot_padding + self.objects[held.object].padding;
            for gripper_mover in
                &plan.movers[first_gripper..first_gripper + self.gripper_movers.len()]
            {
                if let Some(tri) = mesh_within(
                    mesh,
                    &object_pose,
                    gripper_mover.shape.as_ref(),
                    &gripper_mover.link_from_shape,
                    margin,
                ) {
                    let face = faces.get(tri as usize).copied().unwrap_or(tri as usize);
                    let b = Body::ForbiddenFace {
                        object: held.object,
                        face,
                    };
                    plan.constant.push(Collision {
                        kind: PairKind::ForbiddenFace,
                        a: gripper_mover.body,
                        b,
                        a_name: gripper_mover.name.clone(),
                        b_name: self.body_name(b),
                    });
                }
            }
        }
        plan.reach_m = self.reach_bounds(&plan.movers);
        self.plan = plan;
    }

    /// Checks that `q` can be evaluated.
    fn validate(&self, q: &[f64]) -> Result<(), ConfigurationError> {
        let model = &self.robot.model;
        model.check_configuration(q)?;
        if self.options.check_joint_limits && !model.within_limits(q, JOINT_LIMIT_TOLERANCE) {
            for (variable, &value) in q.iter().enumerate() {
                if let Some(limits) = model.variable_limits(variable)
                    && !limits.contains(value, JOINT_LIMIT_TOLERANCE)
                {
                    return Err(ConfigurationError::OutsideLimits {
                        variable,
                        value,
                        lower: limits.lower,
                        upper: limits.upper,
                    });
                }
            }
        }
        Ok(())
    }

    /// Runs every test of the plan at `q`, calling `on_hit` for each collision found until it
    /// returns `false`. Counts one check.
    fn evaluate(
        &self,
        q: &[f64],
        on_hit: &mut dyn FnMut(Hit) -> bool,
    ) -> Result<(), ConfigurationError> {
        self.checks.set(self.checks.get() + 1);
        self.validate(q)?;
        let mut owned = None;
        let mut borrowed = self.scratch.try_borrow_mut().ok();
        let scratch: &mut Scratch = match borrowed.as_deref_mut() {
            Some(scratch) => scratch,
            None => owned.insert(Scratch::default()),
        };
        let model = &self.robot.model;
        let links = model.links().len();
        scratch.frames.resize(links, DAffine3::IDENTITY);
        model.forward_kinematics_into(q, &mut scratch.frames)?;
        scratch.link_poses.clear();
        scratch
            .link_poses
            .extend(scratch.frames.iter().map(parry_pose));
        let plan = &self.plan;
        scratch.poses.clear();
        scratch.centers.clear();
        scratch.axes.clear();
        for mover in &plan.movers {
            let link_pose = &scratch.link_poses[mover.link];
            let pose = *link_pose * mover.link_from_shape;
            scratch.poses.push(pose);
            scratch
                .centers
                .push(link_pose.transform_point(mover.center_in_link));
            scratch.axes.push(Mat3::from_quat(pose.rotation));
        }
        let (poses, centers, axes) = (&scratch.poses, &scratch.centers, &scratch.axes);

        for k in 0..plan.constant.len() {
            if !on_hit(Hit::Constant(k)) {
                return Ok(());
            }
        }
        for (k, pair) in plan.self_pairs.iter().enumerate() {
            let (a, b) = (&plan.movers[pair.a], &plan.movers[pair.b]);
            let reach = a.radius + b.radius + pair.margin;
            if (centers[pair.a] - centers[pair.b]).length_squared() > reach * reach
                || !boxes_overlap(
                    centers[pair.a],
                    &axes[pair.a],
                    a.box_half + Vec3::splat(pair.margin),
                    centers[pair.b],
                    &axes[pair.b],
                    b.box_half,
                )
            {
                continue;
            }
            if within(
                &poses[pair.a],
                a.shape.as_ref(),
                &poses[pair.b],
                b.shape.as_ref(),
                pair.margin,
            ) && !on_hit(Hit::SelfPair(k))
            {
                return Ok(());
            }
        }
        for (k, pair) in plan.static_pairs.iter().enumerate() {
            let mover = &plan.movers[pair.mover];
            let (center, pose) = (centers[pair.mover], &poses[pair.mover]);
            let reach = mover.radius + pair.margin;
            let shape = mover.shape.as_ref();
            let hit = match pair.target {
                Target::Obstacle(o) => {
                    let obstacle = &self.obstacles[o];
                    obstacle.bound.reaches(center, reach)
                        && static_within(&obstacle.pose, &obstacle.shape, pose, shape, pair.margin)
                            .is_some()
                }
                Target::ObjectHull(i) | Target::ObjectExact(i) => {
                    let object = &self.objects[i];
                    object.bound.reaches(center, reach)
                        && static_within(&object.pose, &object.hull, pose, shape, pair.margin)
                            .is_some()
                        && match (&pair.target, &object.exact) {
                            (Target::ObjectExact(_), Some(exact)) => {
                                static_within(&object.pose, exact, pose, shape, pair.margin)
                                    .is_some()
                            }
                            _ => true,
                        }
                }
                Target::Forbidden(i) => {
                    let object = &self.objects[i];
                    if let Some((forbidden, faces)) = &object.forbidden
                        && object.bound.reaches(center, reach)
                        && let Some(tri) =
                            static_within(&object.pose, forbidden, pose, shape, pair.margin)
                    {
                        let face = faces.get(tri).copied().unwrap_or(tri);
                        if !on_hit(Hit::Static {
                            pair: k,
                            face: Some(face),
                        }) {
                            return Ok(());
                        }
                    }
                    false
                }
            };
            if hit
                && !on_hit(Hit::Static {
                    pair: k,
                    face: None,
                })
            {
                return Ok(());
            }
        }
        Ok(())
    }

    fn report(&self, q: &[f64], all: bool) -> CollisionReport {
        let mut hits = Vec::new();
        let result = self.evaluate(q, &mut |hit| {
            hits.push(hit);
            all
        });
        CollisionReport {
            collisions: hits.into_iter().map(|hit| self.collision(hit)).collect(),
            invalid: result.err(),
        }
    }

    fn collision(&self, hit: Hit) -> Collision {
        let plan = &self.plan;
        match hit {
            Hit::Constant(k) => plan.constant[k].clone(),
            Hit::SelfPair(k) => {
                let pair = plan.self_pairs[k];
                let (a, b) = (&plan.movers[pair.a], &plan.movers[pair.b]);
                Collision {
                    kind: pair.kind,
                    a: a.body,
                    b: b.body,
                    a_name: a.name.clone(),
                    b_name: b.name.clone(),
                }
            }
            Hit::Static { pair, face } => {
                let pair = plan.static_pairs[pair];
                let mover = &plan.movers[pair.mover];
                let b = match (pair.target, face) {
                    (Target::Obstacle(o), _) => self.obstacles[o].body,
                    (Target::Forbidden(object), Some(face)) => Body::ForbiddenFace { object, face },
                    (Target::ObjectHull(i) | Target::ObjectExact(i) | Target::Forbidden(i), _) => {
                        Body::Object(i)
                    }
                };
                Collision {
                    kind: pair.kind,
                    a: mover.body,
                    b,
                    a_name: mover.name.clone(),
                    b_name: self.body_name(b),
                }
            }
        }
    }

    /// The parameter of the first colliding sample of the edge (ends first when `ends`), in
    /// bisection order; `None` when the edge is free.
    fn first_edge_collision(
        &self,
        a: &[f64],
        b: &[f64],
        resolution: f64,
        ends: bool,
    ) -> Option<f64> {
        if a.len() != b.len() || !(resolution.is_finite() && resolution > 0.0) {
            return Some(0.0);
        }
        if ends {
            if !self.is_free(a) {
                return Some(0.0);
            }
            if !self.is_free(b) {
                return Some(1.0);
            }
        }
        let steps = self.edge_steps(a, b, resolution);
        if steps < 2 {
            return None;
        }
        let mut q = vec![0.0; a.len()];
        let mut queue = VecDeque::with_capacity(steps.min(1024));
        queue.push_back((0usize, steps));
        while let Some((lo, hi)) = queue.pop_front() {
            if hi - lo < 2 {
                continue;
            }
            let mid = lo + (hi - lo) / 2;
            let t = mid as f64 / steps as f64;
            interpolate(a, b, t, &mut q);
            if !self.is_free(&q) {
                return Some(t);
            }
            queue.push_back((lo, mid));
            queue.push_back((mid, hi));
        }
        None
    }

    fn edge_collision(&self, a: &[f64], b: &[f64], t: f64) -> EdgeCollision {
        let mut q = vec![0.0; a.len().min(b.len())];
        if a.len() == b.len() {
            interpolate(a, b, t, &mut q);
        } else {
            q = a.to_vec();
        }
        let mut report = self.check(&q);
        if a.len() != b.len() {
            report.invalid = Some(ConfigurationError::Robot(RobotError::ConfigurationLength {
                expected: a.len(),
                got: b.len(),
            }));
        }
        EdgeCollision { t, q, report }
    }
}
/// `a + t (b − a)` into `q`.
fn interpolate(a: &[f64], b: &[f64], t: f64, q: &mut [f64]) {
    for ((q, a), b) in q.iter_mut().zip(a).zip(b) {
        *q = a + t * (b - a);
    }
}

/// How many steps of at most `resolution` (max-norm) the edge takes (at least 1).
fn edge_steps(a: &[f64], b: &[f64], resolution: f64) -> usize {
    let longest = a
        .iter()
        .zip(b)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    if !(resolution.is_finite() && resolution > 0.0 && longest.is_finite()) {
        return 1;
    }
    ((longest / resolution).ceil() as usize).max(1)
}

fn check_value(what: &'static str, value: f64) -> Result<(), CollisionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(CollisionError::BadValue { what, value })
    }
}
