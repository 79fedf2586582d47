//! An exported network, loaded with tract-onnx and checked against the running spec.

use std::collections::BTreeMap;
use std::path::Path;

use tract_onnx::prelude::*;

use crate::assemble::check_len;
use crate::convert::EULER_CONVENTION;
use crate::error::ModelError;
use crate::gather;
use crate::spec::{FeatureSpec, OutputKind};

/// The `metadata_props` keys that `training/export.py` writes and [`OnnxModel`] reads.
pub mod keys {
    /// Feature-spec format version (decimal).
    pub const SPEC_VERSION: &str = "mocap.feature_spec.version";
    /// SHA-256 (hex) of the canonical spec JSON.
    pub const SPEC_HASH: &str = "mocap.feature_spec.hash";
    /// The canonical spec JSON the model was trained on.
    pub const SPEC_JSON: &str = "mocap.feature_spec.json";
    /// Skeleton name.
    pub const SKELETON: &str = "mocap.skeleton";
    /// Context window length (frames, decimal).
    pub const WINDOW: &str = "mocap.window";
    /// `displacement`, `joints` or `joint_residual` (see [`super::ModelIo::residual`]).
    pub const OUTPUT_KIND: &str = "mocap.output_kind";
    /// `joint_logit` when the graph has the per-joint confidence output `gate`.
    pub const GATE: &str = "mocap.io.gate";
    /// The gate floors (absent: 0): one decimal in [0, 1] for every joint, or one per
    /// joint, comma-separated, in joint order. Below its floor a joint's correction is left
    /// out (`crate::gate_gain`); at 1 the joint is the baseline's. A model without a gate
    /// takes 0 (its answer) or 1 (the baseline) only. Chosen on validation trials after
    /// training (`mocapd gate-floor`), never on a test split.
    pub const GATE_FLOOR: &str = "mocap.io.gate_floor";
    /// `q_parent_child_wxyz` when the graph takes the baseline's joint rotations as input
    /// `baseline`.
    pub const BASELINE_INPUT: &str = "mocap.io.baseline_input";
    /// Length of the recurrent state (input `state`, output `state_next`), decimal;
    /// absent or 0 for a stateless model.
    pub const STATE_LEN: &str = "mocap.io.state_len";
    /// The network, for people (`mlp 4x128`, `gru 1x64`); not checked.
    pub const ARCHITECTURE: &str = "mocap.architecture";
    /// Euler convention of the outputs; must be `intrinsic_zyx_rad`.
    pub const EULER_CONVENTION: &str = "mocap.euler_convention";
    /// Hash of the training data set's manifest.
    pub const MANIFEST_HASH: &str = "mocap.training.manifest_hash";
    /// The command that produced the model.
    pub const COMMAND: &str = "mocap.training.command";
    /// Validation metrics, a JSON object.
    pub const VALIDATION: &str = "mocap.validation.metrics";
}

const TRACT_PREFIX: &str = "onnx.metadata_props.";

/// The ONNX model `model` with its `metadata_props` entries `entries` set (replaced where
/// the key exists, appended where not): how a choice made after training (the gate floor)
/// is written into the model that ships. Only the top-level `metadata_props` fields are
/// decoded; every other field is copied byte for byte, so nothing tract's ONNX schema does
/// not know (PyTorch's per-node annotations) is lost.
pub fn with_metadata(model: &[u8], entries: &[(&str, &str)]) -> Result<Vec<u8>, ModelError> {
    use prost::Message;
    use prost::encoding::{DecodeContext, WireType, decode_key, encode_key, skip_field};
    use tract_onnx::pb::StringStringEntryProto;
    /// `ModelProto.metadata_props`.
    const METADATA_PROPS: u32 = 14;
    let bad = |e: prost::DecodeError| ModelError::Tract {
        stage: "decode",
        message: e.to_string(),
    };
    let mut rest = model;
    let mut kept = Vec::with_capacity(model.len() + 256);
    let mut props = Vec::new();
    while !rest.is_empty() {
        let field = rest;
        let (tag, wire) = decode_key(&mut rest).map_err(bad)?;
        if tag == METADATA_PROPS && wire == WireType::LengthDelimited {
            props.push(StringStringEntryProto::decode_length_delimited(&mut rest).map_err(bad)?);
        } else {
            skip_field(wire, tag, &mut rest, DecodeContext::default()).map_err(bad)?;
            kept.extend_from_slice(&field[..field.len() - rest.len()]);
        }
    }
    for &(key, value) in entries {
        match props.iter_mut().find(|p| p.key == key) {
            Some(entry) => entry.value = value.to_owned(),
            None => props.push(StringStringEntryProto {
                key: key.to_owned(),
                value: value.to_owned(),
            }),
        }
    }
    for entry in &props {
        encode_key(METADATA_PROPS, WireType::LengthDelimited, &mut kept);
        entry
            .encode_length_delimited(&mut kept)
            .expect("a Vec grows as needed");
    }
    Ok(kept)
}

/// The graph's input and output names that `training/export.py` writes.
pub mod names {
    /// The windowed features, `[1, window × channels_per_frame]`.
    pub const FEATURES: &str = "features";
    /// The baseline's `q_parent_child` per joint, `[1, joints × 4]`, `[w, x, y, z]`, w ≥ 0.
    pub const BASELINE: &str = "baseline";
    /// The recurrent state before this frame, `[1, state_len]`.
    pub const STATE: &str = "state";
    /// The per-joint confidence logits, `[1, joints]`.
    pub const GATE: &str = "gate";
    /// The recurrent state after this frame, `[1, state_len]`.
    pub const STATE_NEXT: &str = "state_next";
    /// The value of [`super::keys::OUTPUT_KIND`] for a residual joints model.
    pub const JOINT_RESIDUAL: &str = "joint_residual";
    /// The value of [`super::keys::GATE`].
    pub const JOINT_LOGIT: &str = "joint_logit";
    /// The value of [`super::keys::BASELINE_INPUT`].
    pub const Q_PARENT_CHILD_WXYZ: &str = "q_parent_child_wxyz";
}

