//! `ferroclimb-first-plugin`: ferroclimb's whole command-line tool, plus this crate's kinds.
//! `run`, `launch` (its processes are this binary again), `check`, `scene expand`, `kinds`,
//! `console` and `bench` all know `Kanayama`, `Odometry` and `LaggedDrive`.

fn main() -> std::process::ExitCode {
    ferroclimb_cli::Cli::new().with(ferroclimb_first_plugin::register).run()
}
