//! The thesis's chapter 4 experiments as commands: the robustness grids (tables 4.3–4.6) and
//! the joint-limit tables (4.7–4.10), each cell an episode on the MuJoCo plant, run in
//! parallel, written as it finishes (so `--resume` skips what an interrupted run finished), and
//! reported beside the thesis's printed numbers.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, Result, bail};
use controller_fmu::control::force_closure::Eq34Form;
use controller_fmu::control::{Controller, Phase, TimingMode};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plotters::style::RGBColor;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::criterion::{Criterion, Placement, Verdict, Verdicts};
use crate::fmu_backend::{ControllerKind, controller_backend};
use crate::journal::Journal;
use crate::limits::{LimitMode, VelocityStop};
use crate::master::{Episode, Scenario, run_episode, torque_limits, velocity_limits};
use crate::plants::{PlantKind, new_plant};
use crate::plot::{PALETTE, Panel, Series, write_png};

/// One parcel of a robustness table, as printed in the thesis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub mass: f64,
    pub size: f64,
    pub com: [f64; 3],
    pub start_x: f64,
    pub duration: f64,
    /// The thesis's result.
    pub thesis_success: bool,
}

const fn cell(mass: f64, size: f64, com: [f64; 3], start_x: f64, duration: f64, thesis_success: bool) -> Cell {
    Cell { mass, size, com, start_x, duration, thesis_success }
}

const C0: [f64; 3] = [0.0; 3];
const Q: f64 = 0.075; // a quarter of the 0.3 m parcel

/// Table 4.3: mass and size, centred CoM, start x = 0, 2 s.
pub const TABLE_4_3: [Cell; 18] = [
    cell(1.0, 0.2, C0, 0.0, 2.0, true),
    cell(3.0, 0.2, C0, 0.0, 2.0, true),
    cell(5.0, 0.2, C0, 0.0, 2.0, true),
    cell(6.0, 0.2, C0, 0.0, 2.0, true),
    cell(7.0, 0.2, C0, 0.0, 2.0, true),
    cell(8.0, 0.2, C0, 0.0, 2.0, false),
    cell(1.0, 0.3, C0, 0.0, 2.0, true),
    cell(3.0, 0.3, C0, 0.0, 2.0, true),
    cell(5.0, 0.3, C0, 0.0, 2.0, true),
    cell(6.0, 0.3, C0, 0.0, 2.0, true),
    cell(7.0, 0.3, C0, 0.0, 2.0, true),
    cell(8.0, 0.3, C0, 0.0, 2.0, true),
    cell(1.0, 0.4, C0, 0.0, 2.0, true),
    cell(3.0, 0.4, C0, 0.0, 2.0, true),
    cell(5.0, 0.4, C0, 0.0, 2.0, true),
    cell(6.0, 0.4, C0, 0.0, 2.0, true),
    cell(7.0, 0.4, C0, 0.0, 2.0, true),
    cell(8.0, 0.4, C0, 0.0, 2.0, true),
];

/// Table 4.4: CoM displaced by a quarter of the 0.3 m parcel, 5–7 kg.
pub const TABLE_4_4: [Cell; 18] = [
    cell(5.0, 0.3, [Q, 0.0, 0.0], 0.0, 2.0, false),
    cell(5.0, 0.3, [-Q, 0.0, 0.0], 0.0, 2.0, true),
    cell(5.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true),
    cell(5.0, 0.3, [0.0, -Q, 0.0], 0.0, 2.0, true),
    cell(5.0, 0.3, [0.0, 0.0, Q], 0.0, 2.0, true),
    cell(5.0, 0.3, [0.0, 0.0, -Q], 0.0, 2.0, true),
    cell(6.0, 0.3, [Q, 0.0, 0.0], 0.0, 2.0, true),
    cell(6.0, 0.3, [-Q, 0.0, 0.0], 0.0, 2.0, false),
    cell(6.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true),
    cell(6.0, 0.3, [0.0, -Q, 0.0], 0.0, 2.0, true),
    cell(6.0, 0.3, [0.0, 0.0, Q], 0.0, 2.0, true),
    cell(6.0, 0.3, [0.0, 0.0, -Q], 0.0, 2.0, true),
    cell(7.0, 0.3, [Q, 0.0, 0.0], 0.0, 2.0, false),
    cell(7.0, 0.3, [-Q, 0.0, 0.0], 0.0, 2.0, false),
    cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true),
    cell(7.0, 0.3, [0.0, -Q, 0.0], 0.0, 2.0, false),
    cell(7.0, 0.3, [0.0, 0.0, Q], 0.0, 2.0, false),
    cell(7.0, 0.3, [0.0, 0.0, -Q], 0.0, 2.0, true),
];

/// Table 4.5: start x off the centre plane.
pub const TABLE_4_5: [Cell; 8] = [
    cell(5.0, 0.2, C0, 0.1, 2.0, true),
    cell(5.0, 0.3, C0, 0.1, 2.0, true),
    cell(5.0, 0.2, C0, 0.2, 2.0, true),
    cell(5.0, 0.3, C0, 0.2, 2.0, true),
    cell(6.0, 0.2, C0, 0.1, 2.0, false),
    cell(6.0, 0.3, C0, 0.1, 2.0, true),
    cell(6.0, 0.2, C0, 0.2, 2.0, true),
    cell(6.0, 0.3, C0, 0.2, 2.0, true),
];

