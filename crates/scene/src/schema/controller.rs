//! The controllers: the adaptive platform SMC with its reaching laws and crossing, and the arm SMC with its CNN.

use serde::{Deserialize, Serialize};

use crate::values::{AboveOne, Fraction, NonNegative, Positive, Real};

use super::*;

/// A controller to run: `Kind(name: ..., params...)` of a registered controller kind
/// (ferroclimb's own are `Platform` and `Arm`).
pub type Controller = crate::kind::Entry<crate::kind::ControllerSlot>;

/// The arm controller of eq. (27) on joints 2 and 3.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmController {
    /// Name; also the CSV file name. Letters, digits, `_` and `-`.
    pub name: String,
    /// The joint trajectory to track.
    #[serde(default)]
    pub reference: JointReference,
    /// Λ = diag(λ2, λ3).
    #[serde(default = "default_lambda")]
    pub lambda: (Positive, Positive),
    /// β.
    #[serde(default = "default_beta")]
    pub beta: Positive,
    /// η.
    #[serde(default = "default_eta")]
    pub eta: NonNegative,
    /// The nominal model M0 = k M (eq. 11–12): the controller's belief about the link masses.
    #[serde(default = "default_nominal_mass_scale")]
    pub nominal_mass_scale: Positive,
    /// Largest |τ| the controller may command before it faults, N·m.
    #[serde(default = "default_torque_limit")]
    pub torque_limit: Positive,
    /// The compensator V_D.
    #[serde(default)]
    pub compensator: Compensator,
}

/// Joint trajectories.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum JointReference {
    /// §4.3: q_d = (cos t, sin t).
    #[default]
    Paper,
    /// Wherever a `Weld` controller puts the torch (only in a weld's `arm`).
    Torch,
    /// q_d,i = offset_i + cos_i cos ω t + sin_i sin ω t.
    Sinusoid {
        /// Offsets, rad.
        offset: (Real, Real),
        /// Cosine amplitudes, rad.
        cos: (Real, Real),
        /// Sine amplitudes, rad.
        sin: (Real, Real),
        /// ω, rad/s.
        omega: Real,
    },
}

/// What compensates the model uncertainty.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Compensator {
    /// V_D = 0: plain (or, with a large η, robust) SMC.
    #[default]
    None,
    /// The online-learning CNN of §3.4.
    Cnn(CnnSpec),
}

/// The CNN compensator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CnnSpec {
    /// Network shape; Table 3 by default.
    #[serde(default)]
    pub shape: CnnShapeSpec,
    /// Initial weights.
    pub init: WeightsInit,
    /// r_w.
    #[serde(default = "default_rate")]
    pub rate_weights: Positive,
    /// r_b.
    #[serde(default = "default_rate")]
    pub rate_biases: Positive,
    /// Per time (scale dt) or per sample (scale 1).
    #[serde(default)]
    pub update: UpdateName,
    /// Which layers learn.
    #[serde(default)]
    pub layers: LayersName,
    /// Inference-mode batch normalisation with this ε after each convolution, or none.
    #[serde(default)]
    pub batch_norm: Option<Positive>,
    /// Largest |V_D| before the network counts as diverged.
    #[serde(default = "default_output_limit")]
    pub output_limit: Positive,
}

/// The CNN's shape.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CnnShapeSpec {
    /// z, delayed errors in the input.
    pub delays: u8,
    /// M1, conv1 kernels.
    pub conv1_kernels: u8,
    /// Width of a conv1 kernel (its height is the 2 joints).
    pub conv1_width: u8,
    /// M2, conv2 kernels.
    pub conv2_kernels: u8,
}

impl Default for CnnShapeSpec {
    fn default() -> Self {
        Self {
            delays: 5,
            conv1_kernels: 5,
            conv1_width: 2,
            conv2_kernels: 5,
        }
    }
}

/// Where the initial weights come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum WeightsInit {
    /// A weights file (relative to the scene), e.g. `cnn_init_seed0.ron` or a run's saved weights.
    File(String),
    /// U[−1, 1] from this seed.
    Uniform(u64),
}

