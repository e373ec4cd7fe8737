//! One 1/960 s physics step of the whole scene (two arms, parcel on the floor), rapier and —
//! for the ratio in one run — MuJoCo.

use criterion::{Criterion, criterion_group, criterion_main};
use mujoco_plant::MujocoPlant;
use plant_api::{Actuation, Plant, SceneSpec};
use rapier_plant::RapierPlant;

fn step(c: &mut Criterion) {
    let spec = SceneSpec::default();
    let h = spec.timestep;
    let mut ra = RapierPlant::new(&spec).expect("default scene builds");
    ra.apply(&Actuation::default());
    c.bench_function("rapier_step_1_960", |b| {
        b.iter(|| {
            if ra.sense().time > 0.5 {
                ra.reset(&spec).expect("reset");
            }
            ra.step(h).expect("step")
        })
    });
    let mut mj = MujocoPlant::new(&spec).expect("default scene builds");
    mj.apply(&Actuation::default());
    c.bench_function("mujoco_step_1_960", |b| {
        b.iter(|| {
            if mj.sense().time > 0.5 {
                mj.reset(&spec).expect("reset");
            }
            mj.step(h).expect("step")
        })
    });
}

criterion_group!(benches, step);
criterion_main!(benches);
