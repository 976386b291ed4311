//! Turning a resolved scene into entities and the pure-math parameter structs.

use bevy_ecs::prelude::*;
use ferroclimb_control::{AdaptiveLaw, NewReachingLaw, PlatformGains, ReachingLaw};
use ferroclimb_core::{
    platform::{CentroidEstimate, PlatformCommand, PlatformController, PlatformReference, PlatformTelemetry},
    robot::{
        ArmJoint, ArmJointCommand, Body, DriveGeometry, ImuMeasurement, InitialPose, JointKind, JointState,
        LidarMaxRange, LidarRange, LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetCommand, MagnetGap,
        MagnetPull, PoseMeasurement, Robot, Sensor, SensorKind, Side, Wheel, WheelContact, WheelPair, WheelSpeed,
        WheelSpeedCommand,
    },
};
use ferroclimb_model::{
    ConstantTwistPath, DiffDrive, PathPiece, Pose, PresetPath, ReferenceTrajectory, Twist, adhesion::surface_axes,
    magnet::PullCurve,
};
use nalgebra::Vector3;

use crate::{
    schema::{self, AdaptiveLawName, JointKindName, PairName, Part, PullSpec, ReachingLawSpec, Reference, SensorSpec},
    validate::sensor_rate,
};

/// The wheel pair of a scene name.
pub fn wheel_pair(p: PairName) -> WheelPair {
    match p {
        PairName::Front => WheelPair::Front,
        PairName::Middle => WheelPair::Middle,
        PairName::Rear => WheelPair::Rear,
    }
}

/// A pose from its scene form.
pub fn pose(p: &schema::PoseSpec) -> Pose {
    Pose::new(p.x.get(), p.y.get(), p.theta.get())
}

/// The reaching law of a scene entry.
pub fn reaching_law(spec: &ReachingLawSpec) -> ReachingLaw {
    match *spec {
        ReachingLawSpec::New {
            k1,
            k2,
            k3,
            a,
            b,
            alpha,
        } => ReachingLaw::New(NewReachingLaw::new(
            k1.get(),
            k2.get(),
            k3.get(),
            a.get(),
            b.get(),
            alpha.get(),
        )),
        ReachingLawSpec::ConstantRate { k } => ReachingLaw::ConstantRate { k: k.get() },
        ReachingLawSpec::Exponential { epsilon, k } => ReachingLaw::Exponential {
            epsilon: epsilon.get(),
            k: k.get(),
        },
        ReachingLawSpec::Power { k, alpha } => ReachingLaw::Power {
            k: k.get(),
            alpha: alpha.get(),
        },
    }
}

/// The bounds of d̂ for a platform controller entry: its own, else the body's half length.
pub fn d_hat_range(scene: &schema::Scene, spec: &schema::PlatformController) -> [f64; 2] {
    match spec.d_hat_range {
        Some((lo, hi)) => [lo.get(), hi.get()],
        None => {
            let half = scene.robot.body.size.0.get() / 2.0;
            [-half, half]
        }
    }
}

/// The gains of a platform controller entry of `scene`.
pub fn platform_gains(scene: &schema::Scene, spec: &schema::PlatformController) -> PlatformGains {
    PlatformGains {
        law_v: reaching_law(&spec.law_v),
        law_omega: reaching_law(&spec.law_omega),
        gamma: spec.gamma.get(),
        adaptive: match spec.adaptive_law {
            AdaptiveLawName::Derived => AdaptiveLaw::Derived,
            AdaptiveLawName::Printed => AdaptiveLaw::Printed,
        },
        min_denominator: spec.min_denominator.get(),
        d_hat_range: d_hat_range(scene, spec),
        lateral_gain: spec.lateral_gain.get(),
    }
}