/// Update scale names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum UpdateName {
    /// θ̇ = −r ∂L/∂θ (scale dt).
    #[default]
    PerTime,
    /// One step of r per sample.
    PerSample,
}

/// Learned-layer names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LayersName {
    /// Every layer learns.
    #[default]
    All,
    /// Only the output layer learns.
    OutputOnly,
}

/// The adaptive platform controller (eq. 5–8).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformController {
    /// Name; also the CSV file name. Letters, digits, `_` and `-`.
    pub name: String,
    /// The trajectory to track.
    pub reference: Reference,
    /// R1, the reaching law of s1 (v row of Table 2).
    pub law_v: ReachingLawSpec,
    /// R2, the reaching law of s2 (ω row of Table 2).
    pub law_omega: ReachingLawSpec,
    /// γ, adaptation gain.
    pub gamma: Positive,
    /// d̂(0), initial estimate of the centroid offset, m.
    pub d_hat0: Real,
    /// Which adaptive law (eq. 8).
    #[serde(default)]
    pub adaptive_law: AdaptiveLawName,
    /// Smallest |denominator| of eq. 7 before the controller faults.
    #[serde(default = "default_min_denominator")]
    pub min_denominator: Positive,
    /// k in s2's A = arctan(k v_d y_e), s/m² (eq. 5 is k = 1). The lateral error comes back at
    /// about k·v_d² per second: at welding speeds (10 mm/s) k = 1 leaves it to the arm.
    #[serde(default = "default_lateral_gain")]
    pub lateral_gain: Positive,
    /// (lower, upper) bounds of d̂, m, onto which the adaptive law is projected. `None`: the
    /// body's half length either way (the centroid lies within the body).
    #[serde(default)]
    pub d_hat_range: Option<(Real, Real)>,
    /// Largest |x|, |y| a pose measurement may report before it is treated as broken, m.
    #[serde(default = "default_position_limit")]
    pub position_limit: Positive,
    /// The obstacle-crossing sequence of Fig. 2 (needs a Lidar sensor and the Rapier backend).
    #[serde(default)]
    pub crossing: Option<CrossingSpec>,
    /// What the lift legs do while the reference turns: `Skid` (nothing: the default) or
    /// `LiftEnds(mm: 3.5)` (an experiment, docs/physics.md: the front and rear legs raise their
    /// pairs by `mm` while ω_d ≠ 0, and the robot turns about its middle axle: the controller
    /// steers by that axle meanwhile, and the reference's `d` belongs there, 0 for the paper's
    /// robot).
    #[serde(default)]
    pub turning: Turning,
}

/// How the platform turns on a wall.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Turning {
    /// Skid-steering with all six wheels down.
    #[default]
    Skid,
    /// The front and rear legs raise their pairs by `mm` while the reference turns, lowering
    /// them on its straights.
    LiftEnds {
        /// How far, mm.
        mm: Positive,
        /// The least adhesion margin of the magnets as they hold, checked every tick the pairs
        /// are up; below it they are put down for the rest of the turn (default 1.5, as for a
        /// crossing's lift).
        #[serde(default = "default_min_margin")]
        min_margin: Positive,
    },
}

/// Reference trajectories.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Reference {
    /// The platform model driven by constant (v_d, ω_d) with offset d from `start`.
    Consistent {
        /// Start pose.
        start: PoseSpec,
        /// v_d, m/s.
        v_d: Real,
        /// ω_d, rad/s.
        omega_d: Real,
        /// d of the reference model, m.
        d: Real,
    },
    /// Along the seam a `Weld` controller welds, at its travel speed (only in a weld's
    /// `platform`).
    Seam,
    /// The paper's printed x_d = cos t, y_d = sin t, θ_d = t (inconsistent with v_d, ω_d).
    Literal {
        /// v_d, m/s.
        v_d: Real,
        /// ω_d, rad/s.
        omega_d: Real,
    },
    /// A preset path as the operator sets it (§4.2): lines and arcs in mm at a speed in
    /// mm/min, from `start`; the reference stands at the end afterwards.
    Preset {
        /// Start pose.
        start: PoseSpec,
        /// Speed along the path, mm/min (the robot's limit is 1800).
        speed_mm_min: Positive,
        /// The pieces, at most 8.
        pieces: Vec<PieceSpec>,
        /// d of the reference model, m.
        #[serde(default = "zero_real")]
        d: Real,
    },
}

