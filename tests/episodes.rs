//! Whole pick-and-place episodes on the MuJoCo plant through the native controller (thesis
//! §4.2–4.4 at the default 2 s trajectory), asserting the headline numbers.

use controller_fmu::control::{Controller, Phase};
use mujoco_plant::MujocoPlant;
use parcel_lift::master::{Episode, NativeBackend, Scenario, run_episode};
use parcel_lift::record::timeseries_csv;

fn scenario(mass: f64, size: f64, adaptive: bool) -> Scenario {
    let mut sc = Scenario::default();
    sc.scene.parcel_mass = mass;
    sc.scene.parcel_size = [size; 3];
    sc.controller.estimator.adaptive = adaptive;
    sc.consistent()
}

fn run(sc: &Scenario) -> Episode {
    let controller = Controller::new(sc.controller).expect("valid parameters");
    let mut plant = MujocoPlant::new(&sc.scene).expect("valid scene");
    run_episode(&mut plant, &mut NativeBackend(controller), sc).expect("episode runs")
}

#[test]
fn five_kilograms_adaptive_meets_the_targets() {
    let e = run(&scenario(5.0, 0.2, true));
    let s = &e.summary;
    eprintln!("{s:#?}");
    // The default episode succeeds by both criteria: placed within 10 mm, level, unturned,
    // resting, inside every datasheet velocity; and within the thesis's 50 mm.
    assert!(s.verdicts.cell.success && s.verdicts.thesis.success, "{:?}", s.verdicts);
    assert!(s.placement.tilt_deg < 1.0 && s.placement.yaw_error_deg.abs() < 1.0, "{:?}", s.placement);
    // Measured 3.230e-6 m², 0.45 mm and 5.0007 kg with the payload's inertia along the vertical
    // in the model (3.841e-6 m², 1.33 mm, 5.0008 kg before, with A3's hold carrying its share of
    // the push and the yaw levelled; 4.079e-6 m², 1.44 mm, 5.0004 kg before those); 4.079e-6 m² with the carry
    // started by the regrasp's probe lift (4.105e-6 m², 0.9 mm, 4.994 kg before). 4.105e-6 m² since the estimate starts from a
    // 4 kg prior; 4.565e-6 m², 0.9 mm and
    // 4.994 kg from 0 kg, since the wrists level the parcel (issue 15;
    // 4.203e-6 m², 1.22 mm, 4.9953 kg before, with the 2 s carry inside the velocity limits;
    // 7.866e-5 m², 0.284 mm, 4.9289 kg at the configured pitch outside them), pinned tighter
    // than any real change of the controller or the plant would stay.
    assert!((s.position_mse_m2 - 3.230e-6).abs() < 0.05 * 3.230e-6, "carry MSE {}", s.position_mse_m2);
    assert!((s.final_position_error_m - 0.45e-3).abs() < 0.5e-3, "final error {}", s.final_position_error_m);
    assert!((s.mass_estimate_kg - 5.0007).abs() < 0.005 * 5.0007, "m̂ = {}", s.mass_estimate_kg);
    assert!(s.max_slip_m < 0.01, "slip {}", s.max_slip_m);
    assert!(s.max_force_tracking_error_rel < 0.10, "force tracking {}", s.max_force_tracking_error_rel);
    // Both fingertips squeezed through the whole carry.
    let carry = e.samples.iter().filter(|x| x.outputs.phase == Phase::Carry);
    assert!(carry.clone().count() > 400);
    assert!(carry.into_iter().all(|x| x.inputs.normal_force.iter().all(|&f| f > 20.0)));
}

#[test]
fn adaptive_tracks_better_than_non_adaptive() {
    // Thesis table 4.2: the estimate in the model lowers the carry MSE.
    let adaptive = run(&scenario(5.0, 0.2, true)).summary;
    let fixed = run(&scenario(5.0, 0.2, false)).summary;
    assert!(fixed.verdicts.thesis.success, "{:?}", fixed.verdicts);
    // Measured 1.7722e-5 m² with A3's hold carrying its share of the push and the yaw levelled;
    // 1.8660e-5 m² with the carry started by the regrasp's probe lift (2.1455e-5 before;
    // 2.1455e-5 with the carry's end raised by the parcel's sag, 2.0026e-5 before that;
    // 1.7512e-5 before the wrists levelled the parcel; 3.1649e-4 before issue 13's timing),
    // pinned within 5 %.
    assert!((fixed.position_mse_m2 - 1.7722e-5).abs() < 0.05 * 1.7722e-5, "non-adaptive carry MSE {}", fixed.position_mse_m2);
    assert!(
        fixed.position_mse_m2 > adaptive.position_mse_m2,
        "non-adaptive {} vs adaptive {}",
        fixed.position_mse_m2,
        adaptive.position_mse_m2
    );
}

