//! Force closure controller (thesis §3.2): how hard the two fingertips squeeze, and how the
//! parcel is positioned along the pushing axis x.
//!
//! Conventions: arm 1 sits at −x and pushes +x, arm 2 sits at +x and pushes −x. The returned
//! per-arm forces are *magnitudes* of the push along each arm's own pushing direction, so both
//! are ≥ 0: a fingertip can push but never pull.
//!
//! The whole squeeze and push law of one step lives here: the mass the squeeze is sized for,
//! eq. 3.4 and its torsional and slip extensions, the x loop (eqs. 3.5–3.6), the ramps at
//! squeeze and release, and the split over the arms (eqs. 3.7–3.8).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::supervisor::Phase;
use super::trajectory::{ParcelReference, quintic_time_scaling};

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
    /// Torsional friction coefficient μ_t between fingertip and parcel (m): a contact holds a
    /// moment about its normal of at most μ_t times its normal force (MuJoCo's torsional
    /// friction, about the radius of the contact patch).
    pub mu_torsion: f64,
    /// Bandwidth ω of the loop that holds the parcel's orientation about the grasp axis through
    /// torsional friction (rad/s; its three closed-loop poles are at −ω); 0 switches it off.
    pub spin_bandwidth: f64,
    /// Rate at which both tools' orientation target turns about the grasp axis against the
    /// parcel's turn (1/s), so that the wrists level a parcel that turned between the
    /// fingertips; 0 keeps the target fixed, as does the spin loop off. See [`GripState::wrist_turn`](super::grip::GripState).
    pub wrist_level_rate: f64,
    /// Rate at which the line between the fingertips' targets tilts about the horizontal axis
    /// across it (world y) against the parcel's pitch (1/s): the fingertips level a parcel whose
    /// heavier side hangs; 0 keeps the line level. See [`GripState::grasp_tilt`](super::grip::GripState).
    pub pitch_level_rate: f64,
    /// Rate at which the line between the fingertips' targets turns about the vertical against
    /// the parcel's yaw away from its yaw on the floor (1/s): the fingertips turn back a parcel
    /// that the carry or a regrasp turned about the vertical; 0 keeps the line's heading. See
    /// [`GripState::grasp_turn`](super::grip::GripState).
    pub yaw_level_rate: f64,
    /// Upper bound of the internal force that the torsional requirement or slip may demand (N);
    /// the fingertips each push half of it.
    pub max_internal_force: f64,
    /// Slip of the parcel between the fingertips since lift-off beyond which it counts as
    /// sliding (m); see [`slip_internal_force`].
    pub slip_onset: f64,
    /// Slip speed above which the parcel counts as sliding (m/s).
    pub slip_speed: f64,
    /// Time constant with which sliding raises the internal force toward `safety` times itself
    /// (s).
    pub slip_time: f64,
    /// Run the x loop (eq. 3.6) on through the release toward the place, faded with the
    /// squeeze.
    pub release_x_loop: bool,
    /// Each fingertip pushes toward the other, along the line between them, while it holds the
    /// parcel (carry, regrasp, release), instead of along the plan's fixed grasp axis (the
    /// thesis's x); see [`push_direction`].
    pub push_between_tips: bool,
    /// Time constant over which the squeeze keeps the spin loop's torsional demand as it falls
    /// (s), see [`held_demand`](super::grip::held_demand); 0: this step's demand alone.
    pub torsion_hold_time: f64,
}

