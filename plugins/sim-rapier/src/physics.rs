//! The robot on a steel surface in rapier3d, without the ECS: build it, step it, read it.
//!
//! Frame: the *surface frame*. The steel plane is z = 0 with its outward normal +z; x and y
//! are the surface axes the pose (x, y, θ) is measured in (`ferroclimb_model::adhesion::
//! surface_axes`); gravity is expressed in this frame, so a vertical wall, a floor and an
//! overhead surface differ only in the gravity vector.
//!
//! Joints as measured to hold a robot on a wall in rapier 0.36 (`docs/physics.md`): the wheel
//! axles are impulse revolute joints with velocity motors (multibody wheels block skid-steer
//! turning). The lift legs are either ideal position servos that move the axles' anchors on the chassis
//! ([`LegJoints::Anchored`], the default) or leg bodies on multibody prismatic joints with
//! position motors ([`LegJoints::Multibody`], three times the step time). A magnet's pull
//! depends on its air gap, which a ray cast from its face measures against the environment (so
//! a lifted magnet over a weld seam sees the seam).

use ferroclimb_model::{Pose, hull, magnet::PullCurve};
use rapier3d::prelude::*;

use crate::{
    arm::{ArmBodies, JointDrive},
    spec::*,
};

/// A lift leg with its servo and magnets, and a wheel, kg (part of the robot's mass). Lighter
/// parts (1 kg and 0.5 kg were tried) make rapier's solver diverge when a pair lands and its
/// magnets pull 800 N each: rapier's solver copes badly with large mass ratios across a joint.
const LEG_MASS: f32 = 5.0;
const WHEEL_MASS: f32 = 1.5;
const WHEEL_HALF_WIDTH: f32 = 0.02;
/// Seconds over which the magnets come on at the start.
const MAGNET_RAMP: f64 = 0.05;
/// Rays from magnets and the lidar see only the environment.
const ROBOT: Group = Group::GROUP_1;
const ENVIRONMENT: Group = Group::GROUP_2;

/// One wheel pair in the world.
struct PairBodies {
    leg: RigidBodyHandle,
    lift: Lift,
    wheels: [RigidBodyHandle; 2],
    axles: [ImpulseJointHandle; 2],
    /// Magnet faces in the leg's frame.
    magnets: [Vector; 2],
    /// The leg's position in the chassis frame with the leg down.
    rest: Vector,
    /// The commanded extension after the leg's rate limit, m.
    target: f64,
}

impl PairBodies {
    /// Where the leg's servo has moved points fixed on an anchored leg, in the chassis frame
    /// (zero for a leg body, which carries its points itself).
    fn servo_offset(&self) -> Vector {
        match self.lift {
            Lift::Anchored => Vector::new(0.0, 0.0, self.target as f32),
            _ => Vector::ZERO,
        }
    }
}

/// A lift leg's joint.
#[derive(Clone, Copy)]
enum Lift {
    Multibody(MultibodyJointHandle),
    /// The leg is the axles' anchor on the chassis.
    Anchored,
}

/// What the physics measured at the end of the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Readings {
    /// Magnet air gaps (front-left, front-right, middle-left, …), m.
    pub gaps: [f64; 6],
    /// Magnet pulls, N.
    pub pulls: [f64; 6],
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
    arm: Option<ArmBodies>,
    /// Physics steps taken.
    steps: u64,
}

fn v(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as f32, y as f32, z as f32)
}

