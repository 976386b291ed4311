//! `ferroclimb bench`: medians and percentiles of the control tick and of a whole run, bare
//! functions against the ECS schedule, measured in one process.

use std::{hint::black_box, path::Path, time::Instant};

use ferroclimb::{
    Simulation, bare,
    control::cnn::{CnnCompensator, CnnShape},
    scene::{
        self,
        schema::{ArmController, Compensator, PlatformController, WeldController},
    },
};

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
    outln!(
        "{label:<44} median {:>10.3} {unit}  p90 {:>10.3}  p99 {:>10.3}  min {:>10.3}  max {:>10.3}",
        s.median / scale,
        s.p90 / scale,
        s.p99 / scale,
        s.min / scale,
        s.max / scale
    );
}

pub fn run(path: &Path, runs: usize) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    let s = &loaded.scene;
    let plan = ferroclimb::plan(s)
        .into_iter()
        .next()
        .ok_or("the scene has no controller")?;
    let ticks = ferroclimb::plan::ticks(s) as usize;
    if cfg!(debug_assertions) {
        outln!("warning: debug build; build with --release for meaningful numbers");
    }
    outln!(
        "scene `{}`, run `{}`, {ticks} ticks per run, {runs} runs\n",
        s.name,
        plan.name
    );
    let arm = plan.controller.get::<ArmController>();
    // A weld simulates the arm too.
    let simulate_arm = arm.is_some() || plan.controller.get::<WeldController>().is_some();
    if let Some(plugin) = ferroclimb::backend::rapier::plugin(s, simulate_arm) {
        physics(s, &plan, plugin, ticks.min(20_000), runs)?;
        return camera(s, runs);
    }
    // The baseline is the bare loop of ferroclimb's own controllers on the model backend.
    if let Some(spec) = arm.filter(|_| bare::arm_from_scene(s, &plan).is_some()) {
        if let Compensator::Cnn(cnn) = &spec.compensator {
            cnn_tick(cnn, runs)?;
        }
        let bare = || bare::arm_from_scene(s, &plan).ok_or("the first controller is not an arm controller");
        compare(s, &plan, ticks, runs, bare, |b| {
            black_box(b.tick());
        })?;
    } else if plan.controller.get::<PlatformController>().is_some() && bare::from_scene(s, 0).is_some() {
        let bare = || bare::from_scene(s, 0).ok_or("the first controller is not a platform controller");
        compare(s, &plan, ticks, runs, bare, |b| {
            black_box(b.tick());
        })?;
    } else {
        // Without a bare twin (a kind of the user's, a backend other than the model), each
        // run's tick is measured against the scene's first run in the same process.
        return side_by_side(s, ticks, runs);
    }
    // End to end: load, run every controller, write CSVs, metrics and plots.
    let dir = std::env::temp_dir().join(format!("ferroclimb-bench-{}", std::process::id()));
    let mut e2e = Vec::new();
    for _ in 0..runs.clamp(1, 10) {
        let t0 = Instant::now();
        black_box(crate::cmd::run::execute(path, Some(dir.clone()))?);
        e2e.push(t0.elapsed().as_nanos() as f64);
    }
    let _ = std::fs::remove_dir_all(&dir);
    outln!(
        "end to end (load, {} run(s), CSVs + metrics.json + PNGs):",
        ferroclimb::plan(s).len()
    );
    show("  ferroclimb run", "ms", 1e6, &stats(e2e));
    Ok(())
}

