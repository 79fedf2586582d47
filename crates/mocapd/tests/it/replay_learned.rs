//! A live run with a learned estimator replays byte for byte although replay batches the
//! network (256 frames held, answered in chunks on two threads, `mocap_pipeline::replay_batch`) and the live
//! run answered each frame as it came: `mocapd demo` records over real UDP, `mocapd replay
//! --out` writes the replay, and every `/pose/joints` and `/tf` payload is the live one.

use std::path::Path;

use crate::api_support::temp_dir;
use crate::cli_support::mocapd_ok;
use crate::recording_support::payloads;
use mocap_recording::frame_records::is_estimate_tf;
use mocap_recording::topic;

#[test]
fn a_live_learned_run_replays_byte_for_byte_with_batched_networks() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("replay-learned");
    let models = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models");
    for estimator in ["e2e", "hybrid"] {
        let live = dir.join(format!("{estimator}.mcap"));
        let replayed = dir.join(format!("{estimator}_replay.mcap"));
        let live_arg = live.to_str().unwrap();
        mocapd_ok(&[
            "demo",
            "--seconds",
            "4",
            "--no-table",
            "--estimator",
            estimator,
            "--models",
            models,
            "--out",
            live_arg,
        ]);
        let replay_arg = replayed.to_str().unwrap();
        mocapd_ok(&["replay", live_arg, "--models", models, "--out", replay_arg]);
        let frames = payloads(&live, topic::POSE_JOINTS.name);
        assert!(frames.len() > 150, "{estimator}: {} frames", frames.len());
        // The network answered (the demo's loose garment): the comparison covers it.
        let answered = frames
            .iter()
            .filter(|f| {
                let frame: serde_json::Value = serde_json::from_slice(f).unwrap();
                frame["estimator"] == estimator
                    && frame["joints"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|j| j["valid"] == true && j.get("fallback").is_none())
            })
            .count();
        assert!(
            answered > 100,
            "{estimator}: {answered} frames answered by the network"
        );
        assert!(
            frames == payloads(&replayed, topic::POSE_JOINTS.name),
            "{estimator} frames"
        );
        // /tf holds the estimated skeleton and the simulator's truth, copied from the input;
        // each in its order (the two may interleave differently after the last datagram).
        let split = |path: &Path| -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
            payloads(path, topic::TF.name)
                .into_iter()
                .partition(|p| is_estimate_tf(p))
        };
        let (live_estimate, live_truth) = split(&live);
        let (replay_estimate, replay_truth) = split(&replayed);
        assert!(
            live_estimate.len() > 100,
            "{estimator}: {}",
            live_estimate.len()
        );
        assert_eq!(live_estimate.len(), replay_estimate.len(), "{estimator}");
        assert!(
            live_estimate == replay_estimate,
            "{estimator} estimated /tf"
        );
        assert!(live_truth == replay_truth, "{estimator} truth /tf");
        // One thread and three replay the same file as one per core.
        for jobs in ["1", "3"] {
            let again = dir.join(format!("{estimator}_replay_{jobs}.mcap"));
            let again_arg = again.to_str().unwrap();
            mocapd_ok(&[
                "replay", live_arg, "--models", models, "--out", again_arg, "--jobs", jobs,
            ]);
            assert!(
                std::fs::read(&again).unwrap() == std::fs::read(&replayed).unwrap(),
                "{estimator}: --jobs {jobs} wrote another file"
            );
        }
    }
}
