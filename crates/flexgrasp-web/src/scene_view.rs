//! The task scene as the page draws it, and the playback of a plan: the robots (links and the
//! chosen gripper), the obstacles, the object with its red faces, goal markers, the tool path and
//! the grasp contacts, at any time of the plan.
//!
//! Platform-free: [`SceneView`] lists meshes in numbered slots (each with a version, so the
//! viewer re-uploads only a slot that changed — the gripper while its fingers move) and, for a
//! moment of the [`Playback`], where each is drawn. The object itself is the app's painted mesh,
//! drawn by the viewer at [`Frame::world_from_object`].

use flexgrasp_core::collision::CollisionRobot;
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::mesh::{Rgba, TriangleMesh};
use flexgrasp_core::planning::trajectory::Trajectory;
use flexgrasp_core::robot::affine_from_pose;
use flexgrasp_core::scene::{ResolvedScene, SceneShape};
use flexgrasp_render::{LineSegment, Point};
use glam::{DAffine3, DVec3, Mat4, Vec3};

use crate::planner::PlanOutcome;
use crate::scenes::{GOAL_NAMES, GoalChoice, GripperKey, SceneKey};

/// Seconds the fingers take to close or open in playback (the plan's close and release stages
/// have no arm motion).
pub const GRIPPER_SECS: f64 = 0.6;

/// A mesh slot: the mesh and a version that changes with it.
#[derive(Debug, Clone)]
pub struct Slot {
    /// The mesh, in its own frame.
    pub mesh: TriangleMesh,
    /// Changes whenever `mesh` does.
    pub version: u64,
}

/// A drawing of slot `slot` at `world_from_mesh`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placed {
    /// Index into [`SceneView::slots`].
    pub slot: usize,
    /// Where.
    pub world_from_mesh: Mat4,
}

/// One moment of the scene: where everything is.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Each robot's joint values.
    pub robots: Vec<Vec<f64>>,
    /// Each robot's finger travels (m from open; empty: open).
    pub fingers: Vec<Vec<f64>>,
    /// Each robot's gripper mode.
    pub modes: Vec<usize>,
    /// Every scene object, in the scene's order (the first is the page's own, painted one).
    pub objects: Vec<DAffine3>,
    /// The page's object (`objects[0]`), drawn by the viewer with its paint.
    pub world_from_object: DAffine3,
    /// Per object: the robot holding it, if any.
    pub held_by: Vec<Option<usize>>,
    /// The stage playing (index into the plan's stages), if any.
    pub stage: Option<usize>,
}

/// The scene the page shows. See the module documentation.
#[derive(Debug)]
pub struct SceneView {
    /// Which scene.
    pub key: SceneKey,
    /// The scene with the page's object.
    pub resolved: ResolvedScene,
    /// Its robots, each with the chosen gripper.
    pub robots: Vec<CollisionRobot>,
    /// Mesh slots: obstacles, links, one gripper per robot, the scene's other objects.
    pub slots: Vec<Slot>,
    obstacles: Vec<Placed>,
    /// Per scene object after the first (the page's own, drawn by the viewer): its slot.
    object_slots: Vec<Option<usize>>,
    /// The version of the mesh the copies of the page's object show (see
    /// [`SceneView::show_copies_as`]).
    copies_version: Option<u64>,
    /// Per robot, per link: the slot of its visual mesh.
    link_slots: Vec<Vec<Option<usize>>>,
    /// Per robot: the gripper's slot and the travels its mesh shows.
    gripper_slots: Vec<Option<(usize, Vec<f64>, usize)>>,
    version: u64,
    /// Different for every view made (the viewer drops the slots of an older view).
    pub serial: u64,
    /// Where the scene's own object has its bottom (m, z in its frame): the page's object
    /// stands there ([`crate::scenes::object_bottom_z`]).
    object_bottom_z: f32,
}

static NEXT_SERIAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn to_mat4(a: &DAffine3) -> Mat4 {
    Mat4::from(a.as_affine3a())
}

