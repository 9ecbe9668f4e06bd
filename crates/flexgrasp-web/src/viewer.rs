//! The 3D view in the page's canvas: a wgpu surface on the canvas (WebGPU where the browser has
//! it, WebGL2 otherwise) drawing the [`App`]'s mesh with the shared renderer (and, when ticked,
//! its grasp candidates).
//!
//! It keeps the GPU copy of the mesh in step with the app (re-uploading after a geometry change,
//! rewriting only the changed face colours after painting) and redraws only when asked. The
//! scene and every buffer are reused frame to frame, so a steady view allocates nothing per
//! frame. Input and page controls are not its business ([`crate::web`] does them).

use flexgrasp_core::mesh::Rgba;
use flexgrasp_render::{
    AxisGizmo, BackendPreference, FloorGrid, GpuContext, LineSegment, MeshId, MeshInstance, Point,
    RenderError, Renderer, Scene,
    glam::{Mat4, Vec3},
    wgpu,
};
use web_sys::HtmlCanvasElement;

use crate::app::{App, RendererKind};
use crate::timings;

/// Why the view could not start or draw.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The canvas cannot be drawn on by this backend (no WebGPU or WebGL2 context).
    #[error("the canvas cannot be drawn on ({0})")]
    Surface(#[from] wgpu::CreateSurfaceError),
    /// No adapter, device or other renderer failure.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The surface offers no format or presentation mode for this adapter.
    #[error("the canvas surface does not support this graphics adapter")]
    Unsupported,
}

/// The canvas view. See the module documentation.
#[derive(Debug)]
pub struct Viewer {
    context: GpuContext,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    scene: Scene,
    mesh: Option<MeshId>,
    geometry_version: Option<u64>,
    kind: RendererKind,
    /// The task scene's meshes on the GPU: the view's serial and, per slot, the id and version.
    scene_slots: (u64, Vec<Option<(MeshId, u64)>>),
    object_grid: Option<FloorGrid>,
    /// The loaded mesh's bounds (m, its own frame), for where it stands in the scene.
    object_bounds: Option<(Vec3, Vec3)>,
}

impl Viewer {
    /// Starts the view on `canvas` with `preference`'s backends, sized `width` × `height`
    /// device pixels. A canvas takes only one kind of context, so after a failed WebGPU start
    /// retry on a fresh canvas.
    pub async fn start(
        canvas: &HtmlCanvasElement,
        preference: BackendPreference,
        width: u32,
        height: u32,
    ) -> Result<Viewer, ViewerError> {
        let instance = GpuContext::create_instance(preference).await;
        let surface = instance.create_surface(wgpu::SurfaceTarget::Canvas(canvas.clone()))?;
        let context = GpuContext::from_instance(instance, preference, Some(&surface)).await?;
        let (width, height) = clamp_size(&context, width, height);
        let mut config = surface
            .get_default_config(context.adapter(), width, height)
            .ok_or(ViewerError::Unsupported)?;
        let caps = surface.get_capabilities(context.adapter());
        if caps.alpha_modes.contains(&wgpu::CompositeAlphaMode::Opaque) {
            config.alpha_mode = wgpu::CompositeAlphaMode::Opaque;
        }
        config.present_mode = wgpu::PresentMode::Fifo;
        surface.configure(context.device(), &config);
        let renderer = Renderer::new(&context, config.format);
        let kind = match context.backend() {
            wgpu::Backend::BrowserWebGpu => RendererKind::WebGpu,
            _ => RendererKind::WebGl,
        };
        Ok(Viewer {
            context,
            surface,
            config,
            renderer,
            scene: Scene::default(),
            mesh: None,
            geometry_version: None,
            kind,
            scene_slots: (0, Vec::new()),
            object_grid: None,
            object_bounds: None,
        })
    }

    /// The graphics API in use.
    pub fn kind(&self) -> RendererKind {
        self.kind
    }

    /// A one-line description of the adapter (browsers may hide the adapter's name).
    pub fn describe(&self) -> String {
        let description = self.context.describe();
        match description.strip_prefix(' ') {
            Some(unnamed) => format!("{} adapter {unnamed}", self.kind.label()),
            None => description,
        }
    }

