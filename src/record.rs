//! Writing an episode: the time series as CSV (every input and output) and the summary as JSON.

use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result};

use crate::master::{Episode, Sample};

/// Visit every column of a sample: `(name, value)`, for the header and for every row. The
/// controller's inputs and outputs come from the FMU's port table, under the FMU's variable
/// names, so the CSV and the FMU never disagree; then what only the plant knows.
pub fn for_each_column(s: &Sample, mut f: impl FnMut(&dyn Fn(&mut String), f64)) {
    use controller_fmu::ports::{Causality, PortData, variables};
    f(&|w| w.push_str("time"), s.inputs.time);
    let data = PortData { inputs: s.inputs, outputs: s.outputs, ..PortData::default() };
    for v in variables().iter().filter(|v| v.causality() != Causality::Parameter) {
        let value = v
            .get_real(&data)
            .or_else(|| v.get_integer(&data).map(f64::from))
            .or_else(|| v.get_boolean(&data).map(|b| if b { 1.0 } else { 0.0 }))
            .unwrap_or(f64::NAN);
        f(&|w| w.push_str(&v.name), value);
    }
    for arm in 0..2 {
        for (j, t) in s.sensors.tau_applied[arm].iter().enumerate() {
            f(&|w| write!(w, "arm{}.tau_applied[{}]", arm + 1, j + 1).unwrap(), *t);
        }
    }
    // The parcel as it is, beside the sensed `parcel.position` and `parcel.quat` above.
    for (k, x) in s.sensors.parcel_position.iter().enumerate() {
        f(&|w| write!(w, "true.parcel.position[{}]", k + 1).unwrap(), *x);
    }
    for (k, x) in s.sensors.parcel_quat.iter().enumerate() {
        f(&|w| write!(w, "true.parcel.quat[{}]", k + 1).unwrap(), *x);
    }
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

/// A table's results in `dir`: `results.csv` (`header`, then one line per row, each field as
/// `Display` writes it, commas in text replaced), `results.json` (`rows` pretty-printed) and
/// `table.md` (`markdown`).
///
/// # Errors
/// If a file cannot be written.
pub fn write_results(dir: &Path, header: &str, csv_rows: impl IntoIterator<Item = Vec<String>>, rows: &impl serde::Serialize, markdown: String) -> Result<()> {
    let mut csv = format!("{header}\n");
    for fields in csv_rows {
        csv += &fields.iter().map(|f| f.replace(',', ";")).collect::<Vec<_>>().join(",");
        csv.push('\n');
    }
    fs::write(dir.join("results.csv"), csv)?;
    fs::write(dir.join("results.json"), serde_json::to_string_pretty(rows)? + "\n")?;
    fs::write(dir.join("table.md"), markdown)?;
    Ok(())
}

/// Fields for [`write_results`]: each as `Display` writes it.
#[macro_export]
macro_rules! csv_fields {
    ($($x:expr),* $(,)?) => { vec![$($x.to_string()),*] };
}

