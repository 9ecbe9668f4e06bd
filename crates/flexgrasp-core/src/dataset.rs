//! The dataset planner (thesis 4.2): offline, a grid of TCP positions inside the object's bounding
//! box (points outside the object dropped) times roll/pitch/yaw orientations; a pose is kept when
//! the gripper's closing model closes on the object with every finger, no pad lies over a
//! forbidden face, no other gripper part hits the object and the contacts are force closure (the
//! thesis kept low-quality grasps; we do not). Online, the grasps are ordered by clearance from the
//! scene's obstacles and tried in order (see [`crate::task`]).
//!
//! The pose space is indexed `0..pose_count()`, so callers can split it: the CLI across threads
//! (rayon), the page in slices between progress messages. Generation itself is single-threaded and
//! platform-free. Grasps are stored in the object's frame as CSV (thesis-compatible first columns:
//! the three points of the IK triangle constraint, TCP origin and 5 cm along TCP x and y) and JSON.

use std::fmt::Write as _;
use std::ops::Range;

use glam::{DAffine3, DQuat, DVec3, EulerRot};
use parry3d::math::Vector as ParryVector;
use parry3d::query::{Ray, RayCast};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::grasp::quality::{Contact, FrictionModel, grasp_quality};
use crate::grasp::{GraspError, GraspMesh};
use crate::gripper::{GraspObject, Gripper};
use crate::mesh::TriangleMesh;

/// Settings of a dataset generation.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetOptions {
    /// Grid points per axis of the bounding box (the thesis used a fixed step; a count adapts to
    /// the object's size).
    pub points_per_axis: usize,
    /// Orientation step (rad) of roll and yaw over a full turn and pitch over [−π/2, π/2].
    pub angle_step_rad: f64,
    /// The gripper mode.
    pub mode: usize,
    /// Contact model of the force-closure test.
    pub friction: FrictionModel,
    /// Keep grasps without force closure (the thesis's behaviour; off by default).
    pub keep_without_force_closure: bool,
    /// Every gripper part must stay this far (m) from the object's red faces (the scenes'
    /// padding, so that stored grasps pass the planner's collision checks).
    pub red_clearance_m: f64,
    /// Grid points outside the object are kept when within this distance (m) of its surface,
    /// and the grid covers the bounding box grown by it: a TCP just outside a short feature (a
    /// bulb's cap) still closes the fingers on it. The thesis kept inside points only (0).
    pub surface_margin_m: f64,
    /// Most poses (grid points kept × orientations) a generation takes on: at a few
    /// microseconds each, the default 5 million is about a minute on one core. Finer grids are
    /// refused up front instead of running for hours (1° steps are 23 million orientations).
    pub max_poses: usize,
}

impl Default for DatasetOptions {
    fn default() -> Self {
        Self {
            points_per_axis: 7,
            angle_step_rad: 45f64.to_radians(),
            mode: 0,
            friction: FrictionModel::default(),
            keep_without_force_closure: false,
            red_clearance_m: 0.01,
            surface_margin_m: 0.01,
            max_poses: 5_000_000,
        }
    }
}

/// One stored grasp, in the object's frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetGrasp {
    /// TCP position in the object frame (m).
    pub position: [f64; 3],
    /// TCP orientation in the object frame (x, y, z, w).
    pub quaternion_xyzw: [f64; 4],
    /// The gripper mode.
    pub mode: usize,
    /// Finger travels at contact (m from open).
    pub travels: Vec<f64>,
    /// Contact points (m, object frame).
    pub contacts: Vec<[f64; 3]>,
    /// Outward normals at the contacts.
    pub normals: Vec<[f64; 3]>,
    /// Faces touched.
    pub faces: Vec<usize>,
    /// Ferrari–Canny epsilon.
    pub quality: f64,
    /// Whether the contacts are force closure.
    pub force_closure: bool,
    /// Opening between the first two contacts (m; kept for CSV, which stores no contacts).
    #[serde(default)]
    pub width_m: f64,
}

