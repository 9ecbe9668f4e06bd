//! The planning worker: the page's own wasm module, run a second time in a Web Worker so that
//! planning never blocks the page.
//!
//! How it is loaded (works with `trunk build --release --offline`, no second build): the page
//! makes a module worker from a small shim (a Blob URL) that imports the page's wasm-bindgen
//! JavaScript (found from Trunk's `<link rel="modulepreload">`), instantiates the page's
//! *compiled* `WebAssembly.Module` (sent in the first message, so nothing is fetched or compiled
//! again), and calls [`worker_start`]. The module's start function sees that there is no window
//! and does nothing. Messages both ways are [`WorkerCommand`] and [`WorkerReply`], serialised
//! with serde-wasm-bindgen: plans, datasets, and the candidates "Show candidates" draws for
//! objects too big for the page's main thread. A job runs to its end inside the worker (the core is synchronous),
//! so "Cancel" terminates the worker and the next job starts a new one.

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_sys::{DedicatedWorkerGlobalScope, MessageEvent, Worker, WorkerOptions, WorkerType};

use crate::candidates::search_candidates;
use crate::planner::{WorkerCommand, WorkerReply, run_dataset, run_job};

/// The shim the worker runs; `%JS%` is replaced by the URL of the page's wasm-bindgen module.
const SHIM: &str = r#"
const queue = [];
self.onmessage = async (first) => {
  self.onmessage = (event) => queue.push(event.data);
  try {
    const bindings = await import("%JS%");
    await bindings.default({ module_or_path: first.data.module });
    bindings.workerStart(queue);
  } catch (error) {
    self.postMessage({ type: "load_failed", message: String(error) });
  }
};
"#;

fn serializer() -> serde_wasm_bindgen::Serializer {
    serde_wasm_bindgen::Serializer::new().serialize_maps_as_objects(true)
}

/// Encodes a message for `postMessage`.
pub fn encode<T: serde::Serialize>(message: &T) -> Result<JsValue, JsValue> {
    Ok(message.serialize(&serializer())?)
}

/// Decodes a message from `postMessage`.
pub fn decode<T: serde::de::DeserializeOwned>(value: JsValue) -> Result<T, JsValue> {
    Ok(serde_wasm_bindgen::from_value(value)?)
}

/// The worker's clock: `performance.now()` in seconds.
fn worker_clock() -> f64 {
    js_sys::Reflect::get(&js_sys::global(), &JsValue::from_str("performance"))
        .ok()
        .and_then(|p| p.dyn_into::<web_sys::Performance>().ok())
        .map_or(0.0, |p| p.now() / 1000.0)
}

fn post(scope: &DedicatedWorkerGlobalScope, reply: &WorkerReply) {
    match encode(reply) {
        Ok(value) => {
            if let Err(error) = scope.post_message(&value) {
                web_sys::console::error_2(&JsValue::from_str("flexgrasp worker: post"), &error);
            }
        }
        Err(error) => {
            web_sys::console::error_2(&JsValue::from_str("flexgrasp worker: encode"), &error)
        }
    }
}

fn handle(scope: &DedicatedWorkerGlobalScope, data: JsValue) {
    let command: WorkerCommand = match decode(data) {
        Ok(command) => command,
        Err(error) => {
            web_sys::console::error_2(&JsValue::from_str("flexgrasp worker: bad message"), &error);
            return;
        }
    };
    let never = || false;
    match command {
        WorkerCommand::Plan(request) => {
            let job = run_job(&request, &worker_clock, &never, &mut |progress| {
                post(scope, &WorkerReply::Progress(progress));
            });
            post(
                scope,
                &WorkerReply::Planned {
                    id: request.id,
                    outcome: Box::new(job.outcome),
                    tasks: job.tasks,
                },
            );
        }
        WorkerCommand::Candidates(request) => {
            let started = worker_clock();
            let result = request
                .mesh
                .to_mesh()
                .and_then(|mesh| search_candidates(&mesh, request.gripper));
            post(
                scope,
                &WorkerReply::Candidates {
                    id: request.id,
                    result,
                    compute_ms: (worker_clock() - started) * 1000.0,
                },
            );
        }
        WorkerCommand::Dataset(request) => {
            let outcome = run_dataset(&request, &worker_clock, &never, &mut |progress| {
                post(scope, &WorkerReply::Progress(progress));
            });
            post(
                scope,
                &WorkerReply::Dataset {
                    id: request.id,
                    outcome,
                },
            );
        }
    }
}

