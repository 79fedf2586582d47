//! `mocapd simulate`: a simulated garment (crate `mocap-sim`) to an MCAP file, live over
//! UDP, or as the standard benchmark set.
//!
//! * `--out trial.mcap` writes the exact datagram bytes on `/garment/datagram` (log time =
//!   simulated hub receive time), the ground truth on `/truth/segments`, `/truth/joints`,
//!   `/truth/sensors`, the true skeleton on `/tf` (frames `truth/<segment>`), and metadata
//!   records `trial` (the `TrialSpec` JSON and the command's settings), `skeleton` (TOML),
//!   `nodes` and `versions`. The file is written as `trial.mcap.partial` and renamed when
//!   complete, so an interrupted run leaves nothing under the final name.
//! * `--udp HOST:PORT [--speed X]` sends the same datagrams, each when the wall clock
//!   reaches its simulated receive time ([`udp::live_epoch_ns`]: the trial's epoch is now,
//!   rounded up to a whole second, so hub and simulated clocks agree); with `--out` too, the
//!   file records exactly what was sent.
//! * `--benchmark DIR` writes the standard set ([`benchmark`]).
//!
//! The same trial settings and seed give the same bytes, whichever of the three writes
//! them (the epoch aside, which only moves log times).

pub mod benchmark;
pub mod manifest;
pub mod plan;
pub mod trial;
pub mod udp;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use mocap_sim::{Looseness, MotionKind};

use mocap_recording::{RecordingError, RecordingWriter, WriterOptions};
use trial::{LoadedClip, MotionChoice, TrialPlan};

pub use trial::{record_trial, truth_records};
pub use udp::live_epoch_ns;

/// Why a simulate command failed. Like [`RecordingError`], each message carries its cause
/// on one line.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    /// A setting is out of range.
    #[error("{0}")]
    Setting(String),
    /// A file could not be read or written.
    #[error("{path}: {action}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A BVH clip or rig mapping is unusable.
    #[error("{path}: {message}")]
    Bvh {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The simulator refused the trial.
    #[error("simulation: {0}")]
    Sim(mocap_sim::SimError),
    /// Writing the recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The UDP target is unusable.
    #[error("UDP target {target}: {cause}")]
    Udp {
        /// The target as given.
        target: String,
        /// The OS error.
        cause: std::io::Error,
    },
    /// Stopped by the user (Ctrl-C).
    #[error("interrupted")]
    Interrupted,
}

impl From<mocap_sim::SimError> for SimulateError {
    fn from(error: mocap_sim::SimError) -> Self {
        SimulateError::Sim(error)
    }
}

/// `mocapd simulate`: simulate a loose garment to MCAP, live UDP, or the benchmark set.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    /// Write the trial to this MCAP file.
    pub out: Option<PathBuf>,
    /// Stream the trial's datagrams live over UDP to HOST:PORT (with --out too: record them).
    pub udp: Option<String>,
    /// With --udp: play X times faster than real time.
    pub speed: f64,
    /// Write the standard benchmark set (one MCAP per trial and manifest.json) into DIR.
    pub benchmark: Option<PathBuf>,
    /// Subject number: 1-12 the paper-sized benchmark's twelve, up to 120 the benchmark's
    /// generated population.
    pub subject: u32,
    /// Motion: upper-arm-lifts, lower-arm-lifts, arm-swings, boxing, walking, arbitrary.
    pub motion: Option<MotionKind>,
    /// Drive the body with this BVH clip instead of a procedural motion.
    pub bvh: Option<PathBuf>,
    /// Rig mapping (TOML) of the BVH clips; default: the CMU rig.
    pub rig: Option<PathBuf>,
    /// Seconds of motion after the 3 s calibration hold (default 30; with --bvh: at most
    /// this much of the clip, played after a 4.2 s prologue; default all of it).
    pub seconds: Option<f64>,
    /// Seed of the trial (with --benchmark: the seed every trial seed derives from).
    pub seed: u64,
    /// Garment preset: tight, loose or extreme.
    pub looseness: Looseness,
    /// IMUs per segment, 1 or 2.
    pub imus_per_segment: u8,
    /// Seed of the 12-subject population (the same people in every trial by default).
    pub population_seed: u64,
    /// With --benchmark: folder of BVH clips [default: $MOCAP_SHARED_DATA/motion/cmu, else
    /// ../shared/data/motion/cmu].
    pub bvh_dir: Option<PathBuf>,
    /// With --benchmark: leave the BVH trials out.
    pub no_bvh: bool,
    /// With --benchmark: worker threads [default: the number of cores].
    pub jobs: Option<u16>,
    /// With `benchmark`: write only the trials of these categories (`None`: all).
    pub categories: Option<Vec<crate::splits::Category>>,
    /// With `benchmark`: subjects that play each training performer's clip
    /// ([`plan::SUBJECTS_PER_CLIP`] by default).
    pub train_clip_subjects: u32,
    /// The garment family (default: drawn from the training families by the seed).
    pub garment_family: Option<mocap_sim::GarmentFamily>,
    /// Mirror the motion left to right.
    pub mirror: bool,
    /// Play the motion this many times faster after the calibration hold.
    pub time_warp: Option<f64>,
}

