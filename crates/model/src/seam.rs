//! Weld seams on the steel: where the joint is drawn, where it really runs, and its groove.
//!
//! A seam is drawn as a polyline in the surface's unrolled coordinates (x, y), the frame the
//! platform's pose is measured in, each corner sharp or rounded by an arc tangent to both its
//! segments (a curved seam is drawn as straights joined by arcs). The plates are never fitted exactly: the real joint wanders
//! from the drawn line by a few millimetres ([`FitUp`]), smoothly, as tack-welded plates do.
//! Across the joint the steel is cut to a V groove with a root gap ([`Groove`]).
//! Arc length `s` is measured along the drawn line; the real joint at `s` is the drawn point
//! moved along the drawn line's left normal by the wander at `s`.

use nalgebra::Vector2;

use crate::noise::NoiseSource;

/// A butt joint's V groove, symmetric about the joint's centre line.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Groove {
    /// Width at the plate surface, m.
    pub width: f64,
    /// Depth from the plate surface to the root, m.
    pub depth: f64,
    /// Root gap between the plates, m (no steel there).
    pub gap: f64,
}

impl Groove {
    /// Depth below the plate surface at `across` (m, signed) from the joint's centre line;
    /// `None` in the root gap, where there is no steel.
    pub fn depth_at(&self, across: f64) -> Option<f64> {
        let (a, half_gap, half_width) = (across.abs(), self.gap / 2.0, self.width / 2.0);
        if a < half_gap {
            None
        } else if a >= half_width {
            Some(0.0)
        } else {
            Some(self.depth * (half_width - a) / (half_width - half_gap).max(f64::EPSILON))
        }
    }
}

/// How the real joint wanders from the drawn line: three seeded sine waves of falling
/// amplitude (1, 1/2, 1/4 of each other) at wavelengths λ, λ/2.7 and λ/6.1, scaled so their
/// sum never exceeds `amplitude`. Smooth, bounded and the same for one seed on every machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitUp {
    /// Largest departure from the drawn line, m.
    pub amplitude: f64,
    /// Longest wavelength, m.
    pub wavelength: f64,
    /// tan of the angle the real joint is turned off its drawn line about the seam's start
    /// (plates set down off their layout): it departs by `skew · s` besides the wander.
    pub skew: f64,
    /// Phases, rad, drawn from the seed.
    phases: [f64; 3],
}

const FIT_UP_WAVES: [(f64, f64); 3] = [(1.0, 1.0), (0.5, 2.7), (0.25, 6.1)];

impl FitUp {
    /// The wander of `amplitude` and `wavelength` drawn from `seed`.
    pub fn new(amplitude: f64, wavelength: f64, seed: u64) -> Self {
        let mut noise = NoiseSource::new(seed, 0x5EA3);
        let phases = [0; 3].map(|_| noise.uniform(0.0, std::f64::consts::TAU));
        Self {
            amplitude,
            wavelength,
            skew: 0.0,
            phases,
        }
    }

    /// The same wander on a joint turned `angle` (rad, to the drawn line's left) off it about
    /// the seam's start.
    pub fn with_skew(mut self, angle: f64) -> Self {
        self.skew = angle.tan();
        self
    }

    /// A joint that runs exactly on its drawn line.
    pub fn none() -> Self {
        Self {
            amplitude: 0.0,
            wavelength: 1.0,
            skew: 0.0,
            phases: [0.0; 3],
        }
    }

    fn scale(&self) -> f64 {
        self.amplitude / FIT_UP_WAVES.iter().map(|(a, _)| a).sum::<f64>()
    }

