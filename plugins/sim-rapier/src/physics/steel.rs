//! The steel the robot holds on: a plane slab or a cylindrical hull, the bars on it, and the
//! geometry of standing on it (placing the chassis, reading its pose back in the surface's
//! unrolled coordinates, the rim a wheel needs on a curved surface).

use ferroclimb_model::{Pose, hull};
use rapier3d::prelude::*;

use super::{Sets, WHEEL_HALF_WIDTH, v};
use crate::spec::{RobotSpec, Steel, WorldSpec};

/// Inserts the steel, a thick fixed slab whose top face is z = 0 or the hull, and the bars on
/// it, all with friction `mu`, into `sets`.
pub(super) fn insert(sets: &mut Sets, world: &WorldSpec, env: InteractionGroups, mu: f32) {
    let ground = sets.bodies.insert(RigidBodyBuilder::fixed());
    let steel = match world.steel {
        Steel::Plane => ColliderBuilder::cuboid(100.0, 100.0, 0.5).translation(Vector::new(0.0, 0.0, -0.5)),
        // A cylinder's axis is its local y.
        Steel::Cylinder { radius } => {
            ColliderBuilder::cylinder(HULL_HALF_LENGTH, radius as f32).translation(v(0.0, 0.0, -radius))
        }
    };
    sets.colliders
        .insert_with_parent(steel.friction(mu).collision_groups(env), ground, &mut sets.bodies);
    for b in &world.bars {
        sets.colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                (b.size[0] / 2.0) as f32,
                (b.size[1] / 2.0) as f32,
                (b.height / 2.0) as f32,
            )
            .translation(v(b.centre[0], b.centre[1], b.height / 2.0))
            .friction(mu)
            .collision_groups(env),
            ground,
            &mut sets.bodies,
        );
    }
}

/// Distance along the unit direction `dir` from `origin` to the hull of `radius` (axis along y
/// through (0, ·, −radius)), if the ray meets it; zero from inside.
pub(super) fn hull_distance(radius: f64, origin: Vector, dir: Vector) -> Option<f64> {
    let (px, pz) = (f64::from(origin.x), f64::from(origin.z) + radius);
    let (qx, qz) = (f64::from(dir.x), f64::from(dir.z));
    let c = px * px + pz * pz - radius * radius;
    if c <= 0.0 {
        return Some(0.0);
    }
    let (a, b) = (qx * qx + qz * qz, px * qx + pz * qz);
    let disc = b * b - a * c;
    if a < 1e-12 || disc < 0.0 || b >= 0.0 {
        return None;
    }
    Some((-b - disc.sqrt()) / a)
}

/// Half the length of a hull along its axis, m.
const HULL_HALF_LENGTH: f32 = 100.0;
/// The rounding of a wheel's rims on a hull, m. A sharp-rimmed wheel on rapier's cylinder
/// touches at one rim and chatters (gaps jumping 3–14 mm from tick to tick, 7 mm slip in 2 s;
/// on a mesh of 0.1 m facets it slid 10–15 mm per 10 s driving around, rolling over the facet
/// edges): measured.
const HULL_WHEEL_RIM: f32 = 0.005;

/// A wheel's collider: a cylinder (axis local y), its rims rounded on a hull.
pub(super) fn wheel_shape(steel: Steel, radius: f32) -> ColliderBuilder {
    match steel {
        Steel::Plane => ColliderBuilder::cylinder(WHEEL_HALF_WIDTH, radius),
        Steel::Cylinder { .. } => ColliderBuilder::round_cylinder(
            WHEEL_HALF_WIDTH - HULL_WHEEL_RIM,
            radius - HULL_WHEEL_RIM,
            HULL_WHEEL_RIM,
        ),
    }
}

impl Steel {
    /// The body pose of a chassis whose centre stands `height` above the surface at `pose`.
    pub(super) fn place(self, pose: Pose, height: f64) -> Pose3 {
        let heading = Rotation::from_rotation_z(pose.z as f32);
        match self {
            Steel::Plane => Pose3::from_parts(v(pose.x, pose.y, height), heading),
            Steel::Cylinder { radius } => {
                // Set down at the origin's line, then turned about the axis by the arc angle.
                let at_origin = Pose3::from_parts(v(0.0, pose.y, height), heading);
                let axis = Pose3::from_translation(v(0.0, 0.0, -radius));
                let turn = Pose3::from_parts(Vector::ZERO, Rotation::from_rotation_y((pose.x / radius) as f32));
                axis * turn * axis.inverse() * at_origin
            }
        }
    }

    /// The legs' extensions a robot is set down with: on a hull those that put every pair on
    /// the steel at its heading (`ferroclimb_model::hull`, as the hull controller keeps them).
    pub(super) fn initial_legs(self, robot: &RobotSpec) -> [f64; 3] {
        match self {
            Steel::Plane => [0.0; 3],
            Steel::Cylinder { radius } => {
                let e = hull::leg_extensions(radius, robot.initial.z, robot.pairs.each_ref().map(|p| p.axle_x));
                std::array::from_fn(|i| e[i].min(robot.pairs[i].stroke))
            }
        }
    }

    /// How far the chassis sinks toward a hull from its height on a plane until its first
    /// wheel rim touches, with the legs raised by `legs`, m (a rigid chassis on a convex hull
    /// stands on the rims nearest it).
    pub(super) fn sag(self, robot: &RobotSpec, legs: [f64; 3]) -> f64 {
        let Steel::Cylinder { radius } = self else {
            return 0.0;
        };
        let (s, c) = robot.initial.z.sin_cos();
        let mut sag = f64::INFINITY;
        for (pair, raised) in robot.pairs.iter().zip(legs) {
            for side in [1.0, -1.0] {
                for rim in [1.0, -1.0] {
                    let lateral = side * pair.track / 2.0 + rim * f64::from(WHEEL_HALF_WIDTH);
                    // The rim point's offset around the hull from the chassis centre.
                    let around = pair.axle_x * c - lateral * s;
                    sag = sag.min(radius - (radius * radius - around * around).max(0.0).sqrt() + raised);
                }
            }
        }
        sag
    }

    /// The pose on the (unrolled) surface of a body at `at` heading along `forward`.
    pub(super) fn pose(self, at: Vector, forward: Vector) -> Pose {
        let (x, y, z) = (f64::from(at.x), f64::from(at.y), f64::from(at.z));
        let (fx, fy, fz) = (f64::from(forward.x), f64::from(forward.y), f64::from(forward.z));
        match self {
            Steel::Plane => Pose::new(x, y, fy.atan2(fx)),
            Steel::Cylinder { radius } => {
                let angle = x.atan2(z + radius);
                // The circumferential direction there: the x axis turned by the arc angle.
                let (s, c) = angle.sin_cos();
                Pose::new(radius * angle, y, fy.atan2(fx * c - fz * s))
            }
        }
    }
}

/// |g|, m/s² (never zero: it divides the payload's weight into a mass).
pub(super) fn world_g(world: &WorldSpec) -> f64 {
    let [x, y, z] = world.gravity;
    (x * x + y * y + z * z).sqrt().max(1e-9)
}
