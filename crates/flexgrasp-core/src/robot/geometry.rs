//! Link geometry: per link, convex collision shapes and drawable visual shapes in the link frame,
//! plus the link pairs that self-collision checks skip.
//!
//! A [`RobotGeometry`] is indexed like [`RobotModel::links`]; each shape sits at `link_from_shape`
//! in its link, so its world pose is `world_from_link * link_from_shape` with `world_from_link`
//! from forward kinematics. [`Geometry`] is the URDF set (box, cylinder, sphere, mesh reference)
//! plus capsules and convex hulls; cylinders and capsules run along their z axis, centred on the
//! shape origin. Collision shapes are prepared once as parry3d shapes (f32); mesh references stay
//! unresolved until the caller, who owns the files, hands the vertices in
//! ([`RobotGeometry::resolve_meshes`]). The built-in iiwa 14's shapes are [`iiwa14_geometry`].

use std::f64::consts::FRAC_PI_2;

use glam::{DAffine3, DQuat, DVec3, Quat, Vec3};
use parry3d::math::Pose as ParryPose;
use parry3d::shape::SharedShape;

use super::{RobotModel, origin_from_xyz_rpy};
use crate::mesh::{DEFAULT_MESH_COLOR, RawMesh, Rgba, TriangleMesh};
use crate::shapes;

/// Segments around the axis of generated cylinders, spheres and capsules.
pub const VISUAL_SEGMENTS: u32 = 32;

/// A file a shape refers to (URDF `<mesh filename=".." scale=".."/>`): the core cannot open it.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshReference {
    /// The file name as written (e.g. `package://my_robot/meshes/link0.obj`).
    pub filename: String,
    /// Scale per axis applied to the file's vertices (1 when not given).
    pub scale: DVec3,
}

/// A shape in its own frame (m). Cylinders and capsules run along z, everything is centred on the
/// origin (unlike [`crate::shapes`], whose meshes rest on z = 0).
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// A box of full side lengths `size`.
    Box {
        /// Side lengths along x, y, z.
        size: DVec3,
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length along z.
        length: f64,
    },
    /// A ball.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A capsule along z: the points within `radius` of the segment from `-length/2` to
    /// `+length/2` (URDF/SDF convention: `length` is the cylindrical part only).
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the segment between the two sphere centres.
        length: f64,
    },
    /// The convex hull of points (e.g. a resolved mesh).
    ConvexHull {
        /// The points; at least four, not all in a plane.
        points: Vec<DVec3>,
    },
    /// A mesh file not loaded yet.
    Mesh(MeshReference),
}

impl Geometry {
    /// Why the geometry is unusable (a non-positive or non-finite size, too few hull points), or
    /// `None` when it is fine.
    pub fn problem(&self) -> Option<String> {
        let positive = |name: &str, value: f64| {
            (!(value.is_finite() && value > 0.0))
                .then(|| format!("{name} must be a positive number, got {value}"))
        };
        match self {
            Geometry::Box { size } => positive("size x", size.x)
                .or_else(|| positive("size y", size.y))
                .or_else(|| positive("size z", size.z)),
            Geometry::Cylinder { radius, length } => {
                positive("radius", *radius).or_else(|| positive("length", *length))
            }
            Geometry::Sphere { radius } => positive("radius", *radius),
            Geometry::Capsule { radius, length } => positive("radius", *radius).or_else(|| {
                (!(length.is_finite() && *length >= 0.0))
                    .then(|| format!("length must be a non-negative number, got {length}"))
            }),
            Geometry::ConvexHull { points } => {
                if points.len() < 4 {
                    Some(format!(
                        "a convex hull needs at least 4 points, got {}",
                        points.len()
                    ))
                } else if points.iter().any(|p| !p.is_finite()) {
                    Some("a convex hull point is not finite".into())
                } else {
                    None
                }
            }
            Geometry::Mesh(reference) => positive("scale x", reference.scale.x.abs())
                .or_else(|| positive("scale y", reference.scale.y.abs()))
                .or_else(|| positive("scale z", reference.scale.z.abs())),
        }
    }

