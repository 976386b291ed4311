use super::*;
use proptest::prelude::*;

/// The robot's arm (paper_robot.ron's links; joint 1 turns a full circle).
fn arm() -> ArmGeometry {
    use std::f64::consts::PI;
    ArmGeometry {
        base_height: 0.10,
        a2: 0.23,
        a3: 0.27,
        tool: 0.15,
        limits: [
            (-PI, PI),
            (-std::f64::consts::FRAC_PI_2, 2.0944),
            (-2.618, 2.618),
            (-2.0944, 2.0944),
            (-PI, PI),
        ],
    }
}

/// A robot heading up a vertical wall at (1, 1), centre 0.28 m off the steel, the arm on the
/// rear face at mid-height facing back.
fn base() -> Isometry3<f64> {
    chassis_in_world(Shape::Plane, Pose::new(1.0, 1.0, std::f64::consts::FRAC_PI_2), 0.28)
        * mount_in_chassis([-0.39, 0.0, 0.0], std::f64::consts::PI)
}

/// The welding posture: the torch 0.1 m behind the base, pointing at the steel.
fn posture() -> Joints5 {
    Joints5::new(0.0, 1.58, 2.15, std::f64::consts::PI - 3.73, 0.0)
}

#[test]
fn a_map_interpolates_what_the_camera_saw_and_nothing_beyond() {
    let mut m = SeamMap::with_room(8);
    assert!(m.at(0.0).is_none() && m.is_empty());
    for (s, l) in [(0.0, 0.001), (0.01, 0.002), (0.02, 0.0)] {
        m.insert(SeamPoint {
            s,
            lateral: l,
            height: 0.0,
        });
    }
    assert!((m.at(0.005).unwrap().lateral - 0.0015).abs() < 1e-15);
    assert!((m.at(0.015).unwrap().lateral - 0.001).abs() < 1e-15);
    assert!(m.at(0.021).is_none() && m.at(-0.001).is_none());
    // A point behind the last replaces what lay from it on.
    m.insert(SeamPoint {
        s: 0.01,
        lateral: 0.005,
        height: 0.0,
    });
    assert_eq!(m.len(), 2);
    assert_eq!(m.last().unwrap().lateral, 0.005);
    // Not a number is never kept.
    m.insert(SeamPoint {
        s: 0.5,
        lateral: f64::NAN,
        height: 0.0,
    });
    assert_eq!(m.len(), 2);
    // Full: the oldest half goes.
    for i in 0..20 {
        m.insert(SeamPoint {
            s: 0.1 + i as f64 * 0.01,
            lateral: 0.0,
            height: 0.0,
        });
    }
    assert!(m.len() <= 8 && m.last().unwrap().s > 0.29);
}

