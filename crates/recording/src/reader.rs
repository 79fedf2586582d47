//! [`RecordingReader`]: messages and metadata of a recording, complete or cut short.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};

use mcap::sans_io::indexed_reader::ReadOrder;

use super::error::RecordingError;
use super::linear::{Item, LinearRecords, record_length_limit};

/// One message read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedMessage {
    /// Its topic.
    pub topic: Arc<str>,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// Per-channel sequence number the writer gave it.
    pub sequence: u32,
    /// The payload, as written.
    pub data: Vec<u8>,
}

/// A topic of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name, if the channel has one.
    pub schema_name: Option<String>,
    /// Messages on the topic (the readable ones, in a truncated file).
    pub message_count: u64,
}

/// Where and why a file stops being readable: it has no valid summary (the writer was
/// killed, or the disk filled up) and its last record is cut short or damaged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Truncation {
    /// What the streaming reader reported at the point it had to stop.
    pub reason: String,
}

/// A recording opened for reading.
///
/// A complete file is read through its summary and indexes: messages come in log-time order
/// straight from the chunks that hold them. A file without a valid summary — a recording
/// that was killed, see [`super::RecordingWriter`] — is scanned once from the start at
/// [`open`](Self::open) to find everything readable; [`truncation`](Self::truncation) then
/// says why it ends. Its messages stream in file order when that is log-time order (every
/// recording whose producer wrote in time order); otherwise the selected messages are read
/// into memory and sorted.
pub struct RecordingReader {
    path: PathBuf,
    summary: Option<Arc<mcap::Summary>>,
    topics: Vec<TopicInfo>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    truncation: Option<Truncation>,
    file_order_is_time_order: bool,
    /// Its size when opened: bounds what a record may claim to need.
    file_len: u64,
}

