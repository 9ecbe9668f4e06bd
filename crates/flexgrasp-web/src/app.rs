//! The page's application: the objects, the one being painted, the tool, the camera and what the
//! page reports — everything except the browser (so it is unit-tested natively and could run
//! elsewhere).
//!
//! The DOM glue (`crate::web`, wasm32 only) feeds it input events and file contents and reads back what to
//! show; the viewer draws [`App::mesh`] with [`App::camera`]. Every change sets a flag that the
//! glue collects with [`App::take_redraw`] (draw a frame) and [`App::take_ui_changed`] (refresh
//! the controls), so nothing is redrawn or rewritten unless something changed. What the page
//! reports ([`AppState`], [`AppInfo`]) is plain serialisable data.

use std::ops::Range;

use flexgrasp_core::mesh::export::to_obj_mtl;
use flexgrasp_core::mesh::{PreprocessError, TriangleMesh, decimate, hull, subdivide};
use flexgrasp_core::paint::{FacePicker, PaintMode, PaintedMesh, ScreenView};
use flexgrasp_render::OrbitCamera;
use glam::Vec2;
use serde::{Deserialize, Serialize};

use crate::candidates::{CandidateKey, CandidateOverlay};
use crate::controls::{
    CLICK_SLOP_PX, PointerInput, Tool, orbit_by_drag, pan_by_drag, zoom_by_factor, zoom_by_wheel,
};
use crate::objects::{
    BUILTIN_FILES, Loaded, PAGE_MAX_FACES, SourceFile, Units, file_stem, load_upload, sort_files,
    thousands,
};
use crate::planner::{PlanOutcome, PlanRequest, WorkerCommand, WorkerReply, advice};
use crate::scene_view::{Playback, SceneView};
use crate::scenes::{AlgorithmKey, GOAL_NAMES, GoalChoice, GripperKey, MeshData, SceneKey};
use crate::task_panel::{Job, PlanSummary, Status, TaskInfo, TaskPanel, ViewMode};

/// Which graphics API draws the view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RendererKind {
    /// WebGPU.
    #[serde(rename = "webgpu")]
    WebGpu,
    /// WebGL2 (wgpu's GL backend).
    #[serde(rename = "webgl")]
    WebGl,
}

impl RendererKind {
    /// The name shown in the page: `WebGPU` or `WebGL2`.
    pub fn label(self) -> &'static str {
        match self {
            RendererKind::WebGpu => "WebGPU",
            RendererKind::WebGl => "WebGL2",
        }
    }
}

/// What the page reports about itself; `window.flexgrasp.state()` returns it as a plain object
/// `{ ready, renderer, faces, forbidden_faces, object_name, tool, scene, gripper, algorithm,
/// goal, status, plan }`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AppState {
    /// True once an object is loaded and its first frame is drawn.
    pub ready: bool,
    /// The graphics API in use (`"webgpu"` or `"webgl"`), `null` until one started.
    pub renderer: Option<RendererKind>,
    /// Triangles of the current object (0 while none is loaded).
    pub faces: usize,
    /// Triangles of the current object that are forbidden (painted red: never to be touched).
    pub forbidden_faces: usize,
    /// The current object's name (also set when loading it failed).
    pub object_name: String,
    /// The current tool: `"orbit"`, `"paint"`, `"erase"` or `"fill"`.
    pub tool: Tool,
    /// The task scene: `"simple"`, `"near_wall"`, `"in_box"`, `"build_structure"`,
    /// `"industry_line"`.
    pub scene: SceneKey,
    /// The gripper: `"two_finger_adaptive"`, `"three_finger_parallel"`,
    /// `"robotiq_three_finger"`.
    pub gripper: GripperKey,
    /// `"analytical"` or `"dataset"`.
    pub algorithm: AlgorithmKey,
    /// `"a"` … `"d"`, or `"custom"` (a point clicked on the table).
    pub goal: String,
    /// `"idle"`, `"planning"`, `"executing"`, `"done"` or `"error"`.
    pub status: Status,
    /// The last plan, `null` before the first.
    pub plan: Option<PlanSummary>,
    /// Grasp candidates drawn ("Show candidates"; 0 while unticked).
    pub candidates_shown: usize,
}

/// Facts about the display that the DOM glue measures, reported in [`AppInfo`].
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct DisplayInfo {
    /// The adapter, e.g. `SwiftShader Device (BrowserWebGpu, Cpu)`.
    pub adapter: String,
    /// The canvas size in device pixels.
    pub canvas_px: [u32; 2],
    /// `window.devicePixelRatio`.
    pub device_pixel_ratio: f64,
    /// When the first frame was drawn (ms since the page started loading), if it was.
    pub first_frame_ms: Option<f64>,
}

/// More about the page than [`AppState`], for tests and the curious:
/// `window.flexgrasp.info()`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AppInfo {
    /// The names in the "Object" list.
    pub objects: Vec<String>,
    /// The index of the current object in [`AppInfo::objects`].
    pub current_object: Option<usize>,
    /// The current object's name.
    pub object_name: String,
    /// The stem of the export file names (`<stem>.obj`, `<stem>.mtl`).
    pub file_stem: String,
    /// Vertices of the current object.
    pub vertices: usize,
    /// Faces of the current object.
    pub faces: usize,
    /// Forbidden faces of the current object.
    pub forbidden_faces: usize,
    /// Bounding box size (m).
    pub size_m: [f32; 3],
    /// The unit the current file is read in.
    pub units: Option<Units>,
    /// Whether the unit was guessed from the size.
    pub units_guessed: bool,
    /// The current tool.
    pub tool: Tool,
    /// Brush radius (CSS px).
    pub brush_radius_px: f32,
    /// Largest angle between neighbouring faces that a region fill crosses (degrees).
    pub fill_angle_deg: f32,
    /// Strokes that can be undone.
    pub undo_steps: usize,
    /// Strokes that can be redone.
    pub redo_steps: usize,
    /// The graphics API in use.
    pub renderer: Option<RendererKind>,
    /// Frames drawn so far (the view is redrawn only when something changed).
    pub frames_drawn: u64,
    /// What just happened.
    pub message: String,
    /// The error shown, if any.
    pub error: Option<String>,
    /// What the loader fixed or skipped in the current object.
    pub warnings: Vec<String>,
    /// The last preprocessing step, e.g. `Decimate: 800 → 400 faces`.
    pub preprocess_report: String,
    /// Brush picks timed so far.
    pub picks: PickStats,
    /// What the DOM glue measured.
    pub display: DisplayInfo,
    /// The camera.
    pub camera: CameraInfo,
    /// The current object's bounding box `[min, max]` (m).
    pub bounds_m: [[f32; 3]; 2],
    /// The task: view, progress, playback.
    pub task: TaskInfo,
}

/// The camera, as reported in [`AppInfo`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraInfo {
    /// The point looked at (m).
    pub target_m: [f32; 3],
    /// Eye-to-target distance (m).
    pub distance_m: f32,
    /// Azimuth (rad).
    pub yaw_rad: f32,
    /// Elevation (rad).
    pub pitch_rad: f32,
}

/// Timings of the brush picks (the faces under the brush), in milliseconds of the page's clock.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PickStats {
    /// Picks timed.
    pub count: u64,
    /// The last pick.
    pub last_ms: f64,
    /// The slowest pick.
    pub max_ms: f64,
    /// All picks together.
    pub total_ms: f64,
}

impl PickStats {
    fn record(&mut self, ms: f64) {
        self.count += 1;
        self.last_ms = ms;
        self.max_ms = self.max_ms.max(ms);
        self.total_ms += ms;
    }
}

/// An export: the OBJ and MTL texts with their file names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Export {
    /// `<stem>.obj`.
    pub obj_name: String,
    /// The OBJ text.
    pub obj: String,
    /// `<stem>.mtl` (named by the OBJ's `mtllib`).
    pub mtl_name: String,
    /// The MTL text.
    pub mtl: String,
}

/// The default brush radius (CSS px).
pub const DEFAULT_BRUSH_RADIUS_PX: f32 = 16.0;
/// The brush radius range (CSS px).
pub const BRUSH_RADIUS_RANGE_PX: (f32, f32) = (2.0, 80.0);
/// The default largest angle a region fill crosses between neighbouring faces (degrees).
pub const DEFAULT_FILL_ANGLE_DEG: f32 = 15.0;
/// Along a stroke the brush is applied at least every this fraction of its radius, so that fast
/// drags leave no gaps between pointer events.
const STROKE_SPACING_RADII: f32 = 0.5;
/// At most this many brush applications between two pointer events.
const MAX_STROKE_STEPS: usize = 64;
/// How many recent pick times are kept for [`App::pick_times`].
pub const PICK_HISTORY: usize = 4096;
/// The camera keeps within these multiples of the object's size.
const DISTANCE_RANGE_SIZES: (f32, f32) = (0.05, 50.0);

/// Where an object in the list comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// `BUILTIN_FILES[i]`.
    Builtin(usize),
    /// An uploaded file.
    Upload,
    /// Made by the page (a scene's own object, e.g. the industry line's bar).
    Generated,
}

/// An object of the list: loaded when first shown, then kept with its paint.
#[derive(Debug)]
struct ObjectEntry {
    name: String,
    stem: String,
    origin: Origin,
    loaded: Option<LoadedObject>,
}

/// A loaded object: its paint, its picking structure and how it was read.
#[derive(Debug)]
struct LoadedObject {
    painted: PaintedMesh,
    picker: FacePicker,
    units: Units,
    units_guessed: bool,
    warnings: Vec<String>,
}

impl LoadedObject {
    fn new(loaded: Loaded) -> LoadedObject {
        let picker = FacePicker::new(&loaded.mesh);
        LoadedObject {
            painted: PaintedMesh::new(loaded.mesh),
            picker,
            units: loaded.units,
            units_guessed: loaded.units_guessed,
            warnings: loaded.warnings.iter().map(ToString::to_string).collect(),
        }
    }
}

/// What the pointers are doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Gesture {
    Idle,
    Orbit {
        id: i32,
        last: Vec2,
    },
    Pan {
        id: i32,
        last: Vec2,
    },
    Stroke {
        id: i32,
        last: Vec2,
    },
    /// The fill tool's press: a click fills, a drag turns into orbiting.
    FillPress {
        id: i32,
        start: Vec2,
    },
    /// Two fingers: pinch zooms, moving both pans.
    Pinch,
}

