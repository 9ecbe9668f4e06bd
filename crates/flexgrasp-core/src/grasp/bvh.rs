//! A flat, cache-friendly bounding volume hierarchy over the mesh's triangles for the grasp
//! search's rays (inward chords, approach checks): nodes in one array in depth-first order (the
//! left child follows its parent), leaves of at most [`LEAF`] triangles stored contiguously with
//! precomputed edges, Möller–Trumbore intersection in f32 (as parry3d's), nearer child first.
//! Several times faster than parry3d's general-purpose ray cast on these queries. Built in
//! O(n log n): nodes of at least [`SAH_MIN_FACES`] faces are split by the binned surface area
//! heuristic (on the built-in objects the search took about a third less time than with median
//! splits), smaller ones and any below [`SAH_DEPTH`] levels at the median. The same hits
//! whatever the tree: the nearest, ties to the smaller face index.

use glam::Vec3;

use crate::mesh::TriangleMesh;

/// Triangles per leaf at most.
const LEAF: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first triangle; inner: index of the right child (the left is the next node).
    start: u32,
    /// Triangles of a leaf; 0 for inner nodes.
    count: u32,
}

#[derive(Debug, Clone, Copy)]
struct Triangle {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    face: u32,
}

/// Which faces a ray may hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Culling {
    /// Every face.
    None,
    /// Only faces the ray leaves the object through (normal along the ray).
    OnlyBackFaces,
}

/// The hierarchy.
#[derive(Debug, Clone)]
pub(crate) struct FlatBvh {
    nodes: Vec<Node>,
    triangles: Vec<Triangle>,
}

impl FlatBvh {
    /// Builds the hierarchy of `mesh`'s faces.
    pub(crate) fn new(mesh: &TriangleMesh) -> Self {
        Self::over_faces(mesh, (0..mesh.face_count() as u32).collect())
    }

    /// Builds the hierarchy of some of `mesh`'s faces (face indices stay `mesh`'s).
    pub(crate) fn over_faces(mesh: &TriangleMesh, mut order: Vec<u32>) -> Self {
        let faces = mesh.face_count();
        order.retain(|&face| (face as usize) < faces);
        let centroids = mesh.centroids();
        let mut nodes = Vec::with_capacity(2 * order.len() / LEAF + 1);
        let all = mesh
            .triangles()
            .iter()
            .enumerate()
            .map(|(face, _)| {
                let [a, b, c] = mesh.face_vertices(face);
                (a.min(b).min(c), a.max(b).max(c))
            })
            .collect::<Vec<_>>();
        if !order.is_empty() {
            build(&mut nodes, &mut order, 0, &all, centroids, 0);
        }
        let triangles = order
            .iter()
            .map(|&face| {
                let [a, b, c] = mesh.face_vertices(face as usize);
                Triangle {
                    v0: a,
                    e1: b - a,
                    e2: c - a,
                    face,
                }
            })
            .collect();
        Self { nodes, triangles }
    }

