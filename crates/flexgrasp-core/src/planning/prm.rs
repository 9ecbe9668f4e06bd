//! PRM* (Karaman & Frazzoli 2011, "Sampling-based algorithms for optimal motion planning") and
//! Lazy-PRM* (its lazy variant after Bohlin & Kavraki 2000, "Path planning using lazy PRM"):
//! a roadmap of free configurations sampled uniformly in batches of [`PlannerOptions::batch`],
//! each joined to its k nearest nodes with k = ⌈e (1 + 1/d) log n⌉ (the k-nearest form of PRM*:
//! in 7 dimensions the radius form's γ (log n / n)^(1/d) spans most of the joint box). The
//! start and goal join the roadmap the same way and A* (binary heap, Euclidean heuristic) finds
//! the shortest roadmap path; when there is none a new batch is added.
//!
//! - **PRM\***: an edge is checked when it is made and kept only if free, so the first path
//!   found is returned.
//! - **Lazy-PRM\***: nodes are checked when sampled, edges only once they lie on a shortest
//!   path: that path's unknown edges are checked coarse to fine across the path (at the points
//!   and in the direction [`crate::collision::CollisionWorld::check_path`] uses), the verdicts
//!   are cached on the edges, colliding edges leave the search and A* runs again.
//!
//! **Multi-query.** The roadmap (its nodes and edges with their verdicts) is kept between
//! queries on the same planner, so later queries start from it; [`Planner::reset`] drops it and
//! must be called when the world changes (a roadmap built in a different joint box or at a
//! different resolution is dropped automatically). Each query's start and goal, and their
//! edges, are removed from the roadmap when the query ends, so no query depends on an earlier
//! one's endpoints.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::sbl::{LazyEdge, check_lazily};
use super::{Budget, Found, Nodes, NotFound, Planner, PlannerOptions, Space};
use crate::robot::SplitMix64;

/// The PRM* or Lazy-PRM* planner; keeps its roadmap between queries (see the module docs).
#[derive(Debug, Clone)]
pub struct Prm {
    lazy: bool,
    batch: usize,
    roadmap: Option<Roadmap>,
    /// Edges collision-checked in the last search.
    edges_checked: u64,
}

/// What is known about an edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Unknown,
    Free,
    Colliding,
}

#[derive(Debug, Clone)]
struct Edge {
    a: usize,
    b: usize,
    length: f64,
    verdict: Verdict,
}

impl Edge {
    fn other(&self, i: usize) -> usize {
        if self.a == i { self.b } else { self.a }
    }
}

/// Free configurations and the edges between them.
#[derive(Debug, Clone)]
struct Roadmap {
    lower: Vec<f64>,
    upper: Vec<f64>,
    resolution: f64,
    nodes: Nodes,
    /// Edge indices per node.
    adjacent: Vec<Vec<usize>>,
    edges: Vec<Edge>,
}

impl Roadmap {
    fn new(space: &Space<'_>) -> Self {
        Self {
            lower: space.lower().to_vec(),
            upper: space.upper().to_vec(),
            resolution: space.resolution(),
            nodes: Nodes::new(space.dof()),
            adjacent: Vec::new(),
            edges: Vec::new(),
        }
    }

    /// Whether the roadmap was built in `space`'s joint box at its resolution.
    fn fits(&self, space: &Space<'_>) -> bool {
        self.lower == space.lower()
            && self.upper == space.upper()
            && self.resolution == space.resolution()
    }

    /// k for PRM* with `n` nodes: ⌈e (1 + 1/d) log n⌉ (at least 1).
    fn k(&self, n: usize) -> usize {
        let d = self.lower.len().max(1) as f64;
        let n = (n.max(2)) as f64;
        ((std::f64::consts::E * (1.0 + 1.0 / d) * n.ln()).ceil() as usize).max(1)
    }

