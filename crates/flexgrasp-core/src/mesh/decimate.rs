//! Mesh decimation by quadric error metric edge collapse (Garland–Heckbert), for cutting dense
//! scans down to a face count the planners can afford while the borders of forbidden (red) regions
//! and open boundaries keep their place and shape: faces keep their colour and flag, the mesh stays
//! manifold and no face flips. It is not a remesher or a repair tool: holes stay open and bodies
//! separate, vertices on non-manifold edges never move, and the result is only as good as the input.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use glam::DVec3;

use super::{DEGENERATE_CROSS_LENGTH_M2, PreprocessError, TriangleMesh};

/// Weight of the border-preserving planes relative to face planes (Garland & Heckbert 1997).
/// Each penalty plane is weighted by this times the squared border edge length, the same units as
/// the area-weighted face quadrics.
const BORDER_PENALTY: f64 = 1000.0;

/// A collapse is refused when a moved face's normal turns by more than about 78° (cos < 0.2).
const MIN_NORMAL_COS: f64 = 0.2;

/// A collapse is refused when two faces of the new fan that share an edge would fold onto each
/// other, their normals opposed within about 25° (cos < −0.9): that is how a closed body starts to
/// flatten into a zero-volume pillow.
const MIN_FOLD_COS: f64 = -0.9;

/// A collapse is refused when a moved face's doubled area (|a × b|, m²) would fall below this:
/// 100 × [`DEGENERATE_CROSS_LENGTH_M2`], so that faces stay non-degenerate after rounding to f32.
const MIN_CROSS_LENGTH_M2: f64 = 100.0 * DEGENERATE_CROSS_LENGTH_M2 as f64;

/// A solved optimal position further than this many edge lengths from the edge's midpoint is
/// distrusted (nearly singular system) and the best of the endpoints and midpoint is used instead.
const MAX_OPTIMUM_DISTANCE_EDGES: f64 = 2.0;

/// The 3×3 system is solved only when |det| exceeds this times trace³ (relative conditioning).
const MIN_RELATIVE_DETERMINANT: f64 = 1e-10;

/// Weight of a small edge-length term added to each cost (m⁴, like the quadric error), so that
/// collapses in flat regions, where every error is zero, take short edges first.
const EDGE_LENGTH_TIE_BREAK: f64 = 1e-6;

/// How many times the candidate heap is rebuilt from every edge when it runs dry above the target
/// (refused collapses can become legal after their neighbourhood changed).
const MAX_REBUILDS: usize = 3;

/// Decimates to about `ratio` × the face count (ratio in (0, 1]), keeping forbidden regions' borders.
///
/// The target is `round(ratio × faces)`. The result never has fewer than target − 1 faces; it keeps
/// more when no further collapse is legal (borders, boundaries and small closed bodies limit it).
/// Every surviving face keeps its colour and forbidden flag, and vertices on the border of a
/// forbidden region or on an open boundary only slide along it; `ratio = 1` returns an equal mesh.
///
/// # Errors
/// [`PreprocessError::InvalidRatio`] when `ratio` is not finite or outside (0, 1].
pub fn decimate(mesh: &TriangleMesh, ratio: f32) -> Result<TriangleMesh, PreprocessError> {
    if !ratio.is_finite() || ratio <= 0.0 || ratio > 1.0 {
        return Err(PreprocessError::InvalidRatio { ratio });
    }
    let faces = mesh.face_count();
    let target = (f64::from(ratio) * faces as f64).round() as usize;
    if target >= faces {
        return Ok(mesh.clone());
    }
    let mut decimator = Decimator::new(mesh);
    decimator.run(target);
    Ok(decimator.into_mesh(mesh))
}

/// A symmetric 4×4 error quadric `[A b; bᵀ c]`: error(p) = pᵀAp + 2bᵀp + c.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Quadric {
    xx: f64,
    xy: f64,
    xz: f64,
    yy: f64,
    yz: f64,
    zz: f64,
    x: f64,
    y: f64,
    z: f64,
    c: f64,
}

impl Quadric {
    /// The squared distance to the plane n·p + d = 0 (unit `n`), times `weight`.
    fn plane(n: DVec3, d: f64, weight: f64) -> Self {
        Quadric {
            xx: weight * n.x * n.x,
            xy: weight * n.x * n.y,
            xz: weight * n.x * n.z,
            yy: weight * n.y * n.y,
            yz: weight * n.y * n.z,
            zz: weight * n.z * n.z,
            x: weight * n.x * d,
            y: weight * n.y * d,
            z: weight * n.z * d,
            c: weight * d * d,
        }
    }

    fn add(&self, o: &Quadric) -> Quadric {
        Quadric {
            xx: self.xx + o.xx,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yy: self.yy + o.yy,
            yz: self.yz + o.yz,
            zz: self.zz + o.zz,
            x: self.x + o.x,
            y: self.y + o.y,
            z: self.z + o.z,
            c: self.c + o.c,
        }
    }

    fn error(&self, p: DVec3) -> f64 {
        let ax = self.xx * p.x + self.xy * p.y + self.xz * p.z;
        let ay = self.xy * p.x + self.yy * p.y + self.yz * p.z;
        let az = self.xz * p.x + self.yz * p.y + self.zz * p.z;
        p.x * ax + p.y * ay + p.z * az + 2.0 * (self.x * p.x + self.y * p.y + self.z * p.z) + self.c
    }

    /// The minimiser of the error (solves A p = −b), when A is well conditioned.
    fn optimum(&self) -> Option<DVec3> {
        let c00 = self.yy * self.zz - self.yz * self.yz;
        let c01 = self.xz * self.yz - self.xy * self.zz;
        let c02 = self.xy * self.yz - self.xz * self.yy;
        let c11 = self.xx * self.zz - self.xz * self.xz;
        let c12 = self.xy * self.xz - self.xx * self.yz;
        let c22 = self.xx * self.yy - self.xy * self.xy;
        let det = self.xx * c00 + self.xy * c01 + self.xz * c02;
        let trace = self.xx + self.yy + self.zz;
        if !(trace > 0.0 && det.abs() > MIN_RELATIVE_DETERMINANT * trace * trace * trace) {
            return None;
        }
        let p = DVec3::new(
            c00 * self.x + c01 * self.y + c02 * self.z,
            c01 * self.x + c11 * self.y + c12 * self.z,
            c02 * self.x + c12 * self.y + c22 * self.z,
        ) / -det;
        p.is_finite().then_some(p)
    }
}

/// How a vertex may move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A closed fan of faces that are all forbidden or all allowed: moves freely.
    Interior,
    /// A closed fan with exactly two region border edges (forbidden on one side, allowed on the
    /// other): moves only along a region border edge.
    RegionBorder,
    /// An open fan with exactly two boundary edges and one flag: moves only along a boundary edge.
    Boundary,
    /// Anything else (border junctions, a border meeting a boundary, non-manifold): never moves.
    Locked,
}

/// The per-vertex state a collapse plan reads, in one aligned pair of cache lines.
#[derive(Debug, Clone, Copy)]
#[repr(align(128))]
struct Vertex {
    /// Position relative to the mesh's bounding box centre (better conditioned quadrics).
    position: DVec3,
    quadric: Quadric,
    kind: Kind,
    alive: bool,
}