    /// The wander at arc length `s` (toward the drawn line's left), m, and its slope d/ds.
    pub fn at(&self, s: f64) -> (f64, f64) {
        let (mut w, mut dw) = (0.0, 0.0);
        for ((a, div), phase) in FIT_UP_WAVES.iter().zip(self.phases) {
            let k = std::f64::consts::TAU * div / self.wavelength.max(f64::EPSILON);
            let (sin, cos) = (k * s + phase).sin_cos();
            w += a * sin;
            dw += a * k * cos;
        }
        (self.scale() * w + self.skew * s, self.scale() * dw + self.skew)
    }
}

/// Where a surface point lies relative to a seam's real joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamLocation {
    /// Arc length along the drawn line of the nearest joint point, m.
    pub s: f64,
    /// Signed distance from the joint, positive to its left, m.
    pub lateral: f64,
    /// How far along the joint's tangent the point lies beyond the seam's end it is nearest,
    /// m: negative before the start, positive past the end, 0 beside the seam (`s` is clamped
    /// to the seam; `s + beyond` goes on along the end's tangent line).
    pub beyond: f64,
}

/// Why a seam cannot be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SeamError {
    /// Fewer than two points.
    TooShort,
    /// Two consecutive points coincide (segment index).
    ZeroLengthSegment(usize),
    /// Radii given for some corners but not one for each (given, corners).
    RadiiCount(usize, usize),
    /// A corner's radius is negative or not finite (point index, radius).
    BadRadius(usize, f64),
    /// The arcs rounding a segment's two ends need more than its length (segment index,
    /// length needed, length there).
    RadiusTooLarge(usize, f64, f64),
}

impl std::fmt::Display for SeamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooShort => write!(f, "fewer than two points"),
            Self::ZeroLengthSegment(i) => write!(f, "points {i} and {} coincide", i + 1),
            Self::RadiiCount(given, corners) => {
                write!(
                    f,
                    "{given} radii for {corners} corners; expected one per corner, or none"
                )
            }
            Self::BadRadius(i, r) => write!(f, "the corner at point {i} has radius {r}; expected 0 or more"),
            Self::RadiusTooLarge(i, need, there) => write!(
                f,
                "the arcs rounding segment {i} (points {i} to {}) take {need:.4} m of its {there:.4} m",
                i + 1
            ),
        }
    }
}

/// A piece of the drawn line: a straight, or an arc rounding a corner.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Piece {
    /// From `a` to `b`.
    Line { a: Vector2<f64>, b: Vector2<f64> },
    /// An arc rounding a corner.
    Arc(CornerArc),
}

/// An arc about `centre` at `radius`, from the radius vector at angle `from` (rad), turning
/// the heading by `sweep` (rad, positive to the left, counter-clockwise).
#[derive(Clone, Copy, Debug, PartialEq)]
struct CornerArc {
    centre: Vector2<f64>,
    radius: f64,
    from: f64,
    sweep: f64,
}

impl CornerArc {
    fn at(&self, u: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        let turn = self.sweep.signum();
        let (sin, cos) = (self.from + turn * u / self.radius).sin_cos();
        (
            self.centre + Vector2::new(cos, sin) * self.radius,
            Vector2::new(-sin, cos) * turn,
            turn / self.radius,
        )
    }

    fn nearest(&self, p: Vector2<f64>) -> (f64, f64) {
        let v = p - self.centre;
        let off = wrap(v.y.atan2(v.x) - (self.from + self.sweep / 2.0));
        let angle = (self.sweep.signum() * off + self.sweep.abs() / 2.0).clamp(0.0, self.sweep.abs());
        let u = angle * self.radius;
        (u, (p - self.at(u).0).norm())
    }
}

impl Piece {
    /// Point, unit tangent and signed curvature (positive turning left) at `u` (m) along it.
    fn at(&self, u: f64, length: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        match self {
            Self::Line { a, b } => {
                let tangent = (b - a) / length;
                (a + tangent * u, tangent, 0.0)
            }
            Self::Arc(arc) => arc.at(u),
        }
    }

