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
use plant_api::{Actuation, Physics, Plant};

use crate::experiments::{Cell, GridOptions, Variant, run_grid};
use crate::fmu_backend::FmuBackend;
use crate::master::{ControllerBackend, NativeBackend, Scenario, run_episode};

/// What `parcel-lift bench` runs.
pub struct BenchOptions {
    pub repeats: usize,
    pub fmu: PathBuf,
    /// This program, for the memory and throughput measurements in child processes.
    pub exe: PathBuf,
    /// Episodes of each throughput campaign (1 job, 2 jobs, Ray; both profiles).
    pub campaign_episodes: u64,
    /// Episodes of the fast-against-accurate comparison (0: skip it).
    pub physics_episodes: u64,
    /// The Python with Ray (the project's `.venv`), for `python/ray_campaign.py`.
    pub python: Option<PathBuf>,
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

/// Peak resident set size (MiB) of `exe args…`, run to completion: the child's own `VmHWM`
/// (/proc/PID/status), polled every 5 ms until it exits. (`wait4`'s `ru_maxrss` would not do:
/// it counts the pages the child shared with this process between fork and exec, so every
/// child would report at least this process's size.)
fn peak_rss_mib(exe: &Path, args: &[&str]) -> Result<f64> {
    let mut child = Command::new(exe).args(args).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn()?;
    let status_file = format!("/proc/{}/status", child.id());
    let hwm_kib = || -> Option<f64> {
        let text = std::fs::read_to_string(&status_file).ok()?;
        let line = text.lines().find(|l| l.starts_with("VmHWM:"))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    let mut peak = 0.0f64;
    let status = loop {
        if let Some(kib) = hwm_kib() {
            peak = peak.max(kib);
        }
        if let Some(status) = child.try_wait()? {
            break status;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    if !status.success() {
        bail!("`{} {}` failed ({status})", exe.display(), args.join(" "));
    }
    Ok(peak / 1024.0)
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

/// The benchmark episode on physics profile `physics`.
pub fn bench_scenario_on(physics: Physics) -> Scenario {
    let mut sc = bench_scenario();
    sc.scene.physics = physics;
    sc
}

/// Wall time (s) of bare `mj_step` stepping `torques` (the same substeps as the plant; no
/// sensing, clipping or checks) after a reset (not timed).
fn time_bare_mj_step(plant: &mut MujocoPlant, sc: &Scenario, torques: &[[[f64; 7]; 2]]) -> Result<f64> {
    plant.reset(&sc.scene)?;
    let h = sc.controller.control_step;
    let start = Instant::now();
    for tau in torques {
        plant.bare_mj_step(black_box(tau), h)?;
    }
    let t = start.elapsed().as_secs_f64();
    plant.reset(&sc.scene)?;
    Ok(t)
}

/// Per-step wall times (s) of the controller's stages over `inputs`, both arms, each stage timed
/// alone on the previous stage's results (computed beforehand): the model (`Arm::state` and
/// Coriolis), the evaluation (payload regressor, M̂, ĝ), the task-space law
/// (`task_space_torques` on the locked-A3 chain toward the current pose with a push), and one
/// σ_min of both arms.
fn time_stages(sc: &Scenario, inputs: &[Inputs]) -> Result<[f64; 4]> {
    use controller_fmu::control::arm_eval::{ArmEval, Payload, sigma_min};
    use controller_fmu::control::chain::task_space_torques;
    use controller_fmu::control::estimator::payload_regressor;
    use controller_fmu::control::hybrid::{HybridState, HybridTarget};
    use controller_fmu::model::LOCKED_A3_DOFS;
    use nalgebra::{Vector3, Vector6};
    let arm = Arm::<7>::iiwa14(ChainMode::Full7).context("iiwa model")?;
    let p = sc.controller;
    let h = p.control_step;
    let weight = -Vector3::from(p.gravity);
    let n = inputs.len() as f64;
    let joint = |i: &Inputs, a: usize| (SVector::<f64, 7>::from(i.q[a]), SVector::<f64, 7>::from(i.qd[a]));
    // The model.
    let start = Instant::now();
    for i in inputs {
        for a in 0..2 {
            let (q, qd) = joint(i, a);
            let state = arm.state(black_box(&q));
            black_box((state.mass_matrix()[(0, 0)], arm.coriolis_forces(&state, &qd)[0]));
        }
    }
    let t_model = start.elapsed().as_secs_f64() / n;
    let states: Vec<_> = inputs.iter().flat_map(|i| (0..2).map(move |a| joint(i, a))).map(|(q, qd)| {
        let state = arm.state(&q);
        let c = arm.coriolis_forces(&state, &qd);
        (state, qd, c)
    }).collect();
    // The evaluation.
    let evaluate = |(state, qd, c): &(controller_fmu::model::ModelState<7>, SVector<f64, 7>, SVector<f64, 7>)| {
        let kin = state.kinematics();
        let g1 = payload_regressor(kin.jacobian_body(), kin.pose_world(), &Vector3::x(), p.fingertip_radius, &weight);
        ArmEval::new(state, qd, Some(*c), &Payload { mass: 2.5, inertia: p.estimator.inertia(), unit_weight: g1 })
    };
    let start = Instant::now();
    for x in &states {
        black_box(evaluate(black_box(x)).bias[0]);
    }
    let t_eval = start.elapsed().as_secs_f64() / n;
    let evals: Vec<ArmEval> = states.iter().map(evaluate).collect();
    // The task-space law.
    let mut hybrid = [HybridState::default(); 2];
    let start = Instant::now();
    for (k, eval) in evals.iter().enumerate() {
        let target = HybridTarget {
            pose: eval.pose,
            twist: Vector6::zeros(),
            twist_rate: Vector6::zeros(),
            push_direction: Some(Vector3::x()),
            force: 50.0,
            measured_force: inputs[k / 2].normal_force[k % 2],
            moment: Vector3::zeros(),
        };
        let t = task_space_torques(&p, &mut hybrid[k % 2], black_box(eval), &target, &eval.q, h, false);
        black_box(t.map(|t| t.feedback[0]).ok());
    }
    let t_law = start.elapsed().as_secs_f64() / n;
    // σ_min.
    let start = Instant::now();
    for eval in &evals {
        black_box(sigma_min(&black_box(eval).select(&LOCKED_A3_DOFS).jacobian_body));
    }
    let t_sigma = start.elapsed().as_secs_f64() / n;
    Ok([t_model, t_eval, t_law, t_sigma])
}

/// Wall time (s) and peak resident size (MiB) of `exe args…`, run to completion.
fn run_child(exe: &Path, args: &[&str]) -> Result<(f64, f64)> {
    let start = Instant::now();
    let rss = peak_rss_mib(exe, args)?;
    Ok((start.elapsed().as_secs_f64(), rss))
}

/// `summary.json`'s `episodes_per_second` in `dir`.
fn episodes_per_second(dir: &Path) -> Result<f64> {
    let text = std::fs::read_to_string(dir.join("summary.json")).with_context(|| format!("{}/summary.json", dir.display()))?;
    let j: serde_json::Value = serde_json::from_str(&text)?;
    j["episodes_per_second"].as_f64().context("summary.json has no episodes_per_second")
}

/// A plant that adds the wall time of its steps and sensing to `time_s`.
struct TimedPlant<'a> {
    inner: &'a mut dyn Plant,
    time_s: std::cell::Cell<f64>,
}

impl Plant for TimedPlant<'_> {
    fn reset(&mut self, scene: &plant_api::SceneSpec) -> Result<(), plant_api::PlantError> {
        self.inner.reset(scene)
    }
    fn set_arm_state(&mut self, arm: usize, q: &[f64; 7], qd: &[f64; 7]) {
        self.inner.set_arm_state(arm, q, qd);
    }
    fn apply(&mut self, act: &Actuation) {
        self.inner.apply(act);
    }
    fn step(&mut self, h: f64) -> Result<(), plant_api::PlantError> {
        let t = Instant::now();
        let r = self.inner.step(h);
        self.time_s.set(self.time_s.get() + t.elapsed().as_secs_f64());
        r
    }
    fn sense(&self) -> plant_api::Sensors {
        let t = Instant::now();
        let s = self.inner.sense();
        self.time_s.set(self.time_s.get() + t.elapsed().as_secs_f64());
        s
    }
}

/// A controller backend that adds the wall time of its steps to `time_s`.
struct TimedBackend {
    inner: NativeBackend,
    time_s: f64,
}

impl ControllerBackend for TimedBackend {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        let t = Instant::now();
        let r = self.inner.step(inputs, h, outputs);
        self.time_s += t.elapsed().as_secs_f64();
        r
    }
    fn controller(&self) -> Option<&Controller> {
        self.inner.controller()
    }
}

/// Where a campaign episode's wall time goes, per episode (s): the plan (`Controller::new`),
/// the scene (MJCF and compile), the physics (the plant's steps and sensing), the controller's
/// steps, and the master's rest (sensor model, record, summary); a refused parcel counts
/// with its plan alone.
#[derive(Clone, Copy, Debug, Default)]
pub struct EpisodeParts {
    pub plan: f64,
    pub scene: f64,
    pub physics: f64,
    pub controller: f64,
    pub rest: f64,
    pub sim_time: f64,
}

impl EpisodeParts {
    pub fn total(&self) -> f64 {
        self.plan + self.scene + self.physics + self.controller + self.rest
    }
}

/// [`EpisodeParts`] averaged over episodes `0..n` of the `thesis` envelope at seed 1 on
/// `physics`, one after another in this process, as a campaign's job runs them.
pub fn campaign_episode_parts(physics: Physics, n: u64) -> Result<EpisodeParts> {
    let mut envelope = crate::envelope::Envelope::load("thesis")?;
    envelope.set_physics(physics);
    let mut sum = EpisodeParts::default();
    for i in 0..n {
        let sc = envelope.scenario(&envelope.draw(1, i));
        let t = Instant::now();
        let controller = Controller::new(sc.controller);
        let plan = t.elapsed().as_secs_f64();
        sum.plan += plan;
        // A refused parcel costs its campaign the plan alone.
        let Ok(controller) = controller else { continue };
        let t = Instant::now();
        let mut plant = MujocoPlant::new(&sc.scene)?;
        let scene = t.elapsed().as_secs_f64();
        let mut timed = TimedPlant { inner: &mut plant, time_s: std::cell::Cell::new(0.0) };
        let mut backend = TimedBackend { inner: NativeBackend(controller), time_s: 0.0 };
        let t = Instant::now();
        let summary = run_episode(&mut timed, &mut backend, &sc)?.summary;
        let run = t.elapsed().as_secs_f64();
        let physics = timed.time_s.get();
        sum.scene += scene;
        sum.physics += physics;
        sum.controller += backend.time_s;
        sum.rest += run - physics - backend.time_s;
        sum.sim_time += summary.sim_time_s;
    }
    let k = n.max(1) as f64;
    Ok(EpisodeParts {
        plan: sum.plan / k,
        scene: sum.scene / k,
        physics: sum.physics / k,
        controller: sum.controller / k,
        rest: sum.rest / k,
        sim_time: sum.sim_time / k,
    })
}

/// Run the whole benchmark and return its report (Markdown).
///
/// # Errors
/// If an episode fails to run, the FMU does not load, or a child process fails.
pub fn run_bench(opts: &BenchOptions) -> Result<String> {
    let profiles = [Physics::Accurate, Physics::Fast];
    let scenarios = profiles.map(bench_scenario_on);
    let h = scenarios[0].controller.control_step;
    let mut plant = MujocoPlant::new(&scenarios[0].scene)?;
    let mut recorded = Vec::new();
    for sc in &scenarios {
        let e = run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller)?), sc)?;
        if !e.summary.verdicts.thesis.success {
            bail!("the benchmark episode failed on physics {}: {:?}", sc.scene.physics.name(), e.summary.verdicts.thesis);
        }
        recorded.push(e);
    }
    let torques: Vec<Vec<_>> = recorded.iter().map(|e| e.samples.iter().map(|s| s.outputs.tau).collect()).collect();
    let steps: Vec<f64> = torques.iter().map(|t| t.len() as f64).collect();
    let sim_time = recorded[0].summary.sim_time_s;

    // Interleaved closed-loop timing: 4 loops × 2 profiles, the order rotating every repeat.
    // times[loop][profile] holds one wall time per repeat.
    let mut times: [[Vec<f64>; 2]; 4] = Default::default();
    for r in 0..opts.repeats {
        for k in 0..8 {
            let slot = (r + k) % 8;
            let (lp, pr) = (slot / 2, slot % 2);
            let sc = &scenarios[pr];
            let t = match lp {
                0 => time_bare_mj_step(&mut plant, sc, &torques[pr])?,
                1 => time_bare_plant(&mut plant, sc, &torques[pr])?,
                2 => run_episode(&mut plant, &mut NativeBackend(Controller::new(sc.controller)?), sc)?.summary.wall_time_s,
                _ => run_episode(&mut plant, &mut FmuBackend::load(&opts.fmu, &sc.controller)?, sc)?.summary.wall_time_s,
            };
            times[lp][pr].push(t);
        }
    }
    let per_step = |xs: &[f64], n: f64| stats(xs.iter().map(|t| t / n * 1e6).collect());
    // Ratios of the fastest repeats (the least disturbed by the rest of the machine), and in
    // parentheses the median of the repeat-by-repeat ratios (both per control step).
    let fastest = |xs: &[f64]| xs.iter().copied().fold(f64::INFINITY, f64::min);
    let ratio = |a: &[f64], na: f64, b: &[f64], nb: f64| {
        let paired = stats(a.iter().zip(b).map(|(x, y)| (x / na) / (y / nb)).collect());
        format!("{:.3} ({:.3})", (fastest(a) / na) / (fastest(b) / nb), paired.median)
    };

    // The controller's stages, replaying the recorded (accurate) inputs.
    let sc = &scenarios[0];
    let inputs: Vec<Inputs> = recorded[0].samples.iter().map(|s| s.inputs).collect();
    let carry_start = recorded[0].samples.iter().position(|s| s.outputs.phase == Phase::Carry).unwrap_or(0);
    let carry: Vec<Inputs> = recorded[0].samples.iter().filter(|s| s.outputs.phase == Phase::Carry).map(|s| s.inputs).collect();
    let (mut t_ctrl, mut t_fmu, mut t_stage, mut t_adaptive, mut t_fixed) = (vec![], vec![], vec![], vec![], vec![]);
    for _ in 0..opts.repeats {
        t_ctrl.push(time_replay(&mut NativeBackend(Controller::new(sc.controller)?), &inputs, h)?);
        t_fmu.push(time_replay(&mut FmuBackend::load(&opts.fmu, &sc.controller)?, &inputs, h)?);
        t_stage.push(time_stages(sc, &carry)?);
        for (adaptive, out) in [(true, &mut t_adaptive), (false, &mut t_fixed)] {
            let mut p = sc.controller;
            p.estimator.adaptive = adaptive;
            let mut c = NativeBackend(Controller::new(p)?);
            time_replay(&mut c, &inputs[..carry_start], h)?;
            out.push(time_replay(&mut c, &carry, h)?);
        }
    }
    let us = |xs: &[f64]| stats(xs.iter().map(|t| t * 1e6).collect()).median;
    let stage = |k: usize| us(&t_stage.iter().map(|s| s[k]).collect::<Vec<_>>());
    let (ctrl, fmu_step) = (us(&t_ctrl), us(&t_fmu));
    let (model, eval, law, sigma) = (stage(0), stage(1), stage(2), stage(3));
    let sigma_amortized = sigma / f64::from(controller_fmu::control::controller::SIGMA_MIN_PERIOD);
    // Below the timing noise this difference can come out negative: shown as measured.
    let estimator = us(&t_adaptive) - us(&t_fixed);
    // The carry's step, in which every stage runs.
    let carry_step = us(&t_adaptive);
    let rest = carry_step - model - eval - law - sigma_amortized - estimator.max(0.0);

    // Memory and throughput, in child processes.
    let fmu_heap_kib = fmu_instance_heap(&opts.fmu, sc)?;
    let tmp = std::env::temp_dir().join(format!("parcel-lift-bench-{}", std::process::id()));
    let tmp_s = tmp.to_string_lossy().into_owned();
    let fmu_s = opts.fmu.to_string_lossy().into_owned();
    let run_rss = peak_rss_mib(&opts.exe, &["run", "--controller", "fmu", "--fmu", &fmu_s, "--out", &format!("{tmp_s}/run")])?;
    let grid10 = peak_rss_mib(&opts.exe, &["bench", "--memory-grid", "10", "--out", &format!("{tmp_s}/g10")])?;
    let grid100 = peak_rss_mib(&opts.exe, &["bench", "--memory-grid", "100", "--out", &format!("{tmp_s}/g100")])?;
    let n = opts.campaign_episodes.max(1);
    let n_s = n.to_string();
    // episodes/s [profile][jobs 1, jobs 2] of each repeat, the repeats interleaved (this machine's
    // speed drifts by up to 30 % between runs); Ray once per profile; peak RSS of the 2-job
    // campaign at N/4 and N.
    let mut eps_runs = [[[f64::NAN; THROUGHPUT_REPEATS]; 2]; 2];
    let mut ray_eps = [f64::NAN; 2];
    let mut rss = [[f64::NAN; 2]; 2];
    let mut ray_note = String::new();
    for r in 0..THROUGHPUT_REPEATS {
        for (k, physics) in profiles.iter().enumerate() {
            let name = physics.name();
            for (j, jobs) in ["1", "2"].iter().enumerate() {
                let dir = format!("{tmp_s}/campaign-{name}-{jobs}-{r}");
                let (_, peak) = run_child(&opts.exe, &["campaign", "--envelope", "thesis", "--count", &n_s, "--seed", "1", "--jobs", jobs, "--physics", name, "--out", &dir])?;
                eps_runs[k][j][r] = episodes_per_second(Path::new(&dir))?;
                if j == 1 {
                    rss[k][1] = rss[k][1].max(peak);
                }
            }
        }
    }
    for (k, physics) in profiles.iter().enumerate() {
        let name = physics.name();
        let quarter = (n / 4).max(1).to_string();
        let (_, peak) = run_child(&opts.exe, &["campaign", "--envelope", "thesis", "--count", &quarter, "--seed", "1", "--jobs", "2", "--physics", name, "--out", &format!("{tmp_s}/campaign-{name}-q")])?;
        rss[k][0] = peak;
        match &opts.python {
            Some(python) if python.is_file() => {
                let dir = format!("{tmp_s}/ray-{name}");
                let exe_s = opts.exe.to_string_lossy().into_owned();
                let chunk = (n / 8).max(1).to_string();
                let status = Command::new(python)
                    .args(["python/ray_campaign.py", "--envelope", "thesis", "--count", &n_s, "--seed", "1", "--chunk", &chunk, "--address", "local", "--cpus", "2", "--physics", name, "--bin", &exe_s, "--out", &dir])
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::null())
                    .status();
                match status {
                    Ok(s) if s.success() => ray_eps[k] = episodes_per_second(Path::new(&dir))?,
                    other => ray_note = format!("the Ray driver failed ({other:?})"),
                }
            }
            _ => ray_note = "no Python environment with Ray (`.venv`): not measured".into(),
        }
    }
    // Where a campaign episode's time goes, in this process, one job.
    let parts = [campaign_episode_parts(profiles[0], n)?, campaign_episode_parts(profiles[1], n)?];
    // The fast profile against the accurate one on a campaign's draws: `thesis` as the issue
    // asks, then with the limits only reported (every episode runs to its end, judged as the
    // thesis judged its runs).
    let physics_md: Vec<String> = ["thesis", "envelopes/thesis-limits-report.toml"]
        .iter()
        .map(|envelope| -> Result<String> {
            if opts.physics_episodes == 0 {
                return Ok("Not run (`--physics-episodes 0`).\n".into());
            }
            let runner = crate::campaign::Runner {
                controller: crate::fmu_backend::ControllerKind::Native,
                fmu: opts.fmu.clone(),
                plant: crate::plants::PlantKind::Mujoco,
            };
            let c = crate::physics_check::compare(&crate::envelope::Envelope::load(envelope)?, 1, opts.physics_episodes, 2, &runner)?;
            Ok(c.markdown(&format!("parcel-lift physics-check --envelope {envelope} --count {} --seed 1 --jobs 2", opts.physics_episodes)))
        })
        .collect::<Result<_>>()?;
    let _ = std::fs::remove_dir_all(&tmp);
    // Last: it loads the GL libraries into this process.
    let (first_frame, per_frame) = crate::video::time_frames(sc, &recorded[0], 640, 480, 60)?;

    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Closed loop, both physics profiles: the benchmark episode ({} control steps of 1/240 s, {sim_time:.2} s simulated), {} repeats, all eight loops interleaved\n",
        steps[0], opts.repeats
    );
    let _ = writeln!(md, "`accurate` steps the physics at 1/960 s (4 substeps per control step), `fast` at 1/480 s (2). Each profile replays its own episode's recorded torques in the first two rows. Median (range) over the repeats; ratios of the fastest repeats (the least disturbed by the rest of the machine), in parentheses the median of the repeat-by-repeat ratios.\n");
    let _ = writeln!(md, "| loop | accurate: µs per control step | fast: µs per control step | fast / accurate | accurate: / bare mj_step | fast: / bare mj_step |");
    let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- |");
    let names = ["bare `mj_step` (recorded torques, no plant)", "plant step (sense, apply, step; recorded torques)", "native closed loop", "FMU closed loop (fmi crate)"];
    for (lp, name) in names.iter().enumerate() {
        let [a, f] = &times[lp];
        let (ta, tf) = (&times[0][0], &times[0][1]);
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {} |",
            per_step(a, steps[0]),
            per_step(f, steps[1]),
            ratio(f, steps[1], a, steps[0]),
            ratio(a, steps[0], ta, steps[0]),
            ratio(f, steps[1], tf, steps[1])
        );
    }
    let rtf = |xs: &[f64], n: f64| sim_time / (fastest(xs) / n * steps[0]);
    let _ = writeln!(md, "\n| ratio | measured | target |");
    let _ = writeln!(md, "| --- | --- | --- |");
    let _ = writeln!(md, "| FMU closed loop / plant step, accurate | {} | ≤ 1.10 |", ratio(&times[3][0], steps[0], &times[1][0], steps[0]));
    let _ = writeln!(md, "| FMU / native closed loop, accurate | {} | ≤ 1.02 |", ratio(&times[3][0], steps[0], &times[2][0], steps[0]));
    let _ = writeln!(md, "| real-time factor of the FMU closed loop (fastest repeat), accurate / fast | {:.1} / {:.1} | ≥ 60 |", rtf(&times[3][0], steps[0]), rtf(&times[3][1], steps[1]));

    let _ = writeln!(md, "\n## The controller's time per step, by stage (both arms; medians)\n");
    let _ = writeln!(md, "The stages over the carry of the accurate episode ({} steps, where every stage runs), each timed alone on the previous stage's results; the remainder is the carry's whole step less them. Then whole-episode replays, native and through the FMU.\n", carry.len());
    let _ = writeln!(md, "| stage (controller_fmu/src/control/) | µs per step | share |");
    let _ = writeln!(md, "| --- | --- | --- |");
    for (name, t) in [
        ("arm evaluation: the model (`model/`: FK, J_s, J_b, M, g by CRBA; c by RNEA)", model),
        ("arm evaluation: payload regressor, M̂ and ĝ (`arm_eval.rs`, `estimator::payload_regressor`)", eval),
        ("torques: the hybrid law on the locked-A3 chain (`chain.rs`, `hybrid.rs`: Cholesky of M̂, Λ, P, log, adjoints)", law),
        ("σ_min of both task Jacobians, amortized: computed every 24th step (diagnostic)", sigma_amortized),
        ("estimator (carry replay: adaptive − non-adaptive; ≤ 0 is below the noise)", estimator),
        ("supervisor, reference, grip, squeeze, checks, outputs (the remainder)", rest),
    ] {
        let _ = writeln!(md, "| {name} | {t:.2} | {:.0} % |", 100.0 * t / carry_step);
    }
    let _ = writeln!(md, "| **controller step in the carry, native** | **{carry_step:.2}** | |");
    let _ = writeln!(md, "| **controller step, native, whole episode** (target ≤ 3 µs) | **{ctrl:.2}** | |");
    let _ = writeln!(md, "| **controller step, through the FMU, whole episode** | **{fmu_step:.2}** | |");
    let _ = writeln!(md, "| FMI overhead per step (FMU − native; target ≤ 0.5 µs; ≤ 0 is below the noise) | {:.2} | |", fmu_step - ctrl);
    let _ = writeln!(md, "| one σ_min of both arms, when it is computed | {sigma:.2} | |");

    let _ = writeln!(md, "\n## Campaign throughput: `thesis` envelope (limits enforced), {n} episodes, seed 1\n");
    let _ = writeln!(md, "`parcel-lift campaign --envelope thesis --count {n} --seed 1 --jobs J --physics P`, {THROUGHPUT_REPEATS} runs of each, interleaved (profiles and job counts in turn); Ray: `python/ray_campaign.py … --address local --cpus 2 --chunk {}`, once (its time excludes starting Ray). Episodes per second from each run's summary.json: the median, the range in parentheses.\n", (n / 8).max(1));
    let _ = writeln!(md, "| profile | 1 job | 2 jobs | scaling (target ≥ 1.8×) | Ray, 2 CPUs | Ray / 2 jobs (target ≥ 90 %) |");
    let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- |");
    for (k, physics) in profiles.iter().enumerate() {
        let [e1, e2] = eps_runs[k].map(|runs| stats(runs.to_vec()));
        let er = ray_eps[k];
        let _ = writeln!(md, "| {} | {e1} | {e2} | {:.2}× | {er:.2} | {:.0} % |", physics.name(), e2.median / e1.median, 100.0 * er / e2.median);
    }
    if !ray_note.is_empty() {
        let _ = writeln!(md, "\nRay: {ray_note}.");
    }
    let _ = writeln!(md, "\nTarget (issue 16): ≥ 40 episodes/s on 2 jobs with `fast`.");
    let _ = writeln!(md, "\nWhere an episode's time goes: the same {n} episodes one after another in the bench's process (one job), ms per episode; the physics is the plant's steps and sensing (MuJoCo), the rest the master's sensor model, record and summary.\n");
    let _ = writeln!(md, "| profile | plan (`Controller::new`) | scene (MJCF, compile) | physics | controller steps | rest | whole episode | s simulated | 2 jobs at the physics alone (episodes/s) |");
    let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for (physics, p) in profiles.iter().zip(&parts) {
        let ms = |x: f64| format!("{:.2} ({:.0} %)", 1e3 * x, 100.0 * x / p.total());
        let _ = writeln!(md, "| {} | {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.1} |", physics.name(), ms(p.plan), ms(p.scene), ms(p.physics), ms(p.controller), ms(p.rest), 1e3 * p.total(), p.sim_time, 2.0 / p.physics);
    }

    let _ = writeln!(md, "\n## The fast profile against the accurate one\n");
    let _ = writeln!(md, "First the `thesis` envelope, as issue 16 asks: its limits enforced, each episode judged by its cell's criterion (a `turned` parcel fails). Then `thesis-limits-report` (velocity limits reported, not enforced, so that no velocity stop ends an episode early on one profile only; judged as the thesis judged its runs, where a turned parcel that lands counts as a success): its position difference counts the parcels that `thesis` fails as well.\n");
    let _ = writeln!(md, "### `thesis`\n");
    md += &physics_md[0];
    let _ = writeln!(md, "\n### `thesis-limits-report`\n");
    md += &physics_md[1];
    md += PHYSICS_NOTES;

    let _ = writeln!(md, "\n## Memory\n");
    let _ = writeln!(md, "| what | measured | target |");
    let _ = writeln!(md, "| --- | --- | --- |");
    let _ = writeln!(md, "| heap of one FMU instance after instantiation and initialization | {fmu_heap_kib:.0} KiB | ≤ 1024 KiB |");
    let _ = writeln!(md, "| peak resident size of `parcel-lift run` (FMU) | {run_rss:.1} MiB | ≤ 150 MiB |");
    let _ = writeln!(md, "| peak resident size of a 10-cell grid (2 threads) | {grid10:.1} MiB | flat in the number of cells |");
    let _ = writeln!(md, "| peak resident size of a 100-cell grid (2 threads) | {grid100:.1} MiB | flat in the number of cells |");
    for (k, physics) in profiles.iter().enumerate() {
        let _ = writeln!(md, "| peak resident size of a 2-job campaign, {}: {} / {n} episodes | {:.1} / {:.1} MiB | flat in N |", physics.name(), (n / 4).max(1), rss[k][0], rss[k][1]);
    }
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

