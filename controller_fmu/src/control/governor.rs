//! The carry's speed governor: the carry's clock slows when a joint nears its datasheet speed,
//! as an industrial controller's speed override does, and the phases after the carry move later
//! by what it lost.
//!
//! The plan times the carry for a fraction of the datasheet speeds along the joint path it
//! sampled, but the arms track a task-space reference: a parcel that settles, turns or lags
//! between the fingertips and a tool levelled against it take the joints off that path, and
//! near the wrist singularity a few millimetres there are several percent of a joint's speed.
//! The governor does not know why a joint is fast; it slows the reference until it is not.
//!
//! With the clock at rate κ (profile seconds per second) the reference's velocity is κ times
//! the profile's and its acceleration `κ² a + κ̇ v`, so the slowed reference stays the
//! derivative of its own position.

use serde::{Deserialize, Serialize};

use super::trajectory::ParcelReference;

/// The slowest the carry's clock runs (profile seconds per second).
pub const MIN_CLOCK_RATE: f64 = 0.25;
/// How fast the clock's rate may fall (1/s): from 1 to [`MIN_CLOCK_RATE`] in 75 ms, a step
/// in the reference's speed the arms follow without a kick.
pub const CLOCK_SLEW: f64 = 10.0;
/// How fast it may rise again (1/s): a clock that sped up as fast accelerated the reference past
/// the plan's bounds, and the joint it had slowed overshot.
pub const CLOCK_RECOVERY: f64 = 2.0;

/// The carry clock's rate and how far it has fallen behind the wall clock.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarryClock {
    /// κ, profile seconds per second.
    pub rate: f64,
    /// κ̇ of the last step (1/s).
    pub rate_change: f64,
    /// Profile time the carry has lost to the governor (s).
    pub lag: f64,
}

impl Default for CarryClock {
    fn default() -> Self {
        Self { rate: 1.0, rate_change: 0.0, lag: 0.0 }
    }
}

/// The clock rate the governor asks for when the fastest joint runs at `ratio` of its datasheet
/// speed: 1 up to `onset`, then down linearly to [`MIN_CLOCK_RATE`] at the limit itself; an
/// `onset` of 1 switches the governor off.
pub fn clock_rate_for(ratio: f64, onset: f64) -> f64 {
    if ratio <= onset || onset >= 1.0 {
        return 1.0;
    }
    let over = ((ratio - onset) / (1.0 - onset)).min(1.0);
    1.0 - over * (1.0 - MIN_CLOCK_RATE)
}

impl CarryClock {
    /// One step of length `h` with the fastest joint at `ratio` of its datasheet speed: the
    /// rate moves toward what [`clock_rate_for`] asks, at most [`CLOCK_SLEW`] per second, and
    /// the lag grows by what the step lost. Returns the profile time the step advanced.
    pub fn advance(&mut self, ratio: f64, onset: f64, h: f64) -> f64 {
        let target = clock_rate_for(ratio, onset);
        let step = (target - self.rate).clamp(-CLOCK_SLEW * h, CLOCK_RECOVERY * h);
        let rate = self.rate + step;
        *self = Self { rate, rate_change: step / h, lag: self.lag + (1.0 - rate) * h };
        rate * h
    }

    /// The reference `r` of profile time, seen on the wall clock.
    pub fn scale(&self, r: ParcelReference) -> ParcelReference {
        let (k, dk) = (self.rate, self.rate_change);
        ParcelReference {
            position: r.position,
            velocity: r.velocity.map(|v| k * v),
            acceleration: std::array::from_fn(|i| k * k * r.acceleration[i] + dk * r.velocity[i]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_falls_from_the_onset_to_the_floor_at_the_limit() {
        assert_eq!(clock_rate_for(0.9, 0.93), 1.0);
        assert!((clock_rate_for(0.965, 0.93) - (1.0 - 0.5 * (1.0 - MIN_CLOCK_RATE))).abs() < 1e-12);
        assert_eq!(clock_rate_for(1.2, 0.93), MIN_CLOCK_RATE);
        assert_eq!(clock_rate_for(1.2, 1.0), 1.0, "an onset of 1 is off");
    }

    #[test]
    fn the_clock_slews_and_keeps_the_lag() {
        let mut c = CarryClock::default();
        let h = 0.01;
        let advanced = c.advance(1.5, 0.93, h);
        assert!((c.rate - (1.0 - CLOCK_SLEW * h)).abs() < 1e-12, "{c:?}");
        assert!((advanced - c.rate * h).abs() < 1e-15);
        assert!((c.lag - (1.0 - c.rate) * h).abs() < 1e-15);
        for _ in 0..100 {
            c.advance(1.5, 0.93, h);
        }
        assert_eq!(c.rate, MIN_CLOCK_RATE);
        // Back under the onset the rate returns to 1 and the lag stays.
        let lag = c.lag;
        for _ in 0..100 {
            c.advance(0.5, 0.93, h);
        }
        assert_eq!(c.rate, 1.0);
        assert!(c.lag > lag);
    }

    #[test]
    fn a_slowed_reference_is_the_derivative_of_its_position() {
        let c = CarryClock { rate: 0.5, rate_change: -2.0, lag: 0.0 };
        let r = ParcelReference { position: [1.0, 2.0, 3.0], velocity: [0.4, -0.2, 0.0], acceleration: [1.0, 0.0, -3.0] };
        let s = c.scale(r);
        assert_eq!(s.position, r.position);
        assert_eq!(s.velocity, [0.2, -0.1, 0.0]);
        assert_eq!(s.acceleration, [0.25 - 0.8, 0.4, -0.75]);
    }
}
