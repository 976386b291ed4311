//! `ferroclimb bench`: medians and percentiles of the control tick and of a whole run, bare
//! functions against the ECS schedule, measured in one process.

use std::{hint::black_box, path::Path, time::Instant};

use ferroclimb::{Simulation, bare, scene};

/// Summary statistics of timings, in ns.
struct Stats {
    median: f64,
    p90: f64,
    p99: f64,
    min: f64,
    max: f64,
}

fn stats(mut ns: Vec<f64>) -> Stats {
    ns.sort_by(f64::total_cmp);
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize];
    Stats {
        median: q(0.5),
        p90: q(0.9),
        p99: q(0.99),
        min: ns[0],
        max: ns[ns.len() - 1],
    }
}

fn show(label: &str, unit: &str, scale: f64, s: &Stats) {
    println!(
        "{label:<44} median {:>10.3} {unit}  p90 {:>10.3}  p99 {:>10.3}  min {:>10.3}  max {:>10.3}",
        s.median / scale,
        s.p90 / scale,
        s.p99 / scale,
        s.min / scale,
        s.max / scale
    );
}

pub fn run(path: &Path, runs: usize) -> Result<(), String> {
    let loaded = scene::load(path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    let controller = s.controllers.first().ok_or("the scene has no controller")?;
    let ticks = ferroclimb::sim::ticks(s) as usize;
    if cfg!(debug_assertions) {
        println!("warning: debug build; build with --release for meaningful numbers");
    }
    println!(
        "scene `{}`, controller `{}`, {ticks} ticks per run, {runs} runs\n",
        s.name,
        controller.name()
    );

    // Per tick: batches of 100 consecutive ticks, timed as a batch, over fresh runs.
    const BATCH: usize = 100;
    let (mut bare_tick, mut ecs_tick) = (Vec::new(), Vec::new());
    for _ in 0..runs.max(3) {
        let mut b = bare::from_scene(s, 0).ok_or("the first controller is not a platform controller")?;
        for _ in 0..ticks / BATCH {
            let t0 = Instant::now();
            for _ in 0..BATCH {
                black_box(b.tick());
            }
            bare_tick.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        }
        let mut sim = Simulation::new(s, controller).map_err(|e| e.to_string())?;
        for _ in 0..ticks / BATCH {
            let t0 = Instant::now();
            for _ in 0..BATCH {
                sim.step();
            }
            ecs_tick.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        }
        black_box(sim.finish());
    }
    let (bt, et) = (stats(bare_tick), stats(ecs_tick));
    println!("one control tick (mean of {BATCH}-tick batches):");
    show("  bare functions", "ns", 1.0, &bt);
    show("  ECS Tick schedule (whole robot)", "ns", 1.0, &et);
    println!(
        "  schedule overhead per tick: {:.1} ns (ECS / bare = {:.2}x)\n",
        et.median - bt.median,
        et.median / bt.median
    );

    // Whole run, compute only.
    let (mut bare_run, mut ecs_run, mut e2e) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..runs {
        let t0 = Instant::now();
        let mut b = bare::from_scene(s, 0).ok_or("not a platform controller")?;
        let mut samples = Vec::with_capacity(ticks);
        for _ in 0..ticks {
            if let Some(x) = b.tick() {
                samples.push(x);
            }
        }
        black_box(&samples);
        bare_run.push(t0.elapsed().as_nanos() as f64);

        let t0 = Instant::now();
        let sim = Simulation::new(s, controller).map_err(|e| e.to_string())?;
        black_box(sim.run());
        ecs_run.push(t0.elapsed().as_nanos() as f64);
    }
    // End to end: load the scene, run every controller, write CSVs, metrics and plots.
    let dir = std::env::temp_dir().join(format!("ferroclimb-bench-{}", std::process::id()));
    for _ in 0..runs.clamp(1, 10) {
        let t0 = Instant::now();
        black_box(crate::execute(path, Some(dir.clone()))?);
        e2e.push(t0.elapsed().as_nanos() as f64);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let (br, er, ee) = (stats(bare_run), stats(ecs_run), stats(e2e));
    println!("one whole run of {ticks} ticks, compute only:");
    show("  bare functions", "ms", 1e6, &br);
    show("  ECS (build app + run + trace)", "ms", 1e6, &er);
    println!("  ECS / bare = {:.2}x\n", er.median / br.median);
    println!(
        "end to end (load, {} controllers, CSV + metrics.json + 4 PNG):",
        s.controllers.len()
    );
    show("  ferroclimb run", "ms", 1e6, &ee);
    Ok(())
}
