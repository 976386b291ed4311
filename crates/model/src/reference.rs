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
        let first = ConstantTwistPath::new(start, Twist::new(0.0, 0.0), d);
        let mut segments = [PathSegment {
            path: first,
            t0: 0.0,
            duration: 0.0,
        }; MAX_SEGMENTS];
        let (mut at, mut t0) = (start, 0.0);
        for (i, piece) in pieces.iter().enumerate() {
            let (twist, duration) = match *piece {
                PathPiece::Line(l) if l > 0.0 => (Twist::new(speed, 0.0), l / speed),
                PathPiece::Arc(r, a) if r > 0.0 && a != 0.0 => {
                    (Twist::new(speed, speed / r * a.signum()), a.abs() * r / speed)
                }
                _ => return None,
            };
            let path = ConstantTwistPath::new(at, twist, d);
            segments[i] = PathSegment { path, t0, duration };
            at = path.pose(duration);
            t0 += duration;
        }
        Some(Self {
            segments,
            len: pieces.len(),
        })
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
