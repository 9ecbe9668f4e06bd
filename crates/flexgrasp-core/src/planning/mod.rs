//! Motion planning in joint space over a [`CollisionWorld`]: collision-free paths between two
//! configurations of the active robot, by one of five sampling planners behind the [`Planner`]
//! trait (RRT-Connect, SBL, PRM*, Lazy-PRM*, RRT*), then shortcut, then checked in full.
//!
//! **Budgets without clocks.** The core has no clock (wasm has none it could read); a
//! [`Budget`] holds a time limit and the caller's clock (`Instant` in the CLI,
//! `performance.now()` in the page), an iteration limit and a stop signal (for a "Cancel" button).
//! With an iteration limit only, a plan is a pure function of the world, the query and the seed.
//!
//! **Guarantee.** [`plan_path`] returns a path only after [`CollisionWorld::check_path`] has
//! checked every waypoint and every segment at the world's edge resolution, whatever the
//! planner did; a planner's mistake surfaces as [`PlanError::InvalidPath`], never as a
//! colliding path.
//!
//! **Distances** are Euclidean in joint space (rad for revolute joints); path lengths
//! ([`path_length`]) are sums of them.

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use crate::collision::{CollisionWorld, JOINT_LIMIT_TOLERANCE, PathCollision};
use crate::robot::SplitMix64;

pub mod cartesian;
mod nn;
pub mod pick_place;
mod prm;
pub mod queries;
mod rrt_connect;
mod rrt_star;
mod sbl;
pub mod shortcut;
#[cfg(test)]
mod tests;
pub mod trajectory;

pub use nn::Nodes;
pub use prm::Prm;
pub use rrt_connect::RrtConnect;
pub use rrt_star::RrtStar;
pub use sbl::Sbl;
pub use trajectory::Trajectory;

/// What stops a search: a time limit read from the caller's clock, an iteration limit, a stop
/// signal. A search checks it once per iteration.
pub struct Budget<'a> {
    timeout_secs: f64,
    max_iterations: u64,
    clock: Option<&'a dyn Fn() -> f64>,
    stop: Option<&'a dyn Fn() -> bool>,
    progress: Option<&'a dyn Fn(&str)>,
    started_secs: f64,
}

impl fmt::Debug for Budget<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Budget")
            .field("timeout_secs", &self.timeout_secs)
            .field("max_iterations", &self.max_iterations)
            .field("clock", &self.clock.is_some())
            .field("stop", &self.stop.is_some())
            .finish()
    }
}

impl<'a> Budget<'a> {
    /// At most `max_iterations` iterations, no time limit: deterministic for a seed.
    pub fn iterations(max_iterations: u64) -> Self {
        Self {
            timeout_secs: f64::INFINITY,
            max_iterations,
            clock: None,
            stop: None,
            progress: None,
            started_secs: 0.0,
        }
    }

    /// At most `timeout_secs` by `clock` (seconds from any origin), counted from now.
    pub fn timed(timeout_secs: f64, clock: &'a dyn Fn() -> f64) -> Self {
        Self {
            timeout_secs,
            max_iterations: u64::MAX,
            started_secs: clock(),
            clock: Some(clock),
            stop: None,
            progress: None,
        }
    }

    /// The same budget with an iteration limit too.
    pub fn with_max_iterations(mut self, max_iterations: u64) -> Self {
        self.max_iterations = max_iterations;
        self
    }

