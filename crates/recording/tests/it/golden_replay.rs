//! Regression goldens. Replaying the committed simulated recording must reproduce the
//! committed digest of its `/pose/joints` messages: any change to decoding, clock mapping,
//! fusion, the frame clock, calibration or the baseline shows up here (re-bless after an
//! intended change: `MOCAP_BLESS=1 cargo test -p mocap-recording --test it golden_replay`).
//! Replaying the committed live recording (made by the service, with its versioned settings
//! record) must reproduce the frames the live run emitted, byte for byte — also after its
//! configuration's keys are renamed, and from the configuration alone, as recordings made
//! before the settings record existed are read (tests/fixtures/golden/README.md).

use std::collections::BTreeMap;

use crate::recording_support::{payloads, replay_with_baseline};

const POSE_JOINTS: &str = mocap_recording::topic::POSE_JOINTS.name;
use mocap_recording::replay::ReplayInput;
use sha2::{Digest, Sha256};

#[test]
fn replaying_the_golden_recording_reproduces_its_joint_angles() {
    let recording = mocap_testdata::fixture("golden/boxing_4s.mcap");
    let digest_file = mocap_testdata::fixture("golden/pose_joints.sha256");
    let input = ReplayInput::open(&recording).expect("the golden recording opens");
    assert!(
        input.estimator.is_none(),
        "a simulated recording names no estimator"
    );
    let frames = replay_with_baseline(&input);
    let mut hasher = Sha256::new();
    for frame in &frames {
        hasher.update(frame);
        hasher.update(b"\n");
    }
    let calibrated = frames
        .iter()
        .filter(|f| {
            serde_json::from_slice::<mocap_pipeline::JointFrame>(f)
                .expect("a joint frame")
                .calibrated
        })
        .count();
    let frames = frames.len();
    // The recording is 4.5 s long and calibrates in its T-pose.
    assert!((120..=136).contains(&frames), "{frames} frames");
    assert!(calibrated > 40, "{calibrated} calibrated frames");
    let digest: String = hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if std::env::var("MOCAP_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&digest_file, format!("{digest}\n")).expect("the digest can be written");
        eprintln!("blessed {} = {digest}", digest_file.display());
        return;
    }
    let expected = std::fs::read_to_string(&digest_file).expect("the committed digest exists");
    assert_eq!(
        digest,
        expected.trim(),
        "the pipeline's output changed; if intended, re-bless with MOCAP_BLESS=1 (see tests/fixtures/golden/README.md)"
    );
}

/// Replays `path` with the settings it records (its estimator is the baseline); its
/// `/pose/joints`.
fn replayed_pose_joints(path: &std::path::Path) -> Vec<Vec<u8>> {
    let input = ReplayInput::open(path).expect("the recording opens");
    let recorded = input
        .estimator
        .clone()
        .expect("a live recording names its estimator");
    assert_eq!(recorded.kind, mocap_pipeline::EstimatorKind::Baseline);
    replay_with_baseline(&input)
}

