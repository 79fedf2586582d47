//! One service, four garments: four simulated garments stream at once over loopback UDP,
//! each is served by its own pipeline and gets its frames; junk sent under one garment's id
//! (malformed samples, a clock jump, replayed sequence numbers, noise) leaves the other
//! garments' frames exactly as they would have been without it — the recording, replayed
//! with that garment's datagrams left out, rebuilds them byte for byte.

use crate::api_support::start_baseline;
use crate::api_support::{get, loopback_config, metric, pace, temp_dir, trial};
use crate::recording_support::{check_mcap, python};

use std::collections::BTreeMap;

use mocap_kinematics::Skeleton;
use mocap_pipeline::{Baseline, Hub, JointFrame, Pipeline, PipelineSettings};
use mocap_protocol::{BatchHeader, Sample, Slot, SlotLimits, decode_unverified, encode_to_vec};
use mocap_recording::replay::ReplayInput;
use mocap_recording::{RecordingReader, topic};
use mocap_service::GarmentConfig;

const NOISY: u16 = 3;

/// Junk under garment `NOISY`'s id: valid framing, bad contents or bad stream.
fn junk(n: u32, original: &[u8]) -> Vec<Vec<u8>> {
    let header = BatchHeader {
        garment_id: NOISY,
        node_id: 1,
        sequence: n.wrapping_mul(7919),
        timestamp_us: u64::from(n) * 1_000_003,
        sample_period_us: 10_000,
    };
    let sample = |segment: u8, value: f32| Sample {
        slot: Slot { segment, imu: 0 },
        tick: 0,
        accelerometer: [value, -value, 9.8],
        gyroscope: [value; 3],
        magnetometer: [value * 40.0, 5.0, -41.0],
        temperature: 30.0,
        ir_proximity: None,
    };
    let mut replayed = original.to_vec();
    replayed[12..20].copy_from_slice(&(u64::from(n) * 7_777_777).to_le_bytes());
    let crc = crc32fast::hash(&replayed[..replayed.len() - 4]);
    let at = replayed.len() - 4;
    replayed[at..].copy_from_slice(&crc.to_le_bytes());
    vec![
        // A segment the skeleton does not have: malformed (`slot`) in its pipeline.
        encode_to_vec(&header, &[sample(200, 1.0)]).unwrap(),
        // Wild readings on a jumping clock with scattered sequence numbers.
        encode_to_vec(&header, &[sample(0, 300.0 * (n % 5) as f32)]).unwrap(),
        // The garment's own datagram again, with its timestamp moved.
        replayed,
        // Noise.
        vec![n as u8; 40 + (n % 30) as usize],
    ]
}

fn garment_of(bytes: &[u8]) -> Option<u16> {
    decode_unverified(bytes, &SlotLimits::UNRESTRICTED)
        .ok()
        .map(|v| v.header().garment_id)
}

