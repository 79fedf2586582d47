//! The live service: three parts that never wait for one another. A tokio task only reads
//! the garment socket, stamping each datagram with the hub clock as it is read, and hands it
//! over a bounded queue (full: dropped and counted, the socket is never blocked); the frame
//! loop's own thread ([`crate::frame_loop`]) checks, decodes and builds the frames of every
//! garment and sends them to the outputs' threads and the recording's writer thread; the
//! HTTP API (axum, on the tokio runtime) reads the metrics and status and sends commands.
//!
//! Every datagram reaches its pipeline with its receive time, and the same time goes to the
//! recording — which is all a replay needs to rebuild every frame byte for byte.

use std::collections::BTreeMap;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use mocap_kinematics::Skeleton;
use tokio::sync::broadcast;

use mocap_pipeline::{Counters, JointFrame, PipelineError, PipelineSettingsRecord};
use mocap_recording::{Record, RecordingSummary};

use crate::config::{Config, ConfigError};
use crate::frame_loop::FrameLoop;
use crate::garments::{Built, Roster};
use crate::http::{self, ApiState};
use crate::hubclock::HubClock;
use crate::ingest::{self, IngestCounters};
use crate::metrics::{IntakeCounters, Metrics};
use crate::models::{LoadedEstimator, ModelError};
use crate::outputs;
use crate::recorder::Recorder;
use crate::sink::{OutputWorker, SinkStats};
use crate::socket::{BoundSocket, bind_udp};

/// Why the service could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// A socket could not be bound.
    #[error("cannot bind {what} at {addr}: {source}")]
    Bind {
        /// Which socket.
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The configuration is refused (e.g. the API on a public address without a token).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A garment's estimator could not be built.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The pipeline refused its settings.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// An output could not be opened or written.
    #[error("output: {0}")]
    Output(String),
    /// The socket failed while running.
    #[error("garment socket: {0}")]
    Socket(std::io::Error),
    /// The frame loop's thread could not start or died.
    #[error("frame loop: {0}")]
    FrameLoop(String),
}

/// End-to-end latency statistics of the frames emitted, ms (frame time → output, hub clock).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LatencyStats {
    /// Frames measured.
    pub frames: u64,
    /// Median, ms.
    pub p50_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Every garment's pipeline counters summed, with every datagram the hub received
    /// (`datagrams`), malformed (`malformed`) and from garments it does not serve
    /// (`foreign_garment`).
    pub counters: Counters,
    /// What the hub counted before the pipelines (received, dropped before the frame
    /// loop, malformed, foreign, refused by authentication).
    pub intake: IntakeCounters,
    /// Each served garment's own counters, by garment id.
    pub garments: BTreeMap<u16, Counters>,
    /// Each output's counters.
    pub outputs: Vec<(&'static str, SinkStats)>,
    /// Frame latency from frame time to output.
    pub latency: LatencyStats,
    /// Wall time from the frame loop's wake to the frames sent, per frame, µs at p50/p99.
    pub processing_us: (f64, f64),
    /// The recording, if one was open at the end.
    pub recording: Option<RecordingSummary>,
    /// Recordings stopped by a write error.
    pub recording_failures: u64,
}

/// A bound, not yet running service.
pub struct Service {
    config: Config,
    settings: PipelineSettingsRecord,
    skeleton: Skeleton,
    built: Built,
    garment: std::net::UdpSocket,
    garment_socket: BoundSocket,
    http: Option<std::net::TcpListener>,
    frames: broadcast::Sender<Arc<JointFrame>>,
    extra_records: (
        std::sync::mpsc::Sender<Record>,
        std::sync::mpsc::Receiver<Record>,
    ),
}

impl Service {
    /// Check `config`, build the pipeline of every garment it serves (the first, of
    /// `skeleton`, with `estimator`; see [`Roster::build`]) and bind its sockets. The HTTP
    /// API on a non-loopback address without a token is refused here.
    pub fn bind(
        config: Config,
        skeleton: Skeleton,
        estimator: LoadedEstimator,
    ) -> Result<Self, ServiceError> {
        config.validate()?;
        let settings =
            PipelineSettingsRecord::new(config.pipeline_settings(), estimator.record.clone());
        let built = Roster::build(&config, &skeleton, estimator)?;
        let (garment, garment_socket) =
            bind_udp(config.network.bind, config.network.receive_buffer_bytes).map_err(
                |source| ServiceError::Bind {
                    what: "the garment socket",
                    addr: config.network.bind,
                    source,
                },
            )?;
        let http = if config.http.enabled {
            let bind_error = |source| ServiceError::Bind {
                what: "the HTTP API",
                addr: config.http.bind,
                source,
            };
            let listener = std::net::TcpListener::bind(config.http.bind).map_err(bind_error)?;
            listener.set_nonblocking(true).map_err(bind_error)?;
            Some(listener)
        } else {
            None
        };
        let (frames, _) = broadcast::channel(256);
        let extra_records = std::sync::mpsc::channel();
        Ok(Self {
            config,
            settings,
            skeleton,
            built,
            garment,
            garment_socket,
            http,
            frames,
            extra_records,
        })
    }

    /// The garment socket as bound (address and receive buffer).
    pub fn garment_socket(&self) -> BoundSocket {
        self.garment_socket
    }

    /// The HTTP API's address, if enabled.
    pub fn http_addr(&self) -> Option<SocketAddr> {
        self.http.as_ref().and_then(|l| l.local_addr().ok())
    }

    /// Every emitted frame, of every garment, for a live display or a test (a slow
    /// receiver misses frames; the service never waits for it).
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<JointFrame>> {
        self.frames.subscribe()
    }

