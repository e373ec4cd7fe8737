//! Monte-Carlo campaigns: many episodes drawn from a parcel envelope ([`crate::envelope`]),
//! run in parallel, one row each, and the failure rate with its confidence interval.
//!
//! Episode i depends on (seed, i) alone, so a campaign split in shards, resumed after a kill,
//! or one episode replayed gives the same rows bit for bit (all but `wall_time_s`). Each
//! finished episode is one line of `journal.csv` in the output folder (the CSV row, numbers
//! in Rust's shortest round-trip form), written as it finishes; no time series is kept.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::io::IsTerminal;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use controller_fmu::control::Controller;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value as Json;

use crate::criterion::Criterion;
use crate::envelope::{Draw, Envelope, Timing};
use crate::limits::LimitMode;
use crate::sensors::SensorNoise;
use crate::error::InputError;
use crate::fmu_backend::{ControllerKind, controller_backend};
use crate::journal::Journal;
use crate::master::{Episode, run_episode};
use crate::plants::{PlantKind, new_plant};

/// What an episode's outcome is made of.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub success: bool,
    /// `None` on success; the controller's failure (`dropped`, `slipped`, `missed_target`,
    /// `unstable`), `incomplete`, `unreachable` (the controller refused the task), `plant_error`
    /// or `panic`.
    pub failure: Option<String>,
    pub final_position_error_m: f64,
    pub position_mse_m2: f64,
    pub mass_estimate_kg: f64,
    pub max_slip_m: f64,
    pub max_spin_rad: f64,
    pub peak_squeeze_n: f64,
    /// Max over joints, arms and time of |q̇| / datasheet limit.
    pub max_velocity_ratio: f64,
    pub velocity_limit_exceeded: bool,
    pub torque_limit_exceeded: bool,
    /// Start until the parcel is released at the place and the fingertips are clear (the
    /// summary's `cycle_time_s`: the first sample after the release with no contact force); NaN
    /// if the episode failed.
    pub cycle_time_s: f64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// The criterion of `success` and `failure`.
    pub criterion: Criterion,
    /// Both criteria's verdicts.
    pub cell_success: bool,
    pub thesis_success: bool,
    /// Every check the cell's criterion failed, `;`-separated (empty on success).
    pub cell_failed: String,
    /// Final position minus the place position (m), and the placement's tilt and yaw (deg).
    pub error_m: [f64; 3],
    pub tilt_deg: f64,
    pub yaw_error_deg: f64,
    /// The velocity safety stop that ended the episode: `arm1.A5`, the phase it happened in,
    /// and when (empty, empty, NaN without one).
    pub stop_joint: String,
    pub stop_phase: String,
    pub stop_time_s: f64,
    /// How many times the controller set the parcel down and grasped it again.
    pub regrasps: u32,
}

impl Outcome {
    pub(crate) fn refused(failure: &str, criterion: Criterion, wall_time_s: f64) -> Outcome {
        Outcome {
            success: false,
            failure: Some(failure.into()),
            final_position_error_m: f64::NAN,
            position_mse_m2: f64::NAN,
            mass_estimate_kg: f64::NAN,
            max_slip_m: f64::NAN,
            max_spin_rad: f64::NAN,
            peak_squeeze_n: f64::NAN,
            max_velocity_ratio: f64::NAN,
            velocity_limit_exceeded: false,
            torque_limit_exceeded: false,
            cycle_time_s: f64::NAN,
            sim_time_s: 0.0,
            wall_time_s,
            criterion,
            cell_success: false,
            thesis_success: false,
            cell_failed: failure.into(),
            error_m: [f64::NAN; 3],
            tilt_deg: f64::NAN,
            yaw_error_deg: f64::NAN,
            stop_joint: String::new(),
            stop_phase: String::new(),
            stop_time_s: f64::NAN,
            regrasps: 0,
        }
    }

