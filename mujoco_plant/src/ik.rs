//! Numerical inverse kinematics on the MuJoCo model, for setting up scenes (start
//! configurations in tests, benches and experiments). Not part of the controller.

use mujoco_rs::prelude::*;
use plant_api::N_JOINTS;

use crate::plant::ArmIndices;

/// A fingertip goal: the sphere centre at `position` (world, m) and, optionally, the tool
/// axis (the fingertip frame's z axis, i.e. the flange's) along the unit vector `tool_axis`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingertipGoal {
    /// Target of the fingertip site, world, m.
    pub position: [f64; 3],
    /// Target direction of the tool axis, world, unit vector; `None` leaves it free.
    pub tool_axis: Option<[f64; 3]>,
}

/// IK did not reach the goal.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("fingertip IK did not converge: position error {position_error} m, axis error {axis_error} after {iterations} iterations")]
pub struct IkError {
    /// Remaining position error, m.
    pub position_error: f64,
    /// Remaining tool-axis error (sine of the angle).
    pub axis_error: f64,
    /// Iterations used.
    pub iterations: usize,
}

/// Damped-least-squares IK for one arm: starting from `q_init` (with every other joint of the
/// model at its `qpos0`), iterates `Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` with MuJoCo's site Jacobian
/// (`mj_jacSite`) until the position error is below 1e-9 m and the axis error below 1e-9,
/// clamping to the joint ranges.
///
/// # Errors
/// [`IkError`] if it has not converged after 500 iterations.
pub fn fingertip_ik(model: &MjModel, arm: &ArmIndices, goal: &FingertipGoal, q_init: [f64; N_JOINTS]) -> Result<[f64; N_JOINTS], IkError> {
    const ITERATIONS: usize = 500;
    let mut data = MjData::new(model);
    let nv = model.ffi().nv as usize;
    let ranges: [[f64; 2]; N_JOINTS] = std::array::from_fn(|j| {
        let jnt = model.dof_jntid()[arm.dof[j]] as usize;
        model.jnt_range()[jnt]
    });
    let limited: [bool; N_JOINTS] = std::array::from_fn(|j| model.jnt_limited()[model.dof_jntid()[arm.dof[j]] as usize]);
    let mut q = q_init;
    let (mut ep, mut ea) = (f64::INFINITY, f64::INFINITY);
    for it in 0..ITERATIONS {
        {
            let qpos = data.qpos_mut();
            for (adr, v) in arm.qpos.iter().zip(&q) {
                qpos[*adr] = *v;
            }
        }
        data.forward_kinematics();
        let p = data.site_xpos()[arm.fingertip_site];
        let m = data.site_xmat()[arm.fingertip_site];
        let z = [m[2], m[5], m[8]];
        let e_p: [f64; 3] = std::array::from_fn(|i| goal.position[i] - p[i]);
        let e_r = match goal.tool_axis {
            Some(a) => cross(z, a),
            None => [0.0; 3],
        };
        ep = norm(e_p);
        ea = match goal.tool_axis {
            Some(a) => norm(e_r).max(if dot(z, a) < 0.0 { 1.0 } else { 0.0 }),
            None => 0.0,
        };
        if ep < 1e-9 && ea < 1e-9 {
            return Ok(q);
        }
        let (jp, jr) = data.jac_site(true, true, arm.fingertip_site);
        let rows = if goal.tool_axis.is_some() { 6 } else { 3 };
        let mut jac = [[0.0; N_JOINTS]; 6];
        let mut e = [0.0; 6];
        for r in 0..3 {
            jac[r] = arm.dof.map(|d| jp[r * nv + d]);
            e[r] = e_p[r];
            if rows == 6 {
                jac[3 + r] = arm.dof.map(|d| jr[r * nv + d]);
                e[3 + r] = e_r[r];
            }
        }
        // Damping shrinks near the goal so the last iterations are Newton steps.
        let lambda2 = (1e-2 * (ep + ea)).min(1e-2).powi(2) + 1e-12;
        let mut a = [[0.0; 6]; 6];
        for i in 0..rows {
            for k in 0..rows {
                a[i][k] = (0..N_JOINTS).map(|j| jac[i][j] * jac[k][j]).sum::<f64>() + if i == k { lambda2 } else { 0.0 };
            }
        }
        let y = solve_spd(&mut a, e, rows);
        // Limit the step so far-off starts stay in the linear regime.
        let mut dq: [f64; N_JOINTS] = std::array::from_fn(|j| (0..rows).map(|i| jac[i][j] * y[i]).sum());
        let s = dq.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if s > 0.2 {
            dq = dq.map(|v| v * 0.2 / s);
        }
        for j in 0..N_JOINTS {
            q[j] += dq[j];
            if limited[j] {
                q[j] = q[j].clamp(ranges[j][0], ranges[j][1]);
            }
        }
        if it + 1 == ITERATIONS {
            break;
        }
    }
    Err(IkError { position_error: ep, axis_error: ea, iterations: ITERATIONS })
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| x * y).sum()
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Solves `A y = b` for symmetric positive definite `A` (leading `n`×`n` block) by Cholesky,
/// in place.
fn solve_spd(a: &mut [[f64; 6]; 6], b: [f64; 6], n: usize) -> [f64; 6] {
    for j in 0..n {
        let d = a[j][j] - (0..j).map(|k| a[j][k] * a[j][k]).sum::<f64>();
        a[j][j] = d.max(1e-300).sqrt();
        for i in j + 1..n {
            a[i][j] = (a[i][j] - (0..j).map(|k| a[i][k] * a[j][k]).sum::<f64>()) / a[j][j];
        }
    }
    let mut y = [0.0; 6];
    for i in 0..n {
        y[i] = (b[i] - (0..i).map(|k| a[i][k] * y[k]).sum::<f64>()) / a[i][i];
    }
    for i in (0..n).rev() {
        y[i] = (y[i] - (i + 1..n).map(|k| a[k][i] * y[k]).sum::<f64>()) / a[i][i];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves() {
        let mut a = [[0.0; 6]; 6];
        let m = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        for i in 0..3 {
            a[i][..3].copy_from_slice(&m[i]);
        }
        let y = solve_spd(&mut a, [1.0, 2.0, 3.0, 0.0, 0.0, 0.0], 3);
        for i in 0..3 {
            let r: f64 = (0..3).map(|k| m[i][k] * y[k]).sum();
            assert!((r - [1.0, 2.0, 3.0][i]).abs() < 1e-14);
        }
    }
}
