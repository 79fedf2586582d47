//! Runs the filter over BROAD trials and prints the benchmark's RMSE per trial and as the
//! mean (total, heading, inclination; degrees).
//!
//! ```text
//! cargo run --release -p mocap-fusion --example broad -- \
//!     [--mode madgwick|robust] [--beta B] [--quat-out DIR] FILE.csv...
//! ```
//!
//! With `--quat-out DIR` it writes `DIR/<trial file name>` with `t_s,qw,qx,qy,qz`, one row
//! per input sample, the orientation sensor to ENU (for ../shared/tools/broad_score.py).

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use mocap_fusion::broad::{BroadRmse, broad_rmse, parse_broad, run_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, Settings};

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Mode {
    /// Madgwick's textbook filter (2010 report).
    Madgwick,
    /// The robust mode (the service's default).
    Robust,
}

/// BROAD evaluation of mocap-fusion.
#[derive(Parser, Debug)]
struct Args {
    /// Filter mode.
    #[arg(long, value_enum, default_value_t = Mode::Robust)]
    mode: Mode,
    /// Madgwick's β, rad/s (madgwick default 0.1). In robust mode it replaces the plain
    /// gravity step (time constant 2.5 s) by Madgwick's normalised step with this β.
    #[arg(long, allow_negative_numbers = true)]
    beta: Option<f64>,
    /// Folder for per-trial `t_s,qw,qx,qy,qz` files (sensor to ENU).
    #[arg(long)]
    quat_out: Option<PathBuf>,
    /// BROAD trial CSV files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: Args) -> Result<()> {
    let mut settings = match args.mode {
        Mode::Madgwick => Settings::madgwick(DEFAULT_MADGWICK_BETA),
        Mode::Robust => Settings::robust(),
    };
    if let Some(beta) = args.beta {
        settings.beta_rad_per_s = beta;
        if let Some(robust) = settings.robust.as_mut() {
            robust.gravity_time_constant_s = None;
        }
    }
    settings.validate().context("invalid settings")?;
    if let Some(dir) = &args.quat_out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let gravity_step = match settings.robust.as_ref().map(|r| r.gravity_time_constant_s) {
        Some(Some(tau)) => format!("plain gradient step, time constant {tau} s"),
        _ => format!(
            "normalised gradient step, beta {} rad/s",
            settings.beta_rad_per_s
        ),
    };
    println!("mode {:?}: {gravity_step}", args.mode);
    let mut all = Vec::new();
    for path in &args.files {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let rows = parse_broad(BufReader::new(file))
            .with_context(|| format!("reading {}", path.display()))?;
        let estimates = run_broad::<f64>(&settings, &rows)?;
        let rmse = broad_rmse(&estimates, &rows)?;
        let Some(name) = path.file_name() else {
            bail!("{} has no file name", path.display())
        };
        if let Some(dir) = &args.quat_out {
            let out = dir.join(name);
            let mut writer = BufWriter::new(
                File::create(&out).with_context(|| format!("creating {}", out.display()))?,
            );
            writeln!(writer, "t_s,qw,qx,qy,qz")?;
            for (row, q) in rows.iter().zip(&estimates) {
                writeln!(
                    writer,
                    "{:.6},{:.9},{:.9},{:.9},{:.9}",
                    row.t_s, q.w, q.i, q.j, q.k
                )?;
            }
            writer.flush()?;
        }
        let stem = path.file_stem().unwrap_or(name).to_string_lossy();
        print_row(&stem, &rmse);
        all.push(rmse);
    }
    let n = all.len() as f64;
    let mean = |f: fn(&BroadRmse) -> f64| all.iter().map(f).sum::<f64>() / n;
    println!(
        "MEAN over {} trials: total {:.2} heading {:.2} inclination {:.2}",
        all.len(),
        mean(|r| r.total_deg),
        mean(|r| r.heading_deg),
        mean(|r| r.inclination_deg)
    );
    Ok(())
}

fn print_row(name: &str, rmse: &BroadRmse) {
    println!(
        "{name}: total {:.2} heading {:.2} inclination {:.2} (deg, {} samples)",
        rmse.total_deg, rmse.heading_deg, rmse.inclination_deg, rmse.scored
    );
}