    /// Adds `q` joined to its k nearest nodes; with `check`, each edge is collision-checked
    /// and kept only if free (counted in `checked`). Returns the new node.
    fn add(&mut self, space: &Space<'_>, q: &[f64], check: bool, checked: &mut u64) -> usize {
        let k = self.k(self.nodes.len() + 1);
        let near = self.nodes.k_nearest(q, k);
        let i = self.nodes.push(q);
        self.adjacent.push(Vec::new());
        for (j, length) in near {
            let verdict = if check {
                *checked += 1;
                if space.edge_free(q, self.nodes.get(j)) {
                    Verdict::Free
                } else {
                    continue;
                }
            } else {
                Verdict::Unknown
            };
            let e = self.edges.len();
            self.edges.push(Edge {
                a: i,
                b: j,
                length,
                verdict,
            });
            self.adjacent[i].push(e);
            self.adjacent[j].push(e);
        }
        i
    }

    /// Removes the nodes in `drop` (sorted) and their edges, renumbering the rest in order.
    fn remove(&mut self, drop: &[usize]) {
        let n = self.nodes.len();
        let mut new_index = vec![usize::MAX; n];
        let mut nodes = Nodes::new(self.lower.len());
        for (i, index) in new_index.iter_mut().enumerate() {
            if drop.binary_search(&i).is_err() {
                *index = nodes.push(self.nodes.get(i));
            }
        }
        let kept = nodes.len();
        let mut edges = Vec::with_capacity(self.edges.len());
        let mut adjacent = vec![Vec::new(); kept];
        for edge in &self.edges {
            let (a, b) = (new_index[edge.a], new_index[edge.b]);
            if a == usize::MAX || b == usize::MAX {
                continue;
            }
            adjacent[a].push(edges.len());
            adjacent[b].push(edges.len());
            edges.push(Edge { a, b, ..*edge });
        }
        self.nodes = nodes;
        self.edges = edges;
        self.adjacent = adjacent;
    }

    /// The shortest path from `s` to `g` over edges not known to collide, as edge indices in
    /// path order (A* with the Euclidean distance to `g` as heuristic).
    fn shortest_path(&self, s: usize, g: usize) -> Option<Vec<usize>> {
        let n = self.nodes.len();
        let goal = self.nodes.get(g);
        let mut cost = vec![f64::INFINITY; n];
        let mut via = vec![usize::MAX; n];
        let mut closed = vec![false; n];
        let mut open = BinaryHeap::new();
        cost[s] = 0.0;
        open.push(Open {
            f: Space::distance(self.nodes.get(s), goal),
            node: s,
        });
        while let Some(Open { node, .. }) = open.pop() {
            if closed[node] {
                continue;
            }
            if node == g {
                let mut path = Vec::new();
                let mut i = g;
                while i != s {
                    let e = via[i];
                    path.push(e);
                    i = self.edges[e].other(i);
                }
                path.reverse();
                return Some(path);
            }
            closed[node] = true;
            for &e in &self.adjacent[node] {
                let edge = &self.edges[e];
                if edge.verdict == Verdict::Colliding {
                    continue;
                }
                let next = edge.other(node);
                let c = cost[node] + edge.length;
                if !closed[next] && c < cost[next] {
                    cost[next] = c;
                    via[next] = e;
                    open.push(Open {
                        f: c + Space::distance(self.nodes.get(next), goal),
                        node: next,
                    });
                }
            }
        }
        None
    }
}

