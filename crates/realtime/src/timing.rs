//! Tick timing as data: a histogram of per-tick durations with fixed buckets (recording never
//! allocates), its quantiles, and the ticks that missed their deadline.
//!
//! Buckets are log-linear, as in HdrHistogram: values below 16 ns have a bucket each; above,
//! each power of two is split into 16 buckets, so a quantile is reported within 1/16 (6 %) of
//! the true value, rounded up to its bucket's upper end, and never above the true maximum.

/// Sub-buckets per power of two.
const SUB: usize = 16;
/// Buckets for values up to 2^64 ns.
const BUCKETS: usize = (64 - 3) * SUB;

/// A histogram of nanosecond durations and the count above a deadline.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Histogram {
    buckets: Vec<u32>,
    count: u64,
    max: u64,
    deadline_ns: u64,
    misses: u64,
}

/// A histogram's summary, ns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Summary {
    /// Values recorded.
    pub count: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest value.
    pub max: u64,
    /// Values above the deadline.
    pub misses: u64,
}

fn index(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let exponent = 63 - v.leading_zeros() as usize; // ≥ 4
    let sub = ((v >> (exponent - 4)) & (SUB as u64 - 1)) as usize;
    (exponent - 3) * SUB + sub
}

/// The largest value that falls in bucket `i`.
fn upper(i: usize) -> u64 {
    if i < SUB {
        return i as u64;
    }
    let (group, sub) = (i / SUB, i % SUB);
    let exponent = group + 3;
    let base = (SUB as u64 + sub as u64) << (exponent - 4);
    base.saturating_add((1u64 << (exponent - 4)) - 1)
}

impl Histogram {
    /// An empty histogram; a value above `deadline_ns` counts as a miss.
    pub fn new(deadline_ns: u64) -> Self {
        Self {
            buckets: vec![0; BUCKETS],
            count: 0,
            max: 0,
            deadline_ns,
            misses: 0,
        }
    }

    /// Counts values above `deadline_ns` as misses from now on.
    pub fn set_deadline(&mut self, deadline_ns: u64) {
        self.deadline_ns = deadline_ns;
    }

    /// Records one duration.
    pub fn record(&mut self, ns: u64) {
        let b = &mut self.buckets[index(ns)];
        *b = b.saturating_add(1);
        self.count += 1;
        self.max = self.max.max(ns);
        if ns > self.deadline_ns {
            self.misses += 1;
        }
    }

    /// The value at or below which a fraction `q` of the values lie (the bucket's upper end,
    /// at most the maximum); 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.buckets.iter().enumerate() {
            seen += u64::from(n);
            if seen >= rank {
                return upper(i).min(self.max);
            }
        }
        self.max
    }

    /// Count, p50, p99, p99.9, max and misses.
    pub fn summary(&self) -> Summary {
        Summary {
            count: self.count,
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
            p999: self.quantile(0.999),
            max: self.max,
            misses: self.misses,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quantiles_of_a_known_distribution_are_within_a_bucket() {
        let mut h = Histogram::new(1_000_000);
        for v in 1..=10_000u64 {
            h.record(v * 100); // 100 ns to 1 ms
        }
        let s = h.summary();
        assert_eq!((s.count, s.max, s.misses), (10_000, 1_000_000, 0));
        for (q, exact) in [(0.5, 500_000.0), (0.99, 990_000.0), (0.999, 999_000.0)] {
            let got = h.quantile(q) as f64;
            assert!(
                got >= exact && got <= exact * (1.0 + 1.0 / 16.0),
                "q {q}: {got} for {exact}"
            );
        }
        h.record(2_000_000);
        assert_eq!(h.summary().misses, 1);
        assert_eq!(Histogram::new(1).summary(), Summary::default());
    }

    proptest! {
        #[test]
        fn every_value_falls_in_a_bucket_whose_range_holds_it(v in any::<u64>()) {
            let i = index(v);
            prop_assert!(i < BUCKETS);
            prop_assert!(upper(i) >= v);
            prop_assert!(i == 0 || upper(i - 1) < v);
        }
    }
}