#[test]
fn four_garments_stream_at_once_and_one_garments_junk_touches_no_other() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("garments");
    let recording = dir.join("four.mcap");
    let mut config = loopback_config(&dir);
    config.recording.path = Some(recording.clone());
    config.garments = (1..=4)
        .map(|id| GarmentConfig {
            id,
            key_hex: None,
            skeleton: None,
        })
        .collect();
    let (running, target, http) = start_baseline(config);

    let status = get(http, "/status").json();
    assert_eq!(status["state"], "no datagram yet", "{status}");
    assert_eq!(status["garments"].as_array().unwrap().len(), 4);
    assert_eq!(status["garments"][0]["state"], "not heard yet");

    let streams: Vec<_> = (1..=4u16)
        .map(|id| {
            let sim = trial(id, u64::from(id) + 20, 2.5);
            std::thread::spawn(move || {
                let mut n = 0u32;
                pace(sim, target, |bytes| {
                    n += 1;
                    let mut out = vec![bytes];
                    if id == NOISY && n.is_multiple_of(3) {
                        let more = junk(n, &out[0]);
                        out.extend(more);
                    }
                    out
                })
            })
        })
        .collect();
    // A garment nobody listed.
    let foreign = std::thread::spawn(move || pace(trial(9, 99, 0.5), target, |b| vec![b]).len());
    let sent: Vec<Vec<Vec<u8>>> = streams.into_iter().map(|s| s.join().unwrap()).collect();
    let foreign_sent = foreign.join().unwrap() as f64;
    // Once every garment has been silent for its sensor timeout and 2 s its frames pause,
    // so the scrape and the stop summary count the same frames.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    let metrics = loop {
        let metrics = get(http, "/metrics").body;
        let paused = (1..=4).all(|id| {
            metric(
                &metrics,
                &format!("mocapd_idle_pauses_total{{garment=\"{id}\"}}"),
            ) == Some(1.0)
        });
        if paused || std::time::Instant::now() > deadline {
            break metrics;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let status = get(http, "/status").json();
    let summary = running.stop();

    // Every datagram was counted, and the foreign garment's were told apart.
    let total: usize = sent.iter().map(Vec::len).sum();
    assert_eq!(
        metric(&metrics, "mocapd_datagrams_received_total"),
        Some(total as f64 + foreign_sent)
    );
    assert_eq!(
        metric(&metrics, "mocapd_datagrams_foreign_garment_total"),
        Some(foreign_sent)
    );
    assert!(summary.counters.malformed.get("slot").copied().unwrap_or(0) > 10);
    assert_eq!(status["garments"].as_array().unwrap().len(), 4);
    for id in 1..=4u16 {
        let counters = &summary.garments[&id];
        let label = format!("{{garment=\"{id}\"}}");
        assert_eq!(
            metric(&metrics, &format!("mocapd_frames_total{label}")),
            Some(counters.frames as f64)
        );
        // ~5.5 s of trial at 30 fps, each garment on its own.
        assert!(
            counters.frames > 150,
            "garment {id}: {} frames",
            counters.frames
        );
        assert_eq!(
            status["garments"][usize::from(id - 1)]["frames_paused"],
            true,
            "garment {id}: silent since its stream ended"
        );
        if id != NOISY {
            assert_eq!(counters.calibrations, 1, "garment {id}");
            assert_eq!(counters.clock_resets, 0, "garment {id}");
            assert_eq!(counters.malformed_total(), 0, "garment {id}");
            assert_eq!(
                counters.datagrams,
                sent[usize::from(id - 1)].len() as u64,
                "garment {id}: every datagram reached its own pipeline"
            );
            assert_eq!(status["garments"][usize::from(id - 1)]["calibrated"], true);
        }
    }
    assert!(
        summary.garments[&NOISY]
            .malformed
            .get("slot")
            .copied()
            .unwrap_or(0)
            > 10,
        "the junk did reach garment {NOISY}'s pipeline"
    );

    // Frames are logged after later datagrams were received, yet the file never goes back in
    // log time, as the independent Python reader sees it in file order, and no chunk
    // overlaps another (`mcap doctor` and `mcap info` complained of both before).
    if let Some(python) = python() {
        let streamed = check_mcap(&python, &recording, true);
        assert_eq!(streamed["error"], serde_json::Value::Null, "{streamed}");
        assert_eq!(streamed["log_time_ordered"], true);
        let seeking = check_mcap(&python, &recording, false);
        assert_eq!(seeking["overlapping_chunks"], 0, "{seeking}");
        assert_eq!(
            seeking["topics"]["/pose/joints"]["count"].as_u64(),
            Some(summary.garments.values().map(|c| c.frames).sum::<u64>())
        );
    }

    // The recording, replayed without garment 3's datagrams, rebuilds the other garments'
    // frames byte for byte: nothing of garment 3 entered them.
    let reader = RecordingReader::open(&recording).unwrap();
    let mut live: BTreeMap<u16, Vec<Vec<u8>>> = BTreeMap::new();
    let mut last_due = 0;
    for message in reader.messages(Some(&[topic::POSE_JOINTS.name])).unwrap() {
        let message = message.unwrap();
        let frame: JointFrame = serde_json::from_slice(&message.data).unwrap();
        live.entry(frame.garment).or_default().push(message.data);
        last_due = last_due.max(message.log_time_ns.max(message.publish_time_ns));
    }
    assert_eq!(live.keys().copied().collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    let input = ReplayInput::open(&recording).unwrap();
    let settings = input.settings.clone();
    let mut hub = Hub::new(move |id: u16| {
        let skeleton = Skeleton::default_13();
        let settings = PipelineSettings {
            garment_id: Some(id),
            ..settings.clone()
        };
        Pipeline::new(
            settings,
            skeleton.clone(),
            Box::new(Baseline::new(skeleton)),
        )
        .ok()
    });
    let mut out = Vec::new();
    let mut replayed: BTreeMap<u16, Vec<Vec<u8>>> = BTreeMap::new();
    let mut collect = |out: &mut Vec<(u16, mocap_pipeline::FrameOutput)>| {
        for (id, frame) in out.drain(..) {
            replayed
                .entry(id)
                .or_default()
                .push(frame.joints.to_json().into_bytes());
        }
    };
    for message in reader
        .messages(Some(&[topic::GARMENT_DATAGRAM.name]))
        .unwrap()
    {
        let message = message.unwrap();
        if garment_of(&message.data).is_none_or(|g| g == NOISY) {
            continue;
        }
        hub.push_verified(&message.data, message.publish_time_ns, &mut out);
        collect(&mut out);
    }
    hub.poll(last_due, &mut out);
    collect(&mut out);
    for id in [1, 2, 4] {
        assert_eq!(replayed[&id].len(), live[&id].len(), "garment {id}");
        assert!(
            replayed[&id] == live[&id],
            "garment {id}: frames untouched by garment {NOISY}"
        );
    }
    assert!(!replayed.contains_key(&NOISY));
    let _ = std::fs::remove_dir_all(&dir);
}
