//! The textbook filter's known pitfalls, each on synthetic readings whose true orientation
//! is known exactly.

mod common;

use common::*;
use mocap_fusion::{
    DEFAULT_MADGWICK_BETA, EarthFrame, Filter, Sample, Settings, SettingsError, UpdateError,
};
use nalgebra::{UnitQuaternion, Vector3};

#[test]
fn starts_from_the_ecompass_not_identity() {
    let truth = UnitQuaternion::from_euler_angles(0.3, -0.5, 2.0);
    let mut filter = madgwick();
    assert!(filter.orientation(EarthFrame::Nwu).is_none());
    filter
        .update(0.0, &reading(&truth, Vector3::zeros()))
        .unwrap();
    assert!(nwu(&filter).angle_to(&truth) < 1e-9);
    let status = filter.status();
    assert!(status.initialised && status.heading_initialised);
}

#[test]
fn true_orientation_stays_put_with_a_consistent_field() {
    // With the factor-of-two slip the field's residual never vanishes and this drifts.
    let truth = UnitQuaternion::from_euler_angles(0.4, 0.2, -1.0);
    let mut filter = madgwick();
    filter
        .update(0.0, &reading(&truth, Vector3::zeros()))
        .unwrap();
    filter.set_orientation(EarthFrame::Nwu, truth);
    for k in 1..=2000 {
        filter
            .update(k as f64 * DT, &reading(&truth, Vector3::zeros()))
            .unwrap();
    }
    // The normalised gradient of a vanishing residual is rounding noise of unit length: the
    // textbook filter chatters by up to 2·β·dt around the truth, and no further.
    let chatter = 2.0 * DEFAULT_MADGWICK_BETA * DT;
    assert!(
        nwu(&filter).angle_to(&truth) < 1.5 * chatter,
        "{}",
        nwu(&filter).angle_to(&truth)
    );
}

#[test]
fn degenerate_accel_or_mag_skips_that_correction_and_keeps_the_gyro() {
    let rate = Vector3::new(0.0, 0.0, 0.5);
    for broken in [
        Vector3::zeros(),
        Vector3::new(f64::NAN, 0.0, 1.0),
        Vector3::new(0.0, f64::INFINITY, 0.0),
    ] {
        let mut filter = madgwick();
        filter
            .update(0.0, &reading(&UnitQuaternion::identity(), Vector3::zeros()))
            .unwrap();
        for k in 1..=100 {
            let sample = Sample::marg(rate, broken, broken);
            filter.update(k as f64 * DT, &sample).unwrap();
            assert!(filter.status().accel_rejected && filter.status().mag_rejected);
        }
        // Pure gyroscope integration: 0.5 rad/s for 1 s about up.
        let expected = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5);
        assert!(nwu(&filter).coords.iter().all(|c| c.is_finite()));
        assert!(
            nwu(&filter).angle_to(&expected) < 1e-5,
            "{}",
            nwu(&filter).angle_to(&expected)
        );
        // A broken magnetometer alone still lets gravity correct the tilt.
        let truth = UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0);
        for k in 101..=3000 {
            let good = reading(&truth, Vector3::zeros());
            filter
                .update(
                    k as f64 * DT,
                    &Sample {
                        mag_ut: Some(broken),
                        ..good
                    },
                )
                .unwrap();
        }
        assert!(inclination_error(&nwu(&filter), &truth) < 1e-3);
    }
}

#[test]
fn zero_gradient_falls_back_to_the_gyroscope() {
    // At the exact truth both residuals are exactly zero: 0/0 must not become NaN.
    let mut filter = madgwick();
    let level = Sample::marg(
        Vector3::zeros(),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 0.0, 0.0),
    );
    filter.update(0.0, &level).unwrap();
    filter.update(DT, &level).unwrap();
    assert_eq!(nwu(&filter), UnitQuaternion::identity());
    let turning = Sample {
        gyro_rad_per_s: Vector3::new(0.2, 0.0, 0.0),
        ..level
    };
    filter.update(2.0 * DT, &turning).unwrap();
    assert!(nwu(&filter).coords.iter().all(|c| c.is_finite()));
}