    /// The nearest face the ray `origin + t direction` (0 ≤ t ≤ `max_t`) hits under `culling`:
    /// (face, t); at equal t the smaller face index.
    pub(crate) fn cast(
        &self,
        origin: Vec3,
        direction: Vec3,
        max_t: f32,
        culling: Culling,
    ) -> Option<(usize, f32)> {
        let inverse = direction.recip();
        let start = origin;
        let mut best: Option<(u32, f32)> = None;
        let mut limit = max_t;
        // Nodes to visit with the ray's entry t into their boxes (each box is tested once, when
        // its parent is visited; a node is skipped when a hit nearer than its entry was found).
        let mut stack = [(0u32, 0f32); 64];
        let mut top = 0usize;
        if let Some(root) = self.nodes.first()
            && let Some(entry) = slab(root, start, inverse, limit)
        {
            stack[0] = (0, entry);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (index, entry) = stack[top];
            // As the slab test's slack: a hit at exactly `limit` may still win by its index.
            if entry > limit * (1.0 + 4.0 * f32::EPSILON) {
                continue;
            }
            let Some(node) = self.nodes.get(index as usize) else {
                continue;
            };
            if node.count > 0 {
                let first = node.start as usize;
                let leaf = self
                    .triangles
                    .get(first..first + node.count as usize)
                    .unwrap_or_default();
                for triangle in leaf {
                    if let Some(t) = intersect(triangle, origin, direction, culling)
                        && t <= limit
                        && best.is_none_or(|(face, b)| t < b || (t == b && triangle.face < face))
                    {
                        best = Some((triangle.face, t));
                        limit = t;
                    }
                }
                continue;
            }
            let (left, right) = (index + 1, node.start);
            let near_left = self
                .nodes
                .get(left as usize)
                .and_then(|n| slab(n, start, inverse, limit));
            let near_right = self
                .nodes
                .get(right as usize)
                .and_then(|n| slab(n, start, inverse, limit));
            // Push the farther first so the nearer is visited first.
            match (near_left, near_right) {
                (Some(l), Some(r)) => {
                    let (first, second) = if l <= r {
                        ((left, l), (right, r))
                    } else {
                        ((right, r), (left, l))
                    };
                    if top + 2 <= stack.len() {
                        stack[top] = second;
                        stack[top + 1] = first;
                        top += 2;
                    }
                }
                (Some(l), None) if top < stack.len() => {
                    stack[top] = (left, l);
                    top += 1;
                }
                (None, Some(r)) if top < stack.len() => {
                    stack[top] = (right, r);
                    top += 1;
                }
                _ => {}
            }
        }
        best.map(|(face, t)| (face as usize, t))
    }
}

impl FlatBvh {
    /// Whether `test` holds for a face in a leaf whose box overlaps the box `min`–`max` (every
    /// face overlapping that box is among them; faces are tested in the hierarchy's order,
    /// stopping at the first `true`).
    pub(crate) fn any_overlapping(
        &self,
        min: Vec3,
        max: Vec3,
        mut test: impl FnMut(usize) -> bool,
    ) -> bool {
        let overlaps = |lo: Vec3, hi: Vec3| lo.cmple(max).all() && hi.cmpge(min).all();
        let mut stack = [0u32; 64];
        let mut top = usize::from(!self.nodes.is_empty());
        while top > 0 {
            top -= 1;
            let index = stack[top];
            let Some(node) = self.nodes.get(index as usize) else {
                continue;
            };
            if !overlaps(node.min, node.max) {
                continue;
            }
            if node.count > 0 {
                let start = node.start as usize;
                let end = start + node.count as usize;
                let leaf = self.triangles.get(start..end).unwrap_or_default();
                if leaf.iter().any(|triangle| test(triangle.face as usize)) {
                    return true;
                }
                continue;
            }
            if top + 2 <= stack.len() {
                stack[top] = node.start;
                stack[top + 1] = index + 1;
                top += 2;
            }
        }
        false
    }
}

/// Builds the subtree of `order` (faces) into `nodes`, returning its index.
fn build(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    offset: usize,
    bounds: &[(Vec3, Vec3)],
    centroids: &[Vec3],
    depth: usize,
) -> usize {
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let (mut cmin, mut cmax) = (min, max);
    for &face in order.iter() {
        let (lo, hi) = bounds[face as usize];
        min = min.min(lo);
        max = max.max(hi);
        let c = centroids[face as usize];
        cmin = cmin.min(c);
        cmax = cmax.max(c);
    }
    let index = nodes.len();
    nodes.push(Node {
        min,
        max,
        start: offset as u32,
        count: order.len() as u32,
    });
    if order.len() <= LEAF {
        return index;
    }
    let middle = if depth < SAH_DEPTH && order.len() >= SAH_MIN_FACES {
        sah_partition(order, centroids, bounds, cmin, cmax)
    } else {
        None
    };
    let middle = middle.unwrap_or_else(|| median_partition(order, centroids, cmin, cmax));
    let (left, right) = order.split_at_mut(middle);
    build(nodes, left, offset, bounds, centroids, depth + 1);
    let right_index = build(nodes, right, offset + middle, bounds, centroids, depth + 1);
    nodes[index].start = right_index as u32;
    nodes[index].count = 0;
    index
}

