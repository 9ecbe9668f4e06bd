//! Grasp analysis (thesis 4.3 and 6.3): candidate grasps on a mesh for a gripper, their quality,
//! and the gripper frames that realise them.
//!
//! The analytical planner looks for faces a gripper's fingers can close on: pairs of faces with
//! opposite, parallel normals for two fingers ([`two_finger`]), triples for three
//! ([`three_finger`]); never a forbidden face, nor a forbidden face anywhere under a pad
//! ([`pads`]). Each candidate gets a force-closure test and the Ferrari–Canny epsilon
//! ([`quality`]); [`pose`] turns a candidate into TCP frames in the object frame. Everything is
//! in the mesh's own frame, in metres. Not here: inverse kinematics, collision checking against
//! the scene and path planning (the `planning` module and the task planner use these
//! candidates), nor the dataset planner.

pub mod pads;
pub mod pose;
pub mod quality;
pub mod three_finger;
pub mod two_finger;

use glam::DVec3;
use parry3d::shape::TriMesh;
use thiserror::Error;

use crate::bvh::{FlatBvh, NarrowAngle};
use crate::gripper::Gripper;
use crate::hash::FastHashMap;
use crate::mesh::TriangleMesh;
use crate::workers::{OneThread, Workers, map_pieces, one_piece};

pub use pose::{TcpPose, tcp_poses};
pub use quality::{Contact, FrictionModel, Quality, grasp_quality};

/// How candidates are ordered, best first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CandidateOrder {
    /// Largest Ferrari–Canny epsilon first (our default).
    #[default]
    Quality,
    /// The thesis's heap keys: for pairs the distance between the two face centres, shortest
    /// first; for triples the area of the contact triangle, largest first.
    Thesis,
}

/// How two-finger pairs are searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PairSearch {
    /// A ray from each face centre along its inward normal against the mesh's BVH:
    /// O(n log n).
    #[default]
    RayCast,
    /// Every face against every other (the thesis's O(n²) loop), with the same acceptance rules;
    /// for checking the fast path.
    Exhaustive,
}

/// Tolerances and switches of the candidate search. Lengths in metres, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspOptions {
    /// Largest angle between a contact's normal and the direction the gripper layout asks for
    /// (two fingers: between one normal and the other's opposite; three fingers: from 120°
    /// apart).
    pub angle_tolerance_rad: f64,
    /// Contact model for the quality.
    pub friction: FrictionModel,
    /// Ordering of the result.
    pub order: CandidateOrder,
    /// Pair search method.
    pub search: PairSearch,
    /// Drop candidates that are not force closure (default true).
    pub require_force_closure: bool,
    /// Reject candidates with a forbidden face under a pad, not only at the contact (default
    /// true).
    pub check_pads: bool,
    /// Room (m) kept between the object and the fully open fingers.
    pub clearance_m: f64,
    /// Plane orientations tried about each face's normal by the three-finger searches.
    pub plane_samples: usize,
    /// Keep at most this many candidates (the best ones; default
    /// [`DEFAULT_MAX_CANDIDATES`]); `None` scores and returns every candidate.
    pub max_candidates: Option<usize>,
}

/// Candidates kept by default: a planner tries the first few dozen (IK, then paths) before
/// giving up, and fewer are scored (the rest wait in the heap, [`SearchStats::unscored`]).
pub const DEFAULT_MAX_CANDIDATES: usize = 32;

impl GraspOptions {
    /// Defaults for two-finger grasps: 8° of parallelism (the built-in objects' facets are
    /// 11.25° apart, so a face on a 32-segment cylinder always finds its opposite).
    pub fn two_finger() -> Self {
        Self {
            angle_tolerance_rad: 8f64.to_radians(),
            friction: FrictionModel::default(),
            order: CandidateOrder::Quality,
            search: PairSearch::RayCast,
            require_force_closure: true,
            check_pads: true,
            clearance_m: 0.001,
            plane_samples: 4,
            max_candidates: Some(DEFAULT_MAX_CANDIDATES),
        }
    }

    /// Defaults for three-finger grasps: 16° (the sphere's 16 segments put faces 112.5° and
    /// 135° apart, never 120°).
    pub fn three_finger() -> Self {
        Self {
            angle_tolerance_rad: 16f64.to_radians(),
            ..Self::two_finger()
        }
    }

    /// The defaults for a mode with `fingers` fingers.
    pub fn for_fingers(fingers: usize) -> Self {
        if fingers >= 3 {
            Self::three_finger()
        } else {
            Self::two_finger()
        }
    }
}

/// What a candidate's contacts are for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CandidateLayout {
    /// Two opposed fingers: contact 0 for finger 0, contact 1 for finger 1 (the approach
    /// direction about the contact line is free).
    Pair,
    /// Three fingers closing radially towards one axis (the Festo-like parallel gripper).
    Radial {
        /// Where the contact normal lines meet (m), in the contacts' plane.
        centre: DVec3,
        /// The unit normal of the contacts' plane (the gripper approaches along ±this).
        axis: DVec3,
    },
    /// One finger against two side by side (the Robotiq grip): contact 0 for the lone finger,
    /// contacts 1 and 2 for the pair, which sit at ±`lateral` × offset from the lone finger's
    /// line.
    Opposed {
        /// Unit direction from contact 2's line to contact 1's, perpendicular to contact 0's
        /// normal.
        lateral: DVec3,
    },
}

/// A grasp candidate: the faces the fingers touch, in the mesh's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCandidate {
    /// Contact points (m), one per finger.
    pub contacts: Vec<DVec3>,
    /// The object's outward unit normals at the contacts.
    pub normals: Vec<DVec3>,
    /// The faces touched.
    pub faces: Vec<usize>,
    /// Opening (m) between the fingers at contact: the pair's separation; for triples the
    /// largest contact separation along the closing directions.
    pub width_m: f64,
    /// Ferrari–Canny epsilon (0 without force closure).
    pub quality: f64,
    /// Whether the contacts are force closure.
    pub force_closure: bool,
    /// The thesis's heap key: distance between the face centres (pairs) or contact-triangle
    /// area (triples, m²).
    pub thesis_key: f64,
    /// How the contacts map to the fingers.
    pub layout: CandidateLayout,
}

/// A search's rays for [`GraspMesh::cast_within`]: their angle, how many were cast and how many
/// found a face within the angle.
#[derive(Debug, Clone)]
pub(crate) struct CastChoice {
    angle: NarrowAngle,
    /// The angle's cosine, unwidened (for counting kept hits).
    cos: f32,
    rays: u32,
    kept: u32,
    /// The casts' traversal stack, kept from cast to cast.
    stack: Vec<(u32, f32)>,
}

impl CastChoice {
    /// Rays cast narrowly before the counts decide.
    const WARM_UP: u32 = 16;

    /// For rays that keep a face within `angle_rad` of their direction.
    pub(crate) fn new(angle_rad: f32) -> Self {
        Self {
            angle: NarrowAngle::new(angle_rad),
            cos: angle_rad.cos(),
            rays: 0,
            kept: 0,
            stack: Vec::new(),
        }
    }
}

/// Why candidates were dropped during a search (for error messages and reports).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SearchStats {
    /// Faces of the mesh.
    pub faces: usize,
    /// Faces that are not forbidden.
    pub allowed_faces: usize,
    /// Groups of faces whose normals matched the gripper layout.
    pub matched: usize,
    /// Of those, rejected because wider than the opening.
    pub too_wide: usize,
    /// The smallest width (m) among those too wide.
    pub narrowest_too_wide_m: f64,
    /// Rejected because narrower than the fully closed fingers.
    pub too_narrow: usize,
    /// Rejected because a contact face is forbidden.
    pub forbidden_contact: usize,
    /// Rejected because a forbidden face lies under a pad.
    pub forbidden_pad: usize,
    /// Rejected because something else of the object is in a finger's way.
    pub blocked: usize,
    /// Rejected for lack of force closure (among those scored).
    pub not_force_closure: usize,
    /// Candidates passing the geometric tests but never scored, because `max_candidates`
    /// better ones were found first.
    pub unscored: usize,
    /// Candidates passing the geometric tests (fit, allowed, unblocked), before scoring.
    pub geometric: usize,
    /// Kept (returned).
    pub kept: usize,
}

/// The outcome of a search: candidates, best first, and what was dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidates {
    /// The candidates, best first (see [`CandidateOrder`]).
    pub candidates: Vec<GraspCandidate>,
    /// Counts of the search.
    pub stats: SearchStats,
}

