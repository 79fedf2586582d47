//! The loose-garment model: how each sensor's displacement `q_segment_sensor` (the paper's
//! R_S^B) and mount position change over time on a garment that slides on the body.
//!
//! Five effects, each after what ../shared/GARMENT.md gathers from published measurements:
//!
//! - **(a) pose-dependent slip**: a sleeve twists about and tilts off the upper arm and rides
//!   towards the shoulder as the arm is raised; a forearm sleeve bunches as the elbow bends;
//!   a trouser leg twists and rides up with hip and knee flexion; the jacket rides up with
//!   both arms. Deterministic functions of the pose with per-trial gains — the structured,
//!   learnable part (Jayasinghe et al. 2022 measured loose and tight sensor orientations
//!   correlated with r > 0.76).
//! - **(b) inertial lag**: per axis a damped spring between garment and limb, driven by the
//!   limb's angular velocity and acceleration, `θ̈ = −2ζω_n(θ̇ + ω) − ω_n²θ − α`, so the
//!   garment follows the limb with the transfer function ω_n²/(s² + 2ζω_n s + ω_n²): a
//!   latency of 2ζ/ω_n, overshoot after fast stops, bounded by a soft limit (fabric can only
//!   trail so far before it is dragged along). The mount point likewise lags linear
//!   acceleration (a base-excited spring).
//! - **(c) slow drift**: Ornstein–Uhlenbeck offsets with a correlation time of seconds, the
//!   slowly varying offset of Loose Inertial Poser (CVPR 2024).
//! - **(d) correlation within a garment piece**: the drift and the settling of every sensor
//!   on one piece (jacket, pants, …) share a common component.
//! - **(e) calibration error**: the garment settles differently once the subject leaves the
//!   T-pose, so the displacement measured at calibration no longer holds.
//!
//! Rotations are rotation vectors in the segment frame, split into twist about the bone and
//! tilt about the two axes across it.

use nalgebra::{UnitQuaternion, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::body::segment;
use crate::motion::{CALIBRATION_EXIT_S, CALIBRATION_HOLD_S};
use crate::pose_features::PoseFeatures;
use crate::signal::{RandomSignal, min_jerk};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Shortest garment latency a close-fitting piece is given, s.
const MIN_LAG_S: f64 = 0.004;

/// Rate of the drift clock while the body is still (see [`SensorGarment`]).
const DRIFT_RATE_AT_REST: f64 = 0.25;

/// How loosely the garment sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Looseness {
    /// Sensors strapped tight to the body, as conventional inertial capture suits.
    Tight,
    /// The default garment: an ordinary loose jacket and trousers.
    #[default]
    Loose,
    /// Oversized clothes.
    Extreme,
}

impl Looseness {
    /// Every preset, tightest first.
    pub const ALL: [Looseness; 3] = [Looseness::Tight, Looseness::Loose, Looseness::Extreme];

