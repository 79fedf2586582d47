//! `mocap-recording`: MCAP recordings, the one file format every mocapd command writes and
//! reads (live runs, `simulate`, `replay --out`), with the topics of ARCHITECTURE.md; and
//! [`replay`], which feeds a recording back through the pipeline.
//!
//! ```
//! use mocap_recording::{Record, RecordingReader, RecordingWriter, WriterOptions, topic};
//! use std::collections::BTreeMap;
//!
//! let path = std::env::temp_dir().join(format!("doc-{}.mcap", std::process::id()));
//! let writer = RecordingWriter::create(&path, WriterOptions::offline())?;
//! writer.write_metadata(topic::metadata::VERSIONS, BTreeMap::from([("mocapd".into(), "0.1".into())]))?;
//! writer.write(Record::new(&topic::GARMENT_DATAGRAM, 1_000, vec![0x4d, 0x4f, 0x43, 0x50]))?;
//! writer.write(Record::new(&topic::DIAGNOSTICS, 2_000, br#"{"time_ns":2000,"counters":{}}"#.to_vec()))?;
//! let summary = writer.finish()?;
//! assert_eq!(summary.messages(), 2);
//!
//! let reader = RecordingReader::open(&path)?;
//! assert!(reader.truncation().is_none());
//! assert_eq!(reader.message_count("/garment/datagram"), 1);
//! let datagrams: Vec<_> = reader.messages(Some(&["/garment/datagram"]))?.collect::<Result<_, _>>()?;
//! assert_eq!(datagrams[0].data, b"MOCP");
//! assert_eq!(reader.metadata("versions").unwrap()["mocapd"], "0.1");
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Design
//!
//! * **The writer knows topics, not payloads.** A [`Record`] is a [`Topic`] (name, message
//!   encoding, schema text — the constants in [`topic`]), two times and the encoded bytes;
//!   the pipeline, the simulator and replay encode their own messages. Channels and schemas
//!   are registered on a topic's first record. `/garment/datagram` is schemaless with the
//!   custom encoding [`topic::GARMENT_DATAGRAM_ENCODING`] (the bytes exactly as received);
//!   every other topic is JSON with a JSON Schema, `/tf` under the official
//!   `foxglove.FrameTransforms` schema so Foxglove draws the skeleton ([`tf`]).
//! * **Disk stalls never stall the caller.** [`RecordingWriter`] owns the file on its own
//!   thread behind a bounded queue; the live path uses the non-blocking
//!   [`RecordingWriter::try_write`], which drops and counts when the queue is full. Offline
//!   tools use the blocking [`RecordingWriter::write`] and lose nothing.
//! * **A crash loses at most a second.** zstd chunks are built in memory and closed at
//!   least every [`WriterOptions::flush_interval`] (1 s), so the file on disk is always a
//!   valid MCAP prefix: readable by the Python `mcap` `NonSeekingReader`, by `mcap recover`
//!   and by [`RecordingReader`], which reports the [`Truncation`]. `finish` writes the
//!   summary and indexes; call it and check it.
//! * **Offline files appear complete or not at all.** With
//!   [`WriterOptions::rename_on_finish`] (the [`WriterOptions::offline`] default) the file
//!   is written as `<name>.partial` and renamed on finish, so an interrupted `simulate` or
//!   `replay --out` never leaves a truncated file under the final name. The live service
//!   writes the final name directly, because a crashed recording is still worth reading.
//! * **Metadata** records (name → string map) carry what a replay needs besides the
//!   messages: the trial spec, skeleton, nodes, the versioned pipeline settings, config,
//!   calibration, versions ([`topic::metadata`]).
//! * **Joint angles leave as BVH too.** [`bvh_export`] writes a recording's estimated or
//!   true joint angles as a BVH motion on its skeleton, for Blender and other animation
//!   tools.

#![deny(missing_docs)]

pub mod bvh_export;
mod error;
pub mod frame_records;
mod legacy;
mod linear;
mod reader;
pub mod replay;
pub mod tf;
pub mod topic;
pub mod truth;
mod writer;
mod writer_thread;

/// How much nicer than the frame loop the threads that serve it run (the writer, the
/// outputs, the demo's simulated garment): on a 2-core hub they share the CPU with the
/// frame clock, which must not wait behind them (its work is bounded, theirs is queued).
pub const BACKGROUND_NICE: i32 = 10;

/// Lowers the calling thread's scheduling priority to [`BACKGROUND_NICE`] (Linux keeps a
/// nice value per thread; no privilege is needed to lower it). Best effort: where the
/// system refuses, the thread runs as it was.
pub fn run_in_background() {
    let _ = rustix::process::setpriority_process(Some(rustix::thread::gettid()), BACKGROUND_NICE);
}

/// The version of the `mcap` crate that writes the files (recorded in `versions`).
pub const MCAP_CRATE_VERSION: &str = mcap::VERSION;

pub use error::RecordingError;
pub use reader::{Messages, RecordedMessage, RecordingReader, TopicInfo, Truncation};
pub use topic::{Schema, Topic};
pub use writer::{Record, RecordingSummary, RecordingWriter, WriterOptions, partial_path};
