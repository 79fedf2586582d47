//! Anatomical posture: the degrees of freedom the procedural generators animate, and their
//! conversion to segment orientations in the conventions of docs/conventions.md (T-pose =
//! every segment frame aligned with the body frame, x forward, y left, z up).

use nalgebra::{Unit, UnitQuaternion, Vector3};

use crate::body::segment;

/// One scalar degree of freedom of a [`Posture`]. Angles in radians, positions in metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Dof {
    /// Pelvis origin (the lower-back joint), east, m.
    PositionX,
    /// Pelvis origin, north, m.
    PositionY,
    /// Pelvis origin, up, m (offset from the standing height).
    PositionZ,
    /// Body heading: rotation of the pelvis about earth-up, rad (0 = facing east).
    Heading,
    /// Pelvis forward tilt, rad.
    PelvisPitch,
    /// Pelvis sideways tilt (positive lowers the right side), rad.
    PelvisRoll,
    /// Trunk forward flexion at the lower back, rad.
    LumbarFlexion,
    /// Trunk lateral bend at the lower back (positive to the right), rad.
    LumbarBend,
    /// Trunk axial rotation at the lower back (positive to the left), rad.
    LumbarTwist,
    /// Head forward flexion at the neck, rad.
    NeckFlexion,
    /// Head lateral bend at the neck, rad.
    NeckBend,
    /// Head axial rotation at the neck (positive to the left), rad.
    NeckTwist,
}

/// Offsets of the per-arm degrees of freedom from [`ARM_BASE`].
pub mod arm {
    /// Signed elevation of the upper arm from hanging down, rad (90° = horizontal).
    pub const ELEVATION: usize = 0;
    /// Plane of elevation, rad: 0 = sideways (abduction), +90° = forward (flexion).
    pub const PLANE: usize = 1;
    /// Axial rotation of the upper arm about its bone, rad.
    pub const TWIST: usize = 2;
    /// Elbow flexion, rad (0 = straight).
    pub const ELBOW: usize = 3;
    /// Forearm pronation about its bone, rad.
    pub const PRONATION: usize = 4;
    /// Wrist flexion, rad.
    pub const WRIST_FLEXION: usize = 5;
    /// Wrist deviation, rad.
    pub const WRIST_DEVIATION: usize = 6;
    /// Number of per-arm degrees of freedom.
    pub const COUNT: usize = 7;
}

/// Offsets of the per-leg degrees of freedom from [`LEG_BASE`].
pub mod leg {
    /// Hip flexion (thigh forward), rad.
    pub const HIP_FLEXION: usize = 0;
    /// Hip abduction (thigh outward), rad.
    pub const HIP_ABDUCTION: usize = 1;
    /// Hip axial rotation (outward), rad.
    pub const HIP_ROTATION: usize = 2;
    /// Knee flexion, rad (0 = straight).
    pub const KNEE: usize = 3;
    /// Ankle plantar flexion (toes down), rad.
    pub const ANKLE: usize = 4;
    /// Number of per-leg degrees of freedom.
    pub const COUNT: usize = 5;
}

/// First arm degree of freedom; the left arm, then the right.
pub const ARM_BASE: usize = Dof::NeckTwist as usize + 1;
/// First leg degree of freedom; the left leg, then the right.
pub const LEG_BASE: usize = ARM_BASE + 2 * arm::COUNT;
/// Number of degrees of freedom of a posture.
pub const DOF_COUNT: usize = LEG_BASE + 2 * leg::COUNT;

/// Body side: left (+y) or right (−y).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The subject's left.
    Left,
    /// The subject's right.
    Right,
}

impl Side {
    /// Both sides, left first.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// +1 on the left, −1 on the right: mirrors lateral axes.
    pub fn sign(self) -> f64 {
        match self {
            Side::Left => 1.0,
            Side::Right => -1.0,
        }
    }

    fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }

    /// Index of an arm degree of freedom (`arm::*`) of this side.
    pub fn arm(self, dof: usize) -> usize {
        ARM_BASE + self.index() * arm::COUNT + dof
    }

    /// Index of a leg degree of freedom (`leg::*`) of this side.
    pub fn leg(self, dof: usize) -> usize {
        LEG_BASE + self.index() * leg::COUNT + dof
    }
}

