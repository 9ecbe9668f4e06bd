//! Painting forbidden faces by hand: which faces lie under a round brush on the visible surface,
//! region fill across smooth neighbours, and the paint itself with a per-stroke undo history.
//!
//! [`FacePicker`] answers geometric questions about a mesh seen through a [`ScreenView`] (a
//! camera's projection and the viewport in pixels): the face under a pixel, the faces under a
//! brush circle, the smooth region around a face. It ray casts against the crate's four-wide
//! bounding volume hierarchy (the grasp search's) and walks face neighbourhoods, so a brush pick
//! on a 100k-face mesh takes about a tenth of a millisecond natively (`flexgrasp bench paint`).
//! [`PaintedMesh`] owns a mesh and changes its forbidden flags stroke by stroke, remembering what
//! each stroke changed for undo and redo, and what changed since the display last looked. Neither
//! draws nor handles input: the page does. The mesh is taken to be drawn untransformed (mesh frame = world frame).

use std::ops::Range;

use glam::{Mat4, Vec2, Vec3, Vec4Swizzles};
use serde::{Deserialize, Serialize};

use crate::bvh::{Culling, FlatBvh};
use crate::mesh::{DEFAULT_MESH_COLOR, PreprocessError, Rgba, TriangleMesh, is_forbidden_color};

/// How a camera sees the mesh: the projection, the eye and the viewport size in pixels (CSS
/// pixels in the page; only their ratio to the projection matters).
///
/// Pixels count from the top-left corner of the viewport, x to the right and y down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenView {
    clip_from_world: Mat4,
    world_from_clip: Mat4,
    eye: Vec3,
    viewport_px: Vec2,
}

impl ScreenView {
    /// A view with projection `clip_from_world` (depth `0..=1`, as wgpu's), the eye position
    /// `eye` (m, world) and a viewport of `viewport_px` pixels. `None` when the projection cannot
    /// be inverted or the viewport is empty.
    pub fn new(clip_from_world: Mat4, eye: Vec3, viewport_px: Vec2) -> Option<ScreenView> {
        let determinant = clip_from_world.determinant();
        let valid_viewport = viewport_px.is_finite() && viewport_px.cmpgt(Vec2::ZERO).all();
        if !determinant.is_finite() || determinant == 0.0 || !valid_viewport || !eye.is_finite() {
            return None;
        }
        Some(ScreenView {
            clip_from_world,
            world_from_clip: clip_from_world.inverse(),
            eye,
            viewport_px,
        })
    }

    /// The eye position (m, world).
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// The viewport size (px).
    pub fn viewport_px(&self) -> Vec2 {
        self.viewport_px
    }

    /// The pixel a world point projects to, if it lies in front of the eye (it may be outside
    /// the viewport).
    pub fn project(&self, point_in_world: Vec3) -> Option<Vec2> {
        let clip = self.clip_from_world * point_in_world.extend(1.0);
        if clip.w <= f32::EPSILON {
            return None;
        }
        let ndc = clip.xy() / clip.w;
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * self.viewport_px.x,
            (1.0 - ndc.y) * 0.5 * self.viewport_px.y,
        ))
    }

    /// The ray through a pixel: its origin on the near plane and its unit direction (world).
    pub fn ray(&self, pixel: Vec2) -> (Vec3, Vec3) {
        let ndc = Vec2::new(
            2.0 * pixel.x / self.viewport_px.x - 1.0,
            1.0 - 2.0 * pixel.y / self.viewport_px.y,
        );
        let near = self.world_from_clip.project_point3(ndc.extend(0.0));
        let far = self.world_from_clip.project_point3(ndc.extend(1.0));
        (near, (far - near).normalize_or_zero())
    }
}

/// Where a ray first meets the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// The face hit.
    pub face: usize,
    /// Distance from the ray's origin (m).
    pub distance_m: f32,
}

/// Rays cast across the brush circle to find its seed faces: the centre, then rings at these
/// fractions of the radius with these numbers of rays.
const BRUSH_RINGS: [(f32, usize); 2] = [(0.5, 8), (1.0, 16)];

/// An occluder must be this much nearer than the face it hides (fraction of the distance), so
/// that a face's own neighbours, met at grazing angles, do not hide it.
const OCCLUSION_MARGIN: f32 = 1e-3;

/// Geometric queries on one mesh for painting: ray picks, brush footprints and region fill.
///
/// Built once per mesh geometry (the BVH and the face adjacency); the queries reuse internal
/// scratch buffers, so a steady stroke allocates nothing.
#[derive(Debug, Clone)]
pub struct FacePicker {
    bvh: FlatBvh,
    normals: Vec<Vec3>,
    centroids: Vec<Vec3>,
    /// Faces sharing an edge with face `f`: `neighbours[offsets[f]..offsets[f + 1]]`.
    neighbour_offsets: Vec<u32>,
    neighbours: Vec<u32>,
    /// `visited[f] == stamp` marks faces seen by the current query.
    visited: Vec<u32>,
    stamp: u32,
    stack: Vec<u32>,
    found: Vec<u32>,
    depth_grid: DepthGrid,
}

