//! `ferroclimb urdf SCENE`: the scene's robot as URDF, for Foxglove's and RViz's robot views
//! and for other tools.
//!
//! Frames (the names a frame tree of the robot uses): `chassis` (the geometric centre, x
//! forward, y left, z out of the steel; the URDF's root); per pair `leg_<pair>` (a prismatic
//! joint along +z: the leg's extension lifts the pair, 0 with the wheels on the steel),
//! `wheel_<pair>_left|right` (continuous about y) and `magnet_<pair>` (fixed, at its rest gap
//! above the steel; it moves with the leg); `arm_base` (the scene's mount), `arm_link1..n`
//! (revolute: rotary joints about z, pitch joints about y, each at the end of the link before),
//! `torch` (the tip, its z the torch axis). Masses are the rapier plant's: the legs and wheels
//! of `ferroclimb_sim_rapier::physics`, each arm link's mass at its far end (eq. 10's point
//! masses, as a 2 cm sphere), and the chassis the rest of the body's mass and the payload, at
//! the centroid d ahead of the centre; the sum is the scene's `mass + payload / |g|`.

use std::fmt::Write;

use ferroclimb::scene::{
    path::ScenePath,
    schema::{self, JointKindName, Part},
};
use ferroclimb_sim_rapier::{
    physics::{LEG_MASS, WHEEL_HALF_WIDTH, WHEEL_MASS},
    spec::PhysicsSettings,
};

/// An `f32` constant as the decimal it was written as (0.02, not 0.0199999995529651).
fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

fn inline<T>(p: &Part<T>) -> Option<&T> {
    match p {
        Part::Inline(t) => Some(t),
        Part::Include { .. } => None,
    }
}

fn pair_name(p: &schema::PairName) -> &'static str {
    match p {
        schema::PairName::Front => "front",
        schema::PairName::Middle => "middle",
        schema::PairName::Rear => "rear",
    }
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

