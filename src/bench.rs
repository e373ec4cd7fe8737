//! `parcel-lift bench`: how fast the whole loop is, and where the time goes.
//!
//! In one process and interleaved (the order rotates every repeat, so that a slow moment of
//! the machine does not fall on one contender), it times
//! * the bare plant stepping the episode's recorded torques (sense, apply, step: no controller),
//! * the native closed loop ([`run_episode`] with the controller in-process),
//! * the FMU closed loop ([`run_episode`] through the `fmi` crate),
//!
//! and prints µs per control step, real-time factor and the ratios, as medians of the repeats
//! with their range. The controller's time is then split by component, by replaying the
//! recorded inputs: the robot model (FK, J_b, M, g, Λ, η and c for both arms), the estimator
//! (adaptive minus non-adaptive replay of the carry), the hybrid controller and the rest (the
//! remainder) and the FMI copy (FMU replay minus native replay). Memory: the heap one FMU
//! instance holds after instantiation and initialization (glibc's `mallinfo2`), the peak
//! resident size of a whole `parcel-lift run`, and of experiment grids of 10 and 100 cells
//! (child processes, `getrusage`). Last, the time to draw one video frame ([`crate::video::time_frames`]).

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use controller_fmu::control::{Controller, Inputs, Outputs, Phase};
use controller_fmu::model::{Arm, ChainMode};
use mujoco_plant::MujocoPlant;
use nalgebra::SVector;
use plant_api::{Actuation, Plant};

use crate::experiments::{Cell, GridOptions, Variant, run_grid};
use crate::fmu_backend::FmuBackend;
use crate::master::{ControllerBackend, NativeBackend, Scenario, run_episode};

/// What `parcel-lift bench` runs.
pub struct BenchOptions {
    pub repeats: usize,
    pub fmu: PathBuf,
    /// This program, for the memory measurements in child processes.
    pub exe: PathBuf,
}

/// The benchmark episode: 5 kg, 0.2 m cube, 2 s trajectory, adaptive, with approach and place.
pub fn bench_scenario() -> Scenario {
    let mut sc = Scenario::default();
    sc.scene.parcel_mass = 5.0;
    sc.scene.parcel_size = [0.2; 3];
    sc.controller.trajectory.duration = 2.0;
    sc.controller.estimator.adaptive = true;
    sc.consistent()
}

/// Median, minimum and maximum.
#[derive(Clone, Copy, Debug)]
struct Stats {
    median: f64,
    min: f64,
    max: f64,
}

fn stats(mut xs: Vec<f64>) -> Stats {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    let median = if n % 2 == 1 { xs[n / 2] } else { 0.5 * (xs[n / 2 - 1] + xs[n / 2]) };
    Stats { median, min: xs[0], max: xs[n - 1] }
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.2} ({:.2}–{:.2})", self.median, self.min, self.max)
    }
}

/// Wall time (s) of the bare plant stepping `torques` after a reset (the reset is not timed).
fn time_bare_plant(plant: &mut MujocoPlant, sc: &Scenario, torques: &[[[f64; 7]; 2]]) -> Result<f64> {
    plant.reset(&sc.scene)?;
    let h = sc.controller.control_step;
    let start = Instant::now();
    for tau in torques {
        black_box(plant.sense());
        plant.apply(&Actuation { tau: *tau });
        plant.step(h)?;
    }
    Ok(start.elapsed().as_secs_f64())
}

/// Wall time (s) per replayed step of `inputs` through `backend`.
fn time_replay(backend: &mut dyn ControllerBackend, inputs: &[Inputs], h: f64) -> Result<f64> {
    let mut out = Outputs::default();
    let start = Instant::now();
    for i in inputs {
        backend.step(black_box(i), h, &mut out)?;
    }
    Ok(start.elapsed().as_secs_f64() / inputs.len() as f64)
}

/// Wall time (s) per step of the model evaluations the controller makes for both arms.
/// (The controller evaluates the 7-joint model in both chain modes.)
fn time_model(inputs: &[Inputs]) -> Result<f64> {
    let arm = Arm::<7>::iiwa14(ChainMode::Full7).context("iiwa model")?;
    let start = Instant::now();
    for i in inputs {
        for a in 0..2 {
            let q = SVector::<f64, 7>::from(i.q[a]);
            let qd = SVector::<f64, 7>::from(i.qd[a]);
            let state = arm.state(&q);
            let c = arm.coriolis_forces(&state, &qd);
            black_box((state.task_space().map(|t| t.inertia()[(0, 0)]).ok(), c[0]));
        }
    }
    Ok(start.elapsed().as_secs_f64() / inputs.len() as f64)
}

