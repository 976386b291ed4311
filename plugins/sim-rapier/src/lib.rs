//! The rapier3d backend: the robot as rigid bodies on a steel surface.
//!
//! Owns the physics world (private: controllers only see measurements). Reads wheel speed and
//! lift-leg commands; writes pose (with the sensor's seeded noise), encoders, leg extensions,
//! magnet gaps and the lidar range — the same components as the model backend, so a scene
//! swaps one for the other in its `backend` line.

pub mod physics;
