//! `mocapd eval` and `mocapd dataset`: recordings with ground truth (`/truth/*`, as
//! `mocapd simulate` writes them) replayed through the real pipeline, scored against the
//! truth or written out as training data.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use mocap_infer::{Split, TrialInfo, assign_seen_splits, default_category};
use mocap_kinematics::from_wxyz;
use mocap_pipeline::Pipeline;
use mocap_recording::replay::ReplayInput;
use mocap_recording::truth::TruthJoints;
use mocap_recording::{RecordingReader, topic};
use mocap_service::EstimatorChoice;

use crate::LabError;
use crate::dataset_export::{DatasetExport, TrialOutcome};
use crate::evaluate::{EvalReport, Evaluation, JointTruth, TrialEvent, evaluate_recording};
use crate::splits::is_unseen;

/// The datagrams and joint truth of a recording, in log-time order.
pub fn recording_events(
    reader: &RecordingReader,
) -> Result<impl Iterator<Item = Result<TrialEvent, LabError>> + '_, LabError> {
    let path = reader.path().to_path_buf();
    let messages = reader.messages(Some(&[
        topic::GARMENT_DATAGRAM.name,
        topic::TRUTH_JOINTS.name,
    ]))?;
    Ok(messages.map(move |message| {
        let message = message?;
        if &*message.topic == topic::GARMENT_DATAGRAM.name {
            return Ok(TrialEvent::Datagram {
                receive_ns: message.publish_time_ns,
                bytes: message.data,
            });
        }
        let bad = |message: String| LabError::Input {
            path: path.clone(),
            message,
        };
        let joints: TruthJoints = serde_json::from_slice(&message.data)
            .map_err(|e| bad(format!("a /truth/joints message does not parse: {e}")))?;
        let q_parent_child = joints
            .joints
            .iter()
            .map(|j| from_wxyz(j.q_parent_child))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| {
                bad(format!(
                    "a /truth/joints rotation is not a unit quaternion: {e}"
                ))
            })?;
        Ok(TrialEvent::Truth(JointTruth {
            time_ns: joints.time_ns,
            q_parent_child,
        }))
    }))
}

/// Recordings named on the command line: files, or folders whose `*.mcap` files are taken
/// in name order (a benchmark folder).
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, LabError> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .map_err(|source| LabError::Io {
                    path: input.clone(),
                    action: "list",
                    source,
                })?
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(LabError::Input {
                    path: input.clone(),
                    message: "holds no .mcap recordings".into(),
                });
            }
            files.extend(found);
        } else if input.is_file() {
            files.push(input.clone());
        } else {
            return Err(LabError::Input {
                path: input.clone(),
                message: "no such file or folder".into(),
            });
        }
    }
    Ok(files)
}

/// `mocapd eval`.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Recordings with ground truth (files, or folders of them).
    pub inputs: Vec<PathBuf>,
    /// Also write the figures as JSON (overall under `overall.rmse_deg`, `overall.mae_deg`,
    /// `overall.geodesic_deg`).
    pub json: Option<PathBuf>,
    /// The estimator (default: each recording's own, the baseline for simulated ones).
    pub estimator: EstimatorChoice,
}

/// Replay and score every recording; write the JSON if asked; the report, for the table.
pub fn eval(options: &EvalOptions) -> Result<EvalReport, LabError> {
    let report = evaluate_files(&expand_inputs(&options.inputs)?, &options.estimator)?;
    if let Some(path) = &options.json {
        let text = serde_json::to_string_pretty(&report.to_json()).expect("serialisable");
        std::fs::write(path, text + "\n").map_err(|source| LabError::Io {
            path: path.clone(),
            action: "write",
            source,
        })?;
    }
    Ok(report)
}

