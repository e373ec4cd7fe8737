//! Running chapter 4 experiments by name, and the results report (`docs/results.md`): every
//! table with the thesis's numbers beside ours, every figure embedded.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};

use crate::criterion::Criterion;
use crate::experiments::{self as ex, GridOptions, Variant};
use crate::figures::{FIGURES, FigureNumbers, run_figure};
use crate::master::Scenario;

/// Every experiment, in report order; the last, `ablations`, also writes the analysis.
pub const EXPERIMENTS: [&str; 16] = [
    "table-4.3",
    "table-4.3-extended",
    "table-4.4",
    "table-4.5",
    "table-4.6",
    "joint-limits",
    "limits-and-beliefs",
    "fig-4.2",
    "fig-4.3",
    "fig-4.4-4.5",
    "fig-4.6-4.7",
    "table-4.1",
    "fig-4.9",
    "table-4.2",
    "cross-sim",
    "ablations",
];

/// One experiment's part of the report.
pub struct Section {
    pub name: String,
    /// Markdown.
    pub body: String,
    /// Pictures it wrote, to embed.
    pub images: Vec<PathBuf>,
}

/// Run the experiments `names` into `out/<name>/` with `jobs` parallel episodes.
///
/// # Errors
/// For an unknown name or an experiment that fails to run or write.
pub fn run_experiments(names: &[&str], out: &Path, jobs: usize, resume: bool) -> Result<Vec<Section>> {
    let opts = GridOptions { out, jobs, resume };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
    let mut sections = Vec::new();
    let mut findings = Findings::default();
    for &name in names {
        let mut grid = |cells: &[ex::Cell]| -> Result<String> {
            let results = ex::run_grid(name, cells, &Variant::GRID, &opts)?;
            let md = ex::grid_markdown(&results);
            findings.grids.push((name.to_string(), results));
            Ok(md)
        };
        let body = match name {
            "table-4.3" => grid(&ex::TABLE_4_3)?,
            "table-4.4" => grid(&ex::TABLE_4_4)?,
            "table-4.5" => grid(&ex::TABLE_4_5)?,
            "table-4.6" => grid(&ex::TABLE_4_6)?,
            "table-4.3-extended" => {
                let (md, limits) = pool.install(|| ex::run_mass_limit(out))?;
                findings.mass_limits = limits;
                md
            }
            "cross-sim" => crate::cross_sim::run_all(out, jobs)?,
            "joint-limits" => {
                ex::run_joint_limits(out)?;
                fs::read_to_string(out.join("joint-limits/table.md"))?
            }
            "limits-and-beliefs" => pool.install(|| crate::beliefs::run_limits_and_beliefs(out))?.0,
            "ablations" => {
                findings.ablations = pool.install(|| ex::run_ablations(out))?;
                fs::read_to_string(out.join("ablations/table.md"))?
            }
            f if FIGURES.contains(&f) => {
                let n = pool.install(|| run_figure(f, out))?;
                let mut md = String::from("| quantity | here | thesis |\n|---|---|---|\n");
                for (k, v, t) in &n.values {
                    md += &format!("| {k} | {v:.6} | {} |\n", t.map_or("–".to_string(), |t| t.to_string()));
                }
                findings.figures.push(n);
                md
            }
            other => return Err(anyhow!("unknown experiment '{other}' (one of {})", EXPERIMENTS.join(", "))),
        };
        let mut images: Vec<PathBuf> = fs::read_dir(out.join(name))
            .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "png")).collect())
            .unwrap_or_default();
        images.sort();
        sections.push(Section { name: name.to_string(), body, images });
    }
    if !findings.ablations.is_empty() {
        sections.push(Section { name: "analysis: where we beat the thesis".into(), body: analysis_markdown(&findings), images: Vec::new() });
    }
    if !findings.grids.is_empty() {
        sections.push(pictured_cells(&findings, out));
    }
    Ok(sections)
}

