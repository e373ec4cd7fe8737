//! All parameters of the controller, with their defaults and their validation.

use serde::{Deserialize, Serialize};

use super::estimator::EstimatorParams;
use super::force_closure::{Eq34Form, ForceClosureParams, SqueezeMass};
pub use crate::model::ChainMode;
use super::hybrid::HybridGains;
use super::joint_space::JointGains;
use super::observer::PerceptionParams;
use super::supervisor::{FailureBounds, Schedule};
use super::timing::TimingLimits;
use super::trajectory::TrajectoryParams;

/// Parameters of the whole controller.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Chain mode of the task-space controller.
    pub chain: ChainMode,
    /// Include Coriolis and centrifugal torques c(θ, θ̇) in the model (the thesis drops them).
    pub coriolis: bool,
    /// Gravity in the world frame (m/s²).
    pub gravity: [f64; 3],
    /// Arm 1's base is at (−d, 0, 0), arm 2's at (+d, 0, 0) rotated by π about z (m).
    pub base_half_spacing: f64,
    /// Parcel size (x, y, z) (m): the approach needs its faces.
    pub parcel_size: [f64; 3],
    /// The parcel's turn about the vertical on the floor (rad, within ±π/4), as perception
    /// sees it.
    pub parcel_yaw: f64,
    /// Push along the turned x faces' normal (the grasp axis turned from world x by
    /// `parcel_yaw`); false: along world x whatever the yaw, and the pushes' couple on the turned
    /// faces squares the parcel.
    pub grasp_along_yaw: bool,
    /// Fingertip sphere radius (m).
    pub fingertip_radius: f64,
    /// Downward pitch of the tool axis from the horizontal (rad). The fingertip is a sphere, so
    /// only reach and the wrist's conditioning decide the tool's orientation.
    pub tool_pitch: f64,
    /// How far the plan may turn the tool's horizontal part from the base's direction toward
    /// the push when no pitch reaches in the base's plane (rad; 0: never).
    pub max_tool_yaw: f64,
    /// When no tool aim reaches with the configured carry, the carry's x reaches the place's by
    /// this path parameter instead (`trajectory.x_settle`; 0: never).
    pub fallback_x_settle: f64,
    /// The fixed timing takes the first tool aim that keeps every phase's duration and whose
    /// carry keeps the chain Jacobian's smallest singular value at least this, else the best
    /// conditioned of those that keep the durations (0: the first that keeps them).
    pub min_carry_sigma: f64,
    /// Force closure controller (eqs. 3.3–3.8).
    pub force_closure: ForceClosureParams,
    /// Mass used for the squeeze.
    pub squeeze_mass: SqueezeMass,
    /// The fixed squeeze mass (kg); also the x-force mass of the non-adaptive controller.
    pub squeeze_mass_kg: f64,
    /// Relative margin on the estimate with `SqueezeMass::EstimatePlusMargin`.
    pub squeeze_margin: f64,
    /// Hybrid force/position gains (eqs. 3.29–3.31).
    pub hybrid: HybridGains,
    /// Joint-space gains: the move to pre-grasp, A3 in `LockedA3` mode, the 7-DoF posture task.
    pub joint: JointGains,
    /// The parcel's path.
    pub trajectory: TrajectoryParams,
    /// Mass estimator (eqs. 3.32–3.41, 4.1).
    pub estimator: EstimatorParams,
    /// Phase durations and distances.
    pub schedule: Schedule,
    /// Failure bounds.
    pub failure: FailureBounds,
    /// What the controller believes of its parcel-pose sensor (the observer's tuning).
    pub perception: PerceptionParams,
    /// Communication (control) step h (s). The thesis runs at 240 Hz.
    pub control_step: f64,
    /// The bounds every phase's timed reference keeps to (velocity margin, acceleration, jerk,
    /// torque margin, squeeze budget); see [`TimingLimits`].
    pub limits: TimingLimits,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            chain: ChainMode::LockedA3,
            coriolis: true,
            gravity: [0.0, 0.0, -9.81],
            base_half_spacing: 0.78,
            parcel_size: [0.2, 0.2, 0.2],
            parcel_yaw: 0.0,
            grasp_along_yaw: true,
            fingertip_radius: 0.04,
            tool_pitch: 0.2,
            max_tool_yaw: 2.4,
            fallback_x_settle: 0.5,
            min_carry_sigma: 0.15,
            force_closure: ForceClosureParams::default(),
            squeeze_mass: SqueezeMass::Fixed,
            squeeze_mass_kg: 8.0,
            squeeze_margin: 0.3,
            hybrid: HybridGains::default(),
            joint: JointGains::default(),
            trajectory: TrajectoryParams::default(),
            estimator: EstimatorParams::default(),
            schedule: Schedule::default(),
            failure: FailureBounds::default(),
            perception: PerceptionParams::default(),
            control_step: 1.0 / 240.0,
            limits: TimingLimits::default(),
        }
    }
}

