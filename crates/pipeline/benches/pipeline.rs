//! The pipeline's latency budget and the whole-frame cost with a learned model, on
//! simulated garments, without sockets:
//!
//! - `per_frame/*`: one frame period of work, measured frame by frame — pushing the
//!   datagrams received during that period (decode, reorder, clock map, Madgwick fusion of
//!   the ~3.3 samples each IMU sends per frame at 100 Hz) and the `poll` at the frame's due
//!   time that builds it (interpolation, calibration check, estimator). criterion reports
//!   the mean; every frame's time also goes into an HDR histogram, printed as p50/p99/max
//!   against the budget (p99 ≤ 1 ms), with the `poll` alone (last datagram in → joint
//!   angles out) beside it.
//! - `replay/*`: a whole 60 s trial (3 s T-pose included) replayed through a fresh pipeline
//!   as fast as it goes, no I/O: frames per second (criterion's "elem/s") and × real time;
//!   `replay/*/batched` with a stateless network answering `REPLAY_BATCH` frames per run,
//!   as the evaluation runs it (the same frames), and `replay/*/batched_N_lanes` with the
//!   network's runs shared with a helper thread per further core, as `mocapd replay` runs
//!   it (`replay_batch(N)` frames per release).
//!
//! ```text
//! cargo bench -p mocap-pipeline --bench pipeline
//! MOCAP_BENCH_MODEL=models/some_e2e.onnx cargo bench -p mocap-pipeline --bench pipeline
//! ```
//!
//! The end-to-end cases run `MOCAP_BENCH_MODEL` if set (a relative path is taken from the
//! workspace root, since cargo runs benches in the package directory; an error if it fits
//! none of the benched skeletons), else the paper-sized fixture `crates/infer/tests/
//! fixtures/paper_e2e.onnx` (1001 → 4 × 128 → 36, metadata for `default_13`); a skeleton
//! the model does not fit is skipped with a printed notice. `MOCAP_BENCH_HYBRID_MODEL` does
//! the same for the hybrid (default `paper_hybrid.onnx`).
//!
//! The printed percentiles cover every frame criterion timed, its warm-up included; the
//! tail (p99.9, max) on a shared machine is mostly preemption by other processes.
//!
//! The trials are simulated once, before anything is timed. A pipeline is warmed up
//! (untimed) through the T-pose until it has calibrated and one more second has passed;
//! when a trial runs out, a fresh pipeline is built and warmed up the same way, untimed.

use std::hint::black_box;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use hdrhistogram::Histogram;
use mocap_kinematics::Skeleton;
use mocap_pipeline::{
    Estimator, EstimatorKind, FRAME_RATE_HZ, FrameOutput, ModelBytes, Pipeline, PipelineSettings,
    REPLAY_BATCH, first_frame_at_or_after, frame_time_ns, learned, replay_batch, replay_lanes,
};
use mocap_sim::motion::CALIBRATION_HOLD_S;
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};

/// Length of every simulated trial, T-pose hold included, s.
const TRIAL_S: f64 = 60.0;
/// Frames a pipeline runs untimed after its calibration, before frames are measured.
const SETTLE_FRAMES: usize = FRAME_RATE_HZ as usize;
/// The issue's per-frame budget, ns.
const BUDGET_NS: u64 = 1_000_000;

/// One pre-simulated trial, cut into frame periods.
struct Trial {
    /// `default_13` or `default_13_2imu`.
    name: &'static str,
    /// The subject's skeleton (what the pipeline runs).
    skeleton: Skeleton,
    /// Every datagram with its hub receive time, in receive order.
    datagrams: Vec<(Vec<u8>, u64)>,
    /// Per frame `k`: the datagrams received after frame `k − 1` fell due, up to and
    /// including frame `k`'s due time; and that due time.
    periods: Vec<(Range<usize>, u64)>,
}

