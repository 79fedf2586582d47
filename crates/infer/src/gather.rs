//! A faster plan for the exported networks' feature selection. The local networks pick
//! each joint's inputs from the window with one `Gather` over constant indices (2568 of
//! them for the shipped end-to-end model). tract's `Gather` converts its index tensor to offsets on
//! every run (through an ndarray iterator into a growing small vector), which took a fifth
//! of a shipped end-to-end call; the copy itself is cheap. [`prepare`] swaps each such
//! node of an optimised plan for [`PreparedGather`], which resolved the same offsets once
//! and copies the same values in the same order: the outputs are unchanged to the bit
//! (a test runs every committed model both ways).
//!
//! The exports standardise the whole window first, `(x - mean) / std`, which tract plans
//! as a broadcast `Sub` and a `Mul` by the reciprocal, each a pass over the window through
//! ndarray's generic path (together a twentieth of a hybrid replay). Where a prepared
//! gather reads that window, it takes over both steps ([`fuse_standardisation`]): the same
//! subtraction and product in `f32` for each value it copies, so again the same bits. It
//! copies runs of consecutive offsets as slices, then standardises the block in one loop.
//! Where nothing gathers (the fully connected networks read the whole window), a
//! [`PreparedStandardisation`] does both steps in one vectorised pass, again to the bit:
//! tract's single-frame chain made a call per value, a fifth of a paper-sized MLP's call.

use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::ops::array::Gather;
use tract_onnx::tract_core::ops::binary::{OptBinChain, TypedBinOp};
use tract_onnx::tract_core::ops::konst::Const;
use tract_onnx::tract_core::ops::math::{Mul, Sub};
use tract_onnx::tract_core::tract_linalg::multithread::BShare;

/// `Gather` of a plain `f32` tensor along `axis` by constant indices, resolved to
/// non-negative offsets when the plan was made. Its second input (the indices' constant)
/// is kept so the graph is unchanged around it, and not read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct PreparedGather {
    axis: usize,
    /// The data's length along `axis` the offsets were resolved for.
    axis_len: usize,
    /// The offsets, in order, as runs of consecutive ones, `(first, length)` (the local
    /// networks' 2568 values are 124 runs: a slice copy each, not a lookup per value).
    runs: Arc<Vec<(usize, usize)>>,
    /// The standardisation taken over from the steps before it, if any.
    standardise: Option<Arc<Standardisation>>,
}

/// `(x - shift) * scale` for each gathered value, with the shift and scale of its offset.
#[derive(Debug, Clone)]
struct Standardisation {
    /// Per gathered value (in the order of the offsets): its offset's mean.
    shift: Vec<f32>,
    /// Per gathered value: its offset's reciprocal standard deviation, as tract made it.
    scale: Vec<f32>,
}

/// Equal when every constant has the same bits (so a NaN equals itself, as tract's plan
/// comparisons need).
impl PartialEq for Standardisation {
    fn eq(&self, other: &Self) -> bool {
        let same = |a: &[f32], b: &[f32]| {
            a.iter()
                .map(|v| v.to_bits())
                .eq(b.iter().map(|v| v.to_bits()))
        };
        same(&self.shift, &other.shift) && same(&self.scale, &other.scale)
    }
}

impl Eq for Standardisation {}

impl PreparedGather {
    /// The offsets one by one, in order.
    fn offsets(&self) -> impl Iterator<Item = usize> + '_ {
        self.runs
            .iter()
            .flat_map(|&(first, len)| first..first + len)
    }

    /// How many values it gathers per block.
    fn gathered(&self) -> usize {
        self.runs.iter().map(|&(_, len)| len).sum()
    }
}

impl Op for PreparedGather {
    fn name(&self) -> StaticName {
        "PreparedGather".into()
    }

    op_as_typed_op!();
}

