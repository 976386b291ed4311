//! Your first ferroclimb plugins: three kinds written outside ferroclimb's own crates, with
//! nothing but its public API, and registered beside ferroclimb's own.
//!
//! - [`Kanayama`], a controller: the classic kinematic tracking law of Kanayama et al. (1990),
//!   to compare with the paper's adaptive sliding-mode controller on the same robot;
//! - [`Odometry`], a sensor: dead reckoning from the wheel encoders, which replaces the pose
//!   sensor's measurement before the controllers read it;
//! - [`LaggedDrive`], a backend: a second simulator in which each wheel reaches its commanded
//!   speed through a first-order lag.
//!
//! The tutorial is this crate's README; the contract each kind keeps is ferroclimb's
//! `docs/plugins.md`.

mod kanayama;
mod lagged;
mod odometry;

pub use kanayama::{Kanayama, KanayamaGains};
pub use lagged::LaggedDrive;
pub use odometry::{Odometry, OdometryPose};

use ferroclimb::Registry;

/// The plugin API these plugins were written for.
pub const WRITTEN_FOR_API: u32 = 1;

/// Registers this crate's kinds: `Kanayama(...)` in `controllers`, `Odometry(...)` in
/// `sensors`, `LaggedDrive(...)` as the `backend`.
pub fn register(registry: &mut Registry) {
    registry
        .require_api("ferroclimb-first-plugin", WRITTEN_FOR_API)
        .controller::<Kanayama>("Kanayama")
        .sensor::<Odometry>("Odometry")
        .backend::<LaggedDrive>("LaggedDrive");
}
