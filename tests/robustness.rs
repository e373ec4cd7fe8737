//! Robust over the envelope (issue 15): parcels of the `thesis` campaign that failed before a
//! fix and succeed after it, each run exactly as `parcel-lift campaign --envelope thesis
//! --seed 1 --replay INDEX` runs it (MuJoCo, native controller, limits enforced).

use parcel_lift::envelope::Envelope;
use parcel_lift::experiments::run_scenario;
use parcel_lift::master::Summary;

/// Episode `index` of the `thesis` envelope at seed 1: its drawn mass and CoM (checked, so a
/// change to the draws cannot swap the parcel under the test) and its summary.
fn thesis_episode(index: u64, mass_kg: f64, com_m: [f64; 3]) -> parcel_lift::master::Summary {
    let envelope = Envelope::load("thesis").expect("built in");
    let draw = envelope.draw(1, index);
    assert!((draw.mass_kg - mass_kg).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
    assert!(draw.com_m.iter().zip(&com_m).all(|(a, b)| (a - b).abs() < 1e-3), "episode {index} draws CoM {:?}", draw.com_m);
    run_scenario(&envelope.scenario(&draw)).expect("runs").summary
}

/// A 0.3 m cell of the chapter-4 tables (x = 0, physics eq. 3.4, adaptive) of `mass` (kg),
/// CoM `com` (m) and carry `duration` (s), with the limits enforced and `change` made to the
/// controller's parameters: its summary.
fn table_cell(mass: f64, com: [f64; 3], duration: f64, change: impl Fn(&mut controller_fmu::control::Params)) -> parcel_lift::master::Summary {
    use parcel_lift::experiments::{Cell, Variant, cell_scenario};
    let c = Cell { mass, size: 0.3, com, start_x: 0.0, duration, thesis_success: true };
    let mut sc = cell_scenario(&c, &Variant::GRID[0]);
    sc.limits = parcel_lift::limits::LimitMode::Enforce;
    change(&mut sc.controller);
    run_scenario(&sc.consistent()).expect("runs").summary
}

/// Episode `index` of `envelope` at seed 1 (its drawn mass checked) with `setup` made to its
/// scenario: checked placed inside the limits, and its summary with `ablate` made to its
/// controller too.
fn saved_by_the_fix(
    envelope: &Envelope,
    index: u64,
    mass_kg: f64,
    setup: impl Fn(&mut parcel_lift::master::Scenario),
    ablate: impl Fn(&mut controller_fmu::control::Params),
) -> parcel_lift::master::Summary {
    let draw = envelope.draw(1, index);
    assert!((draw.mass_kg - mass_kg).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
    let mut sc = envelope.scenario(&draw);
    setup(&mut sc);
    let with = run_scenario(&sc).expect("runs").summary;
    assert!(with.velocity_stop.is_none() && with.success, "episode {index}: {:?}: {:?}", with.failure, with.failure_detail);
    ablate(&mut sc.controller);
    run_scenario(&sc).expect("runs").summary
}

/// Episode `index` of `envelope` at seed 1 (its drawn mass checked) on `physics`, with `change`
/// made to its controller: its summary.
fn episode_on(envelope: &Envelope, index: u64, mass_kg: f64, physics: plant_api::Physics, change: impl Fn(&mut controller_fmu::control::Params)) -> Summary {
    let draw = envelope.draw(1, index);
    assert!((draw.mass_kg - mass_kg).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
    let mut sc = envelope.scenario(&draw);
    sc.scene.physics = physics;
    change(&mut sc.controller);
    run_scenario(&sc).expect("runs").summary
}

/// Episodes `cases` (index, drawn mass) of the `warehouse` envelope at seed 1: each placed inside
/// the limits, and `fails_without` its fix taken out by `ablate`.
fn warehouse_saved(cases: &[(u64, f64)], ablate: impl Fn(&mut controller_fmu::control::Params), fails_without: impl Fn(&Summary) -> bool) {
    let envelope = Envelope::load("warehouse").expect("built in");
    for &(index, mass) in cases {
        let without = saved_by_the_fix(&envelope, index, mass, |_| {}, &ablate);
        assert!(fails_without(&without), "episode {index} without the fix: {:?} {:?} {:?}", without.failure, without.velocity_stop, without.placement.error_m);
    }
}

/// Whether `s` was stopped in the carry by one of `joints` past its datasheet speed.
fn stopped_in_the_carry(s: &Summary, joints: &[&str]) -> bool {
    s.velocity_stop.as_ref().is_some_and(|v| v.phase == "carry" && joints.contains(&v.joint.as_str()))
}

/// Whether `s` missed the place, by more than `bound` (m, its sign the side) along axis `k`.
fn missed_by(s: &Summary, k: usize, bound: f64) -> bool {
    s.failure.as_deref() == Some("missed_target") && s.placement.error_m[k] * bound.signum() > bound.abs()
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

/// The wrists level the parcel. Table 4.4's 7 kg parcel with its CoM 0.075 m off the grasp
/// axis in +y turns 4.7° between the fingertips at lift-off, before the squeeze has grown to the
/// moment. With the tools' orientation target fixed, the wrists' servo fought the spin loop's
/// moment, so the parcel stayed turned (6.1°), its low edge touched the floor in the carry's
/// descent and the wrists, loaded with that moment, whipped (A7 past its limit,
/// `velocity_limit`). Now the target turns against the parcel's turn (`wrist_level_rate`).
/// Since the set-down keeps a turned parcel's corner off the floor until the release lowers it
/// slowly, the wrists no longer whip without the levelling. Pinned with the regrasps off (from a
/// 4° turn they grasp the unlevelled parcel again nearer its CoM, 1.5 mm off against 0.6 mm) and
/// the set-down's aim against the settling off (with it the unlevelled parcel lands 3.2 mm off
/// against 2.0 mm levelled): the unlevelled parcel lands 13.2 mm off (6.0 mm while the carry
/// aimed a turned parcel short of the place, 12.1 mm before that aim), against 1.8 mm levelled,
/// turned 0.12 rad against 0.05.
#[test]
fn a_parcel_turned_at_lift_off_is_levelled_by_the_wrists_and_placed_inside_the_limits() {
    let run = |rate: f64| {
        table_cell(7.0, [0.0, 0.075, 0.0], 2.0, |c| {
            c.force_closure.wrist_level_rate = rate;
            c.schedule.max_regrasps = 0;
            c.schedule.set_down_settle = false;
        })
    };
    let s = run(5.0);
    assert!(s.success && s.velocity_stop.is_none(), "{:?}: {:?}", s.failure, s.failure_detail);
    assert!(s.final_position_error_m < 0.006, "{}", s.final_position_error_m);
    let fixed = run(0.0);
    assert!(fixed.final_position_error_m > 3.0 * s.final_position_error_m, "{} vs {}", fixed.final_position_error_m, s.final_position_error_m);
    assert!(fixed.max_parcel_spin_rad > 1.5 * s.max_parcel_spin_rad, "{} vs {}", fixed.max_parcel_spin_rad, s.max_parcel_spin_rad);
}

/// The fingertips level the parcel. Table 4.6's 7 kg parcel with its CoM 0.075 m along the
/// grasp axis loads arm 2's fingertip three times as much as arm 1's, while each arm's model
/// carries half the payload: arm 1 lifted its side, the parcel pitched 3° (heavier side down),
/// its low edge met the floor 6 mm before the carry's end and it stayed 8.4 mm short of the place,
/// 11.9 mm off in all (`missed_target`, at the tool pitch of that time). Now the line between
/// the fingertips' targets tilts against the measured pitch (`pitch_level_rate`). The set-down
/// (the carry ending with the low edge above the floor) also keeps this parcel from landing
/// short: without the tilt but with the set-down it is placed 2.2 mm off, so the tilt is pinned
/// with the carry ending at the place (`schedule.set_down_speed = 0`), as it was when it came.
#[test]
fn a_parcel_heavier_at_one_fingertip_is_levelled_and_placed() {
    let run = |rate: f64, set_down: f64| {
        table_cell(7.0, [0.075, 0.0, 0.0], 4.0, |c| {
            c.force_closure.pitch_level_rate = rate;
            c.schedule.set_down_speed = set_down;
        })
    };
    let s = run(1.0, 0.1);
    assert!(s.success && s.velocity_stop.is_none(), "{:?}: {:?}", s.failure, s.failure_detail);
    // Measured 3.1 mm from the place (1.8 mm at the tool pitch chosen before the timing
    // weighed the wrist's conditioning).
    assert!(s.final_position_error_m < 0.004, "{}", s.final_position_error_m);
    // Kept level and set down as the carry ends it lands short in y: 6.1 mm (6.6 mm in all) at
    // this pitch, 8.4 mm (11.9 mm, `missed_target`) at the one before.
    let level = run(0.0, 0.0);
    assert!(level.placement.error_m[1] < -0.005, "short of the place in y: {:?}", level.placement.error_m);
    assert!(level.final_position_error_m > 2.0 * s.final_position_error_m, "{} vs {}", level.final_position_error_m, s.final_position_error_m);
}

/// The wrist's conditioning in the timing. Toward the wrist singularity a few mrad of
/// tracking error turn into A5 and A7 counter-rotating faster than the plan: these parcels
/// stopped mid-carry on A5 at 1.004× (episode 100) and 1.007× (episode 111) their datasheet
/// speed, on paths timed at 95 %. Now a path point is timed for σ/σ₀ of the velocity bound
/// below σ₀ = 0.2 (`timing::velocity_share`), and the pitch choice moves off those paths.
#[test]
fn parcels_carried_near_the_wrist_singularity_stay_inside_the_limits() {
    assert_eq!(controller_fmu::control::timing::velocity_share(0.1), 0.5);
    assert_eq!(controller_fmu::control::timing::velocity_share(0.3), 1.0);
    // 6.57 kg, CoM 0.029 m off in z; 6.47 kg, CoM 0.063 m off in y.
    for (index, mass, com) in [(100, 6.566, [0.0, 0.0, 0.029]), (111, 6.475, [0.0, 0.063, 0.0])] {
        let s = thesis_episode(index, mass, com);
        assert!(s.velocity_stop.is_none(), "episode {index} stopped: {:?}", s.velocity_stop);
        assert!(s.success, "episode {index}: {:?}: {:?}", s.failure, s.failure_detail);
    }
}

/// Reach. A long parcel near one arm puts its face within a forearm of that arm's shoulder:
/// with the tool in the vertical plane through the base, every pitch folds A4 to its limit
/// (152 of 2000 episodes were `unreachable` so, faces 0.33–0.40 m off the centre line). Now,
/// when no pitch reaches in that plane, the plan turns the tool's horizontal part toward the
/// push (`max_tool_yaw`), which moves the wrist out sideways, with the wrist kept 5 mm off the
/// face. Episode 2 is arm 2's case (0.336 m long at x = 0.189 m), episode 80 arm 1's (0.390 m
/// at x = −0.198 m); with `max_tool_yaw = 0` both are refused as before.
#[test]
fn long_parcels_by_a_base_are_reached_with_the_tool_turned_toward_the_push() {
    let envelope = Envelope::load("thesis").expect("built in");
    for (index, mass, com, near) in [(2, 7.135, [0.0, 0.0, -0.0187], 1), (80, 4.932, [0.0288, 0.0, 0.0], 0)] {
        let s = thesis_episode(index, mass, com);
        assert!(s.success, "episode {index}: {:?}: {:?}", s.failure, s.failure_detail);
        let aim = s.tool_aim_rad.expect("planned");
        assert!(aim[near][1] > 0.0 && aim[1 - near][1] == 0.0, "episode {index}: [pitch, yaw] {aim:?}");
        assert!(s.velocity_stop.is_none() && s.final_position_error_m < 0.005, "episode {index}: {} m, {:?}", s.final_position_error_m, s.velocity_stop);
        let mut sc = envelope.scenario(&envelope.draw(1, index));
        sc.controller.max_tool_yaw = 0.0;
        let refused = run_scenario(&sc).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(refused.contains("cannot reach") && refused.contains("no other tool aim"), "episode {index} without the yaw: {refused}");
    }
}

/// The release's force integral. Ramping the squeeze down faster than the contact relaxes,
/// the fingertips measure more push than asked; the integral of that error wound to its
/// −2 N·s limit, and when arm 2's contact let go it dragged the fingertip off the face at
/// 0.2 m/s near the wrist singularity (A5 at 1.017× its datasheet speed). Now the integral
/// may take the push back to zero but never below (`hybrid::hybrid_torques`).
#[test]
fn a_released_parcel_does_not_whip_the_wrist_as_the_contact_lets_go() {
    let s = thesis_episode(17, 7.136, [0.0, 0.0905, 0.0]);
    assert!(s.velocity_stop.is_none(), "stopped: {:?}", s.velocity_stop);
    assert!(s.success, "{:?}: {:?}", s.failure, s.failure_detail);
}

/// The carry's conditioning in the choice of aim. The first pitch whose phases all keep their
/// durations carried these 7–8 kg parcels (CoM 0.05–0.08 m off in y) with the wrist near its
/// singularity (σ_min 0.11–0.12); turned at lift-off, the parcel whipped A7 to 1.04× (572) and
/// 1.01× (714) its datasheet speed. Now the fixed timing goes on to the first such aim whose
/// carry stays at σ_min ≥ 0.15 (`min_carry_sigma`), or the best conditioned.
#[test]
fn heavy_parcels_turning_at_lift_off_are_carried_with_a_well_conditioned_wrist() {
    for (index, mass, com) in [(572, 7.737, [0.0, -0.053, 0.0]), (714, 7.018, [0.0, -0.080, 0.0])] {
        let s = thesis_episode(index, mass, com);
        assert!(s.velocity_stop.is_none(), "episode {index} stopped: {:?}", s.velocity_stop);
        assert!(s.success, "episode {index}: {:?}: {:?}", s.failure, s.failure_detail);
    }
}

/// The observer's turn of a held parcel. Through the nominal camera (30 Hz, 2 steps late, 2 mm
/// and 1° of noise) the spin loop's rate, a difference of the low-passed orientation, saw
/// each sample's noise as a turn of some 0.3 rad/s, and its moment (3ω I θ̇) shook the wrists:
/// 111 of the first 200 `thesis` parcels through these sensors stopped with A7 past its
/// datasheet speed. Now the estimate turns with the tools between samples (28 stopped) and the
/// samples correct it over `perception.turn_time_constant` = 0.2 s instead of the position's
/// 0.06 s (6 stopped; 68 and 110 at 1.09× and 1.11× with the 0.06 s correction; 68 and 101
/// since the carry starts with the regrasp's probe; 244 and 290 since the wrist's speed shield;
/// 173 and 184, 2 of the 13 of the first 400 stopped so, until the torsion hold; 124 and 151,
/// 2 of the 6 now).
#[test]
fn a_held_parcel_seen_through_a_noisy_camera_does_not_shake_the_wrists() {
    let mut envelope = Envelope::load("thesis").expect("built in");
    envelope.sensor_noise = parcel_lift::sensors::SensorNoise::Nominal;
    for (index, mass) in [(124, 3.257), (151, 1.394)] {
        // The set-down saves some too: pinned without it.
        let without = saved_by_the_fix(&envelope, index, mass, |_| {}, |c| {
            c.perception.turn_time_constant = c.perception.filter_time_constant;
            c.schedule.set_down_speed = 0.0;
        });
        assert!(without.velocity_stop.as_ref().is_some_and(|v| v.joint == "A7"), "episode {index} with the 0.06 s turn correction: {:?}", without.velocity_stop);
    }
}

/// The estimate's prior. From 0 kg at lift-off the arms carry none of a heavy parcel's weight
/// in their model until the filter catches up; the parcel lags its lift (12 mm in 0.16 s for
/// 5.6 kg) and the arms' catch-up drives a joint past its datasheet speed (A1 at 1.009× and A4
/// at 1.003× in `thesis` episodes 290 and 345 when the prior came). Since the carry starts with the
/// regrasp's slow probe lift no `thesis` episode of the first 400 needs it; in `warehouse`,
/// episodes 100 and 300 (9.6 and 8.7 kg) still do, with the governor off.
#[test]
fn a_heavy_parcel_lifted_from_a_prior_estimate_does_not_lag_its_lift() {
    let envelope = Envelope::load("warehouse").expect("built in");
    for (index, mass) in [(100, 9.644), (300, 8.664)] {
        // The carry's speed governor saves them too: pinned as they came, without it.
        let without = saved_by_the_fix(&envelope, index, mass, |_| {}, |c| {
            c.estimator.prior_mass_kg = 0.0;
            c.limits.carry_governor_onset = 1.0;
        });
        assert!(stopped_in_the_carry(&without, &["A4"]), "episode {index} from 0 kg: {:?} {:?}", without.failure, without.velocity_stop);
    }
}

/// The `fastest` carry's velocity margin. TOPP-RA rides the velocity bound from the lift on;
/// a parcel still settling between the fingertips (5.6 and 5.1 kg here; 6.2 and 6.9 kg, episodes
/// 40 and 108, before the carry started with the regrasp's probe) disturbs the tracking, and A4
/// overshot the reference's 92 % by more than 8 %. Timed for 85 % it stays inside.
#[test]
fn a_fastest_carry_keeps_a_margin_for_the_tracking() {
    use controller_fmu::control::timing::TimingMode;
    let envelope = Envelope::load("thesis").expect("built in");
    for (index, mass) in [(4, 5.634), (14, 5.065)] {
        let fastest = |sc: &mut parcel_lift::master::Scenario| sc.controller.trajectory.timing = TimingMode::Fastest;
        // The carry's speed governor saves them too: pinned as they came, without it.
        let without = saved_by_the_fix(&envelope, index, mass, fastest, |c| {
            c.limits.fastest_carry_velocity_fraction = c.limits.fastest_velocity_fraction;
            c.limits.carry_governor_onset = 1.0;
        });
        assert!(without.velocity_stop.as_ref().is_some_and(|v| v.joint == "A4"), "episode {index} at 92 %: {:?}", without.velocity_stop);
    }
}

/// The retreat timed from where the release left the tools. The plan times the retreat from
/// the place pose; the release lowers the parcel onto the floor, levels it and lets the wrists'
/// deflection fade, and near the wrist singularity (σ_min 0.09 here) the retreat from there ran
/// A4 to 1.0005× (191, when the fix came) its datasheet speed on a plan at 95 %. Now the retreat
/// is timed again at its start and lengthened where it must be (`schedule.retime_retreat`).
/// Since the payload's vertical inertia no `thesis` episode of 2 000 (seed 1) passes the
/// datasheet without it, but two still leave the plan's margin: 191 and 1167 reach 0.966 and
/// 0.979 of it without the re-timing (0.982 and 0.981 before the set-down aimed against the
/// settling), under 0.955 with it.
#[test]
fn a_retreat_near_the_wrist_singularity_is_timed_from_where_the_release_left_the_tool() {
    let envelope = Envelope::load("thesis").expect("built in");
    for (index, mass) in [(191, 6.008), (1167, 6.590)] {
        let draw = envelope.draw(1, index);
        assert!((draw.mass_kg - mass).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
        let mut sc = envelope.scenario(&draw);
        let with = run_scenario(&sc).expect("runs").summary;
        assert!(with.success && with.max_velocity_ratio() < 0.955, "episode {index}: {:?}, {}", with.failure, with.max_velocity_ratio());
        sc.controller.schedule.retime_retreat = false;
        let without = run_scenario(&sc).expect("runs").summary;
        assert!(without.max_velocity_ratio() > 0.96, "episode {index} as planned: {}", without.max_velocity_ratio());
    }
}

/// The carry's speed governor. The plan times the `fastest` carry for 70 % of the datasheet
/// speeds along the joint path it sampled; the arms track a task-space reference that a settling,
/// turning parcel and a levelled tool take off that path, and A4 of a `warehouse` carry ran past
/// its limit by up to 5 % (then 44, 206, 248; pinned now on 84 and 17). The carry's clock now slows above 97 %
/// (`limits.carry_governor_onset`) and the phases after it start later.
#[test]
fn a_carry_whose_joints_outrun_the_plan_is_slowed_inside_the_limits() {
    warehouse_saved(&[(84, 5.548), (17, 10.581)], |c| c.limits.carry_governor_onset = 1.0, |s| stopped_in_the_carry(s, &["A4", "A5"]));
}

/// The set-down of a turned parcel. A parcel that turned between the fingertips reaches below
/// its level bottom, and its low corner met the floor while the carry still brought it down and
/// sideways: the floor turned it back against the torsional friction, whose impulse spun the
/// tools (episode 33 when the fix came: both A7 from 0.3 to 1.8 and 2.6 rad/s within one control
/// step, the low corner at the floor; pinned now on 29 and 30). Now the carry ends with that corner above the floor and the release
/// lowers the parcel at most at `schedule.set_down_speed`.
#[test]
fn a_turned_parcel_is_set_down_on_its_low_corner_without_spinning_the_tools() {
    warehouse_saved(&[(29, 8.728), (30, 7.946)], |c| c.schedule.set_down_speed = 0.0, |s| stopped_in_the_carry(s, &["A7"]));
}

/// The set-down's sag. A heavy parcel hangs below its reference, and the carry's path comes down
/// onto the place on a diagonal: its bottom met the floor while the carry still moved it, and
/// the impact spun a tool through torsional friction (episode 53, 9.8 kg: arm 1's A7 past its
/// datasheet speed with the parcel 3 mm above its rest and its reference 17 mm; pinned now on 141 and 40, A7 in the carry: 3 is set down by `schedule.set_down_level`'s clearance alone). The carry now ends higher by the measured sag (`schedule.set_down_sag`).
#[test]
fn a_sagging_parcel_reaches_the_floor_only_in_the_set_down() {
    warehouse_saved(&[(141, 10.884), (40, 8.984)], |c| c.schedule.set_down_sag = false, |s| stopped_in_the_carry(s, &["A7"]));
}

/// The floor yaw. The fingertips pushed along world x on faces turned by the parcel's yaw: the
/// normal forces' couple (2·a·N·sin ψ) made the fingertips give way across the push and squared
/// the parcel (episode 178: 10° drawn, 9.9° lost by the place). Since the model carries the
/// payload's inertia along the vertical the couple drives the arms instead, in the squeeze
/// (pinned on 63, 11.0 kg turned by −6.9°, and 83, 5.9 kg: A7 past its datasheet speed; on 57
/// too until the pushes between the fingertips). The grasp axis is now turned by the yaw
/// perception sees (`grasp_along_yaw`).
#[test]
fn a_parcel_turned_on_the_floor_is_squeezed_along_its_faces_normal() {
    let in_the_squeeze = |s: &Summary| s.velocity_stop.as_ref().is_some_and(|v| v.phase == "squeeze");
    warehouse_saved(&[(63, 10.968), (83, 5.919)], |c| c.grasp_along_yaw = false, in_the_squeeze);
}

/// The A3 hold near the shoulder's alignment. The locked-A3 chain holds A3 with a PD scaled by
/// M₃₃, but the chain's free joints turn its torque into an A3 acceleration M₃₃/S times the PD's
/// (S the Schur complement of the chain's M₆ in M). Where the carry passes A2 ≈ 0.15 with A1
/// near 0, A1 and A3 are nearly coaxial, M₃₃/S reaches 13.6, and the hold rang at the Nyquist
/// frequency until A1 passed its datasheet speed (thesis episode 1963: A1 at 1.067×). The hold's
/// scale is now bounded by 8 S (`hybrid.a3_hold_ratio`).
#[test]
fn the_a3_hold_does_not_ring_where_a1_and_a3_align() {
    // (Pinned on `thesis` 1963 and 1208 too until the regrasp's probe changed their carries.)
    warehouse_saved(&[(91, 2.955), (6, 6.326)], |c| c.hybrid.a3_hold_ratio = 0.0, |s| stopped_in_the_carry(s, &["A1"]));
}

/// The release holds x. Along the push both tools are force-controlled, and the x loop
/// (eq. 3.6) that places the parcel ran in the carry only: through the release (lengthened by
/// the slow set-down) the pair drifted together along x as the squeeze faded (episodes 356 and
/// 395 when the fix came: 11.2 and 10.9 mm short in x; pinned now on 110 and 384). The loop now runs on through the release, faded with the squeeze
/// (`force_closure.release_x_loop`).
#[test]
fn the_release_keeps_placing_the_parcel_along_the_push() {
    warehouse_saved(&[(110, 2.489), (384, 3.906)], |c| c.force_closure.release_x_loop = false, |s| {
        missed_by(s, 0, 0.01) || missed_by(s, 0, -0.01)
    });
}

/// The master's grace past the planned end. A turned parcel's set-down lengthens the release
/// and the retreat follows; at 3 s of grace an episode was cut off still retreating and counted
/// `incomplete` (episode 287 of `warehouse` without regrasps, until the wrist's speed shield
/// changed its carry). An episode now runs to its end and is judged there: episode 320 without
/// regrasps, 9.0 s against the first 400's median 6.5 s, is placed (96 until the payload's
/// vertical inertia, 97 until the regrasp at 4°). Each regrasp lengthens the
/// episode too, by what the master allows on top (episode 842: three regrasps, 19.7 s, placed;
/// 216 until the payload's vertical inertia, which now places it after two).
#[test]
fn an_episode_lengthened_by_its_set_down_is_run_to_its_end() {
    let envelope = Envelope::load("warehouse").expect("built in");
    let draw = envelope.draw(1, 320);
    assert!((draw.mass_kg - 10.331).abs() < 1e-3, "episode 320 draws {} kg", draw.mass_kg);
    let mut sc = envelope.scenario(&draw);
    sc.controller.schedule.max_regrasps = 0;
    let s = run_scenario(&sc).expect("runs").summary;
    assert!(s.success && s.sim_time_s > 8.5, "{:?}: {:?}, {} s", s.failure, s.failure_detail, s.sim_time_s);
    let s = run_scenario(&envelope.scenario(&envelope.draw(1, 842))).expect("runs").summary;
    assert!(s.success && s.regrasps == 3 && s.sim_time_s > 19.0, "{:?} {} regrasps, {} s", s.failure, s.regrasps, s.sim_time_s);
}

/// The regrasp. A heavy parcel with its CoM far off the grasp axis across it turns between the
/// fingertips as the carry lifts it: torsional friction does not hold m g |dy| (episode 7:
/// 5.8 kg; 14: 7.2 kg, 224 and 382 N of squeeze at the world's μ_t; pinned now on 14 and 44: with the levelling bounded, 15
/// stops in the release instead), and the turning parcel
/// spun a tool (A7 in the carry). The carry now starts with a slow probe lift; a parcel that
/// turns in it is set down and grasped again shifted toward the side it turned down to
/// (`schedule.max_regrasps`).
#[test]
fn a_parcel_that_turns_at_lift_off_is_grasped_again_nearer_its_centre_of_mass() {
    warehouse_saved(&[(14, 7.178), (44, 3.933)], |c| c.schedule.max_regrasps = 0, |s| stopped_in_the_carry(s, &["A7"]));
}

/// The wrist's speed shield. The wrist carries only the tool, but a parcel turning or settling
/// between the fingertips, or a contact letting go, drives it through the contact's friction:
/// (when the fix came; pinned now on 182, 98 and 134) episode 55 (6.0 kg, regrasped) whipped A7 past its datasheet speed as the regrasp let go of
/// the set-down parcel, 39 (11.4 kg) in the carry, and 137 (9.8 kg) spun A5 in the squeeze after
/// its regrasp. A wrist joint past 80 % of its datasheet speed is now braked
/// (`limits.wrist_shield_onset`).
#[test]
fn a_wrist_driven_through_the_contact_is_braked_inside_its_speed_limit() {
    let by_the_wrist = |s: &Summary| s.velocity_stop.as_ref().is_some_and(|v| ["A5", "A6", "A7"].contains(&v.joint.as_str()));
    warehouse_saved(&[(182, 6.827), (98, 4.798), (134, 11.107)], |c| c.limits.wrist_shield_onset = 1.0, by_the_wrist);
}

/// The `fastest` carry's acceleration. TOPP-RA timed the carry at the joints' full acceleration
/// bounds; with a heavy parcel the fingertips lag the reference by up to 13 mm in the carry and
/// overshoot its end, and the release sets the parcel down where they are: 11.4 kg (266) and
/// 10.3 kg (154) came to rest 16.9 and 13.0 mm past the place in y. Timed for 40 % of the bounds
/// (`limits.fastest_carry_acceleration_fraction`) they are placed within 7 mm.
#[test]
fn a_heavy_parcel_carried_at_the_fastest_pace_is_set_down_on_the_place() {
    warehouse_saved(&[(266, 11.391), (154, 10.270)], |p| p.limits.fastest_carry_acceleration_fraction = 1.0, |s| missed_by(s, 1, 0.010));
}

/// The `fastest` moves' acceleration, measured rather than explained (docs/campaign.md): with
/// every move but the carry at the whole acceleration bounds, the regrasps of 11.3 kg (21) and
/// 10.2 kg (49) ended with arm 2's A7 past its datasheet speed (262, 5.0 kg, and 377, 1.7 kg,
/// until the torsion hold; pinned now on 40, 9.0 kg, and 306, 11.5 kg, whose A7 passes it in the
/// carry); at 60 % of them (`limits.fastest_acceleration_fraction`) both are placed.
#[test]
fn the_fastest_moves_keep_a_margin_below_the_acceleration_bounds() {
    let by_a7 = |s: &Summary| s.velocity_stop.as_ref().is_some_and(|v| v.joint == "A7");
    warehouse_saved(&[(40, 8.984), (306, 11.541)], |p| p.limits.fastest_acceleration_fraction = 1.0, by_a7);
}

/// The regrasp's window is the lift-off's. It counted the carry's lift of the moment, so a
/// parcel turned past `schedule.regrasp_turn` on the carry's way down onto the place, back below
/// the 5 cm window, was set down and grasped again there and carried on from the place: 1.6 kg
/// (656) and 5.8 kg (125), both held at lift-off, ran A4 past its datasheet speed in that second
/// carry. The window now closes once the carry has lifted the parcel past it.
#[test]
fn a_parcel_turned_on_its_way_down_to_the_place_is_not_grasped_again_there() {
    let envelope = Envelope::load("warehouse").expect("built in");
    for (index, mass) in [(656, 1.648), (125, 5.820)] {
        let draw = envelope.draw(1, index);
        assert!((draw.mass_kg - mass).abs() < 1e-3, "episode {index} draws {} kg", draw.mass_kg);
        let s = run_scenario(&envelope.scenario(&draw)).expect("runs").summary;
        assert!(s.success && s.velocity_stop.is_none(), "episode {index}: {:?} {:?}", s.failure, s.velocity_stop);
        assert_eq!(s.regrasps, 0, "episode {index} was grasped again");
    }
}

/// A3's share of the squeeze. The locked-A3 chain holds A3 with a feedforward that reacts to the
/// chain's accelerations, and it counted the push of up to 300 N on the parcel as accelerating
/// the chain while leaving out A3's own share of it, J_3ᵀ W; the hold's PD made up the
/// difference with A3 deflected by up to 4.6°, and as a regrasp let go of the squeeze A3 swung
/// back, A5 and A7 turning against it to hold the tool, A7 past its datasheet speed (11.8 kg,
/// 275, and 9.5 kg, 434, when the fix came; pinned now on 155, 11.1 kg, and 197, 11.5 kg). The chain's acceleration now leaves the push out and A3 carries its share
/// (`hybrid.a3_contact_reaction`).
#[test]
fn an_arm_does_not_unwind_as_its_squeeze_lets_go() {
    let a7_in_the_regrasp = |s: &Summary| s.velocity_stop.as_ref().is_some_and(|v| v.phase == "regrasp" && v.joint == "A7");
    warehouse_saved(&[(155, 11.120), (197, 11.491)], |p| p.hybrid.a3_contact_reaction = false, a7_in_the_regrasp);
}

/// The centred carry. A long parcel picked off to one side is reached at the pick with the tool
/// yawed, but the straight carry passes the nearer base with its face about 0.4 m from the
/// shoulder, where every aim folds A4 to its limit: 34 (0.39 m long at x = 0.19 m) and 80
/// (0.44 m at x = −0.20 m) were refused as unreachable. The carry now centres the parcel on
/// the place's x by mid-way when the straight one does not reach (`fallback_x_settle`).
#[test]
fn a_long_parcel_picked_off_to_one_side_is_carried_centred_first() {
    let envelope = Envelope::load("warehouse").expect("built in");
    for (index, mass) in [(34, 5.712), (80, 6.959)] {
        let mut sc = envelope.scenario(&envelope.draw(1, index));
        sc.controller.fallback_x_settle = 0.0;
        let refused = run_scenario(&sc).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(refused.contains("cannot reach") && refused.contains("no other tool aim"), "episode {index} with the straight carry: {refused}");
        saved_by_the_fix(&envelope, index, mass, |_| {}, |_| {});
    }
}

/// The yaw's levelling. Nothing held a parcel's yaw between the fingertips: their position loops
/// give way across the push by different amounts as the carry brakes a heavy parcel, and a
/// regrasp's set-down may turn it (episode 1676, 8.8 kg: −0.3° to −4.5° in the regrasp, −12° at
/// the carry's end). The line between the fingertips' targets now turns about the vertical
/// against the yaw away from the floor's (`force_closure.yaw_level_rate`). 236 (8.9 kg) and 243
/// (5.5 kg) ended turned without it (53 did until the payload's vertical inertia, 267 until the
/// torsion hold); since the fingertips push along the line between them no parcel of the first
/// 400 does, and the levelling takes 243's yaw at the place from 4.6° to 1.9°.
#[test]
fn a_parcel_turned_about_the_vertical_is_turned_back_by_the_fingertips() {
    warehouse_saved(&[(243, 5.499)], |p| p.force_closure.yaw_level_rate = 0.0, |s| s.placement.yaw_error_deg.abs() > 4.0);
    let envelope = Envelope::load("warehouse").expect("built in");
    let with = saved_by_the_fix(&envelope, 243, 5.499, |_| {}, |_| {});
    assert!(with.placement.yaw_error_deg.abs() < 2.5, "{:?}", with.placement);
}


/// A heavy parcel's pull on a fingertip turned the tool about the wrist, which the model saw as
/// light, and the fingertip sagged: the grasp line tilted, the parcel pitched, met the floor
/// pitched and settled along the push. With the payload's inertia along the vertical in the
/// model (`estimator.vertical_payload_inertia`) it is placed; without it 306 (11.5 kg) settles
/// 17 mm along −x (1342 and 1186, 22 mm along +x and 27 mm along −x when the fix came, are placed
/// without it since the pushes between the fingertips).
#[test]
fn a_heavy_parcel_is_carried_level_by_fingertips_that_carry_its_inertia() {
    warehouse_saved(&[(306, 11.541)], |p| p.estimator.vertical_payload_inertia = false, |s| missed_by(s, 0, -0.015));
}

/// The spin loop's rate term differences the observed turn, whose slope steps at each camera
/// sample; the squeeze, sized for the torsional demand, dipped with it for a step and the tool's
/// torsional contact slipped, spinning the light A7 past its datasheet speed. With the squeeze
/// sized for the demand held over `force_closure.torsion_hold_time` both are placed; without it
/// both stop at A7 in their regrasp (570, 10.9 kg: the squeeze 289 → 205 → 297 N, A7
/// 0.4 → 2.5 rad/s).
#[test]
fn a_squeeze_that_keeps_the_torsional_demand_spares_the_wrist() {
    let stopped_in_the_regrasp = |s: &Summary| s.velocity_stop.as_ref().is_some_and(|v| v.phase == "regrasp" && v.joint.ends_with("A7"));
    warehouse_saved(&[(570, 10.934), (1275, 6.060)], |p| p.force_closure.torsion_hold_time = 0.0, stopped_in_the_regrasp);
}

/// A parcel still turned as the release lets go lands on its low corner and tips flat about it,
/// its centre moving by about half its height times the sine of the turn (docs/campaign.md,
/// "Where the missed targets of `warehouse` went off"). With the carry ending off the place
/// against that move (`schedule.set_down_settle`) both come to rest on it; without, 69
/// (6.8 kg) settles 13.8 mm off along +y and 212 (1.3 kg) 11.8 mm along +x (140 was pinned here
/// until every parcel was set down, 31 until the pushes between the fingertips: docs/campaign.md).
#[test]
fn a_turned_parcel_set_down_against_its_settling_comes_to_rest_on_the_place() {
    let envelope = Envelope::load("warehouse").expect("built in");
    for (index, mass, k, bound) in [(69, 6.783, 1, 0.010), (212, 1.290, 0, 0.010)] {
        let without = saved_by_the_fix(&envelope, index, mass, |_| {}, |c| c.schedule.set_down_settle = false);
        assert!(missed_by(&without, k, bound), "episode {index} without the fix: {:?} {:?}", without.failure, without.placement.error_m);
    }
}

/// The aim against the settling follows the parcel's turn slowly. It reads the turn live through
/// the carry, and a heavy parcel's pitch swings at about 2 Hz as the carry descends: at the
/// raise's 0.1 s the aim along the push swung with it (thesis 810: from −5 to +19 mm), the push
/// loop chased it and the swing grew (±2° to 8°) until the low corner struck the floor and A4
/// passed its limit. At 0.5 s (`schedule.set_down_settle_time`) it is placed; at 0.1 s 362
/// (11.2 kg) missed by 11 mm (197 too, until the pushes between the fingertips).
#[test]
fn an_aim_against_the_settling_follows_the_turn_too_slowly_to_be_chased() {
    warehouse_saved(&[(362, 11.214)], |c| c.schedule.set_down_settle_time = 0.1, |s| s.failure.as_deref() == Some("missed_target"));
}

/// Near the wrist's singularity (A6 near 0, A5 and A7 on one line) a turn of the tool across
/// the two axes costs A5 and A7 about 1/sin A6 each. The wrists' levelling turned the tools at
/// its own rate, `wrist_level_rate` times the parcel's turn, whatever that cost: 952 (7.7 kg,
/// CoM 0.083 m off in −y, arm 2's A6 at 0.2 rad from the grasp on) turned 2° at lift-off, and
/// A5 and A7 counter-rotated until A5 passed its datasheet speed in the regrasp (1.012×). Now
/// the turn is bounded by what the joints give for it (`limits.level_speed_fraction` of any
/// joint's speed, `chain::level_turn_rate_bound`): placed, every joint below 0.95.
#[test]
fn the_wrists_level_a_parcel_no_faster_than_their_joints_can_turn() {
    let envelope = Envelope::load("thesis").expect("built in");
    let without = saved_by_the_fix(&envelope, 952, 7.710, |_| {}, |c| c.limits.level_speed_fraction = 0.0);
    let stop = without.velocity_stop.as_ref().expect("stopped without the bound");
    assert_eq!((stop.arm, stop.joint.as_str(), stop.phase.as_str()), (2, "A5", "regrasp"), "{stop:?}");
}

/// The set-down of a level parcel. The carry's path comes down onto the place on a slope, and a
/// parcel within the tilt tolerance was carried onto the floor: it met the floor wherever its
/// sag (slip and lag, under 2 mm here) put it on that slope, short of the place along the
/// carry, and the profiles' small differences in sag moved that landing (`thesis-limits-report`
/// 676 at seed 1: placed 2.3 mm off on `accurate`, 0.3 mm on `fast`, 2.0 mm apart; 653 was the
/// case until the pushes between the fingertips). Now every parcel's carry ends above the floor
/// and the set-down lowers it vertically onto its place (`schedule.set_down_level`).
#[test]
fn a_level_parcel_is_set_down_on_its_place_by_both_profiles() {
    let envelope = Envelope::load("envelopes/thesis-limits-report.toml").expect("loads");
    let placed = |physics: plant_api::Physics, level: bool| {
        let s = episode_on(&envelope, 676, 4.094, physics, |c| c.schedule.set_down_level = level);
        assert!(s.success, "{physics:?}, set_down_level {level}: {:?} {:?}", s.failure, s.failure_detail);
        s.placement.error_m
    };
    let apart = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let off = |e: [f64; 3]| e[0].hypot(e[1]);
    let (a, f) = (placed(plant_api::Physics::Accurate, true), placed(plant_api::Physics::Fast, true));
    assert!(off(a) < 1.5e-3 && off(f) < 1.5e-3 && apart(a, f) < 0.5e-3, "with the fix: {a:?} / {f:?}");
    let (a, f) = (placed(plant_api::Physics::Accurate, false), placed(plant_api::Physics::Fast, false));
    assert!(off(a) > 2e-3 && apart(a, f) > 1.5e-3, "without the fix: {a:?} / {f:?}");
}

/// The pushes on one line. Both fingertips pushed along the plan's fixed grasp axis; once the line
/// between them turned about the vertical the two pushes made a couple that turned it further, a
/// negative yaw stiffness growing with the squeeze (`thesis` 810 at seed 1: 5.9 kg, squeezed up to
/// 560 N, its yaw oscillating with growing amplitude over the carry's descent, set down 11.4°
/// turned and 30 mm off). Pushed toward each other they stay on one line
/// (`force_closure.push_between_tips`): placed 0.7 mm off on both profiles.
#[test]
fn a_parcel_yawing_between_the_fingertips_is_held_by_pushes_on_one_line() {
    let envelope = Envelope::load("thesis").expect("built in");
    let run = |physics: plant_api::Physics, on_one_line: bool| episode_on(&envelope, 810, 5.915, physics, |c| c.force_closure.push_between_tips = on_one_line);
    let [accurate, fast] = [plant_api::Physics::Accurate, plant_api::Physics::Fast].map(|physics| {
        let s = run(physics, true);
        assert!(s.success && s.velocity_stop.is_none(), "{physics:?}: {:?} {:?}", s.failure, s.failure_detail);
        assert!(s.placement.error_m[0].hypot(s.placement.error_m[1]) < 1.5e-3 && s.placement.yaw_error_deg.abs() < 1.0, "{physics:?}: {:?}", s.placement);
        s.placement.error_m
    });
    assert!((accurate[0] - fast[0]).hypot(accurate[1] - fast[1]) < 1e-3, "the profiles {accurate:?} / {fast:?}");
    let without = run(plant_api::Physics::Accurate, false);
    assert_eq!(without.failure.as_deref(), Some("turned"), "{:?}", without.placement);
    assert!(without.placement.yaw_error_deg.abs() > 5.0, "{:?}", without.placement);
}