/// A posture: every degree of freedom of the body, indexed by [`Dof`], [`Side::arm`] and
/// [`Side::leg`]. All zeros is the T-pose facing east at the standing height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posture(pub [f64; DOF_COUNT]);

impl Default for Posture {
    fn default() -> Self {
        Self::t_pose()
    }
}

impl Posture {
    /// The calibration T-pose: arms horizontal sideways, everything else neutral.
    pub fn t_pose() -> Self {
        let mut p = Posture([0.0; DOF_COUNT]);
        for side in Side::BOTH {
            p.0[side.arm(arm::ELEVATION)] = std::f64::consts::FRAC_PI_2;
        }
        p
    }

    /// Standing relaxed with the arms hanging (the N-pose).
    pub fn n_pose() -> Self {
        let mut p = Self::t_pose();
        for side in Side::BOTH {
            p.0[side.arm(arm::ELEVATION)] = 0.0;
        }
        p
    }

    /// Read one degree of freedom.
    pub fn get(&self, dof: Dof) -> f64 {
        self.0[dof as usize]
    }

    /// Set one degree of freedom.
    pub fn set(&mut self, dof: Dof, value: f64) {
        self.0[dof as usize] = value;
    }

    /// Segment orientations `q_earth_segment`, indexed as in docs/conventions.md; `segments`
    /// is 13 or 15 (with feet).
    pub fn orientations(&self, segments: usize, out: &mut [UnitQuaternion<f64>]) {
        let p = &self.0;
        let q_earth_pelvis = rz(p[Dof::Heading as usize])
            * ry(p[Dof::PelvisPitch as usize])
            * rx(p[Dof::PelvisRoll as usize]);
        let q_pelvis_chest = ry(p[Dof::LumbarFlexion as usize])
            * rx(p[Dof::LumbarBend as usize])
            * rz(p[Dof::LumbarTwist as usize]);
        let q_chest_head = ry(p[Dof::NeckFlexion as usize])
            * rx(p[Dof::NeckBend as usize])
            * rz(p[Dof::NeckTwist as usize]);
        let q_earth_chest = q_earth_pelvis * q_pelvis_chest;
        out[segment::PELVIS] = q_earth_pelvis;
        out[segment::CHEST] = q_earth_chest;
        out[segment::HEAD] = q_earth_chest * q_chest_head;
        for side in Side::BOTH {
            let s = side.sign();
            let a = |dof| p[side.arm(dof)];
            let q_chest_upper = shoulder(side, a(arm::ELEVATION), a(arm::PLANE), a(arm::TWIST));
            let bone = Vector3::y_axis().into_inner() * s;
            let q_upper_fore = rz(-s * a(arm::ELBOW))
                * UnitQuaternion::from_axis_angle(
                    &Unit::new_unchecked(bone),
                    s * a(arm::PRONATION),
                );
            let q_fore_hand = rz(-s * a(arm::WRIST_FLEXION)) * rx(a(arm::WRIST_DEVIATION));
            let (upper, fore, hand) = segment::arm(side);
            out[upper] = q_earth_chest * q_chest_upper;
            out[fore] = out[upper] * q_upper_fore;
            out[hand] = out[fore] * q_fore_hand;

            let l = |dof| p[side.leg(dof)];
            let q_pelvis_thigh = ry(-l(leg::HIP_FLEXION))
                * rx(s * l(leg::HIP_ABDUCTION))
                * rz(s * l(leg::HIP_ROTATION));
            let (thigh, shank, foot) = segment::leg(side);
            out[thigh] = q_earth_pelvis * q_pelvis_thigh;
            out[shank] = out[thigh] * ry(l(leg::KNEE));
            if segments > foot {
                out[foot] = out[shank] * ry(l(leg::ANKLE));
            }
        }
    }

    /// Position of the pelvis origin (the lower-back joint), relative to standing height.
    pub fn pelvis_offset(&self) -> Vector3<f64> {
        Vector3::new(
            self.get(Dof::PositionX),
            self.get(Dof::PositionY),
            self.get(Dof::PositionZ),
        )
    }
}

