//! The plugin registry: every kind a scene may name in `controllers`, `backend` and `sensors`,
//! registered by name with its own serde parameter type and the code that adds its plugins.
//!
//! ferroclimb's own kinds go through it exactly as a user's do: [`Registry::paper`] is nothing
//! but `Registry::empty()` and five registrations. A scene loaded through a registry keeps its
//! kinds in its entries, so a [`crate::Simulation`] built from it needs no registry.
//! The contract each kind keeps is `docs/plugins.md`.

use std::{any::Any, fmt::Debug, path::Path, sync::Arc};

use bevy_app::App;
use ferroclimb_report::RunKind;
use ferroclimb_scene::{
    LoadedScene, Scene, SceneError,
    kind::{Kind, Kinds, Problem, Slot, Spec},
    load::Resolver,
    schema::{ClockName, Controller},
};
use serde::{Serialize, de::DeserializeOwned};

use crate::plan::{RunError, RunPlan};

/// The version of the plugin API in this crate: the traits below, the components and tick
/// sets of `docs/plugins.md`. A plugin states the version it was written for with
/// [`Registry::require_api`]; a change that breaks plugins increments it.
pub const PLUGIN_API: u32 = 1;

/// A controller kind: its parameters are `Self`, parsed from `Kind(name: ..., ...)`.
pub trait ControllerPlugin: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static {
    /// It runs once per scale of `run.nominal_mass_sweep` (its `runs` reads the sweep); a
    /// sweep in a scene with no such controller is refused.
    const MASS_SWEEP: bool = false;

    /// Its name: runs, CSV files and traces are named after it (letters, digits, `_`, `-`).
    fn name(&self) -> &str;

    /// What it controls: the platform (wheels, legs, magnets) or the arm. It decides which
    /// trace is recorded and whether the simulators simulate the arm.
    fn controls(&self) -> RunKind;

    /// Checks against the loaded scene that its own parameters cannot make (a sensor it needs,
    /// a backend it cannot run on); a problem names the keys it concerns.
    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        let _ = scene;
        Ok(())
    }

    /// Reads what its parameters name in files (an include, a weights file), relative to the
    /// scene, before the checks; errors point where the scene names the file.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        let _ = resolver;
        Ok(())
    }

    /// The scale of its nominal model against the true one (the paper's M0 = k M; 1 for a
    /// controller without a model), for its own run.
    fn mass_scale(&self) -> f64 {
        1.0
    }

    /// Its runs, each a name and the nominal-model scale it is built with; by default one run
    /// named after the controller, at [`ControllerPlugin::mass_scale`].
    fn runs(&self, scene: &Scene) -> Vec<(String, f64)> {
        let _ = scene;
        vec![(self.name().to_string(), self.mass_scale())]
    }

    /// Whether the crossing trace is recorded (obstacle-crossing controllers).
    fn crosses_obstacles(&self) -> bool {
        false
    }

    /// Adds its plugins and spawns its entities for one run.
    fn build(&self, app: &mut App, scene: &Scene, run: &RunPlan) -> Result<(), RunError>;
}

/// What a backend is told when it is added.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BackendContext {
    /// An arm controller runs: a simulator simulates the arm.
    pub arm: bool,
    /// The backend keeps the tick on the wall clock itself (a hardware adapter alone; in a
    /// wall-clock deployment the link does).
    pub pace: bool,
}

/// A backend kind: the world the controllers talk to, a simulator or a hardware adapter.
pub trait BackendPlugin: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static {
    /// How it keeps time when the deployment does not say: `Lockstep` for a simulator (it waits
    /// for each command), `WallClock` for hardware (drives do not wait).
    const CLOCK: ClockName = ClockName::Lockstep;

    /// It simulates the world's geometry (obstacles, contacts) and records physics readings
    /// (slip, magnet gaps): obstacles may be set, and the crossing trace is kept.
    const PHYSICS: bool = false;

    /// Checks against the loaded scene.
    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        let _ = scene;
        Ok(())
    }

    /// Reads what its parameters name in files (an include, a weights file), relative to the
    /// scene, before the checks; errors point where the scene names the file.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        let _ = resolver;
        Ok(())
    }

    /// Adds its plugins. The robot is spawned afterwards from the scene as entities, which it
    /// reads in its systems.
    fn build(&self, app: &mut App, scene: &Scene, context: BackendContext) -> Result<(), RunError>;
}

