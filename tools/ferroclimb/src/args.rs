//! The command line: every command and its options, as clap parses them.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "ferroclimb", version, about = "Run and inspect ferroclimb scenes")]
pub(crate) struct Args {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// List the plugin kinds a scene may name with this binary.
    Kinds,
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
        /// Topic prefix of the deployment, each run under `<prefix>/<run>` (default: a fresh
        /// one no other process can guess, `<scene>/<run>/<pid>-<64 random bits>`). Refused if
        /// any process already holds a service under it.
        #[arg(long)]
        prefix: Option<String>,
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
        /// The deployment's logger is not started (a benchmark of the link alone): the backend
        /// does not wait for it.
        #[arg(long)]
        without_logger: bool,
    },
    /// Ask every process of a running deployment to leave its safe state. The backend then
    /// waits for a command produced after the reset before it moves again.
    Reset {
        /// The deployment's prefix (`<scene>/<run>/<launcher pid>` for `launch`).
        #[arg(long)]
        prefix: String,
    },
    /// Print the scene's robot as URDF (chassis, legs, wheels, magnets, the arm, the torch).
    Urdf {
        /// The scene file.
        scene: PathBuf,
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
        /// Read the console's token from this file instead of making a fresh one (at least
        /// 16 characters; every API request and the Foxglove WebSocket must carry it).
        #[arg(long)]
        token_file: Option<PathBuf>,
        /// Also accept requests from this origin (e.g. https://app.foxglove.dev); repeatable.
        #[arg(long)]
        allow_origin: Vec<String>,
        /// Also answer operator stations on other machines over zenoh on this endpoint
        /// (e.g. tcp/0.0.0.0:7448); repeatable. Beyond loopback only with --station-users.
        #[arg(long)]
        station: Vec<String>,
        /// The file (mode 600) of `user:password` lines of the stations allowed in.
        #[arg(long)]
        station_users: Option<PathBuf>,
        /// The station's silence that stops the run, ms (the run then holds until the station,
        /// back, resets it).
        #[arg(long, default_value_t = 500)]
        station_timeout_ms: u64,
        /// Be the operator station of the robot whose console answers on this zenoh endpoint
        /// (`--station` there): the page is served here, every request goes to the robot's
        /// console; the scene is the robot's. Repeatable.
        #[arg(long, conflicts_with = "station")]
        robot: Vec<String>,
        /// The file (mode 600) holding this station's `user:password`.
        #[arg(long, requires = "robot")]
        credentials: Option<PathBuf>,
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
        /// Framework runs, each between two raw iceoryx2 runs.
        #[arg(long, default_value_t = 5)]
        runs: u32,
    },
    /// Benchmark the zenoh link: a state's latency from the robot's shared memory to the
    /// station's through the link and its mirror, against a raw zenoh put of the same bytes
    /// (build with --release).
    BenchLink {
        /// Seconds of 1 kHz states per measurement.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
    /// Benchmark this machine's wake-up: how late a thread wakes for periodic deadlines with
    /// `std::thread::sleep` at the normal policy, then with the wall-clock processes' own wait
    /// and real-time settings; the ticks over 1 ms, whether the thread was preempted in them,
    /// and the VM's steal time (build with --release; run as root for SCHED_FIFO).
    BenchWake {
        /// Seconds of each wait.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// The period, µs.
        #[arg(long, default_value_t = 1000)]
        period_us: u64,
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
    /// Run the scene again and again with values drawn from ranges (or on a grid), every
    /// sample a full run on every core: sweep.csv, summary.json, the worst sample as a scene
    /// (worst.ron) and a scatter plot per value. Ctrl-C stops it, keeping what finished.
    Sweep(crate::cmd::sweep::Sweep),
    /// Feed a log's states to a scene's controller (open loop) and compare its commands with
    /// the logged ones: bit-identical with the scene that made the log; per channel the
    /// difference a changed scene makes.
    Replay(crate::cmd::replay::Replay),
    /// Search a controller's gains with CMA-ES for the fastest settling (|e| < 0.01) that
    /// chatters no more than the scene's own gains, on every core; writes tuned.ron, tune.csv,
    /// the outputs of both scenes and prints the claims of both. Ctrl-C stops it after the
    /// generation running; --resume continues it.
    Tune(crate::cmd::tune::Tune),
    /// Be the operator station of a robot on another machine: mirror its deployment into this
    /// host's services over zenoh (authenticated) and send this host's operator commands and
    /// resets back, with the heartbeat whose loss makes the robot hold safe.
    Station(crate::cmd::station::Station),
    /// Run a wall-clock deployment for minutes and report deadline misses, watchdog trips,
    /// log messages published and recorded, and each process's memory growth (build with
    /// --release; not a test: it takes the time it runs).
    Soak {
        /// A wall-clock scene.
        scene: PathBuf,
        /// How long, minutes.
        #[arg(long, default_value_t = 10.0)]
        minutes: f64,
        /// Serve the scene's drives with `emulate drives` in a process beside it (hardware
        /// scenes).
        #[arg(long)]
        emulate: bool,
        /// Output folder of the run.
        #[arg(long, default_value = "out/soak")]
        out: PathBuf,
    },
    /// Kill a random process of a wall-clock deployment at a random time, again and again, and
    /// report the time to the safe state, stale commands applied, restarts and what was left in
    /// shared memory (build with --release).
    Chaos {
        /// A wall-clock scene.
        scene: PathBuf,
        /// How many kills (one short deployment each).
        #[arg(long, default_value_t = 20)]
        kills: u32,
        /// Seed of the victims and the kill times.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Serve the scene's drives with `emulate drives` in a process beside it.
        #[arg(long)]
        emulate: bool,
        /// Output folder (one sub-folder per kill).
        #[arg(long, default_value = "out/chaos")]
        out: PathBuf,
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
pub(crate) enum TopicCommand {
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
pub(crate) enum LogCommand {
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
    /// Record a running deployment's topics to MCAP until it falls silent: on a station, the
    /// mirror of a remote robot (`ferroclimb station`). It joins a running deployment, so a
    /// publisher's first message is where its log starts.
    Record {
        /// The deployment's prefix (on a station, the mirror's).
        #[arg(long)]
        prefix: String,
        /// The MCAP file to write.
        #[arg(long)]
        out: PathBuf,
        /// States come every N ticks (the robot link's `state_every`): gaps are counted in
        /// those steps.
        #[arg(long, default_value_t = 1)]
        state_every: u64,
        /// Stop after this long without a message, ms.
        #[arg(long, default_value_t = 3000)]
        idle_ms: u64,
        /// The robot's scene: the log also holds Foxglove's 3-D channels of its run.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// The run of `--scene` (default: its first).
        #[arg(long, requires = "scene")]
        run: Option<String>,
        /// Start a new file every N seconds of the deployment's clock (`out`, then
        /// `STEM.1.mcap`, …), which bounds the logger's memory on a long recording.
        #[arg(long)]
        split_every_s: Option<u32>,
    },
}

#[derive(Subcommand)]
pub(crate) enum EmulateCommand {
    /// Serve the scene's drive register map over Modbus with emulated motors and platform
    /// kinematics, until Ctrl-C.
    Drives {
        /// A scene with a Hardware(...) backend.
        scene: PathBuf,
        /// Address to serve on (default: the scene's link address; port 0 picks a free one).
        #[arg(long)]
        bind: Option<std::net::SocketAddr>,
        /// A drill: every unit stops answering this many ms after the first session began
        /// (a client enabled a drive), as on a cut bus, and stays silent.
        #[arg(long)]
        silent_after_ms: Option<u64>,
    },
}

#[derive(Subcommand)]
pub(crate) enum SceneCommand {
    /// Print the scene with includes inlined and every default written out.
    Expand {
        /// The scene file.
        scene: PathBuf,
    },
}