/// Why no grasp candidates were found, or the search could not run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GraspError {
    /// The mesh has no faces or cannot be put in a BVH.
    #[error("the mesh cannot be used for grasp search: {0}")]
    BadMesh(String),
    /// The gripper has no such mode.
    #[error("the gripper has no mode {mode} (it has {modes})")]
    NoSuchMode {
        /// The mode asked for.
        mode: usize,
        /// How many there are.
        modes: usize,
    },
    /// Every face is forbidden.
    #[error("no candidates: all {faces} faces of the mesh are forbidden")]
    AllFacesForbidden {
        /// Faces of the mesh.
        faces: usize,
    },
    /// No faces with normals matching the gripper's layout.
    #[error(
        "no candidates: no faces with normals {layout} within {tolerance_deg:.1}° (try a larger angle tolerance)"
    )]
    NoMatchingFaces {
        /// The layout asked for, in words.
        layout: &'static str,
        /// The tolerance used (degrees).
        tolerance_deg: f64,
    },
    /// The opposed layout (one finger against two side by side) found no place where the two
    /// fingers' lines meet the object facing the lone finger.
    #[error(
        "no candidates: nowhere do the two side-by-side fingers ({spread_m:.4} m apart) meet the object facing the lone finger (within {tilt_deg:.0}°); an object narrower than that needs the gripper's pinch mode"
    )]
    NoOpposedPair {
        /// The distance between the two side-by-side fingers' lines (m).
        spread_m: f64,
        /// The largest tilt of a contact normal from a finger's push (degrees).
        tilt_deg: f64,
    },
    /// All matching faces are farther apart than the fingers open.
    #[error(
        "no candidates: the object is wider than the gripper's opening: the narrowest of {matched} opposed face groups is {narrowest_m:.4} m across, the opening is {opening_m:.4} m"
    )]
    WiderThanOpening {
        /// Matching groups found.
        matched: usize,
        /// The narrowest width among them (m).
        narrowest_m: f64,
        /// The usable opening (m).
        opening_m: f64,
    },
    /// Every candidate that fits touches a forbidden face.
    #[error(
        "no candidates: all {fitting} candidates that fit the gripper touch forbidden faces ({contact} at a contact face, {pad} under a pad)"
    )]
    AllForbidden {
        /// Candidates fitting the opening.
        fitting: usize,
        /// With a forbidden contact face.
        contact: usize,
        /// With a forbidden face under a pad.
        pad: usize,
    },
    /// All matching faces are nearer together than the fully closed fingers reach.
    #[error(
        "no candidates: all {matched} matching face groups are narrower than the fully closed fingers reach"
    )]
    NarrowerThanClosed {
        /// Matching groups found.
        matched: usize,
    },
    /// Every candidate that fits and avoids forbidden faces has another part of the object in a
    /// finger's way.
    #[error(
        "no candidates: for each of the {blocked} candidates that fit and avoid forbidden faces, another part of the object is in a finger's way"
    )]
    AllBlocked {
        /// Candidates blocked.
        blocked: usize,
    },
    /// Candidates fit and avoid forbidden faces but none is force closure.
    #[error(
        "no candidates: none of {fitting} allowed candidates is force closure with friction {friction} ({blocked} more blocked by the object itself)"
    )]
    NoForceClosure {
        /// Candidates that fit and avoid forbidden faces.
        fitting: usize,
        /// The friction coefficient used.
        friction: f64,
        /// Candidates where the object is in a finger's way.
        blocked: usize,
    },
}

/// A mesh prepared for grasp search: its BVH, centre and size (build once, search many times).
#[derive(Clone)]
pub struct GraspMesh<'a> {
    mesh: &'a TriangleMesh,
    /// The parry3d mesh, built on first use ([`GraspMesh::trimesh`]): the search itself does not
    /// need it (its BVH build was most of the time of a 100k-face search).
    trimesh: std::sync::OnceLock<TriMesh>,
    bvh: FlatBvh,
    /// The forbidden faces alone, for the pad check (`None` when there are none).
    forbidden_bvh: Option<FlatBvh>,
    centre: DVec3,
    radius_m: f64,
    /// Whether any face is forbidden (the pad check is skipped otherwise; counting them per
    /// contact was O(n) each).
    any_forbidden: bool,
    /// Who runs the build's and the searches' pieces ([`GraspMesh::with_workers`]).
    workers: &'a dyn Workers,
}

impl std::fmt::Debug for GraspMesh<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GraspMesh")
            .field("faces", &self.mesh.face_count())
            .field("centre", &self.centre)
            .field("radius_m", &self.radius_m)
            .field("threads", &self.workers.threads())
            .finish()
    }
}

impl<'a> GraspMesh<'a> {
    /// Prepares `mesh` (face indices in results are `mesh`'s), on this thread alone.
    pub fn new(mesh: &'a TriangleMesh) -> Result<Self, GraspError> {
        Self::with_workers(mesh, &OneThread)
    }

    /// [`GraspMesh::new`] with its hierarchy built, and the searches on it run, by `workers`
    /// (the CLI's threads): the same results as on one thread, bit for bit.
    pub fn with_workers(
        mesh: &'a TriangleMesh,
        workers: &'a dyn Workers,
    ) -> Result<Self, GraspError> {
        if mesh.face_count() == 0 {
            return Err(GraspError::BadMesh("no faces".into()));
        }
        let forbidden: Vec<u32> = (0..mesh.face_count() as u32)
            .filter(|&face| mesh.forbidden().get(face as usize).copied().unwrap_or(true))
            .collect();
        let centre = object_centre(mesh);
        // The largest squared distance, then its root (the same value: the root is monotone).
        let radius_m = mesh
            .positions()
            .iter()
            .map(|p| p.as_dvec3().distance_squared(centre))
            .fold(0.0, f64::max)
            .sqrt();
        Ok(Self {
            mesh,
            trimesh: std::sync::OnceLock::new(),
            bvh: FlatBvh::with_normal_cones(mesh, workers),
            any_forbidden: !forbidden.is_empty(),
            forbidden_bvh: (!forbidden.is_empty())
                .then(|| FlatBvh::over_faces(mesh, forbidden, workers)),
            centre,
            radius_m,
            workers,
        })
    }

    /// Who runs its searches' pieces.
    pub fn workers(&self) -> &'a dyn Workers {
        self.workers
    }

    /// The mesh.
    pub fn mesh(&self) -> &'a TriangleMesh {
        self.mesh
    }

    /// The centre torques are taken about: the volume centroid of a closed mesh, else the
    /// area-weighted centroid of its faces.
    pub fn centre(&self) -> DVec3 {
        self.centre
    }

    /// The characteristic length of the quality metric: the largest distance (m) from
    /// [`centre`](Self::centre) to a vertex.
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// The parry3d mesh (with its BVH) of the object, built on the first call.
    pub fn trimesh(&self) -> &TriMesh {
        self.trimesh.get_or_init(|| {
            match TriMesh::new(
                self.mesh.positions().to_vec(),
                self.mesh.triangles().to_vec(),
            ) {
                Ok(trimesh) => trimesh,
                // `TriMesh::new` without flags fails only on an empty index buffer, which
                // `GraspMesh::new` rejects.
                Err(error) => unreachable!("GraspMesh has faces: {error}"),
            }
        })
    }

    /// The hierarchy of the forbidden faces (`None` when there are none).
    pub(crate) fn forbidden_bvh(&self) -> Option<&FlatBvh> {
        self.forbidden_bvh.as_ref()
    }

    /// The flat BVH the search's rays use.
    pub(crate) fn bvh(&self) -> &FlatBvh {
        &self.bvh
    }

    /// The first back face the ray `origin + t direction` leaves the object through (from the
    /// surface: `from_surface`), (face, t), whenever that face's normal is within `choice`'s
    /// angle of `direction`; otherwise that hit or `None`. `choice` picks the cast: the narrow one
    /// ([`FlatBvh::cast_within_using`]) while fewer than half of the
    /// rays cast so far found a face within the angle (then it skips most of the tree), the
    /// plain nearest-back-face cast once most do (then the narrow pass would only be repeated).
    /// Either gives the same kept hits.
    pub(crate) fn cast_within(
        &self,
        choice: &mut CastChoice,
        origin: glam::Vec3,
        direction: glam::Vec3,
        from_surface: bool,
    ) -> Option<(usize, f32)> {
        let narrow = choice.rays < CastChoice::WARM_UP || 2 * choice.kept < choice.rays;
        let culling = if from_surface {
            crate::bvh::Culling::OnlyBackFacesFromSurface
        } else {
            crate::bvh::Culling::OnlyBackFaces
        };
        let stack = &mut choice.stack;
        let hit = if narrow {
            self.bvh
                .cast_within_using(stack, origin, direction, choice.angle, culling)
        } else {
            self.bvh
                .cast_using(stack, origin, direction, f32::MAX, culling)
        };
        choice.rays += 1;
        if let Some((face, _)) = hit
            && self.mesh.normals()[face].dot(direction) >= choice.cos * direction.length()
        {
            choice.kept += 1;
        }
        hit
    }

    /// Quality of `contacts` on this object.
    pub fn quality(&self, contacts: &[Contact], friction: &FrictionModel) -> Quality {
        grasp_quality(contacts, friction, self.centre, self.radius_m)
    }

    pub(crate) fn normal(&self, face: usize) -> DVec3 {
        self.mesh.normals()[face].as_dvec3()
    }

    pub(crate) fn centroid(&self, face: usize) -> DVec3 {
        self.mesh.centroids()[face].as_dvec3()
    }

    /// Whether any face of the mesh is forbidden.
    pub fn any_forbidden(&self) -> bool {
        self.any_forbidden
    }

    pub(crate) fn forbidden(&self, face: usize) -> bool {
        self.mesh.forbidden().get(face).copied().unwrap_or(true)
    }
}

