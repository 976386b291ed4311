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
    let mut f = JointPrefilter::new(30.0, f64::INFINITY, f64::INFINITY, Joints5::zeros());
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

proptest! {
    /// From rest to any target: q̇_d and q̈_d never exceed their bounds, q_d never passes the
    /// target, and it arrives; q̇_d is the running sum of q̈_d (the joint controllers get one
    /// consistent reference).
    #[test]
    fn the_bounded_prefilter_keeps_its_bounds_and_arrives(
        step in prop::array::uniform5(-2.0..2.0f64),
        speed in 0.1..2.0f64,
        accel in 0.5..20.0f64,
    ) {
        let mut f = JointPrefilter::new(30.0, speed, accel, Joints5::zeros());
        let target = Joints5::from(step);
        let dt = 1e-3;
        let mut dq = Joints5::zeros();
        // Long enough for the longest move at the lowest bounds.
        let ticks = ((4.0 / speed + 2.0 * speed / accel + 1.0) / dt) as usize;
        let mut last = f.step(&target, dt);
        for k in 0..ticks {
            if k > 0 {
                last = f.step(&target, dt);
            }
            dq += last.ddq * dt;
            for i in 0..5 {
                prop_assert!(last.dq[i].abs() <= speed + 1e-12, "q̇ {}", last.dq[i]);
                prop_assert!(last.ddq[i].abs() <= accel * (1.0 + 1e-9), "q̈ {}", last.ddq[i]);
                prop_assert!(last.q[i] * step[i].signum() <= step[i].abs() + 1e-9, "past the target: {}", last.q[i]);
                prop_assert!((dq[i] - last.dq[i]).abs() < 1e-9);
            }
        }
        prop_assert!((last.q - target).norm() < 1e-6, "{:?} short of {:?}", last.q, target);
    }
}

#[test]
fn a_far_target_moves_at_the_speed_limit_and_a_near_one_as_the_plain_filter() {
    let far = Joints5::repeat(1.0);
    let mut bounded = JointPrefilter::new(30.0, 0.5, 5.0, Joints5::zeros());
    let peak = (0..4000).map(|_| bounded.step(&far, 1e-3).dq[0]).fold(0.0f64, f64::max);
    assert!((peak - 0.5).abs() < 1e-12, "cruises at {peak} rad/s");
    let near = Joints5::repeat(0.001);
    let (mut a, mut b) = (
        JointPrefilter::new(30.0, 0.5, 5.0, Joints5::zeros()),
        JointPrefilter::new(30.0, f64::INFINITY, f64::INFINITY, Joints5::zeros()),
    );
    for _ in 0..500 {
        assert_eq!(a.step(&near, 1e-3), b.step(&near, 1e-3));
    }
}

#[test]
fn with_the_rate_fed_forward_a_ramp_is_followed_without_lag() {
    // A joint target moving at 0.02 rad/s, as the torch's joints do at the travel speed.
    let (dt, rate) = (1e-3, 0.02);
    let mut plain = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros());
    let mut fed = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros()).with_rate_feedforward(0.02);
    let (mut lag_plain, mut lag_fed) = (0.0, 0.0);
    for k in 1..=2000 {
        let target = Joints5::repeat(rate * k as f64 * dt);
        lag_plain = target[0] - plain.step(&target, dt).q[0];
        lag_fed = target[0] - fed.step_with_rate(&target, Some(&Joints5::repeat(rate)), dt).q[0];
    }
    // The plain filter trails by 2·rate/ω less one tick of the ramp (the semi-implicit step);
    // fed forward, that 2·rate/ω is gone.
    assert!(
        (lag_plain - (2.0 * rate / 30.0 - rate * dt)).abs() < 1e-9,
        "plain lag {lag_plain}"
    );
    assert!((lag_fed + rate * dt).abs() < 1e-9, "fed-forward lag {lag_fed}");
    assert!((fed.target_rate()[0] - rate).abs() < 1e-9);
    // Without feedforward a rate given is ignored.
    let mut ignoring = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros());
    let mut plain = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros());
    for k in 1..=100 {
        let target = Joints5::repeat(rate * k as f64 * dt);
        assert_eq!(
            ignoring.step_with_rate(&target, Some(&Joints5::repeat(rate)), dt),
            plain.step(&target, dt)
        );
    }
}

#[test]
fn a_rate_beyond_the_speed_limit_is_not_fed_forward() {
    let dt = 1e-3;
    let mut fed = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros()).with_rate_feedforward(0.02);
    for k in 1..=500 {
        fed.step_with_rate(&Joints5::repeat(0.02 * k as f64 * dt), Some(&Joints5::repeat(0.02)), dt);
    }
    assert!(fed.target_rate()[0] > 0.019);
    // A lift: the targets jump by 0.3 rad in one tick, 300 rad/s.
    fed.step_with_rate(&Joints5::repeat(0.31), Some(&Joints5::repeat(300.0)), dt);
    assert!(fed.target_rate()[0] < 0.02, "{}", fed.target_rate()[0]);
    for _ in 0..200 {
        fed.step_with_rate(&Joints5::repeat(0.31), Some(&Joints5::repeat(f64::NAN)), dt);
    }
    assert!(fed.target_rate().norm() < 1e-5 && fed.target_rate().iter().all(|r| r.is_finite()));
}

