//! Convex hull of a mesh (thesis 4.3.3), whose faces inherit the forbidden flag and colour of the
//! nearest original face.
//!
//! Useful for objects too complex for decimation: the hull has few, evenly spread faces. Points
//! that cannot be on the hull are dropped first (Akl–Toussaint: everything strictly inside the
//! polytope of the extreme points in 26 directions), then parry3d's quickhull runs on the rest.
//! Quickhull runs on copies joggled by 1e-5 of the extent (qhull's `QJ`), so hull vertices lie
//! within that of the original ones. Each hull face takes the flag and colour of the original face
//! nearest to its centroid among the faces around its corners (which are original vertices).

use glam::Vec3;
use parry3d::query::PointQuery;

use super::{PreprocessError, TriangleMesh};

/// Builds the convex hull of `mesh`, outward-facing, with inherited flags and colours.
///
/// Fails when the mesh has no volume (all points coplanar) or quickhull fails.
pub fn convex_hull(mesh: &TriangleMesh) -> Result<TriangleMesh, PreprocessError> {
    let candidate_indices = hull_candidates(mesh.positions());
    let candidates: Vec<Vec3> = candidate_indices
        .iter()
        .map(|&i| mesh.positions()[i as usize])
        .collect();
    // Quickhull goes wrong on exactly coplanar points (subdivided or procedural meshes are full of
    // them), so it runs on slightly joggled copies (as qhull's `QJ`). The joggled hull is checked
    // to be closed and locally convex at every edge (which makes a closed surface convex); a
    // failed attempt is retried with another joggle, and the best of the attempts is kept.
    let mut best: Option<HullAttempt> = None;
    for attempt in 0..HULL_ATTEMPTS {
        let joggled = joggle(&candidates, attempt);
        let (joggled_vertices, triangles) = parry3d::transformation::try_convex_hull(&joggled)
            .map_err(|e| PreprocessError::Hull {
                reason: format!("{e:?} (the points may be coplanar or too few)"),
            })?;
        let violation = max_fold(&joggled_vertices, &triangles);
        let better = best.as_ref().is_none_or(|(_, v, ..)| violation < *v);
        if better {
            best = Some((attempt, violation, joggled_vertices, triangles));
        }
        if violation <= CONVEXITY_TOLERANCE_RELATIVE * extent_of(&candidates) {
            break;
        }
    }
    let Some((attempt, _, joggled_vertices, mut triangles)) = best else {
        return Err(PreprocessError::Hull {
            reason: "no points".to_owned(),
        });
    };
    // The hull keeps the joggled positions (within 1e-5 of the extent of the originals): mapping
    // them back would fold thin faces over in exactly coplanar regions.
    let vertices = joggled_vertices;
    if triangles.is_empty() {
        return Err(PreprocessError::Hull {
            reason: "the points are coplanar: a hull needs volume".to_owned(),
        });
    }
    remove_slivers(&vertices, &mut triangles);
    let center = vertices.iter().copied().sum::<Vec3>() / vertices.len() as f32;
    let hull_volume: f32 = triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize] - center);
            a.dot(b.cross(c)) / 6.0
        })
        .sum();
    let extent = vertices
        .iter()
        .fold(0.0f32, |m, p| m.max((*p - center).length()));
    if hull_volume < 0.0 {
        for t in &mut triangles {
            t.swap(1, 2);
        }
    }
    if hull_volume.abs() <= 1e-9 * extent.powi(3) {
        return Err(PreprocessError::Hull {
            reason: "the points are coplanar: a hull needs volume".to_owned(),
        });
    }
    // Each hull vertex is a joggled original vertex: find which.
    let original_of: crate::hash::FastHashMap<[u32; 3], u32> = joggle(&candidates, attempt)
        .iter()
        .zip(&candidate_indices)
        .map(|(j, &i)| (j.to_array().map(f32::to_bits), i))
        .collect();
    let corner_original: Vec<Option<u32>> = vertices
        .iter()
        .map(|v| original_of.get(&v.to_array().map(f32::to_bits)).copied())
        .collect();
    // Faces around each original vertex (compressed rows).
    let mut row_start = vec![0u32; mesh.vertex_count() + 1];
    for t in mesh.triangles() {
        for &v in t {
            row_start[v as usize + 1] += 1;
        }
    }
    for v in 0..mesh.vertex_count() {
        row_start[v + 1] += row_start[v];
    }
    let mut fill = row_start.clone();
    let mut faces_of_vertex = vec![0u32; mesh.face_count() * 3];
    for (face, t) in mesh.triangles().iter().enumerate() {
        for &v in t {
            faces_of_vertex[fill[v as usize] as usize] = face as u32;
            fill[v as usize] += 1;
        }
    }
    // Each hull face inherits from the nearest of the original faces at its corners; ties (a hull
    // face along an edge of the object is as near to both faces of that edge) go to the face
    // facing the same way.
    let tie_m = 1e-3 * extent_of(mesh.positions());
    let mut colors = Vec::with_capacity(triangles.len());
    let mut forbidden = Vec::with_capacity(triangles.len());
    for t in &triangles {
        let [a, b, c] = t.map(|i| vertices[i as usize]);
        let centroid = (a + b + c) / 3.0;
        let hull_normal = (b - a).cross(c - a).normalize_or_zero();
        let score = |f: usize| {
            let [p, q, r] = mesh.face_vertices(f);
            let distance =
                parry3d::shape::Triangle::new(p, q, r).distance_to_local_point(centroid, true);
            let alignment = mesh.normals()[f].dot(hull_normal);
            distance + tie_m * (1.0 - alignment)
        };
        let nearest = t
            .iter()
            .filter_map(|&corner| corner_original[corner as usize])
            .flat_map(|v| {
                let (start, end) = (
                    row_start[v as usize] as usize,
                    row_start[v as usize + 1] as usize,
                );
                faces_of_vertex[start..end].iter().map(|&f| f as usize)
            })
            .map(|f| (score(f), f))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map_or(0, |(_, f)| f);
        colors.push(mesh.colors()[nearest]);
        forbidden.push(mesh.forbidden()[nearest]);
    }
    let raw = super::RawMesh {
        positions: vertices,
        triangles,
        colors,
    };
    // Slivers the flips could not remove are dropped here rather than kept with a zero normal.
    let (hull, _dropped) =
        TriangleMesh::from_raw_with_flags(raw, forbidden).map_err(|e| PreprocessError::Hull {
            reason: e.to_string(),
        })?;
    Ok(hull)
}

