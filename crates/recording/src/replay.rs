//! Replay: feed a recording's datagrams, with their recorded receive times, through the same
//! pipeline the live service runs. Because the pipeline is sans-IO and judges every timeout at
//! a datagram's receive time or a frame's due time, the frames come out identical, byte for
//! byte, to the live run that made the recording — and to every other replay.
//!
//! The pipeline settings and skeleton come from the recording's metadata (the versioned
//! [`PipelineSettingsRecord`] the live run wrote; the simulator writes none, so its
//! recordings replay with the defaults), so a replay needs nothing but the file and never
//! reads the service's configuration. The caller passes the estimator: the recorded one
//! ([`ReplayInput::estimator`] says which) or another, to compare estimators on one input.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use mocap_kinematics::Skeleton;
use mocap_pipeline::{
    Baseline, Counters, Estimator, EstimatorRecord, FrameOutput, Hub, Pipeline, PipelineSettings,
    PipelineSettingsRecord, Request, replay_batch, replay_lanes,
};
use serde::{Deserialize, Serialize};

use crate::frame_records::{estimated_pose, frame_records, is_estimate_tf};
use crate::{
    Record, RecordedMessage, RecordingReader, RecordingSummary, RecordingWriter, WriterOptions,
    legacy, topic,
};

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The input could not be read.
    #[error(transparent)]
    Recording(#[from] crate::RecordingError),
    /// The recording's metadata is unusable.
    #[error("{path}: {message}")]
    Metadata {
        /// The recording.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The recording has no garment datagrams.
    #[error("{0}: no /garment/datagram messages to replay")]
    NoDatagrams(PathBuf),
    /// The pipeline could not be built.
    #[error(transparent)]
    Pipeline(#[from] mocap_pipeline::PipelineError),
}

/// A `/hub/request` message: an operator's request to one garment's pipeline and the frame
/// it took effect at (`mocapd.HubRequest`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HubRequestRecord {
    /// The garment.
    pub garment: u16,
    /// What was asked.
    pub request: Request,
    /// The frame it took effect at (`None`: the garment's first frame).
    pub frame: Option<u64>,
}

impl HubRequestRecord {
    /// The record to log at hub time `log_time_ns`.
    pub fn to_record(&self, log_time_ns: u64) -> Record {
        let data = serde_json::to_vec(self).expect("serialisable");
        Record::new(&topic::HUB_REQUEST, log_time_ns, data)
    }
}

/// What a replay did.
#[derive(Debug, Clone)]
pub struct ReplaySummary {
    /// Datagrams fed.
    pub datagrams: u64,
    /// Frames emitted.
    pub frames: u64,
    /// The pipeline's counters.
    pub counters: Counters,
    /// Seconds of recording replayed (hub time).
    pub recorded_s: f64,
    /// The output recording, if written.
    pub output: Option<RecordingSummary>,
    /// Whether the input was cut short (a crashed recording), and why.
    pub truncated: Option<String>,
}

/// A recording opened for replay: its skeleton and the pipeline settings it was made with.
pub struct ReplayInput {
    reader: RecordingReader,
    /// The skeleton the recording was made with (its metadata), or the default.
    pub skeleton: Skeleton,
    /// The pipeline settings the live run used (its metadata), or the defaults.
    pub settings: PipelineSettings,
    /// The estimator the live run used, if the recording says (simulated ones do not).
    pub estimator: Option<EstimatorRecord>,
    /// Whether the live run planned its networks with tract's 512-bit `f32` kernels, if the
    /// recording says: a replay that reads a model plans with the same width
    /// (`mocap_pipeline::plan_512_bit_kernels`, before the model is read) to answer as the
    /// live run did, bit for bit.
    pub tract_512_bit_kernels: Option<bool>,
    /// Frames a stateless learned estimator holds and answers together ([`replay_batch`]
    /// of [`ReplayInput::lanes`] by default; 1 answers each frame as it comes, as the live
    /// run did). Any value gives the same replay, byte for byte.
    pub batch: usize,
    /// Threads its network runs on ([`replay_lanes`] by default: one per core, at most
    /// [`mocap_pipeline::MAX_REPLAY_LANES`]). Any value gives the same replay, byte for
    /// byte.
    pub lanes: usize,
}

impl ReplayInput {
    /// Run the network on `lanes` threads, holding as many frames per release as suits them
    /// ([`replay_batch`]).
    pub fn set_lanes(&mut self, lanes: usize) {
        self.lanes = lanes;
        self.batch = replay_batch(lanes);
    }

    /// Open a recording.
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        let reader = RecordingReader::open(path)?;
        let metadata_error = |message: String| ReplayError::Metadata {
            path: path.into(),
            message,
        };
        let skeleton = crate::bvh_export::recorded_skeleton(&reader)
            .map_err(|e| metadata_error(format!("skeleton: {e}")))?;
        let record = reader
            .metadata(topic::metadata::PIPELINE_SETTINGS)
            .and_then(|m| m.get("json"));
        let legacy_config = reader
            .metadata(topic::metadata::CONFIG)
            .and_then(|m| m.get("toml"));
        let (settings, estimator) = match (record, legacy_config) {
            (Some(json), _) => {
                let record = PipelineSettingsRecord::from_json(json)
                    .map_err(|e| metadata_error(e.to_string()))?;
                (record.settings, Some(record.estimator))
            }
            (None, Some(toml)) => {
                let (settings, estimator) = legacy::settings_from_config(toml)
                    .map_err(|e| metadata_error(format!("recorded config: {e}")))?;
                (settings, Some(estimator))
            }
            (None, None) => (PipelineSettings::default(), None),
        };
        let tract_512_bit_kernels = reader
            .metadata(topic::metadata::INFERENCE)
            .and_then(|m| m.get(topic::metadata::TRACT_512_BIT_KERNELS))
            .map(|value| match value.as_str() {
                "true" => Ok(true),
                "false" => Ok(false),
                other => Err(metadata_error(format!(
                    "{}: {other:?} is neither true nor false",
                    topic::metadata::TRACT_512_BIT_KERNELS
                ))),
            })
            .transpose()?;
        Ok(Self {
            reader,
            skeleton,
            settings,
            estimator,
            tract_512_bit_kernels,
            batch: replay_batch(replay_lanes()),
            lanes: replay_lanes(),
        })
    }

    /// The underlying reader (topics, metadata, other messages).
    pub fn reader(&self) -> &RecordingReader {
        &self.reader
    }

    /// Feed every datagram through a [`Hub`] — one pipeline per garment, each with an
    /// estimator from `estimator` — calling `on_frame` for each frame (in order per garment)
    /// and `on_message` for every recorded message in log-time order (datagrams included),
    /// e.g. to copy truth. Frames are emitted up to the last frame the live run emitted (its
    /// `/pose/joints`), or up to the last datagram. A stateless network answers
    /// [`ReplayInput::batch`] frames per run, so frames come out in batches, later than the
    /// datagrams that made them; each is the frame the live run made, bit for bit.
    pub fn run(
        &self,
        mut estimator: impl FnMut() -> Box<dyn Estimator> + Send + 'static,
        mut on_frame: impl FnMut(&FrameOutput),
        mut on_message: impl FnMut(&RecordedMessage),
        mut pace: impl FnMut(u64),
    ) -> Result<ReplaySummary, ReplayError> {
        let path = self.reader.path().to_path_buf();
        // Every garment's pipeline is built from the same settings: check them once, here.
        Pipeline::new(
            self.settings.clone(),
            self.skeleton.clone(),
            Box::new(Baseline::new(self.skeleton.clone())),
        )?;
        let (settings, skeleton) = (self.settings.clone(), self.skeleton.clone());
        let requests = self.requests()?;
        let (batch, lanes) = (self.batch, self.lanes);
        let mut hub = Hub::new(move |garment_id: u16| {
            if settings.garment_id.is_some_and(|only| only != garment_id) {
                return None;
            }
            let settings = PipelineSettings {
                garment_id: Some(garment_id),
                ..settings.clone()
            };
            let mut pipeline = Pipeline::new(settings, skeleton.clone(), estimator()).ok()?;
            // A stateless network answers a batch of frames per run, each as it would alone.
            pipeline.batch_estimates(batch, lanes);
            // Each request takes effect at the frame it did live, wherever the replay is then.
            for request in requests.iter().filter(|r| r.garment == garment_id) {
                pipeline.schedule(request.frame, request.request);
            }
            Some(pipeline)
        });
        let end_of_recorded_frames = self.recorded_frames_end()?;
        let mut out = Vec::new();
        let (mut datagrams, mut first, mut last) = (0u64, None, 0u64);
        let mut order = Interleave::default();
        for message in self.reader.messages(None)? {
            let message = message?;
            if &*message.topic != topic::GARMENT_DATAGRAM.name {
                order.message(message);
                order.drain(&mut on_message, &mut on_frame);
                continue;
            }
            // A datagram's receive time is its publish time (its log time is later when the
            // frame loop logged a frame first).
            let received_ns = message.publish_time_ns;
            pace(received_ns);
            first.get_or_insert(received_ns);
            last = last.max(received_ns);
            datagrams += 1;
            // A live run records only the datagrams its verifier admitted (docs/protocol.md's
            // authenticated variant among them), so their tags are not checked again.
            hub.push_verified(&message.data, received_ns, &mut out);
            order.message(message);
            order.built(&hub, &mut out);
            order.drain(&mut on_message, &mut on_frame);
        }
        let Some(first) = first else {
            return Err(ReplayError::NoDatagrams(path));
        };
        hub.poll(end_of_recorded_frames.unwrap_or(last).max(last), &mut out);
        order.built(&hub, &mut out);
        hub.flush(&mut out);
        order.built(&hub, &mut out);
        order.drain(&mut on_message, &mut on_frame);
        let counters = hub.total_counters();
        Ok(ReplaySummary {
            datagrams,
            frames: counters.frames,
            counters,
            recorded_s: (last - first) as f64 * 1e-9,
            output: None,
            truncated: self.reader.truncation().map(|t| t.reason.clone()),
        })
    }

    /// The operator's requests the recording holds, in the order made.
    pub fn requests(&self) -> Result<Vec<HubRequestRecord>, ReplayError> {
        let mut requests = Vec::new();
        if self.reader.message_count(topic::HUB_REQUEST.name) == 0 {
            return Ok(requests);
        }
        for message in self.reader.messages(Some(&[topic::HUB_REQUEST.name]))? {
            let message = message?;
            let request =
                serde_json::from_slice(&message.data).map_err(|e| ReplayError::Metadata {
                    path: self.reader.path().to_path_buf(),
                    message: format!("a {} message: {e}", topic::HUB_REQUEST.name),
                })?;
            requests.push(request);
        }
        Ok(requests)
    }

    /// Due time of the last frame the recording holds, if it holds any: the later of a
    /// `/pose/joints` message's two times (a frame is logged when due, or later if the file
    /// had logged later already; recordings before that rule put the due time in
    /// publish time). Never past the last datagram's time or the last due time.
    fn recorded_frames_end(&self) -> Result<Option<u64>, ReplayError> {
        if self.reader.message_count(topic::POSE_JOINTS.name) == 0 {
            return Ok(None);
        }
        let mut end = None;
        for message in self.reader.messages(Some(&[topic::POSE_JOINTS.name]))? {
            let message = message?;
            let due = message.log_time_ns.max(message.publish_time_ns);
            end = Some(end.map_or(due, |e: u64| e.max(due)));
        }
        Ok(end)
    }
}

