//! Time of one MARG update on real BROAD samples (the committed fixture slice), in f32 and
//! f64, for the textbook and the robust mode.
//!
//! `cargo bench -p mocap-fusion --bench fusion`

use std::fs::File;
use std::hint::black_box;
use std::io::BufReader;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use mocap_fusion::broad::{BroadRow, parse_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, Filter, Real, Sample, Settings};

const SLICE: &str = "broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv";

fn rows() -> Vec<BroadRow> {
    let path = mocap_testdata::fixture(SLICE);
    let file = File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse_broad(BufReader::new(file)).expect("fixture parses")
}

/// Runs one update per sample over the whole slice, so the figure is per real sample
/// (rest and fast motion alike), timestamps included.
fn bench_mode<T: Real>(c: &mut Criterion, id: &str, settings: Settings, rows: &[BroadRow]) {
    let samples: Vec<(f64, Sample<T>)> = rows.iter().map(|r| (r.t_s, r.sample())).collect();
    let mut warm = Filter::<T>::new(settings).expect("valid settings");
    warm.update(samples[0].0, &samples[0].1)
        .expect("first sample");
    let mut group = c.benchmark_group("marg_update");
    group.throughput(Throughput::Elements(samples.len() as u64 - 1));
    group.bench_function(id, |b| {
        b.iter_batched_ref(
            || warm.clone(),
            |filter| {
                for (t_s, sample) in &samples[1..] {
                    filter
                        .update(black_box(*t_s), black_box(sample))
                        .expect("valid sample");
                }
            },
            BatchSize::SmallInput,
        )
    });
    group.finish();
}

fn fusion(c: &mut Criterion) {
    let rows = rows();
    let madgwick = Settings::madgwick(DEFAULT_MADGWICK_BETA);
    bench_mode::<f32>(c, "madgwick_f32", madgwick.clone(), &rows);
    bench_mode::<f64>(c, "madgwick_f64", madgwick, &rows);
    bench_mode::<f32>(c, "robust_f32", Settings::robust(), &rows);
    bench_mode::<f64>(c, "robust_f64", Settings::robust(), &rows);
}

criterion_group!(benches, fusion);
criterion_main!(benches);
