//! A live run with a learned estimator replays byte for byte although replay batches the
//! network (256 frames held, answered in chunks on two threads, `mocap_pipeline::replay_batch`) and the live
//! run answered each frame as it came: `mocapd demo` records over real UDP, `mocapd replay
//! --out` writes the replay, and every `/pose/joints` and `/tf` payload is the live one.
//! It does although tract's port probe, which picks the kernels' width, is told the other
//! answer in the replay than in the live run (`TRACT_AVX512_FMA_UNITS`): the replay plans
//! with the width the recording says the live run planned with.

use std::path::Path;

use crate::api_support::temp_dir;
use crate::cli_support::{mocapd_ok_with, mocapd_with};
use crate::recording_support::payloads;
use mocap_recording::frame_records::is_estimate_tf;
use mocap_recording::replay::ReplayInput;
use mocap_recording::topic;

#[test]
fn a_live_learned_run_replays_byte_for_byte_with_batched_networks() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("replay-learned");
    let models = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models");
    // On an AVX-512 VNNI core the probe's answer decides the width: one port, narrower
    // kernels; two, the 512-bit ones. Each run is told the other answer for its replay.
    for (estimator, live_ports, replay_ports) in [("e2e", "1", "2"), ("hybrid", "2", "1")] {
        let (live_env, replay_env) = (
            [("TRACT_AVX512_FMA_UNITS", live_ports)],
            [("TRACT_AVX512_FMA_UNITS", replay_ports)],
        );
        let live = dir.join(format!("{estimator}.mcap"));
        let replayed = dir.join(format!("{estimator}_replay.mcap"));
        let live_arg = live.to_str().unwrap();
        mocapd_ok_with(
            &live_env,
            &[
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
            ],
        );
        let recorded = ReplayInput::open(&live).unwrap().tract_512_bit_kernels;
        if avx512_vnni() {
            assert_eq!(recorded, Some(live_ports == "2"), "{estimator}");
        } else {
            assert!(recorded.is_some(), "{estimator}: the width is recorded");
        }
        let replay_arg = replayed.to_str().unwrap();
        mocapd_ok_with(
            &replay_env,
            &["replay", live_arg, "--models", models, "--out", replay_arg],
        );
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
        let replayed_frames = payloads(&replayed, topic::POSE_JOINTS.name);
        if let Some(at) = first_difference(&frames, &replayed_frames) {
            let show = |f: Option<&Vec<u8>>| {
                f.map_or("none".into(), |f| String::from_utf8_lossy(f).into_owned())
            };
            panic!(
                "{estimator} frames: {} live, {} replayed, first differing at {at} (kept in {}):\nlive   {}\nreplay {}",
                frames.len(),
                replayed_frames.len(),
                dir.display(),
                show(frames.get(at)),
                show(replayed_frames.get(at)),
            );
        }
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
            mocapd_ok_with(
                &replay_env,
                &[
                    "replay", live_arg, "--models", models, "--out", again_arg, "--jobs", jobs,
                ],
            );
            assert!(
                std::fs::read(&again).unwrap() == std::fs::read(&replayed).unwrap(),
                "{estimator}: --jobs {jobs} wrote another file"
            );
        }
    }
    // A width the replay cannot plan with (the user took the 512-bit kernels out) is one
    // note where a network runs, and the replay goes on.
    let hybrid = dir.join("hybrid.mcap");
    let recorded_zmm = ReplayInput::open(&hybrid)
        .unwrap()
        .tract_512_bit_kernels
        .unwrap();
    for estimator in ["hybrid", "baseline"] {
        let output = mocapd_with(
            &[("TRACT_CPU_ISA", "-avx512f")],
            &[
                "replay",
                hybrid.to_str().unwrap(),
                "--models",
                models,
                "--estimator",
                estimator,
            ],
        );
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(output.status.success(), "{stderr}");
        let noted = stderr.contains("kernel width cannot be used (tract's 512-bit");
        assert_eq!(
            noted,
            recorded_zmm && estimator == "hybrid",
            "{estimator}: {stderr}"
        );
    }
}

/// Index of the first payload that differs (or is missing from one side).
fn first_difference(a: &[Vec<u8>], b: &[Vec<u8>]) -> Option<usize> {
    (0..a.len().max(b.len())).find(|&i| a.get(i) != b.get(i))
}

/// Whether tract's port probe runs on this core (an AVX-512 VNNI core).
fn avx512_vnni() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vnni");
    #[cfg(not(target_arch = "x86_64"))]
    return false;
}
