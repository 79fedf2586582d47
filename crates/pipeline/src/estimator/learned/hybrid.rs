//! Method 1 of Xiao & Zarar (the hybrid): the network predicts every sensor's current
//! displacement `R_S^B` from the context window, and the predictions replace the
//! calibration values in Eq. 2.

use mocap_infer::{OutputKind, rotation_from_euler_zyx};
use mocap_kinematics::{RotationChain, Skeleton};
use nalgebra::UnitQuaternion;

use super::{Learned, LearnedCore, LearnedError, ModelBytes, finite_triple};
use crate::frame::{EstimatorInput, JointEstimate};

/// The hybrid estimator (paper, method 1).
///
/// Per frame: the network's output for spec IMU `k` is how far its displacement has moved
/// from its calibration value, as Euler `[z, y, x]`, so `q_segment_sensor_k =
/// calibration_k · R(output_k)` (`mocap_infer::displacement_label` inverted); Eq. 2
/// (`RotationChain::joint_rotations`) then gives the joints. Going beyond the paper, which
/// predicts the displacement outright: measured from the calibration, the target is only
/// what the garment did since the T-pose (pose-dependent slip, settling, drift, lag), and
/// how this wearer happened to put the garment on — which calibration measures exactly —
/// is not the network's to guess. A model that outputs zeros is the baseline. The head's
/// IMUs keep their calibration values: the paper's labels assume the root sensor does not
/// move and *define* its displacement as the calibration value, which the running service
/// knows exactly. IMUs the model does not read (the second IMU of a 1-IMU model on a
/// 2-IMU garment) get weight 0 in the chain. Missing sensors and non-finite outputs fall back to the baseline as the module says.
pub struct Hybrid {
    core: LearnedCore,
    chain: RotationChain,
    root: usize,
    q_earth_sensor: Vec<Option<UnitQuaternion<f64>>>,
    q_segment_sensor: Vec<UnitQuaternion<f64>>,
    joints: Vec<Option<UnitQuaternion<f64>>>,
    /// Per segment: a spec IMU on it got a non-finite output this frame.
    unusable: Vec<bool>,
}

impl Hybrid {
    /// Loads a displacement model for `skeleton`, refusing one whose metadata does not
    /// match the features the pipeline produces for it.
    pub fn from_model(model: ModelBytes<'_>, skeleton: &Skeleton) -> Result<Self, LearnedError> {
        let core = LearnedCore::load(model, skeleton, OutputKind::Displacement)?;
        let mut chain = RotationChain::new(skeleton.clone());
        for imu in 0..skeleton.imu_count() {
            if !core.features.spec_imus().contains(&imu) {
                chain
                    .set_imu_weight(imu, 0.0)
                    .expect("an existing IMU with weight 0");
            }
        }
        Ok(Self {
            core,
            chain,
            root: skeleton.root(),
            q_earth_sensor: vec![None; skeleton.imu_count()],
            q_segment_sensor: vec![UnitQuaternion::identity(); skeleton.imu_count()],
            joints: vec![None; skeleton.joint_count()],
            unusable: vec![false; skeleton.segment_count()],
        })
    }

    /// What the model says about itself (spec, training data hash, validation metrics).
    pub fn metadata(&self) -> &mocap_infer::ModelMetadata {
        self.core.model.metadata()
    }

    /// Frames whose inference failed (each fell back to the baseline entirely).
    pub fn inference_failures(&self) -> u64 {
        self.core.inference_failures
    }
}

impl Learned for Hybrid {
    const NAME: &'static str = "hybrid";

    fn core(&mut self) -> &mut LearnedCore {
        &mut self.core
    }

    fn core_ref(&self) -> &LearnedCore {
        &self.core
    }

    fn answer(&mut self, input: &EstimatorInput<'_>, out: &mut [JointEstimate]) {
        let calibration = &input.calibration.q_segment_sensor;
        if calibration.len() != self.q_segment_sensor.len() {
            return self.core.fall_back_everywhere(out);
        }
        self.q_segment_sensor.copy_from_slice(calibration);
        self.unusable.fill(false);
        let features = &self.core.features;
        for (k, &imu) in features.spec_imus().iter().enumerate() {
            let segment = features.segment_of(k);
            if segment == self.root {
                continue;
            }
            match finite_triple(&self.core.outputs, k) {
                Some(zyx) => {
                    self.q_segment_sensor[imu] = calibration[imu] * rotation_from_euler_zyx(zyx)
                }
                None => self.unusable[segment] = true,
            }
        }
        for (q, s) in self.q_earth_sensor.iter_mut().zip(input.sensors) {
            *q = s.map(|s| s.q_earth_sensor);
        }
        let chained = self.chain.joint_rotations(
            &self.q_earth_sensor,
            &self.q_segment_sensor,
            &mut self.joints,
        );
        if chained.is_err() {
            return self.core.fall_back_everywhere(out);
        }
        for (joint, o) in out.iter_mut().enumerate() {
            let (parent, child) = self.core.joint_segments[joint];
            let usable = !(self.unusable[parent] || self.unusable[child]);
            *o = match self.joints[joint] {
                Some(q) if usable && self.core.joint_trusted(joint) => JointEstimate {
                    q_parent_child: Some(q),
                    fallback: false,
                },
                _ => self.core.fallback(joint),
            };
        }
    }
}
