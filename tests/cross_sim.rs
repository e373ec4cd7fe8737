//! Cross-simulator validation, reduced: the 5 kg / 0.2 m / 2 s case with the default
//! controller parameters and fig. 4.2's (non-adaptive) case on MuJoCo and rapier, through the
//! experiment's own machinery (tables, CSV, JSON, overlay picture).

use parcel_lift::cross_sim::{self, Case, PlantResult};
use parcel_lift::experiments::{TABLE_4_3, Variant};
use parcel_lift::master::Scenario;
use parcel_lift::plants::PlantKind;

#[test]
fn five_kilograms_succeeds_on_rapier_and_both_plants_estimate_the_same_mass() {
    // The table 4.3 cell 5 kg / 0.2 m under the physics form of eq. 3.4 is the default scenario.
    let cell = TABLE_4_3[2];
    assert_eq!((cell.mass, cell.size, cell.duration), (5.0, 0.2, 2.0));
    let default = Case { group: "table-4.3", cell, variant: Variant::GRID[0] };
    let sc = parcel_lift::experiments::cell_scenario(&cell, &default.variant);
    assert_eq!(sc.controller, Scenario::default().controller, "the cell runs the default controller parameters");
    let cases = vec![(default, PlantKind::BOTH.to_vec()), (cross_sim::fig_4_2_case(), PlantKind::BOTH.to_vec())];
    let out = std::env::temp_dir().join(format!("parcel-lift-cross-sim-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let rows = cross_sim::run(&cases, &out, 2).unwrap();
    for row in &rows {
        let get = |p| -> &PlantResult { row.results.iter().find(|r| r.plant == p).unwrap() };
        let (mj, ra) = (get(PlantKind::Mujoco), get(PlantKind::Rapier));
        eprintln!("{}: {mj:?}\n{ra:?}", row.case.group);
        assert!(mj.success, "{:?}", mj.failure);
        assert!(ra.success, "rapier: {:?}", ra.failure);
        assert!(ra.final_position_error_m < 0.01, "rapier final error {}", ra.final_position_error_m);
        let rel = (ra.mass_estimate_kg - mj.mass_estimate_kg).abs() / mj.mass_estimate_kg;
        assert!(rel < 0.05, "m̂ rapier {} vs MuJoCo {}", ra.mass_estimate_kg, mj.mass_estimate_kg);
        assert!(ra.max_slip_m < 0.01, "rapier slip {}", ra.max_slip_m);
        // The carry's peak squeeze, rapier over MuJoCo, pinned within ±0.05. Measured 1.000 in
        // both cases (80.4 against 80.4 N) since every parcel is set down vertically
        // (`schedule.set_down_level`); the default case gave 1.108 (89.6 against 80.8 N) while
        // a level parcel was carried onto the floor on the carry's last slope, and does again
        // with the set-down of level parcels off.
        let ratio = ra.carry_peak_force_n / mj.carry_peak_force_n;
        let measured = 1.000;
        assert!(
            (ratio - measured).abs() < 0.05,
            "{}: carry peak rapier {} vs MuJoCo {} (ratio {ratio}, measured {measured})",
            row.case.group,
            ra.carry_peak_force_n,
            mj.carry_peak_force_n
        );
    }
    let dir = out.join(cross_sim::NAME);
    for f in ["results.csv", "results.json", "table.md"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    assert!(std::fs::metadata(dir.join("fig-4.2-overlay.png")).unwrap().len() > 10_000);
    let md = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(md.contains("**1/1**") && md.contains("agree on success"), "{md}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn without_spin_friction_the_centred_parcel_turns_about_the_squeeze_axis() {
    // rapier's bare point contacts (no torsional friction): the default 5 kg case's parcel turns
    // about the line through the two contacts during the carry (measured: 11° since the squeeze
    // is capped at what the arms' torques can push, 48° before the cap); with the emulated spin
    // friction it stays within a degree. The
    // limits only reported: the turning parcel drags the wrists past them, and the turn is what
    // is measured.
    let sc = Scenario { limits: parcel_lift::limits::LimitMode::Report, ..Scenario::default() };
    let run = |p| cross_sim::plant_result(p, &parcel_lift::experiments::run_scenario_on(p, &sc).unwrap());
    let (point, spin) = (run(PlantKind::RapierPoint), run(PlantKind::Rapier));
    eprintln!("{point:?}\n{spin:?}");
    assert!(point.max_carry_tilt_deg > 5.0 && point.max_carry_tilt_deg > 10.0 * spin.max_carry_tilt_deg, "tilt {}° against {}°", point.max_carry_tilt_deg, spin.max_carry_tilt_deg);
    assert!(spin.success && spin.max_carry_tilt_deg < 10.0, "{spin:?}");
}