#[test]
fn the_chassis_stands_on_the_surface_where_its_pose_says() {
    let c = chassis_in_world(Shape::Plane, Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2), 0.28);
    assert!((c.translation.vector - Vector3::new(1.0, 2.0, 0.28)).norm() < 1e-12);
    assert!((c.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12);
    assert!((c.rotation * Vector3::z() - Vector3::z()).norm() < 1e-12);
    // On a hull a quarter turn round, the chassis's z is the hull's outward normal there.
    let r = 3.0;
    let c = chassis_in_world(
        Shape::Cylinder { radius: r },
        Pose::new(r * std::f64::consts::FRAC_PI_2, 0.5, 0.0),
        0.28,
    );
    assert!((c.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
    assert!((c.translation.vector - Vector3::new(r + 0.28, 0.5, -r)).norm() < 1e-12);
}

proptest! {
    /// Wherever the seam point lies within the arm's working box, the solution puts the tip on
    /// the goal, the torch axis into the steel and the torch's x along the travel.
    #[test]
    fn the_torch_lands_on_a_reachable_seam_point(
        dx in -0.03..0.03f64, dy in -0.03..0.03f64, dh in -0.005..0.005f64, heading in -0.1..0.1f64,
    ) {
        let b = base();
        let start = arm().forward(&posture());
        let nominal = b * Point3::new(start[0], start[1], start[2]);
        let at = Vector2::new(nominal.x + dx, nominal.y + dy);
        let tangent = Vector2::new(-heading.sin(), heading.cos());
        let goal = torch_goal(Shape::Plane, &b, at, dh, tangent, 0.003, 0.0);
        let q = solve_torch(&arm(), &goal, &posture(), 1e-10).map_err(|f| TestCaseError::fail(format!("{f:?}")))?;
        let a = arm();
        prop_assert!((a.tip(&q) - goal.tip).norm() < 1e-9);
        let r = a.torch_rotation(&q);
        prop_assert!((r * Vector3::z() - goal.axis).norm() < 1e-8, "axis {}", r * Vector3::z());
        prop_assert!((r * Vector3::x() - goal.travel).norm() < 1e-8, "lead {}", r * Vector3::x());
        // In the world: 3 mm off the plate, over the point.
        let tip = b * Point3::from(a.tip(&q));
        prop_assert!((tip.coords - Vector3::new(at.x, at.y, dh + 0.003)).norm() < 1e-9);
    }
}

#[test]
fn a_seam_point_out_of_reach_fails_with_its_residual() {
    let b = base();
    let goal = torch_goal(
        Shape::Plane,
        &b,
        Vector2::new(1.0, 0.0),
        0.0,
        Vector2::new(0.0, 1.0),
        0.003,
        0.0,
    );
    let err = solve_torch(&arm(), &goal, &posture(), 1e-10).unwrap_err();
    assert!(err.residual > 0.1, "{err:?}");
}

#[test]
fn the_prefilter_settles_on_a_step_without_overshoot() {
    let mut f = JointPrefilter::new(30.0, Joints5::zeros());
    let target = Joints5::repeat(0.01);
    let mut peak = 0.0f64;
    let mut last = f.step(&target, 1e-3);
    for _ in 0..1000 {
        last = f.step(&target, 1e-3);
        peak = peak.max(last.q[0]);
    }
    assert!((last.q - target).norm() < 1e-9 && last.dq.norm() < 1e-9);
    assert!(peak <= 0.01 + 1e-12, "overshoot to {peak}");
}

fn settings() -> WeldSettings {
    WeldSettings {
        start: 0.1,
        run_in: 0.01,
        end: 0.2,
        speed: 0.01,
        tolerance: 0.0005,
        out_of_tolerance_time: 0.1,
        settle_time: 0.2,
        seam_loss_time: 0.3,
    }
}

#[test]
fn a_weld_approaches_strikes_travels_and_parks_at_the_end() {
    let mut m = WeldMachine::new(settings());
    let dt = 1e-3;
    let good = |t| WeldInputs {
        t,
        error: Some((0.0001, -0.0001)),
        unreachable: None,
    };
    let mut arc_on_at = None;
    for k in 0..20_000 {
        let t = k as f64 * dt;
        let out = m.step(&good(t), dt);
        if out.arc && arc_on_at.is_none() {
            arc_on_at = Some(t);
        }
    }
    // Struck after 10 mm of run-in at 10 mm/s and the settle time; 0.1 m took 10 s more.
    assert!((arc_on_at.unwrap() - 1.2).abs() < 3e-3, "{arc_on_at:?}");
    assert_eq!(m.phase(), WeldPhase::Parked);
    let out = m.step(&good(30.0), dt);
    assert!(!out.arc && out.lifted && !out.travel && out.s == 0.2);
}

#[test]
fn the_arc_goes_out_when_the_torch_stays_out_of_tolerance() {
    let mut m = WeldMachine::new(settings());
    let dt = 1e-3;
    let mut t = 0.0;
    while m.phase() == WeldPhase::Approach {
        m.step(
            &WeldInputs {
                t,
                error: Some((0.0, 0.0)),
                unreachable: None,
            },
            dt,
        );
        t += dt;
    }
    // A short excursion is ridden out; a long one stops the weld.
    for k in 0..50 {
        assert!(
            m.step(
                &WeldInputs {
                    t: t + k as f64 * dt,
                    error: Some((0.001, 0.0)),
                    unreachable: None
                },
                dt
            )
            .arc
        );
    }
    t += 0.05;
    assert!(
        m.step(
            &WeldInputs {
                t,
                error: Some((0.0, 0.0)),
                unreachable: None
            },
            dt
        )
        .arc
    );
    let mut off_at = None;
    for k in 1..500 {
        let tk = t + k as f64 * dt;
        if !m
            .step(
                &WeldInputs {
                    t: tk,
                    error: Some((0.0, 0.0008)),
                    unreachable: None,
                },
                dt,
            )
            .arc
        {
            off_at = Some(tk - t);
            break;
        }
    }
    assert!((off_at.unwrap() - 0.1).abs() < 2e-3, "{off_at:?}");
    let WeldPhase::Stopped(why) = m.phase() else {
        panic!("{:?}", m.phase())
    };
    assert!(why.to_string().contains("standoff 0.800 mm"), "{why}");
}

#[test]
fn an_unreachable_seam_stops_the_weld_with_its_reason() {
    let mut m = WeldMachine::new(settings());
    let out = m.step(
        &WeldInputs {
            t: 0.0,
            error: None,
            unreachable: Some(0.0123),
        },
        1e-3,
    );
    assert!(!out.arc && !out.travel);
    assert_eq!(m.phase().to_owned().name(), "stopped");
    let WeldPhase::Stopped(why) = m.phase() else {
        unreachable!()
    };
    assert_eq!(
        why.to_string(),
        "the arm cannot reach the seam at s = 0.0900 m (inverse kinematics 12.30 mm short)"
    );
}

proptest! {
    /// Whatever the errors do: the arc burns only while welding, the torch's s only moves on
    /// and stays on the seam, a stopped or parked weld stays so, and the arc never burns
    /// through more than the allowed time of out-of-tolerance or unseen seam.
    #[test]
    fn the_weld_machine_keeps_its_invariants(
        steps in proptest::collection::vec((0u8..6, -0.002..0.002f64, -0.002..0.002f64), 1..400),
    ) {
        let c = settings();
        let mut m = WeldMachine::new(c);
        let dt = 0.01;
        let (mut last_s, mut bad_run, mut terminal) = (c.start - c.run_in, 0.0f64, None);
        for (k, (kind, l, h)) in steps.iter().enumerate() {
            let t = k as f64 * dt;
            let input = WeldInputs {
                t,
                error: if *kind == 0 { None } else if *kind < 4 { Some((l / 10.0, h / 10.0)) } else { Some((*l, *h)) },
                unreachable: None,
            };
            let out = m.step(&input, dt);
            prop_assert!(!out.arc || matches!(m.phase(), WeldPhase::Welding | WeldPhase::Parked | WeldPhase::Stopped(_)));
            prop_assert!(out.s >= last_s && out.s <= c.end);
            last_s = out.s;
            if let Some(p) = terminal {
                prop_assert_eq!(m.phase(), p);
                prop_assert!(!out.arc);
            }
            if matches!(m.phase(), WeldPhase::Parked | WeldPhase::Stopped(_)) {
                terminal = Some(m.phase());
            }
            let in_tol = input.error.is_some_and(|(l, h)| l.abs() <= c.tolerance && h.abs() <= c.tolerance);
            bad_run = if out.arc && !in_tol { bad_run + dt } else { 0.0 };
            prop_assert!(bad_run <= c.out_of_tolerance_time.max(c.seam_loss_time) + 1e-9);
        }
    }
}

