//! Running the `ferroclimb` binary from the repository root, with unique temp folders.

#![allow(dead_code)]

use std::{
    io::{BufRead, BufReader},
    path::{Path, PathBuf},
    process::{Child, Command, Output, Stdio},
};

use serde_json::Value;

// The workspace tests' own, shared rather than copied.
#[path = "../../../../tests/common/scratch.rs"]
mod scratch;
pub use scratch::Scratch;
#[path = "../../../../tests/common/http.rs"]
mod http;
#[allow(unused_imports)] // each test crate uses some of them
pub use http::{api, http, http_with, try_http_with};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `ferroclimb ARGS` in the repository root.
pub fn ferroclimb(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run ferroclimb")
}

/// The stdout of a command that must succeed (else both its outputs, in the panic).
pub fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `scenes/<file>` with `from` → `to`, written beside it (its parts are relative), launched
/// into a fresh folder.
pub fn launched(file: &str, from: &str, to: &str, label: &str) -> Scratch {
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

/// A fresh path under the temp dir, unique per test and process (not created); removed when
/// the test passes.
pub fn temp(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("ferroclimb-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    Scratch::new(dir)
}

/// A console on free ports; its page and Foxglove addresses. Killed on drop.
pub struct Console {
    pub child: Child,
    pub page: String,
    pub foxglove: String,
    /// The token it printed, which every API request carries.
    pub token: String,
    pub out: Scratch,
    /// Its scene, written for the test (removed when it is dropped).
    pub scene: PathBuf,
}

impl Console {
    /// One API request as the operator's page makes it: the token, JSON.
    pub fn api(&self, method: &str, path: &str, body: &str) -> (u16, Value) {
        api(&self.page, &self.token, method, path, body)
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        // SIGTERM (via kill), so it stops its run's launcher too.
        let _ = Command::new("kill").arg(self.child.id().to_string()).status();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.scene);
    }
}

pub fn console(name: &str) -> Console {
    // The console's scene with a 500 ms watchdog: these tests are about the console, and a
    // minute on the wall clock of a loaded CI machine has shown a stall of both real-time
    // processes longer than the scene's 50 ticks (docs/deployment.md, the soak).
    console_of(
        name,
        "scenes/console.ron",
        &[("watchdog_ticks: 50", "watchdog: Millis(500)")],
    )
}

/// A console on `scene` edited by `edits` (each must change it), written beside it so its
/// relative paths resolve; `scenes/.gitignore` keeps it out.
pub fn console_of(name: &str, scene: &str, edits: &[(&str, &str)]) -> Console {
    let out = temp(name);
    let mut edited = std::fs::read_to_string(root().join(scene)).expect("the console's scene");
    for (from, to) in edits {
        assert!(edited.contains(from), "{scene} has no `{from}`");
        edited = edited.replacen(from, to, 1);
    }
    let scene = format!("scenes/.{name}-{}.ron", std::process::id());
    std::fs::write(root().join(&scene), edited).expect("write the scene");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ferroclimb"))
        .args(["console", &scene, "--port", "0", "--foxglove-port", "0", "--out"])
        .arg(out.as_os_str())
        .current_dir(root())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the console");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    // `console on http://ADDR/?token=TOKEN`, then `foxglove on ws://ADDR/?token=TOKEN`.
    let mut addr = |prefix: &str| {
        let line = lines.next().unwrap().unwrap();
        let rest = line.strip_prefix(prefix).unwrap_or_else(|| panic!("{line:?}"));
        let (addr, token) = rest.split_once("/?token=").unwrap_or_else(|| panic!("{line:?}"));
        (addr.to_string(), token.to_string())
    };
    let (page, token) = addr("console on http://");
    let (foxglove, _) = addr("foxglove on ws://");
    Console {
        child,
        page,
        foxglove,
        token,
        out,
        scene: root().join(&scene),
    }
}

/// Writes a secret file readable by its owner only (the link refuses others).
pub fn secret(path: &Path, text: &str) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, text).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).unwrap();
}

