//! The welding job's control math: where the torch goes, and when the arc burns.
//!
//! - [`SeamMap`]: what the seam camera found of the joint, by arc length along the drawn
//!   line. The camera looks ahead of the torch; its readings are placed on the surface with
//!   the pose measured when the frame was exposed, and the torch reads the map when it gets
//!   there (look-ahead seam tracking).
//! - [`chassis_in_world`], [`torch_goal`], [`solve_torch`]: from the measured platform pose
//!   and a seam point to the arm's joint targets — the tip `standoff` off the plate, the torch
//!   pointing into the steel leaning by the travel angle, the camera's line across the seam.
//! - [`LiveHeight`]: the plate's height from the newest readings, for the standoff.
//! - [`ChassisTilt`] (`tilt`): the chassis's roll and pitch against that frame, from the IMU.
//! - [`JointPrefilter`]: smooth joint references (q, q̇, q̈) for the joint controllers.
//! - [`WeldMachine`]: approach → arc on → welding → end of seam → park, and the stops (out of
//!   tolerance, out of reach, seam lost) that put the arc out with their reason.
//!
//! Nothing here reads ground truth: the inputs are measurements and the drawn seam.

use ferroclimb_model::{
    PathPiece, Pose,
    arm5::{ArmGeometry, IkFailure, Joints5, TorchPose},
    reference::MAX_SEGMENTS,
    surface::Shape,
};
pub mod lane;
pub mod tilt;
pub use tilt::ChassisTilt;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

/// One point the camera found: arc length along the drawn line, the joint's distance to the
/// left of the drawn line, and the plate's height there (its departure from the nominal
/// surface), m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamPoint {
    /// s along the drawn line, m.
    pub s: f64,
    /// The joint's centre, left of the drawn line, m.
    pub lateral: f64,
    /// The plate surface's height above the nominal surface, m.
    pub height: f64,
}

/// How far across a new reading may lie from the nearest seen, m: four times the largest step
/// from one frame's reading to the next in the shipped scenes (0.07 mm, on the hull; the
/// fit-up wanders by 0.024 m a metre at most there, a joint laid 5° off its drawing by 0.09).
pub const GATE_LATERAL: f64 = 0.0003;
/// How far in height, m.
pub const GATE_HEIGHT: f64 = 0.003;
/// How much wider either gets per metre between the reading and the nearest point seen.
pub const GATE_SLOPE: f64 = 0.2;
/// Readings refused in a row after which the next is taken whatever it says: the seam really
/// went somewhere else (a step in the plates), and a map that never follows it would be worse.
pub const GATE_RUN: u32 = 5;

/// The seam as the camera found it, ordered by s, with room fixed at construction.
#[derive(Clone, Debug, Default)]
pub struct SeamMap {
    points: Vec<SeamPoint>,
    room: usize,
}

impl SeamMap {
    /// A map holding up to `room` points (the oldest half goes when it is full).
    pub fn with_room(room: usize) -> Self {
        Self {
            points: Vec::with_capacity(room.max(2)),
            room: room.max(2),
        }
    }

    /// Adds a point. A point at or behind the last (the camera moved back) replaces what lies
    /// from it on.
    pub fn insert(&mut self, p: SeamPoint) {
        if !(p.s.is_finite() && p.lateral.is_finite() && p.height.is_finite()) {
            return;
        }
        let keep = self.points.partition_point(|q| q.s < p.s);
        self.points.truncate(keep);
        if self.points.len() == self.room {
            self.points.drain(..self.room / 2);
        }
        self.points.push(p);
    }

