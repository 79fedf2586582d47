//! The robust mode's parts, each switched on and off, on synthetic readings whose true
//! orientation is known exactly.

mod common;

use common::*;
use mocap_fusion::{
    AccelRejectionSettings, DEFAULT_MADGWICK_BETA, EarthFrame, Filter, RobustSettings, Settings,
};
use nalgebra::{UnitQuaternion, Vector3};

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
            let status = filter.status();
            rejected_during &= (status.mag_rejected && status.mag_disturbed) || t < 30.02;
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
    // The reference is the undisturbed field: 49.2 µT, dip atan(45/20) = 66.0°.
    let mut filter = Filter::<f64>::new(Settings::robust()).unwrap();
    for k in 0..100 {
        filter
            .update(k as f64 * DT, &reading(&truth, Vector3::zeros()))
            .unwrap();
    }
    let reference = filter.status().mag_reference.unwrap();
    assert!((reference.magnitude_ut - field_nwu().norm()).abs() < 1e-9);
    assert!(
        (reference.dip_rad - (45.0f64 / 20.0).atan()).abs() < 1e-3,
        "{reference:?}"
    );
    assert!(!filter.status().mag_disturbed);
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
fn zeta_integrates_the_normalised_gradient_as_the_report_defines() {
    // Report eq. 47–48: ω_ε = 2 q̂* ⊗ ∇f̂ (the normalised gradient step), ω_b += ζ ω_ε Δt.
    // At the identity with gravity seen tilted towards +y, the gravity gradient (eq. 25–26)
    // is (0, −2a_y, 0, 0): its direction is (0, −1, 0, 0), so ω_ε = (−2, 0, 0) and one step
    // moves the bias by ζ·Δt·(−2, 0, 0). (With constant-magnitude updates, ζ chatters about
    // the bias instead of settling on it — one reason it is off by default; the rest
    // detector estimates the bias.)
    let zeta = 0.5;
    let settings = Settings {
        beta_rad_per_s: 0.1,
        robust: Some(RobustSettings {
            gravity_time_constant_s: None,
            accel_earth_lowpass_s: None,
            heading_time_constant_s: None,
            startup: None,
            rest_bias: None,
            zeta_rad_per_s2: zeta,
            mag_rejection: None,
            accel_rejection: None,
        }),
    };
    let mut filter = Filter::<f64>::new(settings).unwrap();
    let g = 9.80665;
    filter
        .update(
            0.0,
            &mocap_fusion::Sample::imu(Vector3::zeros(), Vector3::new(0.0, 0.0, g)),
        )
        .unwrap();
    assert_eq!(filter.status().gyro_bias_rad_per_s, [0.0; 3]);
    filter
        .update(
            DT,
            &mocap_fusion::Sample::imu(Vector3::zeros(), Vector3::new(0.0, 0.5 * g, g)),
        )
        .unwrap();
    let bias = filter.status().gyro_bias_rad_per_s;
    let expected = -2.0 * zeta * DT;
    assert!((bias[0] - expected).abs() < 1e-12, "{bias:?} vs {expected}");
    assert!(bias[1].abs() < 1e-12 && bias[2].abs() < 1e-12, "{bias:?}");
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