    /// A copy sharing the clock, deadline and stop signal, with at most `max_iterations`
    /// iterations (for one stage of a longer task).
    pub fn with_iteration_cap(&self, max_iterations: u64) -> Budget<'a> {
        Budget {
            timeout_secs: self.timeout_secs,
            max_iterations: self.max_iterations.min(max_iterations),
            clock: self.clock,
            stop: self.stop,
            progress: self.progress,
            started_secs: self.started_secs,
        }
    }

    /// The same budget, also stopped as soon as `stop` returns true.
    pub fn with_stop(mut self, stop: &'a dyn Fn() -> bool) -> Self {
        self.stop = Some(stop);
        self
    }

    /// The same budget, also telling `progress` which stage a task has reached
    /// (`candidates`, `ik`, `transit`, `transfer`, `retract`; see [`crate::task`]).
    pub fn with_progress(mut self, progress: &'a dyn Fn(&str)) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Tells the progress listener, if any, that `stage` begins.
    pub fn report(&self, stage: &str) {
        if let Some(progress) = self.progress {
            progress(stage);
        }
    }

    /// The time limit (s; infinite when there is none).
    pub fn timeout_secs(&self) -> f64 {
        self.timeout_secs
    }

    /// Seconds since the budget was made (0 without a clock).
    pub fn elapsed_secs(&self) -> f64 {
        self.clock.map_or(0.0, |now| now() - self.started_secs)
    }

    /// Why a search that has run `iterations` iterations must stop now, if it must.
    pub fn exhausted(&self, iterations: u64) -> Option<Exhausted> {
        if iterations >= self.max_iterations {
            return Some(Exhausted::Iterations);
        }
        if self.stop.is_some_and(|stop| stop()) {
            return Some(Exhausted::Stopped);
        }
        if self.timeout_secs.is_finite() && self.elapsed_secs() >= self.timeout_secs {
            return Some(Exhausted::Timeout);
        }
        None
    }
}

/// Which limit of a [`Budget`] ended a search.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exhausted {
    /// The time limit passed.
    Timeout,
    /// The iteration limit was reached.
    Iterations,
    /// The stop signal was raised.
    Stopped,
}

/// The planners, by their command-line names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlannerKind {
    /// Bidirectional RRT with greedy connection (Kuffner & LaValle 2000): `rrt-connect`.
    RrtConnect,
    /// Single-query, Bi-directional, Lazy collision checking (Sánchez & Latombe 2003): `sbl`.
    Sbl,
    /// PRM* with the connection radius shrinking as (log n / n)^(1/d) (Karaman & Frazzoli 2011):
    /// `prm-star`.
    PrmStar,
    /// PRM* whose edges are checked only on the shortest roadmap path (Bohlin & Kavraki 2000):
    /// `lazy-prm-star`.
    LazyPrmStar,
    /// RRT* (Karaman & Frazzoli 2011), optimising the path until the budget ends: `rrt-star`.
    RrtStar,
}

impl PlannerKind {
    /// Every planner, in a fixed order.
    pub const ALL: [PlannerKind; 5] = [
        PlannerKind::RrtConnect,
        PlannerKind::Sbl,
        PlannerKind::PrmStar,
        PlannerKind::LazyPrmStar,
        PlannerKind::RrtStar,
    ];

    /// The command-line name (`rrt-connect`, `sbl`, `prm-star`, `lazy-prm-star`, `rrt-star`).
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::RrtConnect => "rrt-connect",
            PlannerKind::Sbl => "sbl",
            PlannerKind::PrmStar => "prm-star",
            PlannerKind::LazyPrmStar => "lazy-prm-star",
            PlannerKind::RrtStar => "rrt-star",
        }
    }

    /// A new planner of this kind.
    pub fn create(self, options: &PlannerOptions) -> Box<dyn Planner> {
        match self {
            PlannerKind::RrtConnect => Box::new(RrtConnect::new(options)),
            PlannerKind::Sbl => Box::new(Sbl::new(options)),
            PlannerKind::PrmStar => Box::new(Prm::new(options, false)),
            PlannerKind::LazyPrmStar => Box::new(Prm::new(options, true)),
            PlannerKind::RrtStar => Box::new(RrtStar::new(options)),
        }
    }
}

