//! Every subcommand's arguments (clap). The libraries take plain option structs; this is
//! the only place that knows the command line.

use std::net::SocketAddr;
use std::path::PathBuf;

use mocap_pipeline::EstimatorKind;
use mocap_recording::bvh_export::JointSource;
use mocap_service::{Config, EstimatorChoice};
#[cfg(feature = "lab")]
use mocap_sim::{Looseness, MotionKind};

/// Flags shared by every command that runs the pipeline: the estimator.
#[derive(Debug, Clone, clap::Args)]
pub struct EstimatorArgs {
    /// Estimator: baseline (Eq. 2 with calibration-time displacements), hybrid (learned
    /// displacements in Eq. 2) or e2e (learned joint angles).
    #[arg(long, value_parser = parse_kind)]
    pub estimator: Option<EstimatorKind>,
    /// ONNX model of the hybrid or e2e estimator (default: the shipped model for the
    /// skeleton, found in --models, then the install's share/mocapd/models, then ./models).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Folder searched first for the shipped models.
    #[arg(long, value_name = "DIR")]
    pub models: Option<PathBuf>,
    /// The garment served (tight, loose, extreme): its own shipped model runs, the network
    /// with gate floors chosen for that garment [default: estimator.garment; the demo:
    /// its --looseness].
    #[arg(long, value_name = "NAME")]
    pub garment: Option<String>,
}

impl EstimatorArgs {
    /// What was asked for.
    pub fn choice(&self) -> EstimatorChoice {
        EstimatorChoice {
            kind: self.estimator,
            model: self.model.clone(),
            models_dir: self.models.clone(),
            garment: self.garment.clone(),
        }
    }
}

fn parse_kind(name: &str) -> Result<EstimatorKind, String> {
    name.parse()
        .map_err(|e: mocap_pipeline::LearnedError| e.to_string())
}

/// The environment variable that sets the HTTP API token (`http.token`).
pub const API_TOKEN_ENV: &str = "MOCAPD_API_TOKEN";

/// `mocapd run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Configuration file (TOML; `mocapd.example.toml` documents every setting).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Receive garment datagrams on this address (default 0.0.0.0:9750).
    #[arg(long)]
    pub bind: Option<SocketAddr>,
    /// Serve the HTTP control and status API on this address (default 127.0.0.1:9751).
    #[arg(long)]
    pub http: Option<SocketAddr>,
    /// Do not serve the HTTP API.
    #[arg(long)]
    pub no_http: bool,
    /// Record everything to this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Folder of the recordings started over HTTP (default ./recordings).
    #[arg(long, value_name = "DIR")]
    pub recordings_dir: Option<PathBuf>,
    /// Bearer token every POST to the HTTP API must carry (needed to serve the API beyond
    /// loopback). Prefer MOCAPD_API_TOKEN or http.token: a flag shows in the process list.
    #[arg(long, value_name = "TOKEN")]
    pub api_token: Option<String>,
    /// Skeleton: default_13, default_13_2imu, default_15 or a skeleton TOML file.
    #[arg(long)]
    pub skeleton: Option<String>,
    /// Append joint angles as JSON lines to this file.
    #[arg(long)]
    pub jsonl: Option<PathBuf>,
    /// Send each frame as a JSON datagram to this address (repeatable).
    #[arg(long = "udp-out")]
    pub udp_out: Vec<SocketAddr>,
    /// Drive a VMC protocol receiver (VSeeFace, Warudo, …) at this address.
    #[arg(long, value_name = "HOST:PORT")]
    pub vmc: Option<SocketAddr>,
    /// Drive VRChat's full-body IK with OSC trackers at this address (VRChat listens on
    /// 127.0.0.1:9000); which trackers and the wearer's height: [output.vrchat].
    #[arg(long, value_name = "HOST:PORT")]
    pub vrchat: Option<SocketAddr>,
    /// Serve the live topics to the Foxglove app on this address (e.g. 127.0.0.1:8765;
    /// open ws://ADDR there).
    #[arg(long, value_name = "HOST:PORT")]
    pub foxglove: Option<SocketAddr>,
    /// Publish each frame (JSON, QoS 0) to mocapd/<hub>/<garment>/joints and a retained
    /// status to mocapd/<hub>/status on this MQTT broker; hub name, credentials:
    /// [output.mqtt].
    #[arg(long, value_name = "mqtt://HOST:PORT")]
    pub mqtt: Option<String>,
    /// Do not write joint angles to stdout.
    #[arg(long)]
    pub quiet: bool,
    /// The estimator.
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

