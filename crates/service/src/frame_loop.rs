//! The frame loop: one dedicated thread that owns the [`Hub`] (a pipeline per garment),
//! the protocol's [`Verifier`], the recorder and the outputs.
//!
//! It waits for whichever comes first — a datagram from the socket reader, an API command,
//! or the due time of the next frame of any garment (its frame time plus the jitter delay)
//! — so frames leave at their due time, not at the next tick of a timer, and nothing else
//! on the machine (the HTTP API, the async runtime) shares this thread. Each datagram is
//! checked before it is decoded: framing and CRC, then, for a garment with a key, the tag
//! and the replay window; refusals are counted by reason and never reach a pipeline. The
//! counters are published to the metrics after every batch of datagrams, so they are true
//! from the first one, whether or not a frame was built.
//!
//! What may be recorded is what a replay must see to rebuild every frame: each datagram
//! the verifier admitted of a served garment, and each malformed one (counted the same on
//! replay); not those refused by authentication nor those of garments the hub does not
//! serve, which a replay (it has no keys and serves every garment it meets) would take.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::Receiver;
use mocap_kinematics::Calibration;
use mocap_pipeline::{Counters, FrameOutput, Hub, JointFrame, Request, frame_time_ns};
use mocap_protocol::{ReceiveError, SlotLimits, Verifier};
use mocap_recording::Record;
use mocap_recording::frame_records::estimated_pose;
use mocap_recording::replay::HubRequestRecord;
use serde_json::{Value, json};
use tokio::sync::broadcast;

use crate::garments::Roster;
use crate::http::{CalibrationMode, Command};
use crate::hubclock::HubClock;
use crate::ingest::{Datagram, IngestCounters};
use crate::metrics::{IntakeCounters, Metrics};
use crate::recorder::{Recorder, StartError, diagnostics_message};
use crate::recordings;
use crate::service::{LatencyStats, RunSummary, ServiceError};
use crate::sink::{DiagnosticsMessage, OutputFrame, OutputWorker, SinkStats};
use crate::status::{self, StatusInput};

/// How often the status document, the outputs' counters and the recording's health are
/// refreshed.
const MAINTENANCE: Duration = Duration::from_millis(100);
/// How often a `/diagnostics` message is recorded (and offered to the outputs), ns.
const DIAGNOSTICS_NS: u64 = 1_000_000_000;
/// Datagrams taken from the queue in one wake before frames are looked at again.
const BATCH: usize = 512;

/// What the frame loop is built from.
pub struct FrameLoop {
    /// The hub clock.
    pub clock: HubClock,
    /// Datagrams from the socket reader; disconnected at shutdown.
    pub datagrams: Receiver<Datagram>,
    /// API commands.
    pub commands: Receiver<Command>,
    /// Records to add to the recording.
    pub extra_records: std::sync::mpsc::Receiver<Record>,
    /// Every frame, for subscribers.
    pub frames_tx: broadcast::Sender<Arc<JointFrame>>,
    /// The metrics.
    pub metrics: Arc<Mutex<Metrics>>,
    /// The status document.
    pub status: Arc<Mutex<Value>>,
    /// The socket reader's counts.
    pub ingest: Arc<IngestCounters>,
    /// The served garments.
    pub roster: Roster,
    /// Their pipelines.
    pub hub: Hub,
    /// Their keys.
    pub verifier: Verifier,
    /// The recording.
    pub recorder: Recorder,
    /// The outputs.
    pub outputs: Vec<OutputWorker>,
    /// The pipelines' jitter delay, ns.
    pub jitter_delay_ns: u64,
    /// The pipelines' sensor timeout, ns.
    pub sensor_timeout_ns: u64,
}

/// The loop's own state.
struct Running {
    parts: FrameLoop,
    intake: IntakeCounters,
    calibrations: BTreeMap<u16, Arc<Calibration>>,
    latency: hdrhistogram::Histogram<u64>,
    processing: hdrhistogram::Histogram<u64>,
    out: Vec<(u16, FrameOutput)>,
}

fn histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).expect("valid bounds")
}

