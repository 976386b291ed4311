//! The paper's §4.3 arm simulation end to end: determinism, the ECS against the bare loop,
//! measured behaviour, warm start, the robustness sweep and bad CNN input.

mod common;

use common::{root, scene_dir};
use ferroclimb::{
    Simulation, bare,
    core::arm::ArmController,
    plan,
    prelude::{ArmJoint, ArmJointCommand, JointState, Safety},
    report, scene,
};

fn paper_arm() -> scene::LoadedScene {
    ferroclimb::load(root().join("scenes/paper_arm.ron")).expect("paper arm scene")
}

fn run(s: &scene::Scene, name: &str) -> ferroclimb::FinishedRun {
    let p = plan(s).into_iter().find(|p| p.name == name).expect("planned run");
    Simulation::planned(s, &p).unwrap().run()
}

fn metrics(r: &ferroclimb::FinishedRun) -> report::arm::ArmMetrics {
    assert!(r.fault.is_none(), "{}: {:?}", r.name, r.fault);
    report::arm::ArmMetrics::compute(&r.arm, 1e-3, None)
}

/// A copy of scenes/paper_arm.ron (with its weights folder) in a temp dir, edited.
/// Returns the folder (removed when the test passes) and the scene in it.
fn edited_arm_scene(test: &str, from: &str, to: &str) -> (common::Scratch, std::path::PathBuf) {
    let dir = scene_dir(test);
    std::fs::create_dir_all(dir.join("weights")).unwrap();
    std::fs::copy(
        root().join("scenes/weights/cnn_init_seed0.ron"),
        dir.join("weights/cnn_init_seed0.ron"),
    )
    .unwrap();
    let text = std::fs::read_to_string(root().join("scenes/paper_arm.ron")).unwrap();
    assert!(text.contains(from), "no `{from}`");
    let path = dir.join("scene.ron");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    (dir, path)
}

#[test]
fn same_scene_twice_gives_byte_identical_csvs() {
    let s = paper_arm();
    let (a, b) = (run(&s.scene, "cnn"), run(&s.scene, "cnn"));
    let (ca, cb) = (report::arm::arm_csv(&a.arm), report::arm::arm_csv(&b.arm));
    assert_eq!(ca.lines().count(), 10_001);
    assert!(ca == cb, "two runs differ");
    assert_eq!(a.learned, b.learned);
}

#[test]
fn the_ecs_arm_equals_the_bare_loop_bit_for_bit() {
    let s = paper_arm();
    for p in plan(&s.scene) {
        let ecs = Simulation::planned(&s.scene, &p).unwrap().run();
        let mut b = bare::arm_from_scene(&s.scene, &p).unwrap();
        let samples: Vec<_> = (0..ecs.arm.len()).map(|_| b.tick().unwrap()).collect();
        assert_eq!(ecs.arm, samples, "{}", p.name);
        assert_eq!(ecs.arm.len(), 10_000);
    }
}

#[test]
fn reproduction_keeps_its_measured_behaviour() {
    let s = paper_arm();
    let [cnn, per_sample, smc, robust] =
        ["cnn", "cnn_output_per_sample", "smc", "smc_robust"].map(|n| metrics(&run(&s.scene, n)));
    let rms = |m: &report::arm::ArmMetrics| m.rms_error_1_10s.values().map(|v| v.unwrap()).fold(0.0, f64::max);
    let tv = |m: &report::arm::ArmMetrics| m.total_variation_tau_1_10s.values().map(|v| v.unwrap()).sum::<f64>();
    // The CNN compensates what plain SMC leaves: an order of magnitude less RMS error.
    assert!(rms(&cnn) < 0.1 * rms(&smc), "{} vs {}", rms(&cnn), rms(&smc));
    assert!(rms(&per_sample) < rms(&cnn));
    // The output-layer, per-sample variant settles below 0.01 within 0.5 s; plain SMC never does.
    assert!(per_sample.settling_at("e", 0.01).is_some_and(|t| t <= 0.5));
    assert_eq!(smc.settling_at("e", 0.01), None);
    // Robust SMC buys accuracy with switching: its torque varies 1000× more than plain SMC's.
    assert!(tv(&robust) > 1000.0 * tv(&smc));
    assert!(rms(&robust) < rms(&smc));
}

#[test]
fn the_tuned_cnn_smc_settles_within_half_a_second_and_chatters_no_more_than_the_papers() {
    let tuned = ferroclimb::load(root().join("scenes/paper_arm_tuned.ron")).expect("tuned arm scene");
    let (paper, tuned) = (
        metrics(&run(&paper_arm().scene, "cnn")),
        metrics(&run(&tuned.scene, "cnn")),
    );
    let settles = |m: &report::arm::ArmMetrics| m.settling_at("e", 0.01).unwrap_or(f64::INFINITY);
    assert!(settles(&paper) > 0.5, "the paper's values: {}", settles(&paper));
    assert!(settles(&tuned) <= 0.5, "tuned: {}", settles(&tuned));
    for (joint, p) in &paper.hf_rms_tau_above_50hz_1_10s {
        let t = tuned.hf_rms_tau_above_50hz_1_10s[joint];
        assert!(
            t <= *p,
            "HFrms of {joint} on [1, 10] s: tuned {t:?} against the paper's {p:?}"
        );
    }
    // The worse joint's RMS error on [1, 10] s (the claims' measure) is no larger.
    let worst = |m: &report::arm::ArmMetrics| m.rms_error_1_10s.values().map(|v| v.unwrap()).fold(0.0, f64::max);
    assert!(worst(&tuned) <= worst(&paper), "{} vs {}", worst(&tuned), worst(&paper));
}

