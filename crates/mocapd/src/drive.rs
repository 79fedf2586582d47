//! The drivers of the service subcommands (`run`, `replay`, `demo`): build what the flags
//! ask for, run it, print what happened.

use std::time::Instant;

use anyhow::Context;
use mocap_recording::replay::{ReplayInput, replay_to_file};
use mocap_service::Service;

use crate::args::{ReplayArgs, RunArgs};

/// Run the service until SIGINT or SIGTERM.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let config = args.config()?;
    let skeleton = config.load_skeleton()?;
    let estimator = mocap_service::models::configured_estimator(&config, &skeleton)?;
    let runtime = runtime()?;
    runtime.block_on(async {
        let service = Service::bind(config, skeleton, estimator)?;
        let summary = service.run(shutdown_signal()).await?;
        let refused: u64 = summary
            .intake
            .refused
            .values()
            .flat_map(|r| r.values())
            .sum();
        tracing::info!(
            garments = summary.garments.len(),
            frames = summary.counters.frames,
            datagrams = summary.counters.datagrams,
            malformed = summary.counters.malformed_total(),
            refused,
            ingest_dropped = summary.intake.ingest_dropped,
            latency_p50_ms = summary.latency.p50_ms,
            latency_p99_ms = summary.latency.p99_ms,
            processing_p99_us = summary.processing_us.1,
            recording_failures = summary.recording_failures,
            "stopped"
        );
        Ok(())
    })
}

/// Replay a recording.
pub fn replay(args: &ReplayArgs) -> anyhow::Result<()> {
    let mut input = ReplayInput::open(&args.input)?;
    if let Some(jobs) = args.jobs {
        input.set_lanes(usize::from(jobs));
    }
    if args.realtime {
        // Paced like the live run, frames leave as they did live, not in batches.
        input.batch = 1;
    }
    // The live run's kernel width, before any model is read: its networks' rounding.
    let width = input
        .tract_512_bit_kernels
        .map(mocap_pipeline::plan_512_bit_kernels);
    // Every garment gets its own estimator; the first is built here, so a missing or
    // refused model is an error before anything is replayed.
    let choice = args.estimator.choice();
    let (recorded, skeleton) = (input.estimator.clone(), input.skeleton.clone());
    let first_loaded = choice.for_recording(recorded.as_ref(), &skeleton)?;
    // Only a network rounds: the baseline reads no model.
    if let Some(Err(error)) = width
        && first_loaded.record.model.is_some()
    {
        eprintln!(
            "mocapd: note: {}: the live run's kernel width cannot be used ({error}); learned estimates may differ from its in f32 rounding",
            args.input.display()
        );
    }
    let mut first = Some(first_loaded.estimator);
    let estimator = move || {
        first.take().unwrap_or_else(|| {
            choice
                .for_recording(recorded.as_ref(), &skeleton)
                .expect("the same model loaded a moment ago")
                .estimator
        })
    };
    let started = Instant::now();
    let stdout = std::io::stdout();
    let summary = replay_to_file(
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

/// Run the demo and print its report.
#[cfg(feature = "lab")]
pub fn demo(args: &crate::args::DemoArgs) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0) {
        anyhow::bail!("--seconds {} is not in (0, 3600]", args.seconds);
    }
    let mut config = match &args.config {
        Some(path) => mocap_service::Config::load(path)?,
        None => mocap_service::Config::default(),
    };
    args.estimator.choice().apply(&mut config);
    // The demo knows its garment: its own model runs unless another was asked for.
    if config.estimator.garment.is_none() {
        config.estimator.garment = Some(args.looseness.name().to_owned());
    }
    if let Some(vmc) = args.vmc {
        config.output.vmc = Some(vmc);
    }
    if let Some(vrchat) = args.vrchat {
        config.output.vrchat.target = Some(vrchat);
    }
    if let Some(foxglove) = args.foxglove {
        config.output.foxglove.listen = Some(foxglove);
    }
    if let Some(url) = &args.mqtt {
        config.output.mqtt.url = Some(url.clone());
    }
    config.validate()?;
    let skeleton = config.load_skeleton()?;
    let estimator = mocap_service::models::configured_estimator(&config, &skeleton)?;
    let options = mocap_lab::demo::DemoOptions {
        seconds: args.seconds,
        motion: args.motion,
        looseness: args.looseness,
        subject: args.subject,
        seed: args.seed,
        out: args.out.clone(),
        table: !args.no_table,
        http: args.http,
    };
    println!(
        "mocapd demo: a simulated {} garment ({}, subject {}) streams over loopback UDP for {:.0} s; hold still, the first 3 s are the calibration T-pose",
        args.looseness,
        args.motion,
        args.subject,
        args.seconds + 3.0
    );
    if let Some(addr) = config.output.foxglove.listen {
        println!(
            "Foxglove live: in the Foxglove app, Open connection → Foxglove WebSocket → ws://{addr}"
        );
    }
    if let Some(url) = &config.output.mqtt.url {
        let hub = (config.output.mqtt.hub.clone()).unwrap_or_else(mocap_service::mqtt::default_hub);
        println!(
            "MQTT: frames on {} and the hub's status on {} at {url} (mosquitto_sub -h HOST -t 'mocapd/#' -v)",
            mocap_service::mqtt::joints_topic(&hub, 1).replace("/1/", "/<garment>/"),
            mocap_service::mqtt::status_topic(&hub),
        );
    }
    let summary = runtime()?.block_on(mocap_lab::demo::run(config, estimator, options))?;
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
#[cfg(feature = "lab")]
fn render_accuracy(report: &mocap_kinematics::ErrorReport) -> String {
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
async fn shutdown_signal() {
    let interrupt = tokio::signal::ctrl_c();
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
