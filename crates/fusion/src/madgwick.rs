//! The textbook equations of Madgwick's 2010 report ("An efficient orientation filter for
//! inertial and inertial/magnetic sensor arrays"; Madgwick, Harrison, Vaidyanathan 2011).
//!
//! Orientation `q = q_nwu_sensor = [w, x, y, z]` maps sensor vectors to the NWU earth frame
//! (`v_nwu = q ⊗ v ⊗ q*`); the report writes the same quaternion as `^S_E q̂` with
//! `q1..q4 = w, x, y, z`. Everything here is plain scalar arithmetic: no allocation, no
//! branches beyond the degenerate-input checks.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use crate::Real;

/// `v / ‖v‖`, or `None` for a zero or non-finite vector (that correction is then skipped).
#[inline(always)]
pub(crate) fn unit<T: Real>(v: &Vector3<T>) -> Option<Vector3<T>> {
    unit_and_norm(v).map(|(unit, _)| unit)
}

/// `(v / ‖v‖, ‖v‖)` with one reciprocal square root, or `None` as for [`unit`].
#[inline(always)]
pub(crate) fn unit_and_norm<T: Real>(v: &Vector3<T>) -> Option<(Vector3<T>, T)> {
    let norm_sq = v.x * v.x + v.y * v.y + v.z * v.z;
    if norm_sq > T::zero() && norm_sq.is_finite() {
        let inverse = norm_sq.inv_sqrt();
        Some((v * inverse, norm_sq * inverse))
    } else {
        None
    }
}

/// Report eq. 11–12: the rate of change of orientation measured by the gyroscope,
/// `q̇_ω = ½ q ⊗ [0, ω]`.
#[inline(always)]
pub(crate) fn gyro_rate<T: Real>(q: &Quaternion<T>, gyro: &Vector3<T>) -> Quaternion<T> {
    let half = T::of(0.5);
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let (gx, gy, gz) = (gyro.x, gyro.y, gyro.z);
    Quaternion::new(
        half * (-x * gx - y * gy - z * gz),
        half * (w * gx + y * gz - z * gy),
        half * (w * gy - x * gz + z * gx),
        half * (w * gz + x * gy - y * gx),
    )
}

/// Report eq. 25–26 and 34: `J_gᵀ f_g`, the gradient of the accelerometer objective
/// `f_g = q* ⊗ [0,0,0,1] ⊗ q − â` (earth-up seen in the sensor frame minus the measured
/// direction). `accel_unit` must be a unit vector.
#[inline(always)]
pub(crate) fn gravity_gradient<T: Real>(
    q: &Quaternion<T>,
    accel_unit: &Vector3<T>,
) -> Quaternion<T> {
    let two = T::of(2.0);
    let four = T::of(4.0);
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let f1 = two * (x * z - w * y) - accel_unit.x;
    let f2 = two * (w * x + y * z) - accel_unit.y;
    let f3 = two * (T::of(0.5) - x * x - y * y) - accel_unit.z;
    Quaternion::new(
        -two * y * f1 + two * x * f2,
        two * z * f1 + two * w * f2 - four * x * f3,
        -two * w * f1 + two * z * f2 - four * y * f3,
        two * x * f1 + two * y * f2,
    )
}

/// Report eq. 45: `h = q ⊗ [0, m] ⊗ q*`, a sensor vector seen in the earth frame
/// (`q` must be a unit quaternion).
#[inline(always)]
pub(crate) fn to_earth<T: Real>(q: &Quaternion<T>, v: &Vector3<T>) -> Vector3<T> {
    let one = T::one();
    let two = T::of(2.0);
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    Vector3::new(
        (one - two * (y * y + z * z)) * v.x
            + two * (x * y - w * z) * v.y
            + two * (x * z + w * y) * v.z,
        two * (x * y + w * z) * v.x
            + (one - two * (x * x + z * z)) * v.y
            + two * (y * z - w * x) * v.z,
        two * (x * z - w * y) * v.x
            + two * (y * z + w * x) * v.y
            + (one - two * (x * x + y * y)) * v.z,
    )
}

