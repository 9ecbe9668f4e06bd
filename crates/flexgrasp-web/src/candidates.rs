//! "Show candidates": the current object's best analytical grasp candidates for the chosen
//! gripper, drawn over the object (contact dots, finger-pad discs and the lines between the
//! contacts of a candidate, coloured by quality).
//!
//! Platform-free: [`CandidateOverlay`] computes the candidates with the core
//! (`flexgrasp_core::grasp::find_candidates`, every mode of the gripper, the best
//! [`SHOWN_CANDIDATES`] by quality) and keeps them until the object, its paint or the gripper
//! changes; [`CandidateOverlay::draw`] turns them into the renderer's lines and points at the
//! object's pose. Objects of up to [`MAX_CANDIDATE_FACES`] faces are searched on the page's
//! main thread, at once: about a millisecond for the built-in objects (a few for the sphere with
//! three fingers). Bigger ones are searched by the planning worker when the page has one
//! ([`CandidateOverlay::set_background`]): the overlay queues a [`CandidatesRequest`]
//! ([`CandidateOverlay::take_request`]) and shows the reply ([`CandidateOverlay::accept`]), so a
//! big upload never freezes the page; without a worker (the native tests) it says to decimate.
//! Not here: planning (the worker's job) or choosing a grasp.

use flexgrasp_core::grasp::pads::PadFootprint;
use flexgrasp_core::grasp::{GraspError, GraspMesh, GraspOptions, find_candidates, telling_error};
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::mesh::{Rgba, TriangleMesh};
use flexgrasp_render::{LineSegment, Point};
use glam::{DVec3, Mat4, Vec3};
use serde::{Deserialize, Serialize};

use crate::planner::CandidatesRequest;
use crate::scenes::{GripperKey, MeshData};

/// How many candidates are shown (the best by quality, over all modes of the gripper).
pub const SHOWN_CANDIDATES: usize = 30;

/// Objects with more faces than this are not searched on the page's main thread but by the
/// worker: the search grows about linearly with the face count, and a 16k-face scan (the YCB
/// soup can) took 0.4 s with two fingers and 2.1 s with three in headless Chromium when this was
/// chosen, too long a freeze.
pub const MAX_CANDIDATE_FACES: usize = 2_000;

/// Segments of a pad's disc outline.
const DISC_SEGMENTS: usize = 12;

/// Discs are drawn this far (m) outside the surface so that the object does not hide them.
const DISC_LIFT_M: f32 = 0.0015;

/// One shown candidate, in the object's own frame (what the test API reports).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShownCandidate {
    /// The gripper mode it is for.
    pub mode: usize,
    /// The faces touched, one per finger.
    pub faces: Vec<usize>,
    /// Contact points (m, object frame).
    pub contacts: Vec<[f64; 3]>,
    /// Outward unit normals at the contacts.
    pub normals: Vec<[f64; 3]>,
    /// Ferrari–Canny epsilon.
    pub quality: f64,
    /// Radius (m) of the pad disc drawn at each contact.
    pub pad_radius_m: f64,
}

/// What the overlay was computed for: a change of any part means computing again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CandidateKey {
    /// Identifies the object and its geometry (the app's object index and geometry version).
    pub object: (usize, u64),
    /// A hash of the object's forbidden faces.
    pub paint: u64,
    /// The gripper.
    pub gripper: GripperKey,
}

impl CandidateKey {
    /// The key of `mesh` (object `object`) with `gripper`.
    pub fn new(object: (usize, u64), mesh: &TriangleMesh, gripper: GripperKey) -> Self {
        Self {
            object,
            paint: paint_hash(mesh.forbidden()),
            gripper,
        }
    }
}

/// A hash of the forbidden flags (64 faces a word).
fn paint_hash(forbidden: &[bool]) -> u64 {
    use std::hash::Hasher;
    let mut hasher = flexgrasp_core::hash::FastHasher::default();
    hasher.write_usize(forbidden.len());
    for chunk in forbidden.chunks(64) {
        let word = chunk
            .iter()
            .enumerate()
            .fold(0u64, |w, (i, &f)| w | (u64::from(f) << i));
        hasher.write_u64(word);
    }
    hasher.finish()
}