impl RunArgs {
    /// The config file (or the defaults) with the flags applied, validated.
    pub fn config(&self) -> anyhow::Result<Config> {
        let mut config = match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        };
        if let Some(bind) = self.bind {
            config.network.bind = bind;
        }
        if let Some(http) = self.http {
            config.http.bind = http;
        }
        if self.no_http {
            config.http.enabled = false;
        }
        if let Some(record) = &self.record {
            config.recording.path = Some(record.clone());
        }
        if let Some(dir) = &self.recordings_dir {
            config.recording.dir = dir.clone();
        }
        // The flag, then the environment, then the file.
        let token = self.api_token.clone().or_else(|| {
            std::env::var(API_TOKEN_ENV)
                .ok()
                .filter(|t| !t.trim().is_empty())
        });
        if let Some(token) = token {
            config.http.token = Some(mocap_service::Secret::new(token.trim()));
        }
        if let Some(skeleton) = &self.skeleton {
            config.skeleton = skeleton.clone();
        }
        if let Some(jsonl) = &self.jsonl {
            config.output.jsonl = Some(jsonl.clone());
        }
        config
            .output
            .udp_targets
            .extend(self.udp_out.iter().copied());
        if let Some(vmc) = self.vmc {
            config.output.vmc = Some(vmc);
        }
        if let Some(vrchat) = self.vrchat {
            config.output.vrchat.target = Some(vrchat);
        }
        if let Some(foxglove) = self.foxglove {
            config.output.foxglove.listen = Some(foxglove);
        }
        if let Some(url) = &self.mqtt {
            config.output.mqtt.url = Some(url.clone());
        }
        if self.quiet {
            config.output.stdout = false;
        }
        self.estimator.choice().apply(&mut config);
        config.validate()?;
        Ok(config)
    }
}

/// `mocapd replay`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The recording to replay.
    pub input: PathBuf,
    /// Write the replay (datagrams, truth and the replayed frames) to this MCAP file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Pace the datagrams at their recorded rate instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// Write the replayed joint angles as JSON lines on stdout.
    #[arg(long)]
    pub jsonl: bool,
    /// Threads a learned network runs on [default: the number of cores, at most 4]; any
    /// number replays the same bytes.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..=64))]
    pub jobs: Option<u16>,
    /// The estimator (default: the recorded configuration's).
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

/// `mocapd export`: a recording's joint angles in another file format.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// The format.
    #[command(subcommand)]
    pub format: ExportFormat,
}

/// The formats of `mocapd export`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ExportFormat {
    /// BVH motion on the recording's skeleton (y up, centimetres, 30 fps; docs/output.md).
    Bvh(ExportBvhArgs),
}

/// `mocapd export bvh`.
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Example:
  mocapd export bvh session.mcap --out session.bvh
  mocapd export bvh trial.mcap --out truth.bvh --source truth

Blender: File > Import > Motion Capture (.bvh), Scale 0.01 (the file is in centimetres),
Forward -Z, Up Y (the defaults).")]
pub struct ExportBvhArgs {
    /// The recording (MCAP).
    pub input: PathBuf,
    /// The BVH file written (replaced if it exists).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Whose joint angles: estimate (/pose/joints) or truth (/truth/joints, simulated
    /// recordings).
    #[arg(long, default_value = "estimate", value_parser = parse_source)]
    pub source: JointSource,
}

