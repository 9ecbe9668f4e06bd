//! Time parametrisation of a joint-space path for playback: every segment is driven along its
//! straight line with a trapezoidal (or, when short, triangular) speed profile that starts and
//! ends at rest and keeps every joint within its velocity and acceleration limits. Since motion
//! stays on the checked straight segments, a collision-free path stays collision-free in time.

use thiserror::Error;

use crate::robot::RobotModel;

/// Seconds a joint takes to reach its top speed when no acceleration limit is known.
pub const DEFAULT_ACCELERATION_TIME_SECS: f64 = 0.25;

/// Why a path could not be timed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// The path has no waypoint.
    #[error("the path is empty")]
    Empty,
    /// Waypoints and limits disagree in length.
    #[error("waypoint {index} has {got} values, the limits have {expected}")]
    WrongLength {
        /// The waypoint.
        index: usize,
        /// Values expected.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A limit is not finite and positive.
    #[error("joint {joint}: {what} limit {value} must be finite and positive")]
    BadLimit {
        /// The joint.
        joint: usize,
        /// "velocity" or "acceleration".
        what: &'static str,
        /// The value.
        value: f64,
    },
}

/// A timed path: waypoint `k` is reached, at rest, at `times_secs[k]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    waypoints: Vec<Vec<f64>>,
    times_secs: Vec<f64>,
    /// Per segment: the time spent accelerating (s) and the top speed in path parameter (1/s).
    profiles: Vec<(f64, f64)>,
}

impl Trajectory {
    /// Times `path` within per-joint `velocity` (rad/s or m/s) and `acceleration` limits.
    pub fn new(
        path: &[Vec<f64>],
        velocity: &[f64],
        acceleration: &[f64],
    ) -> Result<Self, TrajectoryError> {
        if path.is_empty() {
            return Err(TrajectoryError::Empty);
        }
        for (what, limits) in [("velocity", velocity), ("acceleration", acceleration)] {
            for (joint, &value) in limits.iter().enumerate() {
                if !(value.is_finite() && value > 0.0) {
                    return Err(TrajectoryError::BadLimit { joint, what, value });
                }
            }
        }
        let dof = velocity.len();
        for (index, q) in path.iter().enumerate() {
            if q.len() != dof || acceleration.len() != dof {
                return Err(TrajectoryError::WrongLength {
                    index,
                    expected: dof,
                    got: q.len(),
                });
            }
        }
        let mut times_secs = vec![0.0];
        let mut profiles = Vec::with_capacity(path.len().saturating_sub(1));
        for w in path.windows(2) {
            // Path parameter s in [0, 1]; joint j moves by |dq_j| s.
            let (mut speed, mut accel) = (f64::INFINITY, f64::INFINITY);
            for j in 0..dof {
                let dq = (w[1][j] - w[0][j]).abs();
                if dq > 0.0 {
                    speed = speed.min(velocity[j] / dq);
                    accel = accel.min(acceleration[j] / dq);
                }
            }
            let (duration, ramp, top) = if !speed.is_finite() {
                (0.0, 0.0, 0.0)
            } else if speed * speed / accel >= 1.0 {
                // Triangular: accelerate to the middle, decelerate to the end.
                let ramp = (1.0 / accel).sqrt();
                (2.0 * ramp, ramp, accel * ramp)
            } else {
                let ramp = speed / accel;
                (1.0 / speed + ramp, ramp, speed)
            };
            profiles.push((ramp, top));
            let last = times_secs.last().copied().unwrap_or(0.0);
            times_secs.push(last + duration);
        }
        Ok(Self {
            waypoints: path.to_vec(),
            times_secs,
            profiles,
        })
    }

    /// Times `path` within `robot`'s velocity limits, reaching top speed in
    /// [`DEFAULT_ACCELERATION_TIME_SECS`], all speeds scaled by `speed_scale` (1 = full speed).
    pub fn for_robot(
        path: &[Vec<f64>],
        robot: &RobotModel,
        speed_scale: f64,
    ) -> Result<Self, TrajectoryError> {
        let scale = if speed_scale.is_finite() && speed_scale > 0.0 {
            speed_scale
        } else {
            1.0
        };
        let velocity: Vec<f64> = (0..robot.dof())
            .map(|v| {
                let limit = robot.variable_limits(v).map_or(1.0, |l| l.velocity);
                scale * if limit > 0.0 { limit } else { 1.0 }
            })
            .collect();
        let acceleration: Vec<f64> = velocity
            .iter()
            .map(|v| v / DEFAULT_ACCELERATION_TIME_SECS)
            .collect();
        Self::new(path, &velocity, &acceleration)
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Vec<f64>] {
        &self.waypoints
    }

    /// When each waypoint is reached (s; the first at 0).
    pub fn times_secs(&self) -> &[f64] {
        &self.times_secs
    }

    /// The total duration (s).
    pub fn duration_secs(&self) -> f64 {
        self.times_secs.last().copied().unwrap_or(0.0)
    }

    /// The configuration at time `t_secs` (clamped to the trajectory's span).
    pub fn sample(&self, t_secs: f64) -> Vec<f64> {
        let t = t_secs.clamp(0.0, self.duration_secs());
        let k = self
            .times_secs
            .partition_point(|&start| start <= t)
            .saturating_sub(1)
            .min(self.profiles.len().saturating_sub(1));
        let (Some(a), Some(b), Some(&(ramp, top))) = (
            self.waypoints.get(k),
            self.waypoints.get(k + 1),
            self.profiles.get(k),
        ) else {
            return self.waypoints.last().cloned().unwrap_or_default();
        };
        let duration = self.times_secs[k + 1] - self.times_secs[k];
        let local = (t - self.times_secs[k]).clamp(0.0, duration);
        let s = if duration <= 0.0 {
            1.0
        } else {
            let accel = if ramp > 0.0 { top / ramp } else { 0.0 };
            if local < ramp {
                0.5 * accel * local * local
            } else if local > duration - ramp {
                let rest = duration - local;
                1.0 - 0.5 * accel * rest * rest
            } else {
                0.5 * accel * ramp * ramp + top * (local - ramp)
            }
        };
        let s = s.clamp(0.0, 1.0);
        a.iter().zip(b).map(|(a, b)| a + s * (b - a)).collect()
    }

    /// The joint-space path length (rad).
    pub fn path_length_rad(&self) -> f64 {
        super::path_length(&self.waypoints)
    }

    /// The largest speed of any joint over the trajectory, relative to `velocity` (≤ 1 within
    /// the limits), estimated from the profiles.
    pub fn peak_velocity_ratio(&self, velocity: &[f64]) -> f64 {
        let mut peak: f64 = 0.0;
        for (w, &(_, top)) in self.waypoints.windows(2).zip(&self.profiles) {
            for (j, v) in velocity.iter().enumerate() {
                let dq = (w[1][j] - w[0][j]).abs();
                peak = peak.max(dq * top / v);
            }
        }
        peak
    }
}
