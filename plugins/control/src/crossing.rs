//! The obstacle-crossing sequence of Fig. 2 as ECS systems: the pure machine of
//! `ferroclimb_control::crossing`, fed with the lidar, odometry, leg extensions, magnet gaps and
//! the adhesion margin of `ferroclimb_model::adhesion`; it commands the legs and, while it
//! crosses, overrides the path controller's wheel speeds (and pauses its reference while the
//! robot stands).

use ferroclimb_control::crossing::{CrossingConfig, CrossingInput, CrossingMachine, Drive, Phase};
use ferroclimb_core::{
    Safety, Tick, TickSet,
    ecs::*,
    platform::{CrossingTelemetry, OperatorReset, ReferenceClock},
    robot::{
        Body, LidarMaxRange, LidarRange, LiftLeg, LiftLegExtension, LiftLegTarget, Magnet, MagnetCommand, MagnetGap,
        PoseMeasurement, Wheel, WheelPair, WheelSpeedCommand,
    },
};
use ferroclimb_model::adhesion::{AdhesionLoad, SupportPoint, margin, weight_in_body};
use nalgebra::{Vector2, Vector3};

use crate::platform::WheelCommands;

/// Crossing settings from the scene, in ticks and metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingSettings {
    /// A lidar range at or below this is an obstacle, m.
    pub trigger_range: f64,
    /// Obstacle depth along the travel, m.
    pub obstacle_depth: f64,
    /// Wheel–obstacle clearance, m.
    pub clearance: f64,
    /// Leg extension that clears the obstacle, m.
    pub lift_height: f64,
    /// Extension tolerance, m.
    pub extension_tolerance: f64,
    /// A magnet within this of its rest gap is attached, m.
    pub gap_tolerance: f64,
    /// Ticks at rest gap that confirm adhesion.
    pub confirm_ticks: u32,
    /// Ticks a lowered pair may take to confirm.
    pub confirm_timeout: u32,
    /// Least adhesion margin that allows a lift.
    pub min_margin: f64,
    /// Forward speed while crossing, m/s.
    pub creep_speed: f64,
}

/// Runs the crossing sequence for the robot of the scene.
#[derive(Clone, Copy, Debug)]
pub struct CrossingPlugin {
    /// Thresholds and geometry.
    pub settings: CrossingSettings,
    /// Gravity in the surface frame, m/s².
    pub gravity: [f64; 3],
    /// Wheel–surface friction.
    pub friction: f64,
}

/// The machine and what the record needs of it.
#[derive(Resource, Clone, Debug)]
pub struct Crossing {
    machine: CrossingMachine,
    load: AdhesionModel,
    /// Odometry along the heading, m.
    pub travelled: f64,
    last: Option<ferroclimb_model::Pose>,
    /// Adhesion margin of the other pairs if each pair were lifted, this tick.
    pub lift_margin: [f64; 3],
    /// The margin of the pairs on the wall now (all three when none is lifted).
    pub margin_now: f64,
}

impl Crossing {
    /// Where the sequence is.
    pub fn phase(&self) -> Phase {
        self.machine.phase()
    }

    /// Obstacles crossed so far.
    pub fn crossings(&self) -> u32 {
        self.machine.crossings()
    }
}

/// What the adhesion margin needs: the weight, its centroid, friction and each pair's magnets
/// at their rest gap.
#[derive(Clone, Debug)]
struct AdhesionModel {
    gravity: Vector3<f64>,
    weight: f64,
    centroid: Vector3<f64>,
    friction: f64,
    /// Per pair, its two support points.
    pairs: [[SupportPoint; 2]; 3],
}

impl AdhesionModel {
    fn margins(&self, theta: f64) -> ([f64; 3], f64) {
        let load = AdhesionLoad {
            weight: weight_in_body(self.gravity, Vector3::z(), theta, self.weight),
            centroid: self.centroid,
        };
        // On the stack: this runs every tick.
        let of = |skip: Option<usize>| {
            let mut points = [self.pairs[0][0]; 6];
            let mut n = 0;
            for pair in (0..3).filter(|i| Some(*i) != skip) {
                for p in self.pairs[pair] {
                    points[n] = p;
                    n += 1;
                }
            }
            margin(&points[..n], &load, self.friction).min()
        };
        ([of(Some(0)), of(Some(1)), of(Some(2))], of(None))
    }
}

/// The pair a phase is about, if any.
fn phase_pair(p: Phase) -> Option<ferroclimb_control::crossing::Pair> {
    match p {
        Phase::Approach(p) | Phase::Lift(p) | Phase::Advance(p) | Phase::Lower(p) => Some(p),
        Phase::Confirm { pair, .. } => Some(pair),
        Phase::Driving | Phase::Hold { .. } => None,
    }
}

