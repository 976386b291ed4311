//! The ECS vocabulary of ferroclimb: components, resources, tick sets, faults.
//!
//! Owns the `Tick` schedule and its ordered sets (Sense → Estimate → Control → Actuate →
//! safe-state guard → World → Record), the fixed-step `ControlClock`, the robot's components
//! (body, wheels, lift legs, magnets, arm joints, sensors, controllers), the welding job's
//! (seam camera, frames, detections, arc, weld controller) and the latched
//! `Safety` state with the guard that enforces the safe state.
//!
//! Architecture invariant: no math and no I/O. Plugins meet here, in components and
//! resources; they never call each other.

pub mod arm;
pub mod platform;
pub mod robot;
pub mod safety;
pub mod tick;
pub mod trace;
pub mod weld;

pub use platform::*;
pub use robot::*;
pub use safety::{Fault, FaultCause, Safety, SafetyPlugin};
pub use tick::{
    ControlClock, ControlStage, EstimateStage, SafeStateGuard, SenseStage, Tick, TickPlugin, TickRunner, TickSet,
};
pub use trace::{
    ArmSample, ArmTrace, CrossingSample, CrossingTrace, PlatformSample, PlatformTrace, WeldSample, WeldTrace,
};

/// Re-exports of bevy's ECS and app types, so plugins depend on one version through us.
pub mod ecs {
    pub use bevy_app::{App, Plugin};
    pub use bevy_ecs::prelude::*;
}
