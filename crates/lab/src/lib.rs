//! `mocap-lab`: the offline tools of mocapd — everything that makes, scores and learns
//! from data, as opposed to the live service.
//!
//! * [`simulate`]: a simulated garment (`mocap-sim`) to an MCAP file, live over UDP, or as
//!   the standard benchmark set with its manifest;
//! * [`evaluate`] and [`commands`]: recordings with ground truth replayed through the real
//!   pipeline and scored (`mocapd eval`), or exported as training data (`mocapd dataset`,
//!   [`dataset_export`]), split by [`splits`];
//! * [`gate_floor`]: a gated model's gate floor, chosen on every garment's validation
//!   trials (`mocapd gate-floor`);
//! * [`report`]: `docs/report.md`, the paper's Table I and Figs. 7–9, from a benchmark;
//! * [`demo`]: the live service and a simulated garment on loopback;
//! * [`soak`]: `mocapd run` under sustained load from N simulated garments, measured from
//!   outside (`mocapd soak`), and the most garments one core sustains.
//!
//! Design: the lab depends on the service, the recording format and the pipeline, never
//! the other way round, so the hub's service does not carry the simulator, the plots or the
//! report. Every command returns a typed [`LabError`]; the binary prints it on one line.
#![deny(missing_docs)]

pub mod commands;
pub mod dataset_export;
pub mod demo;
mod error;
pub mod evaluate;
pub mod gate_floor;
pub mod report;
pub mod simulate;
pub mod soak;
pub mod splits;

pub use error::LabError;

/// Worker threads for `--jobs N`: N, or one per core.
pub(crate) fn worker_threads(jobs: Option<u16>) -> usize {
    jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        usize::from,
    )
}

/// Write `bytes` to `path` atomically: to its `.partial` sibling, then renamed, so a reader
/// never sees half a file.
pub(crate) fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    let partial = mocap_recording::partial_path(path);
    std::fs::write(&partial, bytes).and_then(|()| std::fs::rename(&partial, path))
}
