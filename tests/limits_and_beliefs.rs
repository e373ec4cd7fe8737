//! The master's datasheet limits and the world/belief split, on whole (short) episodes on the
//! MuJoCo plant: a joint driven past its velocity limit is a safety stop under `enforce` and
//! only a report under `report`; a belief that differs from the truth is kept and reported.

use anyhow::Result;
use controller_fmu::control::{Controller, Inputs, Outputs, Params};
use mujoco_plant::MujocoPlant;
use parcel_lift::limits::LimitMode;
use parcel_lift::master::{ControllerBackend, Episode, NativeBackend, Scenario, run_episode, velocity_limits};
use parcel_lift::sensors::{SensorNoise, SensorSpec};

/// The controller, with arm 1's A1 driven at its full torque from 0.5 to 0.55 s: it spins up
/// past its datasheet velocity whatever the controller plans, and is caught again after.
struct SpinA1(NativeBackend);

impl ControllerBackend for SpinA1 {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        self.0.step(inputs, h, outputs)?;
        if (0.5..0.55).contains(&inputs.time) {
            outputs.tau[0][0] = 400.0;
        }
        Ok(())
    }
}

/// The default parcel with a short schedule after the move to the pre-grasp (3.3 s simulated).
fn short_scenario() -> Scenario {
    let mut sc = Scenario::default();
    let s = &mut sc.controller.schedule;
    (s.approach_duration, s.squeeze_duration, s.release_duration, s.retreat_duration) = (0.2, 0.2, 0.1, 0.1);
    sc.controller.trajectory.duration = 0.1;
    sc.settle_time = 0.0;
    sc.consistent()
}

fn run(sc: &Scenario, spin: bool) -> Episode {
    let native = NativeBackend(Controller::new(sc.controller).expect("valid parameters"));
    let mut plant = MujocoPlant::new(&sc.scene).expect("valid scene");
    if spin {
        run_episode(&mut plant, &mut SpinA1(native), sc).expect("episode runs")
    } else {
        run_episode(&mut plant, &mut { native }, sc).expect("episode runs")
    }
}

#[test]
fn a_joint_past_its_velocity_limit_stops_the_episode_under_enforce_only() {
    let limit = velocity_limits()[0];
    let enforce = run(&Scenario { limits: LimitMode::Enforce, ..short_scenario() }, true);
    let s = &enforce.summary;
    assert_eq!(s.failure.as_deref(), Some("velocity_limit"), "{s:#?}");
    assert!(!s.success);
    let stop = s.velocity_stop.as_ref().expect("the stop is described");
    assert_eq!((stop.arm, stop.joint.as_str(), stop.limit_rad_s), (1, "A1", limit));
    assert!(stop.velocity_rad_s > limit && stop.time_s > 0.5 && stop.time_s < 0.55, "{stop:?}");
    // In the joint-space move to the pre-grasp, and said so in the failure's detail.
    assert_eq!(stop.phase, "pre_grasp");
    assert!(s.failure_detail.as_deref().is_some_and(|d| d.ends_with("(pre_grasp)")), "{:?}", s.failure_detail);
    // It stopped at once: the last sample is the one over the limit, the one before is not.
    let last = enforce.samples.last().unwrap();
    assert_eq!(last.sensors.time, stop.time_s);
    assert!(enforce.samples[enforce.samples.len() - 2].sensors.qd[0][0].abs() <= limit);
    assert!(stop.time_s < short_scenario().duration() - 0.1, "stopped at {} s", stop.time_s);

    // Without the wrist's speed shield: braking the whipped wrist as the arm recovers moves
    // this 0.1 s carry enough that the parcel slips (32.8 mm at 3.50 s), and this test is about
    // the limit modes, not that recovery.
    let mut unshielded = Scenario { limits: LimitMode::Report, ..short_scenario() };
    unshielded.controller.limits.wrist_shield_onset = 1.0;
    let report = run(&unshielded, true);
    let r = &report.summary;
    // Reported, not enforced: the episode runs on; the cell's criterion still fails it on the
    // overspeed (issue 20), the thesis's does not.
    assert_eq!(r.verdicts.cell.failure(), Some("velocity_limit"), "{r:#?}");
    assert_ne!(r.verdicts.thesis.failure(), Some("velocity_limit"), "{r:#?}");
    assert!(r.velocity_stop.is_none() && r.velocity_limit_exceeded);
    assert!(r.max_joint_velocity_rad_s[0][0] > stop.velocity_rad_s);
    assert!(report.samples.len() > enforce.samples.len());
    // 400 N·m is clipped at A1's 320 for the 0.05 s it is asked for (12 steps at 240 Hz), and
    // the controller's recovery saturates it for longer.
    assert!(r.torque_saturated_s[0][0] >= 0.05 - 1e-9, "{:?}", r.torque_saturated_s);
}

