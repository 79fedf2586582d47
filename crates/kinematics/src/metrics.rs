//! The error metrics every report uses, computed in one place: Euler-angle MAE and RMSE
//! (each difference wrapped) and the mean geodesic angle, per joint and overall, in degrees.

use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

use crate::euler::euler_error_deg;
use crate::quat::geodesic_angle;
use crate::shape::{LengthMismatch, check_len};
use crate::skeleton::Skeleton;

/// Why frames could not be added or accumulators merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// A frame's slice has the wrong length.
    #[error(transparent)]
    Length(#[from] LengthMismatch),
    /// Two accumulators over different joints cannot be merged.
    #[error("cannot merge errors over joints {theirs:?} into errors over {ours:?}")]
    JointsDiffer {
        /// This accumulator's joints.
        ours: Vec<String>,
        /// The other's.
        theirs: Vec<String>,
    },
}

/// Error statistics over a set of valid samples, degrees. `None` where there were none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorSummary {
    /// Frames (per joint) or joint-frames (overall) where estimate and truth were both valid.
    pub valid: u64,
    /// Frames or joint-frames left out because either side was missing.
    pub invalid: u64,
    /// Mean absolute Euler error over the three angles (the paper's Eq. 4 measure), degrees.
    pub euler_mae_deg: Option<f64>,
    /// Root-mean-square Euler error over the three angles (the paper's Table I), degrees.
    pub euler_rmse_deg: Option<f64>,
    /// Mean absolute error of each Euler angle `[z, y, x]`, degrees.
    pub euler_axis_mae_deg: Option<[f64; 3]>,
    /// Root-mean-square error of each Euler angle `[z, y, x]`, degrees.
    pub euler_axis_rmse_deg: Option<[f64; 3]>,
    /// Mean geodesic angle `2·acos|⟨q_est, q_true⟩|`, degrees.
    pub geodesic_mean_deg: Option<f64>,
}

/// One joint's errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointErrors {
    /// The joint's name.
    pub joint: String,
    /// Its statistics.
    #[serde(flatten)]
    pub errors: ErrorSummary,
}

/// Per-joint and overall errors; what every evaluation report prints and saves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorReport {
    /// Per joint, joint order.
    pub joints: Vec<JointErrors>,
    /// Over all valid joint-frames pooled (each joint weighted by its valid frames).
    pub overall: ErrorSummary,
}

/// Running sums from which every statistic follows; merging adds them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    valid: u64,
    invalid: u64,
    abs: [f64; 3],
    squared: [f64; 3],
    geodesic_deg: f64,
}

impl Sums {
    fn add(&mut self, other: &Sums) {
        self.valid += other.valid;
        self.invalid += other.invalid;
        for axis in 0..3 {
            self.abs[axis] += other.abs[axis];
            self.squared[axis] += other.squared[axis];
        }
        self.geodesic_deg += other.geodesic_deg;
    }

    fn summary(&self) -> ErrorSummary {
        let mut summary = ErrorSummary {
            valid: self.valid,
            invalid: self.invalid,
            euler_mae_deg: None,
            euler_rmse_deg: None,
            euler_axis_mae_deg: None,
            euler_axis_rmse_deg: None,
            geodesic_mean_deg: None,
        };
        if self.valid > 0 {
            let n = self.valid as f64;
            let axis_mae = self.abs.map(|sum| sum / n);
            let axis_mean_square = self.squared.map(|sum| sum / n);
            summary.euler_mae_deg = Some(axis_mae.iter().sum::<f64>() / 3.0);
            summary.euler_rmse_deg = Some((axis_mean_square.iter().sum::<f64>() / 3.0).sqrt());
            summary.euler_axis_mae_deg = Some(axis_mae);
            summary.euler_axis_rmse_deg = Some(axis_mean_square.map(f64::sqrt));
            summary.geodesic_mean_deg = Some(self.geodesic_deg / n);
        }
        summary
    }
}

/// Accumulates joint-angle errors frame by frame (allocation-free per frame) and reports them.
///
/// ```
/// use mocap_kinematics::{ErrorAccumulator, from_euler_zyx_deg};
///
/// let mut errors = ErrorAccumulator::new(["left_elbow"]);
/// let truth = [Some(from_euler_zyx_deg([90.0, 0.0, 0.0]))];
/// errors.add_frame(&[Some(from_euler_zyx_deg([100.0, 0.0, 0.0]))], &truth)?;
/// errors.add_frame(&[None], &truth)?; // a missing estimate is counted, not scored
/// let report = errors.report();
/// assert!((report.overall.euler_mae_deg.unwrap() - 10.0 / 3.0).abs() < 1e-9);
/// assert!((report.overall.geodesic_mean_deg.unwrap() - 10.0).abs() < 1e-9);
/// assert_eq!(report.joints[0].errors.invalid, 1);
/// # Ok::<(), mocap_kinematics::MetricsError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorAccumulator {
    joint_names: Vec<String>,
    sums: Vec<Sums>,
}

impl ErrorAccumulator {
    /// An empty accumulator over these joints (in the order frames will give them).
    pub fn new(joint_names: impl IntoIterator<Item = impl Into<String>>) -> Self {
        let joint_names: Vec<String> = joint_names.into_iter().map(Into::into).collect();
        Self {
            sums: vec![Sums::default(); joint_names.len()],
            joint_names,
        }
    }

    /// An empty accumulator over a skeleton's joints.
    pub fn for_skeleton(skeleton: &Skeleton) -> Self {
        Self::new(skeleton.joint_names())
    }

    /// The joints, in order.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Adds one frame: estimated and true rotations per joint (`q_parent_child`); a joint
    /// counts where both are `Some`.
    pub fn add_frame(
        &mut self,
        estimated: &[Option<UnitQuaternion<f64>>],
        truth: &[Option<UnitQuaternion<f64>>],
    ) -> Result<(), MetricsError> {
        check_len("estimated", self.sums.len(), estimated.len())?;
        check_len("truth", self.sums.len(), truth.len())?;
        for ((sums, estimated), truth) in self.sums.iter_mut().zip(estimated).zip(truth) {
            let (Some(estimated), Some(truth)) = (estimated, truth) else {
                sums.invalid += 1;
                continue;
            };
            let error = euler_error_deg(estimated, truth);
            for (axis, e) in error.into_iter().enumerate() {
                sums.abs[axis] += e.abs();
                sums.squared[axis] += e * e;
            }
            sums.geodesic_deg += geodesic_angle(estimated, truth).to_degrees();
            sums.valid += 1;
        }
        Ok(())
    }

    /// Adds everything another accumulator over the same joints has seen (to pool trials).
    pub fn merge(&mut self, other: &ErrorAccumulator) -> Result<(), MetricsError> {
        if other.joint_names != self.joint_names {
            return Err(MetricsError::JointsDiffer {
                ours: self.joint_names.clone(),
                theirs: other.joint_names.clone(),
            });
        }
        for (sums, theirs) in self.sums.iter_mut().zip(&other.sums) {
            sums.add(theirs);
        }
        Ok(())
    }

    /// The statistics so far.
    pub fn report(&self) -> ErrorReport {
        let mut overall = Sums::default();
        let joints = self
            .joint_names
            .iter()
            .zip(&self.sums)
            .map(|(joint, sums)| {
                overall.add(sums);
                JointErrors {
                    joint: joint.clone(),
                    errors: sums.summary(),
                }
            })
            .collect();
        ErrorReport {
            joints,
            overall: overall.summary(),
        }
    }
}
