//! Reaching laws ṡ = R(s) for a sliding variable s.

/// Signum with sgn(0) = 0, as the paper's reaching laws need.
pub fn sgn(s: f64) -> f64 {
    if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Parameters of the new reaching law, eq. (6), one row of Table 2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewReachingLaw {
    /// k1 > 0, gain of the exponential-power term.
    pub k1: f64,
    /// k2 > 0, gain of the power term.
    pub k2: f64,
    /// k3 > 0, gain of the linear term.
    pub k3: f64,
    /// a > 1, base of the exponential term.
    pub a: f64,
    /// 0 < b < 1, exponent β of the exponential term near the surface.
    pub b: f64,
    /// 0 < α < 1, exponent of the power term.
    pub alpha: f64,
}

impl NewReachingLaw {
    /// |s| = log_a 2, where the exponent β switches from b to |s| (and a^|s| − 1 = 1).
    pub fn switch_point(&self) -> f64 {
        2f64.ln() / self.a.ln()
    }

    /// New reaching law, eq. (6): R(s) = −k1 (a^|s| − 1)^β sgn s − k2 |s|^α sgn s − k3 s,
    /// β = b below |s| = log_a 2 and β = |s| above, so R is continuous there.
    pub fn rate(&self, s: f64) -> f64 {
        let m = s.abs();
        let beta = if m < self.switch_point() { self.b } else { m };
        let sg = sgn(s);
        -self.k1 * (self.a.powf(m) - 1.0).powf(beta) * sg - self.k2 * m.powf(self.alpha) * sg - self.k3 * s
    }
}

/// A reaching law ṡ = R(s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReachingLaw {
    /// The paper's new law, eq. (6).
    New(NewReachingLaw),
    /// Constant rate, R(s) = −k sgn s: the "traditional" SMC of §4.1.
    ConstantRate { k: f64 },
    /// Exponential, R(s) = −ε sgn s − k s.
    Exponential { epsilon: f64, k: f64 },
    /// Power, R(s) = −k |s|^α sgn s.
    Power { k: f64, alpha: f64 },
}

impl ReachingLaw {
    /// R(s).
    pub fn rate(&self, s: f64) -> f64 {
        match *self {
            Self::New(law) => law.rate(s),
            Self::ConstantRate { k } => -k * sgn(s),
            Self::Exponential { epsilon, k } => -epsilon * sgn(s) - k * s,
            Self::Power { k, alpha } => -k * s.abs().powf(alpha) * sgn(s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Table 2, v row (EQUATIONS.md §1), α = 0.5.
    pub(crate) const V_ROW: NewReachingLaw = NewReachingLaw {
        k1: 1.0,
        k2: 0.89,
        k3: 1.5,
        a: 1.7,
        b: 0.5,
        alpha: 0.5,
    };

    #[test]
    fn new_law_is_continuous_at_the_switch_point() {
        let law = V_ROW;
        let p = law.switch_point();
        let eps = 1e-9;
        for sign in [1.0, -1.0] {
            let below = law.rate(sign * (p - eps));
            let above = law.rate(sign * (p + eps));
            assert!((below - above).abs() < 1e-6, "jump {below} vs {above}");
        }
    }

    #[test]
    fn laws_vanish_on_the_surface() {
        for law in [
            ReachingLaw::New(V_ROW),
            ReachingLaw::ConstantRate { k: 1.0 },
            ReachingLaw::Exponential { epsilon: 0.5, k: 2.0 },
            ReachingLaw::Power { k: 1.0, alpha: 0.5 },
        ] {
            assert_eq!(law.rate(0.0), 0.0, "{law:?}");
        }
    }

    proptest! {
        /// Every law pushes s towards the surface: s R(s) < 0 off it, and R is odd.
        #[test]
        fn laws_attract_and_are_odd(s in -20.0..20.0f64) {
            prop_assume!(s != 0.0);
            for law in [
                ReachingLaw::New(V_ROW),
                ReachingLaw::ConstantRate { k: 1.0 },
                ReachingLaw::Exponential { epsilon: 0.5, k: 2.0 },
                ReachingLaw::Power { k: 1.0, alpha: 0.5 },
            ] {
                prop_assert!(s * law.rate(s) < 0.0);
                prop_assert!((law.rate(s) + law.rate(-s)).abs() <= 1e-12 * law.rate(s).abs().max(1.0));
            }
        }

        /// The new law is at least as fast as its linear and power parts alone.
        #[test]
        fn new_law_dominates_its_parts(s in 0.0..10.0f64) {
            let r = V_ROW.rate(s).abs();
            prop_assert!(r + 1e-12 >= V_ROW.k3 * s + V_ROW.k2 * s.powf(V_ROW.alpha));
        }
    }
}