impl DatasetGrasp {
    /// The TCP frame in the object frame.
    pub fn object_from_tcp(&self) -> DAffine3 {
        DAffine3::from_rotation_translation(
            DQuat::from_array(self.quaternion_xyzw).normalize(),
            DVec3::from_array(self.position),
        )
    }

    /// Opening between the first two contacts (m).
    pub fn width_m(&self) -> f64 {
        match (self.contacts.first(), self.contacts.get(1)) {
            (Some(a), Some(b)) => DVec3::from_array(*a).distance(DVec3::from_array(*b)),
            _ => self.width_m,
        }
    }
}

/// A dataset: the grasps of one gripper on one object.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Dataset {
    /// The gripper's name.
    pub gripper: String,
    /// What the object was (file or built-in name), for the reader.
    pub object: String,
    /// The grasps, best quality first.
    pub grasps: Vec<DatasetGrasp>,
}

/// Why a dataset could not be made or read.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DatasetError {
    /// The mesh cannot be used.
    #[error(transparent)]
    Mesh(#[from] GraspError),
    /// The gripper has no such mode.
    #[error("the gripper has no mode {mode}")]
    NoSuchMode {
        /// The mode asked for.
        mode: usize,
    },
    /// A setting is out of range.
    #[error("{0}")]
    BadOption(String),
    /// A grasp does not fit the gripper or the object it is used with.
    #[error("dataset grasp {grasp} of {count}: {message}")]
    Misfit {
        /// 1-based, in the dataset's order (a CSV's rows).
        grasp: usize,
        /// Grasps in the dataset.
        count: usize,
        /// What is wrong.
        message: String,
    },
    /// The dataset was made for another built-in gripper.
    #[error("the dataset is for gripper '{dataset}', not '{gripper}'")]
    OtherGripper {
        /// The dataset's gripper.
        dataset: String,
        /// The one it is used with.
        gripper: String,
    },
    /// A CSV line cannot be read.
    #[error("dataset CSV line {line}: {message}")]
    Csv {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A prepared generation: the inside grid points and the orientations.
#[derive(Debug)]
pub struct Generator<'a> {
    gripper: &'a Gripper,
    mesh: GraspMesh<'a>,
    object: GraspObject,
    options: DatasetOptions,
    points: Vec<DVec3>,
    orientations: Vec<DQuat>,
    forbidden: Option<parry3d::shape::TriMesh>,
}

impl<'a> Generator<'a> {
    /// Prepares the grid of `mesh` (object frame) for `gripper`.
    pub fn new(
        mesh: &'a TriangleMesh,
        gripper: &'a Gripper,
        options: DatasetOptions,
    ) -> Result<Self, DatasetError> {
        if options.mode >= gripper.mode_count() {
            return Err(DatasetError::NoSuchMode { mode: options.mode });
        }
        if !(options.angle_step_rad.is_finite() && options.angle_step_rad >= 1f64.to_radians()) {
            return Err(DatasetError::BadOption(format!(
                "angle step {} rad ({}°): must be at least 1° (0.01745 rad)",
                options.angle_step_rad,
                options.angle_step_rad.to_degrees()
            )));
        }
        if !(1..=64).contains(&options.points_per_axis) {
            return Err(DatasetError::BadOption(format!(
                "{} points per axis: must be 1 to 64",
                options.points_per_axis
            )));
        }
        let faces = mesh.face_count();
        if faces > 0 && mesh.forbidden_count() == faces {
            // No pose could keep clear of every red face: say so, not "try more points".
            return Err(DatasetError::Mesh(GraspError::AllFacesForbidden { faces }));
        }
        let grasp_mesh = GraspMesh::new(mesh)?;
        let object = GraspObject::new(mesh)
            .map_err(|e| DatasetError::Mesh(GraspError::BadMesh(e.to_string())))?;
        let margin = options.surface_margin_m.max(0.0);
        let (lo, hi) = mesh.bounds();
        let (lo, hi) = (
            lo.as_dvec3() - DVec3::splat(margin),
            hi.as_dvec3() + DVec3::splat(margin),
        );
        let n = options.points_per_axis;
        let at = |i: usize, lo: f64, hi: f64| {
            // Cell centres, so that no point lies on the surface.
            lo + (hi - lo) * (i as f64 + 0.5) / n as f64
        };
        let mut points = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = DVec3::new(at(i, lo.x, hi.x), at(j, lo.y, hi.y), at(k, lo.z, hi.z));
                    if inside(&grasp_mesh, p) || near_surface(&grasp_mesh, p, margin) {
                        points.push(p);
                    }
                }
            }
        }
        let step = options.angle_step_rad;
        let turns = ((std::f64::consts::TAU / step).round() as usize).max(1);
        let half_turns = ((std::f64::consts::PI / step).round() as usize).max(1);
        // Roll × yaw at every pitch but the two poles, where one roll is enough.
        let orientation_count = turns * turns * (half_turns - 1) + 2 * turns;
        let poses = points.len().saturating_mul(orientation_count);
        if poses > options.max_poses {
            return Err(DatasetError::BadOption(format!(
                "{poses} poses ({} grid points × {orientation_count} orientations): at most {} \
                 are generated; use fewer points per axis or a larger angle step",
                points.len(),
                options.max_poses
            )));
        }
        let mut orientations = Vec::with_capacity(orientation_count);
        for r in 0..turns {
            for p in 0..=half_turns {
                let pitch = -std::f64::consts::FRAC_PI_2
                    + std::f64::consts::PI * p as f64 / half_turns as f64;
                // At the poles roll and yaw turn about the same axis: one roll is enough.
                if (p == 0 || p == half_turns) && r > 0 {
                    continue;
                }
                for y in 0..turns {
                    let roll = std::f64::consts::TAU * r as f64 / turns as f64;
                    let yaw = std::f64::consts::TAU * y as f64 / turns as f64;
                    orientations.push(DQuat::from_euler(EulerRot::ZYX, yaw, pitch, roll));
                }
            }
        }
        debug_assert_eq!(orientations.len(), orientation_count);
        Ok(Self {
            forbidden: crate::task::forbidden_mesh(mesh),
            gripper,
            mesh: grasp_mesh,
            object,
            options,
            points,
            orientations,
        })
    }

    /// How many poses there are (inside points × orientations).
    pub fn pose_count(&self) -> usize {
        self.points.len() * self.orientations.len()
    }

    /// Grid points inside the object.
    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// Orientations per point.
    pub fn orientation_count(&self) -> usize {
        self.orientations.len()
    }

    /// The TCP pose with index `index` (point-major).
    pub fn pose(&self, index: usize) -> Option<DAffine3> {
        let n = self.orientations.len();
        let point = *self.points.get(index / n.max(1))?;
        let rotation = *self.orientations.get(index % n.max(1))?;
        Some(DAffine3::from_rotation_translation(rotation, point))
    }

    /// Tests the poses in `range`, calling `progress(done)` every 256 poses; stops early when it
    /// returns false. Returns the grasps kept, in index order.
    pub fn run(
        &self,
        range: Range<usize>,
        progress: &mut dyn FnMut(usize) -> bool,
    ) -> Vec<DatasetGrasp> {
        let mut out = Vec::new();
        let end = range.end.min(self.pose_count());
        for (done, index) in (range.start..end).enumerate() {
            if done % 256 == 255 && !progress(done + 1) {
                break;
            }
            if let Some(grasp) = self.pose(index).and_then(|pose| self.test(&pose)) {
                out.push(grasp);
            }
        }
        out
    }

    /// Tests one TCP pose.
    pub fn test(&self, object_from_tcp: &DAffine3) -> Option<DatasetGrasp> {
        let mode = self.options.mode;
        let closure = self
            .gripper
            .close(mode, &self.object, object_from_tcp)
            .ok()?;
        if closure.touches_forbidden(self.mesh.mesh()) {
            return None;
        }
        let travels = closure.travels();
        // Nothing but the pads may touch the object, nothing may come near a red face.
        crate::task::clear_of_object(
            self.gripper,
            mode,
            &travels,
            object_from_tcp,
            &self.mesh,
            self.forbidden.as_ref(),
            self.options.red_clearance_m,
        )
        .ok()?;
        let contacts: Vec<Contact> = closure
            .fingers
            .iter()
            .map(|f| Contact {
                point: f.point.as_dvec3(),
                outward_normal: f.normal.as_dvec3(),
            })
            .collect();
        let quality = grasp_quality(
            &contacts,
            &self.options.friction,
            self.mesh.centre(),
            self.mesh.radius_m(),
        );
        if !quality.force_closure && !self.options.keep_without_force_closure {
            return None;
        }
        let (_, rotation, translation) = object_from_tcp.to_scale_rotation_translation();
        let width_m = match (contacts.first(), contacts.get(1)) {
            (Some(a), Some(b)) => a.point.distance(b.point),
            _ => 0.0,
        };
        Some(DatasetGrasp {
            width_m,
            position: translation.to_array(),
            quaternion_xyzw: rotation.to_array(),
            mode,
            travels,
            contacts: contacts.iter().map(|c| c.point.to_array()).collect(),
            normals: contacts
                .iter()
                .map(|c| c.outward_normal.to_array())
                .collect(),
            faces: closure.fingers.iter().map(|f| f.face).collect(),
            quality: quality.epsilon,
            force_closure: quality.force_closure,
        })
    }
}

