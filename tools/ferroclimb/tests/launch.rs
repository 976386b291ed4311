//! `ferroclimb launch`: a simulator and a controller process per run, joined by iceoryx2 in
//! lockstep, give the same bytes as the single-process `ferroclimb run`.

use std::{
    path::Path,
    process::{Child, Command},
};

mod common;

use common::{Scratch, ferroclimb, first_command, pids_of, root, temp, within};

/// `process ROLE` of run `new` of the paper platform scene under `prefix`.
fn process_args<'a>(role: &'a str, prefix: &'a str, timeout_ms: &'a str) -> Vec<&'a str> {
    let scene = "scenes/paper_platform.ron";
    vec![
        "process",
        role,
        scene,
        "--run",
        "new",
        "--prefix",
        prefix,
        "--timeout-ms",
        timeout_ms,
    ]
}

fn same_outputs(scene: &str) {
    let (single, multi) = (temp(&format!("{scene}-run")), temp(&format!("{scene}-launch")));
    let r = ferroclimb(&["run", &format!("scenes/{scene}.ron"), "--out", single.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let l = ferroclimb(&[
        "launch",
        &format!("scenes/{scene}.ron"),
        "--out",
        multi.to_str().unwrap(),
    ]);
    assert!(l.status.success(), "{}", String::from_utf8_lossy(&l.stderr));
    let (rs, ls) = (String::from_utf8_lossy(&r.stdout), String::from_utf8_lossy(&l.stdout));
    let same_dir = ls.replace(multi.to_str().unwrap(), single.to_str().unwrap());
    assert!(rs == same_dir, "the printed summary differs:\n{rs}\n---\n{ls}");
    let mut files: Vec<_> = std::fs::read_dir(&single)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    files.sort();
    assert!(files.len() >= 5);
    for f in &files {
        let (a, b) = (
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(multi.join(f)).unwrap(),
        );
        assert!(
            a == b,
            "{scene}: {} differs between run and launch",
            f.to_string_lossy()
        );
    }
    assert!(
        !multi.join(".runs").exists(),
        "the launcher cleans its hand-over folder"
    );
}

#[test]
fn paper_platform_as_processes_gives_the_same_bytes() {
    same_outputs("paper_platform");
}

#[test]
fn paper_arm_as_processes_gives_the_same_bytes() {
    same_outputs("paper_arm");
}

#[test]
fn the_tank_hull_as_processes_gives_the_same_bytes() {
    same_outputs("tank_hull");
}

#[test]
fn the_rapier_arm_on_the_wall_as_processes_gives_the_same_bytes() {
    // The simulator process builds the arm as multibody links for an arm run, as `run` does.
    same_outputs("wall_arm");
}

#[test]
fn a_simulator_without_a_controller_enters_its_safe_state_and_says_why() {
    let prefix = format!("test/{}/lonely-sim", std::process::id());
    let o = ferroclimb(&process_args("sim", &prefix, "300"));
    assert_eq!(o.status.code(), Some(3), "exit code of a faulted run");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(
            "sim process of run `new`: fault at t = 0.000 s (tick 0): no `command` message for tick 0 within 300 ms"
        ),
        "{stderr}"
    );
}

#[test]
fn a_controller_without_a_simulator_faults_on_stale_state() {
    let (prefix, out) = (format!("test/{}/lonely-ctrl", std::process::id()), temp("lonely-ctrl"));
    let mut args = process_args("ctrl", &prefix, "300");
    args.extend(["--out", out.to_str().unwrap()]);
    let o = ferroclimb(&args);
    assert_eq!(o.status.code(), Some(3));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("no `state` message for tick 0 within 300 ms"),
        "{stderr}"
    );
    assert!(out.join(".runs/new.trace").exists(), "the trace is still written");
}

#[test]
fn a_controller_fault_stops_the_deployment_and_is_reported() {
    let dir = temp("fault");
    std::fs::create_dir_all(&dir).unwrap();
    let copy = |from: &Path, to: &Path| {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    };
    copy(&root().join("scenes/parts"), &dir.join("parts"));
    let text = std::fs::read_to_string(root().join("scenes/paper_platform.ron")).unwrap();
    let scene = dir.join("fault.ron");
    std::fs::write(
        &scene,
        text.replace("backend: Model()", "backend: Model(inject: [NonFinitePose(at: 0.2)])"),
    )
    .unwrap();
    let out = dir.join("out");
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("error: controller `new`: fault at t = 0.200 s (tick 200): pose x reading is NaN"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("new.csv")).unwrap().lines().count(),
        1 + 200
    );
}

