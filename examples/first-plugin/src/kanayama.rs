//! `Kanayama(...)`: the kinematic tracking controller of Kanayama, Kimura, Miyazaki and Noguchi
//! (ICRA 1990), the classic baseline for a differential-drive robot, on the same reference and
//! robot as the paper's controller:
//!
//! ```text
//! v = v_r cos θ_e + k_x x_e
//! ω = ω_r + v_r (k_y y_e + k_θ sin θ_e)
//! ```
//!
//! with (x_e, y_e, θ_e) the tracking error in the robot's frame (the paper's eq. 3). It knows
//! nothing of the centroid offset d that the paper's controller estimates: the comparison
//! shows what that estimate buys.

use ferroclimb::{
    ControllerPlugin, RunError, RunKind, RunPlan,
    control::{PlatformStep, SlidingSurface},
    core::{
        ControlClock, EstimateStage, FaultCause, Safety, Tick, TickSet,
        ecs::*,
        platform::{PlatformReference, PlatformTelemetry, ReferenceClock, TelemetrySample},
        robot::{DriveGeometry, PoseMeasurement, Side, Wheel, WheelSpeedCommand},
    },
    model::{Twist, platform::tracking_error},
    scene::{
        Scene,
        kind::Problem,
        schema::{Reference, SensorSpec},
        spawn,
    },
};
use serde::{Deserialize, Serialize};

/// The scene entry: `Kanayama(name: "k", reference: ..., kx: 10.0, ky: 64.0, ktheta: 16.0)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Kanayama {
    /// The run's name (its CSV is `<name>.csv`).
    pub name: String,
    /// The reference, written as for the paper's `Platform` controller.
    pub reference: Reference,
    /// k_x, 1/s.
    #[serde(default = "default_kx")]
    pub kx: f64,
    /// k_y, 1/m².
    #[serde(default = "default_ky")]
    pub ky: f64,
    /// k_θ, 1/m.
    #[serde(default = "default_ktheta")]
    pub ktheta: f64,
}

fn default_kx() -> f64 {
    10.0
}

fn default_ky() -> f64 {
    64.0
}

fn default_ktheta() -> f64 {
    16.0
}

/// The controller's gains, on its entity.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct KanayamaGains {
    /// k_x.
    pub kx: f64,
    /// k_y.
    pub ky: f64,
    /// k_θ.
    pub ktheta: f64,
}

/// The (v, ω) this controller asks for.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
struct KanayamaCommand(Twist);

impl ControllerPlugin for Kanayama {
    fn name(&self) -> &str {
        &self.name
    }

    fn controls(&self) -> RunKind {
        RunKind::Platform
    }

    fn check(&self, scene: &Scene) -> Result<(), Problem> {
        for (key, value) in [("kx", self.kx), ("ky", self.ky), ("ktheta", self.ktheta)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Problem::at(
                    &["controllers", key],
                    format!("controller `{}`: {key} = {value}; expected a positive gain", self.name),
                ));
            }
        }
        let pose_sensor = scene.robot.sensors.iter().any(|s| matches!(s, SensorSpec::Pose { .. }));
        if !pose_sensor && scene.sensors.is_empty() {
            return Err(Problem::at(
                &["robot", "sensors"],
                format!(
                    "controller `{}` needs a pose; expected a Pose sensor in robot.sensors or a sensor plugin that estimates it",
                    self.name
                ),
            ));
        }
        Ok(())
    }

    fn build(&self, app: &mut App, _scene: &Scene, _run: &RunPlan) -> Result<(), RunError> {
        app.init_resource::<ReferenceClock>().add_systems(
            Tick,
            (
                check_pose.in_set(EstimateStage::Checks),
                track.in_set(TickSet::Control),
                command_wheels.in_set(TickSet::Actuate),
            ),
        );
        app.world_mut().spawn((
            KanayamaGains {
                kx: self.kx,
                ky: self.ky,
                ktheta: self.ktheta,
            },
            PlatformReference(spawn::reference(&self.reference)),
            KanayamaCommand::default(),
            // The recorder, the link's telemetry and the console read this.
            PlatformTelemetry::default(),
        ));
        Ok(())
    }
}

