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
fn the_thesis_s_failing_8_kg_cell_succeeds_and_its_printed_eq34_does_not_at_mu_0_8() {
    // Table 4.3, 8 kg / 0.2 m: the one failure of the thesis's mass grid.
    let cells = [ex::TABLE_4_3[5]];
    assert_eq!((cells[0].mass, cells[0].size, cells[0].thesis_success), (8.0, 0.2, false));
    let out = temp_dir("grid");
    let opts = GridOptions { out: &out, jobs: 2, resume: false };
    let results = ex::run_grid("t43", &cells, &Variant::GRID, &opts).unwrap();
    let by = |eq34| results.iter().find(|r| r.variant.eq34 == eq34).unwrap();
    assert!(by(Eq34Form::Physics).success, "{:?}", by(Eq34Form::Physics).failure);
    // ×μ instead of ÷μ squeezes μ² = 0.64 times too little: the parcel slips.
    assert!(!by(Eq34Form::Thesis).success);
    for f in ["cells.jsonl", "results.csv", "results.json", "table.md"] {
        assert!(out.join("t43").join(f).is_file(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("t43/table.md")).unwrap();
    assert!(table.contains("**0/1**") && table.contains("**1/1**"), "{table}");

    // --resume runs nothing that is already in the journal.
    let again = ex::run_grid("t43", &cells, &Variant::GRID, &GridOptions { resume: true, ..opts }).unwrap();
    assert_eq!(again, results);
    let journal = std::fs::read_to_string(out.join("t43/cells.jsonl")).unwrap();
    assert_eq!(journal.lines().count(), 2);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn an_unreachable_start_is_reported_not_run() {
    // Table 4.5, start x = 0.2 m: beyond arm 1's reach at a 0.9 m base spacing.
    let c = ex::TABLE_4_5[2];
    assert_eq!(c.start_x, 0.2);
    let out = temp_dir("reach");
    let r = ex::run_grid("t45", &[c], &Variant::GRID[..1], &GridOptions { out: &out, jobs: 1, resume: false }).unwrap();
    assert!(!r[0].success);
    assert!(r[0].failure.as_deref().unwrap().starts_with("unreachable"), "{:?}", r[0].failure);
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
        assert!(max[j] < parcel_lift::master::VELOCITY_LIMITS[j], "A{}: {} rad/s", j + 1, max[j]);
    }
    assert!(max[1] > 0.3, "the arms moved");
}
