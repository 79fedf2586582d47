//! One simulated trial: what defines it ([`TrialPlan`]), building its [`Simulation`], and
//! writing it to MCAP.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use mocap_bvh::{RetargetSettings, RetargetedClip, RigMapping};
use mocap_kinematics::Skeleton;
use mocap_sim::motion::{BvhMotion, Mirrored, MotionSource, TimeWarped};
use mocap_sim::{Event, GarmentFamily, Looseness, MotionKind, Simulation, Subject, TrialSpec};

use super::SimulateError;
use crate::splits::Category;
use mocap_recording::tf::FrameTransforms;
use mocap_recording::topic::{self, metadata};
use mocap_recording::truth::{TruthMessages, TruthSample};
use mocap_recording::{Record, RecordingWriter};

/// Clean pieces of a clip shorter than this are not used, s: a trial needs some motion
/// after its prologue.
pub const MIN_CLIP_PIECE_S: f64 = 2.0;

/// Frame of the simulated skeleton in `/tf`: `truth/<segment>` under `world` (ENU).
pub const TRUTH_TF_PREFIX: &str = "truth";

/// A retargeted BVH clip ready to drive trials: a whole file, or one clean piece of it.
#[derive(Debug)]
pub struct LoadedClip {
    /// The file it came from.
    pub path: PathBuf,
    /// `cmu` or the rig mapping file.
    pub rig: String,
    /// The clip.
    pub clip: RetargetedClip,
    /// Which clean piece of the file this is (1-based), when the file had to be cut at a
    /// glitch (`mocap_bvh::RetargetedClip::clean_pieces`).
    pub piece: Option<usize>,
}

impl LoadedClip {
    /// Parse and retarget `path` with `rig` (the CMU mapping when `None`).
    pub fn load(path: &Path, rig: Option<&Path>) -> Result<Self, SimulateError> {
        let (mapping, rig_name) = match rig {
            Some(rig_path) => {
                let text =
                    std::fs::read_to_string(rig_path).map_err(|cause| SimulateError::Io {
                        path: rig_path.to_path_buf(),
                        action: "read",
                        cause,
                    })?;
                let mapping = RigMapping::from_toml(&text).map_err(|e| SimulateError::Bvh {
                    path: rig_path.to_path_buf(),
                    message: e.to_string(),
                })?;
                (mapping, rig_path.display().to_string())
            }
            None => (RigMapping::cmu(), "cmu".to_string()),
        };
        let text = std::fs::read_to_string(path).map_err(|cause| SimulateError::Io {
            path: path.to_path_buf(),
            action: "read",
            cause,
        })?;
        let bvh_error = |message: String| SimulateError::Bvh {
            path: path.to_path_buf(),
            message,
        };
        let bvh = mocap_bvh::Bvh::parse(&text).map_err(|e| bvh_error(e.to_string()))?;
        let clip = mocap_bvh::retarget(&bvh, &mapping, &RetargetSettings::default())
            .map_err(|e| bvh_error(e.to_string()))?;
        Ok(Self {
            path: path.to_path_buf(),
            rig: rig_name,
            clip,
            piece: None,
        })
    }

    /// Why the clip is not human motion (`mocap_bvh`'s glitch rule: a step faster than the
    /// fastest human segment, or a one-frame jump), if it is not.
    pub fn glitch(&self) -> Option<String> {
        self.clip
            .glitch(mocap_bvh::MAX_HUMAN_ROTATION_DEG_S)
            .map(|glitch| glitch.to_string())
    }