#[test]
fn the_rate_across_the_seam_is_taken_up_on_its_own_time() {
    let dt = 1e-3;
    let rest = Joints5::new(0.0, 0.01, -0.01, 0.0, 0.0);
    let across = Joints5::new(0.05, 0.0, 0.0, 0.0, 0.0);
    let filter = || JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros()).with_rate_feedforward(0.02);
    // One time constant for both: the filter of their sum (the low-pass is linear).
    let (mut one, mut split) = (filter(), filter());
    for k in 1..=300 {
        let target = (rest + across) * (k as f64 * dt);
        let a = one.step_with_rate(&target, Some(&(rest + across)), dt);
        let b = split.step_with_rates(&target, Some(&(rest, across)), dt);
        assert!((a.q - b.q).norm() < 1e-12 && (a.dq - b.dq).norm() < 1e-12, "tick {k}");
    }
    // A sideways slip starting: 5 ms later the fast part has taken up 1 − e^(−1) of it, the
    // rest (20 ms) barely a fifth.
    let mut fast = filter().with_lateral_feedforward(0.005);
    for _ in 0..5 {
        fast.step_with_rates(&Joints5::zeros(), Some(&(rest, across)), dt);
    }
    let taken = fast.target_rate();
    assert!((taken[0] / across[0] - 0.6).abs() < 0.05, "{}", taken[0] / across[0]);
    assert!((taken[1] / rest[1] - 0.21).abs() < 0.03, "{}", taken[1] / rest[1]);
    // Without feedforward there is no lateral part either.
    let plain = JointPrefilter::new(30.0, 1.0, 10.0, Joints5::zeros()).with_lateral_feedforward(0.005);
    assert_eq!(plain.lateral_tau, 0.0);
}

#[test]
fn a_seam_path_refuses_what_the_platform_cannot_follow() {
    let start = Pose::new(0.0, 0.0, 0.0);
    let p = |x: f64, y: f64| Vector2::new(x, y);
    // 30° at point 1.
    let sharp = [p(0.0, 0.0), p(1.0, 0.0), p(1.866, 0.5)];
    assert_eq!(
        seam_path(&sharp, &[0.3], &[], &start, 0.0, 0.5).map_err(|e| matches!(e, SeamPathError::TooSharp(1, _))),
        Err(true)
    );
    // Two bends of 10° whose turns take 0.3 m either side: the 0.5 m between them is short.
    let tight = [p(0.0, 0.0), p(1.0, 0.0), p(1.492, 0.087), p(2.5, 0.087)];
    let e = seam_path(&tight, &[0.3; 2], &[], &start, 0.0, 0.5).unwrap_err();
    assert!(matches!(e, SeamPathError::TooShort(2, ..)), "{e}");
    assert!(e.to_string().contains("before point 2"), "{e}");
    let many: Vec<_> = (0..7).map(|i| p(i as f64, 0.01 * (i % 2) as f64)).collect();
    assert!(matches!(
        seam_path(&many, &[0.1; 5], &[], &start, 0.0, 0.5),
        Err(SeamPathError::TooManyPoints(7))
    ));
    // Rounded, a corner may turn more than a sharp bend, but not past a quarter turn.
    let round = [p(0.0, 0.0), p(3.0, 0.0), p(3.0 - 0.174, 0.985)];
    let e = seam_path(&round, &[2.0], &[5.0], &start, 0.0, 0.5).unwrap_err();
    assert!(matches!(e, SeamPathError::TooTight(1, ..)), "{e}");
    assert_eq!(
        e.to_string(),
        "the seam turns by 100.0° round point 1; the platform turns at most 90° round a corner, with the torch at most 30 mm off"
    );
    assert!(
        seam_path(&sharp, &[0.3], &[2.0], &start, 0.0, 0.5).is_ok(),
        "30° rounded"
    );
    // A bend of nothing is no turn.
    let flat = seam_path(&[p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0)], &[0.3], &[], &start, 0.0, 0.5).unwrap();
    assert_eq!(flat, vec![PathPiece::Line(1.0), PathPiece::Line(1.5)]);
    // A straight seam is one line, on past its end.
    let straight = seam_path(
        &[p(0.0, 0.0), p(2.0, 0.0)],
        &[],
        &[],
        &Pose::new(0.5, 0.0, 0.0),
        0.0,
        0.25,
    )
    .unwrap();
    assert_eq!(straight, vec![PathPiece::Line(1.75)]);
}

/// The torch's largest distance from a seam bent by `degrees`, the chassis centre exactly on
/// the path `seam_path` gives with `tangent` per metre of a 0.47 m trail (`torch_swing`).
fn torch_off_a_bend(degrees: f64, tangent: f64) -> f64 {
    let trail = 0.47;
    torch_swing(0.0, degrees.to_radians(), tangent * trail, trail, 0.0)
}

/// Why a bend's arc takes 1.4 trails of straight either side: the trailing torch (a point of
/// the chassis) swings out of a turn and an arc begun early cuts the corner, and 1.4 balances
/// them better than 1.0 or 1.8, at about 1.47 mm per degree of bend.
#[test]
fn a_bend_turned_over_one_point_four_trails_keeps_the_torch_nearest_the_seam() {
    for degrees in [5.0, 10.0, 20.0] {
        let [short, kept, long] = [1.0, BEND_TANGENT_PER_TRAIL, 1.8].map(|k| torch_off_a_bend(degrees, k));
        assert!(kept < short && kept < long, "{degrees}°: {short} {kept} {long} m");
        let per_degree = kept / degrees * 1e3;
        assert!(
            (1.4..1.55).contains(&per_degree),
            "{degrees}°: {per_degree} mm per degree"
        );
    }
}