/// Hands out the messages and the frames of a replay in the order an unbatched replay
/// does — each frame right after the message whose push built it — although a batching
/// estimator hands its frames out later: so an output recording is the same, byte for byte.
#[derive(Default)]
struct Interleave {
    queue: VecDeque<Slot>,
    /// Sequence number of the queue's front slot.
    front: u64,
    /// Per garment: frames built so far, and the slots of its frames not out yet.
    garments: BTreeMap<u16, (u64, VecDeque<u64>)>,
}

enum Slot {
    Message(RecordedMessage),
    Frame(Option<FrameOutput>),
}

impl Interleave {
    fn message(&mut self, message: RecordedMessage) {
        self.queue.push_back(Slot::Message(message));
    }

    /// Takes note of the frames built since the last call (a slot each, in the order built)
    /// and files the frames `out` holds into their slots.
    fn built(&mut self, hub: &Hub, out: &mut Vec<(u16, FrameOutput)>) {
        for (garment, built) in hub.frames_built() {
            let (known, slots) = self.garments.entry(garment).or_default();
            for _ in *known..built {
                slots.push_back(self.front + self.queue.len() as u64);
                self.queue.push_back(Slot::Frame(None));
            }
            *known = built;
        }
        for (garment, frame) in out.drain(..) {
            let slot = self
                .garments
                .get_mut(&garment)
                .and_then(|(_, slots)| slots.pop_front())
                .expect("every frame out was built, so it has a slot");
            self.queue[(slot - self.front) as usize] = Slot::Frame(Some(frame));
        }
    }

