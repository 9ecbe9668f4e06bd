//! Export of a mesh to Wavefront OBJ + MTL text, so a painted mesh round-trips.
//!
//! Forbidden faces get the material `forbidden` with `Kd 1 0 0`; every other distinct face colour
//! gets a material of its own. Faces keep their order (a `usemtl` is written whenever the material
//! changes) and positions are written with round-trip precision, so load → export → load gives the
//! same faces and flags. Writing files is the caller's job.

use std::collections::HashMap;
use std::fmt::Write as _;

use super::{FORBIDDEN_COLOR, Rgba, TriangleMesh};

/// The material name used for forbidden faces.
pub const FORBIDDEN_MATERIAL: &str = "forbidden";

/// An exported mesh: the OBJ text and its MTL text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjExport {
    /// The OBJ text; its `mtllib` line names the MTL file given to [`to_obj_mtl`].
    pub obj: String,
    /// The MTL text.
    pub mtl: String,
}

/// Writes `mesh` as OBJ + MTL. `mtl_file_name` is what the OBJ's `mtllib` line refers to (save the
/// MTL under that name next to the OBJ).
pub fn to_obj_mtl(mesh: &TriangleMesh, mtl_file_name: &str) -> ObjExport {
    // Assign materials in order of first use.
    let mut material_of_color: HashMap<[u32; 4], usize> = HashMap::new();
    let mut materials: Vec<(String, Rgba)> = Vec::new();
    let face_material: Vec<usize> = mesh
        .colors()
        .iter()
        .zip(mesh.forbidden())
        .map(|(&color, &forbidden)| {
            let color = if forbidden { FORBIDDEN_COLOR } else { color };
            let key = color.0.map(f32::to_bits);
            *material_of_color.entry(key).or_insert_with(|| {
                let name = if forbidden {
                    FORBIDDEN_MATERIAL.to_owned()
                } else {
                    format!("color_{}", materials.len())
                };
                materials.push((name, color));
                materials.len() - 1
            })
        })
        .collect();

    let mut mtl =
        String::from("# flexgrasp material library; 'forbidden' (Kd 1 0 0) marks fragile faces\n");
    for (name, color) in &materials {
        let [r, g, b, a] = color.0;
        let _ = write!(
            mtl,
            "newmtl {name}\nKa 0 0 0\nKd {r:?} {g:?} {b:?}\nKs 0 0 0\nd {a:?}\nillum 1\n\n"
        );
    }

    let mut obj = String::with_capacity(mesh.vertex_count() * 40 + mesh.face_count() * 24);
    let _ = writeln!(
        obj,
        "# flexgrasp export: {} faces, {} forbidden, metres",
        mesh.face_count(),
        mesh.forbidden_count()
    );
    let _ = writeln!(obj, "mtllib {mtl_file_name}");
    for p in mesh.positions() {
        let _ = writeln!(obj, "v {:?} {:?} {:?}", p.x, p.y, p.z);
    }
    let mut current = usize::MAX;
    for (triangle, &material) in mesh.triangles().iter().zip(&face_material) {
        if material != current {
            let _ = writeln!(obj, "usemtl {}", materials[material].0);
            current = material;
        }
        let [a, b, c] = triangle.map(|i| i + 1);
        let _ = writeln!(obj, "f {a} {b} {c}");
    }
    ObjExport { obj, mtl }
}
