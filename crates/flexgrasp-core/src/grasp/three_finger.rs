//! Three-finger candidates (thesis 4.3.2, "Heap for three-finger gripper"), for the two finger
//! layouts of the built-in grippers, told apart by the fingers' closing directions:
//!
//! - **Radial** (the Festo-like parallel gripper: closing directions meet one axis, 120° apart):
//!   triples of faces whose normals are 120° apart within the tolerance, with coplanar contacts
//!   whose normal lines meet near one axis. For each allowed face, the centre is put halfway
//!   along its inward chord (a ray against the BVH), and for a few orientations of the contact
//!   plane about the face's normal two rays leave the centre at ±120°; the faces they exit
//!   through must have normals within the tolerance of the ray directions. So contacts are
//!   coplanar by construction and each normal line passes within `distance × sin(tolerance)` of
//!   the centre. Those rays look first only for faces within the tolerance
//!   (`GraspMesh::cast_within`), which skips most of the BVH, and the second only when the
//!   first found one. O(n · samples · log n) instead of the thesis's pairs-then-third loop.
//! - **Opposed** (the Robotiq grip: one finger against two side by side): for each allowed face
//!   (the lone finger's contact) and each orientation of the pair's offset about its normal, the
//!   two other contacts are where lines at the gripper's lateral offsets, parallel to the face's
//!   normal, first meet the object from the far side.
//!
//! A two-finger mode (the Robotiq pinch) is searched by [`super::two_finger`].

use glam::DVec3;

use super::pads::{PadFootprint, approach_blocked, forbidden_under_pad};
use super::{
    CandidateLayout, Candidates, CastChoice, GraspCandidate, GraspError, GraspMesh, GraspOptions,
    SearchStats, empty_error, rank,
};
use crate::bvh::Culling;
use crate::gripper::Gripper;
use crate::hash::FastHashSet;
use crate::workers::scatter_pieces;

/// The largest angle between an opposed finger's contact normal and its pushing direction:
/// beyond it the pad would graze the surface.
pub const MAX_OPPOSED_TILT_RAD: f64 = 75.0 * std::f64::consts::PI / 180.0;

/// The finger layout of a mode with three or more fingers, read from its closing directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FingerLayout {
    /// Fingers closing towards one axis: contacts between `min_radius_m` and `max_radius_m`
    /// from it.
    Radial {
        /// Radius (m) of the fully closed pads.
        min_radius_m: f64,
        /// Radius (m) of the fully open pads less the clearance.
        max_radius_m: f64,
    },
    /// One finger (the first) against the others, all closing along one line.
    Opposed {
        /// Distance (m) of the other fingers' lines from the lone finger's line.
        lateral_m: f64,
        /// Narrowest gap (m) along the closing axis.
        min_width_m: f64,
        /// Widest gap (m) less the clearance.
        max_width_m: f64,
    },
}

impl FingerLayout {
    /// The layout of `mode` (`None` for an unknown mode or one with fewer than three fingers).
    pub fn for_mode(gripper: &Gripper, mode: usize, clearance_m: f64) -> Option<FingerLayout> {
        let fingers = &gripper.spec().modes.get(mode)?.fingers;
        if fingers.len() < 3 {
            return None;
        }
        let axis = gripper.approach_axis();
        let direction = |k: usize| DVec3::from_array(fingers[k].closing_direction).normalize();
        let first = direction(0);
        let opposed = fingers
            .iter()
            .enumerate()
            .skip(1)
            .all(|(k, _)| direction(k).dot(first) < -0.999);
        if opposed {
            let origin = DVec3::from_array(fingers[0].open_position);
            let lateral_m = fingers
                .iter()
                .skip(1)
                .map(|f| {
                    let offset = DVec3::from_array(f.open_position) - origin;
                    (offset - first * offset.dot(first)).length()
                })
                .fold(0.0, f64::max);
            let opening = gripper.max_opening(mode)?;
            let strokes = gripper.strokes(mode)?;
            let closing = strokes[0] + strokes[1..].iter().copied().fold(0.0, f64::max);
            return Some(FingerLayout::Opposed {
                lateral_m,
                min_width_m: (opening - closing).max(0.0),
                max_width_m: opening - clearance_m,
            });
        }
        let radius = |k: usize| {
            let p = DVec3::from_array(fingers[k].open_position);
            (p - axis * p.dot(axis)).length()
        };
        let max_radius_m = (0..fingers.len()).map(radius).fold(f64::INFINITY, f64::min);
        let min_radius_m = fingers
            .iter()
            .enumerate()
            .map(|(k, f)| (radius(k) - f.stroke).max(0.0))
            .fold(0.0, f64::max);
        Some(FingerLayout::Radial {
            min_radius_m,
            max_radius_m: max_radius_m - clearance_m,
        })
    }
}