/// The reference trajectory of a platform controller entry.
pub fn reference(spec: &Reference) -> ReferenceTrajectory {
    match spec {
        Reference::Consistent { start, v_d, omega_d, d } => ReferenceTrajectory::Consistent(ConstantTwistPath::new(
            pose(start),
            Twist::new(v_d.get(), omega_d.get()),
            d.get(),
        )),
        Reference::Literal { v_d, omega_d } => ReferenceTrajectory::Literal {
            twist: Twist::new(v_d.get(), omega_d.get()),
        },
        // Only a weld's platform has it (the checks refuse it elsewhere), and the weld builds
        // that path from its seam (`spawn_platform_controller_on`).
        Reference::Seam => ReferenceTrajectory::Consistent(ConstantTwistPath::new(
            ferroclimb_model::Pose::zeros(),
            Twist::new(0.0, 0.0),
            0.0,
        )),
        Reference::Preset {
            start,
            speed_mm_min,
            pieces,
            d,
        } => {
            let pieces: Vec<PathPiece> = pieces.iter().map(path_piece).collect();
            // Validation checks what `PresetPath::new` refuses; the fallback only keeps this total.
            match PresetPath::new(pose(start), &pieces, speed_mm_min.get() / 60_000.0, d.get()) {
                Some(path) => ReferenceTrajectory::Preset(path),
                None => {
                    ReferenceTrajectory::Consistent(ConstantTwistPath::new(pose(start), Twist::new(0.0, 0.0), d.get()))
                }
            }
        }
    }
}

/// A preset path's piece in SI units.
pub fn path_piece(p: &schema::PieceSpec) -> PathPiece {
    match *p {
        schema::PieceSpec::Line { mm } => PathPiece::Line(mm.get() / 1000.0),
        schema::PieceSpec::Arc { radius_mm, degrees } => {
            PathPiece::Arc(radius_mm.get() / 1000.0, degrees.get().to_radians())
        }
    }
}

/// The pull curve of a magnet spec.
pub fn pull_curve(spec: &PullSpec) -> PullCurve {
    match spec {
        PullSpec::InverseSquare { f0, g0 } => PullCurve::InverseSquare {
            f0: f0.get(),
            g0: g0.get(),
        },
        PullSpec::Table(points) => PullCurve::Table(points.iter().map(|(g, f)| (g.get(), f.get())).collect()),
    }
}

/// Gravity of the scene in its surface frame (x, y along the surface, z out of it).
pub fn surface_gravity(scene: &schema::Scene) -> Vector3<f64> {
    let (gx, gy, gz) = &scene.world.gravity;
    let g = Vector3::new(gx.get(), gy.get(), gz.get());
    let n = surface_normal(scene);
    let (e1, e2) = surface_axes(n);
    Vector3::new(g.dot(&e1), g.dot(&e2), g.dot(&n))
}

/// The surface's outward unit normal (validated non-zero). A cylinder's (axis along world z)
/// at the origin of its unrolled coordinates: world x, so the unrolled x runs around the hull
/// along world y there and the unrolled y up its axis (`surface_axes(x)` = (y, z)).
pub fn surface_normal(scene: &schema::Scene) -> Vector3<f64> {
    match &scene.world.surface {
        schema::Surface::Plane { normal } => Vector3::new(normal.0.get(), normal.1.get(), normal.2.get()).normalize(),
        schema::Surface::Cylinder { .. } => Vector3::x(),
    }
}

