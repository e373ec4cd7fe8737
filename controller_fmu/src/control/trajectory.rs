//! The parcel's reference path in Cartesian space (thesis §4.2.2): pick → lift → place.
//!
//! The path is `p(s) = p_pick + (p_place − p_pick)·s + [A·sin(2πks), 0, h·sin(πs)]`, a straight
//! line from pick to place, lifted by `h` at mid-way, with an optional sine in x (fig. 4.3).
//! The path parameter follows a quintic time scaling `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, `τ = t/T`,
//! so velocity and acceleration are zero at both ends. Velocity and acceleration are analytic
//! (chain rule), never differenced.

use serde::{Deserialize, Serialize};

use super::timing::TimingMode;

/// Where and how the parcel moves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryParams {
    /// Parcel centre at pick, world frame (m). The thesis picks at (0, −0.4, z0).
    pub pick: [f64; 3],
    /// Parcel centre at place, world frame (m). The thesis places at (0, +0.4, z0).
    pub place: [f64; 3],
    /// Peak lift above the straight pick–place line (m).
    pub lift_height: f64,
    /// Duration T of the pick-to-place motion (s); the thesis uses 2, 3 and 4 s.
    pub duration: f64,
    /// Amplitude A of the optional sine in x (m), 0 for none (fig. 4.3 uses one).
    pub sine_x_amplitude: f64,
    /// Number k of full sine periods in x over the path.
    pub sine_x_periods: f64,
    /// The path parameter by which the parcel reaches the place's x: 1, x along the straight
    /// line (the thesis); below 1, a quintic in x over `[0, x_settle]`, so that a parcel picked
    /// off to one side passes between the bases centred.
    pub x_settle: f64,
    /// How the phases are timed inside the limits (`fixed`: the durations asked for, stretched
    /// where the limits need it; `fastest`: time-optimal along the planned paths).
    pub timing: TimingMode,
}

impl Default for TrajectoryParams {
    fn default() -> Self {
        Self {
            pick: [0.0, -0.4, 0.1],
            place: [0.0, 0.4, 0.1],
            lift_height: 0.2,
            duration: 2.0,
            sine_x_amplitude: 0.0,
            sine_x_periods: 1.0,
            x_settle: 1.0,
            timing: TimingMode::Fixed,
        }
    }
}

/// Desired parcel position, velocity and acceleration at one instant (world frame).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParcelReference {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

/// Quintic time scaling: `(s, ds/dt, d²s/dt²)` at time `t` of a motion of duration `duration`.
/// Clamped to the end points outside `[0, duration]`.
pub fn quintic_time_scaling(t: f64, duration: f64) -> (f64, f64, f64) {
    if t <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    if t >= duration {
        return (1.0, 0.0, 0.0);
    }
    let tau = t / duration;
    let (t2, t3) = (tau * tau, tau * tau * tau);
    let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
    let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / duration;
    let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (duration * duration);
    (s, ds, dds)
}

impl TrajectoryParams {
    /// The reference at time `t` after the start of the motion.
    pub fn reference(&self, t: f64) -> ParcelReference {
        let (s, ds, dds) = quintic_time_scaling(t, self.duration);
        self.reference_along_path(s, ds, dds)
    }

    /// The reference at path parameter `s` moving at `ds = ṡ`, `dds = s̈` (chain rule):
    /// `ṗ = p' ṡ`, `p̈ = p'' ṡ² + p' s̈`.
    pub fn reference_along_path(&self, s: f64, ds: f64, dds: f64) -> ParcelReference {
        let (p, dp, ddp) = self.path(s);
        let mut r = ParcelReference::default();
        for i in 0..3 {
            r.position[i] = p[i];
            r.velocity[i] = dp[i] * ds;
            r.acceleration[i] = ddp[i] * ds * ds + dp[i] * dds;
        }
        r
    }

