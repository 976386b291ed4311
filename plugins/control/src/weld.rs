//! The welding job as ECS systems: each tick the weld places the camera's newest reading on the
//! surface, puts the torch's goal on the mapped seam where the weld is, solves the arm for it,
//! steps the weld sequence, and hands the references on — joints 2 and 3 to the arm's
//! CNN-SMC (`ArmReference::Setpoint`), joints 1, 4 and 5 to their drives' position loops, the
//! platform's path clock, and the arc.
//!
//! Reads measurements only (the pose, the joints, the detector's readings) and the seam as
//! drawn; never the world's truth.

use ferroclimb_control::{
    crossing::Phase,
    weld::{
        GATE_RUN, JointPrefilter, SeamPoint, WeldInputs, WeldPhase, chassis_in_world, mount_in_chassis, solve_torch,
        split_rate,
        tilt::{chassis_sink, tilted},
        torch_goal,
    },
};
use ferroclimb_core::{
    ControlClock, ControlStage, FaultCause, Safety, Tick, TickSet,
    arm::{ArmKinematics, ArmMount, ArmReference},
    ecs::*,
    platform::{CrossingTelemetry, PlatformReference, PlatformTelemetry, ReferenceClock},
    robot::{
        ArmJoint, ArmJointCommand, ImuMeasurement, JointState, LiftLeg, LiftLegExtension, PoseMeasurement, Robot, Wheel,
    },
    weld::{ArcCommand, SeamCamera, SeamMeasurement, WeldController, WeldState, WeldTelemetry, WeldTelemetrySample},
};
use ferroclimb_model::{
    Pose, ReferenceTrajectory,
    arm::JointReferenceSample,
    arm5::Joints5,
    seam::{Seam, left},
};
use ferroclimb_vision::DetectError;
use nalgebra::{Isometry3, Point3, Translation3, Vector2, Vector3};

/// Runs the weld: plan (Control, before the trackers) and command (Actuate).
#[derive(Clone, Copy, Debug, Default)]
pub struct WeldPlugin;

impl Plugin for WeldPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<ReferenceClock>().add_systems(
            Tick,
            (
                plan_weld.in_set(ControlStage::Plan),
                command_weld.in_set(TickSet::Actuate).after(crate::arm::command_joints),
            ),
        );
    }
}

/// The narrowest obstacle across a seam, m: a seam seen nearer than this beyond where one
/// started is its near edge still.
const MIN_OBSTACLE: f64 = 0.005;

/// Measured poses kept for placing a frame's reading where it was exposed, ticks.
pub const WELD_HISTORY: usize = 512;

/// The drawn line at `s`, straight on past its ends (the torch runs in from before the start).
fn drawn(seam: &Seam, s: f64) -> (Vector2<f64>, Vector2<f64>) {
    let clamped = s.clamp(0.0, seam.length());
    let (p, t) = seam.drawn_at(clamped);
    (p + t * (s - clamped), t)
}

/// The arm's base in the world: the chassis where the measured pose puts it, sunk by what its
/// legs say and turned by its estimated tilt against the steel (`stance`: roll, pitch, sink).
fn arm_base(c: &WeldController, mount: &ArmMount, pose: Pose, stance: [f64; 3]) -> Isometry3<f64> {
    tilted(
        chassis_in_world(c.shape, pose, c.chassis_height - stance[2]),
        Vector2::new(stance[0], stance[1]),
    ) * mount_in_chassis(mount.position, mount.yaw)
}

/// The torch's pose in the world from a measured pose, the chassis's stance and joints.
fn torch_in_world(
    c: &WeldController,
    arm: &ArmKinematics,
    mount: &ArmMount,
    pose: Pose,
    stance: [f64; 3],
    q: &Joints5,
) -> Isometry3<f64> {
    let base = arm_base(c, mount, pose, stance);
    let tip = arm.0.tip(q);
    let r = nalgebra::UnitQuaternion::from_rotation_matrix(&arm.0.torch_rotation(q));
    base * Isometry3::from_parts(Translation3::from(tip), r)
}

