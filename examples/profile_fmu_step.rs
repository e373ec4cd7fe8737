//! Replays the benchmark episode's controller inputs (5 kg, 0.2 m, 2 s, adaptive) through the
//! controller FMU or the native controller, for a profiler or a quick comparison of the two:
//!
//! ```sh
//! cargo build --release --example profile_fmu_step && cargo xtask fmu
//! valgrind --tool=callgrind target/release/examples/profile_fmu_step fmu 5
//! target/release/examples/profile_fmu_step native 200
//! ```
//!
//! The difference of the two is the FMI overhead per step (`cargo xtask bench-report`'s row).

use controller_fmu::control::{Controller, Outputs};
use mujoco_plant::MujocoPlant;
use parcel_lift::bench::bench_scenario;
use parcel_lift::fmu_backend::{DEFAULT_FMU, FmuBackend};
use parcel_lift::master::{ControllerBackend, NativeBackend, run_episode};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let fmu = args.get(1).map(String::as_str) == Some("fmu");
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let sc = bench_scenario();
    let mut plant = MujocoPlant::new(&sc.scene).expect("scene");
    let e = run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller).expect("params")), &sc).expect("episode");
    let inputs: Vec<_> = e.samples.iter().map(|s| s.inputs).collect();
    let h = sc.controller.control_step;
    let mut out = Outputs::default();
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let mut backend: Box<dyn ControllerBackend> = if fmu {
            Box::new(FmuBackend::load(std::path::Path::new(DEFAULT_FMU), &sc.controller).expect("FMU"))
        } else {
            Box::new(NativeBackend(Controller::new(sc.controller).expect("params")))
        };
        let t = std::time::Instant::now();
        for i in &inputs {
            backend.step(std::hint::black_box(i), h, &mut out).expect("step");
        }
        best = best.min(t.elapsed().as_secs_f64() / inputs.len() as f64);
    }
    eprintln!("{} steps, {} repeats, fastest {:.3} µs per step (wall time)", inputs.len(), repeats, best * 1e6);
}
