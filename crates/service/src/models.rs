//! Finding and loading the estimator's model, without the source tree.
//!
//! A learned estimator runs `estimator.model` when the configuration names one. Otherwise it
//! runs the shipped model for the skeleton, `<kind>_<skeleton>.onnx` (`e2e_default_13.onnx`),
//! found by this search order, first match wins:
//!
//! 1. `estimator.models_dir` (the `--models` flag sets it);
//! 2. next to the executable: `<bin>/../share/mocapd/models` (an install: `/usr/bin/mocapd`
//!    finds `/usr/share/mocapd/models`), then `<bin>/models`;
//! 3. `models/` in the working directory (a checkout of the repository).
//!
//! Replay looks a recorded model up by its file name in the same places.

use std::path::{Path, PathBuf};

use mocap_kinematics::Skeleton;
use mocap_pipeline::{Estimator, EstimatorKind, EstimatorRecord, LearnedError, ModelBytes};
use sha2::{Digest, Sha256};

/// Why no estimator could be built.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// No file of that name in any folder of the search order.
    #[error(
        "no model {name} in {searched} (set estimator.models_dir or --models, or give --model)"
    )]
    NotFound {
        /// The file name looked for.
        name: String,
        /// The folders searched, in order.
        searched: String,
    },
    /// The model file could not be read.
    #[error("cannot read model {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The model was refused (wrong features, wrong output, not ONNX).
    #[error(transparent)]
    Learned(#[from] LearnedError),
    /// `estimator.garment` / `--garment` cannot be part of a model's file name.
    #[error("garment {0:?} is not a garment name (letters, digits, '-' and '_')")]
    BadGarment(String),
}

/// An estimator ready to run, with the record of what it is (for recordings).
pub struct LoadedEstimator {
    /// The estimator.
    pub estimator: Box<dyn Estimator>,
    /// Its kind, model file name and hash.
    pub record: EstimatorRecord,
}

impl LoadedEstimator {
    /// The baseline for `skeleton` (no model).
    pub fn baseline(skeleton: &Skeleton) -> Self {
        Self {
            estimator: Box::new(mocap_pipeline::Baseline::new(skeleton.clone())),
            record: EstimatorRecord {
                kind: EstimatorKind::Baseline,
                model: None,
                model_sha256: None,
            },
        }
    }
}

/// The folders searched for shipped models, in order (see the module docs).
pub fn search_dirs(models_dir: Option<&Path>) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = models_dir.into_iter().map(Path::to_path_buf).collect();
    if let Some(bin) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf))
    {
        dirs.push(bin.join("../share/mocapd/models"));
        dirs.push(bin.join("models"));
    }
    dirs.push(PathBuf::from("models"));
    dirs
}

