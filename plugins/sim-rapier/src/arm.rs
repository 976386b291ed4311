//! The 5-DOF arm (rotary, pitch, pitch, pitch, rotary) as rapier multibody links on the
//! chassis: the plant an arm controller drives on the robot, with the chassis, the wall and the
//! links beyond joint 3 that the controller's two-link model (eq. 10) leaves out.
//!
//! Geometry at q = 0: every link stands straight out of the wall along the chassis's +z from
//! the arm's base; joint 1 turns about that column, joints 2–4 pitch about the chassis's y
//! (positive toward its forward x), joint 5 turns about link 4. So for a robot heading up a
//! wall, gravity lies in the plane of joints 2 and 3 and q2 = 0 is "horizontal" as in eq. (10).
//! Each link's mass sits at its far end (the point masses of eq. 10).

use rapier3d::prelude::*;

/// One joint and the link after it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLink {
    /// Pitch (about the chassis's y at q = 0), else rotary (about the link's own axis).
    pub pitch: bool,
    /// Position limits, rad.
    pub limits: [f64; 2],
    /// Initial position, rad.
    pub initial: f64,
    /// Link length, m.
    pub length: f64,
    /// Link mass at its far end, kg.
    pub mass: f64,
}

/// The arm on the chassis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmSpec {
    /// Joint 1's position in the chassis frame (origin at the geometric centre), m.
    pub base: [f64; 3],
    /// The base's turn about the chassis's z, rad: where joint 1's zero faces.
    pub yaw: f64,
    /// Joints 1–5 from the base.
    pub links: [ArmLink; 5],
}

impl ArmSpec {
    /// The links' total mass, kg.
    pub fn mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }
}

/// What drives an arm joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointDrive {
    /// Torque, N·m, between the link and its parent.
    Torque(f64),
    /// The drive's position loop holds this position, rad.
    Hold(f64),
    /// The drive's position loop follows this position, rad, moving at this rate, rad/s.
    Track(f64, f64),
}

/// A held joint's position loop: stiffness N·m/rad, damping N·m·s/rad, torque limit N·m.
pub(crate) const HOLD: [f32; 3] = [2.0e4, 2.0e2, 500.0];
/// A torque drive's unreachable speed, rad/s, and its gain, N·m·s/rad.
const TORQUE_SPEED: f32 = 1.0e3;
const TORQUE_GAIN: f32 = 1.0e6;
/// Lightest link rapier is given, kg (a massless link has no inertia to solve for).
pub(crate) const MIN_LINK_MASS: f64 = 0.05;

/// The arm's bodies and joints in the world.
pub(crate) struct ArmBodies {
    joints: [MultibodyJointHandle; 5],
    /// The last link, the torch, and its length to the tip.
    torch: (RigidBodyHandle, f32),
}

fn v(x: f64, y: f64, z: f64) -> Vector {
    Vector::new(x as f32, y as f32, z as f32)
}

