//! Grippers mounted on the robot flange (thesis 2.3.1), as data plus a closing model.
//!
//! A gripper is described by a [`GripperSpec`], read from JSON ([`Gripper::from_json`]; the
//! built-ins are `assets/grippers/*.json`, see [`BUILTIN_GRIPPERS`]), so a user can add one without
//! code. All lengths are metres, angles radians. Everything is placed in the **TCP frame** (the
//! tool centre point between the pads, z along the approach axis, pointing out of the gripper
//! towards the object), which sits at `flange_from_tcp` on the flange. A gripper has one or more
//! *modes* (the Robotiq's three-finger grip and two-finger pinch); a mode is a set of fingers.
//! Each finger carries a flat contact *pad* that slides along its closing direction from its
//! open position (joint value 0) over its `stroke` (joint value `stroke`: fully closed), plus
//! finger shapes that move with it.
//!
//! Closing ([`Gripper::close`]): every pad advances from open until it touches the object,
//! independently of the others — as the thesis's adaptive grippers do, and as a parallel gripper
//! does once the object has been pushed to its centre ([`Closure::travel_spread`] tells how far
//! that would be). The result lists per finger the joint value, the contact point and the
//! object's normal there, and the object faces under the pad (so that pads over forbidden faces
//! can be rejected); it fails when a pad closes fully without contact or the object does not fit
//! in the opening.
//!
//! A pad's box slides along its own x axis, so its first contact is found exactly: the object's
//! triangles near its path are clipped to the pad's outline, and the least x of what is left is
//! the joint value. (A parry3d shape cast of the box, the first closing model, came back short of
//! the contact or past it on many poses.) The contact is the centre of the touching patch.
//!
//! JSON fields (all required unless marked optional):
//! - `name`; `description` (optional);
//! - `flange_from_tcp`: `{ "xyz": [m; 3], "rpy": [rad; 3] }` (each optional, default 0);
//! - `approach_axis` (optional, default `[0, 0, 1]`): the direction the gripper moves towards the
//!   object, in the TCP frame;
//! - `body` (optional): shapes fixed to the TCP frame, each `{ "shape": S, "xyz", "rpy" }` where
//!   `S` is `{ "type": "box", "size": [x, y, z] }`, `{ "type": "cylinder", "radius", "length" }`
//!   (along z), `{ "type": "sphere", "radius" }` or `{ "type": "capsule", "radius", "length" }`;
//! - `modes`: at least one `{ "name", "description" (optional), "fingers": [..] }` with at least
//!   two fingers, each `{ "name", "open_position": [m; 3] (centre of the pad's contact face when
//!   fully open), "closing_direction": [3] (normalised on load), "stroke": m, "pad": { "size":
//!   [thickness along the closing direction, width, length along the approach axis] }, "links"
//!   (optional): shapes in the pad frame }`.
//!
//! The *pad frame* has its origin at the centre of the contact face, x along the closing
//! direction, z along the approach axis (made perpendicular to x) and y = z × x; the pad box lies
//! behind the face (`-thickness ≤ x ≤ 0`).

use glam::{DAffine3, DVec3, Vec3};
use parry3d::bounding_volume::Aabb;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::TriMesh;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::mesh::{RawMesh, Rgba, TriangleMesh};
use crate::robot::geometry::Geometry;
use crate::robot::origin_from_xyz_rpy;
use crate::shapes;

/// The built-in grippers' names, as [`Gripper::builtin`] knows them.
pub const BUILTIN_GRIPPERS: &[&str] = &[
    "two_finger_adaptive",
    "three_finger_parallel",
    "robotiq_three_finger",
];

const TWO_FINGER_ADAPTIVE_JSON: &str =
    include_str!("../../../assets/grippers/two_finger_adaptive.json");
const THREE_FINGER_PARALLEL_JSON: &str =
    include_str!("../../../assets/grippers/three_finger_parallel.json");
const ROBOTIQ_THREE_FINGER_JSON: &str =
    include_str!("../../../assets/grippers/robotiq_three_finger.json");

/// Object faces within this distance (m) of a pad's contact face, inside its outline, count as
/// under the pad.
pub const PAD_CONTACT_TOLERANCE_M: f64 = 0.001;

/// The colour pads are drawn in (dark rubber).
pub const PAD_COLOR: Rgba = Rgba::rgb(0.15, 0.15, 0.15);
/// The colour of the gripper body and fingers.
pub const GRIPPER_COLOR: Rgba = Rgba::rgb(0.55, 0.57, 0.6);

/// A rigid placement: translation `xyz` (m) and URDF-convention `rpy` (rad).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Translation (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad): `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Placement {
    /// The placement as a transform.
    pub fn transform(&self) -> DAffine3 {
        origin_from_xyz_rpy(self.xyz, self.rpy)
    }
}

/// A shape of a gripper part in its own frame (m), centred on it; cylinders and capsules run
/// along z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// A box with full side lengths `size`.
    Box {
        /// Side lengths along x, y, z.
        size: [f64; 3],
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length.
        length: f64,
    },
    /// A ball.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A capsule along z (`length` between the two sphere centres).
    Capsule {
        /// Radius.
        radius: f64,
        /// Segment length.
        length: f64,
    },
}

impl ShapeSpec {
    /// The same shape as a robot [`Geometry`].
    pub fn geometry(&self) -> Geometry {
        match *self {
            ShapeSpec::Box { size } => Geometry::Box {
                size: DVec3::from_array(size),
            },
            ShapeSpec::Cylinder { radius, length } => Geometry::Cylinder { radius, length },
            ShapeSpec::Sphere { radius } => Geometry::Sphere { radius },
            ShapeSpec::Capsule { radius, length } => Geometry::Capsule { radius, length },
        }
    }
}

/// A shape placed in a part's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// The shape.
    pub shape: ShapeSpec,
    /// Its centre (m) in the part's frame.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Its orientation (rad) in the part's frame.
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// A finger's contact pad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PadSpec {
    /// `[thickness, width, length]` (m): along the closing direction (behind the contact face),
    /// across it, and along the approach axis.
    pub size: [f64; 3],
}

/// One finger: a pad sliding along a line, and the shapes moving with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingerSpec {
    /// Name, unique within its mode.
    pub name: String,
    /// Centre of the pad's contact face with the finger fully open, in the TCP frame (m).
    pub open_position: [f64; 3],
    /// Direction the pad moves as the finger closes, in the TCP frame (normalised on load; not
    /// along the approach axis).
    pub closing_direction: [f64; 3],
    /// Travel from fully open to fully closed (m): the finger's joint value runs over
    /// `[0, stroke]`.
    pub stroke: f64,
    /// The contact pad.
    pub pad: PadSpec,
    /// Finger shapes (for drawing and collisions) in the pad frame.
    #[serde(default)]
    pub links: Vec<PartSpec>,
}

/// A way of closing the gripper: the fingers taking part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModeSpec {
    /// Name, unique within the gripper (e.g. `"basic"`, `"pinch"`).
    pub name: String,
    /// One line for users.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The fingers (at least two).
    pub fingers: Vec<FingerSpec>,
}

fn default_approach() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

/// A gripper's parameters, as stored in JSON (see the module documentation for the fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSpec {
    /// Unique name.
    pub name: String,
    /// One line for users.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The TCP frame in the flange frame.
    pub flange_from_tcp: Placement,
    /// The direction the gripper approaches the object along, in the TCP frame.
    #[serde(default = "default_approach")]
    pub approach_axis: [f64; 3],
    /// Shapes of the body (housing, palm) in the TCP frame.
    #[serde(default)]
    pub body: Vec<PartSpec>,
    /// The ways the gripper can close (at least one).
    pub modes: Vec<ModeSpec>,
}

