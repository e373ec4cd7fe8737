//! `parcel-lift`: run pick-and-place episodes of two iiwa 14 arms lifting a parcel by friction.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use controller_fmu::control::force_closure::Eq34Form;
use controller_fmu::control::{ChainMode, Controller, Params};
use parcel_lift::fmu_backend::{ControllerKind, controller_backend, locate_fmu};
use parcel_lift::criterion::{Criterion, Verdict};
use parcel_lift::limits::LimitMode;
use parcel_lift::master::{Scenario, run_episode};
use parcel_lift::scenario_file::ScenarioFile;
use parcel_lift::sensors::{SensorNoise, SensorSpec};
use parcel_lift::plants::{PlantKind, new_plant};
use parcel_lift::record::write_episode;

#[derive(Parser)]
#[command(name = "parcel-lift", version, about = "Two KUKA iiwa 14 arms pick and place parcels by friction (co-simulation on MuJoCo)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run one pick-and-place episode and write its time series, summary and plot.
    Run(RunArgs),
    /// Run a chapter 4 experiment of the thesis and write its numbers beside the thesis's.
    Experiment(ExperimentArgs),
    /// Write the generated MuJoCo scene (MJCF) of a scenario.
    Scene {
        /// Scenario file (TOML); defaults otherwise.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Output file.
        #[arg(long, default_value = "scene.xml")]
        out: PathBuf,
        /// Also write, as JSON, the FMU parameters, step and step count of the scenario (for a
        /// co-simulation master such as examples/python/cosim_mujoco.py).
        #[arg(long)]
        cosim_json: Option<PathBuf>,
    },
    /// Print the robot model at one configuration: FK, body Jacobian, M, g, c, Λ.
    Inspect(parcel_lift::inspect::InspectArgs),
    /// Time the bare plant, the native and the FMU closed loop (interleaved), split the
    /// controller's time by component, and measure memory.
    Bench(BenchArgs),
    /// Monte-Carlo campaign: N episodes drawn from a parcel envelope, in parallel, resumable;
    /// the failure rate with its interval, the rows as Parquet and CSV, a report.
    Campaign(parcel_lift::campaign_cli::CampaignArgs),
    /// Both built-in envelopes' campaigns and docs/campaign.md from them.
    CampaignReport(parcel_lift::campaign_cli::CampaignReportArgs),
    /// The `fast` physics profile against `accurate` on the same campaign draws: agreement on
    /// success, final positions and mass estimates, and every disagreement (Markdown).
    PhysicsCheck(PhysicsCheckArgs),
}