impl Trial {
    fn simulate(name: &'static str, base: Skeleton, settings: &PipelineSettings) -> Self {
        let subject = Subject::generate(3, 1);
        let motion = MotionKind::Arbitrary.build(
            &subject,
            TRIAL_S - CALIBRATION_HOLD_S,
            base.segment_count(),
            7,
        );
        let spec = TrialSpec::new("bench", subject, 7, Looseness::Loose);
        let sim = Simulation::new(spec, &base, motion).expect("valid trial");
        let skeleton = sim.skeleton().clone();
        let mut datagrams: Vec<(Vec<u8>, u64)> = sim
            .filter_map(|event| match event {
                Event::Datagram(d) => Some((d.bytes, d.receive_time_ns)),
                Event::Truth(_) => None,
            })
            .collect();
        datagrams.sort_by_key(|&(_, t)| t);
        let delay_ns = (settings.jitter_delay_ms * 1e6) as u64;
        let due = |frame: u64| frame_time_ns(frame) + delay_ns;
        // The frame whose period a datagram received at `t` belongs to: the first due at or
        // after `t` (a datagram received exactly at a due time is pushed before that poll).
        let frame_of = |t: u64| first_frame_at_or_after(t.saturating_sub(delay_ns));
        let first = frame_of(datagrams[0].1);
        let last = frame_of(datagrams[datagrams.len() - 1].1);
        let mut periods = Vec::new();
        let mut start = 0;
        for frame in first..=last {
            let end = start
                + datagrams[start..]
                    .iter()
                    .take_while(|&&(_, t)| t <= due(frame))
                    .count();
            periods.push((start..end, due(frame)));
            start = end;
        }
        assert_eq!(start, datagrams.len(), "every datagram in a period");
        Self {
            name,
            skeleton,
            datagrams,
            periods,
        }
    }

    /// Push period `index`'s datagrams and poll at its due time.
    fn step(&self, pipeline: &mut Pipeline, index: usize, out: &mut Vec<FrameOutput>) {
        let (range, due) = &self.periods[index];
        for (bytes, receive_ns) in &self.datagrams[range.clone()] {
            pipeline.push_datagram(bytes, *receive_ns, out);
        }
        pipeline.poll(*due, out);
    }
}

/// How to make the estimator of a case.
#[derive(Clone)]
struct EstimatorChoice {
    kind: EstimatorKind,
    model: Option<PathBuf>,
}

impl EstimatorChoice {
    fn baseline() -> Self {
        Self {
            kind: EstimatorKind::Baseline,
            model: None,
        }
    }

    fn build(&self, skeleton: &Skeleton) -> Result<Box<dyn Estimator>, learned::LearnedError> {
        let bytes = self.model.as_deref().map(|path| {
            std::fs::read(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
        });
        let name = self
            .model
            .as_deref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let model = bytes
            .as_deref()
            .map(|bytes| ModelBytes { name: &name, bytes });
        learned::build(self.kind, model, skeleton)
    }

    fn pipeline(&self, trial: &Trial) -> Pipeline {
        let estimator = self
            .build(&trial.skeleton)
            .expect("checked when the case was set up");
        Pipeline::new(
            PipelineSettings::default(),
            trial.skeleton.clone(),
            estimator,
        )
        .expect("default settings")
    }
}

/// The workspace root.
fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The learned model of `kind` for the benches: `env` if set, else the committed fixture.
/// Per trial, whether it fits (skipped with a notice where it does not).
fn learned_choice(
    kind: EstimatorKind,
    env: &str,
    fixture: &str,
    trials: &[Trial],
) -> Vec<Option<EstimatorChoice>> {
    let (model, explicit) = match std::env::var_os(env) {
        Some(path) => (workspace().join(path), true),
        None => (
            workspace()
                .join("crates/infer/tests/fixtures")
                .join(fixture),
            false,
        ),
    };
    let choice = EstimatorChoice {
        kind,
        model: Some(model.clone()),
    };
    let fits: Vec<Option<EstimatorChoice>> = trials
        .iter()
        .map(|trial| match choice.build(&trial.skeleton) {
            Ok(_) => Some(choice.clone()),
            Err(error) => {
                println!("{kind} on {}: skipped, {error}", trial.name);
                None
            }
        })
        .collect();
    assert!(
        !explicit || fits.iter().any(Option::is_some),
        "{env}={} fits none of the benched skeletons",
        model.display()
    );
    fits
}

/// A pipeline over one trial that hands out one measured frame period at a time.
struct FrameDriver<'a> {
    trial: &'a Trial,
    choice: &'a EstimatorChoice,
    pipeline: Pipeline,
    next: usize,
    out: Vec<FrameOutput>,
    /// Frames, datagrams and fused samples inside measured periods.
    frames: u64,
    datagrams: u64,
    samples: u64,
    /// Measured periods that did not emit exactly one frame.
    irregular: u64,
}

