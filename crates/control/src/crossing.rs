//! The obstacle-crossing sequence of Fig. 2 as a pure state machine.
//!
//! Driving → the lidar sees an obstacle → for the front, then the middle, then the rear pair:
//! approach it, lift the pair, advance until the pair is past it, lower it, confirm contact and
//! adhesion → Driving. Before a lift it checks the adhesion margin of the pairs left on the wall
//! (computed by the caller, `ferroclimb_model::adhesion`) and refuses to lift below the
//! threshold, going to a hold that says why. A fault always reaches the hold; a reset leaves
//! it. At most one pair is ever commanded up.
//!
//! The obstacle is tracked in the body frame from the lidar range at detection and odometry:
//! its near face is at x_n = x_lidar + D − (s − s_D), its far face at x_n + depth.

use core::fmt;

/// A wheel pair, front to rear (the crossing order).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pair {
    /// Leading pair.
    Front,
    /// Middle pair.
    Middle,
    /// Trailing pair.
    Rear,
}

impl Pair {
    /// Front, middle, rear.
    pub const ALL: [Pair; 3] = [Pair::Front, Pair::Middle, Pair::Rear];

    /// Index 0, 1, 2.
    pub fn index(self) -> usize {
        self as usize
    }

    fn next(self) -> Option<Pair> {
        match self {
            Pair::Front => Some(Pair::Middle),
            Pair::Middle => Some(Pair::Rear),
            Pair::Rear => None,
        }
    }
}

/// The geometry and thresholds of a crossing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingConfig {
    /// Axle positions along the body's forward axis, front, middle, rear, m.
    pub axle_x: [f64; 3],
    /// Wheel radius, m.
    pub wheel_radius: f64,
    /// Lidar position along the body's forward axis, m.
    pub lidar_x: f64,
    /// A lidar range at or below this is an obstacle, m.
    pub trigger_range: f64,
    /// Depth of an obstacle along the travel direction (the lidar sees only its near face), m.
    pub obstacle_depth: f64,
    /// Distance kept between a wheel and the obstacle before lifting and after passing it, m.
    pub clearance: f64,
    /// Leg extension that clears the obstacle, m.
    pub lift_height: f64,
    /// An extension within this of its target has arrived, m.
    pub extension_tolerance: f64,
    /// Ticks in a row with the pair's magnets at their rest gap that confirm adhesion.
    pub confirm_ticks: u32,
    /// Ticks a lowered pair may take to confirm before the machine holds.
    pub confirm_timeout: u32,
    /// The least adhesion margin of the pairs left on the wall that allows a lift (default 1.5).
    pub min_margin: f64,
    /// Forward speed while crossing, m/s.
    pub creep_speed: f64,
}

/// Why the machine holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HoldReason {
    /// Lifting `pair` would leave the others with margin `margin` < `threshold`.
    LowMargin {
        /// The pair that was to lift.
        pair: Pair,
        /// Margin of the pairs left on the wall.
        margin: f64,
        /// The scene's threshold.
        threshold: f64,
    },
    /// A lowered pair's magnets did not return to their rest gap.
    NoAdhesion {
        /// The pair.
        pair: Pair,
    },
    /// A fault was reported (the safe state holds everything).
    Fault,
}

impl fmt::Display for HoldReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LowMargin {
                pair,
                margin,
                threshold,
            } => write!(
                f,
                "refused to lift the {pair:?} pair: adhesion margin of the pairs left on the wall {margin:.2} < {threshold}"
            ),
            Self::NoAdhesion { pair } => write!(f, "the {pair:?} pair did not reattach after lowering"),
            Self::Fault => write!(f, "fault"),
        }
    }
}