/// Peak resident set size (MiB) of `exe args…`, run to completion.
fn peak_rss_mib(exe: &Path, args: &[&str]) -> Result<f64> {
    let mut child = Command::new(exe).args(args).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn()?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: waiting for our own child; `status` and `usage` are valid out-pointers.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    if r != pid {
        let _ = child.kill();
        bail!("wait4 on {} failed", exe.display());
    }
    if !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0 {
        bail!("`{} {}` failed (status {status})", exe.display(), args.join(" "));
    }
    Ok(usage.ru_maxrss as f64 / 1024.0) // Linux reports KiB
}

/// Heap bytes in use (glibc: arena plus mmapped chunks).
fn heap_in_use() -> usize {
    // SAFETY: mallinfo2 only reads the allocator's counters.
    let m = unsafe { libc::mallinfo2() };
    m.uordblks + m.hblkhd
}

/// Heap bytes one FMU instance holds after instantiation and initialization.
fn fmu_instance_heap(fmu: &Path, sc: &Scenario) -> Result<f64> {
    // A first instance loads the library and warms every lazy table; the second is measured.
    let _first = FmuBackend::load(fmu, &sc.controller)?;
    let before = heap_in_use();
    let second = FmuBackend::load(fmu, &sc.controller)?;
    let after = heap_in_use();
    drop(second);
    Ok(after.saturating_sub(before) as f64 / 1024.0)
}

/// `parcel-lift bench --memory-grid N`: run N cells of the benchmark case (masses 1…8 kg, in
/// turn) as an experiment grid on two threads, for the peak-memory measurement.
pub fn run_memory_grid(cells: usize, out: &Path) -> Result<()> {
    let grid: Vec<Cell> = (0..cells)
        .map(|i| Cell {
            mass: 1.0 + (i % 8) as f64,
            size: 0.2,
            com: [0.0; 3],
            start_x: 0.0,
            duration: 2.0,
            thesis_success: true,
        })
        .collect();
    let opts = GridOptions { out, jobs: 2, resume: false };
    run_grid("memory-grid", &grid, &Variant::GRID[..1], &opts)?;
    Ok(())
}

