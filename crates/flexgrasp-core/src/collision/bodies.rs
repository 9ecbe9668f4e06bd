//! The bodies of a collision world: shapes moving with the active robot's links, static
//! obstacles (primitives, meshes, other robots) and movable objects, built once from the scene.

use glam::{DAffine3, Vec3};
use parry3d::math::Pose as ParryPose;
use parry3d::shape::{SharedShape, TriMesh};

use super::narrow::Bound;
use super::{Body, CollisionError, CollisionRobot, Group};
use crate::mesh::TriangleMesh;
use crate::robot::affine_from_pose;
use crate::robot::geometry::parry_pose;
use crate::scene::{SceneBody, SceneShape};

/// A convex mesh is one whose volume is within this fraction of its convex hull's.
const CONVEX_VOLUME_TOLERANCE: f64 = 1e-3;

/// A convex shape moving with a link of the active robot.
#[derive(Debug, Clone)]
pub(super) struct Mover {
    pub(super) name: String,
    pub(super) body: Body,
    pub(super) group: Group,
    pub(super) link: usize,
    pub(super) link_from_shape: ParryPose,
    pub(super) shape: SharedShape,
    /// Bounding-sphere centre in the link frame, and radius.
    pub(super) center_in_link: Vec3,
    pub(super) radius: f32,
    /// Half extents of the shape's local bounding box (centred on the sphere's centre): an
    /// oriented box in the world, the middle phase between the spheres and the exact query.
    pub(super) box_half: Vec3,
    /// Whether a joint moves it (the base does not).
    pub(super) moves: bool,
}

/// A body that does not move with the active robot.
#[derive(Debug, Clone)]
pub(super) struct StaticBody {
    pub(super) name: String,
    pub(super) body: Body,
    pub(super) group: Group,
    pub(super) pose: ParryPose,
    pub(super) shape: SharedShape,
    pub(super) bound: Bound,
    pub(super) padding: f32,
}

/// A movable object.
#[derive(Debug, Clone)]
pub(super) struct ObjectBody {
    pub(super) name: String,
    pub(super) world_from_object: DAffine3,
    pub(super) pose: ParryPose,
    /// The convex hull (a triangle mesh when the object is flat).
    pub(super) hull: SharedShape,
    /// The exact mesh when the object is not convex (the hull is exact otherwise).
    pub(super) exact: Option<SharedShape>,
    /// The forbidden faces as a mesh, and each of its triangles' face index in the object mesh.
    pub(super) forbidden: Option<(SharedShape, Vec<usize>)>,
    pub(super) padding: f32,
    pub(super) bound: Bound,
}
/// A mover with its bounding sphere.
pub(super) fn mover(
    name: String,
    body: Body,
    group: Group,
    link: usize,
    link_from_shape: ParryPose,
    shape: SharedShape,
    moves: bool,
) -> Mover {
    let local = shape.compute_local_aabb();
    Mover {
        name,
        body,
        group,
        link,
        center_in_link: link_from_shape.transform_point(local.center()),
        radius: local.half_extents().length(),
        box_half: local.half_extents(),
        link_from_shape,
        shape,
        moves,
    }
}
/// A mesh's parry shapes, see [`mesh_shape`].
pub(super) struct MeshShapes {
    /// The hull of a closed convex mesh, else the triangle mesh.
    pub exact: SharedShape,
    /// The convex hull, when parry could build one.
    pub hull: Option<SharedShape>,
    /// Whether `exact` is the hull.
    pub convex: bool,
}

/// The parry shape of a closed convex mesh (its hull), or its triangle mesh; the hull is
/// computed once for both uses.
pub(super) fn mesh_shape(name: &str, mesh: &TriangleMesh) -> Result<MeshShapes, CollisionError> {
    let hull = SharedShape::convex_hull(mesh.positions());
    if let Some(hull) = &hull {
        let hull_volume = f64::from(hull.mass_properties(1.0).mass());
        let volume = mesh.signed_volume();
        if hull_volume > 0.0
            && (hull_volume - volume).abs() <= CONVEX_VOLUME_TOLERANCE * hull_volume
        {
            return Ok(MeshShapes {
                exact: hull.clone(),
                hull: Some(hull.clone()),
                convex: true,
            });
        }
    }
    let trimesh =
        TriMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec()).map_err(|error| {
            CollisionError::Shape {
                body: name.to_owned(),
                detail: error.to_string(),
            }
        })?;
    Ok(MeshShapes {
        exact: SharedShape::new(trimesh),
        hull,
        convex: false,
    })
}

pub(super) fn bound_of(pose: &ParryPose, shape: &SharedShape) -> Bound {
    if shape.as_halfspace().is_some() {
        let normal = pose.rotation * Vec3::Z;
        Bound::Plane {
            normal,
            offset: normal.dot(pose.translation),
        }
    } else {
        Bound::Aabb(shape.compute_aabb(pose))
    }
}

