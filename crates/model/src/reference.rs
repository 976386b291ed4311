//! Reference trajectories for the platform (§4.1 and docs/equations.md §1).

use crate::platform::{Pose, Twist};

/// The reference at one instant: desired pose q_d, command (v_d, ω_d) and v̇_d.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSample {
    /// q_d = (x_d, y_d, θ_d).
    pub pose: Pose,
    /// (v_d, ω_d).
    pub twist: Twist,
    /// v̇_d, the derivative of the desired forward speed.
    pub dv_d: f64,
}

/// The model of eq. (2) driven by constant (v_d, ω_d) with offset d from `start`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantTwistPath {
    /// Start pose of the controlled point.
    pub start: Pose,
    /// (v_d, ω_d).
    pub twist: Twist,
    /// d of the reference model, m.
    pub d: f64,
    /// sin θ0 and cos θ0, cached so evaluating the path costs one `sin_cos`.
    sin_cos_th0: (f64, f64),
}

impl ConstantTwistPath {
    /// The path from `start` under constant `twist` with offset `d`.
    pub fn new(start: Pose, twist: Twist, d: f64) -> Self {
        Self {
            start,
            twist,
            d,
            sin_cos_th0: start.z.sin_cos(),
        }
    }

    /// Closed-form solution of eq. (2) for constant (v, ω): the centre moves on a circle of
    /// radius v/ω (or a line when ω = 0) and the controlled point stays d ahead of it.
    #[inline]
    pub fn pose(&self, t: f64) -> Pose {
        let (u, d) = (self.twist, self.d);
        let (s0, c0) = self.sin_cos_th0;
        let th = self.start.z + u.omega * t;
        let (s, c) = th.sin_cos();
        // Centre C = P − d (cosθ, sinθ).
        let (cx0, cy0) = (self.start.x - d * c0, self.start.y - d * s0);
        let (cx, cy) = if u.omega.abs() < 1e-12 {
            (cx0 + u.v * t * c0, cy0 + u.v * t * s0)
        } else {
            let rho = u.v / u.omega;
            (cx0 + rho * (s - s0), cy0 + rho * (c0 - c))
        };
        Pose::new(cx + d * c, cy + d * s, th)
    }
}

/// The most segments a preset path may have.
pub const MAX_SEGMENTS: usize = 8;

/// One piece of a preset path: the platform model under a constant twist for a while.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSegment {
    /// The piece, from its start pose.
    pub path: ConstantTwistPath,
    /// When it starts, s.
    pub t0: f64,
    /// How long it lasts, s.
    pub duration: f64,
}

/// A preset path (§4.2): lines and arcs one after another at one speed, as the operator sets
/// them on the upper computer; after its end the reference stands at the end pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetPath {
    segments: [PathSegment; MAX_SEGMENTS],
    len: usize,
}

/// A piece of a preset path as the operator writes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PathPiece {
    /// Straight ahead for this length, m.
    Line(f64),
    /// An arc of this radius (m) through this angle (rad, positive to the left).
    Arc(f64, f64),
}

impl PresetPath {
    /// The path from `start` through `pieces` at `speed` (m/s), with the reference model's
    /// offset `d`; `None` with no piece, more than [`MAX_SEGMENTS`], or a speed, length or
    /// radius that is not positive.
    pub fn new(start: Pose, pieces: &[PathPiece], speed: f64, d: f64) -> Option<Self> {
        if pieces.is_empty() || pieces.len() > MAX_SEGMENTS || speed.is_nan() || speed <= 0.0 {
            return None;
        }
        let mut chain = [(Twist::new(0.0, 0.0), 0.0); MAX_SEGMENTS];
        for (slot, piece) in chain.iter_mut().zip(pieces) {
            *slot = match *piece {
                PathPiece::Line(l) if l > 0.0 => (Twist::new(speed, 0.0), l / speed),
                PathPiece::Arc(r, a) if r > 0.0 && a != 0.0 => {
                    (Twist::new(speed, speed / r * a.signum()), a.abs() * r / speed)
                }
                _ => return None,
            };
        }
        Some(Self::chained(start, 0.0, &chain[..pieces.len()], d))
    }