/// Volume centroid (divergence theorem over the faces) when the mesh encloses a volume, else the
/// area-weighted face centroid.
fn object_centre(mesh: &TriangleMesh) -> DVec3 {
    let mut volume = 0.0;
    let mut moment = DVec3::ZERO;
    for face in 0..mesh.face_count() {
        let [a, b, c] = mesh.face_vertices(face).map(|v| v.as_dvec3());
        let v = a.dot(b.cross(c)) / 6.0;
        volume += v;
        moment += v * (a + b + c) / 4.0;
    }
    let (min, max) = mesh.bounds();
    let size = (max - min).as_dvec3().length().max(1e-12);
    if volume.abs() > 1e-6 * size * size * size {
        return moment / volume;
    }
    // An open mesh (or a flat one): the faces' area-weighted centroid.
    let mut area = 0.0;
    let mut area_moment = DVec3::ZERO;
    for (centroid, &s) in mesh.centroids().iter().zip(mesh.areas()) {
        let s = f64::from(s);
        area += s;
        area_moment += s * centroid.as_dvec3();
    }
    if area > 0.0 {
        area_moment / area
    } else {
        ((min + max) * 0.5).as_dvec3()
    }
}

/// Candidates for `mode` of `gripper` on `mesh`: pairs for a two-finger mode, triples for three
/// fingers (radial or opposed layout, from the fingers' closing directions). An empty result is
/// an error saying why ([`GraspError`]).
pub fn find_candidates(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<Candidates, GraspError> {
    let fingers = mode_fingers(gripper, mode)?;
    if fingers == 2 {
        two_finger::candidates(mesh, gripper, mode, options)
    } else {
        three_finger::candidates(mesh, gripper, mode, options)
    }
}

/// How many fingers `mode` of `gripper` has.
fn mode_fingers(gripper: &Gripper, mode: usize) -> Result<usize, GraspError> {
    Ok(gripper
        .spec()
        .modes
        .get(mode)
        .ok_or(GraspError::NoSuchMode {
            mode,
            modes: gripper.mode_count(),
        })?
        .fingers
        .len())
}

/// The geometric candidates of `mode` of `gripper` on `mesh`, unscored (quality 0) and unsorted,
/// for a caller that ranks them itself ([`LazyRanking`]); an empty search is the error
/// [`find_candidates`] gives for it.
pub fn geometric_candidates(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<Vec<GraspCandidate>, GraspError> {
    let fingers = mode_fingers(gripper, mode)?;
    Ok(if fingers == 2 {
        two_finger::geometric(mesh, gripper, mode, options)?.0
    } else {
        three_finger::geometric(mesh, gripper, mode, options)?.0
    })
}

/// How far a pending candidate's key is computed: a coarse upper bound of its epsilon, a refined
/// one, or epsilon itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    Coarse,
    Refined,
    Exact,
}

/// A candidate waiting in a lazy heap: its key (an upper bound of epsilon until `Exact`), and
/// its place in the tie order.
#[derive(Debug, Clone, Copy)]
struct Pending {
    key: f64,
    level: Level,
    tie: usize,
    index: usize,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    /// Larger key first; at equal keys the more exact ones, then the earlier in the tie order.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.key
            .total_cmp(&other.key)
            .then(self.level.cmp(&other.level))
            .then_with(|| other.tie.cmp(&self.tie))
    }
}

/// Added to the bounds so that the joggle of the exact hull (1e-7 of the wrenches' scale) never
/// puts an exact epsilon above its bound.
const BOUND_MARGIN: f64 = 1e-6;

/// Where a candidate of a [`LazyRanking`] stands.
#[derive(Debug, Clone, Copy)]
enum Standing {
    /// Waiting with a bound (or scored: `Level::Exact`).
    Waiting { key: f64, level: Level },
    /// Dropped for lack of force closure.
    Rejected,
}

/// Candidates ranked by quality lazily, for a consumer that takes them best first, from all of
/// them or from subsets of its choosing (the task planner: those with a TCP pose in one approach
/// class).
///
/// The 6-D hull behind epsilon costs tens of microseconds, so candidates are scored only when
/// their turn may have come, as the thesis pops its heap. Pairs whose contact line leaves a
/// friction cone are dropped first by the closed-form test
/// ([`quality::pair_may_be_force_closure`]). Each candidate holds an upper bound of its epsilon:
/// first a coarse one (for a pair [`quality::pair_epsilon_upper_bound`]; for a triple the wrench
/// space's extent along the 12 coordinate directions and the torques about the contact
/// normals, and for radial triples twists about lines through the grasp's centre and forces
/// along its axis: [`bound_axes`]), refined when it reaches the top of a heap (a climb of the
/// polar polytope towards its farthest vertex, [`quality::polar_ascent_bound`], often exact;
/// skipped for a triple whose congruent class is scored already), and scored exactly (a pair by
/// its closed form) only when the refined bound reaches the top. What a candidate's bound or
/// score is, once known, serves every later heap. Congruent triples (a symmetric object's) share one exact score and one
/// bound, see [`Congruent`].
///
/// Ties (equal epsilons) go by the candidates' groups (the gripper mode, say), then their faces.
/// Made `eager`, every candidate is scored at once, without bounds (when all of them will be
/// taken, the bounds would only add).
pub struct LazyRanking<'a, 'm> {
    mesh: &'a GraspMesh<'m>,
    friction: FrictionModel,
    cones: quality::ConeEdges,
    require_force_closure: bool,
    candidates: Vec<GraspCandidate>,
    standings: Vec<Standing>,
    ties: Vec<usize>,
    /// Each triple's congruence shape, computed once: when first asked for, or for all at once
    /// when the coarse bounds come in pieces.
    shapes: Vec<ShapeCell>,
    scores: Congruent<Quality>,
    coarse_bounds: Congruent<f64>,
    refined_bounds: Congruent<f64>,
    not_force_closure: usize,
}

/// How a candidate enters a [`LazyRanking`]: rejected by the pair test, with a pair's cheap
/// bound (`None`: scored at once), or to be bounded (or scored, when eager) in order.
#[derive(Debug, Clone, Copy, Default)]
enum Opening {
    NotForceClosure,
    Pair(Option<f64>),
    #[default]
    InOrder,
}

/// Candidates whose opening tests are run per piece of work at least.
#[cfg(not(test))]
const BOUNDS_PER_PIECE: usize = 512;
/// Smaller in tests, so that their few hundred are split as many are.
#[cfg(test)]
const BOUNDS_PER_PIECE: usize = 32;

/// A heap of a [`LazyRanking`]'s candidates (all of them or a subset), taken best first with
/// [`LazyRanking::next`].
#[derive(Debug, Default)]
pub struct RankedHeap {
    heap: std::collections::BinaryHeap<Pending>,
}

