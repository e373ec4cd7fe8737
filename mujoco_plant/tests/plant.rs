//! The MuJoCo plant against numbers that can fail: the generated model against the URDF,
//! MuJoCo's own gravity compensation, resting contact, a squeeze of known force, and the
//! error paths of the Plant contract. Run with `--nocapture` to see the measured numbers.
#![allow(clippy::needless_range_loop)] // index loops read like the equations here

use mujoco_plant::ik::{FingertipGoal, fingertip_ik};
use mujoco_plant::mjcf::{self, arm_urdf};
use mujoco_plant::{MujocoPlant, PlantData};
use mujoco_rs::prelude::*;
use plant_api::{Actuation, N_JOINTS, Physics, Plant, PlantError, SceneSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type Mat3 = [[f64; 3]; 3];

fn rx(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}
fn ry(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}
fn rz(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}
fn mul(a: Mat3, b: Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}
fn apply(a: Mat3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}
/// Rodrigues: rotation by angle |axis·q| about a unit axis.
fn rot_axis(axis: [f64; 3], q: f64) -> Mat3 {
    let (s, c) = q.sin_cos();
    let [x, y, z] = axis;
    let t = 1.0 - c;
    [
        [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
        [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
        [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
    ]
}

/// Forward kinematics of the fingertip straight from the URDF (independent of the generator):
/// each joint contributes Trans(xyz) · Rz(y)Ry(p)Rx(r) · Rot(axis, q).
fn urdf_fingertip(base_p: [f64; 3], base_r: Mat3, q: &[f64; N_JOINTS]) -> ([f64; 3], Mat3) {
    let robot = arm_urdf().unwrap();
    let (mut p, mut r) = (base_p, base_r);
    let mut link = robot.links.iter().find(|l| !robot.joints.iter().any(|j| j.child.link == l.name)).unwrap().name.clone();
    let mut k = 0;
    while let Some(j) = robot.joints.iter().find(|j| j.parent.link == link) {
        let o = apply(r, j.origin.xyz.0);
        p = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
        let [rr, pp, yy] = j.origin.rpy.0;
        r = mul(r, mul(rz(yy), mul(ry(pp), rx(rr))));
        if j.joint_type != urdf_rs::JointType::Fixed {
            r = mul(r, rot_axis(j.axis.xyz.0, q[k]));
            k += 1;
        }
        link = j.child.link.clone();
    }
    assert_eq!(link, mjcf::FINGERTIP_LINK);
    assert_eq!(k, N_JOINTS);
    (p, r)
}

fn plant() -> MujocoPlant {
    MujocoPlant::new(&SceneSpec::default()).unwrap()
}

fn hold_torques(p: &MujocoPlant) -> Actuation {
    Actuation { tau: [p.bias_torques(0), p.bias_torques(1)] }
}

/// Contacts that involve the parcel and anything other than the floor.
fn parcel_contacts_except_floor(d: &PlantData, p: &MujocoPlant) -> usize {
    let floor = p.model().name_to_id(MjtObjBase::mjOBJ_GEOM, mjcf::FLOOR).unwrap() as i32;
    let parcel = p.indices().parcel_geom as i32;
    d.contact().iter().filter(|c| c.geom.contains(&parcel) && !c.geom.contains(&floor)).count()
}

#[test]
fn generated_scene_matches_the_urdf() {
    let p = plant();
    let m = p.model();
    let f = m.ffi();
    assert_eq!(f.nu, 14);
    assert_eq!(f.nv, 20);
    assert_eq!(f.nq, 21);
    assert_eq!(f.njnt, 15);
    let hinges = m.jnt_type().iter().filter(|&&t| t == MjtJoint::mjJNT_HINGE).count();
    let frees = m.jnt_type().iter().filter(|&&t| t == MjtJoint::mjJNT_FREE).count();
    assert_eq!((hinges, frees), (14, 1));
    // No damping, armature, friction loss or stiffness anywhere on the arms.
    for d in 0..14 {
        assert_eq!((m.dof_damping()[d], m.dof_armature()[d], m.dof_frictionloss()[d]), (0.0, 0.0, 0.0), "dof {d}");
    }
    assert!(m.jnt_stiffness().iter().all(|&k| k == 0.0));

    let robot = arm_urdf().unwrap();
    for prefix in mjcf::ARM_PREFIXES {
        for link in &robot.links {
            let b = m.name_to_id(MjtObjBase::mjOBJ_BODY, &format!("{prefix}{}", link.name)).expect(&link.name);
            // MuJoCo keeps each URDF link as its own body, so masses compare per link, exactly.
            assert_eq!(m.body_mass()[b], link.inertial.mass.value, "{prefix}{}", link.name);
            if link.inertial.mass.value > 0.0 {
                assert_eq!(m.body_ipos()[b], link.inertial.origin.xyz.0, "{prefix}{} com", link.name);
                let i = &link.inertial.inertia;
                assert_eq!(m.body_inertia()[b], [i.ixx, i.iyy, i.izz], "{prefix}{} inertia", link.name);
            }
        }
        // The fixed links (flange, fingertip) hang off link 7: MuJoCo's subtree mass of link 7
        // is link 7 plus them.
        let b7 = m.name_to_id(MjtObjBase::mjOBJ_BODY, &format!("{prefix}iiwa_link_7")).unwrap();
        let lumped: f64 = ["iiwa_link_7", "iiwa_link_flange", "fingertip"]
            .iter()
            .map(|n| robot.links.iter().find(|l| l.name == *n).unwrap().inertial.mass.value)
            .sum();
        assert_eq!(m.body_subtreemass()[b7], lumped);
        // Joint ranges and motor limits from the URDF.
        for j in robot.joints.iter().filter(|j| j.joint_type != urdf_rs::JointType::Fixed) {
            let id = m.name_to_id(MjtObjBase::mjOBJ_JOINT, &format!("{prefix}{}", j.name)).unwrap();
            assert_eq!(m.jnt_range()[id], [j.limit.lower, j.limit.upper]);
        }
    }
    let efforts = [320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0];
    for arm in &p.indices().arms {
        assert_eq!(arm.ctrlrange, efforts.map(|e| [-e, e]));
    }
    let total_arm: f64 = robot.links.iter().map(|l| l.inertial.mass.value).sum();
    assert!((m.totalmass() - (2.0 * total_arm + 5.0)).abs() < 1e-12);
}

#[test]
fn options_and_contact_parameters_hold() {
    let spec = SceneSpec { mu: 0.6, torsional_friction: 0.02, timestep: 1e-3, gravity: [0.1, 0.0, -9.8], ..SceneSpec::default() };
    let p = MujocoPlant::new(&spec).unwrap();
    let m = p.model();
    let o = m.opt();
    assert_eq!(o.integrator, MjtIntegrator::mjINT_IMPLICITFAST as i32);
    assert_eq!(o.cone, MjtCone::mjCONE_ELLIPTIC as i32);
    assert_eq!(o.impratio, 10.0);
    assert_eq!(o.timestep, 1e-3);
    assert_eq!(o.gravity, [0.1, 0.0, -9.8]);
    // No springs or dampers in the scene, and MuJoCo told so: their passive forces are skipped.
    let off = MjtDisableBit::mjDSBL_SPRING as i32 | MjtDisableBit::mjDSBL_DAMPER as i32;
    assert_eq!(o.disableflags & off, off);
    assert!(m.jnt_stiffness().iter().chain(m.dof_damping()).all(|&v| v == 0.0));
    for arm in &p.indices().arms {
        assert_eq!(m.geom_condim()[arm.fingertip_geom], 6);
        assert_eq!(m.geom_size()[arm.fingertip_geom][0], 0.04);
    }
    // Explicit fingertip–parcel pairs carry μ and the torsional coefficient (MuJoCo sorts
    // pairs, so look them up by name).
    assert_eq!(m.ffi().npair, 3);
    let pair = |name: &str| m.name_to_id(MjtObjBase::mjOBJ_PAIR, name).unwrap();
    for prefix in mjcf::ARM_PREFIXES {
        let k = pair(&format!("{prefix}fingertip_parcel"));
        assert_eq!(m.pair_dim()[k], 6);
        assert_eq!(m.pair_friction()[k], [0.6, 0.6, 0.02, 0.0, 0.0]);
    }
    let k = pair("floor_parcel");
    assert_eq!((m.pair_dim()[k], m.pair_friction()[k][0]), (3, 1.0));
    let parcel = p.indices().parcel_body;
    assert_eq!(m.body_mass()[parcel], 5.0);
}

/// The fast profile doubles the timestep, drops the fingertips' rolling friction (condim 4),
/// integrates with Euler and lets only links 4-7 touch the parcel; `accurate` is the scene as it
/// always was.
#[test]
fn the_fast_profile_doubles_the_step_and_uses_condim_4() {
    let spec = SceneSpec { physics: Physics::Fast, ..SceneSpec::default() };
    let fast = MujocoPlant::new(&spec).unwrap();
    let accurate = MujocoPlant::new(&SceneSpec::default()).unwrap();
    let (f, a) = (fast.model(), accurate.model());
    assert_eq!(f.opt().timestep, 2.0 / 960.0);
    assert_eq!(a.opt().timestep, 1.0 / 960.0);
    assert_eq!((f.opt().iterations, f.opt().tolerance, f.opt().noslip_iterations), (a.opt().iterations, a.opt().tolerance, a.opt().noslip_iterations));
    assert_eq!((f.opt().cone, f.opt().impratio), (a.opt().cone, a.opt().impratio));
    for prefix in mjcf::ARM_PREFIXES {
        let name = format!("{prefix}fingertip_parcel");
        let k = f.name_to_id(MjtObjBase::mjOBJ_PAIR, &name).unwrap();
        assert_eq!(f.pair_dim()[k], 4);
        assert_eq!(a.pair_dim()[a.name_to_id(MjtObjBase::mjOBJ_PAIR, &name).unwrap()], 6);
    }
    for arm in &fast.indices().arms {
        assert_eq!(f.geom_condim()[arm.fingertip_geom], 4);
    }
    // Links 0-3 do not collide in `fast`, 4-7 do.
    for prefix in mjcf::ARM_PREFIXES {
        for link in 0..8 {
            let g = f.name_to_id(MjtObjBase::mjOBJ_GEOM, &format!("{prefix}iiwa_link_{link}_capsule0")).unwrap();
            let expect = if link >= 4 { (4, 2) } else { (0, 0) };
            assert_eq!((f.geom_contype()[g], f.geom_conaffinity()[g]), expect, "{prefix} link {link}");
            assert_eq!((a.geom_contype()[g], a.geom_conaffinity()[g]), (4, 2), "{prefix} link {link}");
        }
    }
    // Only the timestep, the integrator, the condims and those links differ in the generated MJCF.
    assert_eq!((f.opt().integrator, a.opt().integrator), (MjtIntegrator::mjINT_EULER as i32, MjtIntegrator::mjINT_IMPLICITFAST as i32));
    let strip = |x: &str| {
        x.replace("condim=\"4\"", "condim=\"6\"")
            .replace(&format!("timestep=\"{}\"", 2.0 / 960.0), &format!("timestep=\"{}\"", 1.0 / 960.0))
            .replace("integrator=\"Euler\"", "integrator=\"implicitfast\"")
            .replace("contype=\"0\" conaffinity=\"0\" condim=\"3\"", "contype=\"4\" conaffinity=\"2\" condim=\"3\"")
    };
    assert_eq!(strip(fast.scene_xml()), accurate.scene_xml());
}

#[test]
fn fingertip_kinematics_reproduce_the_urdf_for_both_arms() {
    let spec = SceneSpec::default();
    let mut p = plant();
    // Upright: the fingertip is straight above the base at the sum of the link offsets.
    let up = p.fingertip_position(0);
    let height = 0.1575 + 0.2025 + 0.2045 + 0.2155 + 0.1845 + 0.2155 + 0.081 + 0.045 + 0.06;
    for (got, want) in up.iter().zip([-spec.base_half_spacing, 0.0, height]) {
        assert!((got - want).abs() < 1e-12, "{up:?}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst: f64 = 0.0;
    for _ in 0..20 {
        let q: [[f64; N_JOINTS]; 2] = std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-2.0..2.0)));
        p.set_arm_state(0, &q[0], &[0.0; N_JOINTS]);
        p.set_arm_state(1, &q[1], &[0.0; N_JOINTS]);
        for arm in 0..2 {
            let base_r = if arm == 0 { rz(0.0) } else { rz(std::f64::consts::PI) };
            let (pw, rw) = urdf_fingertip(spec.base_position(arm), base_r, &q[arm]);
            let site = p.indices().arms[arm].fingertip_site;
            let pm = p.data().site_xpos()[site];
            let rm = p.data().site_xmat()[site];
            for i in 0..3 {
                worst = worst.max((pm[i] - pw[i]).abs());
                for j in 0..3 {
                    worst = worst.max((rm[3 * i + j] - rw[i][j]).abs());
                }
            }
        }
    }
    println!("fingertip FK, MuJoCo vs URDF: max error {worst:.2e}");
    assert!(worst < 1e-12, "{worst}");
}

#[test]
fn arm_mjcf_is_one_arm_at_the_origin() {
    let xml = mjcf::arm_mjcf(&SceneSpec::default()).unwrap();
    let m = MjModel::from_xml_string(&xml).unwrap();
    assert_eq!((m.ffi().nq, m.ffi().nv, m.ffi().nu), (7, 7, 7));
    let mut d = MjData::new(&m);
    d.forward();
    let site = m.name_to_id(MjtObjBase::mjOBJ_SITE, "arm1_fingertip").unwrap();
    let s = d.site_xpos()[site];
    assert!(s[0].abs() < 1e-12 && s[1].abs() < 1e-12 && (s[2] - 1.366).abs() < 1e-12, "{s:?}");
}

/// MuJoCo's own gravity + Coriolis (`qfrc_bias`) fed back each substep holds bent poses.
#[test]
fn bias_feedback_holds_bent_poses() {
    let mut p = plant();
    let q1 = [0.3, 0.8, 0.0, -1.2, 0.2, 0.9, 0.0];
    let q2 = [-0.3, 0.8, 0.0, -1.2, -0.2, 0.9, 0.0];
    let ts = p.spec().timestep;
    for (label, substeps) in [("every substep", 1), ("every 1/240 s", 4)] {
        p.reset(&SceneSpec::default()).unwrap();
        p.set_arm_state(0, &q1, &[0.0; N_JOINTS]);
        p.set_arm_state(1, &q2, &[0.0; N_JOINTS]);
        let mut drift: f64 = 0.0;
        let n = (2.0 / (substeps as f64 * ts)).round() as usize;
        for _ in 0..n {
            p.apply(&hold_torques(&p));
            p.step(substeps as f64 * ts).unwrap();
            let s = p.sense();
            assert_eq!(s.clipped_count(), 0);
            for j in 0..N_JOINTS {
                drift = drift.max((s.q[0][j] - q1[j]).abs()).max((s.q[1][j] - q2[j]).abs());
            }
        }
        assert_eq!(parcel_contacts_except_floor(p.data(), &p), 0, "the arms must not touch the parcel");
        assert!((p.sense().time - 2.0).abs() < 1e-9);
        println!("bias hold, torques updated {label}: max joint drift over 2 s = {drift:.2e} rad");
        assert!(drift < 1e-4, "{label}: {drift}");
    }
    // The test is sensitive: without the feedback the same poses collapse.
    p.reset(&SceneSpec::default()).unwrap();
    p.set_arm_state(0, &q1, &[0.0; N_JOINTS]);
    p.set_arm_state(1, &q2, &[0.0; N_JOINTS]);
    p.step(0.25).unwrap();
    let s = p.sense();
    let fall = (0..N_JOINTS).map(|j| (s.q[0][j] - q1[j]).abs()).fold(0.0, f64::max);
    println!("zero torque for 0.25 s: max joint motion {fall:.2e} rad");
    assert!(fall > 0.1, "{fall}");
}

#[test]
fn parcel_rests_on_the_floor() {
    let mut p = plant();
    let spec = p.spec().clone();
    let z0 = 0.5 * spec.parcel_size[2];
    let mut worst: f64 = 0.0;
    let mut worst_xy: f64 = 0.0;
    for _ in 0..480 {
        p.apply(&hold_torques(&p));
        p.step(1.0 / 240.0).unwrap();
        let s = p.sense();
        worst = worst.max((s.parcel_position[2] - z0).abs());
        worst_xy = worst_xy.max((s.parcel_position[0] - spec.parcel_start_xy[0]).hypot(s.parcel_position[1] - spec.parcel_start_xy[1]));
        assert_eq!(s.fingertip_normal_force, [0.0, 0.0]);
    }
    println!("resting parcel: max |z - size_z/2| over 2 s = {worst:.2e} m, max xy drift {worst_xy:.2e} m");
    assert!(worst < 1e-3, "{worst}");
    assert!(worst_xy < 1e-6, "{worst_xy}");
    assert_eq!(parcel_contacts_except_floor(p.data(), &p), 0);
}

/// `fast` steps a control step whole while the parcel rests on the floor and every fingertip
/// either touches it or keeps 2 cm from it and the floor; `accurate` never does.
#[test]
fn the_fast_profile_steps_whole_only_while_the_parcel_rests() {
    let spec = SceneSpec { physics: Physics::Fast, ..SceneSpec::default() };
    let (mut fast, mut accurate) = (MujocoPlant::new(&spec).unwrap(), plant());
    for p in [&mut fast, &mut accurate] {
        for _ in 0..24 {
            p.apply(&hold_torques(p));
            p.step(1.0 / 240.0).unwrap();
        }
    }
    assert!(fast.steps_whole(), "arms far from the resting parcel");
    assert!(!accurate.steps_whole());
    let (hx, z) = (0.5 * spec.parcel_size[0], 0.5 * spec.parcel_size[2]);
    let (x0, y) = (spec.parcel_start_xy[0], spec.parcel_start_xy[1]);
    let level = [1.0, 0.0, 0.0, 0.0];
    // In the air: stepped finely (sliding: `the_fast_profile_steps_free_motion_whole`).
    fast.set_parcel_state([x0, y, z + 0.05], level, [0.0; 6]);
    assert!(!fast.steps_whole(), "parcel in the air");
    fast.set_parcel_state([x0, y, z], level, [0.0; 6]);
    // The fingertips pressing 1 mm into the ±x faces (the squeeze), then 1 cm off them (the
    // approach's last centimetres).
    let r = spec.fingertip_radius;
    let c = 0.5_f64.sqrt();
    let guesses = [[-0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0], [0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0]];
    let place_tips = |p: &mut MujocoPlant, off: f64| {
        let goals = [
            FingertipGoal { position: [x0 - (hx + r + off), y, z], tool_axis: Some([c, 0.0, -c]) },
            FingertipGoal { position: [x0 + hx + r + off, y, z], tool_axis: Some([-c, 0.0, -c]) },
        ];
        for arm in 0..2 {
            let q = fingertip_ik(p.model(), &p.indices().arms[arm], &goals[arm], guesses[arm]).unwrap();
            p.set_arm_state(arm, &q, &[0.0; N_JOINTS]);
        }
    };
    place_tips(&mut fast, -0.001);
    assert_eq!(parcel_contacts_except_floor(fast.data(), &fast), 2, "both fingertips touch");
    assert!(fast.steps_whole(), "squeezed, resting");
    place_tips(&mut fast, 0.01);
    assert_eq!(parcel_contacts_except_floor(fast.data(), &fast), 0);
    assert!(!fast.steps_whole(), "fingertips 1 cm from the faces");
}

/// Both fingertips press the parcel's ±x faces with a known force F through τ = qfrc_bias +
/// J_pᵀ F − K_d q̇; after settling, the sensed normal force is F.
fn squeeze(f: [f64; 2]) {
    let mut p = plant();
    let spec = p.spec().clone();
    let (hx, z) = (0.5 * spec.parcel_size[0], 0.5 * spec.parcel_size[2]);
    let y = spec.parcel_start_xy[1];
    let r = spec.fingertip_radius;
    // Fingertip centres on the face normals through the face centres, touching; the tool
    // points into the face and 45° down, so the wrist stays clear of the parcel.
    let c = 0.5_f64.sqrt();
    let goals = [
        FingertipGoal { position: [-(hx + r), y, z], tool_axis: Some([c, 0.0, -c]) },
        FingertipGoal { position: [hx + r, y, z], tool_axis: Some([-c, 0.0, -c]) },
    ];
    let guesses = [[-0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0], [0.5, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0]];
    for arm in 0..2 {
        let q = fingertip_ik(p.model(), &p.indices().arms[arm], &goals[arm], guesses[arm]).unwrap();
        p.set_arm_state(arm, &q, &[0.0; N_JOINTS]);
        let tip = p.fingertip_position(arm);
        for i in 0..3 {
            assert!((tip[i] - goals[arm].position[i]).abs() < 1e-8);
        }
    }
    let push = [[f[0], 0.0, 0.0], [-f[1], 0.0, 0.0]];
    let kd = [10.0, 10.0, 5.0, 5.0, 2.0, 1.0, 0.2];
    let ts = spec.timestep;
    let settle = 1.5;
    let window = 0.25;
    let n = ((settle + window) / ts).round() as usize;
    let mut sensed = Vec::new();
    for k in 0..n {
        let s = p.sense();
        let mut act = Actuation::default();
        for arm in 0..2 {
            let (jp, _) = p.fingertip_jacobian(arm);
            let bias = p.bias_torques(arm);
            for j in 0..N_JOINTS {
                act.tau[arm][j] = bias[j] + (0..3).map(|i| jp[i][j] * push[arm][i]).sum::<f64>() - kd[j] * s.qd[arm][j];
            }
        }
        p.apply(&act);
        p.step(ts).unwrap();
        if k as f64 * ts >= settle {
            sensed.push(p.sense().fingertip_normal_force);
        }
    }
    let s = p.sense();
    assert_eq!(s.clipped_count(), 0);
    // Only the fingertips (and the floor) touch the parcel.
    let tips = p.indices().arms.each_ref().map(|a| a.fingertip_geom as i32);
    let floor = p.model().name_to_id(MjtObjBase::mjOBJ_GEOM, mjcf::FLOOR).unwrap() as i32;
    for c in p.data().contact() {
        if c.geom.contains(&(p.indices().parcel_geom as i32)) {
            assert!(c.geom.iter().any(|g| tips.contains(g) || *g == floor), "unexpected contact {:?}", c.geom);
        }
    }
    let mut worst: f64 = 0.0;
    let mut mean = [0.0; 2];
    for v in &sensed {
        for arm in 0..2 {
            worst = worst.max((v[arm] - f[arm]).abs() / f[arm]);
            mean[arm] += v[arm] / sensed.len() as f64;
        }
    }
    let moved = (s.parcel_position[0] - spec.parcel_start_xy[0]).hypot(s.parcel_position[1] - y);
    println!(
        "squeeze {f:?} N: mean sensed [{:.4}, {:.4}] N, worst relative error over the last {window} s = {:.2e}, parcel moved {moved:.2e} m, max |qd| {:.2e}",
        mean[0],
        mean[1],
        worst,
        s.qd.iter().flatten().fold(0.0_f64, |a, v| a.max(v.abs())),
    );
    assert!(worst < 0.02, "{worst}");
    assert!(moved < 1e-3, "{moved}");
}

#[test]
fn squeeze_force_is_sensed() {
    squeeze([40.0, 40.0]);
}

/// Unequal pushes: floor friction takes the difference, each fingertip still senses its own.
#[test]
fn unequal_squeeze_forces_are_sensed_per_arm() {
    squeeze([40.0, 60.0]);
}

#[test]
fn step_length_must_be_a_multiple_of_the_timestep() {
    let mut p = plant();
    let ts = p.spec().timestep;
    for h in [0.0, -ts, 1.5 * ts, 0.3 * ts, f64::NAN, f64::INFINITY] {
        let err = p.step(h).unwrap_err();
        assert!(matches!(err, PlantError::StepLength { .. }), "h = {h}: {err}");
    }
    assert_eq!(p.sense().time, 0.0);
    p.step(4.0 * ts).unwrap();
    assert!((p.sense().time - 4.0 * ts).abs() < 1e-15);
}

#[test]
fn non_finite_torque_is_refused_without_advancing() {
    let mut p = plant();
    p.apply(&hold_torques(&p));
    p.step(1.0 / 240.0).unwrap();
    let before = p.sense();
    let mut act = hold_torques(&p);
    act.tau[1][4] = f64::NAN;
    p.apply(&act);
    let err = p.step(1.0 / 240.0).unwrap_err();
    assert_eq!(err, PlantError::NonFiniteTorque { arm: 1, joint: 4 });
    assert!(err.to_string().contains("arm 2 joint A5"), "{err}");
    let after = p.sense();
    assert_eq!(after.time, before.time);
    assert_eq!(after.q, before.q);
    // Finite torques again: the plant steps.
    p.apply(&hold_torques(&p));
    p.step(1.0 / 240.0).unwrap();
    // A non-finite state is refused as well.
    p.set_arm_state(0, &[f64::NAN; N_JOINTS], &[0.0; N_JOINTS]);
    assert!(matches!(p.step(1.0 / 240.0), Err(PlantError::NonFiniteState { .. })));
}

#[test]
fn torques_beyond_the_limits_are_clipped_and_reported() {
    let mut p = plant();
    let mut act = Actuation::default();
    act.tau[0][0] = 500.0;
    act.tau[1][5] = -41.0;
    act.tau[1][6] = 39.0;
    p.apply(&act);
    p.step(p.spec().timestep).unwrap();
    let s = p.sense();
    assert_eq!(s.tau_applied[0][0], 320.0);
    assert!(s.tau_clipped[0][0]);
    assert_eq!(s.tau_applied[1][5], -40.0);
    assert!(s.tau_clipped[1][5]);
    assert_eq!(s.tau_applied[1][6], 39.0);
    assert!(!s.tau_clipped[1][6]);
    assert_eq!(s.clipped_count(), 2);
    // MuJoCo applies exactly the clipped torque, as the joint's applied force.
    let arms = &p.indices().arms;
    assert_eq!(p.data().qfrc_applied()[arms[0].dof[0]], 320.0);
    assert_eq!(p.data().qfrc_applied()[arms[1].dof[5]], -40.0);
    assert_eq!(p.data().qfrc_actuator()[arms[0].dof[0]], 0.0, "actuation is disabled");
}

#[test]
fn arms_collide_with_the_parcel_only() {
    // Bases 0.1 m apart: the upright arms interpenetrate, yet make no contact.
    let spec = SceneSpec { base_half_spacing: 0.05, parcel_start_xy: [3.0, 3.0], ..SceneSpec::default() };
    let p = MujocoPlant::new(&spec).unwrap();
    assert_eq!(p.data().ffi().ncon, 4, "only the parcel's four corners on the floor");
    // A parcel through arm 1's base capsules touches them.
    let spec = SceneSpec { parcel_start_xy: [-SceneSpec::default().base_half_spacing + 0.12, 0.0], ..SceneSpec::default() };
    let p = MujocoPlant::new(&spec).unwrap();
    assert!(parcel_contacts_except_floor(p.data(), &p) > 0);
    // A fingertip pushed into the floor touches it; arm links do not.
    let mut p = plant();
    let q = [0.0, 1.6, 0.0, -1.9, 0.0, -1.2, 0.0];
    p.set_arm_state(1, &q, &[0.0; N_JOINTS]);
    let tip = p.fingertip_position(1);
    let floor = p.model().name_to_id(MjtObjBase::mjOBJ_GEOM, mjcf::FLOOR).unwrap() as i32;
    let tip_geom = p.indices().arms[1].fingertip_geom as i32;
    let floor_contacts: Vec<[i32; 2]> = p.data().contact().iter().map(|c| c.geom).filter(|g| g.contains(&floor) && !g.contains(&(p.indices().parcel_geom as i32))).collect();
    if tip[2] < spec.fingertip_radius {
        assert!(floor_contacts.iter().all(|g| g.contains(&tip_geom)) && !floor_contacts.is_empty(), "{tip:?} {floor_contacts:?}");
    } else {
        panic!("pose does not reach the floor: fingertip at {tip:?}");
    }
}

#[test]
fn reset_restores_the_start_and_rebuilds_only_on_change() {
    let spec = SceneSpec { arm_start_q: [[0.1; N_JOINTS], [-0.2; N_JOINTS]], ..SceneSpec::default() };
    let mut p = MujocoPlant::new(&spec).unwrap();
    assert_eq!(p.sense().q, spec.arm_start_q);
    for _ in 0..10 {
        p.apply(&Actuation { tau: [[5.0; N_JOINTS]; 2] });
        p.step(1.0 / 240.0).unwrap();
    }
    assert_ne!(p.sense().q, spec.arm_start_q);
    let model_before: *const MjModel = p.model();
    p.reset(&spec).unwrap();
    assert_eq!(p.model() as *const MjModel, model_before, "same scene: data reset only");
    let s = p.sense();
    assert_eq!((s.time, s.q, s.qd), (0.0, spec.arm_start_q, [[0.0; N_JOINTS]; 2]));
    assert_eq!(s.tau_applied, [[0.0; N_JOINTS]; 2]);
    assert_eq!(s.parcel_position, [0.0, -0.4, 0.1]);
    assert_eq!(s.parcel_quat, [1.0, 0.0, 0.0, 0.0]);
    let heavier = SceneSpec { parcel_mass: 7.5, ..spec.clone() };
    p.reset(&heavier).unwrap();
    assert_eq!(p.model().body_mass()[p.indices().parcel_body], 7.5);
    assert!(p.scene_xml().contains("mass=\"7.5\""));
    // A parcel turned on the floor starts turned, and stays so at rest.
    let turned = SceneSpec { parcel_yaw: 0.15, ..heavier.clone() };
    p.reset(&turned).unwrap();
    let [w, x, y, z] = p.sense().parcel_quat;
    assert!((w - 0.075f64.cos()).abs() < 1e-12 && (z - 0.075f64.sin()).abs() < 1e-12 && x == 0.0 && y == 0.0, "{:?}", [w, x, y, z]);
    for _ in 0..48 {
        p.step(1.0 / 240.0).unwrap();
    }
    let yaw = 2.0 * p.sense().parcel_quat[3].atan2(p.sense().parcel_quat[0]);
    assert!((yaw - 0.15).abs() < 1e-3, "resting yaw {yaw}");
    p.reset(&heavier).unwrap();
    // A bad scene is refused and the plant keeps its scene.
    let bad = SceneSpec { parcel_mass: -1.0, ..spec };
    let err = p.reset(&bad).unwrap_err();
    assert!(err.to_string().contains("parcel_mass"), "{err}");
    assert_eq!(p.spec().parcel_mass, 7.5);
}

/// The parcel twist is [ω; v] in world coordinates with v of the box centre: check against
/// finite differences of the pose in free flight.
#[test]
fn parcel_twist_is_world_omega_and_centre_velocity() {
    let spec = SceneSpec { gravity: [0.0; 3], parcel_com_offset: [0.03, -0.02, 0.01], ..SceneSpec::default() };
    let mut p = MujocoPlant::new(&spec).unwrap();
    let s = 0.5_f64.sqrt();
    let quat0 = [s, 0.0, s, 0.0]; // 90° about y, so body and world axes differ
    let twist = [0.3, -0.2, 0.5, 0.1, 0.2, -0.05];
    p.set_parcel_state([0.0, -0.4, 1.0], quat0, twist);
    let s0 = p.sense();
    for k in 0..6 {
        assert!((s0.parcel_twist[k] - twist[k]).abs() < 1e-12, "{:?}", s0.parcel_twist);
    }
    let h = 1e-3;
    p.step(h).unwrap_err(); // not a multiple of 1/960
    let ts = spec.timestep;
    p.step(ts).unwrap();
    let s1 = p.sense();
    for i in 0..3 {
        let v_fd = (s1.parcel_position[i] - s0.parcel_position[i]) / ts;
        // The box centre is not the CoM, so it moves on a circle about it: compare at first order.
        assert!((v_fd - twist[3 + i]).abs() < 1e-3, "v[{i}] fd {v_fd} vs {}", twist[3 + i]);
    }
    // q1 q0⁻¹ = exp(ω ts / 2) in world coordinates.
    let [w0, x0, y0, z0] = s0.parcel_quat;
    let inv0 = [w0, -x0, -y0, -z0];
    let d = mjcf::quat_mul(s1.parcel_quat, inv0);
    for i in 0..3 {
        let w_fd = 2.0 * d[1 + i] / ts;
        assert!((w_fd - twist[i]).abs() < 1e-3, "ω[{i}] fd {w_fd} vs {}", twist[i]);
    }
}

#[test]
fn write_scene_xml_writes_a_loadable_file() {
    let path = std::env::temp_dir().join(format!("parcel_lift_scene_{}.xml", std::process::id()));
    mujoco_plant::write_scene_xml(&SceneSpec::default(), &path).unwrap();
    let m = MjModel::from_xml(&path).unwrap();
    assert_eq!(m.ffi().nu, 14);
    std::fs::remove_file(&path).unwrap();
}

/// The plant's stepping (mj_step2 first, mj_step1 last, the torques as `qfrc_applied` with
/// actuation disabled) follows plain mj_step of the scene's motors driven through `ctrl`
/// exactly, on both profiles (four substeps of 1/960 s, or two of 1/480 s, per 1/240 s step);
/// the sensed fingertip forces are those of plain mj_step's last solve, and the data's
/// kinematics belong to the new state.
#[test]
fn plant_step_equals_plain_mj_step() {
    for (physics, substeps) in [(Physics::Accurate, 4), (Physics::Fast, 2)] {
        let spec = SceneSpec { physics, ..SceneSpec::default() };
        let mut p = MujocoPlant::new(&spec).unwrap();
        // Arm 1's fingertip 3 mm into the parcel's −x face: contact forces from the first step.
        let q1 = [0.3, 0.8, 0.0, -1.2, 0.2, 0.9, 0.0];
        p.set_arm_state(0, &q1, &[0.1; N_JOINTS]);
        let tip = p.fingertip_position(0);
        let reach = 0.5 * spec.parcel_size[0] + spec.fingertip_radius - 0.003;
        p.set_parcel_state([tip[0] + reach, tip[1], tip[2]], [1.0, 0.0, 0.0, 0.0], [0.0; 6]);
        let (mut touching, mut free_steps) = (0, 0);
        let mut motors = p.model().clone();
        let actuation = MjtDisableBit::mjDSBL_ACTUATION as i32;
        assert_eq!(motors.opt().disableflags & actuation, actuation, "the plant skips MuJoCo's actuation");
        motors.opt_mut().disableflags &= !actuation;
        let motor = |arm: usize, j: usize| motors.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, &format!("arm{}_A{}", arm + 1, j + 1)).expect("a motor per joint");
        let ctrl_of: Vec<(usize, usize, usize)> = (0..2).flat_map(|arm| (0..N_JOINTS).map(move |j| (arm, j))).map(|(arm, j)| (arm, j, motor(arm, j))).collect();
        let mut d = MjData::new(Box::new(motors));
        d.copy_state_from_data(p.data(), MjtState::mjSTATE_INTEGRATION as u32).unwrap();
        let h = 1.0 / 240.0;
        let (tip, parcel) = (p.indices().arms[0].fingertip_geom as i32, p.indices().parcel_geom as i32);
        for k in 0..60 {
            let tau = Actuation { tau: [[3.0 * (k as f64 * 0.1).sin(); N_JOINTS], [-2.0; N_JOINTS]] };
            p.apply(&tau);
            let applied = p.sense().tau_applied;
            for &(arm, j, a) in &ctrl_of {
                d.ctrl_mut()[a] = applied[arm][j];
            }
            p.step(h).unwrap();
            // The plant's substeps of this step: `fast` takes one whole step in free motion.
            let dt = p.model().opt().timestep;
            let n = (h / dt).round() as usize;
            assert!(n == substeps || (physics == Physics::Fast && n == 1), "{physics:?} step {k}: {n} substeps");
            free_steps += usize::from(n == 1 && substeps > 1);
            d.model_opt_mut().timestep = dt;
            for _ in 0..n {
                d.step();
            }
            assert_eq!(p.data().qpos(), d.qpos(), "{physics:?} step {k}");
            assert_eq!(p.data().qvel(), d.qvel(), "{physics:?} step {k}");
            // After mj_step, d's contacts and constraint forces are its last solve's.
            let force: f64 = d
                .contact()
                .iter()
                .enumerate()
                .filter(|(_, c)| c.geom.contains(&tip) && c.geom.contains(&parcel))
                .map(|(i, _)| d.contact_force(i)[0])
                .sum();
            assert_eq!(p.sense().fingertip_normal_force[0], force, "{physics:?} step {k}");
            touching += usize::from(force > 1.0);
            let site = p.indices().arms[0].fingertip_site;
            d.forward();
            assert_eq!(p.data().site_xpos()[site], d.site_xpos()[site], "{physics:?} step {k}");
        }
        // Measured: 5 steps on accurate before the parcel is pushed off.
        assert!(touching >= 3, "{physics:?}: the fingertip pressed on the parcel in {touching} steps");
        println!("{physics:?}: {free_steps} of 60 steps whole (free motion)");
    }
}

/// `fast` steps a control step whole while the arms move free (the parcel rests, every fingertip
/// 2 cm or more from the parcel and the floor) and in two substeps otherwise; `accurate` always
/// in four. (A resting parcel squeezed by both fingertips:
/// `the_fast_profile_steps_whole_only_while_the_parcel_rests`.)
#[test]
fn the_fast_profile_steps_free_motion_whole() {
    let h = 1.0 / 240.0;
    // The parcel, put on the floor, settles into its soft contact over its first few steps.
    let q1 = [0.3, 0.8, 0.0, -1.2, 0.2, 0.9, 0.0];
    let mut bent = plant();
    bent.set_arm_state(0, &q1, &[0.0; N_JOINTS]);
    let tip = bent.fingertip_position(0);
    let substep_after_a_step = |physics: Physics, tip_gap: Option<f64>, parcel_speed: f64| {
        // A parcel as tall as twice the bent arm's fingertip height: its centre level with it.
        let spec = SceneSpec { physics, parcel_size: [0.2, 0.2, 2.0 * tip[2]], ..SceneSpec::default() };
        let mut p = MujocoPlant::new(&spec).unwrap();
        if let Some(gap) = tip_gap {
            // Arm 1's fingertip `gap` from the parcel's −x face (negative: into it).
            p.set_arm_state(0, &q1, &[0.0; N_JOINTS]);
            let reach = 0.5 * spec.parcel_size[0] + spec.fingertip_radius + gap;
            p.set_parcel_state([tip[0] + reach, tip[1], tip[2]], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, parcel_speed, 0.0]);
        } else if parcel_speed != 0.0 {
            let [x, y] = spec.parcel_start_xy;
            p.set_parcel_state([x, y, 0.5 * spec.parcel_size[2]], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, parcel_speed, 0.0]);
        }
        let steps = if parcel_speed == 0.0 { 20 } else { 1 };
        for _ in 0..steps {
            let hold = hold_torques(&p);
            p.apply(&hold);
            p.step(h).unwrap();
        }
        p.model().opt().timestep
    };
    // Upright arms, the parcel at rest on the floor.
    assert_eq!(substep_after_a_step(Physics::Fast, None, 0.0), h);
    assert_eq!(substep_after_a_step(Physics::Accurate, None, 0.0), h / 4.0);
    // The parcel sliding at 5 cm/s.
    assert_eq!(substep_after_a_step(Physics::Fast, None, 0.05), h / 2.0);
    // A fingertip 1 cm from the parcel, 3 mm into it (pushing it off its rest); 5 cm away.
    assert_eq!(substep_after_a_step(Physics::Fast, Some(0.01), 0.0), h / 2.0);
    assert_eq!(substep_after_a_step(Physics::Fast, Some(-0.003), 0.0), h / 2.0);
    assert_eq!(substep_after_a_step(Physics::Fast, Some(0.05), 0.0), h);
}

