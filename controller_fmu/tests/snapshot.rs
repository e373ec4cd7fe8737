//! `Controller::snapshot` holds everything `step` mutates: a fresh controller restored from a
//! snapshot continues exactly as the original, from every phase of the episode.

use controller_fmu::control::{Controller, Inputs, Outputs, Params, Phase};

/// Plausible inputs: arms at the pre-grasp pose, contact forces once squeezing, the parcel
/// following its reference (so the carry runs a while before the supervisor stops it).
fn inputs(c: &Controller, t: f64, last: &Outputs) -> Inputs {
    let squeezing = !matches!(last.phase, Phase::PreGrasp | Phase::Approach);
    let sway = 0.01 * (3.0 * t).sin();
    let mut q = [c.pregrasp_configuration(0), c.pregrasp_configuration(1)];
    q[0][1] += sway;
    q[1][3] -= sway;
    Inputs {
        time: t,
        q,
        qd: [[0.02 * (3.0 * t).cos(); 7]; 2],
        normal_force: if squeezing { [60.0; 2] } else { [0.0; 2] },
        parcel_position: if last.phase == Phase::Carry { last.parcel_desired } else { c.params().trajectory.pick },
        parcel_quat: [1.0, 0.0, 0.0, 0.0],
    }
}

fn run(c: &mut Controller, from: usize, to: usize, h: f64, out: &mut Outputs) -> Vec<String> {
    (from..to)
        .map(|k| {
            let i = inputs(c, k as f64 * h, out);
            c.step(&i, h, out);
            format!("{out:?}") // f64 Debug round-trips: equal strings, equal bits (NaN aside)
        })
        .collect()
}

#[test]
fn a_restored_fresh_controller_continues_exactly() {
    let params = Params::default();
    let h = params.control_step;
    let mut original = Controller::new(params).unwrap();
    let mut out = Outputs::default();
    let mut phases = Vec::new();
    let chunk = 60; // 0.25 s
    for k in 0..32 {
        run(&mut original, k * chunk, (k + 1) * chunk, h, &mut out);
        let snapshot = original.snapshot();
        let mut fresh = Controller::new(params).unwrap();
        fresh.restore(&snapshot);
        assert_eq!(fresh.snapshot(), snapshot);
        let mut out_fresh = out;
        let mut probe = original.clone();
        let mut out_probe = out;
        let a = run(&mut probe, (k + 1) * chunk, (k + 3) * chunk, h, &mut out_probe);
        let b = run(&mut fresh, (k + 1) * chunk, (k + 3) * chunk, h, &mut out_fresh);
        assert_eq!(a, b, "restored at step {}", (k + 1) * chunk);
        phases.push(out.phase);
    }
    for p in [Phase::Approach, Phase::Squeeze, Phase::Carry] {
        assert!(phases.contains(&p), "{p:?} not reached: {phases:?}");
    }
}

#[path = "support/carry_inputs.rs"]
mod carry_inputs;

/// Steps `c` from step `from` to `to` on the synthetic carry ([`carry_inputs`]); returns each
/// step's outputs as text.
fn run_carry(c: &mut Controller, from: usize, to: usize, out: &mut Outputs, turning: bool) -> Vec<String> {
    let p = *c.params();
    let pregrasp = [c.pregrasp_configuration(0), c.pregrasp_configuration(1)];
    (from..to)
        .map(|k| {
            let i = carry_inputs::inputs(&pregrasp, p.trajectory.pick, k as f64 * p.control_step, out.phase, out.parcel_desired, turning);
            c.step(&i, p.control_step, out);
            format!("{out:?}")
        })
        .collect()
}

#[test]
fn a_restored_controller_continues_exactly_from_a_turning_sliding_carry() {
    // Every 0.125 s from the squeeze to the end: the spin loop's state (reference, last spin,
    // integral, moment), the slip loop's (last slip, raised squeeze) and the mass estimate are
    // all nonzero during this carry, and each must be carried over by snapshot/restore.
    let params = carry_inputs::params();
    let h = params.control_step;
    let steps = (carry_inputs::DURATION / h) as usize;
    let mut original = Controller::new(params).unwrap();
    let mut out = Outputs::default();
    let mut phases = Vec::new();
    let chunk = 30;
    let mut k = 0;
    while k + chunk <= steps {
        run_carry(&mut original, k, k + chunk, &mut out, true);
        k += chunk;
        if out.phase == Phase::PreGrasp {
            continue; // joint space only: covered by a_restored_fresh_controller_continues_exactly
        }
        let snapshot = original.snapshot();
        let mut fresh = Controller::new(params).unwrap();
        fresh.restore(&snapshot);
        assert_eq!(fresh.snapshot(), snapshot, "at step {k}");
        let (mut out_probe, mut out_fresh) = (out, out);
        let mut probe = original.clone();
        let to = (k + 4 * chunk).min(steps);
        let a = run_carry(&mut probe, k, to, &mut out_probe, true);
        let b = run_carry(&mut fresh, k, to, &mut out_fresh, true);
        assert_eq!(a, b, "restored at step {k} ({:?})", out.phase);
        phases.push(out.phase);
    }
    assert_eq!(out.failure, None, "the synthetic episode ends placed");
    for p in [Phase::Approach, Phase::Squeeze, Phase::Carry, Phase::Release, Phase::Retreat, Phase::Done] {
        assert!(phases.contains(&p), "{p:?} not reached: {phases:?}");
    }
}

#[test]
fn mid_carry_the_snapshot_holds_spin_and_estimator_state() {
    // Only equality on the snapshot: the turning parcel leaves a snapshot that differs from the
    // one of a parcel held level, and the estimate is under way.
    let params = carry_inputs::params();
    let h = params.control_step;
    let mid_carry = ((4.4 + 1.0) / h) as usize; // the carry starts at 4.4 s (default schedule)
    let at_mid_carry = |turning| {
        let mut c = Controller::new(params).unwrap();
        let mut out = Outputs::default();
        run_carry(&mut c, 0, mid_carry, &mut out, turning);
        assert_eq!(out.phase, Phase::Carry);
        (c.snapshot(), out)
    };
    let (turning, out) = at_mid_carry(true);
    let (level, out_level) = at_mid_carry(false);
    assert_ne!(turning, level, "the spin loop's state is part of the snapshot");
    assert!(out.mass_estimate.abs() > 0.1 && out_level.mass_estimate.abs() > 0.1, "m̂ = {}", out.mass_estimate);
    assert!(out.slip > params.force_closure.slip_onset, "slip {}", out.slip);
}
