//! `parcel-lift inspect`: the controller's own robot model (`controller_fmu::model`, from
//! `models/iiwa14.urdf`) of one arm at one configuration: forward kinematics `T_sb`, the body
//! Jacobian `J_b`, `M(θ)`, `g(θ)`, `c(θ, θ̇)`, the task-space inertia `Λ(θ)` and the smallest
//! singular value of `J_b`.
//!
//! Frames as in the model: {s} is the arm's base, {b} the fingertip frame (sphere centre,
//! flange axes); `J_b` and `Λ` are in {b}, rows in twist order [ω; v]. Gravity is the model's
//! default, 9.81 m/s² along the base's −z. With `--lock-a3` the model is the thesis's 6-DoF one
//! (A3 held at 0) and every joint-indexed quantity has the six joints A1, A2, A4…A7.

use anyhow::Result;
use controller_fmu::control::N_JOINTS;
use controller_fmu::model::{Arm, ChainMode, LOCKED_A3_DOFS};
use nalgebra::{SMatrix, SVector};
use serde::Serialize;

use crate::error::InputError;

/// Arguments of `parcel-lift inspect`.
#[derive(Clone, Debug, clap::Args)]
pub struct InspectArgs {
    /// Joint angles A1…A7 (rad), comma-separated, within the joint limits.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
    pub q: Vec<f64>,
    /// Joint velocities A1…A7 (rad/s), comma-separated, for the Coriolis and centrifugal
    /// torques c(θ, θ̇); without it θ̇ = 0 and c = 0.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub qd: Option<Vec<f64>>,
    /// Use the thesis's 6-DoF model with A3 locked at 0 (A3 in --q and --qd must be exactly 0).
    #[arg(long)]
    pub lock_a3: bool,
    /// Print JSON (keys fk, jacobian_body, mass_matrix, gravity, coriolis, lambda, sigma_min).
    #[arg(long)]
    pub json: bool,
}

/// The model at one configuration, as `inspect` prints it. Matrices are lists of rows; n is 7,
/// or 6 with A3 locked.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// `T_sb(θ)`: the fingertip pose in the base frame {s}, 4×4.
    pub fk: Vec<Vec<f64>>,
    /// `J_b(θ)`, 6×n, rows [ω; v], in the fingertip frame {b}.
    pub jacobian_body: Vec<Vec<f64>>,
    /// `M(θ)`, n×n (kg·m²).
    pub mass_matrix: Vec<Vec<f64>>,
    /// `g(θ)`, the torques that hold the arm against gravity (N·m).
    pub gravity: Vec<f64>,
    /// `c(θ, θ̇)`, Coriolis and centrifugal torques (N·m); zero without `--qd`.
    pub coriolis: Vec<f64>,
    /// `Λ(θ) = (J_b M⁻¹ J_bᵀ)⁻¹`, 6×6 in {b}, [ω; v]; `None` (JSON `null`) where J_b has
    /// numerically lost rank (σ_min ≤ 10⁻⁶ σ_max, see [`SINGULAR_RATIO`]) and Λ is undefined.
    pub lambda: Option<Vec<Vec<f64>>>,
    /// The smallest singular value of J_b (0 at a singularity; J_b mixes rad and m).
    pub sigma_min: f64,
    /// Names of the model's joints (A1…), in the order of the joint-indexed quantities.
    #[serde(skip)]
    pub joints: Vec<&'static str>,
}

/// Prints the model at `args.q` (human readable, or JSON with `--json`) on stdout.
///
/// # Errors
/// [`InputError`] (exit code 2) if `--q` or `--qd` does not have 7 values, a value is not
/// finite, an angle is outside its joint's limits, or with `--lock-a3` A3 is not 0.
pub fn run(args: &InspectArgs) -> Result<()> {
    let report = report(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", human(args, &report));
    }
    Ok(())
}