    fn of(e: &Episode, wall_time_s: f64) -> Outcome {
        let s = &e.summary;
        Outcome {
            success: s.success,
            failure: s.failure.clone(),
            final_position_error_m: s.final_position_error_m,
            position_mse_m2: s.position_mse_m2,
            mass_estimate_kg: s.mass_estimate_kg,
            max_slip_m: s.max_slip_m,
            max_spin_rad: s.max_parcel_spin_rad,
            peak_squeeze_n: s.max_internal_force_n,
            max_velocity_ratio: s.max_velocity_ratio(),
            velocity_limit_exceeded: s.velocity_limit_exceeded,
            torque_limit_exceeded: s.torque_limit_exceeded,
            cycle_time_s: s.cycle_time_s.unwrap_or(f64::NAN),
            sim_time_s: s.sim_time_s,
            wall_time_s,
            criterion: s.criterion,
            cell_success: s.verdicts.cell.success,
            thesis_success: s.verdicts.thesis.success,
            cell_failed: s.verdicts.cell.failed.iter().map(|f| f.check.as_str()).collect::<Vec<_>>().join(";"),
            error_m: s.placement.error_m,
            tilt_deg: s.placement.tilt_deg,
            yaw_error_deg: s.placement.yaw_error_deg,
            stop_joint: s.velocity_stop.as_ref().map_or(String::new(), |v| format!("arm{}.{}", v.arm, v.joint)),
            stop_phase: s.velocity_stop.as_ref().map_or(String::new(), |v| v.phase.clone()),
            stop_time_s: s.velocity_stop.as_ref().map_or(f64::NAN, |v| v.time_s),
            regrasps: s.regrasps,
        }
    }
}

/// One episode of a campaign: its index, what was drawn, what happened.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub index: u64,
    pub draw: Draw,
    pub outcome: Outcome,
}

/// A column's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    F64,
    I64,
    Bool,
    Str,
    /// A string that may be absent (empty in the CSV, null in Parquet).
    OptStr,
}

/// One value of a row.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    F64(f64),
    I64(i64),
    Bool(bool),
    Str(&'static str),
    OptStr(Option<String>),
}

/// The columns of `episodes.csv` / `episodes.parquet`, in order.
pub const COLUMNS: [(&str, Kind); 47] = [
    ("index", Kind::I64),
    ("mass_kg", Kind::F64),
    ("size_x_m", Kind::F64),
    ("size_y_m", Kind::F64),
    ("size_z_m", Kind::F64),
    ("com_x_m", Kind::F64),
    ("com_y_m", Kind::F64),
    ("com_z_m", Kind::F64),
    ("start_x_m", Kind::F64),
    ("start_y_m", Kind::F64),
    ("yaw_rad", Kind::F64),
    ("duration_s", Kind::F64),
    ("timing", Kind::Str),
    ("world_mu", Kind::F64),
    ("belief_mu", Kind::F64),
    ("world_mu_t_m", Kind::F64),
    ("belief_mu_t_m", Kind::F64),
    ("sensor_noise", Kind::Str),
    ("noise_seed", Kind::I64),
    ("limits", Kind::Str),
    ("success", Kind::Bool),
    ("failure", Kind::OptStr),
    ("final_position_error_m", Kind::F64),
    ("position_mse_m2", Kind::F64),
    ("mass_estimate_kg", Kind::F64),
    ("max_slip_m", Kind::F64),
    ("max_spin_rad", Kind::F64),
    ("peak_squeeze_n", Kind::F64),
    ("max_velocity_ratio", Kind::F64),
    ("velocity_limit_exceeded", Kind::Bool),
    ("torque_limit_exceeded", Kind::Bool),
    ("cycle_time_s", Kind::F64),
    ("sim_time_s", Kind::F64),
    ("wall_time_s", Kind::F64),
    ("criterion", Kind::Str),
    ("cell_success", Kind::Bool),
    ("thesis_success", Kind::Bool),
    ("cell_failed", Kind::OptStr),
    ("error_x_m", Kind::F64),
    ("error_y_m", Kind::F64),
    ("error_z_m", Kind::F64),
    ("tilt_deg", Kind::F64),
    ("yaw_error_deg", Kind::F64),
    ("velocity_stop_joint", Kind::OptStr),
    ("velocity_stop_phase", Kind::OptStr),
    ("velocity_stop_time_s", Kind::F64),
    ("regrasps", Kind::I64),
];

