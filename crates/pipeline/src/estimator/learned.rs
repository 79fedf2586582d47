//! The learned estimators of Xiao & Zarar, *Machine Learning for Placement-insensitive
//! Inertial Motion Capture*: [`Hybrid`] (method 1: a network predicts each sensor's
//! displacement `R_S^B`, which replaces the calibration value in Eq. 2) and [`EndToEnd`]
//! (method 2: a network outputs the joint rotations directly, or — beyond the paper — a
//! gated correction to the baseline's). Both run an ONNX model exported by `training/`
//! through `mocap_infer::OnnxModel` on the paper's super-vector of raw readings over a
//! context window; the model may also read the baseline's joint rotations and carry a
//! recurrent state from frame to frame (`mocap_infer::ModelIo`, from its metadata).
//!
//! # Which features the pipeline produces
//!
//! [`pipeline_spec`] is the feature spec the running skeleton can fill: as many IMUs per
//! segment as every segment has (at most 2), IR when the garment has IR sensors, and the
//! `relative_to_root` orientation feature (from the fused `q_earth_sensor`). `mocapd
//! dataset` writes that superset; a model is trained on a narrowing of it by channel name
//! and is accepted only when narrowing the running superset the same way gives exactly
//! the spec the model embeds (same hash): a mismatch is a [`LearnedError`] at
//! construction, never garbage output.
//!
//! # Missing sensors
//!
//! A sensor that is missing (or whose snapshot is not finite) at a frame is replaced in the
//! context window by its last good reading, held — the input the network would see from a
//! sensor that stopped moving; a sensor never seen since start-up is replaced by a level
//! sensor at rest (`ImuReading::default`). Held values are never trusted: a joint whose
//! parent or child segment carries such a sensor falls back to the [`Baseline`] (Eq. 2 with
//! the calibration) and is flagged `fallback`, from the frame the sensor went missing until
//! the window has refilled with real readings — `window` frames after its last missing
//! frame. With the orientation feature every input is relative to the head's first IMU, so
//! while that one is held every joint falls back. A non-finite network output, or a failed
//! inference, makes the joints it feeds fall back the same way. The other joints keep the
//! network's estimate although the network sees one frozen input among its many: the
//! fallback covers the joints whose Eq. 2 reads the sensor, not every way a dense layer
//! may mix a stale input into other outputs (a limit of the per-joint fallback).
//!
//! # Recurrent models
//!
//! A recurrent model's state starts at zero on a new calibration ([`Estimator::reset`])
//! and is cleared again at the first frame whose window holds only real readings after
//! one that held a filled-in reading: training runs each sequence from a zero state over
//! frames whose windows are all real, so this is where a sequence starts in serving too,
//! and no held input outlives its gap in the state. While readings are held the model
//! keeps running and the fallback rules above apply unchanged (with the model's window,
//! usually 1 frame, as the refill time). A failed run, or a state that comes back
//! non-finite, clears the state and makes every joint fall back for that frame.

mod end_to_end;
mod features;
mod hybrid;

pub use end_to_end::EndToEnd;
pub use features::{FrameFeatures, pipeline_spec};
pub use hybrid::Hybrid;

use std::fmt;
use std::str::FromStr;

use mocap_infer::{ContextWindow, FeatureSpec, ModelError, OnnxModel, OutputKind, SpecError};
use mocap_kinematics::{Calibration, Skeleton};
use serde::{Deserialize, Serialize};

use super::chunks::{CHUNK_ROWS, Chunk, ChunkRunner};
use super::{Baseline, BatchedEstimator, Estimator};
use crate::frame::{EstimatorInput, JointEstimate, SensorSnapshot};

/// Which estimator to run (`--estimator baseline|hybrid|e2e`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum EstimatorKind {
    /// The paper's Eq. 2 with the calibration values.
    #[default]
    #[serde(rename = "baseline")]
    Baseline,
    /// Method 1: predicted displacements in Eq. 2.
    #[serde(rename = "hybrid")]
    Hybrid,
    /// Method 2: predicted joint rotations.
    #[serde(rename = "e2e")]
    EndToEnd,
}

impl EstimatorKind {
    /// Every kind, in the order the CLI lists them.
    pub const ALL: [EstimatorKind; 3] = [Self::Baseline, Self::Hybrid, Self::EndToEnd];

