//! Three-finger candidates.

use super::{Candidates, GraspError, GraspMesh, GraspOptions};
use crate::gripper::Gripper;

/// Three-finger candidates.
pub fn candidates(
    _mesh: &GraspMesh<'_>,
    _gripper: &Gripper,
    _mode: usize,
    _options: &GraspOptions,
) -> Result<Candidates, GraspError> {
    Err(GraspError::BadMesh("todo".into()))
}
