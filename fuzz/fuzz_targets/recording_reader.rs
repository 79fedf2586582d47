//! The MCAP recording reader and replay on an arbitrary file (complete, cut short or
//! corrupt): opening, listing, streaming every message and replaying it with the baseline
//! never panic, hang or exhaust memory; bad input is an error.
#![no_main]

use std::io::Write;
use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use mocap_kinematics::Skeleton;
use mocap_pipeline::{Baseline, Estimator};
use mocap_recording::RecordingReader;
use mocap_recording::replay::{ReplayInput, replay_to_file};

/// The reader opens files: one scratch file per fuzzing process, rewritten per input.
fn scratch() -> &'static PathBuf {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = std::env::var_os("FUZZ_SCRATCH")
            .map(PathBuf::from)
            .unwrap_or_else(std::env::temp_dir);
        dir.join(format!("mocapd-fuzz-recording-{}.mcap", std::process::id()))
    })
}

fuzz_target!(|data: &[u8]| {
    let path = scratch();
    let mut file = std::fs::File::create(path).expect("scratch file");
    file.write_all(data).expect("scratch file written");
    drop(file);

    let Ok(reader) = RecordingReader::open(path) else {
        return;
    };
    let _ = reader.metadata_records();
    let _ = reader.topics();
    if let Ok(messages) = reader.messages(None) {
        for message in messages {
            if message.is_err() {
                break;
            }
        }
    }

    let Ok(input) = ReplayInput::open(path) else {
        return;
    };
    let skeleton: Skeleton = input.skeleton.clone();
    let estimator = move || -> Box<dyn Estimator> { Box::new(Baseline::new(skeleton.clone())) };
    let _ = replay_to_file(&input, estimator, None, false, |_| {});
});