    /// The point of this piece nearest `p`: how far along it (m) and the distance to it.
    fn nearest(&self, p: Vector2<f64>, length: f64) -> (f64, f64) {
        match self {
            Self::Line { a, b } => {
                let d = b - a;
                let u = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                (u * length, (p - (a + d * u)).norm())
            }
            Self::Arc(arc) => arc.nearest(p),
        }
    }
}

/// `a` wrapped into (−π, π].
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

/// A weld seam: its drawn polyline (corners sharp or rounded by arcs), its real joint and its
/// groove.
#[derive(Clone, Debug, PartialEq)]
pub struct Seam {
    points: Vec<Vector2<f64>>,
    /// Each interior point's corner radius, m (0: sharp).
    radii: Vec<f64>,
    pieces: Vec<Piece>,
    /// The segment each straight piece lies on, or the point whose corner an arc rounds.
    segments: Vec<Result<usize, usize>>,
    /// Arc length at each piece's start, and the end's.
    at: Vec<f64>,
    /// The groove cut along it.
    pub groove: Groove,
    /// How the real joint departs from the drawn line.
    pub fit_up: FitUp,
}

impl Seam {
    /// A seam drawn through `points` (surface coordinates, m), every corner sharp.
    pub fn new(points: Vec<Vector2<f64>>, groove: Groove, fit_up: FitUp) -> Result<Self, SeamError> {
        Self::rounded(points, Vec::new(), groove, fit_up)
    }

    /// A seam drawn through `points` with each interior point's corner rounded by an arc of
    /// its radius in `radii` (m; 0 keeps it sharp; empty: all sharp). The arc is tangent to
    /// both segments, so the drawn line turns smoothly there; it starts `r·tan(|φ|/2)` before
    /// the point, φ being the corner's turn.
    pub fn rounded(
        points: Vec<Vector2<f64>>,
        radii: Vec<f64>,
        groove: Groove,
        fit_up: FitUp,
    ) -> Result<Self, SeamError> {
        if points.len() < 2 {
            return Err(SeamError::TooShort);
        }
        let corners = points.len() - 2;
        let radii = if radii.is_empty() { vec![0.0; corners] } else { radii };
        if radii.len() != corners {
            return Err(SeamError::RadiiCount(radii.len(), corners));
        }
        let mut lengths = Vec::with_capacity(points.len() - 1);
        for (i, w) in points.windows(2).enumerate() {
            let l = (w[1] - w[0]).norm();
            if l < 1e-9 {
                return Err(SeamError::ZeroLengthSegment(i));
            }
            lengths.push(l);
        }
        // Each corner's arc, if rounded: (start, end, the arc).
        let mut arcs = Vec::with_capacity(corners);
        for (k, r) in radii.iter().enumerate() {
            let i = k + 1;
            if !(r.is_finite() && *r >= 0.0) {
                return Err(SeamError::BadRadius(i, *r));
            }
            let a = (points[i] - points[i - 1]) / lengths[i - 1];
            let b = (points[i + 1] - points[i]) / lengths[i];
            let turn = (a.x * b.y - a.y * b.x).atan2(a.dot(&b));
            arcs.push((*r > 0.0 && turn.abs() > 1e-9).then(|| {
                let tangent = r * (turn.abs() / 2.0).tan();
                let (start, end) = (points[i] - a * tangent, points[i] + b * tangent);
                let centre = start + left(a) * (r * turn.signum());
                let v = start - centre;
                (
                    tangent,
                    start,
                    end,
                    CornerArc {
                        centre,
                        radius: *r,
                        from: v.y.atan2(v.x),
                        sweep: turn,
                    },
                )
            }));
        }
        let taken = |k: Option<usize>| k.and_then(|k| arcs[k].as_ref()).map_or(0.0, |a| a.0);
        for (i, l) in lengths.iter().enumerate() {
            let need = taken(i.checked_sub(1)) + taken((i < corners).then_some(i));
            if need > *l {
                return Err(SeamError::RadiusTooLarge(i, need, *l));
            }
        }
        let (mut pieces, mut segments, mut at) = (Vec::new(), Vec::new(), vec![0.0]);
        let mut push = |piece: Piece, segment: Result<usize, usize>, length: f64| {
            if length > 1e-12 {
                at.push(at.last().expect("a start") + length);
                pieces.push(piece);
                segments.push(segment);
            }
        };
        let mut from = points[0];
        for (k, arc) in arcs.iter().enumerate() {
            let corner = points[k + 1];
            match arc {
                Some((_, start, end, arc)) => {
                    push(Piece::Line { a: from, b: *start }, Ok(k), (start - from).norm());
                    push(Piece::Arc(*arc), Err(k + 1), arc.radius * arc.sweep.abs());
                    from = *end;
                }
                None => {
                    push(Piece::Line { a: from, b: corner }, Ok(k), (corner - from).norm());
                    from = corner;
                }
            }
        }
        let last = points[points.len() - 1];
        push(Piece::Line { a: from, b: last }, Ok(corners), (last - from).norm());
        Ok(Self {
            points,
            radii,
            pieces,
            segments,
            at,
            groove,
            fit_up,
        })
    }