/// A piece of a preset path.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Piece")]
pub enum PieceSpec {
    /// Straight ahead.
    Line {
        /// Length, mm.
        mm: Positive,
    },
    /// An arc.
    Arc {
        /// Radius, mm.
        radius_mm: Positive,
        /// Angle, degrees, positive to the left.
        degrees: Real,
    },
}

/// Reaching laws.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "ReachingLaw")]
pub enum ReachingLawSpec {
    /// The new law, eq. (6).
    New {
        /// k1 > 0.
        k1: Positive,
        /// k2 > 0.
        k2: Positive,
        /// k3 > 0.
        k3: Positive,
        /// a > 1.
        a: AboveOne,
        /// 0 < b < 1.
        b: Fraction,
        /// 0 < α < 1.
        #[serde(default = "default_alpha")]
        alpha: Fraction,
    },
    /// R(s) = −k sgn s.
    ConstantRate {
        /// k > 0.
        k: Positive,
    },
    /// R(s) = −ε sgn s − k s.
    Exponential {
        /// ε > 0.
        epsilon: Positive,
        /// k > 0.
        k: Positive,
    },
    /// R(s) = −k |s|^α sgn s.
    Power {
        /// k > 0.
        k: Positive,
        /// 0 < α < 1.
        alpha: Fraction,
    },
}

/// Adaptive law variants (eq. 8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "AdaptiveLaw")]
pub enum AdaptiveLawName {
    /// The law the Lyapunov proof needs (ω in the last term).
    #[default]
    Derived,
    /// The law as printed (ω_d in the last term).
    Printed,
}

/// Thresholds and geometry of the obstacle crossing (Fig. 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Crossing")]
pub struct CrossingSpec {
    /// A lidar range at or below this is an obstacle, m.
    #[serde(default = "default_trigger_range")]
    pub trigger_range: Positive,
    /// Depth of an obstacle along the travel (the lidar sees its near face only), m.
    #[serde(default = "default_obstacle_depth")]
    pub obstacle_depth: Positive,
    /// Distance kept between a wheel and the obstacle, m.
    #[serde(default = "default_clearance")]
    pub clearance: Positive,
    /// Leg extension that clears the obstacle, m (at most the stroke).
    #[serde(default = "default_lift_height")]
    pub lift_height: Positive,
    /// An extension within this of its target has arrived, m.
    #[serde(default = "default_extension_tolerance")]
    pub extension_tolerance: Positive,
    /// A magnet within this of its rest gap is attached, m.
    #[serde(default = "default_gap_tolerance")]
    pub gap_tolerance: Positive,
    /// Time with a lowered pair's magnets at rest gap that confirms adhesion, s.
    #[serde(default = "default_confirm_time")]
    pub confirm_time: Positive,
    /// Longest wait for that confirmation before holding, s.
    #[serde(default = "default_confirm_timeout")]
    pub confirm_timeout: Positive,
    /// The least adhesion margin of the pairs left on the wall that allows a lift.
    #[serde(default = "default_min_margin")]
    pub min_margin: Positive,
    /// Forward speed while crossing, m/s.
    #[serde(default = "default_creep_speed")]
    pub creep_speed: Positive,
}

fn default_alpha() -> Fraction {
    Fraction::new(0.5).expect("0.5 is a fraction")
}

fn default_min_denominator() -> Positive {
    Positive::new(1e-3).expect("positive")
}

fn default_position_limit() -> Positive {
    Positive::new(1e3).expect("positive")
}