fn parse_source(name: &str) -> Result<JointSource, String> {
    match name {
        "estimate" => Ok(JointSource::Estimate),
        "truth" => Ok(JointSource::Truth),
        _ => Err("expected estimate or truth".into()),
    }
}

/// `mocapd demo`.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, clap::Args)]
pub struct DemoArgs {
    /// Seconds of motion after the 3 s calibration T-pose.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Motion: upper-arm-lifts, lower-arm-lifts, arm-swings, boxing, walking, arbitrary.
    #[arg(long, default_value = "boxing", value_parser = parse_motion)]
    pub motion: MotionKind,
    /// Garment: tight, loose or extreme.
    #[arg(long, default_value = "loose", value_parser = parse_looseness)]
    pub looseness: Looseness,
    /// Simulated subject, 1–12.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=12))]
    pub subject: u32,
    /// Seed of the simulated trial.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Recording written.
    #[arg(long, default_value = "demo.mcap")]
    pub out: PathBuf,
    /// Do not draw the live table.
    #[arg(long)]
    pub no_table: bool,
    /// Configuration file (its sockets are replaced by loopback ones).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Drive a VMC protocol receiver (VSeeFace, Warudo, …) at this address.
    #[arg(long, value_name = "HOST:PORT")]
    pub vmc: Option<SocketAddr>,
    /// Drive VRChat's full-body IK with OSC trackers at this address.
    #[arg(long, value_name = "HOST:PORT")]
    pub vrchat: Option<SocketAddr>,
    /// Serve the live topics to the Foxglove app on this address (e.g. 127.0.0.1:8765).
    #[arg(long, value_name = "HOST:PORT")]
    pub foxglove: Option<SocketAddr>,
    /// Serve the HTTP API and the live 3D view on this address (default: loopback, a free
    /// port; the URL is printed).
    #[arg(long, value_name = "HOST:PORT")]
    pub http: Option<SocketAddr>,
    /// Publish each frame and a retained status to this MQTT broker.
    #[arg(long, value_name = "mqtt://HOST:PORT")]
    pub mqtt: Option<String>,
    /// The estimator.
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

#[cfg(feature = "lab")]
fn parse_looseness(name: &str) -> Result<Looseness, String> {
    Looseness::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Looseness::ALL.iter().map(|l| l.name()).collect();
        format!("expected one of {}", names.join(", "))
    })
}

#[cfg(feature = "lab")]
fn parse_motion(name: &str) -> Result<MotionKind, String> {
    MotionKind::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = MotionKind::EVERY.iter().map(|m| m.name()).collect();
        format!("expected one of {}", names.join(", "))
    })
}

#[cfg(feature = "lab")]
fn parse_family(name: &str) -> Result<mocap_sim::GarmentFamily, String> {
    mocap_sim::GarmentFamily::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = mocap_sim::GarmentFamily::ALL
            .iter()
            .map(|f| f.name())
            .collect();
        format!("expected one of {}", names.join(", "))
    })
}

#[cfg(feature = "lab")]
fn parse_category(name: &str) -> Result<mocap_lab::splits::Category, String> {
    mocap_lab::splits::Category::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = mocap_lab::splits::Category::ALL
            .iter()
            .map(|c| c.name())
            .collect();
        format!("expected one of {}", names.join(", "))
    })
}

#[cfg(feature = "lab")]
fn parse_positive(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err("expected a finite number greater than zero".into()),
    }
}

/// `mocapd simulate`: simulate a loose garment to MCAP, live UDP, or the benchmark set.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Examples:
  mocapd simulate --out trial.mcap --subject 3 --motion boxing --seconds 20
  mocapd simulate --out walk.mcap --bvh clip.bvh --rig my_rig.toml
  mocapd simulate --udp 127.0.0.1:PORT --speed 2 --motion arbitrary
  mocapd simulate --benchmark bench/ --seed 7 --looseness tight

