//! The chassis against the steel: its tilt from the IMU, its sink from its legs.
//!
//! The weld places the torch and the camera's readings through the chassis frame that the
//! measured pose gives: parallel to the steel under the chassis centre, at its nominal height
//! ([`super::chassis_in_world`]). The real chassis rocks on its wheels' contacts: on the 3 m
//! hull, 2.5 mrad of roll on average with 0.6 mrad of rocking at 0.5–4 Hz, which is 0.74 and
//! 0.17 mm at the tip 0.3 m below the chassis centre. [`ChassisTilt`] estimates that roll and
//! pitch with a complementary filter:
//!
//! - the gyro's rate less the nominal frame's own turning (driving round a hull turns it) is
//!   the tilt's rate, integrated;
//! - where gravity crosses a tilt axis the accelerometer sees the tilt (a roll moves gravity
//!   out of the chassis's plane), and the estimate is pulled toward it over `gravity_time`
//!   (slowly: the chassis's own jolts are in the accelerometer too);
//! - about an axis gravity runs along (roll on a wall climbed straight up) nothing sees a slow
//!   tilt: the integral leaks back to zero over `highpass` (a high-pass), and the slow part is
//!   left to the camera, whose map takes a tilt that changes slowly out of the torch's error
//!   (the readings and the torch are placed through the same frame).
//!
//! Small angles: the tilts are a few milliradians, the estimate's rotation is
//! `exp([roll, pitch, 0]×)` on the nominal frame's axes.

use nalgebra::{Isometry3, Matrix2, UnitQuaternion, Vector2, Vector3};

/// The chassis's roll (about its forward axis x) and pitch (about y) against the nominal
/// frame, rad, estimated from the gyro and the accelerometer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChassisTilt {
    /// The gyro's high-pass time constant about an axis gravity does not see, s; 0: no
    /// estimate (the tilt stays zero, the nominal frame as it is).
    pub highpass: f64,
    /// The time constant gravity pulls the estimate with where it sees the tilt, s; 0: the
    /// gyro alone (high-passed about every axis).
    pub gravity_time: f64,
    /// Gravity in the world (surface) frame, m/s².
    gravity: Vector3<f64>,
    tilt: Vector2<f64>,
    previous: Option<UnitQuaternion<f64>>,
    /// The specific force and its residual against the estimate's, low-passed over
    /// [`FORCE_SMOOTHING`].
    force: Option<(Vector3<f64>, Vector3<f64>)>,
}

/// The accelerometer's low-pass time constant, s. A chassis on its wheels' contacts rattles;
/// over 0.1 s its mean acceleration is its change of velocity over that time, small for a
/// robot crawling at centimetres a second. Measured (docs/welding.md): the wall's travel and
/// standoff were worse without it, and gating the raw samples on their magnitude instead
/// found only half the hull's roll.
pub const FORCE_SMOOTHING: f64 = 0.1;

impl ChassisTilt {
    /// No tilt yet; gravity `gravity` in the frame the nominal chassis rotations are given in.
    pub fn new(highpass: f64, gravity_time: f64, gravity: Vector3<f64>) -> Self {
        Self {
            highpass,
            gravity_time,
            gravity,
            tilt: Vector2::zeros(),
            previous: None,
            force: None,
        }
    }

    /// The estimate: (roll, pitch), rad.
    pub fn tilt(&self) -> Vector2<f64> {
        self.tilt
    }