proptest! {
    /// The path along a bent seam ends on its last segment's line, `offset` to its left and
    /// `beyond` past its last point, heading along it, whatever the bends.
    #[test]
    fn a_seam_path_ends_on_the_last_segments_line(
        lengths in prop::array::uniform3(0.8..2.0f64),
        turns in prop::array::uniform2(-0.34..0.34f64),
        heading in -3.1..3.1f64,
        offset in -0.05..0.05f64,
        tangent in 0.05..0.35f64,
    ) {
        let mut points = vec![Vector2::new(1.0, 2.0)];
        let mut h = heading;
        for (i, l) in lengths.iter().enumerate() {
            let last = points[points.len() - 1];
            points.push(last + Vector2::new(h.cos(), h.sin()) * *l);
            if i < 2 {
                h += turns[i];
            }
        }
        let t0 = Vector2::new(heading.cos(), heading.sin());
        let left0 = Vector2::new(-t0.y, t0.x);
        let s0 = points[0] + t0 * 0.2 + left0 * offset;
        let start = Pose::new(s0.x, s0.y, heading);
        let pieces = seam_path(&points, &[tangent; 2], &[0.0; 2], &start, offset, 0.3).unwrap();
        let path = ferroclimb_model::PresetPath::new(start, &pieces, 0.01, 0.0).unwrap();
        let end = path.end();
        let t = (points[3] - points[2]).normalize();
        let want = points[3] + t * 0.3 + Vector2::new(-t.y, t.x) * offset;
        prop_assert!((Vector2::new(end.x, end.y) - want).norm() < 1e-9, "{:?} against {:?}", end, want);
        let dh = (end.z - t.y.atan2(t.x) + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
        prop_assert!(dh.abs() < 1e-9, "heading off by {}", dh);
    }

    /// A joint rate splits into a part that moves the tip across the seam only (the torch's
    /// pitch and roll still) and a rest that moves it not at all across; the two add back up.
    #[test]
    fn a_rate_splits_into_across_and_the_rest(
        dq in prop::array::uniform5(-0.5..0.5f64),
        off in prop::array::uniform5(-0.2..0.2f64),
        azimuth in -3.1..3.1f64,
        elevation in -1.2..1.2f64,
    ) {
        let arm = arm();
        let q = posture() + Joints5::from(off);
        let dq = Joints5::from(dq);
        let across = Vector3::new(azimuth.cos() * elevation.cos(), azimuth.sin() * elevation.cos(), elevation.sin());
        let (rest, lateral) = split_rate(&arm, &q, &dq, &across);
        prop_assert!((rest + lateral - dq).norm() < 1e-12);
        let j = arm.jacobian(&q);
        let moved = j * lateral;
        let tip = Vector3::new(moved[0], moved[1], moved[2]);
        prop_assert!((tip - across * across.dot(&tip)).norm() < 1e-9, "{:?} not along {:?}", tip, across);
        prop_assert!(moved[3].abs() < 1e-9 && moved[4].abs() < 1e-9);
        let rest_tip = j * rest;
        prop_assert!(across.dot(&Vector3::new(rest_tip[0], rest_tip[1], rest_tip[2])).abs() < 1e-9);
    }

    /// Fed forward or not, a filter given one target from rest and no rate does exactly the
    /// same, so the bounds and the arrival of the test above hold for it too.
    #[test]
    fn a_constant_target_is_followed_as_without_feedforward(
        step in prop::array::uniform5(-2.0..2.0f64),
        speed in 0.1..2.0f64,
        accel in 0.5..20.0f64,
        tau in 0.001..0.2f64,
    ) {
        let target = Joints5::from(step);
        let mut plain = JointPrefilter::new(30.0, speed, accel, Joints5::zeros());
        let mut fed = JointPrefilter::new(30.0, speed, accel, Joints5::zeros()).with_rate_feedforward(tau);
        for _ in 0..3000 {
            prop_assert_eq!(plain.step(&target, 1e-3), fed.step_with_rate(&target, Some(&Joints5::zeros()), 1e-3));
        }
    }

    /// A target ramping within the speed limit, its rate fed forward: q̇_d and q̈_d keep their
    /// bounds and q_d ends on the moving target.
    #[test]
    fn a_fed_forward_ramp_keeps_the_bounds(
        rate in prop::array::uniform5(-0.5..0.5f64),
        speed in 0.6..2.0f64,
        accel in 0.5..20.0f64,
        tau in 0.001..0.1f64,
    ) {
        let dt = 1e-3;
        let mut fed = JointPrefilter::new(30.0, speed, accel, Joints5::zeros()).with_rate_feedforward(tau);
        let rate = Joints5::from(rate);
        let mut last = fed.step(&Joints5::zeros(), dt);
        for k in 1..6000 {
            last = fed.step_with_rate(&(rate * (k as f64 * dt)), Some(&rate), dt);
            for i in 0..5 {
                prop_assert!(last.dq[i].abs() <= speed + 1e-12, "q̇ {}", last.dq[i]);
                prop_assert!(last.ddq[i].abs() <= accel * (1.0 + 1e-9), "q̈ {}", last.ddq[i]);
            }
        }
        // A tick ahead of it, as the semi-implicit step puts a fed-forward ramp.
        let off = last.q - rate * (6000.0 * dt);
        prop_assert!(off.norm() < 1e-6, "{:?} off the target", off);
    }
}

fn hop() -> Hop {
    Hop {
        clearance: 0.01,
        lift: 0.12,
        longest: 0.3,
    }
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
        restart_overlap: 0.003,
    }
}

