//! The workspace edge: the platform's path moves over when the arm reaches too far across.
//!
//! The arm absorbs what the platform does not: its drift off the drawn line, a slide down a
//! hull, a joint laid a little off the drawing. Its reach across the seam is wide but not
//! endless, and the platform's lateral loop (eq. 5's s2 = θ_e + arctan(v_d y_e)) brings a
//! lateral error back only at about v_d² per second. So when the arm holds the torch further
//! across than a band from where its starting posture puts it, the path itself changes lane
//! toward the seam: an arc turning toward it and one turning back
//! ([`ferroclimb_model::PresetPath::lane_change`]), a heading the platform follows with its ω
//! surface, where moving the straight line alone was tried and not followed (docs/welding.md,
//! "The workspace edge"). Reads only the reach the weld computes from measurements; never the
//! world's truth, and never the path itself (the weld applies the move).
//!
//! [`LaneKeeper`] decides when, how far and how much to turn. The reach is low-passed (the
//! chassis's heading wobble swings the trailing torch) and its rate taken from the filter. A
//! reach that keeps growing is a joint laid at an angle to its drawing (or a steady drift):
//! the path is turned by that angle as well as moved over, atan(rate/v), so it runs along the
//! joint afterwards instead of changing lane again and again; and it is moved over to where
//! the joint will be when the arcs end, not where it was when they began.

/// One move of the path: over by `shift` (m, positive to the left) and turned by `turn`
/// (rad, positive to the left), on two arcs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneMove {
    /// Sideways, m.
    pub shift: f64,
    /// The heading's change, rad.
    pub turn: f64,
}

/// When the platform's path moves over toward the seam, and by how much.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneKeeper {
    /// The largest reach across the seam (smoothed) left to the arm, m.
    pub band: f64,
    /// The lane change's arcs' radius, m.
    pub radius: f64,
    /// The reach's low-pass time constant, s.
    pub smoothing: f64,
    /// The smoothed reach across the seam, m (left of the torch's home positive).
    reach: f64,
    /// Its rate, m/s, smoothed the same.
    rate: f64,
    /// Whether the filter has a value yet.
    primed: bool,
    /// Path time before which no move is asked for (one is under way or was refused).
    quiet_until: f64,
    /// Since when the platform's heading has been on its path's, path time (none: it is not).
    settled_since: Option<f64>,
    /// Moves made (the record's `lane_moves`).
    pub changes: u32,
    /// The path's lateral shift so far, m (the sum of the moves made).
    pub shift: f64,
    /// The path's heading change so far, rad.
    pub turn: f64,
}

/// After a move ends, how long the platform is given to settle onto its new line before the
/// reach is judged again, s of path time.
pub const LANE_SETTLE: f64 = 2.0;

/// The platform's heading is on its path's within this, rad (0.47 mm at the trailing torch).
pub const HEADING_SETTLED: f64 = 1e-3;

/// How many of the reach's smoothing times the heading must have been settled before the reach
/// is judged: while the chassis still turns onto its path the trailing torch swings with it,
/// and the reach's rate is the swing's, not the joint's.
pub const SETTLED_SMOOTHINGS: f64 = 3.0;

/// After the path refused a move (too near the straight's end), how long until the next try,
/// s of path time.
pub const LANE_RETRY: f64 = 1.0;

/// How much of the weld a move must leave after it, m: the platform settles onto its new line
/// with the arc still on.
pub const LANE_END_MARGIN: f64 = 0.2;

/// The most a move turns the path, rad (10°): a joint further off its drawing than that is
/// not a fit-up error but a wrong drawing.
pub const MAX_LANE_TURN: f64 = 10.0 * std::f64::consts::PI / 180.0;

impl LaneKeeper {
    /// A keeper with its band (m), the arcs' radius (m) and the reach's smoothing (s).
    pub fn new(band: f64, radius: f64, smoothing: f64) -> Self {
        Self {
            band,
            radius,
            smoothing,
            reach: 0.0,
            rate: 0.0,
            primed: false,
            quiet_until: f64::NEG_INFINITY,
            settled_since: None,
            changes: 0,
            shift: 0.0,
            turn: 0.0,
        }
    }

    /// The smoothed reach across the seam, m.
    pub fn reach(&self) -> f64 {
        self.reach
    }

