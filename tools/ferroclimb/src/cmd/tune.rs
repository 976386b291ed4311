//! `ferroclimb tune`: a controller's gains searched with CMA-ES (`ferroclimb_optimize`) for
//! the fastest settling that chatters no more than the scene's own gains, over the nominal
//! scene and, optionally, a robustness set of sampled scenes that must all succeed.
//!
//! The cost of a candidate is the worst over its cases (the nominal scene, then each robustness
//! sample) of
//!
//! * a fault, or a scene the loader refuses: 3 T (T the run's duration);
//! * otherwise the slowest settling time to 0.01 of the errors the run is judged on
//!   (`report::sweep::SETTLING`; one that never settles counts 1.5 T),
//! * plus T × Σ max(0, chatter / bound − 1) over the chattering measures
//!   (`report::sweep::CHATTER`: after the transient and over the whole run), each bound
//!   `--max-chatter` × the scene's own gains' value in the same case (a robustness sample
//!   with pose noise chatters more whatever the gains: its bound is the own gains' chattering
//!   under that noise, not the noiseless scene's),
//!
//! plus a penalty for leaving the parameters' box (the search runs in the unit cube, clamped
//! for the run). The scene's own gains are evaluated first and are the best until beaten.
//! Generation `g` of a seed draws the same candidates whatever the threads; `--resume`
//! continues a stopped search exactly.

use std::{
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicUsize, Ordering},
    },
    time::Instant,
};

use ferroclimb::{
    report::sweep::{CHATTER, SETTLING, SampleRow},
    scene,
};
use ferroclimb_optimize::{Cmaes, State};
use serde::{Deserialize, Serialize};

use super::{
    progress::Progress,
    sweep::{Dim, Domain, absolute_files, dims, run_text, sample_text, values},
};

/// The tune's options.
#[derive(clap::Args)]
pub(crate) struct Tune {
    /// The scene file.
    pub(crate) scene: PathBuf,
    /// The gains and their ranges, `PATH=LO..HI` as for `sweep --vary`
    /// (`controllers[new].law_v.k1=0.1..10`); several comma-separated, or repeated.
    #[arg(long, required = true)]
    pub(crate) params: Vec<String>,
    /// The run to tune (needed when the scene has several).
    #[arg(long)]
    pub(crate) run: Option<String>,
    /// Each chattering measure (HFrms of v and ω on t ≥ 2 s and over the whole run; of τ₂, τ₃
    /// on [1, 10] s) may be
    /// at most this times the scene's own gains' value.
    #[arg(long, default_value_t = 1.0)]
    pub(crate) max_chatter: f64,
    /// Bound the chattering after the transient only (t ≥ 2 s), as the paper measures it,
    /// not over the whole run: a tune may then buy speed with a violent first second.
    #[arg(long)]
    pub(crate) ignore_transient: bool,
    /// A robustness set every candidate must also pass, `NAME=LO..HI` as for `sweep`.
    #[arg(long)]
    pub(crate) robust: Vec<String>,
    /// Samples of the robustness set (drawn once, from --seed).
    #[arg(long, default_value_t = 0)]
    pub(crate) robust_samples: usize,
    /// Candidates to evaluate, at most.
    #[arg(long, default_value_t = 1500)]
    pub(crate) budget: usize,
    /// CMA-ES population per generation (default 4 + 3 ln n).
    #[arg(long)]
    pub(crate) population: Option<usize>,
    /// Seed of the search.
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// Threads (default: one per core).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/tune")]
    pub(crate) out: PathBuf,
    /// Continue the search saved in the output folder (tune_state.json).
    #[arg(long)]
    pub(crate) resume: bool,
}

/// What a search is of: saved with its state, and compared on `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Spec {
    scene: String,
    params: Vec<String>,
    run: String,
    max_chatter: f64,
    ignore_transient: bool,
    robust: Vec<String>,
    robust_samples: usize,
    seed: u64,
}

/// `tune_state.json`: the spec, the search, the best so far and the log so far.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Saved {
    spec: Spec,
    search: State,
    /// The best point of the unit cube and its cost.
    best: (Vec<f64>, f64),
    baseline: f64,
    /// The chattering bounds of each case (0: nominal).
    bounds: Vec<Vec<(String, f64)>>,
    log: Vec<String>,
}