impl SceneView {
    /// The view of `resolved` (scene `key`) with `gripper` on every robot (as the page plans).
    pub fn new(key: SceneKey, resolved: ResolvedScene, gripper: GripperKey) -> Self {
        let mut robots: Vec<CollisionRobot> = (0..resolved.scene.robots.len())
            .filter_map(|i| CollisionRobot::from_scene(&resolved.scene, i).ok())
            .collect();
        if let Some(chosen) = Gripper::builtin(gripper.name()) {
            for robot in &mut robots {
                robot.gripper = Some(chosen.clone());
            }
        }
        let object_bottom_z = resolved
            .object_meshes
            .first()
            .map_or(0.0, crate::scenes::object_bottom_z);
        let mut view = SceneView {
            key,
            resolved,
            object_bottom_z,
            robots,
            slots: Vec::new(),
            obstacles: Vec::new(),
            object_slots: Vec::new(),
            copies_version: None,
            link_slots: Vec::new(),
            gripper_slots: Vec::new(),
            version: 0,
            serial: NEXT_SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        };
        let obstacles = view.resolved.scene.obstacles.clone();
        for (i, body) in obstacles.iter().enumerate() {
            let color = body.color.unwrap_or(Rgba::rgb(0.6, 0.6, 0.62));
            let mesh = match (&body.shape, view.resolved.obstacle_meshes.get(i)) {
                (SceneShape::Plane {}, _) => None,
                (_, Some(Some(mesh))) => Some(mesh.clone()),
                (shape, _) => shape
                    .primitive_geometry()
                    .and_then(|g| g.triangle_mesh(color)),
            };
            if let Some(mesh) = mesh {
                let slot = view.push_slot(mesh);
                view.obstacles.push(Placed {
                    slot,
                    world_from_mesh: to_mat4(&affine_from_pose(&body.pose)),
                });
            }
        }
        for r in 0..view.robots.len() {
            let links: Vec<Option<usize>> = (0..view.robots[r].model.links().len())
                .map(|link| view.robots[r].geometry.visual_mesh(link))
                .collect::<Vec<_>>()
                .into_iter()
                .map(|mesh| mesh.map(|mesh| view.push_slot(mesh)))
                .collect();
            view.link_slots.push(links);
            let gripper = view.robots[r]
                .gripper
                .as_ref()
                .and_then(|g| g.mesh(0, &[]))
                .map(|mesh| (view.push_slot(mesh), Vec::new(), 0));
            view.gripper_slots.push(gripper);
        }
        let others: Vec<TriangleMesh> = view
            .resolved
            .object_meshes
            .iter()
            .skip(1)
            .cloned()
            .collect();
        view.object_slots = others
            .into_iter()
            .map(|mesh| Some(view.push_slot(mesh)))
            .collect();
        view
    }

    /// Draws the last `copies` scene objects (copies of the page's object, see
    /// `scenes::with_copies`) with `mesh` (the painted object, standing as the planner puts it,
    /// see [`SceneView::object_offset`]), when `version` is new.
    pub fn show_copies_as(&mut self, copies: usize, mesh: &TriangleMesh, version: u64) {
        if copies == 0 || self.copies_version == Some(version) {
            return;
        }
        self.copies_version = Some(version);
        let mesh = &crate::scenes::standing_at(mesh.clone(), self.object_bottom_z);
        let first_copy = self.object_slots.len().saturating_sub(copies);
        for slot in self.object_slots[first_copy..].iter().flatten() {
            self.version += 1;
            self.slots[*slot] = Slot {
                mesh: mesh.clone(),
                version: self.version,
            };
        }
    }

    fn push_slot(&mut self, mesh: TriangleMesh) -> usize {
        self.version += 1;
        self.slots.push(Slot {
            mesh,
            version: self.version,
        });
        self.slots.len() - 1
    }

    /// The move (m, in the object's frame) that puts the page's object, with bounds
    /// `loaded_bounds` as loaded, where the planner puts it: standing where the scene's own
    /// object stands ([`crate::scenes::with_object`]). The viewer draws the loaded mesh (and the
    /// candidates found on it) at [`Frame::world_from_object`] times this move; the plan's
    /// contacts are already in the moved frame.
    pub fn object_offset(&self, loaded_bounds: (Vec3, Vec3)) -> Vec3 {
        crate::scenes::standing_offset(loaded_bounds, self.object_bottom_z)
    }

    /// The scene's object pose at the start.
    pub fn world_from_object_start(&self) -> DAffine3 {
        self.resolved
            .scene
            .objects
            .first()
            .map_or(DAffine3::IDENTITY, |o| affine_from_pose(&o.pose))
    }

    /// Everything at rest: robots at home, fingers open, the objects where they start.
    pub fn rest_frame(&self) -> Frame {
        let objects: Vec<DAffine3> = self
            .resolved
            .scene
            .objects
            .iter()
            .map(|o| affine_from_pose(&o.pose))
            .collect();
        Frame {
            robots: self
                .robots
                .iter()
                .map(|r| r.model.home().to_vec())
                .collect(),
            fingers: vec![Vec::new(); self.robots.len()],
            modes: vec![0; self.robots.len()],
            held_by: vec![None; objects.len()],
            world_from_object: self.world_from_object_start(),
            objects,
            stage: None,
        }
    }

    /// The TCP of robot `robot` at `q`.
    pub fn world_from_tcp(&self, robot: usize, q: &[f64]) -> Option<DAffine3> {
        let robot = self.robots.get(robot)?;
        let frames = robot.model.forward_kinematics(q).ok()?;
        let flange = frames.get(robot.mount_link)?;
        Some(
            robot
                .gripper
                .as_ref()
                .map_or(*flange, |g| g.world_from_tcp(flange)),
        )
    }

