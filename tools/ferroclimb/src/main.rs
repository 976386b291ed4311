//! `ferroclimb`: run, check and expand scenes, and benchmark the tick.
//!
//! The CLI prints results on stdout; events go through `tracing` on stderr (`RUST_LOG`).

mod bench;
mod bench_ipc;
mod bench_modbus;
mod top;

use std::{path::PathBuf, process::ExitCode};

use clap::{Parser, Subcommand};
mod launch;

use ferroclimb::{
    FinishedRun,
    report::{self, ControllerMetrics},
    scene::{self, LoadedScene},
};

#[derive(Parser)]
#[command(name = "ferroclimb", version, about = "Run and inspect ferroclimb scenes")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every controller of a scene and write CSVs, metrics.json and plots.
    Run {
        /// The scene file.
        scene: PathBuf,
        /// Output folder (default: the scene's run.output, else out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the scene as the processes of its deployment section (default: logger, controller
    /// and simulator per run) joined by iceoryx2, and write the same outputs as `run`.
    Launch {
        /// The scene file.
        scene: PathBuf,
        /// Output folder (default as for `run`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Longest wait for a peer's message, ms (default: the deployment's link_timeout_ms).
        #[arg(long)]
        timeout_ms: Option<u64>,
    },
    /// One process of a launched deployment (started by `launch`, or by hand to restart one).
    #[command(hide = true)]
    Process {
        /// `sim`, `ctrl` or `log`.
        role: String,
        /// The scene file.
        scene: PathBuf,
        /// The planned run this process plays a part of.
        #[arg(long)]
        run: String,
        /// The deployment's topic prefix.
        #[arg(long)]
        prefix: String,
        /// The process's name in status and heartbeats (default: the role).
        #[arg(long)]
        name: Option<String>,
        /// Where the controller writes its trace and weights.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Longest wait for a peer's message, ms (default: the deployment's link_timeout_ms).
        #[arg(long)]
        timeout_ms: Option<u64>,
    },
    /// Ask every process of a running deployment to leave its safe state. The backend then
    /// waits for a command produced after the reset before it moves again.
    Reset {
        /// The deployment's prefix (`<scene>/<run>/<launcher pid>` for `launch`).
        #[arg(long)]
        prefix: String,
    },
    /// Check a scene: parse, resolve includes, validate.
    Check {
        /// The scene file.
        scene: PathBuf,
    },
    /// Scene tools.
    Scene {
        #[command(subcommand)]
        command: SceneCommand,
    },
    /// Serve the operator console: a web page to set the preset path and speed, start, pause,
    /// stop and reset runs and watch the robot live; Foxglove's WebSocket protocol beside it.
    Console {
        /// The scene whose robot and controller the runs use.
        #[arg(default_value = "scenes/console.ron")]
        scene: PathBuf,
        /// Port on 127.0.0.1 (0 picks a free one).
        #[arg(long, default_value_t = 8080)]
        port: u16,
        /// Serve on this address instead of loopback (e.g. 0.0.0.0:8080): the page can start
        /// and stop the robot, so only on a network you trust.
        #[arg(long)]
        bind: Option<std::net::SocketAddr>,
        /// Port on 127.0.0.1 for Foxglove's WebSocket protocol (0 picks a free one).
        #[arg(long, default_value_t = 8765)]
        foxglove_port: u16,
        /// Do not serve Foxglove.
        #[arg(long)]
        no_foxglove: bool,
        /// Where runs write their outputs.
        #[arg(long, default_value = "out/console")]
        out: PathBuf,
    },
    /// Stand in for hardware on this machine.
    Emulate {
        #[command(subcommand)]
        command: EmulateCommand,
    },
    /// Benchmark the link: the framework's closed-loop tick between processes, a raw iceoryx2
    /// ping-pong and a Unix-socket ping-pong (build with --release).
    BenchIpc {
        /// The scene whose first run is launched for the framework's tick.
        #[arg(default_value = "scenes/paper_platform.ron")]
        scene: PathBuf,
        /// Round trips of each ping-pong.
        #[arg(long, default_value_t = 20_000)]
        rounds: u64,
    },
    /// Benchmark the hardware adapter's Modbus TCP over loopback against the emulated drives:
    /// a raw tokio-modbus round trip, one tick's I/O for every unit (shared connection and
    /// one per unit), and the highest control rate held (build with --release).
    BenchModbus {
        /// A scene with a Hardware(...) backend.
        #[arg(default_value = "scenes/paper_platform_hw.ron")]
        scene: PathBuf,
        /// Ticks of each timing.
        #[arg(long, default_value_t = 5_000)]
        rounds: u64,
    },
    /// The far end of a `bench-ipc` ping-pong (started by it).
    #[command(hide = true)]
    Echo {
        /// `iox`, `camera` or `uds`.
        kind: String,
        /// Topic prefix (iox, camera).
        #[arg(long)]
        prefix: Option<String>,
        /// Socket path (uds).
        #[arg(long)]
        path: Option<PathBuf>,
        /// Round trips.
        #[arg(long)]
        rounds: u64,
        /// Bytes of each message (uds).
        #[arg(long, default_value_t = 0)]
        bytes: usize,
    },
    /// Processes (mode, heartbeat, fault) and topic rates of running deployments.
    Top {
        /// One deployment's prefix (default: every deployment in shared memory).
        #[arg(long)]
        prefix: Option<String>,
        /// Sampling window, ms.
        #[arg(long, default_value_t = 1000)]
        window_ms: u64,
        /// Repeat until interrupted.
        #[arg(long)]
        watch: bool,
    },
    /// Live topics of a running deployment.
    Topic {
        #[command(subcommand)]
        command: TopicCommand,
    },
    /// Read MCAP logs written by `launch`.
    Log {
        #[command(subcommand)]
        command: LogCommand,
    },
    /// Benchmark the control tick and a whole run (build with --release).
    Bench {
        /// The scene whose first controller is benchmarked.
        #[arg(default_value = "scenes/paper_platform.ron")]
        scene: PathBuf,
        /// Repetitions of the whole-run benchmarks.
        #[arg(long, default_value_t = 30)]
        runs: usize,
    },
}