/// One CNN tick (push e, forward, gradient step) on the scene's network, bare; for Table 3's
/// shape also with the shape read at run time (the baseline of its constant-shape kernels),
/// batches of the two interleaved so that the machine's load falls on both alike.
fn cnn_tick(spec: &scene::schema::CnnSpec, runs: usize) -> Result<(), String> {
    const BATCH: usize = 1000;
    let built = scene::spawn::cnn(spec).map_err(|e| e.to_string())?;
    let parameters = built.shape().parameters();
    let baseline = (*built.shape() == CnnShape::PAPER).then(|| built.clone().with_runtime_shape());
    let mut nets: Vec<(&str, CnnCompensator, Vec<f64>)> = vec![("  CnnCompensator", built, Vec::new())];
    if let Some(b) = baseline {
        nets.push(("  the same, shape at run time", b, Vec::new()));
    }
    for round in 0..runs.max(3) * 10 {
        for (_, cnn, ns) in &mut nets {
            let t0 = Instant::now();
            for i in 0..BATCH {
                // Small, varying errors keep the network in its operating range.
                let x = ((round * BATCH + i) as f64 * 1e-3).sin() * 1e-2;
                cnn.push_error(&[x, -x]);
                black_box(cnn.compensate().map_err(|e| e.to_string())?);
                cnn.learn(&[x, 0.5 * x], 1e-3).map_err(|e| e.to_string())?;
            }
            ns.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        }
    }
    outln!("CNN forward + backward + update, {parameters} parameters (mean of {BATCH}-tick batches):");
    let medians: Vec<f64> = nets
        .into_iter()
        .map(|(name, _, ns)| {
            let st = stats(ns);
            show(name, "ns", 1.0, &st);
            st.median
        })
        .collect();
    if let [fast, general] = medians[..] {
        outln!("  Table 3's shape as constants: {:.2}x faster", general / fast);
    }
    outln!();
    Ok(())
}

/// The tick, bare against the ECS, and whole runs of both.
fn compare<B>(
    s: &scene::Scene,
    plan: &ferroclimb::RunPlan,
    ticks: usize,
    runs: usize,
    new_bare: impl Fn() -> Result<B, &'static str>,
    tick: impl Fn(&mut B),
) -> Result<(), String> {
    // Per tick: batches of 100 consecutive ticks, timed as a batch, over fresh runs.
    const BATCH: usize = 100;
    let (mut bare_tick, mut ecs_tick) = (Vec::new(), Vec::new());
    for _ in 0..runs.max(3) {
        let mut b = new_bare()?;
        for _ in 0..ticks / BATCH {
            let t0 = Instant::now();
            for _ in 0..BATCH {
                tick(&mut b);
            }
            bare_tick.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        }
        let mut sim = Simulation::planned(s, plan).map_err(|e| e.to_string())?;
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
    outln!("one control tick (mean of {BATCH}-tick batches):");
    show("  bare functions", "ns", 1.0, &bt);
    show("  ECS Tick schedule (whole robot)", "ns", 1.0, &et);
    outln!(
        "  schedule overhead per tick: {:.1} ns (ECS / bare = {:.2}x)\n",
        et.median - bt.median,
        et.median / bt.median
    );

    // Whole run, compute only.
    let (mut bare_run, mut ecs_run) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let t0 = Instant::now();
        let mut b = new_bare()?;
        for _ in 0..ticks {
            tick(&mut b);
        }
        black_box(&b);
        bare_run.push(t0.elapsed().as_nanos() as f64);

        let t0 = Instant::now();
        let sim = Simulation::planned(s, plan).map_err(|e| e.to_string())?;
        black_box(sim.run());
        ecs_run.push(t0.elapsed().as_nanos() as f64);
    }
    let (br, er) = (stats(bare_run), stats(ecs_run));
    outln!("one whole run of {ticks} ticks, compute only:");
    show("  bare functions", "ms", 1e6, &br);
    show("  ECS (build app + run + trace)", "ms", 1e6, &er);
    outln!("  ECS / bare = {:.2}x\n", er.median / br.median);
    Ok(())
}

/// The ECS tick of every run of the scene, each against the first.
fn side_by_side(s: &scene::Scene, ticks: usize, runs: usize) -> Result<(), String> {
    const BATCH: usize = 100;
    let plans = ferroclimb::plan(s);
    let mut rows = Vec::new();
    for plan in &plans {
        let mut ns = Vec::new();
        for _ in 0..runs.max(3) {
            let mut sim = Simulation::planned(s, plan).map_err(|e| e.to_string())?;
            for _ in 0..ticks / BATCH {
                let t0 = Instant::now();
                for _ in 0..BATCH {
                    sim.step();
                }
                ns.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
            }
            black_box(sim.finish());
        }
        rows.push((plan, stats(ns)));
    }
    outln!("one control tick of each run (mean of {BATCH}-tick batches), against the first:");
    let first = rows[0].1.median;
    for (plan, st) in &rows {
        let label = format!("  {} ({})", plan.name, plan.controller.kind_name());
        show(&label, "ns", 1.0, st);
        outln!("{:<44} {:.2}x of `{}`", "", st.median / first, rows[0].0.name);
    }
    outln!();
    Ok(())
}

