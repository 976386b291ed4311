//! Faults put the robot in its safe state and say why: a NaN or out-of-range sensor value,
//! and a controller singularity.

mod common;

use common::{edited_scene, scene_dir};
use ferroclimb::prelude::*;

fn simulation(test: &str, from: &str, to: &str) -> Simulation {
    let dir = scene_dir(test);
    let loaded = ferroclimb::load(edited_scene(&dir, "scene.ron", from, to)).unwrap();
    let controller = loaded.scene.controllers[0].clone();
    Simulation::new(&loaded.scene, &controller).unwrap()
}

/// An operator's stop, then `ticks` ticks held.
fn stop_and_hold(sim: &mut Simulation, ticks: usize) {
    let clock = *sim.world().resource::<ControlClock>();
    sim.world()
        .resource::<Safety>()
        .report(FaultCause::OperatorStop { by: "test".into() }, &clock);
    for _ in 0..ticks {
        sim.step();
    }
}

fn assert_safe(sim: &mut Simulation) {
    let world = sim.world_mut();
    let wheels: Vec<f64> = world.query::<&WheelSpeedCommand>().iter(world).map(|w| w.0).collect();
    assert_eq!(wheels, [0.0, 0.0], "driven wheels stopped");
    for (ext, target) in world.query::<(&LiftLegExtension, &LiftLegTarget)>().iter(world) {
        assert_eq!(ext.0, target.0, "legs hold");
    }
    for (state, cmd) in world.query::<(&JointState, &ArmJointCommand)>().iter(world) {
        assert_eq!(*cmd, ArmJointCommand::Hold(state.q), "arm holds");
    }
    let magnets = world.query::<(&Magnet, &MagnetGap)>().iter(world).count();
    assert_eq!(magnets, 6, "magnets stay on the robot");
}

#[test]
fn nan_pose_latches_a_fault_and_stops_the_wheels() {
    let mut sim = simulation(
        "nan-pose",
        "backend: Model()",
        "backend: Model(inject: [NonFinitePose(at: 0.5)])",
    );
    for _ in 0..500 {
        sim.step();
    }
    assert!(!sim.world().resource::<Safety>().is_faulted());
    sim.step();
    let fault = sim
        .world()
        .resource::<Safety>()
        .fault()
        .cloned()
        .expect("fault latched");
    assert_eq!(
        fault.to_string(),
        "fault at t = 0.500 s (tick 500): pose x reading is NaN"
    );
    assert_safe(&mut sim);
    // It stays latched and safe on later ticks, and the encoders read the stop.
    for _ in 0..10 {
        sim.step();
    }
    assert_safe(&mut sim);
    let world = sim.world_mut();
    assert!(world.query::<&WheelSpeed>().iter(world).all(|w| w.0 == 0.0));
    let run = sim.finish();
    assert_eq!(run.platform.len(), 500, "nothing recorded from the faulted tick on");
    assert!(run.platform.iter().all(|s| s.twist.iter().all(|v| v.is_finite())));
}

#[test]
fn out_of_range_pose_latches_a_fault() {
    let mut sim = simulation(
        "jump-pose",
        "backend: Model()",
        "backend: Model(inject: [PoseOffset(at: 0.25, dx: 5000.0)])",
    );
    let run = {
        for _ in 0..300 {
            sim.step();
        }
        assert_safe(&mut sim);
        sim.finish()
    };
    let fault = run.fault.expect("fault");
    assert_eq!(fault.tick, 250);
    assert!(fault.to_string().ends_with("is outside ±1000"), "{fault}");
}

#[test]
fn controller_singularity_is_a_fault_not_a_nan() {
    // At t = 0 the eq. 7 denominator is 1 + A_ye (x_e + d̂) ≈ 0.1686 + 0.96 d̂: zero near −0.1756.
    let sim = simulation("singular", "d_hat0: 0.06,", "d_hat0: -0.1756,");
    let run = sim.run();
    let fault = run.fault.expect("fault");
    assert_eq!(fault.tick, 0);
    let text = fault.to_string();
    assert!(text.contains("platform controller: eq. 7 denominator"), "{text}");
    assert!(text.contains("is too close to zero (d̂ = -0.1756)"), "{text}");
    assert!(run.platform.is_empty());
}

#[test]
fn after_a_reset_the_path_goes_on_from_where_the_robot_stood() {
    let dir = scene_dir("reset-path");
    let loaded = ferroclimb::load(edited_scene(&dir, "scene.ron", "", "")).unwrap();
    let controller = loaded.scene.controllers[0].clone();
    let mut sim = Simulation::new(&loaded.scene, &controller).unwrap();
    let reference = |sim: &mut Simulation| {
        let world = sim.world_mut();
        let t = world.query::<&PlatformTelemetry>().single(world).unwrap().0.unwrap();
        t.reference.pose
    };
    for _ in 0..500 {
        sim.step();
    }
    let before = reference(&mut sim);
    stop_and_hold(&mut sim, 300);
    assert!(sim.world().resource::<Safety>().is_faulted());
    sim.world().resource::<Safety>().request_reset();
    // The reset clears at this tick's guard; the controller steps again on the next.
    sim.step();
    sim.step();
    assert!(!sim.world().resource::<Safety>().is_faulted());
    // The reference resumes a tick or two after where it stopped, not 300 ticks on (0.45 m).
    let after = reference(&mut sim);
    let ahead = ((after.x - before.x).powi(2) + (after.y - before.y).powi(2)).sqrt();
    assert!(ahead < 0.01, "the reference moved {ahead} m during the hold");
}

#[test]
fn a_held_arm_neither_learns_nor_lets_its_reference_run_on() {
    let loaded = ferroclimb::load(common::root().join("scenes/paper_arm.ron")).unwrap();
    let cnn = loaded
        .scene
        .controllers
        .iter()
        .find(|c| c.name().contains("cnn"))
        .expect("a CNN arm controller")
        .clone();
    let mut sim = Simulation::new(&loaded.scene, &cnn).unwrap();
    let weights = |sim: &mut Simulation| {
        let world = sim.world_mut();
        let c = world
            .query::<&ferroclimb::core::arm::ArmCompensator>()
            .single(world)
            .unwrap();
        c.0.as_ref().map(|n| n.weights().clone())
    };
    for _ in 0..500 {
        sim.step();
    }
    let (learned, path) = (weights(&mut sim), sim.world().resource::<ReferenceClock>().ticks);
    stop_and_hold(&mut sim, 300);
    assert_safe(&mut sim);
    // Held for 300 ticks: the CNN learned nothing and the reference's time stood still.
    assert_eq!(weights(&mut sim), learned, "the CNN learned while the arm was held");
    let held = sim.world().resource::<ReferenceClock>().ticks;
    assert!(
        held <= path + 1,
        "the reference ran on from tick {path} to {held} while held"
    );
    sim.world().resource::<Safety>().request_reset();
    for _ in 0..10 {
        sim.step();
    }
    assert!(!sim.world().resource::<Safety>().is_faulted());
    let after = sim.world().resource::<ReferenceClock>().ticks;
    assert!(
        (held + 5..=held + 11).contains(&after),
        "after the reset the reference goes on: {held} → {after}"
    );
    assert_ne!(weights(&mut sim), learned, "and the CNN learns again");
}