/// Why a gripper description was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GripperError {
    /// The text is not valid JSON or does not have the expected fields.
    #[error("gripper JSON, line {line}, column {column}: {message}")]
    Json {
        /// Line of the problem (1-based).
        line: usize,
        /// Column of the problem (1-based).
        column: usize,
        /// What is wrong (serde's words: unknown field, missing field, wrong type...).
        message: String,
    },
    /// A value is out of range.
    #[error("gripper '{gripper}', {field}: {detail}")]
    Invalid {
        /// The gripper's name.
        gripper: String,
        /// Where, e.g. `modes[0].fingers[1].stroke`.
        field: String,
        /// What is wrong.
        detail: String,
    },
}

/// Why a gripper could not close on an object.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ClosingError {
    /// The mode index is out of range.
    #[error("the gripper has no mode {mode} (it has {modes})")]
    NoSuchMode {
        /// The index asked for.
        mode: usize,
        /// How many modes there are.
        modes: usize,
    },
    /// The object does not fit between the open fingers: a pad already overlaps it, or lies
    /// inside it, when fully open.
    #[error("the object is wider than the opening: finger '{finger}' overlaps it when fully open")]
    ObjectWiderThanOpening {
        /// The first finger found in the way.
        finger: String,
    },
    /// A pad travelled its whole stroke without touching the object.
    #[error("finger '{finger}' closed fully ({stroke} m) without touching the object")]
    NoContact {
        /// The finger.
        finger: String,
        /// Its stroke (m).
        stroke: f64,
    },
    /// The object's mesh cannot be used for queries.
    #[error("the object mesh cannot be used: {0}")]
    BadObject(String),
}

/// The contact of one finger after closing. Points and normals are in the object mesh's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FingerContact {
    /// The finger's joint value: travel from fully open (m), in `[0, stroke]`.
    pub travel: f64,
    /// Where the pad touches the object.
    pub point: Vec3,
    /// The object's outward surface normal at the contact (unit, facing the pad).
    pub normal: Vec3,
    /// The object face touched first.
    pub face: usize,
    /// Every object face under the pad (within [`PAD_CONTACT_TOLERANCE_M`] of its contact face
    /// and inside its outline), sorted.
    pub faces_under_pad: Vec<usize>,
}

/// A successful closing: one contact per finger of the mode, in the mode's finger order.
#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    /// The mode used.
    pub mode: usize,
    /// The fingers' contacts.
    pub fingers: Vec<FingerContact>,
}

impl Closure {
    /// The fingers' joint values (m from open).
    pub fn travels(&self) -> Vec<f64> {
        self.fingers.iter().map(|f| f.travel).collect()
    }

    /// Largest minus smallest finger travel (m): how far a parallel (coupled) gripper would push
    /// the object while centring it; 0 for a centred object.
    pub fn travel_spread(&self) -> f64 {
        let (lo, hi) = self
            .fingers
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
                (lo.min(f.travel), hi.max(f.travel))
            });
        if lo.is_finite() { hi - lo } else { 0.0 }
    }

    /// Whether any pad lies over a forbidden face of `mesh` (the mesh closed on).
    pub fn touches_forbidden(&self, mesh: &TriangleMesh) -> bool {
        let forbidden = mesh.forbidden();
        self.fingers.iter().any(|finger| {
            finger
                .faces_under_pad
                .iter()
                .chain(std::iter::once(&finger.face))
                .any(|&face| forbidden.get(face).copied().unwrap_or(false))
        })
    }
}

/// An object prepared for closing: its triangles in a parry3d mesh (build once, close many times).
#[derive(Clone)]
pub struct GraspObject {
    mesh: TriMesh,
    normals: Vec<Vec3>,
}

impl std::fmt::Debug for GraspObject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspObject")
            .field("faces", &self.normals.len())
            .finish()
    }
}

impl GraspObject {
    /// Prepares `mesh` (face indices in results are `mesh`'s).
    pub fn new(mesh: &TriangleMesh) -> Result<Self, ClosingError> {
        let trimesh = TriMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec())
            .map_err(|error| ClosingError::BadObject(error.to_string()))?;
        Ok(Self {
            mesh: trimesh,
            normals: mesh.normals().to_vec(),
        })
    }

    /// Prepares `mesh` with `trimesh`, its triangles as parry3d already holds them (the
    /// collision world's exact mesh of the object), so that the hierarchy is not built twice.
    /// `None` when the two do not have the same faces.
    pub fn with_trimesh(mesh: &TriangleMesh, trimesh: &TriMesh) -> Option<Self> {
        (trimesh.indices() == mesh.triangles() && trimesh.vertices() == mesh.positions()).then(
            || Self {
                mesh: trimesh.clone(),
                normals: mesh.normals().to_vec(),
            },
        )
    }
}

/// What a gripper shape belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperPart {
    /// The body (fixed to the flange).
    Body,
    /// The contact pad of finger `finger` of the mode.
    Pad {
        /// Finger index in the mode.
        finger: usize,
    },
    /// A link of finger `finger` of the mode.
    Finger {
        /// Finger index in the mode.
        finger: usize,
    },
}

/// A gripper shape at some finger opening, in the TCP frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperShape {
    /// What it belongs to.
    pub part: GripperPart,
    /// Where it sits in the TCP frame.
    pub tcp_from_shape: DAffine3,
    /// The shape.
    pub geometry: Geometry,
}

/// A finger prepared from its spec.
#[derive(Debug, Clone)]
struct Finger {
    name: String,
    /// The pad frame at joint value 0.
    tcp_from_pad_open: DAffine3,
    closing_direction: DVec3,
    stroke: f64,
    /// Half the pad's size.
    pad_half: DVec3,
}

impl Finger {
    /// The pad frame at joint value `travel`.
    fn tcp_from_pad(&self, travel: f64) -> DAffine3 {
        DAffine3::from_translation(self.closing_direction * travel) * self.tcp_from_pad_open
    }

    /// The pad box's centre frame in the pad frame.
    fn pad_from_box(&self) -> DAffine3 {
        DAffine3::from_translation(DVec3::new(-self.pad_half.x, 0.0, 0.0))
    }
}

/// Contacts closer than this (m) to the first one along the closing direction belong to the same
/// contact patch.
const PATCH_TOLERANCE_M: f64 = 1e-6;

/// How far inside a pad's outline (m) the object must come to touch it: an object edge exactly on
/// the outline (common for poses on a grid) only grazes the pad and is no contact.
const OUTLINE_MARGIN_M: f64 = 1e-6;

/// An object triangle clipped to a pad's outline, in the pad frame at fully open.
#[derive(Debug, Clone, Copy)]
struct PadPiece {
    face: u32,
    /// The clipped polygon's corners (`len` of them).
    corners: [DVec3; 7],
    len: usize,
    /// The greatest x (along the closing direction) of the corners.
    x_max: f64,
}

impl PadPiece {
    /// `triangle` (pad frame) clipped to `|y| ≤ half_y`, `|z| ≤ half_z`: the part of it the pad's
    /// box can ever touch while it slides along x. `None` when nothing is left.
    fn clip(face: u32, triangle: [DVec3; 3], half_y: f64, half_z: f64) -> Option<Self> {
        let mut corners = [DVec3::ZERO; 7];
        let len = clip_to_outline(triangle, half_y, half_z, &mut corners);
        let (_, x_max) = x_range(&corners[..len])?;
        Some(Self {
            face,
            corners,
            len,
            x_max,
        })
    }
}