/// Spawns the whole robot of a validated scene: body, six wheels, three lift legs, six
/// magnets, five arm joints and the sensors. Returns the robot's root entity.
pub fn spawn_robot(world: &mut World, scene: &schema::Scene, dt: f64) -> Entity {
    let r = &scene.robot;
    let (gx, gy, gz) = &scene.world.gravity;
    world.insert_resource(ferroclimb_core::arm::Gravity([gx.get(), gy.get(), gz.get()]));
    let pairs: Vec<&schema::WheelPairSpec> = r.wheel_pairs.iter().filter_map(inline).collect();
    // Validation guarantees a driven pair; the fallback only keeps this total.
    let drive = pairs.iter().find(|w| w.driven).map_or(
        DiffDrive {
            wheel_radius: 1.0,
            half_track: 1.0,
        },
        |w| DiffDrive {
            wheel_radius: w.radius.get(),
            half_track: w.track.get() / 2.0,
        },
    );
    let b = &r.body;
    let root = world
        .spawn((
            Robot,
            Body {
                mass: b.mass.get(),
                size: [b.size.0.get(), b.size.1.get(), b.size.2.get()],
                centroid_offset: b.centroid_offset.get(),
                payload: b.payload.get(),
                belly: b.belly.get(),
            },
            DriveGeometry(drive),
            InitialPose(pose(&r.initial_pose)),
        ))
        .id();
    if let Some(geometry) = arm_geometry(scene) {
        world
            .entity_mut(root)
            .insert((ferroclimb_core::arm::ArmKinematics(geometry), arm_mount(scene)));
    }
    for w in &pairs {
        for (side, sign) in [(Side::Left, 1.0), (Side::Right, -1.0)] {
            let wheel = Wheel {
                pair: wheel_pair(w.pair),
                side,
                radius: w.radius.get(),
                axle_x: w.axle_x.get(),
                lateral_y: sign * w.track.get() / 2.0,
                driven: w.driven,
            };
            let mut e = world.spawn((wheel, WheelSpeed(0.0), WheelContact::UNKNOWN));
            if w.driven {
                e.insert(WheelSpeedCommand(0.0));
            }
            world.spawn((
                Magnet {
                    pair: wheel_pair(w.pair),
                    side,
                    pull: pull_curve(&w.magnet.pull),
                    rest_gap: w.magnet.rest_gap.get(),
                    switchable: w.magnet.switchable,
                },
                MagnetGap(w.magnet.rest_gap.get()),
                MagnetPull(0.0),
                MagnetCommand::default(),
            ));
        }
    }
    for leg in r.lift_legs.iter().filter_map(inline) {
        world.spawn((
            LiftLeg {
                pair: wheel_pair(leg.pair),
                stroke: leg.stroke.get(),
                speed: leg.speed.get(),
            },
            LiftLegTarget(0.0),
            LiftLegExtension(0.0),
        ));
    }
    for (i, j) in r.arm.joints.iter().enumerate() {
        world.spawn((
            ArmJoint {
                index: i as u8 + 1,
                kind: match j.kind {
                    JointKindName::Rotary => JointKind::Rotary,
                    JointKindName::Pitch => JointKind::Pitch,
                },
                limits: [j.limits.0.get(), j.limits.1.get()],
                link_length: j.link_length.get(),
                link_mass: j.link_mass.get(),
            },
            JointState {
                q: j.initial.get(),
                dq: 0.0,
            },
            ArmJointCommand::Hold(j.initial.get()),
        ));
    }
    for s in &r.sensors {
        let (kind, noise_std) = match s {
            SensorSpec::Pose { noise_std, .. } => (SensorKind::Pose, noise_std.get()),
            SensorSpec::Encoders { .. } => (SensorKind::Encoders, 0.0),
            SensorSpec::Imu { noise_std, .. } => (SensorKind::Imu, noise_std.get()),
            SensorSpec::Lidar { noise_std, .. } => (SensorKind::Lidar, noise_std.get()),
            SensorSpec::SeamCamera { noise_std, .. } => (SensorKind::SeamCamera, noise_std.get()),
        };
        let sensor = Sensor {
            kind,
            rate_hz: sensor_rate(s),
            noise_std,
            divider: sensor_divider(sensor_rate(s), dt),
        };
        let mut e = world.spawn(sensor);
        if kind == SensorKind::Pose {
            e.insert(PoseMeasurement(pose(&r.initial_pose)));
        }
        if let SensorSpec::Lidar { range, .. } = s {
            e.insert((LidarRange(None), LidarMaxRange(range.get())));
        }
        if kind == SensorKind::Imu {
            e.insert(ImuMeasurement::default());
        }
        if let Some(camera) = seam_camera(s, dt) {
            e.insert((
                camera,
                ferroclimb_core::weld::CameraImage::default(),
                ferroclimb_core::weld::SeamMeasurement::default(),
            ));
        }
    }
    root
}