    /// The surface size (device px).
    pub fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    /// Sizes what is drawn in pixels (the axis gizmo) for `device_pixel_ratio` device pixels
    /// per CSS pixel.
    pub fn set_pixel_ratio(&mut self, device_pixel_ratio: f64) {
        let ratio = if device_pixel_ratio.is_finite() && device_pixel_ratio > 0.0 {
            device_pixel_ratio as f32
        } else {
            1.0
        };
        let standard = AxisGizmo::default();
        self.scene.axes = Some(AxisGizmo {
            size_px: standard.size_px * ratio,
            width_px: standard.width_px * ratio,
        });
    }

    /// Resizes the surface (device px, clamped to what the device allows); nothing happens when
    /// the size is unchanged.
    pub fn resize(&mut self, width: u32, height: u32) {
        let (width, height) = clamp_size(&self.context, width, height);
        if (width, height) != (self.config.width, self.config.height) {
            self.config.width = width;
            self.config.height = height;
            self.surface.configure(self.context.device(), &self.config);
        }
    }

    /// Brings the GPU mesh up to date with the app: uploads the mesh after a geometry change,
    /// otherwise rewrites the colours of the faces painted since the last call.
    pub fn sync(&mut self, app: &mut App) -> Result<(), RenderError> {
        let version = app.geometry_version();
        if self.geometry_version != Some(version) {
            if let Some(old) = self.mesh.take() {
                self.renderer.remove_mesh(old);
            }
            self.scene.meshes.clear();
            self.object_bounds = None;
            // Everything is uploaded anew: pending colour changes are in the upload.
            app.take_changed_faces();
            if let Some(mesh) = app.mesh() {
                let id = self.renderer.upload_mesh(mesh)?;
                self.mesh = Some(id);
                self.scene
                    .meshes
                    .push(MeshInstance::new(id, Mat4::IDENTITY));
                let (min, max) = mesh.bounds();
                self.object_grid = Some(FloorGrid::around_bounds(min, max));
                self.object_bounds = Some((min, max));
            }
            self.geometry_version = Some(version);
            return Ok(());
        }
        if let (Some(id), Some(range)) = (self.mesh, app.take_changed_faces())
            && let Some(mesh) = app.mesh()
            && let Some(colors) = mesh.colors().get(range.clone())
        {
            self.renderer.update_face_colors(id, range.start, colors)?;
        }
        Ok(())
    }

    /// Draws one frame of the app's scene. Returns whether a frame was presented (a surface
    /// that is momentarily unavailable skips the frame; the caller asks again).
    pub fn draw(&mut self, app: &mut App) -> Result<bool, RenderError> {
        timings::time("draw: sync", || self.sync(app))?;
        timings::time("draw: compose", || self.compose(app))?;
        let acquired = timings::time("draw: acquire", || self.surface.get_current_texture());
        let frame = match acquired {
            wgpu::CurrentSurfaceTexture::Success(frame)
            | wgpu::CurrentSurfaceTexture::Suboptimal(frame) => frame,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(self.context.device(), &self.config);
                return Ok(false);
            }
            _ => return Ok(false),
        };
        timings::time("draw: render", || {
            self.renderer
                .render(&self.scene, app.camera(), &frame.texture)
        })?;
        timings::time("draw: present", || self.context.queue().present(frame));
        Ok(true)
    }
}

