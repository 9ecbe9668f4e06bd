//! A flat, cache-friendly bounding volume hierarchy over a mesh's triangles for ray casts and box
//! queries: the grasp search's rays (inward chords, approach checks) and pads, and the paint
//! brush's picks and visibility rays ([`crate::paint`]). Built in O(n log n) as
//! a binary tree — nodes of at least [`SAH_MIN_FACES`] faces split by the binned surface area
//! heuristic, smaller ones and any below [`SAH_DEPTH`] levels at the median — then collapsed into
//! a four-wide tree: each node holds its (up to) four children's boxes side by side, so one
//! SIMD slab test (glam's `Vec4`) tests all four, and each leaf is one block of up to four
//! triangles tested together by Möller–Trumbore in the same lanes. The arithmetic per lane is
//! exactly the scalar test's (same operations in the same order, f32 as parry3d's), so the hits
//! do not depend on the tree, the lane or the order children are visited in: the nearest, ties
//! to the smaller face index. Nearer children are visited first (but by narrow casts, which
//! mostly meet no face and then visit every child met whatever the order); rays that hit only
//! back faces (the inward chords) also skip the
//! children whose cone of face normals is turned away from them ([`NormalCone`]), as the faces
//! around an inward ray's start are; a ray that looks for a face turned along it (an opposite
//! face, [`FlatBvh::cast_within_using`]) first skips every child
//! without a normal near its direction.
//! Against the binary tree with scalar tests it replaced, the two-finger heap of the 100k-face koala took 206 ms instead of 258 ms and the 16k-face mustard
//! bottle's three-finger heap 72 ms instead of 103 ms (`taskset -c 0 flexgrasp bench grasps`,
//! same machine, same candidates); casting in the leaves' order ([`FlatBvh::leaf_rays`]) then took the
//! koala to 153 ms. The build moves each face's box, centroid and index with the partitions
//! (every pass over a node reads memory in order) and partitions without branches; the grasp
//! search reads its rays in leaf order from [`FlatBvh::leaf_rays`]: with both, the koala's
//! two-finger search spends about a fifth less CPU time (perf samples, same output).

use glam::{BVec4A, DVec3, Vec3, Vec3A, Vec4};

use crate::mesh::TriangleMesh;
use crate::workers::{OneThread, Workers, fill_pieces, map_pieces};

/// Triangles per leaf of the binary tree at most (one block of the four-wide tree).
const LEAF: usize = 4;

/// A binary-tree node while building.
#[derive(Debug, Clone, Copy)]
struct BuildNode {
    min: Vec3,
    max: Vec3,
    /// Leaf: first triangle in the build order; inner: index of the right child (the left is
    /// the next node).
    start: u32,
    /// Triangles of a leaf; 0 for inner nodes.
    count: u32,
}

impl BuildNode {
    fn is_leaf(&self) -> bool {
        self.count > 0
    }
}

/// Marks a child slot that is a leaf (the rest of the value is its block's index).
const LEAF_BIT: u32 = 1 << 31;
/// An unused child slot (its box is empty: +∞ on every side, which no ray or box meets).
const EMPTY: u32 = u32::MAX;

/// A four-wide node: its children's boxes and normal cones in SIMD lanes, in three cache lines:
/// the boxes and the children's indices in the first two (all a cast without cones reads), the
/// cones after them.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Node {
    /// Lanes are children: min x, min y, min z, max x, max y, max z.
    bounds: [Vec4; 6],
    /// Per child: an inner node's index, or [`LEAF_BIT`] | block index, or [`EMPTY`].
    child: [u32; 4],
    /// The children's normal cones ([`NormalCone::lanes`]): axis x, y, z and the cosine and sine
    /// of the half angle; every child's [`NormalCone::All`] unless built
    /// [`FlatBvh::with_normal_cones`].
    cones: [Vec4; 5],
}

/// Up to four triangles in SIMD lanes (unused lanes are degenerate: zero edges and normal).
#[derive(Debug, Clone, Copy)]
struct Block {
    /// First vertex, x y z.
    v0: [Vec4; 3],
    /// Second vertex less the first.
    e1: [Vec4; 3],
    /// Third vertex less the first.
    e2: [Vec4; 3],
    /// `e1 × e2` (not normalised).
    normal: [Vec4; 3],
    /// The mesh's face per lane; [`EMPTY`] for unused lanes.
    face: [u32; 4],
}

/// Which faces a ray may hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Culling {
    /// Every face.
    None,
    /// Only faces the ray leaves the object through (normal along the ray).
    OnlyBackFaces,
    /// The same hits as [`Culling::OnlyBackFaces`], for a ray starting on the surface (an inward
    /// chord): the traversal also skips children whose faces all turn away from the ray
    /// ([`NormalCone`]), as those around its start do. For rays from deep inside the cones
    /// rarely cull and only cost.
    OnlyBackFacesFromSurface,
    /// Of those, only faces whose normal is within the ray's angle ([`Ray::narrow_to`]) of
    /// its direction, the cones skipping every child with none (the opposite faces an inward
    /// chord looks for: [`FlatBvh::cast_within_using`]).
    OnlyBackFacesNearlyAlong,
}

impl Culling {
    /// Whether only back faces count.
    fn back_faces_only(self) -> bool {
        matches!(
            self,
            Culling::OnlyBackFaces
                | Culling::OnlyBackFacesFromSurface
                | Culling::OnlyBackFacesNearlyAlong
        )
    }

    /// Whether the traversal reads the normal cones.
    fn uses_cones(self) -> bool {
        matches!(
            self,
            Culling::OnlyBackFacesFromSurface | Culling::OnlyBackFacesNearlyAlong
        )
    }
}

/// The hierarchy.
#[derive(Debug, Clone)]
pub(crate) struct FlatBvh {
    /// Four-wide nodes, the root first (none for no faces).
    nodes: Vec<Node>,
    /// Leaf blocks.
    blocks: Vec<Block>,
    /// With the normal cones, every face's [`LeafRay`] in the leaves' order
    /// (read in that order, the mesh's centroids and normals missed the cache at every face).
    leaf_rays: Vec<LeafRay>,
    /// Entries a traversal stack needs: each four-wide level pushes at most three more than it
    /// pops, so three per level of the tree, and four to spare for the fixed four-entry pushes.
    stack_entries: usize,
}

/// Entries of a traversal stack on the call stack; a tree needing more (more than 20 four-wide
/// levels: the binary tree is at most [`SAH_DEPTH`] + log2(faces) deep) gets one on the heap.
/// Small, because the whole array is zeroed for every ray.
const STACK: usize = 64;

/// The slab tests' relative slack for rounding (a ray grazing a box's edge).
const SLACK: f32 = 1.0 + 4.0 * f32::EPSILON;

/// How far beyond the nearest hit so far (t) a box may start and still be visited: a triangle's
/// computed t can fall below its box's computed entry by more than a few ulps, and a triangle
/// hit at the same t with a smaller face index must still win.
fn beyond(limit: f32) -> f32 {
    limit + limit.abs() * 1e-5 + 1e-7
}

impl FlatBvh {
    /// Builds the hierarchy of `mesh`'s faces, without normal cones (the culled casts then
    /// give the same hits, only without skipping subtrees by their normals).
    pub(crate) fn new(mesh: &TriangleMesh) -> Self {
        Self::build_over(
            mesh,
            (0..mesh.face_count() as u32).collect(),
            false,
            &OneThread,
        )
    }

    /// Builds the hierarchy of `mesh`'s faces with the normal cones that
    /// [`Culling::OnlyBackFacesFromSurface`] and [`FlatBvh::cast_within_using`] skip subtrees by
    /// (the grasp search's; they cost about a tenth of the build), its large subtrees built by
    /// `workers` (the same hierarchy however many threads they have).
    pub(crate) fn with_normal_cones(mesh: &TriangleMesh, workers: &dyn Workers) -> Self {
        Self::build_over(mesh, (0..mesh.face_count() as u32).collect(), true, workers)
    }

    /// Builds the hierarchy of some of `mesh`'s faces (face indices stay `mesh`'s), without
    /// normal cones, as [`FlatBvh::with_normal_cones`] with `workers`.
    pub(crate) fn over_faces(mesh: &TriangleMesh, order: Vec<u32>, workers: &dyn Workers) -> Self {
        Self::build_over(mesh, order, false, workers)
    }

