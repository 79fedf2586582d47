//! Checks shared by the fixture tests (always run) and the ../shared/data tests: what a right
//! retargeting of real human motion must look like.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::Path;

use mocap_bvh::{Bvh, ClipFrame, RetargetSettings, RetargetedClip, RigMapping, Segment, retarget};
use nalgebra::{Matrix3, SymmetricEigen, UnitQuaternion, Vector2, Vector3};

/// Parses and retargets a clip with the built-in CMU mapping.
pub fn load(path: &Path, settings: &RetargetSettings) -> (Bvh, RetargetedClip) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|error| panic!("{path:?}: {error}"));
    let bvh = Bvh::parse(&text).unwrap_or_else(|error| panic!("{path:?}: {error}"));
    let clip = retarget(&bvh, &RigMapping::cmu(), settings)
        .unwrap_or_else(|error| panic!("{path:?}: {error}"));
    (bvh, clip)
}

/// The rotation vector (axis × angle) in degrees, in the rotation's own (parent) frame.
pub fn rotation_vector_deg(rotation: &UnitQuaternion<f64>) -> Vector3<f64> {
    rotation.scaled_axis().map(f64::to_degrees)
}

/// [z, y, x] degrees of intrinsic Z-Y'-X'' (docs/conventions.md).
pub fn euler_zyx_deg(rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    let (x, y, z) = rotation.euler_angles();
    [z.to_degrees(), y.to_degrees(), x.to_degrees()]
}

fn slot(clip: &RetargetedClip, segment: Segment) -> usize {
    clip.slot(segment)
        .unwrap_or_else(|| panic!("{segment} is not mapped"))
}

/// `q_parent_child` of the joint named by `child` in `frame`.
pub fn joint(clip: &RetargetedClip, frame: &ClipFrame, child: Segment) -> UnitQuaternion<f64> {
    clip.joint_rotations(frame)
        .into_iter()
        .find(|joint| joint.child == child)
        .unwrap_or_else(|| panic!("no joint for {child}"))
        .q_parent_child
}

/// The pelvis joint's mean horizontal speed from the first frame to the last, m/s.
pub fn walking_speed_m_s(clip: &RetargetedClip) -> f64 {
    let pelvis = slot(clip, Segment::Pelvis);
    let frames = clip.frames();
    let travel =
        frames[frames.len() - 1].joint_position_m[pelvis] - frames[0].joint_position_m[pelvis];
    horizontal(&travel).norm() / clip.duration_s()
}

fn horizontal(vector: &Vector3<f64>) -> Vector2<f64> {
    Vector2::new(vector.x, vector.y)
}

fn angle_deg(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.angle(b).to_degrees()
}

/// Over every window of about one second (the whole clip if shorter), the pelvis's mean
/// horizontal x axis points within `tolerance_deg` of the direction the pelvis travelled.
pub fn pelvis_faces_travel(clip: &RetargetedClip, name: &str, tolerance_deg: f64) {
    let pelvis = slot(clip, Segment::Pelvis);
    let frames = clip.frames();
    let window = frames
        .len()
        .min((1.0 / clip.frame_time_s()).round() as usize);
    let mut checked = 0;
    for start in (0..=frames.len() - window).step_by(window / 4 + 1) {
        let span = &frames[start..start + window];
        let travel = horizontal(
            &(span[window - 1].joint_position_m[pelvis] - span[0].joint_position_m[pelvis]),
        );
        if travel.norm() < 0.3 {
            continue; // standing still: no direction of travel to compare with
        }
        let heading: Vector2<f64> = span
            .iter()
            .map(|frame| horizontal(&(frame.q_world_segment[pelvis] * Vector3::x())).normalize())
            .sum();
        let error = angle_deg(&heading, &travel);
        assert!(
            error <= tolerance_deg,
            "{name}: frames {start}..{}: pelvis faces {error:.1}° off the direction of travel",
            start + window
        );
        checked += 1;
    }
    assert!(
        checked > 0,
        "{name}: the pelvis never travelled 0.3 m in a window"
    );
}

/// The head joint stays at least 0.3 m above the pelvis joint in every frame.
pub fn head_above_pelvis(clip: &RetargetedClip, name: &str) {
    let (head, pelvis) = (slot(clip, Segment::Head), slot(clip, Segment::Pelvis));
    for (index, frame) in clip.frames().iter().enumerate() {
        let height = frame.joint_position_m[head].z - frame.joint_position_m[pelvis].z;
        assert!(
            height > 0.3,
            "{name}: frame {index}: head only {height:.2} m above the pelvis"
        );
    }
}

