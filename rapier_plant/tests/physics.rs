//! The rapier plant against the MuJoCo plant: same kinematics, same statics, and free-arm
//! trajectories under identical open-loop torque sequences. Run with `--nocapture` for the
//! measured numbers.

use mujoco_plant::MujocoPlant;
use plant_api::{Actuation, N_ARMS, N_JOINTS, Plant, PlantError, SceneSpec};
use rapier_plant::RapierPlant;

/// A bent, non-singular posture for both arms.
const POSE: [f64; N_JOINTS] = [0.3, 0.6, -0.2, -1.1, 0.4, 0.8, -0.5];

fn free_arm_scene() -> SceneSpec {
    // The parcel far out of reach: the arms move freely.
    SceneSpec { parcel_start_xy: [0.0, -2.5], arm_start_q: [POSE, POSE.map(|v| -v)], ..SceneSpec::default() }
}

#[test]
fn fingertips_agree_with_mujoco_at_random_postures() {
    let spec = free_arm_scene();
    let mut mj = MujocoPlant::new(&spec).unwrap();
    let mut ra = RapierPlant::new(&spec).unwrap();
    let mut worst = 0.0f64;
    for k in 0..20 {
        let q: [f64; N_JOINTS] = std::array::from_fn(|j| 1.3 * ((k * 7 + j) as f64 * 1.618).sin());
        for arm in 0..N_ARMS {
            mj.set_arm_state(arm, &q, &[0.0; N_JOINTS]);
            ra.set_arm_state(arm, &q, &[0.0; N_JOINTS]);
            let (a, b) = (mj.fingertip_position(arm), ra.fingertip_position(arm));
            worst = worst.max((0..3).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max));
            let s = ra.sense();
            assert!(s.q[arm].iter().zip(&q).all(|(x, y)| (x - y).abs() < 1e-12), "{:?} vs {q:?}", s.q[arm]);
        }
    }
    eprintln!("max fingertip position difference: {worst:.2e} m");
    assert!(worst < 1e-9, "fingertip positions differ by {worst} m");
}

/// Records MuJoCo's torques for `steps` control steps: gravity and Coriolis compensation plus
/// a PD law toward a sine about the start posture on every joint (0.3 rad, 0.5–1.4 Hz),
/// closed-loop on MuJoCo. Returns them and MuJoCo's joint trajectory.
fn recorded_sequence(spec: &SceneSpec, h: f64, steps: usize) -> (Vec<Actuation>, Vec<[[f64; N_JOINTS]; N_ARMS]>) {
    let mut mj = MujocoPlant::new(spec).unwrap();
    let kp = [100.0, 100.0, 30.0, 50.0, 10.0, 5.0, 2.0];
    let kd = [10.0, 10.0, 3.0, 5.0, 1.0, 0.5, 0.1];
    let mut taus = Vec::with_capacity(steps);
    let mut qs = Vec::with_capacity(steps + 1);
    qs.push(mj.sense().q);
    for i in 0..steps {
        let t = i as f64 * h;
        let s = mj.sense();
        let tau = std::array::from_fn(|a| {
            let b = mj.bias_torques(a);
            std::array::from_fn(|j| {
                let qd = spec.arm_start_q[a][j] + 0.3 * (2.0 * std::f64::consts::PI * (0.5 + 0.15 * j as f64) * t).sin();
                b[j] + kp[j] * (qd - s.q[a][j]) - kd[j] * s.qd[a][j]
            })
        });
        let act = Actuation { tau };
        mj.apply(&act);
        mj.step(h).unwrap();
        taus.push(act);
        qs.push(mj.sense().q);
    }
    (taus, qs)
}

fn play(plant: &mut dyn Plant, taus: &[Actuation], h: f64) -> Vec<[[f64; N_JOINTS]; N_ARMS]> {
    let mut qs = vec![plant.sense().q];
    for act in taus {
        plant.apply(act);
        plant.step(h).unwrap();
        qs.push(plant.sense().q);
    }
    qs
}

fn max_diff(a: &[[[f64; N_JOINTS]; N_ARMS]], b: &[[[f64; N_JOINTS]; N_ARMS]]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().flatten().zip(y.iter().flatten()).map(|(u, v)| (u - v).abs()))
        .fold(0.0, f64::max)
}