/// The model at `args.q` and `args.qd`.
///
/// # Errors
/// As [`run`].
pub fn report(args: &InspectArgs) -> Result<Report> {
    let q = joint_values("--q", "joint angles", "rad", &args.q)?;
    let qd = match &args.qd {
        Some(v) => joint_values("--qd", "joint velocities", "rad/s", v)?,
        None => [0.0; N_JOINTS],
    };
    let arm7 = Arm::<7>::iiwa14(ChainMode::Full7)?;
    let limits = arm7.limits();
    for (i, &qi) in q.iter().enumerate() {
        let (lo, hi) = (limits.position_lower[i], limits.position_upper[i]);
        if !(lo..=hi).contains(&qi) {
            let name = &arm7.chain().joints()[i].name;
            return Err(InputError(format!(
                "--q: A{} = {qi} rad is outside its joint limits [{lo:.6}, {hi:.6}] rad ({name})",
                i + 1
            ))
            .into());
        }
    }
    if args.lock_a3 {
        for (flag, v) in [("--q", q[2]), ("--qd", qd[2])] {
            if v != 0.0 {
                return Err(InputError(format!("--lock-a3 holds A3 at 0, but {flag} gives A3 = {v}")).into());
            }
        }
        let arm6 = Arm::<6>::iiwa14(ChainMode::LockedA3)?;
        let pick = |v: &[f64; N_JOINTS]| SVector::<f64, 6>::from_fn(|i, _| v[LOCKED_A3_DOFS[i]]);
        Ok(evaluate(&arm6, &pick(&q), &pick(&qd), LOCKED_A3_DOFS.map(|i| JOINT_NAMES[i]).to_vec()))
    } else {
        let (q, qd) = (SVector::<f64, 7>::from(q), SVector::<f64, 7>::from(qd));
        Ok(evaluate(&arm7, &q, &qd, JOINT_NAMES.to_vec()))
    }
}

/// Λ is reported only where `σ_min(J_b) > SINGULAR_RATIO · σ_max(J_b)`. Closer to a singularity
/// its relative rounding error, about cond(J_b)² · ε, exceeds 10⁻⁴ and grows to garbage (upright,
/// where J_b has rank 4, the Cholesky factorisation still "succeeds" with entries of 10⁴⁶).
pub const SINGULAR_RATIO: f64 = 1e-6;

const JOINT_NAMES: [&str; N_JOINTS] = ["A1", "A2", "A3", "A4", "A5", "A6", "A7"];

/// Seven finite values, or an [`InputError`] naming the flag.
fn joint_values(flag: &str, what: &str, unit: &str, v: &[f64]) -> Result<[f64; N_JOINTS]> {
    let Ok(values) = <[f64; N_JOINTS]>::try_from(v) else {
        return Err(InputError(format!("{flag} takes {N_JOINTS} {what} A1…A7 ({unit}), comma-separated; got {}", v.len())).into());
    };
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(InputError(format!("{flag}: A{} = {} is not a finite number", i + 1, values[i])).into());
    }
    Ok(values)
}

fn evaluate<const N: usize>(arm: &Arm<N>, q: &SVector<f64, N>, qd: &SVector<f64, N>, joints: Vec<&'static str>) -> Report {
    let state = arm.state(q);
    let kin = state.kinematics();
    let sigma = kin.jacobian_body_singular_values();
    Report {
        fk: rows(kin.pose()),
        jacobian_body: rows(kin.jacobian_body()),
        mass_matrix: rows(state.mass_matrix()),
        gravity: state.gravity_forces().iter().copied().collect(),
        coriolis: arm.coriolis_forces(&state, qd).iter().copied().collect(),
        lambda: (sigma.min > SINGULAR_RATIO * sigma.max).then(|| state.task_space().ok().map(|t| rows(t.inertia()))).flatten(),
        sigma_min: sigma.min,
        joints,
    }
}

fn rows<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// The human-readable form of a report.
fn human(args: &InspectArgs, r: &Report) -> String {
    use std::fmt::Write as _;
    let n = r.joints.len();
    let cols = r.joints.join(" ");
    let mode = if args.lock_a3 { "6-DoF, A3 locked at 0" } else { "7-DoF" };
    let mut s = String::new();
    let _ = writeln!(s, "iiwa 14 ({mode}), model from models/iiwa14.urdf");
    let _ = writeln!(s, "q  (rad)   = {}", vector(&args.q));
    if let Some(qd) = &args.qd {
        let _ = writeln!(s, "qd (rad/s) = {}", vector(qd));
    }
    let _ = writeln!(s, "\nT_sb: fingertip pose in the base frame {{s}} (m)");
    matrix(&mut s, &r.fk);
    let _ = writeln!(s, "\nJ_b: body Jacobian, 6×{n}, rows [ω; v] in the fingertip frame {{b}}, columns {cols}");
    matrix(&mut s, &r.jacobian_body);
    let _ = writeln!(s, "\nM: mass matrix, {n}×{n} (kg·m²)");
    matrix(&mut s, &r.mass_matrix);
    let _ = writeln!(s, "\ng: gravity torques, {cols} (N·m)");
    let _ = writeln!(s, "  {}", vector(&r.gravity));
    let qd_note = if args.qd.is_some() { "at qd" } else { "qd = 0" };
    let _ = writeln!(s, "\nc: Coriolis and centrifugal torques ({qd_note}), {cols} (N·m)");
    let _ = writeln!(s, "  {}", vector(&r.coriolis));
    let _ = writeln!(s, "\nΛ: task-space inertia, 6×6 in {{b}}, [ω; v]");
    match &r.lambda {
        Some(l) => matrix(&mut s, l),
        None => {
            let _ = writeln!(s, "  undefined: J_b has lost rank (σ_min ≤ 1e-6 σ_max, a singularity)");
        }
    }
    let _ = writeln!(s, "\nσ_min(J_b) = {:.6e}", r.sigma_min);
    s
}

