//! Where a scene's `controllers` entry becomes controller plugins and entities: the platform
//! SMC (with the obstacle crossing and, on a hull, the legs that follow it) and the arm SMC.

use bevy_app::App;
use ferroclimb_plugin_control::{
    ArmControlPlugin, CrossingPlugin, CrossingSettings, HullLegsPlugin, PlatformControlPlugin,
};
use ferroclimb_scene::{
    Scene,
    schema::{Controller, CrossingSpec, Surface},
    spawn,
};

use crate::plan::{RunError, RunPlan};

/// Adds the planned run's controller to `app`: its plugins and its entity.
pub(crate) fn add(app: &mut App, scene: &Scene, plan: &RunPlan) -> Result<(), RunError> {
    match &plan.controller {
        Controller::Platform(spec) => {
            app.add_plugins(PlatformControlPlugin {
                position_limit: spec.position_limit.get(),
            });
            if let Surface::Cylinder { radius } = &scene.world.surface {
                app.add_plugins(HullLegsPlugin { radius: radius.get() });
            }
            if let Some(c) = &spec.crossing {
                app.add_plugins(crossing_plugin(scene, c));
            }
            spawn::spawn_platform_controller(app.world_mut(), scene, spec);
        }
        Controller::Arm(spec) => {
            app.add_plugins(ArmControlPlugin);
            spawn::spawn_arm_controller(app.world_mut(), scene, spec, &plan.name, plan.mass_scale)?;
        }
    }
    Ok(())
}

/// The obstacle crossing of a platform controller: its thresholds (times as whole ticks), the
/// surface gravity and the friction the adhesion margin is computed with.
pub fn crossing_plugin(scene: &Scene, c: &CrossingSpec) -> CrossingPlugin {
    let dt = scene.run.dt.get();
    let ticks = |s: f64| (s / dt).round().max(1.0) as u32;
    let g = spawn::surface_gravity(scene);
    CrossingPlugin {
        settings: CrossingSettings {
            trigger_range: c.trigger_range.get(),
            obstacle_depth: c.obstacle_depth.get(),
            clearance: c.clearance.get(),
            lift_height: c.lift_height.get(),
            extension_tolerance: c.extension_tolerance.get(),
            gap_tolerance: c.gap_tolerance.get(),
            confirm_ticks: ticks(c.confirm_time.get()),
            confirm_timeout: ticks(c.confirm_timeout.get()),
            min_margin: c.min_margin.get(),
            creep_speed: c.creep_speed.get(),
        },
        gravity: [g.x, g.y, g.z],
        friction: scene.world.friction.get(),
    }
}
