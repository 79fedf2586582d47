//! The VRChat OSC trackers output (`[output] vrchat`, `--vrchat HOST:PORT`): VRChat's
//! calibrated full-body IK driven by up to eight virtual trackers over OSC
//! (docs/output.md, "VRChat OSC trackers").
//!
//! Each frame is one OSC bundle: `/tracking/trackers/head/position` and `/rotation`, with
//! which VRChat aligns the trackers' space to the headset's, then `/tracking/trackers/N/position`
//! and `/rotation` for each configured tracker (N = 1–8 in the configured order). Positions
//! are world positions in metres from the estimated skeleton's forward kinematics, scaled so
//! that the skeleton stands `user_height_m` tall; rotations are Unity Euler angles in degrees
//! (`Transform.eulerAngles`: about z, then x, then y). Our earth frame (ENU, right-handed,
//! z up) maps onto Unity's world (x right, y up, z forward, left-handed) as
//! `(x, y, z) ↦ (x, z, y)`.

use std::net::SocketAddr;

use mocap_kinematics::{SegmentPose, Skeleton, rest_pose};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};
use serde::{Deserialize, Serialize};

use crate::sink::{OutputFrame, Sink};
use crate::vmc::OscSocket;

/// The body points VRChat accepts trackers for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tracker {
    /// The pelvis.
    Hip,
    /// The chest.
    Chest,
    /// The left foot (at the ankle; the shank's end on a skeleton without feet).
    LeftFoot,
    /// The right foot.
    RightFoot,
    /// The left knee (the thigh's orientation at the knee).
    LeftKnee,
    /// The right knee.
    RightKnee,
    /// The left elbow (the upper arm's orientation at the elbow).
    LeftElbow,
    /// The right elbow.
    RightElbow,
}

impl Tracker {
    /// Every tracker VRChat accepts.
    pub const ALL: [Tracker; 8] = [
        Self::Hip,
        Self::Chest,
        Self::LeftFoot,
        Self::RightFoot,
        Self::LeftKnee,
        Self::RightKnee,
        Self::LeftElbow,
        Self::RightElbow,
    ];

    /// The default set: hip and feet (VRChat's IK compensates best with few trackers).
    pub const DEFAULT: [Tracker; 3] = [Self::Hip, Self::LeftFoot, Self::RightFoot];

    /// Its name in configs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Hip => "hip",
            Self::Chest => "chest",
            Self::LeftFoot => "left_foot",
            Self::RightFoot => "right_foot",
            Self::LeftKnee => "left_knee",
            Self::RightKnee => "right_knee",
            Self::LeftElbow => "left_elbow",
            Self::RightElbow => "right_elbow",
        }
    }

    /// The tracker of a config name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Where it sits on `skeleton`: the segment whose orientation it reports and the point
    /// that is its position. The knee tracker rides the thigh at the knee (the shank's
    /// origin), the elbow tracker the upper arm at the elbow; a foot tracker rides the foot
    /// at the ankle, or, on a skeleton without feet (default_13), the shank at its end.
    fn placement(self, skeleton: &Skeleton) -> Option<(usize, Point)> {
        let index = |name: &str| skeleton.segment_index(name);
        let at_origin = |orientation: &str, position: &str| {
            Some((index(orientation)?, Point::Origin(index(position)?)))
        };
        let foot = |foot: &str, shank: &str| {
            at_origin(foot, foot).or_else(|| {
                let shank = index(shank)?;
                Some((shank, Point::BoneEnd(shank)))
            })
        };
        match self {
            Self::Hip => at_origin("pelvis", "pelvis"),
            Self::Chest => at_origin("chest", "chest"),
            Self::LeftFoot => foot("left_foot", "left_shank"),
            Self::RightFoot => foot("right_foot", "right_shank"),
            Self::LeftKnee => at_origin("left_thigh", "left_shank"),
            Self::RightKnee => at_origin("right_thigh", "right_shank"),
            Self::LeftElbow => at_origin("left_upper_arm", "left_forearm"),
            Self::RightElbow => at_origin("right_upper_arm", "right_forearm"),
        }
    }
}

/// A point of the estimated skeleton.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Point {
    /// A segment's origin (its proximal joint).
    Origin(usize),
    /// The end of a segment's bone.
    BoneEnd(usize),
}

impl Point {
    fn of(self, poses: &[SegmentPose]) -> Option<Point3<f64>> {
        match self {
            Point::Origin(s) => poses.get(s).map(|p| p.origin),
            Point::BoneEnd(s) => poses.get(s).map(|p| p.bone_end),
        }
    }
}

