//! The console on another machine: a station's `console --robot` serves the page and forwards
//! every request over zenoh to the robot's `console --station`, which launches and drives the
//! run. The station sets a path, starts, pauses, resumes and stops it; its silence stops the
//! run, and only its reset, once it is back, releases it.

mod common;

use std::{
    io::{BufRead, BufReader},
    path::Path,
    process::{Child, Command, Stdio},
    time::Duration,
};

use common::*;
use serde_json::Value;

/// Every wait's bound: a run on a loaded machine's wall clock is slow; never this slow.
const LIMIT: Duration = Duration::from_secs(30);

/// A station's console for the robot at `endpoint`: its page's address and token.
struct StationConsole {
    child: Child,
    page: String,
    token: String,
}

impl StationConsole {
    fn start(endpoint: &str, credentials: &Path) -> Result<Self, String> {
        let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
            .current_dir(root())
            .args(["console", "--port", "0", "--robot", endpoint, "--credentials"])
            .arg(credentials)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let Some(rest) = line.strip_prefix("console on http://") else {
            let out = child.wait_with_output().unwrap();
            return Err(String::from_utf8_lossy(&out.stderr).into_owned());
        };
        let (page, rest) = rest.split_once("/?token=").unwrap();
        let token = rest.split_whitespace().next().unwrap().to_string();
        Ok(Self {
            child,
            page: page.to_string(),
            token,
        })
    }

    fn api(&self, method: &str, path: &str, body: &str) -> (u16, Value) {
        api(&self.page, &self.token, method, path, body)
    }
}

impl Drop for StationConsole {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The robot's console with `--station` on a free loopback port, its scene's watchdog at
/// 500 ms as the console tests' (a minute on a loaded machine's wall clock).
fn robot_console(name: &str, users: &Path) -> (Child, String, String, String, std::path::PathBuf) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let text = std::fs::read_to_string(root().join("scenes/console.ron")).unwrap();
    let scene = format!("scenes/.{name}-{}.ron", std::process::id());
    std::fs::write(
        root().join(&scene),
        text.replace("watchdog_ticks: 50", "watchdog: Millis(500)"),
    )
    .unwrap();
    let out = std::env::temp_dir().join(format!("ferroclimb-cli-{name}-{}", std::process::id()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .current_dir(root())
        .args([
            "console",
            &scene,
            "--port",
            "0",
            "--no-foxglove",
            "--station",
            &endpoint,
        ])
        .args(["--station-timeout-ms", "300", "--station-users"])
        .arg(users)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let (page, token) = first
        .strip_prefix("console on http://")
        .and_then(|r| r.split_once("/?token="))
        .unwrap_or_else(|| panic!("{first}"));
    let second = lines.next().unwrap().unwrap();
    assert!(second.starts_with("stations on "), "{second}");
    (child, endpoint, page.to_string(), token.to_string(), root().join(scene))
}

#[test]
fn a_station_console_drives_a_robot_on_another_host_and_its_silence_stops_the_run() {
    let dir = temp("console-remote");
    std::fs::create_dir_all(&dir).unwrap();
    secret(&dir.join("users"), "station:console-remote-password\n");
    secret(&dir.join("good"), "station:console-remote-password\n");
    secret(&dir.join("bad"), "station:wrong\n");
    let (mut robot, endpoint, robot_page, robot_token, scene) = robot_console("console-remote", &dir.join("users"));
    let on_robot = |path: &str| api(&robot_page, &robot_token, "GET", path, "").1;

    // A station without the password never gets in.
    let e = StationConsole::start(&endpoint, &dir.join("bad"))
        .err()
        .expect("refused");
    assert!(e.contains("refused this station's credentials"), "{e}");

    let station = StationConsole::start(&endpoint, &dir.join("good")).unwrap();
    // The page is the station's own, guarded by its own token.
    assert_eq!(http(&station.page, "GET", "/api/live", "").0, 401);
    let (status, scene_info) = station.api("GET", "/api/scene", "");
    assert_eq!(status, 200, "{scene_info}");
    assert_eq!(scene_info["scene"], "console");
    // The robot's console checks the path, as for its own page.
    let (status, v) = station.api("POST", "/api/start", r#"{"path": "Q 1", "speed_mm_min": 700}"#);
    assert_eq!(status, 422, "{v}");
    let (status, v) = station.api("POST", "/api/start", r#"{"path": "L 700", "speed_mm_min": 700}"#);
    assert_eq!(status, 200, "{v}");
    eventually("the run streams states", LIMIT, || {
        let (_, v) = station.api("GET", "/api/live", "");
        (v["run"]["state"] == "running" && v["live"]["states"].as_u64().unwrap_or(0) > 50).then_some(())
    });
    assert_eq!(station.api("POST", "/api/pause", "{}").0, 200);
    eventually("paused", LIMIT, || {
        station.api("GET", "/api/live", "").1["live"]["paused"]
            .as_bool()
            .filter(|p| *p)
    });
    assert_eq!(station.api("POST", "/api/resume", "{}").0, 200);
    eventually("resumed", LIMIT, || {
        station.api("GET", "/api/live", "").1["live"]["paused"]
            .as_bool()
            .filter(|p| !*p)
    });

    // The station vanishes: the robot's console stops the run, which holds.
    drop(station);
    let fault = eventually("the run holds", LIMIT, || {
        let v = on_robot("/api/live");
        let procs = v["live"]["processes"].as_object().cloned().unwrap_or_default();
        procs
            .get("ctrl")
            .filter(|p| p["mode"] == "safe hold")
            .map(|p| p["fault"].as_str().unwrap_or("").to_string())
    });
    assert!(
        fault.contains("stopped by the operator (console: the operator station was silent for"),
        "{fault}"
    );

    // Back, the station may only reset; then the run goes on.
    let station = StationConsole::start(&endpoint, &dir.join("good")).unwrap();
    let (status, v) = station.api("POST", "/api/resume", "{}");
    assert_eq!(status, 409, "{v}");
    assert!(v["error"].as_str().unwrap().contains("reset it first"), "{v}");
    assert_eq!(station.api("POST", "/api/reset", "{}").0, 200);
    eventually("running again", LIMIT, || {
        let v = on_robot("/api/live");
        v["live"]["processes"]["ctrl"]["mode"]
            .as_str()
            .filter(|m| *m == "running")
            .map(|_| ())
    });
    assert_eq!(station.api("POST", "/api/stop", "{}").0, 200);
    drop(station);
    let _ = Command::new("kill").arg(robot.id().to_string()).status();
    let _ = robot.wait();
    let _ = std::fs::remove_file(scene);
}
