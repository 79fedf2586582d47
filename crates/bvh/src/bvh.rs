//! The parsed BVH file (skeleton and motion) and its forward kinematics.

use nalgebra::{UnitQuaternion, Vector3};

use crate::error::ParseError;

/// One BVH channel: a translation or a rotation about one of the joint's local axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Channel {
    /// `Xposition`, file units.
    PositionX,
    /// `Yposition`, file units.
    PositionY,
    /// `Zposition`, file units.
    PositionZ,
    /// `Xrotation`, degrees.
    RotationX,
    /// `Yrotation`, degrees.
    RotationY,
    /// `Zrotation`, degrees.
    RotationZ,
}

impl Channel {
    /// Every channel, in the order of this enum.
    pub const ALL: [Channel; 6] = [
        Channel::PositionX,
        Channel::PositionY,
        Channel::PositionZ,
        Channel::RotationX,
        Channel::RotationY,
        Channel::RotationZ,
    ];

    /// The channel's name as BVH spells it (`Xrotation`, …).
    pub fn name(self) -> &'static str {
        match self {
            Channel::PositionX => "Xposition",
            Channel::PositionY => "Yposition",
            Channel::PositionZ => "Zposition",
            Channel::RotationX => "Xrotation",
            Channel::RotationY => "Yrotation",
            Channel::RotationZ => "Zrotation",
        }
    }

    /// The channel for a BVH name; exporters differ in case, so the match ignores it.
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL
            .into_iter()
            .find(|channel| channel.name().eq_ignore_ascii_case(name))
    }

    /// True for the three rotation channels.
    pub fn is_rotation(self) -> bool {
        matches!(
            self,
            Channel::RotationX | Channel::RotationY | Channel::RotationZ
        )
    }

    /// The local axis the channel acts along.
    pub fn axis(self) -> Vector3<f64> {
        match self {
            Channel::PositionX | Channel::RotationX => Vector3::x(),
            Channel::PositionY | Channel::RotationY => Vector3::y(),
            Channel::PositionZ | Channel::RotationZ => Vector3::z(),
        }
    }
}

/// One joint of the BVH hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub(crate) name: String,
    pub(crate) parent: Option<usize>,
    pub(crate) offset: Vector3<f64>,
    pub(crate) channels: Vec<Channel>,
    pub(crate) first_channel: usize,
    pub(crate) end_site: Option<Vector3<f64>>,
}

impl Joint {
    /// The joint's name, unique in its file.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Index of the parent joint; `None` for the root. Parents precede their children.
    pub fn parent(&self) -> Option<usize> {
        self.parent
    }

    /// `OFFSET`: the joint's origin in its parent's frame (file units).
    pub fn offset(&self) -> Vector3<f64> {
        self.offset
    }

    /// The joint's channels, in the order of its `CHANNELS` line (which is also the order the
    /// rotations are composed in).
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// Index of the joint's first channel within a frame's values.
    pub fn first_channel(&self) -> usize {
        self.first_channel
    }

    /// The `End Site` offset in this joint's frame, if the joint has one.
    pub fn end_site(&self) -> Option<Vector3<f64>> {
        self.end_site
    }

    /// True when a channel of this joint translates it (so its offset is not fixed).
    pub fn has_position_channels(&self) -> bool {
        self.channels.iter().any(|channel| !channel.is_rotation())
    }
}

/// A parsed BVH file: the joint hierarchy and its motion, in the file's own units and axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Bvh {
    pub(crate) joints: Vec<Joint>,
    pub(crate) frame_time_s: f64,
    pub(crate) channel_count: usize,
    /// Frame-major: frame `i` is `values[i * channel_count..(i + 1) * channel_count]`.
    pub(crate) values: Vec<f64>,
}

/// World (file-frame) orientation and position of every joint at one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Pose {
    /// `q_file_joint` per joint, in joint order: maps a vector from the joint's local frame to
    /// the file's frame.
    pub q_file_joint: Vec<UnitQuaternion<f64>>,
    /// Each joint's origin in the file's frame, file units.
    pub position: Vec<Vector3<f64>>,
}

impl Bvh {
    /// Parses BVH text. Any defect gives one [`ParseError`] naming the line and the problem.
    pub fn parse(text: &str) -> Result<Bvh, ParseError> {
        crate::parse::parse(text)
    }

    /// The joints, parents before children (file order).
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|joint| joint.name == name)
    }

    /// Indices of the direct children of joint `index`.
    pub fn children(&self, index: usize) -> impl Iterator<Item = usize> + '_ {
        self.joints
            .iter()
            .enumerate()
            .filter(move |(_, joint)| joint.parent == Some(index))
            .map(|(child, _)| child)
    }

    /// Seconds between frames (`Frame Time`).
    pub fn frame_time_s(&self) -> f64 {
        self.frame_time_s
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.values
            .len()
            .checked_div(self.channel_count)
            .unwrap_or(0)
    }

    /// Channels per frame, summed over the joints.
    pub fn channel_count(&self) -> usize {
        self.channel_count
    }

    /// The channel values of one frame (degrees and file units), or `None` past the end.
    pub fn frame(&self, frame: usize) -> Option<&[f64]> {
        let start = frame.checked_mul(self.channel_count)?;
        self.values.get(start..start + self.channel_count)
    }

    /// Forward kinematics of one frame: every joint's orientation and position in the file's
    /// frame. `None` past the last frame.
    pub fn pose(&self, frame: usize) -> Option<Pose> {
        let mut pose = Pose::default();
        self.pose_into(frame, &mut pose).then_some(pose)
    }

    /// [`Bvh::pose`] into a reused buffer; returns false (leaving `pose` untouched) past the
    /// last frame.
    ///
    /// BVH semantics: a joint's local transform is its `OFFSET` plus any position channels,
    /// then its rotation channels composed in the order listed, each about the joint's own
    /// (already rotated) axes: `q_parent_joint = R_c1 · R_c2 · R_c3`.
    pub fn pose_into(&self, frame: usize, pose: &mut Pose) -> bool {
        let Some(values) = self.frame(frame) else {
            return false;
        };
        pose.q_file_joint.clear();
        pose.position.clear();
        for joint in &self.joints {
            let (q_parent_joint, translation) = joint.local_transform(values);
            let (q_file_joint, position) = match joint.parent {
                None => (q_parent_joint, translation),
                Some(parent) => {
                    let q_file_parent = pose.q_file_joint[parent];
                    (
                        q_file_parent * q_parent_joint,
                        pose.position[parent] + q_file_parent * translation,
                    )
                }
            };
            pose.q_file_joint.push(q_file_joint);
            pose.position.push(position);
        }
        true
    }
}

impl Joint {
    /// The joint's rotation in its parent's frame and its origin there, for one frame's values.
    fn local_transform(&self, frame_values: &[f64]) -> (UnitQuaternion<f64>, Vector3<f64>) {
        let mut q_parent_joint = UnitQuaternion::identity();
        let mut translation = self.offset;
        let values = &frame_values[self.first_channel..self.first_channel + self.channels.len()];
        for (channel, &value) in self.channels.iter().zip(values) {
            if channel.is_rotation() {
                let axis = nalgebra::Unit::new_unchecked(channel.axis());
                q_parent_joint *= UnitQuaternion::from_axis_angle(&axis, value.to_radians());
            } else {
                translation += channel.axis() * value;
            }
        }
        (q_parent_joint, translation)
    }
}
