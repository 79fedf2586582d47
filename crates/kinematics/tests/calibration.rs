//! Calibration on synthetic sensor orientations: known displacements come back through the
//! noise, moving windows are rejected, and the heading is taken from the hat.

use mocap_kinematics::{
    Calibration, CalibrationError, CalibrationPose, CalibrationSettings, Calibrator, Skeleton,
    calibrate, from_euler_zyx_deg, to_euler_zyx_deg,
};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

type Rotation = UnitQuaternion<f64>;

/// A small random rotation: each component of the rotation vector normal with this std.
fn jitter(rng: &mut ChaCha8Rng, std_deg: f64) -> Rotation {
    let normal = Normal::new(0.0, std_deg.to_radians()).unwrap();
    Rotation::from_scaled_axis(Vector3::from_fn(|_, _| normal.sample(rng)))
}

/// Sensors of a subject holding `pose` at `heading_deg`, each sensor at its displacement,
/// with fusion noise of `noise_deg` per axis on every sample.
fn window(
    skeleton: &Skeleton,
    pose: CalibrationPose,
    heading_deg: f64,
    displacements: &[Rotation],
    noise_deg: f64,
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<Option<Rotation>>> {
    let q_earth_body = from_euler_zyx_deg([heading_deg, 0.0, 0.0]);
    let q_body_segment = pose.segment_orientations(skeleton).unwrap();
    (0..frames)
        .map(|_| {
            skeleton
                .imu_slots()
                .map(|imu| {
                    let q_earth_sensor =
                        q_earth_body * q_body_segment[imu.segment] * displacements[imu.imu];
                    Some(jitter(rng, noise_deg) * q_earth_sensor)
                })
                .collect()
        })
        .collect()
}

/// Garment-like displacements: up to ~25° off the nominal mount; the hat's IMUs only tilted
/// about the head's forward and left axes, since a yaw of the hat is indistinguishable from a
/// heading.
fn displacements(skeleton: &Skeleton, rng: &mut ChaCha8Rng) -> Vec<Rotation> {
    skeleton
        .imu_slots()
        .map(|imu| {
            let nominal = imu.slot.q_segment_sensor;
            if imu.segment == skeleton.root() {
                let tilt = [
                    0.0,
                    rng.random_range(-8.0..8.0),
                    rng.random_range(-8.0..8.0),
                ];
                from_euler_zyx_deg(tilt) * nominal
            } else {
                nominal * jitter(rng, 15.0)
            }
        })
        .collect()
}

/// Two thirds of a second of a perfectly still T-pose (no fusion noise).
fn still_t_pose(
    skeleton: &Skeleton,
    heading_deg: f64,
    displacements: &[Rotation],
) -> Vec<Vec<Option<Rotation>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    window(
        skeleton,
        CalibrationPose::TPose,
        heading_deg,
        displacements,
        0.0,
        20,
        &mut rng,
    )
}

fn assert_recovered(calibration: &Calibration, truth: &[Rotation], tolerance_deg: f64) {
    for (imu, (got, want)) in calibration.q_segment_sensor.iter().zip(truth).enumerate() {
        let error_deg = got.angle_to(want).to_degrees();
        assert!(error_deg < tolerance_deg, "IMU {imu}: {error_deg}°");
    }
}

#[test]
fn recovers_known_displacements_through_fusion_noise() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (skeleton, pose) in [
        (Skeleton::default_13(), CalibrationPose::TPose),
        (Skeleton::default_13_2imu(), CalibrationPose::NPose),
        (Skeleton::default_15(), CalibrationPose::TPose),
    ] {
        let truth = displacements(&skeleton, &mut rng);
        let heading_deg = rng.random_range(-180.0..180.0);
        // 2 s at 30 fps with 0.5° of noise per axis: the mean is good to about 0.1°.
        let frames = window(&skeleton, pose, heading_deg, &truth, 0.5, 60, &mut rng);
        let settings = CalibrationSettings {
            pose,
            ..CalibrationSettings::default()
        };
        let calibration = calibrate(&skeleton, settings, &frames).unwrap();
        assert!(
            (calibration.heading_rad.to_degrees() - heading_deg).abs() < 0.3,
            "{} vs {heading_deg}",
            calibration.heading_rad.to_degrees()
        );
        assert_recovered(&calibration, &truth, 0.4);
        assert_eq!(calibration.samples, vec![60; skeleton.imu_count()]);
        assert!(
            calibration
                .max_deviation_deg
                .iter()
                .all(|&d| d > 0.3 && d < 5.0)
        );
        assert_eq!(calibration.pose, pose);
    }
}