#[derive(Subcommand)]
enum TopicCommand {
    /// Print a topic's messages as JSON lines.
    Echo {
        /// state, command, status, heartbeat or reset.
        topic: String,
        /// The deployment's prefix (`<scene>/<run>/<launcher pid>` for `launch`).
        #[arg(long)]
        prefix: String,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Stop after this long without a message, ms.
        #[arg(long, default_value_t = 2000)]
        idle_ms: u64,
    },
}

#[derive(Subcommand)]
enum LogCommand {
    /// Topics, message counts, rates and duration of a log.
    Info {
        /// The MCAP file.
        file: PathBuf,
    },
    /// One topic of a log as CSV.
    Csv {
        /// The MCAP file.
        file: PathBuf,
        /// The topic (state, command, status, heartbeat, reset).
        topic: String,
    },
}

#[derive(Subcommand)]
enum EmulateCommand {
    /// Serve the scene's drive register map over Modbus with emulated motors and platform
    /// kinematics, until Ctrl-C.
    Drives {
        /// A scene with a Hardware(...) backend.
        scene: PathBuf,
        /// Address to serve on (default: the scene's link address; port 0 picks a free one).
        #[arg(long)]
        bind: Option<std::net::SocketAddr>,
    },
}

#[derive(Subcommand)]
enum SceneCommand {
    /// Print the scene with includes inlined and every default written out.
    Expand {
        /// The scene file.
        scene: PathBuf,
    },
}

/// Serves the console until Ctrl-C or SIGTERM.
fn console(
    scene: PathBuf,
    bind: std::net::SocketAddr,
    foxglove: Option<std::net::SocketAddr>,
    out: PathBuf,
) -> Result<(), String> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let options = ferroclimb_console::ConsoleOptions {
        scene,
        bind,
        foxglove,
        exe,
        work_dir: out,
    };
    ferroclimb_console::serve(options, stop, |page, fox| {
        println!("console on http://{page}/");
        if let Some(f) = fox {
            println!("foxglove on ws://{f}/");
        }
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
    })
}

/// Serves the scene's drives until Ctrl-C or SIGTERM.
fn emulate_drives(path: &std::path::Path, bind: Option<std::net::SocketAddr>) -> Result<(), String> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let (drives, robot, address, framing) = ferroclimb_emulator::from_scene(&loaded.scene)?;
    let bind = bind.unwrap_or(address);
    let emulator = ferroclimb_emulator::Emulator::start(&drives, robot, bind, framing)
        .map_err(|e| format!("cannot serve on {bind}: {e}"))?;
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).map_err(|e| e.to_string())?;
    println!(
        "emulating {} wheel drives, {} lift-leg actuators and a localiser (unit {}) on {} ({framing:?}); Ctrl-C stops",
        drives.wheels.len(),
        drives.legs.len(),
        drives.localiser.unit,
        emulator.addr()
    );
    use std::io::Write as _;
    let _ = std::io::stdout().flush();
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    drop(emulator);
    Ok(())
}