    /// A sender of records to add to the recording while it runs (e.g. the demo's ground
    /// truth); dropped when not recording.
    pub fn record_sender(&self) -> std::sync::mpsc::Sender<Record> {
        self.extra_records.0.clone()
    }

    /// Run until `shutdown` completes, then emit the frames due, finish the outputs and the
    /// recording and return what happened.
    pub async fn run(self, shutdown: impl Future<Output = ()>) -> Result<RunSummary, ServiceError> {
        let Service {
            config,
            settings,
            skeleton,
            built,
            garment,
            garment_socket,
            http,
            frames: frames_tx,
            extra_records: (_, extra_records),
        } = self;
        let Built {
            roster,
            hub,
            verifier,
        } = built;
        tracing::info!(
            addr = %garment_socket.local_addr,
            requested = garment_socket.requested_buffer,
            granted = garment_socket.granted_buffer,
            garments = ?roster.garments().map(|g| g.id).collect::<Vec<_>>(),
            "listening for garments"
        );
        let clock = HubClock::start();
        let mut metrics = Metrics::new();
        for info in roster.garments() {
            let skeleton = &info.skeleton;
            let labels = skeleton.imu_slots().map(|s| {
                (
                    skeleton.segments()[s.segment].name().to_owned(),
                    s.index_in_segment,
                )
            });
            metrics.add_garment(info.id, labels, info.authenticated);
        }
        let metrics = Arc::new(Mutex::new(metrics));
        let status = Arc::new(Mutex::new(serde_json::Value::Null));
        let (api_metrics, api_status) = (Arc::clone(&metrics), Arc::clone(&status));
        let ingest_counters = Arc::new(IngestCounters::default());
        let (command_tx, commands) = crossbeam_channel::bounded(16);
        let mut recorder = Recorder::new(&config, &skeleton, &settings);
        if let Some(path) = &config.recording.path {
            recorder
                .start_at(path, &[])
                .map_err(|e| ServiceError::Output(e.to_string()))?;
        }
        let mut outputs = outputs::open(&config.output).map_err(ServiceError::Output)?;
        let live = if http.is_some() && config.http.live_view {
            let (sink, feed) = crate::web::LiveFeed::new();
            let worker = OutputWorker::spawn(Box::new(sink), outputs::OUTPUT_QUEUE_FRAMES)
                .map_err(|e| ServiceError::Output(format!("cannot start the live view: {e}")))?;
            outputs.push(worker);
            Some(feed)
        } else {
            None
        };
        let socket = tokio::net::UdpSocket::from_std(garment).map_err(ServiceError::Socket)?;
        let (queue, datagrams) = crossbeam_channel::bounded(config.network.ingest_queue);
        let settings = config.pipeline_settings();
        let frame_loop = FrameLoop {
            clock,
            datagrams,
            commands,
            extra_records,
            frames_tx,
            metrics,
            status,
            ingest: Arc::clone(&ingest_counters),
            roster,
            hub,
            verifier,
            recorder,
            outputs,
            jitter_delay_ns: (settings.jitter_delay_ms * 1e6) as u64,
            sensor_timeout_ns: (settings.sensor_timeout_ms * 1e6) as u64,
        };
        // Before the API is served: `/status` is never a placeholder.
        frame_loop.publish_initial_status();
        let http_task = match http {
            Some(listener) => {
                let state = ApiState {
                    metrics: Arc::clone(&api_metrics),
                    status: Arc::clone(&api_status),
                    commands: command_tx.clone(),
                    token_sha256: config
                        .http
                        .token
                        .as_ref()
                        .map(|t| http::token_digest(t.expose())),
                    recordings_dir: config.recording.dir.clone(),
                    ingest: Arc::clone(&ingest_counters),
                    live,
                };
                let listener = tokio::net::TcpListener::from_std(listener).map_err(|source| {
                    ServiceError::Bind {
                        what: "the HTTP API",
                        addr: config.http.bind,
                        source,
                    }
                })?;
                tracing::info!(addr = %listener.local_addr().map_err(ServiceError::Socket)?, token = config.http.token.is_some(), "HTTP API");
                Some(tokio::spawn(async move {
                    if let Err(error) = axum::serve(listener, http::router(state)).await {
                        tracing::error!(%error, "HTTP API stopped");
                    }
                }))
            }
            None => None,
        };
        drop(command_tx);
        let (done_tx, done) = tokio::sync::oneshot::channel();
        std::thread::Builder::new()
            .name("frame-loop".into())
            .spawn(move || {
                let result =
                    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| frame_loop.run()))
                        .unwrap_or_else(|_| Err(ServiceError::FrameLoop("it panicked".into())));
                let _ = done_tx.send(result);
            })
            .map_err(|e| ServiceError::FrameLoop(format!("cannot start its thread: {e}")))?;
        let mut reader = tokio::spawn(ingest::receive(socket, clock, queue, ingest_counters));
        tokio::pin!(shutdown);
        let socket_error = tokio::select! {
            () = &mut shutdown => None,
            stopped = &mut reader => stopped.ok(),
        };
        // Dropping the reader drops the queue's sender: the frame loop sees it disconnect,
        // emits what is due and finishes.
        reader.abort();
        let _ = reader.await;
        let summary = done
            .await
            .map_err(|_| ServiceError::FrameLoop("it stopped without a summary".into()))?;
        if let Some(task) = http_task {
            task.abort();
        }
        match socket_error {
            Some(error) => Err(ServiceError::Socket(error)),
            None => summary,
        }
    }
}