#[test]
fn noise_free_calibration_is_exact() {
    let skeleton = Skeleton::default_13_2imu();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let truth = displacements(&skeleton, &mut rng);
    let frames = still_t_pose(&skeleton, 123.0, &truth);
    let calibration = calibrate(&skeleton, CalibrationSettings::default(), &frames).unwrap();
    assert_recovered(&calibration, &truth, 1e-9);
    assert!((calibration.heading_rad.to_degrees() - 123.0).abs() < 1e-9);
    let q_earth_body = calibration.q_earth_body();
    assert!(q_earth_body.angle_to(&from_euler_zyx_deg([123.0, 0.0, 0.0])) < 1e-12);
}

/// The documented limit: a yaw error of the hat's mount cannot be told from a heading, so it
/// moves the heading, and every other displacement carries it.
#[test]
fn a_yawed_hat_is_absorbed_into_the_heading() {
    let skeleton = Skeleton::default_13();
    let mut truth = skeleton.nominal_displacements();
    truth[0] *= from_euler_zyx_deg([10.0, 0.0, 0.0]);
    let frames = still_t_pose(&skeleton, 30.0, &truth);
    let calibration = calibrate(&skeleton, CalibrationSettings::default(), &frames).unwrap();
    assert!((calibration.heading_rad.to_degrees() - 40.0).abs() < 1e-9);
    assert!(calibration.q_segment_sensor[0].angle_to(&skeleton.nominal_displacements()[0]) < 1e-9);
    let chest_yaw = from_euler_zyx_deg([-10.0, 0.0, 0.0]) * truth[1];
    assert!(calibration.q_segment_sensor[1].angle_to(&chest_yaw) < 1e-9);
}

#[test]
fn rejects_a_window_in_which_a_sensor_moved() {
    let skeleton = Skeleton::default_13();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let truth = skeleton.nominal_displacements();
    let forearm = skeleton.segment_index("right_forearm").unwrap();
    let imu = skeleton.imu_index(forearm, 0).unwrap();
    let settings = CalibrationSettings::default();
    for (sweep_deg, accepted) in [(8.0, true), (14.0, false)] {
        let mut frames = window(
            &skeleton,
            CalibrationPose::TPose,
            0.0,
            &truth,
            0.2,
            45,
            &mut rng,
        );
        // The forearm sweeps by `sweep_deg` over the window: ±sweep/2 around its mean.
        let count = frames.len() as f64;
        for (k, frame) in frames.iter_mut().enumerate() {
            let angle = sweep_deg * (k as f64 / (count - 1.0) - 0.5);
            frame[imu] = frame[imu].map(|q| from_euler_zyx_deg([angle, 0.0, 0.0]) * q);
        }
        match calibrate(&skeleton, settings, &frames) {
            Ok(calibration) => {
                assert!(accepted, "a {sweep_deg}° sweep passed");
                assert!((calibration.max_deviation_deg[imu] - sweep_deg / 2.0).abs() < 1.0);
            }
            Err(CalibrationError::SensorMoved {
                segment,
                index_in_segment,
                deviation_deg,
                threshold_deg,
            }) => {
                assert!(!accepted, "a {sweep_deg}° sweep was rejected");
                assert_eq!((segment.as_str(), index_in_segment), ("right_forearm", 0));
                assert!(deviation_deg > threshold_deg && (deviation_deg - 7.0).abs() < 1.0);
                assert_eq!(threshold_deg, settings.max_deviation_deg);
            }
            Err(other) => panic!("unexpected error {other}"),
        }
    }
}

#[test]
fn needs_enough_samples_of_every_imu() {
    let skeleton = Skeleton::default_13();
    let mut calibrator = Calibrator::new(&skeleton, CalibrationSettings::default()).unwrap();
    let mut frame: Vec<Option<Rotation>> = skeleton
        .nominal_displacements()
        .into_iter()
        .map(Some)
        .collect();
    frame[5] = None;
    for _ in 0..20 {
        calibrator.push(&frame).unwrap();
    }
    assert_eq!(calibrator.sample_count(5), 0);
    assert_eq!(calibrator.sample_count(4), 20);
    assert_eq!(
        calibrator.finish().unwrap_err(),
        CalibrationError::TooFewSamples {
            segment: "left_hand".into(),
            index_in_segment: 0,
            samples: 0,
            required: 15
        }
    );
    calibrator.clear();
    assert_eq!(calibrator.sample_count(4), 0);
    let mut bad = frame.clone();
    bad[2] = Some(Rotation::new_unchecked(nalgebra::Quaternion::new(
        f64::NAN,
        0.0,
        0.0,
        0.0,
    )));
    assert_eq!(
        calibrator.push(&bad),
        Err(CalibrationError::NotFinite { imu: 2 })
    );
    assert!(matches!(
        calibrator.push(&frame[..12]),
        Err(CalibrationError::Length(_))
    ));
}