impl<'a> FrameDriver<'a> {
    fn new(trial: &'a Trial, choice: &'a EstimatorChoice) -> Self {
        let mut driver = Self {
            trial,
            choice,
            pipeline: choice.pipeline(trial),
            next: 0,
            out: Vec::new(),
            frames: 0,
            datagrams: 0,
            samples: 0,
            irregular: 0,
        };
        driver.restart();
        driver
    }

    /// A fresh pipeline, run untimed through the T-pose until calibrated and settled.
    fn restart(&mut self) {
        self.pipeline = self.choice.pipeline(self.trial);
        self.out.clear();
        let mut settle = None;
        for index in 0..self.trial.periods.len() {
            self.trial.step(&mut self.pipeline, index, &mut self.out);
            self.out.clear();
            if settle.is_none() && self.pipeline.calibration().is_some() {
                settle = Some(index + SETTLE_FRAMES);
            }
            if settle == Some(index) {
                self.next = index + 1;
                return;
            }
        }
        panic!("{}: the pipeline never calibrated", self.trial.name);
    }

    /// One measured frame period: (whole period, the final poll alone).
    fn step(&mut self) -> (Duration, Duration) {
        if self.next == self.trial.periods.len() {
            self.restart();
        }
        let (range, due) = &self.trial.periods[self.next];
        let samples = self.pipeline.counters().samples;
        let start = Instant::now();
        for (bytes, receive_ns) in &self.trial.datagrams[range.clone()] {
            self.pipeline
                .push_datagram(bytes, *receive_ns, &mut self.out);
        }
        let pushed = Instant::now();
        self.pipeline.poll(*due, &mut self.out);
        let end = Instant::now();
        black_box(&self.out);
        self.frames += self.out.len() as u64;
        self.irregular += u64::from(self.out.len() != 1);
        self.datagrams += range.len() as u64;
        self.samples += self.pipeline.counters().samples - samples;
        self.out.clear();
        self.next += 1;
        (end - start, end - pushed)
    }
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds")
}

fn us(ns: f64) -> f64 {
    ns / 1e3
}

fn print_histogram(what: &str, h: &Histogram<u64>) {
    let q = |q: f64| us(h.value_at_quantile(q) as f64);
    println!(
        "  {what}: mean {:.1} µs, p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
        us(h.mean()),
        q(0.5),
        q(0.99),
        q(0.999),
        us(h.max() as f64),
    );
}

fn per_frame(c: &mut Criterion, trials: &[Trial], cases: &[(&str, Vec<Option<EstimatorChoice>>)]) {
    let mut group = c.benchmark_group("per_frame");
    for (estimator, choices) in cases {
        for (trial, choice) in trials.iter().zip(choices) {
            let Some(choice) = choice else { continue };
            let mut driver = FrameDriver::new(trial, choice);
            let mut whole = histogram();
            let mut build = histogram();
            let id = format!("{}/{estimator}", trial.name);
            group.bench_function(&id, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let (period, poll) = driver.step();
                        total += period;
                        whole.saturating_record(period.as_nanos() as u64);
                        build.saturating_record(poll.as_nanos() as u64);
                    }
                    total
                })
            });
            if whole.is_empty() {
                continue; // filtered out on the command line
            }
            let p99 = whole.value_at_quantile(0.99);
            println!(
                "per_frame/{id}: {} frames measured ({} periods without exactly one frame), \
                 {:.2} datagrams and {:.2} samples per IMU per frame",
                driver.frames,
                driver.irregular,
                driver.datagrams as f64 / whole.len() as f64,
                driver.samples as f64 / whole.len() as f64 / trial.skeleton.imu_count() as f64,
            );
            print_histogram("frame period (datagrams + poll)", &whole);
            print_histogram("poll alone (last datagram -> joint angles)", &build);
            println!(
                "  budget p99 <= 1 ms: {} (p99 is {:.1} % of it)",
                if p99 <= BUDGET_NS { "within" } else { "OVER" },
                100.0 * p99 as f64 / BUDGET_NS as f64
            );
        }
    }
    group.finish();
}

