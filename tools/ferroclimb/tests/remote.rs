//! A robot and its operator station as two process sets on one machine, joined only by zenoh
//! over TCP on loopback: the station pauses and resumes the robot through its own host's
//! services, its silence holds the robot, and only its reset, once it is back, releases it.

mod common;

use std::{
    process::{Command, Stdio},
    time::{Duration, Instant},
};

/// Every wait's bound: a loaded machine may be slow; it is never this slow.
const LIMIT: Duration = Duration::from_secs(15);

use common::*;
use ferroclimb::ipc::{
    OperatorCommand, Reset, Status, Telemetry, Text, TopicSet,
    messages::{mode, operator, telemetry},
    node::{open_node, publisher, subscriber},
    topics::{OPERATOR, RESET, STATUS, TELEMETRY},
};

fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn a_station_on_another_host_pauses_the_robot_its_silence_holds_it_and_its_reset_releases_it() {
    // A slow path (after a hold the reference has run on; this test is about the link), a
    // run long enough for every step on a loaded machine, and the backend's watchdog out of
    // the way of a stall of the whole VM (as in the station-log test below): the hold this
    // test waits for must be the link's.
    let r = remote_robot(
        "remote",
        None,
        &[
            ("v_d: 1.5, omega_d: 1.0", "v_d: 0.05, omega_d: 0.05"),
            ("duration: 60.0", "duration: 30.0"),
            ("station_timeout_ms: 500", "station_timeout_ms: 300"),
            ("watchdog: Millis(50)", "watchdog: Millis(1000)"),
        ],
    );
    let (endpoint, credentials) = (r.endpoint.clone(), r.credentials.clone());
    let base = format!("test/{}/remote", std::process::id());
    let robot = format!("{base}/new");
    let local = format!("test/{}/station", std::process::id());
    let launch = r.launch(&[], &base);
    // The robot's link listens once the launch has started it; until then the station cannot
    // connect and says so.
    let mut first = eventually("the station connects", LIMIT, || {
        station(&[], &endpoint, &credentials, &robot, &local)
    });

    // The station's host: the mirror, and the operator's commands into it.
    let node = open_node("remote-test").unwrap();
    let here = TopicSet::new(&local);
    let tele = subscriber::<Telemetry>(&node, &here, &TELEMETRY).unwrap();
    let op = publisher::<OperatorCommand>(&node, &here, &OPERATOR).unwrap();
    let command = |action| OperatorCommand {
        seq: 0,
        stamp_ns: unix_ns(),
        action,
        reserved: 0,
        by: Text::new("remote test"),
    };
    // Sent again every 500 ms until the telemetry shows it: on a loaded machine a command can
    // reach the robot after its freshness window and be refused (the link counts it), and a
    // pause or resume given twice is the same pause or resume.
    let paused = |want: bool| {
        let mut last = Instant::now() - Duration::from_secs(1);
        eventually(if want { "paused" } else { "resumed" }, LIMIT, || {
            if last.elapsed() > Duration::from_millis(500) {
                last = Instant::now();
                op.send_copy(command(if want { operator::PAUSE } else { operator::RESUME }))
                    .unwrap();
            }
            let mut seen = None;
            while let Ok(Some(t)) = tele.receive() {
                seen = Some(t.flags & telemetry::PAUSED != 0);
            }
            (seen == Some(want)).then_some(())
        })
    };
    paused(true);
    paused(false);

    // The robot's host: its processes' statuses.
    let there = TopicSet::new(&robot);
    let status = subscriber::<Status>(&node, &there, &STATUS).unwrap();
    let mut latest = std::collections::BTreeMap::<String, Status>::new();
    let ctrl_mode = |latest: &mut std::collections::BTreeMap<String, Status>| {
        while let Ok(Some(s)) = status.receive() {
            latest.insert(s.process.as_str().to_string(), *s);
        }
        latest.get("ctrl").map(|s| (s.mode, s.fault.as_str().to_string()))
    };
    first.kill().unwrap(); // SIGKILL: the station vanishes without a word
    first.wait().unwrap();
    let (_, cause) = eventually("the robot holds", LIMIT, || {
        ctrl_mode(&mut latest).filter(|(m, _)| *m == mode::SAFE_HOLD)
    });
    assert!(
        cause.contains("process `link` holds the robot: link: no heartbeat from the operator station"),
        "{cause}"
    );

    // Back, the station resets through its own host; the controller runs again.
    let mut second = station(&[], &endpoint, &credentials, &robot, &local).expect("the station is back");
    let reset = publisher::<Reset>(&node, &here, &RESET).unwrap();
    let mut last_reset = Instant::now() - Duration::from_secs(1);
    eventually("the station's reset releases the robot", LIMIT, || {
        if last_reset.elapsed() > Duration::from_millis(500) {
            last_reset = Instant::now();
            reset
                .send_copy(Reset {
                    seq: 0,
                    stamp_ns: unix_ns(),
                    by: Text::new("remote test"),
                })
                .unwrap();
        }
        ctrl_mode(&mut latest).filter(|(m, _)| *m == mode::RUNNING)
    });

    // The run ends on its own; its notes say what the link did.
    let done = launch.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&done.stdout);
    assert!(said.contains("the zenoh link forwarded heartbeat"), "{said}");
    // The pause and the resume, and any sent again before the telemetry showed them.
    let operator = said
        .split("admitted from the station: operator ")
        .nth(1)
        .and_then(|rest| rest.split(',').next())
        .and_then(|n| n.trim().parse::<u64>().ok());
    assert!(operator.is_some_and(|n| n >= 2), "{said}");
    assert!(said.contains(", reset "), "{said}");
    assert!(said.contains("the zenoh link held the robot 1 time(s)"), "{said}");
    let _ = second.kill();
    let _ = second.wait();
}