#[derive(Resource, Clone, Copy)]
struct Setup(CrossingPlugin);

impl Plugin for CrossingPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Setup(*self))
            .init_resource::<ReferenceClock>()
            .init_resource::<OperatorReset>()
            .insert_resource(CrossingTelemetry {
                phase: Phase::Driving,
                margin: f64::INFINITY,
                clear_ahead: 0.0,
            })
            .add_systems(bevy_app::Startup, init_crossing)
            .add_systems(Tick, cross_obstacles.in_set(TickSet::Actuate).after(WheelCommands));
    }
}

fn init_crossing(
    mut commands: Commands,
    setup: Res<Setup>,
    bodies: Query<&Body>,
    wheels: Query<&Wheel>,
    magnets: Query<&Magnet>,
) {
    let s = setup.0;
    let Ok(body) = bodies.single() else {
        tracing::error!("crossing: the scene has no single robot body");
        return;
    };
    let axle = |p: WheelPair| wheels.iter().find(|w| w.pair == p);
    let (Some(front), Some(middle), Some(rear)) =
        (axle(WheelPair::Front), axle(WheelPair::Middle), axle(WheelPair::Rear))
    else {
        tracing::error!("crossing: the robot needs front, middle and rear wheels");
        return;
    };
    let mut pairs = [[SupportPoint {
        at: Vector2::zeros(),
        pull: 0.0,
    }; 2]; 3];
    for m in &magnets {
        let Some(w) = wheels.iter().find(|w| w.pair == m.pair && w.side == m.side) else {
            continue;
        };
        pairs[m.pair.slot()][usize::from(m.side == ferroclimb_core::robot::Side::Right)] = SupportPoint {
            at: Vector2::new(w.axle_x, w.lateral_y),
            pull: m.pull.force(m.rest_gap),
        };
    }
    let g = Vector3::from(s.gravity);
    let (weight, centroid) = crate::adhesion::held_load(body, g);
    let config = CrossingConfig {
        axle_x: [front.axle_x, middle.axle_x, rear.axle_x],
        wheel_radius: front.radius,
        lidar_x: body.size[0] / 2.0,
        trigger_range: s.settings.trigger_range,
        obstacle_depth: s.settings.obstacle_depth,
        clearance: s.settings.clearance,
        lift_height: s.settings.lift_height,
        extension_tolerance: s.settings.extension_tolerance,
        confirm_ticks: s.settings.confirm_ticks,
        confirm_timeout: s.settings.confirm_timeout,
        min_margin: s.settings.min_margin,
        creep_speed: s.settings.creep_speed,
    };
    commands.insert_resource(Crossing {
        machine: CrossingMachine::new(config),
        load: AdhesionModel {
            gravity: g,
            weight,
            centroid,
            friction: s.friction,
            pairs,
        },
        travelled: 0.0,
        last: None,
        lift_margin: [f64::INFINITY; 3],
        margin_now: f64::INFINITY,
    });
}

/// How far the robot may drive before an obstacle begins a crossing, m: the lidar's `range`
/// less the `trigger` range; when it sees nothing, its largest range less the trigger (an
/// obstacle may stand just beyond it), and infinite if that is not known either.
pub fn clear_ahead(range: Option<f64>, max_range: Option<f64>, trigger: f64) -> f64 {
    range.or(max_range).map_or(f64::INFINITY, |r| (r - trigger).max(0.0))
}

/// A released pair's magnets engage again when its leg is within this of down, m (the
/// measured extension of a pair on the steel is a few µm).
const ENGAGE_BELOW: f64 = 0.0002;

