//! How much of its friction each wheel uses: the contact solver's friction impulse on the wheel
//! against μ times its normal impulse, summed over the tick's substeps. The Coulomb cone caps the
//! friction at μ·N, so 1 is a wheel sliding on the steel; a rolling wheel uses what its drive
//! torque and the load's share need. It is what a turn spends of the friction that holds the
//! robot against gravity (docs/physics.md), measured rather than estimated; and the wheel's
//! load, its normal force, which a lift moves from one pair to another before any gap shows it.

use super::Physics;

/// A wheel with less normal impulse than this over a tick is off the steel, N·s.
const TOUCHING: f64 = 1e-9;

/// Σ|friction impulse| and Σ normal impulse of one wheel over a tick's substeps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Impulses {
    friction: f64,
    normal: f64,
}

/// The share of its friction a wheel used: |friction| / (μ·normal), NaN off the steel.
pub fn friction_use(friction: f64, normal: f64, mu: f64) -> f64 {
    if normal > TOUCHING && mu > 0.0 {
        friction / (mu * normal)
    } else {
        f64::NAN
    }
}

impl Physics {
    /// Adds the last substep's contact impulses of every wheel (FL, FR, ML, …) to `sum`.
    pub(super) fn add_wheel_impulses(&self, sum: &mut [Impulses; 6]) {
        for (i, pair) in self.pairs.iter().enumerate() {
            for (s, wheel) in pair.wheels.iter().enumerate() {
                let at = &mut sum[2 * i + s];
                for collider in self.bodies[*wheel].colliders() {
                    // The wheels collide with the environment only: every pair is steel or an
                    // obstacle.
                    for contact in self.narrow_phase.contact_pairs_with(*collider) {
                        for m in contact.solver_manifolds() {
                            for p in &m.points {
                                at.normal += f64::from(p.data.impulse);
                                at.friction += f64::from(p.data.tangent_impulse.norm());
                            }
                        }
                    }
                }
            }
        }
    }

    /// Each wheel's friction use and its load (the mean normal force over the tick of
    /// length `dt`, N) from the tick's summed impulses.
    pub(super) fn contacts_of(&self, sum: &[Impulses; 6], dt: f64) -> ([f64; 6], [f64; 6]) {
        (
            sum.map(|w| friction_use(w.friction, w.normal, self.friction)),
            sum.map(|w| w.normal / dt),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::friction_use;

    #[test]
    fn a_wheel_uses_its_friction_over_mu_times_its_load_and_none_off_the_steel() {
        assert!((friction_use(0.3, 1.0, 0.6) - 0.5).abs() < 1e-12);
        assert!((friction_use(0.6, 1.0, 0.6) - 1.0).abs() < 1e-12);
        assert!(friction_use(0.1, 0.0, 0.6).is_nan());
        assert!(friction_use(0.1, 1.0, 0.0).is_nan());
    }
}
