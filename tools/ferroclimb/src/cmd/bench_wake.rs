//! `ferroclimb bench-wake`: how late this machine wakes a thread for periodic deadlines — the
//! floor under every wall-clock process's tick, whatever the framework does on top. Two waits,
//! one after the other in this process, for the same time each: `std::thread::sleep` for what
//! is left of the period at the normal policy (a naive loop, the baseline), then the wall-clock
//! processes' own wait (`ferroclimb_realtime::sleep_until` from a thread with a wall-clock
//! process's default real-time settings). For each: lateness quantiles, the ticks over 1 ms,
//! how many of those the thread was preempted in once awake (an involuntary context switch:
//! another thread took its core mid-spin) and the CPU time the hypervisor gave to someone else
//! meanwhile (steal, from `/proc/stat`). A late tick without a preemption was woken late: for
//! a normal thread, a busy core; for a `SCHED_FIFO` one, only a higher-priority thread, an
//! interrupt or the VM's vCPU not running. Then, in the same thread, a backend's wait for a
//! command that does not come, bounded by the next deadline: iceoryx2's `timed_wait` (the
//! baseline: a socket receive timeout, rounded up to scheduler ticks) against the framework's
//! `await_newest` (`ppoll` on the listener's socket). Last, the floor of any wait: a thread
//! spinning on the clock to each deadline, never asleep — a tick late there without a
//! preemption was lost to an interrupt or the vCPU not running, which no wait can avoid.

use std::time::{Duration, Instant};

use ferroclimb_realtime::{
    sleep::sleep_until,
    timing::{Histogram, Summary},
    usage::{ThreadUsage, steal_ms},
};

/// A tick later than this is counted.
const LATE_NS: u64 = 1_000_000;

/// How many of the latest ticks are listed.
const WORST: usize = 5;

/// What one wait came to.
struct Wake {
    summary: Summary,
    /// Ticks over [`LATE_NS`] in which the thread was preempted (an involuntary switch).
    late_preempted: u64,
    /// Involuntary switches over the whole wait.
    preempted: u64,
    /// CPU time stolen from this VM over the wait, all CPUs, ms (`None`: no `/proc/stat`).
    steal_ms: Option<f64>,
    /// The latest ticks: (lateness ns, s since the wait began, preempted in it).
    worst: Vec<(u64, f64, bool)>,
}

/// Involuntary context switches of the calling thread so far.
fn involuntary_switches() -> u64 {
    ThreadUsage::now().involuntary_switches
}

/// `ticks` deadlines `period` apart, each waited for by `wait`, timed.
fn measure(ticks: u64, period: Duration, wait: impl Fn(Instant)) -> Wake {
    let mut h = Histogram::new(LATE_NS);
    let (mut late_preempted, mut worst) = (0, Vec::with_capacity(WORST + 1));
    let (steal0, switches0) = (steal_ms(), involuntary_switches());
    let start = Instant::now() + period;
    let mut before = switches0;
    for k in 0..ticks {
        let deadline = start + period * u32::try_from(k).unwrap_or(u32::MAX);
        wait(deadline);
        let late = u64::try_from(Instant::now().saturating_duration_since(deadline).as_nanos()).unwrap_or(u64::MAX);
        h.record(late);
        let now = involuntary_switches();
        let switched = now > before;
        before = now;
        if late > LATE_NS && switched {
            late_preempted += 1;
        }
        if worst.len() < WORST || late > worst.last().map_or(0, |w: &(u64, f64, bool)| w.0) {
            // When, from the wait's beginning (one period before the first deadline).
            worst.push((late, (k + 1) as f64 * period.as_secs_f64(), switched));
            worst.sort_by_key(|w| std::cmp::Reverse(w.0));
            worst.truncate(WORST);
        }
    }
    Wake {
        summary: h.summary(),
        late_preempted,
        preempted: involuntary_switches() - switches0,
        steal_ms: steal0.zip(steal_ms()).map(|(a, b)| b - a),
        worst,
    }
}