/// Knees hinge about the shank's y axis (x and z rotation small against y), flex one way
/// (never hyperextend by more than 3°) and flex by at least `min_peak_deg` at some point.
pub fn knees_hinge_about_y(clip: &RetargetedClip, name: &str, min_peak_deg: f64) {
    for knee in [Segment::LeftShank, Segment::RightShank] {
        let mut peak: f64 = 0.0;
        for (index, frame) in clip.frames().iter().enumerate() {
            let rotation = rotation_vector_deg(&joint(clip, frame, knee));
            assert!(
                rotation.y >= -3.0,
                "{name}: frame {index}: {knee} hyperextends, rotation {rotation:?}°"
            );
            let off_axis = rotation.x.abs().max(rotation.z.abs());
            assert!(
                off_axis <= 3.0 + 0.1 * rotation.y.abs(),
                "{name}: frame {index}: {knee} rotates off its hinge, rotation {rotation:?}°"
            );
            peak = peak.max(rotation.y);
        }
        assert!(
            peak >= min_peak_deg,
            "{name}: {knee} flexes only {peak:.1}°"
        );
    }
}

/// Thighs point down within 53° of the vertical and shanks below the horizontal (in swing the
/// shank trails far back) in every frame, and the left hip and knee stay to the left of the
/// right ones (along the pelvis's y axis).
pub fn left_leg_left_of_right(clip: &RetargetedClip, name: &str) {
    let pelvis = slot(clip, Segment::Pelvis);
    for (index, frame) in clip.frames().iter().enumerate() {
        for (leg, highest) in [
            (Segment::LeftThigh, -0.6),
            (Segment::RightThigh, -0.6),
            (Segment::LeftShank, -0.2),
            (Segment::RightShank, -0.2),
        ] {
            let bone = frame.q_world_segment[slot(clip, leg)] * leg.bone_direction();
            assert!(
                bone.z < highest,
                "{name}: frame {index}: {leg} points {bone:?}"
            );
        }
        let pelvis_left = frame.q_world_segment[pelvis] * Vector3::y();
        for (left, right, min_m) in [
            (Segment::LeftThigh, Segment::RightThigh, 0.12),
            (Segment::LeftShank, Segment::RightShank, 0.0),
        ] {
            let apart = (frame.joint_position_m[slot(clip, left)]
                - frame.joint_position_m[slot(clip, right)])
            .dot(&pelvis_left);
            assert!(
                apart > min_m,
                "{name}: frame {index}: {left} only {apart:.3} m left of {right}"
            );
        }
    }
}

/// In flat stance (the foot joint slower than 0.25 m/s; heights would not do, some walks
/// climb a slope) the foot frame is level: the median pitch of its x axis off the horizontal
/// is below `pitch_tolerance_deg`, and the median tilt of its z axis (pitch and roll) below
/// twice that.
pub fn feet_flat_in_stance(clip: &RetargetedClip, name: &str, pitch_tolerance_deg: f64) {
    let frames = clip.frames();
    let median = |mut values: Vec<f64>| {
        values.sort_by(f64::total_cmp);
        values[values.len() / 2]
    };
    for foot in [Segment::LeftFoot, Segment::RightFoot] {
        let slot = slot(clip, foot);
        let stance: Vec<UnitQuaternion<f64>> = (1..frames.len() - 1)
            .filter(|&index| {
                let step = frames[index + 1].joint_position_m[slot]
                    - frames[index - 1].joint_position_m[slot];
                step.norm() / (2.0 * clip.frame_time_s()) < 0.25
            })
            .map(|index| frames[index].q_world_segment[slot])
            .collect();
        assert!(
            stance.len() >= 3,
            "{name}: {foot} has only {} stance frames",
            stance.len()
        );
        let pitch = median(
            stance
                .iter()
                .map(|q| {
                    (q * Vector3::x())
                        .z
                        .clamp(-1.0, 1.0)
                        .asin()
                        .to_degrees()
                        .abs()
                })
                .collect(),
        );
        let tilt = median(
            stance
                .iter()
                .map(|q| (q * Vector3::z()).z.clamp(-1.0, 1.0).acos().to_degrees())
                .collect(),
        );
        assert!(
            pitch <= pitch_tolerance_deg && tilt <= 2.0 * pitch_tolerance_deg,
            "{name}: {foot} in stance: median pitch {pitch:.1}°, tilt {tilt:.1}°"
        );
    }
}

/// Elbows flex one way only: the left about the forearm's −z, the right about +z (the
/// T-pose arms point along ±y, so forward flexion turns them about z with opposite signs).
pub fn elbows_flex_one_way(clip: &RetargetedClip, name: &str) {
    for (elbow, sign) in [(Segment::LeftForearm, -1.0), (Segment::RightForearm, 1.0)] {
        for (index, frame) in clip.frames().iter().enumerate() {
            let rotation = rotation_vector_deg(&joint(clip, frame, elbow));
            assert!(
                sign * rotation.z >= -3.0,
                "{name}: frame {index}: {elbow} hyperextends, rotation {rotation:?}°"
            );
        }
    }
}