    /// The joint at `s`, interpolated between the points around it; `None` outside what the
    /// camera has seen.
    pub fn at(&self, s: f64) -> Option<SeamPoint> {
        let (first, last) = (self.points.first()?, self.points.last()?);
        if !(first.s..=last.s).contains(&s) {
            return None;
        }
        let i = self.points.partition_point(|q| q.s < s);
        if i == 0 {
            return Some(*first);
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        let f = if b.s > a.s { (s - a.s) / (b.s - a.s) } else { 1.0 };
        Some(SeamPoint {
            s,
            lateral: a.lateral + f * (b.lateral - a.lateral),
            height: a.height + f * (b.height - a.height),
        })
    }

    /// The farthest point seen.
    pub fn last(&self) -> Option<SeamPoint> {
        self.points.last().copied()
    }

    /// The seen point nearest `s` (the first or the last outside what was seen).
    pub fn nearest(&self, s: f64) -> Option<SeamPoint> {
        self.at(s).or_else(|| {
            let (first, last) = (self.points.first()?, self.points.last()?);
            Some(if s < first.s { *first } else { *last })
        })
    }

    /// Whether a new reading `p` agrees with what was seen: within [`GATE_LATERAL`] across and
    /// [`GATE_HEIGHT`] in height of the nearest point seen, each widened by [`GATE_SLOPE`] per
    /// metre between them (a joint wanders, a plate bends, slowly). A reading that does not is
    /// not the joint: spatter against the stripe, a bead's top mistaken for plate. Anything
    /// agrees with an empty map.
    pub fn agrees(&self, p: &SeamPoint) -> bool {
        let Some(q) = self.nearest(p.s) else { return true };
        let wider = GATE_SLOPE * (p.s - q.s).abs();
        (p.lateral - q.lateral).abs() <= GATE_LATERAL + wider && (p.height - q.height).abs() <= GATE_HEIGHT + wider
    }

    /// Points held.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether nothing has been seen.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// The plate's height as the camera sees it now: the mean of the readings placed within the
/// last `window` seconds.
///
/// The map's height at the torch was placed with the chassis frame of 3 s ago (the camera's
/// lead at the travel speed); when the chassis tilts meanwhile (a lift leg raises a pair, the
/// chassis rocks on a hull) the torch, carried by the tilted chassis, stands off by the
/// change. The newest readings are placed with nearly today's frame, 30 mm ahead on a plate
/// whose height changes slowly along the seam, so the standoff follows the newest readings
/// and the lateral the map (a joint wanders within the lead; a plate's height hardly does).
#[derive(Clone, Debug, PartialEq)]
pub struct LiveHeight {
    /// The averaging window, s; 0: the map's height only.
    pub window: f64,
    readings: std::collections::VecDeque<(f64, f64)>,
    room: usize,
}

impl LiveHeight {
    /// Nothing seen yet; averaging over `window` s of a camera of `frame_rate` Hz (room for
    /// every frame of the window, fixed here: nothing is allocated per tick).
    pub fn new(window: f64, frame_rate: f64) -> Self {
        let room = ((window * frame_rate).max(0.0).ceil() as usize).saturating_add(2);
        Self {
            window,
            readings: std::collections::VecDeque::with_capacity(room),
            room,
        }
    }

    /// A reading exposed at time `t` (s), the plate's height there (m). Non-finite readings
    /// are dropped.
    pub fn push(&mut self, t: f64, height: f64) {
        if !(t.is_finite() && height.is_finite()) {
            return;
        }
        if self.readings.len() == self.room {
            self.readings.pop_front();
        }
        self.readings.push_back((t, height));
    }

    /// The mean height of the readings exposed within the window before `now`; `None` when
    /// there are none (or the window is 0).
    pub fn at(&self, now: f64) -> Option<f64> {
        if self.window <= 0.0 {
            return None;
        }
        let (n, sum) = self
            .readings
            .iter()
            .rev()
            .take_while(|(t, _)| now - t <= self.window)
            .fold((0usize, 0.0), |(n, sum), (_, h)| (n + 1, sum + h));
        (n > 0).then(|| sum / n as f64)
    }
}

/// How much lower on the steel the chassis stands than its legs say, from the camera: the
/// plate's height in the readings, taken as the chassis's and low-passed.
///
/// The legs' sink (`tilt::chassis_sink`) is geometry: the pairs on the curve. What the
/// wheels' contacts and the magnets' pull add to it is not known to the controller, yet it
/// moves the torch: on a hull the trailing torch stands where the steel's normal leans away
/// from the chassis's, so a chassis lower than thought puts the tip behind where the weld
/// thinks it along the seam (h sin of that lean). The camera measures the steel in the
/// chassis's frame; on steel of the nominal shape (the surface the wheels stand on, a
/// wall or a hull) a plate seen higher than nominal is the chassis standing lower.
///
/// What it cannot tell apart: a plate genuinely proud of its nominal surface, which is
/// taken for the chassis's height over the time constant (a slow bow of the steel, not a
/// joint's wander, which is lateral).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RideHeight {
    /// The low-pass time constant, s; 0: off (the legs' sink only).
    pub time_constant: f64,
    /// The estimate's bound either way, m.
    pub bound: f64,
    estimate: f64,
    /// When the last reading was exposed, s.
    last: Option<f64>,
    /// Readings taken.
    readings: u32,
}

impl RideHeight {
    /// Nothing seen yet: the chassis where its legs say.
    pub fn new(time_constant: f64, bound: f64) -> Self {
        Self {
            time_constant,
            bound,
            estimate: 0.0,
            last: None,
            readings: 0,
        }
    }

    /// The chassis's extra sink, m (positive: lower than its legs say).
    pub fn sink(&self) -> f64 {
        self.estimate
    }

    /// A reading exposed at `t` (s) of plate height `height` (m above the nominal surface),
    /// placed with the chassis sunk by `placed_with` (this estimate when the frame was
    /// exposed). It says the chassis stood `placed_with + height` lower; the estimate moves
    /// toward that by the time since the last reading over the time constant; until a time
    /// constant's worth of readings has come, it is their mean (a first estimate in a few
    /// frames, not a time constant's lag). Non-finite input is ignored.
    pub fn update(&mut self, t: f64, placed_with: f64, height: f64) {
        let seen = placed_with + height;
        if !(seen.is_finite() && t.is_finite()) || self.time_constant <= 0.0 {
            return;
        }
        // A reading from before the last is dropped, the clock left where it was.
        let dt = match self.last {
            Some(last) if t < last => return,
            Some(last) => t - last,
            None => 0.0,
        };
        self.last = Some(t);
        self.readings = self.readings.saturating_add(1);
        let k = (dt / self.time_constant).max(1.0 / f64::from(self.readings)).min(1.0);
        self.estimate = (self.estimate + k * (seen - self.estimate)).clamp(-self.bound, self.bound);
    }
}

/// The chassis's pose in the world from its measured surface pose (x, y, θ) and the height of
/// its geometric centre above the steel: x forward, z out of the steel. The measurement has no
/// tilt, so the chassis is taken as standing parallel to the surface.
pub fn chassis_in_world(shape: Shape, pose: Pose, height: f64) -> Isometry3<f64> {
    let rotation = shape.level(pose.x, pose.y, pose.z);
    Isometry3::from_parts(
        Translation3::from(shape.point(pose.x, pose.y, height)),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The arm's base in the chassis frame: its mount's position and yaw.
pub fn mount_in_chassis(position: [f64; 3], yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(position[0], position[1], position[2]),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// Where the torch should be, in the arm's base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorchGoal {
    /// Tip position, m.
    pub tip: Vector3<f64>,
    /// Unit torch axis, toward the steel.
    pub axis: Vector3<f64>,
    /// Unit travel direction (along the seam), for the camera's lead.
    pub travel: Vector3<f64>,
}

/// The torch goal for the seam point at surface (x, y) with plate height `height`, the seam
/// running along the surface direction `tangent`: the tip `standoff` off the plate along its
/// normal, the axis into the steel leaning toward the travel direction by `travel_angle`
/// (positive: the tip leads the torch's top, a push angle; negative: a drag angle), in the
/// frame of `base`.
pub fn torch_goal(
    shape: Shape,
    base: &Isometry3<f64>,
    at: Vector2<f64>,
    height: f64,
    tangent: Vector2<f64>,
    standoff: f64,
    travel_angle: f64,
) -> TorchGoal {
    let frame = shape.frame(at.x, at.y);
    let n = frame.column(2).into_owned();
    let travel = (frame.column(0) * tangent.x + frame.column(1) * tangent.y).normalize();
    let tip = shape.point(at.x, at.y, height + standoff);
    let (s, c) = travel_angle.sin_cos();
    let axis = -n * c + travel * s;
    let inv = base.inverse();
    TorchGoal {
        tip: inv.transform_point(&Point3::from(tip)).coords,
        axis: (inv.rotation * axis).normalize(),
        travel: (inv.rotation * travel).normalize(),
    }
}

/// Why a seam's platform path cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SeamPathError {
    /// The seam bends at this point (its index) by more than [`MAX_BEND`], rad.
    TooSharp(usize, f64),
    /// The straight between two bends (or a bend and the path's start) is this long, m, and
    /// the bends' arcs need this much of it.
    TooShort(usize, f64, f64),
    /// More bends than a preset path holds.
    TooManyPoints(usize),
    /// A rounded corner (its point's index) turns by more than [`MAX_ROUNDED_TURN`], rad, or
    /// its best arc leaves the trailing torch this far (m; 0 if not computed) off the seam,
    /// more than [`MAX_TORCH_SWING`].
    TooTight(usize, f64, f64),
}

impl std::fmt::Display for SeamPathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::TooSharp(i, a) => write!(
                f,
                "the seam bends by {:.1}° at point {i}; the platform turns at most {:.0}° at a bend",
                a.to_degrees(),
                MAX_BEND.to_degrees()
            ),
            Self::TooShort(i, have, need) => write!(
                f,
                "the straight before point {i} is {:.0} mm, and the platform's turns at its ends need {:.0} mm of it",
                have * 1e3,
                need * 1e3
            ),
            Self::TooManyPoints(n) => write!(
                f,
                "a seam of {n} points; the platform follows at most {} (its path holds {} pieces)",
                (MAX_SEGMENTS + 3) / 2,
                MAX_SEGMENTS
            ),
            Self::TooTight(i, turn, swing) => {
                write!(f, "the seam turns by {:.1}° round point {i}", turn.to_degrees())?;
                if swing > 0.0 {
                    write!(
                        f,
                        ", leaving the trailing torch {:.0} mm off it on the platform's best arc",
                        swing * 1e3
                    )?;
                }
                write!(
                    f,
                    "; the platform turns at most {:.0}° round a corner, with the torch at most {:.0} mm off",
                    MAX_ROUNDED_TURN.to_degrees(),
                    MAX_TORCH_SWING * 1e3
                )
            }
        }
    }
}

