//! [`MujocoPlant`]: the [`Plant`] on MuJoCo.

use mujoco_rs::prelude::*;
use plant_api::robot::TorqueLatch;
use plant_api::{Actuation, N_ARMS, N_JOINTS, Physics, Plant, PlantError, SceneSpec, Sensors, substeps};

use crate::mjcf::{self, ARM_PREFIXES, PARCEL};

/// How far (m) a fingertip not touching the parcel must be from it and the floor for the `fast`
/// profile's whole step: a fingertip at 1.5 m/s, faster than any reference asks, covers 6 mm in
/// a 1/240 s step, so it is stepped finely again a few steps before it touches.
const FREE_MOTION_CLEARANCE: f64 = 0.02;
/// Below these speeds (m/s, rad/s) the parcel rests on the floor; one that still settles after
/// the release is stepped finely.
const REST_SPEED: f64 = 0.01;
const REST_RATE: f64 = 0.05;

/// The MuJoCo data type the plant owns; the data owns its model (boxed, so nothing is
/// self-referential).
pub type PlantData = MjData<Box<MjModel>>;

/// Model indices of one arm.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmIndices {
    /// `qpos` address of each joint A1…A7.
    pub qpos: [usize; N_JOINTS],
    /// `qvel` (dof) address of each joint.
    pub dof: [usize; N_JOINTS],
    /// Control range `[lo, hi]` of each motor, N·m.
    pub ctrlrange: [[f64; 2]; N_JOINTS],
    /// Fingertip sphere geom id.
    pub fingertip_geom: usize,
    /// Fingertip site id (the sphere centre).
    pub fingertip_site: usize,
}

/// Model indices of the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneIndices {
    /// Per arm.
    pub arms: [ArmIndices; N_ARMS],
    /// Parcel body id.
    pub parcel_body: usize,
    /// Parcel box geom id.
    pub parcel_geom: usize,
    /// Floor plane geom id.
    pub floor_geom: usize,
    /// `qpos` address of the parcel's free joint (position, then quaternion w x y z).
    pub parcel_qpos: usize,
    /// `qvel` address of the parcel's free joint (linear velocity of the body origin in world
    /// coordinates, then angular velocity in body coordinates: MuJoCo's convention).
    pub parcel_dof: usize,
}

impl SceneIndices {
    fn find(model: &MjModel) -> Result<Self, PlantError> {
        let id = |ty: MjtObjBase, name: &str| {
            model.name_to_id(ty, name).ok_or_else(|| PlantError::Backend(format!("generated scene has no {ty:?} named {name}")))
        };
        let mut arms = Vec::with_capacity(N_ARMS);
        for prefix in ARM_PREFIXES {
            let mut a = ArmIndices {
                qpos: [0; N_JOINTS],
                dof: [0; N_JOINTS],
                ctrlrange: [[0.0; 2]; N_JOINTS],
                fingertip_geom: id(MjtObjBase::mjOBJ_GEOM, &format!("{prefix}fingertip"))?,
                fingertip_site: id(MjtObjBase::mjOBJ_SITE, &format!("{prefix}fingertip"))?,
            };
            for j in 0..N_JOINTS {
                let act = id(MjtObjBase::mjOBJ_ACTUATOR, &format!("{prefix}A{}", j + 1))?;
                let jnt = model.actuator_trnid()[act][0] as usize;
                let ctrl = model.actuator_ctrladr()[act] as usize;
                a.qpos[j] = model.jnt_qposadr()[jnt] as usize;
                a.dof[j] = model.jnt_dofadr()[jnt] as usize;
                a.ctrlrange[j] = model.actuator_ctrlrange()[ctrl];
            }
            arms.push(a);
        }
        let free = id(MjtObjBase::mjOBJ_JOINT, &format!("{PARCEL}_free"))?;
        Ok(Self {
            arms: arms.try_into().expect("two arms"),
            parcel_body: id(MjtObjBase::mjOBJ_BODY, PARCEL)?,
            parcel_geom: id(MjtObjBase::mjOBJ_GEOM, PARCEL)?,
            floor_geom: id(MjtObjBase::mjOBJ_GEOM, mjcf::FLOOR)?,
            parcel_qpos: model.jnt_qposadr()[free] as usize,
            parcel_dof: model.jnt_dofadr()[free] as usize,
        })
    }
}