    /// The parry3d shape and its pose in this geometry's frame (`geometry_from_parry`: parry's
    /// cylinders run along y), or `None` for an unresolved mesh or a degenerate hull.
    pub fn parry_shape(&self) -> Option<(ParryPose, SharedShape)> {
        let identity = ParryPose::IDENTITY;
        let shape = match self {
            Geometry::Box { size } => SharedShape::cuboid(
                (0.5 * size.x) as f32,
                (0.5 * size.y) as f32,
                (0.5 * size.z) as f32,
            ),
            Geometry::Cylinder { radius, length } => {
                // Parry's cylinder runs along y; a quarter turn about x takes y to z.
                let y_to_z = ParryPose::from_rotation(Quat::from_rotation_x(FRAC_PI_2 as f32));
                return Some((
                    y_to_z,
                    SharedShape::cylinder((0.5 * length) as f32, *radius as f32),
                ));
            }
            Geometry::Sphere { radius } => SharedShape::ball(*radius as f32),
            Geometry::Capsule { radius, length } => {
                SharedShape::capsule_z((0.5 * length) as f32, *radius as f32)
            }
            Geometry::ConvexHull { points } => {
                let points: Vec<Vec3> = points.iter().map(|p| p.as_vec3()).collect();
                SharedShape::convex_hull(&points)?
            }
            Geometry::Mesh(_) => return None,
        };
        Some((identity, shape))
    }

    /// The signed distance (m) from `point` (in this geometry's frame) to the shape's surface:
    /// negative inside. `None` for an unresolved mesh or a degenerate hull.
    pub fn signed_distance(&self, point: DVec3) -> Option<f64> {
        // Distance from (outside-ness per axis) to a box-like region: the usual SDF.
        let box_like =
            |excess: DVec3| excess.max(DVec3::ZERO).length() + excess.max_element().min(0.0);
        Some(match self {
            Geometry::Box { size } => box_like(point.abs() - 0.5 * *size),
            Geometry::Cylinder { radius, length } => {
                let radial = point.truncate().length() - radius;
                let axial = point.z.abs() - 0.5 * length;
                let deepest = radial.max(axial);
                if deepest < 0.0 {
                    deepest
                } else {
                    radial.max(0.0).hypot(axial.max(0.0))
                }
            }
            Geometry::Sphere { radius } => point.length() - radius,
            Geometry::Capsule { radius, length } => {
                let half = 0.5 * length;
                let on_axis = DVec3::new(0.0, 0.0, point.z.clamp(-half, half));
                (point - on_axis).length() - radius
            }
            Geometry::ConvexHull { .. } => {
                let (pose, shape) = self.parry_shape()?;
                let local = pose.inverse_transform_point(point.as_vec3());
                let projection = shape.project_local_point(local, false);
                let distance = f64::from((projection.point - local).length());
                if projection.is_inside {
                    -distance
                } else {
                    distance
                }
            }
            Geometry::Mesh(_) => return None,
        })
    }

    /// Whether `point` (in this geometry's frame) is inside the shape or within `tolerance` of it
    /// (a negative `tolerance` asks for that much depth); always `false` for an unresolved mesh.
    pub fn contains_point(&self, point: DVec3, tolerance: f64) -> bool {
        self.signed_distance(point)
            .is_some_and(|distance| distance <= tolerance)
    }

    /// A closed triangle mesh of the shape in its frame, painted `color`, for drawing (`None` for
    /// an unresolved mesh or a degenerate hull). Round shapes use [`VISUAL_SEGMENTS`] segments.
    pub fn triangle_mesh(&self, color: Rgba) -> Option<TriangleMesh> {
        let raw = match self {
            Geometry::Box { size } => shapes::translated(
                shapes::box_mesh(size.as_vec3(), 1),
                Vec3::new(0.0, 0.0, -0.5 * size.z as f32),
            ),
            Geometry::Cylinder { radius, length } => shapes::translated(
                shapes::cylinder(*radius as f32, *length as f32, VISUAL_SEGMENTS),
                Vec3::new(0.0, 0.0, -0.5 * *length as f32),
            ),
            Geometry::Sphere { radius } => shapes::translated(
                shapes::uv_sphere(*radius as f32, VISUAL_SEGMENTS, VISUAL_SEGMENTS / 2),
                Vec3::new(0.0, 0.0, -*radius as f32),
            ),
            Geometry::Capsule { radius, length } => capsule_raw(*radius, *length),
            Geometry::ConvexHull { points } => {
                let points: Vec<Vec3> = points.iter().map(|p| p.as_vec3()).collect();
                let (positions, triangles) =
                    parry3d::transformation::try_convex_hull(&points).ok()?;
                let colors = vec![DEFAULT_MESH_COLOR; triangles.len()];
                RawMesh {
                    positions,
                    triangles,
                    colors,
                }
            }
            Geometry::Mesh(_) => return None,
        };
        let raw = shapes::painted(raw, color);
        let flags = vec![false; raw.triangles.len()];
        TriangleMesh::from_raw_with_flags(raw, flags)
            .ok()
            .map(|(mesh, _)| mesh)
    }
}

