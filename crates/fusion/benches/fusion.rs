//! Time of one MARG update on real BROAD samples (the committed fixture slice: rest, then
//! fast rotation), in f32 and f64, for the textbook and the robust mode. Criterion's
//! "time" is per update: each iteration is one `Filter::update` call with its timestamp.
//!
//! `cargo bench -p mocap-fusion --bench fusion`

use std::fs::File;
use std::hint::black_box;
use std::io::BufReader;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use mocap_fusion::broad::{BroadRow, parse_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, Filter, Real, Sample, Settings};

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
