//! `flexgrasp grasps MESH …` and `flexgrasp bench grasps`: grasp candidates of the analytical
//! planner (core module `grasp`), in the mesh's own frame.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use flexgrasp_core::grasp::{
    CandidateOrder, GraspCandidate, GraspMesh, GraspOptions, PairSearch, find_candidates,
};
use flexgrasp_core::gripper::Gripper;
use flexgrasp_core::mesh::TriangleMesh;
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::shapes::BuiltinObject;
use flexgrasp_core::workers::{OneThread, Workers};
use serde::Serialize;

use crate::bench::median;
use crate::mesh_command::{load_file, warn_about};
use crate::{RayonWorkers, elapsed_ms, thread_pool};

/// The grippers by their CLI names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GripperChoice {
    /// Two-finger adaptive gripper (opening 9 cm).
    TwoFinger,
    /// Festo-like three-jaw parallel gripper (120°).
    ThreeFinger,
    /// Robotiq three-finger gripper (grip mode by default, `--mode pinch` for two fingers).
    Robotiq,
}

impl GripperChoice {
    fn builtin_name(self) -> &'static str {
        match self {
            GripperChoice::TwoFinger => "two_finger_adaptive",
            GripperChoice::ThreeFinger => "three_finger_parallel",
            GripperChoice::Robotiq => "robotiq_three_finger",
        }
    }
}

/// Arguments of `flexgrasp grasps`.
#[derive(Debug, Args)]
pub struct GraspsArgs {
    /// The mesh file (OBJ, OFF, STL).
    pub mesh: PathBuf,
    /// The gripper.
    #[arg(long, value_enum, default_value_t = GripperChoice::TwoFinger)]
    pub gripper: GripperChoice,
    /// The gripper mode by name (default: its first; the Robotiq has `basic` and `pinch`).
    #[arg(long)]
    pub mode: Option<String>,
    /// Keep at most N candidates (the best; fewer are scored). Default 32
    /// (`flexgrasp_core::grasp::DEFAULT_MAX_CANDIDATES`).
    #[arg(long, conflicts_with = "all", allow_negative_numbers = true, value_parser = parse_max)]
    pub max: Option<usize>,
    /// Score and return every candidate (the thesis's whole heap).
    #[arg(long)]
    pub all: bool,
    /// Angle tolerance (degrees; default 8 for two fingers, 16 for three).
    #[arg(long, allow_negative_numbers = true)]
    pub tolerance_deg: Option<f64>,
    /// Coulomb friction coefficient.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub friction: f64,
    /// Order by the thesis's key (face-centre distance, triangle area) instead of quality.
    #[arg(long)]
    pub thesis_order: bool,
    /// Use the exhaustive O(n²) pair search (the thesis's).
    #[arg(long)]
    pub exhaustive: bool,
    /// Keep candidates without force closure.
    #[arg(long)]
    pub keep_unstable: bool,
    /// Threads for the hierarchy's build and the search's rays (default: all cores; at most
    /// 256). The candidates are the same for any number.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `flexgrasp bench grasps`.
#[derive(Debug, Args)]
pub struct BenchGraspsArgs {
    /// Folder holding the benchmark meshes (default: the repository's assets/meshes).
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    /// Runs per measurement; the median is reported.
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    /// Only the cases whose object name contains this text (e.g. `sphere`, `koala`).
    #[arg(long)]
    pub only: Option<String>,
    /// Threads for the hierarchy's build and the search's rays (default: all cores; at most
    /// 256). With more than one, each case's default call is also timed on one thread (the
    /// page's, as the browser runs the core on one).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct CandidateJson {
    contacts: Vec<[f64; 3]>,
    normals: Vec<[f64; 3]>,
    faces: Vec<usize>,
    width_m: f64,
    quality: f64,
    force_closure: bool,
}

impl From<&GraspCandidate> for CandidateJson {
    fn from(c: &GraspCandidate) -> Self {
        Self {
            contacts: c.contacts.iter().map(|p| p.to_array()).collect(),
            normals: c.normals.iter().map(|n| n.to_array()).collect(),
            faces: c.faces.clone(),
            width_m: c.width_m,
            quality: c.quality,
            force_closure: c.force_closure,
        }
    }
}

#[derive(Debug, Serialize)]
struct GraspsReport {
    candidates: Vec<CandidateJson>,
    count: usize,
    time_ms: f64,
    /// Threads the search ran on.
    threads: usize,
    /// What loading the mesh fixed or skipped (omitted when nothing): an MTL that could not be
    /// read leaves the faces it paints red unforbidden.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    warnings: Vec<String>,
}

fn gripper_and_mode(choice: GripperChoice, mode: Option<&str>) -> anyhow::Result<(Gripper, usize)> {
    let gripper = Gripper::builtin(choice.builtin_name())
        .with_context(|| format!("built-in gripper {} is missing", choice.builtin_name()))?;
    let mode = match mode {
        None => 0,
        Some(name) => gripper.mode_index(name).with_context(|| {
            let names: Vec<&str> = gripper
                .spec()
                .modes
                .iter()
                .map(|m| m.name.as_str())
                .collect();
            format!(
                "gripper {} has no mode '{name}' (it has {})",
                gripper.name(),
                names.join(", ")
            )
        })?,
    };
    Ok((gripper, mode))
}

/// A `--max` value: a whole number of candidates, at least 1.
fn parse_max(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(max) if max > 0 => Ok(max),
        _ => Err("a whole number of candidates, at least 1 (--all returns every candidate)".into()),
    }
}

