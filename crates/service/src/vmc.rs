//! The VMC protocol output (`[output] vmc`, `--vmc HOST:PORT`): one OSC bundle per frame to a
//! VMC receiver — VSeeFace, Warudo, the Blender and Unity add-ons — that drives a humanoid
//! avatar (docs/output.md, "VMC").
//!
//! Each bundle holds `/VMC/Ext/OK 1`, `/VMC/Ext/T <seconds>`, `/VMC/Ext/Root/Pos "root" …`
//! and one `/VMC/Ext/Bone/Pos <name> px py pz qx qy qz qw` per mapped segment, named as
//! Unity's `HumanBodyBones` ([`unity_bone`]). Rotations are each bone's local rotation in the
//! hips-rooted tree ([`PelvisRootedTree`]) relative to the T-pose, positions its rest
//! offset, both converted to Unity's left-handed, y-up frame ([`to_unity_rotation`],
//! [`to_unity_position`]).

use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;

use mocap_kinematics::{PelvisRootedTree, Skeleton, from_wxyz};
use nalgebra::{UnitQuaternion, Vector3};
use rosc::{OscBundle, OscMessage, OscPacket, OscTime, OscType};

use crate::sink::{OutputFrame, Sink};

/// The Unity `HumanBodyBones` name a segment of docs/conventions.md drives, if any. The
/// garment measures one torso segment (the chest, turning about the lower back: Unity's
/// `Spine`) and one neck joint (sent on `Head`); `Chest`, `UpperChest`, `Neck` and the
/// shoulders are not sent, so receivers keep them at rest.
pub fn unity_bone(segment: &str) -> Option<&'static str> {
    Some(match segment {
        "pelvis" => "Hips",
        "chest" => "Spine",
        "head" => "Head",
        "left_upper_arm" => "LeftUpperArm",
        "left_forearm" => "LeftLowerArm",
        "left_hand" => "LeftHand",
        "right_upper_arm" => "RightUpperArm",
        "right_forearm" => "RightLowerArm",
        "right_hand" => "RightHand",
        "left_thigh" => "LeftUpperLeg",
        "left_shank" => "LeftLowerLeg",
        "left_foot" => "LeftFoot",
        "right_thigh" => "RightUpperLeg",
        "right_shank" => "RightLowerLeg",
        "right_foot" => "RightFoot",
        _ => return None,
    })
}

/// A position in our body frame (x forward, y left, z up; right-handed) in Unity's (x right,
/// y up, z forward; left-handed): `(−y, z, x)`.
pub fn to_unity_position(v: &Vector3<f64>) -> [f32; 3] {
    [-v.y as f32, v.z as f32, v.x as f32]
}

/// A rotation in our body frame as a Unity quaternion `[x, y, z, w]`. The axis map
/// `(x, y, z) ↦ (−y, z, x)` is a reflection, the negative of a proper rotation `P`, and
/// conjugating by `−P` is conjugating by `P`: the scalar part stays and the vector part is
/// mapped by `P`, `(x, y, z) ↦ (y, −z, −x)`.
pub fn to_unity_rotation(q: &UnitQuaternion<f64>) -> [f32; 4] {
    let q = q.quaternion();
    [q.j as f32, -q.k as f32, -q.i as f32, q.w as f32]
}

/// A UDP socket that sends OSC packets to one receiver, for the OSC outputs (VMC, VRChat).
pub(crate) struct OscSocket {
    socket: UdpSocket,
    target: SocketAddr,
    /// The output's name in error messages.
    what: &'static str,
}

impl OscSocket {
    /// A non-blocking socket on an ephemeral port of `target`'s address family: a full
    /// socket buffer drops the packet (counted) rather than stall the output's worker.
    pub(crate) fn new(target: SocketAddr, what: &'static str) -> std::io::Result<Self> {
        let bind: SocketAddr = if target.is_ipv4() {
            ([0, 0, 0, 0], 0).into()
        } else {
            ([0u16; 8], 0).into()
        };
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            target,
            what,
        })
    }

    /// Encode and send one packet.
    pub(crate) fn send(&self, packet: &OscPacket) -> Result<(), String> {
        let bytes =
            rosc::encoder::encode(packet).map_err(|e| format!("{} output: {e}", self.what))?;
        self.socket
            .send_to(&bytes, self.target)
            .map(|_| ())
            .map_err(|e| format!("{} output to {}: {e}", self.what, self.target))
    }
}

/// What the sink knows of a garment's skeleton.
struct Rig {
    skeleton: Arc<Skeleton>,
    tree: PelvisRootedTree,
    /// Per entry of the tree's segments: the Unity bone it drives.
    bones: Vec<Option<&'static str>>,
}

/// The VMC output.
pub struct VmcSink {
    socket: OscSocket,
    /// The garment that drives the avatar: the first heard.
    garment: Option<u16>,
    first_time_ns: Option<u64>,
    rig: Option<Rig>,
    held: Vec<UnitQuaternion<f64>>,
    q_world: Vec<UnitQuaternion<f64>>,
    local: Vec<UnitQuaternion<f64>>,
}

