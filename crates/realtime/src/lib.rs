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
//! Also the per-tick timing histogram (`timing`) and the thread's preemptions and page faults
//! (`usage`), which explain a late tick. Owns only the system calls and that
//! histogram; it must not decide policy for a process (the scene's deployment section does,
//! and each process applies its own settings at start).

pub mod sleep;
pub mod timing;
pub mod usage;

pub use sleep::sleep_until;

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
    set_policy(Policy::Fifo { priority })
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

/// A scheduling policy for the calling thread (and the threads it starts afterwards, which
/// inherit it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    /// The normal time-sharing scheduler at a nice value (-20 to 19; below 0 needs privilege).
    Normal {
        /// The nice value.
        nice: i32,
    },
    /// `SCHED_FIFO` at a real-time priority (1–99).
    Fifo {
        /// The priority.
        priority: i32,
    },
    /// `SCHED_RR` at a real-time priority (1–99).
    RoundRobin {
        /// The priority.
        priority: i32,
    },
}

impl std::fmt::Display for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Normal { nice } => write!(f, "SCHED_OTHER nice {nice}"),
            Self::Fifo { priority } => write!(f, "SCHED_FIFO priority {priority}"),
            Self::RoundRobin { priority } => write!(f, "SCHED_RR priority {priority}"),
        }
    }
}

fn refused(asked: String) -> Refused {
    Refused {
        asked,
        reason: std::io::Error::last_os_error().to_string(),
    }
}

/// Puts the calling thread under `policy`.
pub fn set_policy(policy: Policy) -> Result<(), Refused> {
    let asked = policy.to_string();
    let (which, priority) = match policy {
        Policy::Fifo { priority } => (libc::SCHED_FIFO, priority),
        Policy::RoundRobin { priority } => (libc::SCHED_RR, priority),
        Policy::Normal { nice } => {
            if !(-20..=19).contains(&nice) {
                return Err(Refused {
                    asked,
                    reason: "a nice value is -20 to 19".into(),
                });
            }
            let param = libc::sched_param { sched_priority: 0 };
            // SAFETY: a valid sched_param for the call; pid 0 is the calling thread.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) } != 0 {
                return Err(refused(asked));
            }
            // SAFETY: plain integers; who 0 is the calling thread (Linux nice is per thread).
            if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) } != 0 {
                return Err(refused(asked));
            }
            return Ok(());
        }
    };
    if !(1..=99).contains(&priority) {
        return Err(Refused {
            asked,
            reason: "a real-time priority is 1 to 99".into(),
        });
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: a valid sched_param for the call; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, which, &param) } == 0 {
        Ok(())
    } else {
        Err(refused(asked))
    }
}

/// Pins the calling thread (and the threads it starts afterwards) to `cpus`.
pub fn set_affinity(cpus: &[usize]) -> Result<(), Refused> {
    let asked = format!("CPU affinity {cpus:?}");
    let online = online_cpus();
    if let Some(c) = cpus.iter().find(|&&c| c >= online || c >= libc::CPU_SETSIZE as usize) {
        return Err(Refused {
            asked,
            reason: format!("no CPU {c}: this machine has CPUs 0 to {}", online.saturating_sub(1)),
        });
    }
    // SAFETY: an all-zero cpu_set_t is the empty set; CPU_SET writes within it for indices
    // below CPU_SETSIZE (checked above).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 { Ok(()) } else { Err(refused(asked)) }
}

/// The number of CPUs online.
pub fn online_cpus() -> usize {
    // SAFETY: sysconf takes a constant and returns a number.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// Locks the process's memory, present and future, so that a page fault never delays a tick.
pub fn lock_memory() -> Result<(), Refused> {
    // SAFETY: flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(refused("mlockall(MCL_CURRENT | MCL_FUTURE)".into()))
    }
}

