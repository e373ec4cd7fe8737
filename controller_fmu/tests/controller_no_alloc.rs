//! `Controller::step` does not allocate, in any phase (counted by the allocator in `support/`).

use controller_fmu::control::{Controller, Inputs, Outputs, Params, Phase};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

/// Steps a controller through its whole schedule with plausible inputs (arms at the pre-grasp
/// pose, parcel at pick, contact forces on while squeezing) and returns the phases it visited.
fn sweep(params: Params) -> (usize, Vec<Phase>) {
    let mut controller = Controller::new(params).expect("valid parameters");
    let q = [controller.pregrasp_configuration(0), controller.pregrasp_configuration(1)];
    let h = params.control_step;
    let mut outputs = Outputs::default();
    let mut seen = Vec::with_capacity(16);
    let before = allocations();
    for k in 0..(8.0 / h) as usize {
        let t = k as f64 * h;
        let squeezing = !matches!(outputs.phase, Phase::PreGrasp | Phase::Approach);
        let inputs = Inputs {
            time: t,
            q,
            qd: [[0.0; 7]; 2],
            normal_force: if squeezing { [60.0; 2] } else { [0.0; 2] },
            parcel_position: params.trajectory.pick,
            parcel_quat: [1.0, 0.0, 0.0, 0.0],
        };
        controller.step(&inputs, h, &mut outputs);
        if seen.last() != Some(&outputs.phase) && seen.len() < seen.capacity() {
            seen.push(outputs.phase);
        }
    }
    (allocations() - before, seen)
}

#[test]
fn step_does_not_allocate_in_either_chain_mode() {
    for chain in [controller_fmu::control::ChainMode::LockedA3, controller_fmu::control::ChainMode::Full7] {
        let params = Params { chain, ..Params::default() };
        let (n, phases) = sweep(params);
        assert_eq!(n, 0, "{chain:?}: {n} allocations in step");
        // The sweep reached the carry (the parcel never rises, so the supervisor ends it there
        // as dropped): the allocation count covers the joint-space, approach, squeeze and carry
        // code paths.
        assert!(phases.contains(&Phase::Squeeze) && phases.contains(&Phase::Carry), "{chain:?}: {phases:?}");
    }
    // The counter works: building a controller allocates.
    let before = allocations();
    let c = Controller::new(Params::default()).unwrap();
    assert!(allocations() > before);
    drop(c);
}