impl FrameLoop {
    /// Publish the status before the first datagram (what the service waits for).
    pub fn publish_initial_status(&self) {
        let document = status::document(&StatusInput {
            now_ns: self.clock.now_ns(),
            intake: &IntakeCounters::default(),
            roster: &self.roster,
            hub: &self.hub,
            recorder: &self.recorder,
            sensor_timeout_ns: self.sensor_timeout_ns,
        });
        *self.status.lock().expect("status lock") = document;
    }

    /// Run until the socket reader stops (the datagram queue disconnects), then emit the
    /// frames due, stop the outputs, finish the recording and say what happened.
    pub fn run(mut self) -> Result<RunSummary, ServiceError> {
        let datagrams = std::mem::replace(&mut self.datagrams, crossbeam_channel::never());
        let mut commands = std::mem::replace(&mut self.commands, crossbeam_channel::never());
        let mut state = Running {
            parts: self,
            intake: IntakeCounters::default(),
            calibrations: BTreeMap::new(),
            latency: histogram(),
            processing: histogram(),
            out: Vec::new(),
        };
        let mut next_maintenance = Instant::now();
        let mut next_diagnostics = state.parts.clock.now_ns() + DIAGNOSTICS_NS;
        loop {
            let now_ns = state.parts.clock.now_ns();
            let due_in = state.next_due_ns().map_or(MAINTENANCE, |due| {
                Duration::from_nanos(due.saturating_sub(now_ns))
            });
            let timeout = due_in.min(next_maintenance.saturating_duration_since(Instant::now()));
            let mut received = false;
            // Processing is what follows the wake, not the wait.
            let mut woke = None;
            crossbeam_channel::select! {
                recv(datagrams) -> message => match message {
                    Ok(datagram) => {
                        woke = Some(Instant::now());
                        state.datagram(datagram);
                        for datagram in datagrams.try_iter().take(BATCH) {
                            state.datagram(datagram);
                        }
                        received = true;
                    }
                    Err(_) => break,
                },
                recv(commands) -> command => match command {
                    Ok(command) => {
                        woke = Some(Instant::now());
                        state.command(command);
                        next_maintenance = Instant::now();
                    }
                    // The API is gone (or was never served): stop selecting on it.
                    Err(_) => commands = crossbeam_channel::never(),
                },
                default(timeout) => {}
            }
            let woke = woke.unwrap_or_else(Instant::now);
            let now_ns = state.parts.clock.now_ns();
            let mut out = std::mem::take(&mut state.out);
            state.parts.hub.poll(now_ns, &mut out);
            let built = out.len();
            for (garment, frame) in out.drain(..) {
                state.emit(garment, frame, now_ns);
            }
            state.out = out;
            while let Ok(record) = state.parts.extra_records.try_recv() {
                state.parts.recorder.extra(record);
            }
            if built > 0 {
                let per_frame = woke.elapsed().as_nanos() as u64 / built as u64;
                state.processing.record(per_frame / 1000 + 1).ok();
            }
            if received || built > 0 {
                state.publish_counts();
            }
            if Instant::now() >= next_maintenance {
                next_maintenance = Instant::now() + MAINTENANCE;
                state.maintain(now_ns);
            }
            if now_ns >= next_diagnostics {
                next_diagnostics = now_ns + DIAGNOSTICS_NS;
                state.diagnostics(now_ns);
            }
        }
        state.finish()
    }
}

impl Running {
    /// Due time of the next frame of any garment, ns.
    fn next_due_ns(&self) -> Option<u64> {
        self.parts
            .hub
            .garments()
            .filter_map(|(_, pipeline)| pipeline.next_frame())
            .map(|frame| frame_time_ns(frame) + self.parts.jitter_delay_ns)
            .min()
    }

