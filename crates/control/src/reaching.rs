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

/// Parameters of the new reaching law, eq. (6), one row of Table 2. Built with
/// [`NewReachingLaw::new`], which caches ln a so the tick computes no logarithm.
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
    /// ln a, cached.
    ln_a: f64,
}

/// x^e, with the common e = 1/2 as a square root (several times cheaper than `powf`).
#[inline]
fn pow(x: f64, e: f64) -> f64 {
    if e == 0.5 { x.sqrt() } else { x.powf(e) }
}

impl NewReachingLaw {
    /// A law from one row of Table 2.
    pub fn new(k1: f64, k2: f64, k3: f64, a: f64, b: f64, alpha: f64) -> Self {
        Self {
            k1,
            k2,
            k3,
            a,
            b,
            alpha,
            ln_a: a.ln(),
        }
    }

    /// |s| = log_a 2, where the exponent β switches from b to |s| (and a^|s| − 1 = 1).
    pub fn switch_point(&self) -> f64 {
        std::f64::consts::LN_2 / self.ln_a
    }

    /// New reaching law, eq. (6): R(s) = −k1 (a^|s| − 1)^β sgn s − k2 |s|^α sgn s − k3 s,
    /// β = b below |s| = log_a 2 and β = |s| above, so R is continuous there.
    #[inline]
    pub fn rate(&self, s: f64) -> f64 {
        let m = s.abs();
        if m == 0.0 {
            return 0.0;
        }
        // a^|s| as exp(|s| ln a); |s| < log_a 2 is |s| ln a < ln 2.
        let x = m * self.ln_a;
        let beta = if x < std::f64::consts::LN_2 { self.b } else { m };
        let sg = sgn(s);
        -self.k1 * pow(x.exp_m1(), beta) * sg - self.k2 * pow(m, self.alpha) * sg - self.k3 * s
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

    /// Table 2, v row (docs/equations.md §1), α = 0.5.
    fn v_row() -> NewReachingLaw {
        NewReachingLaw::new(1.0, 0.89, 1.5, 1.7, 0.5, 0.5)
    }

    #[test]
    fn new_law_is_continuous_at_the_switch_point() {
        let law = v_row();
        let p = law.switch_point();
        let eps = 1e-9;
        for sign in [1.0, -1.0] {
            let below = law.rate(sign * (p - eps));
            let above = law.rate(sign * (p + eps));
            assert!((below - above).abs() < 1e-6, "jump {below} vs {above}");
        }
    }

    #[test]
    fn new_law_matches_its_literal_formula() {
        let law = v_row();
        for s in [-3.0, -0.8, -1e-6, 1e-9, 0.3, 0.999, 1.4, 5.0] {
            let m: f64 = f64::abs(s);
            let beta = if m < 2f64.ln() / law.a.ln() { law.b } else { m };
            let literal =
                -law.k1 * (law.a.powf(m) - 1.0).powf(beta) * sgn(s) - law.k2 * m.powf(law.alpha) * sgn(s) - law.k3 * s;
            // exp_m1 is more accurate than a^|s| − 1 for tiny |s|: allow the literal its error.
            let r = law.rate(s);
            assert!(
                (r - literal).abs() <= 1e-6 * literal.abs().max(1e-12),
                "s = {s}: {r} vs {literal}"
            );
        }
    }

    #[test]
    fn laws_vanish_on_the_surface() {
        for law in [
            ReachingLaw::New(v_row()),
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
                ReachingLaw::New(v_row()),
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
            let law = v_row();
            let r = law.rate(s).abs();
            prop_assert!(r + 1e-12 >= law.k3 * s + law.k2 * s.powf(law.alpha));
        }
    }
}
