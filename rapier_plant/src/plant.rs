//! [`RapierPlant`]: the [`Plant`] on rapier.

use plant_api::robot::TorqueLatch;
use plant_api::{Actuation, N_ARMS, N_JOINTS, Plant, PlantError, SceneSpec, Sensors, substeps};
use rapier3d_f64::prelude::*;

use crate::scene::{self, World};

/// Solver settings of the rapier plant (everything not in the [`SceneSpec`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverSettings {
    /// rapier's `num_solver_iterations`: TGS-soft substeps per physics timestep (each with its
    /// own velocity and position update).
    pub solver_iterations: usize,
    /// rapier's contact softness: natural frequency (Hz) of the contact spring.
    pub contact_natural_frequency: f64,
    /// rapier's contact softness: damping ratio of the contact spring.
    pub contact_damping_ratio: f64,
    /// Emulate torsional (spin) friction at the fingertip–parcel contacts, which rapier's point
    /// contacts lack: a velocity motor about the contact normal between parcel and fingertip
    /// link, target 0, its torque capped at `SceneSpec::torsional_friction` × the normal force
    /// (MuJoCo's condim-6 spin friction law), solved implicitly with the contacts. `false`
    /// gives rapier's bare point contacts.
    pub torsional_friction: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        let soft = SpringCoefficients::<f64>::contact_defaults();
        Self {
            solver_iterations: 4,
            contact_natural_frequency: soft.natural_frequency,
            contact_damping_ratio: soft.damping_ratio,
            torsional_friction: true,
        }
    }
}

/// Two iiwa 14 arms and a parcel in rapier, torque-controlled.
///
/// Joint torques are applied as equal and opposite torques on the joint's child and parent
/// link about the joint axis (rapier has no joint-space force input for multibodies), set
/// again before every physics substep.
pub struct RapierPlant {
    spec: SceneSpec,
    settings: SolverSettings,
    world: World,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    time: f64,
    torques: TorqueLatch,
    diverged: Option<String>,
    /// (multibody index, assembly id of each joint) per arm.
    dofs: [(MultibodyIndex, [usize; N_JOINTS]); N_ARMS],
    /// Per arm, the spin-friction joint between the parcel and the fingertip link.
    spin: [ImpulseJointHandle; N_ARMS],
}

impl std::fmt::Debug for RapierPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant").field("spec", &self.spec).field("settings", &self.settings).field("time", &self.time).finish_non_exhaustive()
    }
}

impl RapierPlant {
    /// Builds the scene `spec` with the default [`SolverSettings`] and resets it.
    ///
    /// # Errors
    /// [`PlantError::Scene`] if `spec` does not validate, [`PlantError::Backend`] if the URDF
    /// cannot be translated.
    pub fn new(spec: &SceneSpec) -> Result<Self, PlantError> {
        Self::with_settings(spec, SolverSettings::default())
    }

    /// Builds the scene `spec` with `settings`.
    ///
    /// # Errors
    /// As [`new`](Self::new); [`PlantError::Backend`] if `settings.solver_iterations` is 0 or a
    /// softness parameter is not positive and finite.
    pub fn with_settings(spec: &SceneSpec, settings: SolverSettings) -> Result<Self, PlantError> {
        if settings.solver_iterations == 0
            || !(settings.contact_natural_frequency.is_finite() && settings.contact_natural_frequency > 0.0)
            || !(settings.contact_damping_ratio.is_finite() && settings.contact_damping_ratio > 0.0)
        {
            return Err(PlantError::Backend(format!("invalid rapier solver settings {settings:?}")));
        }
        let mut world = scene::build(spec).map_err(PlantError::from)?;
        let spin = std::array::from_fn(|a| {
            let tip_body = world.colliders[world.arms[a].fingertip].parent().expect("attached");
            // All axes free, one motor about x (set to the contact normal each substep); contacts
            // between the two bodies stay on.
            let joint = GenericJointBuilder::new(JointAxesMask::empty())
                .contacts_enabled(true)
                .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                .motor_velocity(JointAxis::AngX, 0.0, SPIN_DAMPING)
                .motor_max_force(JointAxis::AngX, 0.0)
                .build();
            world.impulse_joints.insert(world.parcel, tip_body, joint, true)
        });
        let mut plant = Self {
            spin,
            spec: spec.clone(),
            settings,
            dofs: dofs_of(&world)?,
            world,
            params: IntegrationParameters::default(),
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            time: 0.0,
            torques: TorqueLatch::default(),
            diverged: None,
        };
        plant.params.dt = spec.timestep;
        plant.params.num_solver_iterations = settings.solver_iterations;
        // rapier's contact recycling keeps a pair's manifold (its body-local anchors and normal)
        // while the bodies move less than the recycle distance. A fingertip sliding past the
        // parcel's top edge in the pregrasp then closes the frozen gap and meets a phantom contact
        // (~370 N for one substep at a true gap of 4 mm). Recompute the contacts every step.
        plant.params.contact_recycling = false;
        plant.params.contact_softness = SpringCoefficients::new(settings.contact_natural_frequency, settings.contact_damping_ratio);
        for arm in 0..N_ARMS {
            plant.set_arm_state(arm, &spec.arm_start_q[arm], &[0.0; N_JOINTS]);
        }
        plant.refresh_contacts();
        Ok(plant)
    }

