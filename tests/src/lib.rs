//! Cross-crate integration tests of tod live in `tests/tests/`; this library only gives them
//! shared helpers.

use std::path::PathBuf;

/// The read-only shared data folder (`TOD_DATA`, default `../shared/data` from the repo root).
pub fn shared_data() -> PathBuf {
    match std::env::var_os("TOD_DATA") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"),
    }
}

/// A fresh, empty temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tod-test-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}
