//! RRT* (Karaman & Frazzoli 2011, "Sampling-based algorithms for optimal motion planning"),
//! grown from both ends as in B-RRT* (Jordan & Perez 2013, "Optimal bidirectional
//! rapidly-exploring random trees"): two RRT* trees, from the start and from the goal. Each
//! iteration inserts one node in one tree towards a random sample (the other tree's root with
//! probability [`PlannerOptions::goal_bias`]), then grows the other tree greedily towards that
//! node, as RRT-Connect does; every insertion is an RRT* one: the new node takes as parent the
//! neighbour within r = min(step, γ (log n / n)^(1/d)) that gives it the cheapest path from its
//! root (choose-parent), then becomes the parent of every neighbour it gives a cheaper path
//! (rewire). Every node and edge is checked when it is added. When the greedy growth reaches the
//! node, the trees are joined there; the solution is the cheapest of these joints, whose costs
//! rewiring only lowers, so the returned cost never increases as the search goes on.
//!
//! Why two trees: from the start alone, RRT* took over 10 s on 1 to 3 of the 50 benchmark queries
//! (goals tucked between the wall and the table), while two trees solve all 50.
//!
//! With [`PlannerOptions::optimise`] the search goes on after the first solution until the
//! budget ends or [`PlannerOptions::optimise_iterations`] more iterations have run (with a time
//! budget it uses the time; with an iteration budget it is deterministic); the best path so far
//! is returned either way. Without a solution when the budget ends there is no path.

use super::{Budget, Found, Nodes, NotFound, Planner, PlannerOptions, Space};
use crate::robot::SplitMix64;

/// The RRT* planner (single query; keeps nothing between queries).
#[derive(Debug, Clone)]
pub struct RrtStar {
    step_rad: f64,
    goal_bias: f64,
    optimise: bool,
    optimise_iterations: u64,
}

/// The tree: nodes, parents (the root is its own), path costs from the root, children.
#[derive(Debug)]
struct Tree {
    nodes: Nodes,
    parent: Vec<usize>,
    cost: Vec<f64>,
    children: Vec<Vec<usize>>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        let mut nodes = Nodes::new(root.len());
        nodes.push(root);
        Self {
            nodes,
            parent: vec![0],
            cost: vec![0.0],
            children: vec![Vec::new()],
        }
    }

    fn add(&mut self, q: &[f64], parent: usize, cost: f64) -> usize {
        let i = self.nodes.push(q);
        self.parent.push(parent);
        self.cost.push(cost);
        self.children.push(Vec::new());
        self.children[parent].push(i);
        i
    }

    /// Makes `parent` the parent of `child`, reached at `cost`, and updates its descendants.
    fn rewire(&mut self, child: usize, parent: usize, cost: f64) {
        let old = self.parent[child];
        self.children[old].retain(|&c| c != child);
        self.children[parent].push(child);
        self.parent[child] = parent;
        let delta = self.cost[child] - cost;
        self.cost[child] = cost;
        let mut stack: Vec<usize> = self.children[child].clone();
        while let Some(i) = stack.pop() {
            self.cost[i] -= delta;
            stack.extend_from_slice(&self.children[i]);
        }
    }

    /// The configurations from the root to node `i`.
    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.nodes.get(i).to_vec()];
        while self.parent[i] != i {
            i = self.parent[i];
            out.push(self.nodes.get(i).to_vec());
        }
        out.reverse();
        out
    }
}

/// γ_RRT* of Karaman & Frazzoli (their Theorem 38, with a 10% margin):
/// γ > (2 (1 + 1/d))^(1/d) (μ(X_free) / ζ_d)^(1/d), μ(X_free) bounded by the sampling box volume.
pub(super) fn gamma_rrt_star(volume: f64, dof: usize) -> f64 {
    let d = dof.max(1) as f64;
    1.1 * (2.0 * (1.0 + 1.0 / d)).powf(1.0 / d) * (volume / unit_ball_volume(dof)).powf(1.0 / d)
}

/// The volume of the unit ball in `d` dimensions (ζ_d), by the recurrence ζ_d = 2π/d ζ_(d-2).
pub(super) fn unit_ball_volume(d: usize) -> f64 {
    let (mut v, mut k) = if d.is_multiple_of(2) {
        (1.0, 0)
    } else {
        (2.0, 1)
    };
    while k < d {
        k += 2;
        v *= 2.0 * std::f64::consts::PI / k as f64;
    }
    v
}

/// What one RRT* insertion did.
struct Inserted {
    node: usize,
    /// Whether the node is the target itself.
    reached: bool,
}

