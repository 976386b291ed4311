//! The rapier backend's world and robot from a scene.

use ferroclimb_model::adhesion::surface_axes;
use ferroclimb_scene::{
    Scene,
    schema::{Backend, JointKindName, LegModel, Obstacle, Part, Surface},
    spawn,
};
use ferroclimb_sim_rapier::{
    RapierBackendPlugin,
    arm::{ArmLink, ArmSpec},
    physics::{Bar, LegJoints, PairSpec, PhysicsSettings, RobotSpec, Steel, WorldSpec},
};
use nalgebra::Vector3;

/// Gravity of the scene in its surface frame (x, y along the surface, z out of it).
pub fn surface_gravity(scene: &Scene) -> Vector3<f64> {
    let (gx, gy, gz) = &scene.world.gravity;
    let g = Vector3::new(gx.get(), gy.get(), gz.get());
    let n = surface_normal(scene);
    let (e1, e2) = surface_axes(n);
    Vector3::new(g.dot(&e1), g.dot(&e2), g.dot(&n))
}

/// The surface's outward unit normal (validated non-zero). A cylinder's (axis along world z)
/// at the origin of its unrolled coordinates: world x, so the unrolled x runs around the hull
/// along world y there and the unrolled y up its axis (`surface_axes(x)` = (y, z)).
pub fn surface_normal(scene: &Scene) -> Vector3<f64> {
    match &scene.world.surface {
        Surface::Plane { normal } => Vector3::new(normal.0.get(), normal.1.get(), normal.2.get()).normalize(),
        Surface::Cylinder { .. } => Vector3::x(),
    }
}

/// The rapier backend for `scene`, or `None` if its backend is not `Rapier`; with `arm`, the
/// arm is simulated as multibody links (for an arm controller's run), else it stays rigid on
/// the chassis as its held joints keep it.
pub fn rapier_plugin(scene: &Scene, arm: bool) -> Option<RapierBackendPlugin> {
    let Backend::Rapier {
        substeps,
        solver_iterations,
        wheel_gain,
        wheel_torque,
        legs,
        leg_motor,
        lidar_height,
    } = &scene.backend
    else {
        return None;
    };
    let r = &scene.robot;
    let leg = |pair| {
        r.lift_legs.iter().find_map(|l| match l {
            Part::Inline(l) if spawn::wheel_pair(l.pair) == pair => Some((l.stroke.get(), l.speed.get())),
            _ => None,
        })
    };
    let mut pairs = Vec::new();
    for w in r.wheel_pairs.iter().filter_map(|p| match p {
        Part::Inline(w) => Some(w),
        Part::Include { .. } => None,
    }) {
        let (stroke, leg_speed) = leg(spawn::wheel_pair(w.pair)).unwrap_or((0.0, 0.0));
        pairs.push((
            spawn::wheel_pair(w.pair),
            PairSpec {
                axle_x: w.axle_x.get(),
                track: w.track.get(),
                radius: w.radius.get(),
                driven: w.driven,
                pull: spawn::pull_curve(&w.magnet.pull),
                rest_gap: w.magnet.rest_gap.get(),
                switchable: w.magnet.switchable,
                stroke,
                leg_speed,
            },
        ));
    }
    // Validation guarantees Front, Middle and Rear once each.
    pairs.sort_by_key(|(p, _)| *p);
    let pairs: [PairSpec; 3] = pairs.into_iter().map(|(_, p)| p).collect::<Vec<_>>().try_into().ok()?;
    let g = surface_gravity(scene);
    let b = &r.body;
    let world = WorldSpec {
        steel: match &scene.world.surface {
            Surface::Plane { .. } => Steel::Plane,
            Surface::Cylinder { radius } => Steel::Cylinder { radius: radius.get() },
        },
        gravity: [g.x, g.y, g.z],
        friction: scene.world.friction.get(),
        bars: scene
            .world
            .obstacles
            .iter()
            .map(|o| match o {
                Obstacle::Bar { centre, size, height } => Bar {
                    centre: [centre.0.get(), centre.1.get()],
                    size: [size.0.get(), size.1.get()],
                    height: height.get(),
                },
            })
            .collect(),
    };
    let robot = RobotSpec {
        mass: b.mass.get(),
        payload: b.payload.get(),
        size: [b.size.0.get(), b.size.1.get(), b.size.2.get()],
        centroid_offset: b.centroid_offset.get(),
        belly: b.belly.get(),
        pairs,
        initial: spawn::pose(&r.initial_pose),
        lidar_height: lidar_height.get(),
        arm: if arm { arm_spec(scene) } else { None },
    };
    let settings = PhysicsSettings {
        substeps: *substeps,
        solver_iterations: *solver_iterations as usize,
        wheel_gain: wheel_gain.get(),
        wheel_torque: wheel_torque.get(),
        leg_motor: [leg_motor.0.get(), leg_motor.1.get(), leg_motor.2.get()],
        legs: match legs {
            LegModel::Anchored => LegJoints::Anchored,
            LegModel::Multibody => LegJoints::Multibody,
        },
    };
    Some(RapierBackendPlugin {
        world,
        robot,
        settings,
        seed: scene.run.seed,
        dt: scene.run.dt.get(),
    })
}

/// The scene's arm on the chassis's top face, at its centre (validation guarantees five joints:
/// rotary, pitch, pitch, pitch, rotary).
fn arm_spec(scene: &Scene) -> Option<ArmSpec> {
    let joints = &scene.robot.arm.joints;
    let links: [ArmLink; 5] = joints
        .iter()
        .map(|j| ArmLink {
            pitch: j.kind == JointKindName::Pitch,
            limits: [j.limits.0.get(), j.limits.1.get()],
            initial: j.initial.get(),
            length: j.link_length.get(),
            mass: j.link_mass.get(),
        })
        .collect::<Vec<_>>()
        .try_into()
        .ok()?;
    Some(ArmSpec {
        base: [0.0, 0.0, scene.robot.body.size.2.get() / 2.0],
        links,
    })
}
