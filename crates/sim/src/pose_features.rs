//! Pose features the garment model's slip depends on, derived from segment orientations
//! alone, so procedural and captured (BVH) motion drive the garment the same way.

use nalgebra::{UnitQuaternion, Vector3};

use crate::body::segment;
use crate::motion::Side;

/// Joint configuration summarised for the garment model. Index 0 is the left side.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseFeatures {
    /// How far each upper arm is raised: (1 − cos e)/2 for the elevation e from hanging
    /// (0 hanging, ½ horizontal, 1 straight up).
    pub arm_raise: [f64; 2],
    /// sin e: largest with the arm horizontal.
    pub arm_horizontal: [f64; 2],
    /// Forward component of the upper-arm bone direction in the chest frame (−1…1).
    pub arm_forward: [f64; 2],
    /// Elbow flexion, normalised by 2.5 rad (≈ 143°).
    pub elbow: [f64; 2],
    /// Signed hip flexion, rad (thigh forward positive).
    pub hip_flexion: [f64; 2],
    /// Knee flexion, normalised by 2 rad.
    pub knee: [f64; 2],
    /// Twist of the chest against the pelvis about the trunk axis, rad.
    pub trunk_twist: f64,
    /// Twist of the head against the chest, rad.
    pub neck_twist: f64,
}

impl PoseFeatures {
    /// Features of the pose given by `q_earth_segment` (13 or 15 segments).
    pub fn from_orientations(q_earth_segment: &[UnitQuaternion<f64>]) -> Self {
        let chest = q_earth_segment[segment::CHEST];
        let pelvis = q_earth_segment[segment::PELVIS];
        let mut f = PoseFeatures::default();
        for (i, side) in Side::BOTH.into_iter().enumerate() {
            let lateral = Vector3::y() * side.sign();
            let (upper, fore, _) = segment::arm(side);
            let d = chest.inverse() * (q_earth_segment[upper] * lateral);
            let cos_e = (-d.z).clamp(-1.0, 1.0);
            f.arm_raise[i] = 0.5 * (1.0 - cos_e);
            f.arm_horizontal[i] = (1.0 - cos_e * cos_e).max(0.0).sqrt();
            f.arm_forward[i] = d.x;
            let forearm = q_earth_segment[fore] * lateral;
            f.elbow[i] = angle_between(&(q_earth_segment[upper] * lateral), &forearm) / 2.5;
            let (thigh, shank, _) = segment::leg(side);
            let t = pelvis.inverse() * (q_earth_segment[thigh] * -Vector3::z());
            f.hip_flexion[i] = t.x.atan2(-t.z);
            let s = q_earth_segment[shank] * -Vector3::z();
            f.knee[i] = angle_between(&(q_earth_segment[thigh] * -Vector3::z()), &s) / 2.0;
        }
        f.trunk_twist = twist_about_z(&(pelvis.inverse() * chest));
        f.neck_twist = twist_about_z(&(chest.inverse() * q_earth_segment[segment::HEAD]));
        f
    }
}

fn angle_between(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// The twist part of a swing–twist decomposition about z, rad in (−π, π].
fn twist_about_z(q: &UnitQuaternion<f64>) -> f64 {
    let q = q.quaternion();
    let angle = 2.0 * q.k.atan2(q.w);
    (angle + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{Dof, Posture, arm, leg};

    fn features(p: &Posture) -> PoseFeatures {
        let mut q = vec![UnitQuaternion::identity(); 13];
        p.orientations(13, &mut q);
        PoseFeatures::from_orientations(&q)
    }

    #[test]
    fn features_follow_the_posture() {
        let t = features(&Posture::t_pose());
        assert!((t.arm_raise[0] - 0.5).abs() < 1e-9 && (t.arm_raise[1] - 0.5).abs() < 1e-9);
        assert!(t.elbow[0].abs() < 1e-9 && t.knee[1].abs() < 1e-9);
        let mut p = Posture::n_pose();
        p.0[Side::Right.arm(arm::ELEVATION)] = std::f64::consts::PI;
        p.0[Side::Left.arm(arm::ELBOW)] = 1.0;
        p.0[Side::Left.leg(leg::HIP_FLEXION)] = 0.5;
        p.0[Side::Right.leg(leg::KNEE)] = 1.2;
        p.set(Dof::LumbarTwist, 0.3);
        p.set(Dof::Heading, 2.0);
        let f = features(&p);
        assert!(f.arm_raise[0] < 1e-9 && (f.arm_raise[1] - 1.0).abs() < 1e-9);
        assert!((f.elbow[0] - 1.0 / 2.5).abs() < 1e-9);
        assert!((f.hip_flexion[0] - 0.5).abs() < 1e-9);
        assert!((f.knee[1] - 0.6).abs() < 1e-9);
        assert!((f.trunk_twist - 0.3).abs() < 1e-9);
    }
}
