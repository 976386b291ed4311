//! The robot's frame tree from a scene: links, the joints between them, and each link's shape.
//! One description for every 3-D view of the robot, so the URDF (`ferroclimb urdf`) and the
//! transforms a log streams name the same frames at the same places.
//!
//! Frames: `chassis` (the geometric centre, x forward, y left, z out of the steel; the root);
//! per pair `leg_<pair>` (prismatic along +z: the leg's extension lifts the pair, 0 with the
//! wheels on the steel), `wheel_<pair>_left|right` (continuous about y) and `magnet_<pair>`
//! (fixed at its rest gap above the steel, moving with its leg); `arm_base` (the scene's mount),
//! `arm_link1..n` (rotary joints about z, pitch joints about y, each at the end of the link
//! before), `torch` (the tip, its z the torch axis) and, with a seam camera, `camera` (its
//! optical frame, fixed to the torch: z along the optical axis, x along the image's rows, y
//! down its columns, as camera images are drawn).

use ferroclimb_scene::schema::{self, JointKindName, Part};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// What moves a joint: nothing, or one value of the robot's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Motion {
    /// A fixed joint.
    Fixed,
    /// A lift leg's extension, m: `RobotState::lift_leg_extension[slot]`.
    Leg(usize),
    /// A wheel's angle, rad, integrated from `RobotState::wheel_speed[slot]`.
    Wheel(usize),
    /// An arm joint's angle, rad: `RobotState::joint_q[i]`.
    ArmJoint(usize),
}

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// Does not move.
    Fixed,
    /// Slides along its axis between the limits, m.
    Prismatic {
        /// Lower and upper limit, m.
        limits: (f64, f64),
        /// Speed limit, m/s.
        velocity: f64,
    },
    /// Turns about its axis between the limits, rad.
    Revolute {
        /// Lower and upper limit, rad.
        limits: (f64, f64),
    },
    /// Turns about its axis without limit.
    Continuous,
}

/// What a link is, for the tools that give it a mass (the URDF) or a colour (the 3-D view).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkRole {
    /// The chassis.
    Chassis,
    /// A lift leg (the carriage of a wheel pair).
    Leg,
    /// A wheel of this radius, m, and width, m.
    Wheel {
        /// Radius, m.
        radius: f64,
        /// Width, m.
        width: f64,
    },
    /// A magnet (no body of its own).
    Magnet,
    /// The arm's base (no body).
    ArmBase,
    /// Arm link i (0-based) of this length, m, and point mass at its far end, kg.
    ArmLink {
        /// Its index, 0-based.
        index: usize,
        /// Length, m.
        length: f64,
        /// Mass at the far end, kg.
        mass: f64,
    },
    /// The torch's tip (no body).
    Torch,
    /// The seam camera's optical frame (z along its axis, x along the image's rows, y down
    /// them), with a small box for its body.
    Camera,
}

/// A link's shape, in the link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box of these sizes along x, y, z, m.
    Box([f64; 3]),
    /// A cylinder along its z (after `rpy`), m.
    Cylinder {
        /// Radius, m.
        radius: f64,
        /// Length, m.
        length: f64,
    },
}

/// A shape placed in its link's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Visual {
    /// Where its centre is, m.
    pub xyz: [f64; 3],
    /// Its roll, pitch, yaw, rad (URDF's fixed-axis x, y, z).
    pub rpy: [f64; 3],
    /// The shape.
    pub shape: Shape,
}

/// A link of the tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    /// Its frame's name.
    pub name: String,
    /// What it is.
    pub role: LinkRole,
    /// Its shape, if it has a body.
    pub visual: Option<Visual>,
}

/// A joint: where its child's frame stands in its parent's, and how it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Its name.
    pub name: String,
    /// The parent link.
    pub parent: String,
    /// The child link.
    pub child: String,
    /// The child's origin in the parent at a joint value of 0, m.
    pub xyz: [f64; 3],
    /// The child's orientation at 0: roll, pitch, yaw, rad.
    pub rpy: [f64; 3],
    /// The axis it moves about or along, in the child's frame at 0.
    pub axis: [f64; 3],
    /// How it moves.
    pub kind: JointKind,
    /// What moves it.
    pub motion: Motion,
}

impl Joint {
    /// The child's frame in the parent's at joint value `q` (m or rad).
    pub fn transform(&self, q: f64) -> Isometry3<f64> {
        let [x, y, z] = self.xyz;
        let origin = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        );
        let axis = Vector3::from(self.axis);
        let motion = match self.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Prismatic { .. } => Isometry3::translation(axis.x * q, axis.y * q, axis.z * q),
            JointKind::Revolute { .. } | JointKind::Continuous => match nalgebra::Unit::try_new(axis, 1e-12) {
                Some(a) => Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&a, q)),
                None => Isometry3::identity(),
            },
        };
        origin * motion
    }
}

