//! Rigid-body dynamics of the 5-DOF arm (rotary, pitch, pitch, pitch, rotary) on a moving
//! base: the recursive Newton–Euler algorithm (RNEA) and the joint-space mass matrix.
//!
//! The arm's conventions are [`crate::arm5`]'s: at q = 0 every link stands along the base's
//! +z; link i turns about its joint's axis (z for the rotary joints 1 and 5, y for the pitch
//! joints 2–4), right-handed, and joint i + 1 sits at the far end of link i, (0, 0, L_i) in
//! its frame. Each link's mass is a point at that far end with a small isotropic inertia (the
//! point masses of eq. 10, as the rapier plant is given them).
//!
//! Everything is in the base's frame: positions from joint 1, velocities and accelerations
//! absolute (inertial), expressed in the base's axes. The base's own motion (its angular
//! velocity and acceleration, its origin's acceleration) and gravity enter as
//! [`BaseMotion`]; gravity as the usual fictitious upward acceleration of the base.

use nalgebra::{Matrix3, Matrix5, Rotation3, Vector3};

use crate::arm5::Joints5;

/// The arm's links: what the dynamics need of each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmLinks {
    /// Each joint's axis in its link's frame (unit): z for rotary, y for pitch.
    pub axes: [Vector3<f64>; 5],
    /// Each link's length along its z, m (joint i + 1's offset; the torch tip's for link 5).
    pub lengths: [f64; 5],
    /// Each link's mass, at its far end, kg.
    pub masses: [f64; 5],
    /// Each link's inertia about its centre of mass, isotropic, kg·m².
    pub inertias: [f64; 5],
}

/// The base's motion in its own axes: what makes it a non-inertial frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BaseMotion {
    /// Angular velocity ω_b, rad/s.
    pub angular_velocity: Vector3<f64>,
    /// Angular acceleration α_b, rad/s².
    pub angular_acceleration: Vector3<f64>,
    /// Linear acceleration of the base's origin (joint 1), m/s².
    pub acceleration: Vector3<f64>,
    /// Gravity, m/s².
    pub gravity: Vector3<f64>,
}

/// The links' frames at q: each link's rotation and its joint's origin, in the base's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkFrames {
    /// R_i, link i's axes in the base's.
    pub rotations: [Rotation3<f64>; 5],
    /// o_i, joint i's origin, m.
    pub origins: [Vector3<f64>; 5],
}

/// What the base feels and the joints carry for a motion of the arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmForces {
    /// τ, each joint's torque about its axis, N·m.
    pub torques: Joints5,
    /// The force the base exerts on link 1, N (its reaction acts on the base).
    pub base_force: Vector3<f64>,
    /// The torque the base exerts on link 1 about the base's origin, N·m.
    pub base_torque: Vector3<f64>,
}

impl ArmLinks {
    /// The links' frames at q (forward kinematics of every link).
    pub fn frames(&self, q: &Joints5) -> LinkFrames {
        let mut rotations = [Rotation3::identity(); 5];
        let mut origins = [Vector3::zeros(); 5];
        let (mut r, mut o) = (Rotation3::identity(), Vector3::zeros());
        for i in 0..5 {
            if i > 0 {
                o += r * Vector3::new(0.0, 0.0, self.lengths[i - 1]);
            }
            r *= Rotation3::from_scaled_axis(self.axes[i] * q[i]);
            rotations[i] = r;
            origins[i] = o;
        }
        LinkFrames { rotations, origins }
    }

    /// Link i's centre of mass in the base's frame, m.
    pub fn centre_of_mass(&self, frames: &LinkFrames, i: usize) -> Vector3<f64> {
        frames.origins[i] + frames.rotations[i] * Vector3::new(0.0, 0.0, self.lengths[i])
    }

    /// The tip of link 5 (the torch's tip) and the torch's rotation, in the base's frame.
    pub fn tip(&self, q: &Joints5) -> (Vector3<f64>, Rotation3<f64>) {
        let f = self.frames(q);
        (self.centre_of_mass(&f, 4), f.rotations[4])
    }

