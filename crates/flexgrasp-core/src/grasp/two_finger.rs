//! Two-finger candidates (thesis 4.3.2, "Heap for two-finger gripper"): pairs of faces with
//! opposite, parallel normals whose separation fits the gripper's opening.
//!
//! The fast path casts one ray per allowed face, from its centre along its inward normal, against
//! the mesh's BVH, keeping only faces the ray leaves the object through (back-face culling):
//! the first such face is the one across the object, and the pair is kept when its normal is
//! opposite within the angle tolerance (the ray first looks only for faces within the
//! tolerance, and for the nearest back face only when it finds one: `GraspMesh::cast_within`).
//! That is O(n log n) instead of the thesis's O(n²) loop over all pairs, which is kept as [`PairSearch::Exhaustive`] with exactly the same acceptance
//! rules (the first face the centre's inward line leaves through). The contacts are the face
//! centre and the point where its line meets the other face, so the contact line is the closing
//! axis. Pairs found from both sides with the same contacts count once.

use glam::DVec3;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Triangle;

use super::pads::{PadFootprint, approach_blocked, forbidden_under_pad};
use super::{
    CandidateLayout, Candidates, CastChoice, GraspCandidate, GraspError, GraspMesh, GraspOptions,
    PairSearch, SearchStats, empty_error, rank,
};
use crate::bvh::LeafRay;
use crate::gripper::Gripper;
use crate::hash::FastHashSet;
use crate::workers::{map_pieces, scatter_pieces};

/// The range of contact separations (m) a two-finger mode can close on: fully closed to fully
/// open less the clearance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WidthRange {
    /// Narrowest (m): the gap left between the fully closed pads.
    pub min_m: f64,
    /// Widest (m): the open gap less the clearance.
    pub max_m: f64,
    /// The open gap (m).
    pub opening_m: f64,
}

impl WidthRange {
    /// The range of the first two fingers of `mode`.
    pub fn for_mode(gripper: &Gripper, mode: usize, clearance_m: f64) -> Option<WidthRange> {
        let opening_m = gripper.max_opening(mode)?;
        let strokes = gripper.strokes(mode)?;
        let closing: f64 = strokes.iter().take(2).sum();
        Some(WidthRange {
            min_m: (opening_m - closing).max(0.0),
            max_m: opening_m - clearance_m,
            opening_m,
        })
    }
}

/// The first face the inward line of `ray`'s face leaves the object through, (face, distance),
/// whenever that face is opposite within `choice`'s angle; otherwise that or `None`
/// (`GraspMesh::cast_within`).
fn partner_by_ray(
    mesh: &GraspMesh<'_>,
    choice: &mut CastChoice,
    ray: &LeafRay,
) -> Option<(u32, f32)> {
    let (other, t) = mesh.cast_within(choice, ray.centroid, -ray.normal, true)?;
    Some((other as u32, t))
}

/// The same by testing every face (the thesis's loop).
fn partner_by_scan(mesh: &GraspMesh<'_>, face: usize) -> Option<(usize, f64)> {
    let origin = mesh.mesh().centroids()[face];
    let direction = -mesh.mesh().normals()[face];
    let ray = Ray::new(origin, direction);
    let mut best: Option<(usize, f32)> = None;
    for other in 0..mesh.mesh().face_count() {
        let [a, b, c] = mesh.mesh().face_vertices(other);
        let triangle = Triangle::new(a, b, c);
        if triangle.scaled_normal().dot(direction) <= 0.0 {
            continue;
        }
        let limit = best.map_or(f32::MAX, |(_, t)| t);
        if let Some(t) = triangle.cast_local_ray(&ray, limit, false)
            && best.is_none_or(|(_, b)| t < b)
        {
            best = Some((other, t));
        }
    }
    best.map(|(f, t)| (f, f64::from(t)))
}

/// Contact points quantised to 1 µm, in a canonical order: the identity of a pair.
fn pair_key(a: DVec3, b: DVec3) -> [i64; 6] {
    let q = |p: DVec3| p.to_array().map(|v| (v * 1e6).round() as i64);
    let (a, b) = (q(a), q(b));
    let (first, second) = if a <= b { (a, b) } else { (b, a) };
    [
        first[0], first[1], first[2], second[0], second[1], second[2],
    ]
}

/// Chords cast per piece of work at least (a piece's cast state warms up over its first few).
const RAYS_PER_PIECE: usize = 1024;