    /// The name on the command line, in configs and in outputs.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Hybrid => "hybrid",
            Self::EndToEnd => "e2e",
        }
    }

    /// What a model for this estimator outputs; `None` for the baseline, which has none.
    pub fn output_kind(self) -> Option<OutputKind> {
        match self {
            Self::Baseline => None,
            Self::Hybrid => Some(OutputKind::Displacement),
            Self::EndToEnd => Some(OutputKind::Joints),
        }
    }
}

impl fmt::Display for EstimatorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for EstimatorKind {
    type Err = LearnedError;

    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.as_str() == name)
            .ok_or_else(|| LearnedError::UnknownKind(name.to_owned()))
    }
}

/// Why a learned estimator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    /// A name that is not `baseline`, `hybrid` or `e2e`.
    #[error("unknown estimator {0:?}: expected baseline, hybrid or e2e")]
    UnknownKind(String),
    /// A learned estimator was asked for without a model file.
    #[error("the {kind} estimator needs a model file (an ONNX model exported by training/)")]
    MissingModel {
        /// The estimator asked for.
        kind: EstimatorKind,
    },
    /// The running skeleton defines no feature spec (names, IMU slots).
    #[error("skeleton {skeleton}: {source}")]
    Skeleton {
        /// Skeleton name.
        skeleton: String,
        /// Why.
        source: SpecError,
    },
    /// The model needs features the running garment does not produce.
    #[error("model {model} needs features skeleton {skeleton} does not provide: {source}")]
    Unavailable {
        /// The model's name (its file name).
        model: String,
        /// Skeleton name.
        skeleton: String,
        /// What is missing.
        source: SpecError,
    },
    /// The model cannot be read, or its metadata does not match the running configuration.
    #[error("model {model}: {source}")]
    Model {
        /// The model's name (its file name).
        model: String,
        /// Why it was refused.
        source: ModelError,
    },
}

/// An ONNX model held in memory, with the name it is known by (its file name) in errors
/// and in the settings record of a recording. The pipeline never opens files: the caller
/// reads the model wherever it lives.
#[derive(Debug, Clone, Copy)]
pub struct ModelBytes<'a> {
    /// The model's name, usually its file name.
    pub name: &'a str,
    /// The ONNX file's bytes.
    pub bytes: &'a [u8],
}

/// The estimator `kind` for `skeleton`; `model` is the ONNX model a learned estimator runs
/// (ignored by the baseline).
pub fn build(
    kind: EstimatorKind,
    model: Option<ModelBytes<'_>>,
    skeleton: &Skeleton,
) -> Result<Box<dyn Estimator>, LearnedError> {
    let model = || model.ok_or(LearnedError::MissingModel { kind });
    Ok(match kind {
        EstimatorKind::Baseline => Box::new(Baseline::new(skeleton.clone())),
        EstimatorKind::Hybrid => Box::new(Hybrid::from_model(model()?, skeleton)?),
        EstimatorKind::EndToEnd => Box::new(EndToEnd::from_model(model()?, skeleton)?),
    })
}

/// What both learned estimators share: the model, the feature assembly and window, the
/// trust bookkeeping of held inputs, and the baseline they fall back to.
struct LearnedCore {
    model: OnnxModel,
    features: FrameFeatures,
    window: ContextWindow,
    /// Per spec IMU: frames, from the current one on, whose window still holds a reading
    /// that was filled in for it (0: every slot is real).
    stale: Vec<usize>,
    /// Per joint: (parent, child) segment.
    joint_segments: Vec<(usize, usize)>,
    /// Per segment: whether one of its spec IMUs is stale this frame.
    segment_stale: Vec<bool>,
    baseline: Baseline,
    baseline_out: Vec<JointEstimate>,
    /// The baseline's joint rotations as the model's `baseline` input (`[w, x, y, z]`,
    /// w ≥ 0, identity where the baseline has none); empty when the model reads none.
    baseline_input: Vec<f32>,
    /// Whether the last frame's window held a filled-in reading.
    tainted: bool,
    /// The network's outputs of the last successful run.
    outputs: Vec<f32>,
    /// Its per-joint gate logits (empty without a gate).
    gate: Vec<f32>,
    inference_failures: u64,
    /// The model file, kept to plan a batched copy ([`LearnedCore::batch_frames`]).
    model_bytes: Vec<u8>,
    /// Replay's frames held for one batched run, when batching.
    batch: Option<FrameBatch>,
}

