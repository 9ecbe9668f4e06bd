//! Triangle meshes with per-face colours and forbidden flags: the object model every planner uses.
//!
//! A [`TriangleMesh`] is built once from raw positions and triangles (by a loader or a generator):
//! identical vertices are welded, degenerate and duplicate faces are dropped and reported as
//! [`MeshWarning`]s, and per-face normals (thesis eq. 4.1–4.3), centroids (4.4) and areas are
//! computed. A face is *forbidden* (fragile, never to be touched) when it is painted red.
//! Loading lives in [`load`], export in [`export`], preprocessing in [`decimate`], [`subdivide`]
//! and [`hull`].

pub mod color;
pub mod decimate;
pub mod export;
pub mod hull;
pub mod load;
pub mod subdivide;
pub mod topology;

use std::fmt;

use glam::Vec3;
use serde::{Deserialize, Serialize};

pub use color::{
    DEFAULT_MESH_COLOR, FORBIDDEN_COLOR, FORBIDDEN_RED_TOLERANCE, Rgba, is_forbidden_color,
};
pub use load::{LoadOptions, LoadedMesh, MeshError, MeshFormat};

use crate::math::Pose;

/// Why a preprocessing step (decimation, subdivision, convex hull) could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PreprocessError {
    /// The decimation ratio must be in (0, 1].
    #[error(
        "decimation ratio {ratio} is outside (0, 1]: give the fraction of faces to keep, e.g. 0.1"
    )]
    InvalidRatio {
        /// The ratio given.
        ratio: f32,
    },
    /// The result would exceed the face cap.
    #[error("the result would have {faces} faces, more than the limit of {max}")]
    TooManyFaces {
        /// Faces the result would have.
        faces: usize,
        /// The cap.
        max: usize,
    },
    /// The convex hull could not be built (e.g. all points coplanar).
    #[error("convex hull failed: {reason}")]
    Hull {
        /// What went wrong.
        reason: String,
    },
}

/// How many face indices a warning lists before it only counts.
pub const WARNING_MAX_LISTED: usize = 5;

/// Something a loader or a constructor fixed or skipped, reported instead of silently kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MeshWarning {
    /// Faces with zero area (repeated or collinear vertices) were dropped: they have no normal.
    DegenerateFaces {
        /// How many faces were dropped.
        count: usize,
        /// The first few dropped faces, as indices into the input triangle list.
        first: Vec<usize>,
    },
    /// Faces using the same three vertices as an earlier face were dropped.
    DuplicateFaces {
        /// How many faces were dropped.
        count: usize,
        /// The first few dropped faces, as indices into the input triangle list.
        first: Vec<usize>,
    },
    /// The material library could not be used; geometry was loaded without its colours.
    MaterialLibraryUnreadable {
        /// The MTL file name named by `mtllib` (or given by the user).
        name: String,
        /// Why it could not be used.
        reason: String,
    },
    /// A `usemtl` named a material that no loaded MTL defines; its faces got the default colour.
    UnknownMaterial {
        /// The faces' group name in the OBJ.
        group: String,
    },
    /// Something else worth knowing about the input.
    Other {
        /// A plain-words description.
        message: String,
    },
}

impl fmt::Display for MeshWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MeshWarning::DegenerateFaces { count, first } => write!(
                f,
                "{count} degenerate face(s) (zero area) dropped, first at input face index {}",
                list_indices(first)
            ),
            MeshWarning::DuplicateFaces { count, first } => write!(
                f,
                "{count} duplicate face(s) dropped, first at input face index {}",
                list_indices(first)
            ),
            MeshWarning::MaterialLibraryUnreadable { name, reason } => write!(
                f,
                "material library '{name}' could not be used ({reason}); geometry loaded without its colours, so no face it paints red is forbidden"
            ),
            MeshWarning::UnknownMaterial { group } => write!(
                f,
                "group '{group}' uses a material no MTL defines; its faces got the default colour (not forbidden)"
            ),
            MeshWarning::Other { message } => f.write_str(message),
        }
    }
}