/// Reads the clock until `at`: never asleep, so a late return is time the thread lost.
fn spin_until(at: Instant) {
    while Instant::now() < at {
        std::hint::spin_loop();
    }
}

/// A wall-clock backend's wait for a command that does not come (a late controller, a lost
/// wake-up): each deadline waited for on an iceoryx2 listener nobody rings, first as the
/// framework did until 2026-12-23 — iceoryx2's `timed_wait`, at most `LOST_WAKE` a time, a
/// plain sleep under 20 µs — then with the framework's own `await_newest`.
fn peer_waits(ticks: u64, period: Duration) -> Result<(Wake, Wake), String> {
    use ferroclimb::{
        bridge::{LOST_WAKE, await_newest},
        ipc::{
            ActuatorCommand, TopicSet,
            node::{listener, open_node, subscriber},
            topics::COMMAND,
        },
    };
    let e = |e: ferroclimb::ipc::IpcError| e.to_string();
    let topics = TopicSet::unique("bench-wake");
    let node = open_node("ferroclimb-bench-wake").map_err(e)?;
    let sub = subscriber::<ActuatorCommand>(&node, &topics, &COMMAND).map_err(e)?;
    let wake = listener(&node, &topics, &COMMAND).map_err(e)?;
    let timed = measure(ticks, period, |at| {
        loop {
            let left = at.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            let nap = LOST_WAKE.min(left);
            if nap < Duration::from_micros(20) || wake.timed_wait(|_| {}, nap).is_err() {
                std::thread::sleep(Duration::from_micros(50).min(left));
            }
        }
    });
    let polled = measure(ticks, period, |at| {
        let _ = await_newest(&sub, |c: &ActuatorCommand| c.seq, (0, u64::MAX), at, Some(&wake), || {});
    });
    Ok((timed, polled))
}