/// The sharpest bend of a seam the platform turns through, rad: the trailing torch cuts a bend
/// by about 1.5 mm per degree (with the torch 0.47 m behind the centre), and the arm takes that
/// up sideways.
pub const MAX_BEND: f64 = 20.0 * std::f64::consts::PI / 180.0;

/// How much straight a bend's arc takes from either side, per metre the torch trails the
/// chassis centre. The torch, a point of the chassis behind its wheels' axis, swings out of a
/// turn; an arc that begins earlier cuts the corner instead. The two balance at 1.4 for every
/// bend from 2° to 30° (the torch's largest distance from the drawn corner: 1.47 mm per degree
/// at 0.47 m; at 1.0, 2.05 mm per degree), computed for the centre on the path exactly.
pub const BEND_TANGENT_PER_TRAIL: f64 = 1.4;

/// The most a rounded corner of a seam turns, rad: the platform turns through a quarter turn on
/// the wall at most.
pub const MAX_ROUNDED_TURN: f64 = std::f64::consts::FRAC_PI_2;

/// The furthest the trailing torch, a point of the chassis, may be carried off a seam's corner
/// by the platform's turn, m: what a sharp bend of [`MAX_BEND`] gives (about 1.47 mm per degree),
/// which the arm takes up sideways.
pub const MAX_TORCH_SWING: f64 = 0.030;

/// Each corner's turn (positive to the left), rad, of a polyline through `points`.
pub fn corner_turns(points: &[Vector2<f64>]) -> Vec<f64> {
    let dirs: Vec<Vector2<f64>> = points.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
    dirs.windows(2)
        .map(|w| (w[0].x * w[1].y - w[0].y * w[1].x).atan2(w[0].dot(&w[1])))
        .collect()
}

/// The platform's path along a seam drawn through `points`: from `start` (a pose on the first
/// segment's line, heading along it, `offset` to its left, as the torch's offset on the chassis
/// puts the centre) along each segment's line `offset` to its left, each corner turned on the
/// arc that takes `tangents[i]` (m) of straight from either side, on past the last point by
/// `beyond` (`tangents` holds one per corner). A corner the seam rounds (`radii[i]` > 0) may
/// turn up to [`MAX_ROUNDED_TURN`], a sharp one up to [`MAX_BEND`]. The centre, ahead of the
/// trailing torch, turns before the torch gets to the corner; the arm takes up what the torch
/// would miss. Pieces for [`ferroclimb_model::PresetPath`].
pub fn seam_path(
    points: &[Vector2<f64>],
    tangents: &[f64],
    radii: &[f64],
    start: &Pose,
    offset: f64,
    beyond: f64,
) -> Result<Vec<PathPiece>, SeamPathError> {
    let n = points.len();
    // n − 1 lines and n − 2 arcs.
    if n < 2 || 2 * n - 3 > MAX_SEGMENTS {
        return Err(SeamPathError::TooManyPoints(n));
    }
    assert_eq!(tangents.len(), n - 2, "one tangent per corner");
    let dirs: Vec<Vector2<f64>> = points.windows(2).map(|w| (w[1] - w[0]).normalize()).collect();
    let lateral = |t: &Vector2<f64>| Vector2::new(-t.y, t.x) * offset;
    // Each bend: where the two offset lines meet, the turn (positive to the left) and the
    // straight its arc takes from either side.
    let mut bends = Vec::with_capacity(n.saturating_sub(2));
    for (k, turn) in corner_turns(points).into_iter().enumerate() {
        let i = k + 1;
        let rounded = radii.get(k).is_some_and(|r| *r > 0.0);
        if turn.abs() > if rounded { MAX_ROUNDED_TURN } else { MAX_BEND } {
            return Err(if rounded {
                SeamPathError::TooTight(i, turn.abs(), 0.0)
            } else {
                SeamPathError::TooSharp(i, turn.abs())
            });
        }
        let (a, b) = (dirs[i - 1], dirs[i]);
        // The offset lines through P_i: P_i + l_a + λa and P_i + l_b + μb.
        let (pa, pb) = (points[i] + lateral(&a), points[i] + lateral(&b));
        let cross = a.x * b.y - a.y * b.x;
        let corner = if cross.abs() < 1e-12 {
            pa
        } else {
            let d = pb - pa;
            pa + a * ((d.x * b.y - d.y * b.x) / cross)
        };
        // No arc for a bend too small to turn (its radius would be beyond any use).
        let tangent = tangents[k];
        let arc = (turn.abs() > 1e-6).then(|| tangent / (turn.abs() / 2.0).tan());
        bends.push((corner, turn, arc.map_or(0.0, |_| tangent), arc));
    }
    let mut pieces = Vec::with_capacity(2 * n - 3);
    let mut from = Vector2::new(start.x, start.y);
    let mut taken = 0.0;
    for (i, (corner, turn, tangent, arc)) in bends.iter().enumerate() {
        let straight = (corner - from).dot(&dirs[i]);
        if straight - taken - tangent <= 0.0 {
            return Err(SeamPathError::TooShort(i + 1, straight, taken + tangent));
        }
        pieces.push(PathPiece::Line(straight - taken - tangent));
        if let Some(radius) = arc {
            pieces.push(PathPiece::Arc(*radius, *turn));
        }
        from = *corner;
        taken = *tangent;
    }
    let last = points[n - 1] + lateral(&dirs[n - 2]);
    let straight = (last - from).dot(&dirs[n - 2]) + beyond;
    if straight - taken <= 0.0 {
        return Err(SeamPathError::TooShort(n - 1, straight, taken));
    }
    pieces.push(PathPiece::Line(straight - taken));
    Ok(pieces)
}

