//! `ferroclimb run`: every controller of a scene in this process, and the outputs of a run
//! (CSVs, metrics.json, plots, the claims) that `launch` writes the same way.

use std::path::PathBuf;

use ferroclimb::{
    FinishedRun,
    report::{self, ControllerMetrics},
    scene::{self, LoadedScene},
};

/// The output folder: `--out`, else the scene's `run.output`, else `out/<scene name>`.
pub(crate) fn output_dir(loaded: &LoadedScene, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| {
        let configured = &loaded.scene.run.output;
        if configured.is_empty() {
            PathBuf::from("out").join(&loaded.scene.name)
        } else {
            PathBuf::from(configured)
        }
    })
}

/// A finished `ferroclimb run`: the scene, each controller's run and the files written.
pub(crate) struct Executed {
    loaded: LoadedScene,
    runs: Vec<FinishedRun>,
    outputs: report::Outputs,
    dir: PathBuf,
}

impl Executed {
    /// The paper's claims the run's outputs judged.
    pub(crate) fn claims(&self) -> &[ferroclimb::report::Claim] {
        &self.outputs.claims
    }
}

/// Loads the scene, runs every controller in this process and writes the outputs.
pub(crate) fn execute(path: &std::path::Path, out: Option<PathBuf>) -> Result<Executed, String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    let dir = output_dir(&loaded, out);
    tracing::info!(scene = %loaded.scene.name, out = %dir.display(), "running");
    let runs = run_with_progress(&loaded.scene)?;
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    for r in &runs {
        save_weights(&dir, r)?;
    }
    write(loaded, dir, runs)
}

/// Every planned run of the scene, one after another, with a progress line on stderr when
/// they are long (100 000 ticks or more in all).
fn run_with_progress(scene: &ferroclimb::scene::Scene) -> Result<Vec<FinishedRun>, String> {
    let plans = ferroclimb::plan(scene);
    let per_run = ferroclimb::ticks(scene);
    let total = per_run * plans.len() as u64;
    let mut progress = (total >= 100_000).then(|| super::progress::Progress::new("run", "ticks", total as usize));
    let mut runs = Vec::with_capacity(plans.len());
    for (k, p) in plans.iter().enumerate() {
        let mut sim = ferroclimb::Simulation::planned(scene, p).map_err(|e| e.to_string())?;
        let before = k as u64 * per_run;
        sim.run_to_end_with(1000, |tick, _| {
            if let Some(p) = progress.as_mut() {
                p.update((before + tick) as usize);
            }
        });
        runs.push(sim.finish());
    }
    if let Some(p) = progress.as_mut() {
        p.update(total as usize);
        p.finish();
    }
    Ok(runs)
}