/// The application. See the module documentation.
#[derive(Debug)]
pub struct App {
    objects: Vec<ObjectEntry>,
    current: Option<usize>,
    tool: Tool,
    brush_radius_px: f32,
    fill_angle_deg: f32,
    renderer: Option<RendererKind>,
    frames_drawn: u64,
    camera: OrbitCamera,
    viewport_px: Vec2,
    gesture: Gesture,
    /// Fingers down: id and last position.
    touches: Vec<(i32, Vec2)>,
    message: String,
    error: Option<String>,
    geometry_version: u64,
    objects_version: u64,
    preprocess_report: String,
    picks: PickStats,
    /// The most recent pick times (ms), oldest first, at most [`PICK_HISTORY`].
    pick_history: std::collections::VecDeque<f64>,
    clock: fn() -> f64,
    display: DisplayInfo,
    redraw: bool,
    ui_changed: bool,
    task: TaskPanel,
    /// Where the current press started (a click in the scene sets the goal).
    press_start: Option<Vec2>,
    /// "Show candidates".
    candidates: CandidateOverlay,
}

impl Default for App {
    fn default() -> Self {
        Self::new()
    }
}

fn no_clock() -> f64 {
    0.0
}

impl App {
    /// The application with the built-in objects listed and the first (the cube) loaded.
    pub fn new() -> App {
        let objects = BUILTIN_FILES
            .iter()
            .enumerate()
            .map(|(index, files)| ObjectEntry {
                name: files.object.display_name().to_owned(),
                stem: files.object.file_stem().to_owned(),
                origin: Origin::Builtin(index),
                loaded: None,
            })
            .collect();
        let mut app = App {
            objects,
            current: None,
            tool: Tool::default(),
            brush_radius_px: DEFAULT_BRUSH_RADIUS_PX,
            fill_angle_deg: DEFAULT_FILL_ANGLE_DEG,
            renderer: None,
            frames_drawn: 0,
            camera: OrbitCamera::default(),
            viewport_px: Vec2::new(800.0, 600.0),
            gesture: Gesture::Idle,
            touches: Vec::new(),
            message: String::new(),
            error: None,
            geometry_version: 0,
            objects_version: 0,
            preprocess_report: String::new(),
            picks: PickStats::default(),
            pick_history: std::collections::VecDeque::with_capacity(PICK_HISTORY),
            clock: no_clock,
            display: DisplayInfo::default(),
            redraw: true,
            ui_changed: true,
            task: TaskPanel {
                speed: 1.0,
                next_id: 1,
                ..TaskPanel::default()
            },
            press_start: None,
            candidates: CandidateOverlay::default(),
        };
        app.select_object(0);
        app
    }

    /// Sets the clock that times brush picks (ms; the page uses `performance.now`).
    pub fn set_clock(&mut self, clock: fn() -> f64) {
        self.clock = clock;
    }

    // --- objects ---------------------------------------------------------------------------

    /// The names of the "Object" list: the built-in objects, then uploads by file name.
    pub fn object_names(&self) -> impl Iterator<Item = &str> {
        self.objects.iter().map(|entry| entry.name.as_str())
    }

    /// Changes whenever the list of objects changes (to rebuild the page's list only then).
    pub fn objects_version(&self) -> u64 {
        self.objects_version
    }

    /// The index of the current object.
    pub fn current_object(&self) -> Option<usize> {
        self.current
    }

    /// Shows object `index` of the list (loading it the first time), framing the camera on it.
    /// A built-in object that fails to load leaves the previous one shown.
    pub fn select_object(&mut self, index: usize) {
        let Some(entry) = self.objects.get_mut(index) else {
            return;
        };
        if entry.loaded.is_none()
            && let Origin::Builtin(builtin) = entry.origin
        {
            match BUILTIN_FILES[builtin].load().map(LoadedObject::new) {
                Ok(loaded) => entry.loaded = Some(loaded),
                Err(error) => {
                    self.show_error(error);
                    if self.current.is_none() {
                        self.current = Some(index);
                    }
                    return;
                }
            }
        }
        self.end_gesture();
        self.current = Some(index);
        self.error = None;
        self.geometry_changed(true);
        let name = self.objects[index].name.clone();
        self.message = format!("Showing {name}.");
    }

    /// Loads uploaded (or dropped) files: every OBJ, OFF and STL among them (an OBJ with the MTL
    /// files chosen with it) joins the object list under its file name, replacing an upload of
    /// the same name, and the last one loaded is shown. A file that fails is reported in the
    /// error and the previous object stays shown.
    pub fn load_files(&mut self, files: &[SourceFile]) {
        let sorted = sort_files(files);
        let mut errors = Vec::new();
        if sorted.meshes.is_empty() {
            errors.push(if sorted.materials.is_empty() {
                let names: Vec<&str> = sorted.unknown.iter().map(|f| f.name.as_str()).collect();
                format!(
                    "Could not load {}: not a mesh file this page reads. Choose an .obj (with \
                     its .mtl), .off or .stl file.",
                    if names.is_empty() {
                        "nothing".to_owned()
                    } else {
                        names.join(", ")
                    }
                )
            } else {
                "A material library (.mtl) alone is not a mesh: choose the .obj file together \
                 with its .mtl file."
                    .to_owned()
            });
        }
        let mut shown = None;
        for file in &sorted.meshes {
            match load_upload(file, &sorted.materials).map(LoadedObject::new) {
                Ok(loaded) => {
                    let index = match self
                        .objects
                        .iter()
                        .position(|e| e.origin == Origin::Upload && e.name == file.name)
                    {
                        Some(index) => index,
                        None => {
                            self.objects.push(ObjectEntry {
                                name: file.name.clone(),
                                stem: file_stem(&file.name).to_owned(),
                                origin: Origin::Upload,
                                loaded: None,
                            });
                            self.objects.len() - 1
                        }
                    };
                    self.objects[index].loaded = Some(loaded);
                    self.objects_version += 1;
                    shown = Some(index);
                }
                Err(error) => errors.push(error),
            }
        }
        if let Some(index) = shown {
            self.select_object(index);
            let entry = &self.objects[index];
            if let Some(loaded) = &entry.loaded {
                let mut message = format!(
                    "Loaded {}: {} faces, {} forbidden, read in {}{}.",
                    entry.name,
                    thousands(loaded.painted.mesh().face_count()),
                    thousands(loaded.painted.forbidden_count()),
                    loaded.units.symbol(),
                    if loaded.units_guessed {
                        " (guessed from its size)"
                    } else {
                        ""
                    }
                );
                if let Some(warning) = loaded.warnings.first() {
                    message.push_str(&format!(" Note: {warning}."));
                }
                self.message = message;
            }
        }
        if !errors.is_empty() {
            if shown.is_none() {
                self.message = format!("Nothing loaded; still showing {}.", self.object_name());
            }
            self.show_error(errors.join("\n"));
        }
        self.ui_changed = true;
    }

    /// Reads the current object in another unit (rescaling it; paint and history stay).
    pub fn set_units(&mut self, units: Units) {
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        if loaded.units == units {
            return;
        }
        let factor = units.metres() / loaded.units.metres();
        loaded.painted.scale(factor);
        loaded.units = units;
        loaded.units_guessed = false;
        loaded.picker = FacePicker::new(loaded.painted.mesh());
        self.message = format!("Reading the object in {}.", units.symbol());
        self.geometry_changed(true);
    }

    fn loaded(&self) -> Option<&LoadedObject> {
        self.objects.get(self.current?)?.loaded.as_ref()
    }

    fn loaded_mut(&mut self) -> Option<&mut LoadedObject> {
        self.objects.get_mut(self.current?)?.loaded.as_mut()
    }

    /// The current object's mesh with its paint (forbidden faces red).
    pub fn mesh(&self) -> Option<&TriangleMesh> {
        self.loaded().map(|loaded| loaded.painted.mesh())
    }

    /// Changes whenever the current mesh's geometry changes (another object, preprocessing,
    /// units): the viewer uploads the mesh again.
    pub fn geometry_version(&self) -> u64 {
        self.geometry_version
    }

    /// The faces whose colour changed since the last call (one range), for the viewer.
    pub fn take_changed_faces(&mut self) -> Option<Range<usize>> {
        self.loaded_mut()?.painted.take_changed_faces()
    }

    fn geometry_changed(&mut self, frame: bool) {
        self.geometry_version += 1;
        if frame && self.task.view_mode == ViewMode::Object {
            self.camera = OrbitCamera::default();
            self.frame_object();
        }
        self.redraw = true;
        self.ui_changed = true;
    }

    // --- the view ----------------------------------------------------------------------------

    /// The camera.
    pub fn camera(&self) -> &OrbitCamera {
        &self.camera
    }

    /// The view's size in CSS pixels (input positions are in these).
    pub fn viewport_px(&self) -> Vec2 {
        self.viewport_px
    }

    /// Sets the view's size in CSS pixels.
    pub fn set_viewport(&mut self, viewport_px: Vec2) {
        if viewport_px.is_finite() && viewport_px.cmpgt(Vec2::ZERO).all() {
            if viewport_px != self.viewport_px {
                self.redraw = true;
            }
            self.viewport_px = viewport_px;
        }
    }

    fn aspect(&self) -> f32 {
        self.viewport_px.x / self.viewport_px.y
    }

    /// Points the camera at the current object so that it fills the view.
    pub fn frame_object(&mut self) {
        if self.task.view_mode == ViewMode::Scene
            && let Some(view) = &self.task.view
        {
            let (min, max) = view.bounds();
            let aspect = self.aspect();
            self.camera.frame_bounds(min, max, aspect);
            self.redraw = true;
            return;
        }
        let Some(mesh) = self.mesh() else {
            return;
        };
        let (min, max) = mesh.bounds();
        let aspect = self.aspect();
        self.camera.frame_bounds(min, max, aspect);
        self.redraw = true;
    }

    fn distance_range_m(&self) -> (f32, f32) {
        if self.task.view_mode == ViewMode::Scene {
            return (0.05, 20.0);
        }
        let size = self.mesh().map_or(1.0, |mesh| mesh.bbox_size().length());
        (size * DISTANCE_RANGE_SIZES.0, size * DISTANCE_RANGE_SIZES.1)
    }

    /// How the camera sees the scene, for picking.
    pub fn screen_view(&self) -> Option<ScreenView> {
        ScreenView::new(
            self.camera.view_proj(self.aspect()),
            self.camera.eye(),
            self.viewport_px,
        )
    }

    /// Where face `face`'s centroid appears in the view (CSS px), if it is in front of the eye.
    pub fn project_face(&self, face: usize) -> Option<Vec2> {
        let centroid = *self.mesh()?.centroids().get(face)?;
        self.screen_view()?.project(centroid)
    }

