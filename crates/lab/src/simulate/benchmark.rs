//! `mocapd simulate --benchmark DIR`: the benchmark set, one MCAP per trial and a
//! `manifest.json`, generated on every core, interruptible, resumable. What the trials are
//! — a broad motion pool split by source into training, validation and test categories —
//! is [`super::plan`]'s; this module writes them. Every trial's seed derives from the one
//! benchmark seed and the trial id alone, so a trial reproduces by itself and adding trials
//! never changes the others.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use mocap_sim::Looseness;
use rand::RngExt;
use rayon::prelude::*;

use super::SimulateError;
use super::manifest::{
    ExcludedClip, MANIFEST, MANIFEST_FORMAT, Manifest, ManifestEntry, assemble, read_manifest,
    write_manifest,
};
use super::plan::{PlannedTrial, plan};
use super::trial::{LoadedClip, MotionChoice, record_trial};
use crate::splits::{Category, HoldOuts};
use mocap_recording::{RecordingWriter, WriterOptions, partial_path};

/// How the manifest's `split` and `category` are chosen.
pub const SPLIT_RULE: &str = "by source, never by frame: training subjects 1-96, validation \
    subjects 97-108 and performers, held-out subjects 109-120 in every test category, held-out \
    CMU performers, held-out arbitrary-motion seeds and the held-out garment family (see the \
    manifest's holdouts); early stopping and hyper-parameters on validation only";

/// The benchmark's settings.
#[derive(Debug, Clone)]
pub struct BenchmarkSettings {
    /// Output folder (created if missing).
    pub dir: PathBuf,
    /// The one seed every trial seed derives from.
    pub seed: u64,
    /// Seed of the subject population.
    pub population_seed: u64,
    /// Garment preset of every trial.
    pub looseness: Looseness,
    /// IMUs per segment of every trial.
    pub imus_per_segment: u8,
    /// Folder of BVH clips (`None`: no BVH trials).
    pub bvh_dir: Option<PathBuf>,
    /// Rig mapping of the clips (`None`: the CMU rig).
    pub rig: Option<PathBuf>,
    /// Worker threads.
    pub jobs: usize,
    /// Write only the trials of these categories (`None`: all). The plan is the full
    /// benchmark's either way, so a trial written here is the full benchmark's trial, byte
    /// for byte: validation and test trials can be made without the training trials.
    pub categories: Option<Vec<Category>>,
    /// Subjects that play each training performer's clip (each in its own trial, mirrored
    /// and time-warped apart); validation and test clips are always played by
    /// [`super::plan::SUBJECTS_PER_CLIP`].
    pub train_clip_subjects: u32,
}

/// The seed of trial `trial_id` in a benchmark seeded with `benchmark_seed`.
pub fn trial_seed(benchmark_seed: u64, trial_id: &str) -> u64 {
    mocap_sim::seed::stream(benchmark_seed, trial_id, 0).random()
}

/// Every `*.bvh` in `dir` (sorted), retargeted, as the simulator may use it: whole, or as
/// its clean pieces when it had to be cut at a glitch; clips that fail to load or leave
/// nothing usable go to the excluded list with the reason.
pub fn load_clips(
    dir: &Path,
    rig: Option<&Path>,
) -> Result<(Vec<Arc<LoadedClip>>, Vec<ExcludedClip>), SimulateError> {
    let read_dir = std::fs::read_dir(dir).map_err(|cause| SimulateError::Io {
        path: dir.to_path_buf(),
        action: "list the BVH folder",
        cause,
    })?;
    let mut paths: Vec<PathBuf> = read_dir
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")))
        .collect();
    paths.sort();
    let mut clips = Vec::new();
    let mut excluded = Vec::new();
    for path in paths {
        let file = path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        match LoadedClip::load(&path, rig).map(LoadedClip::usable) {
            Ok(Ok(pieces)) => clips.extend(pieces.into_iter().map(Arc::new)),
            Ok(Err(reason)) => excluded.push(ExcludedClip { file, reason }),
            Err(error) => excluded.push(ExcludedClip {
                file,
                reason: error.to_string(),
            }),
        }
    }
    Ok((clips, excluded))
}

/// What a benchmark run did.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchmarkReport {
    /// The manifest as written.
    pub manifest: Manifest,
    /// Trials written by this run.
    pub written: usize,
    /// Trials kept from an earlier run (same settings, file present).
    pub reused: usize,
    /// Trials of an earlier run that the plan no longer has (its hold-outs or settings
    /// changed), removed so the folder holds only the benchmark's trials.
    pub removed: usize,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// Whether the run was interrupted.
    pub interrupted: bool,
}

