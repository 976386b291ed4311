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

/// Waits until `fd` is readable or `timeout` has passed, whichever comes first: `Some(true)` if
/// readable, `Some(false)` at the timeout (or a signal), `None` if the fd cannot be polled.
/// `ppoll`'s timeout is a high-resolution timer, kept to the microsecond for a real-time
/// thread; a socket's receive timeout (`SO_RCVTIMEO`, what iceoryx2 0.10's `timed_wait` sets)
/// is rounded up to whole scheduler ticks — up to 4 ms at this kernel's HZ = 250 — so a wait
/// for a wake-up that never comes overran its deadline by that much.
pub fn wait_readable(fd: std::os::fd::RawFd, timeout: Duration) -> Option<bool> {
    let mut poll = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one pollfd we own, a valid timespec, no signal mask.
    let rc = unsafe { libc::ppoll(&mut poll, 1, &ts, std::ptr::null()) };
    match rc {
        0 => Some(false),
        1.. if poll.revents & libc::POLLNVAL != 0 => None,
        1.. => Some(poll.revents & libc::POLLIN != 0),
        _ if std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR) => Some(false),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use std::{io::Write, os::fd::AsRawFd};

    use super::*;

    #[test]
    fn a_readable_fd_is_seen_at_once_and_a_silent_one_waits_its_timeout() {
        let (mut a, b) = std::os::unix::net::UnixStream::pair().unwrap();
        let t = Instant::now();
        assert_eq!(wait_readable(b.as_raw_fd(), Duration::from_millis(20)), Some(false));
        assert!(t.elapsed() >= Duration::from_millis(20));
        a.write_all(b"x").unwrap();
        assert_eq!(wait_readable(b.as_raw_fd(), Duration::from_secs(10)), Some(true));
    }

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