/// Table 4.6: some failures of the 2 s trajectory again with 4 s (printed twice as in the thesis).
pub const TABLE_4_6: [Cell; 3] = [
    cell(8.0, 0.2, C0, 0.0, 4.0, false),
    cell(7.0, 0.3, [Q, 0.0, 0.0], 0.0, 4.0, true),
    cell(7.0, 0.3, [Q, 0.0, 0.0], 0.0, 4.0, true),
];

/// Which controller variant a cell runs with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Variant {
    pub eq34: Eq34Form,
    pub adaptive: bool,
}

impl Variant {
    /// Both forms of eq. 3.4, adaptive on.
    pub const GRID: [Variant; 2] =
        [Variant { eq34: Eq34Form::Physics, adaptive: true }, Variant { eq34: Eq34Form::Thesis, adaptive: true }];

    fn name(&self) -> String {
        let eq = match self.eq34 {
            Eq34Form::Physics => "physics",
            Eq34Form::Thesis => "thesis",
        };
        format!("eq34={eq},adaptive={}", if self.adaptive { "on" } else { "off" })
    }
}

/// The result of one cell under one variant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    pub index: usize,
    pub variant: Variant,
    pub cell: Cell,
    /// The verdict of the scenario's criterion (the cell's).
    pub success: bool,
    /// `null` on success; a failure reason, or `unreachable: …` when the controller refused
    /// the task at construction.
    pub failure: Option<String>,
    /// Both criteria's verdicts (the tables show both).
    #[serde(default)]
    pub verdicts: Verdicts,
    /// Where and how the parcel ended.
    #[serde(default)]
    pub placement: Placement,
    #[serde(deserialize_with = "nan_from_null")]
    pub final_position_error_m: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub position_mse_m2: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub mass_estimate_kg: f64,
    #[serde(deserialize_with = "nan_from_null")]
    pub max_slip_m: f64,
    /// Largest turn of the parcel about the grasp axis (rad).
    #[serde(deserialize_with = "nan_from_null")]
    pub max_parcel_spin_rad: f64,
    /// Largest squeeze commanded (N).
    #[serde(deserialize_with = "nan_from_null")]
    pub max_internal_force_n: f64,
    /// The safety stop that ended the cell under `--limits enforce`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_stop: Option<VelocityStop>,
    /// Each phase's timed over requested duration (PreGrasp … Retreat; 1: as asked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase_stretch: Option<[f64; 6]>,
    /// The carry's duration used (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory_duration_s: Option<f64>,
    /// Start to released and clear (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycle_time_s: Option<f64>,
    /// Largest |q̇|/limit over the episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_velocity_ratio: Option<f64>,
}

/// JSON writes a NaN (the numbers of a cell that did not run) as `null`: read it back as NaN.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The scenario of a robustness cell.
pub fn cell_scenario(c: &Cell, v: &Variant) -> Scenario {
    let mut sc = Scenario::default();
    sc.scene.parcel_mass = c.mass;
    sc.scene.parcel_size = [c.size; 3];
    sc.scene.parcel_com_offset = c.com;
    sc.scene.parcel_start_xy[0] = c.start_x;
    sc.controller.trajectory.duration = c.duration;
    sc.controller.force_closure.eq34 = v.eq34;
    sc.controller.estimator.adaptive = v.adaptive;
    sc.limits = LIMITS.get().copied().unwrap_or(LimitMode::Report);
    sc.controller.trajectory.timing = TIMING.get().copied().unwrap_or_default();
    sc.consistent()
}

/// How the experiments time their phases, chosen once per process by [`use_timing`]; `fixed`
/// (the thesis's durations, stretched only where the limits need it) when nothing chose.
static TIMING: OnceLock<TimingMode> = OnceLock::new();

/// Time every experiment's episodes with `mode`.
///
/// # Errors
/// If a mode was already chosen in this process.
pub fn use_timing(mode: TimingMode) -> Result<()> {
    TIMING.set(mode).map_err(|_| anyhow::anyhow!("the experiments' timing was already chosen"))
}

/// How the experiments apply the velocity limits, chosen once per process by [`use_limits`];
/// `report` when nothing chose: the thesis's tables are compared at its own durations, which
/// break the limits.
static LIMITS: OnceLock<LimitMode> = OnceLock::new();

/// Apply the velocity limits to every experiment's episodes as `mode`.
///
/// # Errors
/// If a mode was already chosen in this process.
pub fn use_limits(mode: LimitMode) -> Result<()> {
    LIMITS.set(mode).map_err(|_| anyhow::anyhow!("the experiments' limit mode was already chosen"))
}

/// The controller the experiments' episodes step against, chosen once per process by
/// [`use_controller`] (the CLI's `experiment --controller`, the FMU by default); the native
/// library when nothing chose (the tests). Both give bitwise the same episodes.
static CONTROLLER: OnceLock<(ControllerKind, PathBuf)> = OnceLock::new();

/// Step every experiment's episodes against `kind` (`fmu`: that `.fmu` file).
///
/// # Errors
/// If a controller was already chosen in this process.
pub fn use_controller(kind: ControllerKind, fmu: &Path) -> Result<()> {
    CONTROLLER.set((kind, fmu.to_path_buf())).map_err(|_| anyhow::anyhow!("the experiments' controller was already chosen"))
}

/// Run one episode of `sc` on the MuJoCo plant; `Err` carries the controller's refusal (out
/// of reach).
pub fn run_scenario(sc: &Scenario) -> Result<Episode, String> {
    run_scenario_on(PlantKind::Mujoco, sc)
}

