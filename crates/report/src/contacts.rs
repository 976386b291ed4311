//! What the wheels' contacts carried and spent over a physics run, per pair: the load (normal
//! force) and the share of their friction they used, over the whole run and while the
//! reference turns. The numbers behind "a skid turn spends the friction that holds the robot
//! on the wall" (docs/physics.md), from the backend's contact solver.

use std::collections::HashSet;

use ferroclimb_core::{CrossingSample, PlatformSample};
use serde::Serialize;

/// A wheel at or above this share of its friction slides (the Coulomb cone's edge, less the
/// solver's tolerance).
pub const SLIDING: f64 = 0.98;

/// Per pair (front, middle, rear) over a stretch of ticks.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairContacts {
    /// Ticks counted.
    pub ticks: usize,
    /// Mean normal force of the pair (its two wheels), N.
    pub mean_load_n: [f64; 3],
    /// The least normal force of the pair in a tick, N.
    pub least_load_n: [f64; 3],
    /// Mean share of their friction the pair's wheels used, while on the steel.
    pub mean_grip: [f64; 3],
    /// Share of ticks in which a wheel of the pair slid (`SLIDING`).
    pub sliding: [f64; 3],
}

/// The run's wheel contacts, where the backend measured them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WheelContacts {
    /// Every tick.
    pub run: PairContacts,
    /// The ticks the reference turned (ω_d ≠ 0), if any did.
    pub turning: Option<PairContacts>,
}

impl WheelContacts {
    /// From a run's crossing samples, the platform's samples telling when its reference
    /// turned; `None` if no wheel load was measured.
    pub fn compute(crossing: &[CrossingSample], platform: &[PlatformSample]) -> Option<Self> {
        if !crossing.iter().any(|s| s.wheel_load.iter().any(|l| l.is_finite())) {
            return None;
        }
        // Both records stamp a tick with the same clock reading.
        let turning: HashSet<u64> = platform
            .iter()
            .filter(|p| p.twist_d[1].abs() > 1e-9)
            .map(|p| p.t.to_bits())
            .collect();
        let while_turning: Vec<&CrossingSample> =
            crossing.iter().filter(|s| turning.contains(&s.t.to_bits())).collect();
        Some(Self {
            run: PairContacts::over(crossing.iter()),
            turning: (!while_turning.is_empty()).then(|| PairContacts::over(while_turning.into_iter())),
        })
    }
}

impl PairContacts {
    fn over<'a>(samples: impl Iterator<Item = &'a CrossingSample>) -> Self {
        let mut ticks = 0;
        let (mut load, mut least) = ([0.0; 3], [f64::INFINITY; 3]);
        let (mut grip, mut on_steel, mut slid) = ([0.0; 3], [0usize; 3], [0usize; 3]);
        for s in samples {
            ticks += 1;
            for pair in 0..3 {
                let wheels = [2 * pair, 2 * pair + 1];
                let l: f64 = wheels.iter().map(|&w| s.wheel_load[w]).sum();
                load[pair] += l;
                least[pair] = least[pair].min(l);
                let mut sliding = false;
                for w in wheels {
                    let g = s.wheel_grip[w];
                    if g.is_finite() {
                        grip[pair] += g;
                        on_steel[pair] += 1;
                        sliding |= g >= SLIDING;
                    }
                }
                slid[pair] += usize::from(sliding);
            }
        }
        let per = |x: f64, n: usize| if n == 0 { f64::NAN } else { x / n as f64 };
        Self {
            ticks,
            mean_load_n: load.map(|l| per(l, ticks)),
            least_load_n: least,
            mean_grip: std::array::from_fn(|p| per(grip[p], on_steel[p])),
            sliding: slid.map(|n| per(n as f64, ticks)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, load: [f64; 6], grip: [f64; 6]) -> CrossingSample {
        CrossingSample {
            t,
            pose: [0.0; 3],
            wheel_speed: [0.0; 6],
            leg_extension: [0.0; 3],
            magnet_gap: [0.003; 6],
            magnet_pull: [781.0; 6],
            wheel_load: load,
            wheel_grip: grip,
            phase: ferroclimb_core::trace::NO_MACHINE,
            margin: 2.0,
            lidar: f64::NAN,
        }
    }

    fn platform(t: f64, omega_d: f64) -> PlatformSample {
        PlatformSample {
            t,
            pose: [0.0; 3],
            pose_d: [0.0; 3],
            error: [0.0; 3],
            s: [0.0; 2],
            twist: [0.0; 2],
            twist_d: [0.01, omega_d],
            d_hat: 0.0,
        }
    }

    /// Two ticks straight, two turning with the front pair lightened and sliding: the turn's
    /// figures are those two ticks', the run's all four; a wheel off the steel (NaN grip)
    /// counts in the load, not in the grip.
    #[test]
    fn the_pairs_load_and_friction_use_over_the_run_and_while_turning() {
        let even = [781.0; 6];
        let crossing = [
            sample(0.0, even, [0.5; 6]),
            sample(0.001, even, [0.5; 6]),
            sample(
                0.002,
                [100.0, 100.0, 1500.0, 1500.0, 781.0, 781.0],
                [1.0, 0.99, 0.9, 0.9, 0.5, 0.5],
            ),
            sample(
                0.003,
                [0.0, 200.0, 1500.0, 1500.0, 781.0, 781.0],
                [f64::NAN, 1.0, 0.7, 0.7, 0.5, 0.5],
            ),
        ];
        let platform = [
            platform(0.0, 0.0),
            platform(0.001, 0.0),
            platform(0.002, 0.06),
            platform(0.003, 0.06),
        ];
        let c = WheelContacts::compute(&crossing, &platform).unwrap();
        let turn = c.turning.unwrap();
        assert_eq!(turn.ticks, 2);
        assert_eq!(turn.mean_load_n, [200.0, 3000.0, 1562.0]);
        assert_eq!(turn.least_load_n, [200.0, 3000.0, 1562.0]);
        assert!((turn.mean_grip[0] - (1.0 + 0.99 + 1.0) / 3.0).abs() < 1e-12);
        assert!((turn.mean_grip[1] - 0.8).abs() < 1e-12);
        assert_eq!(turn.sliding, [1.0, 0.0, 0.0]);
        assert_eq!(c.run.ticks, 4);
        assert_eq!(c.run.least_load_n[0], 200.0);
        assert_eq!(c.run.sliding, [0.5, 0.0, 0.0]);
        // Not measured: no section.
        let unmeasured = [sample(0.0, [f64::NAN; 6], [f64::NAN; 6])];
        assert_eq!(WheelContacts::compute(&unmeasured, &platform), None);
        // Never turning: the run alone.
        assert_eq!(WheelContacts::compute(&crossing, &platform[..2]).unwrap().turning, None);
    }
}