/// Key frames of each cell the thesis failed and the default controller places (by the
/// thesis's criterion), rendered from the cell's episode run again on the MuJoCo plant.
fn pictured_cells(f: &Findings, out: &Path) -> Section {
    let name = "the thesis's failed cells, pictured";
    let dir = out.join("failed-cells");
    let physics = Variant::GRID[0];
    let cells: Vec<(&str, &ex::CellResult)> = f
        .grids
        .iter()
        .flat_map(|(table, results)| results.iter().filter(move |r| r.variant == physics && !r.cell.thesis_success && r.verdicts.thesis.success).map(move |r| (table.as_str(), r)))
        .collect();
    let mut body = String::from(
        "Each strip: approach, squeeze, lift-off, mid-carry, set-down, released (oblique camera, 480×360 before halving), from \
         the cell's episode run again with the native controller (bit for bit the FMU's).\n\n",
    );
    let mut images = Vec::new();
    for (k, (table, r)) in cells.iter().enumerate() {
        let path = dir.join(format!("{:02}.png", k + 1));
        let options = crate::video::RenderOptions { strip: Some(path.clone()), width: 480, height: 360, ..Default::default() };
        let rendered = fs::create_dir_all(&dir).map_err(anyhow::Error::from).and_then(|()| crate::video::record_episode(&ex::cell_scenario(&r.cell, &physics), &options));
        match rendered {
            Ok(_) => {
                body += &format!("{}. {table}: {} — {}\n", k + 1, ex::describe_cell(&r.cell), outcome(r));
                images.push(path);
            }
            Err(e) => body += &format!("{}. {table}: {} — not rendered: {e:#}\n", k + 1, ex::describe_cell(&r.cell)),
        }
    }
    Section { name: name.into(), body, images }
}

/// What the analysis is written from: the results of this run.
#[derive(Default)]
struct Findings {
    grids: Vec<(String, Vec<ex::CellResult>)>,
    mass_limits: Vec<ex::MassLimit>,
    figures: Vec<FigureNumbers>,
    ablations: Vec<ex::Ablation>,
}

fn count(results: &[ex::CellResult], v: &Variant, c: Criterion) -> (usize, usize) {
    let mine: Vec<&ex::CellResult> = results.iter().filter(|r| r.variant == *v).collect();
    (mine.iter().filter(|r| r.verdicts.get(c).success).count(), mine.len())
}

/// A cell's result under the thesis's criterion, and the cell's criterion's failed checks beside it.
fn outcome(r: &ex::CellResult) -> String {
    let thesis = &r.verdicts.thesis;
    let mut out = if thesis.success {
        format!("✓ ({:.1} mm, spin {:.1}°, squeeze up to {:.0} N)", 1e3 * r.final_position_error_m, r.max_parcel_spin_rad.to_degrees(), r.max_internal_force_n)
    } else {
        format!("✗ {}", thesis.failure().unwrap_or("?"))
    };
    let cell = &r.verdicts.cell;
    if thesis.success && !cell.success {
        let checks: Vec<String> = cell.failed.iter().map(|f| format!("{} ({})", f.check, f.detail)).collect();
        out += &format!(", but by the cell's criterion ✗ {}", checks.join("; "));
    }
    out
}

