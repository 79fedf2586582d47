//! `mocapd`: the command line of the mocapd service. A thin binary: the arguments (clap)
//! are in [`args`], the libraries do the work, and this file parses, dispatches, and turns
//! every failure into one line on stderr and a non-zero exit (anyhow lives only here).
//!
//! Built without the default `lab` feature it is the hub's binary: `run` and `replay`
//! only, without the simulator, the report and the demo.

mod args;
mod drive;

use std::process::ExitCode;
#[cfg(feature = "lab")]
use std::sync::Arc;
#[cfg(feature = "lab")]
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Parser, Subcommand};

/// Inertial motion capture for IMUs sewn into loose clothes.
#[derive(Debug, Parser)]
#[command(name = "mocapd", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the service: garment datagrams in over UDP, 30 fps joint angles out.
    Run(args::RunArgs),
    /// Replay a recording through the pipeline, as fast as possible or in real time.
    Replay(args::ReplayArgs),
    /// Export a recording's joint angles (BVH for Blender and other animation tools).
    Export(args::ExportArgs),
    /// The whole system on loopback: a simulated garment streams into the service.
    #[cfg(feature = "lab")]
    Demo(args::DemoArgs),
    /// Simulate a loose garment: to an MCAP file, live over UDP, or the benchmark set.
    #[cfg(feature = "lab")]
    Simulate(args::SimulateArgs),
    /// Score recordings with ground truth: per-joint and overall Euler and geodesic errors.
    #[cfg(feature = "lab")]
    Eval(args::EvalArgs),
    /// Export simulated recordings as training data for the learned estimators.
    #[cfg(feature = "lab")]
    Dataset(args::DatasetArgs),
    /// Regenerate docs/report.md (Table I, Figs. 7-9, presets) from a benchmark.
    #[cfg(feature = "lab")]
    Report(args::ReportArgs),
    /// Choose a learned model's gate floors, per joint, on validation trials only.
    #[cfg(feature = "lab")]
    GateFloor(args::GateFloorArgs),
    /// Load `mocapd run` with N simulated garments for a while and measure it from outside.
    #[cfg(feature = "lab")]
    Soak(args::SoakArgs),
}

/// Exit code of a run stopped by SIGINT or SIGTERM (128 + SIGINT, the shell convention).
#[cfg(feature = "lab")]
const EXIT_INTERRUPTED: u8 = 130;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) => return clap_exit(&error),
    };
    match dispatch(cli) {
        Ok(code) => code,
        Err(error) => {
            // `{:#}` puts the cause chain on one line; a cause that spans lines (a TOML
            // parser's caret diagram) is folded into it.
            let text = format!("{error:#}");
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("mocapd: error: {}", line.join(" "));
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    init_logging(matches!(cli.command, Command::Run(_)));
    match cli.command {
        Command::Run(args) => drive::run(&args).map(|()| ExitCode::SUCCESS),
        Command::Replay(args) => drive::replay(&args).map(|()| ExitCode::SUCCESS),
        Command::Export(args) => export(&args).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "lab")]
        Command::Demo(args) => drive::demo(&args).map(|()| ExitCode::SUCCESS),
        #[cfg(feature = "lab")]
        Command::Eval(args) => {
            let report = mocap_lab::commands::eval(&(&args).into())?;
            println!("{}", report.to_table());
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "lab")]
        Command::GateFloor(args) => {
            let choice = mocap_lab::gate_floor::choose(&(&args).into())?;
            print!("{}", choice.to_markdown());
            if let Some(path) = &args.json {
                choice.write_json(path)?;
            }
            match &args.out {
                Some(out) => println!(
                    "wrote {} with floors {}",
                    out.display(),
                    choice.floors_text()
                ),
                None => println!("give --out to write the model with these floors"),
            }
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "lab")]
        Command::Dataset(args) => {
            let stop = interrupt_flag().context("installing the Ctrl-C handler")?;
            let complete = mocap_lab::commands::dataset(&(&args).into(), &stop)?;
            Ok(if complete {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_INTERRUPTED)
            })
        }
        #[cfg(feature = "lab")]
        Command::Report(args) => {
            let stop = interrupt_flag().context("installing the Ctrl-C handler")?;
            let summary = match mocap_lab::report::run(&(&args).into(), &stop) {
                Err(mocap_lab::report::ReportError::Interrupted) => {
                    eprintln!("mocapd: report interrupted; report.md not written");
                    return Ok(ExitCode::from(EXIT_INTERRUPTED));
                }
                other => other?,
            };
            println!(
                "wrote {} and {} figures from {} trials in {:.1} s{}",
                summary.report.display(),
                summary.figures.len(),
                summary.trials,
                summary.elapsed_s,
                summary
                    .figures_json
                    .map(|p| format!("; figures and frames dumped beside {}", p.display()))
                    .unwrap_or_default()
            );
            Ok(ExitCode::SUCCESS)
        }
        #[cfg(feature = "lab")]
        Command::Soak(args) => soak(&args),
        #[cfg(feature = "lab")]
        Command::Simulate(args) => {
            let stop = interrupt_flag().context("installing the Ctrl-C handler")?;
            let outcome = mocap_lab::simulate::run(&(&args).into(), &stop)?;
            println!("{}", outcome.summary);
            Ok(if outcome.interrupted {
                ExitCode::from(EXIT_INTERRUPTED)
            } else {
                ExitCode::SUCCESS
            })
        }
    }
}

