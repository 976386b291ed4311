//! The arm's joints 2 and 3 as a planar two-link manipulator (§3.3, eq. 10, §4.3).

use nalgebra::{Matrix2, Vector2};

/// Joint positions, velocities or torques of joints 2 and 3.
pub type Joints2 = Vector2<f64>;

/// Masses and lengths of links 2 and 3 (§4.3: m2 = 2.5 kg, m3 = 4 kg, a2 = 0.23 m,
/// a3 = 0.27 m, g = 9.8 m/s²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoLinkArm {
    /// m2, kg.
    pub m2: f64,
    /// m3, kg.
    pub m3: f64,
    /// a2, m.
    pub a2: f64,
    /// a3, m.
    pub a3: f64,
    /// g, m/s².
    pub g: f64,
}

impl TwoLinkArm {
    /// The same arm with both masses scaled by `k` (the nominal model M0 = k M, eq. 11).
    pub fn with_mass_scale(&self, k: f64) -> Self {
        Self {
            m2: self.m2 * k,
            m3: self.m3 * k,
            ..*self
        }
    }

    /// H1 = (m2+m3) a2², H2 = m3 a3², H3 = m3 a2 a3, H4 = (m2+m3) a2, H5 = m3 a3.
    fn h(&self) -> [f64; 5] {
        let m23 = self.m2 + self.m3;
        [
            m23 * self.a2 * self.a2,
            self.m3 * self.a3 * self.a3,
            self.m3 * self.a2 * self.a3,
            m23 * self.a2,
            self.m3 * self.a3,
        ]
    }

    /// M(q) of eq. (10).
    pub fn mass_matrix(&self, q: &Joints2) -> Matrix2<f64> {
        let [h1, h2, h3, _, _] = self.h();
        let c3 = q.y.cos();
        Matrix2::new(h1 + h2 + 2.0 * h3 * c3, h2 + h3 * c3, h2 + h3 * c3, h2)
    }

    /// C(q, q̇) of eq. (10): H3 sin q3 · [[−q̇3, −(q̇2 + q̇3)], [q̇2, 0]].
    pub fn coriolis(&self, q: &Joints2, dq: &Joints2) -> Matrix2<f64> {
        let [_, _, h3, _, _] = self.h();
        let k = h3 * q.y.sin();
        Matrix2::new(-k * dq.y, -k * (dq.x + dq.y), k * dq.x, 0.0)
    }

    /// G(q) of eq. (10): (H4 g cos q2 + H5 g cos(q2 + q3), H5 g cos(q2 + q3)).
    pub fn gravity(&self, q: &Joints2) -> Joints2 {
        let [_, _, _, h4, h5] = self.h();
        let c23 = (q.x + q.y).cos();
        Vector2::new(h4 * self.g * q.x.cos() + h5 * self.g * c23, h5 * self.g * c23)
    }

    /// Potential energy P = H4 g sin q2 + H5 g sin(q2 + q3), whose gradient is G.
    pub fn potential(&self, q: &Joints2) -> f64 {
        let [_, _, _, h4, h5] = self.h();
        h4 * self.g * q.x.sin() + h5 * self.g * (q.x + q.y).sin()
    }

    /// Kinetic energy ½ q̇ᵀ M q̇.
    pub fn kinetic(&self, q: &Joints2, dq: &Joints2) -> f64 {
        0.5 * dq.dot(&(self.mass_matrix(q) * dq))
    }