    /// The hierarchy of `order` (faces of `mesh`), with normal cones or not.
    fn build_over(
        mesh: &TriangleMesh,
        mut order: Vec<u32>,
        with_cones: bool,
        workers: &dyn Workers,
    ) -> Self {
        let faces = mesh.face_count();
        order.retain(|&face| (face as usize) < faces);
        let (centroids, normals) = (mesh.centroids(), mesh.normals());
        let mut binary = Vec::with_capacity(2 * order.len() / LEAF + 1);
        // Each face's box, grown by a hair (a millionth of the mesh's size, far below any
        // face's): a ray the triangle test accepts at its rounding limit (through an edge or a
        // vertex, with the inward chords' barycentric slack) then always meets the box too.
        let size = mesh
            .positions()
            .iter()
            .fold(0.0f32, |m, p| m.max(p.abs().max_element()));
        let hair = Vec3::splat(2e-6 * size + f32::MIN_POSITIVE);
        if order.is_empty() {
            return Self::empty();
        }
        let prim = |&face: &u32| {
            let [a, b, c] = mesh.face_vertices(face as usize);
            Prim {
                min: a.min(b).min(c) - hair,
                max: a.max(b).max(c) + hair,
                centroid: centroids[face as usize],
                face,
            }
        };
        let mut prims = map_pieces(workers, &order, GATHER_PIECE, &prim);
        let mut spare = prims.clone();
        build(
            Some(workers),
            &mut binary,
            &mut prims,
            &mut spare,
            0,
            0,
            true,
            &mut Vec::new(),
        );
        drop(spare);
        for (slot, prim) in order.iter_mut().zip(&prims) {
            *slot = prim.face;
        }
        drop(prims);
        // The blocks come in the order of the binary tree's leaves, which is `order`'s.
        let leaf_rays = if with_cones {
            let ray = |&face: &u32| LeafRay {
                face,
                centroid: centroids[face as usize],
                normal: normals[face as usize],
            };
            map_pieces(workers, &order, GATHER_PIECE, &ray)
        } else {
            Vec::new()
        };
        let mut bvh = Self {
            nodes: Vec::with_capacity(binary.len() / 3 + 1),
            blocks: Vec::with_capacity(binary.len() / 2 + 1),
            leaf_rays,
            stack_entries: 0,
        };
        // The faces' vertex indices in `order`, gathered in one tight loop, where the misses of
        // the random order overlap (looked up block by block, each was a miss of its own: 42 % of
        // the koala's collapse samples).
        let triangles = mesh.triangles();
        let corners = map_pieces(workers, &order, GATHER_PIECE, &|&face| {
            triangles[face as usize]
        });
        let leaves = Leaves {
            order: &order,
            corners: &corners,
            positions: mesh.positions(),
        };
        bvh.collapse_using(workers, &binary, 0, &leaves, with_cones, 0);
        // Nodes are numbered in depth-first preorder: a parent before its children.
        let mut levels = vec![1usize; bvh.nodes.len()];
        for (index, node) in bvh.nodes.iter().enumerate() {
            let next = levels[index] + 1;
            for &child in &node.child {
                if child & LEAF_BIT == 0
                    && let Some(level) = levels.get_mut(child as usize)
                {
                    *level = next;
                }
            }
        }
        bvh.stack_entries = 3 * levels.iter().copied().max().unwrap_or(0) + 4;
        bvh
    }

    /// Adds the four-wide node for the binary subtree at `index` (and its subtrees); returns its
    /// index and the normal cone of its faces (with `with_cones`, else [`NormalCone::All`]). Its
    /// children are the binary node's, the largest inner one replaced by its two children while
    /// there is room.
    fn collapse(
        &mut self,
        binary: &[BuildNode],
        index: usize,
        leaves: &Leaves<'_>,
        with_cones: bool,
    ) -> (u32, NormalCone) {
        let (me, kids, count) = self.open_wide(binary, index);
        let mut cones = [NormalCone::All; 4];
        for (lane, &k) in kids[..count].iter().enumerate() {
            let (child, cone) = if binary[k].is_leaf() {
                self.leaf_child(binary[k], leaves, with_cones)
            } else {
                self.collapse(binary, k, leaves, with_cones)
            };
            self.set_lane(me, lane, binary[k], child);
            cones[lane] = cone;
        }
        self.close_wide(me, &cones[..count], with_cones)
    }

    /// [`FlatBvh::collapse`] with the subtrees of the top [`PARALLEL_LEVELS`] four-wide levels
    /// collapsed by `workers`, possibly at once, each into a part of its own appended in order
    /// ([`FlatBvh::append`]): the same nodes and blocks as [`FlatBvh::collapse`].
    fn collapse_using(
        &mut self,
        workers: &dyn Workers,
        binary: &[BuildNode],
        index: usize,
        leaves: &Leaves<'_>,
        with_cones: bool,
        level: usize,
    ) -> (u32, NormalCone) {
        if workers.threads() <= 1
            || level >= PARALLEL_LEVELS
            || subtree_faces(binary, index) < PARALLEL_FACES
        {
            return self.collapse(binary, index, leaves, with_cones);
        }
        let (me, kids, count) = self.open_wide(binary, index);
        let mut parts: Vec<Option<(FlatBvh, NormalCone)>> = (0..count).map(|_| None).collect();
        fill_pieces(workers, &mut parts, 1, &|start, piece| {
            for (at, part) in piece.iter_mut().enumerate() {
                let k = kids[start + at];
                if !binary[k].is_leaf() {
                    let mut sub = FlatBvh::empty();
                    let (_, cone) =
                        sub.collapse_using(workers, binary, k, leaves, with_cones, level + 1);
                    *part = Some((sub, cone));
                }
            }
        });
        let mut cones = [NormalCone::All; 4];
        for (lane, part) in parts.into_iter().enumerate() {
            let k = kids[lane];
            let (child, cone) = match part {
                Some((sub, cone)) => (self.append(sub), cone),
                None => self.leaf_child(binary[k], leaves, with_cones),
            };
            self.set_lane(me, lane, binary[k], child);
            cones[lane] = cone;
        }
        self.close_wide(me, &cones[..count], with_cones)
    }

    /// Pushes an empty four-wide node for the binary subtree at `index`: (its index, its
    /// children's binary indices, how many).
    fn open_wide(&mut self, binary: &[BuildNode], index: usize) -> (usize, [usize; 4], usize) {
        let node = binary[index];
        // The children (binary node indices), at most four, in a fixed array (no allocation).
        let mut kids = [index, node.start as usize, 0, 0];
        let mut count = if node.is_leaf() {
            1
        } else {
            kids[0] = index + 1;
            2
        };
        while count < 4 {
            let widest = kids[..count]
                .iter()
                .enumerate()
                .filter(|&(_, &k)| !binary[k].is_leaf())
                .fold(None::<(usize, f32)>, |best, (slot, &k)| {
                    let area = half_area(binary[k].min.into(), binary[k].max.into());
                    match best {
                        Some((_, a)) if a >= area => best,
                        _ => Some((slot, area)),
                    }
                });
            let Some((slot, _)) = widest else { break };
            let k = kids[slot];
            kids.copy_within(slot + 1..count, slot + 2);
            kids[slot] = k + 1;
            kids[slot + 1] = binary[k].start as usize;
            count += 1;
        }
        let me = self.nodes.len();
        self.nodes.push(Node {
            bounds: [Vec4::INFINITY; 6],
            cones: NormalCone::ALL_LANES,
            child: [EMPTY; 4],
        });
        (me, kids, count)
    }

    /// The block of the binary leaf `kid`, pushed: its child slot value and normal cone.
    fn leaf_child(
        &mut self,
        kid: BuildNode,
        leaves: &Leaves<'_>,
        with_cones: bool,
    ) -> (u32, NormalCone) {
        let first = kid.start as usize;
        let leaf = first..first + kid.count as usize;
        let block = self.push_block(
            &leaves.order[leaf.clone()],
            &leaves.corners[leaf],
            leaves.positions,
        );
        let cone = if with_cones {
            NormalCone::of_block(&self.blocks[block as usize])
        } else {
            NormalCone::All
        };
        (LEAF_BIT | block, cone)
    }

    /// Sets lane `lane` of node `me` to the child `child` with the box of the binary node `kid`.
    fn set_lane(&mut self, me: usize, lane: usize, kid: BuildNode, child: u32) {
        let bounds = &mut self.nodes[me].bounds;
        for axis in 0..3 {
            bounds[axis][lane] = kid.min[axis];
            bounds[axis + 3][lane] = kid.max[axis];
        }
        self.nodes[me].child[lane] = child;
    }

    /// Sets node `me`'s children's normal cones `cones` (with `with_cones`): its index and the
    /// cone of all its faces.
    fn close_wide(
        &mut self,
        me: usize,
        cones: &[NormalCone],
        with_cones: bool,
    ) -> (u32, NormalCone) {
        if !with_cones {
            return (me as u32, NormalCone::All);
        }
        self.nodes[me].cones = NormalCone::lanes(cones);
        (me as u32, NormalCone::merge(cones))
    }

    /// No nodes, no blocks (a part being collapsed).
    fn empty() -> Self {
        Self {
            nodes: Vec::new(),
            blocks: Vec::new(),
            leaf_rays: Vec::new(),
            stack_entries: 0,
        }
    }

    /// Appends the nodes and blocks of `part` (collapsed on its own, its root first), their
    /// indices shifted past this one's: the index of its root here.
    fn append(&mut self, part: FlatBvh) -> u32 {
        let (node_base, block_base) = (self.nodes.len() as u32, self.blocks.len() as u32);
        self.nodes.extend(part.nodes.into_iter().map(|mut node| {
            for child in &mut node.child {
                if *child == EMPTY {
                    continue;
                }
                *child += if *child & LEAF_BIT != 0 {
                    block_base
                } else {
                    node_base
                };
            }
            node
        }));
        self.blocks.extend(part.blocks);
        node_base
    }

