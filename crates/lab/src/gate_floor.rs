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
//!    *every* set and, with a confidence `c > 0`, the gain is not a matter of a few trials:
//!    the lower `1 − c` quantile of the joint's squared-error gain over the baseline,
//!    resampling the set's trials with replacement ([`BOOTSTRAP_RESAMPLES`] times, a fixed
//!    seed), is at or above 0 (none kept: the floor is 1, the baseline);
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
//!
//! Rule 2 on the mean alone keeps a network for a gain smaller than the spread between one
//! group of trials and the next, so on new motion the joint can come out worse. The
//! confidence is a hyper-parameter, chosen per model on its validation trials
//! ([`auto_confidence`]) by [`split_half_study`]: choose the floors on the validation trials
//! of the odd-numbered subjects at each of [`STUDY_CONFIDENCES`], count the sets worse than
//! the baseline on those of the even-numbered ones (whose CMU clips differ) and the other
//! way round, and take the confidence with the fewest, then the lowest mean RMSE relative
//! to the baseline there, then the lowest confidence.

use std::path::{Path, PathBuf};

use mocap_infer::{OnnxModel, Split, keys, with_metadata};
use mocap_pipeline::EstimatorKind;
use mocap_service::EstimatorChoice;
use rand::RngExt;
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
    /// Rule 2's confidence in [0, 1): 0 is the mean rule (pooled sums at or below the
    /// baseline's), `c > 0` also needs the bootstrap's lower `1 − c` quantile of the gain
    /// at or above 0. `None`: [`auto_confidence`].
    pub confidence: Option<f64>,
}

/// The confidences [`split_half_study`] compares.
pub const STUDY_CONFIDENCES: [f64; 5] = [0.0, 0.5, 0.75, 0.9, 0.95];

/// Resamples of a set's trials behind rule 2's lower quantile.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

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
    /// Per joint, joint order: the sums over the trials.
    pub joints: Vec<JointSums>,
    /// Per trial (the set's file order), per joint.
    pub trials: Vec<Vec<JointSums>>,
}

/// One trial's per-joint sums from its evaluation.
fn trial_sums(report: &EvalReport) -> Vec<JointSums> {
    report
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
        .collect()
}

impl Score {
    /// The pooled score of trials (each per joint); `None` without a valid joint-frame.
    pub fn from_trials(trials: Vec<Vec<JointSums>>) -> Option<Self> {
        let count = trials.first()?.len();
        let joints: Vec<JointSums> = (0..count)
            .map(|j| JointSums {
                squared: trials.iter().map(|t| t[j].squared).sum(),
                absolute: trials.iter().map(|t| t[j].absolute).sum(),
                valid: trials.iter().map(|t| t[j].valid).sum(),
            })
            .collect();
        let angles = 3.0 * joints.iter().map(|j| j.valid).sum::<u64>() as f64;
        (angles > 0.0).then(|| Self {
            rmse_deg: (joints.iter().map(|j| j.squared).sum::<f64>() / angles).sqrt(),
            mae_deg: joints.iter().map(|j| j.absolute).sum::<f64>() / angles,
            joints,
            trials,
        })
    }

    /// The score of the trials `keep` picks (in order).
    fn subset(&self, keep: &[bool]) -> Option<Self> {
        let trials = self
            .trials
            .iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(t, _)| t.clone())
            .collect();
        Self::from_trials(trials)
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
    /// Each trial's subject number (`files` order): the split-half study's halves.
    pub subjects: Vec<u32>,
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
    /// Rule 2's confidence.
    pub confidence: f64,
    /// Whether the confidence was chosen by [`auto_confidence`] (else given).
    pub auto: bool,
    /// The chosen floor per joint (rules 2 and 3).
    pub floors: Vec<f64>,
    /// The model with the chosen floors, per set.
    pub chosen: Vec<Score>,
    /// [`split_half_study`] over [`STUDY_CONFIDENCES`].
    pub study: Vec<StudyRow>,
}