impl Tree {
    /// One RRT* insertion towards `target`: steer from the nearest node, check the new
    /// configuration, take the neighbour within `radius` (the nearest included) giving the
    /// cheapest free edge as parent, then rewire the neighbours it gives a shorter path.
    fn insert(
        &mut self,
        space: &Space<'_>,
        target: &[f64],
        step: f64,
        gamma: f64,
        scratch: &mut Scratch,
    ) -> Option<Inserted> {
        let (nearest, d) = self.nodes.nearest(target)?;
        if d < 1e-12 {
            return None;
        }
        let q = &mut scratch.q;
        let reached = Space::steer(self.nodes.get(nearest), target, step, q);
        if !space.is_free(q) {
            return None;
        }
        let dof = q.len();
        let n = self.nodes.len() as f64 + 1.0;
        let radius = (gamma * (n.ln() / n).powf(1.0 / dof as f64)).min(step);
        let mut near = self.nodes.within(q, radius);
        if !near.iter().any(|&(i, _)| i == nearest) {
            near.push((nearest, Space::distance(self.nodes.get(nearest), q)));
        }
        // Choose parent: neighbours by the cost through them; the first free edge wins.
        let mut order: Vec<usize> = (0..near.len()).collect();
        order.sort_by(|&a, &b| {
            let ca = self.cost[near[a].0] + near[a].1;
            let cb = self.cost[near[b].0] + near[b].1;
            ca.total_cmp(&cb).then(near[a].0.cmp(&near[b].0))
        });
        let free = &mut scratch.free;
        free.clear();
        free.resize(near.len(), None);
        let mut parent = None;
        for &k in &order {
            let (i, d) = near[k];
            let ok = space.edge_free(self.nodes.get(i), q);
            free[k] = Some(ok);
            if ok {
                parent = Some((i, self.cost[i] + d));
                break;
            }
        }
        let (parent, cost) = parent?;
        let new = self.add(q, parent, cost);
        // Rewire: the neighbours the new node gives a shorter path (edges already checked in
        // choose-parent are not checked again).
        for (k, &(i, d)) in near.iter().enumerate() {
            if i == parent || cost + d >= self.cost[i] - 1e-12 {
                continue;
            }
            let ok = match free[k] {
                Some(ok) => ok,
                None => space.edge_free(self.nodes.get(new), self.nodes.get(i)),
            };
            if ok {
                self.rewire(i, new, cost + d);
            }
        }
        Some(Inserted { node: new, reached })
    }
}

/// Buffers reused across insertions.
struct Scratch {
    q: Vec<f64>,
    free: Vec<Option<bool>>,
}

/// A joint between the trees: a node of the start tree and a node of the goal tree at the same
/// configuration.
#[derive(Debug, Clone, Copy)]
struct Bridge {
    start_node: usize,
    goal_node: usize,
}

impl RrtStar {
    /// A planner with `options`' step, goal bias and optimisation settings.
    pub fn new(options: &PlannerOptions) -> Self {
        Self {
            step_rad: options.step_rad.max(1e-3),
            goal_bias: options.goal_bias.clamp(0.0, 1.0),
            optimise: options.optimise,
            optimise_iterations: options.optimise_iterations,
        }
    }

    /// The cheapest bridge's path, start to goal, and its cost.
    fn best_path(trees: &[Tree; 2], bridges: &[Bridge]) -> Option<(Vec<Vec<f64>>, f64)> {
        let best = bridges.iter().min_by(|x, y| {
            let cx = trees[0].cost[x.start_node] + trees[1].cost[x.goal_node];
            let cy = trees[0].cost[y.start_node] + trees[1].cost[y.goal_node];
            cx.total_cmp(&cy)
        })?;
        let mut path = trees[0].path_to(best.start_node);
        let mut back = trees[1].path_to(best.goal_node);
        back.reverse();
        path.extend(back.into_iter().skip(1));
        let cost = trees[0].cost[best.start_node] + trees[1].cost[best.goal_node];
        Some((path, cost))
    }
}

