//! `ferroclimb emulate drives`: the scene's drives, emulated on loopback.

/// Serves the scene's drives until Ctrl-C or SIGTERM.
pub(crate) fn drives(path: &std::path::Path, bind: Option<std::net::SocketAddr>) -> Result<(), String> {
    use std::sync::atomic::Ordering;
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    let (drives, robot, address, framing) = ferroclimb_emulator::from_scene(&loaded.scene)?;
    let bind = bind.unwrap_or(address);
    let emulator = ferroclimb_emulator::Emulator::start(&drives, robot, bind, framing)
        .map_err(|e| format!("cannot serve on {bind}: {e}"))?;
    let stop = super::stop_on_signal()?;
    outln!(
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
