//! Scenes: the robots, obstacles, movable objects and goal poses of a planning problem, as the
//! JSON the CLI and the page share, plus import of Klamp't world XML (thesis appendix A.1).
//!
//! A [`Scene`] is plain data. Every body has a name (unique in the scene, used in collision
//! reports such as "link4 vs wall"), a [`SceneShape`] and a `pose` (`world_from_body`, the shared
//! `{"position": [x, y, z], "quaternion_xyzw": [x, y, z, w]}`). Boxes are centred on their pose,
//! cylinders run along its z axis and are centred on it, a plane is the half-space below the xy
//! plane of its pose (z ≤ 0: the ground for an identity pose), built-in objects rest on z = 0 of
//! their pose as in [`crate::shapes`], and a mesh file's vertices are scaled, then placed by the
//! pose. Lengths are metres. Mesh files stay references: the core cannot read files, so
//! [`Scene::resolve_meshes`] takes a loader from the caller (the CLI reads the disk, the page
//! fetches) and gives a [`ResolvedScene`] with every mesh built; built-in objects and primitives
//! need no loader. A URDF robot (`{"urdf": "path"}`) is likewise left to the caller to load.
//!
//! Example:
//!
//! ```json
//! {
//!   "name": "simple",
//!   "padding": 0.01,
//!   "robots": [{ "name": "iiwa", "model": "iiwa14", "gripper": "two_finger_adaptive",
//!                "home": [0, 0.4, 0, -1.3, 0, 0.9, 0] }],
//!   "obstacles": [
//!     { "name": "floor", "shape": { "plane": {} } },
//!     { "name": "table", "shape": { "box": { "size": [0.6, 1.2, 0.2] } },
//!       "pose": { "position": [0.6, 0, 0.1], "quaternion_xyzw": [0, 0, 0, 1] } }
//!   ],
//!   "objects": [
//!     { "name": "bottle", "shape": { "builtin": "bottle" },
//!       "pose": { "position": [0.6, -0.3, 0.2], "quaternion_xyzw": [0, 0, 0, 1] } },
//!     { "name": "mug", "shape": { "mesh": { "file": "meshes/mug.obj", "scale": 0.001 } } }
//!   ],
//!   "goals": { "a": { "position": [0.6, 0.3, 0.2], "quaternion_xyzw": [0, 0, 0, 1] } }
//! }
//! ```
//!
//! Errors are typed ([`SceneError`]): JSON problems carry the path of the offending value
//! (`obstacles[1].shape.box.size`), its line and column and serde's message; checks after
//! parsing (sizes, names, known built-ins) carry the path too.

use std::collections::BTreeMap;
use std::fmt;

use glam::{DMat3, DQuat, DVec3, Vec3};
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

use crate::gripper::BUILTIN_GRIPPERS;
use crate::math::Pose;
use crate::mesh::{DEFAULT_MESH_COLOR, Rgba, TriangleMesh};
use crate::robot::geometry::{Geometry, RobotGeometry};
use crate::robot::{BUILTIN_ROBOTS, RobotModel, rotation_from_rpy};
use crate::shapes::BuiltinObject;

/// The padding (m) of a scene that gives none: the clearance kept between the robot and the rest.
pub const DEFAULT_PADDING_M: f64 = 0.01;

fn default_padding() -> f64 {
    DEFAULT_PADDING_M
}

fn is_default<T: Default + PartialEq>(value: &T) -> bool {
    *value == T::default()
}

/// A planning scene (see the module documentation for the format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The scene's name.
    #[serde(default)]
    pub name: String,
    /// One line for users.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// Clearance (m) kept between the robot (links, gripper, held object) and everything else;
    /// [`DEFAULT_PADDING_M`] when not given. Bodies may add their own.
    #[serde(default = "default_padding")]
    pub padding: f64,
    /// The robots; planners move one at a time, the others stand still at their home.
    #[serde(default)]
    pub robots: Vec<SceneRobot>,
    /// Fixed bodies: terrain, tables, walls.
    #[serde(default)]
    pub obstacles: Vec<SceneBody>,
    /// Movable objects (to be grasped); their red faces are forbidden to the gripper.
    #[serde(default)]
    pub objects: Vec<SceneBody>,
    /// Named goal poses (`world_from_object` where an object is to be placed), e.g. `a` … `d`.
    #[serde(default)]
    pub goals: BTreeMap<String, Pose>,
}

/// A robot of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneRobot {
    /// Unique name.
    pub name: String,
    /// Which model: a built-in name or a URDF file.
    pub model: RobotModelRef,
    /// Where the robot's base stands (`world_from_base`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub base: Pose,
    /// The home configuration (rad / m, one value per joint); the model's own when not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub home: Option<Vec<f64>>,
    /// The built-in gripper on its flange (see [`BUILTIN_GRIPPERS`]), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gripper: Option<String>,
}

/// A robot model reference: `"iiwa14"` (a built-in, see [`BUILTIN_ROBOTS`]) or
/// `{"urdf": "path/to/robot.urdf"}` (kept as written; the caller loads the file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RobotModelRef {
    /// A built-in model by name.
    Builtin(String),
    /// A URDF file.
    Urdf(String),
}

impl Serialize for RobotModelRef {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            RobotModelRef::Builtin(name) => serializer.serialize_str(name),
            RobotModelRef::Urdf(path) => {
                use serde::ser::SerializeMap;
                let mut map = serializer.serialize_map(Some(1))?;
                map.serialize_entry("urdf", path)?;
                map.end()
            }
        }
    }
}

impl<'de> Deserialize<'de> for RobotModelRef {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ModelVisitor;
        impl<'de> Visitor<'de> for ModelVisitor {
            type Value = RobotModelRef;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(r#"a built-in robot name such as "iiwa14" or {"urdf": "file.urdf"}"#)
            }
            fn visit_str<E: de::Error>(self, name: &str) -> Result<RobotModelRef, E> {
                Ok(RobotModelRef::Builtin(name.to_owned()))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RobotModelRef, A::Error> {
                let mut path = None;
                while let Some(key) = map.next_key::<String>()? {
                    if key != "urdf" {
                        return Err(de::Error::unknown_field(&key, &["urdf"]));
                    }
                    if path.is_some() {
                        return Err(de::Error::duplicate_field("urdf"));
                    }
                    path = Some(map.next_value::<String>()?);
                }
                path.map(RobotModelRef::Urdf)
                    .ok_or_else(|| de::Error::missing_field("urdf"))
            }
        }
        deserializer.deserialize_any(ModelVisitor)
    }
}

