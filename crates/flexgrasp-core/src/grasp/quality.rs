//! Grasp quality: force closure with Coulomb friction and the Ferrari–Canny epsilon metric.
//!
//! Each contact pushes along its inward normal with unit normal force and a tangential force
//! inside its friction cone, approximated by a polyhedron with `cone_edges` edges whose tips lie
//! on the true cone (an inscribed pyramid: conservative). Pads are flat, so a contact can also
//! resist a torque about its normal (a soft finger): with a contact patch of radius `a` under
//! uniform pressure the limit is `(2/3) μ a` per unit normal force, added as two extra primitive
//! wrenches. Torques are taken about the object's centre and divided by a characteristic length
//! (the object's bounding radius about that centre), so forces and torques share one unit.
//!
//! The grasp wrench space is the convex hull of the primitive wrenches of all contacts (the
//! "L1" space: unit total normal force). The grasp is force closure when the origin lies strictly
//! inside it; epsilon is the radius of the largest origin-centred ball inside it, the smallest
//! distance from the origin to a facet. The 6-D hull is built here by an incremental
//! beneath–beyond algorithm (a few dozen points: no crate needed), on copies joggled by 1e-7 of
//! their size so that no seven points are degenerate (as qhull's `QJ`).

use glam::DVec3;

/// The dimension of wrench space (force, torque).
pub(crate) const D: usize = 6;

/// One wrench: force (N) then torque divided by the characteristic length (N).
pub type Wrench = [f64; D];

/// Epsilon below this counts as "origin on the boundary": not force closure.
pub const MIN_EPSILON: f64 = 1e-6;

/// How contacts transmit force: Coulomb friction and torsion of the pad's contact patch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionModel {
    /// Coulomb friction coefficient μ (tangential over normal force), ≥ 0.
    pub coefficient: f64,
    /// Edges of the polyhedral friction cone (≥ 3).
    pub cone_edges: usize,
    /// Radius (m) of the contact patch resisting torsion about the normal; 0 for point contacts
    /// (two point contacts can never resist a torque about the line through them).
    pub patch_radius_m: f64,
}

impl Default for FrictionModel {
    /// μ = 0.5 (rubber pads on plastic or metal), 4 cone edges, a 5 mm contact patch.
    fn default() -> Self {
        Self {
            coefficient: 0.5,
            cone_edges: 4,
            patch_radius_m: 0.005,
        }
    }
}

/// A point contact on the object, in the object's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Where the finger touches (m).
    pub point: DVec3,
    /// The object's outward surface normal there (unit).
    pub outward_normal: DVec3,
}

impl Contact {
    /// The contacts at `points` with the outward `normals` (pairwise; the shorter decides).
    pub fn zip(points: &[DVec3], normals: &[DVec3]) -> Vec<Contact> {
        points
            .iter()
            .zip(normals)
            .map(|(&point, &outward_normal)| Contact {
                point,
                outward_normal,
            })
            .collect()
    }
}

/// The quality of a grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quality {
    /// Whether the contacts can resist any external wrench (origin strictly inside the grasp
    /// wrench space).
    pub force_closure: bool,
    /// Ferrari–Canny epsilon (N per N of total normal force, torques divided by the
    /// characteristic length); 0 without force closure.
    pub epsilon: f64,
}