Ctrl-C stops cleanly: no partial file is left under a final name; the benchmark's
manifest.json lists the trials that are complete, and running the same command again
finishes the rest.")]
#[command(group(clap::ArgGroup::new("output").required(true).multiple(true).args(["out", "udp", "benchmark"])))]
pub struct SimulateArgs {
    /// Write the trial to this MCAP file.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Stream the trial's datagrams live over UDP to HOST:PORT (with --out too: record them).
    #[arg(long, value_name = "HOST:PORT")]
    pub udp: Option<String>,
    /// With --udp: play X times faster than real time.
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = parse_positive, allow_negative_numbers = true, requires = "udp")]
    pub speed: f64,
    /// Write the standard benchmark set (one MCAP per trial and manifest.json) into DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "udp", "subject", "motion", "bvh", "seconds"])]
    pub benchmark: Option<PathBuf>,
    /// Subject number, 1-120 (1-12 are the paper-sized benchmark's; the benchmark draws
    /// training, validation and held-out subjects from all 120).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=120))]
    pub subject: u32,
    /// Motion: upper-arm-lifts, lower-arm-lifts, arm-swings, boxing, walking, arbitrary,
    /// reach-place, pick-up, sit-stand, stretch, turn, jump.
    #[arg(long, value_name = "NAME", value_parser = parse_motion, conflicts_with = "bvh")]
    pub motion: Option<MotionKind>,
    /// Drive the body with this BVH clip instead of a procedural motion.
    #[arg(long, value_name = "FILE")]
    pub bvh: Option<PathBuf>,
    /// Rig mapping (TOML) of the BVH clips; default: the CMU rig.
    #[arg(long, value_name = "MAP.toml")]
    pub rig: Option<PathBuf>,
    /// Seconds of motion after the 3 s calibration hold (default 30; with --bvh: at most
    /// this much of the clip, played after a 4.2 s prologue; default all of it).
    #[arg(long, value_name = "S", value_parser = parse_positive, allow_negative_numbers = true)]
    pub seconds: Option<f64>,
    /// Seed of the trial (with --benchmark: the seed every trial seed derives from).
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Garment preset: tight, loose or extreme.
    #[arg(long, value_name = "PRESET", default_value = "loose", value_parser = parse_looseness)]
    pub looseness: Looseness,
    /// IMUs per segment, 1 or 2.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub imus_per_segment: u8,
    /// Seed of the 12-subject population (the same people in every trial by default).
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub population_seed: u64,
    /// With --benchmark: folder of BVH clips [default: $MOCAP_SHARED_DATA/motion/cmu, else
    /// ../shared/data/motion/cmu].
    #[arg(long, value_name = "DIR", requires = "benchmark", conflicts_with_all = ["no_bvh", "out", "udp"])]
    pub bvh_dir: Option<PathBuf>,
    /// With --benchmark: leave the BVH trials out.
    #[arg(long, requires = "benchmark", conflicts_with_all = ["out", "udp"])]
    pub no_bvh: bool,
    /// With --benchmark: worker threads [default: the number of cores].
    #[arg(long, value_name = "N", requires = "benchmark", conflicts_with_all = ["out", "udp"], value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// With --benchmark: write only the trials of these categories (comma-separated: train,
    /// validation, test_seen, test_subjects, test_arbitrary, test_cmu, test_garment), each
    /// exactly the full benchmark's trial [default: all].
    #[arg(long, value_name = "LIST", value_delimiter = ',', requires = "benchmark", conflicts_with_all = ["out", "udp"], value_parser = parse_category)]
    pub categories: Option<Vec<mocap_lab::splits::Category>>,
    /// With --benchmark: subjects that play each training performer's BVH clip, each in
    /// its own augmented trial (validation and test clips: always 2).
    #[arg(long, value_name = "N", default_value_t = mocap_lab::simulate::plan::SUBJECTS_PER_CLIP, requires = "benchmark", conflicts_with_all = ["out", "udp"], value_parser = clap::value_parser!(u32).range(1..=96))]
    pub train_clip_subjects: u32,
    /// Garment family: regular, fitted-knit, shell, fleece or workwear (held out of
    /// training) [default: drawn from the training families by the seed].
    #[arg(long, value_name = "NAME", value_parser = parse_family, conflicts_with = "benchmark")]
    pub garment_family: Option<mocap_sim::GarmentFamily>,
    /// Mirror the motion left to right.
    #[arg(long, conflicts_with = "benchmark")]
    pub mirror: bool,
    /// Play the motion X times faster after the calibration hold (0.25-4).
    #[arg(long, value_name = "X", value_parser = parse_positive, conflicts_with = "benchmark")]
    pub time_warp: Option<f64>,
}

