//! The paper's rotation chain: Eq. 2 (joint rotations from sensor orientations and
//! displacements) and Eq. 3 (displacement labels from ground-truth joint rotations).

use nalgebra::UnitQuaternion;

use crate::quat::{QuaternionMean, is_finite, mean_of_two};
use crate::shape::{LengthMismatch, Per, check_per};
use crate::skeleton::Skeleton;

type Rotation = UnitQuaternion<f64>;

/// Why a chain computation was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    /// A slice argument has the wrong length for the skeleton.
    #[error(transparent)]
    Length(#[from] LengthMismatch),
    /// An IMU index beyond the skeleton's IMUs.
    #[error("IMU {imu} does not exist: the skeleton has {count} IMUs")]
    NoSuchImu {
        /// The index given.
        imu: usize,
        /// The skeleton's IMU count.
        count: usize,
    },
    /// An IMU weight that is negative or not finite.
    #[error("IMU {imu}: weight {weight} is not a finite number >= 0")]
    BadWeight {
        /// The IMU (flat index).
        imu: usize,
        /// The rejected weight.
        weight: f64,
    },
}

/// Eq. 2 and Eq. 3 over one skeleton, with reusable buffers so that the per-frame calls
/// allocate nothing.
///
/// Per-IMU slices are in the skeleton's flat IMU order ([`Skeleton::imu_slots`]); per-joint
/// slices in joint order (joint `k` is segment `k + 1`). A missing sensor reading is `None`
/// (a reading or displacement with a non-finite component counts as missing); anything
/// computed from it is `None` too.
///
/// **Several IMUs on one segment.** Each IMU `k` gives its own estimate of the segment,
/// `q_earth_sensor_k · q_segment_sensor_k⁻¹`; the segment orientation is their weighted
/// quaternion average (Markley's eigenvector method, [`QuaternionMean`]) with the per-IMU
/// weights of [`RotationChain::set_imu_weight`] (all 1 at first; 0 leaves an IMU out). A
/// later estimator can lower the weight of a sensor it believes has slipped. Two equally
/// weighted IMUs that disagree by exactly 180° have no mean: the segment is then `None`.
#[derive(Debug, Clone)]
pub struct RotationChain {
    skeleton: Skeleton,
    imu_weights: Vec<f64>,
    q_earth_segment: Vec<Option<Rotation>>,
}

impl RotationChain {
    /// A chain for this skeleton, every IMU weighted 1.
    pub fn new(skeleton: Skeleton) -> Self {
        Self {
            imu_weights: vec![1.0; skeleton.imu_count()],
            q_earth_segment: vec![None; skeleton.segment_count()],
            skeleton,
        }
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The per-IMU weights of the segment average, flat IMU order.
    pub fn imu_weights(&self) -> &[f64] {
        &self.imu_weights
    }

    /// Sets one IMU's weight in its segment's average (finite, ≥ 0; 0 leaves it out).
    pub fn set_imu_weight(&mut self, imu: usize, weight: f64) -> Result<(), ChainError> {
        let count = self.imu_weights.len();
        let slot = self
            .imu_weights
            .get_mut(imu)
            .ok_or(ChainError::NoSuchImu { imu, count })?;
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(ChainError::BadWeight { imu, weight });
        }
        *slot = weight;
        Ok(())
    }

    /// Segment orientations `q_earth_segment = q_earth_sensor · q_segment_sensor⁻¹` (the
    /// identity behind the paper's Eq. 2), combined over each segment's IMUs by the weighted
    /// average. `None` for a segment with no present, positively weighted reading.
    pub fn segment_orientations(
        &mut self,
        q_earth_sensor: &[Option<Rotation>],
        q_segment_sensor: &[Rotation],
    ) -> Result<&[Option<Rotation>], ChainError> {
        check_per(
            &self.skeleton,
            Per::Imu,
            "q_earth_sensor",
            q_earth_sensor.len(),
        )?;
        check_per(
            &self.skeleton,
            Per::Imu,
            "q_segment_sensor",
            q_segment_sensor.len(),
        )?;
        for segment in 0..self.skeleton.segment_count() {
            self.q_earth_segment[segment] = self.combine(segment, q_earth_sensor, q_segment_sensor);
        }
        Ok(&self.q_earth_segment)
    }

