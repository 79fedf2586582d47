//! What the report shows, computed: which benchmark and model each row uses (or why it is
//! not run), every benchmark scored with its estimators, the trial of Fig. 8 and the
//! speed bins of Fig. 9. The renderers ([`super::markdown`], [`super::plots`]) only format
//! what is here.

use std::sync::atomic::AtomicBool;

use mocap_infer::Split;

use super::models::{ModelCatalog, ModelFile};
use super::moments::AbsErrorMoments;
use super::score::{EstimatorRun, ScoreOptions, TrialScores, score_benchmark};
use super::trials::{Benchmark, garment_label};
use super::{ReportError, ReportOptions};
use crate::evaluate::Evaluation;
use mocap_pipeline::EstimatorKind;

/// The joint of Fig. 8.
pub const PROFILE_JOINT: &str = "right_shoulder";
/// The motion Fig. 8's trial is taken from when the test split has one.
pub const PROFILE_MOTION: &str = "upper-arm-lifts";
/// At most this many speed bins per split in Fig. 9.
pub const SPEED_BINS: usize = 5;

/// The rows of the preset table, besides one per extra benchmark's garment: (preset, IMUs
/// per segment, IR). The main benchmark's garment with IR on comes first (Table I).
pub const STANDARD_ROWS: [(&str, u8, bool); 6] = [
    ("loose", 1, true),
    ("loose", 1, false),
    ("loose", 2, true),
    ("loose", 2, false),
    ("tight", 1, true),
    ("extreme", 1, true),
];

/// One benchmark, its estimator runs and every trial's scores (trial order).
#[derive(Debug, Clone)]
pub struct BenchResults {
    /// The benchmark.
    pub bench: Benchmark,
    /// The estimators scored on it.
    pub runs: Vec<EstimatorRun>,
    /// Per trial, in the benchmark's trial order.
    pub trials: Vec<TrialScores>,
}

/// Errors of one run pooled over some trials.
#[derive(Debug, Clone)]
pub struct Pooled {
    /// MAE, RMSE and counts.
    pub evaluation: Evaluation,
    /// Per-joint mean and spread of the absolute error.
    pub moments: AbsErrorMoments,
    /// Trials pooled.
    pub trials: usize,
}

impl BenchResults {
    /// Run `run` pooled over the trials at `indices`, in that order.
    pub fn pooled_over(&self, run: usize, indices: &[usize]) -> Pooled {
        let joints = self.bench.skeleton.joint_count();
        let mut evaluation = Evaluation::for_skeleton(&self.bench.skeleton);
        let mut moments = AbsErrorMoments::new(joints);
        for &i in indices {
            let score = &self.trials[i].runs[run];
            evaluation
                .merge(&score.evaluation)
                .expect("one benchmark, one skeleton");
            moments.merge(&score.moments);
        }
        Pooled {
            evaluation,
            moments,
            trials: indices.len(),
        }
    }

    /// Run `run` pooled over one split's trials.
    pub fn pooled(&self, run: usize, split: Split) -> Pooled {
        self.pooled_over(run, &self.indices(split))
    }

    /// Run `run`'s RMSE over all joint angles of one category's trials, degrees.
    pub fn category_rmse(&self, run: usize, category: crate::splits::Category) -> Option<f64> {
        self.rmse_over(run, &self.bench.category_indices(category))
    }

    /// Run `run`'s RMSE over all joint angles of the trials at `indices`, degrees.
    pub fn rmse_over(&self, run: usize, indices: &[usize]) -> Option<f64> {
        self.pooled_over(run, indices)
            .evaluation
            .report()
            .errors
            .overall
            .euler_rmse_deg
    }

    /// The indices of one split's trials.
    pub fn indices(&self, split: Split) -> Vec<usize> {
        self.bench.split(split).map(|(i, _)| i).collect()
    }
}

/// One estimator's entry in a row: a run of the row's benchmark, or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    /// Index into the benchmark's runs.
    Run(usize),
    /// Not run, with the reason.
    NotRun(String),
}

