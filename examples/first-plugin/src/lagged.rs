//! `LaggedDrive(...)`: a second simulator. The platform follows the paper's kinematics (eq. 2)
//! with the robot's true centroid offset, but each side's wheels reach their commanded speed
//! through a first-order lag of time constant τ, as a speed-controlled motor does. The pose
//! sensor reads the true pose; the encoders read the wheels' actual speed. The truth stays in
//! this module: controllers see only the measurements.

use ferroclimb::{
    BackendContext, BackendPlugin, RunError,
    core::{
        ControlClock, Tick, TickSet,
        ecs::*,
        robot::{
            Body, DriveGeometry, InitialPose, LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetGap,
            PoseMeasurement, Side, Wheel, WheelSpeed, WheelSpeedCommand,
        },
    },
    model::{DiffDrive, Pose, platform::kinematics_rk4_step},
    scene::{Scene, kind::Problem},
};
use serde::{Deserialize, Serialize};

/// The scene entry: `backend: LaggedDrive(time_constant: 0.05)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaggedDrive {
    /// τ of the wheels' speed response, s.
    #[serde(default = "default_time_constant")]
    pub time_constant: f64,
}

fn default_time_constant() -> f64 {
    0.05
}

/// Ground truth: private to this backend.
#[derive(Resource, Clone, Copy, Debug)]
struct Truth {
    pose: Pose,
    d: f64,
    drive: DiffDrive,
    /// Actual wheel speed of the left and right side, rad/s.
    wheels: [f64; 2],
}

#[derive(Resource, Clone, Copy, Debug)]
struct TimeConstant(f64);

impl BackendPlugin for LaggedDrive {
    fn check(&self, _scene: &Scene) -> Result<(), Problem> {
        if !(self.time_constant.is_finite() && self.time_constant > 0.0) {
            return Err(Problem::at(
                &["backend", "time_constant"],
                format!(
                    "LaggedDrive time_constant {}; expected a positive time, s",
                    self.time_constant
                ),
            ));
        }
        Ok(())
    }

    fn build(&self, app: &mut App, _scene: &Scene, context: BackendContext) -> Result<(), RunError> {
        if context.arm {
            return Err(RunError::Plugin(
                "LaggedDrive simulates the platform only; run arm controllers on Model or Rapier".into(),
            ));
        }
        app.insert_resource(TimeConstant(self.time_constant))
            .add_systems(bevy_app::Startup, place)
            .add_systems(
                Tick,
                (
                    measure.in_set(TickSet::Sense),
                    (drive, move_legs).in_set(TickSet::World),
                ),
            );
        Ok(())
    }
}

fn place(mut commands: Commands, robot: Query<(&Body, &InitialPose, &DriveGeometry)>) {
    let Ok((body, initial, drive)) = robot.single() else {
        tracing_free_error("LaggedDrive: the scene has no single robot with a body, initial pose and drive");
        return;
    };
    commands.insert_resource(Truth {
        pose: initial.0,
        d: body.centroid_offset,
        drive: drive.0,
        wheels: [0.0; 2],
    });
}

/// Without `tracing` as a dependency, a set-up error goes to stderr.
fn tracing_free_error(message: &str) {
    eprintln!("{message}");
}

/// Sense: the true pose, the wheels' actual speeds, magnet gaps from the legs.
fn measure(
    truth: Option<Res<Truth>>,
    mut poses: Query<&mut PoseMeasurement>,
    mut encoders: Query<(&Wheel, &mut WheelSpeed)>,
    legs: Query<(&LiftLeg, &LiftLegExtension)>,
    mut magnets: Query<(&Magnet, &mut MagnetGap)>,
) {
    let Some(truth) = truth else { return };
    for mut pose in &mut poses {
        pose.0 = truth.pose;
    }
    for (wheel, mut speed) in &mut encoders {
        speed.0 = truth.wheels[usize::from(wheel.side == Side::Right)];
    }
    for (magnet, mut gap) in &mut magnets {
        let ext = legs
            .iter()
            .find(|(l, _)| l.pair == magnet.pair)
            .map_or(0.0, |(_, e)| e.0);
        gap.0 = magnet.rest_gap + ext;
    }
}

/// World: each side's speed moves toward its command by the exact first-order step, then the
/// pose is integrated by RK4 with the true d and the speeds at the end of the step.
fn drive(
    truth: Option<ResMut<Truth>>,
    tau: Res<TimeConstant>,
    wheels: Query<(&Wheel, &WheelSpeedCommand)>,
    clock: Res<ControlClock>,
) {
    let Some(mut truth) = truth else { return };
    let (mut sum, mut count) = ([0.0; 2], [0u32; 2]);
    for (wheel, cmd) in wheels.iter().filter(|(w, _)| w.driven) {
        let i = usize::from(wheel.side == Side::Right);
        sum[i] += cmd.0;
        count[i] += 1;
    }
    let alpha = 1.0 - (-clock.dt() / tau.0).exp();
    for i in 0..2 {
        let command = if count[i] == 0 {
            0.0
        } else {
            sum[i] / f64::from(count[i])
        };
        truth.wheels[i] += alpha * (command - truth.wheels[i]);
    }
    let u = truth.drive.twist(truth.wheels[0], truth.wheels[1]);
    let d = truth.d;
    truth.pose = kinematics_rk4_step(&truth.pose, u, d, clock.dt());
}

/// World: each leg moves toward its target at its rated speed, within its stroke.
fn move_legs(mut legs: Query<(&LiftLeg, &LiftLegTarget, &mut LiftLegExtension)>, clock: Res<ControlClock>) {
    for (leg, target, mut ext) in &mut legs {
        let goal = target.0.clamp(0.0, leg.stroke);
        let step = leg.speed * clock.dt();
        ext.0 += (goal - ext.0).clamp(-step, step);
    }
}
