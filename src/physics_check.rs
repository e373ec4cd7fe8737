//! `parcel-lift physics-check`: the `fast` physics profile against `accurate`, episode by
//! episode on one campaign's draws (same envelope, seed and indices), for docs/performance.md.
//!
//! Both profiles run every index (in parallel over `jobs` threads, one episode at a time per
//! thread, nothing kept but the numbers compared); the report gives the agreement on success,
//! and on the episodes both count a success the largest difference of the parcel's final
//! position and of the mass estimate, and lists every disagreement with its margins.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::Result;
use plant_api::Physics;
use rayon::prelude::*;

use crate::campaign::{Outcome, Runner};
use crate::envelope::Envelope;

/// One profile's episode: its outcome and the parcel's final position (world, m; NaN when the
/// episode did not run).
#[derive(Clone, Debug)]
pub struct ProfileRun {
    pub outcome: Outcome,
    pub final_position_m: [f64; 3],
}

/// Both profiles' episode `index`.
#[derive(Clone, Debug)]
pub struct Pair {
    pub index: u64,
    pub accurate: ProfileRun,
    pub fast: ProfileRun,
}

impl Pair {
    /// |Δ final position| between the profiles (m).
    pub fn position_difference_m(&self) -> f64 {
        let (a, b) = (self.accurate.final_position_m, self.fast.final_position_m);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    /// |Δm̂| / m̂ (accurate's).
    pub fn mass_difference_rel(&self) -> f64 {
        let (a, b) = (self.accurate.outcome.mass_estimate_kg, self.fast.outcome.mass_estimate_kg);
        (a - b).abs() / a.abs()
    }
}

/// What [`compare`] measured.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub envelope: String,
    pub seed: u64,
    pub jobs: usize,
    pub pairs: Vec<Pair>,
    /// Wall time of each profile's whole set of episodes (s), run one profile after the other.
    pub wall_s: [f64; 2],
}

fn run_profile(envelope: &Envelope, runner: &Runner, seed: u64, index: u64) -> ProfileRun {
    let draw = envelope.draw(seed, index);
    let (outcome, episode, _) = runner.run(envelope, &draw);
    let final_position_m = episode.map_or([f64::NAN; 3], |e| {
        let last = e.samples.last().map_or([f64::NAN; 3], |s| s.sensors.parcel_position);
        crate::master::recycle(e);
        last
    });
    ProfileRun { outcome, final_position_m }
}

/// Run episodes `0..count` of `envelope` (seed `seed`) on both profiles, `jobs` at a time:
/// all of `accurate`, then all of `fast` (so that each profile's wall time is its own).
///
/// # Errors
/// If the thread pool cannot be built.
pub fn compare(envelope: &Envelope, seed: u64, count: u64, jobs: usize, runner: &Runner) -> Result<Comparison> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
    let mut runs: Vec<Vec<ProfileRun>> = Vec::new();
    let mut wall_s = [0.0; 2];
    for (k, physics) in [Physics::Accurate, Physics::Fast].into_iter().enumerate() {
        let mut env = envelope.clone();
        env.set_physics(physics);
        let start = Instant::now();
        let r: Vec<ProfileRun> = pool.install(|| (0..count).collect::<Vec<u64>>().into_par_iter().with_max_len(1).map(|i| run_profile(&env, runner, seed, i)).collect());
        wall_s[k] = start.elapsed().as_secs_f64();
        runs.push(r);
    }
    let fast = runs.pop().unwrap_or_default();
    let accurate = runs.pop().unwrap_or_default();
    let pairs = accurate.into_iter().zip(fast).enumerate().map(|(i, (accurate, fast))| Pair { index: i as u64, accurate, fast }).collect();
    Ok(Comparison { envelope: envelope.name.clone(), seed, jobs, pairs, wall_s })
}

/// The agreement's headline numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agreement {
    /// Episodes on which the profiles agree on success, over all.
    pub success_agreement: f64,
    /// Successes of each profile.
    pub successes: [usize; 2],
    /// On the episodes both count a success: the largest |Δ final position| (m) and |Δm̂|/m̂.
    pub max_position_difference_m: f64,
    pub max_mass_difference_rel: f64,
    /// How many of those are beyond 2 mm and beyond 1 %.
    pub beyond_2mm: usize,
    pub beyond_1pct: usize,
}

