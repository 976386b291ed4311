//! `ferroclimb replay`: a log's states fed to the scene's controller give the logged commands
//! bit for bit, for a lockstep and for a wall-clock deployment; a changed scene says which
//! channels differ and from which tick; bad logs are refused with what is wrong.

mod common;

use std::path::Path;

use common::{ferroclimb, launched, ok, root, temp};

fn replay(log: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["replay", log.to_str().unwrap()];
    args.extend_from_slice(extra);
    ferroclimb(&args)
}

#[test]
fn a_log_split_into_files_reads_and_replays_as_one() {
    let out = launched(
        "paper_platform.ron",
        "duration: 10.0, seed: 0, output: \"out/paper_platform\"),",
        "duration: 2.0, seed: 0, output: \"out/paper_platform\"),\n    deployment: Deployment(log: Log(split_every_s: 1)),",
        "replay-split",
    );
    // 2 s of run in files of 1 s: the first and one more, each a whole MCAP file.
    assert!(out.join("new.1.mcap").is_file());
    assert!(!out.join("new.2.mcap").exists());
    let said = ok(&ferroclimb(&["log", "info", out.join("new.1.mcap").to_str().unwrap()]));
    assert!(said.contains("state          1000 messages"), "{said}");
    assert!(!said.contains("cut short"), "{said}");
    // Named by its first file, the log is the whole run.
    let said = ok(&ferroclimb(&["log", "info", out.join("new.mcap").to_str().unwrap()]));
    assert!(said.contains("and 1 more files (the log was split)"), "{said}");
    assert!(said.contains("state          2000 messages"), "{said}");
    let csv = ok(&ferroclimb(&[
        "log",
        "csv",
        out.join("new.mcap").to_str().unwrap(),
        "command",
    ]));
    assert_eq!(csv.lines().count(), 1 + 2000);
    let said = ok(&replay(&out.join("new.mcap"), &[]));
    assert!(
        said.contains("2000 logged commands, 2000 replayed") && said.contains("bit-identical"),
        "{said}"
    );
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
    // The metrics of both, the log's own scene and the changed one on the same inputs, and
    // their plots side by side.
    let metrics = report["metrics"].as_array().unwrap();
    let runs: Vec<&str> = metrics.iter().map(|m| m["run"].as_str().unwrap()).collect();
    assert_eq!(runs, ["new_logged", "new_replayed"]);
    let hf = |i: usize| metrics[i]["metrics"]["hf_rms_above_50hz"]["v"].as_f64().unwrap();
    assert_ne!(hf(0), hf(1), "the changed gain changes the commands' chattering");
    for f in [
        "new_logged.csv",
        "new_replayed.csv",
        "metrics.json",
        "fig9_velocity_errors.png",
    ] {
        assert!(out.join("changed").join(f).exists(), "{f}");
    }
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
    // A log of another scene, and a scene with another control period, are refused by what
    // does not match (the log says what made it in its metadata).
    let e = err(replay(&log, &["--scene", "scenes/paper_platform_wallclock.ron"]));
    assert!(
        e.contains("the log is of scene `paper_platform`") && e.contains("is scene `paper_platform_wallclock`"),
        "{e}"
    );
    let scene = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    let other_dt = out.join("other_dt.ron");
    std::fs::write(&other_dt, scene.replacen("dt: 0.001", "dt: 0.0005", 1)).unwrap();
    let e = err(replay(&log, &["--scene", other_dt.to_str().unwrap()]));
    assert!(
        e.contains("the log's control period is 0.001 s") && e.contains("is 0.0005 s"),
        "{e}"
    );
    let e = err(replay(
        &log,
        &["--from-tick", "10", "--scene", "scenes/paper_platform_wallclock.ron"],
    ));
    assert!(e.contains("the log is of scene `paper_platform`"), "{e}");
}

