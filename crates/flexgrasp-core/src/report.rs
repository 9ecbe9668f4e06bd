//! Plans as JSON: the serde types of `flexgrasp plan --json`, shared by the CLI, the page (its
//! export and the worker's messages) and anyone reading the output. Poses are
//! `{"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}` in metres, times in milliseconds,
//! stage durations in seconds of playback at full speed within the joint velocity limits.

use glam::{DAffine3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::collision::CollisionRobot;
use crate::planning::pick_place::Stage;
use crate::planning::trajectory::Trajectory;
use crate::scene::ResolvedScene;
use crate::task::{ChosenGrasp, HandoverPlan, TaskError, TaskPlan};

/// A rigid pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseReport {
    /// Position (m).
    pub position: [f64; 3],
    /// Rotation (x, y, z, w).
    pub quaternion_xyzw: [f64; 4],
}

impl From<&DAffine3> for PoseReport {
    fn from(a: &DAffine3) -> Self {
        let (_, r, t) = a.to_scale_rotation_translation();
        Self {
            position: t.to_array(),
            quaternion_xyzw: r.to_array(),
        }
    }
}

impl PoseReport {
    /// The transform again.
    pub fn affine(&self) -> DAffine3 {
        DAffine3::from_rotation_translation(
            DQuat::from_array(self.quaternion_xyzw).normalize(),
            DVec3::from_array(self.position),
        )
    }
}

/// The chosen grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspReport {
    /// Contact points in the object frame (m).
    pub contacts: Vec<[f64; 3]>,
    /// Outward normals there.
    pub normals: Vec<[f64; 3]>,
    /// The faces touched.
    pub faces: Vec<usize>,
    /// Opening between the contacts (m).
    pub width_m: f64,
    /// Ferrari–Canny epsilon.
    pub quality: f64,
    /// Force closure.
    pub force_closure: bool,
    /// Gripper mode.
    pub mode: usize,
    /// Finger travels at contact (m from open).
    pub travels: Vec<f64>,
    /// The TCP at the grasp, in the world.
    pub pose: PoseReport,
    /// The TCP in the object's frame.
    pub object_from_tcp: PoseReport,
}

impl From<&ChosenGrasp> for GraspReport {
    fn from(g: &ChosenGrasp) -> Self {
        Self {
            contacts: g.contacts.iter().map(|c| c.to_array()).collect(),
            normals: g.normals.iter().map(|c| c.to_array()).collect(),
            faces: g.faces.clone(),
            width_m: g.width_m,
            quality: g.quality,
            force_closure: g.force_closure,
            mode: g.mode,
            travels: g.travels.clone(),
            pose: (&g.world_from_tcp).into(),
            object_from_tcp: (&g.object_from_tcp).into(),
        }
    }
}

/// One stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageReport {
    /// transit, approach, close, lift, transfer, descend, release, retreat or retract.
    pub name: String,
    /// The robot moving.
    pub robot: String,
    /// Joint configurations.
    pub path: Vec<Vec<f64>>,
    /// Finger travels at the end (m from open).
    pub gripper: Vec<f64>,
    /// Finger travels at the start.
    pub gripper_start: Vec<f64>,
    /// The object held, if any.
    pub holding: Option<usize>,
    /// Playback time at full speed (s).
    pub duration_secs: f64,
}

/// Planning times per part of the task (ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TimingsReport {
    /// Setting up the collision world (the scene's and the arms' shapes).
    pub setup: f64,
    /// Candidate search.
    pub candidates: f64,
    /// Inverse kinematics.
    pub ik: f64,
    /// Transit, approach, close.
    pub transit: f64,
    /// Lift, transfer, descend.
    pub transfer: f64,
    /// Release, retreat, retract.
    pub retract: f64,
    /// Everything.
    pub total: f64,
    /// Making the dataset on the fly before planning (the CLI's `plan --algorithm dataset`
    /// without `--dataset`), outside `total`; left out of the JSON when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dataset: f64,
}

fn is_zero(ms: &f64) -> bool {
    *ms == 0.0
}

/// A plan in the `flexgrasp plan --json` format.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanReport {
    /// Whether a plan was found.
    pub success: bool,
    /// Why not (the core's message; empty on success).
    pub error: String,
    /// [`TaskError::kind`], empty on success.
    pub error_kind: String,
    /// `analytical` or `dataset`.
    pub algorithm: String,
    /// The seed.
    pub seed: u64,
    /// The grasp (the giver's in a handover).
    pub grasp: Option<GraspReport>,
    /// The stages in execution order.
    pub stages: Vec<StageReport>,
    /// Planning times.
    pub timings_ms: TimingsReport,
    /// Candidates found (grasp pairs in a handover).
    pub candidates: usize,
    /// Grasps tried.
    pub candidates_tried: usize,
    /// Where the object ends.
    pub placed: Option<PoseReport>,
    /// The second robot's grasp in a handover.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub taker_grasp: Option<GraspReport>,
}

