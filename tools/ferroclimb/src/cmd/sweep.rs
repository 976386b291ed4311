//! `ferroclimb sweep`: the scene run again and again with values drawn from ranges (Monte
//! Carlo) or on a grid, every sample a full run, in parallel on every core; a CSV of every
//! run, the success rate and distributions, the worst sample as a scene that reruns it, and a
//! scatter plot per varied value.
//!
//! A sample is the *expanded* scene's text with numbers replaced at their paths
//! (`ferroclimb_scene::path`), read back through the loader: a drawn value the scene does not
//! allow is refused with its reason and counts as a failed sample, never as silent garbage.
//! Sample `i` draws from its own seeded stream (`NoiseSource::new(seed, i)`), so the numbers
//! do not depend on the number of threads or on which thread ran it.

use std::{
    path::{Path, PathBuf},
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicUsize, Ordering},
        mpsc,
    },
    time::Instant,
};

use super::progress::Progress;
use ferroclimb::{
    model::noise::NoiseSource,
    report::{
        self,
        sweep::{SampleRow, Summary},
    },
    scene::{
        self,
        path::{Change, ScenePath},
    },
};

/// Names that stand for paths of the expanded scene.
const ALIASES: [(&str, &[&str], bool); 4] = [
    // The true centroid offset d that the platform's controller estimates (eq. 1–4), and the
    // `d` of every `Consistent` reference with it (`reference_ds`).
    ("d", &["robot.body.centroid_offset"], false),
    // A factor on every mass of the robot: body, payload and arm links.
    (
        "masses",
        &["robot.body.mass", "robot.body.payload", "robot.arm.joints[*].link_mass"],
        true,
    ),
    ("friction", &["world.friction"], false),
    ("pose_noise", &["robot.sensors[Pose].noise_std"], false),
];

/// What one varied value draws from.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Domain {
    /// Uniform on [lo, hi]; a grid's levels are evenly spaced, both ends included.
    Range(f64, f64),
    /// One of these; a grid takes each.
    Choice(Vec<f64>),
}

/// One varied value: its name as written, the numbers it sets, how, and from what.
#[derive(Clone, Debug)]
pub(crate) struct Dim {
    pub(crate) name: String,
    pub(crate) paths: Vec<ScenePath>,
    pub(crate) factor: bool,
    pub(crate) domain: Domain,
}

/// `0.5`, `2mm`, `15deg`, `10%` in SI units (a percentage as a fraction).
fn number(s: &str) -> Result<f64, String> {
    let s = s.trim();
    let (digits, scale) = if let Some(d) = s.strip_suffix("mm") {
        (d, 1e-3)
    } else if let Some(d) = s.strip_suffix("deg") {
        (d, std::f64::consts::PI / 180.0)
    } else if let Some(d) = s.strip_suffix('%') {
        (d, 0.01)
    } else {
        (s, 1.0)
    };
    match digits.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x * scale),
        _ => Err(format!("`{s}` is not a number (units: mm, deg, %)")),
    }
}

/// The unit written after a range's upper end applies to its lower end too: `0..2mm`.
fn unit_of(s: &str) -> &str {
    ["mm", "deg", "%"]
        .into_iter()
        .find(|u| s.trim().ends_with(u))
        .unwrap_or("")
}

