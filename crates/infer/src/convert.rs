//! Network outputs to rotations, and rotations to training labels.
//!
//! Euler angles follow docs/conventions.md: intrinsic Z-Y′-X″, `R = Rz(z)·Ry(y)·Rx(x)`,
//! stored `[z, y, x]` in radians (nalgebra's `from_euler_angles(x, y, z)`).

use nalgebra::{UnitQuaternion, Vector3};

use crate::error::ConvertError;

/// The metadata value naming the Euler convention of every model output.
pub const EULER_CONVENTION: &str = "intrinsic_zyx_rad";

/// The rotation of Euler angles `[z, y, x]` (rad), intrinsic Z-Y′-X″.
pub fn rotation_from_euler_zyx(zyx: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(zyx[2], zyx[1], zyx[0])
}

/// Euler angles `[z, y, x]` (rad) of `rotation`, intrinsic Z-Y′-X″, z and x in (−π, π],
/// y in [−π/2, π/2].
pub fn euler_zyx(rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    let (x, y, z) = rotation.euler_angles();
    [z, y, x]
}

/// The hybrid's label for one IMU (paper, Eq. 3 gives `q_segment_sensor`): its
/// displacement from a reference mount, `delta = q_segment_sensor_reference⁻¹ ·
/// q_segment_sensor`, as Euler `[z, y, x]` (rad). mocapd's reference is the IMU's
/// calibration value (see `mocap_pipeline::Hybrid` for why).
pub fn displacement_label(
    q_segment_sensor_reference: &UnitQuaternion<f64>,
    q_segment_sensor: &UnitQuaternion<f64>,
) -> [f64; 3] {
    euler_zyx(&(q_segment_sensor_reference.inverse() * q_segment_sensor))
}

/// The hybrid's outputs (paper, method 1) as the sensor-to-segment rotations that replace
/// the calibration values in Eq. 2: `q_segment_sensor = q_segment_sensor_reference ·
/// delta` for each IMU, in the spec's output order ([`displacement_label`] inverted).
///
/// `outputs` has 3 values per IMU; `reference_mounts` and `q_segment_sensor` one per IMU.
pub fn segment_sensor_rotations(
    outputs: &[f32],
    reference_mounts: &[UnitQuaternion<f64>],
    q_segment_sensor: &mut [UnitQuaternion<f64>],
) -> Result<(), ConvertError> {
    check_len("outputs", outputs.len(), 3 * reference_mounts.len())?;
    check_len(
        "q_segment_sensor",
        q_segment_sensor.len(),
        reference_mounts.len(),
    )?;
    for (imu, (reference, out)) in reference_mounts
        .iter()
        .zip(q_segment_sensor.iter_mut())
        .enumerate()
    {
        *out = reference * rotation_from_euler_zyx(angles(outputs, imu)?);
    }
    Ok(())
}

/// The end-to-end outputs (paper, method 2) as joint rotations `q_parent_child`, one per
/// joint in the skeleton's joint order; `outputs` has 3 values per joint.
pub fn parent_child_rotations(
    outputs: &[f32],
    q_parent_child: &mut [UnitQuaternion<f64>],
) -> Result<(), ConvertError> {
    check_len("outputs", outputs.len(), 3 * q_parent_child.len())?;
    for (joint, out) in q_parent_child.iter_mut().enumerate() {
        *out = rotation_from_euler_zyx(angles(outputs, joint)?);
    }
    Ok(())
}

/// A residual joints model's answer for one joint (beyond the paper): the baseline's
/// rotation turned by the predicted correction, `q_parent_child = q_baseline · exp(g · r)`,
/// `r` a rotation vector (rad) in the child's frame and `g` the gain ([`gate_gain`]; 1
/// without a gate). A zero `r`, or a gain of 0, gives the baseline exactly.
pub fn residual_rotation(
    q_baseline: &UnitQuaternion<f64>,
    r: [f64; 3],
    gain: f64,
) -> UnitQuaternion<f64> {
    q_baseline * UnitQuaternion::from_scaled_axis(Vector3::from(r) * gain)
}

/// How much of its correction a residual model applies to a joint: `σ(logit)` lifted off a
/// floor `f` in [0, 1] chosen on validation trials, `max(0, (σ(logit) − f) / (1 − f))`, so
/// that a joint whose confidence is at or below the floor is the baseline exactly and a
/// fully open gate is still the whole correction; a floor of 1 leaves the joint at the
/// baseline always. 1 without a gate.
pub fn gate_gain(gate_logit: Option<f64>, floor: f64) -> f64 {
    match gate_logit {
        None => 1.0,
        Some(_) if floor >= 1.0 => 0.0,
        Some(logit) if floor <= 0.0 => sigmoid(logit),
        Some(logit) => ((sigmoid(logit) - floor) / (1.0 - floor)).max(0.0),
    }
}

/// The logistic function `1 / (1 + e^(−x))`, exactly 0 and 1 far out.
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn angles(outputs: &[f32], item: usize) -> Result<[f64; 3], ConvertError> {
    let mut zyx = [0.0; 3];
    for (axis, value) in zyx.iter_mut().enumerate() {
        let index = 3 * item + axis;
        let raw = outputs[index];
        if !raw.is_finite() {
            return Err(ConvertError::NotFinite { index, value: raw });
        }
        *value = f64::from(raw);
    }
    Ok(zyx)
}

