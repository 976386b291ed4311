//! Kinematics of the 5-DOF welding arm: rotary, pitch, pitch, pitch, rotary.
//!
//! The arm's frame is its base on the chassis, with the chassis's axes: x forward, y left, z
//! out of the steel. At q = 0 every link stands straight out along z. Joint 1 turns the arm
//! about z; joints 2–4 pitch the links in the arm's plane about its y, positive toward its x
//! (so on a robot heading up a wall, q2 = 0 is "horizontal" as in eq. 10); joint 5 rolls the
//! torch about its own axis. Link 4 and the torch lie on one axis, so the tip is set by joints
//! 1–4 and the roll by joint 5. The task space is x = (p_x, p_y, p_z, φ, ψ): tip position,
//! the torch's pitch φ = q2 + q3 + q4 in the arm's plane (φ = π points it straight at the
//! steel) and its roll ψ = q5. These are the rapier plant's conventions, bit for bit.

use nalgebra::{Matrix5, Rotation3, SVector, Vector3};

/// Joint positions q1..q5.
pub type Joints5 = SVector<f64, 5>;
/// Task coordinates (p_x, p_y, p_z, φ, ψ).
pub type TorchPose = SVector<f64, 5>;

/// Geometry of the 5-DOF arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmGeometry {
    /// d1, the length of link 1: joint 2's height above the base, m.
    pub base_height: f64,
    /// a2, length of link 2, m.
    pub a2: f64,
    /// a3, length of link 3, m.
    pub a3: f64,
    /// a4 + torch length: from joint 4 to the torch tip along the torch axis, m.
    pub tool: f64,
    /// Joint limits (lower, upper), rad.
    pub limits: [(f64, f64); 5],
}

/// Why inverse kinematics gave up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkFailure {
    /// The best joint positions found (within limits).
    pub best: Joints5,
    /// Task-space error norm there.
    pub residual: f64,
}

impl ArmGeometry {
    /// Radial reach r (in the base's xy plane, along the arm's azimuth q1) and height z of the
    /// tip above the base.
    fn planar(&self, q: &Joints5) -> (f64, f64) {
        let (q2, q23, q234) = (q[1], q[1] + q[2], q[1] + q[2] + q[3]);
        let r = self.a2 * q2.sin() + self.a3 * q23.sin() + self.tool * q234.sin();
        let z = self.base_height + self.a2 * q2.cos() + self.a3 * q23.cos() + self.tool * q234.cos();
        (r, z)
    }

    /// Forward kinematics: the torch pose for joint positions q, in the base frame.
    pub fn forward(&self, q: &Joints5) -> TorchPose {
        let (r, z) = self.planar(q);
        let (s1, c1) = q[0].sin_cos();
        TorchPose::new(r * c1, r * s1, z, q[1] + q[2] + q[3], q[4])
    }

    /// Tip position only, in the base frame.
    pub fn tip(&self, q: &Joints5) -> Vector3<f64> {
        let x = self.forward(q);
        Vector3::new(x[0], x[1], x[2])
    }