/// How a simulate command ended, for the binary to print.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// One line (or a few) to print on stdout.
    pub summary: String,
    /// Whether the user stopped it (the binary exits 130).
    pub interrupted: bool,
}

/// Run `mocapd simulate`. `stop` is set by the binary's Ctrl-C handler.
pub fn run(args: &SimulateOptions, stop: &AtomicBool) -> Result<Outcome, SimulateError> {
    match &args.benchmark {
        Some(dir) => run_benchmark(args, dir.clone(), stop),
        None => run_single(args, stop),
    }
}

fn progress_bar(unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(0);
    let template = format!(
        "{{elapsed_precise}} [{{wide_bar}}] {{percent:>3}}% {{pos}}/{{len}} {unit} {{msg}} ETA {{eta}}"
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(&template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn run_single(args: &SimulateOptions, stop: &AtomicBool) -> Result<Outcome, SimulateError> {
    let started = Instant::now();
    if args.rig.is_some() && args.bvh.is_none() {
        return Err(SimulateError::Setting("--rig needs --bvh".into()));
    }
    let motion = match &args.bvh {
        Some(path) => {
            let clip = LoadedClip::load(path, args.rig.as_deref())?;
            if let Some(glitch) = clip.glitch() {
                eprintln!("warning: {}: {glitch}", path.display());
            }
            MotionChoice::Bvh(Arc::new(clip))
        }
        None => MotionChoice::Procedural(args.motion.unwrap_or(MotionKind::UpperArmLifts)),
    };
    let plan = TrialPlan {
        trial_id: trial_id(args, &motion),
        subject: args.subject,
        population_seed: args.population_seed,
        motion,
        seconds: args.seconds,
        seed: args.seed,
        looseness: args.looseness,
        imus_per_segment: args.imus_per_segment,
        garment_family: args.garment_family,
        mirrored: args.mirror,
        time_warp: args.time_warp,
        category: None,
    };
    let target = args.udp.as_deref().map(udp::resolve).transpose()?;
    let epoch_ns = match target {
        Some(_) => udp::live_epoch_ns(),
        None => mocap_sim::DEFAULT_EPOCH_NS,
    };
    let sim = plan.simulation(epoch_ns)?;
    let writer = match &args.out {
        Some(path) => {
            let writer = RecordingWriter::create(path, WriterOptions::offline())?;
            for (name, entries) in plan.metadata(&sim) {
                writer.write_metadata(name, entries)?;
            }
            Some(writer)
        }
        None => None,
    };
    let bar = progress_bar("frames");
    bar.set_length((sim.duration_s() * mocap_sim::TRUTH_RATE_HZ) as u64);
    let on_frame = || bar.inc(1);
    let result = match target {
        Some(target) => udp::stream(sim, target, args.speed, writer.as_ref(), stop, on_frame)
            .map(|c| (c.trial, Some((target, c.send_errors)))),
        None => {
            let Some(writer) = writer.as_ref() else {
                return Err(SimulateError::Setting(
                    "give --out FILE, --udp HOST:PORT or --benchmark DIR".into(),
                ));
            };
            trial::record_trial(sim, writer, stop, on_frame).map(|c| (c, None))
        }
    };
    bar.finish_and_clear();
    let (counts, sent) = match result {
        Ok(done) => done,
        Err(error) => {
            if let Some(writer) = writer {
                writer.discard()?;
            }
            return match error {
                SimulateError::Interrupted => Ok(Outcome {
                    summary: "interrupted; no file written".into(),
                    interrupted: true,
                }),
                other => Err(other),
            };
        }
    };
    let mut summary = format!(
        "{}: {:.1} s simulated ({} datagrams, {} truth frames) in {:.1} s",
        plan.trial_id,
        counts.duration_s,
        counts.datagrams,
        counts.truth_frames,
        started.elapsed().as_secs_f64()
    );
    if let Some((target, send_errors)) = sent {
        summary += &format!("; sent to {target}, {send_errors} send errors");
    }
    if let Some(writer) = writer {
        let recording = writer.finish()?;
        summary += &format!(
            "; wrote {} ({:.2} MB)",
            recording.path.display(),
            recording.bytes as f64 / 1e6
        );
    }
    Ok(Outcome {
        summary,
        interrupted: false,
    })
}

fn trial_id(args: &SimulateOptions, motion: &MotionChoice) -> String {
    let what = match motion {
        MotionChoice::Procedural(kind) => kind.name().to_string(),
        MotionChoice::Bvh(clip) => format!("bvh_{}", clip.stem()),
    };
    format!("s{:02}_{what}_seed{}", args.subject, args.seed)
}

/// The default BVH folder of the benchmark.
fn default_bvh_dir() -> PathBuf {
    match std::env::var_os("MOCAP_SHARED_DATA") {
        Some(root) => PathBuf::from(root).join("motion/cmu"),
        None => PathBuf::from("../shared/data/motion/cmu"),
    }
}

fn run_benchmark(
    args: &SimulateOptions,
    dir: PathBuf,
    stop: &AtomicBool,
) -> Result<Outcome, SimulateError> {
    let bvh_dir = match (&args.bvh_dir, args.no_bvh) {
        (_, true) => None,
        (Some(dir), false) => Some(dir.clone()),
        (None, false) => {
            let dir = default_bvh_dir();
            if !dir.is_dir() {
                return Err(SimulateError::Setting(format!(
                    "BVH folder {} not found: give --bvh-dir DIR, or --no-bvh to leave the clips out",
                    dir.display()
                )));
            }
            Some(dir)
        }
    };
    let jobs = crate::worker_threads(args.jobs);
    let settings = benchmark::BenchmarkSettings {
        dir,
        seed: args.seed,
        population_seed: args.population_seed,
        looseness: args.looseness,
        imus_per_segment: args.imus_per_segment,
        bvh_dir,
        rig: args.rig.clone(),
        jobs,
        categories: args.categories.clone(),
        train_clip_subjects: args.train_clip_subjects,
    };
    let bar = progress_bar("frames");
    let report = benchmark::run(&settings, stop, &bar);
    bar.finish_and_clear();
    let report = report?;
    let manifest = &report.manifest;
    let bytes: u64 = manifest.trials.iter().map(|t| t.bytes).sum();
    let summary = format!(
        "{}: {} of {} trials complete ({} written now, {} kept{}), {:.2} h simulated, {:.0} MB, \
         {} clips excluded (see manifest.json), {:.0} s on {} workers{}",
        settings.dir.display(),
        manifest.trials.len(),
        manifest.planned_trials,
        report.written,
        report.reused,
        if report.removed > 0 {
            format!(", {} no longer planned removed", report.removed)
        } else {
            String::new()
        },
        manifest.total_duration_s / 3600.0,
        bytes as f64 / 1e6,
        manifest.excluded_clips.len(),
        report.elapsed_s,
        jobs,
        if report.interrupted {
            "; interrupted: run the same command again to finish"
        } else {
            ""
        },
    );
    Ok(Outcome {
        summary,
        interrupted: report.interrupted,
    })
}