#[test]
fn warm_start_from_saved_weights_shrinks_the_first_half_second() {
    // Learn on the paper's run, save the weights as a file, start a run on the reference from them.
    let s = paper_arm();
    let learned = run(&s.scene, "cnn").learned.expect("the CNN learned");
    let from = "compensator: Cnn(init: File(\"weights/cnn_init_seed0.ron\"), update: PerTime, layers: All)";
    let (_dir, path) = edited_arm_scene("warm", from, "compensator: Cnn(init: File(\"weights/learned.ron\"))");
    let dir = path.parent().unwrap();
    std::fs::write(
        dir.join("weights/learned.ron"),
        scene::weights::weights_text(&learned.1, &learned.0),
    )
    .unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // Start on the reference, q(0) = q_d(0) = (1, 0).
    let on_reference = text.replacen("{\"q2\": 1.0, \"q3\": 1.0,", "{\"q2\": 1.0, \"q3\": 0.0,", 1);
    assert_ne!(on_reference, text);
    std::fs::write(&path, &on_reference).unwrap();
    let warm = ferroclimb::load(&path).unwrap();
    let cold_text = on_reference.replacen(
        "File(\"weights/learned.ron\")",
        "File(\"weights/cnn_init_seed0.ron\")",
        1,
    );
    std::fs::write(&path, cold_text).unwrap();
    let cold = ferroclimb::load(&path).unwrap();
    let first = |s: &scene::LoadedScene| metrics(&run(&s.scene, "cnn")).max_error_until_0_5s.unwrap();
    let (w, c) = (first(&warm), first(&cold));
    assert!(w < 0.5 * c, "warm {w} vs cold {c}");
}

#[test]
fn nominal_mass_sweep_plans_one_run_per_scale() {
    let (_dir, path) = edited_arm_scene(
        "sweep",
        "seed: 0,",
        "seed: 0, nominal_mass_sweep: [0.5, 0.8, 1.0, 1.5],",
    );
    let s = ferroclimb::load(&path).unwrap();
    let names: Vec<String> = plan(&s.scene).into_iter().map(|p| p.name).collect();
    assert_eq!(names.len(), 16);
    assert_eq!(names[..4], ["cnn@0.5", "cnn@0.8", "cnn@1", "cnn@1.5"]);
    let p = plan(&s.scene).into_iter().find(|p| p.name == "smc@1.5").unwrap();
    assert_eq!(p.mass_scale, 1.5);
}

/// The nominal model the spawned arm controller believes in.
fn nominal(sim: &Simulation) -> ferroclimb::model::arm::TwoLinkArm {
    let world = sim.world();
    let mut controllers = world.try_query::<&ArmController>().unwrap();
    controllers.iter(world).next().expect("an arm controller").gains.nominal
}

#[test]
fn the_sweep_scale_and_the_controller_scale_reach_the_run() {
    let (_dir, path) = edited_arm_scene(
        "sweep-reaches",
        "Arm(name: \"smc\"),",
        "Arm(name: \"smc\", nominal_mass_scale: 1.2),",
    );
    let s = ferroclimb::load(&path).unwrap();
    let plant = scene::spawn::arm_plant(&s.scene).unwrap();
    // A controller built on its own takes its own scale (not a default written elsewhere).
    let smc = s.scene.controllers.iter().find(|c| c.name() == "smc").unwrap();
    let sim = Simulation::new(&s.scene, smc).unwrap();
    assert_eq!(nominal(&sim), plant.with_mass_scale(1.2));
    // Each run of a sweep takes the sweep's scale.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replacen("seed: 0,", "seed: 0, nominal_mass_sweep: [0.5, 1.5],", 1),
    )
    .unwrap();
    let s = ferroclimb::load(&path).unwrap();
    for (name, k) in [("smc@0.5", 0.5), ("smc@1.5", 1.5), ("cnn@0.5", 0.5)] {
        let p = plan(&s.scene).into_iter().find(|p| p.name == name).unwrap();
        let sim = Simulation::planned(&s.scene, &p).unwrap();
        assert_eq!(nominal(&sim), plant.with_mass_scale(k), "{name}");
    }
}