    /// The segment orientations of the last [`RotationChain::segment_orientations`],
    /// [`RotationChain::joint_rotations`] or [`RotationChain::displacement_labels`] call.
    pub fn last_segment_orientations(&self) -> &[Option<Rotation>] {
        &self.q_earth_segment
    }

    /// The paper's Eq. 2: every joint rotation
    /// `R_{B_j}^{B_i} = R_{S_i}^{B_i} · (R_{S_i}^G)⁻¹ · R_{S_j}^G · (R_{S_j}^{B_j})⁻¹`,
    /// i.e. `q_parent_child = q_earth_parent⁻¹ · q_earth_child` with each segment orientation
    /// from its sensors and displacements `q_segment_sensor` (the calibration for the
    /// baseline, a network's prediction for the hybrid). Writes one entry per joint; a joint
    /// is `None` when either of its segments is.
    pub fn joint_rotations(
        &mut self,
        q_earth_sensor: &[Option<Rotation>],
        q_segment_sensor: &[Rotation],
        q_parent_child: &mut [Option<Rotation>],
    ) -> Result<(), ChainError> {
        check_per(
            &self.skeleton,
            Per::Joint,
            "q_parent_child",
            q_parent_child.len(),
        )?;
        self.segment_orientations(q_earth_sensor, q_segment_sensor)?;
        for joint in self.skeleton.joints() {
            q_parent_child[joint.index] = match (
                self.q_earth_segment[joint.parent],
                self.q_earth_segment[joint.child],
            ) {
                (Some(parent), Some(child)) => Some(parent.inverse() * child),
                _ => None,
            };
        }
        Ok(())
    }

    /// The paper's Eq. 3, its method-1 training labels: every IMU's displacement
    /// `q_segment_sensor` from ground-truth joint rotations and the sensors' fused
    /// orientations, walking down from the root (the head), whose sensors are assumed not to
    /// move: their calibration values are kept.
    ///
    /// Derived from Eq. 2 (the paper prints the joint's inverse loosely):
    /// `R_{S_j}^{B_j} = (R_{B_j}^{B_i})⁻¹ · R_{S_i}^{B_i} · (R_{S_i}^G)⁻¹ · R_{S_j}^G`. Walking
    /// down, the factor after the joint is the parent's earth orientation, so the chain keeps
    /// `q_earth_child = q_earth_parent · q_parent_child` and each label is
    /// `q_earth_segment⁻¹ · q_earth_sensor`. Feeding the labels back to Eq. 2 returns the
    /// ground-truth joints.
    ///
    /// `q_segment_sensor_calibrated` is per IMU (only the root's entries are read). A label is
    /// `None` when its reading is missing, or when no root reading is present.
    pub fn displacement_labels(
        &mut self,
        q_parent_child: &[Rotation],
        q_earth_sensor: &[Option<Rotation>],
        q_segment_sensor_calibrated: &[Rotation],
        q_segment_sensor_labels: &mut [Option<Rotation>],
    ) -> Result<(), ChainError> {
        let skeleton = &self.skeleton;
        check_per(skeleton, Per::Joint, "q_parent_child", q_parent_child.len())?;
        check_per(skeleton, Per::Imu, "q_earth_sensor", q_earth_sensor.len())?;
        let calibrated = q_segment_sensor_calibrated.len();
        check_per(
            skeleton,
            Per::Imu,
            "q_segment_sensor_calibrated",
            calibrated,
        )?;
        let labels = q_segment_sensor_labels.len();
        check_per(skeleton, Per::Imu, "q_segment_sensor_labels", labels)?;
        let root = self.skeleton.root();
        let q_earth_root = self.combine(root, q_earth_sensor, q_segment_sensor_calibrated);
        self.q_earth_segment[root] = q_earth_root;
        for &segment in &self.skeleton.walk_order()[1..] {
            let parent = self.skeleton.segments()[segment].parent().unwrap_or(root);
            self.q_earth_segment[segment] =
                self.q_earth_segment[parent].map(|q| q * q_parent_child[segment - 1]);
        }
        for imu in self.skeleton.imu_slots() {
            let reading = q_earth_sensor[imu.imu].filter(is_finite);
            q_segment_sensor_labels[imu.imu] = if imu.segment == root {
                reading.map(|_| q_segment_sensor_calibrated[imu.imu])
            } else {
                match (self.q_earth_segment[imu.segment], reading) {
                    (Some(segment), Some(sensor)) => Some(segment.inverse() * sensor),
                    _ => None,
                }
            };
        }
        Ok(())
    }

