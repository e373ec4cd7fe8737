//! `Controller::step` does not allocate, in any phase (counted by the allocator in `support/`):
//! an episode that fails in the carry (the failed branch), and a synthetic one that runs through
//! every phase to `Done` with the spin and slip loops active (`support/carry_inputs.rs`).

use controller_fmu::control::{Controller, Inputs, Outputs, Params, Phase};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;
#[path = "support/carry_inputs.rs"]
mod carry_inputs;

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

/// What a sweep over the synthetic carry of [`carry_inputs`] did: allocations in `step`, the
/// phases in order, the largest slip seen and the squeeze at every carry step.
struct Sweep {
    allocations: usize,
    phases: Vec<Phase>,
    max_slip: f64,
    carry_squeeze: Vec<f64>,
}

fn sweep_to_done(params: Params, turning: bool) -> Sweep {
    sweep_for(params, turning, carry_inputs::DURATION)
}

fn sweep_for(params: Params, turning: bool, duration: f64) -> Sweep {
    let mut controller = Controller::new(params).expect("valid parameters");
    let pregrasp = [controller.pregrasp_configuration(0), controller.pregrasp_configuration(1)];
    let h = params.control_step;
    let mut outputs = Outputs::default();
    let mut phases = Vec::with_capacity(16);
    let mut carry_squeeze = Vec::with_capacity(1024);
    let mut max_slip = 0.0f64;
    let mut allocations_in_step = 0;
    for k in 0..(duration / h) as usize {
        let t = k as f64 * h;
        let inputs = carry_inputs::inputs(&pregrasp, params.trajectory.pick, t, outputs.phase, outputs.parcel_desired, turning);
        let before = allocations();
        controller.step(&inputs, h, &mut outputs);
        allocations_in_step += allocations() - before;
        if phases.last() != Some(&outputs.phase) && phases.len() < phases.capacity() {
            phases.push(outputs.phase);
        }
        if outputs.phase == Phase::Carry && carry_squeeze.len() < carry_squeeze.capacity() {
            carry_squeeze.push(outputs.force_internal);
            max_slip = max_slip.max(outputs.slip);
        }
    }
    Sweep { allocations: allocations_in_step, phases, max_slip, carry_squeeze }
}

#[test]
fn step_does_not_allocate_through_a_whole_successful_episode_with_spin_and_slip() {
    let all = [Phase::PreGrasp, Phase::Approach, Phase::Squeeze, Phase::Carry, Phase::Release, Phase::Retreat, Phase::Done];
    for chain in [controller_fmu::control::ChainMode::LockedA3, controller_fmu::control::ChainMode::Full7] {
        let params = Params { chain, ..carry_inputs::params() };
        let s = sweep_to_done(params, true);
        assert_eq!(s.allocations, 0, "{chain:?}: {} allocations in step", s.allocations);
        assert_eq!(s.phases, all, "{chain:?}: every phase in order, none failed");
        // The slip loop's branch ran (slip beyond its onset, the parcel moving against the tips),
        // and the spin loop's changed the squeeze against a parcel held level.
        assert!(s.max_slip > params.force_closure.slip_onset, "{chain:?}: slip {}", s.max_slip);
        let level = sweep_to_done(params, false);
        assert_eq!(level.allocations, 0);
        assert_eq!(s.carry_squeeze.len(), level.carry_squeeze.len());
        assert!(s.carry_squeeze != level.carry_squeeze, "{chain:?}: the turn did not change the squeeze");
    }
}

/// The regrasps' code paths too: with a turn threshold below the synthetic parcel's 0.1 rad
/// turn and two regrasps allowed, both run, then the third carry goes on to the end.
#[test]
fn step_does_not_allocate_through_two_regrasps() {
    let mut params = carry_inputs::params();
    params.schedule.regrasp_turn = 0.03;
    params.schedule.max_regrasps = 2;
    let s = sweep_for(params, true, 20.0);
    assert_eq!(s.allocations, 0, "{} allocations in step", s.allocations);
    let grasp = [Phase::Approach, Phase::Squeeze, Phase::Carry];
    let expected: Vec<Phase> = [&[Phase::PreGrasp][..], &grasp, &[Phase::Regrasp], &grasp, &[Phase::Regrasp], &grasp, &[Phase::Release, Phase::Retreat, Phase::Done]].concat();
    assert_eq!(s.phases, expected);
}
