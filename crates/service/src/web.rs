//! The live 3D view: `GET /` of the HTTP API serves a page (`crates/service/web/`) that
//! draws every garment's estimated skeleton as it moves, with each joint coloured by its
//! validity, the calibration state, the frame rate and latency, and buttons for a pose
//! calibration and a heading reset. three.js is vendored (`web/vendor/three/`, MIT) and,
//! like the page, compiled into the binary: nothing is fetched from the network.
//!
//! Frames reach the page as Server-Sent Events (`GET /live`, `text/event-stream`, one
//! `data:` line of JSON per frame, [`frame_message`]). The frames come from a [`WebSink`], an
//! output like the others on its own worker behind the bounded queue (counted as output
//! `web` in `/metrics`), which hands each frame to a broadcast channel: a slow browser
//! misses frames (the lag is skipped), it never holds up the worker or the frame loop. No
//! viewer, no work: frames are only encoded while a page is open.

use std::sync::Arc;

use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Serialize;
use tokio::sync::broadcast;

use crate::http::ApiState;
use crate::sink::{OutputFrame, Sink};

/// Frames a viewer may fall behind by before it skips ahead (about 2 s at 30 fps).
const VIEWER_BACKLOG: usize = 64;

/// The page, its script and the vendored library: (path, content type, bytes).
const ASSETS: [(&str, &str, &[u8]); 5] = [
    (
        "/",
        "text/html; charset=utf-8",
        include_bytes!("../web/index.html"),
    ),
    (
        "/ui/app.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/app.js"),
    ),
    (
        "/ui/three.module.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/vendor/three/three.module.js"),
    ),
    (
        "/ui/three.core.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/vendor/three/three.core.js"),
    ),
    (
        "/ui/addons/controls/OrbitControls.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../web/vendor/three/addons/controls/OrbitControls.js"),
    ),
];

/// The frames of every garment, as the page receives them. It does not keep the stream
/// open: when the service stops and its [`WebSink`] goes, every viewer's stream ends.
#[derive(Debug, Clone)]
pub struct LiveFeed {
    frames: broadcast::WeakSender<Arc<str>>,
}

impl LiveFeed {
    /// The output that feeds the view, and the feed the API serves.
    pub fn new() -> (WebSink, Self) {
        let (frames, _) = broadcast::channel(VIEWER_BACKLOG);
        let feed = Self {
            frames: frames.downgrade(),
        };
        (WebSink { frames }, feed)
    }

    /// A new viewer's stream of frame messages; `None` once the service has stopped.
    pub fn subscribe(&self) -> Option<broadcast::Receiver<Arc<str>>> {
        self.frames.upgrade().map(|frames| frames.subscribe())
    }
}

/// The output behind the live view.
pub struct WebSink {
    frames: broadcast::Sender<Arc<str>>,
}

impl Sink for WebSink {
    fn name(&self) -> &'static str {
        "web"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        if self.frames.receiver_count() > 0 {
            // An error means the last viewer left meanwhile: nothing to do.
            let _ = self.frames.send(frame_message(frame).into());
        }
        Ok(())
    }
}

#[derive(Serialize)]
struct JointState<'a> {
    name: &'a str,
    valid: bool,
    fallback: bool,
}

#[derive(Serialize)]
struct SegmentState<'a> {
    name: &'a str,
    parent: Option<usize>,
    origin: [f32; 3],
    end: [f32; 3],
}

#[derive(Serialize)]
struct FrameMessage<'a> {
    garment: u16,
    frame: u64,
    time_ns: u64,
    estimator: &'a str,
    calibrated: bool,
    /// From the frame time to the moment the frame left the frame loop, ms.
    latency_ms: f64,
    joints: Vec<JointState<'a>>,
    /// Segment order; `null` before calibration or while a joint is unknown.
    segments: Option<Vec<SegmentState<'a>>>,
}

/// One frame as the page reads it: the garment, frame number and time, estimator,
/// calibration, latency, every joint's validity (joint order) and, when the skeleton is
/// estimated, every segment's origin and bone end (earth ENU, metres; the root drawn at a
/// fixed height above the origin).
pub fn frame_message(frame: &OutputFrame) -> String {
    let point = |p: &nalgebra::Point3<f64>| [p.x as f32, p.y as f32, p.z as f32];
    let segments = frame.segments.as_ref().map(|poses| {
        frame
            .skeleton
            .segments()
            .iter()
            .zip(poses)
            .map(|(segment, pose)| SegmentState {
                name: segment.name(),
                parent: segment.parent(),
                origin: point(&pose.origin),
                end: point(&pose.bone_end),
            })
            .collect()
    });
    let message = FrameMessage {
        garment: frame.joints.garment,
        frame: frame.joints.frame,
        time_ns: frame.joints.time_ns,
        estimator: &frame.joints.estimator,
        calibrated: frame.joints.calibrated,
        latency_ms: frame.emitted_ns.saturating_sub(frame.joints.time_ns) as f64 * 1e-6,
        joints: frame
            .joints
            .joints
            .iter()
            .map(|j| JointState {
                name: &j.name,
                valid: j.valid,
                fallback: j.fallback,
            })
            .collect(),
        segments,
    };
    serde_json::to_string(&message).expect("serialisable")
}

/// The page's routes: the page and its files, and the frame stream (404 when the live view
/// is off).
pub fn routes() -> Router<ApiState> {
    let mut router = Router::new().route("/live", get(live));
    for (path, content_type, bytes) in ASSETS {
        router = router.route(
            path,
            get(move || async move {
                (
                    [
                        (header::CONTENT_TYPE, content_type),
                        (header::CACHE_CONTROL, "no-cache"),
                    ],
                    bytes,
                )
            }),
        );
    }
    router
}

async fn live(State(state): State<ApiState>) -> Response {
    let Some(feed) = &state.live else {
        return (
            StatusCode::NOT_FOUND,
            "the live view is off (http.live_view = false)",
        )
            .into_response();
    };
    let Some(receiver) = feed.subscribe() else {
        return (StatusCode::SERVICE_UNAVAILABLE, "the service is stopping").into_response();
    };
    let frames = futures_util::stream::unfold(receiver, |mut frames| async move {
        loop {
            match frames.recv().await {
                Ok(message) => {
                    let event = Event::default().data(&*message);
                    return Some((Ok::<_, std::convert::Infallible>(event), frames));
                }
                // A viewer that fell behind skips to the newest frames.
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return None,
            }
        }
    });
    Sse::new(frames)
        .keep_alive(KeepAlive::default())
        .into_response()
}