impl FacePicker {
    /// Builds the BVH and the edge adjacency of `mesh` (tens of milliseconds for 100k faces).
    pub fn new(mesh: &TriangleMesh) -> FacePicker {
        let bvh = FlatBvh::new(mesh);
        let (neighbour_offsets, neighbours) = edge_neighbours(mesh.triangles());
        FacePicker {
            bvh,
            normals: mesh.normals().to_vec(),
            centroids: mesh.centroids().to_vec(),
            neighbour_offsets,
            neighbours,
            visited: vec![0; mesh.face_count()],
            stamp: 0,
            stack: Vec::new(),
            found: Vec::new(),
            depth_grid: DepthGrid::default(),
        }
    }

    /// Number of faces of the mesh this picker was built for.
    pub fn face_count(&self) -> usize {
        self.normals.len()
    }

    /// The faces sharing an edge with `face` (more than three at non-manifold edges).
    pub fn neighbours(&self, face: usize) -> &[u32] {
        let start = self.neighbour_offsets[face] as usize;
        let end = self.neighbour_offsets[face + 1] as usize;
        &self.neighbours[start..end]
    }

    /// The first face a ray from `origin` along `direction` meets (either side of the face).
    pub fn cast_ray(&self, origin: Vec3, direction: Vec3) -> Option<RayHit> {
        self.bvh
            .cast(origin, direction, f32::INFINITY, Culling::None)
            .map(|(face, t)| RayHit {
                face,
                distance_m: t * direction.length(),
            })
    }

    /// The face under a pixel, if any.
    pub fn pick(&self, view: &ScreenView, pixel: Vec2) -> Option<usize> {
        let (origin, direction) = view.ray(pixel);
        self.cast_ray(origin, direction).map(|hit| hit.face)
    }

    /// Whether the centroid of `face` is visible from the eye: the face looks towards the eye and
    /// nothing lies between them.
    pub fn is_visible(&self, view: &ScreenView, face: usize) -> bool {
        let to_face = self.centroids[face] - view.eye();
        if self.normals[face].dot(to_face) >= 0.0 {
            return false;
        }
        let distance = to_face.length();
        if distance <= f32::EPSILON {
            return false;
        }
        let max_distance = distance * (1.0 - OCCLUSION_MARGIN);
        !self
            .bvh
            .hits_any(view.eye(), to_face / distance, max_distance, Culling::None)
    }

    /// Every face under a brush circle of `radius_px` around `center_px` on the visible surface,
    /// in no particular order.
    ///
    /// Rays across the circle (its centre and two rings) find the visible faces under it; from
    /// them the search spreads over neighbouring faces whose centroid projects into the circle,
    /// that face the eye and that nothing nearer hides. A face larger than the brush counts when
    /// a ray hits it. The slice is valid until the next query.
    ///
    /// Hiding is judged against a coarse depth grid over the circle (about 12 × 12 rays, cast
    /// only where needed): a face is visible when it is not deeper than the surface seen at the
    /// grid points around it, by more than a grid cell. Where those grid points disagree (a
    /// silhouette, a grazing surface, the background) the face gets its own ray test, so the
    /// result is exact up to occluders thinner than a grid cell.
    pub fn brush_faces(&mut self, view: &ScreenView, center_px: Vec2, radius_px: f32) -> &[u32] {
        self.brush_faces_with(view, center_px, radius_px, true)
    }

    /// [`FacePicker::brush_faces`], with the depth grid or with a ray test for every face.
    fn brush_faces_with(
        &mut self,
        view: &ScreenView,
        center_px: Vec2,
        radius_px: f32,
        use_depth_grid: bool,
    ) -> &[u32] {
        let radius_px = if radius_px.is_finite() {
            radius_px.max(0.0)
        } else {
            0.0
        };
        self.begin_query();
        self.depth_grid.reset(view, center_px, radius_px);
        let seed = |picker: &mut FacePicker, pixel: Vec2| {
            if let Some(face) = picker.pick(view, pixel)
                && picker.visit(face)
            {
                picker.found.push(face as u32);
                picker.stack.push(face as u32);
            }
        };
        seed(self, center_px);
        if radius_px >= 1.0 {
            for (fraction, count) in BRUSH_RINGS {
                for i in 0..count {
                    let angle = std::f32::consts::TAU * i as f32 / count as f32;
                    let offset = Vec2::from_angle(angle) * (fraction * radius_px);
                    seed(self, center_px + offset);
                }
            }
        }
        let radius_squared = radius_px * radius_px;
        while let Some(face) = self.stack.pop() {
            let start = self.neighbour_offsets[face as usize] as usize;
            let end = self.neighbour_offsets[face as usize + 1] as usize;
            for index in start..end {
                let neighbour = self.neighbours[index] as usize;
                if !self.visit(neighbour) {
                    continue;
                }
                let centroid = self.centroids[neighbour];
                let to_face = centroid - view.eye();
                if self.normals[neighbour].dot(to_face) >= 0.0 {
                    continue;
                }
                let Some(pixel) = view.project(centroid) else {
                    continue;
                };
                if pixel.distance_squared(center_px) > radius_squared {
                    continue;
                }
                let judged = if use_depth_grid {
                    self.depth_grid.judge(
                        (&self.bvh, &self.normals),
                        view,
                        pixel,
                        centroid,
                        to_face.length(),
                    )
                } else {
                    None
                };
                let visible = judged.unwrap_or_else(|| self.is_visible(view, neighbour));
                if visible {
                    self.found.push(neighbour as u32);
                    self.stack.push(neighbour as u32);
                }
            }
        }
        &self.found
    }