fn vector(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:>12.6}")).collect::<Vec<_>>().join(" ")
}

fn matrix(s: &mut String, m: &[Vec<f64>]) {
    for row in m {
        s.push_str("  ");
        s.push_str(&vector(row));
        s.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(q: &[f64]) -> InspectArgs {
        InspectArgs { q: q.to_vec(), qd: None, lock_a3: false, json: false }
    }

    fn input_error(a: &InspectArgs) -> String {
        let e = report(a).unwrap_err();
        assert!(e.downcast_ref::<InputError>().is_some(), "not an InputError: {e:#}");
        e.to_string()
    }

    const BENT: [f64; 7] = [0.1, 0.5, 0.0, -1.2, 0.3, 0.9, 0.0];

    #[test]
    fn upright_is_singular_with_the_tip_1_366_m_up() {
        let r = report(&args(&[0.0; 7])).unwrap();
        // Sum of the URDF's joint offsets along z: 0.1575 + 0.2025 + 0.2045 + 0.2155 + 0.1845
        // + 0.2155 + 0.081 + flange 0.045 + fingertip 0.06.
        let expected = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.366], [0.0, 0.0, 0.0, 1.0]];
        for (i, row) in expected.iter().enumerate() {
            for (j, &e) in row.iter().enumerate() {
                assert!((r.fk[i][j] - e).abs() < 1e-12, "T_sb[{i}][{j}] = {} (expected {e})", r.fk[i][j]);
            }
        }
        // A1, A3, A5, A7 share the vertical axis through the tip.
        assert!(r.sigma_min < 1e-9, "{}", r.sigma_min);
        assert!(r.lambda.is_none(), "Λ must be undefined upright: {:?}", r.lambda);
        assert_eq!(r.coriolis, vec![0.0; 7]);
        // Upright, gravity loads only A2 and A4, through the small x offsets of the link 2 and
        // link 5 CoMs in the URDF (0.3 mm and 0.1 mm).
        let (a2, a4) = (9.81 * (6.35 * 0.0003 + 3.5 * 0.0001), 9.81 * 3.5 * 0.0001);
        let expected = [0.0, a2, 0.0, -a4, 0.0, 0.0, 0.0];
        for (g, e) in r.gravity.iter().zip(expected) {
            assert!((g - e).abs() < 1e-12, "{:?}", r.gravity);
        }
    }

    #[test]
    fn bent_pose_has_the_model_values_and_shapes() {
        let mut a = args(&BENT);
        a.qd = Some(vec![0.5, -0.4, 0.3, 0.8, -0.2, 0.6, 1.0]);
        let r = report(&a).unwrap();
        assert_eq!((r.fk.len(), r.fk[0].len()), (4, 4));
        assert_eq!((r.jacobian_body.len(), r.jacobian_body[0].len()), (6, 7));
        assert_eq!((r.mass_matrix.len(), r.mass_matrix[0].len()), (7, 7));
        assert_eq!((r.gravity.len(), r.coriolis.len()), (7, 7));
        let lambda = r.lambda.as_ref().expect("Λ is defined away from singularities");
        assert_eq!((lambda.len(), lambda[0].len()), (6, 6));
        assert!(r.sigma_min > 1e-2, "{}", r.sigma_min);
        // The numbers are the model's.
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let (q, qd) = (SVector::<f64, 7>::from(BENT), SVector::<f64, 7>::from_column_slice(a.qd.as_ref().unwrap()));
        let state = arm.state(&q);
        assert_eq!(r.fk, rows(state.kinematics().pose()));
        assert_eq!(r.mass_matrix[3][1], state.mass_matrix()[(3, 1)]);
        assert_eq!(r.jacobian_body[5][0], state.kinematics().jacobian_body()[(5, 0)]);
        assert_eq!(r.gravity, state.gravity_forces().iter().copied().collect::<Vec<_>>());
        assert_eq!(r.coriolis, arm.coriolis_forces(&state, &qd).iter().copied().collect::<Vec<_>>());
        assert!(r.coriolis.iter().any(|c| c.abs() > 1e-3), "{:?}", r.coriolis);
        // A2 holds the bent arm's weight.
        assert!(r.gravity[1].abs() > 10.0, "{:?}", r.gravity);
        // Λ is symmetric.
        for (i, row) in lambda.iter().enumerate() {
            for (j, l) in row.iter().enumerate() {
                assert!((l - lambda[j][i]).abs() <= 1e-9 * lambda[i][i].abs().max(1.0));
            }
        }
    }

    #[test]
    fn locked_a3_drops_a3() {
        let mut a = args(&BENT);
        let full = report(&a).unwrap();
        a.lock_a3 = true;
        let r = report(&a).unwrap();
        assert_eq!(r.joints, ["A1", "A2", "A4", "A5", "A6", "A7"]);
        assert_eq!((r.jacobian_body.len(), r.jacobian_body[0].len()), (6, 6));
        assert_eq!((r.mass_matrix.len(), r.mass_matrix[0].len(), r.gravity.len()), (6, 6, 6));
        for (i, &fi) in LOCKED_A3_DOFS.iter().enumerate() {
            assert!((r.gravity[i] - full.gravity[fi]).abs() < 1e-9);
            for (j, &fj) in LOCKED_A3_DOFS.iter().enumerate() {
                assert!((r.mass_matrix[i][j] - full.mass_matrix[fi][fj]).abs() < 1e-9);
            }
        }
        for i in 0..4 {
            for j in 0..4 {
                assert!((r.fk[i][j] - full.fk[i][j]).abs() < 1e-12);
            }
        }
        // The square J_b of the 6-DoF arm is invertible here, so Λ exists.
        assert!(r.lambda.is_some());
    }

    #[test]
    fn json_has_exactly_the_documented_keys() {
        let r = report(&args(&BENT)).unwrap();
        let v = serde_json::to_value(&r).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["coriolis", "fk", "gravity", "jacobian_body", "lambda", "mass_matrix", "sigma_min"]);
        assert_eq!(v["fk"].as_array().unwrap().len(), 4);
        // Upright Λ is null, the key stays.
        let v0 = serde_json::to_value(report(&args(&[0.0; 7])).unwrap()).unwrap();
        assert!(v0["lambda"].is_null());
    }

    #[test]
    fn wrong_counts_are_input_errors() {
        let msg = input_error(&args(&[1.0, 2.0, 3.0]));
        assert!(msg.contains("--q") && msg.contains("got 3"), "{msg}");
        let mut a = args(&BENT);
        a.qd = Some(vec![0.0; 8]);
        let msg = input_error(&a);
        assert!(msg.contains("--qd") && msg.contains("got 8"), "{msg}");
    }

    #[test]
    fn non_finite_values_are_input_errors() {
        let mut q = BENT;
        q[1] = f64::NAN;
        let msg = input_error(&args(&q));
        assert!(msg.contains("A2") && msg.contains("NaN"), "{msg}");
        let mut a = args(&BENT);
        a.qd = Some(vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, f64::INFINITY]);
        let msg = input_error(&a);
        assert!(msg.contains("--qd") && msg.contains("A7"), "{msg}");
    }

    #[test]
    fn out_of_limit_angles_are_input_errors_naming_joint_and_limit() {
        let mut q = BENT;
        q[3] = -2.2;
        let msg = input_error(&args(&q));
        assert!(msg.contains("A4 = -2.2") && msg.contains("[-2.094395, 2.094395]"), "{msg}");
        // The limits themselves are allowed.
        let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
        let upper: Vec<f64> = arm.limits().position_upper.iter().copied().collect();
        assert!(report(&args(&upper)).is_ok());
    }

    #[test]
    fn locked_a3_requires_a3_zero() {
        let mut q = BENT;
        q[2] = 0.3;
        let mut a = args(&q);
        a.lock_a3 = true;
        let msg = input_error(&a);
        assert!(msg.contains("--lock-a3") && msg.contains("A3 = 0.3"), "{msg}");
        let mut a = args(&BENT);
        a.lock_a3 = true;
        a.qd = Some(vec![0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0]);
        let msg = input_error(&a);
        assert!(msg.contains("--qd"), "{msg}");
    }

    #[test]
    fn human_output_names_every_quantity() {
        let mut a = args(&BENT);
        a.qd = Some(vec![0.1; 7]);
        let text = human(&a, &report(&a).unwrap());
        for label in ["T_sb", "J_b", "M:", "g:", "c:", "Λ:", "σ_min(J_b)"] {
            assert!(text.contains(label), "missing {label}:\n{text}");
        }
    }
}
