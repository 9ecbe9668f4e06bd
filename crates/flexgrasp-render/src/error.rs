//! The renderer's error type: what can fail when starting the GPU, uploading, rendering or saving.
//!
//! Validation mistakes inside wgpu (a wrong buffer usage, say) are bugs of this crate and panic in
//! wgpu's own error handler; everything a caller can cause or a machine can lack is a
//! [`RenderError`].

use crate::context::BackendPreference;
use crate::scene::MeshId;

/// An error of the renderer, with a message that says what to do about it. Where wgpu gave a
/// reason, it is the error's [`std::error::Error::source`] (print the chain, e.g. `{:#}` with
/// anyhow).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No graphics adapter for the requested backends: no GPU driver, or (in a browser) no
    /// WebGPU/WebGL2. Natively without a GPU, install a software Vulkan driver (Debian:
    /// `mesa-vulkan-drivers` and `libvulkan1`, which provide lavapipe).
    #[error(
        "no graphics adapter for backend preference {preference:?}; on a machine without a GPU \
         install a software Vulkan driver (Debian: apt-get install mesa-vulkan-drivers \
         libvulkan1), in a browser try ?renderer=webgl"
    )]
    NoAdapter {
        /// The backends that were asked for.
        preference: BackendPreference,
        /// wgpu's reason.
        source: wgpu::RequestAdapterError,
    },
    /// The adapter refused to create a device with the limits the renderer needs.
    #[error("the graphics adapter {adapter} cannot create a device")]
    RequestDevice {
        /// The adapter's name.
        adapter: String,
        /// wgpu's reason.
        source: wgpu::RequestDeviceError,
    },
    /// A [`MeshId`] that this renderer did not hand out, or whose mesh was removed.
    #[error("unknown mesh {0:?}: it was never uploaded to this renderer or has been removed")]
    UnknownMesh(MeshId),
    /// A face range outside the mesh, in a colour or highlight update.
    #[error(
        "faces {first_face}..{end} are outside mesh {mesh:?}, which has {face_count} faces",
        end = first_face + count
    )]
    FaceRange {
        /// The mesh.
        mesh: MeshId,
        /// The first face of the update.
        first_face: usize,
        /// The number of faces in the update.
        count: usize,
        /// The faces the mesh has.
        face_count: usize,
    },
    /// A mesh whose vertex buffer would exceed the device's largest buffer.
    #[error(
        "a mesh of {faces} faces needs a {bytes}-byte vertex buffer, more than this device's \
         {max_bytes} bytes: decimate it first"
    )]
    MeshTooLarge {
        /// Faces of the mesh.
        faces: usize,
        /// Bytes its vertex buffer needs.
        bytes: u64,
        /// The device's limit.
        max_bytes: u64,
    },
    /// A render target of zero size or larger than the device allows.
    #[error("render target size {width}x{height} is not in 1..={max} pixels per side")]
    TargetSize {
        /// Requested width (px).
        width: u32,
        /// Requested height (px).
        height: u32,
        /// The device's largest texture side (px).
        max: u32,
    },
    /// A target texture whose format differs from the one the renderer was built for.
    #[error("render target format {actual:?} differs from the renderer's {expected:?}")]
    TargetFormat {
        /// The renderer's colour format.
        expected: wgpu::TextureFormat,
        /// The target's format.
        actual: wgpu::TextureFormat,
    },
    /// Waiting for the GPU failed (device lost or timeout) while reading an image back.
    #[error("waiting for the GPU failed")]
    Poll(#[from] wgpu::PollError),
    /// Mapping the read-back buffer failed.
    #[error("reading the rendered image back from the GPU failed: {0}")]
    Readback(String),
    /// Encoding or decoding a PNG failed.
    #[cfg(not(target_arch = "wasm32"))]
    #[error("PNG: {0}")]
    Png(String),
    /// Reading or writing a file failed.
    #[cfg(not(target_arch = "wasm32"))]
    #[error("{path}: cannot read or write the file")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The reason.
        source: std::io::Error,
    },
}
