//! mocapd's service library (in progress).
#![deny(missing_docs)]

pub mod pipeline;
