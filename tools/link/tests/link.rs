//! The robot's link and a station's mirror, each in its own thread, over TCP on loopback:
//! what crosses, what is refused, and the hold when the station falls silent.

use std::{
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    thread::JoinHandle,
    time::{Duration, Instant},
};

use ferroclimb_ipc::{
    OperatorCommand, Reset, RobotState, Status, Text, TopicSet,
    messages::{mode, operator},
    node::{open_node, publisher, subscriber},
    topics::{OPERATOR, RESET, STATE, STATUS},
    wire,
};
use ferroclimb_link::{
    LinkReport, keys,
    robot::{self, RobotLink},
    station::{self, Station},
};
use ferroclimb_scene::schema::{LinkAuth, ZenohLink};
use zenoh::Wait;

// The workspace tests' own scratch folder, shared rather than copied.
#[path = "../../../tests/common/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Writes a credentials file `name` into `dir`, readable by its owner only.
fn secret(dir: &Path, name: &str, text: &str) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    p
}

struct Robot {
    /// The test's credentials files, removed when the test passes.
    secrets: Scratch,
    topics: TopicSet,
    endpoint: String,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<LinkReport>>,
}

impl Robot {
    fn start(label: &str, station_timeout_ms: u64) -> Self {
        let topics = TopicSet::unique(label);
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let secrets =
            Scratch::new(std::env::temp_dir().join(format!("ferroclimb-link-test-{label}-{}", std::process::id())));
        std::fs::create_dir_all(&secrets).unwrap();
        let users = secret(&secrets, "users", "station:right-password\nother:x\n");
        let link = RobotLink {
            spec: ZenohLink {
                listen: vec![endpoint.clone()],
                connect: vec![],
                station_timeout_ms,
                freshness_ms: 1000,
                state_every: 1,
                telemetry_every: 1,
                auth: Some(LinkAuth::UserPassword { users: String::new() }),
            },
            users: Some(users),
            process: "link".into(),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (t, s) = (topics.clone(), stop.clone());
        let thread = std::thread::spawn(move || robot::run(&t, &link, &s, || tx.send(()).unwrap()).unwrap());
        rx.recv_timeout(Duration::from_secs(20))
            .expect("the robot link came up");
        Self {
            secrets,
            topics,
            endpoint,
            stop,
            thread: Some(thread),
        }
    }

    /// A credentials file for a station of this test.
    fn secret(&self, name: &str, text: &str) -> PathBuf {
        secret(&self.secrets, name, text)
    }

    fn stop(mut self) -> LinkReport {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.take().unwrap().join().unwrap()
    }
}

fn station(robot: &Robot, credentials: Option<PathBuf>, local: &TopicSet) -> Station {
    Station {
        connect: vec![robot.endpoint.clone()],
        credentials,
        prefix: Some(robot.topics.prefix().to_string()),
        local_prefix: Some(local.prefix().to_string()),
        name: "station".into(),
    }
}

/// Starts a station's mirror in a thread; returns its stop flag and thread once it is up.
fn start_station(s: Station) -> (Arc<AtomicBool>, JoinHandle<LinkReport>) {
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let flag = stop.clone();
    let thread = std::thread::spawn(move || station::run(&s, &flag, |_, _| tx.send(()).unwrap()).unwrap());
    rx.recv_timeout(Duration::from_secs(20)).expect("the station came up");
    (stop, thread)
}

/// Polls `f` every 5 ms for up to `limit`.
fn within<T>(limit: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

#[test]
fn states_reach_the_mirror_and_commands_reach_the_robot_once() {
    let robot = Robot::start("cross", 500);
    let local = TopicSet::unique("cross-station");
    let creds = robot.secret("creds", "station:right-password\n");
    let (stop, thread) = start_station(station(&robot, Some(creds), &local));
    let node = open_node("link-test-cross").unwrap();
    // The robot's host: a backend's states, the controller's operator input.
    let state_out = publisher::<RobotState>(&node, &robot.topics, &STATE).unwrap();
    let operator_in = subscriber::<OperatorCommand>(&node, &robot.topics, &OPERATOR).unwrap();
    // The station's host: the mirror's states, the console's operator output.
    let state_mirror = subscriber::<RobotState>(&node, &local, &STATE).unwrap();
    let operator_out = publisher::<OperatorCommand>(&node, &local, &OPERATOR).unwrap();
    let mut k = 0;
    let got = within(Duration::from_secs(10), || {
        k += 1;
        let mut s = RobotState::zeroed(k, k * 1_000_000);
        s.pose = [1.0, f64::from_bits(0x7ff8_dead_beef_0001), -0.5];
        state_out.send_copy(s).unwrap();
        state_mirror.receive().ok().flatten().map(|s| *s)
    })
    .expect("a state crossed to the station");
    assert_eq!(
        got.pose[1].to_bits(),
        0x7ff8_dead_beef_0001,
        "bit for bit, NaN payload included"
    );
    let command = OperatorCommand {
        seq: 0,
        stamp_ns: keys::unix_ns(),
        action: operator::PAUSE,
        reserved: 0,
        by: Text::new("console"),
    };
    let mut sent = 0;
    let arrived = within(Duration::from_secs(10), || {
        if sent == 0 {
            operator_out.send_copy(command).unwrap();
            sent += 1;
        }
        operator_in.receive().ok().flatten().map(|c| *c)
    })
    .expect("the pause reached the robot");
    assert_eq!(arrived.action, operator::PAUSE);
    assert_eq!(arrived.by.as_str(), "console");
    std::thread::sleep(Duration::from_millis(200));
    assert!(operator_in.receive().unwrap().is_none(), "applied once");
    stop.store(true, Ordering::SeqCst);
    let station_report = thread.join().unwrap();
    assert!(station_report.forwarded["state"] >= 1);
    let report = robot.stop();
    assert_eq!(report.admitted["operator"], 1);
    assert_eq!(report.refused, 0, "{:?}", report.refusals);
}

#[test]
fn a_station_with_a_wrong_or_no_password_is_refused_and_publishes_nothing() {
    let robot = Robot::start("auth", 500);
    let node = open_node("link-test-auth").unwrap();
    let operator_in = subscriber::<OperatorCommand>(&node, &robot.topics, &OPERATOR).unwrap();
    let local = TopicSet::unique("auth-station");
    let wrong = robot.secret("wrong", "station:wrong-password\n");
    for creds in [Some(wrong), None] {
        let stop = AtomicBool::new(false);
        let e = station::run(&station(&robot, creds, &local), &stop, |_, _| {
            panic!("must not come up")
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("refused this station's credentials"), "{e}");
        assert!(e.contains(&robot.endpoint), "{e}");
    }
    // A raw zenoh peer without the password cannot even open a session to publish with.
    let config = zenoh::Config::from_json5(&format!(
        r#"{{mode:"peer",connect:{{endpoints:["{}"],timeout_ms:1000,exit_on_failure:true}},scouting:{{multicast:{{enabled:false}},gossip:{{enabled:false}}}}}}"#,
        robot.endpoint
    ))
    .unwrap();
    assert!(zenoh::open(config).wait().is_err());
    std::thread::sleep(Duration::from_millis(100));
    assert!(operator_in.receive().unwrap().is_none());
    assert!(robot.stop().admitted.is_empty());
}

/// A peer with the password but sending what a station must not: another build's layout, no
/// session, a stale stamp, a replayed sequence number. None of it is applied.
#[test]
fn malformed_stale_and_replayed_commands_are_refused() {
    let robot = Robot::start("refuse", 500);
    let node = open_node("link-test-refuse").unwrap();
    let reset_in = subscriber::<Reset>(&node, &robot.topics, &RESET).unwrap();
    let config = zenoh::Config::from_json5(&format!(
        r#"{{mode:"peer",connect:{{endpoints:["{}"],timeout_ms:3000,exit_on_failure:true}},scouting:{{multicast:{{enabled:false}},gossip:{{enabled:false}}}},transport:{{auth:{{usrpwd:{{user:"station",password:"right-password"}}}}}}}}"#,
        robot.endpoint
    ))
    .unwrap();
    let peer = zenoh::open(config).wait().unwrap();
    let key = keys::key(robot.topics.prefix(), &RESET);
    let publisher = peer.declare_publisher(key).wait().unwrap();
    let reset = |seq, stamp_ns| Reset {
        seq,
        stamp_ns,
        by: Text::new("peer"),
    };
    let put = |r: Reset, att: String| {
        publisher
            .put(wire::to_bytes(&r).to_vec())
            .attachment(att.into_bytes())
            .wait()
            .unwrap()
    };
    // Wait for the routes to exist: a fresh reset must come through first.
    let session = 0xabcd;
    let att = || keys::station_attachment::<Reset>(session);
    let mut seq = 0;
    within(Duration::from_secs(10), || {
        seq += 1;
        put(reset(seq, keys::unix_ns()), att());
        reset_in.receive().ok().flatten().map(|_| ())
    })
    .expect("a good reset came through");
    std::thread::sleep(Duration::from_millis(100));
    while reset_in.receive().unwrap().is_some() {}
    let now = keys::unix_ns();
    put(
        reset(seq + 1, now),
        "ferroclimb::Reset;v0;144;station=000000000000abcd".into(),
    );
    put(reset(seq + 2, now), wire::tag::<Reset>());
    put(reset(seq + 3, now - 5_000_000_000), att());
    put(reset(seq, now), att());
    let bytes = wire::to_bytes(&reset(seq + 4, now))[..100].to_vec();
    publisher.put(bytes).attachment(att().into_bytes()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(400));
    assert!(reset_in.receive().unwrap().is_none(), "nothing was applied");
    let report = robot.stop();
    assert_eq!(report.refused, 5, "{:?}", report.refusals);
    let all = report.refusals.join("\n");
    for expected in [
        "v0",
        "no station session",
        "the window is",
        "a duplicate or a late command",
        "100 bytes",
    ] {
        assert!(all.contains(expected), "{expected}: {all}");
    }
}

/// The newest status of the link process on the robot's host.
fn link_status(
    sub: &iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, Status, ()>,
    last: &mut Option<Status>,
) {
    while let Ok(Some(s)) = sub.receive() {
        if s.process.as_str() == "link" {
            *last = Some(*s);
        }
    }
}

#[test]
fn a_silent_station_holds_the_robot_until_it_is_back_and_resets() {
    let robot = Robot::start("silence", 300);
    let node = open_node("link-test-silence").unwrap();
    let status = subscriber::<Status>(&node, &robot.topics, &STATUS).unwrap();
    let local = TopicSet::unique("silence-station");
    let creds = robot.secret("creds", "station:right-password\n");
    let mut last = None;
    // No station yet: the watch is not armed, the link runs.
    std::thread::sleep(Duration::from_millis(500));
    link_status(&status, &mut last);
    assert_eq!(last.map(|s| s.mode), Some(mode::RUNNING));
    let (stop, thread) = start_station(station(&robot, Some(creds.clone()), &local));
    std::thread::sleep(Duration::from_millis(600));
    link_status(&status, &mut last);
    assert_eq!(
        last.map(|s| s.mode),
        Some(mode::RUNNING),
        "a live station holds nothing"
    );
    // The station goes silent.
    stop.store(true, Ordering::SeqCst);
    thread.join().unwrap();
    let gone = Instant::now();
    let held = within(Duration::from_secs(5), || {
        link_status(&status, &mut last);
        last.filter(|s| s.mode == mode::SAFE_HOLD)
    })
    .expect("the link held the robot");
    let after = gone.elapsed();
    // What docs/remote.md quotes: the hold's delay after the station's last word.
    eprintln!(
        "held {} ms after the station stopped: {}",
        after.as_millis(),
        held.fault.as_str()
    );
    // Never before the limit: the silence the link measured (from the last heartbeat it
    // received) is at least the limit. The test's own clock starts after the station's thread
    // ended, up to a heartbeat period after its last word, and later still on a loaded machine,
    // so it only bounds the hold from above (the wait of 5 s).
    let silence: u64 = held
        .fault
        .as_str()
        .split("for ")
        .nth(1)
        .and_then(|rest| rest.split(" ms").next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no silence in `{}`", held.fault.as_str()));
    assert!(silence >= 300, "held after {silence} ms of silence, before the limit");
    assert!(
        held.fault.as_str().contains("no heartbeat from the operator station"),
        "{}",
        held.fault.as_str()
    );
    assert!(held.fault.as_str().contains("limit 300 ms"));
    // A reset while the station is away does not release it.
    let reset_out = publisher::<Reset>(&node, &robot.topics, &RESET).unwrap();
    let reset = || Reset {
        seq: 0,
        stamp_ns: keys::unix_ns(),
        by: Text::new("robot host"),
    };
    reset_out.send_copy(reset()).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    link_status(&status, &mut last);
    assert_eq!(last.map(|s| s.mode), Some(mode::SAFE_HOLD));
    // The station is back: still held until a reset.
    let (stop, thread) = start_station(station(&robot, Some(creds), &local));
    std::thread::sleep(Duration::from_millis(500));
    link_status(&status, &mut last);
    assert_eq!(
        last.map(|s| s.mode),
        Some(mode::SAFE_HOLD),
        "reconnecting alone releases nothing"
    );
    // The station's operator resets (through the mirror), and the link lets go.
    let station_reset = publisher::<Reset>(&node, &local, &RESET).unwrap();
    let released = within(Duration::from_secs(10), || {
        let _ = station_reset.send_copy(reset());
        std::thread::sleep(Duration::from_millis(50));
        link_status(&status, &mut last);
        last.filter(|s| s.mode == mode::RUNNING)
    });
    assert!(released.is_some(), "the station's reset released the hold");
    stop.store(true, Ordering::SeqCst);
    thread.join().unwrap();
    let report = robot.stop();
    assert_eq!(report.holds, 1);
    assert!(report.admitted["reset"] >= 1);
}

/// A second link on a taken port, and a station that finds no deployment, say so.
#[test]
fn a_taken_port_and_a_silent_peer_are_clear_errors() {
    let robot = Robot::start("taken", 500);
    let link = RobotLink {
        spec: ZenohLink {
            listen: vec![robot.endpoint.clone()],
            connect: vec![],
            station_timeout_ms: 500,
            freshness_ms: 1000,
            state_every: 1,
            telemetry_every: 1,
            auth: None,
        },
        users: None,
        process: "link2".into(),
    };
    let stop = AtomicBool::new(false);
    let e = robot::run(&TopicSet::unique("taken2"), &link, &stop, || panic!("must not come up"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!("zenoh: cannot listen on {}", robot.endpoint)),
        "{e}"
    );
    robot.stop();
    // A zenoh peer that is no robot: the station, told no prefix, finds no deployment.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let config = zenoh::Config::from_json5(&format!(
        r#"{{mode:"peer",listen:{{endpoints:["{endpoint}"]}},scouting:{{multicast:{{enabled:false}}}}}}"#
    ))
    .unwrap();
    let _peer = zenoh::open(config).wait().unwrap();
    let s = Station {
        connect: vec![endpoint],
        credentials: None,
        prefix: None,
        local_prefix: None,
        name: "station".into(),
    };
    let e = station::run(&s, &stop, |_, _| panic!("must not come up"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("the robot forwarded no heartbeat within 5 s"), "{e}");
}