fn list_indices(indices: &[usize]) -> String {
    indices
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A triangle mesh in metres with per-face colour, forbidden flag and cached face geometry.
///
/// Invariants (kept by every constructor): every index is in range, no face is degenerate or a
/// duplicate of another, and `normals`, `centroids`, `areas`, `colors`, `forbidden` have one entry
/// per triangle.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    positions: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    colors: Vec<Rgba>,
    forbidden: Vec<bool>,
    normals: Vec<Vec3>,
    centroids: Vec<Vec3>,
    areas: Vec<f32>,
}

/// Raw mesh data before cleaning: what a loader or generator produces.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawMesh {
    /// Vertex positions (m).
    pub positions: Vec<Vec3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// One colour per triangle.
    pub colors: Vec<Rgba>,
}

/// Faces whose doubled area (|a × b|) is below this (m²) are degenerate: their normal is undefined.
/// 1e-14 m² is a triangle of about 0.1 µm sides, far below any real mesh's detail.
pub const DEGENERATE_CROSS_LENGTH_M2: f32 = 1e-14;

impl TriangleMesh {
    /// Builds a mesh from raw data: welds identical vertices, drops unused vertices, drops
    /// degenerate and duplicate faces (reported in the returned warnings) and marks red faces
    /// forbidden. Fails when an index is out of range, a coordinate is not finite, the colour count
    /// does not match, or no face is left.
    pub fn from_raw(raw: RawMesh) -> Result<(TriangleMesh, Vec<MeshWarning>), MeshError> {
        let forbidden = raw.colors.iter().map(|c| is_forbidden_color(*c)).collect();
        Self::from_raw_with_flags(raw, forbidden)
    }

