//! Browser glue: the one [`WebHandle`], the start function and the page's status elements.
//!
//! The page has an element `#status` (`role="status"`) for the one-line state and an element
//! `#error` (`role="alert"`, hidden until needed) for errors, including panics.

use std::cell::RefCell;
use std::rc::Rc;

use serde::Serialize;
use wasm_bindgen::prelude::*;

use crate::app::{App, BUILTIN_CUBE};

/// Id of the page element that shows the one-line status.
pub const STATUS_ELEMENT_ID: &str = "status";
/// Id of the page element (`role="alert"`) that shows errors.
pub const ERROR_ELEMENT_ID: &str = "error";
/// Name of the global the handle is published as (`window.flexgrasp`).
pub const GLOBAL_NAME: &str = "flexgrasp";

/// The page's handle on the application: owns the [`App`] and is what JavaScript sees as
/// `window.flexgrasp`.
///
/// The state sits behind `Rc<RefCell<_>>` so that event callbacks added later (canvas, upload
/// controls) can share it with the handle.
#[wasm_bindgen]
pub struct WebHandle {
    app: Rc<RefCell<App>>,
}

impl Default for WebHandle {
    fn default() -> Self {
        Self::new()
    }
}

#[wasm_bindgen]
impl WebHandle {
    /// Starts the application on the built-in cube (parsed by `flexgrasp-core`).
    #[wasm_bindgen(constructor)]
    pub fn new() -> WebHandle {
        WebHandle {
            app: Rc::new(RefCell::new(App::start(&BUILTIN_CUBE))),
        }
    }

    /// The application state as a plain JS object:
    /// `{ ready, faces, forbidden_faces, object_name }`.
    pub fn state(&self) -> Result<JsValue, JsValue> {
        let serializer = serde_wasm_bindgen::Serializer::new().serialize_maps_as_objects(true);
        Ok(self.app.borrow().state().serialize(&serializer)?)
    }

    /// Why the application is not ready, if it failed (`undefined` otherwise).
    pub fn error(&self) -> Option<String> {
        self.app.borrow().error().map(str::to_owned)
    }

    /// The one-line status the page shows, e.g. `Ready — Cube: 12 faces, 0 forbidden`.
    #[wasm_bindgen(js_name = statusText)]
    pub fn status_text(&self) -> String {
        self.app.borrow().status_text()
    }

    /// Writes the status into `#status` and any error into `#error` (shown) of the current
    /// document. Fails when the page has no `#status` element.
    #[wasm_bindgen(js_name = renderStatus)]
    pub fn render_status(&self) -> Result<(), JsValue> {
        let document = document()?;
        let status = document
            .get_element_by_id(STATUS_ELEMENT_ID)
            .ok_or_else(|| JsError::new("the page has no #status element"))?;
        status.set_text_content(Some(&self.status_text()));
        status.set_attribute("data-ready", &self.app.borrow().state().ready.to_string())?;
        if let Some(error) = self.error() {
            show_error(&error);
        }
        Ok(())
    }
}

/// The page's entry point, run by the wasm-bindgen loader once the module is instantiated:
/// installs the panic hook, creates the [`WebHandle`], shows its status and publishes it as
/// `window.flexgrasp`.
#[wasm_bindgen(start)]
pub fn start() -> Result<(), JsValue> {
    install_panic_hook();
    let handle = WebHandle::new();
    handle.render_status()?;
    if let Some(error) = handle.error() {
        web_sys::console::error_1(&JsValue::from_str(&error));
    }
    let window = web_sys::window().ok_or_else(|| JsError::new("no window"))?;
    js_sys::Reflect::set(
        &window,
        &JsValue::from_str(GLOBAL_NAME),
        &JsValue::from(handle),
    )?;
    Ok(())
}

fn document() -> Result<web_sys::Document, JsValue> {
    web_sys::window()
        .and_then(|window| window.document())
        .ok_or_else(|| JsError::new("no document").into())
}

/// Shows `message` in the page's `#error` element (if there is one) and unhides it.
pub fn show_error(message: &str) {
    if let Some(element) = web_sys::window()
        .and_then(|window| window.document())
        .and_then(|document| document.get_element_by_id(ERROR_ELEMENT_ID))
    {
        element.set_text_content(Some(message));
        // Removing an attribute that is absent is not an error; nothing to report either way.
        let _ = element.remove_attribute("hidden");
    }
}

/// Panics are logged to the console in full (instead of wasm's bare "unreachable") and shown in
/// the page's `#error` element. Written here rather than pulled in as `console_error_panic_hook`
/// because the page also needs the message on screen.
fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let message = format!("flexgrasp crashed: {info}");
        web_sys::console::error_1(&JsValue::from_str(&message));
        show_error(&message);
    }));
}
