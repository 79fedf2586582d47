//! The MCAP recording of a live run, when one is open: metadata, every admitted datagram,
//! every frame, diagnostics. The writer thread of `mocap-recording` does the disk work.
//!
//! A recording started over HTTP goes to the recordings folder by file name
//! ([`crate::recordings`]); one started by the configuration (`recording.path`) goes where
//! the operator said. When the writer thread stops on a write error (the disk is full), the
//! frame loop notices within a moment ([`Recorder::check_failure`]): the recording is closed
//! (what reached the disk stays readable, as after a crash: `mocap-recording`'s reader
//! reads it up to the last complete chunk), the failure is counted and shown in `/status`,
//! and frames go on.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mocap_kinematics::{Calibration, SegmentPose, Skeleton};
use serde::Serialize;

use mocap_pipeline::{Counters, FrameOutput, PipelineSettingsRecord};
use mocap_recording::frame_records::frame_records;
use mocap_recording::{Record, RecordingSummary, RecordingWriter, WriterOptions, topic};

use crate::config::Config;
use crate::metrics::IntakeCounters;
use crate::recordings;

/// Why a recording could not start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartError {
    /// The name is not a plain `.mcap` file name (400).
    Name(recordings::NameError),
    /// Already recording, or the file exists (409).
    Conflict(String),
    /// The file could not be created (500).
    Io(String),
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Name(e) => e.fmt(f),
            StartError::Conflict(m) | StartError::Io(m) => f.write_str(m),
        }
    }
}

/// A recording that stopped on a write error.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecordingFailure {
    /// The file (readable up to the error).
    pub path: PathBuf,
    /// What failed.
    pub error: String,
    /// Hub time the failure was noticed, ns.
    pub time_ns: u64,
}

/// The MCAP recording, when one is open.
pub struct Recorder {
    writer: Option<RecordingWriter>,
    dir: PathBuf,
    queue: usize,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    dropped_before: u64,
    failures: u64,
    last_failure: Option<RecordingFailure>,
}

#[derive(Serialize)]
struct Diagnostics<'a> {
    time_ns: u64,
    counters: &'a Counters,
    intake: &'a IntakeCounters,
    frame_latency_ms: BTreeMap<&'static str, f64>,
    recording_dropped: u64,
}

impl Recorder {
    /// A recorder that knows what metadata to write: `settings` is what a replay rebuilds
    /// the pipelines from; the configuration (secrets redacted) is kept for people reading
    /// the file.
    pub fn new(config: &Config, skeleton: &Skeleton, settings: &PipelineSettingsRecord) -> Self {
        let mut metadata = BTreeMap::new();
        metadata.insert(
            topic::metadata::PIPELINE_SETTINGS.to_owned(),
            BTreeMap::from([("json".to_owned(), settings.to_json())]),
        );
        metadata.insert(
            topic::metadata::CONFIG.to_owned(),
            BTreeMap::from([("toml".to_owned(), config.to_redacted_toml())]),
        );
        metadata.insert(
            topic::metadata::SKELETON.to_owned(),
            BTreeMap::from([("toml".to_owned(), skeleton.to_toml_string())]),
        );
        metadata.insert(
            topic::metadata::VERSIONS.to_owned(),
            BTreeMap::from([("mocapd".to_owned(), env!("CARGO_PKG_VERSION").to_owned())]),
        );
        // The kernels' width is fixed by now (the models were read), or is fixed here.
        metadata.insert(
            topic::metadata::INFERENCE.to_owned(),
            BTreeMap::from([(
                topic::metadata::TRACT_512_BIT_KERNELS.to_owned(),
                mocap_pipeline::plans_512_bit_kernels().to_string(),
            )]),
        );
        Self {
            writer: None,
            dir: config.recording.dir.clone(),
            queue: config.recording.queue,
            metadata,
            dropped_before: 0,
            failures: 0,
            last_failure: None,
        }
    }

    /// Start recording to `path`, anywhere (the operator's `recording.path`).
    pub fn start_at(
        &mut self,
        path: &Path,
        calibrations: &[(u16, &Calibration)],
    ) -> Result<PathBuf, StartError> {
        if let Some(writer) = &self.writer {
            return Err(StartError::Conflict(format!(
                "already recording to {}",
                writer.path().display()
            )));
        }
        let options = WriterOptions {
            queue_capacity: self.queue,
            ..WriterOptions::live()
        };
        let writer =
            RecordingWriter::create(path, options).map_err(|e| StartError::Io(e.to_string()))?;
        for (name, entries) in &self.metadata {
            writer
                .write_metadata(name.clone(), entries.clone())
                .map_err(|e| StartError::Io(e.to_string()))?;
        }
        for (garment, calibration) in calibrations {
            write_calibration(&writer, *garment, calibration).map_err(StartError::Io)?;
        }
        tracing::info!(path = %path.display(), "recording");
        self.writer = Some(writer);
        Ok(path.to_path_buf())
    }