/// The candidates shown, and when they were computed. See the module documentation.
#[derive(Debug, Clone, Default)]
pub struct CandidateOverlay {
    enabled: bool,
    key: Option<CandidateKey>,
    shown: Vec<ShownCandidate>,
    note: String,
    compute_ms: f64,
    /// Whether objects above [`MAX_CANDIDATE_FACES`] go to the worker.
    background: bool,
    /// The id of the request the worker is working on (its reply is the one shown).
    pending: Option<u32>,
    /// The request to send, taken by the page ([`CandidateOverlay::take_request`]).
    outbox: Option<CandidatesRequest>,
    /// The last request's id.
    last_id: u32,
}

impl CandidateOverlay {
    /// Whether the candidates are shown ("Show candidates" ticked).
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// Ticks or unticks "Show candidates"; returns whether that changed anything.
    pub fn set_enabled(&mut self, enabled: bool) -> bool {
        let changed = self.enabled != enabled;
        self.enabled = enabled;
        changed
    }

    /// The candidates drawn (none while unticked).
    pub fn shown(&self) -> &[ShownCandidate] {
        if self.enabled { &self.shown } else { &[] }
    }

    /// Why nothing is shown although the box is ticked (too many faces, every face forbidden,
    /// no candidate), or the empty string.
    pub fn note(&self) -> &str {
        if self.enabled { &self.note } else { "" }
    }

    /// How long the last search took (ms of `clock`).
    pub fn compute_ms(&self) -> f64 {
        self.compute_ms
    }

    /// Whether the overlay is ticked and was computed for something other than `key`.
    pub fn stale(&self, key: &CandidateKey) -> bool {
        self.enabled && self.key.as_ref() != Some(key)
    }

    /// Lets objects above [`MAX_CANDIDATE_FACES`] be searched by the worker (the page has one).
    pub fn set_background(&mut self, background: bool) {
        self.background = background;
    }

    /// Whether the worker is searching for the shown object's candidates.
    pub fn pending(&self) -> bool {
        self.pending.is_some()
    }

    /// Computes the candidates of `mesh` for `key` when ticked and `key` changed; `clock` (ms)
    /// times the search. An object above [`MAX_CANDIDATE_FACES`] faces is left to the worker
    /// when there is one: a request is queued and the overlay says so until the reply. Returns
    /// whether the shown candidates changed.
    pub fn update(&mut self, key: CandidateKey, mesh: &TriangleMesh, clock: fn() -> f64) -> bool {
        if !self.stale(&key) {
            return false;
        }
        self.pending = None;
        self.outbox = None;
        if self.background && mesh.face_count() > MAX_CANDIDATE_FACES {
            self.last_id = self.last_id.wrapping_add(1);
            self.pending = Some(self.last_id);
            self.outbox = Some(CandidatesRequest {
                id: self.last_id,
                mesh: MeshData::from_mesh(mesh),
                gripper: key.gripper,
            });
            self.shown.clear();
            self.note = format!(
                "Finding candidates for this object ({} faces) in the background…",
                crate::objects::thousands(mesh.face_count())
            );
            self.key = Some(key);
            return true;
        }
        let started = clock();
        let result = best_candidates(mesh, key.gripper);
        self.show(result);
        self.compute_ms = clock() - started;
        self.key = Some(key);
        true
    }

    /// The queued request for the worker, if any (taken once).
    pub fn take_request(&mut self) -> Option<CandidatesRequest> {
        self.outbox.take()
    }

    /// The worker's reply to request `id`: shown if it is the pending one (a reply to an older
    /// request is dropped). Returns whether the shown candidates changed.
    pub fn accept(
        &mut self,
        id: u32,
        result: Result<Vec<ShownCandidate>, String>,
        compute_ms: f64,
    ) -> bool {
        if self.pending != Some(id) {
            return false;
        }
        self.pending = None;
        self.show(result);
        self.compute_ms = compute_ms;
        true
    }

    /// The worker stopped (cancelled or crashed) with a request pending: it is asked again at
    /// the next update (a new worker gets it).
    pub fn background_lost(&mut self) {
        if self.pending.take().is_some() {
            self.key = None;
        }
    }

    /// Shows a search's result.
    fn show(&mut self, result: Result<Vec<ShownCandidate>, String>) {
        match result {
            Ok(shown) => {
                self.note = if shown.is_empty() {
                    "No grasp candidates for this gripper.".to_owned()
                } else {
                    String::new()
                };
                self.shown = shown;
            }
            Err(note) => {
                self.shown.clear();
                self.note = note;
            }
        }
    }

