//! A run of one controller of a scene, through the ECS.

use bevy_app::App;
use ferroclimb_core::{Fault, PlatformSample, PlatformTrace, Safety, SafetyPlugin, TickPlugin, TickRunner};
use ferroclimb_plugin_control::PlatformControlPlugin;
use ferroclimb_record::TracePlugin;
use ferroclimb_scene::{
    Scene,
    schema::{Backend, Controller, InjectedFault},
    spawn,
};
use ferroclimb_sim_model::{ModelBackendPlugin, PoseFault};

/// A run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The plugins the scene selected do not form a valid tick schedule.
    #[error(transparent)]
    Schedule(#[from] ferroclimb_core::tick::ScheduleError),
}

/// The outcome of one controller's run.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerRun {
    /// The controller's name.
    pub name: String,
    /// One sample per control tick until the end or the fault.
    pub samples: Vec<PlatformSample>,
    /// The fault that stopped the run early, if any.
    pub fault: Option<Fault>,
}

/// One controller of a scene, ready to step: the app with the scene's plugins and entities.
pub struct Simulation {
    app: App,
    runner: TickRunner,
    ticks: u64,
    name: String,
}

/// Number of ticks in a scene's run (validated to be whole).
pub fn ticks(scene: &Scene) -> u64 {
    (scene.run.duration.get() / scene.run.dt.get()).round() as u64
}

impl Simulation {
    /// Builds the app for `controller`: tick schedule, safety, recording, the scene's backend
    /// and the controller's plugin, then spawns the robot.
    pub fn new(scene: &Scene, controller: &Controller) -> Result<Self, RunError> {
        let dt = scene.run.dt.get();
        let ticks = ticks(scene);
        let mut app = App::empty();
        app.add_plugins((TickPlugin { dt }, SafetyPlugin, TracePlugin { ticks: ticks as usize }));
        match &scene.backend {
            Backend::Model { inject } => {
                let tick = |at: f64| (at / dt).round() as u64;
                let inject = inject
                    .iter()
                    .map(|f| match *f {
                        InjectedFault::NonFinitePose { at } => PoseFault::NonFinite { tick: tick(at.get()) },
                        InjectedFault::PoseOffset { at, dx } => PoseFault::Offset {
                            tick: tick(at.get()),
                            dx: dx.get(),
                        },
                    })
                    .collect();
                app.add_plugins(ModelBackendPlugin {
                    seed: scene.run.seed,
                    inject,
                })
            }
        };
        match controller {
            Controller::Platform(spec) => {
                app.add_plugins(PlatformControlPlugin {
                    position_limit: spec.position_limit.get(),
                });
                spawn::spawn_platform_controller(app.world_mut(), spec);
            }
        }
        spawn::spawn_robot(app.world_mut(), scene, dt);
        let runner = TickRunner::new(&mut app)?;
        Ok(Self {
            app,
            runner,
            ticks,
            name: controller.name().to_string(),
        })
    }

    /// Runs one tick.
    pub fn step(&mut self) {
        self.runner.step(self.app.world_mut());
    }

    /// The world, for inspection.
    pub fn world(&self) -> &bevy_ecs::world::World {
        self.app.world()
    }

    /// The world, for fault injection in tests.
    pub fn world_mut(&mut self) -> &mut bevy_ecs::world::World {
        self.app.world_mut()
    }

    /// Runs to the end of the scene's duration, or until a fault latches.
    pub fn run(mut self) -> ControllerRun {
        for _ in 0..self.ticks {
            self.step();
            if self.app.world().resource::<Safety>().is_faulted() {
                break;
            }
        }
        self.finish()
    }

    /// The run so far.
    pub fn finish(mut self) -> ControllerRun {
        let world = self.app.world_mut();
        let samples = std::mem::take(&mut world.resource_mut::<PlatformTrace>().samples);
        let fault = world.resource::<Safety>().fault().cloned();
        ControllerRun {
            name: self.name,
            samples,
            fault,
        }
    }
}

/// Runs every controller of the scene, one after another, each in its own app.
pub fn run_scene(scene: &Scene) -> Result<Vec<ControllerRun>, RunError> {
    scene
        .controllers
        .iter()
        .map(|c| Simulation::new(scene, c).map(Simulation::run))
        .collect()
}
