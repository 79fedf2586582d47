//! `manifest.json` of a benchmark folder: the settings and every complete trial, written
//! atomically after each trial so that it always describes exactly the files present.

use std::path::Path;

use mocap_sim::Looseness;
use serde::{Deserialize, Serialize};

use super::SimulateError;
use crate::splits::{Category, HoldOuts, Split};

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";
/// The manifest's format tag.
pub const MANIFEST_FORMAT: &str = "mocapd-benchmark/2";
/// One finished trial in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// MCAP file name, in the benchmark folder.
    pub file: String,
    /// Trial id (the file stem).
    pub trial_id: String,
    /// Subject number.
    pub subject: u32,
    /// Motion name (`bvh` for a clip).
    pub motion: String,
    /// The clip's file name, for BVH trials.
    pub bvh_file: Option<String>,
    /// The clip (file stem, with `_pN` for a piece), for BVH trials.
    pub clip: Option<String>,
    /// The clip's performer (CMU subject), for BVH trials.
    pub performer: Option<String>,
    /// `pattern`, `daily`, `arbitrary`, `cmu` or `bvh`.
    pub source: String,
    /// Trial seed.
    pub seed: u64,
    /// Garment preset.
    pub looseness: Looseness,
    /// IMUs per segment.
    pub imus_per_segment: u8,
    /// Requested seconds of motion (`None`: the whole clip).
    pub seconds: Option<f64>,
    /// Simulated duration including the calibration prologue, s.
    pub duration_s: f64,
    /// Datagrams in the file.
    pub datagrams: u64,
    /// Truth frames in the file.
    pub truth_frames: u64,
    /// File size, bytes.
    pub bytes: u64,
    /// The garment family the trial's garment was drawn from.
    pub garment_family: String,
    /// Whether the motion is mirrored left to right (augmentation).
    pub mirrored: bool,
    /// Time-warp factor (augmentation), if any.
    pub time_warp: Option<f64>,
    /// Train, validation or test (see [`super::benchmark::SPLIT_RULE`]).
    pub split: Split,
    /// What the trial is for, and for a test what is unseen.
    pub category: Category,
}

/// A BVH clip left out of the benchmark, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExcludedClip {
    /// The clip's file name.
    pub file: String,
    /// Why.
    pub reason: String,
}

/// `manifest.json`: the benchmark's settings and every complete trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// The mocapd version that generated the files.
    pub generator: String,
    /// The benchmark seed.
    pub seed: u64,
    /// The population seed.
    pub population_seed: u64,
    /// Garment preset.
    pub looseness: Looseness,
    /// IMUs per segment.
    pub imus_per_segment: u8,
    /// Trials planned (of the written categories).
    pub planned_trials: usize,
    /// The categories written, when not all of them (`mocapd simulate --categories`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub categories: Option<Vec<Category>>,
    /// Whether every planned trial is in `trials` (false after an interruption).
    pub complete: bool,
    /// Total simulated time of the listed trials, s.
    pub total_duration_s: f64,
    /// How `split` was chosen.
    pub split_rule: String,
    /// Who and what plays which role.
    pub holdouts: HoldOuts,
    /// Subjects that play each training performer's clip (written only when not the
    /// default [`super::plan::SUBJECTS_PER_CLIP`], so a default benchmark's manifest keeps
    /// its bytes).
    #[serde(
        default = "default_clip_subjects",
        skip_serializing_if = "is_default_clip_subjects"
    )]
    pub train_clip_subjects: u32,
    /// The complete trials, by trial id.
    pub trials: Vec<ManifestEntry>,
    /// Clips of the BVH folder that were left out.
    pub excluded_clips: Vec<ExcludedClip>,
}

fn default_clip_subjects() -> u32 {
    super::plan::SUBJECTS_PER_CLIP
}

fn is_default_clip_subjects(subjects: &u32) -> bool {
    *subjects == super::plan::SUBJECTS_PER_CLIP
}

/// The manifest of `entries` (sorted by trial id) on the settings of `base`.
pub(super) fn assemble(base: &Manifest, entries: &[ManifestEntry]) -> Manifest {
    let mut trials = entries.to_vec();
    trials.sort_by(|a, b| a.trial_id.cmp(&b.trial_id));
    Manifest {
        complete: trials.len() == base.planned_trials,
        total_duration_s: trials.iter().map(|t| t.duration_s).sum(),
        trials,
        ..base.clone()
    }
}

/// Write the manifest of `entries` atomically (temporary file, then rename).
pub(super) fn write_manifest(
    dir: &Path,
    base: &Manifest,
    entries: &[ManifestEntry],
) -> Result<(), SimulateError> {
    let manifest = assemble(base, entries);
    let path = dir.join(MANIFEST);
    let text = serde_json::to_string_pretty(&manifest).expect("a manifest serialises");
    crate::write_atomically(&path, (text + "\n").as_bytes()).map_err(|cause| SimulateError::Io {
        path,
        action: "write the manifest",
        cause,
    })
}

/// An earlier run's manifest, if there is a readable one.
pub(super) fn read_manifest(path: &Path) -> Option<Manifest> {
    let text = std::fs::read_to_string(path).ok()?;
    let manifest: Manifest = serde_json::from_str(&text).ok()?;
    (manifest.format == MANIFEST_FORMAT
        && manifest.generator == format!("mocapd {}", env!("CARGO_PKG_VERSION")))
    .then_some(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(train_clip_subjects: u32) -> Manifest {
        Manifest {
            format: MANIFEST_FORMAT.into(),
            generator: "test".into(),
            seed: 2026,
            population_seed: 0,
            looseness: Looseness::Loose,
            imus_per_segment: 1,
            planned_trials: 0,
            categories: None,
            complete: true,
            total_duration_s: 0.0,
            split_rule: "test".into(),
            holdouts: HoldOuts::default(),
            train_clip_subjects,
            trials: Vec::new(),
            excluded_clips: Vec::new(),
        }
    }

    #[test]
    fn the_clip_players_are_written_only_when_not_the_default() {
        let default =
            serde_json::to_string(&manifest(super::super::plan::SUBJECTS_PER_CLIP)).unwrap();
        assert!(!default.contains("train_clip_subjects"), "{default}");
        // A manifest written before the setting existed reads as the default.
        let read: Manifest = serde_json::from_str(&default).unwrap();
        assert_eq!(
            read.train_clip_subjects,
            super::super::plan::SUBJECTS_PER_CLIP
        );
        let wider = serde_json::to_string(&manifest(8)).unwrap();
        assert!(wider.contains("\"train_clip_subjects\":8"), "{wider}");
        let read: Manifest = serde_json::from_str(&wider).unwrap();
        assert_eq!(read, manifest(8));
    }
}
