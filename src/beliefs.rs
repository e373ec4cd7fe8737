//! The `limits-and-beliefs` experiment: the cell as a real one would run it. Table 4.3 with
//! the datasheet limits enforced and the controller believing μ = 0.8 while the world's μ is
//! 0.6, 0.8 or 1.0; the default parcel timed `fixed` and `fastest`; the default parcel read
//! through the nominal sensors against the truth.

use std::fs;
use std::path::Path;

use anyhow::{Result, bail};
use controller_fmu::control::TimingMode;
use controller_fmu::control::force_closure::Eq34Form;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::experiments::{Cell, CellResult, TABLE_4_3, Variant, cell_result, cell_scenario, describe_cell, run_scenario, unreachable_result, verdict_mark};
use crate::limits::LimitMode;
use crate::master::{Scenario, Summary};
use crate::plot::{PALETTE, Panel, Series, write_png};
use crate::sensors::{SensorNoise, SensorSpec};

/// The world's sliding friction in the sweep; the controller believes [`BELIEF_MU`] throughout.
pub const WORLD_MU: [f64; 3] = [0.6, 0.8, 1.0];
/// The controller's belief of μ (the working set's nominal pad).
pub const BELIEF_MU: f64 = 0.8;
/// The seed of the nominal sensors' noise.
pub const SENSOR_SEED: u64 = 1;

/// One episode of the default parcel under one setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DefaultRun {
    /// The setting, in words.
    pub setting: String,
    pub summary: Summary,
}

/// What the experiment measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LimitsAndBeliefs {
    /// Table 4.3 at each world μ of [`WORLD_MU`] (outer), in the table's order (inner).
    pub mu_sweep: Vec<(f64, Vec<CellResult>)>,
    /// The default parcel, `fixed` and `fastest` timing.
    pub timing: Vec<DefaultRun>,
    /// The default parcel, sensors off and nominal.
    pub sensors: Vec<DefaultRun>,
}

/// A table-4.3 cell in a world of friction `mu`, limits enforced, the belief left nominal.
fn mu_scenario(c: &Cell, mu: f64) -> Scenario {
    let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
    let mut sc = cell_scenario(c, &v);
    sc.scene.mu = mu;
    sc.limits = LimitMode::Enforce;
    sc
}

/// The default parcel with limits enforced.
fn default_scenario() -> Scenario {
    Scenario { limits: LimitMode::Enforce, ..Scenario::default() }
}

fn run_default(setting: &str, sc: &Scenario) -> Result<DefaultRun> {
    match run_scenario(sc) {
        Ok(e) => Ok(DefaultRun { setting: setting.into(), summary: e.summary }),
        Err(why) => bail!("the default parcel ({setting}): {why}"),
    }
}