/// Parses `NAME=LO..HI`, `NAME*=LO..HI` (a factor on the scene's value) or `NAME=a|b|c`.
fn dim(item: &str, base: &str) -> Result<Dim, String> {
    let bad = |why: String| format!("--vary `{item}`: {why}");
    let Some((lhs, rhs)) = item.split_once('=') else {
        return Err(bad("expected NAME=LO..HI, NAME*=LO..HI or NAME=a|b|c".into()));
    };
    let (name, times) = match lhs.trim().strip_suffix('*') {
        Some(n) => (n.trim(), true),
        None => (lhs.trim(), false),
    };
    let domain = if let Some((lo, hi)) = rhs.split_once("..") {
        let unit = unit_of(hi);
        let lo = if unit_of(lo).is_empty() {
            format!("{}{unit}", lo.trim())
        } else {
            lo.to_string()
        };
        let (lo, hi) = (number(&lo).map_err(bad)?, number(hi).map_err(bad)?);
        if lo > hi {
            return Err(bad(format!("the range's low end {lo} is above its high end {hi}")));
        }
        Domain::Range(lo, hi)
    } else {
        let values: Vec<f64> = rhs.split('|').map(number).collect::<Result<_, _>>().map_err(bad)?;
        Domain::Choice(values)
    };
    let (paths, factor) = match ALIASES.iter().find(|(a, _, _)| *a == name) {
        Some((_, paths, factor)) => {
            // An alias sets the paths of it that this scene has (a robot without an arm has
            // no link masses), at least one.
            let mut found: Vec<ScenePath> = paths
                .iter()
                .map(|p| ScenePath::parse(p).expect("the aliases are valid paths"))
                .filter(|p| scene::path::numbers(base, p).is_ok())
                .collect();
            if found.is_empty() {
                return Err(bad(format!("this scene has none of {}", paths.join(", "))));
            }
            if name == "d" {
                found.extend(reference_ds(base));
            }
            (found, *factor || times)
        }
        // `a&b`: one value set at several paths (the front and rear pairs' pull, say).
        None => {
            let paths: Vec<ScenePath> = name
                .split('&')
                .map(|p| {
                    let p = ScenePath::parse(p.trim()).map_err(bad)?;
                    scene::path::numbers(base, &p).map_err(bad)?;
                    Ok(p)
                })
                .collect::<Result<_, String>>()?;
            (paths, times)
        }
    };
    Ok(Dim {
        name: name.to_string(),
        paths,
        factor,
        domain,
    })
}

/// The `d` of each controller's `Consistent` reference: the path the model with that offset
/// takes at (v_d, ω_d). Eq. (4) assumes the reference obeys eq. (2) with the robot's own d; with
/// another d the robot cannot follow it (ω = ω_d leaves a lateral speed of (d − d_ref) ω_d that
/// only a standing error pays for), so varying the true d varies these with it. Other
/// references (a preset path about a pivot, the literal circle) keep theirs.
fn reference_ds(base: &str) -> Vec<ScenePath> {
    let mut out = Vec::new();
    let path = |p: String| ScenePath::parse(&p).expect("a valid path");
    for i in 0.. {
        if scene::path::locate(base, &path(format!("controllers[{i}]"))).is_err() {
            break;
        }
        // An arm's controller has no reference: skipped, not the end of the list.
        let Ok(spans) = scene::path::locate(base, &path(format!("controllers[{i}].reference"))) else {
            continue;
        };
        let consistent = spans
            .iter()
            .all(|r| base[r.clone()].trim_start().starts_with("Consistent"));
        let d = path(format!("controllers[{i}].reference.d"));
        if consistent && scene::path::numbers(base, &d).is_ok() {
            out.push(d);
        }
    }
    out
}

/// Every `--vary` item (each argument may hold several, comma-separated).
pub(crate) fn dims(vary: &[String], base: &str) -> Result<Vec<Dim>, String> {
    let dims: Vec<Dim> = vary
        .iter()
        .flat_map(|v| v.split(','))
        .filter(|s| !s.trim().is_empty())
        .map(|item| dim(item.trim(), base))
        .collect::<Result<_, _>>()?;
    if dims.is_empty() {
        return Err("--vary: nothing to vary".into());
    }
    for (i, d) in dims.iter().enumerate() {
        if dims[..i].iter().any(|e| e.name == d.name) {
            return Err(format!("--vary: `{}` is varied twice", d.name));
        }
    }
    Ok(dims)
}

/// The values of sample `i`: drawn from its own stream, or its point of the grid (the first
/// value varies slowest).
pub(crate) fn values(dims: &[Dim], i: usize, seed: u64, grid: Option<usize>) -> Vec<f64> {
    match grid {
        None => {
            let mut rng = NoiseSource::new(seed, i as u64);
            dims.iter()
                .map(|d| match &d.domain {
                    Domain::Range(lo, hi) => rng.uniform(*lo, *hi),
                    Domain::Choice(v) => v[(rng.next_u64() % v.len() as u64) as usize],
                })
                .collect()
        }
        Some(levels) => {
            let mut rest = i;
            let mut out = vec![0.0; dims.len()];
            for (k, d) in dims.iter().enumerate().rev() {
                let n = level_count(d, levels);
                let level = rest % n;
                rest /= n;
                out[k] = match &d.domain {
                    Domain::Range(lo, hi) if n > 1 => {
                        // Weighted ends, so the middle of 0.2..1.0 is 0.6, not 0.6000000000000001.
                        let f = level as f64 / (n - 1) as f64;
                        lo * (1.0 - f) + hi * f
                    }
                    Domain::Range(lo, _) => *lo,
                    Domain::Choice(v) => v[level],
                };
            }
            out
        }
    }
}