    /// Forward dynamics of eq. (10): q̈ = M⁻¹ (τ + d − C q̇ − G), the 2 × 2 system solved in
    /// closed form. `None` if M is singular, which it never is for positive masses and lengths.
    pub fn acceleration(&self, q: &Joints2, dq: &Joints2, tau: &Joints2, d: &Joints2) -> Option<Joints2> {
        let [h1, h2, h3, h4, h5] = self.h();
        let (s3, c3) = q.y.sin_cos();
        let (c2, c23) = (q.x.cos(), (q.x + q.y).cos());
        let (m00, m01, m11) = (h1 + h2 + 2.0 * h3 * c3, h2 + h3 * c3, h2);
        // C q̇ with C = H3 sin q3 [[−q̇3, −(q̇2 + q̇3)], [q̇2, 0]].
        let k = h3 * s3;
        let c_dq = Joints2::new(-k * dq.y * dq.x - k * (dq.x + dq.y) * dq.y, k * dq.x * dq.x);
        let g = Joints2::new(h4 * self.g * c2 + h5 * self.g * c23, h5 * self.g * c23);
        let r = tau + d - c_dq - g;
        let det = m00 * m11 - m01 * m01;
        (det != 0.0 && det.is_finite())
            .then(|| Joints2::new((m11 * r.x - m01 * r.y) / det, (m00 * r.y - m01 * r.x) / det))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rk4_step;
    use nalgebra::Vector4;
    use proptest::prelude::*;

    const PAPER: TwoLinkArm = TwoLinkArm {
        m2: 2.5,
        m3: 4.0,
        a2: 0.23,
        a3: 0.27,
        g: 9.8,
    };

    proptest! {
        /// Ṁ − 2C is skew-symmetric (Ṁ by central differences along q̇).
        #[test]
        fn m_dot_minus_two_c_is_skew(q2 in -3.0..3.0f64, q3 in -3.0..3.0f64, dq2 in -5.0..5.0f64, dq3 in -5.0..5.0f64) {
            let (q, dq) = (Vector2::new(q2, q3), Vector2::new(dq2, dq3));
            let h = 1e-6;
            let m_dot = (PAPER.mass_matrix(&(q + dq * h)) - PAPER.mass_matrix(&(q - dq * h))) / (2.0 * h);
            let n = m_dot - PAPER.coriolis(&q, &dq) * 2.0;
            prop_assert!((n + n.transpose()).norm() < 1e-6, "{n}");
        }

        /// G = ∂P/∂q.
        #[test]
        fn gravity_is_the_gradient_of_the_potential(q2 in -3.0..3.0f64, q3 in -3.0..3.0f64) {
            let q = Vector2::new(q2, q3);
            let h = 1e-6;
            let grad = Vector2::new(
                (PAPER.potential(&(q + Vector2::x() * h)) - PAPER.potential(&(q - Vector2::x() * h))) / (2.0 * h),
                (PAPER.potential(&(q + Vector2::y() * h)) - PAPER.potential(&(q - Vector2::y() * h))) / (2.0 * h),
            );
            prop_assert!((grad - PAPER.gravity(&q)).norm() < 1e-6);
        }
    }

    /// Power balance along a trajectory: dE/dt = q̇ᵀ (τ + d), checked over an RK4 run.
    #[test]
    fn power_balances() {
        let tau = |t: f64| Vector2::new(2.0 * (3.0 * t).sin(), -1.5 * t.cos());
        let dist = |t: f64| Vector2::new(0.1 * t.sin(), 0.1 * t.sin());
        let f = |t: f64, x: &Vector4<f64>| {
            let (q, dq) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
            let ddq = PAPER.acceleration(&q, &dq, &tau(t), &dist(t)).unwrap();
            Vector4::new(dq.x, dq.y, ddq.x, ddq.y)
        };
        let energy = |x: &Vector4<f64>| {
            let (q, dq) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
            PAPER.kinetic(&q, &dq) + PAPER.potential(&q)
        };
        let (h, mut x, mut work) = (1e-4, Vector4::new(1.0, 1.0, 0.0, 0.5), 0.0);
        let e0 = energy(&x);
        for k in 0..20_000 {
            let t = k as f64 * h;
            // Work of τ + d over the step by Simpson's rule on the RK4 stages' end points.
            let p0 = Vector2::new(x[2], x[3]).dot(&(tau(t) + dist(t)));
            let x_mid = rk4_step(f, t, &x, h / 2.0);
            let p_mid = Vector2::new(x_mid[2], x_mid[3]).dot(&(tau(t + h / 2.0) + dist(t + h / 2.0)));
            x = rk4_step(f, t, &x, h);
            let p1 = Vector2::new(x[2], x[3]).dot(&(tau(t + h) + dist(t + h)));
            work += h / 6.0 * (p0 + 4.0 * p_mid + p1);
        }
        let drift = energy(&x) - e0 - work;
        assert!(
            drift.abs() < 1e-6 * (1.0 + work.abs()),
            "energy {} − work {work} = {drift}",
            energy(&x) - e0
        );
    }

    #[test]
    fn paper_reference_is_cos_and_sin_with_its_derivatives() {
        let r = JointSinusoid::paper();
        for t in [0.0, 0.7, 3.0, 9.5] {
            let x = r.at(t);
            assert_eq!(x.q, Vector2::new(t.cos(), t.sin()));
            assert!((x.dq - Vector2::new(-t.sin(), t.cos())).norm() < 1e-15);
            assert!((x.ddq - Vector2::new(-t.cos(), -t.sin())).norm() < 1e-15);
        }
    }

    proptest! {
        /// The closed-form solve equals M⁻¹ (τ + d − C q̇ − G) from the matrices.
        #[test]
        fn acceleration_solves_eq_10(q in proptest::array::uniform2(-3.0..3.0f64), dq in proptest::array::uniform2(-5.0..5.0f64),
                                     tau in proptest::array::uniform2(-50.0..50.0f64)) {
            let (q, dq, tau) = (Vector2::from(q), Vector2::from(dq), Vector2::from(tau));
            let d = Vector2::new(0.1, -0.1);
            let ddq = PAPER.acceleration(&q, &dq, &tau, &d).unwrap();
            let residual = PAPER.mass_matrix(&q) * ddq + PAPER.coriolis(&q, &dq) * dq + PAPER.gravity(&q) - tau - d;
            prop_assert!(residual.norm() < 1e-9 * (1.0 + tau.norm()), "{residual}");
        }
    }

    #[test]
    fn nominal_model_scales_every_term() {
        let nominal = PAPER.with_mass_scale(0.8);
        let (q, dq) = (Vector2::new(0.3, -1.2), Vector2::new(0.7, 2.0));
        assert!((nominal.mass_matrix(&q) - PAPER.mass_matrix(&q) * 0.8).norm() < 1e-12);
        assert!((nominal.coriolis(&q, &dq) - PAPER.coriolis(&q, &dq) * 0.8).norm() < 1e-12);
        assert!((nominal.gravity(&q) - PAPER.gravity(&q) * 0.8).norm() < 1e-12);
    }
}

/// Desired joint positions, velocities and accelerations at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointReferenceSample {
    /// q_d.
    pub q: Joints2,
    /// q̇_d.
    pub dq: Joints2,
    /// q̈_d.
    pub ddq: Joints2,
}