    /// The smooth region around `start`: every face reachable from it across edges where the two
    /// faces' normals differ by less than `max_angle_rad`. Includes `start`; empty when `start`
    /// is not a face. The slice is valid until the next query.
    pub fn fill_region(&mut self, start: usize, max_angle_rad: f32) -> &[u32] {
        self.begin_query();
        if start >= self.face_count() {
            return &self.found;
        }
        let min_cos = max_angle_rad.clamp(0.0, std::f32::consts::PI).cos();
        self.visit(start);
        self.found.push(start as u32);
        self.stack.push(start as u32);
        while let Some(face) = self.stack.pop() {
            let normal = self.normals[face as usize];
            let start = self.neighbour_offsets[face as usize] as usize;
            let end = self.neighbour_offsets[face as usize + 1] as usize;
            for index in start..end {
                let neighbour = self.neighbours[index];
                // Visited only once accepted: a face refused across a sharp edge may still be
                // reached across a smooth one.
                if self.visited[neighbour as usize] == self.stamp
                    || normal.dot(self.normals[neighbour as usize]) <= min_cos
                {
                    continue;
                }
                self.visit(neighbour as usize);
                self.found.push(neighbour);
                self.stack.push(neighbour);
            }
        }
        &self.found
    }

    fn begin_query(&mut self) {
        self.found.clear();
        self.stack.clear();
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.visited.fill(0);
            self.stamp = 1;
        }
    }

    /// Marks `face` seen by the current query; false if it already was.
    fn visit(&mut self, face: usize) -> bool {
        let seen = &mut self.visited[face];
        if *seen == self.stamp {
            return false;
        }
        *seen = self.stamp;
        true
    }
}

/// Most grid points per side of the brush's depth grid.
const DEPTH_GRID_MAX_SIDE: usize = 12;
/// Smallest spacing of the depth grid (px): finer buys nothing at face sizes of a pixel or two.
const DEPTH_GRID_MIN_STEP_PX: f32 = 4.0;
/// What the ray through one grid point saw: the surface's depth (distance from the eye, m;
/// infinite for a miss), point and normal. `depth` is negative until the ray is cast.
#[derive(Debug, Clone, Copy)]
struct GridSample {
    depth: f32,
    point: Vec3,
    normal: Vec3,
}

impl GridSample {
    const NOT_CAST: GridSample = GridSample {
        depth: -1.0,
        point: Vec3::ZERO,
        normal: Vec3::ZERO,
    };
}

/// The surface seen at a square grid of pixels over the brush circle, each ray cast the first
/// time a face near it asks.
#[derive(Debug, Clone, Default)]
struct DepthGrid {
    side: usize,
    origin_px: Vec2,
    step_px: f32,
    /// World size of one grid step per metre of depth (rad).
    step_per_depth: f32,
    samples: Vec<GridSample>,
}

impl DepthGrid {
    fn reset(&mut self, view: &ScreenView, center_px: Vec2, radius_px: f32) {
        let diameter = 2.0 * radius_px;
        let side =
            ((diameter / DEPTH_GRID_MIN_STEP_PX).ceil() as usize + 1).clamp(2, DEPTH_GRID_MAX_SIDE);
        self.side = side;
        self.step_px = (diameter / (side - 1) as f32).max(f32::MIN_POSITIVE);
        self.origin_px = center_px - Vec2::splat(radius_px);
        let (_, a) = view.ray(center_px);
        let (_, b) = view.ray(center_px + Vec2::X);
        // The chord between the two unit directions, not their angle: at a pixel's angle
        // (~1e-3 rad) the dot product is within ~1e-6 of 1, where f32 steps by 6e-8, so `acos`
        // of it keeps only a few bits; the chord is exact to rounding and equals the angle to
        // ~1e-7 relative there.
        self.step_per_depth = (a - b).length() * self.step_px;
        self.samples.clear();
        self.samples.resize(side * side, GridSample::NOT_CAST);
    }

