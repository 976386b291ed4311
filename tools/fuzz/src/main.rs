//! `ferroclimb-fuzz [TARGET...] --inputs N --seed S`: hostile-input campaigns; prints a table
//! and each finding, exits 1 if any input panicked or was refused unclearly (3 on a hang).

use std::{path::PathBuf, process::ExitCode, time::Duration};

use clap::Parser;
use ferroclimb_fuzz::{campaign, targets};

#[derive(Parser)]
#[command(
    name = "ferroclimb-fuzz",
    about = "Hostile-input campaigns against ferroclimb's parsers"
)]
struct Args {
    /// Targets (default: all): scene, include-robot, include-drives, modbus, console, console-weld, foxglove, mcap.
    targets: Vec<String>,
    /// Inputs per target.
    #[arg(long, default_value_t = 10_000)]
    inputs: u64,
    /// Seed of the mutator.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// An input running longer than this is a hang, ms.
    #[arg(long, default_value_t = 5_000)]
    hang_ms: u64,
    /// The repository (its `scenes/`); default: the one this was built from.
    #[arg(long)]
    root: Option<PathBuf>,
    /// Print this many of the most frequent kinds of refusal per target.
    #[arg(long, default_value_t = 0)]
    show: usize,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let root = args
        .root
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")));
    let work = std::env::temp_dir();
    let names: Vec<String> = if args.targets.is_empty() {
        targets::NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        args.targets
    };
    println!("{}", campaign::HEADER);
    let mut clean = true;
    let mut notes = String::new();
    for name in &names {
        let mut target = match targets::by_name(name, &root, &work) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(2);
            }
        };
        let r = campaign::campaign(
            target.as_mut(),
            args.inputs,
            args.seed,
            Duration::from_millis(args.hang_ms),
            work.clone(),
        );
        println!("{}", campaign::row(&r));
        clean &= r.clean();
        for f in r.panics.iter().take(5) {
            notes += &format!(
                "{name}: PANIC {} on {} bytes: {:?}\n",
                f.what,
                f.input.len(),
                String::from_utf8_lossy(&f.input[..f.input.len().min(120)])
            );
        }
        for f in r.unclear.iter().take(5) {
            notes += &format!("{name}: UNCLEAR {}\n", f.what);
        }
        let mut kinds: Vec<_> = r.refusals.iter().collect();
        kinds.sort_by(|a, b| b.1.cmp(a.1));
        for (shape, n) in kinds.into_iter().take(args.show) {
            notes += &format!("{name}: {n} × {shape}\n");
        }
    }
    print!("{notes}");
    if clean { ExitCode::SUCCESS } else { ExitCode::FAILURE }
}
