//! One module per command.

pub(crate) mod bench;
pub(crate) mod bench_ipc;
pub(crate) mod bench_link;
pub(crate) mod bench_modbus;
pub(crate) mod bench_wake;
pub(crate) mod check;
pub(crate) mod console;
pub(crate) mod console_remote;
pub(crate) mod emulate;
pub(crate) mod launch;
pub(crate) mod log;
pub(crate) mod progress;
pub(crate) mod replay;
pub(crate) mod reset;
pub(crate) mod resim;
pub(crate) mod run;
pub(crate) mod soak;
pub(crate) mod station;
pub(crate) mod sweep;
pub(crate) mod top;
pub(crate) mod tune;
pub(crate) mod urdf;

/// A flag set by Ctrl-C or SIGTERM, for a command that stops cleanly (a process may have one
/// handler: call this once).
pub(crate) fn stop_on_signal() -> Result<std::sync::Arc<std::sync::atomic::AtomicBool>, String> {
    use std::sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .map_err(|e| format!("cannot handle Ctrl-C and SIGTERM: {e}"))?;
    Ok(stop)
}
