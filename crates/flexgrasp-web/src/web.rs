//! Browser glue: the one [`WebHandle`] (`window.flexgrasp`), the page's start-up, its controls
//! and the canvas input, all feeding the platform-free [`App`].
//!
//! JavaScript stays a thin loader: the wasm module's start function finds the page's elements by
//! id (see `web/index.html`), wires their events, starts the [`Viewer`] on the canvas and
//! publishes the handle. After every event the glue refreshes the controls if the app says they
//! changed and schedules one `requestAnimationFrame` if a redraw is needed, so an idle page does
//! no work. The canvas is sized to its CSS box × `devicePixelRatio` on every frame (a
//! `ResizeObserver` asks for one when the box changes).
//!
//! The renderer is chosen once: WebGPU where the browser has it, WebGL2 otherwise, or what the
//! URL's `?renderer=webgpu|webgl` asks for.

use std::cell::{Cell, RefCell};
use std::rc::{Rc, Weak};

use flexgrasp_render::BackendPreference;
use glam::Vec2;
use serde::Serialize;
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_sys::{
    Document, Element, Event, HtmlAnchorElement, HtmlButtonElement, HtmlCanvasElement, HtmlElement,
    HtmlInputElement, HtmlOptionElement, HtmlSelectElement, KeyboardEvent, PointerEvent,
    WheelEvent,
};

use crate::app::{App, DisplayInfo, RendererKind};
use crate::controls::{Modifiers, PointerInput, Tool};
use crate::objects::{SourceFile, Units};
use crate::planner::WorkerReply;
use crate::scenes::{AlgorithmKey, GOAL_NAMES, GoalChoice, GripperKey, SceneKey};
use crate::task_panel::{Status, ViewMode};
use crate::timings;
use crate::viewer::Viewer;
use crate::worker::PlanWorker;

/// Id of the page element that shows the one-line status (`role="status"`).
pub const STATUS_ELEMENT_ID: &str = "status";
/// Id of the page element (`role="alert"`) that shows errors.
pub const ERROR_ELEMENT_ID: &str = "error";
/// Id of the canvas of the 3D view.
pub const CANVAS_ELEMENT_ID: &str = "viewport";
/// Name of the global the handle is published as (`window.flexgrasp`).
pub const GLOBAL_NAME: &str = "flexgrasp";

/// The page's handle on the application, published as `window.flexgrasp`: the test and console
/// API. Every method is cheap and leaves the page as it was, except the reset of pick timings.
#[wasm_bindgen]
pub struct WebHandle {
    page: Rc<Page>,
}

#[wasm_bindgen]
impl WebHandle {
    /// The application state as a plain object
    /// `{ ready, renderer: "webgpu"|"webgl"|null, faces, forbidden_faces, object_name, tool, scene,
    /// gripper, algorithm, goal, status, plan, candidates_shown }` (see `AppState`).
    pub fn state(&self) -> Result<JsValue, JsValue> {
        to_js(&self.page.app.borrow().state())
    }

    /// More about the page (objects, units, size, undo steps, pick timings, display): a plain
    /// object, see `AppInfo` in the Rust docs.
    pub fn info(&self) -> Result<JsValue, JsValue> {
        to_js(&self.page.app.borrow().info())
    }

    /// The error shown, if any (`undefined` otherwise).
    pub fn error(&self) -> Option<String> {
        self.page.app.borrow().error().map(str::to_owned)
    }

    /// The one-line status the page shows.
    #[wasm_bindgen(js_name = statusText)]
    pub fn status_text(&self) -> String {
        self.page.app.borrow().status_text()
    }

    /// Where face `face`'s centroid appears: `{ x, y }` in CSS pixels from the canvas's top-left
    /// corner, or `null` when it is behind the eye or not a face.
    #[wasm_bindgen(js_name = projectFace)]
    pub fn project_face(&self, face: usize) -> Result<JsValue, JsValue> {
        match self.page.app.borrow().project_face(face) {
            Some(pixel) => to_js(&Pixel {
                x: pixel.x,
                y: pixel.y,
            }),
            None => Ok(JsValue::NULL),
        }
    }

    /// The face under canvas point (`x`, `y`) (CSS px), or `undefined`.
    #[wasm_bindgen(js_name = faceAt)]
    pub fn face_at(&self, x: f32, y: f32) -> Option<usize> {
        self.page.app.borrow().face_at(Vec2::new(x, y))
    }

    /// Whether face `face`'s centroid is visible (facing the eye, nothing in front of it).
    #[wasm_bindgen(js_name = faceVisible)]
    pub fn face_visible(&self, face: usize) -> bool {
        self.page.app.borrow().face_visible(face)
    }

    /// How long the last brush pick took (ms, `performance.now()` around the pick).
    #[wasm_bindgen(js_name = pickTimeMs)]
    pub fn pick_time_ms(&self) -> f64 {
        self.page.app.borrow().pick_stats().last_ms
    }

    /// Brush pick timings: `{ count, last_ms, max_ms, total_ms }`.
    #[wasm_bindgen(js_name = pickStats)]
    pub fn pick_stats(&self) -> Result<JsValue, JsValue> {
        to_js(&self.page.app.borrow().pick_stats())
    }

    /// The most recent brush pick times (ms, oldest first, up to 4096), as a `Float64Array`.
    #[wasm_bindgen(js_name = pickTimes)]
    pub fn pick_times(&self) -> js_sys::Float64Array {
        let times: Vec<f64> = self.page.app.borrow().pick_times().collect();
        js_sys::Float64Array::from(times.as_slice())
    }

    /// Forgets the brush pick timings.
    #[wasm_bindgen(js_name = resetPickStats)]
    pub fn reset_pick_stats(&self) {
        self.page.app.borrow_mut().reset_pick_stats();
    }

    /// Points the camera at (`x`, `y`, `z`) (m, world) from `distance_m`, turned `yaw_deg` about
    /// z and raised `pitch_deg`: for screenshots of a moment of the task.
    #[wasm_bindgen(js_name = lookAt)]
    pub fn look_at(&self, x: f32, y: f32, z: f32, distance_m: f32, yaw_deg: f32, pitch_deg: f32) {
        self.page.app.borrow_mut().look_at(
            glam::Vec3::new(x, y, z),
            distance_m,
            yaw_deg.to_radians(),
            pitch_deg.to_radians(),
        );
        self.page.after_event(UiRefresh::Now);
    }

    /// The indices of the current object's forbidden (red) faces, as a `Uint32Array`.
    #[wasm_bindgen(js_name = forbiddenFaces)]
    pub fn forbidden_faces(&self) -> js_sys::Uint32Array {
        let faces: Vec<u32> = self.page.app.borrow().mesh().map_or_else(Vec::new, |mesh| {
            mesh.forbidden()
                .iter()
                .enumerate()
                .filter(|(_, red)| **red)
                .filter_map(|(face, _)| u32::try_from(face).ok())
                .collect()
        });
        js_sys::Uint32Array::from(faces.as_slice())
    }

    /// The frames while the last worker job ran: `{ frames, max_gap_ms }` (the longest time
    /// between two frames).
    #[wasm_bindgen(js_name = jobFrames)]
    pub fn job_frames(&self) -> Result<JsValue, JsValue> {
        to_js(&*self.page.frame_gaps.borrow())
    }

    /// The grasp candidates drawn by "Show candidates": `{ shown: [{ mode, faces, contacts,
    /// normals, quality, pad_radius_m }], note, compute_ms }` (object frame, best first; `shown`
    /// is empty while unticked, `note` says why nothing is shown, `compute_ms` is the last search).
    pub fn candidates(&self) -> Result<JsValue, JsValue> {
        let app = self.page.app.borrow();
        let overlay = app.candidates();
        to_js(&CandidatesReport {
            shown: overlay.shown(),
            note: overlay.note(),
            compute_ms: overlay.compute_ms(),
        })
    }