fn default_lambda() -> (Positive, Positive) {
    (
        Positive::new(10.0).expect("positive"),
        Positive::new(10.0).expect("positive"),
    )
}

fn default_beta() -> Positive {
    Positive::new(100.0).expect("positive")
}

fn default_eta() -> NonNegative {
    NonNegative::new(1.0).expect("non-negative")
}

fn default_nominal_mass_scale() -> Positive {
    Positive::new(0.8).expect("positive")
}

fn default_torque_limit() -> Positive {
    Positive::new(1000.0).expect("positive")
}

fn default_rate() -> Positive {
    Positive::new(5.0).expect("positive")
}

fn default_output_limit() -> Positive {
    Positive::new(1e4).expect("positive")
}

fn default_trigger_range() -> Positive {
    Positive::new(0.30).expect("positive")
}

fn default_obstacle_depth() -> Positive {
    Positive::new(0.09).expect("positive")
}

fn default_clearance() -> Positive {
    Positive::new(0.03).expect("positive")
}

fn default_lift_height() -> Positive {
    Positive::new(0.095).expect("positive")
}

fn default_extension_tolerance() -> Positive {
    Positive::new(0.004).expect("positive")
}

fn default_gap_tolerance() -> Positive {
    Positive::new(0.0015).expect("positive")
}

fn default_confirm_time() -> Positive {
    Positive::new(0.05).expect("positive")
}

fn default_confirm_timeout() -> Positive {
    Positive::new(5.0).expect("positive")
}

fn default_min_margin() -> Positive {
    Positive::new(1.5).expect("positive")
}

fn default_creep_speed() -> Positive {
    Positive::new(0.03).expect("positive")
}