fn level_count(d: &Dim, levels: usize) -> usize {
    match &d.domain {
        Domain::Choice(v) => v.len(),
        Domain::Range(lo, hi) if lo == hi => 1,
        Domain::Range(..) => levels,
    }
}

/// The text of sample `values`.
pub(crate) fn sample_text(base: &str, dims: &[Dim], values: &[f64]) -> Result<String, String> {
    let changes: Vec<(ScenePath, Change)> = dims
        .iter()
        .zip(values)
        .flat_map(|(d, &v)| {
            d.paths
                .iter()
                .map(move |p| (p.clone(), if d.factor { Change::Times(v) } else { Change::To(v) }))
        })
        .collect();
    scene::path::set(base, &changes)
}

/// Runs sample `i`: one row per selected run.
fn run_sample(job: &Job, i: usize) -> Vec<SampleRow> {
    let values = values(&job.dims, i, job.seed, job.grid);
    let text = sample_text(&job.base, &job.dims, &values);
    run_text(&job.scene, text, &job.runs, i, &values)
}

/// Runs the scene `text` (read as if it were the file `scene`): one row per run of `runs`,
/// labelled `sample` and `values`. A text the loader refuses is one failed row per run, with
/// the loader's reason.
pub(crate) fn run_text(
    scene: &Path,
    text: Result<String, String>,
    runs: &[String],
    sample: usize,
    values: &[f64],
) -> Vec<SampleRow> {
    let row = |run: &str, fault: Option<String>, metrics| SampleRow {
        sample,
        values: values.to_vec(),
        run: run.to_string(),
        fault,
        metrics,
    };
    let loaded = match text.and_then(|text| crate::registry().load_str(scene, &text).map_err(|e| e.to_string())) {
        Ok(l) => l,
        Err(e) => {
            let why = format!("the sampled scene is refused: {e}");
            return runs.iter().map(|r| row(r, Some(why.clone()), Vec::new())).collect();
        }
    };
    let s = &loaded.scene;
    let (dt, d_true) = (s.run.dt.get(), s.robot.body.centroid_offset.get());
    ferroclimb::plan(s)
        .iter()
        .filter(|p| runs.contains(&p.name))
        .map(|p| match ferroclimb::Simulation::planned(s, p) {
            Ok(sim) => {
                let r = sim.run();
                let m = report::metrics_of(&r, dt, d_true);
                let mut metrics = report::sweep::row_metrics(&m);
                // A physics run's hold on the wall: its lowest adhesion margin and its slip.
                if !r.crossing.is_empty() {
                    let g = scene::spawn::surface_gravity(s);
                    let c = report::crossing::CrossingMetrics::compute(&r.crossing, [g.x, g.y, g.z]);
                    metrics.push(("min_adhesion_margin", c.min_adhesion_margin));
                    metrics.push(("max_slip_down_m", Some(c.max_slip_down_m)));
                    // What the turn spent of the friction budget, pair by pair.
                    let turning =
                        report::contacts::WheelContacts::compute(&r.crossing, &r.platform).and_then(|w| w.turning);
                    if let Some(t) = turning {
                        for p in 0..3 {
                            metrics.push((TURNING_LOAD[p], Some(t.mean_load_n[p])));
                            metrics.push((TURNING_GRIP[p], Some(t.mean_grip[p])));
                        }
                    }
                }
                row(&p.name, r.fault.as_ref().map(ToString::to_string), metrics)
            }
            Err(e) => row(&p.name, Some(format!("cannot build the run: {e}")), Vec::new()),
        })
        .collect()
}

/// A physics run's sweep columns of the pairs' mean load while the reference turns, N.
const TURNING_LOAD: [&str; 3] = ["turning_load_front_n", "turning_load_middle_n", "turning_load_rear_n"];

/// ... and of the share of their friction the pairs' wheels used meanwhile.
const TURNING_GRIP: [&str; 3] = ["turning_grip_front", "turning_grip_middle", "turning_grip_rear"];

/// What every worker shares.
struct Job {
    scene: PathBuf,
    base: String,
    dims: Vec<Dim>,
    runs: Vec<String>,
    seed: u64,
    grid: Option<usize>,
}