    /// Adds the block of `faces` (at most four) with their vertex indices `corners` into
    /// `positions`; returns its index.
    fn push_block(&mut self, faces: &[u32], corners: &[[u32; 3]], positions: &[Vec3]) -> u32 {
        let mut block = Block {
            v0: [Vec4::ZERO; 3],
            e1: [Vec4::ZERO; 3],
            e2: [Vec4::ZERO; 3],
            normal: [Vec4::ZERO; 3],
            face: [EMPTY; 4],
        };
        for (lane, (&face, corners)) in faces.iter().zip(corners).take(4).enumerate() {
            let [a, b, c] = corners.map(|i| positions[i as usize]);
            let (e1, e2) = (b - a, c - a);
            let normal = e1.cross(e2);
            for axis in 0..3 {
                block.v0[axis][lane] = a[axis];
                block.e1[axis][lane] = e1[axis];
                block.e2[axis][lane] = e2[axis];
                block.normal[axis][lane] = normal[axis];
            }
            block.face[lane] = face;
        }
        self.blocks.push(block);
        (self.blocks.len() - 1) as u32
    }

    /// Every face in the hierarchy, in its leaves' order (neighbours in space come together;
    /// the tests' check of [`FlatBvh::leaf_rays`]).
    #[cfg(test)]
    pub(crate) fn faces_in_leaf_order(&self) -> impl Iterator<Item = usize> + '_ {
        self.blocks
            .iter()
            .flat_map(|block| block.face)
            .filter(|&face| face != EMPTY)
            .map(|face| face as usize)
    }

    /// Every face's centroid and normal in the leaves' order (neighbours in space come together;
    /// empty unless built [`FlatBvh::with_normal_cones`]).
    pub(crate) fn leaf_rays(&self) -> &[LeafRay] {
        &self.leaf_rays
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
        self.traverse(&Ray::new(origin, direction), max_t, culling, false)
    }

    /// [`FlatBvh::cast_within_using`] with a stack of its own (the tests').
    #[cfg(test)]
    pub(crate) fn cast_within(
        &self,
        origin: Vec3,
        direction: Vec3,
        angle: NarrowAngle,
        nearest: Culling,
    ) -> Option<(usize, f32)> {
        self.cast_within_using(&mut Vec::new(), origin, direction, angle, nearest)
    }

    /// [`FlatBvh::cast`] with the caller's traversal stack `stack` (grown as needed and kept
    /// between casts: a fresh stack is zeroed for every cast).
    pub(crate) fn cast_using(
        &self,
        stack: &mut Vec<(u32, f32)>,
        origin: Vec3,
        direction: Vec3,
        max_t: f32,
        culling: Culling,
    ) -> Option<(usize, f32)> {
        self.traverse_using(stack, &Ray::new(origin, direction), max_t, culling)
    }

    /// The hit of [`FlatBvh::cast`] under `nearest` ([`Culling::OnlyBackFacesFromSurface`] for an
    /// inward chord from the surface, [`Culling::OnlyBackFaces`] for a ray from inside, as the
    /// three-finger search's from the contacts' centre) whenever its face's normal is within
    /// `angle` of `direction`. Otherwise that hit or `None`: the ray first looks only for faces
    /// within the angle, whose normal cones cull far more of the tree, and only when it finds
    /// one, for the nearest back face up to it. With the caller's traversal stack, as
    /// [`FlatBvh::cast_using`].
    pub(crate) fn cast_within_using(
        &self,
        stack: &mut Vec<(u32, f32)>,
        origin: Vec3,
        direction: Vec3,
        angle: NarrowAngle,
        nearest: Culling,
    ) -> Option<(usize, f32)> {
        // One ray, narrowed for the first pass and widened again for the second (a copy of
        // the whole ray per cast cost more than the two passes' setup).
        let mut ray = Ray::new(origin, direction);
        ray.narrow_to(angle);
        let (_, reach) =
            self.traverse_using(stack, &ray, f32::MAX, Culling::OnlyBackFacesNearlyAlong)?;
        ray.widen();
        self.traverse_using(stack, &ray, reach, nearest)
    }

    /// [`FlatBvh::traverse`] for the nearest hit with the caller's stack.
    fn traverse_using(
        &self,
        stack: &mut Vec<(u32, f32)>,
        ray: &Ray,
        max_t: f32,
        culling: Culling,
    ) -> Option<(usize, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        if stack.len() < self.stack_entries {
            stack.resize(self.stack_entries, (0, 0.0));
        }
        self.walk(ray, max_t, culling, false, stack)
    }

    /// Whether the ray `origin + t direction` (0 ≤ t ≤ `max_t`) hits any face under `culling`
    /// (a shadow ray: stops at the first hit found, not the nearest).
    pub(crate) fn hits_any(
        &self,
        origin: Vec3,
        direction: Vec3,
        max_t: f32,
        culling: Culling,
    ) -> bool {
        self.traverse(&Ray::new(origin, direction), max_t, culling, true)
            .is_some()
    }

    /// [`FlatBvh::cast`], or with `first_hit` any hit (the first found).
    fn traverse(
        &self,
        ray: &Ray,
        max_t: f32,
        culling: Culling,
        first_hit: bool,
    ) -> Option<(usize, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        if self.stack_entries <= STACK {
            let mut stack = [(0u32, 0f32); STACK];
            self.walk(ray, max_t, culling, first_hit, &mut stack)
        } else {
            let mut stack = vec![(0u32, 0f32); self.stack_entries];
            self.walk(ray, max_t, culling, first_hit, &mut stack)
        }
    }

    /// The traversal of [`FlatBvh::traverse`] with a stack of at least
    /// [`FlatBvh::stack_entries`] entries.
    fn walk(
        &self,
        ray: &Ray,
        max_t: f32,
        culling: Culling,
        first_hit: bool,
        stack: &mut [(u32, f32)],
    ) -> Option<(usize, f32)> {
        let mut best: Option<(u32, f32)> = None;
        let mut limit = max_t;
        // How far beyond the nearest hit so far a box may start ([`beyond`]), kept with it.
        let mut reach = beyond(limit);
        // Nodes (or leaf blocks) to visit with the ray's entry t into their boxes (each box is
        // tested with its siblings, when their parent is visited; an entry is skipped when a hit
        // nearer than it was found meanwhile).
        let mut top = 1usize;
        stack[0] = (0, 0.0);
        while top > 0 {
            top -= 1;
            let (child, entry) = stack[top];
            if entry > reach {
                continue;
            }
            if child & LEAF_BIT != 0 {
                if let Some(block) = self.blocks.get((child & !LEAF_BIT) as usize) {
                    ray.hit_block(block, culling, limit, &mut best);
                    if let Some((_, t)) = best {
                        if first_hit {
                            break;
                        }
                        limit = t;
                        reach = beyond(limit);
                    }
                }
                continue;
            }
            let Some(node) = self.nodes.get(child as usize) else {
                continue;
            };
            let (near, mut mask) = ray.enter(node, reach);
            if culling.uses_cones() {
                mask &= ray.may_face_along(&node.cones);
            }
            // A narrow cast mostly meets no face at all (the koala's chords: 93%), and then
            // visits every child met whatever the order: its children go on the stack unsorted.
            if culling == Culling::OnlyBackFacesNearlyAlong {
                if top + 4 <= stack.len() {
                    for lane in 0..4 {
                        if mask & (1 << lane) != 0 {
                            stack[top] = (node.child[lane], near[lane]);
                            top += 1;
                        }
                    }
                }
                continue;
            }
            // The children met, farthest first onto the stack so the nearest is visited first.
            let mut met = [(0u32, 0f32); 4];
            let mut count = 0;
            for lane in 0..4 {
                if mask & (1 << lane) != 0 {
                    let item = (node.child[lane], near[lane]);
                    let mut at = count;
                    while at > 0 && met[at - 1].1 < item.1 {
                        met[at] = met[at - 1];
                        at -= 1;
                    }
                    met[at] = item;
                    count += 1;
                }
            }
            if top + 4 <= stack.len() {
                stack[top] = met[0];
                stack[top + 1] = met[1];
                stack[top + 2] = met[2];
                stack[top + 3] = met[3];
                top += count;
            }
        }
        best.map(|(face, t)| (face as usize, t))
    }

    /// Whether `test` holds for a face in a leaf whose box overlaps the box `min`–`max` (every
    /// face overlapping that box is among them; stops at the first `true`).
    pub(crate) fn any_overlapping(
        &self,
        min: Vec3,
        max: Vec3,
        mut test: impl FnMut(usize) -> bool,
    ) -> bool {
        let (lo, hi) = (
            min.to_array().map(Vec4::splat),
            max.to_array().map(Vec4::splat),
        );
        let mut small = [0u32; STACK];
        let mut large = Vec::new();
        let stack: &mut [u32] = if self.stack_entries <= STACK {
            &mut small
        } else {
            large.resize(self.stack_entries, 0);
            &mut large
        };
        let mut top = usize::from(!self.nodes.is_empty());
        while top > 0 {
            top -= 1;
            let Some(node) = self.nodes.get(stack[top] as usize) else {
                continue;
            };
            let b = &node.bounds;
            let overlap = b[0].cmple(hi[0])
                & b[1].cmple(hi[1])
                & b[2].cmple(hi[2])
                & b[3].cmpge(lo[0])
                & b[4].cmpge(lo[1])
                & b[5].cmpge(lo[2]);
            let mask = overlap.bitmask();
            for lane in 0..4 {
                if mask & (1 << lane) == 0 {
                    continue;
                }
                let child = node.child[lane];
                if child & LEAF_BIT != 0 {
                    let Some(block) = self.blocks.get((child & !LEAF_BIT) as usize) else {
                        continue;
                    };
                    let faces = block.face.iter().filter(|&&face| face != EMPTY);
                    if faces.into_iter().any(|&face| test(face as usize)) {
                        return true;
                    }
                } else if top < stack.len() {
                    stack[top] = child;
                    top += 1;
                }
            }
        }
        false
    }
}

