//! `mocapd gate-floor`: the gate floor of a gated residual end-to-end model, chosen on the
//! validation trials of every garment preset, never on a test trial, and written into the
//! model that ships.
//!
//! A gated model answers `q_baseline · exp(g · r)` per joint with `g = σ(c)` its
//! confidence; the floor `f` turns that into `g = max(0, (σ(c) − f) / (1 − f))`
//! (`mocap_infer::gate_gain`), so the corrections the network is least sure of are left
//! out and the joint is the baseline exactly. Training cannot make the network never worse
//! than the rotation chain on every garment (a tight garment has little slip to correct and
//! the network's small errors show); the floor is the fallback that can, chosen after
//! training by this rule:
//!
//! 1. score the baseline and the model at every candidate floor on each benchmark's
//!    validation trials (held-out subjects and performers; the planner's `validation`
//!    category);
//! 2. keep the floors at which the model's RMSE and MAE are at or below the baseline's on
//!    *every* benchmark;
//! 3. of those, take the one with the lowest mean of `RMSE_model / RMSE_baseline` over the
//!    benchmarks (each garment weighs the same, whatever its scale), the lowest floor on a
//!    tie.
//!
//! No kept floor means no floor makes the model safe: the command fails and writes nothing.

use std::path::{Path, PathBuf};

use mocap_infer::{OnnxModel, Split, keys, with_metadata};
use mocap_pipeline::EstimatorKind;
use mocap_service::EstimatorChoice;
use rayon::prelude::*;
use serde_json::json;

use crate::LabError;
use crate::commands::{evaluate_files, expand_inputs, trial_info};

/// The floors tried by default: 0 (the model as trained) to 0.9 in steps of 0.05.
pub fn default_floors() -> Vec<f64> {
    (0..=18).map(|i| f64::from(i) * 0.05).collect()
}

/// What `mocapd gate-floor` is given.
#[derive(Debug, Clone)]
pub struct GateFloorOptions {
    /// The gated residual model (`.onnx`).
    pub model: PathBuf,
    /// Benchmark folders, one per garment preset; only their validation trials are read.
    pub benchmarks: Vec<PathBuf>,
    /// Candidate floors, each in [0, 1).
    pub floors: Vec<f64>,
    /// Where to write the model with the chosen floor (`None`: choose only).
    pub out: Option<PathBuf>,
    /// Worker threads.
    pub jobs: usize,
}

/// Pooled errors of one estimator on one benchmark's validation trials, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Euler RMSE over every valid joint-frame.
    pub rmse_deg: f64,
    /// Euler MAE over every valid joint-frame.
    pub mae_deg: f64,
}

impl Score {
    fn at_or_below(&self, baseline: &Score) -> bool {
        self.rmse_deg <= baseline.rmse_deg && self.mae_deg <= baseline.mae_deg
    }
}

/// One benchmark's validation set and its baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationSet {
    /// The benchmark folder.
    pub dir: PathBuf,
    /// Its garment preset (from the trials' metadata).
    pub preset: String,
    /// Validation trials scored.
    pub trials: usize,
    /// The rotation chain (Eq. 2 with the calibration) on them.
    pub baseline: Score,
}

/// The model at one floor, per validation set (in [`GateFloorChoice::sets`] order).
#[derive(Debug, Clone, PartialEq)]
pub struct FloorRow {
    /// The floor.
    pub floor: f64,
    /// The model's scores.
    pub scores: Vec<Score>,
    /// Whether the model is at or below the baseline on every set (rule 2).
    pub safe: bool,
    /// Mean of `RMSE_model / RMSE_baseline` over the sets (rule 3).
    pub mean_rmse_ratio: f64,
}

impl FloorRow {
    /// The row of `floor` with the model's `scores` on `sets` (rules 2 and 3).
    pub fn new(floor: f64, scores: Vec<Score>, sets: &[ValidationSet]) -> Self {
        let safe = scores
            .iter()
            .zip(sets)
            .all(|(score, set)| score.at_or_below(&set.baseline));
        let mean_rmse_ratio = scores
            .iter()
            .zip(sets)
            .map(|(score, set)| score.rmse_deg / set.baseline.rmse_deg)
            .sum::<f64>()
            / sets.len() as f64;
        Self {
            floor,
            scores,
            safe,
            mean_rmse_ratio,
        }
    }
}

