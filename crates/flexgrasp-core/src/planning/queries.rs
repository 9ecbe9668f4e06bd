//! Query sets for joint-space planning (the JSON that `flexgrasp plan-joints --queries` reads:
//! `{"queries": [{"start": [...], "goal": [...]}, ...]}`) and a seeded generator of hard queries:
//! free configurations whose tool centre point lies in one box for the start and another for the
//! goal, kept only when the straight joint-space edge between them collides.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::collision::CollisionWorld;
use crate::robot::SplitMix64;

/// One planning query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Query {
    /// The start configuration.
    pub start: Vec<f64>,
    /// The goal configuration.
    pub goal: Vec<f64>,
}

/// A list of queries (the `--queries` file).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct QuerySet {
    /// Free text: where the queries come from.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The queries.
    pub queries: Vec<Query>,
}

/// An axis-aligned box in the world (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// The lowest corner.
    pub min: DVec3,
    /// The highest corner.
    pub max: DVec3,
}

impl Region {
    /// Whether `p` lies inside.
    pub fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Up to `n` queries from configurations with the TCP in `start_region` to configurations with
/// the TCP in `goal_region`, both free, whose straight edge collides; at most `max_samples`
/// random configurations are drawn. Same world, regions and seed: same queries.
pub fn blocked_queries(
    world: &CollisionWorld,
    start_region: Region,
    goal_region: Region,
    n: usize,
    seed: u64,
    max_samples: usize,
) -> Vec<Query> {
    region_queries(world, start_region, goal_region, n, seed, max_samples, true)
}

/// Like [`blocked_queries`], keeping free straight edges too unless `require_blocked`.
pub fn region_queries(
    world: &CollisionWorld,
    start_region: Region,
    goal_region: Region,
    n: usize,
    seed: u64,
    max_samples: usize,
    require_blocked: bool,
) -> Vec<Query> {
    let robot = world.robot();
    let resolution = world.options().edge_resolution;
    let mut rng = SplitMix64::new(seed);
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let mut goals: Vec<Vec<f64>> = Vec::new();
    let mut out = Vec::new();
    for _ in 0..max_samples {
        if out.len() >= n {
            break;
        }
        let q = robot.random_configuration(&mut rng);
        let Ok(tcp) = world.world_from_tcp(&q) else {
            continue;
        };
        let p = tcp.translation;
        let is_start = start_region.contains(p);
        let is_goal = goal_region.contains(p);
        if !(is_start || is_goal) || !world.is_free(&q) {
            continue;
        }
        if is_start {
            starts.push(q);
        } else {
            goals.push(q);
        }
        // Pair the newest start and goal when both exist and the line between them is blocked.
        if let (Some(s), Some(g)) = (starts.last(), goals.last())
            && (!require_blocked || !world.is_edge_free(s, g, resolution))
        {
            out.push(Query {
                start: s.clone(),
                goal: g.clone(),
            });
            starts.pop();
            goals.pop();
        }
    }
    out
}
