//! Skeleton names for the spec, and the bridge to `mocap-kinematics`: the running
//! [`Skeleton`] gives the spec its names and the hybrid its nominal mounts, so both come
//! from the one skeleton file.

use mocap_kinematics::Skeleton;
use nalgebra::UnitQuaternion;

use crate::error::SpecError;
use crate::spec::FeatureSpec;

/// Segment and joint names of a skeleton, in their stable order (docs/conventions.md).
///
/// The first segment is the root; joint `k` is the joint of segment `k + 1`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SkeletonLayout {
    pub(crate) name: String,
    pub(crate) segments: Vec<String>,
    pub(crate) joints: Vec<String>,
}

impl SkeletonLayout {
    /// The default 13-segment skeleton rooted at the head (docs/conventions.md).
    pub fn default_13() -> Self {
        let segments = [
            "head",
            "chest",
            "pelvis",
            "left_upper_arm",
            "left_forearm",
            "left_hand",
            "right_upper_arm",
            "right_forearm",
            "right_hand",
            "left_thigh",
            "left_shank",
            "right_thigh",
            "right_shank",
        ];
        let joints = [
            "neck",
            "lower_back",
            "left_shoulder",
            "left_elbow",
            "left_wrist",
            "right_shoulder",
            "right_elbow",
            "right_wrist",
            "left_hip",
            "left_knee",
            "right_hip",
            "right_knee",
        ];
        Self::new("default_13", &segments, &joints).expect("the default skeleton is valid")
    }

    /// A skeleton from its name, segment names (root first) and joint names (one per
    /// non-root segment, in segment order). Names are `[a-z0-9_]+` and unique.
    pub fn new(name: &str, segments: &[&str], joints: &[&str]) -> Result<Self, SpecError> {
        let owned = |names: &[&str]| names.iter().map(|n| n.to_string()).collect();
        Self::from_owned(name.to_owned(), owned(segments), owned(joints))
    }

    pub(crate) fn from_owned(
        name: String,
        segments: Vec<String>,
        joints: Vec<String>,
    ) -> Result<Self, SpecError> {
        check_name(&name)?;
        if segments.is_empty() || joints.len() + 1 != segments.len() {
            return Err(SpecError::JointCount {
                skeleton: name,
                segments: segments.len(),
                joints: joints.len(),
            });
        }
        let mut seen = std::collections::HashSet::new();
        for part in segments.iter().chain(&joints) {
            check_name(part)?;
            if !seen.insert(part.as_str()) {
                return Err(SpecError::Name {
                    name: part.clone(),
                    reason: "appears twice among the segments and joints",
                });
            }
        }
        Ok(Self {
            name,
            segments,
            joints,
        })
    }

    /// The skeleton's name, e.g. `default_13`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Segment names, root first.
    pub fn segments(&self) -> &[String] {
        &self.segments
    }

    /// Joint names; joint `k` belongs to segment `k + 1`.
    pub fn joints(&self) -> &[String] {
        &self.joints
    }
}

fn check_name(name: &str) -> Result<(), SpecError> {
    let reason = if name.is_empty() {
        "it is empty"
    } else if !name
        .bytes()
        .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
    {
        "only a-z, 0-9 and _ are allowed"
    } else {
        return Ok(());
    };
    Err(SpecError::Name {
        name: name.to_owned(),
        reason,
    })
}

impl SkeletonLayout {
    /// The segment and joint names of a kinematics skeleton, in its order.
    pub fn from_skeleton(skeleton: &Skeleton) -> Result<Self, SpecError> {
        let segments: Vec<&str> = skeleton.segments().iter().map(|s| s.name()).collect();
        let joints = skeleton.joint_names();
        let joints: Vec<&str> = joints.iter().map(String::as_str).collect();
        Self::new(skeleton.name(), &segments, &joints)
    }
}

/// The nominal `q_segment_sensor` of each IMU the spec reads, in the spec's order
/// (segment-major, the first `imus_per_segment` slots of each segment); checking the spec
/// against the skeleton on the way.
///
/// Fails when the skeleton's names differ from the spec's, or a segment has fewer IMU
/// slots than the spec reads.
pub fn nominal_mounts(
    skeleton: &Skeleton,
    spec: &FeatureSpec,
) -> Result<Vec<UnitQuaternion<f64>>, SpecError> {
    let layout = SkeletonLayout::from_skeleton(skeleton)?;
    if &layout != spec.skeleton() {
        return Err(SpecError::NotASubset {
            wanted: format!(
                "the segments and joints of spec skeleton {}",
                spec.skeleton().name()
            ),
            available: format!("skeleton {}", skeleton.name()),
        });
    }
    let nominal = skeleton.nominal_displacements();
    let per_segment = spec.params().imus_per_segment;
    let mut mounts = Vec::with_capacity(spec.imu_count());
    for (segment, name) in spec.skeleton().segments().iter().enumerate() {
        for slot in 0..per_segment {
            let imu = skeleton
                .imu_index(segment, slot)
                .ok_or_else(|| SpecError::NotASubset {
                    wanted: format!("{per_segment} IMUs on {name}"),
                    available: format!("{} IMU slot(s)", skeleton.imu_range(segment).len()),
                })?;
            mounts.push(nominal[imu]);
        }
    }
    Ok(mounts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::FeatureParams;

    #[test]
    fn the_built_in_layout_names_what_the_kinematics_skeleton_names() {
        let from_kinematics = SkeletonLayout::from_skeleton(&Skeleton::default_13()).unwrap();
        assert_eq!(from_kinematics, SkeletonLayout::default_13());
    }

    #[test]
    fn mounts_follow_the_spec_order_and_missing_slots_are_refused() {
        let two = Skeleton::default_13_2imu();
        let params = FeatureParams {
            imus_per_segment: 2,
            ..FeatureParams::default()
        };
        let spec = FeatureSpec::new(SkeletonLayout::from_skeleton(&two).unwrap(), params).unwrap();
        assert_eq!(
            nominal_mounts(&two, &spec).unwrap(),
            two.nominal_displacements()
        );
        // One IMU per segment from the two-IMU body: every segment's first slot.
        let one = spec.select(FeatureParams::default()).unwrap();
        let mounts = nominal_mounts(&two, &one).unwrap();
        let firsts: Vec<_> = (0..13)
            .map(|s| two.nominal_displacements()[two.imu_index(s, 0).unwrap()])
            .collect();
        assert_eq!(mounts, firsts);
        let error = nominal_mounts(&Skeleton::default_13(), &spec).unwrap_err();
        assert!(matches!(error, SpecError::NotASubset { .. }), "{error}");
    }
}
