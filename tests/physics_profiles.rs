//! The fast physics profile against the accurate one, and the controller's σ_min at its lower
//! rate: values, not timings (those are in docs/performance.md).

use std::process::Command;

use controller_fmu::control::Phase;
use controller_fmu::control::arm_eval::sigma_min;
use controller_fmu::control::controller::SIGMA_MIN_PERIOD;
use controller_fmu::model::{Arm, ChainMode, LOCKED_A3_DOFS};
use nalgebra::{SMatrix, SVector};
use parcel_lift::master::Scenario;
use parcel_lift::plants::PlantKind;
use plant_api::Physics;

/// The default episode on `fast` succeeds as on `accurate`, its final position within 2 mm and
/// its mass estimate within 1 % (measured: 0.10 mm and 0.02 %), its arms at the squeeze within
/// 1 mrad (measured 0.03 mrad) after the approach's free-motion steps.
#[test]
fn the_default_episode_agrees_on_both_profiles() {
    let accurate = Scenario::default();
    let mut fast = accurate.clone();
    fast.scene.physics = Physics::Fast;
    let a = parcel_lift::experiments::run_scenario_on(PlantKind::Mujoco, &accurate).expect("runs");
    let f = parcel_lift::experiments::run_scenario_on(PlantKind::Mujoco, &fast).expect("runs");
    assert!(a.summary.success && f.summary.success, "{:?} / {:?}", a.summary.failure, f.summary.failure);
    // Half the physics steps: the same simulated time.
    assert_eq!(a.samples.len(), f.samples.len());
    let end = |e: &parcel_lift::master::Episode| e.samples.last().unwrap().sensors.parcel_position;
    let (pa, pf) = (end(&a), end(&f));
    let d = ((pa[0] - pf[0]).powi(2) + (pa[1] - pf[1]).powi(2) + (pa[2] - pf[2]).powi(2)).sqrt();
    assert!(d < 2e-3, "final positions {pa:?} and {pf:?} differ by {d} m");
    let (ma, mf) = (a.summary.mass_estimate_kg, f.summary.mass_estimate_kg);
    assert!((ma - mf).abs() < 0.01 * ma, "m̂ {ma} against {mf}");
    // The approach from the start runs in `fast`'s whole free-motion steps: the arms arrive at
    // the squeeze where they do on `accurate`, having moved as fast.
    let at_squeeze = |e: &parcel_lift::master::Episode| e.samples.iter().find(|s| s.outputs.phase == Phase::Squeeze).unwrap().sensors.q;
    let (qa, qf) = (at_squeeze(&a), at_squeeze(&f));
    let dq = qa.iter().flatten().zip(qf.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let peak = |e: &parcel_lift::master::Episode| {
        e.samples.iter().take_while(|s| s.outputs.phase != Phase::Squeeze).flat_map(|s| s.sensors.qd.into_iter().flatten()).fold(0.0, |m: f64, v| m.max(v.abs()))
    };
    let (va, vf) = (peak(&a), peak(&f));
    println!("at the squeeze: joints differ by up to {dq:.2e} rad; peak joint speed before it {va:.4} / {vf:.4} rad/s");
    assert!(dq < 1e-3, "{qa:?} against {qf:?}");
    assert!((va - vf).abs() < 0.01 * va, "{va} against {vf}");
}

/// σ_min is computed at the first step of each phase and every SIGMA_MIN_PERIOD steps after,
/// held in between, 0 outside task-space control; where computed it is the task Jacobian's.
#[test]
fn sigma_min_is_refreshed_at_its_rate_and_exact_where_refreshed() {
    let sc = Scenario::default();
    assert_eq!(sc.controller.chain, ChainMode::LockedA3);
    let e = parcel_lift::experiments::run_scenario_on(PlantKind::Mujoco, &sc).expect("runs");
    let arm = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
    let mut since_refresh = 0;
    let mut previous_phase = None;
    let mut refreshed = 0;
    for (i, s) in e.samples.iter().enumerate() {
        let phase = s.outputs.phase;
        let refresh = previous_phase != Some(phase) || since_refresh == SIGMA_MIN_PERIOD;
        since_refresh = if refresh { 1 } else { since_refresh + 1 };
        for a in 0..2 {
            let got = s.outputs.sigma_min[a];
            if phase == Phase::PreGrasp {
                assert_eq!(got, 0.0, "step {i}: no task space in the pre-grasp move");
            } else if refresh {
                let jb = *arm.kinematics(&SVector::from(s.inputs.q[a])).jacobian_body();
                let j6 = SMatrix::<f64, 6, 6>::from_fn(|r, c| jb[(r, LOCKED_A3_DOFS[c])]);
                let exact = sigma_min(&j6);
                assert!((got - exact).abs() < 1e-9 * exact, "step {i} arm {a}: {got} against {exact}");
                refreshed += 1;
            } else {
                assert_eq!(got, e.samples[i - 1].outputs.sigma_min[a], "step {i} arm {a}: held");
            }
        }
        previous_phase = Some(phase);
    }
    let task_steps = e.samples.iter().filter(|s| s.outputs.phase != Phase::PreGrasp).count();
    assert!(refreshed >= 2 * task_steps / SIGMA_MIN_PERIOD as usize, "{refreshed} refreshes in {task_steps} task-space steps");
    assert!(e.samples.iter().filter(|s| s.outputs.phase == Phase::Carry).all(|s| s.outputs.sigma_min.iter().all(|&v| v > 0.01)));
}

/// `physics-check` on two episodes of the limits-report envelope: both profiles agree.
#[test]
fn physics_check_reports_the_agreement_as_json() {
    let root = env!("CARGO_MANIFEST_DIR");
    let out = Command::new(env!("CARGO_BIN_EXE_parcel-lift"))
        .current_dir(root)
        .args(["physics-check", "--count", "2", "--jobs", "2", "--json"])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(j["count"], 2);
    assert_eq!(j["success_agreement"], 1.0);
    assert_eq!(j["successes"][0], j["successes"][1]);
    assert!(j["max_position_difference_m"].as_f64().unwrap() < 2e-3, "{j}");
    assert!(j["wall_s"][0].as_f64().unwrap() > 0.0 && j["wall_s"][1].as_f64().unwrap() > 0.0);
    // A bad profile name is refused with exit code 2 by the run command.
    let bad = Command::new(env!("CARGO_BIN_EXE_parcel-lift")).current_dir(root).args(["run", "--physics", "quick"]).output().expect("runs");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("quick"));
}
