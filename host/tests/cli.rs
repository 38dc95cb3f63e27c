//! The command line as a user meets it: every command has `--help`, an unknown command or a
//! bad flag fails with a non-zero status, and errors are one line naming the cause.

use std::process::Command;

fn tod(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tod"))
        .args(args)
        .output()
        .expect("run tod")
}

#[test]
fn every_command_has_help() {
    let top = tod(&["--help"]);
    assert!(top.status.success());
    let text = String::from_utf8_lossy(&top.stdout).to_string();
    let commands: Vec<String> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    for expected in [
        "synth",
        "eval",
        "eval-edges",
        "edges-baseline",
        "train-edges",
        "edges",
    ] {
        assert!(
            commands.iter().any(|c| c == expected),
            "`tod --help` lists no `{expected}`: {commands:?}"
        );
    }
    for c in &commands {
        let out = tod(&[c, "--help"]);
        assert!(out.status.success(), "`tod {c} --help` failed");
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(help.contains("Usage: tod"), "`tod {c} --help`: {help}");
    }
}

#[test]
fn unknown_commands_and_flags_fail() {
    assert!(!tod(&["no-such-command"]).status.success());
    assert!(!tod(&["eval", "--no-such-flag"]).status.success());
    assert!(!tod(&[]).status.success());
}

#[test]
fn errors_are_one_line_and_name_the_cause() {
    let dir = std::env::temp_dir().join(format!("tod-cli-{}", std::process::id()));
    let missing = dir.join("no-such-dataset");
    let out = tod(&[
        "eval",
        "--dataset",
        missing.to_str().unwrap(),
        "--predictions",
        dir.to_str().unwrap(),
        "--out",
        dir.join("report").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.starts_with("tod: error: "), "{err}");
    assert!(err.contains("no-such-dataset"), "{err}");
}