/// The robot of `scene` as URDF.
pub(crate) fn urdf(scene: &schema::Scene) -> String {
    let r = &scene.robot;
    let body = &r.body;
    let (l, w, h) = (body.size.0.get(), body.size.1.get(), body.size.2.get());
    let g = {
        let (x, y, z) = (
            scene.world.gravity.0.get(),
            scene.world.gravity.1.get(),
            scene.world.gravity.2.get(),
        );
        (x * x + y * y + z * z).sqrt().max(1e-9)
    };
    let pairs: Vec<&schema::WheelPairSpec> = r.wheel_pairs.iter().filter_map(inline).collect();
    let legs: Vec<&schema::LiftLegSpec> = r.lift_legs.iter().filter_map(inline).collect();
    let joints = &r.arm.joints;
    let (leg_mass, wheel_mass, half_width) = (decimal(LEG_MASS), decimal(WHEEL_MASS), decimal(WHEEL_HALF_WIDTH));
    let arm_mass: f64 = joints.iter().map(|j| j.link_mass.get()).sum();
    let total = body.mass.get() + body.payload.get() / g;
    let chassis_mass = total - pairs.len() as f64 * (leg_mass + 2.0 * wheel_mass) - arm_mass;
    let settings = PhysicsSettings::default();
    // With the legs down the chassis's centre stands belly + h/2 above the steel.
    let centre_z = body.belly.get() + h / 2.0;

    let mut out = format!(
        "<?xml version=\"1.0\"?>\n<!-- `ferroclimb urdf` of scene `{}` -->\n<robot name=\"{}\">\n",
        scene.name, scene.name
    );
    out += "  <link name=\"chassis\">\n";
    let m = chassis_mass.max(1e-6);
    inertial(
        &mut out,
        [body.centroid_offset.get(), 0.0, 0.0],
        m,
        [
            m / 12.0 * (w * w + h * h),
            m / 12.0 * (l * l + h * h),
            m / 12.0 * (l * l + w * w),
        ],
    );
    shape(
        &mut out,
        [0.0; 3],
        [0.0; 3],
        &format!("<box size=\"{l:?} {w:?} {h:?}\"/>"),
    );
    out += "  </link>\n";

    for p in &pairs {
        let name = pair_name(&p.pair);
        let radius = p.radius.get();
        let stroke = legs
            .iter()
            .find(|leg| leg.pair == p.pair)
            .map_or((0.0, 0.0), |leg| (leg.stroke.get(), leg.speed.get()));
        let leg = format!("leg_{name}");
        let kind = if stroke.0 > 0.0 { "prismatic" } else { "fixed" };
        let limit = if stroke.0 > 0.0 {
            format!(
                "    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"0\" upper=\"{:?}\" effort=\"{:?}\" velocity=\"{:?}\"/>\n",
                stroke.0, settings.leg_motor[2], stroke.1
            )
        } else {
            String::new()
        };
        joint(
            &mut out,
            &leg,
            kind,
            ("chassis", &leg),
            [p.axle_x.get(), 0.0, radius - centre_z],
            [0.0; 3],
            &limit,
        );
        let _ = writeln!(out, "  <link name=\"{leg}\">");
        inertial(&mut out, [0.0; 3], leg_mass, [0.05; 3]);
        out += "  </link>\n";
        for (side, y) in [("left", p.track.get() / 2.0), ("right", -p.track.get() / 2.0)] {
            let wheel = format!("wheel_{name}_{side}");
            joint(
                &mut out,
                &wheel,
                "continuous",
                (&leg, &wheel),
                [0.0, y, 0.0],
                [0.0; 3],
                &format!(
                    "    <axis xyz=\"0 1 0\"/>\n    <limit effort=\"{:?}\" velocity=\"100.0\"/>\n",
                    settings.wheel_torque
                ),
            );
            let _ = writeln!(out, "  <link name=\"{wheel}\">");
            let width = 2.0 * half_width;
            let across = wheel_mass * (3.0 * radius * radius + width * width) / 12.0;
            inertial(
                &mut out,
                [0.0; 3],
                wheel_mass,
                [across, wheel_mass * radius * radius / 2.0, across],
            );
            // A URDF cylinder's axis is its z: turned onto the axle's y.
            shape(
                &mut out,
                [0.0; 3],
                [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
                &format!("<cylinder radius=\"{radius:?}\" length=\"{width:?}\"/>"),
            );
            out += "  </link>\n";
        }
        let magnet = format!("magnet_{name}");
        joint(
            &mut out,
            &magnet,
            "fixed",
            (&leg, &magnet),
            [0.0, 0.0, p.magnet.rest_gap.get() - radius],
            [0.0; 3],
            "",
        );
        let _ = writeln!(out, "  <link name=\"{magnet}\"/>");
    }

    if !joints.is_empty() {
        let mount = ferroclimb::scene::spawn::arm_mount(scene);
        joint(
            &mut out,
            "arm_mount",
            "fixed",
            ("chassis", "arm_base"),
            mount.position,
            [0.0, 0.0, mount.yaw],
            "",
        );
        out += "  <link name=\"arm_base\"/>\n";
        let mut parent = "arm_base".to_string();
        let mut at = 0.0;
        // The effort limit: the first arm controller's torque limit, else its default.
        let text = ferroclimb::scene::expand(scene);
        let torque = (0..scene.controllers.len())
            .find_map(|i| {
                let p = ScenePath::parse(&format!("controllers[{i}].torque_limit")).ok()?;
                ferroclimb::scene::path::numbers(&text, &p).ok()?.first().copied()
            })
            .unwrap_or(1000.0);
        for (i, j) in joints.iter().enumerate() {
            let link = format!("arm_link{}", i + 1);
            let axis = match j.kind {
                JointKindName::Rotary => "0 0 1",
                JointKindName::Pitch => "0 1 0",
            };
            joint(
                &mut out,
                &format!("arm_joint{}", i + 1),
                "revolute",
                (&parent, &link),
                [0.0, 0.0, at],
                [0.0; 3],
                &format!(
                    "    <axis xyz=\"{axis}\"/>\n    <limit lower=\"{:?}\" upper=\"{:?}\" effort=\"{torque:?}\" velocity=\"10.0\"/>\n",
                    j.limits.0.get(),
                    j.limits.1.get()
                ),
            );
            let (len, mass) = (j.link_length.get(), j.link_mass.get());
            let _ = writeln!(out, "  <link name=\"{link}\">");
            let sphere = 0.4 * mass * 0.02 * 0.02;
            inertial(&mut out, [0.0, 0.0, len], mass.max(1e-6), [sphere.max(1e-9); 3]);
            if len > 0.0 {
                shape(
                    &mut out,
                    [0.0, 0.0, len / 2.0],
                    [0.0; 3],
                    &format!("<cylinder radius=\"0.02\" length=\"{len:?}\"/>"),
                );
            }
            out += "  </link>\n";
            parent = link;
            at = len;
        }
        joint(
            &mut out,
            "torch_tip",
            "fixed",
            (&parent, "torch"),
            [0.0, 0.0, at],
            [0.0; 3],
            "",
        );
        out += "  <link name=\"torch\"/>\n";
    }
    out += "</robot>\n";
    out
}

/// `ferroclimb urdf SCENE`: prints the robot as URDF.
pub(crate) fn run(path: &std::path::Path) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    crate::print_out(&urdf(&loaded.scene))
}
