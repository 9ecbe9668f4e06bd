//! `flexgrasp mesh`: load, preprocess (hull, decimate, subdivide), export and summarise a mesh.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use flexgrasp_core::mesh::load::{LoadOptions, LoadedMesh, MtlFile, load_mesh};
use flexgrasp_core::mesh::topology::edge_report;
use flexgrasp_core::mesh::{
    MeshFormat, MeshWarning, TriangleMesh, decimate, export, hull, subdivide,
};
use serde::Serialize;

use crate::elapsed_ms;

/// Arguments of `flexgrasp mesh`. Preprocessing runs in the order: convex hull, decimate, subdivide.
#[derive(Debug, Args)]
pub struct MeshArgs {
    /// The mesh file: .obj, .off or .stl.
    file: PathBuf,
    /// The MTL file for an OBJ (default: the one its `mtllib` names, next to the OBJ).
    #[arg(long)]
    mtl: Option<PathBuf>,
    /// Decimate to this fraction of the faces, in (0, 1], keeping forbidden borders.
    #[arg(long, value_name = "RATIO")]
    decimate: Option<f32>,
    /// Subdivide each triangle into four, this many times.
    #[arg(long, value_name = "LEVELS")]
    subdivide: Option<u32>,
    /// Replace the mesh by its convex hull (faces inherit the nearest face's flag).
    #[arg(long)]
    convex_hull: bool,
    /// Write the result as OBJ, with its MTL next to it (same name, .mtl).
    #[arg(long, value_name = "OUT.obj")]
    out: Option<PathBuf>,
    /// Refuse meshes with more faces than this.
    #[arg(long, default_value_t = flexgrasp_core::mesh::load::DEFAULT_MAX_FACES)]
    max_faces: usize,
    /// Print one JSON object instead of a summary.
    #[arg(long)]
    json: bool,
}

/// The JSON summary (field names are an interface: keep them).
#[derive(Debug, Serialize)]
struct MeshSummary {
    faces: usize,
    vertices: usize,
    forbidden_faces: usize,
    bbox_m: [f32; 3],
    area_m2: f64,
    watertight: bool,
    warnings: Vec<String>,
    timings_ms: Timings,
}

#[derive(Debug, Serialize)]
struct Timings {
    load: f64,
    preprocess: f64,
}

/// Reads a mesh file and its MTL (explicit, or the `mtllib` next to an OBJ) and loads it.
pub(crate) fn load_file(
    file: &Path,
    mtl: Option<&Path>,
    options: &LoadOptions,
) -> anyhow::Result<(flexgrasp_core::mesh::LoadedMesh, f64)> {
    let name = file.display().to_string();
    // A missing file or a folder is named as such, whatever its name ends with.
    crate::readable(file).with_context(|| format!("{name}: cannot read the file"))?;
    let format = MeshFormat::from_file_name(&name).with_context(|| {
        format!("{name}: unknown mesh format: expected a .obj, .off or .stl file")
    })?;
    let bytes = crate::read_file(file).with_context(|| format!("{name}: cannot read the file"))?;
    let mut mtl_files: Vec<(String, Vec<u8>)> = Vec::new();
    // Libraries named by `mtllib` that could not be read: (file name, why).
    let mut unreadable: Vec<(String, String)> = Vec::new();
    if format == MeshFormat::Obj {
        match mtl {
            Some(path) => {
                let data = crate::read_file(path)
                    .with_context(|| format!("{}: cannot read the MTL file", path.display()))?;
                mtl_files.push((path.display().to_string(), data));
            }
            None => {
                for library in mtllib_names(&bytes) {
                    let path = file.with_file_name(&library);
                    // A missing library is reported by the loader as a warning (its reason
                    // replaced by the file system's below).
                    match crate::read_file(&path) {
                        Ok(data) => mtl_files.push((library, data)),
                        Err(error) => unreadable.push((
                            file_name_of(&library),
                            format!("cannot read {}: {error}", path.display()),
                        )),
                    }
                }
            }
        }
    }
    let mtl_refs: Vec<MtlFile<'_>> = mtl_files
        .iter()
        .map(|(name, bytes)| MtlFile { name, bytes })
        .collect();
    let start = Instant::now();
    let mut loaded = load_mesh(format, &bytes, &mtl_refs, options).with_context(|| name.clone())?;
    for warning in &mut loaded.warnings {
        if let MeshWarning::MaterialLibraryUnreadable { name, reason } = warning
            && let Some((_, why)) = unreadable.iter().find(|(n, _)| *n == file_name_of(name))
        {
            reason.clone_from(why);
        }
    }
    Ok((loaded, elapsed_ms(start)))
}

/// The last component of a library's name as an OBJ gives it.
fn file_name_of(library: &str) -> String {
    Path::new(library)
        .file_name()
        .map_or_else(|| library.to_owned(), |n| n.to_string_lossy().into_owned())
}

