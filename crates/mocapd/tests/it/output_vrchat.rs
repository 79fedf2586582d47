//! The VRChat OSC trackers output, received by an independent decoder: python-osc listening
//! on loopback (tests/python/vmc_receiver.py) gets one bundle per frame with the head and
//! the eight trackers' `/tracking/trackers/…/position` and `/rotation` addresses; the
//! rotations, turned back from Unity Euler angles into our frame, give the joint angles that
//! were sent (lower back, hips, shoulders) to 0.01°, and the positions are the skeleton's
//! scaled to the configured height.

use std::sync::Arc;

use crate::bvh_support::python_with;
use crate::osc_support::OscReceiver;
use mocap_kinematics::{SegmentPose, Skeleton, forward_kinematics, from_euler_zyx_deg, rest_pose};
use mocap_pipeline::{JointAngle, JointFrame};
use mocap_service::vrchat::{Tracker, VrchatSink};
use mocap_service::{OutputFrame, OutputWorker};
use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

/// The trackers in the order configured (all eight), with the segment each one's rotation
/// follows on default_13 (no feet: the foot trackers ride the shanks), written out here
/// rather than taken from the sink.
const TRACKERS: [(Tracker, &str); 8] = [
    (Tracker::Hip, "pelvis"),
    (Tracker::Chest, "chest"),
    (Tracker::LeftFoot, "left_shank"),
    (Tracker::RightFoot, "right_shank"),
    (Tracker::LeftKnee, "left_thigh"),
    (Tracker::RightKnee, "right_thigh"),
    (Tracker::LeftElbow, "left_upper_arm"),
    (Tracker::RightElbow, "right_upper_arm"),
];

const USER_HEIGHT_M: f64 = 1.62;

/// Unity's `Quaternion.Euler(ex, ey, ez)` (degrees): Ry·Rx·Rz, as a rotation of Unity world
/// vectors (x right, y up, z forward).
fn unity_euler(e: [f64; 3]) -> UnitQuaternion<f64> {
    let [ex, ey, ez] = e.map(f64::to_radians);
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ey)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ex)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), ez)
}

/// A Unity world rotation back in ENU: the axis map swaps y and z (Unity y is up).
fn enu_from_unity(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let q = q.quaternion();
    UnitQuaternion::from_quaternion(Quaternion::new(q.w, -q.i, -q.k, -q.j))
}

fn pose(joints: usize, frame: usize) -> (UnitQuaternion<f64>, Vec<UnitQuaternion<f64>>) {
    let t = frame as f64 / 30.0;
    let root = from_euler_zyx_deg([120.0 * t.sin(), 20.0 * (0.7 * t).sin(), 10.0]);
    let joints = (0..joints)
        .map(|k| {
            let k = k as f64;
            from_euler_zyx_deg([
                60.0 * (2.1 * t + k).sin(),
                40.0 * (1.7 * t + 2.0 * k).sin(),
                55.0 * (1.3 * t + 0.5 * k).cos(),
            ])
        })
        .collect();
    (root, joints)
}