#[derive(clap::Args)]
struct PhysicsCheckArgs {
    /// Envelope (as `campaign --envelope`). The default reports the limits instead of
    /// enforcing them, so that no velocity stop ends an episode early on one profile only, and
    /// judges as the thesis did (a turned parcel that lands succeeds); docs/performance.md
    /// runs `thesis` as well.
    #[arg(long, default_value = "envelopes/thesis-limits-report.toml")]
    envelope: String,
    #[arg(long, default_value_t = 1000)]
    count: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print the headline numbers as JSON instead of the Markdown.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Repeats of each timed loop (medians and ranges are reported).
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u64).range(1..=1000), allow_hyphen_values = true)]
    repeats: u64,
    /// The FMU (written by `cargo xtask fmu`); default: $PARCEL_LIFT_FMU, else
    /// target/fmu/… in the working directory, else beside the binary.
    #[arg(long)]
    fmu: Option<PathBuf>,
    /// Also write the report, with the machine it ran on, to this Markdown file.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Episodes of each throughput campaign (`thesis`: 1 job, 2 jobs and Ray, both profiles).
    #[arg(long, default_value_t = 200)]
    campaign_episodes: u64,
    /// Episodes of the fast-against-accurate comparison (`physics-check`; 0 skips it).
    #[arg(long, default_value_t = 1000)]
    physics_episodes: u64,
    /// The Python with Ray for `python/ray_campaign.py` (skipped if it does not exist).
    #[arg(long, default_value = ".venv/bin/python")]
    python: PathBuf,
    /// Internal: run a grid of this many cells (for the peak-memory measurement) and exit.
    #[arg(long, hide = true)]
    memory_grid: Option<usize>,
    /// Output folder of `--memory-grid`.
    #[arg(long, hide = true, default_value = "out/bench")]
    out: PathBuf,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum ExperimentName {
    /// Table 4.3: mass × size grid.
    #[value(name = "table-4.3")]
    Table43,
    /// Table 4.3 extended upward in mass: the first failing mass per size.
    #[value(name = "table-4.3-extended")]
    Table43Extended,
    /// Table 4.4: displaced centre of mass.
    #[value(name = "table-4.4")]
    Table44,
    /// Table 4.5: start x off the centre plane.
    #[value(name = "table-4.5")]
    Table45,
    /// Table 4.6: failed cells again with a 4 s trajectory.
    #[value(name = "table-4.6")]
    Table46,
    /// Tables 4.7–4.10: joint velocity and torque maxima against the datasheet.
    JointLimits,
    /// Table 4.3 with limits enforced at world μ 0.6/0.8/1.0 against a belief of 0.8; the default
    /// parcel timed fixed and fastest, and through the nominal sensors.
    LimitsAndBeliefs,
    /// All the tables above.
    Tables,
    /// Fig. 4.2: tracking, 5 kg, non-adaptive.
    #[value(name = "fig-4.2")]
    Fig42,
    /// Fig. 4.3: tracking a sine in x.
    #[value(name = "fig-4.3")]
    Fig43,
    /// Figs. 4.4–4.5: force tracking with K_fi = 1 and 20.
    #[value(name = "fig-4.4-4.5")]
    Fig4445,
    /// Figs. 4.6–4.7: feedforward and feedback torques per joint, 1 kg and 5 kg.
    #[value(name = "fig-4.6-4.7")]
    Fig4647,
    /// Table 4.1 and fig. 4.8: per-joint mass estimates, 4 kg.
    #[value(name = "table-4.1")]
    Table41,
    /// Fig. 4.9: the mass estimate over time, 4 s and 2 s trajectories.
    #[value(name = "fig-4.9")]
    Fig49,
    /// Table 4.2 and figs. 4.10–4.11: adaptive against non-adaptive.
    #[value(name = "table-4.2")]
    Table42,
    /// Counterfactual runs behind the analysis: one change from the defaults at a time.
    Ablations,
    /// All figures.
    Figures,
    /// Cross-simulator validation: table 4.3, fig. 4.2's case and table 4.4 on MuJoCo and rapier.
    #[value(name = "cross-sim")]
    CrossSim,
    /// Every table and figure.
    All,
}

impl ExperimentName {
    /// The experiment's name (for a single one; the groups have none).
    fn name(self) -> &'static str {
        match self {
            ExperimentName::Table43 => "table-4.3",
            ExperimentName::Table43Extended => "table-4.3-extended",
            ExperimentName::Table44 => "table-4.4",
            ExperimentName::Table45 => "table-4.5",
            ExperimentName::Table46 => "table-4.6",
            ExperimentName::JointLimits => "joint-limits",
            ExperimentName::LimitsAndBeliefs => "limits-and-beliefs",
            ExperimentName::Fig42 => "fig-4.2",
            ExperimentName::Fig43 => "fig-4.3",
            ExperimentName::Fig4445 => "fig-4.4-4.5",
            ExperimentName::Fig4647 => "fig-4.6-4.7",
            ExperimentName::Table41 => "table-4.1",
            ExperimentName::Fig49 => "fig-4.9",
            ExperimentName::Table42 => "table-4.2",
            ExperimentName::Ablations => "ablations",
            ExperimentName::CrossSim => "cross-sim",
            ExperimentName::Tables | ExperimentName::Figures | ExperimentName::All => "",
        }
    }
}

