//! Pure control math for the wall-climbing welding robot.
//!
//! Owns the reaching laws (eq. 6 and the classical ones), the adaptive sliding-mode controller
//! of the platform with its adaptive law (eq. 5, 7, 8), the arm's CNN-SMC (eq. 27), the
//! obstacle-crossing state machine of Fig. 2 (`crossing`), the welding job's seam map, torch
//! targets and weld sequence (`weld`), and the run metrics of docs/equations.md
//! §3 (settling time, total variation, high-frequency RMS).
//!
//! Architecture invariant: plain functions and small structs over nalgebra types. No ECS, no
//! I/O, no allocation in the per-tick functions.

pub mod arm_smc;
pub mod cnn;
pub mod crossing;
pub mod metrics;
pub mod platform_smc;
pub mod reaching;
pub mod weld;

pub use platform_smc::{AdaptiveLaw, PlatformFault, PlatformGains, PlatformStep, SlidingSurface};
pub use reaching::{NewReachingLaw, ReachingLaw};