fn timing_name(t: Timing) -> &'static str {
    match t {
        Timing::Fixed => "fixed",
        Timing::Fastest => "fastest",
    }
}

fn noise_name(n: SensorNoise) -> &'static str {
    match n {
        SensorNoise::Off => "off",
        SensorNoise::Nominal => "nominal",
    }
}

fn limits_name(l: LimitMode) -> &'static str {
    match l {
        LimitMode::Enforce => "enforce",
        LimitMode::Report => "report",
    }
}

impl Row {
    /// The row's values in [`COLUMNS`] order.
    pub fn cells(&self) -> Vec<Cell> {
        let d = &self.draw;
        let o = &self.outcome;
        use Cell::{Bool, F64, I64, OptStr, Str};
        vec![
            I64(self.index as i64),
            F64(d.mass_kg),
            F64(d.size_m[0]),
            F64(d.size_m[1]),
            F64(d.size_m[2]),
            F64(d.com_m[0]),
            F64(d.com_m[1]),
            F64(d.com_m[2]),
            F64(d.start_xy_m[0]),
            F64(d.start_xy_m[1]),
            F64(d.yaw_rad),
            F64(d.duration_s),
            Str(timing_name(d.timing)),
            F64(d.world_mu),
            F64(d.belief_mu),
            F64(d.world_mu_t_m),
            F64(d.belief_mu_t_m),
            Str(noise_name(d.sensor_noise)),
            I64(d.noise_seed as i64),
            Str(limits_name(d.limits)),
            Bool(o.success),
            OptStr(o.failure.clone()),
            F64(o.final_position_error_m),
            F64(o.position_mse_m2),
            F64(o.mass_estimate_kg),
            F64(o.max_slip_m),
            F64(o.max_spin_rad),
            F64(o.peak_squeeze_n),
            F64(o.max_velocity_ratio),
            Bool(o.velocity_limit_exceeded),
            Bool(o.torque_limit_exceeded),
            F64(o.cycle_time_s),
            F64(o.sim_time_s),
            F64(o.wall_time_s),
            Str(o.criterion.name()),
            Bool(o.cell_success),
            Bool(o.thesis_success),
            OptStr((!o.cell_failed.is_empty()).then(|| o.cell_failed.clone())),
            F64(o.error_m[0]),
            F64(o.error_m[1]),
            F64(o.error_m[2]),
            F64(o.tilt_deg),
            F64(o.yaw_error_deg),
            OptStr((!o.stop_joint.is_empty()).then(|| o.stop_joint.clone())),
            OptStr((!o.stop_phase.is_empty()).then(|| o.stop_phase.clone())),
            F64(o.stop_time_s),
            I64(i64::from(o.regrasps)),
        ]
    }

