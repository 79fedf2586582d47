//! Cross-implementation golden test: the textbook filter in f64 against the `ahrs` Python
//! package's Madgwick MARG over a committed BROAD slice (golden/regenerate.py), sample by
//! sample to 1e-6.

use std::fs::File;
use std::io::{BufRead, BufReader};

use mocap_fusion::broad::{BroadRow, parse_broad};
use mocap_fusion::{DEFAULT_MADGWICK_BETA, EarthFrame, Filter, Settings};
use nalgebra::{Quaternion, UnitQuaternion};

const SLICE: &str = "broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv";
const TOLERANCE: f64 = 1e-6;

fn slice() -> Vec<BroadRow> {
    parse_broad(BufReader::new(
        File::open(mocap_testdata::fixture(SLICE)).unwrap(),
    ))
    .unwrap()
}

/// `(t_s, q_nwu_sensor)` rows of the golden file.
fn golden() -> Vec<(f64, UnitQuaternion<f64>)> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/madgwick_marg_golden.csv");
    let reader = BufReader::new(File::open(&path).unwrap());
    reader
        .lines()
        .skip(1)
        .map(|line| {
            let cells: Vec<f64> = line
                .unwrap()
                .split(',')
                .map(|c| c.parse().unwrap())
                .collect();
            let q = Quaternion::new(cells[1], cells[2], cells[3], cells[4]);
            (cells[0], UnitQuaternion::new_unchecked(q))
        })
        .collect()
}

fn distance(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    (a.coords - b.coords).abs().max()
}

#[test]
fn ecompass_start_matches_the_independent_one() {
    let rows = slice();
    let golden = golden();
    let mut filter = Filter::<f64>::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap();
    filter.update(rows[0].t_s, &rows[0].sample()).unwrap();
    let start = filter.orientation(EarthFrame::Nwu).unwrap();
    assert!(
        distance(&start, &golden[0].1) < 1e-12,
        "{start:?} vs {:?}",
        golden[0].1
    );
}

#[test]
fn madgwick_f64_matches_ahrs_sample_by_sample() {
    let rows = slice();
    let golden = golden();
    assert_eq!(rows.len(), golden.len());
    let mut filter = Filter::<f64>::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap();
    // Start from the golden's own first orientation, then integrate with the timestamps.
    filter.update(rows[0].t_s, &rows[0].sample()).unwrap();
    filter.set_orientation(EarthFrame::Nwu, golden[0].1);
    let mut worst = 0.0f64;
    for (k, (row, (t_s, expected))) in rows.iter().zip(&golden).enumerate().skip(1) {
        assert_eq!(row.t_s, *t_s, "row {k}: timestamps differ");
        filter.update(row.t_s, &row.sample()).unwrap();
        let got = filter.orientation(EarthFrame::Nwu).unwrap();
        let error = distance(&got, expected);
        assert!(
            error < TOLERANCE,
            "row {k} (t = {t_s} s): {got:?} vs {expected:?}, off by {error:e}"
        );
        worst = worst.max(error);
    }
    // The slice covers rest and fast rotation: the filter really moved.
    assert!(golden[0].1.angle_to(&golden[golden.len() - 1].1) > 0.3);
    println!(
        "largest component difference over {} samples: {worst:e}",
        rows.len()
    );
}

#[test]
fn f32_tracks_f64_on_the_same_slice() {
    let rows = slice();
    let mut single = Filter::<f32>::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap();
    let mut double = Filter::<f64>::new(Settings::madgwick(DEFAULT_MADGWICK_BETA)).unwrap();
    let mut worst_rad = 0.0f64;
    for row in &rows {
        single.update(row.t_s, &row.sample()).unwrap();
        double.update(row.t_s, &row.sample()).unwrap();
        let q32 = single.orientation(EarthFrame::Enu).unwrap().cast::<f64>();
        let q64 = double.orientation(EarthFrame::Enu).unwrap();
        worst_rad = worst_rad.max(q32.angle_to(&q64));
    }
    assert!(
        worst_rad.to_degrees() < 0.05,
        "f32 drifted {}° from f64",
        worst_rad.to_degrees()
    );
}