/// A cone of directions holding the unit normals of a subtree's faces, so that a back-face ray
/// can skip subtrees whose faces all face it (an inward ray's start is surrounded by them).
/// Angles are kept as cosine and sine (no inverse trigonometry while building).
#[derive(Debug, Clone, Copy)]
enum NormalCone {
    /// No face that a back-face ray can hit (none, or only degenerate ones).
    Empty,
    /// Every normal within the half angle (cosine `cos`, sine `sin`; below 90° less
    /// [`CONE_MARGIN_RAD`]) of the unit `axis`.
    Within { axis: DVec3, cos: f64, sin: f64 },
    /// Normals too spread for a cone that culls anything (or not finite).
    All,
}

/// Slack on the cones' angles, far above the rounding of the f32 normals and of the lanes' dot
/// products (~1e-6 rad): a cone never culls a face the triangle test would accept.
const CONE_MARGIN_RAD: f64 = 1e-3;

/// The sine of an angle in [0°, 180°] from its cosine.
fn sine_of(cos: f64) -> f64 {
    (1.0 - cos * cos).max(0.0).sqrt()
}

impl NormalCone {
    /// The cone of the block's faces' normals (`e1 × e2`, the normals its culling tests).
    fn of_block(block: &Block) -> Self {
        let mut cones = [NormalCone::Empty; 4];
        for (lane, &face) in block.face.iter().enumerate() {
            if face == EMPTY {
                continue;
            }
            let n = DVec3::new(
                f64::from(block.normal[0][lane]),
                f64::from(block.normal[1][lane]),
                f64::from(block.normal[2][lane]),
            );
            if !n.is_finite() {
                return NormalCone::All;
            }
            // A zero normal is never along a ray (the culled test rejects it).
            if n.length_squared() > 0.0 {
                cones[lane] = NormalCone::Within {
                    axis: n.normalize(),
                    cos: 1.0,
                    sin: 0.0,
                };
            }
        }
        NormalCone::merge_directions(&cones)
    }

    /// [`NormalCone::merge`] of cones that are single directions (half angle 0, as a block's
    /// faces' normals): the same cone, without a square root per cone (the widest is then the
    /// direction of least cosine to the axis).
    fn merge_directions(cones: &[NormalCone; 4]) -> Self {
        debug_assert!(cones.iter().all(|cone| matches!(
            *cone,
            NormalCone::Empty
                | NormalCone::Within {
                    cos: 1.0,
                    sin: 0.0,
                    ..
                }
        )));
        let axis = match NormalCone::mean_axis(cones) {
            Ok(axis) => axis,
            Err(cone) => return cone,
        };
        let mut widest: f64 = 1.0;
        for cone in cones {
            if let NormalCone::Within { axis: inner, .. } = *cone {
                let to_axis = axis.dot(inner).clamp(-1.0, 1.0);
                if to_axis <= 0.0 {
                    return NormalCone::All;
                }
                // cos(a + 0) − sin(a) sin(0) is cos a: to_axis * 1.0 − sine_of(to_axis) * 0.0.
                widest = widest.min(to_axis);
            }
        }
        NormalCone::within(axis, widest)
    }

    /// The unit mean of `cones`' axes, or the merged cone when there is none: empty for no
    /// cones (or only empty ones), every direction when one of them is or the axes cancel.
    fn mean_axis(cones: &[NormalCone]) -> Result<DVec3, NormalCone> {
        let mut sum = DVec3::ZERO;
        let mut any = false;
        for cone in cones {
            match *cone {
                NormalCone::Empty => {}
                NormalCone::All => return Err(NormalCone::All),
                NormalCone::Within { axis, .. } => {
                    sum += axis;
                    any = true;
                }
            }
        }
        if !any {
            return Err(NormalCone::Empty);
        }
        let axis = sum.normalize_or_zero();
        if axis == DVec3::ZERO {
            return Err(NormalCone::All);
        }
        Ok(axis)
    }

    /// A cone holding every one of `cones`: about their axes' mean, as wide as the widest of
    /// them (its angle from that mean plus its own half angle).
    fn merge(cones: &[NormalCone]) -> Self {
        let axis = match NormalCone::mean_axis(cones) {
            Ok(axis) => axis,
            Err(cone) => return cone,
        };
        // The widest: the least cosine of (angle to the axis + half angle); both are below 90°
        // when the sum is within 180°, so cos(a + b) = cos a cos b − sin a sin b.
        let mut widest: f64 = 1.0;
        for cone in cones {
            if let NormalCone::Within {
                axis: inner,
                cos,
                sin,
            } = *cone
            {
                let to_axis = axis.dot(inner).clamp(-1.0, 1.0);
                if to_axis <= 0.0 {
                    return NormalCone::All;
                }
                widest = widest.min(to_axis * cos - sine_of(to_axis) * sin);
            }
        }
        NormalCone::within(axis, widest)
    }

    /// The cone about the unit `axis` with half angle of cosine `widest`: [`NormalCone::All`]
    /// unless the half angle plus the margin stays below 90°.
    fn within(axis: DVec3, widest: f64) -> Self {
        let (cos, sin) = (widest, sine_of(widest));
        let (margin_cos, margin_sin) = (CONE_MARGIN_RAD.cos(), CONE_MARGIN_RAD.sin());
        if widest > 0.0 && cos * margin_cos - sin * margin_sin > 0.0 {
            NormalCone::Within { axis, cos, sin }
        } else {
            NormalCone::All
        }
    }

    /// [`NormalCone::lanes`] of four [`NormalCone::All`] (culling nothing), without computing.
    const ALL_LANES: [Vec4; 5] = [
        Vec4::ZERO,
        Vec4::ZERO,
        Vec4::ZERO,
        Vec4::ZERO,
        Vec4::INFINITY,
    ];

    /// `cones` in lanes (the rest empty): axis x, y, z and the cosine and sine of the half
    /// angle plus the margin. A ray whose faces must be within the angle α of its direction
    /// can skip the cone when the axis is more than that angle plus α from the direction: when
    /// their dot is at most cos · cos α − sin · sin α ([`Ray::may_face_along`]; α = 90° for
    /// every back face). An empty cone has sine −∞ (never met) and one of every direction +∞
    /// (always met), each with cosine 0.
    fn lanes(cones: &[NormalCone]) -> [Vec4; 5] {
        let mut lanes = [
            Vec4::ZERO,
            Vec4::ZERO,
            Vec4::ZERO,
            Vec4::ZERO,
            Vec4::NEG_INFINITY,
        ];
        let (margin_cos, margin_sin) = (CONE_MARGIN_RAD.cos(), CONE_MARGIN_RAD.sin());
        for (lane, cone) in cones.iter().enumerate().take(4) {
            let (axis, cos, sin) = match *cone {
                NormalCone::Empty => (DVec3::ZERO, 0.0, f32::NEG_INFINITY),
                NormalCone::All => (DVec3::ZERO, 0.0, f32::INFINITY),
                NormalCone::Within { axis, cos, sin } => (
                    axis,
                    (cos * margin_cos - sin * margin_sin) as f32,
                    (sin * margin_cos + cos * margin_sin) as f32,
                ),
            };
            lanes[0][lane] = axis.x as f32;
            lanes[1][lane] = axis.y as f32;
            lanes[2][lane] = axis.z as f32;
            lanes[3][lane] = cos;
            lanes[4][lane] = sin;
        }
        lanes
    }
}

/// A ray prepared for the SIMD tests: its components splatted across the lanes.
#[derive(Clone, Copy)]
struct Ray {
    origin: [Vec4; 3],
    direction: [Vec4; 3],
    /// Per axis, 1 / direction (0 where the ray runs parallel to the axis' slabs).
    inverse: [Vec4; 3],
    /// Per axis, whether the direction's component is (practically) zero: then a box is met on
    /// that axis when the origin lies within its slab, boundary included, whatever t (no 0 × ∞).
    parallel: [bool; 3],
    /// Whether any axis is `parallel`.
    any_parallel: bool,
    /// The direction's length in every lane (the cones' limits are for unit directions).
    length: Vec4,
    /// The cosine and sine of the angle from the direction within which a face's normal must
    /// lie, for [`Culling::OnlyBackFacesNearlyAlong`]: 90° (every back face) unless
    /// [`Ray::narrow_to`] narrows it.
    angle_cos: Vec4,
    angle_sin: Vec4,
    /// For the same culling at the leaves: (cos(angle) · length)², with `angle_cos > 0`.
    leaf_cos_squared: Vec4,
}

