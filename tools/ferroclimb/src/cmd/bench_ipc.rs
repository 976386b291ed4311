//! `ferroclimb bench-ipc`: the closed-loop tick between a simulator and a controller process
//! through the framework, against a raw iceoryx2 ping-pong with the same payloads and a Unix
//! socket ping-pong, all measured in one run. Round trips in µs: median, p99, p99.9, max.

use std::{
    io::{Read, Write},
    os::unix::net::{UnixListener, UnixStream},
    path::Path,
    process::{Command, Stdio},
    time::{Duration, Instant},
};

use ferroclimb::ipc::{
    ActuatorCommand, RobotState, TopicSet, camera,
    node::{open_node, publisher, subscriber},
    topics::{COMMAND, STATE},
};

const STATE_BYTES: usize = std::mem::size_of::<RobotState>();
const COMMAND_BYTES: usize = std::mem::size_of::<ActuatorCommand>();

/// The far end of `bench-ipc` (started by it as `ferroclimb echo KIND`).
pub fn echo(
    kind: &str,
    prefix: Option<String>,
    path: Option<std::path::PathBuf>,
    rounds: u64,
    bytes: usize,
) -> Result<(), String> {
    match kind {
        "iox" => echo_iox(&prefix.unwrap_or_default(), rounds),
        "camera" => echo_camera(&prefix.unwrap_or_default(), rounds),
        "uds" => echo_uds(&path.unwrap_or_default(), rounds, bytes),
        other => Err(format!("unknown echo `{other}`; expected iox, camera or uds")),
    }
}

/// The echo side of the raw iceoryx2 ping-pong: answers state k with command k.
pub fn echo_iox(prefix: &str, rounds: u64) -> Result<(), String> {
    let topics = TopicSet::new(prefix);
    let node = open_node("ferroclimb-echo").map_err(|e| e.to_string())?;
    let state = subscriber::<RobotState>(&node, &topics, &STATE).map_err(|e| e.to_string())?;
    let command = publisher::<ActuatorCommand>(&node, &topics, &COMMAND).map_err(|e| e.to_string())?;
    outln!("ready");
    for k in 0..rounds {
        let got = ferroclimb_bridge::await_seq(&state, |s: &RobotState| s.seq, k, Duration::from_secs(10), || {})?;
        if got.is_none() {
            return Err(format!("no state {k} within 10 s"));
        }
        command
            .send_copy(ActuatorCommand::zeroed(k, 0))
            .map_err(|e| format!("{e:?}"))?;
    }
    Ok(())
}

/// The echo side of the camera ping-pong: answers frame k (after reading its header and a
/// pixel) with command k.
pub fn echo_camera(prefix: &str, rounds: u64) -> Result<(), String> {
    let topics = TopicSet::new(prefix);
    let node = open_node("ferroclimb-echo").map_err(|e| e.to_string())?;
    let frames = camera::subscriber(&node, &topics).map_err(|e| e.to_string())?;
    let command = publisher::<ActuatorCommand>(&node, &topics, &COMMAND).map_err(|e| e.to_string())?;
    outln!("ready");
    let start = Instant::now();
    let mut k = 0;
    while k < rounds {
        match frames.receive().map_err(|e| format!("{e:?}"))? {
            Some(frame) => {
                let seq = frame.user_header().seq;
                let last = frame.payload()[camera::FRAME_BYTES - 1];
                let mut reply = ActuatorCommand::zeroed(seq, 0);
                // The echo rides in a field the benchmark's far end has no other use for.
                reply.joint_hold_mask = u32::from(last);
                command.send_copy(reply).map_err(|e| format!("{e:?}"))?;
                k = seq + 1;
            }
            None if start.elapsed() > Duration::from_secs(60) => return Err("no frame within 60 s".into()),
            None => std::thread::yield_now(),
        }
    }
    Ok(())
}