/// Clips `triangle` to `|y| ≤ half_y`, `|z| ≤ half_z` (Sutherland–Hodgman, one side at a time)
/// into `out`; the number of corners left (0 when nothing is).
fn clip_to_outline(triangle: [DVec3; 3], half_y: f64, half_z: f64, out: &mut [DVec3; 7]) -> usize {
    out[..3].copy_from_slice(&triangle);
    let mut len = 3;
    let mut scratch = [DVec3::ZERO; 7];
    // Keep `sign * p[axis] <= limit`.
    for (axis, sign, limit) in [
        (1, 1.0, half_y),
        (1, -1.0, half_y),
        (2, 1.0, half_z),
        (2, -1.0, half_z),
    ] {
        let outside = |p: &DVec3| sign * p[axis] - limit;
        let (mut inside, mut beyond) = (true, true);
        for p in &out[..len] {
            let d = outside(p);
            inside &= d <= 0.0;
            beyond &= d > 0.0;
        }
        if inside {
            continue;
        }
        if beyond {
            return 0;
        }
        let mut kept = 0;
        // A convex polygon gains at most one corner per side (3 + 4 = 7); the bound only guards
        // against rounding.
        let mut keep = |p: DVec3| {
            if let Some(slot) = scratch.get_mut(kept) {
                *slot = p;
                kept += 1;
            }
        };
        for i in 0..len {
            let (p, q) = (out[i], out[(i + 1) % len]);
            let (dp, dq) = (outside(&p), outside(&q));
            if dp <= 0.0 {
                keep(p);
            }
            if (dp <= 0.0) != (dq <= 0.0) {
                let mut cut = p + (q - p) * (dp / (dp - dq));
                cut[axis] = sign * limit;
                keep(cut);
            }
        }
        out[..kept].copy_from_slice(&scratch[..kept]);
        len = kept;
    }
    len
}

/// The least and greatest x of `points`; `None` for none.
fn x_range(points: &[DVec3]) -> Option<(f64, f64)> {
    (!points.is_empty()).then(|| {
        points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.x), hi.max(p.x))
            })
    })
}

/// The x range of `triangle` (pad frame) clipped to the outline, without keeping the corners.
fn clipped_x_range(triangle: [DVec3; 3], half_y: f64, half_z: f64) -> Option<(f64, f64)> {
    let within = |p: &DVec3| p.y.abs() <= half_y && p.z.abs() <= half_z;
    if triangle.iter().all(within) {
        return x_range(&triangle);
    }
    let mut corners = [DVec3::ZERO; 7];
    let len = clip_to_outline(triangle, half_y, half_z, &mut corners);
    x_range(&corners[..len])
}

impl PadPiece {
    /// The clipped polygon's corners.
    fn corners(&self) -> &[DVec3] {
        &self.corners[..self.len]
    }

    /// The point nearest `target` of the part of the piece the pad's face touches first: the
    /// whole polygon when it lies flat (all corners at x ≤ `near`), else its corners and edges
    /// at x ≤ `near`.
    fn touching_point_nearest(&self, target: DVec3, near: f64) -> DVec3 {
        let corners = self.corners();
        let edges = || (0..corners.len()).map(|i| (corners[i], corners[(i + 1) % corners.len()]));
        let on_segment = |(a, b): (DVec3, DVec3)| {
            let along = b - a;
            let t = (target - a).dot(along) / along.length_squared().max(f64::MIN_POSITIVE);
            a + along * t.clamp(0.0, 1.0)
        };
        let nearest = |points: &mut dyn Iterator<Item = DVec3>| {
            points
                .min_by(|p, q| {
                    p.distance_squared(target)
                        .total_cmp(&q.distance_squared(target))
                })
                .unwrap_or(corners[0])
        };
        if self.x_max <= near {
            // Newell's normal of the (convex) polygon; inside, the projection is the answer.
            let normal = edges().fold(DVec3::ZERO, |sum, (a, b)| sum + a.cross(b));
            if let Some(normal) = normal.try_normalize() {
                let projected = target - normal * (target - corners[0]).dot(normal);
                if edges().all(|(a, b)| (b - a).cross(projected - a).dot(normal) >= 0.0) {
                    return projected;
                }
            }
            return nearest(&mut edges().map(on_segment));
        }
        let mut touching = edges()
            .filter(|(a, b)| a.x <= near && b.x <= near)
            .map(on_segment)
            .chain(corners.iter().copied().filter(|corner| corner.x <= near));
        nearest(&mut touching)
    }
}

/// The object triangles a pad's box can meet while it slides from fully open (pad frame x = 0)
/// over its stroke: exact, where a parry3d shape cast of the box would iterate per triangle.
#[derive(Debug)]
struct PadPath {
    /// Per piece: its face and the least and greatest x of its corners.
    spans: Vec<(u32, f64, f64)>,
    stroke: f64,
    pad_from_mesh: DAffine3,
    /// Half the outline's width and length, less the margin.
    outline: (f64, f64),
}

impl PadPath {
    /// The pieces of `object` along `finger`'s path, its pad frame fully open at
    /// `mesh_from_pad_open`. `None` when the open pad's box already overlaps the object.
    fn new(object: &GraspObject, mesh_from_pad_open: &DAffine3, finger: &Finger) -> Option<Self> {
        let half = finger.pad_half;
        let depth = 2.0 * half.x;
        // Faces under the pad are looked for up to the tolerance beyond the contact.
        let reach = finger.stroke + PAD_CONTACT_TOLERANCE_M;
        let behind = depth.max(PAD_CONTACT_TOLERANCE_M);
        let centre_in_pad = DVec3::new(0.5 * (reach - behind), 0.0, 0.0);
        let half_extent = DVec3::new(0.5 * (reach + behind), half.y, half.z);
        let rotation = mesh_from_pad_open.matrix3;
        let centre = mesh_from_pad_open.transform_point3(centre_in_pad);
        let spread = rotation.x_axis.abs() * half_extent.x
            + rotation.y_axis.abs() * half_extent.y
            + rotation.z_axis.abs() * half_extent.z
            + DVec3::splat(1e-6);
        let bounds = Aabb::new((centre - spread).as_vec3(), (centre + spread).as_vec3());
        let mut path = Self {
            spans: Vec::new(),
            stroke: finger.stroke,
            pad_from_mesh: mesh_from_pad_open.inverse(),
            outline: (half.y - OUTLINE_MARGIN_M, half.z - OUTLINE_MARGIN_M),
        };
        for face in object.mesh.bvh().intersect_aabb(&bounds) {
            let Some(triangle) = path.triangle(object, face) else {
                continue;
            };
            let Some((x_min, x_max)) = clipped_x_range(triangle, path.outline.0, path.outline.1)
            else {
                continue;
            };
            if x_max < -behind || x_min > reach {
                continue;
            }
            if x_min <= 0.0 && x_max >= -depth {
                return None;
            }
            path.spans.push((face, x_min, x_max));
        }
        Some(path)
    }

    /// Face `face` of `object` in the pad frame.
    fn triangle(&self, object: &GraspObject, face: u32) -> Option<[DVec3; 3]> {
        let &[a, b, c] = object.mesh.indices().get(face as usize)?;
        let vertices = object.mesh.vertices();
        let corner = |i: u32| {
            let vertex = vertices.get(i as usize).copied().unwrap_or(Vec3::NAN);
            self.pad_from_mesh.transform_point3(vertex.as_dvec3())
        };
        Some([corner(a), corner(b), corner(c)])
    }

    /// Face `face` of `object` clipped to the outline, in the pad frame.
    fn piece(&self, object: &GraspObject, face: u32) -> Option<PadPiece> {
        let triangle = self.triangle(object, face)?;
        PadPiece::clip(face, triangle, self.outline.0, self.outline.1)
    }