#[test]
fn the_summary_lists_world_and_belief_and_the_sensors_change_what_the_controller_sees() {
    let mut sc = short_scenario();
    sc.scene.mu = 1.0;
    sc.controller.force_closure.mu = 0.6;
    sc.scene.torsional_friction = 0.01;
    sc.parcel_size_belief = Some([0.21, 0.2, 0.2]);
    let sc = sc.consistent();
    let clean = run(&sc, false);
    let s = &clean.summary;
    assert_eq!((s.world.mu, s.belief.mu), (1.0, 0.6));
    assert_eq!((s.world.mu_torsion_m, s.belief.mu_torsion_m), (0.01, 0.02));
    assert_eq!((s.world.parcel_size_m, s.belief.parcel_size_m), ([0.2; 3], [0.21, 0.2, 0.2]));
    assert_eq!(s.belief.squeeze_mass_kg, 8.0);
    assert!(clean.samples.iter().all(|x| x.inputs.parcel_position == x.sensors.parcel_position));

    let noisy = run(&Scenario { sensors: SensorSpec::named(SensorNoise::Nominal, 5), ..sc.clone() }, false);
    let seen: Vec<f64> = noisy.samples.iter().map(|x| x.inputs.parcel_position[0] - x.sensors.parcel_position[0]).collect();
    let rms = (seen.iter().map(|d| d * d).sum::<f64>() / seen.len() as f64).sqrt();
    assert!(rms > 0.001 && rms < 0.01, "pose error seen by the controller {rms} m");
    assert_eq!(noisy.summary.sensors.position_sigma_m, 0.002);
}

#[test]
fn a_cell_stopped_at_a_velocity_limit_says_which_joint_in_its_table() {
    use parcel_lift::experiments::{CellResult, TABLE_4_3, Variant, grid_markdown};
    use parcel_lift::limits::VelocityStop;
    let stop = VelocityStop { arm: 2, joint: "A1".into(), velocity_rad_s: 1.4848, limit_rad_s: 1.4835, time_s: 5.2875, phase: "carry".into() };
    let result = CellResult {
        index: 2,
        variant: Variant::GRID[0],
        cell: TABLE_4_3[2],
        success: false,
        failure: Some("velocity_limit".into()),
        verdicts: parcel_lift::criterion::Verdicts::both_failed("velocity_limit", "arm 2 A1 at 1.4848 > 1.4835 rad/s, t = 5.288 s"),
        placement: Default::default(),
        final_position_error_m: 0.5,
        position_mse_m2: 1e-4,
        mass_estimate_kg: 2.5,
        max_slip_m: 0.006,
        max_parcel_spin_rad: 0.0,
        max_internal_force_n: 160.0,
        velocity_stop: Some(stop),
        phase_stretch: None,
        trajectory_duration_s: None,
        cycle_time_s: None,
        max_velocity_ratio: None,
    };
    let md = grid_markdown(&[result.clone()]);
    assert!(md.contains("✗ velocity_limit (arm 2 A1 1.485 > 1.484 rad/s at 5.29 s)"), "{md}");
    // Without a stop, the cell's JSON has no velocity_stop key (the report mode's files are unchanged).
    let plain = CellResult { velocity_stop: None, failure: Some("slipped".into()), ..result };
    assert!(!serde_json::to_string(&plain).unwrap().contains("velocity_stop"));
}

/// The default parcel through the nominal sensors (issue 13's target): the pose arrives at
/// 30 Hz, 2 steps late, with 2 mm and 1° of noise. With the observer tuned for that sensor the
/// parcel is placed; with the input taken as it is (the observer ideal), the spin and slip
/// loops difference the held, late samples, the parcel slips and turns between the fingertips
/// and a wrist spins past its velocity limit (arm 1's A7 at 2.85 rad/s in the carry).
#[test]
fn the_default_parcel_is_placed_through_the_nominal_sensors_with_the_observer_tuned() {
    let noisy = Scenario { sensors: SensorSpec::named(SensorNoise::Nominal, 1), ..Scenario::default() };
    assert_eq!(noisy.limits, LimitMode::Enforce);
    let tuned = Scenario { controller: Params { perception: SensorNoise::Nominal.perception(), ..noisy.controller }, ..noisy.clone() };
    let s = run(&tuned, false).summary;
    assert!(s.success, "{:?}: {:?}", s.failure, s.failure_detail);
    // Measured 1.9 mm from the place, carry MSE 5.8e-6 m² (4.2e-6 without the noise).
    assert!(s.final_position_error_m < 0.004, "{}", s.final_position_error_m);
    assert!(s.position_mse_m2 < 1e-5, "{}", s.position_mse_m2);
    assert_eq!(s.belief.perception, SensorNoise::Nominal.perception());

    let untuned = run(&noisy, false).summary;
    assert_eq!(untuned.failure.as_deref(), Some("velocity_limit"), "{:?}", untuned.failure_detail);
}