/// An A* queue entry, smallest `f` first (ties: the smaller node index).
#[derive(Debug, Clone, Copy)]
struct Open {
    f: f64,
    node: usize,
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Open {}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl Prm {
    /// PRM* (`lazy` false) or Lazy-PRM* (`lazy` true) with `options`' batch size.
    pub fn new(options: &PlannerOptions, lazy: bool) -> Self {
        Self {
            lazy,
            batch: options.batch.max(1),
            roadmap: None,
            edges_checked: 0,
        }
    }

    /// The number of roadmap nodes kept between queries (0 before the first query).
    pub fn roadmap_nodes(&self) -> usize {
        self.roadmap.as_ref().map_or(0, |r| r.nodes.len())
    }

    /// The search proper, on `roadmap` whose last two nodes are the start `s` and goal `g`.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        roadmap: &mut Roadmap,
        space: &Space<'_>,
        (s, g): (usize, usize),
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
        iterations: &mut u64,
        samples: &mut u64,
    ) -> Result<Vec<Vec<f64>>, super::Exhausted> {
        let check = !self.lazy;
        let mut q = vec![0.0; space.dof()];
        // The endpoints are joined first, one per iteration; then the first batch if the roadmap
        // is small.
        let mut joined = 0;
        let mut to_sample = self.batch.saturating_sub(roadmap.nodes.len() - 2);
        loop {
            if let Some(reason) = budget.exhausted(*iterations) {
                return Err(reason);
            }
            *iterations += 1;
            if joined < 2 {
                let i = if joined == 0 { s } else { g };
                self.join(roadmap, space, i, check);
                joined += 1;
                continue;
            }
            if to_sample > 0 {
                to_sample -= 1;
                space.sample_into(rng, &mut q);
                *samples += 1;
                if space.is_free(&q) {
                    roadmap.add(space, &q, check, &mut self.edges_checked);
                }
                continue;
            }
            let Some(path) = roadmap.shortest_path(s, g) else {
                to_sample = self.batch;
                continue;
            };
            let unknown: Vec<usize> = path
                .iter()
                .copied()
                .filter(|&e| roadmap.edges[e].verdict == Verdict::Unknown)
                .collect();
            // Waypoints in path order.
            let mut waypoints = vec![s];
            for &e in &path {
                let last = waypoints[waypoints.len() - 1];
                waypoints.push(roadmap.edges[e].other(last));
            }
            if !unknown.is_empty() {
                let mut lazy_edges: Vec<LazyEdge> = Vec::with_capacity(unknown.len());
                for (k, &e) in path.iter().enumerate() {
                    if roadmap.edges[e].verdict == Verdict::Unknown {
                        lazy_edges.push(LazyEdge::new(
                            roadmap.nodes.get(waypoints[k]),
                            roadmap.nodes.get(waypoints[k + 1]),
                            space.resolution(),
                        ));
                    }
                }
                self.edges_checked += unknown.len() as u64;
                let edges = &mut roadmap.edges;
                let colliding = check_lazily(space, &mut lazy_edges, |k| {
                    edges[unknown[k]].verdict = Verdict::Free;
                });
                if let Some(k) = colliding {
                    roadmap.edges[unknown[k]].verdict = Verdict::Colliding;
                    continue;
                }
            }
            return Ok(waypoints
                .iter()
                .map(|&i| roadmap.nodes.get(i).to_vec())
                .collect());
        }
    }

    /// Joins node `i` (already in the roadmap, without edges) to its k nearest other nodes.
    fn join(&mut self, roadmap: &mut Roadmap, space: &Space<'_>, i: usize, check: bool) {
        let q = roadmap.nodes.get(i).to_vec();
        let k = roadmap.k(roadmap.nodes.len());
        for (j, length) in roadmap.nodes.k_nearest(&q, k + 1) {
            if j == i
                || roadmap.adjacent[i]
                    .iter()
                    .any(|&e| roadmap.edges[e].other(i) == j)
            {
                continue;
            }
            let verdict = if check {
                self.edges_checked += 1;
                if space.edge_free(&q, roadmap.nodes.get(j)) {
                    Verdict::Free
                } else {
                    continue;
                }
            } else {
                Verdict::Unknown
            };
            let e = roadmap.edges.len();
            roadmap.edges.push(Edge {
                a: i,
                b: j,
                length,
                verdict,
            });
            roadmap.adjacent[i].push(e);
            roadmap.adjacent[j].push(e);
        }
    }
}