    /// Check one datagram, count it, and hand it to its garment's pipeline if admitted.
    fn datagram(&mut self, datagram: Datagram) {
        let parts = &mut self.parts;
        // The socket reader stamped it; the loop may have built frames past the stamp
        // before taking it. It counts from then on, live and (recorded so) in a replay.
        let (bytes, receive_ns) = (&*datagram.bytes, parts.hub.taken_at(datagram.receive_ns));
        let garment_id = match parts.verifier.receive(bytes, &SlotLimits::UNRESTRICTED) {
            Ok(view) => view.header().garment_id,
            Err(ReceiveError::Auth(error)) => {
                *self
                    .intake
                    .refused
                    .entry(error.garment_id())
                    .or_default()
                    .entry(error.reason())
                    .or_insert(0) += 1;
                return;
            }
            // Malformed: its framing or contents (`DecodeError::reason`).
            Err(error) => {
                *self.intake.malformed.entry(error.reason()).or_insert(0) += 1;
                parts.recorder.datagram(bytes, receive_ns);
                return;
            }
        };
        if !parts.roster.serves(garment_id) {
            self.intake.foreign_garment += 1;
            return;
        }
        let new = parts.hub.garment(garment_id).is_none();
        parts.recorder.datagram(bytes, receive_ns);
        parts.hub.push_verified(bytes, receive_ns, &mut self.out);
        if new && let Some(info) = parts.roster.garment(garment_id) {
            let skeleton = &info.skeleton;
            let labels = skeleton.imu_slots().map(|s| {
                (
                    skeleton.segments()[s.segment].name().to_owned(),
                    s.index_in_segment,
                )
            });
            tracing::info!(
                garment = garment_id,
                skeleton = skeleton.name(),
                "garment heard"
            );
            parts.metrics.lock().expect("metrics lock").add_garment(
                garment_id,
                labels,
                info.authenticated,
            );
        }
    }

    /// Send one frame everywhere.
    fn emit(&mut self, garment: u16, frame: FrameOutput, now_ns: u64) {
        let parts = &mut self.parts;
        let Some(info) = parts.roster.garment(garment) else {
            return;
        };
        let skeleton = Arc::clone(&info.skeleton);
        if let Some(calibration) = &frame.new_calibration {
            tracing::info!(
                garment,
                frame = frame.joints.frame,
                heading_deg = calibration.heading_rad.to_degrees(),
                "calibrated"
            );
            self.calibrations
                .insert(garment, Arc::new(calibration.clone()));
        }
        let calibration = self.calibrations.get(&garment).cloned();
        // Once per frame, for the recording's `/tf` and the outputs alike.
        let segments = if parts.recorder.path().is_some() || !parts.outputs.is_empty() {
            calibration
                .as_deref()
                .and_then(|c| estimated_pose(&frame, &skeleton, c))
        } else {
            None
        };
        parts
            .recorder
            .frame(garment, &frame, &skeleton, segments.as_deref());
        if !parts.outputs.is_empty() {
            let output = Arc::new(OutputFrame {
                joints: frame.joints.clone(),
                skeleton,
                calibration,
                segments,
                emitted_ns: now_ns,
            });
            for worker in &parts.outputs {
                worker.offer(&output);
            }
        }
        let latency_ns = now_ns.saturating_sub(frame.joints.time_ns);
        self.latency.record((latency_ns / 1000).max(1)).ok();
        let present: Vec<bool> = frame.sensors.iter().map(Option::is_some).collect();
        let mag_rejected: Vec<bool> = parts.hub.garment(garment).map_or_else(Vec::new, |p| {
            p.sensor_status()
                .iter()
                .map(|(s, _)| s.mag_rejected)
                .collect()
        });
        let processing_s = now_ns.saturating_sub(frame.due_ns) as f64 * 1e-9;
        parts.metrics.lock().expect("metrics lock").frame(
            garment,
            latency_ns as f64 * 1e-9,
            processing_s,
            &present,
            &mag_rejected,
        );
        if parts.frames_tx.receiver_count() > 0 {
            let _ = parts.frames_tx.send(Arc::new(frame.joints));
        }
    }

    /// The run's counters: the pipelines' summed, with what the hub counted before them.
    fn totals(&self) -> (Counters, IntakeCounters) {
        let mut counters = self.parts.hub.total_counters();
        let mut intake = self.intake.clone();
        (intake.received, intake.ingest_dropped) = self.parts.ingest.get();
        for (reason, count) in &counters.malformed {
            *intake.malformed.entry(reason).or_insert(0) += count;
        }
        intake.foreign_garment += counters.foreign_garment;
        counters.datagrams = intake.received;
        counters.malformed = intake.malformed.clone();
        counters.foreign_garment = intake.foreign_garment;
        (counters, intake)
    }