/// The `seq` column of a log's topic.
fn seqs(log: &std::path::Path, topic: &str) -> Vec<u64> {
    let o = ferroclimb(&["log", "csv", log.to_str().unwrap(), topic]);
    let text = ok(&o);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "seq").unwrap();
    lines.map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect()
}

/// The ranges of state numbers a log says its logger lost (`loss` channel: `lost` states
/// before state `before`).
fn robot_state_gaps(log: &std::path::Path) -> Vec<std::ops::Range<u64>> {
    let o = ferroclimb(&["log", "csv", log.to_str().unwrap(), "loss"]);
    // A log that lost nothing has no `loss` channel messages, and says so.
    if !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("no messages on topic `loss`") {
        return Vec::new();
    }
    let text = ok(&o);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().map_or(Vec::new(), |h| h.split(',').collect());
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(before), Some(lost), Some(topic)) = (col("before"), col("lost"), col("topic")) else {
        return Vec::new();
    };
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[topic] == "\"state\"")
        .map(|f| {
            let (b, n): (u64, u64) = (f[before].parse().unwrap(), f[lost].parse().unwrap());
            b.saturating_sub(n)..b
        })
        .collect()
}

#[test]
fn a_station_log_holds_every_state_the_link_forwarded_after_it_joined() {
    // The watchdog is not this test's subject: at 50 ms a stall of the whole VM (100 ms seen
    // in an idle run, 2026-12-23, with no preemption) tripped it and failed the launch.
    let edits = [
        ("duration: 60.0", "duration: 8.0"),
        ("watchdog: Millis(50)", "watchdog: Millis(1000)"),
    ];
    let r = remote_robot("remote-log", None, &edits);
    let (out, endpoint, credentials) = (&r.out, r.endpoint.clone(), r.credentials.clone());
    let base = format!("test/{}/remote-log", std::process::id());
    let robot = format!("{base}/new");
    let local = format!("test/{}/remote-log-station", std::process::id());
    let launch = r.launch(&[], &base);
    let mut mirror = eventually("the station connects", LIMIT, || {
        station(&[], &endpoint, &credentials, &robot, &local)
    });
    let station_log = out.join("station.mcap");
    let mut logger = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args([
            "log",
            "record",
            "--prefix",
            &local,
            "--state-every",
            "10",
            "--idle-ms",
            "3000",
            "--scene",
            "scenes/remote_platform.ron",
            "--out",
        ])
        .arg(&station_log)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut said = std::io::BufReader::new(logger.stdout.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut said, &mut first).unwrap();
    assert!(first.starts_with("recording"), "{first}");
    let done = launch.wait_with_output().unwrap();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let mut summary = String::new();
    std::io::Read::read_to_string(&mut said, &mut summary).unwrap();
    assert!(logger.wait().unwrap().success());
    let _ = mirror.kill();
    let _ = mirror.wait();
    // The station's logger lost nothing of states, statuses or commands. Heartbeats cross the
    // network with `CongestionControl::Drop` (nothing on the robot waits for the network), and
    // a starved link drops them by design; the log counts such a drop per process on its `loss`
    // channel. A loaded CI run (2026-12-25) lost 17 of each process's heartbeats within 1.8 s
    // while every state arrived (docs/remote.md). The states are checked one by one below.
    let lost = summary
        .lines()
        .find_map(|l| l.strip_prefix("lost "))
        .unwrap_or_default();
    assert!(
        lost == "nothing" || lost.split(", ").all(|t| t.starts_with("heartbeat ")),
        "{summary}"
    );
    // Every 10th tick, none missing from the first the station logged to its last, each one
    // the robot's own.
    let remote = seqs(&station_log, "state");
    let here = seqs(&out.join("out").join("new.mcap"), "state");
    assert!(remote.len() > 100, "{} states", remote.len());
    assert!(remote.windows(2).all(|w| w[1] == w[0] + 10), "{remote:?}");
    let here: std::collections::BTreeSet<u64> = here.into_iter().collect();
    // The robot's own logger may lose states on a loaded machine (a wall-clock log counts
    // them and says where, on its `loss` channel: 422 in one CI run). A station state missing
    // from the robot's log must lie in such a counted gap; any other is not the robot's.
    let gaps = robot_state_gaps(&out.join("out").join("new.mcap"));
    let unexplained: Vec<&u64> = remote
        .iter()
        .filter(|k| !here.contains(k) && !gaps.iter().any(|g| g.contains(*k)))
        .collect();
    assert!(
        unexplained.is_empty(),
        "not in the robot's log nor in its counted losses: {unexplained:?}"
    );
    assert!(
        remote.iter().filter(|k| here.contains(k)).count() * 2 > remote.len(),
        "most of the station's states are in the robot's own log"
    );
    // The robot's last forwarded state is in the station's log.
    let last_forwarded = here.iter().rev().find(|k| *k % 10 == 0).unwrap();
    assert_eq!(remote.last(), Some(last_forwarded));
    // Given the robot's scene, the station's log shows the robot in 3-D too.
    let info = ok(&ferroclimb(&["log", "info", station_log.to_str().unwrap()]));
    for topic in ["/tf ", "/tf_static ", "/scene ", "/pose ", "/reference "] {
        assert!(info.contains(topic), "{topic}: {info}");
    }
}