impl Viewer {
    /// Fills the frame's scene: the object alone, or the task scene at the app's frame.
    fn compose(&mut self, app: &mut App) -> Result<(), RenderError> {
        self.scene.meshes.clear();
        self.scene.lines.clear();
        self.scene.points.clear();
        app.update_candidates();
        let prepared = app.prepare_scene();
        let (Some((frame, placed)), Some(view)) = (prepared, app.scene_view()) else {
            if let Some(id) = self.mesh {
                self.scene
                    .meshes
                    .push(MeshInstance::new(id, Mat4::IDENTITY));
            }
            self.add_candidates(app, Mat4::IDENTITY);
            self.scene.grid = self.object_grid;
            return Ok(());
        };
        if self.scene_slots.0 != view.serial {
            for (id, _) in self.scene_slots.1.drain(..).flatten() {
                self.renderer.remove_mesh(id);
            }
            self.scene_slots.0 = view.serial;
        }
        let slots = &mut self.scene_slots.1;
        slots.resize(view.slots.len(), None);
        for placed in &placed {
            let Some(slot) = view.slots.get(placed.slot) else {
                continue;
            };
            let current = slots[placed.slot];
            let id = match current {
                Some((id, version)) if version == slot.version => id,
                _ => {
                    if let Some((old, _)) = current {
                        self.renderer.remove_mesh(old);
                    }
                    let id = self.renderer.upload_mesh(&slot.mesh)?;
                    slots[placed.slot] = Some((id, slot.version));
                    id
                }
            };
            self.scene
                .meshes
                .push(MeshInstance::new(id, placed.world_from_mesh));
        }
        let world_from_object = Mat4::from(frame.world_from_object.as_affine3a());
        // The loaded mesh stands where the planner puts it (an upload need not stand on its
        // origin); the plan's contacts are already in that frame.
        let offset = self
            .object_bounds
            .map_or(Vec3::ZERO, |b| view.object_offset(b));
        let world_from_loaded = world_from_object * Mat4::from_translation(offset);
        if let Some(id) = self.mesh {
            self.scene
                .meshes
                .push(MeshInstance::new(id, world_from_loaded));
        }
        let task = app.task();
        let (lines, points) = view.goal_marks(&task.goal);
        self.scene.lines.extend(lines);
        self.scene.points.extend(points);
        if let Some(playback) = &task.playback {
            // Each arm's tool path: the first arm's orange, a second arm's violet.
            let colours = [Rgba::rgb(1.0, 0.45, 0.1), Rgba::rgb(0.75, 0.35, 1.0)];
            for (robot, path) in playback.tool_paths.iter().enumerate() {
                let color = colours[robot % colours.len()];
                self.scene
                    .lines
                    .extend(path.windows(2).map(|w| LineSegment {
                        start: w[0],
                        end: w[1],
                        color,
                        width_px: 2.0,
                    }));
            }
            // Every grasp's contacts, on its object wherever the object is now.
            for (object, contacts) in &playback.contacts {
                let Some(pose) = frame.objects.get(*object) else {
                    continue;
                };
                let world_from_grasped = Mat4::from(pose.as_affine3a());
                self.scene.points.extend(contacts.iter().map(|c| Point {
                    position: world_from_grasped.transform_point3(*c),
                    color: Rgba::rgb(0.2, 1.0, 0.3),
                    size_px: 9.0,
                }));
            }
        }
        self.add_candidates(app, world_from_loaded);
        self.scene.grid = Some(FloorGrid {
            spacing_m: 0.1,
            half_extent_m: 2.0,
            ..FloorGrid::default()
        });
        Ok(())
    }
}

impl Viewer {
    /// Adds the shown grasp candidates ("Show candidates") with the object at
    /// `world_from_object`.
    fn add_candidates(&mut self, app: &App, world_from_object: Mat4) {
        app.candidates().draw(
            world_from_object,
            &mut self.scene.lines,
            &mut self.scene.points,
        );
    }
}

fn clamp_size(context: &GpuContext, width: u32, height: u32) -> (u32, u32) {
    let max = context.device().limits().max_texture_dimension_2d.max(1);
    (width.clamp(1, max), height.clamp(1, max))
}

#[cfg(test)]
mod tests {
    //! The renderer in the real browser under both backends: it starts and draws the object.
    use super::*;
    use flexgrasp_render::OrbitCamera;
    use wasm_bindgen::JsCast;
    use wasm_bindgen_futures::JsFuture;
    use wasm_bindgen_test::wasm_bindgen_test;

    const SIZE: u32 = 96;