impl<'a, 'm> LazyRanking<'a, 'm> {
    /// Ranks `candidates` (each with its group) on `mesh`.
    pub fn new(
        mesh: &'a GraspMesh<'m>,
        candidates: Vec<(usize, GraspCandidate)>,
        friction: FrictionModel,
        require_force_closure: bool,
        eager: bool,
    ) -> Self {
        let mut order: Vec<usize> = (0..candidates.len()).collect();
        order.sort_by(|&a, &b| {
            (candidates[a].0, &candidates[a].1.faces)
                .cmp(&(candidates[b].0, &candidates[b].1.faces))
        });
        let mut ties = vec![0; candidates.len()];
        for (tie, &index) in order.iter().enumerate() {
            ties[index] = tie;
        }
        let count = candidates.len();
        let mut ranking = Self {
            mesh,
            friction,
            cones: quality::ConeEdges::new(&friction),
            require_force_closure,
            candidates: candidates.into_iter().map(|(_, c)| c).collect(),
            standings: vec![Standing::Rejected; count],
            ties,
            shapes: (0..count).map(|_| Default::default()).collect(),
            scores: Congruent::default(),
            coarse_bounds: Congruent::default(),
            refined_bounds: Congruent::default(),
            not_force_closure: 0,
        };
        // The pairs' force-closure tests and cheap bounds, in pieces (by the mesh's workers,
        // possibly at once).
        let sides = quality::ConeSides::new(&ranking.friction);
        let friction = ranking.friction;
        let workers = mesh.workers();
        let openings = map_pieces(
            workers,
            &ranking.candidates,
            BOUNDS_PER_PIECE,
            &|candidate: &GraspCandidate| {
                if !pair_may_be_force_closure(candidate, &friction, &sides) {
                    Opening::NotForceClosure
                } else if !eager && candidate.contacts.len() == 2 {
                    Opening::Pair(pair_bound(mesh, candidate, &friction).map(|b| b + BOUND_MARGIN))
                } else {
                    Opening::InOrder
                }
            },
        );
        // The triples' coarse bounds, shared by congruent triples (the first one's): computed in
        // order below in one piece; in pieces, the shapes are computed at once first, then the
        // first triple of each class is found in order, and only those are bounded, at once.
        let mut own_bounds = Vec::new();
        if !eager
            && !one_piece(workers, count, BOUNDS_PER_PIECE)
            && openings.iter().any(|o| matches!(o, Opening::InOrder))
        {
            let shapes = map_pieces(workers, &ranking.candidates, BOUNDS_PER_PIECE, &|c| {
                TripleShape::of_candidate(mesh, c).map(Box::new)
            });
            ranking.shapes = shapes.into_iter().map(std::cell::OnceCell::from).collect();
            let mut classes: Congruent<()> = Congruent::default();
            let firsts: Vec<usize> = (0..count)
                .filter(|&index| {
                    matches!(openings[index], Opening::InOrder)
                        && !classes.get_or_insert_with(ranking.shape(index), || ()).1
                })
                .collect();
            let cones = &ranking.cones;
            let candidates = &ranking.candidates;
            let bounds = map_pieces(workers, &firsts, BOUNDS_PER_PIECE, &|&index| {
                coarse_bound(mesh, &candidates[index], cones)
            });
            own_bounds = vec![f64::NAN; count];
            for (index, bound) in firsts.into_iter().zip(bounds) {
                own_bounds[index] = bound;
            }
        }
        for (index, opening) in openings.into_iter().enumerate() {
            let bound = match opening {
                Opening::NotForceClosure => {
                    let candidate = &mut ranking.candidates[index];
                    candidate.quality = 0.0;
                    candidate.force_closure = false;
                    ranking.standings[index] = if require_force_closure {
                        ranking.not_force_closure += 1;
                        Standing::Rejected
                    } else {
                        Standing::Waiting {
                            key: 0.0,
                            level: Level::Exact,
                        }
                    };
                    continue;
                }
                Opening::Pair(bound) => bound,
                Opening::InOrder if eager => None,
                Opening::InOrder if own_bounds.is_empty() => {
                    Some(ranking.bound(index, Level::Coarse))
                }
                Opening::InOrder => Some(shared(
                    &mut ranking.coarse_bounds,
                    &ranking.shapes[index],
                    mesh,
                    &ranking.candidates[index],
                    || own_bounds[index],
                )),
            };
            ranking.standings[index] = match bound {
                Some(key) => Standing::Waiting {
                    key,
                    level: Level::Coarse,
                },
                None => ranking.score(index),
            };
        }
        ranking
    }

    /// Candidate `index`.
    pub fn candidate(&self, index: usize) -> &GraspCandidate {
        &self.candidates[index]
    }

    /// How many were dropped for lack of force closure so far.
    pub fn not_force_closure(&self) -> usize {
        self.not_force_closure
    }

    /// How many wait unscored (with a bound).
    pub fn unscored(&self) -> usize {
        self.standings
            .iter()
            .filter(|s| matches!(s, Standing::Waiting { level, .. } if *level != Level::Exact))
            .count()
    }

    /// Whether candidate `index` is still in (not dropped for lack of force closure so far).
    pub fn kept(&self, index: usize) -> bool {
        matches!(self.standings.get(index), Some(Standing::Waiting { .. }))
    }

    /// How many are scored and kept (force closure, or not required).
    pub fn scored(&self) -> usize {
        self.standings
            .iter()
            .filter(|s| matches!(s, Standing::Waiting { level, .. } if *level == Level::Exact))
            .count()
    }

    /// A heap of candidates `members` (those not dropped; each member once, or it is taken as
    /// many times).
    pub fn heap_of(&self, members: impl IntoIterator<Item = usize>) -> RankedHeap {
        let heap = members
            .into_iter()
            .filter_map(|index| match self.standings.get(index)? {
                Standing::Waiting { key, level } => Some(Pending {
                    key: *key,
                    level: *level,
                    tie: self.ties[index],
                    index,
                }),
                Standing::Rejected => None,
            })
            .collect();
        RankedHeap { heap }
    }

    /// The best candidate left in `heap` (scored), or `None` when it is empty; candidates found
    /// without force closure on the way are dropped (when it is required).
    pub fn next(&mut self, heap: &mut RankedHeap) -> Option<usize> {
        loop {
            let mut top = heap.heap.pop()?;
            // Another heap may have moved this candidate on since it was pushed.
            match self.standings[top.index] {
                Standing::Rejected => continue,
                Standing::Waiting { key, level } if level > top.level => {
                    top.key = key;
                    top.level = level;
                    heap.heap.push(top);
                    continue;
                }
                Standing::Waiting { .. } => {}
            }
            let index = top.index;
            let standing = match top.level {
                Level::Exact => return Some(index),
                Level::Coarse if !self.known(index) => Standing::Waiting {
                    key: top.key.min(self.bound(index, Level::Refined)),
                    level: Level::Refined,
                },
                Level::Coarse | Level::Refined => self.score(index),
            };
            self.standings[index] = standing;
            if let Standing::Waiting { key, level } = standing {
                top.key = key;
                top.level = level;
                heap.heap.push(top);
            }
        }
    }

    /// Scores every candidate not scored yet.
    pub fn score_all(&mut self) {
        for index in 0..self.candidates.len() {
            if let Standing::Waiting { level, .. } = self.standings[index]
                && level != Level::Exact
            {
                self.standings[index] = self.score(index);
            }
        }
    }

    /// The congruence shape of candidate `index` (triples only).
    fn shape(&self, index: usize) -> Option<&TripleShape> {
        TripleShape::cached(&self.shapes[index], self.mesh, &self.candidates[index])
    }

    /// Whether a congruent candidate has been scored already (then scoring costs nothing).
    fn known(&self, index: usize) -> bool {
        self.shape(index)
            .is_some_and(|s| self.scores.get(s).is_some())
    }

    /// A bound of candidate `index`'s epsilon at `level` (coarse or refined), shared with the
    /// congruent triples: a congruent triple's bound, with one more margin for the difference
    /// the tolerance allows, bounds this one's epsilon too.
    fn bound(&mut self, index: usize, level: Level) -> f64 {
        let (mesh, cones, friction) = (self.mesh, &self.cones, &self.friction);
        let candidate = &self.candidates[index];
        let cache = match level {
            Level::Refined => &mut self.refined_bounds,
            _ => &mut self.coarse_bounds,
        };
        shared(
            cache,
            &self.shapes[index],
            mesh,
            candidate,
            || match level {
                Level::Refined => refined_bound(mesh, candidate, cones, friction),
                _ => coarse_bound(mesh, candidate, cones),
            },
        )
    }

    /// Scores candidate `index` (or takes a congruent one's score) and says where it stands.
    fn score(&mut self, index: usize) -> Standing {
        let candidate = &self.candidates[index];
        let shape = TripleShape::cached(&self.shapes[index], self.mesh, candidate);
        let (quality, _) = self.scores.get_or_insert_with(shape, || {
            self.mesh.quality(&contacts_of(candidate), &self.friction)
        });
        let candidate = &mut self.candidates[index];
        candidate.quality = quality.epsilon;
        candidate.force_closure = quality.force_closure;
        if quality.force_closure || !self.require_force_closure {
            Standing::Waiting {
                key: quality.epsilon,
                level: Level::Exact,
            }
        } else {
            self.not_force_closure += 1;
            Standing::Rejected
        }
    }
}

/// A candidate's bound shared through `cache`: a congruent triple's, with one more margin for
/// the difference the tolerance allows, or else `own()` (stored with its margin).
fn shared(
    cache: &mut Congruent<f64>,
    shape: &ShapeCell,
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    own: impl FnOnce() -> f64,
) -> f64 {
    let shape = TripleShape::cached(shape, mesh, candidate);
    let (value, known) = cache.get_or_insert_with(shape, || own() + BOUND_MARGIN);
    if known { value + BOUND_MARGIN } else { value }
}

