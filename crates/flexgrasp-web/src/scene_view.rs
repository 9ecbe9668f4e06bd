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
    /// The active robot's finger travels (m from open).
    pub travels: Vec<f64>,
    /// The object.
    pub world_from_object: DAffine3,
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
    /// Its robots (the first with the chosen gripper).
    pub robots: Vec<CollisionRobot>,
    /// Mesh slots: obstacles, links, one gripper per robot.
    pub slots: Vec<Slot>,
    obstacles: Vec<Placed>,
    /// Per robot, per link: the slot of its visual mesh.
    link_slots: Vec<Vec<Option<usize>>>,
    /// Per robot: the gripper's slot and the travels its mesh shows.
    gripper_slots: Vec<Option<(usize, Vec<f64>, usize)>>,
    version: u64,
    /// Different for every view made (the viewer drops the slots of an older view).
    pub serial: u64,
}

static NEXT_SERIAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

fn to_mat4(a: &DAffine3) -> Mat4 {
    Mat4::from(a.as_affine3a())
}

impl SceneView {
    /// The view of `resolved` (scene `key`) with `gripper` on the first robot.
    pub fn new(key: SceneKey, resolved: ResolvedScene, gripper: GripperKey) -> Self {
        let mut robots: Vec<CollisionRobot> = (0..resolved.scene.robots.len())
            .filter_map(|i| CollisionRobot::from_scene(&resolved.scene, i).ok())
            .collect();
        if let (Some(first), Some(chosen)) = (robots.first_mut(), Gripper::builtin(gripper.name()))
        {
            first.gripper = Some(chosen);
        }
        let mut view = SceneView {
            key,
            resolved,
            robots,
            slots: Vec::new(),
            obstacles: Vec::new(),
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
        view
    }

    fn push_slot(&mut self, mesh: TriangleMesh) -> usize {
        self.version += 1;
        self.slots.push(Slot {
            mesh,
            version: self.version,
        });
        self.slots.len() - 1
    }

    /// The scene's object pose at the start.
    pub fn world_from_object_start(&self) -> DAffine3 {
        self.resolved
            .scene
            .objects
            .first()
            .map_or(DAffine3::IDENTITY, |o| affine_from_pose(&o.pose))
    }

    /// Everything at rest: robots at home, fingers open, the object where it starts.
    pub fn rest_frame(&self) -> Frame {
        Frame {
            robots: self
                .robots
                .iter()
                .map(|r| r.model.home().to_vec())
                .collect(),
            travels: Vec::new(),
            world_from_object: self.world_from_object_start(),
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

    /// Brings the gripper meshes to `frame`'s travels (mode `mode`) and lists where every slot
    /// is drawn.
    pub fn place(&mut self, frame: &Frame, mode: usize) -> Vec<Placed> {
        let mut placed = self.obstacles.clone();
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
            let travels: &[f64] = if r == 0 { &frame.travels } else { &[] };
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

/// One stage of the playback.
#[derive(Debug, Clone)]
struct Segment {
    robot: usize,
    start_secs: f64,
    duration_secs: f64,
    trajectory: Option<Trajectory>,
    end_q: Vec<f64>,
    gripper_start: Vec<f64>,
    gripper_end: Vec<f64>,
    holding: bool,
}

/// A plan turned into motion: the stages back to back within the joint velocity limits, the
/// fingers closing and opening over [`GRIPPER_SECS`], the object carried while held.
#[derive(Debug, Clone)]
pub struct Playback {
    segments: Vec<Segment>,
    duration_secs: f64,
    rest: Frame,
    tcp_from_object: DAffine3,
    world_from_object_placed: DAffine3,
    /// The gripper mode of the grasp.
    pub mode: usize,
    /// The TCP's path (m, world), sampled.
    pub tool_path: Vec<Vec3>,
    /// The grasp contacts in the object frame.
    pub contacts: Vec<Vec3>,
}

impl Playback {
    /// The playback of a successful `outcome` in `view`; `None` for a failed plan.
    pub fn new(view: &SceneView, outcome: &PlanOutcome) -> Option<Playback> {
        let grasp = outcome.grasp.as_ref()?;
        let rest = view.rest_frame();
        let mut segments = Vec::new();
        let mut start = 0.0;
        for stage in &outcome.stages {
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
            segments.push(Segment {
                robot,
                start_secs: start,
                duration_secs: duration,
                trajectory,
                end_q: stage.path.last().cloned().unwrap_or_default(),
                gripper_start: stage.gripper_start.clone(),
                gripper_end: stage.gripper.clone(),
                holding: stage.holding.is_some(),
            });
            start += duration;
        }
        let world_from_object_start = view.world_from_object_start();
        let tcp_from_object = grasp.pose.affine().inverse() * world_from_object_start;
        let mut playback = Playback {
            segments,
            duration_secs: start,
            rest,
            tcp_from_object,
            world_from_object_placed: outcome
                .placed
                .map_or(world_from_object_start, |p| p.affine()),
            mode: grasp.mode,
            tool_path: Vec::new(),
            contacts: grasp
                .contacts
                .iter()
                .map(|c| DVec3::from_array(*c).as_vec3())
                .collect(),
        };
        let samples = 240;
        playback.tool_path = (0..=samples)
            .filter_map(|i| {
                let frame =
                    playback.frame(view, playback.duration_secs * i as f64 / samples as f64);
                let q = frame.robots.first()?;
                view.world_from_tcp(0, q)
                    .map(|tcp| tcp.translation.as_vec3())
            })
            .collect();
        Some(playback)
    }

    /// The whole playback's length at full speed (s).
    pub fn duration_secs(&self) -> f64 {
        self.duration_secs
    }

    /// Where everything is `t_secs` into the playback (clamped to its length).
    pub fn frame(&self, view: &SceneView, t_secs: f64) -> Frame {
        let t = if t_secs.is_finite() {
            t_secs.clamp(0.0, self.duration_secs)
        } else {
            0.0
        };
        let mut frame = self.rest.clone();
        let mut held_before = false;
        for (index, segment) in self.segments.iter().enumerate() {
            let last = index + 1 == self.segments.len();
            let end = segment.start_secs + segment.duration_secs;
            if t >= end && !last {
                if let Some(q) = frame.robots.get_mut(segment.robot) {
                    q.clone_from(&segment.end_q);
                }
                frame.travels.clone_from(&segment.gripper_end);
                held_before |= segment.holding;
                continue;
            }
            let local = (t - segment.start_secs).max(0.0);
            let q = match &segment.trajectory {
                Some(trajectory) => trajectory.sample(local.min(trajectory.duration_secs())),
                None => segment.end_q.clone(),
            };
            let s = if segment.duration_secs > 0.0 {
                (local / segment.duration_secs).clamp(0.0, 1.0)
            } else {
                1.0
            };
            frame.travels = (0..segment.gripper_end.len().max(segment.gripper_start.len()))
                .map(|i| {
                    let a = segment.gripper_start.get(i).copied().unwrap_or(0.0);
                    let b = segment.gripper_end.get(i).copied().unwrap_or(0.0);
                    a + (b - a) * s
                })
                .collect();
            frame.world_from_object = if segment.holding {
                view.world_from_tcp(segment.robot, &q)
                    .map_or(frame.world_from_object, |tcp| tcp * self.tcp_from_object)
            } else if held_before {
                self.world_from_object_placed
            } else {
                frame.world_from_object
            };
            if let Some(robot_q) = frame.robots.get_mut(segment.robot) {
                *robot_q = q;
            }
            frame.stage = Some(index);
            return frame;
        }
        frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::{PlanRequest, run_plan};
    use crate::scenes::{AlgorithmKey, MeshData, with_object};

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
        assert!(!view.place(&mid, playback.mode).is_empty());
        assert!(playback.tool_path.len() > 100);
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
}