/// A row of the preset table (the first is Table I).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Garment preset.
    pub looseness: String,
    /// IMUs per segment.
    pub imus: u8,
    /// IR among the learned models' inputs.
    pub ir: bool,
    /// Index into the benchmarks, or why none fits.
    pub bench: Result<usize, String>,
    /// Baseline, hybrid, end-to-end.
    pub cells: [(EstimatorKind, Cell); 3],
}

impl Row {
    /// Whether a learned estimator (hybrid or end-to-end) ran on the row.
    pub fn learned_ran(&self) -> bool {
        self.cells[1..]
            .iter()
            .any(|(_, cell)| matches!(cell, Cell::Run(_)))
    }

    /// `loose · 1 IMU · IR on`.
    pub fn label(&self) -> String {
        format!(
            "{} · IR {}",
            garment_label(&self.looseness, self.imus),
            if self.ir { "on" } else { "off" }
        )
    }
}

/// A model of `--compare`, scored on every benchmark it fits beside the report's own.
#[derive(Debug, Clone, PartialEq)]
pub struct Compared {
    /// The model.
    pub model: ModelFile,
    /// Per benchmark, in the report's order: its run, or why it was not run.
    pub runs: Vec<Cell>,
}

/// The trial and joint of Fig. 8, and why that trial.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileChoice {
    /// Trial index in the main benchmark.
    pub trial: usize,
    /// Joint index.
    pub joint: usize,
    /// How it was chosen.
    pub why: String,
}

/// One speed bin of Fig. 9.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedBin {
    /// Trial indices, by speed.
    pub trials: Vec<usize>,
    /// Mean of their speeds, Hz.
    pub mean_hz: f64,
    /// Per Table I cell: RMSE over the bin's trials, degrees (`None`: not run or no sample).
    pub rmse_deg: [Option<f64>; 3],
}

/// Everything the report shows.
#[derive(Debug, Clone)]
pub struct ReportData {
    /// The command that reproduces it.
    pub command: String,
    /// The seen split's seed.
    pub split_seed: u64,
    /// `--max-trials`.
    pub max_trials: Option<u64>,
    /// The benchmarks; the first is the main one.
    pub benches: Vec<BenchResults>,
    /// The models found.
    pub catalog: ModelCatalog,
    /// The `--compare` folder's models, each with its run per benchmark (empty without it).
    pub compared: Vec<Compared>,
    /// The `--compare` folder, if one was given, with its unreadable files.
    pub compare_catalog: Option<ModelCatalog>,
    /// The preset table; the first row is Table I's.
    pub rows: Vec<Row>,
    /// Fig. 8's trial, if the main benchmark has the joint and a trial.
    pub profile: Option<ProfileChoice>,
    /// Fig. 9's bins: seen test, unseen.
    pub speed_bins: [Vec<SpeedBin>; 2],
}

impl ReportData {
    /// The rows of the clip-by-clip table of the held-out CMU performers (their index in
    /// [`Self::rows`], the row, its benchmark): the first row of each benchmark that a
    /// learned estimator ran on (a later one, IR off, would repeat its clips with the
    /// generation-1 models).
    pub fn clip_table_rows(&self) -> Vec<(usize, &Row, &BenchResults)> {
        let mut shown = std::collections::BTreeSet::new();
        self.rows
            .iter()
            .enumerate()
            .filter_map(|(i, row)| {
                let b = *row.bench.as_ref().ok()?;
                (row.learned_ran() && shown.insert(b)).then(|| (i, row, &self.benches[b]))
            })
            .collect()
    }
}