/// Whether a hull triangle has (almost) no area: quickhull leaves such slivers where points are
/// collinear on a hull face.
fn is_sliver(vertices: &[Vec3], t: [u32; 3]) -> bool {
    let [a, b, c] = t.map(|i| vertices[i as usize]);
    let longest = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    (b - a).cross(c - a).length_squared() <= 1e-10 * longest * longest
}

/// Removes zero-area triangles by flipping their longest edge: a sliver (a, b, c) with c on the
/// edge ab and its neighbour (b, a, d) become (c, a, d) and (b, c, d), which keeps the surface
/// closed and consistently wound.
fn remove_slivers(vertices: &[Vec3], triangles: &mut [[u32; 3]]) {
    for _ in 0..triangles.len().min(10_000) {
        let Some(sliver) = triangles.iter().position(|&t| is_sliver(vertices, t)) else {
            return;
        };
        let t = triangles[sliver];
        // Rotate so that (a, b) is the longest edge and c the vertex on it.
        let length = |i: usize| {
            (vertices[t[(i + 1) % 3] as usize] - vertices[t[i] as usize]).length_squared()
        };
        let start = (0..3)
            .max_by(|&i, &j| length(i).total_cmp(&length(j)))
            .unwrap_or(0);
        let (a, b, c) = (t[start], t[(start + 1) % 3], t[(start + 2) % 3]);
        let neighbour = triangles.iter().enumerate().find_map(|(i, n)| {
            (0..3)
                .find(|&k| n[k] == b && n[(k + 1) % 3] == a)
                .map(|k| (i, n[(k + 2) % 3]))
        });
        let Some((other, d)) = neighbour else {
            return;
        };
        if d == c {
            return;
        }
        triangles[sliver] = [c, a, d];
        triangles[other] = [b, c, d];
    }
}

/// Relative size of the joggle: 1e-5 of the point cloud's extent (1 µm on a 10 cm object).
const JOGGLE_RELATIVE: f32 = 1e-5;

/// One quickhull run: (attempt number, worst fold, vertices, triangles).
type HullAttempt = (u32, f32, Vec<Vec3>, Vec<[u32; 3]>);

/// Quickhull attempts with different joggles before the best result is taken.
const HULL_ATTEMPTS: u32 = 4;

/// A joggled hull counts as convex when no edge folds outwards by more than this, relative to the
/// extent (far below the joggle itself).
const CONVEXITY_TOLERANCE_RELATIVE: f32 = 1e-6;

fn extent_of(points: &[Vec3]) -> f32 {
    let (lo, hi) = points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    );
    (hi - lo).max_element().max(f32::MIN_POSITIVE)
}

