//! The benchmark's trials: a broad motion pool split by source.
//!
//! Training sees many bodies (subjects 1–96 of a generated population, the garment's fit and
//! shape drawn per trial from the training families), every motion kind — the paper's five
//! patterns, six activities of daily life, arbitrary motion — and the CMU clips of the
//! training performers but one whole take of each, each trial mirrored left to right with
//! probability ½ and time-warped by U(0.8, 1.25). Validation and every test category are
//! people, performers, takes, motion seeds and garments that training never sees (see
//! [`crate::splits`]):
//!
//! | category | subjects | motion | garment |
//! |---|---|---|---|
//! | `validation` | 97–108 | every kind, arbitrary, the validation performer's clips, one held-out take of each training performer | training families |
//! | `test_seen` | training subjects, new trials | patterns and daily activities | training families |
//! | `test_subjects` | 109–120 | patterns and daily activities | training families |
//! | `test_arbitrary` | 109–120 | arbitrary motion, new seeds | training families |
//! | `test_cmu` | 109–120 | the held-out performers' clips | training families |
//! | `test_garment` | 109–120 | patterns, daily activities, arbitrary | the held-out family |
//!
//! Every trial's seed derives from the benchmark seed and the trial id alone, so a trial
//! reproduces by itself and adding trials never changes the others; every random choice of
//! the plan (which kinds a subject plays, mirroring, warp) is drawn from the same stream.

use std::sync::Arc;

use mocap_sim::{GarmentFamily, MotionKind};
use rand::RngExt;

use super::benchmark::{BenchmarkSettings, trial_seed};
use super::trial::{LoadedClip, MotionChoice, TrialPlan};
use crate::splits::{Category, HoldOuts};

/// Seconds of motion of a procedural trial, after the 3 s calibration hold.
pub const TRIAL_SECONDS: f64 = 20.0;
/// Seconds of motion of an arbitrary-motion test trial.
pub const ARBITRARY_TEST_SECONDS: f64 = 45.0;
/// Procedural trials per training subject.
pub const TRAIN_TRIALS_PER_SUBJECT: u32 = 4;
/// Procedural trials per validation subject.
pub const VALIDATION_TRIALS_PER_SUBJECT: u32 = 4;
/// Trials of training subjects in `test_seen`.
pub const SEEN_TEST_TRIALS: u32 = 24;
/// Pattern and daily-activity trials per held-out subject in `test_subjects`.
pub const TEST_TRIALS_PER_SUBJECT: u32 = 6;
/// Trials per held-out subject in the held-out garment family.
pub const GARMENT_TEST_TRIALS_PER_SUBJECT: u32 = 3;
/// Subjects that play each clip: every validation and test clip, and each training clip
/// unless [`BenchmarkSettings::train_clip_subjects`] says otherwise.
pub const SUBJECTS_PER_CLIP: u32 = 2;
/// Range of the time-warp augmentation.
pub const TIME_WARP: (f64, f64) = (0.8, 1.25);

/// A planned trial.
#[derive(Debug, Clone)]
pub struct PlannedTrial {
    /// The trial.
    pub plan: TrialPlan,
    /// Its category (also in `plan.category`).
    pub category: Category,
}

/// The motion kinds a procedural trial draws from (arbitrary included).
fn procedural_kinds() -> Vec<MotionKind> {
    MotionKind::EVERY.to_vec()
}

/// The kinds of the pattern and daily-activity categories (arbitrary has its own).
fn structured_kinds() -> Vec<MotionKind> {
    MotionKind::EVERY
        .into_iter()
        .filter(|k| *k != MotionKind::Arbitrary)
        .collect()
}

struct Planner<'a> {
    settings: &'a BenchmarkSettings,
    rng: rand_chacha::ChaCha8Rng,
    trials: Vec<PlannedTrial>,
}

impl Planner<'_> {
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        category: Category,
        trial_id: String,
        subject: u32,
        motion: MotionChoice,
        seconds: Option<f64>,
        family: Option<GarmentFamily>,
        augment: bool,
    ) {
        let (mirrored, time_warp) = if augment {
            let mirrored = self.rng.random_bool(0.5);
            let warp = self.rng.random_range(TIME_WARP.0..TIME_WARP.1);
            (mirrored, Some(warp))
        } else {
            (false, None)
        };
        let seed = trial_seed(self.settings.seed, &trial_id);
        // The garment family is drawn per trial from the training families, by its seed,
        // unless the category names one.
        let family = family.unwrap_or_else(|| GarmentFamily::for_seed(seed));
        self.trials.push(PlannedTrial {
            plan: TrialPlan {
                seed,
                trial_id,
                subject,
                population_seed: self.settings.population_seed,
                motion,
                seconds,
                looseness: self.settings.looseness,
                imus_per_segment: self.settings.imus_per_segment,
                garment_family: Some(family),
                mirrored,
                time_warp,
                category: Some(category),
            },
            category,
        });
    }

    /// `count` procedural trials of `subject`, kinds cycling through `kinds` from a random
    /// start, so every kind is played evenly across subjects.
    #[allow(clippy::too_many_arguments)]
    fn procedural(
        &mut self,
        category: Category,
        subject: u32,
        count: u32,
        kinds: &[MotionKind],
        seconds: f64,
        family: Option<GarmentFamily>,
        augment: bool,
    ) {
        let start = self.rng.random_range(0..kinds.len());
        for t in 0..count as usize {
            let kind = kinds[(start + t) % kinds.len()];
            let id = format!(
                "{}_s{subject:03}_{}_t{}",
                category.name(),
                kind.name(),
                t + 1
            );
            let motion = MotionChoice::Procedural(kind);
            self.push(
                category,
                id,
                subject,
                motion,
                Some(seconds),
                family,
                augment,
            );
        }
    }
}

