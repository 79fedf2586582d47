//! mocapd's service library (in progress).
#![deny(missing_docs)]

pub mod estimator;
pub mod output;
pub mod pipeline;
pub mod recording;
pub mod simulate;