    /// Start recording to the file `name` in the recordings folder (created if missing);
    /// never overwrites a file.
    pub fn start_named(
        &mut self,
        name: &str,
        calibrations: &[(u16, &Calibration)],
    ) -> Result<PathBuf, StartError> {
        let path = recordings::path_in(&self.dir, name).map_err(StartError::Name)?;
        if let Some(writer) = &self.writer {
            return Err(StartError::Conflict(format!(
                "already recording to {}",
                writer.path().display()
            )));
        }
        std::fs::create_dir_all(&self.dir).map_err(|e| {
            StartError::Io(format!(
                "cannot create the recordings folder {}: {e}",
                self.dir.display()
            ))
        })?;
        // Claim the name first: `create_new` refuses an existing file (or a link there).
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
        {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                return Err(StartError::Conflict(format!(
                    "{} exists already; choose another name",
                    path.display()
                )));
            }
            Err(e) => {
                return Err(StartError::Io(format!(
                    "cannot create {}: {e}",
                    path.display()
                )));
            }
        }
        self.start_at(&path, calibrations)
    }

    /// Stop recording: finish the file and return its summary.
    pub fn stop(&mut self) -> Result<Option<RecordingSummary>, String> {
        let Some(writer) = self.writer.take() else {
            return Ok(None);
        };
        self.dropped_before += writer.dropped();
        let summary = writer.finish().map_err(|e| e.to_string())?;
        tracing::info!(path = %summary.path.display(), messages = summary.messages(), dropped = summary.dropped, "recording finished");
        Ok(Some(summary))
    }

    /// If the writer thread stopped on an error, close the recording and remember why; the
    /// failure, when there was one now.
    pub fn check_failure(&mut self, now_ns: u64) -> Option<&RecordingFailure> {
        if !self
            .writer
            .as_ref()
            .is_some_and(RecordingWriter::has_stopped)
        {
            return None;
        }
        let writer = self.writer.take().expect("checked above");
        let path = writer.path().to_path_buf();
        self.dropped_before += writer.dropped();
        let error = match writer.finish() {
            Err(error) => error.to_string(),
            // The thread stops only at finish or on an error; finish reports the error.
            Ok(_) => "the recording writer stopped".to_owned(),
        };
        tracing::error!(path = %path.display(), %error, "recording stopped by a write error; the file is readable up to it");
        self.failures += 1;
        self.last_failure = Some(RecordingFailure {
            path,
            error,
            time_ns: now_ns,
        });
        self.last_failure.as_ref()
    }

    /// Where the recording goes, if recording.
    pub fn path(&self) -> Option<&Path> {
        self.writer.as_ref().map(RecordingWriter::path)
    }

    /// The recordings folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records dropped so far over all recordings of this run.
    pub fn dropped(&self) -> u64 {
        self.dropped_before + self.writer.as_ref().map_or(0, RecordingWriter::dropped)
    }

    /// Recordings stopped by a write error in this run.
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// The latest such failure.
    pub fn last_failure(&self) -> Option<&RecordingFailure> {
        self.last_failure.as_ref()
    }

    /// Record a received datagram.
    pub fn datagram(&mut self, bytes: &[u8], receive_ns: u64) {
        if let Some(writer) = &self.writer {
            writer.try_write(Record::new(
                &topic::GARMENT_DATAGRAM,
                receive_ns,
                bytes.to_vec(),
            ));
        }
    }

    /// Record something else (dropped when not recording).
    pub fn extra(&mut self, record: Record) {
        if let Some(writer) = &self.writer {
            writer.try_write(record);
        }
    }

    /// Record a frame of `garment` (and the calibration it brought, if any), with its
    /// estimated skeleton if it has one.
    pub fn frame(
        &mut self,
        garment: u16,
        frame: &FrameOutput,
        skeleton: &Skeleton,
        poses: Option<&[SegmentPose]>,
    ) {
        let Some(writer) = &self.writer else { return };
        if let Some(new) = &frame.new_calibration
            && let Err(error) = write_calibration(writer, garment, new)
        {
            tracing::warn!(%error, "could not record the calibration");
        }
        for record in frame_records(frame, skeleton, poses) {
            writer.try_write(record);
        }
    }

    /// Record a diagnostics message (from [`diagnostics_message`]).
    pub fn diagnostics(&mut self, now_ns: u64, message: &[u8]) {
        if let Some(writer) = &self.writer {
            writer.try_write(Record::new(&topic::DIAGNOSTICS, now_ns, message.to_vec()));
        }
    }
}

/// The `/diagnostics` message (JSON, schema `mocapd.Diagnostics`) at `now_ns`: the run's
/// counters, the frame latency and how many records the recording dropped.
pub fn diagnostics_message(
    now_ns: u64,
    counters: &Counters,
    intake: &IntakeCounters,
    latency: &hdrhistogram::Histogram<u64>,
    recording_dropped: u64,
) -> Vec<u8> {
    let ms = |q: f64| latency.value_at_quantile(q) as f64 / 1000.0;
    let message = Diagnostics {
        time_ns: now_ns,
        counters,
        intake,
        frame_latency_ms: BTreeMap::from([
            ("p50", ms(0.5)),
            ("p99", ms(0.99)),
            ("max", latency.max() as f64 / 1000.0),
        ]),
        recording_dropped,
    };
    serde_json::to_vec(&message).expect("serialisable")
}

fn write_calibration(
    writer: &RecordingWriter,
    garment: u16,
    calibration: &Calibration,
) -> Result<(), String> {
    let json = serde_json::to_string(calibration).map_err(|e| e.to_string())?;
    writer
        .write_metadata(
            topic::metadata::CALIBRATION,
            BTreeMap::from([
                ("json".to_owned(), json),
                ("garment".to_owned(), garment.to_string()),
            ]),
        )
        .map_err(|e| e.to_string())
}
