//! Sensor error models: what turns the true angular velocity, specific force and magnetic
//! field at a sensor into the numbers its IMU reports.
//!
//! Levels follow GlobalPose/PNP's noise model (../shared/GARMENT.md): white noise of
//! 0.005 rad/s (gyroscope) and 0.05 m/s² (accelerometer) per sample, bias random walks,
//! plus what a garment adds: temperature-dependent bias with a temperature that drifts as
//! the garment warms up on the body, and a magnetometer with hard- and soft-iron distortion.

use nalgebra::{Matrix3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::signal::RandomSignal;

/// Error levels of the simulated IMUs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuErrors {
    /// Gyroscope white noise per sample, rad/s.
    pub gyro_noise: f64,
    /// Standard deviation of the gyroscope's initial bias, rad/s.
    pub gyro_bias: f64,
    /// Gyroscope bias random walk, rad/s/√s.
    pub gyro_bias_walk: f64,
    /// Gyroscope bias temperature coefficient (standard deviation per axis), rad/s/°C.
    pub gyro_temp_coeff: f64,
    /// Accelerometer white noise per sample, m/s².
    pub accel_noise: f64,
    /// Standard deviation of the accelerometer's initial bias, m/s².
    pub accel_bias: f64,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias_walk: f64,
    /// Accelerometer bias temperature coefficient, m/s²/°C.
    pub accel_temp_coeff: f64,
    /// Accelerometer and gyroscope scale-factor error (standard deviation), fraction.
    pub scale_error: f64,
    /// Magnetometer white noise per sample, µT.
    pub mag_noise: f64,
    /// Hard-iron offset (standard deviation per axis), µT.
    pub hard_iron: f64,
    /// Soft-iron distortion (standard deviation of each matrix element off identity).
    pub soft_iron: f64,
    /// Temperature sensor noise, °C.
    pub temp_noise: f64,
    /// IR proximity noise, mm.
    pub ir_noise_mm: f64,
}

impl Default for ImuErrors {
    fn default() -> Self {
        Self {
            gyro_noise: 0.005,
            gyro_bias: 0.008,
            gyro_bias_walk: 2e-5,
            gyro_temp_coeff: 3e-4,
            accel_noise: 0.05,
            accel_bias: 0.05,
            accel_bias_walk: 2e-4,
            accel_temp_coeff: 2e-3,
            scale_error: 0.005,
            mag_noise: 0.4,
            hard_iron: 1.5,
            soft_iron: 0.015,
            temp_noise: 0.05,
            ir_noise_mm: 0.8,
        }
    }
}

/// The temperature one garment piece's sensors see: ambient at first, warming towards skin
/// temperature with a time constant of minutes, with slow fluctuations.
#[derive(Debug, Clone)]
pub struct Temperature {
    ambient_c: f64,
    skin_c: f64,
    tau_s: f64,
    /// How warm the garment already was at the start (0 = ambient, 1 = skin).
    warm_start: f64,
    fluctuation: RandomSignal,
}

impl Temperature {
    /// Draw a temperature history for a trial of `duration` s in a room at `ambient_c` °C
    /// (one room per trial: every node of a garment starts from the same ambient).
    pub fn new(rng: &mut ChaCha8Rng, ambient_c: f64, duration: f64) -> Self {
        Self {
            ambient_c,
            skin_c: rng.random_range(29.0..33.0),
            tau_s: rng.random_range(300.0..900.0),
            warm_start: rng.random_range(0.0..0.7),
            fluctuation: RandomSignal::new(rng, 0.3, 30.0, duration + 2.0),
        }
    }

    /// Temperature at time `t`, °C.
    pub fn at(&self, t: f64) -> f64 {
        let warmth = 1.0 - (1.0 - self.warm_start) * (-t / self.tau_s).exp();
        self.ambient_c + (self.skin_c - self.ambient_c) * warmth + self.fluctuation.at(t)
    }

    /// Reference temperature of the biases' temperature dependence, °C.
    pub fn reference_c(&self) -> f64 {
        25.0
    }
}

/// One IMU's error state.
#[derive(Debug, Clone)]
pub struct ImuModel {
    errors: ImuErrors,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    gyro_temp: Vector3<f64>,
    accel_temp: Vector3<f64>,
    gyro_scale: Vector3<f64>,
    accel_scale: Vector3<f64>,
    hard_iron: Vector3<f64>,
    soft_iron: Matrix3<f64>,
    rng: ChaCha8Rng,
}