/// Whether `p` lies inside the closed mesh (odd number of crossings along a fixed ray).
fn inside(mesh: &GraspMesh<'_>, p: DVec3) -> bool {
    let direction = DVec3::new(0.267, 0.534, 0.802).normalize().as_vec3();
    let mut origin = p.as_vec3();
    let mut crossings = 0;
    for _ in 0..64 {
        let ray = Ray::new(origin, ParryVector::from(direction));
        match mesh.trimesh().cast_local_ray(&ray, 100.0, false) {
            Some(t) => {
                crossings += 1;
                origin += direction * (t + 1e-5);
            }
            None => break,
        }
    }
    crossings % 2 == 1
}

/// Whether `p` lies within `margin` of the mesh's surface.
fn near_surface(mesh: &GraspMesh<'_>, p: DVec3, margin: f64) -> bool {
    use parry3d::query::PointQuery;
    margin > 0.0 && f64::from(mesh.trimesh().distance_to_local_point(p.as_vec3(), false)) <= margin
}

/// Generates the whole dataset of `mesh` on one thread (see [`Generator::run`] to split it).
pub fn generate(
    mesh: &TriangleMesh,
    gripper: &Gripper,
    options: DatasetOptions,
    object: &str,
    progress: &mut dyn FnMut(usize, usize) -> bool,
) -> Result<Dataset, DatasetError> {
    let generator = Generator::new(mesh, gripper, options)?;
    let total = generator.pose_count();
    let grasps = generator.run(0..total, &mut |done| progress(done, total));
    Ok(Dataset::from_grasps(gripper.name(), object, grasps))
}

