//! Snapshot tests: built-in objects rendered off screen and compared with reference PNGs.
//!
//! They need a Vulkan driver; without a GPU that is Mesa's lavapipe (Debian: `mesa-vulkan-drivers`
//! and `libvulkan1`, which `scripts/dev.sh setup` installs). Regenerate the references with
//! `FLEXGRASP_UPDATE_SNAPSHOTS=1 cargo test -p flexgrasp-render --test snapshot` and look at them
//! before committing. On a mismatch the actual image and a difference image are written to
//! `target/tmp/snapshots/`.
#![cfg(not(target_arch = "wasm32"))]

use std::path::{Path, PathBuf};

use flexgrasp_core::mesh::load::{MtlFile, load_mesh};
use flexgrasp_core::mesh::{LoadOptions, MeshFormat, Rgba, TriangleMesh};
use flexgrasp_core::shapes::BuiltinObject;
use flexgrasp_render::{
    BackendPreference, FloorGrid, HeadlessRenderer, LineSegment, MeshInstance, OrbitCamera, Point,
    RenderError, RgbaImage, Scene,
};
use glam::{Mat4, Vec3};

const WIDTH: u32 = 256;
const HEIGHT: u32 = 192;
/// A pixel differs when one of its channels differs by more than this from the reference pixel
/// at the same place and from each of its neighbours.
const CHANNEL_TOLERANCE: u8 = 8;
/// At most this fraction of the pixels may differ.
const MAX_DIFFERENT_FRACTION: f64 = 0.01;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Loads `assets/objects/<stem>.obj` with its MTL, as the CLI does.
fn load_asset(stem: &str) -> TriangleMesh {
    let dir = repo_root().join("assets/objects");
    let obj = std::fs::read(dir.join(format!("{stem}.obj"))).expect("read the OBJ");
    let mtl_name = format!("{stem}.mtl");
    let mtl = std::fs::read(dir.join(&mtl_name)).expect("read the MTL");
    let mtl_files = [MtlFile {
        name: &mtl_name,
        bytes: &mtl,
    }];
    load_mesh(MeshFormat::Obj, &obj, &mtl_files, &LoadOptions::default())
        .expect("load the OBJ")
        .mesh
}

fn headless() -> HeadlessRenderer {
    match HeadlessRenderer::new(BackendPreference::Auto) {
        Ok(headless) => headless,
        Err(error) => panic!("{error}"),
    }
}

/// A scene of one mesh at the origin with the grid and gizmo, and a camera framing it.
fn object_scene(headless: &mut HeadlessRenderer, mesh: &TriangleMesh) -> (Scene, OrbitCamera) {
    let id = headless.renderer().upload_mesh(mesh).expect("upload");
    let (min, max) = mesh.bounds();
    let scene = Scene {
        meshes: vec![MeshInstance::new(id, Mat4::IDENTITY)],
        grid: Some(FloorGrid::around_bounds(min, max)),
        ..Scene::default()
    };
    let mut camera = OrbitCamera::default();
    camera.frame_bounds(min, max, WIDTH as f32 / HEIGHT as f32);
    (scene, camera)
}