/// Publishes one `Reset` on the deployment's reset topic, then waits up to 2 s for the
/// processes that were in their safe state to report running again; says which did not.
fn reset(prefix: &str) -> Result<(), String> {
    use ferroclimb::ipc::{
        Reset, Status, Text, TopicSet,
        messages::mode,
        node,
        topics::{RESET, STATUS},
    };
    use std::{collections::BTreeMap, time::Duration};
    let topics = TopicSet::new(prefix);
    let n = node::open_node("ferroclimb-reset").map_err(|e| e.to_string())?;
    let status = node::subscriber::<Status>(&n, &topics, &STATUS).map_err(|e| e.to_string())?;
    let publisher = node::publisher::<Reset>(&n, &topics, &RESET).map_err(|e| e.to_string())?;
    let mut latest: BTreeMap<String, Status> = BTreeMap::new();
    let drain = |latest: &mut BTreeMap<String, Status>| {
        while let Ok(Some(s)) = status.receive() {
            latest.insert(s.process.as_str().to_string(), *s);
        }
    };
    // Status keeps one sample of history per process: the mode each is in now.
    std::thread::sleep(Duration::from_millis(20));
    drain(&mut latest);
    let stamp_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let by = format!("ferroclimb reset (pid {})", std::process::id());
    let message = Reset {
        seq: 0,
        stamp_ns,
        by: Text::new(&by),
    };
    // The topic keeps no history (a process started later must not act on it), so the reset
    // reaches the processes running now, or nobody.
    let delivered = publisher.send_copy(message).map_err(|e| format!("{e:?}"))?;
    if delivered == 0 {
        return Err(format!(
            "no process listens on {}; is the deployment running?",
            topics.service_name(&RESET)
        ));
    }
    // Keep the publisher alive until the processes have taken the sample: a sample whose
    // publisher is gone is never received.
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(10));
        drain(&mut latest);
        if latest.values().all(|s| s.mode == mode::RUNNING) && start.elapsed() > Duration::from_millis(200) {
            break;
        }
    }
    println!(
        "reset sent to {delivered} subscriber(s) of {}",
        topics.service_name(&RESET)
    );
    let mut held = Vec::new();
    for (name, s) in &latest {
        if s.mode == mode::RUNNING {
            println!("  {name:<12} running");
        } else {
            println!("  {name:<12} safe hold: {}", s.fault.as_str());
            held.push(format!("`{name}` ({})", s.fault.as_str()));
        }
    }
    if held.is_empty() {
        Ok(())
    } else {
        Err(format!("still in the safe state after 2 s: {}", held.join(", ")))
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        // Colour codes only for a terminal: piped or redirected logs stay plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run { scene, out } => run(&scene, out),
        Command::Check { scene } => check(&scene),
        Command::Launch { scene, out, timeout_ms } => launch::launch(&scene, out, timeout_ms),
        Command::Process {
            role,
            scene,
            run,
            prefix,
            name,
            out,
            timeout_ms,
        } => {
            return launch::process(launch::ProcessArgs {
                role: &role,
                path: &scene,
                run: &run,
                prefix: &prefix,
                name,
                out,
                timeout_ms,
            });
        }
        Command::Reset { prefix } => reset(&prefix),
        Command::Top {
            prefix,
            window_ms,
            watch,
        } => top::run(prefix, std::time::Duration::from_millis(window_ms), watch),
        Command::Scene {
            command: SceneCommand::Expand { scene },
        } => scene::load(&scene)
            .map_err(|e| e.to_string())
            .and_then(|s| print_out(&scene::expand(&s.scene))),
        Command::Emulate {
            command: EmulateCommand::Drives { scene, bind },
        } => emulate_drives(&scene, bind),
        Command::Console {
            scene,
            port,
            bind,
            foxglove_port,
            no_foxglove,
            out,
        } => console(
            scene,
            bind.unwrap_or(([127, 0, 0, 1], port).into()),
            (!no_foxglove).then(|| ([127, 0, 0, 1], foxglove_port).into()),
            out,
        ),
        Command::Bench { scene, runs } => bench::run(&scene, runs),
        Command::BenchIpc { scene, rounds } => bench_ipc::run(&scene, rounds),
        Command::BenchModbus { scene, rounds } => bench_modbus::run(&scene, rounds),
        Command::Echo {
            kind,
            prefix,
            path,
            rounds,
            bytes,
        } => match kind.as_str() {
            "iox" => bench_ipc::echo_iox(&prefix.unwrap_or_default(), rounds),
            "camera" => bench_ipc::echo_camera(&prefix.unwrap_or_default(), rounds),
            "uds" => bench_ipc::echo_uds(&path.unwrap_or_default(), rounds, bytes),
            other => Err(format!("unknown echo `{other}`; expected iox, camera or uds")),
        },
        Command::Log {
            command: LogCommand::Info { file },
        } => log_info(&file),
        Command::Topic {
            command:
                TopicCommand::Echo {
                    topic,
                    prefix,
                    count,
                    idle_ms,
                },
        } => {
            let topics = ferroclimb::ipc::TopicSet::new(prefix);
            let idle = std::time::Duration::from_millis(idle_ms);
            ferroclimb_logger::echo(&topics, &topic, count, idle, |line| println!("{line}"))
                .map(|_| ())
                .map_err(|e| e.to_string())
        }
        Command::Log {
            command: LogCommand::Csv { file, topic },
        } => ferroclimb_logger::csv(&file, &topic)
            .map_err(|e| e.to_string())
            .and_then(|t| print_out(&t)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Writes `text` to stdout; a closed pipe (`… | head`) is not an error.
fn print_out(text: &str) -> Result<(), String> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("cannot write to stdout: {e}")),
        _ => Ok(()),
    }
}