    /// Named main-thread timings so far: `{ name: { count, total_ms, max_ms, recent_ms } }`
    /// (`frame`, `frame: draw`, `draw: render`, `worker reply: decode`, `refresh ui`, …).
    pub fn timings(&self) -> Result<JsValue, JsValue> {
        to_js(&timings::snapshot())
    }

    /// Forgets the timings.
    #[wasm_bindgen(js_name = resetTimings)]
    pub fn reset_timings(&self) {
        timings::reset();
    }

    /// Frames drawn so far (the view redraws only when something changed).
    #[wasm_bindgen(js_name = framesDrawn)]
    pub fn frames_drawn(&self) -> f64 {
        self.page.app.borrow().info().frames_drawn as f64
    }
}

#[derive(Serialize)]
struct CandidatesReport<'a> {
    shown: &'a [crate::candidates::ShownCandidate],
    note: &'a str,
    compute_ms: f64,
}

#[derive(Serialize)]
struct Pixel {
    x: f32,
    y: f32,
}

fn to_js(value: &impl Serialize) -> Result<JsValue, JsValue> {
    // `None` is `null` (as the documented state says), not `undefined`.
    let serializer = serde_wasm_bindgen::Serializer::new()
        .serialize_maps_as_objects(true)
        .serialize_missing_as_null(true);
    Ok(value.serialize(&serializer)?)
}

/// The page's entry point, run by the wasm-bindgen loader once the module is instantiated:
/// installs the panic hook, wires the page, publishes `window.flexgrasp` and starts the view.
#[wasm_bindgen(start)]
pub fn start() -> Result<(), JsValue> {
    // The planning worker runs this module too (see `crate::worker`): no page there.
    if web_sys::window().is_none() {
        return Ok(());
    }
    install_panic_hook();
    let page = Page::new()?;
    page.wire_controls()?;
    page.wire_task_controls()?;
    page.apply_url();
    page.refresh_ui();
    let window = window()?;
    js_sys::Reflect::set(
        &window,
        &JsValue::from_str(GLOBAL_NAME),
        &JsValue::from(WebHandle { page: page.clone() }),
    )?;
    wasm_bindgen_futures::spawn_local(async move {
        if let Err(error) = page.start_viewer().await {
            let message = describe_js_error(&error);
            page.app.borrow_mut().renderer_failed(&message);
            page.after_event(UiRefresh::Now);
        }
        // Once the view is up: the planning worker starts and warms up in the background; it
        // also searches the candidates of objects too big for the main thread.
        page.app.borrow_mut().set_background_candidates(true);
        page.warm_up_worker();
    });
    Ok(())
}

/// The page's elements.
struct Dom {
    document: Document,
    status: Element,
    error: HtmlElement,
    renderer: Element,
    object: HtmlSelectElement,
    upload: HtmlInputElement,
    units: HtmlSelectElement,
    units_note: Element,
    faces: Element,
    forbidden: Element,
    size: Element,
    tools: Vec<(Tool, HtmlButtonElement)>,
    brush_size: HtmlInputElement,
    brush_size_value: Element,
    fill_angle: HtmlInputElement,
    fill_angle_value: Element,
    undo: HtmlButtonElement,
    redo: HtmlButtonElement,
    clear_paint: HtmlButtonElement,
    decimate_ratio: HtmlInputElement,
    decimate: HtmlButtonElement,
    subdivide_levels: HtmlInputElement,
    subdivide: HtmlButtonElement,
    convex_hull: HtmlButtonElement,
    preprocess_result: Element,
    export: HtmlButtonElement,
    view: HtmlElement,
    brush_cursor: HtmlElement,
    drop_hint: HtmlElement,
    scene: HtmlSelectElement,
    gripper: HtmlSelectElement,
    algorithm: HtmlSelectElement,
    goal: HtmlSelectElement,
    object_count: HtmlInputElement,
    view_object: HtmlButtonElement,
    view_scene: HtmlButtonElement,
    show_candidates: HtmlInputElement,
    candidates_note: Element,
    plan: HtmlButtonElement,
    cancel: HtmlButtonElement,
    job_progress: HtmlElement,
    job_stage: Element,
    play: HtmlButtonElement,
    pause: HtmlButtonElement,
    scrubber: HtmlInputElement,
    speed: HtmlSelectElement,
    playback_text: Element,
    results: Element,
    export_plan: HtmlButtonElement,
    dataset: HtmlButtonElement,
    share_link: HtmlAnchorElement,
    goal_labels: HtmlElement,
}

impl Dom {
    fn find() -> Result<Dom, JsValue> {
        let document = document()?;
        let element = |id: &str| -> Result<Element, JsValue> {
            document
                .get_element_by_id(id)
                .ok_or_else(|| JsError::new(&format!("the page has no #{id} element")).into())
        };
        fn cast<T: JsCast>(element: Element, id: &str) -> Result<T, JsValue> {
            element
                .dyn_into::<T>()
                .map_err(|_| JsError::new(&format!("#{id} is not the expected element")).into())
        }
        let tools = Tool::ALL
            .iter()
            .map(|&tool| {
                let id = format!("tool-{}", tool.name());
                Ok((tool, cast(element(&id)?, &id)?))
            })
            .collect::<Result<Vec<_>, JsValue>>()?;
        Ok(Dom {
            status: element(STATUS_ELEMENT_ID)?,
            error: cast(element(ERROR_ELEMENT_ID)?, ERROR_ELEMENT_ID)?,
            renderer: element("renderer")?,
            object: cast(element("object")?, "object")?,
            upload: cast(element("upload")?, "upload")?,
            units: cast(element("units")?, "units")?,
            units_note: element("units-note")?,
            faces: element("faces")?,
            forbidden: element("forbidden")?,
            size: element("size")?,
            tools,
            brush_size: cast(element("brush-size")?, "brush-size")?,
            brush_size_value: element("brush-size-value")?,
            fill_angle: cast(element("fill-angle")?, "fill-angle")?,
            fill_angle_value: element("fill-angle-value")?,
            undo: cast(element("undo")?, "undo")?,
            redo: cast(element("redo")?, "redo")?,
            clear_paint: cast(element("clear-paint")?, "clear-paint")?,
            decimate_ratio: cast(element("decimate-ratio")?, "decimate-ratio")?,
            decimate: cast(element("decimate")?, "decimate")?,
            subdivide_levels: cast(element("subdivide-levels")?, "subdivide-levels")?,
            subdivide: cast(element("subdivide")?, "subdivide")?,
            convex_hull: cast(element("convex-hull")?, "convex-hull")?,
            preprocess_result: element("preprocess-result")?,
            export: cast(element("export")?, "export")?,
            view: cast(element("view")?, "view")?,
            brush_cursor: cast(element("brush-cursor")?, "brush-cursor")?,
            drop_hint: cast(element("drop-hint")?, "drop-hint")?,
            scene: cast(element("scene")?, "scene")?,
            gripper: cast(element("gripper")?, "gripper")?,
            algorithm: cast(element("algorithm")?, "algorithm")?,
            goal: cast(element("goal")?, "goal")?,
            object_count: cast(element("object-count")?, "object-count")?,
            view_object: cast(element("view-object")?, "view-object")?,
            view_scene: cast(element("view-scene")?, "view-scene")?,
            show_candidates: cast(element("show-candidates")?, "show-candidates")?,
            candidates_note: element("candidates-note")?,
            plan: cast(element("plan")?, "plan")?,
            cancel: cast(element("cancel")?, "cancel")?,
            job_progress: cast(element("job-progress")?, "job-progress")?,
            job_stage: element("job-stage")?,
            play: cast(element("play")?, "play")?,
            pause: cast(element("pause")?, "pause")?,
            scrubber: cast(element("scrubber")?, "scrubber")?,
            speed: cast(element("speed")?, "speed")?,
            playback_text: element("playback-text")?,
            results: element("results")?,
            export_plan: cast(element("export-plan")?, "export-plan")?,
            dataset: cast(element("dataset")?, "dataset")?,
            share_link: cast(element("share-link")?, "share-link")?,
            goal_labels: cast(element("goal-labels")?, "goal-labels")?,
            document,
        })
    }
}