impl Dataset {
    /// A dataset of `grasps`, sorted best quality first (ties in generation order).
    pub fn from_grasps(gripper: &str, object: &str, mut grasps: Vec<DatasetGrasp>) -> Self {
        grasps.sort_by(|a, b| b.quality.total_cmp(&a.quality));
        Self {
            gripper: gripper.to_owned(),
            object: object.to_owned(),
            grasps,
        }
    }

    /// The CSV text: a header, then one grasp per line.
    pub fn to_csv(&self) -> String {
        let mut out = String::from(CSV_HEADER);
        out.push('\n');
        for g in &self.grasps {
            let tcp = g.object_from_tcp();
            let points = [
                tcp.translation,
                tcp.transform_point3(DVec3::X * TRIANGLE_M),
                tcp.transform_point3(DVec3::Y * TRIANGLE_M),
            ];
            let mut cells: Vec<String> = points
                .iter()
                .flat_map(|p| p.to_array())
                .chain(g.position)
                .chain(g.quaternion_xyzw)
                .map(|v| format!("{v:.6}"))
                .collect();
            cells.push(g.mode.to_string());
            for k in 0..3 {
                cells.push(
                    g.travels
                        .get(k)
                        .map_or_else(String::new, |t| format!("{t:.6}")),
                );
            }
            for k in 0..3 {
                cells.push(g.faces.get(k).map_or_else(String::new, usize::to_string));
            }
            cells.push(format!("{:.6}", g.width_m()));
            cells.push(format!("{:.6e}", g.quality));
            let _ = writeln!(out, "{}", cells.join(","));
        }
        out
    }