/// The welding job (docs/welding.md): the platform follows a seam of the world at the travel
/// speed, the arm holds the torch on the joint the seam camera finds, and the weld sequence
/// strikes and puts out the arc.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeldController {
    /// Name; also the CSV files' name. Letters, digits, `_` and `-`.
    pub name: String,
    /// The seam to weld, by its name in `world.seams`.
    pub seam: String,
    /// Travel speed along the seam, mm/min.
    pub speed_mm_min: Positive,
    /// Where the weld starts along the seam's drawn line, m.
    #[serde(default = "zero_non_negative")]
    pub start: NonNegative,
    /// Where it ends, m; the seam's end if absent.
    #[serde(default)]
    pub end: Option<Positive>,
    /// Tip to plate, m.
    #[serde(default = "default_standoff")]
    pub standoff: Positive,
    /// The torch's lean along the travel from the plate's normal, degrees (positive: the tip
    /// leads, a push angle; negative: a drag angle).
    #[serde(default = "zero_real")]
    pub travel_angle_deg: Real,
    /// Largest lateral and standoff error the arc burns with, m.
    #[serde(default = "default_weld_tolerance")]
    pub tolerance: Positive,
    /// How long the torch may be out of tolerance before the arc goes out, ms.
    #[serde(default = "default_out_of_tolerance_ms")]
    pub out_of_tolerance_ms: Positive,
    /// How long the torch holds tolerance at the start before the arc strikes, ms.
    #[serde(default = "default_settle_ms")]
    pub settle_ms: Positive,
    /// How long the camera may not see the seam where the torch is before the weld stops, ms.
    #[serde(default = "default_seam_loss_ms")]
    pub seam_loss_ms: Positive,
    /// How far the torch lifts when parked at the end, m.
    #[serde(default = "default_park_lift")]
    pub park_lift: Positive,
    /// Over an obstacle across the seam: how far from it the arc goes out and strikes again
    /// (the nozzle's radius and a margin), m.
    #[serde(default = "default_hop_clearance")]
    pub hop_clearance: Positive,
    /// How high the torch lifts over it, m (above the obstacle's height).
    #[serde(default = "default_hop_lift")]
    pub hop_lift: Positive,
    /// The longest obstacle the torch hops, m; longer, the weld stops.
    #[serde(default = "default_longest_obstacle")]
    pub longest_obstacle: Positive,
    /// How far back over the weld an arc that paused (the platform's crossing stood still)
    /// strikes again, m (the torch goes back by this and the way the settle takes).
    #[serde(default = "default_restart_overlap")]
    pub restart_overlap: Positive,
    /// The standoff follows the plate's height as the camera's newest readings place it,
    /// averaged over this long, ms (the chassis tilts while a leg lifts; the map's height at
    /// the torch was placed with the frame of 3 s before). 0: the map's height only.
    #[serde(default = "default_height_window_ms")]
    pub height_window_ms: NonNegative,
    /// How much lower on the steel the chassis stands than its legs say (the wheels' contacts
    /// and the magnets' pull) is taken from the plate's height in the camera's readings,
    /// low-passed over this long, ms (a trailing torch on a hull stands where the steel's normal
    /// leans from the chassis's: a chassis lower than thought puts it behind where the weld
    /// thinks it along the seam). 0: the legs' sink only.
    #[serde(default = "default_ride_height_ms")]
    pub ride_height_ms: NonNegative,
    /// The joint prefilter's natural frequency, rad/s.
    #[serde(default = "default_prefilter")]
    pub prefilter: Positive,
    /// The prefilter feeds the joint targets' rate forward, low-passed over this long, ms, so
    /// a target moving at a steady rate (the travel, the chassis slipping under the arm) is
    /// followed without the plain filter's lag of 2·rate/ω. 0: no feedforward.
    #[serde(default = "default_rate_feedforward_ms")]
    pub rate_feedforward_ms: NonNegative,
    /// The part of that rate that moves the torch across the seam (the robot slipping
    /// sideways: 1 mm in 40 ms down a hull) is low-passed over this long instead, ms: it must
    /// be followed fast, while the chassis's jolts along the seam, fed forward as fast, make
    /// the travel speed uneven. A slower low-pass carries the slip's rate on after the chassis
    /// sticks again (5 ms: 0.5–0.6 mm across on three hull seeds of eight; 2 ms: at most 0.44).
    /// Used only with `rate_feedforward_ms` above 0.
    #[serde(default = "default_lateral_feedforward_ms")]
    pub lateral_feedforward_ms: NonNegative,
    /// The chassis's roll and pitch against the steel from the IMU, turning the frame the
    /// torch and the camera's readings are placed through (the chassis rocks on its wheels):
    /// the gyro's high-pass time constant about an axis gravity does not show, ms. 0: no
    /// estimate, the chassis taken as parallel to the steel.
    #[serde(default = "default_tilt_highpass_ms")]
    pub tilt_highpass_ms: NonNegative,
    /// How slowly the accelerometer's gravity pulls the tilt toward what it shows, where it
    /// shows it (the chassis's jolts are in it too), ms. 0: the gyro alone.
    #[serde(default = "default_tilt_gravity_ms")]
    pub tilt_gravity_ms: NonNegative,
    /// The fastest the prefilter moves a joint's reference, rad/s.
    #[serde(default = "default_joint_speed_limit")]
    pub joint_speed_limit: Positive,
    /// The largest acceleration of a joint's reference, rad/s².
    #[serde(default = "default_joint_accel_limit")]
    pub joint_accel_limit: Positive,
    /// Hold the arm in its starting posture: the platform alone puts the torch on the seam
    /// (the baseline that shows what the arm buys).
    #[serde(default)]
    pub hold_arm: bool,
    /// Keep the torch inside the arm's reach: when the arm holds it further across the seam
    /// than `band` from where its starting posture puts it, the platform's path changes lane
    /// toward the seam (docs/welding.md, "The workspace edge"). Absent: the path stays on the
    /// drawn line.
    #[serde(default)]
    pub lane_change: Option<LaneChangeSpec>,
    /// The platform controller: a `Platform(...)` entry with `reference: Seam`.
    pub platform: Controller,
    /// The arm controller of joints 2 and 3: an `Arm(...)` entry with `reference: Torch`;
    /// joints 1, 4 and 5 are held by their drives' position loops.
    pub arm: Controller,
}

