//! Reduced precision in tract, measured: per-call time and the largest change of the
//! first output against the `f32` plan of the same inputs, for
//! - the model file as it is (`f32`),
//! - tract's own `f32_to_f16` transform of it (weights and activations in f16),
//! - its weights stored in f16 and the activations kept in f32 (each matrix product's
//!   constant operand swapped for its f16 copy before optimisation, so tract picks its
//!   f16-weights, f32-activations kernels, which widen each panel as they load it): half
//!   the bytes read per call, f32 arithmetic,
//! - any further files given, fed the same inputs; for example an int8 file made with
//!   onnxruntime's dynamic quantisation (`.venv/bin/python -c "from onnxruntime.quantization
//!   import quantize_dynamic as q, QuantType as t; q('models/e2e_default_13.onnx',
//!   'e2e_int8.onnx', weight_type=t.QInt8)"`).
//!
//! Measured on the project's 2-core machine (README, "Figures"): the f16 plan is
//! about 2.2 × slower than f32 (x86-64 without AVX-512 FP16 has no f16 arithmetic, so
//! every element-wise step converts), the int8 file about 40 × slower in tract (its batched
//! `MatMulInteger` takes no optimised kernel) and its outputs are off by up to a radian.
//! f16 weights pay at most where a call is bound by reading its weights: even to 11 % faster
//! on the paper-sized MLP (one frame, 730 KB of f32 weights; two runs), 3–8 % slower on the
//! shipped local networks (12–13 rows per frame through 310 KB: bound by arithmetic, not
//! bytes), outputs within 0.05–0.09°.
//!
//! ```text
//! cargo run --release -p mocap-infer --example precision -- MODEL.onnx [OTHER.onnx ...]
//! ```
//!
//! One frame per call: the window a sine pattern, every other input 0.5; plans are tract's
//! stock ones (without the runner's prepared gather, `src/gather.rs`), so the times are
//! relative to each other. The change is in the output's own unit (the shipped models:
//! radians of joint rotation), printed also in degrees. The inputs are a pattern, not a
//! recording, so the change is indicative; a precision worth shipping would then be scored
//! by `mocapd eval`.

use std::process::ExitCode;
use std::time::Instant;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::ops::einsum::EinSum;
use tract_onnx::tract_core::ops::konst::Const;
use tract_onnx::tract_hir::infer::GenericFactoid;

const CALLS: usize = 5000;

fn main() -> ExitCode {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        eprintln!("precision: usage: precision MODEL.onnx [OTHER.onnx ...]");
        return ExitCode::from(2);
    }
    match run(&files) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("precision: {error:#}");
            ExitCode::from(2)
        }
    }
}

fn run(files: &[String]) -> TractResult<()> {
    let mut variants = vec![
        (
            format!("{} f32", files[0]),
            plan(&files[0], Precision::Single)?,
        ),
        (
            format!("{} f32_to_f16", files[0]),
            plan(&files[0], Precision::Half)?,
        ),
        (
            format!("{} f16 weights", files[0]),
            plan(&files[0], Precision::HalfWeights)?,
        ),
    ];
    for other in &files[1..] {
        variants.push((other.clone(), plan(other, Precision::Single)?));
    }
    let mut reference: Option<Vec<f32>> = None;
    for (name, state) in &mut variants {
        let inputs = inputs(state)?;
        let output = first_output(&state.run(inputs.clone())?)?;
        for _ in 0..200 {
            state.run(inputs.clone())?;
        }
        let mut times_us: Vec<f64> = (0..CALLS)
            .map(|_| {
                let start = Instant::now();
                std::hint::black_box(state.run(inputs.clone())).map(|_| start.elapsed())
            })
            .map(|elapsed| elapsed.map(|e| e.as_secs_f64() * 1e6))
            .collect::<TractResult<_>>()?;
        times_us.sort_by(f64::total_cmp);
        let change = match &reference {
            None => {
                reference = Some(output);
                "(reference)".to_owned()
            }
            Some(reference) => {
                let max = reference
                    .iter()
                    .zip(&output)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                format!("max |Δ| {max:.2e} ({:.3}° if radians)", max.to_degrees())
            }
        };
        println!(
            "{name}: median {:.1} µs per call, {change}",
            times_us[CALLS / 2]
        );
    }
    Ok(())
}

