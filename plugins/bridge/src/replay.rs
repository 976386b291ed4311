//! The controller's end of a link whose other end is a log: each tick takes the next logged
//! state (its tick, as the controller took it) and keeps the command the controller made of it.
//! What `ferroclimb replay` runs; the same conversions as the live link (`ctrl`), so a replay
//! of the scene that made the log gives its commands bit for bit.

use bevy_ecs::prelude::*;
use ferroclimb_core::{
    ControlClock, FaultCause, Safety,
    platform::{OperatorReset, ReferenceClock},
};
use ferroclimb_ipc::{ActuatorCommand, RobotState};

use crate::ctrl::{MeasuredQueries, SetPointQueries, command_of, write_state};

/// What reached the logged controller from outside besides the states, at the tick its own
/// outputs pin it to (its telemetry's pause flag, its status's fault and reset).
#[derive(Clone, Debug, PartialEq)]
pub enum ReplayEvent {
    /// The operator paused (`true`) or resumed (`false`) the path.
    Pause(bool),
    /// A fault from outside latched: an operator's stop, a peer's hold, a lost input. The
    /// cause as the log has it.
    Fault(String),
    /// An operator's reset.
    Reset,
}

/// The states to feed, in order, and the commands made so far.
#[derive(Resource, Debug, Default)]
pub struct ReplayFeed {
    states: Vec<RobotState>,
    next: usize,
    /// Events by tick, in order; fed before the first state of a tick at or after theirs.
    events: Vec<(u64, ReplayEvent)>,
    next_event: usize,
    /// The commands the controller made, one per state taken.
    pub commands: Vec<ActuatorCommand>,
}

impl ReplayFeed {
    /// States not yet taken.
    pub fn remaining(&self) -> usize {
        self.states.len() - self.next
    }
}

/// Feeds `states` to the controller of the app, one per tick, and `events` where they happened.
pub struct ReplayBridgePlugin {
    /// The states, in the order the controller took them.
    pub states: Vec<RobotState>,
    /// The events, by tick, in order.
    pub events: Vec<(u64, ReplayEvent)>,
}

impl ferroclimb_core::ecs::Plugin for ReplayBridgePlugin {
    fn build(&self, app: &mut ferroclimb_core::ecs::App) {
        use bevy_ecs::schedule::IntoScheduleConfigs;
        app.insert_resource(ReplayFeed {
            states: self.states.clone(),
            next: 0,
            events: self.events.clone(),
            next_event: 0,
            commands: Vec::with_capacity(self.states.len()),
        });
        app.add_systems(
            ferroclimb_core::Tick,
            (
                take_state.in_set(ferroclimb_core::TickSet::Sense),
                keep_command.in_set(ferroclimb_core::TickSet::World),
            ),
        );
    }
}

/// Sense: the events up to the next state's tick, as the live link takes them before the
/// state (`ctrl::apply_state`), then the state and the controller's clock at its tick.
fn take_state(
    mut feed: ResMut<ReplayFeed>,
    mut measured: MeasuredQueries,
    mut clock: ResMut<ControlClock>,
    safety: Res<Safety>,
    (mut operator, mut path): (Option<ResMut<OperatorReset>>, Option<ResMut<ReferenceClock>>),
) {
    let Some(s) = feed.states.get(feed.next).copied() else {
        return;
    };
    feed.next += 1;
    while let Some((tick, event)) = feed.events.get(feed.next_event).cloned()
        && tick <= s.seq
    {
        feed.next_event += 1;
        match event {
            ReplayEvent::Reset => {
                safety.request_reset();
                if let Some(o) = operator.as_mut() {
                    o.pending = true;
                }
            }
            ReplayEvent::Pause(held) => {
                if let Some(p) = path.as_mut() {
                    p.held = held;
                }
            }
            ReplayEvent::Fault(cause) => safety.report(FaultCause::Logged { cause }, &clock),
        }
    }
    clock.tick = s.seq;
    write_state(&s, &mut measured);
}

/// World: this tick's set-points, after the safe-state guard, as the command the link would
/// have sent.
fn keep_command(mut feed: ResMut<ReplayFeed>, set_points: SetPointQueries, clock: Res<ControlClock>) {
    let mut c = command_of(&set_points, &clock);
    c.sent = feed.commands.len() as u64;
    feed.commands.push(c);
}
