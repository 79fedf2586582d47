//! Per-frame feature assembly: sensor readings in, one frame of the spec's layout out.
//!
//! The dataset export and the running estimators both call [`FeatureSpec::write_frame`],
//! so a frame is laid out by one piece of code whether it trains or serves a model.

use nalgebra::{UnitQuaternion, Vector3};

use crate::error::FeatureError;
use crate::spec::{FeatureSpec, OrientationFeature};

/// One IMU's readings at a frame time, in its own sensor frame, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuReading {
    /// Specific force (m/s²); at rest it reads +9.80665 along earth-up.
    pub acc_mps2: Vector3<f64>,
    /// Angular rate (rad/s).
    pub gyr_radps: Vector3<f64>,
    /// Magnetic field (µT).
    pub mag_ut: Vector3<f64>,
    /// Die temperature (°C).
    pub temp_c: f64,
    /// Fused orientation, sensor to earth (ENU); read only by the orientation feature.
    pub q_earth_sensor: UnitQuaternion<f64>,
}

impl Default for ImuReading {
    /// A level sensor at rest in a 50 µT field pointing north and down, at 25 °C.
    fn default() -> Self {
        Self {
            acc_mps2: Vector3::new(0.0, 0.0, 9.80665),
            gyr_radps: Vector3::zeros(),
            mag_ut: Vector3::new(0.0, 20.0, -45.0),
            temp_c: 25.0,
            q_earth_sensor: UnitQuaternion::identity(),
        }
    }
}

impl FeatureSpec {
    /// Writes one frame in this spec's per-frame layout.
    ///
    /// `imus` holds every IMU the spec reads, segment-major (segment 0's IMU 0, its IMU 1,
    /// segment 1's IMU 0, ...); the root is `imus[0]`, the head's first sensor.
    /// `ir_gap_mm` holds one reading per segment; `None` (a missing reading) becomes the
    /// spec's `ir_fill_mm` and nothing else marks it. `out` has `channels_per_frame` values.
    pub fn write_frame(
        &self,
        imus: &[ImuReading],
        ir_gap_mm: &[Option<f64>],
        out: &mut [f32],
    ) -> Result<(), FeatureError> {
        check_len("imus", imus.len(), self.imu_count())?;
        let segments = self.skeleton().segments().len();
        check_len("ir_gap_mm", ir_gap_mm.len(), segments)?;
        check_len("frame", out.len(), self.channels_per_frame())?;

        let params = self.params();
        let q_root_earth = imus[0].q_earth_sensor.inverse();
        let mut slot = 0;
        let mut put = |value: f64, out: &mut [f32]| -> Result<(), FeatureError> {
            if !value.is_finite() {
                return Err(FeatureError::NotFinite {
                    channel: self.channels()[slot].clone(),
                    value,
                });
            }
            out[slot] = value as f32;
            slot += 1;
            Ok(())
        };
        for (segment, segment_imus) in imus.chunks_exact(params.imus_per_segment).enumerate() {
            for imu in segment_imus {
                let vectors = [&imu.acc_mps2, &imu.gyr_radps, &imu.mag_ut];
                for value in vectors.into_iter().flat_map(|v| v.iter()) {
                    put(*value, out)?;
                }
                put(imu.temp_c, out)?;
                if params.orientation == OrientationFeature::RelativeToRoot {
                    let q_root_sensor = q_root_earth * imu.q_earth_sensor;
                    // q and -q are one rotation; w >= 0 keeps the feature continuous.
                    let q = q_root_sensor.quaternion();
                    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
                    for value in [q.w, q.i, q.j, q.k] {
                        put(sign * value, out)?;
                    }
                }
            }
            if params.ir {
                let gap = ir_gap_mm[segment].unwrap_or(f64::from(params.ir_fill_mm));
                put(gap, out)?;
            }
        }
        Ok(())
    }
}

pub(crate) fn check_len(
    what: &'static str,
    found: usize,
    expected: usize,
) -> Result<(), FeatureError> {
    if found == expected {
        Ok(())
    } else {
        Err(FeatureError::Length {
            what,
            found,
            expected,
        })
    }
}
