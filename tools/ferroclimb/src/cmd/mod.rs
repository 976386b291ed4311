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
