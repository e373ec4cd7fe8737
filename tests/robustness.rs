//! Robust over the envelope (issue 15): parcels of the `thesis` campaign that failed before a
//! fix and succeed after it, each run exactly as `parcel-lift campaign --envelope thesis
//! --seed 1 --replay INDEX` runs it (MuJoCo, native controller, limits enforced).

use parcel_lift::envelope::Envelope;
use parcel_lift::experiments::run_scenario;

/// Episode `index` of the `thesis` envelope at seed 1: its drawn mass and CoM (checked, so a
/// change to the draws cannot swap the parcel under the test) and its summary.
fn thesis_episode(index: u64, mass_kg: f64, com_m: [f64; 3]) -> parcel_lift::master::Summary {
    let envelope = Envelope::load("thesis").expect("built in");
    let draw = envelope.draw(1, index);
    assert!((draw.mass_kg - mass_kg).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
    assert!(draw.com_m.iter().zip(&com_m).all(|(a, b)| (a - b).abs() < 1e-3), "episode {index} draws CoM {:?}", draw.com_m);
    run_scenario(&envelope.scenario(&draw)).expect("runs").summary
}

/// The release. A parcel whose CoM is off the grasp axis in y turns the tools about the push
/// axis in the carry, against the wrists' stiffness, held by torsional friction. Before the
/// fix the release dropped the payload model and the spin moment at once, reset the
/// integrators, and left the deflection in the orientation target; the wrists then whipped as
/// the squeeze let go (A7 at 1.53× its datasheet speed here, 17 of 400 episodes stopped so).
/// Now the release continues the carry's last target, lowers the parcel onto the floor,
/// ramps the payload and the moment down with the squeeze and fades the deflection out.
#[test]
fn a_parcel_turning_the_wrists_is_released_inside_the_velocity_limits() {
    // 5.64 kg, 0.39 × 0.36 × 0.30 m, CoM 0.040 m off in −y, 3.2 s carry.
    let s = thesis_episode(232, 5.643, [0.0, -0.040, 0.0]);
    assert!(s.velocity_stop.is_none(), "stopped: {:?}", s.velocity_stop);
    assert!(s.success, "{:?}: {:?}", s.failure, s.failure_detail);
    // Measured 6.4 mm from the place (the cell's bound is 10 mm).
    assert!(s.final_position_error_m < 0.008, "{}", s.final_position_error_m);
}

#[test]
fn a_lighter_parcel_with_a_far_off_centre_of_mass_is_released_inside_the_limits() {
    // 6.0 kg, 0.35 × 0.35 × 0.30 m, CoM 0.030 m off in −y: A7 reached 1.72× its datasheet
    // speed at the end of the release before the fix.
    let s = thesis_episode(297, 5.966, [0.0, -0.030, 0.0]);
    assert!(s.velocity_stop.is_none(), "stopped: {:?}", s.velocity_stop);
    assert!(s.success, "{:?}: {:?}", s.failure, s.failure_detail);
}

/// The squeeze within the arms' torques. A parcel with its CoM off the grasp axis in y asks the
/// spin loop for a large torsional squeeze (eq. 3.4's torsional analogue); before the cap the
/// push it commanded needed more than A6's 40 N·m datasheet torque, A6 saturated and its wrist
/// whipped (1.10× its velocity limit here; 14 of 400 episodes stopped on A6 in the carry). Now
/// the squeeze is capped at what each arm can push inside 80 % of its joint torques.
#[test]
fn a_parcel_needing_more_squeeze_than_the_wrist_can_push_is_carried_inside_the_limits() {
    // 5.63 kg, 0.28 × 0.28 × 0.36 m, CoM 0.053 m off in −y, start x 0.15 m, 3.2 s carry.
    let s = thesis_episode(4, 5.634, [0.0, -0.053, 0.0]);
    assert!(s.velocity_stop.is_none(), "stopped: {:?}", s.velocity_stop);
    assert!(s.torque_saturated_s.iter().flatten().all(|&t| t == 0.0), "saturated: {:?}", s.torque_saturated_s);
    assert!(s.success, "{:?}: {:?}", s.failure, s.failure_detail);
}
