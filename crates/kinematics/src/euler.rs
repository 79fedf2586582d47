//! The one Euler convention of the project (docs/conventions.md): intrinsic Z-Y′-X″,
//! `R = Rz(z) · Ry(y) · Rx(x)`, reported as `[z, y, x]` in degrees.
//!
//! Why this sequence: with T-pose-aligned segment frames its singular middle axis (y, left) is
//! the long axis of the arms — rotation about the bone, which the paper's protocol avoids —
//! and the flexion axis of the legs, which stays well below 90°; shoulder abduction (x) and
//! horizontal and elbow flexion (z) are outer axes, free of gimbal lock at any value.

use nalgebra::UnitQuaternion;

/// Wraps an angle in degrees to `(−180°, 180°]`. Non-finite input comes back unchanged.
pub fn wrap_deg(angle_deg: f64) -> f64 {
    let wrapped = angle_deg - 360.0 * (angle_deg / 360.0).round();
    // `round` leaves [-180, 180]; move the closed lower end to the upper one.
    if wrapped <= -180.0 {
        wrapped + 360.0
    } else {
        wrapped
    }
}

/// Euler angles `[z, y, x]` in degrees of a rotation, intrinsic Z-Y′-X″: z and x in
/// `(−180°, 180°]`, y in `[−90°, 90°]`. At the singularity (y = ±90°) the split between z and
/// x is arbitrary; the rotation they compose is still exact.
pub fn to_euler_zyx_deg(q: &UnitQuaternion<f64>) -> [f64; 3] {
    // nalgebra's (roll, pitch, yaw) are exactly (x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll).
    let (x, y, z) = q.euler_angles();
    [
        wrap_deg(z.to_degrees()),
        y.to_degrees(),
        wrap_deg(x.to_degrees()),
    ]
}

/// The rotation `Rz(z) · Ry(y) · Rx(x)` from Euler angles `[z, y, x]` in degrees (any values).
pub fn from_euler_zyx_deg(zyx_deg: [f64; 3]) -> UnitQuaternion<f64> {
    let [z, y, x] = zyx_deg;
    UnitQuaternion::from_euler_angles(x.to_radians(), y.to_radians(), z.to_radians())
}

/// The Euler-angle error `[z, y, x]` in degrees of an estimate against the truth, each
/// difference wrapped to `(−180°, 180°]` before anyone squares or averages it.
pub fn euler_error_deg(
    q_estimated: &UnitQuaternion<f64>,
    q_true: &UnitQuaternion<f64>,
) -> [f64; 3] {
    let estimated = to_euler_zyx_deg(q_estimated);
    let truth = to_euler_zyx_deg(q_true);
    std::array::from_fn(|axis| wrap_deg(estimated[axis] - truth[axis]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn wrap_has_a_half_open_range() {
        assert_eq!(wrap_deg(180.0), 180.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(540.0), 180.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
        assert_eq!(wrap_deg(359.0), -1.0);
        assert_eq!(wrap_deg(0.0), 0.0);
        assert!((wrap_deg(-179.5) + 179.5).abs() < 1e-12);
    }

    #[test]
    fn convention_is_intrinsic_z_then_y_then_x() {
        // Independent reference: compose the three elementary rotations explicitly.
        let (z, y, x) = (30.0_f64, -20.0_f64, 75.0_f64);
        let reference = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), z.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), y.to_radians())
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), x.to_radians());
        let q = from_euler_zyx_deg([z, y, x]);
        assert!(q.angle_to(&reference) < 1e-12);
        let back = to_euler_zyx_deg(&reference);
        for (got, want) in back.iter().zip([z, y, x]) {
            assert!((got - want).abs() < 1e-9, "{back:?}");
        }
    }

    #[test]
    fn elementary_rotations_land_on_their_own_axis() {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 100f64.to_radians());
        let e = to_euler_zyx_deg(&q);
        assert!((e[0] - 100.0).abs() < 1e-9 && e[1].abs() < 1e-9 && e[2].abs() < 1e-9);
        let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -170f64.to_radians());
        let e = to_euler_zyx_deg(&q);
        assert!(e[0].abs() < 1e-9 && e[1].abs() < 1e-9 && (e[2] + 170.0).abs() < 1e-9);
    }

    #[test]
    fn error_wraps_across_the_seam() {
        let estimated = from_euler_zyx_deg([179.0, 0.0, 0.0]);
        let truth = from_euler_zyx_deg([-179.0, 0.0, 0.0]);
        let e = euler_error_deg(&estimated, &truth);
        assert!((e[0] + 2.0).abs() < 1e-9, "{e:?}");
    }
}