    /// Brings the gripper meshes to `frame`'s finger travels and modes and lists where every
    /// slot is drawn.
    pub fn place(&mut self, frame: &Frame) -> Vec<Placed> {
        let mut placed = self.obstacles.clone();
        for (k, slot) in self.object_slots.iter().enumerate() {
            if let (Some(slot), Some(world_from_object)) = (slot, frame.objects.get(k + 1)) {
                placed.push(Placed {
                    slot: *slot,
                    world_from_mesh: to_mat4(world_from_object),
                });
            }
        }
        for (r, robot) in self.robots.iter().enumerate() {
            let Some(q) = frame.robots.get(r) else {
                continue;
            };
            let Ok(links) = robot.model.forward_kinematics(q) else {
                continue;
            };
            for (link, slot) in self.link_slots[r].iter().enumerate() {
                if let (Some(slot), Some(world_from_link)) = (slot, links.get(link)) {
                    placed.push(Placed {
                        slot: *slot,
                        world_from_mesh: to_mat4(world_from_link),
                    });
                }
            }
            let (Some(gripper), Some(flange)) = (&robot.gripper, links.get(robot.mount_link))
            else {
                continue;
            };
            let travels: &[f64] = frame.fingers.get(r).map_or(&[], Vec::as_slice);
            let mode = frame.modes.get(r).copied().unwrap_or(0);
            if let Some((slot, shown, shown_mode)) = &mut self.gripper_slots[r] {
                let changed = *shown_mode != mode
                    || shown.len() != travels.len()
                    || shown.iter().zip(travels).any(|(a, b)| (a - b).abs() > 1e-4);
                if changed && let Some(mesh) = gripper.mesh(mode, travels) {
                    self.version += 1;
                    self.slots[*slot] = Slot {
                        mesh,
                        version: self.version,
                    };
                    *shown = travels.to_vec();
                    *shown_mode = mode;
                }
                placed.push(Placed {
                    slot: *slot,
                    world_from_mesh: to_mat4(&gripper.world_from_tcp(flange)),
                });
            }
        }
        placed
    }

    /// The goal markers: a square outline where each named goal (and the custom one) would
    /// put the object, the chosen one brighter; and a dot on each.
    pub fn goal_marks(&self, chosen: &GoalChoice) -> (Vec<LineSegment>, Vec<Point>) {
        let mut lines = Vec::new();
        let mut points = Vec::new();
        let mut mark = |centre: Vec3, active: bool| {
            let color = if active {
                Rgba::rgb(1.0, 0.85, 0.1)
            } else {
                Rgba::rgb(0.35, 0.75, 0.95)
            };
            let h = 0.035;
            let corners = [
                Vec3::new(-h, -h, 0.002),
                Vec3::new(h, -h, 0.002),
                Vec3::new(h, h, 0.002),
                Vec3::new(-h, h, 0.002),
            ];
            for i in 0..4 {
                lines.push(LineSegment {
                    start: centre + corners[i],
                    end: centre + corners[(i + 1) % 4],
                    color,
                    width_px: if active { 3.0 } else { 2.0 },
                });
            }
            points.push(Point {
                position: centre + Vec3::Z * 0.002,
                color,
                size_px: if active { 10.0 } else { 7.0 },
            });
        };
        for name in GOAL_NAMES {
            if let Some(pose) = self.resolved.scene.goals.get(name) {
                mark(
                    pose.position,
                    matches!(chosen, GoalChoice::Named(n) if n == name),
                );
            }
        }
        if let GoalChoice::Custom(p) = chosen {
            mark(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32), true);
        }
        (lines, points)
    }

    /// Where a goal's marker is (m, world).
    pub fn goal_position(&self, goal: &GoalChoice) -> Option<Vec3> {
        match goal {
            GoalChoice::Named(name) => self.resolved.scene.goals.get(name).map(|p| p.position),
            GoalChoice::Custom(p) => Some(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)),
        }
    }

    /// The box around what the view should frame (robots and obstacles, not the floor).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut min = Vec3::splat(f32::INFINITY);
        let mut max = Vec3::splat(f32::NEG_INFINITY);
        for placed in &self.obstacles {
            let (lo, hi) = self.slots[placed.slot].mesh.bounds();
            for corner in [lo, hi] {
                let p = placed.world_from_mesh.transform_point3(corner);
                min = min.min(p);
                max = max.max(p);
            }
        }
        for robot in &self.robots {
            let base = robot.model.world_from_base().translation.as_vec3();
            min = min.min(base - Vec3::new(0.2, 0.2, 0.0));
            max = max.max(base + Vec3::new(0.2, 0.2, 1.1));
        }
        if !min.is_finite() {
            return (Vec3::new(-0.5, -0.5, 0.0), Vec3::new(0.5, 0.5, 1.0));
        }
        (min, max)
    }

    /// The top of the obstacle under a point of the floor plan, for a click on the table: the
    /// highest box top hit by the ray `origin + t * direction` (m, world), as the custom goal.
    pub fn table_point(&self, origin: Vec3, direction: Vec3) -> Option<Vec3> {
        let mut best: Option<(f32, Vec3)> = None;
        for body in &self.resolved.scene.obstacles {
            let SceneShape::Box { size } = body.shape else {
                continue;
            };
            // Only upright boxes (tables, conveyors): their top is a rectangle at constant z.
            if body.pose.rotation.angle_between(glam::Quat::IDENTITY) > 1e-3 {
                continue;
            }
            let half = Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5;
            let top = body.pose.position.z + half.z;
            if direction.z.abs() < 1e-6 {
                continue;
            }
            let t = (top - origin.z) / direction.z;
            if t <= 0.0 {
                continue;
            }
            let hit = origin + t * direction;
            let local = hit - body.pose.position;
            if local.x.abs() <= half.x && local.y.abs() <= half.y && best.is_none_or(|b| t < b.0) {
                best = Some((t, hit));
            }
        }
        best.map(|(_, hit)| hit)
    }
}

