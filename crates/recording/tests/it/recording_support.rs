//! Helpers shared by the recording tests (and, by path, the command-line tests): scratch
//! folders, the independent Python `mcap` reader, digests of datagram streams.
#![allow(dead_code)] // each test file uses its own subset

use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

/// The payloads of a recording's messages on `topic`, in log-time order.
pub fn payloads(path: &Path, topic: &str) -> Vec<Vec<u8>> {
    mocap_recording::RecordingReader::open(path)
        .expect("the recording opens")
        .messages(Some(&[topic]))
        .expect("readable")
        .map(|m| m.expect("readable").data)
        .collect()
}

/// A fresh, empty scratch folder for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create the scratch folder");
    dir
}

/// The test venv's interpreter with the `mcap` package: `$MOCAP_PYTHON`, else
/// `<repo>/.venv/bin/python`. `None` (with a notice) when there is none outside CI; under
/// `CI=true` a missing interpreter or package fails the test.
pub fn python() -> Option<PathBuf> {
    let candidate = match std::env::var_os("MOCAP_PYTHON") {
        Some(path) => PathBuf::from(path),
        None => mocap_testdata::workspace_root().join(".venv/bin/python"),
    };
    let usable = candidate.exists()
        && Command::new(&candidate)
            .args(["-c", "import mcap"])
            .status()
            .is_ok_and(|s| s.success());
    if usable {
        return Some(candidate);
    }
    let message = format!(
        "{} with the Python `mcap` package not found (run `bash training/setup.sh` or set MOCAP_PYTHON)",
        candidate.display()
    );
    if mocap_testdata::in_ci() {
        panic!("{message}; CI=true requires it");
    }
    eprintln!("SKIPPED: {message}");
    None
}

/// Run tests/python/check_mcap.py on `path` and parse its JSON.
pub fn check_mcap(python: &Path, path: &Path, non_seeking: bool) -> serde_json::Value {
    let script = mocap_testdata::workspace_root().join("tests/python/check_mcap.py");
    let mut command = Command::new(python);
    command.arg(&script).arg(path);
    if non_seeking {
        command.arg("--non-seeking");
    }
    let output = command.output().expect("run check_mcap.py");
    assert!(
        output.status.success(),
        "check_mcap.py failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("check_mcap.py prints JSON")
}

/// SHA-256 of payloads, each prefixed by its 4-byte little-endian length (what
/// check_mcap.py computes over `/garment/datagram`).
pub fn payload_digest<'a>(payloads: impl IntoIterator<Item = &'a [u8]>) -> String {
    let mut hasher = Sha256::new();
    for payload in payloads {
        hasher.update((payload.len() as u32).to_le_bytes());
        hasher.update(payload);
    }
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Replays `input` with the baseline; its `/pose/joints`.
pub fn replay_with_baseline(input: &mocap_recording::replay::ReplayInput) -> Vec<Vec<u8>> {
    let skeleton = input.skeleton.clone();
    let mut frames = Vec::new();
    mocap_recording::replay::replay_to_file(
        input,
        move || Box::new(mocap_pipeline::Baseline::new(skeleton.clone())),
        None,
        false,
        |frame| frames.push(frame.joints.to_json().into_bytes()),
    )
    .expect("the recording replays");
    frames
}
