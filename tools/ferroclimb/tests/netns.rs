//! The robot and its station in two network namespaces joined by a veth pair, as two hosts:
//! the link crosses a real (virtual) network, and pulling the station's cable holds the robot
//! until the cable is back and the station resets. Needs root (`ip netns`); `.ci/run` runs it
//! with `--ignored`. `tc netem` is not used: this kernel has no netem qdisc (docs/remote.md).

mod common;

use std::{process::Command, time::Duration};

use common::*;
use ferroclimb::ipc::{
    Reset, RobotState, Status, Text, TopicSet,
    messages::mode,
    node::{open_node, publisher, subscriber},
    topics::{RESET, STATE, STATUS},
};

const LIMIT: Duration = Duration::from_secs(20);

fn ip(args: &[&str]) {
    let o = Command::new("ip").args(args).output().expect("run ip (iproute2)");
    assert!(
        o.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Two namespaces and a veth pair between them; deleted on drop (which deletes the pair too).
struct TwoHosts {
    robot: String,
    station: String,
    station_if: String,
    robot_addr: String,
}

impl TwoHosts {
    fn new() -> Self {
        let id = std::process::id();
        let (robot, station) = (format!("fc{id}r"), format!("fc{id}s"));
        let (a, b) = (format!("fc{id}a"), format!("fc{id}b"));
        let net = id % 250;
        let robot_addr = format!("10.213.{net}.1");
        ip(&["netns", "add", &robot]);
        ip(&["netns", "add", &station]);
        ip(&["link", "add", &a, "type", "veth", "peer", "name", &b]);
        ip(&["link", "set", &a, "netns", &robot]);
        ip(&["link", "set", &b, "netns", &station]);
        ip(&["-n", &robot, "addr", "add", &format!("{robot_addr}/24"), "dev", &a]);
        ip(&["-n", &station, "addr", "add", &format!("10.213.{net}.2/24"), "dev", &b]);
        for (ns, dev) in [(&robot, &a), (&station, &b)] {
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        Self {
            robot,
            station,
            station_if: b,
            robot_addr,
        }
    }

    fn cable(&self, up: bool) {
        ip(&[
            "-n",
            &self.station,
            "link",
            "set",
            &self.station_if,
            if up { "up" } else { "down" },
        ]);
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.robot]).status();
        let _ = Command::new("ip").args(["netns", "del", &self.station]).status();
    }
}

#[test]
#[ignore = "needs root for ip netns; .ci/run runs it"]
fn across_two_network_namespaces_a_pulled_cable_holds_the_robot_until_it_is_back_and_reset() {
    let hosts = TwoHosts::new();
    let r = remote_robot(
        "netns",
        Some(&hosts.robot_addr),
        &[
            ("v_d: 1.5, omega_d: 1.0", "v_d: 0.05, omega_d: 0.05"),
            ("duration: 60.0", "duration: 40.0"),
            ("station_timeout_ms: 500", "station_timeout_ms: 300"),
        ],
    );
    let (endpoint, credentials) = (r.endpoint.clone(), r.credentials.clone());
    let base = format!("test/{}/netns", std::process::id());
    let robot = format!("{base}/new");
    let local = format!("test/{}/netns-station", std::process::id());
    let mut launch = r.launch(&["ip", "netns", "exec", &hosts.robot], &base);
    let wrap = ["ip", "netns", "exec", hosts.station.as_str()];
    let mut station_child = eventually("the station reaches the robot", LIMIT, || {
        station(&wrap, &endpoint, &credentials, &robot, &local)
    });
    // Shared memory is one per machine, whatever the network namespace: the test reads both
    // hosts' services.
    let node = open_node("netns-test").unwrap();
    let mirror = subscriber::<RobotState>(&node, &TopicSet::new(&local), &STATE).unwrap();
    eventually("states cross the veth", LIMIT, || {
        mirror.receive().ok().flatten().map(|_| ())
    });
    let status = subscriber::<Status>(&node, &TopicSet::new(&robot), &STATUS).unwrap();
    let mut ctrl = None;
    let mut ctrl_mode = || {
        while let Ok(Some(s)) = status.receive() {
            if s.process.as_str() == "ctrl" {
                ctrl = Some((s.mode, s.fault.as_str().to_string()));
            }
        }
        ctrl.clone()
    };
    hosts.cable(false);
    let (_, cause) = eventually("the robot holds", LIMIT, || {
        ctrl_mode().filter(|(m, _)| *m == mode::SAFE_HOLD)
    });
    assert!(cause.contains("no heartbeat from the operator station"), "{cause}");
    hosts.cable(true);
    let reset = publisher::<Reset>(&node, &TopicSet::new(&local), &RESET).unwrap();
    let mut last = std::time::Instant::now() - Duration::from_secs(1);
    eventually("the station's reset releases the robot", LIMIT, || {
        if last.elapsed() > Duration::from_millis(500) {
            last = std::time::Instant::now();
            let stamp_ns = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64;
            let _ = reset.send_copy(Reset {
                seq: 0,
                stamp_ns,
                by: Text::new("netns test"),
            });
        }
        ctrl_mode().filter(|(m, _)| *m == mode::RUNNING)
    });
    let _ = station_child.kill();
    let _ = station_child.wait();
    // SIGTERM: the launcher stops its processes.
    let _ = Command::new("kill").arg(launch.id().to_string()).status();
    let _ = launch.wait();
}