/// A copy of `source` at `target` with its metadata passed through `edit` (name → entries;
/// `None` drops the record); every message is copied with its times.
fn copy_with_metadata(
    source: &std::path::Path,
    target: &std::path::Path,
    edit: impl Fn(&str, &BTreeMap<String, String>) -> Option<BTreeMap<String, String>>,
    added: &[(&str, &str, &str)],
) {
    use mocap_recording::{Record, RecordingReader, RecordingWriter, WriterOptions, topic};
    let reader = RecordingReader::open(source).unwrap();
    let writer = RecordingWriter::create(target, WriterOptions::offline()).unwrap();
    for (name, entries) in reader.metadata_records() {
        if let Some(entries) = edit(name, entries) {
            writer.write_metadata(name.clone(), entries).unwrap();
        }
    }
    for (name, key, value) in added {
        let entries = BTreeMap::from([(key.to_string(), value.to_string())]);
        writer.write_metadata(name.to_string(), entries).unwrap();
    }
    for message in reader.messages(None).unwrap() {
        let message = message.unwrap();
        let topic = topic::topic_by_name(&message.topic).expect("a mocapd topic");
        writer
            .write(Record {
                publish_time_ns: message.publish_time_ns,
                ..Record::new(topic, message.log_time_ns, message.data)
            })
            .unwrap();
    }
    writer.finish().unwrap();
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("golden-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const LIVE_GOLDEN: &str = "golden/live_boxing.mcap";

#[test]
fn a_live_recording_replays_to_the_frames_the_live_run_emitted() {
    let recording = mocap_testdata::fixture(LIVE_GOLDEN);
    let recorded = payloads(&recording, POSE_JOINTS);
    assert!(recorded.len() > 100, "{} frames recorded", recorded.len());
    let replayed = replayed_pose_joints(&recording);
    assert_eq!(replayed.len(), recorded.len());
    assert!(replayed == recorded, "the replay differs from the live run");
    // The live run used Madgwick fusion, not the default robust mode: the record is read.
    let input = ReplayInput::open(&recording).unwrap();
    assert!(
        input.settings.fusion.robust.is_none(),
        "the recorded settings are used"
    );
}

#[test]
fn a_renamed_configuration_key_does_not_stop_an_old_recording_replaying() {
    // A later release renames `[pipeline] jitter_delay_ms` and drops `[http]`: the recorded
    // configuration would no longer parse as that release's config, and nothing changes.
    let dir = scratch("renamed");
    let renamed = dir.join("renamed.mcap");
    copy_with_metadata(
        &mocap_testdata::fixture(LIVE_GOLDEN),
        &renamed,
        |name, entries| {
            let mut entries = entries.clone();
            if name == mocap_recording::topic::metadata::CONFIG {
                let toml = entries.get_mut("toml").expect("the config is recorded");
                assert!(toml.contains("jitter_delay_ms"), "{toml}");
                *toml = toml
                    .replace("jitter_delay_ms", "frame_delay_ms")
                    .replace("[http]", "[api]");
            }
            Some(entries)
        },
        &[],
    );
    assert_eq!(
        replayed_pose_joints(&renamed),
        payloads(&mocap_testdata::fixture(LIVE_GOLDEN), POSE_JOINTS)
    );
}

#[test]
fn a_recording_made_before_the_settings_record_replays_from_its_configuration() {
    let dir = scratch("legacy");
    let legacy = dir.join("legacy.mcap");
    copy_with_metadata(
        &mocap_testdata::fixture(LIVE_GOLDEN),
        &legacy,
        |name, entries| {
            (name != mocap_recording::topic::metadata::PIPELINE_SETTINGS).then(|| entries.clone())
        },
        &[],
    );
    let input = ReplayInput::open(&legacy).unwrap();
    let live = ReplayInput::open(&mocap_testdata::fixture(LIVE_GOLDEN)).unwrap();
    assert_eq!(
        input.settings, live.settings,
        "the legacy reader reads the same settings"
    );
    assert_eq!(
        replayed_pose_joints(&legacy),
        payloads(&mocap_testdata::fixture(LIVE_GOLDEN), POSE_JOINTS)
    );
}

#[test]
fn a_batched_learned_replay_writes_the_same_file_as_one_frame_at_a_time() {
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let dir = scratch("batched");
    for (kind, file) in [
        ("e2e", "e2e_default_13_loose.onnx"),
        ("hybrid", "hybrid_default_13_loose.onnx"),
    ] {
        let bytes = std::fs::read(models.join(file)).unwrap();
        let mut written = Vec::new();
        // (frames per run, threads it is split over)
        let batchings = [
            (1, 1),
            (5, 1),
            (mocap_pipeline::REPLAY_BATCH, 1),
            (mocap_pipeline::REPLAY_BATCH, 3),
            (mocap_pipeline::SHARED_REPLAY_BATCH, 2),
        ];
        for (batch, lanes) in batchings {
            let mut input = ReplayInput::open(&mocap_testdata::fixture(LIVE_GOLDEN)).unwrap();
            input.batch = batch;
            input.lanes = lanes;
            let skeleton = input.skeleton.clone();
            let bytes = bytes.clone();
            let estimator = move || -> Box<dyn mocap_pipeline::Estimator> {
                let model = mocap_pipeline::ModelBytes {
                    name: file,
                    bytes: &bytes,
                };
                match kind {
                    "e2e" => {
                        Box::new(mocap_pipeline::EndToEnd::from_model(model, &skeleton).unwrap())
                    }
                    _ => Box::new(mocap_pipeline::Hybrid::from_model(model, &skeleton).unwrap()),
                }
            };
            let out = dir.join(format!("{kind}_{batch}_{lanes}.mcap"));
            let mut answered = 0;
            mocap_recording::replay::replay_to_file(&input, estimator, Some(&out), false, |f| {
                answered += f
                    .joints
                    .joints
                    .iter()
                    .filter(|j| j.valid && !j.fallback)
                    .count();
            })
            .unwrap();
            assert!(answered > 200, "{kind}: {answered} joints from the network");
            written.push(std::fs::read(&out).unwrap());
        }
        for (file, (batch, lanes)) in written.iter().zip(batchings).skip(1) {
            assert!(
                *file == written[0],
                "{kind}: batch {batch} over {lanes} threads wrote another file"
            );
        }
    }
}

#[test]
fn a_recording_says_which_kernel_width_its_live_run_planned_with() {
    use mocap_recording::topic::metadata::{INFERENCE, TRACT_512_BIT_KERNELS};
    let dir = scratch("kernels");
    let live = ReplayInput::open(&mocap_testdata::fixture(LIVE_GOLDEN)).unwrap();
    assert_eq!(
        live.tract_512_bit_kernels, None,
        "recorded before the width was"
    );
    let with = |value: &str| {
        let path = dir.join(format!("{value}.mcap"));
        copy_with_metadata(
            &mocap_testdata::fixture(LIVE_GOLDEN),
            &path,
            |_, entries| Some(entries.clone()),
            &[(INFERENCE, TRACT_512_BIT_KERNELS, value)],
        );
        ReplayInput::open(&path).map(|input| input.tract_512_bit_kernels)
    };
    assert_eq!(with("true").unwrap(), Some(true));
    assert_eq!(with("false").unwrap(), Some(false));
    let error = with("yes").unwrap_err().to_string();
    assert!(
        error.contains("tract_512_bit_kernels") && error.contains("\"yes\""),
        "{error}"
    );
}
