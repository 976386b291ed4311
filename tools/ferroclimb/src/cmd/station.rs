//! `ferroclimb station`: this host as the operator station of a robot on another machine.

use std::path::PathBuf;

/// Mirror a remote robot's deployment into this host's services over zenoh, and send this
/// host's operator commands and resets back, with the heartbeat the robot watches. The local
/// console, `top`, `topic echo`, `reset` and the logger then work on the mirror's prefix.
/// Ctrl-C stops it (and the robot, after its `station_timeout_ms`, holds safe).
#[derive(clap::Args, Debug)]
pub struct Station {
    /// The robot's zenoh endpoint, e.g. tcp/192.168.1.20:7447; repeatable.
    #[arg(long, required = true)]
    pub connect: Vec<String>,
    /// A file (mode 600) holding this station's `user:password`, when the robot asks for one.
    #[arg(long)]
    pub credentials: Option<PathBuf>,
    /// The robot's deployment prefix (default: the one the robot reports).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Mirror under this prefix on this host (default: the robot's own).
    #[arg(long = "as")]
    pub local_prefix: Option<String>,
    /// The station's name in its heartbeat.
    #[arg(long, default_value = "station")]
    pub name: String,
}

/// Runs the mirror until Ctrl-C or SIGTERM, then prints what it forwarded.
pub fn run(o: Station) -> Result<(), String> {
    let stop = super::stop_on_signal()?;
    let station = ferroclimb_link::station::Station {
        connect: o.connect,
        credentials: o.credentials,
        prefix: o.prefix,
        local_prefix: o.local_prefix,
        name: o.name,
    };
    let report = ferroclimb_link::station::run(&station, &stop, |robot, local| {
        use std::io::Write as _;
        outln!("station: robot deployment `{robot}` mirrored here as `{local}`");
        let _ = std::io::stdout().flush();
    })
    .map_err(|e| e.to_string())?;
    let list = |m: &std::collections::BTreeMap<&str, u64>| {
        m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
    };
    outln!("station: received {}", list(&report.forwarded));
    if report.refused > 0 {
        outln!(
            "station: refused {} message(s); the first: {}",
            report.refused,
            report.refusals.first().map_or("", String::as_str)
        );
    }
    Ok(())
}
