//! SBL, Single-query Bi-directional Lazy collision checking (Sánchez & Latombe 2003, "A
//! single-query bi-directional probabilistic roadmap planner with lazy collision checking"): two
//! trees of milestones, from the start and from the goal. Each iteration expands one tree (they
//! alternate): it picks a milestone with probability inversely proportional to the local density
//! (a node in a uniformly chosen non-empty cell of a coarse grid over the first joints), samples
//! a free configuration near it (the neighbourhood halves after each colliding sample) and adds
//! it with an *unchecked* edge; then it links the new milestone to the nearest milestone of the
//! other tree when it lies within [`LINK_STEPS`] steps. Only then are the edges of the joined path checked,
//! coarse to fine across the whole path (the bisection points of every unchecked edge, level by
//! level), each edge at most once (free edges are remembered). A colliding tree edge is cut and
//! the subtree below it dropped; a colliding link is forgotten; the search goes on.
//!
//! Edges are checked at exactly the points [`crate::collision::CollisionWorld::check_path`] uses
//! for the path's segments, in the path's direction.

use super::{Budget, Found, Nodes, NotFound, Planner, PlannerOptions, Space};
use crate::robot::SplitMix64;

/// Grid cells per joint of the density grid.
const CELLS_PER_JOINT: usize = 8;
/// Joints the density grid covers (the first ones: they move the arm most).
const GRID_JOINTS: usize = 3;
/// The farthest (in steps) a new milestone links to the other tree. Far: a link costs little,
/// since a candidate path is checked coarse to fine and a blocked one fails at its first points
/// (on the benchmark queries linking within 10 steps is 4-5 times faster than within 1).
const LINK_STEPS: f64 = 10.0;
/// Samples tried around a milestone per expansion, the neighbourhood halving each time.
const EXPANSION_TRIES: usize = 4;

/// The SBL planner (single query; keeps nothing between queries).
#[derive(Debug, Clone)]
pub struct Sbl {
    step_rad: f64,
    /// Tree edges found colliding (and cut) in the last search.
    cuts: u64,
    /// Links between the trees found colliding in the last search.
    failed_links: u64,
}

/// One tree: milestones, each one's parent (the root is its own) and whether the edge to its
/// parent is known free, and the density grid.
#[derive(Debug)]
struct Tree {
    nodes: Nodes,
    parent: Vec<usize>,
    checked: Vec<bool>,
    /// Node indices per grid cell.
    cells: Vec<Vec<usize>>,
    /// The non-empty cells, in the order they were first used.
    occupied: Vec<usize>,
}

/// The density grid's geometry.
#[derive(Debug)]
struct Grid {
    joints: usize,
    lower: Vec<f64>,
    width: Vec<f64>,
}

impl Grid {
    fn new(space: &Space<'_>) -> Self {
        let joints = space.dof().min(GRID_JOINTS);
        let lower = space.lower()[..joints].to_vec();
        let width = (0..joints)
            .map(|j| ((space.upper()[j] - space.lower()[j]) / CELLS_PER_JOINT as f64).max(1e-9))
            .collect();
        Self {
            joints,
            lower,
            width,
        }
    }

    fn cells(&self) -> usize {
        CELLS_PER_JOINT.pow(self.joints as u32)
    }

    fn cell(&self, q: &[f64]) -> usize {
        (0..self.joints).fold(0, |acc, j| {
            let c = ((q[j] - self.lower[j]) / self.width[j]).floor();
            acc * CELLS_PER_JOINT + (c.max(0.0) as usize).min(CELLS_PER_JOINT - 1)
        })
    }
}

impl Tree {
    fn new(root: &[f64], grid: &Grid) -> Self {
        let mut tree = Self {
            nodes: Nodes::new(root.len()),
            parent: Vec::new(),
            checked: Vec::new(),
            cells: vec![Vec::new(); grid.cells()],
            occupied: Vec::new(),
        };
        tree.add(root, 0, true, grid);
        tree
    }