    /// The face under a point of the view (CSS px), if any.
    pub fn face_at(&self, position_px: Vec2) -> Option<usize> {
        let view = self.screen_view()?;
        self.loaded()?.picker.pick(&view, position_px)
    }

    /// Whether face `face`'s centroid is visible (facing the eye, nothing in front).
    pub fn face_visible(&self, face: usize) -> bool {
        let (Some(view), Some(loaded)) = (self.screen_view(), self.loaded()) else {
            return false;
        };
        face < loaded.picker.face_count() && loaded.picker.is_visible(&view, face)
    }

    // --- renderer status ---------------------------------------------------------------------

    /// Records that the view started with `kind`.
    pub fn renderer_started(&mut self, kind: RendererKind) {
        self.renderer = Some(kind);
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Records that the view could not start.
    pub fn renderer_failed(&mut self, reason: &str) {
        self.show_error(format!(
            "The 3D view could not start: {reason}. The page needs WebGPU or WebGL2."
        ));
    }

    /// Records a drawn frame.
    pub fn frame_drawn(&mut self) {
        self.frames_drawn += 1;
        if self.frames_drawn == 1 {
            self.ui_changed = true;
        }
    }

    /// Sets what the DOM glue measured about the display.
    pub fn set_display_info(&mut self, display: DisplayInfo) {
        self.display = display;
    }

    /// The display facts last set.
    pub fn display_info(&self) -> &DisplayInfo {
        &self.display
    }

    /// Whether a frame should be drawn; clears the request.
    pub fn take_redraw(&mut self) -> bool {
        std::mem::take(&mut self.redraw)
    }

    /// Whether a frame was asked for (without clearing the request).
    pub fn redraw_requested(&self) -> bool {
        self.redraw
    }

    /// Asks for a frame (after a resize, say).
    pub fn request_redraw(&mut self) {
        self.redraw = true;
    }

    /// Asks for the page's controls to be refreshed (the pointer entered the view, say).
    pub fn request_ui_refresh(&mut self) {
        self.ui_changed = true;
    }

    /// Shows `message` as what is happening (e.g. `Decimating…` before a slow step).
    pub fn note(&mut self, message: &str) {
        message.clone_into(&mut self.message);
        self.ui_changed = true;
    }

    /// Whether the page's controls and texts need refreshing; clears the flag.
    pub fn take_ui_changed(&mut self) -> bool {
        std::mem::take(&mut self.ui_changed)
    }

    // --- tools and painting --------------------------------------------------------------------

    /// The current tool.
    pub fn tool(&self) -> Tool {
        self.tool
    }

    /// Chooses the tool.
    pub fn set_tool(&mut self, tool: Tool) {
        if tool != self.tool {
            self.end_gesture();
            self.tool = tool;
            self.message = match tool {
                Tool::Orbit => "Drag to turn the view.",
                Tool::Paint => "Drag over the object to mark faces forbidden.",
                Tool::Erase => "Drag over the object to erase forbidden paint.",
                Tool::Fill => "Click the object to fill a smooth region.",
            }
            .to_owned();
            self.ui_changed = true;
        }
    }

    /// The brush radius (CSS px).
    pub fn brush_radius_px(&self) -> f32 {
        self.brush_radius_px
    }

    /// Sets the brush radius (CSS px), within [`BRUSH_RADIUS_RANGE_PX`].
    pub fn set_brush_radius(&mut self, radius_px: f32) {
        if radius_px.is_finite() {
            self.brush_radius_px =
                radius_px.clamp(BRUSH_RADIUS_RANGE_PX.0, BRUSH_RADIUS_RANGE_PX.1);
            self.ui_changed = true;
        }
    }

    /// The largest angle between neighbouring faces a fill crosses (degrees).
    pub fn fill_angle_deg(&self) -> f32 {
        self.fill_angle_deg
    }

    /// Sets the fill angle (degrees, 1 to 90).
    pub fn set_fill_angle(&mut self, degrees: f32) {
        if degrees.is_finite() {
            self.fill_angle_deg = degrees.clamp(1.0, 90.0);
            self.ui_changed = true;
        }
    }

    /// Paints (or erases) under the brush at `position_px`, as part of the open stroke.
    fn brush_at(&mut self, position_px: Vec2) {
        let Some(view) = self.screen_view() else {
            return;
        };
        let radius = self.brush_radius_px;
        let clock = self.clock;
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        let start = clock();
        let faces = loaded.picker.brush_faces(&view, position_px, radius);
        let elapsed = clock() - start;
        let changed = loaded.painted.stroke_faces(faces);
        self.picks.record(elapsed);
        if self.pick_history.len() == PICK_HISTORY {
            self.pick_history.pop_front();
        }
        self.pick_history.push_back(elapsed);
        if changed > 0 {
            self.redraw = true;
            self.ui_changed = true;
        }
    }

    /// Paints along a stroke from `from` to `to`, every half brush radius.
    fn brush_along(&mut self, from: Vec2, to: Vec2) {
        let spacing = (self.brush_radius_px * STROKE_SPACING_RADII).max(1.0);
        let steps = ((from.distance(to) / spacing).ceil() as usize).clamp(1, MAX_STROKE_STEPS);
        for step in 1..=steps {
            self.brush_at(from.lerp(to, step as f32 / steps as f32));
        }
    }

    fn begin_stroke(&mut self, id: i32, position_px: Vec2) {
        let mode = if self.tool == Tool::Erase {
            PaintMode::Erase
        } else {
            PaintMode::Paint
        };
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        loaded.painted.begin_stroke(mode);
        self.gesture = Gesture::Stroke {
            id,
            last: position_px,
        };
        self.brush_at(position_px);
    }

    fn end_stroke(&mut self) {
        let tool = self.tool;
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        if loaded.painted.end_stroke() {
            self.message = format!(
                "{} — {} forbidden. Undo with Ctrl+Z.",
                if tool == Tool::Erase {
                    "Erased a stroke"
                } else {
                    "Painted a stroke"
                },
                thousands(loaded.painted.forbidden_count())
            );
        }
        // The candidates wait for the end of a stroke (`update_candidates`).
        self.redraw |= self.candidates.enabled();
        self.ui_changed = true;
    }

    /// Fills the smooth region around the face under `position_px` (as one undo step).
    pub fn fill_at(&mut self, position_px: Vec2) {
        let Some(view) = self.screen_view() else {
            return;
        };
        let angle = self.fill_angle_deg.to_radians();
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        let Some(face) = loaded.picker.pick(&view, position_px) else {
            self.message = "Click on the object to fill a region.".to_owned();
            self.ui_changed = true;
            return;
        };
        let region = loaded.picker.fill_region(face, angle);
        let size = region.len();
        let changed = loaded.painted.apply(region, PaintMode::Paint);
        self.message = if changed > 0 {
            format!(
                "Filled a region of {} faces ({} newly forbidden).",
                thousands(size),
                thousands(changed)
            )
        } else {
            format!(
                "That region ({} faces) is already forbidden.",
                thousands(size)
            )
        };
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Undoes the last stroke, fill or clear.
    pub fn undo(&mut self) {
        self.end_gesture();
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        self.message = match loaded.painted.undo() {
            Some(faces) => format!("Undid a step ({} faces).", thousands(faces)),
            None => "Nothing to undo.".to_owned(),
        };
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Redoes the last undone step.
    pub fn redo(&mut self) {
        self.end_gesture();
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        self.message = match loaded.painted.redo() {
            Some(faces) => format!("Redid a step ({} faces).", thousands(faces)),
            None => "Nothing to redo.".to_owned(),
        };
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Erases all paint (one undo step).
    pub fn clear_paint(&mut self) {
        self.end_gesture();
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        let cleared = loaded.painted.clear();
        self.message = format!("Cleared {} forbidden faces.", thousands(cleared));
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Whether there is something to undo.
    pub fn can_undo(&self) -> bool {
        self.loaded()
            .is_some_and(|loaded| loaded.painted.undo_steps() > 0)
    }

    /// Whether there is something to redo.
    pub fn can_redo(&self) -> bool {
        self.loaded()
            .is_some_and(|loaded| loaded.painted.redo_steps() > 0)
    }

    // --- preprocessing -------------------------------------------------------------------------

    /// Decimates the current object to about `ratio` × its faces, keeping the paint.
    pub fn decimate(&mut self, ratio: f32) {
        self.preprocess("Decimate", |mesh| decimate::decimate(mesh, ratio));
    }

    /// Subdivides the current object `levels` times, keeping the paint.
    pub fn subdivide(&mut self, levels: u32) {
        self.preprocess("Subdivide", |mesh| {
            subdivide::subdivide(mesh, levels, PAGE_MAX_FACES)
        });
    }

    /// Replaces the current object by its convex hull, whose faces inherit the paint.
    pub fn convex_hull(&mut self) {
        self.preprocess("Convex hull", hull::convex_hull);
    }

    /// The last preprocessing step's before and after, e.g. `Decimate: 800 → 400 faces`.
    pub fn preprocess_report(&self) -> &str {
        &self.preprocess_report
    }

    fn preprocess(
        &mut self,
        name: &str,
        operation: impl FnOnce(&TriangleMesh) -> Result<TriangleMesh, PreprocessError>,
    ) {
        self.end_gesture();
        let Some(loaded) = self.loaded_mut() else {
            return;
        };
        let before = loaded.painted.mesh().face_count();
        let result = loaded
            .painted
            .replace_geometry(operation)
            .map_err(|error| format!("{name} failed: {error}."))
            .map(|()| FacePicker::new(loaded.painted.mesh()));
        match result {
            Ok(picker) => {
                loaded.picker = picker;
                let after = loaded.painted.mesh().face_count();
                let forbidden = loaded.painted.forbidden_count();
                self.preprocess_report = format!(
                    "{name}: {} → {} faces ({} forbidden)",
                    thousands(before),
                    thousands(after),
                    thousands(forbidden)
                );
                self.message = format!("{}.", self.preprocess_report);
                self.error = None;
                self.geometry_changed(false);
            }
            Err(error) => self.show_error(error),
        }
    }

    // --- export --------------------------------------------------------------------------------

    /// The current object as OBJ + MTL (forbidden faces in the red `forbidden` material).
    pub fn export(&mut self) -> Option<Export> {
        let entry = self.objects.get(self.current?)?;
        let mesh = entry.loaded.as_ref()?.painted.mesh();
        let mtl_name = format!("{}.mtl", entry.stem);
        let export = to_obj_mtl(mesh, &mtl_name);
        let obj_name = format!("{}.obj", entry.stem);
        self.message = format!(
            "Saved {obj_name} and {mtl_name} ({} faces, {} forbidden).",
            thousands(mesh.face_count()),
            thousands(mesh.forbidden_count())
        );
        self.ui_changed = true;
        Some(Export {
            obj_name,
            obj: export.obj,
            mtl_name,
            mtl: export.mtl,
        })
    }

    // --- input ---------------------------------------------------------------------------------

    /// A pointer was pressed in the view. Returns whether the page should capture it (keep
    /// sending its moves even outside the view).
    pub fn pointer_down(&mut self, input: &PointerInput) -> bool {
        let position = input.position_px;
        self.press_start = (input.button == 0).then_some(position);
        if input.touch {
            self.touches.retain(|&(id, _)| id != input.id);
            self.touches.push((input.id, position));
            if self.touches.len() >= 2 {
                self.end_gesture();
                self.gesture = Gesture::Pinch;
                return true;
            }
        }
        if self.gesture != Gesture::Idle {
            return false;
        }
        let id = input.id;
        let modifiers = input.modifiers;
        let pan = input.button == 1 || input.button == 2 || (input.button == 0 && modifiers.shift);
        if pan {
            self.gesture = Gesture::Pan { id, last: position };
            return true;
        }
        if input.button != 0 {
            return false;
        }
        // The scene view is for looking and choosing a goal: every tool orbits there.
        let orbit_modifier =
            modifiers.ctrl || modifiers.alt || self.task.view_mode == ViewMode::Scene;
        self.gesture = match self.tool {
            Tool::Paint | Tool::Erase if !orbit_modifier && self.mesh().is_some() => {
                self.begin_stroke(id, position);
                return true;
            }
            Tool::Fill if !orbit_modifier => Gesture::FillPress {
                id,
                start: position,
            },
            _ => Gesture::Orbit { id, last: position },
        };
        true
    }

    /// A pointer moved to `position_px` (view CSS px).
    pub fn pointer_move(&mut self, id: i32, position_px: Vec2) {
        if self.gesture == Gesture::Pinch {
            self.pinch_move(id, position_px);
            return;
        }
        let height = self.viewport_px.y;
        match self.gesture {
            Gesture::Orbit { id: down, last } if down == id => {
                orbit_by_drag(&mut self.camera, position_px - last, height);
                self.gesture = Gesture::Orbit {
                    id,
                    last: position_px,
                };
                self.redraw = true;
            }
            Gesture::Pan { id: down, last } if down == id => {
                pan_by_drag(&mut self.camera, position_px - last, height);
                self.gesture = Gesture::Pan {
                    id,
                    last: position_px,
                };
                self.redraw = true;
            }
            Gesture::Stroke { id: down, last } if down == id => {
                self.brush_along(last, position_px);
                self.gesture = Gesture::Stroke {
                    id,
                    last: position_px,
                };
            }
            Gesture::FillPress { id: down, start }
                if down == id && start.distance(position_px) > CLICK_SLOP_PX =>
            {
                orbit_by_drag(&mut self.camera, position_px - start, height);
                self.gesture = Gesture::Orbit {
                    id,
                    last: position_px,
                };
                self.redraw = true;
            }
            _ => {}
        }
        if let Some(touch) = self.touches.iter_mut().find(|(touch, _)| *touch == id) {
            touch.1 = position_px;
        }
    }

    fn pinch_move(&mut self, id: i32, position_px: Vec2) {
        let [(a, pa), (b, pb)] = match self.touches.as_slice() {
            [first, second, ..] => [*first, *second],
            _ => return,
        };
        let (new_a, new_b) = if id == a {
            (position_px, pb)
        } else if id == b {
            (pa, position_px)
        } else {
            return;
        };
        let before = pa.distance(pb);
        let after = new_a.distance(new_b);
        if before > 1.0 && after > 1.0 {
            let range = self.distance_range_m();
            zoom_by_factor(&mut self.camera, before / after, range);
        }
        let pan = 0.5 * ((new_a + new_b) - (pa + pb));
        pan_by_drag(&mut self.camera, pan, self.viewport_px.y);
        for touch in &mut self.touches {
            if touch.0 == id {
                touch.1 = position_px;
            }
        }
        self.redraw = true;
    }

    /// A pointer was released (or cancelled) at `position_px`.
    pub fn pointer_up(&mut self, id: i32, position_px: Vec2) {
        self.touches.retain(|&(touch, _)| touch != id);
        match self.gesture {
            Gesture::Pinch if self.touches.len() < 2 => {
                self.gesture = Gesture::Idle;
            }
            Gesture::Stroke { id: down, last } if down == id => {
                if last != position_px {
                    self.brush_along(last, position_px);
                }
                self.end_stroke();
                self.gesture = Gesture::Idle;
            }
            Gesture::FillPress { id: down, .. } if down == id => {
                self.gesture = Gesture::Idle;
                self.fill_at(position_px);
            }
            Gesture::Orbit { id: down, .. } if down == id => {
                self.gesture = Gesture::Idle;
                let click = self
                    .press_start
                    .is_some_and(|start| start.distance(position_px) <= CLICK_SLOP_PX);
                if click && self.task.view_mode == ViewMode::Scene {
                    self.click_scene(position_px);
                }
            }
            Gesture::Pan { id: down, .. } if down == id => {
                self.gesture = Gesture::Idle;
            }
            _ => {}
        }
    }

    /// Ends whatever the pointers were doing (an open stroke is kept as an undo step).
    fn end_gesture(&mut self) {
        if let Gesture::Stroke { .. } = self.gesture {
            self.end_stroke();
        }
        self.gesture = Gesture::Idle;
    }

    /// The wheel turned by `delta_px` (positive: zoom out).
    pub fn wheel(&mut self, delta_px: f32) {
        if delta_px.is_finite() && delta_px != 0.0 {
            let range = self.distance_range_m();
            zoom_by_wheel(&mut self.camera, delta_px, range);
            self.redraw = true;
        }
    }

    /// A double click frames the object.
    pub fn double_click(&mut self) {
        self.frame_object();
    }

    /// A key was pressed (`key` as the DOM's `KeyboardEvent.key`); returns whether it was used.
    /// O, P, E, F choose the tool; Ctrl+Z undoes, Ctrl+Shift+Z and Ctrl+Y redo.
    pub fn key(&mut self, key: &str, ctrl: bool, shift: bool, alt: bool) -> bool {
        let key = key.to_ascii_lowercase();
        if ctrl && !alt {
            return match (key.as_str(), shift) {
                ("z", false) => {
                    self.undo();
                    true
                }
                ("z", true) | ("y", false) => {
                    self.redo();
                    true
                }
                _ => false,
            };
        }
        if alt || ctrl {
            return false;
        }
        if let Some(digit) = key.parse::<usize>().ok().filter(|d| (1..=9).contains(d)) {
            if digit <= self.objects.len() {
                self.select_object(digit - 1);
                self.object_changed_for_task();
            }
            return true;
        }
        if GOAL_NAMES.contains(&key.as_str()) {
            self.set_goal(GoalChoice::Named(key));
            return true;
        }
        match Tool::from_shortcut(&key) {
            Some(tool) => {
                self.set_tool(tool);
                true
            }
            None => false,
        }
    }

    // --- the task: scene, gripper, goal, planning, playback ----------------------------------

    /// The task panel's state.
    pub fn task(&self) -> &TaskPanel {
        &self.task
    }

    /// The scene view, once the scene was shown.
    pub fn scene_view(&self) -> Option<&SceneView> {
        self.task.view.as_ref()
    }

    /// The frame to draw and where every slot of the scene view goes (gripper meshes brought
    /// up to date), in the scene view only.
    pub fn prepare_scene(
        &mut self,
    ) -> Option<(crate::scene_view::Frame, Vec<crate::scene_view::Placed>)> {
        if self.task.view_mode != ViewMode::Scene {
            return None;
        }
        let frame = self.task.frame()?;
        let copies = self.copies();
        let painted = self
            .current
            .and_then(|i| self.objects.get(i)?.loaded.as_ref())
            .map(|loaded| loaded.painted.mesh());
        if let (Some(view), Some(mesh)) = (self.task.view.as_mut(), painted.filter(|_| copies > 0))
        {
            // The copies show the current paint too: the version follows geometry and paint.
            let paint = mesh
                .forbidden()
                .iter()
                .enumerate()
                .filter(|(_, red)| **red)
                .fold(0xcbf2_9ce4_8422_2325_u64, |h, (face, _)| {
                    (h ^ face as u64).wrapping_mul(0x0100_0000_01b3)
                });
            view.show_copies_as(copies, mesh, self.geometry_version ^ paint.rotate_left(17));
        }
        let placed = self.task.view.as_mut()?.place(&frame);
        Some((frame, placed))
    }

    /// What the view shows.
    pub fn view_mode(&self) -> ViewMode {
        self.task.view_mode
    }

    fn ensure_scene_view(&mut self) {
        if self
            .task
            .view
            .as_ref()
            .is_some_and(|view| view.key == self.task.scene)
        {
            return;
        }
        match self.task.scene.resolve() {
            Ok(resolved) => {
                let resolved = crate::scenes::with_copies(resolved, self.copies());
                self.task.view = Some(SceneView::new(self.task.scene, resolved, self.task.gripper));
            }
            Err(error) => self.show_error(error),
        }
    }

    /// Shows the object alone (for painting) or the task scene.
    pub fn set_view_mode(&mut self, mode: ViewMode) {
        if mode == ViewMode::Scene {
            self.ensure_scene_view();
        }
        if mode != self.task.view_mode {
            self.end_gesture();
            self.task.view_mode = mode;
            self.camera = OrbitCamera::default();
            self.frame_object();
        }
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Forgets the plan (the choices changed).
    fn reset_plan(&mut self) {
        if self.task.running.is_some_and(|(_, job)| job == Job::Plan) {
            return;
        }
        self.task.outcome = None;
        self.task.tasks.clear();
        self.task.playback = None;
        self.task.playing = false;
        self.task.time_secs = 0.0;
        self.task.advice.clear();
        if self.task.status != Status::Planning {
            self.task.status = Status::Idle;
        }
        self.redraw = true;
        self.ui_changed = true;
    }

    /// Another object was chosen: the plan was for the previous one.
    pub fn object_changed_for_task(&mut self) {
        self.reset_plan();
    }

    /// Chooses the scene: shows it and puts its own object in the list's selection.
    pub fn select_scene(&mut self, key: SceneKey) {
        if !key.available() {
            self.show_error(format!(
                "The {} scene is not available yet (its scene file is still being written); \
                 choose another scene.",
                key.label()
            ));
            return;
        }
        self.task.scene = key;
        self.task.view = None;
        if !matches!(&self.task.goal, GoalChoice::Named(_)) {
            self.task.goal = GoalChoice::default();
        }
        self.ensure_scene_view();
        self.select_scene_object();
        self.reset_plan();
        self.task.view_mode = ViewMode::Object;
        self.set_view_mode(ViewMode::Scene);
        self.message = format!("Scene: {}.", key.label());
    }

    /// Selects the scene's own object in the list (adding it when it is not a built-in).
    fn select_scene_object(&mut self) {
        let Some(view) = &self.task.view else {
            return;
        };
        let Some(body) = view.resolved.scene.objects.first() else {
            return;
        };
        if let Some(builtin) = body.shape.builtin_object() {
            if let Some(index) = self.objects.iter().position(
                |e| matches!(e.origin, Origin::Builtin(i) if BUILTIN_FILES[i].object == builtin),
            ) {
                self.select_object(index);
            }
            return;
        }
        let name = capitalised(&body.name);
        let index = match self
            .objects
            .iter()
            .position(|e| e.origin == Origin::Generated && e.name == name)
        {
            Some(index) => index,
            None => {
                let Some(mesh) = view.resolved.object_meshes.first().cloned() else {
                    return;
                };
                let loaded = LoadedObject::new(Loaded {
                    mesh,
                    warnings: Vec::new(),
                    units: Units::Metres,
                    units_guessed: false,
                });
                self.objects.push(ObjectEntry {
                    stem: body.name.clone(),
                    name,
                    origin: Origin::Generated,
                    loaded: Some(loaded),
                });
                self.objects_version += 1;
                self.objects.len() - 1
            }
        };
        self.select_object(index);
    }

    /// Chooses the gripper.
    pub fn set_gripper(&mut self, gripper: GripperKey) {
        if gripper != self.task.gripper {
            self.task.gripper = gripper;
            self.task.view = None;
            if self.task.view_mode == ViewMode::Scene {
                self.ensure_scene_view();
            }
            self.reset_plan();
        }
    }

    /// Copies of the object placed besides it in this scene (none where they do not apply).
    fn copies(&self) -> usize {
        if self.task.scene.takes_copies() {
            self.task.copies
        } else {
            0
        }
    }

    /// The "Objects" count: the object and `count − 1` copies of it at free spots on the table
    /// (1 to `scenes::MAX_OBJECTS`; scenes with one object on a table only), planned one after
    /// the other.
    pub fn set_object_count(&mut self, count: usize) {
        let copies = count.clamp(1, crate::scenes::MAX_OBJECTS) - 1;
        if copies == self.task.copies {
            return;
        }
        self.task.copies = copies;
        self.task.view = None;
        if self.task.view_mode == ViewMode::Scene {
            self.ensure_scene_view();
        }
        self.reset_plan();
        let placed = self
            .task
            .view
            .as_ref()
            .map_or(0, |view| view.resolved.scene.objects.len() - 1);
        self.message = if placed < copies && self.task.scene.takes_copies() {
            format!(
                "{} objects: the table has room for {placed} copies only.",
                copies + 1
            )
        } else {
            format!("{} objects.", copies + 1)
        };
    }

    /// Chooses the algorithm.
    pub fn set_algorithm(&mut self, algorithm: AlgorithmKey) {
        if algorithm != self.task.algorithm {
            self.task.algorithm = algorithm;
            self.reset_plan();
        }
    }

    /// Chooses the goal.
    pub fn set_goal(&mut self, goal: GoalChoice) {
        if goal != self.task.goal {
            self.message = match &goal {
                GoalChoice::Named(name) => format!("Goal {name}."),
                GoalChoice::Custom(p) => {
                    format!("Custom goal at ({:.2}, {:.2}) m.", p[0], p[1])
                }
            };
            self.task.goal = goal;
            self.reset_plan();
        }
    }

    /// A click in the scene view: a point on a table top becomes the custom goal.
    fn click_scene(&mut self, position_px: Vec2) {
        let Some(screen) = self.screen_view() else {
            return;
        };
        let (origin, direction) = screen.ray(position_px);
        let Some(point) = self
            .task
            .view
            .as_ref()
            .and_then(|view| view.table_point(origin, direction))
        else {
            return;
        };
        self.set_goal(GoalChoice::Custom([
            f64::from(point.x),
            f64::from(point.y),
            f64::from(point.z),
        ]));
    }

    /// Where the scene point `point` appears in the view (CSS px), in the scene view.
    pub fn project_point(&self, point: glam::Vec3) -> Option<Vec2> {
        self.screen_view()?.project(point)
    }

    fn request(&mut self) -> Option<PlanRequest> {
        let entry = self.objects.get(self.current?)?;
        let mesh = entry.loaded.as_ref()?.painted.mesh();
        let id = self.task.next_id;
        self.task.next_id += 1;
        Some(PlanRequest {
            id,
            scene: self.task.scene,
            object_name: entry.name.clone(),
            mesh: MeshData::from_mesh(mesh),
            gripper: self.task.gripper,
            algorithm: self.task.algorithm,
            goal: self.task.goal.clone(),
            seed: self.task.seed,
            timeout_secs: crate::planner::DEFAULT_TIMEOUT_SECS,
            copies: self.copies(),
        })
    }

    /// "Plan": the command for the worker, or `None` when nothing can be planned now.
    pub fn plan_command(&mut self) -> Option<WorkerCommand> {
        if self.task.running.is_some() {
            return None;
        }
        if !self.task.scene.available() {
            self.select_scene(SceneKey::default());
        }
        self.set_view_mode(ViewMode::Scene);
        self.reset_plan();
        let request = self.request()?;
        self.task.running = Some((request.id, Job::Plan));
        self.task.status = Status::Planning;
        self.task.progress = None;
        self.error = None;
        self.message = "Planning…".to_owned();
        self.ui_changed = true;
        Some(WorkerCommand::Plan(request))
    }

    /// "Generate dataset": the command for the worker.
    pub fn dataset_command(&mut self) -> Option<WorkerCommand> {
        if self.task.running.is_some() {
            return None;
        }
        let request = self.request()?;
        self.task.running = Some((request.id, Job::Dataset));
        self.task.progress = None;
        self.error = None;
        self.message = "Generating the dataset…".to_owned();
        self.ui_changed = true;
        Some(WorkerCommand::Dataset(request))
    }

    /// Whether the worker is busy.
    pub fn job_running(&self) -> bool {
        self.task.running.is_some()
    }

    /// A message from the worker.
    pub fn worker_reply(&mut self, reply: WorkerReply) {
        let running = self.task.running.map(|(id, _)| id);
        match reply {
            WorkerReply::Ready => {}
            WorkerReply::Progress(progress) => {
                if Some(progress.id) == running {
                    self.task.progress = Some(progress);
                    self.ui_changed = true;
                }
            }
            WorkerReply::Planned { id, outcome, tasks } if Some(id) == running => {
                self.task.running = None;
                self.task.progress = None;
                self.task.tasks = tasks;
                self.plan_finished(*outcome);
            }
            WorkerReply::Dataset { id, outcome } if Some(id) == running => {
                self.task.running = None;
                self.task.progress = None;
                if outcome.success {
                    self.message = format!(
                        "Dataset: {} grasps from {} poses in {:.1} s — saved as CSV.",
                        thousands(outcome.grasps),
                        thousands(outcome.poses),
                        outcome.time_ms / 1000.0
                    );
                    self.task.dataset_download = Some(outcome.csv.clone());
                } else {
                    self.show_error(format!("The dataset failed: {}.", outcome.error));
                }
                self.task.dataset = Some(outcome);
                self.ui_changed = true;
            }
            WorkerReply::Candidates {
                id,
                result,
                compute_ms,
            } => {
                // The object, paint or gripper may have changed since the last frame: the
                // overlay asks again first, and a reply for what was shown before is dropped.
                self.update_candidates();
                if self.candidates.accept(id, result, compute_ms) {
                    self.redraw = true;
                    self.ui_changed = true;
                }
            }
            // A late reply of a cancelled job.
            WorkerReply::Planned { .. } | WorkerReply::Dataset { .. } => {}
        }
    }

    /// A plan arrived: play it, or explain the failure.
    pub fn plan_finished(&mut self, outcome: PlanOutcome) {
        self.task.advice = advice(&outcome, self.task.gripper);
        self.ensure_scene_view();
        let success = outcome.success;
        self.task.playback = crate::timings::time("plan finished: playback", || {
            self.task
                .view
                .as_ref()
                .filter(|_| success)
                .and_then(|view| {
                    if self.task.tasks.is_empty() {
                        Playback::new(view, &outcome)
                    } else {
                        Playback::of_reports(view, &self.task.tasks.iter().collect::<Vec<_>>())
                    }
                })
        });
        self.task.time_secs = 0.0;
        if outcome.success && self.task.playback.is_some() {
            self.task.status = Status::Executing;
            self.task.playing = true;
            self.task.last_tick_ms = None;
            self.message = format!(
                "Planned in {:.0} ms: grasp quality {:.4}, width {:.1} cm, {} of {} candidates \
                 tried.",
                outcome.timings_ms.total,
                outcome.grasp.as_ref().map_or(0.0, |g| g.quality),
                outcome.grasp.as_ref().map_or(0.0, |g| g.width_m * 100.0),
                outcome.candidates_tried,
                outcome.candidates
            );
        } else {
            self.task.status = Status::Error;
            self.task.playing = false;
            self.message = "Planning failed.".to_owned();
            let advice = self.task.advice.clone();
            self.show_error(advice);
        }
        self.task.outcome = Some(outcome);
        self.redraw = true;
        self.ui_changed = true;
    }

    /// The worker crashed or could not start.
    pub fn worker_failed(&mut self, message: &str) {
        self.candidates_lost();
        let was = self.task.running.take();
        self.task.progress = None;
        if was.is_some_and(|(_, job)| job == Job::Plan) {
            self.task.status = Status::Error;
        }
        self.show_error(format!(
            "{message}. Try again; reload the page if it persists."
        ));
    }

    /// "Cancel": the job is dropped (the page terminates the worker).
    pub fn cancel_job(&mut self) -> bool {
        let Some((_, job)) = self.task.running.take() else {
            return false;
        };
        // The page terminates the worker, and with it a candidate search it had queued.
        self.candidates_lost();
        self.task.progress = None;
        if job == Job::Plan {
            self.task.status = Status::Idle;
        }
        self.message = match job {
            Job::Plan => "Planning cancelled.",
            Job::Dataset => "Dataset generation cancelled.",
        }
        .to_owned();
        self.ui_changed = true;
        true
    }

    /// "Play" (from the start once it ended).
    pub fn play(&mut self) {
        let Some(playback) = &self.task.playback else {
            return;
        };
        if self.task.time_secs >= playback.duration_secs() {
            self.task.time_secs = 0.0;
        }
        self.task.playing = true;
        self.task.last_tick_ms = None;
        self.task.status = Status::Executing;
        self.set_view_mode(ViewMode::Scene);
        self.redraw = true;
        self.ui_changed = true;
    }

    /// "Pause".
    pub fn pause(&mut self) {
        self.task.playing = false;
        self.ui_changed = true;
    }

    /// The scrubber: jumps to `fraction` (0 to 1) of the playback.
    pub fn seek(&mut self, fraction: f64) {
        let Some(playback) = &self.task.playback else {
            return;
        };
        if !fraction.is_finite() {
            return;
        }
        self.task.time_secs = fraction.clamp(0.0, 1.0) * playback.duration_secs();
        if self.task.time_secs >= playback.duration_secs() {
            self.task.playing = false;
            self.task.status = Status::Done;
        } else if self.task.status == Status::Done {
            self.task.status = Status::Executing;
        }
        self.redraw = true;
        self.ui_changed = true;
    }

    /// The playback speed (× the velocity limits; 0.1 to 10).
    pub fn set_speed(&mut self, speed: f64) {
        if speed.is_finite() && speed > 0.0 {
            self.task.speed = speed.clamp(0.1, 10.0);
            self.ui_changed = true;
        }
    }

    /// Advances the playback to `now_ms` (call once per frame); asks for a frame while it
    /// plays.
    pub fn tick(&mut self, now_ms: f64) {
        let was = self.task.status;
        if self.task.tick(now_ms) {
            self.redraw = true;
        }
        if self.task.playing {
            self.redraw = true;
        }
        if self.task.status != was || self.task.playing {
            self.ui_changed = true;
        }
    }

    /// Points the camera at `target` (m, world) from `distance_m`, at `yaw_rad` and `pitch_rad`
    /// (for screenshots; non-finite values are ignored).
    pub fn look_at(&mut self, target: glam::Vec3, distance_m: f32, yaw_rad: f32, pitch_rad: f32) {
        if target.is_finite()
            && distance_m.is_finite()
            && yaw_rad.is_finite()
            && pitch_rad.is_finite()
        {
            self.camera = OrbitCamera::new(target, distance_m.max(0.05), yaw_rad, pitch_rad);
            self.redraw = true;
        }
    }

    /// Whether the view changes every frame: a playback runs. Nothing moves while the worker
    /// plans, so the view is then redrawn only after a change (the camera turned), which leaves
    /// the CPU to the worker (software rendering competes with it for the cores).
    pub fn animating(&self) -> bool {
        self.task.playing
    }

    /// The plan as JSON (the CLI's format) and its file name.
    pub fn export_plan(&mut self) -> Option<(String, String)> {
        let outcome = self.task.outcome.as_ref()?;
        let name = format!(
            "{}_{}_{}.plan.json",
            self.task.scene.name(),
            self.objects.get(self.current?)?.stem,
            self.task.goal.label()
        );
        self.message = format!("Saved {name}.");
        self.ui_changed = true;
        let json = if self.task.tasks.is_empty() {
            serde_json::to_string_pretty(&outcome)
        } else {
            let sequence = crate::planner::SequenceReport::new(outcome, &self.task.tasks);
            serde_json::to_string_pretty(&sequence)
        };
        Some((name, json.unwrap_or_default()))
    }

    /// The dataset CSV made by the last generation and its file name (once).
    pub fn take_dataset_csv(&mut self) -> Option<(String, String)> {
        let csv = self.task.dataset_download.take()?;
        let stem = self.objects.get(self.current?)?.stem.clone();
        Some((format!("{stem}_{}.csv", self.task.gripper.name()), csv))
    }

    /// The URL query that restores scene, object, gripper, goal and algorithm, and the "Objects"
    /// count when above 1 (`None` for an uploaded object, which stays on this machine).
    pub fn share_query(&self) -> Option<String> {
        let entry = self.objects.get(self.current?)?;
        if entry.origin == Origin::Upload {
            return None;
        }
        let goal = match &self.task.goal {
            GoalChoice::Named(name) => name.clone(),
            GoalChoice::Custom(p) => format!("{:.3},{:.3},{:.3}", p[0], p[1], p[2]),
        };
        let objects = match self.copies() {
            0 => String::new(),
            copies => format!("&objects={}", copies + 1),
        };
        Some(format!(
            "scene={}&object={}&gripper={}&goal={}&algorithm={}{objects}",
            self.task.scene.name(),
            entry.stem,
            self.task.gripper.name(),
            goal,
            self.task.algorithm.name()
        ))
    }

    /// Applies a shared URL's parameters (`name`, `value` pairs); unknown values are ignored.
    pub fn apply_query(&mut self, params: &[(String, String)]) {
        let get = |name: &str| {
            params
                .iter()
                .find(|(key, _)| key == name)
                .map(|(_, value)| value.as_str())
        };
        if let Some(scene) = get("scene").and_then(SceneKey::from_name) {
            self.select_scene(scene);
        }
        if let Some(gripper) = get("gripper").and_then(GripperKey::from_name) {
            self.set_gripper(gripper);
        }
        if let Some(algorithm) = get("algorithm").and_then(AlgorithmKey::from_name) {
            self.set_algorithm(algorithm);
        }
        if let Some(stem) = get("object")
            && let Some(index) = self
                .objects
                .iter()
                .position(|e| e.origin != Origin::Upload && e.stem == stem)
        {
            self.select_object(index);
        }
        match get("goal") {
            Some(goal) if GOAL_NAMES.contains(&goal) => {
                self.set_goal(GoalChoice::Named(goal.to_owned()));
            }
            Some(goal) => {
                let values: Vec<f64> = goal
                    .split(',')
                    .filter_map(|v| v.trim().parse().ok())
                    .filter(|v: &f64| v.is_finite())
                    .collect();
                if let [x, y, z] = values[..] {
                    self.set_goal(GoalChoice::Custom([x, y, z]));
                }
            }
            None => {}
        }
        if let Some(count) = get("objects").and_then(|v| v.trim().parse::<usize>().ok()) {
            self.set_object_count(count);
        }
    }

    /// Per scene object: where "Plan" takes it (m, world), for `info().task.object_goals_m`.
    fn object_goals(&self) -> Vec<Option<[f32; 3]>> {
        let Some(view) = &self.task.view else {
            return Vec::new();
        };
        let mut goals = vec![None; view.resolved.scene.objects.len()];
        for (object, goal) in
            crate::planner::job_targets(self.task.scene, &view.resolved, &self.task.goal)
        {
            if let Some(slot) = goals.get_mut(object) {
                *slot = view.goal_position(&goal).map(|p| p.to_array());
            }
        }
        goals
    }

    fn task_info(&self) -> TaskInfo {
        let frame = self.task.frame();
        TaskInfo {
            view: self.task.view_mode,
            progress: self.task.progress.clone(),
            time_secs: self.task.time_secs,
            duration_secs: self
                .task
                .playback
                .as_ref()
                .map_or(0.0, Playback::duration_secs),
            speed: self.task.speed,
            playing: self.task.playing,
            stage: frame
                .as_ref()
                .and_then(|f| f.stage)
                .and_then(|i| self.task.outcome.as_ref()?.stages.get(i))
                .map(|s| s.name.clone()),
            object_position_m: frame
                .as_ref()
                .map_or([0.0; 3], |f| f.world_from_object.translation.to_array()),
            goal_position_m: self
                .task
                .view
                .as_ref()
                .and_then(|view| view.goal_position(&self.task.goal))
                .map(|p| p.to_array()),
            objects_m: frame.as_ref().map_or_else(Vec::new, |f| {
                f.objects.iter().map(|o| o.translation.to_array()).collect()
            }),
            object_goals_m: self.object_goals(),
            held_by: frame.as_ref().map_or_else(Vec::new, |f| f.held_by.clone()),
            robot_joints: frame.as_ref().map_or_else(Vec::new, |f| f.robots.clone()),
            object_count: self.copies() + 1,
            dataset_running: self
                .task
                .running
                .is_some_and(|(_, job)| job == Job::Dataset),
            dataset: self.task.dataset.as_ref().map(|d| (d.grasps, d.poses)),
            candidates: self
                .task
                .outcome
                .as_ref()
                .map_or((0, 0), |o| (o.candidates, o.candidates_tried)),
            available_scenes: SceneKey::ALL
                .into_iter()
                .filter(|k| k.available())
                .collect(),
        }
    }

    // --- grasp candidates ("Show candidates") --------------------------------------------------

    /// Ticks or unticks "Show candidates" (computing them at once when ticked).
    pub fn set_show_candidates(&mut self, show: bool) {
        if self.candidates.set_enabled(show) {
            self.update_candidates();
            self.redraw = true;
            self.ui_changed = true;
        }
    }

    /// Lets "Show candidates" search objects above the main thread's face limit in the worker
    /// (the page has one; [`App::take_candidates_command`]).
    pub fn set_background_candidates(&mut self, background: bool) {
        self.candidates.set_background(background);
    }

    /// The candidate search to send to the worker, if the overlay queued one.
    pub fn take_candidates_command(&mut self) -> Option<WorkerCommand> {
        self.candidates
            .take_request()
            .map(WorkerCommand::Candidates)
    }

    /// The worker went away with a candidate search: it is asked again with the next frame.
    fn candidates_lost(&mut self) {
        if self.candidates.pending() {
            self.candidates.background_lost();
            self.redraw = true;
        }
    }

    /// The candidate overlay (what is drawn, why nothing is).
    pub fn candidates(&self) -> &CandidateOverlay {
        &self.candidates
    }

    /// Brings the shown candidates up to date with the object, its paint and the gripper (not
    /// during a paint stroke: its end asks for a frame). Returns whether they changed.
    pub fn update_candidates(&mut self) -> bool {
        if !self.candidates.enabled() || matches!(self.gesture, Gesture::Stroke { .. }) {
            return false;
        }
        let Some(current) = self.current else {
            return false;
        };
        // Disjoint fields: the mesh is borrowed from `objects`, the overlay is updated.
        let Some(mesh) = self
            .objects
            .get(current)
            .and_then(|entry| entry.loaded.as_ref())
            .map(|loaded| loaded.painted.mesh())
        else {
            return false;
        };
        let key = CandidateKey::new((current, self.geometry_version), mesh, self.task.gripper);
        let changed = self.candidates.update(key, mesh, self.clock);
        self.ui_changed |= changed;
        changed
    }

    // --- what the page shows -------------------------------------------------------------------

    fn show_error(&mut self, error: String) {
        self.error = Some(error);
        self.ui_changed = true;
    }

    /// The error to show, in plain words, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Hides the error.
    pub fn dismiss_error(&mut self) {
        self.error = None;
        self.ui_changed = true;
    }

    /// Whether the page is ready: an object is loaded and its first frame drawn.
    pub fn ready(&self) -> bool {
        self.loaded().is_some() && self.renderer.is_some() && self.frames_drawn > 0
    }

    /// The reported state.
    pub fn state(&self) -> AppState {
        let mesh = self.mesh();
        AppState {
            ready: self.ready(),
            renderer: self.renderer,
            faces: mesh.map_or(0, TriangleMesh::face_count),
            forbidden_faces: mesh.map_or(0, TriangleMesh::forbidden_count),
            object_name: self.object_name().to_owned(),
            tool: self.tool,
            scene: self.task.scene,
            gripper: self.task.gripper,
            algorithm: self.task.algorithm,
            goal: self.task.goal.label(),
            status: self.task.status,
            plan: self.task.summary(),
            candidates_shown: self.candidates.shown().len(),
        }
    }

    fn object_name(&self) -> &str {
        self.current
            .and_then(|index| self.objects.get(index))
            .map_or("", |entry| entry.name.as_str())
    }

    /// The current unit, if an object is loaded, and whether it was guessed.
    pub fn units(&self) -> Option<(Units, bool)> {
        self.loaded()
            .map(|loaded| (loaded.units, loaded.units_guessed))
    }

    /// Everything reported in [`AppInfo`].
    pub fn info(&self) -> AppInfo {
        let loaded = self.loaded();
        let mesh = self.mesh();
        AppInfo {
            objects: self.object_names().map(str::to_owned).collect(),
            current_object: self.current,
            object_name: self.object_name().to_owned(),
            file_stem: self
                .current
                .and_then(|index| self.objects.get(index))
                .map_or_else(String::new, |entry| entry.stem.clone()),
            vertices: mesh.map_or(0, TriangleMesh::vertex_count),
            faces: mesh.map_or(0, TriangleMesh::face_count),
            forbidden_faces: mesh.map_or(0, TriangleMesh::forbidden_count),
            size_m: mesh.map_or([0.0; 3], |mesh| mesh.bbox_size().to_array()),
            units: loaded.map(|loaded| loaded.units),
            units_guessed: loaded.is_some_and(|loaded| loaded.units_guessed),
            tool: self.tool,
            brush_radius_px: self.brush_radius_px,
            fill_angle_deg: self.fill_angle_deg,
            undo_steps: loaded.map_or(0, |loaded| loaded.painted.undo_steps()),
            redo_steps: loaded.map_or(0, |loaded| loaded.painted.redo_steps()),
            renderer: self.renderer,
            frames_drawn: self.frames_drawn,
            message: self.message.clone(),
            error: self.error.clone(),
            warnings: loaded.map_or_else(Vec::new, |loaded| loaded.warnings.clone()),
            preprocess_report: self.preprocess_report.clone(),
            picks: self.picks,
            display: self.display.clone(),
            camera: CameraInfo {
                target_m: self.camera.target.to_array(),
                distance_m: self.camera.distance_m,
                yaw_rad: self.camera.yaw_rad,
                pitch_rad: self.camera.pitch_rad,
            },
            bounds_m: mesh.map_or([[0.0; 3]; 2], |mesh| {
                let (min, max) = mesh.bounds();
                [min.to_array(), max.to_array()]
            }),
            task: self.task_info(),
        }
    }

    /// Brush pick timings.
    pub fn pick_stats(&self) -> PickStats {
        self.picks
    }

    /// The most recent pick times (ms), oldest first (at most [`PICK_HISTORY`]).
    pub fn pick_times(&self) -> impl Iterator<Item = f64> + '_ {
        self.pick_history.iter().copied()
    }

    /// Forgets the pick timings.
    pub fn reset_pick_stats(&mut self) {
        self.picks = PickStats::default();
        self.pick_history.clear();
    }

    /// The size line of the object panel, e.g. `5.0 × 5.0 × 5.0 cm`.
    pub fn size_text(&self) -> String {
        let Some(mesh) = self.mesh() else {
            return String::new();
        };
        let size = mesh.bbox_size();
        let (scale, unit) = if size.max_element() >= 1.0 {
            (1.0, "m")
        } else {
            (100.0, "cm")
        };
        format!(
            "{:.1} × {:.1} × {:.1} {unit}",
            size.x * scale,
            size.y * scale,
            size.z * scale
        )
    }

    /// The one-line status the page shows, e.g.
    /// `Ready — Cube: 48 faces, 0 forbidden. Tool: Orbit. Showing Cube.`
    pub fn status_text(&self) -> String {
        let Some(mesh) = self.mesh() else {
            return if self.error.is_some() {
                format!("Failed to load {}", self.object_name())
            } else {
                "Loading…".to_owned()
            };
        };
        if self.renderer.is_none() || self.frames_drawn == 0 {
            return if self.error.is_some() {
                "The 3D view could not start".to_owned()
            } else {
                "Loading…".to_owned()
            };
        }
        let mut text = format!(
            "Ready — {}: {} faces, {} forbidden. Tool: {}.",
            self.object_name(),
            mesh.face_count(),
            mesh.forbidden_count(),
            self.tool.label()
        );
        if !self.message.is_empty() {
            text.push(' ');
            text.push_str(&self.message);
        }
        text
    }
}

/// `bar` → `Bar`.
fn capitalised(name: &str) -> String {
    let mut chars = name.chars();
    chars
        .next()
        .map(|first| first.to_uppercase().chain(chars).collect())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controls::Modifiers;

    fn ready_app() -> App {
        let mut app = App::new();
        app.set_viewport(Vec2::new(800.0, 600.0));
        app.frame_object();
        app.renderer_started(RendererKind::WebGl);
        app.frame_drawn();
        app
    }

    fn press(id: i32, at: Vec2, button: i16) -> PointerInput {
        PointerInput {
            id,
            position_px: at,
            button,
            modifiers: Modifiers::default(),
            touch: false,
        }
    }

    fn drag(app: &mut App, from: Vec2, to: Vec2, steps: usize) {
        app.pointer_down(&press(1, from, 0));
        for step in 1..=steps {
            app.pointer_move(1, from.lerp(to, step as f32 / steps as f32));
        }
        app.pointer_up(1, to);
    }

    fn upload(name: &str, bytes: &[u8]) -> SourceFile {
        SourceFile {
            name: name.to_owned(),
            bytes: bytes.to_vec(),
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_app_starts_on_the_cube_and_is_ready_after_the_first_frame() {
        let mut app = App::new();
        assert!(!app.ready());
        assert_eq!(app.status_text(), "Loading…");
        app.renderer_started(RendererKind::WebGpu);
        app.frame_drawn();
        let state = app.state();
        assert!(state.ready);
        assert_eq!(state.object_name, "Cube");
        assert_eq!((state.faces, state.forbidden_faces), (48, 0));
        assert!(
            app.status_text()
                .starts_with("Ready — Cube: 48 faces, 0 forbidden. Tool: Orbit."),
            "{}",
            app.status_text()
        );
        let names: Vec<&str> = app.object_names().collect();
        assert_eq!(
            names,
            [
                "Cube",
                "Cylinder",
                "Sphere",
                "Bottle",
                "Light bulb",
                "Flashlight"
            ]
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_state_serialises_to_the_documented_fields() {
        let app = ready_app();
        let json = serde_json::to_value(app.state()).expect("the state serialises");
        assert_eq!(
            json,
            serde_json::json!({
                "ready": true, "renderer": "webgl", "faces": 48, "forbidden_faces": 0,
                "object_name": "Cube", "tool": "orbit", "scene": "simple",
                "gripper": "two_finger_adaptive", "algorithm": "analytical", "goal": "a",
                "status": "idle", "plan": null, "candidates_shown": 0
            })
        );
        let info = serde_json::to_value(app.info()).expect("the info serialises");
        assert_eq!(info["units"], "m");
        assert_eq!(info["objects"][3], "Bottle");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_plan_plays_to_the_goal_and_keys_choose_object_and_goal() {
        let mut app = ready_app();
        app.select_scene(SceneKey::IndustryLine);
        assert_eq!(app.state().object_name, "Bar");
        app.select_scene(SceneKey::Simple);
        assert_eq!(app.state().object_name, "Cube");
        assert!(app.key("b", false, false, false));
        assert_eq!(app.state().goal, "b");
        let Some(WorkerCommand::Plan(request)) = app.plan_command() else {
            panic!("a plan command");
        };
        assert_eq!(app.state().status, Status::Planning);
        assert!(app.plan_command().is_none(), "one job at a time");
        let outcome = crate::planner::run_plan(&request, &|| 0.0, &|| false, &mut |_| {});
        app.worker_reply(WorkerReply::Planned {
            id: request.id,
            outcome: Box::new(outcome),
            tasks: Vec::new(),
        });
        assert_eq!(app.state().status, Status::Executing);
        let mut now = 0.0;
        while app.state().status == Status::Executing && now < 120_000.0 {
            app.tick(now);
            now += 50.0;
        }
        assert_eq!(app.state().status, Status::Done);
        let info = app.info().task;
        let goal = info.goal_position_m.expect("a goal");
        let error = (0..3)
            .map(|i| (info.object_position_m[i] - f64::from(goal[i])).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(error < 0.01, "{error} m from the goal");
        let (_, json) = app.export_plan().expect("exports");
        let value: serde_json::Value = serde_json::from_str(&json).expect("json");
        assert_eq!(value["stages"].as_array().map(Vec::len), Some(9));
        assert_eq!(
            app.share_query().as_deref(),
            Some(
                "scene=simple&object=cube&gripper=two_finger_adaptive&goal=b&algorithm=analytical"
            )
        );
        assert!(app.key("3", false, false, false));
        assert_eq!(app.state().object_name, "Sphere");
        assert_eq!(app.state().plan, None, "the plan was for the cube");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_objects_count_places_copies_where_the_scene_takes_them() {
        let mut app = ready_app();
        app.select_scene(SceneKey::Simple);
        app.set_object_count(3);
        let info = app.info().task;
        assert_eq!(info.object_count, 3);
        assert_eq!(info.objects_m.len(), 3);
        let goals: Vec<bool> = info.object_goals_m.iter().map(Option::is_some).collect();
        assert_eq!(goals, [true, true, true]);
        assert_ne!(info.object_goals_m[1], info.object_goals_m[2]);
        let Some(WorkerCommand::Plan(request)) = app.plan_command() else {
            panic!("a plan command");
        };
        assert_eq!(request.copies, 2);
        app.cancel_job();
        // Too many is clamped to one object per goal; the industry line takes no copies.
        app.set_object_count(99);
        assert_eq!(app.info().task.object_count, crate::scenes::MAX_OBJECTS);
        app.select_scene(SceneKey::IndustryLine);
        let info = app.info().task;
        assert_eq!((info.object_count, info.objects_m.len()), (1, 1));
        app.select_scene(SceneKey::InBox);
        assert_eq!(app.info().task.objects_m.len(), crate::scenes::MAX_OBJECTS);
        // A shared link keeps the count.
        let query = app.share_query().expect("a built-in object");
        assert!(query.ends_with("&objects=4"), "{query}");
        let mut other = ready_app();
        let pairs: Vec<(String, String)> = query
            .split('&')
            .filter_map(|pair| pair.split_once('='))
            .map(|(k, v)| (k.to_owned(), v.to_owned()))
            .collect();
        other.apply_query(&pairs);
        assert_eq!(other.info().task.object_count, 4);
        assert_eq!(other.state().scene, SceneKey::InBox);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_stroke_paints_and_undo_takes_it_back_in_one_step() {
        let mut app = ready_app();
        app.select_object(2); // the sphere
        app.set_tool(Tool::Paint);
        let center = app.viewport_px() * 0.5;
        drag(
            &mut app,
            center - Vec2::new(80.0, 0.0),
            center + Vec2::new(80.0, 0.0),
            10,
        );
        let painted = app.state().forbidden_faces;
        assert!(painted > 5, "{painted} faces painted");
        assert_eq!(app.info().undo_steps, 1);
        assert!(app.pick_stats().count >= 10);
        app.undo();
        assert_eq!(app.state().forbidden_faces, 0);
        assert!(app.can_redo());
        app.redo();
        assert_eq!(app.state().forbidden_faces, painted);
        // Erasing across the same path removes it again, restoring the sphere's colour.
        app.set_tool(Tool::Erase);
        drag(
            &mut app,
            center - Vec2::new(80.0, 0.0),
            center + Vec2::new(80.0, 0.0),
            10,
        );
        assert_eq!(app.state().forbidden_faces, 0);
        let sphere_colour = flexgrasp_core::shapes::builtin::SPHERE_COLOR;
        let mesh = app.mesh().expect("loaded");
        assert!(
            mesh.colors()
                .iter()
                .all(|c| (c.0[0] - sphere_colour.0[0]).abs() < 1e-3)
        );
        // Keyboard: Ctrl+Z undoes the erase.
        assert!(app.key("z", true, false, false));
        assert_eq!(app.state().forbidden_faces, painted);
        assert!(app.key("Z", true, true, false));
        assert_eq!(app.state().forbidden_faces, 0);
        assert!(app.key("o", false, false, false));
        assert_eq!(app.tool(), Tool::Orbit);
        assert!(!app.key("x", false, false, false));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn orbit_pan_zoom_and_double_click_move_the_camera() {
        let mut app = ready_app();
        let framed = *app.camera();
        drag(
            &mut app,
            Vec2::new(400.0, 300.0),
            Vec2::new(500.0, 300.0),
            4,
        );
        assert!(app.camera().yaw_rad != framed.yaw_rad);
        assert_eq!(app.state().forbidden_faces, 0, "orbiting paints nothing");
        app.pointer_down(&press(2, Vec2::new(400.0, 300.0), 2));
        app.pointer_move(2, Vec2::new(420.0, 310.0));
        app.pointer_up(2, Vec2::new(420.0, 310.0));
        assert!(app.camera().target != framed.target);
        let distance = app.camera().distance_m;
        app.wheel(300.0);
        assert!(app.camera().distance_m > distance);
        app.double_click();
        assert!((app.camera().target - framed.target).length() < 1e-6);
        // Pinch: two fingers moving apart zoom in.
        let distance = app.camera().distance_m;
        let finger = |id, x| PointerInput {
            touch: true,
            ..press(id, Vec2::new(x, 300.0), 0)
        };
        app.pointer_down(&finger(5, 350.0));
        app.pointer_down(&finger(6, 450.0));
        app.pointer_move(6, Vec2::new(550.0, 300.0));
        app.pointer_up(5, Vec2::new(350.0, 300.0));
        app.pointer_up(6, Vec2::new(550.0, 300.0));
        assert!(app.camera().distance_m < distance);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn fill_tool_fills_the_clicked_side_and_drags_orbit() {
        let mut app = ready_app();
        app.set_tool(Tool::Fill);
        let center = app.viewport_px() * 0.5;
        let face = app.face_at(center).expect("the cube is under the centre");
        app.pointer_down(&press(1, center, 0));
        app.pointer_up(1, center);
        assert_eq!(
            app.state().forbidden_faces,
            8,
            "one side of the cube: 2 × 2 cells"
        );
        assert!(app.mesh().expect("loaded").forbidden()[face]);
        let camera = *app.camera();
        drag(&mut app, center, center + Vec2::new(50.0, 0.0), 5);
        assert_eq!(app.state().forbidden_faces, 8);
        assert!(app.camera().yaw_rad != camera.yaw_rad, "a drag orbits");
        app.undo();
        assert_eq!(app.state().forbidden_faces, 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn uploads_join_the_list_and_bad_files_keep_the_previous_object() {
        let mut app = ready_app();
        let bottle = &BUILTIN_FILES[3];
        app.load_files(&[
            upload("bottle.obj", bottle.obj),
            upload("bottle.mtl", bottle.mtl),
        ]);
        assert_eq!(app.error(), None);
        let state = app.state();
        assert_eq!(state.object_name, "bottle.obj");
        assert_eq!((state.faces, state.forbidden_faces), (800, 360));
        assert_eq!(app.units(), Some((Units::Metres, true)));
        assert_eq!(app.object_names().count(), 7);

        app.load_files(&[upload("broken.obj", b"v 0 0 0\nf 1 2 3\n")]);
        let error = app.error().expect("an error").to_owned();
        assert!(error.starts_with("Could not load broken.obj"), "{error}");
        assert_eq!(app.state().object_name, "bottle.obj", "the bottle stays");
        assert_eq!(app.object_names().count(), 7);
        app.load_files(&[upload("bottle.mtl", bottle.mtl)]);
        assert!(app.error().expect("an error").contains("choose the .obj"));

        // The same name again replaces the upload; the cube keeps its paint meanwhile.
        app.select_object(0);
        app.set_tool(Tool::Fill);
        app.fill_at(app.viewport_px() * 0.5);
        app.load_files(&[upload("bottle.obj", bottle.obj)]);
        assert_eq!(app.object_names().count(), 7);
        assert_eq!(app.state().forbidden_faces, 0, "no MTL: no red");
        app.select_object(0);
        assert_eq!(app.state().forbidden_faces, 8);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn export_round_trips_the_paint() {
        let mut app = ready_app();
        app.select_object(3);
        app.set_tool(Tool::Paint);
        let center = app.viewport_px() * 0.5;
        drag(&mut app, center, center + Vec2::new(0.0, 60.0), 6);
        let state = app.state();
        assert!(state.forbidden_faces > 360);
        let export = app.export().expect("an export");
        assert_eq!(
            (export.obj_name.as_str(), export.mtl_name.as_str()),
            ("bottle.obj", "bottle.mtl")
        );
        app.load_files(&[
            upload(&export.obj_name, export.obj.as_bytes()),
            upload(&export.mtl_name, export.mtl.as_bytes()),
        ]);
        let again = app.state();
        assert_eq!(again.object_name, "bottle.obj");
        assert_eq!(
            (again.faces, again.forbidden_faces),
            (state.faces, state.forbidden_faces)
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn preprocessing_reports_face_counts_and_keeps_paint() {
        let mut app = ready_app();
        app.select_object(3);
        let forbidden = app.state().forbidden_faces;
        app.subdivide(1);
        assert_eq!(app.state().faces, 3200);
        assert_eq!(app.state().forbidden_faces, 4 * forbidden);
        assert!(
            app.preprocess_report()
                .starts_with("Subdivide: 800 → 3,200 faces"),
            "{}",
            app.preprocess_report()
        );
        app.decimate(0.25);
        let faces = app.state().faces;
        assert!((790..=900).contains(&faces), "{faces}");
        assert!(app.state().forbidden_faces > 0);
        app.convex_hull();
        assert!(app.state().faces < faces);
        app.decimate(7.0);
        assert!(
            app.error()
                .expect("an error")
                .starts_with("Decimate failed")
        );
        // Units: reading the bottle in centimetres makes it a hundred times smaller.
        let size = app.info().size_m[2];
        app.set_units(Units::Centimetres);
        assert!((app.info().size_m[2] - 0.01 * size).abs() < 1e-6);
        assert_eq!(app.units(), Some((Units::Centimetres, false)));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn redraws_are_requested_only_after_changes() {
        let mut app = ready_app();
        app.take_redraw();
        app.take_ui_changed();
        app.pointer_move(9, Vec2::new(10.0, 10.0));
        assert!(!app.take_redraw(), "a hover changes nothing");
        app.wheel(50.0);
        assert!(app.take_redraw());
        assert!(!app.take_redraw());
        app.set_tool(Tool::Paint);
        assert!(app.take_ui_changed());
        assert!(!app.take_redraw(), "choosing a tool changes no pixel");
        let center = app.viewport_px() * 0.5;
        assert!(app.project_face(0).is_some());
        assert!(app.face_at(center).is_some());
        drag(&mut app, center, center + Vec2::new(5.0, 0.0), 2);
        assert!(app.take_redraw());
        assert!(app.take_changed_faces().is_some());
    }
}
