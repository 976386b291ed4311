//! `ferroclimb bench-link`: a state's latency from the robot's shared memory to the station's,
//! through the zenoh link (robot link and station mirror, TCP on loopback, user/password
//! checked), against a raw zenoh put → subscriber callback of the same 288 bytes between two
//! sessions of the same configuration, measured in one run at 1 kHz.

use std::{
    sync::{
        Arc, Mutex,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant},
};

use ferroclimb::ipc::{
    RobotState, TopicSet,
    node::{notifier, open_node, publisher, subscriber},
    topics::STATE,
    wire,
};
use ferroclimb_link::{
    robot::{self, RobotLink},
    session::{self, Endpoints},
    station::{self, Station},
};
use zenoh::Wait;

fn free_endpoint() -> Result<String, String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    Ok(format!(
        "tcp/127.0.0.1:{}",
        l.local_addr().map_err(|e| e.to_string())?.port()
    ))
}

fn stats(mut ns: Vec<u64>) -> (String, f64) {
    if ns.is_empty() {
        return ("no samples".into(), f64::NAN);
    }
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    (
        format!(
            "median {:>8.1} µs  p99 {:>8.1}  p99.9 {:>8.1}  max {:>8.1}  ({} states)",
            q(0.5),
            q(0.99),
            q(0.999),
            q(1.0),
            ns.len()
        ),
        q(0.5),
    )
}

/// Sends states at 1 kHz for `seconds` through `send(k, stamp)` and polls `poll` between
/// them; returns the latencies `poll` reports.
fn at_1khz(seconds: f64, mut send: impl FnMut(u64, u64), mut poll: impl FnMut(&mut Vec<u64>, u64)) -> Vec<u64> {
    let epoch = Instant::now();
    let mut lat = Vec::new();
    let ticks = (seconds * 1000.0) as u64;
    for k in 0..ticks {
        let due = Duration::from_millis(k);
        while epoch.elapsed() < due {
            poll(&mut lat, epoch.elapsed().as_nanos() as u64);
            std::thread::sleep(Duration::from_micros(20));
        }
        send(k, epoch.elapsed().as_nanos() as u64);
    }
    let tail = Instant::now();
    while tail.elapsed() < Duration::from_millis(200) {
        poll(&mut lat, epoch.elapsed().as_nanos() as u64);
        std::thread::sleep(Duration::from_micros(20));
    }
    lat
}