/// The robot's tree: the root link first, then each joint with its child, parents before
/// children.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotFrames {
    /// Links; `links[0]` is the root, `chassis`; `links[i + 1]` is `joints[i]`'s child.
    pub links: Vec<Link>,
    /// Joints, in the order their children are listed.
    pub joints: Vec<Joint>,
    /// The chassis centre's height above the steel with the legs down, m.
    pub centre_height: f64,
}

fn inline<T>(p: &Part<T>) -> Option<&T> {
    match p {
        Part::Inline(t) => Some(t),
        Part::Include { .. } => None,
    }
}

/// The pair's name in frame names.
pub fn pair_name(p: &schema::PairName) -> &'static str {
    match p {
        schema::PairName::Front => "front",
        schema::PairName::Middle => "middle",
        schema::PairName::Rear => "rear",
    }
}

fn pair_slot(p: &schema::PairName) -> usize {
    match p {
        schema::PairName::Front => 0,
        schema::PairName::Middle => 1,
        schema::PairName::Rear => 2,
    }
}

/// The joint's axis in its frame.
fn arm_axis(kind: &JointKindName) -> [f64; 3] {
    match kind {
        JointKindName::Rotary => [0.0, 0.0, 1.0],
        JointKindName::Pitch => [0.0, 1.0, 0.0],
    }
}

/// The seam camera's optical frame in the torch's (origin, roll-pitch-yaw). The laser sits
/// `lead` ahead along the torch's x and `rise` up its axis (−z); the camera sits `baseline`
/// beside the laser along the torch's x (the sensor frame's −v) and looks back at the sheet,
/// its axis crossing the laser's ray at `nominal_range` (`ferroclimb_vision::Optics`).
pub fn camera_on_torch(camera: &ferroclimb_core::weld::SeamCamera) -> ([f64; 3], [f64; 3]) {
    let (b, r) = (camera.optics.baseline, camera.optics.nominal_range);
    let n = b.hypot(r);
    let (a, b_) = (r / n, b / n);
    // Columns: the image's x (the laser line, the torch's y), its y, the optical axis.
    let m = nalgebra::Matrix3::from_columns(&[
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(-a, 0.0, -b_),
        Vector3::new(-b_, 0.0, a),
    ]);
    let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
    let (roll, pitch, yaw) = q.euler_angles();
    ([camera.lead + b, 0.0, -camera.rise], [roll, pitch, yaw])
}

