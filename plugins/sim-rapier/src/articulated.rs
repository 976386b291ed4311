//! The 5-DOF arm stepped by its own dynamics beside rapier's chassis
//! ([`crate::spec::ArmJoints::Articulated`]).
//!
//! Why: as rapier multibody links on the chassis the arm makes the chassis the multibody's
//! root, and every wheel's axle joint then couples to an 11-degree-of-freedom mass matrix,
//! factorised and solved against each constraint in every solver substep: three quarters of
//! a weld scene's step (`ferroclimb bench`). Here the arm is the recursive Newton–Euler model
//! of `ferroclimb_model::arm_dynamics`, and the two are coupled as a floating base is:
//! - the chassis carries the arm's inertia as if its joints were locked at the present
//!   posture (rapier's implicit solve moves that mass with the chassis, so a heavy arm on a
//!   light chassis cannot make the coupling unstable);
//! - the arm's motion within that posture (its joints' accelerations, their Coriolis and
//!   centripetal forces) loads the chassis as a wrench at the arm's base;
//! - the arm's joints feel the chassis's motion of the last step (its angular velocity and
//!   acceleration, its base's acceleration) and gravity.
//!
//! The drives are rapier's motors' laws: a position loop τ = K(q_d − q) + D(q̇_d − q̇) within
//! its torque limit, solved implicitly (stiff loops on light links stay stable), or a torque.
//! A joint at its limit stops there.