/// A face of the working mesh.
#[derive(Debug, Clone, Copy)]
struct Face {
    corners: [u32; 3],
    forbidden: bool,
    alive: bool,
}

/// The faces on one edge (at most two are recorded; `count` may be larger).
#[derive(Debug, Clone, Copy)]
struct EdgeFaces {
    count: usize,
    faces: [u32; 2],
}

impl EdgeFaces {
    fn add(&mut self, f: u32) {
        if self.count < 2 {
            self.faces[self.count] = f;
        }
        self.count += 1;
    }
}

/// A planned collapse `remove → keep`, with `keep` moved to `position`.
#[derive(Debug, Clone, Copy)]
struct Plan {
    cost: f64,
    keep: u32,
    remove: u32,
    position: DVec3,
    edge: EdgeFaces,
}

/// A heap entry: a planned collapse, valid while both vertices keep the versions it was planned
/// at (lazy invalidation). Kept to 16 bytes so that the heap stays in cache; the position is
/// planned again when the entry is popped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Candidate {
    /// The cost's f32 bits (costs are non-negative, so the bits order like the values) in the high
    /// half, `keep` in the low half.
    key: u64,
    remove: u32,
    /// The low 16 bits of `keep`'s version (high half) and of `remove`'s (low half).
    versions: u32,
}

impl Candidate {
    fn keep(&self) -> u32 {
        self.key as u32
    }
}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Candidate {
    /// Reversed, so that [`BinaryHeap`] pops the cheapest collapse first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.key.cmp(&self.key)
    }
}

/// The working mesh and the collapse queue.
struct Decimator {
    vertices: Vec<Vertex>,
    /// Per-vertex version, bumped whenever the vertex moves, changes kind or dies; heap entries
    /// carry the versions they were planned at. Kept apart (and small) so that checking an entry
    /// stays in cache.
    versions: Vec<u16>,
    faces: Vec<Face>,
    /// Vertex → alive faces using it.
    vertex_faces: FaceLists,
    /// Internal vertex → the input mesh's vertex index.
    vertex_origin: Vec<u32>,
    /// Internal face → the input mesh's face index.
    face_origin: Vec<u32>,
    /// The input's bounding box centre, subtracted from every position.
    centre: DVec3,
    /// Per-vertex stamps for neighbour set queries.
    marks: Vec<u32>,
    stamp: u32,
    heap: BinaryHeap<Candidate>,
    alive_faces: usize,
    /// Reusable buffers.
    scratch_star: Vec<(u32, EdgeFaces)>,
    /// Per-vertex scratch for [`Decimator::classify`], all zero between calls.
    edge_marks: Vec<u8>,
    /// The fan around `keep` after a planned collapse: (unit normal, other corners, moved).
    scratch_fan: Vec<(DVec3, [u32; 2], bool)>,
}