/// Scores geometric candidates (force closure, epsilon) and orders them best first, keeping at
/// most `options.max_candidates`: by quality lazily ([`LazyRanking`]: only as many are scored as
/// it takes to fill `max_candidates`, the rest are counted in [`SearchStats::unscored`]; with no
/// limit every candidate is scored at once), or in the thesis's key order, scoring them in that
/// order.
pub(crate) fn rank(
    mesh: &GraspMesh<'_>,
    candidates: Vec<GraspCandidate>,
    options: &GraspOptions,
    stats: &mut SearchStats,
) -> Vec<GraspCandidate> {
    let limit = options.max_candidates.unwrap_or(usize::MAX);
    let out: Vec<usize>;
    let candidates = match options.order {
        CandidateOrder::Quality => {
            let count = candidates.len();
            let mut ranking = LazyRanking::new(
                mesh,
                candidates.into_iter().map(|c| (0, c)).collect(),
                options.friction,
                options.require_force_closure,
                options.max_candidates.is_none(),
            );
            let mut heap = ranking.heap_of(0..count);
            let mut best = Vec::new();
            while best.len() < limit {
                let Some(index) = ranking.next(&mut heap) else {
                    break;
                };
                best.push(index);
            }
            stats.not_force_closure += ranking.not_force_closure();
            stats.unscored = ranking.unscored();
            out = best;
            ranking.candidates
        }
        CandidateOrder::Thesis => {
            let mut candidates = candidates;
            let mut order: Vec<usize> = (0..candidates.len()).collect();
            let key = |c: &GraspCandidate| match c.layout {
                CandidateLayout::Pair => c.thesis_key,
                _ => -c.thesis_key,
            };
            order.sort_by(|&a, &b| {
                key(&candidates[a])
                    .total_cmp(&key(&candidates[b]))
                    .then_with(|| candidates[a].faces.cmp(&candidates[b].faces))
            });
            // Congruent triples share one score here too.
            let mut scores: Congruent<Quality> = Congruent::default();
            let mut best = Vec::new();
            let mut scored = 0;
            for &index in &order {
                if best.len() >= limit {
                    break;
                }
                scored += 1;
                let candidate = &mut candidates[index];
                let shape = TripleShape::of_candidate(mesh, candidate);
                let (quality, _) = scores.get_or_insert_with(shape.as_ref(), || {
                    mesh.quality(&contacts_of(candidate), &options.friction)
                });
                candidate.quality = quality.epsilon;
                candidate.force_closure = quality.force_closure;
                if quality.force_closure || !options.require_force_closure {
                    best.push(index);
                } else {
                    stats.not_force_closure += 1;
                }
            }
            stats.unscored = order.len() - scored;
            out = best;
            candidates
        }
    };
    stats.kept = out.len();
    let mut slots: Vec<Option<GraspCandidate>> = candidates.into_iter().map(Some).collect();
    out.into_iter()
        .filter_map(|index| slots.get_mut(index).and_then(Option::take))
        .collect()
}

/// A candidate's [`TripleShape`], computed once (boxed: most candidates of a two-finger ranking
/// have none, and a shape is a few hundred bytes).
type ShapeCell = std::cell::OnceCell<Option<Box<TripleShape>>>;

/// What determines a triple's primitive wrenches up to a rotation or reflection about the
/// object's centre: the Gram matrix of the contacts' arms (divided by the characteristic length)
/// and normals, and each contact's cone-frame choice ([`quality::cone_frame_choice`]).
/// Orthogonal maps carry such wrenches isometrically, so congruent triples have the same
/// epsilon but for the hull's joggle (1e-7 of the scale).
#[derive(Clone)]
struct TripleShape {
    gram: [f64; 21],
    /// The cell of [`Congruent`] it is filed in (computed once: each lookup needs it).
    cell: Cell,
}

/// Epsilons of triples already scored, by [`TripleShape`]: a triple within
/// [`CONGRUENCE_TOLERANCE`] (every Gram entry) of a scored one with the same frame choices gets
/// its score. Shapes are filed in cells of [`CONGRUENCE_CELL`] (far above the f32 rounding of the
/// mesh's centroids and normals, ~1e-7, which breaks a symmetric mesh's exact congruence); two
/// congruent triples in neighbouring cells merely both get scored.
struct Congruent<T> {
    cells: FastHashMap<Cell, Vec<([f64; 21], T)>>,
}

impl<T> Default for Congruent<T> {
    fn default() -> Self {
        Self {
            cells: FastHashMap::default(),
        }
    }
}

/// A cell of [`Congruent`]: the Gram entries in units of [`CONGRUENCE_CELL`] (rounded
/// down) and the frame choices.
type Cell = ([i64; 21], [u8; 3]);

/// The largest difference of Gram entries (of order 1) between triples sharing a score: the
/// epsilons then differ by about as much, below [`BOUND_MARGIN`].
const CONGRUENCE_TOLERANCE: f64 = 1e-6;

/// The cell size of [`Congruent`].
const CONGRUENCE_CELL: f64 = 1e-4;

impl TripleShape {
    /// The shape of three contacts (`None` for pairs, more contacts, or non-finite input).
    fn of(mesh: &GraspMesh<'_>, contacts: &[Contact]) -> Option<TripleShape> {
        let [a, b, c] = contacts else { return None };
        let scale = if mesh.radius_m > 0.0 {
            1.0 / mesh.radius_m
        } else {
            1.0
        };
        let vectors = [
            (a.point - mesh.centre) * scale,
            (b.point - mesh.centre) * scale,
            (c.point - mesh.centre) * scale,
            a.outward_normal,
            b.outward_normal,
            c.outward_normal,
        ];
        let mut gram = [0.0; 21];
        let mut k = 0;
        for (i, u) in vectors.iter().enumerate() {
            for v in &vectors[i..] {
                let value = u.dot(*v);
                if !(value.is_finite() && value.abs() < 1e12) {
                    return None;
                }
                gram[k] = value;
                k += 1;
            }
        }
        let choices: [u8; 3] = std::array::from_fn(|i| {
            let inward = -contacts[i].outward_normal.normalize_or_zero();
            quality::cone_frame_choice(contacts, i, inward).map_or(0, |step| step as u8)
        });
        Some(TripleShape {
            gram,
            cell: Self::cell(&gram, choices),
        })
    }

    /// The shape of a candidate (`None` unless it is a triple).
    fn of_candidate(mesh: &GraspMesh<'_>, candidate: &GraspCandidate) -> Option<TripleShape> {
        (candidate.contacts.len() == 3).then(|| TripleShape::of(mesh, &contacts_of(candidate)))?
    }

    /// [`TripleShape::of_candidate`], computed once into `cell`.
    fn cached<'c>(
        cell: &'c ShapeCell,
        mesh: &GraspMesh<'_>,
        candidate: &GraspCandidate,
    ) -> Option<&'c TripleShape> {
        cell.get_or_init(|| TripleShape::of_candidate(mesh, candidate).map(Box::new))
            .as_deref()
    }

    /// The cell of Gram entries `gram` with the frame choices `choices`.
    fn cell(gram: &[f64; 21], choices: [u8; 3]) -> Cell {
        // Finite and below 1e12 (`of`), so below 1e16 cells: the truncating cast is exact and
        // one step up for a negative fraction gives the floor (without a libm call).
        let floor = |x: f64| {
            let truncated = x as i64;
            truncated - i64::from((truncated as f64) > x)
        };
        (gram.map(|v| floor(v / CONGRUENCE_CELL)), choices)
    }
}

impl<T: Copy> Congruent<T> {
    /// The value of a triple congruent to `shape`, if one was stored.
    fn get(&self, shape: &TripleShape) -> Option<T> {
        self.cells
            .get(&shape.cell)?
            .iter()
            .find_map(|(gram, value)| {
                gram.iter()
                    .zip(&shape.gram)
                    .all(|(a, b)| (a - b).abs() <= CONGRUENCE_TOLERANCE)
                    .then_some(*value)
            })
    }

    fn insert(&mut self, shape: &TripleShape, value: T) {
        self.cells
            .entry(shape.cell)
            .or_default()
            .push((shape.gram, value));
    }

    /// The value of a triple congruent to `shape` if one was stored (and `true`), else
    /// `compute`'s, stored when there is a shape (and `false`).
    fn get_or_insert_with(
        &mut self,
        shape: Option<&TripleShape>,
        compute: impl FnOnce() -> T,
    ) -> (T, bool) {
        if let Some(known) = shape.and_then(|s| self.get(s)) {
            return (known, true);
        }
        let value = compute();
        if let Some(shape) = shape {
            self.insert(shape, value);
        }
        (value, false)
    }
}

/// The candidate's contacts.
fn contacts_of(candidate: &GraspCandidate) -> Vec<Contact> {
    Contact::zip(&candidate.contacts, &candidate.normals)
}

/// [`quality::pair_epsilon_upper_bound`] of a pair candidate (`None` for triples, or where the
/// pair's closed form does not apply).
fn pair_bound(
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    friction: &FrictionModel,
) -> Option<f64> {
    let [a, b] = pair_contacts(candidate)?;
    quality::pair_epsilon_upper_bound(&a, &b, friction, mesh.centre, mesh.radius_m)
}

/// A pair candidate's two contacts (`None` for triples).
fn pair_contacts(candidate: &GraspCandidate) -> Option<[Contact; 2]> {
    let (&[a, b], &[na, nb]) = (&candidate.contacts[..], &candidate.normals[..]) else {
        return None;
    };
    Some([(a, na), (b, nb)].map(|(point, outward_normal)| Contact {
        point,
        outward_normal,
    }))
}

