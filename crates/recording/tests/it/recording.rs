//! The MCAP recording layer: round trips through our reader and the independent Python
//! `mcap` package, the queue's drop accounting, the timed flush, `.partial` handling.

use crate::recording_support;

use std::collections::BTreeMap;
use std::time::Duration;

use mocap_recording::{
    Record, RecordingError, RecordingReader, RecordingWriter, WriterOptions, partial_path, topic,
};
use recording_support::{check_mcap, payload_digest, python, scratch_dir};

/// A JSON diagnostics payload numbered `i`.
fn diagnostics(i: u64) -> Vec<u8> {
    format!(
        r#"{{"time_ns":{},"counters":{{"datagrams":{i}}}}}"#,
        1000 + i
    )
    .into_bytes()
}

/// Datagram-like binary payloads of varying length, including every byte value.
fn datagram(i: u64) -> Vec<u8> {
    (0..(32 + i % 200))
        .map(|k| (k * 7 + i * 13) as u8)
        .collect()
}

/// Write `n` datagrams (every 4 ms) and `n / 8` diagnostics, interleaved in time order.
fn write_mixed(writer: &RecordingWriter, n: u64) -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
    let (mut datagrams, mut diags) = (Vec::new(), Vec::new());
    for i in 0..n {
        let bytes = datagram(i);
        writer
            .write(Record::new(
                &topic::GARMENT_DATAGRAM,
                1_000_000 + i * 4_000_000,
                bytes.clone(),
            ))
            .unwrap();
        datagrams.push(bytes);
        if i % 8 == 7 {
            let payload = diagnostics(i);
            writer
                .write(Record::new(
                    &topic::DIAGNOSTICS,
                    1_000_000 + i * 4_000_000 + 1,
                    payload.clone(),
                ))
                .unwrap();
            diags.push(payload);
        }
    }
    (datagrams, diags)
}