/// Run the whole benchmark and return its report (Markdown).
///
/// # Errors
/// If an episode fails to run, the FMU does not load, or a child process fails.
pub fn run_bench(opts: &BenchOptions) -> Result<String> {
    let sc = bench_scenario();
    let h = sc.controller.control_step;
    let mut plant = MujocoPlant::new(&sc.scene)?;
    let recorded = run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller)?), &sc)?;
    if !recorded.summary.success {
        bail!("the benchmark episode failed: {:?}", recorded.summary.failure);
    }
    let torques: Vec<_> = recorded.samples.iter().map(|s| s.outputs.tau).collect();
    let inputs: Vec<_> = recorded.samples.iter().map(|s| s.inputs).collect();
    let steps = torques.len() as f64;
    let sim_time = recorded.summary.sim_time_s;

    // Interleaved closed-loop timing.
    let (mut bare, mut native, mut fmu) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..opts.repeats {
        for k in 0..3 {
            match (r + k) % 3 {
                0 => bare.push(time_bare_plant(&mut plant, &sc, &torques)?),
                1 => {
                    let mut b = NativeBackend(Controller::new(sc.controller)?);
                    native.push(run_episode(&mut plant, &mut b, &sc)?.summary.wall_time_s);
                }
                _ => {
                    let mut b = FmuBackend::load(&opts.fmu, &sc.controller)?;
                    fmu.push(run_episode(&mut plant, &mut b, &sc)?.summary.wall_time_s);
                }
            }
        }
    }
    let per_step = |xs: &[f64]| stats(xs.iter().map(|t| t / steps * 1e6).collect());
    let rtf = |xs: &[f64]| stats(xs.iter().map(|t| sim_time / t).collect());
    // Ratios of the fastest repeats (the least disturbed by the rest of the machine), and in
    // parentheses the median of the repeat-by-repeat ratios.
    let fastest = |xs: &[f64]| xs.iter().copied().fold(f64::INFINITY, f64::min);
    let ratio = |a: &[f64], b: &[f64]| {
        let paired = stats(a.iter().zip(b).map(|(x, y)| x / y).collect());
        format!("{:.3} ({:.3})", fastest(a) / fastest(b), paired.median)
    };

    // Component split, replaying the recorded inputs.
    let carry: Vec<Inputs> =
        recorded.samples.iter().filter(|s| s.outputs.phase == Phase::Carry).map(|s| s.inputs).collect();
    let (mut t_ctrl, mut t_fmu, mut t_model, mut t_adaptive, mut t_fixed) = (vec![], vec![], vec![], vec![], vec![]);
    for _ in 0..opts.repeats {
        t_ctrl.push(time_replay(&mut NativeBackend(Controller::new(sc.controller)?), &inputs, h)?);
        t_fmu.push(time_replay(&mut FmuBackend::load(&opts.fmu, &sc.controller)?, &inputs, h)?);
        t_model.push(time_model(&inputs)?);
        // The carry alone, from a controller that has just entered it.
        let carry_start = recorded.samples.iter().position(|s| s.outputs.phase == Phase::Carry).unwrap_or(0);
        for (adaptive, out) in [(true, &mut t_adaptive), (false, &mut t_fixed)] {
            let mut p = sc.controller;
            p.estimator.adaptive = adaptive;
            let mut c = NativeBackend(Controller::new(p)?);
            time_replay(&mut c, &inputs[..carry_start], h)?;
            out.push(time_replay(&mut c, &carry, h)?);
        }
    }
    let us = |xs: &[f64]| stats(xs.iter().map(|t| t * 1e6).collect()).median;
    let (ctrl, fmi_copy, model) = (us(&t_ctrl), us(&t_fmu) - us(&t_ctrl), us(&t_model));
    // Below the timing noise this difference can come out negative: shown as measured.
    let estimator = us(&t_adaptive) - us(&t_fixed);
    let hybrid = ctrl - model - estimator.max(0.0);

    // Memory.
    let fmu_heap_kib = fmu_instance_heap(&opts.fmu, &sc)?;
    let tmp = std::env::temp_dir().join(format!("parcel-lift-bench-{}", std::process::id()));
    let tmp_s = tmp.to_string_lossy().into_owned();
    let fmu_s = opts.fmu.to_string_lossy().into_owned();
    let run_rss = peak_rss_mib(&opts.exe, &["run", "--controller", "fmu", "--fmu", &fmu_s, "--out", &format!("{tmp_s}/run")])?;
    let grid10 = peak_rss_mib(&opts.exe, &["bench", "--memory-grid", "10", "--out", &format!("{tmp_s}/g10")])?;
    let grid100 = peak_rss_mib(&opts.exe, &["bench", "--memory-grid", "100", "--out", &format!("{tmp_s}/g100")])?;
    let _ = std::fs::remove_dir_all(&tmp);
    // Last: it loads the GL libraries into this process.
    let (first_frame, per_frame) = crate::video::time_frames(&sc, &recorded, 640, 480, 60)?;

    let mut md = String::new();
    let _ = writeln!(md, "## Closed loop: {} control steps of 1/240 s ({sim_time:.2} s simulated), physics at 1/960 s, {} repeats interleaved\n", steps, opts.repeats);
    let _ = writeln!(md, "Median (range) over the repeats. Ratios: of the fastest repeats (the least disturbed by the rest of the machine), and in parentheses the median of the repeat-by-repeat ratios.\n");
    let _ = writeln!(md, "| loop | µs per control step | real-time factor |");
    let _ = writeln!(md, "| --- | --- | --- |");
    for (name, xs) in [("bare plant (recorded torques)", &bare), ("native closed loop", &native), ("FMU closed loop (fmi crate)", &fmu)] {
        let _ = writeln!(md, "| {name} | {} | {} |", per_step(xs), rtf(xs));
    }
    let _ = writeln!(md, "\n| ratio | measured | target |");
    let _ = writeln!(md, "| --- | --- | --- |");
    let _ = writeln!(md, "| FMU closed loop / bare plant | {} | ≤ 1.10 |", ratio(&fmu, &bare));
    let _ = writeln!(md, "| native closed loop / bare plant | {} | — |", ratio(&native, &bare));
    let _ = writeln!(md, "| FMU / native (closed loop) | {} | ≤ 1.02 |", ratio(&fmu, &native));
    let _ = writeln!(md, "| real-time factor, FMU closed loop: fastest repeat (median) | {:.1} ({:.1}) | ≥ 60 |", sim_time / fastest(&fmu), rtf(&fmu).median);
    let _ = writeln!(md, "\n## The controller's time per step (both arms, whole episode replayed; medians)\n");
    let _ = writeln!(md, "| component | µs per step | share |");
    let _ = writeln!(md, "| --- | --- | --- |");
    let total = ctrl + fmi_copy.max(0.0);
    for (name, t) in [
        ("robot model (FK, J_b, M, g, Λ, η, c; both arms)", model),
        ("estimator (carry replay: adaptive − non-adaptive; ≤ 0 is below the noise)", estimator),
        ("hybrid controller, force closure, supervisor (remainder)", hybrid),
        ("FMI copy (FMU − native replay; ≤ 0 is below the noise)", fmi_copy),
    ] {
        let _ = writeln!(md, "| {name} | {t:.2} | {:.0} % |", 100.0 * t / total);
    }
    let _ = writeln!(md, "| **controller step, native** | **{ctrl:.2}** | |");
    let _ = writeln!(md, "| **controller step, through the FMU** | **{:.2}** | |", us(&t_fmu));
    let _ = writeln!(md, "\n## Memory\n");
    let _ = writeln!(md, "| what | measured | target |");
    let _ = writeln!(md, "| --- | --- | --- |");
    let _ = writeln!(md, "| heap of one FMU instance after instantiation and initialization | {fmu_heap_kib:.0} KiB | ≤ 1024 KiB |");
    let _ = writeln!(md, "| peak resident size of `parcel-lift run` (FMU) | {run_rss:.1} MiB | ≤ 150 MiB |");
    let _ = writeln!(md, "| peak resident size of a 10-cell grid (2 threads) | {grid10:.1} MiB | flat in the number of cells |");
    let _ = writeln!(md, "| peak resident size of a 100-cell grid (2 threads) | {grid100:.1} MiB | flat in the number of cells |");
    let _ = writeln!(md, "\n## Rendering (`run --video`: EGL on Mesa's llvmpipe, 640×480, oblique camera, overlay; no encoding)\n");
    let _ = writeln!(md, "| what | measured |");
    let _ = writeln!(md, "| --- | --- |");
    let _ = writeln!(md, "| first frame (EGL context, MuJoCo's rendering context, shaders) | {:.0} ms |", first_frame * 1e3);
    let _ = writeln!(md, "| each further frame (mean of 60) | {:.0} ms |", per_frame * 1e3);
    Ok(md)
}

