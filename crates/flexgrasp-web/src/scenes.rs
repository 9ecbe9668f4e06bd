//! The page's task choices: the built-in scenes (embedded from `assets/scenes/`), grippers,
//! algorithms and goals, and the page's mesh as plain data that crosses the worker boundary.
//!
//! Everything here is platform-free and serialisable; it builds the [`ResolvedScene`] that both
//! the page (for drawing) and the planning worker (for planning) use, with the object the user
//! chose (and painted) in place of the scene's own.

use flexgrasp_core::mesh::{Rgba, TriangleMesh};
use flexgrasp_core::scene::{ResolvedScene, Scene, SceneShape};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A built-in scene of the "Scene" list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SceneKey {
    /// Thesis 5.2.1: a cube on a table.
    #[default]
    Simple,
    /// Thesis 5.2.2: a bottle next to a wall.
    NearWall,
    /// Thesis 5.2.3: a cylinder in an open box.
    InBox,
    /// Thesis 5.4: stacking cubes inside walls (several picks in sequence).
    BuildStructure,
    /// Thesis 5.5: two arms and conveyors.
    IndustryLine,
}

impl SceneKey {
    /// Every scene, in the order of the page's list.
    pub const ALL: [SceneKey; 5] = [
        SceneKey::Simple,
        SceneKey::NearWall,
        SceneKey::InBox,
        SceneKey::BuildStructure,
        SceneKey::IndustryLine,
    ];

    /// The name in the URL and the option value.
    pub fn name(self) -> &'static str {
        match self {
            SceneKey::Simple => "simple",
            SceneKey::NearWall => "near_wall",
            SceneKey::InBox => "in_box",
            SceneKey::BuildStructure => "build_structure",
            SceneKey::IndustryLine => "industry_line",
        }
    }

    /// The label in the list.
    pub fn label(self) -> &'static str {
        match self {
            SceneKey::Simple => "Simple",
            SceneKey::NearWall => "Near wall",
            SceneKey::InBox => "In box",
            SceneKey::BuildStructure => "Build structure",
            SceneKey::IndustryLine => "Industry line",
        }
    }

    /// The scene called `name`.
    pub fn from_name(name: &str) -> Option<SceneKey> {
        Self::ALL.into_iter().find(|key| key.name() == name)
    }

    /// The scene's JSON, if the repository has it.
    pub fn json(self) -> Option<&'static str> {
        Some(match self {
            SceneKey::Simple => include_str!("../../../assets/scenes/simple.json"),
            SceneKey::NearWall => include_str!("../../../assets/scenes/near_wall.json"),
            SceneKey::InBox => include_str!("../../../assets/scenes/in_box.json"),
            SceneKey::IndustryLine => include_str!("../../../assets/scenes/industry_line.json"),
            SceneKey::BuildStructure => include_str!("../../../assets/scenes/build_structure.json"),
        })
    }

    /// Whether the "Objects" count applies: the scenes with one object on a table and one arm
    /// (the tower has its own cubes, the industry line hands its one bar over).
    pub fn takes_copies(self) -> bool {
        matches!(
            self,
            SceneKey::Simple | SceneKey::NearWall | SceneKey::InBox
        )
    }

    /// Whether the page can plan in it.
    pub fn available(self) -> bool {
        self.json().is_some()
    }

    /// The scene, parsed and resolved with its own objects.
    pub fn resolve(self) -> Result<ResolvedScene, String> {
        let json = self
            .json()
            .ok_or_else(|| format!("the {} scene is not available yet", self.label()))?;
        Scene::from_json(json)
            .and_then(|scene| scene.resolve_builtin())
            .map_err(|error| format!("the {} scene cannot be read: {error}", self.label()))
    }
}

/// A built-in gripper of the "Gripper" list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GripperKey {
    /// The two-finger adaptive gripper.
    #[default]
    TwoFingerAdaptive,
    /// The Festo-like three-finger parallel gripper.
    ThreeFingerParallel,
    /// The Robotiq three-finger gripper (basic and pinch modes).
    RobotiqThreeFinger,
}

impl GripperKey {
    /// Every gripper, in the order of the page's list.
    pub const ALL: [GripperKey; 3] = [
        GripperKey::TwoFingerAdaptive,
        GripperKey::ThreeFingerParallel,
        GripperKey::RobotiqThreeFinger,
    ];