#[test]
fn round_trip_through_our_reader() {
    let dir = scratch_dir("round-trip");
    let path = dir.join("trip.mcap");
    let writer = RecordingWriter::create(&path, WriterOptions::offline()).unwrap();
    writer
        .write_metadata(
            "trial",
            BTreeMap::from([("spec".to_string(), "{\"seed\":3}".to_string())]),
        )
        .unwrap();
    let (datagrams, diags) = write_mixed(&writer, 5000);
    writer
        .write_metadata(
            "calibration",
            BTreeMap::from([("json".to_string(), "[]".to_string())]),
        )
        .unwrap();
    let summary = writer.finish().unwrap();
    assert_eq!(summary.messages_per_topic["/garment/datagram"], 5000);
    assert_eq!(summary.messages_per_topic["/diagnostics"], 625);
    assert_eq!(summary.metadata_records, 2);
    assert_eq!(summary.dropped, 0);
    assert_eq!(summary.bytes, std::fs::metadata(&path).unwrap().len());

    let reader = RecordingReader::open(&path).unwrap();
    assert!(reader.truncation().is_none());
    assert!(reader.is_indexed());
    let topics: Vec<(&str, &str, Option<&str>, u64)> = reader
        .topics()
        .iter()
        .map(|t| {
            (
                t.name.as_str(),
                t.message_encoding.as_str(),
                t.schema_name.as_deref(),
                t.message_count,
            )
        })
        .collect();
    assert_eq!(
        topics,
        [
            ("/diagnostics", "json", Some("mocapd.Diagnostics"), 625),
            ("/garment/datagram", "mocapd.garment.v1", None, 5000),
        ]
    );
    assert_eq!(reader.metadata("trial").unwrap()["spec"], "{\"seed\":3}");
    assert_eq!(reader.metadata_records().len(), 2);

    let all: Vec<_> = reader.messages(None).unwrap().map(Result::unwrap).collect();
    assert_eq!(all.len(), 5625);
    assert!(all.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    let read_datagrams: Vec<Vec<u8>> = reader
        .messages(Some(&["/garment/datagram"]))
        .unwrap()
        .map(|m| m.unwrap().data)
        .collect();
    assert_eq!(read_datagrams, datagrams);
    let read_diags: Vec<Vec<u8>> = reader
        .messages(Some(&["/diagnostics"]))
        .unwrap()
        .map(|m| m.unwrap().data)
        .collect();
    assert_eq!(read_diags, diags);
    // A topic the file does not have gives nothing, not everything (the index reader's
    // include list matching no channel means "all" to it).
    assert_eq!(
        reader.messages(Some(&["/truth/joints"])).unwrap().count(),
        0
    );
    // Sequence numbers count per channel from 1.
    let sequences: Vec<u32> = all
        .iter()
        .filter(|m| &*m.topic == "/diagnostics")
        .map(|m| m.sequence)
        .collect();
    assert_eq!(sequences, (1..=625).collect::<Vec<u32>>());
}

#[test]
fn log_times_never_go_backwards_even_when_records_come_out_of_order() {
    let dir = scratch_dir("out-of-order");
    let path = dir.join("shuffled.mcap");
    let options = WriterOptions {
        chunk_size: 4096, // many chunks: none may overlap another in time
        ..WriterOptions::offline()
    };
    let writer = RecordingWriter::create(&path, options).unwrap();
    // Times 0, 999, 1, 998, …, as when a frame is logged at a time some datagrams have passed.
    let times: Vec<u64> = (0..1000)
        .map(|i| if i % 2 == 0 { i / 2 } else { 999 - i / 2 })
        .collect();
    for &t in &times {
        writer
            .write(Record::new(
                &topic::GARMENT_DATAGRAM,
                t,
                t.to_le_bytes().to_vec(),
            ))
            .unwrap();
    }
    writer.finish().unwrap();
    let reader = RecordingReader::open(&path).unwrap();
    let read: Vec<(u64, u64)> = reader
        .messages(None)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            // Its own time is kept as the publish time.
            assert_eq!(m.data, m.publish_time_ns.to_le_bytes());
            (m.log_time_ns, m.publish_time_ns)
        })
        .collect();
    // Written order is kept, each logged at the latest time so far.
    let running_max: Vec<u64> = times
        .iter()
        .scan(0, |latest, &t| {
            *latest = t.max(*latest);
            Some(*latest)
        })
        .collect();
    assert_eq!(read.iter().map(|m| m.1).collect::<Vec<_>>(), times);
    assert_eq!(read.iter().map(|m| m.0).collect::<Vec<_>>(), running_max);
    if let Some(python) = python() {
        let streamed = check_mcap(&python, &path, true);
        assert_eq!(streamed["log_time_ordered"], true, "{streamed}");
        let seeking = check_mcap(&python, &path, false);
        assert_eq!(seeking["overlapping_chunks"], 0, "{seeking}");
    }
}

#[test]
fn the_python_mcap_package_reads_what_we_wrote() {
    let Some(python) = python() else { return };
    let dir = scratch_dir("python-reads");
    let path = dir.join("for-python.mcap");
    let writer = RecordingWriter::create(&path, WriterOptions::offline()).unwrap();
    writer
        .write_metadata(
            "versions",
            BTreeMap::from([("mocapd".to_string(), "test".to_string())]),
        )
        .unwrap();
    let (datagrams, _) = write_mixed(&writer, 3000);
    let tf = br#"{"transforms":[]}"#.to_vec();
    writer
        .write(Record::new(&topic::TF, 50_000_000_000, tf))
        .unwrap();
    writer.finish().unwrap();

    let seen = check_mcap(&python, &path, false);
    let topics = &seen["topics"];
    assert_eq!(topics["/garment/datagram"]["count"], 3000);
    assert_eq!(
        topics["/garment/datagram"]["message_encoding"],
        "mocapd.garment.v1"
    );
    assert_eq!(
        topics["/garment/datagram"]["schema_name"],
        serde_json::Value::Null
    );
    assert_eq!(topics["/diagnostics"]["count"], 375);
    assert_eq!(topics["/diagnostics"]["schema_encoding"], "jsonschema");
    assert_eq!(topics["/tf"]["schema_name"], "foxglove.FrameTransforms");
    assert_eq!(seen["statistics"]["message_count"], 3376);
    assert_eq!(
        seen["first_json"]["/diagnostics"]["counters"]["datagrams"],
        7
    );
    assert_eq!(seen["metadata"]["versions"]["mocapd"], "test");
    assert_eq!(seen["log_time_ordered"], true);
    assert_eq!(
        seen["datagram_sha256"],
        payload_digest(datagrams.iter().map(Vec::as_slice))
    );
}

