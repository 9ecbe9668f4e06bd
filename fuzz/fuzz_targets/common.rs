//! What every target checks once a load succeeds: export to OBJ + MTL and reload (round trip),
//! and the edge topology report.

use flexgrasp_core::mesh::export::to_obj_mtl;
use flexgrasp_core::mesh::load::{LoadOptions, LoadedMesh, MtlFile, load_obj};
use flexgrasp_core::mesh::topology::edge_report;

/// The face cap every target loads with.
pub const OPTIONS: LoadOptions = LoadOptions { max_faces: 100_000 };

/// Exercises what a user does next with a loaded mesh and checks the round-trip property:
/// load → export → load gives the same faces, forbidden flags, vertices and edge topology.
pub fn check_loaded(loaded: &LoadedMesh) {
    let mesh = &loaded.mesh;
    let report = edge_report(mesh);
    assert!(report.edges <= mesh.face_count() * 3);

    let export = to_obj_mtl(mesh, "x.mtl");
    let mtl = [MtlFile {
        name: "x.mtl",
        bytes: export.mtl.as_bytes(),
    }];
    let reloaded = match load_obj(export.obj.as_bytes(), &mtl, &OPTIONS) {
        Ok(reloaded) => reloaded,
        Err(error) => panic!("the export of a loaded mesh does not reload: {error}"),
    };
    let again = &reloaded.mesh;
    assert_eq!(again.face_count(), mesh.face_count(), "face count changed");
    assert_eq!(
        again.forbidden_count(),
        mesh.forbidden_count(),
        "forbidden count changed"
    );
    assert_eq!(again.forbidden(), mesh.forbidden(), "forbidden flags moved");
    assert_eq!(
        again.vertex_count(),
        mesh.vertex_count(),
        "vertex count changed"
    );
    assert_eq!(edge_report(again), report, "edge topology changed");
}