/// Compares `actual` with `tests/reference/<name>.png` (or rewrites it when
/// `FLEXGRASP_UPDATE_SNAPSHOTS` is set).
fn assert_matches_reference(name: &str, actual: &RgbaImage) {
    let reference_path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/reference")
        .join(format!("{name}.png"));
    if std::env::var_os("FLEXGRASP_UPDATE_SNAPSHOTS").is_some() {
        actual.write_png(&reference_path).expect("write reference");
        return;
    }
    let reference = match RgbaImage::read_png(&reference_path) {
        Ok(reference) => reference,
        Err(error) => panic!(
            "{error}: generate it with FLEXGRASP_UPDATE_SNAPSHOTS=1 cargo test -p \
             flexgrasp-render --test snapshot"
        ),
    };
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("snapshots");
    let save_failure = || {
        std::fs::create_dir_all(&out_dir).expect("create the snapshot output folder");
        let actual_path = out_dir.join(format!("{name}-actual.png"));
        actual.write_png(&actual_path).expect("write actual");
        actual_path
    };
    if (reference.width, reference.height) != (actual.width, actual.height) {
        let path = save_failure();
        panic!(
            "{name}: size {}x{} differs from the reference's {}x{} (actual: {})",
            actual.width,
            actual.height,
            reference.width,
            reference.height,
            path.display()
        );
    }
    let mut diff = RgbaImage::new(actual.width, actual.height);
    let mut different = 0usize;
    let mut largest = 0u8;
    let channel_delta =
        |a: [u8; 4], r: [u8; 4]| (0..4).map(|c| a[c].abs_diff(r[c])).max().unwrap_or(0);
    for y in 0..actual.height {
        for x in 0..actual.width {
            let (Some(a), Some(r)) = (actual.pixel(x, y), reference.pixel(x, y)) else {
                continue;
            };
            let delta = channel_delta(a, r);
            largest = largest.max(delta);
            // Edges may move by a pixel between drivers (rasterisation and multisampling rules
            // differ slightly): a pixel also matches a reference neighbour.
            let matches = delta <= CHANNEL_TOLERANCE
                || neighbours(x, y, actual.width, actual.height).any(|(nx, ny)| {
                    reference
                        .pixel(nx, ny)
                        .is_some_and(|n| channel_delta(a, n) <= CHANNEL_TOLERANCE)
                });
            let start = (y as usize * actual.width as usize + x as usize) * 4;
            let out = if matches {
                // The reference, faded, for orientation.
                [r[0] / 3, r[1] / 3, r[2] / 3, 255]
            } else {
                different += 1;
                [255, 0, 255, 255]
            };
            diff.pixels[start..start + 4].copy_from_slice(&out);
        }
    }
    let total = (actual.width * actual.height) as f64;
    let fraction = different as f64 / total;
    if fraction > MAX_DIFFERENT_FRACTION {
        let actual_path = save_failure();
        let diff_path = out_dir.join(format!("{name}-diff.png"));
        diff.write_png(&diff_path).expect("write diff");
        panic!(
            "{name}: {different} pixels ({:.2} %) differ by more than {CHANNEL_TOLERANCE} \
             (largest {largest}); allowed {:.2} %. Actual: {}, difference (magenta): {}",
            100.0 * fraction,
            100.0 * MAX_DIFFERENT_FRACTION,
            actual_path.display(),
            diff_path.display()
        );
    }
}

/// The up to 8 pixels around `(x, y)`.
fn neighbours(x: u32, y: u32, width: u32, height: u32) -> impl Iterator<Item = (u32, u32)> {
    (-1i64..=1)
        .flat_map(move |dy| (-1i64..=1).map(move |dx| (dx, dy)))
        .filter(|&offset| offset != (0, 0))
        .filter_map(move |(dx, dy)| {
            let nx = u32::try_from(i64::from(x) + dx).ok()?;
            let ny = u32::try_from(i64::from(y) + dy).ok()?;
            (nx < width && ny < height).then_some((nx, ny))
        })
}

fn is_red(p: [u8; 4]) -> bool {
    p[0] > 120 && p[1] < 40 && p[2] < 40
}

fn is_blue(p: [u8; 4]) -> bool {
    p[2] > 80 && p[2] > p[0].saturating_add(30) && p[2] > p[1].saturating_add(10)
}

/// Pixels satisfying `test`, and their mean row (0 at the top).
fn count_pixels(image: &RgbaImage, test: impl Fn([u8; 4]) -> bool) -> (usize, f64) {
    let mut count = 0;
    let mut rows = 0.0;
    for y in 0..image.height {
        for x in 0..image.width {
            if image.pixel(x, y).is_some_and(&test) {
                count += 1;
                rows += f64::from(y);
            }
        }
    }
    (count, if count > 0 { rows / count as f64 } else { 0.0 })
}

fn distinct_colors(image: &RgbaImage) -> usize {
    let mut colors: Vec<&[u8]> = image.pixels.chunks_exact(4).collect();
    colors.sort_unstable();
    colors.dedup();
    colors.len()
}