    /// `p(s)`, `dp/ds`, `d²p/ds²`.
    pub fn path(&self, s: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        use std::f64::consts::PI;
        let w = 2.0 * PI * self.sine_x_periods;
        let (a, h) = (self.sine_x_amplitude, self.lift_height);
        let mut p = [0.0; 3];
        let mut dp = [0.0; 3];
        for i in 0..3 {
            dp[i] = self.place[i] - self.pick[i];
            p[i] = self.pick[i] + dp[i] * s;
        }
        // x's share of the way: the straight line's s, or a quintic that ends at `x_settle`.
        let (sigma, d_sigma, dd_sigma) = if self.x_settle < 1.0 { quintic_time_scaling(s, self.x_settle) } else { (s, 1.0, 0.0) };
        let dx = dp[0];
        p[0] = self.pick[0] + dx * sigma + a * (w * s).sin();
        dp[0] = dx * d_sigma + a * w * (w * s).cos();
        p[2] += h * (PI * s).sin();
        dp[2] += h * PI * (PI * s).cos();
        let ddp = [dx * dd_sigma - a * w * w * (w * s).sin(), 0.0, -h * PI * PI * (PI * s).sin()];
        (p, dp, ddp)
    }
}

/// The reference `r` at path parameter `s` (`ds = ṡ`, `dds = s̈`) with the path's start moved by
/// `offset` (m): `p + offset·(1 − σ(s))`, σ a quintic from 0 at the start to 1 at mid-way, so
/// the path leaves from where a regrasp's set-down left the parcel and still reaches the place.
pub fn move_path_start(r: ParcelReference, s: f64, ds: f64, dds: f64, offset: &[f64; 3]) -> ParcelReference {
    let (sigma, d_sigma, dd_sigma) = quintic_time_scaling(s, 0.5);
    let mut r = r;
    for (k, d) in offset.iter().enumerate() {
        r.position[k] += d * (1.0 - sigma);
        r.velocity[k] -= d * d_sigma * ds;
        r.acceleration[k] -= d * (dd_sigma * ds * ds + d_sigma * dds);
    }
    r
}