    fn sample(
        &mut self,
        (bvh, normals): (&FlatBvh, &[Vec3]),
        view: &ScreenView,
        column: usize,
        row: usize,
    ) -> GridSample {
        let index = row * self.side + column;
        let cached = self.samples[index];
        if cached.depth >= 0.0 {
            return cached;
        }
        let pixel = self.origin_px + self.step_px * Vec2::new(column as f32, row as f32);
        let (origin, direction) = view.ray(pixel);
        let sample = bvh
            .cast(origin, direction, f32::INFINITY, Culling::None)
            .map_or(
                GridSample {
                    depth: f32::INFINITY,
                    ..GridSample::NOT_CAST
                },
                |(face, t)| {
                    let point = origin + t * direction;
                    GridSample {
                        depth: (point - view.eye()).length(),
                        point,
                        normal: normals[face],
                    }
                },
            );
        self.samples[index] = sample;
        sample
    }

    /// Whether a face whose centroid `centroid` projects to `pixel`, `depth_m` from the eye, is
    /// visible; `None` when the grid cannot tell.
    ///
    /// A grid point around the face sees something *in front* of it when what it sees is nearer
    /// by more than a grid cell and not on the same surface (the face is off that point's
    /// tangent plane). No point in front: visible; every point in front: hidden.
    fn judge(
        &mut self,
        surface: (&FlatBvh, &[Vec3]),
        view: &ScreenView,
        pixel: Vec2,
        centroid: Vec3,
        depth_m: f32,
    ) -> Option<bool> {
        let cell = (pixel - self.origin_px) / self.step_px;
        if !cell.is_finite() {
            return None;
        }
        let last = (self.side - 2) as f32;
        let column = cell.x.floor().clamp(0.0, last) as usize;
        let row = cell.y.floor().clamp(0.0, last) as usize;
        let tolerance_m = depth_m * self.step_per_depth;
        let mut any_in_front = false;
        let mut all_in_front = true;
        for (dc, dr) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let sample = self.sample(surface, view, column + dc, row + dr);
            let in_front = sample.depth < depth_m - tolerance_m
                && sample.normal.dot(centroid - sample.point).abs() > 0.5 * tolerance_m;
            any_in_front |= in_front;
            all_in_front &= in_front;
        }
        if !any_in_front {
            Some(true)
        } else if all_in_front {
            Some(false)
        } else {
            None
        }
    }
}

/// Faces sharing an edge, as offsets and a flat list (compressed rows), by sorting the edges.
fn edge_neighbours(triangles: &[[u32; 3]]) -> (Vec<u32>, Vec<u32>) {
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(3 * triangles.len());
    for (face, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
            edges.push((key, face as u32));
        }
    }
    edges.sort_unstable();
    let mut counts = vec![0u32; triangles.len() + 1];
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(edges.len());
    for group in edges.chunk_by(|a, b| a.0 == b.0) {
        for (i, &(_, a)) in group.iter().enumerate() {
            for &(_, b) in &group[i + 1..] {
                if a != b {
                    pairs.push((a, b));
                    counts[a as usize] += 1;
                    counts[b as usize] += 1;
                }
            }
        }
    }
    let mut offsets = Vec::with_capacity(triangles.len() + 1);
    let mut total = 0u32;
    for &count in &counts[..triangles.len()] {
        offsets.push(total);
        total += count;
    }
    offsets.push(total);
    let mut fill = offsets.clone();
    let mut neighbours = vec![0u32; total as usize];
    for (a, b) in pairs {
        neighbours[fill[a as usize] as usize] = b;
        fill[a as usize] += 1;
        neighbours[fill[b as usize] as usize] = a;
        fill[b as usize] += 1;
    }
    (offsets, neighbours)
}

/// Whether a stroke marks faces forbidden or clears them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PaintMode {
    /// Mark faces forbidden (red).
    Paint,
    /// Clear the mark, restoring the face's own colour.
    Erase,
}

impl PaintMode {
    /// The forbidden flag this mode gives a face.
    pub fn forbidden(self) -> bool {
        self == PaintMode::Paint
    }
}

/// One undo step: faces whose flag one stroke (or fill, or clear) changed, all to `forbidden`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
struct PaintStep {
    faces: Vec<u32>,
    forbidden: bool,
}

