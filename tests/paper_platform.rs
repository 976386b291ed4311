//! The paper's §4.1 simulation end to end: determinism, the ECS against bare functions, and
//! the behaviour the reproduction is expected to keep.

mod common;

use ferroclimb::{bare, report, run_scene, scene};

fn paper() -> scene::LoadedScene {
    ferroclimb::load(common::root().join("scenes/paper_platform.ron")).expect("paper scene")
}

#[test]
fn same_scene_twice_gives_byte_identical_csvs() {
    let s = paper();
    let (a, b) = (run_scene(&s.scene).unwrap(), run_scene(&s.scene).unwrap());
    assert_eq!(a.len(), 2);
    for (x, y) in a.iter().zip(&b) {
        let (cx, cy) = (
            report::csv::platform_csv(&x.platform),
            report::csv::platform_csv(&y.platform),
        );
        assert_eq!(cx.lines().count(), 10_001, "header + one row per tick");
        assert!(cx == cy, "controller {} differs between two runs", x.name);
    }
}

#[test]
fn the_ecs_adds_nothing_to_the_numbers() {
    // The tick through the schedule and the same math as a plain loop agree bit for bit.
    let s = paper();
    let runs = run_scene(&s.scene).unwrap();
    for (i, run) in runs.iter().enumerate() {
        let mut b = bare::from_scene(&s.scene, i).unwrap();
        let bare_samples: Vec<_> = (0..run.platform.len()).map(|_| b.tick().unwrap()).collect();
        assert_eq!(run.platform, bare_samples, "controller {}", run.name);
    }
}

#[test]
fn reproduction_keeps_its_measured_behaviour() {
    let s = paper();
    let runs = run_scene(&s.scene).unwrap();
    let metrics = |name: &str| {
        let r = runs.iter().find(|r| r.name == name).unwrap();
        assert!(r.fault.is_none(), "{name}: {:?}", r.fault);
        report::PlatformMetrics::compute(&r.platform, 1e-3, 0.025, None)
    };
    let (new, trad) = (metrics("new"), metrics("traditional"));
    let settle = |m: &report::PlatformMetrics, sig: &str, thr: f64| m.settling_at(sig, thr).and_then(|s| s.time());

    // Both converge; the new law's x_e settles well within 1 s, the pose errors within 4 s.
    for sig in ["x_e", "y_e", "theta_e"] {
        let t = settle(&new, sig, 0.01).unwrap_or(f64::INFINITY);
        assert!(t < 4.0, "new {sig} settles at {t}");
        assert!(settle(&trad, sig, 0.01).is_some(), "traditional {sig}");
    }
    assert!(settle(&new, "x_e", 0.01).unwrap() < 1.0);
    // The new law is faster than the constant-rate law on every pose error.
    for sig in ["x_e", "y_e", "theta_e"] {
        assert!(settle(&new, sig, 0.01) < settle(&trad, sig, 0.01), "{sig}");
    }
    // Chattering on the surface: the constant-rate law switches every tick.
    let tv = |m: &report::PlatformMetrics, k| m.total_variation_after_2s[k];
    assert!(
        tv(&trad, "v") > 100.0 * tv(&new, "v"),
        "{} vs {}",
        tv(&trad, "v"),
        tv(&new, "v")
    );
    assert!(tv(&trad, "omega") > 100.0 * tv(&new, "omega"));
    // d̂ is driven away from d by the t = 0 transient and stays bounded (not identified).
    let d_end = new.d_hat_final.unwrap();
    assert!((-0.05..-0.04).contains(&d_end), "d̂ end {d_end}");
}

#[test]
fn claims_table_reports_every_claim_with_a_verdict() {
    let s = paper();
    let runs = run_scene(&s.scene).unwrap();
    let m: Vec<_> = runs
        .iter()
        .map(|r| report::PlatformMetrics::compute(&r.platform, 1e-3, 0.025, None))
        .collect();
    let claims = report::platform_claims(&m[0], &m[1], 0.025);
    assert_eq!(claims.len(), 5);
    let verdicts: Vec<_> = claims.iter().map(|c| c.verdict).collect();
    use report::Verdict::{DoesNotHold, Holds};
    assert_eq!(verdicts, [DoesNotHold, DoesNotHold, DoesNotHold, Holds, Holds]);
}

/// The §4.1 run `new` of a scene, after setting the numbers at `changes` (scene paths).
fn new_run_of(file: &str, changes: &[(&str, f64)]) -> report::PlatformMetrics {
    use scene::path::{Change, ScenePath, set};
    let path = common::root().join(file);
    let text = scene::expand(&ferroclimb::load(&path).expect("scene").scene);
    let edits: Vec<_> = changes
        .iter()
        .map(|(p, v)| (ScenePath::parse(p).unwrap(), Change::To(*v)))
        .collect();
    let edited = set(&text, &edits).unwrap();
    let s = ferroclimb::Registry::paper()
        .load_str(&path, &edited)
        .expect("edited scene");
    let runs = run_scene(&s.scene).unwrap();
    let r = runs.iter().find(|r| r.name == "new").unwrap();
    assert!(r.fault.is_none(), "{file} {changes:?}: {:?}", r.fault);
    report::PlatformMetrics::compute(&r.platform, 1e-3, s.scene.robot.body.centroid_offset.get(), None)
}

#[test]
fn the_tuned_gains_settle_within_two_seconds_and_chatter_no_more_than_the_papers() {
    let slowest = |m: &report::PlatformMetrics| {
        ["x_e", "y_e", "theta_e"]
            .iter()
            .map(|sig| m.settling_at(sig, 0.01).and_then(|s| s.time()).unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max)
    };
    let paper = new_run_of("scenes/paper_platform.ron", &[]);
    let tuned = new_run_of("scenes/paper_platform_tuned.ron", &[]);
    assert!(slowest(&paper) > 3.0, "the paper's gains: {}", slowest(&paper));
    assert!(slowest(&tuned) < 2.0, "tuned: {}", slowest(&tuned));
    for k in ["v", "omega"] {
        for (what, p, t) in [
            (
                "after 2 s",
                paper.hf_rms_above_50hz_after_2s[k],
                tuned.hf_rms_above_50hz_after_2s[k],
            ),
            ("whole run", paper.hf_rms_above_50hz[k], tuned.hf_rms_above_50hz[k]),
        ] {
            assert!(t <= p, "HFrms of {k} {what}: tuned {t:e} against the paper's {p:e}");
        }
    }
    // Within the range it was tuned for: another true offset, its reference the path that
    // offset makes (eq. 4's premise), still within 2 s.
    for d in [0.0, 0.05] {
        let m = new_run_of(
            "scenes/paper_platform_tuned.ron",
            &[("robot.body.centroid_offset", d), ("controllers[new].reference.d", d)],
        );
        assert!(slowest(&m) < 2.0, "d = {d}: {}", slowest(&m));
    }
    // A reference built for another d than the robot's cannot be followed to 0.01: with
    // s1 = x_e → 0, θ_e keeps about |d − d_ref| ω_d / v_d = 0.0167 rad.
    let off = new_run_of(
        "scenes/paper_platform_tuned.ron",
        &[("robot.body.centroid_offset", 0.0)],
    );
    let theta = off.max_error_after_2s["theta_e"].unwrap();
    assert!((0.015..0.019).contains(&theta), "θ_e after 2 s {theta}");
}
