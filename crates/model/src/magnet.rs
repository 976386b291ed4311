//! Pull force of a permanent magnet as a function of its air gap.

/// F(g), the attraction of a magnet to the steel surface at air gap g.
#[derive(Clone, Debug, PartialEq)]
pub enum PullCurve {
    /// F(g) = F0 / (1 + g/g0)²: a common fit for a non-contact permanent magnet.
    InverseSquare { f0: f64, g0: f64 },
    /// Measured points (gap in m, force in N), gaps strictly increasing; linear between
    /// points, held at the end values outside them.
    Table(Vec<(f64, f64)>),
}

impl PullCurve {
    /// Pull force in N at air gap `gap` (m).
    pub fn force(&self, gap: f64) -> f64 {
        match self {
            Self::InverseSquare { f0, g0 } => f0 / (1.0 + gap.max(0.0) / g0).powi(2),
            Self::Table(points) => interpolate(points, gap),
        }
    }
}

fn interpolate(points: &[(f64, f64)], x: f64) -> f64 {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return 0.0;
    };
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    let i = points.partition_point(|p| p.0 <= x);
    let ((x0, y0), (x1, y1)) = (points[i - 1], points[i]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_square_halves_near_its_knee() {
        let c = PullCurve::InverseSquare { f0: 2000.0, g0: 0.005 };
        assert_eq!(c.force(0.0), 2000.0);
        assert!((c.force(0.005) - 500.0).abs() < 1e-9);
        assert!(c.force(0.01) < c.force(0.005));
    }

    #[test]
    fn table_interpolates_and_clamps() {
        let c = PullCurve::Table(vec![(0.0, 1000.0), (0.01, 400.0), (0.02, 100.0)]);
        assert_eq!(c.force(-1.0), 1000.0);
        assert!((c.force(0.005) - 700.0).abs() < 1e-9);
        assert!((c.force(0.015) - 250.0).abs() < 1e-9);
        assert_eq!(c.force(1.0), 100.0);
    }
}