    /// Inverse dynamics by RNEA: the joint torques, and the base's wrench on link 1, that
    /// give the arm at (q, q̇) the joint accelerations q̈ with the base moving as `base`.
    pub fn inverse_dynamics(&self, q: &Joints5, dq: &Joints5, ddq: &Joints5, base: &BaseMotion) -> ArmForces {
        let frames = self.frames(q);
        self.inverse_dynamics_at(&frames, dq, ddq, base)
    }

    /// [`ArmLinks::inverse_dynamics`] with the frames already computed.
    pub fn inverse_dynamics_at(
        &self,
        frames: &LinkFrames,
        dq: &Joints5,
        ddq: &Joints5,
        base: &BaseMotion,
    ) -> ArmForces {
        // Forward: each link's absolute angular velocity and acceleration, and its centre's
        // acceleration (gravity as the base accelerating upward).
        let mut w = base.angular_velocity;
        let mut a = base.angular_acceleration;
        let mut acc = base.acceleration - base.gravity;
        let mut previous = Vector3::zeros();
        let mut axis = [Vector3::zeros(); 5];
        let mut omega = [Vector3::zeros(); 5];
        let mut alpha = [Vector3::zeros(); 5];
        let mut centre = [Vector3::zeros(); 5];
        let mut centre_acc = [Vector3::zeros(); 5];
        for i in 0..5 {
            let o = frames.origins[i];
            // Joint i's origin is fixed on link i − 1 (the base for i = 0).
            let r = o - previous;
            acc += a.cross(&r) + w.cross(&w.cross(&r));
            let z = frames.rotations[i] * self.axes[i];
            let spin = z * dq[i];
            a += z * ddq[i] + w.cross(&spin);
            w += spin;
            let c = frames.rotations[i] * Vector3::new(0.0, 0.0, self.lengths[i]);
            axis[i] = z;
            omega[i] = w;
            alpha[i] = a;
            centre[i] = c;
            centre_acc[i] = acc + a.cross(&c) + w.cross(&w.cross(&c));
            previous = o;
        }
        // Backward: the force and torque (about its joint) each link's parent exerts on it.
        let mut force = Vector3::zeros();
        let mut torque = Vector3::zeros();
        let mut torques = Joints5::zeros();
        for i in (0..5).rev() {
            let inertia = Matrix3::from_diagonal_element(self.inertias[i]);
            let f_link = centre_acc[i] * self.masses[i];
            let beyond = if i < 4 {
                (frames.origins[i + 1] - frames.origins[i]).cross(&force)
            } else {
                Vector3::zeros()
            };
            torque += inertia * alpha[i] + omega[i].cross(&(inertia * omega[i])) + centre[i].cross(&f_link) + beyond;
            force += f_link;
            torques[i] = axis[i].dot(&torque);
        }
        ArmForces {
            torques,
            base_force: force,
            // Joint 1 is at the base's origin.
            base_torque: torque,
        }
    }

    /// The joint-space mass matrix M(q): column j is the torque unit q̈_j needs with nothing
    /// else moving and no gravity.
    pub fn mass_matrix(&self, frames: &LinkFrames) -> Matrix5<f64> {
        let still = BaseMotion::default();
        let mut m = Matrix5::zeros();
        for j in 0..5 {
            let mut unit = Joints5::zeros();
            unit[j] = 1.0;
            let f = self.inverse_dynamics_at(frames, &Joints5::zeros(), &unit, &still);
            m.set_column(j, &f.torques);
        }
        // Symmetric by construction up to rounding: make it exactly so for the solver.
        (m + m.transpose()) * 0.5
    }

    /// The arm's mass, its centre of mass and its inertia about that centre, in the base's
    /// frame, as if its joints were locked at q.
    pub fn locked_inertia(&self, frames: &LinkFrames) -> (f64, Vector3<f64>, Matrix3<f64>) {
        let mass: f64 = self.masses.iter().sum();
        let com = (0..5)
            .map(|i| self.centre_of_mass(frames, i) * self.masses[i])
            .fold(Vector3::zeros(), |s, c| s + c)
            / mass.max(f64::MIN_POSITIVE);
        let mut inertia = Matrix3::zeros();
        for i in 0..5 {
            let r = self.centre_of_mass(frames, i) - com;
            inertia += Matrix3::from_diagonal_element(self.inertias[i])
                + (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * self.masses[i];
        }
        (mass, com, inertia)
    }
}

#[cfg(test)]
mod tests;
