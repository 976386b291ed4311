//! `scenes/tank_hull.ron` end to end: the rapier robot climbs the outside of a vertical tank
//! (a 3 m cylindrical hull) up its axis with the platform SMC, its pose in the hull's unrolled
//! coordinates.

mod common;

use common::root;
use ferroclimb::{
    Simulation,
    core::robot::{MagnetGap, PoseMeasurement},
    plan, scene,
};

#[test]
fn climbs_a_tank_hull_up_its_axis_on_the_path() {
    let scene = scene::load(root().join("scenes/tank_hull.ron")).unwrap().scene;
    let p = plan(&scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    let (mut worst_gap, mut drift) = (0.0f64, 0.0f64);
    let ticks = ferroclimb::sim::ticks(&scene);
    for _ in 0..ticks {
        sim.step();
        let w = sim.world_mut();
        let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
        drift = drift.max(pose.x.abs());
        for gap in w.query::<&MagnetGap>().iter(w) {
            worst_gap = worst_gap.max(gap.0);
        }
    }
    let w = sim.world_mut();
    let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
    // 30 s at 0.03 m/s from y = 1 m, heading up the axis throughout.
    assert!((pose.y - 1.9).abs() < 0.01, "{pose:?}");
    assert!((pose.z - std::f64::consts::FRAC_PI_2).abs() < 0.01, "{pose:?}");
    assert!(drift < 0.01, "drifted {drift} m around the hull");
    // The magnets sit 1.3 mm further out than on a plane (the wheels touch at their inner rims).
    assert!(worst_gap < 0.0055, "a magnet opened to {worst_gap} m");
}
