//! The heading reset through the API (`POST /calibrate {"mode": "heading"}`): refused before
//! a calibration, done at the frame the answer names, counted, recorded as a
//! `/hub/request` with that frame — and the recording replays byte for byte, which it could
//! not if the request were left out.

use crate::api_support::start_baseline;
use crate::api_support::{get, loopback_config, metric, pace, request, temp_dir, trial};

use std::time::{Duration, Instant};

use crate::recording_support::replay_with_baseline;
use mocap_pipeline::Request;
use mocap_recording::replay::{HubRequestRecord, ReplayInput};
use mocap_recording::{RecordingReader, topic};
use serde_json::Value;

fn post_calibrate(http: std::net::SocketAddr, body: &str) -> (u16, Value) {
    let answer = request(http, "POST", "/calibrate", &[], body);
    (answer.code, answer.json())
}

/// Wait up to `within` for the first garment's status to satisfy `ready`.
fn wait_for(http: std::net::SocketAddr, within: Duration, ready: impl Fn(&Value) -> bool) {
    let start = Instant::now();
    loop {
        let status = get(http, "/status").json();
        if ready(&status["garments"][0]) {
            return;
        }
        assert!(start.elapsed() < within, "timed out: {status}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn a_heading_reset_is_recorded_at_its_frame_and_replays_byte_for_byte() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("heading");
    let recording = dir.join("heading.mcap");
    let mut config = loopback_config(&dir);
    config.recording.path = Some(recording.clone());
    let (running, target, http) = start_baseline(config);

    let (code, body) = post_calibrate(http, r#"{"mode": "sideways"}"#);
    assert_eq!(code, 400, "{body}");
    assert!(
        body["error"].as_str().unwrap().contains("heading"),
        "{body}"
    );

    let stream = std::thread::spawn(move || pace(trial(1, 31, 4.0), target, |b| vec![b]));
    wait_for(http, Duration::from_secs(5), |g| {
        g["frames"].as_u64() > Some(0)
    });
    let (code, body) = post_calibrate(http, r#"{"mode": "heading"}"#);
    assert_eq!(code, 409, "no calibration yet: {body}");
    assert_eq!(body["uncalibrated"], serde_json::json!([1]));
    let (code, body) = post_calibrate(http, r#"{"mode": "heading", "garment": 7}"#);
    assert_eq!(code, 404, "{body}");

    wait_for(http, Duration::from_secs(8), |g| g["calibrated"] == true);
    let (code, body) = post_calibrate(http, r#"{"mode": "heading", "garment": 1}"#);
    assert_eq!(code, 202, "{body}");
    assert_eq!(body["garments"], serde_json::json!([1]));
    let at_frame = body["frames"]["1"]
        .as_u64()
        .expect("the frame it takes effect at");
    wait_for(http, Duration::from_secs(2), |g| {
        g["counters"]["heading_resets"].as_u64() == Some(1)
    });
    let sent = stream.join().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let metrics = get(http, "/metrics").body;
    let summary = running.stop();

    let counters = &summary.garments[&1];
    assert_eq!(counters.datagrams, sent.len() as u64);
    assert_eq!(counters.heading_resets, 1);
    assert_eq!(counters.heading_resets_refused, 0);
    assert_eq!(
        metric(&metrics, "mocapd_heading_resets_total{garment=\"1\"}"),
        Some(1.0)
    );

    // The request is in the file with the frame the API named, and the reset's calibration
    // (same mounts, the new heading) beside the first one.
    let reader = RecordingReader::open(&recording).unwrap();
    let requests = ReplayInput::open(&recording).unwrap().requests().unwrap();
    assert_eq!(
        requests,
        vec![HubRequestRecord {
            garment: 1,
            request: Request::HeadingReset,
            frame: Some(at_frame),
        }]
    );
    let calibrations: Vec<mocap_kinematics::Calibration> = reader
        .metadata_records()
        .iter()
        .filter(|(name, _)| name == topic::metadata::CALIBRATION)
        .map(|(_, entries)| serde_json::from_str(&entries["json"]).unwrap())
        .collect();
    assert_eq!(calibrations.len(), 2, "the pose's and the heading reset's");
    assert_eq!(
        calibrations[0].q_segment_sensor,
        calibrations[1].q_segment_sensor
    );
    let live: Vec<Vec<u8>> = reader
        .messages(Some(&[topic::POSE_JOINTS.name]))
        .unwrap()
        .map(|m| m.unwrap().data)
        .collect();
    assert!(live.len() > 120, "{} frames", live.len());

    // Replayed, every frame comes back byte for byte, the reset's frame among them.
    let input = ReplayInput::open(&recording).unwrap();
    let replayed = replay_with_baseline(&input);
    assert_eq!(replayed.len(), live.len());
    assert!(replayed == live, "the replay differs from the live frames");

    // The control: the same datagrams without the request give other frames from the
    // reset's frame on (so the comparison above could fail), and the same ones before it.
    let without = dir.join("without.mcap");
    {
        let writer = mocap_recording::RecordingWriter::create(
            &without,
            mocap_recording::WriterOptions::offline(),
        )
        .unwrap();
        for (name, entries) in reader.metadata_records() {
            writer
                .write_metadata(name.clone(), entries.clone())
                .unwrap();
        }
        for message in reader.messages(None).unwrap() {
            let message = message.unwrap();
            if let Some(topic) = topic::topic_by_name(&message.topic)
                && topic.name != topic::HUB_REQUEST.name
            {
                writer
                    .write(mocap_recording::Record {
                        publish_time_ns: message.publish_time_ns,
                        ..mocap_recording::Record::new(topic, message.log_time_ns, message.data)
                    })
                    .unwrap();
            }
        }
        writer.finish().unwrap();
    }
    let control = replay_with_baseline(&ReplayInput::open(&without).unwrap());
    let frame_of = |json: &[u8]| {
        serde_json::from_slice::<Value>(json).unwrap()["frame"]
            .as_u64()
            .unwrap()
    };
    let split = live
        .iter()
        .position(|f| frame_of(f) == at_frame)
        .expect("the reset's frame was emitted");
    assert_eq!(control[..split], live[..split]);
    assert_ne!(control[split..], live[split..]);
    let _ = std::fs::remove_dir_all(&dir);
}
