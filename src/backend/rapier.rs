//! `backend: Rapier(...)`: the rapier3d world (steel, gravity in the surface frame, friction,
//! obstacles) and the solver settings. The robot comes from its entities.

use bevy_app::App;
use ferroclimb_scene::{
    Scene,
    schema::{ArmModel, LegModel, Obstacle, RapierBackend, Surface},
    spawn::surface_gravity,
};

use crate::{
    plan::RunError,
    registry::{BackendContext, BackendPlugin},
};

impl BackendPlugin for RapierBackend {
    const PHYSICS: bool = true;

    fn build(&self, app: &mut App, scene: &Scene, context: BackendContext) -> Result<(), RunError> {
        if let Some(plugin) = plugin(scene, context.arm) {
            app.add_plugins(plugin);
        }
        Ok(())
    }
}
use ferroclimb_sim_rapier::{
    RapierBackendPlugin,
    spec::{ArmJoints, Bar, LegJoints, PhysicsSettings, Steel, WorldSpec},
};

/// The rapier backend for `scene`, or `None` if its backend is not `Rapier`; with `arm`, the
/// arm is simulated as multibody links (for an arm controller's run), else it stays rigid on
/// the chassis as its held joints keep it.
pub fn plugin(scene: &Scene, arm: bool) -> Option<RapierBackendPlugin> {
    let RapierBackend {
        substeps,
        solver_iterations,
        wheel_gain,
        wheel_torque,
        legs,
        leg_motor,
        lidar_height,
        arm: arm_model,
    } = scene.backend.get::<RapierBackend>()?;
    let g = surface_gravity(scene);
    let world = WorldSpec {
        steel: match &scene.world.surface {
            Surface::Plane { .. } => Steel::Plane,
            Surface::Cylinder { radius } => Steel::Cylinder { radius: radius.get() },
        },
        gravity: [g.x, g.y, g.z],
        friction: scene.world.friction.get(),
        bars: scene
            .world
            .obstacles
            .iter()
            .map(|o| match o {
                Obstacle::Bar { centre, size, height } => Bar {
                    centre: [centre.0.get(), centre.1.get()],
                    size: [size.0.get(), size.1.get()],
                    height: height.get(),
                },
            })
            .collect(),
    };
    let settings = PhysicsSettings {
        substeps: *substeps,
        solver_iterations: *solver_iterations as usize,
        wheel_gain: wheel_gain.get(),
        wheel_torque: wheel_torque.get(),
        leg_motor: [leg_motor.0.get(), leg_motor.1.get(), leg_motor.2.get()],
        legs: match legs {
            LegModel::Anchored => LegJoints::Anchored,
            LegModel::Multibody => LegJoints::Multibody,
        },
        arm: match arm_model {
            ArmModel::Multibody => ArmJoints::Multibody,
            ArmModel::Articulated => ArmJoints::Articulated,
        },
    };
    Some(RapierBackendPlugin {
        world,
        settings,
        lidar_height: lidar_height.get(),
        simulate_arm: arm,
        seed: scene.run.seed,
        dt: scene.run.dt.get(),
    })
}