/// A sensor kind: software that turns measurements into other measurements (an estimator),
/// run in the controller's process between the backend's readings and the controllers.
pub trait SensorPlugin: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static {
    /// Checks against the loaded scene.
    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        let _ = scene;
        Ok(())
    }

    /// Reads what its parameters name in files (an include, a weights file), relative to the
    /// scene, before the checks; errors point where the scene names the file.
    fn resolve(&mut self, resolver: &mut Resolver<'_>) -> Result<(), SceneError> {
        let _ = resolver;
        Ok(())
    }

    /// Adds its plugins (systems in `TickSet::Estimate`).
    fn build(&self, app: &mut App, scene: &Scene) -> Result<(), RunError>;
}

/// How the facade adds a controller kind's plugins, kept in the kind's payload.
pub(crate) struct ControllerCode {
    pub controls: fn(&dyn Spec) -> Option<RunKind>,
    pub mass_scale: fn(&dyn Spec) -> f64,
    pub runs: fn(&dyn Spec, &Scene) -> Vec<(String, f64)>,
    pub crosses_obstacles: fn(&dyn Spec) -> bool,
    pub build: fn(&dyn Spec, &mut App, &Scene, &RunPlan) -> Result<(), RunError>,
}

/// How the facade adds a backend kind's plugins.
pub(crate) struct BackendCode {
    pub physics: bool,
    pub build: fn(&dyn Spec, &mut App, &Scene, BackendContext) -> Result<(), RunError>,
}

/// How the facade adds a sensor kind's plugins.
pub(crate) struct SensorCode {
    pub build: fn(&dyn Spec, &mut App, &Scene) -> Result<(), RunError>,
}

fn resolve_as<T: ControllerPlugin>(s: &mut dyn Spec, r: &mut Resolver<'_>) -> Result<(), SceneError> {
    match s.as_any_mut().downcast_mut::<T>() {
        Some(t) => t.resolve(r),
        None => Ok(()),
    }
}

fn typed<T: 'static>(spec: &dyn Spec) -> Result<&T, RunError> {
    spec.as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| RunError::Plugin(format!("parameters {spec:?} are not of their kind's type")))
}

/// The code kept with a kind, by slot.
pub(crate) fn code<T: 'static>(kind: &Kind) -> Result<&T, RunError> {
    kind.payload
        .downcast_ref::<T>()
        .ok_or_else(|| RunError::Plugin(format!("{kind:?} was not registered through ferroclimb's registry")))
}

/// The kinds a scene may name, and how to add their plugins.
#[derive(Clone, Debug, Default)]
pub struct Registry {
    kinds: Kinds,
    api: Vec<(String, u32)>,
}

impl Registry {
    /// A registry with no kinds at all.
    pub fn empty() -> Self {
        Self::default()
    }

    /// ferroclimb's own kinds: the controllers `Platform` (the paper's adaptive SMC, its
    /// crossing and hull legs), `Arm` (the SMC with its CNN) and `Weld` (the welding job), the
    /// sensor `SeamDetector`, the backends `Model`, `Rapier` and `Hardware`.
    pub fn paper() -> Self {
        let mut r = Self::empty();
        crate::controllers::register(&mut r);
        crate::weld::register(&mut r);
        crate::backend::register(&mut r);
        r
    }

    /// Registers controller kind `name` with parameters `T`.
    pub fn controller<T: ControllerPlugin>(&mut self, name: &'static str) -> &mut Self {
        let code = ControllerCode {
            controls: |s| s.as_any().downcast_ref::<T>().map(T::controls),
            mass_scale: |s| s.as_any().downcast_ref::<T>().map_or(1.0, T::mass_scale),
            runs: |s, scene| {
                s.as_any()
                    .downcast_ref::<T>()
                    .map(|t| t.runs(scene))
                    .unwrap_or_default()
            },
            crosses_obstacles: |s| s.as_any().downcast_ref::<T>().is_some_and(T::crosses_obstacles),
            build: |s, app, scene, run| typed::<T>(s)?.build(app, scene, run),
        };
        let kind = Kind::new::<T>(Slot::Controller, name, Arc::new(code) as Arc<dyn Any + Send + Sync>)
            .with_label(|s| s.as_any().downcast_ref::<T>().map(T::name))
            .with_resolve(resolve_as::<T>)
            .with_mass_sweep(T::MASS_SWEEP)
            .with_check(|s, scene| match s.as_any().downcast_ref::<T>() {
                Some(t) => t.check(scene),
                None => Ok(()),
            });
        self.kinds.add(kind);
        self
    }