/// The torch on the seam, the platform moving, nothing ahead.
fn on_seam(t: f64) -> WeldInputs {
    WeldInputs {
        t,
        error: Some((0.0001, -0.0001)),
        along: 0.0,
        unreachable: None,
        platform_moving: true,
        obstacle: None,
    }
}

/// Steps `m` from `t` while `go` holds, returning the time reached.
fn run_while(
    m: &mut WeldMachine,
    mut t: f64,
    input: impl Fn(f64) -> WeldInputs,
    go: impl Fn(&WeldMachine) -> bool,
) -> f64 {
    while go(m) && t < 100.0 {
        m.step(&input(t), 1e-3);
        t += 1e-3;
    }
    t
}

#[test]
fn a_weld_approaches_strikes_travels_and_parks_at_the_end() {
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    let dt = 1e-3;
    let mut arc_on_at = None;
    for k in 0..20_000 {
        let t = k as f64 * dt;
        let out = m.step(&on_seam(t), dt);
        if out.arc && arc_on_at.is_none() {
            arc_on_at = Some(t);
        }
    }
    // Struck half a tolerance short of the start (9.75 mm of run-in at 10 mm/s) after the
    // settle time; 0.1 m took 10 s more.
    assert!((arc_on_at.unwrap() - 1.175).abs() < 3e-3, "{arc_on_at:?}");
    assert_eq!(m.phase(), WeldPhase::Parked);
    let out = m.step(&on_seam(30.0), dt);
    assert!(!out.arc && out.lift == 0.05 && !out.travel && out.s == 0.2);
}

/// The first strike stands half a tolerance short of the start and waits while the tip is
/// past that by more than half a tolerance (it would strike past the start and leave what it
/// overshot bare); behind its point by up to a tolerance it strikes.
#[test]
fn the_first_strike_is_never_past_the_start() {
    let c = settings();
    let strike = |along: f64| {
        let mut m = WeldMachine::new(c, hop(), 0.05);
        let ahead = |t| WeldInputs { along, ..on_seam(t) };
        let t = run_while(&mut m, 0.0, ahead, |m| m.phase() == WeldPhase::Approach);
        assert!((m.s() - (c.start - c.tolerance / 2.0)).abs() < 1e-12, "{}", m.s());
        let t = run_while(&mut m, t, ahead, |m| {
            !m.outputs().arc && m.phase() != WeldPhase::Welding
        });
        (m.phase(), t)
    };
    for along in [-c.tolerance, -0.0001, 0.0, 0.0002, c.tolerance / 2.0] {
        let (phase, t) = strike(along);
        assert_eq!(phase, WeldPhase::Welding, "the tip {along} m along its point");
        assert!(t < 1.2, "struck at {t} s");
    }
    for along in [0.0003, c.tolerance, -0.0006] {
        let (phase, _) = strike(along);
        assert!(
            matches!(phase, WeldPhase::Striking { .. }),
            "the tip {along} m along its point: {phase:?}"
        );
    }
}

/// At the seam's end the arc burns on until the tip, trailing its target, gets there; a tip
/// that never does is parked after END_FILL_MAX.
#[test]
fn the_arc_burns_on_at_the_end_until_the_tip_gets_there() {
    let end = settings().end;
    let ended = |trail_until: f64| {
        let mut m = WeldMachine::new(settings(), hop(), 0.05);
        let mut reached = None;
        let mut t = 0.0;
        while m.phase() != WeldPhase::Parked && t < 40.0 {
            // Trailing by 2 mm over the last centimetre, until it gets there.
            let trailing = m.s() > end - 0.01 && !reached.is_some_and(|r: f64| t - r >= trail_until);
            let out = m.step(
                &WeldInputs {
                    along: if trailing { -0.002 } else { 0.0 },
                    ..on_seam(t)
                },
                1e-3,
            );
            if out.s >= end && reached.is_none() {
                reached = Some(t);
            }
            assert!(out.s <= end);
            t += 1e-3;
        }
        assert_eq!(m.phase(), WeldPhase::Parked);
        t - reached.unwrap()
    };
    // The tip 2 mm behind, there 0.2 s after the target: the arc burnt that long on the end.
    assert!((ended(0.2) - 0.2).abs() < 3e-3, "{}", ended(0.2));
    // Never there: parked after the longest fill.
    assert!(
        (ended(f64::INFINITY) - END_FILL_MAX).abs() < 3e-3,
        "{}",
        ended(f64::INFINITY)
    );
}

#[test]
fn the_arc_goes_out_when_the_torch_stays_out_of_tolerance() {
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    let off = |l: f64, h: f64| {
        move |t| WeldInputs {
            error: Some((l, h)),
            ..on_seam(t)
        }
    };
    let mut t = run_while(&mut m, 0.0, on_seam, |m| m.phase() != WeldPhase::Welding);
    // A short excursion is ridden out; a long one stops the weld.
    for k in 0..50 {
        assert!(m.step(&off(0.001, 0.0)(t + k as f64 * 1e-3), 1e-3).arc);
    }
    t += 0.05;
    assert!(m.step(&on_seam(t), 1e-3).arc);
    let stopped_at = run_while(&mut m, t, off(0.0, 0.0008), |m| m.phase() == WeldPhase::Welding);
    assert!((stopped_at - t - 0.1).abs() < 2e-3, "{}", stopped_at - t);
    let WeldPhase::Stopped(why) = m.phase() else {
        panic!("{:?}", m.phase())
    };
    assert!(why.to_string().contains("standoff 0.800 mm"), "{why}");
}