/// The file named `name` in the first folder of the search order that holds it.
pub fn find_model(name: &str, models_dir: Option<&Path>) -> Result<PathBuf, ModelError> {
    let dirs = search_dirs(models_dir);
    dirs.iter()
        .map(|dir| dir.join(name))
        .find(|path| path.is_file())
        .ok_or_else(|| ModelError::NotFound {
            name: name.to_owned(),
            searched: dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}

/// The shipped model's file name for `kind` on `skeleton` (`e2e_default_13.onnx`).
pub fn shipped_model_name(kind: EstimatorKind, skeleton: &str) -> String {
    format!("{kind}_{skeleton}.onnx")
}

/// The model file `kind` runs: `model` if given, else the shipped one found by the search
/// order — for a known `garment` its own file first, `<kind>_<skeleton>_<garment>.onnx`
/// (the same network with the gate floors chosen on that garment's validation trials),
/// then `<kind>_<skeleton>.onnx` (floors safe on every garment); `None` for the baseline.
pub fn model_path(
    kind: EstimatorKind,
    model: Option<&Path>,
    models_dir: Option<&Path>,
    skeleton: &str,
    garment: Option<&str>,
) -> Result<Option<PathBuf>, ModelError> {
    if kind == EstimatorKind::Baseline {
        return Ok(None);
    }
    if let Some(path) = model {
        return Ok(Some(path.to_path_buf()));
    }
    if let Some(garment) = garment {
        let valid = !garment.is_empty()
            && garment
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid {
            return Err(ModelError::BadGarment(garment.to_owned()));
        }
        let own = format!("{kind}_{skeleton}_{garment}.onnx");
        match find_model(&own, models_dir) {
            Ok(path) => return Ok(Some(path)),
            Err(error) => {
                tracing::warn!(%error, "no model for the garment: the one for every garment runs")
            }
        }
    }
    find_model(&shipped_model_name(kind, skeleton), models_dir).map(Some)
}

/// Build `kind` for `skeleton` from the model file at `path` (none for the baseline).
pub fn load_estimator(
    kind: EstimatorKind,
    path: Option<&Path>,
    skeleton: &Skeleton,
) -> Result<LoadedEstimator, ModelError> {
    let Some(path) = path else {
        let estimator = mocap_pipeline::learned::build(kind, None, skeleton)?;
        return Ok(LoadedEstimator {
            estimator,
            record: EstimatorRecord {
                kind,
                model: None,
                model_sha256: None,
            },
        });
    };
    let bytes = std::fs::read(path).map_err(|source| ModelError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let estimator = mocap_pipeline::learned::build(
        kind,
        Some(ModelBytes {
            name: &path.display().to_string(),
            bytes: &bytes,
        }),
        skeleton,
    )?;
    let sha256 = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    Ok(LoadedEstimator {
        estimator,
        record: EstimatorRecord {
            kind,
            model: Some(name),
            model_sha256: Some(sha256),
        },
    })
}

/// The estimator a configuration asks for, with its model found by the search order.
pub fn configured_estimator(
    config: &crate::Config,
    skeleton: &Skeleton,
) -> Result<LoadedEstimator, ModelError> {
    let path = model_path(
        config.estimator.kind,
        config.estimator.model.as_deref(),
        config.estimator.models_dir.as_deref(),
        &config.skeleton,
        config.estimator.garment.as_deref(),
    )?;
    load_estimator(config.estimator.kind, path.as_deref(), skeleton)
}

/// The estimator a recording was made with, its model found by file name; a warning in the
/// log when the file found is not the one recorded (its hash differs), since the replay
/// will then not reproduce the recorded frames.
pub fn recorded_estimator(
    record: &EstimatorRecord,
    models_dir: Option<&Path>,
    skeleton: &Skeleton,
) -> Result<LoadedEstimator, ModelError> {
    let path = match (&record.model, record.kind) {
        (_, EstimatorKind::Baseline) => None,
        (Some(name), _) => Some(find_model(name, models_dir)?),
        (None, kind) => model_path(kind, None, models_dir, skeleton.name(), None)?,
    };
    let loaded = load_estimator(record.kind, path.as_deref(), skeleton)?;
    if let (Some(recorded), Some(found)) = (&record.model_sha256, &loaded.record.model_sha256)
        && recorded != found
    {
        tracing::warn!(
            model = loaded.record.model.as_deref().unwrap_or_default(),
            "the model found is not the one recorded (SHA-256 differs): the replay will not reproduce the recorded frames"
        );
    }
    Ok(loaded)
}

/// What the user asked for on the command line (`--estimator`, `--model`, `--models`), on
/// top of a configuration or a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimatorChoice {
    /// `--estimator`: the kind, replacing the configured or recorded one.
    pub kind: Option<EstimatorKind>,
    /// `--model`: the model file, replacing the shipped one.
    pub model: Option<PathBuf>,
    /// `--models`: the folder searched first for shipped models.
    pub models_dir: Option<PathBuf>,
    /// `--garment`: the garment the shipped model is chosen for (see [`model_path`]).
    pub garment: Option<String>,
}

impl EstimatorChoice {
    /// Apply to a configuration.
    pub fn apply(&self, config: &mut crate::Config) {
        if let Some(kind) = self.kind {
            config.estimator.kind = kind;
        }
        if let Some(model) = &self.model {
            config.estimator.model = Some(model.clone());
        }
        if let Some(dir) = &self.models_dir {
            config.estimator.models_dir = Some(dir.clone());
        }
        if let Some(garment) = &self.garment {
            config.estimator.garment = Some(garment.clone());
        }
    }

    /// The estimator for a recording made with `recorded` (its settings record; `None` for
    /// a simulated recording, which replays with the baseline unless asked otherwise).
    pub fn for_recording(
        &self,
        recorded: Option<&EstimatorRecord>,
        skeleton: &Skeleton,
    ) -> Result<LoadedEstimator, ModelError> {
        let models_dir = self.models_dir.as_deref();
        if self.kind.is_none() && self.model.is_none() {
            return match recorded {
                Some(record) => recorded_estimator(record, models_dir, skeleton),
                None => Ok(LoadedEstimator::baseline(skeleton)),
            };
        }
        let kind = self
            .kind
            .or(recorded.map(|r| r.kind))
            .unwrap_or(EstimatorKind::Baseline);
        let path = model_path(
            kind,
            self.model.as_deref(),
            models_dir,
            skeleton.name(),
            self.garment.as_deref(),
        )?;
        load_estimator(kind, path.as_deref(), skeleton)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_known_garment_runs_its_own_model_and_falls_back_to_the_one_for_every_garment() {
        let dir = std::env::temp_dir().join(format!("mocapd-models-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["e2e_default_13.onnx", "e2e_default_13_tight.onnx"] {
            std::fs::write(dir.join(name), b"").unwrap();
        }
        let e2e = EstimatorKind::EndToEnd;
        let path = |garment| model_path(e2e, None, Some(&dir), "default_13", garment);
        assert_eq!(
            path(Some("tight")).unwrap(),
            Some(dir.join("e2e_default_13_tight.onnx"))
        );
        // No file for that garment: the one whose floors are safe on every garment.
        assert_eq!(
            path(Some("loose")).unwrap(),
            Some(dir.join("e2e_default_13.onnx"))
        );
        assert_eq!(path(None).unwrap(), Some(dir.join("e2e_default_13.onnx")));
        // A garment never reaches the file system as a path.
        for bad in ["../tight", "", "a b", "x/y"] {
            assert!(
                matches!(path(Some(bad)), Err(ModelError::BadGarment(_))),
                "{bad:?}"
            );
        }
        // An explicit model wins; the baseline has none.
        let given = Path::new("/elsewhere/m.onnx");
        let explicit = model_path(e2e, Some(given), Some(&dir), "default_13", Some("tight"));
        assert_eq!(explicit.unwrap(), Some(given.to_path_buf()));
        let baseline = model_path(
            EstimatorKind::Baseline,
            None,
            Some(&dir),
            "default_13",
            Some("tight"),
        );
        assert_eq!(baseline.unwrap(), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
