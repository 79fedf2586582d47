//! The trials a report scores, and how they are split: exactly as `mocapd dataset` splits
//! them, so the figures come from trials no network was trained or tuned on.
//!
//! Every `*.mcap` of a benchmark folder is a trial; its `trial` metadata (written by
//! `mocapd simulate`) names subject, motion, seed and garment. A benchmark made by the
//! planner ([`crate::simulate::plan`]) records each trial's [`Category`]: only test
//! categories are scored, the seen control (`test_seen`) in the "seen" column and every
//! held-out category in the "unseen" one, and each category also on its own row.
//! Recordings without a category fall back to the paper-style rule: a trial is unseen by
//! [`crate::splits::is_unseen`]; the seen ones are split by trial with
//! [`mocap_infer::assign_seen_splits`] over *all* the folder's seen trials and the same
//! split seed `mocapd dataset --split-seed` took (0 by default).

use std::path::{Path, PathBuf};

use mocap_infer::{Split, assign_seen_splits};
use mocap_kinematics::Skeleton;

use super::ReportError;
use crate::simulate::manifest::{MANIFEST, Manifest};
use crate::splits::{Category, is_unseen};
use mocap_recording::{RecordingReader, topic};

/// One trial of a benchmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Its recording.
    pub file: PathBuf,
    /// Trial id.
    pub trial_id: String,
    /// Subject number (as text, as the metadata holds it).
    pub subject: String,
    /// Motion name (`upper-arm-lifts`, …, `arbitrary`, `bvh`).
    pub motion: String,
    /// Simulator seed of the trial.
    pub seed: u64,
    /// Its split: `Test` (seen) or `Unseen` for scored trials.
    pub split: Split,
    /// What kind of held-out data it is (recorded by the planner, or derived by the
    /// paper-style rule for older recordings).
    pub category: Category,
    /// Whether the category was recorded (`false`: derived from the paper-style rule).
    pub recorded_category: bool,
    /// Recording size, bytes (to schedule the longest first).
    pub bytes: u64,
    /// The BVH clip it plays (`002_05`, `005_09_p2` for a piece) and the clip's performer
    /// (`002`), from the trial metadata; `None` for procedural motion or older recordings.
    pub clip: Option<(String, String)>,
}

/// The held-out CMU trials of one performer: every clip's trials, in clip order.
#[derive(Debug, Clone, PartialEq)]
pub struct PerformerClips {
    /// Performer (CMU subject, `002`).
    pub performer: String,
    /// (clip, indices into [`Benchmark::trials`]).
    pub clips: Vec<(String, Vec<usize>)>,
}

impl PerformerClips {
    /// Every trial of the performer, clip by clip.
    pub fn indices(&self) -> Vec<usize> {
        self.clips
            .iter()
            .flat_map(|(_, t)| t.iter().copied())
            .collect()
    }

    /// The groups the report scores: the performer pooled (named by the performer, `002`),
    /// then each clip (`002_05`).
    pub fn groups(self) -> Vec<(String, Vec<usize>)> {
        let all = self.indices();
        std::iter::once((self.performer, all))
            .chain(self.clips)
            .collect()
    }
}

/// A benchmark folder: its garment, skeleton, provenance and the trials to score.
#[derive(Debug, Clone)]
pub struct Benchmark {
    /// The folder.
    pub dir: PathBuf,
    /// Garment preset of every trial (`tight`, `loose`, `extreme`).
    pub looseness: String,
    /// IMUs per segment of every trial.
    pub imus_per_segment: u8,
    /// Skeleton of the recordings (`default_13`, `default_13_2imu`).
    pub skeleton: Skeleton,
    /// `manifest.json`, when the folder has a readable one (benchmark and population seeds).
    pub manifest: Option<Manifest>,
    /// Trials in the folder.
    pub total_trials: usize,
    /// Seen trials in the folder (the split's population).
    pub seen_trials: usize,
    /// Seen-test and unseen trials available before `--max-trials`.
    pub available: [usize; 2],
    /// The trials scored, seen-test first, each group in trial-id order.
    pub trials: Vec<Trial>,
    /// BVH folder the clips came from, if any trial plays one.
    pub bvh_dir: Option<PathBuf>,
}

