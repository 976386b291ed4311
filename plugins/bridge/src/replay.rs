//! The controller's end of a link whose other end is a log: each tick takes the next logged
//! state (its tick, as the controller took it) and keeps the command the controller made of it.
//! What `ferroclimb replay` runs; the same conversions as the live link (`ctrl`), so a replay
//! of the scene that made the log gives its commands bit for bit.

use bevy_ecs::prelude::*;
use ferroclimb_core::ControlClock;
use ferroclimb_ipc::{ActuatorCommand, RobotState};

use crate::ctrl::{MeasuredQueries, SetPointQueries, command_of, write_state};

/// The states to feed, in order, and the commands made so far.
#[derive(Resource, Debug, Default)]
pub struct ReplayFeed {
    states: Vec<RobotState>,
    next: usize,
    /// The commands the controller made, one per state taken.
    pub commands: Vec<ActuatorCommand>,
}

impl ReplayFeed {
    /// States not yet taken.
    pub fn remaining(&self) -> usize {
        self.states.len() - self.next
    }
}

/// Feeds `states` to the controller of the app, one per tick.
pub struct ReplayBridgePlugin {
    /// The states, in the order the controller took them.
    pub states: Vec<RobotState>,
}

impl ferroclimb_core::ecs::Plugin for ReplayBridgePlugin {
    fn build(&self, app: &mut ferroclimb_core::ecs::App) {
        use bevy_ecs::schedule::IntoScheduleConfigs;
        app.insert_resource(ReplayFeed {
            states: self.states.clone(),
            next: 0,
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

/// Sense: the next state, and the controller's clock at its tick.
fn take_state(mut feed: ResMut<ReplayFeed>, mut measured: MeasuredQueries, mut clock: ResMut<ControlClock>) {
    let Some(s) = feed.states.get(feed.next).copied() else {
        return;
    };
    feed.next += 1;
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