/// The sweep's options.
#[derive(clap::Args)]
pub(crate) struct Sweep {
    /// The scene file.
    pub(crate) scene: PathBuf,
    /// What to vary: `NAME=LO..HI` (uniform), `NAME*=LO..HI` (a factor on the scene's
    /// value) or `NAME=a|b|c`; several comma-separated, or the option repeated. NAME is a
    /// path in the expanded scene (`ferroclimb scene expand`: `world.friction`,
    /// `controllers[new].law_v.k1`, `robot.wheel_pairs[*].magnet.pull.f0`) or one of `d`
    /// (the true centroid offset), `masses` (a factor on the body's, payload's and arm
    /// links' masses), `friction`, `pose_noise`; `PATH&PATH` sets one value at both. Units: mm,
    /// deg, %.
    #[arg(long, required = true)]
    pub(crate) vary: Vec<String>,
    /// Samples (with --grid: levels per range).
    #[arg(long, default_value_t = 100)]
    pub(crate) samples: usize,
    /// Seed of the draws (sample i draws from its own stream of it).
    #[arg(long, default_value_t = 1)]
    pub(crate) seed: u64,
    /// A full grid instead of random draws: --samples levels per range, every choice.
    #[arg(long)]
    pub(crate) grid: bool,
    /// Only this run of the scene (default: all its runs, per sample).
    #[arg(long)]
    pub(crate) run: Option<String>,
    /// Threads (default: one per core).
    #[arg(long)]
    pub(crate) jobs: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/sweep")]
    pub(crate) out: PathBuf,
}

/// `File("x")` references made absolute, so a scene written elsewhere reads the same files.
pub(crate) fn absolute_files(text: &str, scene: &Path) -> String {
    let dir = scene.parent().unwrap_or(Path::new("."));
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("File(\"") {
        let (head, tail) = rest.split_at(at + 6);
        out += head;
        let end = tail.find('"').unwrap_or(tail.len());
        let name = &tail[..end];
        let abs = std::fs::canonicalize(dir.join(name)).map_or(name.to_string(), |p| p.display().to_string());
        out += &abs;
        rest = &tail[end..];
    }
    out + rest
}