#[test]
fn try_write_drops_only_what_it_reports() {
    let dir = scratch_dir("drops");
    let path = dir.join("drops.mcap");
    let options = WriterOptions {
        queue_capacity: 2,
        ..WriterOptions::live()
    };
    let writer = RecordingWriter::create(&path, options).unwrap();
    let payload = vec![0xa5; 64 * 1024];
    let mut accepted = 0u64;
    for i in 0..4000u64 {
        accepted +=
            u64::from(writer.try_write(Record::new(&topic::GARMENT_DATAGRAM, i, payload.clone())));
    }
    let dropped = writer.dropped();
    assert_eq!(accepted + dropped, 4000);
    // 64 KiB records into a two-slot queue: the producer outruns zstd, so some drop.
    assert!(
        dropped > 0,
        "nothing dropped: the test no longer exercises the full queue"
    );
    let summary = writer.finish().unwrap();
    assert_eq!(summary.dropped, dropped);
    assert_eq!(summary.messages(), accepted);
    assert_eq!(
        RecordingReader::open(&path)
            .unwrap()
            .message_count("/garment/datagram"),
        accepted
    );
}

#[test]
fn an_open_recording_is_readable_up_to_the_last_timed_flush() {
    let dir = scratch_dir("timed-flush");
    let path = dir.join("open.mcap");
    let options = WriterOptions {
        flush_interval: Duration::from_millis(100),
        ..WriterOptions::live()
    };
    let writer = RecordingWriter::create(&path, options).unwrap();
    for i in 0..500u64 {
        writer
            .write(Record::new(&topic::GARMENT_DATAGRAM, i, datagram(i)))
            .unwrap();
    }
    std::thread::sleep(Duration::from_millis(400));
    let reader = RecordingReader::open(&path).unwrap();
    assert!(!reader.is_indexed());
    assert!(
        reader.truncation().is_some(),
        "an unfinished file has no end"
    );
    assert_eq!(reader.message_count("/garment/datagram"), 500);
    let times: Vec<u64> = reader
        .messages(None)
        .unwrap()
        .map(|m| m.unwrap().log_time_ns)
        .collect();
    assert_eq!(times, (0..500).collect::<Vec<u64>>());
    writer.finish().unwrap();
    assert!(RecordingReader::open(&path).unwrap().is_indexed());
}

#[test]
fn an_unfinished_file_another_tool_wrote_out_of_time_order_reads_in_time_order() {
    // mocapd's writer never goes back in log time; other writers (and mocapd before it had
    // that rule) may, and a file without its summary has no index to sort by.
    let dir = scratch_dir("foreign-out-of-order");
    let path = dir.join("foreign.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut mcap = mcap::WriteOptions::new()
        .chunk_size(Some(2048))
        .create(file)
        .unwrap();
    let channel = mcap
        .add_channel(0, "/garment/datagram", "mocap-datagram", &BTreeMap::new())
        .unwrap();
    let times: Vec<u64> = (0..600).map(|i| (i * 7919) % 600).collect();
    for (sequence, &t) in times.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: sequence as u32,
            log_time: t,
            publish_time: t,
        };
        mcap.write_to_known_channel(&header, &t.to_le_bytes())
            .unwrap();
    }
    mcap.finish().unwrap();
    drop(mcap);
    // Cut the summary off, as a crash would.
    let full = std::fs::read(&path).unwrap();
    std::fs::write(&path, &full[..full.len() * 3 / 4]).unwrap();
    let reader = RecordingReader::open(&path).unwrap();
    assert!(!reader.is_indexed());
    let read: Vec<u64> = reader
        .messages(None)
        .unwrap()
        .map(|m| m.unwrap().log_time_ns)
        .collect();
    assert!(read.len() > 300, "{} messages survived the cut", read.len());
    assert!(read.is_sorted(), "streamed in log-time order");
}