/// Where the sequence is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// No obstacle: the path controller drives.
    Driving,
    /// Creeping towards the obstacle until `pair` is `clearance` before it.
    Approach(Pair),
    /// Stopped, lifting `pair`.
    Lift(Pair),
    /// Creeping with `pair` up until it is past the obstacle.
    Advance(Pair),
    /// Stopped, lowering `pair`.
    Lower(Pair),
    /// Stopped, waiting for `pair`'s magnets: `held` ticks at rest gap, `waited` ticks so far.
    Confirm {
        /// The lowered pair.
        pair: Pair,
        /// Ticks in a row with both magnets at their rest gap.
        held: u32,
        /// Ticks since lowering ended.
        waited: u32,
    },
    /// Stopped, legs held; a reset resumes `resume`.
    Hold {
        /// Why.
        reason: HoldReason,
        /// Where a reset continues.
        resume: Resume,
    },
}

/// Where a reset continues after a hold. A lift is re-checked (margin, other pairs down)
/// before it goes on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Resume {
    /// Driving (no crossing under way).
    Driving,
    /// Approach to `pair`.
    Approach(Pair),
    /// The lift of `pair` (it stays commanded up while held).
    Lift(Pair),
    /// Advance with `pair` up.
    Advance(Pair),
    /// Lower `pair`.
    Lower(Pair),
}

/// One tick's readings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingInput {
    /// Forward lidar range, m (None: nothing in range or no valid reading).
    pub lidar: Option<f64>,
    /// Distance travelled along the body's forward axis (odometry), m.
    pub travelled: f64,
    /// Measured leg extensions, front, middle, rear, m.
    pub extension: [f64; 3],
    /// Both magnets of the pair at their rest gap (the pair is on the wall and holding).
    pub attached: [bool; 3],
    /// Adhesion margin of the other pairs if this pair were lifted.
    pub lift_margin: [f64; 3],
    /// A fault is latched.
    pub fault: bool,
    /// An operator asked to leave the hold.
    pub reset: bool,
}

/// What the machine commands this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrossingOutput {
    /// Leg extension targets, front, middle, rear, m.
    pub leg_target: [f64; 3],
    /// What the wheels do.
    pub drive: Drive,
}

/// What the wheels do.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// The path controller's command.
    Path,
    /// Straight ahead at this speed, m/s.
    Creep(f64),
    /// Stopped.
    Stop,
}

/// The crossing state machine.
#[derive(Clone, Debug, PartialEq)]
pub struct CrossingMachine {
    config: CrossingConfig,
    phase: Phase,
    /// x_lidar + D + s_D: the near face is at this minus the distance travelled.
    anchor: Option<f64>,
    /// The distance travelled at the last step, m.
    travelled: f64,
    crossings: u32,
}