/// `ferroclimb sweep`.
pub(crate) fn sweep(o: Sweep) -> Result<(), String> {
    let loaded = crate::registry().load(&o.scene).map_err(|e| e.to_string())?;
    let base = scene::expand(&loaded.scene);
    let dims = dims(&o.vary, &base)?;
    let all: Vec<String> = ferroclimb::plan(&loaded.scene).into_iter().map(|p| p.name).collect();
    let runs = match &o.run {
        Some(r) if all.contains(r) => vec![r.clone()],
        Some(r) => return Err(format!("--run `{r}`: the scene's runs are {}", all.join(", "))),
        None => all,
    };
    if o.samples == 0 {
        return Err("--samples: at least 1".into());
    }
    let grid = o.grid.then_some(o.samples);
    let planned = match grid {
        Some(levels) => dims
            .iter()
            .try_fold(1usize, |n, d| n.checked_mul(level_count(d, levels)))
            .filter(|&n| n <= 10_000_000)
            .ok_or("--grid: more than 10 000 000 samples")?,
        None => o.samples,
    };
    let threads = o
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from))
        .clamp(1, planned);
    let job = Arc::new(Job {
        scene: o.scene.clone(),
        base,
        dims,
        runs,
        seed: o.seed,
        grid,
    });
    std::fs::create_dir_all(&o.out).map_err(|e| format!("cannot create {}: {e}", o.out.display()))?;

    // Ctrl-C stops handing out samples; those running finish and everything finished is kept.
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let _ = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst));
    let next = Arc::new(AtomicUsize::new(0));
    let (tx, rx) = mpsc::channel::<Vec<SampleRow>>();
    let started = Instant::now();
    let mut progress = Progress::new("sweep", "samples", planned);
    let mut finished: Vec<Vec<SampleRow>> = Vec::with_capacity(planned);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let (job, next, stop, tx) = (job.clone(), next.clone(), stop.clone(), tx.clone());
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= planned || stop.load(Ordering::SeqCst) {
                        return;
                    }
                    if tx.send(run_sample(&job, i)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        for rows in rx {
            finished.push(rows);
            progress.update(finished.len());
        }
    });
    progress.finish();
    let elapsed = started.elapsed().as_secs_f64();
    // In sample order, whatever thread finished first.
    finished.sort_by_key(|rows| rows.first().map_or(usize::MAX, |r| r.sample));
    let rows: Vec<SampleRow> = finished.into_iter().flatten().collect();
    let summary = Summary::of(&rows, planned);
    let names: Vec<String> = job.dims.iter().map(|d| d.name.clone()).collect();

    let write =
        |name: &str, bytes: &[u8]| report::csv::write_atomic(&o.out.join(name), bytes).map_err(|e| e.to_string());
    write("sweep.csv", report::sweep::sweep_csv(&names, &rows).as_bytes())?;
    let json = serde_json::json!({
        "scene": loaded.scene.name,
        "varied": job.dims.iter().map(|d| serde_json::json!({
            "name": d.name,
            "paths": d.paths.iter().map(ScenePath::as_str).collect::<Vec<_>>(),
            "factor": d.factor,
            "domain": match &d.domain {
                Domain::Range(lo, hi) => serde_json::json!({"range": [lo, hi]}),
                Domain::Choice(v) => serde_json::json!({"choice": v}),
            },
        })).collect::<Vec<_>>(),
        "seed": o.seed,
        "grid": grid,
        "threads": threads,
        "seconds": elapsed,
        "summary": summary,
    });
    write(
        "summary.json",
        serde_json::to_string_pretty(&json)
            .map_err(|e| e.to_string())?
            .as_bytes(),
    )?;
    let mut worst_file = None;
    if let Some((sample, _, _)) = &summary.worst {
        let values = values(&job.dims, *sample, job.seed, job.grid);
        let text = sample_text(&job.base, &job.dims, &values)?;
        let header = format!(
            "// The worst sample ({sample}) of `ferroclimb sweep {}`: {}\n",
            o.scene.display(),
            names
                .iter()
                .zip(&values)
                .map(|(n, v)| format!("{n} = {v:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        write("worst.ron", (header + &absolute_files(&text, &o.scene)).as_bytes())?;
        worst_file = Some(o.out.join("worst.ron"));
    }
    for (k, name) in names.iter().enumerate() {
        let file = format!("sweep_{}.png", name.replace(|c: char| !c.is_ascii_alphanumeric(), "_"));
        report::sweep::scatter(&o.out.join(file), name, k, &rows).map_err(|e| e.to_string())?;
    }

    outln!(
        "sweep of `{}` ({}): {} threads, {:.1} s, {:.1} runs/s; output in {}",
        loaded.scene.name,
        names.join(", "),
        threads,
        elapsed,
        rows.len() as f64 / elapsed.max(1e-9),
        o.out.display()
    );
    if summary.finished < planned {
        outln!("stopped after {} of {planned} samples (interrupted)", summary.finished);
    }
    crate::print_out(&summary.table())?;
    if let (Some((sample, run, score)), Some(file)) = (&summary.worst, worst_file) {
        let what = score.map_or("failed".to_string(), |s| format!("slowest settling {s:.3} s"));
        outln!(
            "worst: sample {sample}, run `{run}` ({what}); rerun: ferroclimb run {}",
            file.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "Scene(robot: Inline(body: Body(mass: 80.0, centroid_offset: 0.025, payload: 200.0), sensors: [Pose(noise_std: 0.0)]), world: World(friction: 0.6))";

    #[test]
    fn values_parse_with_units_and_aliases() {
        let d = dim("pose_noise=0..2mm", BASE).unwrap();
        assert_eq!(d.domain, Domain::Range(0.0, 0.002));
        assert_eq!(d.paths[0].as_str(), "robot.sensors[Pose].noise_std");
        let tied = dim("robot.body.mass&robot.body.payload*=0.5..2", BASE).unwrap();
        assert_eq!(tied.paths.len(), 2);
        assert!(tied.factor);
        let m = dim("masses=0.5..1.5", BASE).unwrap();
        // No arm in this scene: the body's masses only, as a factor.
        assert!(m.factor);
        assert_eq!(
            m.paths.iter().map(ScenePath::as_str).collect::<Vec<_>>(),
            ["robot.body.mass", "robot.body.payload"]
        );
        // `d` moves each consistent reference's d with the robot's; other references keep theirs.
        let with_refs = "Scene(robot: Inline(body: Body(centroid_offset: 0.025)), controllers: [\
            Platform(name: \"a\", reference: Consistent(v_d: 1.5, d: 0.025)), \
            Cnn(name: \"arm\", lambda: [1.0, 1.0]), \
            Platform(name: \"b\", reference: Preset(path: Turn, d: 0.0)), \
            Platform(name: \"c\", reference: Consistent(v_d: 1.0, d: 0.025))])";
        let dd = dim("d=0..0.05", with_refs).unwrap();
        assert_eq!(
            dd.paths.iter().map(ScenePath::as_str).collect::<Vec<_>>(),
            [
                "robot.body.centroid_offset",
                "controllers[0].reference.d",
                "controllers[3].reference.d"
            ]
        );
        let text = sample_text(with_refs, &[dd], &[0.04]).unwrap();
        assert_eq!(text.matches("d: 0.04").count(), 2, "{text}");
        assert!(text.contains("centroid_offset: 0.04") && text.contains("Preset(path: Turn, d: 0.0)"));
        let c = dim("world.friction=0.4|0.6|0.8", BASE).unwrap();
        assert_eq!(c.domain, Domain::Choice(vec![0.4, 0.6, 0.8]));
        assert!(dim("robot.body.mass*=0.9..1.1", BASE).unwrap().factor);
        assert_eq!(number("15deg").unwrap(), 15.0f64.to_radians());
        assert_eq!(number("10%").unwrap(), 0.1);
        for (bad, says) in [
            ("friction", "expected NAME=LO..HI"),
            ("friction=0.8..0.4", "low end 0.8 is above its high end 0.4"),
            ("friction=a..b", "`a` is not a number"),
            ("robot.body.mas=1..2", "`robot.body` has no field `mas`"),
            ("robot.body=1..2", "not a number"),
        ] {
            let e = dim(bad, BASE).unwrap_err();
            assert!(e.starts_with(&format!("--vary `{bad}`: ")) && e.contains(says), "{e}");
        }
        assert!(
            dims(&["d=0..0.05, d=0..0.1".into()], BASE)
                .unwrap_err()
                .contains("varied twice")
        );
    }

    #[test]
    fn samples_are_seeded_per_index_and_a_grid_covers_every_level() {
        let ds = dims(&["d=0..0.05, friction=0.4|0.8".into()], BASE).unwrap();
        let a = values(&ds, 7, 3, None);
        assert_eq!(a, values(&ds, 7, 3, None));
        assert_ne!(a, values(&ds, 8, 3, None));
        assert_ne!(a, values(&ds, 7, 4, None));
        assert!((0.0..=0.05).contains(&a[0]) && [0.4, 0.8].contains(&a[1]));
        let grid: Vec<Vec<f64>> = (0..6).map(|i| values(&ds, i, 0, Some(3))).collect();
        assert_eq!(
            grid,
            [
                [0.0, 0.4],
                [0.0, 0.8],
                [0.025, 0.4],
                [0.025, 0.8],
                [0.05, 0.4],
                [0.05, 0.8]
            ]
        );
        let text = sample_text(BASE, &ds, &[0.01, 0.8]).unwrap();
        assert_eq!(
            text,
            BASE.replace("centroid_offset: 0.025", "centroid_offset: 0.01")
                .replace("friction: 0.6", "friction: 0.8")
        );
    }

    #[test]
    fn every_shipped_scene_expands_to_text_whose_paths_resolve() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
        let mut seen = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if name.starts_with('.') || !name.ends_with(".ron") {
                continue;
            }
            let loaded = crate::registry().load(&path).unwrap();
            let text = scene::expand(&loaded.scene);
            let dt = scene::path::numbers(&text, &ScenePath::parse("run.dt").unwrap());
            assert_eq!(dt, Ok(vec![loaded.scene.run.dt.get()]), "{name}");
            let d = scene::path::numbers(&text, &ScenePath::parse("robot.body.centroid_offset").unwrap());
            assert_eq!(d, Ok(vec![loaded.scene.robot.body.centroid_offset.get()]), "{name}");
            // Unchanged, the text reads back as the same scene.
            let again = crate::registry().load_str(&path, &text).unwrap();
            assert_eq!(scene::expand(&again.scene), text, "{name}");
            seen += 1;
        }
        assert!(seen > 10, "{seen} scenes");
    }

    #[test]
    fn file_references_become_absolute() {
        let here = std::env::current_dir().unwrap();
        let text = absolute_files(
            "init: File(\"Cargo.toml\"), b: File(\"missing.ron\")",
            &here.join("x.ron"),
        );
        assert_eq!(
            text,
            format!(
                "init: File(\"{}\"), b: File(\"missing.ron\")",
                std::fs::canonicalize("Cargo.toml").unwrap().display()
            )
        );
    }
}
