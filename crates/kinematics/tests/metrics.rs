//! The error metrics against values computed by hand.

use approx::assert_relative_eq;
use mocap_kinematics::{ErrorAccumulator, MetricsError, Skeleton, from_euler_zyx_deg};
use nalgebra::UnitQuaternion;

type Frame = Vec<Option<UnitQuaternion<f64>>>;

fn euler(zyx: [f64; 3]) -> Option<UnitQuaternion<f64>> {
    Some(from_euler_zyx_deg(zyx))
}

/// Two joints over three frames; the third frame of each misses one side.
/// Joint a: errors [10, 0, 0] and [0, 0, −20].  Joint b: [−2, 0, 0] (179° against −179°,
/// wrapped) and [0, 30, 0].
fn frames() -> Vec<(Frame, Frame)> {
    vec![
        (
            vec![euler([10.0, 0.0, 0.0]), euler([179.0, 0.0, 0.0])],
            vec![euler([0.0; 3]), euler([-179.0, 0.0, 0.0])],
        ),
        (
            vec![euler([0.0, 0.0, -20.0]), euler([0.0, 30.0, 0.0])],
            vec![euler([0.0; 3]), euler([0.0; 3])],
        ),
        (vec![None, euler([0.0; 3])], vec![euler([0.0; 3]), None]),
    ]
}

#[test]
fn per_joint_and_overall_errors_match_the_hand_computation() {
    let mut errors = ErrorAccumulator::new(["a", "b"]);
    for (estimated, truth) in frames() {
        errors.add_frame(&estimated, &truth).unwrap();
    }
    let report = errors.report();
    let a = &report.joints[0].errors;
    assert_eq!(report.joints[0].joint, "a");
    assert_eq!((a.valid, a.invalid), (2, 1));
    assert_relative_eq!(a.euler_mae_deg.unwrap(), 30.0 / 6.0, epsilon = 1e-9);
    assert_relative_eq!(
        a.euler_rmse_deg.unwrap(),
        (500.0f64 / 6.0).sqrt(),
        epsilon = 1e-9
    );
    let axis_mae = a.euler_axis_mae_deg.unwrap();
    let axis_rmse = a.euler_axis_rmse_deg.unwrap();
    assert_relative_eq!(
        axis_mae.as_slice(),
        [5.0, 0.0, 10.0].as_slice(),
        epsilon = 1e-9
    );
    let want_rmse = [50f64.sqrt(), 0.0, 200f64.sqrt()];
    assert_relative_eq!(axis_rmse.as_slice(), want_rmse.as_slice(), epsilon = 1e-9);
    assert_relative_eq!(a.geodesic_mean_deg.unwrap(), 15.0, epsilon = 1e-9);

    let b = &report.joints[1].errors;
    assert_eq!((b.valid, b.invalid), (2, 1));
    assert_relative_eq!(b.euler_mae_deg.unwrap(), 32.0 / 6.0, epsilon = 1e-9);
    assert_relative_eq!(
        b.euler_rmse_deg.unwrap(),
        (904.0f64 / 6.0).sqrt(),
        epsilon = 1e-9
    );
    assert_relative_eq!(b.geodesic_mean_deg.unwrap(), 16.0, epsilon = 1e-9);

    let overall = &report.overall;
    assert_eq!((overall.valid, overall.invalid), (4, 2));
    assert_relative_eq!(overall.euler_mae_deg.unwrap(), 62.0 / 12.0, epsilon = 1e-9);
    assert_relative_eq!(
        overall.euler_rmse_deg.unwrap(),
        117f64.sqrt(),
        epsilon = 1e-9
    );
    assert_relative_eq!(overall.geodesic_mean_deg.unwrap(), 15.5, epsilon = 1e-9);
}

/// Rz(90°) against Rx(90°): the quaternions' dot product is 1/2, so the geodesic angle is
/// 2·acos(1/2) = 120°, while the Euler errors are [90, 0, −90].
#[test]
fn geodesic_and_euler_errors_differ_for_a_two_axis_error() {
    let mut errors = ErrorAccumulator::new(["joint"]);
    errors
        .add_frame(&[euler([90.0, 0.0, 0.0])], &[euler([0.0, 0.0, 90.0])])
        .unwrap();
    let summary = errors.report().overall;
    assert_relative_eq!(summary.geodesic_mean_deg.unwrap(), 120.0, epsilon = 1e-9);
    assert_relative_eq!(summary.euler_mae_deg.unwrap(), 60.0, epsilon = 1e-9);
    assert_relative_eq!(
        summary.euler_rmse_deg.unwrap(),
        (16200.0f64 / 3.0).sqrt(),
        epsilon = 1e-9
    );
}

#[test]
fn merging_equals_accumulating_in_one() {
    let mut together = ErrorAccumulator::new(["a", "b"]);
    let mut first = ErrorAccumulator::new(["a", "b"]);
    let mut second = ErrorAccumulator::new(["a", "b"]);
    for (k, (estimated, truth)) in frames().into_iter().enumerate() {
        together.add_frame(&estimated, &truth).unwrap();
        let part = if k == 0 { &mut first } else { &mut second };
        part.add_frame(&estimated, &truth).unwrap();
    }
    first.merge(&second).unwrap();
    assert_eq!(first.report(), together.report());
    assert!(matches!(
        first.merge(&ErrorAccumulator::new(["a"])),
        Err(MetricsError::JointsDiffer { .. })
    ));
    assert!(matches!(
        first.add_frame(&[None], &[None, None]),
        Err(MetricsError::Length(_))
    ));
}

#[test]
fn a_joint_without_valid_frames_reports_null_not_nan() {
    let skeleton = Skeleton::default_13();
    let mut errors = ErrorAccumulator::for_skeleton(&skeleton);
    let mut estimated = vec![euler([1.0, 2.0, 3.0]); 12];
    estimated[4] = None;
    errors
        .add_frame(&estimated, &vec![euler([0.0; 3]); 12])
        .unwrap();
    let report = errors.report();
    let json = serde_json::to_value(&report).unwrap();
    let wrist = &json["joints"][4];
    assert_eq!(wrist["joint"], "left_wrist");
    assert_eq!(wrist["valid"], 0);
    assert!(wrist["euler_mae_deg"].is_null());
    assert_relative_eq!(
        json["joints"][0]["euler_mae_deg"].as_f64().unwrap(),
        2.0,
        epsilon = 1e-9
    );
    assert_eq!(json["overall"]["valid"], 11);
    let back: mocap_kinematics::ErrorReport = serde_json::from_value(json).unwrap();
    assert_eq!(back, report);
}
