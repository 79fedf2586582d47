//! `mocapd gate-floor`: the gate floors of a learned model, one per joint, chosen on the
//! validation trials of every garment preset it serves, never on a test trial, and written
//! into the model that ships.
//!
//! A gated model answers `q_baseline · exp(g · r)` per joint with `g = σ(c)` its
//! confidence; a floor `f` turns that into `g = max(0, (σ(c) − f) / (1 − f))`
//! (`mocap_infer::gate_gain`), so the corrections the network is least sure of are left
//! out and the joint is the baseline exactly (a floor of 1: always). Training cannot make
//! the network never worse than the rotation chain on every garment (a tight garment has
//! little slip to correct and the network's small errors show); the floors are the fallback
//! that can, chosen after training by this rule:
//!
//! 1. score the baseline and the model at every candidate floor on each benchmark's
//!    validation trials (held-out subjects and performers; the planner's `validation`
//!    category), one set per garment and motion source (patterns, daily activities,
//!    arbitrary motion, CMU clips: the test categories differ by source, so the check
//!    does too), per joint: the sums of squared and of absolute Euler errors;
//! 2. for each joint keep the floors at which both sums are at or below the baseline's in
//!    *every* set (none kept: the floor is 1, the baseline);
//! 3. of those, take the one with the lowest `Σ_garments SSE_joint / SSE_baseline,all
//!    joints` over each garment's pooled validation trials (each garment weighs the same,
//!    whatever its scale; the sum over joints of this is the mean of `MSE_model /
//!    MSE_baseline`), the lowest floor on a tie.
//!
//! A model without a gate (the hybrid, an absolute end-to-end model) has two floors per
//! joint: 0, its answer, and 1, the baseline's; the same rule then says which joints the
//! model answers.
//!
//! Because every joint is at or below the baseline in every set, so is each set's pooled
//! RMSE and MAE; the command checks this on the model it writes, and refuses to write a
//! model that is not.

use std::path::{Path, PathBuf};

use mocap_infer::{OnnxModel, Split, keys, with_metadata};
use mocap_pipeline::EstimatorKind;
use mocap_service::EstimatorChoice;
use rayon::prelude::*;
use serde_json::json;

use crate::LabError;
use crate::commands::{evaluate_files, expand_inputs, trial_info};
use crate::evaluate::EvalReport;

/// The floors tried by default: 0 (the model as trained) to 0.9 in steps of 0.05.
pub fn default_floors() -> Vec<f64> {
    // i / 20, not i × 0.05: the floors print as 0.15, never 0.15000000000000002.
    (0..=18).map(|i| f64::from(i) / 20.0).collect()
}

/// What `mocapd gate-floor` is given.
#[derive(Debug, Clone)]
pub struct GateFloorOptions {
    /// The gated residual model (`.onnx`).
    pub model: PathBuf,
    /// Benchmark folders, one per garment preset; only their validation trials are read.
    pub benchmarks: Vec<PathBuf>,
    /// Candidate floors, each in [0, 1] (1 is always added: the baseline).
    pub floors: Vec<f64>,
    /// Where to write the model with the chosen floors (`None`: choose only).
    pub out: Option<PathBuf>,
    /// Worker threads (`None`: one per core).
    pub jobs: Option<u16>,
}

/// One joint's error sums on a validation set (Euler angles, degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSums {
    /// Σ of squared angle errors over the joint's valid frames and three angles, deg².
    pub squared: f64,
    /// Σ of absolute angle errors, deg.
    pub absolute: f64,
    /// Valid frames.
    pub valid: u64,
}

impl JointSums {
    fn at_or_below(&self, baseline: &JointSums) -> bool {
        self.squared <= baseline.squared && self.absolute <= baseline.absolute
    }
}

/// Pooled errors of one estimator on one benchmark's validation trials, degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct Score {
    /// Euler RMSE over every valid joint-frame.
    pub rmse_deg: f64,
    /// Euler MAE over every valid joint-frame.
    pub mae_deg: f64,
    /// Per joint, joint order.
    pub joints: Vec<JointSums>,
}

