//! The scene schema: what a `.ron` scene may contain, one file per section. Unknown keys are
//! errors; every default is a named function beside its field, so `ferroclimb scene expand`
//! can print it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::values::Real;

mod backend;
mod controller;
mod deployment;
pub mod hardware;
mod robot;
mod run;
mod world;

pub use backend::*;
pub use controller::*;
pub use deployment::*;
pub use robot::*;
pub use run::*;
pub use world::*;

/// A whole scene: the robot, its world, the backend that simulates or drives it, the
/// controllers to run and the run settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene<R = Robot> {
    /// The scene format this file is written in ([`FORMAT`]); unset, the current one. A file
    /// of another format is refused before anything else in it is read.
    #[serde(default = "current_format")]
    pub format: u32,
    /// Name of the scene, used for the default output folder.
    pub name: String,
    /// The robot: written in place as `Inline(Robot(...))`, or `Include(file: ..., params: ...)`
    /// to share one robot between scenes. After loading it is always the resolved `Robot`.
    pub robot: R,
    /// Where the robot starts, if not where its robot file puts it.
    #[serde(default)]
    pub start: Option<PoseSpec>,
    /// The surface and gravity.
    #[serde(default)]
    pub world: World,
    /// What moves the robot: a simulator or hardware.
    pub backend: Backend,
    /// Controllers; `run` runs the scene once per controller.
    pub controllers: Vec<Controller>,
    /// Sensor plugins: software that produces measurements for the controllers from other
    /// measurements (an estimator), in the controller's process.
    #[serde(default)]
    pub sensors: Vec<SensorPlugin>,
    /// Step, duration, seed and output.
    pub run: Run,
    /// How `ferroclimb launch` splits the scene into processes (default: simulator, controller
    /// and logger in lockstep).
    #[serde(default)]
    pub deployment: Deployment,
}

impl<R> Scene<R> {
    /// How the backend keeps time: the deployment's clock, else its kind's (the wall clock for
    /// hardware, whose drives do not wait; lockstep for a simulator).
    pub fn clock(&self) -> ClockName {
        self.deployment.clock.unwrap_or(self.backend.kind().clock)
    }
}

/// A sensor plugin: `Kind(params...)` of a registered sensor kind.
pub type SensorPlugin = crate::kind::Entry<crate::kind::SensorSlot>;

/// The scene format this crate reads and writes: 1 is the format with plugin kinds
/// (`Kind(params...)` entries in `controllers`, `backend` and `sensors`). A change that an older
/// scene would be misread under increments it.
pub const FORMAT: u32 = 1;

fn current_format() -> u32 {
    FORMAT
}

/// A scene as written in its file, before its robot include is resolved.
pub type SceneFile = Scene<Part<Robot>>;

impl Scene {
    /// The same scene with its robot written in place, as a file would hold it.
    pub fn to_file(&self) -> SceneFile {
        Scene {
            format: self.format,
            name: self.name.clone(),
            robot: Part::Inline(self.robot.clone()),
            start: None,
            world: self.world.clone(),
            backend: self.backend.clone(),
            controllers: self.controllers.clone(),
            sensors: self.sensors.clone(),
            run: self.run.clone(),
            deployment: self.deployment.clone(),
        }
    }
}

/// A part written in place or included from another file with parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Part<T> {
    /// `Include(file: "parts/x.ron", params: {"name": value})`: the file is a template in which
    /// `${name}` is replaced by the parameter's value before it is parsed.
    Include {
        /// Path relative to the including file.
        file: String,
        /// Template parameters.
        #[serde(default)]
        params: BTreeMap<String, ParamValue>,
    },
    /// The part itself.
    Inline(T),
}

/// A template parameter: a number, a boolean, or text inserted as written (e.g. `Front`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A number.
    Number(f64),
    /// Text, inserted as written.
    Text(String),
}

pub(super) fn zero_real() -> Real {
    Real::new(0.0).expect("0 is finite")
}