/// A capsule along z, centred: two hemispheres joined by a cylinder, as a surface of revolution.
fn capsule_raw(radius: f64, length: f64) -> RawMesh {
    let quarter = (VISUAL_SEGMENTS / 4).max(2);
    let half = 0.5 * length;
    let mut profile = Vec::with_capacity(2 * quarter as usize + 2);
    // Bottom pole up to the equator of the lower hemisphere, then the upper one.
    for k in 0..=quarter {
        let angle = FRAC_PI_2 * f64::from(k) / f64::from(quarter);
        profile.push((
            (radius * angle.sin()) as f32,
            (-half - radius * angle.cos()) as f32,
        ));
    }
    for k in 0..=quarter {
        let angle = FRAC_PI_2 * f64::from(k) / f64::from(quarter);
        profile.push((
            (radius * angle.cos()) as f32,
            (half + radius * angle.sin()) as f32,
        ));
    }
    shapes::lathe(&profile, VISUAL_SEGMENTS, &[])
}

/// The f32 parry3d pose of a rigid f64 transform.
pub(crate) fn parry_pose(transform: &DAffine3) -> ParryPose {
    let rotation = DQuat::from_mat3(&transform.matrix3).normalize().as_quat();
    ParryPose::from_parts(transform.translation.as_vec3(), rotation)
}

/// A collision shape of a link: a [`Geometry`] at `link_from_shape`, with its parry3d shape
/// prepared once (convex, except unresolved meshes, which have none).
#[derive(Debug, Clone)]
pub struct CollisionShape {
    link_from_shape: DAffine3,
    geometry: Geometry,
    /// `link_from_parry` and the shape.
    parry: Option<(ParryPose, SharedShape)>,
}

impl PartialEq for CollisionShape {
    fn eq(&self, other: &Self) -> bool {
        self.link_from_shape == other.link_from_shape && self.geometry == other.geometry
    }
}

impl CollisionShape {
    /// A collision shape at `link_from_shape` in its link (must be rigid).
    pub fn new(link_from_shape: DAffine3, geometry: Geometry) -> Self {
        let parry = geometry.parry_shape().map(|(shape_from_parry, shape)| {
            (parry_pose(&link_from_shape) * shape_from_parry, shape)
        });
        Self {
            link_from_shape,
            geometry,
            parry,
        }
    }

    /// Where the shape sits in its link.
    pub fn link_from_shape(&self) -> DAffine3 {
        self.link_from_shape
    }

    /// The shape.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The prepared parry3d shape and its pose in the link (`link_from_parry`, f32), or `None`
    /// for an unresolved mesh.
    pub fn parry(&self) -> Option<(&ParryPose, &SharedShape)> {
        self.parry.as_ref().map(|(pose, shape)| (pose, shape))
    }

    /// Whether `point_in_link` is inside the shape or within `tolerance` of it.
    pub fn contains_point(&self, point_in_link: DVec3, tolerance: f64) -> bool {
        let local = self
            .link_from_shape
            .inverse()
            .transform_point3(point_in_link);
        self.geometry.contains_point(local, tolerance)
    }
}

/// A drawable shape of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct VisualShape {
    /// Where the shape sits in its link.
    pub link_from_shape: DAffine3,
    /// The shape.
    pub geometry: Geometry,
    /// Its colour (URDF `<material>`; [`DEFAULT_MESH_COLOR`] when none is given).
    pub color: Rgba,
}

