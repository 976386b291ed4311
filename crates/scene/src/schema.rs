//! The scene schema: what a `.ron` scene may contain. Unknown keys are errors; every default
//! is a named function so `ferroclimb scene expand` can print it.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::values::{AboveOne, Fraction, NonNegative, Positive, Real};

/// A whole scene: the robot, its world, the backend that simulates or drives it, the
/// controllers to run and the run settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene<R = Robot> {
    /// Name of the scene, used for the default output folder.
    pub name: String,
    /// The robot: written in place as `Inline(Robot(...))`, or `Include(file: ..., params: ...)`
    /// to share one robot between scenes. After loading it is always the resolved `Robot`.
    pub robot: R,
    /// Where the robot starts, if not where its robot file puts it.
    #[serde(default)]
    pub start: Option<PoseSpec>,
    /// The surface and gravity.
    #[serde(default)]
    pub world: World,
    /// What moves the robot: a simulator or hardware.
    pub backend: Backend,
    /// Controllers; `run` runs the scene once per controller.
    pub controllers: Vec<Controller>,
    /// Step, duration, seed and output.
    pub run: Run,
    /// How `ferroclimb launch` splits the scene into processes (default: simulator, controller
    /// and logger in lockstep).
    #[serde(default)]
    pub deployment: Deployment,
}

impl<R> Scene<R> {
    /// How the backend keeps time: the deployment's clock, else the wall clock for hardware
    /// (drives do not wait) and lockstep for a simulator.
    pub fn clock(&self) -> ClockName {
        match (self.deployment.clock, &self.backend) {
            (Some(c), _) => c,
            (None, Backend::Hardware(_)) => ClockName::WallClock,
            (None, _) => ClockName::Lockstep,
        }
    }
}

/// A scene as written in its file, before its robot include is resolved.
pub type SceneFile = Scene<Part<Robot>>;

impl Scene {
    /// The same scene with its robot written in place, as a file would hold it.
    pub fn to_file(&self) -> SceneFile {
        Scene {
            name: self.name.clone(),
            robot: Part::Inline(self.robot.clone()),
            start: None,
            world: self.world.clone(),
            backend: self.backend.clone(),
            controllers: self.controllers.clone(),
            run: self.run.clone(),
            deployment: self.deployment.clone(),
        }
    }
}

/// A part written in place or included from another file with parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Part<T> {
    /// `Include(file: "parts/x.ron", params: {"name": value})`: the file is a template in which
    /// `${name}` is replaced by the parameter's value before it is parsed.
    Include {
        /// Path relative to the including file.
        file: String,
        /// Template parameters.
        #[serde(default)]
        params: BTreeMap<String, ParamValue>,
    },
    /// The part itself.
    Inline(T),
}

/// A template parameter: a number, a boolean, or text inserted as written (e.g. `Front`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ParamValue {
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A number.
    Number(f64),
    /// Text, inserted as written.
    Text(String),
}

/// The robot: body, wheel pairs, lift legs, arm and sensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// The chassis.
    pub body: Body,
    /// Initial pose of the controlled point.
    pub initial_pose: PoseSpec,
    /// Exactly three pairs: Front, Middle and Rear.
    pub wheel_pairs: Vec<Part<WheelPairSpec>>,
    /// Exactly three legs, one per pair.
    pub lift_legs: Vec<Part<LiftLegSpec>>,
    /// The 5-DOF welding arm.
    pub arm: Arm,
    /// Sensors; a `Pose` sensor is required by the platform controller.
    pub sensors: Vec<SensorSpec>,
}

/// The chassis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Mass, kg.
    pub mass: Positive,
    /// Length, width, height, m.
    pub size: (Positive, Positive, Positive),
    /// d, true centroid offset ahead of the geometric centre, m (only backends read it).
    pub centroid_offset: Real,
    /// Payload, N.
    #[serde(default = "zero")]
    pub payload: NonNegative,
    /// Clearance under the chassis with the legs down, m (physics backends; obstacles taller
    /// than it must be crossed by lifting).
    #[serde(default = "default_belly")]
    pub belly: Positive,
}

/// A planar pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Pose")]
pub struct PoseSpec {
    /// x, m.
    pub x: Real,
    /// y, m.
    pub y: Real,
    /// θ, rad.
    pub theta: Real,
}

/// Names of the wheel pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename = "Pair")]
pub enum PairName {
    /// Leading pair.
    Front,
    /// Middle pair.
    Middle,
    /// Trailing pair.
    Rear,
}

