//! `ferroclimb emulate drives`: the scene's drives, emulated on loopback.

/// Serves the scene's drives until Ctrl-C or SIGTERM.
pub(crate) fn drives(
    path: &std::path::Path,
    bind: Option<std::net::SocketAddr>,
    silent_after_ms: Option<u64>,
) -> Result<(), String> {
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
    // The drill's clock is kept by a real-time thread where granted, like the drives': a cut
    // bus must not wait for a loaded machine to schedule this thread.
    let mut drill = silent_after_ms.map(|ms| (std::time::Duration::from_millis(ms), None::<std::time::Instant>));
    if drill.is_some() {
        ferroclimb_realtime::try_fifo_this_thread("emulate-drill");
    }
    while !stop.load(Ordering::SeqCst) {
        if let Some((after, since)) = &mut drill {
            if since.is_none() && emulator.in_session() {
                *since = Some(std::time::Instant::now());
            }
            if since.is_some_and(|t| t.elapsed() >= *after) {
                emulator.fall_silent();
                tracing::warn!(
                    "drill: every unit falls silent, {} ms into the session",
                    after.as_millis()
                );
                drill = None;
            }
        }
        let poll = if drill.is_some() { 1 } else { 50 };
        std::thread::sleep(std::time::Duration::from_millis(poll));
    }
    drop(emulator);
    Ok(())
}
