//! The fixed-step control tick: one schedule, explicitly ordered sets, a clock.

use bevy_app::{App, Plugin};
use bevy_ecs::{
    prelude::*,
    schedule::{LogLevel, ScheduleBuildSettings, ScheduleLabel, SingleThreadedExecutor},
};

/// The schedule run once per control period.
#[derive(ScheduleLabel, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Tick;

/// The ordered phases of one tick. Every system of the tick belongs to one of them.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TickSet {
    /// Backends publish sensor readings for time t_k.
    Sense,
    /// Readings are checked and estimates formed.
    Estimate,
    /// Controllers compute commands.
    Control,
    /// Commands are turned into actuator set-points (wheel speeds, leg targets, torques).
    Actuate,
    /// The world moves: a simulator steps from t_k to t_k+1 or hardware is written.
    World,
    /// The tick is recorded.
    Record,
}

/// The order inside [`TickSet::Estimate`]: sensor plugins form their measurements from the
/// backend's readings first, then the controllers check what they are about to read.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EstimateStage {
    /// Sensor plugins (estimators) write measurements.
    Sensors,
    /// Controllers' input checks (a NaN or out-of-range value latches a fault).
    Checks,
}

/// The order inside [`TickSet::Sense`]: the backend reads its world first, then the sensors
/// it simulates from what it read (the seam camera renders from the torch's true pose).
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SenseStage {
    /// The backend's measurements.
    Backend,
    /// Simulated sensors that see the backend's world.
    Simulated,
}

/// The order inside [`TickSet::Control`]: planners that set a controller's reference (the
/// weld: the torch's joints, the platform's path clock) run before the trackers.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ControlStage {
    /// Set the references.
    Plan,
    /// Track them.
    Track,
}

/// Runs after every Actuate system and before the World: overrides actuator set-points with
/// the safe state while a fault is latched.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SafeStateGuard;

/// Fixed-step clock: tick k is at t_k = k·dt. It advances exactly once per tick.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct ControlClock {
    /// k, the index of the current tick.
    pub tick: u64,
    /// dt, the control period in s.
    pub dt: f64,
}

impl ControlClock {
    /// A clock at tick 0 with period `dt`.
    pub fn new(dt: f64) -> Self {
        Self { tick: 0, dt }
    }

    /// t_k in s, computed from k (no accumulated rounding).
    pub fn now(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// The control period dt in s.
    pub fn dt(&self) -> f64 {
        self.dt
    }
}

/// Installs the `Tick` schedule: single-threaded, sets chained, ambiguities are errors.
pub struct TickPlugin {
    /// The control period in s.
    pub dt: f64,
}

impl Plugin for TickPlugin {
    fn build(&self, app: &mut App) {
        // Edit rather than replace: systems a plugin added to `Tick` before this one stay.
        app.init_schedule(Tick).edit_schedule(Tick, |schedule| {
            schedule
                .set_executor(SingleThreadedExecutor::new())
                .set_build_settings(ScheduleBuildSettings {
                    ambiguity_detection: LogLevel::Error,
                    hierarchy_detection: LogLevel::Error,
                    ..Default::default()
                })
                .configure_sets(
                    (
                        TickSet::Sense,
                        TickSet::Estimate,
                        TickSet::Control,
                        TickSet::Actuate,
                        SafeStateGuard,
                        TickSet::World,
                        TickSet::Record,
                    )
                        .chain(),
                )
                .configure_sets(
                    (EstimateStage::Sensors, EstimateStage::Checks)
                        .chain()
                        .in_set(TickSet::Estimate),
                )
                .configure_sets(
                    (SenseStage::Backend, SenseStage::Simulated)
                        .chain()
                        .in_set(TickSet::Sense),
                )
                .configure_sets(
                    (ControlStage::Plan, ControlStage::Track)
                        .chain()
                        .in_set(TickSet::Control),
                );
        });
        app.insert_resource(ControlClock::new(self.dt));
    }
}

/// Why the tick schedule could not be built.
#[derive(Debug, thiserror::Error)]
#[error("the tick schedule is invalid: {0}")]
pub struct ScheduleError(pub String);

/// Owns the built `Tick` schedule of an app and steps it, advancing the clock after each tick.
pub struct TickRunner {
    schedule: Schedule,
}

impl TickRunner {
    /// Finishes the app's plugins, runs its `Startup` schedule once, takes its `Tick`
    /// schedule out and builds it, so an ambiguous order or a cycle is an error here rather
    /// than a panic at the first tick.
    pub fn new(app: &mut App) -> Result<Self, ScheduleError> {
        app.finish();
        app.cleanup();
        let world = app.world_mut();
        if let Some(mut startup) = world.resource_mut::<Schedules>().remove(bevy_app::Startup) {
            if let Err(e) = startup.initialize(world) {
                return Err(ScheduleError(e.to_string(startup.graph(), world)));
            }
            startup.run(world);
        }
        let mut schedule = world
            .resource_mut::<Schedules>()
            .remove(Tick)
            .ok_or_else(|| ScheduleError("no Tick schedule: add TickPlugin".into()))?;
        if let Err(e) = schedule.initialize(world) {
            return Err(ScheduleError(e.to_string(schedule.graph(), world)));
        }
        Ok(Self { schedule })
    }

    /// Runs one tick and advances the clock.
    pub fn step(&mut self, world: &mut World) {
        self.schedule.run(world);
        world.resource_mut::<ControlClock>().tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Resource, Default)]
    struct Counter(u32);

    fn bump(mut c: ResMut<Counter>) {
        c.0 += 1;
    }

    fn also_bump(mut c: ResMut<Counter>) {
        c.0 += 10;
    }

    #[test]
    fn systems_added_before_the_plugin_are_kept() {
        let mut app = App::empty();
        app.init_resource::<Counter>()
            .add_systems(Tick, bump.in_set(TickSet::Control));
        app.add_plugins(TickPlugin { dt: 1e-3 });
        let mut runner = TickRunner::new(&mut app).unwrap();
        runner.step(app.world_mut());
        assert_eq!(app.world().resource::<Counter>().0, 1);
    }

    #[test]
    fn ambiguous_systems_are_an_error() {
        let mut app = App::empty();
        app.add_plugins(TickPlugin { dt: 1e-3 })
            .init_resource::<Counter>()
            .add_systems(Tick, (bump, also_bump).in_set(TickSet::Control));
        let err = TickRunner::new(&mut app).err().expect("ambiguity must be refused");
        assert!(err.to_string().contains("bump"), "{err}");
    }

    #[test]
    fn sets_run_in_order_and_the_clock_advances_once_per_tick() {
        #[derive(Resource, Default)]
        struct Order(Vec<&'static str>);
        let mut app = App::empty();
        app.add_plugins(TickPlugin { dt: 0.5 })
            .init_resource::<Order>()
            .add_systems(
                Tick,
                (
                    (|mut o: ResMut<Order>| o.0.push("record")).in_set(TickSet::Record),
                    (|mut o: ResMut<Order>| o.0.push("sense")).in_set(TickSet::Sense),
                    (|mut o: ResMut<Order>| o.0.push("world")).in_set(TickSet::World),
                    (|mut o: ResMut<Order>| o.0.push("control")).in_set(TickSet::Control),
                ),
            );
        let mut runner = TickRunner::new(&mut app).unwrap();
        runner.step(app.world_mut());
        runner.step(app.world_mut());
        let w = app.world();
        assert_eq!(
            w.resource::<Order>().0,
            [
                "sense", "control", "world", "record", "sense", "control", "world", "record"
            ]
        );
        assert_eq!(w.resource::<ControlClock>().now(), 1.0);
    }
}