impl Score {
    fn from_report(report: &EvalReport) -> Option<Self> {
        let overall = &report.errors.overall;
        let joints = report
            .errors
            .joints
            .iter()
            .map(|j| {
                let e = &j.errors;
                let n = 3.0 * e.valid as f64;
                JointSums {
                    squared: e.euler_rmse_deg.map_or(0.0, |r| r * r * n),
                    absolute: e.euler_mae_deg.map_or(0.0, |m| m * n),
                    valid: e.valid,
                }
            })
            .collect();
        Some(Self {
            rmse_deg: overall.euler_rmse_deg?,
            mae_deg: overall.euler_mae_deg?,
            joints,
        })
    }

    fn at_or_below(&self, baseline: &Score) -> bool {
        self.rmse_deg <= baseline.rmse_deg && self.mae_deg <= baseline.mae_deg
    }

    fn squared_total(&self) -> f64 {
        self.joints.iter().map(|j| j.squared).sum()
    }

    fn to_json(&self) -> serde_json::Value {
        json!({
            "rmse_deg": self.rmse_deg,
            "mae_deg": self.mae_deg,
            "joints": self.joints.iter().map(|j| json!({
                "squared": j.squared, "absolute": j.absolute, "valid": j.valid,
            })).collect::<Vec<_>>(),
        })
    }
}

/// One benchmark's validation set and its baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationSet {
    /// The benchmark folder.
    pub dir: PathBuf,
    /// Its garment preset (from the trials' metadata).
    pub preset: String,
    /// The motion source of its trials (`pattern`, `daily`, `arbitrary`, `cmu`).
    pub source: String,
    /// Its validation trials.
    pub files: Vec<PathBuf>,
    /// The rotation chain (Eq. 2 with the calibration) on them.
    pub baseline: Score,
}

/// The model with one floor on every joint, per validation set (in
/// [`GateFloorChoice::sets`] order).
#[derive(Debug, Clone, PartialEq)]
pub struct FloorRow {
    /// The floor.
    pub floor: f64,
    /// The model's scores.
    pub scores: Vec<Score>,
}

impl FloorRow {
    fn safe(&self, sets: &[ValidationSet]) -> bool {
        self.scores
            .iter()
            .zip(sets)
            .all(|(score, set)| score.at_or_below(&set.baseline))
    }
}

/// Mean of `RMSE / RMSE_baseline` over the sets.
fn mean_rmse_ratio(scores: &[Score], sets: &[ValidationSet]) -> f64 {
    scores
        .iter()
        .zip(sets)
        .map(|(score, set)| score.rmse_deg / set.baseline.rmse_deg)
        .sum::<f64>()
        / sets.len() as f64
}

/// The sweep and the floors it chose.
#[derive(Debug, Clone, PartialEq)]
pub struct GateFloorChoice {
    /// The joints, in the model's order.
    pub joints: Vec<String>,
    /// The validation sets, in the order given.
    pub sets: Vec<ValidationSet>,
    /// Every candidate floor on every joint, ascending.
    pub rows: Vec<FloorRow>,
    /// The chosen floor per joint (rules 2 and 3).
    pub floors: Vec<f64>,
    /// The model with the chosen floors, per set.
    pub chosen: Vec<Score>,
}