/// A wall-clock run that the operator pauses, resumes, stops and resets: the replay feeds each
/// where the controller's own telemetry and status say it took effect, and its commands are
/// the logged ones bit for bit, the safe state's and those after the reset included.
#[test]
fn operator_commands_and_a_reset_are_fed_where_they_took_effect() {
    use ferroclimb::ipc::{
        OperatorCommand, Text, TopicSet,
        messages::operator,
        node::{open_node, publisher},
        topics::OPERATOR,
    };
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_wallclock.ron")).unwrap();
    // A slow path (after the hold the reference has stood; this test is about the replay) and a
    // watchdog that rides out a loaded machine.
    let edited = text
        .replacen("duration: 4.0", "duration: 6.0", 1)
        .replacen("v_d: 1.5, omega_d: 1.0", "v_d: 0.05, omega_d: 0.05", 1)
        .replacen("watchdog_ticks: 50", "watchdog: Millis(500)", 1);
    let scene = root().join(format!("scenes/.replay-ops-{}.ron", std::process::id()));
    std::fs::write(&scene, edited).unwrap();
    let out = temp("replay-ops");
    let base = format!("test/{}/replay-ops", std::process::id());
    let prefix = format!("{base}/new");
    let mut launch = std::process::Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args([
            "launch",
            scene.to_str().unwrap(),
            "--prefix",
            &base,
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Nothing may open the run's services before the launcher has checked that nobody holds
    // them: wait until its processes have made them (bounded), then until the run commands
    // (`topic echo` gives up after 20 s).
    let started = std::time::Instant::now();
    while ferroclimb::ipc::node::services_under(&prefix).unwrap().is_empty() {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(20),
            "the run did not start"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let first = ferroclimb(&[
        "topic",
        "echo",
        "command",
        "--prefix",
        &prefix,
        "--count",
        "1",
        "--idle-ms",
        "20000",
    ]);
    assert!(!first.stdout.is_empty(), "{}", String::from_utf8_lossy(&first.stderr));
    let node = open_node("replay-ops-test").unwrap();
    let op = publisher::<OperatorCommand>(&node, &TopicSet::new(&prefix), &OPERATOR).unwrap();
    let send = |action| {
        op.send_copy(OperatorCommand {
            seq: 0,
            stamp_ns: 0,
            action,
            reserved: 0,
            by: Text::new("replay test"),
        })
        .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(500));
    };
    send(operator::PAUSE);
    send(operator::RESUME);
    send(operator::STOP);
    ok(&ferroclimb(&["reset", "--prefix", &prefix]));
    let _ = launch.wait();
    let _ = std::fs::remove_file(&scene);
    let said = ok(&replay(&out.join("new.mcap"), &[]));
    eprintln!("{said}");
    assert!(said.contains("bit-identical"), "{said}");
    for event in [
        "pause at tick",
        "resume at tick",
        "fault `stopped by the operator (replay test)` at tick",
        "reset at tick",
    ] {
        assert!(said.contains(event), "{event}: {said}");
    }
}

fn json_of(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_log_resimulated_from_a_tick_is_the_log_and_a_changed_gain_departs_from_there() {
    let out = launched(
        "paper_platform.ron",
        "duration: 10.0",
        "duration: 2.0",
        "resim-lockstep",
    );
    let log = out.join("new.mcap");
    // The log's own scene from tick 700, closed loop: the log again, bit for bit.
    let said = ok(&replay(&log, &["--from-tick", "700"]));
    assert!(said.contains("reproduces the log from there, bit for bit"), "{said}");
    let report = json_of(&out.join("resim-new-700/resim.json"));
    assert_eq!(report["log_reproduced"], true);
    assert_eq!(report["restored"]["path_ticks"], 700);
    // The run's outputs cover the window from tick 700 to the end.
    let csv = std::fs::read_to_string(out.join("resim-new-700/new_logged.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 1300);

    // Another gain from the same state: the same log up to tick 700, its own commands after.
    let scene = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    let changed = out.join("changed.ron");
    std::fs::write(&changed, scene.replacen("k1: 1.0,", "k1: 1.5,", 1)).unwrap();
    let said = ok(&replay(
        &log,
        &[
            "--from-tick",
            "700",
            "--scene",
            changed.to_str().unwrap(),
            "--out",
            out.join("changed").to_str().unwrap(),
        ],
    ));
    assert!(said.contains("reproduces the log from there"), "{said}");
    let report = json_of(&out.join("changed/resim.json"));
    let change = report["changed_against_log"].as_array().unwrap();
    let v = change.iter().find(|c| c["name"] == "v").unwrap();
    assert_eq!(v["first_tick"], 700, "{v}");
    assert!(v["rms"].as_f64().unwrap() > 0.0);
    let runs: Vec<&str> = report["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["run"].as_str().unwrap())
        .collect();
    assert_eq!(runs, ["new_logged", "new_changed"]);
    assert!(out.join("changed/new_changed.csv").exists() && out.join("changed/fig7_tracking_errors.png").exists());

    // A tick the log does not hold, by its range.
    let o = replay(&log, &["--from-tick", "99999"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no state of tick 99999 in the log (its states: 0..=1999)"),
        "{err}"
    );
}

#[test]
fn a_physics_log_is_not_resimulated_from_a_tick_and_says_why() {
    let out = launched("wall_arm.ron", "duration: 10.0", "duration: 0.3", "resim-rapier");
    let o = replay(&out.join("cnn.mcap"), &["--from-tick", "100"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("runs on the Rapier backend") && err.contains("lacks the bodies' velocities and contacts"),
        "{err}"
    );
    // On the model backend, an arm run: its CNN's weights at the tick are not in the log.
    let out = launched("paper_arm.ron", "duration: 10.0", "duration: 0.3", "resim-arm");
    let o = replay(&out.join("smc.mcap"), &["--from-tick", "100"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("run `smc` is not a platform run (its controller is `Arm`)") && err.contains("CNN weights"),
        "{err}"
    );
}
