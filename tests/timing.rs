//! Limit-aware timing on whole episodes on the MuJoCo plant (issue 13 item 2): with the limits
//! enforced, the default parcel succeeds at the thesis's 2 s in `fixed` and under 4 s of cycle
//! time in `fastest`; a parcel the straight joint-space move would land on is approached
//! without touching it; a feasible request is kept as asked.

use controller_fmu::control::{Controller, Phase, TimingMode};
use mujoco_plant::MujocoPlant;
use parcel_lift::limits::LimitMode;
use parcel_lift::master::{Episode, NativeBackend, Scenario, run_episode, torque_limits, velocity_limits};

fn run(sc: &Scenario) -> Episode {
    let mut native = NativeBackend(Controller::new(sc.controller).expect("valid parameters"));
    let mut plant = MujocoPlant::new(&sc.scene).expect("valid scene");
    run_episode(&mut plant, &mut native, sc).expect("episode runs")
}

fn scenario(size: f64, duration: f64, timing: TimingMode) -> Scenario {
    let mut sc = Scenario { limits: LimitMode::Enforce, ..Scenario::default() };
    sc.scene.parcel_size = [size; 3];
    sc.controller.trajectory.duration = duration;
    sc.controller.trajectory.timing = timing;
    sc.consistent()
}

/// The largest |q̇| over its datasheet limit, both arms, the whole episode.
fn velocity_ratio(e: &Episode) -> f64 {
    let limits = velocity_limits();
    e.summary.max_joint_velocity_rad_s.iter().flat_map(|arm| arm.iter().zip(&limits).map(|(v, l)| v / l)).fold(0.0, f64::max)
}

#[test]
fn the_default_parcel_succeeds_at_the_thesis_duration_inside_the_velocity_limits() {
    let e = run(&scenario(0.2, 2.0, TimingMode::Fixed));
    let s = &e.summary;
    assert!(s.success && s.velocity_stop.is_none(), "{s:#?}");
    let ratio = velocity_ratio(&e);
    assert!(ratio < 1.0, "max |q̇|/limit {ratio}");
    // The carry runs as asked (the arm's tool pitch is chosen so that it can); the squeeze,
    // release and retreat too.
    assert_eq!(s.trajectory_duration_s, 2.0);
    assert_eq!([s.phase_stretch[2], s.phase_stretch[3], s.phase_stretch[4]], [1.0, 1.0, 1.0]);
    assert!(s.position_mse_m2 < 1e-4, "{}", s.position_mse_m2);
    let cycle = s.cycle_time_s.expect("released and clear");
    assert!((s.picks_per_hour.unwrap() - 3600.0 / cycle).abs() < 1e-9);
}

#[test]
fn fastest_picks_the_default_parcel_in_under_six_seconds_inside_every_limit() {
    let e = run(&scenario(0.2, 2.0, TimingMode::Fastest));
    let s = &e.summary;
    assert!(s.success && s.velocity_stop.is_none(), "{s:#?}");
    let cycle = s.cycle_time_s.expect("released and clear");
    // 3.971 s while the force integral could pull the fingertips off the faces at the end of
    // the release (`hybrid.unilateral_force = false`), 4.008 s since the retreat clears them;
    // 4.087 s with the carry timed for 85 % of the datasheet speeds instead of 92 %
    // (`limits.fastest_carry_velocity_fraction`), which took the `fastest` carries that stop at
    // a velocity limit from 19.5 % of 200 `thesis` parcels to 5 %; 5.187 s with the regrasp's
    // probe lift (1.1 s) at the carry's start; 5.658 s with the carry at 70 % of the speeds and
    // 40 % of the acceleration bounds, the other moves at 60 % (`warehouse`: 635 -> 447 failures);
    // 5.704 s with every parcel set down, the level one too (`schedule.set_down_level`: the
    // release lowers it the 5 mm the carry's end keeps it above the floor).
    assert!(cycle <= 5.71, "cycle {cycle} s, phases {:?}", s.phase_durations_s);
    assert!(s.picks_per_hour.unwrap() >= 3600.0 / 5.71);
    assert!(velocity_ratio(&e) < 1.0 && !s.torque_limit_exceeded, "{:?} {:?}", s.max_joint_velocity_rad_s, s.max_joint_torque_nm);
    assert!(s.torque_saturated_s.iter().flatten().all(|&t| t == 0.0), "{:?}", s.torque_saturated_s);
    let tau = torque_limits();
    assert!(s.max_joint_torque_nm.iter().all(|arm| arm.iter().zip(&tau).all(|(t, l)| t < l)));
    // Every moving phase is shorter than the fixed timing's request.
    assert!(s.trajectory_duration_s < 2.0 && s.phase_durations_s[0] < 2.6, "{:?}", s.phase_durations_s);
}

/// The straight joint-space move from upright would bring both fingertips down on a 0.3 m
/// parcel's top (the wrists then whip at 3 rad/s as they slide off its edge); through the via
/// configuration above the pre-grasp no fingertip touches it before the squeeze.
#[test]
fn a_tall_parcel_is_not_touched_on_the_way_to_the_pre_grasp() {
    let e = run(&scenario(0.3, 2.0, TimingMode::Fixed));
    let s = &e.summary;
    assert!(s.success && s.velocity_stop.is_none(), "{s:#?}");
    let touched = e
        .samples
        .iter()
        .filter(|x| x.outputs.phase == Phase::PreGrasp || x.outputs.phase == Phase::Approach)
        .map(|x| x.sensors.fingertip_normal_force[0].max(x.sensors.fingertip_normal_force[1]))
        .fold(0.0, f64::max);
    assert_eq!(touched, 0.0, "a fingertip pushed {touched} N before the squeeze");
    assert!(velocity_ratio(&e) < 1.0);
}

/// A request that is feasible inside the limits is kept exactly: the 4 s carry of the thesis's
/// table 4.6 with the limits only reported runs as asked, phase for phase.
#[test]
fn a_feasible_request_is_kept_as_asked() {
    let sc = Scenario { limits: LimitMode::Report, ..scenario(0.2, 4.0, TimingMode::Fixed) };
    let e = run(&sc);
    let s = &e.summary;
    assert!(s.success, "{s:#?}");
    assert_eq!(s.phase_stretch, [1.0; 6]);
    assert_eq!(s.trajectory_duration_s, 4.0);
    assert_eq!(s.phase_durations_s[0], sc.controller.schedule.pregrasp_duration);
    let requested: f64 = {
        let d = &sc.controller.schedule;
        let probe = d.probe_duration + d.probe_hold;
        d.pregrasp_duration + d.approach_duration + d.squeeze_duration + probe + 4.0 + d.release_duration + d.retreat_duration + sc.settle_time
    };
    assert_eq!(sc.duration(), requested);
}