/// One stage of the playback: which robot moves, when, along what.
#[derive(Debug, Clone)]
struct Motion {
    start_secs: f64,
    duration_secs: f64,
    trajectory: Option<Trajectory>,
    end_q: Vec<f64>,
    gripper_start: Vec<f64>,
    gripper_end: Vec<f64>,
    mode: usize,
}

impl Motion {
    fn end_secs(&self) -> f64 {
        self.start_secs + self.duration_secs
    }

    /// The joints `t_secs` into the playback (the motion started).
    fn joints_at(&self, t_secs: f64) -> Vec<f64> {
        let local = (t_secs - self.start_secs).max(0.0);
        match &self.trajectory {
            Some(trajectory) if local < trajectory.duration_secs() => trajectory.sample(local),
            _ => self.end_q.clone(),
        }
    }

    /// The finger travels `t_secs` into the playback (linear from start to end).
    fn fingers_at(&self, t_secs: f64) -> Vec<f64> {
        let s = if self.duration_secs > 0.0 {
            ((t_secs - self.start_secs) / self.duration_secs).clamp(0.0, 1.0)
        } else {
            1.0
        };
        (0..self.gripper_end.len().max(self.gripper_start.len()))
            .map(|i| {
                let a = self.gripper_start.get(i).copied().unwrap_or(0.0);
                let b = self.gripper_end.get(i).copied().unwrap_or(0.0);
                a + (b - a) * s
            })
            .collect()
    }
}

/// An object in a robot's hand: gripped from `grip_secs` (its fingers closed) to
/// `release_secs` (they start to open), carried along with the TCP during
/// `carry_start_secs..carry_end_secs`, at `tcp_from_object`.
#[derive(Debug, Clone)]
struct Hold {
    robot: usize,
    grip_secs: f64,
    carry_start_secs: f64,
    carry_end_secs: f64,
    release_secs: f64,
    tcp_from_object: DAffine3,
    /// Where the object is when the carrying ends.
    world_from_object_end: DAffine3,
}

/// A plan turned into motion: the stages back to back within the joint velocity limits, the
/// fingers closing and opening over [`GRIPPER_SECS`]. Per robot a joint track and a finger track
/// (its stages), per object a held-by track: who holds it when, and at which `tcp_from_object`
/// (taken when the robot starts carrying it, so a handover changes it), the object standing
/// where it was left otherwise.
#[derive(Debug, Clone)]
pub struct Playback {
    /// Per robot, its motions in time order.
    tracks: Vec<Vec<Motion>>,
    /// Per object, its holds in time order.
    holds: Vec<Vec<Hold>>,
    /// When each stage starts and ends (s).
    stage_spans: Vec<(f64, f64)>,
    duration_secs: f64,
    rest: Frame,
    /// The gripper mode of the (first) grasp.
    pub mode: usize,
    /// The first robot's TCP path (m, world), sampled.
    pub tool_path: Vec<Vec3>,
    /// Each robot's TCP path (m, world), sampled (empty for a robot that never moves).
    pub tool_paths: Vec<Vec<Vec3>>,
    /// Every grasp's contacts, each in its object's frame: (scene object index, contacts). A
    /// sequence has one grasp per task, a handover the giver's and the taker's.
    pub contacts: Vec<(usize, Vec<Vec3>)>,
}

impl Playback {
    /// The playback of a successful `outcome` in `view`; `None` for a failed plan.
    pub fn new(view: &SceneView, outcome: &PlanOutcome) -> Option<Playback> {
        Self::of_reports(view, &[outcome])
    }

