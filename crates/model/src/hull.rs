//! A rigid three-axle chassis on a cylindrical hull: the leg extensions that put every pair on
//! the steel.
//!
//! Heading at θ from the hull's circumferential direction (in its unrolled coordinates), an
//! axle a metres ahead of the chassis centre stands above the steel's tangent plane there by
//! R − √(R² − (a cos θ)²): the hull falls away along the circumference, not along its axis.
//! A leg can only raise its pair (extension ≥ 0), so the pair over the deepest point stays down
//! and the others rise by the difference.

/// How far the steel falls below the tangent plane at the chassis centre under an axle `ahead`
/// metres forward, on a hull of `radius` heading `theta` from the circumferential direction, m.
pub fn drop_under(radius: f64, theta: f64, ahead: f64) -> f64 {
    let around = (ahead * theta.cos()).abs().min(radius);
    radius - (radius * radius - around * around).sqrt()
}

/// The leg extensions (front, middle, rear) that put all three pairs on the hull, m.
pub fn leg_extensions(radius: f64, theta: f64, axles: [f64; 3]) -> [f64; 3] {
    let drops = axles.map(|a| drop_under(radius, theta, a));
    let deepest = drops.iter().copied().fold(0.0, f64::max);
    drops.map(|d| deepest - d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn around_a_3_m_hull_the_middle_pair_rises_by_the_sag_of_the_ends() {
        let e = leg_extensions(3.0, 0.0, [0.30, 0.0, -0.30]);
        assert!(e[0] == 0.0 && e[2] == 0.0, "{e:?}");
        assert!((e[1] - (3.0 - (9.0f64 - 0.09).sqrt())).abs() < 1e-12, "{e:?}");
        // Along the axis the hull is straight: nothing to raise.
        let e = leg_extensions(3.0, std::f64::consts::FRAC_PI_2, [0.30, 0.0, -0.30]);
        assert!(e.iter().all(|x| x.abs() < 1e-12), "{e:?}");
    }

    proptest! {
        #[test]
        fn extensions_are_never_negative_and_one_pair_stays_down(
            radius in 0.5..50.0f64, theta in -7.0..7.0f64,
            front in 0.05..0.5f64, middle in -0.1..0.1f64, rear in -0.5..-0.05f64,
        ) {
            let e = leg_extensions(radius, theta, [front, middle, rear]);
            prop_assert!(e.iter().all(|x| *x >= 0.0));
            prop_assert!(e.contains(&0.0));
            // Every wheel ends on the steel: drop + extension is the same for all three.
            let reach: Vec<f64> = (0..3).map(|i| drop_under(radius, theta, [front, middle, rear][i]) + e[i]).collect();
            prop_assert!((reach[0] - reach[1]).abs() < 1e-12 && (reach[1] - reach[2]).abs() < 1e-12);
        }

        #[test]
        fn the_rise_shrinks_as_the_heading_turns_toward_the_axis(radius in 1.0..50.0f64, a in 0.0..1.5f64) {
            let rise = |theta: f64| leg_extensions(radius, theta, [0.3, 0.0, -0.3])[1];
            prop_assert!(rise(a) >= rise(a + 0.05) - 1e-15);
        }
    }
}
