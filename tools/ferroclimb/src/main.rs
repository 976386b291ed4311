//! `ferroclimb`: run, launch, check and expand scenes; operate and inspect a deployment;
//! benchmark the tick.
//!
//! The CLI prints results on stdout; events go through `tracing` on stderr (`RUST_LOG`). The
//! arguments are `args`, each command a module of `cmd`; this file only dispatches.

mod args;
mod cmd;

use std::process::ExitCode;

use args::{Cli, Command, EmulateCommand, LogCommand, SceneCommand, TopicCommand};
use clap::Parser;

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
    let result = match Cli::parse().command {
        // A process of a deployment reports its own exit code to the launcher.
        Command::Process {
            role,
            scene,
            run,
            prefix,
            name,
            out,
            timeout_ms,
        } => {
            return cmd::launch::process(cmd::launch::ProcessArgs {
                role: &role,
                path: &scene,
                run: &run,
                prefix: &prefix,
                name,
                out,
                timeout_ms,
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

/// Runs one command; an error is the message the user sees after `error: `.
fn dispatch(command: Command) -> Result<(), String> {
    match command {
        Command::Run { scene, out } => cmd::run::run(&scene, out),
        Command::Check { scene } => cmd::check::run(&scene),
        Command::Scene {
            command: SceneCommand::Expand { scene },
        } => cmd::check::expand(&scene),
        Command::Launch { scene, out, timeout_ms } => cmd::launch::launch(&scene, out, timeout_ms),
        Command::Process { .. } => unreachable!("handled by main"),
        Command::Reset { prefix } => cmd::reset::run(&prefix),
        Command::Top {
            prefix,
            window_ms,
            watch,
        } => cmd::top::run(prefix, std::time::Duration::from_millis(window_ms), watch),
        Command::Emulate {
            command: EmulateCommand::Drives { scene, bind },
        } => cmd::emulate::drives(&scene, bind),
        Command::Console {
            scene,
            port,
            bind,
            foxglove_port,
            no_foxglove,
            out,
        } => cmd::console::serve(
            scene,
            bind.unwrap_or(([127, 0, 0, 1], port).into()),
            (!no_foxglove).then(|| ([127, 0, 0, 1], foxglove_port).into()),
            out,
        ),
        Command::Bench { scene, runs } => cmd::bench::run(&scene, runs),
        Command::BenchIpc { scene, rounds } => cmd::bench_ipc::run(&scene, rounds),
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

/// Writes `text` to stdout; a closed pipe (`… | head`) is not an error.
fn print_out(text: &str) -> Result<(), String> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("cannot write to stdout: {e}")),
        _ => Ok(()),
    }
}