    /// The row as a CSV line (no newline). Numbers print in Rust's shortest round-trip form,
    /// so [`Row::parse_csv`] gives the same bits back.
    pub fn csv(&self) -> String {
        let mut line = String::new();
        for (k, c) in self.cells().into_iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            match c {
                Cell::F64(v) => write!(line, "{v}").unwrap(),
                Cell::I64(v) => write!(line, "{v}").unwrap(),
                Cell::Bool(v) => line.push_str(if v { "true" } else { "false" }),
                Cell::Str(s) => line.push_str(s),
                Cell::OptStr(s) => line.push_str(&s.unwrap_or_default().replace([',', '\n', '\r', '"'], ";")),
            }
        }
        line
    }

    /// The CSV header.
    pub fn csv_header() -> String {
        COLUMNS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(",")
    }

    /// A row from its CSV line; `None` if the line is not a whole row.
    pub fn parse_csv(line: &str) -> Option<Row> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != COLUMNS.len() {
            return None;
        }
        let num = |k: usize| f[k].parse::<f64>().ok();
        let flag = |k: usize| match f[k] {
            "true" => Some(true),
            "false" => Some(false),
            _ => None,
        };
        let timing = match f[12] {
            "fixed" => Timing::Fixed,
            "fastest" => Timing::Fastest,
            _ => return None,
        };
        let sensor_noise = match f[17] {
            "off" => SensorNoise::Off,
            "nominal" => SensorNoise::Nominal,
            _ => return None,
        };
        let limits = match f[19] {
            "enforce" => LimitMode::Enforce,
            "report" => LimitMode::Report,
            _ => return None,
        };
        let draw = Draw {
            mass_kg: num(1)?,
            size_m: [num(2)?, num(3)?, num(4)?],
            com_m: [num(5)?, num(6)?, num(7)?],
            start_xy_m: [num(8)?, num(9)?],
            yaw_rad: num(10)?,
            duration_s: num(11)?,
            timing,
            world_mu: num(13)?,
            belief_mu: num(14)?,
            world_mu_t_m: num(15)?,
            belief_mu_t_m: num(16)?,
            sensor_noise,
            noise_seed: f[18].parse().ok()?,
            limits,
        };
        let outcome = Outcome {
            success: flag(20)?,
            failure: (!f[21].is_empty()).then(|| f[21].to_string()),
            final_position_error_m: num(22)?,
            position_mse_m2: num(23)?,
            mass_estimate_kg: num(24)?,
            max_slip_m: num(25)?,
            max_spin_rad: num(26)?,
            peak_squeeze_n: num(27)?,
            max_velocity_ratio: num(28)?,
            velocity_limit_exceeded: flag(29)?,
            torque_limit_exceeded: flag(30)?,
            cycle_time_s: num(31)?,
            sim_time_s: num(32)?,
            wall_time_s: num(33)?,
            criterion: match f[34] {
                "cell" => Criterion::Cell,
                "thesis" => Criterion::Thesis,
                _ => return None,
            },
            cell_success: flag(35)?,
            thesis_success: flag(36)?,
            cell_failed: f[37].to_string(),
            error_m: [num(38)?, num(39)?, num(40)?],
            tilt_deg: num(41)?,
            yaw_error_deg: num(42)?,
            stop_joint: f[43].to_string(),
            stop_phase: f[44].to_string(),
            stop_time_s: num(45)?,
            regrasps: f[46].parse().ok()?,
        };
        Some(Row { index: f[0].parse().ok()?, draw, outcome })
    }
}

/// What the episodes step: the controller backend and the plant.
#[derive(Clone, Debug)]
pub struct Runner {
    pub controller: ControllerKind,
    pub fmu: PathBuf,
    pub plant: PlantKind,
}

impl Runner {
    /// Run the episode of `draw`; the episode itself too when it ran (not refused). A panic in
    /// the plant or the controller is a failed row, not the end of the campaign.
    pub fn run(&self, envelope: &Envelope, draw: &Draw) -> (Outcome, Option<Episode>, Option<String>) {
        let wall = Instant::now();
        let sc = envelope.scenario(draw);
        let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> (Outcome, Option<Episode>, Option<String>) {
            let refused = |what: &str, why: String| (Outcome::refused(what, sc.criterion, wall.elapsed().as_secs_f64()), None, Some(why));
            if let Err(e) = sc.scene.validate() {
                return refused("invalid_scene", e.to_string());
            }
            let controller = match Controller::new(sc.controller) {
                Ok(c) => c,
                Err(e) => return refused("unreachable", e.to_string()),
            };
            let mut backend = match controller_backend(&self.controller, &self.fmu, controller) {
                Ok(b) => b,
                Err(e) => return refused("controller_error", format!("{e:#}")),
            };
            let mut plant = match new_plant(self.plant, &sc.scene) {
                Ok(p) => p,
                Err(e) => return refused("plant_error", e.to_string()),
            };
            match run_episode(plant.as_mut(), backend.as_mut(), &sc) {
                Ok(e) => (Outcome::of(&e, wall.elapsed().as_secs_f64()), Some(e), None),
                Err(e) => refused("plant_error", format!("{e:#}")),
            }
        }));
        attempt.unwrap_or_else(|p| {
            let why = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
            (Outcome::refused("panic", sc.criterion, wall.elapsed().as_secs_f64()), None, why)
        })
    }
}

