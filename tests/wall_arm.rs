//! `scenes/wall_arm.ron` end to end: the §4.3 task on the rapier robot on a vertical wall, the
//! arm a 5-DOF multibody on the magnet-held chassis. The CNN-SMC learns what eq. (10)'s model
//! leaves out and tracks better than the plain SMC; the robot stays where it stands.

mod common;

use common::root;
use ferroclimb::{
    Simulation,
    core::{
        arm::ArmTelemetry,
        robot::{ArmJoint, JointState, PoseMeasurement},
    },
    plan,
};

/// RMS tracking error of joints 2 and 3 over [1 s, end], the largest move of the chassis after
/// it has settled, and
/// the largest excursion of the held joints 1, 4 and 5, for the run named `name`.
fn run(name: &str) -> (f64, f64, f64) {
    let scene = ferroclimb::load(root().join("scenes/wall_arm.ron")).unwrap().scene;
    let p = plan(&scene).into_iter().find(|p| p.name == name).unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    let (mut sum, mut n, mut moved, mut held) = (0.0, 0usize, 0.0f64, 0.0f64);
    let mut start = None;
    for k in 0..ferroclimb::plan::ticks(&scene) {
        sim.step();
        let w = sim.world_mut();
        let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
        // From 0.5 s, when the robot has settled onto the wall (its magnets ramp in).
        if k >= 500 {
            let start = *start.get_or_insert(pose);
            moved = moved.max((pose.x - start.x).hypot(pose.y - start.y));
        }
        for (joint, state) in w.query::<(&ArmJoint, &JointState)>().iter(w) {
            if [1, 4, 5].contains(&joint.index) {
                held = held.max(state.q.abs());
            }
        }
        if k >= 1000 {
            let sample = w
                .query::<&ArmTelemetry>()
                .single(w)
                .unwrap()
                .0
                .expect("a fresh step each tick");
            for i in 0..2 {
                sum += (sample.q[i] - sample.reference.q[i]).powi(2);
                n += 1;
            }
        }
    }
    ((sum / n as f64).sqrt(), moved, held)
}

#[test]
fn on_the_wall_the_cnn_smc_tracks_better_than_the_smc_and_the_robot_stays() {
    let (cnn, moved, held) = run("cnn");
    let (smc, _, _) = run("smc");
    assert!(cnn < 0.01, "CNN-SMC RMS error {cnn} rad");
    assert!(cnn < smc / 5.0, "CNN-SMC {cnn} rad against SMC {smc} rad");
    // The arm's reactions do not move the magnet-held chassis, and the held joints hold.
    assert!(moved < 0.001, "the robot moved {moved} m");
    assert!(held < 0.01, "a held joint moved {held} rad");
}