/// The `requestAnimationFrame` callback, made once.
type FrameCallback = Closure<dyn FnMut(f64)>;

/// The page: the app, the view and the elements, shared by every event handler.
struct Page {
    app: RefCell<App>,
    viewer: RefCell<Option<Viewer>>,
    dom: Dom,
    canvas: RefCell<HtmlCanvasElement>,
    frame_scheduled: Cell<bool>,
    frame_callback: RefCell<Option<FrameCallback>>,
    shown_objects_version: Cell<Option<u64>>,
    pointer_over_canvas: Cell<bool>,
    /// The controls need a refresh at the next frame.
    ui_pending: Cell<bool>,
    /// The planning worker, started on the first job (and again after a cancel).
    worker: RefCell<Option<PlanWorker>>,
    /// The results shown (the plan's request id), to rebuild the table only when it changes.
    shown_results: Cell<Option<u64>>,
    /// Frame-to-frame times (ms) measured while the worker runs, for the test API.
    frame_gaps: RefCell<FrameGaps>,
    /// When the last job was sent (`performance.now()`, ms).
    job_sent_ms: Cell<f64>,
    /// The share link shown (its href, and whether the address bar got it too).
    shown_share: RefCell<Option<(String, bool)>>,
}

/// The longest gap between frames, and their count, while the worker ran.
#[derive(Debug, Default, Clone, Copy, Serialize)]
struct FrameGaps {
    frames: u64,
    max_gap_ms: f64,
    last_ms: Option<f64>,
}

/// When an event's changes reach the page's controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum UiRefresh {
    /// Right after the event (clicks, keys, loads: tests and people read the page next).
    Now,
    /// With the next frame (pointer moves and the wheel, which come many per frame).
    NextFrame,
}

impl Page {
    fn new() -> Result<Rc<Page>, JsValue> {
        let dom = Dom::find()?;
        let canvas = dom
            .document
            .get_element_by_id(CANVAS_ELEMENT_ID)
            .ok_or_else(|| JsError::new("the page has no #viewport canvas"))?
            .dyn_into::<HtmlCanvasElement>()
            .map_err(|_| JsError::new("#viewport is not a canvas"))?;
        let mut app = App::new();
        app.set_clock(now_ms);
        let page = Rc::new(Page {
            app: RefCell::new(app),
            viewer: RefCell::new(None),
            dom,
            canvas: RefCell::new(canvas),
            frame_scheduled: Cell::new(false),
            frame_callback: RefCell::new(None),
            shown_objects_version: Cell::new(None),
            pointer_over_canvas: Cell::new(false),
            ui_pending: Cell::new(false),
            worker: RefCell::new(None),
            shown_results: Cell::new(None),
            frame_gaps: RefCell::new(FrameGaps::default()),
            job_sent_ms: Cell::new(0.0),
            shown_share: RefCell::new(None),
        });
        let weak = Rc::downgrade(&page);
        *page.frame_callback.borrow_mut() = Some(Closure::new(move |_time: f64| {
            if let Some(page) = weak.upgrade() {
                page.frame();
            }
        }));
        Ok(page)
    }

    /// Starts the view (see the module documentation for the choice of backend).
    async fn start_viewer(self: &Rc<Self>) -> Result<(), JsValue> {
        let preference = requested_renderer();
        let (width, height) = self.canvas_device_size();
        let canvas = self.canvas.borrow().clone();
        let viewer = match Viewer::start(&canvas, preference, width, height).await {
            Ok(viewer) => viewer,
            Err(first) if preference == BackendPreference::Auto => {
                // The canvas may hold a WebGPU context now: WebGL2 needs a fresh one.
                let fresh = canvas
                    .clone_node()?
                    .dyn_into::<HtmlCanvasElement>()
                    .map_err(|_| JsError::new("cannot copy the canvas"))?;
                canvas.replace_with_with_node_1(&fresh)?;
                *self.canvas.borrow_mut() = fresh.clone();
                Viewer::start(&fresh, BackendPreference::WebGl, width, height)
                    .await
                    .map_err(|second| JsError::new(&format!("WebGPU: {first}; WebGL2: {second}")))?
            }
            Err(error) => return Err(JsError::new(&error.to_string()).into()),
        };
        let kind = viewer.kind();
        let adapter = viewer.describe();
        *self.viewer.borrow_mut() = Some(viewer);
        {
            let mut app = self.app.borrow_mut();
            app.renderer_started(kind);
            app.set_display_info(DisplayInfo {
                adapter,
                ..DisplayInfo::default()
            });
        }
        self.wire_canvas()?;
        self.after_event(UiRefresh::Now);
        Ok(())
    }

    /// The canvas's CSS box in device pixels (at least 1 × 1).
    fn canvas_device_size(&self) -> (u32, u32) {
        let canvas = self.canvas.borrow();
        let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
        let scale = |css: i32| ((f64::from(css.max(1)) * ratio).round() as u32).max(1);
        (scale(canvas.client_width()), scale(canvas.client_height()))
    }

    /// Draws a frame if one was asked for and refreshes the controls if that was deferred (run
    /// by `requestAnimationFrame`).
    fn frame(self: &Rc<Self>) {
        timings::time("frame", || self.frame_inner());
    }

    fn frame_inner(self: &Rc<Self>) {
        self.frame_scheduled.set(false);
        let now = now_ms();
        timings::time("frame: tick", || self.app.borrow_mut().tick(now));
        if self.app.borrow().job_running() {
            let mut gaps = self.frame_gaps.borrow_mut();
            if let Some(last) = gaps.last_ms {
                gaps.max_gap_ms = gaps.max_gap_ms.max(now - last);
            }
            gaps.frames += 1;
            gaps.last_ms = Some(now);
        } else {
            self.frame_gaps.borrow_mut().last_ms = None;
        }
        // Without a view nothing can be drawn; starting one asks for a frame again.
        let redraw = self.app.borrow_mut().take_redraw();
        let mut viewer = self.viewer.borrow_mut();
        if let Some(viewer) = viewer.as_mut()
            && redraw
        {
            let mut app = self.app.borrow_mut();
            let canvas = self.canvas.borrow();
            let (width, height) = timings::time("frame: canvas size", || self.canvas_device_size());
            if canvas.width() != width || canvas.height() != height {
                canvas.set_width(width);
                canvas.set_height(height);
            }
            let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
            let display = app.display_info();
            if display.canvas_px != [width, height] || display.device_pixel_ratio != ratio {
                viewer.set_pixel_ratio(ratio);
                let mut display = display.clone();
                display.canvas_px = [width, height];
                display.device_pixel_ratio = ratio;
                app.set_display_info(display);
            }
            viewer.resize(width, height);
            app.set_viewport(Vec2::new(
                canvas.client_width().max(1) as f32,
                canvas.client_height().max(1) as f32,
            ));
            match timings::time("frame: draw", || viewer.draw(&mut app)) {
                Ok(true) => {
                    app.frame_drawn();
                    if app.display_info().first_frame_ms.is_none() {
                        let mut display = app.display_info().clone();
                        display.first_frame_ms = Some(now_ms());
                        app.set_display_info(display);
                    }
                }
                Ok(false) => app.request_redraw(),
                Err(error) => app.renderer_failed(&error.to_string()),
            }
        }
        drop(viewer);
        // Drawing brought the candidates up to date: a big object's search goes to the worker.
        self.send_candidates();
        // Playback draws every frame (the view keeps moving).
        {
            let mut app = self.app.borrow_mut();
            if app.animating() {
                app.request_redraw();
            }
        }
        timings::time("frame: goal labels", || self.place_goal_labels());
        if self.ui_pending.replace(false) {
            self.refresh_ui();
        }
        self.after_event(UiRefresh::Now);
    }