    /// Registers backend kind `name` with parameters `T`.
    pub fn backend<T: BackendPlugin>(&mut self, name: &'static str) -> &mut Self {
        let code = BackendCode {
            physics: T::PHYSICS,
            build: |s, app, scene, context| typed::<T>(s)?.build(app, scene, context),
        };
        let kind = Kind::new::<T>(Slot::Backend, name, Arc::new(code) as Arc<dyn Any + Send + Sync>)
            .with_clock(T::CLOCK)
            .with_geometry(T::PHYSICS)
            .with_resolve(|s, r| match s.as_any_mut().downcast_mut::<T>() {
                Some(t) => t.resolve(r),
                None => Ok(()),
            })
            .with_check(|s, scene| match s.as_any().downcast_ref::<T>() {
                Some(t) => t.check(scene),
                None => Ok(()),
            });
        self.kinds.add(kind);
        self
    }

    /// Registers sensor kind `name` with parameters `T`.
    pub fn sensor<T: SensorPlugin>(&mut self, name: &'static str) -> &mut Self {
        let code = SensorCode {
            build: |s, app, scene| typed::<T>(s)?.build(app, scene),
        };
        let kind =
            Kind::new::<T>(Slot::Sensor, name, Arc::new(code) as Arc<dyn Any + Send + Sync>).with_check(|s, scene| {
                match s.as_any().downcast_ref::<T>() {
                    Some(t) => t.check(scene),
                    None => Ok(()),
                }
            });
        self.kinds.add(kind);
        self
    }

    /// Records that the plugins of `who` were written for plugin API `version`; [`Registry::check_api`]
    /// refuses a registry holding a version other than [`PLUGIN_API`].
    pub fn require_api(&mut self, who: &str, version: u32) -> &mut Self {
        self.api.push((who.to_string(), version));
        self
    }

    /// Every plugin's API version is this crate's.
    pub fn check_api(&self) -> Result<(), String> {
        match self.api.iter().find(|(_, v)| *v != PLUGIN_API) {
            Some((who, v)) => Err(format!(
                "the plugins of `{who}` were written for plugin API {v}; this ferroclimb has plugin API {PLUGIN_API}"
            )),
            None => Ok(()),
        }
    }

    /// The kinds, for the scene loader.
    pub fn kinds(&self) -> &Kinds {
        &self.kinds
    }

    /// The names registered in `slot`, sorted.
    pub fn names(&self, slot: Slot) -> Vec<&'static str> {
        self.kinds.names(slot)
    }

    /// Reads, resolves and validates the scene at `path` with these kinds.
    pub fn load(&self, path: impl AsRef<Path>) -> Result<LoadedScene, SceneError> {
        ferroclimb_scene::load(path, &self.kinds)
    }

    /// Parses, resolves and validates scene `text` (errors reported against `path`).
    pub fn load_str(&self, path: &Path, text: &str) -> Result<LoadedScene, SceneError> {
        ferroclimb_scene::load_str(path, text, &self.kinds)
    }
}

/// What a planned run's controller controls.
pub(crate) fn controls(controller: &Controller) -> Result<RunKind, RunError> {
    let code = code::<ControllerCode>(controller.kind())?;
    (code.controls)(controller.spec()).ok_or_else(|| RunError::Plugin(format!("{:?}: wrong parameters", controller)))
}

/// Whether a scene's controller drives the platform (its kind's [`ControllerPlugin::controls`]
/// is [`RunKind::Platform`]): the console runs such a controller of a user's kind as the scene
/// writes it.
pub fn drives_platform(controller: &Controller) -> bool {
    controls(controller).is_ok_and(|k| k == RunKind::Platform)
}

/// Whether a planned run's controller crosses obstacles.
pub(crate) fn crosses_obstacles(controller: &Controller) -> bool {
    code::<ControllerCode>(controller.kind()).is_ok_and(|c| (c.crosses_obstacles)(controller.spec()))
}

/// Reads the scene at `path` with ferroclimb's own kinds ([`Registry::paper`]).
pub fn load(path: impl AsRef<Path>) -> Result<LoadedScene, SceneError> {
    Registry::paper().load(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plugin_written_for_another_api_is_refused_by_name() {
        let mut r = Registry::paper();
        assert_eq!(r.check_api(), Ok(()));
        r.require_api("old-plugins", PLUGIN_API + 1);
        assert_eq!(
            r.check_api().unwrap_err(),
            format!(
                "the plugins of `old-plugins` were written for plugin API {}; this ferroclimb has plugin API {PLUGIN_API}",
                PLUGIN_API + 1
            )
        );
    }
}