/// The background, the grid and the gizmo are all there.
fn assert_background_grid_and_gizmo(image: &RgbaImage) {
    let background = image.pixel(image.width - 1, 0).expect("corner pixel");
    let top_left = image.pixel(0, 0).expect("corner pixel");
    assert_eq!(background, top_left, "the top corners show the background");
    assert!(
        background[0] < 100 && background[2] > background[0],
        "dark blue-grey background, got {background:?}"
    );
    // Grid lines: greys brighter than the background in the lower third (the floor).
    let (grid, _) = count_pixels(image, |p| {
        p[0] > background[0] + 12
            && p[0].abs_diff(p[1]) < 12
            && p[1].abs_diff(p[2]) < 16
            && p[0] < 200
    });
    assert!(grid > 200, "grid lines visible: {grid} grey pixels");
    // The gizmo's red, green and blue axes in the bottom-left corner.
    let corner = |test: &dyn Fn([u8; 4]) -> bool| {
        (image.height - 90..image.height)
            .flat_map(|y| (0..90).map(move |x| (x, y)))
            .filter(|&(x, y)| image.pixel(x, y).is_some_and(test))
            .count()
    };
    let dominant = |p: [u8; 4], c: usize| (0..3).all(|o| o == c || p[c] > p[o].saturating_add(70));
    assert!(corner(&|p| dominant(p, 0)) > 20, "gizmo x axis (red)");
    assert!(corner(&|p| dominant(p, 1)) > 20, "gizmo y axis (green)");
    assert!(corner(&|p| dominant(p, 2)) > 20, "gizmo z axis (blue)");
}

#[test]
fn light_bulb_shows_its_red_glass_on_the_grid() {
    let mut headless = headless();
    let mesh = load_asset("light_bulb");
    let (scene, camera) = object_scene(&mut headless, &mesh);
    let image = headless
        .render(&scene, &camera, WIDTH, HEIGHT)
        .expect("render")
        .clone();
    assert_matches_reference("light_bulb", &image);

    assert!(distinct_colors(&image) > 100, "shaded, not flat or blank");
    assert_background_grid_and_gizmo(&image);
    // The glass (z >= 2.65 cm of 11 cm) is red and fills the upper part of the picture; the
    // metal base below it is not red.
    let (red, red_row) = count_pixels(&image, is_red);
    let total = (WIDTH * HEIGHT) as usize;
    assert!(red > total / 20, "red glass covers {red} of {total} pixels");
    assert!(
        red_row < f64::from(HEIGHT) * 0.5,
        "glass in the upper half: {red_row}"
    );
    let (metal, metal_row) = count_pixels(&image, |p| {
        p[0] > 90 && p[0].abs_diff(p[1]) < 20 && p[2] < p[0] && !is_red(p)
    });
    assert!(metal > 200, "metal base visible: {metal}");
    assert!(metal_row > red_row, "base below the glass");
    // The object is centred: red spans both halves.
    let left_red = (0..HEIGHT)
        .flat_map(|y| (0..WIDTH / 2).map(move |x| (x, y)))
        .filter(|&(x, y)| image.pixel(x, y).is_some_and(is_red))
        .count();
    let right_red = red - left_red;
    let balance = left_red as f64 / red as f64;
    assert!(
        (0.4..=0.6).contains(&balance),
        "centred: {left_red} left, {right_red} right"
    );
}

#[test]
fn cube_is_lit_blue_with_three_visible_sides() {
    let mut headless = headless();
    let mesh = BuiltinObject::Cube.mesh();
    let (scene, camera) = object_scene(&mut headless, &mesh);
    let image = headless
        .render(&scene, &camera, WIDTH, HEIGHT)
        .expect("render")
        .clone();
    assert_matches_reference("cube", &image);

    assert_background_grid_and_gizmo(&image);
    let (blue, _) = count_pixels(&image, is_blue);
    assert!(
        blue > (WIDTH * HEIGHT) as usize / 8,
        "cube covers {blue} pixels"
    );
    // Three sides face the eye, each lit differently: at least three distinct blues in quantity.
    let mut blues: Vec<[u8; 4]> = image
        .pixels
        .chunks_exact(4)
        .map(|p| [p[0], p[1], p[2], p[3]])
        .filter(|&p| is_blue(p))
        .collect();
    blues.sort_unstable();
    let mut runs = Vec::new();
    for group in blues.chunk_by(|a, b| a == b) {
        runs.push(group.len());
    }
    runs.sort_unstable_by(|a, b| b.cmp(a));
    assert!(
        runs.len() >= 3 && runs[2] > 500,
        "three flat-shaded sides: {:?}",
        &runs[..runs.len().min(5)]
    );
    let (red, _) = count_pixels(&image, is_red);
    assert!(red < 200, "only the gizmo is red: {red}");
}