    /// The core's built-in name (also the URL and option value).
    pub fn name(self) -> &'static str {
        match self {
            GripperKey::TwoFingerAdaptive => "two_finger_adaptive",
            GripperKey::ThreeFingerParallel => "three_finger_parallel",
            GripperKey::RobotiqThreeFinger => "robotiq_three_finger",
        }
    }

    /// The label in the list.
    pub fn label(self) -> &'static str {
        match self {
            GripperKey::TwoFingerAdaptive => "Two-finger adaptive",
            GripperKey::ThreeFingerParallel => "Three-finger parallel",
            GripperKey::RobotiqThreeFinger => "Robotiq three-finger",
        }
    }

    /// The gripper called `name`.
    pub fn from_name(name: &str) -> Option<GripperKey> {
        Self::ALL.into_iter().find(|key| key.name() == name)
    }
}

/// The grasp planner of the "Algorithm" list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AlgorithmKey {
    /// Face pairs and triples of the mesh (thesis 4.3).
    #[default]
    Analytical,
    /// A grasp dataset generated for the object and gripper (thesis 4.2).
    Dataset,
}

impl AlgorithmKey {
    /// Both, in the order of the page's list.
    pub const ALL: [AlgorithmKey; 2] = [AlgorithmKey::Analytical, AlgorithmKey::Dataset];

    /// The CLI's name (also the URL and option value).
    pub fn name(self) -> &'static str {
        match self {
            AlgorithmKey::Analytical => "analytical",
            AlgorithmKey::Dataset => "dataset",
        }
    }

    /// The label in the list.
    pub fn label(self) -> &'static str {
        match self {
            AlgorithmKey::Analytical => "Analytical",
            AlgorithmKey::Dataset => "Dataset",
        }
    }

    /// The algorithm called `name`.
    pub fn from_name(name: &str) -> Option<AlgorithmKey> {
        Self::ALL.into_iter().find(|key| key.name() == name)
    }
}

/// Where the object goes: a named goal of the scene or a point clicked on the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalChoice {
    /// A scene goal, `a` … `d`.
    Named(String),
    /// A custom goal: the object's base at this point (m, world), upright.
    Custom([f64; 3]),
}

impl Default for GoalChoice {
    fn default() -> Self {
        GoalChoice::Named("a".to_owned())
    }
}

impl GoalChoice {
    /// `a` … `d`, or `custom`.
    pub fn label(&self) -> String {
        match self {
            GoalChoice::Named(name) => name.clone(),
            GoalChoice::Custom(_) => "custom".to_owned(),
        }
    }
}

/// The named goals the page offers.
pub const GOAL_NAMES: [&str; 4] = ["a", "b", "c", "d"];

/// A triangle mesh as flat arrays (what crosses the worker boundary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MeshData {
    /// x, y, z per vertex (m).
    pub positions: Vec<f32>,
    /// Three vertex indices per face.
    pub triangles: Vec<u32>,
    /// r, g, b, a per face.
    pub colors: Vec<f32>,
    /// Per face: forbidden (painted red).
    pub forbidden: Vec<bool>,
}

impl MeshData {
    /// The arrays of `mesh`.
    pub fn from_mesh(mesh: &TriangleMesh) -> MeshData {
        MeshData {
            positions: mesh.positions().iter().flat_map(|p| p.to_array()).collect(),
            triangles: mesh.triangles().iter().flatten().copied().collect(),
            colors: mesh.colors().iter().flat_map(|c| c.0).collect(),
            forbidden: mesh.forbidden().to_vec(),
        }
    }

    /// The mesh again; arrays of the wrong length, indices out of range or coordinates that are
    /// not finite are refused with a reason (never a panic).
    pub fn to_mesh(&self) -> Result<TriangleMesh, String> {
        let faces = self.forbidden.len();
        if !self.positions.len().is_multiple_of(3)
            || self.triangles.len() != 3 * faces
            || self.colors.len() != 4 * faces
        {
            return Err("the mesh arrays have inconsistent lengths".to_owned());
        }
        if faces == 0 {
            return Err("the mesh has no faces".to_owned());
        }
        if self.positions.iter().any(|v| !v.is_finite()) {
            return Err("the mesh has coordinates that are not finite".to_owned());
        }
        let vertices = self.positions.len() / 3;
        if self.triangles.iter().any(|&i| i as usize >= vertices) {
            return Err("the mesh has a vertex index out of range".to_owned());
        }
        let positions = self
            .positions
            .chunks_exact(3)
            .map(|p| Vec3::new(p[0], p[1], p[2]))
            .collect();
        let triangles = self
            .triangles
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        let colors = self
            .colors
            .chunks_exact(4)
            .map(|c| Rgba([c[0], c[1], c[2], c[3]]))
            .collect();
        Ok(TriangleMesh::from_clean_parts(
            positions,
            triangles,
            colors,
            self.forbidden.clone(),
        ))
    }
}