/// A mesh being painted: its forbidden flags change stroke by stroke, each stroke one undo step.
///
/// Painting sets a face forbidden and red ([`crate::mesh::FORBIDDEN_COLOR`]); erasing restores
/// the face's own colour from when the mesh was loaded — light grey
/// ([`DEFAULT_MESH_COLOR`]) for a face that was loaded red, since red would mean forbidden.
/// The faces whose colour changed are collected as one range for the display
/// ([`PaintedMesh::take_changed_faces`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PaintedMesh {
    mesh: TriangleMesh,
    /// Each face's colour when not forbidden.
    unpainted: Vec<Rgba>,
    undo: Vec<PaintStep>,
    redo: Vec<PaintStep>,
    stroke: Option<PaintStep>,
    changed: Option<Range<usize>>,
}

impl PaintedMesh {
    /// Starts painting `mesh`, its forbidden faces as loaded, with an empty history.
    pub fn new(mesh: TriangleMesh) -> PaintedMesh {
        let unpainted = mesh
            .colors()
            .iter()
            .map(|&color| {
                if is_forbidden_color(color) {
                    DEFAULT_MESH_COLOR
                } else {
                    color
                }
            })
            .collect();
        let mut painted = PaintedMesh {
            mesh,
            unpainted,
            undo: Vec::new(),
            redo: Vec::new(),
            stroke: None,
            changed: None,
        };
        // Forbidden faces that are not red (flags given apart from colour) get painted red.
        for face in 0..painted.mesh.face_count() {
            let forbidden = painted.mesh.forbidden()[face];
            painted
                .mesh
                .set_forbidden(face, forbidden, painted.unpainted[face]);
        }
        painted
    }

    /// The mesh with its current flags (forbidden faces red).
    pub fn mesh(&self) -> &TriangleMesh {
        &self.mesh
    }

    /// Each face's own colour, shown when it is not forbidden.
    pub fn unpainted_colors(&self) -> &[Rgba] {
        &self.unpainted
    }

    /// Number of forbidden faces.
    pub fn forbidden_count(&self) -> usize {
        self.mesh.forbidden_count()
    }

    /// Opens a stroke (closing any open one first).
    pub fn begin_stroke(&mut self, mode: PaintMode) {
        self.end_stroke();
        self.stroke = Some(PaintStep {
            faces: Vec::new(),
            forbidden: mode.forbidden(),
        });
    }

    /// Whether a stroke is open.
    pub fn stroke_open(&self) -> bool {
        self.stroke.is_some()
    }

    /// Applies the open stroke to `faces` (out-of-range ones ignored); returns how many changed.
    /// Without an open stroke nothing happens.
    pub fn stroke_faces(&mut self, faces: &[u32]) -> usize {
        let Some(mut stroke) = self.stroke.take() else {
            return 0;
        };
        let before = stroke.faces.len();
        for &face in faces {
            let index = face as usize;
            if index < self.mesh.face_count() && self.mesh.forbidden()[index] != stroke.forbidden {
                self.set_flag(index, stroke.forbidden);
                stroke.faces.push(face);
            }
        }
        let changed = stroke.faces.len() - before;
        self.stroke = Some(stroke);
        changed
    }

    /// Closes the open stroke, recording it as one undo step if it changed anything (which
    /// clears the redo steps). Returns whether a step was recorded.
    pub fn end_stroke(&mut self) -> bool {
        match self.stroke.take() {
            Some(stroke) if !stroke.faces.is_empty() => {
                self.undo.push(stroke);
                self.redo.clear();
                true
            }
            _ => false,
        }
    }

    /// Paints or erases `faces` as one undo step (a region fill); returns how many changed.
    pub fn apply(&mut self, faces: &[u32], mode: PaintMode) -> usize {
        self.begin_stroke(mode);
        let changed = self.stroke_faces(faces);
        self.end_stroke();
        changed
    }

    /// Erases every forbidden face as one undo step; returns how many changed.
    pub fn clear(&mut self) -> usize {
        let forbidden: Vec<u32> = (0..self.mesh.face_count())
            .filter(|&face| self.mesh.forbidden()[face])
            .map(|face| face as u32)
            .collect();
        self.apply(&forbidden, PaintMode::Erase)
    }

    /// Undoes the last step (closing an open stroke first); returns how many faces changed, or
    /// `None` when there is nothing to undo.
    pub fn undo(&mut self) -> Option<usize> {
        self.end_stroke();
        let step = self.undo.pop()?;
        for &face in &step.faces {
            self.set_flag(face as usize, !step.forbidden);
        }
        let changed = step.faces.len();
        self.redo.push(step);
        Some(changed)
    }

    /// Redoes the last undone step; returns how many faces changed, or `None` when there is
    /// nothing to redo.
    pub fn redo(&mut self) -> Option<usize> {
        self.end_stroke();
        let step = self.redo.pop()?;
        for &face in &step.faces {
            self.set_flag(face as usize, step.forbidden);
        }
        let changed = step.faces.len();
        self.undo.push(step);
        Some(changed)
    }

