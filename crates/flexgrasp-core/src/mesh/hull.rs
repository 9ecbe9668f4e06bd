//! Convex hull of a mesh (thesis 4.3.3), whose faces inherit the forbidden flag and colour of the
//! nearest original face.
//!
//! Useful for objects too complex for decimation: the hull has few, evenly spread faces. Points
//! that cannot be on the hull are dropped first (Akl–Toussaint: everything strictly inside the
//! polytope of the extreme points in 26 directions), then parry3d's quickhull runs on the rest.
//! Each hull face takes the flag of the original face closest to its centroid.

use glam::Vec3;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::TriMesh;

use super::{PreprocessError, TriangleMesh};

/// Builds the convex hull of `mesh`, outward-facing, with inherited flags and colours.
pub fn convex_hull(mesh: &TriangleMesh) -> Result<TriangleMesh, PreprocessError> {
    let candidates = hull_candidates(mesh.positions());
    let (vertices, mut triangles) = parry3d::transformation::try_convex_hull(&candidates)
        .map_err(|e| PreprocessError::Hull {
            reason: format!("{e:?} (the points may be coplanar or too few)"),
        })?;
    if triangles.is_empty() {
        return Err(PreprocessError::Hull {
            reason: "the points are coplanar: a hull needs volume".to_owned(),
        });
    }
    let center = vertices.iter().copied().sum::<Vec3>() / vertices.len() as f32;
    // parry's winding is outward already; make sure, per face, against the centroid of the hull.
    for t in &mut triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        if (b - a).cross(c - a).dot((a + b + c) / 3.0 - center) < 0.0 {
            t.swap(1, 2);
        }
    }
    let hull_volume: f32 = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize] - center);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let extent = vertices.iter().fold(0.0f32, |m, p| m.max((*p - center).length()));
    if hull_volume <= 1e-9 * extent.powi(3) {
        return Err(PreprocessError::Hull {
            reason: "the points are coplanar: a hull needs volume".to_owned(),
        });
    }
    let original = TriMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec()).map_err(|e| {
        PreprocessError::Hull {
            reason: format!("could not index the original faces: {e:?}"),
        }
    })?;
    let mut colors = Vec::with_capacity(triangles.len());
    let mut forbidden = Vec::with_capacity(triangles.len());
    for t in &triangles {
        let centroid = t.iter().map(|&i| vertices[i as usize]).sum::<Vec3>() / 3.0;
        let (_, (face, _)) = original.project_local_point_and_get_location(centroid, false);
        let nearest = (face as usize).min(mesh.face_count() - 1);
        colors.push(mesh.colors()[nearest]);
        forbidden.push(mesh.forbidden()[nearest]);
    }
    Ok(TriangleMesh::from_clean_parts(vertices, triangles, colors, forbidden))
}

/// The points that can lie on the hull: all but those strictly inside the polytope spanned by the
/// extreme points in 26 directions.
fn hull_candidates(points: &[Vec3]) -> Vec<Vec3> {
    if points.len() < 64 {
        return points.to_vec();
    }
    let mut directions = Vec::with_capacity(26);
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    directions.push(Vec3::new(x as f32, y as f32, z as f32).normalize());
                }
            }
        }
    }
    let extremes: Vec<Vec3> = directions
        .iter()
        .map(|d| {
            points
                .iter()
                .copied()
                .max_by(|a, b| a.dot(*d).total_cmp(&b.dot(*d)))
                .unwrap_or(Vec3::ZERO)
        })
        .collect();
    let Ok((inner_vertices, inner_triangles)) = parry3d::transformation::try_convex_hull(&extremes) else {
        return points.to_vec();
    };
    if inner_triangles.len() < 4 {
        return points.to_vec();
    }
    let center = inner_vertices.iter().copied().sum::<Vec3>() / inner_vertices.len() as f32;
    // Inward-facing planes (normal, offset) of the inner polytope, shrunk a little for safety.
    let planes: Vec<(Vec3, f32)> = inner_triangles
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| inner_vertices[i as usize]);
            let mut n = (b - a).cross(c - a).try_normalize()?;
            if n.dot(a - center) < 0.0 {
                n = -n;
            }
            Some((n, n.dot(a)))
        })
        .collect();
    let size = extremes
        .iter()
        .fold(0.0f32, |m, p| m.max((*p - center).length()));
    let margin = 1e-4 * size.max(1e-9);
    points
        .iter()
        .copied()
        .filter(|p| planes.iter().any(|(n, d)| n.dot(*p) >= d - margin))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::subdivide::subdivide;
    use crate::mesh::tests::cube_raw;
    use crate::mesh::topology::edge_report;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn hull_of_a_dented_cube_is_convex_closed_and_keeps_flags() {
        let (cube, _) = TriangleMesh::from_raw(cube_raw()).expect("cube");
        let fine = subdivide(&cube, 3, 100_000).expect("subdivides");
        // Push the interior vertices of the top face inwards: a dent the hull must bridge.
        let (mut positions, triangles, colors, forbidden) = fine.clone().into_parts();
        for p in &mut positions {
            if p.z > 0.999 && p.x > 0.01 && p.x < 0.99 && p.y > 0.01 && p.y < 0.99 {
                p.z = 0.8;
            }
        }
        let dented = TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden);
        let hull = convex_hull(&dented).expect("hull");
        assert!(edge_report(&hull).is_watertight());
        assert!((hull.signed_volume() - 1.0).abs() < 1e-4, "volume {}", hull.signed_volume());
        // Convex: every vertex of the original lies behind every hull face's plane.
        for (normal, centroid) in hull.normals().iter().zip(hull.centroids()) {
            for p in dented.positions() {
                assert!(normal.dot(*p - *centroid) <= 1e-5);
            }
        }
        // The red faces of the cube are on top (z = 1, where the dent is); the hull faces bridging
        // the dent are red, and only those.
        for (face, centroid) in hull.centroids().iter().enumerate() {
            let on_red_side = centroid.z > 1.0 - 1e-5;
            assert_eq!(hull.forbidden()[face], on_red_side, "face {face} at {centroid}");
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn flat_mesh_has_no_hull() {
        let raw = crate::mesh::RawMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)],
            triangles: vec![[0, 1, 2], [1, 3, 2]],
            colors: vec![crate::mesh::DEFAULT_MESH_COLOR; 2],
        };
        let (flat, _) = TriangleMesh::from_raw(raw).expect("flat");
        assert!(matches!(convex_hull(&flat), Err(PreprocessError::Hull { .. })));
    }
}