impl Physics {
    /// Builds the world with the robot at rest on the surface, legs down, at `dt` per tick.
    pub fn new(world: &WorldSpec, robot: &RobotSpec, settings: PhysicsSettings, dt: f64) -> Self {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let mut impulse_joints = ImpulseJointSet::new();
        let env = InteractionGroups::new(ENVIRONMENT, ROBOT, InteractionTestMode::And);
        let own = InteractionGroups::new(ROBOT, ENVIRONMENT, InteractionTestMode::And);
        let mu = world.friction as f32;

        // The steel: a thick fixed slab whose top face is z = 0, or the hull.
        let ground = bodies.insert(RigidBodyBuilder::fixed());
        let steel = match world.steel {
            Steel::Plane => ColliderBuilder::cuboid(100.0, 100.0, 0.5).translation(Vector::new(0.0, 0.0, -0.5)),
            // A cylinder's axis is its local y.
            Steel::Cylinder { radius } => {
                ColliderBuilder::cylinder(HULL_HALF_LENGTH, radius as f32).translation(v(0.0, 0.0, -radius))
            }
        };
        colliders.insert_with_parent(steel.friction(mu).collision_groups(env), ground, &mut bodies);
        for b in &world.bars {
            colliders.insert_with_parent(
                ColliderBuilder::cuboid(
                    (b.size[0] / 2.0) as f32,
                    (b.size[1] / 2.0) as f32,
                    (b.height / 2.0) as f32,
                )
                .translation(v(b.centre[0], b.centre[1], b.height / 2.0))
                .friction(mu)
                .collision_groups(env),
                ground,
                &mut bodies,
            );
        }

        // Chassis: its origin is the geometric centre; the centroid sits d ahead.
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
        // On a hull the legs start where they put every pair on the steel.
        let set = world.steel.initial_legs(robot);
        let chassis = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(world.steel.place(robot.initial, centre_z - world.steel.sag(robot, set)))
                .additional_mass_properties(MassProperties::new(
                    v(robot.centroid_offset, 0.0, 0.0),
                    mass as f32,
                    inertia,
                ))
                .can_sleep(false),
        );
        colliders.insert_with_parent(
            ColliderBuilder::cuboid((l / 2.0) as f32, (w / 2.0) as f32, (h / 2.0) as f32)
                .density(0.0)
                .collision_groups(own),
            chassis,
            &mut bodies,
        );

