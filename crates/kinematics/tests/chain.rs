//! Eq. 2 and Eq. 3 with missing readings, IMU weights, and bad arguments.

use mocap_kinematics::{
    ChainError, LengthMismatch, RotationChain, Skeleton, from_euler_zyx_deg,
    segment_orientations_from_joints,
};
use nalgebra::UnitQuaternion;

type Rotation = UnitQuaternion<f64>;

struct Body {
    skeleton: Skeleton,
    joints: Vec<Rotation>,
    q_earth_segment: Vec<Rotation>,
    displacements: Vec<Rotation>,
}

/// A fixed pose with every joint bent, and sensors slipped away from their nominal mounts.
fn body(skeleton: Skeleton) -> Body {
    let joints: Vec<Rotation> = (0..skeleton.joint_count())
        .map(|k| from_euler_zyx_deg([5.0 * k as f64, 12.0 - k as f64, -30.0 + 4.0 * k as f64]))
        .collect();
    let mut q_earth_segment = vec![Rotation::identity(); skeleton.segment_count()];
    let q_earth_root = from_euler_zyx_deg([140.0, 10.0, -5.0]);
    segment_orientations_from_joints(&skeleton, &q_earth_root, &joints, &mut q_earth_segment)
        .unwrap();
    let displacements = skeleton
        .imu_slots()
        .map(|imu| imu.slot.q_segment_sensor * from_euler_zyx_deg([20.0, -10.0, imu.imu as f64]))
        .collect();
    Body {
        skeleton,
        joints,
        q_earth_segment,
        displacements,
    }
}

impl Body {
    fn sensors(&self) -> Vec<Option<Rotation>> {
        self.skeleton
            .imu_slots()
            .map(|imu| Some(self.q_earth_segment[imu.segment] * self.displacements[imu.imu]))
            .collect()
    }
}

fn index(skeleton: &Skeleton, segment: &str) -> usize {
    skeleton.segment_index(segment).unwrap()
}

impl Body {
    /// Eq. 2 on this body's sensors with one IMU's reading missing.
    fn eq2_missing(&self, segment: &str, index_in_segment: usize) -> (RotationChain, Frame) {
        let mut sensors = self.sensors();
        let segment = index(&self.skeleton, segment);
        sensors[self.skeleton.imu_index(segment, index_in_segment).unwrap()] = None;
        let mut chain = RotationChain::new(self.skeleton.clone());
        let mut joints = vec![None; self.skeleton.joint_count()];
        chain
            .joint_rotations(&sensors, &self.displacements, &mut joints)
            .unwrap();
        (chain, joints)
    }
}

type Frame = Vec<Option<Rotation>>;

#[test]
fn a_missing_reading_invalidates_exactly_the_joints_of_its_segment() {
    let body = body(Skeleton::default_13());
    let (chain, joints) = body.eq2_missing("left_forearm", 0);
    let forearm = index(&body.skeleton, "left_forearm");
    for joint in body.skeleton.joints() {
        let touches_forearm = joint.parent == forearm || joint.child == forearm;
        let name = joint.name;
        assert_eq!(joints[joint.index].is_none(), touches_forearm, "{name}");
        if let Some(q) = joints[joint.index] {
            assert!(q.angle_to(&body.joints[joint.index]) < 1e-12, "{name}");
        }
    }
    assert_eq!(chain.last_segment_orientations()[forearm], None);
}

#[test]
fn a_non_finite_reading_counts_as_missing() {
    let body = body(Skeleton::default_13_2imu());
    let mut sensors = body.sensors();
    let nan = Rotation::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let chest = index(&body.skeleton, "chest");
    let imu = body.skeleton.imu_index(chest, 0).unwrap();
    sensors[imu] = Some(nan);
    let mut chain = RotationChain::new(body.skeleton.clone());
    let mut joints = vec![None; body.skeleton.joint_count()];
    chain
        .joint_rotations(&sensors, &body.displacements, &mut joints)
        .unwrap();
    for (got, want) in joints.iter().zip(&body.joints) {
        assert!(got.unwrap().angle_to(want) < 1e-12);
    }
    let mut labels = vec![None; body.skeleton.imu_count()];
    chain
        .displacement_labels(&body.joints, &sensors, &body.displacements, &mut labels)
        .unwrap();
    assert_eq!(labels[imu], None);
    assert!(labels.iter().filter(|label| label.is_some()).count() == labels.len() - 1);
}

#[test]
fn with_two_imus_one_missing_reading_still_gives_the_segment() {
    let body = body(Skeleton::default_13_2imu());
    let (_, joints) = body.eq2_missing("left_forearm", 1);
    for (got, want) in joints.iter().zip(&body.joints) {
        assert!(got.unwrap().angle_to(want) < 1e-12);
    }
}