/// `mocapd report`.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Example:
  mocapd simulate --benchmark bench/ --seed 1
  mocapd dataset bench/ --out data/ && (train the models into models/, see training/README.md)
  mocapd report --benchmark bench/ --out docs/ --models models/

Models are found by their metadata (kind, skeleton, IMUs per segment, IR): a row takes the
model that fits its benchmark, preferring a file whose name contains the garment preset
(e2e_default_13_tight.onnx) over one that names none; rows without a fitting model or
benchmark are listed as not run.")]
pub struct ReportArgs {
    /// Benchmark folder (`mocapd simulate --benchmark`): Table I, Figs. 7-9 and its rows of
    /// the preset table.
    #[arg(long, value_name = "DIR")]
    pub benchmark: PathBuf,
    /// Output folder: writes report.md and img/report/*.svg into it.
    #[arg(long, value_name = "DIR", default_value = "docs")]
    pub out: PathBuf,
    /// Folder of ONNX models (hybrid and end-to-end) to evaluate.
    #[arg(long, value_name = "DIR", default_value = "models")]
    pub models: PathBuf,
    /// Another benchmark folder (another garment preset or IMUs per segment) for the preset
    /// table; repeatable.
    #[arg(long = "extra-benchmark", value_name = "DIR")]
    pub extra_benchmarks: Vec<PathBuf>,
    /// A folder of further models (say the forms trained side by side: absolute, residual,
    /// gated, recurrent), each scored on every benchmark it fits in the section "Forms
    /// compared".
    #[arg(long, value_name = "DIR")]
    pub compare: Option<PathBuf>,
    /// Seed of the 64/16/20 split of the seen trials: the `--split-seed` the training
    /// data was exported with (`mocapd dataset`).
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub split_seed: u64,
    /// Score at most N trials of each split per benchmark (evenly spaced in trial-id
    /// order), for a quick report.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub max_trials: Option<u64>,
    /// Also write every scored frame (estimate and truth) as CSV and the figures as JSON
    /// into DIR, for an independent check.
    #[arg(long, value_name = "DIR")]
    pub dump: Option<PathBuf>,
    /// Worker threads [default: the number of cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
}

/// `mocapd eval`.
#[cfg(feature = "lab")]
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
/// `mocapd gate-floor --confidence`: chosen per model, or given.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Confidence {
    /// `mocap_lab::gate_floor::auto_confidence`.
    Auto,
    /// In [0, 1).
    Given(f64),
}

#[cfg(feature = "lab")]
fn parse_confidence(text: &str) -> Result<Confidence, String> {
    if text == "auto" {
        return Ok(Confidence::Auto);
    }
    match text.parse::<f64>() {
        Ok(c) if (0.0..1.0).contains(&c) => Ok(Confidence::Given(c)),
        _ => Err(format!("expected auto or a number in [0, 1), got {text:?}")),
    }
}

/// `mocapd gate-floor`.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Example:
  mocapd gate-floor --model models/e2e_default_13.onnx \\
      --benchmark bench/loose --benchmark bench/tight --benchmark bench/extreme \\
      --out models/e2e_default_13.onnx