    /// Appends the lines (pad discs, lines between a candidate's contacts) and points
    /// (contacts) of the shown candidates with the object at `world_from_object` (into the
    /// caller's vectors, which a steady view reuses frame to frame).
    pub fn draw(
        &self,
        world_from_object: Mat4,
        lines: &mut Vec<LineSegment>,
        points: &mut Vec<Point>,
    ) {
        let shown = self.shown();
        let (low, high) = shown.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), c| {
            (lo.min(c.quality), hi.max(c.quality))
        });
        for candidate in shown {
            let t = if high > low {
                ((candidate.quality - low) / (high - low)) as f32
            } else {
                1.0
            };
            let color = quality_color(t);
            let world = |p: Vec3| world_from_object.transform_point3(p);
            let contacts: Vec<Vec3> = candidate
                .contacts
                .iter()
                .map(|c| DVec3::from_array(*c).as_vec3())
                .collect();
            for (i, (contact, normal)) in contacts.iter().zip(&candidate.normals).enumerate() {
                let normal = DVec3::from_array(*normal).as_vec3().normalize_or_zero();
                let centre = *contact + normal * DISC_LIFT_M;
                let (u, v) = normal.any_orthonormal_pair();
                let radius = candidate.pad_radius_m as f32;
                let rim = |k: usize| {
                    let angle = std::f32::consts::TAU * k as f32 / DISC_SEGMENTS as f32;
                    centre + radius * (angle.cos() * u + angle.sin() * v)
                };
                lines.extend((0..DISC_SEGMENTS).map(|k| LineSegment {
                    start: world(rim(k)),
                    end: world(rim(k + 1)),
                    color,
                    width_px: 1.5,
                }));
                let next = contacts[(i + 1) % contacts.len()];
                if contacts.len() > 2 || i == 0 {
                    lines.push(LineSegment {
                        start: world(*contact),
                        end: world(next),
                        color,
                        width_px: 1.0,
                    });
                }
                points.push(Point {
                    position: world(*contact),
                    color,
                    size_px: 6.0,
                });
            }
        }
    }
}

/// A colour for quality `t` (0 worst shown … 1 best): dark blue through teal to yellow (never
/// red, which marks forbidden faces, nor the plan's green).
pub fn quality_color(t: f32) -> Rgba {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let stops = [
        Vec3::new(0.20, 0.25, 0.85),
        Vec3::new(0.05, 0.75, 0.80),
        Vec3::new(1.00, 0.90, 0.10),
    ];
    let x = t * 2.0;
    let (a, b, s) = if x <= 1.0 {
        (stops[0], stops[1], x)
    } else {
        (stops[1], stops[2], x - 1.0)
    };
    let c = a.lerp(b, s);
    Rgba::rgb(c.x, c.y, c.z)
}

/// The best [`SHOWN_CANDIDATES`] candidates of `mesh` for `gripper` over all its modes, best
/// first, as the main thread finds them; `Err` with a note for the user when the mesh is not
/// searched (above [`MAX_CANDIDATE_FACES`] faces: the worker's job).
pub fn best_candidates(
    mesh: &TriangleMesh,
    gripper: GripperKey,
) -> Result<Vec<ShownCandidate>, String> {
    if mesh.face_count() > MAX_CANDIDATE_FACES {
        return Err(format!(
            "Candidates are shown for objects of up to {} faces — decimate this one ({}) to see \
             them.",
            crate::objects::thousands(MAX_CANDIDATE_FACES),
            crate::objects::thousands(mesh.face_count())
        ));
    }
    search_candidates(mesh, gripper)
}

/// [`best_candidates`] whatever the mesh's size (the worker's search).
pub fn search_candidates(
    mesh: &TriangleMesh,
    gripper: GripperKey,
) -> Result<Vec<ShownCandidate>, String> {
    let Some(gripper) = Gripper::builtin(gripper.name()) else {
        return Err("Unknown gripper.".to_owned());
    };
    let grasp_mesh = GraspMesh::new(mesh).map_err(|error| no_candidates(&error))?;
    let mut found = Vec::new();
    let mut first_error = None;
    for mode in 0..gripper.mode_count() {
        let fingers = gripper.spec().modes[mode].fingers.len();
        let options = GraspOptions {
            max_candidates: Some(SHOWN_CANDIDATES),
            ..GraspOptions::for_fingers(fingers)
        };
        let pad_radius_m = PadFootprint::for_mode(&gripper, mode).map_or(0.0, |p| p.radius_m);
        match find_candidates(&grasp_mesh, &gripper, mode, &options) {
            Ok(result) => found.extend(result.candidates.into_iter().map(|c| ShownCandidate {
                mode,
                faces: c.faces,
                contacts: c.contacts.iter().map(|p| p.to_array()).collect(),
                normals: c.normals.iter().map(|n| n.to_array()).collect(),
                quality: c.quality,
                pad_radius_m,
            })),
            Err(error) => first_error = Some(telling_error(first_error.take(), error)),
        }
    }
    if found.is_empty()
        && let Some(error) = first_error
    {
        return Err(no_candidates(&error));
    }
    found.sort_by(|a, b| b.quality.total_cmp(&a.quality));
    found.truncate(SHOWN_CANDIDATES);
    Ok(found)
}

