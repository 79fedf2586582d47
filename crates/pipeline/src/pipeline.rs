//! The pipeline core: datagrams with their hub receive times in, 30 fps frames of joint
//! angles out. No sockets, threads or clocks: the caller says what time it is. The live
//! service, replay, evaluation and the tests all drive this same code.
//!
//! Determinism: a frame `k` (frame time `t_k = k·10⁹/30` ns) is due at `t_k + jitter
//! delay` and is built from exactly the datagrams received before that instant. Everything
//! time-dependent inside — reorder timeouts, sensor timeouts, calibration — is evaluated at
//! a frame's due time or a datagram's receive time, never at the moment the caller happens
//! to poll. So feeding the recorded datagrams with their receive times reproduces every
//! frame bit for bit, however the live run's timer was scheduled.

use std::collections::BTreeMap;

use mocap_kinematics::{Calibration, Skeleton, heading_reset};
use mocap_protocol::{DecodeError, SlotLimits, decode, decode_unverified};
use nalgebra::UnitQuaternion;
use serde::Serialize;

use crate::calibrate::AutoCalibration;
use crate::clock::{ClockEvent, ClockMap};
use crate::estimator::Estimator;
use crate::frame::{
    EstimatorInput, FRAME_RATE_HZ, JointEstimate, RawChannels, SensorSnapshot,
    first_frame_at_or_after, frame_time_ns,
};
use crate::node::{NodeCounters, Reorder, ReorderSettings};
use crate::output::{JointAngle, JointFrame};
use crate::sensor::{Rejected, SensorTrack};
use crate::settings::PipelineSettings;

/// Frames per network run when replay and evaluation batch a stateless learned estimator
/// ([`Pipeline::batch_estimates`]): past 16 a batched run gains little more per frame
/// (`cargo bench -p mocap-infer --bench infer -- batched`).
pub const REPLAY_BATCH: usize = 32;

/// Most threads a replay of one recording runs its network on ([`Pipeline::batch_estimates`]).
pub const MAX_REPLAY_LANES: usize = 4;

/// Frames held per release when helper threads share the network's runs: each release
/// waits for the last chunk in flight, so the fewer releases the less the cores idle (on 2
/// cores, e2e / hybrid: 826× / 793× real time at 32 frames, 998–1007× / 923–946× at 128,
/// 1009–1040× / 931–965× at 256, measured before the standardisation went into the
/// prepared gather; 1070–1088× / 1052–1068× at 256 since; `cargo bench -p mocap-pipeline
/// --bench pipeline -- replay/`).
pub const SHARED_REPLAY_BATCH: usize = 256;

/// Threads a replay of one recording runs its network on: one per core, at most
/// [`MAX_REPLAY_LANES`].
pub fn replay_lanes() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(MAX_REPLAY_LANES))
}

/// Frames a replay holds per release on `lanes` threads: [`REPLAY_BATCH`] alone,
/// [`SHARED_REPLAY_BATCH`] with helpers.
pub fn replay_batch(lanes: usize) -> usize {
    if lanes > 1 {
        SHARED_REPLAY_BATCH
    } else {
        REPLAY_BATCH
    }
}

/// How long frames go on after every IMU of a garment has gone missing (its sensor
/// timeout passed) before the garment's frames pause, ns: two seconds of frames that say
/// the garment is gone, then none until it reads again. A garment switched off for an
/// hour costs no 108 000 empty frames live, in its recording or in a replay.
pub const GARMENT_IDLE_NS: u64 = 2_000_000_000;

/// Longest sensor timeout a pipeline accepts, ms (a minute of silence is not a dropout).
pub const MAX_SENSOR_TIMEOUT_MS: f64 = 60_000.0;

/// Why a pipeline could not be built.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The fusion settings are invalid.
    #[error("fusion settings: {0}")]
    Fusion(#[from] mocap_fusion::SettingsError),
    /// A pipeline setting is out of range.
    #[error("pipeline setting `{field}` = {value}: {expected}")]
    Setting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The skeleton is too large for the wire format's slots.
    #[error("skeleton: {0}")]
    Skeleton(String),
}

