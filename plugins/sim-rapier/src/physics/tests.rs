//! The physics alone: holding, climbing, lifting, hulls, the arm, the lidar.

use super::{steel::hull_distance, *};

pub(super) fn paper_robot(driven: bool) -> RobotSpec {
    let pair = |axle_x: f64| PairSpec {
        axle_x,
        track: 0.40,
        radius: 0.05,
        driven,
        pull: PullCurve::InverseSquare { f0: 2000.0, g0: 0.005 },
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
        // Heading up the wall (+y is up: gravity along −y).
        initial: Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        lidar_height: 0.045,
        arm: None,
    }
}

fn wall(bars: Vec<Bar>) -> WorldSpec {
    WorldSpec {
        steel: Steel::Plane,
        gravity: [0.0, -9.81, 0.0],
        friction: 0.6,
        bars,
    }
}

/// `seconds` of physics, the magnets of a pair released while it is commanded up or not yet
/// down (as the crossing does).
fn run(p: &mut Physics, seconds: f64, wheel: f64, legs: [f64; 3]) {
    for _ in 0..(seconds / 1e-3).round() as usize {
        let ext = p.leg_extensions();
        p.set_magnets(std::array::from_fn(|n| legs[n / 2] == 0.0 && ext[n / 2] <= 0.001));
        p.step([Some(wheel); 6], legs, 1e-3);
    }
}

const BOTH: [LegJoints; 2] = [LegJoints::Anchored, LegJoints::Multibody];
const ARMS: [ArmJoints; 2] = [ArmJoints::Multibody, ArmJoints::Articulated];

fn with(legs: LegJoints) -> PhysicsSettings {
    PhysicsSettings {
        legs,
        ..PhysicsSettings::default()
    }
}

#[test]
fn holds_on_a_vertical_wall_with_the_wheels_braked() {
    for legs in BOTH {
        let mut p = Physics::new(&wall(vec![]), &paper_robot(true), with(legs), 1e-3);
        run(&mut p, 0.5, 0.0, [0.0; 3]);
        let settled = p.pose();
        run(&mut p, 2.0, 0.0, [0.0; 3]);
        let slip = (p.pose().y - settled.y).abs();
        assert!(slip < 1e-3, "{legs:?}: slipped {slip} m");
        let r = p.readings();
        assert!(r.gaps.iter().all(|g| (g - 0.003).abs() < 1e-3), "{legs:?}: {r:?}");
    }
}

/// Where each wheel touches the wall (its centre on the surface), m.
fn wheel_contacts(p: &Physics) -> Vec<[f32; 2]> {
    let wheels = p.pairs.iter().flat_map(|q| q.wheels);
    wheels
        .map(|w| [p.bodies[w].translation().x, p.bodies[w].translation().y])
        .collect()
}

#[test]
fn lifting_and_lowering_a_pair_leaves_the_wheels_on_the_wall_where_they_stood() {
    // Anchored legs once let the other wheels slip 4.5 mm down the wall per lift (the
    // moving anchor's position corrections); the multibody legs did not.
    for legs in BOTH {
        for pair in [0, 2] {
            let mut p = Physics::new(&wall(vec![]), &paper_robot(true), with(legs), 1e-3);
            run(&mut p, 1.0, 0.0, [0.0; 3]);
            let before = wheel_contacts(&p);
            let mut up = [0.0; 3];
            up[pair] = 0.095;
            run(&mut p, 5.5, 0.0, up);
            assert!(
                (p.leg_extensions()[pair] - 0.095).abs() < 2e-3,
                "{legs:?}: {:?}",
                p.leg_extensions()
            );
            let lifted = wheel_contacts(&p);
            run(&mut p, 6.0, 0.0, [0.0; 3]);
            let after = wheel_contacts(&p);
            for w in 0..6 {
                let moved = |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
                if w / 2 != pair {
                    let m = moved(before[w], lifted[w]);
                    assert!(m < 1e-3, "{legs:?}, pair {pair} up: wheel {w} moved {m} m");
                }
                let m = moved(before[w], after[w]);
                assert!(m < 1e-3, "{legs:?}, pair {pair} up and down: wheel {w} moved {m} m");
            }
        }
    }
}