/// Max |q_mujoco − q_rapier| over 1 s and over the first 0.5 s, and the largest joint excursion,
/// for torques recorded on MuJoCo at the scene's timestep and played open loop on both.
fn open_loop_difference(spec: &SceneSpec) -> (f64, f64, f64) {
    let h = 1.0 / 240.0;
    let (taus, q_mj) = recorded_sequence(spec, h, 240);
    // MuJoCo replaying its own recording reproduces it exactly (the recording is sound).
    let q_mj2 = play(&mut MujocoPlant::new(spec).unwrap(), &taus, h);
    assert_eq!(max_diff(&q_mj, &q_mj2), 0.0);
    let q_ra = play(&mut RapierPlant::new(spec).unwrap(), &taus, h);
    let moved = max_diff(&q_mj, &vec![q_mj[0]; q_mj.len()]);
    (max_diff(&q_mj, &q_ra), max_diff(&q_mj[..121], &q_ra[..121]), moved)
}

/// Issue 8's physics sanity check: identical torque sequences, open loop, free arms, 1 s.
///
/// Measured (1/960 s): 5.6e-2 rad over 1 s, 1.4e-3 rad over the first 0.5 s, for joints that
/// move up to 0.43 rad. The difference is discretisation error: it halves when the timestep
/// halves (first order: MuJoCo's implicitfast and rapier's semi-implicit Euler are both
/// first-order), while rapier's solver iterations (its internal substeps) barely change it
/// (1: 8.5e-2, 4: 5.6e-2, 16: 4.8e-2 rad). It grows late because the open-loop arm under
/// gravity compensation is only neutrally stable: a small phase error becomes a drift.
#[test]
fn open_loop_free_arm_trajectories_agree_with_mujoco() {
    let spec = free_arm_scene();
    let (d, d_half, moved) = open_loop_difference(&spec);
    eprintln!("open loop, 1 s at 1/960 s: joints moved up to {moved:.3} rad; max |q_mujoco − q_rapier| = {d:.2e} rad (first 0.5 s: {d_half:.2e})");
    assert!(moved > 0.3, "the sequence should move the arms ({moved} rad)");
    assert!(d < 0.1 && d_half < 5e-3, "max joint-angle difference {d} rad ({d_half} over 0.5 s)");
    // First-order convergence: half the step, about half the difference.
    let fine = SceneSpec { timestep: 0.5 * spec.timestep, ..spec };
    let (d_fine, _, _) = open_loop_difference(&fine);
    eprintln!("at 1/1920 s: {d_fine:.2e} rad (ratio {:.2})", d / d_fine);
    assert!(d / d_fine > 1.5, "the difference does not shrink with the step: {d} → {d_fine}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let bad = SceneSpec { parcel_mass: -1.0, ..SceneSpec::default() };
    match RapierPlant::new(&bad) {
        Err(PlantError::Scene(e)) => assert_eq!(e.field, "parcel_mass"),
        other => panic!("{other:?}"),
    }
    let mut p = RapierPlant::new(&SceneSpec::default()).unwrap();
    // A rejected reset keeps the plant as it was.
    assert!(matches!(p.reset(&bad), Err(PlantError::Scene(_))));
    assert_eq!(p.spec(), &SceneSpec::default());
    assert!(matches!(p.step(0.5 / 960.0), Err(PlantError::StepLength { .. })));
    let mut act = Actuation::default();
    act.tau[1][3] = f64::NAN;
    p.apply(&act);
    assert!(matches!(p.step(1.0 / 240.0), Err(PlantError::NonFiniteTorque { arm: 1, joint: 3 })));
    // Clipping to the URDF effort limits.
    act.tau[1][3] = 1e4;
    act.tau[0][0] = -1e4;
    p.apply(&act);
    let s = p.sense();
    assert_eq!((s.tau_applied[1][3], s.tau_applied[0][0]), (176.0, -320.0));
    assert_eq!(s.clipped_count(), 2);
    p.set_arm_state(0, &[f64::NAN; N_JOINTS], &[0.0; N_JOINTS]);
    assert!(matches!(p.step(1.0 / 240.0), Err(PlantError::NonFiniteState { .. })));
    p.reset(&SceneSpec::default()).unwrap();
    p.apply(&Actuation::default());
    p.step(1.0 / 240.0).unwrap();
}

/// A parcel turned on the floor starts with the same pose in both plants.
#[test]
fn a_turned_parcel_starts_turned_in_both_plants() {
    let spec = SceneSpec { parcel_yaw: -0.12, ..SceneSpec::default() };
    let (mj, ra) = (MujocoPlant::new(&spec).unwrap().sense(), RapierPlant::new(&spec).unwrap().sense());
    let expected = [(-0.06f64).cos(), 0.0, 0.0, (-0.06f64).sin()];
    for quat in [mj.parcel_quat, ra.parcel_quat] {
        assert!(quat.iter().zip(&expected).all(|(a, b)| (a - b).abs() < 1e-9), "{quat:?} vs {expected:?}");
    }
    assert!(mj.parcel_position.iter().zip(&ra.parcel_position).all(|(a, b)| (a - b).abs() < 1e-9));
}