/// The worker's entry (called by the shim): handles the messages that came while the module
/// loaded, then every later one.
#[wasm_bindgen(js_name = workerStart)]
pub fn worker_start(queued: js_sys::Array) -> Result<(), JsValue> {
    std::panic::set_hook(Box::new(|info| {
        web_sys::console::error_1(&JsValue::from_str(&format!(
            "flexgrasp worker crashed: {info}"
        )));
    }));
    let scope: DedicatedWorkerGlobalScope = js_sys::global()
        .dyn_into()
        .map_err(|_| JsError::new("workerStart runs in a dedicated worker only"))?;
    let handler_scope = scope.clone();
    let handler = Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
        handle(&handler_scope, event.data());
    });
    scope.set_onmessage(Some(handler.as_ref().unchecked_ref()));
    // The handler lives as long as the worker.
    handler.forget();
    post(&scope, &WorkerReply::Ready);
    for message in queued.iter() {
        handle(&scope, message);
    }
    Ok(())
}

/// The page's side: one worker, its message handlers and a way to stop it.
pub struct PlanWorker {
    worker: Worker,
    _on_message: Closure<dyn FnMut(MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::ErrorEvent)>,
}

impl std::fmt::Debug for PlanWorker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlanWorker").finish_non_exhaustive()
    }
}

/// The absolute URL of the page's wasm-bindgen JavaScript module (Trunk's modulepreload link).
fn bindings_url(document: &web_sys::Document) -> Result<String, JsValue> {
    let link = document
        .query_selector("link[rel=modulepreload][href$='.js']")?
        .ok_or_else(|| JsError::new("the page has no module preload link for its script"))?;
    let href = link
        .get_attribute("href")
        .ok_or_else(|| JsError::new("the module preload link has no href"))?;
    let base = document
        .base_uri()?
        .ok_or_else(|| JsError::new("the page has no base URL"))?;
    Ok(web_sys::Url::new_with_base(&href, &base)?.href())
}

impl PlanWorker {
    /// Starts a worker; `on_reply` gets its replies, `on_error` a description of a crash.
    pub fn spawn(
        document: &web_sys::Document,
        on_reply: impl Fn(WorkerReply) + 'static,
        on_error: impl Fn(String) + 'static,
    ) -> Result<PlanWorker, JsValue> {
        let url = bindings_url(document)?;
        let shim = SHIM.replace("%JS%", &url.replace('"', "%22"));
        let parts = js_sys::Array::of1(&JsValue::from_str(&shim));
        let options = web_sys::BlobPropertyBag::new();
        options.set_type("text/javascript");
        let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &options)?;
        let blob_url = web_sys::Url::create_object_url_with_blob(&blob)?;
        let worker_options = WorkerOptions::new();
        worker_options.set_type(WorkerType::Module);
        worker_options.set_name("flexgrasp planner");
        let worker = Worker::new_with_options(&blob_url, &worker_options)?;
        // The worker has read the script once it runs; the URL is not needed any more.
        let _ = web_sys::Url::revoke_object_url(&blob_url);
        let on_error = std::rc::Rc::new(on_error);
        let error_for_messages = on_error.clone();
        let on_message = Closure::<dyn FnMut(MessageEvent)>::new(move |event: MessageEvent| {
            let data = event.data();
            let load_failed = js_sys::Reflect::get(&data, &JsValue::from_str("type"))
                .ok()
                .and_then(|t| t.as_string())
                .is_some_and(|t| t == "load_failed");
            if load_failed {
                let message = js_sys::Reflect::get(&data, &JsValue::from_str("message"))
                    .ok()
                    .and_then(|m| m.as_string())
                    .unwrap_or_default();
                error_for_messages(format!("the planner could not start: {message}"));
                return;
            }
            match crate::timings::time("worker reply: decode", || decode::<WorkerReply>(data)) {
                Ok(reply) => on_reply(reply),
                Err(error) => error_for_messages(format!(
                    "the planner sent a message the page does not understand ({error:?})"
                )),
            }
        });
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        let on_error_event =
            Closure::<dyn FnMut(web_sys::ErrorEvent)>::new(move |event: web_sys::ErrorEvent| {
                event.prevent_default();
                on_error(format!("the planner stopped: {}", event.message()));
            });
        worker.set_onerror(Some(on_error_event.as_ref().unchecked_ref()));
        let first = js_sys::Object::new();
        js_sys::Reflect::set(
            &first,
            &JsValue::from_str("module"),
            &wasm_bindgen::module(),
        )?;
        worker.post_message(&first)?;
        Ok(PlanWorker {
            worker,
            _on_message: on_message,
            _on_error: on_error_event,
        })
    }

    /// Sends a command.
    pub fn send(&self, command: &WorkerCommand) -> Result<(), JsValue> {
        self.worker.post_message(&encode(command)?)
    }

    /// Stops the worker at once (whatever it is doing).
    pub fn terminate(&self) {
        self.worker.terminate();
    }
}

