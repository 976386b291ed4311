//! The steel surface's unrolled coordinates: a point (x, y) on the surface and a height h above
//! it, to and from 3-D. A plane is z = 0 with (x, y) its own; a cylindrical hull of radius R
//! has its axis along y through (0, ·, −R), x the arc length around it from the top line and h
//! the distance outward from the steel. These are the coordinates the platform's pose and the
//! seams are given in.

use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The shape of the steel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// The plane z = 0, normal +z.
    Plane,
    /// A cylinder of this radius, m, axis along y through (0, ·, −radius).
    Cylinder {
        /// Radius, m.
        radius: f64,
    },
}

impl Shape {
    /// The 3-D point `h` above the surface point (x, y).
    pub fn point(self, x: f64, y: f64, h: f64) -> Vector3<f64> {
        match self {
            Shape::Plane => Vector3::new(x, y, h),
            Shape::Cylinder { radius } => {
                let (s, c) = (x / radius).sin_cos();
                Vector3::new((radius + h) * s, y, (radius + h) * c - radius)
            }
        }
    }

    /// The surface's frame at (x, y): columns are the unit directions of +x (around), +y and
    /// the outward normal.
    pub fn frame(self, x: f64, _y: f64) -> Matrix3<f64> {
        match self {
            Shape::Plane => Matrix3::identity(),
            Shape::Cylinder { radius } => {
                let (s, c) = (x / radius).sin_cos();
                Matrix3::from_columns(&[Vector3::new(c, 0.0, -s), Vector3::y(), Vector3::new(s, 0.0, c)])
            }
        }
    }

    /// The surface's normal curvature along the surface direction of `heading` (rad from +x):
    /// how fast it curves away from its tangent plane that way, 1/m (a cylinder's around its
    /// axis, x, is 1/radius; along it, y, none).
    pub fn curvature_along(self, heading: f64) -> f64 {
        match self {
            Shape::Plane => 0.0,
            Shape::Cylinder { radius } => heading.cos().powi(2) / radius,
        }
    }

    /// The surface coordinates (x, y) and height h of a 3-D point.
    pub fn unroll(self, p: &Vector3<f64>) -> (f64, f64, f64) {
        match self {
            Shape::Plane => (p.x, p.y, p.z),
            Shape::Cylinder { radius } => {
                let (a, b) = (p.x, p.z + radius);
                (radius * a.atan2(b), p.y, a.hypot(b) - radius)
            }
        }
    }
}

/// How a body stands on the steel (`Shape::stance`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stance {
    /// The surface point under its origin (x, y) and the origin's height above the steel, m.
    pub at: [f64; 3],
    /// The heading of its forward axis (+x) in the tangent plane there, rad from the surface's
    /// +x.
    pub heading: f64,
    /// Its turn away from the frame standing parallel to the steel at that point and heading
    /// (x forward, z out of the steel), as a rotation vector in that frame, rad: x its roll, y
    /// its pitch, z what little yaw is left (second order in roll and pitch).
    pub tilt: Vector3<f64>,
}

impl Shape {
    /// The frame standing parallel to the steel at (x, y) with its x along the surface
    /// direction `heading` (rad from the surface's +x) and its z out of the steel: the
    /// chassis's nominal frame.
    pub fn level(self, x: f64, y: f64, heading: f64) -> Rotation3<f64> {
        let frame = self.frame(x, y);
        let (e_x, e_y, n) = (frame.column(0), frame.column(1), frame.column(2).into_owned());
        let (s, c) = heading.sin_cos();
        let forward = e_x * c + e_y * s;
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[forward, n.cross(&forward), n]))
    }

    /// Where a body (x forward, z out of the steel) stands and how it leans against the
    /// steel under it: the stance the weld estimates for the chassis, from a pose the
    /// simulator knows.
    pub fn stance(self, body: &Isometry3<f64>) -> Stance {
        let (x, y, h) = self.unroll(&body.translation.vector);
        let frame = self.frame(x, y);
        let forward = body.rotation * Vector3::x();
        let heading = forward.dot(&frame.column(1)).atan2(forward.dot(&frame.column(0)));
        let level = UnitQuaternion::from_rotation_matrix(&self.level(x, y, heading));
        let tilt = (level.inverse() * body.rotation).scaled_axis();
        Stance {
            at: [x, y, h],
            heading,
            tilt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn unroll_inverts_point(turn in -3.1..3.1f64, y in -3.0..3.0f64, h in -0.05..0.5f64, r in 1.0..5.0f64) {
            // Within half a turn of the top line either way, where x is unique.
            let x = turn * r;
            for shape in [Shape::Plane, Shape::Cylinder { radius: r }] {
                let (u, v, w) = shape.unroll(&shape.point(x, y, h));
                prop_assert!((u - x).abs() < 1e-9 && (v - y).abs() < 1e-12 && (w - h).abs() < 1e-9);
            }
        }

        /// The curvature along a heading is how far the surface falls from its tangent plane:
        /// κd²/2 for a small step d that way.
        #[test]
        fn the_curvature_is_the_surfaces_fall_from_its_tangent_plane(
            x in -4.0..4.0f64,
            heading in -3.1..3.1f64,
            r in 1.0..5.0f64,
        ) {
            let shape = Shape::Cylinder { radius: r };
            let (f, d) = (shape.frame(x, 0.0), 1e-3);
            let p = shape.point(x, 0.0, 0.0);
            let step = (f.column(0) * heading.cos() + f.column(1) * heading.sin()) * d;
            // The tangent-plane point's height over the surface.
            let (_, _, h) = shape.unroll(&(p + step));
            let expected = shape.curvature_along(heading) * d * d / 2.0;
            prop_assert!((h - expected).abs() < 1e-9, "{h} vs {expected}");
            prop_assert_eq!(Shape::Plane.curvature_along(heading), 0.0);
        }

        /// The frame's columns are the point's derivatives: around, along and outward.
        #[test]
        fn the_frame_is_the_surface_derivative(x in -4.0..4.0f64, y in -3.0..3.0f64, r in 1.0..5.0f64) {
            let shape = Shape::Cylinder { radius: r };
            let f = shape.frame(x, y);
            let e = 1e-6;
            let dx = (shape.point(x + e, y, 0.0) - shape.point(x - e, y, 0.0)) / (2.0 * e);
            let dh = (shape.point(x, y, e) - shape.point(x, y, -e)) / (2.0 * e);
            prop_assert!((dx - f.column(0)).norm() < 1e-6);
            prop_assert!((dh - f.column(2)).norm() < 1e-6);
            prop_assert!((f.transpose() * f - Matrix3::identity()).norm() < 1e-12);
        }
    }
}
