//! `flexgrasp render`: draw a mesh off screen (floor grid, axis gizmo, red forbidden faces) and
//! write a PNG.
//!
//! Uses the native Vulkan backend; on machines without a GPU that is Mesa's lavapipe (Debian:
//! `mesa-vulkan-drivers` and `libvulkan1`).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use flexgrasp_core::mesh::load::{DEFAULT_MAX_FACES, LoadOptions};
use flexgrasp_render::glam::Mat4;
use flexgrasp_render::{
    BackendPreference, FloorGrid, HeadlessRenderer, MeshInstance, OrbitCamera, Scene,
};
use serde::Serialize;

use crate::elapsed_ms;
use crate::mesh_command::load_file;

/// Arguments of `flexgrasp render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The mesh file: .obj, .off or .stl.
    file: PathBuf,
    /// The MTL file for an OBJ (default: the one its `mtllib` names, next to the OBJ).
    #[arg(long)]
    mtl: Option<PathBuf>,
    /// The PNG file to write.
    #[arg(long, value_name = "OUT.png")]
    out: PathBuf,
    /// Image size in pixels.
    #[arg(long, value_name = "WIDTHxHEIGHT", default_value = "800x600", value_parser = parse_size)]
    size: ImageSize,
    /// Camera: yaw and pitch in degrees (yaw about +z from +x, pitch above the floor) and
    /// optionally the distance in metres; default a 3/4 view (45,25) that frames the object.
    #[arg(long, value_name = "YAW,PITCH[,DISTANCE]", allow_hyphen_values = true, value_parser = parse_camera)]
    camera: Option<CameraSpec>,
    /// Refuse meshes with more faces than this.
    #[arg(long, default_value_t = DEFAULT_MAX_FACES)]
    max_faces: usize,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

/// Width and height of the image (px).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ImageSize {
    width: u32,
    height: u32,
}

/// The largest side accepted for `--size` (devices guarantee 8192; most allow 16384).
const MAX_SIDE_PX: u32 = 8192;

fn parse_size(text: &str) -> Result<ImageSize, String> {
    let usage = || format!("expected WIDTHxHEIGHT in pixels, e.g. 800x600, got '{text}'");
    let (width, height) = text.split_once(['x', 'X', '×']).ok_or_else(usage)?;
    let side = |s: &str| s.trim().parse::<u32>().map_err(|_| usage());
    let size = ImageSize {
        width: side(width)?,
        height: side(height)?,
    };
    for (name, value) in [("width", size.width), ("height", size.height)] {
        if !(1..=MAX_SIDE_PX).contains(&value) {
            return Err(format!("{name} {value} is not in 1..={MAX_SIDE_PX} pixels"));
        }
    }
    Ok(size)
}

/// Camera angles (degrees) and an optional distance (m).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CameraSpec {
    yaw_deg: f32,
    pitch_deg: f32,
    distance_m: Option<f32>,
}

/// Largest |pitch| accepted (degrees): looking straight down or up has no screen "up".
const MAX_PITCH_DEG: f32 = 89.0;

fn parse_camera(text: &str) -> Result<CameraSpec, String> {
    let usage = || {
        format!(
            "expected YAW,PITCH[,DISTANCE] (degrees, degrees, metres), e.g. 45,25 or -30,60,0.4, \
             got '{text}'"
        )
    };
    // Read as f64 first, so that a value beyond single precision is named as such, not as the
    // infinity it would round to.
    let numbers = text
        .split(',')
        .map(|s| {
            let value = s.trim().parse::<f64>().map_err(|_| usage())?;
            let single = value as f32;
            if value.is_finite() && !single.is_finite() {
                return Err(format!(
                    "'{}' is too large (the camera takes values up to {:e})",
                    s.trim(),
                    f32::MAX
                ));
            }
            Ok(single)
        })
        .collect::<Result<Vec<f32>, String>>()?;
    let (yaw_deg, pitch_deg, distance_m) = match numbers[..] {
        [yaw, pitch] => (yaw, pitch, None),
        [yaw, pitch, distance] => (yaw, pitch, Some(distance)),
        _ => return Err(usage()),
    };
    if !yaw_deg.is_finite() {
        return Err(format!("yaw {yaw_deg} is not a finite angle"));
    }
    if !(pitch_deg.is_finite() && pitch_deg.abs() <= MAX_PITCH_DEG) {
        return Err(format!(
            "pitch {pitch_deg}° is not within ±{MAX_PITCH_DEG}°"
        ));
    }
    if let Some(distance) = distance_m
        && !(distance.is_finite() && distance > 0.0)
    {
        return Err(format!("distance {distance} m is not a positive length"));
    }
    Ok(CameraSpec {
        yaw_deg,
        pitch_deg,
        distance_m,
    })
}

