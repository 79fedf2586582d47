//! # mocap-fusion
//!
//! Orientation of one IMU from its gyroscope, accelerometer and (optionally) magnetometer:
//! Madgwick's gradient-descent filter (S. Madgwick, "An efficient orientation filter for
//! inertial and inertial/magnetic sensor arrays", report, 2010; Madgwick, Harrison,
//! Vaidyanathan, ICORR 2011 — the paper's ref. \[19\]), in `f32` or `f64`, with a robust mode
//! for sensors sewn into loose clothes.
//!
//! ```
//! use mocap_fusion::{EarthFrame, Filter, Sample, Settings};
//! use nalgebra::Vector3;
//!
//! // Resting, x pointing north: gravity reads +z, the field points north and down.
//! let sample = Sample::marg(Vector3::zeros(), Vector3::new(0.0, 0.0, 9.81), Vector3::new(20.0, 0.0, -45.0));
//! let mut filter = Filter::<f32>::new(Settings::default())?;
//! for k in 0..100 {
//!     filter.update(k as f64 * 0.01, &sample)?; // timestamps in seconds
//! }
//! let q_enu_sensor = filter.orientation(EarthFrame::Enu).expect("initialised");
//! // The sensor's x axis points north, which is ENU's +y.
//! assert!((q_enu_sensor * Vector3::x() - Vector3::y()).norm() < 1e-4);
//! assert!(!filter.status().mag_rejected);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Design
//!
//! - **Two modes, one update.** [`Settings::madgwick`] is the textbook filter (report eq.
//!   12, 25–34, 42–46), kept exact so it can be checked sample by sample against an
//!   independent implementation (the golden test: the `ahrs` Python package, 2e-15 apart).
//!   [`Settings::robust`] (the default) keeps the gradient of Madgwick's gravity objective
//!   and adds named, separately switchable parts ([`RobustSettings`]): a plain (not
//!   normalised) gradient step with a time constant, fed by the accelerometer low-passed in
//!   the earth frame (where gravity is constant and linear acceleration averages out, the
//!   idea of VQF); a heading-only magnetometer correction (a disturbed field can turn the
//!   heading but never tilt the inclination); magnetic-disturbance rejection against a
//!   learned magnitude and dip angle; rest-based gyroscope bias estimation; Madgwick's ζ;
//!   accelerometer rejection; higher gains during start-up.
//! - **Measured, one parameter set.** Mean total RMSE over the 13 BROAD trials: textbook
//!   (β = 0.1 rad/s) 4.58°, robust 1.49° (VQF: 2.41°). Each default in [`RobustSettings`]
//!   says what switching it off costs.
//! - **Real timestamps.** [`Filter::update`] takes each sample's time (f64 seconds) and
//!   integrates over the measured period, because garment nodes jitter; dt ≤ 0, a
//!   non-finite time or gyroscope reading is an [`UpdateError`] and the state is unchanged.
//!   [`Filter::update_with_period`] takes an explicit period instead.
//! - **Explicit frames.** The filter runs in NWU (x magnetic north, z up) like Madgwick's;
//!   [`EarthFrame`] converts at the boundary, `q_enu_sensor = q_z(+90°) ⊗ q_nwu_sensor`.
//! - **Allocation-free and generic.** The state is a handful of scalars of a [`Real`]
//!   type (`f32` or `f64`); the update is straight-line arithmetic with one reciprocal
//!   square root per normalisation.
//! - **One kernel, one lane or eight.** The textbook step is one branch-free kernel over
//!   SIMD lanes (degenerate readings become per-lane masks). The scalar `f32` filter runs
//!   it in lane 0 of a 4-lane vector, [`MargBatch`] runs a garment's filters eight at a
//!   time (structure of arrays; 256-bit AVX where the CPU has it, else the `wide` crate),
//!   and both run the same operations in the same order: a batch lane equals its scalar
//!   filter to the bit on x86-64.
//!
//! ## Many IMUs at once
//!
//! A garment's 13–26 IMUs arrive together; [`MargBatch`] updates them in one call, each
//! IMU with its own timestamp. A sample the scalar filter would refuse leaves only that
//! IMU's filter unchanged ([`BatchError::Rejected`]); a degenerate accelerometer or
//! magnetometer skips that correction in that lane only, as in [`Filter`].
//!
//! ```
//! use mocap_fusion::{DEFAULT_MADGWICK_BETA, EarthFrame, MargBatch, Sample};
//! use nalgebra::Vector3;
//!
//! let mut batch = MargBatch::new(13, DEFAULT_MADGWICK_BETA)?;
//! let resting = Sample::marg(Vector3::zeros(), Vector3::new(0.0, 0.0, 9.81), Vector3::new(20.0, 0.0, -45.0));
//! let mut samples = vec![resting; 13];
//! samples[4].mag_ut = Some(Vector3::zeros()); // a broken magnetometer: gravity only
//! for k in 0..100 {
//!     batch.update(&[k as f64 * 0.01; 13], &samples)?;
//! }
//! let q_enu_sensor = batch.orientation(0, EarthFrame::Enu).expect("initialised");
//! assert!((q_enu_sensor * Vector3::x() - Vector3::y()).norm() < 1e-4);
//! assert!(batch.status(4).expect("13 IMUs").mag_rejected);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The batch is textbook only. The robust mode's rest detector and disturbance rejection
//! are per-IMU state machines (start-up windows, candidate fields, clipping) whose
//! branches would all run in every lane, and its two `atan2`s per step would need a vector
//! `atan2` matching the scalar one; a robust garment runs one [`Filter`] per IMU.
//!
//! ## Speed
//!
//! One update on the committed BROAD fixture slice, on the project's 2-core machine (AMD
//! EPYC, 2.45 GHz, otherwise idle), from `scripts/fusion-vs-c.sh`: it compiles x-io
//! Fusion's C `FusionAhrsUpdate` (v1.3.3, the `imufusion` sdist from PyPI, gcc -O3
//! -march=native, Fusion's default settings at the slice's rate) and runs it and the
//! `update_loop` example alternately, three rounds; "best lap" is the fastest lap of 1000
//! updates (per IMU for the batch). Instructions are callgrind's count of the timed loop
//! (`valgrind --tool=callgrind --toggle-collect='*run_*_loop*'`, divided by the updates);
//! "before" is the code before the textbook update was compiled whole with AVX.
//!
//! | update | instructions | best lap |
//! | --- | --- | --- |
//! | x-io Fusion C (`FusionAhrsUpdate`) | 284 | 40.9–41.8 ns |
//! | textbook f32 | 431 (515 before) | 46.1–46.3 ns (62.5–65.0 before) |
//! | textbook f64 | 469 (504) | 76.1 ns (80.9–81.3) |
//! | robust f32 | 863 (859) | 84.1–84.9 ns (83.7–87.2) |
//! | robust f64 | 1092 (1099) | 114–120 ns (114–118) |
//! | batch of 13, per IMU | 174 (174) | 15.2–18.0 ns (15.5–16.2) |
//! | batch of 26, per IMU | 170 (170) | 16.1–22.5 ns (15.6–16.3) |
//!
//! So a garment's IMUs fused in a batch cost 0.37–0.44 of Fusion's C update each, and the
//! robust mode 1.8 textbook updates. One scalar textbook update is still 1.1 × Fusion's: a
//! filter's step is a chain of dependent products, two normalisations and a square root
//! (about 110 cycles of latency: Madgwick's gradient step is longer than Fusion's
//! complementary correction), which neither packing nor fewer instructions shorten.
//! Computing the renormalisation's norm beside the gradient's (`‖p − s g‖²` from `‖p‖²`
//! and `p·g`) measured 44.5 ns, still above Fusion's, and it changes the last bits of
//! every textbook orientation, so it is not taken.
//!
//! Where the CPU has AVX-512VL, the textbook update is compiled once more for it: its 32
//! vector registers hold what 16 spill (the `f32` copy touches the stack 9 times, the AVX
//! copy 52), with the same operations and so the same bits (a unit test compares the
//! copies). On a 2-core Zen 5 (AMD EPYC, family 26) the script gave Fusion C 40.8–42.3
//! ns, textbook f32 45.5–46.7 ns (1.10–1.12 × Fusion's; 1.15–1.19 × in an idle run
//! before), f64 61.2–62.4 ns; the robust update gained nothing and is not compiled again.

//! [`broad`] reads BROAD trials and computes the benchmark's error metric, for the example,
//! the accuracy tests and the bench.
#![deny(missing_docs)]

mod batch;
mod error;
mod filter;
mod frame;
mod kernel;
mod lane;
mod madgwick;
mod real;
mod robust;
mod sample;
mod settings;

pub mod broad;

pub use batch::{BatchError, MargBatch};
pub use error::{SettingsError, UpdateError};
pub use filter::Filter;
pub use frame::EarthFrame;
pub use real::Real;
pub use sample::{FieldReference, Sample, Status};
pub use settings::{
    AccelRejectionSettings, DEFAULT_MADGWICK_BETA, MagRejectionSettings, RestBiasSettings,
    RobustSettings, Settings, StartupSettings,
};