/// The angle of the narrow casts ([`FlatBvh::cast_within_using`]):
/// its cosine and sine, computed once for all the rays of a search. Widened by
/// [`CONE_MARGIN_RAD`] so that rounding never drops a face within the angle, and at most 90°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NarrowAngle {
    cos: f32,
    sin: f32,
}

impl NarrowAngle {
    /// `angle_rad` (negative counts as 0).
    pub(crate) fn new(angle_rad: f32) -> Self {
        let angle =
            (f64::from(angle_rad).max(0.0) + CONE_MARGIN_RAD).min(std::f64::consts::FRAC_PI_2);
        let (sin, cos) = angle.sin_cos();
        Self {
            cos: cos as f32,
            sin: sin as f32,
        }
    }
}

/// Direction components smaller than this count as zero for the slab tests (crossing a slab
/// would take t > 1e21 for any offset a mesh's f32 coordinates can have).
const PARALLEL: f32 = 1e-30;

impl Ray {
    fn new(origin: Vec3, direction: Vec3) -> Self {
        // A NaN component counts as zero here (the triangle tests reject a NaN ray anyway).
        let parallel = direction
            .to_array()
            .map(|d| d.is_nan() || d.abs() < PARALLEL);
        let inverse = direction.to_array().map(|d| 1.0 / d);
        let inverse = [0, 1, 2].map(|axis| if parallel[axis] { 0.0 } else { inverse[axis] });
        Self {
            origin: origin.to_array().map(Vec4::splat),
            direction: direction.to_array().map(Vec4::splat),
            inverse: inverse.map(Vec4::splat),
            parallel,
            any_parallel: parallel.contains(&true),
            length: Vec4::splat(direction.length()),
            angle_cos: Vec4::ZERO,
            angle_sin: Vec4::ONE,
            leaf_cos_squared: Vec4::ZERO,
        }
    }

    /// Narrows this ray for [`Culling::OnlyBackFacesNearlyAlong`] to faces within `angle` of its
    /// direction.
    fn narrow_to(&mut self, angle: NarrowAngle) {
        let leaf = angle.cos * self.length.x;
        self.angle_cos = Vec4::splat(angle.cos);
        self.angle_sin = Vec4::splat(angle.sin);
        self.leaf_cos_squared = Vec4::splat(leaf * leaf);
    }

    /// Undoes [`Ray::narrow_to`]: every back face (90°), as [`Ray::new`] makes it.
    fn widen(&mut self) {
        self.angle_cos = Vec4::ZERO;
        self.angle_sin = Vec4::ONE;
        self.leaf_cos_squared = Vec4::ZERO;
    }

    /// The entry t into each child's box within `[0, reach]` (`reach` being [`beyond`] the
    /// nearest hit so far) and the mask of children met.
    fn enter(&self, node: &Node, reach: f32) -> (Vec4, u32) {
        let b = &node.bounds;
        let mut near = Vec4::ZERO;
        let mut exit = Vec4::splat(reach);
        if !self.any_parallel {
            // No branch per axis: the nearer of the two slab crossings is the entry (the value
            // the direction's sign would pick, rounding being monotone, but for the sign of a
            // zero, which no comparison sees).
            for axis in 0..3 {
                let (o, inverse) = (self.origin[axis], self.inverse[axis]);
                let (t_lo, t_hi) = ((b[axis] - o) * inverse, (b[axis + 3] - o) * inverse);
                near = near.max(t_lo.min(t_hi));
                exit = exit.min(t_lo.max(t_hi));
            }
            return (near, near.cmple(exit * SLACK).bitmask());
        }
        let mut inside = BVec4A::splat(true);
        for axis in 0..3 {
            let (lo, hi, o) = (b[axis], b[axis + 3], self.origin[axis]);
            if self.parallel[axis] {
                inside &= lo.cmple(o) & hi.cmpge(o);
                continue;
            }
            let inverse = self.inverse[axis];
            let (t_lo, t_hi) = ((lo - o) * inverse, (hi - o) * inverse);
            // Enter through the near side, leave through the far one (by the direction's sign).
            let (enter, leave) = if inverse.x >= 0.0 {
                (t_lo, t_hi)
            } else {
                (t_hi, t_lo)
            };
            near = near.max(enter);
            exit = exit.min(leave);
        }
        (near, (near.cmple(exit * SLACK) & inside).bitmask())
    }

    /// The mask of children (lanes of a node's [`Node::cones`]) that may hold a face whose
    /// normal is along the ray: those whose cone of normals is not entirely turned away from it.
    fn may_face_along(&self, cones: &[Vec4; 5]) -> u32 {
        let [dx, dy, dz] = self.direction;
        let along = cones[0] * dx + cones[1] * dy + cones[2] * dz;
        // cos(half angle + ray's angle), for a unit direction: scaled by the ray's length (an
        // infinite or NaN length, or a NaN limit, culls nothing).
        let limit = cones[3] * self.angle_cos - cones[4] * self.angle_sin;
        (!along.cmple(limit * self.length)).bitmask()
    }

    /// Möller–Trumbore on the block's triangles; updates `best` (face, t) with a hit within
    /// `limit` that is nearer, or as near with a smaller face index.
    fn hit_block(
        &self,
        block: &Block,
        culling: Culling,
        limit: f32,
        best: &mut Option<(u32, f32)>,
    ) {
        let [dx, dy, dz] = self.direction;
        // Back faces only: the lanes whose normal is along the ray, and none of the rest of the
        // test when there are none (near an inward ray's origin most faces face it).
        let facing = if culling.back_faces_only() {
            let [nx, ny, nz] = block.normal;
            let along = nx * dx + ny * dy + nz * dz;
            let mut facing = !along.cmple(Vec4::ZERO);
            if culling == Culling::OnlyBackFacesNearlyAlong {
                // along ≥ cos(angle) |n| |d|, squared (along is positive).
                let squared = nx * nx + ny * ny + nz * nz;
                facing &= (along * along).cmpge(squared * self.leaf_cos_squared);
            }
            if facing.bitmask() == 0 {
                return;
            }
            facing
        } else {
            BVec4A::splat(true)
        };
        let [e1x, e1y, e1z] = block.e1;
        let [e2x, e2y, e2z] = block.e2;
        // p = d × e2
        let px = dy * e2z - e2y * dz;
        let py = dz * e2x - e2z * dx;
        let pz = dx * e2y - e2x * dy;
        let det = e1x * px + e1y * py + e1z * pz;
        let inverse = Vec4::ONE / det;
        let sx = self.origin[0] - block.v0[0];
        let sy = self.origin[1] - block.v0[1];
        let sz = self.origin[2] - block.v0[2];
        let u = (sx * px + sy * py + sz * pz) * inverse;
        // q = s × e1
        let qx = sy * e1z - e1y * sz;
        let qy = sz * e1x - e1z * sx;
        let qz = sx * e1y - e1x * sy;
        let v = (dx * qx + dy * qy + dz * qz) * inverse;
        let t = (e2x * qx + e2y * qy + e2z * qz) * inverse;
        // For the inward chords, a sliver of slack on the barycentric bounds so that rays through
        // a shared edge or vertex are not lost between its triangles to rounding (they start at
        // face centres, so symmetric meshes aim exactly at edges).
        let slack = Vec4::splat(if culling.back_faces_only() { 1e-6 } else { 0.0 });
        let hit: BVec4A = det.cmpne(Vec4::ZERO)
            & det.abs().cmplt(Vec4::INFINITY)
            & u.cmpge(-slack)
            & u.cmple(Vec4::ONE + slack)
            & !v.cmplt(-slack)
            & !(u + v).cmpgt(Vec4::ONE + slack)
            & t.cmpge(Vec4::ZERO)
            & t.cmple(Vec4::splat(limit))
            & facing;
        let mask = hit.bitmask();
        if mask == 0 {
            return;
        }
        for lane in 0..4 {
            if mask & (1 << lane) == 0 {
                continue;
            }
            let (face, t) = (block.face[lane], t[lane]);
            if best.is_none_or(|(f, b)| t < b || (t == b && face < f)) {
                *best = Some((face, t));
            }
        }
    }
}

/// A face while building: its box (grown by the hair), centroid and index, moved with the
/// partitions so that every pass over a node's faces reads memory in order (looking them up by
/// face index took the koala's build most of its time in cache misses). Unaligned, 40 bytes: the
/// top levels stream every face through the cache, twice a level.
#[derive(Debug, Clone, Copy, Default)]
struct Prim {
    min: Vec3,
    max: Vec3,
    centroid: Vec3,
    face: u32,
}

/// The faces of the binary tree's leaves, for the collapse: their indices in the leaves' order,
/// their vertex indices in the same order, and the mesh's vertices.
struct Leaves<'a> {
    order: &'a [u32],
    corners: &'a [[u32; 3]],
    positions: &'a [Vec3],
}

/// Faces gathered per piece of work at least (each a few loads). Smaller in tests, so that
/// their meshes of a few thousand faces are split as a large one is.
#[cfg(not(test))]
const GATHER_PIECE: usize = 8192;
#[cfg(test)]
const GATHER_PIECE: usize = 512;

