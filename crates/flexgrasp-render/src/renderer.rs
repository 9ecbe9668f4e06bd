//! The renderer: GPU meshes, pipelines and the per-frame drawing of a [`Scene`].
//!
//! Meshes are uploaded once ([`Renderer::upload_mesh`]) as non-indexed vertex buffers: each
//! triangle corner carries the face's position, normal and colour, which makes shading flat.
//! Colours live in their own small buffer (4 bytes a corner) that
//! [`Renderer::update_face_colors`] and friends rewrite in place, so painting faces costs a
//! buffer write, not a re-upload. Each drawn instance gets its pose through one dynamic-offset
//! uniform buffer; lines and points are instanced quads of constant screen size. All buffers grow
//! when needed and are reused frame to frame: a steady scene allocates nothing per frame.
//!
//! This module is not for windows or surfaces: the caller hands a target texture (a surface
//! frame in the page, an [`crate::OffscreenTarget`] natively) to [`Renderer::render`].

use flexgrasp_core::mesh::{FORBIDDEN_COLOR, Rgba, TriangleMesh};
use glam::camera::rh::{proj::directx, view::look_at_mat4};
use glam::{Mat4, Vec3};
use wgpu::util::DeviceExt;

use crate::camera::OrbitCamera;
use crate::context::GpuContext;
use crate::error::RenderError;
use crate::scene::{AxisGizmo, FloorGrid, MeshId, Scene};

/// Multisample count of the colour and depth attachments (4 is supported everywhere).
const SAMPLE_COUNT: u32 = 4;
/// Depth format (also WebGL2's `DEPTH_COMPONENT32F`).
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Bytes of the per-frame uniform (see `shaders/common.wgsl`).
const FRAME_UNIFORM_BYTES: u64 = 112;
/// Floats of the per-draw uniform: two matrices and the tint.
const DRAW_UNIFORM_FLOATS: usize = 36;
/// Bytes of one corner of a mesh's geometry buffer: position and normal.
const GEOMETRY_CORNER_BYTES: u64 = 24;
/// Bytes of one corner of a mesh's colour buffer.
const COLOR_CORNER_BYTES: u64 = 4;
/// Bytes of one line instance: start, end, width, colour.
const LINE_INSTANCE_BYTES: u64 = 32;
/// Bytes of one point instance: position, size, colour.
const POINT_INSTANCE_BYTES: u64 = 20;
/// Gap between the axis gizmo and the view's edges (px).
const GIZMO_MARGIN_PX: f32 = 8.0;
/// The gizmo's axis colours.
const AXIS_COLORS: [Rgba; 3] = [
    Rgba::rgb(0.9, 0.1, 0.08),
    Rgba::rgb(0.15, 0.75, 0.1),
    Rgba::rgb(0.12, 0.3, 1.0),
];

/// Draws [`Scene`]s into textures of one colour format. See the module documentation.
#[derive(Debug)]
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    format: wgpu::TextureFormat,
    encode_srgb: bool,
    pipelines: Pipelines,
    frame: FrameUniform,
    gizmo_frame: FrameUniform,
    draw_layout: wgpu::BindGroupLayout,
    draw_buffer: GrowableBuffer,
    draw_bind_group: wgpu::BindGroup,
    draw_stride: u64,
    line_buffer: GrowableBuffer,
    point_buffer: GrowableBuffer,
    meshes: Vec<MeshSlot>,
    attachments: Option<Attachments>,
    scratch: Scratch,
}

#[derive(Debug)]
struct Pipelines {
    mesh: wgpu::RenderPipeline,
    line: wgpu::RenderPipeline,
    point: wgpu::RenderPipeline,
    /// Lines drawn over everything (the gizmo).
    overlay_line: wgpu::RenderPipeline,
}

