//! Adhesion margin of the wheel pairs left on the wall (§2, Fig. 2: "at every moment the pairs
//! on the wall must hold the robot").
//!
//! The robot is a rigid body on a plane, held by magnets at its support points. Three ways to
//! lose it, each with a margin (capacity / demand, ≥ 1 holds):
//! - **slide**: friction μ·N against the weight's component along the surface, N = ΣF − W_z;
//! - **pull-off**: the pull ΣF against the weight's component away from the surface (overhead);
//! - **tip** (peel): for every edge of the support polygon, the magnets' moment about the edge
//!   against the weight's overturning moment W_n·h + W_z·|s_c| (h the centroid's height above
//!   the surface, s_c its distance inside the edge).
//!
//! Body frame: x forward, y left, z out of the surface; support points lie at z = 0.

use nalgebra::{Vector2, Vector3};

/// A magnet holding the robot at a support point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SupportPoint {
    /// Position on the surface in the body frame (x, y), m.
    pub at: Vector2<f64>,
    /// Pull into the surface, N (≥ 0).
    pub pull: f64,
}

/// What the magnets must hold: the robot's weight with its payload, at its centroid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdhesionLoad {
    /// Weight of robot and payload in the body frame, N (z > 0 pulls it off the surface).
    pub weight: Vector3<f64>,
    /// Centroid in the body frame, m (z = height above the surface).
    pub centroid: Vector3<f64>,
}

/// The three margins; `min` is the one that decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdhesionMargin {
    /// μ·N / |W_t|.
    pub slide: f64,
    /// ΣF / W_z when the weight pulls away, else ∞.
    pub pull_off: f64,
    /// The smallest, over the support polygon's edges, of resisting / overturning moment.
    pub tip: f64,
}

impl AdhesionMargin {
    /// The deciding margin.
    pub fn min(&self) -> f64 {
        self.slide.min(self.pull_off).min(self.tip)
    }
}

/// The weight `w` (N) of a robot at heading `theta` on a plane with outward unit normal
/// `normal`, in its body frame, for gravity direction `gravity` (world frame). The plane's
/// x axis is the world x projected onto it (world y if the normal is along x), its y axis
/// normal × x: the frame the pose (x, y, θ) is measured in.
pub fn weight_in_body(gravity: Vector3<f64>, normal: Vector3<f64>, theta: f64, w: f64) -> Vector3<f64> {
    let n = normal.normalize();
    let (e1, e2) = surface_axes(n);
    let g = gravity.try_normalize(0.0).unwrap_or_else(Vector3::zeros) * w;
    let (gx, gy, gz) = (g.dot(&e1), g.dot(&e2), g.dot(&n));
    let (s, c) = theta.sin_cos();
    Vector3::new(c * gx + s * gy, -s * gx + c * gy, gz)
}

/// In-plane axes (e1, e2) of a surface with unit normal `n`, right-handed with n.
pub fn surface_axes(n: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let x = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let e1 = (x - n * x.dot(&n)).normalize();
    (e1, n.cross(&e1))
}

/// The margins of `points` holding `load` with wheel–surface friction `mu`.
pub fn margin(points: &[SupportPoint], load: &AdhesionLoad, mu: f64) -> AdhesionMargin {
    let pull: f64 = points.iter().map(|p| p.pull.max(0.0)).sum();
    let w = load.weight;
    let tangential = w.xy().norm();
    let normal = pull - w.z;
    let ratio = |capacity: f64, demand: f64| {
        if demand <= 1e-12 {
            f64::INFINITY
        } else {
            capacity.max(0.0) / demand
        }
    };
    AdhesionMargin {
        slide: ratio(mu * normal, tangential),
        pull_off: ratio(pull, w.z),
        tip: tip_margin(points, load),
    }
}

/// The most support points a margin considers (the robot has six magnets); more are an error
/// of the caller and count as no support.
pub const MAX_SUPPORT: usize = 16;