/// How far the trailing torch gets from a seam's corner of `turn` (rad) rounded at `radius`
/// (m, 0: sharp), with the chassis centre exactly on the platform's path that turns on the arc
/// taking `tangent` of straight either side: the torch is the chassis point `trail` behind the
/// centre and `-offset` to its left. Walks the path in 5 mm steps; m.
pub fn torch_swing(radius: f64, turn: f64, tangent: f64, trail: f64, offset: f64) -> f64 {
    use ferroclimb_model::seam::{FitUp, Groove, Seam};
    let reach = 3.0 * (tangent + radius * (turn.abs() / 2.0).tan() + trail);
    let points = vec![
        Vector2::new(-reach, 0.0),
        Vector2::zeros(),
        Vector2::new(turn.cos(), turn.sin()) * reach,
    ];
    let groove = Groove {
        width: 1.0,
        depth: 1.0,
        gap: 0.0,
    };
    let Ok(seam) = Seam::rounded(points.clone(), vec![radius], groove, FitUp::none()) else {
        return f64::INFINITY;
    };
    let start = Pose::new(-reach + trail, offset, 0.0);
    let Some(path) = seam_path(&points, &[tangent], &[radius], &start, offset, 0.0)
        .ok()
        .and_then(|pieces| ferroclimb_model::PresetPath::new(start, &pieces, 1.0, 0.0))
    else {
        return f64::INFINITY;
    };
    let steps = (path.duration() / 0.005) as usize;
    (0..steps)
        .map(|k| {
            let pose = path.at(k as f64 * 0.005).pose;
            let (sin, cos) = pose.z.sin_cos();
            let h = Vector2::new(cos, sin);
            let torch = Vector2::new(pose.x, pose.y) - h * trail - Vector2::new(-h.y, h.x) * offset;
            seam.locate(torch).lateral.abs()
        })
        .fold(0.0, f64::max)
}

/// The straight (m) the platform's arc through a rounded corner (`radius` m, `turn` rad)
/// takes from either side, chosen to keep the trailing torch nearest the seam's arc (the least
/// [`torch_swing`]), and that swing (m). The arc the seam itself takes (its tangent plus
/// the torch's trail) bounds the search: a coarse scan, then a golden section round its best;
/// the arc concentric with the seam's and the sharp bend's are candidates too.
pub fn corner_tangent(radius: f64, turn: f64, trail: f64, offset: f64) -> (f64, f64) {
    let own = radius * (turn.abs() / 2.0).tan();
    let (lo, hi) = (0.25 * own.min(trail), own + 3.0 * trail);
    let swing = |t: f64| torch_swing(radius, turn, t, trail, offset);
    const SCAN: usize = 24;
    let at = |k: usize| lo + (hi - lo) * k as f64 / SCAN as f64;
    let best = (0..=SCAN)
        .map(|k| (k, swing(at(k))))
        .fold((0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b });
    let (mut a, mut b) = (at(best.0.saturating_sub(1)), at((best.0 + 1).min(SCAN)));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (swing(c), swing(d));
    for _ in 0..24 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = swing(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = swing(d);
        }
    }
    // The best of the search, the scan, and the two obvious arcs (the seam's own, the sharp
    // bend's), so it is never worse than either.
    [(c, fc), (d, fd), (at(best.0), best.1)]
        .into_iter()
        .chain([own, BEND_TANGENT_PER_TRAIL * trail].map(|t| (t, swing(t))))
        .fold((0.0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b })
}

/// Splits a joint rate `dq` of the arm at `q` into `(rest, across)`: `across` moves the tip
/// along the unit direction `across` (the arm base's frame) only, with the torch's pitch and
/// roll still (J⁻¹ of the tip's velocity projected on it), and `rest` is what is left. At a
/// singular posture all of it is `rest`.
pub fn split_rate(arm: &ArmGeometry, q: &Joints5, dq: &Joints5, across: &Vector3<f64>) -> (Joints5, Joints5) {
    let j = arm.jacobian(q);
    let tip = j.fixed_rows::<3>(0) * dq;
    let sideways = across * across.dot(&tip);
    let task = nalgebra::Vector5::new(sideways.x, sideways.y, sideways.z, 0.0, 0.0);
    match j.lu().solve(&task).filter(|l| l.iter().all(|l| l.is_finite())) {
        Some(lateral) => (dq - lateral, lateral),
        None => (*dq, Joints5::zeros()),
    }
}