    /// The path from `start` at time `t0` through `pieces`, each a twist held for a duration,
    /// one after another (at most [`MAX_SEGMENTS`]).
    fn chained(start: Pose, t0: f64, pieces: &[(Twist, f64)], d: f64) -> Self {
        let mut segments = [PathSegment {
            path: ConstantTwistPath::new(start, Twist::new(0.0, 0.0), d),
            t0,
            duration: 0.0,
        }; MAX_SEGMENTS];
        let (mut at, mut t0) = (start, t0);
        for (segment, &(twist, duration)) in segments.iter_mut().zip(pieces) {
            let path = ConstantTwistPath::new(at, twist, d);
            *segment = PathSegment { path, t0, duration };
            at = path.pose(duration);
            t0 += duration;
        }
        Self {
            segments,
            len: pieces.len(),
        }
    }

    /// The segments in order.
    pub fn segments(&self) -> &[PathSegment] {
        &self.segments[..self.len]
    }

    /// How long the path takes, s.
    pub fn duration(&self) -> f64 {
        self.segments().last().map_or(0.0, |s| s.t0 + s.duration)
    }

    /// The pose at the end of the path.
    pub fn end(&self) -> Pose {
        self.segments()
            .last()
            .map_or(Pose::zeros(), |s| s.path.pose(s.duration))
    }

    /// The path moved sideways by `shift` (m, positive to the left) and turned by `turn` (rad,
    /// positive to the left) from time `t` on: the straight it is on at `t` becomes two arcs
    /// of `radius` (m), the first turning toward the shift by a, the second back by a − turn,
    /// and then the rest of that straight along the new heading; every piece after it
    /// follows, moved and turned with it. With `turn` 0 it is a lane change. Before `t` the
    /// path is dropped (the clock does not go back); after it the reference is as consistent
    /// with the platform's model as the path was: its heading turns with the arcs, ω_d = ±v/R.
    ///
    /// For a shift to the left, the lateral gained is R(1 − 2 cos a + cos turn), so
    /// cos a = (1 + cos turn − shift/R)/2 ([`lane_arcs`]); the arcs take R(2 sin a − sin turn)
    /// along the straight. `None` when `t` is not on a straight, the straight's rest is shorter
    /// than the arcs, there are no such arcs (the turn is more than the shift allows, or the
    /// shift is not below 2R), or the path would hold more than [`MAX_SEGMENTS`].
    pub fn lane_change(&self, t: f64, shift: f64, turn: f64, radius: f64) -> Option<Self> {
        let segs = self.segments();
        let i = segs.iter().position(|s| t >= s.t0 && t < s.t0 + s.duration)?;
        let on = segs[i];
        let v = on.path.twist.v;
        if on.path.twist.omega != 0.0 || v.is_nan() || v <= 0.0 {
            return None;
        }
        let (first, second, along) = lane_arcs(shift, turn, radius)?;
        let straight = (on.t0 + on.duration - t) * v;
        if straight < along {
            return None;
        }
        let arc = |angle: f64| (Twist::new(v, v / radius * angle.signum()), angle.abs() * radius / v);
        let mut pieces: Vec<(Twist, f64)> = vec![arc(first)];
        if second != 0.0 {
            pieces.push(arc(second));
        }
        // The rest of the straight, measured along the old heading.
        let rest = (straight - along) / turn.cos();
        if rest > 0.0 {
            pieces.push((on.path.twist, rest / v));
        }
        pieces.extend(segs[i + 1..].iter().map(|s| (s.path.twist, s.duration)));
        if pieces.len() > MAX_SEGMENTS {
            return None;
        }
        Some(Self::chained(on.path.pose(t - on.t0), t, &pieces, on.path.d))
    }

    /// The reference at time t: the segment's pose and twist; standing at the end after it.
    pub fn at(&self, t: f64) -> ReferenceSample {
        let segs = self.segments();
        match segs.iter().rev().find(|s| t >= s.t0) {
            Some(s) if t < s.t0 + s.duration => ReferenceSample {
                pose: s.path.pose(t - s.t0),
                twist: s.path.twist,
                dv_d: 0.0,
            },
            Some(_) if t >= self.duration() => ReferenceSample {
                pose: self.end(),
                twist: Twist::new(0.0, 0.0),
                dv_d: 0.0,
            },
            // Before the start (t < 0): the start.
            _ => ReferenceSample {
                pose: segs[0].path.pose(0.0),
                twist: segs[0].path.twist,
                dv_d: 0.0,
            },
        }
    }
}

