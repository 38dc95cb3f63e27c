//! The core's rules, checked on its source: no `std`, no `alloc`, no floating point, no
//! `unsafe`, no panicking shortcuts. The compiler enforces `no_std` itself (and
//! `firmware-sim/nostd-check` proves the link); this catches what compiles but breaks
//! bit-exactness or the no-panic promise, such as an `f32` slipped onto the frame path.

use std::path::{Path, PathBuf};

fn core_sources() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("read core/src") {
            let p = entry.expect("dir entry").path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/src"),
        &mut out,
    );
    out.sort();
    out
}

/// The non-test part of a source file: everything before its `#[cfg(test)]` module, with line
/// comments removed (doc comments may talk about `f32` or `std`).
fn code_of(path: &Path) -> String {
    let text = std::fs::read_to_string(path).expect("read source");
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    code.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn core_source_keeps_its_rules() {
    let files = core_sources();
    assert!(!files.is_empty(), "no core sources found");
    let forbidden = [
        ("f32", "floating point on the frame path"),
        ("f64", "floating point on the frame path"),
        ("extern crate alloc", "allocation"),
        ("extern crate std", "std"),
        ("std::", "std"),
        ("unsafe", "unsafe code"),
        (".unwrap()", "a panic on bad input"),
        (".expect(", "a panic on bad input"),
        ("panic!", "a panic on bad input"),
        ("unreachable!", "a panic on bad input"),
        ("todo!", "an unfinished stage"),
        ("unimplemented!", "an unfinished stage"),
    ];
    let mut found = Vec::new();
    for f in &files {
        let code = code_of(f);
        for (needle, why) in forbidden {
            for (n, line) in code.lines().enumerate() {
                // `#![forbid(unsafe_code)]` names the word it forbids.
                if needle == "unsafe" && line.contains("forbid(unsafe_code)") {
                    continue;
                }
                if line.contains(needle) {
                    found.push(format!("{}:{}: `{needle}` ({why})", f.display(), n + 1));
                }
            }
        }
    }
    assert!(found.is_empty(), "core rules broken:\n{}", found.join("\n"));
    let lib =
        std::fs::read_to_string(files.iter().find(|p| p.ends_with("lib.rs")).unwrap()).unwrap();
    assert!(
        lib.contains("#![no_std]"),
        "core/src/lib.rs must be #![no_std]"
    );
}
