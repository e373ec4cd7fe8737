//! Reduced versions of the chapter 4 experiments: their machinery (parallel cells, journal,
//! resume, reports) and a headline number each.

use controller_fmu::control::force_closure::Eq34Form;
use parcel_lift::experiments::{self as ex, GridOptions, Variant};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("parcel-lift-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_thesis_s_failing_8_kg_cell_succeeds_and_its_printed_eq34_needs_the_slip_loop() {
    // Table 4.3, 8 kg / 0.2 m: the one failure of the thesis's mass grid.
    let cells = [ex::TABLE_4_3[5]];
    assert_eq!((cells[0].mass, cells[0].size, cells[0].thesis_success), (8.0, 0.2, false));
    let out = temp_dir("grid");
    let opts = GridOptions { out: &out, jobs: 2, resume: false };
    let results = ex::run_grid("t43", &cells, &Variant::GRID, &opts).unwrap();
    let by = |eq34| results.iter().find(|r| r.variant.eq34 == eq34).unwrap();
    assert!(by(Eq34Form::Physics).verdicts.thesis.success, "{:?}", by(Eq34Form::Physics).verdicts);
    // ×μ instead of ÷μ squeezes μ² = 0.64 times too little: the parcel slides as it lifts, and
    // the slip loop raises the squeeze above what eq. 3.4 as printed asks for, which places it
    // (measured 115.1 N, 1.22× the printed 94.2 N, since the regrasp's probe lifts it slowly:
    // more than 1.5× before).
    let printed = by(Eq34Form::Thesis);
    let eq34_printed = 1.5 * 8.0 * 9.81 * 0.8;
    assert!(printed.verdicts.thesis.success && printed.max_internal_force_n > 1.15 * eq34_printed && printed.max_slip_m > 0.005, "{printed:?}");
    for f in ["cells.jsonl", "results.csv", "results.json", "table.md", "cells.png"] {
        assert!(out.join("t43").join(f).is_file(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("t43/table.md")).unwrap();
    // The thesis failed it; both forms of eq. 3.4 place it by the thesis's criterion (a column
    // per variant and criterion).
    assert!(table.contains("| **0/1** | **1/1** | **") && table.contains("eq34=physics,adaptive=on, cell criterion"), "{table}");

    // --resume runs nothing that is already in the journal.
    let again = ex::run_grid("t43", &cells, &Variant::GRID, &GridOptions { resume: true, ..opts }).unwrap();
    assert_eq!(again, results);
    let journal = std::fs::read_to_string(out.join("t43/cells.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 2);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn an_unreachable_start_is_reported_not_run() {
    // Beyond table 4.5: start x = 0.4 m is out of arm 1's reach at the default base spacing.
    let c = ex::Cell { start_x: 0.4, ..ex::TABLE_4_5[2] };
    let out = temp_dir("reach");
    let r = ex::run_grid("t45", &[c], &Variant::GRID[..1], &GridOptions { out: &out, jobs: 1, resume: false }).unwrap();
    assert!(!r[0].success);
    assert!(r[0].failure.as_deref().unwrap().starts_with("unreachable"), "{:?}", r[0].failure);
    assert!(out.join("t45/cells.png").is_file());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_thesis_s_failing_com_and_start_cells_succeed() {
    // Table 4.5, start x = 0.2 m, which the bases at ±0.9 m could not reach; table 4.6, the 4 s
    // trajectory of the 7 kg parcel with its CoM at +x. (Table 4.4's 7 kg cell with its CoM at
    // −y, which the thesis fails, succeeded here until issue 13's timing: the 0.3 m parcel's 2 s
    // carry now runs at the steeper tool pitch that keeps it inside the velocity limits, and
    // there the parcel slips; see the grid test below.)
    let v = Variant::GRID[0];
    for c in [ex::TABLE_4_5[2], ex::TABLE_4_6[1]] {
        let e = ex::run_scenario(&ex::cell_scenario(&c, &v)).unwrap();
        let s = &e.summary;
        assert!(s.verdicts.thesis.success, "{c:?}: {:?}", s.verdicts);
        assert!(s.max_parcel_spin_rad < 0.15, "{c:?}: spin {} rad", s.max_parcel_spin_rad);
    }
}

#[test]
fn ablations_show_each_mechanism_is_needed() {
    // The counterfactuals behind the analysis, a reduced set: without the spin loop and the
    // regrasps the 7 kg parcel with its CoM off the grasp axis turns by more than 20°; without the slip loop the
    // 15 kg parcel slips (table 4.3 extended); with the bases at ±0.9 m, x = 0.2 m is refused.
    let out = temp_dir("ablations");
    let a = ex::run_ablations(&out).unwrap();
    let by = |table: &str, change: &str| &a.iter().find(|x| x.table == table && x.change == change).unwrap().result;
    // (The default 7 kg +y cell misses its target since issue 13's pitch choice, see the grid
    // test below; without the spin loop it turns further still.)
    // Without the spin loop a regrasp nearer the CoM still holds it: only with both off it turns.
    let (default, off) = (by("table-4.4", "default"), by("table-4.4", "spin loop and regrasps off"));
    assert!(off.max_parcel_spin_rad > 20f64.to_radians() && off.max_parcel_spin_rad > default.max_parcel_spin_rad, "{off:?}");
    // The 15 kg parcel (11 kg before issue 13's timing chose a steeper tool pitch, at which an
    // 11 kg parcel no longer slides) slips out without the slip loop and is placed with it.
    let (default, off) = (by("table-4.3-extended", "default"), by("table-4.3-extended", "slip loop off"));
    assert!(default.verdicts.thesis.success, "{default:?}");
    assert_eq!(off.verdicts.thesis.failure(), Some("slipped"), "{off:?}");
    assert!(by("table-4.5", "bases at ±0.9 m").failure.as_deref().unwrap().starts_with("unreachable"));
    for f in ["results.csv", "results.json", "table.md", "spin.png"] {
        assert!(out.join("ablations").join(f).is_file(), "{f}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn joint_maxima_of_a_slow_trajectory_stay_under_the_datasheet() {
    // Table 4.9's claim: with a 4 s trajectory every joint stays within its velocity limit.
    let c = ex::Cell { mass: 3.0, size: 0.2, com: [0.0; 3], start_x: 0.0, duration: 4.0, thesis_success: true };
    let v = Variant { eq34: Eq34Form::Physics, adaptive: true };
    let e = ex::run_scenario(&ex::cell_scenario(&c, &v)).unwrap();
    let (max, _) = ex::joint_maxima(&e, "velocity");
    for j in 0..7 {
        assert!(max[j] < parcel_lift::master::velocity_limits()[j], "A{}: {} rad/s", j + 1, max[j]);
    }
    assert!(max[1] > 0.3, "the arms moved");
}

#[test]
fn figure_experiments_write_their_numbers_and_pictures() {
    use parcel_lift::figures::run_figure;
    let out = temp_dir("figures");
    // Table 4.2: adaptive below the thesis's 0.00046 m², non-adaptive above adaptive.
    let t42 = run_figure("table-4.2", &out).unwrap();
    let get = |n: &parcel_lift::figures::FigureNumbers, k: &str| n.values.iter().find(|(name, _, _)| name == k).unwrap().1;
    let (adaptive, fixed) = (get(&t42, "adaptive_carry_mse_m2"), get(&t42, "non_adaptive_carry_mse_m2"));
    assert!(adaptive < 0.00046 && fixed > adaptive, "adaptive {adaptive}, non-adaptive {fixed}");
    assert!(get(&t42, "adaptive_feedback_rms_nm") < get(&t42, "non_adaptive_feedback_rms_nm"));
    // Table 4.1: the thesis's chosen joints, A2 and A4, estimate each arm's 2 kg within 5 %.
    let t41 = run_figure("table-4.1", &out).unwrap();
    for k in ["A2_mean_kg", "A4_mean_kg"] {
        assert!((get(&t41, k) - 2.0).abs() < 0.1, "{k} = {}", get(&t41, k));
    }
    for f in ["table-4.2/tracking_adaptive.png", "table-4.2/torques_non_adaptive.png", "table-4.1/per_joint_estimates.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 10_000, "{f}");
    }
    let csv = std::fs::read_to_string(out.join("table-4.2/results.csv")).unwrap();
    assert!(csv.starts_with("quantity,value,thesis\n") && csv.contains("adaptive_carry_mse_m2,"), "{csv}");
    assert!(run_figure("fig-9.9", &out).is_err());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn tracking_force_torque_and_estimate_figures_state_their_headline_numbers() {
    use parcel_lift::figures::run_figure;
    let out = temp_dir("figures2");
    let get = |n: &parcel_lift::figures::FigureNumbers, k: &str| n.values.iter().find(|(name, _, _)| name == k).unwrap().1;
    // Fig. 4.2: the non-adaptive 5 kg carry tracks better than the thesis's 0.00305 m².
    let f42 = run_figure("fig-4.2", &out).unwrap();
    assert!(get(&f42, "carry_mse_m2") < 0.00305, "{}", get(&f42, "carry_mse_m2"));
    // Fig. 4.3: the sine in x is followed and the parcel placed.
    let f43 = run_figure("fig-4.3", &out).unwrap();
    assert!(get(&f43, "final_error_m") < 0.02);
    // Figs. 4.4–4.5: a larger K_fi tracks the push force more closely.
    let f44 = run_figure("fig-4.4-4.5", &out).unwrap();
    assert!(get(&f44, "kfi_20_max_force_error_n") < get(&f44, "kfi_1_max_force_error_n"));
    // Figs. 4.6–4.7: the heavier parcel needs more feedback torque without the estimate.
    let f46 = run_figure("fig-4.6-4.7", &out).unwrap();
    assert!(get(&f46, "5kg_non_adaptive_feedback_rms_nm") > get(&f46, "1kg_non_adaptive_feedback_rms_nm"));
    // Fig. 4.9: both trajectories estimate the 4 kg parcel within 5 %.
    let f49 = run_figure("fig-4.9", &out).unwrap();
    for k in ["4s_mass_estimate_kg", "2s_mass_estimate_kg"] {
        assert!((get(&f49, k) - 4.0).abs() < 0.2, "{k} = {}", get(&f49, k));
    }
    for f in ["fig-4.2/tracking.png", "fig-4.3/tracking.png", "fig-4.4-4.5/force_tracking.png", "fig-4.6-4.7/torques_5kg_non_adaptive.png", "fig-4.9/mass_estimate.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 10_000, "{f}");
    }
    std::fs::remove_dir_all(&out).unwrap();
}

/// Cells that are refused at construction (starts out of reach): the journal's machinery
/// without running an episode.
fn unreachable_cells() -> Vec<ex::Cell> {
    [0.4, 0.45, 0.5].iter().map(|&x| ex::Cell { start_x: x, ..ex::TABLE_4_5[2] }).collect()
}

#[test]
fn resume_continues_from_a_journal_cut_in_the_middle_of_a_line() {
    let cells = unreachable_cells();
    let out = temp_dir("resume-cut");
    let opts = GridOptions { out: &out, jobs: 2, resume: false };
    let full = ex::run_grid("cut", &cells, &Variant::GRID, &opts).unwrap();
    assert_eq!(full.len(), 6);
    let path = out.join("cut/cells.jsonl");
    let journal = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = journal.lines().collect();
    assert_eq!(lines.len(), 6);

    // A journal that resume reads: a result that was never computed this way stays as written.
    let mut forged: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    forged["failure"] = "unreachable: forged".into();
    // Killed while writing the fourth line: three whole lines and half of one.
    let cut = format!("{forged}\n{}\n{}\n{}", lines[1], lines[2], &lines[3][..lines[3].len() / 2]);
    std::fs::write(&path, &cut).unwrap();
    let resumed = ex::run_grid("cut", &cells, &Variant::GRID, &GridOptions { resume: true, ..opts }).unwrap();
    let key = |r: &ex::CellResult| (r.index, r.variant);
    let forged_key: (usize, Variant) = (forged["index"].as_u64().unwrap() as usize, serde_json::from_value(forged["variant"].clone()).unwrap());
    for r in &resumed {
        let want = if key(r) == forged_key { Some("unreachable: forged") } else { full.iter().find(|f| key(f) == key(r)).unwrap().failure.as_deref() };
        assert_eq!(r.failure.as_deref(), want, "{:?}", key(r));
    }
    // Every cell exactly once, every line whole.
    let journal = std::fs::read_to_string(&path).unwrap();
    assert!(journal.ends_with('\n'));
    let mut keys: Vec<_> = journal.lines().map(|l| key(&serde_json::from_str::<ex::CellResult>(l).expect("a whole line"))).collect();
    keys.sort();
    let mut want: Vec<_> = full.iter().map(key).collect();
    want.sort();
    assert_eq!(keys, want);

    // A damaged whole line is an error, not a silent rerun.
    std::fs::write(&path, format!("{}\n{{not json}}\n", lines[0])).unwrap();
    let err = ex::run_grid("cut", &cells, &Variant::GRID, &GridOptions { resume: true, ..opts }).unwrap_err();
    assert!(format!("{err:#}").contains("damaged at line 2"), "{err:#}");
    std::fs::remove_dir_all(&out).unwrap();
}

/// `parcel-lift experiment table-4.6 --controller native` with `extra` flags into `out`.
fn experiment_command(out: &std::path::Path, extra: &[&str]) -> std::process::Command {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_parcel-lift"));
    cmd.args(["experiment", "table-4.6", "--controller", "native", "--out"]).arg(out).args(extra);
    cmd.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null());
    cmd
}

#[test]
fn a_killed_run_resumes_to_the_same_files_as_an_uninterrupted_one_with_other_jobs() {
    // Table 4.6 (3 cells × 2 variants): once with --jobs 2, once with --jobs 1 killed after its
    // first finished cell and resumed. Each cell is in the journal exactly once, and the two
    // processes write byte-identical results.
    let (a, b) = (temp_dir("kill-a"), temp_dir("kill-b"));
    let mut killed = experiment_command(&b, &["--jobs", "1"]).spawn().unwrap();
    let journal = b.join("table-4.6/cells.jsonl");
    let lines = |p: &std::path::Path| std::fs::read_to_string(p).map_or(0, |t| t.lines().count());
    while lines(&journal) == 0 {
        assert!(killed.try_wait().unwrap().is_none(), "the run ended before it was killed");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    killed.kill().unwrap();
    killed.wait().unwrap();
    let before = lines(&journal);
    assert!((1..6).contains(&before), "killed mid-way: {before} of 6 cells");
    assert!(!b.join("table-4.6/results.json").exists(), "the killed run wrote no report");

    let status = experiment_command(&a, &["--jobs", "2"]).status().unwrap();
    assert!(status.success());
    let status = experiment_command(&b, &["--jobs", "1", "--resume"]).status().unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&journal).unwrap();
    let mut keys: Vec<(usize, String)> = text
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).expect("a whole line");
            (v["index"].as_u64().unwrap() as usize, v["variant"].to_string())
        })
        .collect();
    keys.sort();
    let n = keys.len();
    keys.dedup();
    assert_eq!((n, keys.len()), (6, 6), "every cell once: {text}");
    // Table 4.6 of the README: 3/3 with either form of eq. 3.4.
    let results: Vec<ex::CellResult> = serde_json::from_slice(&std::fs::read(a.join("table-4.6/results.json")).unwrap()).unwrap();
    assert_eq!(results.iter().filter(|r| r.verdicts.thesis.success).count(), 6, "{results:?}");
    for f in ["results.csv", "results.json", "table.md", "cells.png"] {
        let (x, y) = (std::fs::read(a.join("table-4.6").join(f)).unwrap(), std::fs::read(b.join("table-4.6").join(f)).unwrap());
        assert!(x == y, "{f} differs between --jobs 2 and the killed and resumed --jobs 1");
    }
    std::fs::remove_dir_all(&a).unwrap();
    std::fs::remove_dir_all(&b).unwrap();
}

#[test]
fn the_first_failing_masses_are_21_kg_for_both_sizes() {
    // Table 4.3 extended upward fails first at 21 kg (0.2 m and 0.3 m; the 0.3 m parcel slips
    // 30.2 mm against the 30 mm bound since the estimate starts from a 4 kg prior, at 22 kg from
    // 0 kg) since the squeeze is capped at what the arms' torques can push (issue 15; 19 and 19 kg before, when the slip
    // loop's squeeze saturated the wrists; 12, 12 and 14 kg before issue 13's timing, outside
    // the velocity limits). The pair on each side of each limit (the search below them, 8 kg up,
    // is `experiment table-4.3-extended`).
    let v = [Variant::GRID[0]];
    let pairs = [(0.2, 20.0), (0.3, 20.0)];
    let cells: Vec<ex::Cell> = pairs
        .iter()
        .flat_map(|&(size, ok)| [ok, ok + 1.0].map(|mass| ex::Cell { mass, size, com: [0.0; 3], start_x: 0.0, duration: 2.0, thesis_success: false }))
        .collect();
    let out = temp_dir("mass-limit");
    let r = ex::run_grid("limit", &cells, &v, &GridOptions { out: &out, jobs: 2, resume: false }).unwrap();
    for (k, &(size, ok)) in pairs.iter().enumerate() {
        let (heaviest, first) = (&r[2 * k], &r[2 * k + 1]);
        assert!(heaviest.verdicts.thesis.success, "{size} m, {ok} kg: {:?}", heaviest.verdicts);
        assert_eq!(first.verdicts.thesis.failure(), Some("slipped"), "{size} m, {} kg", ok + 1.0);
    }
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_robustness_grids_succeed_in_every_cell() {
    // Tables 4.3, 4.4 and 4.5 succeed in every cell (18/18, 18/18, 8/8) with either form of
    // eq. 3.4 by the thesis's criterion (4.6's 3/3 is checked by the killed-run test above).
    // Table 4.4's ±y centres of mass slipped or missed in four cells after issue 13's steeper
    // tool pitch, until the squeeze was capped at what the arms' torques can push (issue 15).
    // With eq. 3.4's physics form every cell of 4.3–4.6 also passes the cell's criterion, which
    // stops a joint past its datasheet velocity (issue 13): table 4.6's 7 kg parcel heavier
    // on one fingertip needed the levelled grasp line, 4.5's x = 0.2 m cells the retreat's margin.
    let out = temp_dir("grids");
    let opts = GridOptions { out: &out, jobs: 2, resume: false };
    for (name, cells) in [("t43", &ex::TABLE_4_3[..]), ("t44", &ex::TABLE_4_4[..]), ("t45", &ex::TABLE_4_5[..]), ("t46", &ex::TABLE_4_6[..])] {
        let r = ex::run_grid(name, cells, &Variant::GRID, &opts).unwrap();
        let mut failed: Vec<_> =
            r.iter().filter(|r| !r.verdicts.thesis.success).map(|r| (r.index, r.variant.eq34, r.verdicts.thesis.failure().map(str::to_string))).collect();
        failed.sort_by_key(|f| (f.0, f.1 == Eq34Form::Thesis));
        assert_eq!(failed, vec![], "{name}");
        let cell_failed: Vec<_> =
            r.iter().filter(|r| r.variant.eq34 == Eq34Form::Physics && !r.verdicts.cell.success).map(|r| (r.index, r.verdicts.cell.failure().map(str::to_string))).collect();
        assert_eq!(cell_failed, vec![], "{name}, the cell's criterion");
        assert_eq!(r.len(), 2 * cells.len());
    }
    std::fs::remove_dir_all(&out).unwrap();
}