impl Decimator {
    fn new(mesh: &TriangleMesh) -> Self {
        let (lo, hi) = mesh.bounds();
        let centre = (0.5 * (lo + hi)).as_dvec3();
        // Work on vertices in Morton order and on faces sorted by their lowest vertex: scans often
        // list vertices in no spatial order, and neighbours close in memory keep the collapse loop
        // in cache. `vertex_origin` and `face_origin` map back for the output.
        let extent = f64::from((hi - lo).max_element()).max(f64::MIN_POSITIVE);
        // The Morton key sits above the vertex index, so that a plain integer sort orders them.
        let scale = f64::from(MORTON_MAX) / extent;
        let mut keyed: Vec<u64> = mesh
            .positions()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = ((p.as_dvec3() - lo.as_dvec3()) * scale)
                    .clamp(DVec3::ZERO, DVec3::splat(f64::from(MORTON_MAX)));
                let key = spread_bits(q.x as u32)
                    | (spread_bits(q.y as u32) << 1)
                    | (spread_bits(q.z as u32) << 2);
                (key << 32) | i as u64
            })
            .collect();
        keyed.sort_unstable();
        let vertex_origin: Vec<u32> = keyed.iter().map(|&k| k as u32).collect();
        let n_vertices = vertex_origin.len();
        let mut vertex_new = vec![0u32; n_vertices];
        for (new, &old) in vertex_origin.iter().enumerate() {
            vertex_new[old as usize] = new as u32;
        }
        let renumbered = |f: usize| mesh.triangles()[f].map(|i| vertex_new[i as usize]);
        // Faces by their lowest vertex (a counting sort, stable).
        let lowest: Vec<u32> = (0..mesh.face_count())
            .map(|f| renumbered(f).into_iter().min().unwrap_or(0))
            .collect();
        let mut bucket = vec![0u32; n_vertices + 1];
        for &v in &lowest {
            bucket[v as usize + 1] += 1;
        }
        for v in 0..n_vertices {
            bucket[v + 1] += bucket[v];
        }
        let mut face_origin = vec![0u32; lowest.len()];
        for (f, &v) in lowest.iter().enumerate() {
            face_origin[bucket[v as usize] as usize] = f as u32;
            bucket[v as usize] += 1;
        }
        let faces: Vec<Face> = face_origin
            .iter()
            .map(|&f| Face {
                corners: renumbered(f as usize),
                forbidden: mesh.forbidden()[f as usize],
                alive: true,
            })
            .collect();

        let mut degree = vec![0u32; n_vertices];
        for face in &faces {
            for &i in &face.corners {
                degree[i as usize] += 1;
            }
        }
        let mut vertex_faces = FaceLists::with_degrees(&degree);
        for (f, face) in faces.iter().enumerate() {
            for &i in &face.corners {
                vertex_faces.push(i, f as u32);
            }
        }
        let vertices = vertex_origin
            .iter()
            .zip(&degree)
            .map(|(&old, &d)| Vertex {
                position: mesh.positions()[old as usize].as_dvec3() - centre,
                quadric: Quadric::default(),
                kind: Kind::Locked,
                alive: d > 0,
            })
            .collect();
        let mut decimator = Decimator {
            vertices,
            versions: vec![0; n_vertices],
            alive_faces: faces.len(),
            faces,
            vertex_faces,
            vertex_origin,
            face_origin,
            centre,
            marks: vec![0; n_vertices],
            stamp: 0,
            heap: BinaryHeap::new(),
            scratch_star: Vec::new(),
            edge_marks: vec![0; n_vertices],
            scratch_fan: Vec::new(),
        };
        for v in 0..n_vertices {
            decimator.vertices[v].kind = decimator.classify(v as u32);
        }
        decimator.init_quadrics();
        decimator.push_all_edges();
        decimator
    }

    fn position(&self, v: u32) -> DVec3 {
        self.vertices[v as usize].position
    }

    fn kind(&self, v: u32) -> Kind {
        self.vertices[v as usize].kind
    }

    fn corners(&self, f: u32) -> [u32; 3] {
        self.faces[f as usize].corners
    }

    fn face_cross(&self, f: u32) -> DVec3 {
        let [a, b, c] = self.corners(f).map(|i| self.position(i));
        (b - a).cross(c - a)
    }

    /// Area-weighted face plane quadrics, plus penalty planes along region borders and boundaries.
    fn init_quadrics(&mut self) {
        for f in 0..self.faces.len() as u32 {
            let cross = self.face_cross(f);
            let length = cross.length();
            if length <= 0.0 {
                continue;
            }
            let n = cross / length;
            let corners = self.corners(f);
            let d = -n.dot(self.position(corners[0]));
            let q = Quadric::plane(n, d, 0.5 * length);
            for &i in &corners {
                let vertex = &mut self.vertices[i as usize];
                vertex.quadric = vertex.quadric.add(&q);
            }
        }
        let mut star = std::mem::take(&mut self.scratch_star);
        for a in 0..self.vertices.len() as u32 {
            // Interior vertices have no border or boundary edge.
            if self.kind(a) == Kind::Interior {
                continue;
            }
            self.star(a, &mut star);
            for &(b, edge) in &star {
                if b < a && self.kind(b) != Kind::Interior {
                    continue;
                }
                let constrained = match edge.count {
                    1 => true,
                    2 => self.is_region_border(&edge),
                    _ => false,
                };
                if !constrained {
                    continue;
                }
                let (pa, pb) = (self.position(a), self.position(b));
                let along = pb - pa;
                let weight = BORDER_PENALTY * along.length_squared();
                for &f in &edge.faces[..edge.count] {
                    let n = self.face_cross(f).normalize_or_zero();
                    let m = along.cross(n).normalize_or_zero();
                    if m == DVec3::ZERO {
                        continue;
                    }
                    let q = Quadric::plane(m, -m.dot(pa), weight);
                    for v in [a, b] {
                        let vertex = &mut self.vertices[v as usize];
                        vertex.quadric = vertex.quadric.add(&q);
                    }
                }
            }
        }
        self.scratch_star = star;
    }

    fn next_stamp(&mut self) -> u32 {
        if self.stamp >= u32::MAX - 2 {
            self.marks.fill(0);
            self.stamp = 0;
        }
        self.stamp += 2;
        self.stamp
    }

    /// The neighbours of `v` with the faces on each edge, into `out`.
    fn star(&self, v: u32, out: &mut Vec<(u32, EdgeFaces)>) {
        out.clear();
        for &f in self.vertex_faces.get(v) {
            for &w in &self.faces[f as usize].corners {
                if w == v {
                    continue;
                }
                if let Some((_, edge)) = out.iter_mut().find(|(u, _)| *u == w) {
                    edge.add(f);
                } else {
                    out.push((
                        w,
                        EdgeFaces {
                            count: 1,
                            faces: [f, 0],
                        },
                    ));
                }
            }
        }
    }

    fn edge_faces(&self, a: u32, b: u32) -> EdgeFaces {
        let mut edge = EdgeFaces {
            count: 0,
            faces: [0; 2],
        };
        for &f in self.vertex_faces.get(a) {
            let [x, y, z] = self.faces[f as usize].corners;
            if x == b || y == b || z == b {
                edge.add(f);
            }
        }
        edge
    }

    /// Whether the edge has one forbidden and one allowed face.
    fn is_region_border(&self, edge: &EdgeFaces) -> bool {
        edge.count == 2
            && self.faces[edge.faces[0] as usize].forbidden
                != self.faces[edge.faces[1] as usize].forbidden
    }

    fn classify(&mut self, v: u32) -> Kind {
        let faces = self.vertex_faces.get(v);
        if faces.is_empty() {
            return Kind::Locked;
        }
        // Per neighbour w, in `edge_marks[w]`: faces on the edge v–w (bits 0–1, saturating at 3),
        // a forbidden one among them (bit 2), an allowed one (bit 3). Reset to 0 below.
        let mut flags = 0u8;
        for &f in faces {
            let face = &self.faces[f as usize];
            let flag = if face.forbidden { 4 } else { 8 };
            flags |= flag;
            for &w in &face.corners {
                if w != v {
                    let mark = &mut self.edge_marks[w as usize];
                    let count = (*mark & 3).saturating_add(1).min(3);
                    *mark = (*mark & !3) | count | flag;
                }
            }
        }
        let (mut neighbours, mut boundary, mut border, mut non_manifold) = (0, 0, 0, false);
        for &f in faces {
            for &w in &self.faces[f as usize].corners {
                let mark = self.edge_marks[w as usize];
                if w == v || mark == 0 {
                    continue;
                }
                neighbours += 1;
                match mark & 3 {
                    1 => boundary += 1,
                    2 if mark & 12 == 12 => border += 1,
                    2 => {}
                    _ => non_manifold = true,
                }
                self.edge_marks[w as usize] = 0;
            }
        }
        let mixed = flags == 12;
        // A single fan of faces around v: closed (a disc) or open (a half disc).
        let closed_fan = boundary == 0 && neighbours == faces.len();
        let open_fan = boundary == 2 && neighbours == faces.len() + 1;
        if non_manifold {
            Kind::Locked
        } else if closed_fan && !mixed {
            Kind::Interior
        } else if closed_fan && border == 2 {
            Kind::RegionBorder
        } else if open_fan && !mixed {
            Kind::Boundary
        } else {
            Kind::Locked
        }
    }

    /// Plans the collapse of edge `a`–`b`, if the border rules allow one: a vertex may move
    /// freely when interior, only along a region border edge when on a region border, only along
    /// a boundary edge when on a boundary, never when locked. When both may move the result goes
    /// to the quadric's optimum (for border and boundary vertices: the best point of the edge),
    /// else onto the vertex that may not.
    fn plan(&self, a: u32, b: u32) -> Option<Plan> {
        self.plan_edge(a, b, self.edge_faces(a, b))
    }

    /// [`Decimator::plan`] with the edge's faces already known.
    fn plan_edge(&self, a: u32, b: u32, edge: EdgeFaces) -> Option<Plan> {
        if edge.count == 0 || edge.count > 2 {
            return None;
        }
        let border_edge = self.is_region_border(&edge);
        let can_move = |kind: Kind| match kind {
            Kind::Interior => edge.count == 2 && !border_edge,
            Kind::RegionBorder => border_edge,
            Kind::Boundary => edge.count == 1,
            Kind::Locked => false,
        };
        let (va, vb) = (&self.vertices[a as usize], &self.vertices[b as usize]);
        let (pa, pb) = (va.position, vb.position);
        let quadric = va.quadric.add(&vb.quadric);
        let (keep, remove, (position, error)) = match (can_move(va.kind), can_move(vb.kind)) {
            // Two border (or boundary) vertices merge somewhere on their border edge: the free
            // optimum of nearly concurrent penalty planes can lie far off the surface.
            (true, true) if va.kind != Kind::Interior => (a, b, best_on_segment(&quadric, pa, pb)),
            (true, true) => (a, b, best_position(&quadric, pa, pb)),
            (true, false) => (b, a, (pb, quadric.error(pb))),
            (false, true) => (a, b, (pa, quadric.error(pa))),
            (false, false) => return None,
        };
        let length_squared = pa.distance_squared(pb);
        let cost = error.max(0.0) + EDGE_LENGTH_TIE_BREAK * length_squared * length_squared;
        Some(Plan {
            cost,
            keep,
            remove,
            position,
            edge,
        })
    }

    /// The heap entry for a plan, stamped with the current versions.
    fn candidate(&self, plan: &Plan) -> Candidate {
        let cost_bits = if plan.cost.is_nan() {
            u32::MAX
        } else {
            (plan.cost as f32).to_bits() & 0x7fff_ffff
        };
        Candidate {
            key: (u64::from(cost_bits) << 32) | u64::from(plan.keep),
            remove: plan.remove,
            versions: self.packed_versions(plan.keep, plan.remove),
        }
    }

    fn packed_versions(&self, keep: u32, remove: u32) -> u32 {
        (u32::from(self.versions[keep as usize]) << 16) | u32::from(self.versions[remove as usize])
    }

    fn bump_version(&mut self, v: u32) {
        let version = &mut self.versions[v as usize];
        *version = version.wrapping_add(1);
    }

    /// Whether the entry was planned at both vertices' current versions (a vertex's version is
    /// bumped when it dies, so this also rejects dead vertices; a 16-bit wrap-around only costs a
    /// plan that is checked again in full).
    fn is_current(&self, candidate: &Candidate) -> bool {
        self.packed_versions(candidate.keep(), candidate.remove) == candidate.versions
    }

    fn push_edges_of(&mut self, v: u32) {
        let mut star = std::mem::take(&mut self.scratch_star);
        self.star(v, &mut star);
        for &(w, edge) in &star {
            if let Some(plan) = self.plan_edge(v, w, edge) {
                let candidate = self.candidate(&plan);
                self.heap.push(candidate);
            }
        }
        self.scratch_star = star;
    }

    fn push_all_edges(&mut self) {
        let mut entries = std::mem::take(&mut self.heap).into_vec();
        entries.clear();
        let mut star = std::mem::take(&mut self.scratch_star);
        for a in 0..self.vertices.len() as u32 {
            if !self.vertices[a as usize].alive {
                continue;
            }
            self.star(a, &mut star);
            for &(b, edge) in &star {
                if b > a
                    && let Some(plan) = self.plan_edge(a, b, edge)
                {
                    entries.push(self.candidate(&plan));
                }
            }
        }
        self.scratch_star = star;
        self.heap = BinaryHeap::from(entries);
    }

    fn run(&mut self, target: usize) {
        let mut rebuilds = 0;
        let mut collapsed_since_build = 0usize;
        let mut current_after_purge = 0;
        while self.alive_faces > target {
            // Drop stale entries once they dominate (a closed mesh has 1.5 edges per face, so at
            // most that many entries are current), so that the heap stays small and in cache.
            let limit = (3 * self.alive_faces).max(current_after_purge + current_after_purge / 2);
            if self.heap.len() > limit + 1024 {
                let mut heap = std::mem::take(&mut self.heap);
                heap.retain(|c| self.is_current(c));
                current_after_purge = heap.len();
                self.heap = heap;
            }
            let Some(candidate) = self.heap.pop() else {
                if collapsed_since_build == 0 || rebuilds >= MAX_REBUILDS {
                    break;
                }
                rebuilds += 1;
                collapsed_since_build = 0;
                self.push_all_edges();
                continue;
            };
            if !self.is_current(&candidate) {
                continue;
            }
            // Planning is deterministic, so this gives the same plan (with its position) again.
            let (keep, remove) = (candidate.keep(), candidate.remove);
            let Some(plan) = self.plan(keep, remove) else {
                continue;
            };
            if plan.keep == keep && plan.remove == remove && self.try_collapse(&plan) {
                collapsed_since_build += 1;
            }
        }
    }

    /// Checks the collapse against the topology and geometry rules and performs it if it passes.
    fn try_collapse(&mut self, plan: &Plan) -> bool {
        let (keep, remove, edge) = (plan.keep, plan.remove, plan.edge);
        let edge_faces = &edge.faces[..edge.count];
        let mut opposite = [u32::MAX; 2];
        for (slot, &f) in opposite.iter_mut().zip(edge_faces) {
            if let Some(&w) = self.corners(f).iter().find(|&&w| w != keep && w != remove) {
                *slot = w;
            }
        }
        let opposite = &opposite[..edge.count];

        // A border or boundary edge collapse must not swallow a face whose other two edges are on
        // the same border: that would delete an isolated triangle or the tip of a strip.
        if self.is_region_border(&edge) {
            for &c in opposite {
                if self.is_region_border(&self.edge_faces(c, keep))
                    && self.is_region_border(&self.edge_faces(c, remove))
                {
                    return false;
                }
            }
        } else if edge.count == 1 {
            let c = opposite[0];
            if self.edge_faces(c, keep).count == 1 && self.edge_faces(c, remove).count == 1 {
                return false;
            }
        }

        // Link condition: the endpoints share exactly the edge's opposite vertices.
        let stamp = self.next_stamp();
        for &f in self.vertex_faces.get(keep) {
            for &w in &self.faces[f as usize].corners {
                self.marks[w as usize] = stamp;
            }
        }
        let mut shared = 0;
        for &f in self.vertex_faces.get(remove) {
            for &w in &self.faces[f as usize].corners {
                if w != keep && w != remove && self.marks[w as usize] == stamp {
                    self.marks[w as usize] = stamp + 1;
                    shared += 1;
                }
            }
        }
        if shared != edge.count {
            return false;
        }

        // Geometry: no moved face may flip, degenerate or duplicate another face, and no face of
        // the new fan around `keep` may fold onto a neighbour.
        let position = plan.position;
        let keep_moves = position != self.position(keep);
        let mut fan = std::mem::take(&mut self.scratch_fan);
        fan.clear();
        let mut legal = true;
        'faces: for vertex in [remove, keep] {
            let moves = vertex == remove || keep_moves;
            for &f in self.vertex_faces.get(vertex) {
                if edge_faces.contains(&f) {
                    continue;
                }
                let corners = self.corners(f);
                let old = corners.map(|i| self.position(i));
                let old_cross = (old[1] - old[0]).cross(old[2] - old[0]);
                let others = other_two(corners, vertex);
                if !moves {
                    fan.push((old_cross.normalize_or_zero(), others, false));
                    continue;
                }
                let new = corners.map(|i| {
                    if i == keep || i == remove {
                        position
                    } else {
                        self.position(i)
                    }
                });
                let new_cross = (new[1] - new[0]).cross(new[2] - new[0]);
                let new_length = new_cross.length();
                if new_length < MIN_CROSS_LENGTH_M2
                    || new_cross.dot(old_cross) < MIN_NORMAL_COS * new_length * old_cross.length()
                {
                    legal = false;
                    break 'faces;
                }
                fan.push((new_cross / new_length, others, true));
                if vertex == remove && others.iter().all(|i| opposite.contains(i)) {
                    // Both other corners are opposite vertices: keep may already have this face.
                    let [x, y] = others;
                    let duplicate = self.vertex_faces.get(keep).iter().any(|&g| {
                        let s = self.corners(g);
                        s.contains(&x) && s.contains(&y)
                    });
                    if duplicate {
                        legal = false;
                        break 'faces;
                    }
                }
            }
        }
        if legal {
            // Faces sharing an edge at `keep` share one of their other corners.
            'pairs: for (i, &(n, [x, y], moved)) in fan.iter().enumerate() {
                for &(m, [u, w], other_moved) in &fan[i + 1..] {
                    if (moved || other_moved)
                        && (x == u || x == w || y == u || y == w)
                        && n.dot(m) < MIN_FOLD_COS
                    {
                        legal = false;
                        break 'pairs;
                    }
                }
            }
        }
        // Nor onto the face across its edge opposite `keep`. Only checked next to borders and
        // boundaries, where placements are pinned and a closed body could be flattened into a
        // zero-volume pillow; free interior placements follow the surface (and this check, with
        // its cold neighbourhood, would cost a sixth of the run time).
        let pinned = self.kind(keep) != Kind::Interior || self.kind(remove) != Kind::Interior;
        if legal && pinned {
            'across: for &(n, [x, y], moved) in &fan {
                if !moved {
                    continue;
                }
                for &g in self.vertex_faces.get(x) {
                    let c = self.corners(g);
                    if c.contains(&y)
                        && !c.contains(&keep)
                        && !c.contains(&remove)
                        && n.dot(self.face_cross(g).normalize_or_zero()) < MIN_FOLD_COS
                    {
                        legal = false;
                        break 'across;
                    }
                }
            }
        }
        self.scratch_fan = fan;
        if !legal {
            return false;
        }

        self.collapse(keep, remove, position, edge_faces, opposite);
        true
    }

    fn collapse(
        &mut self,
        keep: u32,
        remove: u32,
        position: DVec3,
        edge_faces: &[u32],
        opposite: &[u32],
    ) {
        for &f in edge_faces {
            self.faces[f as usize].alive = false;
            self.alive_faces -= 1;
            for w in self.corners(f) {
                if w == remove {
                    continue;
                }
                self.vertex_faces.remove(w, f);
            }
        }
        for k in 0..self.vertex_faces.get(remove).len() {
            let f = self.vertex_faces.get(remove)[k];
            let face = &mut self.faces[f as usize];
            if !face.alive {
                continue;
            }
            for w in &mut face.corners {
                if *w == remove {
                    *w = keep;
                }
            }
            self.vertex_faces.push(keep, f);
        }
        self.vertex_faces.clear(remove);
        let gone = self.vertices[remove as usize];
        self.vertices[remove as usize].alive = false;
        self.bump_version(remove);
        let kept = &mut self.vertices[keep as usize];
        let both_interior = kept.kind == Kind::Interior && gone.kind == Kind::Interior;
        kept.quadric = kept.quadric.add(&gone.quadric);
        kept.position = position;
        self.bump_version(keep);
        // Interior vertices stay interior (the link condition keeps their fan a closed disc), so
        // only constrained vertices need classifying again.
        if !both_interior {
            self.vertices[keep as usize].kind = self.classify(keep);
        }
        for &c in opposite {
            if self.kind(c) == Kind::Interior {
                continue;
            }
            let kind = self.classify(c);
            if kind != self.kind(c) {
                self.vertices[c as usize].kind = kind;
                self.bump_version(c);
                self.push_edges_of(c);
            }
        }
        self.push_edges_of(keep);
    }

    /// The surviving faces in input order, with input vertex numbering, colours and flags.
    fn into_mesh(self, mesh: &TriangleMesh) -> TriangleMesh {
        let mut positions = mesh.positions().to_vec();
        for (vertex, &origin) in self.vertices.iter().zip(&self.vertex_origin) {
            if vertex.alive {
                positions[origin as usize] = (vertex.position + self.centre).as_vec3();
            }
        }
        let mut faces: Vec<(u32, [u32; 3])> = Vec::with_capacity(self.alive_faces);
        for (face, &origin) in self.faces.iter().zip(&self.face_origin) {
            if !face.alive {
                continue;
            }
            let t = face.corners.map(|i| self.vertex_origin[i as usize]);
            // The mesh constructor's degeneracy test, in f32: a safety net, as collapses already
            // keep faces far above it.
            let [v1, v2, v3] = t.map(|i| positions[i as usize]);
            if (v2 - v1).cross(v3 - v1).length() >= DEGENERATE_CROSS_LENGTH_M2 {
                faces.push((origin, t));
            }
        }
        faces.sort_unstable_by_key(|&(f, _)| f);
        // Another safety net: no two faces on the same three vertices (the first is kept).
        let mut keys: Vec<([u32; 3], u32)> = faces
            .iter()
            .map(|&(f, t)| {
                let mut key = t;
                key.sort_unstable();
                (key, f)
            })
            .collect();
        keys.sort_unstable();
        let mut duplicates: Vec<u32> = keys
            .windows(2)
            .filter(|pair| pair[0].0 == pair[1].0)
            .map(|pair| pair[1].1)
            .collect();
        if !duplicates.is_empty() {
            duplicates.sort_unstable();
            faces.retain(|(f, _)| duplicates.binary_search(f).is_err());
        }
        let triangles = faces.iter().map(|&(_, t)| t).collect();
        let colors = faces
            .iter()
            .map(|&(f, _)| mesh.colors()[f as usize])
            .collect();
        let forbidden = faces
            .iter()
            .map(|&(f, _)| mesh.forbidden()[f as usize])
            .collect();
        TriangleMesh::from_clean_parts(positions, triangles, colors, forbidden)
    }
}