    /// Like [`TriangleMesh::from_raw`], with forbidden flags given per input face instead of
    /// derived from colour.
    pub fn from_raw_with_flags(
        raw: RawMesh,
        forbidden: Vec<bool>,
    ) -> Result<(TriangleMesh, Vec<MeshWarning>), MeshError> {
        let RawMesh {
            positions,
            triangles,
            colors,
        } = raw;
        if colors.len() != triangles.len() || forbidden.len() != triangles.len() {
            return Err(MeshError::Invalid {
                reason: format!(
                    "{} triangles but {} colours and {} forbidden flags",
                    triangles.len(),
                    colors.len(),
                    forbidden.len()
                ),
            });
        }
        if let Some(vertex) = positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite {
                format: None,
                line: None,
                vertex,
            });
        }
        let vertex_count = positions.len();
        for (face, triangle) in triangles.iter().enumerate() {
            if let Some(&index) = triangle.iter().find(|&&i| i as usize >= vertex_count) {
                return Err(MeshError::IndexOutOfRange {
                    format: None,
                    line: None,
                    face,
                    index: index as i64,
                    vertex_count,
                });
            }
        }

        // Weld identical positions (bitwise, with -0.0 folded into 0.0).
        let mut remap = Vec::with_capacity(vertex_count);
        let mut welded: Vec<Vec3> = Vec::with_capacity(vertex_count);
        let mut seen: crate::hash::FastHashMap<[u32; 3], u32> =
            crate::hash::map_with_capacity(vertex_count);
        for p in &positions {
            let key = [p.x, p.y, p.z].map(|c| (c + 0.0).to_bits());
            let next = welded.len() as u32;
            let id = *seen.entry(key).or_insert(next);
            if id == next {
                welded.push(*p);
            }
            remap.push(id);
        }

        let mut kept_triangles = Vec::with_capacity(triangles.len());
        let mut kept_colors = Vec::with_capacity(triangles.len());
        let mut kept_forbidden = Vec::with_capacity(triangles.len());
        let mut degenerate = Vec::new();
        let mut duplicate = Vec::new();
        let mut faces_seen = crate::hash::set_with_capacity::<[u32; 3]>(triangles.len());
        for (face, triangle) in triangles.iter().enumerate() {
            let t = triangle.map(|i| remap[i as usize]);
            let [a, b, c] = t.map(|i| welded[i as usize]);
            let cross = (c - a).cross(b - a);
            if t[0] == t[1]
                || t[1] == t[2]
                || t[0] == t[2]
                || cross.length() < DEGENERATE_CROSS_LENGTH_M2
            {
                degenerate.push(face);
                continue;
            }
            let mut key = t;
            key.sort_unstable();
            if !faces_seen.insert(key) {
                duplicate.push(face);
                continue;
            }
            kept_triangles.push(t);
            kept_colors.push(colors[face]);
            kept_forbidden.push(forbidden[face]);
        }
        let mut warnings = Vec::new();
        if !degenerate.is_empty() {
            warnings.push(MeshWarning::DegenerateFaces {
                count: degenerate.len(),
                first: degenerate
                    .iter()
                    .copied()
                    .take(WARNING_MAX_LISTED)
                    .collect(),
            });
        }
        if !duplicate.is_empty() {
            warnings.push(MeshWarning::DuplicateFaces {
                count: duplicate.len(),
                first: duplicate.iter().copied().take(WARNING_MAX_LISTED).collect(),
            });
        }
        if kept_triangles.is_empty() {
            return Err(MeshError::Empty { format: None });
        }
        let mesh = Self::from_clean_parts(welded, kept_triangles, kept_colors, kept_forbidden);
        Ok((mesh, warnings))
    }

    /// Builds a mesh from parts that already satisfy the invariants (used by preprocessing, which
    /// only produces valid faces). Unused vertices are dropped and geometry is computed.
    ///
    /// # Panics
    /// In debug builds, when an index is out of range or the per-face arrays differ in length.
    pub fn from_clean_parts(
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        colors: Vec<Rgba>,
        forbidden: Vec<bool>,
    ) -> TriangleMesh {
        debug_assert_eq!(triangles.len(), colors.len());
        debug_assert_eq!(triangles.len(), forbidden.len());
        let (positions, triangles) = compact_vertices(positions, triangles);
        let mut mesh = TriangleMesh {
            positions,
            triangles,
            colors,
            forbidden,
            normals: Vec::new(),
            centroids: Vec::new(),
            areas: Vec::new(),
        };
        mesh.recompute_geometry();
        mesh
    }

    fn recompute_geometry(&mut self) {
        let n = self.triangles.len();
        self.normals.clear();
        self.centroids.clear();
        self.areas.clear();
        self.normals.reserve(n);
        self.centroids.reserve(n);
        self.areas.reserve(n);
        for t in &self.triangles {
            let [v1, v2, v3] = t.map(|i| self.positions[i as usize]);
            // Thesis eq. 4.1–4.3 write a = v3 − v1, b = v2 − v1, n = a × b / |a × b|; that is the
            // clockwise normal, so we use b × a, which points outwards for counter-clockwise faces.
            let a = v3 - v1;
            let b = v2 - v1;
            let cross = b.cross(a);
            let length = cross.length();
            self.normals.push(cross / length);
            self.areas.push(0.5 * length);
            // Eq. 4.4.
            self.centroids.push((v1 + v2 + v3) / 3.0);
        }
    }

    /// Vertex positions (m).
    pub fn positions(&self) -> &[Vec3] {
        &self.positions
    }

    /// Triangles as indices into [`TriangleMesh::positions`].
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Number of faces (triangles).
    pub fn face_count(&self) -> usize {
        self.triangles.len()
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Per-face colours.
    pub fn colors(&self) -> &[Rgba] {
        &self.colors
    }

    /// Per-face forbidden flags: `true` where the robot must never touch.
    pub fn forbidden(&self) -> &[bool] {
        &self.forbidden
    }

    /// Number of forbidden faces.
    pub fn forbidden_count(&self) -> usize {
        self.forbidden.iter().filter(|&&f| f).count()
    }

    /// Unit outward normals, one per face (eq. 4.1–4.3, counter-clockwise faces).
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }

    /// Face centroids (m), eq. 4.4.
    pub fn centroids(&self) -> &[Vec3] {
        &self.centroids
    }

    /// Face areas (m²).
    pub fn areas(&self) -> &[f32] {
        &self.areas
    }

    /// The three corner positions of a face.
    pub fn face_vertices(&self, face: usize) -> [Vec3; 3] {
        self.triangles[face].map(|i| self.positions[i as usize])
    }

    /// Total surface area (m²).
    pub fn total_area(&self) -> f64 {
        self.areas.iter().map(|&a| f64::from(a)).sum()
    }

    /// Axis-aligned bounds `(min, max)` in metres.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }

    /// Size of the axis-aligned bounding box (m).
    pub fn bbox_size(&self) -> Vec3 {
        let (lo, hi) = self.bounds();
        hi - lo
    }

    /// Signed enclosed volume (m³); positive for a closed mesh whose normals point outwards.
    pub fn signed_volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Sets a face's forbidden flag, painting it red (or back to `unpainted`).
    pub fn set_forbidden(&mut self, face: usize, forbidden: bool, unpainted: Rgba) {
        self.forbidden[face] = forbidden;
        self.colors[face] = if forbidden {
            FORBIDDEN_COLOR
        } else {
            unpainted
        };
    }

    /// The same mesh in the world frame: every vertex becomes `world_from_object * v` (eq. 4.5)
    /// and every normal is rotated.
    pub fn transformed(&self, world_from_object: &Pose) -> TriangleMesh {
        let mut out = self.clone();
        for p in &mut out.positions {
            *p = world_from_object.transform_point(*p);
        }
        for n in &mut out.normals {
            *n = world_from_object.transform_vector(*n);
        }
        for c in &mut out.centroids {
            *c = world_from_object.transform_point(*c);
        }
        out
    }

    /// Uniformly scales the mesh about the origin (for unit conversion: 0.01 for centimetres).
    pub fn scaled(&self, factor: f32) -> TriangleMesh {
        let mut out = self.clone();
        for p in &mut out.positions {
            *p *= factor;
        }
        out.recompute_geometry();
        out
    }

    /// Consumes the mesh into its parts `(positions, triangles, colors, forbidden)`.
    pub fn into_parts(self) -> (Vec<Vec3>, Vec<[u32; 3]>, Vec<Rgba>, Vec<bool>) {
        (self.positions, self.triangles, self.colors, self.forbidden)
    }
}