    /// The playback of several plans one after the other (a sequence's tasks); `None` when one
    /// failed or names a robot the view does not have. In a handover report the giver is the
    /// robot of its first stage (with `grasp`'s mode), the other robot takes `taker_grasp`'s.
    pub fn of_reports(view: &SceneView, reports: &[&PlanOutcome]) -> Option<Playback> {
        let first = reports.first()?.grasp.as_ref()?;
        let rest = view.rest_frame();
        let robot_count = view.robots.len();
        let object_count = rest.objects.len();
        let mut tracks: Vec<Vec<Motion>> = vec![Vec::new(); robot_count];
        let mut holds: Vec<Vec<Hold>> = vec![Vec::new(); object_count];
        let mut stage_spans = Vec::new();
        let mut objects = rest.objects.clone();
        // Per object: the hold in progress (index into `holds[o]`).
        let mut holding: Vec<Option<usize>> = vec![None; object_count];
        let mut start = 0.0;
        let mut contacts = Vec::new();
        for report in reports {
            let grasp = report.grasp.as_ref()?;
            // The grasped object: the one the report's stages carry.
            if let Some(object) = report
                .stages
                .iter()
                .find_map(|stage| stage.holding)
                .filter(|&o| o < object_count)
            {
                for g in std::iter::once(grasp).chain(report.taker_grasp.as_ref()) {
                    let points = g.contacts.iter().map(|c| DVec3::from_array(*c).as_vec3());
                    contacts.push((object, points.collect()));
                }
            }
            let giver = report.stages.first().map(|s| s.robot.as_str());
            for stage in &report.stages {
                let robot = view
                    .resolved
                    .scene
                    .robots
                    .iter()
                    .position(|r| r.name == stage.robot)?;
                let model = &view.robots.get(robot)?.model;
                let trajectory = Trajectory::for_robot(&stage.path, model, 1.0).ok();
                let moving = trajectory.as_ref().map_or(0.0, Trajectory::duration_secs);
                let fingers_move = stage.gripper_start != stage.gripper && moving < GRIPPER_SECS;
                let duration = if fingers_move { GRIPPER_SECS } else { moving };
                let end = start + duration;
                let mode = match (&report.taker_grasp, Some(stage.robot.as_str()) == giver) {
                    (Some(taker), false) => taker.mode,
                    _ => grasp.mode,
                };
                let end_q = stage.path.last().cloned().unwrap_or_default();
                // The held-by track: a robot starting to carry an object takes it at its TCP
                // now; a stage of the holder that carries nothing releases it.
                for (object, hold) in holding.iter_mut().enumerate() {
                    let Some(index) = *hold else { continue };
                    let current = &mut holds[object][index];
                    let released = current.robot == robot && stage.holding != Some(object);
                    let taken = stage.holding == Some(object) && current.robot != robot;
                    if released || taken {
                        current.release_secs = start;
                        *hold = None;
                    }
                }
                if let Some(object) = stage.holding.filter(|&o| o < object_count) {
                    let q_start = stage.path.first().unwrap_or(&end_q);
                    let world_from_tcp_start = view.world_from_tcp(robot, q_start)?;
                    let world_from_tcp_end = view.world_from_tcp(robot, &end_q)?;
                    let index = match holding[object] {
                        Some(index) => index,
                        None => {
                            // Gripped since the robot's previous stage (its closing) ended.
                            let grip_secs = tracks[robot].last().map_or(start, Motion::end_secs);
                            holds[object].push(Hold {
                                robot,
                                grip_secs,
                                carry_start_secs: start,
                                carry_end_secs: end,
                                release_secs: f64::INFINITY,
                                tcp_from_object: world_from_tcp_start.inverse() * objects[object],
                                world_from_object_end: objects[object],
                            });
                            holds[object].len() - 1
                        }
                    };
                    let hold = &mut holds[object][index];
                    hold.carry_end_secs = end;
                    hold.world_from_object_end = world_from_tcp_end * hold.tcp_from_object;
                    objects[object] = hold.world_from_object_end;
                    holding[object] = Some(index);
                }
                tracks[robot].push(Motion {
                    start_secs: start,
                    duration_secs: duration,
                    trajectory,
                    end_q,
                    gripper_start: stage.gripper_start.clone(),
                    gripper_end: stage.gripper.clone(),
                    mode,
                });
                stage_spans.push((start, end));
                start = end;
            }
        }
        let mut playback = Playback {
            tracks,
            holds,
            stage_spans,
            duration_secs: start,
            rest,
            mode: first.mode,
            tool_path: Vec::new(),
            tool_paths: Vec::new(),
            contacts,
        };
        let samples = 240;
        let frames: Vec<Frame> = (0..=samples)
            .map(|i| playback.frame(view, playback.duration_secs * i as f64 / samples as f64))
            .collect();
        playback.tool_paths = (0..robot_count)
            .map(|r| {
                if playback.tracks[r].is_empty() {
                    return Vec::new();
                }
                frames
                    .iter()
                    .filter_map(|f| view.world_from_tcp(r, f.robots.get(r)?))
                    .map(|tcp| tcp.translation.as_vec3())
                    .collect()
            })
            .collect();
        playback.tool_path = playback.tool_paths.first().cloned().unwrap_or_default();
        Some(playback)
    }

    /// The whole playback's length at full speed (s).
    pub fn duration_secs(&self) -> f64 {
        self.duration_secs
    }

    /// When stage `index` (of the plan's stages, in order) starts and ends (s).
    pub fn stage_span(&self, index: usize) -> Option<(f64, f64)> {
        self.stage_spans.get(index).copied()
    }