/// Frames held for one batched release (replay and evaluation of a stateless model): their
/// rows go to the network a chunk at a time ([`ChunkRunner`]).
struct FrameBatch {
    runner: ChunkRunner,
    chunk_rows: usize,
    /// The chunk being filled: one window per row, rows in the order held, and one
    /// baseline per row (empty when the model reads none).
    chunk: Chunk,
    /// Rows in the chunk being filled; chunks handed to the runner this batch.
    filled: usize,
    chunks: usize,
    held: Vec<HeldFrame>,
}

impl FrameBatch {
    /// Hands the chunk being filled to the runner; the next fills a chunk already run, or a
    /// new one (rows a run fills, or runs but never reads).
    fn submit(&mut self) {
        let next = self.runner.spare().unwrap_or_else(|| Chunk {
            features: vec![0.0; self.chunk.features.len()],
            baseline: vec![0.0; self.chunk.baseline.len()],
        });
        let full = std::mem::replace(&mut self.chunk, next);
        self.runner.submit(self.chunks, full);
        self.chunks += 1;
        self.filled = 0;
    }
}

/// One held frame: its input, and what [`LearnedCore::prepare`] left for its answer.
struct HeldFrame {
    frame: u64,
    calibration: Calibration,
    sensors: Vec<Option<SensorSnapshot>>,
    /// Its row in the batch; `None`: the network had no input for it (every joint falls back).
    row: Option<usize>,
    baseline_out: Vec<JointEstimate>,
    segment_stale: Vec<bool>,
    /// The network's outputs and gate logits for it, once the batch has run.
    outputs: Vec<f32>,
    gate: Vec<f32>,
    /// Whether the batched run succeeded.
    ran: bool,
}

impl HeldFrame {
    fn input(&self) -> EstimatorInput<'_> {
        EstimatorInput {
            frame: self.frame,
            calibration: &self.calibration,
            sensors: &self.sensors,
        }
    }
}

impl LearnedCore {
    /// Loads `model`, checking it against the spec `skeleton` produces and `kind`.
    fn load(
        model: ModelBytes<'_>,
        skeleton: &Skeleton,
        kind: OutputKind,
    ) -> Result<Self, LearnedError> {
        let model_error = |source| LearnedError::Model {
            model: model.name.to_owned(),
            source,
        };
        let produced = pipeline_spec(skeleton)?;
        let metadata = OnnxModel::metadata_from_bytes(model.bytes).map_err(model_error)?;
        let running = produced.select(*metadata.spec.params()).map_err(|source| {
            LearnedError::Unavailable {
                model: model.name.to_owned(),
                skeleton: skeleton.name().to_owned(),
                source,
            }
        })?;
        // The hash comparison inside catches any remaining difference (names, order).
        let bytes = model.bytes.to_vec();
        let model = OnnxModel::from_bytes(model.bytes, &running, kind).map_err(model_error)?;
        Self::new(model, bytes, running, skeleton)
    }

    fn new(
        model: OnnxModel,
        model_bytes: Vec<u8>,
        spec: FeatureSpec,
        skeleton: &Skeleton,
    ) -> Result<Self, LearnedError> {
        let running_outputs = spec.outputs(model.metadata().output_kind).len();
        let io = model.io();
        let joints = skeleton.joint_count();
        let window = ContextWindow::for_spec(&spec);
        let features = FrameFeatures::new(spec, skeleton)?;
        let joint_segments = skeleton.joints().map(|j| (j.parent, j.child)).collect();
        Ok(Self {
            model,
            stale: vec![0; features.spec().imu_count()],
            segment_stale: vec![false; skeleton.segment_count()],
            window,
            features,
            joint_segments,
            baseline: Baseline::new(skeleton.clone()),
            baseline_out: vec![
                JointEstimate {
                    q_parent_child: None,
                    fallback: false
                };
                skeleton.joint_count()
            ],
            baseline_input: vec![0.0; if io.baseline_input { 4 * joints } else { 0 }],
            tainted: false,
            outputs: vec![0.0; running_outputs],
            gate: vec![0.0; if io.gate { joints } else { 0 }],
            inference_failures: 0,
            model_bytes,
            batch: None,
        })
    }

