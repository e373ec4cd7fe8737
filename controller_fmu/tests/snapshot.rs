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