#[test]
fn an_unreachable_seam_stops_the_weld_with_its_reason() {
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    let out = m.step(
        &WeldInputs {
            unreachable: Some(0.0123),
            ..on_seam(0.0)
        },
        1e-3,
    );
    assert!(!out.arc && !out.travel);
    assert_eq!(m.phase().name(), "stopped");
    let WeldPhase::Stopped(why) = m.phase() else {
        unreachable!()
    };
    assert_eq!(
        why.to_string(),
        "the arm cannot reach the seam at s = 0.0900 m (inverse kinematics 12.30 mm short)"
    );
}

/// The platform standing (its crossing holds it), the torch on the seam.
fn standing(t: f64) -> WeldInputs {
    WeldInputs {
        platform_moving: false,
        ..on_seam(t)
    }
}

/// A weld struck and travelled to s = 0.12 m: the machine, the time and its s.
fn welded_to_0_12() -> (WeldMachine, f64, f64) {
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    let t = run_while(&mut m, 0.0, on_seam, |m| m.s() < 0.12);
    let s = m.s();
    (m, t, s)
}

#[test]
fn a_standing_platform_pauses_the_arc_and_it_strikes_again_where_it_stopped() {
    let (mut m, t, stopped) = welded_to_0_12();
    let out = m.step(&standing(t), 1e-3);
    assert!(
        !out.arc && m.phase() == WeldPhase::Paused && out.travel,
        "the platform's crossing holds it, not the weld"
    );
    let mut t = t;
    for _ in 0..2000 {
        m.step(&standing(t), 1e-3);
        t += 1e-3;
    }
    assert_eq!((m.phase(), m.s()), (WeldPhase::Paused, stopped));
    // Moving again: the torch goes back onto the crater and strikes there as it travels on,
    // whatever its lag along the seam.
    let out = m.step(
        &WeldInputs {
            along: 0.001,
            ..on_seam(t)
        },
        1e-3,
    );
    assert!(!out.arc && out.travel && m.phase() == WeldPhase::Striking { hold: false });
    // Back 3 mm of overlap and the 2 mm the 0.2 s settle travels at 10 mm/s.
    assert!((out.s - (stopped - 0.005)).abs() < 1e-12, "{}", out.s);
    let struck = run_while(
        &mut m,
        t,
        |t| WeldInputs {
            along: 0.001,
            ..on_seam(t)
        },
        |m| matches!(m.phase(), WeldPhase::Striking { .. }),
    );
    assert_eq!(m.phase(), WeldPhase::Welding);
    // After the settle time, 2 mm on: the overlap's 3 mm short of where the arc went out.
    assert!((struck - t - 0.2).abs() < 3e-3, "{}", struck - t);
    assert!((m.s() - (stopped - 0.003)).abs() < 2e-5, "{} {stopped}", m.s());
}

/// A restart whose torch stays out of tolerance longer than the settle (the chassis jolts as a
/// pair lands) does not strike past the crater: its target waits there, and the arc strikes
/// on the crater once the torch holds tolerance for the settle time.
#[test]
fn a_late_strike_waits_on_the_crater_and_leaves_no_gap() {
    let (mut m, t, crater) = welded_to_0_12();
    m.step(&standing(t), 1e-3);
    assert_eq!(m.phase(), WeldPhase::Paused);
    // Moving again with the torch 0.8 mm off for 1 s: 10 mm of travel, the back-off is 5 mm.
    let jolted = move |at: f64| {
        move |now: f64| WeldInputs {
            error: Some((0.0, if now < at + 1.0 { 0.0008 } else { 0.0001 })),
            ..on_seam(now)
        }
    };
    let restart = t + 1e-3;
    let mut t = restart;
    let mut furthest: f64 = 0.0;
    while matches!(m.phase(), WeldPhase::Paused | WeldPhase::Striking { .. }) && t < restart + 10.0 {
        let out = m.step(&jolted(restart)(t), 1e-3);
        assert!(!out.arc || m.phase() == WeldPhase::Welding);
        if !out.arc {
            furthest = furthest.max(out.s);
        }
        t += 1e-3;
    }
    assert_eq!(m.phase(), WeldPhase::Welding);
    assert!(
        furthest <= crater + 1e-12,
        "the target passed the crater unwelded: {furthest} > {crater}"
    );
    // Struck a tolerance short of the crater (the tip leads a standing target while the
    // platform drives on), the settle after the torch came back into tolerance.
    assert!((m.s() - (crater - 0.0005)).abs() < 1e-12, "{} {crater}", m.s());
    assert!((t - restart - 1.2).abs() < 0.01, "{}", t - restart);
}