fn check_len(what: &'static str, found: usize, expected: usize) -> Result<(), ConvertError> {
    if found == expected {
        Ok(())
    } else {
        Err(ConvertError::Length {
            what,
            found,
            expected,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Vector3;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn euler_order_is_z_then_y_then_x_about_the_moving_axes() {
        // Independent reference: compose the three elementary rotations by hand.
        let [z, y, x] = [0.7, -0.4, 1.9];
        let by_hand = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), z)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), y)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), x);
        let built = rotation_from_euler_zyx([z, y, x]);
        assert_relative_eq!(built.angle_to(&by_hand), 0.0, epsilon = 1e-12);
        let back = euler_zyx(&built);
        assert_relative_eq!(back.as_slice(), [z, y, x].as_slice(), epsilon = 1e-12);
        // A pure 90° yaw maps body-forward (x) to earth-left (y).
        let yaw = rotation_from_euler_zyx([FRAC_PI_2, 0.0, 0.0]);
        assert_relative_eq!(yaw * Vector3::x(), Vector3::y(), epsilon = 1e-12);
    }

    #[test]
    fn a_displacement_label_turns_back_into_the_same_mount() {
        let nominal = [
            rotation_from_euler_zyx([0.3, 0.1, -2.0]),
            rotation_from_euler_zyx([-1.0, 0.5, 0.2]),
        ];
        let actual = [
            rotation_from_euler_zyx([0.5, 0.0, -1.7]),
            rotation_from_euler_zyx([-1.2, 0.4, 0.6]),
        ];
        let outputs: Vec<f32> = nominal
            .iter()
            .zip(&actual)
            .flat_map(|(n, a)| displacement_label(n, a).map(|v| v as f32))
            .collect();
        let mut mounts = [UnitQuaternion::identity(); 2];
        segment_sensor_rotations(&outputs, &nominal, &mut mounts).unwrap();
        for (mount, truth) in mounts.iter().zip(&actual) {
            // f32 outputs carry ~1e-7 rad of rounding.
            assert!(mount.angle_to(truth) < 1e-6);
        }
    }

    #[test]
    fn a_residual_turns_the_baseline_in_the_child_frame_scaled_by_the_gate() {
        let baseline = rotation_from_euler_zyx([0.4, -0.2, 1.1]);
        // Zero correction, or a closed gate: the baseline, bit for bit.
        let ungated = gate_gain(None, 0.0);
        assert_eq!(residual_rotation(&baseline, [0.0; 3], ungated), baseline);
        let closed = residual_rotation(&baseline, [0.3, -0.2, 0.5], gate_gain(Some(-1e4), 0.0));
        assert_eq!(closed, baseline);
        // A quarter turn about the child's x axis, by hand; half of it at logit 0.
        let r = [FRAC_PI_2, 0.0, 0.0];
        let by_hand = baseline * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
        assert_relative_eq!(
            residual_rotation(&baseline, r, ungated).angle_to(&by_hand),
            0.0,
            epsilon = 1e-12
        );
        let half = baseline * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2 / 2.0);
        assert_relative_eq!(
            residual_rotation(&baseline, r, gate_gain(Some(0.0), 0.0)).angle_to(&half),
            0.0,
            epsilon = 1e-12
        );
        assert_eq!((sigmoid(-1e4), sigmoid(0.0), sigmoid(1e4)), (0.0, 0.5, 1.0));
    }

    #[test]
    fn a_gate_floor_leaves_unsure_joints_at_the_baseline_and_open_gates_whole() {
        // σ(0) = 0.5: at a floor of 0.5 the joint is the baseline, below it too.
        assert_eq!(gate_gain(Some(0.0), 0.5), 0.0);
        assert_eq!(gate_gain(Some(-2.0), 0.5), 0.0);
        // σ(ln 3) = 0.75: halfway from a floor of 0.5 to a fully open gate.
        assert_relative_eq!(gate_gain(Some(3f64.ln()), 0.5), 0.5, epsilon = 1e-12);
        assert_eq!(gate_gain(Some(1e4), 0.5), 1.0);
        // A floor of 1: the baseline, however sure the network is.
        assert_eq!(gate_gain(Some(1e4), 1.0), 0.0);
        // The gain grows with the confidence, continuously.
        let gains: Vec<f64> = (-40..=40)
            .map(|i| gate_gain(Some(f64::from(i) / 8.0), 0.3))
            .collect();
        assert!(gains.windows(2).all(|w| w[0] <= w[1]));
        assert!(gains.windows(2).all(|w| w[1] - w[0] < 0.05));
    }

    #[test]
    fn bad_outputs_are_typed_errors() {
        let mut joints = [UnitQuaternion::identity(); 2];
        assert_eq!(
            parent_child_rotations(&[0.0; 5], &mut joints),
            Err(ConvertError::Length {
                what: "outputs",
                found: 5,
                expected: 6
            })
        );
        let outputs = [0.0, 0.0, 0.0, 0.0, f32::NAN, 0.0];
        assert!(matches!(
            parent_child_rotations(&outputs, &mut joints),
            Err(ConvertError::NotFinite { index: 4, .. })
        ));
    }
}