/// A pose that is not finite latches a fault before the controller reads it.
fn check_pose(poses: Query<&PoseMeasurement>, clock: Res<ControlClock>, safety: Res<Safety>) {
    for pose in &poses {
        for (i, &value) in pose.0.iter().enumerate() {
            if !value.is_finite() {
                let sensor = ["pose x", "pose y", "pose θ"][i];
                safety.report(FaultCause::NonFiniteSensor { sensor, value }, &clock);
            }
        }
    }
}

/// The Kanayama law; while a fault holds the robot it commands nothing and its path waits.
fn track(
    mut controllers: Query<(
        &KanayamaGains,
        &PlatformReference,
        &mut KanayamaCommand,
        &mut PlatformTelemetry,
    )>,
    poses: Query<&PoseMeasurement>,
    clock: Res<ControlClock>,
    mut path: ResMut<ReferenceClock>,
    safety: Res<Safety>,
) {
    let Ok(pose) = poses.single() else { return };
    let t = path.advance(clock.tick, clock.dt(), safety.is_faulted());
    for (k, reference, mut cmd, mut telemetry) in &mut controllers {
        if safety.is_faulted() {
            cmd.0 = Twist::default();
            telemetry.0 = None;
            continue;
        }
        let r = reference.0.at(t);
        let e = tracking_error(&pose.0, &r.pose);
        let twist = law(k, e.x, e.y, e.z, r.twist);
        cmd.0 = twist;
        telemetry.0 = Some(TelemetrySample {
            step: PlatformStep {
                error: e,
                // Kanayama's law has no sliding surface and no estimate of d.
                surface: SlidingSurface::default(),
                twist,
                d_hat_rate: 0.0,
                d_hat: 0.0,
                d_hat_at_bound: false,
            },
            d_hat_used: 0.0,
            reference: r,
        });
    }
}

/// v = v_r cos θ_e + k_x x_e, ω = ω_r + v_r (k_y y_e + k_θ sin θ_e).
pub fn law(k: &KanayamaGains, x_e: f64, y_e: f64, theta_e: f64, reference: Twist) -> Twist {
    Twist::new(
        reference.v * theta_e.cos() + k.kx * x_e,
        reference.omega + reference.v * (k.ky * y_e + k.ktheta * theta_e.sin()),
    )
}

/// Every driven wheel on a side gets that side's speed from (v, ω).
fn command_wheels(
    commands: Query<&KanayamaCommand>,
    geometry: Query<&DriveGeometry>,
    mut wheels: Query<(&Wheel, &mut WheelSpeedCommand)>,
) {
    let (Ok(cmd), Ok(geometry)) = (commands.single(), geometry.single()) else {
        return;
    };
    let (left, right) = geometry.0.wheel_speeds(cmd.0);
    for (wheel, mut speed) in &mut wheels {
        speed.0 = match wheel.side {
            Side::Left => left,
            Side::Right => right,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const K: KanayamaGains = KanayamaGains {
        kx: 10.0,
        ky: 64.0,
        ktheta: 16.0,
    };

    #[test]
    fn on_the_reference_it_commands_the_reference() {
        let r = Twist::new(1.5, 1.0);
        assert_eq!(law(&K, 0.0, 0.0, 0.0, r), r);
    }

    #[test]
    fn it_drives_toward_an_error_ahead_and_turns_toward_one_to_the_left() {
        let r = Twist::new(1.0, 0.0);
        let ahead = law(&K, 0.1, 0.0, 0.0, r);
        assert!(ahead.v > r.v && ahead.omega == 0.0);
        let left = law(&K, 0.0, 0.1, 0.0, r);
        assert!(left.omega > 0.0);
    }
}