    /// The robot whose closed fingers hold `object` at `t_secs` (the one that took it last,
    /// while two hold it during a handover), if any.
    pub fn held_by(&self, object: usize, t_secs: f64) -> Option<usize> {
        self.holds
            .get(object)?
            .iter()
            .rev()
            .find(|h| h.grip_secs <= t_secs && t_secs < h.release_secs)
            .map(|h| h.robot)
    }

    /// Where everything is `t_secs` into the playback (clamped to its length).
    pub fn frame(&self, view: &SceneView, t_secs: f64) -> Frame {
        let t = if t_secs.is_finite() {
            t_secs.clamp(0.0, self.duration_secs)
        } else {
            0.0
        };
        let mut frame = self.rest.clone();
        for (robot, track) in self.tracks.iter().enumerate() {
            // The last motion that started by now (the final one includes its end).
            let Some(motion) = track.iter().rev().find(|m| m.start_secs <= t) else {
                continue;
            };
            if let Some(q) = frame.robots.get_mut(robot) {
                *q = motion.joints_at(t);
            }
            if let Some(fingers) = frame.fingers.get_mut(robot) {
                *fingers = motion.fingers_at(t);
            }
            if let Some(mode) = frame.modes.get_mut(robot) {
                *mode = motion.mode;
            }
        }
        for (object, holds) in self.holds.iter().enumerate() {
            let Some(hold) = holds.iter().rev().find(|h| h.carry_start_secs <= t) else {
                continue;
            };
            let carried = t < hold.carry_end_secs;
            let world_from_object = match (carried, frame.robots.get(hold.robot)) {
                (true, Some(q)) => view
                    .world_from_tcp(hold.robot, q)
                    .map_or(hold.world_from_object_end, |tcp| tcp * hold.tcp_from_object),
                _ => hold.world_from_object_end,
            };
            frame.objects[object] = world_from_object;
        }
        for (object, held) in frame.held_by.iter_mut().enumerate() {
            *held = self.held_by(object, t);
        }
        frame.world_from_object = frame.objects.first().copied().unwrap_or(DAffine3::IDENTITY);
        let last = self.stage_spans.len().checked_sub(1);
        frame.stage = self
            .stage_spans
            .iter()
            .position(|&(start, end)| start <= t && t < end)
            .or(last);
        frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{PlanRequest, run_job, run_plan};
    use crate::scenes::{AlgorithmKey, MeshData, with_object};

    /// The page's request for `key` with the scene's own first object, to goal `goal`.
    pub(crate) fn scene_request(key: SceneKey, goal: &str) -> PlanRequest {
        let resolved = key.resolve().expect("scene");
        PlanRequest {
            id: 1,
            scene: key,
            object_name: resolved.scene.objects[0].name.clone(),
            mesh: MeshData::from_mesh(&resolved.object_meshes[0]),
            gripper: GripperKey::TwoFingerAdaptive,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named(goal.into()),
            seed: 0,
            timeout_secs: 60.0,
            copies: 0,
        }
    }

    fn distance(a: &DAffine3, b: DVec3) -> f64 {
        (a.translation - b).length()
    }

    /// The first stage called `name` of robot `robot`.
    fn stage_index(outcome: &PlanOutcome, robot: &str, name: &str) -> usize {
        outcome
            .stages
            .iter()
            .position(|s| s.robot == robot && s.name == name)
            .unwrap_or_else(|| panic!("no {name} stage of {robot}"))
    }

    /// The object relative to robot `robot`'s TCP in `frame` (its `tcp_from_object`).
    fn tcp_from_object(view: &SceneView, frame: &Frame, robot: usize) -> DAffine3 {
        view.world_from_tcp(robot, &frame.robots[robot])
            .expect("tcp")
            .inverse()
            * frame.objects[0]
    }

    fn pose_gap(a: &DAffine3, b: &DAffine3) -> f64 {
        (a.translation - b.translation).length()
            + (a.matrix3 - b.matrix3)
                .to_cols_array()
                .iter()
                .map(|v| v.abs())
                .sum::<f64>()
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_handover_plays_with_both_arms_and_the_taker_carries_the_bar_to_the_goal() {
        let request = scene_request(SceneKey::IndustryLine, "b");
        let job = run_job(&request, &|| 0.0, &|| false, &mut |_| {});
        let outcome = job.outcome;
        assert!(outcome.success, "{}", outcome.error);
        let taker_grasp = outcome.taker_grasp.clone().expect("a taker grasp");
        let giver_grasp = outcome.grasp.clone().expect("a giver grasp");
        let resolved = SceneKey::IndustryLine.resolve().expect("scene");
        let view = SceneView::new(
            SceneKey::IndustryLine,
            resolved,
            GripperKey::TwoFingerAdaptive,
        );
        let playback = Playback::new(&view, &outcome).expect("plays");
        let span = |robot: &str, name: &str| {
            playback
                .stage_span(stage_index(&outcome, robot, name))
                .expect("a span")
        };
        let at = |(start, end): (f64, f64), s: f64| start + s * (end - start);

        // The giver carries the bar up to the handover at its own grasp.
        let giver_transfer = span("left", "transfer");
        for s in [0.2, 0.8] {
            let frame = playback.frame(&view, at(giver_transfer, s));
            assert_eq!(frame.held_by[0], Some(0));
            let expected = giver_grasp.object_from_tcp.affine().inverse();
            let gap = pose_gap(&tcp_from_object(&view, &frame, 0), &expected);
            assert!(gap < 0.01, "giver's tcp_from_object off by {gap}");
        }
        let handover = view.resolved.scene.goals["handover"].position.as_dvec3();
        // Both hold it once the taker has closed; the giver lets go and withdraws, the bar stays.
        let taker_close = span("right", "close");
        let frame = playback.frame(&view, taker_close.1 + 1e-6);
        assert_eq!(frame.held_by[0], Some(1));
        assert!(distance(&frame.objects[0], handover) < 0.01);
        let retreat = span("left", "retreat");
        let frame = playback.frame(&view, at(retreat, 0.9));
        assert_eq!(frame.held_by[0], Some(1));
        assert!(
            distance(&frame.objects[0], handover) < 0.01,
            "the bar left the handover"
        );
        assert!(
            frame.fingers[0].iter().all(|t| t.abs() < 1e-9),
            "the giver's fingers open"
        );
        // The taker carries it at its grasp (a different tcp_from_object), fingers closed.
        let taker_transfer = span("right", "transfer");
        for s in [0.2, 0.8] {
            let frame = playback.frame(&view, at(taker_transfer, s));
            assert_eq!(frame.held_by[0], Some(1));
            let expected = taker_grasp.object_from_tcp.affine().inverse();
            let gap = pose_gap(&tcp_from_object(&view, &frame, 1), &expected);
            assert!(gap < 0.01, "taker's tcp_from_object off by {gap}");
            for (a, b) in frame.fingers[1].iter().zip(&taker_grasp.travels) {
                assert!((a - b).abs() < 1e-9, "taker fingers {a} vs {b}");
            }
        }
        // At the end: released at goal b, both arms home, and both moved on the way.
        let end = playback.frame(&view, playback.duration_secs());
        let goal = view.resolved.scene.goals["b"].position.as_dvec3();
        let error = distance(&end.objects[0], goal);
        assert!(error < 0.01, "the bar is {error} m from goal b");
        assert_eq!(end.held_by[0], None);
        let rest = view.rest_frame();
        for robot in 0..2 {
            let moved = (0..=100).any(|i| {
                let frame = playback.frame(&view, playback.duration_secs() * f64::from(i) / 100.0);
                frame.robots[robot]
                    .iter()
                    .zip(&rest.robots[robot])
                    .any(|(a, b)| (a - b).abs() > 0.1)
            });
            assert!(moved, "robot {robot} never moved");
            for (a, b) in end.robots[robot].iter().zip(&rest.robots[robot]) {
                assert!((a - b).abs() < 1e-6, "robot {robot} not home");
            }
        }
        assert!(playback.tool_paths.iter().all(|path| path.len() > 100));
    }

    #[test]
    fn playback_carries_the_cube_to_goal_a_and_the_arm_goes_home() {
        let loaded = crate::objects::BUILTIN_FILES[0].load().expect("cube");
        let request = PlanRequest {
            id: 1,
            scene: SceneKey::Simple,
            object_name: "Cube".into(),
            mesh: MeshData::from_mesh(&loaded.mesh),
            gripper: GripperKey::TwoFingerAdaptive,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named("a".into()),
            seed: 0,
            timeout_secs: 60.0,
            copies: 0,
        };
        let outcome = run_plan(&request, &|| 0.0, &|| false, &mut |_| {});
        assert!(outcome.success, "{}", outcome.error);
        let resolved = with_object(SceneKey::Simple.resolve().expect("scene"), loaded.mesh);
        let mut view = SceneView::new(SceneKey::Simple, resolved, GripperKey::TwoFingerAdaptive);
        let playback = Playback::new(&view, &outcome).expect("plays");
        assert!(playback.duration_secs() > 2.0);
        let start = playback.frame(&view, 0.0);
        assert!(
            (start.world_from_object.translation - view.world_from_object_start().translation)
                .length()
                < 1e-9
        );
        let end = playback.frame(&view, playback.duration_secs());
        let goal = view.resolved.scene.goals["a"].position.as_dvec3();
        let error = (end.world_from_object.translation - goal).length();
        assert!(error < 0.01, "object {error} m from goal a");
        // Mid-way the object is held: it moves with the TCP.
        let mid = playback.frame(&view, 0.5 * playback.duration_secs());
        assert!(mid.stage.is_some());
        assert!(!view.place(&mid).is_empty());
        assert!(playback.tool_path.len() > 100);
    }

    #[test]
    fn an_upload_off_its_origin_is_drawn_and_copied_where_the_planner_puts_it() {
        let cube = flexgrasp_core::shapes::BuiltinObject::Cube.mesh();
        let shift = Vec3::new(0.03, -0.02, -0.05);
        let (positions, triangles, colors, forbidden) = cube.into_parts();
        let moved = positions.into_iter().map(|p| p + shift).collect();
        let upload = TriangleMesh::from_clean_parts(moved, triangles, colors, forbidden);
        for key in [SceneKey::Simple, SceneKey::IndustryLine] {
            let resolved = key.resolve().expect("scene");
            let planned = with_object(resolved.clone(), upload.clone()).object_meshes[0].clone();
            let copies = usize::from(key == SceneKey::Simple);
            let resolved = crate::scenes::with_copies(resolved, copies);
            let mut view = SceneView::new(key, resolved, GripperKey::TwoFingerAdaptive);
            let offset = view.object_offset(upload.bounds());
            assert!(offset.length() > 0.01, "{key:?}: the upload does not stand");
            for (loaded, planned) in upload.positions().iter().zip(planned.positions()) {
                let error = (*loaded + offset - *planned).length();
                assert!(
                    error < 1e-6,
                    "{key:?}: drawn {error} m from where it is planned"
                );
            }
            if copies > 0 {
                view.show_copies_as(copies, &upload, 7);
                let slot = view.object_slots.last().copied().flatten().expect("a copy");
                let (drawn, planned) = (view.slots[slot].mesh.bounds(), planned.bounds());
                assert!((drawn.0 - planned.0).length() < 1e-6, "copy at {drawn:?}");
                assert!((drawn.1 - planned.1).length() < 1e-6, "copy at {drawn:?}");
            }
        }
    }

    #[test]
    fn a_click_on_the_table_top_is_a_goal_and_the_floor_is_not() {
        let view = SceneView::new(
            SceneKey::Simple,
            SceneKey::Simple.resolve().expect("scene"),
            GripperKey::TwoFingerAdaptive,
        );
        let hit = view
            .table_point(Vec3::new(0.6, 0.1, 2.0), -Vec3::Z)
            .expect("the table");
        assert!((hit.z - 0.2).abs() < 1e-6);
        assert!(
            view.table_point(Vec3::new(2.0, 2.0, 2.0), -Vec3::Z)
                .is_none()
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_tower_plays_one_pick_after_the_other_and_each_cube_stays_at_its_goal() {
        let request = scene_request(SceneKey::BuildStructure, "a");
        let job = run_job(&request, &|| 0.0, &|| false, &mut |_| {});
        assert!(job.outcome.success, "{}", job.outcome.error);
        let resolved = SceneKey::BuildStructure.resolve().expect("scene");
        let view = SceneView::new(
            SceneKey::BuildStructure,
            resolved,
            GripperKey::TwoFingerAdaptive,
        );
        let reports: Vec<&PlanOutcome> = job.tasks.iter().collect();
        let playback = Playback::of_reports(&view, &reports).expect("plays");
        let rest = view.rest_frame();
        assert_eq!(rest.objects.len(), 3);
        // Each task's end: the cubes so far at their goals, the others where they started.
        for (task, goal) in ["a", "b", "c"].into_iter().enumerate() {
            let (_, end) = playback
                .stage_span(9 * task + 8)
                .expect("the task's retract");
            let frame = playback.frame(&view, end);
            for object in 0..3 {
                let position = frame.objects[object].translation;
                if object <= task {
                    let goal = ["a", "b", "c"][object];
                    let target = view.resolved.scene.goals[goal].position.as_dvec3();
                    let error = (position - target).length();
                    assert!(
                        error < 0.01,
                        "after task {task}: cube {object} {error} m from {goal}"
                    );
                } else {
                    let start = rest.objects[object].translation;
                    assert!(
                        (position - start).length() < 1e-9,
                        "cube {object} moved early"
                    );
                }
                assert_eq!(frame.held_by[object], None);
            }
            // Mid-transfer the robot holds this task's cube only.
            let (start, end) = playback.stage_span(9 * task + 4).expect("a transfer");
            let frame = playback.frame(&view, 0.5 * (start + end));
            let held: Vec<Option<usize>> = frame.held_by.clone();
            let expected: Vec<Option<usize>> = (0..3).map(|o| (o == task).then_some(0)).collect();
            assert_eq!(held, expected, "during task {task} to {goal}");
        }
        // Every pick's contacts are shown, each on its own cube (not the first grasp's only).
        let objects: Vec<usize> = playback.contacts.iter().map(|(o, _)| *o).collect();
        assert_eq!(objects, [0, 1, 2]);
        for ((_, points), report) in playback.contacts.iter().zip(&reports) {
            let grasp = report.grasp.as_ref().expect("a grasp");
            assert_eq!(points.len(), grasp.contacts.len());
            assert!(points.len() >= 2);
        }
    }
}