/// Writes what loading `file` fixed or skipped (an MTL that could not be read leaves its red
/// faces unforbidden: a user must hear of it) and, when it is to be grasped (`grasped`), whether
/// its surface is open, to stderr, and returns the texts.
pub(crate) fn warn_about(file: &Path, loaded: &LoadedMesh, grasped: bool) -> Vec<String> {
    let mut texts: Vec<String> = loaded.warnings.iter().map(MeshWarning::to_string).collect();
    let report = if grasped {
        Some(edge_report(&loaded.mesh))
    } else {
        None
    };
    if let Some(report) = report.filter(|r| !r.is_watertight()) {
        texts.push(format!(
            "not watertight ({} boundary, {} non-manifold, {} inconsistently oriented edge(s)): the grasp search and the dataset's inside test assume a closed surface",
            report.boundary_edges, report.nonmanifold_edges, report.inconsistent_edges
        ));
    }
    let mut stderr = std::io::stderr();
    for text in &texts {
        // Not eprintln!: it panics when stderr is closed.
        let _ = writeln!(stderr, "warning: {}: {text}", file.display());
    }
    texts
}

/// The file names an OBJ's `mtllib` lines name.
fn mtllib_names(obj: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(obj)
        .lines()
        .filter_map(|l| l.trim_start().strip_prefix("mtllib "))
        .map(|rest| rest.trim().to_owned())
        .filter(|name| !name.is_empty())
        .collect()
}

pub(crate) fn run(args: &MeshArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let options = LoadOptions {
        max_faces: args.max_faces,
    };
    let (loaded, load_ms) = load_file(&args.file, args.mtl.as_deref(), &options)?;
    let mut warnings: Vec<String> = loaded.warnings.iter().map(ToString::to_string).collect();
    let start = Instant::now();
    let mut mesh = loaded.mesh;
    if args.convex_hull {
        mesh = hull::convex_hull(&mesh).context("--convex-hull")?;
    }
    if let Some(ratio) = args.decimate {
        mesh = decimate::decimate(&mesh, ratio).context("--decimate")?;
    }
    if let Some(levels) = args.subdivide {
        mesh = subdivide::subdivide(&mesh, levels, args.max_faces).context("--subdivide")?;
    }
    let preprocess_ms = elapsed_ms(start);
    if let Some(path) = &args.out {
        write_obj(&mesh, path)?;
    }
    let report = edge_report(&mesh);
    if !report.is_watertight() {
        warnings.push(format!(
            "not watertight: {} boundary, {} non-manifold, {} inconsistently oriented edge(s)",
            report.boundary_edges, report.nonmanifold_edges, report.inconsistent_edges
        ));
    }
    let size = mesh.bbox_size();
    let summary = MeshSummary {
        faces: mesh.face_count(),
        vertices: mesh.vertex_count(),
        forbidden_faces: mesh.forbidden_count(),
        bbox_m: size.to_array(),
        area_m2: mesh.total_area(),
        watertight: report.is_watertight(),
        warnings,
        timings_ms: Timings {
            load: load_ms,
            preprocess: preprocess_ms,
        },
    };
    if args.json {
        serde_json::to_writer(&mut *out, &summary)?;
        writeln!(out)?;
    } else {
        print_summary(&args.file, &summary, args.out.as_deref(), out)?;
    }
    Ok(())
}

fn write_obj(mesh: &TriangleMesh, path: &Path) -> anyhow::Result<()> {
    let Some(stem) = path.file_stem().map(|s| s.to_string_lossy().into_owned()) else {
        bail!("--out {}: not a file name", path.display());
    };
    if !path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
    {
        bail!(
            "--out {}: only OBJ is written (with its MTL); give a .obj name",
            path.display()
        );
    }
    let mtl_name = format!("{stem}.mtl");
    let exported = export::to_obj_mtl(mesh, &mtl_name);
    std::fs::write(path, exported.obj)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    let mtl_path = path.with_file_name(&mtl_name);
    std::fs::write(&mtl_path, exported.mtl)
        .with_context(|| format!("{}: cannot write", mtl_path.display()))?;
    Ok(())
}

fn print_summary(
    file: &Path,
    s: &MeshSummary,
    written: Option<&Path>,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    writeln!(out, "{}", file.display())?;
    writeln!(
        out,
        "  faces:      {} ({} forbidden)",
        s.faces, s.forbidden_faces
    )?;
    writeln!(out, "  vertices:   {}", s.vertices)?;
    writeln!(
        out,
        "  size:       {:.4} x {:.4} x {:.4} m",
        s.bbox_m[0], s.bbox_m[1], s.bbox_m[2]
    )?;
    writeln!(out, "  area:       {:.6} m²", s.area_m2)?;
    writeln!(
        out,
        "  watertight: {}",
        if s.watertight { "yes" } else { "no" }
    )?;
    writeln!(
        out,
        "  time:       load {:.1} ms, preprocess {:.1} ms",
        s.timings_ms.load, s.timings_ms.preprocess
    )?;
    for warning in &s.warnings {
        writeln!(out, "  warning:    {warning}")?;
    }
    if let Some(path) = written {
        writeln!(out, "  written:    {}", path.display())?;
    }
    Ok(())
}
