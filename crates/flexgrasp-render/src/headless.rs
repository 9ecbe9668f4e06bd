//! Native off-screen rendering: a texture to draw into, its read-back as RGBA8, and PNG files.
//!
//! For the CLI's `flexgrasp render` and the snapshot tests. It blocks on the GPU, so it is not
//! for the browser (where reading back needs a poll loop that yields to the page). Without a GPU
//! it runs on a software Vulkan driver such as Mesa's lavapipe.

use std::future::Future;
use std::io::{BufRead, Seek, Write};
use std::path::Path;
use std::pin::pin;
use std::task::{Context, Poll, Waker};

use crate::camera::OrbitCamera;
use crate::context::{BackendPreference, GpuContext};
use crate::error::RenderError;
use crate::renderer::{Renderer, check_target_size};
use crate::scene::Scene;

/// Runs a future to completion on this thread. wgpu's native futures (adapter, device) are
/// ready at once, so this is enough for them; it is not a general executor.
pub fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = pin!(future);
    let mut context = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(output) = future.as_mut().poll(&mut context) {
            return output;
        }
        std::thread::yield_now();
    }
}

/// An image of 8-bit sRGB RGBA pixels, rows top to bottom without padding.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RgbaImage {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// `width * height * 4` bytes.
    pub pixels: Vec<u8>,
}

impl RgbaImage {
    /// A transparent black image.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![0; width as usize * height as usize * 4],
        }
    }

    /// The pixel at column `x`, row `y` (from the top); `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let start = (y as usize * self.width as usize + x as usize) * 4;
        let p = self.pixels.get(start..start + 4)?;
        Some([p[0], p[1], p[2], p[3]])
    }

    /// Writes the image as an RGBA PNG (tagged sRGB).
    pub fn encode_png(&self, writer: impl Write) -> Result<(), RenderError> {
        let mut encoder = png::Encoder::new(writer, self.width, self.height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = encoder.write_header().map_err(png_error)?;
        writer.write_image_data(&self.pixels).map_err(png_error)?;
        writer.finish().map_err(png_error)
    }

    /// Writes the image to a PNG file.
    pub fn write_png(&self, path: &Path) -> Result<(), RenderError> {
        let io = |source| RenderError::Io {
            path: path.to_owned(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut writer = std::io::BufWriter::new(file);
        self.encode_png(&mut writer)?;
        writer.flush().map_err(io)
    }

    /// Reads an 8-bit RGB or RGBA PNG (RGB gets opaque alpha).
    pub fn decode_png(reader: impl BufRead + Seek) -> Result<Self, RenderError> {
        let mut decoder = png::Decoder::new(reader);
        decoder.set_transformations(png::Transformations::EXPAND);
        let mut reader = decoder.read_info().map_err(png_error)?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| RenderError::Png("image too large".to_owned()))?;
        let mut buffer = vec![0; size];
        let frame = reader.next_frame(&mut buffer).map_err(png_error)?;
        buffer.truncate(frame.buffer_size());
        let pixels = match (frame.color_type, frame.bit_depth) {
            (png::ColorType::Rgba, png::BitDepth::Eight) => buffer,
            (png::ColorType::Rgb, png::BitDepth::Eight) => buffer
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1], p[2], u8::MAX])
                .collect(),
            (color, depth) => {
                return Err(RenderError::Png(format!(
                    "expected 8-bit RGB or RGBA, found {color:?} at {depth:?}"
                )));
            }
        };
        Ok(Self {
            width: frame.width,
            height: frame.height,
            pixels,
        })
    }

    /// Reads a PNG file.
    pub fn read_png(path: &Path) -> Result<Self, RenderError> {
        let file = std::fs::File::open(path).map_err(|source| RenderError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::decode_png(std::io::BufReader::new(file))
    }
}

fn png_error(error: impl std::fmt::Display) -> RenderError {
    RenderError::Png(error.to_string())
}

/// A texture to render into and a buffer to read it back through.
#[derive(Debug)]
pub struct OffscreenTarget {
    texture: wgpu::Texture,
    readback: wgpu::Buffer,
    padded_bytes_per_row: u32,
}

impl OffscreenTarget {
    /// The colour format: 8-bit sRGB RGBA, as PNG files store it.
    pub const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