        let [k, c, fmax] = settings.leg_motor;
        let chassis_pose = *bodies[chassis].position();
        let mut pairs = Vec::new();
        let (mut pulls, mut rest_gaps) = (Vec::new(), [0.0; 6]);
        for (i, spec) in robot.pairs.iter().enumerate() {
            let r = spec.radius;
            // The leg carries the axle; with the leg down the wheels touch the surface.
            let rest = v(spec.axle_x, 0.0, r - centre_z);
            let up = v(0.0, 0.0, set[i]);
            let (leg, lift) = if settings.legs == LegJoints::Anchored {
                (chassis, Lift::Anchored)
            } else {
                let leg = bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .pose(chassis_pose * Pose3::from_translation(rest + up))
                        .additional_mass_properties(MassProperties::new(Vector::ZERO, LEG_MASS, Vector::splat(0.05)))
                        .can_sleep(false),
                );
                let lift = PrismaticJointBuilder::new(Vector::Z)
                    .local_anchor1(rest)
                    .local_anchor2(Vector::ZERO)
                    .limits([-0.02, spec.stroke as f32 + 0.01])
                    .motor_model(MotorModel::ForceBased)
                    .motor_position(set[i] as f32, k as f32, c as f32)
                    .motor_max_force(fmax as f32)
                    .contacts_enabled(false);
                let lift = multibody_joints
                    .insert(chassis, leg, lift, true)
                    .expect("a leg on the chassis closes no loop");
                // Its coordinate starts at zero; move it to where the leg was set.
                if let Some((mb, id)) = multibody_joints.get_mut(lift)
                    && let Some(at) = mb.link(id).map(|l| l.assembly_id())
                {
                    let mut disp = vec![0.0; mb.ndofs()];
                    disp[at] = set[i] as f32;
                    mb.apply_displacements(&disp);
                    mb.forward_kinematics(&bodies, true);
                    mb.update_rigid_bodies(&mut bodies, false);
                }
                (leg, Lift::Multibody(lift))
            };
            // Points on the leg in the leg body's frame (the chassis's for anchored legs, whose
            // servo offset moves them).
            let on_leg = if leg == chassis { rest } else { Vector::ZERO };
            let anchor_up = if leg == chassis { up } else { Vector::ZERO };
            let mut wheels = [chassis; 2];
            let mut axles = Vec::new();
            let mut magnets = [Vector::ZERO; 2];
            for (s, sign) in [1.0, -1.0].into_iter().enumerate() {
                let y = sign * spec.track / 2.0;
                let wheel = bodies.insert(
                    RigidBodyBuilder::dynamic()
                        .pose(chassis_pose * Pose3::from_translation(rest + up + v(0.0, y, 0.0)))
                        .can_sleep(false),
                );
                colliders.insert_with_parent(
                    wheel_shape(world.steel, r as f32)
                        .mass(WHEEL_MASS)
                        .friction(mu)
                        .collision_groups(own),
                    wheel,
                    &mut bodies,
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
                axles.push(impulse_joints.insert(leg, wheel, axle, true));
                wheels[s] = wheel;
                // The magnet under the wheel's motor, its face `rest_gap` above the surface.
                magnets[s] = on_leg + v(0.0, y, spec.rest_gap - r);
                pulls.push(spec.pull.clone());
                rest_gaps[2 * i + s] = spec.rest_gap;
            }
            pairs.push(PairBodies {
                leg,
                lift,
                wheels,
                axles: [axles[0], axles[1]],
                magnets,
                rest,
                target: set[i],
            });
        }
        let arm = robot
            .arm
            .map(|spec| ArmBodies::new(&spec, chassis, &mut bodies, &mut multibody_joints));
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
            lidar: v(l / 2.0, 0.0, robot.lidar_height - centre_z),
            readings: Readings::default(),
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
        for _ in 0..self.settings.substeps.max(1) {
            self.apply_magnets();
            self.steps += 1;
            self.pipeline_step();
            self.measure_gaps();
        }
    }

    /// Engages or releases the magnets (FL, FR, ML, MR, RL, RR) from the next step on; permanent
    /// ones pull regardless.
    pub fn set_magnets(&mut self, engaged: [bool; 6]) {
        self.engaged = engaged;
    }

    /// What drives the arm's joints from the next step on (nothing without a simulated arm).
    pub fn drive_arm(&mut self, drives: [JointDrive; 5]) {
        if let Some(arm) = &mut self.arm {
            arm.drive(drives, &mut self.multibody_joints);
        }
    }

    /// The arm's joints (q, q̇), rad and rad/s, if it is simulated.
    pub fn arm_joints(&self) -> Option<[(f64, f64); 5]> {
        self.arm.as_ref().map(|a| a.joints(&self.multibody_joints))
    }

    /// The scene queries a step ends with (six magnet gaps), alone: for benchmarks that split
    /// a step into solver and queries.
    pub fn measure_only(&mut self) {
        self.measure_gaps();
    }

    /// Ray casts from every magnet face along the leg's −z: the air gap, clamped at the rest
    /// gap (the wheel rim holds the magnet off; contact penetration must not feed back).
    fn measure_gaps(&mut self) {
        let query = environment(&self.broad_phase, &self.narrow_phase, &self.bodies, &self.colliders);
        for (i, pair) in self.pairs.iter().enumerate() {
            let leg = self.bodies[pair.leg].position();
            for (s, face) in pair.magnets.iter().enumerate() {
                let n = 2 * i + s;
                let origin = leg.transform_point(*face + pair.servo_offset());
                let down = leg.rotation * Vector::NEG_Z;
                let gap = match self.steel {
                    Steel::Plane => query
                        .cast_ray(&Ray::new(origin, down), 1.0, true)
                        .map_or(f64::INFINITY, |(_, toi)| f64::from(toi)),
                    // The hull itself, in closed form (a hull carries no obstacles).
                    Steel::Cylinder { radius } => hull_distance(radius, origin, down).unwrap_or(f64::INFINITY),
                }
                .max(self.rest_gaps[n]);
                self.readings.gaps[n] = gap;
                let off = self.switchable[i] && !self.engaged[n];
                self.readings.pulls[n] = if gap.is_finite() && !off {
                    self.pulls[n].force(gap)
                } else {
                    0.0
                };
            }
        }
    }

    /// The pulls of the last gap measurement, on the legs at the magnet faces (forces persist
    /// in rapier, so they are reset first).
    fn apply_magnets(&mut self) {
        // The robot is set on the wall: its magnets come on over the first MAGNET_RAMP s, so the
        // contacts settle without the shock of 4.7 kN at once (which can bounce a wheel off
        // the wall, where the pull falls steeply with the gap).
        let t = self.steps as f64 * f64::from(self.params.dt);
        let ramp = (t / MAGNET_RAMP).min(1.0) as f32;
        for (i, pair) in self.pairs.iter().enumerate() {
            let leg = *self.bodies[pair.leg].position();
            let down = leg.rotation * Vector::NEG_Z;
            for (s, face) in pair.magnets.iter().enumerate() {
                let f = down * (self.readings.pulls[2 * i + s] as f32 * ramp);
                if let Lift::Anchored = pair.lift {
                    // On the wheel's axle: the same line of action as at the magnet's face on
                    // the (rigid) leg, and the pull reaches the contact without passing
                    // through a joint whose ends differ 40:1 in mass.
                    let wheel = &mut self.bodies[pair.wheels[s]];
                    wheel.reset_forces(false);
                    wheel.add_force(f, true);
                } else {
                    let body = &mut self.bodies[pair.leg];
                    if s == 0 {
                        body.reset_forces(false);
                    }
                    body.add_force_at_point(f, leg.transform_point(*face), true);
                }
            }
        }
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

/// Distance along the unit direction `dir` from `origin` to the hull of `radius` (axis along y
/// through (0, ·, −radius)), if the ray meets it; zero from inside.
fn hull_distance(radius: f64, origin: Vector, dir: Vector) -> Option<f64> {
    let (px, pz) = (f64::from(origin.x), f64::from(origin.z) + radius);
    let (qx, qz) = (f64::from(dir.x), f64::from(dir.z));
    let c = px * px + pz * pz - radius * radius;
    if c <= 0.0 {
        return Some(0.0);
    }
    let (a, b) = (qx * qx + qz * qz, px * qx + pz * qz);
    let disc = b * b - a * c;
    if a < 1e-12 || disc < 0.0 || b >= 0.0 {
        return None;
    }
    Some((-b - disc.sqrt()) / a)
}

/// Half the length of a hull along its axis, m.
const HULL_HALF_LENGTH: f32 = 100.0;
/// The rounding of a wheel's rims on a hull, m. A sharp-rimmed wheel on rapier's cylinder
/// touches at one rim and chatters (gaps jumping 3–14 mm from tick to tick, 7 mm slip in 2 s;
/// on a mesh of 0.1 m facets it slid 10–15 mm per 10 s driving around, rolling over the facet
/// edges): measured.
const HULL_WHEEL_RIM: f32 = 0.005;

/// A wheel's collider: a cylinder (axis local y), its rims rounded on a hull.
fn wheel_shape(steel: Steel, radius: f32) -> ColliderBuilder {
    match steel {
        Steel::Plane => ColliderBuilder::cylinder(WHEEL_HALF_WIDTH, radius),
        Steel::Cylinder { .. } => ColliderBuilder::round_cylinder(
            WHEEL_HALF_WIDTH - HULL_WHEEL_RIM,
            radius - HULL_WHEEL_RIM,
            HULL_WHEEL_RIM,
        ),
    }
}

impl Steel {
    /// The body pose of a chassis whose centre stands `height` above the surface at `pose`.
    fn place(self, pose: Pose, height: f64) -> Pose3 {
        let heading = Rotation::from_rotation_z(pose.z as f32);
        match self {
            Steel::Plane => Pose3::from_parts(v(pose.x, pose.y, height), heading),
            Steel::Cylinder { radius } => {
                // Set down at the origin's line, then turned about the axis by the arc angle.
                let at_origin = Pose3::from_parts(v(0.0, pose.y, height), heading);
                let axis = Pose3::from_translation(v(0.0, 0.0, -radius));
                let turn = Pose3::from_parts(Vector::ZERO, Rotation::from_rotation_y((pose.x / radius) as f32));
                axis * turn * axis.inverse() * at_origin
            }
        }
    }

    /// The legs' extensions a robot is set down with: on a hull those that put every pair on
    /// the steel at its heading (`ferroclimb_model::hull`, as the hull controller keeps them).
    fn initial_legs(self, robot: &RobotSpec) -> [f64; 3] {
        match self {
            Steel::Plane => [0.0; 3],
            Steel::Cylinder { radius } => {
                let e = hull::leg_extensions(radius, robot.initial.z, robot.pairs.each_ref().map(|p| p.axle_x));
                std::array::from_fn(|i| e[i].min(robot.pairs[i].stroke))
            }
        }
    }

    /// How far the chassis sinks toward a hull from its height on a plane until its first
    /// wheel rim touches, with the legs raised by `legs`, m (a rigid chassis on a convex hull
    /// stands on the rims nearest it).
    fn sag(self, robot: &RobotSpec, legs: [f64; 3]) -> f64 {
        let Steel::Cylinder { radius } = self else {
            return 0.0;
        };
        let (s, c) = robot.initial.z.sin_cos();
        let mut sag = f64::INFINITY;
        for (pair, raised) in robot.pairs.iter().zip(legs) {
            for side in [1.0, -1.0] {
                for rim in [1.0, -1.0] {
                    let lateral = side * pair.track / 2.0 + rim * f64::from(WHEEL_HALF_WIDTH);
                    // The rim point's offset around the hull from the chassis centre.
                    let around = pair.axle_x * c - lateral * s;
                    sag = sag.min(radius - (radius * radius - around * around).max(0.0).sqrt() + raised);
                }
            }
        }
        sag
    }

    /// The pose on the (unrolled) surface of a body at `at` heading along `forward`.
    fn pose(self, at: Vector, forward: Vector) -> Pose {
        let (x, y, z) = (f64::from(at.x), f64::from(at.y), f64::from(at.z));
        let (fx, fy, fz) = (f64::from(forward.x), f64::from(forward.y), f64::from(forward.z));
        match self {
            Steel::Plane => Pose::new(x, y, fy.atan2(fx)),
            Steel::Cylinder { radius } => {
                let angle = x.atan2(z + radius);
                // The circumferential direction there: the x axis turned by the arc angle.
                let (s, c) = angle.sin_cos();
                Pose::new(radius * angle, y, fy.atan2(fx * c - fz * s))
            }
        }
    }
}

fn world_g(world: &WorldSpec) -> f64 {
    let [x, y, z] = world.gravity;
    (x * x + y * y + z * z).sqrt().max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn paper_robot(driven: bool) -> RobotSpec {
        let pair = |axle_x: f64| PairSpec {
            axle_x,
            track: 0.40,
            radius: 0.05,
            driven,
            pull: PullCurve::InverseSquare { f0: 2000.0, g0: 0.005 },
            rest_gap: 0.003,
            switchable: true,
            stroke: 0.10,
            leg_speed: 0.02,
        };
        RobotSpec {
            mass: 80.0,
            payload: 200.0,
            size: [0.78, 0.45, 0.30],
            centroid_offset: 0.025,
            belly: 0.13,
            pairs: [pair(0.30), pair(0.0), pair(-0.30)],
            // Heading up the wall (+y is up: gravity along −y).
            initial: Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            lidar_height: 0.045,
            arm: None,
        }
    }

    fn wall(bars: Vec<Bar>) -> WorldSpec {
        WorldSpec {
            steel: Steel::Plane,
            gravity: [0.0, -9.81, 0.0],
            friction: 0.6,
            bars,
        }
    }

    /// `seconds` of physics, the magnets of a pair released while it is commanded up or not yet
    /// down (as the crossing does).
    fn run(p: &mut Physics, seconds: f64, wheel: f64, legs: [f64; 3]) {
        for _ in 0..(seconds / 1e-3).round() as usize {
            let ext = p.leg_extensions();
            p.set_magnets(std::array::from_fn(|n| legs[n / 2] == 0.0 && ext[n / 2] <= 0.001));
            p.step([Some(wheel); 6], legs, 1e-3);
        }
    }

    const BOTH: [LegJoints; 2] = [LegJoints::Anchored, LegJoints::Multibody];

    fn with(legs: LegJoints) -> PhysicsSettings {
        PhysicsSettings {
            legs,
            ..PhysicsSettings::default()
        }
    }

    #[test]
    fn holds_on_a_vertical_wall_with_the_wheels_braked() {
        for legs in BOTH {
            let mut p = Physics::new(&wall(vec![]), &paper_robot(true), with(legs), 1e-3);
            run(&mut p, 0.5, 0.0, [0.0; 3]);
            let settled = p.pose();
            run(&mut p, 2.0, 0.0, [0.0; 3]);
            let slip = (p.pose().y - settled.y).abs();
            assert!(slip < 1e-3, "{legs:?}: slipped {slip} m");
            let r = p.readings();
            assert!(r.gaps.iter().all(|g| (g - 0.003).abs() < 1e-3), "{legs:?}: {r:?}");
        }
    }

    /// Where each wheel touches the wall (its centre on the surface), m.
    fn wheel_contacts(p: &Physics) -> Vec<[f32; 2]> {
        let wheels = p.pairs.iter().flat_map(|q| q.wheels);
        wheels
            .map(|w| [p.bodies[w].translation().x, p.bodies[w].translation().y])
            .collect()
    }

    #[test]
    fn lifting_and_lowering_a_pair_leaves_the_wheels_on_the_wall_where_they_stood() {
        // Anchored legs once let the other wheels slip 4.5 mm down the wall per lift (the
        // moving anchor's position corrections); the multibody legs did not.
        for legs in BOTH {
            for pair in [0, 2] {
                let mut p = Physics::new(&wall(vec![]), &paper_robot(true), with(legs), 1e-3);
                run(&mut p, 1.0, 0.0, [0.0; 3]);
                let before = wheel_contacts(&p);
                let mut up = [0.0; 3];
                up[pair] = 0.095;
                run(&mut p, 5.5, 0.0, up);
                assert!(
                    (p.leg_extensions()[pair] - 0.095).abs() < 2e-3,
                    "{legs:?}: {:?}",
                    p.leg_extensions()
                );
                let lifted = wheel_contacts(&p);
                run(&mut p, 6.0, 0.0, [0.0; 3]);
                let after = wheel_contacts(&p);
                for w in 0..6 {
                    let moved = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                    if w / 2 != pair {
                        let m = moved(before[w], lifted[w]);
                        assert!(m < 1e-3, "{legs:?}, pair {pair} up: wheel {w} moved {m} m");
                    }
                    let m = moved(before[w], after[w]);
                    assert!(m < 1e-3, "{legs:?}, pair {pair} up and down: wheel {w} moved {m} m");
                }
            }
        }
    }

    #[test]
    fn holds_wherever_it_is_set_on_the_wall() {
        // Starting positions once made the difference between holding and peeling (a wheel
        // bounced off under the magnets' first shock); the magnets now come on over 50 ms.
        for (x, y, theta) in [(0.0, 1.0, 1.4), (1.0, 1.0, 1.7), (3.0, -2.0, 0.0), (-1.0, 2.0, 1.0)] {
            let mut robot = paper_robot(true);
            robot.initial = Pose::new(x, y, theta);
            let mut p = Physics::new(&wall(vec![]), &robot, PhysicsSettings::default(), 1e-3);
            run(&mut p, 0.2, 0.0, [0.0; 3]);
            let settled = p.pose();
            run(&mut p, 2.0, 0.0, [0.0; 3]);
            let moved = ((p.pose().x - settled.x).powi(2) + (p.pose().y - settled.y).powi(2)).sqrt();
            assert!(moved < 1e-3, "from ({x}, {y}, {theta}) it moved {moved} m");
            assert!(p.readings().gaps.iter().all(|g| *g < 0.004), "{:?}", p.readings());
        }
    }

    #[test]
    fn climbs_at_the_commanded_speed() {
        let mut p = Physics::new(&wall(vec![]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
        run(&mut p, 0.5, 0.0, [0.0; 3]);
        let start = p.pose();
        run(&mut p, 3.0, 0.03 / 0.05, [0.0; 3]);
        let climbed = p.pose().y - start.y;
        assert!((climbed - 0.09).abs() < 0.01, "climbed {climbed} m in 3 s at 0.03 m/s");
        // The encoders, averaged over 0.2 s (contacts make them ripple from tick to tick).
        let mut mean = [0.0; 6];
        for _ in 0..200 {
            p.step([Some(0.6); 6], [0.0; 3], 1e-3);
            for (m, w) in mean.iter_mut().zip(p.wheel_speeds()) {
                *m += w / 200.0;
            }
        }
        assert!(mean.iter().all(|w| (w - 0.6).abs() < 0.06), "{mean:?}");
    }

    #[test]
    fn a_lifted_pair_leaves_the_wall_and_its_magnets_weaken() {
        let mut p = Physics::new(&wall(vec![]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
        run(&mut p, 0.5, 0.0, [0.0; 3]);
        let before = p.pose();
        run(&mut p, 6.0, 0.0, [0.095, 0.0, 0.0]);
        let ext = p.leg_extensions();
        assert!((ext[0] - 0.095).abs() < 3e-3 && ext[1].abs() < 3e-3, "{ext:?}");
        let r = p.readings();
        assert!(r.gaps[0] > 0.09 && r.gaps[2] < 0.005, "{r:?}");
        assert_eq!(r.pulls[0], 0.0, "released while lifted");
        assert!(
            (p.pose().y - before.y).abs() < 0.005,
            "the robot stays where it was: {:?}",
            p.pose()
        );
        // Lowered again, the pair reattaches.
        run(&mut p, 6.0, 0.0, [0.0; 3]);
        let r = p.readings();
        assert!((r.gaps[0] - 0.003).abs() < 1e-3 && r.pulls[0] > 700.0, "{r:?}");
    }

    fn tank(radius: f64) -> WorldSpec {
        WorldSpec {
            steel: Steel::Cylinder { radius },
            ..wall(vec![])
        }
    }

    #[test]
    fn the_distance_to_a_hull_along_a_ray() {
        // Straight down at the origin's line, and 0.2 m around: the hull falls away by
        // R − √(R² − 0.2²).
        let d = hull_distance(3.0, Vector::new(0.0, 5.0, 0.01), Vector::NEG_Z).unwrap();
        assert!((d - 0.01).abs() < 1e-6, "{d}");
        let d = hull_distance(3.0, Vector::new(0.2, 0.0, 0.0), Vector::NEG_Z).unwrap();
        assert!((d - (3.0 - (9.0f64 - 0.04).sqrt())).abs() < 1e-6, "{d}");
        assert_eq!(
            hull_distance(3.0, Vector::new(0.0, 0.0, 0.01), Vector::Z),
            None,
            "away from it"
        );
        assert_eq!(
            hull_distance(3.0, Vector::new(4.0, 0.0, 0.0), Vector::NEG_Z),
            None,
            "beside it"
        );
        assert_eq!(
            hull_distance(3.0, Vector::new(0.0, 0.0, -0.1), Vector::Z),
            Some(0.0),
            "inside"
        );
    }

    #[test]
    fn a_pose_on_a_hull_is_placed_and_read_back_in_unrolled_coordinates() {
        let steel = Steel::Cylinder { radius: 3.0 };
        for (x, y, theta) in [(0.0, 0.0, 0.0), (1.0, 2.0, 0.7), (-4.0, -1.0, -2.5), (9.0, 0.5, 3.0)] {
            let placed = steel.place(Pose::new(x, y, theta), 0.28);
            let back = steel.pose(placed.translation, placed.rotation * Vector::X);
            let e = (back - Pose::new(x, y, theta)).abs();
            assert!(
                e.x < 1e-5 && e.y < 1e-5 && e.z < 1e-5,
                "({x}, {y}, {theta}) read back as {back:?}"
            );
            // The chassis stands on the hull: its centre 0.28 m out, its floor tangent there.
            let t = placed.translation;
            let out = f64::from(t.x).hypot(f64::from(t.z) + 3.0) - 3.0;
            assert!((out - 0.28).abs() < 1e-5, "{out}");
            let up = placed.rotation * Vector::Z;
            let normal = Vector::new(t.x, 0.0, t.z + 3.0).normalize();
            assert!(up.dot(normal) > 1.0 - 1e-5, "{up:?} vs {normal:?}");
        }
    }

    #[test]
    fn on_a_tank_hull_it_holds_and_climbs_up_the_axis() {
        let mut p = Physics::new(&tank(3.0), &paper_robot(true), PhysicsSettings::default(), 1e-3);
        run(&mut p, 0.5, 0.0, [0.0; 3]);
        let settled = p.pose();
        run(&mut p, 2.0, 0.0, [0.0; 3]);
        let slip = (p.pose().y - settled.y).abs();
        assert!(slip < 1e-3, "slipped {slip} m");
        // The wheels touch at their inner rims, 1.3 mm above the magnets' line on a 3 m hull.
        assert!(p.readings().gaps.iter().all(|g| *g < 0.006), "{:?}", p.readings());
        run(&mut p, 3.0, 0.03 / 0.05, [0.0; 3]);
        let (moved, now) = (p.pose() - settled, p.pose());
        assert!((moved.y - 0.09).abs() < 0.01 && moved.x.abs() < 0.005, "{moved:?}");
        assert!((now.z - std::f64::consts::FRAC_PI_2).abs() < 0.02, "{now:?}");
    }

    #[test]
    fn around_a_tank_hull_with_the_middle_pair_raised_by_the_sag_all_six_wheels_hold() {
        // Heading around a 3 m hull the end axles (±0.30 m) stand 15 mm below the middle one's
        // tangent plane: a rigid chassis on its legs at rest stands on the middle pair and one
        // end: driven around for 10 s with its legs at zero it slid 0.28 m, turned 0.64 rad and
        // opened magnets 10–50 mm (measured). It is set down, and kept, with the middle leg
        // raised by that sag.
        let mut robot = paper_robot(true);
        robot.initial = Pose::new(0.0, 0.0, 0.0);
        let sag = 3.0 - (9.0f64 - 0.09).sqrt();
        let legs = [0.0, sag, 0.0];
        let mut p = Physics::new(&tank(3.0), &robot, PhysicsSettings::default(), 1e-3);
        let set = p.leg_extensions();
        assert!(
            set[0].abs() < 1e-4 && (set[1] - sag).abs() < 1e-4 && set[2].abs() < 1e-4,
            "{set:?}"
        );
        // Every magnet engaged: the middle pair is raised onto the hull, not lifted off it.
        let steps = |p: &mut Physics, seconds: f64, wheel: f64| {
            for _ in 0..(seconds / 1e-3).round() as usize {
                p.step([Some(wheel); 6], legs, 1e-3);
            }
        };
        steps(&mut p, 2.0, 0.0);
        let settled = p.pose();
        assert!(p.readings().gaps.iter().all(|g| *g < 0.005), "{:?}", p.readings());
        steps(&mut p, 10.0, 0.03 / 0.05);
        let moved = p.pose() - settled;
        // Gravity pulls sideways on it: 3.3 mm down in the 10 s (measured), as on a plane wall.
        assert!((moved.x - 0.3).abs() < 0.02 && moved.y.abs() < 0.005, "{moved:?}");
        assert!(p.readings().gaps.iter().all(|g| *g < 0.005), "{:?}", p.readings());
    }

    /// The paper's arm (§4.3 links 2 and 3) on the robot heading up the wall; links 1, 4 and 5
    /// as light as rapier takes them, or as the shared robot has them.
    fn arm_on_the_wall(light: bool, q0: [f64; 2]) -> Physics {
        use crate::arm::{ArmLink, ArmSpec};
        let link = |pitch, length, mass, initial| ArmLink {
            pitch,
            limits: [-3.0, 3.0],
            initial,
            length,
            mass,
        };
        let (l1, l4, l5) = if light {
            ((0.10, 0.0), (0.0, 0.0), (0.0, 0.0))
        } else {
            ((0.10, 3.0), (0.10, 1.0), (0.05, 0.5))
        };
        let mut robot = paper_robot(true);
        robot.initial = Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        robot.arm = Some(ArmSpec {
            base: [0.0, 0.0, 0.15],
            links: [
                link(false, l1.0, l1.1, 0.0),
                link(true, 0.23, 2.5, q0[0]),
                link(true, 0.27, 4.0, q0[1]),
                link(true, l4.0, l4.1, 0.0),
                link(false, l5.0, l5.1, 0.0),
            ],
        });
        Physics::new(&wall(vec![]), &robot, PhysicsSettings::default(), 1e-3)
    }

    #[test]
    fn the_arm_starts_where_the_scene_puts_it_and_holds_there() {
        let mut p = arm_on_the_wall(false, [1.0, 1.0]);
        let q = p.arm_joints().unwrap();
        assert!((q[1].0 - 1.0).abs() < 1e-6 && (q[2].0 - 1.0).abs() < 1e-6, "{q:?}");
        run(&mut p, 1.0, 0.0, [0.0; 3]);
        let q = p.arm_joints().unwrap();
        // Held by the drives' position loops against gravity (2e4 N·m/rad).
        assert!(
            q.iter()
                .zip([0.0, 1.0, 1.0, 0.0, 0.0])
                .all(|((q, _), h)| (q - h).abs() < 2e-3),
            "{q:?}"
        );
        assert!(p.readings().gaps.iter().all(|g| *g < 0.004), "{:?}", p.readings());
    }

    #[test]
    fn with_light_outer_links_the_rapier_arm_swings_as_eq_10_says() {
        use ferroclimb_model::arm::{self as model, Joints2, TwoLinkArm};
        let mut p = arm_on_the_wall(true, [0.5, 0.3]);
        // Set on the wall (the magnets ramp in) with the arm held, then let go.
        run(&mut p, 0.3, 0.0, [0.0; 3]);
        let j = p.arm_joints().unwrap();
        let mut x = nalgebra::Vector4::new(j[1].0, j[2].0, j[1].1, j[2].1);
        // The model with the two light links' 0.1 kg at the end of link 3.
        let plant = TwoLinkArm {
            m2: 2.5,
            m3: 4.0 + 2.0 * crate::arm::MIN_LINK_MASS,
            a2: 0.23,
            a3: 0.27,
            g: 9.81,
        };
        let hold = plant.gravity(&Joints2::new(x[0], x[1]));
        let mut worst = 0.0f64;
        for k in 0..400 {
            // The same torques to both, open loop: 95 % of the start's gravity and a sway.
            let t = k as f64 * 1e-3;
            let tau = hold * 0.95 + Joints2::new(1.0 * (6.0 * t).sin(), 0.0);
            p.drive_arm([
                JointDrive::Hold(0.0),
                JointDrive::Torque(tau.x),
                JointDrive::Torque(tau.y),
                JointDrive::Hold(0.0),
                JointDrive::Hold(0.0),
            ]);
            p.step([Some(0.0); 6], [0.0; 3], 1e-3);
            x = model::integrate(&plant, &x, &tau, (Joints2::zeros(), 0.0), t, 1e-3).unwrap();
            let j = p.arm_joints().unwrap();
            worst = worst.max((j[1].0 - x[0]).abs()).max((j[2].0 - x[1]).abs());
        }
        // It has moved: the comparison is not of two arms standing still.
        assert!((x[0] - 0.5).abs() > 0.1 || (x[1] - 0.3).abs() > 0.1, "{x:?}");
        assert!(worst < 0.005, "the rapier arm left eq. (10)'s by {worst} rad");
    }

    #[test]
    fn the_lidar_sees_a_bar_ahead() {
        let bar = Bar {
            centre: [0.0, 1.0],
            size: [1.0, 0.09],
            height: 0.09,
        };
        let p = Physics::new(&wall(vec![bar]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
        // The near face is at y = 0.955; the chassis front at 0.39.
        let range = p.lidar_range(2.0).expect("the bar is in range");
        assert!((range - (0.955 - 0.39)).abs() < 1e-3, "{range}");
    }
}
