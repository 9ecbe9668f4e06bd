//! OFF loader.
use super::{LoadOptions, LoadedMesh, MeshError};

/// Loads OFF bytes.
pub fn load_off(_bytes: &[u8], _options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    todo!()
}