    /// One frame: [`LearnedCore::prepare`], then the model run into `outputs`. False when
    /// the network could not run, or need not: every joint then falls back.
    fn step(&mut self, input: &EstimatorInput<'_>) -> bool {
        self.prepare(input) && self.run()
    }

    /// One frame up to the network: the baseline for fallback, the features into the
    /// window, the trust bookkeeping and the baseline input. False when the network has no
    /// input, or need not run (its floors leave every joint to the baseline).
    fn prepare(&mut self, input: &EstimatorInput<'_>) -> bool {
        self.baseline.estimate(input, &mut self.baseline_out);
        if (0..self.joint_segments.len()).all(|joint| self.gate_floor(joint) >= 1.0) {
            return false;
        }
        for stale in &mut self.stale {
            *stale = stale.saturating_sub(1);
        }
        let frames = self.window.frames();
        let pushed = match self.features.assemble(input.sensors) {
            Ok(()) => self.window.push(self.features.row()).is_ok(),
            Err(_) => false,
        };
        if !pushed {
            // Cannot happen with the sizes fixed at construction; if it did, start over.
            self.window.clear();
            self.stale.fill(frames);
        }
        for (stale, present) in self.stale.iter_mut().zip(self.features.present()) {
            if !present {
                *stale = frames;
            }
        }
        self.segment_stale.fill(false);
        for (imu, &stale) in self.stale.iter().enumerate() {
            if stale > 0 {
                self.segment_stale[self.features.segment_of(imu)] = true;
            }
        }
        if self.features.root_is_reference() && self.stale[0] > 0 {
            self.segment_stale.fill(true);
        }
        let tainted = self.stale.iter().any(|&s| s > 0);
        if self.tainted && !tainted {
            // The first all-real window after a gap: a new sequence, as in training.
            self.model.reset_state();
        }
        self.tainted = tainted;
        if !self.baseline_input.is_empty() {
            for (slot, joint) in self
                .baseline_input
                .chunks_exact_mut(4)
                .zip(&self.baseline_out)
            {
                let q = joint
                    .q_parent_child
                    .map_or([1.0, 0.0, 0.0, 0.0], |q| [q.w, q.i, q.j, q.k]);
                let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
                for (s, v) in slot.iter_mut().zip(q) {
                    *s = (sign * v) as f32;
                }
            }
        }
        self.window.input().is_some()
    }

    /// The model run on the prepared window into `outputs` (and `gate`).
    fn run(&mut self) -> bool {
        let Some(window) = self.window.input() else {
            return false;
        };
        let baseline = (!self.baseline_input.is_empty()).then_some(&self.baseline_input[..]);
        match self.model.run_with(window, baseline) {
            Ok(outputs) => {
                self.outputs.copy_from_slice(outputs.values);
                if let Some(gate) = outputs.gate {
                    self.gate.copy_from_slice(gate);
                }
                true
            }
            Err(_) => {
                self.model.reset_state();
                self.inference_failures += 1;
                false
            }
        }
    }

    /// Replay: if the model is stateless, answer `frames` held frames per release on this
    /// thread and `lanes - 1` helpers (each running a [`OnnxModel::twin`] of one plan), and
    /// hold frames from now on. Returns the frames held per release (1: no batching).
    ///
    /// Each run answers a chunk of rows with a plan for that many frames where the probe
    /// finds it answers as the live run's one-frame plan does ([`same_answers`]). Where it
    /// does not (tract's kernels for the two shapes round differently on this CPU), helpers
    /// still share the frames, each answering its chunks a frame at a time with the
    /// one-frame plan itself: the live run's answers, with the network off the pipeline's
    /// thread. Alone, such a model is served one frame at a time.
    fn batch_frames(&mut self, frames: usize, lanes: usize) -> usize {
        let io = self.model.io();
        self.batch = None;
        if frames <= 1 || io.state_len > 0 {
            return 1;
        }
        // Alone, one run per release; with helpers, chunks they take as they fill.
        let chunk_rows = if lanes > 1 {
            frames.min(CHUNK_ROWS)
        } else {
            frames
        };
        let kind = self.model.metadata().output_kind;
        let mut batched = OnnxModel::from_bytes_batched(
            &self.model_bytes,
            self.features.spec(),
            kind,
            chunk_rows,
        )
        .ok();
        let agrees = batched.as_mut().is_some_and(|model| {
            same_answers(
                &mut self.model,
                model,
                chunk_rows,
                self.features.spec().input_len(),
                self.baseline_input.len(),
            )
        });
        let model = match batched {
            Some(model) if agrees => model,
            // One-frame runs on every lane: the live run's own plan, so its answers.
            _ if lanes > 1 => match self.model.twin() {
                Ok(model) => model,
                Err(_) => return 1,
            },
            _ => return 1,
        };
        // The helpers run twins of the plan (the same plan: the same answers, no planning).
        let Ok(helpers) = (1..lanes)
            .map(|_| model.twin())
            .collect::<Result<Vec<_>, _>>()
        else {
            return 1;
        };
        self.hold_in_chunks(
            frames,
            chunk_rows,
            ChunkRunner::new(model, helpers, chunk_rows),
        )
    }