    /// Hands out the front of the queue up to the first frame still held.
    fn drain(
        &mut self,
        on_message: &mut impl FnMut(&RecordedMessage),
        on_frame: &mut impl FnMut(&FrameOutput),
    ) {
        while let Some(front) = self.queue.front() {
            match front {
                Slot::Message(message) => on_message(message),
                Slot::Frame(Some(frame)) => on_frame(frame),
                Slot::Frame(None) => break,
            }
            self.queue.pop_front();
            self.front += 1;
        }
    }
}

/// Replay `input`, each garment with an estimator from `estimator`; with `out`, write a new
/// recording holding the input's datagrams, truth and metadata plus the replayed frames.
/// With `realtime`, pace the datagrams at their recorded rate.
pub fn replay_to_file(
    input: &ReplayInput,
    estimator: impl FnMut() -> Box<dyn Estimator> + Send + 'static,
    out: Option<&Path>,
    realtime: bool,
    mut on_frame: impl FnMut(&FrameOutput),
) -> Result<ReplaySummary, ReplayError> {
    let writer = out
        .map(|path| RecordingWriter::create(path, WriterOptions::offline()))
        .transpose()?;
    if let Some(writer) = &writer {
        for (name, entries) in input.reader.metadata_records() {
            if name != topic::metadata::CALIBRATION {
                writer.write_metadata(name.clone(), entries.clone())?;
            }
        }
    }
    let mut write_error = None;
    let mut copy = |message: &RecordedMessage| {
        let Some(writer) = &writer else { return };
        // The input's own frames are replaced by the replayed ones; other transforms (the
        // simulator's truth skeleton) are kept.
        let replaced = [
            topic::POSE_JOINTS.name,
            topic::FUSION_ORIENTATION.name,
            topic::DIAGNOSTICS.name,
        ];
        if replaced.contains(&&*message.topic)
            || (*message.topic == *topic::TF.name && is_estimate_tf(&message.data))
        {
            return;
        }
        if let Some(topic) = topic::topic_by_name(&message.topic) {
            let record = Record {
                publish_time_ns: message.publish_time_ns,
                ..Record::new(topic, message.log_time_ns, message.data.clone())
            };
            if let Err(error) = writer.write(record) {
                write_error.get_or_insert(error);
            }
        }
    };
    let skeleton = input.skeleton.clone();
    let mut frame_error = None;
    let mut calibrations = 0;
    // The calibration in force at each garment's latest frame: frames may come out after
    // their pipeline has calibrated again (batched estimates), so never the pipeline's own.
    let mut in_force: BTreeMap<u16, mocap_kinematics::Calibration> = BTreeMap::new();
    let write_frame = |frame: &FrameOutput| {
        on_frame(frame);
        if let Some(calibration) = &frame.new_calibration {
            in_force.insert(frame.joints.garment, calibration.clone());
        }
        let Some(writer) = &writer else { return };
        if let Some(calibration) = &frame.new_calibration {
            calibrations += 1;
            let json = serde_json::to_string(calibration).expect("serialisable");
            let name = if calibrations == 1 {
                topic::metadata::CALIBRATION.to_owned()
            } else {
                format!("{}_{calibrations}", topic::metadata::CALIBRATION)
            };
            if let Err(error) =
                writer.write_metadata(name, BTreeMap::from([("json".to_owned(), json)]))
            {
                frame_error.get_or_insert(error);
            }
        }
        let poses = in_force
            .get(&frame.joints.garment)
            .and_then(|c| estimated_pose(frame, &skeleton, c));
        for record in frame_records(frame, &skeleton, poses.as_deref()) {
            if let Err(error) = writer.write(record) {
                frame_error.get_or_insert(error);
            }
        }
    };
    let start = std::time::Instant::now();
    let mut first_ns = None;
    let pace = |received_ns: u64| {
        if realtime {
            let first = *first_ns.get_or_insert(received_ns);
            let due = std::time::Duration::from_nanos(received_ns.saturating_sub(first));
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
    };
    let mut summary = input.run(estimator, write_frame, &mut copy, pace)?;
    if let Some(error) = write_error.or(frame_error) {
        return Err(error.into());
    }
    if let Some(writer) = writer {
        summary.output = Some(writer.finish()?);
    }
    Ok(summary)
}