impl Comparison {
    /// The headline numbers.
    pub fn agreement(&self) -> Agreement {
        let n = self.pairs.len().max(1) as f64;
        let agree = self.pairs.iter().filter(|p| p.accurate.outcome.success == p.fast.outcome.success).count();
        let both: Vec<&Pair> = self.pairs.iter().filter(|p| p.accurate.outcome.success && p.fast.outcome.success).collect();
        let fold = |f: &dyn Fn(&Pair) -> f64| both.iter().map(|p| f(p)).fold(0.0, f64::max);
        Agreement {
            success_agreement: agree as f64 / n,
            successes: [
                self.pairs.iter().filter(|p| p.accurate.outcome.success).count(),
                self.pairs.iter().filter(|p| p.fast.outcome.success).count(),
            ],
            max_position_difference_m: fold(&Pair::position_difference_m),
            max_mass_difference_rel: fold(&Pair::mass_difference_rel),
            beyond_2mm: both.iter().filter(|p| p.position_difference_m() > 2e-3).count(),
            beyond_1pct: both.iter().filter(|p| p.mass_difference_rel() > 0.01).count(),
        }
    }

    /// The Markdown section of docs/performance.md: the agreement against the targets, the
    /// throughput of each profile, and every disagreement with its margins.
    pub fn markdown(&self, command: &str) -> String {
        let a = self.agreement();
        let n = self.pairs.len();
        let mut md = String::new();
        let _ = writeln!(
            md,
            "Generated by `{command}`: episodes 0..{n} of the `{}` envelope, seed {}, once on each profile ({} jobs, all of `accurate` first, then all of `fast`).\n",
            self.envelope, self.seed, self.jobs
        );
        let _ = writeln!(md, "| measure | measured | target |");
        let _ = writeln!(md, "| --- | --- | --- |");
        let _ = writeln!(md, "| episodes on which the profiles agree on success | {:.2} % ({} of {n}) | ≥ 99 % |", 100.0 * a.success_agreement, (a.success_agreement * n as f64).round());
        let _ = writeln!(md, "| successes, accurate / fast | {} / {} | |", a.successes[0], a.successes[1]);
        let _ = writeln!(md, "| both succeed: largest difference of the final parcel position | {:.2} mm ({} beyond 2 mm) | ≤ 2 mm |", a.max_position_difference_m * 1e3, a.beyond_2mm);
        let _ = writeln!(md, "| both succeed: largest difference of the mass estimate | {:.3} % ({} beyond 1 %) | ≤ 1 % |", a.max_mass_difference_rel * 100.0, a.beyond_1pct);
        let eps = |k: usize| n as f64 / self.wall_s[k].max(1e-9);
        let _ = writeln!(md, "| episodes/s on {} jobs, accurate → fast | {:.2} → {:.2} ({:.2}×) | |", self.jobs, eps(0), eps(1), eps(1) / eps(0));
        let disagreements: Vec<&Pair> = self
            .pairs
            .iter()
            .filter(|p| p.accurate.outcome.success != p.fast.outcome.success || (p.accurate.outcome.success && (p.position_difference_m() > 2e-3 || p.mass_difference_rel() > 0.01)))
            .collect();
        let _ = writeln!(md, "\nDisagreements ({}): on success, or beyond 2 mm or 1 % on a success of both. Replay either side with `parcel-lift campaign --envelope {} --seed {} --replay INDEX [--physics fast]`.\n", disagreements.len(), self.envelope, self.seed);
        if !disagreements.is_empty() {
            let _ = writeln!(md, "| index | accurate | fast | max slip (mm) acc. / fast | max \\|q̇\\|/limit acc. / fast | final error (mm) acc. / fast | Δ position (mm) |");
            let _ = writeln!(md, "| --- | --- | --- | --- | --- | --- | --- |");
            let verdict = |o: &Outcome| if o.success { "success".to_string() } else { o.failure.clone().unwrap_or_else(|| "?".into()) };
            for p in &disagreements {
                let (x, y) = (&p.accurate.outcome, &p.fast.outcome);
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {:.1} / {:.1} | {:.3} / {:.3} | {:.1} / {:.1} | {:.2} |",
                    p.index,
                    verdict(x),
                    verdict(y),
                    x.max_slip_m * 1e3,
                    y.max_slip_m * 1e3,
                    x.max_velocity_ratio,
                    y.max_velocity_ratio,
                    x.final_position_error_m * 1e3,
                    y.final_position_error_m * 1e3,
                    p.position_difference_m() * 1e3
                );
            }
        }
        md
    }
}
