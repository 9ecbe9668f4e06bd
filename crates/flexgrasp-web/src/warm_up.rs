//! Warming the planning worker up: a few small plans sent when the worker starts, before the user
//! asks for one.
//!
//! A fresh worker runs the planners from the browser's baseline code (compiled function by
//! function on first call, then recompiled by the optimising tier once hot): its first plan took
//! up to 8× the median of warm ones in headless Chromium (`tests/e2e/perf.test.mjs`; simple
//! scene 148 vs 19 ms). The page therefore starts
//! the worker once it has drawn its first frame and sends it [`requests`]: the current object in
//! the simple, near-wall and in-box scenes (IK, collision checks, the stage planners, the
//! Cartesian descents). Their ids ([`FIRST_ID`] and up) never match a job of the app, so the
//! app ignores their replies. Not here: spawning the worker (`crate::worker`) or sending.

use flexgrasp_core::mesh::TriangleMesh;

use crate::planner::PlanRequest;
use crate::scenes::{AlgorithmKey, GoalChoice, GripperKey, MeshData, SceneKey};

/// The first id of a warm-up request; the app's ids count up from 1 and never get here.
pub const FIRST_ID: u32 = u32::MAX - 15;

/// Scenes the warm-up plans in.
pub const SCENES: [SceneKey; 3] = [SceneKey::Simple, SceneKey::NearWall, SceneKey::InBox];

/// Time limit (s) of a warm-up plan: enough to warm up, short enough not to hold up a real
/// plan queued behind it.
pub const TIMEOUT_SECS: f64 = 2.0;

/// Whether `id` is a warm-up request's.
pub fn is_warm_up(id: u32) -> bool {
    id >= FIRST_ID
}

/// The warm-up plans: `mesh` (the page's current object) with `gripper` to goal a in each of
/// [`SCENES`].
pub fn requests(mesh: &TriangleMesh, gripper: GripperKey) -> Vec<PlanRequest> {
    let mesh = MeshData::from_mesh(mesh);
    SCENES
        .iter()
        .zip(FIRST_ID..)
        .map(|(&scene, id)| PlanRequest {
            id,
            scene,
            object_name: "warm-up".to_owned(),
            mesh: mesh.clone(),
            gripper,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named("a".to_owned()),
            seed: 0,
            timeout_secs: TIMEOUT_SECS,
            copies: 0,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::run_plan;

    #[test]
    fn the_warm_up_plans_the_cube_in_every_scene_under_ids_the_app_never_uses() {
        let cube = crate::objects::BUILTIN_FILES[0].load().expect("cube").mesh;
        let requests = requests(&cube, GripperKey::TwoFingerAdaptive);
        assert_eq!(requests.len(), SCENES.len());
        for request in &requests {
            assert!(is_warm_up(request.id));
            let outcome = run_plan(request, &|| 0.0, &|| false, &mut |_| {});
            assert!(outcome.success, "{:?}: {}", request.scene, outcome.error);
        }
        assert!(!is_warm_up(1) && !is_warm_up(1_000_000));
    }
}
