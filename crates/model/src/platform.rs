//! The six-wheel differential platform as a kinematic unicycle with centroid offset d (§3.1).

use nalgebra::Vector3;

/// Platform pose q = (x, y, θ): position of the controlled point and heading.
pub type Pose = Vector3<f64>;

/// Unicycle command (v, ω): forward speed in m/s and yaw rate in rad/s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Twist {
    /// v, forward speed of the geometric centre, m/s.
    pub v: f64,
    /// ω, yaw rate, rad/s.
    pub omega: f64,
}

impl Twist {
    /// A twist from its two components.
    pub const fn new(v: f64, omega: f64) -> Self {
        Self { v, omega }
    }

    /// True when both components are finite.
    pub fn is_finite(&self) -> bool {
        self.v.is_finite() && self.omega.is_finite()
    }
}

/// Kinematics, eq. (2): q̇ = (v cosθ − d ω sinθ, v sinθ + d ω cosθ, ω).
pub fn kinematics(q: &Pose, u: Twist, d: f64) -> Pose {
    let (sin, cos) = q.z.sin_cos();
    Vector3::new(u.v * cos - d * u.omega * sin, u.v * sin + d * u.omega * cos, u.omega)
}

/// One classical RK4 step of eq. (2) with (v, ω) held over `h`: the same stages as
/// [`crate::rk4_step`] on [`kinematics`], but since θ̇ = ω is constant the stage headings are
/// θ, θ + hω/2 (twice) and θ + hω, and their sines and cosines come from one `sin_cos` of
/// θ and one of hω/2 by angle addition.
#[inline]
pub fn kinematics_rk4_step(q: &Pose, u: Twist, d: f64, h: f64) -> Pose {
    let (s0, c0) = q.z.sin_cos();
    let (sd, cd) = (0.5 * h * u.omega).sin_cos();
    let (s1, c1) = (s0 * cd + c0 * sd, c0 * cd - s0 * sd);
    let (s2, c2) = (s1 * cd + c1 * sd, c1 * cd - s1 * sd);
    let rate = |s: f64, c: f64| (u.v * c - d * u.omega * s, u.v * s + d * u.omega * c);
    let (k1, k2, k4) = (rate(s0, c0), rate(s1, c1), rate(s2, c2));
    // k3 = k2: the stage-2 and stage-3 headings are equal and the rate depends on θ only.
    Pose::new(
        q.x + (k1.0 + 4.0 * k2.0 + k4.0) * (h / 6.0),
        q.y + (k1.1 + 4.0 * k2.1 + k4.1) * (h / 6.0),
        q.z + u.omega * h,
    )
}

/// Residual of the non-holonomic constraint, eq. (1): ẏ cosθ − ẋ sinθ − d θ̇ (zero on eq. 2).
pub fn nonholonomic_residual(q: &Pose, q_dot: &Pose, d: f64) -> f64 {
    let (sin, cos) = q.z.sin_cos();
    q_dot.y * cos - q_dot.x * sin - d * q_dot.z
}

/// Tracking error in the robot frame, eq. (3): (x_e, y_e, θ_e).
pub type TrackingError = Vector3<f64>;

/// Tracking error, eq. (3): x_e = cosθ (x_d−x) + sinθ (y_d−y), y_e = −sinθ (x_d−x) + cosθ (y_d−y),
/// θ_e = θ_d − θ taken the short way round ([`short_way`]): a heading measured from the body's
/// axis (a physics backend's, a drive's) comes in (−π, π], while the reference's turns on past
/// ±π, so the plain difference jumps by 2π where the robot heads along −x.
pub fn tracking_error(q: &Pose, q_d: &Pose) -> TrackingError {
    let (sin, cos) = q.z.sin_cos();
    let (dx, dy) = (q_d.x - q.x, q_d.y - q.y);
    Vector3::new(cos * dx + sin * dy, -sin * dx + cos * dy, short_way(q_d.z - q.z))
}

/// An angle difference in [−π, π], the same direction as `a` modulo 2π. Within that range it is
/// `a` itself, bit for bit.
pub fn short_way(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (-PI..=PI).contains(&a) {
        a
    } else {
        a - TAU * (a / TAU).round()
    }
}

/// Error dynamics, eq. (4), for a reference driven by (v_d, ω_d) through the same model:
/// ẋ_e = ω y_e + v_d cosθ_e − v − d ω_d sinθ_e,
/// ẏ_e = −ω x_e + v_d sinθ_e + d ω_d cosθ_e − d ω,
/// θ̇_e = ω_d − ω.
pub fn error_dynamics(e: &TrackingError, u: Twist, u_d: Twist, d: f64) -> TrackingError {
    let (sin, cos) = e.z.sin_cos();
    Vector3::new(
        u.omega * e.y + u_d.v * cos - u.v - d * u_d.omega * sin,
        -u.omega * e.x + u_d.v * sin + d * u_d.omega * cos - d * u.omega,
        u_d.omega - u.omega,
    )
}

/// Differential drive geometry: wheel radius r and half-track b (both in m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffDrive {
    /// r, wheel radius, m.
    pub wheel_radius: f64,
    /// b, half the distance between the left and right wheels, m.
    pub half_track: f64,
}

impl DiffDrive {
    /// Wheel angular speeds (left, right) in rad/s for a unicycle command:
    /// ω_L = (v − b ω)/r, ω_R = (v + b ω)/r.
    pub fn wheel_speeds(&self, u: Twist) -> (f64, f64) {
        let (r, b) = (self.wheel_radius, self.half_track);
        ((u.v - b * u.omega) / r, (u.v + b * u.omega) / r)
    }