#[test]
fn a_hat_facing_the_sky_gives_no_heading() {
    let skeleton = Skeleton::default_13();
    let mut truth = skeleton.nominal_displacements();
    // The hat tipped back by 75°: its forward axis points mostly up.
    truth[0] = from_euler_zyx_deg([0.0, -75.0, 0.0]);
    let frames = still_t_pose(&skeleton, 0.0, &truth);
    match calibrate(&skeleton, CalibrationSettings::default(), &frames) {
        Err(CalibrationError::HeadingUndefined {
            index_in_segment: 0,
            tilt_deg,
        }) => {
            assert!((tilt_deg - 75.0).abs() < 1e-6)
        }
        other => panic!("expected HeadingUndefined, got {other:?}"),
    }
}

#[test]
fn settings_are_validated_and_poses_need_their_joints() {
    let skeleton = Skeleton::default_13();
    for settings in [
        CalibrationSettings {
            max_deviation_deg: 0.0,
            ..Default::default()
        },
        CalibrationSettings {
            max_deviation_deg: f64::NAN,
            ..Default::default()
        },
        CalibrationSettings {
            min_samples: 0,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            Calibrator::new(&skeleton, settings),
            Err(CalibrationError::BadSetting { .. })
        ));
    }
    let legless = Skeleton::from_toml_str(
        "name = \"head_only\"\n[[segment]]\nname = \"head\"\ngarment = \"hat\"\n\
         bone_direction = [0.0, 0.0, 1.0]\nlength = 0.3\n",
    )
    .unwrap();
    let settings = CalibrationSettings {
        pose: CalibrationPose::NPose,
        ..Default::default()
    };
    assert_eq!(
        Calibrator::new(&legless, settings).unwrap_err(),
        CalibrationError::PoseNeedsJoint {
            pose: CalibrationPose::NPose,
            joint: "left_shoulder"
        }
    );
    assert!(matches!(
        Calibrator::new(&legless, CalibrationSettings::default()),
        Err(CalibrationError::NoRootImu { .. })
    ));
}

#[test]
fn n_pose_hangs_the_arms_down_with_palms_in() {
    let skeleton = Skeleton::default_13();
    let segments = CalibrationPose::NPose
        .segment_orientations(&skeleton)
        .unwrap();
    for (arm, palm_normal) in [("left_hand", -Vector3::y()), ("right_hand", Vector3::y())] {
        let index = skeleton.segment_index(arm).unwrap();
        let bone = segments[index] * skeleton.segments()[index].bone_direction().into_inner();
        assert!((bone + Vector3::z()).norm() < 1e-12, "{arm} points down");
        // The palm (−z in the T-pose) faces the thigh.
        assert!((segments[index] * -Vector3::z() - palm_normal).norm() < 1e-12);
    }
    let chest = skeleton.segment_index("chest").unwrap();
    assert_eq!(to_euler_zyx_deg(&segments[chest]), [0.0, 0.0, 0.0]);
}