    /// Copy every counter into the metrics.
    fn publish_counts(&self) {
        let (_, intake) = self.totals();
        let metrics = self.parts.metrics.lock().expect("metrics lock");
        metrics.observe_intake(&intake);
        for (garment, pipeline) in self.parts.hub.garments() {
            metrics.observe_garment(
                garment,
                pipeline.counters(),
                pipeline.calibration().is_some(),
            );
        }
    }

    /// The slower refreshes: the recording's health, the outputs' counters, the status.
    fn maintain(&mut self, now_ns: u64) {
        self.parts.recorder.check_failure(now_ns);
        self.publish_counts();
        {
            let metrics = self.parts.metrics.lock().expect("metrics lock");
            for worker in &self.parts.outputs {
                metrics.output(worker.name(), worker.stats());
            }
            let recorder = &self.parts.recorder;
            metrics.recording(
                recorder.dropped(),
                recorder.failures(),
                recorder.path().is_some(),
            );
        }
        self.publish_status(now_ns);
    }

    fn publish_status(&self, now_ns: u64) {
        let (_, intake) = self.totals();
        let document = status::document(&StatusInput {
            now_ns,
            intake: &intake,
            roster: &self.parts.roster,
            hub: &self.parts.hub,
            recorder: &self.parts.recorder,
            sensor_timeout_ns: self.parts.sensor_timeout_ns,
        });
        *self.parts.status.lock().expect("status lock") = document;
    }

    /// The `/diagnostics` message, to the recording and the outputs (when either is there).
    fn diagnostics(&mut self, now_ns: u64) {
        let recording = self.parts.recorder.path().is_some();
        if !recording && self.parts.outputs.is_empty() {
            return;
        }
        let (counters, intake) = self.totals();
        let json = diagnostics_message(
            now_ns,
            &counters,
            &intake,
            &self.latency,
            self.parts.recorder.dropped(),
        );
        self.parts.recorder.diagnostics(now_ns, &json);
        if !self.parts.outputs.is_empty() {
            let message = Arc::new(DiagnosticsMessage {
                time_ns: now_ns,
                json,
            });
            for worker in &self.parts.outputs {
                worker.offer_diagnostics(&message);
            }
        }
    }

    /// `POST /calibrate`: make the request of `mode` to one garment or to every garment,
    /// and record it with the frame it takes effect at.
    fn calibrate(
        &mut self,
        garment: Option<u16>,
        mode: CalibrationMode,
    ) -> (axum::http::StatusCode, Value) {
        use axum::http::StatusCode;
        let ids: Vec<u16> = match garment {
            Some(id) if self.parts.hub.garment(id).is_some() => vec![id],
            Some(id) => {
                return (
                    StatusCode::NOT_FOUND,
                    json!({ "error": format!("garment {id} has not been heard") }),
                );
            }
            None => self.parts.hub.garments().map(|(id, _)| id).collect(),
        };
        let request = match mode {
            CalibrationMode::Pose => Request::Calibrate,
            CalibrationMode::Heading => Request::HeadingReset,
        };
        // A heading reset keeps the mounts of a calibration, so it needs one.
        let (ready, uncalibrated): (Vec<u16>, Vec<u16>) = ids.into_iter().partition(|id| {
            request == Request::Calibrate
                || self
                    .parts
                    .hub
                    .garment(*id)
                    .is_some_and(|p| p.calibration().is_some())
        });
        if ready.is_empty() && !uncalibrated.is_empty() {
            return (
                StatusCode::CONFLICT,
                json!({
                    "error": "a heading reset needs a calibration first (POST /calibrate in a held pose)",
                    "uncalibrated": uncalibrated,
                }),
            );
        }
        let now_ns = self.parts.clock.now_ns();
        let mut frames = serde_json::Map::new();
        for id in &ready {
            let pipeline = self
                .parts
                .hub
                .garment_mut(*id)
                .expect("listed from the hub");
            let frame = pipeline.request(request);
            frames.insert(id.to_string(), json!(frame));
            let record = HubRequestRecord {
                garment: *id,
                request,
                frame,
            };
            self.parts.recorder.extra(record.to_record(now_ns));
        }
        tracing::info!(garments = ?ready, ?request, "calibration requested");
        let what = match mode {
            CalibrationMode::Pose => "searching for a held pose",
            CalibrationMode::Heading => {
                "aligning every IMU's heading to the head's at the next frame"
            }
        };
        (
            StatusCode::ACCEPTED,
            json!({
                "calibration": what,
                "mode": mode,
                "garments": ready,
                "frames": frames,
                "uncalibrated": uncalibrated,
            }),
        )
    }

