//! Which trials the learned estimators may learn from, which choose their hyper-parameters,
//! and which judge them — always by source (subject, performer, motion seed, garment
//! family), never by frame or repetition, so a network is scored only on people, motion
//! and garments it has never seen.
//!
//! The benchmark planner ([`crate::simulate::plan`]) gives every trial a [`Category`] and
//! writes it into the recording's `trial` metadata (`split`, `category`); `mocapd dataset`
//! copies it into the training data and `mocapd report` scores by it. Recordings made before
//! categories existed fall back to [`is_unseen`], the paper-style rule.

use serde::{Deserialize, Serialize};

/// What a trial is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Fitting the networks.
    Train,
    /// Early stopping and every hyper-parameter choice: held-out subjects, performers and
    /// motion seeds that no test category shares.
    Validation,
    /// The figures of the report; never read by training.
    Test,
}

impl Split {
    /// Its name in metadata and manifests.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
        }
    }
}

/// The part of the protocol a trial belongs to: its split and, for tests, what is unseen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    /// Training subjects, performers and garment families; augmented (mirrored,
    /// time-warped).
    Train,
    /// Validation subjects and performers, training garment families, no augmentation.
    Validation,
    /// Training subjects and motion kinds in new trials (new seeds): the motion-prior
    /// control, what a network does on what it learned.
    TestSeen,
    /// Held-out subjects doing the procedural patterns and daily activities.
    TestSubjects,
    /// Held-out subjects in arbitrary motion of held-out seeds.
    TestArbitrary,
    /// Held-out CMU performers (whole clip folders by performer).
    TestCmu,
    /// The held-out garment family, on held-out subjects.
    TestGarment,
}

impl Category {
    /// Every category, in report order.
    pub const ALL: [Category; 7] = [
        Category::Train,
        Category::Validation,
        Category::TestSeen,
        Category::TestSubjects,
        Category::TestArbitrary,
        Category::TestCmu,
        Category::TestGarment,
    ];

    /// The test categories of unseen data (everything but the seen control).
    pub const UNSEEN: [Category; 4] = [
        Category::TestSubjects,
        Category::TestArbitrary,
        Category::TestCmu,
        Category::TestGarment,
    ];

    /// Its name in metadata and manifests.
    pub fn name(self) -> &'static str {
        match self {
            Category::Train => "train",
            Category::Validation => "validation",
            Category::TestSeen => "test_seen",
            Category::TestSubjects => "test_subjects",
            Category::TestArbitrary => "test_arbitrary",
            Category::TestCmu => "test_cmu",
            Category::TestGarment => "test_garment",
        }
    }

    /// The category named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// How the report names it.
    pub fn title(self) -> &'static str {
        match self {
            Category::Train => "training",
            Category::Validation => "validation",
            Category::TestSeen => "seen (training subjects and motion kinds, new trials)",
            Category::TestSubjects => "held-out subjects (patterns and daily activities)",
            Category::TestArbitrary => "held-out arbitrary-motion seeds (held-out subjects)",
            Category::TestCmu => "held-out CMU performers",
            Category::TestGarment => "held-out garment family (held-out subjects)",
        }
    }

    /// Its split.
    pub fn split(self) -> Split {
        match self {
            Category::Train => Split::Train,
            Category::Validation => Split::Validation,
            _ => Split::Test,
        }
    }
}

/// Who and what plays which role in the benchmark (the hold-outs). One place, named in
/// every benchmark manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HoldOuts {
    /// Subjects whose trials train, by id range (inclusive).
    pub train_subjects: (u32, u32),
    /// Validation subjects.
    pub validation_subjects: (u32, u32),
    /// Held-out test subjects.
    pub test_subjects: (u32, u32),
    /// CMU performers (clip-folder prefixes) whose clips train.
    pub train_performers: Vec<String>,
    /// Performers whose clips validate.
    pub validation_performers: Vec<String>,
    /// Whole clips (file stems, `005_12`) of training performers that validate instead of
    /// training: the validation performer walks, while the training performers dance,
    /// dribble and climb, so without these validation would see none of the motion the
    /// test performers' non-walking takes resemble. Empty in manifests written before
    /// them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub validation_clips: Vec<String>,
    /// Held-out performers (`test_cmu`).
    pub test_performers: Vec<String>,
    /// Garment families of every trial but `test_garment` (drawn per trial).
    pub training_families: Vec<String>,
    /// The held-out family (`test_garment`).
    pub held_out_families: Vec<String>,
}