/// Run `new` of the paper platform as its three processes, started by hand as `launch` would
/// (logger first); returns once the log holds `bytes`: the output folder, logger, controller
/// and simulator.
fn logged_run(label: &str, bytes: u64) -> (Scratch, Child, Child, Child) {
    use std::io::BufRead;
    let (prefix, out) = (format!("test/{}/{label}", std::process::id()), temp(label));
    std::fs::create_dir_all(&out).unwrap();
    let spawn = |role: &str, piped: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_ferroclimb"));
        c.current_dir(root()).args(process_args(role, &prefix, "5000"));
        c.args(["--out", out.to_str().unwrap()]);
        if piped {
            c.stdout(std::process::Stdio::piped());
        }
        c.spawn().unwrap()
    };
    let mut log = spawn("log", true);
    let mut line = String::new();
    std::io::BufReader::new(log.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
    let (ctrl, sim) = (spawn("ctrl", false), spawn("sim", false));
    let start = std::time::Instant::now();
    while std::fs::metadata(out.join("new.mcap")).map_or(0, |m| m.len()) < bytes {
        assert!(start.elapsed().as_secs() < 30, "the logger wrote nothing");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    (out, log, ctrl, sim)
}

#[test]
fn a_killed_logger_leaves_a_readable_log_and_the_run_goes_on() {
    // Kill it once a few chunks are on disk (a full log is about 6 MB), well before the end.
    let (out, mut log, mut ctrl, mut sim) = logged_run("kill-log", 256 * 1024);
    log.kill().unwrap(); // SIGKILL
    log.wait().unwrap();
    assert!(
        ctrl.wait().unwrap().success(),
        "the controller finishes without the logger"
    );
    assert!(
        sim.wait().unwrap().success(),
        "the simulator finishes without the logger"
    );
    let info = ferroclimb(&["log", "info", out.join("new.mcap").to_str().unwrap()]);
    assert!(info.status.success(), "{}", String::from_utf8_lossy(&info.stderr));
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("cut short") && text.contains("state"), "{text}");
}

