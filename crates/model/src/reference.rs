//! Reference trajectories for the platform (§4.1 and EQUATIONS.md §1).

use crate::platform::{Pose, Twist};

/// The reference at one instant: desired pose q_d, command (v_d, ω_d) and v̇_d.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSample {
    /// q_d = (x_d, y_d, θ_d).
    pub pose: Pose,
    /// (v_d, ω_d).
    pub twist: Twist,
    /// v̇_d, the derivative of the desired forward speed.
    pub dv_d: f64,
}

/// The model of eq. (2) driven by constant (v_d, ω_d) with offset d from `start`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantTwistPath {
    /// Start pose of the controlled point.
    pub start: Pose,
    /// (v_d, ω_d).
    pub twist: Twist,
    /// d of the reference model, m.
    pub d: f64,
    /// sin θ0 and cos θ0, cached so evaluating the path costs one `sin_cos`.
    sin_cos_th0: (f64, f64),
}

impl ConstantTwistPath {
    /// The path from `start` under constant `twist` with offset `d`.
    pub fn new(start: Pose, twist: Twist, d: f64) -> Self {
        Self {
            start,
            twist,
            d,
            sin_cos_th0: start.z.sin_cos(),
        }
    }

    /// Closed-form solution of eq. (2) for constant (v, ω): the centre moves on a circle of
    /// radius v/ω (or a line when ω = 0) and the controlled point stays d ahead of it.
    #[inline]
    pub fn pose(&self, t: f64) -> Pose {
        let (u, d) = (self.twist, self.d);
        let (s0, c0) = self.sin_cos_th0;
        let th = self.start.z + u.omega * t;
        let (s, c) = th.sin_cos();
        // Centre C = P − d (cosθ, sinθ).
        let (cx0, cy0) = (self.start.x - d * c0, self.start.y - d * s0);
        let (cx, cy) = if u.omega.abs() < 1e-12 {
            (cx0 + u.v * t * c0, cy0 + u.v * t * s0)
        } else {
            let rho = u.v / u.omega;
            (cx0 + rho * (s - s0), cy0 + rho * (c0 - c))
        };
        Pose::new(cx + d * c, cy + d * s, th)
    }
}

/// A reference trajectory, evaluated in closed form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReferenceTrajectory {
    /// The platform model under constant (v_d, ω_d): the reference the controller can
    /// actually converge on.
    Consistent(ConstantTwistPath),
    /// The paper's printed reference x_d = cos t, y_d = sin t, θ_d = t with the given
    /// (v_d, ω_d); kept for comparison, it is inconsistent with v_d = 1.5, ω_d = 1.
    Literal { twist: Twist },
}

impl ReferenceTrajectory {
    /// The reference at time t.
    pub fn at(&self, t: f64) -> ReferenceSample {
        match *self {
            Self::Consistent(path) => ReferenceSample {
                pose: path.pose(t),
                twist: path.twist,
                dv_d: 0.0,
            },
            Self::Literal { twist } => ReferenceSample {
                pose: Pose::new(t.cos(), t.sin(), t),
                twist,
                dv_d: 0.0,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{platform::kinematics, rk4_step};

    #[test]
    fn consistent_reference_matches_the_paper_closed_form() {
        // EQUATIONS.md §1: x_d = 1 + 1.5 sin t + d (cos t − 1), y_d = 1.5 (1 − cos t) + d sin t.
        let d = 0.025;
        let r = ReferenceTrajectory::Consistent(ConstantTwistPath::new(
            Pose::new(1.0, 0.0, 0.0),
            Twist::new(1.5, 1.0),
            d,
        ));
        for t in [0.0, 0.3, 1.7, 5.0, 9.99] {
            let p = r.at(t).pose;
            let x = 1.0 + 1.5 * t.sin() + d * (t.cos() - 1.0);
            let y = 1.5 * (1.0 - t.cos()) + d * t.sin();
            assert!((p.x - x).abs() < 1e-12 && (p.y - y).abs() < 1e-12 && (p.z - t).abs() < 1e-12);
        }
    }

    #[test]
    fn consistent_reference_obeys_the_model() {
        for twist in [Twist::new(1.5, 1.0), Twist::new(0.7, 0.0), Twist::new(-0.3, 2.0)] {
            let start = Pose::new(0.2, -0.4, 0.9);
            let r = ReferenceTrajectory::Consistent(ConstantTwistPath::new(start, twist, 0.05));
            let (h, mut q) = (1e-3, start);
            for k in 0..2000 {
                q = rk4_step(|_, x| kinematics(x, twist, 0.05), k as f64 * h, &q, h);
            }
            assert!((q - r.at(2.0).pose).norm() < 1e-10, "{twist:?}");
        }
    }
}
