//! Edge topology of a mesh: boundary, non-manifold and inconsistently oriented edges, watertightness.
//!
//! A mesh is watertight when every undirected edge is used by exactly two faces that traverse it in
//! opposite directions — the condition for a well-defined inside, outward normals and a volume.

use serde::{Deserialize, Serialize};

use super::TriangleMesh;

/// Counts of the edge kinds that make a mesh not watertight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EdgeReport {
    /// Undirected edges in the mesh.
    pub edges: usize,
    /// Edges used by one face only (holes, open borders).
    pub boundary_edges: usize,
    /// Edges used by three or more faces.
    pub nonmanifold_edges: usize,
    /// Edges used by two faces traversing it the same way (flipped neighbours).
    pub inconsistent_edges: usize,
}

impl EdgeReport {
    /// Every edge is shared by exactly two consistently oriented faces.
    pub fn is_watertight(&self) -> bool {
        self.edges > 0
            && self.boundary_edges == 0
            && self.nonmanifold_edges == 0
            && self.inconsistent_edges == 0
    }
}

/// Classifies every edge of `mesh`.
pub fn edge_report(mesh: &TriangleMesh) -> EdgeReport {
    // Each directed edge as (min << 32 | max) << 1 | direction, sorted so equal edges are adjacent.
    let mut keys: Vec<u64> = Vec::with_capacity(mesh.face_count() * 3);
    for t in mesh.triangles() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (lo, hi, forward) = if a < b { (a, b, 0) } else { (b, a, 1) };
            keys.push(((u64::from(lo) << 32 | u64::from(hi)) << 1) | forward);
        }
    }
    keys.sort_unstable();
    let mut report = EdgeReport::default();
    let mut i = 0;
    while i < keys.len() {
        let edge = keys[i] >> 1;
        let mut j = i;
        let mut forward = 0usize;
        while j < keys.len() && keys[j] >> 1 == edge {
            forward += (keys[j] & 1 == 0) as usize;
            j += 1;
        }
        let uses = j - i;
        report.edges += 1;
        match uses {
            1 => report.boundary_edges += 1,
            2 if forward != 1 => report.inconsistent_edges += 1,
            2 => {}
            _ => report.nonmanifold_edges += 1,
        }
        i = j;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests::cube_raw;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cube_is_watertight_and_open_or_flipped_cube_is_not() {
        let (cube, _) = TriangleMesh::from_raw(cube_raw()).expect("cube");
        let report = edge_report(&cube);
        assert_eq!(report.edges, 18);
        assert!(report.is_watertight(), "{report:?}");

        let mut open = cube_raw();
        open.triangles.pop();
        open.colors.pop();
        let (open, _) = TriangleMesh::from_raw(open).expect("open cube");
        let report = edge_report(&open);
        assert_eq!(report.boundary_edges, 3);
        assert!(!report.is_watertight());

        let mut flipped = cube_raw();
        flipped.triangles[0].swap(1, 2);
        let (flipped, _) = TriangleMesh::from_raw(flipped).expect("flipped cube");
        let report = edge_report(&flipped);
        assert_eq!(report.inconsistent_edges, 3);
        assert!(!report.is_watertight());
    }
}