/// The problem every worker shares.
struct Problem {
    scene: PathBuf,
    base: String,
    params: Vec<Dim>,
    run: String,
    robust: Vec<Dim>,
    robust_values: Vec<Vec<f64>>,
    duration: f64,
    /// The chattering bounds of each case (0: nominal, k: robustness sample k − 1).
    bounds: Vec<Vec<(String, f64)>>,
}

fn range(d: &Dim) -> (f64, f64) {
    match &d.domain {
        Domain::Range(lo, hi) => (*lo, *hi),
        Domain::Choice(_) => unreachable!("refused when parsed"),
    }
}

impl Problem {
    /// A point of the unit cube as the parameters' values (clamped into their ranges).
    fn physical(&self, u: &[f64]) -> Vec<f64> {
        self.params
            .iter()
            .zip(u)
            .map(|(d, &u)| {
                let (lo, hi) = range(d);
                lo + (hi - lo) * u.clamp(0.0, 1.0)
            })
            .collect()
    }

    /// The scene of case `case` (0: nominal; k: robustness sample k − 1) at `values`.
    fn text(&self, values: &[f64], case: usize) -> Result<String, String> {
        let mut all: Vec<Dim> = self.params.clone();
        let mut v = values.to_vec();
        if case > 0 {
            all.extend(self.robust.iter().cloned());
            v.extend(&self.robust_values[case - 1]);
        }
        sample_text(&self.base, &all, &v)
    }

    fn cases(&self) -> usize {
        1 + self.robust_values.len()
    }

    fn evaluate(&self, values: &[f64], case: usize) -> SampleRow {
        let rows = run_text(
            &self.scene,
            self.text(values, case),
            std::slice::from_ref(&self.run),
            case,
            values,
        );
        rows.into_iter().next().expect("one row for the one run")
    }

    /// One case's cost (see the module's doc).
    fn case_cost(&self, row: &SampleRow, case: usize) -> f64 {
        let t = self.duration;
        if row.fault.is_some() {
            return 3.0 * t;
        }
        let settle = row
            .metrics
            .iter()
            .filter(|(k, _)| SETTLING.contains(k))
            .map(|(_, v)| v.unwrap_or(1.5 * t))
            .fold(0.0, f64::max);
        let chatter: f64 = self.bounds[case]
            .iter()
            .filter_map(|(k, bound)| row.get(k).map(|v| (v / bound - 1.0).max(0.0)))
            .sum();
        settle + t * chatter
    }

    /// The cost of a point of the unit cube from its cases' costs.
    fn cost(&self, u: &[f64], case_costs: &[f64]) -> f64 {
        let outside: f64 = u.iter().map(|&x| (x - x.clamp(0.0, 1.0)).powi(2)).sum();
        case_costs.iter().copied().fold(0.0, f64::max) + self.duration * 10.0 * outside
    }
}

/// The rows of `points`, each over every case (point-major), in parallel on `threads`.
fn rows(problem: &Problem, points: &[Vec<f64>], threads: usize) -> Vec<SampleRow> {
    let cases = problem.cases();
    let jobs = points.len() * cases;
    let next = AtomicUsize::new(0);
    let results = std::sync::Mutex::new(vec![None; jobs]);
    std::thread::scope(|scope| {
        for _ in 0..threads.min(jobs) {
            scope.spawn(|| {
                loop {
                    let j = next.fetch_add(1, Ordering::SeqCst);
                    if j >= jobs {
                        return;
                    }
                    let (p, case) = (j / cases, j % cases);
                    let row = problem.evaluate(&problem.physical(&points[p]), case);
                    results.lock().expect("no worker panics holding it")[j] = Some(row);
                }
            });
        }
    });
    let rows = results.into_inner().expect("no worker panicked");
    rows.into_iter().map(|r| r.expect("every job ran")).collect()
}

/// The costs of `points` (each over every case), in parallel on `threads`.
fn costs(problem: &Problem, points: &[Vec<f64>], threads: usize) -> Vec<f64> {
    let cases = problem.cases();
    let case_costs: Vec<f64> = rows(problem, points, threads)
        .iter()
        .enumerate()
        .map(|(j, row)| problem.case_cost(row, j % cases))
        .collect();
    points
        .iter()
        .enumerate()
        .map(|(p, u)| problem.cost(u, &case_costs[p * cases..(p + 1) * cases]))
        .collect()
}