/// A sinusoidal joint reference q_d,i = offset_i + a_i cos ω t + b_i sin ω t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSinusoid {
    /// Offsets, rad.
    pub offset: Joints2,
    /// Cosine amplitudes a_i, rad.
    pub cos: Joints2,
    /// Sine amplitudes b_i, rad.
    pub sin: Joints2,
    /// ω, rad/s.
    pub omega: f64,
}

impl JointSinusoid {
    /// §4.3: q_d = (cos t, sin t).
    pub fn paper() -> Self {
        Self {
            offset: Joints2::zeros(),
            cos: Joints2::new(1.0, 0.0),
            sin: Joints2::new(0.0, 1.0),
            omega: 1.0,
        }
    }

    /// The reference at time t.
    pub fn at(&self, t: f64) -> JointReferenceSample {
        let w = self.omega;
        let (s, c) = (w * t).sin_cos();
        let (a, b) = (self.cos, self.sin);
        JointReferenceSample {
            q: self.offset + a * c + b * s,
            dq: (b * c - a * s) * w,
            ddq: -(a * c + b * s) * (w * w),
        }
    }
}

/// One RK4 step of the arm state x = (q2, q3, q̇2, q̇3) under torque τ held over `h`, with
/// the disturbance d(t) = amplitude · sin(ω t) evaluated inside the step (at each stage).
pub fn integrate(
    arm: &TwoLinkArm,
    x: &nalgebra::Vector4<f64>,
    tau: &Joints2,
    (amplitude, omega): (Joints2, f64),
    t: f64,
    h: f64,
) -> Option<nalgebra::Vector4<f64>> {
    let f = |t: f64, x: &nalgebra::Vector4<f64>| {
        let (q, dq) = (Joints2::new(x[0], x[1]), Joints2::new(x[2], x[3]));
        let d = amplitude * (omega * t).sin();
        // A singular M (impossible for positive masses) poisons the step, which is refused below.
        let ddq = arm
            .acceleration(&q, &dq, tau, &d)
            .unwrap_or(Joints2::new(f64::NAN, f64::NAN));
        nalgebra::Vector4::new(dq.x, dq.y, ddq.x, ddq.y)
    };
    let next = crate::rk4_step(f, t, x, h);
    next.iter().all(|v| v.is_finite()).then_some(next)
}
