//! Locates the shared, read-only data sets (`../shared/data` beside the checkout) for tests,
//! benches and examples, and applies the project's rule for when they are missing.
//!
//! The rule: under `CI=true` a test that needs the data must fail when it is missing (a
//! silent skip would hide a broken CI set-up); elsewhere it may skip with a printed notice.
//!
//! ```
//! // `None` means "skip": a notice has been printed (outside CI) — under CI it panics instead.
//! if let Some(dir) = mocap_testdata::shared_data("broad") {
//!     assert!(dir.is_dir());
//! }
//! ```
#![deny(missing_docs)]

use std::path::{Path, PathBuf};

/// Environment variable that overrides where the shared data lives (the folder that holds
/// `broad/`, `motion/`, …).
pub const DATA_DIR_VAR: &str = "MOCAP_SHARED_DATA";

/// The workspace root (the folder with the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    // This crate sits at <root>/crates/testdata.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("crates/testdata has two ancestors")
        .to_path_buf()
}

/// Where the shared data folder is expected: `$MOCAP_SHARED_DATA`, or `<root>/../shared/data`.
pub fn data_root() -> PathBuf {
    match std::env::var_os(DATA_DIR_VAR) {
        Some(dir) => PathBuf::from(dir),
        None => workspace_root().join("../shared/data"),
    }
}

/// True when running under CI (`CI=true` or `CI=1`).
pub fn in_ci() -> bool {
    matches!(std::env::var("CI").as_deref(), Ok("true") | Ok("1"))
}

/// `<data root>/<sub>` if it exists. When it does not: panics under CI, otherwise prints a
/// notice naming the missing folder and returns `None` so the caller can skip.
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let dir = data_root().join(sub);
    if dir.is_dir() {
        return Some(dir);
    }
    let message = format!(
        "shared data folder {} is missing (set {DATA_DIR_VAR} to its parent folder)",
        dir.display()
    );
    if in_ci() {
        panic!("{message}; CI=true requires it");
    }
    eprintln!("SKIPPED: {message}");
    None
}

/// A committed fixture below `<root>/tests/fixtures/`.
pub fn fixture(relative: &str) -> PathBuf {
    workspace_root().join("tests/fixtures").join(relative)
}
