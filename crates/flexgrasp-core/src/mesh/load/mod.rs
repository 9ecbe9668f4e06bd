//! Loading meshes from bytes (the browser has no file system): Wavefront OBJ + MTL, OFF and STL.
//!
//! Every loader returns a [`LoadedMesh`] (the cleaned [`TriangleMesh`] plus warnings) or a typed
//! [`MeshError`] that names the format, the line and the face where it can. Nothing here panics on
//! bad input; inputs with more faces than [`LoadOptions::max_faces`] are refused before the work is
//! done.

mod obj;
mod off;
mod stl;

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{MeshWarning, TriangleMesh};

pub use obj::load_obj;
pub use off::load_off;
pub use stl::load_stl;

/// Default cap on faces a loader accepts.
pub const DEFAULT_MAX_FACES: usize = 2_000_000;

/// The mesh file formats flexgrasp reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// Wavefront OBJ (with optional MTL materials).
    Obj,
    /// Object File Format, optionally with per-face colours (Klamp't terrains).
    Off,
    /// STL, binary or ASCII.
    Stl,
}

impl fmt::Display for MeshFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MeshFormat::Obj => "OBJ",
            MeshFormat::Off => "OFF",
            MeshFormat::Stl => "STL",
        })
    }
}

impl MeshFormat {
    /// The format a file name's extension names (case-insensitive), if any.
    pub fn from_file_name(name: &str) -> Option<MeshFormat> {
        let extension = name.rsplit_once('.')?.1.to_ascii_lowercase();
        match extension.as_str() {
            "obj" => Some(MeshFormat::Obj),
            "off" => Some(MeshFormat::Off),
            "stl" => Some(MeshFormat::Stl),
            _ => None,
        }
    }
}

/// Limits a loader applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoadOptions {
    /// Inputs with more faces than this are refused with [`MeshError::TooManyFaces`].
    pub max_faces: usize,
}

impl LoadOptions {
    /// Fails with [`MeshError::TooManyFaces`] when `faces` exceeds [`LoadOptions::max_faces`].
    pub fn check_face_count(&self, format: MeshFormat, faces: usize) -> Result<(), MeshError> {
        if faces > self.max_faces {
            return Err(MeshError::TooManyFaces {
                format: Some(format),
                faces,
                max: self.max_faces,
            });
        }
        Ok(())
    }
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            max_faces: DEFAULT_MAX_FACES,
        }
    }
}

/// A loaded mesh and what the loader had to fix or skip on the way.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedMesh {
    /// The cleaned mesh.
    pub mesh: TriangleMesh,
    /// Dropped faces, unreadable materials and similar, in plain words via `Display`.
    pub warnings: Vec<MeshWarning>,
}

