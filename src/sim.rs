//! A run of one controller of a scene, through the ECS.

use bevy_app::App;

use ferroclimb_bridge::{
    CameraBridgePlugin, CameraEnd, CtrlBridgePlugin, LinkClock, LinkError, LinkSettings, ReplayBridgePlugin,
    SimBridgePlugin,
};
use ferroclimb_core::{
    ArmTrace, ControlClock, CrossingTrace, FaultCause, PlatformTrace, ReferenceClock, Safety, SafetyPlugin, TickPlugin,
    TickRunner, arm::ArmCompensator,
};
use ferroclimb_ipc::TopicSet;
use ferroclimb_record::TracePlugin;
use ferroclimb_report::{FinishedRun, RunFault, RunKind};
use ferroclimb_scene::{Scene, schema::Controller, spawn};

use crate::{
    plan::{RunError, RunPlan, plan, ticks},
    registry::{BackendContext, SensorCode},
};

/// Which part of a run a process plays.
#[derive(Clone, Debug)]
pub enum Role {
    /// Backend, controller and recorder in one process.
    Single,
    /// The simulator: backend and the state-publishing end of the link.
    Sim {
        /// The deployment's topics.
        topics: TopicSet,
        /// Timeout, clock and name on the link.
        link: LinkSettings,
    },
    /// The controller: controller, recorder and the command-publishing end of the link.
    Ctrl {
        /// The deployment's topics.
        topics: TopicSet,
        /// Timeout, clock and name on the link.
        link: LinkSettings,
    },
    /// A controller fed from a log (`ferroclimb replay`): the logged states in the order it
    /// took them; its commands are kept in `ferroclimb_bridge::ReplayFeed`.
    Replay {
        /// The states.
        states: Vec<ferroclimb_ipc::RobotState>,
        /// True for a log of a wall-clock deployment: as there, a fault does not stop the
        /// controller (it holds the robot and goes on answering states).
        wall_clock: bool,
        /// Pauses, outside faults and resets, by tick (`ferroclimb_bridge::ReplayEvent`).
        events: Vec<(u64, ferroclimb_bridge::ReplayEvent)>,
    },
}

/// When a run stops on a latched fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FaultStop {
    /// At the fault (one process, lockstep): the run is over.
    Always,
    /// Never: a wall-clock backend holds the robot safe until the end or a reset.
    Never,
    /// When the link is lost (a wall-clock controller has nothing to control then); other
    /// faults hold until a reset.
    LinkLost,
}

/// One controller of a scene, ready to step: the app with the scene's plugins and entities.
pub struct Simulation {
    app: App,
    runner: TickRunner,
    ticks: u64,
    stop: FaultStop,
    name: String,
    kind: RunKind,
}

impl Simulation {
    /// Builds the app for `controller` on its own settings ([`RunPlan::of`]); a sweep's runs
    /// are built with [`Simulation::planned`] from [`plan`].
    pub fn new(scene: &Scene, controller: &Controller) -> Result<Self, RunError> {
        Self::planned(scene, &RunPlan::of(controller))
    }

    /// Builds the app for one planned run: tick schedule, safety, recording, the scene's
    /// backend and the controller's plugin, then spawns the robot.
    pub fn planned(scene: &Scene, plan: &RunPlan) -> Result<Self, RunError> {
        Self::with_role(scene, plan, &Role::Single)
    }

    /// Builds the part of a planned run that `role` plays: everything in one process, or the
    /// simulator or the controller side of a multi-process deployment.
    pub fn with_role(scene: &Scene, plan: &RunPlan, role: &Role) -> Result<Self, RunError> {
        let controller = &plan.controller;
        let dt = scene.run.dt.get();
        let ticks = ticks(scene);
        let mut app = App::empty();
        let kind = crate::registry::controls(controller)?;
        let arm = matches!(kind, RunKind::Arm | RunKind::Weld);
        let weld = kind == RunKind::Weld;
        let wall = |link: &LinkSettings| matches!(link.clock, LinkClock::WallClock { .. });
        let (backend, control, stop) = match role {
            Role::Single => (true, true, FaultStop::Always),
            Role::Sim { topics, link } => {
                app.add_plugins(SimBridgePlugin {
                    topics: topics.clone(),
                    settings: link.clone(),
                });
                (
                    true,
                    false,
                    if wall(link) {
                        FaultStop::Never
                    } else {
                        FaultStop::Always
                    },
                )
            }
            Role::Ctrl { topics, link } => {
                app.add_plugins(CtrlBridgePlugin {
                    topics: topics.clone(),
                    settings: link.clone(),
                });
                let stop = if wall(link) {
                    FaultStop::LinkLost
                } else {
                    FaultStop::Always
                };
                (false, true, stop)
            }
            Role::Replay {
                states,
                wall_clock,
                events,
            } => {
                app.add_plugins(ReplayBridgePlugin {
                    states: states.clone(),
                    events: events.clone(),
                });
                let stop = if *wall_clock {
                    FaultStop::LinkLost
                } else {
                    FaultStop::Always
                };
                (false, true, stop)
            }
        };
        // The seam camera's frames cross from the simulator's process to the controller's.
        let camera = crate::weld::camera_sim(scene).filter(|_| crate::backend::physics(scene));
        match (role, &camera) {
            (Role::Sim { topics, link }, Some(_)) => {
                app.add_plugins(CameraBridgePlugin {
                    topics: topics.clone(),
                    end: CameraEnd::Simulator,
                    process: link.process.clone(),
                });
            }
            (Role::Ctrl { topics, link }, Some(c)) => {
                app.add_plugins(CameraBridgePlugin {
                    topics: topics.clone(),
                    end: CameraEnd::Controller { world: c.world.clone() },
                    process: link.process.clone(),
                });
            }
            _ => {}
        }
        if let Some(e) = app.world().get_resource::<LinkError>() {
            return Err(RunError::Link(e.0.clone()));
        }
        app.add_plugins((
            TickPlugin { dt },
            SafetyPlugin,
            TracePlugin {
                ticks: ticks as usize,
                platform: control && matches!(kind, RunKind::Platform | RunKind::Weld),
                arm: control && arm,
                // The crossing's record, or the robot's physics readings in any physics run.
                crossing: control
                    && matches!(kind, RunKind::Platform | RunKind::Weld)
                    && (crate::registry::crosses_obstacles(controller) || crate::backend::physics(scene)),
                weld: control && weld,
            },
        ));
        if backend {
            // Alone, the hardware adapter keeps the tick on the wall clock; in a deployment on
            // the wall clock the link does.
            let pace = !matches!(role, Role::Sim { link, .. } if wall(link));
            crate::backend::add(&mut app, scene, BackendContext { arm, pace })?;
            // The seam camera stands beside the backend, where a hardware camera would.
            if let Some(camera) = camera {
                app.add_plugins(camera);
            }
        }
        if control {
            for sensor in &scene.sensors {
                let code = crate::registry::code::<SensorCode>(sensor.kind())?;
                (code.build)(sensor.spec(), &mut app, scene)?;
            }
            crate::controllers::add(&mut app, scene, plan)?;
        }
        spawn::spawn_robot(app.world_mut(), scene, dt);
        let runner = TickRunner::new(&mut app)?;
        Ok(Self {
            app,
            runner,
            ticks,
            stop,
            name: plan.name.clone(),
            kind,
        })
    }

