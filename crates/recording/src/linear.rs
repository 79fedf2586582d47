//! Streaming, record-by-record reading of an MCAP file from its start, for files without a
//! usable summary (a crashed recording) — the way `mcap recover` and the Python
//! `NonSeekingReader` read them.

use std::collections::BTreeMap;
use std::io::Read;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// The records of the data section that a recording reader needs, owned.
#[derive(Debug)]
pub(crate) enum Item {
    Schema {
        id: u16,
        name: String,
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
    },
    Message {
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        /// Empty when the stream was told not to keep payloads.
        data: Vec<u8>,
    },
    Metadata {
        name: String,
        entries: BTreeMap<String, String>,
    },
}

/// The longest record (or decompressed chunk) a reader accepts in a file of `file_len`
/// bytes: 64 times the file, at least 64 MiB, at most 4 GiB. A corrupt length field then
/// becomes an error instead of a request for gigabytes (found by the `recording_reader` fuzz
/// target: a 29 kB file asked for 10 GB); mocapd's own chunks are about 1 MiB decompressed.
pub(crate) fn record_length_limit(file_len: u64) -> usize {
    const FLOOR: u64 = 64 << 20;
    const CEILING: u64 = 4 << 30;
    let limit = file_len.saturating_mul(64).clamp(FLOOR, CEILING);
    usize::try_from(limit).unwrap_or(usize::MAX)
}

/// Data-section records of an MCAP byte stream, chunks decompressed on the way.
pub(crate) struct LinearRecords<R> {
    source: R,
    reader: LinearReader,
    keep_data: bool,
    done: bool,
}

impl<R: Read> LinearRecords<R> {
    /// Read `source`, a file of `file_len` bytes.
    pub(crate) fn new(source: R, file_len: u64, keep_data: bool) -> Self {
        // The end magic of a complete file is checked; a truncated one ends in an error,
        // which is how the caller learns where the readable part ends.
        let options = LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(record_length_limit(file_len));
        Self {
            source,
            reader: LinearReader::new_with_options(options),
            keep_data,
            done: false,
        }
    }

    /// The next item; `None` at the data end (or the end of the file), `Some(Err)` where the
    /// file stops being readable (and then `None`).
    pub(crate) fn next_item(&mut self) -> Option<Result<Item, String>> {
        if self.done {
            return None;
        }
        let item = self.next_inner();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }

    fn next_inner(&mut self) -> Option<Result<Item, String>> {
        loop {
            let event = match self.reader.next_event()? {
                Ok(event) => event,
                Err(error) => return Some(Err(error.to_string())),
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let buffer = self.reader.insert(need);
                    match self.source.read(buffer) {
                        Ok(read) => self.reader.notify_read(read),
                        Err(error) => return Some(Err(format!("read error: {error}"))),
                    }
                }
                LinearReadEvent::Record { opcode, data } => {
                    // Only the records a recording reader uses are parsed: parsing costs,
                    // and the mcap crate reserves a string's declared length before it reads
                    // it (up to 4 GiB of address space for a corrupt one).
                    use mcap::records::op;
                    let wanted = [op::SCHEMA, op::CHANNEL, op::MESSAGE, op::METADATA];
                    if opcode == op::DATA_END {
                        // The summary repeats what the data section said: stop at its start.
                        return None;
                    }
                    if !wanted.contains(&opcode) {
                        continue;
                    }
                    let record = match mcap::parse_record(opcode, data) {
                        Ok(record) => record,
                        Err(error) => return Some(Err(error.to_string())),
                    };
                    let item = match record {
                        Record::Schema { header, .. } => Item::Schema {
                            id: header.id,
                            name: header.name,
                        },
                        Record::Channel(channel) => Item::Channel {
                            id: channel.id,
                            schema_id: channel.schema_id,
                            topic: channel.topic,
                            message_encoding: channel.message_encoding,
                        },
                        Record::Message { header, data } => Item::Message {
                            channel_id: header.channel_id,
                            sequence: header.sequence,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            data: if self.keep_data {
                                data.into_owned()
                            } else {
                                Vec::new()
                            },
                        },
                        Record::Metadata(metadata) => Item::Metadata {
                            name: metadata.name,
                            entries: metadata.metadata,
                        },
                        _ => continue,
                    };
                    return Some(Ok(item));
                }
            }
        }
    }
}
