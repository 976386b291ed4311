//! The robot on a steel surface in rapier3d, without the ECS: build it, step it, read it.
//!
//! Frame: the *surface frame*. The steel plane is z = 0 with its outward normal +z; x and y
//! are the surface axes the pose (x, y, θ) is measured in (`ferroclimb_model::adhesion::
//! surface_axes`); gravity is expressed in this frame, so a vertical wall, a floor and an
//! overhead surface differ only in the gravity vector.
//!
//! Joints as measured to hold a robot on a wall in rapier 0.36 (`docs/physics.md`): the wheel
//! axles are impulse revolute joints with velocity motors (multibody wheels block skid-steer
//! turning). The lift legs are either ideal position servos that move the axles' anchors on
//! the chassis ([`LegJoints::Anchored`], the default) or leg bodies on multibody prismatic
//! joints with position motors ([`LegJoints::Multibody`], three times the step time). A
//! magnet's pull depends on its air gap, which a ray cast from its face measures against the
//! environment (so a lifted magnet over a weld seam sees the seam).
//!
//! `steel` is the surface (plane or hull) and standing on it, `legs` the chassis and its wheel
//! pairs, `magnets` the gaps and pulls; the arm is `crate::arm`, the plain-data specs
//! `crate::spec`.

use ferroclimb_model::{Pose, magnet::PullCurve};
use rapier3d::prelude::*;

mod grip;
mod legs;
mod magnets;
mod steel;

use legs::{Lift, PairBodies};

use crate::{
    arm::{ArmBodies, JointDrive},
    articulated::ArticulatedArm,
    spec::*,
};

/// The simulated arm, as `PhysicsSettings::arm` says.
enum Arm {
    Multibody(ArmBodies),
    // Boxed: its state (links, joints, filtered accelerations) is 14 times the handles'.
    Articulated(Box<ArticulatedArm>),
}

/// A lift leg with its servo and magnets, and a wheel, kg (part of the robot's mass). Lighter
/// parts (1 kg and 0.5 kg were tried) make rapier's solver diverge when a pair lands and its
/// magnets pull 800 N each: rapier's solver copes badly with large mass ratios across a joint.
pub const LEG_MASS: f32 = 5.0;
/// A wheel, kg.
pub const WHEEL_MASS: f32 = 1.5;
/// Half a wheel's width, m.
pub const WHEEL_HALF_WIDTH: f32 = 0.02;
/// Rays from magnets and the lidar see only the environment.
const ROBOT: Group = Group::GROUP_1;
const ENVIRONMENT: Group = Group::GROUP_2;

/// What the physics measured at the end of the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Readings {
    /// Magnet air gaps (front-left, front-right, middle-left, …), m.
    pub gaps: [f64; 6],
    /// Magnet pulls, N.
    pub pulls: [f64; 6],
    /// The share of its friction each wheel used over the last tick (`grip`; NaN off the
    /// steel).
    pub grip: [f64; 6],
    /// Each wheel's normal contact force over the last tick, N.
    pub load: [f64; 6],
}

/// The rapier sets a robot is built into.
#[derive(Default)]
struct Sets {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
}

/// The robot on its surface.
pub struct Physics {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    gravity: Vector,
    /// Wheel–steel friction, the colliders' μ.
    friction: f64,
    steel: Steel,
    settings: PhysicsSettings,
    chassis: RigidBodyHandle,
    pairs: Vec<PairBodies>,
    pulls: Vec<PullCurve>,
    rest_gaps: [f64; 6],
    switchable: [bool; 3],
    /// The magnets' switch commands (FL, FR, ML, …).
    engaged: [bool; 6],
    leg_speed: [f64; 3],
    stroke: [f64; 3],
    lidar: Vector,
    readings: Readings,
    arm: Option<Arm>,
    /// Physics steps taken.
    steps: u64,
}

fn v(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as f32, y as f32, z as f32)
}

