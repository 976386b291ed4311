//! `ferroclimb console`: the operator console on loopback.

use std::path::PathBuf;

/// Serves the console until Ctrl-C or SIGTERM.
pub(crate) fn serve(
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
        kinds: crate::registry().kinds().clone(),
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