/// The seam camera of a `SeamCamera` sensor entry at control period `dt`.
pub fn seam_camera(s: &SensorSpec, dt: f64) -> Option<ferroclimb_core::weld::SeamCamera> {
    let SensorSpec::SeamCamera {
        rate_hz,
        latency_ms,
        width,
        height,
        focal_px,
        baseline,
        range,
        lead,
        rise,
        blur_px,
        noise_std,
        speckle_px,
        spatter,
    } = s
    else {
        return None;
    };
    Some(ferroclimb_core::weld::SeamCamera {
        optics: ferroclimb_vision::Optics {
            width: *width,
            height: *height,
            focal_px: focal_px.get(),
            baseline: baseline.get(),
            nominal_range: range.get(),
        },
        exposure: ferroclimb_vision::Exposure {
            blur_px: blur_px.get(),
            noise_std: noise_std.get(),
            speckle_px: speckle_px.get(),
            spatter: spatter.get(),
            ..ferroclimb_vision::Exposure::default()
        },
        lead: lead.get(),
        rise: rise.get(),
        divider: sensor_divider(rate_hz.get(), dt),
        latency: (latency_ms.get() / 1e3 / dt).round() as u32,
    })
}

/// The world's seams as they really are (the fit-up's wander included), by name.
pub fn seams(scene: &schema::Scene) -> Vec<(String, ferroclimb_model::seam::Seam)> {
    scene
        .world
        .seams
        .iter()
        .filter_map(|s| Some((s.name.clone(), seam(s, true)?)))
        .collect()
}

/// A seam of the scene: as drawn (`real` false), or with its fit-up's wander.
pub fn seam(spec: &schema::SeamSpec, real: bool) -> Option<ferroclimb_model::seam::Seam> {
    use ferroclimb_model::seam::{FitUp, Groove, Seam};
    let points = spec
        .points
        .iter()
        .map(|(x, y)| nalgebra::Vector2::new(x.get(), y.get()))
        .collect();
    let groove = Groove {
        width: spec.groove.width.get(),
        depth: spec.groove.depth.get(),
        gap: spec.groove.gap.get(),
    };
    let fit_up = match (&spec.fit_up, real) {
        (Some(f), true) => {
            FitUp::new(f.amplitude.get(), f.wavelength.get(), f.seed).with_skew(f.skew_deg.get().to_radians())
        }
        _ => FitUp::none(),
    };
    Seam::rounded(points, spec.radii.iter().map(|r| r.get()).collect(), groove, fit_up).ok()
}

/// The steel's shape in the surface frame the poses and seams are in.
pub fn surface_shape(scene: &schema::Scene) -> ferroclimb_model::surface::Shape {
    match &scene.world.surface {
        schema::Surface::Plane { .. } => ferroclimb_model::surface::Shape::Plane,
        schema::Surface::Cylinder { radius } => ferroclimb_model::surface::Shape::Cylinder { radius: radius.get() },
    }
}

/// Ticks between samples of a sensor of `rate_hz` at period `dt` (validated to be whole).
fn sensor_divider(rate_hz: f64, dt: f64) -> u32 {
    (1.0 / (rate_hz * dt)).round().max(1.0) as u32
}

/// Spawns a platform controller with its reference and initial estimate d̂(0).
pub fn spawn_platform_controller(
    world: &mut World,
    scene: &schema::Scene,
    spec: &schema::PlatformController,
) -> Entity {
    spawn_platform_controller_on(world, scene, spec, reference(&spec.reference))
}

/// Spawns a platform controller on a path of its owner's (a weld's, along its seam).
pub fn spawn_platform_controller_on(
    world: &mut World,
    scene: &schema::Scene,
    spec: &schema::PlatformController,
    path: ReferenceTrajectory,
) -> Entity {
    world
        .spawn((
            PlatformController {
                name: spec.name.clone(),
                gains: platform_gains(scene, spec),
            },
            PlatformReference(path),
            CentroidEstimate(spec.d_hat0.get()),
            PlatformCommand::default(),
            PlatformTelemetry::default(),
        ))
        .id()
}