    /// Command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Looseness::Tight => "tight",
            Looseness::Loose => "loose",
            Looseness::Extreme => "extreme",
        }
    }

    /// Parse a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The preset's parameters.
    pub fn params(self) -> GarmentParams {
        match self {
            Looseness::Tight => GarmentParams {
                pose_slip_scale: 0.08,
                lag_twist_s: 0.004,
                lag_tilt_s: 0.002,
                lag_limit_twist_rad: 2.0 * DEG,
                lag_limit_tilt_rad: 1.0 * DEG,
                damping_ratio: 0.7,
                offset_natural_hz: 40.0,
                offset_limit_m: 0.002,
                drift_twist_rad: 0.6 * DEG,
                drift_tilt_rad: 0.3 * DEG,
                drift_tau_s: 12.0,
                settle_twist_rad: 1.0 * DEG,
                settle_tilt_rad: 0.5 * DEG,
                settle_slide_m: 0.002,
                don_rad: 3.0 * DEG,
                piece_correlation: 0.6,
                ir_gap_mm: 1.0,
            },
            Looseness::Loose => GarmentParams {
                pose_slip_scale: 1.9,
                lag_twist_s: 0.06,
                lag_tilt_s: 0.02,
                lag_limit_twist_rad: 25.0 * DEG,
                lag_limit_tilt_rad: 10.0 * DEG,
                damping_ratio: 0.7,
                offset_natural_hz: 6.0,
                offset_limit_m: 0.025,
                drift_twist_rad: 7.0 * DEG,
                drift_tilt_rad: 3.5 * DEG,
                drift_tau_s: 8.0,
                settle_twist_rad: 17.0 * DEG,
                settle_tilt_rad: 6.5 * DEG,
                settle_slide_m: 0.02,
                don_rad: 10.0 * DEG,
                piece_correlation: 0.6,
                ir_gap_mm: 12.0,
            },
            Looseness::Extreme => GarmentParams {
                pose_slip_scale: 2.8,
                lag_twist_s: 0.1,
                lag_tilt_s: 0.035,
                lag_limit_twist_rad: 40.0 * DEG,
                lag_limit_tilt_rad: 16.0 * DEG,
                damping_ratio: 0.6,
                offset_natural_hz: 3.5,
                offset_limit_m: 0.05,
                drift_twist_rad: 12.0 * DEG,
                drift_tilt_rad: 6.0 * DEG,
                drift_tau_s: 6.0,
                settle_twist_rad: 26.0 * DEG,
                settle_tilt_rad: 10.0 * DEG,
                settle_slide_m: 0.035,
                don_rad: 15.0 * DEG,
                piece_correlation: 0.6,
                ir_gap_mm: 22.0,
            },
        }
    }
}

impl std::fmt::Display for Looseness {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parameters of the garment model (for the jacket; other pieces scale them by
/// [`piece_scale`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GarmentParams {
    /// Gain on the pose-dependent slip (1 = the loose jacket's measured magnitudes).
    pub pose_slip_scale: f64,
    /// Latency of the garment following the limb's rotation about the bone, s (2ζ/ω_n).
    pub lag_twist_s: f64,
    /// Latency of the garment following the limb's rotation across the bone, s.
    pub lag_tilt_s: f64,
    /// Largest trailing twist before the fabric is dragged along, rad.
    pub lag_limit_twist_rad: f64,
    /// Largest trailing tilt, rad.
    pub lag_limit_tilt_rad: f64,
    /// Damping ratio ζ of the garment springs.
    pub damping_ratio: f64,
    /// Natural frequency of the mount point's translation against the limb, Hz.
    pub offset_natural_hz: f64,
    /// Largest translation of the mount point, m.
    pub offset_limit_m: f64,
    /// Standard deviation of the slow twist drift, rad.
    pub drift_twist_rad: f64,
    /// Standard deviation of the slow tilt drift, rad.
    pub drift_tilt_rad: f64,
    /// Correlation time of the drift, s.
    pub drift_tau_s: f64,
    /// Standard deviation of the twist change when the garment settles after the T-pose, rad.
    pub settle_twist_rad: f64,
    /// Standard deviation of the tilt change on settling, rad.
    pub settle_tilt_rad: f64,
    /// Standard deviation of the slide along the bone on settling, m.
    pub settle_slide_m: f64,
    /// Standard deviation of how the garment was put on (constant; calibration absorbs it), rad.
    pub don_rad: f64,
    /// Share of drift and settling common to all sensors of one garment piece (0–1).
    pub piece_correlation: f64,
    /// Garment-to-skin gap at the nominal fit, mm.
    pub ir_gap_mm: f64,
}

/// How much of the jacket's looseness each garment piece has: a hat and gloves sit close,
/// shoes are laced, trousers are a little closer than sleeves.
pub fn piece_scale(piece: &str) -> f64 {
    match piece {
        "jacket" => 1.0,
        "pants" => 0.7,
        "hat" => 0.15,
        "gloves" => 0.25,
        "shoes" => 0.12,
        _ => 1.0,
    }
}

/// Where a sensor sits: its nominal mount and the axes slip is expressed in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountSpec {
    /// Segment index.
    pub segment: usize,
    /// Garment piece name (hat, jacket, gloves, pants, shoes).
    pub piece_index: usize,
    /// Scale of this piece's looseness ([`piece_scale`]).
    pub piece_scale: f64,
    /// Nominal mount rotation q_segment_sensor.
    pub rotation: UnitQuaternion<f64>,
    /// Nominal mount position, segment frame, m.
    pub position: Vector3<f64>,
    /// Unit bone direction, segment frame.
    pub bone: Vector3<f64>,
}