/// Polls `f` every 10 ms until it gives a value, for up to `limit` (then panics naming `what`).
pub fn eventually<T>(what: &str, limit: std::time::Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let start = std::time::Instant::now();
    while start.elapsed() < limit {
        if let Some(v) = f() {
            return v;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("{what}: not within {limit:?}");
}

/// Starts `ferroclimb station` (through `wrap`, e.g. `ip netns exec NS`, if given) and waits
/// for its "mirrored" line; `None` (and the child reaped) if it could not reach the robot.
pub fn station(wrap: &[&str], endpoint: &str, credentials: &Path, robot: &str, local: &str) -> Option<Child> {
    let mut child = wrapped(wrap)
        .current_dir(root())
        .args(["station", "--connect", endpoint, "--prefix", robot, "--as", local])
        .arg("--credentials")
        .arg(credentials)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    if line.contains("mirrored here as") {
        Some(child)
    } else {
        let _ = child.wait();
        None
    }
}

/// `scenes/remote_platform.ron` made runnable in a scratch folder: its parts beside it, a users
/// file and the station's credentials (mode 600), the link on `address:7447` or, without one, a
/// free loopback port, and `edits` (from, to) applied to its text.
pub struct RemoteRobot {
    /// The scratch folder (removed when the test passes).
    pub out: Scratch,
    /// The scene file.
    pub scene: PathBuf,
    /// The link's zenoh endpoint.
    pub endpoint: String,
    /// The station's credentials file.
    pub credentials: PathBuf,
}

pub fn remote_robot(name: &str, address: Option<&str>, edits: &[(&str, &str)]) -> RemoteRobot {
    let out = temp(name);
    std::fs::create_dir_all(out.join("parts")).unwrap();
    for e in std::fs::read_dir(root().join("scenes/parts")).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), out.join("parts").join(e.file_name())).unwrap();
    }
    let endpoint = match address {
        Some(a) => format!("tcp/{a}:7447"),
        None => {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port())
        }
    };
    let password = format!("station:{name}-test-password\n");
    secret(&out.join("users"), &password);
    let credentials = out.join("station.credentials");
    secret(&credentials, &password);
    let mut text = std::fs::read_to_string(root().join("scenes/remote_platform.ron")).unwrap();
    for (from, to) in [
        ("tcp/127.0.0.1:7447", endpoint.as_str()),
        ("secrets/remote_users", "users"),
    ]
    .into_iter()
    .chain(edits.iter().copied())
    {
        assert!(text.contains(from), "the scene has `{from}`");
        text = text.replace(from, to);
    }
    let scene = out.join("remote.ron");
    std::fs::write(&scene, text).unwrap();
    RemoteRobot {
        out,
        scene,
        endpoint,
        credentials,
    }
}

impl RemoteRobot {
    /// `ferroclimb launch` of the scene under `base` (through `wrap`, e.g. `ip netns exec NS`),
    /// its outputs in `<out>/out`, stdout and stderr piped.
    pub fn launch(&self, wrap: &[&str], base: &str) -> Child {
        wrapped(wrap)
            .current_dir(root())
            .arg("launch")
            .arg(&self.scene)
            .args(["--prefix", base, "--out"])
            .arg(self.out.join("out"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    }
}

/// The `ferroclimb` binary as a command, run through `wrap` (e.g. `ip netns exec NS`) if given.
fn wrapped(wrap: &[&str]) -> Command {
    let exe = env!("CARGO_BIN_EXE_ferroclimb");
    match wrap.split_first() {
        Some((first, rest)) => {
            let mut c = Command::new(first);
            c.args(rest).arg(exe);
            c
        }
        None => Command::new(exe),
    }
}

/// Waits (at most 20 s) until the deployment under `prefix` publishes a command.
pub fn first_command(prefix: &str) {
    first_message("command", prefix);
}

/// Waits (at most 20 s) until the deployment under `prefix` publishes on `topic`. Only once
/// the deployment's processes are up: `launch` refuses a prefix whose services someone holds,
/// and a subscriber holds them.
pub fn first_message(topic: &str, prefix: &str) {
    let first = ferroclimb(&[
        "topic",
        "echo",
        topic,
        "--prefix",
        prefix,
        "--count",
        "1",
        "--idle-ms",
        "20000",
    ]);
    assert!(
        first.status.success() && !first.stdout.is_empty(),
        "nothing on `{topic}`: {}",
        String::from_utf8_lossy(&first.stderr)
    );
}

/// The pids of the processes whose command line contains `pattern`.
pub fn pids_of(pattern: &str) -> Vec<String> {
    let o = Command::new("pgrep").args(["-f", pattern]).output().unwrap();
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .map(String::from)
        .collect()
}

/// Polls `what` every 20 ms until it gives `Some`, for at most `secs`.
pub fn within<T>(secs: u64, what: &str, f: impl Fn() -> Option<T>) -> T {
    let start = std::time::Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed().as_secs() < secs, "{what} within {secs} s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}
