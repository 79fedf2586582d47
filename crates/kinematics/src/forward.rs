//! Forward kinematics: where each segment is in the earth frame, for visualisation, BVH export
//! and the simulator's sensor positions.

use nalgebra::{Point3, UnitQuaternion, Vector3};

use crate::chain::ChainError;
use crate::shape::{Per, check_per};
use crate::skeleton::Skeleton;

/// One segment placed in the earth frame (ENU, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPose {
    /// Segment orientation `q_earth_segment`.
    pub q_earth_segment: UnitQuaternion<f64>,
    /// The segment origin (its proximal joint), earth frame, metres.
    pub origin: Point3<f64>,
    /// The end of its bone, earth frame, metres.
    pub bone_end: Point3<f64>,
}

impl Default for SegmentPose {
    fn default() -> Self {
        Self {
            q_earth_segment: UnitQuaternion::identity(),
            origin: Point3::origin(),
            bone_end: Point3::origin(),
        }
    }
}

impl SegmentPose {
    /// A point given in the segment frame (metres from its origin, e.g. a sensor position),
    /// in the earth frame.
    pub fn to_earth(&self, p_segment: &Vector3<f64>) -> Point3<f64> {
        self.origin + self.q_earth_segment * p_segment
    }
}

/// Places every segment from the root's pose and the joint rotations: orientations walk down
/// as `q_earth_child = q_earth_parent · q_parent_child`, and each child's origin is its
/// parent's origin plus the attach offset rotated into earth. `root_position` is the root
/// segment's origin (the neck base for the default body).
pub fn forward_kinematics(
    skeleton: &Skeleton,
    q_earth_root: &UnitQuaternion<f64>,
    root_position: &Point3<f64>,
    q_parent_child: &[UnitQuaternion<f64>],
    poses: &mut [SegmentPose],
) -> Result<(), ChainError> {
    check_per(skeleton, Per::Joint, "q_parent_child", q_parent_child.len())?;
    place(
        skeleton,
        root_position,
        poses,
        |segment, parent| match parent {
            None => *q_earth_root,
            Some(parent) => parent.q_earth_segment * q_parent_child[segment - 1],
        },
    )
}

/// Places every segment from given segment orientations (one per segment) and the root's
/// position.
pub fn place_segments(
    skeleton: &Skeleton,
    root_position: &Point3<f64>,
    q_earth_segment: &[UnitQuaternion<f64>],
    poses: &mut [SegmentPose],
) -> Result<(), ChainError> {
    check_per(
        skeleton,
        Per::Segment,
        "q_earth_segment",
        q_earth_segment.len(),
    )?;
    place(skeleton, root_position, poses, |segment, _| {
        q_earth_segment[segment]
    })
}

/// The calibration T-pose facing east (heading 0), root at the earth origin: every segment
/// frame is the earth frame.
pub fn rest_pose(skeleton: &Skeleton) -> Vec<SegmentPose> {
    let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
    let identity = vec![UnitQuaternion::identity(); skeleton.segment_count()];
    place_segments(skeleton, &Point3::origin(), &identity, &mut poses)
        .expect("slices are sized from the skeleton");
    poses
}

fn place(
    skeleton: &Skeleton,
    root_position: &Point3<f64>,
    poses: &mut [SegmentPose],
    orientation: impl Fn(usize, Option<&SegmentPose>) -> UnitQuaternion<f64>,
) -> Result<(), ChainError> {
    check_per(skeleton, Per::Segment, "poses", poses.len())?;
    for &index in skeleton.walk_order() {
        let segment = &skeleton.segments()[index];
        let parent = segment.parent().map(|p| poses[p]);
        let q_earth_segment = orientation(index, parent.as_ref());
        let origin = match parent {
            None => *root_position,
            Some(parent) => parent.to_earth(&segment.attach()),
        };
        poses[index] = SegmentPose {
            q_earth_segment,
            origin,
            bone_end: origin + q_earth_segment * segment.bone_end(),
        };
    }
    Ok(())
}