    /// Where the pad's face first meets a piece, within its stroke: the joint value, the face
    /// most turned towards the pad among those touched first, the centre of the contact patch
    /// and its normal, and the faces under the pad there. The patch is the pieces lying flat
    /// against the pad (area-weighted centre and normal); for an edge or vertex contact, the
    /// mean of the first corners reached and of the touched faces' normals.
    fn first_contact(
        &self,
        object: &GraspObject,
        mesh_from_pad_open: &DAffine3,
    ) -> Option<FingerContact> {
        let travel = self
            .spans
            .iter()
            .filter(|&&(_, x_min, _)| x_min > 0.0 && x_min <= self.stroke)
            .map(|&(_, x_min, _)| x_min)
            .min_by(f64::total_cmp)?;
        let x_in_mesh = mesh_from_pad_open.matrix3.x_axis;
        let normal_of = |face: u32| {
            object
                .normals
                .get(face as usize)
                .map_or(DVec3::ZERO, |n| n.as_dvec3())
        };
        let near = travel + PATCH_TOLERANCE_M;
        let touched: Vec<PadPiece> = self
            .spans
            .iter()
            .filter(|&&(_, x_min, _)| x_min > 0.0 && x_min <= near)
            .filter_map(|&(face, _, _)| self.piece(object, face))
            .collect();
        let (mut area_sum, mut area_centre, mut area_normal) = (0.0, DVec3::ZERO, DVec3::ZERO);
        let (mut corner_count, mut corner_sum) = (0usize, DVec3::ZERO);
        let mut normal_sum = DVec3::ZERO;
        for piece in &touched {
            let normal = normal_of(piece.face);
            normal_sum += normal;
            let corners = piece.corners();
            if piece.x_max <= near {
                for pair in corners[1..].windows(2) {
                    let area = 0.5 * (pair[0] - corners[0]).cross(pair[1] - corners[0]).length();
                    area_sum += area;
                    area_centre += area * (corners[0] + pair[0] + pair[1]) / 3.0;
                    area_normal += area * normal;
                }
            }
            for corner in corners.iter().filter(|corner| corner.x <= near) {
                corner_count += 1;
                corner_sum += *corner;
            }
        }
        let (centre, normal) = if area_sum > 0.0 {
            (area_centre / area_sum, area_normal)
        } else {
            (corner_sum / corner_count.max(1) as f64, normal_sum)
        };
        // The contact is the touching point nearest the patch's centre, so that it lies on the
        // object even when the patch is in parts (a pad across the ridges of a screw cap).
        let (_, _, face, point_in_pad) = touched
            .iter()
            .map(|piece| {
                let point = piece.touching_point_nearest(centre, near);
                let turned = normal_of(piece.face).dot(x_in_mesh);
                (point.distance(centre), turned, piece.face, point)
            })
            .min_by(|a, b| {
                let tied = (a.0 - b.0).abs() <= 1e-12;
                (if tied { 0.0 } else { a.0 })
                    .total_cmp(&(if tied { 0.0 } else { b.0 }))
                    .then(a.1.total_cmp(&b.1))
                    .then(a.2.cmp(&b.2))
            })?;
        let normal = normal
            .try_normalize()
            .unwrap_or_else(|| normal_of(face))
            .as_vec3();
        let tolerance = PAD_CONTACT_TOLERANCE_M;
        let mut faces_under_pad: Vec<usize> = self
            .spans
            .iter()
            .filter(|&&(_, x_min, x_max)| {
                x_min <= travel + tolerance && x_max >= travel - tolerance
            })
            .map(|&(face, _, _)| face as usize)
            .collect();
        faces_under_pad.sort_unstable();
        Some(FingerContact {
            travel,
            point: mesh_from_pad_open.transform_point3(point_in_pad).as_vec3(),
            normal,
            face: face as usize,
            faces_under_pad,
        })
    }
}

/// A gripper: its [`GripperSpec`], checked and prepared for closing.
#[derive(Debug, Clone)]
pub struct Gripper {
    spec: GripperSpec,
    flange_from_tcp: DAffine3,
    approach_axis: DVec3,
    modes: Vec<Vec<Finger>>,
}

impl PartialEq for Gripper {
    fn eq(&self, other: &Self) -> bool {
        self.spec == other.spec
    }
}

impl Gripper {
    /// Reads and checks a gripper description (see the module documentation for the fields).
    pub fn from_json(text: &str) -> Result<Gripper, GripperError> {
        let spec: GripperSpec = serde_json::from_str(text).map_err(|error| GripperError::Json {
            line: error.line(),
            column: error.column(),
            message: error.to_string(),
        })?;
        Gripper::from_spec(spec)
    }

    /// The description as pretty-printed JSON (reads back with [`Gripper::from_json`]).
    pub fn to_json(&self) -> String {
        // Plain data with string keys: serialisation cannot fail.
        serde_json::to_string_pretty(&self.spec).unwrap_or_default()
    }

    /// A built-in gripper by name (see [`BUILTIN_GRIPPERS`]).
    pub fn builtin(name: &str) -> Option<Gripper> {
        let text = match name {
            "two_finger_adaptive" => TWO_FINGER_ADAPTIVE_JSON,
            "three_finger_parallel" => THREE_FINGER_PARALLEL_JSON,
            "robotiq_three_finger" => ROBOTIQ_THREE_FINGER_JSON,
            _ => return None,
        };
        // The built-in files are covered by the tests.
        Gripper::from_json(text).ok()
    }

    /// Checks a spec and prepares it.
    pub fn from_spec(spec: GripperSpec) -> Result<Gripper, GripperError> {
        let invalid = |field: String, detail: String| GripperError::Invalid {
            gripper: spec.name.clone(),
            field,
            detail,
        };
        if spec.name.trim().is_empty() {
            return Err(invalid("name".into(), "must not be empty".into()));
        }
        let unit = |field: &str, v: [f64; 3]| {
            let v = DVec3::from_array(v);
            let length = v.length();
            if length.is_finite() && length > 1e-9 {
                Ok(v / length)
            } else {
                Err(invalid(field.into(), "must be a non-zero vector".into()))
            }
        };
        let approach_axis = unit("approach_axis", spec.approach_axis)?;
        let check_part = |field: String, part: &PartSpec| match part.shape.geometry().problem() {
            Some(detail) => Err(invalid(field, detail)),
            None => Ok(()),
        };
        for (i, part) in spec.body.iter().enumerate() {
            check_part(format!("body[{i}]"), part)?;
        }
        if spec.modes.is_empty() {
            return Err(invalid(
                "modes".into(),
                "at least one mode is needed".into(),
            ));
        }
        let mut modes = Vec::with_capacity(spec.modes.len());
        for (m, mode) in spec.modes.iter().enumerate() {
            let at = |field: &str| format!("modes[{m}].{field}");
            if spec.modes[..m].iter().any(|other| other.name == mode.name) {
                return Err(invalid(
                    at("name"),
                    format!("two modes are named '{}'", mode.name),
                ));
            }
            if mode.fingers.len() < 2 {
                return Err(invalid(
                    at("fingers"),
                    format!(
                        "a mode needs at least two fingers, got {}",
                        mode.fingers.len()
                    ),
                ));
            }
            let mut fingers = Vec::with_capacity(mode.fingers.len());
            for (f, finger) in mode.fingers.iter().enumerate() {
                let at = |field: &str| format!("modes[{m}].fingers[{f}].{field}");
                if mode.fingers[..f]
                    .iter()
                    .any(|other| other.name == finger.name)
                {
                    return Err(invalid(
                        at("name"),
                        format!("two fingers are named '{}'", finger.name),
                    ));
                }
                let direction = unit(&at("closing_direction"), finger.closing_direction)?;
                // The pad frame: x closing, z the approach axis made perpendicular to it.
                let z = approach_axis - direction * approach_axis.dot(direction);
                if z.length() < 1e-6 {
                    return Err(invalid(
                        at("closing_direction"),
                        "must not be parallel to the approach axis".into(),
                    ));
                }
                let z = z.normalize();
                let y = z.cross(direction);
                if !(finger.stroke.is_finite() && finger.stroke > 0.0) {
                    return Err(invalid(
                        at("stroke"),
                        format!("must be a positive length (m), got {}", finger.stroke),
                    ));
                }
                let size = DVec3::from_array(finger.pad.size);
                if let Some(detail) = (Geometry::Box { size }).problem() {
                    return Err(invalid(at("pad.size"), detail));
                }
                for (l, link) in finger.links.iter().enumerate() {
                    check_part(at(&format!("links[{l}]")), link)?;
                }
                let tcp_from_pad_open =
                    DAffine3::from_cols(direction, y, z, DVec3::from_array(finger.open_position));
                if !tcp_from_pad_open.is_finite() {
                    return Err(invalid(at("open_position"), "must be finite".into()));
                }
                fingers.push(Finger {
                    name: finger.name.clone(),
                    tcp_from_pad_open,
                    closing_direction: direction,
                    stroke: finger.stroke,
                    pad_half: 0.5 * size,
                });
            }
            modes.push(fingers);
        }
        let flange_from_tcp = spec.flange_from_tcp.transform();
        if !flange_from_tcp.is_finite() {
            return Err(invalid("flange_from_tcp".into(), "must be finite".into()));
        }
        Ok(Gripper {
            flange_from_tcp,
            approach_axis,
            spec,
            modes,
        })
    }

