//! The in-memory record of a run, one sample per control tick.

use bevy_ecs::prelude::*;

/// One control tick of the platform, as written to `<controller>.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformSample {
    /// t_k, s.
    pub t: f64,
    /// Measured pose (x, y, θ).
    pub pose: [f64; 3],
    /// Reference pose (x_d, y_d, θ_d).
    pub pose_d: [f64; 3],
    /// Tracking error (x_e, y_e, θ_e), eq. (3).
    pub error: [f64; 3],
    /// Sliding variables (s1, s2), eq. (5).
    pub s: [f64; 2],
    /// Commanded (v, ω).
    pub twist: [f64; 2],
    /// Reference (v_d, ω_d).
    pub twist_d: [f64; 2],
    /// d̂ used at this tick.
    pub d_hat: f64,
}

/// All samples of a run, preallocated so recording does not allocate in the tick.
#[derive(Resource, Clone, Debug, Default)]
pub struct PlatformTrace {
    /// The samples in tick order.
    pub samples: Vec<PlatformSample>,
}

impl PlatformTrace {
    /// An empty trace with room for `ticks` samples.
    pub fn with_capacity(ticks: usize) -> Self {
        Self {
            samples: Vec::with_capacity(ticks),
        }
    }
}
