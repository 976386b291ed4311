//! `scenes/tank_hull.ron` end to end: the rapier robot climbs the outside of a vertical tank
//! (a 3 m cylindrical hull) up its axis with the platform SMC, its pose in the hull's unrolled
//! coordinates.

mod common;

use common::root;
use ferroclimb::{
    Simulation,
    core::robot::{MagnetGap, PoseMeasurement},
    plan,
};

#[test]
fn climbs_a_tank_hull_up_its_axis_on_the_path() {
    let scene = ferroclimb::load(root().join("scenes/tank_hull.ron")).unwrap().scene;
    let p = plan(&scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    let (mut worst_gap, mut drift) = (0.0f64, 0.0f64);
    let ticks = ferroclimb::plan::ticks(&scene);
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

#[test]
fn drives_around_a_tank_hull_on_all_six_wheels() {
    use ferroclimb::core::robot::{LiftLeg, LiftLegExtension, WheelPair};
    let scene = ferroclimb::load(root().join("scenes/tank_girth.ron")).unwrap().scene;
    let p = plan(&scene).into_iter().next().unwrap();
    let mut sim = Simulation::planned(&scene, &p).unwrap();
    let (mut worst_gap, mut lowest, mut middle) = (0.0f64, f64::MAX, 0.0f64);
    for _ in 0..ferroclimb::plan::ticks(&scene) {
        sim.step();
        let w = sim.world_mut();
        lowest = lowest.min(w.query::<&PoseMeasurement>().single(w).unwrap().0.y);
        for gap in w.query::<&MagnetGap>().iter(w) {
            worst_gap = worst_gap.max(gap.0);
        }
        for (leg, ext) in w.query::<(&LiftLeg, &LiftLegExtension)>().iter(w) {
            if leg.pair == WheelPair::Middle {
                middle = ext.0;
            }
        }
    }
    let w = sim.world_mut();
    let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
    // 30 s at 0.03 m/s around the hull from x = 0, heading around throughout.
    assert!((pose.x - 0.9).abs() < 0.01 && pose.z.abs() < 0.02, "{pose:?}");
    // Every magnet stays on the steel: the middle leg holds the hull's 15 mm sag.
    assert!(worst_gap < 0.005, "a magnet opened to {worst_gap} m");
    assert!((middle - 0.01504).abs() < 0.001, "middle leg at {middle} m");
    // Gravity pulls sideways on it: it slides 16.8 mm down in the 30 s (measured).
    assert!(1.0 - lowest < 0.03, "slid {} m down", 1.0 - lowest);
}