#[derive(Debug)]
struct FrameUniform {
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

#[derive(Debug)]
struct MeshSlot {
    generation: u32,
    mesh: Option<GpuMesh>,
}

#[derive(Debug)]
struct GpuMesh {
    geometry: wgpu::Buffer,
    colors: wgpu::Buffer,
    /// The colour buffer's content per face (rgb linear, a = highlight), to rewrite ranges.
    face_colors: Vec<[u8; 4]>,
    bounds: (Vec3, Vec3),
}

#[derive(Debug)]
struct Attachments {
    size: (u32, u32),
    color: wgpu::TextureView,
    depth: wgpu::TextureView,
}

/// Per-frame staging, kept to reuse its capacity.
#[derive(Debug, Default)]
struct Scratch {
    draws: Vec<f32>,
    lines: Vec<[u32; 8]>,
    points: Vec<[u32; 5]>,
    corner_colors: Vec<[u8; 4]>,
}

/// A GPU buffer that is replaced by a larger one when it is too small.
#[derive(Debug)]
struct GrowableBuffer {
    buffer: wgpu::Buffer,
    label: &'static str,
    usage: wgpu::BufferUsages,
}

impl GrowableBuffer {
    fn new(
        device: &wgpu::Device,
        label: &'static str,
        usage: wgpu::BufferUsages,
        bytes: u64,
    ) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        Self {
            buffer: create_buffer(device, label, usage, bytes),
            label,
            usage,
        }
    }

    /// Makes room for `bytes`; returns whether the buffer was replaced.
    fn reserve(&mut self, device: &wgpu::Device, bytes: u64) -> bool {
        if bytes <= self.buffer.size() {
            return false;
        }
        let size = bytes.checked_next_power_of_two().unwrap_or(bytes);
        self.buffer = create_buffer(device, self.label, self.usage, size);
        true
    }
}

fn create_buffer(
    device: &wgpu::Device,
    label: &str,
    usage: wgpu::BufferUsages,
    bytes: u64,
) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT),
        usage,
        mapped_at_creation: false,
    })
}

