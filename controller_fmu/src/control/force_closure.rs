//! Force closure controller (thesis §3.2): how hard the two fingertips squeeze, and how the
//! parcel is positioned along the pushing axis x.
//!
//! Conventions: arm 1 sits at −x and pushes +x, arm 2 sits at +x and pushes −x. The returned
//! per-arm forces are *magnitudes* of the push along each arm's own pushing direction, so both
//! are ≥ 0: a fingertip can push but never pull.

use serde::{Deserialize, Serialize};

/// Standard gravity used by the force closure law (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.81;

/// Which form of eq. 3.4 sets the internal force.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Eq34Form {
    /// Coulomb friction at two contacts: `2 μ N ≥ load`, so `f_i = s·load/μ` and each arm
    /// pushes `f_i/2`. This is the physics, and the default.
    #[default]
    Physics,
    /// The thesis's printed form `f_i = μ·s·load`. It agrees with the physics at μ = 1 only and
    /// demands μ² times less squeeze otherwise. Kept for comparison.
    Thesis,
}

/// Parameters of the force closure controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceClosureParams {
    /// Coulomb friction coefficient μ between fingertip and parcel (> 0).
    pub mu: f64,
    /// Safety factor s ≥ 1 on the load (eq. 3.4).
    pub safety: f64,
    /// Form of eq. 3.4.
    pub eq34: Eq34Form,
    /// Proportional gain of the x position loop (1/s², eq. 3.6). Thesis: 500.
    pub kp_x: f64,
    /// Derivative gain of the x position loop (1/s, eq. 3.6). Thesis: 10.
    pub kd_x: f64,
}

impl Default for ForceClosureParams {
    fn default() -> Self {
        Self { mu: 0.8, safety: 1.5, eq34: Eq34Form::Physics, kp_x: 500.0, kd_x: 10.0 }
    }
}

/// Magnitude of the load the friction must carry: `m·√(a_y² + (a_z + g)²)` (eq. 3.3).
pub fn friction_load(mass: f64, acceleration: [f64; 3]) -> f64 {
    let [_, ay, az] = acceleration;
    mass * ay.hypot(az + STANDARD_GRAVITY)
}

/// Required internal (squeeze) force `f_i` (eq. 3.4); each arm pushes half of it.
pub fn required_internal_force(p: &ForceClosureParams, mass: f64, acceleration: [f64; 3]) -> f64 {
    let load = p.safety * friction_load(mass, acceleration);
    match p.eq34 {
        Eq34Form::Physics => load / p.mu,
        Eq34Form::Thesis => p.mu * load, // eq. 3.4 as printed
    }
}

/// Desired external force on the parcel along +x: feedforward plus PD (eqs. 3.5–3.6), with the
/// error `e = x_d − x` (the thesis prints `x − x_d`, which is positive feedback).
pub fn external_force_x(p: &ForceClosureParams, mass: f64, a_x_desired: f64, e: f64, e_dot: f64) -> f64 {
    mass * (a_x_desired + p.kp_x * e + p.kd_x * e_dot)
}

/// Split internal and external force over the two arms so that neither pulls (eqs. 3.7–3.8).
/// Returns the push magnitudes `[arm 1 (+x), arm 2 (−x)]`; the net force on the parcel along
/// +x is `f[0] − f[1] = f_e`, and `min(f) = f_i/2`.
pub fn split_push_forces(f_internal: f64, f_external: f64) -> [f64; 2] {
    let half = 0.5 * f_internal;
    [half + f_external.max(0.0), half + (-f_external).max(0.0)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_rest_the_physics_form_carries_the_weight_with_two_contacts() {
        let p = ForceClosureParams { mu: 0.5, safety: 1.0, ..Default::default() };
        let f_i = required_internal_force(&p, 4.0, [0.0; 3]);
        // Each contact pushes f_i/2 and holds μ·f_i/2: together exactly m g.
        assert!((2.0 * p.mu * (f_i / 2.0) - 4.0 * STANDARD_GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn thesis_form_demands_mu_squared_less_squeeze() {
        for mu in [0.3, 0.5, 0.8, 1.0, 1.3] {
            let physics = ForceClosureParams { mu, ..Default::default() };
            let thesis = ForceClosureParams { eq34: Eq34Form::Thesis, ..physics };
            let a = [0.3, -1.2, 2.5];
            let ratio = required_internal_force(&thesis, 5.0, a) / required_internal_force(&physics, 5.0, a);
            assert!((ratio - mu * mu).abs() < 1e-12, "μ = {mu}: ratio {ratio}");
        }
    }

    #[test]
    fn load_includes_lateral_and_vertical_acceleration() {
        assert!((friction_load(2.0, [7.0, 3.0, 4.0 - STANDARD_GRAVITY]) - 10.0).abs() < 1e-12);
        // Free fall needs no friction; x acceleration is carried by the normal forces.
        assert!(friction_load(2.0, [5.0, 0.0, -STANDARD_GRAVITY]).abs() < 1e-12);
    }

    #[test]
    fn positive_x_error_pushes_the_parcel_toward_plus_x() {
        let p = ForceClosureParams::default();
        // The parcel lags behind a desired x further along +x: e = x_d − x > 0.
        let f_e = external_force_x(&p, 5.0, 0.0, 0.01, 0.0);
        assert!(f_e > 0.0);
        let [f1, f2] = split_push_forces(40.0, f_e);
        assert!(f1 > f2, "arm 1 (at −x, pushing +x) pushes harder");
        assert!((f1 - f2 - f_e).abs() < 1e-12);
    }

    #[test]
    fn neither_arm_pulls_and_the_squeeze_is_kept() {
        for f_e in [-30.0, -1.0, 0.0, 2.0, 25.0] {
            let f = split_push_forces(40.0, f_e);
            assert!(f[0] >= 20.0 && f[1] >= 20.0);
            assert!((f[0] - f[1] - f_e).abs() < 1e-12);
            assert!((f[0].min(f[1]) - 20.0).abs() < 1e-12);
        }
    }
}