impl VmcSink {
    /// A sink sending to `target` from an ephemeral port of the matching address family.
    pub fn new(target: SocketAddr) -> std::io::Result<Self> {
        Ok(Self {
            socket: OscSocket::new(target, "VMC")?,
            garment: None,
            first_time_ns: None,
            rig: None,
            held: Vec::new(),
            q_world: Vec::new(),
            local: Vec::new(),
        })
    }

    /// The bundle of one frame, or `None` for a frame of another garment than the first
    /// heard. Invalid joints hold their last valid rotation (the T-pose before the first).
    pub fn bundle(&mut self, frame: &OutputFrame) -> Option<OscPacket> {
        if *self.garment.get_or_insert(frame.joints.garment) != frame.joints.garment {
            return None;
        }
        if !self
            .rig
            .as_ref()
            .is_some_and(|rig| Arc::ptr_eq(&rig.skeleton, &frame.skeleton))
        {
            let tree = PelvisRootedTree::new(&frame.skeleton);
            let bones = tree
                .segments()
                .iter()
                .map(|s| unity_bone(frame.skeleton.segments()[s.segment].name()))
                .collect();
            self.held = vec![UnitQuaternion::identity(); frame.skeleton.joint_count()];
            self.q_world = vec![UnitQuaternion::identity(); frame.skeleton.segment_count()];
            self.rig = Some(Rig {
                skeleton: Arc::clone(&frame.skeleton),
                tree,
                bones,
            });
        }
        let rig = self.rig.as_ref()?;
        for (held, joint) in self.held.iter_mut().zip(&frame.joints.joints) {
            if let Some(q) = joint
                .q
                .filter(|_| joint.valid)
                .and_then(|q| from_wxyz(q).ok())
            {
                *held = q;
            }
        }
        rig.tree
            .local_rotations(
                &rig.skeleton,
                &self.held,
                &mut self.q_world,
                &mut self.local,
            )
            .ok()?;
        let first = *self.first_time_ns.get_or_insert(frame.joints.time_ns);
        let time_s = frame.joints.time_ns.saturating_sub(first) as f64 * 1e-9;
        let message = |addr: &str, args: Vec<OscType>| {
            OscPacket::Message(OscMessage {
                addr: addr.to_owned(),
                args,
            })
        };
        let pose = |name: &str, p: [f32; 3], q: [f32; 4]| {
            let mut args = vec![OscType::String(name.to_owned())];
            args.extend(p.into_iter().chain(q).map(OscType::Float));
            message("/VMC/Ext/Bone/Pos", args)
        };
        let mut content = vec![
            message("/VMC/Ext/OK", vec![OscType::Int(1)]),
            message("/VMC/Ext/T", vec![OscType::Float(time_s as f32)]),
            message(
                "/VMC/Ext/Root/Pos",
                [OscType::String("root".into())]
                    .into_iter()
                    .chain([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0].map(OscType::Float))
                    .collect(),
            ),
        ];
        let root_position = Vector3::new(0.0, 0.0, rig.tree.root_height_m());
        for ((segment, bone), q) in rig.tree.segments().iter().zip(&rig.bones).zip(&self.local) {
            let Some(bone) = bone else { continue };
            let offset = if segment.parent.is_none() {
                root_position
            } else {
                segment.offset_m
            };
            content.push(pose(bone, to_unity_position(&offset), to_unity_rotation(q)));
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
}

impl Sink for VmcSink {
    fn name(&self) -> &'static str {
        "vmc"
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

    /// Unity's axes as our body frame sees them: right = −y, up = z, forward = x.
    fn unity_axes_in_body() -> [Vector3<f64>; 3] {
        [-Vector3::y(), Vector3::z(), Vector3::x()]
    }

    #[test]
    fn positions_and_rotations_map_onto_unitys_axes() {
        let [right, up, forward] = unity_axes_in_body();
        assert_eq!(to_unity_position(&right), [1.0, 0.0, 0.0]);
        assert_eq!(to_unity_position(&up), [0.0, 1.0, 0.0]);
        assert_eq!(to_unity_position(&forward), [0.0, 0.0, 1.0]);
        // A rotation turns a vector the same way on both sides of the map.
        let q = from_euler_zyx_deg([35.0, -20.0, 60.0]);
        let [x, y, z, w] = to_unity_rotation(&q).map(f64::from);
        let unity = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        for v in [Vector3::new(0.3, -1.2, 0.7), Vector3::x(), Vector3::z()] {
            let expected = to_unity_position(&(q * v)).map(f64::from);
            let u = to_unity_position(&v).map(f64::from);
            let got = unity * Vector3::new(u[0], u[1], u[2]);
            for (g, e) in got.iter().zip(expected) {
                assert!((g - e).abs() < 1e-6, "{got} vs {expected:?}");
            }
        }
    }
}