impl Renderer {
    /// A renderer for targets of colour `format` (a surface's format, or
    /// [`crate::OffscreenTarget::FORMAT`]). Shading happens in linear light; for a target that is
    /// not sRGB the shaders encode the output themselves.
    pub fn new(context: &GpuContext, format: wgpu::TextureFormat) -> Self {
        let device = context.device().clone();
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[uniform_entry(false, FRAME_UNIFORM_BYTES)],
        });
        let draw_uniform_bytes = (DRAW_UNIFORM_FLOATS * 4) as u64;
        let draw_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("draw"),
            entries: &[uniform_entry(true, draw_uniform_bytes)],
        });
        let alignment = u64::from(device.limits().min_uniform_buffer_offset_alignment).max(1);
        let draw_stride = draw_uniform_bytes.next_multiple_of(alignment);
        let draw_buffer = GrowableBuffer::new(
            &device,
            "draw uniforms",
            wgpu::BufferUsages::UNIFORM,
            draw_stride * 16,
        );
        let draw_bind_group = draw_bind_group(&device, &draw_layout, &draw_buffer.buffer);
        let pipelines = Pipelines::new(&device, format, &frame_layout, &draw_layout);
        Self {
            frame: FrameUniform::new(&device, &frame_layout, "frame"),
            gizmo_frame: FrameUniform::new(&device, &frame_layout, "gizmo frame"),
            line_buffer: GrowableBuffer::new(
                &device,
                "line instances",
                wgpu::BufferUsages::VERTEX,
                LINE_INSTANCE_BYTES * 256,
            ),
            point_buffer: GrowableBuffer::new(
                &device,
                "point instances",
                wgpu::BufferUsages::VERTEX,
                POINT_INSTANCE_BYTES * 64,
            ),
            queue: context.queue().clone(),
            encode_srgb: !format.is_srgb(),
            format,
            pipelines,
            draw_layout,
            draw_buffer,
            draw_bind_group,
            draw_stride,
            meshes: Vec::new(),
            attachments: None,
            scratch: Scratch::default(),
            device,
        }
    }

    /// The colour format of the targets this renderer draws into.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Uploads a mesh: forbidden faces red, the others in their own colour.
    pub fn upload_mesh(&mut self, mesh: &TriangleMesh) -> Result<MeshId, RenderError> {
        let faces = mesh.face_count();
        let corners = 3 * faces as u64;
        let bytes = corners * GEOMETRY_CORNER_BYTES;
        let max_bytes = self.device.limits().max_buffer_size;
        if bytes > max_bytes {
            return Err(RenderError::MeshTooLarge {
                faces,
                bytes,
                max_bytes,
            });
        }
        let mut geometry = Vec::with_capacity(18 * faces);
        for (face, triangle) in mesh.triangles().iter().enumerate() {
            let normal = mesh.normals()[face];
            for &index in triangle {
                let p = mesh.positions()[index as usize];
                geometry.extend_from_slice(&[p.x, p.y, p.z, normal.x, normal.y, normal.z]);
            }
        }
        let face_colors: Vec<[u8; 4]> = mesh
            .colors()
            .iter()
            .zip(mesh.forbidden())
            .map(|(&color, &forbidden)| {
                unorm8(if forbidden { FORBIDDEN_COLOR } else { color }, false)
            })
            .collect();
        let corner_colors: Vec<[u8; 4]> = face_colors.iter().flat_map(|&c| [c; 3]).collect();
        let gpu = GpuMesh {
            geometry: self
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh geometry"),
                    contents: bytemuck::cast_slice(&geometry),
                    usage: wgpu::BufferUsages::VERTEX,
                }),
            colors: self
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("mesh colours"),
                    contents: bytemuck::cast_slice(&corner_colors),
                    usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                }),
            face_colors,
            bounds: mesh.bounds(),
        };
        let free = self.meshes.iter().position(|slot| slot.mesh.is_none());
        let slot = match free {
            Some(slot) => slot,
            None => {
                self.meshes.push(MeshSlot {
                    generation: 0,
                    mesh: None,
                });
                self.meshes.len() - 1
            }
        };
        let entry = &mut self.meshes[slot];
        entry.generation = entry.generation.wrapping_add(1);
        entry.mesh = Some(gpu);
        Ok(MeshId {
            // Slots are bounded by memory long before u32::MAX meshes.
            slot: u32::try_from(slot).unwrap_or(u32::MAX),
            generation: entry.generation,
        })
    }

    /// Frees a mesh's GPU buffers. Returns whether it existed.
    pub fn remove_mesh(&mut self, mesh: MeshId) -> bool {
        match self.meshes.get_mut(mesh.slot as usize) {
            Some(slot) if slot.generation == mesh.generation && slot.mesh.is_some() => {
                slot.mesh = None;
                true
            }
            _ => false,
        }
    }

    /// The number of faces of an uploaded mesh.
    pub fn face_count(&self, mesh: MeshId) -> Result<usize, RenderError> {
        Ok(self.mesh(mesh)?.face_colors.len())
    }

    /// The axis-aligned bounds `(min, max)` of an uploaded mesh, in its own frame (m).
    pub fn mesh_bounds(&self, mesh: MeshId) -> Result<(Vec3, Vec3), RenderError> {
        Ok(self.mesh(mesh)?.bounds)
    }

    /// Recolours faces `first_face..first_face + colors.len()` (keeping their highlight), by
    /// rewriting that range of the mesh's colour buffer.
    pub fn update_face_colors(
        &mut self,
        mesh: MeshId,
        first_face: usize,
        colors: &[Rgba],
    ) -> Result<(), RenderError> {
        let gpu = self.mesh_mut(mesh)?;
        let range = check_range(mesh, gpu, first_face, colors.len())?;
        for (stored, &color) in gpu.face_colors[range].iter_mut().zip(colors) {
            let highlight = stored[3] != 0;
            *stored = unorm8(color, highlight);
        }
        self.write_face_colors(mesh, first_face, colors.len())
    }

    /// Paints the listed faces (in any order) one colour, e.g. a brush stroke, with one buffer
    /// write covering the lowest to the highest face.
    pub fn paint_faces(
        &mut self,
        mesh: MeshId,
        faces: &[usize],
        color: Rgba,
    ) -> Result<(), RenderError> {
        let (Some(&low), Some(&high)) = (faces.iter().min(), faces.iter().max()) else {
            return Ok(());
        };
        let gpu = self.mesh_mut(mesh)?;
        check_range(mesh, gpu, low, high - low + 1)?;
        for &face in faces {
            let highlight = gpu.face_colors[face][3] != 0;
            gpu.face_colors[face] = unorm8(color, highlight);
        }
        self.write_face_colors(mesh, low, high - low + 1)
    }

    /// Sets or clears the highlight of faces `first_face..first_face + highlighted.len()` (a
    /// yellow overlay, e.g. for the faces under the brush).
    pub fn update_face_highlights(
        &mut self,
        mesh: MeshId,
        first_face: usize,
        highlighted: &[bool],
    ) -> Result<(), RenderError> {
        let gpu = self.mesh_mut(mesh)?;
        let range = check_range(mesh, gpu, first_face, highlighted.len())?;
        for (stored, &on) in gpu.face_colors[range].iter_mut().zip(highlighted) {
            stored[3] = if on { u8::MAX } else { 0 };
        }
        self.write_face_colors(mesh, first_face, highlighted.len())
    }

    /// Clears every highlight of a mesh (one write of the highlighted range, none if there is
    /// none).
    pub fn clear_face_highlights(&mut self, mesh: MeshId) -> Result<(), RenderError> {
        let gpu = self.mesh_mut(mesh)?;
        let first = gpu.face_colors.iter().position(|c| c[3] != 0);
        let last = gpu.face_colors.iter().rposition(|c| c[3] != 0);
        let (Some(first), Some(last)) = (first, last) else {
            return Ok(());
        };
        for stored in &mut gpu.face_colors[first..=last] {
            stored[3] = 0;
        }
        self.write_face_colors(mesh, first, last - first + 1)
    }

    fn write_face_colors(
        &mut self,
        mesh: MeshId,
        first_face: usize,
        count: usize,
    ) -> Result<(), RenderError> {
        if count == 0 {
            return Ok(());
        }
        let Some(gpu) = self
            .meshes
            .get(mesh.slot as usize)
            .and_then(|slot| slot.mesh.as_ref())
        else {
            return Err(RenderError::UnknownMesh(mesh));
        };
        let corners = &mut self.scratch.corner_colors;
        corners.clear();
        corners.extend(
            gpu.face_colors[first_face..first_face + count]
                .iter()
                .flat_map(|&c| [c; 3]),
        );
        let offset = first_face as u64 * 3 * COLOR_CORNER_BYTES;
        self.queue
            .write_buffer(&gpu.colors, offset, bytemuck::cast_slice(corners));
        Ok(())
    }

    fn mesh(&self, mesh: MeshId) -> Result<&GpuMesh, RenderError> {
        self.meshes
            .get(mesh.slot as usize)
            .filter(|slot| slot.generation == mesh.generation)
            .and_then(|slot| slot.mesh.as_ref())
            .ok_or(RenderError::UnknownMesh(mesh))
    }

    fn mesh_mut(&mut self, mesh: MeshId) -> Result<&mut GpuMesh, RenderError> {
        self.meshes
            .get_mut(mesh.slot as usize)
            .filter(|slot| slot.generation == mesh.generation)
            .and_then(|slot| slot.mesh.as_mut())
            .ok_or(RenderError::UnknownMesh(mesh))
    }

    /// Draws `scene` seen by `camera` into `target` (a 2D texture of [`Renderer::format`] with
    /// `RENDER_ATTACHMENT` usage) and submits the work.
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &OrbitCamera,
        target: &wgpu::Texture,
    ) -> Result<(), RenderError> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("flexgrasp frame"),
            });
        self.encode(&mut encoder, scene, camera, target)?;
        self.queue.submit([encoder.finish()]);
        Ok(())
    }

    /// Like [`Renderer::render`], but records the pass into `encoder` for the caller to submit.
    /// Uniform and instance data are queued for upload right away, so submit before encoding the
    /// next frame.
    pub fn encode(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        scene: &Scene,
        camera: &OrbitCamera,
        target: &wgpu::Texture,
    ) -> Result<(), RenderError> {
        if target.format() != self.format {
            return Err(RenderError::TargetFormat {
                expected: self.format,
                actual: target.format(),
            });
        }
        let (width, height) = (target.width(), target.height());
        check_target_size(&self.device, width, height)?;
        for instance in &scene.meshes {
            self.mesh(instance.mesh)?;
        }
        self.ensure_attachments(width, height);
        let viewport = [width as f32, height as f32];
        let clip_from_world = camera.view_proj(viewport[0] / viewport[1]);
        let (right, up, back) = camera.basis();
        let light = (-0.3 * right + 0.6 * up + 0.75 * back).normalize();
        self.write_frame(false, clip_from_world, light, viewport);

        self.stage_draws(scene);
        let lines = self.stage_lines(scene);
        let gizmo = scene
            .axes
            .map(|axes| self.stage_gizmo(&axes, camera, viewport));
        self.stage_points(scene);
        self.upload_staged();

        let Some(attachments) = &self.attachments else {
            return Ok(());
        };
        let target_view = target.create_view(&wgpu::TextureViewDescriptor::default());
        let [r, g, b, _] = scene.background.clamped().0.map(f64::from);
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("scene"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &attachments.color,
                depth_slice: None,
                resolve_target: Some(&target_view),
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear_color(r, g, b, self.encode_srgb)),
                    store: wgpu::StoreOp::Discard,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &attachments.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            ..Default::default()
        });
        pass.set_bind_group(0, &self.frame.bind_group, &[]);

        pass.set_pipeline(&self.pipelines.mesh);
        for (index, instance) in scene.meshes.iter().enumerate() {
            let Ok(gpu) = self.mesh(instance.mesh) else {
                continue;
            };
            // Offsets fit u32: the draw buffer is bounded by the device's buffer size.
            let offset = u32::try_from(index as u64 * self.draw_stride).unwrap_or(u32::MAX);
            pass.set_bind_group(1, &self.draw_bind_group, &[offset]);
            pass.set_vertex_buffer(0, gpu.geometry.slice(..));
            pass.set_vertex_buffer(1, gpu.colors.slice(..));
            pass.draw(0..corner_count(gpu.face_colors.len()), 0..1);
        }

        if !lines.is_empty() {
            pass.set_pipeline(&self.pipelines.line);
            draw_instances(
                &mut pass,
                &self.line_buffer.buffer,
                LINE_INSTANCE_BYTES,
                &lines,
            );
        }
        if !scene.points.is_empty() {
            pass.set_pipeline(&self.pipelines.point);
            draw_instances(
                &mut pass,
                &self.point_buffer.buffer,
                POINT_INSTANCE_BYTES,
                &(0..scene.points.len()),
            );
        }
        if let Some((rect, range)) = gizmo {
            pass.set_viewport(rect[0], rect[1], rect[2], rect[3], 0.0, 1.0);
            pass.set_bind_group(0, &self.gizmo_frame.bind_group, &[]);
            pass.set_pipeline(&self.pipelines.overlay_line);
            draw_instances(
                &mut pass,
                &self.line_buffer.buffer,
                LINE_INSTANCE_BYTES,
                &range,
            );
        }
        Ok(())
    }

    fn ensure_attachments(&mut self, width: u32, height: u32) {
        if self
            .attachments
            .as_ref()
            .is_some_and(|a| a.size == (width, height))
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = |label, format| {
            self.device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: SAMPLE_COUNT,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&wgpu::TextureViewDescriptor::default())
        };
        self.attachments = Some(Attachments {
            size: (width, height),
            color: texture("multisampled colour", self.format),
            depth: texture("depth", DEPTH_FORMAT),
        });
    }

    fn write_frame(&self, gizmo: bool, clip_from_world: Mat4, light: Vec3, viewport: [f32; 2]) {
        let mut data = [0f32; 28];
        data[..16].copy_from_slice(&clip_from_world.to_cols_array());
        data[16..19].copy_from_slice(&light.to_array());
        data[20..24].copy_from_slice(&[
            viewport[0],
            viewport[1],
            1.0 / viewport[0],
            1.0 / viewport[1],
        ]);
        data[24] = if self.encode_srgb { 1.0 } else { 0.0 };
        let uniform = if gizmo {
            &self.gizmo_frame
        } else {
            &self.frame
        };
        self.queue
            .write_buffer(&uniform.buffer, 0, bytemuck::cast_slice(&data));
    }

    fn stage_draws(&mut self, scene: &Scene) {
        let stride_floats = (self.draw_stride / 4) as usize;
        let draws = &mut self.scratch.draws;
        draws.clear();
        draws.resize(scene.meshes.len() * stride_floats, 0.0);
        for (instance, slot) in scene
            .meshes
            .iter()
            .zip(draws.chunks_exact_mut(stride_floats))
        {
            let world_from_mesh = instance.world_from_mesh;
            let normal_matrix = if world_from_mesh.determinant().abs() > f32::MIN_POSITIVE {
                world_from_mesh.inverse().transpose()
            } else {
                world_from_mesh
            };
            slot[..16].copy_from_slice(&world_from_mesh.to_cols_array());
            slot[16..32].copy_from_slice(&normal_matrix.to_cols_array());
            slot[32..36].copy_from_slice(&instance.tint.clamped().0);
        }
    }

    /// Stages the grid and the scene's lines; returns their instance range.
    fn stage_lines(&mut self, scene: &Scene) -> std::ops::Range<usize> {
        let lines = &mut self.scratch.lines;
        lines.clear();
        if let Some(grid) = &scene.grid {
            stage_grid(lines, grid);
        }
        for line in &scene.lines {
            lines.push(line_instance(
                line.start,
                line.end,
                line.width_px,
                line.color,
            ));
        }
        0..lines.len()
    }

    /// Stages the gizmo's lines after the others and writes its frame uniform; returns its
    /// viewport rectangle and instance range.
    fn stage_gizmo(
        &mut self,
        axes: &AxisGizmo,
        camera: &OrbitCamera,
        viewport: [f32; 2],
    ) -> ([f32; 4], std::ops::Range<usize>) {
        let side = axes.size_px.max(8.0).min(viewport[0].min(viewport[1]));
        let x = GIZMO_MARGIN_PX.min(viewport[0] - side).max(0.0);
        let y = (viewport[1] - side - GIZMO_MARGIN_PX).max(0.0);
        let back = camera.eye_direction();
        let view = look_at_mat4(3.0 * back, Vec3::ZERO, Vec3::Z);
        let projection = directx::orthographic(-1.2, 1.2, -1.2, 1.2, 0.5, 5.5);
        self.write_frame(true, projection * view, back, [side, side]);
        // Drawn over everything without depth, so draw the axis nearest the eye last.
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| back[a].total_cmp(&back[b]));
        let lines = &mut self.scratch.lines;
        let start = lines.len();
        for axis in order {
            let tip = Vec3::AXES[axis];
            lines.push(line_instance(
                Vec3::ZERO,
                tip,
                axes.width_px,
                AXIS_COLORS[axis],
            ));
        }
        ([x, y, side, side], start..lines.len())
    }

    fn stage_points(&mut self, scene: &Scene) {
        let points = &mut self.scratch.points;
        points.clear();
        for point in &scene.points {
            let p = point.position;
            points.push([
                p.x.to_bits(),
                p.y.to_bits(),
                p.z.to_bits(),
                point.size_px.max(0.0).to_bits(),
                packed_color(point.color),
            ]);
        }
    }

    fn upload_staged(&mut self) {
        let draws: &[u8] = bytemuck::cast_slice(&self.scratch.draws);
        if self.draw_buffer.reserve(&self.device, draws.len() as u64) {
            self.draw_bind_group =
                draw_bind_group(&self.device, &self.draw_layout, &self.draw_buffer.buffer);
        }
        let lines: &[u8] = bytemuck::cast_slice(&self.scratch.lines);
        self.line_buffer.reserve(&self.device, lines.len() as u64);
        let points: &[u8] = bytemuck::cast_slice(&self.scratch.points);
        self.point_buffer.reserve(&self.device, points.len() as u64);
        for (buffer, data) in [
            (&self.draw_buffer, draws),
            (&self.line_buffer, lines),
            (&self.point_buffer, points),
        ] {
            if !data.is_empty() {
                self.queue.write_buffer(&buffer.buffer, 0, data);
            }
        }
    }
}

