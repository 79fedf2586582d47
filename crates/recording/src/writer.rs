//! [`RecordingWriter`]: an MCAP file written on its own thread behind a bounded queue.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Sender, TrySendError};

use super::error::RecordingError;
use super::topic::Topic;
use super::writer_thread::{Command, Shared, WriterThread};

/// One message for the recording: a topic, its times and the encoded payload. The writer
/// never looks inside the payload.
///
/// The log time written is never earlier than the one before it in the same file: a record
/// whose `log_time_ns` is earlier is logged at the latest log time so far, and keeps its own
/// time in `publish_time_ns` (and, for frames, in the message). Readers that need a
/// datagram's receive time read `publish_time_ns`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    /// The topic (its channel and schema are registered on first use).
    pub topic: &'static Topic,
    /// Log time, ns since the Unix epoch (hub time): when the hub logged it. Raised to the
    /// file's latest log time if it is earlier.
    pub log_time_ns: u64,
    /// Publish time, ns since the Unix epoch.
    pub publish_time_ns: u64,
    /// The encoded message.
    pub data: Vec<u8>,
}

impl Record {
    /// A record whose publish time is its log time.
    pub fn new(topic: &'static Topic, log_time_ns: u64, data: Vec<u8>) -> Self {
        Self {
            topic,
            log_time_ns,
            publish_time_ns: log_time_ns,
            data,
        }
    }
}

/// How a [`RecordingWriter`] writes.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Records the queue holds before [`RecordingWriter::try_write`] starts dropping.
    pub queue_capacity: usize,
    /// Longest a written record waits before its chunk is closed and flushed to the OS: what
    /// a crash (kill -9) can lose.
    pub flush_interval: Duration,
    /// `fsync` the file after each timed flush, so a power loss also loses at most about one
    /// flush interval (costs one sync a second).
    pub sync_on_flush: bool,
    /// Write to `<path>.partial` and rename to `<path>` only when [`RecordingWriter::finish`]
    /// succeeds, so an interrupted run never leaves a truncated file under the final name.
    /// For offline tools; a live recording writes the final name directly so that a crash
    /// leaves a readable file.
    pub rename_on_finish: bool,
    /// zstd level of the chunks (`0`: zstd's default, 3). Both presets write level 1: on a
    /// replay's output (32.7 MB of messages in 1 MiB chunks) it compressed in 0.12 s where
    /// level 3 took 0.32 s, to 10.03 MB against 10.13 MB (`zstd -1`/`-3 -B1048576`, Zen 5).
    pub compression_level: u32,
    /// Uncompressed size at which a chunk is closed early, bytes.
    pub chunk_size: u64,
}

impl WriterOptions {
    /// For the live service: 8192 records of queue (about 20 s of a garment's traffic), a
    /// flush and fsync every second, the final name written directly, zstd level 1.
    pub fn live() -> Self {
        Self {
            queue_capacity: 8192,
            flush_interval: Duration::from_secs(1),
            sync_on_flush: true,
            rename_on_finish: false,
            compression_level: 1,
            chunk_size: 1 << 20,
        }
    }