/// Joint positions that put the torch at `goal`, by damped least squares from `q_now`: the tip
/// and the torch's pitch in the arm's plane toward the goal's axis (the arm's 5 DOF set the
/// tip, the axis within the plane through the base's z and the tip, and the roll), the roll
/// turning the torch's x (the camera's lead) onto the travel direction.
pub fn solve_torch(arm: &ArmGeometry, goal: &TorchGoal, q_now: &Joints5, tolerance: f64) -> Result<Joints5, IkFailure> {
    // The arm's plane is set by the tip's azimuth, on the side the arm now reaches to.
    let reach = arm.forward(q_now);
    let sign = if (reach[0] * q_now[0].cos() + reach[1] * q_now[0].sin()) >= 0.0 {
        1.0
    } else {
        -1.0
    };
    let azimuth = (sign * goal.tip.y).atan2(sign * goal.tip.x);
    let radial = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0) * sign;
    let phi = goal.axis.dot(&radial).atan2(goal.axis.z);
    let target = TorchPose::new(goal.tip.x, goal.tip.y, goal.tip.z, phi, q_now[4]);
    let mut q = arm.inverse(&target, q_now, 0.01, tolerance)?;
    // Roll: the torch's x at q5 = 0 turned onto the travel direction about the torch axis.
    let mut at_zero = q;
    at_zero[4] = 0.0;
    let t = arm.torch_rotation(&at_zero).inverse() * goal.travel;
    let (lo, hi) = arm.limits[4];
    let roll = t.y.atan2(t.x);
    // Of the roll's turns within the limits, the one nearest the present roll.
    let tau = std::f64::consts::TAU;
    let nearest = roll + tau * ((q_now[4] - roll) / tau).round();
    q[4] = [nearest, nearest - tau, nearest + tau]
        .into_iter()
        .filter(|r| (lo..=hi).contains(r))
        .min_by(|a, b| (a - q_now[4]).abs().total_cmp(&(b - q_now[4]).abs()))
        .unwrap_or(nearest.clamp(lo, hi));
    Ok(q)
}

/// A critically damped second-order filter per joint: smooth references (q_d, q̇_d, q̈_d) for
/// the joint controllers from joint targets that move in steps (each camera frame), with each
/// joint's speed and acceleration bounded: a far goal (the robot set down beside the seam)
/// makes a long, bounded move instead of a 30 rad/s swing that the joint controllers and the
/// CNN's online learning cannot follow.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointPrefilter {
    /// Natural frequency ω, rad/s.
    pub omega: f64,
    /// Largest |q̇_d| of a joint, rad/s.
    pub speed_limit: f64,
    /// Largest |q̈_d| of a joint, rad/s².
    pub accel_limit: f64,
    /// Time constant of the low-pass on the targets' rate that is fed forward, s; 0: none
    /// ([`JointPrefilter::with_rate_feedforward`]).
    pub rate_tau: f64,
    /// The same for the part of the rate that moves the tip across the seam, s
    /// ([`JointPrefilter::with_lateral_feedforward`]; `rate_tau` unless set).
    pub lateral_tau: f64,
    q: Joints5,
    dq: Joints5,
    /// The targets' rate, low-passed (zero without feedforward or after a step): the part
    /// along the seam and off the plate, and the part across it.
    rate: Joints5,
    lateral_rate: Joints5,
}

/// A prefilter's output for one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointReference5 {
    /// q_d.
    pub q: Joints5,
    /// q̇_d.
    pub dq: Joints5,
    /// q̈_d.
    pub ddq: Joints5,
}

impl JointPrefilter {
    /// A filter at rest at `q`, its joints' speed and acceleration bounded by `speed_limit`
    /// (rad/s) and `accel_limit` (rad/s²); `f64::INFINITY` for none.
    pub fn new(omega: f64, speed_limit: f64, accel_limit: f64, q: Joints5) -> Self {
        Self {
            omega,
            speed_limit,
            accel_limit,
            rate_tau: 0.0,
            lateral_tau: 0.0,
            q,
            dq: Joints5::zeros(),
            rate: Joints5::zeros(),
            lateral_rate: Joints5::zeros(),
        }
    }

    /// Feeds the targets' rate forward, low-passed with time constant `tau` (s; 0 or less:
    /// none): q̈ = ω²(target − q) + 2ω(ṫarget − q̇), with ṫarget given by the caller each tick
    /// ([`JointPrefilter::step_with_rate`]). Without it a target moving at a steady rate (the
    /// torch's goal at the travel speed, the chassis slipping under the arm) is followed
    /// 2·rate/ω behind (67 ms at ω = 30 rad/s: 0.67 mm at 600 mm/min); with it the lag of a
    /// ramp goes to zero. The rate must be the target's smooth motion only: a step fed forward
    /// as a rate (a new camera reading moving the joint's lateral) would overshoot by a
    /// quarter. A rate beyond the speed limit is a step and is dropped.
    pub fn with_rate_feedforward(mut self, tau: f64) -> Self {
        self.rate_tau = if tau > 0.0 { tau } else { 0.0 };
        self.lateral_tau = self.rate_tau;
        self
    }

    /// Low-passes the part of the targets' rate that moves the tip across the seam over `tau`
    /// (s) instead ([`JointPrefilter::step_with_rates`]; after `with_rate_feedforward`, and only
    /// with it). The robot slipping sideways is the motion the torch must follow fastest (a
    /// slip of 1 mm in 40 ms down the hull), while along the seam the chassis's jolts fed
    /// forward fast make the travel speed uneven.
    pub fn with_lateral_feedforward(mut self, tau: f64) -> Self {
        if self.rate_tau > 0.0 {
            self.lateral_tau = tau.max(0.0);
        }
        self
    }

    /// The targets' rate the filter feeds forward now.
    pub fn target_rate(&self) -> Joints5 {
        self.rate + self.lateral_rate
    }

    /// One tick toward `target` with no rate to feed forward (the plain filter, or a fed
    /// forward rate decaying).
    pub fn step(&mut self, target: &Joints5, dt: f64) -> JointReference5 {
        self.step_with_rate(target, None, dt)
    }