    /// After any change: refreshes the controls if needed (now, or with the next frame for
    /// pointer moves, so that a stroke does not rewrite the page at every event) and schedules a
    /// frame if a redraw is needed.
    fn after_event(self: &Rc<Self>, refresh: UiRefresh) {
        let (ui, redraw) = {
            let mut app = self.app.borrow_mut();
            (app.take_ui_changed(), app.redraw_requested())
        };
        if ui {
            match refresh {
                UiRefresh::Now => {
                    self.ui_pending.set(false);
                    self.refresh_ui();
                }
                UiRefresh::NextFrame => self.ui_pending.set(true),
            }
        }
        if redraw || self.ui_pending.get() {
            self.schedule_frame();
        }
    }

    fn schedule_frame(&self) {
        if self.frame_scheduled.get() {
            return;
        }
        let callback = self.frame_callback.borrow();
        let (Some(callback), Some(window)) = (callback.as_ref(), web_sys::window()) else {
            return;
        };
        if window
            .request_animation_frame(callback.as_ref().unchecked_ref())
            .is_ok()
        {
            self.frame_scheduled.set(true);
        }
    }

    /// Writes the app's state into the page's controls and texts.
    fn refresh_ui(&self) {
        timings::time("refresh ui", || self.refresh_ui_inner());
    }

    fn refresh_ui_inner(&self) {
        let app = self.app.borrow();
        let dom = &self.dom;
        set_text(&dom.status, &app.status_text());
        let _ = dom
            .status
            .set_attribute("data-ready", if app.ready() { "true" } else { "false" });
        match app.error() {
            Some(error) => {
                set_text(&dom.error, error);
                dom.error.set_hidden(false);
            }
            None => {
                dom.error.set_hidden(true);
                set_text(&dom.error, "");
            }
        }
        let state = timings::time("refresh ui: state", || app.state());
        set_text(
            &dom.renderer,
            state.renderer.map_or("starting…", RendererKind::label),
        );
        if self.shown_objects_version.get() != Some(app.objects_version()) {
            self.shown_objects_version.set(Some(app.objects_version()));
            dom.object.set_inner_html("");
            for (index, name) in app.object_names().enumerate() {
                if let Ok(option) =
                    HtmlOptionElement::new_with_text_and_value(name, &index.to_string())
                {
                    let _ = dom.object.append_child(&option);
                }
            }
        }
        if let Some(index) = app.current_object() {
            dom.object
                .set_selected_index(i32::try_from(index).unwrap_or(-1));
        }
        let info = timings::time("refresh ui: info", || app.info());
        match app.units() {
            Some((units, guessed)) => {
                dom.units.set_value(units.symbol());
                set_text(
                    &dom.units_note,
                    if guessed { "guessed from the size" } else { "" },
                );
            }
            None => set_text(&dom.units_note, ""),
        }
        set_text(&dom.faces, &crate::objects::thousands(info.faces));
        set_text(
            &dom.forbidden,
            &crate::objects::thousands(info.forbidden_faces),
        );
        set_text(&dom.size, &app.size_text());
        for (tool, button) in &dom.tools {
            let pressed = *tool == app.tool();
            let _ = button.set_attribute("aria-pressed", if pressed { "true" } else { "false" });
        }
        let _ = self
            .canvas
            .borrow()
            .set_attribute("data-tool", app.tool().name());
        let radius = app.brush_radius_px();
        set_text(&dom.brush_size_value, &format!("{radius:.0} px"));
        set_text(
            &dom.fill_angle_value,
            &format!("{:.0}°", app.fill_angle_deg()),
        );
        dom.undo.set_disabled(!app.can_undo());
        dom.redo.set_disabled(!app.can_redo());
        dom.clear_paint.set_disabled(info.forbidden_faces == 0);
        set_text(&dom.preprocess_result, app.preprocess_report());
        let diameter = format!("{}px", 2.0 * radius);
        let style = dom.brush_cursor.style();
        let _ = style.set_property("width", &diameter);
        let _ = style.set_property("height", &diameter);
        let brush_tool =
            matches!(app.tool(), Tool::Paint | Tool::Erase) && app.view_mode() == ViewMode::Object;
        dom.brush_cursor
            .set_hidden(!(brush_tool && self.pointer_over_canvas.get()));
        drop(app);
        timings::time("refresh ui: task panel", || self.refresh_task_ui());
    }

    /// Wires the controls (everything but the canvas, which may still be replaced).
    fn wire_controls(self: &Rc<Self>) -> Result<(), JsValue> {
        let dom = &self.dom;
        listen(self, &dom.object, "change", |page, _: Event| {
            let value = page.dom.object.value();
            if let Ok(index) = value.parse::<usize>() {
                page.app.borrow_mut().select_object(index);
            }
        })?;
        listen(self, &dom.upload, "change", |page, _: Event| {
            let files = page.dom.upload.files();
            page.load_file_list(files);
            // Choosing the same files again must fire `change` again.
            page.dom.upload.set_value("");
        })?;
        listen(self, &dom.units, "change", |page, _: Event| {
            if let Some(units) = Units::from_symbol(&page.dom.units.value()) {
                page.app.borrow_mut().set_units(units);
            }
        })?;
        for (tool, button) in &dom.tools {
            let tool = *tool;
            listen(self, button, "click", move |page, _: Event| {
                page.app.borrow_mut().set_tool(tool);
            })?;
        }
        listen(self, &dom.brush_size, "input", |page, _: Event| {
            let radius = page.dom.brush_size.value_as_number() as f32;
            page.app.borrow_mut().set_brush_radius(radius);
        })?;
        listen(self, &dom.fill_angle, "input", |page, _: Event| {
            let degrees = page.dom.fill_angle.value_as_number() as f32;
            page.app.borrow_mut().set_fill_angle(degrees);
        })?;
        listen(self, &dom.undo, "click", |page, _: Event| {
            page.app.borrow_mut().undo();
        })?;
        listen(self, &dom.redo, "click", |page, _: Event| {
            page.app.borrow_mut().redo();
        })?;
        listen(self, &dom.clear_paint, "click", |page, _: Event| {
            page.app.borrow_mut().clear_paint();
        })?;
        listen(self, &dom.decimate, "click", |page, _: Event| {
            let ratio = page.dom.decimate_ratio.value_as_number() as f32;
            page.run_later("Decimating…", move |app| app.decimate(ratio));
        })?;
        listen(self, &dom.subdivide, "click", |page, _: Event| {
            let levels = page.dom.subdivide_levels.value_as_number();
            let levels = if levels.is_finite() {
                levels.clamp(0.0, 8.0) as u32
            } else {
                1
            };
            page.run_later("Subdividing…", move |app| app.subdivide(levels));
        })?;
        listen(self, &dom.convex_hull, "click", |page, _: Event| {
            page.run_later("Building the convex hull…", App::convex_hull);
        })?;
        listen(self, &dom.export, "click", |page, _: Event| {
            let export = page.app.borrow_mut().export();
            if let Some(export) = export
                && let Err(error) = download(&page.dom.document, &export.obj_name, &export.obj)
                    .and_then(|()| download(&page.dom.document, &export.mtl_name, &export.mtl))
            {
                web_sys::console::warn_1(&error);
            }
        })?;
        let window = window()?;
        listen(self, &window, "keydown", |page, event: KeyboardEvent| {
            if typing_into_a_field(&event) {
                return;
            }
            let ctrl = event.ctrl_key() || event.meta_key();
            let used =
                page.app
                    .borrow_mut()
                    .key(&event.key(), ctrl, event.shift_key(), event.alt_key());
            if used {
                event.prevent_default();
            }
        })?;
        listen(self, &window, "resize", |page, _: Event| {
            page.app.borrow_mut().request_redraw();
        })?;
        // Drag and drop onto the view.
        let view = &dom.view;
        for name in ["dragenter", "dragover"] {
            listen(self, view, name, |page, event: web_sys::DragEvent| {
                event.prevent_default();
                if let Some(transfer) = event.data_transfer() {
                    transfer.set_drop_effect("copy");
                }
                page.dom.drop_hint.set_hidden(false);
            })?;
        }
        listen(
            self,
            view,
            "dragleave",
            |page, event: web_sys::DragEvent| {
                // Leaving for a child of the view is not leaving the view.
                let inside = event
                    .related_target()
                    .and_then(|target| target.dyn_into::<web_sys::Node>().ok())
                    .is_some_and(|node| page.dom.view.contains(Some(&node)));
                if !inside {
                    page.dom.drop_hint.set_hidden(true);
                }
            },
        )?;
        listen(self, view, "drop", |page, event: web_sys::DragEvent| {
            event.prevent_default();
            page.dom.drop_hint.set_hidden(true);
            let files = event.data_transfer().and_then(|transfer| transfer.files());
            page.load_file_list(files);
        })?;
        Ok(())
    }