/// Run one episode of `sc` on plant `kind`; `Err` carries the controller's refusal (out of
/// reach) or the plant's.
pub fn run_scenario_on(kind: PlantKind, sc: &Scenario) -> Result<Episode, String> {
    let controller = Controller::new(sc.controller).map_err(|e| e.to_string())?;
    let (backend_kind, fmu) = CONTROLLER.get().map_or((&ControllerKind::Native, Path::new("")), |(k, p)| (k, p.as_path()));
    let mut backend = controller_backend(backend_kind, fmu, controller).map_err(|e| format!("{e:#}"))?;
    let mut plant = new_plant(kind, &sc.scene).map_err(|e| e.to_string())?;
    run_episode(plant.as_mut(), backend.as_mut(), sc).map_err(|e| format!("{e:#}"))
}

fn empty_result(index: usize, c: &Cell, v: &Variant) -> CellResult {
    CellResult {
        index,
        variant: *v,
        cell: *c,
        success: false,
        failure: None,
        verdicts: Verdicts::default(),
        placement: Placement::default(),
        final_position_error_m: f64::NAN,
        position_mse_m2: f64::NAN,
        mass_estimate_kg: f64::NAN,
        max_slip_m: f64::NAN,
        max_parcel_spin_rad: f64::NAN,
        max_internal_force_n: f64::NAN,
        velocity_stop: None,
        phase_stretch: None,
        trajectory_duration_s: None,
        cycle_time_s: None,
        max_velocity_ratio: None,
    }
}

pub(crate) fn cell_result(index: usize, c: &Cell, v: &Variant, e: &Episode) -> CellResult {
    let s = &e.summary;
    CellResult {
        success: s.success,
        failure: s.failure.clone(),
        verdicts: s.verdicts.clone(),
        placement: s.placement,
        final_position_error_m: s.final_position_error_m,
        position_mse_m2: s.position_mse_m2,
        mass_estimate_kg: s.mass_estimate_kg,
        max_slip_m: s.max_slip_m,
        max_parcel_spin_rad: s.max_parcel_spin_rad,
        max_internal_force_n: s.max_internal_force_n,
        velocity_stop: s.velocity_stop.clone(),
        phase_stretch: Some(s.phase_stretch),
        trajectory_duration_s: Some(s.trajectory_duration_s),
        cycle_time_s: s.cycle_time_s,
        max_velocity_ratio: Some(s.max_velocity_ratio()),
        ..empty_result(index, c, v)
    }
}

/// A cell the controller refused at construction (out of reach).
pub(crate) fn unreachable_result(index: usize, c: &Cell, v: &Variant, why: &str) -> CellResult {
    CellResult { failure: Some(format!("unreachable: {why}")), verdicts: Verdicts::both_failed("unreachable", why), ..empty_result(index, c, v) }
}

fn run_cell(index: usize, c: &Cell, v: &Variant) -> CellResult {
    match run_scenario(&cell_scenario(c, v)) {
        Ok(e) => cell_result(index, c, v, &e),
        Err(why) => unreachable_result(index, c, v, &why),
    }
}

/// Options of a grid run.
pub struct GridOptions<'a> {
    pub out: &'a Path,
    pub jobs: usize,
    pub resume: bool,
}

/// Run `cells` × `variants` in parallel into `out/<name>/`: `cells.jsonl` (one line per
/// finished cell, appended at once), then `results.csv`, `results.json` and a Markdown table
/// `table.md` with the thesis's result beside ours. Returns the results in cell order.
///
/// # Errors
/// If the output folder cannot be written or `cells.jsonl` cannot be read back.
pub fn run_grid(name: &str, cells: &[Cell], variants: &[Variant], opts: &GridOptions) -> Result<Vec<CellResult>> {
    let dir = opts.out.join(name);
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let (journal, lines) = Journal::open(&dir.join("cells.jsonl"), opts.resume)?;
    let mut done: BTreeMap<(usize, Variant), CellResult> = BTreeMap::new();
    for (k, line) in lines.iter().enumerate() {
        let r: CellResult = serde_json::from_str(line)
            .with_context(|| format!("{} is damaged at line {}; rerun without --resume", journal.path().display(), k + 1))?;
        done.insert((r.index, r.variant), r);
    }
    let todo: Vec<(usize, Variant)> = variants
        .iter()
        .flat_map(|v| (0..cells.len()).map(move |i| (i, *v)))
        .filter(|key| !done.contains_key(key))
        .collect();
    let bar = ProgressBar::with_draw_target(Some(todo.len() as u64), ProgressDrawTarget::stderr());
    bar.set_style(ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} cells, {eta} left").expect("valid template"));
    bar.set_prefix(name.to_string());
    let pool = rayon::ThreadPoolBuilder::new().num_threads(opts.jobs.max(1)).build()?;
    let fresh: Vec<Result<CellResult>> = pool.install(|| {
        todo.par_iter()
            .map(|&(i, v)| {
                let r = run_cell(i, &cells[i], &v);
                journal.append(&serde_json::to_string(&r)?)?;
                bar.inc(1);
                Ok(r)
            })
            .collect()
    });
    bar.finish_and_clear();
    for r in fresh {
        let r = r?;
        done.insert((r.index, r.variant), r);
    }
    let results: Vec<CellResult> = done.into_values().collect();
    write_grid_reports(&dir, &results)?;
    Ok(results)
}