/// Displacement of one sensor at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Displacement {
    /// q_segment_sensor (the paper's R_S^B).
    pub q_segment_sensor: UnitQuaternion<f64>,
    /// Mount position, segment frame, m.
    pub position: Vector3<f64>,
    /// Garment-to-skin gap implied by this state, mm (before sensor noise).
    pub gap_mm: f64,
}

/// Shared random processes of one garment piece (effect d).
#[derive(Debug, Clone)]
pub struct PieceState {
    drift: [RandomSignal; 3],
    settle: Vector3<f64>,
    settle_slide: f64,
}

impl PieceState {
    /// Draw piece `index`'s shared processes for a trial of `duration` s. Every process has
    /// its own random stream, so a longer trial draws the same garment.
    pub fn new(seed: u64, index: u64, params: &GarmentParams, scale: f64, duration: f64) -> Self {
        let drift = drift_signals(seed, "piece", index, params, scale, duration);
        let (settle, settle_slide) = settle_draw(
            &mut crate::seed::stream(seed, "piece-settle", index),
            params,
            scale,
        );
        Self {
            drift,
            settle,
            settle_slide,
        }
    }
}

/// Drift processes (twist, tilt, tilt) with standard deviations scaled by `scale` (effect c),
/// one random stream each (`owner`, `index`, axis).
fn drift_signals(
    seed: u64,
    owner: &str,
    index: u64,
    params: &GarmentParams,
    scale: f64,
    duration: f64,
) -> [RandomSignal; 3] {
    let sigma = [
        params.drift_twist_rad,
        params.drift_tilt_rad,
        params.drift_tilt_rad,
    ];
    std::array::from_fn(|axis| {
        let mut rng = crate::seed::stream(seed, &format!("{owner}-drift-{axis}"), index);
        RandomSignal::new(
            &mut rng,
            scale * sigma[axis],
            params.drift_tau_s,
            duration + 1.0,
        )
    })
}

/// How the garment settles after the T-pose (effect e): a rotation vector (twist, tilt,
/// tilt) and a slide along the bone, scaled by `scale`.
fn settle_draw(rng: &mut ChaCha8Rng, params: &GarmentParams, scale: f64) -> (Vector3<f64>, f64) {
    let normal = Normal::new(0.0, 1.0).expect("unit normal");
    let rotation = Vector3::new(
        scale * params.settle_twist_rad * normal.sample(rng),
        scale * params.settle_tilt_rad * normal.sample(rng),
        scale * params.settle_tilt_rad * normal.sample(rng),
    );
    (rotation, scale * params.settle_slide_m * normal.sample(rng))
}

/// The garment state of one sensor: its random draws and the lag springs.
#[derive(Debug, Clone)]
pub struct SensorGarment {
    mount: MountSpec,
    params: GarmentParams,
    /// Axes of the slip rotation vector, segment frame: (bone, across 1, across 2).
    axes: [Vector3<f64>; 3],
    don: UnitQuaternion<f64>,
    pose_gain: [f64; 4],
    own_drift: [RandomSignal; 3],
    own_settle: Vector3<f64>,
    own_settle_slide: f64,
    /// Lag springs: relative rotation (bone, across 1, across 2) and its rate.
    lag: Vector3<f64>,
    lag_rate: Vector3<f64>,
    lag_accel: Vector3<f64>,
    /// Mount-point translation (segment frame) and its rate.
    offset: Vector3<f64>,
    offset_rate: Vector3<f64>,
    offset_accel: Vector3<f64>,
    /// Drift time, s, and its rate: drift advances with the body's activity (a garment
    /// resting on a still body hardly moves), a quarter as fast at rest.
    drift_clock: f64,
    drift_rate: f64,
}