/// `mesh` moved so that it rests on z = 0 with its footprint centred on the origin (how scene
/// objects stand on their pose); meshes already standing so (the built-ins) are returned as
/// they are, bit for bit.
pub fn standing(mesh: TriangleMesh) -> TriangleMesh {
    standing_at(mesh, 0.0)
}

/// The move (m, in the object's frame) that puts a mesh with bounds `(min, max)` on its footprint
/// centred on the origin with its lowest point at `bottom_z`: what [`standing_at`] adds to every
/// vertex, zero when every component is under 0.1 mm (the mesh is taken as standing already).
pub fn standing_offset((min, max): (Vec3, Vec3), bottom_z: f32) -> Vec3 {
    let offset = Vec3::new(
        -0.5 * (min.x + max.x),
        -0.5 * (min.y + max.y),
        bottom_z - min.z,
    );
    if offset.abs().max_element() < 1e-4 {
        Vec3::ZERO
    } else {
        offset
    }
}

/// `mesh` with its footprint centred on the origin and its lowest point at `bottom_z` (m, in
/// its own frame); returned as it is when it already stands so.
pub fn standing_at(mesh: TriangleMesh, bottom_z: f32) -> TriangleMesh {
    let offset = standing_offset(mesh.bounds(), bottom_z);
    if offset == Vec3::ZERO {
        return mesh;
    }
    let (positions, triangles, colors, forbidden) = mesh.into_parts();
    let positions = positions.into_iter().map(|p| p + offset).collect();
    TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden)
}

/// `resolved` with its first object replaced by `mesh`, standing where the scene's own object
/// stands: on z = 0 of the pose for a built-in object, with its bottom where the scene's shape
/// has it otherwise (the industry line's bar is a box centred on its pose).
pub fn with_object(mut resolved: ResolvedScene, mesh: TriangleMesh) -> ResolvedScene {
    if let Some(first) = resolved.object_meshes.first_mut() {
        *first = standing_at(mesh, object_bottom_z(first));
    }
    resolved
}

/// Where (m, z in its own frame) a scene object's bottom is: objects put in its place stand
/// with their lowest point there ([`with_object`]).
pub fn object_bottom_z(scene_object: &TriangleMesh) -> f32 {
    scene_object.bounds().0.z
}

/// The most objects the "Objects" count places (one per goal a–d).
pub const MAX_OBJECTS: usize = GOAL_NAMES.len();
/// Distance kept between the centres of objects on the table, and from goals (m): room for the
/// built-in objects (at most 8 cm wide) and the fingers around them.
pub const COPY_SPACING_M: f32 = 0.15;
/// Clearance of a copy's centre from an obstacle standing on the table (m).
const COPY_CLEARANCE_M: f32 = 0.07;
/// Distance kept between a copy and the way (in plan) from an arm's base to another object, and
/// between an object and the way to a copy (m).
const COPY_WAY_CLEARANCE_M: f32 = 0.12;
/// The reach band of the arm's base (m, horizontal) where copies are put.
const COPY_REACH_M: (f32, f32) = (0.35, 0.75);