impl Benchmark {
    /// Reads every trial's metadata, splits them and keeps at most `max_trials` of each
    /// scored split (evenly spaced in trial-id order, so motions and subjects stay mixed).
    pub fn open(
        dir: &Path,
        split_seed: u64,
        max_trials: Option<usize>,
    ) -> Result<Self, ReportError> {
        let files = crate::commands::expand_inputs(&[dir.to_path_buf()]).map_err(|e| {
            ReportError::Benchmark {
                dir: dir.to_path_buf(),
                message: e.to_string(),
            }
        })?;
        let mut trials = Vec::with_capacity(files.len());
        let mut garment: Option<(String, u8)> = None;
        let mut bvh_dir = None;
        for file in files {
            let (trial, looseness, imus, bvh) = read_trial(&file)?;
            match &garment {
                None => garment = Some((looseness, imus)),
                Some(first) if *first != (looseness.clone(), imus) => {
                    return Err(ReportError::Benchmark {
                        dir: dir.to_path_buf(),
                        message: format!(
                            "{} is a {looseness} garment with {imus} IMU(s) per segment, the folder's first trial a {} one with {}: one preset per benchmark",
                            file.display(),
                            first.0,
                            first.1
                        ),
                    });
                }
                Some(_) => {}
            }
            bvh_dir = bvh_dir.or(bvh);
            trials.push(trial);
        }
        let (looseness, imus_per_segment) = garment.expect("expand_inputs never returns nothing");
        let seen: Vec<&str> = trials
            .iter()
            .filter(|t| !t.recorded_category && t.split != Split::Unseen)
            .map(|t| t.trial_id.as_str())
            .collect();
        let splits = assign_seen_splits(&seen, split_seed);
        let assigned: std::collections::HashMap<String, Split> =
            seen.iter().map(|s| s.to_string()).zip(splits).collect();
        let seen_trials = trials.iter().filter(|t| t.split != Split::Unseen).count();
        for trial in trials.iter_mut().filter(|t| !t.recorded_category) {
            if let Some(&split) = assigned.get(&trial.trial_id) {
                trial.split = split;
                trial.category = match split {
                    Split::Train => Category::Train,
                    Split::Validation => Category::Validation,
                    _ => Category::TestSeen,
                };
            }
        }
        trials.sort_by(|a, b| a.trial_id.cmp(&b.trial_id));
        let total_trials = trials.len();
        let mut scored = Vec::new();
        let mut available = [0; 2];
        for (slot, split) in [Split::Test, Split::Unseen].into_iter().enumerate() {
            let group: Vec<Trial> = trials
                .iter()
                .filter(|t| t.split == split)
                .cloned()
                .collect();
            available[slot] = group.len();
            scored.extend(evenly_spaced(group, max_trials));
        }
        let skeleton = mocap_recording::replay::ReplayInput::open(&trials[0].file)
            .map_err(|e| ReportError::Benchmark {
                dir: dir.to_path_buf(),
                message: e.to_string(),
            })?
            .skeleton;
        let manifest = std::fs::read_to_string(dir.join(MANIFEST))
            .ok()
            .and_then(|text| serde_json::from_str(&text).ok());
        Ok(Self {
            dir: dir.to_path_buf(),
            looseness,
            imus_per_segment,
            skeleton,
            manifest,
            total_trials,
            seen_trials,
            available,
            trials: scored,
            bvh_dir,
        })
    }

    /// A short label: `loose · 1 IMU`.
    pub fn label(&self) -> String {
        garment_label(&self.looseness, self.imus_per_segment)
    }

    /// A file-name-safe label: `loose-1imu`.
    pub fn slug(&self) -> String {
        format!("{}-{}imu", self.looseness, self.imus_per_segment)
    }

