//! A campaign's report: the failure rate with its interval and modes, where in the envelope the
//! failures lie (scatter plots), the margins (histograms), and the ten worst episodes with the
//! command that replays each.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use crate::campaign::{CampaignSummary, Row, replay_command};
use crate::envelope::Envelope;

/// Colours: success, then one per failure mode in order of frequency.
const COLOURS: [RGBColor; 7] = [
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

/// The outcome classes of `rows`: "success" first, then the failure modes by frequency.
fn classes(rows: &[Row]) -> Vec<String> {
    let mut n: BTreeMap<String, usize> = BTreeMap::new();
    for r in rows.iter().filter(|r| !r.outcome.success) {
        *n.entry(class_of(r)).or_default() += 1;
    }
    let mut modes: Vec<(String, usize)> = n.into_iter().collect();
    modes.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    std::iter::once("success".to_string()).chain(modes.into_iter().map(|m| m.0)).collect()
}

fn class_of(r: &Row) -> String {
    if r.outcome.success { "success".into() } else { r.outcome.failure.clone().unwrap_or_else(|| "unknown".into()) }
}

/// The largest CoM offset of a row as a fraction of its side.
fn com_fraction(r: &Row) -> f64 {
    (0..3).map(|k| (r.draw.com_m[k] / r.draw.size_m[k]).abs()).fold(0.0, f64::max)
}

struct Scatter<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: fn(&Row) -> f64,
    y: fn(&Row) -> f64,
}

fn range_of(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        (lo, hi) = (lo.min(v), hi.max(v));
    }
    if !(lo <= hi) {
        return (0.0, 1.0);
    }
    let pad = if hi > lo { 0.04 * (hi - lo) } else { 0.5 };
    (lo - pad, hi + pad)
}

fn err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{e}")
}

