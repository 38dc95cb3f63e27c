//! Bit-level regression of the core: the CRC-32 of every stage of `tod_core::detector::detect`
//! on the golden inputs (synthetic test frame 0 of seed 6 with `models/tod-default.todm`, and
//! the edge stage on a fixed 48x32 image) must equal `tests/golden/detector.txt`. On a
//! difference the failure names the first stage that differs. Only `tod golden --update`
//! rewrites the file (docs/regression.md).

use std::path::PathBuf;
use tod_host::regression::golden;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn core_stages_match_the_golden_vectors() {
    let file = root().join(golden::DEFAULT_FILE);
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| {
        panic!(
            "{}: {e}: the golden vectors are missing; create them with `tod golden --update`",
            file.display()
        )
    });
    let expected = golden::parse(&text).unwrap();
    assert!(
        expected.iter().any(|v| v.name == "detect.probability")
            && expected.iter().any(|v| v.name == "edges.small.thin"),
        "the golden file lacks the detector's or the edge stage's vectors"
    );
    let bundle = std::fs::read(root().join("models/tod-default.todm")).unwrap();
    let got = golden::compute(&bundle).unwrap();
    if let Err(e) = golden::check(&expected, &got) {
        panic!("{e}");
    }
}

/// Two stages differing by one bit each: the message names the earlier one and counts both.
#[test]
fn a_changed_stage_is_named_first() {
    let bundle = std::fs::read(root().join("models/tod-default.todm")).unwrap();
    let got = golden::compute(&bundle).unwrap();
    let mut expected = got.clone();
    let i = expected
        .iter()
        .position(|v| v.name == "detect.superpixels.2")
        .unwrap();
    expected[i].crc ^= 1;
    expected[i + 3].crc ^= 1;
    let e = golden::check(&expected, &got).unwrap_err().to_string();
    assert!(
        e.contains("first stage that differs: detect.superpixels.2"),
        "{e}"
    );
    assert!(e.contains("2 of 47 vectors differ"), "{e}");
}