/// Two wheels on one axle, each with a magnet under its motor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "WheelPair")]
pub struct WheelPairSpec {
    /// Which pair.
    pub pair: PairName,
    /// Axle position along the forward axis from the geometric centre, m.
    pub axle_x: Real,
    /// Distance between the left and right wheels (2b), m.
    pub track: Positive,
    /// Wheel radius r, m.
    pub radius: Positive,
    /// True if both wheels have servo drives; false for passive casters.
    pub driven: bool,
    /// The magnets of this pair.
    pub magnet: MagnetSpec,
}

/// A permanent magnet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Magnet")]
pub struct MagnetSpec {
    /// Pull force against air gap.
    pub pull: PullSpec,
    /// Air gap with the leg retracted, m.
    pub rest_gap: NonNegative,
    /// Switched off while its pair is commanded up (an electro-permanent magnet). A permanent
    /// magnet must be out-pulled by its leg, whose reaction pitches the chassis.
    #[serde(default)]
    pub switchable: bool,
}

/// Pull force of a magnet against its air gap.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Pull")]
pub enum PullSpec {
    /// F(g) = f0 / (1 + g/g0)², N.
    InverseSquare {
        /// Pull at zero gap, N.
        f0: Positive,
        /// Gap at which the pull falls to a quarter, m.
        g0: Positive,
    },
    /// Measured (gap m, force N) points, gaps strictly increasing.
    Table(Vec<(NonNegative, NonNegative)>),
}

/// An electric lift leg.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "LiftLeg")]
pub struct LiftLegSpec {
    /// The pair it lifts.
    pub pair: PairName,
    /// Stroke, m.
    pub stroke: Positive,
    /// Extension speed, m/s.
    pub speed: Positive,
}

/// The 5-DOF arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    /// Joints from the base: Rotary, Pitch, Pitch, Pitch, Rotary.
    pub joints: Vec<ArmJointSpec>,
}

/// Kind of arm joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "JointKind")]
pub enum JointKindName {
    /// Rotation about its own axis.
    Rotary,
    /// Pitch in the arm plane.
    Pitch,
}

/// One arm joint and the link after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "ArmJoint")]
pub struct ArmJointSpec {
    /// Rotary or pitch.
    pub kind: JointKindName,
    /// (lower, upper) limits, rad.
    pub limits: (Real, Real),
    /// Initial position, rad.
    #[serde(default = "zero_real")]
    pub initial: Real,
    /// Link length, m.
    pub link_length: NonNegative,
    /// Link mass, kg.
    pub link_mass: NonNegative,
}

/// A sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Sensor")]
pub enum SensorSpec {
    /// Localisation of the controlled point (x, y, θ).
    Pose {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Noise standard deviation (m and rad).
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
    /// Wheel encoders.
    Encoders {
        /// Rate, Hz.
        rate_hz: Positive,
    },
    /// IMU.
    Imu {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Noise standard deviation.
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
    /// Forward lidar distance.
    Lidar {
        /// Rate, Hz.
        rate_hz: Positive,
        /// Maximum range, m.
        range: Positive,
        /// Noise standard deviation, m.
        #[serde(default = "zero")]
        noise_std: NonNegative,
    },
}

/// The world: the steel surface and gravity. The kinematic model backend does not use it
/// (it has no forces); physics backends do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Gravity vector in the world frame, m/s².
    #[serde(default = "default_gravity")]
    pub gravity: (Real, Real, Real),
    /// The steel surface the robot is on.
    #[serde(default = "default_surface")]
    pub surface: Surface,
    /// Wheel–surface friction coefficient (physics backends).
    #[serde(default = "default_friction")]
    pub friction: Positive,
    /// Obstacles on the surface (physics backends).
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

impl Default for World {
    fn default() -> Self {
        Self {
            gravity: default_gravity(),
            surface: default_surface(),
            friction: default_friction(),
            obstacles: Vec::new(),
        }
    }
}

/// An obstacle on the surface, in the surface frame the pose is measured in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Obstacle {
    /// A box standing on the surface: a weld seam, a stiffener.
    Bar {
        /// Centre on the surface (x, y), m.
        centre: (Real, Real),
        /// Extent along x and y, m.
        size: (Positive, Positive),
        /// Height above the surface, m.
        height: Positive,
    },
}

/// The steel surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Surface {
    /// A plane through the origin with this normal (pointing away from the steel).
    Plane {
        /// Normal vector.
        normal: (Real, Real, Real),
    },
    /// A cylindrical hull of this radius, axis along the world z.
    Cylinder {
        /// Radius, m.
        radius: Positive,
    },
}