/// One IMU reading, SI units (what the wire carries).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Accelerometer, m/s².
    pub accel: Vector3<f64>,
    /// Gyroscope, rad/s.
    pub gyro: Vector3<f64>,
    /// Magnetometer, µT.
    pub mag: Vector3<f64>,
    /// Temperature, °C.
    pub temperature_c: f64,
}

fn normal3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    Vector3::from_fn(|_, _| {
        sigma * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
    })
}

impl ImuModel {
    /// Draw one IMU's fixed errors; `rng` is then used for its noise.
    pub fn new(mut rng: ChaCha8Rng, errors: ImuErrors) -> Self {
        let soft = normal3(&mut rng, errors.soft_iron);
        let shear = normal3(&mut rng, errors.soft_iron * 0.5);
        let soft_iron = Matrix3::new(
            1.0 + soft.x,
            shear.x,
            shear.y, //
            shear.x,
            1.0 + soft.y,
            shear.z, //
            shear.y,
            shear.z,
            1.0 + soft.z,
        );
        Self {
            gyro_bias: normal3(&mut rng, errors.gyro_bias),
            accel_bias: normal3(&mut rng, errors.accel_bias),
            gyro_temp: normal3(&mut rng, errors.gyro_temp_coeff),
            accel_temp: normal3(&mut rng, errors.accel_temp_coeff),
            gyro_scale: Vector3::repeat(1.0) + normal3(&mut rng, errors.scale_error),
            accel_scale: Vector3::repeat(1.0) + normal3(&mut rng, errors.scale_error),
            hard_iron: normal3(&mut rng, errors.hard_iron),
            soft_iron,
            errors,
            rng,
        }
    }

    /// The reading for the true angular velocity (sensor frame, rad/s), specific force
    /// (sensor frame, m/s²) and magnetic field (sensor frame, µT) at temperature
    /// `temperature_c` (°C, `reference_c` is where the temperature bias vanishes); `dt` s
    /// since the previous reading advances the bias random walks.
    pub fn read(
        &mut self,
        dt: f64,
        omega: Vector3<f64>,
        specific_force: Vector3<f64>,
        field: Vector3<f64>,
        temperature_c: f64,
        reference_c: f64,
    ) -> Reading {
        let e = self.errors;
        let walk = dt.max(0.0).sqrt();
        self.gyro_bias += normal3(&mut self.rng, e.gyro_bias_walk * walk);
        self.accel_bias += normal3(&mut self.rng, e.accel_bias_walk * walk);
        let dtemp = temperature_c - reference_c;
        let gyro = omega.component_mul(&self.gyro_scale)
            + self.gyro_bias
            + self.gyro_temp * dtemp
            + normal3(&mut self.rng, e.gyro_noise);
        let accel = specific_force.component_mul(&self.accel_scale)
            + self.accel_bias
            + self.accel_temp * dtemp
            + normal3(&mut self.rng, e.accel_noise);
        let mag = self.soft_iron * field + self.hard_iron + normal3(&mut self.rng, e.mag_noise);
        let temp_noise: f64 = StandardNormal.sample(&mut self.rng);
        Reading {
            accel,
            gyro,
            mag,
            temperature_c: temperature_c + e.temp_noise * temp_noise,
        }
    }

    /// An IR proximity reading of the gap `gap_mm`: noisy, clamped to the sensor's range.
    pub fn read_ir(&mut self, gap_mm: f64) -> f64 {
        let noise: f64 = StandardNormal.sample(&mut self.rng);
        (gap_mm + self.errors.ir_noise_mm * noise).clamp(0.0, 80.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_and_bias_have_their_levels() {
        let errors = ImuErrors::default();
        let mut imu = ImuModel::new(ChaCha8Rng::seed_from_u64(3), errors);
        let n = 20_000;
        let mut sum = Vector3::zeros();
        let mut sq = Vector3::zeros();
        for _ in 0..n {
            let r = imu.read(
                0.0,
                Vector3::zeros(),
                Vector3::new(0.0, 0.0, 9.81),
                Vector3::zeros(),
                25.0,
                25.0,
            );
            sum += r.gyro;
            sq += r.gyro.component_mul(&r.gyro);
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean.component_mul(&mean);
        for k in 0..3 {
            assert!(
                (var[k].sqrt() - errors.gyro_noise).abs() < 0.0003,
                "sd {}",
                var[k].sqrt()
            );
            assert!((mean[k] - imu.gyro_bias[k]).abs() < 1e-4);
        }
    }

    #[test]
    fn temperature_warms_towards_skin() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let temp = Temperature::new(&mut rng, 21.0, 4000.0);
        assert!(temp.at(3600.0) > temp.at(0.0) + 2.0);
        assert!(temp.at(3600.0) < 34.0);
    }
}