/// What the measurements behind the profiles showed, for the report (measured once; the
/// tables above are regenerated).
/// Runs of each campaign throughput measurement (`bench --report`).
const THROUGHPUT_REPEATS: usize = 3;

pub const PHYSICS_NOTES: &str = r#"
How `fast` was chosen (the benchmark episode, then `physics-check` on 60 episodes; instruction
counts from callgrind, which do not depend on the machine's load): at 1/480 s the episode's
physics costs 0.50 of 1/960 s, at 1/240 s 0.26, but 1/240 s moved final positions by up to
9 mm on 60 episodes (2 beyond 2 mm); condim 4 instead of 6 on the fingertips changed nothing
(the rolling friction is 0); 20 solver iterations and tolerance 1e-6 changed neither results
nor cost (the Newton solver converges in a few iterations); 10 line-search iterations let the
benchmark parcel slip out; `noslip_iterations = 4` held the parcels better than `accurate` does
and so moved final positions by up to 36 mm (28 of 60 beyond the bounds): not the same physics.
Hence `fast` = 1/480 s and condim 4. Then, per `thesis` episode 3 (seed 1; callgrind, the
campaign's whole episode with its plan, 871 M instructions): one whole 1/240 s step while the
arms move free (the approach from the start, the retreat; half an episode's steps, where a
substep costs little: nothing but the parcel's rest on the floor to solve) 737 M; `Euler`
instead of `implicitfast` (no damping in the scene, so the same integration without the
second factorisation of M) 687 M; no collisions on links 0–3, which no parcel of 2000
`warehouse` episodes ever touched (links 5–7 did) 661 M; the final position moved by under a
micrometre. A sparse Jacobian (795 M) and the CG solver (836 M) cost more. Later (episodes 3..8
of `thesis`, one process, with their plans): the whole step extended from the arms' free motion
to any step where the parcel rests on the floor, touched by nothing but the fingertips (the
squeeze before lift-off, the release once the parcel stands) 3 204 → 2 978 M, and the passive
forces switched off (`<flag spring damper>`: the scene has no springs or dampers; rows
bit-identical) 2 934 M. On `physics-check` over 1 000 episodes the resting step left the
agreement as it was: one disagreement, 810. Then, for both profiles and bit-identical rows: the
planner's inverse kinematics stops after 60 iterations instead of 200 (every converged solve of
800 campaign plans took at most 19; the failing ones, about 55 a plan, ran all 200) 2 796 M, and
the torques written to `qfrc_applied` with MuJoCo's actuation disabled (gear-1 joint motors)
2 733 M.

No disagreement is left at seed 1 (1000 episodes of each envelope, 2026-12-25). A tail of about
ten parcels used to end 1.6–2.1 mm further along the carry on `fast` (653, 676 and 686 beyond
2 mm): level parcels were carried onto the floor and landed where their sag met the carry's last
slope, and the fast parcel's sag had crossed the set-down's 2 mm tolerance where the accurate
one's had not; with every parcel set down vertically (`schedule.set_down_level`,
docs/campaign.md) they end 0.01–0.03 mm apart. 810 was the last, 3.19 mm apart: its parcel yawed
between the fingertips in an oscillation that grew through the carry's descent (the two pushes
along the fixed grasp axis made a couple once the line between the fingertips turned), and the
release found the two profiles at different phases of it; with the fingertips pushing along the
line between them (`force_closure.push_between_tips`, docs/campaign.md) its yaw stays within
±0.3° and the profiles place it 0.19 mm apart. 952's 5.4 % mass difference (its wrist went
unstable in the regrasp) is gone with the levelling bounded by the joints' speed.

