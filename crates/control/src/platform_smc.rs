//! Adaptive sliding-mode control of the platform with unknown centroid offset d (§3.2).

use core::fmt;

use ferroclimb_model::{
    Pose, ReferenceSample, TrackingError, Twist,
    platform::{error_dynamics, tracking_error},
};

use crate::reaching::ReachingLaw;

/// Which adaptive law updates d̂ (eq. 8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AdaptiveLaw {
    /// d̃̇ = γ (s1 ω_d sinθ_e − s2 A_ye ω_d cosθ_e + s2 A_ye ω): the law the Lyapunov
    /// function of eq. (9) actually needs (V̇ = s1 R1 + s2 R2).
    #[default]
    Derived,
    /// The law as printed, with ω_d in place of ω in the last term.
    Printed,
}

/// Gains of the adaptive platform controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformGains {
    /// R1, reaching law of s1 (the v row of Table 2).
    pub law_v: ReachingLaw,
    /// R2, reaching law of s2 (the ω row of Table 2).
    pub law_omega: ReachingLaw,
    /// γ > 0, adaptation gain (λ in eq. 9).
    pub gamma: f64,
    /// Which adaptive law.
    pub adaptive: AdaptiveLaw,
    /// Smallest |1 + A_ye x_e + A_ye d̂| accepted before the controller faults.
    pub min_denominator: f64,
    /// [lower, upper] of d̂, m: the adaptive law (eq. 8) is projected onto this physical
    /// interval (a centroid lies within the body), so d̂ never winds up whatever the error.
    pub d_hat_range: [f64; 2],
    /// k in A = arctan(k v_d y_e), s/m²: eq. 5 has k = 1. On s2 the lateral error weighs
    /// k·v_d, so it comes back at about k·v_d² per second: at the paper's 1.5 m/s in 0.4 s,
    /// at a weld's 10 mm/s in 3 h. A larger k brings it back at welding speeds.
    pub lateral_gain: f64,
}

/// Switching functions of eq. (5) and the partial derivatives of A.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlidingSurface {
    /// s1 = x_e.
    pub s1: f64,
    /// s2 = θ_e + A, A = arctan(k v_d y_e) (k = 1 in eq. 5).
    pub s2: f64,
    /// A_vd = ∂A/∂v_d = k y_e / (1 + (k v_d y_e)²).
    pub a_vd: f64,
    /// A_ye = ∂A/∂y_e = k v_d / (1 + (k v_d y_e)²).
    pub a_ye: f64,
}

impl SlidingSurface {
    /// Eq. (5) for error e, desired speed v_d and lateral gain k (1 in eq. 5; with 1 the
    /// arithmetic is eq. 5's, bit for bit).
    pub fn new(e: &TrackingError, v_d: f64, k: f64) -> Self {
        let p = k * v_d * e.y;
        let q = 1.0 + p * p;
        Self {
            s1: e.x,
            s2: e.z + p.atan(),
            a_vd: k * e.y / q,
            a_ye: k * v_d / q,
        }
    }
}

/// Why the platform controller refused to produce a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlatformFault {
    /// The denominator of eq. (7) came too close to zero (large |d̂| or x_e).
    SingularDenominator { denominator: f64, d_hat: f64 },
    /// An input or the result was not a finite number.
    NonFinite { quantity: &'static str },
}

impl fmt::Display for PlatformFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SingularDenominator { denominator, d_hat } => write!(
                f,
                "eq. 7 denominator 1 + A_ye x_e + A_ye d̂ = {denominator:e} is too close to zero (d̂ = {d_hat})"
            ),
            Self::NonFinite { quantity } => write!(f, "{quantity} is not finite"),
        }
    }
}

impl std::error::Error for PlatformFault {}

