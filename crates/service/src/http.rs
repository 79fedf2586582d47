//! The control and status API (axum, loopback by default): `GET /health`, `GET /metrics`
//! (Prometheus / OpenMetrics text), `GET /status` (JSON: what the service waits for, every
//! datagram counted, the recording, each garment's state), `POST /calibrate` (optional
//! body `{"garment": 3, "mode": "heading"}`; default every garment, `"mode": "pose"`: a
//! held calibration pose; `"heading"`: a heading reset), `POST /recording/start` (optional body
//! `{"name": "session-1.mcap"}`: a file name in the recordings folder, never a path),
//! `POST /recording/stop`.
//!
//! With an API token (`http.token`), every `POST` must carry `Authorization: Bearer
//! <token>`, compared in constant time; 401 otherwise. The API sends no CORS headers, so a
//! web page in a browser cannot read it or send it JSON.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use crossbeam_channel::{Sender, TrySendError};
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;
use tokio::sync::oneshot;

use crate::ingest::IngestCounters;
use crate::metrics::Metrics;
use crate::recordings;

/// The answer to a command: status code and JSON body.
pub type Reply = oneshot::Sender<(StatusCode, Value)>;

/// A request from the API to the frame loop.
#[derive(Debug)]
pub enum Command {
    /// Calibrate one garment, or every garment: in a held pose, or the heading only.
    Calibrate {
        /// The garment, or all.
        garment: Option<u16>,
        /// Which calibration.
        mode: CalibrationMode,
        /// The outcome.
        reply: Reply,
    },
    /// Start recording to the file `name` in the recordings folder (default: a name made
    /// from the time).
    StartRecording {
        /// A file name, already checked by [`recordings::validate_name`].
        name: Option<String>,
        /// The outcome.
        reply: Reply,
    },
    /// Stop recording.
    StopRecording {
        /// The outcome.
        reply: Reply,
    },
}

/// What `POST /calibrate` does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationMode {
    /// Look for a held calibration pose and derive every sensor's mount afresh (default).
    Pose,
    /// Re-align every IMU's heading to the head's now, keeping the mounts (the wearer stands
    /// upright facing forward; no T-pose).
    Heading,
}

/// What the handlers share with the frame loop.
#[derive(Clone)]
pub struct ApiState {
    /// The metrics registry.
    pub metrics: Arc<Mutex<Metrics>>,
    /// The latest status document.
    pub status: Arc<Mutex<Value>>,
    /// Commands to the frame loop.
    pub commands: Sender<Command>,
    /// SHA-256 of the API token, if one is set (compared digest to digest, so neither the
    /// time taken nor the length compared depends on the token).
    pub token_sha256: Option<[u8; 32]>,
    /// The recordings folder, for its disk usage.
    pub recordings_dir: PathBuf,
    /// The socket reader's counts, read at each scrape.
    pub ingest: Arc<IngestCounters>,
    /// The live view's frames (`GET /live`); `None` when `http.live_view` is off.
    pub live: Option<crate::web::LiveFeed>,
}

/// SHA-256 of a token, as [`ApiState::token_sha256`] holds it.
pub fn token_digest(token: &str) -> [u8; 32] {
    Sha256::digest(token.as_bytes()).into()
}

/// The API's routes.
pub fn router(state: ApiState) -> Router {
    Router::new()
        .route("/health", get(health))
        .route("/metrics", get(metrics))
        .route("/status", get(status))
        .route("/calibrate", post(calibrate))
        .route("/recording/start", post(start_recording))
        .route("/recording/stop", post(stop_recording))
        .merge(crate::web::routes())
        .with_state(state)
}

async fn health(State(state): State<ApiState>) -> Json<Value> {
    let status = state.status.lock().expect("status lock").clone();
    Json(json!({
        "status": "ok",
        "state": status.get("state").cloned().unwrap_or(Value::from("starting")),
        "frames": status.get("frames").cloned().unwrap_or(Value::from(0)),
        "calibrated": status.get("calibrated").cloned().unwrap_or(Value::from(false)),
    }))
}

async fn metrics(State(state): State<ApiState>) -> Response {
    let dir = state.recordings_dir.clone();
    // Walking the folder and statvfs touch the disk: off the async workers.
    let space = tokio::task::spawn_blocking(move || {
        (
            recordings::dir_usage_bytes(&dir),
            recordings::free_bytes(&dir),
        )
    })
    .await
    .unwrap_or((0, None));
    let text = {
        let metrics = state.metrics.lock().expect("metrics lock");
        metrics.recordings_space(space.0, space.1);
        let (received, dropped) = state.ingest.get();
        metrics.observe_ingest(received, dropped);
        metrics.render()
    };
    (
        [(
            header::CONTENT_TYPE,
            "application/openmetrics-text; version=1.0.0; charset=utf-8",
        )],
        text,
    )
        .into_response()
}

