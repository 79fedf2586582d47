//! The thread behind a [`super::RecordingWriter`]: it owns the MCAP writer, registers
//! channels on first use, and closes the open chunk on a timer.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use crossbeam_channel::{Receiver, RecvTimeoutError};

use super::error::RecordingError;
use super::topic::Topic;
use super::writer::{Record, RecordingSummary, WriterOptions};

/// What a [`super::RecordingWriter`] sends its thread.
pub(super) enum Command {
    Record(Record),
    Metadata(String, BTreeMap<String, String>),
    Finish,
    Discard,
}

/// Counters the writer and its thread share.
pub(super) struct Shared {
    /// Records dropped by `try_write`.
    pub(super) dropped: AtomicU64,
    /// Set when the thread has stopped.
    pub(super) stopped: AtomicBool,
}

/// The writer thread's state.
pub(super) struct WriterThread {
    final_path: PathBuf,
    writing: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    sync_file: File,
    channels: HashMap<&'static str, u16>,
    sequences: HashMap<u16, u32>,
    messages_per_topic: BTreeMap<String, u64>,
    metadata_records: u64,
    /// Latest log time written: no message is logged before it (see [`Record`]).
    last_log_time_ns: u64,
    unflushed_since: Option<Instant>,
    shared: Arc<Shared>,
    options: WriterOptions,
}

/// What ended the writer thread's loop.
enum End {
    Finish,
    Discard,
    Disconnected,
}

impl WriterThread {
    pub(super) fn new(
        final_path: PathBuf,
        writing: PathBuf,
        mcap: mcap::Writer<BufWriter<File>>,
        sync_file: File,
        shared: Arc<Shared>,
        options: WriterOptions,
    ) -> Self {
        Self {
            final_path,
            writing,
            mcap: Some(mcap),
            sync_file,
            channels: HashMap::new(),
            sequences: HashMap::new(),
            messages_per_topic: BTreeMap::new(),
            metadata_records: 0,
            last_log_time_ns: 0,
            unflushed_since: None,
            shared,
            options,
        }
    }

    /// The thread's body: `None` when the file was deleted (discarded).
    pub(super) fn run(
        mut self,
        receiver: Receiver<Command>,
    ) -> Result<Option<RecordingSummary>, RecordingError> {
        let end = self.serve(&receiver);
        self.shared.stopped.store(true, Ordering::Relaxed);
        // From here on senders see a disconnected queue and fail fast.
        drop(receiver);
        let finish = match end {
            Ok(End::Finish) => true,
            Ok(End::Disconnected) => !self.options.rename_on_finish,
            Ok(End::Discard) => false,
            Err(error) => {
                if self.options.rename_on_finish {
                    let _ = std::fs::remove_file(&self.writing);
                }
                return Err(error);
            }
        };
        if finish {
            self.finish().map(Some)
        } else {
            self.mcap = None;
            std::fs::remove_file(&self.writing)
                .map_err(|e| RecordingError::io(&self.writing, "remove", e))?;
            Ok(None)
        }
    }