#[test]
fn the_torch_hops_an_obstacle_across_the_seam_and_strikes_beyond_it() {
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    // The camera saw an obstacle from 0.15 m; past it, from 0.16 m on.
    let near = |t| WeldInputs {
        obstacle: Some((0.15, None)),
        ..on_seam(t)
    };
    let both = |t| WeldInputs {
        obstacle: Some((0.15, Some(0.16))),
        ..on_seam(t)
    };
    let t = run_while(&mut m, 0.0, near, |m| m.phase() != WeldPhase::Hopping { from: 0.15 });
    // The arc went out a clearance before it, and the torch lifts.
    assert!((m.s() - 0.14).abs() < 2e-5, "{}", m.s());
    let out = m.step(&near(t), 1e-3);
    assert!(!out.arc && out.lift == 0.12 && out.travel);
    let t = run_while(&mut m, t, both, |m| matches!(m.phase(), WeldPhase::Hopping { .. }));
    assert!(
        (m.s() - 0.17).abs() < 2e-5 && m.phase() == WeldPhase::Striking { hold: true },
        "{} {:?}",
        m.s(),
        m.phase()
    );
    assert_eq!(m.step(&both(t), 1e-3).lift, 0.0);
    let t = run_while(&mut m, t, both, |m| matches!(m.phase(), WeldPhase::Striking { .. }));
    assert_eq!(m.phase(), WeldPhase::Welding);
    // Past it, it stays behind: the weld goes on to the end.
    run_while(&mut m, t, both, |m| m.phase().is_live());
    assert_eq!((m.phase(), m.s()), (WeldPhase::Parked, 0.2));
}

#[test]
fn an_obstacle_without_a_far_side_stops_the_weld() {
    let mut m = WeldMachine::new(settings(), Hop { longest: 0.05, ..hop() }, 0.05);
    let near = |t| WeldInputs {
        obstacle: Some((0.12, None)),
        ..on_seam(t)
    };
    run_while(&mut m, 0.0, near, |m| m.phase().is_live() && m.s() < 0.2);
    let WeldPhase::Stopped(why) = m.phase() else {
        panic!("{:?}", m.phase())
    };
    assert!(why.to_string().contains("from s = 0.1200 m has no far side"), "{why}");
    // One that reaches past the end of the seam ends the weld there.
    let mut m = WeldMachine::new(settings(), hop(), 0.05);
    run_while(&mut m, 0.0, near, |m| m.phase().is_live());
    assert_eq!((m.phase(), m.s()), (WeldPhase::Parked, 0.2));
}

proptest! {
    /// Whatever the errors, the platform and the obstacles do: the arc burns only while
    /// welding, and then the torch is not lifted; the torch's s only moves on (but for a
    /// restart's step back onto its crater) and stays on the seam; a stopped or parked weld stays so; and the arc never burns through more than the
    /// allowed time of out-of-tolerance or unseen seam.
    #[test]
    fn the_weld_machine_keeps_its_invariants(
        steps in proptest::collection::vec((0u8..6, -0.002..0.002f64, -0.002..0.002f64, any::<bool>(), 0u8..4), 1..600),
    ) {
        let c = settings();
        let mut m = WeldMachine::new(c, hop(), 0.05);
        let dt = 0.01;
        let (mut last_s, mut bad_run, mut terminal) = (c.start - c.run_in, 0.0f64, None);
        let mut paused = false;
        for (k, (kind, l, h, standing, obstacle)) in steps.iter().enumerate() {
            let t = k as f64 * dt;
            let input = WeldInputs {
                t,
                error: if *kind == 0 { None } else if *kind < 4 { Some((l / 10.0, h / 10.0)) } else { Some((*l, *h)) },
                along: *l,
                unreachable: None,
                platform_moving: !*standing || k % 3 != 0,
                obstacle: match obstacle {
                    0 | 1 => None,
                    2 => Some((0.13, None)),
                    _ => Some((0.13, Some(0.15))),
                },
            };
            let out = m.step(&input, dt);
            prop_assert!(!out.arc || m.phase() != WeldPhase::Approach);
            prop_assert!(!out.arc || out.lift == 0.0);
            // On, but for a restart's step back onto the crater.
            let back = if paused && !matches!(m.phase(), WeldPhase::Paused) { c.restart_overlap + 1e-12 } else { 0.0 };
            prop_assert!(out.s >= last_s - back && out.s <= c.end, "{} after {}", out.s, last_s);
            paused = matches!(m.phase(), WeldPhase::Paused);
            last_s = out.s;
            if let Some(p) = terminal {
                prop_assert_eq!(m.phase(), p);
                prop_assert!(!out.arc);
            }
            if !m.phase().is_live() {
                terminal = Some(m.phase());
            }
            let in_tol = input.error.is_some_and(|(l, h)| l.abs() <= c.tolerance && h.abs() <= c.tolerance);
            bad_run = if out.arc && !in_tol { bad_run + dt } else { 0.0 };
            prop_assert!(bad_run <= c.out_of_tolerance_time.max(c.seam_loss_time) + 1e-9);
        }
    }
}

#[test]
fn the_joint_integral_removes_a_steady_offset_and_stays_bounded() {
    let mut i = JointIntegral::new(10.0, 0.01);
    let q_d = Joints5::repeat(0.5);
    // A loop that stands 1 mrad short of whatever it is asked for.
    let mut cmd = q_d;
    for _ in 0..5000 {
        let q = cmd - Joints5::repeat(0.001);
        cmd = i.step(&q_d, &q, 1e-3);
    }
    assert!((cmd - q_d - Joints5::repeat(0.001)).norm() < 1e-9, "{cmd}");
    // A joint that cannot move: the correction stops at its limit.
    let mut i = JointIntegral::new(10.0, 0.01);
    for _ in 0..100_000 {
        cmd = i.step(&q_d, &Joints5::zeros(), 1e-3);
    }
    assert!((cmd - q_d - Joints5::repeat(0.01)).norm() < 1e-12);
}

