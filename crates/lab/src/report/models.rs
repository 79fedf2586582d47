//! The learned models a report can use, found by what they say about themselves.
//!
//! Every `*.onnx` in the models folder is read for its metadata (`mocap_infer::
//! ModelMetadata`): output kind (hybrid or end-to-end), skeleton, IMUs per segment and
//! whether IR is an input. A report row (garment preset, IMUs per segment, IR on or off)
//! takes, per learned estimator, the model whose metadata fits the row's benchmark; among
//! several, one whose file stem names the row's preset (`e2e_default_13_tight.onnx`, a
//! model trained for that garment) comes first, then the shipped name
//! `<kind>_<skeleton>.onnx` (what `mocapd eval` loads by default), then any other that
//! names no preset, by file name; one that names another preset is not used. A row without a fitting model is "not run", with the
//! reason; the model's file is never guessed from its name alone.

use std::path::{Path, PathBuf};

use mocap_infer::{OnnxModel, OutputKind};
use sha2::{Digest, Sha256};

use mocap_pipeline::EstimatorKind;

/// The garment presets a file stem may name.
const PRESETS: [&str; 3] = ["tight", "loose", "extreme"];

/// One model file and what its metadata says.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFile {
    /// The file.
    pub path: PathBuf,
    /// Hybrid (displacement outputs) or end-to-end (joint outputs).
    pub kind: EstimatorKind,
    /// Skeleton the model was trained for.
    pub skeleton: String,
    /// IMUs per segment among its inputs.
    pub imus_per_segment: usize,
    /// Whether IR is among its inputs.
    pub ir: bool,
    /// Context window, frames.
    pub window: usize,
    /// The training data set's manifest hash.
    pub manifest_hash: String,
    /// The command that trained it.
    pub command: String,
    /// SHA-256 of the file, hex.
    pub sha256: String,
    /// The gate floor of every joint (`mocap_infer::keys::GATE_FLOOR`; 1: the baseline's).
    pub gate_floors: Vec<f64>,
    /// The confidence `mocapd gate-floor` chose the floors at (its selection record;
    /// `None`: floors without that record, or from before the confidence).
    pub floor_confidence: Option<f64>,
    /// How its output makes the answer and what network makes it, from its metadata:
    /// `gated residual · GRU (state 128)`, `absolute · MLP`, `displacement · MLP`.
    pub form: String,
}

impl ModelFile {
    /// Which joints the model answers, and at what gate floors: `12 of 12 (floors
    /// 0.05–0.60)`, `1 of 12 (floor 0)`, `0 of 12 (every joint the baseline's)`, then the
    /// confidence they were chosen at when the model records it (`; confidence 0.9`).
    pub fn joints_answered(&self) -> String {
        let floors = self.floors_answered();
        match self.floor_confidence {
            Some(c) => format!("{floors}; confidence {c}"),
            None => floors,
        }
    }

    fn floors_answered(&self) -> String {
        let total = self.gate_floors.len();
        let answered: Vec<f64> = self
            .gate_floors
            .iter()
            .copied()
            .filter(|&f| f < 1.0)
            .collect();
        let low = answered.iter().copied().fold(f64::INFINITY, f64::min);
        let high = answered.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        match answered.len() {
            0 => format!("0 of {total} (every joint the baseline's)"),
            n if low == high => format!("{n} of {total} (floor {low})"),
            n => format!("{n} of {total} (floors {low:.2}–{high:.2})"),
        }
    }

    /// The file name.
    pub fn name(&self) -> String {
        self.path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    }
}

/// The models of a folder, and the files that were not usable models, with why.
#[derive(Debug, Clone, Default)]
pub struct ModelCatalog {
    /// The folder searched (`None`: none was given or it does not exist).
    pub dir: Option<PathBuf>,
    /// Readable models, by file name.
    pub models: Vec<ModelFile>,
    /// `*.onnx` files whose metadata could not be read, with the reason.
    pub unreadable: Vec<(PathBuf, String)>,
}

impl ModelCatalog {
    /// Reads the metadata of every `*.onnx` in `dir` (a missing folder gives no models).
    pub fn scan(dir: &Path) -> Self {
        let mut catalog = Self::default();
        let Ok(entries) = std::fs::read_dir(dir) else {
            return catalog;
        };
        catalog.dir = Some(dir.to_path_buf());
        let mut paths: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "onnx"))
            .collect();
        paths.sort();
        for path in paths {
            match read(&path) {
                Ok(model) => catalog.models.push(model),
                Err(reason) => catalog.unreadable.push((path, reason)),
            }
        }
        catalog
    }

    /// The model for `kind` on a benchmark of `skeleton` with `imus` IMUs per segment and
    /// IR `ir`, preferring one trained for `looseness`; else why there is none.
    pub fn select(
        &self,
        kind: EstimatorKind,
        skeleton: &str,
        imus: u8,
        ir: bool,
        looseness: &str,
    ) -> Result<&ModelFile, String> {
        let Some(dir) = &self.dir else {
            return Err("no models folder (--models)".into());
        };
        let mut fitting: Vec<&ModelFile> = self
            .models
            .iter()
            .filter(|m| {
                m.kind == kind
                    && m.skeleton == skeleton
                    && m.imus_per_segment == usize::from(imus)
                    && m.ir == ir
            })
            .collect();
        // The shipped name `mocapd eval` defaults to (`mocap_service::models::shipped_model_name`).
        let conventional = format!("{kind}_{skeleton}");
        let rank = |m: &ModelFile| {
            let stem = m.path.file_stem().unwrap_or_default().to_string_lossy();
            if stem.contains(looseness) {
                0
            } else if PRESETS.iter().any(|p| stem.contains(p)) {
                3
            } else if stem == conventional {
                1
            } else {
                2
            }
        };
        fitting.sort_by_key(|m| (rank(m), m.name()));
        // A model named for another preset is kept out: it was trained for another garment.
        fitting.retain(|m| rank(m) < 3);
        fitting.first().copied().ok_or_else(|| {
            format!(
                "no {kind} model for skeleton {skeleton} with {imus} IMU(s) per segment and IR {} in {}",
                if ir { "on" } else { "off" },
                dir.display()
            )
        })
    }
}