/// A unit vector perpendicular to `n`, anchored to the object's z (so that for upright objects
/// the first plane sample is horizontal).
pub(crate) fn anchor(n: DVec3) -> DVec3 {
    let z = DVec3::Z.cross(n);
    if z.length() > 0.1 {
        z.normalize()
    } else {
        DVec3::X.cross(n).normalize()
    }
}

/// The first face a ray leaves the object through: (face, point). `culling` is one of the
/// back-face cullings (from the surface, or from inside).
fn exit(
    mesh: &GraspMesh<'_>,
    origin: DVec3,
    direction: DVec3,
    culling: Culling,
) -> Option<(usize, DVec3)> {
    let (face, t) = mesh
        .bvh()
        .cast(origin.as_vec3(), direction.as_vec3(), f32::MAX, culling)?;
    Some((face, origin + direction * f64::from(t)))
}

/// The first face a ray from inside leaves the object through, (face, point), whenever that
/// face's normal is within `choice`'s angle of `direction`; otherwise that or `None`
/// (`GraspMesh::cast_within`).
fn exit_within(
    mesh: &GraspMesh<'_>,
    choice: &mut CastChoice,
    origin: DVec3,
    direction: DVec3,
) -> Option<(usize, DVec3)> {
    let (face, t) = mesh.cast_within(choice, origin.as_vec3(), direction.as_vec3(), false)?;
    Some((face, origin + direction * f64::from(t)))
}

/// The first face a ray enters the object through: (face, point).
fn entry(mesh: &GraspMesh<'_>, origin: DVec3, direction: DVec3) -> Option<(usize, DVec3)> {
    let (face, t) = mesh.bvh().cast(
        origin.as_vec3(),
        direction.as_vec3(),
        f32::MAX,
        Culling::None,
    )?;
    Some((face, origin + direction * f64::from(t)))
}

fn triangle_area(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    0.5 * (b - a).cross(c - a).length()
}

