//! The closed loop, part by part: one controller step for both arms (carry phase, full
//! dynamics, 7-DoF and locked-A3), one FMU round trip through the `fmi` crate (set inputs,
//! doStep, get outputs), one plant step (MuJoCo, 1/240 s of recorded torques), and a whole
//! episode (5 kg, 0.2 m, 2 s trajectory, approach and place) native and through the FMU.
//!
//! Targets: controller step for both arms, 7-DoF, ≤ 3 µs. `cargo xtask bench-report`
//! measures the ratios (closed loop / bare plant, FMU / native) interleaved in one process.
//! The FMU benches need `cargo xtask fmu` first and are skipped without it.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use controller_fmu::control::{ChainMode, Controller, Inputs, Outputs, Phase};
use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use mujoco_plant::MujocoPlant;
use parcel_lift::fmu_backend::{DEFAULT_FMU, FmuBackend};
use parcel_lift::master::{ControllerBackend, NativeBackend, Scenario, run_episode};
use plant_api::{Actuation, Plant};

fn scenario(chain: ChainMode) -> Scenario {
    let mut sc = parcel_lift::bench::bench_scenario();
    sc.controller.chain = chain;
    sc
}

fn fmu() -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(DEFAULT_FMU);
    if path.is_file() {
        Some(path)
    } else {
        eprintln!("no FMU at {}: FMU benches skipped (run `cargo xtask fmu`)", path.display());
        None
    }
}

/// The episode's recorded controller inputs and torques, and the index of the first carry step.
struct Recording {
    inputs: Vec<Inputs>,
    torques: Vec<[[f64; 7]; 2]>,
    carry_start: usize,
    carry_end: usize,
}

fn record(sc: &Scenario) -> Recording {
    // The whole episode is what is timed: the limits only reported (see below).
    let sc = &Scenario { limits: parcel_lift::limits::LimitMode::Report, ..sc.clone() };
    let mut plant = MujocoPlant::new(&sc.scene).expect("scene");
    let mut native = NativeBackend(Controller::new(sc.controller).expect("params"));
    let e = run_episode(&mut plant, &mut native, sc).expect("episode");
    // Placed by the thesis's criterion; the Full7 chain's free A3 overshoots its datasheet
    // velocity by 0.1 % in the carry (1.7468 > 1.7453 rad/s), which the cell's criterion fails.
    assert!(e.summary.verdicts.thesis.success, "the benchmark episode succeeds: {:?}", e.summary.verdicts);
    let carry_start = e.samples.iter().position(|s| s.outputs.phase == Phase::Carry).expect("a carry phase");
    let carry_end = e.samples.iter().rposition(|s| s.outputs.phase == Phase::Carry).expect("a carry phase");
    Recording {
        inputs: e.samples.iter().map(|s| s.inputs).collect(),
        torques: e.samples.iter().map(|s| s.outputs.tau).collect(),
        carry_start,
        carry_end,
    }
}

/// Steps `backend` through the recording up to (not including) the first carry step.
fn step_to_carry(backend: &mut dyn ControllerBackend, rec: &Recording, h: f64) {
    let mut out = Outputs::default();
    for inputs in &rec.inputs[..rec.carry_start] {
        backend.step(inputs, h, &mut out).expect("step");
    }
}

fn controller_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("controller step, both arms, carry");
    for (name, chain) in [("Full7", ChainMode::Full7), ("LockedA3", ChainMode::LockedA3)] {
        let sc = scenario(chain);
        let rec = record(&sc);
        let h = sc.controller.control_step;
        let mut controller = Controller::new(sc.controller).expect("params");
        let mut out = Outputs::default();
        for inputs in &rec.inputs[..rec.carry_start] {
            controller.step(inputs, h, &mut out);
        }
        let at_carry = controller.snapshot();
        let carry = &rec.inputs[rec.carry_start..rec.carry_end];
        group.throughput(Throughput::Elements(carry.len() as u64));
        group.bench_function(format!("{name}: the carry's {} steps", carry.len()), |b| {
            b.iter_batched_ref(
                || {
                    let mut c = controller.clone();
                    c.restore(&at_carry);
                    c
                },
                |c| {
                    for inputs in carry {
                        c.step(black_box(inputs), h, &mut out);
                    }
                    black_box(out.tau[0][0])
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

fn fmu_round_trip(c: &mut Criterion) {
    let Some(path) = fmu() else { return };
    let sc = scenario(ChainMode::LockedA3);
    let rec = record(&sc);
    let h = sc.controller.control_step;
    let carry = &rec.inputs[rec.carry_start..rec.carry_end];
    let mut group = c.benchmark_group("FMU round trip (fmi crate: set inputs, doStep, get outputs), carry");
    group.throughput(Throughput::Elements(carry.len() as u64));
    let mut fmu = FmuBackend::load(&path, &sc.controller).expect("FMU");
    step_to_carry(&mut fmu, &rec, h);
    let at_carry = fmu.save_state().expect("fmi2GetFMUstate");
    let mut out = Outputs::default();
    group.bench_function(format!("FMU: the carry's {} steps", carry.len()), |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                fmu.restore_state(&at_carry).expect("fmi2SetFMUstate");
                let start = Instant::now();
                for inputs in carry {
                    fmu.step(black_box(inputs), h, &mut out).expect("step");
                }
                total += start.elapsed();
            }
            total
        })
    });
    let mut native = NativeBackend(Controller::new(sc.controller).expect("params"));
    step_to_carry(&mut native, &rec, h);
    let at_carry = native.0.snapshot();
    group.bench_function(format!("native: the carry's {} steps", carry.len()), |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                native.0.restore(&at_carry);
                let start = Instant::now();
                for inputs in carry {
                    native.step(black_box(inputs), h, &mut out).expect("step");
                }
                total += start.elapsed();
            }
            total
        })
    });
    group.finish();
}

fn plant_step(c: &mut Criterion) {
    let sc = scenario(ChainMode::LockedA3);
    let rec = record(&sc);
    let h = sc.controller.control_step;
    let mut plant = MujocoPlant::new(&sc.scene).expect("scene");
    let mut group = c.benchmark_group("plant step (MuJoCo, recorded torques)");
    group.throughput(Throughput::Elements(rec.torques.len() as u64));
    group.sample_size(10);
    group.bench_function(format!("the episode's {} steps of 1/240 s", rec.torques.len()), |b| {
        b.iter(|| {
            plant.reset(&sc.scene).expect("reset");
            for tau in &rec.torques {
                let _ = black_box(plant.sense());
                plant.apply(&Actuation { tau: *tau });
                plant.step(h).expect("step");
            }
        })
    });
    group.finish();
}

fn episode(c: &mut Criterion) {
    let sc = scenario(ChainMode::LockedA3);
    let mut group = c.benchmark_group("whole episode (5 kg, 0.2 m, 2 s, adaptive)");
    group.sample_size(10);
    let mut plant = MujocoPlant::new(&sc.scene).expect("scene");
    group.bench_function("native", |b| {
        b.iter(|| {
            let mut native = NativeBackend(Controller::new(sc.controller).expect("params"));
            run_episode(&mut plant, &mut native, &sc).expect("episode").summary.success
        })
    });
    if let Some(path) = fmu() {
        group.bench_function("FMU", |b| {
            b.iter_batched(
                || FmuBackend::load(&path, &sc.controller).expect("FMU"),
                |mut fmu| run_episode(&mut plant, &mut fmu, &sc).expect("episode").summary.success,
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, controller_step, fmu_round_trip, plant_step, episode);
criterion_main!(benches);