/// Resisting over overturning moment, smallest over the edges of the support polygon. Works
/// on the stack: it runs every control tick.
fn tip_margin(points: &[SupportPoint], load: &AdhesionLoad) -> f64 {
    let mut buf = [Vector2::zeros(); MAX_SUPPORT];
    let n = points.len().min(MAX_SUPPORT);
    for (b, p) in buf.iter_mut().zip(points) {
        *b = p.at;
    }
    let mut hull = [Vector2::zeros(); 2 * MAX_SUPPORT];
    let h = if points.len() > MAX_SUPPORT {
        0
    } else {
        convex_hull(&mut buf[..n], &mut hull)
    };
    let c = load.centroid;
    // Moments about the edge through `q` with outward normal `n`.
    let about = |q: Vector2<f64>, n: Vector2<f64>| {
        // Distance inside the edge (>= 0 for points of the polygon).
        let inside = |p: Vector2<f64>| -(p - q).dot(&n);
        let resisting: f64 = points.iter().map(|p| p.pull.max(0.0) * inside(p.at).max(0.0)).sum();
        let overturning = load.weight.xy().dot(&n) * c.z + load.weight.z * inside(c.xy());
        if overturning <= 1e-12 {
            f64::INFINITY
        } else {
            resisting / overturning
        }
    };
    match h {
        0 => {
            if load.weight.xy().norm() > 0.0 || load.weight.z > 0.0 {
                0.0
            } else {
                f64::INFINITY
            }
        }
        // A single point tips about itself in the direction of the load.
        1 => about(
            hull[0],
            load.weight.xy().try_normalize(1e-12).unwrap_or_else(Vector2::x),
        ),
        // A line tips to either side.
        2 => {
            let d = (hull[1] - hull[0]).normalize();
            let n = Vector2::new(d.y, -d.x);
            about(hull[0], n).min(about(hull[0], -n))
        }
        // Counter-clockwise hull: the outward normal is the edge direction turned right.
        _ => (0..h)
            .map(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % h]);
                let d = (b - a).normalize();
                about(a, Vector2::new(d.y, -d.x))
            })
            .fold(f64::INFINITY, f64::min),
    }
}