/// Counters of everything the pipeline saw, for diagnostics and metrics.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counters {
    /// Datagrams received (valid or not).
    pub datagrams: u64,
    /// Malformed datagrams by reason (`mocap_protocol::DecodeError::reason`).
    pub malformed: BTreeMap<&'static str, u64>,
    /// Valid datagrams from another garment, ignored.
    pub foreign_garment: u64,
    /// Samples fused.
    pub samples: u64,
    /// Samples dropped because they were older than what was already fused.
    pub samples_out_of_order: u64,
    /// Samples the filter refused (non-finite).
    pub samples_rejected: u64,
    /// Device clock resets seen.
    pub clock_resets: u64,
    /// Frames emitted.
    pub frames: u64,
    /// Frames emitted before calibration.
    pub frames_uncalibrated: u64,
    /// Times the garment fell silent and its frames paused ([`GARMENT_IDLE_NS`]).
    pub idle_pauses: u64,
    /// Frames not built while the garment was silent.
    pub frames_skipped_idle: u64,
    /// Per IMU, frames in which it was missing.
    pub missing_frames: Vec<u64>,
    /// Calibrations completed.
    pub calibrations: u64,
    /// Still windows rejected because a sensor moved.
    pub calibration_windows_rejected: u64,
    /// Heading resets done.
    pub heading_resets: u64,
    /// Heading resets refused (no calibration yet, an IMU missing, a segment tilted).
    pub heading_resets_refused: u64,
    /// Per-node datagram stream counters, keyed `garment/node`.
    pub nodes: BTreeMap<String, NodeCounters>,
}

impl Counters {
    /// Malformed datagrams of every reason.
    pub fn malformed_total(&self) -> u64 {
        self.malformed.values().sum()
    }
}

/// One frame out of the pipeline.
#[derive(Debug, Clone)]
pub struct FrameOutput {
    /// The joint angles (the deterministic record).
    pub joints: JointFrame,
    /// Every IMU's state at the frame time, flat IMU order.
    pub sensors: Vec<Option<SensorSnapshot>>,
    /// A calibration that completed at this frame.
    pub new_calibration: Option<Calibration>,
    /// The hub time at which the frame was due, ns.
    pub due_ns: u64,
}

/// An operator's request to a garment's pipeline. It takes effect at a given frame, and
/// the live service records that frame with it (`/hub/request`), so a replay applies it at
/// the same frame and rebuilds every frame after it bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Request {
    /// Look for a held calibration pose and calibrate afresh (every `R_S^B`).
    Calibrate,
    /// Re-align every IMU's heading to the head's in the frame it takes effect
    /// ([`mocap_kinematics::heading_reset`]); needs a calibration.
    HeadingReset,
}

/// A decoded batch waiting in a node's reorder window.
struct Batch {
    receive_ns: u64,
    period_us: u32,
    last_device_us: u64,
    samples: Vec<(usize, u64, RawChannels)>,
}

struct NodeState {
    reorder: Reorder<Batch>,
    clock: ClockMap,
}

/// The pipeline.
pub struct Pipeline {
    settings: PipelineSettings,
    reorder: ReorderSettings,
    clock_settings: crate::clock::ClockSettings,
    skeleton: Skeleton,
    limits: SlotLimits,
    nodes: BTreeMap<(u16, u8), NodeState>,
    garment: Option<u16>,
    sensors: Vec<SensorTrack>,
    /// The next frame to build (`None` until the first reading).
    next_frame: Option<u64>,
    /// Every IMU has been missing for [`GARMENT_IDLE_NS`]: no frame is built until a
    /// reading arrives.
    idle: bool,
    first_reading_ns: Option<i128>,
    calibration: Option<Calibration>,
    auto: AutoCalibration,
    /// Requests and the frame each takes effect at (`None`: the first frame built).
    requests: Vec<(Option<u64>, Request)>,
    /// Per IMU, the heading reset's correction, applied on the left of its fused orientation.
    heading_corrections: Vec<UnitQuaternion<f64>>,
    heading_error: Option<String>,
    estimator: Box<dyn Estimator>,
    counters: Counters,
    released: Vec<Batch>,
    estimates: Vec<JointEstimate>,
    joint_names: Vec<String>,
    /// Frames per batched estimator run (1: every frame answered as it is built).
    batch: usize,
    /// Built frames waiting for the batch, in order; `true`: its joints are the batch's.
    held: Vec<(FrameOutput, bool)>,
}