/// Draws instances `range` of a per-instance vertex buffer. The range is applied as a buffer
/// offset rather than a first instance, which WebGL2 lacks.
fn draw_instances(
    pass: &mut wgpu::RenderPass<'_>,
    buffer: &wgpu::Buffer,
    stride: u64,
    range: &std::ops::Range<usize>,
) {
    if range.is_empty() {
        return;
    }
    let start = range.start as u64 * stride;
    let end = range.end as u64 * stride;
    pass.set_vertex_buffer(0, buffer.slice(start..end));
    pass.draw(0..6, 0..u32::try_from(range.len()).unwrap_or(u32::MAX));
}

/// Corners (vertices) of `faces` triangles, saturating (buffers are far smaller).
fn corner_count(faces: usize) -> u32 {
    u32::try_from(faces.saturating_mul(3)).unwrap_or(u32::MAX)
}

fn check_range(
    mesh: MeshId,
    gpu: &GpuMesh,
    first_face: usize,
    count: usize,
) -> Result<std::ops::Range<usize>, RenderError> {
    let face_count = gpu.face_colors.len();
    match first_face.checked_add(count) {
        Some(end) if end <= face_count => Ok(first_face..end),
        _ => Err(RenderError::FaceRange {
            mesh,
            first_face,
            count,
            face_count,
        }),
    }
}