#[test]
fn light_and_heavy_large_parcels_succeed() {
    for mass in [1.0, 7.0] {
        let s = run(&scenario(mass, 0.3, true)).summary;
        assert!(s.verdicts.thesis.success, "{mass} kg: {:?}, final error {}", s.verdicts, s.final_position_error_m);
        assert!((s.mass_estimate_kg - mass).abs() < 0.1 * mass, "{mass} kg: m̂ = {}", s.mass_estimate_kg);
    }
}

#[test]
fn both_arms_push_toward_the_parcel_and_hold_it_in_x() {
    let e = run(&scenario(5.0, 0.2, true));
    let squeeze: Vec<_> = e.samples.iter().filter(|x| x.outputs.phase == Phase::Squeeze).collect();
    let end = squeeze.last().expect("a squeeze phase");
    // The desired push is reached by both arms, and the parcel, squeezed from both sides, stays put.
    for arm in 0..2 {
        let (f, want) = (end.inputs.normal_force[arm], end.outputs.force_desired[arm]);
        assert!(f > 0.9 * want && want > 30.0, "arm {}: {f} N of {want} N", arm + 1);
    }
    assert!(end.inputs.parcel_position[0].abs() < 1e-3, "parcel x {}", end.inputs.parcel_position[0]);
    // Arm 1 (at −x) is left of the parcel, arm 2 right of it.
    assert!(end.outputs.fingertip_position[0][0] < -0.1 && end.outputs.fingertip_position[1][0] > 0.1);
}

#[test]
fn the_parcel_follows_a_sine_in_x() {
    // Fig. 4.3 and the sign of the x loop (eqs. 3.5–3.8): a positive error x_d − x must push
    // the parcel toward +x, so the parcel follows a sine in x with a small lag.
    let mut sc = scenario(3.0, 0.2, true);
    sc.controller.trajectory.sine_x_amplitude = 0.03;
    // Fig. 4.3 is the thesis's run, compared with limits reported: the sine's turns take arm 1's
    // A4 0.1 % past its datasheet velocity (1.3105 > 1.3090 rad/s), which would stop it.
    sc.limits = parcel_lift::limits::LimitMode::Report;
    let e = run(&sc);
    assert!(e.summary.verdicts.thesis.success, "{:?}", e.summary.verdicts);
    let carry: Vec<_> = e.samples.iter().filter(|x| x.outputs.phase == Phase::Carry).collect();
    let peak = carry.iter().max_by(|a, b| a.outputs.parcel_desired[0].total_cmp(&b.outputs.parcel_desired[0])).unwrap();
    assert!(peak.outputs.parcel_desired[0] > 0.025);
    assert!(peak.inputs.parcel_position[0] > 0.02, "parcel x {} at the sine's peak", peak.inputs.parcel_position[0]);
    let worst = carry.iter().map(|x| (x.inputs.parcel_position[0] - x.outputs.parcel_desired[0]).abs()).fold(0.0, f64::max);
    assert!(worst < 0.01, "x tracking error up to {worst} m");
}

#[test]
fn episodes_are_deterministic() {
    let sc = scenario(5.0, 0.2, true);
    let (a, b) = (run(&sc), run(&sc));
    let (csv_a, csv_b) = (timeseries_csv(&a.samples), timeseries_csv(&b.samples));
    assert!(csv_a.len() > 100_000);
    assert!(csv_a == csv_b, "two runs of one scenario differ");
}

/// A recycled record's buffer is the next episode's (no fresh pages to fault in), and the
/// episode it records is the same.
#[test]
fn a_recycled_sample_buffer_records_the_next_episode_unchanged() {
    let sc = scenario(5.0, 0.2, true);
    let first = run(&sc);
    let (buffer, csv) = (first.samples.as_ptr(), timeseries_csv(&first.samples));
    parcel_lift::master::recycle(first);
    let second = run(&sc);
    assert_eq!(second.samples.as_ptr(), buffer, "the buffer was not reused");
    assert_eq!(timeseries_csv(&second.samples), csv);
}
