//! The seam camera's frames and the weld's truth between processes.
//!
//! The simulator's end publishes each frame the camera delivered in tick k (zero-copy topic)
//! and the tick's weld truth, both before state k; the controller's end takes them right after
//! state k. A process publishes in order, so in lockstep the frame of tick k is in the
//! controller's queue when state k is: its detector sees every frame in the same tick as in
//! one process, and the run's numbers are the same. On the wall clock the newest frame wins.
//!
//! The truth (where the torch really is against the joint, and where each delivered frame's
//! sheet really crossed it) goes only to the controller's recorder, for the weld's truth
//! columns; no controller system reads it, as in one process.

use bevy_ecs::prelude::*;
use ferroclimb_core::{
    ControlClock, FaultCause, Safety, TickSet,
    ecs::{App, Plugin},
    weld::{CameraImage, FrameTruth, FrameTruthSample, SeamCamera, SeamWorld, WeldTruth, WeldTruthSample},
};
use ferroclimb_ipc::{
    IpcError, TopicSet, WeldTruth as WeldTruthMsg,
    camera::{self, CameraHeader, MONO8},
    node::{open_node, publisher, subscriber},
    topics::WELD_TRUTH,
};
use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

/// Which end of the camera's link a process is.
#[derive(Clone, Debug)]
pub enum CameraEnd {
    /// Beside the backend: publishes the frames and the truth.
    Simulator,
    /// Beside the detector: takes them. The world's seams come along for the record's
    /// placement error (truth, as in one process).
    Controller {
        /// The world's seams as they are.
        world: SeamWorld,
    },
}

/// Carries the seam camera between a simulator process and a controller process.
pub struct CameraBridgePlugin {
    /// The deployment's topics.
    pub topics: TopicSet,
    /// This process's end.
    pub end: CameraEnd,
    /// The process's name (its node's).
    pub process: String,
}

struct SimCameraLink {
    frames: Publisher<ipc::Service, [u8], CameraHeader>,
    truth: Publisher<ipc::Service, WeldTruthMsg, ()>,
    _node: Node<ipc::Service>,
}

struct CtrlCameraLink {
    frames: Subscriber<ipc::Service, [u8], CameraHeader>,
    truth: Subscriber<ipc::Service, WeldTruthMsg, ()>,
    _node: Node<ipc::Service>,
}

fn sim_link(topics: &TopicSet, process: &str) -> Result<SimCameraLink, IpcError> {
    let node = open_node(&format!("ferroclimb-{process}-camera"))?;
    Ok(SimCameraLink {
        frames: camera::publisher(&node, topics)?,
        truth: publisher::<WeldTruthMsg>(&node, topics, &WELD_TRUTH)?,
        _node: node,
    })
}

fn ctrl_link(topics: &TopicSet, process: &str) -> Result<CtrlCameraLink, IpcError> {
    let node = open_node(&format!("ferroclimb-{process}-camera"))?;
    Ok(CtrlCameraLink {
        frames: camera::subscriber(&node, topics)?,
        truth: subscriber::<WeldTruthMsg>(&node, topics, &WELD_TRUTH)?,
        _node: node,
    })
}

impl Plugin for CameraBridgePlugin {
    fn build(&self, app: &mut App) {
        match &self.end {
            CameraEnd::Simulator => crate::install(
                app,
                sim_link(&self.topics, &self.process),
                publish_frames
                    .in_set(TickSet::Estimate)
                    .before(crate::sim::publish_state),
            ),
            CameraEnd::Controller { world } => {
                app.init_resource::<WeldTruth>()
                    .init_resource::<FrameTruth>()
                    .insert_resource(world.clone());
                crate::install(
                    app,
                    ctrl_link(&self.topics, &self.process),
                    take_frames.in_set(TickSet::Sense).after(crate::ctrl::apply_state),
                );
            }
        }
    }
}

/// The message of a tick's truth.
fn truth_message(
    tick: u64,
    stamp_ns: u64,
    truth: Option<WeldTruthSample>,
    frame: Option<FrameTruthSample>,
) -> WeldTruthMsg {
    let t = truth.unwrap_or(WeldTruthSample {
        tip: [0.0; 3],
        s: 0.0,
        lateral: 0.0,
        wander: 0.0,
        angles: [0.0; 2],
        chassis: [0.0; 3],
    });
    WeldTruthMsg {
        seq: tick,
        stamp_ns,
        valid: u64::from(truth.is_some()),
        tip: t.tip,
        s_lateral_wander: [t.s, t.lateral, t.wander],
        angles: t.angles,
        chassis: t.chassis,
        frame_seq: frame.map_or(0, |f| f.seq),
        frame: frame.map_or([0.0; 2], |f| [f.lateral, f.range]),
    }
}