/// Pairs whose fingers' ways and pads are checked per piece of work at least.
#[cfg(not(test))]
const PAIRS_PER_PIECE: usize = 256;
/// Smaller in tests, so that their few hundred are split as many are.
#[cfg(test)]
const PAIRS_PER_PIECE: usize = 16;

/// A pair that passed the width and face tests, waiting for the checks of its fingers' ways and
/// pads.
struct Survivor {
    faces: [usize; 2],
    points: [DVec3; 2],
    normals: [DVec3; 2],
    width_m: f64,
    /// How far each finger moves in to close on it, plus the pad's thickness.
    reach_m: f64,
}

/// What the checks of a [`Survivor`] found.
#[derive(Debug, Clone, Copy, Default)]
enum Verdict {
    #[default]
    Kept,
    Blocked,
    ForbiddenPad,
}

/// Two-finger candidates for `mode` (its first two fingers) of `gripper` on `mesh`, best first.
/// An empty result is an error saying why.
pub fn candidates(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<Candidates, GraspError> {
    let (candidates, mut stats, widths) = geometric(mesh, gripper, mode, options)?;
    let candidates = rank(mesh, candidates, options, &mut stats);
    if candidates.is_empty() {
        return Err(no_pairs(&stats, options, &widths));
    }
    Ok(Candidates { candidates, stats })
}

/// The error for `stats` of a search that kept no pair.
fn no_pairs(stats: &SearchStats, options: &GraspOptions, widths: &WidthRange) -> GraspError {
    empty_error(stats, options, "opposite and parallel", widths.max_m)
}

/// The geometric candidates of [`candidates`], unscored, with the search's counts and the width
/// range; an empty search is the error [`candidates`] gives for it.
pub(crate) fn geometric(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<(Vec<GraspCandidate>, SearchStats, WidthRange), GraspError> {
    let no_mode = || GraspError::NoSuchMode {
        mode,
        modes: gripper.mode_count(),
    };
    let widths = WidthRange::for_mode(gripper, mode, options.clearance_m).ok_or_else(no_mode)?;
    let pad = PadFootprint::for_mode(gripper, mode).ok_or_else(no_mode)?;
    let (candidates, stats) = search(mesh, &widths, &pad, options);
    if candidates.is_empty() {
        return Err(no_pairs(&stats, options, &widths));
    }
    Ok((candidates, stats, widths))
}

/// The geometric search itself, with an explicit width range and pad footprint (for grippers
/// not described by a [`Gripper`]): unscored (quality 0) and unsorted.
pub fn search(
    mesh: &GraspMesh<'_>,
    widths: &WidthRange,
    pad: &PadFootprint,
    options: &GraspOptions,
) -> (Vec<GraspCandidate>, SearchStats) {
    let faces = mesh.mesh().face_count();
    let mut stats = SearchStats {
        faces,
        allowed_faces: (0..faces).filter(|&f| !mesh.forbidden(f)).count(),
        narrowest_too_wide_m: f64::INFINITY,
        ..SearchStats::default()
    };
    let cos_tolerance = options.angle_tolerance_rad.cos();
    let mut seen = FastHashSet::default();
    let mut survivors = Vec::new();
    let mut out = Vec::new();
    // The inward chords, cast in the BVH's leaf order (consecutive rays start, and mostly end,
    // near each other, so they find the same nodes in the cache), in pieces of consecutive
    // leaves each with its cast state (by the mesh's workers, possibly at once), then taken in
    // face order. (face, t) per face, 12 bytes (scattered at random, so a small entry misses the
    // cache less).
    let mut partners: Vec<Option<(u32, f32)>> = vec![None; faces];
    if options.search == PairSearch::RayCast {
        // The grasp hierarchy is built with normal cones, so it has every face's leaf ray.
        let rays = mesh.bvh().leaf_rays();
        debug_assert_eq!(rays.len(), faces);
        let angle_rad = options.angle_tolerance_rad as f32;
        scatter_pieces(
            mesh.workers(),
            rays,
            RAYS_PER_PIECE,
            &mut partners,
            |ray| ray.face as usize,
            || CastChoice::new(angle_rad),
            |ray, choice| {
                if mesh.forbidden(ray.face as usize) {
                    None
                } else {
                    partner_by_ray(mesh, choice, ray)
                }
            },
        );
    }
    for (face, by_ray) in partners.into_iter().enumerate() {
        if mesh.forbidden(face) {
            continue;
        }
        let partner = match options.search {
            PairSearch::RayCast => by_ray.map(|(other, t)| (other as usize, f64::from(t))),
            PairSearch::Exhaustive => partner_by_scan(mesh, face),
        };
        let Some((other, distance)) = partner else {
            continue;
        };
        let normal = mesh.normal(face);
        let other_normal = mesh.normal(other);
        if normal.dot(other_normal) > -cos_tolerance {
            continue;
        }
        let point = mesh.centroid(face);
        let other_point = point - normal * distance;
        if !seen.insert(pair_key(point, other_point)) {
            continue;
        }
        stats.matched += 1;
        if distance > widths.max_m {
            stats.too_wide += 1;
            stats.narrowest_too_wide_m = stats.narrowest_too_wide_m.min(distance);
            continue;
        }
        if distance < widths.min_m {
            stats.too_narrow += 1;
            continue;
        }
        if mesh.forbidden(other) {
            stats.forbidden_contact += 1;
            continue;
        }
        let reach_m = 0.5 * (widths.opening_m - distance) + pad.thickness_m;
        survivors.push(Survivor {
            faces: [face, other],
            points: [point, other_point],
            normals: [normal, other_normal],
            width_m: distance,
            reach_m,
        });
    }
    // The fingers' ways and pads, checked for every surviving pair in pieces (by the mesh's
    // workers, possibly at once), then counted and kept in face order.
    let verdicts = map_pieces(
        mesh.workers(),
        &survivors,
        PAIRS_PER_PIECE,
        &|pair: &Survivor| {
            let blocked = (0..2)
                .any(|k| approach_blocked(mesh, pair.points[k], pair.normals[k], pair.reach_m));
            if blocked {
                Verdict::Blocked
            } else if options.check_pads
                && (0..2).any(|k| forbidden_under_pad(mesh, pair.points[k], pair.normals[k], pad))
            {
                Verdict::ForbiddenPad
            } else {
                Verdict::Kept
            }
        },
    );
    for (pair, verdict) in survivors.into_iter().zip(verdicts) {
        match verdict {
            Verdict::Blocked => stats.blocked += 1,
            Verdict::ForbiddenPad => stats.forbidden_pad += 1,
            Verdict::Kept => {
                stats.geometric += 1;
                let [face, other] = pair.faces;
                out.push(GraspCandidate {
                    contacts: pair.points.to_vec(),
                    normals: pair.normals.to_vec(),
                    faces: vec![face, other],
                    width_m: pair.width_m,
                    quality: 0.0,
                    force_closure: false,
                    thesis_key: pair.points[0].distance(mesh.centroid(other)),
                    layout: CandidateLayout::Pair,
                });
            }
        }
    }
    if !stats.narrowest_too_wide_m.is_finite() {
        stats.narrowest_too_wide_m = 0.0;
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::CandidateOrder;
    use crate::shapes::BuiltinObject;

    fn two_finger() -> Gripper {
        Gripper::builtin("two_finger_adaptive").expect("built-in")
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_cube_is_grasped_across_opposite_sides() {
        let cube = BuiltinObject::Cube.mesh();
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let found =
            candidates(&mesh, &two_finger(), 0, &GraspOptions::two_finger()).expect("found");
        // 8 triangles per side, each pair of sides: every face finds its mirror.
        assert!(found.candidates.len() >= 12, "{:?}", found.stats);
        for c in &found.candidates {
            assert!((c.width_m - 0.05).abs() < 1e-5, "{}", c.width_m);
            assert!(c.normals[0].dot(c.normals[1]) < -0.999);
            assert!(c.force_closure && c.quality > 0.0);
            assert!(c.contacts[0].distance(c.contacts[1]) - c.width_m < 1e-6);
        }
        // Best first.
        assert!(
            found
                .candidates
                .windows(2)
                .all(|w| w[0].quality >= w[1].quality)
        );
        // The thesis order: shortest centre distance first.
        let thesis = GraspOptions {
            order: CandidateOrder::Thesis,
            ..GraspOptions::two_finger()
        };
        let found = candidates(&mesh, &two_finger(), 0, &thesis).expect("found");
        assert!(
            found
                .candidates
                .windows(2)
                .all(|w| w[0].thesis_key <= w[1].thesis_key)
        );
    }

    /// Searched in pieces (workers claiming four threads), the candidates and the counts are the
    /// ones of one thread.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pieces_find_what_one_thread_finds() {
        let options = GraspOptions::two_finger();
        let (found, stats) = crate::grasp::tests::same_in_pieces(|mesh| {
            let found = candidates(mesh, &two_finger(), 0, &options).expect("found");
            (found.candidates, found.stats)
        });
        assert!(found.len() >= 8, "{stats:?}");
        // Enough pairs for the fingers' checks and the ranking's bounds to come in pieces too.
        assert!(stats.geometric + stats.blocked + stats.forbidden_pad >= 2 * PAIRS_PER_PIECE);
        assert!(
            stats.geometric >= 2 * crate::grasp::BOUNDS_PER_PIECE,
            "{stats:?}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn fast_path_agrees_with_the_exhaustive_search() {
        let gripper = two_finger();
        for object in BuiltinObject::THESIS {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let run = |search| {
                let options = GraspOptions {
                    search,
                    require_force_closure: false,
                    ..GraspOptions::two_finger()
                };
                let (found, stats) = super::search(
                    &mesh,
                    &WidthRange::for_mode(&gripper, 0, options.clearance_m).expect("mode"),
                    &PadFootprint::for_mode(&gripper, 0).expect("mode"),
                    &options,
                );
                let mut keys: Vec<_> = found
                    .iter()
                    .map(|c| (c.faces[0], (c.width_m * 1e6).round() as i64))
                    .collect();
                keys.sort_unstable();
                (keys, stats)
            };
            let (fast, fast_stats) = run(PairSearch::RayCast);
            let (slow, slow_stats) = run(PairSearch::Exhaustive);
            assert_eq!(fast, slow, "{object:?}");
            assert_eq!(fast_stats.matched, slow_stats.matched, "{object:?}");
        }
    }

    /// Pairs wait in the heap with an upper bound of their epsilon and are scored only when it
    /// reaches the top: the best few must be exactly the best few of scoring every pair, and
    /// some pairs must be left unscored.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn lazily_scored_pairs_are_the_best_of_scoring_them_all() {
        let gripper = two_finger();
        let mut unscored = 0;
        for object in [
            BuiltinObject::Bottle,
            BuiltinObject::LightBulb,
            BuiltinObject::Flashlight,
        ] {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let run = |max_candidates| {
                let options = GraspOptions {
                    max_candidates,
                    ..GraspOptions::two_finger()
                };
                candidates(&mesh, &gripper, 0, &options).expect("found")
            };
            let all = run(None);
            assert_eq!(all.stats.unscored, 0, "{object:?}");
            for keep in [1, 5, 12] {
                let few = run(Some(keep));
                assert_eq!(
                    few.candidates[..],
                    all.candidates[..keep.min(all.candidates.len())],
                    "{object:?}: best {keep}"
                );
                unscored += few.stats.unscored;
            }
        }
        assert!(unscored > 0, "every pair was scored");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_mesh_too_big_reports_no_candidates_with_the_numbers() {
        let big = BuiltinObject::Cube.mesh().scaled(4.0);
        let mesh = GraspMesh::new(&big).expect("mesh");
        let error =
            candidates(&mesh, &two_finger(), 0, &GraspOptions::two_finger()).expect_err("too big");
        let message = error.to_string();
        assert!(
            matches!(error, GraspError::WiderThanOpening { .. }),
            "{message}"
        );
        assert!(message.starts_with("no candidates:"), "{message}");
        assert!(
            message.contains("wider than the gripper's opening"),
            "{message}"
        );
        assert!(
            message.contains("0.2000 m") && message.contains("0.0890 m"),
            "{message}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn all_forbidden_is_said_so() {
        let mut cube = BuiltinObject::Cube.mesh();
        // Paint the ±x and ±y sides: only top-bottom pairs remain, and their pads reach the red
        // sides' edges? No: the 1 cm disc at a cell centre stays 1.25 cm from the edges. Paint
        // one of each opposite pair instead.
        for face in 0..cube.face_count() {
            let n = cube.normals()[face];
            if n.x > 0.5 || n.y > 0.5 || n.z > 0.5 {
                cube.set_forbidden(face, true, crate::mesh::DEFAULT_MESH_COLOR);
            }
        }
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let error = candidates(&mesh, &two_finger(), 0, &GraspOptions::two_finger())
            .expect_err("all forbidden");
        assert!(matches!(error, GraspError::AllForbidden { .. }), "{error}");
        assert!(error.to_string().contains("forbidden faces"), "{error}");
    }
}