/// Which episodes of `0..count` a run takes: all, shard `i/k` (the i-th of k contiguous
/// blocks), or an explicit range.
pub fn shard_range(count: u64, shard: Option<(u64, u64)>, range: Option<Range<u64>>) -> Result<Range<u64>> {
    match (shard, range) {
        (Some(_), Some(_)) => bail!(InputError("--shard and --range exclude each other".into())),
        (Some((i, k)), None) => {
            if k == 0 || i >= k {
                bail!(InputError(format!("--shard {i}/{k}: need 0 ≤ I < K")));
            }
            Ok(i * count / k..(i + 1) * count / k)
        }
        (None, Some(r)) => {
            if r.start > r.end || r.end > count {
                bail!(InputError(format!("--range {}..{}: must lie inside 0..{count} (the --count)", r.start, r.end)));
            }
            Ok(r)
        }
        (None, None) => Ok(0..count),
    }
}

/// A campaign to run.
pub struct Campaign {
    pub envelope: Envelope,
    pub seed: u64,
    pub count: u64,
    /// The indices this run takes (all of `0..count`, or a shard).
    pub indices: Range<u64>,
    pub jobs: usize,
    pub out: PathBuf,
    pub resume: bool,
    pub runner: Runner,
}

/// `summary.json` of a campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignSummary {
    /// Episodes in the summary (those of `indices`).
    pub count: u64,
    /// `[first, end)` of the indices summarised.
    pub indices: [u64; 2],
    pub failures: u64,
    pub failure_rate: f64,
    /// Wilson score interval, 95 %.
    pub failure_rate_ci95: [f64; 2],
    pub by_failure: BTreeMap<String, u64>,
    /// Episodes whose joints went past a datasheet velocity limit.
    pub velocity_limit_exceeded: u64,
    /// Failures by each criterion, whichever `failure_rate` counts, with their intervals: the
    /// cell's (10 mm, 5°, resting, no joint over its datasheet velocity) and the thesis's (50 mm).
    pub cell_failures: u64,
    pub cell_failure_rate: f64,
    pub cell_failure_rate_ci95: [f64; 2],
    pub thesis_failures: u64,
    pub thesis_failure_rate: f64,
    pub thesis_failure_rate_ci95: [f64; 2],
    /// Episodes run by this invocation (not those a `--resume` found done) per wall second.
    pub episodes_per_second: Option<f64>,
    pub episodes_run: u64,
    pub wall_time_s: f64,
    pub jobs: usize,
    pub seed: u64,
    pub controller: String,
    pub plant: String,
    pub envelope: Json,
}