    /// A target of `width` × `height` pixels.
    pub fn new(context: &GpuContext, width: u32, height: u32) -> Result<Self, RenderError> {
        let device = context.device();
        check_target_size(device, width, height)?;
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("offscreen target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: Self::FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        // Copies need rows padded to 256 bytes.
        let padded_bytes_per_row = (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("offscreen read-back"),
            size: u64::from(padded_bytes_per_row) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(Self {
            texture,
            readback,
            padded_bytes_per_row,
        })
    }

    /// The texture (for [`Renderer::render`]).
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// Width and height (px).
    pub fn size(&self) -> (u32, u32) {
        (self.texture.width(), self.texture.height())
    }

    /// Records the copy of the texture into the read-back buffer.
    pub fn encode_copy(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_bytes_per_row),
                    rows_per_image: Some(self.texture.height()),
                },
            },
            self.texture.size(),
        );
    }

    /// Waits for submitted work and copies the read-back buffer (filled by
    /// [`OffscreenTarget::encode_copy`]) into `image`, reusing its allocation.
    pub fn read_into(
        &self,
        context: &GpuContext,
        image: &mut RgbaImage,
    ) -> Result<(), RenderError> {
        let (width, height) = self.size();
        let slice = self.readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            // The receiver waits below; if it is gone there is no one to tell.
            let _ = sender.send(result);
        });
        context.device().poll(wgpu::PollType::wait_indefinitely())?;
        receiver
            .recv()
            .map_err(|_| RenderError::Readback("the map callback never ran".to_owned()))?
            .map_err(|error| RenderError::Readback(error.to_string()))?;
        {
            let mapped = slice
                .get_mapped_range()
                .map_err(|error| RenderError::Readback(error.to_string()))?;
            let row_bytes = width as usize * 4;
            image.width = width;
            image.height = height;
            image.pixels.clear();
            for row in mapped
                .chunks_exact(self.padded_bytes_per_row as usize)
                .take(height as usize)
            {
                image.pixels.extend_from_slice(&row[..row_bytes]);
            }
        }
        self.readback.unmap();
        Ok(())
    }
}

/// Everything for rendering scenes to images natively: a GPU context, a renderer, a target that
/// is kept while the size stays the same, and the image it reads back into.
#[derive(Debug)]
pub struct HeadlessRenderer {
    context: GpuContext,
    renderer: Renderer,
    target: Option<OffscreenTarget>,
    image: RgbaImage,
}

impl HeadlessRenderer {
    /// Opens the GPU (see [`GpuContext::new_headless`]) and builds a renderer for
    /// [`OffscreenTarget::FORMAT`]. Fails with [`RenderError::NoAdapter`] without a driver.
    pub fn new(preference: BackendPreference) -> Result<Self, RenderError> {
        let context = block_on(GpuContext::new_headless(preference))?;
        let renderer = Renderer::new(&context, OffscreenTarget::FORMAT);
        Ok(Self {
            context,
            renderer,
            target: None,
            image: RgbaImage::default(),
        })
    }

    /// The GPU context.
    pub fn context(&self) -> &GpuContext {
        &self.context
    }

    /// The renderer, to upload and recolour meshes.
    pub fn renderer(&mut self) -> &mut Renderer {
        &mut self.renderer
    }

    /// Renders `scene` at `width` × `height` and reads it back; the image is valid until the next
    /// call.
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &OrbitCamera,
        width: u32,
        height: u32,
    ) -> Result<&RgbaImage, RenderError> {
        let target = match self.target.take() {
            Some(target) if target.size() == (width, height) => target,
            _ => OffscreenTarget::new(&self.context, width, height)?,
        };
        let target = self.target.insert(target);
        let mut encoder =
            self.context
                .device()
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("headless frame"),
                });
        self.renderer
            .encode(&mut encoder, scene, camera, target.texture())?;
        target.encode_copy(&mut encoder);
        self.context.queue().submit([encoder.finish()]);
        target.read_into(&self.context, &mut self.image)?;
        Ok(&self.image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip() {
        let mut image = RgbaImage::new(3, 2);
        image.pixels[4..8].copy_from_slice(&[10, 20, 30, 255]);
        let mut bytes = Vec::new();
        image.encode_png(&mut bytes).expect("encode");
        let decoded = RgbaImage::decode_png(std::io::Cursor::new(bytes)).expect("decode");
        assert_eq!(decoded, image);
        assert_eq!(decoded.pixel(1, 0), Some([10, 20, 30, 255]));
        assert_eq!(decoded.pixel(3, 0), None);
    }

    #[test]
    fn block_on_runs_ready_futures() {
        assert_eq!(block_on(async { 7 }), 7);
    }
}