/// Pool the evaluation of `files` with `estimator` (each recording with the pipeline
/// settings and skeleton it was made with).
pub fn evaluate_files(
    files: &[PathBuf],
    estimator: &EstimatorChoice,
) -> Result<EvalReport, LabError> {
    let mut total: Option<Evaluation> = None;
    for file in files {
        let input = ReplayInput::open(file)?;
        if input.reader().message_count(topic::TRUTH_JOINTS.name) == 0 {
            return Err(LabError::Input {
                path: file.clone(),
                message: "has no /truth/joints: only simulated recordings can be scored".into(),
            });
        }
        let model = estimator.for_recording(input.estimator.as_ref(), &input.skeleton)?;
        let mut pipeline = Pipeline::new(
            input.settings.clone(),
            input.skeleton.clone(),
            model.estimator,
        )?;
        let evaluation = total.get_or_insert_with(|| Evaluation::for_skeleton(&input.skeleton));
        evaluate_recording::<LabError>(
            &mut pipeline,
            recording_events(input.reader())?,
            evaluation,
        )
        .map_err(|e| e.context(format!("evaluating {}", file.display())))?;
    }
    let evaluation = total.ok_or_else(|| LabError::Setting("no recordings given".into()))?;
    Ok(evaluation.report())
}

/// `mocapd dataset`.
#[derive(Debug, Clone)]
pub struct DatasetOptions {
    /// Simulated recordings (files, or folders such as `mocapd simulate --benchmark`'s).
    pub inputs: Vec<PathBuf>,
    /// Output folder (created; must not hold a dataset yet).
    pub out: PathBuf,
    /// Seed of the 64/16/20 train/validation/test split of the seen trials of recordings
    /// whose `trial` metadata names no split (benchmarks made before the split planner).
    pub split_seed: u64,
}

/// Export every recording's frames as training data, with progress and a clean stop.
///
/// Each trial's split and category come from its recording's `trial` metadata (`split`:
/// `train | validation | test`, `category`), as the benchmark planner writes them; every
/// metadata key is copied into the manifest entry. A recording without a `split` (an older
/// benchmark) is split by the old rule: [`is_unseen`] trials are `test`, categorised
/// `test_arbitrary`, `test_cmu` or `test_subjects`; the others are split 64/16/20 by
/// [`assign_seen_splits`] with `split_seed` into `train`, `validation` and `test`
/// (`test_seen`). When the inputs hold more than one garment preset, every trial id is
/// prefixed by its preset (`tight_train_s001_…`), since each benchmark plans the same ids.
pub fn dataset(args: &DatasetOptions, stop: &AtomicBool) -> Result<bool, LabError> {
    let files = expand_inputs(&args.inputs)?;
    let mut infos = Vec::with_capacity(files.len());
    let mut planned = Vec::with_capacity(files.len());
    for file in &files {
        let (info, recorded_split) = trial_info(file)?;
        infos.push(info);
        planned.push(recorded_split);
    }
    // Benchmarks of several garment presets in one dataset (a model for every garment):
    // their planners give the same trial ids, so each id is prefixed by its preset.
    let presets: std::collections::BTreeSet<&str> =
        infos.iter().map(|i| i.preset.as_str()).collect();
    if presets.len() > 1 {
        for info in &mut infos {
            info.trial_id = format!("{}_{}", info.preset, info.trial_id);
        }
    }
    let unassigned: Vec<String> = infos
        .iter()
        .zip(&planned)
        .filter(|(info, planned)| !**planned && info.split == Split::Train)
        .map(|(info, _)| info.trial_id.clone())
        .collect();
    let seen: Vec<&str> = unassigned.iter().map(String::as_str).collect();
    let splits = assign_seen_splits(&seen, args.split_seed);
    let mut assigned = seen
        .iter()
        .map(|s| s.to_string())
        .zip(splits)
        .collect::<std::collections::HashMap<_, _>>();
    for info in &mut infos {
        if let Some(split) = assigned.remove(&info.trial_id) {
            info.split = split;
            info.category = default_category(split).to_owned();
        }
    }
    let first = ReplayInput::open(&files[0])?;
    let mut export = DatasetExport::create(&args.out, &first.skeleton, first.settings.clone())?;
    let bar = indicatif::ProgressBar::new(files.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} trials {msg} [{elapsed} < {eta}]",
        )
        .expect("valid template"),
    );
    let (mut frames, mut valid, mut uncalibrated) = (0usize, 0usize, 0usize);
    for (file, info) in files.iter().zip(infos) {
        let input = ReplayInput::open(file)?;
        let outcome = export
            .add_trial(
                info,
                &input.skeleton,
                recording_events(input.reader())?,
                stop,
            )
            .map_err(|e| LabError::from(e).context(format!("exporting {}", file.display())))?;
        match outcome {
            TrialOutcome::Written(summary) => {
                frames += summary.frames;
                valid += summary.valid_frames;
                if summary.calibration.is_none() {
                    uncalibrated += 1;
                    bar.println(format!(
                        "note: {} never calibrated; it adds no rows",
                        summary.trial_id
                    ));
                }
                bar.set_message(format!("· {frames} frames"));
                bar.inc(1);
            }
            TrialOutcome::Interrupted => break,
        }
    }
    bar.finish_and_clear();
    let summary = export.finish()?;
    eprintln!(
        "dataset {}: {} trials ({uncalibrated} never calibrated), {frames} frames ({valid} valid), features spec {}, manifest {}{}",
        summary.dir.display(),
        summary.trials.len(),
        &summary.spec_hash[..12],
        &summary.manifest_hash[..12],
        if summary.interrupted {
            " (interrupted: the manifest lists the finished trials)"
        } else {
            ""
        }
    );
    Ok(!summary.interrupted)
}