    /// The torch's orientation in the base frame, Rz(q1)·Ry(q2 + q3 + q4)·Rz(q5): its z axis
    /// is the torch axis (toward the tip), its x and y turn with the roll.
    pub fn torch_rotation(&self, q: &Joints5) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), q[0])
            * Rotation3::from_axis_angle(&Vector3::y_axis(), q[1] + q[2] + q[3])
            * Rotation3::from_axis_angle(&Vector3::z_axis(), q[4])
    }

    /// Analytic Jacobian ∂x/∂q.
    pub fn jacobian(&self, q: &Joints5) -> Matrix5<f64> {
        let (r, z) = self.planar(q);
        let (s1, c1) = q[0].sin_cos();
        let (q23, q234) = (q[1] + q[2], q[1] + q[2] + q[3]);
        let (s234, c234) = q234.sin_cos();
        // ∂r/∂q_i and ∂z/∂q_i for the pitch joints 2–4.
        let dr = [
            z - self.base_height,
            self.a3 * q23.cos() + self.tool * c234,
            self.tool * c234,
        ];
        let dz = [-r, -(self.a3 * q23.sin() + self.tool * s234), -self.tool * s234];
        let mut j = Matrix5::zeros();
        j[(0, 0)] = -r * s1;
        j[(1, 0)] = r * c1;
        for i in 0..3 {
            j[(0, i + 1)] = c1 * dr[i];
            j[(1, i + 1)] = s1 * dr[i];
            j[(2, i + 1)] = dz[i];
            j[(3, i + 1)] = 1.0;
        }
        j[(4, 4)] = 1.0;
        j
    }

    /// Clamps q into the joint limits.
    pub fn clamp(&self, q: &Joints5) -> Joints5 {
        Joints5::from_fn(|i, _| q[i].clamp(self.limits[i].0, self.limits[i].1))
    }

    /// Damped-least-squares inverse kinematics from `q0`: Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ (x* − x),
    /// each iterate clamped into the joint limits. λ starts at `damping` and adapts as
    /// Levenberg–Marquardt's does (halved after a step that helped, doubled and the step undone
    /// after one that did not), so the steps near a singular posture stay safe and the last ones
    /// converge fast. Converges when ‖x* − x‖ < `tolerance`.
    pub fn inverse(
        &self,
        target: &TorchPose,
        q0: &Joints5,
        damping: f64,
        tolerance: f64,
    ) -> Result<Joints5, IkFailure> {
        let error_at = |q: &Joints5| {
            let mut err = target - self.forward(q);
            // Angles compare modulo 2π.
            for i in 3..5 {
                err[i] = (err[i] + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            }
            err
        };
        let mut q = self.clamp(q0);
        let mut err = error_at(&q);
        let mut lambda = damping;
        for _ in 0..200 {
            if err.norm() < tolerance {
                return Ok(q);
            }
            let j = self.jacobian(&q);
            let jjt = j * j.transpose() + Matrix5::identity() * (lambda * lambda);
            let Some(y) = jjt.lu().solve(&err) else { break };
            let next = self.clamp(&(q + j.transpose() * y));
            let next_err = error_at(&next);
            if next_err.norm() < err.norm() {
                (q, err) = (next, next_err);
                lambda = (lambda * 0.5).max(1e-9);
            } else {
                lambda *= 2.0;
                if lambda > 1e3 {
                    break;
                }
            }
        }
        let best = (q, err.norm());
        Err(IkFailure {
            best: best.0,
            residual: best.1,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arm() -> ArmGeometry {
        ArmGeometry {
            base_height: 0.10,
            a2: 0.23,
            a3: 0.27,
            tool: 0.15,
            limits: [(-3.1, 3.1), (-1.5, 2.0), (-2.6, 2.6), (-2.0, 2.0), (-3.1, 3.1)],
        }
    }

    proptest! {
        #[test]
        fn jacobian_matches_finite_differences(q in proptest::array::uniform5(-2.0..2.0f64)) {
            let (a, q) = (arm(), Joints5::from(q));
            let h = 1e-6;
            let numeric = Matrix5::from_fn(|r, c| {
                let dq = Joints5::from_fn(|i, _| if i == c { h } else { 0.0 });
                (a.forward(&(q + dq))[r] - a.forward(&(q - dq))[r]) / (2.0 * h)
            });
            prop_assert!((numeric - a.jacobian(&q)).norm() < 1e-7);
        }

        /// IK of FK returns the pose, from a start up to 0.3 rad away, within the limits.
        #[test]
        fn inverse_of_forward_returns_the_pose(
            q1 in -2.5..2.5f64, q2 in -1.0..1.5f64, q3 in 0.3..2.0f64, q4 in -1.5..1.5f64, q5 in -2.5..2.5f64,
            noise in proptest::array::uniform5(-0.3..0.3f64),
        ) {
            let a = arm();
            let q = Joints5::new(q1, q2, q3, q4, q5);
            prop_assume!(a.planar(&q).0 > 0.1);
            let target = a.forward(&q);
            let q_ik = a.inverse(&target, &(q + Joints5::from(noise)), 0.02, 1e-9).map_err(|f| TestCaseError::fail(format!("{f:?}")))?;
            prop_assert!((a.forward(&q_ik) - target).norm() < 1e-8);
            for i in 0..5 {
                prop_assert!(a.limits[i].0 <= q_ik[i] && q_ik[i] <= a.limits[i].1);
            }
        }
    }

    /// The torch's z axis runs from joint 4 to the tip, whatever the roll.
    #[test]
    fn the_torch_axis_points_from_the_wrist_to_the_tip() {
        let a = arm();
        for q in [
            Joints5::new(0.3, 1.2, 1.0, 0.9, 0.4),
            Joints5::new(-1.0, 0.2, -0.5, 1.7, -2.0),
        ] {
            let short = ArmGeometry { tool: 0.0, ..a };
            let axis = a.torch_rotation(&q) * Vector3::z();
            assert!((a.tip(&q) - short.tip(&q) - axis * a.tool).norm() < 1e-12);
        }
        // Straight out of the base at q = 0; pitched by π it points back at the steel.
        assert!((a.tip(&Joints5::zeros()) - Vector3::new(0.0, 0.0, 0.75)).norm() < 1e-12);
        let down = a.torch_rotation(&Joints5::new(0.0, 1.0, 1.0, std::f64::consts::PI - 2.0, 0.0)) * Vector3::z();
        assert!((down + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn unreachable_target_fails_with_the_best_reachable_pose() {
        let a = arm();
        let far = TorchPose::new(5.0, 0.0, 0.1, 0.0, 0.0);
        let err = a.inverse(&far, &Joints5::zeros(), 0.05, 1e-9).unwrap_err();
        assert!(err.residual > 4.0);
        assert!((0..5).all(|i| a.limits[i].0 <= err.best[i] && err.best[i] <= a.limits[i].1));
    }
}