/// Two iiwa 14 arms and a parcel in MuJoCo, torque-controlled.
///
/// After [`reset`](Plant::reset) and [`set_arm_state`](Plant::set_arm_state) the plant runs
/// `mj_forward`; [`step`](Plant::step) ends in `mj_step1` (MuJoCo's split of `mj_step`: the
/// position and velocity stages, collision included), not a whole `mj_forward`, and the next
/// step starts with `mj_step2` (actuation, the constraint solve, integration) after the new
/// torques are applied. So [`sense`](Plant::sense) and [`data`](Self::data) give positions,
/// velocities, `qfrc_bias` and the contact list of the current state; the fingertip forces
/// [`sense`](Plant::sense) reports are those of the last constraint solve (of the step's last
/// substep, as a real force sensor reports them), and `data`'s accelerations and constraint
/// forces are that solve's too.
#[derive(Debug)]
pub struct MujocoPlant {
    spec: SceneSpec,
    xml: String,
    data: PlantData,
    idx: SceneIndices,
    torques: TorqueLatch,
    /// Set when the simulation diverged; cleared by `reset`.
    diverged: Option<String>,
    /// Hash of `xml`, to match snapshots to scenes.
    scene_hash: u64,
    /// Whether `xml` is [`mjcf::scene_mjcf`] of `spec` (not an MJCF given to [`MujocoPlant::from_scene_xml`]).
    xml_of_spec: bool,
    /// The fingertip–parcel normal forces of the last constraint solve (N), per arm.
    tip_force: [f64; N_ARMS],
    /// The compiled model's timestep (s): the `fast` profile changes it while the arms move
    /// free, and a reset to the same scene, which keeps the model, puts it back.
    timestep: f64,
}

/// A saved plant state ([`MujocoPlant::snapshot`]): MuJoCo's full integration state
/// (`mjSTATE_INTEGRATION`: time, qpos, qvel, ctrl, warm start, …) and the applied torques.
#[derive(Clone, Debug)]
pub struct PlantSnapshot {
    state: Box<[f64]>,
    applied: [[f64; N_JOINTS]; N_ARMS],
    clipped: [[bool; N_JOINTS]; N_ARMS],
    scene_hash: u64,
}

fn hash_xml(xml: &str) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    xml.hash(&mut h);
    h.finish()
}

const SNAPSHOT_STATE: u32 = MjtState::mjSTATE_INTEGRATION as u32;

fn compile(xml: &str) -> Result<(PlantData, SceneIndices), PlantError> {
    let mut model = MjModel::from_xml_string(xml).map_err(|e| PlantError::Backend(e.to_string()))?;
    let idx = SceneIndices::find(&model)?;
    // The motors are gear-1 joint motors: their torque is the joint's, so the plant writes it to
    // `qfrc_applied` and MuJoCo skips its actuation stage (2 % of a fast episode; the same sums,
    // bit for bit). The scene keeps its motors for other masters, which write `ctrl`.
    model.opt_mut().disableflags |= MjtDisableBit::mjDSBL_ACTUATION as i32;
    let data = MjData::try_new(Box::new(model)).map_err(|e| PlantError::Backend(e.to_string()))?;
    Ok((data, idx))
}

impl MujocoPlant {
    /// Builds the scene `spec` and resets it (see [`Plant::reset`]).
    ///
    /// # Errors
    /// [`PlantError::Scene`] if `spec` does not validate, [`PlantError::Backend`] if the
    /// generated MJCF does not compile.
    pub fn new(spec: &SceneSpec) -> Result<Self, PlantError> {
        let mut plant = Self::from_scene_xml(spec, scene_xml_for(spec)?)?;
        plant.xml_of_spec = true;
        Ok(plant)
    }

    /// Builds the scene `spec` from `xml`, an MJCF of it (e.g. [`mjcf::scene_mjcf`]'s output
    /// saved as a file, as the plant FMU carries it), and resets it.
    ///
    /// # Errors
    /// [`PlantError::Scene`] if `spec` does not validate, [`PlantError::Backend`] if `xml` does
    /// not compile or lacks a body, joint, geom, site or actuator the generated scene has.
    pub fn from_scene_xml(spec: &SceneSpec, xml: String) -> Result<Self, PlantError> {
        spec.validate()?;
        let (data, idx) = compile(&xml)?;
        let timestep = data.model_opt().timestep;
        let mut plant = Self {
            spec: spec.clone(),
            scene_hash: hash_xml(&xml),
            xml_of_spec: false,
            xml,
            data,
            idx,
            torques: TorqueLatch::default(),
            diverged: None,
            tip_force: [0.0; N_ARMS],
            timestep,
        };
        plant.restart();
        Ok(plant)
    }