/// The two arcs of radius `radius` (m) that move a straight over by `shift` (m, positive to
/// the left) and turn it by `turn` (rad, positive to the left): their signed angles (the
/// second 0 when one arc does it) and how far along the old straight they take, m. `None`
/// when no such pair exists: a shift of 0 or not below 2R, or a turn toward the shift of
/// more than acos(1 − |shift|/R), which one arc would already overshoot.
///
/// For a shift to the left the first arc turns left by a, the second right by a − turn: the
/// lateral gained is R(1 − cos a) + R(cos turn − cos a), so
/// cos a = (1 + cos turn − shift/R)/2, and the length along is R(2 sin a − sin turn).
/// A shift to the right is its mirror.
pub fn lane_arcs(shift: f64, turn: f64, radius: f64) -> Option<(f64, f64, f64)> {
    if radius.is_nan() || radius <= 0.0 || !shift.is_finite() || !turn.is_finite() || shift == 0.0 {
        return None;
    }
    // Mirrored to a shift to the left.
    let side = shift.signum();
    let (shift, turn) = (shift.abs(), turn * side);
    let cos_a = (1.0 + turn.cos() - shift / radius) / 2.0;
    if !(-1.0..1.0).contains(&cos_a) || turn.abs() >= std::f64::consts::FRAC_PI_2 {
        return None;
    }
    let a = cos_a.acos();
    let b = turn - a;
    // The second arc must turn back (or not at all): a turn of more than the first arc's
    // angle has no pair of arcs of this radius.
    if b > 1e-12 {
        return None;
    }
    let along = radius * (2.0 * a.sin() - turn.sin());
    Some((side * a, side * b.min(0.0), along))
}

/// A reference trajectory, evaluated in closed form.
// A preset path is stored inline (about 0.7 KiB) so the reference stays `Copy` and a tick never
// allocates; there is one per controller.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReferenceTrajectory {
    /// The platform model under constant (v_d, ω_d): the reference the controller can
    /// actually converge on.
    Consistent(ConstantTwistPath),
    /// The paper's printed reference x_d = cos t, y_d = sin t, θ_d = t with the given
    /// (v_d, ω_d); kept for comparison, it is inconsistent with v_d = 1.5, ω_d = 1.
    Literal { twist: Twist },
    /// A preset path of lines and arcs at one speed (§4.2).
    Preset(PresetPath),
}