fn inline<T>(p: &Part<T>) -> Option<&T> {
    match p {
        Part::Inline(t) => Some(t),
        Part::Include { .. } => None,
    }
}

/// The true arm plant of joints 2 and 3: their link masses and lengths and |g| of the world.
pub fn arm_plant(scene: &schema::Scene) -> Option<ferroclimb_model::arm::TwoLinkArm> {
    let j = &scene.robot.arm.joints;
    let (j2, j3) = (j.get(1)?, j.get(2)?);
    let (gx, gy, gz) = &scene.world.gravity;
    let g = (gx.get().powi(2) + gy.get().powi(2) + gz.get().powi(2)).sqrt();
    Some(ferroclimb_model::arm::TwoLinkArm {
        m2: j2.link_mass.get(),
        m3: j3.link_mass.get(),
        a2: j2.link_length.get(),
        a3: j3.link_length.get(),
        g,
    })
}

/// The joint reference of an arm controller entry.
pub fn joint_reference(spec: &schema::JointReference) -> ferroclimb_model::arm::JointSinusoid {
    use ferroclimb_model::arm::{JointSinusoid, Joints2};
    match spec {
        schema::JointReference::Paper => JointSinusoid::paper(),
        // A weld writes the arm's set-points (`spawn_arm_controller` gives it a
        // `ArmReference::Setpoint`); as a sinusoid it stands still.
        schema::JointReference::Torch => JointSinusoid {
            offset: Joints2::zeros(),
            cos: Joints2::zeros(),
            sin: Joints2::zeros(),
            omega: 0.0,
        },
        schema::JointReference::Sinusoid {
            offset,
            cos,
            sin,
            omega,
        } => JointSinusoid {
            offset: Joints2::new(offset.0.get(), offset.1.get()),
            cos: Joints2::new(cos.0.get(), cos.1.get()),
            sin: Joints2::new(sin.0.get(), sin.1.get()),
            omega: omega.get(),
        },
    }
}

/// The gains of an arm controller entry with the nominal model at `mass_scale` × the true one.
pub fn arm_gains(
    scene: &schema::Scene,
    spec: &schema::ArmController,
    mass_scale: f64,
) -> Option<ferroclimb_control::arm_smc::ArmGains> {
    Some(ferroclimb_control::arm_smc::ArmGains {
        lambda: ferroclimb_model::arm::Joints2::new(spec.lambda.0.get(), spec.lambda.1.get()),
        beta: spec.beta.get(),
        eta: spec.eta.get(),
        nominal: arm_plant(scene)?.with_mass_scale(mass_scale),
        torque_limit: spec.torque_limit.get(),
    })
}

/// Builds the CNN of a compensator entry, loading its initial weights.
pub fn cnn(spec: &schema::CnnSpec) -> Result<ferroclimb_control::cnn::CnnCompensator, crate::SceneError> {
    use ferroclimb_control::cnn::{CnnCompensator, CnnLearning, CnnWeights, LearnedLayers, UpdateScale};
    let shape = crate::weights::cnn_shape(&spec.shape);
    let weights = match &spec.init {
        schema::WeightsInit::File(path) => crate::weights::load_weights(std::path::Path::new(path), &shape)?,
        schema::WeightsInit::Uniform(seed) => CnnWeights::uniform(&shape, *seed),
    };
    let learning = CnnLearning {
        rate_weights: spec.rate_weights.get(),
        rate_biases: spec.rate_biases.get(),
        scale: match spec.update {
            schema::UpdateName::PerTime => UpdateScale::PerTime,
            schema::UpdateName::PerSample => UpdateScale::PerSample,
        },
        layers: match spec.layers {
            schema::LayersName::All => LearnedLayers::All,
            schema::LayersName::OutputOnly => LearnedLayers::OutputOnly,
        },
        batch_norm: spec.batch_norm.map(|e| e.get()),
        output_limit: spec.output_limit.get(),
    };
    CnnCompensator::new(shape, learning, weights)
        .map_err(|e| crate::SceneError::at("<cnn>", None, format!("the CNN cannot be built: {e}")))
}