/// A body of a scene: an obstacle or a movable object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneBody {
    /// Unique name (used in collision reports).
    pub name: String,
    /// Its shape.
    pub shape: SceneShape,
    /// Where it is (`world_from_body`); the world origin when not given.
    #[serde(default, skip_serializing_if = "is_default")]
    pub pose: Pose,
    /// Extra clearance (m) around this body, added to the robot's padding; none when not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub padding: Option<f64>,
    /// The colour to draw it in (RGBA in [0, 1]); a mesh keeps its own colours when not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub color: Option<Rgba>,
}

impl SceneBody {
    /// A body with no padding or colour of its own.
    pub fn new(name: impl Into<String>, shape: SceneShape, pose: Pose) -> Self {
        Self {
            name: name.into(),
            shape,
            pose,
            padding: None,
            color: None,
        }
    }
}

/// The shape of a scene body, in the body frame (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SceneShape {
    /// `{"box": {"size": [sx, sy, sz]}}`: a box of full side lengths `size`, centred on the pose.
    Box {
        /// Side lengths along x, y, z.
        size: [f64; 3],
    },
    /// `{"sphere": {"radius": r}}`, centred on the pose.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// `{"cylinder": {"radius": r, "length": l}}`: along the pose's z axis, centred on it.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length.
        length: f64,
    },
    /// `{"plane": {}}`: the half-space z ≤ 0 of the pose (obstacles only).
    Plane {},
    /// `{"mesh": {"file": "...", "scale": s}}`: a mesh file (OBJ, OFF, STL), resolved by the
    /// caller.
    Mesh(MeshFile),
    /// `{"builtin": "bottle"}`: a built-in object by file stem (see [`BuiltinObject`]), resting
    /// on z = 0 of the pose.
    Builtin(String),
}

/// A reference to a mesh file and the scale applied to its vertices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshFile {
    /// The file as written (relative to the scene file, by the caller's convention).
    pub file: String,
    /// Scale applied to the file's vertices: a number or `[sx, sy, sz]` (1 when not given).
    #[serde(default, skip_serializing_if = "Scale::is_one")]
    pub scale: Scale,
}

/// A per-axis scale, written as one number when uniform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale(pub [f64; 3]);

impl Default for Scale {
    fn default() -> Self {
        Scale([1.0; 3])
    }
}

impl Scale {
    /// A uniform scale.
    pub const fn uniform(factor: f64) -> Self {
        Scale([factor; 3])
    }

    /// Whether all three factors are equal.
    pub fn is_uniform(&self) -> bool {
        self.0[0] == self.0[1] && self.0[1] == self.0[2]
    }

    fn is_one(&self) -> bool {
        *self == Scale::default()
    }
}

impl Serialize for Scale {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        if self.is_uniform() {
            serializer.serialize_f64(self.0[0])
        } else {
            self.0.serialize(serializer)
        }
    }
}

impl<'de> Deserialize<'de> for Scale {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ScaleVisitor;
        impl<'de> Visitor<'de> for ScaleVisitor {
            type Value = Scale;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a scale factor or [sx, sy, sz]")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Scale, E> {
                Ok(Scale::uniform(v))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Scale, E> {
                Ok(Scale::uniform(v as f64))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Scale, E> {
                Ok(Scale::uniform(v as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Scale, A::Error> {
                let values = <[f64; 3]>::deserialize(de::value::SeqAccessDeserializer::new(seq))?;
                Ok(Scale(values))
            }
        }
        deserializer.deserialize_any(ScaleVisitor)
    }
}

impl SceneShape {
    /// The built-in object a [`SceneShape::Builtin`] names (`None` for other shapes or an
    /// unknown name).
    pub fn builtin_object(&self) -> Option<BuiltinObject> {
        match self {
            SceneShape::Builtin(name) => BuiltinObject::from_file_stem(name),
            _ => None,
        }
    }

    /// The same primitive as a robot [`Geometry`] (centred, cylinders along z); `None` for a
    /// plane, a mesh or a built-in object.
    pub fn primitive_geometry(&self) -> Option<Geometry> {
        Some(match *self {
            SceneShape::Box { size } => Geometry::Box {
                size: DVec3::from_array(size),
            },
            SceneShape::Sphere { radius } => Geometry::Sphere { radius },
            SceneShape::Cylinder { radius, length } => Geometry::Cylinder { radius, length },
            _ => return None,
        })
    }

    /// Why the shape is unusable, or `None`.
    fn problem(&self) -> Option<String> {
        if let Some(geometry) = self.primitive_geometry() {
            return geometry.problem();
        }
        match self {
            SceneShape::Mesh(mesh) => {
                if mesh.file.trim().is_empty() {
                    Some("the mesh file name is empty".into())
                } else if mesh.scale.0.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                    Some(format!(
                        "scale must be positive, got {:?} (mirrored meshes are not supported)",
                        mesh.scale.0
                    ))
                } else {
                    None
                }
            }
            SceneShape::Builtin(name) => BuiltinObject::from_file_stem(name).is_none().then(|| {
                let known: Vec<&str> = BuiltinObject::ALL.iter().map(|o| o.file_stem()).collect();
                format!(
                    "unknown built-in object '{name}' (known: {})",
                    known.join(", ")
                )
            }),
            _ => None,
        }
    }
}

/// Why a scene could not be read, checked or resolved.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SceneError {
    /// The text is not valid JSON or a value does not have the expected form.
    #[error("scene JSON, {path} (line {line}, column {column}): {message}")]
    Json {
        /// Where, as a path from the root (`$.obstacles[1].shape.box.size`).
        path: String,
        /// Line (1-based).
        line: usize,
        /// Column (1-based).
        column: usize,
        /// What is wrong (serde's words).
        message: String,
    },
    /// A value parsed but is out of range or inconsistent.
    #[error("scene, {path}: {detail}")]
    Invalid {
        /// Where, e.g. `$.objects[0].shape`.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// A Klamp't world file could not be imported.
    #[error("Klamp't world XML, line {line}: {detail}")]
    Klampt {
        /// Line (1-based).
        line: u32,
        /// What is wrong.
        detail: String,
    },
    /// A robot's URDF could not be read or parsed.
    #[error("robot '{robot}': URDF '{file}' could not be used: {message}")]
    Urdf {
        /// The robot's name.
        robot: String,
        /// The file referred to.
        file: String,
        /// What went wrong.
        message: String,
    },
    /// A mesh the scene refers to could not be built.
    #[error("body '{body}': mesh '{file}' could not be used: {message}")]
    Mesh {
        /// The body's name.
        body: String,
        /// The file (or built-in) referred to.
        file: String,
        /// What went wrong.
        message: String,
    },
}

impl Scene {
    /// Reads and checks a scene (see the module documentation for the format).
    pub fn from_json(text: &str) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_str(text).map_err(|error| {
            let (line, column) = (error.line(), error.column());
            SceneError::Json {
                path: json_path_at(text, line, column),
                line,
                column,
                message: strip_position(&error.to_string()),
            }
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// The scene as pretty-printed JSON (reads back with [`Scene::from_json`]).
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialisation cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks what the types cannot: positive sizes and paddings, unique non-empty names, known
    /// built-in objects, robots and grippers, home configurations of the right length, no plane
    /// among the objects.
    pub fn validate(&self) -> Result<(), SceneError> {
        let invalid = |path: String, detail: String| Err(SceneError::Invalid { path, detail });
        if !(self.padding.is_finite() && self.padding >= 0.0) {
            return invalid(
                "$.padding".into(),
                format!("must be a non-negative length (m), got {}", self.padding),
            );
        }
        let mut names: Vec<(String, String)> = Vec::new();
        let mut check_name = |name: &str, path: String| {
            if name.trim().is_empty() {
                return invalid(path, "the name is empty".into());
            }
            if let Some((_, first)) = names.iter().find(|(n, _)| *n == name) {
                return invalid(
                    path,
                    format!("the name '{name}' is already used by {first}"),
                );
            }
            names.push((name.to_owned(), path));
            Ok(())
        };
        for (i, robot) in self.robots.iter().enumerate() {
            let at = |field: &str| format!("$.robots[{i}].{field}");
            check_name(&robot.name, at("name"))?;
            if let RobotModelRef::Builtin(model) = &robot.model {
                let Some(built) = crate::robot::builtin(model) else {
                    return invalid(
                        at("model"),
                        format!(
                            "unknown built-in robot '{model}' (known: {}; or give {{\"urdf\": \"file\"}})",
                            BUILTIN_ROBOTS.join(", ")
                        ),
                    );
                };
                if let Some(home) = &robot.home
                    && home.len() != built.dof()
                {
                    return invalid(
                        at("home"),
                        format!(
                            "has {} values, but the {model} has {} joints",
                            home.len(),
                            built.dof()
                        ),
                    );
                }
            }
            if let Some(home) = &robot.home
                && let Some(k) = home.iter().position(|v| !v.is_finite())
            {
                return invalid(at(&format!("home[{k}]")), "must be a finite number".into());
            }
            if let Some(gripper) = &robot.gripper
                && !BUILTIN_GRIPPERS.contains(&gripper.as_str())
            {
                return invalid(
                    at("gripper"),
                    format!(
                        "unknown gripper '{gripper}' (known: {})",
                        BUILTIN_GRIPPERS.join(", ")
                    ),
                );
            }
        }
        for (list, bodies) in [("obstacles", &self.obstacles), ("objects", &self.objects)] {
            for (i, body) in bodies.iter().enumerate() {
                let at = |field: &str| format!("$.{list}[{i}].{field}");
                check_name(&body.name, at("name"))?;
                if let Some(detail) = body.shape.problem() {
                    return invalid(at("shape"), detail);
                }
                if list == "objects" && matches!(body.shape, SceneShape::Plane {}) {
                    return invalid(
                        at("shape"),
                        "a plane cannot be a movable object (make it an obstacle)".into(),
                    );
                }
                if let Some(padding) = body.padding
                    && !(padding.is_finite() && padding >= 0.0)
                {
                    return invalid(
                        at("padding"),
                        format!("must be a non-negative length (m), got {padding}"),
                    );
                }
                if !body.pose.position.is_finite() {
                    return invalid(at("pose.position"), "must be finite".into());
                }
            }
        }
        if let Some(name) = self.goals.keys().find(|name| name.trim().is_empty()) {
            return invalid(format!("$.goals.{name:?}"), "a goal needs a name".into());
        }
        Ok(())
    }

    /// The index of the obstacle called `name`.
    pub fn obstacle_index(&self, name: &str) -> Option<usize> {
        self.obstacles.iter().position(|b| b.name == name)
    }

    /// The index of the object called `name`.
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|b| b.name == name)
    }