/// The benchmark's trials, in trial-id order, with the hold-outs of `holdouts`.
pub fn plan(
    settings: &BenchmarkSettings,
    holdouts: &HoldOuts,
    clips: &[Arc<LoadedClip>],
) -> Vec<PlannedTrial> {
    let mut planner = Planner {
        settings,
        rng: mocap_sim::seed::stream(settings.seed, "benchmark-plan", 0),
        trials: Vec::new(),
    };
    let every = procedural_kinds();
    let structured = structured_kinds();
    let held_out = GarmentFamily::HELD_OUT[0];
    for subject in HoldOuts::subjects(holdouts.train_subjects) {
        planner.procedural(
            Category::Train,
            subject,
            TRAIN_TRIALS_PER_SUBJECT,
            &every,
            TRIAL_SECONDS,
            None,
            true,
        );
    }
    for subject in HoldOuts::subjects(holdouts.validation_subjects) {
        planner.procedural(
            Category::Validation,
            subject,
            VALIDATION_TRIALS_PER_SUBJECT,
            &every,
            TRIAL_SECONDS,
            None,
            false,
        );
    }
    // The motion-prior control: training subjects, new trials of the structured kinds.
    let (first, last) = holdouts.train_subjects;
    for t in 0..SEEN_TEST_TRIALS {
        let subject = first + (t * 37) % (last - first + 1);
        let kind = structured[t as usize % structured.len()];
        let id = format!("test_seen_s{subject:03}_{}_t{}", kind.name(), t + 1);
        let motion = MotionChoice::Procedural(kind);
        planner.push(
            Category::TestSeen,
            id,
            subject,
            motion,
            Some(TRIAL_SECONDS),
            None,
            false,
        );
    }
    for subject in HoldOuts::subjects(holdouts.test_subjects) {
        planner.procedural(
            Category::TestSubjects,
            subject,
            TEST_TRIALS_PER_SUBJECT,
            &structured,
            TRIAL_SECONDS,
            None,
            false,
        );
        let id = format!("test_arbitrary_s{subject:03}_arbitrary");
        let motion = MotionChoice::Procedural(MotionKind::Arbitrary);
        planner.push(
            Category::TestArbitrary,
            id,
            subject,
            motion,
            Some(ARBITRARY_TEST_SECONDS),
            None,
            false,
        );
        planner.procedural(
            Category::TestGarment,
            subject,
            GARMENT_TEST_TRIALS_PER_SUBJECT,
            &every,
            TRIAL_SECONDS,
            Some(held_out),
            false,
        );
    }
    // Clip k goes to SUBJECTS_PER_CLIP subjects of its category's range (a training clip:
    // train_clip_subjects), spread by a stride coprime with the range so the clips cover
    // the subjects evenly.
    for (k, clip) in clips.iter().enumerate() {
        let Some(category) = holdouts.clip_category(&clip.file_stem(), &clip.performer()) else {
            continue;
        };
        let (range, augment, players) = match category {
            Category::Train => (holdouts.train_subjects, true, settings.train_clip_subjects),
            Category::Validation => (holdouts.validation_subjects, false, SUBJECTS_PER_CLIP),
            _ => (holdouts.test_subjects, false, SUBJECTS_PER_CLIP),
        };
        let span = range.1 - range.0 + 1;
        let players = players.clamp(1, span);
        for j in 0..players {
            let subject = range.0 + ((k as u32) * 7 + j * span / players) % span;
            let id = format!("{}_s{subject:03}_bvh_{}", category.name(), clip.stem());
            let motion = MotionChoice::Bvh(Arc::clone(clip));
            planner.push(category, id, subject, motion, None, None, augment);
        }
    }
    let mut trials = planner.trials;
    trials.sort_by(|a, b| a.plan.trial_id.cmp(&b.plan.trial_id));
    trials
}