/// Spawns an arm controller with its nominal model at `mass_scale`, and the world's gravity.
pub fn spawn_arm_controller(
    world: &mut World,
    scene: &schema::Scene,
    spec: &schema::ArmController,
    name: &str,
    mass_scale: f64,
) -> Result<Entity, crate::SceneError> {
    use ferroclimb_core::arm::{ArmCompensator, ArmController, ArmReference, ArmTelemetry};
    let gains = arm_gains(scene, spec, mass_scale)
        .ok_or_else(|| crate::SceneError::at("<scene>", None, "the arm has no joints 2 and 3"))?;
    let compensator = match &spec.compensator {
        schema::Compensator::None => None,
        schema::Compensator::Cnn(c) => Some(cnn(c)?),
    };
    Ok(world
        .spawn((
            ArmController {
                name: name.to_string(),
                gains,
                joints: [2, 3],
            },
            match spec.reference {
                // A weld writes the set-points; until it does, the arm holds.
                schema::JointReference::Torch => ArmReference::Setpoint(None),
                _ => ArmReference::Sinusoid(joint_reference(&spec.reference)),
            },
            ArmCompensator(compensator),
            ArmTelemetry::default(),
        ))
        .id())
}

/// Where the arm's base stands: the scene's mount, or the chassis's top face at its centre.
pub fn arm_mount(scene: &schema::Scene) -> ferroclimb_core::arm::ArmMount {
    match &scene.robot.arm.mount {
        Some(m) => ferroclimb_core::arm::ArmMount {
            position: [m.position.0.get(), m.position.1.get(), m.position.2.get()],
            yaw: m.yaw.get(),
        },
        None => ferroclimb_core::arm::ArmMount {
            position: [0.0, 0.0, scene.robot.body.size.2.get() / 2.0],
            yaw: 0.0,
        },
    }
}

/// The 5-DOF arm's kinematic geometry from the scene: joint 1's link is the base height, links
/// 2 and 3 are a2 and a3, links 4 and 5 (on the torch axis) make the tool length.
pub fn arm_geometry(scene: &schema::Scene) -> Option<ferroclimb_model::arm5::ArmGeometry> {
    let j = &scene.robot.arm.joints;
    if j.len() != 5 {
        return None;
    }
    let len = |i: usize| j[i].link_length.get();
    Some(ferroclimb_model::arm5::ArmGeometry {
        base_height: len(0),
        a2: len(1),
        a3: len(2),
        tool: len(3) + len(4),
        limits: std::array::from_fn(|i| (j[i].limits.0.get(), j[i].limits.1.get())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The camera's speckle and spatter reach its exposure; absent, there are none.
    #[test]
    fn a_seam_camera_takes_its_speckle_and_spatter_from_the_scene() {
        let spec: schema::SensorSpec =
            ron::from_str("SeamCamera(rate_hz: 25.0, speckle_px: 0.3, spatter: 30.0)").unwrap();
        let camera = seam_camera(&spec, 0.001).unwrap();
        assert_eq!((camera.exposure.speckle_px, camera.exposure.spatter), (0.3, 30.0));
        assert_eq!(camera.divider, 40);
        let plain: schema::SensorSpec = ron::from_str("SeamCamera(rate_hz: 25.0)").unwrap();
        let camera = seam_camera(&plain, 0.001).unwrap();
        assert_eq!((camera.exposure.speckle_px, camera.exposure.spatter), (0.0, 0.0));
        assert!(ron::from_str::<schema::SensorSpec>("SeamCamera(rate_hz: 25.0, spatter: -1.0)").is_err());
    }
}