fn read(path: &Path) -> Result<ModelFile, String> {
    let metadata = OnnxModel::read_metadata(path).map_err(|e| e.to_string())?;
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let params = metadata.spec.params();
    Ok(ModelFile {
        path: path.to_path_buf(),
        kind: match metadata.output_kind {
            OutputKind::Displacement => EstimatorKind::Hybrid,
            OutputKind::Joints => EstimatorKind::EndToEnd,
        },
        skeleton: metadata.spec.skeleton().name().to_owned(),
        imus_per_segment: params.imus_per_segment,
        ir: params.ir,
        window: params.window,
        manifest_hash: metadata.manifest_hash.clone(),
        command: metadata.command.clone(),
        gate_floors: metadata.gate_floors.clone(),
        floor_confidence: metadata
            .properties
            .get(crate::gate_floor::SELECTION_KEY)
            .and_then(|text| serde_json::from_str::<serde_json::Value>(text).ok())
            .and_then(|selection| selection["confidence"].as_f64()),
        form: describe_form(&metadata),
        sha256: Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect(),
    })
}

/// The model's form (how its output makes the answer) and network, as [`ModelFile::form`].
fn describe_form(metadata: &mocap_infer::ModelMetadata) -> String {
    let io = &metadata.io;
    let output = match metadata.output_kind {
        OutputKind::Displacement => "displacement",
        OutputKind::Joints if io.gate => "gated residual",
        OutputKind::Joints if io.residual => "residual",
        OutputKind::Joints => "absolute",
    };
    let local = metadata
        .properties
        .get(mocap_infer::keys::ARCHITECTURE)
        .is_some_and(|a| a.starts_with("local"));
    let network = if io.state_len > 0 {
        format!("GRU (state {})", io.state_len)
    } else if local {
        "local MLP (one per joint or segment, shared)".into()
    } else {
        "MLP".into()
    };
    let baseline = if io.baseline_input {
        ", reads the baseline"
    } else {
        ""
    };
    format!("{output} · {network}{baseline}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(name: &str, kind: EstimatorKind, imus: usize, ir: bool) -> ModelFile {
        ModelFile {
            path: PathBuf::from("models").join(name),
            kind,
            skeleton: "default_13".into(),
            imus_per_segment: imus,
            ir,
            window: 7,
            manifest_hash: String::new(),
            command: String::new(),
            sha256: String::new(),
            gate_floors: vec![0.0; 12],
            floor_confidence: None,
            form: "absolute · MLP".into(),
        }
    }

    #[test]
    fn the_joints_a_model_answers_read_from_its_floors() {
        let mut m = model("e2e_default_13.onnx", EstimatorKind::EndToEnd, 1, true);
        assert_eq!(m.joints_answered(), "12 of 12 (floor 0)");
        m.gate_floors = vec![1.0; 12];
        assert_eq!(m.joints_answered(), "0 of 12 (every joint the baseline's)");
        m.gate_floors[3] = 0.05;
        m.gate_floors[7] = 0.6;
        assert_eq!(m.joints_answered(), "2 of 12 (floors 0.05–0.60)");
        m.floor_confidence = Some(0.9);
        assert_eq!(
            m.joints_answered(),
            "2 of 12 (floors 0.05–0.60); confidence 0.9"
        );
    }

    #[test]
    fn selection_follows_metadata_then_preset_then_the_shipped_name() {
        let e2e = EstimatorKind::EndToEnd;
        let catalog = ModelCatalog {
            dir: Some(PathBuf::from("models")),
            models: vec![
                model("a_other.onnx", e2e, 1, true),
                model("e2e_default_13.onnx", e2e, 1, true),
                model("e2e_default_13_tight.onnx", e2e, 1, true),
                model("e2e_noir.onnx", e2e, 1, false),
                model("hybrid_default_13.onnx", EstimatorKind::Hybrid, 1, true),
            ],
            unreadable: Vec::new(),
        };
        let pick = |ir, looseness| {
            catalog
                .select(e2e, "default_13", 1, ir, looseness)
                .map(ModelFile::name)
        };
        assert_eq!(pick(true, "loose").unwrap(), "e2e_default_13.onnx");
        assert_eq!(pick(true, "tight").unwrap(), "e2e_default_13_tight.onnx");
        assert_eq!(pick(false, "loose").unwrap(), "e2e_noir.onnx");
        let none = catalog
            .select(e2e, "default_13", 2, true, "loose")
            .unwrap_err();
        assert!(none.contains("2 IMU(s)"), "{none}");
        let bare = ModelCatalog::default();
        let reason = bare
            .select(e2e, "default_13", 1, true, "loose")
            .unwrap_err();
        assert!(reason.contains("no models folder"), "{reason}");
    }
}
