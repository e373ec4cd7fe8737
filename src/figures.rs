//! The thesis's chapter 4 figures (4.2–4.11) and tables 4.1–4.2 as experiments: each runs its
//! episodes, writes the numbers as CSV and JSON, and draws the figure as a PNG.

use std::fs;
use std::path::Path;

use anyhow::{Result, anyhow};
use controller_fmu::control::Phase;
use serde::Serialize;

use crate::experiments::{Cell, Variant, cell_scenario, run_scenario};
use crate::master::{Episode, Sample, Scenario};
use crate::plot::{PALETTE, Panel, Series, write_png};
use controller_fmu::control::force_closure::Eq34Form;

/// The figure experiments, by name.
pub const FIGURES: [&str; 7] = ["fig-4.2", "fig-4.3", "fig-4.4-4.5", "fig-4.6-4.7", "table-4.1", "fig-4.9", "table-4.2"];

fn scenario(mass: f64, duration: f64, adaptive: bool) -> Scenario {
    let c = Cell { mass, size: 0.2, com: [0.0; 3], start_x: 0.0, duration, thesis_success: true };
    cell_scenario(&c, &Variant { eq34: Eq34Form::Physics, adaptive })
}

fn episode(sc: &Scenario) -> Result<Episode> {
    run_scenario(sc).map_err(|e| anyhow!(e))
}

fn series(label: &'static str, k: usize, dashed: bool, samples: &[Sample], f: impl Fn(&Sample) -> f64) -> Series<'static> {
    Series { label, points: samples.iter().map(|s| (s.inputs.time, f(s))).collect(), color: PALETTE[k % PALETTE.len()], dashed }
}

fn tracking_panels(samples: &[Sample]) -> Vec<Panel<'static>> {
    (0..3)
        .map(|k| Panel {
            title: ["parcel x", "parcel y", "parcel z"][k],
            x_label: "time (s)",
            y_label: ["x (m)", "y (m)", "z (m)"][k],
            series: vec![
                series("actual", 0, false, samples, move |s| s.inputs.parcel_position[k]),
                series("desired", 1, true, samples, move |s| s.outputs.parcel_desired[k]),
            ],
        })
        .collect()
}

/// What a figure experiment reports besides its picture.
#[derive(Debug, Serialize)]
pub struct FigureNumbers {
    pub name: String,
    /// Named scalar results, with the thesis's value where it printed one.
    pub values: Vec<(String, f64, Option<f64>)>,
}