/// The machine and toolchain the report ran on.
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let rustc = Command::new("rustc").arg("--version").output().ok().map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    format!(
        "{cpu}, {cores} cores available; {}; MuJoCo {}; release profile",
        rustc.unwrap_or_else(|| "rustc unknown".into()),
        mujoco_plant::mujoco_version()
    )
}

/// What the profile shows, for the report: instruction counts (callgrind, which does not depend
/// on the machine's load) of `examples/profile_controller_step.rs` at the commit that added it.
pub const PROFILE_NOTES: &str = r#"## Where the time goes (callgrind)

Instruction counts do not depend on the machine's load; wall times on a shared 2-core machine
do. `valgrind --tool=callgrind --toggle-collect='*Controller*step*'
target/release/examples/profile_controller_step` (the benchmark episode, then its carry
replayed 20 times, ≈ 12 800 steps) gives ≈ 50 500 instructions per control step for both arms
(locked A3, full dynamics, adaptive):

| part of `Controller::step` | share of its instructions |
| --- | --- |
| robot model: `Arm::state` (FK, J_s, J_b, CRBA M, g) | 31 % (FK alone 15 %) |
| Coriolis forces (RNEA) | 8 % |
| σ_min of J_b (symmetric eigenvalues of J_b J_bᵀ, a diagnostic output) | 25 % |
| hybrid force/position law (Cholesky of M, Λ, P, pose log, adjoints) | 19 % |
| copies of the per-arm model evaluations and outputs (memcpy) | 10 % |
| force closure, estimator, supervisor, trajectory | the rest (≈ 7 %) |

The 3 µs target for a 7-DoF step of both arms needs ≈ 12 000 instructions: a quarter of this.
The model is already allocation-free and static-sized; what is left is arithmetic. Cheaper
σ_min estimates were tried and measured: power iteration on (J Jᵀ)⁻¹ from a fixed start missed
by up to 20 % (a start nearly orthogonal to the eigenvector), repeated squaring was exact to
4e-5 but cost as much as the eigen-decomposition, bisection on the Cholesky test needs ~40
factorizations for 1e-6 and costs as much again. MuJoCo's `mj_step` is ≈ 140 000 instructions
per 1/960 s substep (collision, the elliptic-cone Newton solver, RNE): four of them per
control step are ≈ 90 % of the closed loop, so the real-time factor is set by the plant.
"#;