/// Generate the benchmark into `settings.dir`, `stop` ending it early (the trials in
/// progress are discarded; the manifest lists the complete ones). Trials already in the
/// folder's manifest with the same settings, and present, are kept. `progress` receives
/// the number of truth frames planned, then each frame as it is simulated.
pub fn run(
    settings: &BenchmarkSettings,
    stop: &AtomicBool,
    progress: &indicatif::ProgressBar,
) -> Result<BenchmarkReport, SimulateError> {
    let started = Instant::now();
    let dir = &settings.dir;
    std::fs::create_dir_all(dir).map_err(|cause| SimulateError::Io {
        path: dir.clone(),
        action: "create the benchmark folder",
        cause,
    })?;
    let (clips, excluded_clips) = match &settings.bvh_dir {
        Some(bvh_dir) => load_clips(bvh_dir, settings.rig.as_deref())?,
        None => (Vec::new(), Vec::new()),
    };
    let holdouts = HoldOuts::default();
    let mut planned = plan(settings, &holdouts, &clips);
    // Every trial the full plan has, whichever categories this run writes.
    let planned_files: HashSet<String> = planned
        .iter()
        .map(|t| format!("{}.mcap", t.plan.trial_id))
        .collect();
    if let Some(categories) = &settings.categories {
        planned.retain(|trial| categories.contains(&trial.category));
    }
    let previous = read_manifest(&dir.join(MANIFEST));
    let mut done: Vec<ManifestEntry> = Vec::new();
    let mut todo: Vec<(PlannedTrial, f64)> = Vec::new();
    for trial in &planned {
        let file = format!("{}.mcap", trial.plan.trial_id);
        // A stale `.partial` is an interrupted earlier run's: never complete, remove it.
        let _ = std::fs::remove_file(partial_path(&dir.join(&file)));
        let kept = previous.as_ref().and_then(|m| {
            m.trials
                .iter()
                .find(|e| e.file == file && same_trial(e, trial) && dir.join(&file).is_file())
        });
        match kept {
            Some(entry) => done.push(entry.clone()),
            None => {
                let subject = trial.plan.subject();
                let duration = trial.plan.motion_source(&subject)?.duration();
                todo.push((trial.clone(), duration));
            }
        }
    }
    let reused = done.len();
    let removed = remove_unplanned(dir, previous.as_ref(), &planned_files)?;
    // Longest first keeps the workers busy to the end.
    todo.sort_by(|a, b| b.1.total_cmp(&a.1));
    let total_frames: f64 = todo.iter().map(|(_, d)| d * mocap_sim::TRUTH_RATE_HZ).sum();
    progress.set_length(total_frames as u64);
    let manifest_base = Manifest {
        format: MANIFEST_FORMAT.into(),
        generator: format!("mocapd {}", env!("CARGO_PKG_VERSION")),
        seed: settings.seed,
        population_seed: settings.population_seed,
        looseness: settings.looseness,
        imus_per_segment: settings.imus_per_segment,
        planned_trials: planned.len(),
        categories: settings.categories.clone(),
        complete: false,
        total_duration_s: 0.0,
        split_rule: SPLIT_RULE.into(),
        holdouts,
        train_clip_subjects: settings.train_clip_subjects,
        trials: Vec::new(),
        excluded_clips,
    };
    let state = Mutex::new(done);
    let abort = AtomicBool::new(false);
    write_manifest(dir, &manifest_base, &state.lock().expect("not poisoned"))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(settings.jobs.max(1))
        .build()
        .map_err(|e| SimulateError::Setting(format!("cannot start the worker threads: {e}")))?;
    pool.install(|| {
        todo.par_iter().with_max_len(1).try_for_each(|(trial, _)| {
            if abort.load(Ordering::Relaxed) {
                return Ok(());
            }
            let written = write_trial(dir, trial, &abort, || {
                progress.inc(1);
                if stop.load(Ordering::Relaxed) {
                    abort.store(true, Ordering::Relaxed);
                }
            });
            let entry = match written {
                Ok(entry) => entry,
                // Stopped by Ctrl-C: the manifest lists what is complete.
                Err(SimulateError::Interrupted) => return Ok(()),
                Err(error) => {
                    abort.store(true, Ordering::Relaxed);
                    return Err(error);
                }
            };
            let mut entries = state.lock().expect("not poisoned");
            entries.push(entry);
            progress.set_message(format!("{}/{} trials", entries.len(), planned.len()));
            write_manifest(dir, &manifest_base, &entries)
        })
    })?;
    let entries = state.into_inner().expect("not poisoned");
    let manifest = write_manifest(dir, &manifest_base, &entries)
        .map(|()| assemble(&manifest_base, &entries))?;
    Ok(BenchmarkReport {
        written: entries.len() - reused,
        reused,
        removed,
        elapsed_s: started.elapsed().as_secs_f64(),
        interrupted: !manifest.complete,
        manifest,
    })
}

