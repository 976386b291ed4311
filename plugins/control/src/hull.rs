//! On a cylindrical hull, the lift legs keep all three pairs on the steel as the heading turns
//! (`ferroclimb_model::hull`): a rigid chassis would otherwise stand on the middle pair and one
//! end, and slide. The magnets stay engaged: the pairs are raised onto the hull, not off it.

use ferroclimb_core::{
    Tick, TickSet,
    ecs::*,
    robot::{LiftLeg, LiftLegTarget, PoseMeasurement, Wheel},
};
use ferroclimb_model::hull;

use crate::WheelCommands;

/// Leg targets that follow a hull's curvature under the chassis.
#[derive(Clone, Copy, Debug)]
pub struct HullLegsPlugin {
    /// The hull's radius, m.
    pub radius: f64,
}

#[derive(Resource, Clone, Copy)]
struct Hull(HullLegsPlugin);

impl Plugin for HullLegsPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Hull(*self))
            .add_systems(Tick, follow_hull.in_set(TickSet::Actuate).after(WheelCommands));
    }
}

/// Actuate: each leg's target for the measured heading, from the pairs' axle positions.
fn follow_hull(
    hull_spec: Res<Hull>,
    poses: Query<&PoseMeasurement>,
    wheels: Query<&Wheel>,
    mut legs: Query<(&LiftLeg, &mut LiftLegTarget)>,
) {
    let Ok(pose) = poses.single() else { return };
    let mut axles = [0.0; 3];
    for w in &wheels {
        axles[w.pair.slot()] = w.axle_x;
    }
    let targets = hull::leg_extensions(hull_spec.0.radius, pose.0.z, axles);
    for (leg, mut target) in &mut legs {
        target.0 = targets[leg.pair.slot()].min(leg.stroke);
    }
}
