//! The controller FMU's compatibility files in the layout the FMI cross-check asks of an
//! exporting tool: for FMI 2.0 and FMI 3.0,
//! `fmus/{2.0,3.0}/cs/{linux64,x86_64-linux}/parcel-lift/<version>/parcel_lift_controller/`
//! holding `parcel_lift_controller_in.csv` (every input), `parcel_lift_controller_ref.csv`
//! (10 key outputs), `parcel_lift_controller_ref.opt` and `ReadMe.md`. `cargo xtask
//! cross-check` runs this and copies the FMUs beside them.
//!
//! The inputs are the plant measurements of the default episode (MuJoCo, the FMU's own start
//! values as the controller's parameters, 1/240 s), sampled at `k h`. The reference is what
//! the FMU computes from them as a cross-check importer runs it (start values only, a fixed
//! step `h`, inputs set at each communication point, outputs recorded after each step and once
//! after initialization): `Controller::step` replayed on those inputs at `t = k h`.
//!
//! ```sh
//! cargo run --release --example cross_check -- DIR
//! ```

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use controller_fmu::control::{Controller, Outputs, Params, Phase};
use controller_fmu::ports::{Access, Causality, PORTS, Port, PortData};
use mujoco_plant::MujocoPlant;
use parcel_lift::master::{NativeBackend, Scenario, run_episode};

const MODEL: &str = "parcel_lift_controller";
/// The cross-check's limit on one CSV file.
const CSV_LIMIT: usize = 1 << 20;
/// The key outputs of `_ref.csv` (ports and their elements): ten FMI 2.0 scalars; in FMI 3.0
/// six variables, the arrays whole.
const KEY_OUTPUTS: [(&str, &[usize]); 6] = [
    ("arm1.tau", &[1, 3, 5]),
    ("arm2.tau", &[1, 3, 5]),
    ("arm1.force_desired", &[0]),
    ("mass_estimate", &[0]),
    ("parcel.position_desired", &[1]),
    ("phase", &[0]),
];
const REL_TOL: f64 = 1e-6;

fn main() -> Result<()> {
    let Some(dir) = std::env::args().nth(1).map(PathBuf::from) else { bail!("usage: cross_check DIR") };
    // The FMU's start values are Params::default(); the scene is made to agree with them.
    let scenario = Scenario { controller: Params::default(), ..Scenario::default() };
    let mut plant = MujocoPlant::new(&scenario.scene).context("the default scene")?;
    let controller = Controller::new(scenario.controller).context("the default parameters")?;
    let episode = run_episode(&mut plant, &mut NativeBackend(controller), &scenario)?;
    let h = scenario.controller.control_step;
    // Up to the end of the release: the place, within the 1 MB a CSV may have.
    let last = episode.samples.iter().position(|s| s.outputs.phase == Phase::Retreat).context("the episode reaches the retreat")?;
    let inputs: Vec<_> = episode.samples[..=last].iter().enumerate().map(|(k, s)| rounded(s.inputs, k as f64 * h)).collect();
    let mut c = Controller::new(Params::default()).context("the default parameters")?;
    // Row 0: the outputs after initialization, before any step.
    let mut outputs = vec![PortData::default().outputs];
    let mut o = Outputs::default();
    for i in &inputs[..inputs.len() - 1] {
        c.step(i, h, &mut o);
        outputs.push(o);
    }
    // How the replay on `k h` compares with the closed loop on the plant's clock (for the
    // ReadMe): the first step whose phase differs, and the torques before it.
    let closed = &episode.samples[..inputs.len() - 1];
    let split = closed.iter().zip(&outputs[1..]).position(|(s, o)| s.outputs.phase != o.phase).unwrap_or(closed.len());
    let drift = closed[..split]
        .iter()
        .zip(&outputs[1..])
        .flat_map(|(s, o)| s.outputs.tau.iter().flatten().zip(o.tau.iter().flatten()).map(|(a, b)| (a - b).abs() / a.abs().max(1.0)).collect::<Vec<_>>())
        .fold(0.0f64, f64::max);
    let divergence = Divergence { split, total: closed.len(), drift };
    let stop = (inputs.len() - 1) as f64 * h;
    for (version, platform, arrays) in [("2.0", "linux64", false), ("3.0", "x86_64-linux", true)] {
        let out = dir.join(format!("fmus/{version}/cs/{platform}/parcel-lift/{}/{MODEL}", env!("CARGO_PKG_VERSION")));
        std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
        let in_csv = csv(&inputs_table(&inputs), arrays, Causality::Input);
        let ref_csv = csv(&outputs_table(&outputs, h), arrays, Causality::Output);
        for (name, text) in [("in", &in_csv), ("ref", &ref_csv)] {
            if text.len() > CSV_LIMIT {
                bail!("{MODEL}_{name}.csv would be {} bytes, over the cross-check's 1 MB", text.len());
            }
            write(&out.join(format!("{MODEL}_{name}.csv")), text)?;
        }
        write(&out.join(format!("{MODEL}_ref.opt")), &format!("StartTime, 0.0\nStopTime, {stop:?}\nStepSize, {h:?}\nRelTol, {REL_TOL:?}\n"))?;
        write(&out.join("ReadMe.md"), &readme(version, platform, inputs.len(), stop, h, &divergence))?;
        println!("{}", out.display());
    }
    Ok(())
}

