//! The motion projection `P` of eq. 3.28 through the public API of `control::hybrid`, at real
//! task-space inertias of the iiwa: `P` is a projection (`P² = P`, rank 5), it removes the
//! constrained direction (`P·Aᵀ = 0`), and it leaves every wrench that produces no acceleration
//! along the constraint unchanged (`P·F = F` when `A Λ⁻¹ F = 0`).

use controller_fmu::control::hybrid::{constraint_body, motion_projection};
use controller_fmu::model::{Arm, ChainMode};
use nalgebra::{Matrix3, Matrix6, SVector, Vector3, Vector6};

fn configurations() -> Vec<SVector<f64, 6>> {
    [
        [0.2, 0.6, -1.2, 0.4, 0.8, 0.1],
        [-0.5, 0.9, -1.6, -0.3, 1.1, 0.7],
        [1.0, 0.4, -0.8, 0.9, -0.6, -1.2],
        [0.0, 1.2, -1.9, 0.0, 0.5, 0.0],
    ]
    .iter()
    .map(|q| SVector::<f64, 6>::from_column_slice(q))
    .collect()
}

fn max_abs(m: &Matrix6<f64>) -> f64 {
    m.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

#[test]
fn the_motion_projection_is_a_projection_that_removes_the_constraint() {
    let arm = Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa");
    let pushes = [Vector3::x(), -Vector3::x(), Vector3::new(0.3, -0.8, 0.52).normalize()];
    let mut checked = 0;
    for theta in configurations() {
        let state = arm.state(&theta);
        let lambda = *state.task_space().expect("regular configuration").inertia();
        let lambda_inv = lambda.try_inverse().expect("Λ is invertible");
        let pose = arm.forward_kinematics(&theta);
        let rotation: Matrix3<f64> = pose.fixed_view::<3, 3>(0, 0).into();
        for push in &pushes {
            let a = constraint_body(&rotation, push);
            // A selects the force along the push, expressed in the fingertip frame.
            assert!((a.norm() - 1.0).abs() < 1e-12 && a.fixed_rows::<3>(0).norm() == 0.0);
            assert!((rotation * a.fixed_rows::<3>(3) - push).norm() < 1e-12);
            let p = motion_projection(&a, &lambda_inv);
            let scale = max_abs(&p);
            assert!(max_abs(&(p * p - p)) <= 1e-12 * scale, "P² ≠ P: {:e}", max_abs(&(p * p - p)));
            assert!((p * a).norm() <= 1e-12 * scale, "P·Aᵀ = {:e}", (p * a).norm());
            assert!((p.trace() - 5.0).abs() < 1e-9, "rank 5: trace {}", p.trace());
            // Wrenches that do not accelerate along the constraint pass through unchanged.
            for k in 0..6 {
                let mut f = Vector6::zeros();
                f[k] = 1.0;
                let along = a.dot(&(lambda_inv * f)) / a.dot(&(lambda_inv * a));
                let free = f - a * along; // A Λ⁻¹ free = 0
                assert!((a.dot(&(lambda_inv * free))).abs() < 1e-12 * lambda_inv.norm());
                assert!((p * free - free).norm() <= 1e-10 * free.norm().max(1.0), "P·F ≠ F for a free F");
            }
            // Not the orthogonal projection unless Λ⁻¹ ∝ I: the arm's inertia shapes it.
            let orthogonal = Matrix6::identity() - a * a.transpose();
            assert!(max_abs(&(p - orthogonal)) > 1e-3);
            checked += 1;
        }
    }
    assert_eq!(checked, 12);
}