/// [`quality::pair_epsilon_refined_bound`] for a pair candidate (`None` for triples, and where
/// pairs are scored by the 6-D hull).
fn pair_refined_bound(
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    friction: &FrictionModel,
) -> Option<f64> {
    let [a, b] = pair_contacts(candidate)?;
    quality::pair_epsilon_refined_bound(&a, &b, friction, mesh.centre, mesh.radius_m)
}

/// The closed-form pair test for a pair candidate (`true` for triples), with the friction
/// cones' `sides` of `friction`.
fn pair_may_be_force_closure(
    candidate: &GraspCandidate,
    friction: &FrictionModel,
    sides: &quality::ConeSides,
) -> bool {
    pair_contacts(candidate)
        .is_none_or(|contacts| quality::pair_may_be_force_closure_with(&contacts, friction, sides))
}

/// Directions tried for the bounds: the ± coordinate axes and the ± torques about each contact
/// normal (for a pair, about the contact line, resisted only by the pads' torsion: usually the
/// weakest); for a radial triple also the twists about lines through the contacts' centre (the
/// grasp's axis and three lines in the contacts' plane: turning about them is resisted by
/// friction at the contacts' radius, not at their distance from the object's centre) and the
/// forces along the axis.
///
/// They come in opposite pairs, and one of each pair is kept (`d` stands for `d` and then `−d`):
/// the first six are the coordinate axes.
fn bound_axes(mesh: &GraspMesh<'_>, candidate: &GraspCandidate) -> Vec<[f64; 6]> {
    let mut directions: Vec<[f64; 6]> = Vec::with_capacity(6 + candidate.normals.len() + 5);
    directions.extend((0..COORDINATE_AXES).map(|k| {
        let mut d = [0.0; 6];
        d[k] = 1.0;
        d
    }));
    directions.extend(candidate.normals.iter().map(|n| {
        let n = n.normalize_or_zero();
        [0.0, 0.0, 0.0, n.x, n.y, n.z]
    }));
    if let CandidateLayout::Radial { centre, axis } = candidate.layout {
        let scale = if mesh.radius_m > 0.0 {
            1.0 / mesh.radius_m
        } else {
            1.0
        };
        // Turning about the line along unit `w` through `centre`: (scale w × (c − centre), w).
        let twist = |w: DVec3| {
            let v = scale * w.cross(mesh.centre - centre);
            let length = (v.length_squared() + w.length_squared()).sqrt();
            [v.x, v.y, v.z, w.x, w.y, w.z].map(|x| x / length)
        };
        let first = three_finger::anchor(axis);
        let second = axis.cross(first);
        let lines = [
            axis,
            first,
            0.5 * first + 0.75f64.sqrt() * second,
            -0.5 * first + 0.75f64.sqrt() * second,
        ];
        for w in lines {
            if w.is_finite() && w.length_squared() > 0.5 {
                directions.push(twist(w));
            }
        }
        if axis.is_finite() {
            directions.push([axis.x, axis.y, axis.z, 0.0, 0.0, 0.0]);
        }
    }
    directions
}

/// How many of [`bound_axes`]' directions lead: the coordinate axes `e_0`, …, `e_5`.
const COORDINATE_AXES: usize = 6;

/// The supports of `wrenches` along the directions of [`bound_axes`] `axes`, in their order
/// (each pair's `d`, then `−d`), each handed to `each`. A pair takes one pass over the wrenches:
/// the support along `−d` is the negated least product along `d` (products negate exactly), and
/// along a coordinate axis the products are the coordinates themselves (for finite wrenches,
/// as the mesh's are; the same values as the products, but for the sign of a zero).
fn axis_supports(wrenches: &[quality::Wrench], axes: &[[f64; 6]], mut each: impl FnMut(f64)) {
    for (k, d) in axes.iter().enumerate() {
        let (mut most, mut least) = (f64::NEG_INFINITY, f64::INFINITY);
        if k < COORDINATE_AXES {
            debug_assert_eq!(d[k], 1.0);
            for w in wrenches {
                most = most.max(w[k]);
                least = least.min(w[k]);
            }
        } else {
            for w in wrenches {
                let along = quality::dot(w, d);
                most = most.max(along);
                least = least.min(along);
            }
        }
        each(most);
        each(-least);
    }
}

/// Direction `i` of [`axis_supports`]' order over `axes`.
fn axis_direction(axes: &[[f64; 6]], i: usize) -> [f64; 6] {
    let d = axes[i / 2];
    if i.is_multiple_of(2) {
        d
    } else {
        d.map(|x| -x)
    }
}

/// A candidate's primitive wrenches under the prepared cones.
fn candidate_wrenches(
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    cones: &quality::ConeEdges,
) -> Vec<quality::Wrench> {
    quality::primitive_wrenches_with(&contacts_of(candidate), cones, mesh.centre, mesh.radius_m)
}

/// A coarse upper bound of a candidate's epsilon: the smallest support of its primitive wrenches
/// over [`bound_axes`] (0 when the origin is outside along one of them). Loose (often 3–10×),
/// but cheap: about 10,000 instructions for a radial triple (callgrind), most of them making
/// its 18 wrenches and the twists.
fn coarse_bound(
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    cones: &quality::ConeEdges,
) -> f64 {
    let wrenches = candidate_wrenches(mesh, candidate, cones);
    let mut least = f64::INFINITY;
    axis_supports(&wrenches, &bound_axes(mesh, candidate), |support| {
        least = least.min(support)
    });
    least.max(0.0)
}

/// A tight upper bound of a candidate's epsilon: for a pair
/// [`quality::pair_epsilon_refined_bound`]; for a triple [`quality::polar_ascent_bound`] from
/// the best [`BOUND_STARTS`] (least support) of [`bound_axes`] and 16 fixed quasi-random
/// directions. Climbing the polar polytope replaced hyperplane hops here: the koala's
/// three-finger ranking scores 33 triples exactly instead of 1,247, the pepper's 36 instead of
/// 194 (`flexgrasp bench grasps`, `scored`).
fn refined_bound(
    mesh: &GraspMesh<'_>,
    candidate: &GraspCandidate,
    cones: &quality::ConeEdges,
    friction: &FrictionModel,
) -> f64 {
    if let Some(bound) = pair_refined_bound(mesh, candidate, friction) {
        return bound;
    }
    let wrenches = candidate_wrenches(mesh, candidate, cones);
    let axes = bound_axes(mesh, candidate);
    let random = &bound_directions()[..16];
    let mut values = Vec::with_capacity(2 * axes.len() + random.len());
    axis_supports(&wrenches, &axes, |support| values.push(support));
    values.extend(random.iter().map(|d| quality::support(&wrenches, d)));
    let mut supports: Vec<(f64, usize)> = values.into_iter().zip(0..).collect();
    supports.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut bound = supports.first().map_or(f64::INFINITY, |s| s.0);
    for &(_, i) in supports.iter().take(BOUND_STARTS) {
        if bound <= 0.0 {
            break;
        }
        let start = match i.checked_sub(2 * axes.len()) {
            Some(r) => random[r],
            None => axis_direction(&axes, i),
        };
        bound = bound.min(quality::polar_ascent_bound(&wrenches, &start, quality::D));
    }
    bound.max(0.0)
}

/// Directions the refined bound of a triple climbs from (1 or 2 cost the sphere more exact
/// hulls than they save).
const BOUND_STARTS: usize = 4;

/// 64 unit directions in 6-D from a fixed quasi-random sequence (Gaussian by Box–Muller).
fn bound_directions() -> &'static [[f64; 6]] {
    static DIRECTIONS: std::sync::OnceLock<Vec<[f64; 6]>> = std::sync::OnceLock::new();
    DIRECTIONS.get_or_init(|| {
        let mut state = 0x00C0_FFEE_u64;
        let mut uniform = || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        (0..64)
            .map(|_| {
                let mut v = [0.0; 6];
                for pair in v.chunks_mut(2) {
                    let (r, a) = (
                        (-2.0 * uniform().ln()).sqrt(),
                        std::f64::consts::TAU * uniform(),
                    );
                    pair[0] = r * a.cos();
                    pair[1] = r * a.sin();
                }
                let length = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                v.map(|x| x / length)
            })
            .collect()
    })
}

/// The error to report for a gripper whose modes all failed: `earlier` (the first mode's, say)
/// unless it is the opposed layout's [`GraspError::NoOpposedPair`], whose advice (the pinch mode)
/// is moot once another mode failed too: then `later`, which says more.
pub fn telling_error(earlier: Option<GraspError>, later: GraspError) -> GraspError {
    match earlier {
        Some(earlier) if !matches!(earlier, GraspError::NoOpposedPair { .. }) => earlier,
        _ => later,
    }
}