/// Significant digits of the inputs in `_in.csv` (all 17 would not fit in 1 MB; 12 did until the
/// regrasp's probe lengthened the episode by 1.1 s).
const INPUT_DIGITS: usize = 11;

/// `inputs` at time `t`, each value rounded to [`INPUT_DIGITS`] significant digits: the reference
/// is computed from exactly what `_in.csv` holds.
fn rounded(inputs: controller_fmu::control::Inputs, t: f64) -> controller_fmu::control::Inputs {
    let mut d = PortData { inputs, ..PortData::default() };
    for p in PORTS.iter().filter(|p| p.causality == Causality::Input) {
        if let Access::Real { get, set: Some(set), .. } = p.access {
            for k in 0..p.shape.count() {
                let x = get(&d, k);
                let r: f64 = format!("{x:.*e}", INPUT_DIGITS - 1).parse().expect("a formatted f64 parses");
                set(&mut d, k, r);
            }
        }
    }
    d.inputs.time = t;
    d.inputs
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// One row per sample: time and, per port, its values.
struct Table {
    ports: Vec<(&'static Port, Vec<usize>)>,
    rows: Vec<(f64, PortData)>,
}

fn inputs_table(inputs: &[controller_fmu::control::Inputs]) -> Table {
    let ports = PORTS.iter().filter(|p| p.causality == Causality::Input).map(|p| (p, (0..p.shape.count()).collect())).collect();
    let rows = inputs.iter().map(|i| (i.time, PortData { inputs: *i, ..PortData::default() })).collect();
    Table { ports, rows }
}

fn outputs_table(outputs: &[Outputs], h: f64) -> Table {
    let ports = KEY_OUTPUTS
        .iter()
        .map(|(name, elements)| (PORTS.iter().find(|p| p.name == *name).expect("a key output is a port"), elements.to_vec()))
        .collect();
    let rows = outputs.iter().enumerate().map(|(k, o)| (k as f64 * h, PortData { outputs: *o, ..PortData::default() })).collect();
    Table { ports, rows }
}

fn value(port: &Port, d: &PortData, k: usize) -> String {
    match port.access {
        Access::Real { get, .. } => format!("{:?}", get(d, k)),
        Access::Integer { get, .. } => get(d, k).to_string(),
        Access::Boolean { get, .. } => u8::from(get(d, k)).to_string(),
    }
}

/// The cross-check's CSV: quoted names, `time` first. FMI 2.0 has one column per scalar
/// (`arm1.q[3]`); FMI 3.0 one per array, its values separated by spaces (as fmpy reads them).
/// A 3.0 key output keeps all its elements.
fn csv(table: &Table, arrays: bool, causality: Causality) -> String {
    let mut out = String::from("\"time\"");
    let columns: Vec<(&Port, Vec<usize>)> = table
        .ports
        .iter()
        .map(|(p, e)| (*p, if arrays && causality == Causality::Output { (0..p.shape.count()).collect() } else { e.clone() }))
        .collect();
    for (p, elements) in &columns {
        if arrays || p.shape.count() == 1 {
            let _ = write!(out, ",\"{}\"", p.name);
        } else {
            for k in elements {
                let _ = write!(out, ",\"{}[{}]\"", p.name, k + 1);
            }
        }
    }
    out.push('\n');
    for (t, d) in &table.rows {
        let _ = write!(out, "{t:?}");
        for (p, elements) in &columns {
            let values: Vec<String> = elements.iter().map(|&k| value(p, d, k)).collect();
            let _ = write!(out, ",{}", values.join(if arrays { " " } else { "," }));
        }
        out.push('\n');
    }
    out
}

/// Where the replay on `k h` parts from the closed loop: the first step whose phase differs (of
/// `total`), and the largest relative torque difference before it.
struct Divergence {
    split: usize,
    total: usize,
    drift: f64,
}

fn readme(version: &str, platform: &str, rows: usize, stop: f64, h: f64, d: &Divergence) -> String {
    let divergence = if d.split == d.total {
        format!("its phases are the closed loop's throughout, its torques within {:.1e} (relative, floor 1 N m)", d.drift)
    } else {
        format!(
            "its torques are within {:.1e} of the closed loop's (relative, floor 1 N m) until step {}, which starts the next \
             phase one step before the closed loop did: the phase boundary falls on a step, which t = k * StepSize reaches and \
             the plant's accumulated clock does not yet",
            d.drift, d.split
        )
    };
    format!(
        "# parcel_lift_controller (FMI {version} Co-Simulation, {platform})

The controller of two KUKA iiwa 14 arms that lift a parcel by friction (force closure, hybrid
force/position control, adaptive mass estimation), exported by parcel-lift {pkg}
(`cargo xtask fmu`). The FMU needs no licence and no files outside itself; it reads
`resources/iiwa14.urdf`.

## The experiment

- `{MODEL}_in.csv`: every input of the FMU ({inputs} scalars: both arms' joint positions and
  velocities, the fingertips' normal forces, the parcel's pose), {rows} samples at
  t = k * {h:?} s from 0 to {stop:?} s: the plant measurements of the default episode (MuJoCo
  3.17.0, 5 kg, 0.2 m cube, the FMU's start values as parameters) from the approach through
  the squeeze, the lift and carry, and the release, to {INPUT_DIGITS} significant digits (to stay
  within 1 MB). The FMU holds its outputs over a step and
  reads its inputs at the communication point, so the inputs need no interpolation when the
  importer steps at StepSize.
- `{MODEL}_ref.csv`: ten key outputs (arm 1's and 2's torques on joints A2, A4, A6, arm 1's
  desired push force, the mass estimate, the desired parcel y, the phase; in FMI 3.0 the torque
  and parcel arrays whole), recorded once after initialization (all zero) and after every step.
  Computed by the controller's own step function on these inputs at t = k * StepSize, the code
  the FMU runs: an importer that runs the FMU with its start values at this StepSize gets the
  same numbers to the last bit.
- `{MODEL}_ref.opt`: StartTime, StopTime, StepSize, RelTol.

The episode itself ran the controller on the full-precision measurements at the plant's clock
(accumulated 1/960 s physics steps). Replayed on the rounded inputs at t = k * StepSize,
{divergence}. The reference is the replay, because that is what an importer runs.

Regenerate with `cargo xtask cross-check`; `tests/python/test_cross_check.py` checks that
fmpy reproduces the reference from the inputs.
",
        pkg = env!("CARGO_PKG_VERSION"),
        inputs = PORTS.iter().filter(|p| p.causality == Causality::Input).map(|p| p.shape.count()).sum::<usize>(),
    )
}