/// Runs the waits for `seconds` each at `period_us` and prints the table.
pub fn run(seconds: f64, period_us: u64) -> Result<(), String> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(format!("--seconds {seconds}: expected a positive number of seconds"));
    }
    if period_us == 0 {
        return Err("--period-us 0: expected a period of at least 1 µs".into());
    }
    let period = Duration::from_micros(period_us);
    let ticks = ((seconds * 1e6) / period_us as f64).round().max(1.0) as u64;
    let cpus = ferroclimb_realtime::online_cpus();
    outln!(
        "bench-wake: {ticks} deadlines {period_us} µs apart per wait ({seconds} s), {cpus} CPU{}",
        if cpus == 1 { "" } else { "s" }
    );
    // The baseline first: the wall-clock settings lock the whole process's memory.
    let baseline = std::thread::spawn(move || {
        measure(ticks, period, |at| {
            std::thread::sleep(at.saturating_duration_since(Instant::now()));
        })
    })
    .join()
    .map_err(|_| "the baseline's thread panicked")?;
    let (framework, peer, applied) = std::thread::spawn(move || {
        let rt = ferroclimb::scene::schema::Realtime::wall_clock_default();
        let applied = crate::cmd::launch::settings_of(&rt).apply();
        let framework = measure(ticks, period, sleep_until);
        (framework, peer_waits(ticks, period), applied)
    })
    .join()
    .map_err(|_| "the framework's thread panicked")?;
    let (timed, polled) = peer?;
    // At the normal policy: a SCHED_FIFO thread that never sleeps is throttled for 50 ms of
    // every second (`sched_rt_runtime_us`), measured. A late tick it was not preempted in is
    // time the machine itself did not run it.
    let spun = std::thread::spawn(move || measure(ticks, period, spin_until))
        .join()
        .map_err(|_| "the spinning thread panicked")?;
    let settings = if applied.applied.is_empty() {
        "nothing applied".to_string()
    } else {
        applied.applied.join(", ")
    };
    let us = |ns: u64| format!("{:.1}", ns as f64 / 1e3);
    outln!(
        "| wait | late p50 µs | p99 | p99.9 | max | ticks over 1 ms | of them preempted | involuntary switches | steal ms |"
    );
    outln!("|---|---|---|---|---|---|---|---|---|");
    for (name, w) in [
        ("std::thread::sleep, normal policy (baseline)".to_string(), &baseline),
        (
            format!("sleep_until, {settings} (the wall-clock processes')"),
            &framework,
        ),
        (
            "a wait for a peer that does not come, iceoryx2's timed_wait (the socket's receive timeout; the framework's until 2026-12-23)".to_string(),
            &timed,
        ),
        (
            "the same, the framework's await_newest (ppoll on the listener)".to_string(),
            &polled,
        ),
        (
            "spinning on the clock to each deadline, never asleep, normal policy (the floor of any wait: its late ticks not preempted)".to_string(),
            &spun,
        ),
    ] {
        let s = w.summary;
        outln!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |",
            us(s.p50),
            us(s.p99),
            us(s.p999),
            us(s.max),
            s.misses,
            w.late_preempted,
            w.preempted,
            w.steal_ms.map_or("-".to_string(), |v| format!("{v:.0}"))
        );
    }
    for r in &applied.refused {
        outln!("note: refused: {r}");
    }
    let ratio = |f: fn(&Summary) -> u64| f(&framework.summary) as f64 / f(&baseline.summary).max(1) as f64;
    outln!(
        "framework / baseline: p99 {:.2}×, max {:.2}×",
        ratio(|s| s.p99),
        ratio(|s| s.max)
    );
    let ratio = |f: fn(&Summary) -> u64| f(&polled.summary) as f64 / f(&timed.summary).max(1) as f64;
    outln!(
        "peer wait, ppoll / timed_wait: p99 {:.2}×, max {:.2}×",
        ratio(|s| s.p99),
        ratio(|s| s.max)
    );
    for (name, w) in [
        ("baseline", &baseline),
        ("framework", &framework),
        ("timed_wait", &timed),
        ("ppoll", &polled),
        ("spinning", &spun),
    ] {
        let list: Vec<String> = w
            .worst
            .iter()
            .map(|(ns, at, switched)| {
                format!(
                    "{} µs at {at:.3} s{}",
                    us(*ns),
                    if *switched { " (preempted)" } else { "" }
                )
            })
            .collect();
        outln!("latest ticks, {name}: {}", list.join(", "));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_deadline_is_waited_for_and_its_lateness_recorded() {
        let w = measure(50, Duration::from_micros(200), sleep_until);
        assert_eq!(w.summary.count, 50);
        // Never early: the wait ends at or after its deadline, so every lateness is ≥ 0 and
        // the worst list is sorted, latest first.
        assert!(w.worst.windows(2).all(|p| p[0].0 >= p[1].0));
        assert_eq!(w.worst.len(), WORST);
        assert!(
            w.worst
                .iter()
                .all(|(_, at, _)| *at > 0.0 && *at <= 50.0 * 200e-6 + 1e-9)
        );
    }

    #[test]
    fn a_wait_that_oversleeps_is_late_by_what_it_overslept() {
        // Every wait ends 2 ms past its deadline: each tick is over 1 ms late.
        let w = measure(5, Duration::from_micros(100), |at| {
            sleep_until(at + Duration::from_millis(2));
        });
        assert_eq!(w.summary.misses, 5);
        assert!(w.summary.p50 >= 2_000_000, "{:?}", w.summary);
    }

    #[test]
    fn a_spinning_wait_ends_at_its_deadline_not_before() {
        let period = Duration::from_micros(200);
        let begun = Instant::now();
        let w = measure(20, period, spin_until);
        assert_eq!(w.summary.count, 20);
        // The twentieth deadline is 20 periods after the start: never returned early.
        assert!(begun.elapsed() >= period * 20);
    }

    #[test]
    fn nonsense_arguments_are_refused() {
        assert!(run(0.0, 1000).unwrap_err().contains("--seconds"));
        assert!(run(f64::NAN, 1000).unwrap_err().contains("--seconds"));
        assert!(run(1.0, 0).unwrap_err().contains("--period-us"));
    }
}