/// Vertex → face lists in one flat buffer (no allocation per vertex, neighbours' lists close in
/// memory). A list that outgrows its slot moves to the end of the buffer with twice the room.
#[derive(Debug, Default)]
struct FaceLists {
    data: Vec<u32>,
    /// Per vertex: (start in `data`, length, capacity).
    slots: Vec<(u32, u32, u32)>,
}

impl FaceLists {
    /// Empty lists with room for `degree` faces each, plus some slack for collapses to merge in.
    fn with_degrees(degree: &[u32]) -> Self {
        let mut slots = Vec::with_capacity(degree.len());
        let mut start = 0u32;
        for &d in degree {
            let capacity = d + 4;
            slots.push((start, 0, capacity));
            start += capacity;
        }
        FaceLists {
            data: vec![0; start as usize],
            slots,
        }
    }

    fn get(&self, v: u32) -> &[u32] {
        let (start, len, _) = self.slots[v as usize];
        &self.data[start as usize..(start + len) as usize]
    }

    fn push(&mut self, v: u32, f: u32) {
        let (mut start, len, mut capacity) = self.slots[v as usize];
        if len == capacity {
            let new_start = self.data.len() as u32;
            capacity = (2 * capacity).max(8);
            self.data
                .extend_from_within(start as usize..(start + len) as usize);
            self.data.resize((new_start + capacity) as usize, 0);
            start = new_start;
        }
        self.data[(start + len) as usize] = f;
        self.slots[v as usize] = (start, len + 1, capacity);
    }