    /// Wires the canvas input and the resize observer (after the view started, since starting may
    /// replace the canvas).
    fn wire_canvas(self: &Rc<Self>) -> Result<(), JsValue> {
        let canvas = self.canvas.borrow().clone();
        listen(self, &canvas, "pointerdown", |page, event: PointerEvent| {
            let input = PointerInput {
                id: event.pointer_id(),
                position_px: event_position(&event),
                button: event.button(),
                modifiers: Modifiers {
                    shift: event.shift_key(),
                    ctrl: event.ctrl_key() || event.meta_key(),
                    alt: event.alt_key(),
                },
                touch: event.pointer_type() == "touch",
            };
            let capture = page.app.borrow_mut().pointer_down(&input);
            if capture {
                let canvas = page.canvas.borrow();
                // Synthetic events (tests) have no active pointer to capture: nothing to do.
                let _ = canvas.set_pointer_capture(input.id);
                let _ = canvas.focus();
                event.prevent_default();
            }
        })?;
        let options = web_sys::AddEventListenerOptions::new();
        listen_often(
            self,
            &canvas,
            "pointermove",
            &options,
            |page, event: PointerEvent| {
                let position = event_position(&event);
                page.app
                    .borrow_mut()
                    .pointer_move(event.pointer_id(), position);
                page.move_brush_cursor(position);
            },
        )?;
        for name in ["pointerup", "pointercancel"] {
            listen(self, &canvas, name, |page, event: PointerEvent| {
                page.app
                    .borrow_mut()
                    .pointer_up(event.pointer_id(), event_position(&event));
                let _ = page
                    .canvas
                    .borrow()
                    .release_pointer_capture(event.pointer_id());
            })?;
        }
        listen(
            self,
            &canvas,
            "pointerenter",
            |page, event: PointerEvent| {
                page.pointer_over_canvas.set(true);
                page.move_brush_cursor(event_position(&event));
                page.app.borrow_mut().request_ui_refresh();
            },
        )?;
        listen(self, &canvas, "pointerleave", |page, _: PointerEvent| {
            page.pointer_over_canvas.set(false);
            page.app.borrow_mut().request_ui_refresh();
        })?;
        listen(self, &canvas, "dblclick", |page, event: Event| {
            event.prevent_default();
            page.app.borrow_mut().double_click();
        })?;
        listen(self, &canvas, "contextmenu", |_, event: Event| {
            event.prevent_default();
        })?;
        let wheel_options = web_sys::AddEventListenerOptions::new();
        wheel_options.set_passive(false);
        listen_often(
            self,
            &canvas,
            "wheel",
            &wheel_options,
            |page, event: WheelEvent| {
                event.prevent_default();
                let scale = match event.delta_mode() {
                    WheelEvent::DOM_DELTA_LINE => 16.0,
                    WheelEvent::DOM_DELTA_PAGE => f64::from(page.app.borrow().viewport_px().y),
                    _ => 1.0,
                };
                page.app
                    .borrow_mut()
                    .wheel((event.delta_y() * scale) as f32);
            },
        )?;
        let weak = Rc::downgrade(self);
        let on_resize = Closure::<dyn FnMut()>::new(move || {
            if let Some(page) = weak.upgrade() {
                page.app.borrow_mut().request_redraw();
                page.after_event(UiRefresh::Now);
            }
        });
        let observer = web_sys::ResizeObserver::new(on_resize.as_ref().unchecked_ref())?;
        observer.observe(&canvas);
        // Both live as long as the page.
        on_resize.forget();
        std::mem::forget(observer);
        Ok(())
    }

    fn move_brush_cursor(&self, position: Vec2) {
        let radius = self.app.borrow().brush_radius_px();
        let style = self.dom.brush_cursor.style();
        let _ = style.set_property(
            "transform",
            &format!(
                "translate({}px, {}px)",
                position.x - radius,
                position.y - radius
            ),
        );
    }

    /// Reads the files of a file input or a drop and loads them.
    fn load_file_list(self: &Rc<Self>, files: Option<web_sys::FileList>) {
        let Some(files) = files else {
            return;
        };
        let files: Vec<web_sys::File> = (0..files.length()).filter_map(|i| files.get(i)).collect();
        if files.is_empty() {
            return;
        }
        self.app.borrow_mut().note("Reading the files…");
        self.after_event(UiRefresh::Now);
        let page = self.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let mut sources = Vec::with_capacity(files.len());
            for file in files {
                match wasm_bindgen_futures::JsFuture::from(file.array_buffer()).await {
                    Ok(buffer) => sources.push(SourceFile {
                        name: file.name(),
                        bytes: js_sys::Uint8Array::new(&buffer).to_vec(),
                    }),
                    Err(error) => page.app.borrow_mut().note(&format!(
                        "Could not read {}: {}",
                        file.name(),
                        describe_js_error(&error)
                    )),
                }
            }
            page.app.borrow_mut().load_files(&sources);
            page.after_event(UiRefresh::Now);
        });
    }

    /// Shows `message`, lets the browser paint it, then runs a slow step.
    fn run_later(self: &Rc<Self>, message: &str, step: impl FnOnce(&mut App) + 'static) {
        self.app.borrow_mut().note(message);
        self.after_event(UiRefresh::Now);
        let page = self.clone();
        wasm_bindgen_futures::spawn_local(async move {
            next_paint().await;
            step(&mut page.app.borrow_mut());
            page.after_event(UiRefresh::Now);
        });
    }
}

