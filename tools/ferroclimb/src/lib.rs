//! `ferroclimb`'s command-line tool as a library: run, launch, check and expand scenes;
//! operate and inspect a deployment; benchmark the tick.
//!
//! A user's binary is the whole CLI plus their own plugin kinds:
//!
//! ```no_run
//! fn main() -> std::process::ExitCode {
//!     ferroclimb_cli::Cli::new()
//!         .with(|registry| {
//!             // registry.controller::<MyController>("Mine");
//!             let _ = registry;
//!         })
//!         .run()
//! }
//! ```
//!
//! `launch` starts the deployment's processes from the running executable, so every process
//! knows the same kinds. The CLI prints results on stdout; events go through `tracing` on
//! stderr (`RUST_LOG`). The arguments are `args`, each command a module of `cmd`; this file
//! only dispatches.

/// `println!` for a command's results: a closed pipe (`ferroclimb log info … | head`) ends
/// the output quietly instead of panicking as `println!` does (the process keeps SIGPIPE
/// ignored, so a peer's closed socket is an error and not a kill).
macro_rules! outln {
    () => {
        $crate::print_line(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::print_line(format_args!($($arg)*))
    };
}

mod args;
mod cmd;
pub mod http;

use std::{process::ExitCode, sync::OnceLock};

use args::{Args, Command, EmulateCommand, LogCommand, SceneCommand, TopicCommand};
use clap::Parser;
use ferroclimb::{Registry, scene::kind::Slot};

/// The registry of this process, set once by [`Cli::run`].
static REGISTRY: OnceLock<Registry> = OnceLock::new();

/// The kinds this process knows (ferroclimb's own until [`Cli::run`] sets the binary's).
pub(crate) fn registry() -> &'static Registry {
    REGISTRY.get_or_init(Registry::paper)
}

/// The command-line tool with a registry of plugin kinds.
pub struct Cli {
    registry: Registry,
}

impl Default for Cli {
    fn default() -> Self {
        Self::new()
    }
}

impl Cli {
    /// The CLI with ferroclimb's own kinds ([`Registry::paper`]).
    pub fn new() -> Self {
        Self {
            registry: Registry::paper(),
        }
    }

    /// The CLI with exactly the kinds of `registry`.
    pub fn with_registry(registry: Registry) -> Self {
        Self { registry }
    }

    /// Adds kinds: `register` receives the registry (e.g. `|r| { r.controller::<K>("K"); }`).
    pub fn with(mut self, register: impl FnOnce(&mut Registry)) -> Self {
        register(&mut self.registry);
        self
    }

    /// Parses the process's arguments and runs the command; the exit code is the command's.
    pub fn run(self) -> ExitCode {
        self.run_from(std::env::args_os())
    }

    /// Runs the command given by `args` (the first is the program name).
    pub fn run_from<I, T>(self, args: I) -> ExitCode
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        // Several calls in one process (tests) keep the first registry's kinds.
        let _ = tracing_subscriber::fmt()
            .with_env_filter(
                tracing_subscriber::EnvFilter::try_from_default_env()
                    .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
            )
            .with_writer(std::io::stderr)
            // Colour codes only for a terminal: piped or redirected logs stay plain text.
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init();
        if let Err(e) = self.registry.check_api() {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
        let _ = REGISTRY.set(self.registry);
        let args = match Args::try_parse_from(args) {
            Ok(a) => a,
            Err(e) => {
                let _ = e.print();
                return if e.use_stderr() {
                    ExitCode::from(2)
                } else {
                    ExitCode::SUCCESS
                };
            }
        };
        let result = match args.command {
            // A process of a deployment reports its own exit code to the launcher.
            Command::Process {
                role,
                scene,
                run,
                prefix,
                name,
                out,
                timeout_ms,
                without_logger,
            } => {
                return cmd::launch::process(cmd::launch::ProcessArgs {
                    role: &role,
                    path: &scene,
                    run: &run,
                    prefix: &prefix,
                    name,
                    out,
                    timeout_ms,
                    without_logger,
                });
            }
            command => dispatch(command),
        };
        match result {
            Ok(()) => ExitCode::SUCCESS,
            Err(message) => {
                eprintln!("error: {message}");
                ExitCode::FAILURE
            }
        }
    }
}

/// The kinds a scene may name with this binary, one slot per line.
fn kinds() -> Result<(), String> {
    let r = registry();
    let mut text = String::new();
    for (slot, key) in [
        (Slot::Controller, "controllers"),
        (Slot::Backend, "backend"),
        (Slot::Sensor, "sensors"),
    ] {
        let names = r.names(slot);
        let names = if names.is_empty() {
            "(none)".to_string()
        } else {
            names.join(", ")
        };
        text.push_str(&format!("{key:<12} {names}\n"));
    }
    text.push_str(&format!("plugin API   {}\n", ferroclimb::PLUGIN_API));
    print_out(&text)
}

