//! The controller's own model (`controller_fmu::model`, from `models/iiwa14.urdf`) against
//! MuJoCo's (the MJCF `mujoco_plant::mjcf::arm_mjcf` generates from the same URDF): one arm on
//! the world origin, 1000 seeded random configurations within the joint limits (DESIGN.md,
//! "Quality bar": agreement to about 1e-9 relative; here 1e-12).
//!
//! Error measure, for every quantity: the norm-relative error ‖a − b‖ / max(‖b‖, 1e-12), a the
//! model's value, b MuJoCo's, ‖·‖ the Frobenius norm of the whole matrix or vector (M, J_b,
//! R) or the Euclidean norm (g, c, p). The worst over all samples is printed (`--nocapture`)
//! and must be ≤ 1e-12 (measured: 9e-14 for c with gravity on, where two biases of about the
//! same size are subtracted; 3e-15 or less for M, g, c + g, J_b and the pose).
//!
//! MuJoCo side: M = `mj_fullM`; `qfrc_bias` = c(q, q̇) + g(q), so g = qfrc_bias at q̇ = 0 and
//! c = qfrc_bias(q, q̇) − qfrc_bias(q, 0) with gravity on, or qfrc_bias(q, q̇) directly with
//! gravity off; the fingertip site's `site_xpos`/`site_xmat`; `mj_jacSite`'s `jacr`/`jacp`
//! (world frame, the site's linear velocity) rotated into the site frame, `J_b = [Rᵀ jacr; Rᵀ
//! jacp]` (rows [ω; v]).
#![allow(clippy::needless_range_loop)] // index loops read like the equations here

use controller_fmu::model::{Arm, ChainMode};
use mujoco_plant::mjcf;
use mujoco_rs::prelude::*;
use nalgebra::{DMatrix, Matrix3, SMatrix, SVector, Vector3};
use plant_api::SceneSpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 7;
const SAMPLES: usize = 1000;
const TOL: f64 = 1e-12;
const SEED: u64 = 0x11_0a_14;
/// Name of the fingertip site of the single arm (`arm_mjcf` prefixes names `arm1_`).
const FINGERTIP_SITE: &str = "arm1_fingertip";

/// ‖a − b‖_F / max(‖b‖_F, 1e-12).
fn rel<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    (a - b).norm() / b.norm().max(1e-12)
}

/// The single arm in MuJoCo.
struct Mj {
    model: MjModel,
    site: usize,
    joint_qpos: [usize; N],
}

impl Mj {
    fn new(gravity: [f64; 3]) -> Self {
        let spec = SceneSpec { gravity, ..SceneSpec::default() };
        let xml = mjcf::arm_mjcf(&spec).expect("arm MJCF");
        let model = MjModel::from_xml_string(&xml).expect("MuJoCo loads the arm");
        assert_eq!((model.ffi().nq, model.ffi().nv), (N as i64, N as i64));
        assert_eq!(model.ffi().opt.gravity, gravity);
        let site = model.name_to_id(MjtObjBase::mjOBJ_SITE, FINGERTIP_SITE).expect("fingertip site");
        // qpos/dof order must be A1…A7.
        let joint_qpos = std::array::from_fn(|i| {
            let j = model.name_to_id(MjtObjBase::mjOBJ_JOINT, &format!("arm1_iiwa_joint_{}", i + 1)).expect("joint");
            let adr = model.jnt_qposadr()[j] as usize;
            assert_eq!(adr, i, "joint A{} qpos address", i + 1);
            assert_eq!(model.jnt_dofadr()[j] as usize, i, "joint A{} dof address", i + 1);
            adr
        });
        Self { model, site, joint_qpos }
    }
}

/// MuJoCo's quantities at one (q, q̇).
struct MjSample {
    mass_matrix: SMatrix<f64, N, N>,
    bias: SVector<f64, N>,
    position: Vector3<f64>,
    rotation: Matrix3<f64>,
    jacobian_body: SMatrix<f64, 6, N>,
}