/// What moves the robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Backend {
    /// The exact kinematic model (the paper's reproduction).
    Model {
        /// Sensor faults to inject, for testing the safe state.
        #[serde(default)]
        inject: Vec<InjectedFault>,
        /// Disturbance torque on arm joints 2 and 3.
        #[serde(default)]
        arm_disturbance: Disturbance,
    },
    /// rapier3d rigid-body physics on the world's surface: magnets, lift legs, wheel contact
    /// and slip, obstacles, lidar ray casts.
    Rapier {
        /// Physics steps per control tick.
        #[serde(default = "default_substeps")]
        substeps: u32,
        /// Solver iterations per step.
        #[serde(default = "default_solver_iterations")]
        solver_iterations: u32,
        /// Wheel velocity-motor gain, N·m·s/rad.
        #[serde(default = "default_wheel_gain")]
        wheel_gain: Positive,
        /// Wheel torque limit, N·m.
        #[serde(default = "default_wheel_torque")]
        wheel_torque: Positive,
        /// How the lift legs are modelled.
        #[serde(default)]
        legs: LegModel,
        /// Lift-leg position motor of `Multibody` legs: stiffness N/m, damping N·s/m, force
        /// limit N.
        #[serde(default = "default_leg_motor")]
        leg_motor: (Positive, Positive, Positive),
        /// Height of the forward lidar above the surface, m.
        #[serde(default = "default_lidar_height")]
        lidar_height: Positive,
    },
    /// The robot's drives over Modbus (or `ferroclimb emulate drives` standing in for them),
    /// on the wall clock.
    Hardware(Box<crate::drives::Hardware>),
}

/// The rapier backend's lift legs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LegModel {
    /// Ideal position servos: each leg moves its wheels' axle anchors on the chassis at the
    /// leg's speed (the fast model; `leg_motor` does not apply).
    #[default]
    Anchored,
    /// Leg bodies on multibody prismatic joints with the `leg_motor` position servo (about
    /// three times the step time).
    Multibody,
}

/// A disturbance torque d(t) on arm joints 2 and 3.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Disturbance {
    /// No disturbance.
    #[default]
    None,
    /// d(t) = amplitude · sin(ω t), N·m (§4.3: amplitude (0.1, 0.1), ω = 1).
    Sine {
        /// Amplitude on joints 2 and 3, N·m.
        amplitude: (Real, Real),
        /// ω, rad/s.
        omega: Real,
    },
}

/// A sensor fault the simulator injects at a given time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum InjectedFault {
    /// From time `at` on, the pose sensor reports x = NaN.
    NonFinitePose {
        /// Time, s.
        at: NonNegative,
    },
    /// From time `at` on, the pose sensor reports x offset by `dx` m.
    PoseOffset {
        /// Time, s.
        at: NonNegative,
        /// Offset, m.
        dx: Real,
    },
}

/// A controller to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Controller {
    /// The adaptive sliding-mode platform controller (§3.2).
    Platform(PlatformController),
    /// The sliding-mode arm controller with optional CNN compensation (§3.5).
    Arm(ArmController),
}

impl Controller {
    /// The controller's name.
    pub fn name(&self) -> &str {
        match self {
            Self::Platform(p) => &p.name,
            Self::Arm(a) => &a.name,
        }
    }
}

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
    /// Largest |x|, |y| a pose measurement may report before it is treated as broken, m.
    #[serde(default = "default_position_limit")]
    pub position_limit: Positive,
    /// The obstacle-crossing sequence of Fig. 2 (needs a Lidar sensor and the Rapier backend).
    #[serde(default)]
    pub crossing: Option<CrossingSpec>,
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

