//! Latched faults and the safe state: wheels stop, legs hold, magnets stay engaged, arm holds.

use core::fmt;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferroclimb_control::PlatformFault;

use crate::{
    robot::{ArmJointCommand, JointState, LiftLegExtension, LiftLegTarget, WheelSpeedCommand},
    tick::{ControlClock, SafeStateGuard, Tick},
};

/// What caused a fault.
#[derive(Clone, Debug, PartialEq)]
pub enum FaultCause {
    /// A sensor reading was NaN or infinite.
    NonFiniteSensor { sensor: &'static str, value: f64 },
    /// A sensor reading was outside its valid range.
    SensorOutOfRange {
        sensor: &'static str,
        value: f64,
        limit: f64,
    },
    /// The platform controller refused to compute a command.
    Controller(PlatformFault),
}

impl fmt::Display for FaultCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFiniteSensor { sensor, value } => write!(f, "{sensor} reading is {value}"),
            Self::SensorOutOfRange { sensor, value, limit } => {
                write!(f, "{sensor} reading {value} is outside ±{limit}")
            }
            Self::Controller(e) => write!(f, "platform controller: {e}"),
        }
    }
}

/// A latched fault: what, and when it was first seen.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// The cause.
    pub cause: FaultCause,
    /// Tick at which it latched.
    pub tick: u64,
    /// Time at which it latched, s.
    pub t: f64,
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "fault at t = {:.3} s (tick {}): {}", self.t, self.tick, self.cause)
    }
}

/// The robot's safety state. The first fault latches; later ones are not recorded over it.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct Safety {
    latched: Option<Fault>,
}

impl Safety {
    /// Latches `cause` at the clock's current tick unless a fault is already latched.
    pub fn latch(&mut self, cause: FaultCause, clock: &ControlClock) {
        if self.latched.is_none() {
            let fault = Fault {
                cause,
                tick: clock.tick,
                t: clock.now(),
            };
            tracing::error!(%fault, "entering safe state");
            self.latched = Some(fault);
        }
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<&Fault> {
        self.latched.as_ref()
    }

    /// True while a fault is latched.
    pub fn is_faulted(&self) -> bool {
        self.latched.is_some()
    }
}

/// Installs the `Safety` resource and the guard that enforces the safe state.
pub struct SafetyPlugin;

impl Plugin for SafetyPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<Safety>()
            .add_systems(Tick, enforce_safe_state.in_set(SafeStateGuard));
    }
}

/// While a fault is latched: wheels stop, legs hold their measured extension (so magnets stay
/// where they are), arm joints hold their measured position.
fn enforce_safe_state(
    safety: Res<Safety>,
    mut wheels: Query<&mut WheelSpeedCommand>,
    mut legs: Query<(&LiftLegExtension, &mut LiftLegTarget)>,
    mut joints: Query<(&JointState, &mut ArmJointCommand)>,
) {
    if !safety.is_faulted() {
        return;
    }
    for mut w in &mut wheels {
        w.0 = 0.0;
    }
    for (ext, mut target) in &mut legs {
        target.0 = ext.0;
    }
    for (state, mut cmd) in &mut joints {
        if !matches!(*cmd, ArmJointCommand::Hold(_)) {
            *cmd = ArmJointCommand::Hold(state.q);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{TickPlugin, TickRunner};

    #[test]
    fn latched_fault_stops_wheels_holds_legs_and_arm() {
        let mut app = App::empty();
        app.add_plugins((TickPlugin { dt: 1e-3 }, SafetyPlugin));
        let w = app.world_mut().spawn(WheelSpeedCommand(3.0)).id();
        let l = app
            .world_mut()
            .spawn((LiftLegExtension(0.04), LiftLegTarget(0.09)))
            .id();
        let j = app
            .world_mut()
            .spawn((JointState { q: 0.7, dq: 0.1 }, ArmJointCommand::Torque(5.0)))
            .id();
        let mut runner = TickRunner::new(&mut app).unwrap();
        runner.step(app.world_mut());
        assert_eq!(app.world().get::<WheelSpeedCommand>(w), Some(&WheelSpeedCommand(3.0)));

        let clock = *app.world().resource::<ControlClock>();
        app.world_mut().resource_mut::<Safety>().latch(
            FaultCause::NonFiniteSensor {
                sensor: "pose",
                value: f64::NAN,
            },
            &clock,
        );
        runner.step(app.world_mut());
        let world = app.world();
        assert_eq!(world.get::<WheelSpeedCommand>(w), Some(&WheelSpeedCommand(0.0)));
        assert_eq!(world.get::<LiftLegTarget>(l), Some(&LiftLegTarget(0.04)));
        assert_eq!(world.get::<ArmJointCommand>(j), Some(&ArmJointCommand::Hold(0.7)));
        let fault = world.resource::<Safety>().fault().unwrap();
        assert_eq!(fault.to_string(), "fault at t = 0.001 s (tick 1): pose reading is NaN");
    }

    #[test]
    fn first_fault_wins() {
        let clock = ControlClock::new(1e-3);
        let mut s = Safety::default();
        s.latch(
            FaultCause::NonFiniteSensor {
                sensor: "pose",
                value: f64::INFINITY,
            },
            &clock,
        );
        s.latch(
            FaultCause::SensorOutOfRange {
                sensor: "pose",
                value: 9.0,
                limit: 1.0,
            },
            &clock,
        );
        assert!(matches!(s.fault().unwrap().cause, FaultCause::NonFiniteSensor { .. }));
    }
}
