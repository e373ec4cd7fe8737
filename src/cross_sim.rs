//! Cross-simulator validation: the same scenarios, with the same controller and the
//! same parameters, on MuJoCo and on rapier, side by side.
//!
//! * the table 4.3 grid (mass × size, both forms of eq. 3.4), MuJoCo against rapier;
//! * the 5 kg / 0.2 m / 2 s case of fig. 4.2 (non-adaptive), with a picture overlaying both
//!   plants' parcel trajectories and squeeze forces;
//! * table 4.4 (CoM displaced by a quarter of the parcel) on MuJoCo, rapier, and rapier with
//!   bare point contacts (no torsional friction), to measure what spin friction holds.
//!
//! Writes `results.csv`, `results.json`, `table.md` and `fig-4.2-overlay.png` into
//! `out/cross-sim/`.

use std::fs;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use controller_fmu::control::Phase;
use controller_fmu::control::force_closure::Eq34Form;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::experiments::{Cell, TABLE_4_3, TABLE_4_4, Variant, cell_scenario, run_scenario_on};
use crate::master::{Episode, Sample};
use crate::plants::PlantKind;
use crate::plot::{PALETTE, Panel, Series, write_png};

/// The name of the experiment (and its output folder).
pub const NAME: &str = "cross-sim";

/// One scenario of the comparison.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Case {
    /// `table-4.3`, `fig-4.2` or `table-4.4`.
    pub group: &'static str,
    pub cell: Cell,
    pub variant: Variant,
}

/// One plant's headline numbers for a case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantResult {
    pub plant: PlantKind,
    pub success: bool,
    /// `null` on success; the failure reason, or `unreachable: …` / `plant: …` when the
    /// episode could not run.
    pub failure: Option<String>,
    pub final_position_error_m: f64,
    pub position_mse_m2: f64,
    pub mass_estimate_kg: f64,
    pub max_slip_m: f64,
    /// Largest fingertip normal force of either arm over the episode, N (in rapier this is
    /// the impact at first touch: a rigid contact's impulse over one substep).
    pub peak_squeeze_force_n: f64,
    /// Largest fingertip normal force of either arm during the carry, N.
    pub carry_peak_force_n: f64,
    /// Largest tilt of the parcel from upright during the carry, degrees.
    pub max_carry_tilt_deg: f64,
}

/// A case and its results, one per plant (the reference, MuJoCo, first).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    pub case: Case,
    pub results: Vec<PlantResult>,
}

/// The cases: table 4.3 × both forms of eq. 3.4, the fig. 4.2 case, table 4.4 (physics form).
pub fn cases() -> Vec<(Case, Vec<PlantKind>)> {
    let mut v = Vec::new();
    for variant in Variant::GRID {
        for cell in TABLE_4_3 {
            v.push((Case { group: "table-4.3", cell, variant }, PlantKind::BOTH.to_vec()));
        }
    }
    v.push((fig_4_2_case(), vec![PlantKind::Mujoco, PlantKind::Rapier, PlantKind::RapierPoint]));
    for cell in TABLE_4_4 {
        let variant = Variant { eq34: Eq34Form::Physics, adaptive: true };
        v.push((Case { group: "table-4.4", cell, variant }, vec![PlantKind::Mujoco, PlantKind::Rapier, PlantKind::RapierPoint]));
    }
    v
}

/// Fig. 4.2's case: 5 kg, 0.2 m cube, 2 s trajectory, non-adaptive (as `figures`' fig-4.2).
pub fn fig_4_2_case() -> Case {
    let cell = Cell { mass: 5.0, size: 0.2, com: [0.0; 3], start_x: 0.0, duration: 2.0, thesis_success: true };
    Case { group: "fig-4.2", cell, variant: Variant { eq34: Eq34Form::Physics, adaptive: false } }
}

/// Tilt of a unit quaternion `[w, x, y, z]` from upright (the angle between its z axis and the
/// world's), degrees.
fn tilt_deg(q: &[f64; 4]) -> f64 {
    let [_, x, y, _] = *q;
    let zz = 1.0 - 2.0 * (x * x + y * y);
    zz.clamp(-1.0, 1.0).acos().to_degrees()
}