/// Rules 2 and 3: per joint, the floor that is safe in every set with the lowest sum over
/// the garments of the joint's squared errors relative to the baseline's over all joints;
/// 1 (the baseline) where no floor is safe.
pub fn select(sets: &[ValidationSet], rows: &[FloorRow]) -> Vec<f64> {
    let joints = sets.first().map_or(0, |s| s.baseline.joints.len());
    // Each set's share of its garment's pooled baseline squared error.
    let garment_total = |preset: &str| -> f64 {
        sets.iter()
            .filter(|s| s.preset == preset)
            .map(|s| s.baseline.squared_total())
            .sum()
    };
    let totals: Vec<f64> = sets.iter().map(|s| garment_total(&s.preset)).collect();
    (0..joints)
        .map(|joint| {
            rows.iter()
                .filter(|row| {
                    row.scores
                        .iter()
                        .zip(sets)
                        .all(|(s, set)| s.joints[joint].at_or_below(&set.baseline.joints[joint]))
                })
                .map(|row| {
                    let cost: f64 = row
                        .scores
                        .iter()
                        .zip(&totals)
                        .map(|(s, total)| s.joints[joint].squared / total)
                        .sum();
                    (cost, row.floor)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
                .map_or(1.0, |(_, floor)| floor)
        })
        .collect()
}

impl GateFloorChoice {
    /// Whether the model with the chosen floors is at or below the baseline on every set.
    pub fn safe(&self) -> bool {
        self.chosen
            .iter()
            .zip(&self.sets)
            .all(|(score, set)| score.at_or_below(&set.baseline))
    }

    /// The chosen floors as the model's metadata holds them.
    pub fn floors_text(&self) -> String {
        floors_text(&self.floors)
    }

    /// The sweep as Markdown (for the model card): one row per floor on every joint, the
    /// chosen per-joint floors in bold, then the floor of each joint.
    pub fn to_markdown(&self) -> String {
        let mut text = String::from("| floor |");
        let mut rule = String::from("|---|");
        for set in &self.sets {
            text += &format!(" {} · {} RMSE / MAE (°) |", set.preset, set.source);
            rule += "---|";
        }
        text += " mean RMSE / baseline | never worse |\n";
        text += &(rule + "---|---|\n");
        let mut line = |name: &str, scores: Vec<(f64, f64)>, ratio: f64, safe: bool| {
            text += &format!("| {name} |");
            for (rmse, mae) in scores {
                text += &format!(" {rmse:.2} / {mae:.2} |");
            }
            text += &format!(" {ratio:.3} | {} |\n", if safe { "yes" } else { "no" });
        };
        let pair = |s: &Score| (s.rmse_deg, s.mae_deg);
        line(
            "baseline",
            self.sets.iter().map(|s| pair(&s.baseline)).collect(),
            1.0,
            true,
        );
        for row in &self.rows {
            line(
                &format!("{:.2}", row.floor),
                row.scores.iter().map(pair).collect(),
                mean_rmse_ratio(&row.scores, &self.sets),
                row.safe(&self.sets),
            );
        }
        line(
            "**per joint (chosen)**",
            self.chosen.iter().map(pair).collect(),
            mean_rmse_ratio(&self.chosen, &self.sets),
            self.safe(),
        );
        let floors: Vec<String> = self
            .joints
            .iter()
            .zip(&self.floors)
            .map(|(joint, floor)| format!("{joint} {floor:.2}"))
            .collect();
        text + &format!("\nfloors per joint: {}\n", floors.join(", "))
    }

    /// The sweep as JSON (what the model's `mocap.io.gate_floor.selection` holds).
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "rule": "per joint, on the validation trials of every benchmark: the floors whose \
                     squared and absolute error sums are at or below the baseline's on every \
                     one (none: 1, the baseline), then the lowest sum over benchmarks of the \
                     joint's squared errors over the baseline's of all joints",
            "joints": self.joints,
            "floors": self.floors,
            "safe": self.safe(),
            "chosen": self.chosen.iter().map(Score::to_json).collect::<Vec<_>>(),
            "sets": self.sets.iter().map(|set| json!({
                "benchmark": set.dir.file_name().map(|n| n.to_string_lossy().into_owned()),
                "preset": set.preset,
                "source": set.source,
                "files": set.files.iter()
                    .map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
                    .collect::<Vec<_>>(),
                "baseline": set.baseline.to_json(),
            })).collect::<Vec<_>>(),
            "rows": self.rows.iter().map(|row| json!({
                "floor": row.floor,
                "scores": row.scores.iter().map(Score::to_json).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        })
    }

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

/// Floors as `mocap_infer::keys::GATE_FLOOR` holds them: comma-separated, joint order.
fn floors_text(floors: &[f64]) -> String {
    let floors: Vec<String> = floors.iter().map(f64::to_string).collect();
    floors.join(",")
}

/// The metadata key that records how the floors were chosen (JSON,
/// [`GateFloorChoice::to_json`] without the per-joint sums of every row).
pub const SELECTION_KEY: &str = "mocap.io.gate_floor.selection";

/// Sweep the floors, choose one per joint by the module's rule, check the result and, with
/// `out`, write the model with them. Fails when the model with the chosen floors is not at
/// or below the baseline on every benchmark (nothing is written then).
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
    let kind = match metadata.output_kind {
        mocap_infer::OutputKind::Displacement => EstimatorKind::Hybrid,
        mocap_infer::OutputKind::Joints => EstimatorKind::EndToEnd,
    };
    if let Some(bad) = options.floors.iter().find(|f| !(0.0..=1.0).contains(*f)) {
        return Err(LabError::Setting(format!(
            "gate floor {bad} is not in [0, 1]"
        )));
    }
    if options.benchmarks.is_empty() {
        return Err(LabError::Setting("give at least one benchmark".into()));
    }
    // Without a gate a joint is either the model's or the baseline's.
    let mut floors = if metadata.io.gate {
        options.floors.clone()
    } else {
        vec![0.0]
    };
    floors.push(1.0);
    floors.sort_by(f64::total_cmp);
    floors.dedup();

    let mut validation: Vec<ValidationFiles> = Vec::new();
    for dir in &options.benchmarks {
        validation.extend(validation_trials(dir)?);
    }
    let scratch = ScratchDir::create()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(crate::worker_threads(options.jobs))
        .build()
        .map_err(|e| LabError::Setting(format!("cannot start the worker threads: {e}")))?;

    // Every (set, floor) evaluation is independent: run them side by side. `None`: the
    // baseline.
    let variants: Vec<PathBuf> = floors
        .iter()
        .map(|floor| scratch.model(&model_bytes, &floor.to_string(), &options.model))
        .collect::<Result<_, _>>()?;
    let models: Vec<Option<&Path>> = std::iter::once(None)
        .chain(variants.iter().map(|p| Some(p.as_path())))
        .collect();
    let scores = evaluate_grid(&pool, &validation, &models, kind)?;
    let joints = scores.names;
    let sets: Vec<ValidationSet> = validation
        .iter()
        .zip(&scores.grid)
        .map(|(set, row)| ValidationSet {
            dir: set.dir.clone(),
            preset: set.preset.clone(),
            source: set.source.clone(),
            files: set.files.clone(),
            baseline: row[0].clone(),
        })
        .collect();
    let rows: Vec<FloorRow> = floors
        .iter()
        .enumerate()
        .map(|(f, &floor)| FloorRow {
            floor,
            scores: scores.grid.iter().map(|row| row[f + 1].clone()).collect(),
        })
        .collect();
    let chosen_floors = select(&sets, &rows);

    // The model with the chosen floors, scored as it will ship.
    let text = floors_text(&chosen_floors);
    let chosen_model = scratch.model(&model_bytes, &text, &options.model)?;
    let chosen = evaluate_grid(&pool, &validation, &[Some(&chosen_model)], kind)?;
    let choice = GateFloorChoice {
        joints,
        sets,
        rows,
        floors: chosen_floors,
        chosen: chosen
            .grid
            .into_iter()
            .map(|mut row| row.remove(0))
            .collect(),
    };
    if !choice.safe() {
        return Err(LabError::Setting(format!(
            "the model with the chosen floors ({text}) is worse than the baseline on a \
             benchmark's validation trials; nothing written"
        )));
    }
    if let Some(out) = &options.out {
        let mut record = choice.to_json();
        record.as_object_mut().expect("an object").remove("rows");
        let bytes = floored(
            &model_bytes,
            &text,
            Some(&record.to_string()),
            &options.model,
        )?;
        crate::write_atomically(out, &bytes).map_err(|source| LabError::Io {
            path: out.clone(),
            action: "write",
            source,
        })?;
    }
    Ok(choice)
}

/// Scores of every model on every set: `grid[set][model]`, and the joint names.
struct Grid {
    names: Vec<String>,
    grid: Vec<Vec<Score>>,
}

fn evaluate_grid(
    pool: &rayon::ThreadPool,
    sets: &[ValidationFiles],
    models: &[Option<&Path>],
    kind: EstimatorKind,
) -> Result<Grid, LabError> {
    let jobs: Vec<(usize, usize)> = (0..sets.len())
        .flat_map(|set| (0..models.len()).map(move |model| (set, model)))
        .collect();
    let reports: Vec<EvalReport> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|&(set, model)| {
                let estimator = match models[model] {
                    None => EstimatorChoice {
                        kind: Some(EstimatorKind::Baseline),
                        ..EstimatorChoice::default()
                    },
                    Some(path) => EstimatorChoice {
                        kind: Some(kind),
                        model: Some(path.to_path_buf()),
                        ..EstimatorChoice::default()
                    },
                };
                evaluate_files(&sets[set].files, &estimator)
            })
            .collect::<Result<_, _>>()
    })?;
    let names = reports[0]
        .errors
        .joints
        .iter()
        .map(|j| j.joint.clone())
        .collect();
    let mut grid: Vec<Vec<Score>> = vec![Vec::with_capacity(models.len()); sets.len()];
    for (&(set, _), report) in jobs.iter().zip(&reports) {
        let score = Score::from_report(report).ok_or_else(|| LabError::Input {
            path: sets[set].dir.clone(),
            message: "no valid joint-frame in the validation trials".into(),
        })?;
        grid[set].push(score);
    }
    Ok(Grid { names, grid })
}

