//! BROAD trials (Laidig, Caruso, Cereatti, Seel: "BROAD — A Benchmark for Robust Inertial
//! Orientation Estimation", Data 6(7), 2021) in the project's CSV form, and the benchmark's
//! error metric. Sans-IO: the caller opens the file.

use std::io::BufRead;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::{EarthFrame, Filter, Real, Sample, Settings, SettingsError, UpdateError};

/// The header every trial CSV starts with.
pub const BROAD_HEADER: &str = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,opt_qw,opt_qx,opt_qy,opt_qz,movement";

/// One row of a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroadRow {
    /// Time since the trial's start, s.
    pub t_s: f64,
    /// Gyroscope, rad/s, sensor frame.
    pub gyro_rad_per_s: [f64; 3],
    /// Accelerometer, m/s², sensor frame.
    pub accel_m_per_s2: [f64; 3],
    /// Magnetometer, µT, sensor frame.
    pub mag_ut: [f64; 3],
    /// Optical ground truth `q_enu_sensor` as `[w, x, y, z]`; `None` where markers were lost.
    pub q_enu_sensor_truth: Option<[f64; 4]>,
    /// The benchmark scores this sample.
    pub movement: bool,
}

impl BroadRow {
    /// The sample in the filter's scalar type.
    pub fn sample<T: Real>(&self) -> Sample<T> {
        let v = |a: [f64; 3]| Vector3::new(T::of(a[0]), T::of(a[1]), T::of(a[2]));
        Sample::marg(
            v(self.gyro_rad_per_s),
            v(self.accel_m_per_s2),
            v(self.mag_ut),
        )
    }
}

/// Why a trial could not be read or scored.
#[derive(Debug, Error)]
pub enum BroadError {
    /// The reader failed.
    #[error("reading the trial failed: {0}")]
    Io(#[from] std::io::Error),
    /// The first line is not [`BROAD_HEADER`].
    #[error("unexpected header `{found}`")]
    Header {
        /// The header found.
        found: String,
    },
    /// A row does not have 15 columns.
    #[error("line {line}: {found} columns instead of 15")]
    Columns {
        /// 1-based line number.
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A cell is not a number.
    #[error("line {line}, column {column}: `{text}` is not a number")]
    Number {
        /// 1-based line number.
        line: usize,
        /// 1-based column number.
        column: usize,
        /// The cell.
        text: String,
    },
    /// Estimates and trial differ in length.
    #[error("{estimates} estimates for {samples} samples")]
    Length {
        /// Estimates given.
        estimates: usize,
        /// Samples in the trial.
        samples: usize,
    },
    /// The filter settings are invalid.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// The filter rejected a sample.
    #[error("sample {index}: {source}")]
    Update {
        /// 0-based sample index.
        index: usize,
        /// The filter's reason.
        source: UpdateError,
    },
}

/// Parses a trial CSV ([`BROAD_HEADER`], then one row per sample; `nan` for lost markers).
pub fn parse_broad(reader: impl BufRead) -> Result<Vec<BroadRow>, BroadError> {
    let mut lines = reader.lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    if header.trim_end() != BROAD_HEADER {
        return Err(BroadError::Header { found: header });
    }
    let mut rows = Vec::new();
    for (index, line) in lines.enumerate() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let number = index + 2;
        let mut cells = [0.0f64; 15];
        let mut count = 0;
        for (column, text) in line.trim_end().split(',').enumerate() {
            if column < 15 {
                cells[column] = text.trim().parse().map_err(|_| BroadError::Number {
                    line: number,
                    column: column + 1,
                    text: text.to_owned(),
                })?;
            }
            count += 1;
        }
        if count != 15 {
            return Err(BroadError::Columns {
                line: number,
                found: count,
            });
        }
        let truth = [cells[10], cells[11], cells[12], cells[13]];
        rows.push(BroadRow {
            t_s: cells[0],
            gyro_rad_per_s: [cells[1], cells[2], cells[3]],
            accel_m_per_s2: [cells[4], cells[5], cells[6]],
            mag_ut: [cells[7], cells[8], cells[9]],
            q_enu_sensor_truth: truth.iter().all(|c| c.is_finite()).then_some(truth),
            movement: cells[14] > 0.5,
        });
    }
    Ok(rows)
}

/// Runs a fresh filter over a trial with per-sample periods from the timestamps and returns
/// `q_enu_sensor` for every row (identity before initialisation).
pub fn run_broad<T: Real>(
    settings: &Settings,
    rows: &[BroadRow],
) -> Result<Vec<UnitQuaternion<f64>>, BroadError> {
    let mut filter = Filter::<T>::new(settings.clone())?;
    rows.iter()
        .enumerate()
        .map(|(index, row)| {
            filter
                .update(row.t_s, &row.sample())
                .map_err(|source| BroadError::Update { index, source })?;
            let q = filter
                .orientation(EarthFrame::Enu)
                .unwrap_or_else(UnitQuaternion::identity);
            let q = q.quaternion();
            Ok(UnitQuaternion::from_quaternion(Quaternion::new(
                q.w.to_f64(),
                q.i.to_f64(),
                q.j.to_f64(),
                q.k.to_f64(),
            )))
        })
        .collect()
}

/// BROAD's RMSE, degrees, over the scored samples with ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroadRmse {
    /// Total error `2·acos|w|` of `q_err = q_est ⊗ q_truth⁻¹`, degrees.
    pub total_deg: f64,
    /// Heading error `2·atan|z/w|`, degrees.
    pub heading_deg: f64,
    /// Inclination error `2·acos√(w² + z²)`, degrees.
    pub inclination_deg: f64,
    /// Samples scored (movement = 1 and ground truth present).
    pub scored: usize,
}