    /// The description.
    pub fn spec(&self) -> &GripperSpec {
        &self.spec
    }

    /// The gripper's name.
    pub fn name(&self) -> &str {
        &self.spec.name
    }

    /// The TCP frame in the flange frame.
    pub fn flange_from_tcp(&self) -> DAffine3 {
        self.flange_from_tcp
    }

    /// Where the TCP is when the flange is at `world_from_flange`.
    pub fn world_from_tcp(&self, world_from_flange: &DAffine3) -> DAffine3 {
        *world_from_flange * self.flange_from_tcp
    }

    /// The unit approach axis in the TCP frame.
    pub fn approach_axis(&self) -> DVec3 {
        self.approach_axis
    }

    /// Number of modes.
    pub fn mode_count(&self) -> usize {
        self.modes.len()
    }

    /// The index of the mode called `name`.
    pub fn mode_index(&self, name: &str) -> Option<usize> {
        self.spec.modes.iter().position(|mode| mode.name == name)
    }

    /// The strokes (m) of the fingers of `mode`: each finger's joint value runs over
    /// `[0, stroke]`.
    pub fn strokes(&self, mode: usize) -> Option<Vec<f64>> {
        Some(self.modes.get(mode)?.iter().map(|f| f.stroke).collect())
    }

    /// The largest distance (m) between the contact faces of two fingers of `mode` when fully
    /// open, measured along the first one's closing direction (for opposed fingers: the
    /// opening).
    pub fn max_opening(&self, mode: usize) -> Option<f64> {
        let fingers = self.modes.get(mode)?;
        let mut best: f64 = 0.0;
        for a in fingers {
            for b in fingers {
                let gap = (b.tcp_from_pad_open.translation - a.tcp_from_pad_open.translation)
                    .dot(a.closing_direction);
                best = best.max(gap);
            }
        }
        Some(best)
    }

