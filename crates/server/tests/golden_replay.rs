//! Regression golden: replaying a committed recording must reproduce the committed digest
//! of its `/pose/joints` messages. Any change to decoding, clock mapping, fusion, the frame
//! clock, calibration or the baseline shows up here. Re-bless after an intended change:
//! `MOCAP_BLESS=1 cargo test -p mocap-server --test golden_replay`.

use mocap_server::estimator::Baseline;
use mocap_server::replay::{ReplayInput, replay_to_file};
use sha2::{Digest, Sha256};

#[test]
fn replaying_the_golden_recording_reproduces_its_joint_angles() {
    let recording = mocap_testdata::fixture("golden/boxing_4s.mcap");
    let digest_file = mocap_testdata::fixture("golden/pose_joints.sha256");
    let input = ReplayInput::open(&recording).expect("the golden recording opens");
    let mut hasher = Sha256::new();
    let mut frames = 0;
    let mut calibrated = 0;
    replay_to_file(
        &input,
        Box::new(Baseline::new(input.skeleton.clone())),
        None,
        false,
        |frame| {
            hasher.update(frame.joints.to_json().as_bytes());
            hasher.update(b"\n");
            frames += 1;
            calibrated += usize::from(frame.joints.calibrated);
        },
    )
    .expect("the golden recording replays");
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