/// The task panel's glue: its controls, the worker, results, the shared URL.
impl Page {
    /// Fills the task lists and wires the task controls.
    fn wire_task_controls(self: &Rc<Self>) -> Result<(), JsValue> {
        let dom = &self.dom;
        let fill = |select: &HtmlSelectElement, options: &[(&str, &str, bool)]| {
            select.set_inner_html("");
            for &(value, label, enabled) in options {
                if let Ok(option) = HtmlOptionElement::new_with_text_and_value(label, value) {
                    option.set_disabled(!enabled);
                    if !enabled {
                        option.set_title("Not available yet: its scene file is being written");
                    }
                    let _ = select.append_child(&option);
                }
            }
        };
        let scenes: Vec<_> = SceneKey::ALL
            .iter()
            .map(|k| (k.name(), k.label(), k.available()))
            .collect();
        fill(&dom.scene, &scenes);
        let grippers: Vec<_> = GripperKey::ALL
            .iter()
            .map(|k| (k.name(), k.label(), true))
            .collect();
        fill(&dom.gripper, &grippers);
        let algorithms: Vec<_> = AlgorithmKey::ALL
            .iter()
            .map(|k| (k.name(), k.label(), true))
            .collect();
        fill(&dom.algorithm, &algorithms);
        let mut goals: Vec<_> = GOAL_NAMES.iter().map(|g| (*g, *g, true)).collect();
        goals.push(("custom", "custom (click a table)", false));
        fill(&dom.goal, &goals);

        listen(self, &dom.scene, "change", |page, _: Event| {
            if let Some(key) = SceneKey::from_name(&page.dom.scene.value()) {
                page.app.borrow_mut().select_scene(key);
            }
        })?;
        listen(self, &dom.gripper, "change", |page, _: Event| {
            if let Some(key) = GripperKey::from_name(&page.dom.gripper.value()) {
                page.app.borrow_mut().set_gripper(key);
            }
        })?;
        listen(self, &dom.algorithm, "change", |page, _: Event| {
            if let Some(key) = AlgorithmKey::from_name(&page.dom.algorithm.value()) {
                page.app.borrow_mut().set_algorithm(key);
            }
        })?;
        listen(self, &dom.goal, "change", |page, _: Event| {
            let value = page.dom.goal.value();
            if GOAL_NAMES.contains(&value.as_str()) {
                page.app.borrow_mut().set_goal(GoalChoice::Named(value));
            }
        })?;
        listen(self, &dom.object_count, "change", |page, _: Event| {
            let count = page.dom.object_count.value_as_number();
            if count.is_finite() && count >= 1.0 {
                page.app.borrow_mut().set_object_count(count as usize);
            }
        })?;
        listen(self, &dom.view_object, "click", |page, _: Event| {
            page.app.borrow_mut().set_view_mode(ViewMode::Object);
        })?;
        listen(self, &dom.view_scene, "click", |page, _: Event| {
            page.app.borrow_mut().set_view_mode(ViewMode::Scene);
        })?;
        listen(self, &dom.show_candidates, "change", |page, _: Event| {
            let show = page.dom.show_candidates.checked();
            page.app.borrow_mut().set_show_candidates(show);
        })?;
        listen(self, &dom.plan, "click", |page, _: Event| {
            let command = page.app.borrow_mut().plan_command();
            if let Some(command) = command {
                page.send_job(&command);
            }
        })?;
        listen(self, &dom.dataset, "click", |page, _: Event| {
            let command = page.app.borrow_mut().dataset_command();
            if let Some(command) = command {
                page.send_job(&command);
            }
        })?;
        listen(self, &dom.cancel, "click", |page, _: Event| {
            if page.app.borrow_mut().cancel_job() {
                // The core runs a job to its end: stopping means ending the worker.
                if let Some(worker) = page.worker.borrow_mut().take() {
                    worker.terminate();
                }
                // The next job finds a fresh worker on warm code.
                page.warm_up_worker();
            }
        })?;
        listen(self, &dom.play, "click", |page, _: Event| {
            page.app.borrow_mut().play();
        })?;
        listen(self, &dom.pause, "click", |page, _: Event| {
            page.app.borrow_mut().pause();
        })?;
        listen(self, &dom.scrubber, "input", |page, _: Event| {
            let fraction = page.dom.scrubber.value_as_number() / 1000.0;
            let mut app = page.app.borrow_mut();
            app.pause();
            app.seek(fraction);
        })?;
        listen(self, &dom.speed, "change", |page, _: Event| {
            if let Ok(speed) = page.dom.speed.value().parse::<f64>() {
                page.app.borrow_mut().set_speed(speed);
            }
        })?;
        listen(self, &dom.export_plan, "click", |page, _: Event| {
            let export = page.app.borrow_mut().export_plan();
            if let Some((name, json)) = export
                && let Err(error) = download(&page.dom.document, &name, &json)
            {
                web_sys::console::warn_1(&error);
            }
        })?;
        Ok(())
    }

    /// Sends a job to the worker, starting one when there is none.
    fn send_job(self: &Rc<Self>, command: &crate::planner::WorkerCommand) {
        if !self.ensure_worker() {
            return;
        }
        *self.frame_gaps.borrow_mut() = FrameGaps::default();
        self.job_sent_ms.set(timings::now_ms());
        let sent = timings::time("job: encode and post", || {
            self.worker
                .borrow()
                .as_ref()
                .map(|worker| worker.send(command))
        });
        if let Some(Err(error)) = sent {
            self.app.borrow_mut().worker_failed(&format!(
                "the planner did not take the job: {}",
                describe_js_error(&error)
            ));
        }
    }

    /// Sends the candidate search the overlay queued (an object too big for the main thread) to
    /// the worker, starting one when there is none. Without a worker the overlay searches no
    /// big object any more and says to decimate instead.
    fn send_candidates(self: &Rc<Self>) {
        let Some(command) = self.app.borrow_mut().take_candidates_command() else {
            return;
        };
        if !self.ensure_worker() {
            let mut app = self.app.borrow_mut();
            app.set_background_candidates(false);
            app.request_redraw();
            return;
        }
        let sent = self
            .worker
            .borrow()
            .as_ref()
            .map(|worker| worker.send(&command));
        if let Some(Err(error)) = sent {
            let mut app = self.app.borrow_mut();
            app.set_background_candidates(false);
            app.worker_failed(&format!(
                "the planner did not take the candidate search: {}",
                describe_js_error(&error)
            ));
        }
    }

    /// Starts the worker (when there is none) and sends it the warm-up plans
    /// ([`crate::warm_up`]), so that the user's first plan runs on warm code.
    fn warm_up_worker(self: &Rc<Self>) {
        let requests = {
            let app = self.app.borrow();
            let Some(mesh) = app.mesh() else {
                return;
            };
            crate::warm_up::requests(mesh, app.task().gripper)
        };
        if !self.ensure_worker() {
            return;
        }
        if let Some(worker) = self.worker.borrow().as_ref() {
            for request in requests {
                if let Err(error) = worker.send(&crate::planner::WorkerCommand::Plan(request)) {
                    web_sys::console::warn_1(&error);
                }
            }
        }
    }

    /// Starts the planning worker when there is none; false when it cannot start (the app
    /// then shows why).
    fn ensure_worker(self: &Rc<Self>) -> bool {
        if self.worker.borrow().is_none() {
            let on_reply = {
                let weak = Rc::downgrade(self);
                move |reply: WorkerReply| {
                    if let Some(page) = weak.upgrade() {
                        match &reply {
                            WorkerReply::Planned { id, outcome, .. }
                                if crate::warm_up::is_warm_up(*id) =>
                            {
                                // When (ms since the page started loading) and how long.
                                timings::record("warm-up plan: done at", timings::now_ms());
                                timings::record("warm-up plan: total", outcome.timings_ms.total);
                            }
                            WorkerReply::Planned { .. } => timings::record(
                                "job: sent to planned reply",
                                timings::now_ms() - page.job_sent_ms.get(),
                            ),
                            _ => {}
                        }
                        timings::time("worker reply: handle", || {
                            page.app.borrow_mut().worker_reply(reply);
                        });
                        let csv = page.app.borrow_mut().take_dataset_csv();
                        if let Some((name, csv)) = csv
                            && let Err(error) = download(&page.dom.document, &name, &csv)
                        {
                            web_sys::console::warn_1(&error);
                        }
                        page.after_event(UiRefresh::NextFrame);
                    }
                }
            };
            let on_error = {
                let weak = Rc::downgrade(self);
                move |message: String| {
                    if let Some(page) = weak.upgrade() {
                        page.app.borrow_mut().worker_failed(&message);
                        // A broken worker is replaced by the next job.
                        if let Ok(mut worker) = page.worker.try_borrow_mut() {
                            worker.take();
                        }
                        page.after_event(UiRefresh::Now);
                    }
                }
            };
            match PlanWorker::spawn(&self.dom.document, on_reply, on_error) {
                Ok(worker) => *self.worker.borrow_mut() = Some(worker),
                Err(error) => {
                    self.app.borrow_mut().worker_failed(&format!(
                        "the planner could not start: {}",
                        describe_js_error(&error)
                    ));
                    return false;
                }
            }
        }
        true
    }

