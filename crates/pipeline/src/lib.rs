//! `mocap-pipeline`: the sans-IO core of mocapd — garment datagrams with their hub receive
//! times in, 30 fps frames of joint angles out.
//!
//! It decodes and reorders each node's datagrams, maps device clocks onto the hub clock,
//! fuses every IMU at its native rate (Madgwick, `mocap-fusion`), resamples every sensor
//! onto the 30 fps frame clock, calibrates on the held T-pose, and runs one
//! [`Estimator`]: the [`Baseline`] (the rotation chain of Xiao & Zarar's Eq. 2 with the
//! calibration-time displacements) or a learned one ([`Hybrid`], method 1; [`EndToEnd`],
//! method 2).
//!
//! ```
//! use mocap_kinematics::Skeleton;
//! use mocap_pipeline::{Baseline, Pipeline, PipelineSettings};
//!
//! let skeleton = Skeleton::default_13();
//! let estimator = Box::new(Baseline::new(skeleton.clone()));
//! let mut pipeline = Pipeline::new(PipelineSettings::default(), skeleton, estimator)?;
//! let mut frames = Vec::new();
//! // A datagram that is not the garment format is counted, never a panic.
//! pipeline.push_datagram(b"not a datagram", 1_000_000_000, &mut frames);
//! assert_eq!(pipeline.counters().malformed_total(), 1);
//! assert!(frames.is_empty(), "no frame before the first sensor reading");
//! # Ok::<(), mocap_pipeline::PipelineError>(())
//! ```
//!
//! # Design
//!
//! * **No I/O, no clock.** The caller hands over each datagram with its receive time and
//!   says what time it is ([`Pipeline::poll`]); models come in as bytes ([`ModelBytes`]).
//!   So the live service, replay, the lab's evaluation and the tests all run this same code,
//!   and a replay of the recorded datagrams reproduces every frame byte for byte.
//! * **One leaf of shared types.** [`frame`] holds what the pipeline and the estimators
//!   both need (the frame clock, [`SensorSnapshot`], [`EstimatorInput`],
//!   [`JointEstimate`]); it depends on neither, so they do not depend on each other.
//! * **Settings are a versioned record.** [`PipelineSettingsRecord`] is what a recording
//!   stores and what replay reads, independent of the service's configuration file.
#![deny(missing_docs)]

mod calibrate;
pub mod clock;
pub mod estimator;
pub mod frame;
mod hub;
pub mod node;
mod output;
mod pipeline;
mod sensor;
mod settings;

pub use calibrate::AutoCalibrationSettings;
pub use estimator::{
    Baseline, BatchedEstimator, EndToEnd, Estimator, EstimatorKind, Hybrid, LearnedError,
    ModelBytes, learned,
};
pub use frame::{
    EstimatorInput, FRAME_RATE_HZ, JointEstimate, RawChannels, SensorSnapshot,
    first_frame_at_or_after, frame_time_ns,
};
pub use hub::{GarmentFactory, Hub, HubCounters};
/// The width of tract's `f32` kernels a process plans with, which a recording records and a
/// replay plans with again (`mocap_infer::kernels`).
pub use mocap_infer::{KernelWidthError, plan_512_bit_kernels, plans_512_bit_kernels};
pub use output::{JointAngle, JointFrame};
pub use pipeline::{
    Counters, FrameOutput, MAX_REPLAY_LANES, Pipeline, PipelineError, REPLAY_BATCH, Request,
    SHARED_REPLAY_BATCH, replay_batch, replay_lanes,
};
pub use settings::{
    EstimatorRecord, PipelineSettings, PipelineSettingsRecord, SettingsRecordError,
};