/// Rules 2 and 3: per joint, the floor whose gain holds in every set (rule 2, with
/// `confidence`) with the lowest sum over the garments of the joint's squared errors
/// relative to the baseline's over all joints; 1 (the baseline) where no floor holds.
pub fn select(sets: &[ValidationSet], rows: &[FloorRow], confidence: f64) -> Vec<f64> {
    let joints = sets.first().map_or(0, |s| s.baseline.joints.len());
    // Each set's share of its garment's pooled baseline squared error.
    let garment_total = |preset: &str| -> f64 {
        sets.iter()
            .filter(|s| s.preset == preset)
            .map(|s| s.baseline.squared_total())
            .sum()
    };
    let totals: Vec<f64> = sets.iter().map(|s| garment_total(&s.preset)).collect();
    let draws: Vec<Vec<Vec<u32>>> = if confidence > 0.0 {
        sets.iter().map(resample_counts).collect()
    } else {
        vec![Vec::new(); sets.len()]
    };
    (0..joints)
        .map(|joint| {
            rows.iter()
                .filter(|row| {
                    row.scores
                        .iter()
                        .zip(sets)
                        .zip(&draws)
                        .all(|((s, set), d)| gain_holds(s, &set.baseline, joint, confidence, d))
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

/// [`BOOTSTRAP_RESAMPLES`] draws of a set's trials with replacement, each as how often it
/// draws every trial; seeded by the set's garment and source, so a choice repeats.
fn resample_counts(set: &ValidationSet) -> Vec<Vec<u32>> {
    let trials = set.baseline.trials.len();
    let label = format!("gate-floor bootstrap {} {}", set.preset, set.source);
    let mut rng = mocap_sim::seed::stream(0, &label, 0);
    (0..BOOTSTRAP_RESAMPLES)
        .map(|_| {
            let mut counts = vec![0u32; trials];
            for _ in 0..trials {
                counts[rng.random_range(0..trials)] += 1;
            }
            counts
        })
        .collect()
}

/// Rule 2 for one joint in one set: the model's pooled sums at or below the baseline's and,
/// with `confidence > 0`, the lower `1 − confidence` quantile over `draws` of the squared
/// error the model saves at or above 0.
fn gain_holds(
    model: &Score,
    baseline: &Score,
    joint: usize,
    confidence: f64,
    draws: &[Vec<u32>],
) -> bool {
    if !model.joints[joint].at_or_below(&baseline.joints[joint]) {
        return false;
    }
    if confidence <= 0.0 || draws.is_empty() {
        return true;
    }
    let saved: Vec<f64> = model
        .trials
        .iter()
        .zip(&baseline.trials)
        .map(|(m, b)| b[joint].squared - m[joint].squared)
        .collect();
    let mut gains: Vec<f64> = draws
        .iter()
        .map(|counts| {
            counts
                .iter()
                .zip(&saved)
                .map(|(&k, s)| f64::from(k) * s)
                .sum()
        })
        .collect();
    let rank = (((1.0 - confidence) * gains.len() as f64) as usize).min(gains.len() - 1);
    let (_, quantile, _) = gains.select_nth_unstable_by(rank, f64::total_cmp);
    *quantile >= 0.0
}

/// One confidence in [`split_half_study`]: what the floors chosen on one half of the
/// validation subjects do on the other half, summed over the two ways round.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRow {
    /// Rule 2's confidence.
    pub confidence: f64,
    /// Joints given to the network (floor below 1), over the two fits.
    pub kept: usize,
    /// (kept joint, set) pairs checked on the other half.
    pub checked: usize,
    /// Of those, the pairs where the joint's squared or absolute sum is above the baseline's.
    pub worse_joints: usize,
    /// Sets checked on the other half (twice the sets).
    pub sets: usize,
    /// Of those, the sets whose pooled RMSE or MAE is above the baseline's.
    pub worse_sets: usize,
    /// Mean of `RMSE / RMSE_baseline` over the sets checked.
    pub ratio: f64,
}

/// The split-half study behind the confidence: for each confidence, choose the floors on
/// the validation trials of the odd-numbered subjects and score them on the even-numbered
/// ones, and the other way round (whole subjects, so also whole CMU takes: a take is played
/// by two subjects of one parity). Sets without trials in both halves are left out.
pub fn split_half_study(
    sets: &[ValidationSet],
    rows: &[FloorRow],
    confidences: &[f64],
) -> Vec<StudyRow> {
    let halves: Vec<[Vec<bool>; 2]> = sets
        .iter()
        .map(|set| {
            let odd: Vec<bool> = set.subjects.iter().map(|s| s % 2 == 1).collect();
            let even = odd.iter().map(|o| !o).collect();
            [odd, even]
        })
        .collect();
    let both: Vec<usize> = (0..sets.len())
        .filter(|&i| halves[i].iter().all(|h| h.iter().any(|&k| k)))
        .collect();
    let half_of = |h: usize| -> Option<(Vec<ValidationSet>, Vec<FloorRow>)> {
        let part = |i: usize, score: &Score| score.subset(&halves[i][h]);
        let fit_sets = both
            .iter()
            .map(|&i| {
                Some(ValidationSet {
                    baseline: part(i, &sets[i].baseline)?,
                    files: Vec::new(),
                    subjects: Vec::new(),
                    ..sets[i].clone()
                })
            })
            .collect::<Option<Vec<_>>>()?;
        let fit_rows = rows
            .iter()
            .map(|row| {
                Some(FloorRow {
                    floor: row.floor,
                    scores: both
                        .iter()
                        .map(|&i| part(i, &row.scores[i]))
                        .collect::<Option<Vec<_>>>()?,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some((fit_sets, fit_rows))
    };
    let (Some(odd), Some(even)) = (half_of(0), half_of(1)) else {
        return Vec::new();
    };
    confidences
        .iter()
        .map(|&confidence| {
            let mut row = StudyRow {
                confidence,
                kept: 0,
                checked: 0,
                worse_joints: 0,
                sets: 0,
                worse_sets: 0,
                ratio: 0.0,
            };
            for ((fit_sets, fit_rows), (check_sets, check_rows)) in [(&odd, &even), (&even, &odd)] {
                let floors = select(fit_sets, fit_rows, confidence);
                row.kept += floors.iter().filter(|&&f| f < 1.0).count();
                for (i, set) in check_sets.iter().enumerate() {
                    let Some(score) = with_floors(check_rows, i, &set.baseline, &floors) else {
                        continue;
                    };
                    for (joint, floor) in floors.iter().enumerate() {
                        if *floor < 1.0 {
                            row.checked += 1;
                            let j = &score.joints[joint];
                            row.worse_joints +=
                                usize::from(!j.at_or_below(&set.baseline.joints[joint]));
                        }
                    }
                    row.sets += 1;
                    row.worse_sets += usize::from(!score.at_or_below(&set.baseline));
                    row.ratio += score.rmse_deg / set.baseline.rmse_deg;
                }
            }
            row.ratio /= row.sets.max(1) as f64;
            row
        })
        .collect()
}

/// The confidence [`split_half_study`] favours: the fewest sets worse than the baseline on
/// the other half, then the lowest mean RMSE relative to the baseline there, then the
/// lowest confidence. Without a study (no set has trials of both halves), the most cautious
/// of [`STUDY_CONFIDENCES`].
pub fn auto_confidence(study: &[StudyRow]) -> f64 {
    study
        .iter()
        .min_by(|a, b| {
            a.worse_sets
                .cmp(&b.worse_sets)
                .then(a.ratio.total_cmp(&b.ratio))
                .then(a.confidence.total_cmp(&b.confidence))
        })
        .map_or(STUDY_CONFIDENCES[STUDY_CONFIDENCES.len() - 1], |row| {
            row.confidence
        })
}

/// Set `set`'s score with each joint at its own floor, from the rows' per-trial sums (a
/// joint's floor changes only that joint's answer; a floor without a row is 1, the
/// `baseline`); `None` without a valid joint-frame.
fn with_floors(rows: &[FloorRow], set: usize, baseline: &Score, floors: &[f64]) -> Option<Score> {
    let per_joint: Vec<&Score> = floors
        .iter()
        .map(|&floor| {
            rows.iter()
                .find(|r| r.floor == floor)
                .map_or(baseline, |r| &r.scores[set])
        })
        .collect();
    let trials = (0..baseline.trials.len())
        .map(|t| {
            per_joint
                .iter()
                .enumerate()
                .map(|(joint, score)| score.trials[t][joint])
                .collect()
        })
        .collect();
    Score::from_trials(trials)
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
        text += &format!(
            "\nfloors per joint (confidence {}{}): {}\n",
            self.confidence,
            if self.auto {
                ", chosen by the split-half check below"
            } else {
                ""
            },
            floors.join(", ")
        );
        if !self.study.is_empty() {
            text += "\nSplit-half check of the rule (floors chosen on the odd-numbered validation \
                     subjects, scored on the even-numbered ones, and the other way round):\n\n\
                     | confidence | joints kept | kept joint · set worse than the baseline | \
                     sets worse than the baseline | mean RMSE / baseline |\n|---|---|---|---|---|\n";
            for row in &self.study {
                text += &format!(
                    "| {} | {} | {} of {} | {} of {} | {:.3} |\n",
                    row.confidence,
                    row.kept,
                    row.worse_joints,
                    row.checked,
                    row.worse_sets,
                    row.sets,
                    row.ratio
                );
            }
        }
        text
    }

    /// The sweep as JSON (what the model's `mocap.io.gate_floor.selection` holds).
    pub fn to_json(&self) -> serde_json::Value {
        json!({
            "rule": "per joint, on the validation trials of every benchmark: the floors whose \
                     squared and absolute error sums are at or below the baseline's on every \
                     one and, with a confidence c > 0, whose bootstrap lower 1 - c quantile \
                     of the squared-error gain (trials resampled) is at or above 0 (none: 1, \
                     the baseline), then the lowest sum over benchmarks of the joint's \
                     squared errors over the baseline's of all joints",
            "confidence": self.confidence,
            "confidence_rule": if self.auto {
                "auto: of the split-half check's confidences, the fewest sets worse than the \
                 baseline on the other half, then the lowest mean RMSE / baseline there, \
                 then the lowest confidence"
            } else {
                "given"
            },
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES,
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
            "split_half": self.study.iter().map(|row| json!({
                "confidence": row.confidence,
                "kept": row.kept,
                "checked": row.checked,
                "worse_joints": row.worse_joints,
                "sets": row.sets,
                "worse_sets": row.worse_sets,
                "ratio": row.ratio,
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
    if let Some(bad) = options.confidence.filter(|c| !(0.0..1.0).contains(c)) {
        return Err(LabError::Setting(format!(
            "confidence {bad} is not in [0, 1)"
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
            subjects: set.subjects.clone(),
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
    let study = split_half_study(&sets, &rows, &STUDY_CONFIDENCES);
    let confidence = options
        .confidence
        .unwrap_or_else(|| auto_confidence(&study));
    let chosen_floors = select(&sets, &rows, confidence);

    // The model with the chosen floors, scored as it will ship.
    let text = floors_text(&chosen_floors);
    let chosen_model = scratch.model(&model_bytes, &text, &options.model)?;
    let chosen = evaluate_grid(&pool, &validation, &[Some(&chosen_model)], kind)?;
    let choice = GateFloorChoice {
        joints,
        sets,
        rows,
        confidence,
        auto: options.confidence.is_none(),
        floors: chosen_floors,
        chosen: chosen
            .grid
            .into_iter()
            .map(|mut row| row.remove(0))
            .collect(),
        study,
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
    // One job per (set, trial, model), in that order: rule 2's bootstrap needs each trial.
    let jobs: Vec<(usize, usize, usize)> = sets
        .iter()
        .enumerate()
        .flat_map(|(set, files)| {
            (0..files.files.len())
                .flat_map(move |trial| (0..models.len()).map(move |model| (set, trial, model)))
        })
        .collect();
    let reports: Vec<EvalReport> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|&(set, trial, model)| {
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
                evaluate_files(std::slice::from_ref(&sets[set].files[trial]), &estimator)
            })
            .collect::<Result<_, _>>()
    })?;
    let names = reports[0]
        .errors
        .joints
        .iter()
        .map(|j| j.joint.clone())
        .collect();
    let mut trials: Vec<Vec<Vec<Vec<JointSums>>>> = sets
        .iter()
        .map(|set| vec![Vec::with_capacity(set.files.len()); models.len()])
        .collect();
    for (&(set, _, model), report) in jobs.iter().zip(&reports) {
        trials[set][model].push(trial_sums(report));
    }
    let grid = trials
        .into_iter()
        .zip(sets)
        .map(|(per_model, set)| {
            per_model
                .into_iter()
                .map(|t| {
                    Score::from_trials(t).ok_or_else(|| LabError::Input {
                        path: set.dir.clone(),
                        message: "no valid joint-frame in the validation trials".into(),
                    })
                })
                .collect::<Result<Vec<_>, _>>()
        })
        .collect::<Result<_, _>>()?;
    Ok(Grid { names, grid })
}

/// One benchmark's validation trials of one motion source.
struct ValidationFiles {
    dir: PathBuf,
    preset: String,
    source: String,
    files: Vec<PathBuf>,
    subjects: Vec<u32>,
}

/// The validation trials of a benchmark folder, by motion source (in name order).
fn validation_trials(dir: &Path) -> Result<Vec<ValidationFiles>, LabError> {
    let mut by_source: std::collections::BTreeMap<String, Vec<(PathBuf, u32)>> = Default::default();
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
            let subject = info.subject.parse().map_err(|_| LabError::Input {
                path: file.clone(),
                message: format!("the trial's subject {:?} is not a number", info.subject),
            })?;
            by_source.entry(source).or_default().push((file, subject));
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
        .map(|(source, trials)| {
            let (files, subjects) = trials.into_iter().unzip();
            ValidationFiles {
                dir: dir.to_path_buf(),
                preset: preset.clone(),
                source,
                files,
                subjects,
            }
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

    /// One trial's sums with two joints; `(squared, absolute)` per joint over 10 frames each.
    fn trial(joints: [(f64, f64); 2]) -> Vec<JointSums> {
        joints
            .iter()
            .map(|&(squared, absolute)| JointSums {
                squared,
                absolute,
                valid: 10,
            })
            .collect()
    }

    /// A score of one trial.
    fn score(joints: [(f64, f64); 2]) -> Score {
        Score::from_trials(vec![trial(joints)]).unwrap()
    }

    /// A score of trials whose first joint has these squared sums (absolute: a tenth) and
    /// whose second joint is `second` / a tenth of it in each.
    fn trials_with(first: &[f64], second: f64) -> Score {
        let each = |&sq: &f64| trial([(sq, sq / 10.0), (second, second / 10.0)]);
        Score::from_trials(first.iter().map(each).collect()).unwrap()
    }

    /// [`trials_with`] with the second joint at 100.
    fn trials(first: &[f64]) -> Score {
        trials_with(first, 100.0)
    }

    fn set(preset: &str, baseline: Score) -> ValidationSet {
        let subjects = (1..=baseline.trials.len() as u32).collect();
        ValidationSet {
            dir: PathBuf::from(preset),
            preset: preset.into(),
            source: "pattern".into(),
            files: Vec::new(),
            subjects,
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
        assert_eq!(select(&sets, &rows, 0.0), [0.3, 0.0]);
        // No safe floor for joint 0: the baseline (1).
        assert_eq!(
            select(&sets, &[rows[0].clone(), rows[2].clone()], 0.0),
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
        assert_eq!(select(&sets, &tie, 0.0), [0.3, 0.3]);
    }

    #[test]
    fn a_gain_that_rests_on_one_trial_holds_on_the_mean_and_not_with_confidence() {
        let sets = [set("loose", trials(&[200.0; 10]))];
        let baseline = FloorRow {
            floor: 1.0,
            scores: vec![sets[0].baseline.clone()],
        };
        // One trial saves 100, the nine others each lose 5: pooled 55 better.
        let mut lumpy = vec![205.0; 10];
        lumpy[0] = 100.0;
        let one_trial = FloorRow {
            floor: 0.0,
            scores: vec![trials(&lumpy)],
        };
        let rows = [one_trial, baseline.clone()];
        assert_eq!(select(&sets, &rows, 0.0)[0], 0.0);
        // Without the first trial, a resample is 50 worse: one in three draws leaves it out.
        assert_eq!(select(&sets, &rows, 0.5)[0], 0.0);
        assert_eq!(select(&sets, &rows, 0.9)[0], 1.0);
        // Every trial saves 5: the gain holds at any confidence.
        let steady = FloorRow {
            floor: 0.0,
            scores: vec![trials(&[195.0; 10])],
        };
        assert_eq!(select(&sets, &[steady, baseline], 0.95)[0], 0.0);
    }

    #[test]
    fn the_split_half_study_scores_the_floors_of_each_half_on_the_other() {
        // Subjects 1-4: the network saves 50 on odd subjects and loses 20 on even ones.
        let sets = vec![set("loose", trials(&[200.0; 4]))];
        let rows = vec![
            FloorRow {
                floor: 0.0,
                scores: vec![trials_with(&[150.0, 220.0, 150.0, 220.0], 110.0)],
            },
            FloorRow {
                floor: 1.0,
                scores: vec![sets[0].baseline.clone()],
            },
        ];
        // Pooled, the network is better: the whole set keeps it.
        assert_eq!(select(&sets, &rows, 0.0), [0.0, 1.0]);
        let study = split_half_study(&sets, &rows, &[0.0]);
        let [row] = study.as_slice() else {
            panic!("{study:?}")
        };
        // Chosen on the odd half it is kept and worse on the even half; chosen on the even
        // half it is not kept. Joint 1 is never kept.
        assert_eq!((row.kept, row.checked, row.worse_joints), (1, 1, 1));
        assert_eq!((row.sets, row.worse_sets), (2, 1));
        // Even half: 220 against 200 on joint 0, joint 1 the baseline's; odd half: the baseline.
        let worse = ((220.0_f64 + 100.0) / (200.0 + 100.0)).sqrt();
        assert!((row.ratio - (worse + 1.0) / 2.0).abs() < 1e-12, "{row:?}");
        // Without the floor-1 row a joint left to the baseline scores as the baseline.
        assert_eq!(split_half_study(&sets, &rows[..1], &[0.0]), study);
    }

    #[test]
    fn auto_takes_the_fewest_sets_worse_then_the_lowest_ratio_then_the_lowest_confidence() {
        let row = |confidence, worse_sets, ratio| StudyRow {
            confidence,
            kept: 0,
            checked: 0,
            worse_joints: 0,
            sets: 24,
            worse_sets,
            ratio,
        };
        // The mean rule gains most but is worse on the other half more often.
        let study = [row(0.0, 2, 0.70), row(0.5, 1, 0.75), row(0.9, 1, 0.80)];
        assert_eq!(auto_confidence(&study), 0.5);
        let tie = [row(0.0, 1, 0.75), row(0.5, 1, 0.75), row(0.9, 0, 1.0)];
        assert_eq!(auto_confidence(&tie), 0.9);
        assert_eq!(auto_confidence(&tie[..2]), 0.0);
        // No study: the most cautious.
        assert_eq!(auto_confidence(&[]), 0.95);
    }

    #[test]
    fn the_table_shows_the_baseline_every_floor_and_the_chosen_floors() {
        let sets = vec![set("loose", score([(1000.0, 200.0), (1000.0, 200.0)]))];
        let rows = vec![FloorRow {
            floor: 0.5,
            scores: vec![score([(800.0, 180.0), (1200.0, 210.0)])],
        }];
        let floors = select(&sets, &rows, 0.0);
        assert_eq!(floors, [0.5, 1.0]);
        let choice = GateFloorChoice {
            joints: vec!["neck".into(), "l_knee".into()],
            chosen: vec![score([(800.0, 180.0), (1000.0, 200.0)])],
            confidence: 0.0,
            auto: false,
            floors,
            sets,
            rows,
            study: Vec::new(),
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
            table.contains("floors per joint (confidence 0): neck 0.50, l_knee 1.00"),
            "{table}"
        );
        assert_eq!(choice.floors_text(), "0.5,1");
        assert_eq!(choice.to_json()["floors"], json!([0.5, 1.0]));
    }
}