/// What a model's graph takes and gives besides the windowed features and its main output,
/// read from the metadata (a model exported before these keys existed has none of them).
///
/// Beyond the paper, whose networks map one window to one answer: a joints model may be a
/// *residual* on the baseline (Eq. 2 with the calibration), `q = q_baseline · exp(g · r)`
/// with `r` its output (a rotation vector per joint, rad, in the child's frame) and `g` 1
/// or, with a gate, `σ(logit)` per joint; it may read the baseline's joint rotations; and
/// it may carry a recurrent state from frame to frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ModelIo {
    /// The main output is a rotation vector per joint applied to the baseline
    /// (`joint_residual`), not the joint rotations (`joints`). Joints models only.
    pub residual: bool,
    /// A second output `gate`: one logit per joint, `g = σ(logit)`. Residual models only.
    pub gate: bool,
    /// An input `baseline`: the baseline's `q_parent_child` per joint, `[w, x, y, z]`, w ≥ 0.
    pub baseline_input: bool,
    /// Length of the recurrent state (input `state`, output `state_next`); 0: stateless.
    pub state_len: usize,
}

/// What the exported model says about itself (its `metadata_props`).
#[derive(Clone, Debug)]
pub struct ModelMetadata {
    /// The feature spec the model was trained on (its hash verified).
    pub spec: FeatureSpec,
    /// Displacement (hybrid) or joints (end-to-end, absolute or residual: see `io`).
    pub output_kind: OutputKind,
    /// Extra inputs and outputs, and how joints outputs compose with the baseline.
    pub io: ModelIo,
    /// The gate floor of every joint, in joint order ([`keys::GATE_FLOOR`]; all 0 without
    /// the key): the gain is `crate::gate_gain(logit, floor)`; a joint at 1 is the
    /// baseline's, with or without a gate.
    pub gate_floors: Vec<f64>,
    /// Hash of the training data set's manifest.
    pub manifest_hash: String,
    /// Validation metrics as the JSON text the trainer wrote.
    pub validation_metrics: String,
    /// The command that produced the model.
    pub command: String,
    /// Every `metadata_props` entry, by key.
    pub properties: BTreeMap<String, String>,
}

impl ModelMetadata {
    fn from_properties(properties: BTreeMap<String, String>) -> Result<Self, ModelError> {
        let get = |key: &str| {
            properties
                .get(key)
                .cloned()
                .ok_or_else(|| ModelError::MissingMetadata { key: key.into() })
        };
        let bad = |key: &str, value: &str, reason: String| ModelError::BadMetadata {
            key: key.into(),
            value: value.into(),
            reason,
        };
        let version = get(keys::SPEC_VERSION)?;
        let spec = FeatureSpec::from_json(&get(keys::SPEC_JSON)?)?;
        if version != spec.version().to_string() {
            return Err(bad(
                keys::SPEC_VERSION,
                &version,
                "differs from the spec JSON".into(),
            ));
        }
        let hash = get(keys::SPEC_HASH)?;
        if hash != spec.hash() {
            let reason = format!("the embedded spec JSON hashes to {}", spec.hash());
            return Err(bad(keys::SPEC_HASH, &hash, reason));
        }
        let window = get(keys::WINDOW)?;
        if window != spec.window().to_string() {
            let reason = format!("the embedded spec has window {}", spec.window());
            return Err(bad(keys::WINDOW, &window, reason));
        }
        let skeleton = get(keys::SKELETON)?;
        if skeleton != spec.skeleton().name() {
            let reason = format!("the embedded spec has skeleton {}", spec.skeleton().name());
            return Err(bad(keys::SKELETON, &skeleton, reason));
        }
        let kind = get(keys::OUTPUT_KIND)?;
        let residual = kind == names::JOINT_RESIDUAL;
        let output_kind = if residual {
            OutputKind::Joints
        } else {
            OutputKind::parse(&kind).ok_or_else(|| {
                bad(
                    keys::OUTPUT_KIND,
                    &kind,
                    "not displacement, joints or joint_residual".into(),
                )
            })?
        };
        let flag = |key: &str, value: &str| match properties.get(key) {
            None => Ok(false),
            Some(found) if found == value => Ok(true),
            Some(found) => Err(bad(key, found, format!("this build reads only {value}"))),
        };
        let gate = flag(keys::GATE, names::JOINT_LOGIT)?;
        if gate && !residual {
            let reason = "a gate needs output kind joint_residual".into();
            return Err(bad(keys::GATE, names::JOINT_LOGIT, reason));
        }
        let joints = spec.skeleton().joints().len();
        let gate_floors = match properties.get(keys::GATE_FLOOR) {
            None => vec![0.0; joints],
            Some(text) => {
                let floors: Option<Vec<f64>> = text
                    .split(',')
                    .map(|f| {
                        f.trim()
                            .parse::<f64>()
                            .ok()
                            .filter(|f| (0.0..=1.0).contains(f))
                    })
                    .collect();
                let floors = match floors {
                    Some(f) if f.len() == 1 => vec![f[0]; joints],
                    Some(f) if f.len() == joints => f,
                    Some(f) => {
                        let reason = format!("{} floors for {joints} joints", f.len());
                        return Err(bad(keys::GATE_FLOOR, text, reason));
                    }
                    None => {
                        let reason = "not numbers in [0, 1], comma-separated".into();
                        return Err(bad(keys::GATE_FLOOR, text, reason));
                    }
                };
                if !gate && floors.iter().any(|&f| f != 0.0 && f != 1.0) {
                    let reason = "a model without a gate takes floors 0 (its answer) or 1 \
                                  (the baseline) only"
                        .into();
                    return Err(bad(keys::GATE_FLOOR, text, reason));
                }
                floors
            }
        };
        let baseline_input = flag(keys::BASELINE_INPUT, names::Q_PARENT_CHILD_WXYZ)?;
        let state_len = match properties.get(keys::STATE_LEN) {
            None => 0,
            Some(text) => text
                .parse()
                .map_err(|_| bad(keys::STATE_LEN, text, "not a length".into()))?,
        };
        let convention = get(keys::EULER_CONVENTION)?;
        if convention != EULER_CONVENTION {
            let reason = format!("this build reads only {EULER_CONVENTION}");
            return Err(bad(keys::EULER_CONVENTION, &convention, reason));
        }
        Ok(Self {
            spec,
            output_kind,
            io: ModelIo {
                residual,
                gate,
                baseline_input,
                state_len,
            },
            gate_floors,
            manifest_hash: get(keys::MANIFEST_HASH)?,
            validation_metrics: get(keys::VALIDATION)?,
            command: get(keys::COMMAND)?,
            properties,
        })
    }

