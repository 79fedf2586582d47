//! Property tests of the paper's Eq. 2 and Eq. 3 and of forward kinematics, f64, on all three
//! shipped bodies, for random poses, displacements, sensor orientations and IMU weights.

use std::f64::consts::TAU;

use mocap_kinematics::{
    RotationChain, SegmentPose, Skeleton, forward_kinematics, joint_rotations_from_segments,
    place_segments, segment_orientations_from_joints,
};
use nalgebra::{Point3, Quaternion, UnitQuaternion};
use proptest::prelude::*;

type Rotation = UnitQuaternion<f64>;

const TOLERANCE_RAD: f64 = 1e-9;

/// A uniformly distributed rotation (Shoemake's method), from three uniform numbers.
fn rotation() -> impl Strategy<Value = Rotation> {
    (0.0..1.0f64, 0.0..TAU, 0.0..TAU).prop_map(|(u, a, b)| {
        let (r1, r2) = ((1.0 - u).sqrt(), u.sqrt());
        Rotation::new_normalize(Quaternion::new(
            r2 * b.cos(),
            r1 * a.sin(),
            r1 * a.cos(),
            r2 * b.sin(),
        ))
    })
}

fn skeleton() -> impl Strategy<Value = Skeleton> {
    prop_oneof![
        Just(Skeleton::default_13()),
        Just(Skeleton::default_13_2imu()),
        Just(Skeleton::default_15()),
    ]
}

/// Enough of everything for the largest body (15 segments, 26 IMUs), cut to size in tests.
#[derive(Debug, Clone)]
struct Case {
    skeleton: Skeleton,
    q_earth_root: Rotation,
    joints: Vec<Rotation>,
    displacements: Vec<Rotation>,
    sensors: Vec<Rotation>,
    weights: Vec<f64>,
    global: Rotation,
}

fn case() -> impl Strategy<Value = Case> {
    (
        skeleton(),
        rotation(),
        prop::collection::vec(rotation(), 14),
        prop::collection::vec(rotation(), 26),
        prop::collection::vec(rotation(), 26),
        prop::collection::vec(0.05..3.0f64, 26),
        rotation(),
    )
        .prop_map(
            |(
                skeleton,
                q_earth_root,
                mut joints,
                mut displacements,
                mut sensors,
                mut weights,
                global,
            )| {
                joints.truncate(skeleton.joint_count());
                displacements.truncate(skeleton.imu_count());
                sensors.truncate(skeleton.imu_count());
                weights.truncate(skeleton.imu_count());
                Case {
                    skeleton,
                    q_earth_root,
                    joints,
                    displacements,
                    sensors,
                    weights,
                    global,
                }
            },
        )
}

fn chain_with_weights(case: &Case) -> RotationChain {
    let mut chain = RotationChain::new(case.skeleton.clone());
    for (imu, &weight) in case.weights.iter().enumerate() {
        chain.set_imu_weight(imu, weight).unwrap();
    }
    chain
}

/// The sensor orientations a body in this pose produces when each sensor sits at its given
/// displacement: `q_earth_sensor = q_earth_segment · q_segment_sensor`.
fn sensors_of_pose(case: &Case) -> Vec<Option<Rotation>> {
    let skeleton = &case.skeleton;
    let mut q_earth_segment = vec![Rotation::identity(); skeleton.segment_count()];
    segment_orientations_from_joints(
        skeleton,
        &case.q_earth_root,
        &case.joints,
        &mut q_earth_segment,
    )
    .unwrap();
    skeleton
        .imu_slots()
        .map(|imu| Some(q_earth_segment[imu.segment] * case.displacements[imu.imu]))
        .collect()
}

fn eq2(
    case: &Case,
    q_earth_sensor: &[Option<Rotation>],
    q_segment_sensor: &[Rotation],
) -> Vec<Rotation> {
    let mut joints = vec![None; case.skeleton.joint_count()];
    chain_with_weights(case)
        .joint_rotations(q_earth_sensor, q_segment_sensor, &mut joints)
        .unwrap();
    joints
        .into_iter()
        .map(|q| q.expect("every reading is present"))
        .collect()
}