    fn remove(&mut self, v: u32, f: u32) {
        let (start, len, capacity) = self.slots[v as usize];
        let list = &mut self.data[start as usize..(start + len) as usize];
        if let Some(at) = list.iter().position(|&g| g == f) {
            list[at] = list[list.len() - 1];
            self.slots[v as usize] = (start, len - 1, capacity);
        }
    }

    fn clear(&mut self, v: u32) {
        self.slots[v as usize].1 = 0;
    }
}

/// Largest Morton coordinate: 10 bits per axis (a 1024³ grid is plenty for memory locality).
const MORTON_MAX: u32 = (1 << 10) - 1;

/// Spreads the low 21 bits of `v` to every third bit of a u64.
fn spread_bits(v: u32) -> u64 {
    let mut x = u64::from(v) & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// The two corners of `t` other than `v`.
fn other_two(t: [u32; 3], v: u32) -> [u32; 2] {
    if t[0] == v {
        [t[1], t[2]]
    } else if t[1] == v {
        [t[2], t[0]]
    } else {
        [t[0], t[1]]
    }
}

/// The point of segment `a`–`b` with the least error, with its error.
fn best_on_segment(quadric: &Quadric, a: DVec3, b: DVec3) -> (DVec3, f64) {
    // error(a + t·d) = t²·dᵀAd + 2t·(dᵀAa + b·d) + error(a)
    let d = b - a;
    let ad = DVec3::new(
        quadric.xx * d.x + quadric.xy * d.y + quadric.xz * d.z,
        quadric.xy * d.x + quadric.yy * d.y + quadric.yz * d.z,
        quadric.xz * d.x + quadric.yz * d.y + quadric.zz * d.z,
    );
    let curvature = d.dot(ad);
    let slope = a.dot(ad) + quadric.x * d.x + quadric.y * d.y + quadric.z * d.z;
    let t = if curvature > 0.0 {
        (-slope / curvature).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let p = a + t * d;
    (p, quadric.error(p))
}

/// The quadric's minimiser when it is well defined and near the edge, else the best of the
/// endpoints and the midpoint; with its error.
fn best_position(quadric: &Quadric, a: DVec3, b: DVec3) -> (DVec3, f64) {
    let mid = 0.5 * (a + b);
    if let Some(p) = quadric.optimum()
        && p.distance_squared(mid)
            <= MAX_OPTIMUM_DISTANCE_EDGES * MAX_OPTIMUM_DISTANCE_EDGES * a.distance_squared(b)
    {
        return (p, quadric.error(p));
    }
    let mut best = (mid, quadric.error(mid));
    for p in [a, b] {
        let error = quadric.error(p);
        if error < best.1 {
            best = (p, error);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use std::collections::{HashMap, HashSet};

    use glam::Vec3;

    use super::*;
    use crate::mesh::{DEFAULT_MESH_COLOR, FORBIDDEN_COLOR, RawMesh, Rgba, is_forbidden_color};

    const BLUE: Rgba = Rgba::rgb(0.0, 0.0, 1.0);

    /// An icosphere (20 · 4^level faces, counter-clockwise seen from outside).
    fn icosphere(level: u32, centre: Vec3, radius: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let t = (1.0 + 5f32.sqrt()) / 2.0;
        let mut unit: Vec<Vec3> = [
            [-1.0, t, 0.0],
            [1.0, t, 0.0],
            [-1.0, -t, 0.0],
            [1.0, -t, 0.0],
            [0.0, -1.0, t],
            [0.0, 1.0, t],
            [0.0, -1.0, -t],
            [0.0, 1.0, -t],
            [t, 0.0, -1.0],
            [t, 0.0, 1.0],
            [-t, 0.0, -1.0],
            [-t, 0.0, 1.0],
        ]
        .iter()
        .map(|&p| Vec3::from_array(p).normalize())
        .collect();
        let mut triangles: Vec<[u32; 3]> = vec![
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ];
        for _ in 0..level {
            let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
            let mut midpoint = |a: u32, b: u32, unit: &mut Vec<Vec3>| {
                *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                    unit.push((unit[a as usize] + unit[b as usize]).normalize());
                    unit.len() as u32 - 1
                })
            };
            let mut next = Vec::with_capacity(triangles.len() * 4);
            for [a, b, c] in triangles {
                let ab = midpoint(a, b, &mut unit);
                let bc = midpoint(b, c, &mut unit);
                let ca = midpoint(c, a, &mut unit);
                next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
            }
            triangles = next;
        }
        let outward = triangles.iter().all(|t| {
            let [a, b, c] = t.map(|i| unit[i as usize]);
            (b - a).cross(c - a).dot(a + b + c) > 0.0
        });
        assert!(outward, "icosphere faces must be counter-clockwise");
        let positions = unit.iter().map(|&p| centre + radius * p).collect();
        (positions, triangles)
    }

    /// An icosphere whose faces are red where their centroid direction has z > `cap_z` (and blue
    /// where z < `band_z`, grey elsewhere).
    fn painted_sphere(level: u32, centre: Vec3, radius: f32, cap_z: f32, band_z: f32) -> RawMesh {
        let (positions, triangles) = icosphere(level, centre, radius);
        let colors = triangles
            .iter()
            .map(|t| {
                let c = t.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0;
                let z = (c - centre).normalize().z;
                if z > cap_z {
                    FORBIDDEN_COLOR
                } else if z < band_z {
                    BLUE
                } else {
                    DEFAULT_MESH_COLOR
                }
            })
            .collect();
        RawMesh {
            positions,
            triangles,
            colors,
        }
    }

    /// An n × n grid of the unit square in z = 0 (2n² faces, normals +z) with the faces whose
    /// centroid lies in (0.3, 0.7)² painted red.
    fn painted_grid(n: u32) -> RawMesh {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                positions.push(Vec3::new(i as f32 / n as f32, j as f32 / n as f32, 0.0));
            }
        }
        let index = |i: u32, j: u32| j * (n + 1) + i;
        let mut triangles = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (
                    index(i, j),
                    index(i + 1, j),
                    index(i + 1, j + 1),
                    index(i, j + 1),
                );
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
        let colors = triangles
            .iter()
            .map(|t| {
                let c = t.iter().map(|&i| positions[i as usize]).sum::<Vec3>() / 3.0;
                if c.x > 0.3 && c.x < 0.7 && c.y > 0.3 && c.y < 0.7 {
                    FORBIDDEN_COLOR
                } else {
                    DEFAULT_MESH_COLOR
                }
            })
            .collect();
        RawMesh {
            positions,
            triangles,
            colors,
        }
    }

    fn mesh(raw: RawMesh) -> TriangleMesh {
        let (mesh, warnings) = TriangleMesh::from_raw(raw).expect("valid test mesh");
        assert!(warnings.is_empty(), "{warnings:?}");
        mesh
    }

    fn target(mesh: &TriangleMesh, ratio: f32) -> usize {
        (f64::from(ratio) * mesh.face_count() as f64).round() as usize
    }

    /// Valid indices, no degenerate or duplicate faces, flags that match the colours.
    fn assert_valid(mesh: &TriangleMesh) {
        assert!(mesh.face_count() > 0);
        assert_eq!(mesh.colors().len(), mesh.face_count());
        assert_eq!(mesh.forbidden().len(), mesh.face_count());
        let mut seen = HashSet::new();
        for (face, t) in mesh.triangles().iter().enumerate() {
            assert!(t.iter().all(|&i| (i as usize) < mesh.vertex_count()));
            assert!(
                t[0] != t[1] && t[1] != t[2] && t[0] != t[2],
                "face {face} repeats a vertex"
            );
            let [a, b, c] = mesh.face_vertices(face);
            assert!(
                (b - a).cross(c - a).length() >= DEGENERATE_CROSS_LENGTH_M2,
                "face {face} is degenerate"
            );
            let mut key = *t;
            key.sort_unstable();
            assert!(seen.insert(key), "face {face} is a duplicate");
            assert_eq!(
                mesh.forbidden()[face],
                is_forbidden_color(mesh.colors()[face])
            );
        }
    }

    fn edge_face_counts(mesh: &TriangleMesh) -> HashMap<(u32, u32), usize> {
        let mut counts = HashMap::new();
        for t in mesh.triangles() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *counts.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        counts
    }

    fn assert_closed(mesh: &TriangleMesh) {
        for (edge, count) in edge_face_counts(mesh) {
            assert_eq!(count, 2, "edge {edge:?} has {count} faces");
        }
    }

    fn forbidden_area(mesh: &TriangleMesh) -> f64 {
        mesh.areas()
            .iter()
            .zip(mesh.forbidden())
            .filter(|&(_, &f)| f)
            .map(|(&a, _)| f64::from(a))
            .sum()
    }

    fn mean_edge_length(mesh: &TriangleMesh) -> f32 {
        let mut sum = 0.0;
        for face in 0..mesh.face_count() {
            let [a, b, c] = mesh.face_vertices(face);
            sum += a.distance(b) + b.distance(c) + c.distance(a);
        }
        sum / (3 * mesh.face_count()) as f32
    }

    /// Every output face's centroid lies within `tolerance` of an input face centroid of the same
    /// flag: no face was dragged into the other region.
    fn assert_regions_kept(input: &TriangleMesh, output: &TriangleMesh, tolerance: f32) {
        for face in 0..output.face_count() {
            let c = output.centroids()[face];
            let flag = output.forbidden()[face];
            let nearest = input
                .centroids()
                .iter()
                .zip(input.forbidden())
                .filter(|&(_, &f)| f == flag)
                .map(|(&d, _)| d.distance(c))
                .fold(f32::INFINITY, f32::min);
            assert!(
                nearest <= tolerance,
                "output face {face} (forbidden {flag}) at {c} is {nearest} from its region"
            );
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn invalid_ratios_are_rejected() {
        let input = mesh(painted_sphere(1, Vec3::ZERO, 1.0, 0.5, -2.0));
        for ratio in [0.0, -1.0, 1.5, 1.000_001, f32::NAN, f32::INFINITY, -0.0] {
            assert!(
                matches!(
                    decimate(&input, ratio),
                    Err(PreprocessError::InvalidRatio { .. })
                ),
                "ratio {ratio} accepted"
            );
        }
        assert_eq!(
            decimate(&input, 2.0),
            Err(PreprocessError::InvalidRatio { ratio: 2.0 })
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn ratio_one_is_identity() {
        let input = mesh(painted_sphere(3, Vec3::ZERO, 1.0, 0.5, -0.5));
        assert_eq!(decimate(&input, 1.0).expect("ratio 1"), input);
        // A ratio that rounds to every face changes nothing either.
        assert_eq!(decimate(&input, 0.9999).expect("ratio ~1"), input);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn sphere_with_red_cap_keeps_cap_closure_and_orientation() {
        let input = mesh(painted_sphere(4, Vec3::ZERO, 1.0, 0.5, -0.5));
        assert_eq!(input.face_count(), 5120);
        let target = target(&input, 0.1);
        let output = decimate(&input, 0.1).expect("decimate");
        assert_valid(&output);
        assert_closed(&output);
        assert!(
            output.face_count() + 1 >= target && output.face_count() <= target + 2,
            "{} faces for a target of {target}",
            output.face_count()
        );
        // Forbidden faces survive with their flag, and the cap keeps its area.
        assert!(output.forbidden_count() > 0);
        let (before, after) = (forbidden_area(&input), forbidden_area(&output));
        assert!(
            (after - before).abs() <= 0.1 * before,
            "forbidden area {before} → {after}"
        );
        assert_regions_kept(&input, &output, mean_edge_length(&input));
        // The cap stays where it was: every forbidden face above, every other face below, its
        // border (up to one input edge length).
        let edge = mean_edge_length(&input);
        for face in 0..output.face_count() {
            let z = output.centroids()[face].normalize().z;
            if output.forbidden()[face] {
                assert!(z > 0.5 - edge, "forbidden face {face} at z {z}");
            } else {
                assert!(z < 0.5 + edge, "allowed face {face} at z {z}");
            }
        }
        // No face flipped: on a convex body every normal points away from the centre.
        for (n, c) in output.normals().iter().zip(output.centroids()) {
            assert!(n.dot(*c) > 0.0, "face at {c} points inwards");
        }
        let (v0, v1) = (input.signed_volume(), output.signed_volume());
        assert!(
            v1 > 0.0 && (v1 - v0).abs() < 0.05 * v0,
            "volume {v0} → {v1}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn flat_grid_keeps_red_square_and_open_boundary() {
        let input = mesh(painted_grid(40));
        assert_eq!(input.face_count(), 3200);
        let target = target(&input, 0.1);
        let output = decimate(&input, 0.1).expect("decimate");
        assert_valid(&output);
        assert!(
            output.face_count() + 1 >= target && output.face_count() <= target + 2,
            "{} faces for a target of {target}",
            output.face_count()
        );
        for p in output.positions() {
            assert!(p.z.abs() < 1e-6, "vertex {p} left the plane");
        }
        for n in output.normals() {
            assert!(n.z > 0.999, "normal {n} flipped or tilted");
        }
        // The outer square and the red square keep their exact shape.
        assert!(
            (output.total_area() - 1.0).abs() < 1e-4,
            "{}",
            output.total_area()
        );
        assert!(
            (forbidden_area(&output) - 0.16).abs() < 1e-4,
            "{}",
            forbidden_area(&output)
        );
        let inside = |c: Vec3, margin: f32| {
            c.x > 0.3 + margin && c.x < 0.7 - margin && c.y > 0.3 + margin && c.y < 0.7 - margin
        };
        for face in 0..output.face_count() {
            let c = output.centroids()[face];
            if output.forbidden()[face] {
                assert!(inside(c, -1e-5), "forbidden face {face} at {c}");
            } else {
                assert!(!inside(c, 1e-5), "allowed face {face} at {c}");
            }
        }
        // The open boundary is still the outer square: every boundary edge lies on one of its
        // sides, and no edge is shared by more than two faces.
        let on_side = |a: Vec3, b: Vec3| {
            [0.0, 1.0].iter().any(|&s| {
                ((a.x - s).abs() < 1e-6 && (b.x - s).abs() < 1e-6)
                    || ((a.y - s).abs() < 1e-6 && (b.y - s).abs() < 1e-6)
            })
        };
        for ((a, b), count) in edge_face_counts(&output) {
            assert!(count <= 2);
            if count == 1 {
                let (pa, pb) = (
                    output.positions()[a as usize],
                    output.positions()[b as usize],
                );
                assert!(on_side(pa, pb), "boundary edge {pa}–{pb} inside the square");
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn two_bodies_are_decimated_separately() {
        let a = painted_sphere(3, Vec3::new(-3.0, 0.0, 0.0), 1.0, 0.3, -2.0);
        let b = painted_sphere(3, Vec3::new(3.0, 0.0, 0.0), 0.5, 2.0, -0.2);
        let offset = a.positions.len() as u32;
        let raw = RawMesh {
            positions: [a.positions, b.positions].concat(),
            triangles: a
                .triangles
                .iter()
                .copied()
                .chain(b.triangles.iter().map(|t| t.map(|i| i + offset)))
                .collect(),
            colors: [a.colors, b.colors].concat(),
        };
        let input = mesh(raw);
        let target = target(&input, 0.15);
        let output = decimate(&input, 0.15).expect("decimate");
        assert_valid(&output);
        assert_closed(&output);
        assert!(output.face_count() + 1 >= target && output.face_count() <= target + 2);
        let body_volume = |m: &TriangleMesh, left: bool| -> f64 {
            m.triangles()
                .iter()
                .filter(|t| (m.positions()[t[0] as usize].x < 0.0) == left)
                .map(|t| {
                    let [p, q, r] = t.map(|i| m.positions()[i as usize].as_dvec3());
                    p.dot(q.cross(r)) / 6.0
                })
                .sum()
        };
        for left in [true, false] {
            let (v0, v1) = (body_volume(&input, left), body_volume(&output, left));
            assert!(
                v1 > 0.0 && (v1 - v0).abs() < 0.1 * v0,
                "body volume {v0} → {v1}"
            );
        }
        let left_faces = output.centroids().iter().filter(|c| c.x < 0.0).count();
        assert!(left_faces > 20 && output.face_count() - left_faces > 20);
        assert!(output.forbidden_count() > 0);
        assert_regions_kept(&input, &output, mean_edge_length(&input));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn faces_keep_their_colours_and_flags() {
        let input = mesh(painted_sphere(3, Vec3::ZERO, 1.0, 0.6, -0.4));
        let output = decimate(&input, 0.2).expect("decimate");
        assert_valid(&output);
        let palette = [FORBIDDEN_COLOR, BLUE, DEFAULT_MESH_COLOR];
        for (&color, &forbidden) in output.colors().iter().zip(output.forbidden()) {
            assert!(palette.contains(&color));
            assert_eq!(forbidden, color == FORBIDDEN_COLOR);
        }
        assert!(output.colors().contains(&BLUE));
        // Flags given apart from colours are kept as well: a grey mesh with a forbidden cap.
        let (positions, triangles) = icosphere(3, Vec3::ZERO, 1.0);
        let flags: Vec<bool> = triangles
            .iter()
            .map(|t| t.iter().map(|&i| positions[i as usize]).sum::<Vec3>().z > 0.0)
            .collect();
        let colors = vec![DEFAULT_MESH_COLOR; triangles.len()];
        let raw = RawMesh {
            positions,
            triangles,
            colors,
        };
        let (flagged, _) = TriangleMesh::from_raw_with_flags(raw, flags).expect("valid");
        let output = decimate(&flagged, 0.2).expect("decimate");
        assert!(output.forbidden_count() > 0 && output.forbidden_count() < output.face_count());
        assert!(output.colors().iter().all(|&c| c == DEFAULT_MESH_COLOR));
        let (before, after) = (forbidden_area(&flagged), forbidden_area(&output));
        assert!((after - before).abs() <= 0.1 * before, "{before} → {after}");
        assert_regions_kept(&flagged, &output, mean_edge_length(&flagged));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn tiny_meshes_and_tiny_ratios_stay_valid() {
        // The cube: a red face pair, nothing to simplify without changing its shape.
        let cube = mesh(crate::mesh::tests::cube_raw());
        let output = decimate(&cube, 0.01).expect("decimate");
        assert_valid(&output);
        assert_closed(&output);
        assert!(output.face_count() >= 4 && output.forbidden_count() > 0);
        assert!(output.signed_volume() > 0.0);
        // A sphere asked for almost nothing stays a closed body with its red cap.
        let sphere = mesh(painted_sphere(3, Vec3::ZERO, 1.0, 0.5, -2.0));
        let output = decimate(&sphere, 0.001).expect("decimate");
        assert_valid(&output);
        assert_closed(&output);
        assert!(output.forbidden_count() > 0 && output.signed_volume() > 0.0);
        // Pinned collapses onto a cap's border must not flatten the body into a pillow (a case
        // proptest found).
        let sphere = mesh(painted_sphere(
            3,
            Vec3::ZERO,
            0.362_908_2,
            0.212_743_77,
            -2.0,
        ));
        let output = decimate(&sphere, 0.01).expect("decimate");
        assert_valid(&output);
        assert_closed(&output);
        assert!(output.signed_volume() > 0.2 * sphere.signed_volume());
        // A single quad (open, two faces) keeps at least one face.
        let quad = mesh(RawMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            colors: vec![DEFAULT_MESH_COLOR; 2],
        });
        let output = decimate(&quad, 0.1).expect("decimate");
        assert_valid(&output);
        assert!(output.face_count() >= 1);
    }

    /// Property tests (native only: proptest does not run in the browser).
    #[cfg(not(target_arch = "wasm32"))]
    mod properties {
        use proptest::prelude::*;

        use super::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(24))]

            #[test]
            fn decimation_keeps_every_invariant(
                level in 2u32..=3,
                ratio in 0.01f32..=1.0,
                cap_z in -0.9f32..0.9,
                radius in 0.01f32..2.0,
            ) {
                let input = mesh(painted_sphere(level, Vec3::ZERO, radius, cap_z, -2.0));
                let target = target(&input, ratio);
                let output = decimate(&input, ratio).expect("valid ratio");
                prop_assert!(output.face_count() + 1 >= target);
                prop_assert!(output.face_count() <= input.face_count());
                assert_valid(&output);
                assert_closed(&output);
                prop_assert_eq!(output.forbidden_count() > 0, input.forbidden_count() > 0);
                prop_assert_eq!(output.forbidden_count() < output.face_count(),
                    input.forbidden_count() < input.face_count());
                prop_assert!(output.signed_volume() > 0.0);
                let (lo, hi) = output.bounds();
                prop_assert!(lo.cmpge(Vec3::splat(-radius * 1.5)).all());
                prop_assert!(hi.cmple(Vec3::splat(radius * 1.5)).all());
                if ratio >= 0.2 {
                    let (before, after) = (forbidden_area(&input), forbidden_area(&output));
                    prop_assert!((after - before).abs() <= 0.2 * before + 1e-9,
                        "forbidden area {} -> {}", before, after);
                }
            }
        }
    }
}
