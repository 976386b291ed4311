//! iceoryx2 messages and topics of ferroclimb, defined once for every process.
//!
//! Owns the `#[repr(C)]` message types (SI units, a sequence number and a time stamp each,
//! named with `#[type_name("ferroclimb::…")]` so every process agrees on them), each topic's
//! service name and QoS, and node creation with dead-node clean-up.
//!
//! Architecture invariant: no other crate names an iceoryx2 service or builds a QoS; they use
//! [`topics`]. iceoryx2 is pinned to one exact version in the workspace.
//!
//! The ECS bridges that use these live in `plugins/bridge` (they need the ECS vocabulary of
//! `ferroclimb-core`, which this crate must not depend on, so that tools such as the logger stay
//! free of the ECS).

pub mod camera;
pub mod json;
pub mod messages;
pub mod node;
pub mod topics;
pub mod wire;

pub use messages::{
    ActuatorCommand, Heartbeat, LogProgress, OperatorCommand, Reset, RobotState, Status, Telemetry, Text, WeldTruth,
};
pub use node::{IpcError, open_node};
pub use topics::{Topic, TopicSet};