/// The JSON summary (field names are an interface: keep them).
#[derive(Debug, Serialize)]
struct RenderSummary {
    out: String,
    width: u32,
    height: u32,
    faces: usize,
    forbidden_faces: usize,
    adapter: String,
    camera: CameraSummary,
    warnings: Vec<String>,
    timings_ms: Timings,
}

#[derive(Debug, Serialize)]
struct CameraSummary {
    yaw_deg: f32,
    pitch_deg: f32,
    distance_m: f32,
    target_m: [f32; 3],
}

#[derive(Debug, Serialize)]
struct Timings {
    load: f64,
    gpu_init: f64,
    upload: f64,
    render: f64,
    write: f64,
}

pub(crate) fn run(args: &RenderArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    if args
        .out
        .extension()
        .is_none_or(|e| !e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "--out {}: the image is written as PNG: name it .png",
            args.out.display()
        );
    }
    let options = LoadOptions {
        max_faces: args.max_faces,
    };
    let (loaded, load_ms) = load_file(&args.file, args.mtl.as_deref(), &options)?;
    let mesh = loaded.mesh;
    let (width, height) = (args.size.width, args.size.height);

    let start = Instant::now();
    let mut headless = HeadlessRenderer::new(BackendPreference::Auto)?;
    let gpu_init_ms = elapsed_ms(start);

    let start = Instant::now();
    let id = headless
        .renderer()
        .upload_mesh(&mesh)
        .with_context(|| args.file.display().to_string())?;
    let upload_ms = elapsed_ms(start);

    let (min, max) = mesh.bounds();
    let scene = Scene {
        meshes: vec![MeshInstance::new(id, Mat4::IDENTITY)],
        grid: Some(FloorGrid::around_bounds(min, max)),
        ..Scene::default()
    };
    let spec = args.camera.unwrap_or(CameraSpec {
        yaw_deg: OrbitCamera::DEFAULT_YAW_RAD.to_degrees(),
        pitch_deg: OrbitCamera::DEFAULT_PITCH_RAD.to_degrees(),
        distance_m: None,
    });
    let mut camera = OrbitCamera::new(
        0.5 * (min + max),
        1.0,
        spec.yaw_deg.to_radians(),
        spec.pitch_deg.to_radians(),
    );
    camera.frame_bounds(min, max, width as f32 / height as f32);
    if let Some(distance) = spec.distance_m {
        camera.distance_m = distance;
    }

    let start = Instant::now();
    let image = headless.render(&scene, &camera, width, height)?;
    let render_ms = elapsed_ms(start);

    let start = Instant::now();
    image.write_png(&args.out)?;
    let write_ms = elapsed_ms(start);

    let summary = RenderSummary {
        out: args.out.display().to_string(),
        width,
        height,
        faces: mesh.face_count(),
        forbidden_faces: mesh.forbidden_count(),
        adapter: headless.context().describe(),
        camera: CameraSummary {
            yaw_deg: spec.yaw_deg,
            pitch_deg: spec.pitch_deg,
            distance_m: camera.distance_m,
            target_m: camera.target.to_array(),
        },
        warnings: loaded.warnings.iter().map(ToString::to_string).collect(),
        timings_ms: Timings {
            load: load_ms,
            gpu_init: gpu_init_ms,
            upload: upload_ms,
            render: render_ms,
            write: write_ms,
        },
    };
    if args.json {
        serde_json::to_writer(&mut *out, &summary)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "{}: {}x{} px, {} faces ({} forbidden), on {}",
            summary.out, width, height, summary.faces, summary.forbidden_faces, summary.adapter
        )?;
        for warning in &summary.warnings {
            writeln!(out, "  warning: {warning}")?;
        }
        writeln!(
            out,
            "  camera: yaw {:.1}°, pitch {:.1}°, distance {:.4} m; render {:.1} ms",
            spec.yaw_deg, spec.pitch_deg, camera.distance_m, render_ms
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_clear_errors() {
        assert_eq!(
            parse_size("800x600"),
            Ok(ImageSize {
                width: 800,
                height: 600
            })
        );
        assert_eq!(parse_size("64X48").map(|s| s.width), Ok(64));
        for bad in ["800", "x600", "800x", "axb", "-5x10", "800x600x2"] {
            let error = parse_size(bad).expect_err(bad);
            assert!(error.contains("WIDTHxHEIGHT"), "{bad}: {error}");
        }
        assert!(parse_size("0x10").expect_err("zero").contains("width 0"));
        assert!(parse_size("10x99999").expect_err("huge").contains("height"));
    }

    #[test]
    fn cameras_parse_with_clear_errors() {
        let spec = parse_camera("-30, 60,0.4").expect("valid");
        assert_eq!(
            spec,
            CameraSpec {
                yaw_deg: -30.0,
                pitch_deg: 60.0,
                distance_m: Some(0.4)
            }
        );
        assert_eq!(parse_camera("45,25").map(|s| s.distance_m), Ok(None));
        for bad in ["45", "1,2,3,4", "a,b", ""] {
            let error = parse_camera(bad).expect_err(bad);
            assert!(error.contains("YAW,PITCH"), "{bad}: {error}");
        }
        assert!(parse_camera("0,95").expect_err("pitch").contains("pitch"));
        assert!(
            parse_camera("0,10,0")
                .expect_err("distance")
                .contains("distance")
        );
        assert!(parse_camera("inf,10").expect_err("yaw").contains("yaw"));
        let error = parse_camera("0,10,1e40").expect_err("overflow");
        assert!(error.contains("'1e40' is too large"), "{error}");
    }

    /// Renders the built-in light bulb through the whole command (needs a Vulkan driver:
    /// lavapipe without a GPU).
    #[test]
    fn renders_a_png_and_reports_json() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let obj = root.join("assets/objects/light_bulb.obj");
        let png = std::env::temp_dir().join(format!("flexgrasp-render-{}.png", std::process::id()));
        let mut out = Vec::new();
        crate::run(
            [
                "flexgrasp".as_ref(),
                "render".as_ref(),
                obj.as_os_str(),
                "--out".as_ref(),
                png.as_os_str(),
                "--size".as_ref(),
                "64x48".as_ref(),
                "--camera".as_ref(),
                "-30,40".as_ref(),
                "--json".as_ref(),
            ],
            &mut out,
        )
        .expect("render");
        let summary: serde_json::Value = serde_json::from_slice(&out).expect("one JSON object");
        assert_eq!(summary["width"], 64);
        assert_eq!(summary["forbidden_faces"], 312);
        assert!(summary["adapter"].as_str().is_some_and(|a| !a.is_empty()));
        let image = flexgrasp_render::RgbaImage::read_png(&png).expect("a PNG");
        assert_eq!((image.width, image.height), (64, 48));
        let red = image
            .pixels
            .chunks_exact(4)
            .filter(|p| p[0] > 120 && p[1] < 40 && p[2] < 40)
            .count();
        assert!(red > 100, "the red glass: {red} pixels");
        let _ = std::fs::remove_file(&png);
    }
}