    /// Holds `frames` frames per release from now on, in chunks of `chunk_rows` rows that
    /// `runner` answers; returns the frames held per release.
    fn hold_in_chunks(&mut self, frames: usize, chunk_rows: usize, runner: ChunkRunner) -> usize {
        let input_len = self.features.spec().input_len();
        let baseline_len = self.baseline_input.len();
        self.batch = Some(FrameBatch {
            runner,
            chunk_rows,
            chunk: Chunk {
                features: vec![0.0; chunk_rows * input_len],
                baseline: vec![0.0; chunk_rows * baseline_len],
            },
            filled: 0,
            chunks: 0,
            held: Vec::with_capacity(frames),
        });
        frames.div_ceil(chunk_rows) * chunk_rows
    }

    /// Prepares `input`'s frame and holds it for the next [`LearnedCore::run_held`]; a
    /// full chunk of rows goes to the network now.
    fn hold(&mut self, input: &EstimatorInput<'_>) {
        let ready = self.prepare(input);
        let Some(batch) = &mut self.batch else { return };
        let row = match self.window.input() {
            Some(window) if ready => {
                let at = batch.filled;
                batch.chunk.features[at * window.len()..(at + 1) * window.len()]
                    .copy_from_slice(window);
                let n = self.baseline_input.len();
                batch.chunk.baseline[at * n..(at + 1) * n].copy_from_slice(&self.baseline_input);
                batch.filled += 1;
                let row = batch.chunks * batch.chunk_rows + at;
                if batch.filled == batch.chunk_rows {
                    batch.submit();
                }
                Some(row)
            }
            _ => None,
        };
        batch.held.push(HeldFrame {
            frame: input.frame,
            calibration: input.calibration.clone(),
            sensors: input.sensors.to_vec(),
            row,
            baseline_out: self.baseline_out.clone(),
            segment_stale: self.segment_stale.clone(),
            outputs: Vec::new(),
            gate: Vec::new(),
            ran: false,
        });
    }

    /// Frames held (0 without batching).
    fn held(&self) -> usize {
        self.batch.as_ref().map_or(0, |b| b.held.len())
    }

    /// Runs the network over every held frame's row (the chunks not yet taken, and the
    /// last, part-filled one) and hands the frames back in order, each with its outputs;
    /// [`LearnedCore::restore`] then makes one the current frame.
    fn run_held(&mut self) -> Vec<HeldFrame> {
        let Some(batch) = &mut self.batch else {
            return Vec::new();
        };
        let mut held = std::mem::take(&mut batch.held);
        if batch.filled > 0 {
            // Rows past `filled` hold earlier frames' values or zeros: run, never read.
            batch.submit();
        }
        batch.chunks = 0;
        let (rows, answers) = (batch.chunk_rows, batch.runner.finish());
        let (n, g) = (self.outputs.len(), self.gate.len());
        for frame in &mut held {
            let Some(row) = frame.row else { continue };
            let Some((values, gate)) = &answers[row / rows] else {
                self.inference_failures += 1;
                continue;
            };
            let row = row % rows;
            frame.outputs = values[row * n..(row + 1) * n].to_vec();
            frame.gate = if g > 0 {
                gate[row * g..(row + 1) * g].to_vec()
            } else {
                Vec::new()
            };
            frame.ran = true;
        }
        held
    }