    /// Number of steps that can be undone (an open stroke counts once it changed something).
    pub fn undo_steps(&self) -> usize {
        self.undo.len() + usize::from(self.stroke.as_ref().is_some_and(|s| !s.faces.is_empty()))
    }

    /// Number of steps that can be redone.
    pub fn redo_steps(&self) -> usize {
        self.redo.len()
    }

    /// The range of faces whose colour changed since the last call (one range covering them
    /// all), for updating the display; `None` if none did.
    pub fn take_changed_faces(&mut self) -> Option<Range<usize>> {
        self.changed.take()
    }

    /// Replaces the geometry with `operation`'s result (decimation, subdivision, hull, scaling),
    /// keeping the paint: the operation sees the faces in their own colours with their current
    /// flags, and the flags and colours it carries over stay. The history is cleared, since face
    /// indices change. On error nothing changes.
    pub fn replace_geometry(
        &mut self,
        operation: impl FnOnce(&TriangleMesh) -> Result<TriangleMesh, PreprocessError>,
    ) -> Result<(), PreprocessError> {
        self.end_stroke();
        let unpainted = TriangleMesh::from_clean_parts(
            self.mesh.positions().to_vec(),
            self.mesh.triangles().to_vec(),
            self.unpainted.clone(),
            self.mesh.forbidden().to_vec(),
        );
        let result = operation(&unpainted)?;
        let changed = 0..result.face_count();
        *self = PaintedMesh::new(result);
        self.changed = Some(changed);
        Ok(())
    }

    /// Scales the mesh uniformly about the origin (a change of units), keeping paint and history
    /// (faces keep their indices). Marks every face changed.
    pub fn scale(&mut self, factor: f32) {
        self.mesh = self.mesh.scaled(factor);
        self.changed = Some(0..self.mesh.face_count());
    }