impl ReferenceTrajectory {
    /// The reference at time t.
    pub fn at(&self, t: f64) -> ReferenceSample {
        match *self {
            Self::Consistent(path) => ReferenceSample {
                pose: path.pose(t),
                twist: path.twist,
                dv_d: 0.0,
            },
            Self::Literal { twist } => ReferenceSample {
                pose: Pose::new(t.cos(), t.sin(), t),
                twist,
                dv_d: 0.0,
            },
            Self::Preset(path) => path.at(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{platform::kinematics, rk4_step};

    #[test]
    fn consistent_reference_matches_the_paper_closed_form() {
        // docs/equations.md §1: x_d = 1 + 1.5 sin t + d (cos t − 1), y_d = 1.5 (1 − cos t) + d sin t.
        let d = 0.025;
        let r = ReferenceTrajectory::Consistent(ConstantTwistPath::new(
            Pose::new(1.0, 0.0, 0.0),
            Twist::new(1.5, 1.0),
            d,
        ));
        for t in [0.0, 0.3, 1.7, 5.0, 9.99] {
            let p = r.at(t).pose;
            let x = 1.0 + 1.5 * t.sin() + d * (t.cos() - 1.0);
            let y = 1.5 * (1.0 - t.cos()) + d * t.sin();
            assert!((p.x - x).abs() < 1e-12 && (p.y - y).abs() < 1e-12 && (p.z - t).abs() < 1e-12);
        }
    }

    #[test]
    fn a_preset_path_is_continuous_follows_its_pieces_and_stops_at_its_end() {
        use std::f64::consts::FRAC_PI_2;
        let start = Pose::new(1.0, 1.0, FRAC_PI_2);
        let pieces = [
            PathPiece::Line(0.3),
            PathPiece::Arc(0.4, -FRAC_PI_2),
            PathPiece::Line(0.2),
        ];
        let v = 0.7 / 60.0;
        let p = PresetPath::new(start, &pieces, v, 0.0).unwrap();
        let length = 0.3 + 0.4 * FRAC_PI_2 + 0.2;
        assert!((p.duration() - length / v).abs() < 1e-9);
        // Up 0.3, a right quarter turn of radius 0.4, then 0.2 to the right.
        let end = p.end();
        assert!(
            (end.x - 1.6).abs() < 1e-12 && (end.y - 1.7).abs() < 1e-12 && end.z.abs() < 1e-12,
            "{end:?}"
        );
        let mut last = p.at(0.0).pose;
        for k in 1..=2000 {
            let q = p.at(k as f64 * p.duration() / 2000.0).pose;
            assert!(((q.x - last.x).powi(2) + (q.y - last.y).powi(2)).sqrt() <= 1.01 * length / 2000.0);
            last = q;
        }
        let after = p.at(p.duration() + 5.0);
        assert_eq!(after.pose, end);
        assert_eq!(after.twist, Twist::new(0.0, 0.0));
        assert!(PresetPath::new(start, &[], v, 0.0).is_none());
        assert!(PresetPath::new(start, &[PathPiece::Arc(0.0, 1.0)], v, 0.0).is_none());
    }

    #[test]
    fn a_lane_change_moves_the_rest_of_the_path_over_as_a_whole() {
        use std::f64::consts::FRAC_PI_2;
        let start = Pose::new(0.5, 0.2, FRAC_PI_2);
        let pieces = [PathPiece::Line(1.5), PathPiece::Arc(3.0, -0.35), PathPiece::Line(1.0)];
        let v = 0.01;
        let p = PresetPath::new(start, &pieces, v, 0.02).unwrap();
        let (t, shift, r) = (40.0, 0.025, 8.0);
        let q = p.lane_change(t, shift, 0.0, r).unwrap();
        assert_eq!(q.segments().len(), 5);
        // Where it starts, nothing moved.
        assert!((q.at(t).pose - p.at(t).pose).norm() < 1e-12);
        // Up the wall the path is to the left: x smaller by the shift, heading the same.
        let alpha = (1.0 - shift / (2.0 * r)).acos();
        let lane = 2.0 * r * alpha / v;
        let after = q.at(t + lane).pose;
        let before = p.at(t + 2.0 * r * alpha.sin() / v).pose;
        assert!((after.x - (before.x - shift)).abs() < 1e-9, "{after:?} {before:?}");
        assert!((after.y - before.y).abs() < 1e-9 && (after.z - before.z).abs() < 1e-12);
        // The end: moved over by the shift along the first straight's left, later by the
        // lane's extra time.
        let extra = (2.0 * r * alpha - 2.0 * r * alpha.sin()) / v;
        assert!((q.duration() - p.duration() - extra).abs() < 1e-9);
        let (e0, e1) = (p.end(), q.end());
        assert!((e1.x - (e0.x - shift)).abs() < 1e-9 && (e1.y - e0.y).abs() < 1e-9 && (e1.z - e0.z).abs() < 1e-12);
        // On an arc, too near a straight's end, or too far for the radius: refused.
        assert!(q.lane_change(p.segments()[1].t0 + 1.0, shift, 0.0, r).is_none());
        assert!(p.lane_change(149.0, shift, 0.0, r).is_none());
        assert!(p.lane_change(t, 17.0, 0.0, r).is_none());
        assert!(p.lane_change(t, 0.0, 0.0, r).is_none());
        assert!(p.lane_change(t, f64::NAN, 0.0, r).is_none());
    }

    proptest::proptest! {
        /// A changed lane is a reference the platform can follow: it is the model of eq. (2)
        /// under its own (v_d, ω_d), without a jump in pose, and its arcs end moved over by the
        /// shift and turned by the turn.
        #[test]
        fn a_lane_change_obeys_the_model_and_ends_where_it_was_asked(
            shift in -0.06..0.06f64,
            turn in -0.1..0.1f64,
            r in 2.0..20.0f64,
            t in 0.0..60.0f64,
            th in -3.0..3.0f64,
        ) {
            proptest::prop_assume!(shift.abs() > 1e-4);
            let start = Pose::new(0.1, -0.3, th);
            let v = 0.02;
            let p = PresetPath::new(start, &[PathPiece::Line(3.0), PathPiece::Arc(2.0, 0.3)], v, 0.03).unwrap();
            let Some((a, b, along)) = lane_arcs(shift, turn, r) else {
                // No pair of arcs only for a turn toward the shift that one arc overshoots.
                proptest::prop_assert!(turn * shift > 0.0 && turn.abs() > (1.0 - shift.abs() / r).acos() - 1e-9);
                return Ok(());
            };
            proptest::prop_assert!((a + b - turn).abs() < 1e-12 && a * shift > 0.0 && b * shift <= 0.0);
            let Some(q) = p.lane_change(t, shift, turn, r) else {
                // Refused only when the straight's rest is too short for it.
                proptest::prop_assert!(3.0 - t * v < along);
                return Ok(());
            };
            // No jump where it starts, nor between its pieces; each piece is the model
            // under its own twist.
            proptest::prop_assert!((q.at(t).pose - p.at(t).pose).norm() < 1e-12);
            let segs = q.segments();
            for (k, seg) in segs.iter().enumerate() {
                let n = 200;
                let h = seg.duration / n as f64;
                let mut x = seg.path.pose(0.0);
                for m in 0..n {
                    x = rk4_step(|_, y| kinematics(y, seg.path.twist, 0.03), m as f64 * h, &x, h);
                }
                let end = seg.path.pose(seg.duration);
                proptest::prop_assert!((x - end).norm() < 1e-9, "piece {k}: {x:?} vs {end:?}");
                if let Some(next) = segs.get(k + 1) {
                    proptest::prop_assert!((next.path.pose(0.0) - end).norm() < 1e-12);
                    proptest::prop_assert!((next.t0 - seg.t0 - seg.duration).abs() < 1e-9);
                }
            }
            // Where the arcs end: the centre (d behind the controlled point) `along` on,
            // `shift` over, turned by `turn`.
            let arcs = (a.abs() + b.abs()) * r / v;
            let (from, to) = (q.at(t).pose, q.at(t + arcs - 1e-9).pose);
            let (fwd, left) = ((th.cos(), th.sin()), (-th.sin(), th.cos()));
            let centre = |p: Pose| (p.x - 0.03 * p.z.cos(), p.y - 0.03 * p.z.sin());
            let (c0, c1) = (centre(from), centre(to));
            let (dx, dy) = (c1.0 - c0.0, c1.1 - c0.1);
            proptest::prop_assert!((dx * fwd.0 + dy * fwd.1 - along).abs() < 1e-6);
            proptest::prop_assert!((dx * left.0 + dy * left.1 - shift).abs() < 1e-6);
            proptest::prop_assert!((to.z - from.z - turn).abs() < 1e-6);
            if turn == 0.0 {
                let (e0, e1) = (p.end(), q.end());
                proptest::prop_assert!((e1.x - e0.x - shift * left.0).abs() < 1e-9);
                proptest::prop_assert!((e1.y - e0.y - shift * left.1).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn consistent_reference_obeys_the_model() {
        for twist in [Twist::new(1.5, 1.0), Twist::new(0.7, 0.0), Twist::new(-0.3, 2.0)] {
            let start = Pose::new(0.2, -0.4, 0.9);
            let r = ReferenceTrajectory::Consistent(ConstantTwistPath::new(start, twist, 0.05));
            let (h, mut q) = (1e-3, start);
            for k in 0..2000 {
                q = rk4_step(|_, x| kinematics(x, twist, 0.05), k as f64 * h, &q, h);
            }
            assert!((q - r.at(2.0).pose).norm() < 1e-10, "{twist:?}");
        }
    }
}
