//! The adhesion margin of the robot as it stands, every tick: the magnets at their measured
//! gaps, each at its wheel, holding the weight at the centroid (`ferroclimb_model::adhesion`).
//!
//! The crossing plans a lift with the margin the other pairs would have at their rest gaps; this
//! is the margin now, which a turn with raised pairs checks against its least margin, and the
//! record keeps for every run on a backend that measures the gaps. A magnet whose gap is not a
//! number, that stands `LEFT_THE_WALL` beyond its rest gap, or that is released holds nothing.
//!
//! Reads the magnets' gaps and commands, the wheels' places and the pose; writes `AdhesionNow`.

use ferroclimb_core::{
    EstimateStage, Tick, TickSet,
    ecs::*,
    platform::AdhesionNow,
    robot::{Body, Magnet, MagnetCommand, MagnetGap, PoseMeasurement, Wheel},
};
use ferroclimb_model::{
    adhesion::{AdhesionLoad, AdhesionMargin, MAX_SUPPORT, SupportPoint, margin, weight_in_body},
    magnet::PullCurve,
};
use nalgebra::{Vector2, Vector3};

use crate::turn::LEFT_THE_WALL;

/// Computes [`AdhesionNow`] each tick on a plane wall.
#[derive(Clone, Copy, Debug)]
pub struct AdhesionWatchPlugin {
    /// Gravity in the surface frame, m/s².
    pub gravity: [f64; 3],
    /// Wheel–surface friction.
    pub friction: f64,
}

impl Plugin for AdhesionWatchPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Watch(*self))
            .insert_resource(AdhesionNow {
                margin: AdhesionMargin {
                    slide: f64::NAN,
                    pull_off: f64::NAN,
                    tip: f64::NAN,
                },
                holding: 0,
            })
            .add_systems(
                Tick,
                watch_adhesion.in_set(TickSet::Estimate).after(EstimateStage::Sensors),
            );
    }
}

#[derive(Resource, Clone, Copy)]
struct Watch(AdhesionWatchPlugin);

/// What the magnets hold: the weight of the robot with its payload, N, for gravity `g`, and its
/// centroid in the body frame, m (ahead by the body's offset, half the chassis above its belly).
pub(crate) fn held_load(body: &Body, g: Vector3<f64>) -> (f64, Vector3<f64>) {
    (
        body.mass * g.norm() + body.payload,
        Vector3::new(body.centroid_offset, 0.0, body.belly + body.size[2] / 2.0),
    )
}

/// What a magnet holds now: its pull at the measured `gap`, at its wheel `at`, or nothing when
/// it is released, its gap is not a number or it stands `LEFT_THE_WALL` beyond `rest`.
pub fn holding(at: Vector2<f64>, pull: &PullCurve, rest: f64, gap: f64, engaged: bool) -> Option<SupportPoint> {
    (engaged && gap.is_finite() && gap <= rest + LEFT_THE_WALL).then(|| SupportPoint {
        at,
        pull: pull.force(gap),
    })
}

fn watch_adhesion(
    watch: Res<Watch>,
    bodies: Query<&Body>,
    wheels: Query<&Wheel>,
    magnets: Query<(&Magnet, &MagnetGap, Option<&MagnetCommand>)>,
    poses: Query<&PoseMeasurement>,
    mut now: ResMut<AdhesionNow>,
) {
    let (Ok(body), Ok(pose)) = (bodies.single(), poses.single()) else {
        return;
    };
    // On the stack: this runs every tick.
    let mut points = [SupportPoint {
        at: Vector2::zeros(),
        pull: 0.0,
    }; MAX_SUPPORT];
    let mut n = 0;
    for (m, gap, command) in &magnets {
        let Some(w) = wheels.iter().find(|w| w.pair == m.pair && w.side == m.side) else {
            continue;
        };
        let engaged = !m.switchable || command.is_none_or(|c| c.engaged);
        if let Some(p) = holding(Vector2::new(w.axle_x, w.lateral_y), &m.pull, m.rest_gap, gap.0, engaged)
            && n < MAX_SUPPORT
        {
            points[n] = p;
            n += 1;
        }
    }
    let g = Vector3::from(watch.0.gravity);
    let theta = if pose.0.z.is_finite() { pose.0.z } else { 0.0 };
    let (weight, centroid) = held_load(body, g);
    let load = AdhesionLoad {
        weight: weight_in_body(g, Vector3::z(), theta, weight),
        centroid,
    };
    *now = AdhesionNow {
        margin: margin(&points[..n], &load, watch.0.friction),
        holding: n as u8,
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_magnet_holds_at_its_measured_gap_until_it_leaves_the_steel() {
        let pull = PullCurve::InverseSquare { f0: 1000.0, g0: 0.004 };
        let at = Vector2::new(0.2, 0.1);
        let rest = 0.002;
        let p = holding(at, &pull, rest, rest, true).unwrap();
        assert_eq!((p.at, p.pull), (at, pull.force(rest)));
        // Farther off, less pull, until it has left the wall.
        let farther = holding(at, &pull, rest, rest + 0.0008, true).unwrap();
        assert!(farther.pull < p.pull);
        assert!(holding(at, &pull, rest, rest + LEFT_THE_WALL * 1.01, true).is_none());
        assert!(holding(at, &pull, rest, f64::NAN, true).is_none());
        assert!(holding(at, &pull, rest, rest, false).is_none());
    }
}
