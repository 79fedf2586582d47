//! Per-call time of the project's tract runner ([`OnnxModel`], one frame per call) on model
//! files, in the same words as `training/bench_onnxruntime.py` prints onnxruntime's, so
//! `scripts/infer-vs-onnxruntime.sh` can run the two alternately in one run:
//!
//! ```text
//! cargo run --release -p mocap-infer --example infer_timing -- [--calls 20000] [--roofline] MODEL.onnx ...
//! ```
//!
//! Every input the model has is fed (the window; the baseline's joint rotations where the
//! model takes them), after 1000 warm-up calls; each call is timed on its own.
//!
//! `--roofline` also prints how far the call is from this core's limit: the plan's matrix
//! products ([`OnnxModel::planned_products`]: kernel, shape, multiply-adds with the
//! kernel's tile padding), the time they would take at the core's peak FMA rate for the
//! kernels' width, and the time to read the weights once at the rate the core reads that
//! many bytes over and over (both measured here, on x86-64 with AVX2 and FMA), against the
//! measured median.

use std::process::ExitCode;
use std::time::Instant;

use mocap_infer::{OnnxModel, PlannedProduct};

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let mut calls = 20_000usize;
    let mut models = Vec::new();
    let mut roofline = false;
    while let Some(arg) = args.next() {
        if arg == "--roofline" {
            roofline = true;
        } else if arg == "--calls" {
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
        if let Err(error) = time_model(path, calls, roofline) {
            eprintln!("infer_timing: {path}: {error}");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

fn usage(problem: &str) -> ExitCode {
    eprintln!(
        "infer_timing: {problem}; usage: infer_timing [--calls N] [--roofline] MODEL.onnx ..."
    );
    ExitCode::from(2)
}

fn time_model(path: &str, calls: usize, roofline: bool) -> Result<(), Box<dyn std::error::Error>> {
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
    if roofline {
        print_roofline(&model.planned_products(), at(0.5));
    }
    Ok(())
}

/// The plan's products and the two floors of a call under them, beside the measured median.
fn print_roofline(products: &[PlannedProduct], median_us: f64) {
    for p in products {
        println!(
            "  {} {}x{}x{}: {} multiply-adds, {} in whole {}x{} tiles",
            p.kernel,
            p.m,
            p.k,
            p.n,
            p.macs(),
            p.tile_macs(),
            p.mr,
            p.nr
        );
    }
    if products.is_empty() {
        println!("  no matrix product in the plan: no roofline");
        return;
    }
    let macs: usize = products.iter().map(PlannedProduct::macs).sum();
    let tile_macs: usize = products.iter().map(PlannedProduct::tile_macs).sum();
    let weight_bytes: usize = products.iter().map(PlannedProduct::weight_bytes).sum();
    // The kernels' width: tract names its 512-bit ones avx512_*.
    let wide = products.iter().any(|p| p.kernel.starts_with("avx512"));
    let (Some(peak), Some(read)) = (peak::fma_rate(wide), peak::read_rate(weight_bytes)) else {
        println!("  no roofline on this CPU (it needs x86-64 with AVX2 and FMA)");
        return;
    };
    let compute_us = tile_macs as f64 / peak / 1e3;
    let read_us = weight_bytes as f64 / read / 1e3;
    println!(
        "  {macs} multiply-adds ({tile_macs} in tiles) at {peak:.1} per ns ({}-bit FMA peak): \
         {compute_us:.1} µs; {weight_bytes} bytes of weights at {read:.1} bytes per ns: \
         {read_us:.1} µs; the median is {:.2} × the larger",
        if wide { 512 } else { 256 },
        median_us / compute_us.max(read_us)
    );
}

#[cfg(target_arch = "x86_64")]
mod peak {
    //! This core's limits, measured: FMA throughput and repeated-read bandwidth.
    use std::arch::x86_64::*;
    use std::time::Instant;

    /// Independent FMA chains: enough to cover the FMA latency on every port.
    const CHAINS: usize = 12;
    /// The loops run for 0.05–0.5 s; the best of three is taken (the clock ramps up).
    const ROUNDS: usize = 20_000_000;

    /// Multiply-adds per ns of `CHAINS` independent chains of 256-bit FMAs (512-bit with
    /// `wide`), `None` without the instructions.
    pub fn fma_rate(wide: bool) -> Option<f64> {
        let lanes = if wide { 16 } else { 8 };
        let run = || -> Option<f64> {
            let start = Instant::now();
            let total = if wide && is_x86_feature_detected!("avx512f") {
                // SAFETY: the instructions were detected just above.
                unsafe { chains512(std::hint::black_box(ROUNDS)) }
            } else if !wide && is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                // SAFETY: as above.
                unsafe { chains256(std::hint::black_box(ROUNDS)) }
            } else {
                return None;
            };
            std::hint::black_box(total);
            Some((ROUNDS * CHAINS * lanes) as f64 / start.elapsed().as_nanos() as f64)
        };
        (0..3).filter_map(|_| run()).reduce(f64::max)
    }

    #[target_feature(enable = "avx2,fma")]
    fn chains256(rounds: usize) -> f32 {
        // Values the compiler cannot see (1 would be a fixed point of the chain).
        let (x, y) = (_mm256_set1_ps(0.999), _mm256_set1_ps(0.001));
        let mut acc = [_mm256_set1_ps(std::hint::black_box(2.0)); CHAINS];
        for _ in 0..rounds {
            for a in &mut acc {
                *a = _mm256_fmadd_ps(*a, x, y);
            }
        }
        // Every lane is summed, so none of the work can be left out. SAFETY: a __m256 is
        // eight f32.
        acc.iter()
            .flat_map(|a| unsafe { std::mem::transmute::<__m256, [f32; 8]>(*a) })
            .sum()
    }

    #[target_feature(enable = "avx512f")]
    fn chains512(rounds: usize) -> f32 {
        let (x, y) = (_mm512_set1_ps(0.999), _mm512_set1_ps(0.001));
        let mut acc = [_mm512_set1_ps(std::hint::black_box(2.0)); CHAINS];
        for _ in 0..rounds {
            for a in &mut acc {
                *a = _mm512_fmadd_ps(*a, x, y);
            }
        }
        acc.iter().map(|a| _mm512_reduce_add_ps(*a)).sum()
    }

    /// Bytes per ns at which this core reads `bytes` bytes over and over (from whichever
    /// cache holds them), with 256-bit loads; `None` without AVX2.
    pub fn read_rate(bytes: usize) -> Option<f64> {
        if !is_x86_feature_detected!("avx2") || bytes == 0 {
            return None;
        }
        // Whole blocks of eight 256-bit loads; about 1 GB read per measurement.
        let buffer = vec![1.0f32; bytes.div_ceil(256) * 64];
        let passes = ((1usize << 30) / (4 * buffer.len())).max(1);
        let run = || {
            let start = Instant::now();
            // SAFETY: AVX2 was detected above.
            std::hint::black_box(unsafe { sum256(&buffer, passes) });
            (passes * 4 * buffer.len()) as f64 / start.elapsed().as_nanos() as f64
        };
        (0..3).map(|_| run()).reduce(f64::max)
    }

    #[target_feature(enable = "avx2")]
    fn sum256(buffer: &[f32], passes: usize) -> f32 {
        let mut acc = [_mm256_setzero_ps(); 8];
        for _ in 0..passes {
            for block in buffer.chunks_exact(64) {
                for (lane, a) in acc.iter_mut().enumerate() {
                    // SAFETY: lane * 8 + 8 <= 64 = block.len().
                    let v = unsafe { _mm256_loadu_ps(block.as_ptr().add(lane * 8)) };
                    *a = _mm256_add_ps(*a, v);
                }
            }
        }
        // Every lane is summed, so none of the work can be left out. SAFETY: a __m256 is
        // eight f32.
        acc.iter()
            .flat_map(|a| unsafe { std::mem::transmute::<__m256, [f32; 8]>(*a) })
            .sum()
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod peak {
    pub fn fma_rate(_wide: bool) -> Option<f64> {
        None
    }

    pub fn read_rate(_bytes: usize) -> Option<f64> {
        None
    }
}