#[test]
fn bad_gyro_or_time_is_rejected_and_changes_nothing() {
    let truth = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let mut filter = Filter::<f64>::new(Settings::default()).unwrap();
    filter
        .update(1.0, &reading(&truth, Vector3::zeros()))
        .unwrap();
    filter
        .update(1.01, &reading(&truth, Vector3::new(0.1, 0.0, 0.0)))
        .unwrap();
    let (before, status_before) = (nwu(&filter), filter.status());
    let nan_gyro = Sample {
        gyro_rad_per_s: Vector3::new(0.0, f64::NAN, 0.0),
        ..reading(&truth, Vector3::zeros())
    };
    assert!(matches!(
        filter.update(1.02, &nan_gyro),
        Err(UpdateError::NonFiniteGyro { .. })
    ));
    let sample = reading(&truth, Vector3::new(0.3, 0.0, 0.0));
    assert_eq!(
        filter.update(1.01, &sample),
        Err(UpdateError::NonIncreasingTime {
            t_s: 1.01,
            previous_t_s: 1.01
        })
    );
    assert!(matches!(
        filter.update(0.5, &sample),
        Err(UpdateError::NonIncreasingTime { .. })
    ));
    assert!(matches!(
        filter.update(f64::NAN, &sample),
        Err(UpdateError::NonFiniteTime { .. })
    ));
    assert_eq!(
        filter.update_with_period(0.0, &sample),
        Err(UpdateError::InvalidPeriod { dt_s: 0.0 })
    );
    assert!(matches!(
        filter.update_with_period(-1.0, &sample),
        Err(UpdateError::InvalidPeriod { .. })
    ));
    assert_eq!(nwu(&filter), before);
    assert_eq!(filter.status(), status_before);
    // The next good sample integrates over the period since the last accepted one.
    filter.update(1.02, &sample).unwrap();
    assert!(nwu(&filter).angle_to(&before) > 0.002);
}

#[test]
fn jittered_timestamps_integrate_exactly() {
    // Rotating at 1 rad/s about up, sampled with ±40 % jitter: the measured periods must be
    // used, or the heading would be off by the accumulated jitter (~1e-2 rad). IMU samples,
    // so the heading is the gyroscope's alone (a field would add Madgwick's one-sample lead:
    // the residual is evaluated at the previous orientation, report eq. 45).
    let rate = 1.0;
    let mut filter = madgwick();
    let mut t = 0.0;
    let mut state: u64 = 12345;
    let imu = |truth: &UnitQuaternion<f64>| {
        Sample::imu(
            Vector3::new(0.0, 0.0, rate),
            truth.inverse() * Vector3::new(0.0, 0.0, GRAVITY),
        )
    };
    filter.update(t, &imu(&UnitQuaternion::identity())).unwrap();
    for _ in 0..300 {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let jitter = (state >> 11) as f64 / (1u64 << 53) as f64 * 0.8 - 0.4;
        t += DT * (1.0 + jitter);
        let truth = UnitQuaternion::from_euler_angles(0.0, 0.0, rate * t);
        filter.update(t, &imu(&truth)).unwrap();
    }
    let truth = UnitQuaternion::from_euler_angles(0.0, 0.0, rate * t);
    assert!(
        nwu(&filter).angle_to(&truth) < 1e-4,
        "{}",
        nwu(&filter).angle_to(&truth)
    );
}

#[test]
fn f32_stays_normalised_and_enu_is_nwu_turned() {
    let mut filter = Filter::<f32>::new(Settings::default()).unwrap();
    let gyro = Vector3::new(0.7f32, -0.4, 1.3);
    for k in 0..20_000 {
        let sample = Sample::marg(
            gyro,
            Vector3::new(0.3, 0.2, 9.7),
            Vector3::new(15.0, 3.0, -40.0),
        );
        filter.update(k as f64 * 0.0035, &sample).unwrap();
        let q = filter.orientation(EarthFrame::Nwu).unwrap();
        assert!((q.coords.norm() - 1.0).abs() < 1e-5);
    }
    let q_nwu = filter.orientation(EarthFrame::Nwu).unwrap();
    let q_enu = filter.orientation(EarthFrame::Enu).unwrap();
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::FRAC_PI_2);
    assert!((turn * q_nwu).angle_to(&q_enu) < 1e-6);
}