/// Report eq. 29–30 with eq. 45–46: `J_bᵀ f_b`, the gradient of the magnetometer objective
/// with the reference direction `b = [0, bx, 0, bz]` taken from the measured field itself,
/// `h = q ⊗ m ⊗ q*` ([`to_earth`] of `mag_unit`, passed in as `field_earth`):
/// `bx = √(hx² + hy²)`, `bz = hz`. The objective is written with `2·bx` and `2·bz` as the
/// report does — the factor-of-two slip of many C ports (passing `bx` where the report has
/// `2·bx`) would make the true orientation a non-stationary point.
#[inline(always)]
pub(crate) fn magnetic_gradient<T: Real>(
    q: &Quaternion<T>,
    mag_unit: &Vector3<T>,
    field_earth: &Vector3<T>,
) -> Quaternion<T> {
    let h = field_earth;
    magnetic_gradient_towards(q, mag_unit, (h.x * h.x + h.y * h.y).sqrt(), h.z)
}

/// Report eq. 29–30 for a given reference direction `b = [0, bx, 0, bz]` (NWU).
#[inline(always)]
fn magnetic_gradient_towards<T: Real>(
    q: &Quaternion<T>,
    mag_unit: &Vector3<T>,
    bx: T,
    bz: T,
) -> Quaternion<T> {
    let two = T::of(2.0);
    let four = T::of(4.0);
    let half = T::of(0.5);
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let f4 = two * bx * (half - y * y - z * z) + two * bz * (x * z - w * y) - mag_unit.x;
    let f5 = two * bx * (x * y - w * z) + two * bz * (w * x + y * z) - mag_unit.y;
    let f6 = two * bx * (w * y + x * z) + two * bz * (half - x * x - y * y) - mag_unit.z;
    Quaternion::new(
        -two * bz * y * f4 + (-two * bx * z + two * bz * x) * f5 + two * bx * y * f6,
        two * bz * z * f4
            + (two * bx * y + two * bz * w) * f5
            + (two * bx * z - four * bz * x) * f6,
        (-four * bx * y - two * bz * w) * f4
            + (two * bx * x + two * bz * z) * f5
            + (two * bx * w - four * bz * y) * f6,
        (-four * bx * z + two * bz * x) * f4
            + (-two * bx * w + two * bz * y) * f5
            + two * bx * x * f6,
    )
}

/// `g / ‖g‖`, or `None` when the gradient vanishes or is not finite (the step then falls
/// back to the gyroscope alone, report eq. 42 with the correction term dropped).
#[inline(always)]
pub(crate) fn normalised_step<T: Real>(gradient: &Quaternion<T>) -> Option<Quaternion<T>> {
    let norm_sq = gradient.norm_squared();
    if norm_sq > T::zero() && norm_sq.is_finite() {
        Some(gradient * norm_sq.inv_sqrt())
    } else {
        None
    }
}

/// Report eq. 43 followed by renormalisation: `q ← (q + q̇ Δt) / ‖·‖`. Keeps the old
/// orientation if the sum degenerates (it cannot with finite inputs and `Δt > 0`).
#[inline(always)]
pub(crate) fn integrate<T: Real>(q: &mut Quaternion<T>, rate: &Quaternion<T>, dt: T) {
    let next = *q + rate * dt;
    let norm_sq = next.norm_squared();
    if norm_sq > T::zero() && norm_sq.is_finite() {
        *q = next * norm_sq.inv_sqrt();
    }
}

/// The e-compass (TRIAD) orientation `q_nwu_sensor` from one accelerometer and one
/// magnetometer reading: up is the accelerometer's direction, west is up × field, north is
/// west × up. `None` when either is degenerate or they are parallel.
pub(crate) fn ecompass<T: Real>(accel: &Vector3<T>, mag: &Vector3<T>) -> Option<UnitQuaternion<T>> {
    let up = unit(accel)?;
    let west = up.cross(&unit(mag)?);
    // Field (almost) parallel to gravity: no heading information.
    if west.norm_squared() < T::of(1e-8) {
        return None;
    }
    let west = west.normalize();
    let north = west.cross(&up);
    // Rows of R_nwu_sensor are the earth axes written in sensor coordinates.
    let r_nwu_sensor = Matrix3::from_rows(&[north.transpose(), west.transpose(), up.transpose()]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(r_nwu_sensor),
    ))
}