pub(super) fn obstacle_body(
    index: usize,
    body: &SceneBody,
    mesh: Option<&TriangleMesh>,
) -> Result<StaticBody, CollisionError> {
    let world_from_body = parry_pose(&affine_from_pose(&body.pose));
    let (body_from_shape, shape) = match (&body.shape, mesh) {
        (SceneShape::Plane {}, _) => (ParryPose::IDENTITY, SharedShape::halfspace(Vec3::Z)),
        (shape, _) if shape.primitive_geometry().is_some() => shape
            .primitive_geometry()
            .and_then(|g| g.parry_shape())
            .ok_or_else(|| CollisionError::Shape {
                body: body.name.clone(),
                detail: "unusable primitive".into(),
            })?,
        (_, Some(mesh)) => (ParryPose::IDENTITY, mesh_shape(&body.name, mesh)?.exact),
        (_, None) => {
            return Err(CollisionError::Shape {
                body: body.name.clone(),
                detail: "its mesh was not resolved".into(),
            });
        }
    };
    let pose = world_from_body * body_from_shape;
    Ok(StaticBody {
        name: body.name.clone(),
        body: Body::Obstacle(index),
        group: Group::Obstacle(index),
        bound: bound_of(&pose, &shape),
        pose,
        shape,
        padding: body.padding.unwrap_or(0.0) as f32,
    })
}

pub(super) fn other_robot_bodies(
    index: usize,
    robot: &CollisionRobot,
) -> Result<Vec<StaticBody>, CollisionError> {
    let frames = robot
        .model
        .forward_kinematics(&robot.configuration)
        .map_err(|e| CollisionError::Robot {
            robot: robot.name.clone(),
            detail: e.to_string(),
        })?;
    let mut bodies = Vec::new();
    let mut push = |link: usize, name: String, pose: ParryPose, shape: SharedShape| {
        bodies.push(StaticBody {
            name,
            body: Body::OtherRobot { robot: index, link },
            group: Group::OtherRobot(index),
            bound: bound_of(&pose, &shape),
            pose,
            shape,
            padding: 0.0,
        });
    };
    for (link, shapes) in robot.geometry.links.iter().enumerate() {
        let Some(frame) = frames.get(link) else {
            continue;
        };
        for shape in &shapes.collision {
            if let Some((link_from_parry, parry)) = shape.parry() {
                let name = format!("{}/{}", robot.name, robot.model.links()[link].name);
                push(
                    link,
                    name,
                    parry_pose(frame) * *link_from_parry,
                    parry.clone(),
                );
            }
        }
    }
    if let (Some(gripper), Some(frame)) = (&robot.gripper, frames.get(robot.mount_link)) {
        let world_from_tcp = gripper.world_from_tcp(frame);
        for shape in gripper.shapes(0, &[]) {
            if let Some((shape_from_parry, parry)) = shape.geometry.parry_shape() {
                let pose = parry_pose(&(world_from_tcp * shape.tcp_from_shape)) * shape_from_parry;
                push(
                    robot.mount_link,
                    format!("{}/gripper", robot.name),
                    pose,
                    parry,
                );
            }
        }
    }
    Ok(bodies)
}

pub(super) fn object_body(
    body: &SceneBody,
    mesh: &TriangleMesh,
) -> Result<ObjectBody, CollisionError> {
    let fail = |detail: String| CollisionError::Shape {
        body: body.name.clone(),
        detail,
    };
    let MeshShapes {
        exact,
        hull,
        convex,
    } = mesh_shape(&body.name, mesh)?;
    let hull = hull.unwrap_or_else(|| exact.clone());
    let forbidden_faces: Vec<usize> = (0..mesh.face_count())
        .filter(|&f| mesh.forbidden()[f])
        .collect();
    let forbidden = if forbidden_faces.is_empty() {
        None
    } else {
        let triangles: Vec<[u32; 3]> = forbidden_faces
            .iter()
            .map(|&f| mesh.triangles()[f])
            .collect();
        let trimesh = TriMesh::new(mesh.positions().to_vec(), triangles)
            .map_err(|e| fail(format!("forbidden faces: {e}")))?;
        Some((SharedShape::new(trimesh), forbidden_faces))
    };
    let world_from_object = affine_from_pose(&body.pose);
    let pose = parry_pose(&world_from_object);
    Ok(ObjectBody {
        name: body.name.clone(),
        world_from_object,
        bound: Bound::Aabb(hull.compute_aabb(&pose)),
        pose,
        exact: (!convex).then_some(exact),
        hull,
        forbidden,
        padding: body.padding.unwrap_or(0.0) as f32,
    })
}