/// The shoulder: the upper arm's bone points at `elevation` from hanging down, in the plane
/// `plane` (0 sideways, +90° forward), reached by the shortest rotation from the T-pose bone
/// direction, then turned by `twist` about the bone. Signed elevations swing through the
/// hanging pose smoothly.
fn shoulder(side: Side, elevation: f64, plane: f64, twist: f64) -> UnitQuaternion<f64> {
    let s = side.sign();
    let rest = Vector3::new(0.0, s, 0.0);
    let target = Vector3::new(
        elevation.sin() * plane.sin(),
        s * elevation.sin() * plane.cos(),
        -elevation.cos(),
    );
    let swing = UnitQuaternion::rotation_between(&rest, &target)
        // Only the arm pointing across the chest (never generated) has no unique arc.
        .unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        });
    swing * UnitQuaternion::from_axis_angle(&Unit::new_unchecked(rest), s * twist)
}

/// Rotation about x by `angle` rad.
pub fn rx(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle)
}

/// Rotation about y by `angle` rad.
pub fn ry(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
}

/// Rotation about z by `angle` rad.
pub fn rz(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use std::f64::consts::FRAC_PI_2;

    fn pose(p: &Posture) -> Vec<UnitQuaternion<f64>> {
        let mut out = vec![UnitQuaternion::identity(); 15];
        p.orientations(15, &mut out);
        out
    }

    #[test]
    fn t_pose_is_identity_everywhere() {
        for q in pose(&Posture::t_pose()) {
            assert_relative_eq!(q.angle(), 0.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn anatomical_directions() {
        let mut p = Posture::n_pose();
        let q = pose(&p);
        // Hanging arms point down.
        assert_relative_eq!(
            q[segment::L_UPPER_ARM] * Vector3::y(),
            -Vector3::z(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            q[segment::R_UPPER_ARM] * -Vector3::y(),
            -Vector3::z(),
            epsilon = 1e-12
        );
        // Elbow flexion with hanging arms brings both forearms forward.
        for side in Side::BOTH {
            p.0[side.arm(arm::ELBOW)] = FRAC_PI_2;
        }
        let q = pose(&p);
        assert_relative_eq!(
            q[segment::L_FOREARM] * Vector3::y(),
            Vector3::x(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            q[segment::R_FOREARM] * -Vector3::y(),
            Vector3::x(),
            epsilon = 1e-12
        );
        // Forward arm lift and hip flexion go forward, knee flexion goes backward.
        let mut p = Posture::n_pose();
        p.0[Side::Left.arm(arm::ELEVATION)] = FRAC_PI_2;
        p.0[Side::Left.arm(arm::PLANE)] = FRAC_PI_2;
        p.0[Side::Right.leg(leg::HIP_FLEXION)] = FRAC_PI_2;
        p.0[Side::Left.leg(leg::KNEE)] = FRAC_PI_2;
        p.0[Side::Left.leg(leg::HIP_ABDUCTION)] = 0.3;
        let q = pose(&p);
        assert_relative_eq!(
            q[segment::L_UPPER_ARM] * Vector3::y(),
            Vector3::x(),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            q[segment::R_THIGH] * -Vector3::z(),
            Vector3::x(),
            epsilon = 1e-12
        );
        let shank = q[segment::L_SHANK] * -Vector3::z();
        assert!(shank.x < -0.9, "{shank}");
        assert!(
            (q[segment::L_THIGH] * -Vector3::z()).y > 0.2,
            "left abduction goes left"
        );
        // Trunk flexion tilts the chest forward; heading turns the whole body.
        let mut p = Posture::t_pose();
        p.set(Dof::LumbarFlexion, 0.4);
        p.set(Dof::Heading, FRAC_PI_2);
        let q = pose(&p);
        let chest_up = q[segment::CHEST] * Vector3::z();
        assert!(chest_up.y > 0.3 && chest_up.x.abs() < 1e-12, "{chest_up}");
        assert_relative_eq!(
            q[segment::PELVIS] * Vector3::x(),
            Vector3::y(),
            epsilon = 1e-12
        );
    }

    #[test]
    fn signed_elevation_swings_smoothly_through_hanging() {
        let mut p = Posture::n_pose();
        let dir = |e: f64, p: &mut Posture| {
            p.0[Side::Left.arm(arm::ELEVATION)] = e;
            p.0[Side::Left.arm(arm::PLANE)] = FRAC_PI_2;
            pose(p)[segment::L_UPPER_ARM]
        };
        let before = dir(-1e-4, &mut p);
        let at = dir(0.0, &mut p);
        let after = dir(1e-4, &mut p);
        assert!(before.angle_to(&at) < 2e-4 && after.angle_to(&at) < 2e-4);
    }
}
