//! What the rapier backend builds: the robot (chassis, wheel pairs with their legs and
//! magnets, the arm), the world (steel, gravity, friction, bars) and the solver settings. Plain
//! data, no rapier types, so a test or a bench describes a robot without the ECS.

use ferroclimb_model::{Pose, magnet::PullCurve};

use crate::arm::ArmSpec;

/// One wheel pair with its lift leg and magnets.
#[derive(Clone, Debug, PartialEq)]
pub struct PairSpec {
    /// Axle position along the body's forward axis, m.
    pub axle_x: f64,
    /// Distance between the two wheels, m.
    pub track: f64,
    /// Wheel radius, m.
    pub radius: f64,
    /// Wheels with a servo drive (else they roll freely).
    pub driven: bool,
    /// Magnet pull against air gap.
    pub pull: PullCurve,
    /// Air gap with the leg down, m.
    pub rest_gap: f64,
    /// The magnets are electro-permanent: they pull only while engaged ([`Physics::set_magnets`]).
    /// Permanent magnets always pull: to lift, the leg must out-pull them (2 × 781 N at the
    /// rest gap here) and the reaction pitches the chassis onto the other pairs.
    pub switchable: bool,
    /// Leg stroke, m.
    pub stroke: f64,
    /// Leg speed, m/s.
    pub leg_speed: f64,
}

/// The robot.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotSpec {
    /// Chassis mass (with everything on it), kg.
    pub mass: f64,
    /// Payload, N (carried as mass at the centroid).
    pub payload: f64,
    /// Chassis box: length, width, height, m.
    pub size: [f64; 3],
    /// Centroid ahead of the geometric centre, m.
    pub centroid_offset: f64,
    /// Clearance under the chassis with the legs down, m.
    pub belly: f64,
    /// Front, middle, rear.
    pub pairs: [PairSpec; 3],
    /// Initial pose of the geometric centre on the surface.
    pub initial: Pose,
    /// Lidar height above the surface, m (it looks forward from the chassis front).
    pub lidar_height: f64,
    /// The arm as multibody links (its mass leaves the chassis); `None` keeps it rigid on the
    /// chassis, as its held joints do.
    pub arm: Option<ArmSpec>,
}

/// A bar on the surface (a weld seam, a stiffener), axis-aligned in the surface frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bar {
    /// Centre on the surface, m.
    pub centre: [f64; 2],
    /// Extent along x and y, m.
    pub size: [f64; 2],
    /// Height above the surface, m.
    pub height: f64,
}

/// The steel's shape.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Steel {
    /// The plane z = 0.
    #[default]
    Plane,
    /// The outside of a cylindrical hull whose surface passes through the origin with its
    /// outward normal +z there, axis along y (through (0, ·, −radius)). The pose is in the
    /// hull's unrolled coordinates: x is the arc length around it from the origin, y the
    /// distance along its axis, θ the heading from the circumferential direction.
    Cylinder {
        /// Radius, m.
        radius: f64,
    },
}

/// The world.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldSpec {
    /// The steel surface.
    pub steel: Steel,
    /// Gravity in the surface frame (at the origin, for a hull), m/s².
    pub gravity: [f64; 3],
    /// Wheel–surface friction coefficient.
    pub friction: f64,
    /// Obstacles.
    pub bars: Vec<Bar>,
}

/// Solver and actuator settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhysicsSettings {
    /// Physics steps per control tick.
    pub substeps: u32,
    /// Solver iterations.
    pub solver_iterations: usize,
    /// Wheel velocity-motor gain, N·m·s/rad (a velocity motor is a damper: creep = load / gain).
    pub wheel_gain: f64,
    /// Wheel torque limit, N·m.
    pub wheel_torque: f64,
    /// Leg position motor stiffness N/m, damping N·s/m, force limit N.
    pub leg_motor: [f64; 3],
    /// How the lift legs are joined to the chassis.
    pub legs: LegJoints,
    /// How the arm is simulated.
    pub arm: ArmJoints,
}

/// How the lift legs are modelled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LegJoints {
    /// No leg bodies: each wheel's axle joint hangs on the chassis at its leg's position, which
    /// moves at the leg's speed toward its target, the wheels with it (an ideal position servo:
    /// the leg motor's gains and force limit do not apply). Each magnet pulls on its wheel's
    /// axle, on the same line of action as at its face. A third of the multibody's step time.
    #[default]
    Anchored,
    /// Leg bodies on reduced-coordinate prismatic joints with position motors, one multibody
    /// with the chassis: the leg's servo stiffness and force limit act, and its mass matrix
    /// is factorised every step (two thirds of a step).
    Multibody,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        Self {
            substeps: 1,
            solver_iterations: 4,
            wheel_gain: 1.0e5,
            wheel_torque: 40.0,
            leg_motor: [1.0e6, 2.0e4, 1.0e4],
            legs: LegJoints::default(),
            arm: ArmJoints::default(),
        }
    }
}

/// How the 5-DOF arm is simulated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ArmJoints {
    /// The links as rapier multibody links rooted on the chassis: rapier factorises the whole
    /// multibody's mass matrix, the chassis's 6 degrees of freedom with the arm's 5, and
    /// couples every wheel's axle to it (`crate::arm::ArmBodies`).
    #[default]
    Multibody,
    /// The arm's own recursive Newton–Euler dynamics on the moving chassis, stepped beside
    /// rapier's: the chassis carries the arm's locked inertia at its present posture, and the
    /// arm's motion within it as a wrench (`crate::articulated`).
    Articulated,
}