impl CrossingMachine {
    /// A machine in `Driving`.
    pub fn new(config: CrossingConfig) -> Self {
        Self {
            config,
            phase: Phase::Driving,
            anchor: None,
            travelled: 0.0,
            crossings: 0,
        }
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Obstacles crossed so far.
    pub fn crossings(&self) -> u32 {
        self.crossings
    }

    /// The pair commanded up, if any.
    pub fn lifted(&self) -> Option<Pair> {
        match self.phase {
            Phase::Lift(p) | Phase::Advance(p) => Some(p),
            Phase::Hold {
                resume: Resume::Lift(p) | Resume::Advance(p),
                ..
            } => Some(p),
            _ => None,
        }
    }

    fn near_face(&self, travelled: f64) -> Option<f64> {
        self.anchor.map(|a| a - travelled)
    }

    fn approached(&self, p: Pair, travelled: f64) -> bool {
        let c = &self.config;
        self.near_face(travelled)
            .is_some_and(|near| c.axle_x[p.index()] + c.wheel_radius + c.clearance >= near)
    }

    fn past(&self, p: Pair, travelled: f64) -> bool {
        let c = &self.config;
        self.near_face(travelled)
            .is_some_and(|near| c.axle_x[p.index()] - c.wheel_radius - c.clearance >= near + c.obstacle_depth)
    }

    /// One tick: the next phase from this tick's readings, and its commands.
    pub fn step(&mut self, input: &CrossingInput) -> CrossingOutput {
        let c = self.config;
        let s = input.travelled;
        let hold = |reason, resume| Phase::Hold { reason, resume };
        self.phase = if input.fault {
            let resume = match self.phase {
                Phase::Hold { resume, .. } => resume,
                other => resume_of(other),
            };
            hold(HoldReason::Fault, resume)
        } else {
            match self.phase {
                Phase::Driving => match input.lidar {
                    Some(d) if d <= c.trigger_range => {
                        self.anchor = Some(c.lidar_x + d + s);
                        Phase::Approach(Pair::Front)
                    }
                    _ => Phase::Driving,
                },
                Phase::Approach(p) if self.approached(p, s) => self.try_lift(p, input, Phase::Approach(p)),
                Phase::Approach(p) => Phase::Approach(p),
                Phase::Lift(p) if input.extension[p.index()] >= c.lift_height - c.extension_tolerance => {
                    Phase::Advance(p)
                }
                Phase::Lift(p) => Phase::Lift(p),
                Phase::Advance(p) if input.lift_margin[p.index()] < c.min_margin => hold(
                    HoldReason::LowMargin {
                        pair: p,
                        margin: input.lift_margin[p.index()],
                        threshold: c.min_margin,
                    },
                    Resume::Advance(p),
                ),
                Phase::Advance(p) if self.past(p, s) => Phase::Lower(p),
                Phase::Advance(p) => Phase::Advance(p),
                Phase::Lower(p) if input.extension[p.index()] <= c.extension_tolerance => Phase::Confirm {
                    pair: p,
                    held: 0,
                    waited: 0,
                },
                Phase::Lower(p) => Phase::Lower(p),
                Phase::Confirm { pair, held, waited } => {
                    let held = if input.attached[pair.index()] { held + 1 } else { 0 };
                    if held >= c.confirm_ticks {
                        match pair.next() {
                            Some(next) => Phase::Approach(next),
                            None => {
                                self.anchor = None;
                                self.crossings += 1;
                                Phase::Driving
                            }
                        }
                    } else if waited + 1 >= c.confirm_timeout {
                        hold(HoldReason::NoAdhesion { pair }, Resume::Lower(pair))
                    } else {
                        Phase::Confirm {
                            pair,
                            held,
                            waited: waited + 1,
                        }
                    }
                }
                Phase::Hold { resume, .. } if input.reset => match resume {
                    Resume::Driving => Phase::Driving,
                    Resume::Approach(p) => Phase::Approach(p),
                    Resume::Lift(p) => self.try_lift(p, input, self.phase),
                    Resume::Advance(p) => Phase::Advance(p),
                    Resume::Lower(p) => Phase::Lower(p),
                },
                held @ Phase::Hold { .. } => held,
            }
        };
        self.travelled = s;
        self.output()
    }

    /// Lift `p` if the other pairs are down and holding and their margin allows it; else wait
    /// in `waiting` or hold with the low margin.
    fn try_lift(&self, p: Pair, input: &CrossingInput, waiting: Phase) -> Phase {
        let c = &self.config;
        let others_down = Pair::ALL
            .iter()
            .filter(|q| **q != p)
            .all(|q| input.attached[q.index()] && input.extension[q.index()] <= c.extension_tolerance);
        let margin = input.lift_margin[p.index()];
        if !others_down {
            waiting
        } else if margin >= c.min_margin {
            Phase::Lift(p)
        } else {
            Phase::Hold {
                reason: HoldReason::LowMargin {
                    pair: p,
                    margin,
                    threshold: c.min_margin,
                },
                resume: match waiting {
                    Phase::Hold { resume, .. } => resume,
                    _ => Resume::Approach(p),
                },
            }
        }
    }

    /// The commands of the current phase.
    pub fn output(&self) -> CrossingOutput {
        let mut leg_target = [0.0; 3];
        if let Some(p) = self.lifted() {
            leg_target[p.index()] = self.config.lift_height;
        }
        let drive = match self.phase {
            Phase::Driving => Drive::Path,
            // Approach creeps until the pair has arrived, then stops while it waits to lift.
            Phase::Approach(p) if !self.approached(p, self.travelled) => Drive::Creep(self.config.creep_speed),
            Phase::Advance(_) => Drive::Creep(self.config.creep_speed),
            _ => Drive::Stop,
        };
        CrossingOutput { leg_target, drive }
    }
}

/// Where a reset continues when a fault interrupts `phase`.
fn resume_of(phase: Phase) -> Resume {
    match phase {
        Phase::Driving => Resume::Driving,
        Phase::Approach(p) => Resume::Approach(p),
        Phase::Lift(p) => Resume::Lift(p),
        Phase::Advance(p) => Resume::Advance(p),
        Phase::Lower(p) | Phase::Confirm { pair: p, .. } => Resume::Lower(p),
        Phase::Hold { resume, .. } => resume,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn config() -> CrossingConfig {
        CrossingConfig {
            axle_x: [0.30, 0.0, -0.30],
            wheel_radius: 0.05,
            lidar_x: 0.39,
            trigger_range: 0.30,
            obstacle_depth: 0.09,
            clearance: 0.03,
            lift_height: 0.10,
            extension_tolerance: 0.002,
            confirm_ticks: 5,
            confirm_timeout: 200,
            min_margin: 1.5,
            creep_speed: 0.05,
        }
    }

    /// A simple world: an obstacle whose near face is at `at` m along the path; legs move at
    /// 0.1 m/s; a pair is attached when its leg is down; the path drives at 0.1 m/s.
    struct World {
        at: f64,
        travelled: f64,
        extension: [f64; 3],
        margin: [f64; 3],
    }

    impl World {
        fn input(&self, c: &CrossingConfig) -> CrossingInput {
            let range = self.at - (self.travelled + c.lidar_x);
            CrossingInput {
                lidar: (0.0..=2.0).contains(&range).then_some(range),
                travelled: self.travelled,
                extension: self.extension,
                attached: self.extension.map(|e| e <= 1e-3),
                lift_margin: self.margin,
                fault: false,
                reset: false,
            }
        }

        fn apply(&mut self, out: &CrossingOutput, dt: f64) {
            for (e, t) in self.extension.iter_mut().zip(out.leg_target) {
                *e += (t - *e).clamp(-0.1 * dt, 0.1 * dt);
            }
            self.travelled += match out.drive {
                Drive::Path => 0.1 * dt,
                Drive::Creep(v) => v * dt,
                Drive::Stop => 0.0,
            };
        }
    }

    #[test]
    fn crosses_front_middle_rear_and_drives_on() {
        let c = config();
        let mut m = CrossingMachine::new(c);
        let mut w = World {
            at: 1.5,
            travelled: 0.0,
            extension: [0.0; 3],
            margin: [1.8, 3.6, 1.8],
        };
        let mut lifted_order = Vec::new();
        for _ in 0..200_000 {
            let out = m.step(&w.input(&c));
            if let Phase::Lift(p) = m.phase()
                && lifted_order.last() != Some(&p)
            {
                lifted_order.push(p);
            }
            // While a pair is up, no wheel of it may touch the obstacle's span.
            for p in Pair::ALL {
                let wheel = w.travelled + c.axle_x[p.index()];
                let over = wheel + c.wheel_radius > w.at && wheel - c.wheel_radius < w.at + c.obstacle_depth;
                assert!(!over || w.extension[p.index()] >= 0.09, "{p:?} pair hits the obstacle");
            }
            w.apply(&out, 1e-3);
            if m.crossings() == 1 && m.phase() == Phase::Driving {
                break;
            }
        }
        assert_eq!(m.crossings(), 1, "{:?}", m.phase());
        assert_eq!(lifted_order, [Pair::Front, Pair::Middle, Pair::Rear]);
    }

    #[test]
    fn refuses_to_lift_below_the_threshold_and_says_why() {
        let c = config();
        let mut m = CrossingMachine::new(c);
        let mut w = World {
            at: 1.0,
            travelled: 0.0,
            extension: [0.0; 3],
            margin: [1.1, 3.6, 1.8],
        };
        for _ in 0..100_000 {
            let out = m.step(&w.input(&c));
            w.apply(&out, 1e-3);
            if matches!(m.phase(), Phase::Hold { .. }) {
                break;
            }
        }
        let Phase::Hold { reason, .. } = m.phase() else {
            panic!("no hold: {:?}", m.phase())
        };
        assert_eq!(
            reason.to_string(),
            "refused to lift the Front pair: adhesion margin of the pairs left on the wall 1.10 < 1.5"
        );
        assert_eq!(m.output().leg_target, [0.0; 3]);
        assert_eq!(m.output().drive, Drive::Stop);
        // Stronger magnets and a reset: the crossing goes on.
        w.margin[0] = 1.8;
        let mut input = w.input(&c);
        input.reset = true;
        m.step(&input);
        assert_eq!(m.phase(), Phase::Approach(Pair::Front));
        m.step(&w.input(&c));
        assert_eq!(m.phase(), Phase::Lift(Pair::Front));
    }

    /// Random readings, one tick each.
    fn readings() -> impl Strategy<Value = CrossingInput> {
        (
            prop::option::of(0.0f64..2.0),
            0.0f64..0.01,
            prop::array::uniform3(0.0f64..0.12),
            prop::array::uniform3(any::<bool>()),
            prop::array::uniform3(0.5f64..4.0),
            prop::bool::weighted(0.05),
            prop::bool::weighted(0.1),
        )
            .prop_map(
                |(lidar, step, extension, attached, lift_margin, fault, reset)| CrossingInput {
                    lidar,
                    travelled: step, // made cumulative below
                    extension,
                    attached,
                    lift_margin,
                    fault,
                    reset,
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn invariants_hold_over_random_event_sequences(seq in prop::collection::vec(readings(), 1..400)) {
            let c = config();
            let mut m = CrossingMachine::new(c);
            let mut travelled = 0.0;
            for mut input in seq {
                travelled += input.travelled;
                input.travelled = travelled;
                let before = m.phase();
                let out = m.step(&input);
                // Never two pairs commanded up.
                prop_assert!(out.leg_target.iter().filter(|t| **t > 0.0).count() <= 1);
                // Never a lift below the threshold, nor with another pair not down.
                if let Phase::Lift(p) = m.phase()
                    && before != Phase::Lift(p)
                {
                    prop_assert!(input.lift_margin[p.index()] >= c.min_margin);
                    for q in Pair::ALL.iter().filter(|q| **q != p) {
                        prop_assert!(input.attached[q.index()] && input.extension[q.index()] <= c.extension_tolerance);
                    }
                }
                // A fault always reaches the hold, stopped.
                if input.fault {
                    let is_fault_hold = matches!(m.phase(), Phase::Hold { reason: HoldReason::Fault, .. });
                    prop_assert!(is_fault_hold);
                    prop_assert_eq!(out.drive, Drive::Stop);
                }
                // Driving commands no leg up.
                if m.phase() == Phase::Driving {
                    prop_assert_eq!(out.leg_target, [0.0; 3]);
                }
            }
            // Every state has a way out: a reset and a cooperative world bring it back to
            // driving.
            let mut w = World { at: travelled + 0.8, travelled, extension: [0.0; 3], margin: [2.0; 3] };
            // The obstacle the machine may be tracking is wherever it believes; make the world
            // agree with it when it tracks one.
            if let Some(near) = m.near_face(travelled) {
                w.at = travelled + near;
            }
            let mut out = m.output();
            let mut reached = false;
            for k in 0..400_000 {
                w.apply(&out, 1e-3);
                let mut input = w.input(&c);
                input.reset = k == 0;
                if m.phase() == Phase::Driving && k > 0 {
                    // Keep the lidar from re-triggering on the obstacle just crossed.
                    input.lidar = None;
                }
                out = m.step(&input);
                if m.phase() == Phase::Driving {
                    reached = true;
                    break;
                }
            }
            prop_assert!(reached, "stuck in {:?}", m.phase());
        }
    }
}