    /// Restores the choices of a shared URL (`?scene=…&object=…&gripper=…&goal=…&algorithm=…`).
    fn apply_url(&self) {
        let Some(search) = web_sys::window().and_then(|window| window.location().search().ok())
        else {
            return;
        };
        let Ok(params) = web_sys::UrlSearchParams::new_with_str(&search) else {
            return;
        };
        let names = ["scene", "object", "gripper", "goal", "algorithm", "objects"];
        let pairs: Vec<(String, String)> = names
            .iter()
            .filter_map(|name| params.get(name).map(|value| ((*name).to_owned(), value)))
            .collect();
        if !pairs.is_empty() {
            self.app.borrow_mut().apply_query(&pairs);
        }
    }

    /// The share link: the page's own address with the choices (and `renderer` kept).
    fn share_href(&self, query: &str) -> String {
        let renderer = web_sys::window()
            .and_then(|window| window.location().search().ok())
            .and_then(|search| web_sys::UrlSearchParams::new_with_str(&search).ok())
            .and_then(|params| params.get("renderer"))
            .filter(|r| BackendPreference::from_name(r).is_some());
        match renderer {
            Some(renderer) => format!("?{query}&renderer={renderer}"),
            None => format!("?{query}"),
        }
    }

    /// Writes the task panel: lists, buttons, progress, playback, results, share link.
    fn refresh_task_ui(&self) {
        let app = self.app.borrow();
        let dom = &self.dom;
        let state = app.state();
        let task = app.task();
        dom.scene.set_value(state.scene.name());
        dom.gripper.set_value(state.gripper.name());
        dom.algorithm.set_value(state.algorithm.name());
        dom.goal.set_value(match &task.goal {
            GoalChoice::Named(name) => name,
            GoalChoice::Custom(_) => "custom",
        });
        let scene_view = app.view_mode() == ViewMode::Scene;
        let pressed = |b: bool| if b { "true" } else { "false" };
        let _ = dom
            .view_object
            .set_attribute("aria-pressed", pressed(!scene_view));
        let _ = dom
            .view_scene
            .set_attribute("aria-pressed", pressed(scene_view));
        dom.show_candidates.set_checked(app.candidates().enabled());
        set_text(&dom.candidates_note, app.candidates().note());
        let running = app.job_running();
        dom.plan.set_disabled(running);
        dom.dataset.set_disabled(running);
        dom.cancel.set_disabled(!running);
        dom.job_progress.set_hidden(!running);
        let info = app.info().task;
        // Not while the user types in it (playback refreshes the panel every frame).
        let typing = dom.document.active_element().as_ref()
            == Some(dom.object_count.unchecked_ref::<Element>());
        if !typing {
            dom.object_count.set_value(&info.object_count.to_string());
        }
        dom.object_count
            .set_disabled(!state.scene.takes_copies() || running);
        match info.progress.as_ref().and_then(|p| p.fraction) {
            Some(fraction) => {
                let _ = dom.job_progress.set_attribute("max", "1");
                let _ = dom
                    .job_progress
                    .set_attribute("value", &format!("{fraction:.3}"));
            }
            None => {
                let _ = dom.job_progress.remove_attribute("value");
            }
        }
        set_text(&dom.job_stage, &task.progress_text());
        let has_playback = info.duration_secs > 0.0;
        dom.play.set_disabled(!has_playback || info.playing);
        dom.pause.set_disabled(!info.playing);
        dom.scrubber.set_disabled(!has_playback);
        if has_playback {
            let position = (1000.0 * info.time_secs / info.duration_secs).round();
            dom.scrubber.set_value(&format!("{position}"));
        }
        let speed = format!("{}", info.speed);
        if dom.speed.value() != speed {
            dom.speed.set_value(&speed);
        }
        set_text(&dom.playback_text, &task.playback_text());
        dom.export_plan.set_disabled(state.plan.is_none());
        let results_key = state.plan.as_ref().map(|plan| {
            (plan.timings_ms.total.to_bits()) ^ u64::from(plan.success) ^ info.candidates.1 as u64
        });
        if self.shown_results.get() != results_key {
            self.shown_results.set(results_key);
            dom.results.set_inner_html(&results_html(&app));
        }
        let share = timings::now_ms();
        // Only when it changes: replacing the history entry costs about 7 ms (it was done at
        // every frame of a playback).
        let shared = app
            .share_query()
            .map(|query| (self.share_href(&query), scene_view));
        if *self.shown_share.borrow() != shared {
            match &shared {
                Some((href, in_scene)) => {
                    dom.share_link.set_href(href);
                    let _ = dom.share_link.remove_attribute("aria-disabled");
                    if *in_scene
                        && let Some(history) = web_sys::window().and_then(|w| w.history().ok())
                    {
                        let _ = history.replace_state_with_url(&JsValue::NULL, "", Some(href));
                    }
                }
                None => {
                    let _ = dom.share_link.set_attribute("aria-disabled", "true");
                }
            }
            *self.shown_share.borrow_mut() = shared;
        }
        timings::record("refresh ui: share link", timings::now_ms() - share);
        let status = match state.status {
            Status::Idle => "idle",
            Status::Planning => "planning",
            Status::Executing => "executing",
            Status::Done => "done",
            Status::Error => "error",
        };
        let _ = dom.status.set_attribute("data-task", status);
    }

    /// Puts the goal letters over their markers (scene view only).
    fn place_goal_labels(&self) {
        let app = self.app.borrow();
        let labels = &self.dom.goal_labels;
        let Some(view) = app
            .scene_view()
            .filter(|_| app.view_mode() == ViewMode::Scene)
        else {
            labels.set_hidden(true);
            return;
        };
        labels.set_hidden(false);
        let mut html = String::new();
        for name in GOAL_NAMES {
            let goal = GoalChoice::Named(name.to_owned());
            if let Some(pixel) = view
                .goal_position(&goal)
                .and_then(|p| app.project_point(p + glam::Vec3::new(0.0, 0.0, 0.01)))
            {
                html.push_str(&format!(
                    "<span class=\"goal-label\" style=\"transform: translate({:.0}px, {:.0}px)\">{name}</span>",
                    pixel.x + 6.0,
                    pixel.y - 18.0
                ));
            }
        }
        if labels.inner_html() != html {
            labels.set_inner_html(&html);
        }
    }
}

