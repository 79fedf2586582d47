//! `mocapd export bvh` through the binary: a simulated trial's truth and its replayed
//! estimates come back from the BVH (read by `mocap-bvh`) as the recorded joint angles to
//! 0.01°; bad input is one line and a non-zero exit.

use crate::cli_support::{mocapd, mocapd_ok};
use std::path::Path;

use crate::bvh_support::{joint_angles_via_mocap_bvh, largest_difference_deg};
use crate::recording_support::{payloads, scratch_dir};
use mocap_bvh::Bvh;
use mocap_kinematics::{Skeleton, from_wxyz};
use mocap_pipeline::JointFrame;
use mocap_recording::topic;
use mocap_recording::truth::TruthJoints;
use nalgebra::UnitQuaternion;

fn export(input: &Path, out: &Path, source: &str) -> Bvh {
    let printed = mocapd_ok(&[
        "export",
        "bvh",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--source",
        source,
    ]);
    assert!(printed.starts_with("wrote "), "{printed}");
    Bvh::parse(&std::fs::read_to_string(out).unwrap()).unwrap()
}

#[test]
fn a_trials_truth_and_its_replayed_estimates_come_back_from_the_bvh() {
    let dir = scratch_dir("export-bvh");
    let trial = dir.join("trial.mcap");
    mocapd_ok(&[
        "simulate",
        "--out",
        trial.to_str().unwrap(),
        "--motion",
        "boxing",
        "--seconds",
        "3",
        "--seed",
        "5",
    ]);
    let skeleton = Skeleton::default_13();

    let truth: Vec<Vec<UnitQuaternion<f64>>> = payloads(&trial, topic::TRUTH_JOINTS.name)
        .iter()
        .map(|data| {
            let frame: TruthJoints = serde_json::from_slice(data).unwrap();
            frame
                .joints
                .iter()
                .map(|j| from_wxyz(j.q_parent_child).unwrap())
                .collect()
        })
        .collect();
    let bvh = export(&trial, &dir.join("truth.bvh"), "truth");
    let (geodesic, euler) =
        largest_difference_deg(&joint_angles_via_mocap_bvh(&bvh, &skeleton), &truth);
    println!(
        "truth: {} frames, largest geodesic {geodesic:.2e}°, Euler {euler:.2e}°",
        truth.len()
    );
    assert!(geodesic < 0.01 && euler < 0.01, "{geodesic}° / {euler}°");

    // The estimates: replay adds /pose/joints; invalid joints (before calibration) hold.
    let replayed = dir.join("replayed.mcap");
    mocapd_ok(&[
        "replay",
        trial.to_str().unwrap(),
        "--out",
        replayed.to_str().unwrap(),
    ]);
    let mut held = vec![UnitQuaternion::identity(); skeleton.joint_count()];
    let mut invalid = 0;
    let estimates: Vec<Vec<UnitQuaternion<f64>>> = payloads(&replayed, topic::POSE_JOINTS.name)
        .iter()
        .map(|data| {
            let frame: JointFrame = serde_json::from_slice(data).unwrap();
            for (held, joint) in held.iter_mut().zip(&frame.joints) {
                match joint.q {
                    Some(q) if joint.valid => *held = from_wxyz(q).unwrap(),
                    _ => invalid += 1,
                }
            }
            held.clone()
        })
        .collect();
    assert!(invalid > 0, "the frames before calibration are invalid");
    let bvh = export(&replayed, &dir.join("estimate.bvh"), "estimate");
    let (geodesic, euler) =
        largest_difference_deg(&joint_angles_via_mocap_bvh(&bvh, &skeleton), &estimates);
    println!(
        "estimate: {} frames ({invalid} invalid joint values held), largest geodesic {geodesic:.2e}°, Euler {euler:.2e}°",
        estimates.len()
    );
    assert!(geodesic < 0.01 && euler < 0.01, "{geodesic}° / {euler}°");

    // A simulated recording has no estimates: one line, exit status 1.
    let output = mocapd(&[
        "export",
        "bvh",
        trial.to_str().unwrap(),
        "--out",
        dir.join("none.bvh").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("mocapd: error: ") && stderr.contains("no /pose/joints messages"),
        "{stderr}"
    );
    assert!(!dir.join("none.bvh").exists());
}

#[test]
fn a_missing_recording_or_a_bad_source_is_one_line() {
    let dir = scratch_dir("export-bvh-bad");
    let missing = dir.join("missing.mcap");
    let out = dir.join("out.bvh");
    let output = mocapd(&[
        "export",
        "bvh",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("mocapd: error: ") && stderr.contains("missing.mcap"),
        "{stderr}"
    );

    let output = mocapd(&[
        "export",
        "bvh",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--source",
        "guess",
    ]);
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8(output.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("expected estimate or truth"), "{stderr}");
    assert!(!out.exists());
}
