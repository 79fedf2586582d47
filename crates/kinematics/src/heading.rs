//! Heading reset: re-align every IMU's heading to the head's without a calibration pose —
//! the "yaw reset" users of strap trackers press most.
//!
//! A fused orientation's heading is its weakest part: without a trustworthy magnetometer
//! (steel in the room, a 6-axis filter) each IMU's yaw drifts on its own, about the vertical,
//! which the baseline's Eq. 2 turns into twisted joints. A drifted reading is
//! `q_earth_sensor = Rz(d) · q_true`, so the cure is a per-IMU rotation about the earth's
//! vertical applied on the left, `Rz(−d) · q_earth_sensor`; the sensor-to-segment rotations
//! `R_S^B` of the last full calibration are kept (a right-hand correction would only hold at
//! the pose it was taken in).
//!
//! The wearer stands upright facing forward, legs straight, arms relaxed at the sides or out
//! in a T. Then every segment frame has the body's heading (the T-pose defines the segment
//! frames aligned with the body, and the arms hang down by a turn about the forward axis,
//! which leaves the heading alone), so each segment's heading — the twist about the vertical
//! of `q_earth_segment` — should equal the root's (the head's). The correction of IMU `i` is
//! `Rz(ψ_root − ψ_i)`; the root's first IMU keeps its heading, which becomes the body
//! heading (`Calibration::heading_rad`).

use nalgebra::{UnitQuaternion, Vector3};

use crate::calibration::Calibration;
use crate::shape::{LengthMismatch, check_len};
use crate::skeleton::Skeleton;

type Rotation = UnitQuaternion<f64>;

/// The largest tilt, degrees, of a segment from its T-pose orientation (a turn about a
/// horizontal axis) at which its heading is still taken: the twist about the vertical of a
/// rotation tilted by `a` has weight `cos(a/2)`, 0 when upside down.
pub const MAX_HEADING_RESET_TILT_DEG: f64 = 120.0;

/// Why a heading reset was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HeadingResetError {
    /// A slice has the wrong length.
    #[error(transparent)]
    Length(#[from] LengthMismatch),
    /// An IMU has no reading in the frame.
    #[error("IMU {index_in_segment} on `{segment}` has no reading: every IMU is needed")]
    Missing {
        /// Its segment.
        segment: String,
        /// Its index within the segment.
        index_in_segment: usize,
    },
    /// A segment is tilted too far for its heading to be defined.
    #[error(
        "`{segment}` is tilted {tilt_deg:.0}° from its T-pose orientation, beyond \
         {MAX_HEADING_RESET_TILT_DEG}°: stand upright, arms at the sides or out in a T"
    )]
    Tilted {
        /// The segment.
        segment: String,
        /// Its tilt, degrees.
        tilt_deg: f64,
    },
}

/// The outcome of a heading reset.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingReset {
    /// The body heading now, radians from east towards north (the root's).
    pub heading_rad: f64,
    /// Per IMU, flat order: the rotation about the earth's vertical to apply on the left of
    /// its fused orientation from now on.
    pub q_correction: Vec<Rotation>,
}

impl HeadingReset {
    /// The calibration with its body heading moved to the new one (every `R_S^B` kept).
    pub fn apply_to(&self, calibration: &Calibration) -> Calibration {
        Calibration {
            heading_rad: self.heading_rad,
            ..calibration.clone()
        }
    }
}

/// Heading of a rotation: the angle of its twist about the earth's vertical (`z`), radians,
/// with the weight `√(w² + z²)` of that twist (1 for a pure yaw, 0 when upside down).
fn twist_about_vertical(q: &Rotation) -> (f64, f64) {
    let (w, z) = (q.w, q.k);
    (2.0 * z.atan2(w), w.hypot(z))
}

/// Align every IMU's heading to the root's, from one frame of fused orientations
/// (`q_earth_sensor`, flat IMU order) and the calibration in force. See the module docs for
/// the pose the wearer holds.
pub fn heading_reset(
    skeleton: &Skeleton,
    calibration: &Calibration,
    q_earth_sensor: &[Option<Rotation>],
) -> Result<HeadingReset, HeadingResetError> {
    check_len("q_earth_sensor", skeleton.imu_count(), q_earth_sensor.len())?;
    check_len(
        "q_segment_sensor",
        skeleton.imu_count(),
        calibration.q_segment_sensor.len(),
    )?;
    let min_weight = (MAX_HEADING_RESET_TILT_DEG.to_radians() / 2.0).cos();
    let mut headings = Vec::with_capacity(skeleton.imu_count());
    for r in skeleton.imu_slots() {
        let segment = || skeleton.segments()[r.segment].name().to_owned();
        let q = q_earth_sensor[r.imu].ok_or_else(|| HeadingResetError::Missing {
            segment: segment(),
            index_in_segment: r.index_in_segment,
        })?;
        let q_earth_segment = q * calibration.q_segment_sensor[r.imu].inverse();
        let (heading, weight) = twist_about_vertical(&q_earth_segment);
        if weight < min_weight {
            return Err(HeadingResetError::Tilted {
                segment: segment(),
                tilt_deg: 2.0 * weight.clamp(0.0, 1.0).acos().to_degrees(),
            });
        }
        headings.push(heading);
    }
    // The root is segment 0, its IMUs the first flat indices.
    let heading_rad = headings[0];
    let q_correction = headings
        .iter()
        .map(|heading| Rotation::from_axis_angle(&Vector3::z_axis(), heading_rad - heading))
        .collect();
    Ok(HeadingReset {
        heading_rad: wrap_pi(heading_rad),
        q_correction,
    })
}

/// An angle wrapped to (−π, π].
fn wrap_pi(angle: f64) -> f64 {
    let wrapped = angle.rem_euclid(std::f64::consts::TAU);
    if wrapped > std::f64::consts::PI {
        wrapped - std::f64::consts::TAU
    } else {
        wrapped
    }
}