#[test]
fn segment_average_follows_the_imu_weights() {
    // Two IMUs on the chest that disagree by 20° about z: the weights pick the mean.
    let skeleton = Skeleton::default_13_2imu();
    let chest = index(&skeleton, "chest");
    let [first, second] = [0, 1].map(|k| skeleton.imu_index(chest, k).unwrap());
    let q_segment_sensor = skeleton.nominal_displacements();
    let mut sensors: Vec<Option<Rotation>> = q_segment_sensor.iter().copied().map(Some).collect();
    let turned = from_euler_zyx_deg([20.0, 0.0, 0.0]);
    sensors[second] = Some(turned * q_segment_sensor[second]);
    let mut chain = RotationChain::new(skeleton.clone());
    let yaw = |chain: &mut RotationChain| {
        let segments = chain
            .segment_orientations(&sensors, &q_segment_sensor)
            .unwrap();
        mocap_kinematics::to_euler_zyx_deg(&segments[chest].unwrap())[0]
    };
    assert!((yaw(&mut chain) - 10.0).abs() < 1e-9);
    chain.set_imu_weight(first, 0.0).unwrap();
    assert!((yaw(&mut chain) - 20.0).abs() < 1e-9);
    chain.set_imu_weight(first, 3.0).unwrap();
    chain.set_imu_weight(second, 1.0).unwrap();
    // Markley's mean of two rotations about one axis: half of atan2(w₂ sin 2θ, w₁ + w₂ cos 2θ)
    // on the half-angles, i.e. atan2(sin 20°, 3 + cos 20°) in rotation angle.
    let expected = 20f64
        .to_radians()
        .sin()
        .atan2(3.0 + 20f64.to_radians().cos())
        .to_degrees();
    assert!((yaw(&mut chain) - expected).abs() < 1e-9);
    chain.set_imu_weight(first, 0.0).unwrap();
    chain.set_imu_weight(second, 0.0).unwrap();
    assert_eq!(
        chain
            .segment_orientations(&sensors, &q_segment_sensor)
            .unwrap()[chest],
        None
    );
}

#[test]
fn eq3_labels_are_the_true_displacements_when_the_root_calibration_holds() {
    for skeleton in [Skeleton::default_13(), Skeleton::default_13_2imu()] {
        let body = body(skeleton);
        let mut chain = RotationChain::new(body.skeleton.clone());
        let mut labels = vec![None; body.skeleton.imu_count()];
        let mut sensors = body.sensors();
        let hand_imu = body
            .skeleton
            .imu_index(index(&body.skeleton, "right_hand"), 0)
            .unwrap();
        sensors[hand_imu] = None;
        chain
            .displacement_labels(&body.joints, &sensors, &body.displacements, &mut labels)
            .unwrap();
        for (imu, (label, truth)) in labels.iter().zip(&body.displacements).enumerate() {
            match label {
                None => assert_eq!(imu, hand_imu),
                Some(label) => assert!(label.angle_to(truth) < 1e-12, "IMU {imu}"),
            }
        }
    }
}

#[test]
fn eq3_without_a_root_reading_gives_no_labels() {
    let body = body(Skeleton::default_13());
    let mut sensors = body.sensors();
    sensors[0] = None;
    let mut chain = RotationChain::new(body.skeleton.clone());
    let mut labels = vec![Some(Rotation::identity()); body.skeleton.imu_count()];
    chain
        .displacement_labels(&body.joints, &sensors, &body.displacements, &mut labels)
        .unwrap();
    assert!(labels.iter().all(Option::is_none));
}

#[test]
fn bad_arguments_are_typed_errors() {
    let skeleton = Skeleton::default_13();
    let mut chain = RotationChain::new(skeleton.clone());
    let sensors = vec![None; 12];
    let mut joints = vec![None; 12];
    let error = chain
        .joint_rotations(&sensors, &skeleton.nominal_displacements(), &mut joints)
        .unwrap_err();
    assert_eq!(
        error,
        ChainError::Length(LengthMismatch {
            argument: "q_earth_sensor",
            expected: 13,
            actual: 12
        })
    );
    assert_eq!(
        chain.set_imu_weight(13, 1.0),
        Err(ChainError::NoSuchImu { imu: 13, count: 13 })
    );
    assert!(matches!(
        chain.set_imu_weight(2, -0.5),
        Err(ChainError::BadWeight { imu: 2, .. })
    ));
    assert_eq!(chain.imu_weights(), &[1.0; 13]);
}
