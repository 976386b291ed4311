//! ferroclimb: a plugin-based ECS framework for a magnetic wall-climbing welding robot.
//!
//! This facade builds a run from a scene: it picks the plugins the scene names (backend,
//! controllers, recording), spawns the robot and steps the fixed-rate `Tick` schedule.
//! `ferroclimb::prelude` re-exports what a plugin author or a test needs.
//!
//! Architecture invariant: the facade wires plugins together; it holds no math (that is in
//! `ferroclimb-model` and `ferroclimb-control`) and writes no files (that is
//! `ferroclimb-report`).

pub mod backend;
pub mod bare;
pub mod controllers;
pub mod plan;
pub mod registry;
pub mod sim;
pub mod weld;

pub use ferroclimb_bridge as bridge;
pub use ferroclimb_control as control;
pub use ferroclimb_core as core;
pub use ferroclimb_hardware as hardware;
pub use ferroclimb_ipc as ipc;
pub use ferroclimb_model as model;
pub use ferroclimb_register_map as register_map;
pub use ferroclimb_report as report;
pub use ferroclimb_report::{FinishedRun, RunFault, RunKind};
pub use ferroclimb_scene as scene;
pub use plan::{RunError, RunPlan, plan, ticks};
pub use registry::{BackendContext, BackendPlugin, ControllerPlugin, PLUGIN_API, Registry, SensorPlugin, load};
pub use sim::{Role, Simulation, run_scene};

/// What plugin authors and tests usually need.
pub mod prelude {
    pub use ferroclimb_core::{
        ControlClock, Fault, FaultCause, PlatformSample, PlatformTrace, Safety, SafetyPlugin, Tick, TickPlugin,
        TickRunner, TickSet, ecs::*, platform::*, robot::*,
    };
    pub use ferroclimb_plugin_control::{ArmControlPlugin, PlatformControlPlugin};
    pub use ferroclimb_record::TracePlugin;
    pub use ferroclimb_scene::{LoadedScene, Scene, SceneError};

    pub use crate::registry::{
        BackendContext, BackendPlugin, ControllerPlugin, PLUGIN_API, Registry, SensorPlugin, load,
    };
    pub use ferroclimb_sim_model::ModelBackendPlugin;

    pub use crate::sim::{Simulation, run_scene};
    pub use ferroclimb_report::FinishedRun;
}
