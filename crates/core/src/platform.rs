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
/// (the crossing sequence stops the robot), while `held` (the operator paused it) and while a
/// fault holds the robot, so after a reset the robot goes on from where it stood rather than
/// chasing a reference that ran away. Ticks a wall-clock controller skipped count as run.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReferenceClock {
    /// Ticks the reference has advanced.
    pub ticks: u64,
    /// Whether the crossing lets it advance this tick.
    pub running: bool,
    /// The operator paused the path.
    pub held: bool,
    /// A weld holds it (the torch settles to strike).
    pub paused: bool,
    /// The control tick it last advanced at.
    pub seen: u64,
}

impl Default for ReferenceClock {
    fn default() -> Self {
        Self {
            ticks: 0,
            running: true,
            held: false,
            paused: false,
            seen: 0,
        }
    }
}

impl ReferenceClock {
    /// The reference's time at control tick `tick` (of `dt`), then one more tick along the path
    /// unless it waits (`faulted` or not running or held). Ticks between the last call and
    /// `tick` (a wall-clock controller follows the newest state) count as run when the path
    /// was moving.
    pub fn advance(&mut self, tick: u64, dt: f64, faulted: bool) -> f64 {
        let moving = self.running && !self.held && !self.paused && !faulted;
        if moving && tick > self.seen + 1 {
            self.ticks += tick - self.seen - 1;
        }
        self.seen = tick;
        let t = self.ticks as f64 * dt;
        if moving {
            self.ticks += 1;
        }
        t
    }
}

/// The adhesion margin of the magnets holding the robot this tick (`ferroclimb_model::
/// adhesion`), from their measured gaps: a magnet off the steel or released holds nothing.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct AdhesionNow {
    /// Slide, pull-off and tip margins; `min()` decides.
    pub margin: ferroclimb_model::adhesion::AdhesionMargin,
    /// Magnets counted as holding.
    pub holding: u8,
}

/// What the crossing sequence did this tick, for the record.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct CrossingTelemetry {
    /// The phase after this tick's step.
    pub phase: ferroclimb_control::crossing::Phase,
    /// Adhesion margin of the pairs on the wall (of the others while one is lifted).
    pub margin: f64,
    /// How far the robot may drive before the next crossing can begin, m: the lidar's range
    /// less the range that begins one, its largest range less it when it sees nothing (an
    /// obstacle may stand just beyond), infinite without a lidar.
    pub clear_ahead: f64,
}

/// An operator asked to leave the safe state and any hold this tick (`ferroclimb reset`);
/// whoever acts on it clears it.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OperatorReset {
    /// A reset is waiting to be acted on.
    pub pending: bool,
}

#[cfg(test)]
mod tests {
    use super::ReferenceClock;

    #[test]
    fn the_path_follows_the_control_clock_until_it_waits() {
        let mut c = ReferenceClock::default();
        let dt = 0.001;
        // Tick by tick it is the control clock, bit for bit.
        for k in 0..100u64 {
            assert_eq!(c.advance(k, dt, false), k as f64 * dt);
        }
        // Held by a fault for 50 ticks: it stands still, and goes on from there after.
        for k in 100..150 {
            assert_eq!(c.advance(k, dt, true), 100.0 * dt);
        }
        assert_eq!(c.advance(150, dt, false), 100.0 * dt);
        assert_eq!(c.advance(151, dt, false), 101.0 * dt);
        // Paused by the operator, then a wall-clock skip of 4 ticks while moving.
        c.held = true;
        assert_eq!(c.advance(152, dt, false), 102.0 * dt);
        assert_eq!(c.advance(153, dt, false), 102.0 * dt);
        c.held = false;
        assert_eq!(c.advance(154, dt, false), 102.0 * dt);
        assert_eq!(c.advance(158, dt, false), 106.0 * dt);
    }
}