impl VisualShape {
    /// The shape as a triangle mesh in the link frame (`None` for an unresolved mesh).
    pub fn mesh_in_link(&self) -> Option<TriangleMesh> {
        let mesh = self.geometry.triangle_mesh(self.color)?;
        Some(mesh.transformed(&super::pose_from_affine(&self.link_from_shape)))
    }
}

/// The shapes of one link, in its frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkGeometry {
    /// Convex shapes whose union covers the link, for collision checks.
    pub collision: Vec<CollisionShape>,
    /// Shapes to draw.
    pub visual: Vec<VisualShape>,
}

/// Collision and visual geometry of every link of a robot, and the link pairs self-collision
/// checks skip.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotGeometry {
    /// One entry per link, indexed like [`RobotModel::links`].
    pub links: Vec<LinkGeometry>,
    /// Link pairs `(a, b)` with `a < b` that are never checked against each other: adjacent links
    /// (they touch at their joint by design) and pairs the kinematics keep apart. Sorted.
    pub ignored_pairs: Vec<(usize, usize)>,
}

impl RobotGeometry {
    /// No shapes for `link_count` links and no ignored pairs.
    pub fn empty(link_count: usize) -> Self {
        Self {
            links: vec![LinkGeometry::default(); link_count],
            ignored_pairs: Vec::new(),
        }
    }

    /// The parent–child link pairs of every joint of `robot`, as sorted `(a, b)` with `a < b`.
    pub fn adjacent_pairs(robot: &RobotModel) -> Vec<(usize, usize)> {
        let mut pairs: Vec<(usize, usize)> = robot
            .joints()
            .iter()
            .map(|joint| ordered(joint.parent, joint.child))
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs
    }

    /// Adds `(a, b)` (either order) to the ignored pairs.
    pub fn ignore_pair(&mut self, a: usize, b: usize) {
        let pair = ordered(a, b);
        if let Err(at) = self.ignored_pairs.binary_search(&pair) {
            self.ignored_pairs.insert(at, pair);
        }
    }

    /// Whether links `a` and `b` are never checked against each other (a link is never checked
    /// against itself).
    pub fn is_ignored(&self, a: usize, b: usize) -> bool {
        a == b || self.ignored_pairs.binary_search(&ordered(a, b)).is_ok()
    }