fn log_info(path: &std::path::Path) -> Result<(), String> {
    let info = ferroclimb_logger::info(path).map_err(|e| e.to_string())?;
    println!(
        "{}{}",
        path.display(),
        if info.truncated {
            " (cut short: read up to its last complete chunk)"
        } else {
            ""
        }
    );
    let (mut first, mut last) = (u64::MAX, 0u64);
    for (topic, t) in &info.topics {
        let span = (t.span_ns.1 - t.span_ns.0) as f64 * 1e-9;
        let rate = if span > 0.0 {
            (t.count.saturating_sub(1)) as f64 / span
        } else {
            0.0
        };
        println!("  {topic:<10} {:>8} messages  {rate:>10.1} Hz", t.count);
        first = first.min(t.span_ns.0);
        last = last.max(t.span_ns.1);
    }
    if first <= last {
        println!("  duration {:.3} s", (last - first) as f64 * 1e-9);
    }
    Ok(())
}

fn check(path: &std::path::Path) -> Result<(), String> {
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    println!(
        "ok: {}: scene `{}`, {} controller(s), {} ticks of {} s",
        path.display(),
        s.name,
        s.controllers.len(),
        ferroclimb::sim::ticks(s),
        s.run.dt
    );
    Ok(())
}

/// The output folder: `--out`, else the scene's `run.output`, else `out/<scene name>`.
pub(crate) fn output_dir(loaded: &LoadedScene, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| {
        let configured = &loaded.scene.run.output;
        if configured.is_empty() {
            PathBuf::from("out").join(&loaded.scene.name)
        } else {
            PathBuf::from(configured)
        }
    })
}

/// A finished `ferroclimb run`: the scene, each controller's run and the files written.
pub(crate) struct Executed {
    loaded: LoadedScene,
    runs: Vec<FinishedRun>,
    outputs: report::Outputs,
    dir: PathBuf,
}

/// Loads the scene, runs every controller in this process and writes the outputs.
pub(crate) fn execute(path: &std::path::Path, out: Option<PathBuf>) -> Result<Executed, String> {
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let dir = output_dir(&loaded, out);
    tracing::info!(scene = %loaded.scene.name, out = %dir.display(), "running");
    let runs = ferroclimb::run_scene(&loaded.scene).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    for r in &runs {
        save_weights(&dir, r)?;
    }
    write(loaded, dir, runs)
}