/// Remove the files of the earlier manifest's trials that the full plan no longer has
/// (a trial of a category this run leaves out stays); how many were removed. Only files
/// the manifest lists are touched, so nothing the benchmark did not write is removed; one
/// that cannot be removed is an error, since every export reads the whole folder.
fn remove_unplanned(
    dir: &Path,
    previous: Option<&Manifest>,
    planned: &HashSet<String>,
) -> Result<usize, SimulateError> {
    let mut removed = 0;
    let stale = previous
        .map(|m| m.trials.as_slice())
        .unwrap_or_default()
        .iter()
        .filter(|e| !planned.contains(&e.file));
    for entry in stale {
        let path = dir.join(&entry.file);
        match std::fs::remove_file(&path) {
            Ok(()) => removed += 1,
            Err(cause) if cause.kind() == std::io::ErrorKind::NotFound => {}
            Err(cause) => {
                return Err(SimulateError::Io {
                    path,
                    action: "remove a trial the plan no longer has",
                    cause,
                });
            }
        }
    }
    Ok(removed)
}

/// Whether an earlier manifest entry is the trial planned now.
fn same_trial(entry: &ManifestEntry, trial: &PlannedTrial) -> bool {
    let plan = &trial.plan;
    entry.trial_id == plan.trial_id
        && entry.seed == plan.seed
        && entry.subject == plan.subject
        && entry.motion == plan.motion.name()
        && entry.looseness == plan.looseness
        && entry.imus_per_segment == plan.imus_per_segment
        && entry.seconds == plan.seconds
        && entry.mirrored == plan.mirrored
        && entry.time_warp == plan.time_warp
        && entry.category == trial.category
}

