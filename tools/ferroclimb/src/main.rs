//! `ferroclimb`: the command-line tool with ferroclimb's own plugin kinds.

fn main() -> std::process::ExitCode {
    ferroclimb_cli::Cli::new().run()
}