    /// One tick toward `target`, which moves at `rate` (rad/s, when known): q̈ = ω²(target − q)
    /// − 2ω q̇ (+ 2ω·rate low-passed, with feedforward), bounded, semi-implicit Euler; q̇
    /// bounded by the speed limit and by the speed it can brake from before the target,
    /// relative to the target's own rate (q̈ is then what the bounds left of it, so q̈, q̇ and
    /// q stay consistent and q_d never passes a target that stands still). A small step,
    /// within the bounds, is the plain critically damped filter.
    pub fn step_with_rate(&mut self, target: &Joints5, rate: Option<&Joints5>, dt: f64) -> JointReference5 {
        self.step_with_rates(target, rate.map(|r| (*r, Joints5::zeros())).as_ref(), dt)
    }

    /// [`JointPrefilter::step_with_rate`] with the targets' rate in two parts, `(rest,
    /// lateral)`: `lateral` is low-passed over `lateral_tau`, `rest` over `rate_tau`. With
    /// the two time constants equal it is `step_with_rate` of their sum (the low-pass is
    /// linear). Both are dropped when their sum is beyond the speed limit.
    pub fn step_with_rates(
        &mut self,
        target: &Joints5,
        rates: Option<&(Joints5, Joints5)>,
        dt: f64,
    ) -> JointReference5 {
        let w = self.omega;
        let (v, a) = (self.speed_limit, self.accel_limit);
        let mut ddq = if self.rate_tau > 0.0 {
            // `r.abs() <= v` is false for a NaN: dropped too.
            let (rest, lateral) = rates
                .filter(|(r, l)| (r + l).iter().all(|r| r.abs() <= v))
                .copied()
                .unwrap_or_else(|| (Joints5::zeros(), Joints5::zeros()));
            self.rate += (rest - self.rate) * (dt / (self.rate_tau + dt));
            self.lateral_rate += (lateral - self.lateral_rate) * (dt / (self.lateral_tau + dt));
            (target - self.q) * (w * w) + (self.rate + self.lateral_rate - self.dq) * (2.0 * w)
        } else {
            (target - self.q) * (w * w) - self.dq * (2.0 * w)
        };
        let rate = self.rate + self.lateral_rate;
        for i in 0..5 {
            // max/min rather than clamp: a NaN limit must not panic. Within the bounds the
            // arithmetic is the plain filter's, bit for bit.
            let wanted = ddq[i].max(-a).min(a);
            let free = self.dq[i] + wanted * dt;
            // The speed from which braking at `a` stops at the target, after this tick's move
            // (the semi-implicit step): with the acceleration bounded, the filter would
            // otherwise overshoot a far target.
            let to_go = (target[i] - self.q[i]).abs();
            let braking = (a * dt).mul_add(a * dt, 2.0 * a * to_go).sqrt() - a * dt;
            // Relative to the target's own motion (none without feedforward: the bounds are
            // then ±cap, bit for bit), and never beyond the speed limit.
            let cap = v.min(braking);
            let dq = free
                .max(rate[i] - cap)
                .min(rate[i] + cap)
                .max(-v)
                .min(v)
                .max(self.dq[i] - a * dt)
                .min(self.dq[i] + a * dt);
            ddq[i] = if dq == free { wanted } else { (dq - self.dq[i]) / dt };
            self.dq[i] = dq;
        }
        self.q += self.dq * dt;
        JointReference5 {
            q: self.q,
            dq: self.dq,
            ddq,
        }
    }

    /// The filter's present q_d.
    pub fn position(&self) -> Joints5 {
        self.q
    }

    /// The filter's present q̇_d.
    pub fn velocity(&self) -> Joints5 {
        self.dq
    }
}

/// The integral part of a joint's position loop: the drive's proportional loop stands off its
/// target under a steady load (gravity on joint 1 when it acts across the arm's plane), so the
/// weld adds `gain · ∫(q_d − q) dt` to the target, clamped to ±`limit`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointIntegral {
    /// Integral gain, 1/s.
    pub gain: f64,
    /// Largest correction, rad.
    pub limit: f64,
    sum: Joints5,
}

impl JointIntegral {
    /// An integral at rest.
    pub fn new(gain: f64, limit: f64) -> Self {
        Self {
            gain,
            limit,
            sum: Joints5::zeros(),
        }
    }

    /// One tick: the corrected targets for `q_d` given the measured `q`.
    pub fn step(&mut self, q_d: &Joints5, q: &Joints5, dt: f64) -> Joints5 {
        let l = self.limit;
        self.sum = Joints5::from_fn(|i, _| (self.sum[i] + self.gain * (q_d[i] - q[i]) * dt).clamp(-l, l));
        q_d + self.sum
    }
}

/// The weld's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldSettings {
    /// Where on the drawn line the weld starts and ends, m.
    pub start: f64,
    /// How far before the start the torch sets off (arc off), so that the camera, which looks
    /// ahead, has seen the start by the time the torch gets there, m.
    pub run_in: f64,
    /// End, m.
    pub end: f64,
    /// Travel speed along the seam, m/s.
    pub speed: f64,
    /// Largest lateral and standoff error the arc may burn with, m.
    pub tolerance: f64,
    /// How long the torch may stay out of tolerance before the arc goes out, s.
    pub out_of_tolerance_time: f64,
    /// How long the torch must hold tolerance at the start before the arc strikes, s.
    pub settle_time: f64,
    /// How long the seam may stay unseen where the torch is before the weld stops, s.
    pub seam_loss_time: f64,
    /// How far back over the weld an arc that paused strikes again, m: the chassis moves a
    /// little while a pair lifts, and a restart on the crater leaves no gap. The torch goes
    /// back by this and by the way the settle takes at the travel speed.
    pub restart_overlap: f64,
}

/// Why a weld stopped before its end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WeldStop {
    /// The torch left the tolerance for longer than allowed (its last errors, m).
    OutOfTolerance {
        /// Lateral error, m.
        lateral: f64,
        /// Standoff error, m.
        standoff: f64,
        /// Where, s along the seam, m.
        s: f64,
    },
    /// The arm cannot put the torch on the seam (IK residual, m).
    OutOfReach {
        /// Task-space residual.
        residual: f64,
        /// Where, m.
        s: f64,
    },
    /// The camera has not seen the seam where the torch is.
    SeamLost {
        /// Where, m.
        s: f64,
    },
    /// An obstacle across the seam from `from` did not end within the hop's longest reach.
    NoFarSide {
        /// Where the obstacle starts, m.
        from: f64,
    },
}