impl Params {
    /// The thesis's controller as printed: the gains of §4.2.1, no Coriolis, eq. 3.4 as printed
    /// (×μ), the estimate in both M̂ and ĝ (eqs. 3.40–3.41), starting from 0 kg.
    pub fn thesis() -> Self {
        let mut p = Self { coriolis: false, hybrid: HybridGains::THESIS, ..Self::default() };
        p.force_closure.eq34 = Eq34Form::Thesis;
        p.estimator.payload_inertia = true;
        p.estimator.prior_mass_kg = 0.0;
        p
    }

    /// Pick and place heights follow from the parcel resting on the floor: centre at size_z/2.
    /// Sets `trajectory.pick` to `(x, y, size_z/2)` and `trajectory.place` z likewise.
    pub fn with_parcel_on_floor(mut self, size: [f64; 3], pick_xy: [f64; 2], place_xy: [f64; 2]) -> Self {
        self.parcel_size = size;
        self.trajectory.pick = [pick_xy[0], pick_xy[1], 0.5 * size[2]];
        self.trajectory.place = [place_xy[0], place_xy[1], 0.5 * size[2]];
        self
    }

    /// Check every parameter. The error names the parameter and the bound it breaks.
    ///
    /// # Errors
    /// [`ParamError`] for the first parameter out of range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let fc = &self.force_closure;
        let h = &self.hybrid;
        let s = &self.schedule;
        let t = &self.trajectory;
        let checks: &[(&str, &[f64], Bound)] = &[
            ("gravity", &self.gravity, Bound::Finite),
            ("base_half_spacing", &[self.base_half_spacing], Bound::Positive),
            ("parcel_size", &self.parcel_size, Bound::Positive),
            ("parcel_yaw", &[self.parcel_yaw], Bound::QuarterTurn),
            ("fingertip_radius", &[self.fingertip_radius], Bound::Positive),
            ("tool_pitch", &[self.tool_pitch], Bound::Finite),
            ("max_tool_yaw", &[self.max_tool_yaw], Bound::NonNegative),
            ("fallback_x_settle", &[self.fallback_x_settle], Bound::UnitInterval),
            ("min_carry_sigma", &[self.min_carry_sigma], Bound::NonNegative),
            ("force_closure.mu", &[fc.mu], Bound::Positive),
            ("force_closure.safety", &[fc.safety], Bound::AtLeastOne),
            ("force_closure.kp_x", &[fc.kp_x], Bound::NonNegative),
            ("force_closure.kd_x", &[fc.kd_x], Bound::NonNegative),
            ("force_closure.mu_torsion", &[fc.mu_torsion], Bound::Positive),
            ("force_closure.spin_bandwidth", &[fc.spin_bandwidth], Bound::NonNegative),
            ("force_closure.wrist_level_rate", &[fc.wrist_level_rate], Bound::NonNegative),
            ("force_closure.pitch_level_rate", &[fc.pitch_level_rate], Bound::NonNegative),
            ("force_closure.yaw_level_rate", &[fc.yaw_level_rate], Bound::NonNegative),
            ("force_closure.max_internal_force", &[fc.max_internal_force], Bound::NonNegative),
            ("force_closure.slip_onset", &[fc.slip_onset], Bound::NonNegative),
            ("force_closure.slip_speed", &[fc.slip_speed], Bound::NonNegative),
            ("force_closure.slip_time", &[fc.slip_time], Bound::Positive),
            ("force_closure.torsion_hold_time", &[fc.torsion_hold_time], Bound::NonNegative),
            ("squeeze_mass_kg", &[self.squeeze_mass_kg], Bound::Positive),
            ("squeeze_margin", &[self.squeeze_margin], Bound::NonNegative),
            ("hybrid.kp", &h.kp, Bound::NonNegative),
            ("hybrid.ki", &h.ki, Bound::NonNegative),
            ("hybrid.kd", &h.kd, Bound::NonNegative),
            ("hybrid.kfp", &[h.kfp], Bound::NonNegative),
            ("hybrid.kfi", &[h.kfi], Bound::NonNegative),
            ("hybrid.force_damping", &[h.force_damping], Bound::NonNegative),
            ("hybrid.integral_limit", &[h.integral_limit], Bound::NonNegative),
            ("hybrid.force_integral_limit", &[h.force_integral_limit], Bound::NonNegative),
            ("hybrid.a3_hold_ratio", &[h.a3_hold_ratio], Bound::NonNegative),
            ("joint.kp", &[self.joint.kp], Bound::NonNegative),
            ("joint.kd", &[self.joint.kd], Bound::NonNegative),
            ("trajectory.pick", &t.pick, Bound::Finite),
            ("trajectory.place", &t.place, Bound::Finite),
            ("trajectory.lift_height", &[t.lift_height], Bound::NonNegative),
            ("trajectory.duration", &[t.duration], Bound::Positive),
            ("trajectory.sine_x_amplitude", &[t.sine_x_amplitude], Bound::Finite),
            ("trajectory.sine_x_periods", &[t.sine_x_periods], Bound::Finite),
            ("trajectory.x_settle", &[t.x_settle], Bound::UnitIntervalOpen),
            ("estimator.filter_gain", &[self.estimator.filter_gain], Bound::UnitInterval),
            ("estimator.min_regressor", &[self.estimator.min_regressor], Bound::NonNegative),
            ("estimator.prior_mass_kg", &[self.estimator.prior_mass_kg], Bound::NonNegative),
            ("schedule.pregrasp_duration", &[s.pregrasp_duration], Bound::Positive),
            ("schedule.approach_duration", &[s.approach_duration], Bound::Positive),
            ("schedule.squeeze_duration", &[s.squeeze_duration], Bound::Positive),
            ("schedule.release_duration", &[s.release_duration], Bound::Positive),
            ("schedule.retreat_duration", &[s.retreat_duration], Bound::Positive),
            ("schedule.clearance", &[s.clearance], Bound::Positive),
            ("schedule.contact_gap", &[s.contact_gap], Bound::NonNegative),
            ("schedule.set_down_speed", &[s.set_down_speed], Bound::NonNegative),
            ("schedule.set_down_settle_time", &[s.set_down_settle_time], Bound::Positive),
            ("schedule.max_regrasps", &[f64::from(s.max_regrasps)], Bound::AtMostThree),
            ("schedule.regrasp_turn", &[s.regrasp_turn], Bound::NonNegative),
            ("schedule.regrasp_window", &[s.regrasp_window], Bound::NonNegative),
            ("schedule.com_range", &[s.com_range], Bound::AtMostHalf),
            ("schedule.probe_height", &[s.probe_height], Bound::NonNegative),
            ("schedule.probe_duration", &[s.probe_duration], Bound::Positive),
            ("schedule.probe_hold", &[s.probe_hold], Bound::NonNegative),
            ("failure.max_slip", &[self.failure.max_slip], Bound::Positive),
            ("failure.drop_distance", &[self.failure.drop_distance], Bound::Positive),
            ("failure.place_tolerance", &[self.failure.place_tolerance], Bound::Positive),
            ("control_step", &[self.control_step], Bound::Positive),
            ("perception.filter_time_constant", &[self.perception.filter_time_constant], Bound::NonNegative),
            ("perception.turn_time_constant", &[self.perception.turn_time_constant], Bound::NonNegative),
            ("perception.latency", &[self.perception.latency], Bound::NonNegative),
            ("limits.velocity_fraction", &[self.limits.velocity_fraction], Bound::UnitIntervalOpen),
            ("limits.fastest_velocity_fraction", &[self.limits.fastest_velocity_fraction], Bound::UnitIntervalOpen),
            ("limits.fastest_carry_velocity_fraction", &[self.limits.fastest_carry_velocity_fraction], Bound::UnitIntervalOpen),
            ("limits.fastest_acceleration_fraction", &[self.limits.fastest_acceleration_fraction], Bound::UnitIntervalOpen),
            ("limits.fastest_carry_acceleration_fraction", &[self.limits.fastest_carry_acceleration_fraction], Bound::UnitIntervalOpen),
            ("limits.carry_governor_onset", &[self.limits.carry_governor_onset], Bound::UnitIntervalOpen),
            ("limits.wrist_shield_onset", &[self.limits.wrist_shield_onset], Bound::UnitIntervalOpen),
            ("limits.wrist_shield_gain", &[self.limits.wrist_shield_gain], Bound::Positive),
            ("limits.level_speed_fraction", &[self.limits.level_speed_fraction], Bound::UnitInterval),
            ("limits.acceleration", &self.limits.acceleration, Bound::Positive),
            ("limits.jerk", &self.limits.jerk, Bound::Positive),
            ("limits.torque_fraction", &[self.limits.torque_fraction], Bound::UnitIntervalOpen),
            ("limits.squeeze_fraction", &[self.limits.squeeze_fraction], Bound::UnitIntervalOpen),
            ("limits.force_rate", &[self.limits.force_rate], Bound::Positive),
        ];
        for (name, values, bound) in checks {
            for &v in values.iter() {
                if !bound.holds(v) {
                    return Err(ParamError::OutOfRange { parameter: name, value: v, bound: bound.describe() });
                }
            }
        }
        let latency = self.perception.latency;
        if latency > super::observer::MAX_LATENCY_STEPS as f64 * self.control_step {
            return Err(ParamError::OutOfRange { parameter: "perception.latency", value: latency, bound: "must be at most 15 control steps" });
        }
        Ok(())
    }
}

