//! One frame through a plain MLP: give every matrix product on a rank-1 activation back a
//! unit input axis, so that tract fuses its bias and ReLU into the product's kernel.
//!
//! Planned for one frame, tract's declutter drops the batch axis of size 1 after the first
//! layer, and every later layer multiplies a rank-1 activation (`k,nk->n`). Tract lowers
//! such a product with a reshape on either side (adding the kernel's `n` axis and taking it
//! away again), and the bias add and the ReLU cannot fuse across that reshape: each hidden
//! layer of the paper-sized MLP ran as five ops (reshape, pack, product, reshape, bias and
//! ReLU) where its first layer, whose input keeps the unit axis, runs as one product with
//! both fused. Giving the activation back a leading unit axis that the product sums away
//! (`ak,nk->n`, exactly the first layer's form) makes every layer lower the way the first
//! does. The answer is the same: a sum over one term is that term.
//!
//! Runs on the decluttered model, before tract's code generation (`TypedModel::optimize`),
//! which would not restore the axis; declutter itself would drop it again.

use tract_onnx::prelude::*;
use tract_onnx::tract_core::internal::TypedModelPatch;
use tract_onnx::tract_core::ops::change_axes::{AxisOp, InOut};
use tract_onnx::tract_core::ops::einsum::EinSum;

/// Rewrites every two-input product of a rank-1 activation by a constant matrix in
/// `model` (decluttered, not yet optimised); returns how many it rewrote.
pub(crate) fn restore(model: &mut TypedModel) -> TractResult<usize> {
    let mut candidates = Vec::new();
    for id in model.eval_order()? {
        let node = model.node(id);
        let Some(op) = node.op_as::<EinSum>() else {
            continue;
        };
        if node.inputs.len() != 2 || op.q_params.is_some() {
            continue;
        }
        let facts = model.node_input_facts(id)?;
        let activation = (0..2).find(|&slot| {
            let (act, weights) = (facts[slot], facts[1 - slot]);
            act.konst.is_none() && act.rank() == 1 && weights.konst.is_some() && weights.rank() == 2
        });
        if let Some(slot) = activation {
            candidates.push((id, slot));
        }
    }
    for &(id, slot) in &candidates {
        let node = model.node(id);
        let op = node.op_as::<EinSum>().expect("a candidate is a product");
        let mut patch = TypedModelPatch::default();
        let mut taps = patch.taps(model, &node.inputs)?;
        taps[slot] = patch.wire_node(
            format!("{}.unit_row", node.name),
            AxisOp::Add(0),
            &[taps[slot]],
        )?[0];
        let mut product = op.clone();
        let label = op.axes.available_label();
        product.axes = op.axes.clone().with_extra_axis(label, InOut::In(slot), 0)?;
        let output = patch.wire_node(&node.name, product, &taps)?[0];
        patch.shunt_outside(model, id.into(), output)?;
        patch.apply(model)?;
    }
    Ok(candidates.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper-sized MLP (1001 → 4 × 128 → 36) planned for one frame, decluttered, with
    /// its rank-1 products given back the unit axis or not; then optimised.
    fn paper_mlp(restored: bool) -> (TypedModel, usize) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/paper_e2e.onnx");
        let mut model = tract_onnx::onnx()
            .with_ignore_value_info(true)
            .model_for_path(path)
            .unwrap()
            .with_input_fact(0, f32::fact([1, 1001]).into())
            .unwrap()
            .into_typed()
            .unwrap()
            .into_decluttered()
            .unwrap();
        let rewritten = if restored {
            restore(&mut model).unwrap()
        } else {
            0
        };
        model.optimize().unwrap();
        (model, rewritten)
    }

    fn op_names(model: &TypedModel) -> Vec<String> {
        model
            .nodes()
            .iter()
            .map(|n| n.op.name().to_string())
            .collect()
    }

    #[test]
    fn every_layer_fuses_its_bias_and_relu_and_answers_the_same() {
        let (stock, _) = paper_mlp(false);
        let (restored, rewritten) = paper_mlp(true);
        // The three hidden layers and the output layer take a rank-1 activation.
        assert_eq!(rewritten, 4);
        let count =
            |model: &TypedModel, op: &str| op_names(model).iter().filter(|n| *n == op).count();
        // Stock: layers 2-4 add their bias and ReLU in an op of their own, after a reshape.
        assert_eq!(
            count(&stock, "OptBinChain(Add+Max)"),
            3,
            "{:?}",
            op_names(&stock)
        );
        assert_eq!(
            count(&restored, "OptBinChain(Add+Max)"),
            0,
            "{:?}",
            op_names(&restored)
        );
        // One reshape left per rewritten layer (its unit axis), where stock has two per hidden
        // layer and one before the output layer.
        assert_eq!(count(&stock, "IntoShape"), 7, "{:?}", op_names(&stock));
        assert_eq!(
            count(&restored, "IntoShape"),
            4,
            "{:?}",
            op_names(&restored)
        );
        assert_eq!(count(&restored, "OptMatMul"), 5);

        let input: Vec<f32> = (0..1001).map(|i| (i as f32 * 0.37).sin() * 3.0).collect();
        let input = tract_ndarray::Array2::from_shape_vec((1, 1001), input).unwrap();
        let answer = |model: TypedModel| -> Vec<f32> {
            let plan = model.into_runnable().unwrap();
            let out = plan
                .run(tvec!(Tensor::from(input.clone()).into_tvalue()))
                .unwrap();
            out[0]
                .try_as_plain_ram()
                .unwrap()
                .as_slice::<f32>()
                .unwrap()
                .to_vec()
        };
        let (a, b) = (answer(stock), answer(restored));
        assert_eq!(a.len(), 36);
        // The same sums in the same order: the same bits.
        assert_eq!(a, b);
    }
}