async fn status(State(state): State<ApiState>) -> Json<Value> {
    Json(state.status.lock().expect("status lock").clone())
}

/// `Ok` when no token is set or the request carries it.
fn authorize(state: &ApiState, headers: &HeaderMap) -> Result<(), Response> {
    let Some(expected) = &state.token_sha256 else {
        return Ok(());
    };
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, token)| token.trim());
    let matches = given.is_some_and(|token| bool::from(token_digest(token).ct_eq(expected)));
    if matches {
        return Ok(());
    }
    let message = if given.is_some() {
        "the API token is wrong"
    } else {
        "this endpoint needs `Authorization: Bearer <token>` (http.token)"
    };
    Err((
        StatusCode::UNAUTHORIZED,
        [(header::WWW_AUTHENTICATE, "Bearer")],
        Json(json!({ "error": message })),
    )
        .into_response())
}

fn answer(code: StatusCode, body: Value) -> Response {
    (code, Json(body)).into_response()
}

fn bad_request(message: impl Into<String>) -> Response {
    answer(StatusCode::BAD_REQUEST, json!({ "error": message.into() }))
}

/// Send `command` (made with its reply channel) and wait for the frame loop's answer.
async fn ask(state: &ApiState, command: impl FnOnce(Reply) -> Command) -> Response {
    let (reply, outcome) = oneshot::channel();
    match state.commands.try_send(command(reply)) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) => {
            return answer(
                StatusCode::SERVICE_UNAVAILABLE,
                json!({ "error": "the service is busy; try again" }),
            );
        }
        Err(TrySendError::Disconnected(_)) => return unavailable(),
    }
    outcome
        .await
        .map_or_else(|_| unavailable(), |(code, body)| answer(code, body))
}

/// The body as a JSON object with only the `allowed` keys (an empty body is an empty
/// object).
fn object_body(body: &[u8], allowed: &[&str]) -> Result<serde_json::Map<String, Value>, String> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Ok(serde_json::Map::new());
    }
    let value: Value =
        serde_json::from_slice(body).map_err(|e| format!("the body is not JSON: {e}"))?;
    let Value::Object(object) = value else {
        return Err("the body must be a JSON object".into());
    };
    if let Some(key) = object.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(format!(
            "unknown field `{key}`; this endpoint takes {}",
            allowed
                .iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(object)
}

async fn calibrate(State(state): State<ApiState>, headers: HeaderMap, body: Bytes) -> Response {
    if let Err(refused) = authorize(&state, &headers) {
        return refused;
    }
    let object = match object_body(&body, &["garment", "mode"]) {
        Ok(object) => object,
        Err(message) => return bad_request(message),
    };
    let mode = match object.get("mode").map(|m| m.as_str()) {
        None | Some(Some("pose")) => CalibrationMode::Pose,
        Some(Some("heading")) => CalibrationMode::Heading,
        Some(_) => {
            return bad_request(
                "`mode` must be \"pose\" (a held calibration pose, the default) or \"heading\" (a heading reset)",
            );
        }
    };
    let garment = match object.get("garment") {
        None => None,
        Some(value) => match value.as_u64().and_then(|g| u16::try_from(g).ok()) {
            Some(garment) => Some(garment),
            None => return bad_request("`garment` must be a garment id, 0 to 65535"),
        },
    };
    ask(&state, |reply| Command::Calibrate {
        garment,
        mode,
        reply,
    })
    .await
}

async fn start_recording(
    State(state): State<ApiState>,
    headers: HeaderMap,
    body: Bytes,
) -> Response {
    if let Err(refused) = authorize(&state, &headers) {
        return refused;
    }
    let mut object = match object_body(&body, &["name", "path"]) {
        Ok(object) => object,
        Err(message) => return bad_request(message),
    };
    if object.contains_key("path") {
        return bad_request(
            "`path` is not accepted: recordings are written to the recordings folder (recording.dir); give a file name, e.g. {\"name\": \"session-1.mcap\"}",
        );
    }
    let name = match object.remove("name") {
        None => None,
        Some(Value::String(name)) => match recordings::validate_name(&name) {
            Ok(_) => Some(name),
            Err(error) => return bad_request(error.to_string()),
        },
        Some(_) => return bad_request("`name` must be a string, e.g. \"session-1.mcap\""),
    };
    ask(&state, |reply| Command::StartRecording { name, reply }).await
}

async fn stop_recording(State(state): State<ApiState>, headers: HeaderMap) -> Response {
    if let Err(refused) = authorize(&state, &headers) {
        return refused;
    }
    ask(&state, |reply| Command::StopRecording { reply }).await
}

fn unavailable() -> Response {
    answer(
        StatusCode::SERVICE_UNAVAILABLE,
        json!({ "error": "the service is shutting down" }),
    )
}
