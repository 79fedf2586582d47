//! Euler conversions both ways, away from the singularity, and the geodesic angle against
//! nalgebra's angle of the relative rotation.

use mocap_kinematics::{
    euler_error_deg, from_euler_zyx_deg, geodesic_angle, to_euler_zyx_deg, wrap_deg,
};
use proptest::prelude::*;

/// How close to the pitch singularity (y = ±90°) the round trips go.
const MARGIN_DEG: f64 = 1.0;

fn angles() -> impl Strategy<Value = [f64; 3]> {
    (
        -179.999..180.0f64,
        (-90.0 + MARGIN_DEG)..(90.0 - MARGIN_DEG),
        -179.999..180.0f64,
    )
        .prop_map(|(z, y, x)| [z, y, x])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn angles_round_trip(zyx in angles()) {
        let back = to_euler_zyx_deg(&from_euler_zyx_deg(zyx));
        for axis in 0..3 {
            prop_assert!(wrap_deg(back[axis] - zyx[axis]).abs() < 1e-9, "{zyx:?} -> {back:?}");
        }
    }

    #[test]
    fn rotations_round_trip(zyx in angles(), dz in -360.0..360.0f64) {
        // Any rotation: angles outside the principal ranges are folded back.
        let q = from_euler_zyx_deg([zyx[0] + dz, zyx[1], zyx[2] - dz]);
        let e = to_euler_zyx_deg(&q);
        prop_assert!(e.iter().all(|a| *a > -180.0 && *a <= 180.0));
        prop_assert!(from_euler_zyx_deg(e).angle_to(&q) < 1e-9);
    }

    #[test]
    fn euler_error_of_a_rotation_against_itself_is_zero(zyx in angles()) {
        let q = from_euler_zyx_deg(zyx);
        prop_assert!(euler_error_deg(&q, &q).iter().all(|e| e.abs() < 1e-9));
    }

    #[test]
    fn geodesic_angle_is_the_relative_rotation_angle(a in angles(), b in angles()) {
        let (qa, qb) = (from_euler_zyx_deg(a), from_euler_zyx_deg(b));
        let reference = (qa.inverse() * qb).angle();
        prop_assert!((geodesic_angle(&qa, &qb) - reference).abs() < 1e-7);
    }

    #[test]
    fn wrapping_lands_in_range_and_keeps_the_angle(angle in -1e4..1e4f64) {
        let wrapped = wrap_deg(angle);
        prop_assert!(wrapped > -180.0 && wrapped <= 180.0);
        let turns = (angle - wrapped) / 360.0;
        prop_assert!((turns - turns.round()).abs() < 1e-9);
    }
}
