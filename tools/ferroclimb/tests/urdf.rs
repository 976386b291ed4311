//! `ferroclimb urdf`: read back by a URDF library (urdf-rs), it is the scene's robot — a
//! connected tree with the scene's limits and masses — and its arm chain's forward kinematics
//! is `ArmGeometry`'s.

mod common;

use std::collections::BTreeSet;

use common::ferroclimb;
use ferroclimb::model::{arm5::Joints5, noise::NoiseSource};
use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

fn urdf_of(scene: &str) -> (urdf_rs::Robot, ferroclimb::scene::LoadedScene) {
    let o = ferroclimb(&["urdf", scene]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let robot = urdf_rs::read_from_string(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    (robot, ferroclimb::load(common::root().join(scene)).unwrap())
}

fn joint<'a>(robot: &'a urdf_rs::Robot, name: &str) -> &'a urdf_rs::Joint {
    robot
        .joints
        .iter()
        .find(|j| j.name == name)
        .unwrap_or_else(|| panic!("no joint `{name}`"))
}

fn origin(j: &urdf_rs::Joint) -> Isometry3<f64> {
    let (xyz, rpy) = (j.origin.xyz.0, j.origin.rpy.0);
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

#[test]
fn the_urdf_is_the_scenes_robot_as_a_connected_tree() {
    for scene in ["scenes/weld_wall.ron", "scenes/paper_platform.ron"] {
        let (robot, loaded) = urdf_of(scene);
        let s = &loaded.scene;
        let names: BTreeSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        for pair in ["front", "middle", "rear"] {
            for n in [
                format!("leg_{pair}"),
                format!("magnet_{pair}"),
                format!("wheel_{pair}_left"),
                format!("wheel_{pair}_right"),
            ] {
                assert!(names.contains(n.as_str()), "{scene}: {n}");
            }
            let leg = joint(&robot, &format!("leg_{pair}"));
            assert_eq!(leg.joint_type, urdf_rs::JointType::Prismatic);
            assert_eq!(leg.axis.xyz.0, [0.0, 0.0, 1.0]);
            assert_eq!((leg.limit.lower, leg.limit.upper), (0.0, 0.1), "{scene}: the stroke");
            let wheel = joint(&robot, &format!("wheel_{pair}_left"));
            assert_eq!(wheel.joint_type, urdf_rs::JointType::Continuous);
        }
        for n in ["chassis", "arm_base", "arm_link1", "arm_link5", "torch"] {
            assert!(names.contains(n), "{scene}: {n}");
        }
        // A tree: every link but the root is the child of one joint, whose parent exists.
        let children: Vec<&str> = robot.joints.iter().map(|j| j.child.link.as_str()).collect();
        assert_eq!(children.len(), robot.links.len() - 1, "{scene}");
        assert_eq!(children.iter().collect::<BTreeSet<_>>().len(), children.len());
        for j in &robot.joints {
            assert!(names.contains(j.parent.link.as_str()) && names.contains(j.child.link.as_str()));
        }
        assert!(!children.contains(&"chassis"));
        // The arm's limits are the scene's.
        for (i, spec) in s.robot.arm.joints.iter().enumerate() {
            let j = joint(&robot, &format!("arm_joint{}", i + 1));
            assert_eq!(j.joint_type, urdf_rs::JointType::Revolute);
            assert_eq!(
                (j.limit.lower, j.limit.upper),
                (spec.limits.0.get(), spec.limits.1.get())
            );
        }
        // The masses add up to the scene's body and payload.
        let total: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
        let g = s.world.gravity;
        let g = (g.0.get().powi(2) + g.1.get().powi(2) + g.2.get().powi(2)).sqrt();
        let want = s.robot.body.mass.get() + s.robot.body.payload.get() / g;
        assert!((total - want).abs() < 1e-9, "{scene}: {total} kg, the scene {want} kg");
        // The arm stands on the scene's mount.
        let mount = ferroclimb::scene::spawn::arm_mount(s);
        let m = joint(&robot, "arm_mount");
        assert_eq!(m.origin.xyz.0, mount.position);
        assert_eq!(m.origin.rpy.0, [0.0, 0.0, mount.yaw]);
    }
}

#[test]
fn the_urdf_arm_chain_is_arm_geometrys_forward_kinematics() {
    let (robot, loaded) = urdf_of("scenes/weld_wall.ron");
    let geometry = ferroclimb::scene::spawn::arm_geometry(&loaded.scene).unwrap();
    let mut rng = NoiseSource::new(7, 0);
    for _ in 0..200 {
        let q = Joints5::from_fn(|i, _| {
            let (lo, hi) = geometry.limits[i];
            rng.uniform(lo, hi)
        });
        let mut pose = Isometry3::identity();
        for i in 0..5 {
            let j = joint(&robot, &format!("arm_joint{}", i + 1));
            let a = j.axis.xyz.0;
            let axis = Unit::new_normalize(Vector3::new(a[0], a[1], a[2]));
            pose = pose * origin(j) * UnitQuaternion::from_axis_angle(&axis, q[i]);
        }
        pose *= origin(joint(&robot, "torch_tip"));
        let tip = geometry.tip(&q);
        assert!((pose.translation.vector - tip).norm() < 1e-12, "{q:?}: {pose} vs {tip}");
        let r = geometry.torch_rotation(&q);
        let diff = pose.rotation.to_rotation_matrix().matrix() - r.matrix();
        assert!(diff.norm() < 1e-12, "{q:?}");
    }
}

/// A weld scene's URDF carries the seam camera: a `camera` frame fixed to the torch, whose
/// optical axis meets the laser's ray at the optics' nominal range, with the image's rows
/// along the laser line (the torch's y). A scene without a camera has no such frame.
#[test]
fn the_weld_robots_urdf_has_the_seam_camera_looking_at_the_laser_line() {
    let (robot, loaded) = urdf_of("scenes/weld_wall.ron");
    let s = &loaded.scene;
    let camera = s
        .robot
        .sensors
        .iter()
        .find_map(|c| ferroclimb::scene::spawn::seam_camera(c, s.run.dt.get()))
        .expect("the weld robot has a seam camera");
    let j = joint(&robot, "torch_camera");
    assert_eq!(j.joint_type, urdf_rs::JointType::Fixed);
    assert_eq!((j.parent.link.as_str(), j.child.link.as_str()), ("torch", "camera"));
    let pose = origin(j);
    let (b, r) = (camera.optics.baseline, camera.optics.nominal_range);
    // The laser sits `rise` up the torch's axis (its −z) and `lead` ahead; its ray runs down
    // the axis, so at the nominal range it is here, in the torch's frame.
    let lit = Vector3::new(camera.lead, 0.0, r - camera.rise);
    let along_axis = pose * nalgebra::Point3::new(0.0, 0.0, b.hypot(r));
    assert!((along_axis.coords - lit).norm() < 1e-9, "{along_axis} against {lit}");
    let rows = pose.rotation * Vector3::x();
    assert!((rows - Vector3::y()).norm() < 1e-9, "the image's x is {rows}");
    // Looking at the plate: the axis has a part down the torch's axis.
    assert!((pose.rotation * Vector3::z()).z > 0.0);

    let (plain, _) = urdf_of("scenes/paper_platform.ron");
    assert!(plain.links.iter().all(|l| l.name != "camera"));
}