    /// The clip as the simulator may use it: itself when clean, else its clean pieces of at
    /// least [`MIN_CLIP_PIECE_S`] (cut at one-frame jumps); `Err` with the reason when
    /// nothing of it is usable (a flip the retargeting could not repair).
    pub fn usable(self) -> Result<Vec<LoadedClip>, String> {
        let Some(glitch) = self.glitch() else {
            return Ok(vec![self]);
        };
        let pieces = self
            .clip
            .clean_pieces(mocap_bvh::MAX_HUMAN_ROTATION_DEG_S, MIN_CLIP_PIECE_S);
        if pieces.is_empty() {
            return Err(glitch);
        }
        Ok(pieces
            .into_iter()
            .enumerate()
            .map(|(i, clip)| LoadedClip {
                path: self.path.clone(),
                rig: self.rig.clone(),
                clip,
                piece: Some(i + 1),
            })
            .collect())
    }

    /// The clip's file stem (`005_09`), the same for every piece of the file.
    pub fn file_stem(&self) -> String {
        self.path
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
    }

    /// The clip's name: the file stem (`005_01`), with the piece (`005_09_p2`).
    pub fn stem(&self) -> String {
        let stem = self.file_stem();
        match self.piece {
            Some(piece) => format!("{stem}_p{piece}"),
            None => stem,
        }
    }

    /// The performer: the subject part of a CMU file name (`005` of `005_09.bvh`), else
    /// the whole stem.
    pub fn performer(&self) -> String {
        let stem = self.file_stem();
        match stem.split_once('_') {
            Some((performer, _)) => performer.to_owned(),
            None => stem,
        }
    }
}

/// What a trial's subject does.
#[derive(Debug, Clone)]
pub enum MotionChoice {
    /// A procedural pattern or arbitrary motion.
    Procedural(MotionKind),
    /// A BVH clip.
    Bvh(Arc<LoadedClip>),
}

impl MotionChoice {
    /// The motion's name in the manifest and metadata (`boxing`, `bvh`).
    pub fn name(&self) -> &'static str {
        match self {
            MotionChoice::Procedural(kind) => kind.name(),
            MotionChoice::Bvh(_) => "bvh",
        }
    }
}

/// Everything that defines one trial.
#[derive(Debug, Clone)]
pub struct TrialPlan {
    /// Trial id (the benchmark's file stem).
    pub trial_id: String,
    /// Subject number (1–12 the benchmark's twelve, more a wider population).
    pub subject: u32,
    /// Seed of the population the subject is drawn from.
    pub population_seed: u64,
    /// The motion.
    pub motion: MotionChoice,
    /// Seconds of motion after the 3 s calibration hold (procedural), or at most this much
    /// of the clip (BVH, after a 4.2 s prologue; `None`: all of it).
    pub seconds: Option<f64>,
    /// Seed of every random choice of the trial.
    pub seed: u64,
    /// Garment preset.
    pub looseness: Looseness,
    /// IMUs per segment, 1 or 2.
    pub imus_per_segment: u8,
    /// The garment family (`None`: drawn from the training families by the seed).
    pub garment_family: Option<GarmentFamily>,
    /// Play the motion mirrored left to right (an augmentation).
    pub mirrored: bool,
    /// Play the motion this many times faster after the calibration hold (an augmentation;
    /// `None`: as it is).
    pub time_warp: Option<f64>,
    /// Which part of the evaluation protocol the trial belongs to, as the benchmark planned
    /// it (`mocapd dataset` and the report read it); `None` for a trial made on its own.
    pub category: Option<Category>,
}

/// Seconds of procedural motion when `--seconds` is not given.
pub const DEFAULT_SECONDS: f64 = 30.0;

impl TrialPlan {
    /// The default body for the plan's IMU count.
    pub fn base_skeleton(&self) -> Skeleton {
        if self.imus_per_segment == 2 {
            Skeleton::default_13_2imu()
        } else {
            Skeleton::default_13()
        }
    }