/// The page's sentence for a search's error: "No candidates: …." (the core's own "no
/// candidates: " opening not repeated).
fn no_candidates(error: &GraspError) -> String {
    let text = error.to_string();
    let reason = text.strip_prefix("no candidates: ").unwrap_or(&text);
    format!("No candidates: {reason}.")
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexgrasp_core::shapes::BuiltinObject;

    fn no_clock() -> f64 {
        0.0
    }

    /// The page says "No candidates" once, with the core's reason after it.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn errors_say_no_candidates_once() {
        let error = GraspError::NoOpposedPair {
            spread_m: 0.091,
            tilt_deg: 75.0,
        };
        let text = no_candidates(&error);
        assert!(text.starts_with("No candidates: nowhere do"), "{text}");
        assert_eq!(text.matches("andidates").count(), 1, "{text}");
        assert!(text.ends_with("mode."), "{text}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_cube_shows_its_best_candidates_off_the_paint_and_recomputes_after_painting() {
        let mut mesh = BuiltinObject::Cube.mesh();
        let mut overlay = CandidateOverlay::default();
        let key = CandidateKey::new((0, 1), &mesh, GripperKey::TwoFingerAdaptive);
        assert!(!overlay.update(key, &mesh, no_clock), "unticked: nothing");
        assert!(overlay.shown().is_empty());
        overlay.set_enabled(true);
        assert!(overlay.update(key, &mesh, no_clock));
        let shown = overlay.shown().to_vec();
        assert!(!shown.is_empty() && shown.len() <= SHOWN_CANDIDATES);
        assert!(shown.windows(2).all(|w| w[0].quality >= w[1].quality));
        assert!(
            shown
                .iter()
                .all(|c| c.contacts.len() == 2 && c.pad_radius_m > 0.0)
        );
        assert!(!overlay.update(key, &mesh, no_clock), "same key: kept");

        // Paint every face the best candidate touches: it is not shown any more.
        for &face in &shown[0].faces {
            mesh.set_forbidden(face, true, Rgba::rgb(1.0, 1.0, 1.0));
        }
        let painted_key = CandidateKey::new((0, 1), &mesh, GripperKey::TwoFingerAdaptive);
        assert_ne!(painted_key, key);
        assert!(overlay.update(painted_key, &mesh, no_clock));
        for candidate in overlay.shown() {
            for face in &candidate.faces {
                assert!(
                    !mesh.forbidden()[*face],
                    "a shown contact on painted face {face}"
                );
            }
        }

        let (mut lines, mut points) = (Vec::new(), Vec::new());
        overlay.draw(
            Mat4::from_translation(Vec3::new(1.0, 0.0, 0.0)),
            &mut lines,
            &mut points,
        );
        assert_eq!(points.len(), 2 * overlay.shown().len());
        assert_eq!(lines.len(), overlay.shown().len() * (2 * DISC_SEGMENTS + 1));
        let first = DVec3::from_array(overlay.shown()[0].contacts[0]).as_vec3();
        assert!((points[0].position - (first + Vec3::X)).length() < 1e-5);
        overlay.set_enabled(false);
        assert!(overlay.shown().is_empty());
        lines.clear();
        overlay.draw(Mat4::IDENTITY, &mut lines, &mut points);
        assert!(lines.is_empty());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_big_object_is_left_to_the_worker_when_there_is_one() {
        let raw = flexgrasp_core::shapes::box_mesh(Vec3::splat(0.05), 14);
        let (mut mesh, _) = TriangleMesh::from_raw(raw).expect("box");
        assert!(mesh.face_count() > MAX_CANDIDATE_FACES);
        let key = CandidateKey::new((0, 1), &mesh, GripperKey::TwoFingerAdaptive);

        // Without a worker: a note to decimate, nothing to send.
        let mut alone = CandidateOverlay::default();
        alone.set_enabled(true);
        assert!(alone.update(key, &mesh, no_clock));
        assert!(alone.shown().is_empty() && alone.note().contains("decimate"));
        assert!(alone.take_request().is_none() && !alone.pending());

        // With one: a request (the mesh with its paint), a note meanwhile, the reply shown.
        let mut overlay = CandidateOverlay::default();
        overlay.set_enabled(true);
        overlay.set_background(true);
        assert!(overlay.update(key, &mesh, no_clock));
        assert!(overlay.pending() && overlay.note().contains("background"));
        let request = overlay.take_request().expect("a request");
        assert!(overlay.take_request().is_none(), "taken once");
        assert_eq!(request.mesh, MeshData::from_mesh(&mesh));
        assert_eq!(request.gripper, GripperKey::TwoFingerAdaptive);
        assert!(!overlay.update(key, &mesh, no_clock), "asked already");
        let found = search_candidates(&request.mesh.to_mesh().expect("mesh"), request.gripper);
        let expected = found.clone().expect("the box fits the gripper");
        assert!(!expected.is_empty());
        assert!(
            !overlay.accept(request.id.wrapping_add(1), found.clone(), 5.0),
            "another request's reply is dropped"
        );
        assert!(overlay.accept(request.id, found, 5.0));
        assert_eq!(overlay.shown(), &expected[..]);
        assert!(overlay.note().is_empty() && !overlay.pending());
        assert_eq!(overlay.compute_ms(), 5.0);

        // Painting asks again; a reply to the old request is dropped.
        mesh.set_forbidden(expected[0].faces[0], true, Rgba::rgb(1.0, 1.0, 1.0));
        let painted = CandidateKey::new((0, 1), &mesh, GripperKey::TwoFingerAdaptive);
        assert!(overlay.update(painted, &mesh, no_clock));
        let second = overlay.take_request().expect("asked again");
        assert_ne!(second.id, request.id);
        assert!(!overlay.accept(request.id, Ok(expected.clone()), 1.0));
        assert!(overlay.shown().is_empty() && overlay.pending());

        // The worker went away: the same key is asked for again.
        overlay.background_lost();
        assert!(!overlay.pending());
        assert!(overlay.update(painted, &mesh, no_clock));
        assert!(overlay.take_request().is_some_and(|r| r.id != second.id));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn three_fingers_give_triples_and_bad_meshes_give_notes() {
        let mesh = BuiltinObject::Cylinder.mesh();
        let shown =
            best_candidates(&mesh, GripperKey::ThreeFingerParallel).expect("the cylinder fits");
        assert!(!shown.is_empty());
        assert!(shown.iter().all(|c| c.contacts.len() == 3 && c.mode == 0));

        let mut red = mesh.clone();
        for face in 0..mesh.face_count() {
            red.set_forbidden(face, true, Rgba::rgb(1.0, 1.0, 1.0));
        }
        let note = best_candidates(&red, GripperKey::TwoFingerAdaptive).expect_err("all red");
        assert!(note.contains("forbidden"), "{note}");

        let empty = TriangleMesh::from_clean_parts(Vec::new(), Vec::new(), Vec::new(), Vec::new());
        assert!(best_candidates(&empty, GripperKey::TwoFingerAdaptive).is_err());
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_app_shows_candidates_when_ticked_and_follows_the_gripper() {
        let mut app = crate::App::new();
        assert_eq!(app.state().candidates_shown, 0);
        app.set_show_candidates(true);
        let pairs = app.state().candidates_shown;
        assert!(pairs > 0, "the cube has two-finger candidates");
        assert!(
            app.candidates()
                .shown()
                .iter()
                .all(|c| c.contacts.len() == 2)
        );
        app.set_gripper(GripperKey::ThreeFingerParallel);
        assert!(app.update_candidates(), "another gripper: computed again");
        let shown = app.candidates().shown();
        assert!(
            (shown.is_empty() && !app.candidates().note().is_empty())
                || shown.iter().all(|c| c.contacts.len() == 3),
            "three-jaw triples, or a note why there are none"
        );
        assert!(!app.update_candidates(), "nothing changed: kept");
        app.set_show_candidates(false);
        assert_eq!(app.state().candidates_shown, 0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn quality_colours_run_from_blue_to_yellow_and_survive_nan() {
        let worst = quality_color(0.0);
        let best = quality_color(1.0);
        assert!(worst.0[2] > worst.0[0] && best.0[0] > best.0[2]);
        assert_eq!(quality_color(f32::NAN), worst);
        assert_eq!(quality_color(7.0), best);
    }
}