#[derive(clap::Args)]
struct ExperimentArgs {
    /// Which experiment.
    #[arg(value_enum)]
    name: ExperimentName,
    /// Output folder; each experiment writes into a subfolder named after it.
    #[arg(long, default_value = "out/experiments")]
    out: PathBuf,
    /// Parallel episodes (default: the number of cores).
    #[arg(long, allow_hyphen_values = true)]
    jobs: Option<usize>,
    /// Skip the cells an earlier, interrupted run already finished.
    #[arg(long)]
    resume: bool,
    /// Also write a Markdown report here (figures copied into `figures/` beside it).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Which controller the episodes step against: its FMU (the product) or the same library
    /// linked in-process (identical results, no FMU needed).
    #[arg(long, value_enum, default_value = "fmu")]
    controller: ControllerKind,
    /// The FMU for `--controller fmu` (written by `cargo xtask fmu`); default: $PARCEL_LIFT_FMU,
    /// else target/fmu/… in the working directory, else beside the binary.
    #[arg(long)]
    fmu: Option<PathBuf>,
    /// Datasheet velocity limits: `report` (the thesis's runs, which break them) or `enforce`
    /// (a safety stop ends the episode, failure `velocity_limit`).
    #[arg(long, value_enum, default_value = "report")]
    limits: LimitMode,
    /// Timing of the phases inside the limits: `fixed` (the thesis's durations, stretched where
    /// the limits need it) or `fastest` (time-optimal along the planned paths).
    #[arg(long, value_enum, default_value = "fixed")]
    timing: TimingArg,
}

#[derive(Clone, Copy, ValueEnum)]
enum TimingArg {
    Fixed,
    Fastest,
}