#[test]
fn holds_wherever_it_is_set_on_the_wall() {
    // Starting positions once made the difference between holding and peeling (a wheel
    // bounced off under the magnets' first shock); the magnets now come on over 50 ms.
    for (x, y, theta) in [(0.0, 1.0, 1.4), (1.0, 1.0, 1.7), (3.0, -2.0, 0.0), (-1.0, 2.0, 1.0)] {
        let mut robot = paper_robot(true);
        robot.initial = Pose::new(x, y, theta);
        let mut p = Physics::new(&wall(vec![]), &robot, PhysicsSettings::default(), 1e-3);
        run(&mut p, 0.2, 0.0, [0.0; 3]);
        let settled = p.pose();
        run(&mut p, 2.0, 0.0, [0.0; 3]);
        let moved = ((p.pose().x - settled.x).powi(2) + (p.pose().y - settled.y).powi(2)).sqrt();
        assert!(moved < 1e-3, "from ({x}, {y}, {theta}) it moved {moved} m");
        assert!(p.readings().gaps.iter().all(|g| *g < 0.004), "{:?}", p.readings());
    }
}

#[test]
fn climbs_at_the_commanded_speed() {
    let mut p = Physics::new(&wall(vec![]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
    run(&mut p, 0.5, 0.0, [0.0; 3]);
    let start = p.pose();
    run(&mut p, 3.0, 0.03 / 0.05, [0.0; 3]);
    let climbed = p.pose().y - start.y;
    assert!((climbed - 0.09).abs() < 0.01, "climbed {climbed} m in 3 s at 0.03 m/s");
    // The encoders, averaged over 0.2 s (contacts make them ripple from tick to tick).
    let mut mean = [0.0; 6];
    for _ in 0..200 {
        p.step([Some(0.6); 6], [0.0; 3], 1e-3);
        for (m, w) in mean.iter_mut().zip(p.wheel_speeds()) {
            *m += w / 200.0;
        }
    }
    assert!(mean.iter().all(|w| (w - 0.6).abs() < 0.06), "{mean:?}");
}

#[test]
fn a_lifted_pair_leaves_the_wall_and_its_magnets_weaken() {
    let mut p = Physics::new(&wall(vec![]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
    run(&mut p, 0.5, 0.0, [0.0; 3]);
    let before = p.pose();
    run(&mut p, 6.0, 0.0, [0.095, 0.0, 0.0]);
    let ext = p.leg_extensions();
    assert!((ext[0] - 0.095).abs() < 3e-3 && ext[1].abs() < 3e-3, "{ext:?}");
    let r = p.readings();
    assert!(r.gaps[0] > 0.09 && r.gaps[2] < 0.005, "{r:?}");
    assert_eq!(r.pulls[0], 0.0, "released while lifted");
    assert!(
        (p.pose().y - before.y).abs() < 0.005,
        "the robot stays where it was: {:?}",
        p.pose()
    );
    // Lowered again, the pair reattaches.
    run(&mut p, 6.0, 0.0, [0.0; 3]);
    let r = p.readings();
    assert!((r.gaps[0] - 0.003).abs() < 1e-3 && r.pulls[0] > 700.0, "{r:?}");
}

fn tank(radius: f64) -> WorldSpec {
    WorldSpec {
        steel: Steel::Cylinder { radius },
        ..wall(vec![])
    }
}

#[test]
fn the_distance_to_a_hull_along_a_ray() {
    // Straight down at the origin's line, and 0.2 m around: the hull falls away by
    // R − √(R² − 0.2²).
    let d = hull_distance(3.0, Vector::new(0.0, 5.0, 0.01), Vector::NEG_Z).unwrap();
    assert!((d - 0.01).abs() < 1e-6, "{d}");
    let d = hull_distance(3.0, Vector::new(0.2, 0.0, 0.0), Vector::NEG_Z).unwrap();
    assert!((d - (3.0 - (9.0f64 - 0.04).sqrt())).abs() < 1e-6, "{d}");
    assert_eq!(
        hull_distance(3.0, Vector::new(0.0, 0.0, 0.01), Vector::Z),
        None,
        "away from it"
    );
    assert_eq!(
        hull_distance(3.0, Vector::new(4.0, 0.0, 0.0), Vector::NEG_Z),
        None,
        "beside it"
    );
    assert_eq!(
        hull_distance(3.0, Vector::new(0.0, 0.0, -0.1), Vector::Z),
        Some(0.0),
        "inside"
    );
}

#[test]
fn a_pose_on_a_hull_is_placed_and_read_back_in_unrolled_coordinates() {
    let steel = Steel::Cylinder { radius: 3.0 };
    for (x, y, theta) in [(0.0, 0.0, 0.0), (1.0, 2.0, 0.7), (-4.0, -1.0, -2.5), (9.0, 0.5, 3.0)] {
        let placed = steel.place(Pose::new(x, y, theta), 0.28);
        let back = steel.pose(placed.translation, placed.rotation * Vector::X);
        let e = (back - Pose::new(x, y, theta)).abs();
        assert!(
            e.x < 1e-5 && e.y < 1e-5 && e.z < 1e-5,
            "({x}, {y}, {theta}) read back as {back:?}"
        );
        // The chassis stands on the hull: its centre 0.28 m out, its floor tangent there.
        let t = placed.translation;
        let out = f64::from(t.x).hypot(f64::from(t.z) + 3.0) - 3.0;
        assert!((out - 0.28).abs() < 1e-5, "{out}");
        let up = placed.rotation * Vector::Z;
        let normal = Vector::new(t.x, 0.0, t.z + 3.0).normalize();
        assert!(up.dot(normal) > 1.0 - 1e-5, "{up:?} vs {normal:?}");
    }
}

#[test]
fn on_a_tank_hull_it_holds_and_climbs_up_the_axis() {
    let mut p = Physics::new(&tank(3.0), &paper_robot(true), PhysicsSettings::default(), 1e-3);
    run(&mut p, 0.5, 0.0, [0.0; 3]);
    let settled = p.pose();
    run(&mut p, 2.0, 0.0, [0.0; 3]);
    let slip = (p.pose().y - settled.y).abs();
    assert!(slip < 1e-3, "slipped {slip} m");
    // The wheels touch at their inner rims, 1.3 mm above the magnets' line on a 3 m hull.
    assert!(p.readings().gaps.iter().all(|g| *g < 0.006), "{:?}", p.readings());
    run(&mut p, 3.0, 0.03 / 0.05, [0.0; 3]);
    let (moved, now) = (p.pose() - settled, p.pose());
    assert!((moved.y - 0.09).abs() < 0.01 && moved.x.abs() < 0.005, "{moved:?}");
    assert!((now.z - std::f64::consts::FRAC_PI_2).abs() < 0.02, "{now:?}");
}

#[test]
fn around_a_tank_hull_with_the_middle_pair_raised_by_the_sag_all_six_wheels_hold() {
    // Heading around a 3 m hull the end axles (±0.30 m) stand 15 mm below the middle one's
    // tangent plane: a rigid chassis on its legs at rest stands on the middle pair and one
    // end: driven around for 10 s with its legs at zero it slid 0.28 m, turned 0.64 rad and
    // opened magnets 10–50 mm (measured). It is set down, and kept, with the middle leg
    // raised by that sag.
    let mut robot = paper_robot(true);
    robot.initial = Pose::new(0.0, 0.0, 0.0);
    let sag = 3.0 - (9.0f64 - 0.09).sqrt();
    let legs = [0.0, sag, 0.0];
    let mut p = Physics::new(&tank(3.0), &robot, PhysicsSettings::default(), 1e-3);
    let set = p.leg_extensions();
    assert!(
        set[0].abs() < 1e-4 && (set[1] - sag).abs() < 1e-4 && set[2].abs() < 1e-4,
        "{set:?}"
    );
    // Every magnet engaged: the middle pair is raised onto the hull, not lifted off it.
    let steps = |p: &mut Physics, seconds: f64, wheel: f64| {
        for _ in 0..(seconds / 1e-3).round() as usize {
            p.step([Some(wheel); 6], legs, 1e-3);
        }
    };
    steps(&mut p, 2.0, 0.0);
    let settled = p.pose();
    assert!(p.readings().gaps.iter().all(|g| *g < 0.005), "{:?}", p.readings());
    steps(&mut p, 10.0, 0.03 / 0.05);
    let moved = p.pose() - settled;
    // Gravity pulls sideways on it: 3.3 mm down in the 10 s (measured), as on a plane wall.
    assert!((moved.x - 0.3).abs() < 0.02 && moved.y.abs() < 0.005, "{moved:?}");
    assert!(p.readings().gaps.iter().all(|g| *g < 0.005), "{:?}", p.readings());
}

/// The paper's arm (§4.3 links 2 and 3) on the robot heading up the wall; links 1, 4 and 5
/// as light as rapier takes them, or as the shared robot has them.
fn arm_on_the_wall(light: bool, q0: [f64; 2], arm: ArmJoints) -> Physics {
    use crate::arm::{ArmLink, ArmSpec};
    let link = |pitch, length, mass, initial| ArmLink {
        pitch,
        limits: [-3.0, 3.0],
        initial,
        length,
        mass,
    };
    let (l1, l4, l5) = if light {
        ((0.10, 0.0), (0.0, 0.0), (0.0, 0.0))
    } else {
        ((0.10, 3.0), (0.10, 1.0), (0.05, 0.5))
    };
    let mut robot = paper_robot(true);
    robot.initial = Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    robot.arm = Some(ArmSpec {
        base: [0.0, 0.0, 0.15],
        yaw: 0.0,
        links: [
            link(false, l1.0, l1.1, 0.0),
            link(true, 0.23, 2.5, q0[0]),
            link(true, 0.27, 4.0, q0[1]),
            link(true, l4.0, l4.1, 0.0),
            link(false, l5.0, l5.1, 0.0),
        ],
    });
    Physics::new(
        &wall(vec![]),
        &robot,
        PhysicsSettings {
            arm,
            ..PhysicsSettings::default()
        },
        1e-3,
    )
}

#[test]
fn the_arm_starts_where_the_scene_puts_it_and_holds_there() {
    for arm in ARMS {
        the_arm_holds(arm);
    }
}

fn the_arm_holds(arm: ArmJoints) {
    let mut p = arm_on_the_wall(false, [1.0, 1.0], arm);
    let q = p.arm_joints().unwrap();
    assert!((q[1].0 - 1.0).abs() < 1e-6 && (q[2].0 - 1.0).abs() < 1e-6, "{q:?}");
    run(&mut p, 1.0, 0.0, [0.0; 3]);
    let q = p.arm_joints().unwrap();
    // Held by the drives' position loops against gravity (2e4 N·m/rad).
    assert!(
        q.iter()
            .zip([0.0, 1.0, 1.0, 0.0, 0.0])
            .all(|((q, _), h)| (q - h).abs() < 2e-3),
        "{q:?}"
    );
    assert!(p.readings().gaps.iter().all(|g| *g < 0.004), "{:?}", p.readings());
}

/// Joint 1 turning at a steady rate: a drive told the rate as well (`Track`) follows without
/// the lag a position loop that damps toward standstill (`Hold`) has, damping/stiffness of
/// the motion (10 ms).
#[test]
fn a_drive_given_the_rate_follows_a_moving_position_without_lag() {
    for arm in ARMS {
        a_drive_follows(arm);
    }
}

fn a_drive_follows(arm: ArmJoints) {
    let rate = 0.2;
    let lag = |track: bool| {
        let mut p = arm_on_the_wall(false, [1.0, 1.0], arm);
        run(&mut p, 0.3, 0.0, [0.0; 3]);
        let start = p.arm_joints().unwrap()[0].0;
        let mut worst = 0.0f64;
        for k in 1..=500 {
            let q = start + rate * k as f64 * 1e-3;
            let one = if track {
                JointDrive::Track(q, rate)
            } else {
                JointDrive::Hold(q)
            };
            p.drive_arm([
                one,
                JointDrive::Hold(1.0),
                JointDrive::Hold(1.0),
                JointDrive::Hold(0.0),
                JointDrive::Hold(0.0),
            ]);
            p.step([Some(0.0); 6], [0.0; 3], 1e-3);
            if k > 300 {
                worst = worst.max((q - p.arm_joints().unwrap()[0].0).abs());
            }
        }
        worst
    };
    let (held, tracked) = (lag(false), lag(true));
    assert!(
        (held - rate * 0.01).abs() < 0.4 * rate * 0.01,
        "held: {held} rad behind"
    );
    assert!(tracked < 0.2 * held, "tracked: {tracked} rad behind (held {held})");
}

#[test]
fn with_light_outer_links_the_rapier_arm_swings_as_eq_10_says() {
    for arm in ARMS {
        swings_as_eq_10(arm);
    }
}

fn swings_as_eq_10(arm: ArmJoints) {
    use ferroclimb_model::arm::{self as model, Joints2, TwoLinkArm};
    let mut p = arm_on_the_wall(true, [0.5, 0.3], arm);
    // Set on the wall (the magnets ramp in) with the arm held, then let go.
    run(&mut p, 0.3, 0.0, [0.0; 3]);
    let j = p.arm_joints().unwrap();
    let mut x = nalgebra::Vector4::new(j[1].0, j[2].0, j[1].1, j[2].1);
    // The model with the two light links' 0.1 kg at the end of link 3.
    let plant = TwoLinkArm {
        m2: 2.5,
        m3: 4.0 + 2.0 * crate::arm::MIN_LINK_MASS,
        a2: 0.23,
        a3: 0.27,
        g: 9.81,
    };
    let hold = plant.gravity(&Joints2::new(x[0], x[1]));
    let mut worst = 0.0f64;
    for k in 0..400 {
        // The same torques to both, open loop: 95 % of the start's gravity and a sway.
        let t = k as f64 * 1e-3;
        let tau = hold * 0.95 + Joints2::new(1.0 * (6.0 * t).sin(), 0.0);
        p.drive_arm([
            JointDrive::Hold(0.0),
            JointDrive::Torque(tau.x),
            JointDrive::Torque(tau.y),
            JointDrive::Hold(0.0),
            JointDrive::Hold(0.0),
        ]);
        p.step([Some(0.0); 6], [0.0; 3], 1e-3);
        x = model::integrate(&plant, &x, &tau, (Joints2::zeros(), 0.0), t, 1e-3).unwrap();
        let j = p.arm_joints().unwrap();
        worst = worst.max((j[1].0 - x[0]).abs()).max((j[2].0 - x[1]).abs());
    }
    // It has moved: the comparison is not of two arms standing still.
    assert!((x[0] - 0.5).abs() > 0.1 || (x[1] - 0.3).abs() > 0.1, "{x:?}");
    // Eq. (10)'s base stands still; the robot's chassis rocks on the wall under the swing
    // (measured: 3.1 mrad with the multibody arm, 4.7 with the articulated one, which feels
    // the chassis's motion low-passed; the two arms against each other:
    // `the_articulated_arm_swings_as_the_multibody_arm_does`).
    assert!(worst < 0.005, "the {arm:?} arm left eq. (10)'s by {worst} rad");
}

#[test]
fn the_lidar_sees_a_bar_ahead() {
    let bar = Bar {
        centre: [0.0, 1.0],
        size: [1.0, 0.09],
        height: 0.09,
    };
    let p = Physics::new(&wall(vec![bar]), &paper_robot(true), PhysicsSettings::default(), 1e-3);
    // The near face is at y = 0.955; the chassis front at 0.39.
    let range = p.lidar_range(2.0).expect("the bar is in range");
    assert!((range - (0.955 - 0.39)).abs() < 1e-3, "{range}");
}

/// The rapier arm is the arm `ArmGeometry` describes: set at joint positions, its torch tip and
/// axes are the forward kinematics' on its mount on the chassis.
#[test]
fn the_rapier_torch_is_where_the_arm_kinematics_puts_it() {
    use crate::arm::{ArmLink, ArmSpec};
    use ferroclimb_model::arm5::{ArmGeometry, Joints5};
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    let lengths = [0.10, 0.23, 0.27, 0.10, 0.05];
    let geometry = ArmGeometry {
        base_height: lengths[0],
        a2: lengths[1],
        a3: lengths[2],
        tool: lengths[3] + lengths[4],
        limits: [(-3.0, 3.0); 5],
    };
    let cases = [([0.3, 1.2, 1.1, 0.7, 0.5], 0.0), ([-0.4, 0.6, 1.4, 1.0, -1.2], 2.5)];
    for ((q, yaw), arm) in cases.into_iter().flat_map(|c| ARMS.map(|a| (c, a))) {
        let mut robot = paper_robot(true);
        robot.initial = Pose::new(0.2, 0.1, 1.2);
        robot.arm = Some(ArmSpec {
            base: [0.3, 0.05, 0.15],
            yaw,
            links: std::array::from_fn(|i| ArmLink {
                pitch: (1..4).contains(&i),
                limits: [-3.0, 3.0],
                initial: q[i],
                length: lengths[i],
                mass: 1.0,
            }),
        });
        let settings = PhysicsSettings {
            arm,
            ..PhysicsSettings::default()
        };
        let p = Physics::new(&wall(vec![]), &robot, settings, 1e-3);
        let (chassis, torch) = (p.chassis_pose(), p.torch().unwrap());
        let f = |v: Vector| Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z));
        let quat = |r: Rotation| UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z).cast::<f64>());
        let q = Joints5::from(q);
        let mount = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let expected = f(chassis.translation)
            + quat(chassis.rotation) * (Vector3::new(0.3, 0.05, 0.15) + mount * geometry.tip(&q));
        assert!(
            (f(torch.translation) - expected).norm() < 1e-5,
            "{} vs {expected}",
            f(torch.translation)
        );
        let axes = (quat(chassis.rotation) * mount).to_rotation_matrix() * geometry.torch_rotation(&q);
        let rapier = quat(torch.rotation).to_rotation_matrix();
        assert!((axes.matrix() - rapier.matrix()).norm() < 1e-5, "{axes} vs {rapier}");
    }
}