#[test]
fn a_logger_that_falls_behind_holds_the_lockstep_and_its_log_loses_nothing() {
    // Once the log has begun, stop the logger for 400 ms, far longer than the lockstep needs
    // to fill the subscribers' buffers (256 ticks), then let it go on.
    let (out, mut log, mut ctrl, mut sim) = logged_run("slow-log", 64 * 1024);
    let signal = |name: &str| {
        let ok = Command::new("kill")
            .args([&format!("-{name}"), &log.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill -{name}");
    };
    signal("STOP");
    std::thread::sleep(std::time::Duration::from_millis(400));
    signal("CONT");
    assert!(ctrl.wait().unwrap().success());
    assert!(sim.wait().unwrap().success());
    assert!(log.wait().unwrap().success());
    // Every tick of every per-tick topic is in the log, in order.
    for topic in ["state", "command", "telemetry"] {
        let seqs: Vec<u64> = rows(&out.join("new.mcap"), topic)
            .iter()
            .map(|r| r["seq"].parse().unwrap())
            .collect();
        assert_eq!(seqs.len(), 10_000, "{topic}: {} of 10000 recorded", seqs.len());
        assert!(seqs.iter().enumerate().all(|(k, s)| *s == k as u64), "{topic}: a gap");
    }
    // One time base: every channel's log time goes forward, heartbeats included (two
    // processes beat every 100 ticks: 20 Hz of the run's time).
    let info = ferroclimb(&["log", "info", out.join("new.mcap").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success() && !text.contains("backwards"), "{text}");
    // No gap in any publisher's numbers either (state, command, every status and heartbeat).
    assert!(!text.contains("lost"), "{text}");
    let beats = text.lines().find(|l| l.trim_start().starts_with("heartbeat")).unwrap();
    let hz: f64 = beats.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!((19.0..21.0).contains(&hz), "{beats}");
}

#[test]
fn topic_echo_prints_a_live_topic() {
    let prefix = format!("test/{}/echo", std::process::id());
    let mut sim = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args(process_args("sim", &prefix, "3000"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // The simulator published state 0 and waits for its command: echo sees it.
    let o = ferroclimb(&[
        "topic",
        "echo",
        "state",
        "--prefix",
        &prefix,
        "--count",
        "1",
        "--idle-ms",
        "5000",
    ]);
    let _ = sim.kill();
    let _ = sim.wait();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        text.contains("\"seq\":0") && text.contains("\"pose\":[1.0,1.0,1.0471975511965976]"),
        "{text}"
    );
    let bad = ferroclimb(&["topic", "echo", "odometry", "--prefix", &prefix, "--idle-ms", "10"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains(
        "no such topic; expected state, command, status, heartbeat, reset, telemetry, operator or weld_truth"
    ));
}

#[test]
fn sigterm_stops_the_launcher_and_all_its_processes() {
    let out = temp("sigterm");
    let launcher = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args(["launch", "scenes/paper_arm.ron", "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the first run is under way (its log grows), then ask the launcher to stop.
    let start = std::time::Instant::now();
    while std::fs::metadata(out.join("cnn.mcap")).map_or(0, |m| m.len()) < 64 * 1024 {
        assert!(start.elapsed().as_secs() < 30, "the first run did not start");
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let pid = launcher.id().to_string();
    assert!(Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let o = launcher.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("error: interrupted: stopped processes `log`, `ctrl`, `sim` of run `cnn`"),
        "{stderr}"
    );
    // No process of that deployment is left (their command lines carry the launcher's pid).
    let left = Command::new("pgrep")
        .args(["-f", &format!("paper_arm/cnn/{pid}")])
        .output()
        .unwrap();
    assert!(
        left.stdout.is_empty(),
        "left over: {}",
        String::from_utf8_lossy(&left.stdout)
    );
}

#[test]
fn log_tools_say_what_is_wrong_with_their_input() {
    let dir = temp("bad-log");
    std::fs::create_dir_all(&dir).unwrap();
    let not_mcap = dir.join("notes.mcap");
    std::fs::write(&not_mcap, "not an mcap file").unwrap();
    let o = ferroclimb(&["log", "info", not_mcap.to_str().unwrap()]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.starts_with(&format!("error: {}: ", not_mcap.display())),
        "{stderr}"
    );
    let o = ferroclimb(&["log", "csv", "no/such.mcap", "state"]);
    assert!(
        String::from_utf8_lossy(&o.stderr).starts_with("error: no/such.mcap: "),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = ferroclimb(&[
        "process",
        "pilot",
        "scenes/paper_platform.ron",
        "--run",
        "new",
        "--prefix",
        "x",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown role `pilot`; expected sim, ctrl, log or link"));
}

/// A process of `scene`'s run `new` under `prefix`, with its name; the logger's stdout piped.
fn start(scene: &str, role: &str, name: &str, prefix: &str, out: &Path) -> std::process::Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ferroclimb"));
    c.current_dir(root())
        .args([
            "process", role, scene, "--run", "new", "--prefix", prefix, "--name", name,
        ])
        .args(["--out", out.to_str().unwrap()])
        .stderr(std::process::Stdio::piped());
    if role == "log" {
        c.stdout(std::process::Stdio::piped());
    }
    c.spawn().unwrap()
}

fn wait_ready(log: &mut std::process::Child) {
    use std::io::BufRead;
    let mut line = String::new();
    std::io::BufReader::new(log.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "ready");
}

/// The rows of one topic of a log, as maps from column to value.
fn rows(log: &Path, topic: &str) -> Vec<std::collections::BTreeMap<String, String>> {
    let o = ferroclimb(&["log", "csv", log.to_str().unwrap(), topic]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(|v| v.trim_matches('"').to_string()))
                .collect()
        })
        .collect()
}

fn wheels_turn(row: &std::collections::BTreeMap<String, String>) -> bool {
    (0..6).any(|i| row[&format!("wheel_speed[{i}]")].parse::<f64>().unwrap() != 0.0)
}

#[test]
fn a_killed_controller_trips_the_watchdog_and_a_restarted_one_drives_only_after_a_reset() {
    let (prefix, out) = (format!("test/{}/kill-ctrl", std::process::id()), temp("kill-ctrl"));
    std::fs::create_dir_all(out.join("parts")).unwrap();
    for e in std::fs::read_dir(root().join("scenes/parts")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), out.join("parts").join(e.file_name())).unwrap();
    }
    // A slow path: while the robot holds, the reference runs on, and after the paper's 1.5 m/s
    // the restarted controller can meet eq. 7's singularity; this test is about the link.
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_wallclock.ron")).unwrap();
    let slow = text.replace("v_d: 1.5, omega_d: 1.0", "v_d: 0.05, omega_d: 0.05");
    assert_ne!(slow, text);
    let scene_path = out.join("slow.ron");
    std::fs::write(&scene_path, slow).unwrap();
    let scene = scene_path.to_str().unwrap();
    let mut log = start(scene, "log", "log", &prefix, &out);
    wait_ready(&mut log);
    let mut ctrl = start(scene, "ctrl", "ctrl", &prefix, &out);
    let sim = start(scene, "sim", "sim", &prefix, &out);
    // Running for a while once it commands (not a fixed pause from its start: a loaded machine
    // may take that long to start it).
    first_command(&prefix);
    std::thread::sleep(std::time::Duration::from_millis(800));
    ctrl.kill().unwrap(); // SIGKILL: no goodbye, its ports stay registered
    ctrl.wait().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(400));
    // A new controller takes the dead one's single-publisher command topic.
    let again = start(scene, "ctrl", "ctrl2", &prefix, &out);
    std::thread::sleep(std::time::Duration::from_millis(400));
    let r = ferroclimb(&["reset", "--prefix", &prefix]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(said.contains("  sim          running"), "{said}");
    let sim_out = sim.wait_with_output().unwrap();
    assert!(
        sim_out.status.success(),
        "the backend ends out of its safe state: {}",
        String::from_utf8_lossy(&sim_out.stderr)
    );
    let again_out = again.wait_with_output().unwrap();
    assert!(
        again_out.status.success(),
        "{}",
        String::from_utf8_lossy(&again_out.stderr)
    );
    assert!(log.wait().unwrap().success());

    let mcap = out.join("new.mcap");
    let sim_status: Vec<_> = rows(&mcap, "status")
        .into_iter()
        .filter(|r| r["process"] == "sim")
        .collect();
    let modes: Vec<&str> = sim_status.iter().map(|r| r["mode"].as_str()).collect();
    assert_eq!(
        modes,
        ["0", "1", "0"],
        "running, safe hold, running again: {sim_status:?}"
    );
    assert!(
        sim_status[1]["fault"]
            .starts_with("watchdog: no fresh command for 50 ticks (last applied: the command of tick "),
        "{sim_status:?}"
    );
    let fault_tick: u64 = sim_status[1]["fault_tick"].parse().unwrap();
    let reset_tick = sim_status[2]["stamp_ns"].parse::<u64>().unwrap() / 1_000_000;
    assert!(
        fault_tick > 500 && reset_tick > fault_tick + 300,
        "{fault_tick} {reset_tick}"
    );
    assert!(
        ferroclimb(&["log", "csv", mcap.to_str().unwrap(), "reset"])
            .stdout
            .len()
            > 10,
        "the reset is logged"
    );
    // While the fault stood and until a command of a later tick came, the wheels stood still
    // and the backend applied no command at all (`applied` -1), whatever the restarted
    // controller sent: it commands the wheels until the backend's hold reaches it on the
    // status topic, then freezes — how soon depends on how fast it started.
    let state = rows(&mcap, "state");
    let seq = |r: &std::collections::BTreeMap<String, String>| r["seq"].parse::<u64>().unwrap();
    let held: Vec<_> = state
        .iter()
        .filter(|r| seq(r) > fault_tick + 1 && seq(r) <= reset_tick + 1)
        .collect();
    assert!(held.len() > 300 && held.iter().all(|r| !wheels_turn(r)));
    assert!(
        held.iter().all(|r| r["applied"] == "-1"),
        "a command was applied while the fault stood"
    );
    assert!(state.iter().filter(|r| seq(r) > reset_tick + 1).any(wheels_turn));
    // After the reset only commands of later ticks are applied.
    assert!(
        state
            .iter()
            .filter(|r| seq(r) > reset_tick + 1 && r["applied"] != "-1")
            .all(|r| r["applied"].parse::<u64>().unwrap() > reset_tick.saturating_sub(1)),
        "a command made before the reset was applied after it"
    );
}

#[test]
fn a_killed_simulator_stops_the_controller_and_a_restarted_pair_runs_on_its_topics() {
    let (prefix, out) = (format!("test/{}/kill-sim", std::process::id()), temp("kill-sim"));
    std::fs::create_dir_all(&out).unwrap();
    let args = |role: &'static str| {
        let mut a: Vec<String> = process_args(role, &prefix, "1000")
            .into_iter()
            .map(String::from)
            .collect();
        a.extend(["--out".into(), out.to_str().unwrap().into()]);
        a
    };
    let spawn = |role: &'static str| {
        Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
            .current_dir(root())
            .args(args(role))
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let ctrl = spawn("ctrl");
    let mut sim = spawn("sim");
    std::thread::sleep(std::time::Duration::from_millis(300));
    sim.kill().unwrap();
    sim.wait().unwrap();
    let o = ctrl.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(3), "the controller faults");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("no `state` message for tick ") && stderr.contains(" within 1000 ms"),
        "{stderr}"
    );
    // Both single-publisher topics are still registered to the dead processes; new processes
    // clean them up and run the whole scene on the same names.
    let (ctrl, sim) = (spawn("ctrl"), spawn("sim"));
    let (c, s) = (ctrl.wait_with_output().unwrap(), sim.wait_with_output().unwrap());
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
}

#[test]
fn a_deployment_section_names_the_processes_and_may_leave_out_the_logger() {
    let dir = temp("deployment");
    std::fs::create_dir_all(dir.join("parts")).unwrap();
    for e in std::fs::read_dir(root().join("scenes/parts")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join("parts").join(e.file_name())).unwrap();
    }
    let text = std::fs::read_to_string(root().join("scenes/paper_platform.ron")).unwrap();
    let deployment = "deployment: Deployment(processes: [Process(name: \"plant\", plugins: [Backend]), \
                      Process(name: \"brain\", plugins: [Controller], env: {\"RUST_LOG\": \"info\"})]),";
    let edited = text.replace(
        "output: \"out/paper_platform\"),",
        &format!("output: \"out/paper_platform\"),\n    {deployment}"),
    );
    let scene = dir.join("named.ron");
    std::fs::write(&scene, edited).unwrap();
    let out = dir.join("out");
    let o = ferroclimb(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The controller process ran with its own RUST_LOG and its name; the others log nothing.
    assert!(stderr.contains("started process=brain role=\"ctrl\""), "{stderr}");
    assert!(!stderr.contains("process=plant"), "{stderr}");
    assert!(out.join("new.csv").exists() && out.join("traditional.csv").exists());
    assert!(!out.join("new.mcap").exists(), "no logger, no log");
}

#[test]
fn top_shows_processes_rates_and_the_fault_of_a_deployment() {
    let scene = "scenes/paper_platform_wallclock.ron";
    let (prefix, out) = (format!("test/{}/top", std::process::id()), temp("top"));
    std::fs::create_dir_all(&out).unwrap();
    let mut ctrl = start(scene, "ctrl", "ctrl", &prefix, &out);
    let mut sim = start(scene, "sim", "sim", &prefix, &out);
    std::thread::sleep(std::time::Duration::from_millis(500));
    let top = |window: &str| {
        let o = ferroclimb(&["top", "--prefix", &prefix, "--window-ms", window]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let text = top("600");
    let line = |name: &str| {
        text.lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("no `{name}` in\n{text}"))
            .to_string()
    };
    assert!(text.starts_with(&format!("deployment {prefix} (sampled 0.6")), "{text}");
    assert!(
        line("sim ").contains("running") && line("ctrl ").contains("running"),
        "{text}"
    );
    // The backend ticks at 1 kHz on the wall clock.
    let rate: f64 = line("state ").split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!((500.0..1500.0).contains(&rate), "{text}");
    // Both processes report their tick timing: work per tick, and misses out of ticks timed.
    for process in ["sim:", "ctrl:"] {
        let row = line(process);
        let ticks: u64 = row.split_whitespace().last().unwrap().parse().unwrap();
        assert!(ticks > 0, "{text}");
    }
    ctrl.kill().unwrap();
    ctrl.wait().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    let text = top("300");
    let sim_line = text.lines().find(|l| l.trim_start().starts_with("sim ")).unwrap();
    assert!(
        sim_line.contains("safe hold") && sim_line.contains("watchdog: no fresh command for 50 ticks"),
        "{text}"
    );
    sim.kill().unwrap();
    sim.wait().unwrap();
}

#[test]
fn a_reset_with_no_deployment_listening_says_so() {
    let prefix = format!("test/{}/nobody", std::process::id());
    let o = ferroclimb(&["reset", "--prefix", &prefix]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(&format!(
            "error: no process listens on ferroclimb/{prefix}/reset; is the deployment running?"
        )),
        "{stderr}"
    );
}

#[test]
fn a_launch_refuses_a_prefix_whose_service_another_process_holds() {
    use ferroclimb::ipc::{TopicSet, messages::ActuatorCommand, node, topics::COMMAND};
    // A stray process took the one publisher of run `new`'s command topic before the launch.
    let base = format!("test/{}/squat", std::process::id());
    let topics = TopicSet::new(format!("{base}/new"));
    let squatter = node::open_node("ferroclimb-test-squatter").unwrap();
    let _held = node::publisher::<ActuatorCommand>(&squatter, &topics, &COMMAND).unwrap();
    let out = temp("squat");
    let o = ferroclimb(&[
        "launch",
        "scenes/paper_platform.ron",
        "--prefix",
        &base,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(&format!(
            "error: run `new`: service `ferroclimb/{base}/new/command` is already held by another process before the deployment started"
        )),
        "{stderr}"
    );
    // Nothing was started: no output of the run.
    assert!(!out.join("new.csv").exists());
}

#[test]
fn a_launch_starts_beside_a_topic_echo_started_first_and_the_echo_hears_it() {
    // An operator watches the state topic before the robot comes up: the listener holds the
    // service, takes no publisher, and the deployment starts beside it.
    let base = format!("test/{}/listen-first", std::process::id());
    let echo = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args(["topic", "echo", "state", "--prefix", &format!("{base}/new")])
        .args(["--count", "1", "--idle-ms", "60000"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    within(20, "the echo holds the state service", || {
        let held = ferroclimb::ipc::node::services_under(&format!("{base}/new")).unwrap();
        (!held.is_empty()).then_some(())
    });
    let out = temp("listen-first");
    let o = ferroclimb(&[
        "launch",
        "scenes/paper_platform.ron",
        "--prefix",
        &base,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let heard = echo.wait_with_output().unwrap();
    assert!(heard.status.success(), "{}", String::from_utf8_lossy(&heard.stderr));
    assert!(
        String::from_utf8_lossy(&heard.stdout).contains("\"seq\":"),
        "{}",
        String::from_utf8_lossy(&heard.stdout)
    );
}

/// The wall-clock scene with `from` replaced by `to`, 1 s long, written into `out`.
fn wall_clock_scene(out: &Path, from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(root().join("scenes/paper_platform_wallclock.ron")).unwrap();
    let edited = text.replace("duration: 4.0", "duration: 1.0").replacen(from, to, 1);
    assert!(edited.contains(to), "the edit `{from}` applies");
    // The robot is included relative to the scene: keep the scene beside its parts.
    let path = root().join("scenes").join(format!(
        ".{}-{}.ron",
        out.file_name().unwrap().to_string_lossy(),
        std::process::id()
    ));
    std::fs::write(&path, edited).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn a_refused_real_time_setting_is_reported_or_fails_its_process_by_name() {
    // Best effort (the default): the run goes on and its output says what was not applied.
    let out = temp("rt-report");
    let scene = wall_clock_scene(
        &out,
        "Process(name: \"sim\", plugins: [Backend])",
        "Process(name: \"sim\", plugins: [Backend], realtime: Realtime(cpus: [999]))",
    );
    let o = ferroclimb(&["launch", &scene, "--out", out.to_str().unwrap()]);
    let _ = std::fs::remove_file(&scene);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{said}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        said.contains("note: run `new`: process `sim` runs without CPU affinity [999] refused: no CPU 999"),
        "{said}"
    );
    // Every process's tick timing is in timing.json: the work per tick of both, and how late
    // the wall-clock backend published its states.
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("timing.json")).unwrap()).unwrap();
    for (process, what) in [("sim", "exec"), ("sim", "late"), ("ctrl", "exec")] {
        let t = &timing["new"][process][what];
        assert!(t["ticks"].as_u64().unwrap() > 100, "{process} {what}: {timing}");
        assert!(
            t["p50_us"].as_f64().unwrap() <= t["max_us"].as_f64().unwrap(),
            "{timing}"
        );
    }
    // metrics.json has no timing in it; on the wall clock it says what the log recorded and
    // lost: every one of the run's 1000 states is one or the other.
    let metrics = std::fs::read_to_string(out.join("metrics.json")).unwrap();
    assert!(!metrics.contains("p99_us"));
    let metrics: serde_json::Value = serde_json::from_str(&metrics).unwrap();
    let log = &metrics["log"]["new"];
    let (recorded, lost) = (&log["recorded"], &log["lost"]);
    assert!(lost.is_object(), "{log}");
    assert_eq!(
        recorded["state"].as_u64().unwrap() + lost["state"].as_u64().unwrap_or(0),
        1000,
        "{log}"
    );
    assert!(recorded["command"].as_u64().unwrap() > 0, "{log}");
    // `refused: Fail`: the process stops with the setting named, and the launch fails.
    let out = temp("rt-fail");
    let scene = wall_clock_scene(
        &out,
        "Process(name: \"sim\", plugins: [Backend])",
        "Process(name: \"sim\", plugins: [Backend], realtime: Realtime(cpus: [999], refused: Fail))",
    );
    let o = ferroclimb(&["launch", &scene, "--out", out.to_str().unwrap()]);
    let _ = std::fs::remove_file(&scene);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("sim process of run `new`: real-time setting CPU affinity [999] refused: no CPU 999"),
        "{err}"
    );
}

/// A wall-clock controller and backend of run `new` with `watchdog`, started as processes
/// under a prefix of their own, 100 ms after the first command (a loaded machine may take
/// longer than any fixed pause to start them): its folder, the scene, controller, backend.
fn commanding_pair(label: &str, watchdog: &str) -> (Scratch, String, std::process::Child, std::process::Child) {
    let out = temp(label);
    let scene = wall_clock_scene(&out, "watchdog_ticks: 50", watchdog);
    let prefix = format!("test/{}/{label}", std::process::id());
    let ctrl = start(&scene, "ctrl", "ctrl", &prefix, &out);
    let sim = start(&scene, "sim", "sim", &prefix, &out);
    first_command(&prefix);
    std::thread::sleep(std::time::Duration::from_millis(100));
    (out, scene, ctrl, sim)
}

#[test]
fn a_watchdog_set_in_time_trips_on_wall_time_without_a_fresh_command() {
    let (out, scene, mut ctrl, sim) = commanding_pair("wd-time", "watchdog: Millis(30)");
    ctrl.kill().unwrap();
    ctrl.wait().unwrap();
    let sim_out = sim.wait_with_output().unwrap();
    let _ = std::fs::remove_file(&scene);
    let err = String::from_utf8_lossy(&sim_out.stderr);
    // The backend held the robot, and said for how long it had waited, in ms and in ticks:
    // two 1 ms periods before the 30 ms would pass (the tick that writes the safe state and
    // the state that reports it), so at least 28 ms; more when a loaded machine wakes the
    // backend late (40 ms seen).
    let fault = std::fs::read_to_string(out.join(".runs/new.sim.fault")).unwrap_or_default();
    assert!(
        fault.contains("watchdog: no fresh command for ") && fault.contains(" ms ("),
        "fault `{fault}`; stderr: {err}"
    );
    let waited: u64 = fault
        .split("for ")
        .nth(1)
        .and_then(|r| r.split(" ms").next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!((28..200).contains(&waited), "{fault}");
}

#[test]
fn a_stall_of_the_whole_machine_is_not_blamed_on_the_controller() {
    // The controller stops, then a few ms later (a state unanswered) the backend too, both for
    // 300 ms, as when the hypervisor takes the machine away. The backend leaves its own stall
    // out of the silence its 100 ms watchdog measures, so the run goes on once both are back.
    // (Before, the backend woke, found no command and held the robot: "no fresh command for
    // 304 ms".) A silence of the controller alone still trips it: the test above.
    let (out, scene, mut ctrl, sim) = commanding_pair("wd-stall", "watchdog: Millis(100)");
    let signal = |pid: u32, sig: libc::c_int| {
        // SAFETY: a signal to a child of this test, which has not been reaped.
        assert_eq!(unsafe { libc::kill(pid as libc::pid_t, sig) }, 0);
    };
    signal(ctrl.id(), libc::SIGSTOP);
    std::thread::sleep(std::time::Duration::from_millis(5));
    signal(sim.id(), libc::SIGSTOP);
    std::thread::sleep(std::time::Duration::from_millis(300));
    signal(ctrl.id(), libc::SIGCONT);
    signal(sim.id(), libc::SIGCONT);
    let sim_out = sim.wait_with_output().unwrap();
    let _ = ctrl.wait();
    let _ = std::fs::remove_file(&scene);
    let fault = std::fs::read_to_string(out.join(".runs/new.sim.fault")).unwrap_or_default();
    assert!(
        fault.is_empty() && sim_out.status.success(),
        "fault `{fault}`; stderr: {}",
        String::from_utf8_lossy(&sim_out.stderr)
    );
}

#[test]
fn a_controller_that_dies_is_restarted_and_drives_again_after_a_reset() {
    let out = temp("restart");
    let scene = wall_clock_scene(
        &out,
        "Process(name: \"ctrl\", plugins: [Controller], env: {\"RUST_LOG\": \"warn\"})",
        "Process(name: \"ctrl\", plugins: [Controller], env: {\"RUST_LOG\": \"warn\"}, restart: OnFailure(max: 2, backoff_ms: 100))",
    );
    // Long enough to kill, restart and reset within it on a loaded machine.
    let text = std::fs::read_to_string(&scene)
        .unwrap()
        .replace("duration: 1.0", "duration: 8.0");
    std::fs::write(&scene, text).unwrap();
    let base = format!("test/{}/restart", std::process::id());
    let launcher = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args(["launch", &scene, "--prefix", &base, "--out", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let ctrl = format!("process ctrl {scene} --run new --prefix {base}/new");
    let first = within(20, "the controller starts", || pids_of(&ctrl).pop());
    // Killed while it drives, not while the deployment starts (a loaded machine may take
    // longer than any fixed pause to start it; a kill then restarts it before the run begins).
    first_command(&format!("{base}/new"));
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert!(Command::new("kill").args(["-KILL", &first]).status().unwrap().success());
    let second = within(20, "the controller is restarted", || {
        pids_of(&ctrl).into_iter().find(|p| *p != first)
    });
    // The backend held the robot meanwhile (its watchdog); it drives again only after a reset.
    std::thread::sleep(std::time::Duration::from_millis(300));
    within(10, "a reset is heard", || {
        ferroclimb(&["reset", "--prefix", &format!("{base}/new")])
            .status
            .success()
            .then_some(())
    });
    let o = launcher.wait_with_output().unwrap();
    let _ = std::fs::remove_file(&scene);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("note: run `new`: process `ctrl` was restarted 1 time (after signal: 9 (SIGKILL) at "),
        "{said}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        pids_of(&second).is_empty() || pids_of(&ctrl).is_empty(),
        "no controller is left"
    );
    // The log has the reset; the held robot's commands were still, and the restarted
    // controller's last commands, after the reset, turn the wheels again.
    let log = out.join("new.mcap");
    assert!(!rows(&log, "reset").is_empty(), "the reset is in the log");
    let statuses = rows(&log, "status");
    let holds = statuses
        .iter()
        .filter(|r| r["process"] == "sim" && r["mode"] == "1")
        .count();
    assert!(holds > 0, "the backend held the robot: {statuses:?}\n{said}");
    let commands = rows(&log, "command");
    let last = &commands[commands.len().saturating_sub(50)..];
    assert!(
        !last.is_empty() && last.iter().all(wheels_turn),
        "the wheels turn at the end"
    );
}

#[test]
fn chaos_kills_a_process_and_reports_the_hold_the_restart_and_what_was_left() {
    let out = temp("chaos");
    let scene = wall_clock_scene(
        &out,
        "Process(name: \"ctrl\", plugins: [Controller], env: {\"RUST_LOG\": \"warn\"})",
        "Process(name: \"ctrl\", plugins: [Controller], env: {\"RUST_LOG\": \"warn\"}, restart: OnFailure(max: 2, backoff_ms: 100))",
    );
    // Seed 5's first victim is the controller (the victims and times are the seed's).
    let o = ferroclimb(&[
        "chaos",
        &scene,
        "--kills",
        "1",
        "--seed",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    let _ = std::fs::remove_file(&scene);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{said}\n{}", String::from_utf8_lossy(&o.stderr));
    let row = said
        .lines()
        .find(|l| l.starts_with("| 0 |"))
        .expect("a row for the kill");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    // | # | killed | at s | safe after ms | held by | stale | restarted | reconnected | left | exit |
    assert_eq!(cells[2], "ctrl", "{row}");
    let safe_ms: f64 = cells[4].parse().expect("the backend held the robot");
    assert!(safe_ms > 0.0 && cells[5].starts_with("sim: watchdog"), "{row}");
    assert_eq!(
        (cells[6], cells[7], cells[8], cells[9]),
        ("0", "yes", "yes", "0"),
        "{row}"
    );
    // The summary counts that kill against the backend's watchdog (its scene's 50 ticks).
    assert!(
        said.contains("; backend `sim`, its watchdog 50 ms)")
            && said.contains(
                "kills held by the backend's watchdog: 1, of them within the watchdog and two periods (52 ms): "
            ),
        "{said}"
    );
}

#[test]
fn soak_and_chaos_refuse_a_lockstep_scene_and_say_why() {
    for args in [
        vec!["soak", "scenes/paper_platform.ron", "--minutes", "0.01"],
        vec!["chaos", "scenes/paper_platform.ron", "--kills", "1"],
    ] {
        let o = ferroclimb(&args);
        assert!(!o.status.success());
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains(
                "scenes/paper_platform.ron: its deployment runs in lockstep; soak and chaos run a wall-clock deployment (deployment: Deployment(clock: WallClock))"
            ),
            "{stderr}"
        );
    }
}

/// `bench-ipc` is a benchmark (its numbers go in the docs, not here); this checks that it runs
/// its ping-pongs and the framework's processes, and reads the controller's share back.
#[test]
fn bench_ipc_runs_every_round_trip_and_reads_the_controllers_work() {
    let o = ferroclimb(&["bench-ipc", "--rounds", "300", "--runs", "2"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    for line in [
        "raw iceoryx2 ping-pong, polling:",
        "Unix socket ping-pong, blocking:",
        "  run 1: raw ",
        "  run 2: raw ",
        "framework tick sim ↔ ctrl (`new`):",
        "raw iceoryx2, every run:",
        "(median of 2 runs;",
        "the controller's work per tick",
        "iceoryx2 zero-copy, polling:",
        "Unix socket / iceoryx2",
    ] {
        assert!(stdout.contains(line), "`{line}` missing from:\n{stdout}");
    }
    // Twice 10 000 ticks of the scene's run, each a round trip the simulator timed, and the
    // raw ping-pong three times: before, between and after.
    assert!(stdout.contains("(20000 round trips)"), "{stdout}");
    assert!(stdout.contains("(900 round trips)"), "{stdout}");
    let none = ferroclimb(&["bench-ipc", "--rounds", "300", "--runs", "0"]);
    assert!(!none.status.success());
    assert!(
        String::from_utf8_lossy(&none.stderr).contains("--runs must be at least 1"),
        "{}",
        String::from_utf8_lossy(&none.stderr)
    );
}