impl RecordingReader {
    /// Open `path`, reading its summary, or scanning it when it has none.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordingError> {
        let path = path.as_ref().to_path_buf();
        let mut file = File::open(&path).map_err(|e| RecordingError::io(&path, "open", e))?;
        let mut magic = [0u8; 8];
        let starts_with_magic = match file.read_exact(&mut magic) {
            Ok(()) => magic == mcap::MAGIC,
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => false,
            Err(e) => return Err(RecordingError::io(&path, "read", e)),
        };
        if !starts_with_magic {
            return Err(RecordingError::NotMcap { path });
        }
        let file_len = file
            .metadata()
            .map_err(|e| RecordingError::io(&path, "stat", e))?
            .len();
        match read_summary(&mut file, file_len) {
            Some(summary) if summary.stats.is_some() => {
                Self::from_summary(path, file, file_len, summary)
            }
            _ => Self::from_scan(path, file, file_len),
        }
    }

    fn from_summary(
        path: PathBuf,
        mut file: File,
        file_len: u64,
        summary: mcap::Summary,
    ) -> Result<Self, RecordingError> {
        let counts = summary
            .stats
            .as_ref()
            .map(|s| s.channel_message_counts.clone())
            .unwrap_or_default();
        let mut topics: Vec<TopicInfo> = summary
            .channels
            .values()
            .map(|channel| TopicInfo {
                name: channel.topic.clone(),
                message_encoding: channel.message_encoding.clone(),
                schema_name: channel.schema.as_ref().map(|s| s.name.clone()),
                message_count: counts.get(&channel.id).copied().unwrap_or(0),
            })
            .collect();
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        let mut metadata = Vec::with_capacity(summary.metadata_indexes.len());
        for index in &summary.metadata_indexes {
            metadata.push(read_metadata(&path, &mut file, file_len, index)?);
        }
        Ok(Self {
            path,
            summary: Some(Arc::new(summary)),
            topics,
            metadata,
            truncation: None,
            file_order_is_time_order: true,
            file_len,
        })
    }

    fn from_scan(path: PathBuf, mut file: File, file_len: u64) -> Result<Self, RecordingError> {
        file.seek(SeekFrom::Start(0))
            .map_err(|e| RecordingError::io(&path, "seek", e))?;
        let mut records =
            LinearRecords::new(BufReader::with_capacity(1 << 16, file), file_len, false);
        let mut schemas: HashMap<u16, String> = HashMap::new();
        let mut channels: BTreeMap<u16, TopicInfo> = BTreeMap::new();
        let mut metadata = Vec::new();
        let mut truncation = None;
        let mut last_time = 0;
        let mut file_order_is_time_order = true;
        while let Some(item) = records.next_item() {
            match item {
                Ok(Item::Schema { id, name, .. }) => {
                    schemas.insert(id, name);
                }
                Ok(Item::Channel {
                    id,
                    schema_id,
                    topic,
                    message_encoding,
                }) => {
                    channels.entry(id).or_insert(TopicInfo {
                        name: topic,
                        message_encoding,
                        schema_name: schemas.get(&schema_id).cloned(),
                        message_count: 0,
                    });
                }
                Ok(Item::Message {
                    channel_id,
                    log_time,
                    ..
                }) => {
                    if let Some(topic) = channels.get_mut(&channel_id) {
                        topic.message_count += 1;
                    }
                    file_order_is_time_order &= log_time >= last_time;
                    last_time = last_time.max(log_time);
                }
                Ok(Item::Metadata { name, entries }) => metadata.push((name, entries)),
                Err(reason) => truncation = Some(Truncation { reason }),
            }
        }
        let mut topics: Vec<TopicInfo> = channels.into_values().collect();
        topics.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(Self {
            path,
            summary: None,
            topics,
            metadata,
            truncation,
            file_order_is_time_order,
            file_len,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `Some` when the file was cut short (no summary, last record incomplete or damaged):
    /// everything before that point is read, nothing after it.
    pub fn truncation(&self) -> Option<&Truncation> {
        self.truncation.as_ref()
    }

    /// Whether the file has its summary and indexes (it was finished).
    pub fn is_indexed(&self) -> bool {
        self.summary.is_some()
    }

    /// Every topic, sorted by name, with its message count.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// Messages on `topic` (0 for an absent topic).
    pub fn message_count(&self, topic: &str) -> u64 {
        self.topics
            .iter()
            .filter(|t| t.name == topic)
            .map(|t| t.message_count)
            .sum()
    }

    /// Every metadata record in file order, as (name, entries).
    pub fn metadata_records(&self) -> &[(String, BTreeMap<String, String>)] {
        &self.metadata
    }

    /// The first metadata record called `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, entries)| entries)
    }

    /// The messages in log-time order (ties in file order), only those of `topics` when
    /// given. Each item is a message or the error that ended the iteration.
    pub fn messages(&self, topics: Option<&[&str]>) -> Result<Messages, RecordingError> {
        let wanted: Option<BTreeSet<String>> =
            topics.map(|t| t.iter().map(|s| s.to_string()).collect());
        let file = File::open(&self.path).map_err(|e| RecordingError::io(&self.path, "open", e))?;
        let source = match &self.summary {
            // The index reader reads an include list that matches no channel as "all".
            Some(summary)
                if wanted.as_ref().is_some_and(|wanted| {
                    !summary.channels.values().any(|c| wanted.contains(&c.topic))
                }) =>
            {
                Source::Sorted(Vec::new().into_iter())
            }
            Some(summary) => {
                let mut options = IndexedReaderOptions::new()
                    .with_order(ReadOrder::LogTime)
                    .with_record_length_limit(record_length_limit(self.file_len));
                if let Some(wanted) = &wanted {
                    options = options.include_topics(wanted.iter().cloned());
                }
                let reader = IndexedReader::new_with_options(summary, options)
                    .map_err(|e| RecordingError::mcap(&self.path, e))?;
                let topics = summary
                    .channels
                    .iter()
                    .map(|(&id, c)| (id, Arc::from(c.topic.as_str())))
                    .collect();
                Source::Indexed {
                    file,
                    reader: Box::new(reader),
                    topics,
                    buffer: Vec::new(),
                }
            }
            None => {
                let mut linear = Linear {
                    records: LinearRecords::new(
                        BufReader::with_capacity(1 << 16, file),
                        self.file_len,
                        true,
                    ),
                    topics: HashMap::new(),
                    wanted,
                };
                if self.file_order_is_time_order {
                    Source::Linear(Box::new(linear))
                } else {
                    let mut all: Vec<RecordedMessage> =
                        std::iter::from_fn(|| linear.next_message()).collect();
                    // Stable: equal log times keep their file order.
                    all.sort_by_key(|m| m.log_time_ns);
                    Source::Sorted(all.into_iter())
                }
            }
        };
        Ok(Messages {
            path: self.path.clone(),
            source,
            failed: false,
        })
    }
}

/// Iterator over a recording's messages (see [`RecordingReader::messages`]).
pub struct Messages {
    path: PathBuf,
    source: Source,
    failed: bool,
}

enum Source {
    Indexed {
        file: File,
        reader: Box<IndexedReader>,
        topics: HashMap<u16, Arc<str>>,
        buffer: Vec<u8>,
    },
    Linear(Box<Linear>),
    Sorted(std::vec::IntoIter<RecordedMessage>),
}

struct Linear {
    records: LinearRecords<BufReader<File>>,
    topics: HashMap<u16, Arc<str>>,
    wanted: Option<BTreeSet<String>>,
}

impl Linear {
    /// The next wanted message; `None` at the end of what is readable (the scan at open
    /// already reported why the file ends).
    fn next_message(&mut self) -> Option<RecordedMessage> {
        loop {
            match self.records.next_item()?.ok()? {
                Item::Channel { id, topic, .. } => {
                    self.topics.entry(id).or_insert_with(|| Arc::from(topic));
                }
                Item::Message {
                    channel_id,
                    sequence,
                    log_time,
                    publish_time,
                    data,
                } => {
                    let Some(topic) = self.topics.get(&channel_id) else {
                        continue;
                    };
                    if self
                        .wanted
                        .as_ref()
                        .is_some_and(|w| !w.contains(topic.as_ref()))
                    {
                        continue;
                    }
                    return Some(RecordedMessage {
                        topic: Arc::clone(topic),
                        log_time_ns: log_time,
                        publish_time_ns: publish_time,
                        sequence,
                        data,
                    });
                }
                Item::Schema { .. } | Item::Metadata { .. } => {}
            }
        }
    }
}

impl Iterator for Messages {
    type Item = Result<RecordedMessage, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let path = &self.path;
        let result = match &mut self.source {
            Source::Linear(linear) => return linear.next_message().map(Ok),
            Source::Sorted(messages) => return messages.next().map(Ok),
            Source::Indexed {
                file,
                reader,
                topics,
                buffer,
            } => next_indexed(path, file, reader, topics, buffer),
        };
        if matches!(result, Some(Err(_))) {
            self.failed = true;
        }
        result
    }
}

