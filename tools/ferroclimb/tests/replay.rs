//! `ferroclimb replay`: a log's states fed to the scene's controller give the logged commands
//! bit for bit, for a lockstep and for a wall-clock deployment; a changed scene says which
//! channels differ and from which tick; bad logs are refused with what is wrong.

mod common;

use std::path::Path;

use common::{Scratch, ferroclimb, ok, root, temp};

/// `scenes/<file>` with `from` → `to`, written beside it (its parts are relative), launched
/// into a fresh folder.
fn launched(file: &str, from: &str, to: &str, label: &str) -> Scratch {
    let text = std::fs::read_to_string(root().join("scenes").join(file)).unwrap();
    assert!(text.contains(from), "{file} has no `{from}`");
    let scene = root().join(format!("scenes/.{label}-{}.ron", std::process::id()));
    std::fs::write(&scene, text.replacen(from, to, 1)).unwrap();
    let out = temp(label);
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let _ = std::fs::remove_file(&scene);
    ok(&o);
    out
}

fn replay(log: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["replay", log.to_str().unwrap()];
    args.extend_from_slice(extra);
    ferroclimb(&args)
}

#[test]
fn a_lockstep_log_replays_bit_for_bit_and_a_changed_gain_shows_where_it_differs() {
    let out = launched(
        "paper_platform.ron",
        "duration: 10.0",
        "duration: 2.0",
        "replay-lockstep",
    );
    for run in ["new", "traditional"] {
        let said = ok(&replay(&out.join(format!("{run}.mcap")), &[]));
        assert!(
            said.contains("2000 logged commands, 2000 replayed") && said.contains("bit-identical"),
            "{said}"
        );
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay-new/replay.json")).unwrap()).unwrap();
    assert_eq!(report["bit_identical"], true);

    // The same log through other gains: the driven wheels differ from the first tick.
    let scene = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    let changed = out.join("changed.ron");
    std::fs::write(&changed, scene.replacen("k1: 1.0,", "k1: 1.5,", 1)).unwrap();
    let said = ok(&replay(
        &out.join("new.mcap"),
        &[
            "--scene",
            changed.to_str().unwrap(),
            "--out",
            out.join("changed").to_str().unwrap(),
        ],
    ));
    assert!(!said.contains("bit-identical"), "{said}");
    assert!(said.contains("| wheel_speed[2] | 0 | "), "{said}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("changed/replay.json")).unwrap()).unwrap();
    let ch = report["channels"].as_array().unwrap();
    let wheel = |i: usize| ch.iter().find(|c| c["name"] == format!("wheel_speed[{i}]")).unwrap();
    assert!(wheel(2)["rms"].as_f64().unwrap() > 0.0);
    // The passive pairs get no speed command either way.
    assert_eq!(wheel(0)["first_tick"], serde_json::Value::Null);
    let csv = std::fs::read_to_string(out.join("changed/commands.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2000);
}

#[test]
fn a_wall_clock_log_replays_bit_for_bit_with_its_own_ticks() {
    let out = launched(
        "paper_platform_wallclock.ron",
        "duration: 4.0",
        "duration: 1.0",
        "replay-wall",
    );
    let said = ok(&replay(&out.join("new.mcap"), &[]));
    // On a loaded machine the controller skips ticks: as many commands as it made, each the
    // logged one.
    assert!(said.contains("bit-identical"), "{said}");
}

#[test]
fn bad_logs_and_wrong_runs_are_refused_with_what_is_wrong() {
    let out = launched("paper_platform.ron", "duration: 10.0", "duration: 0.5", "replay-bad");
    let log = out.join("new.mcap");
    let err = |o: std::process::Output| {
        assert!(!o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = err(replay(&log, &["--run", "nope"]));
    assert!(
        e.contains("run `nope` is not a run of scene `paper_platform` (its runs: new, traditional)"),
        "{e}"
    );
    let bytes = std::fs::read(&log).unwrap();
    let cut = out.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let e = err(replay(&cut, &["--run", "new"]));
    assert!(e.contains("the log is truncated"), "{e}");
    let text = out.join("text.mcap");
    std::fs::write(&text, "not a log").unwrap();
    let e = err(replay(&text, &["--run", "new"]));
    assert!(e.contains("not an MCAP file"), "{e}");
    // A scene that is not the log's: another run's log through `new` is no longer identical.
    let said = ok(&replay(
        &out.join("traditional.mcap"),
        &["--run", "new", "--out", out.join("other").to_str().unwrap()],
    ));
    assert!(!said.contains("bit-identical"), "{said}");
}