pub(crate) fn check_target_size(
    device: &wgpu::Device,
    width: u32,
    height: u32,
) -> Result<(), RenderError> {
    let max = device.limits().max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(RenderError::TargetSize { width, height, max });
    }
    Ok(())
}

fn stage_grid(lines: &mut Vec<[u32; 8]>, grid: &FloorGrid) {
    let Some((spacing, per_side)) = grid.lines_per_side() else {
        return;
    };
    let extent = spacing * per_side as f32;
    let per_side = i64::from(per_side);
    for i in -per_side..=per_side {
        let offset = i as f32 * spacing;
        let major = grid.major_every > 0 && i % i64::from(grid.major_every) == 0;
        let (color, width) = if major {
            (grid.major_color, 1.5)
        } else {
            (grid.color, 1.0)
        };
        lines.push(line_instance(
            Vec3::new(-extent, offset, 0.0),
            Vec3::new(extent, offset, 0.0),
            width,
            color,
        ));
        lines.push(line_instance(
            Vec3::new(offset, -extent, 0.0),
            Vec3::new(offset, extent, 0.0),
            width,
            color,
        ));
    }
}

fn line_instance(start: Vec3, end: Vec3, width_px: f32, color: Rgba) -> [u32; 8] {
    [
        start.x.to_bits(),
        start.y.to_bits(),
        start.z.to_bits(),
        end.x.to_bits(),
        end.y.to_bits(),
        end.z.to_bits(),
        width_px.max(0.0).to_bits(),
        packed_color(color),
    ]
}