impl Planner for Prm {
    fn name(&self) -> &'static str {
        if self.lazy {
            "lazy-prm-star"
        } else {
            "prm-star"
        }
    }

    fn search(
        &mut self,
        space: &Space<'_>,
        start: &[f64],
        goal: &[f64],
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
    ) -> Result<Found, NotFound> {
        let mut roadmap = match self.roadmap.take() {
            Some(roadmap) if roadmap.fits(space) => roadmap,
            _ => Roadmap::new(space),
        };
        self.edges_checked = 0;
        // The endpoints enter without edges; `run` joins them.
        let s = roadmap.nodes.push(start);
        roadmap.adjacent.push(Vec::new());
        let g = roadmap.nodes.push(goal);
        roadmap.adjacent.push(Vec::new());
        let mut iterations = 0;
        let mut samples = 0;
        let outcome = self.run(
            &mut roadmap,
            space,
            (s, g),
            rng,
            budget,
            &mut iterations,
            &mut samples,
        );
        roadmap.remove(&[s, g]);
        self.roadmap = Some(roadmap);
        match outcome {
            Ok(path) => Ok(Found {
                path,
                iterations,
                samples,
            }),
            Err(reason) => Err(NotFound {
                reason,
                iterations,
                samples,
            }),
        }
    }

    fn reset(&mut self) {
        self.roadmap = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::tests::{table_wall_queries, table_wall_world};

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn lazy_checks_fewer_edges_than_eager() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let query = &table_wall_queries()[0];
        let mut checked = [0, 0];
        for (k, lazy) in [false, true].into_iter().enumerate() {
            // A small batch: eager PRM* checks every edge of it (quick in debug and in the
            // browser; the ratio shows at any size).
            let options = PlannerOptions {
                batch: 60,
                ..PlannerOptions::default()
            };
            let mut planner = Prm::new(&options, lazy);
            let mut rng = SplitMix64::new(2);
            let found = planner
                .search(
                    &space,
                    &query.start,
                    &query.goal,
                    &mut rng,
                    &Budget::iterations(20_000),
                )
                .expect("found");
            assert!(world.check_path(&found.path).is_ok(), "lazy {lazy}");
            checked[k] = planner.edges_checked;
        }
        assert!(checked[1] > 0);
        assert!(
            checked[1] * 10 < checked[0],
            "lazy {} vs eager {}",
            checked[1],
            checked[0]
        );
    }

    /// The roadmap outlives a query without its endpoints, serves the next query, and `reset`
    /// drops it.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn roadmap_is_kept_without_endpoints_and_reset_drops_it() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let queries = table_wall_queries();
        let mut planner = Prm::new(&PlannerOptions::default(), true);
        let mut rng = SplitMix64::new(3);
        let budget = Budget::iterations(20_000);
        let first = planner
            .search(
                &space,
                &queries[0].start,
                &queries[0].goal,
                &mut rng,
                &budget,
            )
            .expect("found");
        let kept = planner.roadmap_nodes();
        assert!(kept > 0 && kept as u64 <= first.samples);
        let roadmap = planner.roadmap.as_ref().expect("kept");
        for i in 0..roadmap.nodes.len() {
            let q = roadmap.nodes.get(i);
            assert!(q != queries[0].start.as_slice() && q != queries[0].goal.as_slice());
            assert!(world.is_free(q));
        }
        for edge in &roadmap.edges {
            assert!(edge.a < kept && edge.b < kept);
        }
        // The next query starts from the kept roadmap: no new batch is needed to begin.
        let second = planner
            .search(
                &space,
                &queries[1].start,
                &queries[1].goal,
                &mut rng,
                &budget,
            )
            .expect("found");
        assert!(world.check_path(&second.path).is_ok());
        assert!(planner.roadmap_nodes() >= kept);
        planner.reset();
        assert_eq!(planner.roadmap_nodes(), 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn shortest_path_avoids_colliding_edges() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let mut roadmap = Roadmap::new(&space);
        // A square 0-1-2-3 with a diagonal 0-2, in the first two joints.
        for q in [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]] {
            let mut c = vec![0.0; space.dof()];
            c[..2].copy_from_slice(&q);
            roadmap.nodes.push(&c);
            roadmap.adjacent.push(Vec::new());
        }
        for (a, b) in [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)] {
            let length = Space::distance(roadmap.nodes.get(a), roadmap.nodes.get(b));
            roadmap.adjacent[a].push(roadmap.edges.len());
            roadmap.adjacent[b].push(roadmap.edges.len());
            roadmap.edges.push(Edge {
                a,
                b,
                length,
                verdict: Verdict::Unknown,
            });
        }
        assert_eq!(roadmap.shortest_path(0, 2), Some(vec![4]));
        roadmap.edges[4].verdict = Verdict::Colliding;
        let path = roadmap.shortest_path(0, 2).expect("around");
        assert_eq!(path.len(), 2);
        roadmap.remove(&[1, 3]);
        assert_eq!(roadmap.nodes.len(), 2);
        assert_eq!(roadmap.edges.len(), 1);
        assert_eq!(roadmap.shortest_path(0, 1), None);
    }
}