/// The arm's own dynamics on the chassis (`ArmJoints::Articulated`) moves as rapier's
/// multibody arm does: the shared robot's arm on the robot standing on the wall, joints 2 and
/// 3 driven by torque from a PD law on each plant's own joints (as the arm's controller
/// drives them) through a swing of 0.3 rad, joint 1 turning on its drive, 4 and 5 held.
#[test]
fn the_articulated_arm_swings_as_the_multibody_arm_does() {
    let mut plants = ARMS.map(|arm| arm_on_the_wall(false, [0.5, 0.3], arm));
    for p in &mut plants {
        run(p, 0.3, 0.0, [0.0; 3]);
    }
    let mut worst = [0.0f64; 5];
    let mut chassis = 0.0f64;
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        let goal = [
            (0.5 + 0.3 * (3.0 * t).sin(), 0.9 * (3.0 * t).cos()),
            (0.3 - 0.3 * (2.0 * t).sin(), -0.6 * (2.0 * t).cos()),
        ];
        for p in &mut plants {
            let j = p.arm_joints().unwrap();
            let tau = |i: usize, (q, dq): (f64, f64)| 400.0 * (q - j[i].0) + 40.0 * (dq - j[i].1);
            p.drive_arm([
                JointDrive::Track(0.3 * t, 0.3),
                JointDrive::Torque(tau(1, goal[0])),
                JointDrive::Torque(tau(2, goal[1])),
                JointDrive::Hold(0.0),
                JointDrive::Hold(0.0),
            ]);
            p.step([Some(0.0); 6], [0.0; 3], 1e-3);
        }
        let [a, b] = plants.each_ref().map(|p| p.arm_joints().unwrap());
        for i in 0..5 {
            worst[i] = worst[i].max((a[i].0 - b[i].0).abs());
        }
        let [ca, cb] = plants.each_ref().map(|p| p.chassis_pose().translation);
        chassis = chassis.max(f64::from((ca - cb).length()));
    }
    let moved = plants[0].arm_joints().unwrap();
    // Measured: the joints within 1.15 mrad (joint 2), the chassis within 0.90 mm. Unfiltered
    // the chassis's jolts loaded it by tens of newtons at rest (docs/physics.md).
    assert!((moved[0].0 - 0.3).abs() < 0.01, "{moved:?}");
    assert!(worst.iter().all(|w| *w < 2e-3), "{worst:?}");
    assert!(chassis < 2e-3, "the chassis apart by {chassis} m");
}