/// One benchmark's validation trials of one motion source.
struct ValidationFiles {
    dir: PathBuf,
    preset: String,
    source: String,
    files: Vec<PathBuf>,
}

/// The validation trials of a benchmark folder, by motion source (in name order).
fn validation_trials(dir: &Path) -> Result<Vec<ValidationFiles>, LabError> {
    let mut by_source: std::collections::BTreeMap<String, Vec<PathBuf>> = Default::default();
    let mut preset: Option<String> = None;
    for file in expand_inputs(&[dir.to_path_buf()])? {
        let (info, recorded) = trial_info(&file)?;
        let source = info.metadata.get("source").filter(|_| recorded).cloned();
        let Some(source) = source else {
            return Err(LabError::Input {
                path: file,
                message: "records no split or source: only a benchmark of the planner \
                          (`mocapd simulate --benchmark`) has validation trials"
                    .into(),
            });
        };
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
            by_source.entry(source).or_default().push(file);
        }
    }
    if by_source.is_empty() {
        return Err(LabError::Input {
            path: dir.to_path_buf(),
            message: "has no validation trials (`mocapd simulate --benchmark DIR --categories validation` makes them)".into(),
        });
    }
    let preset = preset.unwrap_or_default();
    Ok(by_source
        .into_iter()
        .map(|(source, files)| ValidationFiles {
            dir: dir.to_path_buf(),
            preset: preset.clone(),
            source,
            files,
        })
        .collect())
}