use ferroclimb_model::{
    arm_dynamics::{ArmLinks, BaseMotion, LinkFrames},
    arm5::Joints5,
};
use nalgebra::{Isometry3, Matrix3, Matrix5, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

use crate::{
    arm::{ArmSpec, HOLD, JointDrive, MIN_LINK_MASS},
    isometry,
};

/// The arm's state and its coupling to the chassis.
pub(crate) struct ArticulatedArm {
    links: ArmLinks,
    /// The arm's base (joint 1) in the chassis's frame.
    mount: Isometry3<f64>,
    limits: [[f64; 2]; 5],
    drives: [JointDrive; 5],
    q: Joints5,
    dq: Joints5,
    /// The chassis's own mass properties, to which the arm's locked inertia is added.
    chassis_own: MassProperties,
    /// The base's velocity and the chassis's angular velocity at the last step, world frame
    /// (the accelerations the joints feel are their change over a step).
    last: Option<(Vector3<f64>, Vector3<f64>)>,
    /// The base's acceleration and the chassis's angular acceleration, low-passed, world frame.
    base_acceleration: Vector3<f64>,
    base_angular_acceleration: Vector3<f64>,
}

/// The low-pass time constant of the chassis's accelerations the arm feels, s.
const BASE_ACCELERATION_TAU: f64 = 0.01;

fn f64v(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

fn f32v(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn pose3(p: &Isometry3<f64>) -> Pose3 {
    let q = p.rotation.quaternion();
    Pose3::from_parts(
        f32v(&p.translation.vector),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// A position loop's (q_d, q̇_d), or `None` for a torque drive.
fn loop_target(drive: JointDrive) -> Option<(f64, f64)> {
    match drive {
        JointDrive::Hold(q) => Some((q, 0.0)),
        JointDrive::Track(q, dq) => Some((q, dq)),
        JointDrive::Torque(_) => None,
    }
}

impl ArticulatedArm {
    /// The arm on `chassis` at its initial positions, every joint held there; the chassis
    /// takes on the arm's locked inertia.
    pub(crate) fn new(spec: &ArmSpec, chassis: RigidBodyHandle, bodies: &mut RigidBodySet) -> Self {
        let masses = spec.links.map(|l| l.mass.max(MIN_LINK_MASS));
        let links = ArmLinks {
            axes: spec.links.map(|l| if l.pitch { Vector3::y() } else { Vector3::z() }),
            lengths: spec.links.map(|l| l.length),
            masses,
            // As the multibody's links: a small inertia keeps the joint-space mass matrix well
            // posed (joint 5 turns a point mass on its own axis).
            inertias: masses.map(|m| m * 1.0e-4),
        };
        let [bx, by, bz] = spec.base;
        let mount = Isometry3::from_parts(
            Translation3::new(bx, by, bz),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spec.yaw),
        );
        let q = Joints5::from(spec.links.map(|l| l.initial));
        let chassis_own = bodies[chassis]
            .mass_properties()
            .additional_local_mprops
            .as_deref()
            .and_then(|p| match p {
                RigidBodyAdditionalMassProps::MassProps(m) => Some(*m),
                RigidBodyAdditionalMassProps::Mass(_) => None,
            })
            .unwrap_or_default();
        let arm = Self {
            links,
            mount,
            limits: spec.links.map(|l| l.limits),
            drives: spec.links.map(|l| JointDrive::Hold(l.initial)),
            q,
            dq: Joints5::zeros(),
            chassis_own,
            last: None,
            base_acceleration: Vector3::zeros(),
            base_angular_acceleration: Vector3::zeros(),
        };
        let frames = arm.links.frames(&arm.q);
        arm.carry_locked_inertia(&frames, chassis, bodies);
        arm
    }

    /// Sets what drives each joint from the next step on.
    pub(crate) fn drive(&mut self, drives: [JointDrive; 5]) {
        self.drives = drives;
    }

    /// Each joint's (q, q̇), rad and rad/s.
    pub(crate) fn joints(&self) -> [(f64, f64); 5] {
        std::array::from_fn(|i| (self.q[i], self.dq[i]))
    }

    /// The torch tip's pose in the world: link 5's far end, its z the torch axis.
    pub(crate) fn torch(&self, chassis: &RigidBody) -> Pose3 {
        let (tip, rotation) = self.links.tip(&self.q);
        let local = Isometry3::from_parts(Translation3::from(tip), UnitQuaternion::from_rotation_matrix(&rotation));
        pose3(&(isometry(*chassis.position()) * self.mount * local))
    }

    /// The arm's base in the world.
    fn base(&self, chassis: &RigidBody) -> Isometry3<f64> {
        isometry(*chassis.position()) * self.mount
    }

    /// Before a physics step of `h` s (after the step's other forces are set on the chassis):
    /// steps the joints over it and loads the chassis with what their motion does to it.
    pub(crate) fn step(&mut self, chassis: RigidBodyHandle, bodies: &mut RigidBodySet, gravity: Vector, h: f64) {
        let body = &bodies[chassis];
        let base = self.base(body);
        let turn = base.rotation;
        let w = f64v(body.angvel());
        let at = base.translation.vector;
        let v = f64v(body.linvel()) + w.cross(&(at - f64v(body.center_of_mass())));
        // The chassis's accelerations over the last step, low-passed: the contacts' solver
        // jolts it from one step to the next, and fed to the arm unfiltered (a step late)
        // those jolts came back from the arm as tens of newtons (55 N standing still).
        if let Some((v0, w0)) = self.last.filter(|_| h > 0.0) {
            let k = h / (BASE_ACCELERATION_TAU + h);
            self.base_acceleration += ((v - v0) / h - self.base_acceleration) * k;
            self.base_angular_acceleration += ((w - w0) / h - self.base_angular_acceleration) * k;
        }
        self.last = Some((v, w));
        let motion = BaseMotion {
            angular_velocity: turn.inverse_transform_vector(&w),
            angular_acceleration: turn.inverse_transform_vector(&self.base_angular_acceleration),
            acceleration: turn.inverse_transform_vector(&self.base_acceleration),
            gravity: turn.inverse_transform_vector(&f64v(gravity)),
        };
        let frames = self.links.frames(&self.q);
        let ddq = self.accelerate(&frames, &motion, h);
        // The arm's motion within its locked posture, as the base feels it.
        let full = self.links.inverse_dynamics_at(&frames, &self.dq, &ddq, &motion);
        let locked = self
            .links
            .inverse_dynamics_at(&frames, &Joints5::zeros(), &Joints5::zeros(), &motion);
        let force = turn * (locked.base_force - full.base_force);
        let torque = turn * (locked.base_torque - full.base_torque);
        self.dq += ddq * h;
        self.q += self.dq * h;
        for i in 0..5 {
            let [lo, hi] = self.limits[i];
            if self.q[i] < lo {
                self.q[i] = lo;
                self.dq[i] = self.dq[i].max(0.0);
            } else if self.q[i] > hi {
                self.q[i] = hi;
                self.dq[i] = self.dq[i].min(0.0);
            }
        }
        let body = &mut bodies[chassis];
        // Nothing else puts a force on the chassis: the magnets pull on the wheels or legs.
        body.reset_forces(false);
        body.reset_torques(false);
        body.add_force_at_point(f32v(&force), f32v(&at), true);
        body.add_torque(f32v(&torque), true);
        let frames = self.links.frames(&self.q);
        self.carry_locked_inertia(&frames, chassis, bodies);
    }

    /// q̈ over a step of `h`: M q̈ = τ − h(q, q̇, base), the position loops implicit in q̇ and
    /// q after the step (semi-implicit Euler), a loop beyond its torque limit held at it.
    fn accelerate(&self, frames: &LinkFrames, motion: &BaseMotion, h: f64) -> Joints5 {
        let m = self.links.mass_matrix(frames);
        let bias = self
            .links
            .inverse_dynamics_at(frames, &self.dq, &Joints5::zeros(), motion)
            .torques;
        let [k, d, limit] = HOLD.map(f64::from);
        let mut saturated: [Option<f64>; 5] = [None; 5];
        let mut ddq = Joints5::zeros();
        for _ in 0..=5 {
            // (M + h D + h² K) q̈ = τ_fixed − bias + K(q_d − q − h q̇) + D(q̇_d − q̇), the loops'
            // terms only on their joints.
            let mut a: Matrix5<f64> = m;
            let mut b = -bias;
            for i in 0..5 {
                match (loop_target(self.drives[i]), saturated[i], self.drives[i]) {
                    (_, Some(tau), _) | (None, None, JointDrive::Torque(tau)) => b[i] += tau,
                    (Some((q, dq)), None, _) => {
                        a[(i, i)] += h * d + h * h * k;
                        b[i] += k * (q - self.q[i] - h * self.dq[i]) + d * (dq - self.dq[i]);
                    }
                    (None, None, _) => {}
                }
            }
            ddq = a
                .cholesky()
                .map(|c| c.solve(&b))
                .or_else(|| a.lu().solve(&b))
                .unwrap_or_else(Joints5::zeros);
            // The loops' torques as solved: one beyond its limit is held at it, and solved again.
            let mut changed = false;
            for i in 0..5 {
                let Some(target) = loop_target(self.drives[i]).filter(|_| saturated[i].is_none()) else {
                    continue;
                };
                let dq = self.dq[i] + h * ddq[i];
                let tau = k * (target.0 - self.q[i] - h * dq) + d * (target.1 - dq);
                if tau.abs() > limit {
                    saturated[i] = Some(limit.copysign(tau));
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        ddq
    }

    /// Gives the chassis its own mass properties and the arm's, locked at `frames`, keeping
    /// the chassis's motion as it was (rapier's linear velocity is its centre of mass's, which
    /// the arm's posture moves).
    fn carry_locked_inertia(&self, frames: &LinkFrames, chassis: RigidBodyHandle, bodies: &mut RigidBodySet) {
        let (mass, com, inertia) = self.links.locked_inertia(frames);
        let r = self.mount.rotation.to_rotation_matrix();
        let com = self.mount * nalgebra::Point3::from(com);
        let inertia: Matrix3<f64> = r * inertia * r.transpose();
        let c = |i, j| inertia[(i, j)] as f32;
        let matrix = Matrix::from_cols(
            Vector::new(c(0, 0), c(1, 0), c(2, 0)),
            Vector::new(c(0, 1), c(1, 1), c(2, 1)),
            Vector::new(c(0, 2), c(1, 2), c(2, 2)),
        );
        let arm = MassProperties::with_inertia_matrix(f32v(&com.coords), mass as f32, matrix);
        let total = self.chassis_own + arm;
        let body = &mut bodies[chassis];
        let before = f64v(body.center_of_mass());
        let after = isometry(*body.position()) * nalgebra::Point3::from(f64v(total.local_com));
        let w = f64v(body.angvel());
        let v = f64v(body.linvel()) + w.cross(&(after.coords - before));
        body.set_additional_mass_properties(total, true);
        body.set_linvel(f32v(&v), true);
    }
}
