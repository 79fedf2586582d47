//! Synthetic readings with an exactly known orientation, shared by the behaviour tests.
#![allow(dead_code)] // each test binary uses its own subset

use mocap_fusion::{DEFAULT_MADGWICK_BETA, EarthFrame, Filter, Sample, Settings};
use nalgebra::{UnitQuaternion, Vector3};

pub const DT: f64 = 0.01;
pub const GRAVITY: f64 = 9.81;

/// Earth field in NWU, µT: 20 µT north, 45 µT down (dip ≈ 66°).
pub fn field_nwu() -> Vector3<f64> {
    Vector3::new(20.0, 0.0, -45.0)
}

/// What a perfect sensor at `q_nwu_sensor` rotating at `gyro` reads.
pub fn reading(q_nwu_sensor: &UnitQuaternion<f64>, gyro: Vector3<f64>) -> Sample<f64> {
    let to_sensor = q_nwu_sensor.inverse();
    Sample::marg(
        gyro,
        to_sensor * Vector3::new(0.0, 0.0, GRAVITY),
        to_sensor * field_nwu(),
    )
}

pub fn madgwick() -> Filter<f64> {
    Filter::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap()
}

pub fn nwu(filter: &Filter<f64>) -> UnitQuaternion<f64> {
    filter.orientation(EarthFrame::Nwu).expect("initialised")
}

/// Inclination error (rad): angle between the estimated and the true up in the sensor frame.
pub fn inclination_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    (estimate.inverse() * Vector3::z()).angle(&(truth.inverse() * Vector3::z()))
}