/// Convex hull of `p` into `out`, counter-clockwise, without collinear points (Andrew's
/// monotone chain); returns how many points it has (the two ends when all are on a line).
fn convex_hull(p: &mut [Vector2<f64>], out: &mut [Vector2<f64>; 2 * MAX_SUPPORT]) -> usize {
    p.sort_unstable_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    // Drop repeated points in place.
    let mut n = 0;
    for i in 0..p.len() {
        if n == 0 || (p[i] - p[n - 1]).norm() >= 1e-12 {
            p[n] = p[i];
            n += 1;
        }
    }
    let p = &p[..n];
    if n < 3 {
        out[..n].copy_from_slice(p);
        return n;
    }
    let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).perp(&(b - o));
    let mut len = 0;
    for pass in 0..2 {
        let start = len;
        for k in 0..n {
            let q = if pass == 0 { p[k] } else { p[n - 1 - k] };
            while len >= start + 2 && cross(out[len - 2], out[len - 1], q) <= 1e-12 {
                len -= 1;
            }
            out[len] = q;
            len += 1;
        }
        len -= 1;
    }
    if len < 3 {
        out[0] = p[0];
        out[1] = p[n - 1];
        return 2;
    }
    len
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Two magnets per axle at x, track 0.40 m, each pulling `f`.
    fn axles(xs: &[f64], f: f64) -> Vec<SupportPoint> {
        xs.iter()
            .flat_map(|&x| {
                [0.2, -0.2].map(|y| SupportPoint {
                    at: Vector2::new(x, y),
                    pull: f,
                })
            })
            .collect()
    }

    /// The paper's robot climbing straight up a vertical wall: 80 kg + 200 N, centroid 0.025 m
    /// ahead and 0.26 m off the wall.
    fn climbing() -> AdhesionLoad {
        let w = 80.0 * 9.81 + 200.0;
        AdhesionLoad {
            weight: weight_in_body(
                Vector3::new(0.0, -1.0, 0.0),
                Vector3::z(),
                std::f64::consts::FRAC_PI_2,
                w,
            ),
            centroid: Vector3::new(0.025, 0.0, 0.26),
        }
    }

    #[test]
    fn climbing_a_wall_the_weight_points_backwards() {
        let w = climbing().weight;
        assert!(
            (w.x + 984.8).abs() < 1e-9 && w.y.abs() < 1e-9 && w.z.abs() < 1e-12,
            "{w}"
        );
    }

    #[test]
    fn lifting_the_front_pair_leaves_the_middle_magnets_to_hold_the_peel() {
        let f = 2000.0 / (1.0f64 + 0.003 / 0.005).powi(2); // 781.25 N at the 3 mm rest gap
        let m = margin(&axles(&[0.0, -0.30], f), &climbing(), 0.6);
        // Peel about the rear axle: 2 · 781.25 · 0.30 / (984.8 · 0.26).
        assert!((m.tip - 2.0 * f * 0.30 / (984.8 * 0.26)).abs() < 1e-9, "{m:?}");
        assert!((m.slide - 0.6 * 4.0 * f / 984.8).abs() < 1e-9);
        assert_eq!(m.pull_off, f64::INFINITY);
        assert!((m.min() - 1.8306).abs() < 1e-3);
        // Weaker magnets (F0 = 1200 N) do not reach 1.5.
        let weak = 1200.0 / (1.0f64 + 0.6).powi(2);
        assert!(margin(&axles(&[0.0, -0.30], weak), &climbing(), 0.6).min() < 1.5);
        // Lifting the middle pair keeps a 0.60 m lever.
        let middle = margin(&axles(&[0.30, -0.30], f), &climbing(), 0.6);
        assert!((middle.tip - 2.0 * f * 0.60 / (984.8 * 0.26)).abs() < 1e-9);
    }

    #[test]
    fn on_a_floor_nothing_tips_or_slides_and_overhead_the_pull_decides() {
        let floor = AdhesionLoad {
            weight: Vector3::new(0.0, 0.0, -984.8),
            centroid: Vector3::new(0.0, 0.0, 0.26),
        };
        let m = margin(&axles(&[0.3, -0.3], 100.0), &floor, 0.6);
        assert_eq!(
            (m.slide, m.pull_off, m.tip),
            (f64::INFINITY, f64::INFINITY, f64::INFINITY)
        );
        let overhead = AdhesionLoad {
            weight: Vector3::new(0.0, 0.0, 984.8),
            ..floor
        };
        let m = margin(&axles(&[0.3, -0.3], 500.0), &overhead, 0.6);
        assert!((m.pull_off - 2000.0 / 984.8).abs() < 1e-12);
        assert_eq!(m.slide, f64::INFINITY, "nothing pulls along the surface");
        // Peeling about a side: the far magnets' 0.40 m lever against the centroid's 0.20 m.
        assert!((m.tip - 2.0 * 500.0 * 0.4 / (984.8 * 0.2)).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn one_axle_alone_tips_about_its_own_line() {
        let m = margin(&axles(&[0.0], 781.25), &climbing(), 0.6);
        // The centroid is 0.025 m ahead of the axle and 0.26 m up: the magnets on the line
        // itself have no lever.
        assert_eq!(m.tip, 0.0);
    }

    proptest! {
        #[test]
        fn margins_scale_with_the_pull(f in 10.0f64..5000.0, k in 0.1f64..10.0, theta in -3.2f64..3.2) {
            let load = AdhesionLoad {
                weight: weight_in_body(Vector3::new(0.0, -1.0, 0.0), Vector3::z(), theta, 984.8),
                centroid: Vector3::new(0.025, 0.0, 0.26),
            };
            let (a, b) = (
                margin(&axles(&[0.3, -0.3], f), &load, 0.6),
                margin(&axles(&[0.3, -0.3], f * k), &load, 0.6),
            );
            for (x, y) in [(a.slide, b.slide), (a.tip, b.tip)] {
                prop_assert!(x.is_infinite() && y.is_infinite() || (y - k * x).abs() <= 1e-9 * y.abs().max(1.0));
            }
        }

        #[test]
        fn the_middle_pair_down_never_lowers_the_margin(f in 10.0f64..5000.0, theta in -3.2f64..3.2) {
            let load = AdhesionLoad {
                weight: weight_in_body(Vector3::new(0.0, -1.0, 0.0), Vector3::z(), theta, 984.8),
                centroid: Vector3::new(0.025, 0.0, 0.26),
            };
            let (two, three) = (axles(&[0.3, -0.3], f), axles(&[0.3, 0.0, -0.3], f));
            prop_assert!(margin(&three, &load, 0.6).min() >= margin(&two, &load, 0.6).min() - 1e-9);
        }

        #[test]
        fn weight_keeps_its_size_in_the_body_frame(theta in -3.2f64..3.2, nx in -1.0f64..1.0, ny in -1.0f64..1.0, nz in 0.1f64..1.0) {
            let w = weight_in_body(Vector3::new(0.0, -9.81, 0.0), Vector3::new(nx, ny, nz), theta, 984.8);
            prop_assert!((w.norm() - 984.8).abs() < 1e-9);
        }
    }
}