/// Run figure experiment `name` into `out/name/`.
///
/// # Errors
/// For an unknown name, an episode that cannot run, or output that cannot be written.
pub fn run_figure(name: &str, out: &Path) -> Result<FigureNumbers> {
    let dir = out.join(name);
    fs::create_dir_all(&dir)?;
    let mut values: Vec<(String, f64, Option<f64>)> = Vec::new();
    match name {
        "fig-4.2" | "fig-4.3" => {
            let mut sc = scenario(5.0, 2.0, false);
            if name == "fig-4.3" {
                sc.controller.trajectory.sine_x_amplitude = 0.03;
            }
            let e = episode(&sc)?;
            values.push(("carry_mse_m2".into(), e.summary.position_mse_m2, (name == "fig-4.2").then_some(0.00305)));
            values.push(("final_error_m".into(), e.summary.final_position_error_m, None));
            write_png(&dir.join("tracking.png"), &tracking_panels(&e.samples))?;
        }
        "fig-4.4-4.5" => {
            let mut panels = Vec::new();
            for (k, kfi) in [(0usize, 1.0), (1, 20.0)] {
                let mut sc = scenario(5.0, 2.0, true);
                sc.controller.trajectory.sine_x_amplitude = 0.03;
                sc.controller.hybrid.kfi = kfi;
                let e = episode(&sc)?;
                let carry: Vec<&Sample> = e.samples.iter().filter(|s| s.outputs.phase == Phase::Carry).collect();
                let err = carry.iter().map(|s| (s.inputs.normal_force[0] - s.outputs.force_desired[0]).abs()).fold(0.0, f64::max);
                values.push((format!("kfi_{kfi}_max_force_error_n"), err, None));
                panels.push(Panel {
                    title: ["arm 1 push force, K_fi = 1 (fig. 4.4)", "arm 1 push force, K_fi = 20 (fig. 4.5)"][k],
                    x_label: "time (s)",
                    y_label: "force (N)",
                    series: vec![
                        series("measured", 0, false, &e.samples, |s| s.inputs.normal_force[0]),
                        series("desired", 1, true, &e.samples, |s| s.outputs.force_desired[0]),
                    ],
                });
            }
            write_png(&dir.join("force_tracking.png"), &panels)?;
        }
        "fig-4.6-4.7" | "table-4.2" => {
            // Feedforward and feedback torques per joint (thesis joints 1–6 = A1, A2, A4–A7).
            let cases: Vec<(f64, bool, &str)> = if name == "fig-4.6-4.7" {
                vec![(1.0, false, "1kg_non_adaptive"), (5.0, false, "5kg_non_adaptive")]
            } else {
                vec![(5.0, false, "non_adaptive"), (5.0, true, "adaptive")]
            };
            for (mass, adaptive, tag) in cases {
                let e = episode(&scenario(mass, 2.0, adaptive))?;
                if name == "table-4.2" {
                    let thesis = if adaptive { 0.00046 } else { 0.00305 };
                    values.push((format!("{tag}_carry_mse_m2"), e.summary.position_mse_m2, Some(thesis)));
                }
                let fb_rms = rms_feedback(&e);
                values.push((format!("{tag}_feedback_rms_nm"), fb_rms, None));
                let joints = [0usize, 1, 3, 4, 5, 6];
                let panels: Vec<Panel> = joints
                    .iter()
                    .map(|&j| Panel {
                        title: ["A1", "A2", "A3", "A4", "A5", "A6", "A7"][j],
                        x_label: "time (s)",
                        y_label: "torque (N·m)",
                        series: vec![
                            series("feedforward", 0, false, &e.samples, move |s| s.outputs.tau_feedforward[0][j]),
                            series("feedback", 1, false, &e.samples, move |s| s.outputs.tau_feedback[0][j]),
                        ],
                    })
                    .collect();
                write_png(&dir.join(format!("torques_{tag}.png")), &panels)?;
                if name == "table-4.2" {
                    write_png(&dir.join(format!("tracking_{tag}.png")), &tracking_panels(&e.samples))?;
                }
            }
        }
        "table-4.1" => {
            // Per-joint mass estimates of one arm, 4 kg parcel (each arm carries 2 kg).
            let e = episode(&scenario(4.0, 2.0, true))?;
            let lifted: Vec<&Sample> = e
                .samples
                .iter()
                .filter(|s| s.outputs.phase == Phase::Carry && s.inputs.parcel_position[2] > 0.11)
                .collect();
            let thesis = [Some(-1.003), Some(1.998), None, Some(2.031), Some(2.964), Some(2.633), Some(-2.853e12)];
            for j in 0..7 {
                let xs: Vec<f64> = lifted.iter().map(|s| s.outputs.mass_estimate_joint[0][j]).filter(|v| v.is_finite()).collect();
                let mean = xs.iter().sum::<f64>() / xs.len().max(1) as f64;
                let mse = xs.iter().map(|v| (v - 2.0).powi(2)).sum::<f64>() / xs.len().max(1) as f64;
                values.push((format!("A{}_mean_kg", j + 1), mean, thesis[j]));
                values.push((format!("A{}_mse_kg2", j + 1), mse, None));
            }
            let panel = Panel {
                title: "arm 1 per-joint mass estimates, 4 kg parcel (fig. 4.8)",
                x_label: "time (s)",
                y_label: "estimated mass (kg)",
                series: [(1usize, "A2"), (3, "A4"), (4, "A5"), (5, "A6")]
                    .iter()
                    .enumerate()
                    .map(|(k, &(j, label))| Series {
                        label,
                        points: lifted.iter().map(|s| (s.inputs.time, s.outputs.mass_estimate_joint[0][j].clamp(-2.0, 6.0))).collect(),
                        color: PALETTE[k],
                        dashed: false,
                    })
                    .collect(),
            };
            write_png(&dir.join("per_joint_estimates.png"), &[panel])?;
        }
        "fig-4.9" => {
            let mut panels = Vec::new();
            for (k, duration) in [(0usize, 4.0), (1, 2.0)] {
                let e = episode(&scenario(4.0, duration, true))?;
                values.push((format!("{duration}s_mass_estimate_kg"), e.summary.mass_estimate_kg, None));
                panels.push(Panel {
                    title: ["mass estimate, 4 s trajectory, 4 kg parcel", "mass estimate, 2 s trajectory, 4 kg parcel"][k],
                    x_label: "time (s)",
                    y_label: "estimated mass (kg)",
                    series: vec![
                        series("estimate", 0, false, &e.samples, |s| s.outputs.mass_estimate),
                        series("true", 1, true, &e.samples, |_| 4.0),
                    ],
                });
            }
            write_png(&dir.join("mass_estimate.png"), &panels)?;
        }
        other => return Err(anyhow!("unknown figure experiment '{other}' (one of {})", FIGURES.join(", "))),
    }
    let numbers = FigureNumbers { name: name.to_string(), values };
    fs::write(dir.join("results.json"), serde_json::to_string_pretty(&numbers)? + "\n")?;
    let mut csv = String::from("quantity,value,thesis\n");
    for (k, v, t) in &numbers.values {
        csv += &format!("{k},{v},{}\n", t.map_or(String::new(), |t| t.to_string()));
    }
    fs::write(dir.join("results.csv"), csv)?;
    Ok(numbers)
}

/// RMS of arm 1's feedback torque over the carry, all joints (§4.2.4: small is good).
fn rms_feedback(e: &Episode) -> f64 {
    let carry: Vec<&Sample> = e.samples.iter().filter(|s| s.outputs.phase == Phase::Carry).collect();
    let sum: f64 = carry.iter().map(|s| s.outputs.tau_feedback[0].iter().map(|t| t * t).sum::<f64>()).sum();
    (sum / (carry.len().max(1) * 7) as f64).sqrt()
}