/// The echo side of the Unix-socket ping-pong: reads `bytes`, answers with a command's bytes.
pub fn echo_uds(path: &Path, rounds: u64, bytes: usize) -> Result<(), String> {
    let mut s = UnixStream::connect(path).map_err(|e| e.to_string())?;
    let (mut buf, reply) = (vec![0u8; bytes], [0u8; COMMAND_BYTES]);
    for _ in 0..rounds {
        s.read_exact(&mut buf).map_err(|e| e.to_string())?;
        s.write_all(&reply).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Median of round trips, ns.
fn median(ns: &[u64]) -> f64 {
    let mut v = ns.to_vec();
    v.sort_unstable();
    v[v.len() / 2] as f64
}

/// A Unix-socket ping-pong: `bytes` out, a command back, `rounds` times; `fill` writes the
/// message before each send.
fn uds_ping_pong(
    rounds: u64,
    bytes: usize,
    pin: &impl Fn(usize),
    mut fill: impl FnMut(u64, &mut [u8]),
) -> Result<Vec<u64>, String> {
    let path = std::env::temp_dir().join(format!("ferroclimb-bench-{}-{bytes}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|e| e.to_string())?;
    pin(1);
    let echo = spawn(&[
        "echo",
        "uds",
        "--path",
        path.to_str().unwrap_or_default(),
        "--rounds",
        &rounds.to_string(),
        "--bytes",
        &bytes.to_string(),
    ]);
    pin(0);
    let mut echo = echo?;
    let (mut s, _) = listener.accept().map_err(|e| e.to_string())?;
    let (mut msg, mut reply) = (vec![0u8; bytes], [0u8; COMMAND_BYTES]);
    let mut times = Vec::with_capacity(rounds as usize);
    for k in 0..rounds {
        let t0 = Instant::now();
        fill(k, &mut msg);
        s.write_all(&msg).map_err(|e| e.to_string())?;
        s.read_exact(&mut reply).map_err(|e| e.to_string())?;
        times.push(t0.elapsed().as_nanos() as u64);
    }
    let _ = echo.wait();
    let _ = std::fs::remove_file(&path);
    Ok(times)
}

/// Pixel i of frame k: every pixel of a frame alike (the fill is a memset, as the iceoryx2
/// note measured), every frame different so the echo proves it read the new one.
fn pixel(k: u64, _i: usize) -> u8 {
    k as u8
}

fn stats(mut ns: Vec<u64>) -> String {
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    format!(
        "median {:>7.2} µs  p99 {:>8.2}  p99.9 {:>8.2}  max {:>9.2}  ({} round trips)",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0),
        ns.len()
    )
}

fn spawn(args: &[&str]) -> Result<std::process::Child, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    Command::new(exe)
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())
}

fn wait_line(child: &mut std::process::Child) -> Result<(), String> {
    use std::io::BufRead;
    let out = child.stdout.take().ok_or("no stdout")?;
    let mut line = String::new();
    std::io::BufReader::new(out)
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    if line.trim() == "ready" {
        Ok(())
    } else {
        Err(format!("echo process said `{}`", line.trim()))
    }
}

/// Raw iceoryx2: the same payloads and the same bounded polling wait as the framework, the
/// echo started on the core `pin(1)` gives it.
fn raw_iox(rounds: u64, pin: &impl Fn(usize)) -> Result<Vec<u64>, String> {
    let topics = TopicSet::unique("bench-iox");
    let prefix = topics.service_name(&STATE);
    let prefix = prefix
        .trim_start_matches("ferroclimb/")
        .trim_end_matches("/state")
        .to_string();
    let node = open_node("ferroclimb-bench").map_err(|e| e.to_string())?;
    let command = subscriber::<ActuatorCommand>(&node, &topics, &COMMAND).map_err(|e| e.to_string())?;
    let state = publisher::<RobotState>(&node, &topics, &STATE).map_err(|e| e.to_string())?;
    pin(1);
    let echo = spawn(&["echo", "iox", "--prefix", &prefix, "--rounds", &rounds.to_string()]);
    pin(0);
    let mut echo = echo?;
    wait_line(&mut echo)?;
    let mut iox = Vec::with_capacity(rounds as usize);
    for k in 0..rounds {
        let t0 = Instant::now();
        state
            .send_copy(RobotState::zeroed(k, 0))
            .map_err(|e| format!("{e:?}"))?;
        let update = || {
            use iceoryx2::port::update_connections::UpdateConnections;
            let _ = state.update_connections();
        };
        let got = ferroclimb_bridge::await_seq(
            &command,
            |c: &ActuatorCommand| c.seq,
            k,
            Duration::from_secs(10),
            update,
        )?;
        if got.is_none() {
            return Err(format!("no echo of round {k}"));
        }
        iox.push(t0.elapsed().as_nanos() as u64);
    }
    let _ = echo.wait();
    Ok(iox)
}

/// One launch of the framework's processes: the simulator of the scene's first run in
/// lockstep with its controller, each on its own core. Returns each tick's round trip (state
/// sent → command received, ns, as the simulator timed it) and the controller's own work per
/// tick (its median, µs, from its timing).
fn framework_run(scene: &Path, plan: &str, run: u32, pin: &impl Fn(usize)) -> Result<(Vec<u64>, Option<f64>), String> {
    let dir = std::env::temp_dir().join(format!("ferroclimb-bench-ipc-{}-{run}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let times = dir.join("round_trips.txt");
    let prefix = format!("bench/{plan}/{}/{run}", std::process::id());
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let base = |role: &str| {
        let mut c = Command::new(&exe);
        c.args(["process", role])
            .arg(scene)
            .args(["--run", plan, "--prefix", &prefix, "--without-logger"]);
        c.arg("--out").arg(&dir);
        c
    };
    pin(1);
    let ctrl = base("ctrl").stderr(Stdio::null()).spawn();
    pin(0);
    let mut ctrl = ctrl.map_err(|e| e.to_string())?;
    let sim = base("sim").env("FERROCLIMB_ROUND_TRIPS", &times).spawn();
    let mut sim = match sim {
        Ok(sim) => sim,
        Err(e) => {
            let _ = ctrl.kill();
            let _ = ctrl.wait();
            return Err(e.to_string());
        }
    };
    let (c, s) = (
        ctrl.wait().map_err(|e| e.to_string())?,
        sim.wait().map_err(|e| e.to_string())?,
    );
    if !(c.success() && s.success()) {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(format!("the framework run failed (ctrl {c}, sim {s})"));
    }
    let text = std::fs::read_to_string(&times).map_err(|e| e.to_string())?;
    let trips: Vec<u64> = text.lines().filter_map(|l| l.parse().ok()).collect();
    // The controller's own work per tick (state k received → command k sent), which the raw
    // ping-pong's echo does not do: its median, as the controller process measured it.
    let work = std::fs::read_to_string(super::launch::timing_path(&dir, plan, "ctrl"))
        .ok()
        .and_then(|t| super::launch::timing_json(&t)["exec"]["p50_us"].as_f64());
    let _ = std::fs::remove_dir_all(&dir);
    if trips.is_empty() {
        return Err("the framework run timed no round trip".into());
    }
    Ok((trips, work))
}

/// The median of `v` (not empty).
fn median_of(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(scene: &Path, rounds: u64, runs: u32) -> Result<(), String> {
    if cfg!(debug_assertions) {
        outln!("warning: debug build; build with --release for meaningful numbers");
    }
    if runs == 0 {
        return Err("--runs must be at least 1".into());
    }
    outln!("{rounds} round trips each; state {STATE_BYTES} B, command {COMMAND_BYTES} B\n");

    // Each side of every ping-pong on a core of its own, the same cores for each kind: the
    // pinger (and the framework's simulator) on CPU 0, the echo (and its controller) on CPU 1.
    // Children inherit the affinity of the thread that starts them. Unpinned, the scheduler
    // placed the pairs differently from run to run (the framework's median moved by 38 %
    // between two runs of 2026-12-15).
    let cpus = ferroclimb_realtime::online_cpus();
    let pin = |cpu: usize| {
        if cpus >= 2 {
            let _ = ferroclimb_realtime::set_affinity(&[cpu]);
        }
    };
    if cpus >= 2 {
        outln!("pinned: the pinging side (and the simulator) on CPU 0, the echo (and the controller) on CPU 1\n");
    }
    let iox = raw_iox(rounds, &pin)?;
    outln!("raw iceoryx2 ping-pong, polling:   {}", stats(iox.clone()));

    // Unix socket, blocking reads.
    let uds = uds_ping_pong(rounds, STATE_BYTES, &pin, |_, _| {})?;
    outln!("Unix socket ping-pong, blocking:   {}", stats(uds.clone()));

    // The framework, alternating with raw iceoryx2: this VM's raw round trip moved by up to
    // 3.5× from one second to the next (2026-12-25), so each framework run is set against
    // the raw runs just before and just after it, and the ratio is the median over the runs.
    let loaded = crate::registry().load(scene).map_err(|e| e.to_string())?;
    let plan = ferroclimb::plan(&loaded.scene)
        .into_iter()
        .next()
        .ok_or("the scene has no run")?;
    outln!(
        "\nthe framework (`{}`: its simulator and controller processes in lockstep) {runs} times, each between two raw iceoryx2 runs:",
        plan.name
    );
    let (mut all_framework, mut all_raw) = (Vec::new(), iox.clone());
    let (mut ratios, mut transport_ratios, mut works) = (Vec::new(), Vec::new(), Vec::new());
    let mut before = median(&iox);
    for run in 1..=runs {
        let (framework, work) = framework_run(scene, &plan.name, run, &pin)?;
        let after_run = raw_iox(rounds, &pin)?;
        let (f, after) = (median(&framework), median(&after_run));
        let raw = (before + after) / 2.0;
        ratios.push(f / raw);
        let work_text = match work {
            Some(w) => {
                works.push(w);
                // Medians do not subtract exactly; this is the transport's share to within
                // the spread.
                transport_ratios.push((f / 1e3 - w) / (raw / 1e3));
                format!("; the controller's work {w:.2} µs")
            }
            None => String::new(),
        };
        outln!(
            "  run {run}: raw {:.2} µs, framework {:.2} µs, raw {:.2} µs → {:.2}× their mean{work_text}",
            before / 1e3,
            f / 1e3,
            after / 1e3,
            f / raw
        );
        all_framework.extend(framework);
        all_raw.extend(after_run);
        before = after;
    }
    outln!("framework tick sim ↔ ctrl (`{}`): {}", plan.name, stats(all_framework));
    outln!("raw iceoryx2, every run:           {}", stats(all_raw));
    outln!(
        "  ratio of medians, framework / raw iceoryx2 either side of it: {:.2}× (median of {runs} runs; {:.2}–{:.2}×), Unix socket / raw iceoryx2 = {:.2}×",
        median_of(&ratios),
        ratios.iter().copied().fold(f64::INFINITY, f64::min),
        ratios.iter().copied().fold(0.0, f64::max),
        median(&uds) / median(&iox)
    );
    outln!(
        "  (the framework's round trip includes the controller's ECS tick up to its command; raw iceoryx2 does none)"
    );
    if !works.is_empty() {
        outln!(
            "  the controller's work per tick (state received → command sent; its median, rounded up by at most 6 %): {:.2} µs; the framework without it: {:.2}× raw iceoryx2 (median of {} runs)",
            median_of(&works),
            median_of(&transport_ratios),
            works.len()
        );
    }

    // A 1 MiB camera frame each way, the producer writing every pixel: zero-copy iceoryx2
    // (written in place in shared memory) against the same bytes through a Unix socket.
    let frames = (rounds / 10).max(100);
    outln!(
        "\ncamera frame {} B, producer writes every pixel, {frames} round trips each",
        camera::FRAME_BYTES
    );
    let topics = TopicSet::unique("bench-camera");
    let prefix = topics.prefix().to_string();
    let node = open_node("ferroclimb-bench-camera").map_err(|e| e.to_string())?;
    let command = subscriber::<ActuatorCommand>(&node, &topics, &COMMAND).map_err(|e| e.to_string())?;
    let publisher = camera::publisher(&node, &topics).map_err(|e| e.to_string())?;
    pin(1);
    let echo = spawn(&["echo", "camera", "--prefix", &prefix, "--rounds", &frames.to_string()]);
    pin(0);
    let mut echo = echo?;
    wait_line(&mut echo)?;
    let mut cam = Vec::with_capacity(frames as usize);
    for k in 0..frames {
        let t0 = Instant::now();
        let header = camera::CameraHeader {
            seq: k,
            stamp_ns: 0,
            exposed: k,
            delivered: k,
            width: 1024,
            height: 1024,
            stride: 1024,
            encoding: camera::MONO8,
        };
        camera::send_frame(&publisher, header, |i| pixel(k, i))?;
        let got =
            ferroclimb_bridge::await_seq(&command, |c: &ActuatorCommand| c.seq, k, Duration::from_secs(10), || {})?;
        match got {
            Some(c) if c.joint_hold_mask == u32::from(pixel(k, camera::FRAME_BYTES - 1)) => {}
            Some(_) => return Err(format!("frame {k} arrived with the wrong pixels")),
            None => return Err(format!("no answer to frame {k}")),
        }
        cam.push(t0.elapsed().as_nanos() as u64);
    }
    let _ = echo.wait();
    outln!("iceoryx2 zero-copy, polling:       {}", stats(cam.clone()));
    let uds_cam = uds_ping_pong(frames, camera::FRAME_BYTES, &pin, |k, buf| buf.fill(pixel(k, 0)))?;
    outln!("Unix socket, blocking:             {}", stats(uds_cam.clone()));
    outln!(
        "  ratio of medians: Unix socket / iceoryx2 = {:.1}×",
        median(&uds_cam) / median(&cam)
    );
    Ok(())
}