/// Up to `count` free spots (m, world; where an object's base goes) on the table under the
/// scene's first object: on a 5 cm grid over the table top, at least [`COPY_SPACING_M`] from
/// every object and goal, clear of the boxes standing on the table (walls, a box's sides), off
/// the way from the arm's base to every other object (and no object on the way to it), within
/// the arm's reach band, nearest to the first object first. Depends on the scene only, so the
/// page and the worker find the same spots. Fewer (or none) when the table is full or there is
/// no table under the object.
pub fn free_spots(resolved: &ResolvedScene, count: usize) -> Vec<Vec3> {
    let scene = &resolved.scene;
    let Some(first) = scene.objects.first() else {
        return Vec::new();
    };
    let at = first.pose.position;
    let upright = |body: &flexgrasp_core::scene::SceneBody| {
        body.pose.rotation.angle_between(glam::Quat::IDENTITY) < 1e-3
    };
    let half_size =
        |size: &[f64; 3]| Vec3::new(size[0] as f32, size[1] as f32, size[2] as f32) * 0.5;
    // The table: an upright box whose top is the object's base, under it.
    let Some((centre, half)) = scene.obstacles.iter().find_map(|body| match &body.shape {
        SceneShape::Box { size } if upright(body) => {
            let half = half_size(size);
            let c = body.pose.position;
            let on_top = (c.z + half.z - at.z).abs() < 0.01;
            let inside = (at.x - c.x).abs() <= half.x && (at.y - c.y).abs() <= half.y;
            (on_top && inside).then_some((c, half))
        }
        _ => None,
    }) else {
        return Vec::new();
    };
    let top = centre.z + half.z;
    let blocked = |p: Vec3| {
        scene.obstacles.iter().any(|body| match &body.shape {
            SceneShape::Plane {} => false,
            SceneShape::Box { size } if upright(body) => {
                let h = half_size(size);
                let c = body.pose.position;
                let above = c.z + h.z > top + 1e-3 && c.z - h.z < top + 0.3;
                above
                    && (p.x - c.x).abs() < h.x + COPY_CLEARANCE_M
                    && (p.y - c.y).abs() < h.y + COPY_CLEARANCE_M
            }
            // Anything else near the table: kept well away from.
            _ => body.pose.position.distance(p) < 0.3,
        })
    };
    let reach = |p: Vec3| {
        scene.robots.iter().any(|r| {
            let base = r.base.position;
            let d = Vec2::new(p.x - base.x, p.y - base.y).length();
            (COPY_REACH_M.0..=COPY_REACH_M.1).contains(&d)
        })
    };
    let step = 0.05;
    let margin = 0.06;
    let steps = |h: f32| ((2.0 * (h - margin)) / step).floor().max(0.0) as i32;
    let mut candidates = Vec::new();
    for i in 0..=steps(half.x) {
        for j in 0..=steps(half.y) {
            let p = Vec3::new(
                centre.x - half.x + margin + i as f32 * step,
                centre.y - half.y + margin + j as f32 * step,
                top,
            );
            if reach(p) && !blocked(p) {
                candidates.push(p);
            }
        }
    }
    candidates.sort_by(|a, b| {
        let key = |p: &Vec3| Vec2::new(p.x - at.x, p.y - at.y).length();
        key(a)
            .total_cmp(&key(b))
            .then(a.x.total_cmp(&b.x))
            .then(a.y.total_cmp(&b.y))
    });
    let mut taken: Vec<Vec3> = scene
        .objects
        .iter()
        .map(|o| o.pose.position)
        .chain(scene.goals.values().map(|g| g.position))
        .collect();
    // The arm reaches each object over the table from its base: no copy under that way, and no
    // object under the way to a copy.
    let bases: Vec<Vec2> = scene
        .robots
        .iter()
        .map(|r| Vec2::new(r.base.position.x, r.base.position.y))
        .collect();
    let flat = |p: Vec3| Vec2::new(p.x, p.y);
    let off_the_way = |p: Vec2, to: Vec2| {
        bases
            .iter()
            .all(|&base| distance_to_segment(p, base, to) >= COPY_WAY_CLEARANCE_M)
    };
    let objects: Vec<Vec2> = scene
        .objects
        .iter()
        .map(|o| flat(o.pose.position))
        .collect();
    let mut spots: Vec<Vec3> = Vec::new();
    for p in candidates {
        if spots.len() == count {
            break;
        }
        let apart = taken
            .iter()
            .all(|q| flat(p).distance(flat(*q)) >= COPY_SPACING_M - 1e-4);
        let standing = objects
            .iter()
            .copied()
            .chain(spots.iter().map(|s| flat(*s)));
        let clear = standing
            .collect::<Vec<_>>()
            .iter()
            .all(|&q| off_the_way(flat(p), q) && off_the_way(q, flat(p)));
        if apart && clear {
            spots.push(p);
            taken.push(p);
        }
    }
    spots
}

/// The distance from `p` to the segment from `a` to `b` (m).
fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance(a + t * ab)
}

