//! The robot model's per-θ cost, one arm, both chain modes: the controller's combination
//! (FK + J_b + M + g + Λ, η) and each stage and quantity separately, and the hybrid
//! controller's projection P (eq. 3.28).

use std::hint::black_box;

use controller_fmu::model::{Arm, ChainMode, IkOptions};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{SVector, Vector6};

fn bench_arm<const N: usize>(c: &mut Criterion, name: &str, arm: &Arm<N>, theta: SVector<f64, N>) {
    let qd = SVector::<f64, N>::from_element(0.4);
    let tau = SVector::<f64, N>::from_element(2.0);
    let f_tip = Vector6::new(0.0, 0.0, 0.0, 10.0, 0.0, 0.0);
    let state = arm.state(&theta);
    let kin = arm.kinematics(&theta);
    let mut group = c.benchmark_group(name);
    group.bench_function("combo: state (FK, J_s, J_b, M, g) + task_space (Λ, η)", |b| {
        b.iter(|| {
            let state = arm.state(black_box(&theta));
            let task = state.task_space().expect("regular");
            black_box((state.kinematics().pose()[(0, 3)], state.gravity_forces()[0], task.inertia()[(0, 0)]))
        })
    });
    group.bench_function("kinematics (FK, J_s, J_b)", |b| b.iter(|| arm.kinematics(black_box(&theta))));
    group.bench_function("forward_kinematics", |b| b.iter(|| arm.forward_kinematics(black_box(&theta))));
    group.bench_function("jacobian_body", |b| b.iter(|| arm.jacobian_body(black_box(&theta))));
    group.bench_function("state (FK, J, M, g)", |b| b.iter(|| arm.state(black_box(&theta))));
    group.bench_function("mass_matrix (one-shot, = state)", |b| b.iter(|| arm.mass_matrix(black_box(&theta))));
    group.bench_function("gravity_forces (one-shot, = state)", |b| b.iter(|| arm.gravity_forces(black_box(&theta))));
    group.bench_function("task_space from state (Λ, η)", |b| b.iter(|| black_box(&state).task_space()));
    // eq. 3.28: P = I − Aᵀ(AΛ⁻¹Aᵀ)⁻¹AΛ⁻¹ for the push constraint along the tool's x.
    let task = state.task_space().expect("regular");
    let lambda_inv = task.inertia().try_inverse().expect("Λ invertible");
    let a = controller_fmu::control::hybrid::constraint_body(&kin.pose()
        .fixed_view::<3, 3>(0, 0)
        .into_owned(), &nalgebra::Vector3::x());
    group.bench_function("motion_projection P (eq. 3.28)", |b| {
        b.iter(|| controller_fmu::control::hybrid::motion_projection(black_box(&a), black_box(&lambda_inv)))
    });
    group.bench_function("coriolis_forces (RNEA)", |b| b.iter(|| arm.coriolis_forces(black_box(&state), black_box(&qd))));
    group.bench_function("inverse_dynamics (RNEA)", |b| {
        b.iter(|| arm.inverse_dynamics(black_box(&state), &qd, &tau, arm.gravity_base(), &f_tip))
    });
    group.bench_function("forward_dynamics", |b| b.iter(|| arm.forward_dynamics(black_box(&state), &qd, &tau, &f_tip)));
    group.bench_function("jacobian_body_singular_values", |b| b.iter(|| black_box(&kin).jacobian_body_singular_values()));
    let target = arm.forward_kinematics(&(theta * 0.8));
    group.bench_function("inverse_kinematics (from 0.25 θ away)", |b| {
        b.iter(|| arm.inverse_kinematics(black_box(&target), &theta, &IkOptions::default()))
    });
    group.finish();
}

fn model(c: &mut Criterion) {
    let arm7 = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
    let arm6 = Arm::<6>::iiwa14(ChainMode::LockedA3).expect("iiwa");
    let theta7 = SVector::<f64, 7>::from_column_slice(&[0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1]);
    let theta6 = SVector::<f64, 6>::from_column_slice(&[0.2, 0.6, -1.2, 0.4, 0.8, 0.1]);
    bench_arm(c, "Full7", &arm7, theta7);
    bench_arm(c, "LockedA3", &arm6, theta6);
}

criterion_group!(benches, model);
criterion_main!(benches);