#[test]
fn the_nearest_seen_point_stands_in_outside_what_was_seen() {
    let mut m = SeamMap::with_room(8);
    assert!(m.nearest(0.0).is_none());
    m.insert(SeamPoint {
        s: 0.1,
        lateral: 0.001,
        height: 0.002,
    });
    m.insert(SeamPoint {
        s: 0.2,
        lateral: 0.003,
        height: 0.004,
    });
    assert_eq!(m.nearest(0.0).unwrap().lateral, 0.001);
    assert_eq!(m.nearest(0.5).unwrap().height, 0.004);
    assert!((m.nearest(0.15).unwrap().lateral - 0.002).abs() < 1e-15);
}

#[test]
fn the_live_height_is_the_mean_of_the_window_and_none_without_readings() {
    let mut h = LiveHeight::new(0.2, 25.0);
    assert_eq!(h.at(1.0), None);
    h.push(0.70, 0.004); // older than the window at t = 1.0
    h.push(0.84, 0.001);
    h.push(0.88, f64::NAN); // dropped
    h.push(0.92, 0.002);
    h.push(0.96, 0.003);
    assert!((h.at(1.0).unwrap() - 0.002).abs() < 1e-15);
    // Nothing within the window: the caller falls back on the map.
    assert_eq!(h.at(2.0), None);
    // A window of 0 is the map's height only.
    let mut off = LiveHeight::new(0.0, 25.0);
    off.push(1.0, 0.001);
    assert_eq!(off.at(1.0), None);
    // A long window keeps every frame of it: 4 s of a 25 Hz camera, 0 mm to 99 mm.
    let mut long = LiveHeight::new(4.0, 25.0);
    for k in 0..100 {
        long.push(k as f64 * 0.04, k as f64 * 1e-3);
    }
    assert!((long.at(3.96).unwrap() - 0.0495).abs() < 1e-12, "{:?}", long.at(3.96));
}

proptest! {
    /// Whatever was seen, the live height lies within the readings of its window, and a
    /// reading older than the window never moves it.
    #[test]
    fn the_live_height_stays_within_its_window(
        heights in proptest::collection::vec(-0.01f64..0.01, 1..200),
        old in -1.0f64..1.0,
    ) {
        let mut h = LiveHeight::new(0.2, 25.0);
        h.push(-10.0, old);
        for (i, z) in heights.iter().enumerate() {
            h.push(i as f64 * 0.04, *z);
        }
        let now = (heights.len() - 1) as f64 * 0.04;
        let within: Vec<f64> = heights
            .iter()
            .enumerate()
            .filter(|(i, _)| now - *i as f64 * 0.04 <= 0.2)
            .map(|(_, z)| *z)
            .collect();
        let got = h.at(now).unwrap();
        let (lo, hi) = within.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), z| (a.min(*z), b.max(*z)));
        prop_assert!(got >= lo - 1e-15 && got <= hi + 1e-15, "{got} not in [{lo}, {hi}]");
    }
}

/// A rounded corner's platform arc is searched for, not set: it keeps the trailing torch
/// nearer the seam's arc than the arc concentric with it (the seam's own tangent), the swing
/// falls as the corner opens, and a corner rounded by next to nothing is turned as a sharp bend
/// is, over about 1.4 trails (`BEND_TANGENT_PER_TRAIL`, found the same way).
#[test]
fn a_rounded_corner_is_turned_on_the_arc_that_keeps_the_torch_nearest_its_seam() {
    let (trail, turn) = (0.47, -20f64.to_radians());
    let mut last = f64::INFINITY;
    for radius in [2.0, 3.0, 4.0] {
        let (tangent, swing) = corner_tangent(radius, turn, trail, 0.0);
        let own = radius * 10f64.to_radians().tan();
        let concentric = torch_swing(radius, turn, own, trail, 0.0);
        assert!(swing < 0.7 * concentric, "R {radius}: {swing} against {concentric} m");
        assert!(tangent > own, "R {radius}: the platform's arc begins before the seam's");
        assert!(swing < last, "R {radius}: {swing} m, more than at a smaller radius");
        // Its neighbours along the search do worse.
        for t in [tangent - 0.05, tangent + 0.05] {
            assert!(torch_swing(radius, turn, t, trail, 0.0) > swing);
        }
        last = swing;
    }
    let (tangent, swing) = corner_tangent(1e-4, turn, trail, 0.0);
    assert!((1.35..1.5).contains(&(tangent / trail)), "{} trails", tangent / trail);
    let sharp = torch_swing(0.0, turn, BEND_TANGENT_PER_TRAIL * trail, trail, 0.0);
    assert!(swing <= sharp && sharp - swing < 1e-3, "{swing} against {sharp} m");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// Whatever the corner (radius, turn either way, the torch off the centre line), the arc
    /// found carries the trailing torch no further off the seam than the arc concentric with
    /// the seam's own, the sharp bend's 1.4 trails, or its neighbours 2 cm either side.
    #[test]
    fn a_rounded_corners_arc_is_never_worse_than_the_obvious_ones(
        radius in 0.5..6.0f64,
        degrees in 3.0..60.0f64,
        left in any::<bool>(),
        offset in -0.02..0.02f64,
    ) {
        let turn = if left { degrees } else { -degrees }.to_radians();
        let trail = 0.47;
        let (tangent, swing) = corner_tangent(radius, turn, trail, offset);
        prop_assert!(swing.is_finite() && tangent > 0.0);
        let own = radius * (turn.abs() / 2.0).tan();
        for other in [own, BEND_TANGENT_PER_TRAIL * trail, tangent - 0.02, tangent + 0.02] {
            let theirs = torch_swing(radius, turn, other, trail, offset);
            prop_assert!(swing <= theirs + 1e-6, "{swing} against {theirs} m at a tangent of {other} m");
        }
    }
}

