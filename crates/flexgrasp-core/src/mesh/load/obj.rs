//! OBJ loader.
use super::{LoadOptions, LoadedMesh, MeshError};

/// Loads OBJ bytes.
pub fn load_obj(
    _bytes: &[u8],
    _mtl_files: &[super::MtlFile<'_>],
    _options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    todo!()
}