/// The headline numbers of one episode on `plant`.
pub fn plant_result(plant: PlantKind, e: &Episode) -> PlantResult {
    let s = &e.summary;
    PlantResult {
        plant,
        success: s.success,
        failure: s.failure.clone(),
        final_position_error_m: s.final_position_error_m,
        position_mse_m2: s.position_mse_m2,
        mass_estimate_kg: s.mass_estimate_kg,
        max_slip_m: s.max_slip_m,
        peak_squeeze_force_n: e.samples.iter().flat_map(|x| x.inputs.normal_force).fold(0.0, f64::max),
        carry_peak_force_n: e
            .samples
            .iter()
            .filter(|x| x.outputs.phase == Phase::Carry)
            .flat_map(|x| x.inputs.normal_force)
            .fold(0.0, f64::max),
        max_carry_tilt_deg: e
            .samples
            .iter()
            .filter(|x| x.outputs.phase == Phase::Carry)
            .map(|x| tilt_deg(&x.inputs.parcel_quat))
            .fold(0.0, f64::max),
    }
}

fn run_case(case: &Case, plant: PlantKind) -> (PlantResult, Option<Episode>) {
    let sc = cell_scenario(&case.cell, &case.variant);
    match run_scenario_on(plant, &sc) {
        Ok(e) => (plant_result(plant, &e), Some(e)),
        Err(why) => (
            PlantResult {
                plant,
                success: false,
                failure: Some(format!("unreachable: {why}")),
                final_position_error_m: f64::NAN,
                position_mse_m2: f64::NAN,
                mass_estimate_kg: f64::NAN,
                max_slip_m: f64::NAN,
                peak_squeeze_force_n: f64::NAN,
                carry_peak_force_n: f64::NAN,
                max_carry_tilt_deg: f64::NAN,
            },
            None,
        ),
    }
}

/// Runs `cases` (each on its plants) with `jobs` parallel episodes into `out/cross-sim/`; the
/// fig. 4.2 case, if present, also draws the overlay picture. Returns the rows in case order.
///
/// # Errors
/// If the output cannot be written.
pub fn run(cases: &[(Case, Vec<PlantKind>)], out: &Path, jobs: usize) -> Result<Vec<Row>> {
    let dir = out.join(NAME);
    fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let todo: Vec<(usize, PlantKind)> = cases.iter().enumerate().flat_map(|(i, (_, ps))| ps.iter().map(move |p| (i, *p))).collect();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
    let fig = fig_4_2_case();
    let done: Vec<(usize, PlantResult, Option<Episode>)> = pool.install(|| {
        todo.par_iter()
            .map(|&(i, p)| {
                let (r, e) = run_case(&cases[i].0, p);
                // Keep the fig. 4.2 episodes for the picture, drop the rest.
                (i, r, e.filter(|_| cases[i].0 == fig))
            })
            .collect()
    });
    let mut rows: Vec<Row> = cases.iter().map(|(c, _)| Row { case: *c, results: Vec::new() }).collect();
    let mut overlay: Vec<(PlantKind, Episode)> = Vec::new();
    for (i, r, e) in done {
        if let Some(e) = e {
            overlay.push((r.plant, e));
        }
        rows[i].results.push(r);
    }
    if !overlay.is_empty() {
        overlay.sort_by_key(|(p, _)| *p);
        write_png(&dir.join("fig-4.2-overlay.png"), &overlay_panels(&overlay))?;
    }
    write_reports(&dir, &rows)?;
    Ok(rows)
}