    /// Refuses a model built for another skeleton, window, input set or output kind,
    /// naming both values.
    pub fn check(&self, running: &FeatureSpec, output_kind: OutputKind) -> Result<(), ModelError> {
        let mine = &self.spec;
        let differ = |what, model: String, running: String| {
            if model == running {
                Ok(())
            } else {
                Err(ModelError::Mismatch {
                    what,
                    model,
                    running,
                })
            }
        };
        differ(
            "output kind",
            self.output_kind.as_str().into(),
            output_kind.as_str().into(),
        )?;
        differ(
            "skeleton",
            mine.skeleton().name().into(),
            running.skeleton().name().into(),
        )?;
        differ(
            "window",
            mine.window().to_string(),
            running.window().to_string(),
        )?;
        let (a, b) = (mine.params(), running.params());
        differ(
            "IMUs per segment",
            a.imus_per_segment.to_string(),
            b.imus_per_segment.to_string(),
        )?;
        differ("IR input", a.ir.to_string(), b.ir.to_string())?;
        differ(
            "orientation feature",
            format!("{:?}", a.orientation),
            format!("{:?}", b.orientation),
        )?;
        // Anything else (segment names, IR fill, frame rate, version) shows in the hash.
        differ(
            "feature-spec hash",
            mine.hash().into(),
            running.hash().into(),
        )
    }
}

/// A network exported by `training/`, ready to run one frame at a time, or a fixed batch of
/// frames at a time ([`OnnxModel::from_bytes_batched`], for replay).
///
/// Construction reads the model's `metadata_props`, checks them against the running
/// [`FeatureSpec`] and output kind, fixes every input to the batch (`features`
/// `[batch, window × channels]`, and `baseline` `[batch, joints × 4]` and `state`
/// `[1, state_len]` where [`ModelIo`] says the graph has them), and lets tract optimise
/// the graph for those shapes. Each run reuses one tract state, one tensor per input and
/// one buffer per output.
///
/// A recurrent model's state lives here: every run feeds the state the previous run
/// returned (zeros after construction or [`OnnxModel::reset_state`]) and keeps the one it
/// returns, so the caller streams frames and resets on a new calibration or a gap.
#[derive(Debug)]
pub struct OnnxModel {
    metadata: ModelMetadata,
    input_len: usize,
    /// Frames per run.
    batch: usize,
    state: TypedSimpleState,
    /// One per graph input, in graph order; shared with tract during a run (so no op may
    /// write into them) and exclusive again after, when they are refilled in place.
    inputs: Vec<(Input, Arc<Tensor>)>,
    /// Graph output index of the main output, the gate and the next state.
    slots: [Option<usize>; 3],
    output: Vec<f32>,
    gate: Vec<f32>,
    recurrent: Vec<f32>,
}

/// One matrix product of a planned model: `C[m × n] = A[m × k] · B[k × n]` with `A` the
/// layer's weights, run by tract's kernel `kernel` in tiles of `mr × nr`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannedProduct {
    /// tract-linalg's name of the kernel (`fma_mmm_f32_16x5`).
    pub kernel: String,
    /// Rows of the weights (the layer's outputs).
    pub m: usize,
    /// The summed axis (the layer's inputs).
    pub k: usize,
    /// Columns of the activations (rows of the frame: units of a local network).
    pub n: usize,
    /// The kernel's tile, rows.
    pub mr: usize,
    /// The kernel's tile, columns.
    pub nr: usize,
}

impl PlannedProduct {
    /// Multiply-adds the product needs.
    pub fn macs(&self) -> usize {
        self.m * self.k * self.n
    }

    /// Multiply-adds the kernel runs: `m` and `n` rounded up to whole tiles.
    pub fn tile_macs(&self) -> usize {
        self.m.div_ceil(self.mr) * self.mr * self.n.div_ceil(self.nr) * self.nr * self.k
    }

    /// Bytes of `f32` weights the product reads.
    pub fn weight_bytes(&self) -> usize {
        4 * self.m * self.k
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Input {
    Features,
    Baseline,
    State,
}

/// The outputs of one [`OnnxModel::run_with`].
#[derive(Clone, Copy, Debug)]
pub struct ModelOutputs<'a> {
    /// The main output, in the spec's order (3 values per IMU or joint).
    pub values: &'a [f32],
    /// The per-joint confidence logits, for a gated model.
    pub gate: Option<&'a [f32]>,
}

impl OnnxModel {
    /// Loads `path` and checks it against `running` and `output_kind`.
    pub fn load(
        path: impl AsRef<Path>,
        running: &FeatureSpec,
        output_kind: OutputKind,
    ) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_bytes(&bytes, running, output_kind)
    }

    /// Loads a model held in memory and checks it against `running` and `output_kind`.
    pub fn from_bytes(
        bytes: &[u8],
        running: &FeatureSpec,
        output_kind: OutputKind,
    ) -> Result<Self, ModelError> {
        Self::from_bytes_batched(bytes, running, output_kind, 1)
    }

    /// As [`OnnxModel::from_bytes`], planned for `batch` frames per run: every run then
    /// takes `batch` windows (and baselines) one after the other and returns `batch`
    /// answers in the same order. Each frame's answer is the one a batch-1 model gives it
    /// bit for bit where tract's kernels for both shapes sum alike: with its 256-bit
    /// kernels, for every committed model (a test below); with its 512-bit kernels (a
    /// two-port AVX-512 core, `crate::kernels`) only to `f32` rounding. The pipeline
    /// probes it on the running CPU before it batches. Only for a stateless model: a
    /// recurrent one carries its state from one frame to the next.
    pub fn from_bytes_batched(
        bytes: &[u8],
        running: &FeatureSpec,
        output_kind: OutputKind,
        batch: usize,
    ) -> Result<Self, ModelError> {
        Self::plan(bytes, running, output_kind, batch, true)
    }