    /// Reads [`Dataset::to_csv`]'s format (contacts are not stored in CSV and come back empty;
    /// grasps keep their order).
    pub fn from_csv(text: &str, gripper: &str, object: &str) -> Result<Self, DatasetError> {
        let mut grasps = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line_no = n + 1;
            if n == 0 {
                if line.trim() != CSV_HEADER {
                    // Name the first column that differs, then the whole header.
                    let found: Vec<&str> = line.trim().split(',').map(str::trim).collect();
                    let differs = CSV_HEADER
                        .split(',')
                        .enumerate()
                        .find(|&(k, want)| found.get(k) != Some(&want))
                        .map(|(k, want)| match found.get(k) {
                            Some(got) => format!("column {} is \"{got}\", not \"{want}\"; ", k + 1),
                            None => format!("column {} (\"{want}\") is missing; ", k + 1),
                        })
                        .unwrap_or_else(|| "extra columns at the end; ".to_owned());
                    return Err(DatasetError::Csv {
                        line: 1,
                        message: format!("{differs}expected the header \"{CSV_HEADER}\""),
                    });
                }
                continue;
            }
            if line.trim().is_empty() {
                continue;
            }
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != 25 {
                return Err(DatasetError::Csv {
                    line: line_no,
                    message: format!("{} columns, expected 25", cells.len()),
                });
            }
            let number = |i: usize| -> Result<f64, DatasetError> {
                cells[i].parse::<f64>().map_err(|_| DatasetError::Csv {
                    line: line_no,
                    message: format!("column {} is not a number: '{}'", i + 1, cells[i]),
                })
            };
            // The thesis's triangle points are not read back, but must be numbers.
            for i in 0..9 {
                number(i)?;
            }
            let mode = cells[16].parse::<usize>().map_err(|_| DatasetError::Csv {
                line: line_no,
                message: format!("column 17 (mode) is not a whole number: '{}'", cells[16]),
            })?;
            let travels = (17..20)
                .filter(|&i| !cells[i].is_empty())
                .map(number)
                .collect::<Result<Vec<_>, _>>()?;
            let faces = (20..23)
                .filter(|&i| !cells[i].is_empty())
                .map(|i| {
                    cells[i].parse::<usize>().map_err(|_| DatasetError::Csv {
                        line: line_no,
                        message: format!("column {} (face) is not a whole number", i + 1),
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
            grasps.push(DatasetGrasp {
                position: [number(9)?, number(10)?, number(11)?],
                quaternion_xyzw: [number(12)?, number(13)?, number(14)?, number(15)?],
                mode,
                travels,
                contacts: Vec::new(),
                normals: Vec::new(),
                faces,
                width_m: number(23)?,
                quality: number(24)?,
                force_closure: true,
            });
        }
        Ok(Self {
            gripper: gripper.to_owned(),
            object: object.to_owned(),
            grasps,
        })
    }
}

impl Dataset {
    /// Checks that every grasp can be used with `gripper` on `mesh` (object frame): a mode the
    /// gripper has, one travel per finger of it (none negative), faces the mesh has, finite
    /// numbers, a quaternion that is not zero, and a TCP within the mesh's bounding box grown by 5 cm (the
    /// generator keeps TCPs within 1 cm), and no other built-in gripper's name on the dataset.
    /// A dataset made for another object or gripper, or edited by hand, fails here with the
    /// grasp and what is wrong instead of planning with it.
    pub fn check_for(&self, mesh: &TriangleMesh, gripper: &Gripper) -> Result<(), DatasetError> {
        const BOX_MARGIN_M: f64 = 0.05;
        if self.gripper != gripper.name() && Gripper::builtin(&self.gripper).is_some() {
            return Err(DatasetError::OtherGripper {
                dataset: self.gripper.clone(),
                gripper: gripper.name().to_owned(),
            });
        }
        let count = self.grasps.len();
        let (lo, hi) = mesh.bounds();
        let (lo, hi) = (
            lo.as_dvec3() - DVec3::splat(BOX_MARGIN_M),
            hi.as_dvec3() + DVec3::splat(BOX_MARGIN_M),
        );
        let faces = mesh.face_count();
        let modes = &gripper.spec().modes;
        for (k, g) in self.grasps.iter().enumerate() {
            let misfit = |message: String| DatasetError::Misfit {
                grasp: k + 1,
                count,
                message,
            };
            let Some(mode) = modes.get(g.mode) else {
                return Err(misfit(format!(
                    "mode {}, but gripper '{}' has {} mode(s)",
                    g.mode,
                    gripper.name(),
                    modes.len()
                )));
            };
            if g.travels.len() != mode.fingers.len() {
                return Err(misfit(format!(
                    "{} finger travels, but mode {} of gripper '{}' has {} fingers (a dataset of \
                     another gripper?)",
                    g.travels.len(),
                    g.mode,
                    gripper.name(),
                    mode.fingers.len()
                )));
            }
            // Every number with the name of its CSV column.
            let axes = ["x", "y", "z", "w"];
            let named = |what: &'static str, values: &[f64]| {
                values
                    .iter()
                    .enumerate()
                    .map(move |(i, &v)| (what, i, v))
                    .collect::<Vec<_>>()
            };
            let mut numbers = named("tcp_", &g.position);
            numbers.extend(named("q", &g.quaternion_xyzw));
            numbers.extend(named("travel_", &g.travels));
            numbers.extend(g.contacts.iter().flat_map(|c| named("contacts", c)));
            numbers.extend(g.normals.iter().flat_map(|n| named("normals", n)));
            numbers.extend(named("width_m", &[g.width_m]));
            numbers.extend(named("quality", &[g.quality]));
            if let Some(&(what, i, bad)) = numbers.iter().find(|(_, _, v)| !v.is_finite()) {
                let column = match what {
                    "tcp_" | "q" => format!("{what}{}", axes[i]),
                    "travel_" => format!("{what}{i}"),
                    _ => what.to_owned(),
                };
                return Err(misfit(format!("{bad} ({column}) is not a finite number")));
            }
            if let Some((i, travel)) = g.travels.iter().enumerate().find(|(_, t)| **t < 0.0) {
                return Err(misfit(format!(
                    "travel_{i} = {travel} m: a finger's travel from open must not be negative"
                )));
            }
            if g.quaternion_xyzw.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
                return Err(misfit("the quaternion is zero".into()));
            }
            if g.width_m < 0.0 || g.quality < 0.0 {
                return Err(misfit(format!(
                    "width {} m and quality {} must not be negative",
                    g.width_m, g.quality
                )));
            }
            if let Some(&face) = g.faces.iter().find(|&&f| f >= faces) {
                return Err(misfit(format!(
                    "face {face}, but the object has {faces} faces (a dataset of another object?)"
                )));
            }
            let p = DVec3::from_array(g.position);
            if p.cmplt(lo).any() || p.cmpgt(hi).any() {
                return Err(misfit(format!(
                    "the TCP at ({:.3}, {:.3}, {:.3}) m is more than {BOX_MARGIN_M} m outside \
                     the object's bounding box (a dataset of another object?)",
                    p.x, p.y, p.z
                )));
            }
        }
        Ok(())
    }
}

/// Side of the IK triangle of the thesis-compatible CSV columns (m).
const TRIANGLE_M: f64 = 0.05;

/// The CSV header: the thesis's triangle points, then ours.
pub const CSV_HEADER: &str = "p1_x,p1_y,p1_z,p2_x,p2_y,p2_z,p3_x,p3_y,p3_z,tcp_x,tcp_y,tcp_z,qx,qy,qz,qw,mode,travel_0,travel_1,travel_2,face_0,face_1,face_2,width_m,quality";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::BuiltinObject;