/// Left and right mirror each other: averaged over the clips, every left joint's Euler angles
/// [z, y, x] match the right joint's [−z, y, −x] within `tolerance_deg`.
pub fn left_mirrors_right(clips: &[RetargetedClip], tolerance_deg: f64) {
    let pairs = [
        (Segment::LeftUpperArm, Segment::RightUpperArm),
        (Segment::LeftForearm, Segment::RightForearm),
        (Segment::LeftThigh, Segment::RightThigh),
        (Segment::LeftShank, Segment::RightShank),
        (Segment::LeftFoot, Segment::RightFoot),
    ];
    for (left, right) in pairs {
        let mut sum_left = Vector3::zeros();
        let mut sum_right_mirrored = Vector3::zeros();
        let mut count = 0.0;
        for clip in clips {
            for frame in clip.frames() {
                let [z, y, x] = euler_zyx_deg(&joint(clip, frame, left));
                sum_left += Vector3::new(z, y, x);
                let [z, y, x] = euler_zyx_deg(&joint(clip, frame, right));
                sum_right_mirrored += Vector3::new(-z, y, -x);
                count += 1.0;
            }
        }
        let (mean_left, mean_right) = (sum_left / count, sum_right_mirrored / count);
        let difference = (mean_left - mean_right).abs().max();
        assert!(
            difference <= tolerance_deg,
            "{} and mirrored {} differ by {difference:.1}°: mean [z, y, x] {mean_left:?} vs {mean_right:?}",
            left.joint_name().unwrap_or("?"),
            right.joint_name().unwrap_or("?"),
        );
    }
}

/// For every frame and every segment mapped with `toward` a child joint, the bone direction
/// from `q_world_segment` matches the BVH joint-to-child vector (from the rig's own forward
/// kinematics) within `tolerance_deg`; returns the largest deviation seen.
pub fn bones_follow_rig(bvh: &Bvh, clip: &RetargetedClip, tolerance_deg: f64) -> f64 {
    let children = [
        (Segment::LeftUpperArm, "CC_Base_L_Forearm"),
        (Segment::LeftForearm, "CC_Base_L_Hand"),
        (Segment::LeftHand, "CC_Base_L_Mid1"),
        (Segment::RightUpperArm, "CC_Base_R_Forearm"),
        (Segment::RightForearm, "CC_Base_R_Hand"),
        (Segment::RightHand, "CC_Base_R_Mid1"),
        (Segment::LeftThigh, "CC_Base_L_Calf"),
        (Segment::LeftShank, "CC_Base_L_Foot"),
        (Segment::RightThigh, "CC_Base_R_Calf"),
        (Segment::RightShank, "CC_Base_R_Foot"),
    ];
    let mut worst: f64 = 0.0;
    for (index, frame) in clip.frames().iter().enumerate() {
        let pose = bvh
            .pose(index + clip.dropped_leading_frames())
            .expect("the clip's frames come from the file");
        for (segment, child) in children {
            let joint = bvh.joint_index(clip.joint_name(segment).unwrap()).unwrap();
            let child = bvh.joint_index(child).unwrap();
            let rig_bone = clip.q_world_file() * (pose.position[child] - pose.position[joint]);
            let our_bone = frame.q_world_segment[slot(clip, segment)] * segment.bone_direction();
            let deviation = rig_bone.angle(&our_bone).to_degrees();
            assert!(
                deviation <= tolerance_deg,
                "frame {index}: {segment} bone {deviation:.2}° off the rig's"
            );
            worst = worst.max(deviation);
        }
    }
    worst
}

/// A joint is a hinge about `axis` (of our segment frames) when its rotation vectors over a
/// clip vary along one direction (over 99% of the variance) within `tolerance_deg` of it.
pub fn hinges_about(
    clip: &RetargetedClip,
    name: &str,
    child: Segment,
    axis: Vector3<f64>,
    tolerance_deg: f64,
) {
    let rotations: Vec<Vector3<f64>> = clip
        .frames()
        .iter()
        .map(|frame| rotation_vector_deg(&joint(clip, frame, child)))
        .collect();
    let mean = rotations.iter().sum::<Vector3<f64>>() / rotations.len() as f64;
    let covariance: Matrix3<f64> = rotations
        .iter()
        .map(|rotation| (rotation - mean) * (rotation - mean).transpose())
        .sum();
    let eigen = SymmetricEigen::new(covariance);
    let largest = eigen.eigenvalues.imax();
    let principal = eigen.eigenvectors.column(largest).into_owned();
    let share = eigen.eigenvalues[largest] / eigen.eigenvalues.sum();
    let off_axis = principal
        .angle(&axis)
        .min(principal.angle(&-axis))
        .to_degrees();
    assert!(
        off_axis <= tolerance_deg && share > 0.99,
        "{name}: {} turns about {principal:?}, {off_axis:.1}° off {axis:?}, with {share:.3} of its variance",
        child.joint_name().unwrap_or("?")
    );
}