/// Why a mesh could not be loaded or built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeshError {
    /// The bytes are not a mesh of the expected format at all.
    #[error("not a {format} mesh: {reason}")]
    NotAMesh {
        /// The expected format.
        format: MeshFormat,
        /// What was found instead.
        reason: String,
    },
    /// The file name does not say which format it is.
    #[error("unknown mesh format for '{name}': expected a .obj, .off or .stl file")]
    UnknownFormat {
        /// The file name given.
        name: String,
    },
    /// The input has no usable face.
    #[error("{}mesh has no faces (after dropping degenerate ones)", prefix(*format, None))]
    Empty {
        /// The format, when known.
        format: Option<MeshFormat>,
    },
    /// A line could not be parsed.
    #[error("{}{message}", prefix(Some(*format), Some(*line)))]
    Parse {
        /// The format.
        format: MeshFormat,
        /// 1-based line number.
        line: usize,
        /// What was wrong, in plain words.
        message: String,
    },
    /// A face refers to a vertex that does not exist.
    #[error("{}face {face} uses vertex index {index}, but there are {vertex_count} vertices", prefix(*format, *line))]
    IndexOutOfRange {
        /// The format, when known.
        format: Option<MeshFormat>,
        /// 1-based line number, when known.
        line: Option<usize>,
        /// 0-based face index.
        face: usize,
        /// The offending index as written (0-based).
        index: i64,
        /// How many vertices there are.
        vertex_count: usize,
    },
    /// A coordinate is NaN or infinite (or beyond single precision's range, which makes it so).
    #[error("{}vertex {vertex} has a coordinate that is not a finite number (NaN, infinite, or beyond ±3.4e38, the single-precision range)", prefix(*format, *line))]
    NonFinite {
        /// The format, when known.
        format: Option<MeshFormat>,
        /// 1-based line number, when known.
        line: Option<usize>,
        /// 0-based vertex index.
        vertex: usize,
    },
    /// The input ends before the data its header announces.
    #[error("truncated {format} file: {detail}")]
    Truncated {
        /// The format.
        format: MeshFormat,
        /// What was expected and what was found.
        detail: String,
    },
    /// More faces than the configured cap.
    #[error("{}mesh has {faces} faces, more than the limit of {max}", prefix(*format, None))]
    TooManyFaces {
        /// The format, when known.
        format: Option<MeshFormat>,
        /// Faces found (or announced).
        faces: usize,
        /// The cap.
        max: usize,
    },
    /// The mesh data is inconsistent in another way.
    #[error("invalid mesh: {reason}")]
    Invalid {
        /// What is inconsistent.
        reason: String,
    },
}

fn prefix(format: Option<MeshFormat>, line: Option<usize>) -> String {
    match (format, line) {
        (Some(f), Some(l)) => format!("{f} line {l}: "),
        (Some(f), None) => format!("{f}: "),
        (None, Some(l)) => format!("line {l}: "),
        (None, None) => String::new(),
    }
}

impl MeshError {
    /// Fills in the format on errors raised while building the mesh, where it was not yet known.
    pub(crate) fn with_format(self, format: MeshFormat) -> MeshError {
        match self {
            MeshError::Empty { format: None } => MeshError::Empty {
                format: Some(format),
            },
            MeshError::IndexOutOfRange {
                format: None,
                line,
                face,
                index,
                vertex_count,
            } => MeshError::IndexOutOfRange {
                format: Some(format),
                line,
                face,
                index,
                vertex_count,
            },
            MeshError::NonFinite {
                format: None,
                line,
                vertex,
            } => MeshError::NonFinite {
                format: Some(format),
                line,
                vertex,
            },
            MeshError::TooManyFaces {
                format: None,
                faces,
                max,
            } => MeshError::TooManyFaces {
                format: Some(format),
                faces,
                max,
            },
            other => other,
        }
    }
}

/// A material library handed to the OBJ loader: its file name and its bytes.
#[derive(Debug, Clone, Copy)]
pub struct MtlFile<'a> {
    /// File name (only the last path component is compared with `mtllib`).
    pub name: &'a str,
    /// The MTL text.
    pub bytes: &'a [u8],
}

/// Loads a mesh of the given format. `mtl_files` is only used for OBJ.
pub fn load_mesh(
    format: MeshFormat,
    bytes: &[u8],
    mtl_files: &[MtlFile<'_>],
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    match format {
        MeshFormat::Obj => load_obj(bytes, mtl_files, options),
        MeshFormat::Off => load_off(bytes, options),
        MeshFormat::Stl => load_stl(bytes, options),
    }
}

/// Loads a mesh whose format is given by its file name's extension.
pub fn load_mesh_named(
    name: &str,
    bytes: &[u8],
    mtl_files: &[MtlFile<'_>],
    options: &LoadOptions,
) -> Result<LoadedMesh, MeshError> {
    let format = MeshFormat::from_file_name(name).ok_or_else(|| MeshError::UnknownFormat {
        name: name.to_owned(),
    })?;
    load_mesh(format, bytes, mtl_files, options)
}