/// Stages with their playback durations at full speed.
pub fn stage_reports(stages: &[Stage], resolved: &ResolvedScene) -> Vec<StageReport> {
    // Each robot built once, not once per stage (a URDF robot builds a collision world).
    let robots: Vec<(&str, Option<CollisionRobot>)> = (0..resolved.scene.robots.len())
        .map(|i| {
            let name = resolved.scene.robots[i].name.as_str();
            (name, CollisionRobot::from_resolved(resolved, i).ok())
        })
        .collect();
    stages
        .iter()
        .map(|s| {
            let duration_secs = robots
                .iter()
                .find(|(name, _)| *name == s.robot)
                .and_then(|(_, robot)| robot.as_ref())
                .and_then(|r| Trajectory::for_robot(&s.path, &r.model, 1.0).ok())
                .map_or(0.0, |t| t.duration_secs());
            StageReport {
                name: s.name.to_owned(),
                robot: s.robot.clone(),
                path: s.path.clone(),
                gripper: s.gripper_end.clone(),
                gripper_start: s.gripper_start.clone(),
                holding: s.holding,
                duration_secs,
            }
        })
        .collect()
}

impl PlanReport {
    /// A failure with `kind` and `message`.
    pub fn failed(kind: &str, message: &str, algorithm: &str, seed: u64) -> Self {
        Self {
            success: false,
            error: message.to_owned(),
            error_kind: kind.to_owned(),
            algorithm: algorithm.to_owned(),
            seed,
            grasp: None,
            stages: Vec::new(),
            timings_ms: TimingsReport::default(),
            candidates: 0,
            candidates_tried: 0,
            placed: None,
            taker_grasp: None,
        }
    }

    /// The report of a [`crate::task::plan_task`] result.
    pub fn from_result(
        result: Result<TaskPlan, TaskError>,
        resolved: &ResolvedScene,
        algorithm: &str,
        seed: u64,
    ) -> Self {
        match result {
            Ok(plan) => Self::from_plan(&plan, resolved, algorithm, seed),
            Err(e) => Self::from_error(&e, algorithm, seed),
        }
    }

    /// The report of a task that failed with `error`: its kind, message and counts.
    pub fn from_error(error: &TaskError, algorithm: &str, seed: u64) -> Self {
        Self {
            candidates: error.candidates(),
            candidates_tried: error.grasps_tried(),
            ..Self::failed(error.kind(), &error.to_string(), algorithm, seed)
        }
    }

    /// The report of a planned task.
    pub fn from_plan(
        plan: &TaskPlan,
        resolved: &ResolvedScene,
        algorithm: &str,
        seed: u64,
    ) -> Self {
        let t = &plan.timings;
        Self {
            success: true,
            error: String::new(),
            error_kind: String::new(),
            algorithm: algorithm.to_owned(),
            seed,
            grasp: Some((&plan.grasp).into()),
            stages: stage_reports(&plan.stages, resolved),
            timings_ms: TimingsReport {
                setup: t.setup_secs * 1e3,
                candidates: t.candidates_secs * 1e3,
                ik: t.ik_secs * 1e3,
                transit: t.transit_secs * 1e3,
                transfer: t.transfer_secs * 1e3,
                retract: t.retract_secs * 1e3,
                total: t.total_secs * 1e3,
                dataset: 0.0,
            },
            candidates: plan.candidates,
            candidates_tried: plan.candidates_tried,
            placed: Some((&plan.world_from_object_placed).into()),
            taker_grasp: None,
        }
    }

    /// The report of a planned handover (only the total time is split out).
    pub fn from_handover(plan: &HandoverPlan, resolved: &ResolvedScene, seed: u64) -> Self {
        Self {
            success: true,
            error: String::new(),
            error_kind: String::new(),
            algorithm: "analytical".to_owned(),
            seed,
            grasp: Some((&plan.giver_grasp).into()),
            stages: stage_reports(&plan.stages, resolved),
            timings_ms: TimingsReport {
                total: plan.total_secs * 1e3,
                ..TimingsReport::default()
            },
            candidates: plan.pairs,
            candidates_tried: plan.pairs_tried,
            placed: None,
            taker_grasp: Some((&plan.taker_grasp).into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::Budget;
    use crate::scene::Scene;
    use crate::task::{Algorithm, Goal, TaskOptions, TaskRequest, plan_task};

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn reports_round_trip_through_json() {
        let resolved = Scene::from_json(include_str!("../../../assets/scenes/simple.json"))
            .expect("scene")
            .resolve_builtin()
            .expect("resolved");
        let request = TaskRequest {
            object: "cube".into(),
            goal: Goal::Named("a".into()),
            robot: None,
            gripper: None,
            mode: None,
        };
        let result = plan_task(
            &resolved,
            &request,
            Algorithm::Analytical,
            &TaskOptions::default(),
            &Budget::iterations(u64::MAX),
        );
        let report = PlanReport::from_result(result, &resolved, "analytical", 0);
        assert!(report.success);
        assert_eq!(report.stages.len(), 9);
        assert!(report.stages.iter().all(|s| s.duration_secs >= 0.0));
        let text = serde_json::to_string(&report).expect("serialises");
        assert!(!text.contains("taker_grasp"));
        let back: PlanReport = serde_json::from_str(&text).expect("parses");
        // serde_json's default float parsing may differ in the last bit.
        assert_eq!(back.stages.len(), report.stages.len());
        for (a, b) in back.stages.iter().zip(&report.stages) {
            assert_eq!(a.name, b.name);
            for (qa, qb) in a.path.iter().zip(&b.path) {
                assert!(qa.iter().zip(qb).all(|(x, y)| (x - y).abs() < 1e-12));
            }
        }
        assert_eq!(back.grasp.map(|g| g.faces), report.grasp.map(|g| g.faces));
        let failed = PlanReport::failed("all_failed", "no grasp", "dataset", 3);
        assert!(!failed.success && failed.grasp.is_none());
    }
}
