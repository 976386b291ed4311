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

impl PlatformSample {
    /// The sample of tick time `t` from the measured pose and the controller's telemetry.
    pub fn new(t: f64, pose: ferroclimb_model::Pose, telemetry: &crate::platform::TelemetrySample) -> Self {
        let (step, r) = (telemetry.step, telemetry.reference);
        Self {
            t,
            pose: pose.into(),
            pose_d: r.pose.into(),
            error: step.error.into(),
            s: [step.surface.s1, step.surface.s2],
            twist: [step.twist.v, step.twist.omega],
            twist_d: [r.twist.v, r.twist.omega],
            d_hat: telemetry.d_hat_used,
        }
    }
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