#[test]
fn snapshot_restore_replays_exactly() {
    let mut p = plant();
    p.set_arm_state(0, &[0.3, 0.8, 0.0, -1.2, 0.2, 0.9, 0.0], &[0.2; N_JOINTS]);
    let snap = p.snapshot();
    let act = Actuation { tau: [[4.0; N_JOINTS], [-3.0; N_JOINTS]] };
    let run = |p: &mut MujocoPlant| {
        for _ in 0..24 {
            p.apply(&act);
            p.step(1.0 / 240.0).unwrap();
        }
        p.sense()
    };
    let first = run(&mut p);
    p.restore(&snap).unwrap();
    assert_eq!(p.sense().time, 0.0);
    let second = run(&mut p);
    assert_eq!(first, second);
    let mut other = MujocoPlant::new(&SceneSpec { parcel_mass: 2.0, ..SceneSpec::default() }).unwrap();
    assert!(other.restore(&snap).is_err());
}

/// A reset to the scene the plant already has keeps the model, and with it the `fast` profile's
/// free-motion step: the reset puts the compiled timestep back, as a fresh plant has it.
#[test]
fn a_reset_to_the_same_scene_restores_the_compiled_timestep() {
    let h = 1.0 / 240.0;
    let spec = SceneSpec { physics: Physics::Fast, ..SceneSpec::default() };
    let mut p = MujocoPlant::new(&spec).unwrap();
    let compiled = p.model().opt().timestep;
    for _ in 0..20 {
        let hold = hold_torques(&p);
        p.apply(&hold);
        p.step(h).unwrap();
    }
    assert_eq!(p.model().opt().timestep, h, "the arms move free: one whole step");
    p.reset(&spec).unwrap();
    assert_eq!(p.model().opt().timestep, compiled);
    assert!(compiled < h);
}