    /// The link pairs a self-collision check tests: both links have collision shapes and the pair
    /// is not ignored.
    pub fn checked_pairs(&self) -> Vec<(usize, usize)> {
        let has_shapes = |l: usize| self.links[l].collision.iter().any(|s| s.parry.is_some());
        let n = self.links.len();
        (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .filter(|&(a, b)| !self.is_ignored(a, b) && has_shapes(a) && has_shapes(b))
            .collect()
    }

    /// The smallest distance between the collision shapes of links `a` and `b` with the link
    /// frames `world_from_links` (from forward kinematics), 0 when they overlap; `None` when a
    /// link has no usable shape or an index is out of range.
    pub fn link_distance(&self, world_from_links: &[DAffine3], a: usize, b: usize) -> Option<f64> {
        let (frame_a, frame_b) = (world_from_links.get(a)?, world_from_links.get(b)?);
        let (pose_a, pose_b) = (parry_pose(frame_a), parry_pose(frame_b));
        let mut best: Option<f64> = None;
        for (link_from_a, shape_a) in self
            .links
            .get(a)?
            .collision
            .iter()
            .filter_map(|s| s.parry())
        {
            for (link_from_b, shape_b) in self
                .links
                .get(b)?
                .collision
                .iter()
                .filter_map(|s| s.parry())
            {
                let distance = parry3d::query::distance(
                    &(pose_a * *link_from_a),
                    shape_a.as_ref(),
                    &(pose_b * *link_from_b),
                    shape_b.as_ref(),
                )
                .ok()?;
                let distance = f64::from(distance.distance.max(0.0));
                best = Some(best.map_or(distance, |b: f64| b.min(distance)));
            }
        }
        best
    }

    /// The checked link pairs ([`checked_pairs`](Self::checked_pairs)) whose collision shapes
    /// overlap with the link frames `world_from_links` (one per link, from forward kinematics;
    /// empty when fewer frames than links are given).
    pub fn self_collisions(&self, world_from_links: &[DAffine3]) -> Vec<(usize, usize)> {
        if world_from_links.len() < self.links.len() {
            return Vec::new();
        }
        let poses: Vec<ParryPose> = world_from_links.iter().map(parry_pose).collect();
        self.checked_pairs()
            .into_iter()
            .filter(|&(a, b)| {
                self.links[a]
                    .collision
                    .iter()
                    .filter_map(|s| s.parry())
                    .any(|(link_from_a, shape_a)| {
                        self.links[b]
                            .collision
                            .iter()
                            .filter_map(|s| s.parry())
                            .any(|(link_from_b, shape_b)| {
                                parry3d::query::intersection_test(
                                    &(poses[a] * *link_from_a),
                                    shape_a.as_ref(),
                                    &(poses[b] * *link_from_b),
                                    shape_b.as_ref(),
                                )
                                .is_ok_and(|hit| hit.intersecting)
                            })
                    })
            })
            .collect()
    }

    /// All visual shapes of `link` as one mesh in the link frame (`None` when it has nothing
    /// drawable).
    pub fn visual_mesh(&self, link: usize) -> Option<TriangleMesh> {
        let parts: Vec<RawMesh> = self
            .links
            .get(link)?
            .visual
            .iter()
            .filter_map(VisualShape::mesh_in_link)
            .map(|mesh| {
                let (positions, triangles, colors, _) = mesh.into_parts();
                RawMesh {
                    positions,
                    triangles,
                    colors,
                }
            })
            .collect();
        if parts.is_empty() {
            return None;
        }
        let raw = shapes::merged(parts);
        let flags = vec![false; raw.triangles.len()];
        TriangleMesh::from_raw_with_flags(raw, flags)
            .ok()
            .map(|(mesh, _)| mesh)
    }

    /// Replaces every collision [`Geometry::Mesh`] by the convex hull of its file's vertices:
    /// `resolve` returns the vertices (m, before the reference's scale) or `None` when the file
    /// is not available. Returns how many references stayed unresolved.
    pub fn resolve_meshes(
        &mut self,
        mut resolve: impl FnMut(&MeshReference) -> Option<Vec<DVec3>>,
    ) -> usize {
        let mut unresolved = 0;
        for link in &mut self.links {
            for shape in &mut link.collision {
                let Geometry::Mesh(reference) = &shape.geometry else {
                    continue;
                };
                let hull = resolve(reference).map(|points| Geometry::ConvexHull {
                    points: points.into_iter().map(|p| p * reference.scale).collect(),
                });
                match hull {
                    Some(hull) if hull.problem().is_none() => {
                        *shape = CollisionShape::new(shape.link_from_shape, hull);
                    }
                    _ => unresolved += 1,
                }
            }
        }
        unresolved
    }
}

fn ordered(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

/// KUKA orange (RGB 255, 108, 10), as on the real arm's covers.
const IIWA_ORANGE: Rgba = Rgba::rgb(1.0, 0.4235, 0.0392);
/// The light grey of the arm's drive housings.
const IIWA_GREY: Rgba = Rgba::rgb(0.6, 0.6, 0.6);

/// One cylinder of the iiwa's envelope: link index, centre xyz and axis rpy in the link frame
/// (m, rad), radius, length, colour.
struct IiwaCylinder {
    link: usize,
    xyz: [f64; 3],
    rpy: [f64; 3],
    radius: f64,
    length: f64,
    color: Rgba,
}

/// How much wider (m) each iiwa collision cylinder is than the envelope cylinder it covers.
pub const IIWA_RADIAL_MARGIN_M: f64 = 0.008;
/// How much longer (m) each iiwa collision cylinder is than its envelope cylinder, at each end.
pub const IIWA_AXIAL_MARGIN_M: f64 = 0.005;

/// The iiwa 14's envelope cylinders (see [`iiwa14_geometry`]).
const IIWA_CYLINDERS: [IiwaCylinder; 9] = [
    IiwaCylinder {
        link: 0,
        xyz: [-0.015, 0.0, 0.07],
        rpy: [0.0, 0.0, 0.0],
        radius: 0.139,
        length: 0.17,
        color: IIWA_GREY,
    },
    IiwaCylinder {
        link: 1,
        xyz: [0.0, -0.014, 0.14],
        rpy: [0.0, 0.0, 0.0],
        radius: 0.101,
        length: 0.29,
        color: IIWA_GREY,
    },
    IiwaCylinder {
        link: 2,
        xyz: [0.0, 0.056, 0.035],
        rpy: [FRAC_PI_2, 0.0, 0.0],
        radius: 0.101,
        length: 0.29,
        color: IIWA_ORANGE,
    },
    IiwaCylinder {
        link: 3,
        xyz: [0.0, 0.025, 0.137],
        rpy: [0.0, 0.0, 0.0],
        radius: 0.092,
        length: 0.29,
        color: IIWA_GREY,
    },
    IiwaCylinder {
        link: 4,
        xyz: [0.0, 0.056, 0.025],
        rpy: [FRAC_PI_2, 0.0, 0.0],
        radius: 0.092,
        length: 0.25,
        color: IIWA_ORANGE,
    },
    IiwaCylinder {
        link: 5,
        xyz: [0.0, 0.03, 0.13],
        rpy: [-0.3, 0.0, 0.0],
        radius: 0.07,
        length: 0.29,
        color: IIWA_GREY,
    },
    IiwaCylinder {
        link: 6,
        xyz: [0.0, 0.0, 0.0],
        rpy: [0.0, 0.0, 0.0],
        radius: 0.07,
        length: 0.13,
        color: IIWA_ORANGE,
    },
    IiwaCylinder {
        link: 6,
        xyz: [0.0, 0.035, 0.0],
        rpy: [FRAC_PI_2, 0.0, 0.0],
        radius: 0.065,
        length: 0.07,
        color: IIWA_ORANGE,
    },
    IiwaCylinder {
        link: 7,
        xyz: [0.0, 0.0, 0.017],
        rpy: [0.0, 0.0, 0.0],
        radius: 0.052,
        length: 0.056,
        color: IIWA_GREY,
    },
];

/// Non-adjacent link pairs of the iiwa 14 that self-collision checks skip:
/// - base and link 2: link 2 turns about the shoulder 0.2 m above the base and, within ±120° of
///   joint 2, stays more than 1 mm clear of it even with the collision margins (a grid over
///   joints 1 and 2, the only ones that move one relative to the other, checks this);
/// - links 5 and 7, across the spherical wrist: link 6 between them is 0.081 m long, so their
///   envelopes overlap around joint 6 in every configuration (also at home). The same filter is
///   applied to the Panda's wrist in Drake. A tool folded back onto the forearm still shows up,
///   as a collision of the gripper (mounted on the flange) with link 5.
pub const IIWA_FAR_PAIRS: [(usize, usize); 2] = [(0, 2), (5, 7)];

/// The built-in iiwa 14's geometry, links as in [`super::iiwa14::model`] (the flange has none:
/// the gripper mounts there). Visual shapes are the links' envelope cylinders, in the link
/// frames. Links 0–5: the cylinders of the `iiwa14_primitive_collision.urdf` of Drake's
/// `manipulation/models/iiwa_description`, fitted there to KUKA's link meshes: radius 0.139 m (base, offset 15 mm backwards for the connectors),
/// 0.101 m (shoulder links 1–2), 0.092 m (upper arm and elbow, links 3–4), 0.07 m (forearm, link 5,
/// tilted 0.3 rad towards the wrist housing), 0.25–0.29 m long. Links 6–7 (meshes in that file)
/// are estimated from Drake's sphere and polytope models of the same arm: the wrist housing as a
/// 0.07 m radius cylinder about joint 6 plus a 0.065 m one towards joint 7, and link 7 as a
/// 0.052 m radius disc up to the flange.
///
/// Collision shapes are these cylinders made [`IIWA_RADIAL_MARGIN_M`] wider and
/// [`IIWA_AXIAL_MARGIN_M`] longer at each end. Capsules were tried first: on links this short and
/// fat (length ≈ 3 radii) a capsule that covers the cylinder's rim sticks out 6–7 cm past its end
/// cap, so links 1 and 3 (and 5 and 7), coaxial with one short link between them, overlapped at
/// the home configuration.
///
/// Ignored pairs: the adjacent links and [`IIWA_FAR_PAIRS`].
pub fn iiwa14_geometry() -> RobotGeometry {
    let robot = super::iiwa14::model();
    let mut geometry = RobotGeometry::empty(robot.links().len());
    for cylinder in &IIWA_CYLINDERS {
        let link_from_shape = origin_from_xyz_rpy(cylinder.xyz, cylinder.rpy);
        let link = &mut geometry.links[cylinder.link];
        link.visual.push(VisualShape {
            link_from_shape,
            geometry: Geometry::Cylinder {
                radius: cylinder.radius,
                length: cylinder.length,
            },
            color: cylinder.color,
        });
        let collision = Geometry::Cylinder {
            radius: cylinder.radius + IIWA_RADIAL_MARGIN_M,
            length: cylinder.length + 2.0 * IIWA_AXIAL_MARGIN_M,
        };
        link.collision
            .push(CollisionShape::new(link_from_shape, collision));
    }
    geometry.ignored_pairs = RobotGeometry::adjacent_pairs(&robot);
    for (a, b) in IIWA_FAR_PAIRS {
        geometry.ignore_pair(a, b);
    }
    geometry
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{SplitMix64, iiwa14};
    use std::f64::consts::{PI, TAU};

    /// Points on a mesh: its vertices and a few random points on every face.
    fn surface_samples(mesh: &TriangleMesh, rng: &mut SplitMix64) -> Vec<DVec3> {
        let mut points: Vec<DVec3> = mesh.positions().iter().map(|p| p.as_dvec3()).collect();
        for face in 0..mesh.face_count() {
            let [a, b, c] = mesh.face_vertices(face).map(|v| v.as_dvec3());
            for _ in 0..3 {
                let (mut u, mut v) = (rng.next_f64(), rng.next_f64());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                points.push(a + (b - a) * u + (c - a) * v);
            }
        }
        points
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn iiwa_collision_shapes_cover_the_visual_surfaces() {
        let geometry = iiwa14_geometry();
        let mut rng = SplitMix64::new(1);
        for (link, shapes) in geometry.links.iter().enumerate().take(8) {
            assert!(!shapes.visual.is_empty(), "link {link} has nothing to draw");
            assert!(!shapes.collision.is_empty(), "link {link} has no collision");
            for visual in &shapes.visual {
                let mesh = visual.mesh_in_link().expect("procedural mesh");
                for point in surface_samples(&mesh, &mut rng) {
                    // Inside by at least 3 mm (the margin), both analytically and in parry3d.
                    let inside = shapes
                        .collision
                        .iter()
                        .any(|shape| shape.contains_point(point, -0.003));
                    assert!(inside, "link {link}: {point} not covered");
                    let inside_parry = shapes.collision.iter().any(|shape| {
                        let (pose, parry) = shape.parry().expect("convex");
                        parry.contains_point(pose, point.as_vec3())
                    });
                    assert!(inside_parry, "link {link}: {point} not inside in parry3d");
                }
            }
        }
        assert!(geometry.links[8].collision.is_empty());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn iiwa_pairs_and_home_configuration() {
        let robot = iiwa14::model();
        let geometry = iiwa14_geometry();
        for link in 0..8 {
            assert!(geometry.is_ignored(link, link + 1), "{link}-{}", link + 1);
        }
        assert!(geometry.is_ignored(2, 0));
        assert!(geometry.is_ignored(5, 7));
        assert!(!geometry.is_ignored(1, 3));
        assert!(!geometry.is_ignored(0, 7));
        // 8 links with shapes: 28 pairs, less 7 adjacent ones and the 2 far pairs.
        assert_eq!(geometry.checked_pairs().len(), 19);
        let home = robot.forward_kinematics(robot.home()).expect("fk");
        assert_eq!(geometry.self_collisions(&home), Vec::new());
        for (a, b) in geometry.checked_pairs() {
            let distance = geometry.link_distance(&home, a, b).expect("shapes");
            assert!(distance > 0.0, "{a}-{b} touch at home");
        }
        // Shoulder and elbow folded down: the wrist hits the base.
        let folded = [0.0, 2.0, 0.0, -2.0, 0.0, 0.0, 0.0];
        let frames = robot.forward_kinematics(&folded).expect("fk");
        assert_eq!(geometry.self_collisions(&frames), vec![(0, 5), (0, 6)]);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn iiwa_base_and_link2_never_touch() {
        // Only joints 1 and 2 move link 2 relative to the base: a grid over both, with the
        // limits of joint 2 included.
        let robot = iiwa14::model();
        let geometry = iiwa14_geometry();
        let limit = robot.joints()[1].limits.upper;
        let mut q = [0.0; 7];
        let mut closest = f64::INFINITY;
        for i in 0..12 {
            for j in 0..=60 {
                q[0] = -PI + TAU * f64::from(i) / 12.0;
                q[1] = -limit + 2.0 * limit * f64::from(j) / 60.0;
                let frames = robot.forward_kinematics(&q).expect("fk");
                closest = closest.min(geometry.link_distance(&frames, 0, 2).expect("shapes"));
            }
        }
        assert!(closest > 0.001, "closest approach {closest}");
        // Links 0 and 3 are not ignored: they can meet.
        assert!(!geometry.is_ignored(0, 3));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn geometry_meshes_contain_and_resolve() {
        let shapes = [
            Geometry::Box {
                size: DVec3::new(0.1, 0.2, 0.3),
            },
            Geometry::Cylinder {
                radius: 0.05,
                length: 0.2,
            },
            Geometry::Sphere { radius: 0.07 },
            Geometry::Capsule {
                radius: 0.04,
                length: 0.1,
            },
        ];
        let mut rng = SplitMix64::new(2);
        for geometry in &shapes {
            assert_eq!(geometry.problem(), None);
            let mesh = geometry.triangle_mesh(IIWA_ORANGE).expect("mesh");
            assert!(mesh.signed_volume() > 0.0, "{geometry:?} inside out");
            let (lo, hi) = mesh.bounds();
            assert!((lo + hi).length() < 1e-6, "{geometry:?} not centred");
            let (pose, parry) = geometry.parry_shape().expect("convex");
            for point in surface_samples(&mesh, &mut rng) {
                assert!(geometry.contains_point(point, 1e-6), "{geometry:?} {point}");
                let d = parry.distance_to_point(&pose, point.as_vec3(), true);
                assert!(d < 1e-5, "{geometry:?} {point} parry distance {d}");
                assert!(!geometry.contains_point(point * 1.05, 1e-6));
            }
        }
        assert!(
            Geometry::Sphere { radius: -1.0 }
                .problem()
                .is_some_and(|p| p.contains("radius"))
        );
        // A mesh reference resolves to the convex hull of its scaled vertices.
        let mut geometry = RobotGeometry::empty(2);
        let reference = MeshReference {
            filename: "package://x/cube.obj".into(),
            scale: DVec3::splat(2.0),
        };
        geometry.links[1].collision.push(CollisionShape::new(
            DAffine3::IDENTITY,
            Geometry::Mesh(reference.clone()),
        ));
        geometry.links[1].collision.push(CollisionShape::new(
            DAffine3::IDENTITY,
            Geometry::Mesh(MeshReference {
                filename: "missing.stl".into(),
                ..reference
            }),
        ));
        assert!(geometry.links[1].collision[0].parry().is_none());
        let cube: Vec<DVec3> = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64))
            .collect();
        let unresolved =
            geometry.resolve_meshes(|r| r.filename.ends_with("cube.obj").then(|| cube.clone()));
        assert_eq!(unresolved, 1);
        let hull = &geometry.links[1].collision[0];
        assert!(hull.parry().is_some());
        assert!(hull.contains_point(DVec3::splat(1.9), 1e-9));
        assert!(!hull.contains_point(DVec3::splat(2.1), 1e-9));
        geometry.ignore_pair(1, 0);
        geometry.ignore_pair(0, 1);
        assert_eq!(geometry.ignored_pairs, vec![(0, 1)]);
    }
}
