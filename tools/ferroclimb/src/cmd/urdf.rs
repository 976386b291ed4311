//! `ferroclimb urdf SCENE`: the scene's robot as URDF, for Foxglove's and RViz's robot views
//! and for other tools.
//!
//! Frames: those of `ferroclimb_frames::robot` (`chassis` the root; `leg_<pair>`,
//! `wheel_<pair>_left|right`, `magnet_<pair>`; `arm_base`, `arm_link1..n`, `torch`), the names
//! the log's Foxglove frame tree uses. Masses are the rapier plant's: the legs and wheels of
//! `ferroclimb_sim_rapier::physics`, each arm link's mass at its far end (eq. 10's point
//! masses, as a 2 cm sphere), and the chassis the rest of the body's mass and the payload, at
//! the centroid d ahead of the centre; the sum is the scene's `mass + payload / |g|`.

use std::fmt::Write;

use ferroclimb::scene::{path::ScenePath, schema};
use ferroclimb_frames::robot::{JointKind, Link, LinkRole, RobotFrames, Shape};
use ferroclimb_sim_rapier::{
    physics::{LEG_MASS, WHEEL_HALF_WIDTH, WHEEL_MASS},
    spec::PhysicsSettings,
};

/// An `f32` constant as the decimal it was written as (0.02, not 0.0199999995529651).
fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

/// `<inertial>` of a mass at `xyz` with a diagonal inertia.
fn inertial(out: &mut String, xyz: [f64; 3], mass: f64, diag: [f64; 3]) {
    let _ = write!(
        out,
        "    <inertial>\n      <origin xyz=\"{:?} {:?} {:?}\" rpy=\"0 0 0\"/>\n      <mass value=\"{mass:?}\"/>\n      \
         <inertia ixx=\"{:?}\" ixy=\"0\" ixz=\"0\" iyy=\"{:?}\" iyz=\"0\" izz=\"{:?}\"/>\n    </inertial>\n",
        xyz[0], xyz[1], xyz[2], diag[0], diag[1], diag[2]
    );
}

/// `<visual>` and `<collision>` of one shape at `xyz`, `rpy`.
fn shape(out: &mut String, xyz: [f64; 3], rpy: [f64; 3], geometry: &str) {
    for tag in ["visual", "collision"] {
        let _ = write!(
            out,
            "    <{tag}>\n      <origin xyz=\"{:?} {:?} {:?}\" rpy=\"{:?} {:?} {:?}\"/>\n      <geometry>{geometry}</geometry>\n    </{tag}>\n",
            xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
        );
    }
}

fn joint(
    out: &mut String,
    name: &str,
    kind: &str,
    (parent, child): (&str, &str),
    xyz: [f64; 3],
    rpy: [f64; 3],
    extra: &str,
) {
    let _ = write!(
        out,
        "  <joint name=\"{name}\" type=\"{kind}\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    \
         <origin xyz=\"{:?} {:?} {:?}\" rpy=\"{:?} {:?} {:?}\"/>\n{extra}  </joint>\n",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    );
}