The plant's `mj_step1`/`mj_step2` split (no `mj_forward` per step) leaves the trajectory for a
given torque sequence bit-identical to plain `mj_step` (tested); what changes is the sensed
fingertip force, now the last substep's solve instead of a solve at the new state. Its effect on
docs/results.md: no verdict changed; final errors moved by ≤ 0.9 mm in table 4.3 and ≤ 3.4 mm in
table 4.4 (off-axis centres of mass, where the parcel slips); the benchmark episode's carry MSE
7.87e-5 → 8.01e-5 m², m̂ 4.929 → 4.915 kg.
"#;

/// What the profile shows, for the report: instruction counts (callgrind, which does not depend
/// on the machine's load) of `examples/profile_controller_step.rs`, measured at the commit named
/// in the text (the tables above are regenerated; this text is not).
pub const PROFILE_NOTES: &str = r#"## Where the controller's time goes (callgrind)

Instruction counts do not depend on the machine's load; wall times on a shared 2-core machine
do. `valgrind --tool=callgrind --toggle-collect='controller_fmu::control::controller::Controller::step'
target/release/examples/profile_controller_step` runs the benchmark episode (locked A3, full
dynamics, adaptive), then replays its carry 20 times, and prints how many `Controller::step`
calls it made: callgrind's `Collected` over that count is the instructions per control step for
both arms. At commit 3180dad: 18 023 calls (2 106 in the episode, 1 057 before the carry, 14 860
in the replays of its 743-step carry), 584.5 M instructions, ≈ 32 400 per step. At a3aa976
(`Arm::momentum` inlined, `Arm::coriolis_forces` out of line, no push capacities outside the
squeeze, all bit-identical): 572.3 M, ≈ 31 750 per step (the episode's steps ≈ 29 800, the
carry's ≈ 32 000).

Earlier versions of this text said ≈ 25 400 a step, from `--toggle-collect='*Controller*step*'`
over "10 637 calls". That pattern also matches `Controller::step::{{closure}}`, the arms'
model evaluation (Coriolis forces, `ArmEval::new`, the payload regressor), and callgrind toggles
collection off on entering it, so those figures left out ≈ 6 000 instructions a step (and
added the closures of the episode's own steps, which the pattern's match of `NativeBackend`'s
`step` turned on). The history below was measured that way, on the branch
`controller-speed`, before the carry's 1.1 s probe: its steps compare with each other, not with
the figure above.

| change (history, branch `controller-speed`, old pattern) | instructions per step |
| --- | --- |
| start | 32 482 |
| hybrid law on the hand-written Cholesky (`model::Cholesky`) instead of nalgebra's order (`FixedCholesky`), Λ⁻¹ = YᵀY by its lower triangle | 32 012 |
| RNEA for c without the θ̈, gravity and tip-wrench terms; no zero multiple of the payload's inertia in M̂ | 31 421 |
| `Arm::state` without `array::from_fn` for R I Rᵀ, Rodrigues' product column by column | 31 317 |
| per-arm values in one `let` each, `tr_mul` instead of transposed copies, Ad_T V and T_a⁻¹T_b without 6×6 and 4×4 matrices | 30 479 |
| the models written into storage the controller keeps (`Arm::state_into`): no 2.6 kB `ModelState` copied out | 28 451 |
| diagonal body inertias as R D Rᵀ, the parallel-axis term by its upper triangle, the fingertip velocity computed once | 26 388 |
| `0..j + 1` instead of `0..=j` in the CRBA, T_world_tip as rotation and translation | 25 428 |

| part of `Controller::step` (all 18 023 calls at 3180dad, 584.5 M) | share of its instructions |
| --- | --- |
| robot model: `Arm::state_into` (FK, J_s, J_b, CRBA M, g) | 39.3 % (FK alone 18.8 %, of it `sin_cos` 3.8 %) |
| model evaluation (`Controller::step::{{closure}}`): Coriolis forces by RNEA, `ArmEval::new` (M̂, ĝ), payload regressor | 18.5 % (RNEA 14.4 %) |
| `task_space_torques`: hybrid law (Y = L⁻¹J_bᵀ, Λ⁻¹ = YᵀY and its Cholesky, P, log, adjoints) | 14.4 % |
| the rest of `task_space_torques`: the locked-A3 selection, M̂'s Cholesky, A3's coupling torque, the scatter back | 4.8 % |
| σ_min, at 1/24 of the steps | 2.1 % |
| estimator | 4.7 % |
| arm targets (`arm_target`) | 3.0 % |
| push capacity (`ArmEval::push_capacity`) | 1.6 % |
| the timing at phase changes (`Plan::joint_move`, `Plan::retreat_min_duration`, their IK) | 1.0 % |
| supervisor, reference, grip, squeeze, outputs, copies (memcpy 1.1 %) | the rest |

The outputs are no longer nalgebra's bit for bit: the factorisations and products sum in
another order, so torques differ in the last bits, and over a campaign the episodes' trajectories
drift apart at that scale (the model's tests against the naive reference model in
`model/reference.rs` hold to the same tolerances). If time went with instructions, the 3 µs
target would need ≈ 25 500 a step at the 3.81 µs of the bench report of 4b9d685, a fifth less. Per arm and
step at 3180dad: the FK ≈ 3 000 instructions (its 7 `sin_cos` ≈ 610), the CRBA and g ≈ 3 300,
the RNEA for c ≈ 2 300 (2 150 at a3aa976), the hybrid law ≈ 2 500 with its `log_se3` and
Cholesky of Λ⁻¹ (scalar; no SIMD on the baseline x86-64 target).
MuJoCo's `mj_step` is ≈ 132 000 instructions per substep of the benchmark episode (mj_step1
≈ 79 000: kinematics, collision, constraint assembly; mj_step2 ≈ 54 000: the elliptic-cone
Newton solve, implicit integration).
"#;
