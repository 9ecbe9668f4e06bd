//! Measures native frame times: `cargo run --release -p flexgrasp-render --example frame_time --
//! FILE.obj [WIDTHxHEIGHT] [FRAMES]` loads the mesh (with the MTL its `mtllib` names) and prints
//! the first frame, the mean steady frame (render and wait for the GPU) and the mean frame with
//! read-back, in milliseconds.

#[cfg(not(target_arch = "wasm32"))]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    use std::time::Instant;

    use flexgrasp_core::mesh::LoadOptions;
    use flexgrasp_core::mesh::load::{MtlFile, load_mesh_named};
    use flexgrasp_render::glam::Mat4;
    use flexgrasp_render::{
        BackendPreference, FloorGrid, HeadlessRenderer, MeshInstance, OffscreenTarget, OrbitCamera,
        Scene,
    };

    let mut args = std::env::args().skip(1);
    let path = args
        .next()
        .ok_or("usage: frame_time FILE.obj [WIDTHxHEIGHT] [FRAMES]")?;
    let size = args.next().unwrap_or_else(|| "800x600".to_owned());
    let (width, height) = size.split_once('x').ok_or("size: WIDTHxHEIGHT")?;
    let (width, height): (u32, u32) = (width.parse()?, height.parse()?);
    let frames: u32 = args.next().map_or(Ok(20), |f| f.parse())?;

    let bytes = std::fs::read(&path)?;
    let mtl_path = std::path::Path::new(&path).with_extension("mtl");
    let mtl = std::fs::read(&mtl_path).unwrap_or_default();
    let mtl_name = mtl_path.display().to_string();
    let mtl_files = [MtlFile {
        name: &mtl_name,
        bytes: &mtl,
    }];
    let mesh = load_mesh_named(&path, &bytes, &mtl_files, &LoadOptions::default())?.mesh;

    let start = Instant::now();
    let mut headless = HeadlessRenderer::new(BackendPreference::Auto)?;
    let init_ms = start.elapsed().as_secs_f64() * 1e3;
    let start = Instant::now();
    let id = headless.renderer().upload_mesh(&mesh)?;
    let upload_ms = start.elapsed().as_secs_f64() * 1e3;
    let (min, max) = mesh.bounds();
    let scene = Scene {
        meshes: vec![MeshInstance::new(id, Mat4::IDENTITY)],
        grid: Some(FloorGrid::around_bounds(min, max)),
        ..Scene::default()
    };
    let mut camera = OrbitCamera::default();
    camera.frame_bounds(min, max, width as f32 / height as f32);

    let start = Instant::now();
    headless.render(&scene, &camera, width, height)?;
    let first_ms = start.elapsed().as_secs_f64() * 1e3;

    let start = Instant::now();
    for _ in 0..frames {
        camera.orbit(0.01, 0.0);
        headless.render(&scene, &camera, width, height)?;
    }
    let readback_ms = start.elapsed().as_secs_f64() * 1e3 / f64::from(frames);

    let context = headless.context().clone();
    let target = OffscreenTarget::new(&context, width, height)?;
    let start = Instant::now();
    for _ in 0..frames {
        camera.orbit(0.01, 0.0);
        headless
            .renderer()
            .render(&scene, &camera, target.texture())?;
        context
            .device()
            .poll(flexgrasp_render::wgpu::PollType::wait_indefinitely())?;
    }
    let steady_ms = start.elapsed().as_secs_f64() * 1e3 / f64::from(frames);

    println!(
        "{path}: {} faces at {width}x{height} on {}",
        mesh.face_count(),
        context.describe()
    );
    println!(
        "  init {init_ms:.1} ms, upload {upload_ms:.1} ms, first frame {first_ms:.1} ms, \
         steady frame {steady_ms:.1} ms, frame with read-back {readback_ms:.1} ms ({frames} frames)"
    );
    Ok(())
}

#[cfg(target_arch = "wasm32")]
fn main() {}
