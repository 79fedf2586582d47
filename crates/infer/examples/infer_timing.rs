//! Per-call time of the project's tract runner ([`OnnxModel`], one frame per call) on model
//! files, in the same words as `training/bench_onnxruntime.py` prints onnxruntime's, so
//! `scripts/infer-vs-onnxruntime.sh` can run the two alternately in one run:
//!
//! ```text
//! cargo run --release -p mocap-infer --example infer_timing -- [--calls 20000] MODEL.onnx ...
//! ```
//!
//! Every input the model has is fed (the window; the baseline's joint rotations where the
//! model takes them), after 1000 warm-up calls; each call is timed on its own.

use std::process::ExitCode;
use std::time::Instant;

use mocap_infer::OnnxModel;

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut calls = 20_000usize;
    let mut models = Vec::new();
    while let Some(arg) = args.next() {
        if arg == "--calls" {
            match args.next().map(|n| n.parse()) {
                Some(Ok(n)) if n > 0 => calls = n,
                _ => return usage("--calls takes a positive number"),
            }
        } else {
            models.push(arg);
        }
    }
    if models.is_empty() {
        return usage("no model file");
    }
    println!("tract (mocap-infer OnnxModel), batch 1, {calls} calls");
    for path in &models {
        if let Err(error) = time_model(path, calls) {
            eprintln!("infer_timing: {path}: {error}");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

fn usage(problem: &str) -> ExitCode {
    eprintln!("infer_timing: {problem}; usage: infer_timing [--calls N] MODEL.onnx ...");
    ExitCode::from(2)
}

fn time_model(path: &str, calls: usize) -> Result<(), Box<dyn std::error::Error>> {
    let bytes = std::fs::read(path)?;
    let metadata = OnnxModel::metadata_from_bytes(&bytes)?;
    let (spec, kind) = (metadata.spec, metadata.output_kind);
    let mut model = OnnxModel::from_bytes(&bytes, &spec, kind)?;
    // The pattern the infer bench feeds; identity rotations for the baseline input.
    let features: Vec<f32> = (0..spec.input_len())
        .map(|i| (i as f32 * 0.37).sin())
        .collect();
    let baseline: Vec<f32> = (0..spec.skeleton().joints().len())
        .flat_map(|_| [1.0, 0.0, 0.0, 0.0])
        .collect();
    let baseline = metadata.io.baseline_input.then_some(&baseline[..]);
    for _ in 0..1000 {
        std::hint::black_box(model.run_with(&features, baseline)?.values[0]);
    }
    let mut times_us = Vec::with_capacity(calls);
    for _ in 0..calls {
        let start = Instant::now();
        std::hint::black_box(model.run_with(&features, baseline)?.values[0]);
        times_us.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let mean = times_us.iter().sum::<f64>() / calls as f64;
    times_us.sort_by(f64::total_cmp);
    let at = |q: f64| times_us[((calls - 1) as f64 * q) as usize];
    let name = std::path::Path::new(path)
        .file_name()
        .map_or(path.into(), |n| n.to_string_lossy());
    println!(
        "{name}: mean {mean:.1} µs, median {:.1} µs, p99 {:.1} µs",
        at(0.5),
        at(0.99)
    );
    Ok(())
}