#[test]
fn painting_highlighting_lines_and_points_change_the_picture() {
    let mut headless = headless();
    let mesh = BuiltinObject::Cube.mesh();
    let (mut scene, camera) = object_scene(&mut headless, &mesh);
    scene.axes = None;
    scene.grid = None;
    let id = scene.meshes[0].mesh;
    let faces = mesh.face_count();
    let red_before = count_pixels(
        headless
            .render(&scene, &camera, WIDTH, HEIGHT)
            .expect("render"),
        is_red,
    )
    .0;
    assert_eq!(red_before, 0);

    // Paint every face red: the cube turns red in place.
    let all: Vec<usize> = (0..faces).collect();
    headless
        .renderer()
        .paint_faces(id, &all, Rgba::rgb(1.0, 0.0, 0.0))
        .expect("paint");
    let (red, _) = count_pixels(
        headless
            .render(&scene, &camera, WIDTH, HEIGHT)
            .expect("render"),
        is_red,
    );
    assert!(red > (WIDTH * HEIGHT) as usize / 8, "painted: {red}");

    // Highlight everything: the red becomes orange-yellow.
    headless
        .renderer()
        .update_face_highlights(id, 0, &vec![true; faces])
        .expect("highlight");
    let image = headless
        .render(&scene, &camera, WIDTH, HEIGHT)
        .expect("render");
    let (highlighted, _) = count_pixels(image, |p| p[0] > 150 && p[1] > 70 && p[2] < 80);
    assert!(highlighted > red / 2, "highlighted: {highlighted}");
    headless
        .renderer()
        .clear_face_highlights(id)
        .expect("clear");

    // Recolour one range green, add a green line and a white point.
    headless
        .renderer()
        .update_face_colors(id, 0, &vec![Rgba::rgb(0.0, 1.0, 0.0); faces])
        .expect("recolour");
    scene.meshes[0].world_from_mesh = Mat4::from_translation(Vec3::new(0.0, 0.0, -1.0));
    scene.lines.push(LineSegment {
        start: Vec3::new(-0.05, 0.0, 0.02),
        end: Vec3::new(0.05, 0.0, 0.02),
        color: Rgba::rgb(0.0, 1.0, 1.0),
        width_px: 4.0,
    });
    scene.points.push(Point {
        position: Vec3::new(0.0, 0.0, 0.05),
        color: Rgba::rgb(1.0, 1.0, 1.0),
        size_px: 12.0,
    });
    let image = headless
        .render(&scene, &camera, WIDTH, HEIGHT)
        .expect("render");
    let (cyan, _) = count_pixels(image, |p| p[0] < 60 && p[1] > 180 && p[2] > 180);
    let (white, _) = count_pixels(image, |p| p[0] > 240 && p[1] > 240 && p[2] > 240);
    assert!(cyan > 100, "line drawn: {cyan}");
    assert!(white > 30, "point drawn: {white}");
    let (red, _) = count_pixels(image, is_red);
    assert_eq!(red, 0, "the mesh moved away below the view");
}

#[test]
fn errors_are_typed() {
    let mut headless = headless();
    let mesh = BuiltinObject::Cube.mesh();
    let (scene, camera) = object_scene(&mut headless, &mesh);
    assert!(matches!(
        headless.render(&scene, &camera, 0, 10),
        Err(RenderError::TargetSize { .. })
    ));
    let id = scene.meshes[0].mesh;
    assert!(matches!(
        headless
            .renderer()
            .update_face_colors(id, mesh.face_count(), &[Rgba::rgb(1.0, 1.0, 1.0)]),
        Err(RenderError::FaceRange { .. })
    ));
    assert!(headless.renderer().remove_mesh(id));
    assert!(!headless.renderer().remove_mesh(id));
    let error = headless
        .render(&scene, &camera, WIDTH, HEIGHT)
        .expect_err("removed mesh");
    assert!(matches!(error, RenderError::UnknownMesh(_)), "{error}");
    // A new mesh may reuse the slot but not the stale id.
    let new_id = headless.renderer().upload_mesh(&mesh).expect("upload");
    assert_ne!(new_id, id);
    assert!(headless.renderer().face_count(id).is_err());
    assert_eq!(
        headless.renderer().face_count(new_id).expect("count"),
        mesh.face_count()
    );
}