/// Rule 3 over the rows: the safe floor with the lowest mean RMSE ratio, the lowest floor
/// on a tie; `None` when no floor is safe.
pub fn select(rows: &[FloorRow]) -> Option<f64> {
    rows.iter()
        .filter(|row| row.safe)
        .min_by(|a, b| {
            a.mean_rmse_ratio
                .total_cmp(&b.mean_rmse_ratio)
                .then(a.floor.total_cmp(&b.floor))
        })
        .map(|row| row.floor)
}

/// The sweep and the floor it chose.
#[derive(Debug, Clone, PartialEq)]
pub struct GateFloorChoice {
    /// The validation sets, in the order given.
    pub sets: Vec<ValidationSet>,
    /// Every candidate floor, ascending.
    pub rows: Vec<FloorRow>,
    /// The chosen floor (`None`: no floor is safe).
    pub chosen: Option<f64>,
}

impl GateFloorChoice {
    /// The sweep as a Markdown table (for the model card), chosen row in bold.
    pub fn to_markdown(&self) -> String {
        let mut head = String::from("| floor |");
        let mut rule = String::from("|---|");
        for set in &self.sets {
            head += &format!(" {} RMSE / MAE (°) |", set.preset);
            rule += "---|";
        }
        head += " mean RMSE / baseline | never worse |\n";
        rule += "---|---|\n";
        let mut text = head + &rule;
        text += "| baseline |";
        for set in &self.sets {
            text += &format!(
                " {:.2} / {:.2} |",
                set.baseline.rmse_deg, set.baseline.mae_deg
            );
        }
        text += " 1.000 | |\n";
        for row in &self.rows {
            let bold = if Some(row.floor) == self.chosen {
                "**"
            } else {
                ""
            };
            text += &format!("| {bold}{:.2}{bold} |", row.floor);
            for score in &row.scores {
                text += &format!(" {:.2} / {:.2} |", score.rmse_deg, score.mae_deg);
            }
            let safe = if row.safe { "yes" } else { "no" };
            text += &format!(" {:.3} | {safe} |\n", row.mean_rmse_ratio);
        }
        text
    }

    /// The sweep as JSON (what the model's `mocap.io.gate_floor.selection` holds).
    pub fn to_json(&self) -> serde_json::Value {
        let score = |s: &Score| json!({"rmse_deg": s.rmse_deg, "mae_deg": s.mae_deg});
        json!({
            "rule": "validation trials of every benchmark; model RMSE and MAE at or below the \
                     baseline's on every one; then the lowest mean RMSE / baseline RMSE",
            "chosen": self.chosen,
            "sets": self.sets.iter().map(|set| json!({
                "benchmark": set.dir.file_name().map(|n| n.to_string_lossy().into_owned()),
                "preset": set.preset,
                "trials": set.trials,
                "baseline": score(&set.baseline),
            })).collect::<Vec<_>>(),
            "floors": self.rows.iter().map(|row| json!({
                "floor": row.floor,
                "scores": row.scores.iter().map(score).collect::<Vec<_>>(),
                "safe": row.safe,
                "mean_rmse_ratio": row.mean_rmse_ratio,
            })).collect::<Vec<_>>(),
        })
    }
}

impl GateFloorChoice {
    /// Write [`Self::to_json`] to `path`, pretty-printed.
    pub fn write_json(&self, path: &Path) -> Result<(), LabError> {
        let text = serde_json::to_string_pretty(&self.to_json()).expect("serialisable");
        std::fs::write(path, text + "\n").map_err(|source| LabError::Io {
            path: path.to_path_buf(),
            action: "write",
            source,
        })
    }
}

/// The metadata key that records how the floor was chosen (JSON, [`GateFloorChoice::to_json`]).
pub const SELECTION_KEY: &str = "mocap.io.gate_floor.selection";