/// Learned CNN weights, so a later scene can start from them (`init: File(...)`).
pub(crate) fn save_weights(dir: &std::path::Path, r: &FinishedRun) -> Result<(), String> {
    if let Some((shape, weights)) = &r.learned {
        let path = dir.join(format!("{}_weights.ron", r.name));
        report::csv::write_atomic(&path, scene::weights::weights_text(weights, shape).as_bytes())
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// Writes the CSVs, metrics.json, plots and the expanded scene for finished runs.
pub(crate) fn write(loaded: LoadedScene, dir: PathBuf, runs: Vec<FinishedRun>) -> Result<Executed, String> {
    let s = &loaded.scene;
    let g = scene::spawn::surface_gravity(s);
    let outputs = report::write_outputs(
        &dir,
        &s.name,
        s.run.dt.get(),
        s.robot.body.centroid_offset.get(),
        &runs,
        &scene::expand(s),
        [g.x, g.y, g.z],
    )
    .map_err(|e| e.to_string())?;
    Ok(Executed {
        loaded,
        runs,
        outputs,
        dir,
    })
}

/// Runs every controller of the scene in this process, writes the outputs, prints the summary.
pub(crate) fn run(path: &std::path::Path, out: Option<PathBuf>) -> Result<(), String> {
    print_summary(execute(path, out)?)
}

/// What `run` and `launch` print: a line per run, the claims, and the faults as the error.
pub(crate) fn print_summary(executed: Executed) -> Result<(), String> {
    let Executed {
        loaded,
        runs,
        outputs,
        dir,
    } = executed;
    let s = &loaded.scene;
    outln!("scene `{}`: {} run(s), output in {}", s.name, runs.len(), dir.display());
    let show = |t: Option<f64>| t.map_or("never".to_string(), |t| format!("{t:.3} s"));
    let num = |x: Option<f64>| x.map_or("n/a".to_string(), |v| format!("{v:.2e}"));
    for r in &runs {
        match &outputs.controllers[&r.name] {
            ControllerMetrics::Platform(m) => {
                let st = |sig: &str| show(m.settling_at(sig, 0.01).and_then(report::Settling::time));
                outln!(
                    "  {:<24} {} ticks, t(|e|<0.01): x_e {}, y_e {}, θ_e {}; d̂ end {:.5} m; HFrms>50Hz v {:.2e}, ω {:.2e}",
                    r.name,
                    m.ticks,
                    st("x_e"),
                    st("y_e"),
                    st("theta_e"),
                    m.d_hat_final.unwrap_or(f64::NAN),
                    m.hf_rms_above_50hz["v"],
                    m.hf_rms_above_50hz["omega"],
                );
            }
            ControllerMetrics::Arm(m) => outln!(
                "  {:<24} {} ticks, t(max|e|<0.01) {}, t(max|e|<0.001) {}; max|e| on [0,0.5] s {}, after 0.5 s {}, after 1 s {}; \
                 RMS e [1,10] s {} / {}; TV τ [1,10] s {} / {}",
                r.name,
                m.ticks,
                show(m.settling_at("e", 0.01)),
                show(m.settling_at("e", 0.001)),
                num(m.max_error_until_0_5s),
                num(m.max_error_after_0_5s),
                num(m.max_error_after_1s),
                num(m.rms_error_1_10s["e2"]),
                num(m.rms_error_1_10s["e3"]),
                num(m.total_variation_tau_1_10s["tau2"]),
                num(m.total_variation_tau_1_10s["tau3"]),
            ),
        }
        if let Some(f) = &r.fault {
            outln!(
                "  {:<24} FAULTED at t = {:.3} s (tick {}): {}",
                "",
                f.t,
                f.tick,
                f.cause
            );
        }
        if let Some(c) = outputs.crossing.get(&r.name) {
            let physics = format!(
                "max slip down {:.1} mm; max gap on the wall {:.1} mm; max lift {:.1} mm",
                c.max_slip_down_m * 1e3,
                c.max_gap_on_wall_m * 1e3,
                c.max_lift_m * 1e3
            );
            match c.min_adhesion_margin {
                Some(margin) => {
                    let crossed = match c.crossing_time_s {
                        Some(t) if c.crossings > 0 => {
                            format!("{} obstacle(s) crossed, the first in {t:.3} s", c.crossings)
                        }
                        _ => "no obstacle crossed".to_string(),
                    };
                    outln!(
                        "  {:<24} crossing: {crossed}; min adhesion margin {margin:.2}; {physics}; ends {}",
                        "",
                        c.final_phase
                    );
                }
                None => outln!("  {:<24} physics: {physics}", ""),
            }
            if let Some(w) = &c.wheel_contacts {
                let (label, p) = match &w.turning {
                    Some(t) => ("while turning", t),
                    None => ("over the run", &w.run),
                };
                let three = |a: [f64; 3], f: &dyn Fn(f64) -> String| a.map(f).join("/");
                outln!(
                    "  {:<24} wheels {label} (front/middle/rear): load {} N, friction used {}, sliding {} % of ticks",
                    "",
                    three(p.mean_load_n, &|x| format!("{x:.0}")),
                    three(p.mean_grip, &|x| format!("{x:.2}")),
                    three(p.sliding, &|x| format!("{:.0}", x * 100.0)),
                );
            }
        }
    }
    if !outputs.claims.is_empty() {
        outln!();
        crate::print_out(&report::table(&outputs.claims))?;
    }
    let faults: Vec<String> = runs
        .iter()
        .filter_map(|r| r.fault.as_ref().map(|f| format!("controller `{}`: {f}", r.name)))
        .collect();
    if faults.is_empty() {
        Ok(())
    } else {
        Err(faults.join("; "))
    }
}