impl fmt::Display for PlannerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A planner name that is not one of [`PlannerKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown planner '{0}': expected rrt-connect, sbl, prm-star, lazy-prm-star or rrt-star")]
pub struct UnknownPlanner(pub String);

impl FromStr for PlannerKind {
    type Err = UnknownPlanner;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PlannerKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownPlanner(s.to_owned()))
    }
}

/// Settings shared by the planners (each uses those that apply to it).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerOptions {
    /// The longest edge a tree grows in one step (rad, Euclidean).
    pub step_rad: f64,
    /// The chance that a tree planner samples the goal instead of a random configuration.
    pub goal_bias: f64,
    /// Whether [`plan_path`] first tries the straight edge from start to goal.
    pub try_direct: bool,
    /// Random shortcut attempts after a path is found (0: none).
    pub shortcut_attempts: usize,
    /// RRT*: keep improving the path until the budget ends (otherwise stop at the first path).
    pub optimise: bool,
    /// RRT*: iterations after the first solution when the budget has no time limit.
    pub optimise_iterations: u64,
    /// PRM*, Lazy-PRM*: configurations sampled per batch before a query is tried.
    pub batch: usize,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        Self {
            step_rad: 1.0,
            goal_bias: 0.05,
            try_direct: true,
            shortcut_attempts: 10,
            optimise: true,
            optimise_iterations: 2_000,
            batch: 200,
        }
    }
}

/// A search's outcome inside [`plan_path`]: a path from start to goal (both included) whose
/// edges the planner has checked, and its statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// Waypoints from start to goal.
    pub path: Vec<Vec<f64>>,
    /// Iterations run.
    pub iterations: u64,
    /// Configurations sampled.
    pub samples: u64,
}

/// Why a search returned no path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotFound {
    /// The limit that ended it.
    pub reason: Exhausted,
    /// Iterations run.
    pub iterations: u64,
    /// Configurations sampled.
    pub samples: u64,
}

/// A joint-space planner. It may keep state between queries on the same world (a roadmap);
/// [`Planner::reset`] drops it when the world changes.
pub trait Planner {
    /// The command-line name.
    fn name(&self) -> &'static str;

    /// Searches a path from `start` to `goal` (both valid and free) in `space`, drawing random
    /// numbers from `rng` and stopping when `budget` says so.
    fn search(
        &mut self,
        space: &Space<'_>,
        start: &[f64],
        goal: &[f64],
        rng: &mut SplitMix64,
        budget: &Budget<'_>,
    ) -> Result<Found, NotFound>;

    /// Forgets what was learnt about the world (nothing for single-query planners).
    fn reset(&mut self) {}
}

/// The configuration space of a world's active robot: limits, sampling, distances, and the
/// collision tests the planners use.
#[derive(Debug)]
pub struct Space<'w> {
    world: &'w CollisionWorld,
    lower: Vec<f64>,
    upper: Vec<f64>,
    resolution: f64,
}

impl<'w> Space<'w> {
    /// The space of `world`'s active robot, edges checked at the world's resolution.
    pub fn new(world: &'w CollisionWorld) -> Self {
        let robot = world.robot();
        let (lower, upper) = (0..robot.dof())
            .map(|v| {
                robot.variable_limits(v).map_or((-1.0, 1.0), |l| {
                    if l.lower.is_finite() && l.upper.is_finite() {
                        (l.lower, l.upper)
                    } else {
                        (-std::f64::consts::PI, std::f64::consts::PI)
                    }
                })
            })
            .unzip();
        Self {
            world,
            lower,
            upper,
            resolution: world.options().edge_resolution,
        }
    }

    /// The collision world.
    pub fn world(&self) -> &'w CollisionWorld {
        self.world
    }

    /// Degrees of freedom.
    pub fn dof(&self) -> usize {
        self.lower.len()
    }

    /// The edge resolution (rad, max-norm).
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The sampling box's lower corner (the joint limits; ±π for continuous joints).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// The sampling box's upper corner.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// The volume of the sampling box (for PRM*'s and RRT*'s radius).
    pub fn volume(&self) -> f64 {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(l, u)| u - l)
            .product()
    }

    /// A uniform random configuration into `q`.
    pub fn sample_into(&self, rng: &mut SplitMix64, q: &mut [f64]) {
        for ((q, l), u) in q.iter_mut().zip(&self.lower).zip(&self.upper) {
            *q = rng.uniform(*l, *u);
        }
    }

    /// Whether `q` is valid and free.
    pub fn is_free(&self, q: &[f64]) -> bool {
        self.world.is_free(q)
    }

    /// Whether the inside of the edge `a`–`b` is free (its ends already checked).
    pub fn edge_free(&self, a: &[f64], b: &[f64]) -> bool {
        self.world.is_edge_interior_free(a, b, self.resolution)
    }

    /// Euclidean joint-space distance.
    pub fn distance(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }

    /// Writes into `out` the point at most `step` from `from` towards `to`; returns whether it is
    /// `to` itself.
    pub fn steer(from: &[f64], to: &[f64], step: f64, out: &mut [f64]) -> bool {
        let d = Self::distance(from, to);
        if d <= step {
            out.copy_from_slice(to);
            return true;
        }
        let t = step / d;
        for ((o, a), b) in out.iter_mut().zip(from).zip(to) {
            *o = a + t * (b - a);
        }
        false
    }
}

/// Which end of a query.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// The start configuration.
    Start,
    /// The goal configuration.
    Goal,
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Endpoint::Start => "start",
            Endpoint::Goal => "goal",
        })
    }
}

/// Why [`plan_path`] returned no path.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// A configuration has the wrong number of values.
    #[error("{which} configuration has {got} values, the robot has {expected} joints")]
    WrongLength {
        /// Start or goal.
        which: Endpoint,
        /// The robot's degrees of freedom.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A configuration value is not finite or outside its joint limits.
    #[error(
        "{which} configuration: joint {joint} = {value} is outside its limits [{lower}, {upper}]"
    )]
    OutOfLimits {
        /// Start or goal.
        which: Endpoint,
        /// The joint's index (0-based).
        joint: usize,
        /// Its value.
        value: f64,
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
    /// The start or goal collides.
    #[error("{which} configuration is in collision: {report}")]
    InCollision {
        /// Start or goal.
        which: Endpoint,
        /// What collides, in words.
        report: String,
    },
    /// The time limit passed before a path was found.
    #[error(
        "no path found within {timeout_secs} s ({iterations} iterations, {samples} samples): \
         the goal may be unreachable from the start, or needs a longer time limit"
    )]
    TimedOut {
        /// The time limit (s).
        timeout_secs: f64,
        /// Iterations run.
        iterations: u64,
        /// Configurations sampled.
        samples: u64,
    },
    /// The iteration limit was reached before a path was found.
    #[error("no path found in {iterations} iterations ({samples} samples)")]
    IterationLimit {
        /// Iterations run.
        iterations: u64,
        /// Configurations sampled.
        samples: u64,
    },
    /// The stop signal was raised.
    #[error("planning was stopped after {iterations} iterations")]
    Stopped {
        /// Iterations run.
        iterations: u64,
    },
    /// The planner's path failed the final full check (a bug in a planner, never a returned
    /// path).
    #[error("internal error: the {planner} path failed its final check: {collision}")]
    InvalidPath {
        /// The planner.
        planner: &'static str,
        /// Where it collides.
        collision: Box<PathCollision>,
    },
}

impl PlanError {
    /// A short machine-readable kind: `wrong_length`, `out_of_limits`, `start_in_collision`,
    /// `goal_in_collision`, `timed_out`, `iteration_limit`, `stopped`, `invalid_path`.
    pub fn kind(&self) -> &'static str {
        match self {
            PlanError::WrongLength { .. } => "wrong_length",
            PlanError::OutOfLimits { .. } => "out_of_limits",
            PlanError::InCollision {
                which: Endpoint::Start,
                ..
            } => "start_in_collision",
            PlanError::InCollision { .. } => "goal_in_collision",
            PlanError::TimedOut { .. } => "timed_out",
            PlanError::IterationLimit { .. } => "iteration_limit",
            PlanError::Stopped { .. } => "stopped",
            PlanError::InvalidPath { .. } => "invalid_path",
        }
    }
}

/// A checked path and how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPath {
    /// Waypoints from start to goal; straight joint-space segments between them are free at the
    /// world's edge resolution.
    pub path: Vec<Vec<f64>>,
    /// Length of the path (rad, Euclidean in joint space).
    pub path_length_rad: f64,
    /// Waypoints the planner returned before shortcutting.
    pub raw_waypoints: usize,
    /// Search iterations.
    pub iterations: u64,
    /// Configurations sampled.
    pub samples: u64,
    /// Configuration checks run for this query (search, shortcuts and the final check).
    pub collision_checks: u64,
    /// Whether the straight edge from start to goal was free (no search ran).
    pub direct: bool,
}

/// The length of a joint-space path (sum of Euclidean segment lengths, rad).
pub fn path_length<Q: AsRef<[f64]>>(path: &[Q]) -> f64 {
    path.windows(2)
        .map(|w| Space::distance(w[0].as_ref(), w[1].as_ref()))
        .sum()
}

/// Plans a collision-free path from `start` to `goal` for `world`'s active robot with `planner`:
/// checks the query, tries the straight edge (if [`PlannerOptions::try_direct`]), searches,
/// shortcuts ([`shortcut::shortcut`]) and checks the result in full. Random numbers come from
/// `seed`, so the same seed and an iteration budget give the same path.
pub fn plan_path(
    world: &CollisionWorld,
    start: &[f64],
    goal: &[f64],
    planner: &mut dyn Planner,
    options: &PlannerOptions,
    budget: &Budget<'_>,
    seed: u64,
) -> Result<PlannedPath, PlanError> {
    let checks_before = world.collision_checks();
    let space = Space::new(world);
    for (which, q) in [(Endpoint::Start, start), (Endpoint::Goal, goal)] {
        check_endpoint(world, which, q)?;
    }
    let mut rng = SplitMix64::new(seed);
    let direct = options.try_direct && world.is_edge_interior_free(start, goal, space.resolution);
    let (raw, iterations, samples) = if direct {
        (vec![start.to_vec(), goal.to_vec()], 0, 0)
    } else {
        match planner.search(&space, start, goal, &mut rng, budget) {
            Ok(found) => (found.path, found.iterations, found.samples),
            Err(not_found) => {
                return Err(match not_found.reason {
                    Exhausted::Timeout => PlanError::TimedOut {
                        timeout_secs: budget.timeout_secs(),
                        iterations: not_found.iterations,
                        samples: not_found.samples,
                    },
                    Exhausted::Iterations => PlanError::IterationLimit {
                        iterations: not_found.iterations,
                        samples: not_found.samples,
                    },
                    Exhausted::Stopped => PlanError::Stopped {
                        iterations: not_found.iterations,
                    },
                });
            }
        }
    };
    let raw_waypoints = raw.len();
    let shortened = shortcut::shortcut(&space, raw.clone(), options.shortcut_attempts, &mut rng);
    // A shortcut's ends lie inside checked segments, between their samples; if the full check
    // at those new sample points finds a collision, the planner's own path (checked at exactly
    // the samples the full check uses) is returned instead.
    let path = if world.check_path(&shortened).is_ok() {
        shortened
    } else {
        if let Err(collision) = world.check_path(&raw) {
            return Err(PlanError::InvalidPath {
                planner: planner.name(),
                collision: Box::new(collision),
            });
        }
        raw
    };
    Ok(PlannedPath {
        path_length_rad: path_length(&path),
        path,
        raw_waypoints,
        iterations,
        samples,
        collision_checks: world.collision_checks() - checks_before,
        direct,
    })
}

/// Checks that `q` has the robot's length, lies within its limits and is free.
fn check_endpoint(world: &CollisionWorld, which: Endpoint, q: &[f64]) -> Result<(), PlanError> {
    let robot = world.robot();
    if q.len() != robot.dof() {
        return Err(PlanError::WrongLength {
            which,
            expected: robot.dof(),
            got: q.len(),
        });
    }
    for (joint, &value) in q.iter().enumerate() {
        let limits = robot.variable_limits(joint);
        let (lower, upper) =
            limits.map_or((f64::NEG_INFINITY, f64::INFINITY), |l| (l.lower, l.upper));
        if !value.is_finite() || limits.is_some_and(|l| !l.contains(value, JOINT_LIMIT_TOLERANCE)) {
            return Err(PlanError::OutOfLimits {
                which,
                joint,
                value,
                lower,
                upper,
            });
        }
    }
    let report = world.check(q);
    if !report.is_free() {
        return Err(PlanError::InCollision {
            which,
            report: report.to_string(),
        });
    }
    Ok(())
}
