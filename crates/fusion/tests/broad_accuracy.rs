//! Accuracy on the 13 BROAD trials in ../shared/data/broad (one parameter set for all),
//! scored with the benchmark's metric. Skips with a notice outside CI when the data is
//! missing; fails under CI=true.

use std::fs::File;
use std::io::BufReader;

use mocap_fusion::broad::{BroadRmse, BroadRow, broad_rmse, parse_broad, run_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, Real, Settings};

/// Mean total RMSE the robust mode reaches (degrees), measured with the `broad` example.
const ROBUST_REACHED_DEG: f64 = 1.49;

fn trials() -> Option<Vec<(String, Vec<BroadRow>)>> {
    let dir = mocap_testdata::shared_data("broad")?;
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .filter(|path| path.extension().is_some_and(|e| e == "csv"))
        .collect();
    paths.sort();
    assert_eq!(
        paths.len(),
        13,
        "expected the 13 BROAD trials in {}",
        dir.display()
    );
    Some(
        paths
            .iter()
            .map(|path| {
                let rows = parse_broad(BufReader::new(File::open(path).unwrap())).unwrap();
                (
                    path.file_stem().unwrap().to_string_lossy().into_owned(),
                    rows,
                )
            })
            .collect(),
    )
}

/// Per-trial RMSE and the mean total, computed on both cores.
fn evaluate<T: Real>(
    settings: &Settings,
    trials: &[(String, Vec<BroadRow>)],
) -> (Vec<BroadRmse>, f64) {
    let per_trial: Vec<BroadRmse> = std::thread::scope(|scope| {
        let workers: Vec<_> = trials
            .chunks(trials.len().div_ceil(2))
            .map(|chunk| {
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|(_, rows)| {
                            broad_rmse(&run_broad::<T>(settings, rows).unwrap(), rows).unwrap()
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect()
    });
    for ((name, _), rmse) in trials.iter().zip(&per_trial) {
        println!(
            "{name}: total {:.2} heading {:.2} inclination {:.2}",
            rmse.total_deg, rmse.heading_deg, rmse.inclination_deg
        );
    }
    let mean = per_trial.iter().map(|r| r.total_deg).sum::<f64>() / per_trial.len() as f64;
    println!("mean total {mean:.3}°");
    (per_trial, mean)
}

#[test]
fn both_modes_reach_their_targets_on_all_13_trials() {
    let Some(trials) = trials() else { return };
    let (_, madgwick) = evaluate::<f64>(&Settings::madgwick(DEFAULT_MADGWICK_BETA), &trials);
    assert!(
        madgwick <= 5.0,
        "madgwick mode: mean total RMSE {madgwick:.3}° > 5.0°"
    );
    let (robust_trials, robust) = evaluate::<f64>(&Settings::robust(), &trials);
    assert!(
        robust <= ROBUST_REACHED_DEG + 0.2,
        "robust mode: mean total RMSE {robust:.3}°"
    );
    assert!(
        robust < madgwick,
        "robust {robust:.3}° should beat textbook {madgwick:.3}°"
    );
    // No trial may fall apart (a wrong frame shows as ~90° heading error).
    assert!(
        robust_trials
            .iter()
            .all(|r| r.total_deg < 8.0 && r.scored > 20_000)
    );
    // The f32 filter reaches the same accuracy.
    let (_, robust_f32) = evaluate::<f32>(&Settings::robust(), &trials);
    assert!(
        (robust_f32 - robust).abs() < 0.1,
        "f32 {robust_f32:.3}° vs f64 {robust:.3}°"
    );
}
