//! Method 2 of Xiao & Zarar (end-to-end): the network maps the context window of raw
//! readings straight to the joint rotations, absorbing calibration and latency errors that
//! the hybrid's Eq. 2 cannot — or, beyond the paper, to a gated correction of the
//! baseline's joint rotations, so that a network that knows nothing leaves the baseline.

use mocap_infer::{OutputKind, gate_gain, residual_rotation, rotation_from_euler_zyx};
use mocap_kinematics::Skeleton;

use super::{Learned, LearnedCore, LearnedError, ModelBytes, finite_triple};
use crate::frame::{EstimatorInput, JointEstimate};

/// The end-to-end estimator; the model's metadata (`mocap_infer::ModelIo`) says which of
/// two forms it runs, so one `--estimator e2e` serves both:
///
/// - **absolute** (paper, method 2; output kind `joints`): output `j` is `q_parent_child`
///   of joint `j` as Euler `[z, y, x]` rad;
/// - **residual** (output kind `joint_residual`): output `j` is a rotation vector `r_j`
///   (rad, child frame) and, with a gate, `c_j` a logit, and the joint is
///   `q_baseline_j · exp(g_j · r_j)`, `g_j = σ(c_j)` above the joint's gate floor
///   (`mocap_infer::gate_gain`, `mocap_infer::residual_rotation`) — the
///   baseline this estimator computes for fallback anyway. A zero output, or a closed gate,
///   is the baseline exactly; the gate is the network's per-joint confidence, trained on
///   the composed rotation, so where it is unsure it pulls the answer back to Eq. 2.
///
/// A joint whose outputs are not finite, whose baseline is missing (residual form), or
/// whose segments carry a held sensor falls back to the baseline as the module says.
pub struct EndToEnd {
    core: LearnedCore,
    residual: bool,
}

impl EndToEnd {
    /// Loads a joints model (absolute or residual) for `skeleton`, refusing one whose
    /// metadata does not match the features the pipeline produces for it.
    pub fn from_model(model: ModelBytes<'_>, skeleton: &Skeleton) -> Result<Self, LearnedError> {
        let core = LearnedCore::load(model, skeleton, OutputKind::Joints)?;
        let residual = core.model.io().residual;
        Ok(Self { core, residual })
    }

    /// What the model says about itself (spec, training data hash, validation metrics).
    pub fn metadata(&self) -> &mocap_infer::ModelMetadata {
        self.core.model.metadata()
    }

    /// Frames whose inference failed (each fell back to the baseline entirely).
    pub fn inference_failures(&self) -> u64 {
        self.core.inference_failures
    }

    /// The gain per joint of the last frame, for a gated residual model: how much of its
    /// correction the network applied (0: the baseline, 1: the whole correction), its gate
    /// `σ(c_j)` above the model's floor (`mocap_infer::gate_gain`).
    pub fn gates(&self) -> Option<impl Iterator<Item = f64> + '_> {
        (!self.core.gate.is_empty()).then(|| {
            self.core
                .gate
                .iter()
                .enumerate()
                .map(|(joint, &c)| gate_gain(Some(f64::from(c)), self.core.gate_floor(joint)))
        })
    }

    fn joint(&self, joint: usize) -> Option<JointEstimate> {
        if !self.core.joint_trusted(joint) {
            return None;
        }
        let zyx = finite_triple(&self.core.outputs, joint)?;
        let q_parent_child = if self.residual {
            let baseline = self.core.baseline_out[joint].q_parent_child?;
            let logit = match self.core.gate.get(joint) {
                Some(c) if c.is_finite() => Some(f64::from(*c)),
                Some(_) => return None,
                None => None,
            };
            let gain = gate_gain(logit, self.core.gate_floor(joint));
            residual_rotation(&baseline, zyx, gain)
        } else {
            rotation_from_euler_zyx(zyx)
        };
        Some(JointEstimate {
            q_parent_child: Some(q_parent_child),
            fallback: false,
        })
    }
}

impl Learned for EndToEnd {
    const NAME: &'static str = "e2e";

    fn core(&mut self) -> &mut LearnedCore {
        &mut self.core
    }

    fn core_ref(&self) -> &LearnedCore {
        &self.core
    }

    fn answer(&mut self, _input: &EstimatorInput<'_>, out: &mut [JointEstimate]) {
        for (joint, o) in out.iter_mut().enumerate() {
            *o = self
                .joint(joint)
                .unwrap_or_else(|| self.core.fallback(joint));
        }
    }
}