    /// The scored trials of one category.
    pub fn category(&self, category: Category) -> impl Iterator<Item = (usize, &Trial)> {
        self.trials
            .iter()
            .enumerate()
            .filter(move |(_, t)| t.category == category)
    }

    /// The indices into [`Self::trials`] of one category's scored trials.
    pub fn category_indices(&self, category: Category) -> Vec<usize> {
        self.category(category).map(|(i, _)| i).collect()
    }

    /// The scored held-out CMU trials grouped by performer, then clip, both in name order;
    /// a trial that names no clip is left out.
    pub fn cmu_performers(&self) -> Vec<PerformerClips> {
        let mut groups: std::collections::BTreeMap<
            &str,
            std::collections::BTreeMap<&str, Vec<usize>>,
        > = Default::default();
        for (i, trial) in self.category(Category::TestCmu) {
            if let Some((clip, performer)) = &trial.clip {
                groups
                    .entry(performer)
                    .or_default()
                    .entry(clip)
                    .or_default()
                    .push(i);
            }
        }
        groups
            .into_iter()
            .map(|(performer, clips)| PerformerClips {
                performer: performer.to_owned(),
                clips: clips.into_iter().map(|(c, t)| (c.to_owned(), t)).collect(),
            })
            .collect()
    }

    /// The test categories with at least one scored trial, in report order.
    pub fn scored_categories(&self) -> Vec<Category> {
        Category::ALL
            .into_iter()
            .filter(|&c| self.category(c).next().is_some())
            .collect()
    }

    /// The scored trials of one split.
    pub fn split(&self, split: Split) -> impl Iterator<Item = (usize, &Trial)> {
        self.trials
            .iter()
            .enumerate()
            .filter(move |(_, t)| t.split == split)
    }
}

/// `loose · 1 IMU`, `tight · 2 IMUs`.
pub fn garment_label(looseness: &str, imus: u8) -> String {
    format!(
        "{looseness} · {imus} IMU{}",
        if imus == 1 { "" } else { "s" }
    )
}

/// At most `max` of `items`, evenly spaced, in order.
fn evenly_spaced<T>(items: Vec<T>, max: Option<usize>) -> Vec<T> {
    let n = items.len();
    match max {
        Some(max) if max < n => {
            let keep: std::collections::BTreeSet<usize> = (0..max).map(|i| i * n / max).collect();
            items
                .into_iter()
                .enumerate()
                .filter(|(i, _)| keep.contains(i))
                .map(|(_, t)| t)
                .collect()
        }
        _ => items,
    }
}

/// A trial from its recording's `trial` metadata, with its garment and BVH folder; seen
/// trials are `Train` until split.
fn read_trial(file: &Path) -> Result<(Trial, String, u8, Option<PathBuf>), ReportError> {
    let bad = |message: String| ReportError::Trial {
        file: file.to_path_buf(),
        message,
    };
    let reader = RecordingReader::open(file).map_err(|e| bad(e.to_string()))?;
    let meta = reader
        .metadata(topic::metadata::TRIAL)
        .ok_or_else(|| bad("no `trial` metadata: not a simulated recording".into()))?;
    let field = |key: &str| {
        meta.get(key)
            .cloned()
            .ok_or_else(|| bad(format!("the trial metadata has no `{key}`")))
    };
    let subject = field("subject")?;
    let motion = field("motion")?;
    let seed = field("seed")?
        .parse()
        .map_err(|_| bad("bad `seed` in the trial metadata".into()))?;
    let imus = meta
        .get("imus_per_segment")
        .map_or(Ok(1), |v| v.parse())
        .map_err(|_| bad("bad `imus_per_segment` in the trial metadata".into()))?;
    let bvh = meta
        .get("bvh_file")
        .and_then(|f| Path::new(f).parent().map(Path::to_path_buf));
    let recorded = match meta.get("category") {
        Some(name) => Some(
            Category::from_name(name)
                .ok_or_else(|| bad(format!("unknown category `{name}` in the trial metadata")))?,
        ),
        None => None,
    };
    let (split, category) = match recorded {
        Some(Category::TestSeen) => (Split::Test, Category::TestSeen),
        Some(c) if Category::UNSEEN.contains(&c) => (Split::Unseen, c),
        Some(c) => (Split::Train, c),
        None if is_unseen(&subject, &motion) => (Split::Unseen, derived_unseen(&motion)),
        // Seen trials are split below; `Train` until then.
        None => (Split::Train, Category::Train),
    };
    let trial = Trial {
        category,
        recorded_category: recorded.is_some(),
        file: file.to_path_buf(),
        trial_id: field("trial_id")?,
        bytes: std::fs::metadata(file).map_or(0, |m| m.len()),
        subject,
        motion,
        seed,
        split,
        clip: meta
            .get("clip")
            .cloned()
            .zip(meta.get("performer").cloned()),
    };
    Ok((trial, field("looseness")?, imus, bvh))
}

