//! The target segments of docs/conventions.md: names, stable indices, the tree rooted at the
//! head and each segment's bone direction. This crate does not depend on the kinematics crate,
//! so it carries its own copy of that table; the names and indices are the contract.

use nalgebra::Vector3;

/// A body segment of the default skeleton (docs/conventions.md), in index order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Segment {
    /// 0, the root.
    Head,
    /// 1, child of the head (joint: neck).
    Chest,
    /// 2, child of the chest (joint: lower back).
    Pelvis,
    /// 3, child of the chest (left shoulder).
    LeftUpperArm,
    /// 4, child of the left upper arm (left elbow).
    LeftForearm,
    /// 5, child of the left forearm (left wrist).
    LeftHand,
    /// 6, child of the chest (right shoulder).
    RightUpperArm,
    /// 7, child of the right upper arm (right elbow).
    RightForearm,
    /// 8, child of the right forearm (right wrist).
    RightHand,
    /// 9, child of the pelvis (left hip).
    LeftThigh,
    /// 10, child of the left thigh (left knee).
    LeftShank,
    /// 11, child of the pelvis (right hip).
    RightThigh,
    /// 12, child of the right thigh (right knee).
    RightShank,
    /// 13, child of the left shank (left ankle), 15-segment variant only.
    LeftFoot,
    /// 14, child of the right shank (right ankle), 15-segment variant only.
    RightFoot,
}

impl Segment {
    /// All 15 segments in index order.
    pub const ALL: [Segment; 15] = [
        Segment::Head,
        Segment::Chest,
        Segment::Pelvis,
        Segment::LeftUpperArm,
        Segment::LeftForearm,
        Segment::LeftHand,
        Segment::RightUpperArm,
        Segment::RightForearm,
        Segment::RightHand,
        Segment::LeftThigh,
        Segment::LeftShank,
        Segment::RightThigh,
        Segment::RightShank,
        Segment::LeftFoot,
        Segment::RightFoot,
    ];

    /// The 13 segments of the default skeleton; a rig mapping must map all of them.
    pub const REQUIRED: &'static [Segment] = Segment::ALL.split_at(13).0;

    /// The segment's stable index (the wire format's slot).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The segment with this index.
    pub fn from_index(index: usize) -> Option<Segment> {
        Segment::ALL.get(index).copied()
    }

    /// The snake-case name used in docs/conventions.md and in mapping files.
    pub fn name(self) -> &'static str {
        match self {
            Segment::Head => "head",
            Segment::Chest => "chest",
            Segment::Pelvis => "pelvis",
            Segment::LeftUpperArm => "left_upper_arm",
            Segment::LeftForearm => "left_forearm",
            Segment::LeftHand => "left_hand",
            Segment::RightUpperArm => "right_upper_arm",
            Segment::RightForearm => "right_forearm",
            Segment::RightHand => "right_hand",
            Segment::LeftThigh => "left_thigh",
            Segment::LeftShank => "left_shank",
            Segment::RightThigh => "right_thigh",
            Segment::RightShank => "right_shank",
            Segment::LeftFoot => "left_foot",
            Segment::RightFoot => "right_foot",
        }
    }

    /// The segment with this name.
    pub fn from_name(name: &str) -> Option<Segment> {
        Segment::ALL
            .into_iter()
            .find(|segment| segment.name() == name)
    }

    /// The parent in the tree rooted at the head; `None` for the head.
    pub fn parent(self) -> Option<Segment> {
        use Segment::*;
        Some(match self {
            Head => return None,
            Chest => Head,
            Pelvis | LeftUpperArm | RightUpperArm => Chest,
            LeftForearm => LeftUpperArm,
            LeftHand => LeftForearm,
            RightForearm => RightUpperArm,
            RightHand => RightForearm,
            LeftThigh | RightThigh => Pelvis,
            LeftShank => LeftThigh,
            RightShank => RightThigh,
            LeftFoot => LeftShank,
            RightFoot => RightShank,
        })
    }

    /// The joint between this segment and its parent, named by the child as the conventions
    /// do (`neck` for the chest); `None` for the head.
    pub fn joint_name(self) -> Option<&'static str> {
        use Segment::*;
        Some(match self {
            Head => return None,
            Chest => "neck",
            Pelvis => "lower_back",
            LeftUpperArm => "left_shoulder",
            LeftForearm => "left_elbow",
            LeftHand => "left_wrist",
            RightUpperArm => "right_shoulder",
            RightForearm => "right_elbow",
            RightHand => "right_wrist",
            LeftThigh => "left_hip",
            LeftShank => "left_knee",
            RightThigh => "right_hip",
            RightShank => "right_knee",
            LeftFoot => "left_ankle",
            RightFoot => "right_ankle",
        })
    }

    /// The bone direction in the segment's own frame (x forward, y left, z up in the T-pose):
    /// head +z, chest and pelvis −z (the tree hangs from the head), left arm +y, right arm −y,
    /// legs −z, feet +x.
    pub fn bone_direction(self) -> Vector3<f64> {
        use Segment::*;
        match self {
            Head => Vector3::z(),
            Chest | Pelvis | LeftThigh | LeftShank | RightThigh | RightShank => -Vector3::z(),
            LeftUpperArm | LeftForearm | LeftHand => Vector3::y(),
            RightUpperArm | RightForearm | RightHand => -Vector3::y(),
            LeftFoot | RightFoot => Vector3::x(),
        }
    }

    /// The same segment on the other side of the body (itself for head, chest and pelvis).
    pub fn mirror(self) -> Segment {
        use Segment::*;
        match self {
            Head | Chest | Pelvis => self,
            LeftUpperArm => RightUpperArm,
            LeftForearm => RightForearm,
            LeftHand => RightHand,
            RightUpperArm => LeftUpperArm,
            RightForearm => LeftForearm,
            RightHand => LeftHand,
            LeftThigh => RightThigh,
            LeftShank => RightShank,
            RightThigh => LeftThigh,
            RightShank => LeftShank,
            LeftFoot => RightFoot,
            RightFoot => LeftFoot,
        }
    }
}

impl std::fmt::Display for Segment {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(self.name())
    }
}
