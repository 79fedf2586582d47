//! The lab's error: one line naming the file and what went wrong.

use std::path::PathBuf;

/// Why a lab command failed.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// A file is not what the command needs (no truth, no trial metadata, bad metadata).
    #[error("{path}: {message}")]
    Input {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A setting is out of range or missing.
    #[error("{0}")]
    Setting(String),
    /// The soak could not run or measure the service.
    #[error("soak: {0}")]
    Soak(String),
    /// A file could not be read or written.
    #[error("cannot {action} {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// What was being done.
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A recording could not be read.
    #[error(transparent)]
    Recording(#[from] mocap_recording::RecordingError),
    /// A recording could not be opened for replay.
    #[error(transparent)]
    Replay(#[from] mocap_recording::replay::ReplayError),
    /// The estimator's model could not be found or loaded.
    #[error(transparent)]
    Model(#[from] mocap_service::ModelError),
    /// The pipeline refused its settings.
    #[error(transparent)]
    Pipeline(#[from] mocap_pipeline::PipelineError),
    /// Frames could not be scored.
    #[error(transparent)]
    Eval(#[from] crate::evaluate::EvalError),
    /// The dataset could not be exported.
    #[error(transparent)]
    Export(#[from] crate::dataset_export::ExportError),
    /// The service failed (the demo).
    #[error(transparent)]
    Service(#[from] mocap_service::ServiceError),
    /// The configuration was refused (the demo).
    #[error(transparent)]
    Config(#[from] mocap_service::ConfigError),
    /// A simulation failed (the demo).
    #[error(transparent)]
    Simulate(#[from] crate::simulate::SimulateError),
    /// Where it happened, around the cause.
    #[error("{context}: {source}")]
    Context {
        /// What was being done (e.g. `evaluating x.mcap`).
        context: String,
        /// The cause.
        source: Box<LabError>,
    },
}

impl LabError {
    /// This error inside `context` (`evaluating x.mcap: …`).
    pub fn context(self, context: impl Into<String>) -> Self {
        LabError::Context {
            context: context.into(),
            source: Box::new(self),
        }
    }
}