/// The laser's reading placed on the surface: the sheet point (u, w) from the laser's pose
/// when the frame was exposed, located against the drawn line; and how far beyond the line's
/// ends it lies (0 between them, negative before the start).
fn place_reading(c: &WeldController, laser: &Isometry3<f64>, lateral: f64, range: f64) -> (SeamPoint, f64) {
    let p = laser * Point3::new(0.0, lateral, range);
    let (x, y, h) = c.shape.unroll(&p.coords);
    let at = c.drawn.locate(Vector2::new(x, y));
    let point = SeamPoint {
        s: at.s,
        lateral: at.lateral,
        height: h,
    };
    (point, at.beyond)
}

/// Whether a frame exposed at `tick` was taken with the torch down on the seam.
fn down(state: &WeldState, tick: u64) -> bool {
    matches!(state.machine.phase(), WeldPhase::Welding | WeldPhase::Approach) && tick >= state.down_since
}

type Robots<'w, 's> = Query<'w, 's, (&'static ArmKinematics, &'static ArmMount), With<Robot>>;

#[allow(clippy::too_many_arguments)]
fn plan_weld(
    mut welds: Query<(&WeldController, &mut WeldState, &mut WeldTelemetry)>,
    mut arms: Query<&mut ArmReference>,
    robot: Robots,
    poses: Query<&PoseMeasurement>,
    joints: Query<(&ArmJoint, &JointState)>,
    cameras: Query<(&SeamCamera, &SeamMeasurement)>,
    imus: Query<&ImuMeasurement>,
    legs: Query<(&LiftLeg, &LiftLegExtension)>,
    wheels: Query<&Wheel>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    mut path: ResMut<ReferenceClock>,
    (mut platforms, crossing): (
        Query<(&mut PlatformReference, &PlatformTelemetry)>,
        Option<Res<CrossingTelemetry>>,
    ),
) {
    let (Ok((arm, mount)), Ok(pose)) = (robot.single(), poses.single()) else {
        return;
    };
    let pose = pose.0;
    let mut q = Joints5::zeros();
    for (j, s) in &joints {
        if let Some(slot) = usize::from(j.index).checked_sub(1).filter(|i| *i < 5) {
            q[slot] = s.q;
        }
    }
    let dt = clock.dt();
    for (c, mut state, mut telemetry) in &mut welds {
        let state = &mut *state;
        if state.history.len() == WELD_HISTORY {
            state.history.pop_front();
        }
        // The chassis's tilt from the IMU (none without one: the frame as the pose gives it).
        if let Ok(imu) = imus.single() {
            let nominal = chassis_in_world(c.shape, pose, c.chassis_height).rotation;
            state
                .tilt
                .step(&nominal, &Vector3::from(imu.gyro), &Vector3::from(imu.accel), dt);
        }
        // Where the wheel pairs stand: each leg's lift at its pair's axle.
        let sink = chassis_sink(
            c.shape.curvature_along(pose.z),
            legs.iter()
                .filter_map(|(leg, lift)| wheels.iter().find(|w| w.pair == leg.pair).map(|w| (w.axle_x, lift.0))),
        );
        let tilt = state.tilt.tilt();
        let ride = state.ride.sink();
        let stance = [tilt.x, tilt.y, sink + ride];
        state.history.push_back((clock.tick, pose.into(), q, stance, ride));
        let base = arm_base(c, mount, pose, stance);
        // The torch tip where the measured pose and joints put it (telemetry and the error).
        let tip_in_world = base * Point3::from(arm.0.tip(&q));
        let tip = {
            let (x, y, h) = c.shape.unroll(&tip_in_world.coords);
            [x, y, h]
        };
        if safety.is_faulted() {
            telemetry.0 = Some(WeldTelemetrySample {
                phase: state.machine.phase(),
                s: state.machine.s(),
                arc: false,
                estimate: None,
                detected: None,
                tip,
                lane: lane_tally(state),
                refused: state.refused_total,
                stance: [tilt.x, tilt.y, sink, ride],
            });
            for mut r in &mut arms {
                *r = ArmReference::Setpoint(None);
            }
            path.paused = true;
            state.previous_goal = None;
            continue;
        }
        // The camera's newest reading, placed with the pose and joints of its exposure. A frame
        // without the stripe (the steel out of the camera's range: something stands on the
        // plate) marks an obstacle across the seam; the next seam seen beyond it ends it.
        let mut detected = None;
        for (camera, measurement) in &cameras {
            let Some(det) = measurement.0 else { continue };
            let Some((_, p, qe, stance_e, ride_e)) = state.history.iter().rev().find(|(k, ..)| *k == det.exposed)
            else {
                continue;
            };
            let torch = torch_in_world(c, arm, mount, Pose::from(*p), *stance_e, qe);
            let laser = torch * Isometry3::translation(camera.lead, 0.0, -camera.rise);
            match det.reading {
                Ok(reading) => {
                    let (point, beyond) = place_reading(c, &laser, reading.lateral, reading.range);
                    // A reading far from what was seen is not the joint (GATE_RUN of them in a
                    // row, and the seam did move): it is left out, as a frame without one is.
                    if !state.map.agrees(&point) && state.refused < GATE_RUN {
                        state.refused += 1;
                        state.refused_total += 1;
                        tracing::debug!(
                            weld = %c.name,
                            t = clock.now(),
                            s = point.s,
                            lateral_mm = point.lateral * 1e3,
                            height_mm = point.height * 1e3,
                            "a camera reading far from the seam seen is left out"
                        );
                        continue;
                    }
                    state.refused = 0;
                    // Seen past it with the torch still down (a short obstacle); lifted, the
                    // camera sees the plate again only where the torch comes down.
                    if let Some((from, None)) = state.obstacle
                        && point.s > from + MIN_OBSTACLE
                        && down(state, det.exposed)
                    {
                        state.obstacle = Some((from, Some(point.s)));
                    }
                    // Past the drawn line's end the camera sees no joint of this seam: what it
                    // finds there (the groove's end, bare plate) would be mapped at the end,
                    // every reading on the same s, and pull the torch off as it gets there.
                    // (Before the start the readings stand in for the joint the run-in has not
                    // reached: the map's first point is where the arc strikes.)
                    if beyond <= 0.0 {
                        state.map.insert(point);
                    }
                    state.live.push(det.exposed as f64 * dt, point.height);
                    if beyond <= 0.0 {
                        state.ride.update(det.exposed as f64 * dt, *ride_e, point.height);
                    }
                    detected = Some((point.s, point.lateral));
                }
                // Only while the torch is down on the seam: lifted or being lowered, the camera
                // is out of range of the plate anyway.
                Err(DetectError::NoStripe(_)) if down(state, det.exposed) => {
                    let here = place_reading(c, &laser, 0.0, c.standoff + camera.rise).0.s;
                    let seen_past = matches!(state.obstacle, Some((_, Some(end))) if here > end);
                    if state.obstacle.is_none() || seen_past {
                        // It starts where the seam was last seen before it.
                        let from = state.map.last().map_or(here, |p| p.s.min(here));
                        state.obstacle = Some((from, None));
                    }
                }
                Err(_) => {}
            }
        }
        // The goal: the mapped joint where the weld is (the drawn line before the camera has
        // seen it), the torch lifted when parked.
        let s = state.machine.s();
        // Within a tolerance before the first point seen (the first strike stands short of
        // the start) that point stands for the joint.
        let tolerance = state.machine.settings().tolerance;
        let mapped = state
            .map
            .at(s)
            .or_else(|| state.map.nearest(s).filter(|p| (0.0..=tolerance).contains(&(p.s - s))));
        let (at, tangent) = drawn(&c.drawn, s);
        // Before the camera has seen where the torch is (the run-in), the nearest it has seen:
        // the plate's height there is in the same measured chassis frame as the torch. The
        // height from the newest readings when there are any (`LiveHeight`: the chassis may
        // have tilted since the map's point was placed).
        let (lateral, mapped_height) = state.map.nearest(s).map_or((0.0, 0.0), |m| (m.lateral, m.height));
        let height = state.live.at(clock.now()).unwrap_or(mapped_height);
        let lift = state.machine.lift();
        let goal_at = |base: &Isometry3<f64>, s: f64| {
            let (at, tangent) = drawn(&c.drawn, s);
            torch_goal(
                c.shape,
                base,
                at + left(tangent) * lateral,
                height,
                tangent,
                c.standoff + lift,
                c.travel_angle,
            )
        };
        let goal = goal_at(&base, s);
        let start = state.target.unwrap_or(q);
        let (target, unreachable) = if c.hold_arm {
            (state.target.unwrap_or(q), None)
        } else {
            // Out of reach is the tip's: a torch a few milliradians off its pitch (a joint at
            // its limit) still welds.
            match solve_torch(&arm.0, &goal, &start, 1e-9) {
                Ok(t) => (t, None),
                Err(f) => match (arm.0.tip(&f.best) - goal.tip).norm() {
                    short if short <= c.reach_tolerance => (f.best, None),
                    short => (start, Some(short)),
                },
            }
        };
        // How far the torch (measured joints through the kinematics) is from the goal.
        let frame = c.shape.frame(at.x, at.y);
        let off_goal = tip_in_world - (base * Point3::from(goal.tip));
        let along3: Vector3<f64> = frame.column(0) * tangent.x + frame.column(1) * tangent.y;
        let left3: Vector3<f64> = {
            let l = left(tangent);
            frame.column(0) * l.x + frame.column(1) * l.y
        };
        let estimate = mapped.map(|_| (off_goal.dot(&left3), off_goal.dot(&frame.column(2))));
        let before = state.machine.phase();
        let was_down = matches!(before, WeldPhase::Welding | WeldPhase::Approach);
        let out = state.machine.step(
            &WeldInputs {
                t: clock.now(),
                error: estimate,
                along: off_goal.dot(&along3),
                unreachable,
                // The crossing's say, not the weld's own pause.
                platform_moving: path.running && !path.held,
                // Lifted over it, the camera is out of range of the plate beyond: the seam
                // resumes where the obstacle's known depth ends it, unless it was seen sooner.
                obstacle: state
                    .obstacle
                    .map(|(from, end)| (from, Some(end.unwrap_or(from + c.obstacle_depth)))),
            },
            dt,
        );
        if let (true, WeldPhase::Stopped(why)) = (before.is_live(), state.machine.phase()) {
            safety.report(
                FaultCause::Weld {
                    reason: why.to_string(),
                },
                &clock,
            );
        }
        // The targets' smooth rate: how far the travel and the chassis's motion since the last
        // tick moved them, the seam's correction (lateral, height, lift) held — a new reading
        // moves the target by a step, which the filter takes as a step.
        let rate = match state.previous_goal {
            Some((before, stance_before, s_before))
                if c.rate_feedforward > 0.0 && !c.hold_arm && unreachable.is_none() =>
            {
                let base_before = arm_base(c, mount, before, stance_before);
                // Across the seam in the arm base's frame.
                let across = base.inverse_transform_vector(&left3);
                solve_torch(&arm.0, &goal_at(&base_before, s_before), &target, 1e-9)
                    .ok()
                    .map(|then| split_rate(&arm.0, &target, &((target - then) / dt), &across))
            }
            _ => None,
        };
        state.previous_goal = Some((pose, stance, s));
        let prefilter = state.prefilter.get_or_insert_with(|| {
            JointPrefilter::new(c.prefilter, c.joint_limits.0, c.joint_limits.1, q)
                .with_rate_feedforward(c.rate_feedforward)
                .with_lateral_feedforward(c.lateral_feedforward)
        });
        let r = prefilter.step_with_rates(&target, rate.as_ref(), dt);
        for mut a in &mut arms {
            *a = ArmReference::Setpoint(Some(JointReferenceSample {
                q: nalgebra::Vector2::new(r.q[1], r.q[2]),
                dq: nalgebra::Vector2::new(r.dq[1], r.dq[2]),
                ddq: nalgebra::Vector2::new(r.ddq[1], r.ddq[2]),
            }));
        }
        path.paused = !out.travel;
        // The workspace edge: an arm reaching too far across moves the path over.
        if let (Some(keeper), Ok((mut reference, platform))) = (state.lane.as_mut(), platforms.single_mut()) {
            let t = path.ticks as f64 * dt;
            let reach = (base.rotation * (goal.tip - arm.0.tip(&c.home))).dot(&left3);
            // The platform controller's last step (it tracks after this plans): its θ_e and
            // v_d; none yet, or faulted, and nothing is judged.
            let (heading_error, speed) = platform
                .0
                .map_or((f64::NAN, 0.0), |p| (p.step.error[2], p.reference.twist.v));
            let judge = matches!(state.machine.phase(), WeldPhase::Welding | WeldPhase::Hopping { .. })
                && out.travel
                && path.running
                && !path.held
                && crossing.as_ref().is_none_or(|c| c.phase == Phase::Driving);
            // The move must be over before the weld ends and before the next crossing can
            // begin (the crossing creeps straight ahead: a path turning under it would leave
            // the robot off it when the crossing hands back).
            let room =
                (state.machine.settings().end - out.s).min(crossing.as_ref().map_or(f64::INFINITY, |c| c.clear_ahead));
            if let Some(m) = keeper.step(reach, heading_error, t, dt, speed, judge, room) {
                let moved = match reference.0 {
                    ReferenceTrajectory::Preset(p) => p.lane_change(t, m.shift, m.turn, keeper.radius),
                    _ => None,
                };
                match moved {
                    Some(moved) => {
                        reference.0 = ReferenceTrajectory::Preset(moved);
                        keeper.changed(m, t, speed);
                        tracing::info!(
                            weld = %c.name,
                            t = clock.now(),
                            s = out.s,
                            reach_mm = reach * 1e3,
                            shift_mm = m.shift * 1e3,
                            turn_deg = m.turn.to_degrees(),
                            "the arm reaches far across the seam: the platform's path moves over"
                        );
                    }
                    None => keeper.refused(t),
                }
            }
        }
        if !was_down && matches!(state.machine.phase(), WeldPhase::Welding | WeldPhase::Approach) {
            state.down_since = clock.tick;
        }
        // Hopped: that obstacle is behind the torch.
        if matches!(before, WeldPhase::Hopping { .. }) && !matches!(state.machine.phase(), WeldPhase::Hopping { .. }) {
            state.obstacle = None;
        }
        state.target = Some(target);
        telemetry.0 = Some(WeldTelemetrySample {
            phase: state.machine.phase(),
            s: out.s,
            arc: out.arc,
            estimate,
            detected,
            tip,
            lane: lane_tally(state),
            refused: state.refused_total,
            stance: [tilt.x, tilt.y, sink, ride],
        });
    }
}