impl Drop for PlanWorker {
    fn drop(&mut self) {
        self.worker.set_onmessage(None);
        self.worker.set_onerror(None);
        self.worker.terminate();
    }
}

#[cfg(test)]
mod tests {
    //! The worker boundary in the browser: the request and the reply survive serde-wasm-bindgen
    //! and the plan is the one the core makes directly.
    use super::*;
    use crate::planner::{PlanOutcome, PlanRequest, run_job, task_options, task_request};
    use crate::scenes::{AlgorithmKey, GoalChoice, GripperKey, MeshData, SceneKey};
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test]
    fn a_plan_through_the_worker_messages_equals_the_core_plan() {
        let loaded = crate::objects::BUILTIN_FILES[0].load().expect("cube");
        let request = PlanRequest {
            id: 3,
            scene: SceneKey::Simple,
            object_name: "Cube".into(),
            mesh: MeshData::from_mesh(&loaded.mesh),
            gripper: GripperKey::TwoFingerAdaptive,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named("b".into()),
            seed: 5,
            timeout_secs: 60.0,
            copies: 0,
        };
        let command = WorkerCommand::Plan(request.clone());
        let received: WorkerCommand = decode(encode(&command).expect("encodes")).expect("decodes");
        assert_eq!(received, command);
        let WorkerCommand::Plan(received) = received else {
            panic!("not a plan");
        };
        let outcome = crate::planner::run_plan(&received, &worker_clock, &|| false, &mut |_| {});
        let reply = WorkerReply::Planned {
            id: received.id,
            outcome: Box::new(outcome),
            tasks: Vec::new(),
        };
        let back: WorkerReply = decode(encode(&reply).expect("encodes")).expect("decodes");
        assert_eq!(back, reply);
        let WorkerReply::Planned { outcome, .. } = back else {
            panic!("not a plan");
        };
        assert!(outcome.success, "{}", outcome.error);

        let resolved = SceneKey::Simple.resolve().expect("scene");
        let budget = flexgrasp_core::planning::Budget::timed(60.0, &worker_clock);
        let direct = flexgrasp_core::task::plan_task(
            &resolved,
            &task_request(&request, &resolved),
            flexgrasp_core::task::Algorithm::Analytical,
            &task_options(&request),
            &budget,
        );
        let direct =
            PlanOutcome::from_result(direct, &resolved, AlgorithmKey::Analytical.name(), 5);
        assert_eq!(outcome.grasp, direct.grasp);
        assert_eq!(outcome.stages, direct.stages);
        assert_eq!(outcome.candidates_tried, direct.candidates_tried);
    }

    #[wasm_bindgen_test]
    fn a_candidate_search_through_the_worker_messages_equals_the_main_threads() {
        let loaded = crate::objects::BUILTIN_FILES[0].load().expect("cube");
        let command = WorkerCommand::Candidates(crate::planner::CandidatesRequest {
            id: 9,
            mesh: MeshData::from_mesh(&loaded.mesh),
            gripper: GripperKey::TwoFingerAdaptive,
        });
        let received: WorkerCommand = decode(encode(&command).expect("encodes")).expect("decodes");
        assert_eq!(received, command);
        let WorkerCommand::Candidates(request) = received else {
            panic!("not a candidate search");
        };
        let mesh = request.mesh.to_mesh().expect("mesh");
        let reply = WorkerReply::Candidates {
            id: request.id,
            result: search_candidates(&mesh, request.gripper),
            compute_ms: 1.5,
        };
        let back: WorkerReply = decode(encode(&reply).expect("encodes")).expect("decodes");
        assert_eq!(back, reply);
        let WorkerReply::Candidates { result, .. } = back else {
            panic!("not candidates");
        };
        let main_thread =
            crate::candidates::best_candidates(&loaded.mesh, GripperKey::TwoFingerAdaptive);
        assert_eq!(result, main_thread);
        assert!(result.is_ok_and(|shown| !shown.is_empty()));
        // A note survives the boundary too.
        let note = WorkerReply::Candidates {
            id: 10,
            result: Err("No candidates: every face is forbidden.".into()),
            compute_ms: 0.0,
        };
        assert_eq!(
            decode::<WorkerReply>(encode(&note).expect("encodes")).expect("decodes"),
            note
        );
    }

    #[wasm_bindgen_test]
    fn a_handover_through_the_worker_messages_equals_the_core_handover() {
        let resolved = SceneKey::IndustryLine.resolve().expect("scene");
        let request = PlanRequest {
            id: 4,
            scene: SceneKey::IndustryLine,
            object_name: "bar".into(),
            mesh: MeshData::from_mesh(&resolved.object_meshes[0]),
            gripper: GripperKey::TwoFingerAdaptive,
            algorithm: AlgorithmKey::Analytical,
            goal: GoalChoice::Named("c".into()),
            seed: 2,
            timeout_secs: 60.0,
            copies: 0,
        };
        let command = WorkerCommand::Plan(request.clone());
        let WorkerCommand::Plan(received) =
            decode(encode(&command).expect("encodes")).expect("decodes")
        else {
            panic!("not a plan");
        };
        assert_eq!(received, request);
        let job = run_job(&received, &worker_clock, &|| false, &mut |_| {});
        let reply = WorkerReply::Planned {
            id: received.id,
            outcome: Box::new(job.outcome),
            tasks: job.tasks,
        };
        let back: WorkerReply = decode(encode(&reply).expect("encodes")).expect("decodes");
        assert_eq!(back, reply);
        let WorkerReply::Planned { outcome, tasks, .. } = back else {
            panic!("not a plan");
        };
        assert!(outcome.success, "{}", outcome.error);
        assert!(tasks.is_empty(), "a handover is one plan");
        let robots: std::collections::BTreeSet<&str> =
            outcome.stages.iter().map(|s| s.robot.as_str()).collect();
        assert_eq!(robots.len(), 2, "both arms have stages");

        let budget = flexgrasp_core::planning::Budget::timed(60.0, &worker_clock);
        let direct = flexgrasp_core::task::plan_handover_task(
            &resolved,
            "bar",
            &flexgrasp_core::task::Goal::Named("c".into()),
            0,
            1,
            &task_options(&request),
            &budget,
        )
        .expect("the core plans the handover");
        let direct = PlanOutcome::from_handover(&direct, &resolved, 2);
        assert_eq!(outcome.grasp, direct.grasp);
        assert_eq!(outcome.taker_grasp, direct.taker_grasp);
        assert_eq!(outcome.stages, direct.stages);
    }
}
