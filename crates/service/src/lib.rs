//! `mocap-service`: the live hub service — the I/O around the sans-IO
//! [`mocap_pipeline::Hub`], one [`mocap_pipeline::Pipeline`] per garment.
//!
//! A tokio task reads the garment socket, stamps every datagram with the hub clock as it is
//! read, and hands it over a bounded queue to the frame loop, a dedicated thread: there each
//! datagram is checked before it is decoded (framing and CRC; for a garment with a key, its
//! HMAC tag and replay window, docs/protocol.md), counted by what became of it, and given to
//! its garment's pipeline. The frame loop wakes at each frame's due time (30 fps, frame time
//! plus the jitter delay) and sends the frames to the outputs (stdout and file JSON lines,
//! UDP, the VMC protocol for avatar apps ([`vmc`]), VRChat OSC trackers ([`vrchat`]), a
//! Foxglove WebSocket server ([`foxglove`]), an MQTT broker ([`mqtt`]); each on its own
//! thread behind a bounded queue,
//! [`OutputWorker`]), to the MCAP
//! recording (`mocap-recording`, on its own writer thread) and to the metrics. Nothing that
//! is slow — a full queue, a dead output, a full disk — ever blocks the socket or the frame
//! loop: it is dropped and counted instead.
//!
//! One service serves several garments (`[[garments]]` in [`Config`]), each with its own
//! skeleton, calibration and estimator state, by the garment id in the datagram header; a
//! garment's faults never reach another's frames. The HTTP API (axum) reports health,
//! Prometheus [`metrics`] (true from the first datagram) and a status document that says
//! what the service waits for, and takes calibration and recording commands — guarded by a
//! bearer token when one is set, and refused on a public address without one. Recordings
//! started over HTTP are confined to the recordings folder by file name ([`recordings`]).
//! [`models`] finds the learned estimator's model without the source tree.
//!
//! Design: everything that touches the network, the clock or the file system for the live
//! run is here, and nothing else is; the pipeline never reads a clock, so a recording's
//! datagrams with their receive times replay byte for byte. [`Service::bind`] then
//! [`Service::run`] with a shutdown future, in the manner of mini-redis: tests bind port 0
//! and stop it when they like.
#![deny(missing_docs)]

pub mod config;
pub mod foxglove;
mod frame_loop;
mod garments;
mod http;
mod hubclock;
mod ingest;
pub mod metrics;
pub mod models;
pub mod mqtt;
mod outputs;
mod recorder;
pub mod recordings;
mod service;
pub mod sink;
mod socket;
mod status;
pub mod vmc;
pub mod vrchat;
pub mod web;

pub use config::{Config, ConfigError, GarmentConfig, Secret};
pub use http::{ApiState, Command};
pub use hubclock::HubClock;
pub use metrics::{IntakeCounters, Metrics};
pub use models::{EstimatorChoice, LoadedEstimator, ModelError};
pub use service::{LatencyStats, RunSummary, Service, ServiceError};
pub use sink::{DiagnosticsMessage, OutputFrame, OutputWorker, Sink, SinkStats};
pub use socket::{BoundSocket, bind_udp};
