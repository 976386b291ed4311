//! Components of the platform controller: its gains, reference, estimate and outputs.

use bevy_ecs::prelude::*;
use ferroclimb_control::{PlatformGains, PlatformStep};
use ferroclimb_model::{ReferenceTrajectory, Twist};

/// The adaptive sliding-mode controller of the platform (§3.2) and its gains.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct PlatformController {
    /// The controller's name in the scene (e.g. `new`, `traditional`).
    pub name: String,
    /// Gains and laws.
    pub gains: PlatformGains,
}

/// The trajectory the platform tracks.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct PlatformReference(pub ReferenceTrajectory);

/// d̂, the controller's estimate of the centroid offset d, m (eq. 8).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct CentroidEstimate(pub f64);

/// The unicycle command (v, ω) the controller asks of the platform.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct PlatformCommand(pub Twist);

/// Everything the last control step computed, for the record. `None` before the first step
/// and while the controller is faulted.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct PlatformTelemetry(pub Option<TelemetrySample>);

/// One control step as recorded: the step and the d̂ and reference it used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TelemetrySample {
    /// The step's outputs.
    pub step: PlatformStep,
    /// d̂ used at this step (before the update).
    pub d_hat_used: f64,
    /// The reference at this step.
    pub reference: ferroclimb_model::ReferenceSample,
}

/// Time along the platform's reference, in ticks. The path waits while `running` is false
/// (the crossing sequence stops the robot) or `held` (the operator paused it); without this
/// resource the reference follows the control clock.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReferenceClock {
    /// Ticks the reference has advanced.
    pub ticks: u64,
    /// Whether the crossing lets it advance this tick.
    pub running: bool,
    /// The operator paused the path.
    pub held: bool,
}

impl Default for ReferenceClock {
    fn default() -> Self {
        Self {
            ticks: 0,
            running: true,
            held: false,
        }
    }
}

/// What the crossing sequence did this tick, for the record.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct CrossingTelemetry {
    /// The phase after this tick's step.
    pub phase: ferroclimb_control::crossing::Phase,
    /// Adhesion margin of the pairs on the wall (of the others while one is lifted).
    pub margin: f64,
}

/// An operator asked to leave the safe state and any hold this tick (`ferroclimb reset`);
/// whoever acts on it clears it.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OperatorReset {
    /// A reset is waiting to be acted on.
    pub pending: bool,
}
