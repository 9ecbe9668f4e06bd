//! Subdivision: each triangle into four (edge midpoints), `levels` times (thesis 4.3.3).
//!
//! Gives flat primitives more places for a finger. Midpoints are shared between neighbouring
//! faces, so a watertight mesh stays watertight; every child keeps its parent's normal, colour and
//! forbidden flag, and the total area is unchanged.

use glam::Vec3;

use super::{PreprocessError, TriangleMesh};

/// Subdivides `levels` times (0 returns a copy). Refuses results over `max_faces` faces.
pub fn subdivide(
    mesh: &TriangleMesh,
    levels: u32,
    max_faces: usize,
) -> Result<TriangleMesh, PreprocessError> {
    let factor = 4usize.checked_pow(levels).unwrap_or(usize::MAX);
    let faces = mesh.face_count().saturating_mul(factor);
    if faces > max_faces {
        return Err(PreprocessError::TooManyFaces {
            faces,
            max: max_faces,
        });
    }
    let mut positions = mesh.positions().to_vec();
    let mut triangles = mesh.triangles().to_vec();
    let mut colors = mesh.colors().to_vec();
    let mut forbidden = mesh.forbidden().to_vec();
    for _ in 0..levels {
        let mut midpoints: crate::hash::FastHashMap<(u32, u32), u32> =
            crate::hash::map_with_capacity(triangles.len() * 3 / 2);
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
                (positions.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut next_colors = Vec::with_capacity(triangles.len() * 4);
        let mut next_forbidden = Vec::with_capacity(triangles.len() * 4);
        for (face, &[a, b, c]) in triangles.iter().enumerate() {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            next_colors.extend(std::iter::repeat_n(colors[face], 4));
            next_forbidden.extend(std::iter::repeat_n(forbidden[face], 4));
        }
        triangles = next;
        colors = next_colors;
        forbidden = next_forbidden;
    }
    Ok(TriangleMesh::from_clean_parts(
        positions, triangles, colors, forbidden,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests::cube_raw;
    use crate::mesh::topology::edge_report;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cube_subdivision_multiplies_faces_and_keeps_everything_else() {
        let (cube, _) = TriangleMesh::from_raw(cube_raw()).expect("cube");
        for levels in 0..4 {
            let fine = subdivide(&cube, levels, 1_000_000).expect("fits");
            assert_eq!(fine.face_count(), 12 * 4usize.pow(levels));
            assert_eq!(fine.forbidden_count(), 2 * 4usize.pow(levels));
            assert!((fine.total_area() - cube.total_area()).abs() < 1e-5);
            assert!(edge_report(&fine).is_watertight());
            // Children keep the parent's normal: face f's parent is f / 4^levels.
            let per_parent = 4usize.pow(levels);
            for (face, normal) in fine.normals().iter().enumerate() {
                assert!(normal.dot(cube.normals()[face / per_parent]) > 0.9999);
                assert_eq!(fine.forbidden()[face], cube.forbidden()[face / per_parent]);
            }
        }
        assert!(matches!(
            subdivide(&cube, 10, 2_000_000),
            Err(PreprocessError::TooManyFaces { .. })
        ));
        assert!(subdivide(&cube, u32::MAX, 2_000_000).is_err());
    }
}