/// `mocapd soak`: one soak, or the capacity search; the figures on stdout (Markdown).
#[cfg(feature = "lab")]
fn soak(args: &args::SoakArgs) -> anyhow::Result<ExitCode> {
    let stop = interrupt_flag().context("installing the Ctrl-C handler")?;
    let exe = std::env::current_exe().context("finding the mocapd executable")?;
    let options = args.options(exe);
    match args.capacity {
        Some(max) => {
            let report = mocap_lab::soak::capacity(&options, max, &stop, |run| {
                eprintln!(
                    "soak: {} garments: {:.2} % of the frames due, {}",
                    run.options.garments,
                    100.0 * run.frame_ratio(),
                    if run.sustained() {
                        "sustained"
                    } else {
                        "not sustained"
                    }
                );
            })?;
            print!("{}", report.to_markdown());
            if let Some(path) = &args.json {
                report.write_json(path)?;
            }
        }
        None => {
            let report = mocap_lab::soak::soak(&options, &stop)?;
            print!("{}", report.to_markdown());
            if let Some(path) = &args.json {
                report.write_json(path)?;
            }
        }
    }
    Ok(if stop.load(Ordering::Relaxed) {
        ExitCode::from(EXIT_INTERRUPTED)
    } else {
        ExitCode::SUCCESS
    })
}

/// `mocapd export`: the library converts, this writes the file and says what it wrote.
fn export(args: &args::ExportArgs) -> anyhow::Result<()> {
    match &args.format {
        args::ExportFormat::Bvh(bvh) => {
            let export = mocap_recording::bvh_export::export_bvh(&bvh.input, bvh.source)?;
            std::fs::write(&bvh.out, &export.text)
                .with_context(|| format!("writing {}", bvh.out.display()))?;
            let garment = export
                .garment
                .map(|g| format!(", garment {g}"))
                .unwrap_or_default();
            println!(
                "wrote {}: {} frames at 30 fps on skeleton {}{garment} ({} filled gaps, {} invalid joint values held)",
                bvh.out.display(),
                export.frames,
                export.skeleton,
                export.filled_frames,
                export.held_joints
            );
            Ok(())
        }
    }
}

/// Structured logs on stderr (stdout carries the joint angles). `RUST_LOG` filters them
/// (default: `info` for `run`, `warn` otherwise); `MOCAPD_LOG_FORMAT=json` for JSON lines.
fn init_logging(service: bool) {
    // tract warns about the ONNX opset at every model load: noise for a user.
    let default = if service {
        "info,tract_onnx=error,tract_hir=error,tract_core=error"
    } else {
        "warn,tract_onnx=error,tract_hir=error,tract_core=error"
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false);
    let _ = if std::env::var("MOCAPD_LOG_FORMAT").as_deref() == Ok("json") {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}

/// Help and version go to stdout with exit 0; a usage error becomes one line on stderr
/// (clap's message without its usage block) with clap's exit code 2.
fn clap_exit(error: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match error.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = error.print();
            ExitCode::from(u8::try_from(error.exit_code()).unwrap_or(2))
        }
        _ => {
            let rendered = error.render().to_string();
            let message = rendered
                .split("\n\n")
                .next()
                .unwrap_or_default()
                .lines()
                .map(str::trim)
                .collect::<Vec<_>>()
                .join(" ");
            let message = message.strip_prefix("error: ").unwrap_or(&message);
            eprintln!("mocapd: error: {message} (see --help)");
            ExitCode::from(2)
        }
    }
}

#[cfg(feature = "lab")]
/// A flag set by the first SIGINT or SIGTERM, so long commands can stop cleanly; a second
/// one exits at once. The handlers are installed before this returns.
fn interrupt_flag() -> std::io::Result<Arc<AtomicBool>> {
    use tokio::signal::unix::{SignalKind, signal};
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (mut interrupt, mut terminate) = runtime.block_on(async {
        Ok::<_, std::io::Error>((
            signal(SignalKind::interrupt())?,
            signal(SignalKind::terminate())?,
        ))
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            runtime.block_on(async {
                loop {
                    tokio::select! {
                        _ = interrupt.recv() => {}
                        _ = terminate.recv() => {}
                    }
                    if flag.swap(true, Ordering::SeqCst) {
                        eprintln!("mocapd: interrupted again, exiting now");
                        std::process::exit(i32::from(EXIT_INTERRUPTED));
                    }
                    eprintln!("mocapd: interrupted, stopping cleanly (again to exit at once)");
                }
            });
        })?;
    Ok(stop)
}