    /// Makes `frame` the current one, as [`LearnedCore::step`] would have left it; false
    /// when every joint falls back.
    fn restore(&mut self, frame: &HeldFrame) -> bool {
        self.baseline_out.copy_from_slice(&frame.baseline_out);
        self.segment_stale.copy_from_slice(&frame.segment_stale);
        if !frame.ran {
            return false;
        }
        self.outputs.copy_from_slice(&frame.outputs);
        self.gate.copy_from_slice(&frame.gate);
        true
    }

    /// Whether joint `joint` may use the network's estimate this frame.
    fn joint_trusted(&self, joint: usize) -> bool {
        let (parent, child) = self.joint_segments[joint];
        !(self.segment_stale[parent] || self.segment_stale[child] || self.gate_floor(joint) >= 1.0)
    }

    /// The model's gate floor of `joint` (`mocap_infer::keys::GATE_FLOOR`, chosen on
    /// validation trials by `mocapd gate-floor`): at 1 the joint is the baseline's.
    fn gate_floor(&self, joint: usize) -> f64 {
        self.model
            .metadata()
            .gate_floors
            .get(joint)
            .copied()
            .unwrap_or(0.0)
    }

    /// The baseline's estimate of `joint`, flagged as a fallback.
    fn fallback(&self, joint: usize) -> JointEstimate {
        JointEstimate {
            q_parent_child: self.baseline_out[joint].q_parent_child,
            fallback: true,
        }
    }

    /// Every joint from the baseline, flagged.
    fn fall_back_everywhere(&self, out: &mut [JointEstimate]) {
        for (joint, o) in out.iter_mut().enumerate() {
            *o = self.fallback(joint);
        }
    }

    fn reset(&mut self) {
        // The next frame fills the whole window, as training repeats a trial's first frame,
        // and starts a recurrent model's sequence from zero, as training does.
        self.window.clear();
        self.stale.fill(0);
        self.tainted = false;
        self.model.reset_state();
    }
}

/// Whether `batched` (planned for `frames` frames per run) answers a probe batch bit for bit
/// as `single` answers each of its frames (windows of `input_len` values, baselines of
/// `baseline_len`, 0 when the model reads none). Kernels are chosen by shape, not by data,
/// so one probe shows whether the two plans compute alike.
fn same_answers(
    single: &mut OnnxModel,
    batched: &mut OnnxModel,
    frames: usize,
    input_len: usize,
    baseline_len: usize,
) -> bool {
    let features: Vec<f32> = (0..frames * input_len)
        .map(|i| (i as f32 * 0.618).sin())
        .collect();
    let baseline: Vec<f32> = (0..frames * baseline_len / 4)
        .flat_map(|i| {
            let a = (i as f32 * 0.37).sin() * 0.5;
            [a.cos(), a.sin(), 0.0, 0.0]
        })
        .collect();
    let reads_baseline = baseline_len > 0;
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let Ok(out) = batched.run_with(&features, reads_baseline.then_some(&baseline[..])) else {
        return false;
    };
    let (values, gate) = (bits(out.values), out.gate.map(bits));
    let (n, g) = (
        values.len() / frames,
        gate.as_ref().map_or(0, |g| g.len() / frames),
    );
    (0..frames).all(|frame| {
        let window = &features[frame * input_len..(frame + 1) * input_len];
        let base = &baseline[frame * baseline_len..(frame + 1) * baseline_len];
        let Ok(one) = single.run_with(window, reads_baseline.then_some(base)) else {
            return false;
        };
        bits(one.values) == values[frame * n..(frame + 1) * n]
            && match (&gate, one.gate) {
                (Some(gate), Some(one)) => bits(one) == gate[frame * g..(frame + 1) * g],
                (None, None) => true,
                _ => false,
            }
    })
}

/// The Euler triple `[z, y, x]` (rad) at `item` of a network output, if finite.
fn finite_triple(outputs: &[f32], item: usize) -> Option<[f64; 3]> {
    let triple = outputs.get(3 * item..3 * item + 3)?;
    triple
        .iter()
        .all(|v| v.is_finite())
        .then(|| [0, 1, 2].map(|k| f64::from(triple[k])))
}

