//! The arm's sliding-mode controller with the CNN compensator (§3.3–3.5) as ECS systems.

use ferroclimb_control::arm_smc;
use ferroclimb_core::{
    ControlClock, ControlStage, EstimateStage, FaultCause, Safety, Tick, TickSet,
    arm::{ArmCompensator, ArmController, ArmReference, ArmTelemetry, ArmTelemetrySample},
    ecs::*,
    platform::ReferenceClock,
    robot::{ArmJoint, ArmJointCommand, JointState},
};
use ferroclimb_model::arm::Joints2;

/// Sliding-mode control of arm joints 2 and 3 with optional CNN compensation (eq. 27).
#[derive(Clone, Copy, Debug, Default)]
pub struct ArmControlPlugin;

impl Plugin for ArmControlPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<ReferenceClock>().add_systems(
            Tick,
            (
                check_joints.in_set(EstimateStage::Checks),
                // Both read the path clock; only one of them advances it (a sinusoid's).
                control_arm
                    .in_set(ControlStage::Track)
                    .after(crate::platform::track_reference),
                command_joints.in_set(TickSet::Actuate),
            ),
        );
    }
}

const JOINT_NAMES: [&str; 5] = ["joint 1", "joint 2", "joint 3", "joint 4", "joint 5"];

/// A NaN or infinite joint reading latches a fault before the controller sees it.
fn check_joints(joints: Query<(&ArmJoint, &JointState)>, clock: Res<ControlClock>, safety: Res<Safety>) {
    for (joint, state) in &joints {
        for value in [state.q, state.dq] {
            if !value.is_finite() {
                let sensor = JOINT_NAMES
                    .get(usize::from(joint.index).wrapping_sub(1))
                    .copied()
                    .unwrap_or("joint");
                safety.report(FaultCause::NonFiniteSensor { sensor, value }, &clock);
            }
        }
    }
}

/// The measured (q, q̇) of two joints, if both exist.
fn measured(joints: &Query<(&ArmJoint, &JointState)>, which: [u8; 2]) -> Option<(Joints2, Joints2)> {
    let get = |n: u8| joints.iter().find(|(j, _)| j.index == n).map(|(_, s)| *s);
    let (a, b) = (get(which[0])?, get(which[1])?);
    Some((Joints2::new(a.q, b.q), Joints2::new(a.dq, b.dq)))
}

/// The SMC step with the CNN's learning. While a fault holds the arm nothing steps, so nothing
/// learns, and the reference's time waits (`ReferenceClock`), so after a reset the arm goes
/// on from where it stopped rather than chasing a trajectory that ran on. Without a hold the
/// reference's time is the control clock's, bit for bit.
fn control_arm(
    mut controllers: Query<(&ArmController, &ArmReference, &mut ArmCompensator, &mut ArmTelemetry)>,
    joints: Query<(&ArmJoint, &JointState)>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
    mut path: Option<ResMut<ReferenceClock>>,
) {
    // Only a sinusoid runs on the reference's clock; a set-point's time is its writer's.
    let clocked = controllers
        .iter()
        .any(|(_, r, _, _)| matches!(r, ArmReference::Sinusoid(_)));
    let t = match path.as_mut() {
        Some(p) if clocked => p.advance(clock.tick, clock.dt(), safety.is_faulted()),
        _ => clock.now(),
    };
    for (ctrl, reference, mut compensator, mut telemetry) in &mut controllers {
        telemetry.0 = None;
        if safety.is_faulted() {
            continue;
        }
        let Some((q, dq)) = measured(&joints, ctrl.joints) else {
            continue;
        };
        let r = match reference {
            ArmReference::Sinusoid(s) => s.at(t),
            ArmReference::Setpoint(Some(r)) => *r,
            ArmReference::Setpoint(None) => continue,
        };
        match arm_smc::step(&ctrl.gains, &q, &dq, &r, compensator.0.as_mut(), clock.dt()) {
            Ok(step) => {
                telemetry.0 = Some(ArmTelemetrySample {
                    q: q.into(),
                    dq: dq.into(),
                    reference: r,
                    step,
                })
            }
            Err(fault) => safety.report(FaultCause::Arm(fault), &clock),
        }
    }
}

/// The controller's τ to its joints; without a fresh step, the joints hold where they are.
pub(crate) fn command_joints(
    controllers: Query<(&ArmController, &ArmTelemetry)>,
    mut joints: Query<(&ArmJoint, &JointState, &mut ArmJointCommand)>,
) {
    for (ctrl, telemetry) in &controllers {
        for (joint, state, mut cmd) in &mut joints {
            let Some(slot) = ctrl.joints.iter().position(|n| *n == joint.index) else {
                continue;
            };
            *cmd = match telemetry.0 {
                Some(sample) => ArmJointCommand::Torque(sample.step.tau[slot]),
                None => ArmJointCommand::Hold(state.q),
            };
        }
    }
}