impl EvalOp for PreparedGather {
    fn eval(&self, _: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let data = &inputs[0];
        let shape = data.shape();
        let outer: usize = shape[..self.axis].iter().product();
        let axis_len = shape[self.axis];
        let inner: usize = shape[self.axis + 1..].iter().product();
        ensure!(
            axis_len == self.axis_len && inner > 0,
            "a gather prepared for an axis of {} run on shape {shape:?}",
            self.axis_len
        );
        let mut output_shape: TVec<usize> = shape[..self.axis].into();
        output_shape.push(self.gathered());
        output_shape.extend(shape[self.axis + 1..].iter().copied());
        let plain = data.try_as_plain_ram()?;
        let input = plain.as_slice::<f32>()?;
        let block_out = self.gathered() * inner;
        // Written straight into an aligned tensor: building an ndarray first cost a second
        // allocation and a copy of the whole output.
        let mut output = Tensor::zero::<f32>(&output_shape)?;
        let mut view = output.try_as_plain_ram_mut()?;
        let values = view.as_slice_mut::<f32>()?;
        let blocks = input.chunks_exact(axis_len * inner).take(outer);
        for (block, out) in blocks.zip(values.chunks_exact_mut(block_out)) {
            let mut at = 0;
            for &(first, len) in self.runs.iter() {
                let run = &block[first * inner..(first + len) * inner];
                out[at * inner..(at + len) * inner].copy_from_slice(run);
                at += len;
            }
            // Standardised after the copy, in one pass over the whole block: run by run,
            // their short lengths (21 values on average in the shipped models) left most
            // values to a scalar tail. Fused only where `inner == 1` (`fuse_standardisation`).
            if let Some(standardise) = &self.standardise {
                standardise_in_place(out, &standardise.shift, &standardise.scale);
            }
        }
        Ok(tvec!(output.into_tvalue()))
    }

    op_out_of_plan!();
}

impl TypedOp for PreparedGather {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = &inputs[0].shape;
        let mut dims: TVec<TDim> = shape.iter().take(self.axis).cloned().collect();
        dims.push(self.gathered().into());
        dims.extend(shape.iter().skip(self.axis + 1).cloned());
        Ok(tvec!(f32::fact(dims)))
    }
}

/// Replaces every `Gather` of a plain, non-empty `f32` tensor by constant in-range indices
/// in `model` (an optimised plan, whose shapes are concrete) with a [`PreparedGather`],
/// then lets each take over the window's standardisation before it where it has tract's
/// form ([`fuse_standardisation`]); any other gather is left to tract. A standardisation
/// no gather took over runs as one [`PreparedStandardisation`].
pub(crate) fn prepare(model: &mut TypedModel) {
    for id in 0..model.nodes().len() {
        let node = model.node(id);
        let Some(gather) = node.op_as::<Gather>() else {
            continue;
        };
        let (data, indices) = (node.inputs[0], node.inputs[1]);
        let Ok(data_fact) = model.outlet_fact(data) else {
            continue;
        };
        let plain_f32 = data_fact.datum_type == f32::datum_type()
            && data_fact.is_plain()
            && gather.output_type.is_none();
        let Some(axis_len) = data_fact
            .shape
            .as_concrete()
            .filter(|shape| shape.iter().all(|&d| d > 0))
            .and_then(|shape| shape.get(gather.axis).copied())
        else {
            continue;
        };
        let Some(constant) = model.node(indices.node).op_as::<Const>() else {
            continue;
        };
        // One axis of indices (so the output has the data's rank), as the exports write.
        if !plain_f32
            || constant.val().datum_type() != i64::datum_type()
            || constant.val().rank() != 1
        {
            continue;
        }
        let Ok(view) = constant.val().try_as_plain_ram() else {
            continue;
        };
        let Ok(indices) = view.as_slice::<i64>() else {
            continue;
        };
        // Negative indices count from the end, as in ONNX; one out of range leaves the
        // node to tract, which reports it when it runs.
        let offsets: Option<Vec<usize>> = indices
            .iter()
            .map(|&index| {
                let offset = if index < 0 {
                    index + axis_len as i64
                } else {
                    index
                };
                (0..axis_len as i64)
                    .contains(&offset)
                    .then_some(offset as usize)
            })
            .collect();
        let Some(offsets) = offsets else {
            continue;
        };
        let axis = gather.axis;
        model.node_mut(id).op = Box::new(PreparedGather {
            axis,
            axis_len,
            runs: Arc::new(runs_of(&offsets)),
            standardise: None,
        });
    }
    fuse_standardisation(model);
    prepare_standardisation(model);
}

/// `dest[i] = (run[i] - shift[i]) * scale[i]`: the exports' standardisation, the same two
/// `f32` operations as tract's steps (so the same bits), written over zipped slices, which
/// compiles to vector instructions (extending a `Vec` from the same iterator stayed scalar).
fn standardise_run(dest: &mut [f32], run: &[f32], shift: &[f32], scale: &[f32]) {
    let values = dest.iter_mut().zip(run).zip(shift.iter().zip(scale));
    for ((value, &x), (&shift, &scale)) in values {
        *value = (x - shift) * scale;
    }
}

/// [`standardise_run`] over `values` in place.
fn standardise_in_place(values: &mut [f32], shift: &[f32], scale: &[f32]) {
    for (value, (&shift, &scale)) in values.iter_mut().zip(shift.iter().zip(scale)) {
        *value = (*value - shift) * scale;
    }
}