/// Three-finger candidates for `mode` of `gripper` on `mesh`, best first. An empty result is an
/// error saying why.
pub fn candidates(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<Candidates, GraspError> {
    let (candidates, mut stats, layout) = geometric(mesh, gripper, mode, options)?;
    let candidates = rank(mesh, candidates, options, &mut stats);
    if candidates.is_empty() {
        return Err(no_candidates(&stats, options, &layout));
    }
    Ok(Candidates { candidates, stats })
}

/// The error for `stats` of a search for `layout` that kept nothing.
fn no_candidates(stats: &SearchStats, options: &GraspOptions, layout: &FingerLayout) -> GraspError {
    if let FingerLayout::Opposed { lateral_m, .. } = *layout
        && stats.matched == 0
        && stats.allowed_faces > 0
    {
        // The angle tolerance plays no part here: the fingers' lines find no surface.
        return GraspError::NoOpposedPair {
            spread_m: 2.0 * lateral_m,
            tilt_deg: MAX_OPPOSED_TILT_RAD.to_degrees(),
        };
    }
    let (words, opening) = match *layout {
        FingerLayout::Radial { max_radius_m, .. } => ("120° apart", 2.0 * max_radius_m),
        FingerLayout::Opposed { max_width_m, .. } => {
            ("facing one finger from the other two", max_width_m)
        }
    };
    empty_error(stats, options, words, opening)
}

/// The geometric candidates of [`candidates`], unscored, with the search's counts and the finger
/// layout; an empty search is the error [`candidates`] gives for it.
pub(crate) fn geometric(
    mesh: &GraspMesh<'_>,
    gripper: &Gripper,
    mode: usize,
    options: &GraspOptions,
) -> Result<(Vec<GraspCandidate>, SearchStats, FingerLayout), GraspError> {
    let no_mode = || GraspError::NoSuchMode {
        mode,
        modes: gripper.mode_count(),
    };
    let pad = PadFootprint::for_mode(gripper, mode).ok_or_else(no_mode)?;
    let layout = FingerLayout::for_mode(gripper, mode, options.clearance_m).ok_or_else(no_mode)?;
    let (candidates, stats) = search(mesh, &layout, &pad, options);
    if candidates.is_empty() {
        return Err(no_candidates(&stats, options, &layout));
    }
    Ok((candidates, stats, layout))
}

/// What the rays of one face meet: the contacts' centre and, per plane sample that found two
/// more contacts, the sample's tangent and those contacts (face, point).
#[derive(Debug, Clone)]
struct FaceHits {
    centre: DVec3,
    found: Vec<(DVec3, [(usize, DVec3); 2])>,
}

/// The rays of `face` for `layout`, one sample of the contact plane's orientation per entry of
/// `samples` (the cosine and sine of its angle); `None` when the radial layout's inward chord
/// leaves the object nowhere.
fn face_hits(
    mesh: &GraspMesh<'_>,
    layout: &FingerLayout,
    face: usize,
    samples: &[(f64, f64)],
    cos_tolerance: f64,
    choice: &mut CastChoice,
) -> Option<FaceHits> {
    let n = mesh.normal(face);
    let point = mesh.centroid(face);
    let u0 = anchor(n);
    let u1 = n.cross(u0);
    let centre = match layout {
        FingerLayout::Radial { .. } => {
            let (_, far) = exit(mesh, point, -n, Culling::OnlyBackFacesFromSurface)?;
            0.5 * (point + far)
        }
        FingerLayout::Opposed { .. } => point,
    };
    let mut found = Vec::new();
    for &(cos, sin) in samples {
        let t = cos * u0 + sin * u1;
        let contacts = match *layout {
            FingerLayout::Radial { .. } => {
                let half = 0.5 * 3f64.sqrt();
                let directions = [-0.5 * n + half * t, -0.5 * n - half * t];
                // The faces the rays leave through, kept when their normals are within the
                // tolerance of the rays (and looked for only there), the second ray cast only
                // when the first keeps its face.
                let mut hit = |d: DVec3| {
                    exit_within(mesh, choice, centre, d)
                        .filter(|&(f, _)| mesh.normal(f).dot(d) >= cos_tolerance)
                };
                let Some(b) = hit(directions[0]) else {
                    continue;
                };
                let Some(c) = hit(directions[1]) else {
                    continue;
                };
                [b, c]
            }
            FingerLayout::Opposed { lateral_m, .. } => {
                let back = 2.0 * mesh.radius_m() + 0.01;
                // The second line is cast only when the first meets a face the pad can push.
                let hit = |sign: f64| {
                    entry(mesh, point + sign * lateral_m * t - back * n, n)
                        .filter(|&(f, _)| mesh.normal(f).dot(-n) >= MAX_OPPOSED_TILT_RAD.cos())
                };
                let Some(b) = hit(1.0) else { continue };
                let Some(c) = hit(-1.0) else { continue };
                [b, c]
            }
        };
        found.push((t, contacts));
    }
    Some(FaceHits { centre, found })
}

/// Faces whose rays are cast per piece of work at least (a piece's cast state warms up over its
/// first few rays).
const FACES_PER_PIECE: usize = 256;

/// The geometric search for an explicit layout and pad footprint: unscored and unsorted.
pub fn search(
    mesh: &GraspMesh<'_>,
    layout: &FingerLayout,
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
    // The plane samples' angles, πs/samples for s = 0, 1, …, as (cosine, sine).
    let count = options.plane_samples.max(1);
    let samples: Vec<(f64, f64)> = (0..count)
        .map(|s| {
            let phi = std::f64::consts::PI * s as f64 / count as f64;
            (phi.cos(), phi.sin())
        })
        .collect();
    let mut seen: FastHashSet<[usize; 3]> = FastHashSet::default();
    let mut out = Vec::new();
    // The rays of every face, cast in the BVH's leaf order (consecutive faces are neighbours, so
    // their rays find the same nodes in the cache), in pieces of consecutive leaves each with its
    // cast state (by the mesh's workers, possibly at once), then taken in face order as before.
    let cos_tolerance = options.angle_tolerance_rad.cos();
    let angle_rad = options.angle_tolerance_rad as f32;
    // The grasp hierarchy is built with normal cones, so it has every face's leaf ray.
    let rays = mesh.bvh().leaf_rays();
    debug_assert_eq!(rays.len(), faces);
    let mut hits: Vec<Option<FaceHits>> = vec![None; faces];
    scatter_pieces(
        mesh.workers(),
        rays,
        FACES_PER_PIECE,
        &mut hits,
        |ray| ray.face as usize,
        || CastChoice::new(angle_rad),
        |ray, choice| {
            let face = ray.face as usize;
            if mesh.forbidden(face) {
                None
            } else {
                face_hits(mesh, layout, face, &samples, cos_tolerance, choice)
            }
        },
    );
    for (face, face_hits) in hits.into_iter().enumerate() {
        let Some(FaceHits { centre, found }) = face_hits else {
            continue;
        };
        let n = mesh.normal(face);
        let point = mesh.centroid(face);
        for (t, found) in found {
            let [(face_b, point_b), (face_c, point_c)] = found;
            let mut key = [face, face_b, face_c];
            key.sort_unstable();
            if key[0] == key[1] || key[1] == key[2] || !seen.insert(key) {
                continue;
            }
            stats.matched += 1;
            let points = [point, point_b, point_c];
            let normals = [n, mesh.normal(face_b), mesh.normal(face_c)];
            // Width: radial, the diameter of the contacts' circle; opposed, the largest gap
            // along the closing axis.
            let (width, fits, narrow, reach) = match *layout {
                FingerLayout::Radial {
                    min_radius_m,
                    max_radius_m,
                } => {
                    let radii = points.map(|p| p.distance(centre));
                    let widest = radii.iter().copied().fold(0.0, f64::max);
                    let closest = radii.iter().copied().fold(f64::INFINITY, f64::min);
                    (
                        2.0 * widest,
                        widest <= max_radius_m,
                        closest < min_radius_m,
                        max_radius_m - closest,
                    )
                }
                FingerLayout::Opposed {
                    min_width_m,
                    max_width_m,
                    ..
                } => {
                    let gaps = [point_b, point_c].map(|p| (point - p).dot(n));
                    let widest = gaps[0].max(gaps[1]);
                    let closest = gaps[0].min(gaps[1]);
                    (
                        widest,
                        widest <= max_width_m,
                        closest < min_width_m,
                        max_width_m - closest,
                    )
                }
            };
            if !fits {
                stats.too_wide += 1;
                stats.narrowest_too_wide_m = stats.narrowest_too_wide_m.min(width);
                continue;
            }
            if narrow {
                stats.too_narrow += 1;
                continue;
            }
            if mesh.forbidden(face_b) || mesh.forbidden(face_c) {
                stats.forbidden_contact += 1;
                continue;
            }
            let reach = reach + pad.thickness_m;
            if points
                .iter()
                .zip(&normals)
                .any(|(&p, &normal)| approach_blocked(mesh, p, normal, reach))
            {
                stats.blocked += 1;
                continue;
            }
            if options.check_pads
                && points
                    .iter()
                    .zip(&normals)
                    .any(|(&p, &normal)| forbidden_under_pad(mesh, p, normal, pad))
            {
                stats.forbidden_pad += 1;
                continue;
            }
            stats.geometric += 1;
            let layout = match layout {
                FingerLayout::Radial { .. } => CandidateLayout::Radial {
                    centre,
                    axis: n.cross(t).normalize(),
                },
                FingerLayout::Opposed { .. } => CandidateLayout::Opposed { lateral: t },
            };
            out.push(GraspCandidate {
                contacts: points.to_vec(),
                normals: normals.to_vec(),
                faces: vec![face, face_b, face_c],
                width_m: width,
                quality: 0.0,
                force_closure: false,
                thesis_key: triangle_area(point, point_b, point_c),
                layout,
            });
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
    use crate::grasp::Contact;
    use crate::shapes::BuiltinObject;

    /// Searched in pieces (workers claiming four threads), the geometric triples and the counts
    /// are the ones of one thread, for the radial and the opposed layout; and so are the ranked
    /// candidates, whose triples' coarse bounds are then computed in pieces too.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn pieces_find_what_one_thread_finds() {
        let options = GraspOptions::three_finger();
        let mut found_any = 0;
        let mut ranked_in_pieces = 0;
        for name in ["three_finger_parallel", "robotiq_three_finger"] {
            let gripper = Gripper::builtin(name).expect("built-in");
            let layout = FingerLayout::for_mode(&gripper, 0, options.clearance_m).expect("mode");
            let pad = PadFootprint::for_mode(&gripper, 0).expect("pad");
            let (found, _) =
                crate::grasp::tests::same_in_pieces(|mesh| search(mesh, &layout, &pad, &options));
            found_any += found.len();
            let ranked = crate::grasp::tests::same_in_pieces(|mesh| {
                candidates(mesh, &gripper, 0, &options)
                    .ok()
                    .map(|c| (c.candidates, c.stats))
            });
            if let Some((best, stats)) = ranked {
                assert!(!best.is_empty());
                if stats.geometric >= 2 * crate::grasp::BOUNDS_PER_PIECE {
                    ranked_in_pieces += 1;
                }
            }
        }
        assert!(found_any > 0);
        assert!(ranked_in_pieces > 0, "no ranking came in pieces");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_festo_grips_the_cylinder_and_sphere_with_normals_120_degrees_apart() {
        let gripper = Gripper::builtin("three_finger_parallel").expect("built-in");
        let options = GraspOptions::three_finger();
        for object in [BuiltinObject::Cylinder, BuiltinObject::Sphere] {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let found = candidates(&mesh, &gripper, 0, &options).expect("found");
            assert!(!found.candidates.is_empty(), "{object:?}");
            for c in &found.candidates {
                assert!(c.force_closure);
                let [a, b, d] = [0, 1, 2].map(|k| c.normals[k]);
                for (x, y) in [(a, b), (b, d), (d, a)] {
                    let angle = x.dot(y).clamp(-1.0, 1.0).acos().to_degrees();
                    assert!((angle - 120.0).abs() <= 2.0 * 16.0, "{object:?}: {angle}");
                }
                let CandidateLayout::Radial { centre, axis } = c.layout else {
                    panic!("radial")
                };
                for p in &c.contacts {
                    assert!((p - centre).dot(axis).abs() < 1e-4, "coplanar");
                }
            }
        }
    }

    /// `rank` shares one score between congruent triples: every returned quality must still be
    /// the candidate's own epsilon (to the hull's joggle), in order, on symmetric objects.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn shared_scores_are_each_candidates_own_epsilon() {
        let gripper = Gripper::builtin("three_finger_parallel").expect("built-in");
        let options = GraspOptions {
            max_candidates: None,
            ..GraspOptions::three_finger()
        };
        for object in [BuiltinObject::Cylinder, BuiltinObject::Sphere] {
            let triangles = object.mesh();
            let mesh = GraspMesh::new(&triangles).expect("mesh");
            let found = candidates(&mesh, &gripper, 0, &options).expect("found");
            let mut previous = f64::INFINITY;
            for c in &found.candidates {
                let own = mesh.quality(&Contact::zip(&c.contacts, &c.normals), &options.friction);
                assert!(own.force_closure, "{object:?}");
                assert!((own.epsilon - c.quality).abs() < 1e-5, "{object:?}");
                assert!(c.quality <= previous + 1e-5, "{object:?}: order");
                previous = c.quality;
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_robotiq_grips_the_bottle_one_finger_against_two() {
        let gripper = Gripper::builtin("robotiq_three_finger").expect("built-in");
        let basic = gripper.mode_index("basic").expect("basic");
        assert!(matches!(
            FingerLayout::for_mode(&gripper, basic, 0.001),
            Some(FingerLayout::Opposed { lateral_m, .. }) if (lateral_m - 0.0455).abs() < 1e-9
        ));
        let triangles = BuiltinObject::Bottle.mesh();
        let mesh = GraspMesh::new(&triangles).expect("mesh");
        let found =
            candidates(&mesh, &gripper, basic, &GraspOptions::three_finger()).expect("found");
        for c in &found.candidates {
            assert!(c.force_closure);
            assert!(c.faces.iter().all(|&f| !triangles.forbidden()[f]));
        }
        // The cylinder is narrower than the two side-by-side fingers: the error says so (the
        // angle tolerance plays no part) and names the pinch mode.
        let cylinder = BuiltinObject::Cylinder.mesh();
        let mesh = GraspMesh::new(&cylinder).expect("mesh");
        let error = candidates(&mesh, &gripper, basic, &GraspOptions::three_finger())
            .expect_err("too narrow");
        assert!(
            matches!(error, GraspError::NoOpposedPair { spread_m, .. } if (spread_m - 0.091).abs() < 1e-9),
            "{error}"
        );
        assert!(error.to_string().contains("pinch mode"), "{error}");
        // The Festo finds no three faces 120° apart on a cube.
        let cube = BuiltinObject::Cube.mesh();
        let mesh = GraspMesh::new(&cube).expect("mesh");
        let festo = Gripper::builtin("three_finger_parallel").expect("built-in");
        let error = candidates(&mesh, &festo, 0, &GraspOptions::three_finger()).expect_err("none");
        assert!(
            matches!(error, GraspError::NoMatchingFaces { .. }),
            "{error}"
        );
    }
}