fn mujoco_at(mj: &Mj, data: &mut MjData<&MjModel>, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> MjSample {
    for i in 0..N {
        data.qpos_mut()[mj.joint_qpos[i]] = q[i];
        data.qvel_mut()[i] = qd[i];
    }
    data.forward();
    let mut m = vec![0.0; N * N];
    data.full_m(&mut m).unwrap();
    let mass_matrix = SMatrix::<f64, N, N>::from_row_slice(&m);
    let bias = SVector::<f64, N>::from_column_slice(data.qfrc_bias());
    let position = Vector3::from(data.site_xpos()[mj.site]);
    // site_xmat is row-major.
    let rotation = Matrix3::from_row_slice(&data.site_xmat()[mj.site]);
    let (jacp, jacr) = data.jac_site(true, true, mj.site);
    let (jacp, jacr) = (DMatrix::from_row_slice(3, N, &jacp), DMatrix::from_row_slice(3, N, &jacr));
    let rt = DMatrix::from_iterator(3, 3, rotation.transpose().iter().copied());
    let (w, v) = (&rt * jacr, &rt * jacp);
    let jacobian_body = SMatrix::<f64, 6, N>::from_fn(|r, c| if r < 3 { w[(r, c)] } else { v[(r - 3, c)] });
    MjSample { mass_matrix, bias, position, rotation, jacobian_body }
}

fn random_q(rng: &mut ChaCha8Rng, arm: &Arm<N>) -> SVector<f64, N> {
    let l = arm.limits();
    SVector::from_fn(|i, _| rng.random_range(l.position_lower[i]..=l.position_upper[i]))
}

fn random_qd(rng: &mut ChaCha8Rng, arm: &Arm<N>) -> SVector<f64, N> {
    let l = arm.limits();
    SVector::from_fn(|i, _| rng.random_range(-l.velocity[i]..=l.velocity[i]))
}

#[derive(Default)]
struct Worst {
    names: Vec<&'static str>,
    values: Vec<(f64, usize)>,
}

impl Worst {
    fn record(&mut self, name: &'static str, err: f64, sample: usize) {
        let k = match self.names.iter().position(|n| *n == name) {
            Some(k) => k,
            None => {
                self.names.push(name);
                self.values.push((0.0, 0));
                self.names.len() - 1
            }
        };
        // NaN counts as the worst possible error.
        if err.is_nan() || err > self.values[k].0 {
            self.values[k] = (if err.is_nan() { f64::INFINITY } else { err }, sample);
        }
    }

    fn report_and_check(&self, label: &str) {
        for (name, (err, sample)) in self.names.iter().zip(&self.values) {
            eprintln!("model vs MuJoCo, {label}: {name:<22} worst relative error {err:.2e} (sample {sample})");
        }
        for (name, (err, sample)) in self.names.iter().zip(&self.values) {
            assert!(*err <= TOL, "{label}: {name} differs by {err:.3e} relative at sample {sample} (tolerance {TOL:e})");
        }
    }
}

#[test]
fn model_matches_mujoco_with_gravity() {
    let arm = Arm::<N>::iiwa14(ChainMode::Full7).unwrap();
    let spec = SceneSpec::default();
    assert_eq!(arm.gravity_world().as_slice(), &spec.gravity, "both sides must use the same gravity");
    let mj = Mj::new(spec.gravity);
    let mut data = MjData::new(&mj.model);
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut worst = Worst::default();
    for k in 0..SAMPLES {
        let q = random_q(&mut rng, &arm);
        let qd = random_qd(&mut rng, &arm);
        let state = arm.state(&q);
        let kin = state.kinematics();

        let at_rest = mujoco_at(&mj, &mut data, &q, &SVector::zeros());
        let moving = mujoco_at(&mj, &mut data, &q, &qd);
        worst.record("M (mj_fullM)", rel(state.mass_matrix(), &at_rest.mass_matrix), k);
        worst.record("g (bias, qd = 0)", rel(state.gravity_forces(), &at_rest.bias), k);
        // MuJoCo's Coriolis part: the bias at q̇ minus its gravity part (the bias at q̇ = 0).
        let c_mj = moving.bias - at_rest.bias;
        worst.record("c (bias - gravity)", rel(&arm.coriolis_forces(&state, &qd), &c_mj), k);
        worst.record("c + g (qfrc_bias)", rel(&arm.bias_forces(&state, &qd), &moving.bias), k);
        // The base is on the world origin: T_sb = T_world_tip.
        let t = kin.pose();
        assert_eq!(kin.pose_world(), t);
        let p: Vector3<f64> = t.fixed_view::<3, 1>(0, 3).into_owned();
        let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into_owned();
        worst.record("fingertip position", rel(&p, &at_rest.position), k);
        worst.record("fingertip orientation", rel(&r, &at_rest.rotation), k);
        worst.record("J_b (jacSite in {b})", rel(kin.jacobian_body(), &at_rest.jacobian_body), k);
        // The fingertip is a point of the last body: its Jacobian does not depend on q̇.
        assert_eq!(moving.jacobian_body, at_rest.jacobian_body);
    }
    worst.report_and_check("gravity on");
}

#[test]
fn model_matches_mujoco_without_gravity() {
    let arm = Arm::<N>::iiwa14(ChainMode::Full7).unwrap().with_gravity(&Vector3::zeros()).unwrap();
    let mj = Mj::new([0.0; 3]);
    let mut data = MjData::new(&mj.model);
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 1);
    let mut worst = Worst::default();
    for k in 0..SAMPLES {
        let q = random_q(&mut rng, &arm);
        let qd = random_qd(&mut rng, &arm);
        let state = arm.state(&q);
        let moving = mujoco_at(&mj, &mut data, &q, &qd);
        // Without gravity qfrc_bias is c alone.
        worst.record("c (qfrc_bias)", rel(&arm.coriolis_forces(&state, &qd), &moving.bias), k);
        worst.record("c + g (qfrc_bias)", rel(&arm.bias_forces(&state, &qd), &moving.bias), k);
        worst.record("M (mj_fullM)", rel(state.mass_matrix(), &moving.mass_matrix), k);
        assert_eq!(*state.gravity_forces(), SVector::<f64, N>::zeros(), "g must vanish without gravity");
        let at_rest = mujoco_at(&mj, &mut data, &q, &SVector::zeros());
        assert_eq!(at_rest.bias, SVector::<f64, N>::zeros(), "MuJoCo's bias must vanish at rest without gravity");
    }
    worst.report_and_check("gravity off");
}

