//! `mocapd report`: the evaluation report of `docs/report.md`, regenerated from a
//! benchmark by one command — the paper's Table I (RMSE seen and unseen), Fig. 7 (per-joint
//! absolute error, mean and spread), Fig. 8 (the right shoulder's time profile), Fig. 9
//! (error against motion speed), the MAE reduction of end-to-end against the baseline, and
//! the same table per garment preset, IMU count and IR setting.
//!
//! Every number comes from replaying the benchmark's test trials through the real pipeline
//! ([`score`]) with the baseline and the learned models the models folder holds
//! ([`models`]), split as `mocapd dataset` splits them ([`trials`]); errors are computed
//! by `mocap_kinematics::ErrorAccumulator` (through [`crate::evaluate::Evaluation`], as
//! `mocapd eval` does) and, for the spread, by [`moments`] from the same per-frame errors.
//! A row whose benchmark or model is missing is printed as "not run" with the reason.
//! `--dump DIR` writes the per-frame outputs and truth and the figures as JSON, which
//! `tests/python/report_check.py` recomputes independently.

pub mod json;
pub mod markdown;
pub mod models;
pub mod moments;
pub mod plots;
pub mod rows;
pub mod score;
pub mod sections;
pub mod speed;
pub mod text;
pub mod trials;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use mocap_service::ModelError;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A benchmark folder is unusable.
    #[error("benchmark {dir}: {message}")]
    Benchmark {
        /// The folder.
        dir: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A trial's metadata is unusable.
    #[error("{file}: {message}")]
    Trial {
        /// The recording.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A recording could not be replayed or scored.
    #[error("replaying {file}: {message}")]
    Replay {
        /// The recording.
        file: PathBuf,
        /// What failed.
        message: String,
    },
    /// An estimator could not be built for a recording.
    #[error("{file}: {source}")]
    Estimator {
        /// The recording.
        file: PathBuf,
        /// Why (boxed: it is large).
        source: Box<ModelError>,
    },
    /// A file or folder could not be written.
    #[error("cannot {action} {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error("drawing {path}: {message}")]
    Plot {
        /// The figure's file.
        path: PathBuf,
        /// The plotting library's message.
        message: String,
    },
    /// Stopped by the user.
    #[error("interrupted")]
    Interrupted,
}

/// `mocapd report`.
#[derive(Debug, Clone)]
pub struct ReportOptions {
    /// Benchmark folder (`mocapd simulate --benchmark`): Table I, Figs. 7-9 and its rows of
    /// the preset table.
    pub benchmark: PathBuf,
    /// Output folder: writes report.md and img/report/*.svg into it.
    pub out: PathBuf,
    /// Folder of ONNX models (hybrid and end-to-end) to evaluate.
    pub models: PathBuf,
    /// Another benchmark folder (another garment preset or IMUs per segment) for the preset
    /// table; repeatable.
    pub extra_benchmarks: Vec<PathBuf>,
    /// A folder of further models (say the forms trained side by side: absolute, residual,
    /// gated, recurrent), each scored on every benchmark it fits in the section "Forms
    /// compared".
    pub compare: Option<PathBuf>,
    /// Seed of the 64/16/20 split of the seen trials: the `--split-seed` the training
    /// data was exported with (`mocapd dataset`).
    pub split_seed: u64,
    /// Score at most N trials of each split per benchmark (evenly spaced in trial-id
    /// order), for a quick report.
    pub max_trials: Option<u64>,
    /// Also write every scored frame (estimate and truth) as CSV and the figures as JSON
    /// into DIR, for an independent check.
    pub dump: Option<PathBuf>,
    /// Worker threads [default: the number of cores].
    pub jobs: Option<u16>,
}

impl ReportOptions {
    /// The command line that reproduces this report (every setting that changes a number).
    pub fn command_line(&self) -> String {
        let mut line = format!(
            "mocapd report --benchmark {} --out {} --models {} --split-seed {}",
            self.benchmark.display(),
            self.out.display(),
            self.models.display(),
            self.split_seed
        );
        for extra in &self.extra_benchmarks {
            line += &format!(" --extra-benchmark {}", extra.display());
        }
        if let Some(compare) = &self.compare {
            line += &format!(" --compare {}", compare.display());
        }
        if let Some(max) = self.max_trials {
            line += &format!(" --max-trials {max}");
        }
        if let Some(dump) = &self.dump {
            line += &format!(" --dump {}", dump.display());
        }
        line
    }
}

/// What a report run wrote.
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// `report.md`.
    pub report: PathBuf,
    /// The figures written.
    pub figures: Vec<PathBuf>,
    /// `figures.json` in the dump folder, if one was asked for.
    pub figures_json: Option<PathBuf>,
    /// Trials scored, over every benchmark.
    pub trials: usize,
    /// Wall time, s.
    pub elapsed_s: f64,
}

/// Runs `mocapd report`: scores every benchmark, draws the figures, writes the report.
/// `stop` (Ctrl-C) ends it early with [`ReportError::Interrupted`], writing nothing.
pub fn run(args: &ReportOptions, stop: &AtomicBool) -> Result<ReportSummary, ReportError> {
    let started = std::time::Instant::now();
    let jobs = crate::worker_threads(args.jobs);
    let data = rows::evaluate(args, jobs, stop)?;
    let img = args.out.join("img").join("report");
    create_dir(&img)?;
    let figures = plots::draw_all(&data, &img)?;
    let report = args.out.join("report.md");
    let text = markdown::render(&data, &figures, Path::new("img/report"));
    write(&report, &text, "write the report")?;
    let figures_json = match &args.dump {
        Some(dir) => {
            create_dir(dir)?;
            let path = dir.join("figures.json");
            let json = serde_json::to_string_pretty(&json::figures_json(&data))
                .expect("figures serialise");
            write(&path, &(json + "\n"), "write the figures")?;
            Some(path)
        }
        None => None,
    };
    Ok(ReportSummary {
        report,
        figures: figures.iter().map(|f| img.join(&f.file)).collect(),
        figures_json,
        trials: data.benches.iter().map(|b| b.bench.trials.len()).sum(),
        elapsed_s: started.elapsed().as_secs_f64(),
    })
}

fn create_dir(dir: &Path) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        action: "create",
        source,
    })
}

fn write(path: &Path, text: &str, action: &'static str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        action,
        source,
    })
}