    /// Every mesh file the scene refers to (each once, in order of appearance): what a caller
    /// must load before [`Scene::resolve_meshes`].
    pub fn mesh_files(&self) -> Vec<&str> {
        let mut files: Vec<&str> = Vec::new();
        for body in self.obstacles.iter().chain(&self.objects) {
            if let SceneShape::Mesh(mesh) = &body.shape
                && !files.contains(&mesh.file.as_str())
            {
                files.push(&mesh.file);
            }
        }
        files
    }

    /// Builds every mesh: `load` is called once per distinct file (as written in the scene) and
    /// returns the file's mesh unscaled; the scale is applied here. Built-in objects resolve in
    /// the core; objects given as primitives are tessellated (so every object has a mesh), and
    /// obstacle primitives stay primitives.
    pub fn resolve_meshes<E: fmt::Display>(
        &self,
        mut load: impl FnMut(&str) -> Result<TriangleMesh, E>,
    ) -> Result<ResolvedScene, SceneError> {
        self.validate()?;
        let mut cache: Vec<(String, TriangleMesh)> = Vec::new();
        let mut build =
            |body: &SceneBody, object: bool| -> Result<Option<TriangleMesh>, SceneError> {
                let error = |file: &str, message: String| SceneError::Mesh {
                    body: body.name.clone(),
                    file: file.to_owned(),
                    message,
                };
                let mesh = match &body.shape {
                    SceneShape::Mesh(reference) => {
                        let raw = match cache.iter().find(|(file, _)| *file == reference.file) {
                            Some((_, mesh)) => mesh.clone(),
                            None => {
                                let mesh = load(&reference.file)
                                    .map_err(|e| error(&reference.file, e.to_string()))?;
                                cache.push((reference.file.clone(), mesh.clone()));
                                mesh
                            }
                        };
                        scaled(raw, reference.scale)
                    }
                    SceneShape::Builtin(name) => match BuiltinObject::from_file_stem(name) {
                        Some(builtin) => builtin.mesh(),
                        None => return Err(error(name, "unknown built-in object".into())),
                    },
                    SceneShape::Plane {} => return Ok(None),
                    primitive if object => {
                        let color = body.color.unwrap_or(DEFAULT_MESH_COLOR);
                        primitive
                            .primitive_geometry()
                            .and_then(|g| g.triangle_mesh(color))
                            .ok_or_else(|| error("primitive", "could not be tessellated".into()))?
                    }
                    _ => return Ok(None),
                };
                Ok(Some(match body.color {
                    Some(color) if !object => repainted(mesh, color),
                    _ => mesh,
                }))
            };
        let obstacle_meshes = self
            .obstacles
            .iter()
            .map(|body| build(body, false))
            .collect::<Result<Vec<_>, _>>()?;
        let object_meshes = self
            .objects
            .iter()
            .map(|body| {
                build(body, true)?.ok_or_else(|| SceneError::Mesh {
                    body: body.name.clone(),
                    file: String::new(),
                    message: "an object needs a mesh".into(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ResolvedScene {
            scene: self.clone(),
            obstacle_meshes,
            object_meshes,
            robot_models: vec![None; self.robots.len()],
        })
    }

    /// [`Scene::resolve_meshes`] for scenes without mesh files (built-ins and primitives only);
    /// fails naming the first file otherwise.
    pub fn resolve_builtin(&self) -> Result<ResolvedScene, SceneError> {
        self.resolve_meshes(|file| {
            Err(format!(
                "'{file}' is a file: load it with the caller's loader (resolve_meshes)"
            ))
        })
    }
}

/// Applies a positive per-axis scale to a mesh (faces, colours and flags kept).
fn scaled(mesh: TriangleMesh, scale: Scale) -> TriangleMesh {
    if scale.is_uniform() {
        if scale.0[0] == 1.0 {
            return mesh;
        }
        return mesh.scaled(scale.0[0] as f32);
    }
    let factor = Vec3::new(scale.0[0] as f32, scale.0[1] as f32, scale.0[2] as f32);
    let (positions, triangles, colors, forbidden) = mesh.into_parts();
    let positions = positions.into_iter().map(|p| p * factor).collect();
    TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden)
}

/// Paints every face of a non-forbidden obstacle mesh `color` (obstacles have no forbidden faces
/// that matter; their colour is for drawing).
fn repainted(mesh: TriangleMesh, color: Rgba) -> TriangleMesh {
    let (positions, triangles, colors, forbidden) = mesh.into_parts();
    let colors = vec![color; colors.len()];
    TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden)
}

/// A scene with every mesh built, ready for [`crate::collision::CollisionWorld`].
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedScene {
    /// The scene.
    pub scene: Scene,
    /// One entry per obstacle: its mesh in the body frame (scaled) for mesh files and built-in
    /// objects, `None` for primitives and planes.
    pub obstacle_meshes: Vec<Option<TriangleMesh>>,
    /// One entry per object: its mesh in the object frame (scaled; primitives tessellated), with
    /// its forbidden faces.
    pub object_meshes: Vec<TriangleMesh>,
    /// One entry per robot: the model and geometry of a `{"urdf": file}` robot once
    /// [`ResolvedScene::load_urdf_robots`] has read it, `None` for built-in models.
    pub robot_models: Vec<Option<(RobotModel, RobotGeometry)>>,
}

impl ResolvedScene {
    /// Reads and parses the URDF of every `{"urdf": file}` robot, with `read(file)` (the
    /// caller's file system: the core has none), into [`ResolvedScene::robot_models`]. Collision
    /// meshes the URDF refers to are replaced by the convex hulls of their vertices,
    /// `mesh_points(urdf_file, mesh_filename)` (in the mesh file's units, before the URDF's
    /// scale); one that cannot be read fails, since a link without its shapes would collide
    /// with nothing.
    pub fn load_urdf_robots<E: fmt::Display>(
        &mut self,
        mut read: impl FnMut(&str) -> Result<String, E>,
        mut mesh_points: impl FnMut(&str, &str) -> Option<Vec<glam::DVec3>>,
    ) -> Result<(), SceneError> {
        self.robot_models.resize(self.scene.robots.len(), None);
        for (robot, slot) in self.scene.robots.iter().zip(&mut self.robot_models) {
            let RobotModelRef::Urdf(file) = &robot.model else {
                continue;
            };
            let error = |message: String| SceneError::Urdf {
                robot: robot.name.clone(),
                file: file.clone(),
                message,
            };
            let text = read(file).map_err(|e| error(e.to_string()))?;
            let (model, mut geometry) =
                RobotModel::from_urdf(&text).map_err(|e| error(e.to_string()))?;
            let mut missing = Vec::new();
            let unresolved = geometry.resolve_meshes(|reference| {
                let points = mesh_points(file, &reference.filename);
                if points.is_none() {
                    missing.push(reference.filename.clone());
                }
                points
            });
            if unresolved > 0 {
                return Err(error(format!(
                    "{unresolved} collision mesh(es) could not be read or have no volume (first: \
                     '{}')",
                    missing.first().map_or("?", String::as_str)
                )));
            }
            *slot = Some((model, geometry));
        }
        Ok(())
    }
}

/// Removes serde_json's " at line L column C" suffix (the position is reported separately).
fn strip_position(message: &str) -> String {
    match message.rfind(" at line ") {
        Some(at) if message[at..].contains(" column ") => message[..at].to_owned(),
        _ => message.to_owned(),
    }
}

/// The path (`$.a[2].b`) of the JSON value being read at `line`/`column` (1-based, as serde_json
/// reports them): a small scan of the text up to that point, keeping the open objects and arrays.
fn json_path_at(text: &str, line: usize, column: usize) -> String {
    enum Frame {
        Object {
            key: Option<String>,
            expect_key: bool,
        },
        Array {
            index: usize,
        },
    }
    let line_start = text
        .split_inclusive('\n')
        .take(line.saturating_sub(1))
        .map(str::len)
        .sum::<usize>();
    let end = (line_start + column.saturating_sub(1)).min(text.len());
    let bytes = text.as_bytes();
    let mut stack: Vec<Frame> = Vec::new();
    let mut i = 0;
    while i < end {
        match bytes[i] {
            b'"' => {
                let start = i + 1;
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    i += if bytes[i] == b'\\' { 2 } else { 1 };
                }
                let string = text.get(start..i.min(text.len())).unwrap_or_default();
                if let Some(Frame::Object { key, expect_key }) = stack.last_mut()
                    && *expect_key
                {
                    *key = Some(string.to_owned());
                    *expect_key = false;
                }
            }
            b'{' => stack.push(Frame::Object {
                key: None,
                expect_key: true,
            }),
            b'[' => stack.push(Frame::Array { index: 0 }),
            b'}' | b']' => {
                stack.pop();
            }
            b',' => match stack.last_mut() {
                Some(Frame::Object { key, expect_key }) => {
                    *key = None;
                    *expect_key = true;
                }
                Some(Frame::Array { index }) => *index += 1,
                None => {}
            },
            _ => {}
        }
        i += 1;
    }
    let mut path = String::from("$");
    for frame in &stack {
        match frame {
            Frame::Object { key: Some(key), .. } => {
                if key.chars().all(|c| c.is_alphanumeric() || c == '_') && !key.is_empty() {
                    path.push('.');
                    path.push_str(key);
                } else {
                    path.push_str(&format!("[{key:?}]"));
                }
            }
            Frame::Object { key: None, .. } => {}
            Frame::Array { index } => path.push_str(&format!("[{index}]")),
        }
    }
    path
}

// ---------------------------------------------------------------------------------------------
// Klamp't world XML

/// Something a Klamp't import could not carry over exactly, reported instead of silently dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct KlamptWarning {
    /// Line of the element (1-based).
    pub line: u32,
    /// What happened.
    pub message: String,
}

impl fmt::Display for KlamptWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl Scene {
    /// Imports a Klamp't world file (see [`Scene::from_klampt_xml_with_warnings`]), dropping the
    /// warnings.
    pub fn from_klampt_xml(text: &str) -> Result<Scene, SceneError> {
        Self::from_klampt_xml_with_warnings(text).map(|(scene, _)| scene)
    }

