//! The objects the page can show: the built-in ones (shipped inside the wasm module) and meshes
//! the user uploads, with the length unit their files are in.
//!
//! This module turns files (names and bytes) into metre-scale [`TriangleMesh`]es with the core's
//! loaders and explains failures in plain words; it keeps no state and knows nothing of the
//! browser.

use flexgrasp_core::mesh::load::{LoadOptions, MeshError, MeshFormat, MtlFile, load_mesh_named};
use flexgrasp_core::mesh::{MeshWarning, TriangleMesh};
use flexgrasp_core::shapes::BuiltinObject;
use serde::{Deserialize, Serialize};

/// The most faces the page loads: more is slow to paint and heavy for the GPU (the loaders'
/// own default cap is 2,000,000).
pub const PAGE_MAX_FACES: usize = 1_000_000;

/// A file the user chose (or dropped): its name and its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFile {
    /// The file name, e.g. `mug.obj`.
    pub name: String,
    /// The file's content.
    pub bytes: Vec<u8>,
}

/// One built-in object's files, embedded at build time from `assets/objects/`.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinFiles {
    /// Which object.
    pub object: BuiltinObject,
    /// The OBJ text.
    pub obj: &'static [u8],
    /// The MTL text (named `<stem>.mtl` by the OBJ's `mtllib`).
    pub mtl: &'static [u8],
}

macro_rules! builtin {
    ($object:ident, $stem:literal) => {
        BuiltinFiles {
            object: BuiltinObject::$object,
            obj: include_bytes!(concat!("../../../assets/objects/", $stem, ".obj")),
            mtl: include_bytes!(concat!("../../../assets/objects/", $stem, ".mtl")),
        }
    };
}

/// The built-in objects of the page's "Object" list, in its order (the high-resolution bulb is
/// left out to keep the module small).
pub const BUILTIN_FILES: [BuiltinFiles; 6] = [
    builtin!(Cube, "cube"),
    builtin!(Cylinder, "cylinder"),
    builtin!(Sphere, "sphere"),
    builtin!(Bottle, "bottle"),
    builtin!(LightBulb, "light_bulb"),
    builtin!(Flashlight, "flashlight"),
];

impl BuiltinFiles {
    /// Parses the object (it is in metres).
    pub fn load(&self) -> Result<Loaded, String> {
        let stem = self.object.file_stem();
        let mtl_name = format!("{stem}.mtl");
        let mtl = [MtlFile {
            name: &mtl_name,
            bytes: self.mtl,
        }];
        load_mesh_named(&format!("{stem}.obj"), self.obj, &mtl, &load_options())
            .map(|loaded| Loaded {
                mesh: loaded.mesh,
                warnings: loaded.warnings,
                units: Units::Metres,
                units_guessed: false,
            })
            .map_err(|error| describe_error(self.object.display_name(), &error))
    }
}

/// The length unit a mesh file is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Units {
    /// Metres.
    #[serde(rename = "m")]
    Metres,
    /// Centimetres.
    #[serde(rename = "cm")]
    Centimetres,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetres,
}

impl Units {
    /// Every unit, in the order of the page's "Units" list.
    pub const ALL: [Units; 3] = [Units::Metres, Units::Centimetres, Units::Millimetres];

    /// Metres per unit.
    pub fn metres(self) -> f32 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
        }
    }

    /// The symbol: `m`, `cm` or `mm` (also the page's option values).
    pub fn symbol(self) -> &'static str {
        match self {
            Units::Metres => "m",
            Units::Centimetres => "cm",
            Units::Millimetres => "mm",
        }
    }

    /// The unit with symbol `symbol`.
    pub fn from_symbol(symbol: &str) -> Option<Units> {
        Self::ALL.into_iter().find(|u| u.symbol() == symbol)
    }

    /// Guesses a file's unit from the largest side of its bounding box, in file units, for
    /// objects a hand can grasp (about 1 cm to 1 m): up to 1 it is metres, up to 10 centimetres,
    /// above that millimetres. CAD and STL files are mostly in millimetres and scans in metres;
    /// centimetre files of objects over 10 cm are read as millimetres and need the unit set by
    /// hand.
    pub fn guess(largest_side: f32) -> Units {
        if !largest_side.is_finite() || largest_side <= 1.0 {
            Units::Metres
        } else if largest_side <= 10.0 {
            Units::Centimetres
        } else {
            Units::Millimetres
        }
    }
}

/// A loaded mesh, in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The mesh, scaled to metres.
    pub mesh: TriangleMesh,
    /// What the loader fixed or skipped.
    pub warnings: Vec<MeshWarning>,
    /// The unit the file was read in.
    pub units: Units,
    /// Whether [`Loaded::units`] was guessed from the size.
    pub units_guessed: bool,
}

/// The loader limits of the page.
pub fn load_options() -> LoadOptions {
    LoadOptions {
        max_faces: PAGE_MAX_FACES,
    }
}

/// Files sorted by role: mesh files (OBJ, OFF, STL), material libraries, and the rest.
#[derive(Debug, Default)]
pub struct SortedFiles<'a> {
    /// OBJ, OFF and STL files, in the order given.
    pub meshes: Vec<&'a SourceFile>,
    /// MTL files.
    pub materials: Vec<&'a SourceFile>,
    /// Files of no known kind.
    pub unknown: Vec<&'a SourceFile>,
}

/// Sorts `files` by their extension.
pub fn sort_files(files: &[SourceFile]) -> SortedFiles<'_> {
    let mut sorted = SortedFiles::default();
    for file in files {
        if MeshFormat::from_file_name(&file.name).is_some() {
            sorted.meshes.push(file);
        } else if file.name.to_ascii_lowercase().ends_with(".mtl") {
            sorted.materials.push(file);
        } else {
            sorted.unknown.push(file);
        }
    }
    sorted
}

