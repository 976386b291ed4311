//! The emulator's inputs from a scene's hardware backend: the drive set, the robot it moves,
//! the address and the framing.

use std::net::SocketAddr;

use ferroclimb_model::DiffDrive;
use ferroclimb_scene::{
    Scene,
    schema::{
        Part, SensorSpec,
        hardware::{DriveSet, Hardware, ModbusLink},
    },
    spawn,
};

use crate::{EmulatedRobot, Framing};

/// What `ferroclimb emulate drives` serves for a scene: its drive set, the robot, the
/// scene's address and framing. An error if the scene has no hardware backend or uses a
/// serial port (the emulator serves TCP).
pub fn from_scene(scene: &Scene) -> Result<(DriveSet, EmulatedRobot, SocketAddr, Framing), String> {
    let Some(hw) = scene.backend.get::<Hardware>() else {
        return Err(format!(
            "the scene's backend is {}(...), not Hardware(...); nothing to emulate",
            scene.backend.kind_name()
        ));
    };
    let drives = hw.drives().ok_or("the drive set was not resolved")?.clone();
    let (address, framing) = match &hw.link {
        ModbusLink::Tcp { address, .. } => (address, Framing::Tcp),
        ModbusLink::RtuOverTcp { address } => (address, Framing::RtuOverTcp),
        ModbusLink::Rtu { device, .. } => {
            return Err(format!(
                "the scene's link is the serial port {device}; the emulator serves Modbus TCP and RTU over TCP (use link: RtuOverTcp(...) to emulate RTU framing)"
            ));
        }
    };
    let address: SocketAddr = address.parse().map_err(|e| format!("link address `{address}`: {e}"))?;
    let robot = &scene.robot;
    let driven = robot.wheel_pairs.iter().find_map(|p| match p {
        Part::Inline(w) if w.driven => Some(w),
        _ => None,
    });
    let driven = driven.ok_or("the robot has no driven wheel pair")?;
    let legs = drives
        .legs
        .iter()
        .map(|l| {
            robot
                .lift_legs
                .iter()
                .find_map(|p| match p {
                    Part::Inline(leg) if leg.pair == l.pair => Some((leg.stroke.get(), leg.speed.get())),
                    _ => None,
                })
                .unwrap_or((0.0, 0.0))
        })
        .collect();
    let pose_noise_std = robot
        .sensors
        .iter()
        .find_map(|s| match s {
            SensorSpec::Pose { noise_std, .. } => Some(noise_std.get()),
            _ => None,
        })
        .unwrap_or(0.0);
    let emulated = EmulatedRobot {
        drive: DiffDrive {
            wheel_radius: driven.radius.get(),
            half_track: driven.track.get() / 2.0,
        },
        d: robot.body.centroid_offset.get(),
        start: spawn::pose(&robot.initial_pose),
        legs,
        pose_noise_std,
        seed: scene.run.seed,
        dt: scene.run.dt.get(),
    };
    Ok((drives, emulated, address, framing))
}
