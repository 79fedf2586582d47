//! Simulation speed: whole trials (motion set-up, garment, IMU and network models, datagram
//! encoding, ground truth), reported by criterion as throughput in simulated seconds per
//! wall-clock second ("elem/s"), on one core.
//!
//! ```text
//! cargo bench -p mocap-sim --bench simulate
//! ```

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mocap_kinematics::Skeleton;
use mocap_sim::motion::CALIBRATION_HOLD_S;
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};

/// Seconds of movement after the calibration hold; with it, a 10 s trial.
const MOVEMENT_S: f64 = 7.0;

/// Run one whole trial and return the datagram bytes and truth frames it produced.
fn trial(skeleton: &Skeleton, kind: MotionKind, seed: u64) -> (usize, usize) {
    let subject = Subject::generate(4, 1);
    let motion = kind.build(&subject, MOVEMENT_S, skeleton.segment_count(), seed);
    let spec = TrialSpec::new("bench", subject, seed, Looseness::Loose);
    let sim = Simulation::new(spec, skeleton, motion).expect("valid trial");
    let (mut bytes, mut frames) = (0, 0);
    for event in sim {
        match event {
            Event::Datagram(d) => bytes += d.bytes.len(),
            Event::Truth(_) => frames += 1,
        }
    }
    (bytes, frames)
}

fn simulate(c: &mut Criterion) {
    let mut group = c.benchmark_group("simulate");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(12));
    // Throughput in simulated seconds: criterion's "elem/s" is then simulated s per wall s.
    group.throughput(Throughput::Elements(
        (CALIBRATION_HOLD_S + MOVEMENT_S) as u64,
    ));
    for (name, skeleton) in [
        ("13 segments, 1 IMU each", Skeleton::default_13()),
        ("13 segments, 2 IMUs each", Skeleton::default_13_2imu()),
    ] {
        for kind in [MotionKind::Boxing, MotionKind::Walking] {
            let mut seed = 0;
            group.bench_function(format!("{name}, {kind}"), |b| {
                b.iter(|| {
                    seed += 1;
                    black_box(trial(&skeleton, kind, seed))
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, simulate);
criterion_main!(benches);