    /// One control tick of `dt` s: the nominal chassis frame's rotation now, the gyro's rate
    /// (rad/s) and the accelerometer's specific force (m/s²) in the chassis frame. A reading
    /// that is not finite is skipped (a gyro's: the estimate holds); an accelerometer whose
    /// low-passed force is far from gravity's magnitude (no accelerometer: zeros) corrects
    /// nothing.
    pub fn step(
        &mut self,
        nominal: &UnitQuaternion<f64>,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        dt: f64,
    ) -> Vector2<f64> {
        // The first tick has no turning of the nominal frame to take from the gyro's.
        let Some(previous) = self.previous.replace(*nominal) else {
            return self.tilt;
        };
        if self.highpass <= 0.0 || dt.is_nan() || dt <= 0.0 || !gyro.iter().all(|v| v.is_finite()) {
            return self.tilt;
        }
        // The nominal frame's own turning, in its axes.
        let turning = (previous.inverse() * nominal).scaled_axis() / dt;
        // What a chassis at rest tilted by the estimate would feel: f = T⁻¹ fₙ, and a tilt δ
        // more changes it by fₙ × δ (small angles), so fₙ's cross matrix maps tilt to force.
        let f_nominal = nominal.inverse() * -self.gravity;
        let g2 = f_nominal.norm_squared();
        let predicted = self.rotation().inverse() * f_nominal;
        if accel.iter().all(|v| v.is_finite()) {
            let now = (*accel, accel - predicted);
            let k = (dt / FORCE_SMOOTHING).min(1.0);
            self.force = Some(
                self.force
                    .map_or(now, |(f, r)| (f + (now.0 - f) * k, r + (now.1 - r) * k)),
            );
        }
        let (force, residual) = self.force.unwrap_or_default();
        let seen = self.gravity_time > 0.0 && g2 > 1e-6 && (force.norm_squared() / g2 - 1.0).abs() < 0.5;
        // The roll and pitch columns of that map: the pull toward what gravity shows (a
        // Gauss–Newton step over `gravity_time`), and the part of the tilt it shows (JᵀJ/|g|²,
        // a projection: gravity never shows a turn about itself), the rest high-passed.
        let jacobian = f_nominal.cross_matrix().fixed_columns::<2>(0).into_owned();
        let (pull, visible) = if seen {
            (
                jacobian.transpose() * residual / g2 / self.gravity_time,
                jacobian.transpose() * jacobian / g2,
            )
        } else {
            (Vector2::zeros(), Matrix2::zeros())
        };
        let leak = (Matrix2::identity() - visible) * self.tilt / self.highpass;
        self.tilt += (gyro.xy() - turning.xy() - leak + pull) * dt;
        self.tilt
    }

    /// The estimate as a rotation of the nominal frame.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        rotation(self.tilt)
    }
}

/// How far the chassis's centre sits below its nominal height over the steel, m, from where
/// its wheel pairs stand: each at `axle_x` along the chassis with its leg raised by `lift` (the
/// wheels nearer the chassis), on a surface falling away from the chassis's tangent plane by
/// κx²/2 (`curvature`: its normal curvature along the chassis's forward axis). The chassis
/// rests on the pairs that reach lowest, so a pair lifted over an obstacle does not hold it up:
/// on the 3 m hull, the middle pair raised 15 mm to follow the curve and the end pairs 0.30 m
/// out, 15 mm lower. 0 without pairs.
pub fn chassis_sink(curvature: f64, pairs: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let lowest = pairs
        .into_iter()
        .filter(|(x, lift)| x.is_finite() && lift.is_finite())
        .map(|(x, lift)| lift + curvature * x * x / 2.0)
        .fold(f64::INFINITY, f64::min);
    if lowest.is_finite() { lowest } else { 0.0 }
}

/// A tilt (roll, pitch) as a rotation of the chassis frame.
pub fn rotation(tilt: Vector2<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(tilt.x, tilt.y, 0.0))
}

