//! Latched faults and the safe state: wheels stop, legs hold, magnets stay engaged, arm holds.

use core::fmt;
use std::sync::{
    Mutex,
    atomic::{AtomicBool, Ordering},
};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use ferroclimb_control::{PlatformFault, arm_smc::ArmFault};

use crate::{
    robot::{ArmJointCommand, JointState, LiftLegExtension, LiftLegTarget, MagnetCommand, WheelSpeedCommand},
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
    /// The arm controller refused to compute a torque.
    Arm(ArmFault),
    /// Input from another process did not arrive in time.
    StaleInput {
        topic: &'static str,
        tick: u64,
        waited_ms: u64,
    },
    /// The link to another process failed.
    Link { message: String },
    /// On the wall clock, no fresh command arrived for `ticks` ticks in a row, or for
    /// `waited_ms` of wall time.
    Watchdog {
        /// Ticks without a fresh command.
        ticks: u32,
        /// Wall time without a fresh command, ms, when the watchdog is set in time.
        waited_ms: Option<u64>,
        /// The tick the last applied command answered, if one was applied.
        last_command: Option<u64>,
    },
    /// The operator stopped the robot (the console's Stop).
    OperatorStop {
        /// Who asked.
        by: String,
    },
    /// A drive of the hardware backend failed: no answer, a bad answer, or its own fault.
    Drive {
        /// Its Modbus unit id.
        unit: u8,
        /// What it drives, e.g. `Front Left wheel`.
        device: String,
        /// What went wrong.
        problem: String,
    },
    /// The weld stopped before the end of its seam (out of tolerance, out of reach, the seam
    /// lost): the arc goes out and the robot holds.
    Weld {
        /// Why, in words.
        reason: String,
    },
    /// A replay: a fault from outside the controller, as its log has it (an operator's stop, a
    /// peer's hold, a lost input), fed at the tick it latched.
    Logged {
        /// The cause, as logged.
        cause: String,
    },
    /// Another process of the deployment holds the robot in its safe state (its status says
    /// so): the controller freezes with it rather than integrate against a robot that does
    /// not move.
    PeerHold {
        /// The process that holds, e.g. `sim`.
        process: String,
        /// Its fault, as it reported it.
        cause: String,
    },
}

impl fmt::Display for FaultCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFiniteSensor { sensor, value } => write!(f, "{sensor} reading is {value}"),
            Self::SensorOutOfRange { sensor, value, limit } => {
                write!(f, "{sensor} reading {value} is outside ±{limit}")
            }
            Self::Controller(e) => write!(f, "platform controller: {e}"),
            Self::Arm(e) => write!(f, "arm controller: {e}"),
            Self::StaleInput { topic, tick, waited_ms } => {
                write!(f, "no `{topic}` message for tick {tick} within {waited_ms} ms")
            }
            Self::Link { message } => write!(f, "link: {message}"),
            Self::OperatorStop { by } => write!(f, "stopped by the operator ({by})"),
            Self::Drive { unit, device, problem } => write!(f, "drive unit {unit} ({device}): {problem}"),
            Self::PeerHold { process, cause } => write!(f, "process `{process}` holds the robot: {cause}"),
            Self::Weld { reason } => write!(f, "weld stopped: {reason}"),
            Self::Logged { cause } => write!(f, "{cause} (as logged)"),
            Self::Watchdog {
                ticks,
                waited_ms,
                last_command,
            } => {
                match waited_ms {
                    Some(ms) => write!(f, "watchdog: no fresh command for {ms} ms ({ticks} ticks)")?,
                    None => write!(f, "watchdog: no fresh command for {ticks} ticks")?,
                }
                match last_command {
                    Some(k) => write!(f, " (last applied: the command of tick {k})"),
                    None => write!(f, " (none applied yet)"),
                }
            }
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
///
/// Systems report faults through `Res<Safety>` (`report`): reporting is commutative, so
/// fault detectors in different plugins need no order between them. The guard, in
/// `SafeStateGuard`, latches the first report of the tick in a fixed order (by cause text),
/// so the latched fault does not depend on which detector ran first.
#[derive(Resource, Debug, Default)]
pub struct Safety {
    latched: Option<Fault>,
    reports: Mutex<Vec<Fault>>,
    pending: AtomicBool,
    reset: AtomicBool,
}

impl Safety {
    /// Reports a fault from a system that only reads `Safety`; it latches at this tick's guard,
    /// and `is_faulted` is true from now on.
    pub fn report(&self, cause: FaultCause, clock: &ControlClock) {
        if self.latched.is_some() {
            return;
        }
        let fault = Fault {
            cause,
            tick: clock.tick,
            t: clock.now(),
        };
        // A poisoned lock only means another reporter panicked; the list is still usable.
        self.reports.lock().unwrap_or_else(|e| e.into_inner()).push(fault);
        self.pending.store(true, Ordering::Release);
    }