/// An ENU position in Unity's world: `(x, z, y)`.
pub fn to_unity_world_position(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.z as f32, v.y as f32]
}

/// An ENU rotation as a Unity world quaternion `[x, y, z, w]`. The axis map swaps y and z, a
/// reflection `M`; conjugating by it keeps the scalar part and maps the vector part by `−M`:
/// `(x, y, z) ↦ (−x, −z, −y)`.
pub fn to_unity_world_rotation(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [-q.i, -q.k, -q.j, q.w]
}

/// Unity's Euler angles (degrees, as `Transform.eulerAngles` gives them) of a Unity
/// quaternion `[x, y, z, w]`: the `(ex, ey, ez)` with `q = Ry(ey)·Rx(ex)·Rz(ez)`, each in
/// [0, 360).
pub fn unity_euler_deg(q: [f64; 4]) -> [f32; 3] {
    let [x, y, z, w] = q;
    // Rows of the rotation matrix that fix the three angles of R = Ry·Rx·Rz.
    let r12 = 2.0 * (y * z - w * x);
    let r02 = 2.0 * (x * z + w * y);
    let r22 = 1.0 - 2.0 * (x * x + y * y);
    let r10 = 2.0 * (x * y + w * z);
    let r11 = 1.0 - 2.0 * (x * x + z * z);
    let ex = (-r12).clamp(-1.0, 1.0).asin();
    let (ey, ez) = if r12.abs() < 1.0 - 1e-9 {
        (r02.atan2(r22), r10.atan2(r11))
    } else {
        // Gimbal lock (pitch ±90°): only ey ± ez is defined; put it all in ey.
        let r00 = 1.0 - 2.0 * (y * y + z * z);
        let r20 = 2.0 * (x * z - w * y);
        ((-r20).atan2(r00), 0.0)
    };
    [ex, ey, ez].map(|a| a.to_degrees().rem_euclid(360.0) as f32)
}

/// The VRChat OSC trackers output.
pub struct VrchatSink {
    socket: OscSocket,
    trackers: Vec<Tracker>,
    user_height_m: f64,
    /// The garment that drives the avatar: the first heard.
    garment: Option<u16>,
    /// Per skeleton (by address): head, per tracker (orientation, position) segment
    /// indices, and the scale to the user's height.
    rig: Option<Rig>,
}

struct Rig {
    skeleton: std::sync::Arc<Skeleton>,
    head: usize,
    /// Per configured tracker, its number (1–8, the configured order) and placement; a
    /// tracker the skeleton cannot place is left out, the others keep their numbers.
    trackers: Vec<(usize, usize, Point)>,
    scale: f64,
}

impl VrchatSink {
    /// A sink sending `trackers` to `target`, positions scaled to `user_height_m`.
    pub fn new(
        target: SocketAddr,
        trackers: Vec<Tracker>,
        user_height_m: f64,
    ) -> std::io::Result<Self> {
        Ok(Self {
            socket: OscSocket::new(target, "VRChat")?,
            trackers,
            user_height_m,
            garment: None,
            rig: None,
        })
    }

    /// The bundle of one frame; `None` for another garment than the first heard, or a frame
    /// without an estimated skeleton (before calibration, or with a joint missing): VRChat
    /// then holds the trackers where they were.
    pub fn bundle(&mut self, frame: &OutputFrame) -> Option<OscPacket> {
        if *self.garment.get_or_insert(frame.joints.garment) != frame.joints.garment {
            return None;
        }
        let poses = frame.segments.as_ref()?;
        if !self
            .rig
            .as_ref()
            .is_some_and(|rig| std::sync::Arc::ptr_eq(&rig.skeleton, &frame.skeleton))
        {
            self.rig = Some(self.rig_for(&frame.skeleton));
        }
        let rig = self.rig.as_ref()?;
        let message = |addr: String, v: [f32; 3]| {
            OscPacket::Message(OscMessage {
                addr,
                args: v.into_iter().map(OscType::Float).collect(),
            })
        };
        let mut content = Vec::with_capacity(2 + 2 * rig.trackers.len());
        let mut push = |name: &str, orientation: &SegmentPose, at: &Point3<f64>| {
            let position = at.coords * rig.scale;
            let rotation = to_unity_world_rotation(&orientation.q_earth_segment);
            content.push(message(
                format!("/tracking/trackers/{name}/position"),
                to_unity_world_position(&position),
            ));
            content.push(message(
                format!("/tracking/trackers/{name}/rotation"),
                unity_euler_deg(rotation),
            ));
        };
        let head = poses.get(rig.head)?;
        push("head", head, &head.origin);
        for &(number, orientation, position) in &rig.trackers {
            push(
                &number.to_string(),
                poses.get(orientation)?,
                &position.of(poses)?,
            );
        }
        Some(OscPacket::Bundle(OscBundle {
            // "Immediately": the receiver applies each bundle as it arrives.
            timetag: OscTime {
                seconds: 0,
                fractional: 1,
            },
            content,
        }))
    }