/// Opens the benchmarks, picks the models, scores everything.
pub fn evaluate(
    args: &ReportOptions,
    jobs: usize,
    stop: &AtomicBool,
) -> Result<ReportData, ReportError> {
    let max = args.max_trials.map(|m| m as usize);
    let mut benches = Vec::new();
    for dir in std::iter::once(&args.benchmark).chain(&args.extra_benchmarks) {
        let bench = Benchmark::open(dir, args.split_seed, max)?;
        if let Some(other) = benches
            .iter()
            .find(|b: &&Benchmark| b.slug() == bench.slug())
        {
            return Err(ReportError::Benchmark {
                dir: dir.clone(),
                message: format!(
                    "same garment ({}) as {}: give one benchmark per preset and IMU count",
                    bench.label(),
                    other.dir.display()
                ),
            });
        }
        benches.push(bench);
    }
    let catalog = ModelCatalog::scan(&args.models);
    let mut runs: Vec<Vec<EstimatorRun>> = benches
        .iter()
        .map(|_| {
            vec![EstimatorRun {
                kind: EstimatorKind::Baseline,
                model: None,
            }]
        })
        .collect();
    let mut rows = Vec::new();
    for (looseness, imus, ir) in row_keys(&benches) {
        let bench = benches
            .iter()
            .position(|b| b.looseness == looseness && b.imus_per_segment == imus)
            .ok_or_else(|| {
                format!(
                    "no benchmark of {} garments was given (--extra-benchmark DIR)",
                    garment_label(&looseness, imus)
                )
            });
        let cell = |kind: EstimatorKind, runs: &mut Vec<Vec<EstimatorRun>>| -> Cell {
            let b = match &bench {
                Ok(b) => *b,
                Err(reason) => return Cell::NotRun(reason.clone()),
            };
            if kind == EstimatorKind::Baseline {
                return Cell::Run(0);
            }
            let bench = &benches[b];
            let model =
                match catalog.select(kind, bench.skeleton.name(), imus, ir, &bench.looseness) {
                    Ok(model) => model,
                    Err(reason) => return Cell::NotRun(reason),
                };
            if let Err(error) =
                mocap_service::models::load_estimator(kind, Some(&model.path), &bench.skeleton)
            {
                return Cell::NotRun(format!("{}: {error}", model.name()));
            }
            Cell::Run(add_run(&mut runs[b], kind, model))
        };
        let cells = EstimatorKind::ALL.map(|kind| (kind, cell(kind, &mut runs)));
        rows.push(Row {
            looseness,
            imus,
            ir,
            bench,
            cells,
        });
    }
    let compare_catalog = match &args.compare {
        Some(dir) => {
            // A folder that cannot be read is a bad flag, not an empty comparison.
            std::fs::read_dir(dir).map_err(|source| ReportError::Io {
                path: dir.clone(),
                action: "read the --compare folder",
                source,
            })?;
            Some(ModelCatalog::scan(dir))
        }
        None => None,
    };
    let compared = compare_catalog
        .iter()
        .flat_map(|catalog| &catalog.models)
        .map(|model| Compared {
            model: model.clone(),
            runs: benches
                .iter()
                .zip(&mut runs)
                .map(|(bench, runs)| compared_cell(model, bench, runs))
                .collect(),
        })
        .collect();
    let profile = choose_profile(&benches[0]);
    let mut results = Vec::new();
    for (bench, runs) in benches.into_iter().zip(runs) {
        let progress = indicatif::ProgressBar::new(bench.trials.len() as u64).with_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{pos}}/{{len}} trials of {} [{{elapsed}} < {{eta}}]",
                bench.label()
            ))
            .expect("valid template"),
        );
        let options = ScoreOptions {
            runs: &runs,
            profile: if results.is_empty() {
                profile.as_ref().map(|p| (p.trial, p.joint))
            } else {
                None
            },
            dump: args.dump.as_deref(),
            dump_label: &bench.slug(),
            jobs,
            stop,
            progress: &progress,
        };
        let trials = score_benchmark(&bench, &options)?;
        progress.finish_and_clear();
        results.push(BenchResults {
            bench,
            runs,
            trials,
        });
    }
    let speed_bins =
        [Split::Test, Split::Unseen].map(|split| speed_bins(&results[0], &rows[0], split));
    Ok(ReportData {
        command: args.command_line(),
        split_seed: args.split_seed,
        max_trials: args.max_trials,
        benches: results,
        catalog,
        compared,
        compare_catalog,
        rows,
        profile,
        speed_bins,
    })
}

/// The index of the run of `model` as `kind` among a benchmark's runs, added if new.
fn add_run(runs: &mut Vec<EstimatorRun>, kind: EstimatorKind, model: &ModelFile) -> usize {
    let run = EstimatorRun {
        kind,
        model: Some(model.clone()),
    };
    runs.iter().position(|r| *r == run).unwrap_or_else(|| {
        runs.push(run);
        runs.len() - 1
    })
}

