//! Arguments and drivers of the service subcommands (`run`, `replay`, `demo`): flags that
//! override the config file, and what each command prints. `simulate` lives in
//! [`crate::simulate`]; the evaluation and dataset commands in [`crate::evaluate`] and
//! [`crate::dataset_export`].

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::Context;
use mocap_kinematics::ErrorReport;
use mocap_sim::{Looseness, MotionKind};

use crate::config::Config;
use crate::estimator::{self, EstimatorKind};

/// Flags shared by every command that runs the pipeline: the estimator.
#[derive(Debug, Clone, clap::Args)]
pub struct EstimatorArgs {
    /// Estimator: baseline (Eq. 2 with calibration-time displacements), hybrid (learned
    /// displacements in Eq. 2) or e2e (learned joint angles).
    #[arg(long, value_parser = parse_kind)]
    pub estimator: Option<EstimatorKind>,
    /// ONNX model of the hybrid or e2e estimator (default: the shipped model in models/).
    #[arg(long)]
    pub model: Option<PathBuf>,
}

fn parse_kind(name: &str) -> Result<EstimatorKind, String> {
    name.parse()
        .map_err(|e: estimator::LearnedError| e.to_string())
}

impl EstimatorArgs {
    /// Apply to a config.
    pub fn apply(&self, config: &mut Config) {
        if let Some(kind) = self.estimator {
            config.estimator.kind = kind;
        }
        if let Some(model) = &self.model {
            config.estimator.model = Some(model.clone());
        }
    }
}

/// The model a learned estimator uses: the configured one, else the shipped model for the
/// skeleton (`models/<kind>_<skeleton>.onnx` beside the executable's workspace or the
/// current directory).
pub fn model_path(config: &Config) -> Option<PathBuf> {
    if config.estimator.kind == EstimatorKind::Baseline {
        return None;
    }
    config.estimator.model.clone().or_else(|| {
        let name = format!("{}_{}.onnx", config.estimator.kind, config.skeleton);
        let candidates = [
            Path::new("models").join(&name),
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../models")
                .join(&name),
        ];
        candidates.into_iter().find(|p| p.is_file())
    })
}

/// Build the configured estimator for `skeleton`.
pub fn build_estimator(
    config: &Config,
    skeleton: &mocap_kinematics::Skeleton,
) -> anyhow::Result<Box<dyn estimator::Estimator>> {
    let model = model_path(config);
    estimator::learned::build(config.estimator.kind, model.as_deref(), skeleton)
        .map_err(anyhow::Error::from)
}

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
    /// Skeleton: default_13, default_13_2imu, default_15 or a skeleton TOML file.
    #[arg(long)]
    pub skeleton: Option<String>,
    /// Append joint angles as JSON lines to this file.
    #[arg(long)]
    pub jsonl: Option<PathBuf>,
    /// Send each frame as a JSON datagram to this address (repeatable).
    #[arg(long = "udp-out")]
    pub udp_out: Vec<SocketAddr>,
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
        if self.quiet {
            config.output.stdout = false;
        }
        self.estimator.apply(&mut config);
        config.validate()?;
        Ok(config)
    }
}

/// Run the service until SIGINT or SIGTERM.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let config = args.config()?;
    let skeleton = config.load_skeleton()?;
    let estimator = build_estimator(&config, &skeleton)?;
    let runtime = runtime()?;
    runtime.block_on(async {
        let service = crate::service::Service::bind(config, skeleton, estimator)?;
        let summary = service.run(shutdown_signal()).await?;
        tracing::info!(
            frames = summary.counters.frames,
            datagrams = summary.counters.datagrams,
            malformed = summary.counters.malformed_total(),
            latency_p50_ms = summary.latency.p50_ms,
            latency_p99_ms = summary.latency.p99_ms,
            "stopped"
        );
        Ok(())
    })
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
    /// The estimator (default: the recorded configuration's).
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

/// Replay a recording.
pub fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let input = crate::replay::ReplayInput::open(&args.input)?;
    let mut config = input.config.clone();
    args.estimator.apply(&mut config);
    let estimator = build_estimator(&config, &input.skeleton)?;
    let started = std::time::Instant::now();
    let stdout = std::io::stdout();
    let summary = crate::replay::replay_to_file(
        &input,
        estimator,
        args.out.as_deref(),
        args.realtime,
        |frame| {
            if args.jsonl {
                use std::io::Write;
                let _ = writeln!(stdout.lock(), "{}", frame.joints.to_json());
            }
        },
    )
    .with_context(|| format!("replaying {}", args.input.display()))?;
    let wall = started.elapsed().as_secs_f64();
    if let Some(reason) = &summary.truncated {
        eprintln!(
            "mocapd: note: {} was cut short ({reason}); replayed what it holds",
            args.input.display()
        );
    }
    eprintln!(
        "replayed {} datagrams → {} frames; {:.1} s of recording in {:.2} s ({:.0}× real time, {:.0} frames/s){}",
        summary.datagrams,
        summary.frames,
        summary.recorded_s,
        wall,
        summary.recorded_s / wall.max(1e-9),
        summary.frames as f64 / wall.max(1e-9),
        summary
            .output
            .as_ref()
            .map(|o| format!("; wrote {}", o.path.display()))
            .unwrap_or_default(),
    );
    Ok(())
}

