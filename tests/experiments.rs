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
    assert!(by(Eq34Form::Physics).success, "{:?}", by(Eq34Form::Physics).failure);
    // ×μ instead of ÷μ squeezes μ² = 0.64 times too little: the parcel slides as it lifts, and
    // the slip loop raises the squeeze above what eq. 3.4 as printed asks for, which places it.
    let printed = by(Eq34Form::Thesis);
    let eq34_printed = 1.5 * 8.0 * 9.81 * 0.8;
    assert!(printed.success && printed.max_internal_force_n > 1.5 * eq34_printed, "{printed:?}");
    for f in ["cells.jsonl", "results.csv", "results.json", "table.md", "cells.png"] {
        assert!(out.join("t43").join(f).is_file(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("t43/table.md")).unwrap();
    assert!(table.contains("**0/1** | **1/1** | **1/1**"), "{table}");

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
    // Table 4.4, 7 kg, CoM −0.075 m in y (the thesis fails it): the spin loop holds the parcel
    // level through torsional friction; table 4.5, start x = 0.2 m, which the bases at ±0.9 m
    // could not reach; table 4.6, the 4 s trajectory of the 7 kg parcel with its CoM at +x.
    let v = Variant::GRID[0];
    for c in [ex::TABLE_4_4[15], ex::TABLE_4_5[2], ex::TABLE_4_6[1]] {
        let e = ex::run_scenario(&ex::cell_scenario(&c, &v)).unwrap();
        let s = &e.summary;
        assert!(s.success, "{c:?}: {:?}", s.failure);
        assert!(s.max_parcel_spin_rad < 0.15, "{c:?}: spin {} rad", s.max_parcel_spin_rad);
    }
}

#[test]
fn ablations_show_each_mechanism_is_needed() {
    // The counterfactuals behind the analysis, a reduced set: without the spin loop the 7 kg
    // parcel with its CoM off the grasp axis turns by more than 20°; without the slip loop the
    // 11 kg parcel slips (table 4.3 extended); with the bases at ±0.9 m, x = 0.2 m is refused.
    let out = temp_dir("ablations");
    let a = ex::run_ablations(&out).unwrap();
    let by = |table: &str, change: &str| &a.iter().find(|x| x.table == table && x.change == change).unwrap().result;
    assert!(by("table-4.4", "default").success);
    assert!(by("table-4.4", "spin loop off").max_parcel_spin_rad > 20f64.to_radians());
    assert!(by("table-4.3-extended", "default").success);
    assert_eq!(by("table-4.3-extended", "slip loop off").failure.as_deref(), Some("slipped"));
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