/// A physics scene: the rapier step alone (and its ray casts), against the whole ECS tick of
/// the scene's first run; the real-time factor is dt over the median tick.
fn physics(
    s: &ferroclimb::scene::Scene,
    plan: &ferroclimb::RunPlan,
    plugin: ferroclimb_sim_rapier::RapierBackendPlugin,
    ticks: usize,
    runs: usize,
) -> Result<(), String> {
    use ferroclimb_sim_rapier::{
        physics::Physics,
        spec::{ArmJoints, LegJoints, PhysicsSettings},
    };
    let dt = s.run.dt.get();
    // The robot exactly as the backend builds it: from the entities of the scene's first run.
    let robot = {
        let mut sim = Simulation::planned(s, plan).map_err(|e| e.to_string())?;
        ferroclimb_sim_rapier::robot_spec(sim.world_mut(), plugin.lidar_height, plugin.simulate_arm)
            .ok_or("the scene's robot is not whole")?
    };
    let runs = runs.clamp(1, 5);
    // The baseline: the same robot with the other leg model.
    let other = match plugin.settings.legs {
        LegJoints::Anchored => LegJoints::Multibody,
        LegJoints::Multibody => LegJoints::Anchored,
    };
    let baseline_settings = PhysicsSettings {
        legs: other,
        ..plugin.settings
    };
    // With a simulated arm, the other arm model too.
    let other_arm = match plugin.settings.arm {
        ArmJoints::Multibody => ArmJoints::Articulated,
        ArmJoints::Articulated => ArmJoints::Multibody,
    };
    let arm_settings = robot.arm.is_some().then_some(PhysicsSettings {
        arm: other_arm,
        ..plugin.settings
    });
    let (mut step, mut baseline, mut rays, mut tick) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut arm_baseline = Vec::new();
    // Climb straight at 0.03 m/s, as the scene's path does before its obstacle.
    let w = 0.03 / robot.pairs[1].radius;
    let time_steps = |settings: PhysicsSettings, into: &mut Vec<f64>| {
        let mut b = Physics::new(&plugin.world, &robot, settings, dt);
        for _ in 0..ticks {
            let t0 = Instant::now();
            b.step([Some(w); 6], [0.0; 3], dt);
            into.push(t0.elapsed().as_nanos() as f64);
        }
    };
    for _ in 0..runs {
        time_steps(baseline_settings, &mut baseline);
        if let Some(settings) = arm_settings {
            time_steps(settings, &mut arm_baseline);
        }
        let mut p = Physics::new(&plugin.world, &robot, plugin.settings, dt);
        for _ in 0..ticks {
            let t0 = Instant::now();
            p.step([Some(w); 6], [0.0; 3], dt);
            step.push(t0.elapsed().as_nanos() as f64);
            let t0 = Instant::now();
            p.measure_only();
            black_box(p.lidar_range(2.0));
            rays.push(t0.elapsed().as_nanos() as f64);
        }
        let mut sim = Simulation::planned(s, plan).map_err(|e| e.to_string())?;
        for _ in 0..ticks {
            let t0 = Instant::now();
            sim.step();
            tick.push(t0.elapsed().as_nanos() as f64);
        }
    }
    let (step, baseline, rays, tick) = (stats(step), stats(baseline), stats(rays), stats(tick));
    let arm_baseline = arm_settings.map(|_| stats(arm_baseline));
    outln!(
        "{ticks} ticks × {runs} runs at dt = {dt} s ({} physics substep(s) per tick), {:?} legs{}\n",
        plugin.settings.substeps,
        plugin.settings.legs,
        if robot.arm.is_some() {
            format!(", {:?} arm", plugin.settings.arm)
        } else {
            String::new()
        }
    );
    show(&format!("rapier step, {other:?} legs (baseline)"), "µs", 1e3, &baseline);
    if let Some(b) = &arm_baseline {
        show(&format!("rapier step, {other_arm:?} arm (baseline)"), "µs", 1e3, b);
    }
    show("rapier step (solver + 6 magnet ray casts)", "µs", 1e3, &step);
    show("  of it: 6 magnet rays + the lidar ray", "µs", 1e3, &rays);
    show(
        "whole ECS tick (sense, SMC, crossing, physics, record)",
        "µs",
        1e3,
        &tick,
    );
    outln!(
        "\nreal-time factor (dt / median tick): {:.1}× (physics alone {:.1}×); ECS / physics = {:.2}×; rays {:.0} % of a step",
        dt * 1e9 / tick.median,
        dt * 1e9 / step.median,
        tick.median / step.median,
        100.0 * rays.median / step.median
    );
    outln!(
        "step with {:?} legs / with {other:?} legs (medians): {:.2}×",
        plugin.settings.legs,
        step.median / baseline.median
    );
    if let Some(b) = &arm_baseline {
        outln!(
            "step with the {:?} arm / with the {other_arm:?} arm (medians): {:.2}×",
            plugin.settings.arm,
            step.median / b.median
        );
    }
    Ok(())
}

