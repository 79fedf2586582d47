//! Earth frames and the conversion at the filter's boundary.

use nalgebra::{Quaternion, UnitQuaternion};

use crate::Real;

/// The earth frame an orientation is expressed in. The filter runs natively in
/// [`EarthFrame::Nwu`]; [`EarthFrame::Enu`] is the project's frame for files and outputs
/// (docs/conventions.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EarthFrame {
    /// x magnetic north, y west, z up: Madgwick's native frame.
    Nwu,
    /// x east, y north, z up: `q_enu_sensor = q_z(+90°) ⊗ q_nwu_sensor`.
    Enu,
}

impl EarthFrame {
    /// Re-expresses `q_nwu_sensor` (sensor to NWU) as sensor to `self`.
    pub fn from_nwu<T: Real>(self, q_nwu_sensor: UnitQuaternion<T>) -> UnitQuaternion<T> {
        match self {
            EarthFrame::Nwu => q_nwu_sensor,
            EarthFrame::Enu => q_enu_nwu() * q_nwu_sensor,
        }
    }

    /// Re-expresses `q_frame_sensor` (sensor to `self`) as sensor to NWU.
    pub fn to_nwu<T: Real>(self, q_frame_sensor: UnitQuaternion<T>) -> UnitQuaternion<T> {
        match self {
            EarthFrame::Nwu => q_frame_sensor,
            EarthFrame::Enu => q_enu_nwu().inverse() * q_frame_sensor,
        }
    }
}

/// `q_z(+90°)`: maps NWU vectors to ENU (north, NWU x, becomes ENU y).
fn q_enu_nwu<T: Real>() -> UnitQuaternion<T> {
    let half = T::of(std::f64::consts::FRAC_1_SQRT_2);
    UnitQuaternion::new_unchecked(Quaternion::new(half, T::zero(), T::zero(), half))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector3;

    #[test]
    fn north_in_nwu_is_y_in_enu() {
        let identity = UnitQuaternion::<f64>::identity();
        let q_enu_sensor = EarthFrame::Enu.from_nwu(identity);
        // The sensor's x axis points north (NWU x), which is ENU +y.
        let north_enu = q_enu_sensor * Vector3::x();
        assert_relative_eq!(north_enu, Vector3::y(), epsilon = 1e-15);
        // West (NWU +y) is ENU -x.
        assert_relative_eq!(q_enu_sensor * Vector3::y(), -Vector3::x(), epsilon = 1e-15);
        assert_relative_eq!(q_enu_sensor * Vector3::z(), Vector3::z(), epsilon = 1e-15);
    }

    #[test]
    fn round_trip_is_identity() {
        let q_nwu_sensor = UnitQuaternion::from_euler_angles(0.3f32, -0.7, 2.1);
        let back = EarthFrame::Enu.to_nwu(EarthFrame::Enu.from_nwu(q_nwu_sensor));
        assert!(back.angle_to(&q_nwu_sensor) < 1e-6);
        assert_eq!(EarthFrame::Nwu.from_nwu(q_nwu_sensor), q_nwu_sensor);
    }
}