/// Everything one control step computes, for the command and for the record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformStep {
    /// (x_e, y_e, θ_e), eq. (3).
    pub error: TrackingError,
    /// s and the partials of A, eq. (5).
    pub surface: SlidingSurface,
    /// (v, ω), eq. (7).
    pub twist: Twist,
    /// d̂̇, eq. (8).
    pub d_hat_rate: f64,
    /// d̂ for the next step: d̂ + dt·d̂̇ (forward Euler), projected onto `d_hat_range`.
    pub d_hat: f64,
    /// The projection held d̂ at a bound of `d_hat_range` this step.
    pub d_hat_at_bound: bool,
}

/// Adaptive controller, eq. (7): ω first, then v, which uses it.
pub fn control(
    gains: &PlatformGains,
    e: &TrackingError,
    reference: &ReferenceSample,
    d_hat: f64,
) -> Result<(Twist, SlidingSurface), PlatformFault> {
    control_with(gains, e, e.z.sin_cos(), reference, d_hat)
}

/// Eq. (7) with sin θ_e and cos θ_e already computed.
#[inline]
fn control_with(
    gains: &PlatformGains,
    e: &TrackingError,
    (sin, cos): (f64, f64),
    reference: &ReferenceSample,
    d_hat: f64,
) -> Result<(Twist, SlidingSurface), PlatformFault> {
    let (v_d, w_d) = (reference.twist.v, reference.twist.omega);
    let sf = SlidingSurface::new(e, v_d, gains.lateral_gain);
    let denominator = 1.0 + sf.a_ye * e.x + sf.a_ye * d_hat;
    if !denominator.is_finite() {
        return Err(PlatformFault::NonFinite {
            quantity: "eq. 7 denominator",
        });
    }
    if denominator.abs() < gains.min_denominator {
        return Err(PlatformFault::SingularDenominator { denominator, d_hat });
    }
    let omega = (w_d + sf.a_vd * reference.dv_d + sf.a_ye * v_d * sin + sf.a_ye * w_d * d_hat * cos
        - gains.law_omega.rate(sf.s2))
        / denominator;
    let v = e.y * omega + v_d * cos - d_hat * w_d * sin - gains.law_v.rate(sf.s1);
    let twist = Twist::new(v, omega);
    if !twist.is_finite() {
        return Err(PlatformFault::NonFinite {
            quantity: "command (v, ω)",
        });
    }
    Ok((twist, sf))
}

/// Adaptive law, eq. (8): d̂̇ = −d̃̇.
pub fn adaptive_rate(
    gains: &PlatformGains,
    e: &TrackingError,
    sf: &SlidingSurface,
    twist: Twist,
    reference: &ReferenceSample,
) -> f64 {
    adaptive_rate_with(gains, e.z.sin_cos(), sf, twist, reference)
}

/// Eq. (8) with sin θ_e and cos θ_e already computed.
#[inline]
fn adaptive_rate_with(
    gains: &PlatformGains,
    (sin, cos): (f64, f64),
    sf: &SlidingSurface,
    twist: Twist,
    reference: &ReferenceSample,
) -> f64 {
    let w_d = reference.twist.omega;
    let last = match gains.adaptive {
        AdaptiveLaw::Derived => twist.omega,
        AdaptiveLaw::Printed => w_d,
    };
    let d_tilde_rate = gains.gamma * (sf.s1 * w_d * sin - sf.s2 * sf.a_ye * w_d * cos + sf.s2 * sf.a_ye * last);
    -d_tilde_rate
}