impl RobotFrames {
    /// The robot of `scene`, with wheels of `wheel_width` (the physics backend's, m).
    pub fn of(scene: &schema::Scene, wheel_width: f64) -> Self {
        let r = &scene.robot;
        let body = &r.body;
        let (l, w, h) = (body.size.0.get(), body.size.1.get(), body.size.2.get());
        // With the legs down the chassis's centre stands belly + h/2 above the steel.
        let centre_z = body.belly.get() + h / 2.0;
        let mut links = vec![Link {
            name: "chassis".into(),
            role: LinkRole::Chassis,
            visual: Some(Visual {
                xyz: [0.0; 3],
                rpy: [0.0; 3],
                shape: Shape::Box([l, w, h]),
            }),
        }];
        let mut joints = Vec::new();
        let mut add = |joint: Joint, link: Link, joints: &mut Vec<Joint>| {
            joints.push(joint);
            links.push(link);
        };
        let legs: Vec<&schema::LiftLegSpec> = r.lift_legs.iter().filter_map(inline).collect();
        for p in r.wheel_pairs.iter().filter_map(inline) {
            let name = pair_name(&p.pair);
            let slot = pair_slot(&p.pair);
            let radius = p.radius.get();
            let (stroke, speed) = legs
                .iter()
                .find(|leg| leg.pair == p.pair)
                .map_or((0.0, 0.0), |leg| (leg.stroke.get(), leg.speed.get()));
            let leg = format!("leg_{name}");
            add(
                Joint {
                    name: leg.clone(),
                    parent: "chassis".into(),
                    child: leg.clone(),
                    xyz: [p.axle_x.get(), 0.0, radius - centre_z],
                    rpy: [0.0; 3],
                    axis: [0.0, 0.0, 1.0],
                    kind: if stroke > 0.0 {
                        JointKind::Prismatic {
                            limits: (0.0, stroke),
                            velocity: speed,
                        }
                    } else {
                        JointKind::Fixed
                    },
                    motion: if stroke > 0.0 { Motion::Leg(slot) } else { Motion::Fixed },
                },
                Link {
                    name: leg.clone(),
                    role: LinkRole::Leg,
                    visual: None,
                },
                &mut joints,
            );
            for (side, y, right) in [("left", p.track.get() / 2.0, 0), ("right", -p.track.get() / 2.0, 1)] {
                let wheel = format!("wheel_{name}_{side}");
                add(
                    Joint {
                        name: wheel.clone(),
                        parent: leg.clone(),
                        child: wheel.clone(),
                        xyz: [0.0, y, 0.0],
                        rpy: [0.0; 3],
                        axis: [0.0, 1.0, 0.0],
                        kind: JointKind::Continuous,
                        motion: Motion::Wheel(2 * slot + right),
                    },
                    Link {
                        name: wheel,
                        role: LinkRole::Wheel {
                            radius,
                            width: wheel_width,
                        },
                        // A cylinder's axis is its z: turned onto the axle's y.
                        visual: Some(Visual {
                            xyz: [0.0; 3],
                            rpy: [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
                            shape: Shape::Cylinder {
                                radius,
                                length: wheel_width,
                            },
                        }),
                    },
                    &mut joints,
                );
            }
            let magnet = format!("magnet_{name}");
            add(
                Joint {
                    name: magnet.clone(),
                    parent: leg.clone(),
                    child: magnet.clone(),
                    xyz: [0.0, 0.0, p.magnet.rest_gap.get() - radius],
                    rpy: [0.0; 3],
                    axis: [0.0, 0.0, 1.0],
                    kind: JointKind::Fixed,
                    motion: Motion::Fixed,
                },
                Link {
                    name: magnet,
                    role: LinkRole::Magnet,
                    visual: None,
                },
                &mut joints,
            );
        }
        let arm = &r.arm.joints;
        if !arm.is_empty() {
            let mount = ferroclimb_scene::spawn::arm_mount(scene);
            add(
                Joint {
                    name: "arm_mount".into(),
                    parent: "chassis".into(),
                    child: "arm_base".into(),
                    xyz: mount.position,
                    rpy: [0.0, 0.0, mount.yaw],
                    axis: [0.0, 0.0, 1.0],
                    kind: JointKind::Fixed,
                    motion: Motion::Fixed,
                },
                Link {
                    name: "arm_base".into(),
                    role: LinkRole::ArmBase,
                    visual: None,
                },
                &mut joints,
            );
            let (mut parent, mut at) = ("arm_base".to_string(), 0.0);
            for (i, j) in arm.iter().enumerate() {
                let link = format!("arm_link{}", i + 1);
                let (length, mass) = (j.link_length.get(), j.link_mass.get());
                add(
                    Joint {
                        name: format!("arm_joint{}", i + 1),
                        parent: parent.clone(),
                        child: link.clone(),
                        xyz: [0.0, 0.0, at],
                        rpy: [0.0; 3],
                        axis: arm_axis(&j.kind),
                        kind: JointKind::Revolute {
                            limits: (j.limits.0.get(), j.limits.1.get()),
                        },
                        motion: Motion::ArmJoint(i),
                    },
                    Link {
                        name: link.clone(),
                        role: LinkRole::ArmLink { index: i, length, mass },
                        visual: (length > 0.0).then_some(Visual {
                            xyz: [0.0, 0.0, length / 2.0],
                            rpy: [0.0; 3],
                            shape: Shape::Cylinder { radius: 0.02, length },
                        }),
                    },
                    &mut joints,
                );
                parent = link;
                at = length;
            }
            add(
                Joint {
                    name: "torch_tip".into(),
                    parent,
                    child: "torch".into(),
                    xyz: [0.0, 0.0, at],
                    rpy: [0.0; 3],
                    axis: [0.0, 0.0, 1.0],
                    kind: JointKind::Fixed,
                    motion: Motion::Fixed,
                },
                Link {
                    name: "torch".into(),
                    role: LinkRole::Torch,
                    visual: None,
                },
                &mut joints,
            );
            if let Some(camera) = r
                .sensors
                .iter()
                .find_map(|s| ferroclimb_scene::spawn::seam_camera(s, scene.run.dt.get()))
            {
                let (xyz, rpy) = camera_on_torch(&camera);
                add(
                    Joint {
                        name: "torch_camera".into(),
                        parent: "torch".into(),
                        child: "camera".into(),
                        xyz,
                        rpy,
                        axis: [0.0, 0.0, 1.0],
                        kind: JointKind::Fixed,
                        motion: Motion::Fixed,
                    },
                    Link {
                        name: "camera".into(),
                        role: LinkRole::Camera,
                        visual: Some(Visual {
                            xyz: [0.0, 0.0, -0.02],
                            rpy: [0.0; 3],
                            shape: Shape::Box([0.03, 0.03, 0.04]),
                        }),
                    },
                    &mut joints,
                );
            }
        }
        Self {
            links,
            joints,
            centre_height: centre_z,
        }
    }

    /// Each joint's transform, parent → child, for these joint values: `wheel_angle` per wheel
    /// slot (FL, FR, ML, MR, RL, RR), the state's leg extensions and arm angles.
    pub fn transforms(
        &self,
        wheel_angle: &[f64; 6],
        leg_extension: &[f64; 3],
        joint_q: &[f64; 5],
    ) -> Vec<(&Joint, Isometry3<f64>)> {
        self.joints
            .iter()
            .map(|j| {
                let q = match j.motion {
                    Motion::Fixed => 0.0,
                    Motion::Leg(i) => leg_extension.get(i).copied().unwrap_or(0.0),
                    Motion::Wheel(i) => wheel_angle.get(i).copied().unwrap_or(0.0),
                    Motion::ArmJoint(i) => joint_q.get(i).copied().unwrap_or(0.0),
                };
                (j, j.transform(q))
            })
            .collect()
    }

    /// The frame `name` in the root's, at these joint values; `None` for a frame not in the tree.
    pub fn in_chassis(
        &self,
        name: &str,
        wheel_angle: &[f64; 6],
        leg_extension: &[f64; 3],
        joint_q: &[f64; 5],
    ) -> Option<Isometry3<f64>> {
        let all = self.transforms(wheel_angle, leg_extension, joint_q);
        let mut at = name;
        let mut pose = Isometry3::identity();
        while at != self.links[0].name {
            let (j, t) = all.iter().find(|(j, _)| j.child == at)?;
            pose = t * pose;
            at = &j.parent;
        }
        Some(pose)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn joint(kind: JointKind, axis: [f64; 3]) -> Joint {
        Joint {
            name: "j".into(),
            parent: "a".into(),
            child: "b".into(),
            xyz: [0.1, 0.2, 0.3],
            rpy: [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            axis,
            kind,
            motion: Motion::Fixed,
        }
    }

    proptest! {
        /// A lit point of the laser's sheet, seen through a pinhole camera at the `camera`
        /// frame, lands on the pixel the renderer draws it at: the frame is where the optics
        /// put the camera.
        #[test]
        fn the_camera_frame_sees_the_sheet_where_the_optics_draw_it(
            u in -0.02..0.02f64,
            w in 0.07..0.13f64,
            baseline in 0.03..0.08f64,
            range in 0.08..0.12f64,
        ) {
            let camera = ferroclimb_core::weld::SeamCamera {
                optics: ferroclimb_vision::Optics { width: 1024, height: 1024, focal_px: 2400.0, baseline, nominal_range: range },
                exposure: ferroclimb_vision::Exposure::default(),
                lead: 0.03,
                rise: 0.097,
                divider: 40,
                latency: 20,
            };
            let (xyz, rpy) = camera_on_torch(&camera);
            let on_torch = Isometry3::from_parts(
                Translation3::new(xyz[0], xyz[1], xyz[2]),
                UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
            );
            // The sheet's point in the torch's frame: from the laser, u along y, w along z.
            let point = nalgebra::Point3::new(camera.lead, u, w - camera.rise);
            let p = on_torch.inverse_transform_point(&point);
            let f = camera.optics.focal_px;
            let pinhole = (512.0 + f * p.x / p.z, 512.0 + f * p.y / p.z);
            let (col, row) = camera.optics.project(u, w).unwrap();
            prop_assert!((pinhole.0 - col).abs() < 1e-6 && (pinhole.1 - row).abs() < 1e-6, "{pinhole:?} vs {:?}", (col, row));
        }

        /// The value moves the child along or about the axis in the child's own frame, after
        /// the origin: a prismatic joint's child keeps its orientation, a revolute one its place.
        #[test]
        fn a_joint_moves_its_child_in_the_childs_frame(q in -2.0..2.0f64) {
            let p = joint(JointKind::Prismatic { limits: (0.0, 1.0), velocity: 1.0 }, [1.0, 0.0, 0.0]).transform(q);
            // x of the child is y of the parent after the quarter turn.
            prop_assert!((p.translation.vector - Vector3::new(0.1, 0.2 + q, 0.3)).norm() < 1e-12);
            let r = joint(JointKind::Continuous, [0.0, 0.0, 1.0]).transform(q);
            prop_assert!((r.translation.vector - Vector3::new(0.1, 0.2, 0.3)).norm() < 1e-12);
            let turned = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2 + q);
            prop_assert!((r.rotation * Vector3::x() - turned * Vector3::x()).norm() < 1e-12);
            let f = joint(JointKind::Fixed, [0.0, 0.0, 1.0]).transform(q);
            prop_assert_eq!(f, joint(JointKind::Fixed, [0.0, 0.0, 1.0]).transform(0.0));
        }
    }
}
