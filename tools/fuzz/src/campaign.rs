//! A campaign: mutated inputs through one target, every panic caught, every input timed, a hang
//! stopped by a watchdog, every refusal's message judged.

use std::{
    collections::BTreeMap,
    panic::{AssertUnwindSafe, catch_unwind},
    path::PathBuf,
    sync::{
        Arc, Mutex,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

use crate::mutate::{Rng, mutate};

/// A parser that takes outside input.
pub trait Target {
    /// Its name on the command line and in reports.
    fn name(&self) -> &'static str;
    /// Valid inputs to start from.
    fn corpus(&self) -> Vec<Vec<u8>>;
    /// Tokens of its grammar, inserted and repeated by the mutator.
    fn dictionary(&self) -> Vec<Vec<u8>>;
    /// One input: `Ok` if it was taken, `Err(message)` with what the user would read if it
    /// was refused.
    fn run(&mut self, input: &[u8]) -> Result<(), String>;
    /// Whether a refusal says clearly what was wrong (the rule differs per target).
    fn clear(&self, message: &str) -> Result<(), String>;
}

/// What went wrong with one input, kept to be replayed.
#[derive(Clone, Debug)]
pub struct Finding {
    /// The input.
    pub input: Vec<u8>,
    /// The panic message, or the unclear refusal and why it is unclear.
    pub what: String,
}

/// The outcome of a campaign.
#[derive(Clone, Debug, Default)]
pub struct Report {
    /// Target name.
    pub target: &'static str,
    /// Inputs run.
    pub inputs: u64,
    /// Inputs taken.
    pub accepted: u64,
    /// Inputs refused with a message.
    pub refused: u64,
    /// Inputs that panicked (at most 20 kept).
    pub panics: Vec<Finding>,
    /// Panics in all.
    pub panic_count: u64,
    /// Refusals whose message is not clear (at most 20 kept).
    pub unclear: Vec<Finding>,
    /// Unclear refusals in all.
    pub unclear_count: u64,
    /// Time per input: median, p99, max.
    pub median: Duration,
    /// 99th percentile.
    pub p99: Duration,
    /// Slowest input.
    pub max: Duration,
    /// Wall time of the campaign.
    pub wall: Duration,
    /// Distinct refusal messages, with their digits blanked (so "line 3" and "line 4" count once),
    /// and how often each came.
    pub refusals: BTreeMap<String, u64>,
}

impl Report {
    /// No panic, no hang (a hang never returns), every refusal clear.
    pub fn clean(&self) -> bool {
        self.panic_count == 0 && self.unclear_count == 0
    }
}

thread_local! {
    static PANIC: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// Watches the input in flight; past `hang` it writes the input to `hang_dir` and ends the
/// process (a hang cannot be caught like a panic).
struct Watchdog {
    started_ns: Arc<AtomicU64>,
    input: Arc<Mutex<Vec<u8>>>,
    stop: Arc<AtomicBool>,
    epoch: Instant,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watchdog {
    fn start(target: &'static str, hang: Duration, hang_dir: PathBuf) -> Self {
        let started_ns = Arc::new(AtomicU64::new(0));
        let input = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, i, st) = (started_ns.clone(), input.clone(), stop.clone());
        let epoch = Instant::now();
        let thread = std::thread::spawn(move || {
            while !st.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(20));
                let at = s.load(Ordering::Relaxed);
                if at == 0 {
                    continue;
                }
                let running = epoch.elapsed().saturating_sub(Duration::from_nanos(at));
                if running > hang {
                    let path = hang_dir.join(format!("fuzz-hang-{target}.bin"));
                    let bytes = i.lock().map(|b| b.clone()).unwrap_or_default();
                    let _ = std::fs::write(&path, &bytes);
                    eprintln!(
                        "error: {target}: an input ran for more than {} ms (a hang); it is in {}",
                        hang.as_millis(),
                        path.display()
                    );
                    std::process::exit(3);
                }
            }
        });
        Self {
            started_ns,
            input,
            stop,
            epoch,
            thread: Some(thread),
        }
    }

    fn begin(&self, input: &[u8]) {
        if let Ok(mut b) = self.input.lock() {
            b.clear();
            b.extend_from_slice(input);
        }
        // Never 0: 0 means "nothing in flight".
        self.started_ns
            .store((self.epoch.elapsed().as_nanos() as u64).max(1), Ordering::Relaxed);
    }

    fn end(&self) {
        self.started_ns.store(0, Ordering::Relaxed);
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Digits blanked, so refusals that differ only in a number count as one kind.
fn shape(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(160));
    let mut last_digit = false;
    for c in message.chars().take(160) {
        if c.is_ascii_digit() {
            if !last_digit {
                out.push('#');
            }
            last_digit = true;
        } else {
            out.push(c);
            last_digit = false;
        }
    }
    out
}

/// Runs `inputs` mutated inputs (seeded by `seed`) through `target`. The corpus itself goes
/// first, unmutated, and must be accepted — a target that refuses its own valid inputs tests
/// nothing.
pub fn campaign(target: &mut dyn Target, inputs: u64, seed: u64, hang: Duration, hang_dir: PathBuf) -> Report {
    let corpus = target.corpus();
    let dictionary = target.dictionary();
    let mut report = Report {
        target: target.name(),
        ..Report::default()
    };
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let message = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        PANIC.with(|p| *p.borrow_mut() = Some(format!("{message}{at}")));
    }));
    let watchdog = Watchdog::start(target.name(), hang, hang_dir);
    let mut rng = Rng::new(seed);
    let mut times = Vec::with_capacity(inputs as usize);
    let t0 = Instant::now();
    for k in 0..inputs {
        let input = match corpus.get(k as usize) {
            Some(valid) => valid.clone(),
            None => {
                let base = &corpus[rng.below(corpus.len())];
                mutate(&mut rng, base, &corpus, &dictionary)
            }
        };
        watchdog.begin(&input);
        let start = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| target.run(&input)));
        times.push(start.elapsed());
        watchdog.end();
        report.inputs += 1;
        match outcome {
            Ok(Ok(())) => report.accepted += 1,
            Ok(Err(message)) => {
                if (k as usize) < corpus.len() {
                    report.unclear_count += 1;
                    report.unclear.push(Finding {
                        input: input.clone(),
                        what: format!("a valid input of the corpus was refused: {message}"),
                    });
                }
                report.refused += 1;
                *report.refusals.entry(shape(&message)).or_default() += 1;
                if let Err(why) = target.clear(&message) {
                    report.unclear_count += 1;
                    if report.unclear.len() < 20 {
                        report.unclear.push(Finding {
                            input,
                            what: format!("{why}: {}", message.chars().take(300).collect::<String>()),
                        });
                    }
                }
            }
            Err(_) => {
                report.panic_count += 1;
                let what = PANIC.with(|p| p.borrow_mut().take()).unwrap_or_default();
                if report.panics.len() < 20 {
                    report.panics.push(Finding { input, what });
                }
            }
        }
    }
    report.wall = t0.elapsed();
    drop(watchdog);
    std::panic::set_hook(previous);
    times.sort();
    if let Some(&max) = times.last() {
        report.median = times[times.len() / 2];
        report.p99 = times[(times.len() * 99 / 100).min(times.len() - 1)];
        report.max = max;
    }
    report
}