fn assert_rotations_close(got: &[Rotation], want: &[Rotation]) -> Result<(), TestCaseError> {
    prop_assert_eq!(got.len(), want.len());
    for (joint, (got, want)) in got.iter().zip(want).enumerate() {
        let error = got.angle_to(want);
        prop_assert!(error < TOLERANCE_RAD, "joint {joint}: {error:e} rad");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// With the true displacements, Eq. 2 is exact.
    #[test]
    fn eq2_with_true_displacements_is_exact(case in case()) {
        let q_earth_sensor = sensors_of_pose(&case);
        let joints = eq2(&case, &q_earth_sensor, &case.displacements);
        assert_rotations_close(&joints, &case.joints)?;
    }

    /// Eq. 3 followed by Eq. 2 returns the ground-truth joints, for any fused sensor
    /// orientations (here unrelated to the pose) and any root calibration.
    #[test]
    fn eq3_then_eq2_returns_the_ground_truth(case in case()) {
        let q_earth_sensor: Vec<_> = case.sensors.iter().copied().map(Some).collect();
        let calibrated = &case.displacements;
        let mut chain = chain_with_weights(&case);
        let mut labels = vec![None; case.skeleton.imu_count()];
        chain.displacement_labels(&case.joints, &q_earth_sensor, calibrated, &mut labels).unwrap();
        let labels: Vec<Rotation> = labels.into_iter().map(Option::unwrap).collect();
        // The head keeps its calibration values.
        for imu in case.skeleton.imu_range(case.skeleton.root()) {
            prop_assert_eq!(labels[imu], calibrated[imu]);
        }
        let joints = eq2(&case, &q_earth_sensor, &labels);
        assert_rotations_close(&joints, &case.joints)?;
    }

    /// Rotating every sensor by one global rotation (a different earth frame, or a turn of
    /// the whole body) leaves every joint rotation unchanged.
    #[test]
    fn joints_are_invariant_to_a_global_rotation(case in case()) {
        let q_earth_sensor: Vec<_> = case.sensors.iter().copied().map(Some).collect();
        let rotated: Vec<_> = case.sensors.iter().map(|q| Some(case.global * q)).collect();
        let joints = eq2(&case, &q_earth_sensor, &case.displacements);
        let joints_rotated = eq2(&case, &rotated, &case.displacements);
        assert_rotations_close(&joints_rotated, &joints)?;
    }

    /// Segment orientations from joints and joints from segment orientations are inverses.
    #[test]
    fn joints_and_segment_orientations_round_trip(case in case()) {
        let skeleton = &case.skeleton;
        let mut q_earth_segment = vec![Rotation::identity(); skeleton.segment_count()];
        segment_orientations_from_joints(skeleton, &case.q_earth_root, &case.joints, &mut q_earth_segment).unwrap();
        let mut joints = vec![Rotation::identity(); skeleton.joint_count()];
        joint_rotations_from_segments(skeleton, &q_earth_segment, &mut joints).unwrap();
        assert_rotations_close(&joints, &case.joints)?;
    }

    /// Forward kinematics keeps every bone's length, hangs each child at its attach point,
    /// and agrees with placing the segments from their orientations.
    #[test]
    fn forward_kinematics_is_rigid(case in case(), x in -2.0..2.0f64, y in -2.0..2.0f64) {
        let skeleton = &case.skeleton;
        let root_position = Point3::new(x, y, 1.4);
        let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
        forward_kinematics(skeleton, &case.q_earth_root, &root_position, &case.joints, &mut poses).unwrap();
        prop_assert!((poses[0].origin - root_position).norm() < 1e-12);
        for (segment, pose) in skeleton.segments().iter().zip(&poses) {
            prop_assert!(((pose.bone_end - pose.origin).norm() - segment.length()).abs() < 1e-12);
            if let Some(parent) = segment.parent() {
                let parent = &poses[parent];
                let attach_in_parent = parent.q_earth_segment.inverse() * (pose.origin - parent.origin);
                prop_assert!((attach_in_parent - segment.attach()).norm() < 1e-12);
            }
        }
        let q_earth_segment: Vec<_> = poses.iter().map(|p| p.q_earth_segment).collect();
        let mut placed = vec![SegmentPose::default(); skeleton.segment_count()];
        place_segments(skeleton, &root_position, &q_earth_segment, &mut placed).unwrap();
        for (a, b) in placed.iter().zip(&poses) {
            prop_assert!((a.bone_end - b.bone_end).norm() < 1e-12);
        }
        // A rigid motion of the whole body moves every point rigidly.
        let moved_root = case.global * case.q_earth_root;
        let mut moved = vec![SegmentPose::default(); skeleton.segment_count()];
        forward_kinematics(skeleton, &moved_root, &Point3::origin(), &case.joints, &mut moved).unwrap();
        for (a, b) in moved.iter().zip(&poses) {
            let expected = case.global * (b.bone_end - root_position);
            prop_assert!((a.bone_end.coords - expected).norm() < 1e-12);
        }
    }
}