    /// The scene the plant was last reset to.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// The solver settings.
    pub fn settings(&self) -> SolverSettings {
        self.settings
    }

    /// The rapier bodies (read-only).
    pub fn bodies(&self) -> &RigidBodySet {
        &self.world.bodies
    }

    /// World position of arm `arm`'s fingertip ball centre, m.
    ///
    /// # Panics
    /// If `arm > 1`.
    pub fn fingertip_position(&self, arm: usize) -> [f64; 3] {
        let c = &self.world.colliders[self.world.arms[arm].fingertip];
        let body = c.parent().expect("the fingertip is attached to a link");
        let local = c.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY);
        (self.world.bodies[body].position() * local).translation.to_array()
    }

    /// Puts the parcel at `position` (box centre) with orientation `quat` (`[w, x, y, z]`,
    /// normalised here) and velocity `twist` = `[ω; v]` (world, v of the box centre).
    pub fn set_parcel_state(&mut self, position: [f64; 3], quat: [f64; 4], twist: [f64; 6]) {
        let [w, x, y, z] = quat;
        let rot = Rotation::from_xyzw(x, y, z, w).normalize();
        let p = Vector::from_array(position);
        let rb = &mut self.world.bodies[self.world.parcel];
        rb.set_position(Pose::from_parts(p, rot), true);
        let omega = Vector::new(twist[0], twist[1], twist[2]);
        // rapier's linvel is that of the CoM: v_com = v_centre + ω × (c − p).
        let com = p + rot * rb.local_center_of_mass();
        rb.set_linvel(Vector::new(twist[3], twist[4], twist[5]) + omega.cross(com - p), true);
        rb.set_angvel(omega, true);
        self.refresh_contacts();
    }

    fn multibody(&self, arm: usize) -> &Multibody {
        self.world.multibody_joints.get_multibody(self.dofs[arm].0).expect("arm multibody exists")
    }

    /// Contact detection without advancing time, so `sense` agrees with a moved state.
    fn refresh_contacts(&mut self) {
        let mut p = self.params;
        p.dt = 0.0;
        self.run_pipeline(&p);
    }

    /// One call of rapier's physics pipeline with `params` (its `dt` is the step taken).
    fn run_pipeline(&mut self, params: &IntegrationParameters) {
        self.pipeline.step(
            Vector::from_array(self.spec.gravity),
            params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.world.bodies,
            &mut self.world.colliders,
            &mut self.world.impulse_joints,
            &mut self.world.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// Sets the link torques for the applied joint torques: τ_j about the joint axis (world
    /// coordinates) on the child link and −τ_j on the parent. A pure couple does no work on any
    /// joint but j (the angular Jacobian columns of the joints above j are equal for parent and
    /// child), so through the link Jacobians the pair is exactly τ_j on joint j.
    fn set_link_torques(&mut self) {
        let bodies = &mut self.world.bodies;
        for arm in &self.world.arms {
            bodies[arm.base].reset_torques(false);
            for j in &arm.joints {
                bodies[j.child].reset_torques(false);
            }
        }
        for (a, arm) in self.world.arms.iter().enumerate() {
            for (k, j) in arm.joints.iter().enumerate() {
                let axis = bodies[j.child].rotation() * j.axis_local;
                let t = self.torques.applied()[a][k] * axis;
                bodies[j.child].add_torque(t, true);
                bodies[j.parent].add_torque(-t, true);
            }
        }
    }

    /// Points each spin-friction joint's motor axis along its fingertip contact's normal and
    /// caps its torque at `torsional_friction` × the normal force of the last substep (0 without
    /// contact, or with the emulation off).
    fn update_spin_friction(&mut self) {
        for a in 0..N_ARMS {
            let (tip, parcel) = (self.world.arms[a].fingertip, self.world.parcel_collider);
            let normal = self
                .narrow_phase
                .contact_pair(tip, parcel)
                .filter(|_| self.settings.torsional_friction)
                .and_then(|pair| pair.solver_manifolds().iter().find(|m| !m.data.solver_contacts.is_empty()).map(|m| m.data.normal));
            let max_torque = match normal {
                Some(_) => self.spec.torsional_friction * self.fingertip_force(a),
                None => 0.0,
            };
            let n = normal.unwrap_or(Vector::X);
            let body1 = *self.world.bodies[self.world.parcel].position();
            let tip_body = self.world.colliders[tip].parent().expect("attached");
            let body2 = *self.world.bodies[tip_body].position();
            let world_frame = Rotation::from_rotation_arc(Vector::X, n.normalize());
            if let Some(j) = self.world.impulse_joints.get_mut(self.spin[a], false) {
                j.data.set_local_frame1(Pose::from_rotation(body1.rotation.inverse() * world_frame));
                j.data.set_local_frame2(Pose::from_rotation(body2.rotation.inverse() * world_frame));
                j.data.set_motor_max_force(JointAxis::AngX, max_torque);
            }
        }
    }

    fn non_finite_state(&self) -> Option<String> {
        for arm in 0..N_ARMS {
            let mb = self.multibody(arm);
            if let Some(i) = mb.generalized_velocity().iter().position(|v| !v.is_finite()) {
                return Some(format!("arm {} qvel[{i}] not finite", arm + 1));
            }
            for (k, l) in mb.links().enumerate() {
                if !l.joint().coords().iter().all(|c| c.is_finite()) {
                    return Some(format!("arm {} link {k} coordinates not finite", arm + 1));
                }
            }
        }
        let rb = &self.world.bodies[self.world.parcel];
        if !(rb.position().is_finite() && rb.linvel().is_finite() && rb.angvel().is_finite()) {
            return Some("parcel state not finite".into());
        }
        None
    }

    /// Normal force between `arm`'s fingertip and the parcel: the normal impulses of the last
    /// substep divided by its length.
    fn fingertip_force(&self, arm: usize) -> f64 {
        match self.narrow_phase.contact_pair(self.world.arms[arm].fingertip, self.world.parcel_collider) {
            Some(pair) if self.params.dt > 0.0 => pair.total_impulse_magnitude() / self.params.dt,
            _ => 0.0,
        }
    }

    /// Contact points carrying an impulse (or penetrating) between the parcel and a link.
    fn parcel_link_contacts(&self) -> usize {
        let parcel = self.world.parcel_collider;
        self.world
            .arms
            .iter()
            .flat_map(|a| a.links.iter())
            .filter_map(|&l| self.narrow_phase.contact_pair(l, parcel))
            .flat_map(|p| p.manifolds().iter())
            .flat_map(|m| m.points.iter())
            .filter(|pt| pt.dist <= 0.0 || pt.data.impulse > 0.0)
            .count()
    }
}

fn dofs_of(w: &World) -> Result<[(MultibodyIndex, [usize; N_JOINTS]); N_ARMS], PlantError> {
    let mut out = Vec::with_capacity(N_ARMS);
    for arm in &w.arms {
        let missing = || PlantError::Backend("an arm joint is not in a multibody".into());
        let first = w.multibody_joints.rigid_body_link(arm.joints[0].child).ok_or_else(missing)?;
        let mb = w.multibody_joints.get_multibody(first.multibody).ok_or_else(missing)?;
        let mut ids = [0; N_JOINTS];
        for (k, j) in arm.joints.iter().enumerate() {
            let l = w.multibody_joints.rigid_body_link(j.child).ok_or_else(missing)?;
            ids[k] = mb.link(l.id).ok_or_else(missing)?.assembly_id();
        }
        out.push((first.multibody, ids));
    }
    Ok(out.try_into().expect("two arms"))
}

/// Damping of the spin-friction motor, N·m·s/rad: large, so that below the torque cap the
/// relative spin is held near zero (the motor is solved implicitly, so this is stable).
const SPIN_DAMPING: f64 = 1e4;

/// The revolute coordinate of a multibody joint (rapier's free angular axis x).
const ANG_X: usize = 3;

impl Plant for RapierPlant {
    fn reset(&mut self, scene: &SceneSpec) -> Result<(), PlantError> {
        *self = Self::with_settings(scene, self.settings)?;
        Ok(())
    }

    fn set_arm_state(&mut self, arm: usize, q: &[f64; N_JOINTS], qd: &[f64; N_JOINTS]) {
        assert!(arm < N_ARMS, "arm index {arm} out of range");
        let (index, ids) = self.dofs[arm];
        let links: Vec<usize> = self.world.arms[arm]
            .joints
            .iter()
            .map(|j| self.world.multibody_joints.rigid_body_link(j.child).expect("built").id)
            .collect();
        let mb = self.world.multibody_joints.get_multibody_mut(index).expect("arm multibody exists");
        let mut disp = vec![0.0; mb.ndofs()];
        for (k, &l) in links.iter().enumerate() {
            let now = mb.link(l).expect("built").joint().coords()[ANG_X];
            disp[ids[k]] = q[k] - now;
        }
        mb.apply_displacements(&disp);
        let mut v = mb.generalized_velocity_mut();
        for k in 0..N_JOINTS {
            v[ids[k]] = qd[k];
        }
        if disp.iter().all(|d| d.is_finite()) && qd.iter().all(|v| v.is_finite()) {
            mb.forward_kinematics(&self.world.bodies, false);
            mb.update_rigid_bodies(&mut self.world.bodies, true);
            // Move the links' colliders with them (the pipeline does so only when it steps).
            for j in &self.world.arms[arm].joints {
                let pose = *self.world.bodies[j.child].position();
                for &c in self.world.bodies[j.child].colliders() {
                    let col = &mut self.world.colliders[c];
                    let local = col.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY);
                    col.set_position(pose * local);
                }
            }
            self.refresh_contacts();
        }
    }

    fn apply(&mut self, act: &Actuation) {
        let arms = &self.world.arms;
        // A non-finite command keeps the previous torques; `step` refuses until a finite one.
        self.torques.command(act, |arm, j| (-arms[arm].joints[j].effort, arms[arm].joints[j].effort));
    }

    fn step(&mut self, h: f64) -> Result<(), PlantError> {
        let n = substeps(h, self.spec.timestep)?;
        self.torques.check()?;
        if let Some(what) = self.diverged.clone().or_else(|| self.non_finite_state()) {
            return Err(PlantError::NonFiniteState { time: self.time, what });
        }
        let start = self.time;
        for i in 0..n {
            self.set_link_torques();
            self.update_spin_friction();
            let params = self.params;
            self.run_pipeline(&params);
            // Time as MuJoCo counts it: start + i·timestep, no accumulated rounding.
            self.time = start + (i + 1) as f64 * self.spec.timestep;
        }
        if let Some(what) = self.non_finite_state() {
            self.diverged = Some(what.clone());
            return Err(PlantError::NonFiniteState { time: self.time, what });
        }
        Ok(())
    }

    fn sense(&self) -> Sensors {
        let q = std::array::from_fn(|a| {
            let mb = self.multibody(a);
            std::array::from_fn(|k| {
                let l = self.world.multibody_joints.rigid_body_link(self.world.arms[a].joints[k].child).expect("built").id;
                mb.link(l).expect("built").joint().coords()[ANG_X]
            })
        });
        let qd = std::array::from_fn(|a| {
            let v = self.multibody(a).generalized_velocity();
            self.dofs[a].1.map(|i| v[i])
        });
        let rb = &self.world.bodies[self.world.parcel];
        let p = rb.translation();
        let r = rb.rotation();
        let w = rb.angvel();
        let v = rb.velocity_at_point(p);
        Sensors {
            time: self.time,
            q,
            qd,
            fingertip_normal_force: std::array::from_fn(|a| self.fingertip_force(a)),
            parcel_position: p.to_array(),
            parcel_quat: [r.w, r.x, r.y, r.z],
            parcel_twist: [w.x, w.y, w.z, v.x, v.y, v.z],
            tau_applied: *self.torques.applied(),
            tau_clipped: *self.torques.clipped(),
            parcel_link_contacts: self.parcel_link_contacts(),
        }
    }
}