/// The 6-DoF model (A3 locked at 0) is the 7-DoF one at θ3 = 0 with A3's row and column
/// removed: M, g and J_b.
#[test]
fn locked_a3_is_full7_without_a3() {
    let arm7 = Arm::<7>::iiwa14(ChainMode::Full7).unwrap();
    let arm6 = Arm::<6>::iiwa14(ChainMode::LockedA3).unwrap();
    const KEEP: [usize; 6] = [0, 1, 3, 4, 5, 6];
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 2);
    let (mut worst_m, mut worst_g, mut worst_j, mut worst_t) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for _ in 0..SAMPLES {
        let mut q7 = random_q(&mut rng, &arm7);
        q7[2] = 0.0;
        let q6 = SVector::<f64, 6>::from_fn(|i, _| q7[KEEP[i]]);
        let (s7, s6) = (arm7.state(&q7), arm6.state(&q6));
        let m7 = SMatrix::<f64, 6, 6>::from_fn(|i, j| s7.mass_matrix()[(KEEP[i], KEEP[j])]);
        let g7 = SVector::<f64, 6>::from_fn(|i, _| s7.gravity_forces()[KEEP[i]]);
        let j7 = SMatrix::<f64, 6, 6>::from_fn(|r, c| s7.kinematics().jacobian_body()[(r, KEEP[c])]);
        worst_m = worst_m.max(rel(s6.mass_matrix(), &m7));
        worst_g = worst_g.max(rel(s6.gravity_forces(), &g7));
        worst_j = worst_j.max(rel(s6.kinematics().jacobian_body(), &j7));
        worst_t = worst_t.max(rel(s6.kinematics().pose(), s7.kinematics().pose()));
    }
    eprintln!(
        "LockedA3 vs Full7 at θ3 = 0 (A3 removed): worst relative error M {worst_m:.2e}, g {worst_g:.2e}, J_b {worst_j:.2e}, T_sb {worst_t:.2e}"
    );
    for (name, e) in [("M", worst_m), ("g", worst_g), ("J_b", worst_j), ("T_sb", worst_t)] {
        assert!(e <= TOL, "LockedA3 {name} differs from Full7 by {e:.3e} relative");
    }
}

/// The comparison itself can fail: a small change of one inertial is seen.
#[test]
fn the_comparison_detects_a_wrong_inertial() {
    let arm = Arm::<N>::iiwa14(ChainMode::Full7).unwrap();
    let urdf = controller_fmu::model::IIWA14_URDF.replace(r#"<mass value="1.8"/>"#, r#"<mass value="1.8000001"/>"#);
    assert_ne!(urdf, controller_fmu::model::IIWA14_URDF);
    let wrong = Arm::<N>::from_urdf_str(&urdf, controller_fmu::model::DEFAULT_TIP, ChainMode::Full7).unwrap();
    let mj = Mj::new(SceneSpec::default().gravity);
    let mut data = MjData::new(&mj.model);
    let mut rng = ChaCha8Rng::seed_from_u64(SEED + 3);
    let q = random_q(&mut rng, &arm);
    let at_rest = mujoco_at(&mj, &mut data, &q, &SVector::zeros());
    let (e_ok, e_wrong) = (
        rel(arm.state(&q).gravity_forces(), &at_rest.bias),
        rel(wrong.state(&q).gravity_forces(), &at_rest.bias),
    );
    assert!(e_ok <= TOL && e_wrong > 10.0 * TOL, "right {e_ok:.2e}, 1e-7 kg off {e_wrong:.2e}");
}