    /// As [`OnnxModel::from_bytes_batched`]; `prepare_gathers` swaps tract's constant-index
    /// gathers for [`gather::PreparedGather`] and its window standardisation for one pass
    /// ([`gather::prepare`]; false only to test that it changes nothing).
    fn plan(
        bytes: &[u8],
        running: &FeatureSpec,
        output_kind: OutputKind,
        batch: usize,
        prepare_gathers: bool,
    ) -> Result<Self, ModelError> {
        let (mut model, metadata) = parse(bytes)?;
        metadata.check(running, output_kind)?;
        let io = metadata.io;
        if batch == 0 || (batch > 1 && io.state_len > 0) {
            return Err(ModelError::Graph(format!(
                "a batch of {batch} frames per run: a model runs at least one, and a \
                 recurrent one exactly one"
            )));
        }
        let input_len = running.input_len();
        let joints = running.skeleton().joints().len();
        let output_len = running.outputs(output_kind).len();
        let tract = |stage| move |e: TractError| tract_error(stage, e);

        let mut inputs = Vec::new();
        for (index, outlet) in model
            .input_outlets()
            .map_err(tract("read"))?
            .to_vec()
            .iter()
            .enumerate()
        {
            let name = model.node(outlet.node).name.clone();
            let (role, len) = match name.as_str() {
                names::BASELINE if io.baseline_input => (Input::Baseline, 4 * joints),
                names::STATE if io.state_len > 0 => (Input::State, io.state_len),
                // A model exported before the names were fixed has one input, the features.
                _ if !inputs.iter().any(|(r, _)| *r == Input::Features) => {
                    (Input::Features, input_len)
                }
                _ => return Err(ModelError::Graph(format!("unexpected input {name:?}"))),
            };
            let rows = if role == Input::State { 1 } else { batch };
            model = model
                .with_input_fact(index, f32::fact([rows, len]).into())
                .map_err(tract("set the input shapes of"))?;
            inputs.push((role, Arc::new(input_tensor(rows, len)?)));
        }
        for (role, needed, name) in [
            (Input::Baseline, io.baseline_input, names::BASELINE),
            (Input::State, io.state_len > 0, names::STATE),
        ] {
            if needed && !inputs.iter().any(|(r, _)| *r == role) {
                return Err(ModelError::Graph(format!(
                    "the metadata promises an input {name:?} the graph lacks"
                )));
            }
        }

        let outlets = model.output_outlets().map_err(tract("read"))?.to_vec();
        let mut slots = [None; 3];
        for (index, outlet) in outlets.iter().enumerate() {
            let slot = match model.outlet_label(*outlet) {
                Some(names::GATE) if io.gate => 1,
                Some(names::STATE_NEXT) if io.state_len > 0 => 2,
                _ if slots[0].is_none() => 0,
                label => {
                    return Err(ModelError::Graph(format!("unexpected output {label:?}")));
                }
            };
            slots[slot] = Some(index);
        }
        let expected = [
            ("output", Some(batch * output_len)),
            (names::GATE, io.gate.then_some(batch * joints)),
            (
                names::STATE_NEXT,
                (io.state_len > 0).then_some(io.state_len),
            ),
        ];
        let mut optimised = model
            .into_typed()
            .and_then(|typed| typed.into_decluttered())
            .map_err(tract("optimise"))?;
        crate::unit_row::restore(&mut optimised).map_err(tract("optimise"))?;
        optimised.optimize().map_err(tract("optimise"))?;
        if prepare_gathers {
            gather::prepare(&mut optimised);
        }
        for (slot, (what, len)) in slots.iter().zip(expected) {
            let Some(expected) = len else { continue };
            let Some(index) = slot else {
                return Err(ModelError::Graph(format!(
                    "the graph has no output {what:?}"
                )));
            };
            let fact = optimised.output_fact(*index).map_err(tract("type"))?;
            let found = fact
                .shape
                .as_concrete()
                .map(|dims| dims.iter().product())
                .unwrap_or(0);
            if found != expected {
                return Err(ModelError::Shape {
                    what,
                    found,
                    expected,
                });
            }
        }
        let plan = optimised.into_runnable().map_err(tract("plan"))?;
        let state = plan.spawn().map_err(tract("start"))?;
        Ok(Self {
            metadata,
            input_len,
            batch,
            state,
            inputs,
            slots,
            output: vec![0.0; batch * output_len],
            gate: vec![0.0; if io.gate { batch * joints } else { 0 }],
            recurrent: vec![0.0; io.state_len],
        })
    }

    /// The matrix products of the plan, in run order, as tract runs them: the yardstick of
    /// how close a call is to the core's limit (`infer_timing --roofline`, in this crate's
    /// examples). A product whose shape is not concrete is left out: none is, since every
    /// input of the plan has a fixed shape.
    pub fn planned_products(&self) -> Vec<PlannedProduct> {
        use tract_onnx::tract_core::ops::matmul::optimized::{OptMatMul, ProtoFusedSpec};
        use tract_onnx::tract_hir::internal::DimLike;
        let model = self.state.model();
        let mut products = Vec::new();
        for &id in self.state.plan().order_without_consts() {
            let Some(op) = model.node(id).op_as::<OptMatMul>() else {
                continue;
            };
            let dim =
                |axis: Option<usize>| axis.map_or(Some(1), |a| op.c_fact.shape[a].to_usize().ok());
            let k = op.micro_ops.iter().find_map(|spec| match spec {
                ProtoFusedSpec::AddMatMul { geo, .. } => geo.k.to_usize().ok(),
                _ => None,
            });
            let (Some(m), Some(n), Some(k)) = (dim(op.c_m_axis), dim(op.c_n_axis), k) else {
                continue;
            };
            // tract keeps a vector and a matrix kernel side by side only where n is symbolic,
            // to pick one by n at run time; take the one this n picks.
            let Some(kernel) = op
                .mmm
                .iter()
                .find(|mmm| (mmm.nr() == 1) == (n == 1))
                .or(op.mmm.first())
            else {
                continue;
            };
            products.push(PlannedProduct {
                kernel: kernel.name().to_owned(),
                m,
                k,
                n,
                mr: kernel.mr(),
                nr: kernel.nr(),
            });
        }
        products
    }