#[test]
fn an_offline_recording_appears_only_when_finished() {
    let dir = scratch_dir("partial");
    let path = dir.join("offline.mcap");
    let writer = RecordingWriter::create(&path, WriterOptions::offline()).unwrap();
    writer
        .write(Record::new(&topic::GARMENT_DATAGRAM, 1, vec![1, 2, 3]))
        .unwrap();
    assert!(!path.exists());
    assert!(partial_path(&path).exists());
    writer.finish().unwrap();
    assert!(path.exists());
    assert!(!partial_path(&path).exists());

    // Dropped without finish: nothing under either name.
    let abandoned = dir.join("abandoned.mcap");
    let writer = RecordingWriter::create(&abandoned, WriterOptions::offline()).unwrap();
    writer
        .write(Record::new(&topic::GARMENT_DATAGRAM, 1, vec![1]))
        .unwrap();
    drop(writer);
    assert!(!abandoned.exists() && !partial_path(&abandoned).exists());

    // Discarded: the same, for a live (direct) file too.
    let discarded = dir.join("discarded.mcap");
    let writer = RecordingWriter::create(&discarded, WriterOptions::live()).unwrap();
    writer
        .write(Record::new(&topic::GARMENT_DATAGRAM, 1, vec![1]))
        .unwrap();
    writer.discard().unwrap();
    assert!(!discarded.exists());

    // A live file dropped without finish is still finished as well as it can be.
    let live = dir.join("live.mcap");
    let writer = RecordingWriter::create(&live, WriterOptions::live()).unwrap();
    writer
        .write(Record::new(&topic::GARMENT_DATAGRAM, 1, vec![1]))
        .unwrap();
    drop(writer);
    let reader = RecordingReader::open(&live).unwrap();
    assert!(reader.is_indexed() && reader.message_count("/garment/datagram") == 1);
}

#[test]
fn errors_name_the_file_in_one_line() {
    let dir = scratch_dir("errors");
    let missing = dir.join("missing.mcap");
    let error = RecordingReader::open(&missing).err().unwrap();
    assert!(matches!(error, RecordingError::Io { .. }));
    let text = error.to_string();
    assert!(
        text.contains("missing.mcap") && !text.contains('\n'),
        "{text}"
    );

    let not_mcap = dir.join("not.mcap");
    std::fs::write(&not_mcap, b"MOCP this is a datagram, not an MCAP file").unwrap();
    let error = RecordingReader::open(&not_mcap).err().unwrap();
    assert!(matches!(error, RecordingError::NotMcap { .. }), "{error}");

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(
        RecordingReader::open(&empty),
        Err(RecordingError::NotMcap { .. })
    ));

    let no_dir = dir.join("no/such/folder/x.mcap");
    let error = RecordingWriter::create(&no_dir, WriterOptions::live())
        .err()
        .unwrap();
    assert!(error.to_string().contains("create"), "{error}");

    let bad = WriterOptions {
        queue_capacity: 0,
        ..WriterOptions::live()
    };
    assert!(matches!(
        RecordingWriter::create(dir.join("q.mcap"), bad),
        Err(RecordingError::Setting {
            field: "queue_capacity",
            ..
        })
    ));
}

#[test]
fn a_header_only_file_cut_anywhere_is_read_without_panic() {
    // Every prefix of a small finished file opens: complete, truncated, or not MCAP.
    let dir = scratch_dir("prefixes");
    let path = dir.join("whole.mcap");
    let writer = RecordingWriter::create(&path, WriterOptions::offline()).unwrap();
    writer
        .write_metadata(
            "trial",
            BTreeMap::from([("k".to_string(), "v".to_string())]),
        )
        .unwrap();
    for i in 0..20u64 {
        writer
            .write(Record::new(&topic::GARMENT_DATAGRAM, i, datagram(i)))
            .unwrap();
    }
    writer.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    let mut previous_count = 0;
    for len in 0..bytes.len() {
        std::fs::write(&cut, &bytes[..len]).unwrap();
        match RecordingReader::open(&cut) {
            Ok(reader) => {
                let count = reader.message_count("/garment/datagram");
                assert_eq!(reader.messages(None).unwrap().count() as u64, count);
                assert!(
                    count >= previous_count,
                    "a longer prefix lost messages at {len}"
                );
                previous_count = count;
            }
            Err(RecordingError::NotMcap { .. }) => assert!(len < 8),
            Err(other) => panic!("prefix of {len} bytes: {other}"),
        }
    }
    assert_eq!(previous_count, 20);
}

