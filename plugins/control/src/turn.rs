//! Turning on a wall: what the lift legs do while the platform's reference turns.
//!
//! Skid-steering about the middle axle scrubs the front and rear pairs sideways with their
//! whole friction, and the robot slides down the wall while it turns (docs/physics.md). Raising
//! the end pairs a little while the reference turns shifts their load onto the middle pair,
//! whose wheels roll rather than scrub. They must stay on the wall: the middle pair alone is a
//! line of support, about which the weight tips the robot off (its adhesion margin is 0). So a
//! raised pair whose magnets' measured gap leaves their rest gap by `LEFT_THE_WALL` is put down
//! at once and kept down until the reference turns again, and the log says so. Before that, a
//! raised pair's magnet half as far off (`BACK_OFF`) lowers the lift, at `BACK_OFF_SPEED`,
//! for the rest of the turn: with more friction the scrub works a raised pair off the steel, and
//! a little less lift keeps it on. And pairs are raised only from a robot that has stood
//! steadily on its magnets for `SETTLE_S`: set on the wall and turning at once, it still rocks
//! onto the steel, and a pair raised then lifts off with it. Every tick the pairs are up, the
//! adhesion margin of the magnets as they hold now (`AdhesionNow`) is checked against the
//! scene's least margin; below it the pairs are put down as if one had left the wall.
//!
//! Reads the controller's reference, the magnets' gaps and the adhesion margin; writes leg
//! targets.

use ferroclimb_core::{
    ControlClock, Tick, TickSet,
    ecs::*,
    platform::{AdhesionNow, PlatformTelemetry},
    robot::{LiftLeg, LiftLegTarget, Magnet, MagnetGap},
};

use crate::WheelCommands;

/// A magnet this much farther from the steel than its rest gap has left the wall, m.
pub const LEFT_THE_WALL: f64 = 0.001;

/// The robot stands steadily on the wall while every magnet is within this of its rest gap, m.
pub const STEADY: f64 = 1e-4;

/// How long the robot must have stood steadily before a turn raises its pairs, s: raised while
/// it still rocks onto its magnets (set on the wall and turning at once), a pair lifts off with
/// it.
pub const SETTLE_S: f64 = 0.2;

/// A raised pair's magnet this much farther from the steel than its rest gap lowers the lift, m.
pub const BACK_OFF: f64 = 0.5e-3;

/// How fast the lift comes down while a raised pair's magnet is beyond `BACK_OFF`, m/s (the
/// legs' own speed).
pub const BACK_OFF_SPEED: f64 = 0.02;

/// Raises the pairs in `lift` by `height` while the reference turns (ω_d ≠ 0), and lowers them
/// on its straights, or as soon as a raised pair leaves the wall.
#[derive(Clone, Copy, Debug)]
pub struct TurnLegsPlugin {
    /// Per pair (front, middle, rear): raised while turning.
    pub lift: [bool; 3],
    /// How far, m.
    pub height: f64,
    /// Where the axle that stays down stands along the forward axis from the geometric centre,
    /// m: raised ends leave the robot turning about it, so the platform controller steers with
    /// it as the offset (eq. 7's d̂) while they are up.
    pub pivot: f64,
    /// The least adhesion margin the pairs may stay up with.
    pub min_margin: f64,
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
    /// Ticks the robot has stood steadily on the wall (`STEADY`), up to now.
    pub steady_ticks: u64,
    /// How much this turn has taken off the lift (`BACK_OFF`), m.
    pub lowered: f64,
    /// The pairs were commanded up this tick (the next tick's "raised").
    pub raised: bool,
    /// Turns in which the lift came down that way.
    pub backed_off_turns: u32,
    /// The least adhesion margin of a tick the pairs were up (∞ before any).
    pub least_margin_raised: f64,
}

impl Plugin for TurnLegsPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(TurnLegs {
            settings: *self,
            put_down: false,
            put_down_turns: 0,
            steady_ticks: 0,
            lowered: 0.0,
            raised: false,
            backed_off_turns: 0,
            least_margin_raised: f64::INFINITY,
        })
        .add_systems(Tick, lift_while_turning.in_set(TickSet::Actuate).after(WheelCommands));
    }
}

/// One tick's decision from whether the reference turns, whether the robot has stood steadily
/// long enough to raise pairs (`settled`), whether the pairs were raised last tick, whether
/// this turn already put them down, and whether a pair to be raised has a magnet off the wall
/// now: (raise the pairs, put down from now until the turn ends). Until the robot has settled
/// the pairs stay down and nothing is latched: a magnet off the wall then is the robot rocking
/// onto the steel, not a raised pair leaving it.
fn decide(turning: bool, settled: bool, raised: bool, put_down: bool, off_wall: bool) -> (bool, bool) {
    let put_down = turning && (put_down || (off_wall && (raised || settled)));
    (turning && !put_down && (raised || settled), put_down)
}

/// Whether a margin lets the pairs stay up: at least `least`, and a number.
fn holds(margin: f64, least: f64) -> bool {
    margin >= least
}

/// How much a turn has taken off the lift after this tick, m: nothing out of a turn; within
/// one, `BACK_OFF_SPEED` more each tick the pairs are up with a magnet beyond `BACK_OFF`, never
/// more than the whole `height`, never given back.
fn back_off(lowered: f64, turning: bool, up: bool, warned: bool, height: f64, dt: f64) -> f64 {
    if !turning {
        0.0
    } else if up && warned {
        (lowered + BACK_OFF_SPEED * dt).min(height)
    } else {
        lowered
    }
}