    /// Reads only the metadata of a model file, for tools that pick the spec from it.
    pub fn read_metadata(path: impl AsRef<Path>) -> Result<ModelMetadata, ModelError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
            path: path.to_owned(),
            source,
        })?;
        parse(&bytes).map(|(_, metadata)| metadata)
    }

    /// Reads only the metadata of a model held in memory.
    pub fn metadata_from_bytes(bytes: &[u8]) -> Result<ModelMetadata, ModelError> {
        parse(bytes).map(|(_, metadata)| metadata)
    }

    /// What the model says about itself.
    pub fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    /// Its extra inputs and outputs.
    pub fn io(&self) -> ModelIo {
        self.metadata.io
    }

    /// Runs one window (`window × channels_per_frame` values, e.g.
    /// [`crate::ContextWindow::input`]) and returns the main output in the spec's order.
    /// For a model without a `baseline` input.
    pub fn run(&mut self, input: &[f32]) -> Result<&[f32], ModelError> {
        Ok(self.run_with(input, None)?.values)
    }

    /// Another runner of this model's plan, for another thread: the same optimised graph
    /// (so the same answers, bit for bit, on the same CPU) with its own tract state, input
    /// tensors and buffers, a recurrent state from zero, and no planning.
    pub fn twin(&self) -> Result<Self, ModelError> {
        let state = self
            .state
            .plan()
            .spawn()
            .map_err(|e| tract_error("start", e))?;
        Ok(Self {
            metadata: self.metadata.clone(),
            input_len: self.input_len,
            batch: self.batch,
            state,
            inputs: self
                .inputs
                .iter()
                .map(|(role, tensor)| (*role, Arc::new((**tensor).clone())))
                .collect(),
            slots: self.slots,
            output: self.output.clone(),
            gate: self.gate.clone(),
            recurrent: vec![0.0; self.recurrent.len()],
        })
    }

    /// Frames per run (1 unless built by [`OnnxModel::from_bytes_batched`]).
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Runs one frame (or one batch of them, each input the frames' values one after the
    /// other): the window, and the baseline's joint rotations (`joints × 4` values,
    /// `[w, x, y, z]` with w ≥ 0) when the model reads them. A recurrent model reads the
    /// state the last run left and keeps the one this run returns; a state that comes back
    /// non-finite is cleared and the run is an error.
    pub fn run_with(
        &mut self,
        features: &[f32],
        baseline: Option<&[f32]>,
    ) -> Result<ModelOutputs<'_>, ModelError> {
        check_len("model input", features.len(), self.batch * self.input_len)?;
        for (role, tensor) in &mut self.inputs {
            let (values, what) = match role {
                Input::Features => (features, "model input"),
                Input::Baseline => (
                    baseline.ok_or(ModelError::MissingInput {
                        input: names::BASELINE,
                    })?,
                    "baseline input",
                ),
                Input::State => (&self.recurrent[..], "state input"),
            };
            fill(tensor, values, what)?;
        }
        let inputs = self
            .inputs
            .iter()
            .map(|(_, tensor)| TValue::from_const(tensor.clone()))
            .collect();
        let outputs = self.state.run(inputs).map_err(|e| tract_error("run", e))?;
        let [main, gate, next] = self.slots;
        let read = |index: Option<usize>, out: &mut [f32]| -> Result<(), ModelError> {
            let Some(index) = index else { return Ok(()) };
            let view = outputs[index]
                .try_as_plain_ram()
                .map_err(|e| tract_error("read the output of", e))?;
            let values = view
                .as_slice::<f32>()
                .map_err(|e| tract_error("read the output of", e))?;
            out.copy_from_slice(values);
            Ok(())
        };
        read(main, &mut self.output)?;
        read(gate, &mut self.gate)?;
        read(next, &mut self.recurrent)?;
        if !self.recurrent.iter().all(|v| v.is_finite()) {
            self.recurrent.fill(0.0);
            return Err(ModelError::NonFiniteState);
        }
        Ok(ModelOutputs {
            values: &self.output,
            gate: self.metadata.io.gate.then_some(&self.gate[..]),
        })
    }

    /// Clears the recurrent state (a no-op for a stateless model): the next run starts as
    /// a training sequence does.
    pub fn reset_state(&mut self) {
        self.recurrent.fill(0.0);
    }

    /// The recurrent state the next run reads (empty for a stateless model).
    pub fn recurrent_state(&self) -> &[f32] {
        &self.recurrent
    }
}

/// Copies `values` into `tensor`, which tract no longer shares after a run.
fn fill(tensor: &mut Arc<Tensor>, values: &[f32], what: &'static str) -> Result<(), ModelError> {
    let len = tensor.len();
    check_len(what, values.len(), len)?;
    if Arc::strong_count(tensor) != 1 {
        // tract kept a reference (not the case in 0.23): start a fresh buffer.
        *tensor = Arc::new(
            Tensor::zero::<f32>(tensor.shape())
                .map_err(|e| tract_error("allocate the input of", e))?,
        );
    }
    let exclusive = Arc::get_mut(tensor).ok_or_else(|| ModelError::Tract {
        stage: "reuse the input of",
        message: "the input tensor is still shared".into(),
    })?;
    exclusive
        .try_as_plain_ram_mut()
        .and_then(|mut view| {
            view.as_slice_mut::<f32>()?.copy_from_slice(values);
            Ok(())
        })
        .map_err(|e| tract_error("fill the input of", e))
}

fn input_tensor(rows: usize, len: usize) -> Result<Tensor, ModelError> {
    Tensor::zero::<f32>(&[rows, len]).map_err(|e| tract_error("allocate the input of", e))
}

fn parse(bytes: &[u8]) -> Result<(InferenceModel, ModelMetadata), ModelError> {
    // Every use of tract here starts with a parse: the kernel width is chosen before tract
    // first looks a kernel up (which fixes its instruction set for the process).
    crate::kernels::choose_kernel_width();
    // The exported graph types its batch axis symbolically in value_info; tract infers every
    // shape from the fixed [1, n] input instead.
    let model = onnx()
        .with_ignore_value_info(true)
        .model_for_read(&mut &*bytes)
        .map_err(|e| tract_error("parse", e))?;
    let mut properties = BTreeMap::new();
    for (key, value) in &model.properties {
        if let Some(name) = key.strip_prefix(TRACT_PREFIX)
            && let Some(view) = value.as_plain_ram()
            && let Ok(text) = view.to_scalar::<String>()
        {
            properties.insert(name.to_owned(), text.clone());
        }
    }
    let metadata = ModelMetadata::from_properties(properties)?;
    Ok((model, metadata))
}

