//! The model side of the learned estimators of Xiao & Zarar, *Machine Learning for
//! Placement-insensitive Inertial Motion Capture*: method 1 (the hybrid, which predicts
//! each sensor's displacement for Eq. 2) and method 2 (end-to-end joint angles).
//!
//! - [`FeatureSpec`]: the one definition of the network's input (the paper's super-vector
//!   of raw readings over a context window) and output layouts, as named channel lists,
//!   serialised as canonical JSON and identified by its SHA-256. `training/` reads that
//!   JSON and never recomputes the layout.
//! - [`FeatureSpec::write_frame`] and [`ContextWindow`]: per-frame feature assembly and the
//!   flattened, oldest-first window, without allocation per frame.
//! - [`OnnxModel`]: a network exported by `training/`, run with tract-onnx after its
//!   metadata has been checked against the running spec.
//! - [`DatasetWriter`]: the training-set format (`manifest.json` + one safetensors file per
//!   trial) that `mocapd dataset` writes and `training/` reads.
//! - [`segment_sensor_rotations`] and [`parent_child_rotations`]: network outputs as the
//!   rotations the estimators need; [`nominal_mounts`] and
//!   [`SkeletonLayout::from_skeleton`] take names and mounts from `mocap-kinematics`.
//!
//! ```
//! use mocap_infer::{ContextWindow, FeatureParams, FeatureSpec, ImuReading, SkeletonLayout};
//!
//! let spec = FeatureSpec::new(SkeletonLayout::default_13(), FeatureParams::default())?;
//! assert_eq!(spec.channels_per_frame(), 11 * 13); // 10 IMU channels + IR per segment
//! assert_eq!(spec.input_len(), 1001); // the paper's 11 · 13 · 7
//! assert_eq!(spec.channels()[10], "head.ir");
//!
//! let mut window = ContextWindow::for_spec(&spec);
//! let imus = vec![ImuReading::default(); spec.imu_count()];
//! let ir_gap_mm = vec![Some(12.0); 13];
//! window.push_readings(&spec, &imus, &ir_gap_mm)?;
//! // At start-up the first frame fills the whole window.
//! assert_eq!(window.input().unwrap().len(), 1001);
//! assert!(!window.is_full());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Design decision: the layout lives in Rust alone and travels as data. Python trains on
//! the JSON that each dataset carries, narrows it by channel name, and embeds the narrowed
//! spec and its hash in the exported model; [`OnnxModel`] refuses a model whose spec,
//! window, skeleton or output kind differs from the running one, naming both values, so
//! training and serving cannot drift into garbage output. The spec holds only strings,
//! integers and booleans, so both languages print the same canonical bytes and hash.
#![deny(missing_docs)]

mod assemble;
mod canonical;
mod convert;
mod dataset;
mod error;
mod gather;
mod kernels;
mod model;
mod skeleton;
mod spec;
mod unit_row;
mod window;

pub use assemble::ImuReading;
pub use convert::{
    EULER_CONVENTION, displacement_label, euler_zyx, gate_gain, parent_child_rotations,
    residual_rotation, rotation_from_euler_zyx, segment_sensor_rotations, sigmoid,
};
pub use dataset::{
    DATASET_FORMAT_VERSION, DatasetError, DatasetWriter, LIFTED_TRIAL_KEYS, MANIFEST_FILE, Split,
    TrialInfo, TrialRecorder, TrialRow, assign_seen_splits, default_category,
};
pub use error::{ConvertError, FeatureError, ModelError, SpecError};
pub use kernels::{KernelWidthError, plan_512_bit_kernels, plans_512_bit_kernels};
pub use model::{
    ModelIo, ModelMetadata, ModelOutputs, OnnxModel, PlannedProduct, keys, names, with_metadata,
};
pub use skeleton::{SkeletonLayout, nominal_mounts};
pub use spec::{FeatureParams, FeatureSpec, OrientationFeature, OutputKind, SPEC_VERSION};
pub use window::ContextWindow;