fn next_indexed(
    path: &Path,
    file: &mut File,
    reader: &mut IndexedReader,
    topics: &HashMap<u16, Arc<str>>,
    buffer: &mut Vec<u8>,
) -> Option<Result<RecordedMessage, RecordingError>> {
    loop {
        let event = match reader.next_event()? {
            Ok(event) => event,
            Err(e) => return Some(Err(RecordingError::mcap(path, e))),
        };
        match event {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                buffer.resize(length, 0);
                let read = file
                    .seek(SeekFrom::Start(offset))
                    .and_then(|_| file.read_exact(buffer));
                if let Err(e) = read {
                    return Some(Err(RecordingError::io(path, "read", e)));
                }
                if let Err(e) = reader.insert_chunk_record_data(offset, buffer) {
                    return Some(Err(RecordingError::mcap(path, e)));
                }
            }
            IndexedReadEvent::Message { header, data } => {
                let Some(topic) = topics.get(&header.channel_id) else {
                    return Some(Err(RecordingError::mcap(
                        path,
                        mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
                    )));
                };
                return Some(Ok(RecordedMessage {
                    topic: Arc::clone(topic),
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    sequence: header.sequence,
                    data: data.to_vec(),
                }));
            }
        }
    }
}

/// The summary, or `None` when the file has no valid footer or summary.
fn read_summary(file: &mut File, size: u64) -> Option<mcap::Summary> {
    let options = SummaryReaderOptions::default()
        .with_file_size(size)
        .with_record_length_limit(record_length_limit(size));
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(need) => {
                let read = file.read(reader.insert(need)).ok()?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let position = file.seek(to).ok()?;
                reader.notify_seeked(position);
            }
        }
    }
    reader.finish()
}

fn read_metadata(
    path: &Path,
    file: &mut File,
    file_len: u64,
    index: &mcap::records::MetadataIndex,
) -> Result<(String, BTreeMap<String, String>), RecordingError> {
    // The index covers the whole record: opcode (1 byte), length (8), then the body.
    const PREFIX: usize = 9;
    let inside_file = index
        .offset
        .checked_add(index.length)
        .is_some_and(|end| end <= file_len);
    let length = usize::try_from(index.length)
        .ok()
        .filter(|&l| l > PREFIX && inside_file)
        .ok_or_else(|| RecordingError::mcap(path, mcap::McapError::BadIndex))?;
    let mut bytes = vec![0u8; length];
    file.seek(SeekFrom::Start(index.offset))
        .and_then(|_| file.read_exact(&mut bytes))
        .map_err(|e| RecordingError::io(path, "read", e))?;
    match mcap::parse_record(bytes[0], &bytes[PREFIX..]) {
        Ok(mcap::records::Record::Metadata(metadata)) => Ok((metadata.name, metadata.metadata)),
        Ok(_) => Err(RecordingError::mcap(path, mcap::McapError::BadIndex)),
        Err(e) => Err(RecordingError::mcap(path, e)),
    }
}