#[test]
fn calibration_saves_as_json_with_wxyz_quaternions() {
    let skeleton = Skeleton::default_13();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let frames = window(
        &skeleton,
        CalibrationPose::TPose,
        45.0,
        &skeleton.nominal_displacements(),
        0.3,
        20,
        &mut rng,
    );
    let calibration = calibrate(&skeleton, CalibrationSettings::default(), &frames).unwrap();
    let json = serde_json::to_value(&calibration).unwrap();
    assert_eq!(json["pose"], "t_pose");
    let head = &json["q_segment_sensor"][0];
    assert!((head[0].as_f64().unwrap() - calibration.q_segment_sensor[0].w).abs() < 1e-15);
    let back: Calibration = serde_json::from_value(json).unwrap();
    for (a, b) in back
        .q_segment_sensor
        .iter()
        .zip(&calibration.q_segment_sensor)
    {
        assert!(a.angle_to(b) < 1e-12);
    }
    let settings: CalibrationSettings = serde_json::from_str(r#"{"pose": "n_pose"}"#).unwrap();
    assert_eq!(settings.pose, CalibrationPose::NPose);
    assert_eq!(settings.max_deviation_deg, 5.0);
}

/// Joint rotations of the baseline's Eq. 2 from one frame (one IMU per segment).
fn joints_of(skeleton: &Skeleton, calibration: &Calibration, frame: &[Rotation]) -> Vec<Rotation> {
    let segments: Vec<Rotation> = frame
        .iter()
        .zip(&calibration.q_segment_sensor)
        .map(|(q, q_segment_sensor)| q * q_segment_sensor.inverse())
        .collect();
    let mut joints = vec![Rotation::identity(); skeleton.joint_count()];
    mocap_kinematics::joint_rotations_from_segments(skeleton, &segments, &mut joints).unwrap();
    joints
}

/// A heading reset undoes each IMU's own yaw drift: standing in the N-pose at another
/// heading, with every sensor's heading drifted on its own, the corrected readings give the
/// N-pose's joint rotations exactly, and the body heading is the hat's.
#[test]
fn heading_reset_removes_each_sensors_yaw_drift() {
    let skeleton = Skeleton::default_13();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let truth = displacements(&skeleton, &mut rng);
    let calibration = calibrate(
        &skeleton,
        CalibrationSettings::default(),
        still_t_pose(&skeleton, 30.0, &truth),
    )
    .unwrap();
    let drift_deg: Vec<f64> = (0..skeleton.imu_count())
        .map(|_| rng.random_range(-40.0..40.0))
        .collect();
    let standing = window(
        &skeleton,
        CalibrationPose::NPose,
        75.0,
        &truth,
        0.0,
        1,
        &mut rng,
    )
    .remove(0)
    .into_iter()
    .zip(&drift_deg)
    .map(|(q, &d)| from_euler_zyx_deg([d, 0.0, 0.0]) * q.unwrap())
    .collect::<Vec<_>>();
    let n_pose = CalibrationPose::NPose.joint_rotations(&skeleton).unwrap();
    let worst = |joints: &[Rotation]| {
        joints
            .iter()
            .zip(&n_pose)
            .map(|(got, want)| got.angle_to(want).to_degrees())
            .fold(0.0, f64::max)
    };
    let drifted = worst(&joints_of(&skeleton, &calibration, &standing));
    assert!(
        drifted > 10.0,
        "the drift should twist the joints: {drifted}°"
    );

    let frame: Vec<Option<Rotation>> = standing.iter().copied().map(Some).collect();
    let reset = mocap_kinematics::heading_reset(&skeleton, &calibration, &frame).unwrap();
    let corrected: Vec<Rotation> = standing
        .iter()
        .zip(&reset.q_correction)
        .map(|(q, c)| c * q)
        .collect();
    let after = worst(&joints_of(&skeleton, &calibration, &corrected));
    assert!(after < 1e-9, "joints after the reset are {after}° off");
    assert!((reset.heading_rad.to_degrees() - (75.0 + drift_deg[0])).abs() < 1e-9);
    assert!(
        reset.q_correction[0].angle() < 1e-12,
        "the hat keeps its heading"
    );
    let updated = reset.apply_to(&calibration);
    assert_eq!(updated.q_segment_sensor, calibration.q_segment_sensor);
    assert_eq!(updated.heading_rad, reset.heading_rad);
}

#[test]
fn heading_reset_needs_every_imu_upright() {
    let skeleton = Skeleton::default_13();
    let truth = skeleton.nominal_displacements();
    let calibration = calibrate(
        &skeleton,
        CalibrationSettings::default(),
        still_t_pose(&skeleton, 0.0, &truth),
    )
    .unwrap();
    let mut frame = still_t_pose(&skeleton, 0.0, &truth).remove(0);
    frame[5] = None;
    let error = mocap_kinematics::heading_reset(&skeleton, &calibration, &frame).unwrap_err();
    assert!(error.to_string().contains("has no reading"), "{error}");

    // One leg turned upside down (a handstand on one leg is no reset pose).
    let mut frame = still_t_pose(&skeleton, 0.0, &truth).remove(0);
    let leg = skeleton
        .imu_slots()
        .find(|r| skeleton.segments()[r.segment].name().contains("thigh"))
        .expect("a thigh");
    frame[leg.imu] = frame[leg.imu].map(|q| from_euler_zyx_deg([0.0, 0.0, 170.0]) * q);
    let error = mocap_kinematics::heading_reset(&skeleton, &calibration, &frame).unwrap_err();
    assert!(error.to_string().contains("tilted 170°"), "{error}");
}
