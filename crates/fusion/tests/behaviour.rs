//! The known pitfalls and the robust parts, each on synthetic readings whose true
//! orientation is known exactly.

use mocap_fusion::{
    AccelRejectionSettings, DEFAULT_MADGWICK_BETA, EarthFrame, Filter, RobustSettings, Sample,
    Settings, SettingsError, UpdateError,
};
use nalgebra::{UnitQuaternion, Vector3};

const DT: f64 = 0.01;
const GRAVITY: f64 = 9.81;

/// Earth field in NWU, µT: 20 µT north, 45 µT down (dip ≈ 66°).
fn field_nwu() -> Vector3<f64> {
    Vector3::new(20.0, 0.0, -45.0)
}

/// What a perfect sensor at `q_nwu_sensor` rotating at `gyro` reads.
fn reading(q_nwu_sensor: &UnitQuaternion<f64>, gyro: Vector3<f64>) -> Sample<f64> {
    let to_sensor = q_nwu_sensor.inverse();
    Sample::marg(
        gyro,
        to_sensor * Vector3::new(0.0, 0.0, GRAVITY),
        to_sensor * field_nwu(),
    )
}

fn madgwick() -> Filter<f64> {
    Filter::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap()
}

fn nwu(filter: &Filter<f64>) -> UnitQuaternion<f64> {
    filter.orientation(EarthFrame::Nwu).expect("initialised")
}

/// Inclination error (rad): angle between the estimated and the true up in the sensor frame.
fn inclination_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    (estimate.inverse() * Vector3::z()).angle(&(truth.inverse() * Vector3::z()))
}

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

/// Rests 30 s at `truth`, then `disturb` adds a field (sensor frame, µT) for 10 s, then rests.
fn run_disturbance(
    settings: Settings,
    truth: &UnitQuaternion<f64>,
    disturb: Vector3<f64>,
) -> (f64, f64, bool, bool) {
    let mut filter = Filter::<f64>::new(settings).unwrap();
    let mut worst = (0.0f64, 0.0f64);
    let mut rejected_during = true;
    for k in 0..5000 {
        let t = k as f64 * DT;
        let mut sample = reading(truth, Vector3::zeros());
        if (30.0..40.0).contains(&t) {
            sample.mag_ut = sample.mag_ut.map(|m| m + disturb);
            rejected_during &= filter.status().mag_rejected || t < 30.02;
        }
        filter.update(t, &sample).unwrap();
        if t < 10.0 {
            continue; // start-up gains chatter by 2·β·factor·dt
        }
        let estimate = nwu(&filter);
        worst.0 = worst.0.max(estimate.angle_to(truth));
        worst.1 = worst.1.max(inclination_error(&estimate, truth));
    }
    (
        worst.0,
        worst.1,
        rejected_during,
        filter.status().mag_rejected,
    )
}

#[test]
fn magnetic_disturbance_is_rejected_and_recovers() {
    let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.8);
    let disturb = Vector3::new(25.0, -10.0, 5.0);
    let (worst, _, rejected_during, rejected_after) =
        run_disturbance(Settings::robust(), &truth, disturb);
    assert!(rejected_during, "the disturbed field must be rejected");
    assert!(
        !rejected_after,
        "the field is accepted again once it returns"
    );
    assert!(
        worst.to_degrees() < 0.2,
        "robust mode moved {}°",
        worst.to_degrees()
    );
    let (textbook_worst, ..) =
        run_disturbance(Settings::madgwick(DEFAULT_MADGWICK_BETA), &truth, disturb);
    assert!(
        textbook_worst.to_degrees() > 5.0,
        "the textbook filter follows the disturbance"
    );
}

#[test]
fn heading_only_correction_never_tilts() {
    // Without rejection the disturbance turns the heading, but the inclination must hold.
    let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.8);
    let mut settings = Settings::robust();
    let robust = settings.robust.as_mut().unwrap();
    robust.mag_rejection = None;
    robust.accel_earth_lowpass_s = None;
    let disturb = Vector3::new(25.0, -10.0, 5.0);
    let (worst, worst_tilt, ..) = run_disturbance(settings.clone(), &truth, disturb);
    assert!(worst.to_degrees() > 1.0);
    assert!(
        worst_tilt.to_degrees() < 0.05,
        "tilted {}°",
        worst_tilt.to_degrees()
    );
    // The earth-frame accelerometer low-pass lags while the heading turns: a small coupling.
    settings.robust.as_mut().unwrap().accel_earth_lowpass_s = Some(2.0);
    let (_, lowpass_tilt, ..) = run_disturbance(settings, &truth, disturb);
    assert!(
        lowpass_tilt.to_degrees() < 0.2,
        "tilted {}°",
        lowpass_tilt.to_degrees()
    );
    let textbook = Settings::madgwick(DEFAULT_MADGWICK_BETA);
    let (_, textbook_tilt, ..) = run_disturbance(textbook, &truth, Vector3::new(25.0, -10.0, 5.0));
    assert!(textbook_tilt.to_degrees() > 1.0);
}

