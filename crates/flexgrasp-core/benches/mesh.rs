//! Criterion benchmark of the mesh pipeline: load + face geometry, decimation to 10 % and convex
//! hull on real meshes of about 1k, 16k and 100k faces (`cargo bench -p flexgrasp-core`).
//! `flexgrasp bench mesh --json` measures the same through the CLI.

#[cfg(not(target_arch = "wasm32"))]
mod native {
    use std::hint::black_box;
    use std::path::Path;

    use criterion::{Criterion, criterion_group};
    use flexgrasp_core::mesh::load::{LoadOptions, MtlFile, load_obj};
    use flexgrasp_core::mesh::{decimate, hull};

    const CASES: &[(&str, &str, Option<&str>)] = &[
        ("1k", "objects/drake_yellow_bell_pepper.obj", None),
        (
            "16k",
            "fragile/ycb_006_mustard_bottle_fragile.obj",
            Some("fragile/ycb_006_mustard_bottle_fragile.mtl"),
        ),
        ("100k", "objects/oded_koala_figurine.obj", None),
    ];

    fn read(relative: &str) -> Vec<u8> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../assets/meshes")
            .join(relative);
        std::fs::read(&path).unwrap_or_else(|e| panic!("benchmark mesh {}: {e}", path.display()))
    }

    fn mesh_pipeline(c: &mut Criterion) {
        for &(name, obj, mtl) in CASES {
            let obj_bytes = read(obj);
            let mtl_bytes = mtl.map(read);
            let mtl_files: Vec<MtlFile<'_>> = mtl
                .iter()
                .zip(&mtl_bytes)
                .map(|(name, bytes)| MtlFile { name, bytes })
                .collect();
            let options = LoadOptions::default();
            let mut group = c.benchmark_group(format!("mesh_{name}"));
            group.sample_size(20);
            group.bench_function("load_geometry", |b| {
                b.iter(|| {
                    load_obj(black_box(&obj_bytes), &mtl_files, &options)
                        .map(|l| l.mesh.face_count())
                })
            });
            let mesh = match load_obj(&obj_bytes, &mtl_files, &options) {
                Ok(loaded) => loaded.mesh,
                Err(e) => panic!("{obj}: {e}"),
            };
            group.bench_function("decimate_10pct", |b| {
                b.iter(|| decimate::decimate(black_box(&mesh), 0.1))
            });
            group.bench_function("convex_hull", |b| {
                b.iter(|| hull::convex_hull(black_box(&mesh)))
            });
            group.finish();
        }
    }

    criterion_group!(benches, mesh_pipeline);

    pub fn main() {
        benches();
        Criterion::default().configure_from_args().final_summary();
    }
}

fn main() {
    #[cfg(not(target_arch = "wasm32"))]
    native::main();
}