    fn set_flag(&mut self, face: usize, forbidden: bool) {
        self.mesh
            .set_forbidden(face, forbidden, self.unpainted[face]);
        self.changed = Some(match self.changed.take() {
            Some(range) => range.start.min(face)..range.end.max(face + 1),
            None => face..face + 1,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::FORBIDDEN_COLOR;
    use crate::shapes::BuiltinObject;
    use glam::camera::rh::{proj::directx, view::look_at_mat4};

    /// A view of `mesh` from `eye` looking at its centre, 800 × 600 px.
    fn view_of(mesh: &TriangleMesh, eye_direction: Vec3) -> ScreenView {
        let (min, max) = mesh.bounds();
        let center = 0.5 * (min + max);
        let eye = center + 1.6 * (max - min).length() * eye_direction.normalize();
        let clip_from_world = directx::perspective(0.7, 800.0 / 600.0, 0.01, 100.0)
            * look_at_mat4(eye, center, Vec3::Z);
        ScreenView::new(clip_from_world, eye, Vec2::new(800.0, 600.0)).expect("a valid view")
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn rays_through_projected_points_come_back_to_them() {
        let mesh = BuiltinObject::Cube.mesh();
        let view = view_of(&mesh, Vec3::new(1.0, 0.7, 0.5));
        let point = Vec3::new(0.01, -0.02, 0.03);
        let pixel = view.project(point).expect("in front");
        let (origin, direction) = view.ray(pixel);
        let along = (point - origin).dot(direction);
        assert!((origin + along * direction - point).length() < 1e-5);
        assert!(ScreenView::new(Mat4::ZERO, Vec3::ZERO, Vec2::ONE).is_none());
        assert!(ScreenView::new(Mat4::IDENTITY, Vec3::ZERO, Vec2::ZERO).is_none());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_centre_ray_hits_the_face_nearest_the_eye() {
        let mesh = BuiltinObject::Cube.mesh();
        let picker = FacePicker::new(&mesh);
        let view = view_of(&mesh, Vec3::new(0.1, 0.05, 1.0));
        let face = picker
            .pick(&view, Vec2::new(400.0, 300.0))
            .expect("the cube is hit");
        assert!(mesh.normals()[face].z > 0.99, "the top face is hit");
        assert!(picker.pick(&view, Vec2::new(2.0, 2.0)).is_none());
        // Every face of a closed mesh has three neighbours.
        assert!((0..mesh.face_count()).all(|f| picker.neighbours(f).len() == 3));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_brush_takes_only_visible_faces_inside_the_circle() {
        let mesh = BuiltinObject::Sphere.mesh();
        let mut picker = FacePicker::new(&mesh);
        let direction = Vec3::new(1.0, 0.3, 0.2);
        let view = view_of(&mesh, direction);
        let center = view.project(mesh.bounds().0.lerp(mesh.bounds().1, 0.5));
        let center = center.expect("in front");
        let small = picker.brush_faces(&view, center, 10.0).to_vec();
        let large = picker.brush_faces(&view, center, 60.0).to_vec();
        assert!(!small.is_empty());
        assert!(
            large.len() > small.len(),
            "{} vs {}",
            large.len(),
            small.len()
        );
        let mut unique = large.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), large.len(), "no face twice");
        for &face in &large {
            let normal = mesh.normals()[face as usize];
            assert!(normal.dot(direction) > 0.0, "face {face} faces away");
        }
        // A brush larger than the whole sphere takes the visible half, none of the back.
        let all = picker.brush_faces(&view, center, 1000.0).to_vec();
        let facing = (0..mesh.face_count())
            .filter(|&f| mesh.normals()[f].dot(view.eye() - mesh.centroids()[f]) > 0.0)
            .count();
        assert!(all.len() <= facing && all.len() * 10 >= facing * 9);
        // Off the object: nothing.
        assert!(
            picker
                .brush_faces(&view, Vec2::new(3.0, 3.0), 2.0)
                .is_empty()
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn hidden_faces_are_not_painted() {
        // A finely divided plate with a small cube floating above it, seen from above: a brush
        // over the cube and the plate around it takes the visible plate, not the plate behind the
        // cube (reachable across the plate, so only the visibility test keeps it out).
        use crate::shapes::{box_mesh, merged, translated};
        let plate = box_mesh(Vec3::new(0.3, 0.3, 0.01), 60);
        let cube = translated(box_mesh(Vec3::splat(0.05), 4), Vec3::new(0.0, 0.0, 0.1));
        let (mesh, _) = TriangleMesh::from_raw(merged([plate, cube])).expect("valid");
        let mut picker = FacePicker::new(&mesh);
        let eye = Vec3::new(0.03, 0.02, 0.6);
        let clip_from_world = directx::perspective(0.7, 1.0, 0.01, 100.0)
            * look_at_mat4(eye, Vec3::new(0.0, 0.0, 0.05), Vec3::Y);
        let view = ScreenView::new(clip_from_world, eye, Vec2::splat(600.0)).expect("a view");
        let center = view.project(Vec3::new(0.0, 0.0, 0.15)).expect("in front");
        let faces = picker.brush_faces(&view, center, 120.0).to_vec();
        let on_plate = |face: u32| mesh.centroids()[face as usize].z < 0.02;
        let plate_faces: Vec<u32> = faces.iter().copied().filter(|&f| on_plate(f)).collect();
        assert!(plate_faces.len() > 100, "{} plate faces", plate_faces.len());
        assert!(
            faces.len() > plate_faces.len(),
            "the cube's top is painted too"
        );
        for face in plate_faces {
            assert!(
                picker.is_visible(&view, face as usize),
                "face {face} is hidden"
            );
        }
        // The plate under the cube was within the brush but is not taken.
        let hidden_under_cube = (0..mesh.face_count())
            .filter(|&f| {
                let c = mesh.centroids()[f];
                c.z > 0.009 && c.z < 0.02 && c.x.abs() < 0.015 && c.y.abs() < 0.015
            })
            .count();
        assert!(hidden_under_cube > 10);
        assert!(
            faces.iter().all(|&f| {
                let c = mesh.centroids()[f as usize];
                !(c.z < 0.02 && c.x.abs() < 0.015 && c.y.abs() < 0.015)
            }),
            "no plate face right under the cube"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn fill_stops_at_sharp_edges() {
        let mesh = BuiltinObject::Cube.mesh();
        let mut picker = FacePicker::new(&mesh);
        let top = (0..mesh.face_count())
            .find(|&f| mesh.normals()[f].z > 0.99)
            .expect("a top face");
        let side = picker.fill_region(top, 20f32.to_radians()).len();
        assert_eq!(side, mesh.face_count() / 6, "one side of the cube");
        assert_eq!(picker.fill_region(top, 100f32.to_radians()).len(), 48);
        assert!(picker.fill_region(mesh.face_count(), 1.0).is_empty());
        // A sphere is smooth at 30° between neighbours, not at 5°.
        let sphere = BuiltinObject::Sphere.mesh();
        let mut picker = FacePicker::new(&sphere);
        assert_eq!(picker.fill_region(0, 40f32.to_radians()).len(), 192);
        assert!(picker.fill_region(0, 5f32.to_radians()).len() < 10);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn strokes_undo_and_redo_as_single_steps() {
        let mesh = BuiltinObject::Bottle.mesh();
        let loaded_forbidden = mesh.forbidden_count();
        let own = mesh.colors()[0];
        assert!(!mesh.forbidden()[0]);
        let mut painted = PaintedMesh::new(mesh);
        painted.begin_stroke(PaintMode::Paint);
        assert_eq!(painted.stroke_faces(&[0, 1]), 2);
        assert_eq!(
            painted.stroke_faces(&[1, 2, 9999]),
            1,
            "only new faces count"
        );
        assert_eq!(painted.forbidden_count(), loaded_forbidden + 3);
        assert_eq!(painted.mesh().colors()[0], FORBIDDEN_COLOR);
        assert_eq!(painted.take_changed_faces(), Some(0..3));
        assert_eq!(painted.take_changed_faces(), None);
        assert!(painted.end_stroke());
        assert_eq!(painted.undo_steps(), 1);

        // An empty stroke records nothing.
        painted.begin_stroke(PaintMode::Paint);
        assert_eq!(painted.stroke_faces(&[0]), 0);
        assert!(!painted.end_stroke());

        assert_eq!(painted.undo(), Some(3));
        assert_eq!(painted.forbidden_count(), loaded_forbidden);
        assert_eq!(
            painted.mesh().colors()[0],
            own,
            "erasing restores the own colour"
        );
        assert_eq!(painted.undo(), None);
        assert_eq!(painted.redo(), Some(3));
        assert_eq!(painted.forbidden_count(), loaded_forbidden + 3);

        // Erasing a face loaded red gives it the default colour, not red.
        let red = (0..painted.mesh().face_count())
            .find(|&f| painted.mesh().forbidden()[f] && f > 2)
            .expect("the bottle has red faces");
        assert_eq!(painted.apply(&[red as u32], PaintMode::Erase), 1);
        assert_eq!(painted.mesh().colors()[red], DEFAULT_MESH_COLOR);
        // A new step clears the redo steps.
        painted.undo();
        assert_eq!(painted.redo_steps(), 1);
        painted.apply(&[5], PaintMode::Paint);
        assert_eq!(painted.redo_steps(), 0);

        assert_eq!(painted.clear(), loaded_forbidden + 4);
        assert_eq!(painted.forbidden_count(), 0);
        assert_eq!(painted.undo(), Some(loaded_forbidden + 4));
        assert_eq!(painted.forbidden_count(), loaded_forbidden + 4);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn preprocessing_keeps_paint_and_own_colours() {
        let mut painted = PaintedMesh::new(BuiltinObject::Cube.mesh());
        let own = painted.mesh().colors()[0];
        painted.apply(&[0, 1], PaintMode::Paint);
        painted
            .replace_geometry(|mesh| crate::mesh::subdivide::subdivide(mesh, 1, 1000))
            .expect("subdivides");
        assert_eq!(painted.mesh().face_count(), 48 * 4);
        assert_eq!(painted.forbidden_count(), 8);
        assert_eq!(painted.undo_steps(), 0, "history cleared");
        assert_eq!(painted.take_changed_faces(), Some(0..192));
        // The painted faces' own colour survived: erasing them restores it.
        painted.clear();
        assert!(painted.mesh().colors().iter().all(|&c| c == own));
        // A failing operation changes nothing.
        let before = painted.clone();
        let error = painted.replace_geometry(|mesh| crate::mesh::decimate::decimate(mesh, 2.0));
        assert!(error.is_err());
        assert_eq!(painted, before);
    }

    /// The brush on the 100k-face koala: the depth grid's answer agrees with a ray test per face
    /// (timings are `flexgrasp bench paint`'s, not a test's).
    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn brush_picks_on_a_100k_face_scan_agree_with_a_ray_per_face() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/meshes/objects/oded_koala_figurine.obj"
        );
        let bytes = std::fs::read(path).expect("the koala is in the repository");
        let loaded = crate::mesh::load::load_obj(&bytes, &[], &Default::default()).expect("loads");
        let mesh = loaded.mesh;
        let mut picker = FacePicker::new(&mesh);
        let view = view_of(&mesh, Vec3::new(1.0, 0.4, 0.3));
        let (min, max) = mesh.bounds();
        let center = view.project(0.5 * (min + max)).expect("in front");
        for radius in [16.0, 60.0] {
            let samples = 200;
            let brush = |i: usize| center + Vec2::new(i as f32 - 100.0, 0.3 * i as f32 - 30.0);
            let mut counts = [0usize; 2];
            let mut differing = 0;
            for i in 0..samples {
                let mut sets = [Vec::new(), Vec::new()];
                for (k, use_grid) in [true, false].into_iter().enumerate() {
                    let faces = picker.brush_faces_with(&view, brush(i), radius, use_grid);
                    counts[k] += faces.len();
                    sets[k] = faces.to_vec();
                    sets[k].sort_unstable();
                }
                differing += sets[0]
                    .iter()
                    .filter(|f| sets[1].binary_search(f).is_err())
                    .count()
                    + sets[1]
                        .iter()
                        .filter(|f| sets[0].binary_search(f).is_err())
                        .count();
            }
            assert!(counts[0] > 0);
            assert!(
                differing * 50 <= counts[1],
                "radius {radius} px: {differing} of {} differ",
                counts[1]
            );
        }
    }
}