/// The robot of `scene` as URDF: the frame tree of [`RobotFrames`], with the rapier plant's
/// masses and the drives' limits.
pub(crate) fn urdf(scene: &schema::Scene) -> String {
    let body = &scene.robot.body;
    let (l, w, h) = (body.size.0.get(), body.size.1.get(), body.size.2.get());
    let g = {
        let (x, y, z) = (
            scene.world.gravity.0.get(),
            scene.world.gravity.1.get(),
            scene.world.gravity.2.get(),
        );
        (x * x + y * y + z * z).sqrt().max(1e-9)
    };
    let (leg_mass, wheel_mass, half_width) = (decimal(LEG_MASS), decimal(WHEEL_MASS), decimal(WHEEL_HALF_WIDTH));
    let frames = RobotFrames::of(scene, 2.0 * half_width);
    let pairs = frames.links.iter().filter(|l| l.role == LinkRole::Leg).count();
    let arm_mass: f64 = scene.robot.arm.joints.iter().map(|j| j.link_mass.get()).sum();
    let total = body.mass.get() + body.payload.get() / g;
    let chassis_mass = total - pairs as f64 * (leg_mass + 2.0 * wheel_mass) - arm_mass;
    let settings = PhysicsSettings::default();
    // The arm's effort limit: the first arm controller's torque limit, else its default.
    let text = ferroclimb::scene::expand(scene);
    let torque = (0..scene.controllers.len())
        .find_map(|i| {
            let p = ScenePath::parse(&format!("controllers[{i}].torque_limit")).ok()?;
            ferroclimb::scene::path::numbers(&text, &p).ok()?.first().copied()
        })
        .unwrap_or(1000.0);

    let mut out = format!(
        "<?xml version=\"1.0\"?>\n<!-- `ferroclimb urdf` of scene `{}` -->\n<robot name=\"{}\">\n",
        scene.name, scene.name
    );
    let link = |out: &mut String, link: &Link| {
        let (mass, at, diag) = match link.role {
            LinkRole::Chassis => {
                let m = chassis_mass.max(1e-6);
                let diag = [
                    m / 12.0 * (w * w + h * h),
                    m / 12.0 * (l * l + h * h),
                    m / 12.0 * (l * l + w * w),
                ];
                (m, [body.centroid_offset.get(), 0.0, 0.0], diag)
            }
            LinkRole::Leg => (leg_mass, [0.0; 3], [0.05; 3]),
            LinkRole::Wheel { radius, width } => {
                let across = wheel_mass * (3.0 * radius * radius + width * width) / 12.0;
                (
                    wheel_mass,
                    [0.0; 3],
                    [across, wheel_mass * radius * radius / 2.0, across],
                )
            }
            LinkRole::ArmLink { length, mass, .. } => {
                // Eq. 10's point mass at the link's far end, as a 2 cm sphere.
                let sphere = 0.4 * mass * 0.02 * 0.02;
                (mass.max(1e-6), [0.0, 0.0, length], [sphere.max(1e-9); 3])
            }
            LinkRole::Magnet | LinkRole::ArmBase | LinkRole::Torch | LinkRole::Camera => {
                let _ = writeln!(out, "  <link name=\"{}\"/>", link.name);
                return;
            }
        };
        let _ = writeln!(out, "  <link name=\"{}\">", link.name);
        inertial(out, at, mass, diag);
        if let Some(v) = link.visual {
            let geometry = match v.shape {
                Shape::Box([x, y, z]) => format!("<box size=\"{x:?} {y:?} {z:?}\"/>"),
                Shape::Cylinder { radius, length } => {
                    format!("<cylinder radius=\"{radius:?}\" length=\"{length:?}\"/>")
                }
            };
            shape(out, v.xyz, v.rpy, &geometry);
        }
        *out += "  </link>\n";
    };
    link(&mut out, &frames.links[0]);
    for (j, child) in frames.joints.iter().zip(&frames.links[1..]) {
        let axis = format!("    <axis xyz=\"{} {} {}\"/>\n", j.axis[0], j.axis[1], j.axis[2]);
        let (kind, extra) = match (j.kind, child.role) {
            (JointKind::Fixed, _) => ("fixed", String::new()),
            (JointKind::Prismatic { limits, velocity }, _) => (
                "prismatic",
                format!(
                    "{axis}    <limit lower=\"{:?}\" upper=\"{:?}\" effort=\"{:?}\" velocity=\"{velocity:?}\"/>\n",
                    limits.0, limits.1, settings.leg_motor[2]
                ),
            ),
            (JointKind::Continuous, _) => (
                "continuous",
                format!(
                    "{axis}    <limit effort=\"{:?}\" velocity=\"100.0\"/>\n",
                    settings.wheel_torque
                ),
            ),
            (JointKind::Revolute { limits }, _) => (
                "revolute",
                format!(
                    "{axis}    <limit lower=\"{:?}\" upper=\"{:?}\" effort=\"{torque:?}\" velocity=\"10.0\"/>\n",
                    limits.0, limits.1
                ),
            ),
        };
        joint(&mut out, &j.name, kind, (&j.parent, &j.child), j.xyz, j.rpy, &extra);
        link(&mut out, child);
    }
    out += "</robot>\n";
    out
}

/// `ferroclimb urdf SCENE`: prints the robot as URDF.
pub(crate) fn run(path: &std::path::Path) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    crate::print_out(&urdf(&loaded.scene))
}