#[derive(Clone, Copy)]
enum Bound {
    Finite,
    Positive,
    NonNegative,
    AtLeastOne,
    UnitInterval,
    UnitIntervalOpen,
    QuarterTurn,
    AtMostThree,
    AtMostHalf,
}

impl Bound {
    fn holds(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Bound::Finite => true,
                Bound::Positive => v > 0.0,
                Bound::NonNegative => v >= 0.0,
                Bound::AtLeastOne => v >= 1.0,
                Bound::UnitInterval => (0.0..=1.0).contains(&v),
                Bound::UnitIntervalOpen => v > 0.0 && v <= 1.0,
                Bound::QuarterTurn => v.abs() <= std::f64::consts::FRAC_PI_4,
                Bound::AtMostThree => (0.0..=3.0).contains(&v),
                Bound::AtMostHalf => (0.0..=0.5).contains(&v),
            }
    }

    fn describe(self) -> &'static str {
        match self {
            Bound::Finite => "must be finite",
            Bound::Positive => "must be finite and > 0",
            Bound::NonNegative => "must be finite and >= 0",
            Bound::AtLeastOne => "must be finite and >= 1",
            Bound::UnitInterval => "must be in [0, 1]",
            Bound::UnitIntervalOpen => "must be in (0, 1]",
            Bound::QuarterTurn => "must be finite and within ±π/4",
            Bound::AtMostThree => "must be 0, 1, 2 or 3",
            Bound::AtMostHalf => "must be in [0, 0.5]: a centre of mass inside the parcel",
        }
    }
}