/// The held-out category of an uncategorised unseen trial (the paper-style rule).
fn derived_unseen(motion: &str) -> Category {
    match motion {
        "arbitrary" => Category::TestArbitrary,
        "bvh" => Category::TestCmu,
        _ => Category::TestSubjects,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(id: &str, category: Category, clip: Option<(&str, &str)>) -> Trial {
        Trial {
            file: PathBuf::from(format!("{id}.mcap")),
            trial_id: id.into(),
            subject: "109".into(),
            motion: "bvh".into(),
            seed: 0,
            split: Split::Unseen,
            category,
            recorded_category: true,
            bytes: 0,
            clip: clip.map(|(c, p)| (c.into(), p.into())),
        }
    }

    #[test]
    fn cmu_trials_group_by_performer_then_clip_in_name_order() {
        let trials = vec![
            trial("a", Category::TestCmu, Some(("007_02", "007"))),
            trial("b", Category::TestCmu, Some(("002_05", "002"))),
            trial("c", Category::TestSubjects, None),
            trial("d", Category::TestCmu, Some(("007_02", "007"))),
            trial("e", Category::TestCmu, Some(("007_01", "007"))),
            // A validation performer's clip is no held-out CMU trial.
            trial("f", Category::Validation, Some(("003_01", "003"))),
            trial("g", Category::TestCmu, None),
        ];
        let bench = Benchmark {
            dir: PathBuf::new(),
            looseness: "loose".into(),
            imus_per_segment: 1,
            skeleton: Skeleton::default_13(),
            manifest: None,
            total_trials: trials.len(),
            seen_trials: 0,
            available: [0, trials.len()],
            trials,
            bvh_dir: None,
        };
        let groups = bench.cmu_performers();
        let group = |performer: &str, clips: &[(&str, &[usize])]| PerformerClips {
            performer: performer.into(),
            clips: clips
                .iter()
                .map(|(c, t)| (c.to_string(), t.to_vec()))
                .collect(),
        };
        assert_eq!(
            groups,
            vec![
                group("002", &[("002_05", &[1])]),
                group("007", &[("007_01", &[4]), ("007_02", &[0, 3])]),
            ]
        );
        assert_eq!(groups[1].indices(), vec![4, 0, 3]);
        let named = |g: &[(&str, &[usize])]| -> Vec<(String, Vec<usize>)> {
            g.iter().map(|(n, t)| (n.to_string(), t.to_vec())).collect()
        };
        assert_eq!(
            groups[1].clone().groups(),
            named(&[("007", &[4, 0, 3]), ("007_01", &[4]), ("007_02", &[0, 3])])
        );
        assert_eq!(
            bench.category_indices(Category::TestCmu),
            vec![0, 1, 3, 4, 6]
        );
    }

    #[test]
    fn evenly_spaced_keeps_order_and_spreads() {
        let items: Vec<usize> = (0..10).collect();
        assert_eq!(evenly_spaced(items.clone(), Some(3)), vec![0, 3, 6]);
        assert_eq!(evenly_spaced(items.clone(), Some(20)), items);
        assert_eq!(evenly_spaced(items.clone(), None), items);
    }
}