impl std::fmt::Display for WeldStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            WeldStop::OutOfTolerance { lateral, standoff, s } => write!(
                f,
                "the torch left the tolerance at s = {s:.4} m (lateral {:.3} mm, standoff {:.3} mm)",
                lateral * 1e3,
                standoff * 1e3
            ),
            WeldStop::OutOfReach { residual, s } => write!(
                f,
                "the arm cannot reach the seam at s = {s:.4} m (inverse kinematics {:.2} mm short)",
                residual * 1e3
            ),
            WeldStop::SeamLost { s } => write!(f, "the camera lost the seam at s = {s:.4} m"),
            WeldStop::NoFarSide { from } => write!(
                f,
                "the obstacle across the seam from s = {from:.4} m has no far side the camera found"
            ),
        }
    }
}

/// Where the weld is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WeldPhase {
    /// The torch runs in along the seam to the start point; arc off.
    Approach,
    /// The torch goes onto the point where the arc is to strike, until it holds the tolerance
    /// for the settle time; arc off. With `hold` (the first strike, after a hop) the platform
    /// and the torch's target wait there; without (after a pause, from a restart's overlap
    /// back) both go on.
    Striking {
        /// The platform waits.
        hold: bool,
    },
    /// The arc burns and the torch travels along the seam.
    Welding,
    /// The platform stands (its crossing lifts or lowers a pair): arc off where the weld
    /// stopped, the torch held there, to strike again when the platform moves.
    Paused,
    /// Over an obstacle across the seam: arc off at its near side, the torch lifted over it
    /// while the platform travels on, lowered beyond its far side to strike there.
    Hopping {
        /// Where the obstacle starts along the seam, m.
        from: f64,
    },
    /// The end of the seam is welded: arc off, torch lifted, platform stopped.
    Parked,
    /// Stopped before the end: arc off, torch held, platform stopped.
    Stopped(WeldStop),
}

impl WeldPhase {
    /// A short name for the record.
    pub fn name(&self) -> &'static str {
        PHASE_NAMES[usize::from(self.code())]
    }

    /// A number for the record: the index of its name in [`PHASE_NAMES`].
    pub fn code(&self) -> u8 {
        match self {
            WeldPhase::Approach => 0,
            WeldPhase::Welding => 1,
            WeldPhase::Parked => 2,
            WeldPhase::Stopped(_) => 3,
            WeldPhase::Hopping { .. } => 4,
            WeldPhase::Paused => 5,
            WeldPhase::Striking { .. } => 6,
        }
    }

    /// Whether the weld can still go on (not parked, not stopped).
    pub fn is_live(&self) -> bool {
        !matches!(self, WeldPhase::Parked | WeldPhase::Stopped(_))
    }
}

/// The phases' names by [`WeldPhase::code`].
pub const PHASE_NAMES: [&str; 7] = [
    "approach", "welding", "parked", "stopped", "hopping", "paused", "striking",
];

/// What the machine sees in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldInputs {
    /// Tick time, s.
    pub t: f64,
    /// The torch's estimated errors against the seam (lateral, standoff), m: measured joints
    /// through the kinematics against the map's seam point; `None` where the map has none.
    pub error: Option<(f64, f64)>,
    /// How far the torch is from its goal along the seam, m (the arc strikes only on it).
    pub along: f64,
    /// The arm's inverse kinematics for the goal failed with this residual, m.
    pub unreachable: Option<f64>,
    /// The platform's path moves (no crossing phase holds it).
    pub platform_moving: bool,
    /// An obstacle across the seam ahead that the camera saw: where it starts and, once the
    /// camera has seen past it, where the seam resumes, m along the seam.
    pub obstacle: Option<(f64, Option<f64>)>,
}

/// What the machine asks for in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldOutputs {
    /// Arc on.
    pub arc: bool,
    /// Where along the seam the torch should be, m.
    pub s: f64,
    /// The platform's path may advance.
    pub travel: bool,
    /// Lift the torch off the seam by this, m (over an obstacle, parked).
    pub lift: f64,
}

/// The obstacle hop's geometry.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hop {
    /// How far from an obstacle the arc goes out and strikes again (the torch's nozzle and a
    /// margin), m.
    pub clearance: f64,
    /// How high the torch lifts over it, m.
    pub lift: f64,
    /// The longest obstacle the torch hops, m: beyond, the weld stops.
    pub longest: f64,
}

/// The weld sequence as a state machine; [`WeldMachine::step`] once per tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeldMachine {
    settings: WeldSettings,
    hop: Hop,
    park_lift: f64,
    phase: WeldPhase,
    /// Where the torch should be along the seam, m.
    s: f64,
    /// Since when the torch has been in tolerance (striking) or out of it (welding), s.
    since: Option<f64>,
    /// Since when the seam has been unseen at the torch, s.
    unseen_since: Option<f64>,
    /// Where the arc went out before a restart, m: a strike that has not come by then waits
    /// (a tolerance short of it), so a restart never leaves a gap.
    crater: Option<f64>,
    /// Since when the target has stood on the seam's end with the arc on, s.
    ending: Option<f64>,
}

/// The longest the arc burns on at the seam's end for the tip, trailing its target, to get
/// there (a crater fill), s.
pub const END_FILL_MAX: f64 = 1.0;

impl WeldMachine {
    /// A weld about to approach its start, hopping obstacles by `hop`, parking `park_lift` up.
    pub fn new(settings: WeldSettings, hop: Hop, park_lift: f64) -> Self {
        Self {
            settings,
            hop,
            park_lift,
            phase: WeldPhase::Approach,
            s: settings.start - settings.run_in,
            since: None,
            unseen_since: None,
            crater: None,
            ending: None,
        }
    }

    /// The weld's settings.
    pub fn settings(&self) -> &WeldSettings {
        &self.settings
    }

    /// The present phase.
    pub fn phase(&self) -> WeldPhase {
        self.phase
    }

    /// Where along the seam the torch should be now, m.
    pub fn s(&self) -> f64 {
        self.s
    }

    /// How far the torch is lifted off the seam now, m.
    pub fn lift(&self) -> f64 {
        self.outputs().lift
    }