fn overlay_panels(eps: &[(PlantKind, Episode)]) -> Vec<Panel<'static>> {
    fn line(label: &'static str, k: usize, dashed: bool, samples: &[Sample], f: impl Fn(&Sample) -> f64) -> Series<'static> {
        Series { label, points: samples.iter().map(|s| (s.inputs.time, f(s))).collect(), color: PALETTE[k % PALETTE.len()], dashed }
    }
    let label = |p: PlantKind, what: &str| -> &'static str {
        // A handful of fixed labels; leaking them keeps `Series` borrow-free.
        Box::leak(format!("{p} {what}").into_boxed_str())
    };
    let mut panels: Vec<Panel<'static>> = ["parcel y (transport)", "parcel z (lift)"]
        .into_iter()
        .enumerate()
        .map(|(k, title)| {
            let axis = k + 1;
            let mut series: Vec<Series> =
                eps.iter().enumerate().map(|(i, (p, e))| line(label(*p, "actual"), i, false, &e.samples, move |s| s.inputs.parcel_position[axis])).collect();
            series.push(line("desired", 3, true, &eps[0].1.samples, move |s| s.outputs.parcel_desired[axis]));
            Panel { title, x_label: "time (s)", y_label: ["y (m)", "z (m)"][k], series }
        })
        .collect();
    for arm in 0..2 {
        let mut series: Vec<Series> = eps
            .iter()
            .enumerate()
            .map(|(i, (p, e))| line(label(*p, "measured"), i, false, &e.samples, move |s| s.inputs.normal_force[arm]))
            .collect();
        series.push(line("desired (mujoco run)", 3, true, &eps[0].1.samples, move |s| s.outputs.force_desired[arm]));
        panels.push(Panel { title: ["arm 1 squeeze force", "arm 2 squeeze force"][arm], x_label: "time (s)", y_label: "force (N)", series });
    }
    panels
}

fn write_reports(dir: &Path, rows: &[Row]) -> Result<()> {
    let header = "group,variant,mass_kg,size_m,com_x,com_y,com_z,duration_s,plant,success,failure,final_error_m,carry_mse_m2,mass_estimate_kg,max_slip_m,peak_squeeze_force_n,carry_peak_force_n,max_carry_tilt_deg";
    let lines = rows.iter().flat_map(|row| {
        let c = &row.case.cell;
        row.results.iter().map(move |r| {
            crate::csv_fields![
                row.case.group,
                variant_name(&row.case.variant),
                c.mass,
                c.size,
                c.com[0],
                c.com[1],
                c.com[2],
                c.duration,
                r.plant,
                r.success,
                r.failure.as_deref().unwrap_or(""),
                r.final_position_error_m,
                r.position_mse_m2,
                r.mass_estimate_kg,
                r.max_slip_m,
                r.peak_squeeze_force_n,
                r.carry_peak_force_n,
                r.max_carry_tilt_deg
            ]
        })
    });
    crate::record::write_results(dir, header, lines, &rows, markdown(rows))
}

fn variant_name(v: &Variant) -> &'static str {
    match (v.eq34, v.adaptive) {
        (Eq34Form::Physics, true) => "eq34=physics",
        (Eq34Form::Thesis, true) => "eq34=thesis",
        (Eq34Form::Physics, false) => "eq34=physics,non-adaptive",
        (Eq34Form::Thesis, false) => "eq34=thesis,non-adaptive",
    }
}

fn outcome(r: &PlantResult) -> String {
    if r.success {
        format!("✓ {:.1} mm", 1e3 * r.final_position_error_m)
    } else {
        match r.failure.as_deref() {
            Some(f) if f.starts_with("unreachable") => "✗ out of reach".into(),
            Some(f) => format!("✗ {f}"),
            None => "✗ ?".into(),
        }
    }
}

fn num(v: f64, scale: f64, digits: usize) -> String {
    if v.is_finite() { format!("{:.*}", digits, v * scale) } else { "–".into() }
}