    /// Imports a Klamp't world file (thesis A.1; Klamp't manual, "World (.xml) file format"):
    ///
    /// - `<terrain file=".." scale=".." translation|position=".." rotate*=".." margin="..">` →
    ///   an obstacle with a mesh reference (OFF files stay references; `scale` is one number or
    ///   three), named by its `name` attribute or its file stem (`cube`, `cube_1`, …); `margin`
    ///   becomes the body's padding and `<display color>` its colour;
    /// - `<rigidObject name=".." file=".." position=".." rotate*="..">`, or with a
    ///   `<geometry mesh|file=".." scale=".." translate=".." margin="..">` child → an object (a
    ///   geometry `translate` is folded into the pose);
    /// - `<robot name=".." file=".." translation|position=".." rotate*=".." config="N q1 … qN">`
    ///   → a robot: `*.urdf` files become `{"urdf": file}`, KUKA / iiwa `.rob` files the built-in
    ///   `iiwa14`; `config` becomes the home configuration when it has one value per joint.
    ///
    /// Rotations (`rotation`: nine numbers, column-major; `rotateRPY`: roll pitch yaw with
    /// R = Rz·Ry·Rx; `rotateX|Y|Z`: an angle; `rotateMoment`: an exponential map) are applied
    /// in the order written, each about the world axes. Other elements (`<simulation>`,
    /// `<physics>`, …) are ignored. Robots get no gripper (Klamp't mounts it in the `.rob`).
    pub fn from_klampt_xml_with_warnings(
        text: &str,
    ) -> Result<(Scene, Vec<KlamptWarning>), SceneError> {
        let document = roxmltree::Document::parse(text).map_err(|error| SceneError::Klampt {
            line: error.pos().row,
            detail: error.to_string(),
        })?;
        let root = document.root_element();
        let line_of = |node: roxmltree::Node<'_, '_>| document.text_pos_at(node.range().start).row;
        if root.tag_name().name() != "world" {
            return Err(SceneError::Klampt {
                line: line_of(root),
                detail: format!(
                    "the root element is <{}>, expected <world>",
                    root.tag_name().name()
                ),
            });
        }
        let mut scene = Scene {
            name: "klampt_world".into(),
            description: "imported from a Klamp't world file".into(),
            padding: DEFAULT_PADDING_M,
            robots: Vec::new(),
            obstacles: Vec::new(),
            objects: Vec::new(),
            goals: BTreeMap::new(),
        };
        let mut warnings = Vec::new();
        let mut used_names: Vec<String> = Vec::new();
        let mut unique = |wanted: &str| {
            let mut name = wanted.to_owned();
            let mut k = 1;
            while used_names.contains(&name) {
                name = format!("{wanted}_{k}");
                k += 1;
            }
            used_names.push(name.clone());
            name
        };
        for element in root.children().filter(|n| n.is_element()) {
            let line = line_of(element);
            let fail = |detail: String| SceneError::Klampt { line, detail };
            match element.tag_name().name() {
                "terrain" => {
                    let file = element
                        .attribute("file")
                        .ok_or_else(|| fail("<terrain> needs a file attribute".into()))?;
                    let scale = match element.attribute("scale") {
                        Some(text) => {
                            klampt_scale(text).map_err(|d| fail(format!("scale: {d}")))?
                        }
                        None => Scale::default(),
                    };
                    let name = unique(element.attribute("name").unwrap_or(file_stem(file)));
                    let mut body = SceneBody::new(
                        name,
                        SceneShape::Mesh(MeshFile {
                            file: file.to_owned(),
                            scale,
                        }),
                        klampt_pose(element).map_err(fail)?,
                    );
                    body.padding = klampt_margin(element).map_err(fail)?;
                    body.color = klampt_color(element).map_err(fail)?;
                    scene.obstacles.push(body);
                }
                "rigidObject" => {
                    let mut pose = klampt_pose(element).map_err(fail)?;
                    let geometry = element
                        .children()
                        .find(|n| n.is_element() && n.tag_name().name() == "geometry");
                    let (file, scale, padding) = match (element.attribute("file"), geometry) {
                        (_, Some(geometry)) => {
                            let file = geometry
                                .attribute("mesh")
                                .or_else(|| geometry.attribute("file"))
                                .ok_or_else(|| {
                                    fail("<geometry> needs a mesh or file attribute".into())
                                })?;
                            let scale = match geometry.attribute("scale") {
                                Some(text) => {
                                    klampt_scale(text).map_err(|d| fail(format!("scale: {d}")))?
                                }
                                None => Scale::default(),
                            };
                            if let Some(text) = geometry.attribute("translate") {
                                let t = klampt_numbers(text, 3)
                                    .map_err(|d| fail(format!("translate: {d}")))?;
                                let offset = Vec3::new(t[0] as f32, t[1] as f32, t[2] as f32);
                                pose = pose * Pose::from_position(offset);
                            }
                            (file, scale, klampt_margin(geometry).map_err(fail)?)
                        }
                        (Some(file), None) => {
                            if file.to_ascii_lowercase().ends_with(".obj") {
                                warnings.push(KlamptWarning {
                                    line,
                                    message: format!(
                                        "'{file}' may be a Klamp't rigid-object file rather than a Wavefront OBJ: its geometry is left to the caller"
                                    ),
                                });
                            }
                            (file, Scale::default(), None)
                        }
                        (None, None) => {
                            return Err(fail(
                                "<rigidObject> needs a file attribute or a <geometry> child".into(),
                            ));
                        }
                    };
                    let name = unique(element.attribute("name").unwrap_or(file_stem(file)));
                    let mut body = SceneBody::new(
                        name,
                        SceneShape::Mesh(MeshFile {
                            file: file.to_owned(),
                            scale,
                        }),
                        pose,
                    );
                    body.padding = padding;
                    body.color = klampt_color(element).map_err(fail)?;
                    scene.objects.push(body);
                }
                "robot" => {
                    let file = element
                        .attribute("file")
                        .ok_or_else(|| fail("<robot> needs a file attribute".into()))?;
                    let lower = file.to_ascii_lowercase();
                    let stem = file_stem(&lower);
                    let model = if lower.ends_with(".urdf") {
                        RobotModelRef::Urdf(file.to_owned())
                    } else if stem.contains("kuka") || stem.contains("iiwa") {
                        RobotModelRef::Builtin(crate::robot::iiwa14::NAME.into())
                    } else {
                        return Err(fail(format!(
                            "robot file '{file}': only URDF files and the KUKA iiwa (kuka*.rob, iiwa*.rob) can be imported"
                        )));
                    };
                    let mut home = None;
                    if let Some(config) = element.attribute("config") {
                        let values =
                            klampt_config(config).map_err(|d| fail(format!("config: {d}")))?;
                        match &model {
                            RobotModelRef::Builtin(name) => {
                                let dof = crate::robot::builtin(name).map_or(0, |r| r.dof());
                                if values.len() == dof {
                                    home = Some(values);
                                } else {
                                    warnings.push(KlamptWarning {
                                        line,
                                        message: format!(
                                            "config has {} values, the {name} has {dof} joints: the model's home is used",
                                            values.len()
                                        ),
                                    });
                                }
                            }
                            RobotModelRef::Urdf(_) => home = Some(values),
                        }
                    }
                    let name = unique(element.attribute("name").unwrap_or("robot"));
                    scene.robots.push(SceneRobot {
                        name,
                        model,
                        base: klampt_pose(element).map_err(fail)?,
                        home,
                        gripper: None,
                    });
                }
                "simulation" | "display" | "appearance" | "goal" | "target" | "sensors" => {}
                other => warnings.push(KlamptWarning {
                    line,
                    message: format!("<{other}> is not imported"),
                }),
            }
        }
        scene.validate()?;
        Ok((scene, warnings))
    }
}

/// The file name without directories and extension.
fn file_stem(file: &str) -> &str {
    let name = file.rsplit(['/', '\\']).next().unwrap_or(file);
    match name.rfind('.') {
        Some(dot) if dot > 0 => &name[..dot],
        _ => name,
    }
}

/// Whitespace-separated numbers, exactly `count` of them.
fn klampt_numbers(text: &str, count: usize) -> Result<Vec<f64>, String> {
    let values = text
        .split_whitespace()
        .map(|word| {
            word.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("'{word}' is not a finite number"))
        })
        .collect::<Result<Vec<f64>, String>>()?;
    if values.len() != count {
        return Err(format!(
            "expected {count} numbers, got {} ('{text}')",
            values.len()
        ));
    }
    Ok(values)
}

/// A Klamp't scale: one number or three.
fn klampt_scale(text: &str) -> Result<Scale, String> {
    let count = text.split_whitespace().count();
    let values = klampt_numbers(text, if count == 1 { 1 } else { 3 })?;
    let scale = if values.len() == 1 {
        Scale::uniform(values[0])
    } else {
        Scale([values[0], values[1], values[2]])
    };
    if scale.0.iter().any(|s| *s <= 0.0) {
        return Err(format!("must be positive, got '{text}'"));
    }
    Ok(scale)
}

/// A Klamp't `Config`: `N q1 … qN`.
fn klampt_config(text: &str) -> Result<Vec<f64>, String> {
    let mut words = text.split_whitespace();
    let count = words
        .next()
        .and_then(|w| w.parse::<usize>().ok())
        .ok_or_else(|| format!("'{text}' does not start with the number of values"))?;
    let rest: Vec<&str> = words.collect();
    klampt_numbers(&rest.join(" "), count)
}

/// The `margin` attribute (m), if any.
fn klampt_margin(element: roxmltree::Node<'_, '_>) -> Result<Option<f64>, String> {
    element
        .attribute("margin")
        .map(|text| {
            let value = klampt_numbers(text, 1).map_err(|d| format!("margin: {d}"))?[0];
            if value < 0.0 {
                return Err(format!("margin must not be negative, got {value}"));
            }
            Ok(value)
        })
        .transpose()
}

/// The colour of a `<display color=..>` or `<appearance color=..>` child (RGB or RGBA), if any.
fn klampt_color(element: roxmltree::Node<'_, '_>) -> Result<Option<Rgba>, String> {
    let Some(text) = element
        .children()
        .filter(|n| matches!(n.tag_name().name(), "display" | "appearance"))
        .find_map(|n| n.attribute("color"))
    else {
        return Ok(None);
    };
    let count = text.split_whitespace().count();
    let values =
        klampt_numbers(text, if count == 3 { 3 } else { 4 }).map_err(|d| format!("color: {d}"))?;
    let alpha = values.get(3).copied().unwrap_or(1.0);
    Ok(Some(
        Rgba([values[0], values[1], values[2], alpha].map(|c| c as f32)).clamped(),
    ))
}

/// The pose of a Klamp't element: `translation` or `position`, then the rotation attributes in
/// document order, each applied about the world axes.
fn klampt_pose(element: roxmltree::Node<'_, '_>) -> Result<Pose, String> {
    let mut rotation = DQuat::IDENTITY;
    let mut position = DVec3::ZERO;
    for attribute in element.attributes() {
        let value = attribute.value();
        let name = attribute.name();
        let at = |d: String| format!("{name}: {d}");
        let turn = match name {
            "translation" | "position" => {
                let t = klampt_numbers(value, 3).map_err(at)?;
                position = DVec3::new(t[0], t[1], t[2]);
                continue;
            }
            "rotation" => {
                let m = klampt_numbers(value, 9).map_err(at)?;
                let matrix =
                    DMat3::from_cols_array(&[m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8]]);
                let quat = DQuat::from_mat3(&matrix);
                let check = DMat3::from_quat(quat);
                if !check.abs_diff_eq(matrix, 1e-4) {
                    return Err(at("is not a rotation matrix".into()));
                }
                quat
            }
            "rotateRPY" => {
                let r = klampt_numbers(value, 3).map_err(at)?;
                DQuat::from_mat3(&rotation_from_rpy(r[0], r[1], r[2]))
            }
            "rotateX" => DQuat::from_rotation_x(klampt_numbers(value, 1).map_err(at)?[0]),
            "rotateY" => DQuat::from_rotation_y(klampt_numbers(value, 1).map_err(at)?[0]),
            "rotateZ" => DQuat::from_rotation_z(klampt_numbers(value, 1).map_err(at)?[0]),
            "rotateMoment" => {
                let m = klampt_numbers(value, 3).map_err(at)?;
                DQuat::from_scaled_axis(DVec3::new(m[0], m[1], m[2]))
            }
            _ => continue,
        };
        rotation = (turn * rotation).normalize();
    }
    Ok(Pose::new(
        position.as_vec3(),
        rotation.as_quat().normalize(),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENES: [(&str, &str); 4] = [
        ("simple", include_str!("../../../assets/scenes/simple.json")),
        (
            "near_wall",
            include_str!("../../../assets/scenes/near_wall.json"),
        ),
        ("in_box", include_str!("../../../assets/scenes/in_box.json")),
        (
            "table_wall",
            include_str!("../../../assets/scenes/table_wall.json"),
        ),
    ];

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn example_scenes_parse_resolve_and_round_trip() {
        for (name, text) in SCENES {
            let scene = Scene::from_json(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(scene.name, name);
            assert!(!scene.robots.is_empty(), "{name}: no robot");
            assert!(!scene.objects.is_empty(), "{name}: no object");
            for goal in ["a", "b", "c", "d"] {
                assert!(scene.goals.contains_key(goal), "{name}: goal {goal}");
            }
            assert!(
                scene.mesh_files().is_empty(),
                "{name}: example scenes use built-ins"
            );
            let resolved = scene
                .resolve_builtin()
                .unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(resolved.object_meshes.len(), scene.objects.len());
            assert_eq!(resolved.obstacle_meshes.len(), scene.obstacles.len());
            let back = Scene::from_json(&scene.to_json()).expect("round trip");
            assert_eq!(back, scene, "{name}: JSON round trip");
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn every_shape_round_trips() {
        let text = r#"{
            "name": "all shapes",
            "padding": 0.02,
            "robots": [
                {"name": "kuka", "model": "iiwa14", "gripper": "two_finger_adaptive",
                 "base": {"position": [0, 0, 0.01], "quaternion_xyzw": [0, 0, 0, 1]}},
                {"name": "panda", "model": {"urdf": "robots/panda/panda.urdf"}, "home": [0, 0.1]}
            ],
            "obstacles": [
                {"name": "floor", "shape": {"plane": {}}},
                {"name": "table", "shape": {"box": {"size": [0.6, 1.2, 0.2]}},
                 "pose": {"position": [0.6, 0, 0.1], "quaternion_xyzw": [0, 0, 0, 1]},
                 "padding": 0.005, "color": [0.5, 0.4, 0.3, 1]},
                {"name": "ball", "shape": {"sphere": {"radius": 0.1}}},
                {"name": "post", "shape": {"cylinder": {"radius": 0.05, "length": 1}}},
                {"name": "rock", "shape": {"mesh": {"file": "rock.off", "scale": [1, 2, 0.5]}}},
                {"name": "cup", "shape": {"mesh": {"file": "cup.obj", "scale": 0.001}}}
            ],
            "objects": [
                {"name": "bottle", "shape": {"builtin": "bottle"}},
                {"name": "brick", "shape": {"box": {"size": [0.05, 0.1, 0.2]}}}
            ],
            "goals": {"a": {"position": [0.5, 0.2, 0.3], "quaternion_xyzw": [0, 0, 0.7071068, 0.7071068]}}
        }"#;
        let scene = Scene::from_json(text).expect("parses");
        assert_eq!(
            scene.robots[1].model,
            RobotModelRef::Urdf("robots/panda/panda.urdf".into())
        );
        assert_eq!(
            scene.obstacles[4].shape,
            SceneShape::Mesh(MeshFile {
                file: "rock.off".into(),
                scale: Scale([1.0, 2.0, 0.5])
            })
        );
        assert_eq!(scene.mesh_files(), vec!["rock.off", "cup.obj"]);
        let json = scene.to_json();
        assert!(
            json.contains(r#""scale": 0.001"#),
            "uniform scale as a number: {json}"
        );
        assert_eq!(Scene::from_json(&json).expect("back"), scene);
        // Defaults: padding, empty lists.
        let minimal = Scene::from_json(r#"{"name": "empty"}"#).expect("minimal");
        assert_eq!(minimal.padding, DEFAULT_PADDING_M);
        assert!(minimal.robots.is_empty() && minimal.goals.is_empty());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn errors_name_the_path() {
        let error = |text: &str| Scene::from_json(text).expect_err("must fail");
        let e = error(
            r#"{"name": "x", "obstacles": [
                {"name": "a", "shape": {"box": {"size": [1, 1, 1]}}},
                {"name": "b", "shape": {"box": {"sise": [1, 1, 1]}}}
            ]}"#,
        );
        match &e {
            SceneError::Json {
                path,
                line,
                message,
                ..
            } => {
                assert_eq!(path, "$.obstacles[1].shape.box.sise", "{e}");
                assert_eq!(*line, 3);
                assert!(message.contains("unknown field `sise`"), "{message}");
                assert!(!message.contains("at line"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        let e = error(r#"{"objects": [{"name": "o", "shape": {"sphere": {"radius": "big"}}}]}"#);
        assert!(
            matches!(&e, SceneError::Json { path, .. } if path == "$.objects[0].shape.sphere.radius"),
            "{e}"
        );
        let e = error(r#"{"robots": [{"name": "r", "model": {"urdf": 3}}]}"#);
        assert!(
            matches!(&e, SceneError::Json { path, .. } if path.starts_with("$.robots[0].model")),
            "{e}"
        );
        let e = error(r#"{"objects": [{"name": "o", "shape": {"builtin": "teapot"}}]}"#);
        assert!(
            matches!(&e, SceneError::Invalid { path, detail } if path == "$.objects[0].shape" && detail.contains("bottle")),
            "{e}"
        );
        let e = error(
            r#"{"obstacles": [{"name": "w", "shape": {"plane": {}}}],
                "objects": [{"name": "w", "shape": {"builtin": "cube"}}]}"#,
        );
        assert!(
            matches!(&e, SceneError::Invalid { path, detail } if path == "$.objects[0].name" && detail.contains("already used")),
            "{e}"
        );
        let e = error(r#"{"robots": [{"name": "r", "model": "iiwa14", "home": [0, 1]}]}"#);
        assert!(
            matches!(&e, SceneError::Invalid { path, .. } if path == "$.robots[0].home"),
            "{e}"
        );
        let e = error(r#"{"robots": [{"name": "r", "model": "ur5"}]}"#);
        assert!(
            e.to_string().contains("unknown built-in robot 'ur5'"),
            "{e}"
        );
        let e = error(r#"{"objects": [{"name": "p", "shape": {"plane": {}}}]}"#);
        assert!(e.to_string().contains("plane"), "{e}");
        let e = error(r#"{"padding": -1}"#);
        assert!(e.to_string().contains("padding"), "{e}");
        let e = error(
            r#"{"obstacles": [{"name": "m", "shape": {"mesh": {"file": "a.off", "scale": -1}}}]}"#,
        );
        assert!(e.to_string().contains("scale"), "{e}");
        let e = error("{\"name\": \"x\",\n \"objects\": [}");
        assert!(matches!(e, SceneError::Json { line: 2, .. }), "{e}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn meshes_resolve_through_the_loader_once_per_file() {
        let text = r#"{"name": "files",
            "obstacles": [
                {"name": "wall", "shape": {"mesh": {"file": "cube.off", "scale": [0.4, 0.02, 0.15]}}},
                {"name": "step", "shape": {"mesh": {"file": "cube.off", "scale": 0.1}}},
                {"name": "table", "shape": {"box": {"size": [1, 1, 0.1]}}}
            ],
            "objects": [{"name": "brick", "shape": {"box": {"size": [0.05, 0.05, 0.1]}}},
                        {"name": "bulb", "shape": {"builtin": "light_bulb"}}]}"#;
        let scene = Scene::from_json(text).expect("parses");
        let mut calls = Vec::new();
        let resolved = scene
            .resolve_meshes(|file| {
                calls.push(file.to_owned());
                // A unit cube from 0 to 1, as Klamp't's cube.off.
                let raw = crate::shapes::translated(
                    crate::shapes::box_mesh(Vec3::ONE, 1),
                    Vec3::new(0.5, 0.5, 0.0),
                );
                TriangleMesh::from_raw(raw).map(|(mesh, _)| mesh)
            })
            .expect("resolves");
        assert_eq!(calls, vec!["cube.off"]);
        let wall = resolved.obstacle_meshes[0].as_ref().expect("mesh");
        let size = wall.bbox_size();
        assert!(
            (size - Vec3::new(0.4, 0.02, 0.15)).length() < 1e-6,
            "{size}"
        );
        let step = resolved.obstacle_meshes[1].as_ref().expect("mesh");
        assert!((step.bbox_size() - Vec3::splat(0.1)).length() < 1e-6);
        assert!(resolved.obstacle_meshes[2].is_none());
        assert!(
            (resolved.object_meshes[0].bbox_size() - Vec3::new(0.05, 0.05, 0.1)).length() < 1e-6
        );
        assert!(resolved.object_meshes[1].forbidden_count() > 0);
        let failed = scene.resolve_meshes(|_| Err("no such file"));
        assert!(
            matches!(&failed, Err(SceneError::Mesh { body, file, message }) if body == "wall" && file == "cube.off" && message == "no such file"),
            "{failed:?}"
        );
        assert!(scene.resolve_builtin().is_err());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn klampt_world_imports() {
        // After the thesis's appendix A.1, plus a rigid object with a geometry child.
        let xml = r#"<?xml version="1.0"?>
<world>
  <terrain file="objects/terrains/plane.off">
    <display color="0.3 0.3 0.2 0.5"/>
  </terrain>
  <terrain file="objects/terrains/cube.off"
    scale="0.4 0.02 0.15"
    translation="0.565 0.145 0.2" margin="0.005">
    <display color="0.3 0.3 0.2 0.5"/>
  </terrain>
  <terrain file="objects/terrains/cube.off" scale="0.1" position="1 0 0" rotateZ="1.5707963"/>
  <robot name="kuka" file="robots/kuka/kuka.rob"
    translation="0 0 0.01" config="7 0 0.4 0 -1.3 0 0.9 0">
  </robot>
  <rigidObject name="block" position="0.5 0.1 0.25" rotateRPY="0 0 0.5">
    <geometry mesh="objects/block.off" scale="0.05" translate="0 0 0.01"/>
    <physics mass="0.1"/>
  </rigidObject>
  <rigidObject file="objects/bottle.off" position="0.6 -0.2 0.2"/>
  <simulation><globals gravity="0 0 -9.8"/></simulation>
</world>"#;
        let (scene, warnings) = Scene::from_klampt_xml_with_warnings(xml).expect("imports");
        assert!(warnings.is_empty(), "{warnings:?}");
        let names: Vec<&str> = scene.obstacles.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, vec!["plane", "cube", "cube_1"]);
        let wall = &scene.obstacles[1];
        assert_eq!(
            wall.shape,
            SceneShape::Mesh(MeshFile {
                file: "objects/terrains/cube.off".into(),
                scale: Scale([0.4, 0.02, 0.15])
            })
        );
        assert!((wall.pose.position - Vec3::new(0.565, 0.145, 0.2)).length() < 1e-6);
        assert_eq!(wall.padding, Some(0.005));
        assert_eq!(wall.color, Some(Rgba([0.3, 0.3, 0.2, 0.5])));
        let turned = &scene.obstacles[2];
        assert!((turned.pose.transform_vector(Vec3::X) - Vec3::Y).length() < 1e-5);
        let robot = &scene.robots[0];
        assert_eq!(robot.name, "kuka");
        assert_eq!(robot.model, RobotModelRef::Builtin("iiwa14".into()));
        assert_eq!(
            robot.home.as_deref(),
            Some(&[0.0, 0.4, 0.0, -1.3, 0.0, 0.9, 0.0][..])
        );
        assert!((robot.base.position.z - 0.01).abs() < 1e-7);
        let block = &scene.objects[0];
        assert_eq!(block.name, "block");
        // The geometry's translate is folded into the pose (after the rotation about z).
        assert!((block.pose.position - Vec3::new(0.5, 0.1, 0.26)).length() < 1e-6);
        assert!(
            (block.pose.transform_vector(Vec3::X) - Vec3::new(0.5f32.cos(), 0.5f32.sin(), 0.0))
                .length()
                < 1e-5
        );
        assert_eq!(scene.objects[1].name, "bottle");
        assert_eq!(
            scene.mesh_files(),
            vec![
                "objects/terrains/plane.off",
                "objects/terrains/cube.off",
                "objects/block.off",
                "objects/bottle.off"
            ]
        );
        // Through JSON and back.
        assert_eq!(Scene::from_json(&scene.to_json()).expect("json"), scene);

        // Problems name the line.
        let bad = "<world>\n  <terrain scale=\"1\"/>\n</world>";
        assert!(matches!(
            Scene::from_klampt_xml(bad),
            Err(SceneError::Klampt { line: 2, .. })
        ));
        let bad = "<world>\n<robot file=\"robots/ur5.rob\"/></world>";
        assert!(
            matches!(Scene::from_klampt_xml(bad), Err(SceneError::Klampt { line: 2, detail }) if detail.contains("ur5"))
        );
        let bad = "<world><terrain file=\"a.off\" scale=\"1 2\"/></world>";
        assert!(Scene::from_klampt_xml(bad).is_err());
        assert!(Scene::from_klampt_xml("<scene/>").is_err());
        assert!(Scene::from_klampt_xml("<world>").is_err());
        let (_, warnings) = Scene::from_klampt_xml_with_warnings(
            "<world><robot file=\"iiwa.rob\" config=\"3 0 0 0\"/><light/></world>",
        )
        .expect("imports with warnings");
        assert_eq!(warnings.len(), 2, "{warnings:?}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn json_paths_follow_the_text() {
        let text = "{\"a\": [1, {\"b\": [true, 2]}], \"c\": 3}";
        let at = |needle: &str| {
            let offset = text.find(needle).expect("needle") + 1;
            json_path_at(text, 1, offset)
        };
        assert_eq!(at("true"), "$.a[1].b[0]");
        assert_eq!(at("2]"), "$.a[1].b[1]");
        assert_eq!(at("3}"), "$.c");
        assert_eq!(json_path_at("{\n\"x y\": 1}", 2, 7), "$[\"x y\"]");
        assert_eq!(
            strip_position("missing field `size` at line 3 column 7"),
            "missing field `size`"
        );
    }
}