pub(crate) fn run(args: &GraspsArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let (loaded, _) = load_file(&args.mesh, None, &LoadOptions::default())?;
    let (gripper, mode) = gripper_and_mode(args.gripper, args.mode.as_deref())?;
    let fingers = gripper.spec().modes[mode].fingers.len();
    let mut options = GraspOptions::for_fingers(fingers);
    if let Some(deg) = args.tolerance_deg {
        anyhow::ensure!(
            deg.is_finite() && (0.0..90.0).contains(&deg),
            "--tolerance-deg must be in [0, 90), got {deg}"
        );
        options.angle_tolerance_rad = deg.to_radians();
    }
    anyhow::ensure!(
        args.friction.is_finite() && args.friction >= 0.0,
        "--friction must be a finite number ≥ 0, got {}",
        args.friction
    );
    options.friction.coefficient = args.friction;
    if args.all {
        options.max_candidates = None;
    } else if let Some(max) = args.max {
        anyhow::ensure!(
            max > 0,
            "--max 0: must be at least 1 (--all returns every candidate)"
        );
        options.max_candidates = Some(max);
    }
    options.require_force_closure = !args.keep_unstable;
    if args.thesis_order {
        options.order = CandidateOrder::Thesis;
    }
    if args.exhaustive {
        options.search = PairSearch::Exhaustive;
    }
    let pool = thread_pool(args.threads)?;
    let warnings = warn_about(&args.mesh, &loaded, true);
    let start = Instant::now();
    let found = GraspMesh::with_workers(&loaded.mesh, &RayonWorkers(&pool))
        .and_then(|mesh| find_candidates(&mesh, &gripper, mode, &options))
        .with_context(|| format!("{}", args.mesh.display()))?;
    let time_ms = elapsed_ms(start);
    let report = GraspsReport {
        count: found.candidates.len(),
        candidates: found.candidates.iter().map(CandidateJson::from).collect(),
        time_ms,
        threads: pool.current_num_threads(),
        warnings,
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "{} candidates for {} in {:.2} ms on {} threads ({} faces, {} forbidden)",
            report.count,
            gripper.name(),
            time_ms,
            report.threads,
            loaded.mesh.face_count(),
            loaded.mesh.forbidden_count()
        )?;
        for (i, c) in found.candidates.iter().enumerate().take(20) {
            writeln!(
                out,
                "{i:>3}: faces {:?} width {:.4} m quality {:.4}",
                c.faces, c.width_m, c.quality
            )?;
        }
    }
    Ok(())
}

#[derive(Debug, Serialize)]
struct BenchCase {
    object: String,
    faces: usize,
    gripper: &'static str,
    mode: String,
    /// Candidates returned by default (at most `DEFAULT_MAX_CANDIDATES`).
    candidates: usize,
    /// Candidates passing the geometric tests (the thesis's whole heap).
    geometric: usize,
    /// Candidates scored exactly (6-D hull) for the default result.
    scored: usize,
    /// The default call as the CLI makes it: prepare the BVH + geometric search + the best
    /// `DEFAULT_MAX_CANDIDATES` scored and ordered, on the report's threads.
    heap_ms: f64,
    /// The same with every candidate scored (`--all`).
    heap_all_ms: f64,
    /// The default call on one thread, as the page makes it (only when `threads` > 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    heap_one_thread_ms: Option<f64>,
}

#[derive(Debug, Serialize)]
struct BenchReport {
    benchmark: &'static str,
    repeats: usize,
    /// Threads of `heap_ms` and `heap_all_ms`.
    threads: usize,
    cases: Vec<BenchCase>,
}

fn default_meshes_folder() -> PathBuf {
    let relative = PathBuf::from("assets/meshes");
    if relative.is_dir() {
        relative
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/meshes")
    }
}