fn write_grid_reports(dir: &Path, results: &[CellResult]) -> Result<()> {
    let header = "variant,index,mass_kg,size_m,com_x,com_y,com_z,start_x_m,duration_s,thesis_success,success,failure,thesis_criterion_success,cell_criterion_success,cell_criterion_failed,final_error_m,error_x_m,error_y_m,error_z_m,tilt_deg,yaw_error_deg,carry_mse_m2,mass_estimate_kg,max_slip_m,max_parcel_spin_rad,max_internal_force_n";
    let lines = results.iter().map(|r| {
        let c = &r.cell;
        crate::csv_fields![
            r.variant.name(),
            r.index,
            c.mass,
            c.size,
            c.com[0],
            c.com[1],
            c.com[2],
            c.start_x,
            c.duration,
            c.thesis_success,
            r.success,
            r.failure.as_deref().unwrap_or(""),
            r.verdicts.thesis.success,
            r.verdicts.cell.success,
            failed_checks(&r.verdicts.cell).replace(", ", ";"),
            r.final_position_error_m,
            r.placement.error_m[0],
            r.placement.error_m[1],
            r.placement.error_m[2],
            r.placement.tilt_deg,
            r.placement.yaw_error_deg,
            r.position_mse_m2,
            r.mass_estimate_kg,
            r.max_slip_m,
            r.max_parcel_spin_rad,
            r.max_internal_force_n
        ]
    });
    crate::record::write_results(dir, header, lines, &results, grid_markdown(results))?;
    write_png(&dir.join("cells.png"), &grid_panels(results))
}

/// The grid as a picture: success per cell (the thesis's dashed) and the final placement error
/// per cell against the tolerance (failed cells left out).
fn grid_panels(results: &[CellResult]) -> Vec<Panel<'static>> {
    let mut variants: Vec<Variant> = results.iter().map(|r| r.variant).collect();
    variants.sort();
    variants.dedup();
    let cells: BTreeMap<usize, Cell> = results.iter().map(|r| (r.index, r.cell)).collect();
    let x = |i: usize| (i + 1) as f64;
    let label = |v: &Variant| -> &'static str {
        match (v.eq34, v.adaptive) {
            (Eq34Form::Physics, true) => "eq. 3.4 physics",
            (Eq34Form::Thesis, true) => "eq. 3.4 as printed",
            (Eq34Form::Physics, false) => "physics, non-adaptive",
            (Eq34Form::Thesis, false) => "as printed, non-adaptive",
        }
    };
    let mut success = vec![Series {
        label: "thesis",
        points: cells.iter().map(|(&i, c)| (x(i), if c.thesis_success { 1.0 } else { 0.0 })).collect(),
        color: RGBColor(0, 0, 0),
        dashed: true,
    }];
    let mut error = Vec::new();
    for (k, v) in variants.iter().enumerate() {
        let mine: Vec<&CellResult> = results.iter().filter(|r| r.variant == *v).collect();
        // Offset each variant a little so that equal values stay visible.
        let dy = 0.03 * (k + 1) as f64;
        success.push(Series {
            label: label(v),
            points: mine.iter().map(|r| (x(r.index), if r.success { 1.0 - dy } else { dy })).collect(),
            color: PALETTE[k % PALETTE.len()],
            dashed: false,
        });
        error.push(Series {
            label: label(v),
            points: mine.iter().filter(|r| r.success).map(|r| (x(r.index), 1e3 * r.final_position_error_m)).collect(),
            color: PALETTE[k % PALETTE.len()],
            dashed: false,
        });
    }
    let tolerance = 1e3 * Scenario::default().controller.failure.place_tolerance;
    error.push(Series {
        label: "tolerance",
        points: vec![(1.0, tolerance), (cells.len().max(2) as f64, tolerance)],
        color: RGBColor(0, 0, 0),
        dashed: true,
    });
    vec![
        Panel { title: "success per cell (1 = placed, 0 = failed)", x_label: "cell (row of the table)", y_label: "success", series: success },
        Panel { title: "final placement error of the successful cells", x_label: "cell (row of the table)", y_label: "error (mm)", series: error },
    ]
}

/// The grid as a Markdown table, for each variant a column per criterion (the thesis's, then
/// the cell's), with the success counts; then a sentence for each cell of the default variant
/// that passes one criterion and fails the other.
pub fn grid_markdown(results: &[CellResult]) -> String {
    let mut variants: Vec<Variant> = results.iter().map(|r| r.variant).collect();
    variants.sort();
    variants.dedup();
    let mut rows: BTreeMap<usize, (Cell, Vec<Option<&CellResult>>)> = BTreeMap::new();
    for r in results {
        let entry = rows.entry(r.index).or_insert_with(|| (r.cell, vec![None; variants.len()]));
        let k = variants.iter().position(|v| *v == r.variant).expect("listed");
        entry.1[k] = Some(r);
    }
    const CRITERIA: [Criterion; 2] = [Criterion::Thesis, Criterion::Cell];
    let mut md = String::from("| mass (kg) | size (m) | CoM (m) | x (m) | t (s) | thesis |");
    for v in &variants {
        for c in CRITERIA {
            md += &format!(" {}, {} criterion |", v.name(), c.name());
        }
    }
    md += "\n|---|---|---|---|---|---|";
    md += &"---|".repeat(2 * variants.len());
    md += "\n";
    for (cell, cols) in rows.values() {
        md += &format!(
            "| {} | {} | ({}, {}, {}) | {} | {} | {} |",
            cell.mass, cell.size, cell.com[0], cell.com[1], cell.com[2], cell.start_x, cell.duration, mark(cell.thesis_success)
        );
        for r in cols {
            for c in CRITERIA {
                md += &match r {
                    None => " – |".to_string(),
                    Some(r) => format!(" {} |", verdict_mark(r, c)),
                };
            }
        }
        md += "\n";
    }
    let thesis = rows.values().filter(|(c, _)| c.thesis_success).count();
    md += &format!("| **successes** | | | | | **{thesis}/{}** |", rows.len());
    for k in 0..variants.len() {
        for c in CRITERIA {
            let ours = rows.values().filter(|(_, cols)| cols[k].is_some_and(|r| r.verdicts.get(c).success)).count();
            md += &format!(" **{ours}/{}** |", rows.len());
        }
    }
    md += "\n";
    let split: Vec<&CellResult> = rows
        .values()
        .filter_map(|(_, cols)| cols[0])
        .filter(|r| r.verdicts.thesis.success != r.verdicts.cell.success)
        .collect();
    md += &stretch_markdown(rows.values().filter_map(|(_, cols)| cols[0]));
    if !split.is_empty() {
        md += &format!("\nCells that pass one criterion and fail the other ({}):\n\n", variants[0].name());
        for r in split {
            let (passes, fails, v) =
                if r.verdicts.thesis.success { ("thesis's", "cell's", &r.verdicts.cell) } else { ("cell's", "thesis's", &r.verdicts.thesis) };
            let why: Vec<String> = v.failed.iter().map(|f| format!("{} ({})", f.check, f.detail)).collect();
            md += &format!(
                "- {}: passes the {passes} criterion ({:.1} mm from the place), fails the {fails}: {}.\n",
                describe_cell(&r.cell),
                1e3 * r.final_position_error_m,
                why.join("; ")
            );
        }
    }
    md
}