Only the validation trials of each benchmark are read (`mocapd simulate --benchmark DIR
--categories validation` makes just those), one set per garment and motion source. The
rule, per joint: the floors at which the joint's errors are at or below the baseline's in
every set and the gain is sure (--confidence: resampling the set's trials, the gain's lower
quantile is at or above 0; none: 1, the baseline), then the one with the lowest squared
errors relative to the baseline's, summed over the garments. The model with the chosen
floors is checked at or below the baseline in every set before it is written; otherwise
nothing is written. The output ends with a split-half check of the rule at several
confidences (chosen on odd-numbered validation subjects, scored on even-numbered ones, and
the other way round).")]
pub struct GateFloorArgs {
    /// The model: gated (floors from --floors), or without a gate (hybrid, absolute
    /// end-to-end: per joint the model or the baseline).
    #[arg(long, value_name = "FILE.onnx")]
    pub model: PathBuf,
    /// A benchmark folder (one per garment preset; give it again for each).
    #[arg(long = "benchmark", value_name = "DIR", required = true)]
    pub benchmarks: Vec<PathBuf>,
    /// Candidate floors, comma-separated, each in [0, 1]; 1 (the baseline) is always tried
    /// [default: 0 to 0.9 by 0.05].
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    pub floors: Option<Vec<f64>>,
    /// Write the model with the chosen floors here (may be --model itself).
    #[arg(long, value_name = "FILE.onnx")]
    pub out: Option<PathBuf>,
    /// Also write the sweep as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Worker threads [default: the number of cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// How sure the gain must be, in [0, 1): the bootstrap's lower 1 - C quantile of a
    /// joint's gain over the baseline (trials resampled) must be at or above 0 in every set;
    /// 0 asks only that the pooled errors be at or below the baseline's. `auto`: the
    /// confidence the split-half check favours (fewest sets worse on the other half).
    #[arg(long, value_name = "C|auto", default_value = "auto", value_parser = parse_confidence)]
    pub confidence: Confidence,
}

#[cfg(feature = "lab")]
impl From<&GateFloorArgs> for mocap_lab::gate_floor::GateFloorOptions {
    fn from(args: &GateFloorArgs) -> Self {
        Self {
            model: args.model.clone(),
            benchmarks: args.benchmarks.clone(),
            floors: args
                .floors
                .clone()
                .unwrap_or_else(mocap_lab::gate_floor::default_floors),
            out: args.out.clone(),
            jobs: args.jobs,
            confidence: match args.confidence {
                Confidence::Auto => None,
                Confidence::Given(c) => Some(c),
            },
        }
    }
}

/// `mocapd dataset`.
#[cfg(feature = "lab")]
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

#[cfg(feature = "lab")]
impl From<&SimulateArgs> for mocap_lab::simulate::SimulateOptions {
    fn from(args: &SimulateArgs) -> Self {
        Self {
            out: args.out.clone(),
            udp: args.udp.clone(),
            speed: args.speed,
            benchmark: args.benchmark.clone(),
            subject: args.subject,
            motion: args.motion,
            bvh: args.bvh.clone(),
            rig: args.rig.clone(),
            seconds: args.seconds,
            seed: args.seed,
            looseness: args.looseness,
            imus_per_segment: args.imus_per_segment,
            population_seed: args.population_seed,
            bvh_dir: args.bvh_dir.clone(),
            no_bvh: args.no_bvh,
            jobs: args.jobs,
            categories: args.categories.clone(),
            train_clip_subjects: args.train_clip_subjects,
            garment_family: args.garment_family,
            mirror: args.mirror,
            time_warp: args.time_warp,
        }
    }
}

#[cfg(feature = "lab")]
impl From<&ReportArgs> for mocap_lab::report::ReportOptions {
    fn from(args: &ReportArgs) -> Self {
        Self {
            benchmark: args.benchmark.clone(),
            out: args.out.clone(),
            models: args.models.clone(),
            extra_benchmarks: args.extra_benchmarks.clone(),
            compare: args.compare.clone(),
            split_seed: args.split_seed,
            max_trials: args.max_trials,
            dump: args.dump.clone(),
            jobs: args.jobs,
        }
    }
}

