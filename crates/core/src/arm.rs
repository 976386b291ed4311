//! Components of the arm controller: gains, reference, the CNN compensator and outputs.

use bevy_ecs::prelude::*;
use ferroclimb_control::{arm_smc::ArmGains, arm_smc::ArmStep, cnn::CnnCompensator};
use ferroclimb_model::arm::{JointReferenceSample, JointSinusoid};

/// The sliding-mode controller of arm joints 2 and 3 (§3.5, eq. 27).
#[derive(Component, Clone, Debug, PartialEq)]
pub struct ArmController {
    /// The controller's name in the scene.
    pub name: String,
    /// Gains and nominal model.
    pub gains: ArmGains,
    /// The joint numbers it drives (2 and 3 in the paper).
    pub joints: [u8; 2],
}

/// The joint trajectory the arm tracks.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub enum ArmReference {
    /// A sinusoid in the reference's time (§4.3).
    Sinusoid(JointSinusoid),
    /// A set-point another system (the weld) writes each tick; `None` holds the arm.
    Setpoint(Option<JointReferenceSample>),
}

/// The CNN compensator's weights and delay line, or `None` for plain SMC.
#[derive(Component, Clone, Debug)]
pub struct ArmCompensator(pub Option<CnnCompensator>);

/// The last arm control step, for the record. `None` before the first step and while faulted.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmTelemetry(pub Option<ArmTelemetrySample>);

/// One arm control step as recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmTelemetrySample {
    /// Measured (q, q̇) of the two joints.
    pub q: [f64; 2],
    /// Measured q̇.
    pub dq: [f64; 2],
    /// The reference used.
    pub reference: JointReferenceSample,
    /// The step's outputs.
    pub step: ArmStep,
}

/// Gravity of the world, m/s², for backends with forces.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct Gravity(pub [f64; 3]);

/// The 5-DOF arm's geometry, for forward and inverse kinematics of the torch.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ArmKinematics(pub ferroclimb_model::arm5::ArmGeometry);

/// Where the arm's base stands on the chassis (on the robot's root entity): position in the
/// chassis frame, m, and its turn about the chassis's z, rad. `ArmKinematics` works in the
/// base frame this places.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct ArmMount {
    /// (x, y, z) in the chassis frame (origin at the geometric centre), m.
    pub position: [f64; 3],
    /// Turn about the chassis's z, rad.
    pub yaw: f64,
}
