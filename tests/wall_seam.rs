//! `scenes/wall_seam.ron` end to end: the rapier robot climbs a vertical wall and crosses a
//! 90 mm weld seam with the Fig. 2 sequence; with weak magnets it refuses to lift and holds;
//! the same scene twice gives the same numbers.

mod common;

use common::{root, scene_dir};
use ferroclimb::{
    Simulation,
    core::robot::{LiftLegExtension, LiftLegTarget, Magnet, MagnetGap, PoseMeasurement},
    plan,
    scene::Scene,
};
use ferroclimb_control::crossing::{HoldReason, Phase};
use ferroclimb_plugin_control::Crossing;

/// The wall-seam scene with its robot parts edited (`from` → `to` in `parts/<part>`).
fn wall_seam(test: &str, part_edit: Option<(&str, &str, &str)>, duration: Option<f64>) -> Scene {
    let dir = scene_dir(test);
    if let Some((part, from, to)) = part_edit {
        common::edit_part(&dir, part, from, to);
    }
    let mut text = std::fs::read_to_string(root().join("scenes/wall_seam.ron")).unwrap();
    if let Some(d) = duration {
        text = text.replace("duration: 100.0", &format!("duration: {d:?}"));
    }
    let path = dir.join("wall_seam.ron");
    std::fs::write(&path, text).unwrap();
    ferroclimb::load(&path).unwrap().scene
}

fn pair_of(p: ferroclimb_control::crossing::Pair) -> ferroclimb::core::robot::WheelPair {
    use ferroclimb::core::robot::WheelPair;
    use ferroclimb_control::crossing::Pair;
    match p {
        Pair::Front => WheelPair::Front,
        Pair::Middle => WheelPair::Middle,
        Pair::Rear => WheelPair::Rear,
    }
}

fn simulation(scene: &Scene) -> Simulation {
    let p = plan(scene).into_iter().next().unwrap();
    Simulation::planned(scene, &p).unwrap()
}

#[test]
fn crosses_the_seam_without_leaving_the_wall() {
    let scene = wall_seam("wall-seam", None, None);
    let mut sim = simulation(&scene);
    let (mut highest, mut worst_slip, mut worst_gap, mut drift) = (f64::MIN, 0.0f64, 0.0f64, 0.0f64);
    let mut crossed_at = None;
    for k in 0..100_000u64 {
        sim.step();
        let w = sim.world_mut();
        let pose = w.query::<&PoseMeasurement>().single(w).unwrap().0;
        highest = highest.max(pose.y);
        worst_slip = worst_slip.max(highest - pose.y);
        drift = drift.max((pose.x - 1.0).abs());
        // Magnets of pairs down on the wall stay at their gap: nothing peels.
        let lifted: Vec<_> = w
            .query::<(&ferroclimb::core::robot::LiftLeg, &LiftLegTarget, &LiftLegExtension)>()
            .iter(w)
            .filter(|(_, t, e)| t.0 > 0.0 || e.0 > 0.002)
            .map(|(l, _, _)| l.pair)
            .collect();
        // A pair being lowered or confirmed is landing: its gap closes as it comes down.
        let landing: Vec<_> = match w.resource::<Crossing>().phase() {
            Phase::Lower(p) | Phase::Confirm { pair: p, .. } => vec![pair_of(p)],
            _ => vec![],
        };
        for (m, gap) in w.query::<(&Magnet, &MagnetGap)>().iter(w) {
            if !lifted.contains(&m.pair) && !landing.contains(&m.pair) {
                worst_gap = worst_gap.max(gap.0);
            }
        }
        let crossing = w.resource::<Crossing>();
        if crossing.crossings() == 1 && crossed_at.is_none() {
            crossed_at = Some(k);
        }
        if crossed_at.is_some_and(|c| k > c + 2000) {
            break;
        }
    }
    let crossed_at = crossed_at.expect("the robot crossed the seam");
    let w = sim.world_mut();
    assert_eq!(w.resource::<Crossing>().phase(), Phase::Driving);
    let y = w.query::<&PoseMeasurement>().single(w).unwrap().0.y;
    // The seam's far face is at y = 2.045; the rear axle (0.30 behind the centre) is past it.
    assert!(y - 0.30 > 2.045, "the rear pair is past the seam: y = {y}");
    assert!(worst_slip < 0.005, "slipped {worst_slip} m down the wall");
    assert!(drift < 0.05, "drifted {drift} m sideways");
    // A magnet that lands on a wheel still settling reads up to 1.5 mm more; a peel reads cm.
    assert!(worst_gap < 0.006, "a magnet on the wall opened to {worst_gap} m");
    assert!(crossed_at < 90_000, "crossing finished at tick {crossed_at}");
}

