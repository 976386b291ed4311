//! `ferroclimb console`: the operator console on loopback.

use std::path::PathBuf;

/// The console's options.
pub(crate) struct Serve {
    pub scene: PathBuf,
    pub bind: std::net::SocketAddr,
    pub foxglove: Option<std::net::SocketAddr>,
    pub out: PathBuf,
    pub token_file: Option<PathBuf>,
    pub allow_origins: Vec<String>,
    /// Answer stations on other machines over zenoh.
    pub station: Option<super::console_remote::RobotSide>,
    /// Be a station: forward the page's requests to the robot at these endpoints.
    pub robot: Option<(Vec<String>, Option<PathBuf>)>,
}

/// Serves the console until Ctrl-C or SIGTERM.
pub(crate) fn serve(
    Serve {
        scene,
        bind,
        foxglove,
        out,
        token_file,
        allow_origins,
        station,
        robot,
    }: Serve,
) -> Result<(), String> {
    let token = match token_file {
        Some(f) => {
            let t =
                std::fs::read_to_string(&f).map_err(|e| format!("cannot read the token file {}: {e}", f.display()))?;
            let t = t.trim().to_string();
            if t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()) {
                return Err(format!(
                    "the token in {} is {} characters; expected at least 16 printable ones",
                    f.display(),
                    t.len()
                ));
            }
            t
        }
        None => ferroclimb_console::guard::fresh_token()?,
    };
    use std::sync::atomic::Ordering;
    let stop = super::stop_on_signal()?;
    if let Some((endpoints, credentials)) = robot {
        return super::console_remote::serve_station(
            super::console_remote::StationSide {
                robot: endpoints,
                credentials,
                bind,
                token,
                allow_origins,
            },
            stop,
        );
    }
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let options = ferroclimb_console::ConsoleOptions {
        scene,
        bind,
        foxglove,
        exe,
        work_dir: out,
        kinds: crate::registry().kinds().clone(),
        token: token.clone(),
        allow_origins,
        wheel_width: crate::cmd::log::wheel_width(),
        drives_platform: ferroclimb::registry::drives_platform,
    };
    let failed = std::sync::Mutex::new(None);
    let for_station = stop.clone();
    let served = ferroclimb_console::serve(options, stop, |page, fox| {
        // The token is the operator's: anyone who reads it can drive the robot.
        outln!("console on http://{page}/?token={token}");
        if let Some(f) = fox {
            outln!("foxglove on ws://{f}/?token={token}");
        }
        if let Some(side) = station {
            let endpoints = side.listen.join(", ");
            match super::console_remote::serve_robot_side(side, page, token.clone(), for_station.clone()) {
                Ok(_) => outln!("stations on {endpoints}"),
                Err(e) => {
                    *failed.lock().unwrap_or_else(|e| e.into_inner()) = Some(e);
                    for_station.store(true, Ordering::SeqCst);
                }
            }
        }
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
    });
    match failed.into_inner().unwrap_or_else(|e| e.into_inner()) {
        Some(e) => Err(e),
        None => served,
    }
}