/// Wilson score interval for `k` successes of `n` at 95 % (z = 1.96).
pub fn wilson95(k: u64, n: u64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_963_984_540_054);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// The summary of `rows` (already restricted to the campaign's indices).
pub fn summarize(rows: &[Row], c: &Campaign, episodes_run: u64, wall_time_s: f64) -> CampaignSummary {
    let n = rows.len() as u64;
    let failures = rows.iter().filter(|r| !r.outcome.success).count() as u64;
    let mut by_failure = BTreeMap::new();
    for r in rows.iter().filter(|r| !r.outcome.success) {
        *by_failure.entry(r.outcome.failure.clone().unwrap_or_else(|| "unknown".into())).or_insert(0) += 1;
    }
    let breach = rows.iter().filter(|r| r.outcome.velocity_limit_exceeded).count() as u64;
    let cell = rows.iter().filter(|r| !r.outcome.cell_success).count() as u64;
    let thesis = rows.iter().filter(|r| !r.outcome.thesis_success).count() as u64;
    let rate = |k: u64| if n == 0 { f64::NAN } else { k as f64 / n as f64 };
    CampaignSummary {
        count: n,
        indices: [c.indices.start, c.indices.end],
        failures,
        failure_rate: rate(failures),
        failure_rate_ci95: wilson95(failures, n),
        by_failure,
        velocity_limit_exceeded: breach,
        cell_failures: cell,
        cell_failure_rate: rate(cell),
        cell_failure_rate_ci95: wilson95(cell, n),
        thesis_failures: thesis,
        thesis_failure_rate: rate(thesis),
        thesis_failure_rate_ci95: wilson95(thesis, n),
        episodes_per_second: (episodes_run > 0 && wall_time_s > 0.0).then(|| episodes_run as f64 / wall_time_s),
        episodes_run,
        wall_time_s,
        jobs: c.jobs,
        seed: c.seed,
        controller: match c.runner.controller {
            ControllerKind::Fmu => "fmu".into(),
            ControllerKind::Native => "native".into(),
        },
        plant: c.runner.plant.name().into(),
        envelope: c.envelope.resolved(),
    }
}

const JOURNAL: &str = "journal.csv";
const META_PREFIX: &str = "# parcel-lift campaign ";

/// What a journal belongs to: rows of another seed, envelope or plant would not be the same.
fn journal_meta(c: &Campaign) -> String {
    let mut envelope = c.envelope.resolved();
    // The same file named by another path is the same campaign.
    envelope.as_object_mut().map(|o| o.remove("source"));
    let meta = serde_json::json!({
        "seed": c.seed,
        "plant": c.runner.plant.name(),
        "envelope": envelope,
        "columns": Row::csv_header(),
    });
    format!("{META_PREFIX}{meta}")
}

/// Read the rows of a journal's lines (the meta line first), checking that it is `c`'s.
fn journal_rows(lines: &[String], c: &Campaign) -> Result<BTreeMap<u64, Row>> {
    let mut rows = BTreeMap::new();
    let Some(first) = lines.first() else { return Ok(rows) };
    let expect = journal_meta(c);
    if *first != expect {
        let found: Json = first.strip_prefix(META_PREFIX).and_then(|m| serde_json::from_str(m).ok()).unwrap_or(Json::Null);
        let mine: Json = serde_json::from_str(expect.strip_prefix(META_PREFIX).unwrap_or("")).unwrap_or(Json::Null);
        let differs: Vec<&str> = ["seed", "plant", "envelope", "columns"].into_iter().filter(|k| found.get(k) != mine.get(k)).collect();
        bail!(InputError(format!(
            "{} is the journal of another campaign (it differs in: {}); rerun without --resume or with another --out",
            c.out.join(JOURNAL).display(),
            if differs.is_empty() { "its first line".to_string() } else { differs.join(", ") }
        )));
    }
    for (k, line) in lines.iter().enumerate().skip(1) {
        let row = Row::parse_csv(line).with_context(|| format!("{} line {} is not a row; rerun without --resume", c.out.join(JOURNAL).display(), k + 1))?;
        rows.entry(row.index).or_insert(row);
    }
    Ok(rows)
}

