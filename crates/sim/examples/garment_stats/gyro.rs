//! Statistics from the simulated readings of error-free IMUs: the lag of each sensor behind
//! its segment, and the magnetic field the sensors see in the room.
//!
//! Lag: the sensor's angular velocity (gyroscope, rotated to earth by the integrated
//! orientation) is cross-correlated with its segment's (differentiated from the motion); the
//! delay of the correlation peak, refined by a parabola through its neighbours, is the lag.

use mocap_kinematics::Skeleton;
use mocap_sim::imu::ImuErrors;
use mocap_sim::motion::BodyPose;
use mocap_sim::{Looseness, MotionKind, MotionSource, Subject, TrialSpec, TruthFrame};
use nalgebra::{UnitQuaternion, Vector3};

use crate::Settings;
use crate::common::{GROUPS, frame_time, group_of, quantile, quantile_cells, row};
use crate::truth::MOTION_FROM_S;

/// Motions of the gyroscope runs: fast (boxing, swings), slow (lifts), and walking for the
/// magnetic field along a path.
pub const MOTIONS: [MotionKind; 4] = [
    MotionKind::Boxing,
    MotionKind::ArmSwings,
    MotionKind::UpperArmLifts,
    MotionKind::Walking,
];
/// Sample rate of the gyroscope runs, Hz: 5 ms lag steps before the parabolic refinement.
const RATE_HZ: f64 = 200.0;
/// Lags searched, samples (−50 ms to +300 ms).
const LAGS: std::ops::RangeInclusive<i64> = -10..=60;

/// One trial's measurements.
pub struct GyroStats {
    kind: MotionKind,
    preset: Looseness,
    /// Per IMU: (segment group, lag in ms, peak correlation, p95 segment speed in rad/s).
    lags: Vec<(usize, f64, f64, f64)>,
    /// Per reading: |B| − |B_earth| (µT), and the heading error the horizontal field implies
    /// (degrees), for every sensor.
    field: Vec<(f64, f64)>,
}

fn perfect() -> ImuErrors {
    ImuErrors {
        gyro_noise: 0.0,
        gyro_bias: 0.0,
        gyro_bias_walk: 0.0,
        gyro_temp_coeff: 0.0,
        accel_noise: 0.0,
        accel_bias: 0.0,
        accel_bias_walk: 0.0,
        accel_temp_coeff: 0.0,
        scale_error: 0.0,
        mag_noise: 0.0,
        hard_iron: 0.0,
        soft_iron: 0.0,
        temp_noise: 0.0,
        ir_noise_mm: 0.0,
    }
}

/// Run one trial with error-free IMUs at [`RATE_HZ`] and measure it.
pub fn measure(
    settings: &Settings,
    subject: &Subject,
    kind: MotionKind,
    preset: Looseness,
) -> GyroStats {
    let base = Skeleton::default_13();
    let seconds = settings.seconds.min(20.0);
    let seed = settings.seed * 1000 + u64::from(subject.id) * 10 + kind as u64;
    let mut spec = TrialSpec::new("garment-lag", subject.clone(), seed, preset);
    spec.imu_errors = perfect();
    spec.sample_rate_hz = RATE_HZ;
    let earth = spec.earth_field.enu();
    // A second copy of the same motion gives the segments' own angular velocity at any time.
    let motion = kind.build(subject, seconds, 13, seed);
    let trial = crate::common::run(spec, &base, kind.build(subject, seconds, 13, seed), true);
    let mut pose = [BodyPose::identity(13), BodyPose::identity(13)];
    let mut lags = Vec::new();
    let mut field = Vec::new();
    for (imu, readings) in trial.readings.iter().enumerate() {
        let segment = trial.skeleton.imu_segment(imu).expect("flat IMU index");
        let mut q = truth_at(&trial.truth, readings[0].t, imu);
        let mut sensor = Vec::with_capacity(readings.len());
        let mut limb = Vec::with_capacity(readings.len());
        for (i, r) in readings.iter().enumerate() {
            if i > 0 {
                let previous = &readings[i - 1];
                let omega = (previous.gyro + r.gyro) * 0.5;
                q *= UnitQuaternion::from_scaled_axis(omega * (r.t - previous.t));
            }
            if r.t < MOTION_FROM_S {
                continue;
            }
            sensor.push(q * r.gyro);
            limb.push(segment_rate(motion.as_ref(), &mut pose, segment, r.t));
            // The field in earth from the true orientation, at readings within 0.3 ms of a
            // truth frame (integrating the gyroscope at this rate drifts by a degree or two).
            let frame = (r.t * 30.0).round();
            if let Some(f) = trial.truth.get(frame as usize)
                && (frame / 30.0 - r.t).abs() < 3e-4
            {
                let b = f.q_earth_sensor[imu] * r.mag;
                field.push((b.norm() - earth.norm(), b.x.atan2(b.y).to_degrees()));
            }
        }
        let (lag, peak) = cross_correlation_lag(&limb, &sensor);
        let period_ms =
            1000.0 * (readings[readings.len() - 1].t - readings[0].t) / (readings.len() - 1) as f64;
        let mut speeds: Vec<f64> = limb.iter().map(|w| w.norm()).collect();
        lags.push((
            group_of(segment),
            lag * period_ms,
            peak,
            quantile(&mut speeds, 0.95),
        ));
    }
    GyroStats {
        kind,
        preset,
        lags,
        field,
    }
}