impl SensorGarment {
    /// IMU `index`'s garment, mounted at `mount` on a garment of `params`, for a trial of
    /// `duration` s; every random draw has its own stream of `seed`.
    pub fn new(
        seed: u64,
        index: u64,
        mount: MountSpec,
        params: GarmentParams,
        looseness_fit: f64,
        duration: f64,
    ) -> Self {
        let rng = &mut crate::seed::stream(seed, "garment-sensor", index);
        let scale = mount.piece_scale * looseness_fit;
        let normal = Normal::new(0.0, 1.0).expect("unit normal");
        let bone = mount.bone;
        // Any unit vector across the bone; the forward axis unless the bone is forward (feet).
        let across1 = if bone.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::z()
        };
        let across1 = (across1 - bone * bone.dot(&across1)).normalize();
        let across2 = bone.cross(&across1);
        let own = (1.0 - params.piece_correlation.powi(2)).sqrt();
        let don_axis = Vector3::new(normal.sample(rng), normal.sample(rng), normal.sample(rng));
        let don = UnitQuaternion::from_scaled_axis(
            bone * (scale * params.don_rad * don_axis.x)
                + (across1 * don_axis.y + across2 * don_axis.z) * (0.4 * scale * params.don_rad),
        );
        let pose_gain = [
            rng.random_range(0.7..1.3),
            rng.random_range(0.7..1.3),
            rng.random_range(0.7..1.3),
            rng.random_range(0.7..1.3),
        ];
        let own_drift = drift_signals(seed, "sensor", index, &params, own * scale, duration);
        let (own_settle, own_settle_slide) = settle_draw(
            &mut crate::seed::stream(seed, "sensor-settle", index),
            &params,
            own * scale,
        );
        let mut params = params;
        params.pose_slip_scale *= scale;
        // A close-fitting piece (hat, gloves, shoes) follows its limb sooner.
        // (no faster than 4 ms: fabric is never stiffer than that, and stiffer springs only
        // cost integration substeps).
        let lag_scale = mount.piece_scale.clamp(0.1, 1.0);
        params.lag_twist_s =
            (params.lag_twist_s * lag_scale).max(MIN_LAG_S.min(params.lag_twist_s));
        params.lag_tilt_s = (params.lag_tilt_s * lag_scale).max(MIN_LAG_S.min(params.lag_tilt_s));
        params.lag_limit_twist_rad *= scale.max(0.05);
        params.lag_limit_tilt_rad *= scale.max(0.05);
        params.offset_limit_m *= scale.max(0.05);
        params.ir_gap_mm *= looseness_fit * mount.piece_scale.max(0.3);
        Self {
            mount,
            params,
            axes: [bone, across1, across2],
            don,
            pose_gain,
            own_drift,
            own_settle,
            own_settle_slide,
            lag: Vector3::zeros(),
            lag_rate: Vector3::zeros(),
            lag_accel: Vector3::zeros(),
            offset: Vector3::zeros(),
            offset_rate: Vector3::zeros(),
            offset_accel: Vector3::zeros(),
            drift_clock: 0.0,
            drift_rate: DRIFT_RATE_AT_REST,
        }
    }

    /// The sensor's mount.
    pub fn mount(&self) -> &MountSpec {
        &self.mount
    }

    /// Advance the lag springs by `dt` s under the segment's angular velocity and
    /// acceleration (segment frame, rad/s and rad/s²) and the mount point's linear
    /// acceleration (segment frame, m/s², gravity excluded). Substeps keep the explicit
    /// integration stable for the stiffest (tight) springs.
    pub fn step(&mut self, dt: f64, omega: Vector3<f64>, alpha: Vector3<f64>, accel: Vector3<f64>) {
        let zeta = self.params.damping_ratio;
        let wn = [
            2.0 * zeta / self.params.lag_twist_s,
            2.0 * zeta / self.params.lag_tilt_s,
            2.0 * zeta / self.params.lag_tilt_s,
        ];
        let wo = std::f64::consts::TAU * self.params.offset_natural_hz;
        let fastest = wn[0].max(wn[1]).max(wo);
        let substeps = ((dt * fastest / 0.2).ceil() as usize).clamp(1, 64);
        let h = dt / substeps as f64;
        let w_axes = Vector3::new(
            omega.dot(&self.axes[0]),
            omega.dot(&self.axes[1]),
            omega.dot(&self.axes[2]),
        );
        let a_axes = Vector3::new(
            alpha.dot(&self.axes[0]),
            alpha.dot(&self.axes[1]),
            alpha.dot(&self.axes[2]),
        );
        // The mount point does not move along the bone by inertia (the sleeve is held by
        // the limb's shape there): only the across components excite it.
        let bone = self.axes[0];
        let a_across = accel - bone * bone.dot(&accel);
        // Velocity Verlet: second order, and its steps are what a trapezoidal integration
        // of the reported rates reproduces, so gyroscope and orientation stay consistent.
        let lag_accel = |lag: &Vector3<f64>, rate: &Vector3<f64>| {
            Vector3::from_fn(|k, _| {
                -2.0 * zeta * wn[k] * (rate[k] + w_axes[k]) - wn[k] * wn[k] * lag[k] - a_axes[k]
            })
        };
        let offset_accel = |offset: &Vector3<f64>, rate: &Vector3<f64>| {
            -2.0 * zeta * wo * rate - wo * wo * offset - a_across
        };
        // Start from the accelerations reported for the previous sample (its inputs), so the
        // trajectory's second differences are exactly the reported accelerations.
        let mut acc = self.lag_accel;
        let mut acc_offset = self.offset_accel;
        for _ in 0..substeps {
            self.lag += self.lag_rate * h + acc * (0.5 * h * h);
            let next = lag_accel(&self.lag, &(self.lag_rate + acc * h));
            self.lag_rate += (acc + next) * (0.5 * h);
            acc = next;
            self.offset += self.offset_rate * h + acc_offset * (0.5 * h * h);
            let next = offset_accel(&self.offset, &(self.offset_rate + acc_offset * h));
            self.offset_rate += (acc_offset + next) * (0.5 * h);
            acc_offset = next;
        }
        self.lag_accel = acc;
        self.offset_accel = acc_offset;
        // The drift clock's rate follows the limb's angular speed, smoothed over half a
        // second so the drift stays smooth.
        let target = (DRIFT_RATE_AT_REST + omega.norm() / 2.0).min(2.0);
        self.drift_clock += self.drift_rate * dt;
        self.drift_rate += (target - self.drift_rate) * (1.0 - (-dt / 0.5).exp());
    }

    /// The displacement at time `t` for the pose `features`, with the lag springs
    /// extrapolated by `dt_from_state` s (quadratically, so that differentiating the result
    /// over a small step sees the springs' velocity and acceleration).
    pub fn displacement(
        &self,
        t: f64,
        features: &PoseFeatures,
        pieces: &[PieceState],
        dt_from_state: f64,
    ) -> Displacement {
        let piece = &pieces[self.mount.piece_index];
        let settle_weight = min_jerk((t - CALIBRATION_HOLD_S) / (CALIBRATION_EXIT_S + 0.3));
        let (slip, slide, gap_pose) = self.pose_slip(features);
        let h = dt_from_state;
        let lag_now = self.lag + self.lag_rate * h + self.lag_accel * (0.5 * h * h);
        let limits = [
            self.params.lag_limit_twist_rad,
            self.params.lag_limit_tilt_rad,
            self.params.lag_limit_tilt_rad,
        ];
        let drift_time = self.drift_clock + self.drift_rate * h;
        let mut rotation = Vector3::zeros();
        for k in 0..3 {
            let drift = piece.drift[k].at(drift_time) * self.params.piece_correlation
                + self.own_drift[k].at(drift_time);
            let settle = settle_weight
                * (piece.settle[k] * self.params.piece_correlation + self.own_settle[k]);
            let lag = limits[k] * (lag_now[k] / limits[k]).tanh();
            rotation += self.axes[k] * (slip[k] + drift + settle + lag);
        }
        let q_slip = UnitQuaternion::from_scaled_axis(rotation);
        let offset_now = self.offset + self.offset_rate * h + self.offset_accel * (0.5 * h * h);
        let limit = self.params.offset_limit_m;
        let offset = offset_now.map(|x| limit * (x / limit).tanh());
        let settle_slide = settle_weight
            * (piece.settle_slide * self.params.piece_correlation + self.own_settle_slide);
        let along = slide + settle_slide;
        let position = q_slip * (self.mount.position + self.axes[0] * along) + offset;
        // The gap grows where the mount point moves off the skin (the lag spring's outward
        // translation) and where the fabric bunches (elbow, knee); it shrinks where the
        // fabric is pulled taut (a raised arm, a flexed hip).
        let outward = self.mount.position - self.axes[0] * self.axes[0].dot(&self.mount.position);
        let outward = if outward.norm() > 1e-9 {
            outward.normalize()
        } else {
            self.axes[1]
        };
        let gap_mm =
            (self.params.ir_gap_mm * (1.0 + gap_pose) + 1000.0 * offset.dot(&outward)).max(0.0);
        Displacement {
            q_segment_sensor: q_slip * self.mount.rotation * self.don,
            position,
            gap_mm,
        }
    }

    /// Effect (a): the slip rotation (bone, across 1, across 2; rad), the slide along the
    /// bone (m) and the relative change of the skin gap, for this sensor's segment.
    ///
    /// Left and right mirror each other: the across-2 axis (`bone × forward`) already turns
    /// with the side, so the twist and the tilt about the forward axis carry the side's sign
    /// `s` and the third component does not.
    fn pose_slip(&self, f: &PoseFeatures) -> ([f64; 3], f64, f64) {
        let k = self.params.pose_slip_scale;
        let g = &self.pose_gain;
        let seg = self.mount.segment;
        let (rot, slide, gap) = match seg {
            segment::L_UPPER_ARM | segment::R_UPPER_ARM => {
                let side = usize::from(seg == segment::R_UPPER_ARM);
                let s = if side == 0 { 1.0 } else { -1.0 };
                let raised = f.arm_raise[side];
                let forward = f.arm_forward[side];
                (
                    [
                        s * (0.38 * raised + 0.14 * forward),
                        s * 0.13 * f.arm_horizontal[side],
                        0.09 * forward,
                    ],
                    -0.045 * raised,
                    -0.5 * raised,
                )
            }
            segment::L_FOREARM | segment::R_FOREARM => {
                let side = usize::from(seg == segment::R_FOREARM);
                let s = if side == 0 { 1.0 } else { -1.0 };
                let bend = f.elbow[side];
                let raised = f.arm_raise[side];
                (
                    [
                        s * (0.26 * bend + 0.12 * raised),
                        s * 0.06 * bend,
                        0.04 * raised,
                    ],
                    -0.03 * bend - 0.025 * raised,
                    0.4 * bend,
                )
            }
            segment::L_HAND | segment::R_HAND => {
                let side = usize::from(seg == segment::R_HAND);
                let s = if side == 0 { 1.0 } else { -1.0 };
                (
                    [s * 0.1 * f.elbow[side], s * 0.05 * f.arm_raise[side], 0.0],
                    0.0,
                    0.0,
                )
            }
            segment::CHEST => {
                let both = 0.5 * (f.arm_raise[0] + f.arm_raise[1]);
                let diff = f.arm_raise[0] - f.arm_raise[1];
                (
                    [-0.35 * f.trunk_twist, 0.06 * diff, 0.08 * both],
                    0.035 * both,
                    -0.3 * both,
                )
            }
            segment::PELVIS => {
                let flex = 0.5 * (f.hip_flexion[0] + f.hip_flexion[1]);
                // The waistband tilts sideways with the difference of the hips (walking).
                let difference = f.hip_flexion[0] - f.hip_flexion[1];
                (
                    [-0.15 * f.trunk_twist, 0.03 * difference, 0.09 * flex],
                    0.01 * flex,
                    0.2 * flex,
                )
            }
            segment::L_THIGH | segment::R_THIGH => {
                let side = usize::from(seg == segment::R_THIGH);
                let s = if side == 0 { 1.0 } else { -1.0 };
                let flex = f.hip_flexion[side];
                (
                    [s * 0.22 * flex, s * 0.05 * flex.abs(), 0.06 * f.knee[side]],
                    -0.03 * flex.abs() - 0.015 * f.knee[side],
                    -0.3 * flex.abs(),
                )
            }
            segment::L_SHANK | segment::R_SHANK => {
                let side = usize::from(seg == segment::R_SHANK);
                let s = if side == 0 { 1.0 } else { -1.0 };
                let knee = f.knee[side];
                (
                    [s * 0.17 * knee, s * 0.09 * knee, 0.03 * f.hip_flexion[side]],
                    -0.04 * knee,
                    0.3 * knee,
                )
            }
            segment::HEAD => ([0.1 * f.neck_twist, 0.0, 0.0], 0.0, 0.0),
            _ => ([0.05 * f.knee[0].max(f.knee[1]), 0.0, 0.0], 0.0, 0.0),
        };
        (
            [k * g[0] * rot[0], k * g[1] * rot[1], k * g[2] * rot[2]],
            k * g[3] * slide,
            gap,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upper_arm_sensor(looseness: Looseness) -> (SensorGarment, Vec<PieceState>) {
        sensor_with(looseness.params())
    }

    fn sensor_with(params: GarmentParams) -> (SensorGarment, Vec<PieceState>) {
        let mount = MountSpec {
            segment: segment::L_UPPER_ARM,
            piece_index: 0,
            piece_scale: 1.0,
            rotation: UnitQuaternion::identity(),
            position: Vector3::new(0.0, 0.16, 0.05),
            bone: Vector3::y(),
        };
        let pieces = vec![PieceState::new(11, 0, &params, 1.0, 60.0)];
        (SensorGarment::new(11, 0, mount, params, 1.0, 60.0), pieces)
    }

    #[test]
    fn left_and_right_slip_mirror_each_other() {
        // The same gains on both sides (same seed and index), mirrored mounts, a pose that
        // is its own mirror image: the right sleeve's pose-dependent slip mirrors the left's.
        let params = Looseness::Loose.params();
        let mirror = |v: Vector3<f64>| Vector3::new(v.x, -v.y, v.z);
        let mount = |segment, bone: Vector3<f64>, position: Vector3<f64>| MountSpec {
            segment,
            piece_index: 0,
            piece_scale: 1.0,
            rotation: UnitQuaternion::identity(),
            position,
            bone,
        };
        let pose = PoseFeatures {
            arm_raise: [0.6; 2],
            arm_horizontal: [0.9; 2],
            arm_forward: [0.4; 2],
            elbow: [0.5; 2],
            hip_flexion: [0.4; 2],
            knee: [0.6; 2],
            ..Default::default()
        };
        for (left, right, bone, position) in [
            (
                segment::L_UPPER_ARM,
                segment::R_UPPER_ARM,
                Vector3::y(),
                Vector3::new(0.0, 0.16, 0.05),
            ),
            (
                segment::L_FOREARM,
                segment::R_FOREARM,
                Vector3::y(),
                Vector3::new(0.03, 0.12, 0.04),
            ),
            (
                segment::L_HAND,
                segment::R_HAND,
                Vector3::y(),
                Vector3::new(0.0, 0.08, 0.02),
            ),
            (
                segment::L_THIGH,
                segment::R_THIGH,
                -Vector3::z(),
                Vector3::new(0.02, 0.06, -0.2),
            ),
            (
                segment::L_SHANK,
                segment::R_SHANK,
                -Vector3::z(),
                Vector3::new(0.05, 0.0, -0.2),
            ),
        ] {
            let l = SensorGarment::new(5, 0, mount(left, bone, position), params, 1.0, 60.0);
            let r = SensorGarment::new(
                5,
                0,
                mount(right, mirror(bone), mirror(position)),
                params,
                1.0,
                60.0,
            );
            // In the axes (bone, forward, bone × forward), which mirror with the side, a
            // mirrored slip has the twist and the forward tilt negated and the third equal.
            let ((sl, slide_l, gap_l), (sr, slide_r, gap_r)) =
                (l.pose_slip(&pose), r.pose_slip(&pose));
            assert!(
                (sr[0] + sl[0]).abs() < 1e-12 && (sr[1] + sl[1]).abs() < 1e-12,
                "segment {left}: {sl:?} vs {sr:?}"
            );
            assert!(
                (sr[2] - sl[2]).abs() < 1e-12,
                "segment {left}: {sl:?} vs {sr:?}"
            );
            assert!((slide_l - slide_r).abs() < 1e-12 && (gap_l - gap_r).abs() < 1e-12);
            assert!(sl[1].abs() > 1e-3, "segment {left} tilts");
        }
    }

    #[test]
    fn raising_the_arm_slides_the_sleeve_and_tight_straps_barely_move() {
        let hanging = PoseFeatures {
            elbow: [0.05; 2],
            ..Default::default()
        };
        let mut raised = hanging;
        raised.arm_raise = [1.0, 0.0];
        raised.arm_horizontal = [0.0, 0.0];
        for (looseness, lo, hi) in [(Looseness::Tight, 0.0, 2.5), (Looseness::Loose, 12.0, 40.0)] {
            let (sensor, pieces) = upper_arm_sensor(looseness);
            let a = sensor.displacement(30.0, &hanging, &pieces, 0.0);
            let b = sensor.displacement(30.0, &raised, &pieces, 0.0);
            let change = a
                .q_segment_sensor
                .angle_to(&b.q_segment_sensor)
                .to_degrees();
            assert!((lo..hi).contains(&change), "{looseness}: {change:.1}°");
            // The sleeve rides towards the shoulder: the mount moves up the bone (−y here).
            assert!(b.position.y < a.position.y, "{looseness}");
        }
    }

    #[test]
    fn a_longer_trial_draws_the_same_garment() {
        let params = Looseness::Loose.params();
        let mount = MountSpec {
            segment: segment::L_FOREARM,
            piece_index: 0,
            piece_scale: 1.0,
            rotation: UnitQuaternion::identity(),
            position: Vector3::new(0.0, 0.1, 0.04),
            bone: Vector3::y(),
        };
        let short = SensorGarment::new(9, 2, mount, params, 1.0, 20.0);
        let long = SensorGarment::new(9, 2, mount, params, 1.0, 200.0);
        let (ps, pl) = (
            vec![PieceState::new(9, 0, &params, 1.0, 20.0)],
            vec![PieceState::new(9, 0, &params, 1.0, 200.0)],
        );
        let f = PoseFeatures::default();
        for t in [1.0, 10.0, 19.0] {
            let (a, b) = (
                short.displacement(t, &f, &ps, 0.0),
                long.displacement(t, &f, &pl, 0.0),
            );
            assert!(a.q_segment_sensor.angle_to(&b.q_segment_sensor) < 1e-12);
        }
    }

    #[test]
    fn the_garment_trails_a_fast_rotation_by_its_latency() {
        let (mut sensor, _) = upper_arm_sensor(Looseness::Loose);
        // Rotate steadily about the bone at 2 rad/s: the garment settles at −τ·ω behind.
        let omega = Vector3::new(0.0, 2.0, 0.0);
        for _ in 0..2000 {
            sensor.step(0.001, omega, Vector3::zeros(), Vector3::zeros());
        }
        let expected = -Looseness::Loose.params().lag_twist_s * 2.0;
        assert!(
            (sensor.lag[0] - expected).abs() < 1e-3,
            "{} vs {expected}",
            sensor.lag[0]
        );
        // At rest it returns to the limb.
        for _ in 0..3000 {
            sensor.step(0.001, Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        }
        assert!(sensor.lag.norm() < 1e-4);
    }

    #[test]
    fn settling_after_the_t_pose_changes_the_displacement() {
        // Without drift, the displacement holds through the T-pose and changes once the
        // subject leaves it.
        let params = GarmentParams {
            drift_twist_rad: 0.0,
            drift_tilt_rad: 0.0,
            ..Looseness::Loose.params()
        };
        let (sensor, pieces) = sensor_with(params);
        let f = PoseFeatures::default();
        let during = sensor.displacement(1.0, &f, &pieces, 0.0);
        let just_before = sensor.displacement(CALIBRATION_HOLD_S, &f, &pieces, 0.0);
        let after = sensor.displacement(CALIBRATION_HOLD_S + 3.0, &f, &pieces, 0.0);
        assert!(
            during
                .q_segment_sensor
                .angle_to(&just_before.q_segment_sensor)
                < 1e-12
        );
        assert!(
            just_before
                .q_segment_sensor
                .angle_to(&after.q_segment_sensor)
                > 1f64.to_radians()
        );
    }
}