/// `offsets` as runs of consecutive offsets, `(first, length)`, in order.
fn runs_of(offsets: &[usize]) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for &offset in offsets {
        match runs.last_mut() {
            Some((first, len)) if *first + *len == offset => *len += 1,
            _ => runs.push((offset, 1)),
        }
    }
    runs
}

/// Where a prepared gather along the last axis of a rank-2 window reads `(x - c1) * c2`
/// (tract's plan of the exports' `(x - mean) / std`, constants of one value per position
/// along that axis, each step read by nothing else), rewires it to read `x` and do both
/// steps itself. A graph of any other form is left as it is.
fn fuse_standardisation(model: &mut TypedModel) {
    let mut fused = 0;
    for id in 0..model.nodes().len() {
        let Some((source, op)) = standardised(model, id) else {
            continue;
        };
        let node = model.node(id);
        let (name, indices) = (node.name.clone(), node.inputs[1]);
        let mut patch = TypedModelPatch::new("standardise in the prepared gather");
        let wired = patch
            .tap_model(model, source)
            .and_then(|x| Ok((x, patch.tap_model(model, indices)?)))
            .and_then(|(x, indices)| patch.wire_node(name, op, &[x, indices]))
            .and_then(|out| patch.shunt_outside(model, OutletId::new(id, 0), out[0]));
        if wired.is_ok() && patch.apply(model).is_ok() {
            fused += 1;
        }
    }
    // The steps left behind are read by nothing; the plan, made from the outputs, would
    // skip them anyway, and fails to build the same way whether or not they are dropped.
    if fused > 0 {
        let _ = model.compact();
    }
}

/// Whether a step of `model`'s plan standardises in one pass: a prepared gather that took
/// the window's standardisation over, or a [`PreparedStandardisation`].
#[cfg(test)]
pub(crate) fn standardises(model: &TypedModel) -> bool {
    model.nodes().iter().any(|node| {
        node.op_is::<PreparedStandardisation>()
            || node
                .op_as::<PreparedGather>()
                .is_some_and(|gather| gather.standardise.is_some())
    })
}

/// For the prepared gather `id`, the outlet its window's standardisation reads and the
/// gather that takes the standardisation over, if it has tract's form
/// ([`standardisation_at`]) and is read by the gather alone.
fn standardised(model: &TypedModel, id: usize) -> Option<(OutletId, PreparedGather)> {
    let node = model.node(id);
    let gather = node.op_as::<PreparedGather>()?;
    let outlet = node.inputs[0];
    if gather.standardise.is_some() || gather.axis != 1 || !alone(model, outlet) {
        return None;
    }
    let (source, shift, scale) = standardisation_at(model, outlet)?;
    let per_value = |values: &[f32]| gather.offsets().map(|o| values[o]).collect();
    Some((
        source,
        PreparedGather {
            standardise: Some(Arc::new(Standardisation {
                shift: per_value(&shift),
                scale: per_value(&scale),
            })),
            ..gather.clone()
        },
    ))
}

/// Whether `outlet` is read by one step only, and is not a model output.
fn alone(model: &TypedModel, outlet: OutletId) -> bool {
    model.outlet_successors(outlet).len() == 1
        && model
            .output_outlets()
            .is_ok_and(|outputs| !outputs.contains(&outlet))
}