fn tract_error(stage: &'static str, error: TractError) -> ModelError {
    ModelError::Tract {
        stage,
        message: format!("{error:#}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_input_tensor_is_refilled_in_place_frame_after_frame() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/tiny_e2e.onnx");
        let spec = FeatureSpec::paper_default();
        let mut model = OnnxModel::load(path, &spec, OutputKind::Joints).unwrap();
        let buffer = Arc::as_ptr(&model.inputs[0].1);
        let first = model.run(&vec![0.5; spec.input_len()]).unwrap().to_vec();
        let second = model.run(&vec![-0.5; spec.input_len()]).unwrap().to_vec();
        assert_eq!(Arc::as_ptr(&model.inputs[0].1), buffer);
        assert_eq!(Arc::strong_count(&model.inputs[0].1), 1);
        // The second frame's values were used, not the first's.
        assert_ne!(first, second);
        assert_eq!(model.run(&vec![0.5; spec.input_len()]).unwrap(), first);
    }

    const SHIPPED_GATED: &str = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/e2e_default_13.onnx"
    );

    #[test]
    fn rewriting_the_metadata_keeps_every_other_byte_and_the_answers() {
        let original = std::fs::read(SHIPPED_GATED).unwrap();
        // Rewriting nothing changes nothing: no field of the exporter's is dropped.
        assert_eq!(with_metadata(&original, &[]).unwrap(), original);

        let floored =
            with_metadata(&original, &[(keys::GATE_FLOOR, "0.25"), ("x.new", "1")]).unwrap();
        let metadata = OnnxModel::metadata_from_bytes(&floored).unwrap();
        assert_eq!(metadata.gate_floors, [0.25; 12]);
        assert_eq!(metadata.properties["x.new"], "1");
        let per_joint = "0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1,0.05";
        let replaced = with_metadata(&floored, &[(keys::GATE_FLOOR, per_joint)]).unwrap();
        let metadata = OnnxModel::metadata_from_bytes(&replaced).unwrap();
        assert_eq!(metadata.gate_floors[..3], [0.0, 0.1, 0.2]);
        assert_eq!(metadata.gate_floors[10..], [1.0, 0.05]);
        let before = OnnxModel::metadata_from_bytes(&original).unwrap();
        let added = [keys::GATE_FLOOR, "x.new"]
            .iter()
            .filter(|k| !before.properties.contains_key(**k))
            .count();
        assert_eq!(metadata.properties.len(), before.properties.len() + added);

        // The graph is the same graph: the same answers, bit for bit.
        let spec = before.spec.clone();
        let joints = spec.skeleton().joints().len();
        let features: Vec<f32> = (0..spec.input_len())
            .map(|i| (i as f32 * 0.37).sin())
            .collect();
        let baseline: Vec<f32> = (0..joints).flat_map(|_| [1.0, 0.0, 0.0, 0.0]).collect();
        let mut answers = Vec::new();
        for bytes in [&original, &replaced] {
            let mut model = OnnxModel::from_bytes(bytes, &spec, OutputKind::Joints).unwrap();
            let out = model.run_with(&features, Some(&baseline)).unwrap();
            answers.push((out.values.to_vec(), out.gate.unwrap().to_vec()));
        }
        assert_eq!(answers[0], answers[1]);
    }

    #[test]
    fn a_twin_answers_bit_for_bit_as_its_model_did_from_a_fresh_state() {
        for (name, bytes, kind) in all_models() {
            let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
            let (spec, io) = (metadata.spec.clone(), metadata.io);
            let joints = spec.skeleton().joints().len();
            let batch = if io.state_len > 0 { 1 } else { 3 };
            let mut model = OnnxModel::from_bytes_batched(&bytes, &spec, kind, batch).unwrap();
            let runs: Vec<(Vec<f32>, Vec<f32>)> = (0..4)
                .map(|run| {
                    let features = (0..batch * spec.input_len())
                        .map(|i| ((run * 131 + i) as f32 * 0.29).sin())
                        .collect::<Vec<f32>>();
                    let baseline = (0..batch * joints)
                        .flat_map(|i| {
                            let a = ((run + i) as f32 * 0.13).sin() * 0.5;
                            [a.cos(), 0.0, a.sin(), 0.0]
                        })
                        .collect::<Vec<f32>>();
                    (features, baseline)
                })
                .collect();
            let answers = |model: &mut OnnxModel| -> Vec<u32> {
                runs.iter()
                    .flat_map(|(features, baseline)| {
                        let out = model
                            .run_with(features, io.baseline_input.then_some(&baseline[..]))
                            .unwrap();
                        let gate = out.gate.unwrap_or_default();
                        out.values
                            .iter()
                            .chain(gate)
                            .map(|x| x.to_bits())
                            .collect::<Vec<_>>()
                    })
                    .collect()
            };
            let original = answers(&mut model);
            // Made after the original's runs, the twin answers them as it did from its start.
            let mut twin = model.twin().unwrap();
            assert_eq!(twin.batch(), batch);
            assert!(answers(&mut twin) == original, "{name}");
            assert!(twin.recurrent_state() == model.recurrent_state(), "{name}");
        }
    }

    /// Every stateless model the project ships or tests with, and its output kind.
    fn stateless_models() -> Vec<(String, Vec<u8>, OutputKind)> {
        all_models()
            .into_iter()
            .filter(|(_, bytes, _)| {
                OnnxModel::metadata_from_bytes(bytes).unwrap().io.state_len == 0
            })
            .collect()
    }

    /// Every model the project ships or tests with (recurrent ones too), and its output kind.
    fn all_models() -> Vec<(String, Vec<u8>, OutputKind)> {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let mut files = Vec::new();
        for folder in ["models", "models/paper", "crates/infer/tests/fixtures"] {
            for entry in std::fs::read_dir(format!("{root}/{folder}")).unwrap() {
                let path = entry.unwrap().path();
                if path.extension().is_some_and(|e| e == "onnx") {
                    files.push(path);
                }
            }
        }
        files.sort();
        files
            .into_iter()
            .map(|path| {
                let bytes = std::fs::read(&path).unwrap();
                let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                (name, bytes, metadata.output_kind)
            })
            .collect()
    }

    fn has_avx512f() -> bool {
        #[cfg(target_arch = "x86_64")]
        return std::arch::is_x86_feature_detected!("avx512f");
        #[cfg(not(target_arch = "x86_64"))]
        return false;
    }

    #[test]
    fn matmuls_are_planned_with_the_kernel_width_chosen_for_this_core() {
        // Whether this core would take the 512-bit kernels out, asked before any plan of
        // this test (after one, the edit is applied and the user-set check answers no).
        let edit = crate::kernels::single_port_edit();
        let (name, bytes, kind) = all_models()
            .into_iter()
            .find(|(name, _, _)| name == "e2e_default_13.onnx")
            .expect("the shipped end-to-end model");
        let spec = OnnxModel::metadata_from_bytes(&bytes).unwrap().spec;
        let model = OnnxModel::plan(&bytes, &spec, kind, 1, true).unwrap();
        let kernels: Vec<String> = model
            .state
            .model()
            .nodes()
            .iter()
            .filter(|node| node.op.name() == "OptMatMul")
            .map(|node| format!("{:?}", node.op))
            .collect();
        assert!(
            kernels.len() >= 5,
            "{name}: {} matrix products",
            kernels.len()
        );
        let zmm = kernels
            .iter()
            .filter(|op| op.contains("avx512_mmm_f32"))
            .count();
        let isa = tract_onnx::tract_core::tract_linalg::knobs::TRACT_CPU_ISA.get();
        if edit.is_some() || isa.as_deref() == Some("-avx512f") {
            // Taken out here or by the user: no 512-bit f32 kernel is left to plan with.
            assert_eq!(zmm, 0, "{name}: {kernels:?}");
        } else if std::env::var_os("TRACT_CPU_ISA").is_none() && has_avx512f() {
            // An AVX-512 core left as it is (two ports, or no probe): tract's zmm kernels.
            assert!(zmm > 0, "{name}: {kernels:?}");
        }
    }

    #[test]
    fn the_planned_products_are_the_layers_of_the_network() {
        let bytes = std::fs::read(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/paper_e2e.onnx"),
        )
        .unwrap();
        let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
        let model = OnnxModel::from_bytes(&bytes, &metadata.spec, metadata.output_kind).unwrap();
        let products = model.planned_products();
        let shapes: Vec<(usize, usize, usize)> = products.iter().map(|p| (p.m, p.k, p.n)).collect();
        // The paper-sized MLP, one frame: 1001 -> 4 x 128 -> 36, each a matrix-vector product.
        let input = metadata.spec.input_len();
        assert_eq!(
            shapes,
            [
                (128, input, 1),
                (128, 128, 1),
                (128, 128, 1),
                (128, 128, 1),
                (36, 128, 1)
            ]
        );
        for product in &products {
            assert_eq!(product.nr, 1, "a vector kernel for one column: {product:?}");
            assert!(product.tile_macs() >= product.macs(), "{product:?}");
            assert_eq!(product.weight_bytes(), 4 * product.m * product.k);
        }
        let padded = PlannedProduct {
            kernel: "k".into(),
            m: 128,
            k: 214,
            n: 13,
            mr: 16,
            nr: 5,
        };
        assert_eq!(padded.tile_macs(), 128 * 15 * 214);
    }

    #[test]
    fn prepared_gathers_answer_bit_for_bit_as_tract_own_gather() {
        // tract plans the window's standardisation one way for one frame and another for a
        // batch; both are fused, so both are compared.
        let (mut prepared_somewhere, mut standardised) = (0, [0; 2]);
        let mut whole_window = Vec::new();
        for (name, bytes, kind) in all_models() {
            let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
            let (spec, io) = (metadata.spec, metadata.io);
            let batches: &[usize] = if io.state_len == 0 { &[1, 5] } else { &[1] };
            for (which, &batch) in batches.iter().enumerate() {
                let name = format!("{name}, {batch} frames per run");
                let steps = prepared_gather_runs_as_tract(&bytes, &spec, io, kind, batch, &name);
                prepared_somewhere += usize::from(steps.is_some());
                standardised[which] += usize::from(steps.is_some_and(|s| s.fused));
                if steps.is_some_and(|s| s.whole_window) {
                    whole_window.push(name);
                }
            }
        }
        // The shipped local networks select their inputs with a gather from the window
        // they standardise, the paper-sized MLPs read it whole; the test is void if none
        // was replaced or none fused.
        assert!(
            prepared_somewhere >= 8 && standardised.iter().all(|&n| n >= 4),
            "{prepared_somewhere} plans prepared, {standardised:?} standardising"
        );
        let paper = |size: usize| {
            let names = whole_window.iter().filter(|n| n.contains("paper"));
            names
                .filter(|n| n.ends_with(&format!(", {size} frames per run")))
                .count()
        };
        assert!(paper(1) >= 4 && paper(5) >= 4, "{whole_window:?}");
    }

    /// What a prepared plan holds beside tract's own.
    #[derive(Clone, Copy)]
    struct PreparedSteps {
        /// The window's standardisation runs in one pass (in a gather or on its own), and
        /// the plan lost its elementwise steps.
        fused: bool,
        /// It runs on its own, as a [`gather::PreparedStandardisation`].
        whole_window: bool,
    }

    /// Runs `bytes` planned for `batch` frames with tract's gathers and with prepared ones
    /// and asserts the same bits; what the prepared plan holds, if any prepared step.
    fn prepared_gather_runs_as_tract(
        bytes: &[u8],
        spec: &FeatureSpec,
        io: ModelIo,
        kind: OutputKind,
        batch: usize,
        name: &str,
    ) -> Option<PreparedSteps> {
        let joints = spec.skeleton().joints().len();
        let mut stock = OnnxModel::plan(bytes, spec, kind, batch, false).unwrap();
        let mut prepared = OnnxModel::plan(bytes, spec, kind, batch, true).unwrap();
        let has = |model: &OnnxModel| {
            model.state.model().nodes().iter().any(|node| {
                node.op_is::<gather::PreparedGather>()
                    || node.op_is::<gather::PreparedStandardisation>()
            })
        };
        assert!(!has(&stock), "{name}");
        // Elementwise steps: tract's `Sub`, `Mul`, `OptSubUnicast`, `OptBinChain(Sub+Mul)`...
        let elementwise = |model: &OnnxModel| {
            let step = |name: &str| {
                ["Sub", "Mul"].contains(&name)
                    || name.starts_with("OptBinChain")
                    || (name.starts_with("Opt")
                        && (name.ends_with("Unicast") || name.ends_with("ByScalar")))
            };
            let nodes = model.state.model().nodes();
            nodes.iter().filter(|n| step(&n.op.name())).count()
        };
        let fused = gather::standardises(prepared.state.model());
        if fused {
            assert!(elementwise(&prepared) < elementwise(&stock), "{name}");
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        // Several calls, so a recurrent model's carried state is compared too.
        for call in 0..4 {
            let features: Vec<f32> = (0..batch * spec.input_len())
                .map(|i| ((i + 977 * call) as f32 * 0.37).sin() * 2.0)
                .collect();
            let baseline: Vec<f32> = (0..batch * joints)
                .flat_map(|i| {
                    let a = ((i + call) as f32 * 0.11).sin() * 0.5;
                    [a.cos(), a.sin(), 0.0, 0.0]
                })
                .collect();
            let baseline = io.baseline_input.then_some(&baseline[..]);
            let expected = stock.run_with(&features, baseline).unwrap();
            let (values, gate) = (bits(expected.values), expected.gate.map(bits));
            let found = prepared.run_with(&features, baseline).unwrap();
            assert_eq!(bits(found.values), values, "{name}, call {call}");
            assert_eq!(found.gate.map(bits), gate, "{name}, gate of call {call}");
        }
        let nodes = prepared.state.model().nodes();
        let whole_window = nodes
            .iter()
            .any(|node| node.op_is::<gather::PreparedStandardisation>());
        has(&prepared).then_some(PreparedSteps {
            fused,
            whole_window,
        })
    }

    #[test]
    fn a_batch_of_frames_answers_each_frame_bit_for_bit_as_one_frame_at_a_time() {
        const BATCH: usize = 19;
        let models = stateless_models();
        assert!(models.len() >= 10, "{} models", models.len());
        for (name, bytes, kind) in models {
            let spec = OnnxModel::metadata_from_bytes(&bytes).unwrap().spec;
            let joints = spec.skeleton().joints().len();
            let len = spec.input_len();
            // Different frames, so a mixed-up order would show.
            let features: Vec<f32> = (0..BATCH * len)
                .map(|i| (i as f32 * 0.37).sin() * 2.0)
                .collect();
            let baseline: Vec<f32> = (0..BATCH * joints)
                .flat_map(|i| {
                    let a = (i as f32 * 0.11).sin() * 0.5;
                    [a.cos(), a.sin(), 0.0, 0.0]
                })
                .collect();
            let reads_baseline = OnnxModel::metadata_from_bytes(&bytes)
                .unwrap()
                .io
                .baseline_input;
            let mut one = OnnxModel::from_bytes(&bytes, &spec, kind).unwrap();
            let mut many = OnnxModel::from_bytes_batched(&bytes, &spec, kind, BATCH).unwrap();
            assert_eq!(many.batch(), BATCH);
            // Bit for bit with tract's 256-bit (and narrower) kernels, as on every machine the
            // project has been measured on before; with its 512-bit kernels (a two-port
            // AVX-512 core: `crate::kernels`) the batched shape's kernel may sum in another
            // order, so only agreement to f32 rounding is asserted, and the pipeline's probe
            // then runs such a model one frame at a time.
            let kernels = |model: &OnnxModel| -> Vec<String> {
                model
                    .planned_products()
                    .into_iter()
                    .map(|p| p.kernel)
                    .collect()
            };
            let (kernels_one, kernels_many) = (kernels(&one), kernels(&many));
            let exact = !kernels_one
                .iter()
                .chain(&kernels_many)
                .any(|kernel| kernel.contains("avx512"));
            if !exact {
                eprintln!(
                    "{name}: 512-bit kernels ({kernels_many:?} batched, {kernels_one:?} one frame): \
                     answers compared to f32 rounding, not bit for bit"
                );
            }
            let batched = many
                .run_with(&features, reads_baseline.then_some(&baseline[..]))
                .unwrap();
            let (values, gate) = (batched.values.to_vec(), batched.gate.map(<[f32]>::to_vec));
            let outputs = values.len() / BATCH;
            for frame in 0..BATCH {
                let single = one
                    .run_with(
                        &features[frame * len..(frame + 1) * len],
                        reads_baseline
                            .then(|| &baseline[frame * 4 * joints..(frame + 1) * 4 * joints]),
                    )
                    .unwrap();
                let alike = |single: &[f32], batched: &[f32], what: &str| {
                    if exact {
                        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                        assert_eq!(
                            bits(single),
                            bits(batched),
                            "{name}, {what} of frame {frame}"
                        );
                    } else {
                        assert_eq!(
                            single.len(),
                            batched.len(),
                            "{name}, {what} of frame {frame}"
                        );
                        for (a, b) in single.iter().zip(batched) {
                            assert!(
                                (a - b).abs() <= 1e-4 * a.abs().max(1.0),
                                "{name}, {what} of frame {frame}: {a} against {b}"
                            );
                        }
                    }
                };
                alike(
                    single.values,
                    &values[frame * outputs..(frame + 1) * outputs],
                    "values",
                );
                if let (Some(single), Some(gate)) = (single.gate, &gate) {
                    alike(single, &gate[frame * joints..(frame + 1) * joints], "gate");
                }
            }
            // A batch of the wrong size is refused, not read short.
            assert!(many.run_with(&features[..len], Some(&baseline)).is_err());
        }
    }

    #[test]
    fn a_gate_floor_out_of_range_or_between_0_and_1_without_a_gate_is_refused() {
        let gated = std::fs::read(SHIPPED_GATED).unwrap();
        for bad in ["1.5", "-0.1", "NaN", "half", "0.1,,0.2"] {
            let bytes = with_metadata(&gated, &[(keys::GATE_FLOOR, bad)]).unwrap();
            let error = OnnxModel::metadata_from_bytes(&bytes)
                .unwrap_err()
                .to_string();
            assert!(
                error.contains("gate_floor") && error.contains("[0, 1]"),
                "{error}"
            );
        }
        let bytes = with_metadata(&gated, &[(keys::GATE_FLOOR, "0.1,0.2")]).unwrap();
        let error = OnnxModel::metadata_from_bytes(&bytes)
            .unwrap_err()
            .to_string();
        assert!(error.contains("2 floors for 12 joints"), "{error}");
        let ungated = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/tiny_e2e.onnx"
        ))
        .unwrap();
        let bytes = with_metadata(&ungated, &[(keys::GATE_FLOOR, "0.2")]).unwrap();
        let error = OnnxModel::metadata_from_bytes(&bytes)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("takes floors 0 (its answer) or 1"),
            "{error}"
        );
        let mask = "0,1,0,0,0,0,0,0,0,0,0,1";
        let bytes = with_metadata(&ungated, &[(keys::GATE_FLOOR, mask)]).unwrap();
        let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
        assert_eq!(
            (metadata.gate_floors[1], metadata.gate_floors[2]),
            (1.0, 0.0)
        );
    }
}