#[test]
fn weights_of_the_wrong_shape_are_refused_at_check() {
    let (_dir, path) = edited_arm_scene(
        "bad-shape",
        "Cnn(init: File(\"weights/cnn_init_seed0.ron\"), update: PerTime",
        "Cnn(shape: (delays: 6, conv1_kernels: 5, conv1_width: 2, conv2_kernels: 5), init: File(\"weights/cnn_init_seed0.ron\"), update: PerTime",
    );
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    assert!(err.contains("cnn_init_seed0.ron:"), "{err}");
    assert!(
        err.contains(": layer `w2` is 5 × 4; the CNN shape needs 5 × 5"),
        "{err}"
    );
    assert!(
        err.contains("note: initial weights of controller `cnn`, given at "),
        "{err}"
    );
}

#[test]
fn non_finite_weights_are_refused_with_their_position() {
    let (_dir, path) = edited_arm_scene(
        "nan-weights",
        "File(\"weights/cnn_init_seed0.ron\"), update: PerTime",
        "File(\"weights/nan.ron\"), update: PerTime",
    );
    let dir = path.parent().unwrap();
    let good = std::fs::read_to_string(dir.join("weights/cnn_init_seed0.ron")).unwrap();
    std::fs::write(dir.join("weights/nan.ron"), good.replacen("b1: [", "b1: [NaN, ", 1)).unwrap();
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    let (l, c) = common::position_of(&good.replacen("b1: [", "b1: [NaN, ", 1), "NaN");
    assert!(
        err.contains(&format!("nan.ron:{l}:{c}: `b1`: found NaN, expected a finite number")),
        "{err}"
    );
}

#[test]
fn a_diverging_learning_rate_faults_and_the_arm_holds() {
    let (_dir, path) = edited_arm_scene(
        "diverge",
        "update: PerSample, layers: OutputOnly",
        "update: PerSample, layers: All, rate_weights: 500.0, rate_biases: 500.0",
    );
    let s = ferroclimb::load(&path).unwrap();
    let p = plan(&s.scene)
        .into_iter()
        .find(|p| p.name == "cnn_output_per_sample")
        .unwrap();
    let mut sim = Simulation::planned(&s.scene, &p).unwrap();
    while !sim.world().resource::<Safety>().is_faulted() {
        sim.step();
    }
    let fault = sim.world().resource::<Safety>().fault().unwrap().to_string();
    assert!(
        fault.contains("arm controller: CNN output") && fault.contains("online learning diverged"),
        "{fault}"
    );
    sim.step();
    let world = sim.world_mut();
    for (joint, state, cmd) in world.query::<(&ArmJoint, &JointState, &ArmJointCommand)>().iter(world) {
        assert_eq!(*cmd, ArmJointCommand::Hold(state.q), "joint {} holds", joint.index);
        assert_eq!(state.dq, 0.0, "joint {} is still", joint.index);
    }
    let run = sim.finish();
    assert!(
        run.arm
            .iter()
            .all(|s| s.tau.iter().all(|t| t.is_finite() && t.abs() <= 1000.0))
    );
}

#[test]
fn the_robot_carries_its_arm_geometry_from_the_scene() {
    use ferroclimb::{core::arm::ArmKinematics, model::arm5::Joints5};
    let s = paper_arm();
    let mut sim = Simulation::planned(&s.scene, &plan(&s.scene)[0]).unwrap();
    let world = sim.world_mut();
    let geometry = world.query::<&ArmKinematics>().single(world).unwrap().0;
    // paper_robot.ron: base 0.10 m, a2 = 0.23 m, a3 = 0.27 m, link 4 + torch 0.10 + 0.05 m.
    assert_eq!(
        (geometry.base_height, geometry.a2, geometry.a3, geometry.tool),
        (0.10, 0.23, 0.27, 0.15000000000000002)
    );
    // Stretched straight out of the base (q = 0) the tip is every link's length away.
    let tip = geometry.tip(&Joints5::zeros());
    assert!(
        tip.x.abs() < 1e-12 && tip.y.abs() < 1e-12 && (tip.z - 0.75).abs() < 1e-12,
        "{tip}"
    );
    // The torch reaches a point of the workspace by IK within the joint limits.
    let target = geometry.forward(&Joints5::new(0.3, 0.4, 0.8, -0.6, 0.2));
    let q = geometry
        .inverse(&target, &Joints5::new(0.2, 0.5, 0.6, -0.4, 0.0), 0.02, 1e-10)
        .unwrap();
    assert!((geometry.forward(&q) - target).norm() < 1e-9);
}

#[test]
fn a_weights_file_that_cannot_be_read_is_refused_where_the_scene_names_it() {
    let dir = common::scene_dir("missing-weights");
    let text = std::fs::read_to_string(root().join("scenes/paper_arm_warm.ron"))
        .unwrap()
        .replace("weights/cnn_init_seed0.ron", "weights/missing.ron");
    let path = dir.join("scene.ron");
    std::fs::write(&path, &text).unwrap();
    let err = ferroclimb::load(&path).unwrap_err().to_string();
    let (l, c) = common::position_of(&text, "\"weights/missing.ron\"");
    // The path it tried is quoted (shortened in the middle when long, so a deep temp dir
    // still shows the file).
    assert!(
        err.starts_with(&format!("{}:{l}:{c}: cannot read weights file `", path.display()))
            && err.contains("/weights/missing.ron`: "),
        "{err}"
    );
}