/// Levels split by the surface area heuristic; deeper ones by the median, so that the depth
/// stays within the traversal stacks (64) whatever the mesh.
const SAH_DEPTH: usize = 24;

/// Nodes of fewer faces are split by the median (binning every face on three axes at every
/// level doubled the build time for little gain near the leaves).
const SAH_MIN_FACES: usize = 48;

/// Bins per axis of the surface area heuristic.
const BINS: usize = 16;

/// Half the surface area of a box (0 when empty).
fn half_area(min: Vec3, max: Vec3) -> f32 {
    let e = (max - min).max(Vec3::ZERO);
    e.x * e.y + e.y * e.z + e.z * e.x
}

/// Splits `order` by the binned surface area heuristic (the split of the centroids' bins, on any
/// axis, with the least sum of child area times child faces): faces of the lower bins first.
/// Returns the number of faces on the lower side, or `None` when every face falls in one bin.
fn sah_partition(
    order: &mut [u32],
    centroids: &[Vec3],
    bounds: &[(Vec3, Vec3)],
    cmin: Vec3,
    cmax: Vec3,
) -> Option<usize> {
    let extent = cmax - cmin;
    if !(extent.max_element() > 0.0 && extent.is_finite()) {
        return None;
    }
    // Per axis (a zero extent puts every face in bin 0, never split).
    let scale = Vec3::select(
        extent.cmpgt(Vec3::ZERO),
        Vec3::splat(BINS as f32) / extent,
        Vec3::ZERO,
    );
    let bins_of = |face: u32| -> [usize; 3] {
        let at = ((centroids[face as usize] - cmin) * scale).max(Vec3::ZERO);
        at.to_array().map(|v| (v as usize).min(BINS - 1))
    };
    let empty = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    let mut counts = [[0usize; BINS]; 3];
    let mut boxes = [[empty; BINS]; 3];
    // One pass over the faces for the three axes.
    for &face in order.iter() {
        let (lo, hi) = bounds[face as usize];
        for (axis, bin) in bins_of(face).into_iter().enumerate() {
            counts[axis][bin] += 1;
            let b = &mut boxes[axis][bin];
            *b = (b.0.min(lo), b.1.max(hi));
        }
    }
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let (counts, boxes) = (&counts[axis], &boxes[axis]);
        // Left sweep: cost of the lower side of each split.
        let mut lower = [(0.0f32, 0usize); BINS];
        let (mut grown, mut count) = (empty, 0usize);
        for split in 1..BINS {
            grown = (
                grown.0.min(boxes[split - 1].0),
                grown.1.max(boxes[split - 1].1),
            );
            count += counts[split - 1];
            lower[split] = (count as f32 * half_area(grown.0, grown.1), count);
        }
        let (mut grown, mut count) = (empty, 0usize);
        for split in (1..BINS).rev() {
            grown = (grown.0.min(boxes[split].0), grown.1.max(boxes[split].1));
            count += counts[split];
            let (lower_cost, below) = lower[split];
            if count == 0 || below == 0 {
                continue;
            }
            let cost = lower_cost + count as f32 * half_area(grown.0, grown.1);
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, split));
            }
        }
    }
    let (_, axis, split) = best?;
    // In-place partition: faces of bins below `split` first.
    let mut middle = 0;
    for i in 0..order.len() {
        if bins_of(order[i])[axis] < split {
            order.swap(i, middle);
            middle += 1;
        }
    }
    (middle > 0 && middle < order.len()).then_some(middle)
}

/// Splits `order` at its median along the centroids' longest axis; returns the lower half's size.
fn median_partition(order: &mut [u32], centroids: &[Vec3], cmin: Vec3, cmax: Vec3) -> usize {
    let extent = cmax - cmin;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let middle = order.len() / 2;
    order.select_nth_unstable_by(middle, |&a, &b| {
        centroids[a as usize][axis]
            .total_cmp(&centroids[b as usize][axis])
            .then(a.cmp(&b))
    });
    middle
}