    fn add(&mut self, q: &[f64], parent: usize, checked: bool, grid: &Grid) -> usize {
        let i = self.nodes.push(q);
        self.parent.push(parent);
        self.checked.push(checked);
        let cell = grid.cell(q);
        if self.cells[cell].is_empty() {
            self.occupied.push(cell);
        }
        self.cells[cell].push(i);
        i
    }

    /// A milestone drawn with probability inversely proportional to its cell's population.
    fn pick(&self, rng: &mut SplitMix64) -> usize {
        let cell = self.occupied[index(rng, self.occupied.len())];
        let members = &self.cells[cell];
        members[index(rng, members.len())]
    }

    /// Node indices from `i` up to the root.
    fn branch(&self, mut i: usize) -> Vec<usize> {
        let mut out = vec![i];
        while self.parent[i] != i {
            i = self.parent[i];
            out.push(i);
        }
        out
    }

    /// Drops node `cut` and everything below it (the root is never cut), renumbering the rest
    /// in their order.
    fn drop_subtree(&mut self, cut: usize, grid: &Grid) {
        let n = self.parent.len();
        // Parents precede children, so one forward pass marks every descendant.
        let mut dropped = vec![false; n];
        dropped[cut] = true;
        for i in 1..n {
            if dropped[self.parent[i]] {
                dropped[i] = true;
            }
        }
        let old = std::mem::replace(self, Self::empty(self.nodes.get(0).len(), grid));
        let mut new_index = vec![usize::MAX; n];
        for i in 0..n {
            if dropped[i] {
                continue;
            }
            let parent = if i == 0 { 0 } else { new_index[old.parent[i]] };
            new_index[i] = self.add(old.nodes.get(i), parent, old.checked[i], grid);
        }
    }

    fn empty(dof: usize, grid: &Grid) -> Self {
        Self {
            nodes: Nodes::new(dof),
            parent: Vec::new(),
            checked: Vec::new(),
            cells: vec![Vec::new(); grid.cells()],
            occupied: Vec::new(),
        }
    }
}

/// A uniform index below `n` (n > 0).
fn index(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.next_f64() * n as f64) as usize).min(n.saturating_sub(1))
}

/// An edge of a candidate path, `a` to `b` in the path's direction, checked at `steps`
/// subdivisions; `pending` holds the bisection intervals still to test at the current level.
#[derive(Debug)]
pub(super) struct LazyEdge {
    a: Vec<f64>,
    b: Vec<f64>,
    steps: usize,
    level: Vec<(usize, usize)>,
}

impl LazyEdge {
    /// The edge from `a` to `b` with `resolution` (max-norm) between checked points.
    pub(super) fn new(a: &[f64], b: &[f64], resolution: f64) -> Self {
        let longest = a
            .iter()
            .zip(b)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        let steps = if resolution.is_finite() && resolution > 0.0 && longest.is_finite() {
            ((longest / resolution).ceil() as usize).max(1)
        } else {
            1
        };
        Self {
            a: a.to_vec(),
            b: b.to_vec(),
            steps,
            level: vec![(0, steps)],
        }
    }

    /// Tests the next bisection level (the midpoints of the pending intervals): `Some(false)`
    /// on a collision, `Some(true)` once every interior point has been found free, `None` while
    /// points remain.
    fn check_level(&mut self, space: &Space<'_>, q: &mut [f64]) -> Option<bool> {
        let mut next = Vec::with_capacity(self.level.len() * 2);
        for &(lo, hi) in &self.level {
            if hi - lo < 2 {
                continue;
            }
            let mid = lo + (hi - lo) / 2;
            let t = mid as f64 / self.steps as f64;
            for ((q, a), b) in q.iter_mut().zip(&self.a).zip(&self.b) {
                *q = a + t * (b - a);
            }
            if !space.is_free(q) {
                return Some(false);
            }
            next.push((lo, mid));
            next.push((mid, hi));
        }
        self.level = next;
        self.level.is_empty().then_some(true)
    }
}

