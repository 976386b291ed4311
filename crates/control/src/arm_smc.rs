//! Sliding-mode control of arm joints 2 and 3 with an optional CNN compensator (§3.3–3.5).

use core::fmt;

use ferroclimb_model::arm::{JointReferenceSample, Joints2, TwoLinkArm};

use crate::cnn::{CnnCompensator, CnnError};

/// Gains of the arm controller, eq. (27).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmGains {
    /// Λ = diag(λ2, λ3) of s = ė + Λ e.
    pub lambda: Joints2,
    /// β, linear reaching gain.
    pub beta: f64,
    /// η, switching gain (η s/‖s‖).
    pub eta: f64,
    /// The nominal model M0, C0, G0 (eq. 11–12).
    pub nominal: TwoLinkArm,
    /// Largest |τ_i| accepted, N·m; beyond it the controller faults instead of commanding it.
    pub torque_limit: f64,
}

/// Everything one arm control step computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmStep {
    /// e = q − q_d (eq. 13).
    pub e: Joints2,
    /// ė = q̇ − q̇_d (eq. 14).
    pub de: Joints2,
    /// s = ė + Λ e (eq. 15).
    pub s: Joints2,
    /// V_D, the compensator's output (0 without one).
    pub v_d: Joints2,
    /// τ, eq. (27).
    pub tau: Joints2,
}

/// Why the arm controller refused to command a torque.
#[derive(Clone, Debug, PartialEq)]
pub enum ArmFault {
    /// A measurement or the result is not finite.
    NonFinite { quantity: &'static str },
    /// The compensator diverged or failed.
    Cnn(CnnError),
    /// The torque exceeds the limit.
    TorqueLimit { tau: f64, limit: f64 },
}

impl fmt::Display for ArmFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { quantity } => write!(f, "{quantity} is not finite"),
            Self::Cnn(e) => write!(f, "{e}"),
            Self::TorqueLimit { tau, limit } => write!(f, "torque {tau:e} N·m is beyond the ±{limit} N·m limit"),
        }
    }
}

impl std::error::Error for ArmFault {}

/// One tick, in the order of docs/equations.md §2: e, ė, s → push e into the CNN's history →
/// forward → τ (eq. 27) → gradient step with this sample's s.
pub fn step(
    gains: &ArmGains,
    q: &Joints2,
    dq: &Joints2,
    reference: &JointReferenceSample,
    compensator: Option<&mut CnnCompensator>,
    dt: f64,
) -> Result<ArmStep, ArmFault> {
    if !(q.iter().chain(dq.iter()).all(|v| v.is_finite())) {
        return Err(ArmFault::NonFinite {
            quantity: "joint measurement",
        });
    }
    let e = q - reference.q;
    let de = dq - reference.dq;
    let s = de + gains.lambda.component_mul(&e);
    let (v_d, learner) = match compensator {
        Some(cnn) => {
            cnn.push_error(e.as_slice());
            let out = cnn.compensate().map_err(ArmFault::Cnn)?;
            (Joints2::new(out[0], out[1]), Some(cnn))
        }
        None => (Joints2::zeros(), None),
    };
    let norm = s.norm();
    let unit = if norm > 0.0 { s / norm } else { Joints2::zeros() };
    let inner = v_d - reference.ddq + s * gains.beta + unit * gains.eta + gains.lambda.component_mul(&de);
    let tau = -(gains.nominal.mass_matrix(q) * inner);
    if tau.iter().any(|t| !t.is_finite()) {
        return Err(ArmFault::NonFinite { quantity: "torque" });
    }
    if let Some(&t) = tau.iter().find(|t| t.abs() > gains.torque_limit) {
        return Err(ArmFault::TorqueLimit {
            tau: t,
            limit: gains.torque_limit,
        });
    }
    if let Some(cnn) = learner {
        cnn.learn(s.as_slice(), dt).map_err(ArmFault::Cnn)?;
    }
    Ok(ArmStep { e, de, s, v_d, tau })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ferroclimb_model::arm::JointSinusoid;

    const TRUE: TwoLinkArm = TwoLinkArm {
        m2: 2.5,
        m3: 4.0,
        a2: 0.23,
        a3: 0.27,
        g: 9.8,
    };

    fn gains(eta: f64) -> ArmGains {
        ArmGains {
            lambda: Joints2::new(10.0, 10.0),
            beta: 100.0,
            eta,
            nominal: TRUE.with_mass_scale(0.8),
            torque_limit: 1e4,
        }
    }

    /// With an exact model (M0 = M, no disturbance) and V_D = 0, eq. (27) gives
    /// ṡ = F − β s − η s/‖s‖ with F = M⁻¹ (−C q̇ − G): what the CNN has to learn is F.
    #[test]
    fn exact_model_gives_the_designed_surface_dynamics() {
        let g = ArmGains {
            nominal: TRUE,
            ..gains(1.0)
        };
        let r = JointSinusoid::paper().at(0.4);
        let (q, dq) = (Joints2::new(0.7, 1.3), Joints2::new(-0.5, 0.8));
        let out = step(&g, &q, &dq, &r, None, 1e-3).unwrap();
        let ddq = TRUE.acceleration(&q, &dq, &out.tau, &Joints2::zeros()).unwrap();
        let s_dot = (ddq - r.ddq) + g.lambda.component_mul(&out.de);
        let f = TRUE
            .mass_matrix(&q)
            .lu()
            .solve(&(-TRUE.coriolis(&q, &dq) * dq - TRUE.gravity(&q)))
            .unwrap();
        let expected = f - out.s * g.beta - out.s / out.s.norm() * g.eta;
        assert!((s_dot - expected).norm() < 1e-9, "{s_dot} vs {expected}");
    }

    #[test]
    fn torque_limit_and_non_finite_inputs_are_faults() {
        let r = JointSinusoid::paper().at(0.0);
        let small = ArmGains {
            torque_limit: 1.0,
            ..gains(1.0)
        };
        let err = step(&small, &Joints2::new(2.0, 2.0), &Joints2::zeros(), &r, None, 1e-3).unwrap_err();
        assert!(matches!(err, ArmFault::TorqueLimit { .. }), "{err}");
        let err = step(
            &gains(1.0),
            &Joints2::new(f64::NAN, 0.0),
            &Joints2::zeros(),
            &r,
            None,
            1e-3,
        )
        .unwrap_err();
        assert_eq!(err.to_string(), "joint measurement is not finite");
    }
}
