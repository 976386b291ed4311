//! What the calling thread went through between two instants: how often another thread took
//! its core (involuntary context switches) and how often it waited for a page (faults), from
//! `getrusage(RUSAGE_THREAD)`; and the CPU time the hypervisor gave to other guests (steal).
//! A late tick is explained by these or, without them, by a late wake-up.

/// The calling thread's counters so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ThreadUsage {
    /// Times another thread took the core from this one.
    pub involuntary_switches: u64,
    /// Page faults served without I/O.
    pub minor_faults: u64,
    /// Page faults that waited for I/O.
    pub major_faults: u64,
}

impl ThreadUsage {
    /// The calling thread's counters now; zeros if the kernel will not say (never on Linux).
    pub fn now() -> Self {
        let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: getrusage writes one rusage we own; RUSAGE_THREAD is the calling thread.
        if unsafe { libc::getrusage(libc::RUSAGE_THREAD, usage.as_mut_ptr()) } != 0 {
            return Self::default();
        }
        // SAFETY: written by the successful call above.
        let u = unsafe { usage.assume_init() };
        let n = |v: libc::c_long| u64::try_from(v).unwrap_or(0);
        Self {
            involuntary_switches: n(u.ru_nivcsw),
            minor_faults: n(u.ru_minflt),
            major_faults: n(u.ru_majflt),
        }
    }

    /// What happened between `earlier` and `self`.
    pub fn since(&self, earlier: &Self) -> Self {
        Self {
            involuntary_switches: self.involuntary_switches.saturating_sub(earlier.involuntary_switches),
            minor_faults: self.minor_faults.saturating_sub(earlier.minor_faults),
            major_faults: self.major_faults.saturating_sub(earlier.major_faults),
        }
    }

    /// Page faults of both kinds.
    pub fn faults(&self) -> u64 {
        self.minor_faults + self.major_faults
    }
}

/// The machine's stolen CPU time so far, all CPUs, in ms (`/proc/stat`); `None` where the
/// kernel does not report it.
pub fn steal_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    // cpu user nice system idle iowait irq softirq steal ...
    let ticks: f64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then(|| ticks * 1000.0 / hz as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn touching_fresh_pages_counts_faults_on_this_thread() {
        let before = ThreadUsage::now();
        // 4 MiB never touched before: at least one fault per 4 KiB page.
        let mut block = vec![0u8; 4 << 20];
        for i in (0..block.len()).step_by(4096) {
            block[i] = 1;
        }
        std::hint::black_box(&block);
        let d = ThreadUsage::now().since(&before);
        assert!(d.faults() >= 256, "{d:?}");
    }

    #[test]
    fn counters_never_go_backwards() {
        let a = ThreadUsage::now();
        let b = ThreadUsage::now();
        assert_eq!(a.since(&b).involuntary_switches, 0);
        assert!(b.involuntary_switches >= a.involuntary_switches);
    }
}
