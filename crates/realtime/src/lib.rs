//! Real-time scheduling for the threads that keep a wall-clock deadline: the drive adapter's
//! tick, the emulated drives, the wall-clock bridges. On a loaded 2-core machine a thread at
//! the default policy can wait tens of milliseconds for a core, which a drive's communication
//! timeout (100 ms) or a watchdog of a few ticks does not forgive; `SCHED_FIFO` at a low
//! real-time priority takes the core from every normal thread as soon as it wakes.
//!
//! Best effort: without the privilege (`CAP_SYS_NICE`, e.g. not root) the thread stays as it
//! was and the caller is told why. The kernel's real-time throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) keeps a runaway real-time thread
//! from locking the machine; the threads this is meant for sleep between ticks.
//!
//! Owns only the system calls; it must not decide policy for a whole process (the launcher
//! does that from the scene's deployment section).

/// The real-time priority these threads use by default: low among real-time priorities (1–99),
/// so anything the operator runs at a higher one still comes first.
pub const DEFAULT_PRIORITY: i32 = 10;

/// Why the calling thread could not be made real-time.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Refused {
    /// What was asked, e.g. `SCHED_FIFO priority 10`.
    pub asked: String,
    /// The system's answer, e.g. `Operation not permitted (os error 1)`.
    pub reason: String,
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} refused: {}", self.asked, self.reason)
    }
}

impl std::error::Error for Refused {}

/// Puts the calling thread under `SCHED_FIFO` at `priority` (1–99).
pub fn fifo_this_thread(priority: i32) -> Result<(), Refused> {
    let asked = format!("SCHED_FIFO priority {priority}");
    if !(1..=99).contains(&priority) {
        return Err(Refused {
            asked,
            reason: "a real-time priority is 1 to 99".into(),
        });
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param for the duration of the call; pid 0 is the
    // calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(Refused {
            asked,
            reason: std::io::Error::last_os_error().to_string(),
        })
    }
}

/// [`fifo_this_thread`] at [`DEFAULT_PRIORITY`], logging a refusal once per thread at `debug`
/// (a refusal is the normal case for an unprivileged user). Returns whether it took effect.
pub fn try_fifo_this_thread(who: &str) -> bool {
    match fifo_this_thread(DEFAULT_PRIORITY) {
        Ok(()) => true,
        Err(e) => {
            tracing::debug!(thread = who, "{e}; it keeps the default scheduler");
            false
        }
    }
}

/// The calling thread's scheduling policy (`libc::SCHED_*`).
pub fn policy_of_this_thread() -> i32 {
    // SAFETY: no arguments but the pid; 0 is the calling thread.
    unsafe { libc::sched_getscheduler(0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_priority_outside_the_range_is_refused_with_the_reason() {
        let e = fifo_this_thread(0).unwrap_err();
        assert_eq!(
            e.to_string(),
            "SCHED_FIFO priority 0 refused: a real-time priority is 1 to 99"
        );
        assert!(fifo_this_thread(100).is_err());
    }

    #[test]
    fn the_thread_is_real_time_exactly_when_the_call_says_so() {
        // In a thread of its own, so the test harness's threads keep their policy.
        std::thread::spawn(|| {
            let granted = fifo_this_thread(DEFAULT_PRIORITY).is_ok();
            assert_eq!(policy_of_this_thread() == libc::SCHED_FIFO, granted);
        })
        .join()
        .unwrap();
    }
}
