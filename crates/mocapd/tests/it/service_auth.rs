//! Authenticated garments: with a key configured, a garment's datagrams must be the
//! protocol's authenticated variant with a valid tag and a new sequence number. A stream
//! made with the protocol's `Authenticator` is admitted and calibrates; forged datagrams
//! (another key), replays of genuine ones and plain ones are refused before decoding and
//! counted by reason; none of them is recorded, so the recording replays to the live
//! frames byte for byte.

use crate::api_support::start_baseline;
use crate::api_support::{authenticate, get, loopback_config, metric, pace, temp_dir, trial};

use crate::recording_support::payloads;
use mocap_pipeline::Baseline;
use mocap_protocol::Authenticator;
use mocap_recording::replay::{ReplayInput, replay_to_file};
use mocap_recording::{RecordingReader, topic};
use mocap_service::{GarmentConfig, Secret};

const KEY: &str = "8e1f0c3b5a7d9e2f4c6b8a0d1e3f5a7c9b2d4e6f8a1c3e5b7d9f0a2c4e6b8d0f";

#[test]
fn a_keyed_garment_is_admitted_only_with_valid_tags_and_new_sequence_numbers() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("auth");
    let recording = dir.join("auth.mcap");
    let mut config = loopback_config(&dir);
    config.recording.path = Some(recording.clone());
    config.garments = vec![GarmentConfig {
        id: 7,
        key_hex: Some(Secret::new(KEY)),
        skeleton: None,
    }];
    let (running, target, http) = start_baseline(config);

    let key = Authenticator::from_hex(KEY).unwrap();
    let forger = Authenticator::new(&[0x5a; 32]).unwrap();
    let (mut genuine, mut forged, mut replayed, mut plain) = (0u64, 0u64, 0u64, 0u64);
    let sim = trial(7, 31, 2.0);
    pace(sim, target, |bytes| {
        genuine += 1;
        let tagged = authenticate(&bytes, &key);
        let mut out = vec![tagged.clone()];
        match genuine % 10 {
            // The same datagram, resent at once: a replay.
            3 => {
                out.push(tagged);
                replayed += 1;
            }
            // Under another key, with a sequence number far ahead: a forgery, which must
            // not move the window (else the genuine ones after it would be refused).
            5 => {
                let mut header_moved = bytes.clone();
                header_moved[8..12].copy_from_slice(&(u32::MAX / 3).to_le_bytes());
                let crc = crc32fast::hash(&header_moved[..header_moved.len() - 4]);
                let at = header_moved.len() - 4;
                header_moved[at..].copy_from_slice(&crc.to_le_bytes());
                out.push(authenticate(&header_moved, &forger));
                forged += 1;
            }
            // The plain version: unauthenticated.
            7 => {
                out.push(bytes);
                plain += 1;
            }
            _ => {}
        }
        out
    });
    std::thread::sleep(std::time::Duration::from_millis(300));
    let metrics = get(http, "/metrics").body;
    let status = get(http, "/status").json();
    let summary = running.stop();
    let refused = |reason: &str| {
        metric(
            &metrics,
            &format!("mocapd_datagrams_refused_total{{garment=\"7\",reason=\"{reason}\"}}"),
        )
    };
    assert!(forged > 20 && replayed > 20 && plain > 20);
    assert_eq!(refused("bad_tag"), Some(forged as f64));
    assert_eq!(refused("replayed"), Some(replayed as f64));
    assert_eq!(refused("unauthenticated"), Some(plain as f64));
    assert_eq!(refused("too_old"), Some(0.0));
    assert_eq!(refused("no_key"), Some(0.0));
    assert_eq!(
        metric(
            &metrics,
            "mocapd_datagrams_malformed_total{reason=\"version\"}"
        ),
        Some(0.0)
    );
    let counters = &summary.garments[&7];
    assert_eq!(
        counters.datagrams, genuine,
        "every genuine datagram was admitted"
    );
    assert_eq!(counters.calibrations, 1);
    assert!(counters.frames > 120, "{} frames", counters.frames);
    assert_eq!(status["garments"][0]["authenticated"], true);
    assert_eq!(status["garments"][0]["calibrated"], true);

    // Only the admitted datagrams were recorded; the recording replays to the live frames.
    let reader = RecordingReader::open(&recording).unwrap();
    assert_eq!(reader.message_count(topic::GARMENT_DATAGRAM.name), genuine);
    let config = reader.metadata(topic::metadata::CONFIG).unwrap()["toml"].clone();
    assert!(
        !config.contains(KEY) && config.contains("<redacted>"),
        "{config}"
    );
    let live = payloads(&recording, topic::POSE_JOINTS.name);
    let out = dir.join("replayed.mcap");
    let input = ReplayInput::open(&recording).unwrap();
    let skeleton = input.skeleton.clone();
    replay_to_file(
        &input,
        move || Box::new(Baseline::new(skeleton.clone())),
        Some(&out),
        false,
        |_| {},
    )
    .unwrap();
    let replayed_frames = payloads(&out, topic::POSE_JOINTS.name);
    assert_eq!(replayed_frames.len(), live.len());
    assert!(replayed_frames == live, "the replay equals the live run");
    let _ = std::fs::remove_dir_all(&dir);
}