/// The cells whose phases the limit-aware timing stretched beyond the durations asked for, and
/// by how much, grouped by the stretch; a sentence saying so when none was.
fn stretch_markdown<'a>(results: impl Iterator<Item = &'a CellResult>) -> String {
    let mut groups: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for r in results {
        let Some(stretch) = r.phase_stretch else { continue };
        let c = &r.cell;
        let stretched: Vec<String> = Phase::ALL[..6]
            .iter()
            .zip(stretch)
            .filter(|&(_, s)| s > 1.0 + 1e-9)
            .map(|(p, s)| match (p, r.trajectory_duration_s) {
                (Phase::Carry, Some(t)) => format!("carry ×{s:.3} ({} s → {t:.3} s)", c.duration),
                _ => format!("{} ×{s:.3}", p.name()),
            })
            .collect();
        if !stretched.is_empty() {
            let com = if c.com == C0 { String::new() } else { format!(" CoM ({}, {}, {})", c.com[0], c.com[1], c.com[2]) };
            let x = if c.start_x == 0.0 { String::new() } else { format!(" x = {}", c.start_x) };
            groups.entry(stretched.join(", ")).or_default().push(format!("{} kg {} m{com}{x}", c.mass, c.size));
        }
    }
    if groups.is_empty() {
        return "\nNo cell's phases were stretched: every duration asked for is inside the limits.\n".into();
    }
    let mut md = String::from(
        "\nPhases the limit-aware timing (`timing = fixed`) stretched beyond the durations asked for, to stay inside 95 % of the \
         datasheet velocities (the other cells run as asked):\n\n| stretched | cells |\n|---|---|\n",
    );
    for (stretch, cells) in groups {
        md += &format!("| {stretch} | {} |\n", cells.join("; "));
    }
    md
}

/// A cell in words: mass, size, CoM, start x, duration.
pub fn describe_cell(c: &Cell) -> String {
    format!("{} kg, {} m, CoM ({}, {}, {}) m, x = {} m, {} s", c.mass, c.size, c.com[0], c.com[1], c.com[2], c.start_x, c.duration)
}

/// One cell's verdict under `c`, short: `✓ 0.3 mm` or `✗` and the failed checks.
pub(crate) fn verdict_mark(r: &CellResult, c: Criterion) -> String {
    let v = r.verdicts.get(c);
    if v.success {
        return format!("✓ {:.1} mm", 1e3 * r.final_position_error_m);
    }
    match (&r.velocity_stop, v.failure()) {
        (Some(s), _) => format!("✗ velocity_limit (arm {} {} {:.3} > {:.3} rad/s at {:.2} s)", s.arm, s.joint, s.velocity_rad_s, s.limit_rad_s, s.time_s),
        (None, Some("unreachable")) => "✗ out of reach".into(),
        (None, _) => format!("✗ {}", failed_checks(v)),
    }
}

/// The failed checks' names, comma-separated.
fn failed_checks(v: &Verdict) -> String {
    v.failed.iter().map(|f| f.check.as_str()).collect::<Vec<_>>().join(", ")
}

fn mark(ok: bool) -> &'static str {
    if ok { "✓" } else { "✗" }
}

fn short_reason(failure: Option<&str>) -> &str {
    match failure {
        Some(f) if f.starts_with("unreachable") => "out of reach",
        Some(f) => f,
        None => "?",
    }
}

/// Per-joint maxima of one episode: thesis tables 4.7–4.10 (its joints 1…6 are A1, A2, A4,
/// A5, A6, A7; A3 is held).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointLimitResult {
    pub duration_s: f64,
    pub mass_kg: f64,
    /// `velocity` or `torque`.
    pub quantity: String,
    /// Per joint A1…A7: the largest |value| over both arms (during the carry for torques, as in
    /// table 4.10) and when it happened.
    pub max: [f64; 7],
    pub at_time_s: [f64; 7],
    pub limit: [f64; 7],
    /// The thesis's numbers, A1…A7 (NaN for A3).
    pub thesis: [f64; 7],
    /// The carry's duration the limit-aware timing used (s).
    pub trajectory_duration_s: f64,
    /// The safety stop, if a joint went past its limit (the episode runs with limits enforced).
    pub velocity_stop: Option<VelocityStop>,
}