/// The nominal chassis frame turned by a tilt (roll, pitch) about its centre.
pub fn tilted(chassis: Isometry3<f64>, tilt: Vector2<f64>) -> Isometry3<f64> {
    chassis * Isometry3::from_parts(nalgebra::Translation3::identity(), rotation(tilt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const G: f64 = 9.81;
    const DT: f64 = 0.001;

    /// What the IMU of a chassis at rest, tilted by `tilt` off a nominal frame `nominal`, reads
    /// with gravity `gravity`: no rate, and the specific force against gravity.
    fn accel_at_rest(nominal: &UnitQuaternion<f64>, tilt: Vector2<f64>, gravity: Vector3<f64>) -> Vector3<f64> {
        (nominal * rotation(tilt)).inverse() * -gravity
    }

    /// A chassis held at a roll on a wall with gravity across its forward axis (a hull's girth
    /// seam): the accelerometer sees it and the estimate goes to it.
    #[test]
    fn gravity_across_the_roll_axis_brings_the_estimate_to_the_roll() {
        let gravity = Vector3::new(0.0, -G, 0.0);
        // Heading along x: gravity along the chassis's −y, across the roll axis.
        let nominal = UnitQuaternion::identity();
        let truth = Vector2::new(0.003, 0.0);
        let mut tilt = ChassisTilt::new(1.0, 3.0, gravity);
        for _ in 0..30_000 {
            tilt.step(
                &nominal,
                &Vector3::zeros(),
                &accel_at_rest(&nominal, truth, gravity),
                DT,
            );
        }
        assert!((tilt.tilt() - truth).norm() < 1e-6, "{}", tilt.tilt());
    }

    /// About an axis gravity runs along, a tilt the gyro saw leaks back (a high-pass): right
    /// after a 10 mrad pitch step the estimate has it, three time constants later 5 % of it.
    #[test]
    fn about_an_axis_gravity_runs_along_the_gyro_is_high_passed() {
        let gravity = Vector3::new(0.0, -G, 0.0);
        let nominal = UnitQuaternion::identity();
        let mut tilt = ChassisTilt::new(1.0, 3.0, gravity);
        let step = 0.01;
        // 10 mrad of pitch over 0.1 s; gravity along y does not see a pitch.
        for k in 0..100 {
            let now = Vector2::new(0.0, step * f64::from(k + 1) / 100.0);
            tilt.step(
                &nominal,
                &Vector3::new(0.0, step / 0.1, 0.0),
                &accel_at_rest(&nominal, now, gravity),
                DT,
            );
        }
        let right_after = tilt.tilt().y;
        assert!((right_after - step).abs() < 0.001, "{right_after}");
        for _ in 0..3_000 {
            tilt.step(
                &nominal,
                &Vector3::zeros(),
                &accel_at_rest(&nominal, Vector2::new(0.0, step), gravity),
                DT,
            );
        }
        let later = tilt.tilt().y;
        assert!(later > 0.0 && later < 0.06 * step, "{later}");
        assert!(tilt.tilt().x.abs() < 1e-9, "{}", tilt.tilt());
    }

    /// The hull's rocking: 1 mrad of roll at 2.5 Hz is followed within 5 % of its amplitude
    /// once the filter has settled.
    #[test]
    fn rocking_is_followed() {
        let gravity = Vector3::new(0.0, -G, 0.0);
        let nominal = UnitQuaternion::identity();
        let mut tilt = ChassisTilt::new(1.0, 3.0, gravity);
        let (a, w) = (0.001, std::f64::consts::TAU * 2.5);
        let mut worst: f64 = 0.0;
        for k in 0..20_000 {
            let t = f64::from(k) * DT;
            let truth = Vector2::new(a * (w * (t + DT)).sin(), 0.0);
            let rate = Vector3::new(a * w * (w * (t + DT / 2.0)).cos(), 0.0, 0.0);
            let estimate = tilt.step(&nominal, &rate, &accel_at_rest(&nominal, truth, gravity), DT);
            if t > 15.0 {
                worst = worst.max((estimate.x - truth.x).abs());
            }
        }
        assert!(worst < 0.05 * a, "{worst}");
    }

    /// Without an accelerometer (zeros) or with readings that are not finite, nothing goes
    /// astray: zeros correct nothing, NaN holds the estimate.
    #[test]
    fn missing_or_bad_readings_hold_the_estimate() {
        let gravity = Vector3::new(0.0, -G, 0.0);
        let nominal = UnitQuaternion::identity();
        let mut tilt = ChassisTilt::new(1.0, 3.0, gravity);
        for _ in 0..1000 {
            tilt.step(&nominal, &Vector3::zeros(), &Vector3::zeros(), DT);
        }
        assert_eq!(tilt.tilt(), Vector2::zeros());
        tilt.step(
            &nominal,
            &Vector3::new(0.1, 0.0, 0.0),
            &accel_at_rest(&nominal, Vector2::zeros(), gravity),
            DT,
        );
        let before = tilt.tilt();
        assert!(before.x > 0.0);
        tilt.step(&nominal, &Vector3::new(f64::NAN, 0.0, 0.0), &Vector3::zeros(), DT);
        assert_eq!(tilt.tilt(), before);
        // An accelerometer gone bad corrects nothing; the gyro's part goes on (leaking).
        tilt.step(&nominal, &Vector3::zeros(), &Vector3::new(f64::INFINITY, 0.0, 0.0), DT);
        assert!(
            tilt.tilt().iter().all(|v| v.is_finite()) && tilt.tilt().x <= before.x && tilt.tilt().x > 0.99 * before.x
        );
        // Off: nothing moves it.
        let mut off = ChassisTilt::new(0.0, 3.0, gravity);
        off.step(&nominal, &Vector3::new(1.0, 1.0, 0.0), &Vector3::zeros(), DT);
        assert_eq!(off.tilt(), Vector2::zeros());
    }

    /// Flat, standing: no sink; the middle pair raised 15 mm on a 3 m hull with the end pairs
    /// on the curve: the chassis down by the curve's fall at the ends; one pair lifted over an
    /// obstacle: the others hold it.
    #[test]
    fn the_chassis_sinks_by_the_lowest_pairs_reach() {
        assert_eq!(chassis_sink(0.0, [(0.3, 0.0), (0.0, 0.0), (-0.3, 0.0)]), 0.0);
        let hull = 1.0 / 3.0;
        let sink = chassis_sink(hull, [(0.3, 0.0), (0.0, 0.0151), (-0.3, 0.0)]);
        assert!((sink - 0.015).abs() < 1e-12, "{sink}");
        assert_eq!(chassis_sink(0.0, [(0.3, 0.09), (0.0, 0.0), (-0.3, 0.0)]), 0.0);
        assert_eq!(chassis_sink(hull, std::iter::empty()), 0.0);
        assert_eq!(chassis_sink(0.0, [(0.3, f64::NAN)]), 0.0);
    }

    proptest! {
        /// A chassis that sits flat on the steel while the nominal frame turns (driving round a
        /// hull, turning on the spot), its gyro showing exactly that turning: no tilt grows,
        /// whatever the heading and gravity's direction in the surface.
        #[test]
        fn the_nominal_frames_own_turning_is_not_a_tilt(
            heading in -3.1..3.1f64,
            around in -0.05..0.05f64,
            yaw_rate in -0.5..0.5f64,
            g_angle in -3.1..3.1f64,
        ) {
            let gravity = Vector3::new(G * g_angle.cos(), G * g_angle.sin(), 0.0);
            let mut tilt = ChassisTilt::new(1.0, 3.0, gravity);
            let mut frame = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading);
            // The turning per tick, in the chassis's axes: about y (round a hull) and z.
            let delta = Vector3::new(0.0, around, yaw_rate) * DT;
            for _ in 0..2000 {
                frame *= UnitQuaternion::from_scaled_axis(delta);
                tilt.step(&frame, &(delta / DT), &accel_at_rest(&frame, Vector2::zeros(), gravity), DT);
            }
            prop_assert!(tilt.tilt().norm() < 1e-9, "{}", tilt.tilt());
        }

        /// Any constant tilt on a wall with gravity in its plane: the component gravity sees
        /// converges to the truth, and nothing diverges.
        #[test]
        fn a_constant_tilt_is_found_where_gravity_sees_it(
            roll in -0.02..0.02f64,
            pitch in -0.02..0.02f64,
            g_angle in -3.1..3.1f64,
        ) {
            let gravity = Vector3::new(G * g_angle.cos(), G * g_angle.sin(), 0.0);
            let nominal = UnitQuaternion::identity();
            let truth = Vector2::new(roll, pitch);
            let mut tilt = ChassisTilt::new(1.0, 1.0, gravity);
            for _ in 0..20_000 {
                tilt.step(&nominal, &Vector3::zeros(), &accel_at_rest(&nominal, truth, gravity), DT);
            }
            // Gravity along (cos, sin) sees the tilt about the perpendicular axis (−sin, cos).
            let seen = Vector2::new(-g_angle.sin(), g_angle.cos());
            let e = tilt.tilt();
            prop_assert!(e.iter().all(|v| v.is_finite()));
            prop_assert!((e.dot(&seen) - truth.dot(&seen)).abs() < 2e-4 * truth.norm().max(1e-3), "{e} vs {truth}");
        }

        /// The simulator's stance of a body (`Shape::stance`, the record's truth) reads back
        /// the stance the weld places the chassis with: its pose, height and tilt.
        #[test]
        fn the_true_stance_reads_back_the_placed_one(
            x in -2.0..2.0f64,
            y in -2.0..2.0f64,
            heading in -3.1..3.1f64,
            height in 0.05..0.2f64,
            roll in -0.02..0.02f64,
            pitch in -0.02..0.02f64,
            hull in proptest::bool::ANY,
        ) {
            use ferroclimb_model::{Pose, surface::Shape};
            let shape = if hull { Shape::Cylinder { radius: 1.5 } } else { Shape::Plane };
            let pose = Pose::new(x, y, heading);
            let body = tilted(super::super::chassis_in_world(shape, pose, height), Vector2::new(roll, pitch));
            let stance = shape.stance(&body);
            prop_assert!((stance.at[0] - x).abs() < 1e-9 && (stance.at[1] - y).abs() < 1e-9);
            prop_assert!((stance.at[2] - height).abs() < 1e-9);
            // The forward axis pitched by p leaves the heading by second order, the tilt read
            // in the frame of that heading by third.
            let turn = (stance.heading - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(turn.abs() < (roll.abs() + pitch.abs()).powi(2) + 1e-12, "{turn}");
            prop_assert!((stance.tilt.x - roll).abs() < 1e-5 && (stance.tilt.y - pitch).abs() < 1e-5, "{}", stance.tilt);
        }
    }
}
