//! The backend entry: which world the controllers talk to (model, rapier, hardware) and its settings.

use serde::{Deserialize, Serialize};

use crate::values::{NonNegative, Positive, Real};

/// What moves the robot: `Kind(params...)` of a registered backend kind (ferroclimb's own
/// are `Model`, `Rapier` and `Hardware`).
pub type Backend = crate::kind::Entry<crate::kind::BackendSlot>;

/// `Model(...)`: the exact kinematic model (the paper's reproduction).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Model")]
pub struct ModelBackend {
    /// Sensor faults to inject, for testing the safe state.
    #[serde(default)]
    pub inject: Vec<InjectedFault>,
    /// Disturbance torque on arm joints 2 and 3.
    #[serde(default)]
    pub arm_disturbance: Disturbance,
}

/// `Rapier(...)`: rapier3d rigid-body physics on the world's surface: magnets, lift legs,
/// wheel contact and slip, obstacles, lidar ray casts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Rapier")]
pub struct RapierBackend {
    /// Physics steps per control tick.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Solver iterations per step.
    #[serde(default = "default_solver_iterations")]
    pub solver_iterations: u32,
    /// Wheel velocity-motor gain, N·m·s/rad.
    #[serde(default = "default_wheel_gain")]
    pub wheel_gain: Positive,
    /// Wheel torque limit, N·m.
    #[serde(default = "default_wheel_torque")]
    pub wheel_torque: Positive,
    /// How the lift legs are modelled.
    #[serde(default)]
    pub legs: LegModel,
    /// Lift-leg position motor of `Multibody` legs: stiffness N/m, damping N·s/m, force
    /// limit N.
    #[serde(default = "default_leg_motor")]
    pub leg_motor: (Positive, Positive, Positive),
    /// Height of the forward lidar above the surface, m.
    #[serde(default = "default_lidar_height")]
    pub lidar_height: Positive,
    /// How the 5-DOF arm is simulated, when a run simulates it.
    #[serde(default)]
    pub arm: ArmModel,
}

impl Default for RapierBackend {
    fn default() -> Self {
        Self {
            substeps: default_substeps(),
            solver_iterations: default_solver_iterations(),
            wheel_gain: default_wheel_gain(),
            wheel_torque: default_wheel_torque(),
            legs: LegModel::default(),
            leg_motor: default_leg_motor(),
            lidar_height: default_lidar_height(),
            arm: ArmModel::default(),
        }
    }
}

/// The rapier backend's lift legs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LegModel {
    /// Ideal position servos: each leg moves its wheels' axle anchors on the chassis at the
    /// leg's speed (the fast model; `leg_motor` does not apply).
    #[default]
    Anchored,
    /// Leg bodies on multibody prismatic joints with the `leg_motor` position servo (about
    /// three times the step time).
    Multibody,
}

/// The rapier backend's arm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ArmModel {
    /// The links as rapier multibody links rooted on the chassis.
    #[default]
    Multibody,
    /// The arm's own Newton–Euler dynamics stepped beside rapier's chassis, which carries the
    /// arm's inertia at its posture and the wrench of its motion (docs/physics.md, "The arm's
    /// own dynamics"; a weld scene's step in about a third of the time).
    Articulated,
}

/// A disturbance torque d(t) on arm joints 2 and 3.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Disturbance {
    /// No disturbance.
    #[default]
    None,
    /// d(t) = amplitude · sin(ω t), N·m (§4.3: amplitude (0.1, 0.1), ω = 1).
    Sine {
        /// Amplitude on joints 2 and 3, N·m.
        amplitude: (Real, Real),
        /// ω, rad/s.
        omega: Real,
    },
}

/// A sensor fault the simulator injects at a given time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum InjectedFault {
    /// From time `at` on, the pose sensor reports x = NaN.
    NonFinitePose {
        /// Time, s.
        at: NonNegative,
    },
    /// From time `at` on, the pose sensor reports x offset by `dx` m.
    PoseOffset {
        /// Time, s.
        at: NonNegative,
        /// Offset, m.
        dx: Real,
    },
}

fn default_substeps() -> u32 {
    1
}

fn default_solver_iterations() -> u32 {
    4
}

fn default_wheel_gain() -> Positive {
    Positive::new(1.0e5).expect("positive")
}

fn default_wheel_torque() -> Positive {
    Positive::new(40.0).expect("positive")
}

fn default_leg_motor() -> (Positive, Positive, Positive) {
    let p = |v| Positive::new(v).expect("positive");
    (p(1.0e6), p(2.0e4), p(1.0e4))
}

fn default_lidar_height() -> Positive {
    Positive::new(0.045).expect("positive")
}