const N: f64 = f64::NAN;
/// Tables 4.7–4.9 (max joint velocity, 3 kg, 2/3/4 s) and 4.10 (max torque, 7 kg, 4 s), mapped to A1…A7.
pub const THESIS_LIMITS: [(&str, f64, f64, [f64; 7]); 4] = [
    ("velocity", 2.0, 3.0, [1.47, 1.61, N, 1.16, 3.62, 1.48, 3.03]),
    ("velocity", 3.0, 3.0, [0.98, 1.04, N, 0.86, 2.40, 0.99, 1.98]),
    ("velocity", 4.0, 3.0, [0.73, 0.78, N, 0.69, 1.78, 0.76, 1.68]),
    ("torque", 4.0, 7.0, [44.2, 82.9, N, 48.6, 5.3, 13.0, 0.76]),
];

/// Joint maxima of an episode for one of the tables 4.7–4.10.
pub fn joint_maxima(e: &Episode, quantity: &str) -> ([f64; 7], [f64; 7]) {
    let mut max = [0.0f64; 7];
    let mut at = [0.0f64; 7];
    for s in &e.samples {
        let torque = quantity == "torque";
        if torque && s.outputs.phase != Phase::Carry {
            continue;
        }
        for arm in 0..2 {
            for j in 0..7 {
                let v = if torque { s.sensors.tau_applied[arm][j] } else { s.inputs.qd[arm][j] }.abs();
                if v > max[j] {
                    max[j] = v;
                    at[j] = s.inputs.time;
                }
            }
        }
    }
    (max, at)
}

/// Tables 4.7–4.10 into `out/joint-limits/`.
///
/// # Errors
/// If an episode cannot run or the output cannot be written.
pub fn run_joint_limits(out: &Path) -> Result<Vec<JointLimitResult>> {
    let dir = out.join("joint-limits");
    fs::create_dir_all(&dir)?;
    let results: Vec<Result<JointLimitResult>> = THESIS_LIMITS
        .par_iter()
        .map(|&(quantity, duration, mass, thesis)| {
            let c = cell(mass, 0.2, C0, 0.0, duration, true);
            let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
            // Compared with the thesis's speeds, so run as the cell would: a joint past its limit stops the episode.
            let sc = Scenario { limits: LimitMode::Enforce, ..cell_scenario(&c, &v) };
            let e = match run_scenario(&sc) {
                Ok(e) => e,
                Err(why) => bail!("joint limits, {duration} s: {why}"),
            };
            let (max, at) = joint_maxima(&e, quantity);
            let limit = if quantity == "torque" { torque_limits() } else { velocity_limits() };
            Ok(JointLimitResult {
                duration_s: duration,
                mass_kg: mass,
                quantity: quantity.into(),
                max,
                at_time_s: at,
                limit,
                thesis,
                trajectory_duration_s: e.summary.trajectory_duration_s,
                velocity_stop: e.summary.velocity_stop.clone(),
            })
        })
        .collect();
    let results: Vec<JointLimitResult> = results.into_iter().collect::<Result<_>>()?;
    fs::write(dir.join("results.json"), serde_json::to_string_pretty(&results)? + "\n")?;
    let mut md = String::new();
    for r in &results {
        let stop = r.velocity_stop.as_ref().map_or("no joint past its limit".to_string(), |s| {
            format!("stopped: arm {} {} at {:.3} > {:.3} rad/s, t = {:.2} s", s.arm, s.joint, s.velocity_rad_s, s.limit_rad_s, s.time_s)
        });
        md += &format!(
            "\n**max joint {} — {} kg, {} s trajectory** (here: limits enforced, carry timed to {:.3} s; {stop})\n\n| | A1 | A2 | A3 | A4 | A5 | A6 | A7 |\n|---|---|---|---|---|---|---|---|\n",
            r.quantity, r.mass_kg, r.duration_s, r.trajectory_duration_s
        );
        let row = |name: &str, v: &[f64; 7]| {
            let cells: Vec<String> = v.iter().map(|x| if x.is_nan() { "–".into() } else { format!("{x:.2}") }).collect();
            format!("| {name} | {} |\n", cells.join(" | "))
        };
        md += &row("thesis", &r.thesis);
        md += &row("here, limits enforced", &r.max);
        md += &row("limit", &r.limit);
        md += &row("t at max (s)", &r.at_time_s);
    }
    fs::write(dir.join("table.md"), &md)?;
    let mut csv = String::from("quantity,duration_s,mass_kg,joint,max,at_time_s,limit,thesis\n");
    for r in &results {
        for j in 0..7 {
            csv += &format!("{},{},{},A{},{},{},{},{}\n", r.quantity, r.duration_s, r.mass_kg, j + 1, r.max[j], r.at_time_s[j], r.limit[j], r.thesis[j]);
        }
    }
    fs::write(dir.join("results.csv"), csv)?;
    let titles = ["max |joint velocity|, 3 kg, 2 s (table 4.7)", "max |joint velocity|, 3 kg, 3 s (table 4.8)", "max |joint velocity|, 3 kg, 4 s (table 4.9)", "max |joint torque| during the carry, 7 kg, 4 s (table 4.10)"];
    let panels: Vec<Panel> = results
        .iter()
        .zip(titles)
        .map(|(r, title)| {
            let joints = |v: &[f64; 7]| -> Vec<(f64, f64)> { (0..7).filter(|&j| v[j].is_finite()).map(|j| ((j + 1) as f64, v[j])).collect() };
            Panel {
                title,
                x_label: "joint (A1…A7)",
                y_label: if r.quantity == "torque" { "torque (N·m)" } else { "velocity (rad/s)" },
                series: vec![
                    Series { label: "here, limits enforced", points: joints(&r.max), color: PALETTE[0], dashed: false },
                    Series { label: "thesis", points: joints(&r.thesis), color: PALETTE[1], dashed: false },
                    Series { label: "datasheet limit", points: joints(&r.limit), color: RGBColor(0, 0, 0), dashed: true },
                ],
            }
        })
        .collect();
    write_png(&dir.join("maxima.png"), &panels)?;
    Ok(results)
}

