//! The VMC output, received by an independent decoder: python-osc listening on loopback
//! (tests/python/vmc_receiver.py) gets one bundle per frame with the VMC addresses, the
//! Unity bone names, a clock at 30 fps, and rotations that, converted back from Unity's
//! frame and composed down the hips-rooted tree, are the sent joint angles to 0.01°.

use std::collections::HashMap;
use std::sync::Arc;

use crate::bvh_support::{largest_difference_deg, python_with};
use crate::osc_support::OscReceiver;
use mocap_kinematics::{Skeleton, from_euler_zyx_deg};
use mocap_pipeline::{JointAngle, JointFrame};
use mocap_service::vmc::VmcSink;
use mocap_service::{OutputFrame, OutputWorker};
use nalgebra::{Quaternion, UnitQuaternion};

/// Unity bone → our segment, and its parent bone in a humanoid rig (written out here, not
/// taken from the sink).
const BONES: [(&str, &str, Option<&str>); 13] = [
    ("Hips", "pelvis", None),
    ("Spine", "chest", Some("Hips")),
    ("Head", "head", Some("Spine")),
    ("LeftUpperArm", "left_upper_arm", Some("Spine")),
    ("LeftLowerArm", "left_forearm", Some("LeftUpperArm")),
    ("LeftHand", "left_hand", Some("LeftLowerArm")),
    ("RightUpperArm", "right_upper_arm", Some("Spine")),
    ("RightLowerArm", "right_forearm", Some("RightUpperArm")),
    ("RightHand", "right_hand", Some("RightLowerArm")),
    ("LeftUpperLeg", "left_thigh", Some("Hips")),
    ("LeftLowerLeg", "left_shank", Some("LeftUpperLeg")),
    ("RightUpperLeg", "right_thigh", Some("Hips")),
    ("RightLowerLeg", "right_shank", Some("RightUpperLeg")),
];

fn pose(joints: usize, frame: usize) -> Vec<UnitQuaternion<f64>> {
    let t = frame as f64 / 30.0;
    (0..joints)
        .map(|k| {
            let k = k as f64;
            from_euler_zyx_deg([
                75.0 * (2.1 * t + k).sin(),
                50.0 * (1.7 * t + 2.0 * k).sin(),
                65.0 * (1.3 * t + 0.5 * k).cos(),
            ])
        })
        .collect()
}

/// A Unity rotation `[x, y, z, w]` (left-handed: x right, y up, z forward) back in our
/// body frame (x forward, y left, z up): the axis map is `(x, y, z)_body ↦ (−y, z, x)`.
fn from_unity(x: f64, y: f64, z: f64, w: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(w, -z, x, -y))
}

#[test]
fn python_osc_receives_the_pose_in_unitys_frame() {
    let Some(python) = python_with("pythonosc") else {
        return;
    };
    let frames = 40;
    let receiver = OscReceiver::start(&python, frames);
    let port = receiver.port;

    let skeleton = Arc::new(Skeleton::default_13());
    let worker = OutputWorker::spawn(
        Box::new(VmcSink::new(([127, 0, 0, 1], port).into()).unwrap()),
        256,
    )
    .unwrap();
    let first = 30 * 1_700_000_000u64;
    let mut expected = Vec::new();
    let mut held = vec![UnitQuaternion::identity(); skeleton.joint_count()];
    for frame in 0..frames {
        let q = pose(skeleton.joint_count(), frame);
        // The left elbow (joint 3) is invalid for frames 10–14: it holds frame 9's.
        let valid = |k: usize| !(k == 3 && (10..15).contains(&frame));
        for (k, held) in held.iter_mut().enumerate() {
            if valid(k) {
                *held = q[k];
            }
        }
        expected.push(held.clone());
        let number = first + frame as u64;
        let joints = JointFrame {
            frame: number,
            time_ns: number / 30 * 1_000_000_000 + number % 30 * 1_000_000_000 / 30,
            garment: 1,
            estimator: "baseline".into(),
            calibrated: true,
            joints: skeleton
                .joints()
                .map(|j| JointAngle::new(j.name, valid(j.index).then_some(q[j.index]), false))
                .collect(),
        };
        worker.offer(&Arc::new(OutputFrame {
            joints,
            skeleton: Arc::clone(&skeleton),
            calibration: None,
            segments: None,
            emitted_ns: 0,
        }));
        // Paced like the frame loop, if faster: no socket buffer fills.
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let stats = worker.stop();
    assert_eq!(
        (stats.sent, stats.dropped, stats.errors),
        (frames as u64, 0, 0)
    );

    let bundles: Vec<Vec<(String, Vec<serde_json::Value>)>> = receiver.finish();
    assert_eq!(bundles.len(), frames);

    let mut got = Vec::new();
    let mut times = Vec::new();
    for bundle in &bundles {
        let addresses: Vec<&str> = bundle.iter().map(|(a, _)| a.as_str()).collect();
        assert_eq!(
            addresses[..3],
            ["/VMC/Ext/OK", "/VMC/Ext/T", "/VMC/Ext/Root/Pos"]
        );
        assert_eq!(bundle[0].1, [serde_json::json!(1)]);
        times.push(bundle[1].1[0].as_f64().unwrap());
        assert_eq!(bundle[2].1[0], "root");
        let mut local: HashMap<&str, UnitQuaternion<f64>> = HashMap::new();
        for (address, args) in &bundle[3..] {
            assert_eq!(address, "/VMC/Ext/Bone/Pos");
            assert_eq!(args.len(), 8);
            let f: Vec<f64> = args[1..].iter().map(|a| a.as_f64().unwrap()).collect();
            let name = args[0].as_str().unwrap();
            assert!(
                local
                    .insert(
                        BONES.iter().find(|b| b.0 == name).expect("a known bone").0,
                        from_unity(f[3], f[4], f[5], f[6]),
                    )
                    .is_none(),
                "{name} twice"
            );
        }
        let mut names: Vec<&str> = local.keys().copied().collect();
        names.sort_unstable();
        let mut wanted: Vec<&str> = BONES.iter().map(|b| b.0).collect();
        wanted.sort_unstable();
        assert_eq!(names, wanted);
        // Down the humanoid tree (parents listed first), then our head-rooted joints.
        let mut world: HashMap<&str, UnitQuaternion<f64>> = HashMap::new();
        for (bone, _, parent) in BONES {
            let parent = parent.map_or_else(UnitQuaternion::identity, |p| world[p]);
            world.insert(bone, parent * local[bone]);
        }
        let by_segment = |segment: &str| world[BONES.iter().find(|b| b.1 == segment).unwrap().0];
        got.push(
            skeleton
                .joints()
                .map(|j| {
                    let parent = skeleton.segments()[j.parent].name();
                    let child = skeleton.segments()[j.child].name();
                    by_segment(parent).inverse() * by_segment(child)
                })
                .collect::<Vec<_>>(),
        );
    }
    for pair in times.windows(2) {
        assert!((pair[1] - pair[0] - 1.0 / 30.0).abs() < 1e-5, "{times:?}");
    }
    assert_eq!(times[0], 0.0);
    let (geodesic, euler) = largest_difference_deg(&got, &expected);
    println!(
        "VMC via python-osc: {} bundles at {:.3} fps, largest geodesic {geodesic:.2e}°, Euler {euler:.2e}°",
        bundles.len(),
        (bundles.len() - 1) as f64 / (times[times.len() - 1] - times[0])
    );
    assert!(geodesic < 0.01 && euler < 0.01, "{geodesic}° / {euler}°");
}