/// `mocapd demo`.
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
    /// The estimator.
    #[command(flatten)]
    pub estimator: EstimatorArgs,
}

fn parse_motion(name: &str) -> Result<MotionKind, String> {
    MotionKind::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = MotionKind::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown motion {name:?}; expected one of {}",
            names.join(", ")
        )
    })
}

fn parse_looseness(name: &str) -> Result<Looseness, String> {
    Looseness::from_name(name)
        .ok_or_else(|| format!("unknown looseness {name:?}; expected tight, loose or extreme"))
}

/// Run the demo and print its report.
pub fn demo(args: &DemoArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0) {
        anyhow::bail!("--seconds {} is not in (0, 3600]", args.seconds);
    }
    let mut config = match &args.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    args.estimator.apply(&mut config);
    config.validate()?;
    let skeleton = config.load_skeleton()?;
    let estimator = build_estimator(&config, &skeleton)?;
    let options = crate::demo::DemoOptions {
        seconds: args.seconds,
        motion: args.motion,
        looseness: args.looseness,
        subject: args.subject,
        seed: args.seed,
        out: args.out.clone(),
        table: !args.no_table,
    };
    println!(
        "mocapd demo: a simulated {} garment ({}, subject {}) streams over loopback UDP for {:.0} s; hold still, the first 3 s are the calibration T-pose",
        args.looseness,
        args.motion,
        args.subject,
        args.seconds + 3.0
    );
    let summary = runtime()?.block_on(crate::demo::run(config, estimator, options))?;
    println!("\n{}", render_accuracy(&summary.accuracy));
    println!(
        "frames {} at {:.2} fps · datagrams sent {} received {} · latency frame→output p50 {:.1} ms p99 {:.1} ms · processing p50 {:.0} µs p99 {:.0} µs · peak RSS {}",
        summary.frames,
        summary.frame_rate_hz,
        summary.datagrams.0,
        summary.datagrams.1,
        summary.latency.p50_ms,
        summary.latency.p99_ms,
        summary.processing_us.0,
        summary.processing_us.1,
        summary
            .peak_rss_kib
            .map_or("n/a".into(), |k| format!("{:.1} MiB", k as f64 / 1024.0)),
    );
    println!(
        "recorded to {} (open it in Foxglove, or `mocapd replay {}`)",
        summary.recording.display(),
        summary.recording.display()
    );
    Ok(())
}

/// A per-joint accuracy table.
pub fn render_accuracy(report: &ErrorReport) -> String {
    let f = |v: Option<f64>| v.map_or("   n/a".to_string(), |v| format!("{v:6.2}"));
    let mut out = String::from(
        "accuracy against the simulator's truth (degrees; Euler Z-Y'-X'', errors wrapped)\n",
    );
    out.push_str(&format!(
        "{:<16} {:>8} {:>8} {:>9} {:>8}\n",
        "joint", "RMSE", "MAE", "geodesic", "frames"
    ));
    for joint in &report.joints {
        out.push_str(&format!(
            "{:<16} {:>8} {:>8} {:>9} {:>8}\n",
            joint.joint,
            f(joint.errors.euler_rmse_deg),
            f(joint.errors.euler_mae_deg),
            f(joint.errors.geodesic_mean_deg),
            joint.errors.valid
        ));
    }
    out.push_str(&format!(
        "{:<16} {:>8} {:>8} {:>9} {:>8}",
        "overall",
        f(report.overall.euler_rmse_deg),
        f(report.overall.euler_mae_deg),
        f(report.overall.geodesic_mean_deg),
        report.overall.valid
    ));
    out
}

/// A tokio runtime on two worker threads (the hub has few cores).
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut terminate =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(signal) => signal,
                Err(error) => {
                    tracing::warn!(%error, "cannot watch SIGTERM; only SIGINT stops the service");
                    let _ = interrupt.await;
                    return;
                }
            };
        tokio::select! {
            _ = interrupt => tracing::info!("SIGINT: stopping"),
            _ = terminate.recv() => tracing::info!("SIGTERM: stopping"),
        }
    }
    #[cfg(not(unix))]
    {
        let _ = interrupt.await;
    }
}