/// The reference `r` at path parameter `s` (`ds = ṡ`, `dds = s̈`) with the path's end moved by
/// `offset` (m): `p + offset·σ(s)`, σ a quintic from 0 at mid-way (the top of the lift) to 1 at
/// the end, so a raise only shortens the descent.
pub fn move_path_end(r: ParcelReference, s: f64, ds: f64, dds: f64, offset: &[f64; 3]) -> ParcelReference {
    let (sigma, d_sigma, dd_sigma) = quintic_time_scaling(s - 0.5, 0.5);
    let mut r = r;
    for (k, d) in offset.iter().enumerate() {
        r.position[k] += d * sigma;
        r.velocity[k] += d * d_sigma * ds;
        r.acceleration[k] += d * (dd_sigma * ds * ds + d_sigma * dds);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_moved_start_is_the_derivative_of_its_position_and_leaves_the_end_alone() {
        let traj = TrajectoryParams::default();
        let moved = |t: f64| {
            let (s, ds, dds) = quintic_time_scaling(t, traj.duration);
            move_path_start(traj.reference(t), s, ds, dds, &[-0.02, -0.01, 0.0])
        };
        assert_eq!(moved(0.0).position, [traj.pick[0] - 0.02, traj.pick[1] - 0.01, traj.pick[2]]);
        assert_eq!(moved(0.5 * traj.duration).position, traj.reference(0.5 * traj.duration).position);
        let (t, e) = (0.4, 1e-6);
        let (before, at, after) = (moved(t - e), moved(t), moved(t + e));
        for k in 0..3 {
            assert!(((after.position[k] - before.position[k]) / (2.0 * e) - at.velocity[k]).abs() < 1e-6);
            assert!(((after.velocity[k] - before.velocity[k]) / (2.0 * e) - at.acceleration[k]).abs() < 1e-4);
        }
    }

    #[test]
    fn a_raised_end_is_the_derivative_of_its_position_and_leaves_the_lift_alone() {
        let traj = TrajectoryParams::default();
        let raised = |t: f64| {
            let (s, ds, dds) = quintic_time_scaling(t, traj.duration);
            move_path_end(traj.reference(t), s, ds, dds, &[0.0, -0.01, 0.03])
        };
        assert_eq!(raised(0.5 * traj.duration).position, traj.reference(0.5 * traj.duration).position);
        assert!((raised(traj.duration).position[2] - (traj.place[2] + 0.03)).abs() < 1e-15);
        let d = 1e-5;
        // Mid-way (k = 20) the raise's jerk jumps, and the central difference is first order there.
        for k in (1..40).filter(|&k| k != 20) {
            let t = k as f64 * traj.duration / 40.0;
            let (r, rp, rm) = (raised(t), raised(t + d), raised(t - d));
            assert!(((rp.position[2] - rm.position[2]) / (2.0 * d) - r.velocity[2]).abs() < 1e-7, "v at {t}");
            assert!(((rp.velocity[2] - rm.velocity[2]) / (2.0 * d) - r.acceleration[2]).abs() < 1e-5, "a at {t}");
        }
    }

    #[test]
    fn time_scaling_hits_its_end_points_at_rest() {
        assert_eq!(quintic_time_scaling(0.0, 2.0), (0.0, 0.0, 0.0));
        assert_eq!(quintic_time_scaling(2.0, 2.0), (1.0, 0.0, 0.0));
        let (s, ds, dds) = quintic_time_scaling(1.0, 2.0);
        assert!((s - 0.5).abs() < 1e-15);
        assert!((ds - 30.0 / 16.0 / 2.0).abs() < 1e-12, "peak ds/dt = 15/(8T)");
        assert!(dds.abs() < 1e-12);
    }

    #[test]
    fn velocity_and_acceleration_are_the_derivatives_of_position() {
        let straight = TrajectoryParams { sine_x_amplitude: 0.05, sine_x_periods: 2.0, ..Default::default() };
        let settled = TrajectoryParams { pick: [0.19, -0.4, 0.1], x_settle: 0.5, ..straight };
        for traj in [straight, settled] {
            derivatives_match(&traj);
        }
    }

    fn derivatives_match(traj: &TrajectoryParams) {
        let d = 1e-5;
        // Between the grid's points: at x_settle the jerk steps, and a central difference there
        // is off by j·d/4.
        for k in 0..40 {
            let t = (k as f64 + 0.5) * traj.duration / 40.0;
            let (r, rp, rm) = (traj.reference(t), traj.reference(t + d), traj.reference(t - d));
            for i in 0..3 {
                let v = (rp.position[i] - rm.position[i]) / (2.0 * d);
                let a = (rp.velocity[i] - rm.velocity[i]) / (2.0 * d);
                assert!((v - r.velocity[i]).abs() < 1e-7, "v[{i}] at t={t}: {v} vs {}", r.velocity[i]);
                assert!((a - r.acceleration[i]).abs() < 1e-5, "a[{i}] at t={t}: {a} vs {}", r.acceleration[i]);
            }
        }
    }

    /// A parcel picked 0.19 m off the place's x: with `x_settle` 0.5 it is centred by mid-way,
    /// where the straight line has it half-way, and y and z do not change.
    #[test]
    fn a_settled_path_reaches_the_place_x_by_its_settle_point() {
        let straight = TrajectoryParams { pick: [0.19, -0.4, 0.1], ..Default::default() };
        let settled = TrajectoryParams { x_settle: 0.5, ..straight };
        let (mid, settled_mid) = (straight.path(0.5).0, settled.path(0.5).0);
        assert!((mid[0] - 0.095).abs() < 1e-12 && settled_mid[0] == 0.0, "{mid:?} {settled_mid:?}");
        assert_eq!((mid[1], mid[2]), (settled_mid[1], settled_mid[2]));
        assert_eq!(settled.path(0.8).0[0], 0.0);
        assert_eq!(settled.path(0.0).0, straight.pick);
        assert!((settled.path(0.25).0[0] - 0.095).abs() < 1e-12, "half-way in x at a quarter of the path");
    }

    #[test]
    fn path_starts_at_pick_ends_at_place_and_lifts_at_midway() {
        let traj = TrajectoryParams::default();
        assert_eq!(traj.reference(0.0).position, traj.pick);
        let end = traj.reference(traj.duration).position;
        for i in 0..3 {
            assert!((end[i] - traj.place[i]).abs() < 1e-15);
        }
        let mid = traj.reference(traj.duration / 2.0).position;
        assert!((mid[2] - (0.1 + 0.2)).abs() < 1e-12);
        assert!(mid[1].abs() < 1e-12);
    }
}
