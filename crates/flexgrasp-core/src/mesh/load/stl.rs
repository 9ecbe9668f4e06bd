//! STL loader.
use super::{LoadOptions, LoadedMesh, MeshError};

/// Loads STL bytes.
pub fn load_stl(_bytes: &[u8], _options: &LoadOptions) -> Result<LoadedMesh, MeshError> {
    todo!()
}
