//! mocapd's service library (in progress).
#![deny(missing_docs)]

pub mod cli;
pub mod commands;
pub mod config;
pub mod dataset_export;
pub mod demo;
pub mod estimator;
pub mod evaluate;
pub mod frame_records;
pub mod hubclock;
pub mod metrics;
pub mod output;
pub mod pipeline;
pub mod recording;
pub mod replay;
pub mod report;
pub mod service;
pub mod simulate;