    /// The drawn line's points (surface coordinates, m).
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }

    /// Each interior point's corner radius, m (0: sharp).
    pub fn radii(&self) -> &[f64] {
        &self.radii
    }

    /// Length of the drawn line, m.
    pub fn length(&self) -> f64 {
        *self.at.last().expect("two points")
    }

    fn piece(&self, s: f64) -> usize {
        self.at[1..].partition_point(|end| *end < s).min(self.pieces.len() - 1)
    }

    /// The drawn line at `s` (clamped): point, unit tangent and signed curvature (1/m,
    /// positive turning left).
    fn drawn_curve(&self, s: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        let s = s.clamp(0.0, self.length());
        let i = self.piece(s);
        self.pieces[i].at(s - self.at[i], self.at[i + 1] - self.at[i])
    }

    /// The drawn line at `s` (clamped to the seam): point and unit tangent.
    pub fn drawn_at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (p, t, _) = self.drawn_curve(s);
        (p, t)
    }

    /// The segment (from point i to i + 1) whose straight holds `s` (clamped), or, where `s`
    /// is on a corner's arc, `Err` with the point it rounds.
    pub fn straight_of(&self, s: f64) -> Result<usize, usize> {
        self.segments[self.piece(s.clamp(0.0, self.length()))]
    }

    /// The drawn line's signed curvature at `s` (clamped), 1/m, positive turning left.
    pub fn curvature_at(&self, s: f64) -> f64 {
        self.drawn_curve(s).2
    }

    /// The real joint at `s` (clamped): its centre point and unit tangent.
    pub fn joint_at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (p, t, curvature) = self.drawn_curve(s);
        let n = left(t);
        let (w, dw) = self.fit_up.at(s.clamp(0.0, self.length()));
        // d/ds (p + n w) = t (1 − κ w) + n w′: on an arc the left normal turns with the line.
        let tangent = if curvature == 0.0 {
            (t + n * dw).normalize()
        } else {
            (t * (1.0 - curvature * w) + n * dw).normalize()
        };
        (p + n * w, tangent)
    }

    /// Where `p` lies relative to the real joint: the nearest joint point's `s` (Newton steps
    /// from the nearest drawn point) and the signed distance to it. Points beyond the ends
    /// project onto the end points' tangent lines.
    pub fn locate(&self, p: Vector2<f64>) -> SeamLocation {
        let mut best = (f64::INFINITY, 0.0);
        for (i, piece) in self.pieces.iter().enumerate() {
            let (u, dist) = piece.nearest(p, self.at[i + 1] - self.at[i]);
            if dist < best.0 {
                best = (dist, self.at[i] + u);
            }
        }
        let mut s = best.1;
        for _ in 0..4 {
            let (c, t) = self.joint_at(s);
            s = (s + (p - c).dot(&t)).clamp(0.0, self.length());
        }
        let (c, t) = self.joint_at(s);
        let along = (p - c).dot(&t);
        SeamLocation {
            s,
            lateral: (p - c).dot(&left(t)),
            beyond: if (s <= 0.0 && along < 0.0) || (s >= self.length() && along > 0.0) {
                along
            } else {
                0.0
            },
        }
    }
}