    /// The scene the plant was last reset to.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// The MJCF the current model was compiled from.
    pub fn scene_xml(&self) -> &str {
        &self.xml
    }

    /// The MuJoCo model (read-only).
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The MuJoCo data (read-only), forward-consistent with the current state.
    pub fn data(&self) -> &PlantData {
        &self.data
    }

    /// Model indices of the arms and the parcel.
    pub fn indices(&self) -> &SceneIndices {
        &self.idx
    }

    /// MuJoCo's gravity + Coriolis + centrifugal joint torques (`qfrc_bias`) of arm `arm` at
    /// the current state, N·m. Feeding these back as torques holds an arm still.
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn bias_torques(&self, arm: usize) -> [f64; N_JOINTS] {
        let b = self.data.qfrc_bias();
        self.idx.arms[arm].dof.map(|d| b[d])
    }

    /// World position of arm `arm`'s fingertip site (sphere centre), m.
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn fingertip_position(&self, arm: usize) -> [f64; 3] {
        self.data.site_xpos()[self.idx.arms[arm].fingertip_site]
    }

    /// MuJoCo's Jacobians of arm `arm`'s fingertip site at the current state (`mj_jacSite`):
    /// `(jp, jr)` with `jp[i][j]` = ∂(site position)_i/∂q_j and `jr` the angular part, both
    /// in world coordinates, columns A1…A7.
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn fingertip_jacobian(&self, arm: usize) -> ([[f64; N_JOINTS]; 3], [[f64; N_JOINTS]; 3]) {
        let a = &self.idx.arms[arm];
        let nv = self.model().ffi().nv as usize;
        let (jp, jr) = self.data.jac_site(true, true, a.fingertip_site);
        let pick = |j: &[f64]| std::array::from_fn(|r| a.dof.map(|d| j[r * nv + d]));
        (pick(&jp), pick(&jr))
    }

    /// `mj_step` over a control step of `h` s, in the plant's substeps, with `tau` written as the
    /// joint torques: no clipping, no checks, no sensing. The floor that `parcel-lift bench` measures the plant's own step against;
    /// the plant is left with a forward-inconsistent data (call [`reset`](Plant::reset) after).
    ///
    /// # Errors
    /// [`PlantError::StepLength`] if `h` is not a multiple of the scene's timestep.
    pub fn bare_mj_step(&mut self, tau: &[[f64; N_JOINTS]; N_ARMS], h: f64) -> Result<(), PlantError> {
        self.write_joint_torques(tau);
        // The plant's substeps (the whole step of `fast` on a resting parcel included): the same physics.
        for _ in 0..self.set_substeps(h)? {
            self.data.step();
        }
        Ok(())
    }

    /// Saves the current state (to [`restore`](Self::restore) later, e.g. to rerun from a
    /// checkpoint; deterministic: the same torques from the same snapshot give the same run).
    pub fn snapshot(&self) -> PlantSnapshot {
        PlantSnapshot {
            state: self.data.state(SNAPSHOT_STATE),
            applied: *self.torques.applied(),
            clipped: *self.torques.clipped(),
            scene_hash: self.scene_hash,
        }
    }

    /// Restores a state saved by [`snapshot`](Self::snapshot) and runs `mj_forward`.
    ///
    /// # Errors
    /// [`PlantError::Backend`] if the snapshot was taken in a different scene; the plant is
    /// unchanged.
    pub fn restore(&mut self, snap: &PlantSnapshot) -> Result<(), PlantError> {
        if snap.scene_hash != self.scene_hash {
            return Err(PlantError::Backend("snapshot belongs to a different scene".into()));
        }
        self.data.set_state(&snap.state, SNAPSHOT_STATE).map_err(|e| PlantError::Backend(e.to_string()))?;
        self.torques.restore(snap.applied, snap.clipped);
        self.diverged = None;
        self.forward();
        Ok(())
    }