/// If `outlet` is a rank-2 `f32` window standardised as `(x - shift) * scale`, tract's plan
/// of the exports' `(x - mean) / std` with constants of one value per position along the
/// last axis: `x`'s outlet, the shift and the scale. tract plans it as two broadcast steps
/// for a batch of frames, and as one fused chain of both for a single one; the difference
/// must be read by the product alone.
fn standardisation_at(
    model: &TypedModel,
    outlet: OutletId,
) -> Option<(OutletId, Vec<f32>, Vec<f32>)> {
    let window = model.outlet_fact(outlet).ok()?;
    let [_, width] = window.shape.as_concrete()? else {
        return None;
    };
    let width = *width;
    if window.datum_type != f32::datum_type() {
        return None;
    }
    // A constant of one value per position along the last axis.
    let constant = |outlet: OutletId| {
        let value = model.node(outlet.node).op_as::<Const>()?.val();
        let plain = value.try_as_plain_ram().ok()?;
        let values = plain.as_slice::<f32>().ok()?;
        let shape_ok = matches!(value.shape(), [n] | [1, n] if *n == width);
        shape_ok.then(|| values.to_vec())
    };
    // `input[0] op constant` (for `Mul`, the constant on either side): its other input and
    // the constant.
    let step = |outlet: OutletId, commutes: bool, is_op: fn(&TypedBinOp) -> bool| {
        let node = model.node(outlet.node);
        let bin = node.op_as::<TypedBinOp>()?;
        if !is_op(bin) || bin.1.is_some() || node.inputs.len() != 2 {
            return None;
        }
        match constant(node.inputs[1]) {
            Some(values) => Some((node.inputs[0], values)),
            None if commutes => constant(node.inputs[0]).map(|values| (node.inputs[1], values)),
            None => None,
        }
    };
    let two_steps = || {
        let (difference, scale) = step(outlet, true, |bin| bin.0.is::<Mul>())?;
        if !alone(model, difference) {
            return None;
        }
        let (source, shift) = step(difference, false, |bin| bin.0.is::<Sub>())?;
        Some((source, shift, scale))
    };
    // One chain `(a - b1) * b2`, each operand a row the window's rows share.
    let chain = || {
        let chain_node = model.node(outlet.node);
        let steps = &chain_node.op_as::<OptBinChain>()?.steps;
        let lockstep = |at: usize| steps[at].share == BShare::Lockstep;
        if steps.len() != 2 || chain_node.inputs.len() != 3 {
            return None;
        }
        let sub_then_mul = steps[0].binop.is::<Sub>() && steps[1].binop.is::<Mul>();
        if !(sub_then_mul && lockstep(0) && lockstep(1)) {
            return None;
        }
        let shift = constant(chain_node.inputs[1])?;
        let scale = constant(chain_node.inputs[2])?;
        Some((chain_node.inputs[0], shift, scale))
    };
    let (source, shift, scale) = two_steps().or_else(chain)?;
    let same_window = model.outlet_fact(source).ok()?;
    (same_window.datum_type == f32::datum_type() && same_window.shape == window.shape)
        .then_some((source, shift, scale))
}

/// The window's standardisation `(x - shift) * scale` in one pass, where no prepared gather
/// takes it over: the same two `f32` operations per value, so the same bits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct PreparedStandardisation {
    standardise: Arc<Standardisation>,
}

impl Op for PreparedStandardisation {
    fn name(&self) -> StaticName {
        "PreparedStandardisation".into()
    }

    op_as_typed_op!();
}

impl EvalOp for PreparedStandardisation {
    fn eval(&self, _: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let data = &inputs[0];
        let width = self.standardise.shift.len();
        ensure!(
            data.rank() == 2 && data.shape()[1] == width,
            "a standardisation prepared for rows of {width} run on shape {:?}",
            data.shape()
        );
        let plain = data.try_as_plain_ram()?;
        let input = plain.as_slice::<f32>()?;
        let mut output = Tensor::zero::<f32>(data.shape())?;
        let mut view = output.try_as_plain_ram_mut()?;
        let values = view.as_slice_mut::<f32>()?;
        let (shift, scale) = (&self.standardise.shift, &self.standardise.scale);
        let rows = input
            .chunks_exact(width)
            .zip(values.chunks_exact_mut(width));
        for (row, out) in rows {
            standardise_run(out, row, shift, scale);
        }
        Ok(tvec!(output.into_tvalue()))
    }

    op_out_of_plan!();
}

impl TypedOp for PreparedStandardisation {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        Ok(tvec!(f32::fact(inputs[0].shape.clone())))
    }
}

/// Replaces each standardisation of `model` left by [`fuse_standardisation`] (one of the
/// form [`standardisation_at`] reads) with a [`PreparedStandardisation`].
fn prepare_standardisation(model: &mut TypedModel) {
    let mut prepared = 0;
    for id in 0..model.nodes().len() {
        let outlet = OutletId::new(id, 0);
        let Some((source, shift, scale)) = standardisation_at(model, outlet) else {
            continue;
        };
        let op = PreparedStandardisation {
            standardise: Arc::new(Standardisation { shift, scale }),
        };
        let name = model.node(id).name.clone();
        let mut patch = TypedModelPatch::new("standardise in one pass");
        let wired = patch
            .tap_model(model, source)
            .and_then(|x| patch.wire_node(name, op, &[x]))
            .and_then(|out| patch.shunt_outside(model, outlet, out[0]));
        if wired.is_ok() && patch.apply(model).is_ok() {
            prepared += 1;
        }
    }
    if prepared > 0 {
        let _ = model.compact();
    }
}

#[cfg(test)]
mod tests {
    use super::runs_of;

    #[test]
    fn runs_cover_the_offsets_in_order() {
        let offsets = [3, 4, 5, 9, 0, 1, 1, 2, 7];
        let runs = runs_of(&offsets);
        assert_eq!(runs, [(3, 3), (9, 1), (0, 2), (1, 2), (7, 1)]);
        let expanded: Vec<usize> = runs.iter().flat_map(|&(f, n)| f..f + n).collect();
        assert_eq!(expanded, offsets);
        assert!(runs_of(&[]).is_empty());
    }
}