/// Run the experiment into `out/limits-and-beliefs/` and return its Markdown.
///
/// # Errors
/// If the default parcel cannot run or the output cannot be written.
pub fn run_limits_and_beliefs(out: &Path) -> Result<(String, LimitsAndBeliefs)> {
    let dir = out.join("limits-and-beliefs");
    fs::create_dir_all(&dir)?;
    let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
    let jobs: Vec<(f64, usize, Cell)> = WORLD_MU.iter().flat_map(|&mu| TABLE_4_3.iter().enumerate().map(move |(i, c)| (mu, i, *c))).collect();
    let results: Vec<(f64, CellResult)> = jobs
        .par_iter()
        .map(|&(mu, i, c)| {
            let sc = mu_scenario(&c, mu);
            debug_assert_eq!(sc.controller.force_closure.mu, BELIEF_MU);
            let r = match run_scenario(&sc) {
                Ok(e) => cell_result(i, &c, &v, &e),
                Err(why) => unreachable_result(i, &c, &v, &why),
            };
            (mu, r)
        })
        .collect();
    let mu_sweep = WORLD_MU.iter().map(|&mu| (mu, results.iter().filter(|(m, _)| *m == mu).map(|(_, r)| r.clone()).collect())).collect();
    let fastest = {
        let mut sc = default_scenario();
        sc.controller.trajectory.timing = TimingMode::Fastest;
        sc
    };
    let fixed = run_default("timing = fixed (2 s carry)", &default_scenario())?;
    // The same episode is the sensors' noise-free reference.
    let truth = DefaultRun { setting: "sensors off (the truth)".into(), summary: fixed.summary.clone() };
    let timing = vec![fixed, run_default("timing = fastest", &fastest)?];
    let mut nominal = Scenario { sensors: SensorSpec::named(SensorNoise::Nominal, SENSOR_SEED), ..default_scenario() };
    let untuned = nominal.clone();
    nominal.controller.perception = SensorNoise::Nominal.perception();
    let sensors = vec![
        truth,
        run_default(&format!("sensors nominal, seed {SENSOR_SEED}, observer tuned for them"), &nominal)?,
        run_default(&format!("sensors nominal, seed {SENSOR_SEED}, observer off (the input as it is)"), &untuned)?,
    ];
    let found = LimitsAndBeliefs { mu_sweep, timing, sensors };
    let header =
        "world_mu,belief_mu,mass_kg,size_m,success,failure,final_error_m,carry_mse_m2,mass_estimate_kg,max_slip_m,max_internal_force_n,max_velocity_ratio";
    let md = markdown(&found);
    crate::record::write_results(&dir, header, sweep_rows(&found), &found, md.clone())?;
    write_png(&dir.join("mu_sweep.png"), &[mu_panel(&found)])?;
    Ok((md, found))
}

/// One CSV row per cell and world μ.
fn sweep_rows(f: &LimitsAndBeliefs) -> impl Iterator<Item = Vec<String>> + '_ {
    f.mu_sweep.iter().flat_map(|(mu, rs)| {
        rs.iter().map(move |r| {
            crate::csv_fields![
                mu,
                BELIEF_MU,
                r.cell.mass,
                r.cell.size,
                r.success,
                r.failure.as_deref().unwrap_or(""),
                r.final_position_error_m,
                r.position_mse_m2,
                r.mass_estimate_kg,
                r.max_slip_m,
                r.max_internal_force_n,
                r.max_velocity_ratio.unwrap_or(f64::NAN)
            ]
        })
    })
}

/// The final placement error of each placed cell at each world μ.
fn mu_panel(f: &LimitsAndBeliefs) -> Panel<'static> {
    const LABELS: [&str; 3] = ["world μ 0.6", "world μ 0.8", "world μ 1.0"];
    let series = f
        .mu_sweep
        .iter()
        .zip(LABELS)
        .enumerate()
        .map(|(k, ((_, rs), label))| Series {
            label,
            points: rs.iter().filter(|r| r.success).map(|r| ((r.index + 1) as f64, 1e3 * r.final_position_error_m)).collect(),
            color: PALETTE[k],
            dashed: false,
        })
        .collect();
    Panel {
        title: "table 4.3, limits enforced, belief μ 0.8: final error of the placed cells",
        x_label: "cell (row of table 4.3)",
        y_label: "error (mm)",
        series,
    }
}