    /// For offline tools (simulate, replay `--out`): written under `<path>.partial` and
    /// renamed on finish, flushed every second without fsync. Use the blocking
    /// [`RecordingWriter::write`]: nothing may be lost.
    pub fn offline() -> Self {
        Self {
            queue_capacity: 1024,
            sync_on_flush: false,
            rename_on_finish: true,
            ..Self::live()
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    /// The final file.
    pub path: PathBuf,
    /// Messages per topic.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Metadata records written.
    pub metadata_records: u64,
    /// Records dropped by [`RecordingWriter::try_write`] because the queue was full.
    pub dropped: u64,
    /// File size, bytes.
    pub bytes: u64,
}

impl RecordingSummary {
    /// Messages over all topics.
    pub fn messages(&self) -> u64 {
        self.messages_per_topic.values().sum()
    }
}

/// The temporary name a [`WriterOptions::rename_on_finish`] writer uses for `path`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// An MCAP recording being written (zstd chunks, summary and indexes at the end).
///
/// A dedicated thread owns the file; callers hand it [`Record`]s through a bounded queue.
/// [`try_write`](Self::try_write) never blocks — when the disk stalls and the queue is full,
/// the record is dropped and counted ([`dropped`](Self::dropped)) — so the frame loop never
/// waits for the disk. [`write`](Self::write) blocks instead, for offline tools where
/// nothing may be lost. The thread closes the open chunk at most
/// [`WriterOptions::flush_interval`] after a record arrives, so a crash loses at most that
/// much and the file stays readable by streaming readers (the Python `mcap` package's
/// `NonSeekingReader`, `mcap recover`, and [`super::RecordingReader`]).
///
/// Call [`finish`](Self::finish) and check its result: it writes the summary and reports
/// any error of the thread. Dropping the writer without it finishes a direct-mode file as
/// well as it can, and deletes a `rename_on_finish` file's `.partial`, ignoring errors;
/// [`discard`](Self::discard) deletes the file in either mode.
pub struct RecordingWriter {
    path: PathBuf,
    sender: Option<Sender<Command>>,
    thread: Option<JoinHandle<Result<Option<RecordingSummary>, RecordingError>>>,
    shared: Arc<Shared>,
}

impl RecordingWriter {
    /// Create `path` (or its `.partial`, see [`WriterOptions::rename_on_finish`]) and start
    /// the writer thread. The MCAP header is on disk when this returns.
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        if options.queue_capacity == 0 {
            return Err(RecordingError::Setting {
                field: "queue_capacity",
                expected: "at least 1 record",
            });
        }
        if options.flush_interval.is_zero() {
            return Err(RecordingError::Setting {
                field: "flush_interval",
                expected: "longer than zero",
            });
        }
        let writing = if options.rename_on_finish {
            partial_path(&path)
        } else {
            path.clone()
        };
        let file = File::create(&writing).map_err(|e| RecordingError::io(&writing, "create", e))?;
        let sync_file = file
            .try_clone()
            .map_err(|e| RecordingError::io(&writing, "duplicate handle", e))?;
        let write_options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(options.compression_level)
            // Compress on the writer thread itself: zstd's worker pool would add a thread per
            // core per recording, and the benchmark already keeps every core busy.
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size))
            // Chunks are built in memory and written whole, so the file on disk only ever
            // ends at a record boundary after a flush: a crash leaves no half-written chunk
            // behind the last complete one.
            .disable_seeking(true)
            .library(concat!(
                "mocapd/",
                env!("CARGO_PKG_VERSION"),
                " ",
                "mcap-rust"
            ));
        let mut mcap = write_options
            .create(BufWriter::new(file))
            .map_err(|e| RecordingError::mcap(&writing, e))?;
        // The header goes to disk now, so even a recording killed before its first flush is
        // an MCAP file.
        mcap.flush()
            .map_err(|e| RecordingError::mcap(&writing, e))?;
        let shared = Arc::new(Shared {
            dropped: AtomicU64::new(0),
            stopped: AtomicBool::new(false),
        });
        let (sender, receiver) = crossbeam_channel::bounded(options.queue_capacity);
        let state = WriterThread::new(
            path.clone(),
            writing,
            mcap,
            sync_file,
            Arc::clone(&shared),
            options,
        );
        let thread = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                // Compression and disk writes wait; the live frame loop must not.
                crate::run_in_background();
                state.run(receiver)
            })
            .map_err(|e| RecordingError::io(&path, "start the writer thread", e))?;
        Ok(Self {
            path,
            sender: Some(sender),
            thread: Some(thread),
            shared,
        })
    }

    /// The final path of the recording.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queue `record` without blocking. `false` when the queue is full or the writer has
    /// stopped: the record is dropped and counted in [`dropped`](Self::dropped).
    pub fn try_write(&self, record: Record) -> bool {
        let sender = self.sender.as_ref().expect("the sender lives until finish");
        match sender.try_send(Command::Record(record)) {
            Ok(()) => true,
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queue `record`, waiting for room. Fails only when the writer has stopped after an
    /// error, which [`finish`](Self::finish) then reports.
    pub fn write(&self, record: Record) -> Result<(), RecordingError> {
        self.send(Command::Record(record))
    }

    /// Queue a metadata record (a name → string map), waiting for room.
    pub fn write_metadata(
        &self,
        name: impl Into<String>,
        entries: BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        self.send(Command::Metadata(name.into(), entries))
    }

    /// Records dropped so far because the queue was full (or the writer had stopped).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// Records waiting in the queue.
    pub fn queued(&self) -> usize {
        self.sender.as_ref().map_or(0, Sender::len)
    }

    /// Whether the writer thread has stopped (after an error, or at finish).
    pub fn has_stopped(&self) -> bool {
        self.shared.stopped.load(Ordering::Relaxed)
    }

    /// Write everything queued, the summary and the footer; rename a `.partial` to the final
    /// name. Reports the first error the writer thread met.
    pub fn finish(mut self) -> Result<RecordingSummary, RecordingError> {
        let path = self.path.clone();
        self.stop(Command::Finish)?
            .ok_or(RecordingError::WriterStopped { path })
    }

    /// Stop and delete the file being written (in either mode). For an interrupted run.
    pub fn discard(mut self) -> Result<(), RecordingError> {
        self.stop(Command::Discard).map(drop)
    }

    fn send(&self, command: Command) -> Result<(), RecordingError> {
        let sender = self.sender.as_ref().expect("the sender lives until finish");
        sender
            .send(command)
            .map_err(|_| RecordingError::WriterStopped {
                path: self.path.clone(),
            })
    }

    /// Send the last command and wait for the thread: `None` when it deleted the file.
    fn stop(&mut self, command: Command) -> Result<Option<RecordingSummary>, RecordingError> {
        if let Some(sender) = self.sender.take() {
            // A send error means the thread already stopped; joining reports why.
            let _ = sender.send(command);
        }
        let thread = self.thread.take().expect("stopped once");
        match thread.join() {
            Ok(result) => result,
            Err(_) => Err(RecordingError::WriterPanicked {
                path: self.path.clone(),
            }),
        }
    }
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        if self.thread.is_some() {
            // Disconnecting tells the thread to finish (direct) or delete (partial).
            self.sender = None;
            if let Some(thread) = self.thread.take() {
                let _ = thread.join();
            }
        }
    }
}
