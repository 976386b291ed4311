//! ECS systems around `ferroclimb-control`: the platform's adaptive sliding-mode controller,
//! the obstacle-crossing sequence, the legs that follow a hull or lighten the end pairs in a turn, the arm's sliding-mode controller with its
//! online-learning CNN, the seam detector and the welding job.
//!
//! Owns the systems that check measurements (Estimate), run the controllers (Control) and
//! turn their outputs into actuator set-points (Actuate). They read only measurements and
//! write only commands; they never touch a backend's state.

mod adhesion;
mod arm;
pub mod crossing;
mod hull;
mod platform;
mod seam;
mod turn;
mod weld;

pub use adhesion::AdhesionWatchPlugin;
pub use arm::ArmControlPlugin;
pub use crossing::{Crossing, CrossingPlugin, CrossingSettings};
pub use hull::HullLegsPlugin;
pub use platform::{PlatformControlPlugin, WheelCommands};
pub use seam::SeamDetectorPlugin;
pub use turn::{LEFT_THE_WALL, TurnLegs, TurnLegsPlugin};
pub use weld::{WELD_HISTORY, WeldPlugin};