    fn serve(&mut self, receiver: &Receiver<Command>) -> Result<End, RecordingError> {
        loop {
            let received = match self.unflushed_since {
                Some(since) => match receiver.recv_deadline(since + self.options.flush_interval) {
                    Ok(command) => Some(command),
                    Err(RecvTimeoutError::Timeout) => {
                        self.flush()?;
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => None,
                },
                None => receiver.recv().ok(),
            };
            match received {
                Some(Command::Record(record)) => self.write_record(&record)?,
                Some(Command::Metadata(name, entries)) => self.write_metadata(name, entries)?,
                Some(Command::Finish) => return Ok(End::Finish),
                Some(Command::Discard) => return Ok(End::Discard),
                None => return Ok(End::Disconnected),
            }
            // A steady stream never lets recv time out: check the deadline here too.
            if self
                .unflushed_since
                .is_some_and(|since| since.elapsed() >= self.options.flush_interval)
            {
                self.flush()?;
            }
        }
    }

    fn mcap(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.mcap.as_mut().expect("open until finish")
    }

    fn channel(&mut self, topic: &'static Topic) -> Result<u16, mcap::McapError> {
        if let Some(&id) = self.channels.get(topic.name) {
            return Ok(id);
        }
        let schema_id = match topic.schema {
            Some(schema) => {
                self.mcap()
                    .add_schema(schema.name, schema.encoding, schema.text.as_bytes())?
            }
            None => 0,
        };
        let metadata = BTreeMap::from([("description".to_string(), topic.description.to_string())]);
        let id =
            self.mcap()
                .add_channel(schema_id, topic.name, topic.message_encoding, &metadata)?;
        self.channels.insert(topic.name, id);
        Ok(id)
    }

    fn write_record(&mut self, record: &Record) -> Result<(), RecordingError> {
        // Log times never go backwards within a file, so that file order is log-time order
        // (`mcap doctor` clean, chunks that never overlap, readers that need not sort).
        let log_time = record.log_time_ns.max(self.last_log_time_ns);
        let result = self.channel(record.topic).and_then(|channel_id| {
            let sequence = self.sequences.entry(channel_id).or_insert(0);
            *sequence = sequence.wrapping_add(1);
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: *sequence,
                log_time,
                publish_time: record.publish_time_ns,
            };
            self.mcap().write_to_known_channel(&header, &record.data)
        });
        result.map_err(|e| RecordingError::mcap(&self.writing, e))?;
        self.last_log_time_ns = log_time;
        *self
            .messages_per_topic
            .entry(record.topic.name.to_string())
            .or_insert(0) += 1;
        self.unflushed_since.get_or_insert_with(Instant::now);
        Ok(())
    }

    fn write_metadata(
        &mut self,
        name: String,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordingError> {
        let record = mcap::records::Metadata { name, metadata };
        let result = self.mcap().write_metadata(&record);
        result.map_err(|e| RecordingError::mcap(&self.writing, e))?;
        self.metadata_records += 1;
        self.unflushed_since.get_or_insert_with(Instant::now);
        Ok(())
    }

    /// Close the open chunk and hand everything to the OS (and the disk, if asked).
    fn flush(&mut self) -> Result<(), RecordingError> {
        let result = self.mcap().flush();
        result.map_err(|e| RecordingError::mcap(&self.writing, e))?;
        if self.options.sync_on_flush {
            self.sync_file
                .sync_data()
                .map_err(|e| RecordingError::io(&self.writing, "sync", e))?;
        }
        self.unflushed_since = None;
        Ok(())
    }

    fn finish(&mut self) -> Result<RecordingSummary, RecordingError> {
        let mut mcap = self.mcap.take().expect("finished once");
        mcap.finish()
            .map_err(|e| RecordingError::mcap(&self.writing, e))?;
        let mut buffered = mcap.into_inner();
        buffered
            .flush()
            .map_err(|e| RecordingError::io(&self.writing, "write", e))?;
        let file = buffered
            .into_inner()
            .map_err(|e| RecordingError::io(&self.writing, "write", e.into_error()))?;
        file.sync_all()
            .map_err(|e| RecordingError::io(&self.writing, "sync", e))?;
        let bytes = file
            .metadata()
            .map_err(|e| RecordingError::io(&self.writing, "stat", e))?
            .len();
        drop(file);
        if self.writing != self.final_path {
            std::fs::rename(&self.writing, &self.final_path)
                .map_err(|e| RecordingError::io(&self.writing, "rename to the final name", e))?;
        }
        Ok(RecordingSummary {
            path: self.final_path.clone(),
            messages_per_topic: std::mem::take(&mut self.messages_per_topic),
            metadata_records: self.metadata_records,
            dropped: self.shared.dropped.load(Ordering::Relaxed),
            bytes,
        })
    }
}