    /// One tick: the arm's reach across the seam from the torch's home (m), the platform's
    /// heading less its path's (rad), the path's time `t` (s) and the tick's `dt`. `judge`:
    /// whether a move may start now (the arc burns, the path moves); `room`: how far the path
    /// may go before a move must be over (what is left of the weld, or of the way to where the
    /// next crossing can begin), m. Returns the move to ask of the path when the smoothed reach is
    /// beyond the band and the heading has been settled on the path's for
    /// [`SETTLED_SMOOTHINGS`] smoothing times: turned by the reach's rate over the travel
    /// `speed` (m/s), over by the reach predicted for when its arcs end, if they end
    /// [`LANE_END_MARGIN`] within the room (near its end, the largest move that fits).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        reach: f64,
        heading_error: f64,
        t: f64,
        dt: f64,
        speed: f64,
        judge: bool,
        room: f64,
    ) -> Option<LaneMove> {
        if !reach.is_finite() {
            return None;
        }
        // A heading not known (NaN: the platform has not stepped yet) is not settled.
        self.settled_since = (heading_error.abs() < HEADING_SETTLED).then(|| self.settled_since.unwrap_or(t));
        let settled = self
            .settled_since
            .is_some_and(|since| t - since >= SETTLED_SMOOTHINGS * self.smoothing);
        if !self.primed {
            (self.reach, self.rate, self.primed) = (reach, 0.0, true);
        }
        let k = dt / (self.smoothing + dt);
        let before = self.reach;
        self.reach += k * (reach - self.reach);
        self.rate += k * ((self.reach - before) / dt - self.rate);
        if !judge || !settled || t < self.quiet_until || self.reach.abs() <= self.band || speed.is_nan() || speed <= 0.0
        {
            return None;
        }
        let turn = (self.rate / speed).atan().clamp(-MAX_LANE_TURN, MAX_LANE_TURN);
        // The reach when the arcs end; a longer move takes longer (a fixed point, reached in a
        // few steps: the time grows as the square root of the shift).
        let mut ahead = self.reach;
        for _ in 0..4 {
            let arcs = self.arcs(ahead, turn).map_or(0.0, |(a, b, _)| a.abs() + b.abs());
            ahead = self.reach + self.rate * arcs * self.radius / speed;
        }
        // The rate may not turn the shift around: a reach beyond the band that is coming back
        // by itself is left alone.
        if ahead * self.reach <= 0.0 || ahead.abs() <= self.band {
            return None;
        }
        let room = room - LANE_END_MARGIN;
        let fits = |s: f64| self.arcs(s, turn).is_some_and(|(_, _, along)| along <= room);
        let shift = if fits(ahead) {
            ahead
        } else {
            // The largest that fits (the length along grows with the shift).
            let (mut lo, mut hi) = (0.0, ahead.abs());
            for _ in 0..50 {
                let mid = 0.5 * (lo + hi);
                if fits(ahead.signum() * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            ahead.signum() * lo
        };
        if shift.abs() <= self.band {
            // Too late in the weld: the arm holds on to the end.
            self.refused(t);
            return None;
        }
        Some(LaneMove {
            shift,
            turn: self.feasible_turn(shift, turn),
        })
    }

    /// The turn a move by `shift` can make: toward the shift, less than one arc would
    /// already overshoot.
    fn feasible_turn(&self, shift: f64, turn: f64) -> f64 {
        if turn * shift <= 0.0 {
            return turn;
        }
        let most = 0.99 * (1.0 - (shift.abs() / self.radius).min(2.0)).acos();
        turn.signum() * turn.abs().min(most)
    }

    /// The arcs of a move by `shift` with (as much as it can of) `turn`.
    fn arcs(&self, shift: f64, turn: f64) -> Option<(f64, f64, f64)> {
        ferroclimb_model::reference::lane_arcs(shift, self.feasible_turn(shift, turn), self.radius)
    }

    /// How long a move takes at `speed`, s: its arcs, R(|a| + |b|).
    pub fn move_time(&self, m: LaneMove, speed: f64) -> f64 {
        self.arcs(m.shift, m.turn)
            .map_or(0.0, |(a, b, _)| (a.abs() + b.abs()) * self.radius / speed)
    }

    /// The path took the move at path time `t` (at `speed`): the reach it takes away, and the
    /// rate its turn takes away, are taken out of the filter now, and the reach is not judged
    /// again until the move is over and settled.
    pub fn changed(&mut self, m: LaneMove, t: f64, speed: f64) {
        self.reach -= m.shift;
        self.rate -= speed * m.turn.tan();
        self.quiet_until = t + self.move_time(m, speed) + LANE_SETTLE;
        self.changes += 1;
        self.shift += m.shift;
        self.turn += m.turn;
    }

    /// The path could not take it now: try again a little later.
    pub fn refused(&mut self, t: f64) {
        self.quiet_until = t + LANE_RETRY;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A joint laid at an angle: the reach grows steadily; the keeper asks, once the smoothed
    /// reach passes the band, for a move turned by that angle and over by where the reach will
    /// be when its arcs end, and then keeps quiet until it is over.
    #[test]
    fn a_steadily_growing_reach_turns_the_path_along_the_joint() {
        let (dt, speed, skew) = (1e-3, 0.01, 2f64.to_radians());
        let mut keeper = LaneKeeper::new(0.02, 8.0, 1.0);
        let mut asked = None;
        let mut t = 0.0;
        while t < 200.0 && asked.is_none() {
            let reach = skew.tan() * speed * t;
            asked = keeper.step(reach, 0.0, t, dt, speed, true, 10.0).map(|m| (t, m));
            t += dt;
        }
        let (at, m) = asked.expect("a move");
        // The smoothed reach lags the true one by its time constant at this rate.
        let smoothed = skew.tan() * speed * (at - 1.0);
        assert!(
            (smoothed - 0.02).abs() < 1e-3,
            "asked at {at} s, smoothed reach {smoothed}"
        );
        assert!((m.turn - skew).abs() < 1e-3, "{m:?}");
        let ahead = skew.tan() * speed * (at - 1.0 + keeper.move_time(m, speed));
        assert!((m.shift - ahead).abs() < 2e-3, "{m:?} vs {ahead}");
        keeper.changed(m, at, speed);
        let quiet = at + keeper.move_time(m, speed) + LANE_SETTLE;
        assert_eq!((keeper.changes, keeper.shift, keeper.turn), (1, m.shift, m.turn));
        // Under way: nothing asked, whatever the reach.
        assert_eq!(keeper.step(0.1, 0.0, quiet - 0.01, dt, speed, true, 10.0), None);
    }

    #[test]
    fn a_reach_within_the_band_or_not_to_be_judged_moves_nothing() {
        let mut keeper = LaneKeeper::new(0.02, 8.0, 0.1);
        for k in 0..10_000 {
            let t = k as f64 * 1e-3;
            assert_eq!(
                keeper.step(0.019 * (t * 3.0).sin(), 0.0, t, 1e-3, 0.01, true, 10.0),
                None
            );
        }
        for k in 0..10_000 {
            let t = 10.0 + k as f64 * 1e-3;
            assert_eq!(keeper.step(0.05, 0.0, t, 1e-3, 0.01, false, 10.0), None);
            assert_eq!(keeper.step(f64::NAN, 0.0, t, 1e-3, 0.01, true, 10.0), None);
        }
        // Then to the right, held there, and judged again: over to the right, no turn.
        for k in 0..2_000 {
            keeper.step(-0.05, 0.0, 20.0 + k as f64 * 1e-3, 1e-3, 0.01, false, 10.0);
        }
        let m = keeper.step(-0.05, 0.0, 30.0, 1e-3, 0.01, true, 10.0).unwrap();
        assert!((-0.0505..-0.0495).contains(&m.shift) && m.turn.abs() < 1e-4, "{m:?}");
        // Refused by the path: not asked again for a while.
        keeper.refused(30.0);
        assert_eq!(keeper.step(-0.05, 0.0, 30.5, 1e-3, 0.01, true, 10.0), None);
        assert!(keeper.step(-0.05, 0.0, 31.0, 1e-3, 0.01, true, 10.0).is_some());
        // Near the weld's end: the largest move that ends LANE_END_MARGIN before it, and none
        // at all when even that would be within the band.
        let short = keeper.step(-0.05, 0.0, 31.001, 1e-3, 0.01, true, 1.2).unwrap();
        let along = ferroclimb_model::reference::lane_arcs(short.shift, short.turn, 8.0)
            .unwrap()
            .2;
        assert!(
            short.shift > -0.04 && (along - 1.0).abs() < 1e-6,
            "{short:?}, {along} m along"
        );
        // 0.7 m of arcs move the path 15 mm: within the band, not worth it.
        assert_eq!(keeper.step(-0.05, 0.0, 31.002, 1e-3, 0.01, true, 0.9), None);
        assert_eq!(keeper.changes, 0);
        // While the chassis turns onto its path (its heading off the path's), and for three
        // smoothing times after, nothing is judged.
        let mut turning = LaneKeeper::new(0.02, 4.0, 0.1);
        for k in 0..1000 {
            assert_eq!(turning.step(0.05, 0.01, k as f64 * 1e-3, 1e-3, 0.01, true, 10.0), None);
        }
        assert_eq!(turning.step(0.05, 0.0, 1.0, 1e-3, 0.01, true, 10.0), None);
        assert_eq!(turning.step(0.05, 0.0, 1.29, 1e-3, 0.01, true, 10.0), None);
        assert!(turning.step(0.05, 0.0, 1.3, 1e-3, 0.01, true, 10.0).is_some());
        // A heading not known (the platform has not stepped) is not settled either.
        assert_eq!(turning.step(0.05, f64::NAN, 1.301, 1e-3, 0.01, true, 10.0), None);
    }
}