/// Inclination only: the smallest rotation taking the sensor's measured up to earth-up
/// (heading zero). `None` for a degenerate accelerometer reading.
pub(crate) fn tilt<T: Real>(accel: &Vector3<T>) -> Option<UnitQuaternion<T>> {
    let up = unit(accel)?;
    Some(
        UnitQuaternion::rotation_between(&up, &Vector3::z()).unwrap_or_else(|| {
            // Upside down: any half turn about a horizontal axis.
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), T::pi())
        }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Vector4, Vector6};
    use proptest::prelude::*;

    /// Earth field in NWU for a dip of 60°, unit length.
    fn field_nwu() -> Vector3<f64> {
        Vector3::new(0.5, 0.0, -(3.0f64.sqrt()) / 2.0)
    }

    #[test]
    fn true_orientation_is_a_stationary_point_of_both_objectives() {
        let q_nwu_sensor = UnitQuaternion::from_euler_angles(0.4, -0.3, 1.9);
        let accel = q_nwu_sensor.inverse() * Vector3::z();
        let mag = q_nwu_sensor.inverse() * field_nwu();
        let q = *q_nwu_sensor.quaternion();
        assert!(gravity_gradient(&q, &accel).norm() < 1e-14);
        assert!(magnetic_gradient(&q, &mag, &to_earth(&q, &mag)).norm() < 1e-14);
    }

    #[test]
    fn factor_of_two_slip_would_move_the_stationary_point() {
        // The reference direction taken from the field is the field itself ...
        let q_nwu_sensor = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let q = *q_nwu_sensor.quaternion();
        let mag = q_nwu_sensor.inverse() * field_nwu();
        let h = to_earth(&q, &mag);
        let (bx, bz) = ((h.x * h.x + h.y * h.y).sqrt(), h.z);
        assert_relative_eq!(Vector3::new(bx, 0.0, bz), field_nwu(), epsilon = 1e-12);
        // ... so the correct gradient vanishes at the truth, while the C ports' slip
        // (`bx` passed where the report has `2·bx`, i.e. half the reference) pulls away.
        assert!(magnetic_gradient(&q, &mag, &to_earth(&q, &mag)).norm() < 1e-14);
        let slipped = magnetic_gradient_towards(&q, &mag, bx / 2.0, bz / 2.0);
        assert!(slipped.norm() > 1e-3, "{}", slipped.norm());
    }

    #[test]
    fn gradient_descends_the_objective() {
        let q_true = UnitQuaternion::from_euler_angles(0.4, -0.3, 1.9);
        let accel = q_true.inverse() * Vector3::z();
        let mag = q_true.inverse() * field_nwu();
        let q_off = UnitQuaternion::from_euler_angles(0.45, -0.25, 1.8);
        let mut q = *q_off.quaternion();
        let step = normalised_step(
            &(gravity_gradient(&q, &accel) + magnetic_gradient(&q, &mag, &to_earth(&q, &mag))),
        )
        .unwrap();
        integrate(&mut q, &(-step), 0.01);
        let after = UnitQuaternion::new_unchecked(q).angle_to(&q_true);
        assert!(after < q_off.angle_to(&q_true), "{after}");
    }

    #[test]
    fn ecompass_recovers_the_orientation() {
        let q_nwu_sensor = UnitQuaternion::from_euler_angles(0.7, 0.2, -2.5);
        let accel = q_nwu_sensor.inverse() * Vector3::new(0.0, 0.0, 9.81);
        let mag = q_nwu_sensor.inverse() * (field_nwu() * 48.0);
        let q = ecompass(&accel, &mag).unwrap();
        assert!(q.angle_to(&q_nwu_sensor) < 1e-12);
        assert!(ecompass(&accel, &Vector3::zeros()).is_none());
        assert!(ecompass(&accel, &accel).is_none());
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert!(unit(&Vector3::new(0.0f32, 0.0, 0.0)).is_none());
        assert!(unit(&Vector3::new(f32::NAN, 0.0, 1.0)).is_none());
        assert!(unit(&Vector3::new(f64::INFINITY, 0.0, 1.0)).is_none());
        assert!(normalised_step(&Quaternion::<f64>::new(0.0, 0.0, 0.0, 0.0)).is_none());
        let tilted = tilt(&Vector3::new(0.0, 0.0, -9.81)).unwrap();
        assert_relative_eq!(
            tilted * Vector3::new(0.0, 0.0, -1.0),
            Vector3::z(),
            epsilon = 1e-12
        );
    }

    /// The report's objective (eq. 25 and 29) written plainly, for a numerical Jacobian.
    fn objective(
        q: &Vector4<f64>,
        a: &Vector3<f64>,
        m: &Vector3<f64>,
        bx: f64,
        bz: f64,
    ) -> Vector6<f64> {
        let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
        Vector6::new(
            2.0 * (x * z - w * y) - a.x,
            2.0 * (w * x + y * z) - a.y,
            2.0 * (0.5 - x * x - y * y) - a.z,
            2.0 * bx * (0.5 - y * y - z * z) + 2.0 * bz * (x * z - w * y) - m.x,
            2.0 * bx * (x * y - w * z) + 2.0 * bz * (w * x + y * z) - m.y,
            2.0 * bx * (w * y + x * z) + 2.0 * bz * (0.5 - x * x - y * y) - m.z,
        )
    }

    fn unit_vector() -> impl Strategy<Value = Vector3<f64>> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
            .prop_filter("not too short", |(x, y, z)| x * x + y * y + z * z > 0.01)
            .prop_map(|(x, y, z)| Vector3::new(x, y, z).normalize())
    }

    proptest! {
        /// The hand-expanded `Jᵀf` equals the gradient of `½‖f‖²` by central differences.
        #[test]
        fn gradient_matches_numerical_differentiation(
            euler in (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64),
            a in unit_vector(),
            m in unit_vector(),
        ) {
            let q_unit = UnitQuaternion::from_euler_angles(euler.0, euler.1, euler.2);
            let q = *q_unit.quaternion();
            let h = to_earth(&q, &m);
            let (bx, bz) = ((h.x * h.x + h.y * h.y).sqrt(), h.z);
            let analytic = gravity_gradient(&q, &a) + magnetic_gradient(&q, &m, &h);
            let at = Vector4::new(q.w, q.i, q.j, q.k);
            let cost = |p: &Vector4<f64>| 0.5 * objective(p, &a, &m, bx, bz).norm_squared();
            let step = 1e-6;
            for (k, got) in [analytic.w, analytic.i, analytic.j, analytic.k].into_iter().enumerate() {
                let offset = Vector4::ith(k, step);
                let numeric = (cost(&(at + offset)) - cost(&(at - offset))) / (2.0 * step);
                prop_assert!((got - numeric).abs() < 1e-6, "component {}: {} vs {}", k, got, numeric);
            }
        }

        /// `to_earth` is nalgebra's rotation, and `inv_sqrt` is `1/√x` to f32 precision.
        #[test]
        fn fast_paths_match_plain_references(
            euler in (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64),
            v in unit_vector(),
            x in 1e-6..1e6f64,
        ) {
            let q = UnitQuaternion::from_euler_angles(euler.0, euler.1, euler.2);
            prop_assert!((to_earth(q.quaternion(), &v) - q * v).norm() < 1e-14);
            let approx = f64::from((x as f32).inv_sqrt());
            prop_assert!((approx * (x as f32 as f64).sqrt() - 1.0).abs() < 1e-6, "{} at {}", approx, x);
        }
    }
}