/// The segment's angular velocity in earth, rad/s, by a 1 ms central difference.
fn segment_rate(
    motion: &dyn MotionSource,
    pose: &mut [BodyPose; 2],
    segment: usize,
    t: f64,
) -> Vector3<f64> {
    let h = 1e-3;
    motion.sample(t - h, &mut pose[0]);
    motion.sample(t + h, &mut pose[1]);
    let before = pose[0].q_earth_segment[segment];
    let after = pose[1].q_earth_segment[segment];
    (after * before.inverse()).scaled_axis() / (2.0 * h)
}

fn truth_at(truth: &[TruthFrame], t: f64, imu: usize) -> UnitQuaternion<f64> {
    let i = truth
        .iter()
        .rposition(|f| frame_time(f) <= t)
        .unwrap_or(0)
        .min(truth.len() - 2);
    let u = (t - frame_time(&truth[i])) * 30.0;
    truth[i].q_earth_sensor[imu].slerp(&truth[i + 1].q_earth_sensor[imu], u)
}

/// The delay (samples, fractional) of `late` behind `early` that maximises their normalised
/// vector cross-correlation, and that maximum.
fn cross_correlation_lag(early: &[Vector3<f64>], late: &[Vector3<f64>]) -> (f64, f64) {
    let n = early.len().min(late.len()) as i64;
    let correlation = |k: i64| {
        let (mut dot, mut ee, mut ll) = (0.0, 0.0, 0.0);
        for i in 0.max(-k)..n.min(n - k) {
            let (a, b) = (early[i as usize], late[(i + k) as usize]);
            dot += a.dot(&b);
            ee += a.norm_squared();
            ll += b.norm_squared();
        }
        dot / (ee * ll).sqrt()
    };
    let values: Vec<(i64, f64)> = LAGS.map(|k| (k, correlation(k))).collect();
    let best = values
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.1.total_cmp(&b.1.1))
        .map(|(i, _)| i)
        .expect("lags");
    let (k, peak) = values[best];
    if best == 0 || best == values.len() - 1 {
        return (k as f64, peak);
    }
    let (left, right) = (values[best - 1].1, values[best + 1].1);
    let curvature = left - 2.0 * peak + right;
    let offset = if curvature < 0.0 {
        0.5 * (left - right) / curvature
    } else {
        0.0
    };
    (k as f64 + offset, peak)
}

/// Print the lag and magnetic-field tables.
pub fn report(trials: &[GyroStats]) {
    let subjects = trials.len() / (MOTIONS.len() * Looseness::ALL.len());
    println!(
        "## Lag of the sensor behind its segment, ms ({subjects} subjects, error-free IMUs at {RATE_HZ} Hz)\n"
    );
    println!(
        "Delay of the peak of the cross-correlation of sensor and segment angular velocity; median over sensors and subjects (peak correlation in brackets). Fast: boxing and arm swings; slow: upper-arm lifts.\n"
    );
    println!(
        "| group | segment speed p95 fast (rad/s) | tight fast | loose fast | extreme fast | tight slow | loose slow | extreme slow |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (g, (name, _)) in GROUPS.iter().enumerate() {
        let pick = |preset: Looseness, fast: bool| {
            trials
                .iter()
                .filter(|t| {
                    t.preset == preset && is_fast(t.kind) == fast && t.kind != MotionKind::Walking
                })
                .flat_map(|t| t.lags.iter().filter(|l| l.0 == g).copied())
                .collect::<Vec<_>>()
        };
        let cell = |preset: Looseness, fast: bool| {
            let rows = pick(preset, fast);
            let mut lag: Vec<f64> = rows.iter().map(|r| r.1).collect();
            let mut peak: Vec<f64> = rows.iter().map(|r| r.2).collect();
            format!(
                "{:.0} ({:.2})",
                quantile(&mut lag, 0.5),
                quantile(&mut peak, 0.5)
            )
        };
        let mut speed: Vec<f64> = pick(Looseness::Loose, true).iter().map(|r| r.3).collect();
        println!(
            "| {name} | {:.1} | {} | {} | {} | {} | {} | {} |",
            quantile(&mut speed, 0.5),
            cell(Looseness::Tight, true),
            cell(Looseness::Loose, true),
            cell(Looseness::Extreme, true),
            cell(Looseness::Tight, false),
            cell(Looseness::Loose, false),
            cell(Looseness::Extreme, false)
        );
    }
    println!();

    println!(
        "## Magnetic field at the sensors (Earth's 49 µT plus 2 room dipoles; loose preset)\n"
    );
    println!(
        "| motion | ‖B‖ − 49 µT: p5 | median | p95 | max | readings off by > 5 µT | heading error of the horizontal field: p95 | max |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for kind in MOTIONS {
        let rows: Vec<(f64, f64)> = trials
            .iter()
            .filter(|t| t.kind == kind && t.preset == Looseness::Loose)
            .flat_map(|t| t.field.iter().copied())
            .collect();
        let mut magnitude: Vec<f64> = rows.iter().map(|r| r.0).collect();
        let mut heading: Vec<f64> = rows.iter().map(|r| r.1.abs()).collect();
        let far = magnitude.iter().filter(|m| m.abs() > 5.0).count() as f64 / rows.len() as f64;
        let mut cells = vec![kind.to_string()];
        cells.extend(quantile_cells(&mut magnitude, &[0.05, 0.5, 0.95, 1.0], 1));
        cells.push(format!("{:.2} %", 100.0 * far));
        cells.extend(quantile_cells(&mut heading, &[0.95, 1.0], 1));
        row(cells);
    }
    println!();
}

fn is_fast(kind: MotionKind) -> bool {
    matches!(kind, MotionKind::Boxing | MotionKind::ArmSwings)
}