/// Run (or resume) a campaign into `c.out`: `journal.csv` as it goes, then `episodes.csv`,
/// `episodes.parquet`, `summary.json`, and for a whole campaign `report.md` with its figures.
///
/// # Errors
/// If the output cannot be written, or `--resume` finds the journal of another campaign.
pub fn run_campaign(c: &Campaign) -> Result<CampaignSummary> {
    fs::create_dir_all(&c.out).with_context(|| format!("cannot create {}", c.out.display()))?;
    let (journal, lines) = Journal::open(&c.out.join(JOURNAL), c.resume)?;
    let done = journal_rows(&lines, c)?;
    if lines.is_empty() {
        journal.append(&journal_meta(c))?;
    }
    let todo: Vec<u64> = c.indices.clone().filter(|i| !done.contains_key(i)).collect();
    let in_range = |i: &u64| c.indices.contains(i);
    let failed_before = done.iter().filter(|(i, r)| in_range(i) && !r.outcome.success).count() as u64;
    let done_before = done.keys().filter(|i| in_range(i)).count() as u64;
    drop(done);

    let total = c.indices.end - c.indices.start;
    let finished = AtomicU64::new(done_before);
    let failed = AtomicU64::new(failed_before);
    let tty = std::io::stderr().is_terminal();
    let bar = ProgressBar::with_draw_target(Some(total), if tty { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() });
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} episodes, {per_sec}, ETA {eta} · {msg}").expect("valid template"),
    );
    bar.set_prefix(c.envelope.name.clone());
    bar.set_position(done_before);
    let every = (total / 20).max(1);
    let wall = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(c.jobs.max(1)).build()?;
    let written: Result<()> = pool.install(|| {
        todo.par_iter().with_max_len(1).try_for_each(|&i| -> Result<()> {
            let draw = c.envelope.draw(c.seed, i);
            let (outcome, episode, _) = c.runner.run(&c.envelope, &draw);
            episode.map(crate::master::recycle);
            let ok = outcome.success;
            journal.append(&Row { index: i, draw, outcome }.csv())?;
            let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
            let f = failed.fetch_add(u64::from(!ok), Ordering::Relaxed) + u64::from(!ok);
            let msg = format!("failures {f}/{n} ({:.1} %)", 100.0 * f as f64 / n as f64);
            bar.set_message(msg.clone());
            bar.inc(1);
            if !tty && (n % every == 0 || n == total) {
                let rate = (n - done_before) as f64 / wall.elapsed().as_secs_f64();
                eprintln!("campaign {}: {n}/{total} episodes, {rate:.2} episodes/s, {msg}", c.envelope.name);
            }
            Ok(())
        })
    });
    let wall_time_s = wall.elapsed().as_secs_f64();
    bar.finish_and_clear();
    written?;
    drop(journal);

    // The journal is the record: read it back rather than trusting memory.
    let (_, lines) = Journal::open(&c.out.join(JOURNAL), true)?;
    let rows: Vec<Row> = journal_rows(&lines, c)?.into_values().filter(|r| in_range(&r.index)).collect();
    if rows.len() as u64 != total {
        bail!("{} holds {} of the {total} episodes of {}..{}", c.out.join(JOURNAL).display(), rows.len(), c.indices.start, c.indices.end);
    }
    let mut summary = summarize(&rows, c, todo.len() as u64, wall_time_s);
    if todo.is_empty() {
        // Nothing ran: the throughput is that of the run that wrote these rows.
        let earlier: Option<CampaignSummary> = fs::read_to_string(c.out.join("summary.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
        if let Some(e) = earlier.filter(|e| e.count == summary.count && e.seed == summary.seed) {
            (summary.episodes_per_second, summary.episodes_run, summary.wall_time_s, summary.jobs) = (e.episodes_per_second, e.episodes_run, e.wall_time_s, e.jobs);
        }
    }
    write_outputs(&c.out, &rows, &summary)?;
    if c.indices == (0..c.count) {
        crate::campaign_report::write_report(&c.out, &rows, &summary, &c.envelope, c.seed)?;
    }
    Ok(summary)
}

/// `episodes.csv`, `episodes.parquet` and `summary.json` into `dir`.
///
/// # Errors
/// If a file cannot be written.
pub fn write_outputs(dir: &Path, rows: &[Row], summary: &CampaignSummary) -> Result<()> {
    let mut csv = Row::csv_header() + "\n";
    for r in rows {
        csv += &r.csv();
        csv.push('\n');
    }
    fs::write(dir.join("episodes.csv"), csv).with_context(|| format!("cannot write {}", dir.join("episodes.csv").display()))?;
    crate::campaign_parquet::write_parquet(&dir.join("episodes.parquet"), rows)?;
    fs::write(dir.join("summary.json"), serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("cannot write {}", dir.join("summary.json").display()))?;
    Ok(())
}

/// Episode `index` of the campaign alone, as `run` runs it: `timeseries.csv`, `summary.json`,
/// `tracking.png` (when the controller took the task) and `row.csv` (the campaign's row) in
/// `out`. Returns the row and, for a refused task, why.
///
/// # Errors
/// If the output cannot be written.
pub fn replay(envelope: &Envelope, seed: u64, index: u64, runner: &Runner, out: &Path) -> Result<(Row, Option<String>)> {
    let draw = envelope.draw(seed, index);
    let (outcome, episode, why) = runner.run(envelope, &draw);
    fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    if let Some(e) = &episode {
        crate::record::write_episode(out, e)?;
    }
    let row = Row { index, draw, outcome };
    fs::write(out.join("row.csv"), format!("{}\n{}\n", Row::csv_header(), row.csv()))?;
    Ok((row, why))
}

/// The command that replays episode `index` of a campaign.
pub fn replay_command(envelope: &Envelope, seed: u64, index: u64, controller: &str) -> String {
    format!(
        "parcel-lift campaign --envelope {} --seed {seed} --replay {index} --controller {controller} --out out/replay/{}-{seed}-{index}",
        envelope.source, envelope.name
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_the_textbook_values() {
        // 10 of 60: p̂ = 0.167, Wilson 95 % [0.0929, 0.2804].
        let [lo, hi] = wilson95(10, 60);
        assert!((lo - 0.0929).abs() < 5e-4 && (hi - 0.2804).abs() < 5e-4, "{lo} {hi}");
        // No failure in 2000: the upper bound is about 3.8/n, not 0.
        let [lo, hi] = wilson95(0, 2000);
        assert!(lo.abs() < 1e-12, "{lo}");
        assert!((hi - 0.00192).abs() < 1e-4, "{hi}");
    }

    #[test]
    fn a_row_survives_its_csv_line_bit_for_bit() {
        let env = Envelope::load("warehouse").unwrap();
        let draw = env.draw(11, 5);
        let mut outcome = Outcome::refused("unreachable", Criterion::Cell, 0.125);
        outcome.max_slip_m = 1.0 / 3.0;
        outcome.cycle_time_s = 7.604_166_666_666_667;
        let row = Row { index: 5, draw, outcome };
        let back = Row::parse_csv(&row.csv()).unwrap();
        assert_eq!(back.csv(), row.csv());
        assert_eq!(back.draw, row.draw);
        assert_eq!(back.outcome.max_slip_m.to_bits(), row.outcome.max_slip_m.to_bits());
        assert!(back.outcome.position_mse_m2.is_nan());
        assert_eq!(back.outcome.failure.as_deref(), Some("unreachable"));
        // A line cut short by a kill is not a row.
        let line = row.csv();
        assert!(Row::parse_csv(&line[..line.len() / 2]).is_none());
    }

    #[test]
    fn shards_cover_the_range_once() {
        let parts: Vec<Range<u64>> = (0..3).map(|i| shard_range(10, Some((i, 3)), None).unwrap()).collect();
        assert_eq!(parts, [0..3, 3..6, 6..10]);
        assert!(shard_range(10, Some((3, 3)), None).is_err());
        assert!(shard_range(10, None, Some(5..11)).is_err());
        assert_eq!(shard_range(10, None, Some(2..4)).unwrap(), 2..4);
    }
}