    /// Where the motion comes from: `pattern` (the paper's five), `daily` (activities of
    /// daily life), `arbitrary`, or the clip's corpus (`cmu` for the CMU rig, else `bvh`).
    pub fn source(&self) -> &'static str {
        match &self.motion {
            MotionChoice::Procedural(MotionKind::Arbitrary) => "arbitrary",
            MotionChoice::Procedural(kind) if kind.is_daily() => "daily",
            MotionChoice::Procedural(_) => "pattern",
            MotionChoice::Bvh(clip) if clip.rig == "cmu" => "cmu",
            MotionChoice::Bvh(_) => "bvh",
        }
    }

    /// The subject.
    pub fn subject(&self) -> Subject {
        Subject::generate(self.subject, self.population_seed)
    }

    /// The motion source for the subject, mirrored and time-warped as planned.
    pub fn motion_source(&self, subject: &Subject) -> Result<Box<dyn MotionSource>, SimulateError> {
        let mut source = self.plain_motion_source(subject)?;
        if let Some(factor) = self.time_warp {
            source = Box::new(
                TimeWarped::new(source, factor)
                    .map_err(|e| SimulateError::Setting(e.to_string()))?,
            );
        }
        if self.mirrored {
            source = Box::new(Mirrored::new(source));
        }
        Ok(source)
    }

    fn plain_motion_source(
        &self,
        subject: &Subject,
    ) -> Result<Box<dyn MotionSource>, SimulateError> {
        let segments = self.base_skeleton().segment_count();
        Ok(match &self.motion {
            MotionChoice::Procedural(kind) => kind.build(
                subject,
                self.seconds.unwrap_or(DEFAULT_SECONDS),
                segments,
                self.seed,
            ),
            MotionChoice::Bvh(clip) => Box::new(
                BvhMotion::new(&clip.clip, subject, segments, self.seconds, self.seed).map_err(
                    |e| SimulateError::Bvh {
                        path: clip.path.clone(),
                        message: e.to_string(),
                    },
                )?,
            ),
        })
    }

    /// The trial's simulation, its hub clock starting at `epoch_ns`.
    pub fn simulation(&self, epoch_ns: u64) -> Result<Simulation, SimulateError> {
        let subject = self.subject();
        let motion = self.motion_source(&subject)?;
        let mut spec = TrialSpec::new(self.trial_id.clone(), subject, self.seed, self.looseness);
        spec.epoch_ns = epoch_ns;
        spec.garment_family = self.garment_family;
        Ok(Simulation::new(spec, &self.base_skeleton(), motion)?)
    }

    /// The metadata records of a recording of this trial.
    pub fn metadata(&self, sim: &Simulation) -> Vec<(&'static str, BTreeMap<String, String>)> {
        let spec = serde_json::to_string(sim.spec()).expect("a trial spec serialises");
        let mut trial = BTreeMap::from([
            ("trial_id".to_string(), self.trial_id.clone()),
            ("spec".to_string(), spec),
            ("motion".to_string(), self.motion.name().to_string()),
            ("subject".to_string(), self.subject.to_string()),
            (
                "population_seed".to_string(),
                self.population_seed.to_string(),
            ),
            ("seed".to_string(), self.seed.to_string()),
            ("looseness".to_string(), self.looseness.name().to_string()),
            (
                "imus_per_segment".to_string(),
                self.imus_per_segment.to_string(),
            ),
            ("duration_s".to_string(), sim.duration_s().to_string()),
        ]);
        if let Some(seconds) = self.seconds {
            trial.insert("seconds".into(), seconds.to_string());
        }
        if let MotionChoice::Bvh(clip) = &self.motion {
            trial.insert("bvh_file".into(), clip.path.display().to_string());
            trial.insert("rig".into(), clip.rig.clone());
            trial.insert("clip".into(), clip.stem());
            trial.insert("performer".into(), clip.performer());
        }
        let shape = sim.garment_shape();
        trial.insert("garment_family".into(), shape.family.name().to_string());
        trial.insert(
            "garment_shape".into(),
            serde_json::to_string(shape).expect("a garment shape serialises"),
        );
        trial.insert("mirrored".into(), self.mirrored.to_string());
        trial.insert(
            "time_warp".into(),
            self.time_warp.unwrap_or(1.0).to_string(),
        );
        trial.insert("source".into(), self.source().to_string());
        if let Some(category) = self.category {
            trial.insert("split".into(), category.split().name().to_string());
            trial.insert("category".into(), category.name().to_string());
        }
        let nodes = serde_json::to_string(&sim.nodes()).expect("node infos serialise");
        vec![
            (metadata::TRIAL, trial),
            (
                metadata::SKELETON,
                BTreeMap::from([("toml".to_string(), sim.skeleton().to_toml_string())]),
            ),
            (
                metadata::NODES,
                BTreeMap::from([("json".to_string(), nodes)]),
            ),
            (metadata::VERSIONS, versions()),
        ]
    }
}