#[test]
fn imu_update_needs_no_magnetometer() {
    let truth = UnitQuaternion::from_euler_angles(-0.4, 0.25, 1.2);
    let mut filter = madgwick();
    let up = truth.inverse() * Vector3::new(0.0, 0.0, GRAVITY);
    filter
        .update(0.0, &Sample::imu(Vector3::zeros(), up))
        .unwrap();
    assert!(!filter.status().heading_initialised && filter.status().mag_rejected);
    assert!(inclination_error(&nwu(&filter), &truth) < 1e-9);
    // The first field afterwards sets the heading outright.
    filter
        .update(DT, &reading(&truth, Vector3::zeros()))
        .unwrap();
    assert!(filter.status().heading_initialised);
    // Within the textbook filter's chatter of 2·β·dt.
    assert!(
        nwu(&filter).angle_to(&truth) < 3.0 * DEFAULT_MADGWICK_BETA * DT,
        "{}",
        nwu(&filter).angle_to(&truth)
    );
}

#[test]
fn invalid_settings_are_typed_errors() {
    let mut settings = Settings::madgwick(-0.1);
    assert!(matches!(
        Filter::<f64>::new(settings.clone()),
        Err(SettingsError::OutOfRange {
            field: "beta_rad_per_s",
            ..
        })
    ));
    settings.beta_rad_per_s = f64::NAN;
    assert!(settings.validate().is_err());
    let mut robust = Settings::robust();
    robust
        .robust
        .as_mut()
        .unwrap()
        .mag_rejection
        .as_mut()
        .unwrap()
        .dip_tolerance_rad = 0.0;
    let error = Filter::<f32>::new(robust).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("robust.mag_rejection.dip_tolerance_rad"),
        "{error}"
    );
    let mut robust = Settings::robust();
    robust
        .robust
        .as_mut()
        .unwrap()
        .startup
        .as_mut()
        .unwrap()
        .gain_factor = 0.5;
    assert!(robust.validate().is_err());
    assert!(Settings::default().validate().is_ok());
}

/// Any component: ordinary values, zero, huge, NaN or infinite.
fn component() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        6 => -50.0..50.0f64,
        1 => Just(0.0),
        1 => Just(1e30),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

proptest::proptest! {
    /// Whatever arrives, the orientation stays a finite unit quaternion in both modes, a
    /// non-finite gyroscope is always refused, and everything else is accepted.
    #[test]
    fn never_a_nan(
        readings in proptest::collection::vec(
            ((component(), component(), component()), (component(), component(), component()),
             (component(), component(), component()), 1e-4..0.1f64),
            1..60,
        )
    ) {
        for settings in [Settings::madgwick(DEFAULT_MADGWICK_BETA), Settings::robust()] {
            let mut filter = Filter::<f32>::new(settings).unwrap();
            let mut t = 0.0;
            for ((gx, gy, gz), (ax, ay, az), (mx, my, mz), dt) in &readings {
                t += dt;
                let v = |x: f64, y: f64, z: f64| Vector3::new(x as f32, y as f32, z as f32);
                let sample = Sample::marg(v(*gx, *gy, *gz), v(*ax, *ay, *az), v(*mx, *my, *mz));
                let gyro_finite = sample.gyro_rad_per_s.iter().all(|g| g.is_finite());
                let result = filter.update(t, &sample);
                proptest::prop_assert_eq!(result.is_ok(), gyro_finite, "{:?}", result);
                if let Some(q) = filter.orientation(EarthFrame::Enu) {
                    proptest::prop_assert!(q.coords.iter().all(|c| c.is_finite()), "{:?}", q);
                    proptest::prop_assert!((q.coords.norm() - 1.0).abs() < 1e-4, "{:?}", q);
                }
            }
        }
    }
}