fn time_case(
    name: &str,
    mesh: &TriangleMesh,
    choice: GripperChoice,
    mode: &str,
    repeats: usize,
    pool: &rayon::ThreadPool,
) -> anyhow::Result<BenchCase> {
    let (gripper, mode_index) = gripper_and_mode(choice, Some(mode))?;
    let fingers = gripper.spec().modes[mode_index].fingers.len();
    let run = |max: Option<usize>, workers: &dyn Workers| -> (f64, usize, usize, usize) {
        let options = GraspOptions {
            max_candidates: max,
            ..GraspOptions::for_fingers(fingers)
        };
        let mut times = Vec::with_capacity(repeats);
        let (mut count, mut geometric, mut scored) = (0, 0, 0);
        for _ in 0..repeats {
            let start = Instant::now();
            let found = GraspMesh::with_workers(mesh, workers)
                .and_then(|m| find_candidates(&m, &gripper, mode_index, &options));
            times.push(elapsed_ms(start));
            if let Ok(found) = found {
                count = found.candidates.len();
                geometric = found.stats.geometric;
                scored = found.stats.geometric
                    - found.stats.unscored
                    - found.stats.not_force_closure.min(found.stats.geometric);
            }
        }
        (median(times), count, geometric, scored)
    };
    let default_max = GraspOptions::for_fingers(fingers).max_candidates;
    let workers = RayonWorkers(pool);
    let (heap_ms, candidates, geometric, scored) = run(default_max, &workers);
    let (heap_all_ms, _, _, _) = run(None, &workers);
    let heap_one_thread_ms =
        (pool.current_num_threads() > 1).then(|| run(default_max, &OneThread).0);
    Ok(BenchCase {
        object: name.to_string(),
        faces: mesh.face_count(),
        gripper: choice.builtin_name(),
        mode: mode.to_string(),
        candidates,
        geometric,
        scored,
        heap_ms,
        heap_all_ms,
        heap_one_thread_ms,
    })
}

/// The benchmark meshes of `bench mesh`: (label, path under assets/meshes).
const MESH_CASES: &[(&str, &str)] = &[
    ("1k", "objects/drake_yellow_bell_pepper.obj"),
    ("16k", "fragile/ycb_006_mustard_bottle_fragile.obj"),
    ("100k", "objects/oded_koala_figurine.obj"),
];

pub(crate) fn run_bench(args: &BenchGraspsArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let repeats = args.repeats.max(1);
    let pool = thread_pool(args.threads)?;
    let mut cases = Vec::new();
    let builtin: &[(BuiltinObject, GripperChoice, &str)] = &[
        (BuiltinObject::Cube, GripperChoice::TwoFinger, "pinch"),
        (
            BuiltinObject::Cylinder,
            GripperChoice::ThreeFinger,
            "three_jaw",
        ),
        (
            BuiltinObject::Sphere,
            GripperChoice::ThreeFinger,
            "three_jaw",
        ),
        (BuiltinObject::Bottle, GripperChoice::TwoFinger, "pinch"),
        (BuiltinObject::LightBulb, GripperChoice::TwoFinger, "pinch"),
        (BuiltinObject::Flashlight, GripperChoice::TwoFinger, "pinch"),
        (BuiltinObject::Bottle, GripperChoice::Robotiq, "basic"),
    ];
    let wanted = |name: &str| args.only.as_deref().is_none_or(|only| name.contains(only));
    for &(object, choice, mode) in builtin {
        if !wanted(object.file_stem()) {
            continue;
        }
        cases.push(time_case(
            object.file_stem(),
            &object.mesh(),
            choice,
            mode,
            repeats,
            &pool,
        )?);
    }
    let folder = args.meshes.clone().unwrap_or_else(default_meshes_folder);
    // The real meshes with every gripper that fits them: two fingers, the Festo's three jaws
    // and the Robotiq's grip (one finger against two).
    let grippers: &[(GripperChoice, &str)] = &[
        (GripperChoice::TwoFinger, "pinch"),
        (GripperChoice::ThreeFinger, "three_jaw"),
        (GripperChoice::Robotiq, "basic"),
    ];
    for (label, relative) in MESH_CASES {
        if !wanted(&format!("{label} {relative}")) {
            continue;
        }
        let path = folder.join(relative);
        let (loaded, _) = load_file(&path, None, &LoadOptions::default())
            .with_context(|| format!("benchmark mesh {}", path.display()))?;
        for &(choice, mode) in grippers {
            cases.push(time_case(
                &format!("{label} {relative}"),
                &loaded.mesh,
                choice,
                mode,
                repeats,
                &pool,
            )?);
        }
    }
    let report = BenchReport {
        benchmark: "grasps",
        repeats,
        threads: pool.current_num_threads(),
        cases,
    };
    if args.json {
        serde_json::to_writer(&mut *out, &report)?;
        writeln!(out)?;
    } else {
        writeln!(out, "threads: {}", report.threads)?;
        for c in &report.cases {
            let one_thread = c
                .heap_one_thread_ms
                .map_or(String::new(), |ms| format!(" | one thread {ms:8.3} ms"));
            writeln!(
                out,
                "{:>50} {:>7} faces {:>22}/{:<9}: {:>3} of {:>5} candidates ({:>4} scored) | default {:8.3} ms | all {:8.3} ms{one_thread}",
                c.object,
                c.faces,
                c.gripper,
                c.mode,
                c.candidates,
                c.geometric,
                c.scored,
                c.heap_ms,
                c.heap_all_ms
            )?;
        }
    }
    Ok(())
}
