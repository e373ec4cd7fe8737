//! The `campaign` and `campaign-report` subcommands.

use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::campaign::{Campaign, CampaignSummary, Runner, replay, run_campaign, shard_range};
use crate::envelope::Envelope;
use crate::error::InputError;
use crate::fmu_backend::ControllerKind;
use crate::plants::PlantKind;

fn parse_shard(s: &str) -> Result<(u64, u64), String> {
    let (i, k) = s.split_once('/').ok_or_else(|| format!("--shard takes I/K (e.g. 0/4), got {s}"))?;
    let (i, k) = (i.trim().parse::<u64>().map_err(|e| format!("--shard {s}: {e}"))?, k.trim().parse::<u64>().map_err(|e| format!("--shard {s}: {e}"))?);
    if k == 0 || i >= k {
        return Err(format!("--shard {s}: need 0 ≤ I < K"));
    }
    Ok((i, k))
}

fn parse_range(s: &str) -> Result<Range<u64>, String> {
    let (a, b) = s.split_once("..").ok_or_else(|| format!("--range takes START..END (e.g. 0..100), got {s}"))?;
    let (a, b) = (a.trim().parse::<u64>().map_err(|e| format!("--range {s}: {e}"))?, b.trim().parse::<u64>().map_err(|e| format!("--range {s}: {e}"))?);
    if a > b {
        return Err(format!("--range {s}: START must not exceed END"));
    }
    Ok(a..b)
}

