//! RRT-Connect (Kuffner & LaValle 2000): two trees, one from the start and one from the goal;
//! each iteration extends one tree one step towards a random sample and then grows the other
//! greedily towards the new node until it connects or hits an obstacle; the trees swap roles.
//! Every node and edge is checked when it is added, so the joined path needs no repair.

use super::{Budget, Found, Nodes, NotFound, Planner, PlannerOptions, Space};
use crate::robot::SplitMix64;

/// The RRT-Connect planner (single query; keeps nothing between queries).
#[derive(Debug, Clone)]
pub struct RrtConnect {
    step_rad: f64,
    goal_bias: f64,
}

/// A tree: nodes and the parent of each (the root is its own parent).
#[derive(Debug)]
struct Tree {
    nodes: Nodes,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        let mut nodes = Nodes::new(root.len());
        nodes.push(root);
        Self {
            nodes,
            parent: vec![0],
        }
    }

    fn add(&mut self, q: &[f64], parent: usize) -> usize {
        self.parent.push(parent);
        self.nodes.push(q)
    }

    /// The configurations from node `i` up to the root.
    fn branch(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.nodes.get(i).to_vec()];
        while self.parent[i] != i {
            i = self.parent[i];
            out.push(self.nodes.get(i).to_vec());
        }
        out
    }
}

/// What one extension step did.
enum Step {
    /// Blocked by a collision (or already at the target).
    Trapped,
    /// Added a node partway to the target.
    Advanced(usize),
    /// Added a node at the target.
    Reached(usize),
}

impl RrtConnect {
    /// A planner with `options`' step and goal bias.
    pub fn new(options: &PlannerOptions) -> Self {
        Self {
            step_rad: options.step_rad.max(1e-3),
            goal_bias: options.goal_bias.clamp(0.0, 1.0),
        }
    }

    /// Extends `tree` from its node nearest to `target` one step towards it.
    fn extend(&self, space: &Space<'_>, tree: &mut Tree, target: &[f64], q: &mut [f64]) -> Step {
        let Some((near, d)) = tree.nodes.nearest(target) else {
            return Step::Trapped;
        };
        if d < 1e-12 {
            return Step::Reached(near);
        }
        let reached = Space::steer(tree.nodes.get(near), target, self.step_rad, q);
        if !space.is_free(q) || !space.edge_free(tree.nodes.get(near), q) {
            return Step::Trapped;
        }
        let added = tree.add(q, near);
        if reached {
            Step::Reached(added)
        } else {
            Step::Advanced(added)
        }
    }

    /// Grows `tree` towards `target` until it reaches it or is blocked.
    fn connect(&self, space: &Space<'_>, tree: &mut Tree, target: &[f64], q: &mut [f64]) -> Step {
        let mut last = Step::Trapped;
        loop {
            match self.extend(space, tree, target, q) {
                Step::Advanced(i) => last = Step::Advanced(i),
                Step::Reached(i) => return Step::Reached(i),
                Step::Trapped => return last,
            }
        }
    }
}

impl Planner for RrtConnect {
    fn name(&self) -> &'static str {
        "rrt-connect"
    }

    fn search(
        &mut self,
        space: &Space<'_>,
        start: &[f64],
        goal: &[f64],
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
    ) -> Result<Found, NotFound> {
        let mut trees = [Tree::new(start), Tree::new(goal)];
        let mut sample = vec![0.0; space.dof()];
        let mut q = vec![0.0; space.dof()];
        let mut iterations = 0u64;
        let mut samples = 0u64;
        // `a` is the tree extended towards the sample; the other connects to the new node.
        let mut a = 0usize;
        loop {
            if let Some(reason) = budget.exhausted(iterations) {
                return Err(NotFound {
                    reason,
                    iterations,
                    samples,
                });
            }
            iterations += 1;
            if rng.next_f64() < self.goal_bias {
                // Towards the other tree's root.
                sample.copy_from_slice(trees[1 - a].nodes.get(0));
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
            let new = match self.extend(space, tree_a, &sample, &mut q) {
                Step::Trapped => None,
                Step::Advanced(i) | Step::Reached(i) => Some(i),
            };
            if let Some(new) = new {
                let target = tree_a.nodes.get(new).to_vec();
                if let Step::Reached(joined) = self.connect(space, tree_b, &target, &mut q) {
                    let (from_start, from_goal) = if a == 0 {
                        (tree_a.branch(new), tree_b.branch(joined))
                    } else {
                        (tree_b.branch(joined), tree_a.branch(new))
                    };
                    // from_start runs node → start; from_goal runs node → goal; both end at the
                    // same configuration, which appears once.
                    let mut path: Vec<Vec<f64>> = from_start.into_iter().rev().collect();
                    path.extend(from_goal.into_iter().skip(1));
                    return Ok(Found {
                        path,
                        iterations,
                        samples,
                    });
                }
            }
            a = 1 - a;
        }
    }
}