impl Pipeline {
    /// A pipeline for `skeleton` estimating with `estimator`.
    pub fn new(
        settings: PipelineSettings,
        skeleton: Skeleton,
        estimator: Box<dyn Estimator>,
    ) -> Result<Self, PipelineError> {
        for (field, value) in [
            ("jitter_delay_ms", settings.jitter_delay_ms),
            ("sensor_timeout_ms", settings.sensor_timeout_ms),
            ("hold_ms", settings.hold_ms),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(PipelineError::Setting {
                    field,
                    value,
                    expected: "a finite number of ms >= 0",
                });
            }
        }
        if settings.sensor_timeout_ms > MAX_SENSOR_TIMEOUT_MS {
            return Err(PipelineError::Setting {
                field: "sensor_timeout_ms",
                value: settings.sensor_timeout_ms,
                expected: "at most 60000 ms",
            });
        }
        if !(settings.history_ms.is_finite()
            && settings.history_ms > settings.jitter_delay_ms + settings.hold_ms)
        {
            return Err(PipelineError::Setting {
                field: "history_ms",
                value: settings.history_ms,
                expected: "finite and longer than jitter_delay_ms + hold_ms",
            });
        }
        let imus_per_segment = skeleton
            .segments()
            .iter()
            .map(|s| s.imus().len())
            .max()
            .unwrap_or(1)
            .max(1);
        let as_u16 = |n: usize| u16::try_from(n).unwrap_or(u16::MAX);
        let limits = SlotLimits::new(as_u16(skeleton.segment_count()), as_u16(imus_per_segment))
            .map_err(|e| PipelineError::Skeleton(e.to_string()))?;
        let history_ns = (settings.history_ms * 1e6) as i128;
        let sensors = (0..skeleton.imu_count())
            .map(|_| SensorTrack::new(settings.fusion.clone(), history_ns))
            .collect::<Result<Vec<_>, _>>()?;
        let counters = Counters {
            missing_frames: vec![0; skeleton.imu_count()],
            ..Counters::default()
        };
        Ok(Self {
            garment: settings.garment_id,
            auto: AutoCalibration::new(settings.calibration, FRAME_RATE_HZ as f64),
            reorder: settings.reorder,
            clock_settings: settings.clock,
            estimates: vec![
                JointEstimate {
                    q_parent_child: None,
                    fallback: false
                };
                skeleton.joint_count()
            ],
            joint_names: skeleton.joint_names(),
            settings,
            limits,
            nodes: BTreeMap::new(),
            sensors,
            next_frame: None,
            idle: false,
            first_reading_ns: None,
            calibration: None,
            requests: Vec::new(),
            heading_corrections: vec![UnitQuaternion::identity(); skeleton.imu_count()],
            heading_error: None,
            estimator,
            counters,
            released: Vec::new(),
            skeleton,
            batch: 1,
            held: Vec::new(),
        })
    }

    /// Replay and evaluation: let the estimator hold `frames` frames and answer them
    /// together, its network running on this thread and `lanes - 1` helper threads
    /// ([`Estimator::batch_frames`]; a stateless network only; one lane where the caller
    /// already runs a pipeline per core). Frames then come out in batches, each frame
    /// exactly as it would one at a time; [`Pipeline::flush`] hands out the last ones.
    /// Returns the frames per release granted (1: unbatched). Call it before the first
    /// datagram; the live service never does (a held frame waits).
    pub fn batch_estimates(&mut self, frames: usize, lanes: usize) -> usize {
        self.batch = self.estimator.batch_frames(frames, lanes);
        self.batch
    }

    /// Hands out every frame still held for a batch ([`Pipeline::batch_estimates`]).
    pub fn flush(&mut self, out: &mut Vec<FrameOutput>) {
        if self.held.is_empty() {
            return;
        }
        let names = &self.joint_names;
        let mut awaiting = self.held.iter_mut().filter(|(_, a)| *a).map(|(f, _)| f);
        if let Some(batched) = self.estimator.as_batched() {
            batched.release(&mut |estimates| {
                if let Some(frame) = awaiting.next() {
                    frame.joints.joints = joint_angles(names, estimates);
                }
            });
        }
        out.extend(self.held.drain(..).map(|(frame, _)| frame));
    }

    /// A built frame out, or held for its batch.
    fn emit(&mut self, frame: FrameOutput, awaiting: bool, out: &mut Vec<FrameOutput>) {
        if self.batch <= 1 || (self.held.is_empty() && !awaiting) {
            out.push(frame);
            return;
        }
        self.held.push((frame, awaiting));
        if self.held.len() >= self.batch {
            self.flush(out);
        }
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The counters so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The calibration in force.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// Whether a calibration window is being looked for, and why the last one was rejected.
    pub fn calibration_search(&self) -> (bool, Option<&str>) {
        (self.auto.searching(), self.auto.last_error())
    }

    /// Why the last heading reset was refused, if it was.
    pub fn heading_reset_error(&self) -> Option<&str> {
        self.heading_error.as_deref()
    }

    /// Make `request` take effect at the next frame built; returns that frame (`None` when
    /// no frame has been scheduled yet: then at the first one), which a recording keeps.
    pub fn request(&mut self, request: Request) -> Option<u64> {
        let at = self.next_frame;
        self.schedule(at, request);
        at
    }

    /// Make `request` take effect at frame `at` (`None`: the first frame), or at the next
    /// frame built if that one is already past — as a replay applies a recorded request.
    pub fn schedule(&mut self, at: Option<u64>, request: Request) {
        self.requests.push((at, request));
    }

    /// The estimator's name.
    pub fn estimator_name(&self) -> &'static str {
        self.estimator.name()
    }

    /// Per IMU: the fusion filter's status and the hub time of its newest reading.
    pub fn sensor_status(&self) -> Vec<(mocap_fusion::Status, Option<i128>)> {
        self.sensors
            .iter()
            .map(|s| (s.status(), s.last_time_ns()))
            .collect()
    }

    /// Frame number of the next frame to be emitted: `None` before any reading, and while
    /// the garment is idle (every IMU silent for [`GARMENT_IDLE_NS`]), when no frame is due
    /// until a reading arrives.
    pub fn next_frame(&self) -> Option<u64> {
        self.next_frame.filter(|_| !self.idle)
    }

    /// Whether the garment is idle: its frames paused because every IMU fell silent.
    pub fn is_idle(&self) -> bool {
        self.idle
    }

    /// Take one datagram received at hub time `receive_ns`. Frames that fell due before it
    /// arrived are appended to `out` first.
    pub fn push_datagram(&mut self, bytes: &[u8], receive_ns: u64, out: &mut Vec<FrameOutput>) {
        self.push(bytes, receive_ns, out, false);
    }

    /// As [`push_datagram`](Self::push_datagram), for a datagram whose authentication the
    /// caller has already checked (a `mocap_protocol::Verifier` admitted it, or it is a
    /// recording's datagram that was admitted live): an authenticated (version 2) datagram is
    /// decoded without its tag being checked again (`mocap_protocol::decode_unverified`),
    /// a plain one exactly as `push_datagram` decodes it.
    pub fn push_verified(&mut self, bytes: &[u8], receive_ns: u64, out: &mut Vec<FrameOutput>) {
        self.push(bytes, receive_ns, out, true);
    }

    fn push(&mut self, bytes: &[u8], receive_ns: u64, out: &mut Vec<FrameOutput>, verified: bool) {
        self.poll(receive_ns, out);
        self.counters.datagrams += 1;
        let decoded = if verified {
            decode_unverified(bytes, &self.limits)
        } else {
            decode(bytes, &self.limits)
        };
        let view = match decoded {
            Ok(view) => view,
            Err(error) => return self.count_malformed(&error),
        };
        let header = *view.header();
        if *self.garment.get_or_insert(header.garment_id) != header.garment_id {
            self.counters.foreign_garment += 1;
            return;
        }
        let mut last_device_us = 0;
        let samples = view
            .samples()
            .filter_map(|s| {
                let imu = self
                    .skeleton
                    .imu_index(usize::from(s.slot.segment), usize::from(s.slot.imu))?;
                let device_us = header.sample_time_us(s.tick);
                last_device_us = last_device_us.max(device_us);
                let f = |a: [f32; 3]| a.map(f64::from);
                let raw = RawChannels {
                    accel: f(s.accelerometer),
                    gyro: f(s.gyroscope),
                    mag: f(s.magnetometer),
                    temperature: f64::from(s.temperature),
                    ir_mm: s.ir_proximity.map(f64::from),
                };
                Some((imu, device_us, raw))
            })
            .collect();
        let batch = Batch {
            receive_ns,
            period_us: header.sample_period_us,
            last_device_us,
            samples,
        };
        let key = (header.garment_id, header.node_id);
        let node = self.nodes.entry(key).or_insert_with(|| NodeState {
            reorder: Reorder::new(self.reorder),
            clock: ClockMap::new(self.clock_settings),
        });
        node.reorder
            .push(header.sequence, receive_ns, batch, &mut self.released);
        self.ingest_released(key);
        self.expire_all(receive_ns);
    }

    /// Emit every frame due at or before hub time `now_ns`.
    pub fn poll(&mut self, now_ns: u64, out: &mut Vec<FrameOutput>) {
        let delay_ns = (self.settings.jitter_delay_ms * 1e6) as u64;
        while let Some(frame) = self.next_frame() {
            let due = frame_time_ns(frame) + delay_ns;
            if due > now_ns {
                break;
            }
            // Reorder timeouts are judged at the due time, so replays agree with live runs.
            self.expire_all(due);
            if self.fell_idle(frame) {
                self.idle = true;
                self.counters.idle_pauses += 1;
                break;
            }
            let (built, awaiting) = self.build_frame(frame, due);
            self.emit(built, awaiting, out);
            self.next_frame = Some(frame + 1);
        }
    }

    /// Whether every IMU's newest reading is older than frame `frame` by the sensor
    /// timeout and [`GARMENT_IDLE_NS`] (judged at the frame time, so replays agree).
    fn fell_idle(&self, frame: u64) -> bool {
        let quiet_ns =
            (self.settings.sensor_timeout_ms * 1e6) as i128 + i128::from(GARMENT_IDLE_NS);
        let newest = self
            .sensors
            .iter()
            .filter_map(SensorTrack::last_time_ns)
            .max();
        newest.is_some_and(|newest| i128::from(frame_time_ns(frame)) - newest > quiet_ns)
    }

    /// A reading at hub time `time_ns` arrived: the first sets the frame clock going, one
    /// after an idle pause resumes it (the frames of the silence are skipped, and the
    /// estimator starts afresh, as its memory of the motion before is stale).
    fn frames_resume_at(&mut self, time_ns: i128) {
        let first = first_frame_at_or_after(time_ns.max(0) as u64);
        match self.next_frame {
            None => {
                self.first_reading_ns = Some(time_ns);
                self.next_frame = Some(first);
            }
            Some(paused) if self.idle => {
                let resume = first.max(paused);
                self.counters.frames_skipped_idle += resume - paused;
                self.next_frame = Some(resume);
                self.idle = false;
                self.estimator.reset();
            }
            Some(_) => {}
        }
    }

    fn count_malformed(&mut self, error: &DecodeError) {
        *self.counters.malformed.entry(error.reason()).or_insert(0) += 1;
    }

    fn expire_all(&mut self, now_ns: u64) {
        let keys: Vec<(u16, u8)> = self.nodes.keys().copied().collect();
        for key in keys {
            if let Some(node) = self.nodes.get_mut(&key) {
                node.reorder.expire(now_ns, &mut self.released);
            }
            self.ingest_released(key);
        }
    }

    fn ingest_released(&mut self, key: (u16, u8)) {
        if self.released.is_empty() {
            return;
        }
        let node = self
            .nodes
            .get_mut(&key)
            .expect("released batches come from a known node");
        let mut first_fused = None;
        for batch in self.released.drain(..) {
            if node.clock.observe(batch.last_device_us, batch.receive_ns) == ClockEvent::Reset {
                self.counters.clock_resets += 1;
            }
            for (imu, device_us, raw) in batch.samples {
                let Some(time_ns) = node.clock.to_hub_ns(device_us) else {
                    continue;
                };
                match self.sensors[imu].push(device_us, time_ns, batch.period_us, raw) {
                    Ok(()) => {
                        self.counters.samples += 1;
                        first_fused.get_or_insert(time_ns);
                    }
                    Err(Rejected::OutOfOrder) => self.counters.samples_out_of_order += 1,
                    Err(Rejected::Filter) => self.counters.samples_rejected += 1,
                }
            }
        }
        self.counters
            .nodes
            .insert(format!("{}/{}", key.0, key.1), node.reorder.counters());
        if let Some(time_ns) = first_fused {
            self.frames_resume_at(time_ns);
        }
    }

    /// Carry out the requests due at `frame`, in the order made; returns the calibration a
    /// heading reset changed.
    fn take_requests(
        &mut self,
        frame: u64,
        sensors: &mut [Option<SensorSnapshot>],
    ) -> Option<Calibration> {
        let mut changed = None;
        let mut index = 0;
        while index < self.requests.len() {
            let (at, request) = self.requests[index];
            if at.is_some_and(|at| at > frame) {
                index += 1;
                continue;
            }
            self.requests.remove(index);
            match request {
                Request::Calibrate => self.auto.request(),
                Request::HeadingReset => match self.heading_reset(sensors) {
                    Ok(calibration) => {
                        self.counters.heading_resets += 1;
                        self.heading_error = None;
                        self.calibration = Some(calibration.clone());
                        self.estimator.reset();
                        changed = Some(calibration);
                    }
                    Err(error) => {
                        self.counters.heading_resets_refused += 1;
                        self.heading_error = Some(error);
                    }
                },
            }
        }
        changed
    }

    /// Align every IMU's heading to the head's from this frame on; this frame's readings
    /// are corrected too.
    fn heading_reset(
        &mut self,
        sensors: &mut [Option<SensorSnapshot>],
    ) -> Result<Calibration, String> {
        let calibration = self
            .calibration
            .as_ref()
            .ok_or("no calibration yet: a heading reset keeps the calibration's sensor mounts, so calibrate in a held pose first")?;
        let readings: Vec<_> = sensors
            .iter()
            .map(|s| s.map(|s| s.q_earth_sensor))
            .collect();
        let reset =
            heading_reset(&self.skeleton, calibration, &readings).map_err(|e| e.to_string())?;
        for ((sensor, total), correction) in sensors
            .iter_mut()
            .zip(&mut self.heading_corrections)
            .zip(&reset.q_correction)
        {
            *total = correction * *total;
            if let Some(sensor) = sensor {
                sensor.q_earth_sensor = correction * sensor.q_earth_sensor;
            }
        }
        Ok(reset.apply_to(calibration))
    }

    /// Frame `frame`, and whether its joints wait for the estimator's batch.
    fn build_frame(&mut self, frame: u64, due_ns: u64) -> (FrameOutput, bool) {
        let t = i128::from(frame_time_ns(frame));
        let timeout = (self.settings.sensor_timeout_ms * 1e6) as i128;
        let hold = (self.settings.hold_ms * 1e6) as i128;
        let mut sensors: Vec<Option<SensorSnapshot>> = self
            .sensors
            .iter()
            .zip(&self.heading_corrections)
            .map(|(track, correction)| match track.last_time_ns() {
                Some(last) if t - last <= timeout => track.at(t, hold).map(|mut s| {
                    s.q_earth_sensor = correction * s.q_earth_sensor;
                    s
                }),
                _ => None,
            })
            .collect();
        let mut new_calibration = self.take_requests(frame, &mut sensors);
        for (missing, s) in self.counters.missing_frames.iter_mut().zip(&sensors) {
            *missing += u64::from(s.is_none());
        }
        let since_start = self
            .first_reading_ns
            .map_or(0.0, |first| (t - first) as f64 * 1e-9);
        if let Some(calibration) = self.auto.offer(&self.skeleton, &sensors, since_start) {
            self.calibration = Some(calibration.clone());
            self.counters.calibrations += 1;
            self.estimator.reset();
            new_calibration = Some(calibration);
        }
        self.counters.calibration_windows_rejected = self.auto.rejected_windows();
        let mut awaiting = false;
        let joints = match &self.calibration {
            Some(calibration) => {
                let input = EstimatorInput {
                    frame,
                    calibration,
                    sensors: &sensors,
                };
                if self.batch > 1
                    && let Some(batched) = self.estimator.as_batched()
                {
                    batched.hold(&input);
                    awaiting = true;
                    Vec::new()
                } else {
                    self.estimator.estimate(&input, &mut self.estimates);
                    joint_angles(&self.joint_names, &self.estimates)
                }
            }
            None => {
                self.counters.frames_uncalibrated += 1;
                self.joint_names
                    .iter()
                    .map(|name| JointAngle::new(name, None, false))
                    .collect()
            }
        };
        self.counters.frames += 1;
        let built = FrameOutput {
            joints: JointFrame {
                frame,
                time_ns: t as u64,
                garment: self.garment.unwrap_or_default(),
                estimator: self.estimator.name().to_owned(),
                calibrated: self.calibration.is_some(),
                joints,
            },
            sensors,
            new_calibration,
            due_ns,
        };
        (built, awaiting)
    }
}

/// One frame's joint records from the estimator's estimates.
fn joint_angles(names: &[String], estimates: &[JointEstimate]) -> Vec<JointAngle> {
    names
        .iter()
        .zip(estimates)
        .map(|(name, e)| JointAngle::new(name, e.q_parent_child, e.fallback))
        .collect()
}