    fn outputs(&self) -> WeldOutputs {
        let lift = match self.phase {
            WeldPhase::Hopping { .. } => self.hop.lift,
            WeldPhase::Parked => self.park_lift,
            _ => 0.0,
        };
        let travel = matches!(
            self.phase,
            WeldPhase::Approach
                | WeldPhase::Welding
                | WeldPhase::Hopping { .. }
                | WeldPhase::Paused
                | WeldPhase::Striking { hold: false }
        );
        WeldOutputs {
            arc: self.phase == WeldPhase::Welding,
            s: self.s,
            travel,
            lift,
        }
    }

    /// Moves the torch's target on by one tick, not past `limit`.
    fn advance(&mut self, dt: f64, limit: f64) {
        self.s = (self.s + self.settings.speed * dt).min(limit);
    }

    fn stop(&mut self, why: WeldStop) -> WeldOutputs {
        self.phase = WeldPhase::Stopped(why);
        self.outputs()
    }

    /// One tick of `dt`.
    pub fn step(&mut self, input: &WeldInputs, dt: f64) -> WeldOutputs {
        let c = self.settings;
        let within = input
            .error
            .map(|(l, h)| l.abs() <= c.tolerance && h.abs() <= c.tolerance);
        if let Some(residual) = input.unreachable
            && self.phase.is_live()
        {
            return self.stop(WeldStop::OutOfReach { residual, s: self.s });
        }
        match self.phase {
            WeldPhase::Approach => {
                let out = self.outputs();
                // The first strike stands half a tolerance short of the start and the arc goes
                // on with the tip at most half a tolerance past that: never past the start
                // (what a tip settling back onto it overshot would stay bare).
                let strike_at = c.start - c.tolerance / 2.0;
                if input.platform_moving {
                    self.advance(dt, strike_at);
                }
                if self.s >= strike_at {
                    self.phase = WeldPhase::Striking { hold: true };
                }
                return out;
            }
            WeldPhase::Striking { hold } => {
                // Standing, the torch must be on its point; travelling (the platform's crossing
                // drives on), it strikes on the seam wherever its lag along it puts it: the
                // restart began a restart's overlap back.
                // The first strike (standing short of the start) never past the start; the
                // others within a tolerance of their point.
                let placed = if self.s < c.start {
                    (-c.tolerance..=c.tolerance / 2.0).contains(&input.along)
                } else {
                    input.along.abs() <= c.tolerance
                };
                let on = within == Some(true) && (!hold || placed);
                if on && input.platform_moving {
                    let since = *self.since.get_or_insert(input.t);
                    if input.t - since >= c.settle_time {
                        self.phase = WeldPhase::Welding;
                        self.since = None;
                    }
                } else {
                    self.since = None;
                }
                if self.phase == WeldPhase::Welding {
                    self.crater = None;
                } else if !hold && input.platform_moving {
                    // The torch out of tolerance for longer than the settle (a jolt as a pair
                    // lands): the target waits on the crater, the arm reaching back to it — a
                    // tolerance short of it, as the tip runs ahead of a standing target while
                    // the platform drives on.
                    let out = self.outputs();
                    let wait = self.crater.map_or(c.end, |at| at - c.tolerance);
                    self.advance(dt, wait.max(self.s).min(c.end));
                    return out;
                }
            }
            WeldPhase::Paused => {
                if input.platform_moving {
                    // Back onto the crater and strike there, travelling (a crossing that moves
                    // the platform again does not wait for the weld): back by the overlap and
                    // the way the settle takes, so the arc strikes the overlap short of where it
                    // went out.
                    self.crater = Some(self.s);
                    self.s = (self.s - c.restart_overlap - c.speed * c.settle_time).max(c.start);
                    self.phase = WeldPhase::Striking { hold: false };
                }
            }
            WeldPhase::Hopping { from } => {
                let out = self.outputs();
                match input.obstacle {
                    // The seam resumes: lower the torch there, beyond the clearance.
                    Some((_, Some(resume))) if self.s >= resume + self.hop.clearance => {
                        self.phase = WeldPhase::Striking { hold: true };
                    }
                    _ if self.s > from + self.hop.longest => {
                        return self.stop(WeldStop::NoFarSide { from });
                    }
                    // The seam ends under it: done.
                    _ if self.s >= c.end => self.phase = WeldPhase::Parked,
                    _ => {
                        if input.platform_moving {
                            self.advance(dt, c.end);
                        }
                    }
                }
                return out;
            }
            WeldPhase::Welding => {
                // An obstacle ahead (not one the torch is already past).
                if let Some((from, end)) = input.obstacle
                    && self.s >= from - self.hop.clearance
                    && end.is_none_or(|e| self.s < e)
                {
                    self.phase = WeldPhase::Hopping { from };
                    self.since = None;
                    self.unseen_since = None;
                    return self.outputs();
                }
                if !input.platform_moving {
                    self.phase = WeldPhase::Paused;
                    self.since = None;
                    return self.outputs();
                }
                match within {
                    None => {
                        let since = *self.unseen_since.get_or_insert(input.t);
                        if input.t - since >= c.seam_loss_time {
                            return self.stop(WeldStop::SeamLost { s: self.s });
                        }
                    }
                    Some(ok) => {
                        self.unseen_since = None;
                        if ok {
                            self.since = None;
                        } else {
                            let since = *self.since.get_or_insert(input.t);
                            if input.t - since >= c.out_of_tolerance_time {
                                let (lateral, standoff) = input.error.unwrap_or_default();
                                return self.stop(WeldStop::OutOfTolerance {
                                    lateral,
                                    standoff,
                                    s: self.s,
                                });
                            }
                        }
                    }
                }
                let out = self.outputs();
                self.advance(dt, c.end);
                // The end: the arc burns on while the tip, trailing its target along the seam
                // (2.7 mm on the hull), gets there, for at most END_FILL_MAX.
                if self.s >= c.end {
                    let since = *self.ending.get_or_insert(input.t);
                    if input.along >= 0.0 || input.t - since >= END_FILL_MAX {
                        self.phase = WeldPhase::Parked;
                        self.ending = None;
                    }
                }
                return out;
            }
            WeldPhase::Parked | WeldPhase::Stopped(_) => {}
        }
        self.outputs()
    }
}

#[cfg(test)]
mod tests;