/// Success and failure over pairs of parameters, one panel per pair, stacked.
fn write_scatter(path: &Path, rows: &[Row], panels: &[Scatter]) -> Result<()> {
    crate::plot::register_font();
    let classes = classes(rows);
    let root = BitMapBackend::new(path, (900, 340 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    for (p, area) in panels.iter().zip(root.split_evenly((panels.len(), 1))) {
        let (x0, x1) = range_of(rows.iter().map(p.x));
        let (y0, y1) = range_of(rows.iter().map(p.y));
        let mut chart = ChartBuilder::on(&area)
            .caption(p.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart.configure_mesh()
            .light_line_style(WHITE).x_desc(p.x_label).y_desc(p.y_label).label_style(("sans-serif", 15)).draw().map_err(err)?;
        // Successes first, so that the failures are drawn on top.
        for (k, class) in classes.iter().enumerate() {
            let colour = COLOURS[k.min(COLOURS.len() - 1)];
            let size = if k == 0 { 3 } else { 4 };
            let points: Vec<(f64, f64)> =
                rows.iter().filter(|r| class_of(r) == *class).map(|r| ((p.x)(r), (p.y)(r))).filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
            let n = points.len();
            chart
                .draw_series(points.into_iter().map(|xy| Circle::new(xy, size, colour.filled())))
                .map_err(err)?
                .label(format!("{class} ({n})"))
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

struct Histogram<'a> {
    title: &'a str,
    x_label: &'a str,
    value: fn(&Row) -> f64,
    /// A reference line (a limit) at this value.
    mark: Option<(f64, &'a str)>,
}

/// Histograms of margins, successes and failures stacked, one panel each.
fn write_histograms(path: &Path, rows: &[Row], panels: &[Histogram]) -> Result<()> {
    crate::plot::register_font();
    const BINS: usize = 40;
    let root = BitMapBackend::new(path, (900, 300 * panels.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    for (p, area) in panels.iter().zip(root.split_evenly((panels.len(), 1))) {
        let values = rows.iter().map(p.value).chain(p.mark.map(|m| m.0));
        let (x0, x1) = range_of(values);
        let width = (x1 - x0) / BINS as f64;
        let mut counts = [[0usize; BINS]; 2];
        for r in rows {
            let v = (p.value)(r);
            if v.is_finite() {
                let b = (((v - x0) / width) as usize).min(BINS - 1);
                counts[usize::from(!r.outcome.success)][b] += 1;
            }
        }
        let top = (0..BINS).map(|b| counts[0][b] + counts[1][b]).max().unwrap_or(0).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .caption(p.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, 0.0..top)
            .map_err(err)?;
        chart.configure_mesh()
            .light_line_style(WHITE).x_desc(p.x_label).y_desc("episodes").label_style(("sans-serif", 15)).draw().map_err(err)?;
        let bar = |b: usize, lo: usize, hi: usize, colour: RGBColor| {
            let x = x0 + b as f64 * width;
            Rectangle::new([(x, lo as f64), (x + width, hi as f64)], colour.filled())
        };
        let ok = COLOURS[0];
        let bad = COLOURS[1];
        chart
            .draw_series((0..BINS).map(|b| bar(b, 0, counts[0][b], ok)))
            .map_err(err)?
            .label("success")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], ok.filled()));
        chart
            .draw_series((0..BINS).map(|b| bar(b, counts[0][b], counts[0][b] + counts[1][b], bad)))
            .map_err(err)?
            .label("failed")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], bad.filled()));
        if let Some((at, label)) = p.mark {
            chart
                .draw_series(DashedLineSeries::new([(at, 0.0), (at, top)], 8, 5, BLACK.stroke_width(2)))
                .map_err(err)?
                .label(label)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
}

/// The report's two figures into `dir`, named `<prefix>outcomes.png` and `<prefix>margins.png`.
///
/// # Errors
/// If a PNG cannot be written.
pub fn write_figures(dir: &Path, prefix: &str, rows: &[Row]) -> Result<()> {
    fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_scatter(
        &dir.join(format!("{prefix}outcomes.png")),
        rows,
        &[
            Scatter {
                title: "outcome over mass × CoM offset",
                x_label: "mass (kg)",
                y_label: "largest CoM offset / side",
                x: |r| r.draw.mass_kg,
                y: com_fraction,
            },
            Scatter { title: "outcome over friction μ (world) × mass", x_label: "μ (world)", y_label: "mass (kg)", x: |r| r.draw.world_mu, y: |r| r.draw.mass_kg },
            Scatter {
                title: "outcome over start x × parcel size along the pushing axis",
                x_label: "start x (m)",
                y_label: "size x (m)",
                x: |r| r.draw.start_xy_m[0],
                y: |r| r.draw.size_m[0],
            },
        ],
    )?;
    write_histograms(
        &dir.join(format!("{prefix}margins.png")),
        rows,
        &[
            Histogram { title: "largest slip between the fingertips", x_label: "max slip (mm)", value: |r| 1e3 * r.outcome.max_slip_m, mark: None },
            Histogram {
                title: "largest joint velocity over its datasheet limit",
                x_label: "max |q̇| / limit",
                value: |r| r.outcome.max_velocity_ratio,
                mark: Some((1.0, "limit")),
            },
            Histogram { title: "peak squeeze commanded", x_label: "peak squeeze f_i (N)", value: |r| r.outcome.peak_squeeze_n, mark: None },
        ],
    )
}

/// A number to `digits` decimals, or a dash for an episode that never ran.
fn dash(x: f64, digits: usize) -> String {
    if x.is_finite() { format!("{x:.digits$}") } else { "–".into() }
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

fn interval(ci: [f64; 2]) -> String {
    format!("[{:.1} %, {:.1} %]", 100.0 * ci[0], 100.0 * ci[1])
}

/// The `n` worst episodes: failures that ran, the largest final error first, then those the
/// controller refused (out of reach: nothing to debug in a time series), then successes.
pub fn worst(rows: &[Row], n: usize) -> Vec<&Row> {
    let mut v: Vec<&Row> = rows.iter().collect();
    let rank = |r: &Row| if r.outcome.success { 2 } else if r.outcome.final_position_error_m.is_nan() { 1 } else { 0 };
    let error = |r: &Row| if r.outcome.final_position_error_m.is_nan() { 0.0 } else { r.outcome.final_position_error_m };
    v.sort_by(|a, b| rank(a).cmp(&rank(b)).then(error(b).total_cmp(&error(a))).then(a.index.cmp(&b.index)));
    v.truncate(n);
    v
}

/// The `q`-quantile of `xs`, sorted ascending (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1]
}

/// How well the successes were placed and weighed: quantiles of the final placement error and
/// of the mass estimate's relative error |m̂/m − 1| (issue 15's target: median ≤ 1 %).
fn successes_measured(rows: &[Row]) -> String {
    let ok: Vec<&Row> = rows.iter().filter(|r| r.outcome.success).collect();
    if ok.is_empty() {
        return String::new();
    }
    let mut placed: Vec<f64> = ok.iter().map(|r| 1e3 * r.outcome.final_position_error_m).collect();
    let mut weighed: Vec<f64> = ok.iter().map(|r| 100.0 * (r.outcome.mass_estimate_kg / r.draw.mass_kg - 1.0).abs()).collect();
    let q = |xs: &mut [f64]| {
        xs.sort_by(f64::total_cmp);
        [0.5, 0.9, 0.99].map(|p| quantile(xs, p))
    };
    let (p, w) = (q(&mut placed), q(&mut weighed));
    format!(
        "Over the {} successes: placed {:.2} mm from the place at the median, {:.2} mm at the 90th percentile, {:.2} mm at the 99th; \
         the mass estimate's error |m̂/m − 1| {:.2} % at the median, {:.2} % at the 90th percentile, {:.2} % at the 99th.\n\n",
        ok.len(),
        p[0],
        p[1],
        p[2],
        w[0],
        w[1],
        w[2]
    )
}

/// Parcels turned on the floor more than the cell's yaw bound, and how many of them ended
/// `turned`, with the drawn yaw and the final yaw error (deg, medians); empty if nothing is
/// turned that far.
fn floor_yaw(rows: &[Row]) -> String {
    let bound = crate::criterion::CellBounds::DEFAULT.yaw_deg;
    let turned: Vec<&Row> = rows.iter().filter(|r| r.draw.yaw_rad.to_degrees().abs() > bound).collect();
    if turned.is_empty() {
        return String::new();
    }
    let failed: Vec<&&Row> = turned.iter().filter(|r| r.outcome.failure.as_deref() == Some("turned")).collect();
    let median = |mut xs: Vec<f64>| {
        xs.sort_by(f64::total_cmp);
        if xs.is_empty() { f64::NAN } else { quantile(&xs, 0.5) }
    };
    let drawn = median(failed.iter().map(|r| r.draw.yaw_rad.to_degrees().abs()).collect());
    let left = median(failed.iter().map(|r| r.outcome.yaw_error_deg.abs()).collect());
    format!(
        "**Turned on the floor.** {} episodes start turned by more than the cell's {bound}° about the vertical; {} of them ended `turned`, \
         their yaw changed by {}° at the median against {}° drawn (the grasp pushes along the turned faces' normal: section \
         \"Parcels turned on the floor\" below).\n\n",
        turned.len(),
        failed.len(),
        dash(left, 1),
        dash(drawn, 1),
    )
}

/// How many episodes the controller grasped again, and how many of each count succeeded; empty
/// if none was.
fn regrasps(rows: &[Row]) -> String {
    let max = rows.iter().map(|r| r.outcome.regrasps).max().unwrap_or(0);
    if max == 0 {
        return String::new();
    }
    let mut md = String::from("**Regrasps.** Episodes by how often the parcel turned at lift-off and was grasped again nearer its centre of mass:\n\n| regrasps | episodes | successes |\n|---|---|---|\n");
    for k in 0..=max {
        let of: Vec<&Row> = rows.iter().filter(|r| r.outcome.regrasps == k && r.outcome.sim_time_s > 0.0).collect();
        let ok = of.iter().filter(|r| r.outcome.success).count();
        let _ = writeln!(md, "| {k} | {} | {ok} ({}) |", of.len(), pct(ok as f64 / of.len().max(1) as f64));
    }
    md.push('\n');
    md
}

/// The episodes by the static squeeze the CoM's moment about the grasp axis needs at the world's
/// torsional friction, `m g |dy| / μ_t` (N, `dy` the CoM's offset across the axis), and how many
/// of each band succeeded; empty if no parcel's CoM is off across the axis.
fn gravity_moment(rows: &[Row]) -> String {
    const BANDS: [f64; 9] = [0.0, 25.0, 50.0, 100.0, 200.0, 300.0, 450.0, 600.0, f64::INFINITY];
    let need = |r: &Row| r.draw.mass_kg * 9.81 * r.draw.com_m[1].abs() / r.draw.world_mu_t_m;
    if rows.iter().all(|r| r.draw.com_m[1] == 0.0) {
        return String::new();
    }
    let mut md = String::from(
        "**The CoM's moment about the grasp axis.** The squeeze at which torsional friction alone holds it, m g |dy| / μ_t at the world's \
         μ_t, against what happened:\n\n| static squeeze needed | episodes | successes |\n|---|---|---|\n",
    );
    for w in BANDS.windows(2) {
        let of: Vec<&Row> = rows.iter().filter(|r| (w[0]..w[1]).contains(&need(r))).collect();
        let ok = of.iter().filter(|r| r.outcome.success).count();
        let band = if w[1].is_finite() { format!("{:.0}–{:.0} N", w[0], w[1]) } else { format!("≥ {:.0} N", w[0]) };
        let _ = writeln!(md, "| {band} | {} | {ok} ({}) |", of.len(), pct(ok as f64 / of.len().max(1) as f64));
    }
    md.push('\n');
    md
}

/// The report's Markdown body for one campaign (headed at level `h`), with its figures at
/// `figures` (relative paths as written into the Markdown).
pub fn section(rows: &[Row], s: &CampaignSummary, envelope: &Envelope, seed: u64, h: &str, figures: [&str; 2]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "{h} Envelope `{}`: {} episodes, seed {seed}\n", envelope.name, s.count);
    let _ = writeln!(md, "| episodes | failures | failure rate | 95 % (Wilson) |\n|---|---|---|---|");
    let _ = writeln!(md, "| {} | {} | {} | {} |\n", s.count, s.failures, pct(s.failure_rate), interval(s.failure_rate_ci95));
    if !s.by_failure.is_empty() {
        let _ = writeln!(md, "| failure mode | episodes | share of all |\n|---|---|---|");
        let mut modes: Vec<(&String, &u64)> = s.by_failure.iter().collect();
        modes.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        for (m, k) in modes {
            let _ = writeln!(md, "| {m} | {k} | {} |", pct(*k as f64 / s.count as f64));
        }
        md.push('\n');
    }
    md += &velocity_stops(rows);
    let _ = writeln!(
        md,
        "`success` is judged by the {} criterion. By the cell's criterion (within 10 mm in x and y, resting, tilt and yaw within 5°, \
         no joint over its datasheet velocity) the failure rate is {} {}; by the thesis's (within 50 mm of the place) {} {}. \
         Joint velocities: {} of {} episodes ({}) went past a datasheet limit at some instant.\n",
        s.envelope["criterion"].as_str().unwrap_or("?"),
        pct(s.cell_failure_rate),
        interval(s.cell_failure_rate_ci95),
        pct(s.thesis_failure_rate),
        interval(s.thesis_failure_rate_ci95),
        s.velocity_limit_exceeded,
        s.count,
        pct(s.velocity_limit_exceeded as f64 / s.count.max(1) as f64),
    );
    md += &successes_measured(rows);
    md += &floor_yaw(rows);
    md += &regrasps(rows);
    md += &gravity_moment(rows);
    let _ = writeln!(md, "The envelope, resolved (a number is fixed, `uniform` drawn, `world` the world's value):\n\n| key | value |\n|---|---|");
    if let Some(o) = s.envelope.as_object() {
        for (k, v) in o {
            let _ = writeln!(md, "| `{k}` | `{}` |", serde_json::to_string(v).unwrap_or_default());
        }
    }
    md.push('\n');
    if let Some(eps) = s.episodes_per_second {
        let _ = writeln!(
            md,
            "Throughput of this run: {eps:.2} episodes/s on {} job(s), controller `{}`, plant `{}` ({} episodes in {:.0} s).\n",
            s.jobs, s.controller, s.plant, s.episodes_run, s.wall_time_s
        );
    }
    let ran: Vec<f64> = rows.iter().filter(|r| r.outcome.sim_time_s > 0.0).map(|r| r.outcome.wall_time_s).collect();
    if !ran.is_empty() {
        let _ = writeln!(
            md,
            "Mean wall time of an episode that ran: {:.3} s on one job (the plant's scene built, the controller loaded, {:.1} s simulated on average).\n",
            ran.iter().sum::<f64>() / ran.len() as f64,
            rows.iter().filter(|r| r.outcome.sim_time_s > 0.0).map(|r| r.outcome.sim_time_s).sum::<f64>() / ran.len() as f64
        );
    }
    let _ = writeln!(md, "Where the failures lie:\n\n![outcomes]({})\n", figures[0]);
    let _ = writeln!(md, "The margins (successes green, failures red, stacked):\n\n![margins]({})\n", figures[1]);
    let _ = writeln!(md, "The ten worst episodes (failures that ran, by final placement error; then those out of reach):\n");
    let _ = writeln!(
        md,
        "| index | outcome | mass (kg) | size (m) | CoM (mm) | start (m) | μ world | final error (mm) | max slip (mm) | max \\|q̇\\|/limit | replay |\n|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in worst(rows, 10) {
        let d = &r.draw;
        let o = &r.outcome;
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:.3} × {:.3} × {:.3} | ({:.0}, {:.0}, {:.0}) | ({:.3}, {:.3}) | {:.2} | {} | {} | {} | `{}` |",
            r.index,
            class_of(r),
            d.mass_kg,
            d.size_m[0],
            d.size_m[1],
            d.size_m[2],
            1e3 * d.com_m[0],
            1e3 * d.com_m[1],
            1e3 * d.com_m[2],
            d.start_xy_m[0],
            d.start_xy_m[1],
            d.world_mu,
            dash(1e3 * o.final_position_error_m, 1),
            dash(1e3 * o.max_slip_m, 1),
            dash(o.max_velocity_ratio, 2),
            replay_command(envelope, seed, r.index, &s.controller)
        );
    }
    md.push('\n');
    md
}

/// Where the velocity safety stops happened: episodes per phase and joint (both arms' joints
/// counted together), largest first; empty without stops.
fn velocity_stops(rows: &[Row]) -> String {
    let mut by: std::collections::BTreeMap<(&str, &str), u64> = std::collections::BTreeMap::new();
    for o in rows.iter().map(|r| &r.outcome).filter(|o| !o.stop_joint.is_empty()) {
        let joint = o.stop_joint.split_once('.').map_or(o.stop_joint.as_str(), |(_, j)| j);
        *by.entry((o.stop_phase.as_str(), joint)).or_default() += 1;
    }
    if by.is_empty() {
        return String::new();
    }
    let total: u64 = by.values().sum();
    let mut cells: Vec<((&str, &str), u64)> = by.into_iter().collect();
    cells.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut md =
        format!("The {total} velocity safety stops, by the phase and the joint (either arm) that stopped them:\n\n| phase | joint | stops |\n|---|---|---|\n");
    for ((phase, joint), k) in cells {
        let _ = writeln!(md, "| {} | {joint} | {k} |", if phase.is_empty() { "?" } else { phase });
    }
    md.push('\n');
    md
}

/// A fix the controller carries against one failure class of the `thesis` campaign, and the
/// setting that takes it out again for the ablation.
pub struct Fix {
    /// The built-in envelope whose failure class it is.
    pub envelope: &'static str,
    /// Folder suffix of the ablation's campaign: `<envelope>-without-<slug>`.
    pub slug: &'static str,
    pub class: &'static str,
    /// The failure mode the class ended in.
    pub mode: &'static str,
    pub cause: &'static str,
    pub fix: &'static str,
    /// The setting that takes the fix out, as `[base.controller]` TOML.
    pub ablation: &'static str,
    pub ablate: fn(&mut controller_fmu::control::Params),
    /// The test that pins a parcel the fix saves.
    pub test: &'static str,
}

/// The fixes against the campaigns' failure classes, in the order they were found.
pub const FIXES: [Fix; 27] = [
    Fix {
        envelope: "thesis",
        slug: "wrist-levelling",
        class: "Parcels turned about the grasp axis at lift-off",
        mode: "velocity_limit",
        cause: "A CoM off the grasp axis in y turns the parcel about x at lift-off against the torsional friction; the tools, held to their grasp orientation, \
                fought the turn and the wrists whipped (A7 past its datasheet speed)",
        fix: "The tools' orientation target turns with the measured twist about the grasp axis (β̇ = −k φ, `force_closure.wrist_level_rate` k = 5 1/s)",
        ablation: "force_closure.wrist_level_rate = 0.0",
        ablate: |p| p.force_closure.wrist_level_rate = 0.0,
        test: "a_parcel_turned_at_lift_off_is_levelled_by_the_wrists_and_placed_inside_the_limits",
    },
    Fix {
        envelope: "thesis",
        slug: "pitch-levelling",
        class: "Parcels heavier at one fingertip",
        mode: "missed_target",
        cause: "The payload model splits m̂ half and half over the arms while the fingertip nearer the CoM carries more; the lighter side over-lifts, the parcel \
                pitches about y and its low corner touches the floor before the place",
        fix: "The line between the fingertips' targets tilts against the measured pitch (β̇ = −k φ, `force_closure.pitch_level_rate` k = 1 1/s)",
        ablation: "force_closure.pitch_level_rate = 0.0",
        ablate: |p| p.force_closure.pitch_level_rate = 0.0,
        test: "a_parcel_heavier_at_one_fingertip_is_levelled_and_placed",
    },
    Fix {
        envelope: "thesis",
        slug: "tool-yaw",
        class: "Long parcels by a base",
        mode: "unreachable",
        cause: "A long parcel near one arm puts its face within a forearm of that arm's shoulder; with the tool in the vertical plane through the base every \
                pitch folds A4 to its limit",
        fix: "When no pitch reaches in that plane, the tool's horizontal part turns toward the push (up to `max_tool_yaw` = 2.4 rad), the wrist kept 5 mm off the face",
        ablation: "max_tool_yaw = 0.0",
        ablate: |p| p.max_tool_yaw = 0.0,
        test: "long_parcels_by_a_base_are_reached_with_the_tool_turned_toward_the_push",
    },
    Fix {
        envelope: "thesis",
        slug: "unilateral-force",
        class: "Wrists whipped as the release lets go",
        mode: "velocity_limit",
        cause: "The squeeze ramps down faster than the contact relaxes, the fingertips measure more push than asked and the force integral winds to −2 N·s; when a \
                contact lets go, that pull drags the fingertip off the face",
        fix: "The force integral may take the push back to zero but never below (`hybrid.unilateral_force`)",
        ablation: "hybrid.unilateral_force = false",
        ablate: |p| p.hybrid.unilateral_force = false,
        test: "a_released_parcel_does_not_whip_the_wrist_as_the_contact_lets_go",
    },
    Fix {
        envelope: "thesis",
        slug: "conditioned-carry",
        class: "Heavy parcels carried near the wrist singularity",
        mode: "velocity_limit",
        cause: "The fixed timing took the first tool aim that keeps every phase's duration, whatever the wrist's conditioning along the carry; a heavy parcel \
                turning at lift-off then costs the wrist 1/σ in joint rate and A7 went past its datasheet speed",
        fix: "Of the aims that keep the durations, the first whose carry keeps σ_min ≥ 0.15 (`min_carry_sigma`), else the best conditioned",
        ablation: "min_carry_sigma = 0.0",
        ablate: |p| p.min_carry_sigma = 0.0,
        test: "heavy_parcels_turning_at_lift_off_are_carried_with_a_well_conditioned_wrist",
    },
    Fix {
        envelope: "thesis",
        slug: "estimate-prior",
        class: "Heavy parcels lagging their lift",
        mode: "velocity_limit",
        cause: "The estimate started from 0 kg at lift-off, so the arms' model carried none of the parcel's weight until the filter caught up; a heavy \
                parcel lagged its lift (12 mm in 0.16 s for 5.6 kg) and the arms' catch-up drove A4 or A1 past its datasheet speed",
        fix: "The filter starts from a prior, `estimator.prior_mass_kg` = 4 kg, the middle of what the cell lifts",
        ablation: "estimator.prior_mass_kg = 0.0",
        ablate: |p| p.estimator.prior_mass_kg = 0.0,
        test: "a_heavy_parcel_lifted_from_a_prior_estimate_does_not_lag_its_lift",
    },
    Fix {
        envelope: "thesis",
        slug: "retreat-retiming",
        class: "Retreats near the wrist singularity",
        mode: "velocity_limit",
        cause: "The plan timed the retreat from the place pose; the release lowers the parcel onto the floor, levels it and lets the wrists' deflection \
                fade, and near the wrist singularity the retreat from where it left the tool ran A4 past its datasheet speed on a plan at 95 %",
        fix: "The retreat is timed again where it starts and lengthened where it must be (`schedule.retime_retreat`). Since the model \
              carries the payload's inertia along the vertical no episode of the 2 000 passes the datasheet without it (the same 3 \
              failures either way), but 191 and 1167 reach 0.982 and 0.981 of it, 0.949 with it",
        ablation: "schedule.retime_retreat = false",
        ablate: |p| p.schedule.retime_retreat = false,
        test: "a_retreat_near_the_wrist_singularity_is_timed_from_where_the_release_left_the_tool",
    },
    Fix {
        envelope: "warehouse",
        slug: "carry-margin",
        class: "Fastest carries overshooting the velocity bound",
        mode: "velocity_limit",
        cause: "TOPP-RA rides the velocity bound from the lift on; a parcel still settling between the fingertips disturbs the tracking, and A4 overshot \
                the reference's 92 % of its datasheet speed by more than 8 %",
        fix: "The `fastest` carry is timed for 70 % of the datasheet speeds (`limits.fastest_carry_velocity_fraction`; 85 % until the carry-acceleration fix), the other moves keep 92 %",
        ablation: "limits.fastest_carry_velocity_fraction = 0.92",
        ablate: |p| p.limits.fastest_carry_velocity_fraction = p.limits.fastest_velocity_fraction,
        test: "a_fastest_carry_keeps_a_margin_for_the_tracking",
    },
    Fix {
        envelope: "warehouse",
        slug: "carry-governor",
        class: "Carries whose joints outrun the plan",
        mode: "velocity_limit",
        cause: "The plan times the carry along the joint path it sampled; a settling, turning parcel and a levelled tool take the tracked task-space \
                reference off that path, and near the wrist singularity A4 or A5 then ran a few percent past its datasheet speed",
        fix: "A speed governor slows the carry's clock when a joint passes 97 % of its datasheet speed (`limits.carry_governor_onset`), and the phases \
              after the carry start later by what it lost",
        ablation: "limits.carry_governor_onset = 1.0",
        ablate: |p| p.limits.carry_governor_onset = 1.0,
        test: "a_carry_whose_joints_outrun_the_plan_is_slowed_inside_the_limits",
    },
    Fix {
        envelope: "warehouse",
        slug: "set-down",
        class: "Turned parcels set down on a corner",
        mode: "velocity_limit",
        cause: "A parcel that turned between the fingertips reaches below its level bottom; its low corner met the floor while the carry still \
                brought it down and sideways, and the floor turned it back against the torsional friction, whose impulse spun both tools' A7",
        fix: "The carry ends with the turned parcel's low corner 5 mm above the floor (from the measured orientation and the believed size) and \
              the release lowers it at most at `schedule.set_down_speed` (0.1 m/s), lengthened where it must",
        ablation: "schedule.set_down_speed = 0.0",
        ablate: |p| p.schedule.set_down_speed = 0.0,
        test: "a_turned_parcel_is_set_down_on_its_low_corner_without_spinning_the_tools",
    },
    Fix {
        envelope: "warehouse",
        slug: "set-down-sag",
        class: "Heavy parcels meeting the floor before the set-down",
        mode: "velocity_limit",
        cause: "A heavy parcel hangs below its reference (the fingertips' lag and slip at lift-off: 14–17 mm as the carry ends in the replays); \
                the carry's path comes down onto the place on a diagonal, so the parcel's bottom met the floor while the carry still moved it down \
                and sideways, and the impact spun a tool through torsional friction (A7 past its datasheet speed)",
        fix: "The carry ends higher by the measured sag as it does by a turned parcel's corner drop (`schedule.set_down_sag`); the release's slow \
              set-down then lowers it onto the floor",
        ablation: "schedule.set_down_sag = false",
        ablate: |p| p.schedule.set_down_sag = false,
        test: "a_sagging_parcel_reaches_the_floor_only_in_the_set_down",
    },
    Fix {
        envelope: "warehouse",
        slug: "grasp-along-yaw",
        class: "Parcels turned on the floor",
        mode: "velocity_limit",
        cause: "The fingertips pushed along world x on faces turned by the parcel's yaw: the two normal forces, parallel but not on one line, make a \
                couple of about 2·a·N·sin ψ, the fingertips' hold across the push gave way under it (23 mm apart in y at the carry's end for a \
                10° parcel), the squeeze squared the parcel, and the criterion judges its yaw from the pick's. Since the model carries the \
                payload's inertia along the vertical the couple drives the arms instead: without the fix 24 of the first 400 episodes that \
                succeed with it stopped at a joint's datasheet speed, 17 of them in the squeeze (A4–A7), and 3 missed the place",
        fix: "The grasp axis is turned by the yaw perception sees (`parcel_yaw`): the fingertips push along the turned faces' normal, and the x \
              loop, the spin and pitch loops, the slip and the set-down work about that axis (`grasp_along_yaw`)",
        ablation: "grasp_along_yaw = false",
        ablate: |p| p.grasp_along_yaw = false,
        test: "a_parcel_turned_on_the_floor_is_squeezed_along_its_faces_normal",
    },
    Fix {
        envelope: "warehouse",
        slug: "regrasp",
        class: "Parcels whose CoM moment the fingertips cannot hold",
        mode: "velocity_limit",
        cause: "A CoM far off the grasp axis across it, on a heavy parcel, has a moment about that axis beyond what torsional friction holds at any \
                squeeze the arms can give (m g |dy| / μ_t: 490 of the 1028 `warehouse` failures needed 300 N or more); the parcel turned between \
                the fingertips as the carry lifted it, the slip floor latched the squeeze, and the turning parcel spun a tool (A7)",
        fix: "The carry starts with a slow 2 cm probe lift (`schedule.probe_height`, `probe_duration`, `probe_hold`): a parcel that turns past \
              `schedule.regrasp_turn` (4°) pivots on its low edge instead of spinning the tools, and is set down, let go and grasped again shifted \
              across the grasp axis toward the side it turned down to, by bisection over the believed CoM range (`schedule.com_range`: ±s_y/4, \
              so s_y/8, s_y/16, then s_y/32); at most `schedule.max_regrasps` (3) times, and only until the carry has lifted the parcel 5 cm since \
              lift-off (`schedule.regrasp_window`). That window counted the lift of the moment until this round, so a parcel turned on the \
              carry's way down onto the place was set down and grasped again there and carried from the place (all 2 000 `warehouse` \
              parcels at 6°: 429 failures, 414 with the window closed after lift-off, 15 saved and none lost, carry A4 stops 31 to 11). \
              With the window closed: 6° 414, 5° 351, 4° 337, 3° 348. At 4° the set-down's aim (the carry ending short of the place by \
              the levelling shift of a turned parcel, `schedule.aim_set_down`, a fix of the previous round) cost failures: 337 with it, \
              316 without (missed targets 93 to 72), and it was taken out; a third regrasp then took 316 to 286",
        ablation: "schedule.max_regrasps = 0",
        ablate: |p| p.schedule.max_regrasps = 0,
        test: "a_parcel_that_turns_at_lift_off_is_grasped_again_nearer_its_centre_of_mass",
    },
    Fix {
        envelope: "warehouse",
        slug: "a3-hold",
        class: "A1 ringing where A1 and A3 align",
        mode: "velocity_limit",
        cause: "The locked-A3 chain holds A3 with a PD scaled by M₃₃, but with the chain's joints free its torque accelerates A3 by M₃₃/S times the PD's \
                (S = M₃₃ − M₃₆ M₆⁻¹ M₆₃); where the carry takes A2 near 0 with A1 and A3 nearly coaxial, M₃₃/S passes 12 and the hold rings at the \
                Nyquist frequency, A1 with it",
        fix: "The hold's PD is scaled by M₃₃ but at most 8 S (`hybrid.a3_hold_ratio`); at the campaigns' median M₃₃/S of about 5 nothing changes",
        ablation: "hybrid.a3_hold_ratio = 0.0",
        ablate: |p| p.hybrid.a3_hold_ratio = 0.0,
        test: "the_a3_hold_does_not_ring_where_a1_and_a3_align",
    },
    Fix {
        envelope: "warehouse",
        slug: "release-x-loop",
        class: "Releases drifting along the push",
        mode: "missed_target",
        cause: "Both tools are force-controlled along the push, and the x loop (eq. 3.6) that places the parcel ran in the carry only: through \
                the release, lengthened by the slow set-down, the pair drifted together along x as the squeeze faded",
        fix: "The x loop runs on through the release toward the place, faded with the squeeze (`force_closure.release_x_loop`)",
        ablation: "force_closure.release_x_loop = false",
        ablate: |p| p.force_closure.release_x_loop = false,
        test: "the_release_keeps_placing_the_parcel_along_the_push",
    },
    Fix {
        envelope: "warehouse",
        slug: "wrist-shield",
        class: "Wrists driven through the contact",
        mode: "velocity_limit",
        cause: "The wrist (A5–A7) carries only the tool, whose inertia is small, and its spin axis is stiff; a parcel turning or settling between \
                the fingertips, or a contact letting go, drives it through the contact's friction: as a regrasp let go of its set-down parcel \
                (replay 37), the squeeze fell from 264 N, A7 accelerated to its datasheet speed in 0.1 s with A5 and A6 turning with it, while its \
                feedback stayed at −1.4 N·m; the same in the carry, the release and the squeeze after a regrasp (A5)",
        fix: "A one-sided speed shield: a wrist joint past 80 % of its datasheet speed (`limits.wrist_shield_onset`) is braked with 4 times \
              (`limits.wrist_shield_gain`) the torque that takes the excess out in one control step on the arm's own inertia, (M̂⁻¹)_jj⁻¹ · excess / h; \
              the gain is above one because the parcel's inertia, coupled through the contact, is not in the model. Only from the squeeze \
              to the release: in the free moves, timed up to 92 % of the datasheet speeds, the brake made A7 chatter past its limit (6 pre-grasp \
              stops in 2 000). A1–A4 are left to the plan and the governor (braked too, the pre-grasp move left its reference and A6 whipped)",
        ablation: "limits.wrist_shield_onset = 1.0",
        ablate: |p| p.limits.wrist_shield_onset = 1.0,
        test: "a_wrist_driven_through_the_contact_is_braked_inside_its_speed_limit",
    },
    Fix {
        envelope: "warehouse",
        slug: "carry-acceleration",
        class: "Heavy parcels set down past the place",
        mode: "missed_target",
        cause: "TOPP-RA timed the `fastest` carry at the joints' full acceleration bounds; with a heavy parcel the fingertips lagged the \
                reference by up to 13 mm in its middle and overshot its end: in replay 399 (10.3 kg) their midpoint ran 8.5 mm past the \
                place in y 0.1 s into the release, where the parcel touched the floor, and it came to rest 18.6 mm off; 127 of the 188 \
                misses were y-dominant, at a median 10.4 mm against the 10 mm bound",
        fix: "The `fastest` carry is timed for 40 % of the joints' acceleration bounds (`limits.fastest_carry_acceleration_fraction`) and \
              70 % of their datasheet speeds (`limits.fastest_carry_velocity_fraction`, 85 % before). All 2 000 `warehouse` parcels, the \
              other moves at the whole bounds: 635 failures with the carry at (85 %, 100 %) of (speed, acceleration), 590 at (70 %, 100 %), \
              518 at (70 %, 60 %), 510 at (70 %, 50 %), 491 at (70 %, 40 %), 513 at (60 %, 60 %)",
        ablation: "limits.fastest_carry_acceleration_fraction = 1.0",
        ablate: |p| p.limits.fastest_carry_acceleration_fraction = 1.0,
        test: "a_heavy_parcel_carried_at_the_fastest_pace_is_set_down_on_the_place",
    },
    Fix {
        envelope: "warehouse",
        slug: "fastest-acceleration",
        class: "Fastest moves at the whole acceleration bounds",
        mode: "velocity_limit",
        cause: "Measured, not explained: with the carry at (70 %, 60 %), timing the approach alone for 60 % of the acceleration bounds took \
                the 2 000 `warehouse` failures from 518 to 475 (regrasp A7 stops 98 to 86, carry A4 33 to 21), the joint-space move alone \
                to 505, the retreat alone to 507. In replays 109 and 165 the approach is 8-10 % longer and the contact's first normal \
                force and the parcel's displacement in the squeeze are the same; after a regrasp the approach starts from where its \
                set-down left the tools",
        fix: "Every `fastest` move is timed for 60 % of the acceleration bounds (`limits.fastest_acceleration_fraction`), the carry for its own",
        ablation: "limits.fastest_acceleration_fraction = 1.0",
        ablate: |p| p.limits.fastest_acceleration_fraction = 1.0,
        test: "the_fastest_moves_keep_a_margin_below_the_acceleration_bounds",
    },
    Fix {
        envelope: "warehouse",
        slug: "a3-contact-reaction",
        class: "Arms unwinding as a squeeze lets go",
        mode: "velocity_limit",
        cause: "The A3 hold's feedforward reacted to the chain's accelerations M₆⁻¹(τ₆ − b₆), which counted the push of up to 300 N on the \
                parcel as if it accelerated the chain, and left out A3's own share of that push, J_3ᵀ W: the PD made up the difference \
                with A3 deflected (4.6° in replay 153), and as a regrasp let go of the squeeze A3 swung back in 0.2 s, the chain holding \
                the tool still with A5 and A7 turning against it, A7 past its datasheet speed (the largest class, regrasp A7 stops)",
        fix: "The chain's acceleration leaves out the push W = A_b f (f the measured normal force), which the parcel holds, and A3's \
              feedforward carries J_3ᵀ W (`hybrid.a3_contact_reaction`). All 2 000 `warehouse` parcels: 286 failures without, 260 \
              with (regrasp A7 stops 44 to 17); with the commanded push for the measured one, 262",
        ablation: "hybrid.a3_contact_reaction = false",
        ablate: |p| p.hybrid.a3_contact_reaction = false,
        test: "an_arm_does_not_unwind_as_its_squeeze_lets_go",
    },
    Fix {
        envelope: "warehouse",
        slug: "yaw-levelling",
        class: "Parcels turned about the vertical between the fingertips",
        mode: "turned",
        cause: "Nothing held the parcel's yaw: the two fingertips' position loops give way across the push by different amounts as the \
                carry brakes a heavy parcel (replay 1676, 8.8 kg: the tips 30 mm apart across the push at the carry's end, the parcel \
                turned from −4° to −12°), and a regrasp's set-down may turn it (the same parcel, −0.3° to −4.5°); the cell wants it \
                placed within 5° of how it lay",
        fix: "The line between the fingertips' targets turns about the vertical against the parcel's yaw away from its yaw on the floor \
              (γ̇ = −k ψ, `force_closure.yaw_level_rate` k = 1 1/s, as the pitch's levelling). All 2 000 `warehouse` parcels (with \
              turning counted as slip and the torsional squeeze sized for the hold, both since taken out): 192 failures without, 160 \
              with (`turned` 47 to 17, `missed_target` 55 to 64); k = 0.5 gave 167, k = 2 191. Since the fingertips push along the line \
              between them (\"Parcels yawing between the fingertips through the carry\") no parcel of the ablation's episodes ends `turned` \
              without it: what it saves there ends past a limit or slipped, and it takes 243's yaw at the place from 4.6° to 1.9°",
        ablation: "force_closure.yaw_level_rate = 0.0",
        ablate: |p| p.force_closure.yaw_level_rate = 0.0,
        test: "a_parcel_turned_about_the_vertical_is_turned_back_by_the_fingertips",
    },
    Fix {
        envelope: "warehouse",
        slug: "centred-carry",
        class: "Long parcels carried past a base",
        mode: "unreachable",
        cause: "A parcel up to 0.45 m long picked up to 0.2 m off the place's x: the straight carry passes the nearer base half-way along x, \
                its face about 0.4 m from that shoulder at the lift's top, where every tool aim folds A4 to its limit (the grasp at the pick \
                is reached with the tool yawed; all 70 `unreachable` episodes of 2 000 failed so)",
        fix: "When no aim reaches with the straight carry, the carry's x reaches the place's by mid-way (a quintic in x over the path's \
              first half, `trajectory.x_settle` = `fallback_x_settle` = 0.5), so the parcel passes between the bases centred. All 2 000 \
              `warehouse` parcels: 260 failures without, 192 with (the 70 `unreachable` to 0, 2 of them stopped at A4; no other \
              episode changes)",
        ablation: "fallback_x_settle = 0.0",
        ablate: |p| p.fallback_x_settle = 0.0,
        test: "a_long_parcel_picked_off_to_one_side_is_carried_centred_first",
    },
    Fix {
        envelope: "warehouse",
        slug: "vertical-payload-inertia",
        class: "Heavy parcels pitching as the fingertips sag",
        mode: "missed_target",
        cause: "The model carried the parcel's weight but not its inertia (eq. 3.40 off: the whole point mass made the normal forces \
                ring at 240 Hz in round 1), and the task-space gains scale with the model's inertia: a heavy parcel's pull turned the tool \
                about the wrist, a direction the model sees as light (A5–A7 and the tool alone), so a fingertip sagged under loads the \
                feedforward did not carry (replay 1342, 11.5 kg: arm 2's fingertip 24 mm below its target and the tool turned 0.11 rad as \
                the carry braked its descent, the grasp line tilted 7.7° and the parcel pitched 10°; it met the floor pitched 6° and \
                settled 22 mm along the push)",
        fix: "The estimated payload enters M̂ along the vertical alone (`estimator.vertical_payload_inertia`, J_zᵀ J_z m̂/2 per arm, \
              J_z the fingertip's vertical speed row): vertically friction carries the parcel and it moves with the fingertips, along \
              the push the squeeze is force-controlled, across it the parcel swings about the grasp axis on torsional friction. \
              Replay 1342's pitch stays between −1.1° and +2.2° through the carry and the release (placed 5.1 mm off). All \
              2 000 `warehouse` parcels: 151 failures without, 111 with (`missed_target` 65 to 44, velocity stops 71 to 50); the whole point mass (eq. 3.40) gave 142 (A7 stops in the carry 12 to 27), across \
              and vertical 186 (A7 stops in the regrasp 24 to 72); `thesis` 3 failures either way",
        ablation: "estimator.vertical_payload_inertia = false",
        ablate: |p| p.estimator.vertical_payload_inertia = false,
        test: "a_heavy_parcel_is_carried_level_by_fingertips_that_carry_its_inertia",
    },
    Fix {
        envelope: "warehouse",
        slug: "torsion-hold",
        class: "Wrists spun as the squeeze dipped for a step",
        mode: "velocity_limit",
        cause: "The spin loop's rate term differences the observed turn, whose slope steps at each of the camera's 30 Hz samples: the \
                torsional demand swung for a step or two and the squeeze, sized for it, dipped with it; the tool's torsional contact, \
                carrying the wrist's holding torque, slipped and the light A7 sped past its datasheet limit within a control step \
                (replay 570: the squeeze 289 → 205 → 297 N over three steps 0.4 s into a regrasp, arm 1's normal force 151 → 69 N, \
                A7 0.4 → 2.5 rad/s; 18 of the 34 A7 stops in the carry and the regrasp followed such a dip)",
        fix: "The squeeze is sized for the torsional demand held over 0.05 s as it falls (`force_closure.torsion_hold_time`, \
                `grip::held_demand`): a rising demand passes at once, a falling one decays. All 2 000 `warehouse` parcels: 111 \
                failures without, 103 with (A7 stops in the regrasp 17 to 6); 0.1 s gave 103 too; low-passing the spin loop's rate \
                instead (0.03 s) 110 (the lag turned more parcels), and on top of the hold (0.015 s) 102 with 19 saved and 18 \
                lost, no more than the churn of any change; `thesis` 3 failures either way",
        ablation: "force_closure.torsion_hold_time = 0.0",
        ablate: |p| p.force_closure.torsion_hold_time = 0.0,
        test: "a_squeeze_that_keeps_the_torsional_demand_spares_the_wrist",
    },
    Fix {
        envelope: "warehouse",
        slug: "set-down-settle",
        class: "Turned parcels settling off the place",
        mode: "missed_target",
        cause: "A parcel still turned as the release lets go lands on its low corner and tips flat about it: its centre moves by about half its \
                height times the sine of the turn, up to 12 mm for the tall `warehouse` boxes (replay 69: 12.3 mm off along +y after a 3° turn \
                about the grasp axis; 140: 10.1 mm along −x), in the section \"Where the missed targets of `warehouse` went off\" the largest \
                share of the misses",
        fix: "The carry's end aims the parcel off its place against the move it makes as it settles about its lowest corner (`schedule.set_down_settle`, \
                `grip::settling_shift`), following the turn over 0.5 s (`schedule.set_down_settle_time`). All 2 000 `warehouse` parcels: 103 \
                failures without, 85 with (missed targets 47 to 32). The follow reads the turn live through the carry: at the raise's 0.1 s \
                it read a heavy parcel's pitch swinging at 2 Hz in the carry's descent, the push loop chased the aim and the swing grew \
                (`thesis` 810: the aim along the push −5 to +19 mm, the pitch from ±2° to 8°, until the low corner struck the floor and A4 \
                passed its limit; at 0.5 s it stays within ±3° and ends `turned` inside the limits). All 2 000 `warehouse` parcels at 0.1 s: \
                86 failures, 13 saved and 12 lost by 0.5 s, the churn of a marginal 10 mm (episodes 0..400: 16 and 12); `thesis` 3 failures \
                either way, 3 past a datasheet limit at 0.1 s and 2 at 0.5 s. The corner-pivot model is not the whole mechanism: a parcel \
                whose corner meets the floor while the squeeze still holds it levels about the grasp line instead (replay 22: its centre \
                moved 4.3 mm toward −y relative to the fingertips where the corner pivot predicts +5.9 mm), and the fingertips' own \
                overshoot at the carry's end (5 mm on 22) is left to the release's lowering to take back. `thesis` placement at the 99th \
                percentile 2.25 → 3.01 mm",
        ablation: "schedule.set_down_settle = false",
        ablate: |p| p.schedule.set_down_settle = false,
        test: "a_turned_parcel_set_down_against_its_settling_comes_to_rest_on_the_place",
    },
    Fix {
        envelope: "thesis",
        slug: "level-speed",
        class: "Wrists levelling a turned parcel near their singularity",
        mode: "velocity_limit",
        cause: "The wrists' levelling turns the tools about the grasp axis at `wrist_level_rate` times the parcel's turn, whatever the turn costs the \
                joints; near the wrist's singularity (A6 near 0, A5 and A7 on one line) a turn across the two axes costs A5 and A7 about 1/sin A6 \
                each, and they counter-rotated past their speed (replay 952: 7.7 kg, CoM 0.083 m off in −y, arm 2's A6 at 0.2 rad from the grasp \
                on, A5 at 1.012× its datasheet speed in the regrasp; 1693: a 7.6 kg parcel swung 11° about the grasp axis by the carry's braking, \
                arm 1's A6 down to 0.15 rad, A5 at 1.001× at the carry's end). With the levelling off (`wrist_level_rate = 0`) both are placed",
        fix: "The turn's rate is bounded by what the joints give for it: no joint of either arm may take more than half its datasheet speed for the \
                turn alone (`limits.level_speed_fraction` = 0.5, `chain::level_turn_rate_bound`, θ̇ = J_b⁻¹ [Rᵀ a; 0] per rad/s of turn). All 2 000 \
                `thesis` parcels: 3 failures without (952 and 1693 past a datasheet limit, 810 `turned`), 1 with (810), every episode inside the \
                limits (the fastest joint at 0.981 of its speed); at 0.3 the levelling left 1693 turned at the carry's end and it settled 13.5 mm \
                off (2 failures), 0.4 gave 1, at 0.7 both stop again (replays: 1.001× and 1.208×). Both cases lie past the ablation's first \
                episodes. All 2 000 `warehouse` parcels: 85 failures either way (at 0.3, 0.4 and 0.5; 14 episodes change at all, velocity stops \
                39 to 36)",
        ablation: "limits.level_speed_fraction = 0.0",
        ablate: |p| p.limits.level_speed_fraction = 0.0,
        test: "the_wrists_level_a_parcel_no_faster_than_their_joints_can_turn",
    },
    Fix {
        envelope: "thesis",
        slug: "set-down-level",
        class: "Level parcels landing on the carry's last slope",
        mode: "missed_target",
        cause: "The carry's path comes down onto the place on a slope, and only a parcel whose low corner (turn and sag) dropped more than \
                `grip::SET_DOWN_TILT_TOLERANCE` (2 mm) had its carry end raised for the set-down; a level one was carried onto the floor, met \
                it wherever its sag put it on that slope and stopped there, short of the place along the carry. The landing moved with the sag, \
                so small differences in slip moved it too: `thesis-limits-report` 653 (seed 1) was placed 2.9 mm off on `accurate` and 0.8 mm \
                on `fast` (whose sag crossed the tolerance), 2.1 mm apart, and 653, 676 and 686 were the three disagreements beyond 2 mm of \
                the fast profile that were not 810",
        fix: "Every parcel's carry ends with its low corner `SET_DOWN_CLEARANCE` above the floor and the release's set-down lowers it \
              vertically onto its place (`schedule.set_down_level`). All 2 000 `thesis` parcels: 1 failure either way (810), placement p90 \
              1.66 → 1.47 mm, p99 3.03 → 2.93, largest 4.88 → 4.42; `physics-check` over 1 000: disagreements beyond 2 mm 4 → 1 (810). \
              All 2 000 `warehouse` parcels: 85 failures either way (694, 872 and 1532 saved; lost: 140 `turned`, whose yaw swings by \
              ±5° through the carry's descent and is caught at another phase of it as the later set-down begins, 704 `turned` by 5.01° \
              against 4.91°, and 1915 `missed_target`)",
        ablation: "schedule.set_down_level = false",
        ablate: |p| p.schedule.set_down_level = false,
        test: "a_level_parcel_is_set_down_on_its_place_by_both_profiles",
    },
    Fix {
        envelope: "warehouse",
        slug: "push-between-tips",
        class: "Parcels yawing between the fingertips through the carry",
        mode: "turned",
        cause: "Both fingertips pushed along the plan's fixed grasp axis. Once the line between them turns about the vertical by ψ, the two \
                pushes P = f_i/2 are no longer on one line: they make a couple 2 P ℓ sin ψ (ℓ from the line's middle to a fingertip) that turns it \
                further, a negative yaw stiffness that grows with the squeeze, and the squeeze grows through the carry. `thesis` 810 (seed 1: \
                5.9 kg, the squeeze 150 → 560 N) yawed in an oscillation of 0.45 s period that grew from 0.1° to 13° over the carry's descent and \
                was set down 11.4° turned and 30 mm off. Neither the x loop's gains (`kp_x` 300, `kd_x` 15: `thesis` 1 failure either way, \
                `warehouse` 98 and 87 against 85), a squeeze capped at 400 N (the swing still grew), nor the arms' position gains across the \
                push (halved or doubled: it grew in both, at a period of 0.6 and 0.4 s) took it away; measuring the x loop at a point 3–12 cm \
                across the grasp line did, whichever side the centre of mass was on, which is what led away from the centre of mass to the pushes",
        fix: "While they hold the parcel (carry, regrasp, release) the fingertips push toward each other, along the line between them \
              (`force_closure.push_between_tips`, `force_closure::push_direction`): the pushes stay on one line and make no couple. 810 is \
              placed 0.7 mm off, its yaw within ±0.3° through the carry. All 2 000 `warehouse` parcels: 85 → 71 failures, `turned` 11 → 1 \
              (28 saved, 14 lost), placement p99 8.98 → 8.76 mm. All 2 000 `thesis` parcels: 1 failure either way: 810 saved, and 1693 \
              (7.6 kg, CoM 86 mm across) lost past a datasheet limit in the release, where arm 1's A6 passes through 0 and A5 and A7, on one \
              line, counter-rotate unheld by any task-space loop (the same parcel stopped so at `kp_x` 300 and `kd_x` 15; a damper on that \
              counter-rotation placed it at 0.5 N·m·s/rad but stopped it and 952 at 2, so it is not adopted)",
        ablation: "force_closure.push_between_tips = false",
        ablate: |p| p.force_closure.push_between_tips = false,
        test: "a_parcel_yawing_between_the_fingertips_is_held_by_pushes_on_one_line",
    },
];

/// The failure-class section: for each of [`FIXES`], its envelope's first episodes with the
/// fix (`baseline(envelope)`) and without it (`ablated`, same seed and indices): failures of the
/// class's mode and in all, and the episodes the fix saves.
pub fn fixes_section<'a>(baseline: impl Fn(&str) -> &'a [Row], ablated: &[(&Fix, Vec<Row>)], seed: u64, controller: &str, out: &Path) -> String {
    let mut md = String::from("## Failure classes and their fixes\n\n");
    let n = ablated.first().map_or(0, |(_, rows)| rows.len());
    let with = |fix: &Fix| -> Vec<&'a Row> { baseline(fix.envelope).iter().filter(|r| r.index < n as u64).collect() };
    let count = |rows: &[&Row], mode: Option<&str>| rows.iter().filter(|r| !r.outcome.success && mode.is_none_or(|m| r.outcome.failure.as_deref() == Some(m))).count();
    let _ = writeln!(
        md,
        "Each fix below is taken out on its own (its setting under `[base.controller]` in a copy of its envelope's `envelopes/<envelope>.toml`) and the envelope's \
         first {n} episodes rerun with seed {seed}: the rows are in `{}/<envelope>-without-<fix>/`. The failures of the class's mode and in all, with the fix and \
         without:\n",
        out.display()
    );
    let _ = writeln!(md, "| envelope | class | mode | with the fix | without | all failures with | without | setting that takes it out |\n|---|---|---|---|---|---|---|---|");
    for (fix, rows) in ablated {
        let (with, without): (Vec<&Row>, Vec<&Row>) = (with(fix), rows.iter().collect());
        let _ = writeln!(
            md,
            "| `{}` | {} | `{}` | {} | {} | {} | {} | `{}` |",
            fix.envelope,
            fix.class,
            fix.mode,
            count(&with, Some(fix.mode)),
            count(&without, Some(fix.mode)),
            count(&with, None),
            count(&without, None),
            fix.ablation
        );
    }
    md.push('\n');
    for (fix, rows) in ablated {
        let envelope = Envelope::load(fix.envelope).expect("built in");
        let with = with(fix);
        let _ = writeln!(md, "### {} (`{}`)\n\n**Cause.** {}.\n\n**Fix.** {}.\n", fix.class, fix.envelope, fix.cause, fix.fix);
        let saved: Vec<u64> = rows.iter().filter(|r| !r.outcome.success && with.iter().any(|w| w.index == r.index && w.outcome.success)).map(|r| r.index).collect();
        let lost: usize = rows.iter().filter(|r| r.outcome.success && with.iter().any(|w| w.index == r.index && !w.outcome.success)).count();
        let _ = write!(md, "**Ablation** (`{}`): {} of the {n} episodes fail without the fix and succeed with it", fix.ablation, saved.len());
        if lost > 0 {
            let _ = write!(md, ", {lost} the other way");
        }
        md.push('.');
        if let Some(&i) = saved.first() {
            let _ = write!(md, " The first, episode {i}, with the fix: `{}`.", replay_command(&envelope, seed, i, controller));
        }
        let _ = writeln!(md, " Pinned by `tests/robustness.rs::{}`.\n", fix.test);
    }
    md
}

