//! Turning on a wall: what the lift legs do while the platform's reference turns.
//!
//! Skid-steering about the middle axle scrubs the front and rear pairs sideways with their
//! whole friction, and the robot slides down the wall while it turns (docs/physics.md). Raising
//! the end pairs a little while the reference turns shifts their load onto the middle pair,
//! whose wheels roll rather than scrub. They must stay on the wall: the middle pair alone is a
//! line of support, about which the weight tips the robot off (its adhesion margin is 0). So a
//! raised pair whose magnets' measured gap leaves their rest gap by `LEFT_THE_WALL` is put down
//! at once and kept down until the reference turns again, and the log says so.
//!
//! Reads the controller's reference and the magnets' gaps; writes leg targets.

use ferroclimb_core::{
    Tick, TickSet,
    ecs::*,
    platform::PlatformTelemetry,
    robot::{LiftLeg, LiftLegTarget, Magnet, MagnetGap},
};

use crate::WheelCommands;

/// A magnet this much farther from the steel than its rest gap has left the wall, m.
pub const LEFT_THE_WALL: f64 = 0.001;

/// Raises the pairs in `lift` by `height` while the reference turns (ω_d ≠ 0), and lowers them
/// on its straights, or as soon as a raised pair leaves the wall.
#[derive(Clone, Copy, Debug)]
pub struct TurnLegsPlugin {
    /// Per pair (front, middle, rear): raised while turning.
    pub lift: [bool; 3],
    /// How far, m.
    pub height: f64,
}

/// Where the turning legs are: whether this turn gave up lifting (a pair left the wall).
#[derive(Resource, Clone, Copy, Debug)]
pub struct TurnLegs {
    /// The plugin's settings.
    pub settings: TurnLegsPlugin,
    /// The pairs were put down in this turn because one left the wall.
    pub put_down: bool,
    /// Turns in which that happened.
    pub put_down_turns: u32,
}

impl Plugin for TurnLegsPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(TurnLegs {
            settings: *self,
            put_down: false,
            put_down_turns: 0,
        })
        .add_systems(Tick, lift_while_turning.in_set(TickSet::Actuate).after(WheelCommands));
    }
}

/// One tick's decision from whether the reference turns, whether this turn already put the
/// pairs down, and whether a raised pair's magnet is off the wall now: (raise the pairs, put
/// down from now until the turn ends).
fn decide(turning: bool, put_down: bool, off_wall: bool) -> (bool, bool) {
    let put_down = turning && (put_down || off_wall);
    (turning && !put_down, put_down)
}

fn lift_while_turning(
    mut state: ResMut<TurnLegs>,
    telemetry: Query<&PlatformTelemetry>,
    magnets: Query<(&Magnet, &MagnetGap)>,
    mut legs: Query<(&LiftLeg, &mut LiftLegTarget)>,
) {
    let settings = state.settings;
    let turning = telemetry
        .iter()
        .filter_map(|t| t.0)
        .any(|t| t.reference.twist.omega.abs() > 1e-6);
    let off = magnets
        .iter()
        .find(|(m, g)| settings.lift[m.pair.slot()] && (g.0.is_nan() || g.0 > m.rest_gap + LEFT_THE_WALL));
    let (up, put_down) = decide(turning, state.put_down, off.is_some());
    if put_down
        && !state.put_down
        && let Some((m, gap)) = off
    {
        state.put_down_turns += 1;
        tracing::warn!(
            pair = ?m.pair,
            gap_mm = gap.0 * 1e3,
            rest_mm = m.rest_gap * 1e3,
            "a raised pair left the wall while turning: all pairs down for the rest of this turn"
        );
    }
    state.put_down = put_down;
    for (leg, mut target) in &mut legs {
        target.0 = if up && settings.lift[leg.pair.slot()] {
            settings.height.min(leg.stroke)
        } else {
            0.0
        };
    }
}

#[cfg(test)]
mod tests {
    use super::decide;
    use proptest::prelude::*;

    proptest! {
        /// Over any sequence of ticks: the pairs are up only while turning and never in a tick
        /// where a raised pair is off the wall; once one was, they stay down until the turn ends;
        /// a new turn raises them again.
        #[test]
        fn raised_pairs_never_stay_off_the_wall(ticks in prop::collection::vec((any::<bool>(), any::<bool>()), 1..200)) {
            let mut put_down = false;
            let mut off_this_turn = false;
            for (turning, off) in ticks {
                off_this_turn = turning && (off_this_turn || off);
                let (up, now) = decide(turning, put_down, off);
                prop_assert!(!up || turning);
                prop_assert!(!(up && off));
                prop_assert_eq!(up, turning && !off_this_turn);
                put_down = now;
            }
        }
    }
}