impl Physics {
    /// Builds the world with the robot at rest on the surface, legs down, at `dt` per tick.
    pub fn new(world: &WorldSpec, robot: &RobotSpec, settings: PhysicsSettings, dt: f64) -> Self {
        let mut sets = Sets::default();
        let env = InteractionGroups::new(ENVIRONMENT, ROBOT, InteractionTestMode::And);
        let own = InteractionGroups::new(ROBOT, ENVIRONMENT, InteractionTestMode::And);
        let mu = world.friction as f32;
        steel::insert(&mut sets, world, env, mu);
        // On a hull the legs start where they put every pair on the steel.
        let set = world.steel.initial_legs(robot);
        let (chassis, centre_z) = legs::insert_chassis(&mut sets, world, robot, settings, set, own);
        let mount = legs::Mount {
            chassis,
            chassis_pose: *sets.bodies[chassis].position(),
            centre_z,
            own,
            mu,
            steel: world.steel,
        };
        let mut pairs = Vec::new();
        let (mut pulls, mut rest_gaps) = (Vec::new(), [0.0; 6]);
        for (i, spec) in robot.pairs.iter().enumerate() {
            pairs.push(legs::insert_pair(&mut sets, &mount, settings, spec, set[i]));
            for s in 0..2 {
                pulls.push(spec.pull.clone());
                rest_gaps[2 * i + s] = spec.rest_gap;
            }
        }
        let Sets {
            mut bodies,
            colliders,
            impulse_joints,
            mut multibody_joints,
        } = sets;
        let arm = robot.arm.map(|spec| match settings.arm {
            ArmJoints::Multibody => Arm::Multibody(ArmBodies::new(&spec, chassis, &mut bodies, &mut multibody_joints)),
            ArmJoints::Articulated => Arm::Articulated(Box::new(ArticulatedArm::new(&spec, chassis, &mut bodies))),
        });
        let params = IntegrationParameters {
            dt: (dt / f64::from(settings.substeps.max(1))) as f32,
            num_solver_iterations: settings.solver_iterations,
            friction_model: FrictionModel::Coulomb,
            ..IntegrationParameters::default()
        };
        let mut physics = Self {
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            pipeline: PhysicsPipeline::new(),
            params,
            gravity: v(world.gravity[0], world.gravity[1], world.gravity[2]),
            friction: f64::from(mu),
            steel: world.steel,
            settings,
            chassis,
            pairs,
            pulls,
            rest_gaps,
            switchable: robot.pairs.each_ref().map(|p| p.switchable),
            engaged: [true; 6],
            leg_speed: robot.pairs.each_ref().map(|p| p.leg_speed),
            stroke: robot.pairs.each_ref().map(|p| p.stroke),
            lidar: v(robot.size[0] / 2.0, 0.0, robot.lidar_height - centre_z),
            readings: Readings {
                grip: [f64::NAN; 6],
                ..Readings::default()
            },
            arm,
            steps: 0,
        };
        physics.settle_queries();
        physics.measure_gaps();
        physics
    }

    /// A step of zero length: builds the broad phase, so scene queries see the world before
    /// the first real step.
    fn settle_queries(&mut self) {
        let dt = self.params.dt;
        self.params.dt = 0.0;
        self.pipeline_step();
        self.params.dt = dt;
    }