    /// Starts the run at tick `tick` instead of 0, its path's clock at `path` (a resimulation
    /// from a log's tick: the robot's state at that tick is the scene's initial state). Call it
    /// before the first step.
    pub fn start_at(&mut self, tick: u64, path: Option<ReferenceClock>) {
        let world = self.app.world_mut();
        world.resource_mut::<ControlClock>().tick = tick;
        if let (Some(p), Some(mut clock)) = (path, world.get_resource_mut::<ReferenceClock>()) {
            *clock = p;
        }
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

    /// Runs to the end of the scene's duration (a wall-clock controller's clock may jump ahead
    /// to the backend's), or until a fault stops it: any fault in one process or in lockstep;
    /// on the wall clock, a lost link stops the controller and nothing stops the backend.
    pub fn run(mut self) -> FinishedRun {
        self.run_to_end();
        self.finish()
    }

    /// [`Simulation::run`] without finishing: the world stays open for inspection (a
    /// deployment's process reads its link's timing) before [`Simulation::finish`].
    pub fn run_to_end(&mut self) {
        self.run_to_end_with(u64::MAX, |_, _| {});
    }

    /// [`Simulation::run_to_end`], calling `each(tick, ticks)` every `every` ticks (a
    /// command's progress).
    pub fn run_to_end_with(&mut self, every: u64, mut each: impl FnMut(u64, u64)) {
        loop {
            let tick = self.app.world().resource::<ControlClock>().tick;
            if tick >= self.ticks {
                break;
            }
            if tick > 0 && tick.is_multiple_of(every) {
                each(tick, self.ticks);
            }
            self.step();
            if self.stopped() {
                break;
            }
        }
    }

    /// True once a latched fault ends the run by its process's rule: any fault in one process
    /// or in lockstep; on the wall clock, a lost link stops the controller and nothing stops
    /// the backend.
    pub fn stopped(&self) -> bool {
        match (self.stop, self.app.world().resource::<Safety>().fault()) {
            (FaultStop::Always, Some(_)) => true,
            (FaultStop::LinkLost, Some(f)) => {
                matches!(f.cause, FaultCause::StaleInput { .. } | FaultCause::Link { .. })
            }
            _ => false,
        }
    }

    /// The run so far.
    pub fn finish(mut self) -> FinishedRun {
        let world = self.app.world_mut();
        let samples = std::mem::take(&mut world.resource_mut::<PlatformTrace>().samples);
        let arm = std::mem::take(&mut world.resource_mut::<ArmTrace>().samples);
        let crossing = std::mem::take(&mut world.resource_mut::<CrossingTrace>().samples);
        let weld = std::mem::take(&mut world.resource_mut::<ferroclimb_core::WeldTrace>().samples);
        let fault = world.resource::<Safety>().fault().map(RunFault::from);
        let learned = world
            .query::<&ArmCompensator>()
            .iter(world)
            .find_map(|c| c.0.as_ref().map(|cnn| (*cnn.shape(), cnn.weights().clone())));
        FinishedRun {
            name: self.name,
            kind: self.kind,
            platform: samples,
            arm,
            crossing,
            weld,
            fault,
            learned,
        }
    }
}

/// Runs every planned run of the scene, one after another, each in its own app.
pub fn run_scene(scene: &Scene) -> Result<Vec<FinishedRun>, RunError> {
    plan(scene)
        .iter()
        .map(|p| Simulation::planned(scene, p).map(Simulation::run))
        .collect()
}