#[cfg(feature = "lab")]
impl From<&EvalArgs> for mocap_lab::commands::EvalOptions {
    fn from(args: &EvalArgs) -> Self {
        Self {
            inputs: args.inputs.clone(),
            json: args.json.clone(),
            estimator: args.estimator.choice(),
        }
    }
}

#[cfg(feature = "lab")]
impl From<&DatasetArgs> for mocap_lab::commands::DatasetOptions {
    fn from(args: &DatasetArgs) -> Self {
        Self {
            inputs: args.inputs.clone(),
            out: args.out.clone(),
            split_seed: args.split_seed,
        }
    }
}

/// `mocapd soak`.
#[cfg(feature = "lab")]
#[derive(Debug, Clone, clap::Args)]
#[command(after_help = "Examples:
  mocapd soak                                    # 4 garments x 26 IMUs x 200 Hz for 10 minutes
  mocapd soak --garments 2 --seconds 60 --estimator e2e
  mocapd soak --capacity 64 --cpu 0 --seconds 20 # the most garments one core sustains

The service is this binary's `mocapd run`, started as a child process with a config that
lists the garments (loopback ports, nothing on stdout); the simulated garments stream from
this process. Every --sample-every seconds the soak scrapes /metrics and reads the service's
resident memory and its socket's kernel drop counter. A run is sustained when >= 99 % of the
frames due (30 fps per garment) came out, <= 0.1 % of the datagrams were lost, the latency
p99 stayed within the jitter delay plus one frame and the service exited cleanly.")]
pub struct SoakArgs {
    /// Garments streaming at once.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub garments: u16,
    /// Seconds of motion per garment (after the 3 s calibration pose); per run with
    /// --capacity.
    #[arg(long, default_value_t = 600.0)]
    pub seconds: f64,
    /// Skeleton of the garments: default_13, default_13_2imu (26 IMUs), default_15.
    #[arg(long, default_value = "default_13_2imu")]
    pub skeleton: String,
    /// IMU sample rate, Hz.
    #[arg(long, default_value_t = 200.0)]
    pub rate_hz: f64,
    /// Garment: tight, loose or extreme.
    #[arg(long, default_value = "loose", value_parser = parse_looseness)]
    pub looseness: Looseness,
    /// Pin the service to this CPU (the simulated garments use the others).
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// Seconds between two samples.
    #[arg(long, default_value_t = 10.0)]
    pub sample_every: f64,
    /// Seed of the simulated garments.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Instead: find the most garments (up to this many) the service sustains, doubling
    /// then bisecting, one soak of --seconds each.
    #[arg(long, value_name = "MAX", value_parser = clap::value_parser!(u16).range(1..=1000))]
    pub capacity: Option<u16>,
    /// Also write the figures as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// The service's estimator.
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

#[cfg(feature = "lab")]
impl SoakArgs {
    /// The soak's options, the service being `exe run`.
    pub fn options(&self, exe: PathBuf) -> mocap_lab::soak::SoakOptions {
        let mut service_args = vec!["--quiet".to_string()];
        let e = &self.estimator;
        if let Some(kind) = e.estimator {
            service_args.extend(["--estimator".into(), kind.as_str().into()]);
        }
        for (flag, path) in [("--model", &e.model), ("--models", &e.models)] {
            if let Some(path) = path {
                service_args.extend([flag.into(), path.display().to_string()]);
            }
        }
        if let Some(garment) = &e.garment {
            service_args.extend(["--garment".into(), garment.clone()]);
        }
        mocap_lab::soak::SoakOptions {
            service_exe: exe,
            garments: self.garments,
            seconds: self.seconds,
            skeleton: self.skeleton.clone(),
            sample_rate_hz: self.rate_hz,
            looseness: self.looseness,
            service_args,
            service_cpu: self.cpu,
            sample_every_s: self.sample_every,
            seed: self.seed,
        }
    }
}
