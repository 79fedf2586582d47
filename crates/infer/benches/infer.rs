//! Per-frame cost of the learned estimators' model side, on paper-sized networks
//! (1001 → 4 × 128 → 36 joints / 39 displacements, `tests/fixtures/paper_*.onnx`):
//! feature assembly (readings → frame → window), inference alone, and both together.
//!
//! `batched/*`: the shipped models (`models/*_default_13.onnx`) run one frame per call and
//! a batch of frames per call, as replay runs them (throughput in frames).
//!
//! `cargo bench -p mocap-infer --bench infer`. Compare with onnxruntime on the same
//! files: `.venv/bin/python -m training.bench_onnxruntime`, or both alternating in one run:
//! `scripts/infer-vs-onnxruntime.sh`.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mocap_infer::{ContextWindow, FeatureSpec, ImuReading, OnnxModel, OutputKind};
use nalgebra::{UnitQuaternion, Vector3};

fn model(kind: OutputKind) -> OnnxModel {
    let file = match kind {
        OutputKind::Joints => "paper_e2e.onnx",
        OutputKind::Displacement => "paper_hybrid.onnx",
    };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(file);
    OnnxModel::load(path, &FeatureSpec::paper_default(), kind).unwrap()
}

/// Readings that change every frame, as a moving garment's do.
fn readings(frame: usize, imus: &mut [ImuReading]) {
    for (i, imu) in imus.iter_mut().enumerate() {
        let phase = 0.03 * frame as f64 + i as f64;
        imu.acc_mps2 = Vector3::new(phase.sin(), phase.cos(), 9.8);
        imu.gyr_radps = Vector3::new(0.1 * phase.cos(), 0.2, -0.1);
        imu.q_earth_sensor = UnitQuaternion::from_euler_angles(0.1, 0.2, phase);
    }
}

fn benches(c: &mut Criterion) {
    let spec = FeatureSpec::paper_default();
    let mut imus = vec![ImuReading::default(); spec.imu_count()];
    let ir = vec![Some(12.0); spec.skeleton().segments().len()];
    let mut window = ContextWindow::for_spec(&spec);
    readings(0, &mut imus);
    window.push_readings(&spec, &imus, &ir).unwrap();

    c.bench_function("assemble_frame_1001", |b| {
        b.iter(|| {
            window.push_readings(&spec, black_box(&imus), &ir).unwrap();
            black_box(window.input());
        })
    });
    for kind in [OutputKind::Joints, OutputKind::Displacement] {
        let mut model = model(kind);
        let name = kind.as_str();
        c.bench_function(&format!("run_{name}_1001x4x128"), |b| {
            b.iter(|| black_box(model.run(black_box(window.input().unwrap())).unwrap()[0]))
        });
        let mut frame = 0;
        c.bench_function(&format!("frame_{name}_assemble_and_run"), |b| {
            b.iter(|| {
                frame += 1;
                readings(frame, &mut imus);
                window.push_readings(&spec, &imus, &ir).unwrap();
                black_box(model.run(window.input().unwrap()).unwrap()[0])
            })
        });
        report_p99(name, &spec, &mut model, &mut window, &mut imus, &ir);
    }
    batched(c);
}

/// The shipped models, one frame per run against a batch per run.
fn batched(c: &mut Criterion) {
    let mut group = c.benchmark_group("batched");
    for file in ["e2e_default_13.onnx", "hybrid_default_13_loose.onnx"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../models")
            .join(file);
        let bytes = std::fs::read(&path).unwrap();
        let metadata = OnnxModel::metadata_from_bytes(&bytes).unwrap();
        let (spec, kind) = (metadata.spec, metadata.output_kind);
        let joints = spec.skeleton().joints().len();
        for batch in [1, 16, 64] {
            let mut model = OnnxModel::from_bytes_batched(&bytes, &spec, kind, batch).unwrap();
            let features: Vec<f32> = (0..batch * spec.input_len())
                .map(|i| (i as f32 * 0.37).sin())
                .collect();
            let baseline: Vec<f32> = (0..batch * joints)
                .flat_map(|_| [1.0, 0.0, 0.0, 0.0])
                .collect();
            let baseline = metadata.io.baseline_input.then_some(&baseline[..]);
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_function(format!("{file}/{batch}"), |b| {
                b.iter(|| black_box(model.run_with(&features, baseline).unwrap().values[0]))
            });
        }
    }
    group.finish();
}

/// criterion reports means and medians; the per-frame budget is about the tail.
fn report_p99(
    name: &str,
    spec: &FeatureSpec,
    model: &mut OnnxModel,
    window: &mut ContextWindow,
    imus: &mut [ImuReading],
    ir: &[Option<f64>],
) {
    let mut times: Vec<Duration> = (0..20_000)
        .map(|frame| {
            readings(frame, imus);
            let start = Instant::now();
            window.push_readings(spec, imus, ir).unwrap();
            black_box(model.run(window.input().unwrap()).unwrap()[0]);
            start.elapsed()
        })
        .collect();
    times.sort();
    let at = |q: f64| times[((times.len() - 1) as f64 * q) as usize].as_secs_f64() * 1e6;
    println!(
        "frame_{name}_assemble_and_run over {} frames: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        times.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    );
}

criterion_group!(infer, benches);
criterion_main!(infer);
