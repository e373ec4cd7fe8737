//! Both plants' fingertip force sensors against a force known without them: at the end of the
//! squeeze the arms are still and the parcel rests on the floor, so each arm's applied joint
//! torques minus its gravity torques are `J_bᵀ` times the contact wrench on the fingertip; its
//! component along the push (+x in the arm's base frame) must be the sensed normal force.

use controller_fmu::control::Phase;
use controller_fmu::model::{Arm, ChainMode};
use nalgebra::{SVector, Vector3};
use parcel_lift::master::Scenario;
use parcel_lift::plants::PlantKind;

/// The wrench on the fingertip's centre that the joint torques balance, `τ − g = J_bᵀ W_b`
/// solved for `W_b` (six unknowns, seven joints: friction and its moments included), and its
/// push component: the force along +x of the arm's base frame.
fn force_from_torques(model: &Arm<7>, q: &[f64; 7], tau: &[f64; 7]) -> f64 {
    let q = SVector::<f64, 7>::from(*q);
    let pose = model.forward_kinematics(&q);
    let rotation = pose.fixed_view::<3, 3>(0, 0);
    let jb = model.jacobian_body(&q);
    let residual = SVector::<f64, 7>::from(*tau) - model.gravity_forces(&q);
    let wrench = (jb * jb.transpose()).cholesky().expect("J_b has full rank").solve(&(jb * residual));
    (rotation * wrench.fixed_rows::<3>(3)).dot(&Vector3::x())
}

#[test]
fn the_sensed_normal_force_is_the_force_the_joint_torques_exert() {
    let model = Arm::<7>::iiwa14(ChainMode::Full7).expect("iiwa");
    let sc = Scenario::default();
    for plant in [PlantKind::Mujoco, PlantKind::Rapier] {
        let e = parcel_lift::experiments::run_scenario_on(plant, &sc).expect("runs");
        let end = e.samples.iter().rev().find(|s| s.outputs.phase == Phase::Squeeze).expect("a squeeze");
        for arm in 0..2 {
            let sensed = end.inputs.normal_force[arm];
            let from_torques = force_from_torques(&model, &end.inputs.q[arm], &end.sensors.tau_applied[arm]);
            let still = end.inputs.qd[arm].iter().fold(0.0f64, |a, v| a.max(v.abs()));
            eprintln!("{plant:?} arm {}: sensed {sensed:.3} N, from the torques {from_torques:.3} N (max |q̇| {still:.1e})", arm + 1);
            assert!(sensed > 30.0, "{plant:?} arm {}: pushing ({sensed} N)", arm + 1);
            // Measured: within 6e-5 relative on both plants (73.6 N).
            assert!((sensed - from_torques).abs() < 1e-3 * sensed, "{plant:?} arm {}: sensed {sensed} N, torques say {from_torques} N", arm + 1);
        }
    }
}