/// Loads an uploaded mesh file (with the MTL files chosen with it) and scales it to metres,
/// guessing the unit from its size.
pub fn load_upload(mesh: &SourceFile, materials: &[&SourceFile]) -> Result<Loaded, String> {
    let mtl_files: Vec<MtlFile<'_>> = materials
        .iter()
        .map(|file| MtlFile {
            name: &file.name,
            bytes: &file.bytes,
        })
        .collect();
    let loaded = load_mesh_named(&mesh.name, &mesh.bytes, &mtl_files, &load_options())
        .map_err(|error| describe_error(&mesh.name, &error))?;
    let units = Units::guess(loaded.mesh.bbox_size().max_element());
    let mesh = if units == Units::Metres {
        loaded.mesh
    } else {
        loaded.mesh.scaled(units.metres())
    };
    Ok(Loaded {
        mesh,
        warnings: loaded.warnings,
        units,
        units_guessed: true,
    })
}

/// A loader error in plain words, naming the file.
pub fn describe_error(name: &str, error: &MeshError) -> String {
    match error {
        MeshError::TooManyFaces { faces, max, .. } => format!(
            "Could not load {name}: it has {} faces, more than this page's limit of {}. \
             Decimate it first, e.g. `flexgrasp mesh {name} --decimate 0.5 --out smaller.obj`.",
            thousands(*faces),
            thousands(*max)
        ),
        MeshError::UnknownFormat { .. } => format!(
            "Could not load {name}: it is not a mesh file this page reads. Choose an .obj (with \
             its .mtl), .off or .stl file."
        ),
        other => format!("Could not load {name}: {other}."),
    }
}

/// The file name without its extension (`mug.obj` → `mug`), for export names.
pub fn file_stem(name: &str) -> &str {
    let base = name.rsplit(['/', '\\']).next().unwrap_or(name);
    match base.rsplit_once('.') {
        Some((stem, _)) if !stem.is_empty() => stem,
        _ => base,
    }
}

/// `1234567` → `1,234,567`.
pub fn thousands(value: usize) -> String {
    let digits = value.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, digit) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(digit);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn every_builtin_loads_with_its_documented_faces() {
        let expected = [
            ("Cube", 48, 0),
            ("Cylinder", 128, 0),
            ("Sphere", 192, 0),
            ("Bottle", 800, 360),
            ("Light bulb", 816, 312),
            ("Flashlight", 780, 12),
        ];
        for (files, (name, faces, forbidden)) in BUILTIN_FILES.iter().zip(expected) {
            assert_eq!(files.object.display_name(), name);
            let loaded = files.load().expect("a built-in object loads");
            assert_eq!(loaded.mesh.face_count(), faces, "{name}");
            assert_eq!(loaded.mesh.forbidden_count(), forbidden, "{name}");
            assert!(loaded.warnings.is_empty(), "{name}: {:?}", loaded.warnings);
        }
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn units_are_guessed_from_the_largest_side() {
        assert_eq!(Units::guess(0.24), Units::Metres);
        assert_eq!(Units::guess(1.0), Units::Metres);
        assert_eq!(Units::guess(7.0), Units::Centimetres);
        assert_eq!(Units::guess(240.0), Units::Millimetres);
        assert_eq!(Units::guess(f32::NAN), Units::Metres);
        for unit in Units::ALL {
            assert_eq!(Units::from_symbol(unit.symbol()), Some(unit));
        }
        let json = serde_json::to_string(&Units::Millimetres).expect("serialises");
        assert_eq!(json, "\"mm\"");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn an_upload_in_millimetres_is_scaled_to_metres() {
        let obj = b"v 0 0 0\nv 50 0 0\nv 0 50 0\nv 0 0 50\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
        let file = SourceFile {
            name: "tetra.obj".to_owned(),
            bytes: obj.to_vec(),
        };
        let loaded = load_upload(&file, &[]).expect("loads");
        assert_eq!(loaded.units, Units::Millimetres);
        assert!(loaded.units_guessed);
        assert!((loaded.mesh.bbox_size().max_element() - 0.05).abs() < 1e-6);
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn errors_name_the_file_in_plain_words() {
        let bad = SourceFile {
            name: "bad.obj".to_owned(),
            bytes: b"this is not a mesh".to_vec(),
        };
        let error = load_upload(&bad, &[]).expect_err("fails");
        assert!(error.starts_with("Could not load bad.obj: "), "{error}");
        let big = describe_error(
            "big.stl",
            &MeshError::TooManyFaces {
                format: Some(MeshFormat::Stl),
                faces: 3_000_000,
                max: PAGE_MAX_FACES,
            },
        );
        assert!(big.contains("3,000,000 faces"), "{big}");
        assert!(big.contains("limit of 1,000,000"), "{big}");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn files_are_sorted_by_extension_and_named_by_stem() {
        let file = |name: &str| SourceFile {
            name: name.to_owned(),
            bytes: Vec::new(),
        };
        let files = [
            file("a.OBJ"),
            file("a.mtl"),
            file("b.stl"),
            file("notes.txt"),
        ];
        let sorted = sort_files(&files);
        assert_eq!(sorted.meshes.len(), 2);
        assert_eq!(sorted.materials.len(), 1);
        assert_eq!(sorted.unknown.len(), 1);
        assert_eq!(file_stem("dir/mug.fragile.obj"), "mug.fragile");
        assert_eq!(file_stem(".obj"), ".obj");
        assert_eq!(thousands(1_234_567), "1,234,567");
        assert_eq!(thousands(12), "12");
    }
}
