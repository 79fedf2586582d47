//! What one pipeline frame becomes in a recording: `/pose/joints` (the deterministic joint
//! record), `/fusion/orientation` (every IMU's fused orientation at the frame time) and
//! `/tf` (the estimated skeleton for Foxglove). The live service and replay share this, so
//! their recordings have the same shape.

use mocap_kinematics::{Calibration, SegmentPose, Skeleton, forward_kinematics, to_wxyz};
use nalgebra::{Point3, UnitQuaternion};
use serde::Serialize;

use mocap_pipeline::FrameOutput;

use crate::tf::FrameTransforms;
use crate::{Record, topic};

/// Height at which the estimated skeleton's root (the neck base) is drawn, m: the service
/// estimates joint angles, not where the wearer stands.
const DISPLAY_ROOT_HEIGHT_M: f64 = 1.45;

#[derive(Serialize)]
struct SensorOrientation<'a> {
    imu: usize,
    segment: &'a str,
    q_earth_sensor: Option<[f64; 4]>,
}

#[derive(Serialize)]
struct SensorOrientations<'a> {
    frame: u64,
    time_ns: u64,
    sensors: Vec<SensorOrientation<'a>>,
}

/// The records of one frame, logged when it was due (or at the file's latest log time, if
/// that is later); publish time is the frame's own time, which the messages also carry.
/// `poses` is the frame's [`estimated_pose`], if it has one (its `/tf`).
pub fn frame_records(
    frame: &FrameOutput,
    skeleton: &Skeleton,
    poses: Option<&[SegmentPose]>,
) -> Vec<Record> {
    let time_ns = frame.joints.time_ns;
    let stamp = |topic, data: Vec<u8>| Record {
        publish_time_ns: time_ns,
        ..Record::new(topic, frame.due_ns, data)
    };
    let sensors = SensorOrientations {
        frame: frame.joints.frame,
        time_ns,
        sensors: skeleton
            .imu_slots()
            .zip(&frame.sensors)
            .map(|(slot, s)| SensorOrientation {
                imu: slot.imu,
                segment: skeleton.segments()[slot.segment].name(),
                q_earth_sensor: s.map(|s| to_wxyz(&s.q_earth_sensor)),
            })
            .collect(),
    };
    let mut records = vec![
        stamp(&topic::POSE_JOINTS, frame.joints.to_json().into_bytes()),
        stamp(
            &topic::FUSION_ORIENTATION,
            serde_json::to_vec(&sensors).expect("serialisable"),
        ),
    ];
    if let Some(poses) = poses {
        records.push(stamp(&topic::TF, tf_message(time_ns, skeleton, poses)));
    }
    records
}

/// The frame-name prefix of the estimated skeleton's segments in `/tf`.
pub const ESTIMATE_TF_PREFIX: &str = "estimate";

/// Whether a `/tf` payload is the estimated skeleton's (from [`tf_message`]) rather than
/// another one on the same topic (the simulator's truth).
pub fn is_estimate_tf(payload: &[u8]) -> bool {
    // A replay asks this of every recorded `/tf` message (about 4 kB of JSON each, 60 per
    // second): memchr's SIMD search, where comparing every window took a twentieth of a
    // `replay --out`'s profile.
    let needle = format!("\"{ESTIMATE_TF_PREFIX}/");
    memchr::memmem::find(payload, needle.as_bytes()).is_some()
}

/// The `/tf` message of an estimated skeleton (`poses` in segment order, from
/// [`estimated_pose`]): its segments as frames `estimate/<segment>` under `world`. The live
/// Foxglove output sends these same bytes.
pub fn tf_message(time_ns: u64, skeleton: &Skeleton, poses: &[SegmentPose]) -> Vec<u8> {
    let q: Vec<UnitQuaternion<f64>> = poses.iter().map(|p| p.q_earth_segment).collect();
    let origins: Vec<Point3<f64>> = poses.iter().map(|p| p.origin).collect();
    FrameTransforms::skeleton(time_ns, "world", ESTIMATE_TF_PREFIX, skeleton, &q, &origins)
        .to_json()
}

/// The estimated skeleton: the head's orientation from its sensor and calibration, the
/// rest from the estimated joint rotations, the root drawn at a fixed height; `None` when
/// the head or any joint is missing. What `/tf` records and the outputs draw.
pub fn estimated_pose(
    frame: &FrameOutput,
    skeleton: &Skeleton,
    calibration: &Calibration,
) -> Option<Vec<SegmentPose>> {
    let root_imu = skeleton.imu_index(skeleton.root(), 0)?;
    let head = frame.sensors.get(root_imu).copied().flatten()?;
    let q_earth_root = head.q_earth_sensor * calibration.q_segment_sensor.get(root_imu)?.inverse();
    let joints: Option<Vec<UnitQuaternion<f64>>> = frame
        .joints
        .joints
        .iter()
        .map(|j| j.q.and_then(|q| mocap_kinematics::from_wxyz(q).ok()))
        .collect();
    let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
    let root = Point3::new(0.0, 0.0, DISPLAY_ROOT_HEIGHT_M);
    forward_kinematics(skeleton, &q_earth_root, &root, &joints?, &mut poses).ok()?;
    Some(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_kinematics::rest_pose;

    /// The estimated skeleton's `/tf` is told apart from another skeleton's on the same
    /// topic (the simulator's truth, prefixed `truth`), whose frames merely mention it.
    #[test]
    fn the_estimated_skeleton_is_told_from_another_on_tf() {
        let skeleton = Skeleton::default_13();
        let poses = rest_pose(&skeleton);
        assert!(is_estimate_tf(&tf_message(7, &skeleton, &poses)));
        let q: Vec<UnitQuaternion<f64>> = poses.iter().map(|p| p.q_earth_segment).collect();
        let origins: Vec<Point3<f64>> = poses.iter().map(|p| p.origin).collect();
        let truth = FrameTransforms::skeleton(7, "world", "truth", &skeleton, &q, &origins);
        assert!(!is_estimate_tf(&truth.to_json()));
        let other = FrameTransforms::skeleton(7, "estimate", "truth", &skeleton, &q, &origins);
        assert!(!is_estimate_tf(&other.to_json()), "a parent named estimate");
        assert!(!is_estimate_tf(b""));
    }
}