/// A colour as the bytes of a `Unorm8x4` attribute, alpha replaced by the highlight flag.
fn unorm8(color: Rgba, highlight: bool) -> [u8; 4] {
    let [r, g, b, _] = color.clamped().0.map(|c| (c * 255.0).round() as u8);
    [r, g, b, if highlight { u8::MAX } else { 0 }]
}

/// A colour as one `u32` whose memory bytes are its `Unorm8x4` channels.
fn packed_color(color: Rgba) -> u32 {
    let [r, g, b, a] = color.clamped().0.map(|c| (c * 255.0).round() as u8);
    u32::from_ne_bytes([r, g, b, a])
}

/// The clear colour for a linear background: as is for an sRGB target (the hardware encodes),
/// encoded for a linear one (which the shaders also encode).
fn clear_color(r: f64, g: f64, b: f64, encode_srgb: bool) -> wgpu::Color {
    let encode = |c: f64| {
        if !encode_srgb {
            c
        } else if c <= 0.003_130_8 {
            c * 12.92
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        }
    };
    wgpu::Color {
        r: encode(r),
        g: encode(g),
        b: encode(b),
        a: 1.0,
    }
}

fn uniform_entry(dynamic: bool, bytes: u64) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding: 0,
        visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: dynamic,
            min_binding_size: wgpu::BufferSize::new(bytes),
        },
        count: None,
    }
}