impl Default for ForceClosureParams {
    fn default() -> Self {
        Self {
            mu: 0.8,
            safety: 1.5,
            eq34: Eq34Form::Physics,
            kp_x: 500.0,
            kd_x: 10.0,
            mu_torsion: 0.02,
            spin_bandwidth: 10.0,
            wrist_level_rate: 5.0,
            pitch_level_rate: 1.0,
            yaw_level_rate: 1.0,
            max_internal_force: 600.0,
            slip_onset: 0.006,
            slip_speed: 0.03,
            slip_time: 0.02,
            release_x_loop: true,
            push_between_tips: true,
            torsion_hold_time: 0.05,
        }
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

/// The moment about the grasp axis (+x) that both fingertips together exert on the parcel to
/// hold its lift-off orientation (N·m), from its measured turn `spin` (rad), turn rate
/// `spin_rate` (rad/s) and the integral of the turn `spin_integral` (rad·s): a PID whose three
/// closed-loop poles sit at −ω for the parcel's inertia about the axis,
/// `M = −I (3ω² θ + 3ω θ̇ + ω³ ∫θ)`, `I = m (s_y² + s_z²)/12` (a uniform box of `mass`, `size`).
///
/// Not in the thesis, whose fingertips hold the parcel's orientation only through the wrists'
/// stiffness about the tool axis; that is soft (the model sees A7 and the tool there, about
/// 1e-3 kg·m², some 10 N·m/rad), so a centre of mass a distance d off the axis turns the
/// parcel and the arms with it (§4.4: "the parcel slightly rotates, causing the robot to
/// slip"). At rest the integral term carries the gravity moment `m g d`, which is how the
/// controller learns it without knowing d.
pub fn spin_holding_moment(p: &ForceClosureParams, mass: f64, size: &[f64; 3], spin: f64, spin_rate: f64, spin_integral: f64) -> f64 {
    let inertia = mass * (size[1] * size[1] + size[2] * size[2]) / 12.0;
    let w = p.spin_bandwidth;
    -inertia * (3.0 * w * w * spin + 3.0 * w * spin_rate + w * w * w * spin_integral)
}

/// The internal force that a moment `moment` about the grasp axis needs (N): the two contacts
/// lie on the axis, so the only moment they exert about it is torsional friction, at most
/// `μ_t N` each, `μ_t f_i` together (each pushes N = f_i/2). The torsional analogue of eq. 3.4,
/// with the same safety factor: `f_i ≥ s |M| / μ_t`, bounded by `max_internal_force`.
pub fn torsional_internal_force(p: &ForceClosureParams, moment: f64) -> f64 {
    (p.safety * moment.abs() / p.mu_torsion).min(p.max_internal_force)
}

/// The internal force that slip demands (N). Eq. 3.4 squeezes for an assumed mass (the
/// estimate only starts once the parcel is off the floor) and the believed μ; a heavier parcel
/// slides between the fingertips as they lift. While it slides ([`is_sliding`]) a friction is
/// saturated, so `f_i` must grow past
/// `safety` times itself: `floor` is raised toward that with time constant `slip_time`, up to
/// `max_internal_force`, and never lowered. The internal force is at least `floor`.
pub fn slip_internal_force(p: &ForceClosureParams, floor: f64, f_internal: f64, slipping: bool, h: f64) -> f64 {
    if !slipping {
        return floor;
    }
    let f = f_internal.max(floor);
    (f + (p.safety - 1.0) * f * h / p.slip_time).min(p.max_internal_force).max(floor)
}

/// Whether the parcel slides between the fingertips: slipped more than `slip_onset` since
/// lift-off (m) and still slipping faster than `slip_speed`.
pub fn is_sliding(p: &ForceClosureParams, slip: f64, slip_rate: f64) -> bool {
    slip > p.slip_onset && slip_rate > p.slip_speed
}

/// Desired external force on the parcel along +x: feedforward plus PD (eqs. 3.5–3.6), with the
/// error `e = x_d − x` (the thesis prints `x − x_d`, which is positive feedback).
pub fn external_force_x(p: &ForceClosureParams, mass: f64, a_x_desired: f64, e: f64, e_dot: f64) -> f64 {
    mass * (a_x_desired + p.kp_x * e + p.kd_x * e_dot)
}

/// The direction fingertip `arm` pushes along (world unit vector), with the fingertips at
/// `tips` and `push` the plan's direction for it. Pushed along a fixed axis, the two pushes
/// P = f_i/2 form a couple once the line between the fingertips turns about the vertical by ψ:
/// 2 P ℓ sin ψ over the lever ℓ from the line's middle to a fingertip, turning it further, a
/// negative yaw stiffness that grows with the squeeze. It drove `thesis` episode 810 (seed 1:
/// 5.9 kg, squeezed 150 → 560 N through the carry) into a yaw oscillation of 0.45 s that grew
/// from 0.1° to 13° over the carry's descent. Pushed toward each other the pushes stay on one
/// line and make no couple. `push` itself where the fingertips coincide or cross.
pub fn push_direction(tips: &[Vector3<f64>; 2], arm: usize, push: &Vector3<f64>) -> Vector3<f64> {
    let line = tips[1 - arm] - tips[arm];
    let length = line.norm();
    if length < 1e-6 || line.dot(push) <= 0.0 {
        return *push;
    }
    line / length
}

/// Split internal and external force over the two arms so that neither pulls (eqs. 3.7–3.8).
/// Returns the push magnitudes `[arm 1 (+x), arm 2 (−x)]`; the net force on the parcel along
/// +x is `f[0] − f[1] = f_e`, and `min(f) = f_i/2`.
pub fn split_push_forces(f_internal: f64, f_external: f64) -> [f64; 2] {
    let half = 0.5 * f_internal;
    [half + f_external.max(0.0), half + (-f_external).max(0.0)]
}

/// The mass used in the squeeze law (eq. 3.4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SqueezeMass {
    /// A fixed mass, `squeeze_mass_kg` (the thesis: 8 kg, the most the system may lift).
    #[default]
    Fixed,
    /// The estimate times `1 + squeeze_margin`, never below `squeeze_mass_kg` until the
    /// estimate is trusted (the parcel lifted and the estimator settled).
    EstimatePlusMargin,
}


/// The squeeze of one step, after the ramps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Squeeze {
    /// Internal force f_i (N).
    pub internal: f64,
    /// External force along +x, f_e (N).
    pub external: f64,
    /// Each arm's push along its own direction (N).
    pub push: [f64; 2],
}