#[test]
fn with_weakened_magnets_it_refuses_to_lift_and_holds() {
    let scene = wall_seam(
        "wall-seam-weak",
        Some(("wheel_pair.ron", "f0: 2000.0", "f0: 1200.0")),
        Some(30.0),
    );
    let mut sim = simulation(&scene);
    let mut held_from = None;
    let mut y_at_hold = 0.0;
    for k in 0..30_000u64 {
        sim.step();
        let w = sim.world_mut();
        let y = w.query::<&PoseMeasurement>().single(w).unwrap().0.y;
        for t in w.query::<&LiftLegTarget>().iter(w) {
            assert_eq!(t.0, 0.0, "no leg may be commanded up");
        }
        if let Phase::Hold { reason, .. } = w.resource::<Crossing>().phase() {
            let HoldReason::LowMargin {
                pair,
                margin,
                threshold,
            } = reason
            else {
                panic!("holds for {reason}");
            };
            assert_eq!(pair, ferroclimb_control::crossing::Pair::Front);
            assert!(margin < threshold && threshold == 1.5, "{margin} {threshold}");
            if held_from.is_none() {
                held_from = Some(k);
                y_at_hold = y;
            }
        }
        if held_from.is_some_and(|h| k > h + 3000) {
            assert!(
                (y - y_at_hold).abs() < 0.003,
                "stands still while it holds: {y} vs {y_at_hold}"
            );
            // An operator's reset re-checks the lift: the margin is still too low, so it holds
            // again, and no leg ever went up.
            w.resource_mut::<ferroclimb::core::platform::OperatorReset>().pending = true;
            sim.step();
            let phase = sim.world().resource::<Crossing>().phase();
            assert_eq!(phase, Phase::Approach(ferroclimb_control::crossing::Pair::Front));
            sim.step();
            let phase = sim.world().resource::<Crossing>().phase();
            assert!(
                matches!(
                    phase,
                    Phase::Hold {
                        reason: HoldReason::LowMargin { .. },
                        ..
                    }
                ),
                "{phase:?}"
            );
            return;
        }
    }
    panic!("never held: {:?}", sim.world().resource::<Crossing>().phase());
}

#[test]
fn the_same_scene_twice_gives_the_same_numbers() {
    let scene = wall_seam("wall-seam-twice", None, Some(25.0));
    let a = simulation(&scene).run();
    let b = simulation(&scene).run();
    assert_eq!(a.platform.len(), 25_000);
    assert!(a.platform == b.platform, "two runs of one scene differ");
}

#[test]
fn the_imu_feels_gravity_along_the_wall_and_no_rotation_while_it_climbs_steadily() {
    let scene = wall_seam("wall-seam-imu", None, Some(1.0));
    let mut sim = simulation(&scene);
    // The mean over the last 0.5 s: contacts make single samples ripple.
    let mut imu = ferroclimb::core::robot::ImuMeasurement::default();
    for k in 0..1000 {
        sim.step();
        if k >= 500 {
            let w = sim.world_mut();
            let now = *w.query::<&ferroclimb::core::robot::ImuMeasurement>().single(w).unwrap();
            for i in 0..3 {
                imu.gyro[i] += now.gyro[i] / 500.0;
                imu.accel[i] += now.accel[i] / 500.0;
            }
        }
    }
    // Facing up a vertical wall: gravity is along −x of the body, so the specific force is +g.
    assert!((imu.accel[0] - 9.81).abs() < 0.3, "{imu:?}");
    assert!(imu.accel[1].abs() < 0.3 && imu.accel[2].abs() < 0.3, "{imu:?}");
    assert!(imu.gyro.iter().all(|g| g.abs() < 0.05), "{imu:?}");
}

#[test]
fn in_the_safe_state_on_the_wall_every_magnet_pulls_and_the_robot_stays() {
    use ferroclimb::core::{
        ControlClock, FaultCause, Safety,
        robot::{MagnetCommand, MagnetPull},
    };
    let scene = wall_seam("safe-hold", None, Some(6.0));
    let mut sim = simulation(&scene);
    for _ in 0..2000 {
        sim.step();
    }
    let w = sim.world_mut();
    let clock = *w.resource::<ControlClock>();
    w.resource_mut::<Safety>()
        .latch(FaultCause::OperatorStop { by: "test".into() }, &clock);
    let before = w.query::<&PoseMeasurement>().single(w).unwrap().0;
    for _ in 0..3000 {
        sim.step();
    }
    let w = sim.world_mut();
    let after = w.query::<&PoseMeasurement>().single(w).unwrap().0;
    assert!((after.y - before.y).abs() < 1e-3, "moved from {before:?} to {after:?}");
    for (cmd, pull) in w.query::<(&MagnetCommand, &MagnetPull)>().iter(w) {
        assert!(cmd.engaged && pull.0 > 700.0, "{cmd:?} {pull:?}");
    }
}