fn replay(c: &mut Criterion, trials: &[Trial], cases: &[(&str, Vec<Option<EstimatorChoice>>)]) {
    let mut group = c.benchmark_group("replay");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(10));
    for (estimator, choices) in cases {
        // One frame per run; REPLAY_BATCH per run on this thread, as the evaluation runs
        // it; and shared with a helper thread per further core, as `mocapd replay` runs it.
        let mut batchings = vec![(1, 1), (REPLAY_BATCH, 1)];
        if replay_lanes() > 1 {
            batchings.push((replay_batch(replay_lanes()), replay_lanes()));
        }
        for ((trial, choice), &(batch, lanes)) in trials
            .iter()
            .zip(choices)
            .flat_map(|tc| batchings.iter().map(move |b| (tc, b)))
        {
            let Some(choice) = choice else { continue };
            let mut out = Vec::new();
            let run = |pipeline: &mut Pipeline, out: &mut Vec<FrameOutput>| {
                let mut frames = 0;
                for index in 0..trial.periods.len() {
                    trial.step(pipeline, index, out);
                    frames += out.len() as u64;
                    black_box(&*out);
                    out.clear();
                }
                pipeline.flush(out);
                frames += out.len() as u64;
                black_box(&*out);
                out.clear();
                frames
            };
            let pipeline = |batch| {
                let mut pipeline = choice.pipeline(trial);
                pipeline.batch_estimates(batch, lanes);
                pipeline
            };
            if batch > 1 && pipeline(batch).batch_estimates(batch, lanes) == 1 {
                continue; // nothing batched: the baseline, or a network served a frame at a time
            }
            let frames = run(&mut pipeline(batch), &mut out);
            group.throughput(Throughput::Elements(frames));
            let mut replays = Vec::new();
            let id = match batch {
                1 => format!("{}/{estimator}", trial.name),
                _ if lanes == 1 => format!("{}/{estimator}/batched", trial.name),
                _ => format!("{}/{estimator}/batched_{lanes}_lanes", trial.name),
            };
            group.bench_function(&id, |b| {
                b.iter_custom(|iters| {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        let mut pipeline = pipeline(batch);
                        let start = Instant::now();
                        let emitted = run(&mut pipeline, &mut out);
                        let elapsed = start.elapsed();
                        assert_eq!(emitted, frames, "every replay emits the same frames");
                        total += elapsed;
                        replays.push(elapsed);
                    }
                    total
                })
            });
            if replays.is_empty() {
                continue; // filtered out on the command line
            }
            replays.sort();
            let fps = |d: Duration| frames as f64 / d.as_secs_f64();
            let median = replays[replays.len() / 2];
            println!(
                "replay/{id}: {frames} frames ({:.1} s at 30 fps), {} replays: median {:.1} ms = \
                 {:.0} frames/s = {:.0} x real time (slowest {:.0} x, fastest {:.0} x)",
                frames as f64 / FRAME_RATE_HZ as f64,
                replays.len(),
                median.as_secs_f64() * 1e3,
                fps(median),
                fps(median) / FRAME_RATE_HZ as f64,
                fps(replays[replays.len() - 1]) / FRAME_RATE_HZ as f64,
                fps(replays[0]) / FRAME_RATE_HZ as f64,
            );
        }
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    let settings = PipelineSettings::default();
    let trials = [
        Trial::simulate("default_13", Skeleton::default_13(), &settings),
        Trial::simulate("default_13_2imu", Skeleton::default_13_2imu(), &settings),
    ];
    let baseline = vec![Some(EstimatorChoice::baseline()); trials.len()];
    let e2e = learned_choice(
        EstimatorKind::EndToEnd,
        "MOCAP_BENCH_MODEL",
        "paper_e2e.onnx",
        &trials,
    );
    let hybrid = learned_choice(
        EstimatorKind::Hybrid,
        "MOCAP_BENCH_HYBRID_MODEL",
        "paper_hybrid.onnx",
        &trials,
    );
    let cases = [("baseline", baseline), ("e2e", e2e), ("hybrid", hybrid)];
    per_frame(c, &trials, &cases);
    replay(c, &trials, &cases);
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