/// How far the surface folds outwards at its worst edge: for every edge, how far the far corner
/// of one neighbouring face lies above the plane of the other (0 or less when locally convex;
/// infinite when an edge is not shared by exactly two faces).
fn max_fold(vertices: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
    // (edge key, face, corner opposite the edge), sorted so both faces of an edge are adjacent.
    let mut edges: Vec<(u64, u32, u32)> = Vec::with_capacity(triangles.len() * 3);
    for (face, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b, opposite) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
            edges.push((key, face as u32, opposite));
        }
    }
    edges.sort_unstable_by_key(|e| e.0);
    let plane = |face: u32| {
        let [a, b, c] = triangles[face as usize].map(|i| vertices[i as usize]);
        ((b - a).cross(c - a).normalize_or_zero(), a)
    };
    let mut worst = 0.0f32;
    let mut i = 0;
    while i < edges.len() {
        if i + 1 >= edges.len()
            || edges[i + 1].0 != edges[i].0
            || edges.get(i + 2).is_some_and(|e| e.0 == edges[i].0)
        {
            return f32::INFINITY;
        }
        let (_, f1, d1) = edges[i];
        let (_, f2, d2) = edges[i + 1];
        let (n1, p1) = plane(f1);
        let (n2, p2) = plane(f2);
        worst = worst
            .max(n1.dot(vertices[d2 as usize] - p1))
            .max(n2.dot(vertices[d1 as usize] - p2));
        i += 2;
    }
    worst
}

/// Deterministic pseudo-random offsets of at most [`JOGGLE_RELATIVE`] × extent per coordinate;
/// `attempt` picks another sequence.
fn joggle(points: &[Vec3], attempt: u32) -> Vec<Vec3> {
    let amplitude = JOGGLE_RELATIVE * extent_of(points);
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let h = (i as u32)
                .wrapping_add(1)
                .wrapping_add(attempt.wrapping_mul(0x85eb_ca6b))
                .wrapping_mul(0x9e37_79b9);
            let unit = |k: u32| (h.rotate_left(k) % 2001) as f32 / 1000.0 - 1.0;
            *p + Vec3::new(unit(0), unit(11), unit(22)) * amplitude
        })
        .collect()
}

/// The points that can lie on the hull: all but those strictly inside the polytope spanned by the
/// extreme points in 26 directions.
fn hull_candidates(points: &[Vec3]) -> Vec<u32> {
    let all = || (0..points.len() as u32).collect();
    if points.len() < 64 {
        return all();
    }
    let mut directions = [Vec3::ZERO; 26];
    let mut k = 0;
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    directions[k] = Vec3::new(x as f32, y as f32, z as f32).normalize();
                    k += 1;
                }
            }
        }
    }
    // One pass: the extreme point in each direction.
    let mut best = [(f32::NEG_INFINITY, Vec3::ZERO); 26];
    for &p in points {
        for (d, b) in directions.iter().zip(best.iter_mut()) {
            let along = d.dot(p);
            if along > b.0 {
                *b = (along, p);
            }
        }
    }
    let extremes: Vec<Vec3> = best.iter().map(|b| b.1).collect();
    let Ok((inner_vertices, inner_triangles)) = parry3d::transformation::try_convex_hull(&extremes)
    else {
        return all();
    };
    if inner_triangles.len() < 4 {
        return all();
    }
    let center = inner_vertices.iter().copied().sum::<Vec3>() / inner_vertices.len() as f32;
    // Outward planes (normal, offset) of the inner polytope.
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
    // Points within this margin of the inner polytope's surface are kept, to be safe.
    let margin = 1e-4 * size.max(1e-9);
    (0..points.len() as u32)
        .filter(|&i| {
            let p = points[i as usize];
            planes.iter().any(|(n, d)| n.dot(p) >= d - margin)
        })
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
        assert!(
            (hull.signed_volume() - 1.0).abs() < 1e-4,
            "volume {}",
            hull.signed_volume()
        );
        // Convex: every vertex of the original lies behind every hull face's plane.
        for (normal, centroid) in hull.normals().iter().zip(hull.centroids()) {
            for p in dented.positions() {
                assert!(
                    normal.dot(*p - *centroid) <= 5e-5,
                    "joggle is 1e-5 of the size"
                );
            }
        }
        // The red faces of the cube are on top (z = 1, where the dent is): hull faces facing up
        // are red, side and bottom faces away from the top edge are not. (Faces right on an edge
        // are as near to both sides; either flag is right there.)
        let inside = |v: f32| v > 0.01 && v < 0.99;
        for (face, (normal, centroid)) in hull.normals().iter().zip(hull.centroids()).enumerate() {
            if normal.z > 0.9 && inside(centroid.x) && inside(centroid.y) {
                assert!(hull.forbidden()[face], "top face {face} at {centroid}");
            } else if centroid.z < 0.95 {
                assert!(!hull.forbidden()[face], "face {face} at {centroid}");
            }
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
        assert!(matches!(
            convex_hull(&flat),
            Err(PreprocessError::Hull { .. })
        ));
    }
}
