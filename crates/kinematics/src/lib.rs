//! The rotation chain of Xiao & Zarar, *Machine Learning for Placement-insensitive Inertial
//! Motion Capture*, as a pure library: the skeleton, static-pose calibration, the paper's
//! Eq. 2 (joint rotations from sensor orientations and sensor-to-segment displacements) and
//! Eq. 3 (displacement labels from ground-truth joints, the hybrid method's training
//! targets), Euler angles, error metrics and forward kinematics.
//!
//! Frames and names follow docs/conventions.md: `q_a_b` maps frame B to frame A, earth is
//! ENU, every segment frame is aligned with the body heading frame (x forward, y left, z up)
//! in the T-pose, joint `k` is `q_parent_child` of segment `k + 1` in the tree rooted at the
//! head, and Euler angles are intrinsic Z-Y′-X″ reported as `[z, y, x]` degrees.
//!
//! ```
//! use mocap_kinematics::{
//!     CalibrationSettings, RotationChain, Skeleton, calibrate, from_euler_zyx_deg,
//!     segment_orientations_from_joints, to_euler_zyx_deg,
//! };
//! use nalgebra::UnitQuaternion;
//!
//! let skeleton = Skeleton::default_13();
//! let elbow = skeleton.joint_index("left_elbow").unwrap();
//!
//! // Sensors at their nominal mounts; the subject faces north (heading 90°).
//! let q_segment_sensor = skeleton.nominal_displacements();
//! let heading = from_euler_zyx_deg([90.0, 0.0, 0.0]);
//! let sensors = |joints: &[UnitQuaternion<f64>]| {
//!     let mut q_earth_segment = vec![UnitQuaternion::identity(); skeleton.segment_count()];
//!     segment_orientations_from_joints(&skeleton, &heading, joints, &mut q_earth_segment)?;
//!     Ok::<_, mocap_kinematics::ChainError>(
//!         skeleton
//!             .imu_slots()
//!             .map(|imu| Some(q_earth_segment[imu.segment] * q_segment_sensor[imu.imu]))
//!             .collect::<Vec<_>>(),
//!     )
//! };
//!
//! // Calibrate on one second of T-pose, then bend the left elbow by 60° about z.
//! let t_pose = vec![UnitQuaternion::identity(); skeleton.joint_count()];
//! let calibration = calibrate(&skeleton, CalibrationSettings::default(), vec![sensors(&t_pose)?; 30])?;
//! let mut bent = t_pose.clone();
//! bent[elbow] = from_euler_zyx_deg([60.0, 0.0, 0.0]);
//!
//! // Eq. 2 with the calibration values recovers the elbow.
//! let mut chain = RotationChain::new(skeleton.clone());
//! let mut q_parent_child = vec![None; skeleton.joint_count()];
//! chain.joint_rotations(&sensors(&bent)?, &calibration.q_segment_sensor, &mut q_parent_child)?;
//! let [z, y, x] = to_euler_zyx_deg(&q_parent_child[elbow].unwrap());
//! assert!((z - 60.0).abs() < 1e-9 && y.abs() < 1e-9 && x.abs() < 1e-9);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Design
//!
//! * **The skeleton is data.** Segments, joints and sensor slots come from a TOML file,
//!   validated once ([`Skeleton::from_toml_str`]); three bodies ship inside the crate. After
//!   validation the root is segment 0 and every per-segment, per-IMU (flat, segment-major)
//!   and per-joint slice is indexed without further checks.
//! * **Per-frame work allocates nothing.** [`RotationChain`] owns its buffers and writes into
//!   caller-provided slices, as does [`forward_kinematics`], so the 30 fps service calls them
//!   on a fixed budget; missing readings are `None` and propagate as `None`.
//! * **Averages are Markley's.** Window means in calibration and the combination of several
//!   IMUs on one segment use the eigenvector method ([`QuaternionMean`]), which is correct for
//!   any spread and blind to quaternion signs, instead of normalised component sums.
//! * **Metrics live here only.** [`ErrorAccumulator`] is the one place Euler MAE/RMSE
//!   (wrapped) and geodesic errors are computed, so every report measures the same thing.
#![deny(missing_docs)]

/// Standard gravity (ISO 80000-3), m/s²: what an accelerometer at rest reads.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

mod calibration;
mod chain;
mod euler;
mod forward;
mod heading;
mod metrics;
mod quat;
mod rooted;
mod shape;
mod skeleton;

pub use calibration::{
    Calibration, CalibrationError, CalibrationPose, CalibrationSettings, Calibrator,
    MAX_HEADING_TILT_DEG, calibrate,
};
pub use chain::{
    ChainError, RotationChain, joint_rotations_from_segments, segment_orientations_from_joints,
};
pub use euler::{euler_error_deg, from_euler_zyx_deg, to_euler_zyx_deg, wrap_deg};
pub use forward::{SegmentPose, forward_kinematics, place_segments, rest_pose};
pub use heading::{HeadingReset, HeadingResetError, MAX_HEADING_RESET_TILT_DEG, heading_reset};
pub use metrics::{ErrorAccumulator, ErrorReport, ErrorSummary, JointErrors, MetricsError};
pub use quat::{
    QuaternionError, QuaternionMean, UNIT_NORM_TOLERANCE, from_wxyz, geodesic_angle, to_wxyz, wxyz,
};
pub use rooted::{PelvisRootedTree, RootedSegment};
pub use shape::LengthMismatch;
pub use skeleton::{Garment, ImuRef, ImuSlot, IrSlot, Joint, Segment, Skeleton, SkeletonError};
