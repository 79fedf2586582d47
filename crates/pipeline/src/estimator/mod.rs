//! Joint-angle estimators: what turns one frame of sensor states into the 12 joint
//! rotations. The baseline is the paper's kinematic chain (Eq. 2) with the displacements
//! measured at calibration; the learned estimators (hybrid, end-to-end) plug in behind the
//! same trait.

mod chunks;
pub mod learned;

pub use learned::{EndToEnd, EstimatorKind, Hybrid, LearnedError, ModelBytes};

use mocap_kinematics::{RotationChain, Skeleton};
use nalgebra::UnitQuaternion;

use crate::frame::{EstimatorInput, JointEstimate};

/// A joint-angle estimator.
pub trait Estimator: Send {
    /// Its name in outputs (`baseline`, `hybrid`, `e2e`).
    fn name(&self) -> &'static str;
    /// Estimate every joint of one frame into `out` (one entry per joint).
    fn estimate(&mut self, input: &EstimatorInput<'_>, out: &mut [JointEstimate]);
    /// Forget temporal state (a new calibration or a gap in the data).
    fn reset(&mut self) {}
    /// Replay and evaluation: hold `frames` frames and answer them together, the network
    /// running on this thread and `lanes - 1` helper threads, the same answers bit for bit.
    /// Returns the frames held per release: 1 (the default, and any estimator whose network carries state
    /// from frame to frame) keeps [`Estimator::estimate`]; more makes the estimator a
    /// [`BatchedEstimator`] from now on ([`Estimator::as_batched`]). The live service never
    /// asks: a held frame waits.
    fn batch_frames(&mut self, frames: usize, lanes: usize) -> usize {
        let _ = (frames, lanes);
        1
    }
    /// The estimator's batched side, once [`Estimator::batch_frames`] gave more than 1.
    fn as_batched(&mut self) -> Option<&mut dyn BatchedEstimator> {
        None
    }
}

/// An estimator that holds frames and answers them together, in one network run.
pub trait BatchedEstimator {
    /// Prepares one frame (everything but the network) and holds it.
    fn hold(&mut self, input: &EstimatorInput<'_>);
    /// Frames held.
    fn held(&self) -> usize;
    /// Runs the network once over the held frames and hands each frame's estimate to
    /// `out`, in the order held.
    fn release(&mut self, out: &mut dyn FnMut(&[JointEstimate]));
}

/// The paper's baseline: Eq. 2 with the calibration-time displacements `R_S^B`, assumed
/// constant (true only for rigid mounting).
pub struct Baseline {
    chain: RotationChain,
    q_earth_sensor: Vec<Option<UnitQuaternion<f64>>>,
    joints: Vec<Option<UnitQuaternion<f64>>>,
}

impl Baseline {
    /// The baseline for `skeleton`.
    pub fn new(skeleton: Skeleton) -> Self {
        let imus = skeleton.imu_count();
        let joints = skeleton.joint_count();
        Self {
            chain: RotationChain::new(skeleton),
            q_earth_sensor: vec![None; imus],
            joints: vec![None; joints],
        }
    }
}

impl Estimator for Baseline {
    fn name(&self) -> &'static str {
        "baseline"
    }

    fn estimate(&mut self, input: &EstimatorInput<'_>, out: &mut [JointEstimate]) {
        for (q, s) in self.q_earth_sensor.iter_mut().zip(input.sensors) {
            *q = s.map(|s| s.q_earth_sensor);
        }
        let ok = self.chain.joint_rotations(
            &self.q_earth_sensor,
            &input.calibration.q_segment_sensor,
            &mut self.joints,
        );
        for (o, j) in out.iter_mut().zip(&self.joints) {
            *o = JointEstimate {
                q_parent_child: if ok.is_ok() { *j } else { None },
                fallback: false,
            };
        }
    }
}
