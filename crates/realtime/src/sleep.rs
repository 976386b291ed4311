//! Waiting for a deadline without holding a core: the kernel's absolute-time sleep for all but
//! the last few microseconds, then a spin. A real-time thread that busy-waits instead is
//! throttled by the kernel once real-time threads have used 95 % of a second
//! (`sched_rt_runtime_us`), and then every real-time thread on that core stands for the rest
//! of the second: 50 ms, a watchdog trip.

use std::time::{Duration, Instant};

/// How long before the deadline the sleep ends and the spin begins: the wake-up latency of a
/// real-time thread is a few to tens of microseconds.
pub const SPIN: Duration = Duration::from_micros(30);

/// Sleeps until `at` (`CLOCK_MONOTONIC`, the clock of `Instant`): `clock_nanosleep` with
/// `TIMER_ABSTIME` to `at − SPIN` — an absolute deadline, so an interrupted or late sleep
/// never adds up — then spins for the rest.
pub fn sleep_until(at: Instant) {
    let now = Instant::now();
    if at > now + SPIN {
        let target = at - SPIN;
        // The monotonic clock now, and the same instant as an `Instant`: `target` in the
        // kernel's terms is their sum.
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes one timespec we own.
        let read = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) } == 0;
        let base = Instant::now();
        if read {
            let ahead = target.saturating_duration_since(base);
            let ns = ts.tv_nsec as u64 + u64::from(ahead.subsec_nanos());
            let abs = libc::timespec {
                tv_sec: ts.tv_sec + ahead.as_secs() as libc::time_t + (ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (ns % 1_000_000_000) as libc::c_long,
            };
            // Interrupted by a signal (EINTR): sleep again to the same absolute time.
            loop {
                // SAFETY: abs is a valid timespec; the remaining-time pointer is unused with
                // TIMER_ABSTIME and may be null.
                let rc = unsafe {
                    libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &abs, std::ptr::null_mut())
                };
                if rc != libc::EINTR {
                    break;
                }
            }
        } else {
            std::thread::sleep(target.saturating_duration_since(Instant::now()));
        }
    }
    while Instant::now() < at {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_wakes_at_the_deadline_not_before() {
        for us in [0u64, 10, 100, 1500] {
            let at = Instant::now() + Duration::from_micros(us);
            sleep_until(at);
            assert!(Instant::now() >= at, "woke before the deadline ({us} µs)");
        }
        // A deadline already past returns at once.
        let t = Instant::now();
        sleep_until(t);
        assert!(t.elapsed() < Duration::from_millis(50));
    }
}