/// Rests at identity for `seconds` with a constant gyroscope bias on z (rad/s).
fn rest_with_bias(settings: Settings, bias_z: f64, seconds: f64) -> Filter<f64> {
    let mut filter = Filter::<f64>::new(settings).unwrap();
    for k in 0..(seconds / DT) as usize {
        filter
            .update(
                k as f64 * DT,
                &reading(&UnitQuaternion::identity(), Vector3::new(0.0, 0.0, bias_z)),
            )
            .unwrap();
    }
    filter
}

#[test]
fn rest_detector_learns_the_gyroscope_bias() {
    let bias = 0.5f64.to_radians();
    let filter = rest_with_bias(Settings::robust(), bias, 30.0);
    let status = filter.status();
    assert!(status.resting);
    assert!(
        (status.gyro_bias_rad_per_s[2] - bias).abs() < 1e-4,
        "{:?}",
        status.gyro_bias_rad_per_s
    );
    assert!(status.gyro_bias_rad_per_s[0].abs() < 1e-9);
    let mut no_rest = Settings::robust();
    no_rest.robust.as_mut().unwrap().rest_bias = None;
    let status = rest_with_bias(no_rest, bias, 30.0).status();
    assert!(!status.resting && status.gyro_bias_rad_per_s == [0.0; 3]);
}

#[test]
fn zeta_learns_the_bias_from_the_gradient() {
    let bias = 0.5f64.to_radians();
    // ζ integrates the gradient's direction, so it needs Madgwick's full MARG gradient to
    // see a bias about up (heading-only mode feeds it the gravity part alone).
    let settings = Settings {
        beta_rad_per_s: 0.1,
        robust: Some(RobustSettings {
            heading_time_constant_s: None,
            rest_bias: None,
            zeta_rad_per_s2: 0.02,
            ..RobustSettings::default()
        }),
    };
    let status = rest_with_bias(settings, bias, 120.0).status();
    assert!(
        (status.gyro_bias_rad_per_s[2] - bias).abs() < 0.2 * bias,
        "{:?}",
        status.gyro_bias_rad_per_s
    );
}

/// Worst inclination error (rad) over a 20 s rest at a tilt with a 0.2 s, 30 m/s² shock,
/// and whether `accel_rejected` was set exactly during the shock.
fn shock(accel_rejection: Option<AccelRejectionSettings>) -> (f64, bool) {
    let truth = UnitQuaternion::from_euler_angles(0.2, 0.3, 0.0);
    let settings = Settings {
        beta_rad_per_s: 0.1,
        robust: Some(RobustSettings {
            accel_rejection,
            startup: None,
            ..RobustSettings::default()
        }),
    };
    let mut filter = Filter::<f64>::new(settings).unwrap();
    let (mut worst, mut flagged_exactly) = (0.0f64, true);
    for k in 0..2000 {
        let mut sample = reading(&truth, Vector3::zeros());
        let in_shock = (500..520).contains(&k);
        if in_shock {
            sample.accel_m_per_s2 += Vector3::new(30.0, 0.0, 0.0);
        }
        filter.update(k as f64 * DT, &sample).unwrap();
        flagged_exactly &= filter.status().accel_rejected == in_shock;
        worst = worst.max(inclination_error(&nwu(&filter), &truth));
    }
    (worst, flagged_exactly)
}

#[test]
fn accel_rejection_ignores_a_shock() {
    let (worst, flagged_exactly) = shock(Some(AccelRejectionSettings::default()));
    assert!(flagged_exactly);
    // The plain gradient step leaves the truth untouched while the shock is rejected.
    assert!(worst < 1.5 * 2.0 * 0.1 * DT, "{worst}");
    let (unprotected, flagged) = shock(None);
    assert!(
        !flagged && unprotected > 5.0 * worst,
        "without rejection {unprotected} vs {worst}"
    );
}

#[test]
fn gravity_time_constant_is_the_inclination_decay_time() {
    // A 3° tilt error at rest decays as exp(−t/τ) with the plain (unnormalised) step.
    let tau = 2.5;
    let truth = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.5);
    let settings = Settings {
        beta_rad_per_s: 0.01,
        robust: Some(RobustSettings {
            gravity_time_constant_s: Some(tau),
            accel_earth_lowpass_s: None,
            startup: None,
            ..RobustSettings::default()
        }),
    };
    let mut filter = Filter::<f64>::new(settings).unwrap();
    filter
        .update(0.0, &reading(&truth, Vector3::zeros()))
        .unwrap();
    let tilted = UnitQuaternion::from_euler_angles(3f64.to_radians(), 0.0, 0.0) * truth;
    filter.set_orientation(EarthFrame::Nwu, tilted);
    let initial = inclination_error(&nwu(&filter), &truth);
    for k in 1..=(tau / DT) as usize {
        filter
            .update(k as f64 * DT, &reading(&truth, Vector3::zeros()))
            .unwrap();
    }
    let ratio = inclination_error(&nwu(&filter), &truth) / initial;
    assert!(
        (ratio - (-1.0f64).exp()).abs() < 0.03,
        "decayed to {ratio} after τ"
    );
}