#[test]
fn a_record_claiming_gigabytes_is_an_error_not_an_allocation() {
    // Found by the recording_reader fuzz target: a 29 kB cut of the golden live recording
    // whose record length field says 10 GB; the reader once allocated that much. Now the
    // scan stops there, reports why, and everything before it stays readable.
    let path = mocap_testdata::workspace_root()
        .join("crates/recording/tests/fixtures/fuzz/record_length_10gb.mcap");
    let reader = RecordingReader::open(&path).unwrap();
    assert!(!reader.is_indexed());
    let reason = &reader.truncation().expect("the scan stops early").reason;
    assert!(reason.contains("exceeds limit"), "{reason}");
    assert!(!reader.metadata_records().is_empty(), "{reason}");
    let streamed = reader.messages(None).unwrap().count();
    assert!(streamed < 1000, "{streamed}");
    // Replay refuses it in one line (its recorded config is cut short too).
    let error = mocap_recording::replay::ReplayInput::open(&path)
        .err()
        .expect("not a replayable recording")
        .to_string();
    assert_eq!(error.lines().count(), 1, "{error}");
}

#[test]
fn records_a_reader_does_not_use_are_not_parsed() {
    // Found by the recording_reader fuzz target: after three metadata records, an attachment
    // index whose name claims 2.4 GB, which the mcap crate reserves before reading it; then
    // a corrupt record. The scan now skips records it has no use for, reads on past the
    // attachment index, and stops at the corrupt record (opcode 0x16) with its reason.
    let path = mocap_testdata::workspace_root()
        .join("crates/recording/tests/fixtures/fuzz/attachment_index_4gb_string.mcap");
    let reader = RecordingReader::open(&path).unwrap();
    assert!(!reader.is_indexed());
    assert_eq!(reader.metadata_records().len(), 3);
    let reason = &reader.truncation().expect("the scan stops early").reason;
    assert!(
        reason.contains("opcode 16") && reason.contains("exceeds limit"),
        "{reason}"
    );
    assert_eq!(reader.messages(None).unwrap().count(), 0);
}

#[test]
fn a_recording_whose_clock_jumps_by_hours_replays_in_bounded_frames() {
    // Found by the recording_reader fuzz target: a mutation of the simulated seed recording
    // with one good datagram and, 3.9 hours of hub time later, a malformed one. Replay once
    // built every frame due up to the second (416 545 of them, 2.3 GB) before writing any.
    // The garment falls silent after its one reading, so its frames now pause once its
    // sensors have timed out (250 ms) and 2 s more passed, as they would live.
    let path = mocap_testdata::workspace_root()
        .join("crates/recording/tests/fixtures/fuzz/clock_jump_of_hours.mcap");
    let input = mocap_recording::replay::ReplayInput::open(&path).unwrap();
    let skeleton = input.skeleton.clone();
    let summary = mocap_recording::replay::replay_to_file(
        &input,
        move || Box::new(mocap_pipeline::Baseline::new(skeleton.clone())),
        None,
        false,
        |_| {},
    )
    .unwrap();
    assert!(summary.recorded_s > 3600.0, "{}", summary.recorded_s);
    assert_eq!(summary.datagrams, 2);
    assert_eq!(summary.counters.malformed.get("magic"), Some(&1));
    assert_eq!(summary.counters.idle_pauses, 1, "{:?}", summary.counters);
    // 2.25 s of frames at 30 fps after the reading, then none.
    assert!((66..=70).contains(&summary.frames), "{}", summary.frames);
}