/// Runs one command; an error is the message the user sees after `error: `.
fn dispatch(command: Command) -> Result<(), String> {
    match command {
        Command::Run { scene, out } => cmd::run::run(&scene, out),
        Command::Check { scene } => cmd::check::run(&scene),
        Command::Scene {
            command: SceneCommand::Expand { scene },
        } => cmd::check::expand(&scene),
        Command::Launch {
            scene,
            out,
            timeout_ms,
            prefix,
        } => cmd::launch::launch(&scene, out, timeout_ms, prefix.as_deref()),
        Command::Process { .. } => unreachable!("handled by Cli::run_from"),
        Command::Kinds => kinds(),
        Command::Urdf { scene } => cmd::urdf::run(&scene),
        Command::Reset { prefix } => cmd::reset::run(&prefix),
        Command::Sweep(o) => cmd::sweep::sweep(o),
        Command::Tune(o) => cmd::tune::tune(o),
        Command::Station(o) => cmd::station::run(o),
        Command::Replay(o) => cmd::replay::replay(o),
        Command::Soak {
            scene,
            minutes,
            emulate,
            out,
        } => cmd::soak::soak(&scene, minutes, emulate, &out),
        Command::Chaos {
            scene,
            kills,
            seed,
            emulate,
            out,
        } => cmd::soak::chaos(&scene, kills, seed, emulate, &out),
        Command::Top {
            prefix,
            window_ms,
            watch,
        } => cmd::top::run(prefix, std::time::Duration::from_millis(window_ms), watch),
        Command::Emulate {
            command:
                EmulateCommand::Drives {
                    scene,
                    bind,
                    silent_after_ms,
                },
        } => cmd::emulate::drives(&scene, bind, silent_after_ms),
        Command::Console {
            scene,
            port,
            bind,
            foxglove_port,
            no_foxglove,
            out,
            token_file,
            allow_origin,
            station,
            station_users,
            station_timeout_ms,
            robot,
            credentials,
        } => cmd::console_remote::check_station(&station, station_users.is_some()).and_then(|()| {
            cmd::console::serve(cmd::console::Serve {
                scene,
                bind: bind.unwrap_or(([127, 0, 0, 1], port).into()),
                foxglove: (!no_foxglove && robot.is_empty()).then(|| ([127, 0, 0, 1], foxglove_port).into()),
                out,
                token_file,
                allow_origins: allow_origin,
                station: (!station.is_empty()).then_some(cmd::console_remote::RobotSide {
                    listen: station,
                    users: station_users,
                    station_timeout_ms,
                    freshness_ms: 1000,
                }),
                robot: (!robot.is_empty()).then_some((robot, credentials)),
            })
        }),
        Command::Bench { scene, runs } => cmd::bench::run(&scene, runs),
        Command::BenchIpc { scene, rounds, runs } => cmd::bench_ipc::run(&scene, rounds, runs),
        Command::BenchLink { seconds } => cmd::bench_link::run(seconds),
        Command::BenchWake { seconds, period_us } => cmd::bench_wake::run(seconds, period_us),
        Command::BenchModbus { scene, rounds } => cmd::bench_modbus::run(&scene, rounds),
        Command::Echo {
            kind,
            prefix,
            path,
            rounds,
            bytes,
        } => cmd::bench_ipc::echo(&kind, prefix, path, rounds, bytes),
        Command::Log {
            command: LogCommand::Info { file },
        } => cmd::log::info(&file),
        Command::Log {
            command: LogCommand::Csv { file, topic },
        } => cmd::log::csv(&file, &topic),
        Command::Log {
            command:
                LogCommand::Record {
                    prefix,
                    out,
                    state_every,
                    idle_ms,
                    scene,
                    run,
                    split_every_s,
                },
        } => cmd::log::record(
            &prefix,
            &out,
            (state_every, split_every_s),
            idle_ms,
            scene.as_deref(),
            run.as_deref(),
        ),
        Command::Topic {
            command:
                TopicCommand::Echo {
                    topic,
                    prefix,
                    count,
                    idle_ms,
                },
        } => cmd::log::echo(&topic, prefix, count, idle_ms),
    }
}

/// Writes one line to stdout for [`outln!`]: a closed pipe is not an error, and any other
/// failure to write is said once on the log (the command's files are its results).
fn print_line(line: std::fmt::Arguments) {
    use std::io::Write;
    static TOLD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_fmt(line).and_then(|()| out.write_all(b"\n"))
        && e.kind() != std::io::ErrorKind::BrokenPipe
        && !TOLD.swap(true, std::sync::atomic::Ordering::Relaxed)
    {
        tracing::error!("cannot write to stdout: {e}");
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
