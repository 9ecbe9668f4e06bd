//! `flexgrasp bench …`: timing runs with JSON output (never timed unit tests).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Subcommand;
use flexgrasp_core::mesh::load::LoadOptions;
use flexgrasp_core::mesh::{decimate, hull};
use serde::Serialize;

use crate::elapsed_ms;
use crate::mesh_command::load_file;

/// Which benchmark to run.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Load + face geometry, decimation to 10% and convex hull on meshes of about 1k, 16k and 100k faces.
    Mesh {
        /// Folder holding the benchmark meshes (default: the repository's assets/meshes).
        #[arg(long)]
        meshes: Option<PathBuf>,
        /// Runs per measurement; the median is reported.
        #[arg(long, default_value_t = 7)]
        repeats: usize,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// The meshes measured: (label, path under assets/meshes, MTL if any).
const MESH_CASES: &[(&str, &str)] = &[
    ("1k", "objects/drake_yellow_bell_pepper.obj"),
    ("16k", "fragile/ycb_006_mustard_bottle_fragile.obj"),
    ("100k", "objects/oded_koala_figurine.obj"),
];

#[derive(Debug, Serialize)]
struct MeshBenchReport {
    benchmark: &'static str,
    repeats: usize,
    cases: Vec<MeshCase>,
}

#[derive(Debug, Serialize)]
struct MeshCase {
    name: &'static str,
    file: String,
    faces: usize,
    forbidden_faces: usize,
    load_geometry_ms: f64,
    decimate_10pct_ms: f64,
    decimated_faces: usize,
    decimated_forbidden_faces: usize,
    hull_ms: f64,
    hull_faces: usize,
}

pub(crate) fn run(which: &BenchCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match which {
        BenchCommand::Mesh {
            meshes,
            repeats,
            json,
        } => {
            let folder = meshes.clone().unwrap_or_else(default_meshes_folder);
            let report = bench_mesh(&folder, (*repeats).max(1))?;
            if *json {
                serde_json::to_writer(&mut *out, &report)?;
                writeln!(out)?;
            } else {
                for c in &report.cases {
                    writeln!(
                        out,
                        "{:>5} faces {:>7}: load+geometry {:7.2} ms | decimate 10% {:7.2} ms -> {} faces | hull {:6.2} ms -> {} faces",
                        c.name,
                        c.faces,
                        c.load_geometry_ms,
                        c.decimate_10pct_ms,
                        c.decimated_faces,
                        c.hull_ms,
                        c.hull_faces
                    )?;
                }
            }
            Ok(())
        }
    }
}

fn default_meshes_folder() -> PathBuf {
    let relative = PathBuf::from("assets/meshes");
    if relative.is_dir() {
        relative
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/meshes")
    }
}

fn median(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

fn bench_mesh(folder: &Path, repeats: usize) -> anyhow::Result<MeshBenchReport> {
    let mut cases = Vec::new();
    for (name, relative) in MESH_CASES {
        let path = folder.join(relative);
        let mut load_times = Vec::with_capacity(repeats);
        let mut loaded = None;
        for _ in 0..repeats {
            let (mesh, ms) = load_file(&path, None, &LoadOptions::default())
                .with_context(|| format!("benchmark mesh {}", path.display()))?;
            load_times.push(ms);
            loaded = Some(mesh.mesh);
        }
        let mesh = loaded.context("no run")?;
        let mut decimate_times = Vec::with_capacity(repeats);
        let mut hull_times = Vec::with_capacity(repeats);
        let mut decimated = None;
        let mut hulled = None;
        for _ in 0..repeats {
            let start = Instant::now();
            decimated = Some(decimate::decimate(&mesh, 0.1)?);
            decimate_times.push(elapsed_ms(start));
            let start = Instant::now();
            hulled = Some(hull::convex_hull(&mesh)?);
            hull_times.push(elapsed_ms(start));
        }
        let decimated = decimated.context("no run")?;
        let hulled = hulled.context("no run")?;
        cases.push(MeshCase {
            name,
            file: relative.to_string(),
            faces: mesh.face_count(),
            forbidden_faces: mesh.forbidden_count(),
            load_geometry_ms: median(load_times),
            decimate_10pct_ms: median(decimate_times),
            decimated_faces: decimated.face_count(),
            decimated_forbidden_faces: decimated.forbidden_count(),
            hull_ms: median(hull_times),
            hull_faces: hulled.face_count(),
        });
    }
    Ok(MeshBenchReport {
        benchmark: "mesh",
        repeats,
        cases,
    })
}