/// A parameter out of its range, or a geometry the arms cannot reach.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// A parameter out of range: which one, its value, and the bound.
    #[error("parameter {parameter} = {value} {bound}")]
    OutOfRange { parameter: &'static str, value: f64, bound: &'static str },
    /// A pose the task needs is out of an arm's reach.
    #[error("parameter {parameter}: arm {arm} cannot reach the {what} pose ({reason})")]
    Unreachable { parameter: &'static str, arm: usize, what: &'static str, reason: String },
    /// The robot model could not be built.
    #[error("robot model: {0}")]
    Model(String),
}

impl ParamError {
    /// The name of the offending parameter (empty for a model error).
    pub fn parameter(&self) -> &str {
        match self {
            ParamError::OutOfRange { parameter, .. } | ParamError::Unreachable { parameter, .. } => parameter,
            ParamError::Model(_) => "",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_thesis_preset_are_valid() {
        Params::default().validate().unwrap();
        Params::thesis().validate().unwrap();
    }

    #[test]
    fn each_bad_value_names_its_parameter() {
        let cases: Vec<(&str, Box<dyn Fn(&mut Params)>)> = vec![
            ("force_closure.mu", Box::new(|p| p.force_closure.mu = 0.0)),
            ("force_closure.mu", Box::new(|p| p.force_closure.mu = f64::NAN)),
            ("force_closure.safety", Box::new(|p| p.force_closure.safety = 0.5)),
            ("squeeze_mass_kg", Box::new(|p| p.squeeze_mass_kg = -1.0)),
            ("hybrid.kp", Box::new(|p| p.hybrid.kp[4] = -3.0)),
            ("trajectory.duration", Box::new(|p| p.trajectory.duration = 0.0)),
            ("parcel_size", Box::new(|p| p.parcel_size[1] = f64::INFINITY)),
            ("parcel_yaw", Box::new(|p| p.parcel_yaw = -0.8)),
            ("estimator.filter_gain", Box::new(|p| p.estimator.filter_gain = 1.5)),
            ("control_step", Box::new(|p| p.control_step = 0.0)),
        ];
        for (name, spoil) in cases {
            let mut p = Params::default();
            spoil(&mut p);
            let e = p.validate().unwrap_err();
            assert_eq!(e.parameter(), name);
            assert!(e.to_string().contains(name), "{e}");
        }
    }
}
