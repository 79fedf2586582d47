//! `mocapd eval` and `mocapd dataset`: recordings with ground truth (`/truth/*`, as
//! `mocapd simulate` writes them) replayed through the real pipeline, scored against the
//! truth or written out as training data.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use mocap_infer::{Split, TrialInfo, assign_seen_splits};
use mocap_kinematics::from_wxyz;

use crate::cli::{EstimatorArgs, build_estimator};
use crate::dataset_export::{DatasetExport, TrialOutcome};
use crate::evaluate::{Evaluation, JointTruth, TrialEvent, evaluate_recording};
use crate::pipeline::Pipeline;
use crate::recording::truth::TruthJoints;
use crate::recording::{RecordingReader, topic};
use crate::replay::ReplayInput;

/// The datagrams and joint truth of a recording, in log-time order.
pub fn recording_events(
    reader: &RecordingReader,
) -> anyhow::Result<impl Iterator<Item = anyhow::Result<TrialEvent>> + '_> {
    let path = reader.path().to_path_buf();
    let messages = reader.messages(Some(&[
        topic::GARMENT_DATAGRAM.name,
        topic::TRUTH_JOINTS.name,
    ]))?;
    Ok(messages.map(move |message| {
        let message = message?;
        if &*message.topic == topic::GARMENT_DATAGRAM.name {
            return Ok(TrialEvent::Datagram {
                receive_ns: message.log_time_ns,
                bytes: message.data,
            });
        }
        let joints: TruthJoints = serde_json::from_slice(&message.data).with_context(|| {
            format!("{}: a /truth/joints message does not parse", path.display())
        })?;
        let q_parent_child = joints
            .joints
            .iter()
            .map(|j| from_wxyz(j.q_parent_child))
            .collect::<Result<Vec<_>, _>>()
            .with_context(|| {
                format!(
                    "{}: a /truth/joints rotation is not a unit quaternion",
                    path.display()
                )
            })?;
        Ok(TrialEvent::Truth(JointTruth {
            time_ns: joints.time_ns,
            q_parent_child,
        }))
    }))
}

/// Recordings named on the command line: files, or folders whose `*.mcap` files are taken
/// in name order (a benchmark folder).
pub fn expand_inputs(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("cannot list {}", input.display()))?
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                .collect();
            found.sort();
            if found.is_empty() {
                anyhow::bail!("{} holds no .mcap recordings", input.display());
            }
            files.extend(found);
        } else if input.is_file() {
            files.push(input.clone());
        } else {
            anyhow::bail!("{}: no such file or folder", input.display());
        }
    }
    Ok(files)
}

/// `mocapd eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Recordings with ground truth (files, or folders of them).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Also write the figures as JSON (overall under `overall.rmse_deg`, `overall.mae_deg`,
    /// `overall.geodesic_deg`).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// The estimator.
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

/// Replay and score every recording; print the table, write the JSON.
pub fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    let report = evaluate_files(&expand_inputs(&args.inputs)?, &args.estimator)?;
    println!("{}", report.to_table());
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json()).expect("serialisable");
        std::fs::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

/// Pool the evaluation of `files` with the estimator of `estimator` (each recording with the
/// pipeline settings and skeleton it was made with).
pub fn evaluate_files(
    files: &[PathBuf],
    estimator: &EstimatorArgs,
) -> anyhow::Result<crate::evaluate::EvalReport> {
    let mut total: Option<Evaluation> = None;
    for file in files {
        let input = ReplayInput::open(file)?;
        if input.reader().message_count(topic::TRUTH_JOINTS.name) == 0 {
            anyhow::bail!(
                "{} has no /truth/joints: only simulated recordings can be scored",
                file.display()
            );
        }
        let mut config = input.config.clone();
        estimator.apply(&mut config);
        let model = build_estimator(&config, &input.skeleton)?;
        let mut pipeline =
            Pipeline::new(config.pipeline_settings(), input.skeleton.clone(), model)?;
        let evaluation = total.get_or_insert_with(|| Evaluation::for_skeleton(&input.skeleton));
        evaluate_recording::<anyhow::Error>(
            &mut pipeline,
            recording_events(input.reader())?,
            evaluation,
        )
        .with_context(|| format!("evaluating {}", file.display()))?;
    }
    let evaluation = total.ok_or_else(|| anyhow::anyhow!("no recordings given"))?;
    Ok(evaluation.report())
}

/// `mocapd dataset`.
#[derive(Debug, Clone, clap::Args)]
pub struct DatasetArgs {
    /// Simulated recordings (files, or folders such as `mocapd simulate --benchmark`'s).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output folder (created; must not hold a dataset yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the 64/16/20 train/validation/test split of the seen trials.
    #[arg(long, default_value_t = 0)]
    pub split_seed: u64,
}

/// The paper's unseen subjects: the last two of the twelve.
pub const UNSEEN_SUBJECTS: [&str; 2] = ["11", "12"];

/// Whether a trial is "unseen" (issue 6): a held-out subject, arbitrary motion or a BVH clip.
pub fn is_unseen(subject: &str, motion: &str) -> bool {
    UNSEEN_SUBJECTS.contains(&subject) || motion == "arbitrary" || motion == "bvh"
}

/// Export every recording's frames as training data, with progress and a clean stop.
pub fn dataset(args: &DatasetArgs, stop: &AtomicBool) -> anyhow::Result<bool> {
    let files = expand_inputs(&args.inputs)?;
    let mut infos = Vec::with_capacity(files.len());
    for file in &files {
        infos.push(trial_info(file)?);
    }
    let seen: Vec<&str> = infos
        .iter()
        .filter(|i| i.split != Split::Unseen)
        .map(|i| i.trial_id.as_str())
        .collect();
    let splits = assign_seen_splits(&seen, args.split_seed);
    let mut assigned = seen
        .iter()
        .map(|s| s.to_string())
        .zip(splits)
        .collect::<std::collections::HashMap<_, _>>();
    for info in &mut infos {
        if let Some(split) = assigned.remove(&info.trial_id) {
            info.split = split;
        }
    }
    let first = ReplayInput::open(&files[0])?;
    let mut export =
        DatasetExport::create(&args.out, &first.skeleton, first.config.pipeline_settings())?;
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
            .with_context(|| format!("exporting {}", file.display()))?;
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

/// A recording's trial description from its `trial` metadata (as `mocapd simulate` writes
/// it); seen trials are marked `Train` until the split is assigned.
fn trial_info(file: &Path) -> anyhow::Result<TrialInfo> {
    let reader = RecordingReader::open(file)?;
    let trial = reader.metadata(topic::metadata::TRIAL).with_context(|| {
        format!(
            "{} has no `trial` metadata: it is not a simulated recording",
            file.display()
        )
    })?;
    let field = |key: &str| {
        trial
            .get(key)
            .cloned()
            .with_context(|| format!("{}: the trial metadata has no `{key}`", file.display()))
    };
    let subject = field("subject")?;
    let mut motion = field("motion")?;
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
    let unseen = is_unseen(&subject, motion.split(':').next().unwrap_or_default());
    Ok(TrialInfo {
        trial_id: field("trial_id")?,
        subject,
        motion,
        preset: field("looseness")?,
        seed: field("seed")?
            .parse()
            .with_context(|| format!("{}: bad seed in the trial metadata", file.display()))?,
        split: if unseen { Split::Unseen } else { Split::Train },
    })
}
