//! Hostile-input campaigns on stable Rust: every parser of ferroclimb that takes outside input
//! — a scene's text and the parts it includes, a drive's Modbus answers, the console's request
//! bodies and Foxglove client messages, MCAP logs — fed seeded mutations of valid inputs, with
//! every panic caught, every input timed, hangs stopped by a watchdog and every refusal's
//! message judged clear or not.
//!
//! Owns the mutator and the campaign loop; it calls each parser through its public API and
//! must not reach into their internals (what it needs they expose, e.g.
//! `ferroclimb_logger::info_of`, `ferroclimb_hardware::bus::transact`).

pub mod campaign;
pub mod mutate;
pub mod targets;
