//! A faster plan for the exported networks' feature selection. The local networks pick
//! each joint's inputs from the window with one `Gather` over constant indices (2520 of
//! them for the shipped models). tract's `Gather` converts its index tensor to offsets on
//! every run (through an ndarray iterator into a growing small vector), which took a fifth
//! of a shipped end-to-end call; the copy itself is cheap. [`prepare`] swaps each such
//! node of an optimised plan for [`PreparedGather`], which resolved the same offsets once
//! and copies the same values in the same order: the outputs are unchanged to the bit
//! (a test runs every committed model both ways).

use std::sync::Arc;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::*;
use tract_onnx::tract_core::ops::array::Gather;
use tract_onnx::tract_core::ops::konst::Const;

/// `Gather` of a plain `f32` tensor along `axis` by constant indices, resolved to
/// non-negative offsets when the plan was made. Its second input (the indices' constant)
/// is kept so the graph is unchanged around it, and not read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct PreparedGather {
    axis: usize,
    /// The data's length along `axis` the offsets were resolved for.
    axis_len: usize,
    offsets: Arc<Vec<usize>>,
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
        output_shape.push(self.offsets.len());
        output_shape.extend(shape[self.axis + 1..].iter().copied());
        let plain = data.try_as_plain_ram()?;
        let input = plain.as_slice::<f32>()?;
        let mut values = Vec::with_capacity(outer * self.offsets.len() * inner);
        for block in input.chunks_exact(axis_len * inner).take(outer) {
            if inner == 1 {
                // One value per index (the window's features): no slice copy per value.
                values.extend(self.offsets.iter().map(|&offset| block[offset]));
            } else {
                for &offset in self.offsets.iter() {
                    values.extend_from_slice(&block[offset * inner..][..inner]);
                }
            }
        }
        Ok(tvec!(
            tract_ndarray::ArrayD::from_shape_vec(&*output_shape, values)?.into_tvalue()
        ))
    }

    op_out_of_plan!();
}

impl TypedOp for PreparedGather {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        let shape = &inputs[0].shape;
        let mut dims: TVec<TDim> = shape.iter().take(self.axis).cloned().collect();
        dims.push(self.offsets.len().into());
        dims.extend(shape.iter().skip(self.axis + 1).cloned());
        Ok(tvec!(f32::fact(dims)))
    }
}

/// Replaces every `Gather` of a plain, non-empty `f32` tensor by constant in-range indices
/// in `model` (an optimised plan, whose shapes are concrete) with a [`PreparedGather`];
/// any other gather is left to tract.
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
            offsets: Arc::new(offsets),
        });
    }
}