/// Learned CNN weights, so a later scene can start from them (`init: File(...)`).
fn save_weights(dir: &std::path::Path, r: &FinishedRun) -> Result<(), String> {
    if let Some((shape, weights)) = &r.learned {
        let path = dir.join(format!("{}_weights.ron", r.name));
        report::csv::write_atomic(&path, scene::weights::weights_text(weights, shape).as_bytes())
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Writes the CSVs, metrics.json, plots and the expanded scene for finished runs.
fn write(loaded: LoadedScene, dir: PathBuf, runs: Vec<FinishedRun>) -> Result<Executed, String> {
    let s = &loaded.scene;
    let g = scene::spawn::surface_gravity(s);
    let outputs = report::write_outputs(
        &dir,
        &s.name,
        s.run.dt.get(),
        s.robot.body.centroid_offset.get(),
        &runs,
        &scene::expand(s),
        [g.x, g.y, g.z],
    )
    .map_err(|e| e.to_string())?;
    Ok(Executed {
        loaded,
        runs,
        outputs,
        dir,
    })
}

fn run(path: &std::path::Path, out: Option<PathBuf>) -> Result<(), String> {
    print_summary(execute(path, out)?)
}

/// What `run` and `launch` print: a line per run, the claims, and the faults as the error.
fn print_summary(executed: Executed) -> Result<(), String> {
    let Executed {
        loaded,
        runs,
        outputs,
        dir,
    } = executed;
    let s = &loaded.scene;
    println!("scene `{}`: {} run(s), output in {}", s.name, runs.len(), dir.display());
    let show = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.3} s"));
    let num = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.2e}"));
    for r in &runs {
        match &outputs.controllers[&r.name] {
            ControllerMetrics::Platform(m) => {
                let st = |sig: &str| show(m.settling_at(sig, 0.01).and_then(report::Settling::time));
                println!(
                    "  {:<24} {} ticks, t(|e|<0.01): x_e {}, y_e {}, θ_e {}; d̂ end {:.5} m; HFrms>50Hz v {:.2e}, ω {:.2e}",
                    r.name,
                    m.ticks,
                    st("x_e"),
                    st("y_e"),
                    st("theta_e"),
                    m.d_hat_final.unwrap_or(f64::NAN),
                    m.hf_rms_above_50hz["v"],
                    m.hf_rms_above_50hz["omega"],
                );
            }
            ControllerMetrics::Arm(m) => println!(
                "  {:<24} {} ticks, t(max|e|<0.01) {}, t(max|e|<0.001) {}; max|e| on [0,0.5] s {}, after 0.5 s {}, after 1 s {}; \
                 RMS e [1,10] s {} / {}; TV τ [1,10] s {} / {}",
                r.name,
                m.ticks,
                show(m.settling_at("e", 0.01)),
                show(m.settling_at("e", 0.001)),
                num(m.max_error_until_0_5s),
                num(m.max_error_after_0_5s),
                num(m.max_error_after_1s),
                num(m.rms_error_1_10s["e2"]),
                num(m.rms_error_1_10s["e3"]),
                num(m.total_variation_tau_1_10s["tau2"]),
                num(m.total_variation_tau_1_10s["tau3"]),
            ),
        }
        if let Some(c) = outputs.crossing.get(&r.name) {
            let physics = format!(
                "max slip down {:.1} mm; max gap on the wall {:.1} mm; max lift {:.1} mm",
                c.max_slip_down_m * 1e3,
                c.max_gap_on_wall_m * 1e3,
                c.max_lift_m * 1e3
            );
            match c.min_adhesion_margin {
                Some(margin) => {
                    let crossed = match c.crossing_time_s {
                        Some(t) if c.crossings > 0 => {
                            format!("{} obstacle(s) crossed, the first in {t:.3} s", c.crossings)
                        }
                        _ => "no obstacle crossed".to_string(),
                    };
                    println!(
                        "  {:<24} crossing: {crossed}; min adhesion margin {margin:.2}; {physics}; ends {}",
                        "", c.final_phase
                    );
                }
                None => println!("  {:<24} physics: {physics}", ""),
            }
        }
    }
    if !outputs.claims.is_empty() {
        println!();
        print!("{}", report::table(&outputs.claims));
    }
    let faults: Vec<String> = runs
        .iter()
        .filter_map(|r| r.fault.as_ref().map(|f| format!("controller `{}`: {f}", r.name)))
        .collect();
    if faults.is_empty() {
        Ok(())
    } else {
        Err(faults.join("; "))
    }
}