/// A recording's trial description from its `trial` metadata (as `mocapd simulate`
/// writes it), and whether the metadata named its split. Without one, a seen trial is
/// `Train` until [`dataset`] assigns the seeded split, and an unseen one is `Test` with the
/// category of why it is unseen.
pub(crate) fn trial_info(file: &Path) -> Result<(TrialInfo, bool), LabError> {
    let reader = RecordingReader::open(file)?;
    let bad = |message: String| LabError::Input {
        path: file.to_path_buf(),
        message,
    };
    let trial = reader
        .metadata(topic::metadata::TRIAL)
        .ok_or_else(|| bad("has no `trial` metadata: it is not a simulated recording".into()))?;
    let field = |key: &str| {
        trial
            .get(key)
            .cloned()
            .ok_or_else(|| bad(format!("the trial metadata has no `{key}`")))
    };
    let subject = field("subject")?;
    let mut motion = field("motion")?;
    let kind = motion.clone();
    if motion == "bvh" {
        // Keep the clip's name for the report; the split rule only needs "bvh".
        if let Some(clip) = trial.get("bvh_file") {
            let stem = Path::new(clip)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            motion = format!("bvh:{stem}");
        }
    }
    let planned = trial.get("split");
    let (split, category) = match planned {
        Some(name) => {
            let split = Split::parse(name).ok_or_else(|| {
                bad(format!(
                    "the trial metadata has split {name:?}; expected train, validation or test"
                ))
            })?;
            let category = trial
                .get("category")
                .cloned()
                .unwrap_or_else(|| default_category(split).to_owned());
            (split, category)
        }
        None if is_unseen(&subject, &kind) => {
            let category = match kind.as_str() {
                "arbitrary" => "test_arbitrary",
                "bvh" => "test_cmu",
                _ => "test_subjects",
            };
            (Split::Test, category.to_owned())
        }
        None => (Split::Train, default_category(Split::Train).to_owned()),
    };
    let info = TrialInfo {
        trial_id: field("trial_id")?,
        subject,
        motion,
        preset: field("looseness")?,
        seed: field("seed")?
            .parse()
            .map_err(|_| bad("bad seed in the trial metadata".into()))?,
        split,
        category,
        metadata: trial.clone(),
    };
    Ok((info, planned.is_some()))
}