fn check_ranges(ds: &[Dim], what: &str) -> Result<(), String> {
    for d in ds {
        match &d.domain {
            Domain::Range(lo, hi) if lo < hi => {}
            Domain::Range(..) => {
                return Err(format!(
                    "{what} `{}`: a range of one value has nothing to search",
                    d.name
                ));
            }
            Domain::Choice(_) => return Err(format!("{what} `{}`: a range LO..HI, not a choice", d.name)),
        }
    }
    Ok(())
}

/// `ferroclimb tune`.
pub(crate) fn tune(o: Tune) -> Result<(), String> {
    let loaded = crate::registry().load(&o.scene).map_err(|e| e.to_string())?;
    let base = scene::expand(&loaded.scene);
    let params = dims(&o.params, &base).map_err(|e| e.replace("--vary", "--params"))?;
    check_ranges(&params, "--params")?;
    if params.iter().any(|d| d.factor) {
        return Err("--params: a gain is searched as a value, LO..HI, not as a factor (`*=`)".into());
    }
    let robust = if o.robust.is_empty() {
        Vec::new()
    } else {
        dims(&o.robust, &base).map_err(|e| e.replace("--vary", "--robust"))?
    };
    if !robust.is_empty() && o.robust_samples == 0 {
        return Err("--robust needs --robust-samples N (N ≥ 1)".into());
    }
    let all: Vec<String> = ferroclimb::plan(&loaded.scene).into_iter().map(|p| p.name).collect();
    let run = match &o.run {
        Some(r) if all.contains(r) => r.clone(),
        Some(r) => return Err(format!("--run `{r}`: the scene's runs are {}", all.join(", "))),
        None if all.len() == 1 => all[0].clone(),
        None => {
            return Err(format!(
                "--run: which run to tune? The scene's runs are {}",
                all.join(", ")
            ));
        }
    };
    let spec = Spec {
        scene: o.scene.display().to_string(),
        params: o.params.clone(),
        run: run.clone(),
        max_chatter: o.max_chatter,
        ignore_transient: o.ignore_transient,
        robust: o.robust.clone(),
        robust_samples: if robust.is_empty() { 0 } else { o.robust_samples },
        seed: o.seed,
    };
    let threads = o
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
        .max(1);
    let mut problem = Problem {
        scene: o.scene.clone(),
        base,
        run: run.clone(),
        robust_values: (0..spec.robust_samples)
            .map(|i| values(&robust, i, o.seed, None))
            .collect(),
        robust,
        duration: loaded.scene.run.duration.get(),
        bounds: Vec::new(),
        params,
    };
    // The scene's own gains, as a point of the unit cube (clamped into the ranges).
    let own: Vec<f64> = problem
        .params
        .iter()
        .map(|d| {
            let (lo, hi) = range(d);
            let x = scene::path::numbers(&problem.base, &d.paths[0]).map(|v| v[0])?;
            Ok(((x - lo) / (hi - lo)).clamp(0.0, 1.0))
        })
        .collect::<Result<_, String>>()?;
    // A combined edit that cannot apply (a robustness value at a tuned path) is refused now.
    problem.text(&problem.physical(&own), problem.cases() - 1)?;
    std::fs::create_dir_all(&o.out).map_err(|e| format!("cannot create {}: {e}", o.out.display()))?;
    let state_file = o.out.join("tune_state.json");
    let started = Instant::now();

    let (mut es, mut best, baseline, mut log) = if o.resume {
        let text = std::fs::read_to_string(&state_file)
            .map_err(|e| format!("--resume: cannot read {}: {e}", state_file.display()))?;
        let saved: Saved = serde_json::from_str(&text)
            .map_err(|e| format!("--resume: {} is not a tune's state: {e}", state_file.display()))?;
        if saved.spec != spec {
            return Err(format!(
                "--resume: {} is the state of another tune: {:?}; this one is {:?}",
                state_file.display(),
                saved.spec,
                spec
            ));
        }
        if saved.bounds.len() != problem.cases() {
            return Err(format!(
                "--resume: {} holds chattering bounds for {} case(s), this tune has {} (a state written before each robustness sample had its own)",
                state_file.display(),
                saved.bounds.len(),
                problem.cases()
            ));
        }
        problem.bounds = saved.bounds.clone();
        let es = Cmaes::from_state(&saved.search).map_err(|e| format!("--resume: {e}"))?;
        (es, saved.best, saved.baseline, saved.log)
    } else {
        // The scene's own gains: the chattering bounds of every case, and the best until beaten.
        // The whole run's measures bound the transient too, unless told otherwise.
        let transient = ["hf_rms_v", "hf_rms_omega"];
        let own_rows = rows(&problem, std::slice::from_ref(&own), threads);
        problem.bounds = own_rows
            .iter()
            .map(|row| {
                CHATTER
                    .iter()
                    .filter(|k| !(o.ignore_transient && transient.contains(k)))
                    .filter_map(|k| {
                        row.get(k)
                            .filter(|v| *v > 0.0)
                            .map(|v| (k.to_string(), o.max_chatter * v))
                    })
                    .collect()
            })
            .collect();
        let own_costs: Vec<f64> = own_rows
            .iter()
            .enumerate()
            .map(|(c, r)| problem.case_cost(r, c))
            .collect();
        let baseline = problem.cost(&own, &own_costs);
        let es = match o.population {
            Some(l) => Cmaes::with_population(&own, 0.3, o.seed, l),
            None => Cmaes::new(&own, 0.3, o.seed),
        };
        (es, (own.clone(), baseline), baseline, Vec::new())
    };

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    let mut progress = Progress::new("tune", "evaluations", o.budget);
    let names: Vec<String> = problem.params.iter().map(|d| d.name.clone()).collect();
    let header = format!("generation,evaluations,sigma,generation_best,best,{}", names.join(","));
    let mut converged = false;
    while (es.evaluations() as usize) < o.budget && !stop.load(Ordering::SeqCst) {
        if es.spread() < 1e-6 {
            converged = true;
            break;
        }
        let points = es.ask();
        let c = costs(&problem, &points, threads);
        es.tell(&points, &c);
        let (k, &generation_best) = c
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .expect("a population");
        if generation_best < best.1 {
            best = (points[k].clone(), generation_best);
        }
        log.push(format!(
            "{},{},{:?},{generation_best:?},{:?},{}",
            es.generation(),
            es.evaluations(),
            es.sigma(),
            best.1,
            problem
                .physical(&best.0)
                .iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
        ));
        let saved = Saved {
            spec: spec.clone(),
            search: es.state(),
            best: best.clone(),
            baseline,
            bounds: problem.bounds.clone(),
            log: log.clone(),
        };
        let json = serde_json::to_string_pretty(&saved).map_err(|e| e.to_string())?;
        ferroclimb::report::csv::write_atomic(&state_file, json.as_bytes()).map_err(|e| e.to_string())?;
        let csv = std::iter::once(header.clone())
            .chain(log.iter().cloned())
            .collect::<Vec<_>>()
            .join("\n")
            + "\n";
        ferroclimb::report::csv::write_atomic(&o.out.join("tune.csv"), csv.as_bytes()).map_err(|e| e.to_string())?;
        progress.update((es.evaluations() as usize).min(o.budget));
    }
    progress.finish();
    let elapsed = started.elapsed().as_secs_f64();

    // The tuned scene, and both scenes run whole (every run, so the claims compare).
    let tuned_values = problem.physical(&best.0);
    let tuned_text = sample_text(&problem.base, &problem.params, &tuned_values)?;
    let header = format!(
        "// `ferroclimb tune {}` (run `{run}`, seed {}): cost {:.4} s against the scene's {:.4} s\n",
        o.scene.display(),
        o.seed,
        best.1,
        baseline
    );
    let tuned_file = o.out.join("tuned.ron");
    ferroclimb::report::csv::write_atomic(
        &tuned_file,
        (header + &absolute_files(&tuned_text, &o.scene)).as_bytes(),
    )
    .map_err(|e| e.to_string())?;
    let tuned = crate::registry()
        .load_str(&o.scene, &tuned_text)
        .map_err(|e| format!("the tuned scene: {e}"))?;
    let whole = |l: ferroclimb::scene::LoadedScene, dir: &Path| -> Result<Vec<ferroclimb::report::Claim>, String> {
        let runs = ferroclimb::run_scene(&l.scene).map_err(|e| e.to_string())?;
        let written = super::run::write(l, dir.to_path_buf(), runs)?;
        Ok(written.claims().to_vec())
    };
    let own_claims = whole(loaded, &o.out.join("scene"))?;
    let tuned_claims = whole(tuned, &o.out.join("tuned"))?;

    outln!(
        "tune of `{}`, run `{run}`: {} parameters, population {}, {} evaluations ({} generations) in {elapsed:.1} s on {threads} threads{}",
        spec.scene,
        names.len(),
        es.lambda(),
        es.evaluations(),
        es.generation(),
        if stop.load(Ordering::SeqCst) {
            "; interrupted (--resume continues it)"
        } else if converged {
            "; converged"
        } else {
            ""
        }
    );
    outln!("cost: the scene's gains {baseline:.4} s, tuned {:.4} s", best.1);
    for (k, v) in &problem.bounds[0] {
        outln!("  bound: {k} ≤ {v:.4e}");
    }
    if problem.bounds.len() > 1 {
        outln!(
            "  (each of the {} robustness samples bounded by the scene's gains in that sample)",
            problem.bounds.len() - 1
        );
    }
    outln!("\n| parameter | scene | tuned | range |\n|---|---|---|---|");
    let own_values = problem.physical(&own);
    for ((d, a), b) in problem.params.iter().zip(&own_values).zip(&tuned_values) {
        let (lo, hi) = range(d);
        outln!("| {} | {a:.5} | {b:.5} | {lo}..{hi} |", d.name);
    }
    if !tuned_claims.is_empty() {
        outln!("\nthe scene's gains:\n{}", ferroclimb::report::table(&own_claims));
        outln!("tuned:\n{}", ferroclimb::report::table(&tuned_claims));
    }
    outln!(
        "tuned scene: {} (outputs of both in {})",
        tuned_file.display(),
        o.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn problem(bounds: Vec<Vec<(String, f64)>>) -> Problem {
        Problem {
            scene: PathBuf::new(),
            base: String::new(),
            params: Vec::new(),
            run: "new".into(),
            robust: Vec::new(),
            robust_values: Vec::new(),
            duration: 10.0,
            bounds,
        }
    }

    fn row(settle: [Option<f64>; 3], hf_v: f64, fault: bool) -> SampleRow {
        SampleRow {
            sample: 0,
            values: Vec::new(),
            run: "new".into(),
            fault: fault.then(|| "fault".to_string()),
            metrics: vec![
                ("settle_x_e", settle[0]),
                ("settle_y_e", settle[1]),
                ("settle_theta_e", settle[2]),
                ("hf_rms_v_after_2s", Some(hf_v)),
            ],
        }
    }

    #[test]
    fn a_case_costs_its_slowest_settling_plus_its_chattering_over_the_bound() {
        let p = problem(vec![
            vec![("hf_rms_v_after_2s".into(), 0.1)],
            vec![("hf_rms_v_after_2s".into(), 0.2)],
        ]);
        assert_eq!(
            p.case_cost(&row([Some(1.0), Some(2.5), Some(2.0)], 0.05, false), 0),
            2.5
        );
        // 20 % over the bound: + 0.2 T.
        let c = p.case_cost(&row([Some(1.0), Some(2.5), Some(2.0)], 0.12, false), 0);
        assert!((c - 4.5).abs() < 1e-12, "{c}");
        // The same chattering within a noisier case's own bound.
        assert_eq!(
            p.case_cost(&row([Some(1.0), Some(2.5), Some(2.0)], 0.12, false), 1),
            2.5
        );
        assert_eq!(p.case_cost(&row([Some(1.0), None, Some(2.0)], 0.05, false), 0), 15.0);
        assert_eq!(p.case_cost(&row([Some(1.0); 3], 0.05, true), 0), 30.0);
        // The worst case, and a point outside the box pays for it.
        assert_eq!(p.cost(&[0.5, 0.5], &[2.0, 3.0]), 3.0);
        assert!((p.cost(&[1.1, -0.1], &[2.0]) - 4.0).abs() < 1e-12);
    }
}