    fn pipeline_step(&mut self) {
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// One control tick: wheel speed targets (rad/s; `None` for passive wheels), leg
    /// extension targets (m, rate-limited by the leg speed), then `substeps` physics steps with
    /// the magnets' pull applied at their faces.
    pub fn step(&mut self, wheel_speed: [Option<f64>; 6], leg_target: [f64; 3], dt: f64) {
        let [k, c, _] = self.settings.leg_motor;
        for (i, pair) in self.pairs.iter_mut().enumerate() {
            let goal = leg_target[i].clamp(0.0, self.stroke[i]);
            let max = self.leg_speed[i] * dt;
            let moved = (goal - pair.target).clamp(-max, max);
            pair.target += moved;
            match pair.lift {
                Lift::Multibody(h) => {
                    if let Some(link) = self
                        .multibody_joints
                        .get_mut(h)
                        .and_then(|(mb, link)| mb.link_mut(link))
                    {
                        link.joint
                            .data
                            .set_motor_position(JointAxis::LinX, pair.target as f32, k as f32, c as f32);
                    }
                }
                Lift::Anchored => {
                    // The wheels go with their anchor: moving the anchor alone leaves a joint
                    // error for the solver's position pass to correct every step, and those
                    // impulses pump the other wheels' contacts until they slip (4.5 mm down
                    // the wall per 95 mm lift, measured; 0.5 mm with the wheels moved too).
                    let up = self.bodies[self.chassis].rotation() * Vector::Z * moved as f32;
                    for wheel in &pair.wheels {
                        let body = &mut self.bodies[*wheel];
                        let t = body.translation();
                        body.set_translation(t + up, true);
                    }
                    let z = pair.rest.z + pair.target as f32;
                    for axle in &pair.axles {
                        if let Some(joint) = self.impulse_joints.get_mut(*axle, true) {
                            let at = joint.data.local_anchor1();
                            joint.data.set_local_anchor1(Vector::new(at.x, at.y, z));
                        }
                    }
                }
            }
            for (s, axle) in pair.axles.iter().enumerate() {
                if let (Some(speed), Some(joint)) = (wheel_speed[2 * i + s], self.impulse_joints.get_mut(*axle, true)) {
                    joint
                        .data
                        .set_motor_velocity(JointAxis::AngX, speed as f32, self.settings.wheel_gain as f32);
                }
            }
        }
        let mut impulses = [grip::Impulses::default(); 6];
        for _ in 0..self.settings.substeps.max(1) {
            self.apply_magnets();
            if let Some(Arm::Articulated(arm)) = &mut self.arm {
                arm.step(self.chassis, &mut self.bodies, self.gravity, f64::from(self.params.dt));
            }
            self.steps += 1;
            self.pipeline_step();
            self.measure_gaps();
            self.add_wheel_impulses(&mut impulses);
        }
        (self.readings.grip, self.readings.load) = self.contacts_of(&impulses, dt);
    }

    /// What drives the arm's joints from the next step on (nothing without a simulated arm).
    pub fn drive_arm(&mut self, drives: [JointDrive; 5]) {
        match &mut self.arm {
            Some(Arm::Multibody(arm)) => arm.drive(drives, &mut self.multibody_joints),
            Some(Arm::Articulated(arm)) => arm.drive(drives),
            None => {}
        }
    }

    /// The arm's joints (q, q̇), rad and rad/s, if it is simulated.
    pub fn arm_joints(&self) -> Option<[(f64, f64); 5]> {
        self.arm.as_ref().map(|a| match a {
            Arm::Multibody(a) => a.joints(&self.multibody_joints),
            Arm::Articulated(a) => a.joints(),
        })
    }

    /// The torch tip's pose in the world (the surface frame), if the arm is simulated: its
    /// position and its orientation, z along the torch axis.
    pub fn torch(&self) -> Option<Pose3> {
        self.arm.as_ref().map(|a| match a {
            Arm::Multibody(a) => a.torch(&self.bodies),
            Arm::Articulated(a) => a.torch(&self.bodies[self.chassis]),
        })
    }

    /// The chassis's pose in the world (its geometric centre and axes).
    pub fn chassis_pose(&self) -> Pose3 {
        *self.bodies[self.chassis].position()
    }

    /// The geometric centre's pose on the surface: (x, y, heading of the body's forward axis),
    /// unrolled on a hull.
    pub fn pose(&self) -> Pose {
        let b = &self.bodies[self.chassis];
        self.steel.pose(b.translation(), b.rotation() * Vector::X)
    }

    /// The chassis's angular velocity and linear velocity (of its origin) in its own frame,
    /// rad/s and m/s.
    pub fn body_rates(&self) -> ([f64; 3], [f64; 3]) {
        let b = &self.bodies[self.chassis];
        let inv = b.rotation().inverse();
        let w = inv * b.angvel();
        let v = inv * b.velocity_at_point(b.translation());
        let f = |x: Vector| [f64::from(x.x), f64::from(x.y), f64::from(x.z)];
        (f(w), f(v))
    }

    /// Gravity in the chassis frame, m/s².
    pub fn gravity_in_body(&self) -> [f64; 3] {
        let g = self.bodies[self.chassis].rotation().inverse() * self.gravity;
        [f64::from(g.x), f64::from(g.y), f64::from(g.z)]
    }

    /// Height of the chassis centre above the surface, m.
    pub fn chassis_height(&self) -> f64 {
        let t = self.bodies[self.chassis].translation();
        match self.steel {
            Steel::Plane => f64::from(t.z),
            Steel::Cylinder { radius } => f64::from(t.x).hypot(f64::from(t.z) + radius) - radius,
        }
    }

    /// Wheel speeds relative to their legs, rad/s.
    pub fn wheel_speeds(&self) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (i, pair) in self.pairs.iter().enumerate() {
            let leg = &self.bodies[pair.leg];
            let axis = leg.rotation() * Vector::Y;
            for (s, wheel) in pair.wheels.iter().enumerate() {
                let rel = self.bodies[*wheel].angvel() - leg.angvel();
                out[2 * i + s] = f64::from(rel.dot(axis));
            }
        }
        out
    }

    /// Leg extensions: each leg's height over its rest position in the chassis frame, m.
    pub fn leg_extensions(&self) -> [f64; 3] {
        let chassis = self.bodies[self.chassis].position();
        let mut out = [0.0; 3];
        for (i, pair) in self.pairs.iter().enumerate() {
            // The axle's height: the leg's, wherever the leg is a body of its own or not.
            let axle = |w: &RigidBodyHandle| chassis.inverse_transform_point(self.bodies[*w].translation()).z;
            let z = (axle(&pair.wheels[0]) + axle(&pair.wheels[1])) / 2.0;
            out[i] = f64::from(z - pair.rest.z);
        }
        out
    }

    /// Gaps and pulls of the magnets.
    pub fn readings(&self) -> Readings {
        self.readings
    }

    /// Range from the lidar, looking along the body's forward axis, to the first obstacle
    /// within `range`, m.
    pub fn lidar_range(&self, range: f64) -> Option<f64> {
        let query = environment(&self.broad_phase, &self.narrow_phase, &self.bodies, &self.colliders);
        let chassis = self.bodies[self.chassis].position();
        let ray = Ray::new(chassis.transform_point(self.lidar), chassis.rotation * Vector::X);
        query.cast_ray(&ray, range as f32, true).map(|(_, toi)| f64::from(toi))
    }
}

/// Scene queries that see only the environment (the steel and the obstacles), never the robot.
fn environment<'a>(
    broad_phase: &'a BroadPhaseBvh,
    narrow_phase: &'a NarrowPhase,
    bodies: &'a RigidBodySet,
    colliders: &'a ColliderSet,
) -> QueryPipeline<'a> {
    let filter = QueryFilter::default().groups(InteractionGroups::new(
        Group::ALL,
        ENVIRONMENT,
        InteractionTestMode::And,
    ));
    broad_phase.as_query_pipeline(narrow_phase.query_dispatcher(), bodies, colliders, filter)
}

#[cfg(test)]
mod tests;