/// The analysis section: counts against the thesis, the cells that changed, the mechanisms
/// (from the counterfactual runs) and their numbers, all from this run's results.
fn analysis_markdown(f: &Findings) -> String {
    let physics = Variant::GRID[0];
    let printed = Variant::GRID[1];
    let mut md = String::from(
        "Every number below is from this run. \"Default\" is the controller as shipped: eq. 3.4 in its physics form, \
         adaptive, A3 locked (the thesis's 6-DoF arm), 2 s trajectory unless the table says otherwise.\n\n\
         Successes by the thesis's criterion (within 50 mm of the place) and by the cell's (within 10 mm in x and y, \
         resting, tilt and yaw within 5°, no joint over its datasheet velocity):\n\n\
         | table | thesis | default (eq. 3.4 physics), thesis's criterion | default, cell's criterion | eq. 3.4 as printed, thesis's criterion |\n|---|---|---|---|---|\n",
    );
    for (name, results) in &f.grids {
        let thesis = results.iter().filter(|r| r.variant == physics).filter(|r| r.cell.thesis_success).count();
        let (ok, n) = count(results, &physics, Criterion::Thesis);
        let (ok_cell, _) = count(results, &physics, Criterion::Cell);
        let (ok_t, _) = count(results, &printed, Criterion::Thesis);
        md += &format!("| {name} | {thesis}/{n} | {ok}/{n} | {ok_cell}/{n} | {ok_t}/{n} |\n");
    }
    md += "\n**Cells the thesis failed, with the default controller here:**\n\n";
    for (name, results) in &f.grids {
        for r in results.iter().filter(|r| r.variant == physics && !r.cell.thesis_success) {
            md += &format!("- {name}: {} — {}\n", ex::describe_cell(&r.cell), outcome(r));
        }
    }
    let failing: Vec<String> = f
        .grids
        .iter()
        .flat_map(|(name, results)| results.iter().filter(|r| r.variant == physics && !r.verdicts.thesis.success).map(move |r| format!("- {name}: {} — {}\n", ex::describe_cell(&r.cell), outcome(r))))
        .collect();
    if failing.is_empty() {
        md += "\nEvery cell of tables 4.3–4.6 succeeds with the default controller by the thesis's criterion.\n";
    } else {
        md += "\n**Cells that still fail with the default controller, by the thesis's criterion:**\n\n";
        md += &failing.concat();
    }
    md += "\n**Why the thesis's cells failed, and what changed** (the counterfactual runs of the `ablations` table: one change at a time):\n\n";
    let by = |table: &str, change: &str| f.ablations.iter().find(|a| a.table == table && a.change == change);
    if let (Some(d), Some(off), Some(mu), Some(both)) = (
        by("table-4.4", "default"),
        by("table-4.4", "spin loop off"),
        by("table-4.4", "torsional friction 0.01 m"),
        by("table-4.4", "spin loop off, torsional friction 0.01 m"),
    ) {
        let c = &d.cell;
        let defaults = controller_fmu::control::Params::default().force_closure;
        let moment = c.mass * controller_fmu::control::force_closure::STANDARD_GRAVITY * c.com[1].hypot(c.com[2]);
        md += &format!(
            "- *Centre of mass off the grasp axis (table 4.4).* The two fingertips touch the parcel on the grasp axis, so the only moment \
             they can exert about it is torsional friction, at most μ_t·N per contact. A {} kg parcel with its CoM {} m off the axis \
             needs m g d = {moment:.2} N·m; at μ_t = 0.01 m that takes a squeeze f_i ≥ m g d / μ_t = {:.0} N, against the {:.0} N of eq. 3.4 \
             for the 8 kg squeeze mass. Without the spin loop and at μ_t = 0.01 m the parcel turns between the fingertips until its \
             centre of mass hangs under the axis (it is then placed on another face, or lands on an edge and tips): {}{}. \
             New here: a spin loop holds the parcel's orientation about the grasp axis through torsional friction \
             (a PID on the measured turn, poles at −{} rad/s), and the squeeze follows the moment it asks for \
             (f_i ≥ s·|M|/μ_t, the torsional analogue of eq. 3.4, at most {:.0} N). That alone at μ_t = 0.01 m: {}; \
             the torsional friction alone raised to μ_t = {} m (the scene's new default, a soft fingertip pad): {}; both (default): {}.\n",
            c.mass,
            c.com[1].hypot(c.com[2]),
            moment / 0.01,
            controller_fmu::control::force_closure::required_internal_force(&defaults, 8.0, [0.0; 3]),
            outcome(&both.result),
            if both.result.verdicts.thesis.success && both.result.verdicts.cell.failed("tilted") {
                " — placed by the thesis's criterion (the final position), but set down on another face"
            } else {
                ""
            },
            defaults.spin_bandwidth,
            defaults.max_internal_force,
            outcome(&mu.result),
            defaults.mu_torsion,
            outcome(&off.result),
            outcome(&d.result),
        );
    }
    if let (Some(d), Some(fixed)) = (by("table-4.4", "default"), by("table-4.4", "wrists' target fixed")) {
        md += &format!(
            "- *The wrists level the parcel (table 4.4).* At lift-off the {} kg parcel turns a few degrees between the fingertips \
             before the squeeze has grown to its moment. With the tools' orientation target held fixed, the wrists' servo fights the \
             spin loop's moment and the parcel stays turned; its low edge touches the floor in the carry's descent, and the wrists, \
             loaded with the moment, whip past their velocity limit. New here: the tools' target turns about the grasp axis against \
             the parcel's turn, ψ̇ = −k θ with k = `force_closure.wrist_level_rate` = {} 1/s (integrated, so the vision sensor's noise \
             does not reach the wrists). Target fixed: {}; levelled (default): {}.\n",
            d.cell.mass,
            controller_fmu::control::Params::default().force_closure.wrist_level_rate,
            outcome(&fixed.result),
            outcome(&d.result),
        );
    }
    if let (Some(d), Some(level)) = (by("table-4.6", "default"), by("table-4.6", "grasp line kept level")) {
        md += &format!(
            "- *The fingertips level the parcel (table 4.6).* Each arm's model carries half the estimated payload, but a centre of mass \
             off-centre along the grasp axis loads the nearer fingertip more ({} kg, CoM {} m: a quarter and three quarters). The \
             lighter arm lifts its side, the heavier side hangs, and the parcel pitches about the horizontal axis across the grasp; \
             its low edge meets the floor before the place and stops it short. Feeding each arm its own estimate instead closes a loop \
             through the parcel's pitch, which ran away on a tall parcel of the `thesis` campaign. New here: the line between \
             the fingertips' targets tilts about that axis against the measured pitch, β̇ = −k φ with k = \
             `force_closure.pitch_level_rate` = {} 1/s. Line kept level: {}; levelled (default): {}.\n",
            d.cell.mass,
            d.cell.com[0],
            controller_fmu::control::Params::default().force_closure.pitch_level_rate,
            outcome(&level.result),
            outcome(&d.result),
        );
    }
    let fc = controller_fmu::control::Params::default();
    if let (Some(d), Some(off)) = (by("table-4.3-extended", "default"), by("table-4.3-extended", "slip loop off")) {
        md += &format!(
            "- *Heavier than the squeeze mass (table 4.3 extended).* Eq. 3.4 squeezes for an assumed mass ({} kg; the estimate only \
             starts once the parcel is off the floor), so a heavier parcel slides between the fingertips as they lift. New here: while \
             the parcel slides (slip > {} mm growing faster than {} m/s) the squeeze grows toward the safety factor times itself with \
             a time constant of {} s. {}: without it {}, with it {}.\n",
            fc.squeeze_mass_kg,
            1e3 * fc.force_closure.slip_onset,
            fc.force_closure.slip_speed,
            fc.force_closure.slip_time,
            ex::describe_cell(&d.cell),
            outcome(&off.result),
            outcome(&d.result),
        );
    }
    if !f.mass_limits.is_empty() {
        let limits: Vec<String> = f
            .mass_limits
            .iter()
            .map(|l| format!("{} m: {}", l.size_m, l.first_failure_kg.map_or("none up to the cap".to_string(), |m| format!("{m} kg ({})", l.failure.as_deref().unwrap_or("?")))))
            .collect();
        md += &format!("  First failing mass per size, 2 s trajectory: {} (the thesis: 8 kg for 0.2 m, none up to 8 kg for 0.3 and 0.4 m).\n", limits.join("; "));
    }
    if let (Some(d), Some(far), Some(mid)) = (by("table-4.5", "default"), by("table-4.5", "bases at ±0.9 m"), by("table-4.5", "bases at ±0.82 m")) {
        md += &format!(
            "- *Start off the centre plane (table 4.5).* With the bases at ±0.9 m a parcel at x = 0.2 m is out of arm 1's reach, whatever \
             the chain mode or IK seed (the iiwa reaches 0.42 + 0.40 m from A2 to A6, plus 0.186 m to the fingertip centre): {}. \
             At ±0.82 m it is reached with the arm stretched toward a singularity: {}. The default is now ±{} m, and the controller \
             picks each arm's tool pitch for reach (the configured pitch, else the first of steeper and flatter ones with which every \
             checked pose is solved at least {} rad inside the joint limits and with the task Jacobian's smallest singular value \
             ≥ {}, and of those that keep the durations, one whose carry stays better conditioned): {}.\n",
            outcome(&far.result),
            outcome(&mid.result),
            Scenario::default().scene.base_half_spacing,
            controller_fmu::control::plan::JOINT_LIMIT_MARGIN,
            controller_fmu::control::plan::MIN_SIGMA,
            outcome(&d.result),
        );
    }
    let value = |fig: &str, key: &str| f.figures.iter().find(|n| n.name == fig).and_then(|n| n.values.iter().find(|(k, _, _)| k == key)).map(|v| v.1);
    if let (Some(a), Some(n)) = (value("table-4.2", "adaptive_carry_mse_m2"), value("table-4.2", "non_adaptive_carry_mse_m2")) {
        md += &format!(
            "- *Table 4.2.* Carry MSE adaptive {a:.6} m² (thesis 0.00046 m²), non-adaptive {n:.6} m² (thesis 0.00305 m²): adaptive is \
             {} the thesis's and {} non-adaptive.\n",
            if a < 0.00046 { "below" } else { "NOT below" },
            if n > a { "below" } else { "NOT below" },
        );
    }
    md
}

