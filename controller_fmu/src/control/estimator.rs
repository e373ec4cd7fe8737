//! Adaptive mass estimator (thesis §3.4, eqs. 3.32–3.39 and 4.1).
//!
//! Per arm, the forward dynamics with the parcel as a point mass at the fingertip give, joint by
//! joint (eq. 3.38),
//!
//! ```text
//! m_p · (J_bᵀ G_p J_b θ̈ + g_1(θ))  =  τ − g_robot(θ) − c(θ, θ̇) − J_bᵀ F_tip − M_robot(θ) θ̈
//!        └──── regressor φ ────┘      └──────────────────── residual r ────────────────────┘
//! ```
//!
//! so each joint i yields an estimate `m̂_i = r_i / φ_i`. The thesis averages a chosen set of
//! joints and low-pass filters the mean (eq. 3.39/4.1). A joint whose regressor passes through
//! zero (the thesis's joints 1, 4 and 6) makes its `m̂_i` blow up; the least-squares form
//! `m̂ = Σ φ_i r_i / Σ φ_i²` over the chosen joints weights each joint by how much it sees the
//! mass, and is offered as the better option.

use serde::{Deserialize, Serialize};

/// How the per-joint estimates are combined into one sample before filtering.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateCombination {
    /// The thesis: the plain mean of `r_i / φ_i` over the selected joints (eq. 3.39).
    #[default]
    Mean,
    /// Least squares over the selected joints: `Σ φ_i r_i / Σ φ_i²`.
    LeastSquares,
}

/// Parameters of the mass estimator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorParams {
    /// Use the estimate in the model and the x force (eqs. 3.40–3.41). Off: the thesis's
    /// non-adaptive controller (the estimate is still computed and reported).
    pub adaptive: bool,
    /// Which joints A1…A7 contribute. Thesis: its joints 2 and 3 of the 6-DoF arm, i.e. A2, A4.
    pub joints: [bool; 7],
    /// Filter gain K_filter per control step (eq. 3.39). Thesis: 0.05 at 240 Hz.
    pub filter_gain: f64,
    /// How the selected joints are combined.
    pub combination: EstimateCombination,
    /// A joint whose regressor |φ_i| is below this (N·m per kg) is skipped in the mean.
    pub min_regressor: f64,
    /// Put the estimated payload into the mass matrix too (eq. 3.40), not only into gravity
    /// (eq. 3.41). The thesis does; off by default, because the parcel hangs on the fingertips
    /// through compliant friction contacts, not rigidly: scaling the feedback by the parcel's
    /// inertia raises the gains the arm alone sees above that coupling's resonance, and at
    /// 240 Hz the normal forces then oscillate at the Nyquist rate (measured: 5 kg, 0.2 m,
    /// 2 s: contact lost 0.6 s into the carry with it, success without).
    pub payload_inertia: bool,
}

impl Default for EstimatorParams {
    fn default() -> Self {
        Self {
            adaptive: true,
            joints: [false, true, false, true, false, false, false],
            filter_gain: 0.05,
            combination: EstimateCombination::Mean,
            min_regressor: 0.5,
            payload_inertia: false,
        }
    }
}

/// One sample of the parcel mass carried by one arm, from the residual `r` and regressor `φ`
/// of eq. 3.38, over the selected joints. `None` when no selected joint sees the mass.
pub fn mass_sample<const N: usize>(
    p: &EstimatorParams,
    joint_of_dof: &[usize; N],
    residual: &[f64; N],
    regressor: &[f64; N],
) -> Option<f64> {
    let (mut num, mut den, mut count) = (0.0, 0.0, 0usize);
    for k in 0..N {
        let (r, phi) = (residual[k], regressor[k]);
        if !p.joints[joint_of_dof[k]] || phi.abs() < p.min_regressor {
            continue;
        }
        match p.combination {
            EstimateCombination::Mean => num += r / phi, // eq. 3.38, joint by joint
            EstimateCombination::LeastSquares => {
                num += phi * r;
                den += phi * phi;
            }
        }
        count += 1;
    }
    match (count, p.combination) {
        (0, _) => None,
        (n, EstimateCombination::Mean) => Some(num / n as f64),
        (_, EstimateCombination::LeastSquares) => Some(num / den),
    }
}

/// First-order filter of eq. 3.39: `m̂(k) = m̂(k−1) + K (sample − m̂(k−1))`.
pub fn filter_mass(previous: f64, sample: f64, gain: f64) -> f64 {
    previous + gain * (sample - previous)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOFS: [usize; 6] = [0, 1, 3, 4, 5, 6];

    #[test]
    fn recovers_a_mass_from_consistent_residuals() {
        let phi = [0.0, 9.0, -3.0, 0.1, 2.0, 1e-9];
        let residual = phi.map(|f| 2.5 * f);
        for combination in [EstimateCombination::Mean, EstimateCombination::LeastSquares] {
            let p = EstimatorParams { joints: [true; 7], combination, ..Default::default() };
            let m = mass_sample(&p, &DOFS, &residual, &phi).unwrap();
            assert!((m - 2.5).abs() < 1e-12, "{combination:?}: {m}");
        }
    }

    #[test]
    fn thesis_selection_uses_a2_and_a4_only() {
        let p = EstimatorParams::default();
        let phi = [5.0, 8.0, 4.0, 5.0, 5.0, 5.0];
        // A2 (dof 1) says 2 kg, A4 (dof 2) says 3 kg, the others say nonsense.
        let residual = [100.0, 16.0, 12.0, -100.0, 1e6, 7.0];
        assert_eq!(mass_sample(&p, &DOFS, &residual, &phi), Some(2.5));
    }

    #[test]
    fn no_sample_when_no_selected_joint_sees_the_mass() {
        let p = EstimatorParams::default();
        assert_eq!(mass_sample(&p, &DOFS, &[1.0; 6], &[0.0; 6]), None);
    }

    #[test]
    fn filter_converges_geometrically() {
        let mut m = 0.0;
        for _ in 0..100 {
            m = filter_mass(m, 4.0, 0.05);
        }
        let expected = 4.0 * (1.0 - 0.95f64.powi(100));
        assert!((m - expected).abs() < 1e-12);
    }
}