/// The `versions` metadata record.
pub fn versions() -> BTreeMap<String, String> {
    BTreeMap::from([
        ("mocapd".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("protocol".to_string(), mocap_protocol::VERSION.to_string()),
        (
            "mcap_crate".to_string(),
            mocap_recording::MCAP_CRATE_VERSION.to_string(),
        ),
    ])
}

/// What one written trial holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrialCounts {
    /// Datagrams on `/garment/datagram`.
    pub datagrams: u64,
    /// Truth frames (one message on each `/truth/*` topic and `/tf`).
    pub truth_frames: u64,
    /// Simulated seconds.
    pub duration_s: f64,
}

/// Run `sim` to its end into `writer`: datagrams with their receive times, truth as the
/// three `/truth/*` messages and the true skeleton on `/tf`. `on_frame` is called after
/// every truth frame (for progress); `stop` is checked there too. Returns `Interrupted`
/// when stopped, leaving the writer to the caller.
pub fn record_trial(
    sim: Simulation,
    writer: &RecordingWriter,
    stop: &AtomicBool,
    mut on_frame: impl FnMut(),
) -> Result<TrialCounts, SimulateError> {
    let skeleton = sim.skeleton().clone();
    let duration_s = sim.duration_s();
    let mut counts = TrialCounts {
        datagrams: 0,
        truth_frames: 0,
        duration_s,
    };
    for event in sim {
        match event {
            Event::Datagram(datagram) => {
                writer.write(Record::new(
                    &topic::GARMENT_DATAGRAM,
                    datagram.receive_time_ns,
                    datagram.bytes,
                ))?;
                counts.datagrams += 1;
            }
            Event::Truth(frame) => {
                for record in truth_records(&frame, &skeleton) {
                    writer.write(record)?;
                }
                counts.truth_frames += 1;
                on_frame();
                if stop.load(Ordering::Relaxed) {
                    return Err(SimulateError::Interrupted);
                }
            }
        }
    }
    Ok(counts)
}

/// The `/truth/*` and `/tf` records of one truth frame.
pub fn truth_records(frame: &mocap_sim::TruthFrame, skeleton: &Skeleton) -> [Record; 4] {
    let sample = TruthSample {
        frame: frame.frame,
        time_ns: frame.time_ns,
        q_earth_segment: &frame.q_earth_segment,
        segment_origins: &frame.segment_origins,
        q_parent_child: &frame.q_parent_child,
        q_segment_sensor: &frame.q_segment_sensor,
        q_earth_sensor: &frame.q_earth_sensor,
        sensor_positions: &frame.sensor_positions,
        ir_gap_mm: &frame.ir_gap_mm,
    };
    let [segments, joints, sensors] = TruthMessages::from_sample(&sample, skeleton).to_records();
    let tf = FrameTransforms::skeleton(
        frame.time_ns,
        "world",
        TRUTH_TF_PREFIX,
        skeleton,
        &frame.q_earth_segment,
        &frame.segment_origins,
    );
    [
        segments,
        joints,
        sensors,
        Record::new(&topic::TF, frame.time_ns, tf.to_json()),
    ]
}