/// The moves the path made so far, their shift and turn (none without lane changes).
fn lane_tally(state: &WeldState) -> (u32, f64, f64) {
    state
        .lane
        .as_ref()
        .map_or((0, 0.0, 0.0), |k| (k.changes, k.shift, k.turn))
}

/// Joints 1, 4 and 5 to their drives' position loops at the prefilter's q_d with the weld's
/// integral action (joints 2 and 3 are the arm controller's), and the arc.
fn command_weld(
    mut welds: Query<(&mut WeldState, &WeldTelemetry)>,
    mut joints: Query<(&ArmJoint, &JointState, &mut ArmJointCommand)>,
    clock: Res<ControlClock>,
    mut arcs: Query<&mut ArcCommand>,
) {
    for (mut state, telemetry) in &mut welds {
        let Some(prefilter) = state.prefilter else { continue };
        let q_d = prefilter.position();
        let mut q = q_d;
        for (joint, measured, _) in &joints {
            if let Some(i) = usize::from(joint.index).checked_sub(1).filter(|i| *i < 5) {
                q[i] = measured.q;
            }
        }
        let target = state.integral.step(&q_d, &q, clock.dt());
        for (joint, _, mut cmd) in &mut joints {
            if matches!(joint.index, 1 | 4 | 5) {
                let i = usize::from(joint.index) - 1;
                *cmd = ArmJointCommand::Track {
                    q: target[i],
                    dq: prefilter.velocity()[i],
                };
            }
        }
        for mut arc in &mut arcs {
            arc.on = telemetry.0.is_some_and(|t| t.arc);
        }
    }
}