/// The frame's truth a message holds.
fn frame_truth_of(m: &WeldTruthMsg) -> Option<FrameTruthSample> {
    (m.frame_seq != 0).then_some(FrameTruthSample {
        seq: m.frame_seq,
        lateral: m.frame[0],
        range: m.frame[1],
    })
}

/// The truth a message holds.
fn truth_of(m: &WeldTruthMsg) -> Option<WeldTruthSample> {
    (m.valid == 1).then_some(WeldTruthSample {
        tip: m.tip,
        s: m.s_lateral_wander[0],
        lateral: m.s_lateral_wander[1],
        wander: m.s_lateral_wander[2],
        angles: m.angles,
        chassis: m.chassis,
    })
}

/// Estimate (simulator), before state k: the frames delivered in tick k and the tick's truth.
fn publish_frames(
    link: NonSend<SimCameraLink>,
    cameras: Query<(&SeamCamera, &CameraImage)>,
    truth: Option<Res<WeldTruth>>,
    frame_truth: Option<Res<FrameTruth>>,
    clock: Res<ControlClock>,
    safety: Res<Safety>,
) {
    let k = clock.tick;
    for (camera, image) in cameras.iter().filter(|(_, i)| i.fresh) {
        let header = CameraHeader {
            seq: image.seq,
            stamp_ns: (image.exposed as f64 * clock.dt * 1e9).round() as u64,
            exposed: image.exposed,
            delivered: k,
            width: camera.optics.width,
            height: camera.optics.height,
            stride: camera.optics.width,
            encoding: MONO8,
        };
        if let Err(message) = camera::send_pixels(&link.frames, header, &image.pixels) {
            safety.report(
                FaultCause::Link {
                    message: format!("cannot publish camera frame {}: {message}", image.seq),
                },
                &clock,
            );
        }
    }
    let message = truth_message(
        k,
        crate::stamp_ns(&clock),
        truth.and_then(|t| t.0),
        frame_truth.and_then(|t| t.0),
    );
    if let Err(e) = link.truth.send_copy(message) {
        tracing::debug!("weld truth not published: {e:?}");
    }
}

/// Sense (controller), after state k: the newest frame that came, and the truth of tick k.
fn take_frames(
    link: NonSend<CtrlCameraLink>,
    mut cameras: Query<&mut CameraImage, With<SeamCamera>>,
    mut truth: ResMut<WeldTruth>,
    mut frame_truth: ResMut<FrameTruth>,
    clock: Res<ControlClock>,
) {
    // One camera per deployment: the topic has one publisher.
    let mut image = cameras.iter_mut().next();
    if let Some(image) = image.as_mut() {
        image.fresh = false;
    }
    while let Ok(Some(frame)) = link.frames.receive() {
        let header = *frame.user_header();
        let Some(image) = image.as_mut() else { continue };
        image.pixels.clear();
        image.pixels.extend_from_slice(frame.payload());
        image.seq = header.seq;
        image.exposed = header.exposed;
        image.fresh = true;
    }
    frame_truth.0 = None;
    while let Ok(Some(m)) = link.truth.receive() {
        if m.seq <= clock.tick {
            truth.0 = truth_of(&m);
            // A frame's truth stays with its frame: the newest of those that came.
            if let Some(f) = frame_truth_of(&m) {
                frame_truth.0 = Some(f);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_truth_crosses_as_itself_and_none_as_none() {
        let t = WeldTruthSample {
            tip: [1.0, 2.0, 0.012],
            s: 0.4,
            lateral: -1.5e-4,
            wander: 2e-3,
            angles: [0.1, -0.05],
            chassis: [2.5e-3, -4e-4, 0.0831],
        };
        let f = FrameTruthSample {
            seq: 3,
            lateral: -2e-3,
            range: 0.101,
        };
        let m = truth_message(7, 7_000_000, Some(t), Some(f));
        assert_eq!((truth_of(&m), frame_truth_of(&m)), (Some(t), Some(f)));
        let m = truth_message(7, 7_000_000, None, None);
        assert_eq!((truth_of(&m), frame_truth_of(&m)), (None, None));
    }
}
