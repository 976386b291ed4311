//! Run metrics, defined once for every scene (docs/equations.md §3).

use rustfft::{FftPlanner, num_complex::Complex};

/// When a signal settles below a threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Settling {
    /// The smallest sample time after which |x| stays below the threshold to the end
    /// (0 if it always was).
    At(f64),
    /// Still at or above the threshold at the last sample.
    Never,
}

impl Settling {
    /// The settling time, if it settled.
    pub fn time(self) -> Option<f64> {
        match self {
            Self::At(t) => Some(t),
            Self::Never => None,
        }
    }

    /// True when it settled no later than `t`.
    pub fn within(self, t: f64) -> bool {
        matches!(self, Self::At(s) if s <= t)
    }
}

/// Settling time t(|x| < thr) over samples `x` taken at times `t`.
pub fn settling_time(t: &[f64], x: &[f64], threshold: f64) -> Settling {
    debug_assert_eq!(t.len(), x.len());
    // A NaN sample counts as not settled.
    match x.iter().rposition(|v| v.abs() >= threshold || v.is_nan()) {
        None => Settling::At(t.first().copied().unwrap_or(0.0)),
        Some(last) if last + 1 == x.len() => Settling::Never,
        Some(last) => Settling::At(t[last + 1]),
    }
}

/// Total variation TV(u) = Σ |u[k] − u[k−1]|.
pub fn total_variation(u: &[f64]) -> f64 {
    u.windows(2).map(|w| (w[1] - w[0]).abs()).sum()
}

/// HFrms(u, > f_c): RMS of u with its mean removed and every FFT bin at or below `cutoff_hz`
/// zeroed, for samples `dt` seconds apart. Computed by Parseval over the kept bins.
pub fn high_frequency_rms(u: &[f64], dt: f64, cutoff_hz: f64) -> f64 {
    let n = u.len();
    if n < 2 {
        return 0.0;
    }
    let mean = u.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = u.iter().map(|&x| Complex::new(x - mean, 0.0)).collect();
    // One planner per thread, so a sweep's thousands of runs plan each length once (planning
    // was most of a run's metrics); the plan for a length is the same either way.
    thread_local! {
        static PLANNER: std::cell::RefCell<FftPlanner<f64>> = std::cell::RefCell::new(FftPlanner::new());
    }
    let fft = PLANNER.with(|p| p.borrow_mut().plan_fft_forward(n));
    fft.process(&mut buf);
    let df = 1.0 / (n as f64 * dt);
    let power: f64 = buf
        .iter()
        .enumerate()
        .filter(|(k, _)| (*k.min(&(n - k)) as f64) * df > cutoff_hz)
        .map(|(_, c)| c.norm_sqr())
        .sum();
    (power / (n as f64 * n as f64)).sqrt()
}

/// Max |x| over samples with t ≥ `from`; `None` if there are none (a run that ended early).
pub fn max_abs_after(t: &[f64], x: &[f64], from: f64) -> Option<f64> {
    t.iter()
        .zip(x)
        .filter(|(ti, _)| **ti >= from)
        .map(|(_, v)| v.abs())
        .reduce(f64::max)
}

/// RMS of x over samples with t in [from, to]; `None` if there are none.
pub fn rms_between(t: &[f64], x: &[f64], from: f64, to: f64) -> Option<f64> {
    let (sum, n) = t
        .iter()
        .zip(x)
        .filter(|(ti, _)| **ti >= from && **ti <= to)
        .fold((0.0, 0usize), |(s, n), (_, v)| (s + v * v, n + 1));
    (n > 0).then(|| (sum / n as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn times(n: usize, dt: f64) -> Vec<f64> {
        (0..n).map(|k| k as f64 * dt).collect()
    }

    #[test]
    fn settling_time_cases() {
        let t = times(5, 1.0);
        assert_eq!(settling_time(&t, &[0.0, 0.0, 0.0, 0.0, 0.0], 0.1), Settling::At(0.0));
        assert_eq!(settling_time(&t, &[1.0, 0.5, 0.05, 0.2, 0.01], 0.1), Settling::At(4.0));
        assert_eq!(settling_time(&t, &[1.0, 0.05, 0.0, 0.0, 0.2], 0.1), Settling::Never);
        assert_eq!(
            settling_time(&t, &[1.0, -0.5, 0.05, -0.05, 0.01], 0.1),
            Settling::At(2.0)
        );
        // A NaN sample never counts as settled.
        assert_eq!(
            settling_time(&t, &[0.0, f64::NAN, 0.0, 0.0, 0.0], 0.1),
            Settling::At(2.0)
        );
    }

    #[test]
    fn high_frequency_rms_separates_a_fast_tone_from_a_slow_one() {
        let dt = 1e-3;
        let t = times(10_000, dt);
        let slow: Vec<f64> = t.iter().map(|t| (2.0 * std::f64::consts::PI * 5.0 * t).sin()).collect();
        let fast: Vec<f64> = t
            .iter()
            .map(|t| 0.3 * (2.0 * std::f64::consts::PI * 200.0 * t).sin())
            .collect();
        let both: Vec<f64> = slow.iter().zip(&fast).map(|(a, b)| a + b + 7.0).collect();
        assert!(high_frequency_rms(&slow, dt, 50.0) < 1e-9);
        // RMS of a sine of amplitude A is A/√2; the slow tone and the offset are removed.
        let hf = high_frequency_rms(&both, dt, 50.0);
        assert!((hf - 0.3 / 2f64.sqrt()).abs() < 1e-9, "{hf}");
    }

    #[test]
    fn windows_pick_the_right_samples() {
        let t = times(11, 0.1);
        let x: Vec<f64> = t.iter().map(|t| if *t < 0.45 { 10.0 } else { 2.0 }).collect();
        assert_eq!(max_abs_after(&t, &x, 0.5), Some(2.0));
        assert!((rms_between(&t, &x, 0.5, 1.0).unwrap() - 2.0).abs() < 1e-12);
        assert_eq!(max_abs_after(&t, &x, 5.0), None);
        assert_eq!(rms_between(&t, &x, 5.0, 6.0), None);
    }

    proptest! {
        #[test]
        fn total_variation_of_a_monotone_signal_is_its_range(mut u in proptest::collection::vec(-10.0..10.0f64, 2..50)) {
            u.sort_by(f64::total_cmp);
            let range = u[u.len() - 1] - u[0];
            prop_assert!((total_variation(&u) - range).abs() < 1e-9);
        }

        /// Settled means: every later sample below, and the sample before (if any) not.
        #[test]
        fn settling_time_is_the_last_crossing(x in proptest::collection::vec(-1.0..1.0f64, 1..60), thr in 0.05..0.9f64) {
            let t = times(x.len(), 1.0);
            match settling_time(&t, &x, thr) {
                Settling::At(ts) => {
                    let j = ts as usize;
                    prop_assert!(x[j..].iter().all(|v| v.abs() < thr));
                    if j > 0 { prop_assert!(x[j - 1].abs() >= thr); }
                }
                Settling::Never => prop_assert!(x[x.len() - 1].abs() >= thr),
            }
        }
    }
}