/// The unit vector 90° to the left of `t`.
pub fn left(t: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-t.y, t.x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn groove() -> Groove {
        Groove {
            width: 0.008,
            depth: 0.004,
            gap: 0.001,
        }
    }

    fn vertical(fit_up: FitUp) -> Seam {
        Seam::new(vec![Vector2::new(1.0, 0.5), Vector2::new(1.0, 2.5)], groove(), fit_up).unwrap()
    }

    #[test]
    fn a_groove_is_a_v_with_a_root_gap() {
        let g = groove();
        assert_eq!(g.depth_at(0.0), None);
        assert_eq!(g.depth_at(0.0004), None);
        assert_eq!(g.depth_at(0.004), Some(0.0));
        assert_eq!(g.depth_at(-0.01), Some(0.0));
        assert!((g.depth_at(0.0005).unwrap() - 0.004).abs() < 1e-12);
        assert!((g.depth_at(-0.00225).unwrap() - 0.002).abs() < 1e-12);
    }

    #[test]
    fn a_seam_refuses_fewer_than_two_distinct_points() {
        let p = Vector2::new(0.0, 0.0);
        assert_eq!(Seam::new(vec![p], groove(), FitUp::none()), Err(SeamError::TooShort));
        assert_eq!(
            Seam::new(
                vec![p, Vector2::new(1.0, 0.0), Vector2::new(1.0, 0.0)],
                groove(),
                FitUp::none()
            ),
            Err(SeamError::ZeroLengthSegment(1))
        );
    }

    #[test]
    fn the_drawn_line_is_followed_by_arc_length_round_corners() {
        let seam = Seam::new(
            vec![Vector2::new(0.0, 0.0), Vector2::new(1.0, 0.0), Vector2::new(1.0, 2.0)],
            groove(),
            FitUp::none(),
        )
        .unwrap();
        assert_eq!(seam.length(), 3.0);
        let (p, t) = seam.drawn_at(2.0);
        assert!((p - Vector2::new(1.0, 1.0)).norm() < 1e-12);
        assert!((t - Vector2::new(0.0, 1.0)).norm() < 1e-12);
        assert_eq!(seam.drawn_at(-1.0).0, Vector2::new(0.0, 0.0));
        assert_eq!(seam.drawn_at(9.0).0, Vector2::new(1.0, 2.0));
    }

    #[test]
    fn the_fit_up_is_seeded_and_bounded() {
        let (a, b) = (FitUp::new(0.003, 0.8, 1), FitUp::new(0.003, 0.8, 1));
        assert_eq!(a, b);
        assert_ne!(a, FitUp::new(0.003, 0.8, 2));
        let worst = (0..20_000).map(|i| a.at(i as f64 * 1e-4).0.abs()).fold(0.0, f64::max);
        assert!(worst <= 0.003 && worst > 0.0015, "{worst}");
    }

    /// Up 1 m, round a corner of `turn` degrees (to the left if positive) at radius `r`, on
    /// for 1.5 m.
    fn rounded(turn: f64, r: f64, fit_up: FitUp) -> Seam {
        let (sin, cos) = (90.0 + turn).to_radians().sin_cos();
        let corner = Vector2::new(0.5, 1.0);
        Seam::rounded(
            vec![Vector2::new(0.5, 0.0), corner, corner + Vector2::new(cos, sin) * 1.5],
            vec![r],
            groove(),
            fit_up,
        )
        .unwrap()
    }

    #[test]
    fn a_rounded_corner_is_an_arc_tangent_to_both_segments() {
        let seam = rounded(-30.0, 2.0, FitUp::none());
        let tangent = 2.0 * 15f64.to_radians().tan();
        let arc = 2.0 * 30f64.to_radians();
        assert!(
            (seam.length() - (2.5 - 2.0 * tangent + arc)).abs() < 1e-12,
            "{}",
            seam.length()
        );
        // The arc starts `tangent` before the corner and turns right at 1/2 m⁻¹.
        let start = 1.0 - tangent;
        assert_eq!(seam.curvature_at(start - 1e-6), 0.0);
        assert!((seam.curvature_at(start + 1e-6) + 0.5).abs() < 1e-12);
        let centre = Vector2::new(2.5, start);
        for k in 0..=10 {
            let (p, t) = seam.drawn_at(start + arc * f64::from(k) / 10.0);
            assert!(((p - centre).norm() - 2.0).abs() < 1e-12);
            assert!(
                t.dot(&(p - centre)).abs() < 1e-12,
                "the tangent is square to the radius"
            );
        }
        assert_eq!(seam.straight_of(-1.0), Ok(0));
        assert_eq!(seam.straight_of(start - 1e-6), Ok(0));
        assert_eq!(seam.straight_of(start + 1e-6), Err(1));
        assert_eq!(seam.straight_of(start + arc + 1e-6), Ok(1));
        let (end, t) = seam.drawn_at(start + arc);
        assert!((t - Vector2::new(30f64.to_radians().sin(), 30f64.to_radians().cos())).norm() < 1e-12);
        let corner = Vector2::new(0.5, 1.0);
        assert!(((end - corner).norm() - tangent).abs() < 1e-12);
    }

    #[test]
    fn a_seam_refuses_radii_that_do_not_fit() {
        let p = |x, y| Vector2::new(x, y);
        let three = vec![p(0.0, 0.0), p(0.0, 1.0), p(1.0, 1.0)];
        let build = |radii: Vec<f64>| Seam::rounded(three.clone(), radii, groove(), FitUp::none());
        assert_eq!(build(vec![1.0, 1.0]), Err(SeamError::RadiiCount(2, 1)));
        assert_eq!(build(vec![-0.1]).map(|_| ()), Err(SeamError::BadRadius(1, -0.1)));
        assert!(matches!(build(vec![f64::NAN]), Err(SeamError::BadRadius(1, r)) if r.is_nan()));
        // A right angle at radius 1 takes all of both 1 m segments; at 1.01 more.
        assert!(build(vec![1.0]).is_ok());
        assert!(
            matches!(build(vec![1.01]), Err(SeamError::RadiusTooLarge(0, need, there))
            if (need - 1.01).abs() < 1e-12 && there == 1.0)
        );
        // A zero radius is the sharp corner, bit for bit.
        assert_eq!(
            build(vec![0.0]).unwrap().locate(p(0.3, 0.8)),
            Seam::new(three.clone(), groove(), FitUp::none())
                .unwrap()
                .locate(p(0.3, 0.8))
        );
        assert_eq!(
            build(vec![-0.1]).unwrap_err().to_string(),
            "the corner at point 1 has radius -0.1; expected 0 or more"
        );
        assert_eq!(
            build(vec![1.0, 1.0]).unwrap_err().to_string(),
            "2 radii for 1 corners; expected one per corner, or none"
        );
        let text = build(vec![1.01]).unwrap_err().to_string();
        assert_eq!(
            text,
            "the arcs rounding segment 0 (points 0 to 1) take 1.0100 m of its 1.0000 m"
        );
    }

    proptest! {
        /// A rounded seam's drawn line is smooth: no jump in point or tangent anywhere, and
        /// its tangent is the derivative of its point.
        #[test]
        fn a_rounded_seam_turns_smoothly(turn in -90.0..90.0f64, r in 0.01..1.5f64, s in 0.0..2.0f64) {
            let seam = rounded(turn, r.min(0.99 / (turn.abs() / 2.0).to_radians().tan().max(1e-3)), FitUp::none());
            let s = s.min(seam.length());
            let h = 1e-7;
            let (a, b) = (seam.drawn_at((s - h).max(0.0)), seam.drawn_at((s + h).min(seam.length())));
            let span = (s + h).min(seam.length()) - (s - h).max(0.0);
            let (_, t) = seam.drawn_at(s);
            prop_assert!(((b.0 - a.0) / span - t).norm() < 1e-5);
            prop_assert!((b.1 - a.1).norm() < 1e-5);
        }

        /// On a rounded corner too, a point beside the real joint is located there, and the
        /// joint's tangent is the derivative of its point.
        #[test]
        fn locate_finds_the_joint_beside_a_point_round_an_arc(
            turn in -60.0..60.0f64, s in 0.05..2.2f64, off in -0.02..0.02f64, seed in 0..100u64,
        ) {
            let seam = rounded(turn, 1.2, FitUp::new(0.004, 0.6, seed));
            let s = s.min(seam.length() - 0.05);
            let (c, t) = seam.joint_at(s);
            let found = seam.locate(c + left(t) * off);
            prop_assert!((found.s - s).abs() < 1e-7, "{} vs {s}", found.s);
            prop_assert!((found.lateral - off).abs() < 1e-9, "{} vs {off}", found.lateral);
            let h = 1e-6;
            let numeric = (seam.joint_at(s + h).0 - seam.joint_at(s - h).0) / (2.0 * h);
            prop_assert!((numeric.normalize() - t).norm() < 1e-6);
        }
    }

    proptest! {
        /// A point placed at a known distance beside the real joint is located there.
        #[test]
        fn locate_finds_the_joint_beside_a_point(s in 0.05..1.95f64, off in -0.02..0.02f64, seed in 0..100u64) {
            let seam = vertical(FitUp::new(0.004, 0.6, seed));
            let (c, t) = seam.joint_at(s);
            let found = seam.locate(c + left(t) * off);
            prop_assert!((found.s - s).abs() < 1e-7, "{} vs {s}", found.s);
            prop_assert!((found.lateral - off).abs() < 1e-9, "{} vs {off}", found.lateral);
            prop_assert_eq!(found.beyond, 0.0);
        }

        /// A point before the start or past the end lies on the end's tangent line: `s` stops
        /// at the end, `beyond` says how far on (a torch that strikes short of the start).
        #[test]
        fn locate_goes_on_along_the_ends_tangent(e in 1e-4..0.05f64, off in -0.02..0.02f64, seed in 0..100u64, end in any::<bool>()) {
            let seam = vertical(FitUp::new(0.004, 0.6, seed));
            let (at, sign) = if end { (seam.length(), 1.0) } else { (0.0, -1.0) };
            let (c, t) = seam.joint_at(at);
            let found = seam.locate(c + t * (sign * e) + left(t) * off);
            prop_assert_eq!(found.s, at);
            prop_assert!((found.beyond - sign * e).abs() < 1e-12, "{} vs {}", found.beyond, sign * e);
            prop_assert!((found.lateral - off).abs() < 1e-12);
        }

        /// The fit-up's slope is the derivative of its wander.
        #[test]
        fn fit_up_slope_is_its_derivative(s in 0.0..3.0f64, seed in 0..100u64, skew in -0.5..0.5f64) {
            let f = FitUp::new(0.003, 0.5, seed).with_skew(skew);
            let h = 1e-6;
            let numeric = (f.at(s + h).0 - f.at(s - h).0) / (2.0 * h);
            prop_assert!((numeric - f.at(s).1).abs() < 1e-7);
        }
    }
}