/// The entry t of the ray into the node's box within `[0, limit]`, if any.
fn slab(node: &Node, origin: Vec3, inverse: Vec3, limit: f32) -> Option<f32> {
    let t1 = (node.min - origin) * inverse;
    let t2 = (node.max - origin) * inverse;
    // NaN (0 × ∞ on a box face) is dropped by min/max.
    let near = t1.min(t2).max_element().max(0.0);
    let far = t1.max(t2).min_element().min(limit);
    (near <= far * (1.0 + 4.0 * f32::EPSILON)).then_some(near)
}

/// Möller–Trumbore: the ray's t at the triangle (t ≥ 0), if it hits under `culling`.
fn intersect(triangle: &Triangle, origin: Vec3, direction: Vec3, culling: Culling) -> Option<f32> {
    if culling == Culling::OnlyBackFaces && triangle.e1.cross(triangle.e2).dot(direction) <= 0.0 {
        return None;
    }
    let p = direction.cross(triangle.e2);
    let det = triangle.e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inverse = 1.0 / det;
    let s = origin - triangle.v0;
    let u = s.dot(p) * inverse;
    // For the inward chords, a sliver of slack on the barycentric bounds so that rays through a
    // shared edge or vertex are not lost between its triangles to rounding (they start at face
    // centres, so symmetric meshes aim exactly at edges).
    let slack = if culling == Culling::OnlyBackFaces {
        1e-6
    } else {
        0.0
    };
    if !(-slack..=1.0 + slack).contains(&u) {
        return None;
    }
    let q = s.cross(triangle.e1);
    let v = direction.dot(q) * inverse;
    if v < -slack || u + v > 1.0 + slack {
        return None;
    }
    let t = triangle.e2.dot(q) * inverse;
    (t >= 0.0).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::BuiltinObject;
    use parry3d::query::{Ray, RayCast, RayCullingMode};
    use parry3d::shape::TriMesh;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn rays_agree_with_parry() {
        for object in [
            BuiltinObject::Cube,
            BuiltinObject::Bottle,
            BuiltinObject::LightBulb,
            BuiltinObject::Flashlight,
            BuiltinObject::Sphere,
        ] {
            let mesh = object.mesh();
            let bvh = FlatBvh::new(&mesh);
            let trimesh = TriMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec())
                .expect("trimesh");
            let mut disagree = 0;
            for face in 0..mesh.face_count() {
                let origin = mesh.centroids()[face];
                let direction = -mesh.normals()[face];
                let ray = Ray::new(origin, direction);
                let theirs = trimesh
                    .cast_local_ray_with_culling(&ray, f32::MAX, RayCullingMode::IgnoreFrontfaces)
                    .map(|hit| (hit.subshape as usize, hit.time_of_impact));
                let ours = bvh.cast(origin, direction, f32::MAX, Culling::OnlyBackFaces);
                match (theirs, ours) {
                    (Some((f, t)), Some((g, u))) => {
                        assert!((t - u).abs() < 1e-5, "{object:?} {face}: {t} vs {u}");
                        if f != g {
                            disagree += 1;
                        }
                    }
                    (None, None) => {}
                    other => panic!("{object:?} {face}: {other:?}"),
                }
                // Unculled, outwards from just outside.
                let start = origin + mesh.normals()[face] * 1e-5;
                let ray = Ray::new(start, -direction);
                let theirs = trimesh.cast_local_ray(&ray, 0.05, false).is_some();
                let ours = bvh.cast(start, -direction, 0.05, Culling::None).is_some();
                assert_eq!(theirs, ours, "{object:?} {face}");
            }
            // Rays through a shared edge hit its faces at equal t: parry's picks either, ours the
            // smaller index (as the exhaustive scan, which `fast_path_agrees_with_the_exhaustive_search` checks).
            assert!(disagree * 5 <= mesh.face_count(), "{object:?}: {disagree}");
        }
    }
}
