//! Property tests of the mesh pipeline on random shapes (native only: proptest needs an OS RNG).
//!
//! Each property is one the foundation issue names: closed meshes have outward normals, decimation
//! keeps forbidden flags and its ratio, subdivision multiplies faces by 4ⁿ and keeps area, the hull
//! is convex and contains every vertex, and export → load gives the same faces and flags.
#![cfg(not(target_arch = "wasm32"))]

use flexgrasp_core::mesh::export::to_obj_mtl;
use flexgrasp_core::mesh::load::{LoadOptions, MtlFile, load_obj};
use flexgrasp_core::mesh::topology::edge_report;
use flexgrasp_core::mesh::{
    DEFAULT_MESH_COLOR, FORBIDDEN_COLOR, RawMesh, TriangleMesh, decimate::decimate,
    hull::convex_hull, subdivide::subdivide,
};
use flexgrasp_core::shapes;
use glam::Vec3;
use proptest::prelude::*;

fn build(raw: RawMesh) -> TriangleMesh {
    let (mesh, warnings) = TriangleMesh::from_raw(raw).expect("valid shape");
    assert!(warnings.is_empty(), "{warnings:?}");
    mesh
}

/// A convex primitive with random dimensions: box, cylinder or sphere (all rest on z = 0), and
/// its centre.
fn convex_shape() -> impl Strategy<Value = (TriangleMesh, Vec3)> {
    prop_oneof![
        (0.01f32..0.3, 0.01f32..0.3, 0.01f32..0.3, 1u32..4).prop_map(|(x, y, z, n)| {
            let size = Vec3::new(x, y, z);
            (
                build(shapes::box_mesh(size, n)),
                Vec3::new(0.0, 0.0, z / 2.0),
            )
        }),
        (0.005f32..0.1, 0.01f32..0.3, 6u32..48).prop_map(|(r, h, s)| (
            build(shapes::cylinder(r, h, s)),
            Vec3::new(0.0, 0.0, h / 2.0)
        )),
        (0.01f32..0.2, 6u32..40, 3u32..20).prop_map(|(r, s, rings)| (
            build(shapes::uv_sphere(r, s, rings)),
            Vec3::new(0.0, 0.0, r)
        )),
    ]
}

const SPHERE_RADIUS_M: f32 = 0.05;

/// The polar angle (radians from +z) of a point on the capped sphere.
fn polar_angle(point: Vec3) -> f32 {
    let center = Vec3::new(0.0, 0.0, SPHERE_RADIUS_M);
    (point - center)
        .normalize()
        .dot(Vec3::Z)
        .clamp(-1.0, 1.0)
        .acos()
}