    fn command(&mut self, command: Command) {
        use axum::http::StatusCode;
        match command {
            Command::Calibrate {
                garment,
                mode,
                reply,
            } => {
                let answer = self.calibrate(garment, mode);
                let _ = reply.send(answer);
            }
            Command::StartRecording { name, reply } => {
                let now_ns = self.parts.clock.now_ns();
                let name = name.unwrap_or_else(|| recordings::default_name(now_ns));
                let calibrations: Vec<(u16, &Calibration)> = self
                    .calibrations
                    .iter()
                    .map(|(id, c)| (*id, c.as_ref()))
                    .collect();
                let answer = match self.parts.recorder.start_named(&name, &calibrations) {
                    Ok(path) => (StatusCode::OK, json!({ "recording": path })),
                    Err(error) => {
                        let code = match &error {
                            StartError::Name(_) => StatusCode::BAD_REQUEST,
                            StartError::Conflict(_) => StatusCode::CONFLICT,
                            StartError::Io(_) => StatusCode::INTERNAL_SERVER_ERROR,
                        };
                        (code, json!({ "error": error.to_string() }))
                    }
                };
                let _ = reply.send(answer);
            }
            Command::StopRecording { reply } => {
                let answer = match self.parts.recorder.stop() {
                    Ok(Some(summary)) => (
                        StatusCode::OK,
                        json!({ "recording": summary.path, "messages": summary.messages(), "dropped": summary.dropped }),
                    ),
                    Ok(None) => (StatusCode::CONFLICT, json!({ "error": "not recording" })),
                    Err(error) => (StatusCode::INTERNAL_SERVER_ERROR, json!({ "error": error })),
                };
                let _ = reply.send(answer);
            }
        }
    }

    /// Shutdown: the frames already due go out, the outputs finish, then the recording.
    fn finish(mut self) -> Result<RunSummary, ServiceError> {
        let now_ns = self.parts.clock.now_ns();
        let mut out = std::mem::take(&mut self.out);
        self.parts.hub.poll(now_ns, &mut out);
        for (garment, frame) in out.drain(..) {
            self.emit(garment, frame, now_ns);
        }
        let outputs: Vec<(&'static str, SinkStats)> = std::mem::take(&mut self.parts.outputs)
            .into_iter()
            .map(|worker| (worker.name(), worker.stop()))
            .collect();
        {
            let metrics = self.parts.metrics.lock().expect("metrics lock");
            for (name, stats) in &outputs {
                metrics.output(name, *stats);
            }
        }
        self.parts.recorder.check_failure(now_ns);
        self.diagnostics(now_ns);
        let recording = self.parts.recorder.stop().map_err(ServiceError::Output)?;
        self.publish_counts();
        self.publish_status(now_ns);
        let (counters, intake) = self.totals();
        let garments = self
            .parts
            .hub
            .garments()
            .map(|(id, p)| (id, p.counters().clone()))
            .collect();
        let ms = |h: &hdrhistogram::Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Ok(RunSummary {
            counters,
            intake,
            garments,
            outputs,
            latency: LatencyStats {
                frames: self.latency.len(),
                p50_ms: ms(&self.latency, 0.5),
                p99_ms: ms(&self.latency, 0.99),
                max_ms: self.latency.max() as f64 / 1000.0,
            },
            processing_us: (
                self.processing.value_at_quantile(0.5) as f64,
                self.processing.value_at_quantile(0.99) as f64,
            ),
            recording,
            recording_failures: self.parts.recorder.failures(),
        })
    }
}