fn markdown(f: &LimitsAndBeliefs) -> String {
    let mut md = format!(
        "Generated with the rest of this report. Every episode here runs with the datasheet limits enforced (a joint past its \
         velocity limit stops it: `velocity_limit`), is judged by the cell's criterion, and uses eq. 3.4's physics form, adaptive.\n\n\
         **Table 4.3 with the controller's belief μ = {BELIEF_MU} and the world's μ at {}.** The squeeze is sized by the belief \
         (eq. 3.4 ÷ μ̂), so a world below it holds with less margin than the controller thinks, and one above it with more.\n\n\
         | mass (kg) | size (m) | thesis |",
        WORLD_MU.map(|m| format!("{m:.1}")).join(", ")
    );
    for (mu, _) in &f.mu_sweep {
        md += &format!(" world μ {mu:.1} |");
    }
    md += "\n|---|---|---|";
    md += &"---|".repeat(f.mu_sweep.len());
    md += "\n";
    for (i, c) in TABLE_4_3.iter().enumerate() {
        md += &format!("| {} | {} | {} |", c.mass, c.size, if c.thesis_success { "✓" } else { "✗" });
        for (_, rs) in &f.mu_sweep {
            md += &format!(" {} |", rs.iter().find(|r| r.index == i).map_or("–".into(), |r| verdict_mark(r, crate::criterion::Criterion::Cell)));
        }
        md += "\n";
    }
    md += "| **successes** | | |";
    for (_, rs) in &f.mu_sweep {
        md += &format!(" **{}/{}** |", rs.iter().filter(|r| r.success).count(), rs.len());
    }
    md += "\n\n";
    for (mu, rs) in &f.mu_sweep {
        let placed: Vec<&CellResult> = rs.iter().filter(|r| r.success).collect();
        let worst = placed.iter().map(|r| r.final_position_error_m).fold(0.0, f64::max);
        let squeeze = rs.iter().map(|r| r.max_internal_force_n).filter(|x| x.is_finite()).fold(0.0, f64::max);
        md += &format!("- world μ {mu:.1}: {}/{} placed, worst placement {:.1} mm, largest squeeze {squeeze:.0} N", placed.len(), rs.len(), 1e3 * worst);
        let failed: Vec<String> =
            rs.iter().filter(|r| !r.success).map(|r| format!("{} ({})", describe_cell(&r.cell), r.failure.as_deref().unwrap_or("?"))).collect();
        if failed.is_empty() {
            md += ".\n";
        } else {
            md += &format!("; failed: {}.\n", failed.join("; "));
        }
    }
    md += "\n**The default parcel (5 kg, 0.2 m, CoM centred) timed both ways:**\n\n";
    md += &default_table(&f.timing);
    md += "\n**The default parcel through the nominal sensors** (2 mm and 1° white noise on the pose, 30 Hz, 2 control steps \
           of latency, 1 N on the fingertip forces) against the truth, fixed timing. The controller's pose observer \
           (`controller_fmu/src/control/observer.rs`, `[controller.perception]`) low-passes each sample and, while the parcel \
           is held, follows it in the fingertips' frame with the latency compensated; without it the spin and slip loops \
           difference the held, late samples:\n\n";
    md += &default_table(&f.sensors);
    md
}

fn default_table(runs: &[DefaultRun]) -> String {
    let mut md = String::from(
        "| setting | cell's criterion | final error (mm) | carry MSE (m²) | m̂ (kg) | carry (s) | cycle (s) | picks per hour | largest |q̇|/limit |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for r in runs {
        let s = &r.summary;
        let verdict = if s.success { "✓".to_string() } else { format!("✗ {}", s.failure.as_deref().unwrap_or("?")) };
        let ratio = s.max_velocity_ratio();
        let opt = |x: Option<f64>, digits: usize| x.map_or("–".to_string(), |x| format!("{x:.digits$}"));
        md += &format!(
            "| {} | {verdict} | {:.1} | {:.2e} | {:.3} | {:.3} | {} | {} | {ratio:.3} |\n",
            r.setting,
            1e3 * s.final_position_error_m,
            s.position_mse_m2,
            s.mass_estimate_kg,
            s.trajectory_duration_s,
            opt(s.cycle_time_s, 2),
            opt(s.picks_per_hour, 0)
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sweep_changes_the_world_and_keeps_the_belief() {
        let c = TABLE_4_3[0];
        for mu in WORLD_MU {
            let sc = mu_scenario(&c, mu);
            assert_eq!(sc.scene.mu, mu);
            assert_eq!(sc.controller.force_closure.mu, BELIEF_MU);
            assert_eq!(sc.limits, LimitMode::Enforce);
        }
    }
}