impl ArmBodies {
    /// Builds the arm on `chassis` (its pose in `bodies` as it stands) at its initial
    /// positions, every joint held there.
    pub(crate) fn new(
        spec: &ArmSpec,
        chassis: RigidBodyHandle,
        bodies: &mut RigidBodySet,
        multibody_joints: &mut MultibodyJointSet,
    ) -> Self {
        let [bx, by, bz] = spec.base;
        // The links are built in the base's frame, turned by the mount's yaw; joint 1's frame
        // on the chassis carries the turn, the later joints' frames are their links'.
        let mount = Pose3::from_parts(v(bx, by, bz), Rotation::from_rotation_z(spec.yaw as f32));
        let base_pose = *bodies[chassis].position() * mount;
        let (mut parent, mut along) = (chassis, Vector::ZERO);
        let mut frame = mount;
        let mut joints = Vec::new();
        let mut torch = (chassis, 0.0);
        for link in &spec.links {
            let mass = link.mass.max(MIN_LINK_MASS) as f32;
            let end = v(0.0, 0.0, link.length);
            // A point mass at the link's end; a small inertia keeps the solver well posed.
            let inertia = Vector::splat(mass * 1.0e-4);
            let body = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(base_pose * Pose3::from_translation(along))
                    .additional_mass_properties(MassProperties::new(end, mass, inertia))
                    .can_sleep(false),
            );
            let axis = if link.pitch { Vector::Y } else { Vector::Z };
            let mut joint = RevoluteJointBuilder::new(axis)
                .local_anchor2(Vector::ZERO)
                .limits([link.limits[0] as f32, link.limits[1] as f32])
                .motor_model(MotorModel::ForceBased)
                .motor_position(link.initial as f32, HOLD[0], HOLD[1])
                .motor_max_force(HOLD[2])
                .contacts_enabled(false)
                .build();
            // The joint's frame on its parent is where the link starts, turned as the builder
            // turned it to put the joint's axis on x.
            joint.data.local_frame1 = frame * joint.data.local_frame1;
            let handle = multibody_joints
                .insert(parent, body, joint, true)
                .expect("an arm link on the chassis closes no loop");
            joints.push(handle);
            torch = (body, link.length as f32);
            parent = body;
            frame = Pose3::from_translation(end);
            along += end;
        }
        let joints: [MultibodyJointHandle; 5] = joints.try_into().expect("five arm joints");
        // Turn every joint to its initial position: the links were built at q = 0.
        let offsets = joints.map(|j| {
            multibody_joints
                .get(j)
                .and_then(|(mb, id)| mb.link(id))
                .map(|l| l.assembly_id())
        });
        if let Some((mb, _)) = multibody_joints.get_mut(joints[0]) {
            let mut disp = vec![0.0; mb.ndofs()];
            for (at, link) in offsets.iter().zip(&spec.links) {
                if let Some(at) = at {
                    disp[*at] = link.initial as f32;
                }
            }
            mb.apply_displacements(&disp);
            // rapier damps every multibody angular DOF by 0.1 N·m·s/rad for stability; eq. (10)
            // has no joint friction, and the drives' loops damp enough.
            for at in offsets.iter().flatten() {
                mb.damping_mut()[*at] = 0.0;
            }
            mb.forward_kinematics(bodies, true);
            mb.update_rigid_bodies(bodies, false);
        }
        Self { joints, torch }
    }

    /// The torch tip's pose in the world: the last link's frame moved to its far end (its z
    /// is the torch axis).
    pub(crate) fn torch(&self, bodies: &RigidBodySet) -> Pose3 {
        let (body, length) = self.torch;
        *bodies[body].position() * Pose3::from_translation(Vector::new(0.0, 0.0, length))
    }

    /// Sets what drives each joint from the next step on.
    pub(crate) fn drive(&mut self, drives: [JointDrive; 5], multibody_joints: &mut MultibodyJointSet) {
        for (i, drive) in drives.iter().enumerate() {
            let Some(link) = multibody_joints
                .get_mut(self.joints[i])
                .and_then(|(mb, id)| mb.link_mut(id))
            else {
                continue;
            };
            let data = &mut link.joint.data;
            match *drive {
                JointDrive::Hold(q) => {
                    data.set_motor_position(JointAxis::AngX, q as f32, HOLD[0], HOLD[1]);
                    data.set_motor_max_force(JointAxis::AngX, HOLD[2]);
                }
                JointDrive::Track(q, dq) => {
                    data.set_motor(JointAxis::AngX, q as f32, dq as f32, HOLD[0], HOLD[1]);
                    data.set_motor_max_force(JointAxis::AngX, HOLD[2]);
                }
                // The drive's current loop: a velocity motor asking for far more speed than the
                // joint can reach, so it saturates at |τ| in τ's direction — exactly τ, solved
                // with the joint (torques put on the link bodies instead ran away in rapier
                // 0.36's multibody: −1 N·m swung q3 by 2.4 rad in 100 ms, measured).
                JointDrive::Torque(tau) => {
                    let speed = if tau >= 0.0 { TORQUE_SPEED } else { -TORQUE_SPEED };
                    data.set_motor(JointAxis::AngX, 0.0, speed, 0.0, TORQUE_GAIN);
                    data.set_motor_max_force(JointAxis::AngX, tau.abs() as f32);
                }
            }
        }
    }

    /// Each joint's (q, q̇), rad and rad/s.
    pub(crate) fn joints(&self, multibody_joints: &MultibodyJointSet) -> [(f64, f64); 5] {
        self.joints.map(|j| {
            multibody_joints
                .get(j)
                .and_then(|(mb, id)| {
                    let link = mb.link(id)?;
                    let q = link.joint().coords()[3];
                    let dq = mb.joint_velocity(link)[0];
                    Some((f64::from(q), f64::from(dq)))
                })
                .unwrap_or((f64::NAN, f64::NAN))
        })
    }
}
