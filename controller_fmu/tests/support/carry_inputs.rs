//! Inputs that take the controller through every phase to `Done` without a plant: the arms sway
//! about their pre-grasp pose, both fingertips push once squeezing, and during the carry the
//! parcel follows its reference while it turns about the grasp axis (so the spin loop's state
//! moves) and slides away from the fingertips, which stay where they are (so the slip loop
//! raises the squeeze). Afterwards it sits at the place target. [`params`] widens the
//! supervisor's slip and drop bounds so that it lets such a carry run to its end.
//! Include with `#[path = ".../support/carry_inputs.rs"] mod carry_inputs;`.
#![allow(dead_code)]

use controller_fmu::control::{Inputs, Params, Phase};

/// The default parameters with slip and drop bounds that this synthetic carry stays inside.
pub fn params() -> Params {
    let mut p = Params::default();
    p.failure.max_slip = 10.0;
    p.failure.drop_distance = 10.0;
    // Above the synthetic parcel's 0.1 rad turn: its carry runs on without a regrasp.
    p.schedule.regrasp_turn = 0.2;
    p
}

/// Long enough to reach `Done` with the default schedule and trajectory (s), the carry's probe
/// included.
pub const DURATION: f64 = 9.0;

/// The parcel's turn about world x at time `t` of the carry (rad): up to 0.1 rad, and a tilt
/// about y half as large, as a quaternion `[w, x, y, z]`.
pub fn turning_quat(t: f64) -> [f64; 4] {
    let (ax, ay) = (0.05 * (4.0 * t).sin(), 0.025 * (3.0 * t).sin());
    let (qx, qy) = ([ax.cos(), ax.sin(), 0.0, 0.0], [ay.cos(), 0.0, ay.sin(), 0.0]);
    // qx ⊗ qy
    [qx[0] * qy[0], qx[1] * qy[0], qx[0] * qy[2], qx[1] * qy[2]]
}

/// The inputs at time `t`, given the controller's last phase and desired parcel position;
/// `turning` false keeps the parcel's orientation at identity.
pub fn inputs(pregrasp: &[[f64; 7]; 2], pick: [f64; 3], t: f64, phase: Phase, desired: [f64; 3], turning: bool) -> Inputs {
    let squeezing = !matches!(phase, Phase::PreGrasp | Phase::Approach);
    let sway = 0.01 * (3.0 * t).sin();
    let mut q = *pregrasp;
    q[0][1] += sway;
    q[1][3] -= sway;
    let carried = matches!(phase, Phase::Carry | Phase::Release | Phase::Retreat | Phase::Done);
    Inputs {
        time: t,
        q,
        qd: [[0.02 * (3.0 * t).cos(); 7]; 2],
        normal_force: if squeezing { [60.0 + 5.0 * (7.0 * t).sin(), 60.0 - 5.0 * (5.0 * t).sin()] } else { [0.0; 2] },
        parcel_position: if carried { desired } else { pick },
        parcel_quat: if turning && phase == Phase::Carry { turning_quat(t) } else { [1.0, 0.0, 0.0, 0.0] },
    }
}