/// `report.md` and its figures (`figures/`) into a campaign's folder.
///
/// # Errors
/// If a file cannot be written.
pub fn write_report(dir: &Path, rows: &[Row], s: &CampaignSummary, envelope: &Envelope, seed: u64) -> Result<()> {
    write_figures(&dir.join("figures"), "", rows)?;
    let mut md = format!(
        "# Campaign report\n\nWritten by `parcel-lift campaign --envelope {} --count {} --seed {seed} --controller {} --out {}`.\n\n",
        envelope.source,
        s.count,
        s.controller,
        dir.display()
    );
    md += &section(rows, s, envelope, seed, "##", ["figures/outcomes.png", "figures/margins.png"]);
    fs::write(dir.join("report.md"), md).with_context(|| format!("cannot write {}", dir.join("report.md").display()))
}

/// Where a parcel that missed its place went off, from the plant's truth: its error in the
/// floor plane as the release began, its move over the release and after, and the move that
/// settling flat about its lowest corner predicts from its pose when that corner first met the
/// floor (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReleaseShift {
    pub at_release: [f64; 2],
    pub moved: [f64; 2],
    pub settling: Option<[f64; 2]>,
}

/// The median of `v` (NaN if empty).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// A touch-down: the lowest corner within this of the floor (m).
const TOUCH_DOWN: f64 = 0.0005;