/// The error for an empty search, from its counts.
pub(crate) fn empty_error(
    stats: &SearchStats,
    options: &GraspOptions,
    layout: &'static str,
    opening_m: f64,
) -> GraspError {
    if stats.allowed_faces == 0 {
        return GraspError::AllFacesForbidden { faces: stats.faces };
    }
    if stats.matched == 0 {
        return GraspError::NoMatchingFaces {
            layout,
            tolerance_deg: options.angle_tolerance_rad.to_degrees(),
        };
    }
    let fitting = stats.matched - stats.too_wide - stats.too_narrow;
    if fitting == 0 && stats.too_wide == 0 && stats.too_narrow > 0 {
        return GraspError::NarrowerThanClosed {
            matched: stats.matched,
        };
    }
    if fitting == 0 && stats.too_wide > 0 {
        return GraspError::WiderThanOpening {
            matched: stats.matched,
            narrowest_m: stats.narrowest_too_wide_m,
            opening_m,
        };
    }
    let forbidden = stats.forbidden_contact + stats.forbidden_pad;
    if forbidden > 0 && forbidden >= fitting.saturating_sub(stats.blocked) {
        return GraspError::AllForbidden {
            fitting,
            contact: stats.forbidden_contact,
            pad: stats.forbidden_pad,
        };
    }
    let allowed = fitting.saturating_sub(forbidden + stats.blocked);
    if allowed == 0 && stats.blocked > 0 {
        return GraspError::AllBlocked {
            blocked: stats.blocked,
        };
    }
    GraspError::NoForceClosure {
        fitting: allowed,
        friction: options.friction.coefficient,
        blocked: stats.blocked,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::shapes::BuiltinObject;

    /// Runs `search` on [`crate::bvh::tests::large_mesh`] prepared on one thread and in pieces
    /// (workers claiming four threads, running each split's halves in reverse): the pieces must
    /// have been used by the search itself and give the same result, which is returned.
    pub(crate) fn same_in_pieces<T: PartialEq + std::fmt::Debug>(
        search: impl Fn(&GraspMesh<'_>) -> T,
    ) -> T {
        let triangles = crate::bvh::tests::large_mesh();
        let workers = crate::workers::PretendThreads::default();
        let joins = || workers.joins.load(std::sync::atomic::Ordering::Relaxed);
        let one = GraspMesh::new(&triangles).expect("mesh");
        let pieces = GraspMesh::with_workers(&triangles, &workers).expect("mesh");
        let expected = search(&one);
        let before = joins();
        assert_eq!(search(&pieces), expected);
        assert!(joins() > before, "the search did not split");
        expected
    }

    /// A lazy ranking taken in subsets, one after the other (as the task planner's passes take
    /// it), gives each subset in the order of scoring everything at once, and scores fewer.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn lazy_subsets_come_in_the_order_of_scoring_everything() {
        let cases = [
            (BuiltinObject::Sphere, "three_finger_parallel"),
            (BuiltinObject::Bottle, "two_finger_adaptive"),
            (BuiltinObject::Bottle, "robotiq_three_finger"),
            (BuiltinObject::Flashlight, "two_finger_adaptive"),
        ];
        for (object, name) in cases {
            let gripper = Gripper::builtin(name).expect("gripper");
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let mut found = Vec::new();
            for mode in 0..gripper.mode_count() {
                let fingers = gripper.spec().modes[mode].fingers.len();
                let options = GraspOptions::for_fingers(fingers);
                let geometric =
                    geometric_candidates(&mesh, &gripper, mode, &options).expect("candidates");
                found.extend(geometric.into_iter().map(|c| (mode, c)));
            }
            let friction = FrictionModel::default();
            let take_all = |ranking: &mut LazyRanking<'_, '_>, members: Vec<usize>| {
                let mut heap = ranking.heap_of(members);
                std::iter::from_fn(|| ranking.next(&mut heap)).collect::<Vec<_>>()
            };
            let mut eager = LazyRanking::new(&mesh, found.clone(), friction, true, true);
            let everything = take_all(&mut eager, (0..found.len()).collect());
            assert!(everything.len() > 3, "{object:?} {name}");
            for pair in everything.windows(2) {
                assert!(
                    eager.candidate(pair[0]).quality >= eager.candidate(pair[1]).quality,
                    "{object:?} {name}: best first"
                );
            }
            let mut lazy = LazyRanking::new(&mesh, found.clone(), friction, true, false);
            for part in 0..3 {
                let members: Vec<usize> = (0..found.len()).filter(|i| i % 3 == part).collect();
                // The best two of the subset first, then (in a second heap) all of it.
                let mut heap = lazy.heap_of(members.clone());
                let best: Vec<usize> = (0..2).filter_map(|_| lazy.next(&mut heap)).collect();
                let taken = take_all(&mut lazy, members.clone());
                let expected: Vec<usize> = everything
                    .iter()
                    .copied()
                    .filter(|i| members.contains(i))
                    .collect();
                // The same candidates in the same order, up to near-ties: congruent triples
                // take the score of the first of them scored, which differs with the order of
                // scoring by the hull's joggle (1e-7 of the scale).
                let mut sorted = (taken.clone(), expected.clone());
                sorted.0.sort_unstable();
                sorted.1.sort_unstable();
                assert_eq!(sorted.0, sorted.1, "{object:?} {name}: part {part}");
                for (&a, &b) in taken.iter().zip(&expected) {
                    let (a, b) = (eager.candidate(a).quality, eager.candidate(b).quality);
                    assert!((a - b).abs() < 1e-6, "{object:?} {name}: part {part}");
                }
                assert_eq!(best[..], taken[..best.len()], "{object:?} {name}");
                for pair in taken.windows(2) {
                    let (a, b) = (lazy.candidate(pair[0]), lazy.candidate(pair[1]));
                    assert!(a.quality >= b.quality, "{object:?} {name}: best first");
                }
                for &i in &taken {
                    let (a, b) = (lazy.candidate(i), eager.candidate(i));
                    assert!((a.quality - b.quality).abs() < 1e-6, "{object:?} {name}");
                    assert_eq!(a.force_closure, b.force_closure);
                }
            }
        }
        // Taking only the best of a subset scores a part of it.
        let gripper = Gripper::builtin("three_finger_parallel").expect("gripper");
        let triangles = BuiltinObject::Sphere.mesh();
        let mesh = GraspMesh::new(&triangles).expect("mesh");
        let found: Vec<(usize, GraspCandidate)> =
            geometric_candidates(&mesh, &gripper, 0, &GraspOptions::three_finger())
                .expect("candidates")
                .into_iter()
                .map(|c| (0, c))
                .collect();
        let count = found.len();
        let mut lazy = LazyRanking::new(&mesh, found, FrictionModel::default(), true, false);
        let mut heap = lazy.heap_of(0..count);
        lazy.next(&mut heap).expect("a best one");
        assert!(
            lazy.unscored() > count / 2,
            "{} of {count} unscored",
            lazy.unscored()
        );
    }

    /// The narrow cast and the plain one that [`CastChoice`] picks between keep the same hits
    /// (from the surface and from inside), and both are picked on the way.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn narrow_and_plain_casts_keep_the_same_hits() {
        let angle = 8f32.to_radians();
        let narrow = || CastChoice {
            rays: 1000,
            kept: 0,
            ..CastChoice::new(angle)
        };
        let plain = || CastChoice {
            rays: 1000,
            kept: 1000,
            ..CastChoice::new(angle)
        };
        let (mut some_kept, mut some_dropped) = (false, false);
        for object in BuiltinObject::THESIS {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let mut adaptive = CastChoice::new(angle);
            for face in 0..triangles.face_count() {
                let origin = triangles.centroids()[face];
                let inward = -triangles.normals()[face];
                let inside = origin + inward * 0.01;
                let across = (inward + glam::Vec3::new(0.2, -0.1, 0.3)).normalize();
                for (start, direction, from_surface) in
                    [(origin, inward, true), (inside, across, false)]
                {
                    let kept = |hit: Option<(usize, f32)>| {
                        hit.filter(|&(f, _)| triangles.normals()[f].dot(direction) >= angle.cos())
                            .map(|(f, t)| (f, t.to_bits()))
                    };
                    let a = mesh.cast_within(&mut narrow(), start, direction, from_surface);
                    let b = mesh.cast_within(&mut plain(), start, direction, from_surface);
                    let c = mesh.cast_within(&mut adaptive, start, direction, from_surface);
                    assert_eq!(kept(a), kept(b), "{object:?} face {face}");
                    assert_eq!(kept(c), kept(b), "{object:?} face {face}");
                    some_kept |= kept(b).is_some();
                    some_dropped |= b.is_some() && kept(b).is_none();
                }
            }
        }
        assert!(some_kept && some_dropped);
    }

    /// The heap's bounds of a triple (coarse, then refined) are never below its exact epsilon,
    /// for both three-finger layouts, and refining never loosens a bound.
    /// Ranked in pieces (workers claiming four threads), the symmetric sphere's triples (672,
    /// in about a hundred congruent classes) open with the same standings, bit for bit, as on
    /// one thread, and as many coarse bounds are computed and stored: one per class.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn triples_open_the_same_in_pieces() {
        let gripper = Gripper::builtin("three_finger_parallel").expect("built-in");
        let options = GraspOptions::three_finger();
        let layout =
            three_finger::FingerLayout::for_mode(&gripper, 0, options.clearance_m).expect("mode");
        let pad = pads::PadFootprint::for_mode(&gripper, 0).expect("mode");
        let triangles = BuiltinObject::Sphere.mesh();
        let workers = crate::workers::PretendThreads::default();
        let one = GraspMesh::new(&triangles).expect("mesh");
        let pieces = GraspMesh::with_workers(&triangles, &workers).expect("mesh");
        let (found, _) = three_finger::search(&one, &layout, &pad, &options);
        assert!(found.len() >= 2 * BOUNDS_PER_PIECE, "{}", found.len());
        let open = |mesh| {
            let ranking = LazyRanking::new(
                mesh,
                found.iter().map(|c| (0, c.clone())).collect(),
                options.friction,
                true,
                false,
            );
            let stored: usize = ranking.coarse_bounds.cells.values().map(Vec::len).sum();
            (format!("{:?}", ranking.standings), stored)
        };
        let before = workers.joins.load(std::sync::atomic::Ordering::Relaxed);
        let (standings, stored) = open(&one);
        assert_eq!(open(&pieces), (standings, stored));
        assert!(workers.joins.load(std::sync::atomic::Ordering::Relaxed) > before);
        assert!(
            stored < found.len() / 4,
            "{stored} classes of {}",
            found.len()
        );
    }

    /// The supports along each kept direction and its opposite, in one pass, are the supports
    /// along the directions written out (bit for bit but for the sign of a zero).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn paired_supports_equal_the_supports_of_both_directions() {
        let mut state = 7_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..50 {
            let wrenches: Vec<quality::Wrench> = (0..18)
                .map(|_| std::array::from_fn(|_| uniform()))
                .collect();
            let mut axes: Vec<[f64; 6]> = (0..6)
                .map(|k| std::array::from_fn(|i| if i == k { 1.0 } else { 0.0 }))
                .collect();
            axes.extend((0..5).map(|_| std::array::from_fn(|_| uniform())));
            let mut paired = Vec::new();
            axis_supports(&wrenches, &axes, |support| paired.push(support));
            assert_eq!(paired.len(), 2 * axes.len());
            for (i, &value) in paired.iter().enumerate() {
                // The direction as the two were once written out: −d with +0 where d has 0.
                let d = axes[i / 2];
                let direction = if i % 2 == 0 {
                    d
                } else {
                    d.map(|x| if x == 0.0 { 0.0 } else { -x })
                };
                assert_eq!(
                    axis_direction(&axes, i).map(|x| x + 0.0),
                    direction.map(|x| x + 0.0)
                );
                let written = quality::support(&wrenches, &direction);
                assert_eq!(value.to_bits(), written.to_bits(), "direction {i}");
            }
        }
    }

    /// The first mode's error is kept, but for the opposed layout's advice to use another mode.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_telling_error_is_the_first_but_the_pinch_advice() {
        let opposed = || GraspError::NoOpposedPair {
            spread_m: 0.091,
            tilt_deg: 75.0,
        };
        let forbidden = || GraspError::AllFacesForbidden { faces: 12 };
        assert!(matches!(
            telling_error(None, opposed()),
            GraspError::NoOpposedPair { .. }
        ));
        assert!(matches!(
            telling_error(Some(opposed()), forbidden()),
            GraspError::AllFacesForbidden { .. }
        ));
        assert!(matches!(
            telling_error(Some(forbidden()), opposed()),
            GraspError::AllFacesForbidden { .. }
        ));
    }

    /// An empty search names what stopped it: triples all too narrow, or all blocked by the
    /// object itself, are not "none is force closure" (a new user's three-finger mug said
    /// "none of 0 allowed candidates is force closure").
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn empty_searches_say_what_stopped_them() {
        let options = GraspOptions::three_finger();
        let stats = |matched, too_narrow, blocked| SearchStats {
            faces: 100,
            allowed_faces: 100,
            matched,
            too_narrow,
            blocked,
            ..SearchStats::default()
        };
        let error = |s: SearchStats| empty_error(&s, &options, "120° apart", 0.1);
        assert!(matches!(
            error(stats(4, 4, 0)),
            GraspError::NarrowerThanClosed { matched: 4 }
        ));
        let blocked = error(stats(3, 0, 3));
        assert!(
            matches!(blocked, GraspError::AllBlocked { blocked: 3 }),
            "{blocked}"
        );
        assert!(blocked.to_string().contains("in a finger's way"));
        assert!(matches!(
            error(stats(5, 0, 3)),
            GraspError::NoForceClosure {
                fitting: 2,
                blocked: 3,
                ..
            }
        ));
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn triple_bounds_are_above_the_exact_epsilon() {
        use BuiltinObject::*;
        let cases = [
            (Cylinder, "three_finger_parallel"),
            (Sphere, "three_finger_parallel"),
            (Bottle, "robotiq_three_finger"),
        ];
        let mut checked = 0;
        for (object, gripper_name) in cases {
            let gripper = Gripper::builtin(gripper_name).expect("built-in");
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let options = GraspOptions::three_finger();
            let layout = three_finger::FingerLayout::for_mode(&gripper, 0, options.clearance_m)
                .expect("mode");
            let pad = pads::PadFootprint::for_mode(&gripper, 0).expect("mode");
            let (found, _) = three_finger::search(&mesh, &layout, &pad, &options);
            assert!(found.len() > 20, "{object:?}: {}", found.len());
            let cones = quality::ConeEdges::new(&options.friction);
            for c in &found {
                let exact = mesh.quality(&contacts_of(c), &options.friction).epsilon;
                let coarse = coarse_bound(&mesh, c, &cones);
                let refined = refined_bound(&mesh, c, &cones, &options.friction);
                assert!(
                    coarse + BOUND_MARGIN >= exact,
                    "{object:?}: {coarse} < {exact}"
                );
                assert!(
                    refined + BOUND_MARGIN >= exact,
                    "{object:?}: {refined} < {exact}"
                );
                assert!(
                    refined <= coarse + 1e-12,
                    "{object:?}: {refined} > {coarse}"
                );
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
    }

    /// Every built-in object with the grippers (and modes) it fits.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn every_builtin_object_is_grasped_away_from_its_red_faces() {
        use BuiltinObject::*;
        let cases: &[(BuiltinObject, &str, &str)] = &[
            (Cube, "two_finger_adaptive", "pinch"),
            (Cube, "robotiq_three_finger", "pinch"),
            (Cylinder, "two_finger_adaptive", "pinch"),
            (Cylinder, "three_finger_parallel", "three_jaw"),
            (Sphere, "two_finger_adaptive", "pinch"),
            (Sphere, "three_finger_parallel", "three_jaw"),
            (Bottle, "two_finger_adaptive", "pinch"),
            (Bottle, "robotiq_three_finger", "basic"),
            (LightBulb, "two_finger_adaptive", "pinch"),
            (Flashlight, "two_finger_adaptive", "pinch"),
            (Flashlight, "robotiq_three_finger", "pinch"),
        ];
        for &(object, gripper_name, mode_name) in cases {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let gripper = Gripper::builtin(gripper_name).expect("gripper");
            let mode = gripper.mode_index(mode_name).expect("mode");
            let fingers = gripper.spec().modes[mode].fingers.len();
            let found = find_candidates(&mesh, &gripper, mode, &GraspOptions::for_fingers(fingers))
                .unwrap_or_else(|e| panic!("{object:?} / {gripper_name}: {e}"));
            assert!(!found.candidates.is_empty());
            for c in &found.candidates {
                assert!(c.force_closure);
                assert!(
                    c.faces.iter().all(|&f| !triangles.forbidden()[f]),
                    "{object:?}: red contact"
                );
                for (p, n) in c.contacts.iter().zip(&c.normals) {
                    let pad = pads::PadFootprint::for_mode(&gripper, mode).expect("pad");
                    assert!(!pads::forbidden_under_pad(&mesh, *p, *n, &pad));
                    match object {
                        // By the cap, below the glass.
                        LightBulb => assert!(p.z < 0.0265, "{p}"),
                        // Away from the button (+x, z 10–11.2 cm).
                        Flashlight => {
                            let red = (0..triangles.face_count())
                                .filter(|&f| triangles.forbidden()[f])
                                .map(|f| triangles.centroids()[f].as_dvec3().distance(*p))
                                .fold(f64::INFINITY, f64::min);
                            assert!(red > 0.005, "{p}: {red}");
                        }
                        Bottle => assert!(p.z < 0.20, "{p}"),
                        _ => {}
                    }
                }
            }
        }
    }
}