/// Sweep the floors, choose one by the module's rule and, with `out`, write the model with
/// it. Fails when no floor keeps every benchmark at or below its baseline (nothing is
/// written then).
pub fn choose(options: &GateFloorOptions) -> Result<GateFloorChoice, LabError> {
    let model_bytes = std::fs::read(&options.model).map_err(|source| LabError::Io {
        path: options.model.clone(),
        action: "read",
        source,
    })?;
    let metadata = OnnxModel::metadata_from_bytes(&model_bytes).map_err(|e| LabError::Input {
        path: options.model.clone(),
        message: e.to_string(),
    })?;
    if !metadata.io.gate {
        return Err(LabError::Input {
            path: options.model.clone(),
            message: "is not a gated residual model (no `gate` output): it has no floor".into(),
        });
    }
    if let Some(bad) = options.floors.iter().find(|f| !(0.0..1.0).contains(*f)) {
        return Err(LabError::Setting(format!(
            "gate floor {bad} is not in [0, 1)"
        )));
    }
    if options.floors.is_empty() || options.benchmarks.is_empty() {
        return Err(LabError::Setting(
            "give at least one floor and one benchmark".into(),
        ));
    }
    let mut floors = options.floors.clone();
    floors.sort_by(f64::total_cmp);
    floors.dedup();

    let validation: Vec<(PathBuf, String, Vec<PathBuf>)> = options
        .benchmarks
        .iter()
        .map(|dir| validation_trials(dir))
        .collect::<Result<_, _>>()?;

    // The variants, one file per floor, in a scratch folder.
    let scratch = scratch_dir()?;
    let _cleanup = RemoveOnDrop(scratch.clone());
    let mut variants = Vec::with_capacity(floors.len());
    for &floor in &floors {
        let bytes = floored(&model_bytes, floor, None, &options.model)?;
        let path = scratch.join(format!("floor_{floor:.4}.onnx"));
        std::fs::write(&path, bytes).map_err(|source| LabError::Io {
            path: path.clone(),
            action: "write",
            source,
        })?;
        variants.push(path);
    }

    // Every (set, estimator) evaluation is independent: run them side by side.
    let jobs: Vec<(usize, Option<usize>)> = (0..validation.len())
        .flat_map(|set| {
            std::iter::once((set, None)).chain((0..floors.len()).map(move |f| (set, Some(f))))
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .build()
        .map_err(|e| LabError::Setting(format!("cannot start the worker threads: {e}")))?;
    let scores: Vec<Score> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|&(set, variant)| {
                let estimator = match variant {
                    None => EstimatorChoice {
                        kind: Some(EstimatorKind::Baseline),
                        ..EstimatorChoice::default()
                    },
                    Some(f) => EstimatorChoice {
                        kind: Some(EstimatorKind::EndToEnd),
                        model: Some(variants[f].clone()),
                        models_dir: None,
                    },
                };
                score(&validation[set].2, &estimator, &validation[set].0)
            })
            .collect::<Result<_, _>>()
    })?;
    let score_of = |set: usize, variant: Option<usize>| {
        let index = jobs
            .iter()
            .position(|&job| job == (set, variant))
            .expect("every job was run");
        scores[index]
    };

    let sets: Vec<ValidationSet> = validation
        .iter()
        .enumerate()
        .map(|(set, (dir, preset, files))| ValidationSet {
            dir: dir.clone(),
            preset: preset.clone(),
            trials: files.len(),
            baseline: score_of(set, None),
        })
        .collect();
    let rows: Vec<FloorRow> = floors
        .iter()
        .enumerate()
        .map(|(f, &floor)| {
            let scores = (0..sets.len()).map(|set| score_of(set, Some(f))).collect();
            FloorRow::new(floor, scores, &sets)
        })
        .collect();
    let chosen = select(&rows);
    let choice = GateFloorChoice { sets, rows, chosen };
    if let (Some(out), Some(floor)) = (&options.out, choice.chosen) {
        let selection = choice.to_json().to_string();
        let bytes = floored(&model_bytes, floor, Some(&selection), &options.model)?;
        write_atomically(out, &bytes)?;
    }
    Ok(choice)
}

/// The validation trials of a benchmark folder, and its garment preset.
fn validation_trials(dir: &Path) -> Result<(PathBuf, String, Vec<PathBuf>), LabError> {
    let mut files = Vec::new();
    let mut preset: Option<String> = None;
    for file in expand_inputs(&[dir.to_path_buf()])? {
        let (info, recorded) = trial_info(&file)?;
        if !recorded {
            return Err(LabError::Input {
                path: file,
                message: "records no split: only a benchmark of the planner (`mocapd simulate \
                          --benchmark`) has validation trials"
                    .into(),
            });
        }
        match &preset {
            Some(first) if *first != info.preset => {
                return Err(LabError::Input {
                    path: file,
                    message: format!(
                        "is a {} garment, the folder's first trial a {first} one: one preset per benchmark",
                        info.preset
                    ),
                });
            }
            _ => preset = Some(info.preset.clone()),
        }
        if info.split == Split::Validation {
            files.push(file);
        }
    }
    let preset = preset.unwrap_or_default();
    if files.is_empty() {
        return Err(LabError::Input {
            path: dir.to_path_buf(),
            message: "has no validation trials (`mocapd simulate --benchmark DIR --categories validation` makes them)".into(),
        });
    }
    Ok((dir.to_path_buf(), preset, files))
}