/// What this step's squeeze and push are computed from.
#[derive(Clone, Copy, Debug)]
pub struct SqueezeDemand {
    pub phase: Phase,
    /// Time since the phase began, and its duration (s).
    pub since: f64,
    pub phase_duration: f64,
    /// Eq. 3.4's internal force for the squeeze mass.
    pub eq34: f64,
    /// The spin loop's moment demand (N·m) and the slip loop's squeeze floor (N), held from
    /// lift-off until release.
    pub moment_demand: f64,
    pub slip_force: f64,
    /// The mass the x loop accelerates (kg).
    pub x_mass: f64,
    /// Desired and measured parcel x (m) and ẋ (m/s).
    pub x_desired: f64,
    pub v_desired: f64,
    pub x: f64,
    pub v: f64,
    /// Desired parcel acceleration along x (m/s²).
    pub a_desired: f64,
}

/// The mass eq. 3.4 sizes the squeeze for: the fixed squeeze mass, or with
/// [`SqueezeMass::EstimatePlusMargin`] during the carry the estimate `m_hat` times `1 + margin`,
/// not below the fixed mass until the estimate reaches half of it.
pub fn squeeze_mass(choice: SqueezeMass, fixed: f64, margin: f64, carrying: bool, m_hat: f64) -> f64 {
    match choice {
        SqueezeMass::EstimatePlusMargin if carrying && m_hat > 0.0 => (m_hat * (1.0 + margin)).max(fixed.min(m_hat * 2.0)),
        _ => fixed,
    }
}

/// The squeeze and push of one step. The squeeze carries the weight (eq. 3.4), the moment
/// (its torsional analogue) and what slip asked for, the last two until release; it ramps up
/// over the first half of the squeeze phase and down over the release; the x loop (eq. 3.6)
/// runs during the carry and, with `release_x_loop`, the release; the split keeps either arm
/// from pulling (eqs. 3.7–3.8). `push_capacity`: the most each arm can push inside its torque
/// bound (N), [`ArmEval::push_capacity`](super::arm_eval::ArmEval::push_capacity), called only
/// when the squeeze is not zero.
pub fn squeeze_and_push(p: &ForceClosureParams, d: &SqueezeDemand, push_capacity: impl FnOnce() -> [f64; 2]) -> Squeeze {
    let internal = match d.phase {
        Phase::Carry | Phase::Regrasp | Phase::Release => d.eq34.max(torsional_internal_force(p, d.moment_demand)).max(d.slip_force),
        _ => d.eq34,
    };
    // Both tools are force-controlled along x: without the loop the pair drifts together.
    let x_loop = match d.phase {
        Phase::Carry | Phase::Regrasp => true,
        Phase::Release => p.release_x_loop,
        _ => false,
    };
    let external = if x_loop { external_force_x(p, d.x_mass, d.a_desired, d.x_desired - d.x, d.v_desired - d.v) } else { 0.0 };
    let ramp = squeeze_ramp(d.phase, d.since, d.phase_duration);
    let (internal, external) = (internal * ramp, external * ramp);
    // No more squeeze than both arms can push with the x force on top: past it a joint saturates.
    // The bound is 0 or more, so a squeeze of +0 (every phase but the squeeze's, the carry, the
    // regrasp and the release) stays +0 without it, and the capacities are not computed.
    let internal = if internal.to_bits() == 0 {
        internal
    } else {
        let capacity = push_capacity();
        let half = (capacity[0] - external.max(0.0)).min(capacity[1] - (-external).max(0.0));
        internal.min(2.0 * half.max(0.0))
    };
    Squeeze { internal, external, push: split_push_forces(internal, external) }
}