type Inputs<'w, 's> = (
    Query<'w, 's, &'static PoseMeasurement>,
    Query<'w, 's, (&'static LidarRange, Option<&'static LidarMaxRange>)>,
    Query<'w, 's, (&'static LiftLeg, &'static LiftLegExtension, &'static mut LiftLegTarget)>,
    Query<'w, 's, (&'static Magnet, &'static MagnetGap, &'static mut MagnetCommand)>,
    Query<'w, 's, (&'static Wheel, &'static mut WheelSpeedCommand)>,
);

/// What the step writes besides set-points: the path clock, the record, the consumed reset.
type Outputs<'w> = (
    ResMut<'w, ReferenceClock>,
    ResMut<'w, CrossingTelemetry>,
    ResMut<'w, OperatorReset>,
);

/// Actuate, after the path controller's wheel speeds: one step of the machine.
fn cross_obstacles(
    crossing: Option<ResMut<Crossing>>,
    setup: Res<Setup>,
    (mut path, mut telemetry, mut operator): Outputs,
    safety: Res<Safety>,
    clock: Res<ferroclimb_core::ControlClock>,
    (poses, lidars, mut legs, mut magnets, mut wheels): Inputs,
) {
    let Some(mut c) = crossing else { return };
    let Ok(pose) = poses.single() else { return };
    let pose = pose.0;
    if let Some(last) = c.last {
        let (s, co) = pose.z.sin_cos();
        c.travelled += (pose.x - last.x) * co + (pose.y - last.y) * s;
    }
    c.last = Some(pose);
    let mut extension = [0.0; 3];
    for (leg, ext, _) in &legs {
        extension[leg.pair.slot()] = ext.0;
    }
    let mut attached = [true; 3];
    for (m, gap, _) in &magnets {
        attached[m.pair.slot()] &= gap.0 <= m.rest_gap + setup.0.settings.gap_tolerance;
    }
    let (lift_margin, now) = c.load.margins(pose.z);
    c.lift_margin = lift_margin;
    c.margin_now = match c.machine.lifted() {
        Some(p) => lift_margin[p.index()],
        None => now,
    };
    let input = CrossingInput {
        lidar: lidars.iter().find_map(|(l, _)| l.0),
        travelled: c.travelled,
        extension,
        attached,
        lift_margin,
        fault: safety.is_faulted(),
        // A hold is left only on an operator's reset, which re-checks a lift's margin.
        reset: std::mem::take(&mut operator.pending),
    };
    let before = c.machine.phase();
    let out = c.machine.step(&input);
    let after = c.machine.phase();
    if std::mem::discriminant(&before) != std::mem::discriminant(&after) || phase_pair(before) != phase_pair(after) {
        match after {
            Phase::Hold { reason, .. } => tracing::warn!(t = clock.now(), %reason, "crossing holds"),
            _ => tracing::info!(t = clock.now(), phase = ?after, travelled = c.travelled, "crossing"),
        }
    }
    for (leg, _, mut target) in &mut legs {
        target.0 = out.leg_target[leg.pair.slot()];
    }
    // The pair being lifted releases its (switchable) magnets, so the leg need not out-pull
    // them; they engage again once the leg is down, not on the way (engaged 3 mm above the
    // steel they snatch the wheels and the robot slips 5 mm, measured), and in any other phase.
    let crossing_pair = match after {
        Phase::Lift(p) | Phase::Advance(p) | Phase::Lower(p) | Phase::Confirm { pair: p, .. } => Some(p.index()),
        _ => None,
    };
    for (m, _, mut cmd) in &mut magnets {
        let i = m.pair.slot();
        let down = out.leg_target[i] == 0.0 && extension[i] <= ENGAGE_BELOW;
        cmd.engaged = crossing_pair != Some(i) || down;
    }
    match out.drive {
        Drive::Path => {}
        Drive::Creep(v) => {
            for (w, mut cmd) in &mut wheels {
                cmd.0 = v / w.radius;
            }
        }
        Drive::Stop => {
            for (_, mut cmd) in &mut wheels {
                cmd.0 = 0.0;
            }
        }
    }
    // The path waits while the robot stands; creeping moves along it at the path's speed.
    path.running = !matches!(out.drive, Drive::Stop);
    *telemetry = CrossingTelemetry {
        phase: after,
        margin: c.margin_now,
        clear_ahead: lidars.iter().next().map_or(f64::INFINITY, |(range, max)| {
            clear_ahead(range.0, max.map(|m| m.0), setup.0.settings.trigger_range)
        }),
    };
}

#[cfg(test)]
mod tests {
    use super::clear_ahead;

    /// An obstacle seen 1.2 m ahead leaves 0.9 m before a 0.3 m trigger begins its crossing;
    /// nothing seen leaves the lidar's reach less the trigger; one already within the trigger
    /// leaves nothing; without a known reach nothing limits the drive.
    #[test]
    fn the_way_clear_ahead_is_what_the_lidar_leaves_before_a_crossing() {
        assert!((clear_ahead(Some(1.2), Some(2.0), 0.3) - 0.9).abs() < 1e-12);
        assert!((clear_ahead(None, Some(2.0), 0.3) - 1.7).abs() < 1e-12);
        assert_eq!(clear_ahead(Some(0.2), Some(2.0), 0.3), 0.0);
        assert_eq!(clear_ahead(Some(f64::NAN), Some(2.0), 0.3), 0.0);
        assert_eq!(clear_ahead(None, None, 0.3), f64::INFINITY);
    }
}