/// The seam camera's frame: rendering it (the simulator's side) and detecting the seam in it
/// (the controller's), at the scene's optics, against the control period its rate allows.
fn camera(s: &scene::Scene, runs: usize) -> Result<(), String> {
    use ferroclimb_vision::{DetectScratch, Detection, SensorNoise, detect, render};
    let dt = s.run.dt.get();
    let Some(c) = s.robot.sensors.iter().find_map(|x| scene::spawn::seam_camera(x, dt)) else {
        return Ok(());
    };
    let o = c.optics;
    let mut frame = vec![0u8; o.pixels()];
    let mut noise = SensorNoise::new(o.pixels(), c.exposure.noise_std, s.run.seed);
    // A V groove 2 mm off centre in plates at the nominal range, as the camera sees a seam.
    let range = o.nominal_range;
    let lit = |u: f64| {
        let a = (u - 0.002).abs();
        match a {
            a if a < 0.0005 => None,
            a if a < 0.004 => Some(range + 0.004 * (0.004 - a) / 0.0035),
            _ => Some(range),
        }
    };
    let (mut drawn, mut found) = (Vec::new(), Vec::new());
    let mut scratch = DetectScratch::default();
    for _ in 0..(runs * 10).max(20) {
        let t0 = Instant::now();
        render(&o, &c.exposure, lit, &mut noise, &mut frame).map_err(|e| format!("{e:?}"))?;
        drawn.push(t0.elapsed().as_nanos() as f64);
        let t0 = Instant::now();
        black_box(detect(&o, &Detection::default(), &frame, &mut scratch).map_err(|e| e.to_string())?);
        found.push(t0.elapsed().as_nanos() as f64);
    }
    // The detector's per-column scan against the compare-and-branch one, on the last frame.
    let (mut packed, mut branching) = (Vec::new(), Vec::new());
    let (mut keys, mut pairs) = (Vec::new(), Vec::new());
    let w = o.width as usize;
    for _ in 0..(runs * 10).max(20) {
        let t0 = Instant::now();
        ferroclimb_vision::brightest_rows(black_box(&frame), w, &mut keys);
        packed.push(t0.elapsed().as_nanos() as f64);
        let t0 = Instant::now();
        ferroclimb_vision::brightest_rows_branching(black_box(&frame), w, &mut pairs);
        branching.push(t0.elapsed().as_nanos() as f64);
        black_box((&keys, &pairs));
    }
    let (drawn, found) = (stats(drawn), stats(found));
    let (packed, branching) = (stats(packed), stats(branching));
    outln!(
        "\nseam camera, {} × {} mono8 every {} ticks:",
        o.width,
        o.height,
        c.divider
    );
    show("  render a frame (simulator)", "ms", 1e6, &drawn);
    show("  detect the seam in it (controller)", "ms", 1e6, &found);
    show("    its brightest row per column, packed max", "ms", 1e6, &packed);
    show("    the same by compare and branch (baseline)", "ms", 1e6, &branching);
    outln!(
        "    packed / compare and branch (medians): {:.2}×",
        packed.median / branching.median
    );
    let per_tick = (drawn.median + found.median) / f64::from(c.divider.max(1));
    outln!(
        "  per control tick on average: {:.1} µs; the detector alone sustains {:.0} frames/s",
        per_tick / 1e3,
        1e9 / found.median
    );
    Ok(())
}
