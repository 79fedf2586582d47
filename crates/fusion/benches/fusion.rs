//! Time of one MARG update on real BROAD samples (the committed fixture slice: rest, then
//! fast rotation), in f32 and f64, for the textbook and the robust mode. Criterion's
//! "time" is per update: each iteration is one `Filter::update` call with its timestamp.
//!
//! `marg_batch_per_imu/N`: a `MargBatch` of N textbook f32 filters (IMU `i` reads the
//! slice from row 100·i on), one `update` per iteration; the time reported is the batch
//! update's divided by N, the cost per IMU.
//!
//! `cargo bench -p mocap-fusion --bench fusion`
//!
//! On a machine shared with other builds criterion's samples (milliseconds each) include
//! other processes' time slices; the `update_loop` example's best lap and its callgrind
//! instruction count are the steadier figures; `scripts/fusion-vs-c.sh` runs that example
//! beside x-io Fusion's C update in one run.

use std::fs::File;
use std::hint::black_box;
use std::io::BufReader;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use mocap_fusion::broad::{BroadRow, parse_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, Filter, MargBatch, Real, Sample, Settings};

const SLICE: &str = "broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv";

fn rows() -> Vec<BroadRow> {
    let path = mocap_testdata::fixture(SLICE);
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse_broad(BufReader::new(file)).expect("fixture parses")
}

/// Cycles through the slice, one update per iteration; each lap shifts the timestamps by
/// the slice's length so time keeps increasing.
fn bench_mode<T: Real>(c: &mut Criterion, id: &str, settings: Settings, rows: &[BroadRow]) {
    let samples: Vec<(f64, Sample<T>)> = rows.iter().map(|r| (r.t_s, r.sample())).collect();
    let lap_s = samples[samples.len() - 1].0 - samples[0].0 + (samples[1].0 - samples[0].0);
    c.bench_function(&format!("marg_update/{id}"), |b| {
        b.iter_custom(|iterations| {
            let mut filter = Filter::<T>::new(settings.clone()).expect("valid settings");
            filter
                .update(samples[0].0, &samples[0].1)
                .expect("first sample");
            let (mut index, mut offset_s) = (1, 0.0);
            let start = Instant::now();
            for _ in 0..iterations {
                if index == samples.len() {
                    index = 0;
                    offset_s += lap_s;
                }
                let (t_s, sample) = &samples[index];
                filter
                    .update(black_box(t_s + offset_s), black_box(sample))
                    .expect("valid sample");
                index += 1;
            }
            let elapsed: Duration = start.elapsed();
            black_box(filter.status());
            elapsed
        })
    });
}

/// Per-IMU time of a batch update of `imus` textbook filters.
fn bench_batch(c: &mut Criterion, imus: usize, rows: &[BroadRow]) {
    let lap_s = rows[rows.len() - 1].t_s - rows[0].t_s + (rows[1].t_s - rows[0].t_s);
    // Frame k: IMU i's sample is row k + 100·i (wrapping round a lap later).
    let frames: Vec<(Vec<f64>, Vec<Sample<f32>>)> = (0..rows.len())
        .map(|k| {
            (0..imus)
                .map(|i| {
                    let n = k + 100 * i;
                    let row = &rows[n % rows.len()];
                    (row.t_s + (n / rows.len()) as f64 * lap_s, row.sample())
                })
                .unzip()
        })
        .collect();
    c.bench_function(&format!("marg_batch_per_imu/{imus}"), |b| {
        b.iter_custom(|iterations| {
            let mut batch = MargBatch::new(imus, DEFAULT_MADGWICK_BETA).expect("valid settings");
            batch
                .update(&frames[0].0, &frames[0].1)
                .expect("first frame");
            let mut stamps = vec![0.0; imus];
            let (mut index, mut offset_s) = (1, 0.0);
            let start = Instant::now();
            for _ in 0..iterations {
                if index == frames.len() {
                    index = 0;
                    offset_s += lap_s;
                }
                let (t_s, samples) = &frames[index];
                for (stamp, t_s) in stamps.iter_mut().zip(t_s) {
                    *stamp = t_s + offset_s;
                }
                batch
                    .update(black_box(&stamps), black_box(samples))
                    .expect("valid frame");
                index += 1;
            }
            let elapsed: Duration = start.elapsed();
            black_box(batch.status(0));
            elapsed / imus as u32
        })
    });
}

fn fusion(c: &mut Criterion) {
    let rows = rows();
    let madgwick = Settings::madgwick(DEFAULT_MADGWICK_BETA);
    bench_mode::<f32>(c, "madgwick_f32", madgwick.clone(), &rows);
    bench_mode::<f64>(c, "madgwick_f64", madgwick, &rows);
    bench_mode::<f32>(c, "robust_f32", Settings::robust(), &rows);
    bench_mode::<f64>(c, "robust_f64", Settings::robust(), &rows);
    bench_batch(c, 13, &rows);
    bench_batch(c, 26, &rows);
}

criterion_group!(benches, fusion);
criterion_main!(benches);