fn write_trial(
    dir: &Path,
    trial: &PlannedTrial,
    stop: &AtomicBool,
    on_frame: impl FnMut(),
) -> Result<ManifestEntry, SimulateError> {
    let plan = &trial.plan;
    let file = format!("{}.mcap", plan.trial_id);
    let sim = plan.simulation(mocap_sim::DEFAULT_EPOCH_NS)?;
    let writer = RecordingWriter::create(dir.join(&file), WriterOptions::offline())?;
    for (name, entries) in plan.metadata(&sim) {
        writer.write_metadata(name, entries)?;
    }
    let counts = match record_trial(sim, &writer, stop, on_frame) {
        Ok(counts) => counts,
        Err(error) => {
            writer.discard()?;
            return Err(error);
        }
    };
    let summary = writer.finish()?;
    Ok(ManifestEntry {
        file,
        trial_id: plan.trial_id.clone(),
        subject: plan.subject,
        motion: plan.motion.name().into(),
        bvh_file: match &plan.motion {
            MotionChoice::Bvh(clip) => clip.path.file_name().map(|f| f.to_string_lossy().into()),
            MotionChoice::Procedural(_) => None,
        },
        clip: match &plan.motion {
            MotionChoice::Bvh(clip) => Some(clip.stem()),
            MotionChoice::Procedural(_) => None,
        },
        performer: match &plan.motion {
            MotionChoice::Bvh(clip) => Some(clip.performer()),
            MotionChoice::Procedural(_) => None,
        },
        source: plan.source().into(),
        seed: plan.seed,
        looseness: plan.looseness,
        imus_per_segment: plan.imus_per_segment,
        seconds: plan.seconds,
        duration_s: counts.duration_s,
        datagrams: counts.datagrams,
        truth_frames: counts.truth_frames,
        bytes: summary.bytes,
        garment_family: plan
            .garment_family
            .map_or_else(String::new, |f| f.name().to_owned()),
        mirrored: plan.mirrored,
        time_warp: plan.time_warp,
        split: trial.category.split(),
        category: trial.category,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::{BTreeMap, BTreeSet};

    use super::*;

    fn settings(seed: u64) -> BenchmarkSettings {
        BenchmarkSettings {
            dir: PathBuf::from("unused"),
            seed,
            population_seed: 0,
            looseness: Looseness::Loose,
            imus_per_segment: 1,
            bvh_dir: None,
            rig: None,
            jobs: 1,
            categories: None,
            train_clip_subjects: super::super::plan::SUBJECTS_PER_CLIP,
        }
    }

    fn subjects_of(trials: &[PlannedTrial], category: Category) -> BTreeSet<u32> {
        trials
            .iter()
            .filter(|t| t.category == category)
            .map(|t| t.plan.subject)
            .collect()
    }

    #[test]
    fn the_plan_is_reproducible_with_distinct_seeds_and_ids() {
        let holdouts = HoldOuts::default();
        let trials = plan(&settings(7), &holdouts, &[]);
        let ids: BTreeSet<&str> = trials.iter().map(|t| t.plan.trial_id.as_str()).collect();
        assert_eq!(ids.len(), trials.len(), "trial ids are unique");
        let seeds: BTreeSet<u64> = trials.iter().map(|t| t.plan.seed).collect();
        assert_eq!(seeds.len(), trials.len(), "seeds are distinct");
        let again = plan(&settings(7), &holdouts, &[]);
        assert!(trials.iter().zip(&again).all(|(a, b)| {
            a.plan.seed == b.plan.seed
                && a.plan.mirrored == b.plan.mirrored
                && a.plan.time_warp == b.plan.time_warp
        }));
        let other = plan(&settings(8), &holdouts, &[]);
        assert!(
            trials
                .iter()
                .zip(&other)
                .all(|(a, b)| a.plan.seed != b.plan.seed)
        );
    }

    #[test]
    fn hold_outs_are_by_subject_and_garment_family_never_by_trial() {
        let holdouts = HoldOuts::default();
        let trials = plan(&settings(1), &holdouts, &[]);
        let train = subjects_of(&trials, Category::Train);
        let validation = subjects_of(&trials, Category::Validation);
        let seen = subjects_of(&trials, Category::TestSeen);
        assert_eq!(train.len(), 96);
        assert!(train.is_disjoint(&validation));
        assert!(
            seen.is_subset(&train),
            "the seen control uses training subjects"
        );
        for category in Category::UNSEEN
            .into_iter()
            .filter(|c| *c != Category::TestCmu)
        {
            let test = subjects_of(&trials, category);
            assert_eq!(test.len(), 12, "{category:?}");
            assert!(test.is_disjoint(&train) && test.is_disjoint(&validation));
        }
        for trial in &trials {
            let family = trial.plan.garment_family.unwrap();
            assert_eq!(
                family.is_held_out(),
                trial.category == Category::TestGarment,
                "{}",
                trial.plan.trial_id
            );
            // Only training trials are augmented.
            let augmented = trial.plan.mirrored || trial.plan.time_warp.is_some();
            assert!(!augmented || trial.category == Category::Train);
        }
        let mirrored = trials.iter().filter(|t| t.plan.mirrored).count() as f64;
        let train_trials = trials
            .iter()
            .filter(|t| t.category == Category::Train)
            .count() as f64;
        assert!((0.35..0.65).contains(&(mirrored / train_trials)));
        // Every motion kind is trained on, and every structured kind tested.
        let kinds = |category: Category| -> BTreeSet<&str> {
            trials
                .iter()
                .filter(|t| t.category == category)
                .map(|t| t.plan.motion.name())
                .collect()
        };
        assert_eq!(
            kinds(Category::Train).len(),
            mocap_sim::MotionKind::EVERY.len()
        );
        assert_eq!(
            kinds(Category::TestSubjects).len(),
            mocap_sim::MotionKind::EVERY.len() - 1
        );
        assert_eq!(
            kinds(Category::TestArbitrary),
            BTreeSet::from(["arbitrary"])
        );
    }

    #[test]
    fn cmu_performers_are_held_out_whole_and_the_set_is_a_few_hours() {
        let Some(cmu) = mocap_testdata::shared_data("motion/cmu") else {
            return;
        };
        let (clips, excluded) = load_clips(&cmu, None).unwrap();
        let files: BTreeSet<String> = clips
            .iter()
            .map(|c| c.path.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(files.len() + excluded.len(), 61);
        // mocap-bvh repairs one-frame flips and cuts at jumps; seven of subject 5's dance
        // clips stay flipped with no clean return (crates/bvh/tests/cmu_shared.rs).
        assert_eq!(excluded.len(), 7, "{excluded:?}");
        assert!(excluded.iter().all(|e| e.file.starts_with("005_")));
        let holdouts = HoldOuts::default();
        let trials = plan(&settings(1), &holdouts, &clips);
        let mut performers: BTreeMap<Category, BTreeSet<String>> = BTreeMap::new();
        let mut files: BTreeMap<Category, BTreeSet<(String, String)>> = BTreeMap::new();
        for trial in &trials {
            if let MotionChoice::Bvh(clip) = &trial.plan.motion {
                performers
                    .entry(trial.category)
                    .or_default()
                    .insert(clip.performer());
                files
                    .entry(trial.category)
                    .or_default()
                    .insert((clip.file_stem(), clip.performer()));
            }
        }
        let names = |list: &[String]| list.iter().cloned().collect::<BTreeSet<_>>();
        assert_eq!(
            performers[&Category::Train],
            names(&holdouts.train_performers)
        );
        // Validation: the validation performer's clips and one take of each training
        // performer, which no training trial plays.
        let validation_files: BTreeSet<String> = files[&Category::Validation]
            .iter()
            .filter(|(_, performer)| {
                holdouts.performer_category(performer) == Some(Category::Train)
            })
            .map(|(file, _)| file.clone())
            .collect();
        assert_eq!(validation_files, names(&holdouts.validation_clips));
        assert!(
            files[&Category::Train]
                .iter()
                .all(|(file, _)| !validation_files.contains(file))
        );
        let mut validation_performers = names(&holdouts.validation_performers);
        validation_performers.extend(names(&holdouts.train_performers));
        assert_eq!(performers[&Category::Validation], validation_performers);
        assert_eq!(
            performers[&Category::TestCmu],
            names(&holdouts.test_performers)
        );
        let hours: f64 = trials
            .iter()
            .map(|t| t.plan.motion_source(&t.plan.subject()).unwrap().duration())
            .sum::<f64>()
            / 3600.0;
        eprintln!("benchmark plan: {} trials, {hours:.2} h", trials.len());
        assert!((3.0..6.0).contains(&hours), "{hours:.2} h");
        // Adding the clips does not move any procedural trial's seed.
        let procedural = plan(&settings(1), &holdouts, &[]);
        for trial in &procedural {
            let same = trials
                .iter()
                .find(|t| t.plan.trial_id == trial.plan.trial_id)
                .unwrap();
            assert_eq!(same.plan.seed, trial.plan.seed);
        }
    }

    #[test]
    fn more_players_per_training_clip_add_training_trials_and_move_no_other() {
        let Some(cmu) = mocap_testdata::shared_data("motion/cmu") else {
            return;
        };
        let (clips, _) = load_clips(&cmu, None).unwrap();
        let holdouts = HoldOuts::default();
        let default = plan(&settings(1), &holdouts, &clips);
        let wider = plan(
            &BenchmarkSettings {
                train_clip_subjects: 8,
                ..settings(1)
            },
            &holdouts,
            &clips,
        );
        let is_training_clip =
            |t: &PlannedTrial| t.category == Category::Train && t.plan.trial_id.contains("_bvh_");
        let training_clips =
            |trials: &[PlannedTrial]| trials.iter().filter(|t| is_training_clip(t)).count();
        assert_eq!(training_clips(&wider), 4 * training_clips(&default));
        // Every other trial is the default plan's, seed, subject and augmentation alike.
        let others = |trials: &[PlannedTrial]| -> Vec<(String, u64, u32, bool, Option<f64>)> {
            trials
                .iter()
                .filter(|t| !is_training_clip(t))
                .map(|t| {
                    let p = &t.plan;
                    (
                        p.trial_id.clone(),
                        p.seed,
                        p.subject,
                        p.mirrored,
                        p.time_warp,
                    )
                })
                .collect()
        };
        assert_eq!(others(&wider), others(&default));
        // A clip's players are distinct subjects of the training range.
        let mut players: BTreeMap<String, BTreeSet<u32>> = BTreeMap::new();
        for trial in wider.iter().filter(|t| is_training_clip(t)) {
            if let MotionChoice::Bvh(clip) = &trial.plan.motion {
                players
                    .entry(clip.stem())
                    .or_default()
                    .insert(trial.plan.subject);
            }
        }
        assert!(players.values().all(|s| {
            s.len() == 8
                && s.iter()
                    .all(|&x| (holdouts.train_subjects.0..=holdouts.train_subjects.1).contains(&x))
        }));
    }

    #[test]
    fn every_planned_warp_reads_back_from_the_manifest_json_to_the_bit() {
        // serde_json reads a float back to the nearest double only with its
        // `float_roundtrip` feature (the workspace turns it on); without it 75 of the default
        // plan's warps came back an ulp off, and a resume simulated those trials again.
        let trials = plan(&settings(1), &HoldOuts::default(), &[]);
        let warps: Vec<f64> = trials.iter().filter_map(|t| t.plan.time_warp).collect();
        assert!(warps.len() > 100);
        for warp in warps {
            let read: f64 = serde_json::from_str(&serde_json::to_string(&warp).unwrap()).unwrap();
            assert_eq!(read.to_bits(), warp.to_bits(), "{warp} read back as {read}");
        }
    }
}