/// [`ReleaseShift`] of an episode's `samples` for a parcel of `size` asked to `place` (x, y);
/// `None` if it never reached the release.
pub fn release_shift(samples: &[crate::master::Sample], size: &[f64; 3], place: &[f64; 2]) -> Option<ReleaseShift> {
    use controller_fmu::control::Phase;
    use controller_fmu::control::grip::settling_shift;
    let start = samples.iter().position(|s| s.outputs.phase == Phase::Release)?;
    let xy = |s: &crate::master::Sample| [s.sensors.parcel_position[0], s.sensors.parcel_position[1]];
    let (first, last) = (xy(&samples[start]), xy(samples.last()?));
    // The lowest corner's height above the floor: the centre's less the half side and the drop.
    let lowest = |s: &crate::master::Sample| s.sensors.parcel_position[2] - 0.5 * size[2] - controller_fmu::control::grip::corner_drop(&s.sensors.parcel_quat, size);
    let settling = samples[start..].iter().find(|s| lowest(s) < TOUCH_DOWN).map(|s| settling_shift(&s.sensors.parcel_quat, size));
    Some(ReleaseShift { at_release: [first[0] - place[0], first[1] - place[1]], moved: [last[0] - first[0], last[1] - first[1]], settling })
}

/// The missed targets of `rows`, each replayed by `runner`: where each went off, and how much of
/// its move over the release settling on its lowest corner accounts for.
pub fn missed_target_section(rows: &[Row], envelope: &Envelope, seed: u64, runner: &crate::campaign::Runner, controller: &str) -> String {
    let missed: Vec<&Row> = rows.iter().filter(|r| r.outcome.failure.as_deref() == Some("missed_target")).collect();
    if missed.is_empty() {
        return String::new();
    }
    let mm = |v: [f64; 2]| 1e3 * v[0].hypot(v[1]);
    let mut lines = String::new();
    let (mut off_in_release, mut explained, mut touched) = (0, 0, 0);
    let (mut moves, mut residuals) = (Vec::new(), Vec::new());
    let mut worst: Option<(u64, f64, [f64; 2])> = None;
    for row in &missed {
        let sc = envelope.scenario(&row.draw);
        let (_, episode, _) = runner.run(envelope, &row.draw);
        let Some(shift) = episode.as_ref().and_then(|e| release_shift(&e.samples, &sc.scene.parcel_size, &sc.place_xy)) else { continue };
        off_in_release += usize::from(mm(shift.moved) > mm(shift.at_release));
        let residual = shift.settling.map(|p| [shift.moved[0] - p[0], shift.moved[1] - p[1]]);
        touched += usize::from(residual.is_some());
        moves.push(mm(shift.moved));
        residuals.extend(residual.map(mm));
        if let Some(r) = residual
            && worst.is_none_or(|w| mm(r) > w.1)
        {
            worst = Some((row.index, mm(r), shift.moved));
        }
        explained += usize::from(residual.is_some_and(|r| mm(r) <= 3.0));
        let f = |v: [f64; 2]| format!("({:+.1}, {:+.1})", 1e3 * v[0], 1e3 * v[1]);
        let _ = writeln!(
            lines,
            "| {} | {} | {} | {} | {} | `{}` |",
            row.index,
            f(shift.at_release),
            f(shift.moved),
            shift.settling.map_or("–".into(), f),
            residual.map_or("–".into(), |r| format!("{:.1}", mm(r))),
            replay_command(envelope, seed, row.index, controller)
        );
    }
    format!(
        "### Where the {n} missed targets of `{name}` went off\n\n\
         Each replayed, on the plant's truth: the parcel's error in the floor plane as the release began, its move from then to the end, and the move that a rigid box \
         settling flat by pivoting about its lowest corner would make from its pose when that corner first met the floor (`settling_shift`). \
         {off_in_release} of {n} moved farther over the release than they were off when it began (median move {move_mm:.1} mm). A parcel still turned about the grasp \
         axis (torsional friction below the moment of its centre of mass) or pitched by the carry lands on its low edge, and as the squeeze lets go it tips flat, its \
         centre moving by about half its height times the sine of the turn: the settling predicts the move to a median residual of {residual_mm:.1} mm, within 3 mm for \
         {explained} of the {touched} that touched down. Where the residual is larger the parcel also moved \
         otherwise as the squeeze let go, which a rigid box settling on a corner leaves out{worst}. {toppled} of the {n} ended on another face (tilted past 45°).\n\n\
         | episode | error at the release (mm, x, y) | move over the release (mm) | settling predicts (mm) | residual (mm) | replay |\n|---|---|---|---|---|---|\n{lines}\n",
        n = missed.len(),
        name = envelope.name,
        worst = worst.map_or(String::new(), |(i, r, m)| format!(" (the largest residual, episode {i}: {r:.1} mm; it moved {:+.1} mm along x and {:+.1} mm along y)", 1e3 * m[0], 1e3 * m[1])),
        toppled = missed.iter().filter(|r| r.outcome.tilt_deg > 45.0).count(),
        move_mm = median(&mut moves),
        residual_mm = median(&mut residuals)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box turned about x by φ settles on its low edge: its centre moves across by
    /// ½s_z sin φ + sgn φ · ½s_y (1 − cos φ); about y by θ, along x by −½s_z sin θ − …; level or
    /// turned about the vertical alone, not at all.
    /// The release's record: off by (1, −2) mm as it begins, the parcel turned 0.1 rad about x
    /// when its low edge meets the floor, then level and 19 mm along −y: settling predicts
    /// ½s_z sin φ + ½s_y (1 − cos φ) along +y for φ = 0.1 rad.
    #[test]
    fn a_release_record_gives_where_its_parcel_went_off() {
        use controller_fmu::control::Phase;
        let size = [0.2, 0.3, 0.4];
        let sample = |phase, position: [f64; 3], quat: [f64; 4]| {
            let mut s = crate::master::Sample { inputs: Default::default(), outputs: Default::default(), sensors: Default::default() };
            s.outputs.phase = phase;
            s.sensors.parcel_position = position;
            s.sensors.parcel_quat = quat;
            s
        };
        let level = [1.0, 0.0, 0.0, 0.0];
        let turned = [0.05f64.cos(), 0.05f64.sin(), 0.0, 0.0];
        // Its low edge: the centre above the floor by ½(s_y sin φ + s_z cos φ).
        let touch = 0.5 * (0.3 * 0.1f64.sin() + 0.4 * 0.1f64.cos());
        let samples = [
            sample(Phase::Carry, [0.0, 0.35, 0.5], level),
            sample(Phase::Release, [0.001, 0.398, 0.3], turned),
            sample(Phase::Release, [0.001, 0.398, touch + 0.01], turned),
            sample(Phase::Release, [0.001, 0.398, touch], turned),
            sample(Phase::Done, [0.001, 0.379, 0.2], level),
        ];
        let shift = release_shift(&samples, &size, &[0.0, 0.4]).unwrap();
        assert!((shift.at_release[0] - 0.001).abs() < 1e-12 && (shift.at_release[1] + 0.002).abs() < 1e-12, "{shift:?}");
        assert!(shift.moved[0].abs() < 1e-12 && (shift.moved[1] + 0.019).abs() < 1e-12, "{shift:?}");
        let predicted = shift.settling.unwrap();
        assert!((predicted[1] - (0.2 * 0.1f64.sin() + 0.15 * (1.0 - 0.1f64.cos()))).abs() < 1e-12, "{predicted:?}");
        assert!(release_shift(&samples[..1], &size, &[0.0, 0.4]).is_none(), "no release, no shift");
    }

    use crate::campaign::Outcome;
    use crate::criterion::Criterion;

    /// Episode 0 reached only with the fix, episode 1 by neither, episode 2 by both: the
    /// class's failures 1 with and 2 without, one episode saved, named with its replay.
    #[test]
    fn the_fix_section_counts_the_class_with_and_without_and_names_a_saved_episode() {
        let envelope = Envelope::load("thesis").unwrap();
        let row = |index: u64, failure: Option<&str>| {
            let mut outcome = Outcome::refused(failure.unwrap_or(""), Criterion::Cell, 0.0);
            (outcome.success, outcome.failure) = (failure.is_none(), failure.map(String::from));
            Row { index, draw: envelope.draw(1, index), outcome }
        };
        let with = [row(0, None), row(1, Some("unreachable")), row(2, None)];
        let without = vec![row(0, Some("unreachable")), row(1, Some("unreachable")), row(2, None)];
        let fix = &FIXES[2];
        assert_eq!(fix.mode, "unreachable");
        let md = fixes_section(|_| &with, &[(fix, without)], 1, "native", Path::new("out/campaign"));
        assert!(md.contains(&format!("| `thesis` | {} | `unreachable` | 1 | 2 | 1 | 2 | `max_tool_yaw = 0.0` |", fix.class)), "{md}");
        assert!(md.contains("1 of the 3 episodes fail without the fix and succeed with it") && md.contains("--replay 0 "), "{md}");
    }

    /// Two of three parcels turned past 5° on the floor, one of them ended `turned`.
    #[test]
    fn the_floor_yaw_paragraph_counts_parcels_turned_past_the_bound() {
        let envelope = Envelope::load("warehouse").unwrap();
        let row = |index: u64, yaw_deg: f64, failure: Option<&str>, yaw_error_deg: f64| {
            let mut outcome = Outcome::refused(failure.unwrap_or(""), Criterion::Cell, 0.0);
            (outcome.success, outcome.failure, outcome.yaw_error_deg) = (failure.is_none(), failure.map(String::from), yaw_error_deg);
            let mut draw = envelope.draw(1, index);
            draw.yaw_rad = yaw_deg.to_radians();
            Row { index, draw, outcome }
        };
        let rows = [row(0, 8.0, Some("turned"), -7.5), row(1, -9.0, None, 0.5), row(2, 2.0, Some("turned"), 6.0)];
        let md = floor_yaw(&rows);
        assert!(md.contains("2 episodes start turned by more than the cell's 5°") && md.contains("1 of them ended `turned`"), "{md}");
        assert!(md.contains("changed by 7.5° at the median against 8.0° drawn"), "{md}");
        assert_eq!(floor_yaw(&rows[2..]), "");
    }

    #[test]
    fn the_regrasp_and_moment_paragraphs_count_by_regrasps_and_by_the_squeeze_needed() {
        let envelope = Envelope::load("warehouse").unwrap();
        let row = |index: u64, regrasps: u32, mass: f64, dy: f64, success: bool| {
            let mut outcome = Outcome::refused(if success { "" } else { "velocity_limit" }, Criterion::Cell, 0.0);
            (outcome.success, outcome.regrasps, outcome.sim_time_s) = (success, regrasps, 5.0);
            let mut draw = envelope.draw(1, index);
            (draw.mass_kg, draw.com_m[1], draw.world_mu_t_m) = (mass, dy, 0.01);
            Row { index, draw, outcome }
        };
        // 10 N, 49 N, 981 N of squeeze needed.
        let rows = [row(0, 0, 1.0, 0.0102, true), row(1, 1, 5.0, 0.01, true), row(2, 2, 10.0, 0.1, false)];
        let md = regrasps(&rows);
        assert!(md.contains("| 0 | 1 | 1 (100.0 %) |") && md.contains("| 1 | 1 | 1 (100.0 %) |") && md.contains("| 2 | 1 | 0 (0.0 %) |"), "{md}");
        assert_eq!(regrasps(&rows[..1]), "");
        let md = gravity_moment(&rows);
        assert!(md.contains("| 0–25 N | 1 | 1 (100.0 %) |") && md.contains("| 25–50 N | 1 | 1") && md.contains("| ≥ 600 N | 1 | 0 (0.0 %) |"), "{md}");
    }

    #[test]
    fn quantiles_are_nearest_ranks() {
        let xs = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!([0.0, 0.2, 0.5, 0.9, 1.0].map(|q| quantile(&xs, q)), [1.0, 1.0, 3.0, 5.0, 5.0]);
    }
}