/// Drops vertices no triangle uses, keeping the order of the rest.
fn compact_vertices(
    positions: Vec<Vec3>,
    mut triangles: Vec<[u32; 3]>,
) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut new_index = vec![u32::MAX; positions.len()];
    let mut used = 0u32;
    for t in &triangles {
        for &i in t {
            if new_index[i as usize] == u32::MAX {
                new_index[i as usize] = 0;
            }
        }
    }
    for slot in &mut new_index {
        if *slot != u32::MAX {
            *slot = used;
            used += 1;
        }
    }
    if used as usize == positions.len() {
        return (positions, triangles);
    }
    let mut compacted = Vec::with_capacity(used as usize);
    for (i, p) in positions.into_iter().enumerate() {
        if new_index[i] != u32::MAX {
            compacted.push(p);
        }
    }
    for t in &mut triangles {
        *t = t.map(|i| new_index[i as usize]);
    }
    (compacted, triangles)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit cube of 12 counter-clockwise triangles, one face pair painted red.
    pub fn cube_raw() -> RawMesh {
        let positions = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, normal -z
            [4, 5, 7, 6], // z = 1, +z
            [0, 1, 5, 4], // y = 0, -y
            [2, 6, 7, 3], // y = 1, +y
            [0, 4, 6, 2], // x = 0, -x
            [1, 3, 7, 5], // x = 1, +x
        ];
        let mut triangles = Vec::new();
        for q in quads {
            triangles.push([q[0], q[1], q[2]]);
            triangles.push([q[0], q[2], q[3]]);
        }
        let mut colors = vec![DEFAULT_MESH_COLOR; 12];
        colors[2] = FORBIDDEN_COLOR;
        colors[3] = FORBIDDEN_COLOR;
        RawMesh {
            positions,
            triangles,
            colors,
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cube_normals_point_outwards_and_areas_sum() {
        let (mesh, warnings) = TriangleMesh::from_raw(cube_raw()).expect("valid cube");
        assert!(warnings.is_empty());
        assert_eq!(mesh.face_count(), 12);
        assert_eq!(mesh.forbidden_count(), 2);
        for (n, c) in mesh.normals().iter().zip(mesh.centroids()) {
            assert!(
                n.dot(*c - Vec3::splat(0.5)) > 0.0,
                "normal {n} at {c} points inwards"
            );
            assert!((n.length() - 1.0).abs() < 1e-6);
        }
        assert!((mesh.total_area() - 6.0).abs() < 1e-6);
        assert!((mesh.signed_volume() - 1.0).abs() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn welding_degenerate_and_duplicate_faces_are_reported() {
        let mut raw = cube_raw();
        // Split vertex 0 into a copy (as UV seams do) and use it in face 0.
        raw.positions.push(Vec3::ZERO);
        raw.triangles[0][0] = 8;
        // A duplicate of face 1 (rotated order) and a degenerate face.
        raw.triangles.push([
            raw.triangles[1][1],
            raw.triangles[1][2],
            raw.triangles[1][0],
        ]);
        raw.colors.push(DEFAULT_MESH_COLOR);
        raw.triangles.push([0, 1, 1]);
        raw.colors.push(DEFAULT_MESH_COLOR);
        let (mesh, warnings) = TriangleMesh::from_raw(raw).expect("valid");
        assert_eq!(mesh.vertex_count(), 8);
        assert_eq!(mesh.face_count(), 12);
        assert_eq!(
            warnings,
            vec![
                MeshWarning::DegenerateFaces {
                    count: 1,
                    first: vec![13]
                },
                MeshWarning::DuplicateFaces {
                    count: 1,
                    first: vec![12]
                },
            ]
        );
        assert!(warnings[0].to_string().contains("13"));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn bad_raw_input_is_rejected() {
        let mut raw = cube_raw();
        raw.triangles[5][1] = 99;
        assert!(matches!(
            TriangleMesh::from_raw(raw),
            Err(MeshError::IndexOutOfRange {
                face: 5,
                index: 99,
                ..
            })
        ));
        let mut raw = cube_raw();
        raw.positions[3].y = f32::NAN;
        assert!(matches!(
            TriangleMesh::from_raw(raw),
            Err(MeshError::NonFinite { vertex: 3, .. })
        ));
        let raw = RawMesh {
            positions: vec![Vec3::ZERO; 3],
            triangles: vec![[0, 1, 2]],
            colors: vec![DEFAULT_MESH_COLOR],
        };
        assert!(matches!(
            TriangleMesh::from_raw(raw),
            Err(MeshError::Empty { .. })
        ));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn transform_moves_vertices_normals_and_centroids() {
        let (mesh, _) = TriangleMesh::from_raw(cube_raw()).expect("valid cube");
        let world_from_object = Pose::new(
            Vec3::new(1.0, 2.0, 3.0),
            glam::Quat::from_rotation_z(std::f32::consts::FRAC_PI_2),
        );
        let world = mesh.transformed(&world_from_object);
        for face in 0..mesh.face_count() {
            let expected = world_from_object * mesh.centroids()[face];
            assert!((world.centroids()[face] - expected).length() < 1e-5);
            let n = world_from_object.transform_vector(mesh.normals()[face]);
            assert!((world.normals()[face] - n).length() < 1e-5);
        }
        assert!((world.signed_volume() - 1.0).abs() < 1e-5);
    }
}
