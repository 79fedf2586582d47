//! Reduced precision in tract, measured: per-call time and the largest change of the
//! first output against the `f32` plan of the same inputs, for
//! - the model file as it is (`f32`),
//! - tract's own `f32_to_f16` transform of it (weights and activations in f16),
//! - any further files given, fed the same inputs; for example an int8 file made with
//!   onnxruntime's dynamic quantisation (`.venv/bin/python -c "from onnxruntime.quantization
//!   import quantize_dynamic as q, QuantType as t; q('models/e2e_default_13.onnx',
//!   'e2e_int8.onnx', weight_type=t.QInt8)"`).
//!
//! Measured on the project's 2-core machine (README, "Figures"): the f16 plan is
//! about 2.2 × slower than f32 (x86-64 without AVX-512 FP16 has no f16 arithmetic, so
//! every element-wise step converts), the int8 file about 40 × slower in tract (its batched
//! `MatMulInteger` takes no optimised kernel) and its outputs are off by up to a radian.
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
        (format!("{} f32", files[0]), plan(&files[0], false)?),
        (format!("{} f32_to_f16", files[0]), plan(&files[0], true)?),
    ];
    for other in &files[1..] {
        variants.push((other.clone(), plan(other, false)?));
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

fn plan(path: &str, half: bool) -> TractResult<TypedSimpleState> {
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
    if half {
        tract_onnx::tract_core::transform::get_transform("f32_to_f16")?
            .ok_or_else(|| TractError::msg("tract has no f32_to_f16 transform"))?
            .transform(&mut typed)?;
    }
    typed.into_optimized()?.into_runnable()?.spawn()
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
