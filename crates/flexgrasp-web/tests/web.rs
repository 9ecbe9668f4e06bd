//! Browser tests of the wasm entry point (`wasm-pack test --headless --chrome crates/flexgrasp-web`).
#![cfg(target_arch = "wasm32")]

use flexgrasp_web::WebHandle;
use flexgrasp_web::web::{ERROR_ELEMENT_ID, STATUS_ELEMENT_ID};
use wasm_bindgen::JsValue;
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

fn get(object: &JsValue, key: &str) -> JsValue {
    js_sys::Reflect::get(object, &JsValue::from_str(key)).expect("a readable property")
}

#[wasm_bindgen_test]
fn state_is_a_plain_object_with_the_loaded_cube() {
    let handle = WebHandle::new();
    assert_eq!(handle.error(), None);
    let state = handle.state().expect("state serialises");
    let object: &js_sys::Object = wasm_bindgen::JsCast::dyn_ref(&state).expect("an object");
    assert_eq!(
        js_sys::Object::get_prototype_of(object),
        js_sys::Object::get_prototype_of(&js_sys::Object::new()),
        "a plain object, not a Map"
    );
    let mut keys: Vec<String> = js_sys::Object::keys(object)
        .iter()
        .filter_map(|key| key.as_string())
        .collect();
    keys.sort();
    assert_eq!(keys, ["faces", "forbidden_faces", "object_name", "ready"]);
    assert_eq!(get(&state, "ready"), JsValue::TRUE);
    let faces = get(&state, "faces").as_f64().expect("faces is a number");
    let forbidden = get(&state, "forbidden_faces")
        .as_f64()
        .expect("forbidden_faces is a number");
    assert!(faces > 0.0);
    assert!((0.0..=faces).contains(&forbidden));
    assert_eq!(
        get(&state, "object_name").as_string().as_deref(),
        Some("Cube")
    );
}

#[wasm_bindgen_test]
fn render_status_writes_ready_into_the_page() {
    let document = web_sys::window()
        .and_then(|window| window.document())
        .expect("a document");
    let body = document.body().expect("a body");
    let status = document.create_element("p").expect("an element");
    status.set_id(STATUS_ELEMENT_ID);
    let error = document.create_element("p").expect("an element");
    error.set_id(ERROR_ELEMENT_ID);
    error.set_attribute("hidden", "").expect("hidden is set");
    body.append_child(&status).expect("appended");
    body.append_child(&error).expect("appended");

    let handle = WebHandle::new();
    handle.render_status().expect("renders");
    let text = status.text_content().unwrap_or_default();
    assert!(text.starts_with("Ready — Cube: "), "{text}");
    assert_eq!(text, handle.status_text());
    assert_eq!(status.get_attribute("data-ready").as_deref(), Some("true"));
    assert!(error.has_attribute("hidden"), "no error is shown");

    status.remove();
    error.remove();
}
