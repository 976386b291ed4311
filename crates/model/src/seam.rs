//! Weld seams on the steel: where the joint is drawn, where it really runs, and its groove.
//!
//! A seam is drawn as a polyline in the surface's unrolled coordinates (x, y), the frame the
//! platform's pose is measured in. The plates are never fitted exactly: the real joint wanders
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SeamError {
    /// Fewer than two points.
    TooShort,
    /// Two consecutive points coincide (segment index).
    ZeroLengthSegment(usize),
}

/// A weld seam: its drawn polyline, its real joint and its groove.
#[derive(Clone, Debug, PartialEq)]
pub struct Seam {
    points: Vec<Vector2<f64>>,
    /// Arc length at each point.
    at: Vec<f64>,
    /// The groove cut along it.
    pub groove: Groove,
    /// How the real joint departs from the drawn line.
    pub fit_up: FitUp,
}

impl Seam {
    /// A seam drawn through `points` (surface coordinates, m).
    pub fn new(points: Vec<Vector2<f64>>, groove: Groove, fit_up: FitUp) -> Result<Self, SeamError> {
        if points.len() < 2 {
            return Err(SeamError::TooShort);
        }
        let mut at = vec![0.0];
        for (i, w) in points.windows(2).enumerate() {
            let l = (w[1] - w[0]).norm();
            if l < 1e-9 {
                return Err(SeamError::ZeroLengthSegment(i));
            }
            at.push(at[i] + l);
        }
        Ok(Self {
            points,
            at,
            groove,
            fit_up,
        })
    }

    /// The drawn line's points (surface coordinates, m).
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points
    }

    /// Length of the drawn line, m.
    pub fn length(&self) -> f64 {
        *self.at.last().expect("two points")
    }

    fn segment(&self, s: f64) -> usize {
        self.at[1..].partition_point(|end| *end < s).min(self.points.len() - 2)
    }

    /// The drawn line at `s` (clamped to the seam): point and unit tangent.
    pub fn drawn_at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let s = s.clamp(0.0, self.length());
        let i = self.segment(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let tangent = (b - a) / (self.at[i + 1] - self.at[i]);
        (a + tangent * (s - self.at[i]), tangent)
    }

    /// The real joint at `s` (clamped): its centre point and unit tangent.
    pub fn joint_at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (p, t) = self.drawn_at(s);
        let n = left(t);
        let (w, dw) = self.fit_up.at(s.clamp(0.0, self.length()));
        let tangent = (t + n * dw).normalize();
        (p + n * w, tangent)
    }

    /// Where `p` lies relative to the real joint: the nearest joint point's `s` (Newton steps
    /// from the nearest drawn point) and the signed distance to it. Points beyond the ends
    /// project onto the end points' tangent lines.
    pub fn locate(&self, p: Vector2<f64>) -> SeamLocation {
        let mut best = (f64::INFINITY, 0.0);
        for (i, w) in self.points.windows(2).enumerate() {
            let d = w[1] - w[0];
            let u = ((p - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            let dist = (p - (w[0] + d * u)).norm();
            if dist < best.0 {
                best = (dist, self.at[i] + u * (self.at[i + 1] - self.at[i]));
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