/// Four-wide levels whose subtrees are collapsed at once (up to 4² = 16 pieces, for balance).
const PARALLEL_LEVELS: usize = 2;

/// A face's inward chord: where it starts (the face's centroid) and the face's outward unit
/// normal (the mesh's values, bit for bit).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct LeafRay {
    /// The face.
    pub(crate) face: u32,
    /// Its centroid.
    pub(crate) centroid: Vec3,
    /// Its unit normal.
    pub(crate) normal: Vec3,
}

/// Nodes of fewer faces are built on one thread (their subtrees take too little for a second).
/// Smaller in tests, as [`GATHER_PIECE`].
#[cfg(not(test))]
const PARALLEL_FACES: usize = 8192;
#[cfg(test)]
const PARALLEL_FACES: usize = 512;

/// Builds the subtree of the faces `from` into `nodes`, returning its index. Each split moves
/// the faces from `from` into `to` (the same range of the other buffer), where the children find
/// them: the buffers take turns, `in_first` saying whether `from` is the first one, into which
/// every leaf's faces are finally copied (if they are not there): the leaves' order. With
/// `workers` of more than one thread, a node of [`PARALLEL_FACES`] or more has its two subtrees
/// built by them, possibly at once: the right one into a buffer of its own, appended after the
/// left one (its inner nodes' indices shifted), which gives the same `nodes`.
#[allow(clippy::too_many_arguments)]
fn build(
    workers: Option<&dyn Workers>,
    nodes: &mut Vec<BuildNode>,
    from: &mut [Prim],
    to: &mut [Prim],
    offset: usize,
    depth: usize,
    in_first: bool,
    keys: &mut Vec<u64>,
) -> usize {
    // Once a node is too small to split, so are all below it: they get `None`.
    let workers = workers.filter(|w| w.threads() > 1 && from.len() >= PARALLEL_FACES);
    let (mut min, mut max) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    let (mut cmin, mut cmax) = (min, max);
    for prim in from.iter() {
        min = min.min(prim.min.into());
        max = max.max(prim.max.into());
        let centroid = Vec3A::from(prim.centroid);
        cmin = cmin.min(centroid);
        cmax = cmax.max(centroid);
    }
    let index = nodes.len();
    nodes.push(BuildNode {
        min: min.into(),
        max: max.into(),
        start: offset as u32,
        count: from.len() as u32,
    });
    if from.len() <= LEAF {
        if !in_first {
            // At most four: element by element (a memcpy call cost more for so few).
            for (slot, prim) in to.iter_mut().zip(from.iter()) {
                *slot = *prim;
            }
        }
        return index;
    }
    let middle = if depth < SAH_DEPTH && from.len() >= SAH_MIN_FACES {
        sah_partition(from, to, cmin, cmax)
    } else {
        None
    };
    let middle = middle.unwrap_or_else(|| median_partition(from, to, cmin, cmax, keys));
    let (to_left, to_right) = to.split_at_mut(middle);
    let (from_left, from_right) = from.split_at_mut(middle);
    let (left_offset, right_offset, depth) = (offset, offset + middle, depth + 1);
    let right_index = match workers {
        None => {
            build(
                None,
                nodes,
                to_left,
                from_left,
                left_offset,
                depth,
                !in_first,
                keys,
            );
            build(
                None,
                nodes,
                to_right,
                from_right,
                right_offset,
                depth,
                !in_first,
                keys,
            )
        }
        Some(workers) => {
            let (mut right, mut right_keys) = (Vec::new(), Vec::new());
            workers.join(
                &mut || {
                    let (from, to) = (&mut *to_left, &mut *from_left);
                    build(
                        Some(workers),
                        nodes,
                        from,
                        to,
                        left_offset,
                        depth,
                        !in_first,
                        keys,
                    );
                },
                &mut || {
                    let (from, to) = (&mut *to_right, &mut *from_right);
                    let right_keys = &mut right_keys;
                    let (at, flip) = (right_offset, !in_first);
                    build(
                        Some(workers),
                        &mut right,
                        from,
                        to,
                        at,
                        depth,
                        flip,
                        right_keys,
                    );
                },
            );
            let base = nodes.len();
            nodes.extend(right.into_iter().map(|mut node| {
                if !node.is_leaf() {
                    node.start += base as u32;
                }
                node
            }));
            base
        }
    };
    nodes[index].start = right_index as u32;
    nodes[index].count = 0;
    index
}

/// How many faces the binary subtree at `index` holds (its leaves' faces are consecutive: from
/// its leftmost leaf's first to its rightmost leaf's last).
fn subtree_faces(binary: &[BuildNode], index: usize) -> usize {
    let (mut first, mut last) = (index, index);
    while !binary[first].is_leaf() {
        first += 1;
    }
    while !binary[last].is_leaf() {
        last = binary[last].start as usize;
    }
    (binary[last].start + binary[last].count - binary[first].start) as usize
}

/// Levels split by the surface area heuristic; deeper ones by the median, so that the depth
/// stays well within the traversal stacks ([`STACK`]) whatever the mesh.
const SAH_DEPTH: usize = 24;

/// Nodes of fewer faces are split by the median (binning every face on three axes at every
/// level doubled the build time for little gain near the leaves).
const SAH_MIN_FACES: usize = 48;

/// Faces binned per split, about, at most: larger nodes bin every k-th face.
const SAH_SAMPLE: usize = 256;

/// Bins per axis of the surface area heuristic.
const BINS: usize = 16;

/// Half the surface area of a box (0 when empty).
fn half_area(min: Vec3A, max: Vec3A) -> f32 {
    let e = (max - min).max(Vec3A::ZERO);
    e.x * e.y + e.y * e.z + e.z * e.x
}