/// A reading agrees with the map near what was seen, within 0.3 mm across and 3 mm in height,
/// more the farther it lies from the nearest point; a bead's top 90 mm up, or a joint 0.5 mm
/// over, does not. An empty map takes anything.
#[test]
fn the_map_refuses_a_reading_far_from_the_seam_seen() {
    let point = |s: f64, lateral: f64, height: f64| SeamPoint { s, lateral, height };
    let mut map = SeamMap::with_room(16);
    assert!(map.agrees(&point(0.5, 0.1, 0.1)));
    map.insert(point(0.0, 0.001, 0.0));
    map.insert(point(0.1, 0.002, 0.0));
    assert!(map.agrees(&point(0.1004, 0.0022, 0.002)));
    assert!(!map.agrees(&point(0.1004, 0.0025, 0.0)));
    assert!(!map.agrees(&point(0.1004, 0.002, 0.09)));
    assert!(
        !map.agrees(&point(0.05, 0.002, 0.0)),
        "inside what was seen, against its interpolation"
    );
    // 0.1 m beyond the last point seen the gates are 2 cm wider.
    assert!(map.agrees(&point(0.2, 0.022, 0.0)));
    assert!(!map.agrees(&point(0.2, 0.023, 0.0)));
}

/// The camera sees the chassis's sink through readings placed with the estimate of their
/// exposure: closed round that loop, one frame late, it settles on the true sink.
#[test]
fn the_ride_height_settles_on_the_sink_the_readings_show() {
    let sink = 0.0019;
    let mut ride = RideHeight::new(2.0, 0.005);
    assert_eq!(ride.sink(), 0.0);
    let mut placed_with = 0.0;
    for k in 0..500 {
        // The plate seen as high as the chassis stands lower than was assumed.
        ride.update(k as f64 * 0.04, placed_with, sink - placed_with);
        placed_with = ride.sink();
    }
    assert!((ride.sink() - sink).abs() < 1e-9, "{}", ride.sink());
    // Until a time constant's worth of frames (50 at 25 Hz) it is their mean: the first
    // estimate is there in a frame, not 2 s later.
    let mut first = RideHeight::new(2.0, 0.005);
    for (k, h) in [0.0018, 0.0020, 0.0019].iter().enumerate() {
        first.update(k as f64 * 0.04, 0.0, *h);
    }
    assert!((first.sink() - 0.0019).abs() < 1e-15, "{}", first.sink());
    // Past that, a step in what is seen moves it by the time between frames over the time
    // constant: 2 % a frame.
    let mut step = RideHeight::new(2.0, 0.005);
    for k in 0..100 {
        step.update(k as f64 * 0.04, 0.0, 0.0);
    }
    step.update(4.0, 0.0, 0.001);
    assert!((step.sink() - 0.00002).abs() < 1e-12, "{}", step.sink());
}

#[test]
fn the_ride_height_ignores_bad_readings_is_bounded_and_may_be_off() {
    let mut ride = RideHeight::new(2.0, 0.005);
    ride.update(0.0, 0.0, f64::NAN);
    ride.update(0.04, f64::INFINITY, 0.001);
    ride.update(f64::NAN, 0.0, 0.001);
    assert_eq!(ride.sink(), 0.0);
    // Something standing on the plate, seen as plate: no more than the bound.
    for k in 0..10 {
        ride.update(k as f64 * 0.04, 0.0, 0.09);
    }
    assert_eq!(ride.sink(), 0.005);
    // A reading from before the last is dropped, and the clock stays on the last: the next
    // frame moves the estimate by its own 40 ms.
    ride.update(0.0, 0.0, -0.09);
    assert_eq!(ride.sink(), 0.005);
    let mut late = RideHeight::new(2.0, 0.005);
    for k in 0..100 {
        late.update(k as f64 * 0.04, 0.0, 0.0);
    }
    late.update(1.0, 0.0, 0.001);
    late.update(4.0, 0.0, 0.001);
    assert!((late.sink() - 0.00002).abs() < 1e-12, "{}", late.sink());
    let mut off = RideHeight::new(0.0, 0.005);
    off.update(0.0, 0.0, 0.001);
    off.update(0.04, 0.0, 0.001);
    assert_eq!(off.sink(), 0.0);
}

proptest! {
    /// Whatever the camera shows, the estimate is finite and within its bound.
    #[test]
    fn the_ride_height_stays_within_its_bound(
        seen in proptest::collection::vec((-1.0f64..1.0, 0.0f64..0.2), 1..200),
    ) {
        let mut ride = RideHeight::new(2.0, 0.005);
        let mut t = 0.0;
        for (height, gap) in seen {
            t += gap;
            ride.update(t, ride.sink(), height);
            prop_assert!(ride.sink().is_finite() && ride.sink().abs() <= 0.005);
        }
    }
}
