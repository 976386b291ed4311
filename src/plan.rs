//! What a scene asks to run: its planned runs (one per controller, or per scale of a mass
//! sweep), their length in ticks, and why a run could not be set up.

use ferroclimb_scene::{Scene, schema::Controller};

use crate::registry::{self, ControllerCode};

/// A run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The plugins the scene selected do not form a valid tick schedule.
    #[error(transparent)]
    Schedule(#[from] ferroclimb_core::tick::ScheduleError),
    /// A controller could not be built from its scene entry.
    #[error(transparent)]
    Scene(#[from] ferroclimb_scene::SceneError),
    /// The link to the other processes could not be opened.
    #[error("{0}")]
    Link(String),
    /// The hardware backend could not reach its drives.
    #[error("hardware: {0}")]
    Hardware(String),
    /// A plugin could not be added (a kind registered outside the registry, or its own error).
    #[error("plugin: {0}")]
    Plugin(String),
}

/// One run of a scene: a controller, its name, and for arm controllers the nominal-mass scale.
#[derive(Clone, Debug, PartialEq)]
pub struct RunPlan {
    /// The run's name (the controller's, with `@<scale>` in a sweep).
    pub name: String,
    /// The controller.
    pub controller: Controller,
    /// Nominal model = scale × true masses (arm controllers).
    pub mass_scale: f64,
}

impl RunPlan {
    /// The run of one controller on its own settings (an arm controller's nominal model at its
    /// `nominal_mass_scale`), named as the controller.
    pub fn of(controller: &Controller) -> Self {
        let mass_scale =
            registry::code::<ControllerCode>(controller.kind()).map_or(1.0, |c| (c.mass_scale)(controller.spec()));
        Self {
            name: controller.name().into(),
            controller: controller.clone(),
            mass_scale,
        }
    }
}

/// Every run of a scene: what each controller's kind says its runs are (one per controller;
/// for arm controllers one per scale of `run.nominal_mass_sweep` when it is set, named
/// `<controller>@<scale>`).
pub fn plan(scene: &Scene) -> Vec<RunPlan> {
    let mut plans = Vec::new();
    for c in &scene.controllers {
        let runs = match registry::code::<ControllerCode>(c.kind()) {
            Ok(code) => (code.runs)(c.spec(), scene),
            Err(_) => vec![(c.name().to_string(), 1.0)],
        };
        plans.extend(runs.into_iter().map(|(name, mass_scale)| RunPlan {
            name,
            controller: c.clone(),
            mass_scale,
        }));
    }
    plans
}

/// Number of ticks in a scene's run (validated to be whole).
pub fn ticks(scene: &Scene) -> u64 {
    (scene.run.duration.get() / scene.run.dt.get()).round() as u64
}