/// Checks `edges` coarse to fine across all of them: level by level, every unfinished edge's
/// bisection points at that level. Calls `on_free(k)` for each edge `k` as soon as all its
/// points are free; returns the first colliding edge, or `None` when all are free.
pub(super) fn check_lazily(
    space: &Space<'_>,
    edges: &mut [LazyEdge],
    mut on_free: impl FnMut(usize),
) -> Option<usize> {
    let mut q = vec![0.0; space.dof()];
    let mut done = vec![false; edges.len()];
    let mut remaining = edges.len();
    while remaining > 0 {
        for (k, edge) in edges.iter_mut().enumerate() {
            if done[k] {
                continue;
            }
            match edge.check_level(space, &mut q) {
                Some(false) => return Some(k),
                Some(true) => {
                    done[k] = true;
                    remaining -= 1;
                    on_free(k);
                }
                None => {}
            }
        }
    }
    None
}

/// Which edge of a candidate path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PathEdge {
    /// The edge from node `.1` of tree `.0` to its parent.
    Tree(usize, usize),
    /// The link between the trees.
    Link,
}

impl Sbl {
    /// A planner with `options`' step (the neighbourhood of an expansion and the link distance).
    pub fn new(options: &PlannerOptions) -> Self {
        Self {
            step_rad: options.step_rad.max(1e-3),
            cuts: 0,
            failed_links: 0,
        }
    }

    /// Samples a free configuration near milestone `m` of `tree` into `q`: uniform in a box of
    /// half-width `step` (clamped to the limits), halving after each colliding sample.
    fn sample_near(
        &self,
        space: &Space<'_>,
        tree: &Tree,
        m: usize,
        rng: &mut SplitMix64,
        q: &mut [f64],
        samples: &mut u64,
    ) -> bool {
        let centre = tree.nodes.get(m);
        let mut rho = self.step_rad;
        for _ in 0..EXPANSION_TRIES {
            for (j, q) in q.iter_mut().enumerate() {
                let lo = (centre[j] - rho).max(space.lower()[j]);
                let hi = (centre[j] + rho).min(space.upper()[j]);
                *q = rng.uniform(lo, hi);
            }
            *samples += 1;
            if space.is_free(q) {
                return true;
            }
            rho *= 0.5;
        }
        false
    }
}

impl Planner for Sbl {
    fn name(&self) -> &'static str {
        "sbl"
    }

    fn search(
        &mut self,
        space: &Space<'_>,
        start: &[f64],
        goal: &[f64],
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
    ) -> Result<Found, NotFound> {
        let grid = Grid::new(space);
        let mut trees = [Tree::new(start, &grid), Tree::new(goal, &grid)];
        let mut q = vec![0.0; space.dof()];
        let mut iterations = 0u64;
        let mut samples = 0u64;
        let mut a = 0usize;
        self.cuts = 0;
        self.failed_links = 0;
        loop {
            if let Some(reason) = budget.exhausted(iterations) {
                return Err(NotFound {
                    reason,
                    iterations,
                    samples,
                });
            }
            iterations += 1;
            let b = 1 - a;
            let m = trees[a].pick(rng);
            if self.sample_near(space, &trees[a], m, rng, &mut q, &mut samples) {
                let new = trees[a].add(&q, m, false, &grid);
                if let Some((other, d)) = trees[b].nodes.nearest(&q)
                    && d <= self.step_rad * LINK_STEPS
                {
                    let (s, g) = if a == 0 { (new, other) } else { (other, new) };
                    if let Some(path) = self.test_path(space, &mut trees, &grid, s, g) {
                        return Ok(Found {
                            path,
                            iterations,
                            samples,
                        });
                    }
                }
            }
            a = b;
        }
    }
}