fn draw_bind_group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffer: &wgpu::Buffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("draw"),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer,
                offset: 0,
                size: wgpu::BufferSize::new((DRAW_UNIFORM_FLOATS * 4) as u64),
            }),
        }],
    })
}

impl FrameUniform {
    fn new(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, label: &str) -> Self {
        let buffer = create_buffer(
            device,
            label,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            FRAME_UNIFORM_BYTES,
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(label),
            layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: buffer.as_entire_binding(),
            }],
        });
        Self { buffer, bind_group }
    }
}

impl Pipelines {
    fn new(
        device: &wgpu::Device,
        format: wgpu::TextureFormat,
        frame_layout: &wgpu::BindGroupLayout,
        draw_layout: &wgpu::BindGroupLayout,
    ) -> Self {
        let common = include_str!("shaders/common.wgsl");
        let module = |label, source: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(format!("{common}\n{source}").into()),
            })
        };
        let mesh_module = module("mesh shader", include_str!("shaders/mesh.wgsl"));
        let line_module = module("line shader", include_str!("shaders/lines.wgsl"));
        let point_module = module("point shader", include_str!("shaders/points.wgsl"));
        let mesh_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(frame_layout), Some(draw_layout)],
            immediate_size: 0,
        });
        let frame_only_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("frame only"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: GEOMETRY_CORNER_BYTES,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: COLOR_CORNER_BYTES,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![2 => Unorm8x4],
            }),
        ];
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: LINE_INSTANCE_BYTES,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![
                0 => Float32x3, 1 => Float32x3, 2 => Float32, 3 => Unorm8x4
            ],
        })];
        let point_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: POINT_INSTANCE_BYTES,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32, 2 => Unorm8x4],
        })];
        let depth = |test: bool| {
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(test),
                depth_compare: Some(if test {
                    wgpu::CompareFunction::LessEqual
                } else {
                    wgpu::CompareFunction::Always
                }),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            })
        };
        let targets = [Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = |label,
                        layout,
                        module,
                        vertex_entry,
                        fragment_entry,
                        buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
                        depth_test| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some(vertex_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: depth(depth_test),
                multisample: wgpu::MultisampleState {
                    count: SAMPLE_COUNT,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some(fragment_entry),
                    compilation_options: wgpu::PipelineCompilationOptions::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        Self {
            mesh: pipeline(
                "mesh",
                &mesh_layout,
                &mesh_module,
                "vs_mesh",
                "fs_mesh",
                &mesh_buffers,
                true,
            ),
            line: pipeline(
                "line",
                &frame_only_layout,
                &line_module,
                "vs_line",
                "fs_line",
                &line_buffers,
                true,
            ),
            point: pipeline(
                "point",
                &frame_only_layout,
                &point_module,
                "vs_point",
                "fs_point",
                &point_buffers,
                true,
            ),
            overlay_line: pipeline(
                "overlay line",
                &frame_only_layout,
                &line_module,
                "vs_line",
                "fs_line",
                &line_buffers,
                false,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn colours_pack_into_unorm_bytes() {
        assert_eq!(unorm8(Rgba::rgb(1.0, 0.0, 0.5), true), [255, 0, 128, 255]);
        assert_eq!(
            unorm8(Rgba([2.0, -1.0, f32::NAN, 1.0]), false),
            [255, 0, 0, 0]
        );
        let packed = packed_color(Rgba([1.0, 0.0, 0.0, 1.0]));
        assert_eq!(packed.to_ne_bytes(), [255, 0, 0, 255]);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn clear_colour_is_encoded_only_for_linear_targets() {
        let linear = clear_color(0.5, 0.0, 1.0, false);
        assert!((linear.r - 0.5).abs() < 1e-12);
        let encoded = clear_color(0.5, 0.0, 1.0, true);
        assert!((encoded.r - 0.7354).abs() < 1e-3 && encoded.g == 0.0 && encoded.b > 0.999);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn grid_stages_two_lines_per_offset() {
        let mut lines = Vec::new();
        let grid = FloorGrid {
            spacing_m: 0.5,
            half_extent_m: 1.0,
            ..FloorGrid::default()
        };
        stage_grid(&mut lines, &grid);
        assert_eq!(lines.len(), 2 * 5);
    }
}
