//! What success means (issue 20), on whole episodes: a parcel set down on another face passes
//! the thesis's criterion (the final position) and fails the cell's (`tilted`).

use parcel_lift::criterion::Criterion;
use parcel_lift::experiments::{Cell, Variant, cell_scenario, run_scenario};

#[test]
fn a_parcel_set_down_on_its_side_is_tilted_by_the_cells_criterion_and_placed_by_the_thesiss() {
    // Table 4.4's parcel with its CoM 0.075 m off the grasp axis in y, without the spin loop or
    // regrasps and with a hard pad (μ_t = 0.01 m, world and belief): its weight turns it about the
    // grasp axis until the CoM hangs below, and it is set down on another face near the place.
    let c = Cell { mass: 5.0, size: 0.3, com: [0.0, 0.075, 0.0], start_x: 0.0, duration: 2.0, thesis_success: true };
    let mut sc = cell_scenario(&c, &Variant::GRID[0]);
    sc.controller.force_closure.spin_bandwidth = 0.0;
    sc.controller.schedule.max_regrasps = 0;
    sc.scene.torsional_friction = 0.01;
    sc.controller.force_closure.mu_torsion = 0.01;
    sc.criterion = Criterion::Thesis;
    let s = run_scenario(&sc.consistent()).expect("runs").summary;
    assert!(s.success && s.verdicts.thesis.success, "{:?}", s.verdicts);
    assert!(!s.verdicts.cell.success && s.verdicts.cell.failed("tilted"), "{:?}", s.verdicts);
    // Measured 90.0°: on its side.
    assert!((s.placement.tilt_deg - 90.0).abs() < 5.0, "{:?}", s.placement);
    let tilted = s.verdicts.cell.failed.iter().find(|f| f.check == "tilted").unwrap();
    assert!(tilted.detail.starts_with("tilt 90."), "{}", tilted.detail);
}