impl Sbl {
    /// Checks the path start → node `s` of the start tree → node `g` of the goal tree → goal:
    /// returns it if every edge is free; otherwise cuts the colliding tree edge (dropping the
    /// subtree below it) and returns `None`.
    fn test_path(
        &mut self,
        space: &Space<'_>,
        trees: &mut [Tree; 2],
        grid: &Grid,
        s: usize,
        g: usize,
    ) -> Option<Vec<Vec<f64>>> {
        let from_start = trees[0].branch(s); // s → start
        let from_goal = trees[1].branch(g); // g → goal
        // Waypoints start → goal, and which edge each segment is.
        let mut ids: Vec<(usize, usize)> = from_start.iter().rev().map(|&i| (0, i)).collect();
        ids.extend(from_goal.iter().map(|&i| (1, i)));
        let mut edges = Vec::new();
        let mut edge_kind = Vec::new();
        for w in ids.windows(2) {
            let ((ta, ia), (tb, ib)) = (w[0], w[1]);
            let kind = match (ta, tb) {
                (0, 0) => PathEdge::Tree(0, ib), // parent ia → child ib
                (1, 1) => PathEdge::Tree(1, ia), // child ia → parent ib
                _ => PathEdge::Link,
            };
            let known = match kind {
                PathEdge::Tree(t, i) => trees[t].checked[i],
                PathEdge::Link => false,
            };
            if !known {
                edges.push(LazyEdge::new(
                    trees[ta].nodes.get(ia),
                    trees[tb].nodes.get(ib),
                    space.resolution(),
                ));
                edge_kind.push(kind);
            }
        }
        let colliding = check_lazily(space, &mut edges, |k| {
            if let PathEdge::Tree(t, i) = edge_kind[k] {
                trees[t].checked[i] = true;
            }
        });
        match colliding.map(|k| edge_kind[k]) {
            None => Some(
                ids.iter()
                    .map(|&(t, i)| trees[t].nodes.get(i).to_vec())
                    .collect(),
            ),
            Some(PathEdge::Tree(t, i)) => {
                trees[t].drop_subtree(i, grid);
                self.cuts += 1;
                None
            }
            Some(PathEdge::Link) => {
                self.failed_links += 1;
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::tests::{table_wall_queries, table_wall_world};

    /// A candidate path through the wall: its colliding edge is cut (with the subtree below),
    /// the free part stays, and the search still finds a checked path.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn colliding_edge_is_cut_and_a_path_still_found() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let query = &table_wall_queries()[0];
        let grid = Grid::new(&space);
        let mut planner = Sbl::new(&PlannerOptions::default());
        // Start tree: start → goal (through the wall) → a child; goal tree: the goal alone.
        let mut trees = [
            Tree::new(&query.start, &grid),
            Tree::new(&query.goal, &grid),
        ];
        let through = trees[0].add(&query.goal, 0, false, &grid);
        trees[0].add(&query.goal, through, false, &grid);
        assert!(
            planner
                .test_path(&space, &mut trees, &grid, through, 0)
                .is_none()
        );
        assert_eq!(planner.cuts, 1);
        assert_eq!(
            trees[0].nodes.len(),
            1,
            "the subtree below the cut edge is dropped"
        );
        assert_eq!(trees[0].occupied.len(), 1);

        let mut rng = SplitMix64::new(1);
        let found = planner
            .search(
                &space,
                &query.start,
                &query.goal,
                &mut rng,
                &Budget::iterations(20_000),
            )
            .expect("found");
        assert!(world.check_path(&found.path).is_ok());
        assert!(found.samples >= found.iterations / 2);
    }

    /// Candidate paths fail their lazy checks and the search goes on; every path returned is free.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn lazy_checks_find_collisions_and_paths_are_free() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let mut failed = 0;
        for (k, query) in table_wall_queries().iter().take(3).enumerate() {
            let mut planner = Sbl::new(&PlannerOptions::default());
            let mut rng = SplitMix64::new(k as u64);
            let found = planner
                .search(
                    &space,
                    &query.start,
                    &query.goal,
                    &mut rng,
                    &Budget::iterations(20_000),
                )
                .expect("found");
            assert!(world.check_path(&found.path).is_ok(), "query {k}");
            failed += planner.cuts + planner.failed_links;
        }
        assert!(failed > 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn density_grid_cells_cover_the_limits() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let grid = Grid::new(&space);
        assert_eq!(grid.cell(space.lower()), 0);
        assert_eq!(grid.cell(space.upper()), grid.cells() - 1);
    }
}