fn score(files: &[PathBuf], estimator: &EstimatorChoice, dir: &Path) -> Result<Score, LabError> {
    let report = evaluate_files(files, estimator)?;
    let overall = &report.errors.overall;
    match (overall.euler_rmse_deg, overall.euler_mae_deg) {
        (Some(rmse_deg), Some(mae_deg)) => Ok(Score { rmse_deg, mae_deg }),
        _ => Err(LabError::Input {
            path: dir.to_path_buf(),
            message: "no valid joint-frame in the validation trials".into(),
        }),
    }
}

/// `model` with the gate floor `floor` (and the record of how it was chosen).
fn floored(
    model: &[u8],
    floor: f64,
    selection: Option<&str>,
    path: &Path,
) -> Result<Vec<u8>, LabError> {
    let floor = floor.to_string();
    let mut entries = vec![(keys::GATE_FLOOR, floor.as_str())];
    entries.extend(selection.map(|s| (SELECTION_KEY, s)));
    with_metadata(model, &entries).map_err(|e| LabError::Input {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn scratch_dir() -> Result<PathBuf, LabError> {
    let dir = std::env::temp_dir().join(format!("mocapd-gate-floor-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|source| LabError::Io {
        path: dir.clone(),
        action: "create",
        source,
    })?;
    Ok(dir)
}

struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), LabError> {
    let partial = mocap_recording::partial_path(path);
    std::fs::write(&partial, bytes)
        .and_then(|()| std::fs::rename(&partial, path))
        .map_err(|source| LabError::Io {
            path: path.to_path_buf(),
            action: "write",
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(preset: &str, rmse_deg: f64, mae_deg: f64) -> ValidationSet {
        ValidationSet {
            dir: PathBuf::from(preset),
            preset: preset.into(),
            trials: 1,
            baseline: Score { rmse_deg, mae_deg },
        }
    }

    fn row(floor: f64, scores: &[(f64, f64)], sets: &[ValidationSet]) -> FloorRow {
        let scores = scores
            .iter()
            .map(|&(rmse_deg, mae_deg)| Score { rmse_deg, mae_deg })
            .collect();
        FloorRow::new(floor, scores, sets)
    }

    #[test]
    fn the_floor_is_the_best_one_that_is_never_worse_on_any_garment() {
        let sets = [set("loose", 12.0, 9.0), set("tight", 8.0, 4.0)];
        let rows = [
            // Best on loose, worse than the baseline on tight: not safe.
            row(0.0, &[(9.0, 7.0), (8.4, 4.2)], &sets),
            // Safe: ratios 0.8 and 1.0.
            row(0.2, &[(9.6, 7.5), (8.0, 4.0)], &sets),
            // Safe, better on tight, worse on loose: ratios 0.9 and 0.95.
            row(0.4, &[(10.8, 8.0), (7.6, 3.9)], &sets),
            // The RMSE is fine on tight but the MAE is not: not safe.
            row(0.6, &[(9.0, 7.0), (7.0, 4.1)], &sets),
        ];
        assert_eq!(
            rows.iter().map(|r| r.safe).collect::<Vec<_>>(),
            [false, true, true, false]
        );
        assert!((rows[1].mean_rmse_ratio - 0.9).abs() < 1e-12);
        assert_eq!(select(&rows), Some(0.2));
        assert_eq!(select(&rows[2..]), Some(0.4));
        // A tie goes to the lower floor (the smaller change to the model).
        let tie = [row(0.5, &[(9.6, 7.5), (8.0, 4.0)], &sets), rows[1].clone()];
        assert_eq!(select(&tie), Some(0.2));
        // No safe floor: nothing is chosen.
        assert_eq!(select(&[rows[0].clone(), rows[3].clone()]), None);
    }

    #[test]
    fn the_table_marks_the_chosen_floor_and_the_baseline() {
        let sets = vec![set("loose", 12.0, 9.0)];
        let rows = vec![
            row(0.0, &[(13.0, 9.5)], &sets),
            row(0.5, &[(11.0, 8.0)], &sets),
        ];
        let choice = GateFloorChoice {
            chosen: select(&rows),
            sets,
            rows,
        };
        let table = choice.to_markdown();
        assert!(table.contains("| baseline | 12.00 / 9.00 |"), "{table}");
        assert!(
            table.contains("| **0.50** | 11.00 / 8.00 | 0.917 | yes |"),
            "{table}"
        );
        assert!(
            table.contains("| 0.00 | 13.00 / 9.50 | 1.083 | no |"),
            "{table}"
        );
        assert_eq!(choice.to_json()["chosen"], 0.5);
    }
}