/// The comparison as Markdown: per group a table with each plant's outcome and numbers and
/// their differences from MuJoCo, the success counts, and every disagreement in success listed.
pub fn markdown(rows: &[Row]) -> String {
    let mut md = String::new();
    let mut groups: Vec<&str> = rows.iter().map(|r| r.case.group).collect();
    groups.dedup();
    for group in groups {
        let rows: Vec<&Row> = rows.iter().filter(|r| r.case.group == group).collect();
        let plants: Vec<PlantKind> = rows[0].results.iter().map(|r| r.plant).collect::<std::collections::BTreeSet<_>>().into_iter().collect();
        md += &format!("\n**{group}** ({} cases; Δ = plant − mujoco)\n\n", rows.len());
        md += "| variant | mass (kg) | size (m) | CoM (m) |";
        for p in &plants {
            md += &format!(" {p} |");
        }
        md += " carry MSE (mm²) | m̂ (kg) | max slip (mm) | peak squeeze (N) | carry peak (N) | carry tilt (°) | Δ final (mm) | Δm̂ (%) |\n|---|---|---|---|";
        md += &"---|".repeat(plants.len() + 8);
        md += "\n";
        let by = |row: &Row, p: PlantKind| row.results.iter().find(|r| r.plant == p).cloned();
        for row in &rows {
            let c = &row.case.cell;
            md += &format!("| {} | {} | {} | ({}, {}, {}) |", variant_name(&row.case.variant), c.mass, c.size, c.com[0], c.com[1], c.com[2]);
            let rs: Vec<Option<PlantResult>> = plants.iter().map(|p| by(row, *p)).collect();
            for r in &rs {
                md += &format!(" {} |", r.as_ref().map_or("–".into(), outcome));
            }
            let join = |f: &dyn Fn(&PlantResult) -> String| rs.iter().map(|r| r.as_ref().map_or("–".into(), f)).collect::<Vec<_>>().join(" / ");
            md += &format!(
                " {} | {} | {} | {} | {} | {} |",
                join(&|r| num(r.position_mse_m2, 1e6, 1)),
                join(&|r| num(r.mass_estimate_kg, 1.0, 3)),
                join(&|r| num(r.max_slip_m, 1e3, 1)),
                join(&|r| num(r.peak_squeeze_force_n, 1.0, 0)),
                join(&|r| num(r.carry_peak_force_n, 1.0, 1)),
                join(&|r| num(r.max_carry_tilt_deg, 1.0, 1)),
            );
            let reference = rs[0].as_ref();
            let diff = |f: &dyn Fn(&PlantResult, &PlantResult) -> String| {
                rs[1..].iter().map(|r| match (reference, r) {
                    (Some(a), Some(b)) => f(a, b),
                    _ => "–".into(),
                }).collect::<Vec<_>>().join(" / ")
            };
            md += &format!(
                " {} | {} |\n",
                diff(&|a, b| num(b.final_position_error_m - a.final_position_error_m, 1e3, 1)),
                diff(&|a, b| num((b.mass_estimate_kg - a.mass_estimate_kg) / a.mass_estimate_kg, 100.0, 1)),
            );
        }
        md += "| **successes** | | | |";
        for p in &plants {
            let n = rows.iter().filter(|r| by(r, *p).is_some_and(|x| x.success)).count();
            md += &format!(" **{n}/{}** |", rows.len());
        }
        md += &" |".repeat(8);
        md += "\n";
        let disagreements: Vec<String> = rows
            .iter()
            .filter_map(|row| {
                let rs: Vec<&PlantResult> = row.results.iter().filter(|r| r.plant != PlantKind::RapierPoint).collect();
                let first = rs.first()?;
                if rs.iter().all(|r| r.success == first.success) {
                    return None;
                }
                let c = &row.case.cell;
                let what: Vec<String> = rs.iter().map(|r| format!("{} {}", r.plant, outcome(r))).collect();
                Some(format!("- {} kg, {} m, CoM ({}, {}, {}), {}: {}", c.mass, c.size, c.com[0], c.com[1], c.com[2], variant_name(&row.case.variant), what.join(", ")))
            })
            .collect();
        if disagreements.is_empty() {
            md += "\nMuJoCo and rapier agree on success in every case.\n";
        } else {
            md += &format!("\nDisagreements in success between MuJoCo and rapier ({}):\n\n{}\n", disagreements.len(), disagreements.join("\n"));
        }
    }
    md
}

/// What the report says about the comparison besides the generated tables: the setup, the
/// physics sanity check, the timing, and why the plants disagree where they do. The numbers
/// quoted are from the tests and benches named beside them (timings vary by machine, so they
/// are not measured during the report run, which stays deterministic).
pub const PREAMBLE: &str = "\
The same controller, with the same parameters, on a second, independent engine: rapier3d-f64 0.36 \
(`rapier_plant`), built from the same `models/iiwa14.urdf` (reduced-coordinate multibodies; joint torques applied \
as equal and opposite link torques about the joint axis; no self-contacts; fingertip friction μ, floor friction from \
the scene). `--plant rapier` runs any episode on it.

