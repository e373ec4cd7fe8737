//! Cost of stepping the full scene: two arms squeezing the parcel (40 N each, settled), one
//! physics substep (1/960 s) and one 1/240 s control step (4 substeps), plus `sense`.
//! Every `step` ends with an `mj_forward` so sensing is consistent with the state.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use mujoco_plant::{MujocoPlant, PlantSnapshot};
use mujoco_plant::ik::{FingertipGoal, fingertip_ik};
use mujoco_rs::prelude::*;
use plant_api::{Actuation, N_JOINTS, Plant, SceneSpec};

/// The plant with both fingertips pressing the parcel's ±x faces with `f` newtons, settled
/// for 0.5 s, and the torques that hold it there.
fn squeezing(f: f64) -> (MujocoPlant, Actuation) {
    let spec = SceneSpec::default();
    let mut p = MujocoPlant::new(&spec).expect("scene");
    let (hx, z, y, r) = (0.5 * spec.parcel_size[0], 0.5 * spec.parcel_size[2], spec.parcel_start_xy[1], spec.fingertip_radius);
    let c = 0.5_f64.sqrt();
    let goals = [
        FingertipGoal { position: [-(hx + r), y, z], tool_axis: Some([c, 0.0, -c]) },
        FingertipGoal { position: [hx + r, y, z], tool_axis: Some([-c, 0.0, -c]) },
    ];
    let guesses = [[-0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0], [0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0]];
    for arm in 0..2 {
        let q = fingertip_ik(p.model(), &p.indices().arms[arm], &goals[arm], guesses[arm]).expect("IK");
        p.set_arm_state(arm, &q, &[0.0; N_JOINTS]);
    }
    let push = [[f, 0.0, 0.0], [-f, 0.0, 0.0]];
    let kd = [10.0, 10.0, 5.0, 5.0, 2.0, 1.0, 0.2];
    let ts = spec.timestep;
    let mut act = Actuation::default();
    for _ in 0..(0.5 / ts).round() as usize {
        let s = p.sense();
        for (arm, f) in push.iter().enumerate() {
            let (jp, _) = p.fingertip_jacobian(arm);
            let bias = p.bias_torques(arm);
            for j in 0..N_JOINTS {
                act.tau[arm][j] = bias[j] + (0..3).map(|i| jp[i][j] * f[i]).sum::<f64>() - kd[j] * s.qd[arm][j];
            }
        }
        p.apply(&act);
        p.step(ts).expect("step");
    }
    let s = p.sense();
    assert!(s.fingertip_normal_force.iter().all(|&n| (n - f).abs() < 0.01 * f), "not squeezing: {:?}", s.fingertip_normal_force);
    (p, act)
}

/// Times `f` on the plant, restoring the settled squeeze before every call (untimed), so
/// each measured step starts from the same state however many iterations criterion runs.
fn from_snapshot(p: &mut MujocoPlant, snap: &PlantSnapshot, iters: u64, mut f: impl FnMut(&mut MujocoPlant)) -> Duration {
    let mut total = Duration::ZERO;
    for _ in 0..iters {
        p.restore(snap).expect("restore");
        let t = Instant::now();
        f(p);
        total += t.elapsed();
    }
    total
}

fn bench(c: &mut Criterion) {
    let (mut p, act) = squeezing(40.0);
    let snap = p.snapshot();
    let ts = p.spec().timestep;
    let mut g = c.benchmark_group("mujoco_plant");
    g.bench_function("substep_1_960s_squeezing", |b| {
        b.iter_custom(|n| {
            from_snapshot(&mut p, &snap, n, |p| {
                p.apply(black_box(&act));
                p.step(black_box(ts)).expect("step");
            })
        })
    });
    g.bench_function("control_step_1_240s_squeezing", |b| {
        b.iter_custom(|n| {
            from_snapshot(&mut p, &snap, n, |p| {
                p.apply(black_box(&act));
                p.step(black_box(4.0 * ts)).expect("step");
            })
        })
    });
    g.bench_function("sense", |b| b.iter(|| black_box(p.sense())));
    // The breakdown: bare mj_step and mj_forward on a copy of the same state (the plant's
    // `step(h)` is n × mj_step + 1 × mj_forward).
    let spec = MjtState::mjSTATE_INTEGRATION as u32;
    let mut d = MjData::new(p.model());
    g.bench_function("raw_mj_step_squeezing", |b| {
        b.iter_custom(|n| {
            let mut total = Duration::ZERO;
            for _ in 0..n {
                d.copy_state_from_data(p.data(), spec).expect("copy");
                let t = Instant::now();
                d.step();
                total += t.elapsed();
            }
            total
        })
    });
    g.bench_function("raw_mj_forward_squeezing", |b| {
        b.iter_custom(|n| {
            let mut total = Duration::ZERO;
            for _ in 0..n {
                d.copy_state_from_data(p.data(), spec).expect("copy");
                let t = Instant::now();
                d.forward();
                total += t.elapsed();
            }
            total
        })
    });
    drop(d);
    g.finish();
    // Still the squeeze that was measured.
    p.restore(&snap).expect("restore");
    p.apply(&act);
    p.step(4.0 * ts).expect("step");
    let s = p.sense();
    assert!(s.fingertip_normal_force.iter().all(|&n| (n - 40.0).abs() < 0.4), "squeeze lost: {:?}", s.fingertip_normal_force);
}

criterion_group!(benches, bench);
criterion_main!(benches);