/// What each learned estimator adds to the [`LearnedCore`]: its answer for the current
/// frame, from the core's outputs. One frame at a time and batched replay share it.
trait Learned: Send {
    /// Its name in outputs ([`Estimator::name`]).
    const NAME: &'static str;
    fn core(&mut self) -> &mut LearnedCore;
    fn core_ref(&self) -> &LearnedCore;
    /// Every joint of the current frame into `out`, the core having run the network.
    fn answer(&mut self, input: &EstimatorInput<'_>, out: &mut [JointEstimate]);
}

impl<L: Learned> Estimator for L {
    fn name(&self) -> &'static str {
        L::NAME
    }

    fn estimate(&mut self, input: &EstimatorInput<'_>, out: &mut [JointEstimate]) {
        if self.core().step(input) {
            self.answer(input, out);
        } else {
            self.core().fall_back_everywhere(out);
        }
    }

    fn batch_frames(&mut self, frames: usize, lanes: usize) -> usize {
        self.core().batch_frames(frames, lanes)
    }

    fn as_batched(&mut self) -> Option<&mut dyn BatchedEstimator> {
        Some(self)
    }

    fn reset(&mut self) {
        self.core().reset();
    }
}

impl<L: Learned> BatchedEstimator for L {
    fn hold(&mut self, input: &EstimatorInput<'_>) {
        self.core().hold(input);
    }

    fn held(&self) -> usize {
        self.core_ref().held()
    }

    /// The held frames answered in order, each as [`Estimator::estimate`] would have.
    fn release(&mut self, out: &mut dyn FnMut(&[JointEstimate])) {
        let held = self.core().run_held();
        let mut estimates = self.core().baseline_out.clone();
        for frame in &held {
            if self.core().restore(frame) {
                self.answer(&frame.input(), &mut estimates);
            } else {
                self.core().fall_back_everywhere(&mut estimates);
            }
            out(&estimates);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped end-to-end network, loaded as the pipeline loads it.
    fn shipped_e2e() -> LearnedCore {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../models/e2e_default_13_loose.onnx"
        );
        let bytes = std::fs::read(path).expect("the shipped model is in models/");
        let model = ModelBytes {
            name: "e2e_default_13_loose.onnx",
            bytes: &bytes,
        };
        LearnedCore::load(model, &Skeleton::default_13(), OutputKind::Joints).unwrap()
    }

    #[test]
    fn helpers_running_the_one_frame_plan_over_chunks_answer_each_frame_as_it_does() {
        let mut core = shipped_e2e();
        let spec = core.features.spec().clone();
        let kind = OutputKind::Joints;
        let (input_len, baseline_len) = (spec.input_len(), core.baseline_input.len());
        assert!(baseline_len > 0, "the shipped form reads the baseline");
        let one_frame = || OnnxModel::from_bytes(&core.model_bytes, &spec, kind).unwrap();
        let mut runner = ChunkRunner::new(one_frame(), vec![one_frame(), one_frame()], 4);
        let chunk = |c: usize| Chunk {
            features: (0..4 * input_len)
                .map(|i| ((c * 7919 + i) as f32 * 0.37).sin())
                .collect(),
            baseline: (0..4 * baseline_len)
                .map(|i| {
                    if i % 4 == 0 {
                        1.0
                    } else {
                        0.01 * (c + i) as f32
                    }
                })
                .collect(),
        };
        let chunks: Vec<Chunk> = (0..5).map(chunk).collect();
        for (index, c) in chunks.iter().enumerate() {
            runner.submit(
                index,
                Chunk {
                    features: c.features.clone(),
                    baseline: c.baseline.clone(),
                },
            );
        }
        let answers = runner.finish().to_vec();
        assert_eq!(answers.len(), chunks.len());
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (c, answer) in chunks.iter().zip(answers) {
            let (values, gate) = answer.expect("every chunk ran");
            let (n, g) = (values.len() / 4, gate.len() / 4);
            assert!(n > 0 && g > 0);
            for row in 0..4 {
                let window = &c.features[row * input_len..(row + 1) * input_len];
                let base = &c.baseline[row * baseline_len..(row + 1) * baseline_len];
                let one = core.model.run_with(window, Some(base)).unwrap();
                assert_eq!(bits(one.values), bits(&values[row * n..(row + 1) * n]));
                assert_eq!(bits(one.gate.unwrap()), bits(&gate[row * g..(row + 1) * g]));
            }
        }
    }
}
