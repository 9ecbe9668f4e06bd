//! The page's application state, independent of the browser (so it is unit-tested natively).

use flexgrasp_core::mesh::load::{LoadOptions, LoadedMesh, MeshError, MtlFile, load_obj};
use serde::Serialize;

/// A mesh that ships inside the wasm module: an OBJ file and its one MTL file.
#[derive(Debug, Clone, Copy)]
pub struct BuiltinObject {
    /// The name shown to the user and reported as [`AppState::object_name`].
    pub name: &'static str,
    /// The OBJ text.
    pub obj: &'static [u8],
    /// The file name the OBJ's `mtllib` line refers to.
    pub mtl_name: &'static str,
    /// The MTL text.
    pub mtl: &'static [u8],
}

/// The unit cube the page shows at start (`assets/objects/cube.obj` + `cube.mtl`).
pub const BUILTIN_CUBE: BuiltinObject = BuiltinObject {
    name: "Cube",
    obj: include_bytes!("../../../assets/objects/cube.obj"),
    mtl_name: "cube.mtl",
    mtl: include_bytes!("../../../assets/objects/cube.mtl"),
};

impl BuiltinObject {
    /// Parses the object with the core's OBJ loader and default limits.
    pub fn load(&self) -> Result<LoadedMesh, MeshError> {
        let mtl_files = [MtlFile {
            name: self.mtl_name,
            bytes: self.mtl,
        }];
        load_obj(self.obj, &mtl_files, &LoadOptions::default())
    }
}

/// What the page reports about itself; `window.flexgrasp.state()` returns it as a plain object
/// `{ ready, faces, forbidden_faces, object_name }`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct AppState {
    /// True once the current object is loaded and the page can be used.
    pub ready: bool,
    /// Triangles of the current object (0 while none is loaded).
    pub faces: usize,
    /// Triangles of the current object that are forbidden (painted red: never to be touched).
    pub forbidden_faces: usize,
    /// The current object's name (also set when loading it failed).
    pub object_name: String,
}

impl AppState {
    /// The state after `mesh`, named `name`, was loaded.
    pub fn loaded(name: &str, mesh: &LoadedMesh) -> AppState {
        AppState {
            ready: true,
            faces: mesh.mesh.face_count(),
            forbidden_faces: mesh.mesh.forbidden_count(),
            object_name: name.to_owned(),
        }
    }

    /// The state when the object named `name` could not be loaded.
    pub fn failed(name: &str) -> AppState {
        AppState {
            ready: false,
            faces: 0,
            forbidden_faces: 0,
            object_name: name.to_owned(),
        }
    }
}

/// The application: its reported state plus the last error, if any.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct App {
    state: AppState,
    error: Option<String>,
}

impl App {
    /// Starts the application on `object`: parses it and records the outcome.
    pub fn start(object: &BuiltinObject) -> App {
        match object.load() {
            Ok(mesh) => App {
                state: AppState::loaded(object.name, &mesh),
                error: None,
            },
            Err(error) => App {
                state: AppState::failed(object.name),
                error: Some(format!("Could not load {}: {error}", object.name)),
            },
        }
    }

    /// The reported state.
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Why the application is not ready, in plain words, if it failed.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// One line for the page's status element, e.g. `Ready — Cube: 12 faces, 0 forbidden`.
    pub fn status_text(&self) -> String {
        let s = &self.state;
        if s.ready {
            format!(
                "Ready — {}: {} faces, {} forbidden",
                s.object_name, s.faces, s.forbidden_faces
            )
        } else if self.error.is_some() {
            format!("Failed to load {}", s.object_name)
        } else {
            "Loading…".to_owned()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn builtin_cube_loads_and_is_ready() {
        let app = App::start(&BUILTIN_CUBE);
        assert_eq!(app.error(), None);
        let state = app.state();
        assert!(state.ready);
        assert!(state.faces > 0);
        assert!(state.forbidden_faces <= state.faces);
        assert_eq!(state.object_name, "Cube");
        assert_eq!(
            app.status_text(),
            format!(
                "Ready — Cube: {} faces, {} forbidden",
                state.faces, state.forbidden_faces
            )
        );
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn a_broken_object_reports_an_error_and_is_not_ready() {
        let broken = BuiltinObject {
            name: "Broken",
            obj: b"v 0 0 0\nf 1 2 3\n",
            mtl_name: "none.mtl",
            mtl: b"",
        };
        let app = App::start(&broken);
        assert_eq!(app.state(), &AppState::failed("Broken"));
        let error = app.error().expect("an error is reported");
        assert!(error.starts_with("Could not load Broken: "), "{error}");
        assert_eq!(app.status_text(), "Failed to load Broken");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_default_app_is_loading() {
        let app = App::default();
        assert!(!app.state().ready);
        assert_eq!(app.status_text(), "Loading…");
    }

    #[cfg_attr(target_arch = "wasm32", wasm_bindgen_test::wasm_bindgen_test)]
    #[cfg_attr(not(target_arch = "wasm32"), test)]
    fn the_state_serialises_to_the_four_documented_fields() {
        let state = AppState {
            ready: true,
            faces: 12,
            forbidden_faces: 2,
            object_name: "Cube".to_owned(),
        };
        let json = serde_json::to_value(&state).expect("the state serialises");
        assert_eq!(
            json,
            serde_json::json!({ "ready": true, "faces": 12, "forbidden_faces": 2, "object_name": "Cube" })
        );
    }
}