    /// A coarse grid, so that the tests stay quick in debug builds and in the browser.
    fn quick() -> DatasetOptions {
        DatasetOptions {
            points_per_axis: 3,
            angle_step_rad: 60f64.to_radians(),
            ..DatasetOptions::default()
        }
    }

    fn cube_dataset() -> Dataset {
        let mesh = BuiltinObject::Cube.mesh();
        let gripper = Gripper::builtin("two_finger_adaptive").expect("gripper");
        generate(&mesh, &gripper, quick(), "cube", &mut |_, _| true).expect("dataset")
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn cube_grasps_close_and_are_force_closure() {
        let dataset = cube_dataset();
        assert!(
            dataset.grasps.len() >= 10,
            "{} grasps",
            dataset.grasps.len()
        );
        let mesh = BuiltinObject::Cube.mesh();
        let (lo, hi) = mesh.bounds();
        for g in &dataset.grasps {
            assert!(g.force_closure);
            assert_eq!(g.travels.len(), 2);
            let p = DVec3::from_array(g.position).as_vec3();
            assert!(p.cmpge(lo).all() && p.cmple(hi).all());
        }
        for w in dataset.grasps.windows(2) {
            assert!(w[0].quality >= w[1].quality);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn datasets_that_do_not_fit_say_which_grasp_and_why() {
        let dataset = cube_dataset();
        let cube = BuiltinObject::Cube.mesh();
        let two = Gripper::builtin("two_finger_adaptive").expect("gripper");
        dataset.check_for(&cube, &two).expect("fits what made it");
        // The Robotiq's basic mode has three fingers, the two-finger grasps two travels.
        let robotiq = Gripper::builtin("robotiq_three_finger").expect("gripper");
        let e = dataset
            .check_for(&cube, &robotiq)
            .expect_err("other gripper");
        assert_eq!(
            e.to_string(),
            "the dataset is for gripper 'two_finger_adaptive', not 'robotiq_three_finger'"
        );
        let unnamed = Dataset {
            gripper: String::new(),
            ..dataset.clone()
        };
        let e = unnamed
            .check_for(&cube, &robotiq)
            .expect_err("other gripper");
        assert!(e.to_string().contains("2 finger travels"), "{e}");
        let edited = |k: usize, edit: &dyn Fn(&mut DatasetGrasp)| {
            let mut d = dataset.clone();
            edit(&mut d.grasps[k]);
            d.check_for(&cube, &two).expect_err("edited").to_string()
        };
        type Edit<'a> = &'a dyn Fn(&mut DatasetGrasp);
        let cases: [(Edit, &str); 9] = [
            (&|g| g.mode = 3, "mode 3, but gripper"),
            (
                &|g| g.faces = vec![0, 999],
                "face 999, but the object has 48 faces",
            ),
            (
                &|g| g.position[2] = 1.0,
                "outside the object's bounding box",
            ),
            (&|g| g.quaternion_xyzw = [0.0; 4], "the quaternion is zero"),
            (
                &|g| g.travels[1] = f64::NAN,
                "NaN (travel_1) is not a finite number",
            ),
            (
                &|g| g.position[1] = f64::NAN,
                "NaN (tcp_y) is not a finite number",
            ),
            (
                &|g| g.quality = f64::INFINITY,
                "inf (quality) is not a finite number",
            ),
            (&|g| g.width_m = -0.01, "must not be negative"),
            (&|g| g.travels[0] = -5.0, "travel_0 = -5 m"),
        ];
        for (edit, message) in cases {
            let e = edited(4, edit);
            assert!(e.starts_with("dataset grasp 5 of "), "{e}");
            assert!(e.contains(message), "{e}");
        }
        // The thesis's columns of a CSV must be numbers too.
        let csv = dataset.to_csv();
        let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
        lines[2] = lines[2].replacen(|c: char| c.is_ascii_digit(), "x", 1);
        let e = Dataset::from_csv(&lines.join("\n"), "two_finger_adaptive", "cube")
            .expect_err("not a number");
        assert!(
            e.to_string().starts_with("dataset CSV line 3: column 1"),
            "{e}"
        );
        // A header with a column left out names the first one missing from its place.
        let header: Vec<&str> = CSV_HEADER.split(',').collect();
        let short = header[..3].join(",") + "," + &header[4..].join(",") + "\n";
        let e = Dataset::from_csv(&short, "two_finger_adaptive", "cube").expect_err("header");
        let expected = format!("column 4 is \"{}\", not \"{}\"", header[4], header[3]);
        assert!(e.to_string().contains(&expected), "{e}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn no_grasp_touches_red() {
        let mesh = BuiltinObject::LightBulb.mesh();
        let gripper = Gripper::builtin("two_finger_adaptive").expect("gripper");
        let options = DatasetOptions {
            points_per_axis: 5,
            angle_step_rad: 90f64.to_radians(),
            ..quick()
        };
        let dataset =
            generate(&mesh, &gripper, options, "bulb", &mut |_, _| true).expect("dataset");
        assert!(!dataset.grasps.is_empty(), "the cap can be grasped");
        for g in &dataset.grasps {
            for &f in &g.faces {
                assert!(!mesh.forbidden()[f], "face {f} is red");
            }
        }
        // All red: said so at once, not after testing every pose.
        let mut red = BuiltinObject::Cube.mesh();
        for face in 0..red.face_count() {
            red.set_forbidden(face, true, crate::mesh::DEFAULT_MESH_COLOR);
        }
        let Err(error) = Generator::new(&red, &gripper, quick()) else {
            panic!("an all-red mesh is refused")
        };
        assert!(
            matches!(
                error,
                DatasetError::Mesh(GraspError::AllFacesForbidden { faces: 48 })
            ),
            "{error}"
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn csv_round_trip_and_errors() {
        let dataset = cube_dataset();
        let text = dataset.to_csv();
        let back = Dataset::from_csv(&text, "two_finger_adaptive", "cube").expect("reads");
        assert_eq!(back.grasps.len(), dataset.grasps.len());
        for (a, b) in dataset.grasps.iter().zip(&back.grasps) {
            assert!(a.object_from_tcp().abs_diff_eq(b.object_from_tcp(), 1e-5));
            assert_eq!(a.faces, b.faces);
            assert_eq!(a.mode, b.mode);
        }
        let e = Dataset::from_csv("x,y\n", "g", "o").expect_err("bad header");
        assert!(e.to_string().contains("line 1"));
        let broken = text.replacen(",0,", ",zero,", 1);
        let e = Dataset::from_csv(&broken, "g", "o").expect_err("bad cell");
        assert!(e.to_string().contains("line 2"), "{e}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn split_runs_give_the_whole() {
        let mesh = BuiltinObject::Cube.mesh();
        let gripper = Gripper::builtin("two_finger_adaptive").expect("gripper");
        let generator = Generator::new(&mesh, &gripper, quick()).expect("grid");
        let total = generator.pose_count();
        let whole = generator.run(0..total, &mut |_| true);
        let mut parts = generator.run(0..total / 3, &mut |_| true);
        parts.extend(generator.run(total / 3..total, &mut |_| true));
        assert_eq!(whole, parts);
        // Cancelling stops early.
        let mut calls = 0;
        let partial = generator.run(0..total, &mut |_| {
            calls += 1;
            false
        });
        assert_eq!(calls, 1);
        assert!(partial.len() <= whole.len());
    }
}