/// `model` with the gate floors `floors` (metadata text) and the record of how they were
/// chosen.
fn floored(
    model: &[u8],
    floors: &str,
    selection: Option<&str>,
    path: &Path,
) -> Result<Vec<u8>, LabError> {
    let mut entries = vec![(keys::GATE_FLOOR, floors)];
    entries.extend(selection.map(|s| (SELECTION_KEY, s)));
    with_metadata(model, &entries).map_err(|e| LabError::Input {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// A scratch folder for the model variants, removed when dropped.
struct ScratchDir(PathBuf);

impl ScratchDir {
    fn create() -> Result<Self, LabError> {
        let dir = std::env::temp_dir().join(format!("mocapd-gate-floor-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|source| LabError::Io {
            path: dir.clone(),
            action: "create",
            source,
        })?;
        Ok(Self(dir))
    }

    /// Writes `model` with the floors `floors` (metadata text) and returns its path.
    fn model(&self, model: &[u8], floors: &str, source: &Path) -> Result<PathBuf, LabError> {
        let path = self
            .0
            .join(format!("floor_{}.onnx", floors.replace(',', "_")));
        let bytes = floored(model, floors, None, source)?;
        std::fs::write(&path, bytes).map_err(|source| LabError::Io {
            path: path.clone(),
            action: "write",
            source,
        })?;
        Ok(path)
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A score with two joints; `(squared, absolute)` sums per joint over 10 frames each.
    fn score(joints: [(f64, f64); 2]) -> Score {
        let joints: Vec<JointSums> = joints
            .iter()
            .map(|&(squared, absolute)| JointSums {
                squared,
                absolute,
                valid: 10,
            })
            .collect();
        let n = 3.0 * 20.0;
        Score {
            rmse_deg: (joints.iter().map(|j| j.squared).sum::<f64>() / n).sqrt(),
            mae_deg: joints.iter().map(|j| j.absolute).sum::<f64>() / n,
            joints,
        }
    }

    fn set(preset: &str, baseline: Score) -> ValidationSet {
        ValidationSet {
            dir: PathBuf::from(preset),
            preset: preset.into(),
            source: "pattern".into(),
            files: Vec::new(),
            baseline,
        }
    }

    #[test]
    fn each_joint_gets_the_best_floor_that_is_never_worse_on_any_garment() {
        let sets = [
            set("loose", score([(1000.0, 200.0), (1000.0, 200.0)])),
            set("tight", score([(100.0, 50.0), (100.0, 50.0)])),
        ];
        let rows = [
            // Joint 0 much better on loose but worse on tight; joint 1 better on both.
            FloorRow {
                floor: 0.0,
                scores: vec![
                    score([(500.0, 150.0), (800.0, 180.0)]),
                    score([(120.0, 52.0), (90.0, 45.0)]),
                ],
            },
            // Joint 0 safe now; joint 1 still safe but gains less.
            FloorRow {
                floor: 0.3,
                scores: vec![
                    score([(700.0, 170.0), (900.0, 190.0)]),
                    score([(100.0, 49.0), (95.0, 48.0)]),
                ],
            },
            // Joint 0: the squared sum is fine on tight, the absolute one is not.
            FloorRow {
                floor: 0.5,
                scores: vec![
                    score([(600.0, 160.0), (950.0, 195.0)]),
                    score([(99.0, 51.0), (99.0, 50.0)]),
                ],
            },
        ];
        assert!(!rows[0].safe(&sets) && rows[1].safe(&sets) && !rows[2].safe(&sets));
        assert_eq!(select(&sets, &rows), [0.3, 0.0]);
        // No safe floor for joint 0: the baseline (1).
        assert_eq!(
            select(&sets, &[rows[0].clone(), rows[2].clone()]),
            [1.0, 0.0]
        );
        // A tie goes to the lower floor.
        let tie = [
            FloorRow {
                floor: 0.6,
                ..rows[1].clone()
            },
            rows[1].clone(),
        ];
        assert_eq!(select(&sets, &tie), [0.3, 0.3]);
    }

    #[test]
    fn the_table_shows_the_baseline_every_floor_and_the_chosen_floors() {
        let sets = vec![set("loose", score([(1000.0, 200.0), (1000.0, 200.0)]))];
        let rows = vec![FloorRow {
            floor: 0.5,
            scores: vec![score([(800.0, 180.0), (1200.0, 210.0)])],
        }];
        let floors = select(&sets, &rows);
        assert_eq!(floors, [0.5, 1.0]);
        let choice = GateFloorChoice {
            joints: vec!["neck".into(), "l_knee".into()],
            chosen: vec![score([(800.0, 180.0), (1000.0, 200.0)])],
            floors,
            sets,
            rows,
        };
        assert!(choice.safe());
        let table = choice.to_markdown();
        assert!(
            table.contains("| baseline | 5.77 / 6.67 | 1.000 | yes |"),
            "{table}"
        );
        // Pooled, floor 0.5 is no worse, but its second joint is: that joint keeps the baseline.
        assert!(
            table.contains("| 0.50 | 5.77 / 6.50 | 1.000 | yes |"),
            "{table}"
        );
        assert!(
            table.contains("| **per joint (chosen)** | 5.48 / 6.33 | 0.949 | yes |"),
            "{table}"
        );
        assert!(
            table.contains("floors per joint: neck 0.50, l_knee 1.00"),
            "{table}"
        );
        assert_eq!(choice.floors_text(), "0.5,1");
        assert_eq!(choice.to_json()["floors"], json!([0.5, 1.0]));
    }
}
