//! Seeded measurement noise: the same seed gives the same stream on every machine.

/// SplitMix64 generator with Gaussian samples (Box–Muller). Small, fast and portable, so a
/// scene's seed fixes every noise sample regardless of platform or library versions.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NoiseSource {
    state: u64,
}

impl NoiseSource {
    /// A stream for `seed`; `stream` separates independent sensors under one seed.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut s = Self {
            state: seed ^ stream.wrapping_mul(0xD1B5_4A32_D192_ED03),
        };
        s.next_u64();
        s
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    fn unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// A zero-mean Gaussian sample with standard deviation `std`.
    pub fn gaussian(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            return 0.0;
        }
        let (u1, u2) = (self.unit(), self.unit());
        std * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut n = NoiseSource::new(7, 0);
                move |_| n.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut n = NoiseSource::new(7, 0);
                move |_| n.next_u64()
            })
            .collect();
        let c: Vec<u64> = (0..4)
            .map({
                let mut n = NoiseSource::new(7, 1);
                move |_| n.next_u64()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn gaussian_has_the_requested_moments() {
        let mut n = NoiseSource::new(1, 0);
        let xs: Vec<f64> = (0..100_000).map(|_| n.gaussian(0.5)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var.sqrt() - 0.5).abs() < 0.01, "{var}");
    }
}