/// One control tick: error (eq. 3), surface (eq. 5), command (eq. 7), adaptation (eq. 8).
pub fn step(
    gains: &PlatformGains,
    pose: &Pose,
    reference: &ReferenceSample,
    d_hat: f64,
    dt: f64,
) -> Result<PlatformStep, PlatformFault> {
    if !(pose.iter().all(|c| c.is_finite())) {
        return Err(PlatformFault::NonFinite {
            quantity: "pose measurement",
        });
    }
    if !d_hat.is_finite() {
        return Err(PlatformFault::NonFinite { quantity: "d̂" });
    }
    let error = tracking_error(pose, &reference.pose);
    let sin_cos = error.z.sin_cos();
    let (twist, surface) = control_with(gains, &error, sin_cos, reference, d_hat)?;
    let d_hat_rate = adaptive_rate_with(gains, sin_cos, &surface, twist, reference);
    let free = d_hat + dt * d_hat_rate;
    // Projection: max/min rather than clamp, which panics on a reversed range.
    let [lo, hi] = gains.d_hat_range;
    let projected = free.max(lo).min(hi);
    Ok(PlatformStep {
        error,
        surface,
        twist,
        d_hat_rate,
        d_hat: projected,
        d_hat_at_bound: projected != free,
    })
}

/// ṡ along the true error dynamics (eq. 4 with the true d): ṡ1 = ẋ_e,
/// ṡ2 = θ̇_e + A_vd v̇_d + A_ye ẏ_e. Used to check the design, not by the controller.
pub fn surface_rate(
    gains: &PlatformGains,
    e: &TrackingError,
    twist: Twist,
    reference: &ReferenceSample,
    d: f64,
) -> (f64, f64) {
    let sf = SlidingSurface::new(e, reference.twist.v, gains.lateral_gain);
    let e_dot = error_dynamics(e, twist, reference.twist, d);
    (e_dot.x, e_dot.z + sf.a_vd * reference.dv_d + sf.a_ye * e_dot.y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reaching::{NewReachingLaw, ReachingLaw};
    use ferroclimb_model::{ConstantTwistPath, Pose, ReferenceTrajectory, rk4_step};
    use nalgebra::Vector4;
    use proptest::prelude::*;

    fn paper_gains(adaptive: AdaptiveLaw) -> PlatformGains {
        PlatformGains {
            law_v: ReachingLaw::New(NewReachingLaw::new(1.0, 0.89, 1.5, 1.7, 0.5, 0.5)),
            law_omega: ReachingLaw::New(NewReachingLaw::new(1.1, 0.89, 0.9, 1.6, 0.5, 0.5)),
            gamma: 0.1,
            adaptive,
            min_denominator: 1e-6,
            d_hat_range: [f64::NEG_INFINITY, f64::INFINITY],
            lateral_gain: 1.0,
        }
    }

    fn reference(v_d: f64, w_d: f64, dv_d: f64) -> ReferenceSample {
        ReferenceSample {
            pose: Pose::zeros(),
            twist: Twist::new(v_d, w_d),
            dv_d,
        }
    }

    proptest! {
        /// With d̂ = d, eq. (7) makes ṡ = R(s) exactly.
        #[test]
        fn known_offset_gives_the_reaching_law(
            xe in -1.0..1.0f64, ye in -1.0..1.0f64, the in -1.5..1.5f64,
            vd in 0.1..2.0f64, wd in -1.5..1.5f64, dvd in -0.5..0.5f64, d in 0.0..0.1f64,
            k in prop::sample::select(vec![1.0, 0.3, 7.0, 40.0]),
        ) {
            let g = PlatformGains { lateral_gain: k, ..paper_gains(AdaptiveLaw::Derived) };
            let e = TrackingError::new(xe, ye, the);
            let r = reference(vd, wd, dvd);
            let (u, sf) = control(&g, &e, &r, d).unwrap();
            let (s1_dot, s2_dot) = surface_rate(&g, &e, u, &r, d);
            prop_assert!((s1_dot - g.law_v.rate(sf.s1)).abs() < 1e-9);
            prop_assert!((s2_dot - g.law_omega.rate(sf.s2)).abs() < 1e-9);
        }

        /// With the derived adaptive law, V̇ = s1 R1(s1) + s2 R2(s2) ≤ 0 for any d̂ (eq. 9).
        #[test]
        fn lyapunov_derivative_is_non_positive(
            xe in -1.0..1.0f64, ye in -1.0..1.0f64, the in -1.5..1.5f64,
            vd in 0.1..2.0f64, wd in -1.5..1.5f64, d in 0.0..0.1f64, d_hat in -0.1..0.2f64,
            k in prop::sample::select(vec![1.0, 0.3, 7.0, 40.0]),
        ) {
            let g = PlatformGains { lateral_gain: k, ..paper_gains(AdaptiveLaw::Derived) };
            let e = TrackingError::new(xe, ye, the);
            let r = reference(vd, wd, 0.0);
            let (u, sf) = control(&g, &e, &r, d_hat).unwrap();
            let (s1_dot, s2_dot) = surface_rate(&g, &e, u, &r, d);
            let d_hat_dot = adaptive_rate(&g, &e, &sf, u, &r);
            let d_tilde = d - d_hat;
            let v_dot = sf.s1 * s1_dot + sf.s2 * s2_dot - d_tilde * d_hat_dot / g.gamma;
            let expected = sf.s1 * g.law_v.rate(sf.s1) + sf.s2 * g.law_omega.rate(sf.s2);
            prop_assert!((v_dot - expected).abs() < 1e-9, "V̇ {v_dot} expected {expected}");
            prop_assert!(v_dot <= 1e-12);
        }
    }

    proptest! {
        /// Why §4.1's d̂ does not converge to d: on any reference that obeys eq. (2), zero
        /// tracking error is an equilibrium for *any* d̂. Eq. (7) then commands (v_d, ω_d); with
        /// ω = ω_d the true d drops out of eq. (4), so the errors stay zero and eq. (8)'s d̂̇
        /// is zero. Once the transient has passed, nothing informs d̂ of d.
        #[test]
        fn zero_error_holds_whatever_the_estimate(
            vd in 0.1..2.0f64, wd in -1.5..1.5f64, dvd in -0.5..0.5f64,
            d in 0.0..0.1f64, d_hat in -0.3..0.3f64,
            k in prop::sample::select(vec![1.0, 7.0]),
        ) {
            let g = PlatformGains { lateral_gain: k, ..paper_gains(AdaptiveLaw::Derived) };
            let e = TrackingError::zeros();
            let r = reference(vd, wd, dvd);
            let (u, sf) = control(&g, &e, &r, d_hat).unwrap();
            prop_assert!((u.v - vd).abs() < 1e-12 && (u.omega - wd).abs() < 1e-12, "{u:?}");
            let e_dot = error_dynamics(&e, u, r.twist, d);
            prop_assert!(e_dot.iter().all(|x| x.abs() < 1e-12), "{e_dot:?}");
            prop_assert_eq!(adaptive_rate(&g, &e, &sf, u, &r), 0.0);
        }
    }

    /// The projection of eq. 8: d̂ never leaves its interval, says when it holds it there,
    /// and leaves a step inside the interval untouched.
    #[test]
    fn the_estimate_is_projected_onto_its_interval() {
        let free = paper_gains(AdaptiveLaw::Derived);
        let bounded = PlatformGains {
            d_hat_range: [0.05, 0.07],
            ..free
        };
        let r = reference(1.5, 1.0, 0.0);
        // Far from the reference with a long step, so d̂ leaves the narrow interval.
        let pose = Pose::new(1.0, 1.0, std::f64::consts::FRAC_PI_3);
        let a = step(&free, &pose, &r, 0.06, 0.1).unwrap();
        let b = step(&bounded, &pose, &r, 0.06, 0.1).unwrap();
        assert!(
            !(0.05..=0.07).contains(&a.d_hat),
            "the free step stays inside: {}",
            a.d_hat
        );
        let bound = if a.d_hat > 0.07 { 0.07 } else { 0.05 };
        assert_eq!((b.d_hat, b.d_hat_at_bound), (bound, true));
        assert_eq!((b.twist, b.d_hat_rate), (a.twist, a.d_hat_rate));
        let small = step(&bounded, &pose, &r, 0.06, 1e-9).unwrap();
        assert!(!small.d_hat_at_bound && small.d_hat == step(&free, &pose, &r, 0.06, 1e-9).unwrap().d_hat);
    }

    /// V decreases along a finely integrated closed loop (continuous time, derived law).
    #[test]
    fn lyapunov_function_decreases_along_the_closed_loop() {
        let g = paper_gains(AdaptiveLaw::Derived);
        let d = 0.025;
        let traj = ReferenceTrajectory::Consistent(ConstantTwistPath::new(
            Pose::new(1.0, 0.0, 0.0),
            Twist::new(1.5, 1.0),
            d,
        ));
        // State: robot pose and d̂; the reference is evaluated in closed form.
        let f = |t: f64, x: &Vector4<f64>| {
            let r = traj.at(t);
            let q = Pose::new(x[0], x[1], x[2]);
            let e = tracking_error(&q, &r.pose);
            let (u, sf) = control(&g, &e, &r, x[3]).unwrap();
            let qd = ferroclimb_model::platform::kinematics(&q, u, d);
            Vector4::new(qd.x, qd.y, qd.z, adaptive_rate(&g, &e, &sf, u, &r))
        };
        let lyapunov = |t: f64, x: &Vector4<f64>| {
            let r = traj.at(t);
            let e = tracking_error(&Pose::new(x[0], x[1], x[2]), &r.pose);
            let sf = SlidingSurface::new(&e, r.twist.v, g.lateral_gain);
            0.5 * sf.s1 * sf.s1 + 0.5 * sf.s2 * sf.s2 + (d - x[3]).powi(2) / (2.0 * g.gamma)
        };
        let h = 1e-4;
        let mut x = Vector4::new(1.0, 1.0, std::f64::consts::FRAC_PI_3, 0.06);
        let mut v_prev = lyapunov(0.0, &x);
        for k in 0..20_000 {
            x = rk4_step(f, k as f64 * h, &x, h);
            let v = lyapunov((k + 1) as f64 * h, &x);
            assert!(v <= v_prev + 1e-9, "V rose from {v_prev} to {v} at step {k}");
            v_prev = v;
        }
    }

    #[test]
    fn singular_denominator_is_a_typed_fault() {
        let g = paper_gains(AdaptiveLaw::Derived);
        // v_d = 1, y_e = 0 → A_ye = 1; x_e = 0 → denominator = 1 + d̂ = 0 at d̂ = −1.
        let e = TrackingError::new(0.0, 0.0, 0.0);
        let err = control(&g, &e, &reference(1.0, 1.0, 0.0), -1.0).unwrap_err();
        assert!(matches!(err, PlatformFault::SingularDenominator { .. }));
        assert!(err.to_string().contains("too close to zero"), "{err}");
    }

    #[test]
    fn non_finite_pose_is_refused() {
        let g = paper_gains(AdaptiveLaw::Derived);
        let r = reference(1.0, 1.0, 0.0);
        let err = step(&g, &Pose::new(f64::NAN, 0.0, 0.0), &r, 0.06, 1e-3).unwrap_err();
        assert_eq!(
            err,
            PlatformFault::NonFinite {
                quantity: "pose measurement"
            }
        );
    }

    #[test]
    fn printed_law_differs_only_off_the_reference_turn_rate() {
        let e = TrackingError::new(0.1, -0.2, 0.3);
        let r = reference(1.5, 1.0, 0.0);
        let (gd, gp) = (paper_gains(AdaptiveLaw::Derived), paper_gains(AdaptiveLaw::Printed));
        let (u, sf) = control(&gd, &e, &r, 0.06).unwrap();
        assert_ne!(adaptive_rate(&gd, &e, &sf, u, &r), adaptive_rate(&gp, &e, &sf, u, &r));
        let u_at_wd = Twist::new(u.v, r.twist.omega);
        assert_eq!(
            adaptive_rate(&gd, &e, &sf, u_at_wd, &r),
            adaptive_rate(&gp, &e, &sf, u_at_wd, &r)
        );
    }
}
