//! Writing an episode: the time series as CSV (every input and output) and the summary as JSON.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};

use crate::master::{Episode, Sample};

/// Visit every column of a sample: `(name, value)`. The one list of columns, for the header
/// and for every row.
pub fn for_each_column(s: &Sample, mut f: impl FnMut(&dyn Fn(&mut String), f64)) {
    let (i, o) = (&s.inputs, &s.outputs);
    f(&|w| w.push_str("time"), i.time);
    f(&|w| w.push_str("phase"), o.phase.code() as f64);
    f(&|w| w.push_str("failure"), o.failure.map_or(0.0, |x| x as u8 as f64));
    for arm in 0..2 {
        let n = arm + 1;
        let per_joint: [(&str, &[f64; 7]); 7] = [
            ("q", &i.q[arm]),
            ("qd", &i.qd[arm]),
            ("tau", &o.tau[arm]),
            ("tau_ff", &o.tau_feedforward[arm]),
            ("tau_fb", &o.tau_feedback[arm]),
            ("tau_applied", &s.sensors.tau_applied[arm]),
            ("m_hat_joint", &o.mass_estimate_joint[arm]),
        ];
        for (name, values) in per_joint {
            for (j, v) in values.iter().enumerate() {
                f(&|w| write!(w, "arm{n}.{name}[{}]", j + 1).unwrap(), *v);
            }
        }
        f(&|w| write!(w, "arm{n}.normal_force").unwrap(), i.normal_force[arm]);
        f(&|w| write!(w, "arm{n}.force_desired").unwrap(), o.force_desired[arm]);
        f(&|w| write!(w, "arm{n}.m_hat").unwrap(), o.mass_estimate_arm[arm]);
        f(&|w| write!(w, "arm{n}.sigma_min").unwrap(), o.sigma_min[arm]);
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            f(&|w| write!(w, "arm{n}.fingertip.{axis}").unwrap(), o.fingertip_position[arm][k]);
        }
        for (k, v) in o.pose_error[arm].iter().enumerate() {
            f(&|w| write!(w, "arm{n}.pose_error[{}]", k + 1).unwrap(), *v);
        }
    }
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        f(&|w| write!(w, "parcel.{axis}").unwrap(), i.parcel_position[k]);
    }
    for (k, axis) in ["w", "x", "y", "z"].iter().enumerate() {
        f(&|w| write!(w, "parcel.quat.{axis}").unwrap(), i.parcel_quat[k]);
    }
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        f(&|w| write!(w, "parcel_desired.{axis}").unwrap(), o.parcel_desired[k]);
    }
    f(&|w| w.push_str("m_hat"), o.mass_estimate);
    f(&|w| w.push_str("force_internal"), o.force_internal);
    f(&|w| w.push_str("force_external"), o.force_external);
    f(&|w| w.push_str("slip"), o.slip);
    f(&|w| w.push_str("parcel_link_contacts"), s.sensors.parcel_link_contacts as f64);
}

/// The time series as CSV text; numbers in Rust's shortest round-trip form, so equal runs give
/// byte-identical files.
pub fn timeseries_csv(samples: &[Sample]) -> String {
    let mut out = String::new();
    let Some(first) = samples.first() else { return out };
    let mut sep = "";
    for_each_column(first, |name, _| {
        out.push_str(sep);
        name(&mut out);
        sep = ",";
    });
    out.push('\n');
    for s in samples {
        let mut sep = "";
        for_each_column(s, |_, v| {
            write!(out, "{sep}{v}").unwrap();
            sep = ",";
        });
        out.push('\n');
    }
    out
}

/// Fig. 4.2: desired and actual parcel position over the episode, one panel per axis.
///
/// # Errors
/// If the PNG cannot be written.
pub fn write_tracking_png(path: &Path, samples: &[Sample]) -> Result<()> {
    use crate::plot::{PALETTE, Panel, Series, write_png};
    let panels: Vec<Panel> = (0..3)
        .map(|k| Panel {
            title: ["parcel x (pushing axis)", "parcel y (transport)", "parcel z (height)"][k],
            x_label: "time (s)",
            y_label: ["x (m)", "y (m)", "z (m)"][k],
            series: vec![
                Series {
                    label: "actual",
                    points: samples.iter().map(|s| (s.inputs.time, s.inputs.parcel_position[k])).collect(),
                    color: PALETTE[0],
                    dashed: false,
                },
                Series {
                    label: "desired",
                    points: samples.iter().map(|s| (s.inputs.time, s.outputs.parcel_desired[k])).collect(),
                    color: PALETTE[1],
                    dashed: true,
                },
            ],
        })
        .collect();
    write_png(path, &panels)
}

/// Write `timeseries.csv`, `summary.json` and `tracking.png` into `dir`.
///
/// # Errors
/// If `dir` cannot be created or written.
pub fn write_episode(dir: &Path, episode: &Episode) -> Result<()> {
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let csv = dir.join("timeseries.csv");
    fs::write(&csv, timeseries_csv(&episode.samples)).with_context(|| format!("cannot write {}", csv.display()))?;
    let json = dir.join("summary.json");
    fs::write(&json, serde_json::to_string_pretty(&episode.summary)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;
    write_tracking_png(&dir.join("tracking.png"), &episode.samples)?;
    Ok(())
}