    /// The body's shapes (fixed to the flange: the same in every mode and at every opening), in
    /// the TCP frame; the first of [`Gripper::shapes`].
    pub fn body_shapes(&self) -> impl Iterator<Item = GripperShape> + '_ {
        self.spec.body.iter().map(|part| GripperShape {
            part: GripperPart::Body,
            tcp_from_shape: origin_from_xyz_rpy(part.xyz, part.rpy),
            geometry: part.shape.geometry(),
        })
    }

    /// Every shape of the gripper in the TCP frame with the fingers of `mode` at the joint values
    /// `travels` (missing values count as 0, fully open; values are clamped to the strokes).
    /// Empty for an unknown mode.
    pub fn shapes(&self, mode: usize, travels: &[f64]) -> Vec<GripperShape> {
        let Some(fingers) = self.modes.get(mode) else {
            return Vec::new();
        };
        let place = |part: &PartSpec| origin_from_xyz_rpy(part.xyz, part.rpy);
        let mut out: Vec<GripperShape> = self.body_shapes().collect();
        for (i, (finger, spec)) in fingers
            .iter()
            .zip(&self.spec.modes[mode].fingers)
            .enumerate()
        {
            let travel = travels
                .get(i)
                .copied()
                .unwrap_or(0.0)
                .clamp(0.0, finger.stroke);
            let tcp_from_pad = finger.tcp_from_pad(travel);
            out.push(GripperShape {
                part: GripperPart::Pad { finger: i },
                tcp_from_shape: tcp_from_pad * finger.pad_from_box(),
                geometry: Geometry::Box {
                    size: 2.0 * finger.pad_half,
                },
            });
            out.extend(spec.links.iter().map(|link| GripperShape {
                part: GripperPart::Finger { finger: i },
                tcp_from_shape: tcp_from_pad * place(link),
                geometry: link.shape.geometry(),
            }));
        }
        out
    }

    /// The gripper as one mesh in the TCP frame (pads dark, the rest grey), at the joint values
    /// `travels` of `mode`, for drawing. `None` for an unknown mode.
    pub fn mesh(&self, mode: usize, travels: &[f64]) -> Option<TriangleMesh> {
        if mode >= self.modes.len() {
            return None;
        }
        let parts: Vec<RawMesh> = self
            .shapes(mode, travels)
            .iter()
            .filter_map(|shape| {
                let color = match shape.part {
                    GripperPart::Pad { .. } => PAD_COLOR,
                    _ => GRIPPER_COLOR,
                };
                let mesh = shape.geometry.triangle_mesh(color)?;
                let placed =
                    mesh.transformed(&crate::robot::pose_from_affine(&shape.tcp_from_shape));
                let (positions, triangles, colors, _) = placed.into_parts();
                Some(RawMesh {
                    positions,
                    triangles,
                    colors,
                })
            })
            .collect();
        let raw = shapes::merged(parts);
        let flags = vec![false; raw.triangles.len()];
        TriangleMesh::from_raw_with_flags(raw, flags)
            .ok()
            .map(|(mesh, _)| mesh)
    }

    /// Closes the fingers of `mode` on `object`, whose mesh frame holds the TCP at `mesh_from_tcp`
    /// (`world_from_tcp` for a mesh in world coordinates, identity for a mesh given in the TCP
    /// frame). Every pad advances from fully open until it touches the object; see
    /// [`ClosingError`] for the failures. Contacts are in the mesh's frame.
    pub fn close(
        &self,
        mode: usize,
        object: &GraspObject,
        mesh_from_tcp: &DAffine3,
    ) -> Result<Closure, ClosingError> {
        let fingers = self.modes.get(mode).ok_or(ClosingError::NoSuchMode {
            mode,
            modes: self.modes.len(),
        })?;
        let mut contacts = Vec::with_capacity(fingers.len());
        for finger in fingers {
            let mesh_from_pad_open = *mesh_from_tcp * finger.tcp_from_pad_open;
            let wider = || ClosingError::ObjectWiderThanOpening {
                finger: finger.name.clone(),
            };
            // Fully open, the pad must neither overlap the object nor sit inside it (a ray from
            // the pad backwards leaving the object through a face means the pad is inside).
            let Some(path) = PadPath::new(object, &mesh_from_pad_open, finger) else {
                return Err(wider());
            };
            let direction = (mesh_from_tcp.matrix3 * finger.closing_direction).as_vec3();
            let back = (mesh_from_pad_open * finger.pad_from_box())
                .translation
                .as_vec3();
            let backwards = Ray::new(back, -direction);
            if let Some(hit) =
                object
                    .mesh
                    .cast_local_ray_and_get_normal(&backwards, f32::MAX, false)
            {
                let outward = object
                    .normals
                    .get(hit.subshape as usize)
                    .copied()
                    .unwrap_or(Vec3::ZERO);
                if outward.dot(-direction) > 0.0 {
                    return Err(wider());
                }
            }
            let contact = path
                .first_contact(object, &mesh_from_pad_open)
                .ok_or_else(|| ClosingError::NoContact {
                    finger: finger.name.clone(),
                    stroke: finger.stroke,
                })?;
            contacts.push(contact);
        }
        Ok(Closure {
            mode,
            fingers: contacts,
        })
    }

    /// Like [`close`](Self::close), preparing `mesh` first (prepare a [`GraspObject`] once to
    /// close on the same object many times).
    pub fn close_on_mesh(
        &self,
        mode: usize,
        mesh: &TriangleMesh,
        mesh_from_tcp: &DAffine3,
    ) -> Result<Closure, ClosingError> {
        self.close(mode, &GraspObject::new(mesh)?, mesh_from_tcp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{FORBIDDEN_COLOR, TriangleMesh};
    use crate::robot::geometry::parry_pose;
    use glam::DMat3;
    use parry3d::bounding_volume::BoundingVolume;
    use parry3d::math::Pose as ParryPose;
    use parry3d::shape::{Cuboid, Shape};
    use std::f64::consts::PI;

    fn builtin(name: &str) -> Gripper {
        let text = match name {
            "two_finger_adaptive" => TWO_FINGER_ADAPTIVE_JSON,
            "three_finger_parallel" => THREE_FINGER_PARALLEL_JSON,
            _ => ROBOTIQ_THREE_FINGER_JSON,
        };
        match Gripper::from_json(text) {
            Ok(gripper) => gripper,
            Err(error) => panic!("{name}: {error}"),
        }
    }

    fn mesh(raw: RawMesh) -> TriangleMesh {
        TriangleMesh::from_raw(raw).expect("mesh").0
    }

    /// A box of `size` centred on the origin.
    fn centred_box(size: f32) -> TriangleMesh {
        mesh(shapes::translated(
            shapes::box_mesh(Vec3::splat(size), 2),
            Vec3::new(0.0, 0.0, -0.5 * size),
        ))
    }

    /// An upright cylinder of `radius` and 0.1 m height, centred on the origin.
    fn centred_cylinder(radius: f32) -> TriangleMesh {
        mesh(shapes::translated(
            shapes::cylinder(radius, 0.1, 96),
            Vec3::new(0.0, 0.0, -0.05),
        ))
    }

    /// The TCP over the origin, approaching straight down (TCP z = world -z), turned `yaw` about
    /// the vertical.
    fn from_above(yaw: f64) -> DAffine3 {
        DAffine3::from_mat3(DMat3::from_rotation_z(yaw) * DMat3::from_rotation_x(PI))
    }

    /// Distance from `point` to the nearest face of `mesh` (the contact lies on its surface).
    fn distance_to_surface(mesh: &TriangleMesh, point: Vec3) -> f32 {
        use parry3d::query::PointQuery;
        let trimesh =
            TriMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec()).expect("trimesh");
        trimesh.distance_to_local_point(point, false)
    }

    fn check_contacts(gripper: &Gripper, mode: usize, object: &TriangleMesh, closure: &Closure) {
        let strokes = gripper.strokes(mode).expect("mode");
        assert_eq!(closure.fingers.len(), strokes.len());
        for (contact, stroke) in closure.fingers.iter().zip(strokes) {
            assert!((0.0..=stroke).contains(&contact.travel), "{contact:?}");
            assert!(
                distance_to_surface(object, contact.point) < 1e-3,
                "{contact:?}"
            );
            assert!((contact.normal.length() - 1.0).abs() < 1e-4);
            assert!(contact.face < object.face_count());
            assert!(!contact.faces_under_pad.is_empty(), "{contact:?}");
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn builtin_json_parses_and_round_trips() {
        for &name in BUILTIN_GRIPPERS {
            let gripper = builtin(name);
            assert_eq!(gripper.name(), name);
            assert_eq!(Gripper::builtin(name).as_ref(), Some(&gripper));
            let again = Gripper::from_json(&gripper.to_json()).expect("round trip");
            assert_eq!(again.spec(), gripper.spec());
            // The approach axis is the TCP's z; the TCP lies beyond the flange along it.
            assert_eq!(gripper.approach_axis(), DVec3::Z);
            assert!(gripper.flange_from_tcp().translation.z > 0.1);
            for mode in 0..gripper.mode_count() {
                let drawn = gripper.mesh(mode, &[]).expect("mesh");
                assert!(drawn.face_count() > 0);
                let shapes = gripper.shapes(mode, &[]);
                let pads = shapes
                    .iter()
                    .filter(|s| matches!(s.part, GripperPart::Pad { .. }))
                    .count();
                assert_eq!(pads, gripper.strokes(mode).expect("mode").len());
            }
        }
        assert!(Gripper::builtin("vacuum").is_none());
        let two = builtin("two_finger_adaptive");
        assert!((two.max_opening(0).expect("mode") - 0.09).abs() < 1e-12);
        let robotiq = builtin("robotiq_three_finger");
        assert_eq!(robotiq.mode_index("pinch"), Some(1));
        assert!((robotiq.max_opening(0).expect("mode") - 0.155).abs() < 1e-12);
        let festo = builtin("three_finger_parallel");
        assert_eq!(festo.strokes(0), Some(vec![0.04; 3]));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn two_fingers_close_on_a_cube_and_a_cylinder() {
        let gripper = builtin("two_finger_adaptive");
        let cube = centred_box(0.05);
        let closure = gripper
            .close_on_mesh(0, &cube, &from_above(0.0))
            .expect("closes");
        check_contacts(&gripper, 0, &cube, &closure);
        // Each finger travels 0.045 − 0.025 m and touches a side face at x = ±0.025.
        for contact in &closure.fingers {
            assert!((contact.travel - 0.02).abs() < 1e-4, "{contact:?}");
            assert!((contact.point.x.abs() - 0.025).abs() < 1e-3);
            for &face in &contact.faces_under_pad {
                assert!(cube.normals()[face].dot(contact.normal) > 0.99);
            }
        }
        let [left, right] = [&closure.fingers[0], &closure.fingers[1]];
        assert!(left.normal.dot(right.normal) < -0.99);
        assert!(left.normal.x > 0.99, "left pad (at +x) sees the +x face");
        assert!(closure.travel_spread() < 1e-4);

        let cylinder = centred_cylinder(0.03);
        let closure = gripper
            .close_on_mesh(0, &cylinder, &from_above(0.3))
            .expect("closes");
        check_contacts(&gripper, 0, &cylinder, &closure);
        for contact in &closure.fingers {
            let radial = contact.point.truncate().length();
            assert!((radial - 0.03).abs() < 1e-3, "{contact:?}");
        }
        assert!(closure.fingers[0].normal.dot(closure.fingers[1].normal) < -0.99);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_flat_contact_lies_at_the_patch_centre() {
        // The pads (0.02 × 0.035 m) lie wholly on the cube's side faces: the contact is the
        // middle of the pad's outline on the face, not some corner of it.
        let gripper = builtin("two_finger_adaptive");
        let cube = centred_box(0.05);
        let closure = gripper
            .close_on_mesh(0, &cube, &from_above(0.0))
            .expect("closes");
        for (contact, side) in closure.fingers.iter().zip([1.0, -1.0]) {
            let expected = Vec3::new(0.025 * side, 0.0, 0.0);
            assert!(contact.point.distance(expected) < 1e-6, "{contact:?}");
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_shared_trimesh_closes_like_a_fresh_one_and_must_match() {
        let gripper = builtin("two_finger_adaptive");
        let bottle = crate::shapes::BuiltinObject::Bottle.mesh();
        let fresh = GraspObject::new(&bottle).expect("object");
        let trimesh = TriMesh::new(bottle.positions().to_vec(), bottle.triangles().to_vec())
            .expect("trimesh");
        let shared = GraspObject::with_trimesh(&bottle, &trimesh).expect("same faces");
        // A top-down grasp across the bottle's body, and one off to the side.
        let (low, high) = bottle.bounds();
        let middle = 0.5 * (low + high).as_dvec3();
        let mut closed = 0;
        for offset in [0.0, 0.01] {
            let object_from_tcp = DAffine3::from_rotation_translation(
                glam::DQuat::from_rotation_x(PI),
                middle + DVec3::new(offset, 0.0, 0.02),
            );
            let a = gripper.close(0, &fresh, &object_from_tcp);
            let b = gripper.close(0, &shared, &object_from_tcp);
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "offset {offset}");
            closed += usize::from(a.is_ok());
        }
        assert!(closed > 0, "no test pose closed on the bottle");
        // Another mesh's triangles are refused.
        let cube = crate::shapes::BuiltinObject::Cube.mesh();
        assert!(GraspObject::with_trimesh(&cube, &trimesh).is_none());
    }

    /// Checks `object`'s closures at a grid of poses against parry3d's box–mesh and box–triangle
    /// intersection tests: the pad's box is clear of the object just before its joint value and
    /// inside it just after, the faces under the pad are those a slab of ± the tolerance meets
    /// (up to 2 µm at its boundary), and the contact lies on the pad's face and on the object.
    fn check_closing_against_the_pad_box(object: crate::shapes::BuiltinObject, name: &str) {
        use crate::dataset::{DatasetOptions, Generator};
        let gripper = builtin(name);
        let mesh = object.mesh();
        let grasp_object = GraspObject::new(&mesh).expect("object");
        let trimesh = &grasp_object.mesh;
        let options = DatasetOptions {
            points_per_axis: 2,
            angle_step_rad: 72f64.to_radians(),
            ..DatasetOptions::default()
        };
        let poses = Generator::new(&mesh, &gripper, options).expect("grid");
        let identity = ParryPose::IDENTITY;
        let mut fingers_checked = 0;
        for index in 0..poses.pose_count() {
            let object_from_tcp = poses.pose(index).expect("pose");
            let Ok(closure) = gripper.close(0, &grasp_object, &object_from_tcp) else {
                continue;
            };
            let travels = closure.travels();
            for (i, (contact, finger)) in closure.fingers.iter().zip(&gripper.modes[0]).enumerate()
            {
                let object_from_pad = |travel: f64| object_from_tcp * finger.tcp_from_pad(travel);
                let pad_box = Cuboid::new(finger.pad_half.as_vec3());
                let overlaps = |travel: f64| {
                    let pose = parry_pose(&(object_from_pad(travel) * finger.pad_from_box()));
                    parry3d::query::intersection_test(&pose, &pad_box, &identity, trimesh)
                        .is_ok_and(|hit| hit.intersecting)
                };
                assert!(
                    !overlaps(contact.travel - 2e-5),
                    "{object:?} pose {index}: {contact:?}"
                );
                if contact.travel + 1e-4 < finger.stroke {
                    assert!(
                        overlaps(contact.travel + 1e-4),
                        "{object:?} pose {index}: {contact:?}"
                    );
                }
                let slab_faces = |grow: f32| -> Vec<usize> {
                    let slab = Cuboid::new(
                        Vec3::new(PAD_CONTACT_TOLERANCE_M as f32, 0.0, 0.0)
                            + finger.pad_half.as_vec3() * Vec3::new(0.0, 1.0, 1.0)
                            + Vec3::splat(grow),
                    );
                    let pose = parry_pose(&object_from_pad(contact.travel));
                    let bounds = slab.compute_aabb(&pose).loosened(1e-5);
                    let mut faces: Vec<usize> = trimesh
                        .bvh()
                        .intersect_aabb(&bounds)
                        .filter(|&face| {
                            parry3d::query::intersection_test(
                                &pose,
                                &slab,
                                &identity,
                                &trimesh.triangle(face),
                            )
                            .is_ok_and(|hit| hit.intersecting)
                        })
                        .map(|face| face as usize)
                        .collect();
                    faces.sort_unstable();
                    faces
                };
                let (inner, outer) = (slab_faces(-2e-6), slab_faces(2e-6));
                let under = &contact.faces_under_pad;
                assert!(
                    inner.iter().all(|face| under.contains(face)),
                    "{inner:?} ⊄ {under:?}"
                );
                assert!(
                    under.iter().all(|face| outer.contains(face)),
                    "{under:?} ⊄ {outer:?}"
                );
                let on_pad = object_from_pad(contact.travel)
                    .inverse()
                    .transform_point3(contact.point.as_dvec3());
                let half = finger.pad_half;
                assert!(on_pad.x.abs() < 1e-5, "{on_pad:?}");
                assert!(on_pad.y.abs() <= half.y + 1e-6 && on_pad.z.abs() <= half.z + 1e-6);
                let off = distance_to_surface(&mesh, contact.point);
                assert!(
                    off < 1e-5,
                    "{object:?} pose {index}: {off} m off, {contact:?}"
                );
                assert_eq!(travels[i], contact.travel);
                fingers_checked += 1;
            }
        }
        assert!(
            fingers_checked > 150,
            "{object:?}: {fingers_checked} fingers closed"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn closing_agrees_with_the_pad_box() {
        use crate::shapes::BuiltinObject;
        check_closing_against_the_pad_box(BuiltinObject::Flashlight, "two_finger_adaptive");
        check_closing_against_the_pad_box(BuiltinObject::LightBulb, "three_finger_parallel");
        check_closing_against_the_pad_box(BuiltinObject::Bottle, "robotiq_three_finger");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn three_fingers_close_at_120_degrees() {
        let gripper = builtin("three_finger_parallel");
        let cylinder = centred_cylinder(0.03);
        let closure = gripper
            .close_on_mesh(0, &cylinder, &from_above(0.0))
            .expect("closes");
        check_contacts(&gripper, 0, &cylinder, &closure);
        for contact in &closure.fingers {
            assert!((contact.travel - 0.02).abs() < 1e-3, "{contact:?}");
            assert!((contact.point.truncate().length() - 0.03).abs() < 1e-3);
        }
        for i in 0..3 {
            let (a, b) = (
                closure.fingers[i].normal,
                closure.fingers[(i + 1) % 3].normal,
            );
            let angle = a.dot(b).clamp(-1.0, 1.0).acos().to_degrees();
            assert!((angle - 120.0).abs() < 3.0, "{angle}°");
        }
        let cube = centred_box(0.05);
        let closure = gripper
            .close_on_mesh(0, &cube, &from_above(0.0))
            .expect("closes");
        check_contacts(&gripper, 0, &cube, &closure);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn robotiq_pinches_with_two_and_grips_with_three() {
        let gripper = builtin("robotiq_three_finger");
        let basic = gripper.mode_index("basic").expect("basic");
        let pinch = gripper.mode_index("pinch").expect("pinch");
        let cube = centred_box(0.05);
        let closure = gripper
            .close_on_mesh(pinch, &cube, &from_above(0.0))
            .expect("pinch");
        assert_eq!(closure.fingers.len(), 2);
        check_contacts(&gripper, pinch, &cube, &closure);
        let wide = centred_cylinder(0.05);
        let closure = gripper
            .close_on_mesh(basic, &wide, &from_above(0.0))
            .expect("grip");
        assert_eq!(closure.fingers.len(), 3);
        check_contacts(&gripper, basic, &wide, &closure);
        // A faces B and C: its normal opposes the sum of theirs.
        let [a, b, c] = [0, 1, 2].map(|i| closure.fingers[i].normal);
        assert!(a.dot((b + c).normalize()) < -0.99);
        // B and C sit 45.5 mm off the axis: a thin cylinder slips between them.
        let thin = centred_cylinder(0.03);
        let error = gripper
            .close_on_mesh(basic, &thin, &from_above(0.0))
            .expect_err("b misses");
        assert!(matches!(error, ClosingError::NoContact { ref finger, .. } if finger == "b"));
        assert!(matches!(
            gripper.close_on_mesh(2, &thin, &from_above(0.0)),
            Err(ClosingError::NoSuchMode { mode: 2, modes: 2 })
        ));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn too_wide_and_missed_objects_fail() {
        let gripper = builtin("two_finger_adaptive");
        // Wider than the 0.09 m opening: the open pads are inside the cube...
        let big = centred_box(0.12);
        let error = gripper
            .close_on_mesh(0, &big, &from_above(0.0))
            .expect_err("too wide");
        assert!(
            matches!(error, ClosingError::ObjectWiderThanOpening { .. }),
            "{error}"
        );
        assert!(error.to_string().contains("wider than the opening"));
        // ... or cut through the cube's sides.
        let error = gripper
            .close_on_mesh(0, &centred_box(0.095), &from_above(0.0))
            .expect_err("too wide");
        assert!(
            matches!(error, ClosingError::ObjectWiderThanOpening { .. }),
            "{error}"
        );
        // An object beside the fingers is never touched.
        let aside = DAffine3::from_translation(DVec3::new(0.0, -0.1, 0.0)) * from_above(0.0);
        let error = gripper
            .close_on_mesh(0, &centred_box(0.05), &aside)
            .expect_err("missed");
        assert!(
            matches!(error, ClosingError::NoContact { ref finger, stroke } if finger == "left" && stroke == 0.045),
            "{error}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn world_placement_and_forbidden_faces() {
        let gripper = builtin("two_finger_adaptive");
        let mut cube = centred_box(0.05);
        // Paint the +x side red.
        for face in 0..cube.face_count() {
            if cube.normals()[face].x > 0.99 {
                cube.set_forbidden(face, true, crate::mesh::DEFAULT_MESH_COLOR);
            }
        }
        assert!(cube.colors().contains(&FORBIDDEN_COLOR));
        let object = GraspObject::new(&cube).expect("object");
        let across_x = gripper.close(0, &object, &from_above(0.0)).expect("closes");
        assert!(across_x.touches_forbidden(&cube));
        let across_y = gripper
            .close(0, &object, &from_above(PI / 2.0))
            .expect("closes");
        assert!(!across_y.touches_forbidden(&cube));
        // The same grasp with the cube and the TCP moved into the world by one transform gives
        // the same joint values, and contacts moved by it.
        let world_from_object = DAffine3::from_rotation_translation(
            glam::DQuat::from_rotation_z(0.7),
            DVec3::new(0.5, -0.2, 0.3),
        );
        let world_cube = cube.transformed(&crate::robot::pose_from_affine(&world_from_object));
        let moved = gripper
            .close_on_mesh(0, &world_cube, &(world_from_object * from_above(0.0)))
            .expect("closes");
        for (a, b) in moved.fingers.iter().zip(&across_x.fingers) {
            assert!((a.travel - b.travel).abs() < 1e-5);
            let expected = world_from_object.transform_point3(b.point.as_dvec3());
            // The pad's face touches the cube's face anywhere on it: compare across the face.
            assert!(
                (a.point.as_dvec3() - expected)
                    .dot(world_from_object.matrix3 * DVec3::X)
                    .abs()
                    < 1e-4
            );
            assert_eq!(a.faces_under_pad, b.faces_under_pad);
        }
        // Through the flange: the TCP is 0.16 m beyond it along its z.
        let tcp = gripper.world_from_tcp(&DAffine3::IDENTITY);
        assert!((tcp.translation - DVec3::new(0.0, 0.0, 0.16)).length() < 1e-12);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pads_move_with_the_joint_values() {
        let gripper = builtin("two_finger_adaptive");
        let shapes = gripper.shapes(0, &[0.02, 1.0]);
        let pads: Vec<&GripperShape> = shapes
            .iter()
            .filter(|s| matches!(s.part, GripperPart::Pad { .. }))
            .collect();
        // Left pad face at 0.045 − 0.02 = 0.025, its box 4 mm behind; right clamped to fully
        // closed (face at 0), its box centre 4 mm behind, at −0.004.
        assert!((pads[0].tcp_from_shape.translation.x - 0.029).abs() < 1e-12);
        assert!((pads[1].tcp_from_shape.translation.x + 0.004).abs() < 1e-12);
        assert!(gripper.shapes(5, &[]).is_empty());
        assert!(gripper.mesh(5, &[]).is_none());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_descriptions_are_refused_with_the_field() {
        let error =
            Gripper::from_json("{\n  \"name\": \"g\",\n  \"modes\": [}").expect_err("syntax");
        assert!(
            matches!(error, GripperError::Json { line: 3, .. }),
            "{error}"
        );
        let error = Gripper::from_json(
            "{\"name\": \"g\", \"flange_from_tcp\": {}, \"modes\": [], \"colour\": 1}",
        )
        .expect_err("unknown field");
        assert!(error.to_string().contains("colour"), "{error}");
        let error = Gripper::from_json("{\"name\": \"g\", \"modes\": []}").expect_err("missing");
        assert!(error.to_string().contains("flange_from_tcp"), "{error}");

        let spec = builtin("two_finger_adaptive").spec().clone();
        let refused = |change: &dyn Fn(&mut GripperSpec)| {
            let mut bad = spec.clone();
            change(&mut bad);
            match Gripper::from_spec(bad) {
                Err(GripperError::Invalid { field, detail, .. }) => format!("{field}: {detail}"),
                other => panic!("accepted: {other:?}"),
            }
        };
        let message = refused(&|g| g.modes[0].fingers[1].stroke = -0.01);
        assert!(
            message.starts_with("modes[0].fingers[1].stroke"),
            "{message}"
        );
        let message = refused(&|g| g.modes[0].fingers[0].closing_direction = [0.0, 0.0, -1.0]);
        assert!(
            message.contains("parallel to the approach axis"),
            "{message}"
        );
        let message = refused(&|g| g.modes[0].fingers[0].closing_direction = [0.0; 3]);
        assert!(message.contains("non-zero"), "{message}");
        let message = refused(&|g| g.modes[0].fingers[0].pad.size[1] = 0.0);
        assert!(
            message.starts_with("modes[0].fingers[0].pad.size"),
            "{message}"
        );
        let message = refused(&|g| g.modes[0].fingers.truncate(1));
        assert!(message.contains("at least two fingers"), "{message}");
        let message = refused(&|g| g.modes[0].fingers[1].name = "left".into());
        assert!(
            message.contains("two fingers are named 'left'"),
            "{message}"
        );
        let message = refused(&|g| g.modes.clear());
        assert!(message.starts_with("modes:"), "{message}");
        let message = refused(&|g| g.body[0].shape = ShapeSpec::Sphere { radius: -1.0 });
        assert!(message.starts_with("body[0]"), "{message}");
    }
}