/// The processes `ferroclimb launch` starts for each run, and how they keep time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// The processes and the plugins each one runs. `Backend` and `Controller` once each, in
    /// different processes; `Logger` at most once, alone in its process.
    #[serde(default = "default_processes")]
    pub processes: Vec<ProcessSpec>,
    /// How the backend keeps time; unset, lockstep for simulators and the wall clock for
    /// hardware (see [`Scene::clock`]).
    #[serde(default)]
    pub clock: Option<ClockName>,
    /// Wall clock: ticks without a fresh command after which the backend enters the safe state.
    #[serde(default = "default_watchdog_ticks")]
    pub watchdog_ticks: u32,
    /// The longest wait for a peer's message, ms: per tick in lockstep; for the first message
    /// and the controller's wait for state on the wall clock. `--timeout-ms` overrides it.
    #[serde(default = "default_link_timeout_ms")]
    pub link_timeout_ms: u64,
}

impl Default for Deployment {
    fn default() -> Self {
        Self {
            processes: default_processes(),
            clock: None,
            watchdog_ticks: default_watchdog_ticks(),
            link_timeout_ms: default_link_timeout_ms(),
        }
    }
}

/// One process of a deployment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename = "Process")]
pub struct ProcessSpec {
    /// Its name, in the launcher's messages and the processes' status (letters, digits, `_`, `-`).
    pub name: String,
    /// What it runs.
    pub plugins: Vec<PluginName>,
    /// Extra environment variables, e.g. `{"RUST_LOG": "info"}` for one process.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
}

/// What a deployment's process can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename = "Plugin")]
pub enum PluginName {
    /// The scene's backend (simulator or hardware adapter) and the state-publishing link.
    Backend,
    /// The run's controller, the recorder and the command-publishing link.
    Controller,
    /// The MCAP logger of every topic.
    Logger,
}

/// How the backend keeps time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename = "Clock")]
pub enum ClockName {
    /// The simulator publishes state k and steps only when command k arrives: reproducible,
    /// as fast as the processes go. A missing command is a stale-input fault after the link
    /// timeout (simulated time stands still while it waits, so no tick is missed).
    #[default]
    Lockstep,
    /// The backend ticks every dt on the wall clock, as hardware does, applying the newest
    /// command; `watchdog_ticks` ticks without a fresh one put it in the safe state, and it
    /// leaves that only after `ferroclimb reset` and a command produced after the reset.
    WallClock,
}

fn default_processes() -> Vec<ProcessSpec> {
    let p = |name: &str, plugin| ProcessSpec {
        name: name.into(),
        plugins: vec![plugin],
        env: BTreeMap::new(),
    };
    vec![
        p("log", PluginName::Logger),
        p("ctrl", PluginName::Controller),
        p("sim", PluginName::Backend),
    ]
}

fn default_watchdog_ticks() -> u32 {
    3
}

fn default_link_timeout_ms() -> u64 {
    5000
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

/// Run settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Control period dt, s. It must divide the duration.
    pub dt: Positive,
    /// Duration, s.
    pub duration: Positive,
    /// Seed of every random draw in the run.
    #[serde(default)]
    pub seed: u64,
    /// Output folder; `--out` overrides it. Empty means `out/<scene name>`.
    #[serde(default)]
    pub output: String,
    /// Robustness sweep: run every arm controller once per nominal-mass scale (named
    /// `<name>@<scale>`), instead of once at its own `nominal_mass_scale`.
    #[serde(default)]
    pub nominal_mass_sweep: Vec<Positive>,
}

fn zero() -> NonNegative {
    NonNegative::new(0.0).expect("0 is non-negative")
}

fn zero_real() -> Real {
    Real::new(0.0).expect("0 is finite")
}

fn default_gravity() -> (Real, Real, Real) {
    let r = |v| Real::new(v).expect("finite");
    (r(0.0), r(-9.81), r(0.0))
}

fn default_surface() -> Surface {
    let r = |v| Real::new(v).expect("finite");
    Surface::Plane {
        normal: (r(0.0), r(0.0), r(1.0)),
    }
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

fn default_belly() -> Positive {
    Positive::new(0.13).expect("positive")
}

fn default_friction() -> Positive {
    Positive::new(0.6).expect("positive")
}

fn default_substeps() -> u32 {
    1
}

fn default_solver_iterations() -> u32 {
    4
}

fn default_wheel_gain() -> Positive {
    Positive::new(1.0e5).expect("positive")
}

fn default_wheel_torque() -> Positive {
    Positive::new(40.0).expect("positive")
}

fn default_leg_motor() -> (Positive, Positive, Positive) {
    let p = |v| Positive::new(v).expect("positive");
    (p(1.0e6), p(2.0e4), p(1.0e4))
}

fn default_lidar_height() -> Positive {
    Positive::new(0.045).expect("positive")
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