    /// `mj_forward`, and the fingertip forces of its solve.
    fn forward(&mut self) {
        self.data.forward();
        self.tip_force = [0, 1].map(|arm| self.fingertip_force(arm));
    }

    /// Puts the parcel at `position` (box centre, world, m) with orientation `quat`
    /// (`[w, x, y, z]`, normalised here) and velocity `twist` = `[ω; v]` (world coordinates,
    /// v of the box centre; the convention of [`Sensors::parcel_twist`]), then runs
    /// `mj_forward`. For experiments that start with the parcel elsewhere than on the floor.
    pub fn set_parcel_state(&mut self, position: [f64; 3], quat: [f64; 4], twist: [f64; 6]) {
        let n = quat.iter().map(|v| v * v).sum::<f64>().sqrt();
        let q = quat.map(|v| v / n);
        let r = quat_to_matrix(q);
        // Free joint: qvel = [v, world; ω, body coordinates] → ω_body = Rᵀ ω_world.
        let w_body: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| r[k][i] * twist[k]).sum());
        let (pq, pd) = (self.idx.parcel_qpos, self.idx.parcel_dof);
        let qpos = self.data.qpos_mut();
        qpos[pq..pq + 3].copy_from_slice(&position);
        qpos[pq + 3..pq + 7].copy_from_slice(&q);
        let qvel = self.data.qvel_mut();
        qvel[pd..pd + 3].copy_from_slice(&twist[3..6]);
        qvel[pd + 3..pd + 6].copy_from_slice(&w_body);
        if self.non_finite_state().is_none() {
            self.forward();
        }
    }

    /// Normal force between arm `arm`'s fingertip and the parcel, N (see
    /// [`Sensors::fingertip_normal_force`]).
    fn fingertip_force(&self, arm: usize) -> f64 {
        let (tip, parcel) = (self.idx.arms[arm].fingertip_geom as i32, self.idx.parcel_geom as i32);
        self.data
            .contact()
            .iter()
            .enumerate()
            .filter(|(_, c)| (c.geom[0] == tip && c.geom[1] == parcel) || (c.geom[0] == parcel && c.geom[1] == tip))
            .map(|(i, _)| self.data.contact_force(i)[0])
            .sum()
    }

    /// Writes the arms' joint torques to `qfrc_applied` (actuation is disabled: see `compile`).
    fn write_joint_torques(&mut self, tau: &[[f64; N_JOINTS]; N_ARMS]) {
        let qfrc = self.data.qfrc_applied_mut();
        for (arm, a) in self.idx.arms.iter().enumerate() {
            for j in 0..N_JOINTS {
                qfrc[a.dof[j]] = tau[arm][j];
            }
        }
    }

    /// Sets MuJoCo's timestep for a control step of `h` s from the current state and returns
    /// the number of substeps: the profile's [`effective_timestep`](SceneSpec::effective_timestep),
    /// or in `fast` one step of `h` while the parcel rests ([`parcel_rests`](Self::parcel_rests)):
    /// the arms' free motion, whose step costs a quarter of two substeps with contacts, and the
    /// squeeze and release of a parcel that does not move (on `thesis` episodes 3..8 at seed 1,
    /// callgrind: 7.1 % of the episodes' instructions; validated by `physics-check`).
    fn set_substeps(&mut self, h: f64) -> Result<usize, PlantError> {
        let dt = self.spec.effective_timestep();
        let n = substeps(h, dt)?;
        let (n, dt) = if self.steps_whole() { (1, h) } else { (n, dt) };
        if self.data.model_opt().timestep != dt {
            self.data.model_opt_mut().timestep = dt;
        }
        Ok(n)
    }

    /// Whether the next control step runs as one MuJoCo step of its whole length: in `fast`
    /// while the parcel rests ([`set_substeps`](Self::set_substeps)), never in `accurate`.
    pub fn steps_whole(&self) -> bool {
        self.spec.physics == Physics::Fast && self.parcel_rests()
    }

    /// Whether the parcel rests on the floor touched by nothing but the floor and the
    /// fingertips, and every fingertip either touches it or keeps at least
    /// [`FREE_MOTION_CLEARANCE`] from it and the floor (the contacts and poses of the last
    /// `mj_step1`).
    fn parcel_rests(&self) -> bool {
        let (parcel, floor) = (self.idx.parcel_geom as i32, self.idx.floor_geom as i32);
        let tips = self.idx.arms.each_ref().map(|a| a.fingertip_geom as i32);
        let (mut on_floor, mut touching) = (false, [false; N_ARMS]);
        for c in self.data.contact() {
            let is = |a: i32, b: i32| (c.geom[0] == a && c.geom[1] == b) || (c.geom[0] == b && c.geom[1] == a);
            if is(parcel, floor) {
                on_floor = true;
            } else if let Some(arm) = tips.iter().position(|&t| is(t, parcel)) {
                touching[arm] = true;
            } else {
                // A link on the parcel, a fingertip on the floor.
                return false;
            }
        }
        let (qvel, pd) = (self.data.qvel(), self.idx.parcel_dof);
        let speed = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !on_floor || speed(&qvel[pd..pd + 3]) > REST_SPEED || speed(&qvel[pd + 3..pd + 6]) > REST_RATE {
            return false;
        }
        let (xpos, xmat, size) = (self.data.geom_xpos(), self.data.geom_xmat(), self.model().geom_size());
        let (c, r, half) = (xpos[self.idx.parcel_geom], xmat[self.idx.parcel_geom], size[self.idx.parcel_geom]);
        self.idx.arms.iter().zip(touching).all(|(a, touching)| {
            let tip = xpos[a.fingertip_geom];
            let radius = size[a.fingertip_geom][0];
            let d: [f64; 3] = std::array::from_fn(|k| tip[k] - c[k]);
            // The tip in the box's frame, clamped to the box: the nearest point of the box.
            let outside = (0..3).map(|i| {
                let local: f64 = (0..3).map(|k| r[3 * k + i] * d[k]).sum();
                (local.abs() - half[i]).max(0.0)
            });
            let to_box = outside.map(|e| e * e).sum::<f64>().sqrt();
            touching || (to_box - radius > FREE_MOTION_CLEARANCE && tip[2] - radius > FREE_MOTION_CLEARANCE)
        })
    }

    /// Contacts between the parcel and any geom but the fingertips and the floor.
    fn parcel_link_contacts(&self) -> usize {
        let parcel = self.idx.parcel_geom as i32;
        let tips = self.idx.arms.each_ref().map(|a| a.fingertip_geom as i32);
        let floor = self.idx.floor_geom as i32;
        self.data
            .contact()
            .iter()
            .filter(|c| c.geom[0] == parcel || c.geom[1] == parcel)
            .filter(|c| {
                let other = if c.geom[0] == parcel { c.geom[1] } else { c.geom[0] };
                other != floor && !tips.contains(&other)
            })
            .count()
    }

    /// Resets the data to the start keyframe and recomputes everything derived.
    fn restart(&mut self) {
        self.data.model_opt_mut().timestep = self.timestep;
        self.data.reset_keyframe(0).expect("generated scene has a start keyframe");
        self.torques = TorqueLatch::default();
        self.diverged = None;
        self.forward();
    }

    fn non_finite_state(&self) -> Option<String> {
        let bad = |name: &str, v: &[f64]| v.iter().position(|x| !x.is_finite()).map(|i| format!("{name}[{i}] = {}", v[i]));
        bad("qpos", self.data.qpos()).or_else(|| bad("qvel", self.data.qvel()))
    }

    fn diverged_warning(&self) -> Option<String> {
        let w = self.data.warning();
        [MjtWarning::mjWARN_BADQPOS, MjtWarning::mjWARN_BADQVEL, MjtWarning::mjWARN_BADQACC]
            .into_iter()
            .find(|&k| w[k as usize].number > 0)
            .map(|k| format!("MuJoCo reported {k:?} at dof {} and reset its data", w[k as usize].lastinfo))
    }
}

