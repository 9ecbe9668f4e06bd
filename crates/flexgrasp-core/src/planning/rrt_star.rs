//! RRT* (being built).

use super::{Budget, Exhausted, Found, NotFound, Planner, PlannerOptions, Space};
use crate::robot::SplitMix64;

/// RRT* (being built: finds nothing yet).
#[derive(Debug, Clone)]
pub struct RrtStar {}

impl RrtStar {
    /// A planner with `options`.
    pub fn new(_options: &PlannerOptions) -> Self {
        Self {}
    }
}

impl Planner for RrtStar {
    fn name(&self) -> &'static str {
        "rrt-star"
    }

    fn search(
        &mut self,
        _space: &Space<'_>,
        _start: &[f64],
        _goal: &[f64],
        _rng: &mut SplitMix64,
        _budget: &Budget<'_>,
    ) -> Result<Found, NotFound> {
        Err(NotFound {
            reason: Exhausted::Iterations,
            iterations: 0,
            samples: 0,
        })
    }
}