    /// The unicycle command produced by wheel speeds (left, right) in rad/s.
    pub fn twist(&self, left: f64, right: f64) -> Twist {
        let (r, b) = (self.wheel_radius, self.half_track);
        Twist::new(r * (right + left) / 2.0, r * (right - left) / (2.0 * b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rk4_step;
    use proptest::prelude::*;

    fn closed_form_error(t: f64, q0: Pose, qd0: Pose, u: Twist, u_d: Twist, d: f64) -> TrackingError {
        // Integrate robot and reference finely, then apply eq. (3).
        let h = 1e-4;
        let n = (t / h).round() as usize;
        let (mut q, mut qd) = (q0, qd0);
        for k in 0..n {
            let tk = k as f64 * h;
            q = rk4_step(|_, x| kinematics(x, u, d), tk, &q, h);
            qd = rk4_step(|_, x| kinematics(x, u_d, d), tk, &qd, h);
        }
        tracking_error(&q, &qd)
    }

    proptest! {
        #[test]
        fn kinematics_satisfies_the_nonholonomic_constraint(
            x in -5.0..5.0f64, y in -5.0..5.0f64, th in -4.0..4.0f64,
            v in -2.0..2.0f64, w in -2.0..2.0f64, d in -0.2..0.2f64,
        ) {
            let q = Pose::new(x, y, th);
            let q_dot = kinematics(&q, Twist::new(v, w), d);
            prop_assert!(nonholonomic_residual(&q, &q_dot, d).abs() < 1e-12);
        }

        /// Eq. (4) against central finite differences of eq. (3) along eq. (2) trajectories.
        #[test]
        fn error_dynamics_match_finite_differences(
            x in -2.0..2.0f64, y in -2.0..2.0f64, th in -3.0..3.0f64,
            xd in -2.0..2.0f64, yd in -2.0..2.0f64, thd in -3.0..3.0f64,
            v in -2.0..2.0f64, w in -2.0..2.0f64, vd in -2.0..2.0f64, wd in -2.0..2.0f64,
            d in -0.2..0.2f64,
        ) {
            let (q0, qd0) = (Pose::new(x, y, th), Pose::new(xd, yd, thd));
            let (u, u_d) = (Twist::new(v, w), Twist::new(vd, wd));
            // Central differences: truncation error O(h²), rounding O(ε/h).
            let h = 1e-4;
            // Step both systems back and forth by h with RK4 from the same point.
            let fwd = closed_form_error(h, q0, qd0, u, u_d, d);
            let back = closed_form_error(h, q0, qd0, Twist::new(-v, -w), Twist::new(-vd, -wd), d);
            let mut numeric = (fwd - back) / (2.0 * h);
            // θ_e's two sides of ±π are the same heading.
            numeric.z = short_way(fwd.z - back.z) / (2.0 * h);
            let analytic = error_dynamics(&tracking_error(&q0, &qd0), u, u_d, d);
            prop_assert!((numeric - analytic).norm() < 1e-6, "numeric {numeric} analytic {analytic}");
        }

        /// The short way round keeps the direction, stays within ±π, and leaves an angle
        /// already there as it is.
        #[test]
        fn the_short_way_round_is_the_same_direction(a in -40.0..40.0f64) {
            let w = short_way(a);
            prop_assert!((-std::f64::consts::PI..=std::f64::consts::PI).contains(&w), "{w}");
            prop_assert!((w.sin() - a.sin()).abs() < 1e-12 && (w.cos() - a.cos()).abs() < 1e-12);
            if a.abs() <= std::f64::consts::PI {
                prop_assert_eq!(w.to_bits(), a.to_bits());
            }
        }

        /// A robot heading just short of +π with its reference just past it (or a heading
        /// measured as −π + ε): the heading error is the small angle between them.
        #[test]
        fn the_heading_error_across_pi_is_small(eps in 1e-6..0.1f64, past in 1e-6..0.1f64) {
            let pi = std::f64::consts::PI;
            let e = tracking_error(&Pose::new(0.0, 0.0, -pi + eps), &Pose::new(0.0, 0.0, pi + past));
            prop_assert!((e.z - (past - eps)).abs() < 1e-9, "{}", e.z);
            let e = tracking_error(&Pose::new(0.0, 0.0, pi - eps), &Pose::new(0.0, 0.0, -pi + past));
            prop_assert!((e.z - (past + eps)).abs() < 1e-9, "{}", e.z);
        }

        #[test]
        fn specialised_rk4_equals_the_generic_one(
            x in -5.0..5.0f64, y in -5.0..5.0f64, th in -4.0..4.0f64,
            v in -2.0..2.0f64, w in -20.0..20.0f64, d in -0.2..0.2f64, h in 1e-4..0.05f64,
        ) {
            let q = Pose::new(x, y, th);
            let u = Twist::new(v, w);
            let generic = rk4_step(|_, p| kinematics(p, u, d), 0.0, &q, h);
            let special = kinematics_rk4_step(&q, u, d, h);
            prop_assert!((generic - special).norm() < 1e-14 * (1.0 + q.norm()), "{generic} vs {special}");
        }

        #[test]
        fn wheel_speeds_round_trip(v in -2.0..2.0f64, w in -3.0..3.0f64) {
            let drive = DiffDrive { wheel_radius: 0.05, half_track: 0.15 };
            let (l, r) = drive.wheel_speeds(Twist::new(v, w));
            let back = drive.twist(l, r);
            prop_assert!((back.v - v).abs() < 1e-12 && (back.omega - w).abs() < 1e-12);
        }
    }
}
