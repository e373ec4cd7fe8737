//! The per-configuration model calls do not allocate (counted by the allocator in `support/`).

use controller_fmu::model::{Arm, ChainMode, IkOptions};
use nalgebra::{SVector, Vector6};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

/// Calls every per-θ quantity and returns a checksum so nothing is optimised away.
fn exercise<const N: usize>(arm: &Arm<N>, theta: &SVector<f64, N>) -> f64 {
    let qd = SVector::<f64, N>::from_element(0.3);
    let tau = SVector::<f64, N>::from_element(1.0);
    let f_tip = Vector6::new(0.0, 0.0, 0.0, 5.0, 0.0, 0.0);
    let kin = arm.kinematics(theta);
    let state = arm.state(theta);
    let task = state.task_space().expect("regular configuration");
    let c = arm.coriolis_forces(&state, &qd);
    let id = arm.inverse_dynamics(&state, &qd, &tau, arm.gravity_base(), &f_tip);
    let fd = arm.forward_dynamics(&state, &qd, &tau, &f_tip);
    let sv = kin.jacobian_body_singular_values();
    let target = arm.forward_kinematics(&(theta * 0.9));
    let ik = arm.inverse_kinematics(&target, theta, &IkOptions::default()).expect("reachable");
    kin.pose().sum()
        + arm.forward_kinematics_world(theta).sum()
        + arm.jacobian_body(theta).sum()
        + arm.jacobian_space(theta).sum()
        + state.mass_matrix().sum()
        + state.gravity_forces().sum()
        + arm.mass_matrix(theta).sum()
        + arm.gravity_forces(theta).sum()
        + task.inertia().sum()
        + task.gravity().sum()
        + task.bias(&c).sum()
        + state.payload_mass_matrix().sum()
        + state.solve_mass(&tau).sum()
        + c.sum()
        + id.sum()
        + fd.sum()
        + arm.bias_forces(&state, &qd).sum()
        + sv.min
        + ik.sum()
}

#[test]
fn per_configuration_calls_do_not_allocate() {
    let arm7 = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
    let arm6 = Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa");
    let theta7 = SVector::<f64, 7>::from_column_slice(&[0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1]);
    let theta6 = SVector::<f64, 6>::from_column_slice(&[0.2, 0.6, -1.2, 0.4, 0.8, 0.1]);
    let before = allocations();
    let sum = exercise(&arm7, &theta7) + exercise(&arm6, &theta6);
    let after = allocations();
    assert!(sum.is_finite());
    assert_eq!(after - before, 0, "{} allocations", after - before);
    // The counter works: construction allocates.
    let built = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
    assert!(allocations() > after);
    drop(built);
}