impl Default for HoldOuts {
    fn default() -> Self {
        let names = |families: &[mocap_sim::GarmentFamily]| {
            families.iter().map(|f| f.name().to_owned()).collect()
        };
        Self {
            train_subjects: (1, 96),
            validation_subjects: (97, 108),
            test_subjects: (109, 120),
            train_performers: vec!["001".into(), "005".into(), "006".into()],
            validation_performers: vec!["003".into()],
            // One take of each training performer's own kind of motion: a playground
            // climb (001), a dance (005), a dribble (006); each a whole file.
            validation_clips: vec!["001_14".into(), "005_12".into(), "006_12".into()],
            test_performers: vec!["002".into(), "007".into()],
            training_families: names(&mocap_sim::GarmentFamily::TRAINING),
            held_out_families: names(&mocap_sim::GarmentFamily::HELD_OUT),
        }
    }
}

impl HoldOuts {
    /// The role of a clip's performer: `Train`, `Validation` or `TestCmu`; `None` for a
    /// performer the hold-outs do not name (left out, and listed as such).
    pub fn performer_category(&self, performer: &str) -> Option<Category> {
        let has = |list: &[String]| list.iter().any(|p| p == performer);
        if has(&self.train_performers) {
            Some(Category::Train)
        } else if has(&self.validation_performers) {
            Some(Category::Validation)
        } else if has(&self.test_performers) {
            Some(Category::TestCmu)
        } else {
            None
        }
    }

    /// The role of a clip, by its file stem (`005_12`, pieces included) and performer: a
    /// validation clip validates; every other clip plays its performer's role.
    pub fn clip_category(&self, file_stem: &str, performer: &str) -> Option<Category> {
        if self.validation_clips.iter().any(|c| c == file_stem) {
            Some(Category::Validation)
        } else {
            self.performer_category(performer)
        }
    }

    /// The subjects of a range, in order.
    pub fn subjects(range: (u32, u32)) -> std::ops::RangeInclusive<u32> {
        range.0..=range.1
    }
}

/// The paper's unseen subjects: the last two of the twelve (recordings without a category).
pub const UNSEEN_SUBJECTS: [&str; 2] = ["11", "12"];

/// Whether a trial without a recorded category is unseen, by the paper-style rule: a
/// held-out subject, arbitrary motion or a BVH clip (`motion` is the motion's name, `bvh`
/// for every clip).
pub fn is_unseen(subject: &str, motion: &str) -> bool {
    UNSEEN_SUBJECTS.contains(&subject) || motion == "arbitrary" || motion == "bvh"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hold_outs_share_nothing() {
        let h = HoldOuts::default();
        let ranges = [h.train_subjects, h.validation_subjects, h.test_subjects];
        for (i, a) in ranges.iter().enumerate() {
            for b in &ranges[i + 1..] {
                assert!(a.1 < b.0 || b.1 < a.0, "{a:?} and {b:?} overlap");
            }
        }
        let performers = [
            &h.train_performers,
            &h.validation_performers,
            &h.test_performers,
        ];
        for (i, a) in performers.iter().enumerate() {
            for b in &performers[i + 1..] {
                assert!(a.iter().all(|p| !b.contains(p)), "{a:?} and {b:?} share");
            }
        }
        // A validation clip is a training performer's, so the test performers stay whole.
        assert!(!h.validation_clips.is_empty());
        for clip in &h.validation_clips {
            let performer = clip.split_once('_').unwrap().0;
            assert_eq!(
                h.performer_category(performer),
                Some(Category::Train),
                "{clip}"
            );
            assert_eq!(h.clip_category(clip, performer), Some(Category::Validation));
        }
        assert_eq!(h.clip_category("005_01", "005"), Some(Category::Train));
        assert_eq!(h.clip_category("002_01", "002"), Some(Category::TestCmu));
        assert!(
            h.training_families
                .iter()
                .all(|f| !h.held_out_families.contains(f))
        );
    }

    #[test]
    fn categories_round_trip_by_name_and_name_their_split() {
        for category in Category::ALL {
            assert_eq!(Category::from_name(category.name()), Some(category));
        }
        assert_eq!(Category::TestCmu.split(), Split::Test);
        assert_eq!(Category::Validation.split(), Split::Validation);
        assert!(Category::UNSEEN.iter().all(|c| c.split() == Split::Test));
    }
}