/// The share of the full squeeze at `since` s into `phase` of `duration`: ramped up over the
/// squeeze's first half, whole through the carry, ramped down over the release. Through the
/// release it is also the share of the parcel's weight and turning moment the fingertips still
/// carry, so the payload model and the spin moment follow it down instead of dropping at once.
/// A regrasp holds it while it lowers the parcel, over its first half, and ramps it down over
/// the second.
pub fn squeeze_ramp(phase: Phase, since: f64, duration: f64) -> f64 {
    match phase {
        Phase::Squeeze => smooth_ramp(since / (0.5 * duration)),
        Phase::Carry => 1.0,
        Phase::Regrasp => 1.0 - smooth_ramp((since - 0.5 * duration) / (0.5 * duration)),
        Phase::Release => 1.0 - smooth_ramp(since / duration),
        _ => 0.0,
    }
}

/// The parcel reference's position along the grasp `axis` and its rates, for [`SqueezeDemand`].
pub fn reference_along(r: &ParcelReference, axis: &Vector3<f64>) -> (f64, f64, f64) {
    let along = |v: &[f64; 3]| Vector3::from(*v).dot(axis);
    (along(&r.position), along(&r.velocity), along(&r.acceleration))
}

/// 0 → 1 over x ∈ [0, 1] with zero slope and curvature at both ends (the quintic).
fn smooth_ramp(x: f64) -> f64 {
    quintic_time_scaling(x, 1.0).0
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
    fn the_pushes_between_turned_fingertips_make_no_couple() {
        // The line between the fingertips turned by ψ about the vertical, P each.
        let (l, psi, p) = (0.144, 0.05_f64, 300.0);
        let u = Vector3::new(psi.cos(), psi.sin(), 0.0);
        let tips = [-u * l, u * l];
        let plan = [Vector3::x(), -Vector3::x()];
        let moment = |d: [Vector3<f64>; 2]| (0..2).map(|a| tips[a].cross(&(d[a] * p)).z).sum::<f64>();
        let along = [0, 1].map(|a| push_direction(&tips, a, &plan[a]));
        assert!((along[0] - u).norm() < 1e-15 && (along[1] + u).norm() < 1e-15, "{along:?}");
        assert!(moment(along).abs() < 1e-12);
        // Along the fixed axis: the couple 2 P ℓ sin ψ, turning the line further (+z for ψ > 0).
        assert!((moment(plan) - 2.0 * p * l * psi.sin()).abs() < 1e-12, "{}", moment(plan));
        // Fingertips that coincide or crossed keep the plan's direction.
        assert_eq!(push_direction(&[Vector3::zeros(); 2], 0, &plan[0]), plan[0]);
        assert_eq!(push_direction(&[tips[1], tips[0]], 0, &plan[0]), plan[0]);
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
    fn the_spin_loop_pushes_back_and_its_moment_sets_the_torsional_squeeze() {
        let p = ForceClosureParams::default();
        // Turned +x, turning further, or turned for a while: a moment about −x.
        for (spin, rate, integral) in [(0.01, 0.0, 0.0), (0.0, 0.1, 0.0), (0.0, 0.0, 0.01)] {
            assert!(spin_holding_moment(&p, 6.0, &[0.3; 3], spin, rate, integral) < 0.0);
        }
        // A 6 kg parcel with its CoM 0.075 m off the axis needs 4.4 N·m: at μ_t = 0.01 m and
        // s = 1.5, f_i = 662 N at μ_t = 0.01 m: more than the bound.
        let m = 6.0 * STANDARD_GRAVITY * 0.075;
        let p = ForceClosureParams { mu_torsion: 0.01, ..p };
        assert_eq!(torsional_internal_force(&p, m), p.max_internal_force);
        let unbounded = ForceClosureParams { max_internal_force: 1e4, ..p };
        assert!((torsional_internal_force(&unbounded, -m) - 1.5 * m / 0.01).abs() < 1e-9);
    }

    #[test]
    fn only_a_sliding_parcel_raises_the_squeeze_and_never_past_the_bound() {
        let p = ForceClosureParams::default();
        let h = 1.0 / 240.0;
        // Within the onset, or not sliding: nothing changes.
        assert_eq!(spin_or_slip_free(&p, h), (0.0, 0.0));
        // Sliding: the squeeze grows at (s − 1)/slip_time per second of its value.
        let f = slip_internal_force(&p, 0.0, 150.0, is_sliding(&p, 0.01, 0.1), h);
        assert!((f - 150.0 * (1.0 + 0.5 * h / p.slip_time)).abs() < 1e-9, "{f}");
        let mut floor = 0.0;
        for _ in 0..1000 {
            floor = slip_internal_force(&p, floor, 150.0, true, h);
        }
        assert_eq!(floor, p.max_internal_force);
    }

    fn spin_or_slip_free(p: &ForceClosureParams, h: f64) -> (f64, f64) {
        (slip_internal_force(p, 0.0, 150.0, is_sliding(p, 0.002, 0.5), h), slip_internal_force(p, 0.0, 150.0, is_sliding(p, 0.02, 0.0), h))
    }

    /// Half-way through the squeeze's ramp (a quarter of the phase) the squeeze is half of
    /// eq. 3.4's; during the carry the torsional demand wins when it is the largest, and the x
    /// loop pushes toward the reference; half-way through the release it is half again.
    #[test]
    fn the_squeeze_ramps_takes_the_largest_demand_and_pushes_along_x() {
        let p = ForceClosureParams::default();
        let d = SqueezeDemand {
            phase: Phase::Squeeze,
            since: 0.25,
            phase_duration: 1.0,
            eq34: 150.0,
            moment_demand: 3.0,
            slip_force: 0.0,
            x_mass: 5.0,
            x_desired: 0.01,
            v_desired: 0.0,
            x: 0.0,
            v: 0.0,
            a_desired: 0.0,
        };
        let free = || [f64::INFINITY; 2];
        let s = squeeze_and_push(&p, &d, free);
        assert!((s.internal - 75.0).abs() < 1e-12 && s.external == 0.0, "{s:?}");
        let carry = squeeze_and_push(&p, &SqueezeDemand { phase: Phase::Carry, ..d }, free);
        assert!((carry.internal - torsional_internal_force(&p, 3.0)).abs() < 1e-12, "{carry:?}");
        assert!((carry.external - 5.0 * 500.0 * 0.01).abs() < 1e-12);
        assert!((carry.push[0] - carry.push[1] - carry.external).abs() < 1e-12);
        let release = squeeze_and_push(&p, &SqueezeDemand { phase: Phase::Release, since: 0.5, ..d }, free);
        assert!((release.internal - 0.5 * torsional_internal_force(&p, 3.0)).abs() < 1e-12, "{release:?}");
        // The x loop runs on through the release, faded with the squeeze.
        assert!((release.external - 0.5 * carry.external).abs() < 1e-12, "{release:?}");
        let unheld = ForceClosureParams { release_x_loop: false, ..p };
        assert_eq!(squeeze_and_push(&unheld, &SqueezeDemand { phase: Phase::Release, since: 0.5, ..d }, free).external, 0.0);
        assert_eq!(squeeze_and_push(&p, &SqueezeDemand { phase: Phase::Retreat, ..d }, free).push, [0.0; 2]);
        // An arm that can push 100 N with the x force's 25 N on it leaves 75 N each: 150 N of squeeze.
        let capped = squeeze_and_push(&p, &SqueezeDemand { phase: Phase::Carry, ..d }, || [100.0, 400.0]);
        assert!((capped.internal - 150.0).abs() < 1e-12 && (capped.push[0] - 100.0).abs() < 1e-12, "{capped:?}");
        // The share held is continuous from the carry into the release and gone at its end.
        assert_eq!((squeeze_ramp(Phase::Carry, 9.0, 2.0), squeeze_ramp(Phase::Release, 0.0, 0.4)), (1.0, 1.0));
        assert_eq!((squeeze_ramp(Phase::Release, 0.4, 0.4), squeeze_ramp(Phase::Retreat, 0.0, 0.6)), (0.0, 0.0));
        assert!((squeeze_mass(SqueezeMass::EstimatePlusMargin, 8.0, 0.3, true, 7.0) - 9.1).abs() < 1e-12);
        assert_eq!(squeeze_mass(SqueezeMass::EstimatePlusMargin, 8.0, 0.3, true, 6.0), 8.0, "not below the fixed mass");
        assert_eq!(squeeze_mass(SqueezeMass::EstimatePlusMargin, 8.0, 0.3, true, 3.0), 6.0);
        assert_eq!(squeeze_mass(SqueezeMass::EstimatePlusMargin, 8.0, 0.3, false, 6.0), 8.0);
        assert_eq!(squeeze_mass(SqueezeMass::Fixed, 8.0, 0.3, true, 6.0), 8.0);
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