/// A compared model's run on one benchmark: run when its skeleton and IMUs per segment are
/// the benchmark's and it loads for it (a model without IR reads a subset of the inputs).
fn compared_cell(model: &ModelFile, bench: &Benchmark, runs: &mut Vec<EstimatorRun>) -> Cell {
    if model.skeleton != bench.skeleton.name()
        || model.imus_per_segment != usize::from(bench.imus_per_segment)
    {
        return Cell::NotRun(format!(
            "trained for skeleton {} with {} IMU(s) per segment",
            model.skeleton, model.imus_per_segment
        ));
    }
    match mocap_service::models::load_estimator(model.kind, Some(&model.path), &bench.skeleton) {
        Ok(_) => Cell::Run(add_run(runs, model.kind, model)),
        Err(error) => Cell::NotRun(format!("{}: {error}", model.name())),
    }
}

/// The rows: the main benchmark's garment with IR on, the standard rows, and IR on and off
/// for every other benchmark's garment, without repeats.
fn row_keys(benches: &[Benchmark]) -> Vec<(String, u8, bool)> {
    let main = &benches[0];
    let mut keys = vec![(main.looseness.clone(), main.imus_per_segment, true)];
    let standard = STANDARD_ROWS
        .iter()
        .map(|&(l, i, ir)| (l.to_owned(), i, ir));
    let extra = benches
        .iter()
        .flat_map(|b| [true, false].map(|ir| (b.looseness.clone(), b.imus_per_segment, ir)));
    for key in standard.chain(extra) {
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys
}

/// Fig. 8's trial: the first seen-test upper-arm-lifts trial, else the first seen-test
/// trial, else the first trial.
fn choose_profile(bench: &Benchmark) -> Option<ProfileChoice> {
    let joint = bench
        .skeleton
        .joint_names()
        .iter()
        .position(|n| n == PROFILE_JOINT)?;
    let tests: Vec<(usize, &super::trials::Trial)> = bench.split(Split::Test).collect();
    let (trial, why) = if let Some((i, _)) = tests.iter().find(|(_, t)| t.motion == PROFILE_MOTION)
    {
        (*i, format!("the first seen-test {PROFILE_MOTION} trial"))
    } else if let Some((i, t)) = tests.first() {
        let why = format!(
            "the seen test split holds no {PROFILE_MOTION} trial; the first seen-test trial ({})",
            t.motion
        );
        (*i, why)
    } else if !bench.trials.is_empty() {
        let why = "the seen test split is empty; the first unseen trial".to_string();
        (0, why)
    } else {
        return None;
    };
    Some(ProfileChoice { trial, joint, why })
}

/// Fig. 9's bins of one split of the main benchmark: the trials with a speed, sorted by
/// (speed, trial id), cut into at most [`SPEED_BINS`] bins of near-equal count
/// (bin `b` holds sorted positions `b·n/B … (b+1)·n/B − 1`).
fn speed_bins(results: &BenchResults, row: &Row, split: Split) -> Vec<SpeedBin> {
    let mut trials: Vec<(f64, usize)> = results
        .indices(split)
        .into_iter()
        .filter_map(|i| results.trials[i].speed.map(|s| (s.mean_hz, i)))
        .collect();
    trials.sort_by(|a, b| {
        a.0.total_cmp(&b.0).then_with(|| {
            results.bench.trials[a.1]
                .trial_id
                .cmp(&results.bench.trials[b.1].trial_id)
        })
    });
    let n = trials.len();
    let bins = SPEED_BINS.min(n);
    (0..bins)
        .map(|b| {
            let members = &trials[b * n / bins..(b + 1) * n / bins];
            let indices: Vec<usize> = members.iter().map(|&(_, i)| i).collect();
            let mean_hz = members.iter().map(|m| m.0).sum::<f64>() / members.len() as f64;
            let rmse_deg = row.cells.clone().map(|(_, cell)| match cell {
                Cell::Run(run) if row.bench == Ok(0) => results.rmse_over(run, &indices),
                _ => None,
            });
            SpeedBin {
                trials: indices,
                mean_hz,
                rmse_deg,
            }
        })
        .collect()
}