/// Touches `kib` KiB of the calling thread's stack, so its pages are present (and, with the
/// memory locked, stay present) before the first tick needs them.
pub fn prefault_stack(kib: usize) {
    const CHUNK: usize = 16 * 1024;
    #[inline(never)]
    fn touch(chunks: usize) {
        if chunks == 0 {
            return;
        }
        let mut page = [0u8; CHUNK];
        // Through black_box the writes cannot be optimised away.
        std::hint::black_box(&mut page);
        touch(chunks - 1);
        std::hint::black_box(&page);
    }
    touch(kib.div_ceil(CHUNK / 1024));
}

/// What a process's real-time settings came to: what took effect and what the OS refused.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Applied {
    /// Settings in effect, e.g. `SCHED_FIFO priority 10`.
    pub applied: Vec<String>,
    /// Settings the OS refused, with its reason.
    pub refused: Vec<Refused>,
}

/// A process's real-time settings, applied by the process itself in its main thread before it
/// starts any other (threads inherit the policy and the affinity).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Settings {
    /// The scheduling policy; `None` keeps the inherited one.
    pub policy: Option<Policy>,
    /// The CPUs to run on; empty keeps the inherited set.
    pub cpus: Vec<usize>,
    /// `mlockall` the process.
    pub lock_memory: bool,
    /// KiB of stack to pre-fault.
    pub prefault_stack_kib: usize,
}

impl Settings {
    /// Applies every setting, each independently: a refusal does not stop the others.
    pub fn apply(&self) -> Applied {
        let mut out = Applied::default();
        let mut record = |r: Result<String, Refused>| match r {
            Ok(a) => out.applied.push(a),
            Err(e) => out.refused.push(e),
        };
        if let Some(p) = self.policy {
            record(set_policy(p).map(|()| p.to_string()));
        }
        if !self.cpus.is_empty() {
            record(set_affinity(&self.cpus).map(|()| format!("CPU affinity {:?}", self.cpus)));
        }
        if self.lock_memory {
            record(lock_memory().map(|()| "memory locked".to_string()));
        }
        if self.prefault_stack_kib > 0 {
            prefault_stack(self.prefault_stack_kib);
            out.applied
                .push(format!("{} KiB of stack pre-faulted", self.prefault_stack_kib));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_apply_independently_and_say_what_was_refused() {
        std::thread::spawn(|| {
            let cpus = online_cpus();
            let s = Settings {
                policy: Some(Policy::Normal { nice: 1 }),
                cpus: vec![cpus + 7],
                lock_memory: false,
                prefault_stack_kib: 256,
            };
            let a = s.apply();
            // A CPU that does not exist is refused by name; the rest still applies.
            assert_eq!(a.refused.len(), 1, "{a:?}");
            assert_eq!(a.refused[0].asked, format!("CPU affinity [{}]", cpus + 7));
            assert!(
                a.refused[0].reason.starts_with(&format!("no CPU {}", cpus + 7)),
                "{a:?}"
            );
            assert_eq!(
                a.applied,
                vec!["SCHED_OTHER nice 1".to_string(), "256 KiB of stack pre-faulted".into()]
            );
            // SAFETY: who 0 is this thread.
            assert_eq!(unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) }, 1);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn out_of_range_values_are_refused_before_the_system_is_asked() {
        assert_eq!(
            set_policy(Policy::Normal { nice: 30 }).unwrap_err().reason,
            "a nice value is -20 to 19"
        );
        assert!(set_policy(Policy::RoundRobin { priority: 0 }).is_err());
    }

    #[test]
    fn affinity_to_one_cpu_takes_effect() {
        std::thread::spawn(|| {
            // The first CPU this thread may run on (a container may not offer CPU 0).
            // SAFETY: an all-zero set is valid; the call fills it.
            let first = unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set);
                (0..libc::CPU_SETSIZE as usize)
                    .find(|&c| libc::CPU_ISSET(c, &set))
                    .unwrap()
            };
            set_affinity(&[first]).unwrap();
            // SAFETY: no arguments.
            let cpu = unsafe { libc::sched_getcpu() };
            assert_eq!(cpu, first as i32);
        })
        .join()
        .unwrap();
    }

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