#[test]
fn python_osc_receives_the_trackers_in_vrchats_frame() {
    let Some(python) = python_with("pythonosc") else {
        return;
    };
    let frames = 30;
    let receiver = OscReceiver::start(&python, frames);
    let port = receiver.port;

    let skeleton = Arc::new(Skeleton::default_13());
    let trackers: Vec<Tracker> = TRACKERS.iter().map(|t| t.0).collect();
    let sink = VrchatSink::new(([127, 0, 0, 1], port).into(), trackers, USER_HEIGHT_M).unwrap();
    let worker = OutputWorker::spawn(Box::new(sink), 256).unwrap();
    let mut sent = Vec::new();
    for frame in 0..frames {
        let (root, q) = pose(skeleton.joint_count(), frame);
        let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
        forward_kinematics(
            &skeleton,
            &root,
            &Point3::new(0.0, 0.0, 1.45),
            &q,
            &mut poses,
        )
        .unwrap();
        let joints = JointFrame {
            frame: frame as u64,
            time_ns: frame as u64 * 1_000_000_000 / 30,
            garment: 1,
            estimator: "baseline".into(),
            calibrated: true,
            joints: skeleton
                .joints()
                .map(|j| JointAngle::new(j.name, Some(q[j.index]), false))
                .collect(),
        };
        worker.offer(&Arc::new(OutputFrame {
            joints,
            skeleton: Arc::clone(&skeleton),
            calibration: None,
            segments: Some(poses.clone()),
            emitted_ns: 0,
        }));
        sent.push((q, poses));
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    // A frame without an estimated skeleton (not calibrated yet) sends nothing.
    let bare = OutputFrame {
        joints: JointFrame {
            frame: 99,
            time_ns: 0,
            garment: 1,
            estimator: "baseline".into(),
            calibrated: false,
            joints: Vec::new(),
        },
        skeleton: Arc::clone(&skeleton),
        calibration: None,
        segments: None,
        emitted_ns: 0,
    };
    let mut direct =
        VrchatSink::new(([127, 0, 0, 1], port).into(), vec![Tracker::Hip], 1.7).unwrap();
    assert!(direct.bundle(&bare).is_none());
    let stats = worker.stop();
    assert_eq!((stats.dropped, stats.errors), (0, 0));

    let bundles: Vec<Vec<(String, Vec<f64>)>> = receiver.finish();
    assert_eq!(bundles.len(), frames);

    let rest = rest_pose(&skeleton);
    let (low, high) = rest
        .iter()
        .flat_map(|p| [p.origin.z, p.bone_end.z])
        .fold((f64::MAX, f64::MIN), |(l, h), z| (l.min(z), h.max(z)));
    let scale = USER_HEIGHT_M / (high - low);
    let segment = |name: &str| skeleton.segment_index(name).unwrap();
    let mut largest_deg: f64 = 0.0;
    for (bundle, (q, poses)) in bundles.iter().zip(&sent) {
        let mut names = vec!["head".to_string()];
        names.extend((1..=8).map(|n| n.to_string()));
        let expected: Vec<String> = names
            .iter()
            .flat_map(|n| {
                [
                    format!("/tracking/trackers/{n}/position"),
                    format!("/tracking/trackers/{n}/rotation"),
                ]
            })
            .collect();
        let addresses: Vec<&str> = bundle.iter().map(|(a, _)| a.as_str()).collect();
        assert_eq!(addresses, expected);
        assert!(bundle.iter().all(|(_, args)| args.len() == 3));
        let rotation = |n: usize| {
            let e = &bundle[2 * n + 1].1;
            enu_from_unity(&unity_euler([e[0], e[1], e[2]]))
        };
        let position = |n: usize| {
            let p = &bundle[2 * n].1;
            // Unity (x right, y up, z forward) back to ENU.
            Vector3::new(p[0], p[2], p[1])
        };
        // Every tracker turns as its segment does.
        for (n, (_, name)) in TRACKERS.iter().enumerate() {
            let got = rotation(n + 1);
            largest_deg = largest_deg.max(
                got.angle_to(&poses[segment(name)].q_earth_segment)
                    .to_degrees(),
            );
        }
        // Joint angles between trackers are the sent ones.
        let tracker = |name: &str| TRACKERS.iter().position(|t| t.1 == name).unwrap() + 1;
        let number = |t: Tracker| TRACKERS.iter().position(|x| x.0 == t).unwrap() + 1;
        for joint in skeleton.joints() {
            let (parent, child) = (
                skeleton.segments()[joint.parent].name(),
                skeleton.segments()[joint.child].name(),
            );
            if !TRACKERS.iter().any(|t| t.1 == parent) || !TRACKERS.iter().any(|t| t.1 == child) {
                continue;
            }
            let got = rotation(tracker(parent)).inverse() * rotation(tracker(child));
            largest_deg = largest_deg.max(got.angle_to(&q[joint.index]).to_degrees());
        }
        // The head at the head's origin, the knee at the knee, scaled to the user.
        let head = position(0);
        assert!((head - poses[segment("head")].origin.coords * scale).norm() < 1e-5);
        let knee = position(number(Tracker::LeftKnee));
        assert!((knee - poses[segment("left_shank")].origin.coords * scale).norm() < 1e-5);
        // The foot tracker at the ankle: the shank's length below the knee.
        let foot = position(number(Tracker::LeftFoot));
        let shank = &rest[segment("left_shank")];
        let length = (shank.bone_end - shank.origin).norm();
        assert!(((foot - knee).norm() - length * scale).abs() < 1e-5);
    }
    println!("VRChat via python-osc: {frames} bundles, largest rotation error {largest_deg:.2e}°");
    assert!(largest_deg < 0.01, "{largest_deg}°");
}

/// The live service sends the trackers once calibrated: a simulated garment streamed into
/// `Service` with `[output.vrchat]` set gives one OSC bundle per calibrated frame (the frame
/// loop estimates the skeleton for the outputs; without it nothing would be sent).
#[test]
fn the_live_service_sends_a_bundle_per_calibrated_frame() {
    use crate::api_support::{loopback_config, pace, start_baseline, temp_dir, trial};
    let _real_time = crate::api_support::real_time();
    let vrchat = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    vrchat
        .set_read_timeout(Some(std::time::Duration::from_millis(1500)))
        .unwrap();
    let dir = temp_dir("vrchat-live");
    let mut config = loopback_config(&dir);
    config.output.vrchat.target = Some(vrchat.local_addr().unwrap());
    let (running, target, _) = start_baseline(config);
    let stream = std::thread::spawn(move || pace(trial(1, 5, 2.5), target, |b| vec![b]));
    let mut bundles = 0;
    let mut buf = [0u8; 4096];
    // Until the stream has ended and nothing came for the read timeout.
    loop {
        match vrchat.recv(&mut buf) {
            Ok(n) => {
                assert!(buf[..n].starts_with(b"#bundle\0"), "an OSC bundle");
                bundles += 1;
            }
            Err(_) if stream.is_finished() => break,
            Err(_) => {}
        }
    }
    stream.join().unwrap();
    let summary = running.stop();
    let counters = &summary.garments[&1];
    let calibrated = counters.frames - counters.frames_uncalibrated;
    assert!(calibrated > 50, "{counters:?}");
    // About 2.8 s of the trial is calibrated (the rest of the calibrated frames come after
    // the stream, without sensors, so without a skeleton to send).
    assert!(
        bundles > 70 && bundles as u64 <= calibrated,
        "{bundles} bundles for {calibrated} calibrated frames"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