/// The results table (stage timings with bars, grasp quality and width, candidates); only
/// numbers and fixed words, so no escaping is needed.
fn results_html(app: &App) -> String {
    let state = app.state();
    let Some(plan) = state.plan else {
        return "<p class=\"hint\">Plan to see the grasp and the stage timings.</p>".to_owned();
    };
    let t = plan.timings_ms;
    let rows = [
        ("Setup", t.setup),
        ("Candidates", t.candidates),
        ("IK", t.ik),
        ("Transit", t.transit),
        ("Transfer", t.transfer),
        ("Retract", t.retract),
    ];
    let longest = rows.iter().map(|r| r.1).fold(1e-9, f64::max);
    let mut html = String::from(
        "<table class=\"results\" aria-label=\"Stage timings\"><thead><tr><th>Stage</th><th>ms</th><th></th></tr></thead><tbody>",
    );
    for (name, ms) in rows {
        html.push_str(&format!(
            "<tr><td>{name}</td><td class=\"ms\">{ms:.1}</td><td><span class=\"bar\" style=\"width: {:.0}px\"></span></td></tr>",
            (80.0 * ms / longest).max(1.0)
        ));
    }
    html.push_str(&format!(
        "<tr><th>Total</th><td class=\"ms\">{:.1}</td><td></td></tr></tbody></table>",
        t.total
    ));
    let (candidates, tried) = app.info().task.candidates;
    match plan.grasp.as_ref().filter(|_| plan.success) {
        Some(grasp) => {
            let width = app
                .task()
                .outcome
                .as_ref()
                .and_then(|o| o.grasp.as_ref())
                .map_or(0.0, |g| g.width_m * 100.0);
            html.push_str(&format!(
                "<dl class=\"facts\"><dt>Quality</dt><dd id=\"grasp-quality\">{:.4}</dd><dt>Width</dt><dd id=\"grasp-width\">{width:.1} cm</dd><dt>Candidates</dt><dd id=\"candidates-tried\">{tried} tried of {candidates}</dd><dt>Contacts</dt><dd>faces {}</dd></dl>",
                grasp.quality,
                grasp
                    .faces
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        None => html.push_str("<p class=\"hint\">No plan: see the message above.</p>"),
    }
    html
}

/// Adds an event listener for the page's lifetime that runs `handler` with the page and the
/// event (cast to `E`), then [`Page::after_event`].
fn listen<E: JsCast + 'static>(
    page: &Rc<Page>,
    target: &web_sys::EventTarget,
    name: &str,
    handler: impl Fn(&Rc<Page>, E) + 'static,
) -> Result<(), JsValue> {
    let options = web_sys::AddEventListenerOptions::new();
    listen_with_options(page, target, name, &options, UiRefresh::Now, handler)
}

/// Like [`listen`], for events that come many per frame: the controls refresh with the frame.
fn listen_often<E: JsCast + 'static>(
    page: &Rc<Page>,
    target: &web_sys::EventTarget,
    name: &str,
    options: &web_sys::AddEventListenerOptions,
    handler: impl Fn(&Rc<Page>, E) + 'static,
) -> Result<(), JsValue> {
    listen_with_options(page, target, name, options, UiRefresh::NextFrame, handler)
}

fn listen_with_options<E: JsCast + 'static>(
    page: &Rc<Page>,
    target: &web_sys::EventTarget,
    name: &str,
    options: &web_sys::AddEventListenerOptions,
    refresh: UiRefresh,
    handler: impl Fn(&Rc<Page>, E) + 'static,
) -> Result<(), JsValue> {
    let weak: Weak<Page> = Rc::downgrade(page);
    let closure = Closure::<dyn FnMut(Event)>::new(move |event: Event| {
        let (Some(page), Ok(event)) = (weak.upgrade(), event.dyn_into::<E>()) else {
            return;
        };
        handler(&page, event);
        page.after_event(refresh);
    });
    target.add_event_listener_with_callback_and_add_event_listener_options(
        name,
        closure.as_ref().unchecked_ref(),
        options,
    )?;
    // Listeners live as long as the page.
    closure.forget();
    Ok(())
}

/// The pointer's position in its target (the canvas), CSS px.
fn event_position(event: &PointerEvent) -> Vec2 {
    Vec2::new(event.offset_x() as f32, event.offset_y() as f32)
}

/// Whether a key press is typing into a form field (then it is not a shortcut).
fn typing_into_a_field(event: &KeyboardEvent) -> bool {
    let Some(element) = event
        .target()
        .and_then(|target| target.dyn_into::<Element>().ok())
    else {
        return false;
    };
    match element.tag_name().as_str() {
        "SELECT" | "TEXTAREA" => true,
        "INPUT" => element
            .dyn_ref::<HtmlInputElement>()
            .is_some_and(|input| !matches!(input.type_().as_str(), "range" | "button" | "file")),
        _ => element
            .dyn_ref::<HtmlElement>()
            .is_some_and(HtmlElement::is_content_editable),
    }
}

/// `?renderer=webgpu|webgl` (anything else: automatic).
fn requested_renderer() -> BackendPreference {
    web_sys::window()
        .and_then(|window| window.location().search().ok())
        .and_then(|search| web_sys::UrlSearchParams::new_with_str(&search).ok())
        .and_then(|params| params.get("renderer"))
        .and_then(|name| BackendPreference::from_name(&name))
        .unwrap_or_default()
}

/// Saves `text` as a download named `name` (a Blob behind an object URL, revoked later).
fn download(document: &Document, name: &str, text: &str) -> Result<(), JsValue> {
    let parts = js_sys::Array::of1(&JsValue::from_str(text));
    let options = web_sys::BlobPropertyBag::new();
    options.set_type("text/plain");
    let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &options)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob)?;
    let anchor: HtmlAnchorElement = document
        .create_element("a")?
        .dyn_into()
        .map_err(|_| JsError::new("cannot create a link"))?;
    anchor.set_href(&url);
    anchor.set_download(name);
    anchor.set_hidden(true);
    let body = document.body().ok_or_else(|| JsError::new("no body"))?;
    body.append_child(&anchor)?;
    anchor.click();
    anchor.remove();
    // Revoking right away can cancel the download: give the browser a minute.
    let revoke = Closure::once_into_js(move || {
        let _ = web_sys::Url::revoke_object_url(&url);
    });
    window()?
        .set_timeout_with_callback_and_timeout_and_arguments_0(revoke.unchecked_ref(), 60_000)?;
    Ok(())
}

/// Resolves after the browser painted the next frame (two animation frames), so a message shown
/// before a slow step is on screen.
async fn next_paint() {
    for _ in 0..2 {
        let promise = js_sys::Promise::new(&mut |resolve, _| {
            if let Some(window) = web_sys::window() {
                let _ = window.request_animation_frame(&resolve);
            }
        });
        let _ = wasm_bindgen_futures::JsFuture::from(promise).await;
    }
}

fn set_text(element: &Element, text: &str) {
    if element.text_content().as_deref() != Some(text) {
        element.set_text_content(Some(text));
    }
}

/// `performance.now()` (ms since the page started loading); 0 without a window.
fn now_ms() -> f64 {
    web_sys::window()
        .and_then(|window| window.performance())
        .map_or(0.0, |performance| performance.now())
}

fn describe_js_error(error: &JsValue) -> String {
    error
        .dyn_ref::<js_sys::Error>()
        .map(|error| String::from(error.message()))
        .or_else(|| error.as_string())
        .unwrap_or_else(|| format!("{error:?}"))
}

fn window() -> Result<web_sys::Window, JsValue> {
    web_sys::window().ok_or_else(|| JsError::new("no window").into())
}

fn document() -> Result<Document, JsValue> {
    window()?
        .document()
        .ok_or_else(|| JsError::new("no document").into())
}

/// Shows `message` in the page's `#error` element (if there is one) and unhides it.
pub fn show_error(message: &str) {
    if let Some(element) = web_sys::window()
        .and_then(|window| window.document())
        .and_then(|document| document.get_element_by_id(ERROR_ELEMENT_ID))
    {
        element.set_text_content(Some(message));
        // Removing an attribute that is absent is not an error; nothing to report either way.
        let _ = element.remove_attribute("hidden");
    }
}

/// Panics are logged to the console in full (instead of wasm's bare "unreachable") and shown in
/// the page's `#error` element. Written here rather than pulled in as `console_error_panic_hook`
/// because the page also needs the message on screen.
fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let message = format!("flexgrasp crashed: {info}");
        web_sys::console::error_1(&JsValue::from_str(&message));
        show_error(&message);
    }));
}
