//! `Odometry(...)`: dead reckoning of the controlled point from the wheel encoders, written as
//! the pose measurement the controllers read. It stands in for a pose sensor (a total station
//! or a camera on the wall) on a robot that has only encoders, and it drifts as odometry does:
//! the offset d it assumes and any scale error of the encoders integrate into the pose.

use ferroclimb::{
    RunError, SensorPlugin,
    core::{
        ControlClock, EstimateStage, Tick,
        ecs::*,
        robot::{DriveGeometry, InitialPose, PoseMeasurement, Side, Wheel, WheelSpeed},
    },
    model::{Pose, platform::kinematics_rk4_step},
    scene::{Scene, kind::Problem, schema::SensorSpec},
};
use serde::{Deserialize, Serialize};

/// The scene entry: `sensors: [Odometry(d: 0.025, scale_error: 0.0)]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Odometry {
    /// The centroid offset d the integration assumes (eq. 2), m.
    #[serde(default)]
    pub d: f64,
    /// Encoder scale error: the estimate reads (1 + scale_error) × the measured wheel speeds.
    #[serde(default)]
    pub scale_error: f64,
}

/// The dead-reckoned pose and the tick it was last integrated to.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct OdometryPose {
    /// The estimate.
    pub pose: Pose,
    /// The tick of the estimate (a wall-clock controller may skip ticks).
    pub tick: Option<u64>,
}

#[derive(Resource, Clone, Copy, Debug)]
struct Settings {
    d: f64,
    gain: f64,
}

impl SensorPlugin for Odometry {
    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        if !scene
            .robot
            .sensors
            .iter()
            .any(|s| matches!(s, SensorSpec::Encoders { .. }))
        {
            return Err(Problem::at(
                &["robot", "sensors"],
                "the Odometry sensor integrates wheel encoders; expected an Encoders sensor in robot.sensors",
            ));
        }
        if !(self.d.is_finite() && self.scale_error.is_finite() && self.scale_error > -1.0) {
            return Err(Problem::at(
                &["sensors"],
                format!(
                    "Odometry(d: {}, scale_error: {}); expected a finite d and a scale error above -1",
                    self.d, self.scale_error
                ),
            ));
        }
        Ok(())
    }

    fn build(&self, app: &mut App, _scene: &Scene) -> Result<(), RunError> {
        app.insert_resource(Settings {
            d: self.d,
            gain: 1.0 + self.scale_error,
        })
        .add_systems(bevy_app::Startup, start)
        .add_systems(Tick, estimate.in_set(EstimateStage::Sensors));
        Ok(())
    }
}

/// The estimate starts where the robot is placed, and there is a pose measurement to write.
fn start(mut commands: Commands, robot: Query<&InitialPose>, poses: Query<&PoseMeasurement>) {
    let pose = robot.single().map_or(Pose::zeros(), |p| p.0);
    commands.insert_resource(OdometryPose { pose, tick: None });
    if poses.is_empty() {
        commands.spawn(PoseMeasurement(pose));
    }
}

/// Integrates the driven wheels' mean speed per side over the ticks since the last estimate.
fn estimate(
    settings: Res<Settings>,
    clock: Res<ControlClock>,
    mut odometry: ResMut<OdometryPose>,
    geometry: Query<&DriveGeometry>,
    wheels: Query<(&Wheel, &WheelSpeed)>,
    mut poses: Query<&mut PoseMeasurement>,
) {
    let Ok(geometry) = geometry.single() else { return };
    let (mut sum, mut count) = ([0.0; 2], [0u32; 2]);
    for (wheel, speed) in wheels.iter().filter(|(w, _)| w.driven) {
        let i = usize::from(wheel.side == Side::Right);
        sum[i] += speed.0;
        count[i] += 1;
    }
    let side = |i: usize| {
        if count[i] == 0 {
            0.0
        } else {
            settings.gain * sum[i] / f64::from(count[i])
        }
    };
    let twist = geometry.0.twist(side(0), side(1));
    let steps = odometry.tick.map_or(0, |last| clock.tick.saturating_sub(last));
    let h = steps as f64 * clock.dt();
    if h > 0.0 {
        odometry.pose = kinematics_rk4_step(&odometry.pose, twist, settings.d, h);
    }
    odometry.tick = Some(clock.tick);
    for mut pose in &mut poses {
        pose.0 = odometry.pose;
    }
}