impl From<TimingArg> for controller_fmu::control::TimingMode {
    fn from(t: TimingArg) -> Self {
        match t {
            TimingArg::Fixed => Self::Fixed,
            TimingArg::Fastest => Self::Fastest,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum OnOff {
    On,
    Off,
}

#[derive(Clone, Copy, ValueEnum)]
enum Eq34 {
    Physics,
    Thesis,
}

#[derive(Clone, Copy, ValueEnum)]
enum Chain {
    LockedA3,
    Full7,
}

#[derive(Clone, Copy, ValueEnum)]
enum Preset {
    /// This project's defaults.
    Default,
    /// The thesis's controller as printed (gains of §4.2.1, eq. 3.4 ×μ, no Coriolis).
    Thesis,
}

#[derive(clap::Args)]
struct RunArgs {
    /// Scenario file (TOML: [scene], [controller], place_xy, settle_time); flags override it.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Controller parameter preset (applied before the flags below).
    #[arg(long, value_enum)]
    preset: Option<Preset>,
    /// Parcel mass (kg).
    #[arg(long, allow_hyphen_values = true)]
    mass: Option<f64>,
    /// Parcel size (m): one value for a cube, or x,y,z.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    size: Option<Vec<f64>>,
    /// Parcel centre-of-mass offset from its centre (m): x,y,z.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    com: Option<Vec<f64>>,
    /// Parcel start x (m); it is picked at (x, -0.4).
    #[arg(long, allow_hyphen_values = true)]
    start_x: Option<f64>,
    /// Duration of the pick-to-place trajectory (s).
    #[arg(long, allow_hyphen_values = true)]
    duration: Option<f64>,
    /// The world's friction coefficient between fingertip and parcel (`scene.mu`).
    #[arg(long, allow_hyphen_values = true)]
    mu: Option<f64>,
    /// The world's torsional friction between fingertip and parcel, m (`scene.torsional_friction`).
    #[arg(long, allow_hyphen_values = true)]
    mu_torsion: Option<f64>,
    /// The friction coefficient the controller believes (`controller.force_closure.mu`;
    /// default 0.8, the working set's nominal value, whatever the world's is).
    #[arg(long, allow_hyphen_values = true)]
    controller_mu: Option<f64>,
    /// The torsional friction the controller believes, m (`controller.force_closure.mu_torsion`;
    /// default 0.02, the nominal soft pad's).
    #[arg(long, allow_hyphen_values = true)]
    controller_mu_torsion: Option<f64>,
    /// The parcel size the controller believes (m): one value or x,y,z (`parcel_size_belief`;
    /// default: perception measures the truth).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    controller_size: Option<Vec<f64>>,
    /// Datasheet velocity limits: `enforce` (a safety stop ends the episode, failure
    /// `velocity_limit`) or `report` (only the maxima); default the scenario's `limits`, enforce.
    #[arg(long, value_enum)]
    limits: Option<LimitMode>,
    /// What success means: `cell` (within 10 mm in x and y, resting, tilt and yaw within 5°,
    /// inside the datasheet velocities) or `thesis` (within 50 mm); default the scenario's
    /// `criterion`, cell. The summary has both verdicts.
    #[arg(long, value_enum)]
    criterion: Option<Criterion>,
    /// Timing of the phases inside the limits (`trajectory.timing`): `fixed` (the durations asked
    /// for, stretched as little as the limits need; default) or `fastest` (time-optimal).
    #[arg(long, value_enum)]
    timing: Option<TimingArg>,
    /// Sensors between the plant and the controller: `off` (the truth) or `nominal` (2 mm, 1°,
    /// 30 Hz, 2 steps of latency, 1 N); default the scenario's `[sensors]`, off. Also tunes the
    /// controller's pose observer for that sensor, unless `--perception` says otherwise.
    #[arg(long, value_enum)]
    sensor_noise: Option<SensorNoise>,
    /// The sensor the controller's pose observer is tuned for (`[controller.perception]`):
    /// `off` (ideal: the input as it is) or `nominal` (a 0.06 s low-pass, 2 steps of latency
    /// compensated while held); default the one `--sensor-noise` names.
    #[arg(long, value_enum)]
    perception: Option<SensorNoise>,
    /// Seed of the sensor noise (`sensors.seed`).
    #[arg(long, allow_hyphen_values = true)]
    seed: Option<u64>,
    /// Adaptive mass estimation in the model (eqs. 3.40–3.41).
    #[arg(long, value_enum)]
    adaptive: Option<OnOff>,
    /// Form of eq. 3.4: the physics (÷μ) or as printed in the thesis (×μ).
    #[arg(long, value_enum)]
    eq34: Option<Eq34>,
    /// Joints of the task-space controller: A3 locked (thesis) or all seven.
    #[arg(long, value_enum)]
    chain: Option<Chain>,
    /// Control (communication) rate (Hz); the thesis's is 240. The physics timestep (1/960 s)
    /// must divide the control step.
    #[arg(long, allow_hyphen_values = true)]
    control_rate: Option<f64>,
    /// Physics profile (`scene.physics`): `accurate` (the reference) or `fast` (2× the
    /// timestep and one whole step while the parcel rests, condim 4 on the fingertips, Euler; validated
    /// in docs/performance.md).
    #[arg(long, value_parser = parse_physics)]
    physics: Option<plant_api::Physics>,
    /// Output folder.
    #[arg(long, default_value = "out/run")]
    out: PathBuf,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Which controller steps against the plant: its FMU (the product) or the same library
    /// linked in-process.
    #[arg(long, value_enum, default_value = "fmu")]
    controller: ControllerKind,
    /// Which physics engine the episode runs on.
    #[arg(long, value_enum, default_value_t = PlantKind::Mujoco)]
    plant: PlantKind,
    /// The FMU for `--controller fmu` (written by `cargo xtask fmu`); default: $PARCEL_LIFT_FMU,
    /// else target/fmu/… in the working directory, else beside the binary.
    #[arg(long)]
    fmu: Option<PathBuf>,
    #[command(flatten)]
    video: parcel_lift::video::VideoArgs,
}

// Errors of the user's input: exit code 2.
use parcel_lift::error::InputError;

fn physics_check(args: PhysicsCheckArgs) -> Result<()> {
    use parcel_lift::campaign::Runner;
    use parcel_lift::fmu_backend::{ControllerKind, DEFAULT_FMU};
    let envelope = parcel_lift::envelope::Envelope::load(&args.envelope)?;
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        return Err(InputError("--jobs must be at least 1".into()).into());
    }
    let runner = Runner { controller: ControllerKind::Native, fmu: DEFAULT_FMU.into(), plant: parcel_lift::plants::PlantKind::Mujoco };
    let c = parcel_lift::physics_check::compare(&envelope, args.seed, args.count, jobs, &runner)?;
    if args.json {
        let a = c.agreement();
        let j = serde_json::json!({
            "count": args.count,
            "success_agreement": a.success_agreement,
            "successes": a.successes,
            "max_position_difference_m": a.max_position_difference_m,
            "max_mass_difference_rel": a.max_mass_difference_rel,
            "beyond_2mm": a.beyond_2mm,
            "beyond_1pct": a.beyond_1pct,
            "wall_s": c.wall_s,
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        let command = format!("parcel-lift physics-check --envelope {} --count {} --seed {} --jobs {jobs}", args.envelope, args.count, args.seed);
        print!("{}", c.markdown(&command));
    }
    Ok(())
}

fn parse_physics(s: &str) -> Result<plant_api::Physics, String> {
    s.parse()
}

fn main() -> ExitCode {
    // glibc raises its mmap threshold to the size of every large block freed, after which
    // MuJoCo's per-episode arenas and the episode records come from the heap and fragment it:
    // a 200-cell grid then peaks at 50 MiB instead of 18. A fixed threshold (which turns the
    // dynamic one off) returns them to the system when an episode ends.
    // SAFETY: mallopt only sets an allocator parameter; no allocation is in flight here.
    unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024) };
    // `parcel-lift run | head` ends quietly, as Unix tools do, instead of panicking in println!.
    // SAFETY: restores the default action of one signal before any thread is started.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(args),
        Command::Experiment(args) => experiment(args),
        Command::Scene { scenario, out, cosim_json } => write_scene(scenario, out, cosim_json),
        Command::Inspect(args) => parcel_lift::inspect::run(&args),
        Command::Bench(args) => bench(args),
        Command::Campaign(args) => parcel_lift::campaign_cli::run(args),
        Command::CampaignReport(args) => parcel_lift::campaign_cli::report(args),
        Command::PhysicsCheck(args) => physics_check(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("parcel-lift: error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() { ExitCode::from(2) } else { ExitCode::FAILURE }
        }
    }
}

fn bench(args: BenchArgs) -> Result<()> {
    use parcel_lift::bench::{BenchOptions, machine_description, run_bench, run_memory_grid};
    if let Some(cells) = args.memory_grid {
        return run_memory_grid(cells, &args.out);
    }
    let fmu = locate_fmu(args.fmu.as_deref())?;
    let exe = std::env::current_exe().context("the path of this program")?;
    let report = run_bench(&BenchOptions {
        repeats: args.repeats as usize,
        fmu,
        exe,
        campaign_episodes: args.campaign_episodes,
        physics_episodes: args.physics_episodes,
        python: Some(args.python),
    })?;
    print!("{report}");
    if let Some(path) = args.report {
        let doc = format!(
            "# Performance\n\nGenerated by `cargo xtask bench-report` (`parcel-lift bench --report {}`) on: {}.\n\n{report}\n{}",
            path.display(),
            machine_description(),
            parcel_lift::bench::PROFILE_NOTES
        );
        std::fs::write(&path, doc).with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn load_scenario(path: Option<&PathBuf>) -> Result<ScenarioFile> {
    let Some(path) = path else { return Ok(ScenarioFile::default()) };
    let text = std::fs::read_to_string(path).map_err(|e| InputError(format!("cannot read {}: {e}", path.display())))?;
    ScenarioFile::parse(&text).map_err(|e| InputError(format!("{}: {e}", path.display())).into())
}

fn cube_or_box(flag: &str, v: &[f64]) -> Result<[f64; 3]> {
    match v {
        [a] => Ok([*a; 3]),
        [x, y, z] => Ok([*x, *y, *z]),
        _ => bail!(InputError(format!("{flag} takes one value or three (x,y,z)"))),
    }
}

fn scenario_from(args: &RunArgs) -> Result<Scenario> {
    let mut file = load_scenario(args.scenario.as_ref())?;
    let sc = &mut file.scenario;
    if let Some(Preset::Thesis) = args.preset {
        sc.controller = Params::thesis();
    }
    let s = &mut sc.scene;
    if let Some(m) = args.mass {
        s.parcel_mass = m;
    }
    if let Some(v) = &args.size {
        s.parcel_size = cube_or_box("--size", v)?;
    }
    match args.com.as_deref() {
        None => {}
        Some([x, y, z]) => s.parcel_com_offset = [*x, *y, *z],
        Some(_) => bail!(InputError("--com takes three values (x,y,z)".into())),
    }
    if let Some(x) = args.start_x {
        s.parcel_start_xy[0] = x;
    }
    if let Some(mu) = args.mu {
        s.mu = mu;
    }
    if let Some(physics) = args.physics {
        s.physics = physics;
    }
    if let Some(mu) = args.mu_torsion {
        s.torsional_friction = mu;
    }
    if let Some(v) = &args.controller_size {
        sc.parcel_size_belief = Some(cube_or_box("--controller-size", v)?);
    }
    if let Some(mode) = args.limits {
        sc.limits = mode;
    }
    if let Some(c) = args.criterion {
        sc.criterion = c;
    }
    if let Some(noise) = args.sensor_noise {
        sc.sensors = SensorSpec::named(noise, sc.sensors.seed);
        sc.controller.perception = noise.perception();
    }
    if let Some(tuned) = args.perception {
        sc.controller.perception = tuned.perception();
    }
    if let Some(seed) = args.seed {
        sc.sensors.seed = seed;
    }
    let c = &mut sc.controller;
    if let Some(mu) = args.controller_mu {
        c.force_closure.mu = mu;
    }
    if let Some(mu) = args.controller_mu_torsion {
        c.force_closure.mu_torsion = mu;
    }
    if let Some(d) = args.duration {
        c.trajectory.duration = d;
    }
    if let Some(t) = args.timing {
        c.trajectory.timing = t.into();
    }
    if let Some(a) = args.adaptive {
        c.estimator.adaptive = matches!(a, OnOff::On);
    }
    if let Some(f) = args.eq34 {
        c.force_closure.eq34 = match f {
            Eq34::Physics => Eq34Form::Physics,
            Eq34::Thesis => Eq34Form::Thesis,
        };
    }
    if let Some(ch) = args.chain {
        c.chain = match ch {
            Chain::LockedA3 => ChainMode::LockedA3,
            Chain::Full7 => ChainMode::Full7,
        };
    }
    if let Some(rate) = args.control_rate {
        if !(rate.is_finite() && rate > 0.0) {
            bail!(InputError(format!("--control-rate must be positive, got {rate}")));
        }
        c.control_step = 1.0 / rate;
    }
    let sc = file.resolve().map_err(InputError)?;
    sc.scene.validate().map_err(|e| InputError(e.to_string()))?;
    sc.sensors.validate().map_err(InputError)?;
    sc.controller.validate().map_err(|e| InputError(e.to_string()))?;
    plant_api::substeps(sc.controller.control_step, sc.scene.effective_timestep()).map_err(|_| {
        InputError(format!(
            "the control step {} s is not a whole number of physics timesteps ({} s, physics {})",
            sc.controller.control_step,
            sc.scene.effective_timestep(),
            sc.scene.physics.name()
        ))
    })?;
    Ok(sc)
}

fn run(args: RunArgs) -> Result<()> {
    let scenario = scenario_from(&args)?;
    // The native controller's checks first: bad parameters are input errors (exit 2) either way.
    let controller = Controller::new(scenario.controller).map_err(|e| InputError(e.to_string()))?;
    let fmu = if args.controller == ControllerKind::Fmu { locate_fmu(args.fmu.as_deref())? } else { PathBuf::new() };
    let mut backend = controller_backend(&args.controller, &fmu, controller)?;
    let mut plant = new_plant(args.plant, &scenario.scene).map_err(|e| InputError(e.to_string()))?;
    let episode = run_episode(plant.as_mut(), backend.as_mut(), &scenario)?;
    write_episode(&args.out, &episode)?;
    let json = serde_json::to_string_pretty(&episode.summary)?;
    if args.json {
        println!("{json}");
    } else {
        let s = &episode.summary;
        println!(
            "{}: final error {:.4} m, carry MSE {:.2e} m², m̂ {:.3} kg (true {:.3}), max slip {:.4} m, {:.1}× real time",
            if s.success { "success" } else { "FAILED" },
            s.final_position_error_m,
            s.position_mse_m2,
            s.mass_estimate_kg,
            s.mass_true_kg,
            s.max_slip_m,
            s.real_time_factor
        );
        if let Some(f) = &s.failure {
            println!("failure ({} criterion): {f}: {}", s.criterion.name(), s.failure_detail.as_deref().unwrap_or(""));
        }
        let p = &s.placement;
        println!(
            "placed: x {:+.1} mm, y {:+.1} mm, z {:+.1} mm from the place; tilt {:.1}°, yaw {:+.1}°; cell criterion {}, thesis criterion {}",
            1e3 * p.error_m[0],
            1e3 * p.error_m[1],
            1e3 * p.error_m[2],
            p.tilt_deg,
            p.yaw_error_deg,
            verdict_word(&s.verdicts.cell),
            verdict_word(&s.verdicts.thesis)
        );
        if let Some(v) = &s.velocity_stop {
            println!(
                "safety stop: arm {} {} at {:.3} rad/s (limit {:.3}) at t = {:.3} s",
                v.arm, v.joint, v.velocity_rad_s, v.limit_rad_s, v.time_s
            );
        }
        println!("wrote {}/timeseries.csv, summary.json and tracking.png", args.out.display());
    }
    // Only when asked: no renderer, and no GL library loaded, otherwise.
    if args.video.wanted() {
        let r = parcel_lift::video::render_episode(&scenario, &episode, &args.video.options())?;
        let say = |line: String| if args.json { eprintln!("{line}") } else { println!("{line}") };
        if let Some((path, n)) = &r.video {
            say(format!("wrote {} ({n} frames at {} fps)", path.display(), args.video.fps));
        }
        if let Some(dir) = &args.video.frames {
            say(format!("wrote {} key frames into {}", r.key_frames.len(), dir.display()));
        }
        if let Some(path) = &r.strip {
            say(format!("wrote {}", path.display()));
        }
        say(format!("rendered {} frames, {:.1} ms each", r.frames_rendered, 1e3 * r.seconds_per_frame));
    }
    Ok(())
}

fn experiment(args: ExperimentArgs) -> Result<()> {
    use parcel_lift::report::{EXPERIMENTS, run_experiments, write_report};
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!(InputError("--jobs must be at least 1".into()));
    }
    let names: Vec<&str> = match args.name {
        ExperimentName::All => EXPERIMENTS.to_vec(),
        ExperimentName::Tables => EXPERIMENTS.iter().copied().filter(|n| n.starts_with("table-4.") && !["table-4.1", "table-4.2"].contains(n)).chain(["joint-limits", "limits-and-beliefs"]).collect(),
        ExperimentName::Figures => parcel_lift::figures::FIGURES.to_vec(),
        other => vec![other.name()],
    };
    let fmu = if args.controller == ControllerKind::Fmu { locate_fmu(args.fmu.as_deref())? } else { PathBuf::new() };
    parcel_lift::experiments::use_controller(args.controller, &fmu)?;
    parcel_lift::experiments::use_limits(args.limits)?;
    parcel_lift::experiments::use_timing(args.timing.into())?;
    let sections = run_experiments(&names, &args.out, jobs, args.resume)?;
    for s in &sections {
        println!("\n## {}\n\n{}", s.name, s.body);
    }
    if let Some(report) = &args.report {
        write_report(report, &sections)?;
        println!("wrote {}", report.display());
    }
    println!("wrote {}", args.out.display());
    Ok(())
}

fn write_scene(scenario: Option<PathBuf>, out: PathBuf, cosim_json: Option<PathBuf>) -> Result<()> {
    let sc = load_scenario(scenario.as_ref())?.resolve().map_err(InputError)?;
    mujoco_plant::write_scene_xml(&sc.scene, &out).map_err(|e| InputError(e.to_string()))?;
    println!("wrote {}", out.display());
    if let Some(path) = cosim_json {
        std::fs::write(&path, parcel_lift::fmu_backend::cosim_json(&sc))
            .map_err(|e| InputError(format!("cannot write {}: {e}", path.display())))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `✓` or `✗ failure`.
fn verdict_word(v: &Verdict) -> String {
    let names: Vec<&str> = v.failed.iter().map(|f| f.check.as_str()).collect();
    if v.success { "✓".into() } else { format!("✗ {}", names.join(", ")) }
}