    fn rig_for(&self, skeleton: &std::sync::Arc<Skeleton>) -> Rig {
        let trackers = self
            .trackers
            .iter()
            .enumerate()
            .filter_map(|(n, t)| {
                let (orientation, position) = t.placement(skeleton)?;
                Some((n + 1, orientation, position))
            })
            .collect();
        Rig {
            skeleton: std::sync::Arc::clone(skeleton),
            head: skeleton.segment_index("head").unwrap_or(skeleton.root()),
            trackers,
            scale: self.user_height_m / standing_height_m(skeleton),
        }
    }
}

/// The skeleton's standing height at rest, metres: top of the highest bone to the bottom of
/// the lowest.
pub fn standing_height_m(skeleton: &Skeleton) -> f64 {
    let rest = rest_pose(skeleton);
    let heights = rest.iter().flat_map(|p| [p.origin.z, p.bone_end.z]);
    let (low, high) = heights.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), z| {
        (lo.min(z), hi.max(z))
    });
    (high - low).max(1e-3)
}

impl Sink for VrchatSink {
    fn name(&self) -> &'static str {
        "vrchat"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        match self.bundle(frame) {
            Some(packet) => self.socket.send(&packet),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mocap_kinematics::from_euler_zyx_deg;
    use nalgebra::Quaternion;

    /// Unity's Quaternion.Euler, written out: Ry(ey)·Rx(ex)·Rz(ez) about Unity's axes.
    fn unity_from_euler(e: [f32; 3]) -> UnitQuaternion<f64> {
        let [ex, ey, ez] = e.map(|a| f64::from(a).to_radians());
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ey)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ex)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), ez)
    }

    #[test]
    fn euler_angles_compose_back_to_the_rotation() {
        for angles in [
            [10.0, 20.0, 30.0],
            [-170.0, 45.0, 89.0],
            [0.0, 0.0, 0.0],
            [60.0, -80.0, 10.0],
        ] {
            let q = from_euler_zyx_deg(angles);
            let q = q.quaternion();
            let unity = [q.i, q.j, q.k, q.w];
            let back = unity_from_euler(unity_euler_deg(unity));
            let original = UnitQuaternion::from_quaternion(Quaternion::new(q.w, q.i, q.j, q.k));
            assert!(back.angle_to(&original).to_degrees() < 1e-3, "{angles:?}");
        }
        // Pitch of 90°: gimbal lock, still the same rotation.
        let locked =
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
        let q = locked.quaternion();
        let back = unity_from_euler(unity_euler_deg([q.i, q.j, q.k, q.w]));
        assert!(back.angle_to(&locked).to_degrees() < 1e-3);
    }

    #[test]
    fn world_rotations_turn_vectors_as_the_axis_map_does() {
        let map = |v: &Vector3<f64>| {
            let [x, y, z] = to_unity_world_position(v).map(f64::from);
            Vector3::new(x, y, z)
        };
        // East, up and north are Unity's x, y and z.
        assert_eq!(map(&Vector3::x()), Vector3::x());
        assert_eq!(map(&Vector3::z()), Vector3::y());
        assert_eq!(map(&Vector3::y()), Vector3::z());
        let q = from_euler_zyx_deg([35.0, -20.0, 60.0]);
        let [x, y, z, w] = to_unity_world_rotation(&q);
        let unity = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        for v in [Vector3::new(0.3, -1.2, 0.7), Vector3::x(), Vector3::z()] {
            let got = unity * map(&v);
            let expected = map(&(q * v));
            assert!((got - expected).norm() < 1e-5, "{got} vs {expected}");
        }
    }

    #[test]
    fn tracker_names_round_trip() {
        for t in Tracker::ALL {
            assert_eq!(Tracker::from_name(t.name()), Some(t));
        }
        assert_eq!(Tracker::from_name("tail"), None);
    }

    #[test]
    fn the_default_skeleton_stands_about_human_height() {
        let h = standing_height_m(&Skeleton::default_13());
        assert!((1.4..2.0).contains(&h), "{h}");
    }
}
