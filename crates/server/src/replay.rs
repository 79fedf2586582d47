//! Replay: feed a recording's datagrams, with their recorded receive times, through the same
//! pipeline the live service runs. Because the pipeline is sans-IO and judges every timeout at
//! a datagram's receive time or a frame's due time, the frames come out identical, byte for
//! byte, to the live run that made the recording — and to every other replay.
//!
//! The pipeline settings and skeleton come from the recording's metadata (what the live run
//! or the simulator used), so a replay needs nothing but the file; an estimator passed in
//! replaces the recorded one (e.g. to compare estimators on the same data).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mocap_kinematics::Skeleton;

use crate::config::Config;
use crate::estimator::Estimator;
use crate::frame_records::frame_records;
use crate::pipeline::{Counters, FrameOutput, Pipeline};
use crate::recording::{
    Record, RecordedMessage, RecordingReader, RecordingSummary, RecordingWriter, WriterOptions,
    topic,
};

/// Why a replay failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The input could not be read.
    #[error(transparent)]
    Recording(#[from] crate::recording::RecordingError),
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
    Pipeline(#[from] crate::pipeline::PipelineError),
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

/// A recording opened for replay: its skeleton and the config it was made with.
pub struct ReplayInput {
    reader: RecordingReader,
    /// The skeleton the recording was made with (its metadata), or the default.
    pub skeleton: Skeleton,
    /// The configuration the live run used (its metadata), or the defaults.
    pub config: Config,
}

impl ReplayInput {
    /// Open a recording.
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        let reader = RecordingReader::open(path)?;
        let metadata_error = |message: String| ReplayError::Metadata {
            path: path.into(),
            message,
        };
        let skeleton = match reader
            .metadata(topic::metadata::SKELETON)
            .and_then(|m| m.get("toml"))
        {
            Some(text) => Skeleton::from_toml_str(text)
                .map_err(|e| metadata_error(format!("skeleton: {e}")))?,
            None => Skeleton::default_13(),
        };
        let config = match reader
            .metadata(topic::metadata::CONFIG)
            .and_then(|m| m.get("toml"))
        {
            Some(text) => Config::parse(text, Path::new("recorded config"))
                .map_err(|e| metadata_error(e.to_string()))?,
            None => Config::default(),
        };
        Ok(Self {
            reader,
            skeleton,
            config,
        })
    }

    /// The underlying reader (topics, metadata, other messages).
    pub fn reader(&self) -> &RecordingReader {
        &self.reader
    }

    /// Feed every datagram through a pipeline with `estimator`, calling `on_frame` for
    /// each frame (in order) and `on_message` for every recorded message in log-time order
    /// (datagrams included), e.g. to copy truth. Frames are emitted up to the last frame
    /// the live run emitted (its `/pose/joints`), or up to the last datagram.
    pub fn run(
        &self,
        estimator: Box<dyn Estimator>,
        mut on_frame: impl FnMut(&FrameOutput, &Pipeline),
        mut on_message: impl FnMut(&RecordedMessage),
        mut pace: impl FnMut(u64),
    ) -> Result<ReplaySummary, ReplayError> {
        let path = self.reader.path().to_path_buf();
        let mut pipeline = Pipeline::new(
            self.config.pipeline_settings(),
            self.skeleton.clone(),
            estimator,
        )?;
        let end_of_recorded_frames = self.recorded_frames_end()?;
        let mut out = Vec::new();
        let (mut datagrams, mut first, mut last) = (0u64, None, 0u64);
        for message in self.reader.messages(None)? {
            let message = message?;
            on_message(&message);
            if &*message.topic != topic::GARMENT_DATAGRAM.name {
                continue;
            }
            pace(message.log_time_ns);
            first.get_or_insert(message.log_time_ns);
            last = last.max(message.log_time_ns);
            datagrams += 1;
            pipeline.push_datagram(&message.data, message.log_time_ns, &mut out);
            for frame in out.drain(..) {
                on_frame(&frame, &pipeline);
            }
        }
        let Some(first) = first else {
            return Err(ReplayError::NoDatagrams(path));
        };
        pipeline.poll(end_of_recorded_frames.unwrap_or(last).max(last), &mut out);
        for frame in out.drain(..) {
            on_frame(&frame, &pipeline);
        }
        Ok(ReplaySummary {
            datagrams,
            frames: pipeline.counters().frames,
            counters: pipeline.counters().clone(),
            recorded_s: (last - first) as f64 * 1e-9,
            output: None,
            truncated: self.reader.truncation().map(|t| t.reason.clone()),
        })
    }

    /// Due time of the last frame the recording holds (publish time of its last
    /// `/pose/joints` message), if it holds any.
    fn recorded_frames_end(&self) -> Result<Option<u64>, ReplayError> {
        if self.reader.message_count(topic::POSE_JOINTS.name) == 0 {
            return Ok(None);
        }
        let mut end = None;
        for message in self.reader.messages(Some(&[topic::POSE_JOINTS.name]))? {
            let message = message?;
            end = Some(end.map_or(message.publish_time_ns, |e: u64| {
                e.max(message.publish_time_ns)
            }));
        }
        Ok(end)
    }
}

/// Replay `input` with `estimator`; with `out`, write a new recording holding the input's
/// datagrams, truth and metadata plus the replayed frames. With `realtime`, pace the
/// datagrams at their recorded rate.
pub fn replay_to_file(
    input: &ReplayInput,
    estimator: Box<dyn Estimator>,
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
        // The input's own frames are replaced by the replayed ones.
        let replaced = [
            topic::POSE_JOINTS.name,
            topic::FUSION_ORIENTATION.name,
            topic::TF.name,
            topic::DIAGNOSTICS.name,
        ];
        if replaced.contains(&&*message.topic) {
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
    let write_frame = |frame: &FrameOutput, pipeline: &Pipeline| {
        on_frame(frame);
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
        for record in frame_records(frame, &skeleton, pipeline.calibration()) {
            if let Err(error) = writer.write(record) {
                frame_error.get_or_insert(error);
            }
        }
    };
    let start = std::time::Instant::now();
    let mut first_ns = None;
    let pace = |log_time_ns: u64| {
        if realtime {
            let first = *first_ns.get_or_insert(log_time_ns);
            let due = std::time::Duration::from_nanos(log_time_ns - first);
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
