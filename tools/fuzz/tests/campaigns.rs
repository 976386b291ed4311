//! The short campaigns CI runs: every target, a few thousand seeded inputs each, no panic, no
//! hang (the watchdog ends the process), every refusal clear. The long ones (10⁶ inputs per
//! target) are in docs/fuzzing.md with the command that ran them.

use std::{path::PathBuf, time::Duration};

use ferroclimb_fuzz::{campaign, targets};

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn short(name: &str, inputs: u64) {
    let mut target = targets::by_name(name, &root(), &std::env::temp_dir()).unwrap();
    let r = campaign::campaign(
        target.as_mut(),
        inputs,
        1,
        Duration::from_secs(20),
        std::env::temp_dir(),
    );
    assert_eq!(r.inputs, inputs);
    assert!(
        r.refused > 0 && r.accepted > 0,
        "{name}: the mutator reaches both outcomes: {r:?}"
    );
    let findings: Vec<String> = r
        .panics
        .iter()
        .chain(&r.unclear)
        .map(|f| {
            format!(
                "{} on {:?}",
                f.what,
                String::from_utf8_lossy(&f.input[..f.input.len().min(200)])
            )
        })
        .collect();
    assert!(
        r.clean(),
        "{name}: {} panics, {} unclear refusals:\n{}",
        r.panic_count,
        r.unclear_count,
        findings.join("\n")
    );
}

#[test]
fn scene_text() {
    short("scene", 3000);
}

#[test]
fn included_parts() {
    short("include-robot", 1500);
    short("include-drives", 1500);
}

#[test]
fn modbus_answers() {
    short("modbus", 3000);
}

#[test]
fn console_bodies() {
    short("console", 3000);
    short("console-weld", 1000);
}

#[test]
fn foxglove_messages() {
    short("foxglove", 3000);
}

#[test]
fn mcap_logs() {
    short("mcap", 2000);
}