* **Physics sanity (open loop, free arms, 1 s).** Torques recorded on MuJoCo and played open loop on both \
plants (`rapier_plant/tests/physics.rs`): the fingertip kinematics agree to 2e-15 m; the joint trajectories, \
moving up to 0.43 rad, differ by at most 5.6e-2 rad over 1 s (1.4e-3 rad over the first 0.5 s). The difference is \
discretisation error: it halves exactly when the timestep halves (2.8e-2 rad at 1/1920 s; both integrators, MuJoCo's \
implicitfast and rapier's semi-implicit Euler, are first order), rapier's solver iterations barely change it, and it \
grows late because the open-loop arm under gravity compensation is only neutrally stable. (rapier's default joint \
damping of 0.1 N·m·s/rad is switched off: the URDF has none.)
* **Torsional friction.** rapier's contacts are points: nothing resists the parcel spinning about the line through \
the two fingertip contacts, and the controller's spin loop acts through exactly that friction. `rapier` therefore \
emulates MuJoCo's condim-6 spin friction law (torque ≤ `torsional_friction` × normal force, the scene's value, \
0.02 m by default) with a capped velocity motor about the contact normal, solved implicitly with the contacts; \
`rapier-point` is rapier without it. The *rapier-point* columns below measure what it holds: with the CoM \
displaced along y or z, gravity has a moment m g d about the squeeze axis (3.7–5.2 N·m at d = 0.075 m) that only \
spin friction can resist; without it those parcels swing or turn over (column *carry tilt*, up to about 180°) and \
most of their cells miss the place or slip, while −z hangs like a pendulum and ±x lies on the squeeze axis (small \
tilts on every plant). Even the centred fig. 4.2 parcel tilts several times more on bare point contacts.
* **Squeeze force.** Through the carry both plants measure about the commanded force; rapier's trace has short \
spikes at first touch, lift-off and touch-down, where its rigid contacts take up load within a substep (MuJoCo's \
are soft), so its episode and carry peaks are higher (columns *peak squeeze* and *carry peak*). rapier's contact \
recycling (reusing a manifold's frozen anchors while the bodies move little) is switched off: with it, the \
fingertips sliding past the parcel's top edges in the pregrasp met a phantom contact of about 370 N for one substep \
at a true gap of 4 mm.
* **Disagreements in success.** With this report's controller the two plants (MuJoCo and rapier with spin \
friction) agree on success in every case of the tables below. With the controller before the spin and slip loops \
they disagreed on five cells, for reasons worth keeping: table 4.3's 7 kg cells under the printed eq. 3.4, where \
×μ squeezes μ² = 0.64 times too little, so friction carries only 2μN = s μ² m g = 0.96 m g and the parcel crept \
down by 30–31 mm in MuJoCo and 24–28 mm in rapier, either side of the 30 mm failure threshold (the same physics, a \
marginal case); and table 4.4's 6 and 7 kg ±y cells, where the parcel swung to 93–134° in both plants and then \
slid 30 mm along MuJoCo's fingertips but 6–11 mm along rapier's, most likely because MuJoCo's elliptic condim-6 \
cone couples spin and slide while the emulation caps spin friction separately from rapier's Coulomb cone.
* **Cost** (criterion, `cargo bench -p rapier_plant`, one 1/960 s step of the whole scene, one core of a shared \
2-core machine, so the absolute numbers vary with its load; the ratio does not): MuJoCo 17 µs, rapier 117 µs per \
step (6.8×; the parcel resting, arms still). A whole 7 s episode takes about 0.25 s on MuJoCo and 2.7 s on rapier.
";

/// The whole experiment with the default cases; returns the report section (Markdown).
///
/// # Errors
/// If the output cannot be written, or no fig. 4.2 picture was drawn.
pub fn run_all(out: &Path, jobs: usize) -> Result<String> {
    let rows = run(&cases(), out, jobs)?;
    if !out.join(NAME).join("fig-4.2-overlay.png").is_file() {
        return Err(anyhow!("the fig. 4.2 overlay was not drawn"));
    }
    Ok(format!("{PREAMBLE}{}", markdown(&rows)))
}