/// Rotation matrix (row-major) of a unit quaternion `[w, x, y, z]`.
fn quat_to_matrix([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

fn scene_xml_for(spec: &SceneSpec) -> Result<String, PlantError> {
    mjcf::scene_mjcf(spec).map_err(PlantError::from)
}

impl Plant for MujocoPlant {
    fn reset(&mut self, scene: &SceneSpec) -> Result<(), PlantError> {
        // The MJCF is a function of the spec: the same spec needs neither a new MJCF nor a compile.
        if !(self.xml_of_spec && *scene == self.spec) {
            let xml = scene_xml_for(scene)?;
            if xml != self.xml {
                let (data, idx) = compile(&xml)?;
                self.data = data;
                self.idx = idx;
                self.timestep = self.data.model_opt().timestep;
                self.scene_hash = hash_xml(&xml);
                self.xml = xml;
            }
            self.xml_of_spec = true;
        }
        self.spec = scene.clone();
        self.restart();
        Ok(())
    }

    fn set_arm_state(&mut self, arm: usize, q: &[f64; N_JOINTS], qd: &[f64; N_JOINTS]) {
        assert!(arm < N_ARMS, "arm index {arm} out of range");
        let a = &self.idx.arms[arm];
        let (qpos_adr, dof_adr) = (a.qpos, a.dof);
        let qpos = self.data.qpos_mut();
        for (adr, v) in qpos_adr.iter().zip(q) {
            qpos[*adr] = *v;
        }
        let qvel = self.data.qvel_mut();
        for (adr, v) in dof_adr.iter().zip(qd) {
            qvel[*adr] = *v;
        }
        // Non-finite states are left for `step` to reject; don't run the pipeline on them.
        if self.non_finite_state().is_none() {
            self.forward();
        }
    }

    fn apply(&mut self, act: &Actuation) {
        let arms = &self.idx.arms;
        self.torques.command(act, |arm, j| (arms[arm].ctrlrange[j][0], arms[arm].ctrlrange[j][1]));
        if self.torques.check().is_err() {
            return; // keep the previous torques; `step` refuses until a finite apply
        }
        let tau = *self.torques.applied();
        self.write_joint_torques(&tau);
    }

    fn step(&mut self, h: f64) -> Result<(), PlantError> {
        self.torques.check()?;
        let time = self.data.time();
        // (A warning of the last step's closing mj_step1, which checks qpos and qvel, too.)
        if let Some(what) = self.diverged.clone().or_else(|| self.non_finite_state()).or_else(|| self.diverged_warning()) {
            return Err(PlantError::NonFiniteState { time, what });
        }
        // On entry mj_step1 has run for the current state (every mutating call ends in it or in
        // mj_forward, and `apply` only writes `qfrc_applied`), so the first substep is mj_step2 alone; the
        // rest are step1 + step2 = mj_step. The step ends in mj_step1 for the new state, whose
        // mj_step2 is the next step's first substep: no mj_forward, whose constraint solve
        // would only be repeated by that mj_step2.
        let n = self.set_substeps(h)?;
        for i in 0..n {
            if i > 0 {
                self.data.step1();
            }
            self.data.step2();
        }
        // The last solve's contact forces, before mj_step1 remakes the constraints.
        self.tip_force = [0, 1].map(|arm| self.fingertip_force(arm));
        if let Some(what) = self.diverged_warning().or_else(|| self.non_finite_state()) {
            self.diverged = Some(what.clone());
            return Err(PlantError::NonFiniteState { time: self.data.time(), what });
        }
        self.data.step1();
        Ok(())
    }

    fn sense(&self) -> Sensors {
        let (qpos, qvel) = (self.data.qpos(), self.data.qvel());
        let idx = &self.idx;
        let (pq, pd) = (idx.parcel_qpos, idx.parcel_dof);
        // Free joint: qvel = [v of the body origin, world; ω, body coordinates].
        let r = self.data.xmat()[idx.parcel_body];
        let w_local = [qvel[pd + 3], qvel[pd + 4], qvel[pd + 5]];
        let w: [f64; 3] = std::array::from_fn(|i| (0..3).map(|k| r[3 * i + k] * w_local[k]).sum());
        Sensors {
            time: self.data.time(),
            q: std::array::from_fn(|a| idx.arms[a].qpos.map(|i| qpos[i])),
            qd: std::array::from_fn(|a| idx.arms[a].dof.map(|i| qvel[i])),
            fingertip_normal_force: self.tip_force,
            parcel_position: [qpos[pq], qpos[pq + 1], qpos[pq + 2]],
            parcel_quat: [qpos[pq + 3], qpos[pq + 4], qpos[pq + 5], qpos[pq + 6]],
            parcel_twist: [w[0], w[1], w[2], qvel[pd], qvel[pd + 1], qvel[pd + 2]],
            tau_applied: *self.torques.applied(),
            tau_clipped: *self.torques.clipped(),
            parcel_link_contacts: self.parcel_link_contacts(),
        }
    }
}