/// The primitive wrenches of `contacts` under `friction`, torques about `centre` divided by
/// `length_m`.
pub fn primitive_wrenches(
    contacts: &[Contact],
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> Vec<Wrench> {
    primitive_wrenches_with(contacts, &ConeEdges::new(friction), centre, length_m)
}

/// The friction cones' edges (the cosine and sine of each edge's angle about the normal) and the
/// torsion limit of a [`FrictionModel`], computed once for the primitive wrenches of many grasps
/// (a sine and cosine per edge were most of the cost of a triple's bounds).
#[derive(Debug, Clone)]
pub struct ConeEdges {
    edges: Vec<(f64, f64)>,
    coefficient: f64,
    torsion: f64,
}

impl ConeEdges {
    /// The edges of `friction`'s cones (at least three).
    pub fn new(friction: &FrictionModel) -> Self {
        let edges = friction.cone_edges.max(3);
        Self {
            edges: (0..edges)
                .map(|k| {
                    let angle = std::f64::consts::TAU * k as f64 / edges as f64;
                    let (sin, cos) = angle.sin_cos();
                    (cos, sin)
                })
                .collect(),
            coefficient: friction.coefficient,
            torsion: if friction.patch_radius_m > 0.0 {
                2.0 / 3.0 * friction.coefficient * friction.patch_radius_m
            } else {
                0.0
            },
        }
    }

    /// How many primitive wrenches each contact has.
    pub fn per_contact(&self) -> usize {
        self.edges.len() + if self.torsion > 0.0 { 2 } else { 0 }
    }
}

/// [`primitive_wrenches`] with the cones' edges computed already.
pub fn primitive_wrenches_with(
    contacts: &[Contact],
    cones: &ConeEdges,
    centre: DVec3,
    length_m: f64,
) -> Vec<Wrench> {
    let scale = if length_m > 0.0 { 1.0 / length_m } else { 1.0 };
    let mut out = Vec::with_capacity(contacts.len() * cones.per_contact());
    for (i, contact) in contacts.iter().enumerate() {
        let inward = -contact.outward_normal.normalize_or_zero();
        let (t1, t2) = cone_frame(contacts, i, inward);
        let arm = contact.point - centre;
        let mut push = |force: DVec3, extra_torque: DVec3| {
            let torque = (arm.cross(force) + extra_torque) * scale;
            out.push([force.x, force.y, force.z, torque.x, torque.y, torque.z]);
        };
        for &(cos, sin) in &cones.edges {
            push(
                inward + cones.coefficient * (cos * t1 + sin * t2),
                DVec3::ZERO,
            );
        }
        if cones.torsion > 0.0 {
            push(inward, cones.torsion * inward);
            push(inward, -cones.torsion * inward);
        }
    }
    out
}

/// The tangents `(t1, t2)` of contact `i`'s friction cone (`t2 = inward × t1`).
///
/// With three or more contacts the frame is canonical: `t1` is the tangential part of the
/// direction to the next contact (cyclically), or to the one after when that is nearly along
/// the normal, so that congruent grasps (the same contacts moved by a rotation or reflection
/// about the centre) get congruent primitive wrenches and the same epsilon, which lets
/// [`rank`](super::rank) score a symmetric object's congruent candidates once. Pairs (and a
/// contact with no usable direction) keep `any_orthonormal_pair`, as [`pair_epsilon`] does.
/// [`cone_frame_choice`] tells which direction was used.
fn cone_frame(contacts: &[Contact], i: usize, inward: DVec3) -> (DVec3, DVec3) {
    match cone_frame_choice(contacts, i, inward) {
        Some(step) => {
            let d = contacts[(i + step) % contacts.len()].point - contacts[i].point;
            let t1 = (d - inward * d.dot(inward)).normalize();
            (t1, inward.cross(t1))
        }
        None => inward.any_orthonormal_pair(),
    }
}

/// The smallest tangential fraction of the direction to another contact that defines a
/// canonical cone frame.
const CANONICAL_MIN_TANGENTIAL: f64 = 0.05;

/// Which contact (steps ahead, cyclically) defines contact `i`'s cone frame in [`cone_frame`];
/// `None` for `any_orthonormal_pair`. Part of the key under which [`rank`](super::rank) shares
/// a score between congruent candidates (the choice compares with a threshold, so congruent
/// candidates near it could choose differently).
pub(crate) fn cone_frame_choice(contacts: &[Contact], i: usize, inward: DVec3) -> Option<usize> {
    if contacts.len() < 3 {
        return None;
    }
    (1..contacts.len()).find(|&step| {
        let d = contacts[(i + step) % contacts.len()].point - contacts[i].point;
        let tangential = d - inward * d.dot(inward);
        let length = tangential.length();
        length > CANONICAL_MIN_TANGENTIAL * d.length() && length > 0.0 && length.is_finite()
    })
}

/// Force closure and epsilon of `contacts` on an object with centre `centre` and characteristic
/// length `length_m` (see the module documentation).
pub fn grasp_quality(
    contacts: &[Contact],
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> Quality {
    if contacts.len() == 2 && !pair_may_be_force_closure(contacts, friction) {
        return Quality {
            force_closure: false,
            epsilon: 0.0,
        };
    }
    let epsilon = match contacts {
        [a, b] if pair_structure_applies(friction) => {
            pair_epsilon(a, b, friction, centre, length_m)
        }
        _ => hull_epsilon(&primitive_wrenches(contacts, friction, centre, length_m)),
    };
    match epsilon {
        Some(epsilon) if epsilon > MIN_EPSILON => Quality {
            force_closure: true,
            epsilon,
        },
        _ => Quality {
            force_closure: false,
            epsilon: 0.0,
        },
    }
}

/// Whether [`pair_epsilon`] applies: 4-edged cones, friction and a torsional patch (each
/// contact's six wrenches then form an octahedron).
fn pair_structure_applies(friction: &FrictionModel) -> bool {
    friction.cone_edges == 4
        && friction.coefficient > 0.0
        && friction.patch_radius_m > 0.0
        && friction.coefficient.is_finite()
        && friction.patch_radius_m.is_finite()
}

/// The exact Ferrari–Canny epsilon of two soft-finger contacts with 4-edged cones, without a
/// 6-D hull (about 20× faster than [`hull_epsilon`], and free of its joggle).
///
/// Contact `i`'s six primitive wrenches are `a_i ± c_i1`, `a_i ± c_i2` (cone edges) and
/// `a_i ± c_i3` (torsion), where `a_i` is the wrench of the unit normal force, `c_i1`, `c_i2` of
/// μ times the tangents and `c_i3` the torsion limit about the normal: an octahedron. Epsilon is
/// `1 / max |u|` over the polar polytope `{u : w · u ≤ 1 for every wrench w}`, whose vertices
/// are found in the coordinates `z = M u = (x_1, y_11, y_12, y_13, x_2, y_21, y_22, y_23)`
/// (`x_i = a_i · u`, `y_ij = c_ij · u`): the polar polytope is `{x_i + max_j |y_ij| ≤ 1}`
/// intersected with the 6-D range of `M`. Each contact's set `{x + |y|_∞ ≤ 1}` is a cone with an
/// apex (`x = 1, y = 0`: the facet contains the whole octahedron), 8 rays (`y = σ (1 − x)`:
/// an octahedron triangle) and 12 two-faces (two `|y_j|` at `1 − x`: an edge); a vertex of the
/// polar polytope lies on (apex, two-face), (ray, ray) or (two-face, apex), 88 combinations,
/// each a 2 × 2 linear system (the two linear conditions of the range of `M`). `None` when the
/// wrenches do not span 6-D or no vertex is found (then the caller's force-closure test has
/// failed); the caller decides force closure with [`pair_may_be_force_closure`] first.
fn pair_epsilon(
    a: &Contact,
    b: &Contact,
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> Option<f64> {
    let rows = pair_rows(a, b, friction, centre, length_m);
    // P = (MᵀM)⁻¹ Mᵀ (6 × 8): u = P z for z in the range of M.
    let mut gram = [[0.0; D]; D];
    for (i, gram_row) in gram.iter_mut().enumerate() {
        for (j, value) in gram_row.iter_mut().enumerate() {
            *value = rows.iter().map(|r| r[i] * r[j]).sum();
        }
    }
    let inverse = invert6(gram)?;
    // Columns of P, one per z coordinate.
    let p: [Wrench; 8] = std::array::from_fn(|k| {
        std::array::from_fn(|i| (0..D).map(|j| inverse[i][j] * rows[k][j]).sum())
    });
    // The two linear conditions of range(M): an orthonormal basis of null(Mᵀ), from the columns
    // of I − M P.
    let mut complement: [[f64; 8]; 8] = std::array::from_fn(|col| {
        std::array::from_fn(|row| {
            let identity = if row == col { 1.0 } else { 0.0 };
            identity - dot(&rows[row], &p[col])
        })
    });
    let mut conditions = [[0.0; 8]; 2];
    for condition in &mut conditions {
        let norm = |v: &[f64; 8]| v.iter().map(|x| x * x).sum::<f64>();
        let best = complement
            .iter()
            .copied()
            .max_by(|x, y| norm(x).total_cmp(&norm(y)))?;
        let length = norm(&best).sqrt();
        if length < 1e-6 {
            return None;
        }
        *condition = best.map(|v| v / length);
        for column in &mut complement {
            let along: f64 = column
                .iter()
                .zip(condition.iter())
                .map(|(x, y)| x * y)
                .sum();
            for (x, y) in column.iter_mut().zip(condition.iter()) {
                *x -= along * y;
            }
        }
    }
    // Column k of W (the conditions) and of P, combined with signs.
    type Combined = ([f64; 2], Wrench);
    let combine = |terms: &[(usize, f64)]| -> Combined {
        let mut w = [0.0; 2];
        let mut u = [0.0; D];
        for &(k, sign) in terms {
            w[0] += sign * conditions[0][k];
            w[1] += sign * conditions[1][k];
            for (ui, pi) in u.iter_mut().zip(&p[k]) {
                *ui += sign * pi;
            }
        }
        (w, u)
    };
    // The largest |u|² over the vertices: z = z0 + s e + t f with W z = 0, where (s, t) must lie
    // on the faces, not only on their affine hulls (`feasible`).
    let mut best_norm2: f64 = 0.0;
    let mut found = false;
    let mut vertex = |(w0, u0): ([f64; 2], Wrench),
                      (we, ue): ([f64; 2], Wrench),
                      (wf, uf): ([f64; 2], Wrench),
                      free_bound: bool| {
        let det = we[0] * wf[1] - we[1] * wf[0];
        // |det| ≤ 1e-12 |we| |wf|, squared (no square roots: this runs 88 times a pair).
        let size2 = (we[0] * we[0] + we[1] * we[1]) * (wf[0] * wf[0] + wf[1] * wf[1]);
        if det * det <= 1e-24 * size2 || det.is_nan() {
            return;
        }
        let s = (-w0[0] * wf[1] + w0[1] * wf[0]) / det;
        let t = (-we[0] * w0[1] + we[1] * w0[0]) / det;
        let feasible = if free_bound {
            s <= 1.0 + TOLERANCE && t.abs() <= (1.0 - s) + TOLERANCE
        } else {
            s <= 1.0 + TOLERANCE && t <= 1.0 + TOLERANCE
        };
        if !feasible {
            return;
        }
        let u: Wrench = std::array::from_fn(|i| u0[i] + s * ue[i] + t * uf[i]);
        found = true;
        best_norm2 = best_norm2.max(dot(&u, &u));
    };
    const TOLERANCE: f64 = 1e-12;
    let signs = |bits: usize| [0, 1, 2].map(|j| if bits >> j & 1 == 1 { -1.0 } else { 1.0 });
    // (ray σ, ray τ): y_1 = σ (1 − x_1), y_2 = τ (1 − x_2); per contact, the parts of z0 and of
    // the ray's direction.
    let rays = |base: usize| -> [(Combined, Combined); 8] {
        std::array::from_fn(|bits| {
            let sigma = signs(bits);
            let offset: [(usize, f64); 3] = std::array::from_fn(|j| (base + 1 + j, sigma[j]));
            let direction: [(usize, f64); 4] = std::array::from_fn(|j| {
                if j == 0 {
                    (base, 1.0)
                } else {
                    (base + j, -sigma[j - 1])
                }
            });
            (combine(&offset), combine(&direction))
        })
    };
    let (first, second) = (rays(0), rays(4));
    for &((w1, u1), e) in &first {
        for &((w2, u2), f) in &second {
            let w0 = [w1[0] + w2[0], w1[1] + w2[1]];
            let u0: Wrench = std::array::from_fn(|i| u1[i] + u2[i]);
            vertex((w0, u0), e, f, false);
        }
    }
    // (apex, two-face) both ways: x_i = 1, y_i = 0; two of y_k at ±(1 − x_k), the third free.
    for (apex, other) in [(0usize, 4usize), (4, 0)] {
        for free in 0..3 {
            let [j, k] = match free {
                0 => [1, 2],
                1 => [0, 2],
                _ => [0, 1],
            };
            for bits in 0..4 {
                let (sj, sk) = (
                    if bits & 1 == 1 { -1.0 } else { 1.0 },
                    if bits & 2 == 2 { -1.0 } else { 1.0 },
                );
                let z0 = combine(&[(apex, 1.0), (other + 1 + j, sj), (other + 1 + k, sk)]);
                let e = combine(&[(other, 1.0), (other + 1 + j, -sj), (other + 1 + k, -sk)]);
                let f = combine(&[(other + 1 + free, 1.0)]);
                vertex(z0, e, f, true);
            }
        }
    }
    (found && best_norm2 > 0.0).then(|| 1.0 / best_norm2.sqrt())
}

/// The rows of [`pair_epsilon`]'s `M`: per contact `a_i` (the unit normal force's wrench) and
/// `c_i1`, `c_i2`, `c_i3` (μ times the tangents, the torsion limit about the normal); contact `i`'s
/// primitive wrenches are `a_i ± c_ij`.
fn pair_rows(
    a: &Contact,
    b: &Contact,
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> [Wrench; 8] {
    let mu = friction.coefficient;
    let torsion = 2.0 / 3.0 * friction.coefficient * friction.patch_radius_m;
    let scale = if length_m > 0.0 { 1.0 / length_m } else { 1.0 };
    let mut rows = [[0.0; D]; 8];
    for (k, contact) in [a, b].into_iter().enumerate() {
        let inward = -contact.outward_normal.normalize_or_zero();
        let (t1, t2) = inward.any_orthonormal_pair();
        let arm = contact.point - centre;
        let wrench = |force: DVec3, extra_torque: DVec3| -> Wrench {
            let torque = (arm.cross(force) + extra_torque) * scale;
            [force.x, force.y, force.z, torque.x, torque.y, torque.z]
        };
        rows[4 * k] = wrench(inward, DVec3::ZERO);
        rows[4 * k + 1] = wrench(mu * t1, DVec3::ZERO);
        rows[4 * k + 2] = wrench(mu * t2, DVec3::ZERO);
        rows[4 * k + 3] = wrench(DVec3::ZERO, torsion * inward);
    }
    rows
}

/// An upper bound of the epsilon [`grasp_quality`] gives two contacts, about a tenth of its cost:
/// the wrench space's support in the ± coordinate directions and for turning either way about the
/// contact line (usually the weakest direction: only the pads' torsion resists it). Every support bounds epsilon, as the ball of radius
/// epsilon lies inside the hull. `None` where [`grasp_quality`] does not use the pair's closed
/// form (then the exact score is as cheap as any bound).
pub fn pair_epsilon_upper_bound(
    a: &Contact,
    b: &Contact,
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> Option<f64> {
    if !pair_structure_applies(friction) {
        return None;
    }
    let rows = pair_rows(a, b, friction, centre, length_m);
    // Contact k's six wrenches a ± c_j: support a·u + max_j |c_j·u|.
    let support = |u: &Wrench| -> f64 {
        (0..2)
            .map(|k| {
                let spread = (1..4)
                    .map(|j| dot(&rows[4 * k + j], u).abs())
                    .fold(0.0, f64::max);
                dot(&rows[4 * k], u) + spread
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let (v, line) = contact_line_twist(a, b, centre, length_m);
    let length = (v.length_squared() + line.length_squared()).sqrt();
    let screw = if length > 0.0 {
        [v.x, v.y, v.z, line.x, line.y, line.z].map(|x| x / length)
    } else {
        [0.0; D]
    };
    let mut bound = f64::INFINITY;
    for sign in [1.0, -1.0] {
        for axis in 0..D {
            let mut u = [0.0; D];
            u[axis] = sign;
            bound = bound.min(support(&u));
        }
        if length > 0.0 {
            bound = bound.min(support(&screw.map(|x| sign * x)));
        }
    }
    bound.is_finite().then_some(bound.max(0.0))
}

/// Turning about the contact line of `a` and `b` itself (not about the parallel axis through
/// the centre): the twist (v, ω) = (ω × (centre − midpoint) / `length_m`, ω) with ω the unit
/// direction from `a` to `b`, against which only the pads' torsion works.
fn contact_line_twist(a: &Contact, b: &Contact, centre: DVec3, length_m: f64) -> (DVec3, DVec3) {
    let line = (b.point - a.point).normalize_or_zero();
    let scale = if length_m > 0.0 { 1.0 / length_m } else { 1.0 };
    let midpoint = 0.5 * (a.point + b.point);
    (scale * line.cross(centre - midpoint), line)
}

/// The inverse of a 6 × 6 matrix (Gauss–Jordan with partial pivoting), `None` when (nearly)
/// singular.
fn invert6(mut m: [[f64; D]; D]) -> Option<[[f64; D]; D]> {
    let mut inverse: [[f64; D]; D] =
        std::array::from_fn(|i| std::array::from_fn(|j| if i == j { 1.0 } else { 0.0 }));
    let size = m
        .iter()
        .flat_map(|r| r.iter())
        .fold(0.0_f64, |a, v| a.max(v.abs()));
    for c in 0..D {
        let pivot = (c..D).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if m[pivot][c].abs() <= 1e-14 * size || m[pivot][c].is_nan() {
            return None;
        }
        m.swap(c, pivot);
        inverse.swap(c, pivot);
        let factor = 1.0 / m[c][c];
        for j in 0..D {
            m[c][j] *= factor;
            inverse[c][j] *= factor;
        }
        for r in 0..D {
            if r != c {
                let k = m[r][c];
                if k != 0.0 {
                    for j in 0..D {
                        m[r][j] -= k * m[c][j];
                        inverse[r][j] -= k * inverse[c][j];
                    }
                }
            }
        }
    }
    Some(inverse)
}

/// The sides of the polyhedral friction cones' section at unit normal force (the regular
/// polygon with vertices at μ (cos 2πk/m, sin 2πk/m)), for many cone tests: each side's outward
/// unit normal and their distance from the centre (the apothem μ cos(π/m)).
#[derive(Debug, Clone)]
pub struct ConeSides {
    normals: Vec<(f64, f64)>,
    apothem: f64,
}

impl ConeSides {
    /// The sides of `friction`'s cones (at least three).
    pub fn new(friction: &FrictionModel) -> Self {
        Self {
            normals: side_normals(friction).collect(),
            apothem: apothem(friction),
        }
    }
}

/// The outward unit normals (cos, sin) of the cones' section's sides, at least three, each
/// computed as it is taken.
fn side_normals(friction: &FrictionModel) -> impl Iterator<Item = (f64, f64)> {
    let edges = friction.cone_edges.max(3);
    (0..edges).map(move |k| {
        let angle = std::f64::consts::PI * (2 * k + 1) as f64 / edges as f64;
        let (sin, cos) = angle.sin_cos();
        (cos, sin)
    })
}

/// The distance of the cones' section's sides from its centre, μ cos(π/m).
fn apothem(friction: &FrictionModel) -> f64 {
    let edges = friction.cone_edges.max(3);
    friction.coefficient * (std::f64::consts::PI / edges as f64).cos()
}

/// Whether `direction` (any length) lies strictly inside the polyhedral friction cone of
/// [`primitive_wrenches`] about the unit `inward` normal, whose section's sides have the unit
/// normals `sides` at `apothem` from its centre.
fn inside_cone(
    direction: DVec3,
    inward: DVec3,
    apothem: f64,
    mut sides: impl Iterator<Item = (f64, f64)>,
) -> bool {
    let (t1, t2) = inward.any_orthonormal_pair();
    let along = direction.dot(inward);
    if along <= 0.0 {
        return false;
    }
    let (x, y) = (direction.dot(t1) / along, direction.dot(t2) / along);
    sides.all(|(cos, sin)| x * cos + y * sin < apothem)
}

/// The closed-form force-closure test of two contacts (Nguyen 1988): two soft-finger contacts
/// are force closure if and only if the line joining them lies strictly inside both friction
/// cones (here the polyhedral ones); two point contacts (no torsional patch) never are, nor are
/// frictionless ones. `false` means certainly not force closure; `true` that the 6-D test
/// decides (it agrees but for points within the joggle of a cone's boundary). Computes the
/// cones' sides as it tests them, allocating nothing (one grasp's test: the dataset's poses).
pub fn pair_may_be_force_closure(contacts: &[Contact], friction: &FrictionModel) -> bool {
    let apothem = apothem(friction);
    pair_cone_test(contacts, friction, |direction, inward| {
        inside_cone(direction, inward, apothem, side_normals(friction))
    })
}

/// [`pair_may_be_force_closure`] with the cones' sides computed already (`ConeSides::new` of
/// `friction`: a sine and cosine per side, most of the test's cost, once for many pairs).
pub fn pair_may_be_force_closure_with(
    contacts: &[Contact],
    friction: &FrictionModel,
    sides: &ConeSides,
) -> bool {
    pair_cone_test(contacts, friction, |direction, inward| {
        inside_cone(
            direction,
            inward,
            sides.apothem,
            sides.normals.iter().copied(),
        )
    })
}

/// [`pair_may_be_force_closure`] with `inside(direction, inward)` the cone test.
fn pair_cone_test(
    contacts: &[Contact],
    friction: &FrictionModel,
    inside: impl Fn(DVec3, DVec3) -> bool,
) -> bool {
    let [a, b] = contacts else {
        return true;
    };
    let line = b.point - a.point;
    if line.length_squared() <= 1e-24 {
        return true;
    }
    if friction.coefficient <= 0.0 || friction.patch_radius_m <= 0.0 {
        return false;
    }
    let inward = |c: &Contact| -c.outward_normal.normalize_or_zero();
    inside(line, inward(a)) && inside(-line, inward(b))
}

/// The support `max_i ⟨points_i, u⟩` of the points in direction `u`.
pub fn support(points: &[Wrench], u: &Wrench) -> f64 {
    points
        .iter()
        .map(|p| dot(p, u))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// An upper bound of [`hull_epsilon`] of `points` (at most 64) by climbing the polar polytope
/// `{u : p · u ≤ 1 for every point p}`, whose farthest vertex from the origin is at distance
/// 1 / epsilon: from `start` (any length; its support scales it onto the boundary) along the
/// boundary, each step moving `u` along its own part orthogonal to the constraints met so far
/// (which lengthens it) until the next constraint stops it, at most `steps` times or until six
/// constraints pin `u` to a vertex. The bound is the support in the final direction, an upper
/// bound whatever the path (the ball of radius epsilon lies inside the hull); at the farthest
/// vertex it is exact, up to rounding (a few ulps either side). +∞ (no bound) for no points,
/// more than 64, or a zero or non-finite start; 0 when the start's support is not positive
/// (the origin is then outside the hull).
pub fn polar_ascent_bound(points: &[Wrench], start: &Wrench, steps: usize) -> f64 {
    let length = dot(start, start).sqrt();
    if !(length > 0.0 && length.is_finite()) || points.is_empty() || points.len() > 64 {
        return f64::INFINITY;
    }
    let direction = start.map(|v| v / length);
    let (mut first, mut h) = (0, f64::NEG_INFINITY);
    for (i, p) in points.iter().enumerate() {
        let along = dot(p, &direction);
        if along > h {
            (first, h) = (i, along);
        }
    }
    if !(h > 0.0 && h.is_finite()) {
        return h.max(0.0);
    }
    let mut u = direction.map(|v| v / h);
    // The points' squared lengths, for the tests of nearly zero rates and rows.
    let mut squares = [0.0; 64];
    for (square, p) in squares.iter_mut().zip(points) {
        *square = dot(p, p);
    }
    // An orthonormal basis of the constraints met (Gram–Schmidt), and which they are.
    let mut basis = [[0.0; D]; D];
    let mut rank = 0;
    let mut met = 0u64;
    // Adds constraint i to the basis; false when it is (nearly) dependent on those met.
    let add = |i: usize, basis: &mut [Wrench; D], rank: &mut usize, met: &mut u64| -> bool {
        let mut row = points[i];
        for b in basis.iter().take(*rank) {
            let along = dot(&row, b);
            for (r, b) in row.iter_mut().zip(b) {
                *r -= along * b;
            }
        }
        let norm = dot(&row, &row).sqrt();
        let size = squares[i].sqrt();
        if !exceeds(norm, 1e-9 * size) || *rank >= D {
            return false;
        }
        basis[*rank] = row.map(|v| v / norm);
        *rank += 1;
        *met |= 1 << i;
        true
    };
    if !add(first, &mut basis, &mut rank, &mut met) {
        return h;
    }
    for _ in 0..steps {
        if rank == D {
            break;
        }
        let mut g = u;
        for b in &basis[..rank] {
            let along = dot(&g, b);
            for (x, b) in g.iter_mut().zip(b) {
                *x -= along * b;
            }
        }
        let gg = dot(&g, &g);
        if !exceeds(gg, 1e-20 * dot(&u, &u)) {
            break;
        }
        // The nearest constraint along g (those not met that g heads towards).
        let mut step = f64::INFINITY;
        let mut next = None;
        for (i, p) in points.iter().enumerate() {
            if met & (1 << i) != 0 {
                continue;
            }
            let rate = dot(p, &g);
            if !exceeds(rate, 1e-12 * (gg * squares[i]).sqrt()) {
                continue;
            }
            let t = (1.0 - dot(p, &u)).max(0.0) / rate;
            if t < step {
                (step, next) = (t, Some(i));
            }
        }
        // None: the polytope is unbounded along g (epsilon 0); the bound stays valid.
        let Some(i) = next else { break };
        for (x, g) in u.iter_mut().zip(&g) {
            *x += step * g;
        }
        if !add(i, &mut basis, &mut rank, &mut met) {
            break;
        }
    }
    let length = dot(&u, &u).sqrt();
    if !(length > 0.0 && length.is_finite()) {
        return h;
    }
    support(points, &u.map(|v| v / length)).min(h).max(0.0)
}

/// Whether `x > threshold`, false when either is NaN.
fn exceeds(x: f64, threshold: f64) -> bool {
    x.partial_cmp(&threshold) == Some(std::cmp::Ordering::Greater)
}

/// A tighter upper bound of the epsilon [`grasp_quality`] gives two contacts than
/// [`pair_epsilon_upper_bound`], about as costly: [`polar_ascent_bound`] on the pair's twelve
/// primitive wrenches from the weaker of that bound's twists about the contact line. Mostly
/// exact (the koala's two-finger ranking then scores 133 pairs exactly instead of 4,728), but
/// not always below the cheap bound: take the smaller. `None` where [`grasp_quality`] does not
/// use the pair's closed form.
pub fn pair_epsilon_refined_bound(
    a: &Contact,
    b: &Contact,
    friction: &FrictionModel,
    centre: DVec3,
    length_m: f64,
) -> Option<f64> {
    if !pair_structure_applies(friction) {
        return None;
    }
    let rows = pair_rows(a, b, friction, centre, length_m);
    let wrenches: [Wrench; 12] = std::array::from_fn(|n| {
        let (k, j, sign) = (n / 6, 1 + n % 6 / 2, if n % 2 == 0 { 1.0 } else { -1.0 });
        std::array::from_fn(|i| rows[4 * k][i] + sign * rows[4 * k + j][i])
    });
    let (v, line) = contact_line_twist(a, b, centre, length_m);
    let screw = [v.x, v.y, v.z, line.x, line.y, line.z];
    let twists = [screw, screw.map(|x| -x)];
    let [plus, minus] = twists.map(|twist| support(&wrenches, &twist));
    let start = if plus <= minus { twists[0] } else { twists[1] };
    Some(polar_ascent_bound(&wrenches, &start, D))
}

/// A facet of the 6-D hull: its vertices (sorted point indices) and its outward plane
/// `normal · x = offset` (unit normal).
#[derive(Debug, Clone, Copy)]
struct Facet {
    vertices: [usize; D],
    normal: Wrench,
    offset: f64,
}

/// The dot product of two wrenches, summed in coordinate order.
pub(crate) fn dot(a: &Wrench, b: &Wrench) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn sub(a: &Wrench, b: &Wrench) -> Wrench {
    std::array::from_fn(|i| a[i] - b[i])
}

/// A unit vector orthogonal to the five rows (Gaussian elimination with full pivoting), or
/// `None` when they are (nearly) dependent.
fn null_vector(mut rows: [Wrench; D - 1], tiny: f64) -> Option<Wrench> {
    let mut columns: [usize; D] = std::array::from_fn(|i| i);
    for r in 0..D - 1 {
        let (mut best, mut pivot_row, mut pivot_column) = (0.0, r, r);
        for (i, row) in rows.iter().enumerate().skip(r) {
            for (j, value) in row.iter().enumerate().skip(r) {
                if value.abs() > best {
                    (best, pivot_row, pivot_column) = (value.abs(), i, j);
                }
            }
        }
        if best <= tiny {
            return None;
        }
        rows.swap(r, pivot_row);
        if pivot_column != r {
            for row in rows.iter_mut() {
                row.swap(r, pivot_column);
            }
            columns.swap(r, pivot_column);
        }
        let pivot = rows[r];
        for row in rows.iter_mut().skip(r + 1) {
            let factor = row[r] / pivot[r];
            if factor != 0.0 {
                for j in r..D {
                    row[j] -= factor * pivot[j];
                }
            }
        }
    }
    let mut x = [0.0; D];
    x[D - 1] = 1.0;
    for r in (0..D - 1).rev() {
        let sum: f64 = (r + 1..D).map(|j| rows[r][j] * x[j]).sum();
        x[r] = -sum / rows[r][r];
    }
    let mut normal = [0.0; D];
    for (k, &column) in columns.iter().enumerate() {
        normal[column] = x[k];
    }
    let length = dot(&normal, &normal).sqrt();
    if !(length.is_finite() && length > 0.0) {
        return None;
    }
    Some(normal.map(|v| v / length))
}

/// The facet through `vertices`, oriented away from `interior`.
fn facet(points: &[Wrench], vertices: [usize; D], interior: &Wrench, tiny: f64) -> Option<Facet> {
    let origin = points[vertices[0]];
    let rows: [Wrench; D - 1] = std::array::from_fn(|k| sub(&points[vertices[k + 1]], &origin));
    let mut normal = null_vector(rows, tiny)?;
    let mut offset = dot(&normal, &origin);
    if dot(&normal, interior) > offset {
        normal = normal.map(|v| -v);
        offset = -offset;
    }
    Some(Facet {
        vertices,
        normal,
        offset,
    })
}

/// Relative size of the joggle (as qhull's `QJ`): smaller ones leave facets through nearly
/// dependent points on exactly degenerate input (a cube's corners).
const JOGGLE: f64 = 1e-7;

/// SplitMix64 step, for the deterministic joggle.
fn mix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// The joggled copy of `points` and their scale (largest coordinate), or `None` when there are
/// too few or they are all zero.
fn joggled(points: &[Wrench]) -> Option<(Vec<Wrench>, f64)> {
    if points.len() <= D {
        return None;
    }
    let scale = points
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    if !(scale.is_finite() && scale > 0.0) {
        return None;
    }
    let mut state = 0x5EED_u64;
    let points = points
        .iter()
        .map(|p| p.map(|v| v + JOGGLE * scale * mix(&mut state)))
        .collect();
    Some((points, scale))
}

/// An initial simplex: the farthest point from the origin, then repeatedly the point farthest
/// from the affine hull of those chosen (Gram–Schmidt on the differences); `None` when the points
/// span fewer than 6 dimensions beyond the joggle (some wrench is then unresisted).
fn initial_simplex(points: &[Wrench], scale: f64) -> Option<[usize; D + 1]> {
    let first = (0..points.len())
        .max_by(|&a, &b| dot(&points[a], &points[a]).total_cmp(&dot(&points[b], &points[b])))?;
    let mut simplex = [first; D + 1];
    let mut basis: [Wrench; D] = [[0.0; D]; D];
    for k in 0..D {
        let mut best: Option<(f64, usize, Wrench)> = None;
        for (i, point) in points.iter().enumerate() {
            if simplex[..=k].contains(&i) {
                continue;
            }
            let mut residual = sub(point, &points[first]);
            for b in &basis[..k] {
                let along = dot(&residual, b);
                for (r, b) in residual.iter_mut().zip(b) {
                    *r -= along * b;
                }
            }
            let length = dot(&residual, &residual).sqrt();
            if best.as_ref().is_none_or(|(l, _, _)| length > *l) {
                best = Some((length, i, residual));
            }
        }
        let (length, index, residual) = best?;
        if length < 1e-7 * scale {
            return None;
        }
        simplex[k + 1] = index;
        basis[k] = residual.map(|v| v / length);
    }
    Some(simplex)
}

/// The distance from the origin to the nearest facet of the convex hull of `points` when the
/// origin is strictly inside it; `None` when it is not, or when the points do not span 6-D.
///
/// Only the part of the hull near the origin is built, as the expanding-polytope algorithm (EPA)
/// does for penetration depths: starting from a simplex of the points, the current polytope's
/// facet nearest the origin is tested against the points' support in its normal direction; if no
/// point lies beyond it (within 1e-10 of the scale) it is a facet of the full hull and, as the
/// polytope lies inside the hull, the nearest one; else the support point is added
/// (beneath–beyond) and the search goes on. A nearest facet with the origin on its inner side
/// only at or below zero distance proves the origin outside. Far fewer facets are built than for
/// the whole hull.
pub fn hull_epsilon(points: &[Wrench]) -> Option<f64> {
    if points.len() > 128 {
        return hull_epsilon_full(points);
    }
    let (points, scale) = joggled(points)?;
    match expanding_hull(&points, scale) {
        Expansion::Epsilon(epsilon) => epsilon,
        // Bookkeeping that does not close up (rounding on nearly degenerate input): the whole
        // hull decides.
        Expansion::Inconsistent => hull_epsilon_full_joggled(&points, scale),
    }
}

/// The outcome of [`expanding_hull`].
enum Expansion {
    /// The answer of [`hull_epsilon`].
    Epsilon(Option<f64>),
    /// The facets' adjacency did not close up.
    Inconsistent,
}

/// A facet of the expanding polytope with its neighbours: `neighbours[k]` shares every vertex
/// but `vertices[k]`.
#[derive(Debug, Clone, Copy)]
struct LinkedFacet {
    vertices: [usize; D],
    neighbours: [usize; D],
    normal: Wrench,
    offset: f64,
    alive: bool,
}

/// The expanding polytope of [`hull_epsilon`] on joggled points (at most 128).
///
/// Each facet knows its neighbours, so a new facet (a horizon ridge and the added point) gets
/// its plane as the combination of the planes of the two facets that met at the ridge (the
/// visible one and the hidden one: every combination contains the ridge, and one contains the
/// point) instead of solving for it; the new facets' neighbours are each other (matched by
/// their ridges through the point) and the hidden facet.
fn expanding_hull(points: &[Wrench], scale: f64) -> Expansion {
    let tiny = 1e-12 * scale;
    let visible_eps = 1e-12 * scale;
    let converged = 1e-10 * scale;
    let Some(simplex) = initial_simplex(points, scale) else {
        return Expansion::Epsilon(None);
    };
    let interior: Wrench = std::array::from_fn(|k| {
        simplex.iter().map(|&i| points[i][k]).sum::<f64>() / (D + 1) as f64
    });
    let mut facets: Vec<LinkedFacet> = Vec::with_capacity(256);
    // Facet `skip` omits simplex vertex `skip`; across its vertex `simplex[t]` lies facet `t`.
    for skip in 0..=D {
        let mut vertices = [0; D];
        let mut neighbours = [0; D];
        let mut n = 0;
        for (k, &index) in simplex.iter().enumerate() {
            if k != skip {
                vertices[n] = index;
                neighbours[n] = k;
                n += 1;
            }
        }
        let Some(plane) = facet(points, vertices, &interior, tiny) else {
            return Expansion::Epsilon(None);
        };
        facets.push(LinkedFacet {
            vertices,
            neighbours,
            normal: plane.normal,
            offset: plane.offset,
            alive: true,
        });
    }
    let mut visible: Vec<usize> = Vec::with_capacity(64);
    let mut created: Vec<usize> = Vec::with_capacity(64);
    let mut ridges: Vec<(u128, usize, usize)> = Vec::with_capacity(256);
    // The facets of the current polytope (indices into `facets`).
    let mut alive: Vec<usize> = (0..=D).collect();
    loop {
        let Some(nearest) = alive
            .iter()
            .copied()
            .min_by(|&a, &b| facets[a].offset.total_cmp(&facets[b].offset))
        else {
            return Expansion::Inconsistent;
        };
        let normal = facets[nearest].normal;
        let Some((index, support)) = points
            .iter()
            .enumerate()
            .map(|(i, p)| (i, dot(&normal, p)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return Expansion::Epsilon(None);
        };
        if support - facets[nearest].offset <= converged {
            // The plane through the facet's own vertices (the combined planes carry rounding).
            let epsilon = facet(points, facets[nearest].vertices, &interior, tiny)
                .map_or(facets[nearest].offset, |f| f.offset);
            return Expansion::Epsilon((epsilon > 0.0).then_some(epsilon));
        }
        let point = points[index];
        visible.clear();
        alive.retain(|&f| {
            let candidate = &mut facets[f];
            let seen = dot(&candidate.normal, &point) - candidate.offset > visible_eps;
            if seen {
                candidate.alive = false;
                visible.push(f);
            }
            !seen
        });
        created.clear();
        for &f in &visible {
            let old = facets[f];
            for k in 0..D {
                let hidden = old.neighbours[k];
                let Some(&across) = facets.get(hidden) else {
                    return Expansion::Inconsistent;
                };
                if !across.alive {
                    continue;
                }
                // The horizon ridge: `old` without vertex k; the new facet puts the point there.
                let lambda = dot(&old.normal, &point) - old.offset;
                let mu = (across.offset - dot(&across.normal, &point)).max(0.0);
                let mut normal: Wrench =
                    std::array::from_fn(|i| lambda * across.normal[i] + mu * old.normal[i]);
                let mut offset = lambda * across.offset + mu * old.offset;
                let length = dot(&normal, &normal).sqrt();
                if !(length.is_finite() && length > tiny) {
                    return Expansion::Inconsistent;
                }
                normal = normal.map(|v| v / length);
                offset /= length;
                let mut vertices = old.vertices;
                vertices[k] = index;
                let mut neighbours = [usize::MAX; D];
                neighbours[k] = hidden;
                let new = facets.len();
                let Some(slot) = across.neighbours.iter().position(|&g| g == f) else {
                    return Expansion::Inconsistent;
                };
                facets[hidden].neighbours[slot] = new;
                facets.push(LinkedFacet {
                    vertices,
                    neighbours,
                    normal,
                    offset,
                    alive: true,
                });
                created.push(new);
            }
        }
        // The new facets' other ridges all contain the point: each is shared by two new facets,
        // matched by their vertex masks in a small open-addressing table.
        let entries = created.len() * (D - 1);
        let size = (2 * entries).next_power_of_two().max(16);
        ridges.clear();
        ridges.resize(size, (0, usize::MAX, 0));
        let shift = 64 - size.trailing_zeros();
        let mut matched = 0;
        for &f in &created {
            let vertices = facets[f].vertices;
            let all = vertices.iter().fold(0u128, |m, &v| m | 1u128 << v);
            for (j, &v) in vertices.iter().enumerate() {
                if v == index {
                    continue;
                }
                let mask = all & !(1u128 << v);
                let folded = (mask as u64) ^ ((mask >> 64) as u64);
                let mut slot = (folded.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> shift) as usize;
                loop {
                    let (key, other, other_j) = ridges[slot];
                    if key == 0 {
                        ridges[slot] = (mask, f, j);
                        break;
                    }
                    if key == mask {
                        if other == usize::MAX || other == f {
                            return Expansion::Inconsistent;
                        }
                        facets[f].neighbours[j] = other;
                        facets[other].neighbours[other_j] = f;
                        // A third facet on this ridge would be inconsistent.
                        ridges[slot].1 = usize::MAX;
                        matched += 2;
                        break;
                    }
                    slot = (slot + 1) & (size - 1);
                }
            }
        }
        if matched != entries {
            return Expansion::Inconsistent;
        }
        alive.extend_from_slice(&created);
    }
}

/// [`hull_epsilon`] by building the whole hull (beneath–beyond over every point): for more than
/// 128 points, and as the reference in tests.
fn hull_epsilon_full(points: &[Wrench]) -> Option<f64> {
    let (points, scale) = joggled(points)?;
    hull_epsilon_full_joggled(&points, scale)
}

/// [`hull_epsilon_full`] on points already joggled, of scale `scale`.
fn hull_epsilon_full_joggled(points: &[Wrench], scale: f64) -> Option<f64> {
    let tiny = 1e-12 * scale;
    // Wrenches spanning fewer than 6 dimensions (beyond the joggle) leave some wrench
    // unresisted: no force closure (`initial_simplex` is then `None`).
    let simplex = initial_simplex(points, scale)?;
    let interior: Wrench = std::array::from_fn(|k| {
        simplex.iter().map(|&i| points[i][k]).sum::<f64>() / (D + 1) as f64
    });
    let mut facets: Vec<Facet> = Vec::with_capacity(64);
    for skip in 0..=D {
        let mut vertices = [0; D];
        let mut n = 0;
        for (k, &index) in simplex.iter().enumerate() {
            if k != skip {
                vertices[n] = index;
                n += 1;
            }
        }
        vertices.sort_unstable();
        facets.push(facet(points, vertices, &interior, tiny)?);
    }

    let mut ridges: Vec<[usize; D - 1]> = Vec::new();
    for (index, point) in points.iter().enumerate() {
        if simplex.contains(&index) {
            continue;
        }
        let visible_eps = 1e-12 * scale;
        ridges.clear();
        let mut any = false;
        facets.retain(|f| {
            let visible = dot(&f.normal, point) - f.offset > visible_eps;
            if visible {
                any = true;
                for skip in 0..D {
                    let mut ridge = [0; D - 1];
                    let mut n = 0;
                    for (k, &v) in f.vertices.iter().enumerate() {
                        if k != skip {
                            ridge[n] = v;
                            n += 1;
                        }
                    }
                    ridges.push(ridge);
                }
            }
            !visible
        });
        if !any {
            continue;
        }
        // Ridges seen once bound the visible region (the horizon); ridges seen twice lie inside.
        ridges.sort_unstable();
        let mut i = 0;
        while i < ridges.len() {
            let mut j = i + 1;
            while j < ridges.len() && ridges[j] == ridges[i] {
                j += 1;
            }
            if j - i == 1 {
                let ridge = ridges[i];
                let mut vertices = [0; D];
                vertices[..D - 1].copy_from_slice(&ridge);
                vertices[D - 1] = index;
                vertices.sort_unstable();
                facets.push(facet(points, vertices, &interior, tiny)?);
            }
            i = j;
        }
    }
    let epsilon = facets
        .iter()
        .map(|f| f.offset)
        .fold(f64::INFINITY, f64::min);
    (epsilon.is_finite() && epsilon > 0.0).then_some(epsilon)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn contact(point: [f64; 3], outward: [f64; 3]) -> Contact {
        Contact {
            point: DVec3::from_array(point),
            outward_normal: DVec3::from_array(outward).normalize(),
        }
    }

    /// Two fingers squeezing a 5 cm box across x through its centre.
    fn antipodal() -> [Contact; 2] {
        [
            contact([0.025, 0.0, 0.0], [1.0, 0.0, 0.0]),
            contact([-0.025, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        ]
    }

    const RADIUS: f64 = 0.0433;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn antipodal_box_grasp_is_force_closure() {
        let q = grasp_quality(&antipodal(), &FrictionModel::default(), DVec3::ZERO, RADIUS);
        assert!(q.force_closure, "{q:?}");
        assert!(q.epsilon > 0.0);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn point_contacts_cannot_resist_torque_about_their_line() {
        let point = FrictionModel {
            patch_radius_m: 0.0,
            ..FrictionModel::default()
        };
        let q = grasp_quality(&antipodal(), &point, DVec3::ZERO, RADIUS);
        assert!(!q.force_closure, "{q:?}");
        // Three point contacts around a cylinder do.
        let three: Vec<Contact> = (0..3)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 3.0;
                contact(
                    [0.03 * a.cos(), 0.03 * a.sin(), 0.0],
                    [a.cos(), a.sin(), 0.0],
                )
            })
            .collect();
        assert!(grasp_quality(&three, &point, DVec3::ZERO, RADIUS).force_closure);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn two_contacts_on_one_face_are_not_force_closure() {
        let same_face = [
            contact([0.025, 0.01, 0.0], [1.0, 0.0, 0.0]),
            contact([0.025, -0.01, 0.0], [1.0, 0.0, 0.0]),
        ];
        let q = grasp_quality(&same_face, &FrictionModel::default(), DVec3::ZERO, RADIUS);
        assert!(!q.force_closure);
        assert_eq!(q.epsilon, 0.0);
        // Nor without friction, even antipodal.
        let frictionless = FrictionModel {
            coefficient: 0.0,
            ..FrictionModel::default()
        };
        assert!(!grasp_quality(&antipodal(), &frictionless, DVec3::ZERO, RADIUS).force_closure);
        // Nor when the contact line leaves the friction cones (contacts offset sideways by more
        // than μ times the width).
        let sheared = [
            contact([0.025, 0.04, 0.0], [1.0, 0.0, 0.0]),
            contact([-0.025, -0.04, 0.0], [-1.0, 0.0, 0.0]),
        ];
        let q = grasp_quality(&sheared, &FrictionModel::default(), DVec3::ZERO, RADIUS);
        assert!(!q.force_closure, "{q:?}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn epsilon_grows_with_friction() {
        let mut last = 0.0;
        for mu in [0.2, 0.4, 0.6, 0.8] {
            let friction = FrictionModel {
                coefficient: mu,
                ..FrictionModel::default()
            };
            let q = grasp_quality(&antipodal(), &friction, DVec3::ZERO, RADIUS);
            assert!(q.force_closure);
            assert!(q.epsilon > last, "μ {mu}: {} ≤ {last}", q.epsilon);
            last = q.epsilon;
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn hull_epsilon_of_a_cross_polytope_is_its_inradius() {
        // ±e_k: the facets are at distance 1/√6.
        let mut points = Vec::new();
        for k in 0..D {
            for sign in [1.0, -1.0] {
                let mut p = [0.0; D];
                p[k] = sign;
                points.push(p);
            }
        }
        let epsilon = hull_epsilon(&points).expect("inside");
        assert!((epsilon - 1.0 / 6f64.sqrt()).abs() < 1e-6, "{epsilon}");
        // Shifted so the origin is outside.
        let shifted: Vec<Wrench> = points
            .iter()
            .map(|p| {
                let mut q = *p;
                q[0] += 2.0;
                q
            })
            .collect();
        assert!(hull_epsilon(&shifted).is_none());
        // A cube's 64 corners: facets at distance 1.
        let corners: Vec<Wrench> = (0..64u32)
            .map(|bits| std::array::from_fn(|k| if bits >> k & 1 == 1 { 1.0 } else { -1.0 }))
            .collect();
        let epsilon = hull_epsilon(&corners).expect("inside");
        assert!((epsilon - 1.0).abs() < 1e-5, "{epsilon}");
    }

    /// A random unit vector.
    fn unit(state: &mut u64) -> DVec3 {
        loop {
            let v = DVec3::new(mix(state), mix(state), mix(state));
            if v.length() > 0.05 && v.length() < 0.5 {
                return v.normalize();
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_partial_hull_agrees_with_the_whole_hull() {
        let mut state = 11u64;
        // Random point clouds around the origin.
        for n in [8, 12, 18, 30, 60] {
            for _ in 0..10 {
                let points: Vec<Wrench> = (0..n)
                    .map(|_| std::array::from_fn(|_| mix(&mut state) + 0.1))
                    .collect();
                let (fast, full) = (hull_epsilon(&points), hull_epsilon_full(&points));
                match (fast, full) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < 1e-8, "{n}: {a} vs {b}"),
                    (None, None) => {}
                    other => panic!("{n}: {other:?}"),
                }
            }
        }
        // Wrenches of random pairs and triples of contacts on a 5 cm ball.
        let friction = FrictionModel::default();
        for count in [2, 3] {
            for _ in 0..100 {
                let contacts: Vec<Contact> = (0..count)
                    .map(|_| {
                        let n = unit(&mut state);
                        Contact {
                            point: 0.025 * n,
                            outward_normal: (n + 0.3 * unit(&mut state)).normalize(),
                        }
                    })
                    .collect();
                let wrenches = primitive_wrenches(&contacts, &friction, DVec3::ZERO, RADIUS);
                let (fast, full) = (hull_epsilon(&wrenches), hull_epsilon_full(&wrenches));
                match (fast, full) {
                    (Some(a), Some(b)) => assert!((a - b).abs() < 1e-8, "{a} vs {b}"),
                    (None, None) => {}
                    (a, b) => {
                        // Only at the boundary, within the joggle.
                        let e = a.or(b).unwrap_or(0.0);
                        assert!(e < 1e-6, "{a:?} vs {b:?}");
                    }
                }
            }
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_closed_form_pair_test_agrees_with_the_wrench_hull() {
        let mut state = 5u64;
        let friction = FrictionModel::default();
        let (mut inside, mut outside) = (0, 0);
        for _ in 0..2000 {
            // Nearly antipodal contacts across a 5 cm box, tilted and sheared at random.
            let a = DVec3::new(0.025, 0.02 * mix(&mut state), 0.02 * mix(&mut state));
            let b = DVec3::new(-0.025, 0.02 * mix(&mut state), 0.02 * mix(&mut state));
            let tilt = |state: &mut u64, n: DVec3| (n + 0.8 * mix(state) * unit(state)).normalize();
            let contacts = [
                Contact {
                    point: a,
                    outward_normal: tilt(&mut state, DVec3::X),
                },
                Contact {
                    point: b,
                    outward_normal: tilt(&mut state, -DVec3::X),
                },
            ];
            let closed = pair_may_be_force_closure(&contacts, &friction);
            let wrenches = primitive_wrenches(&contacts, &friction, DVec3::ZERO, RADIUS);
            let hull = hull_epsilon(&wrenches).is_some_and(|e| e > MIN_EPSILON);
            if closed {
                inside += 1;
            } else {
                outside += 1;
            }
            assert_eq!(closed, hull, "{contacts:?}");
        }
        assert!(inside > 200 && outside > 200, "{inside} / {outside}");
    }

    /// Epsilon by every 6-subset of the points whose plane has all points on one side (no
    /// joggle): the reference for the pair formula.
    fn brute_force_epsilon(points: &[Wrench]) -> Option<f64> {
        let n = points.len();
        let mut best = f64::INFINITY;
        let mut subset: [usize; D] = std::array::from_fn(|i| i);
        loop {
            let origin = points[subset[0]];
            let rows: [Wrench; D - 1] =
                std::array::from_fn(|k| sub(&points[subset[k + 1]], &origin));
            if let Some(normal) = null_vector(rows, 1e-13) {
                let offset = dot(&normal, &origin);
                let sides: Vec<f64> = points.iter().map(|p| dot(&normal, p) - offset).collect();
                if sides.iter().all(|&s| s <= 1e-12) {
                    best = best.min(offset);
                } else if sides.iter().all(|&s| s >= -1e-12) {
                    best = best.min(-offset);
                }
            }
            let mut i = D;
            let mut advanced = false;
            while i > 0 {
                i -= 1;
                if subset[i] < n - D + i {
                    subset[i] += 1;
                    for j in i + 1..D {
                        subset[j] = subset[j - 1] + 1;
                    }
                    advanced = true;
                    break;
                }
            }
            if !advanced {
                break;
            }
        }
        (best > 0.0 && best.is_finite()).then_some(best)
    }

    /// Round `round`'s random pair: a friction model (three coefficients × three patches), nearly
    /// antipodal contacts across a box of random width up to `offset_m` off the centre, tilted at
    /// random (every tenth exactly antipodal on the centre line: degenerate hulls), and the
    /// torque length.
    fn random_pair(
        state: &mut u64,
        round: usize,
        offset_m: f64,
    ) -> (FrictionModel, [Contact; 2], f64) {
        let friction = FrictionModel {
            coefficient: [0.5, 0.3, 0.9][round % 3],
            patch_radius_m: [0.005, 0.002, 0.01][round / 3 % 3],
            ..FrictionModel::default()
        };
        let width = 0.01 + 0.08 * (mix(state) + 0.5);
        let offset = DVec3::new(0.0, offset_m * mix(state), offset_m * mix(state));
        let a = DVec3::new(0.5 * width, 0.01 * mix(state), 0.01 * mix(state));
        let b = DVec3::new(-0.5 * width, 0.01 * mix(state), 0.01 * mix(state));
        let tilt = |state: &mut u64, n: DVec3| (n + 0.4 * mix(state) * unit(state)).normalize();
        let mut contacts = [
            Contact {
                point: a + offset,
                outward_normal: tilt(state, DVec3::X),
            },
            Contact {
                point: b + offset,
                outward_normal: tilt(state, -DVec3::X),
            },
        ];
        if round.is_multiple_of(10) {
            contacts[0].point = DVec3::new(0.5 * width, 0.0, 0.0);
            contacts[1].point = DVec3::new(-0.5 * width, 0.0, 0.0);
            contacts[0].outward_normal = DVec3::X;
            contacts[1].outward_normal = -DVec3::X;
        }
        let length = 0.03 + 0.1 * (mix(state) + 0.5);
        (friction, contacts, length)
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_pair_formula_equals_the_hull_on_random_pairs() {
        let mut state = 17u64;
        let mut compared = 0;
        for round in 0..600 {
            let (friction, contacts, length) = random_pair(&mut state, round, 0.03);
            if !pair_may_be_force_closure(&contacts, &friction) {
                continue;
            }
            let wrenches = primitive_wrenches(&contacts, &friction, DVec3::ZERO, length);
            let exact = brute_force_epsilon(&wrenches).expect("force closure");
            let fast = pair_epsilon(&contacts[0], &contacts[1], &friction, DVec3::ZERO, length)
                .expect("pair epsilon");
            assert!(
                (fast - exact).abs() <= 1e-9 * exact,
                "{contacts:?}: {fast} vs {exact}"
            );
            // The joggled hull agrees within its joggle.
            let hull = hull_epsilon(&wrenches).expect("hull");
            assert!((hull - exact).abs() <= 1e-6, "{hull} vs {exact}");
            compared += 1;
        }
        assert!(compared > 300, "{compared}");
    }

    /// The cheap pair bound never falls below the exact epsilon, whatever the offset and tilt,
    /// and for a grasp across the centre it is nearly exact (turning about the contact line).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_pair_bound_is_above_the_exact_epsilon_and_close_across_the_centre() {
        let mut state = 29u64;
        let mut compared = 0;
        for round in 0..600 {
            let (friction, contacts, length) = random_pair(&mut state, round, 0.06);
            let quality = grasp_quality(&contacts, &friction, DVec3::ZERO, length);
            let bound = pair_epsilon_upper_bound(
                &contacts[0],
                &contacts[1],
                &friction,
                DVec3::ZERO,
                length,
            )
            .expect("the closed form applies");
            assert!(
                bound >= quality.epsilon,
                "{contacts:?}: bound {bound} below epsilon {}",
                quality.epsilon
            );
            compared += usize::from(quality.force_closure);
        }
        assert!(compared > 300, "{compared}");

        let [a, b] = antipodal();
        let friction = FrictionModel::default();
        let exact = grasp_quality(&[a, b], &friction, DVec3::ZERO, RADIUS).epsilon;
        let bound =
            pair_epsilon_upper_bound(&a, &b, &friction, DVec3::ZERO, RADIUS).expect("bound");
        assert!(
            bound >= exact && bound <= 1.05 * exact,
            "{bound} vs {exact}"
        );
        // Without the closed form (8-edged cones) there is no bound: the exact score is as cheap.
        let octagonal = FrictionModel {
            cone_edges: 8,
            ..friction
        };
        assert!(pair_epsilon_upper_bound(&a, &b, &octagonal, DVec3::ZERO, RADIUS).is_none());
    }

    /// The refined pair bound (climbing the polar polytope) never falls below the exact
    /// epsilon either (but for rounding), and often reaches it: what lets the ranking skip the
    /// exact scores of pairs that cannot make the list.
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_refined_pair_bound_is_above_the_exact_epsilon_and_often_reaches_it() {
        let mut state = 31u64;
        let (mut compared, mut reached, mut tighter, mut close) = (0, 0, 0, 0);
        for round in 0..600 {
            let (friction, contacts, length) = random_pair(&mut state, round, 0.06);
            let [a, b] = [contacts[0], contacts[1]];
            let quality = grasp_quality(&contacts, &friction, DVec3::ZERO, length);
            let coarse = pair_epsilon_upper_bound(&a, &b, &friction, DVec3::ZERO, length)
                .expect("the closed form applies");
            let refined = pair_epsilon_refined_bound(&a, &b, &friction, DVec3::ZERO, length)
                .expect("the closed form applies");
            // Where it reaches epsilon, rounding may put it a few ulps either side (the
            // ranking adds a margin to every bound).
            assert!(
                refined >= quality.epsilon * (1.0 - 1e-9),
                "{contacts:?}: refined bound {refined} below epsilon {}",
                quality.epsilon
            );
            if quality.force_closure {
                compared += 1;
                reached += usize::from(refined <= quality.epsilon * (1.0 + 1e-9));
                close += usize::from(refined <= quality.epsilon * 1.01);
                tighter += usize::from(refined < coarse);
            }
        }
        assert!(compared > 300, "{compared}");
        // On these random pairs (up to 6 cm off the centre, tilted): 210 of 524 exact, 329
        // within 1 %, 464 below the cheap bound. The koala's pairs are nearer antipodal.
        assert!(reached * 3 > compared, "{reached} of {compared} exact");
        assert!(close * 2 > compared, "{close} of {compared} within 1 %");
        assert!(
            tighter * 4 > compared * 3,
            "{tighter} of {compared} tighter"
        );
        let [a, b] = antipodal();
        let friction = FrictionModel::default();
        let exact = grasp_quality(&[a, b], &friction, DVec3::ZERO, RADIUS).epsilon;
        let refined =
            pair_epsilon_refined_bound(&a, &b, &friction, DVec3::ZERO, RADIUS).expect("bound");
        // Exactly on the centre line the climb stops at a vertex short of the farthest one.
        assert!(
            refined >= exact * (1.0 - 1e-9) && refined <= 1.05 * exact,
            "{refined} vs {exact}"
        );
    }

    /// Climbing the polar polytope bounds any point set's epsilon from above (the brute-force
    /// facets) from any start, the best of a few climbs comes far closer than the starts' own
    /// supports, and a start whose support is not positive shows the origin outside (0).
    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn polar_ascent_bounds_epsilon_from_any_start() {
        let mut state = 11u64;
        let (mut inside, mut reached) = (0, 0);
        let mut plain_reached = 0;
        for round in 0..80 {
            // Centred points (the origin mostly inside), and shifted ones (mostly outside).
            let shift = if round % 2 == 0 { 0.0 } else { 0.6 };
            let points: Vec<Wrench> = (0..12)
                .map(|_| std::array::from_fn(|_| mix(&mut state) + shift))
                .collect();
            let Some(epsilon) = brute_force_epsilon(&points) else {
                continue;
            };
            inside += 1;
            let mut best = f64::INFINITY;
            let mut plain = f64::INFINITY;
            for _ in 0..8 {
                let start: Wrench = std::array::from_fn(|_| mix(&mut state));
                let bound = polar_ascent_bound(&points, &start, D);
                assert!(bound >= epsilon * (1.0 - 1e-9), "{bound} < {epsilon}");
                best = best.min(bound);
                plain = plain.min(support(
                    &points,
                    &start.map(|v| v / dot(&start, &start).sqrt()),
                ));
            }
            plain_reached += usize::from(plain <= epsilon * 1.01);
            reached += usize::from(best <= epsilon * 1.01);
        }

        // Seeded: 16 sets hold the origin; the climbs come within 1 % for 5 of them, the
        // starts' own supports for none.
        assert!(inside > 8, "{inside}");
        assert!(
            reached >= 4 && reached > plain_reached,
            "{reached} (plain {plain_reached}) of {inside} within 1 %"
        );
        let outside: Vec<Wrench> = (0..8)
            .map(|_| std::array::from_fn(|_| mix(&mut state).abs() + 0.1))
            .collect();
        assert_eq!(polar_ascent_bound(&outside, &[-1.0; D], D), 0.0);
        assert_eq!(polar_ascent_bound(&outside, &[0.0; D], D), f64::INFINITY);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn hull_epsilon_matches_brute_force_facets_on_random_points() {
        let mut state = 7u64;
        for _ in 0..20 {
            let points: Vec<Wrench> = (0..11)
                .map(|_| std::array::from_fn(|_| mix(&mut state) + 0.05))
                .collect();
            // Every 6-subset whose plane has all points on one side is a facet.
            let mut best = f64::INFINITY;
            let mut inside = true;
            let n = points.len();
            let mut subset = [0usize; D];
            fn next(subset: &mut [usize; D], n: usize) -> bool {
                let mut i = D;
                while i > 0 {
                    i -= 1;
                    if subset[i] < n - D + i {
                        subset[i] += 1;
                        for j in i + 1..D {
                            subset[j] = subset[j - 1] + 1;
                        }
                        return true;
                    }
                }
                false
            }
            for (i, s) in subset.iter_mut().enumerate() {
                *s = i;
            }
            loop {
                let origin = points[subset[0]];
                let rows: [Wrench; D - 1] =
                    std::array::from_fn(|k| sub(&points[subset[k + 1]], &origin));
                if let Some(normal) = null_vector(rows, 1e-12) {
                    let offset = dot(&normal, &origin);
                    let sides: Vec<f64> = points.iter().map(|p| dot(&normal, p) - offset).collect();
                    let above = sides.iter().all(|&s| s <= 1e-9);
                    let below = sides.iter().all(|&s| s >= -1e-9);
                    if above || below {
                        let distance = if above { offset } else { -offset };
                        if distance <= 0.0 {
                            inside = false;
                        }
                        best = best.min(distance.abs());
                    }
                }
                if !next(&mut subset, n) {
                    break;
                }
            }
            match hull_epsilon(&points) {
                Some(epsilon) => {
                    assert!(inside);
                    assert!((epsilon - best).abs() < 1e-5, "{epsilon} vs {best}");
                }
                None => assert!(!inside, "brute force says inside at {best}"),
            }
        }
    }

    /// With three contacts the cone frame is canonical, so a grasp moved by a rotation or a
    /// reflection about the centre keeps its epsilon (up to the hull's joggle), whatever the
    /// world axes; this is what lets `rank` score congruent candidates once.
    #[test]
    fn triple_epsilon_is_invariant_under_rotations_and_reflections() {
        let triple = [
            contact([0.03, 0.004, 0.01], [1.0, 0.1, 0.2]),
            contact([-0.012, 0.028, -0.004], [-0.5, 0.85, -0.1]),
            contact([-0.016, -0.026, 0.006], [-0.45, -0.9, 0.15]),
        ];
        let friction = FrictionModel::default();
        let reference = grasp_quality(&triple, &friction, DVec3::ZERO, 0.05);
        assert!(reference.force_closure);
        let rotation = glam::DQuat::from_axis_angle(DVec3::new(0.3, -0.5, 0.8).normalize(), 1.234);
        let mirror = |v: DVec3| DVec3::new(v.x, -v.y, v.z);
        let moved: [[Contact; 3]; 2] = [
            triple.map(|c| Contact {
                point: rotation * c.point,
                outward_normal: rotation * c.outward_normal,
            }),
            triple.map(|c| Contact {
                point: mirror(c.point),
                outward_normal: mirror(c.outward_normal),
            }),
        ];
        for contacts in moved {
            let quality = grasp_quality(&contacts, &friction, DVec3::ZERO, 0.05);
            assert!(quality.force_closure);
            let difference = (quality.epsilon - reference.epsilon).abs();
            assert!(
                difference < 1e-6,
                "{} vs {}",
                quality.epsilon,
                reference.epsilon
            );
        }
    }
}