/// The first failing mass of one parcel size (table 4.3 extended upward).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MassLimit {
    pub size_m: f64,
    /// The heaviest mass that succeeded (kg), from 8 kg up in steps of 1 kg.
    pub heaviest_success_kg: f64,
    /// The first mass that failed, and why (`None` if all up to the cap succeeded).
    pub first_failure_kg: Option<f64>,
    pub failure: Option<String>,
}

/// Highest mass tried by [`run_mass_limit`] (kg).
pub const MASS_CAP_KG: f64 = 30.0;

/// Table 4.3 extended upward: for each size, 8 kg, 9 kg, … until the first failure, into
/// `out/table-4.3-extended/`. Returns the Markdown table and the limits.
///
/// # Errors
/// If the output cannot be written.
pub fn run_mass_limit(out: &Path) -> Result<(String, Vec<MassLimit>)> {
    let dir = out.join("table-4.3-extended");
    fs::create_dir_all(&dir)?;
    let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
    let limits: Vec<MassLimit> = [0.2, 0.3, 0.4]
        .par_iter()
        .map(|&size| {
            let mut heaviest = f64::NAN;
            let mut mass = 8.0;
            while mass <= MASS_CAP_KG {
                // Compared with table 4.3, so judged by the thesis's criterion.
                let r = run_cell(0, &cell(mass, size, C0, 0.0, 2.0, false), &v);
                if !r.verdicts.thesis.success {
                    let failure = r.verdicts.thesis.failure().map(str::to_string);
                    return MassLimit { size_m: size, heaviest_success_kg: heaviest, first_failure_kg: Some(mass), failure };
                }
                heaviest = mass;
                mass += 1.0;
            }
            MassLimit { size_m: size, heaviest_success_kg: heaviest, first_failure_kg: None, failure: None }
        })
        .collect();
    fs::write(dir.join("results.json"), serde_json::to_string_pretty(&limits)? + "\n")?;
    let mut csv = String::from("size_m,heaviest_success_kg,first_failure_kg,failure\n");
    let mut md = String::from("| size (m) | heaviest success (kg) | first failure (kg) | why |\n|---|---|---|---|\n");
    for l in &limits {
        let first = l.first_failure_kg.map_or(format!("none up to {MASS_CAP_KG}"), |m| m.to_string());
        csv += &format!("{},{},{},{}\n", l.size_m, l.heaviest_success_kg, first, l.failure.as_deref().unwrap_or(""));
        md += &format!("| {} | {} | {} | {} |\n", l.size_m, l.heaviest_success_kg, first, short_reason(l.failure.as_deref()));
    }
    fs::write(dir.join("results.csv"), csv)?;
    fs::write(dir.join("table.md"), &md)?;
    let sizes = |f: &dyn Fn(&MassLimit) -> f64| -> Vec<(f64, f64)> { limits.iter().map(|l| (l.size_m, f(l))).filter(|p| p.1.is_finite()).collect() };
    let panel = Panel {
        title: "heaviest parcel placed, table 4.3 extended upward in 1 kg steps",
        x_label: "parcel size (m)",
        y_label: "mass (kg)",
        series: vec![
            Series { label: "heaviest success here", points: sizes(&|l| l.heaviest_success_kg), color: PALETTE[0], dashed: false },
            Series { label: "first failure here", points: sizes(&|l| l.first_failure_kg.unwrap_or(f64::NAN)), color: PALETTE[1], dashed: false },
            // Table 4.3: the 0.2 m parcel fails at 8 kg; 0.3 and 0.4 m succeed at 8 kg, the most tried.
            Series { label: "thesis, heaviest success", points: vec![(0.2, 7.0), (0.3, 8.0), (0.4, 8.0)], color: RGBColor(0, 0, 0), dashed: true },
        ],
    };
    write_png(&dir.join("mass_limit.png"), &[panel])?;
    Ok((md, limits))
}

/// One counterfactual episode for the analysis: a cell with one change from the defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ablation {
    /// Which finding it supports (a table name).
    pub table: String,
    /// The change from the defaults, in words (`default` for none).
    pub change: String,
    pub cell: Cell,
    pub result: CellResult,
}

/// The changes behind each finding, one at a time: the torsional spin loop, the regrasp and the
/// torsional friction for a centre of mass off the grasp axis (table 4.4), the slip loop for a heavy
/// parcel (table 4.3 extended), the base spacing for a start off the centre plane (table 4.5).
type Change = (&'static str, &'static str, Cell, fn(&mut Scenario));