    /// Lets the browser run (timers, GPU callbacks) once.
    async fn yield_to_browser() {
        let promise = js_sys::Promise::new(&mut |resolve, _| {
            if let Some(window) = web_sys::window() {
                let _ = window.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, 1);
            }
        });
        let _ = JsFuture::from(promise).await;
    }

    fn canvas() -> HtmlCanvasElement {
        let document = web_sys::window()
            .and_then(|window| window.document())
            .expect("a document");
        let canvas: HtmlCanvasElement = document
            .create_element("canvas")
            .expect("a canvas")
            .dyn_into()
            .expect("a canvas element");
        canvas.set_width(SIZE);
        canvas.set_height(SIZE);
        canvas
    }

    /// Renders the app's object into an offscreen texture and reads it back, polling the device
    /// between yields to the browser (blocking waits hang in the browser).
    async fn render_offscreen(viewer: &mut Viewer, app: &mut App) -> Vec<u8> {
        viewer.sync(app).expect("the mesh uploads");
        let device = viewer.context.device().clone();
        let format = viewer.config.format;
        let mut renderer = Renderer::new(&viewer.context, format);
        let id = renderer
            .upload_mesh(app.mesh().expect("a mesh"))
            .expect("uploads");
        let mut scene = Scene::default();
        scene.meshes.push(MeshInstance::new(id, Mat4::IDENTITY));
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test target"),
            size: wgpu::Extent3d {
                width: SIZE,
                height: SIZE,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let row = (SIZE * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("test read-back"),
            size: u64::from(row * SIZE),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut camera = OrbitCamera::default();
        let (min, max) = app.mesh().expect("a mesh").bounds();
        camera.frame_bounds(min, max, 1.0);
        let mut encoder = device.create_command_encoder(&Default::default());
        renderer
            .encode(&mut encoder, &scene, &camera, &texture)
            .expect("encodes");
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(SIZE),
                },
            },
            texture.size(),
        );
        viewer.context.queue().submit([encoder.finish()]);
        let mapped = std::rc::Rc::new(std::cell::RefCell::new(None));
        let done = mapped.clone();
        buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |result| {
                *done.borrow_mut() = Some(result);
            });
        for _ in 0..2000 {
            let _ = device.poll(wgpu::PollType::Poll);
            if mapped.borrow().is_some() {
                break;
            }
            yield_to_browser().await;
        }
        mapped
            .borrow_mut()
            .take()
            .expect("the read-back finished")
            .expect("the buffer maps");
        let data = buffer
            .slice(..)
            .get_mapped_range()
            .expect("mapped")
            .to_vec();
        data.chunks_exact(row as usize)
            .flat_map(|line| line[..(SIZE * 4) as usize].to_vec())
            .collect()
    }

    /// Pixels that are neither the background nor the grid: the (blue) cube.
    fn object_pixels(pixels: &[u8], bgra: bool) -> usize {
        pixels
            .chunks_exact(4)
            .filter(|p| {
                let (r, b) = if bgra { (p[2], p[0]) } else { (p[0], p[2]) };
                i32::from(b) > i32::from(r) + 40
            })
            .count()
    }

    async fn draws_the_cube_with(preference: BackendPreference, expected: RendererKind) {
        let canvas = canvas();
        let mut viewer = Viewer::start(&canvas, preference, SIZE, SIZE)
            .await
            .expect("the view starts");
        assert_eq!(viewer.kind(), expected, "{}", viewer.describe());
        let mut app = App::new();
        app.set_viewport(glam::Vec2::splat(SIZE as f32));
        app.frame_object();
        assert!(
            viewer.draw(&mut app).expect("draws"),
            "a frame is presented"
        );
        let bgra = matches!(
            viewer.config.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let pixels = render_offscreen(&mut viewer, &mut app).await;
        let object = object_pixels(&pixels, bgra);
        assert!(
            object > (SIZE * SIZE / 10) as usize,
            "{object} object pixels of {}",
            SIZE * SIZE
        );
    }

    #[wasm_bindgen_test]
    async fn webgl_starts_and_draws_the_object() {
        draws_the_cube_with(BackendPreference::WebGl, RendererKind::WebGl).await;
    }

    #[wasm_bindgen_test]
    async fn webgpu_starts_and_draws_the_object() {
        draws_the_cube_with(BackendPreference::WebGpu, RendererKind::WebGpu).await;
    }
}
