//! The magnets: their air gaps by ray cast from each face, their pull from the gap, and the
//! pull applied to the legs (or, on anchored legs, the axles) every step.

use rapier3d::prelude::*;

use super::{Lift, Physics, environment, steel::hull_distance};
use crate::spec::Steel;

/// Seconds over which the magnets come on at the start.
const MAGNET_RAMP: f64 = 0.05;

impl Physics {
    /// Engages or releases the magnets (FL, FR, ML, MR, RL, RR) from the next step on; permanent
    /// ones pull regardless.
    pub fn set_magnets(&mut self, engaged: [bool; 6]) {
        self.engaged = engaged;
    }

    /// The scene queries a step ends with (six magnet gaps), alone: for benchmarks that split
    /// a step into solver and queries.
    pub fn measure_only(&mut self) {
        self.measure_gaps();
    }

    /// Ray casts from every magnet face along the leg's −z: the air gap, clamped at the rest
    /// gap (the wheel rim holds the magnet off; contact penetration must not feed back).
    pub(super) fn measure_gaps(&mut self) {
        let query = environment(&self.broad_phase, &self.narrow_phase, &self.bodies, &self.colliders);
        for (i, pair) in self.pairs.iter().enumerate() {
            let leg = self.bodies[pair.leg].position();
            for (s, face) in pair.magnets.iter().enumerate() {
                let n = 2 * i + s;
                let origin = leg.transform_point(*face + pair.servo_offset());
                let down = leg.rotation * Vector::NEG_Z;
                let gap = match self.steel {
                    Steel::Plane => query
                        .cast_ray(&Ray::new(origin, down), 1.0, true)
                        .map_or(f64::INFINITY, |(_, toi)| f64::from(toi)),
                    // The hull itself, in closed form (a hull carries no obstacles).
                    Steel::Cylinder { radius } => hull_distance(radius, origin, down).unwrap_or(f64::INFINITY),
                }
                .max(self.rest_gaps[n]);
                self.readings.gaps[n] = gap;
                let off = self.switchable[i] && !self.engaged[n];
                self.readings.pulls[n] = if gap.is_finite() && !off {
                    self.pulls[n].force(gap)
                } else {
                    0.0
                };
            }
        }
    }

    /// The pulls of the last gap measurement, on the legs at the magnet faces (forces persist
    /// in rapier, so they are reset first).
    pub(super) fn apply_magnets(&mut self) {
        // The robot is set on the wall: its magnets come on over the first MAGNET_RAMP s, so the
        // contacts settle without the shock of 4.7 kN at once (which can bounce a wheel off
        // the wall, where the pull falls steeply with the gap).
        let t = self.steps as f64 * f64::from(self.params.dt);
        let ramp = (t / MAGNET_RAMP).min(1.0) as f32;
        for (i, pair) in self.pairs.iter().enumerate() {
            let leg = *self.bodies[pair.leg].position();
            let down = leg.rotation * Vector::NEG_Z;
            for (s, face) in pair.magnets.iter().enumerate() {
                let f = down * (self.readings.pulls[2 * i + s] as f32 * ramp);
                if let Lift::Anchored = pair.lift {
                    // On the wheel's axle: the same line of action as at the magnet's face on
                    // the (rigid) leg, and the pull reaches the contact without passing
                    // through a joint whose ends differ 40:1 in mass.
                    let wheel = &mut self.bodies[pair.wheels[s]];
                    wheel.reset_forces(false);
                    wheel.add_force(f, true);
                } else {
                    let body = &mut self.bodies[pair.leg];
                    if s == 0 {
                        body.reset_forces(false);
                    }
                    body.add_force_at_point(f, leg.transform_point(*face), true);
                }
            }
        }
    }
}