/// The cells and changes of [`run_ablations`].
pub const ABLATIONS: [Change; 14] = [
    ("table-4.4", "default", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |_| {}),
    ("table-4.4", "spin loop off", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |sc| sc.controller.force_closure.spin_bandwidth = 0.0),
    ("table-4.4", "regrasps off", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |sc| sc.controller.schedule.max_regrasps = 0),
    ("table-4.4", "spin loop and regrasps off", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |sc| {
        sc.controller.force_closure.spin_bandwidth = 0.0;
        sc.controller.schedule.max_regrasps = 0;
    }),
    ("table-4.4", "torsional friction 0.01 m", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |sc| set_torsional_friction(sc, 0.01)),
    (
        "table-4.4",
        "spin loop off, torsional friction 0.01 m",
        cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true),
        |sc| {
            sc.controller.force_closure.spin_bandwidth = 0.0;
            set_torsional_friction(sc, 0.01);
        },
    ),
    ("table-4.4", "wrists' target fixed", cell(7.0, 0.3, [0.0, Q, 0.0], 0.0, 2.0, true), |sc| sc.controller.force_closure.wrist_level_rate = 0.0),
    ("table-4.6", "default", cell(7.0, 0.3, [Q, 0.0, 0.0], 0.0, 4.0, true), |_| {}),
    ("table-4.6", "grasp line kept level", cell(7.0, 0.3, [Q, 0.0, 0.0], 0.0, 4.0, true), |sc| sc.controller.force_closure.pitch_level_rate = 0.0),
    // 15 kg: at the tool pitch the limit-aware timing chooses, an 11 kg parcel no longer slides.
    ("table-4.3-extended", "default", cell(15.0, 0.2, C0, 0.0, 2.0, false), |_| {}),
    ("table-4.3-extended", "slip loop off", cell(15.0, 0.2, C0, 0.0, 2.0, false), |sc| sc.controller.force_closure.slip_onset = f64::MAX),
    ("table-4.5", "default", cell(5.0, 0.2, C0, 0.2, 2.0, true), |_| {}),
    ("table-4.5", "bases at ±0.9 m", cell(5.0, 0.2, C0, 0.2, 2.0, true), |sc| sc.scene.base_half_spacing = 0.9),
    ("table-4.5", "bases at ±0.82 m", cell(5.0, 0.2, C0, 0.2, 2.0, true), |sc| sc.scene.base_half_spacing = 0.82),
];

/// A pad with torsional friction `mu_t` (m), in the world and in the controller's belief.
fn set_torsional_friction(sc: &mut Scenario, mu_t: f64) {
    sc.scene.torsional_friction = mu_t;
    sc.controller.force_closure.mu_torsion = mu_t;
}

/// Run [`ABLATIONS`] into `out/ablations/`.
///
/// # Errors
/// If the output cannot be written.
pub fn run_ablations(out: &Path) -> Result<Vec<Ablation>> {
    let dir = out.join("ablations");
    fs::create_dir_all(&dir)?;
    let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
    let results: Vec<Ablation> = ABLATIONS
        .par_iter()
        .enumerate()
        .map(|(i, &(table, change, c, apply))| {
            let mut sc = cell_scenario(&c, &v);
            apply(&mut sc);
            let sc = sc.consistent();
            let result = match run_scenario(&sc) {
                Ok(e) => cell_result(i, &c, &v, &e),
                Err(why) => unreachable_result(i, &c, &v, &why),
            };
            Ablation { table: table.into(), change: change.into(), cell: c, result }
        })
        .collect();
    fs::write(dir.join("results.json"), serde_json::to_string_pretty(&results)? + "\n")?;
    let mut csv = String::from("table,change,mass_kg,size_m,com_x,com_y,com_z,start_x_m,duration_s,success,failure,thesis_criterion_success,cell_criterion_failed,final_error_m,tilt_deg,max_parcel_spin_rad,max_internal_force_n\n");
    let mut md = String::from("| table | cell | change | thesis's criterion | cell's criterion | final error (mm) | final tilt (°) | max spin (°) | max squeeze f_i (N) |\n|---|---|---|---|---|---|---|---|---|\n");
    for a in &results {
        let (c, r) = (&a.cell, &a.result);
        csv += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            a.table, a.change, c.mass, c.size, c.com[0], c.com[1], c.com[2], c.start_x, c.duration, r.success,
            r.failure.as_deref().unwrap_or("").replace(',', ";"), r.verdicts.thesis.success, failed_checks(&r.verdicts.cell).replace(", ", ";"),
            r.final_position_error_m, r.placement.tilt_deg, r.max_parcel_spin_rad, r.max_internal_force_n
        );
        let mark = |v: &Verdict| if v.success { "✓".to_string() } else { format!("✗ {}", failed_checks(v)) };
        md += &format!(
            "| {} | {} kg, {} m, CoM ({}, {}, {}), x = {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.0} |\n",
            a.table, c.mass, c.size, c.com[0], c.com[1], c.com[2], c.start_x, a.change,
            mark(&r.verdicts.thesis), mark(&r.verdicts.cell),
            1e3 * r.final_position_error_m, r.placement.tilt_deg, r.max_parcel_spin_rad.to_degrees(), r.max_internal_force_n
        );
    }
    fs::write(dir.join("results.csv"), csv)?;
    fs::write(dir.join("table.md"), md)?;
    let panel = Panel {
        title: "largest parcel turn about the grasp axis, per counterfactual (row of the table)",
        x_label: "row",
        y_label: "turn (°)",
        series: vec![Series {
            label: "max spin",
            points: results.iter().enumerate().filter(|(_, a)| a.result.max_parcel_spin_rad.is_finite()).map(|(i, a)| ((i + 1) as f64, a.result.max_parcel_spin_rad.to_degrees())).collect(),
            color: PALETTE[0],
            dashed: false,
        }],
    };
    write_png(&dir.join("spin.png"), &[panel])?;
    Ok(results)
}