/// When and how a weld's platform path moves over toward the seam.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "LaneChange")]
pub struct LaneChangeSpec {
    /// How far across the seam the arm may hold the torch from where its starting posture
    /// puts it before the path moves over, m.
    #[serde(default = "default_lane_band")]
    pub band: Positive,
    /// The radius of the lane change's two arcs, m: the larger, the less the heading turns
    /// (and the trailing torch swings), the longer the straight it takes.
    #[serde(default = "default_lane_radius")]
    pub radius: Positive,
    /// The reach across is averaged over this long before it is judged, ms (the chassis's
    /// heading wobble swings the trailing torch).
    #[serde(default = "default_lane_smoothing_ms")]
    pub smoothing_ms: Positive,
}

fn default_lane_band() -> Positive {
    Positive::new(0.02).expect("positive")
}

fn default_lane_radius() -> Positive {
    Positive::new(4.0).expect("positive")
}

fn default_lane_smoothing_ms() -> Positive {
    Positive::new(1000.0).expect("positive")
}

fn zero_non_negative() -> NonNegative {
    NonNegative::new(0.0).expect("zero")
}

fn default_standoff() -> Positive {
    Positive::new(0.003).expect("positive")
}

fn default_weld_tolerance() -> Positive {
    Positive::new(0.0005).expect("positive")
}

fn default_out_of_tolerance_ms() -> Positive {
    Positive::new(200.0).expect("positive")
}

fn default_settle_ms() -> Positive {
    Positive::new(300.0).expect("positive")
}

fn default_seam_loss_ms() -> Positive {
    Positive::new(500.0).expect("positive")
}

fn default_park_lift() -> Positive {
    Positive::new(0.05).expect("positive")
}

fn default_hop_clearance() -> Positive {
    Positive::new(0.01).expect("positive")
}

fn default_hop_lift() -> Positive {
    Positive::new(0.10).expect("positive")
}

fn default_restart_overlap() -> Positive {
    Positive::new(0.003).expect("positive")
}

fn default_longest_obstacle() -> Positive {
    Positive::new(0.3).expect("positive")
}

fn default_height_window_ms() -> NonNegative {
    NonNegative::new(200.0).expect("non-negative")
}

fn default_ride_height_ms() -> NonNegative {
    NonNegative::new(2000.0).expect("non-negative")
}

fn default_prefilter() -> Positive {
    Positive::new(60.0).expect("positive")
}

fn default_rate_feedforward_ms() -> NonNegative {
    NonNegative::new(20.0).expect("non-negative")
}

fn default_lateral_gain() -> Positive {
    Positive::new(1.0).expect("positive")
}

fn default_lateral_feedforward_ms() -> NonNegative {
    NonNegative::new(2.0).expect("non-negative")
}

fn default_tilt_highpass_ms() -> NonNegative {
    NonNegative::new(1000.0).expect("non-negative")
}

fn default_tilt_gravity_ms() -> NonNegative {
    NonNegative::new(3000.0).expect("non-negative")
}

fn default_joint_speed_limit() -> Positive {
    Positive::new(1.0).expect("positive")
}

fn default_joint_accel_limit() -> Positive {
    Positive::new(10.0).expect("positive")
}

/// The seam detector of `ferroclimb_vision::detect` (a sensor kind: `sensors:
/// [SeamDetector()]`): the groove in every frame of the robot's SeamCamera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeamDetector {
    /// A column's stripe must stand this many grey levels above the background.
    #[serde(default = "default_min_contrast")]
    pub min_contrast: Positive,
    /// Steel this much deeper than the plate line is groove, m.
    #[serde(default = "default_min_depth")]
    pub min_depth: Positive,
}

fn default_min_contrast() -> Positive {
    Positive::new(50.0).expect("positive")
}

fn default_min_depth() -> Positive {
    Positive::new(0.0003).expect("positive")
}
