//! Cartesian straight-line moves of the tool centre point (approach, lift, descend, retreat):
//! the TCP moves along a line with its orientation fixed; inverse kinematics in "nearby" mode
//! follows it in small steps, each step's joint motion is bounded (no sudden flips of the arm),
//! and every joint-space segment is collision-checked before the path is returned.

use glam::{DAffine3, DVec3};
use thiserror::Error;

use crate::collision::{CollisionWorld, EdgeCollision};
use crate::ik::{self, Constraint, IkMode, IkOptions};

/// Settings of a straight-line move.
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianOptions {
    /// The longest TCP step between two IK solutions (m).
    pub step_m: f64,
    /// The largest joint change allowed between two consecutive steps (rad, max-norm).
    pub max_joint_step_rad: f64,
    /// IK position tolerance (m).
    pub position_tolerance_m: f64,
    /// IK rotation tolerance (rad).
    pub rotation_tolerance_rad: f64,
}

impl Default for CartesianOptions {
    fn default() -> Self {
        Self {
            step_m: 0.01,
            max_joint_step_rad: 0.15,
            position_tolerance_m: 1e-4,
            rotation_tolerance_rad: 1e-3,
        }
    }
}

/// Why a straight-line move failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CartesianError {
    /// The start configuration collides or is invalid.
    #[error("the start configuration is not free: {0}")]
    StartNotFree(String),
    /// IK found no configuration for a point of the line.
    #[error("inverse kinematics failed {distance_m:.3} m along the line: {reason}")]
    Ik {
        /// How far along the line (m).
        distance_m: f64,
        /// The IK error.
        reason: String,
    },
    /// The arm would have to jump between two points of the line.
    #[error(
        "the arm would jump {jump_rad:.3} rad between two points {distance_m:.3} m along the line (a singularity or joint limit)"
    )]
    Jump {
        /// How far along the line (m).
        distance_m: f64,
        /// The joint change (rad, max-norm).
        jump_rad: f64,
    },
    /// A segment collides.
    #[error("collision {distance_m:.3} m along the line: {collision}")]
    Collision {
        /// How far along the line (m).
        distance_m: f64,
        /// Where and what.
        collision: Box<EdgeCollision>,
    },
}

/// Moves the TCP of `world`'s robot from where it is at `start` by `offset_in_world` (m), its
/// orientation fixed. Returns the joint path, `start` first; every segment is free at the
/// world's edge resolution.
pub fn straight_line(
    world: &CollisionWorld,
    start: &[f64],
    offset_in_world: DVec3,
    options: &CartesianOptions,
) -> Result<Vec<Vec<f64>>, CartesianError> {
    let report = world.check(start);
    if !report.is_free() {
        return Err(CartesianError::StartNotFree(report.to_string()));
    }
    let world_from_tcp = world
        .world_from_tcp(start)
        .map_err(|e| CartesianError::StartNotFree(e.to_string()))?;
    let length = offset_in_world.length();
    let steps = ((length / options.step_m.max(1e-4)).ceil() as usize).max(1);
    let (mount, flange_from_tcp) = tcp_link(world);
    let ik_options = IkOptions {
        position_tolerance_m: options.position_tolerance_m,
        rotation_tolerance_rad: options.rotation_tolerance_rad,
        max_restarts: 3,
        mode: IkMode::Nearby,
        ..IkOptions::default()
    };
    let resolution = world.options().edge_resolution;
    let mut path = vec![start.to_vec()];
    for k in 1..=steps {
        let fraction = k as f64 / steps as f64;
        let distance_m = fraction * length;
        let mut target = world_from_tcp;
        target.translation += fraction * offset_in_world;
        let constraint = Constraint::frame_pose(mount, flange_from_tcp, target);
        let previous = path.last().cloned().unwrap_or_default();
        let solution =
            ik::solve(world.robot(), &[constraint], &previous, &ik_options).map_err(|e| {
                CartesianError::Ik {
                    distance_m,
                    reason: e.to_string(),
                }
            })?;
        let jump_rad = previous
            .iter()
            .zip(&solution.q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if jump_rad > options.max_joint_step_rad {
            return Err(CartesianError::Jump {
                distance_m,
                jump_rad,
            });
        }
        if let Err(collision) = world.check_edge(&previous, &solution.q, resolution) {
            return Err(CartesianError::Collision {
                distance_m,
                collision: Box::new(collision),
            });
        }
        path.push(solution.q);
    }
    Ok(path)
}

/// The link the TCP is fixed to and the TCP in its frame.
pub(crate) fn tcp_link(world: &CollisionWorld) -> (usize, DAffine3) {
    let mount = world.mount_link();
    let flange_from_tcp = world
        .gripper()
        .map_or(DAffine3::IDENTITY, |g| g.flange_from_tcp());
    (mount, flange_from_tcp)
}