/// `resolved` with `copies` more copies of its first object (its shape, mesh and paint) at
/// [`free_spots`], named `<name>_2`, `<name>_3`, …
pub fn with_copies(mut resolved: ResolvedScene, copies: usize) -> ResolvedScene {
    let (Some(first), Some(mesh)) = (
        resolved.scene.objects.first().cloned(),
        resolved.object_meshes.first().cloned(),
    ) else {
        return resolved;
    };
    for (k, spot) in free_spots(&resolved, copies).into_iter().enumerate() {
        let mut body = first.clone();
        body.name = format!("{}_{}", first.name, k + 2);
        body.pose.position = spot;
        resolved.scene.objects.push(body);
        resolved.object_meshes.push(mesh.clone());
    }
    resolved
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_available_scene_resolves_with_an_object_and_goals_a_to_d() {
        for key in SceneKey::ALL {
            if !key.available() {
                continue;
            }
            let resolved = key.resolve().expect("resolves");
            assert!(!resolved.object_meshes.is_empty(), "{key:?}");
            for goal in GOAL_NAMES {
                assert!(resolved.scene.goals.contains_key(goal), "{key:?} {goal}");
            }
            assert_eq!(SceneKey::from_name(key.name()), Some(key));
        }
    }

    #[test]
    fn mesh_data_round_trips_and_refuses_bad_arrays() {
        let mesh = flexgrasp_core::shapes::BuiltinObject::Bottle.mesh();
        let data = MeshData::from_mesh(&mesh);
        let back = data.to_mesh().expect("valid");
        assert_eq!(back.positions(), mesh.positions());
        assert_eq!(back.forbidden(), mesh.forbidden());
        let mut bad = data.clone();
        bad.triangles[0] = u32::MAX;
        assert!(bad.to_mesh().is_err());
        let mut bad = data.clone();
        bad.positions[1] = f32::NAN;
        assert!(bad.to_mesh().is_err());
        let mut bad = data;
        bad.colors.pop();
        assert!(bad.to_mesh().is_err());
        assert!(MeshData::default().to_mesh().is_err());
    }

    #[test]
    fn built_in_objects_already_stand_and_others_are_moved_onto_the_pose() {
        let cube = flexgrasp_core::shapes::BuiltinObject::Cube.mesh();
        assert_eq!(standing(cube.clone()).positions(), cube.positions());
        let lifted = cube.transformed(&flexgrasp_core::math::Pose::from_position(Vec3::new(
            0.3, -0.2, 0.5,
        )));
        let (min, max) = standing(lifted).bounds();
        assert!(min.z.abs() < 1e-6 && (min.x + max.x).abs() < 1e-6);
    }

    #[test]
    fn the_page_object_stands_where_the_scene_object_stood() {
        let resolved = SceneKey::IndustryLine.resolve().expect("scene");
        let bar = resolved.object_meshes[0].clone();
        assert!(bar.bounds().0.z < -0.07, "the bar is centred on its pose");
        let again = with_object(resolved, bar.clone());
        assert_eq!(again.object_meshes[0].positions(), bar.positions());
        // A built-in cube put there instead stands on the bar's bottom, not on the pose.
        let cube = flexgrasp_core::shapes::BuiltinObject::Cube.mesh();
        let placed = with_object(again, cube);
        assert!((placed.object_meshes[0].bounds().0.z - bar.bounds().0.z).abs() < 1e-6);
    }

    #[test]
    fn copies_stand_on_the_table_apart_from_everything_and_clear_of_walls() {
        for key in [SceneKey::Simple, SceneKey::NearWall, SceneKey::InBox] {
            let resolved = key.resolve().expect("scene");
            let more = with_copies(resolved.clone(), MAX_OBJECTS - 1);
            assert_eq!(more.scene.objects.len(), MAX_OBJECTS, "{key:?}");
            assert_eq!(more.object_meshes.len(), MAX_OBJECTS);
            let z = resolved.scene.objects[0].pose.position.z;
            let placed: Vec<Vec3> = more.scene.objects.iter().map(|o| o.pose.position).collect();
            for (i, p) in placed.iter().enumerate() {
                assert!((p.z - z).abs() < 1e-6, "{key:?}: copy {i} not on the table");
                for q in placed.iter().skip(i + 1) {
                    assert!(
                        p.distance(*q) >= COPY_SPACING_M - 1e-3,
                        "{key:?}: {p} near {q}"
                    );
                }
                if i > 0 {
                    for goal in resolved.scene.goals.values() {
                        assert!(p.distance(goal.position) >= COPY_SPACING_M - 1e-3);
                    }
                }
            }
            let names: std::collections::BTreeSet<&str> =
                more.scene.objects.iter().map(|o| o.name.as_str()).collect();
            assert_eq!(names.len(), MAX_OBJECTS, "unique names");
            // Off the arm's way to the others, and the others off the way to it.
            let base = Vec2::ZERO;
            let flat: Vec<Vec2> = placed.iter().map(|p| Vec2::new(p.x, p.y)).collect();
            for (i, p) in flat.iter().enumerate() {
                for (j, q) in flat.iter().enumerate() {
                    if i != j {
                        assert!(distance_to_segment(*p, base, *q) >= 0.12 - 1e-4, "{key:?}");
                    }
                }
            }
            // The same spots every time (the page and the worker agree).
            assert_eq!(free_spots(&resolved, 3), free_spots(&resolved, 3));
        }
        // Near the wall: no copy within the wall's clearance.
        let near_wall = SceneKey::NearWall.resolve().expect("scene");
        for p in free_spots(&near_wall, 3) {
            assert!(
                p.x < 0.87 - COPY_CLEARANCE_M + 1e-4,
                "{p} too near the wall"
            );
        }
    }
}
