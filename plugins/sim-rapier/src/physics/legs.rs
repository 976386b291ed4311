//! The chassis and its three wheel pairs: each pair's lift leg (an anchored servo or a
//! multibody leg body), its two wheels on impulse revolute axles and its two magnet faces.

use rapier3d::prelude::*;

use super::{LEG_MASS, Sets, WHEEL_MASS, steel::wheel_shape, steel::world_g, v};
use crate::spec::{LegJoints, PairSpec, PhysicsSettings, RobotSpec, Steel, WorldSpec};

/// One wheel pair in the world.
pub(super) struct PairBodies {
    pub(super) leg: RigidBodyHandle,
    pub(super) lift: Lift,
    pub(super) wheels: [RigidBodyHandle; 2],
    pub(super) axles: [ImpulseJointHandle; 2],
    /// Magnet faces in the leg's frame.
    pub(super) magnets: [Vector; 2],
    /// The leg's position in the chassis frame with the leg down.
    pub(super) rest: Vector,
    /// The commanded extension after the leg's rate limit, m.
    pub(super) target: f64,
}

impl PairBodies {
    /// Where the leg's servo has moved points fixed on an anchored leg, in the chassis frame
    /// (zero for a leg body, which carries its points itself).
    pub(super) fn servo_offset(&self) -> Vector {
        match self.lift {
            Lift::Anchored => Vector::new(0.0, 0.0, self.target as f32),
            _ => Vector::ZERO,
        }
    }
}

/// A lift leg's joint.
#[derive(Clone, Copy)]
pub(super) enum Lift {
    Multibody(MultibodyJointHandle),
    /// The leg is the axles' anchor on the chassis.
    Anchored,
}

/// Where the pairs are built: on the chassis standing `centre_z` above the steel at
/// `chassis_pose`, colliding as `own`, with friction `mu`.
pub(super) struct Mount {
    pub(super) chassis: RigidBodyHandle,
    pub(super) chassis_pose: Pose3,
    pub(super) centre_z: f64,
    pub(super) own: InteractionGroups,
    pub(super) mu: f32,
    pub(super) steel: Steel,
}

/// Inserts the chassis (its origin the geometric centre, the centroid d ahead) with the legs
/// raised by `set`; returns it and its centre's height above the steel.
pub(super) fn insert_chassis(
    sets: &mut Sets,
    world: &WorldSpec,
    robot: &RobotSpec,
    settings: PhysicsSettings,
    set: [f64; 3],
    own: InteractionGroups,
) -> (RigidBodyHandle, f64) {
    let [l, w, h] = robot.size;
    let centre_z = robot.belly + h / 2.0;
    // Anchored legs are part of the chassis body.
    let legs = if settings.legs == LegJoints::Anchored { 0.0 } else { 3.0 };
    let mass = robot.mass + robot.payload / world_g(world)
        - legs * f64::from(LEG_MASS)
        - 6.0 * f64::from(WHEEL_MASS)
        - robot.arm.map_or(0.0, |a| a.mass());
    let mass = mass.max(1.0);
    let inertia = v(
        mass / 12.0 * (w * w + h * h),
        mass / 12.0 * (l * l + h * h),
        mass / 12.0 * (l * l + w * w),
    );
    let chassis = sets.bodies.insert(
        RigidBodyBuilder::dynamic()
            .pose(world.steel.place(robot.initial, centre_z - world.steel.sag(robot, set)))
            .additional_mass_properties(MassProperties::new(
                v(robot.centroid_offset, 0.0, 0.0),
                mass as f32,
                inertia,
            ))
            .can_sleep(false),
    );
    sets.colliders.insert_with_parent(
        ColliderBuilder::cuboid((l / 2.0) as f32, (w / 2.0) as f32, (h / 2.0) as f32)
            .density(0.0)
            .collision_groups(own),
        chassis,
        &mut sets.bodies,
    );
    (chassis, centre_z)
}

/// Inserts one wheel pair on `mount`, its leg raised by `set`.
pub(super) fn insert_pair(
    sets: &mut Sets,
    mount: &Mount,
    settings: PhysicsSettings,
    spec: &PairSpec,
    set: f64,
) -> PairBodies {
    let [k, c, fmax] = settings.leg_motor;
    let r = spec.radius;
    // The leg carries the axle; with the leg down the wheels touch the surface.
    let rest = v(spec.axle_x, 0.0, r - mount.centre_z);
    let up = v(0.0, 0.0, set);
    let (leg, lift) = if settings.legs == LegJoints::Anchored {
        (mount.chassis, Lift::Anchored)
    } else {
        let leg = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(mount.chassis_pose * Pose3::from_translation(rest + up))
                .additional_mass_properties(MassProperties::new(Vector::ZERO, LEG_MASS, Vector::splat(0.05)))
                .can_sleep(false),
        );
        let lift = PrismaticJointBuilder::new(Vector::Z)
            .local_anchor1(rest)
            .local_anchor2(Vector::ZERO)
            .limits([-0.02, spec.stroke as f32 + 0.01])
            .motor_model(MotorModel::ForceBased)
            .motor_position(set as f32, k as f32, c as f32)
            .motor_max_force(fmax as f32)
            .contacts_enabled(false);
        let lift = sets
            .multibody_joints
            .insert(mount.chassis, leg, lift, true)
            .expect("a leg on the chassis closes no loop");
        // Its coordinate starts at zero; move it to where the leg was set.
        if let Some((mb, id)) = sets.multibody_joints.get_mut(lift)
            && let Some(at) = mb.link(id).map(|l| l.assembly_id())
        {
            let mut disp = vec![0.0; mb.ndofs()];
            disp[at] = set as f32;
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&sets.bodies, true);
            mb.update_rigid_bodies(&mut sets.bodies, false);
        }
        (leg, Lift::Multibody(lift))
    };
    // Points on the leg in the leg body's frame (the chassis's for anchored legs, whose
    // servo offset moves them).
    let on_leg = if leg == mount.chassis { rest } else { Vector::ZERO };
    let anchor_up = if leg == mount.chassis { up } else { Vector::ZERO };
    let mut wheels = [mount.chassis; 2];
    let mut axles = Vec::new();
    let mut magnets = [Vector::ZERO; 2];
    for (s, sign) in [1.0, -1.0].into_iter().enumerate() {
        let y = sign * spec.track / 2.0;
        let wheel = sets.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(mount.chassis_pose * Pose3::from_translation(rest + up + v(0.0, y, 0.0)))
                .can_sleep(false),
        );
        sets.colliders.insert_with_parent(
            wheel_shape(mount.steel, r as f32)
                .mass(WHEEL_MASS)
                .friction(mount.mu)
                .collision_groups(mount.own),
            wheel,
            &mut sets.bodies,
        );
        let mut axle = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor1(on_leg + anchor_up + v(0.0, y, 0.0))
            .local_anchor2(Vector::ZERO)
            .contacts_enabled(false);
        if spec.driven {
            axle = axle
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, settings.wheel_gain as f32)
                .motor_max_force(settings.wheel_torque as f32);
        }
        axles.push(sets.impulse_joints.insert(leg, wheel, axle, true));
        wheels[s] = wheel;
        // The magnet under the wheel's motor, its face `rest_gap` above the surface.
        magnets[s] = on_leg + v(0.0, y, spec.rest_gap - r);
    }
    PairBodies {
        leg,
        lift,
        wheels,
        axles: [axles[0], axles[1]],
        magnets,
        rest,
        target: set,
    }
}
