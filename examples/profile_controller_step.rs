//! Replays the carry of the benchmark episode (5 kg, 0.2 m, 2 s, adaptive) through
//! `Controller::step` 20 times, for a profiler:
//!
//! ```sh
//! cargo build --release --example profile_controller_step
//! valgrind --tool=callgrind --toggle-collect='controller_fmu::control::controller::Controller::step' \
//!     target/release/examples/profile_controller_step [full7]
//! callgrind_annotate --inclusive=yes callgrind.out.*
//! ```
//!
//! It prints how many `Controller::step` calls it made (the episode's, those before the carry and
//! those of the replays): callgrind's `Collected` divided by that is the instructions per step.
//! Name the function in full: a pattern such as `*Controller*step*` also matches
//! `Controller::step::{{closure}}` (the arms' model evaluation), and collection, toggled again on
//! entering it, is off inside it.
//!
//! Instruction counts do not depend on what else the machine is doing, unlike wall time.

use controller_fmu::control::{ChainMode, Controller, Outputs, Phase};
use mujoco_plant::MujocoPlant;
use parcel_lift::bench::bench_scenario;
use parcel_lift::master::{NativeBackend, run_episode};

fn main() {
    let mut sc = bench_scenario();
    if std::env::args().nth(1).as_deref() == Some("full7") {
        sc.controller.chain = ChainMode::Full7;
    }
    let mut plant = MujocoPlant::new(&sc.scene).expect("scene");
    let e = run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller).expect("params")), &sc).expect("episode");
    let inputs: Vec<_> = e.samples.iter().map(|s| s.inputs).collect();
    let start = e.samples.iter().position(|s| s.outputs.phase == Phase::Carry).expect("a carry");
    let end = e.samples.iter().rposition(|s| s.outputs.phase == Phase::Carry).expect("a carry");
    let h = sc.controller.control_step;
    let mut c = Controller::new(sc.controller).expect("params");
    let mut out = Outputs::default();
    for i in &inputs[..start] {
        c.step(i, h, &mut out);
    }
    let snapshot = c.snapshot();
    let repeats = 20;
    let t = std::time::Instant::now();
    for _ in 0..repeats {
        c.restore(&snapshot);
        for i in &inputs[start..end] {
            c.step(std::hint::black_box(i), h, &mut out);
        }
    }
    let n = repeats * (end - start);
    let wall = t.elapsed().as_secs_f64() / n as f64 * 1e6;
    let episode = e.samples.len();
    eprintln!("{n} carry steps, {wall:.2} µs per step (wall time)");
    eprintln!(
        "{} Controller::step calls: {episode} in the episode, {start} before the carry, {n} in {repeats} replays of its carry",
        episode + start + n
    );
}