/// `parcel-lift campaign`.
#[derive(clap::Args)]
pub struct CampaignArgs {
    /// Parcel envelope: `thesis`, `warehouse`, or a TOML file of the same schema (README).
    #[arg(long, default_value = "thesis")]
    pub envelope: String,
    /// Episodes in the campaign (indices 0..N).
    #[arg(long)]
    pub count: Option<u64>,
    /// Seed: episode i's parameters and noise seed depend on (seed, i) alone.
    #[arg(long)]
    pub seed: u64,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Output folder (default `out/campaign`, for `--replay` `out/replay/<envelope>-<seed>-<index>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep the episodes the journal in the output folder already holds and run the rest.
    #[arg(long)]
    pub resume: bool,
    /// Run only shard I of K (contiguous blocks of the indices), e.g. `--shard 0/4`.
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(u64, u64)>,
    /// Run only the indices START..END of the campaign.
    #[arg(long, value_parser = parse_range)]
    pub range: Option<Range<u64>>,
    /// Print summary.json on stdout.
    #[arg(long)]
    pub json: bool,
    /// Run episode INDEX alone, as `run` does (time series, plot, summary), and its row.
    #[arg(long)]
    pub replay: Option<u64>,
    /// Which controller the episodes step: the library in-process (the default: bitwise the
    /// same rows as the FMU, faster, and memory flat in N; each FMU episode unpacks and loads
    /// the FMU anew, and the process's resident size grows by about 30 kB per FMU episode) or
    /// its FMU, as `run` steps it.
    #[arg(long, value_enum, default_value = "native")]
    pub controller: ControllerKind,
    /// The FMU for `--controller fmu` (written by `cargo xtask fmu`).
    #[arg(long, default_value = crate::fmu_backend::DEFAULT_FMU)]
    pub fmu: PathBuf,
    /// Which physics engine the episodes run on.
    #[arg(long, value_enum, default_value_t = PlantKind::Mujoco)]
    pub plant: PlantKind,
    /// Physics profile of every episode (`[base.scene] physics` of the envelope otherwise):
    /// `accurate` or `fast`.
    #[arg(long, value_parser = |s: &str| s.parse::<plant_api::Physics>())]
    pub physics: Option<plant_api::Physics>,
    /// After the campaign, render videos of its K worst episodes (failures that ran, the
    /// largest final error first) into `<out>/videos/`, linked from `<out>/report.md`.
    #[arg(long, value_name = "K", default_value_t = 0)]
    pub video_worst: usize,
}

/// `parcel-lift campaign-report`: both built-in envelopes, and docs/campaign.md from them.
#[derive(clap::Args)]
pub struct CampaignReportArgs {
    /// Episodes per envelope.
    #[arg(long, default_value_t = 2000)]
    pub count: u64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Parallel episodes (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Campaign folders go to OUT/<envelope>.
    #[arg(long, default_value = "out/campaign")]
    pub out: PathBuf,
    /// Resume the campaigns from their journals.
    #[arg(long)]
    pub resume: bool,
    /// Episodes of each `thesis` ablation (a fix taken out, the failure-class section), at most
    /// `--count`; 0 leaves the section out.
    #[arg(long, default_value_t = 400)]
    pub ablation_count: u64,
    /// The Markdown report; its figures go to a folder of the same name without `.md`.
    #[arg(long, default_value = "docs/campaign.md")]
    pub report: PathBuf,
    /// Which controller the episodes step (as `campaign --controller`).
    #[arg(long, value_enum, default_value = "native")]
    pub controller: ControllerKind,
    #[arg(long, default_value = crate::fmu_backend::DEFAULT_FMU)]
    pub fmu: PathBuf,
}

fn jobs_of(jobs: Option<usize>) -> Result<usize> {
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!(InputError("--jobs must be at least 1".into()));
    }
    Ok(jobs)
}

fn check_fmu(kind: &ControllerKind, fmu: &Path) -> Result<()> {
    if *kind == ControllerKind::Fmu && !fmu.is_file() {
        bail!(InputError(format!("no FMU at {}: build it with `cargo xtask fmu` (or pass --controller native)", fmu.display())));
    }
    Ok(())
}

fn controller_name(kind: &ControllerKind) -> &'static str {
    match kind {
        ControllerKind::Fmu => "fmu",
        ControllerKind::Native => "native",
    }
}

fn print_summary(s: &CampaignSummary, out: &Path) {
    println!(
        "{}: {} episodes, {} failed: failure rate {:.2} % (95 % Wilson [{:.2} %, {:.2} %]); by the cell's criterion {:.2} %, by the thesis's {:.2} %",
        s.envelope["name"].as_str().unwrap_or("?"),
        s.count,
        s.failures,
        100.0 * s.failure_rate,
        100.0 * s.failure_rate_ci95[0],
        100.0 * s.failure_rate_ci95[1],
        100.0 * s.cell_failure_rate,
        100.0 * s.thesis_failure_rate
    );
    for (mode, n) in &s.by_failure {
        println!("  {mode}: {n}");
    }
    if let Some(eps) = s.episodes_per_second {
        println!("  {eps:.2} episodes/s on {} job(s)", s.jobs);
    }
    println!("wrote {}/episodes.csv, episodes.parquet, summary.json", out.display());
}

/// Run `parcel-lift campaign`.
///
/// # Errors
/// Bad input ([`InputError`]: exit 2) or an output that cannot be written.
pub fn run(args: CampaignArgs) -> Result<()> {
    let mut envelope = Envelope::load(&args.envelope)?;
    if let Some(physics) = args.physics {
        envelope.set_physics(physics);
    }
    check_fmu(&args.controller, &args.fmu)?;
    let runner = Runner { controller: args.controller.clone(), fmu: args.fmu.clone(), plant: args.plant };
    if let Some(index) = args.replay {
        if let Some(count) = args.count
            && index >= count
        {
            bail!(InputError(format!("--replay {index}: not an index of a campaign of --count {count}")));
        }
        let out = args.out.unwrap_or_else(|| PathBuf::from(format!("out/replay/{}-{}-{index}", envelope.name, args.seed)));
        let (row, why) = replay(&envelope, args.seed, index, &runner, &out)?;
        let o = &row.outcome;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "header": crate::campaign::Row::csv_header(), "row": row.csv() }))?);
        } else {
            println!(
                "episode {index}: {}: final error {:.4} m, max slip {:.4} m, max |q̇|/limit {:.3}",
                if o.success { "success" } else { "FAILED" },
                o.final_position_error_m,
                o.max_slip_m,
                o.max_velocity_ratio
            );
            if let Some(f) = &o.failure {
                println!("failure: {f}{}", why.as_deref().map(|w| format!(" ({w})")).unwrap_or_default());
            }
            println!("wrote {}/row.csv{}", out.display(), if why.is_none() { ", timeseries.csv, summary.json and tracking.png" } else { "" });
        }
        return Ok(());
    }
    let Some(count) = args.count else { bail!(InputError("--count N is needed (or --replay INDEX)".into())) };
    let indices = shard_range(count, args.shard, args.range)?;
    let out = args.out.unwrap_or_else(|| PathBuf::from("out/campaign"));
    let c = Campaign { envelope, seed: args.seed, count, indices, jobs: jobs_of(args.jobs)?, out: out.clone(), resume: args.resume, runner };
    let s = run_campaign(&c)?;
    if args.video_worst > 0 {
        render_worst(&c, args.video_worst)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print_summary(&s, &out);
    }
    Ok(())
}

/// Run `parcel-lift campaign-report`.
///
/// # Errors
/// As [`run`].
pub fn report(args: CampaignReportArgs) -> Result<()> {
    use crate::campaign_report::{section, write_figures};
    check_fmu(&args.controller, &args.fmu)?;
    let jobs = jobs_of(args.jobs)?;
    let fig_dir = args.report.with_extension("");
    let fig_rel = fig_dir.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_else(|| "figures".into());
    let controller = controller_name(&args.controller);
    let mut md = format!(
        "# Monte-Carlo campaigns\n\nGenerated by `parcel-lift campaign-report --count {} --ablation-count {} --seed {} --controller {controller} --out {} --report {}` \
         (both built-in envelopes, as defined and with the limits only reported, {} episodes each, and the last section's ablations; add `--resume` to continue an \
         interrupted run). Each envelope's rows are in \
         `{}/<envelope>/episodes.parquet` and `episodes.csv`; any episode below replays alone with the command beside it.\n\n\
         Envelope schema and the campaign command: README, section \"Monte-Carlo campaigns\". Intervals are Wilson score intervals at 95 %.\n\n",
        args.count,
        args.ablation_count.min(args.count),
        args.seed,
        args.out.display(),
        args.report.display(),
        args.count,
        args.out.display()
    );
    let runner = Runner { controller: args.controller.clone(), fmu: args.fmu.clone(), plant: PlantKind::Mujoco };
    // Each built-in envelope as defined (limits enforced), then with the limits only reported,
    // as the thesis ran: what the controller does when the arms may go past them.
    let run = |envelope: Envelope, count: u64| -> Result<(CampaignSummary, Vec<crate::campaign::Row>, Campaign)> {
        let out = args.out.join(&envelope.name);
        let c = Campaign { envelope, seed: args.seed, count, indices: 0..count, jobs, out: out.clone(), resume: args.resume, runner: runner.clone() };
        let s = run_campaign(&c)?;
        print_summary(&s, &out);
        let text = std::fs::read_to_string(out.join("episodes.csv")).context("episodes.csv")?;
        Ok((s, text.lines().skip(1).filter_map(crate::campaign::Row::parse_csv).collect(), c))
    };
    let mut baselines = Vec::new();
    for source in ["thesis", "envelopes/thesis-limits-report.toml", "warehouse", "envelopes/warehouse-limits-report.toml"] {
        let (s, rows, c) = run(Envelope::load(source)?, args.count)?;
        let name = &c.envelope.name;
        write_figures(&fig_dir, &format!("{name}-"), &rows)?;
        md += &section(&rows, &s, &c.envelope, args.seed, "##", [format!("{fig_rel}/{name}-outcomes.png").as_str(), format!("{fig_rel}/{name}-margins.png").as_str()]);
        if !source.ends_with(".toml") {
            md += &crate::campaign_report::missed_target_section(&rows, &c.envelope, args.seed, &runner, controller);
            baselines.push((c.envelope.name.clone(), rows));
        }
    }
    // Each fix against a failure class taken out on its own.
    let n = args.ablation_count.min(args.count);
    if n > 0 {
        let mut ablated = Vec::new();
        for fix in &crate::campaign_report::FIXES {
            let mut envelope = Envelope::load(fix.envelope)?;
            (fix.ablate)(&mut envelope.base.controller);
            envelope.name = format!("{}-without-{}", fix.envelope, fix.slug);
            ablated.push((fix, run(envelope, n)?.1));
        }
        let baseline = |name: &str| baselines.iter().find(|(n, _)| n == name).map_or(&[][..], |(_, rows)| rows.as_slice());
        md += &crate::campaign_report::fixes_section(baseline, &ablated, args.seed, controller, &args.out);
    }
    std::fs::write(&args.report, md).with_context(|| format!("cannot write {}", args.report.display()))?;
    println!("wrote {}", args.report.display());
    Ok(())
}

/// Videos of the `k` worst episodes of campaign `c`, rerun one by one (episode i depends on
/// (seed, i) alone, so the rerun is the campaign's episode), into `<out>/videos/`, and a section
/// linking them appended to `<out>/report.md`.
fn render_worst(c: &Campaign, k: usize) -> Result<()> {
    use std::fmt::Write as _;
    let text = std::fs::read_to_string(c.out.join("episodes.csv")).with_context(|| format!("cannot read {}", c.out.join("episodes.csv").display()))?;
    let rows: Vec<crate::campaign::Row> = text.lines().skip(1).filter_map(crate::campaign::Row::parse_csv).collect();
    let worst: Vec<_> = crate::campaign_report::worst(&rows, k).into_iter().filter(|r| !r.outcome.success).collect();
    let dir = c.out.join("videos");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut md = String::from("\n## Videos of the worst episodes\n\n");
    for (rank, row) in worst.iter().enumerate() {
        let scenario = c.envelope.scenario(&row.draw);
        let (_, episode, why) = c.runner.run(&c.envelope, &row.draw);
        let failure = row.outcome.failure.as_deref().unwrap_or("?");
        let Some(episode) = episode else {
            let _ = writeln!(md, "- episode {}: {failure}, not rendered ({})", row.index, why.unwrap_or_default());
            continue;
        };
        let name = format!("worst-{:02}-episode-{}.mp4", rank + 1, row.index);
        let options = crate::video::RenderOptions { video: Some(dir.join(&name)), ..crate::video::RenderOptions::default() };
        crate::video::render_episode(&scenario, &episode, &options)?;
        eprintln!("campaign: wrote {}", dir.join(&name).display());
        let _ = writeln!(md, "- [episode {}](videos/{name}): {failure}, final error {:.3} m", row.index, row.outcome.final_position_error_m);
    }
    let report = c.out.join("report.md");
    let mut text = std::fs::read_to_string(&report).unwrap_or_default();
    text += &md;
    std::fs::write(&report, text).with_context(|| format!("cannot write {}", report.display()))
}
