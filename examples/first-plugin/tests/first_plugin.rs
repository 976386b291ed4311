//! The example's kinds in every mode ferroclimb's own run in: one process (`run`), a lockstep
//! launch (bit-identical to `run`), a wall-clock launch; their scene errors as precise as the
//! built-ins'; and the claims-style comparison of Kanayama's law with the paper's SMC.

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

fn cli(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ferroclimb-first-plugin"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the example's binary runs")
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ferroclimb-first-plugin-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Removes a passed test's folder (a failed one keeps it: it never gets here).
fn done(dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn err(o: &Output) -> String {
    assert!(
        !o.status.success(),
        "expected a refusal: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn metrics(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

fn settling(m: &serde_json::Value, run: &str, e: &str) -> Option<f64> {
    m["controllers"][run]["settling"][e]["0.01"].as_f64()
}

/// A copy of an example scene with `edit` applied, beside the original (its include paths hold).
fn edited(scene: &str, from: &str, to: &str, name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let text = std::fs::read_to_string(dir.join(scene)).unwrap();
    let changed = text.replacen(from, to, 1);
    assert_ne!(changed, text, "the edit `{from}` applies");
    let path = dir.join(format!(".{name}-{}.ron", std::process::id()));
    std::fs::write(&path, changed).unwrap();
    path
}

fn position_of(path: &Path, needle: &str) -> (usize, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let offset = text.find(needle).unwrap();
    let line = text[..offset].matches('\n').count() + 1;
    let col = offset - text[..offset].rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, col)
}

#[test]
fn kanayama_beside_the_papers_smc_in_one_claims_table() {
    let out = temp("claims");
    let said = ok(&cli(&["run", "scenes/kanayama.ron", "--out", out.to_str().unwrap()]));
    let m = metrics(&out);
    // The paper's controller through the same registry gives ferroclimb's own §4.1 numbers.
    assert_eq!(settling(&m, "smc", "theta_e"), Some(3.152), "{said}");
    let mut table = String::from("| metric | paper's SMC (`smc`) | Kanayama (`kanayama`) |\n|---|---|---|\n");
    for e in ["x_e", "y_e", "theta_e"] {
        let (s, k) = (settling(&m, "smc", e), settling(&m, "kanayama", e));
        let k = k.unwrap_or_else(|| panic!("Kanayama's {e} never settles:\n{said}"));
        table += &format!("| t(|{e}| < 0.01), s | {} | {k} |\n", s.unwrap());
    }
    for (key, label) in [
        ("max_error_after_2s", "max |e| on t ≥ 2 s"),
        ("hf_rms_above_50hz_after_2s", "HFrms > 50 Hz on t ≥ 2 s"),
    ] {
        for c in ["x_e", "y_e", "theta_e", "v", "omega"] {
            let (s, k) = (&m["controllers"]["smc"][key][c], &m["controllers"]["kanayama"][key][c]);
            if let (Some(s), Some(k)) = (s.as_f64(), k.as_f64()) {
                table += &format!("| {label}, {c} | {s:.3e} | {k:.3e} |\n");
            }
        }
    }
    println!("{table}");
    // Kanayama's law is a tracking controller, not a placeholder: after 2 s it is on the path.
    let worst = m["controllers"]["kanayama"]["max_error_after_2s"]["y_e"]
        .as_f64()
        .unwrap();
    assert!(worst < 0.01, "Kanayama's |y_e| after 2 s reaches {worst}\n{table}");
    done(&out);
}

#[test]
fn a_lockstep_launch_of_the_users_kinds_is_bit_identical_to_one_process() {
    let (one, many) = (temp("one"), temp("many"));
    ok(&cli(&[
        "run",
        "scenes/lagged_odometry.ron",
        "--out",
        one.to_str().unwrap(),
    ]));
    let said = ok(&cli(&[
        "launch",
        "scenes/lagged_odometry.ron",
        "--out",
        many.to_str().unwrap(),
    ]));
    for run in ["smc", "kanayama"] {
        let a = std::fs::read(one.join(format!("{run}.csv"))).unwrap();
        let b = std::fs::read(many.join(format!("{run}.csv"))).unwrap();
        assert!(a == b, "{run}.csv differs between run and launch\n{said}");
    }
    // The logger recorded every tick of the user's controller.
    let info = ok(&cli(&["log", "info", many.join("kanayama.mcap").to_str().unwrap()]));
    assert!(info.contains("command") && info.contains("10000"), "{info}");
    done(&one);
    done(&many);
}

#[test]
fn the_users_kinds_run_on_the_wall_clock() {
    let scene = edited(
        "lagged_odometry.ron",
        "    run: Run(dt: 0.001, duration: 10.0,",
        "    deployment: Deployment(clock: WallClock, watchdog_ticks: 50, link_timeout_ms: 2000),\n    run: Run(dt: 0.001, duration: 2.0,",
        "wall",
    );
    let out = temp("wall");
    let o = cli(&["launch", scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    let _ = std::fs::remove_file(&scene);
    let said = ok(&o);
    for run in ["smc", "kanayama"] {
        let csv = std::fs::read_to_string(out.join(format!("{run}.csv"))).unwrap();
        // On the wall clock a loaded machine makes the controller skip ticks (it follows the
        // newest state), so the rows are fewer than the ticks; but it controlled the robot
        // from the first tick to the end of the run, and nothing faulted (the launch succeeded).
        let times: Vec<f64> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(times.first(), Some(&0.0), "{run}\n{said}");
        assert!(
            times.last().is_some_and(|&t| t > 1.9),
            "{run} stopped at {:?}\n{said}",
            times.last()
        );
        assert!(times.windows(2).all(|w| w[1] > w[0]), "{run}: time goes forward");
    }
    done(&out);
}

#[test]
fn a_users_kind_is_refused_at_its_key_like_a_built_in() {
    // An unknown parameter, at its position, naming the kind and its keys.
    let scene = edited("kanayama.ron", "ktheta: 16.0,", "ktheta: 16.0, kz: 1.0,", "unknown-key");
    let (l, c) = position_of(&scene, "kz");
    let e = err(&cli(&["check", scene.to_str().unwrap()]));
    let _ = std::fs::remove_file(&scene);
    assert!(
        e.contains(&format!(
            ":{l}:{c}: Unexpected field named `kz` in `Kanayama`, expected one of `name`, `reference`, `kx`, `ky`, or `ktheta` instead"
        )),
        "{e}"
    );
    // A misspelt kind lists what is registered, this crate's kinds among ferroclimb's.
    let scene = edited("kanayama.ron", "        Kanayama(", "        Kanayma(", "unknown-kind");
    let (l, c) = position_of(&scene, "Kanayma");
    let e = err(&cli(&["check", scene.to_str().unwrap()]));
    let _ = std::fs::remove_file(&scene);
    assert!(
        e.contains(&format!(
            ":{l}:{c}: unknown controller kind `Kanayma`; registered: `Arm`, `Kanayama`, `Platform`"
        )),
        "{e}"
    );
    // The kind's own cross-check points at the key it concerns.
    let scene = edited("kanayama.ron", "ky: 64.0,", "ky: -64.0,", "bad-gain");
    let (l, _) = position_of(&scene, "ky: -64.0");
    let e = err(&cli(&["check", scene.to_str().unwrap()]));
    let _ = std::fs::remove_file(&scene);
    assert!(
        e.contains(&format!(":{l}:")) && e.contains("controller `kanayama`: ky = -64; expected a positive gain"),
        "{e}"
    );
    // A backend parameter of the wrong type.
    let scene = edited(
        "lagged_odometry.ron",
        "time_constant: 0.05",
        "time_constant: \"slow\"",
        "bad-type",
    );
    let (l, _) = position_of(&scene, "\"slow\"");
    let e = err(&cli(&["check", scene.to_str().unwrap()]));
    let _ = std::fs::remove_file(&scene);
    assert!(
        e.contains(&format!(":{l}:")) && e.contains(": expected float, found `\"slow\"),`"),
        "{e}"
    );
}

#[test]
fn scene_expand_prints_the_users_kinds_with_their_defaults_and_reads_back() {
    let text = ok(&cli(&["scene", "expand", "scenes/lagged_odometry.ron"]));
    assert!(text.contains("LaggedDrive(\n        time_constant: 0.05,"), "{text}");
    assert!(
        text.contains("Odometry(\n            d: 0.025,\n            scale_error: 0.0,"),
        "{text}"
    );
    assert!(text.contains("ky: 64.0,"), "the default gains are printed:\n{text}");
    let dir = temp("expand");
    let path = dir.join("expanded.ron");
    std::fs::write(&path, &text).unwrap();
    ok(&cli(&["check", path.to_str().unwrap()]));
    let again = ok(&cli(&["scene", "expand", path.to_str().unwrap()]));
    assert_eq!(again, text);
    done(&dir);
}

#[test]
fn ferroclimbs_own_binary_does_not_know_the_users_kinds() {
    // The registry is the binary's: without this crate's registration the scene is refused.
    let o = Command::new(env!("CARGO_BIN_EXE_ferroclimb-first-plugin"))
        .args(["kinds"])
        .output()
        .unwrap();
    let kinds = ok(&o);
    assert!(
        kinds.contains("Kanayama") && kinds.contains("LaggedDrive") && kinds.contains("Odometry"),
        "{kinds}"
    );
    let registry = ferroclimb::Registry::paper();
    let e = registry
        .load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/kanayama.ron"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown controller kind `Kanayama`; registered: `Arm`, `Platform`"),
        "{e}"
    );
}

// The workspace tests' HTTP requests, as the console's page makes them; shared, not copied.
#[path = "../../../tests/common/http.rs"]
mod http;

/// A console started on `scene`, stopped (SIGTERM, so its run's launcher stops too) when
/// dropped; its page's address and token.
struct Console {
    child: std::process::Child,
    page: String,
    token: String,
}

impl Console {
    fn start(scene: &Path, out: &Path) -> Self {
        use std::io::BufRead;
        let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb-first-plugin"))
            .arg("console")
            .arg(scene)
            .args(["--port", "0", "--no-foxglove", "--out"])
            .arg(out)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("the console starts");
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let (page, token) = line
            .trim()
            .strip_prefix("console on http://")
            .and_then(|rest| rest.split_once("/?token="))
            .unwrap_or_else(|| panic!("{line:?}"));
        let (page, token) = (page.to_string(), token.to_string());
        Self { child, page, token }
    }

    fn api(&self, method: &str, path: &str, body: &str) -> (u16, serde_json::Value) {
        http::api(&self.page, &self.token, method, path, body)
    }

    /// Polls the live view until `done` holds (or panics after `secs`).
    fn wait_for(&self, secs: u64, what: &str, done: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
        let t0 = std::time::Instant::now();
        loop {
            let v = self.api("GET", "/api/live", "").1;
            if done(&v) {
                return v;
            }
            assert!(t0.elapsed().as_secs() < secs, "{what}: {v:#}");
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        let _ = Command::new("kill").arg(self.child.id().to_string()).status();
        let _ = self.child.wait();
    }
}

/// The console on a scene whose one platform controller is this crate's `Kanayama`: it runs
/// as the scene writes it (its own reference, the scene's duration); the operator pauses,
/// resumes and stops it, and a path or a speed for it is refused, not ignored.
#[test]
fn the_console_runs_a_users_platform_controller_as_the_scene_writes_it() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let text = std::fs::read_to_string(dir.join("kanayama.ron")).unwrap();
    let (smc, kanayama) = (
        text.find("        Platform(").unwrap(),
        text.find("        Kanayama(").unwrap(),
    );
    // A 500 ms watchdog: this test is about the console, not a loaded machine's stalls.
    let text = format!("{}{}", &text[..smc], &text[kanayama..]).replacen(
        "    run: Run(dt: 0.001, duration: 10.0,",
        "    deployment: Deployment(clock: WallClock, watchdog: Millis(500)),\n    run: Run(dt: 0.001, duration: 8.0,",
        1,
    );
    let scene = dir.join(format!(".console-kanayama-{}.ron", std::process::id()));
    std::fs::write(&scene, text).unwrap();
    let out = temp("console");
    let c = Console::start(&scene, &out);

    let (_, info) = c.api("GET", "/api/scene", "");
    assert_eq!(info["job"], "as_written", "{info:#}");
    assert_eq!(
        (info["controller"].as_str(), info["kind"].as_str()),
        (Some("kanayama"), Some("Kanayama"))
    );
    let (status, refused) = c.api("POST", "/api/start", r#"{"path": "L 100", "speed_mm_min": 700}"#);
    assert_eq!(status, 422, "{refused}");
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("runs as the scene writes it"),
        "{refused}"
    );
    assert_eq!(
        c.api("GET", "/api/live", "").1["run"]["state"],
        "idle",
        "nothing started"
    );

    let (status, started) = c.api("POST", "/api/start", "{}");
    assert_eq!(status, 200, "{started}");
    assert_eq!(started["duration_s"], serde_json::json!(8.0));
    assert_eq!(started["path"]["controller"], "kanayama");
    c.wait_for(30, "the controller's telemetry", |v| {
        v["live"]["path_time"].as_f64().unwrap_or(0.0) > 0.5
    });
    assert_eq!(c.api("POST", "/api/pause", "").0, 200);
    let paused = c.wait_for(10, "paused", |v| v["live"]["paused"] == serde_json::json!(true));
    let at = paused["live"]["path_time"].as_f64().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert_eq!(
        c.api("GET", "/api/live", "").1["live"]["path_time"].as_f64().unwrap(),
        at,
        "its reference stands still"
    );
    assert_eq!(c.api("POST", "/api/resume", "").0, 200);
    c.wait_for(10, "resumed", |v| v["live"]["path_time"].as_f64().unwrap() > at);
    assert_eq!(c.api("POST", "/api/stop", "").0, 200);
    let held = c.wait_for(10, "stopped", |v| v["live"]["processes"]["ctrl"]["mode"] == "safe hold");
    assert_eq!(
        held["live"]["processes"]["ctrl"]["fault"],
        "stopped by the operator (console)"
    );
    drop(c);
    let _ = std::fs::remove_file(&scene);
    done(&out);
}
