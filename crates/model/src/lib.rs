//! Pure models of the wall-climbing welding robot (Cui et al., Processes 2024, 12, 881).
//!
//! Owns the platform kinematics and error dynamics (eq. 1–4), the reference trajectories of
//! §4.1, the wheel/unicycle conversion, the arm's joint-2/3 dynamics M, C, G (eq. 10), the
//! 5-DOF arm's forward and inverse kinematics and its Newton–Euler dynamics, magnet pull curves, weld seams (drawn line, fit-up wander, groove) and the surface's
//! unrolled coordinates, the adhesion margin of the
//! pairs on the wall (slide, pull-off, tip), the legs that keep a chassis on a hull, seeded
//! noise and a fixed-step RK4 integrator.
//!
//! Architecture invariant: plain functions over nalgebra types. Nothing here knows about the
//! ECS, processes, files or scenes; everything is testable and benchmarkable alone.

pub mod adhesion;
pub mod arm;
pub mod arm5;
pub mod arm_dynamics;
pub mod hull;
pub mod integrate;
pub mod magnet;
pub mod noise;
pub mod platform;
pub mod reference;
pub mod seam;
pub mod surface;

pub use integrate::rk4_step;
pub use platform::{DiffDrive, Pose, TrackingError, Twist};
pub use reference::{ConstantTwistPath, PathPiece, PresetPath, ReferenceSample, ReferenceTrajectory};