    /// Asks to leave the safe state: at this tick's guard the latched fault is cleared (and
    /// this tick's reports dropped). Leaving it for good is the caller's business: the backend
    /// applies only commands produced after the reset.
    pub fn request_reset(&self) {
        self.reset.store(true, Ordering::Release);
    }

    /// Clears a requested reset, then latches the first of this tick's reports, ordered by
    /// their text.
    fn settle(&mut self) {
        if self.reset.swap(false, Ordering::AcqRel) {
            if let Some(f) = self.latched.take() {
                tracing::warn!(fault = %f, "fault reset by request");
            }
            self.reports.get_mut().unwrap_or_else(|e| e.into_inner()).clear();
            self.pending.store(false, Ordering::Release);
        }
        if !self.pending.swap(false, Ordering::AcqRel) {
            return;
        }
        let mut reports = std::mem::take(self.reports.get_mut().unwrap_or_else(|e| e.into_inner()));
        reports.sort_by_cached_key(|f| f.cause.to_string());
        if let Some(first) = reports.into_iter().next()
            && self.latched.is_none()
        {
            tracing::error!(fault = %first, "entering safe state");
            self.latched = Some(first);
        }
    }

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

    /// True while a fault is latched or reported this tick.
    pub fn is_faulted(&self) -> bool {
        self.latched.is_some() || self.pending.load(Ordering::Acquire)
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
/// where they are), every magnet is engaged, arm joints hold their measured position, the arc
/// is out.
fn enforce_safe_state(
    mut safety: ResMut<Safety>,
    mut wheels: Query<&mut WheelSpeedCommand>,
    mut legs: Query<(&LiftLegExtension, &mut LiftLegTarget)>,
    mut magnets: Query<&mut MagnetCommand>,
    mut joints: Query<(&JointState, &mut ArmJointCommand)>,
    mut arcs: Query<&mut crate::weld::ArcCommand>,
) {
    safety.settle();
    if !safety.is_faulted() {
        return;
    }
    for mut w in &mut wheels {
        w.0 = 0.0;
    }
    for (ext, mut target) in &mut legs {
        target.0 = ext.0;
    }
    for mut m in &mut magnets {
        m.engaged = true;
    }
    for (state, mut cmd) in &mut joints {
        if !matches!(*cmd, ArmJointCommand::Hold(_)) {
            *cmd = ArmJointCommand::Hold(state.q);
        }
    }
    for mut arc in &mut arcs {
        arc.on = false;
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
        let m = app.world_mut().spawn(MagnetCommand { engaged: false }).id();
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
        assert_eq!(world.get::<MagnetCommand>(m), Some(&MagnetCommand { engaged: true }));
        let fault = world.resource::<Safety>().fault().unwrap();
        assert_eq!(fault.to_string(), "fault at t = 0.001 s (tick 1): pose reading is NaN");
    }

    #[test]
    fn reports_of_one_tick_latch_in_a_fixed_order() {
        let clock = ControlClock::new(1e-3);
        let (mut a, mut b) = (Safety::default(), Safety::default());
        let x = FaultCause::NonFiniteSensor {
            sensor: "q2",
            value: f64::NAN,
        };
        let y = FaultCause::SensorOutOfRange {
            sensor: "pose x",
            value: 9.0,
            limit: 1.0,
        };
        a.report(x.clone(), &clock);
        a.report(y.clone(), &clock);
        b.report(y, &clock);
        b.report(x, &clock);
        assert!(a.is_faulted() && a.fault().is_none(), "reported, not yet latched");
        a.settle();
        b.settle();
        assert_eq!(a.fault(), b.fault());
    }

    #[test]
    fn a_reset_clears_the_latch_at_the_guard_and_a_new_fault_latches_again() {
        let clock = ControlClock::new(1e-3);
        let mut s = Safety::default();
        let cause = FaultCause::Watchdog {
            ticks: 3,
            waited_ms: None,
            last_command: Some(7),
        };
        s.latch(cause.clone(), &clock);
        s.request_reset();
        assert!(s.is_faulted(), "the reset takes effect at the guard");
        s.settle();
        assert!(!s.is_faulted() && s.fault().is_none());
        s.report(cause, &clock);
        s.settle();
        assert_eq!(
            s.fault().unwrap().cause.to_string(),
            "watchdog: no fresh command for 3 ticks (last applied: the command of tick 7)"
        );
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
