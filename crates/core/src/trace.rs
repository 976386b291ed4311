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

/// One control tick of the arm (joints 2 and 3), as written to `<controller>.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmSample {
    /// t_k, s.
    pub t: f64,
    /// Measured (q2, q3).
    pub q: [f64; 2],
    /// Desired (q2_d, q3_d).
    pub q_d: [f64; 2],
    /// Measured (q̇2, q̇3).
    pub dq: [f64; 2],
    /// e = q − q_d.
    pub e: [f64; 2],
    /// ė = q̇ − q̇_d.
    pub de: [f64; 2],
    /// s = ė + Λ e.
    pub s: [f64; 2],
    /// V_D, the compensator's output.
    pub v_d: [f64; 2],
    /// τ, N·m.
    pub tau: [f64; 2],
}

impl ArmSample {
    /// The sample of tick time `t` from the measured state and the controller's step.
    pub fn new(
        t: f64,
        q: [f64; 2],
        dq: [f64; 2],
        reference: &ferroclimb_model::arm::JointReferenceSample,
        step: &ferroclimb_control::arm_smc::ArmStep,
    ) -> Self {
        Self {
            t,
            q,
            q_d: reference.q.into(),
            dq,
            e: step.e.into(),
            de: step.de.into(),
            s: step.s.into(),
            v_d: step.v_d.into(),
            tau: step.tau.into(),
        }
    }
}

/// All arm samples of a run, preallocated.
#[derive(Resource, Clone, Debug, Default)]
pub struct ArmTrace {
    /// The samples in tick order.
    pub samples: Vec<ArmSample>,
}

impl ArmTrace {
    /// An empty trace with room for `ticks` samples.
    pub fn with_capacity(ticks: usize) -> Self {
        Self {
            samples: Vec::with_capacity(ticks),
        }
    }
}

/// One control tick of a physics run with the crossing sequence, as written to
/// `<controller>_crossing.csv`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingSample {
    /// t_k, s.
    pub t: f64,
    /// Measured pose (x, y, θ).
    pub pose: [f64; 3],
    /// Measured wheel speeds, rad/s (FL, FR, ML, MR, RL, RR).
    pub wheel_speed: [f64; 6],
    /// Leg extensions, m (front, middle, rear).
    pub leg_extension: [f64; 3],
    /// Magnet gaps, m.
    pub magnet_gap: [f64; 6],
    /// Magnet pulls, N.
    pub magnet_pull: [f64; 6],
    /// Each wheel's normal contact force, N (a physics backend's truth; NaN not measured).
    pub wheel_load: [f64; 6],
    /// The share of its friction each wheel used, |F_t| / (μ·F_n) (a physics backend's truth;
    /// NaN off the steel or not measured).
    pub wheel_grip: [f64; 6],
    /// The crossing phase as (kind, pair): see [`phase_code`].
    pub phase: (u8, u8),
    /// Adhesion margin of the pairs on the wall.
    pub margin: f64,
    /// Lidar range, m (NaN: nothing in range).
    pub lidar: f64,
}

/// All crossing samples of a run.
#[derive(Resource, Clone, Debug, Default)]
pub struct CrossingTrace {
    /// The samples in tick order.
    pub samples: Vec<CrossingSample>,
}

impl CrossingTrace {
    /// An empty trace with room for `ticks` samples.
    pub fn with_capacity(ticks: usize) -> Self {
        Self {
            samples: Vec::with_capacity(ticks),
        }
    }
}

/// The phase recorded for a physics run without a crossing machine.
pub const NO_MACHINE: (u8, u8) = (255, 255);

/// A crossing phase as numbers for the record: kind 0 Driving, 1 Approach, 2 Lift, 3 Advance,
/// 4 Lower, 5 Confirm, 6 Hold; pair 0 front, 1 middle, 2 rear, 255 none.
pub fn phase_code(p: ferroclimb_control::crossing::Phase) -> (u8, u8) {
    use ferroclimb_control::crossing::Phase;
    let pair = |p: ferroclimb_control::crossing::Pair| p.index() as u8;
    match p {
        Phase::Driving => (0, 255),
        Phase::Approach(p) => (1, pair(p)),
        Phase::Lift(p) => (2, pair(p)),
        Phase::Advance(p) => (3, pair(p)),
        Phase::Lower(p) => (4, pair(p)),
        Phase::Confirm { pair: p, .. } => (5, pair(p)),
        Phase::Hold { .. } => (6, 255),
    }
}

/// The name of a phase code, e.g. `lift front`.
pub fn phase_name((kind, pair): (u8, u8)) -> String {
    if (kind, pair) == NO_MACHINE {
        return "none".into();
    }
    let kind = ["driving", "approach", "lift", "advance", "lower", "confirm", "hold"]
        .get(usize::from(kind))
        .copied()
        .unwrap_or("unknown");
    match ["front", "middle", "rear"].get(usize::from(pair)) {
        Some(p) => format!("{kind} {p}"),
        None => kind.to_string(),
    }
}

/// One control tick of a weld, as written to `<controller>_weld.csv`. NaN where a value does
/// not exist that tick (no truth from a hardware backend, no seam seen yet).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldSample {
    /// t_k, s.
    pub t: f64,
    /// The weld phase (`WeldPhase::code`).
    pub phase: u8,
    /// The arc as commanded after the safe state: on or off.
    pub arc: bool,
    /// Where along the seam the torch should be, m.
    pub s: f64,
    /// The torch tip in surface coordinates and its height above the plate, m (truth).
    pub tip: [f64; 3],
    /// The nearest real joint point's s, m (truth).
    pub seam_s: f64,
    /// The tip's distance left of the real joint, m (truth).
    pub lateral: f64,
    /// The tip's height above the plate less the set standoff, m (truth).
    pub standoff: f64,
    /// The real joint's wander from the drawn line at `seam_s`, m (truth).
    pub wander: f64,
    /// The torch's travel (push positive) and work angles from the plate's normal, rad (truth).
    pub angles: [f64; 2],
    /// The controller's estimate of the (lateral, standoff) errors, m.
    pub estimate: [f64; 2],
    /// The latest detection placed on the surface: (s, lateral left of the drawn line), m.
    pub detected: [f64; 2],
    /// That placed detection against the real joint at its s, m (truth): the detector's error
    /// and the measured pose's that placed it.
    pub placement_error: f64,
    /// The detector's own error in the frame delivered this tick: its (across the sheet,
    /// range) against where the sheet really crossed the joint, m (truth).
    pub detector_error: [f64; 2],
    /// The platform's path moved over so far: moves made, their summed shift (m, left
    /// positive) and turn (rad).
    pub lane: [f64; 3],
    /// Camera readings the seam map refused so far.
    pub refused: f64,
    /// The chassis's estimated stance the torch was placed with: roll, pitch (rad), the legs'
    /// sink and the camera's part of it (m, positive lower).
    pub stance: [f64; 4],
    /// The chassis's true stance against the steel under it: roll, pitch (rad) and its sink
    /// below its nominal height (m, positive lower), to compare with `stance` (its legs' and
    /// the camera's parts summed) (truth).
    pub true_stance: [f64; 3],
}

/// All weld samples of a run.
#[derive(Resource, Clone, Debug, Default)]
pub struct WeldTrace {
    /// The samples in tick order.
    pub samples: Vec<WeldSample>,
}

impl WeldTrace {
    /// An empty trace with room for `ticks` samples.
    pub fn with_capacity(ticks: usize) -> Self {
        Self {
            samples: Vec::with_capacity(ticks),
        }
    }
}