/// Write the report to `path`, copying the pictures into `figures/` beside it.
///
/// # Errors
/// If the report or a picture cannot be written.
pub fn write_report(path: &Path, sections: &[Section]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let figures = dir.join("figures");
    fs::create_dir_all(&figures).with_context(|| format!("cannot create {}", figures.display()))?;
    let mut md = String::from(
        "# Results: thesis chapter 4, reproduced and extended\n\n\
         Generated by `cargo run --release -- experiment all --report docs/results.md`; every number is from that run \
         (MuJoCo 3.17.0, 240 Hz control, 1/960 s physics). Tables put the thesis's printed result beside ours, \
         with the physics form of eq. 3.4 (÷μ) and the thesis's printed form (×μ, μ = 0.8). Table 4.3 on PyBullet, \
         the thesis's simulator, beside MuJoCo and rapier: [pybullet.md](pybullet.md).\n",
    );
    for s in sections {
        md += &format!("\n## {}\n\n{}\n", s.name, s.body.trim_end());
        for img in &s.images {
            let file = format!("{}-{}", slug(&s.name), img.file_name().and_then(|f| f.to_str()).unwrap_or("figure.png"));
            fs::copy(img, figures.join(&file)).with_context(|| format!("cannot copy {}", img.display()))?;
            let alt = img.file_stem().and_then(|f| f.to_str()).unwrap_or(&s.name);
            md += &format!("\n![{} {alt}](figures/{file})\n", s.name);
        }
    }
    fs::write(path, md).with_context(|| format!("cannot write {}", path.display()))
}

/// `name` as a file name: letters, digits, `.` and `-`, the rest as single dashes.
fn slug(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() || c == '.' {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('-') {
            out.push('-');
        }
    }
    out.trim_matches('-').to_string()
}