/// The table row of a report.
pub fn row(r: &Report) -> String {
    format!(
        "| {} | {} | {} | {} | {} | 0 | {} | {:.1} | {:.1} | {:.1} | {} | {:.1} |",
        r.target,
        r.inputs,
        r.accepted,
        r.refused,
        r.panic_count,
        r.unclear_count,
        r.median.as_secs_f64() * 1e6,
        r.p99.as_secs_f64() * 1e6,
        r.max.as_secs_f64() * 1e3,
        r.refusals.len(),
        r.wall.as_secs_f64(),
    )
}

/// The table's header.
pub const HEADER: &str = "| target | inputs | accepted | refused | panics | hangs | unclear refusals | median µs | p99 µs | max ms | kinds of refusal | wall s |\n|---|---|---|---|---|---|---|---|---|---|---|---|";

#[cfg(test)]
mod tests {
    use super::*;

    /// Takes "ok", refuses anything else, panics on a '!'.
    struct Toy;

    impl Target for Toy {
        fn name(&self) -> &'static str {
            "toy"
        }
        fn corpus(&self) -> Vec<Vec<u8>> {
            vec![b"ok".to_vec()]
        }
        fn dictionary(&self) -> Vec<Vec<u8>> {
            vec![b"!".to_vec()]
        }
        fn run(&mut self, input: &[u8]) -> Result<(), String> {
            if input.contains(&b'!') {
                panic!("a bang");
            }
            if input == b"ok" {
                Ok(())
            } else {
                Err(format!("not ok: {} bytes", input.len()))
            }
        }
        fn clear(&self, message: &str) -> Result<(), String> {
            if message.contains("1 bytes") {
                Err("singular".into())
            } else {
                Ok(())
            }
        }
    }

    #[test]
    fn panics_and_unclear_refusals_are_counted_and_kept() {
        let r = campaign(&mut Toy, 3000, 5, Duration::from_secs(10), std::env::temp_dir());
        assert_eq!(r.inputs, 3000);
        assert_eq!(r.accepted + r.refused + r.panic_count, 3000);
        assert!(r.panic_count > 0, "the mutator inserts the dictionary's '!'");
        assert!(r.panics[0].what.starts_with("a bang at "), "{:?}", r.panics[0].what);
        assert!(r.panics[0].input.contains(&b'!'));
        assert!(r.unclear_count > 0 && r.unclear[0].what.starts_with("singular: not ok: 1 bytes"));
        assert!(!r.clean());
        // Refusals differing only in a number are one kind.
        assert!(r.refusals.contains_key("not ok: # bytes"));
    }
}