/// A UV sphere with a red cap of the given polar angle (radians) around +z.
fn capped_sphere(segments: u32, rings: u32, cap_angle: f32) -> TriangleMesh {
    let mut raw = shapes::uv_sphere(SPHERE_RADIUS_M, segments, rings);
    for (face, triangle) in raw.triangles.iter().enumerate() {
        let centroid = triangle
            .iter()
            .map(|&i| raw.positions[i as usize])
            .sum::<Vec3>()
            / 3.0;
        raw.colors[face] = if polar_angle(centroid) < cap_angle {
            FORBIDDEN_COLOR
        } else {
            DEFAULT_MESH_COLOR
        };
    }
    build(raw)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn closed_meshes_have_outward_normals((mesh, center) in convex_shape()) {
        prop_assert!(edge_report(&mesh).is_watertight());
        prop_assert!(mesh.signed_volume() > 0.0);
        for (normal, centroid) in mesh.normals().iter().zip(mesh.centroids()) {
            prop_assert!(normal.dot(*centroid - center) > 0.0, "inward normal {normal} at {centroid}");
        }
    }

    #[test]
    fn subdivision_multiplies_faces_and_keeps_area_and_flags(levels in 0u32..3, cap in 0.2f32..2.5) {
        let mesh = capped_sphere(12, 8, cap);
        let fine = subdivide(&mesh, levels, 2_000_000).expect("fits");
        let factor = 4usize.pow(levels);
        prop_assert_eq!(fine.face_count(), mesh.face_count() * factor);
        prop_assert_eq!(fine.forbidden_count(), mesh.forbidden_count() * factor);
        prop_assert!((fine.total_area() - mesh.total_area()).abs() < 1e-6 * mesh.total_area().max(1.0));
        prop_assert!(edge_report(&fine).is_watertight());
    }

    #[test]
    fn decimation_keeps_flags_and_ratio(ratio in 0.05f32..1.0, cap in 0.3f32..2.0, segments in 24u32..48) {
        let rings = segments / 2;
        let mesh = capped_sphere(segments, rings, cap);
        let target = (ratio * mesh.face_count() as f32).round() as usize;
        let coarse = decimate(&mesh, ratio).expect("valid ratio");
        prop_assert!(coarse.face_count() + 4 >= target, "{} faces for target {}", coarse.face_count(), target);
        prop_assert!(coarse.face_count() <= mesh.face_count());
        prop_assert!(edge_report(&coarse).is_watertight());
        // Every surviving forbidden face lies on the cap and every allowed face off it: the
        // border between them may move by at most about a ring.
        let ring_step = std::f32::consts::PI / rings as f32;
        for (face, centroid) in coarse.centroids().iter().enumerate() {
            let angle = polar_angle(*centroid);
            if coarse.forbidden()[face] {
                prop_assert!(angle < cap + ring_step, "forbidden face at {angle} rad, cap {cap}");
            } else {
                prop_assert!(angle > cap - 2.0 * ring_step, "allowed face at {angle} rad inside cap {cap}");
            }
        }
        prop_assert_eq!(coarse.forbidden_count() > 0, mesh.forbidden_count() > 0);
    }

    #[test]
    fn hull_is_convex_and_contains_every_vertex(
        points in prop::collection::vec((-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0), 8..300)
    ) {
        // A closed mesh from the points (their hull), subdivided so it has vertices off the
        // corners, with a third of them pulled inwards, so its own hull has work to do.
        let cloud: Vec<Vec3> = points.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect();
        let Ok((vertices, triangles)) = parry3d::transformation::try_convex_hull(&cloud) else {
            return Ok(());
        };
        let raw = RawMesh { positions: vertices, colors: vec![DEFAULT_MESH_COLOR; triangles.len()], triangles };
        let Ok((base, _)) = TriangleMesh::from_raw(raw) else {
            return Ok(());
        };
        prop_assume!(base.signed_volume() > 1e-3);
        let (mut positions, triangles, colors, forbidden) = subdivide(&base, 1, 100_000).expect("fits").into_parts();
        let center = positions.iter().copied().sum::<Vec3>() / positions.len() as f32;
        for (i, p) in positions.iter_mut().enumerate() {
            if i % 3 == 0 {
                *p = center + (*p - center) * 0.7;
            }
        }
        let dented = TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden);
        let hull = convex_hull(&dented).expect("hull");
        prop_assert!(edge_report(&hull).is_watertight());
        // Contains: the hull encloses at least the dented mesh's volume, and no vertex is outside
        // any hull face's plane by more than 0.1 % of the size (thin hull faces have normals only
        // that precise: quickhull runs on points joggled by 1e-5 of the size).
        prop_assert!(hull.signed_volume() >= dented.signed_volume() - 1e-6);
        let tolerance = 1e-3 * dented.bbox_size().max_element();
        for (normal, centroid) in hull.normals().iter().zip(hull.centroids()) {
            for p in dented.positions() {
                prop_assert!(normal.dot(*p - *centroid) <= tolerance, "vertex {p} outside the hull face at {centroid} by {} (hull {} faces, input {} vertices)", normal.dot(*p - *centroid), hull.face_count(), dented.vertex_count());
            }
        }
    }

    #[test]
    fn export_then_load_gives_the_same_faces_and_flags(cap in 0.0f32..3.2, segments in 6u32..30) {
        let mesh = capped_sphere(segments, segments / 2 + 2, cap);
        let exported = to_obj_mtl(&mesh, "shape.mtl");
        let mtl = [MtlFile { name: "shape.mtl", bytes: exported.mtl.as_bytes() }];
        let loaded = load_obj(exported.obj.as_bytes(), &mtl, &LoadOptions::default()).expect("reloads");
        prop_assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
        prop_assert_eq!(loaded.mesh.face_count(), mesh.face_count());
        for face in 0..mesh.face_count() {
            prop_assert_eq!(loaded.mesh.face_vertices(face), mesh.face_vertices(face));
        }
        prop_assert_eq!(loaded.mesh.forbidden(), mesh.forbidden());
    }
}