/// Splits `order` by the binned surface area heuristic (the split of the centroids' bins, on any
/// axis, with the least sum of child area times child faces): faces of the lower bins first.
/// Returns the number of faces on the lower side, or `None` when every face falls in one bin.
/// The faces are copied from `order` to `to` (as long) in their new order.
#[inline(never)]
fn sah_partition(order: &[Prim], to: &mut [Prim], cmin: Vec3A, cmax: Vec3A) -> Option<usize> {
    let extent = cmax - cmin;
    if !(extent.max_element() > 0.0 && extent.is_finite()) {
        return None;
    }
    // Per axis (a zero extent puts every face in bin 0, never split).
    let scale = Vec3A::select(
        extent.cmpgt(Vec3A::ZERO),
        Vec3A::splat(BINS as f32) / extent,
        Vec3A::ZERO,
    );
    // Saturating conversions: below 0 (rounding) gives bin 0.
    let last = glam::UVec3::splat(BINS as u32 - 1);
    let bins_of = |centroid: Vec3| -> [usize; 3] {
        let at = ((Vec3A::from(centroid) - cmin) * scale)
            .as_uvec3()
            .min(last);
        [at.x as usize, at.y as usize, at.z as usize]
    };
    let empty = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    let mut counts = [[0usize; BINS]; 3];
    let mut boxes = [[empty; BINS]; 3];
    // One pass over the faces for the three axes; a large node bins an even sample of them
    // (about SAH_SAMPLE faces: where the cost is least moves little, the binning costs far less;
    // the koala's build 46 -> 39 ms with the same rays' cost; 1024 -> 256 faces took another 6%
    // of the koala's build, with the two- and three-finger searches' rays as costly as before).
    let stride = (order.len() / SAH_SAMPLE).max(1);
    for prim in order.iter().step_by(stride) {
        let (lo, hi) = (Vec3A::from(prim.min), Vec3A::from(prim.max));
        for (axis, bin) in bins_of(prim.centroid).into_iter().enumerate() {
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
    // Partition into `to`: faces of bins below `split` first, in their order, the others after
    // them in reverse. A face's bin on `axis` is below `split` exactly when its scaled offset is
    // below `split` (truncation; a NaN offset is bin 0, as in `bins_of`): one float comparison
    // per face. Branch-free, as the comparison goes either way about half the time and
    // mispredictions were most of the cost: each face goes to the slot its side names (picked
    // by a mask, not a branch), and only that side's cursor moves on.
    let (low, factor, below) = (cmin[axis], scale[axis], split as f32);
    let (mut front, mut back) = (0usize, order.len());
    for prim in order {
        let at = (prim.centroid[axis] - low) * factor;
        // A SIMD comparison's mask, as LLVM turns a plain one back into a branch.
        let above = (Vec4::splat(at).cmpge(Vec4::splat(below)).bitmask() & 1) as usize;
        // front < back: the faces placed so far fill 0..front and back..len.
        let slot = front ^ ((front ^ (back - 1)) & above.wrapping_neg());
        to[slot] = *prim;
        front += 1 - above;
        back -= above;
    }
    // Sampled bins on both sides hold real faces, so neither side is empty; were one, the
    // median split would overwrite `to` from `order`, which is as it was.
    (front > 0 && front < order.len()).then_some(front)
}

/// Splits `order` at its median along the centroids' longest axis into `to` (as long); returns
/// the lower half's size. Faces are ordered by their centroid on that axis, ties by their place
/// in `order`, as one integer key (the f32's bits mapped to an order-preserving u32, above the
/// place): the selection then compares plain integers in a buffer, and the faces are gathered in
/// the keys' order.
fn median_partition(
    order: &[Prim],
    to: &mut [Prim],
    cmin: Vec3A,
    cmax: Vec3A,
    keys: &mut Vec<u64>,
) -> usize {
    let extent = cmax - cmin;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    keys.clear();
    keys.extend(order.iter().enumerate().map(|(at, prim)| {
        let bits = prim.centroid[axis].to_bits();
        // total_cmp's order: negative values reversed below the positive ones.
        let ordered = if bits >> 31 == 1 {
            !bits
        } else {
            bits | 1 << 31
        };
        u64::from(ordered) << 32 | at as u64
    }));
    let middle = order.len() / 2;
    keys.select_nth_unstable(middle);
    for (slot, &key) in to.iter_mut().zip(keys.iter()) {
        *slot = order[key as u32 as usize];
    }
    middle
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::shapes::BuiltinObject;
    use parry3d::query::{Ray, RayCast, RayCullingMode};
    use parry3d::shape::TriMesh;

    /// A mesh large enough for the builds' and the searches' pieces (with the test sizes of
    /// [`PARALLEL_FACES`] and [`GATHER_PIECE`]): the flashlight (with its red button) subdivided
    /// once.
    pub(crate) fn large_mesh() -> TriangleMesh {
        let mesh = crate::mesh::subdivide::subdivide(&BuiltinObject::Flashlight.mesh(), 1, 1 << 20)
            .expect("subdivided");
        assert!(
            mesh.face_count() > 4 * PARALLEL_FACES,
            "{}",
            mesh.face_count()
        );
        assert!(
            mesh.face_count() > 2 * GATHER_PIECE,
            "{}",
            mesh.face_count()
        );
        assert!(mesh.forbidden_count() > 0);
        mesh
    }

    /// Built in pieces (by workers claiming four threads, running the pieces in another order),
    /// the hierarchy is the one built whole, bit for bit.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_hierarchy_built_in_pieces_is_the_one_built_whole() {
        let mesh = large_mesh();
        let workers = crate::workers::PretendThreads::default();
        let whole = FlatBvh::with_normal_cones(&mesh, &OneThread);
        let pieces = FlatBvh::with_normal_cones(&mesh, &workers);
        assert!(workers.joins.load(std::sync::atomic::Ordering::Relaxed) > 8);
        assert!(whole.nodes.len() > 100 && whole.leaf_rays.len() == mesh.face_count());
        // Debug prints every float in full (round-trip) precision.
        assert_eq!(format!("{whole:?}"), format!("{pieces:?}"));
        let some: Vec<u32> = (0..mesh.face_count() as u32).step_by(2).collect();
        let whole = FlatBvh::over_faces(&mesh, some.clone(), &OneThread);
        let pieces = FlatBvh::over_faces(&mesh, some, &workers);
        assert_eq!(format!("{whole:?}"), format!("{pieces:?}"));
    }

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
            let bvh = FlatBvh::with_normal_cones(&mesh, &OneThread);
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
                let ours = bvh.cast(
                    origin,
                    direction,
                    f32::MAX,
                    Culling::OnlyBackFacesFromSurface,
                );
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

    /// The scalar Möller–Trumbore the lanes mirror (the tests' reference).
    fn intersect(
        [a, b, c]: [Vec3; 3],
        origin: Vec3,
        direction: Vec3,
        culling: Culling,
    ) -> Option<f32> {
        let (e1, e2) = (b - a, c - a);
        if culling.back_faces_only() && e1.cross(e2).dot(direction) <= 0.0 {
            return None;
        }
        let p = direction.cross(e2);
        let det = e1.dot(p);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inverse = 1.0 / det;
        let s = origin - a;
        let u = s.dot(p) * inverse;
        let slack = if culling.back_faces_only() { 1e-6 } else { 0.0 };
        if !(-slack..=1.0 + slack).contains(&u) {
            return None;
        }
        let q = s.cross(e1);
        let v = direction.dot(q) * inverse;
        if v < -slack || u + v > 1.0 + slack {
            return None;
        }
        let t = e2.dot(q) * inverse;
        (t >= 0.0).then_some(t)
    }

    /// The nearest hit by testing every face of `faces` (ties to the smaller index).
    fn scan(
        mesh: &TriangleMesh,
        faces: &[u32],
        origin: Vec3,
        direction: Vec3,
        max_t: f32,
        culling: Culling,
    ) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f32)> = None;
        for &face in faces {
            let face = face as usize;
            if let Some(t) = intersect(mesh.face_vertices(face), origin, direction, culling)
                && t <= max_t
                && best.is_none_or(|(f, b)| t < b || (t == b && face < f))
            {
                best = Some((face, t));
            }
        }
        best
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn hits_equal_a_scan_of_every_face_bit_for_bit_and_shadow_rays_agree() {
        // The thesis's objects (at most 816 faces: the scans here are quadratic).
        for object in BuiltinObject::THESIS {
            let mesh = object.mesh();
            let all: Vec<u32> = (0..mesh.face_count() as u32).collect();
            // Every other face, so that blocks and boxes differ from the whole mesh's.
            let some: Vec<u32> = all.iter().copied().filter(|f| f % 2 == 0).collect();
            // Few faces (a root leaf, a root with leaves), and one face a hundred times (every
            // centroid equal: the surface area split finds no bins and the median splits).
            let few: Vec<Vec<u32>> = [1, 2, 5, 9].map(|n| (0..n).collect()).into();
            let same = vec![3u32; 100];
            let mut sets = vec![(&all, true), (&all, false), (&some, true), (&some, false)];
            sets.extend(few.iter().map(|f| (f, true)));
            sets.push((&same, true));
            sets.push((&same, false));
            // With and without the normal cones (the same hits).
            for (faces, cones) in sets {
                let bvh = FlatBvh::build_over(&mesh, faces.clone(), cones, &OneThread);
                let mut rays = Vec::new();
                for face in (0..mesh.face_count()).step_by(2) {
                    let (centroid, normal) = (mesh.centroids()[face], mesh.normals()[face]);
                    rays.push((centroid, -normal, f32::MAX, Culling::OnlyBackFaces));
                    rays.push((
                        centroid,
                        -normal,
                        f32::MAX,
                        Culling::OnlyBackFacesFromSurface,
                    ));
                    // Not of unit length: the cones' limits scale with the direction.
                    let long = -normal * (0.25 + (face % 5) as f32);
                    rays.push((centroid, long, f32::MAX, Culling::OnlyBackFacesFromSurface));
                    rays.push((centroid + normal * 1e-5, normal, 0.05, Culling::None));
                    // Skew rays from the centroid through the object (a fixed spread).
                    let skew = Vec3::new(0.3, -0.2, 0.1) * (face % 7) as f32;
                    rays.push((centroid, (skew - normal).normalize(), 1.0, Culling::None));
                }
                // Axis-aligned rays along the mesh's middle planes (zero direction components).
                for axis in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
                    rays.push((-axis, axis, f32::MAX, Culling::None));
                    rays.push((Vec3::ZERO, axis, f32::MAX, Culling::OnlyBackFaces));
                    rays.push((
                        Vec3::ZERO,
                        axis,
                        f32::MAX,
                        Culling::OnlyBackFacesFromSurface,
                    ));
                }
                for (origin, direction, max_t, culling) in rays {
                    let ours = bvh.cast(origin, direction, max_t, culling);
                    let theirs = scan(&mesh, faces, origin, direction, max_t, culling);
                    assert_eq!(
                        ours.map(|(f, t)| (f, t.to_bits())),
                        theirs.map(|(f, t)| (f, t.to_bits())),
                        "{object:?}: ray from {origin} along {direction} ({culling:?}, cones {cones})"
                    );
                    assert_eq!(
                        bvh.hits_any(origin, direction, max_t, culling),
                        theirs.is_some(),
                        "{object:?}: shadow ray from {origin} along {direction} ({culling:?}, cones {cones})"
                    );
                }
            }
        }
    }

    /// An opposite cast (from the surface, and from inside) gives the nearest back face whenever
    /// that face is within its angle, and otherwise that face or nothing; it does narrow (some
    /// rays whose nearest back face is not within the angle find nothing).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn opposite_casts_find_the_nearest_back_face_when_it_is_opposite() {
        let (mut narrowed, mut narrowed_inside) = (0, 0);
        for object in BuiltinObject::THESIS {
            let mesh = object.mesh();
            let bvh = FlatBvh::with_normal_cones(&mesh, &OneThread);
            for face in 0..mesh.face_count() {
                let (origin, normal) = (mesh.centroids()[face], mesh.normals()[face]);
                // Straight in, and tilted (then fewer faces are within the angle).
                let tilt = Vec3::new(0.05, -0.1, 0.15) * (face % 4) as f32;
                let scale = 0.5 + (face % 3) as f32;
                let direction = (tilt - normal) * scale;
                for angle_deg in [1.0f32, 8.0, 16.0, 45.0, 90.0] {
                    let angle = angle_deg.to_radians();
                    let nearest = bvh.cast(
                        origin,
                        direction,
                        f32::MAX,
                        Culling::OnlyBackFacesFromSurface,
                    );
                    let opposite = bvh.cast_within(
                        origin,
                        direction,
                        NarrowAngle::new(angle),
                        Culling::OnlyBackFacesFromSurface,
                    );
                    let bits = |hit: Option<(usize, f32)>| hit.map(|(f, t)| (f, t.to_bits()));
                    let within = nearest.is_some_and(|(other, _)| {
                        let n = mesh.normals()[other].as_dvec3().normalize();
                        let d = direction.as_dvec3().normalize();
                        n.dot(d) >= f64::from(angle).cos()
                    });
                    let context = format!("{object:?} face {face} at {angle_deg}°");
                    // Within the angle it must find the nearest; otherwise it may find nothing.
                    if within || opposite.is_some() {
                        assert_eq!(bits(opposite), bits(nearest), "{context}");
                    } else if nearest.is_some() {
                        narrowed += 1;
                    }
                    // From inside (halfway along the chord), across the object, as the
                    // three-finger search's rays from the contacts' centre.
                    let Some((_, t)) = nearest else { continue };
                    let inside = origin + direction * (0.5 * t);
                    let across = Vec3::new(normal.y - normal.z, 0.3, normal.x) + direction;
                    let nearest = bvh.cast(inside, across, f32::MAX, Culling::OnlyBackFaces);
                    let exit = bvh.cast_within(
                        inside,
                        across,
                        NarrowAngle::new(angle),
                        Culling::OnlyBackFaces,
                    );
                    let within = nearest.is_some_and(|(other, _)| {
                        let n = mesh.normals()[other].as_dvec3().normalize();
                        n.dot(across.as_dvec3().normalize()) >= f64::from(angle).cos()
                    });
                    if within || exit.is_some() {
                        assert_eq!(bits(exit), bits(nearest), "{context}, from inside");
                    } else if nearest.is_some() {
                        narrowed_inside += 1;
                    }
                }
            }
        }
        assert!(narrowed > 100, "only {narrowed} chords narrowed");
        assert!(
            narrowed_inside > 100,
            "only {narrowed_inside} rays narrowed"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn box_queries_offer_every_overlapping_face() {
        // The thesis's objects (at most 816 faces: the scans here are quadratic).
        for object in BuiltinObject::THESIS {
            let mesh = object.mesh();
            let bvh = FlatBvh::new(&mesh);
            let boxes: Vec<(Vec3, Vec3)> = (0..mesh.face_count())
                .map(|face| {
                    let [a, b, c] = mesh.face_vertices(face);
                    (a.min(b).min(c), a.max(b).max(c))
                })
                .collect();
            for face in (0..mesh.face_count()).step_by(5) {
                let centre = mesh.centroids()[face];
                let (min, max) = (centre - Vec3::splat(0.004), centre + Vec3::splat(0.004));
                let mut offered = std::collections::HashSet::new();
                let found = bvh.any_overlapping(min, max, |f| {
                    offered.insert(f);
                    false
                });
                assert!(!found, "{object:?}: the test never holds");
                for (other, &(lo, hi)) in boxes.iter().enumerate() {
                    if lo.cmple(max).all() && hi.cmpge(min).all() {
                        assert!(offered.contains(&other), "{object:?}: face {other} missed");
                    }
                }
                // Stops at the first face the test accepts.
                let mut calls = 0;
                assert!(bvh.any_overlapping(min, max, |f| {
                    calls += 1;
                    f == face
                }));
                assert!(calls <= offered.len());
            }
        }
    }

    /// A merged cone holds every normal it was built from, nested merges too, and a cone whose
    /// normals span more than a hemisphere culls nothing; a block's shortcut
    /// ([`NormalCone::merge_directions`]) gives the same cones, bit for bit.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn normal_cones_hold_their_normals() {
        let mut state = 7u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let holds = |cone: &NormalCone, n: DVec3| match *cone {
            NormalCone::Within { axis, cos, .. } => axis.dot(n) >= cos - 1e-12,
            NormalCone::All => true,
            NormalCone::Empty => false,
        };
        let same = |a: &NormalCone, b: &NormalCone| match (*a, *b) {
            (
                NormalCone::Within { axis, cos, sin },
                NormalCone::Within {
                    axis: other_axis,
                    cos: other_cos,
                    sin: other_sin,
                },
            ) => {
                axis.to_array().map(f64::to_bits) == other_axis.to_array().map(f64::to_bits)
                    && cos.to_bits() == other_cos.to_bits()
                    && sin.to_bits() == other_sin.to_bits()
            }
            (NormalCone::All, NormalCone::All) | (NormalCone::Empty, NormalCone::Empty) => true,
            _ => false,
        };
        let mut within = 0;
        for round in 0..200 {
            // Normals scattered about a random direction, more widely each round.
            let centre = DVec3::new(next(), next(), next()).normalize();
            let spread = 0.01 * round as f64;
            let mut normals = Vec::new();
            let mut groups = Vec::new();
            for _ in 0..4 {
                let group: Vec<DVec3> = (0..4)
                    .map(|_| (centre + spread * DVec3::new(next(), next(), next())).normalize())
                    .collect();
                let singles: Vec<NormalCone> = group
                    .iter()
                    .map(|&axis| NormalCone::Within {
                        axis,
                        cos: 1.0,
                        sin: 0.0,
                    })
                    .collect();
                let cone = NormalCone::merge(&singles);
                // The blocks' shortcut gives the same cone, bit for bit, also with empty lanes.
                let mut four = [NormalCone::Empty; 4];
                four.copy_from_slice(&singles);
                assert!(
                    same(&NormalCone::merge_directions(&four), &cone),
                    "round {round}"
                );
                four[round % 4] = NormalCone::Empty;
                let short = NormalCone::merge_directions(&four);
                assert!(same(&short, &NormalCone::merge(&four)), "round {round}");
                for &n in &group {
                    assert!(holds(&cone, n), "round {round}: {cone:?} misses {n}");
                }
                normals.extend(group);
                groups.push(cone);
            }
            let cone = NormalCone::merge(&groups);
            for &n in &normals {
                assert!(holds(&cone, n), "round {round}: {cone:?} misses {n}");
            }
            within += usize::from(matches!(cone, NormalCone::Within { .. }));
        }
        assert!(within > 20 && within < 200, "{within}");
        let opposite = [DVec3::X, -DVec3::X].map(|axis| NormalCone::Within {
            axis,
            cos: 1.0,
            sin: 0.0,
        });
        assert!(matches!(NormalCone::merge(&opposite), NormalCone::All));
        let [x, minus_x] = opposite;
        let opposite_block = [x, NormalCone::Empty, minus_x, NormalCone::Empty];
        assert!(matches!(
            NormalCone::merge_directions(&opposite_block),
            NormalCone::All
        ));
        assert!(matches!(
            NormalCone::merge_directions(&[NormalCone::Empty; 4]),
            NormalCone::Empty
        ));
        let all = NormalCone::lanes(&[NormalCone::All; 4]);
        for (computed, constant) in all.iter().zip(NormalCone::ALL_LANES.iter()) {
            assert_eq!(computed.to_array(), constant.to_array());
        }
        assert!(matches!(
            NormalCone::merge(&[NormalCone::Empty, NormalCone::Empty]),
            NormalCone::Empty
        ));
    }

    /// The leaf rays are every face once, in the leaves' order, with the mesh's own centroid and
    /// normal (bit for bit); a hierarchy without cones keeps none.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn leaf_rays_follow_the_leaves_with_the_mesh_values() {
        for object in [BuiltinObject::Sphere, BuiltinObject::Flashlight] {
            let mesh = object.mesh();
            let bvh = FlatBvh::with_normal_cones(&mesh, &OneThread);
            let rays: Vec<usize> = bvh.leaf_rays().iter().map(|r| r.face as usize).collect();
            let leaves: Vec<usize> = bvh.faces_in_leaf_order().collect();
            assert_eq!(rays, leaves, "{object:?}");
            let mut sorted = rays.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                (0..mesh.face_count()).collect::<Vec<_>>(),
                "{object:?}"
            );
            assert_ne!(rays, sorted, "{object:?}: the leaves reorder the faces");
            for ray in bvh.leaf_rays() {
                let face = ray.face as usize;
                assert_eq!(ray.centroid.to_array(), mesh.centroids()[face].to_array());
                assert_eq!(ray.normal.to_array(), mesh.normals()[face].to_array());
            }
            assert!(FlatBvh::new(&mesh).leaf_rays().is_empty());
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn an_empty_hierarchy_meets_nothing() {
        let mesh = BuiltinObject::Cube.mesh();
        let bvh = FlatBvh::over_faces(&mesh, Vec::new(), &OneThread);
        assert_eq!(bvh.cast(Vec3::ZERO, Vec3::X, f32::MAX, Culling::None), None);
        assert!(!bvh.any_overlapping(Vec3::splat(-1.0), Vec3::ONE, |_| true));
        // One face: a root with a single leaf.
        let bvh = FlatBvh::over_faces(&mesh, vec![3], &OneThread);
        let centroid = mesh.centroids()[3];
        let normal = mesh.normals()[3];
        let hit = bvh.cast(centroid + normal, -normal, f32::MAX, Culling::None);
        assert_eq!(hit.map(|(f, _)| f), Some(3));
    }
}