/// How a plan stores its numbers.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Precision {
    /// As the file is.
    Single,
    /// tract's `f32_to_f16`: weights and activations in f16.
    Half,
    /// f16 weights, f32 activations and arithmetic.
    HalfWeights,
}

fn plan(path: &str, precision: Precision) -> TractResult<TypedSimpleState> {
    let mut model = tract_onnx::onnx()
        .with_ignore_value_info(true)
        .model_for_path(path)?;
    for index in 0..model.inputs.len() {
        let len = match model.input_fact(index)?.shape.dims().last() {
            Some(GenericFactoid::Only(len)) => len.to_i64()? as usize,
            _ => {
                return Err(TractError::msg(format!(
                    "{path}: input {index} has no fixed length"
                )));
            }
        };
        model = model.with_input_fact(index, f32::fact([1, len]).into())?;
    }
    let mut typed = model.into_typed()?.into_decluttered()?;
    match precision {
        Precision::Single => {}
        Precision::Half => {
            tract_onnx::tract_core::transform::get_transform("f32_to_f16")?
                .ok_or_else(|| TractError::msg("tract has no f32_to_f16 transform"))?
                .transform(&mut typed)?;
        }
        Precision::HalfWeights => half_weights(&mut typed)?,
    }
    typed.into_optimized()?.into_runnable()?.spawn()
}

/// Swaps every matrix product's constant `f32` matrix for its f16 copy; the product keeps
/// computing in f32 (its `operating_dt`), so tract packs the weights as f16 panels.
fn half_weights(model: &mut TypedModel) -> TractResult<()> {
    let products: Vec<usize> = model
        .nodes()
        .iter()
        .filter(|node| node.op_is::<EinSum>())
        .map(|node| node.id)
        .collect();
    let mut swapped = 0;
    for id in products {
        let node = model.node(id);
        let weights = node.inputs.iter().enumerate().find_map(|(slot, outlet)| {
            let konst = model.node(outlet.node).op_as::<Const>()?;
            let value = konst.val();
            (value.datum_type() == f32::datum_type() && value.rank() == 2)
                .then(|| (slot, value.clone()))
        });
        let Some((slot, value)) = weights else {
            continue;
        };
        let mut patch = TypedModelPatch::default();
        let half = patch.add_const(
            format!("{}.f16_weights", node.name),
            value.cast_to::<f16>()?.into_owned(),
        )?;
        let mut taps = patch.taps(model, &node.inputs)?;
        taps[slot] = half;
        let product = patch.wire_node(&node.name, node.op.clone(), &taps)?[0];
        patch.shunt_outside(model, id.into(), product)?;
        patch.apply(model)?;
        swapped += 1;
    }
    if swapped == 0 {
        return Err(TractError::msg(
            "no matrix product with constant f32 weights",
        ));
    }
    Ok(())
}

/// The first input (the window) a sine pattern, the others 0.5, in each input's type.
fn inputs(state: &TypedSimpleState) -> TractResult<TVec<TValue>> {
    let model = state.model();
    model
        .input_outlets()?
        .iter()
        .enumerate()
        .map(|(index, outlet)| {
            let fact = model.outlet_fact(*outlet)?;
            let len = fact
                .shape
                .as_concrete()
                .ok_or_else(|| TractError::msg(format!("input {index} has no concrete shape")))?[1];
            let values: Vec<f32> = (0..len)
                .map(|k| {
                    if index == 0 {
                        (k as f32 * 0.37).sin()
                    } else {
                        0.5
                    }
                })
                .collect();
            let tensor = tensor1(&values).into_shape(&[1, len])?;
            Ok(tensor
                .cast_to_dt(fact.datum_type)?
                .into_owned()
                .into_tvalue())
        })
        .collect()
}

fn first_output(outputs: &TVec<TValue>) -> TractResult<Vec<f32>> {
    let tensor = outputs[0].cast_to::<f32>()?.into_owned();
    Ok(tensor.try_as_plain_ram()?.as_slice::<f32>()?.to_vec())
}