impl Planner for RrtStar {
    fn name(&self) -> &'static str {
        "rrt-star"
    }

    fn search(
        &mut self,
        space: &Space<'_>,
        start: &[f64],
        goal: &[f64],
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
    ) -> Result<Found, NotFound> {
        let dof = space.dof();
        let gamma = gamma_rrt_star(space.volume(), dof);
        let mut trees = [Tree::new(start), Tree::new(goal)];
        let mut bridges: Vec<Bridge> = Vec::new();
        let mut solved_at = 0u64;
        let mut sample = vec![0.0; dof];
        let mut scratch = Scratch {
            q: vec![0.0; dof],
            free: Vec::new(),
        };
        let mut iterations = 0u64;
        let mut samples = 0u64;
        let mut a = 0usize;
        loop {
            let exhausted = budget.exhausted(iterations);
            let done = exhausted.is_some()
                || !self.optimise
                || iterations - solved_at >= self.optimise_iterations;
            if done && let Some((path, _)) = Self::best_path(&trees, &bridges) {
                return Ok(Found {
                    path,
                    iterations,
                    samples,
                });
            }
            if let Some(reason) = exhausted {
                return Err(NotFound {
                    reason,
                    iterations,
                    samples,
                });
            }
            iterations += 1;
            let b = 1 - a;
            if rng.next_f64() < self.goal_bias {
                sample.copy_from_slice(trees[b].nodes.get(0));
            } else {
                space.sample_into(rng, &mut sample);
                samples += 1;
            }
            let (first, second) = trees.split_at_mut(1);
            let (tree_a, tree_b) = if a == 0 {
                (&mut first[0], &mut second[0])
            } else {
                (&mut second[0], &mut first[0])
            };
            if let Some(Inserted { node, .. }) =
                tree_a.insert(space, &sample, self.step_rad, gamma, &mut scratch)
            {
                // The other tree grows greedily towards the new node, each step an insertion.
                let target = tree_a.nodes.get(node).to_vec();
                while let Some(step) =
                    tree_b.insert(space, &target, self.step_rad, gamma, &mut scratch)
                {
                    if step.reached {
                        let (start_node, goal_node) = if a == 0 {
                            (node, step.node)
                        } else {
                            (step.node, node)
                        };
                        if bridges.is_empty() {
                            solved_at = iterations;
                        }
                        bridges.push(Bridge {
                            start_node,
                            goal_node,
                        });
                        break;
                    }
                }
            }
            a = b;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::path_length;
    use crate::planning::tests::{table_wall_queries, table_wall_world};

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn unit_ball_volumes() {
        assert!((unit_ball_volume(1) - 2.0).abs() < 1e-12);
        assert!((unit_ball_volume(2) - std::f64::consts::PI).abs() < 1e-12);
        assert!((unit_ball_volume(3) - 4.0 / 3.0 * std::f64::consts::PI).abs() < 1e-12);
        // ζ_7 = 16 π³ / 105.
        let z7 = 16.0 * std::f64::consts::PI.powi(3) / 105.0;
        assert!((unit_ball_volume(7) - z7).abs() < 1e-12);
    }

    /// With more optimisation iterations the cost never rises, and never exceeds the first
    /// solution's (the same seed gives the same tree up to the first solution).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cost_never_increases() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let query = &table_wall_queries()[0];
        let mut last = f64::INFINITY;
        for extra in [0, 200, 800] {
            let options = PlannerOptions {
                optimise: extra > 0,
                optimise_iterations: extra,
                ..PlannerOptions::default()
            };
            let mut planner = RrtStar::new(&options);
            let mut rng = SplitMix64::new(4);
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
            let cost = path_length(&found.path);
            assert!(cost <= last + 1e-9, "{extra}: {cost} > {last}");
            last = cost;
        }
    }

    /// A budget that ends after the first solution is a success: the best path so far.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn budget_after_first_solution_returns_the_best_path() {
        let world = table_wall_world();
        let space = Space::new(&world);
        let query = &table_wall_queries()[1];
        let search = |options: &PlannerOptions, budget: &Budget<'_>| {
            let mut rng = SplitMix64::new(9);
            RrtStar::new(options).search(&space, &query.start, &query.goal, &mut rng, budget)
        };
        let first_only = PlannerOptions {
            optimise: false,
            ..PlannerOptions::default()
        };
        let first = search(&first_only, &Budget::iterations(20_000)).expect("found");
        let forever = PlannerOptions {
            optimise: true,
            optimise_iterations: u64::MAX,
            ..PlannerOptions::default()
        };
        let limit = first.iterations + 100;
        let best = search(&forever, &Budget::iterations(limit)).expect("a path, not a failure");
        assert_eq!(best.iterations, limit);
        assert!(path_length(&best.path) <= path_length(&first.path) + 1e-9);
        assert!(world.check_path(&best.path).is_ok());
        let none = search(&forever, &Budget::iterations(first.iterations - 1));
        assert!(none.is_err(), "no solution yet: not found");
    }
}
