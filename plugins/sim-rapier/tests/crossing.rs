//! The Fig. 2 crossing in rapier, without the ECS: the pure state machine drives the physics
//! over a 90 mm weld seam on a vertical wall.

use ferroclimb_control::crossing::{CrossingConfig, CrossingInput, CrossingMachine, Drive, Phase};
use ferroclimb_model::{
    Pose,
    adhesion::{AdhesionLoad, SupportPoint, margin},
    magnet::PullCurve,
};
use ferroclimb_sim_rapier::{
    physics::Physics,
    spec::{Bar, PairSpec, PhysicsSettings, RobotSpec, Steel, WorldSpec},
};
use nalgebra::{Vector2, Vector3};

fn robot(f0: f64) -> RobotSpec {
    let pair = |axle_x: f64| PairSpec {
        axle_x,
        track: 0.40,
        radius: 0.05,
        driven: true,
        pull: PullCurve::InverseSquare { f0, g0: 0.005 },
        rest_gap: 0.003,
        switchable: true,
        stroke: 0.10,
        leg_speed: 0.02,
    };
    RobotSpec {
        mass: 80.0,
        payload: 200.0,
        size: [0.78, 0.45, 0.30],
        centroid_offset: 0.025,
        belly: 0.13,
        pairs: [pair(0.30), pair(0.0), pair(-0.30)],
        initial: Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        lidar_height: 0.045,
        arm: None,
    }
}

/// Margin of the other pairs if `lifted` were up, their magnets at rest gap.
fn lift_margins(r: &RobotSpec, theta: f64) -> [f64; 3] {
    let weight = 80.0 * 9.81 + 200.0;
    let load = AdhesionLoad {
        weight: ferroclimb_model::adhesion::weight_in_body(Vector3::new(0.0, -1.0, 0.0), Vector3::z(), theta, weight),
        centroid: Vector3::new(r.centroid_offset, 0.0, r.belly + r.size[2] / 2.0),
    };
    [0, 1, 2].map(|lifted| {
        let points: Vec<SupportPoint> = (0..3)
            .filter(|i| *i != lifted)
            .flat_map(|i| {
                let p = &r.pairs[i];
                [1.0, -1.0].map(|s| SupportPoint {
                    at: Vector2::new(p.axle_x, s * p.track / 2.0),
                    pull: p.pull.force(p.rest_gap),
                })
            })
            .collect();
        margin(&points, &load, 0.6).min()
    })
}

struct Outcome {
    machine: CrossingMachine,
    lowest_after_start: f64,
    max_height: f64,
    min_height: f64,
    lateral: f64,
}

fn climb_over_a_seam(f0: f64, seconds: f64) -> Outcome {
    let spec = robot(f0);
    let world = WorldSpec {
        steel: Steel::Plane,
        gravity: [0.0, -9.81, 0.0],
        friction: 0.6,
        bars: vec![Bar {
            centre: [0.0, 1.0],
            size: [1.2, 0.09],
            height: 0.09,
        }],
    };
    let dt = 1e-3;
    let mut p = Physics::new(&world, &spec, PhysicsSettings::default(), dt);
    let config = CrossingConfig {
        axle_x: [0.30, 0.0, -0.30],
        wheel_radius: 0.05,
        lidar_x: 0.39,
        trigger_range: 0.30,
        obstacle_depth: 0.09,
        clearance: 0.03,
        lift_height: 0.095,
        extension_tolerance: 0.004,
        confirm_ticks: 50,
        confirm_timeout: 5000,
        min_margin: 1.5,
        creep_speed: 0.03,
    };
    let mut m = CrossingMachine::new(config);
    // Set on the wall: the magnets come on, the contacts settle.
    for _ in 0..200 {
        p.step([Some(0.0); 6], [0.0; 3], dt);
    }
    let start = p.pose();
    let (mut progress, mut lowest, mut max_h, mut min_h) = (0.0f64, 0.0f64, 0.0f64, f64::INFINITY);
    let margins = lift_margins(&spec, start.z);
    for _ in 0..(seconds / dt) as usize {
        let pose = p.pose();
        let travelled = pose.y - start.y;
        progress = progress.max(travelled);
        lowest = lowest.min(travelled - progress);
        let r = p.readings();
        let input = CrossingInput {
            lidar: p.lidar_range(2.0),
            travelled,
            extension: p.leg_extensions(),
            attached: [0, 1, 2].map(|i| r.gaps[2 * i] < 0.0045 && r.gaps[2 * i + 1] < 0.0045),
            lift_margin: margins,
            fault: false,
            reset: false,
        };
        let out = m.step(&input);
        let wheel = match out.drive {
            Drive::Path | Drive::Creep(_) => 0.03 / 0.05,
            Drive::Stop => 0.0,
        };
        // A pair commanded up or not yet down has its magnets released, as the crossing plugin
        // does.
        let ext = p.leg_extensions();
        p.set_magnets(std::array::from_fn(|n| {
            out.leg_target[n / 2] == 0.0 && ext[n / 2] <= 0.001
        }));
        p.step([Some(wheel); 6], out.leg_target, dt);
        let h = p.chassis_height();
        max_h = max_h.max(h);
        min_h = min_h.min(h);
        if m.crossings() == 1 && m.phase() == Phase::Driving && travelled > 1.2 {
            break;
        }
    }
    Outcome {
        machine: m,
        lowest_after_start: lowest,
        max_height: max_h,
        min_height: min_h,
        lateral: (p.pose().x - start.x).abs(),
    }
}

#[test]
fn crosses_a_90_mm_seam_on_a_vertical_wall_without_leaving_it() {
    let o = climb_over_a_seam(2000.0, 150.0);
    assert_eq!(o.machine.crossings(), 1, "stuck in {:?}", o.machine.phase());
    assert!(
        o.lowest_after_start > -0.005,
        "slipped {} m down the wall",
        -o.lowest_after_start
    );
    assert!(
        o.min_height > 0.22 && o.max_height < 0.34,
        "chassis height {}..{}",
        o.min_height,
        o.max_height
    );
    assert!(o.lateral < 0.05, "drifted {} m sideways", o.lateral);
}

#[test]
fn with_weak_magnets_it_refuses_to_lift_and_holds() {
    let o = climb_over_a_seam(1200.0, 40.0);
    let phase = o.machine.phase();
    assert!(matches!(phase, Phase::Hold { .. }), "expected a hold, got {phase:?}");
    assert_eq!(o.machine.output().leg_target, [0.0; 3]);
    assert!(o.lowest_after_start > -0.005);
}