    /// One segment's orientation from its IMUs: the single estimate when one is usable,
    /// Markley's weighted average when several are (in closed form for two).
    fn combine(
        &self,
        segment: usize,
        q_earth_sensor: &[Option<Rotation>],
        q_segment_sensor: &[Rotation],
    ) -> Option<Rotation> {
        let mut estimates = self.skeleton.imu_range(segment).filter_map(|imu| {
            let weight = self.imu_weights[imu];
            let q_earth_sensor = q_earth_sensor[imu].filter(|_| weight > 0.0)?;
            let estimate = q_earth_sensor * q_segment_sensor[imu].inverse();
            is_finite(&estimate).then_some((estimate, weight))
        });
        let (q1, w1) = estimates.next()?;
        let Some((q2, w2)) = estimates.next() else {
            return Some(q1);
        };
        let Some(third) = estimates.next() else {
            return mean_of_two(&q1, w1, &q2, w2);
        };
        let mut mean = QuaternionMean::new();
        // Weights are validated by `set_imu_weight`, so `add` cannot fail here.
        for (q, weight) in [(q1, w1), (q2, w2), third].into_iter().chain(estimates) {
            let _ = mean.add(&q, weight);
        }
        mean.mean()
    }
}

/// Joint rotations `q_parent_child = q_earth_parent⁻¹ · q_earth_child` from complete segment
/// orientations (ground truth, a simulator's body). One entry per segment in, per joint out.
pub fn joint_rotations_from_segments(
    skeleton: &Skeleton,
    q_earth_segment: &[Rotation],
    q_parent_child: &mut [Rotation],
) -> Result<(), ChainError> {
    check_per(
        skeleton,
        Per::Segment,
        "q_earth_segment",
        q_earth_segment.len(),
    )?;
    check_per(skeleton, Per::Joint, "q_parent_child", q_parent_child.len())?;
    for joint in skeleton.joints() {
        q_parent_child[joint.index] =
            q_earth_segment[joint.parent].inverse() * q_earth_segment[joint.child];
    }
    Ok(())
}

/// Segment orientations from the root's orientation and the joint rotations, walking down the
/// tree: `q_earth_child = q_earth_parent · q_parent_child`.
pub fn segment_orientations_from_joints(
    skeleton: &Skeleton,
    q_earth_root: &Rotation,
    q_parent_child: &[Rotation],
    q_earth_segment: &mut [Rotation],
) -> Result<(), ChainError> {
    check_per(skeleton, Per::Joint, "q_parent_child", q_parent_child.len())?;
    check_per(
        skeleton,
        Per::Segment,
        "q_earth_segment",
        q_earth_segment.len(),
    )?;
    for &segment in skeleton.walk_order() {
        q_earth_segment[segment] = match skeleton.segments()[segment].parent() {
            None => *q_earth_root,
            Some(parent) => q_earth_segment[parent] * q_parent_child[segment - 1],
        };
    }
    Ok(())
}