fn lift_while_turning(
    mut state: ResMut<TurnLegs>,
    telemetry: Query<&PlatformTelemetry>,
    magnets: Query<(&Magnet, &MagnetGap)>,
    mut legs: Query<(&LiftLeg, &mut LiftLegTarget)>,
    (clock, adhesion): (Res<ControlClock>, Option<Res<AdhesionNow>>),
) {
    let settings = state.settings;
    let turning = telemetry
        .iter()
        .filter_map(|t| t.0)
        .any(|t| t.reference.twist.omega.abs() > 1e-6);
    let off = magnets
        .iter()
        .find(|(m, g)| settings.lift[m.pair.slot()] && (g.0.is_nan() || g.0 > m.rest_gap + LEFT_THE_WALL));
    let steady = magnets.iter().all(|(m, g)| (g.0 - m.rest_gap).abs() <= STEADY);
    state.steady_ticks = if steady { state.steady_ticks + 1 } else { 0 };
    let settled = state.steady_ticks as f64 * clock.dt >= SETTLE_S;
    // Not known is not enough: a NaN margin fails the check.
    let margin = adhesion.map_or(f64::NAN, |a| a.margin.min());
    let low = !holds(margin, settings.min_margin);
    let raised = state.raised;
    let (up, put_down) = decide(turning, settled, raised, state.put_down, off.is_some() || low);
    if put_down && !state.put_down {
        state.put_down_turns += 1;
        match off {
            Some((m, gap)) => tracing::warn!(
                pair = ?m.pair,
                gap_mm = gap.0 * 1e3,
                rest_mm = m.rest_gap * 1e3,
                "a raised pair left the wall while turning: all pairs down for the rest of this turn"
            ),
            None => tracing::warn!(
                margin,
                least = settings.min_margin,
                "the adhesion margin fell below the least allowed while turning: all pairs down for the rest of this turn"
            ),
        }
    }
    if raised {
        // What the raised pairs were checked against: the margin of a tick they stood up.
        state.least_margin_raised = state.least_margin_raised.min(margin);
    }
    state.put_down = put_down;
    let warned = magnets
        .iter()
        .find(|(m, g)| settings.lift[m.pair.slot()] && g.0 > m.rest_gap + BACK_OFF);
    let lowered = back_off(state.lowered, turning, up, warned.is_some(), settings.height, clock.dt);
    if state.lowered == 0.0
        && lowered > 0.0
        && let Some((m, gap)) = warned
    {
        state.backed_off_turns += 1;
        tracing::info!(
            pair = ?m.pair,
            gap_mm = gap.0 * 1e3,
            rest_mm = m.rest_gap * 1e3,
            "a raised pair is working off the wall: the lift comes down for the rest of this turn"
        );
    }
    state.lowered = lowered;
    state.raised = up;
    for (leg, mut target) in &mut legs {
        target.0 = if up && settings.lift[leg.pair.slot()] {
            (settings.height - lowered).min(leg.stroke)
        } else {
            0.0
        };
    }
}

#[cfg(test)]
mod tests {
    use super::{BACK_OFF_SPEED, back_off, decide, holds};
    use proptest::prelude::*;

    proptest! {
        /// Over any sequence of ticks: the pairs are up only while turning and never in a tick
        /// where a raised pair is off the wall; once one was, they stay down until the turn ends;
        /// a new turn raises them again.
        #[test]
        fn raised_pairs_never_stay_off_the_wall(
            ticks in prop::collection::vec((any::<bool>(), any::<bool>(), any::<bool>()), 1..200),
        ) {
            let (mut put_down, mut raised) = (false, false);
            let mut off_this_turn = false;
            for (turning, settled, off) in ticks {
                // Off the wall counts once the pairs are up or may rise.
                off_this_turn = turning && (off_this_turn || (off && (raised || settled)));
                let (up, now) = decide(turning, settled, raised, put_down, off);
                prop_assert!(!up || turning);
                prop_assert!(!(up && off));
                // Never raised from an unsettled stance: only kept up once raised.
                prop_assert!(!up || raised || settled);
                prop_assert_eq!(up, turning && !off_this_turn && (raised || settled));
                put_down = now;
                raised = up;
            }
        }

        /// The adhesion check: over any sequence of turning ticks with any margins (NaN
        /// among them), the pairs are never up in a tick whose margin is below the least
        /// allowed or not known, and once it was they stay down for the rest of the turn.
        #[test]
        fn no_tick_raised_below_the_least_margin(
            ticks in prop::collection::vec(
                (any::<bool>(), any::<bool>(), prop_oneof![4 => 0.0f64..4.0, 1 => Just(f64::NAN)]),
                1..300,
            ),
        ) {
            let least = 1.5;
            let (mut put_down, mut raised, mut low_this_turn) = (false, false, false);
            for (turning, settled, margin) in ticks {
                let low = !holds(margin, least);
                low_this_turn = turning && (low_this_turn || (low && (raised || settled)));
                let (up, now) = decide(turning, settled, raised, put_down, low);
                prop_assert!(!up || margin >= least);
                prop_assert!(!(up && low_this_turn));
                put_down = now;
                raised = up;
            }
        }

        /// Within a turn the lift only comes down, by at most the legs' speed a tick and never
        /// below nothing; a new turn starts from the whole lift.
        #[test]
        fn a_backed_off_lift_never_rises_within_a_turn(
            ticks in prop::collection::vec((any::<bool>(), any::<bool>(), any::<bool>()), 1..400),
        ) {
            let (height, dt) = (0.0035, 0.001);
            let mut lowered = 0.0;
            for (turning, up, warned) in ticks {
                let next = back_off(lowered, turning, up, warned, height, dt);
                if turning {
                    prop_assert!(next >= lowered && next - lowered <= BACK_OFF_SPEED * dt + 1e-15);
                } else {
                    prop_assert_eq!(next, 0.0);
                }
                prop_assert!((0.0..=height).contains(&next));
                lowered = next;
            }
        }
    }
}