/// One robot link and one station mirror in threads; the states' latency end to end.
fn through_link(
    seconds: f64,
    every: u32,
    users: &std::path::Path,
    creds: &std::path::Path,
) -> Result<Vec<u64>, String> {
    let robot_topics = TopicSet::unique("bench-link-robot");
    let local = TopicSet::unique("bench-link-station");
    let endpoint = free_endpoint()?;
    let link = RobotLink {
        spec: ferroclimb::scene::schema::ZenohLink {
            listen: vec![endpoint.clone()],
            connect: vec![],
            station_timeout_ms: 500,
            freshness_ms: 1000,
            state_every: every,
            telemetry_every: every,
            auth: None,
        },
        users: Some(users.to_path_buf()),
        process: "link".into(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let (t, s) = (robot_topics.clone(), stop.clone());
    let robot = std::thread::spawn(move || {
        robot::run(&t, &link, &s, || {
            let _ = tx.send(());
        })
        .map_err(|e| e.to_string())
    });
    rx.recv_timeout(Duration::from_secs(20))
        .map_err(|_| "the robot link did not come up")?;
    let st = Station {
        connect: vec![endpoint],
        credentials: Some(creds.to_path_buf()),
        prefix: Some(robot_topics.prefix().to_string()),
        local_prefix: Some(local.prefix().to_string()),
        name: "station".into(),
    };
    let (tx, rx) = std::sync::mpsc::channel();
    let s = stop.clone();
    let mirror = std::thread::spawn(move || {
        station::run(&st, &s, |_, _| {
            let _ = tx.send(());
        })
        .map_err(|e| e.to_string())
    });
    rx.recv_timeout(Duration::from_secs(20))
        .map_err(|_| "the station did not come up")?;
    let node = open_node("ferroclimb-bench-link").map_err(|e| e.to_string())?;
    let out = publisher::<RobotState>(&node, &robot_topics, &STATE).map_err(|e| e.to_string())?;
    // As a backend does: ring the state's subscribers after each.
    let ring = notifier(&node, &robot_topics, &STATE).map_err(|e| e.to_string())?;
    let back = subscriber::<RobotState>(&node, &local, &STATE).map_err(|e| e.to_string())?;
    // Routes form in the first moments after the sessions meet.
    std::thread::sleep(Duration::from_millis(500));
    let lat = at_1khz(
        seconds,
        |k, stamp| {
            let _ = out.send_copy(RobotState::zeroed(k, stamp));
            let _ = ring.notify();
        },
        |lat, now| {
            while let Ok(Some(s)) = back.receive() {
                lat.push(now.saturating_sub(s.stamp_ns));
            }
        },
    );
    stop.store(true, Ordering::SeqCst);
    robot.join().map_err(|_| "the robot link panicked")??;
    mirror.join().map_err(|_| "the station panicked")??;
    Ok(lat)
}

/// Two zenoh sessions configured as the link's; a put of a state's bytes to a callback.
fn raw_zenoh(seconds: f64, users: &std::path::Path, creds: &std::path::Path) -> Result<Vec<u64>, String> {
    let endpoint = free_endpoint()?;
    let e = |e: ferroclimb_link::LinkError| e.to_string();
    let a = session::open(&Endpoints {
        listen: vec![endpoint.clone()],
        users: Some(users.to_path_buf()),
        ..Endpoints::default()
    })
    .map_err(e)?;
    let b = session::open(&Endpoints {
        connect: vec![endpoint],
        credentials: Some(creds.to_path_buf()),
        ..Endpoints::default()
    })
    .map_err(e)?;
    let epoch = Instant::now();
    let got: Arc<Mutex<Vec<u64>>> = Arc::default();
    let sink = got.clone();
    let tag = wire::tag::<RobotState>();
    let _sub = b
        .declare_subscriber("bench/raw/state")
        .callback(move |s| {
            if let Ok(st) = wire::from_bytes::<RobotState>(&tag, &s.payload().to_bytes()) {
                let now = epoch.elapsed().as_nanos() as u64;
                sink.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(now.saturating_sub(st.stamp_ns));
            }
        })
        .wait()
        .map_err(|e| e.to_string())?;
    let publisher = a
        .declare_publisher("bench/raw/state")
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .wait()
        .map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_millis(500));
    let tag = wire::tag::<RobotState>();
    at_1khz(
        seconds,
        |k, _| {
            let s = RobotState::zeroed(k, epoch.elapsed().as_nanos() as u64);
            let _ = publisher
                .put(wire::to_bytes(&s).to_vec())
                .attachment(tag.as_bytes().to_vec())
                .wait();
        },
        |_, _| {},
    );
    let _ = (a.close().wait(), b.close().wait());
    let v = got.lock().unwrap_or_else(|e| e.into_inner()).clone();
    Ok(v)
}

/// Runs the three measurements and prints them with the ratio of medians.
pub fn run(seconds: f64) -> Result<(), String> {
    let dir = std::env::temp_dir().join(format!("ferroclimb-bench-link-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let secret = |name: &str| -> Result<std::path::PathBuf, String> {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join(name);
        std::fs::write(&p, "bench:bench-password\n").map_err(|e| e.to_string())?;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).map_err(|e| e.to_string())?;
        Ok(p)
    };
    let (users, creds) = (secret("users")?, secret("creds")?);
    let raw = raw_zenoh(seconds, &users, &creds)?;
    let full = through_link(seconds, 1, &users, &creds)?;
    let down = through_link(seconds, 10, &users, &creds)?;
    let _ = std::fs::remove_dir_all(&dir);
    let (raw_s, raw_m) = stats(raw);
    let (full_s, full_m) = stats(full);
    let (down_s, down_m) = stats(down);
    outln!("state latency, robot → station, {seconds} s at 1 kHz, TCP on loopback, user/password checked");
    outln!("  raw zenoh put → callback      {raw_s}");
    outln!("  link, every state             {full_s}  ({:.1}× raw)", full_m / raw_m);
    outln!("  link, every 10th state        {down_s}  ({:.1}× raw)", down_m / raw_m);
    Ok(())
}