/// Scores `q_enu_sensor` estimates (one per row) with the metric of the BROAD paper's
/// example code: `q_err = q_est ⊗ q_truth⁻¹`, both sensor to ENU.
pub fn broad_rmse(
    estimates: &[UnitQuaternion<f64>],
    rows: &[BroadRow],
) -> Result<BroadRmse, BroadError> {
    if estimates.len() != rows.len() {
        return Err(BroadError::Length {
            estimates: estimates.len(),
            samples: rows.len(),
        });
    }
    let (mut total, mut heading, mut inclination, mut scored) = (0.0, 0.0, 0.0, 0usize);
    for (estimate, row) in estimates.iter().zip(rows) {
        let (true, Some([w, x, y, z])) = (row.movement, row.q_enu_sensor_truth) else {
            continue;
        };
        let truth = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let error = (estimate * truth.inverse()).into_inner();
        let total_rad = 2.0 * error.w.abs().min(1.0).acos();
        let heading_rad = 2.0 * (error.k / error.w).abs().atan();
        let inclination_rad = 2.0
            * (error.w * error.w + error.k * error.k)
                .sqrt()
                .min(1.0)
                .acos();
        total += total_rad * total_rad;
        heading += heading_rad * heading_rad;
        inclination += inclination_rad * inclination_rad;
        scored += 1;
    }
    let rmse = |sum: f64| (sum / scored as f64).sqrt().to_degrees();
    Ok(BroadRmse {
        total_deg: rmse(total),
        heading_deg: rmse(heading),
        inclination_deg: rmse(inclination),
        scored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t_s: f64, truth: Option<[f64; 4]>, movement: bool) -> BroadRow {
        BroadRow {
            t_s,
            gyro_rad_per_s: [0.0; 3],
            accel_m_per_s2: [0.0, 0.0, 9.81],
            mag_ut: [20.0, 0.0, -40.0],
            q_enu_sensor_truth: truth,
            movement,
        }
    }

    #[test]
    fn parses_rows_and_nan_truth() {
        let text = format!(
            "{BROAD_HEADER}\n0.0,1,2,3,4,5,6,7,8,9,nan,nan,nan,nan,0\n0.0035,1,2,3,4,5,6,7,8,9,1,0,0,0,1\n"
        );
        let rows = parse_broad(text.as_bytes()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].q_enu_sensor_truth, None);
        assert_eq!(rows[1].q_enu_sensor_truth, Some([1.0, 0.0, 0.0, 0.0]));
        assert!(rows[1].movement && !rows[0].movement);
        assert_eq!(rows[1].mag_ut, [7.0, 8.0, 9.0]);
        let bad = format!("{BROAD_HEADER}\n0.0,1,2,x,4,5,6,7,8,9,1,0,0,0,1\n");
        assert!(matches!(
            parse_broad(bad.as_bytes()),
            Err(BroadError::Number {
                line: 2,
                column: 4,
                ..
            })
        ));
        let short = format!("{BROAD_HEADER}\n0.0,1,2\n");
        assert!(matches!(
            parse_broad(short.as_bytes()),
            Err(BroadError::Columns { line: 2, found: 3 })
        ));
        assert!(matches!(
            parse_broad("t,a\n".as_bytes()),
            Err(BroadError::Header { .. })
        ));
    }

    #[test]
    fn metric_splits_heading_and_inclination() {
        let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
        let q = truth.quaternion();
        let rows = vec![
            row(0.0, Some([q.w, q.i, q.j, q.k]), true),
            row(1.0, None, true),
            row(2.0, Some([1.0, 0.0, 0.0, 0.0]), false),
        ];
        // A pure 10° heading error (about ENU up, applied in the earth frame).
        let heading_off = UnitQuaternion::from_euler_angles(0.0, 0.0, 10f64.to_radians()) * truth;
        let rmse = broad_rmse(&[heading_off; 3], &rows).unwrap();
        assert_eq!(rmse.scored, 1);
        assert!((rmse.total_deg - 10.0).abs() < 1e-9 && (rmse.heading_deg - 10.0).abs() < 1e-9);
        // acos near 1 turns rounding into ~1e-6°.
        assert!(rmse.inclination_deg < 1e-5);
        // A pure 4° tilt error.
        let tilted = UnitQuaternion::from_euler_angles(4f64.to_radians(), 0.0, 0.0) * truth;
        let rmse = broad_rmse(&[tilted; 3], &rows).unwrap();
        assert!((rmse.inclination_deg - 4.0).abs() < 1e-9 && rmse.heading_deg < 1e-5);
        assert!(matches!(
            broad_rmse(&[tilted], &rows),
            Err(BroadError::Length {
                estimates: 1,
                samples: 3
            })
        ));
    }
}
