//! The packaged FMU driven by the `fmi` crate (rust-fmi), the way a Rust master other than ours
//! would: every bad input of the FMU issue returns the stated status and logs a message naming
//! the problem; the FMU state replays bitwise, also from the middle of a carry; a varying
//! communication step gives what the native controller gives with the same steps; and a seeded
//! random sequence of calls, legal and illegal, gets from every call the status that a model of
//! the FMI 2.0 Co-Simulation state machine expects.
//!
//! Needs the built FMU (`PARCEL_LIFT_FMU`, which `cargo xtask test` sets, else
//! `$CARGO_TARGET_DIR/fmu/` or `target/fmu/`); without it the tests fail.

mod support;

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock, PoisonError};

use controller_fmu::ports::variable_named;
use fmi::fmi2::Fmi2Error;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::traits::{FmiInstance, FmiStatus};
use rand::{Rng, SeedableRng};

const H: f64 = 1.0 / 240.0;

/// Captures every `log` record by target: `fmi` logs the FMU's messages with the instance name
/// as the target.
struct Capture(Mutex<HashMap<String, Vec<String>>>);

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }
    fn log(&self, r: &log::Record) {
        let mut m = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        m.entry(r.target().to_string()).or_default().push(r.args().to_string());
    }
    fn flush(&self) {}
}

fn capture() -> &'static Capture {
    static C: OnceLock<&'static Capture> = OnceLock::new();
    C.get_or_init(|| {
        let c: &'static Capture = Box::leak(Box::new(Capture(Mutex::default())));
        log::set_logger(c).expect("the only logger of this test binary");
        log::set_max_level(log::LevelFilter::Trace);
        c
    })
}

/// Everything instance `name` logged so far, one message a line, and forget it.
fn logged(name: &str) -> String {
    capture().0.lock().unwrap_or_else(PoisonError::into_inner).remove(name).unwrap_or_default().join("\n")
}

fn vr(name: &str) -> u32 {
    variable_named(name).unwrap_or_else(|| panic!("no variable {name}")).vr
}

/// The import and a fresh Co-Simulation instance called `name` (not yet initialized).
fn instantiate(name: &str) -> (Fmi2Import, InstanceCS) {
    capture();
    let path = support::built_fmu();
    let import: Fmi2Import = fmi::import::from_path(&path).expect("the FMU unpacks");
    let instance = import.instantiate_cs(name, false, false).expect("fmi2Instantiate");
    (import, instance)
}

/// … and through initialization with the default parameters.
fn initialized(name: &str) -> (Fmi2Import, InstanceCS) {
    let (import, mut i) = instantiate(name);
    FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter initialization");
    Common::exit_initialization_mode(&mut i).expect("exit initialization");
    (import, i)
}

fn assert_error<T: std::fmt::Debug>(r: Result<T, Fmi2Error>, name: &str, needles: &[&str]) {
    assert!(matches!(r, Err(Fmi2Error::Error)), "{name}: expected fmi2Error, got {r:?}");
    let log = logged(name);
    for n in needles {
        assert!(log.contains(n), "{name}: the log should mention {n:?}; it says:\n{log}");
    }
}

#[test]
fn a_step_before_initialization_is_refused_with_a_message() {
    let (_fmu, mut i) = instantiate("step-before-init");
    assert_error(i.do_step(0.0, H, true), "step-before-init", &["fmi2DoStep: not allowed in state instantiated"]);
    // Refused, not failed: the instance is still instantiated and initializes.
    FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("still in state instantiated");
    Common::exit_initialization_mode(&mut i).expect("exit initialization");
    i.do_step(0.0, H, true).expect("a step after initialization");
}

#[test]
fn a_nan_input_is_refused_at_do_step_and_the_torques_stay_finite() {
    let (_fmu, mut i) = initialized("nan-input");
    i.do_step(0.0, H, true).expect("one good step");
    Common::set_real(&mut i, &[vr("arm2.qd[4]")], &[f64::NAN]).expect("an input may be set to anything");
    assert_error(i.do_step(H, H, true), "nan-input", &["arm2.qd[4]", "not finite"]);
    let mut tau = [0.0; 7];
    let vrs: Vec<u32> = (1..=7).map(|k| vr(&format!("arm1.tau[{k}]"))).collect();
    Common::get_real(&mut i, &vrs, &mut tau).expect("outputs can be read in the error state");
    assert!(tau.iter().all(|x| x.is_finite()), "{tau:?}");
}

#[test]
fn a_wrong_communication_point_or_step_size_is_refused() {
    for (name, t, h, needle) in [
        ("wrong-time", 0.5, H, "currentCommunicationPoint"),
        ("zero-step", 0.0, 0.0, "communicationStepSize"),
        ("negative-step", 0.0, -H, "communicationStepSize"),
        ("nan-step", 0.0, f64::NAN, "communicationStepSize"),
    ] {
        let (_fmu, i) = initialized(name);
        assert_error(i.do_step(t, h, true), name, &[needle]);
    }
}

#[test]
fn bad_parameters_are_refused_at_exit_initialization_naming_the_variable() {
    for (name, var, x, needle) in [
        ("negative-mu", "force_closure.mu", -0.5, "force_closure.mu"),
        ("nan-gain", "hybrid.kp[2]", f64::NAN, "hybrid.kp[2]"),
        ("zero-duration", "trajectory.duration", 0.0, "trajectory.duration"),
        ("unreachable-place", "trajectory.place[2]", 3.0, "trajectory.place"),
    ] {
        let (_fmu, mut i) = instantiate(name);
        FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter initialization");
        Common::set_real(&mut i, &[vr(var)], &[x]).expect("set in initialization mode");
        assert_error(Common::exit_initialization_mode(&mut i), name, &[needle]);
    }
}

#[test]
fn setting_an_output_or_a_fixed_parameter_after_initialization_is_refused() {
    let (_fmu, mut i) = initialized("set-output");
    assert_error(Common::set_real(&mut i, &[vr("arm1.tau[1]")], &[1.0]), "set-output", &["arm1.tau[1]"]);
    let (_fmu, mut i) = initialized("set-fixed");
    assert_error(Common::set_real(&mut i, &[vr("force_closure.mu")], &[0.5]), "set-fixed", &["force_closure.mu"]);
}

/// Steps `n` times from the FMU's time `t0` with the same constant inputs; returns the time and
/// the last torques.
fn run(i: &mut InstanceCS, t0: f64, n: usize) -> (f64, Vec<f64>) {
    let vrs: Vec<u32> = ["arm1", "arm2"].iter().flat_map(|a| (1..=7).map(move |k| vr(&format!("{a}.tau[{k}]")))).collect();
    let mut t = t0;
    for _ in 0..n {
        i.do_step(t, H, true).expect("doStep");
        t += H;
    }
    let mut tau = vec![0.0; vrs.len()];
    Common::get_real(i, &vrs, &mut tau).expect("getReal");
    (t, tau)
}

#[test]
fn fmu_state_get_set_and_serialize_replay_bitwise() {
    let (_fmu, mut i) = initialized("fmu-state");
    let (t1, _) = run(&mut i, 0.0, 240);
    let state = i.get_fmu_state().expect("fmi2GetFMUstate");
    let bytes = i.serialize_fmu_state(&state).expect("fmi2SerializeFMUstate");
    let (_, first) = run(&mut i, t1, 240);
    assert!(i.set_fmu_state(&state).ok().is_ok(), "fmi2SetFMUstate");
    let (_, again) = run(&mut i, t1, 240);
    let restored = i.deserialize_fmu_state(&bytes).expect("fmi2DeSerializeFMUstate");
    assert!(i.set_fmu_state(&restored).ok().is_ok());
    let (_, third) = run(&mut i, t1, 240);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&first), bits(&again));
    assert_eq!(bits(&first), bits(&third));
    assert!(first.iter().any(|x| *x != 0.0), "the arms are being driven: {first:?}");
}

#[path = "../controller_fmu/tests/support/carry_inputs.rs"]
mod carry_inputs;

/// The FMU's ports that the synthetic carry of [`carry_inputs`] sets and reads.
struct CarryPorts {
    inputs: Vec<u32>,
    desired: Vec<u32>,
    phase: u32,
    outputs: Vec<u32>,
    pregrasp: [[f64; 7]; 2],
    pick: [f64; 3],
}

impl CarryPorts {
    fn new() -> Self {
        let mut inputs = Vec::new();
        for what in ["q", "qd"] {
            for arm in ["arm1", "arm2"] {
                inputs.extend((1..=7).map(|k| vr(&format!("{arm}.{what}[{k}]"))));
            }
        }
        inputs.extend(["arm1.normal_force", "arm2.normal_force"].map(vr));
        inputs.extend((1..=3).map(|k| vr(&format!("parcel.position[{k}]"))));
        inputs.extend((1..=4).map(|k| vr(&format!("parcel.quat[{k}]"))));
        let outputs = controller_fmu::ports::variables()
            .iter()
            .filter(|v| v.causality() == controller_fmu::ports::Causality::Output)
            .filter(|v| matches!(v.port.access, controller_fmu::ports::Access::Real { .. }))
            .map(|v| v.vr)
            .collect();
        let params = carry_inputs::params();
        let c = controller_fmu::control::Controller::new(params).expect("valid parameters");
        Self {
            inputs,
            desired: (1..=3).map(|k| vr(&format!("parcel.position_desired[{k}]"))).collect(),
            phase: vr("phase"),
            outputs,
            pregrasp: [c.pregrasp_configuration(0), c.pregrasp_configuration(1)],
            pick: params.trajectory.pick,
        }
    }

    /// The synthetic inputs for time `t` as the FMU's input values, from its last outputs.
    fn input_values(&self, i: &mut InstanceCS, t: f64) -> Vec<f64> {
        let mut desired = [0.0; 3];
        Common::get_real(i, &self.desired, &mut desired).expect("getReal");
        let mut code = [0];
        Common::get_integer(i, &[self.phase], &mut code).expect("getInteger");
        let phase = controller_fmu::control::Phase::ALL[code[0] as usize];
        let u = carry_inputs::inputs(&self.pregrasp, self.pick, t, phase, desired, true);
        let mut v: Vec<f64> = u.q.iter().chain(&u.qd).flatten().copied().collect();
        v.extend(u.normal_force);
        v.extend(u.parcel_position);
        v.extend(u.parcel_quat);
        v
    }

    /// Steps `steps` communication steps from the FMU's time `t`, each of length `h(k)` for
    /// the global step index `k` (from `k0`); returns the time and every step's real outputs as bits.
    fn drive(&self, i: &mut InstanceCS, mut t: f64, k0: usize, steps: usize, h: impl Fn(usize) -> f64) -> (f64, Vec<Vec<u64>>) {
        let mut rows = Vec::with_capacity(steps);
        let mut out = vec![0.0; self.outputs.len()];
        for k in k0..k0 + steps {
            let v = self.input_values(i, t);
            Common::set_real(i, &self.inputs, &v).expect("setReal");
            i.do_step(t, h(k), true).unwrap_or_else(|e| panic!("doStep at t = {t}: {e:?}"));
            t += h(k);
            Common::get_real(i, &self.outputs, &mut out).expect("getReal");
            rows.push(out.iter().map(|x| x.to_bits()).collect());
        }
        (t, rows)
    }
}

/// An instance initialized with [`carry_inputs::params`].
fn initialized_for_the_carry(name: &str) -> (Fmi2Import, InstanceCS) {
    let (import, mut i) = instantiate(name);
    FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter initialization");
    let p = carry_inputs::params();
    Common::set_real(&mut i, &[vr("failure.max_slip"), vr("failure.drop_distance"), vr("schedule.regrasp_turn")], &[p.failure.max_slip, p.failure.drop_distance, p.schedule.regrasp_turn])
        .expect("set parameters");
    Common::exit_initialization_mode(&mut i).expect("exit initialization");
    (import, i)
}

#[test]
fn fmu_state_replays_bitwise_from_the_middle_of_a_turning_sliding_carry() {
    // At 5.4 s the carry is 1 s old: the spin loop holds a turned parcel, the slip loop has
    // raised the squeeze and the estimate is under way; 1 s more runs into the release.
    let ports = CarryPorts::new();
    let (_fmu, mut i) = initialized_for_the_carry("mid-carry-state");
    let k_mid = (5.4 / H) as usize;
    let (t_mid, _) = ports.drive(&mut i, 0.0, 0, k_mid, |_| H);
    let mut code = [0];
    Common::get_integer(&mut i, &[ports.phase], &mut code).expect("phase");
    assert_eq!(code[0], controller_fmu::control::Phase::Carry.code() as i32, "mid-carry at {t_mid} s");
    let m_hat = {
        let mut m = [0.0];
        Common::get_real(&mut i, &[vr("mass_estimate")], &mut m).expect("m̂");
        m[0]
    };
    assert!(m_hat.abs() > 0.1, "the estimator is under way: m̂ = {m_hat}");
    let state = i.get_fmu_state().expect("fmi2GetFMUstate");
    let bytes = i.serialize_fmu_state(&state).expect("fmi2SerializeFMUstate");
    let (_, first) = ports.drive(&mut i, t_mid, k_mid, 240, |_| H);
    assert!(i.set_fmu_state(&state).ok().is_ok(), "fmi2SetFMUstate");
    let (_, again) = ports.drive(&mut i, t_mid, k_mid, 240, |_| H);
    assert!(first == again, "fmi2SetFMUstate: the continuation differs");
    // Into a fresh instance, through the serialized bytes.
    let (_fmu2, mut j) = initialized_for_the_carry("mid-carry-state-2");
    let restored = j.deserialize_fmu_state(&bytes).expect("fmi2DeSerializeFMUstate");
    assert!(j.set_fmu_state(&restored).ok().is_ok());
    let (_, third) = ports.drive(&mut j, t_mid, k_mid, 240, |_| H);
    assert!(first == third, "fmi2DeSerializeFMUstate into a new instance: the continuation differs");
}

#[test]
fn a_varying_communication_step_gives_what_the_native_controller_gives() {
    // Steps of 0.5, 0.75, 1, 1.25 and 1.5 × 1/240 s in turn, through the whole episode.
    use controller_fmu::control::{Controller, Outputs};
    let h = |k: usize| H * (0.5 + 0.25 * (k % 5) as f64);
    let ports = CarryPorts::new();
    let (_fmu, mut i) = initialized_for_the_carry("variable-step");
    let steps = 2200; // 9 s
    let (_, through_fmu) = ports.drive(&mut i, 0.0, 0, steps, h);

    let params = carry_inputs::params();
    let mut c = Controller::new(params).expect("valid parameters");
    let mut out = Outputs::default();
    let (mut t, mut phases) = (0.0, Vec::new());
    let tau = |o: &Outputs| -> Vec<u64> { o.tau.iter().flatten().map(|x| x.to_bits()).collect() };
    let tau_vrs: Vec<usize> = ["arm1", "arm2"]
        .iter()
        .flat_map(|a| (1..=7).map(move |k| format!("{a}.tau[{k}]")))
        .map(|n| ports.outputs.iter().position(|&v| v == vr(&n)).expect("an output"))
        .collect();
    for (k, row) in through_fmu.iter().enumerate() {
        let u = carry_inputs::inputs(&ports.pregrasp, ports.pick, t, out.phase, out.parcel_desired, true);
        c.step(&controller_fmu::control::Inputs { time: t, ..u }, h(k), &mut out);
        t += h(k);
        let fmu_tau: Vec<u64> = tau_vrs.iter().map(|&j| row[j]).collect();
        assert_eq!(fmu_tau, tau(&out), "step {k} (t = {t} s, {:?})", out.phase);
        if phases.last() != Some(&out.phase) {
            phases.push(out.phase);
        }
    }
    assert_eq!(out.phase, controller_fmu::control::Phase::Done, "{phases:?}");
}

/// The FMI 2.0 Co-Simulation states this FMU has (its steps are synchronous: no
/// stepInProgress, stepFailed or stepCanceled).
#[derive(Clone, Copy, Debug, PartialEq)]
enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    Error,
}

/// What the standard (FMI 2.0.4, §4.2.4, the table of functions callable per state) and the
/// FMU's documented checks make of each call: the state, the time, which inputs are not finite
/// and which parameters are out of range.
#[derive(Clone, Debug)]
struct Model {
    state: State,
    time: f64,
    nonfinite_inputs: std::collections::BTreeSet<u32>,
    bad_parameters: std::collections::BTreeSet<u32>,
    /// Of those, the ones set to a non-finite value: the FMU refuses to serialize a state
    /// that holds one (its serialized form stores parameters as JSON numbers).
    nonfinite_parameters: std::collections::BTreeSet<u32>,
}

impl Model {
    fn new() -> Self {
        Self {
            state: State::Instantiated,
            time: 0.0,
            nonfinite_inputs: Default::default(),
            bad_parameters: Default::default(),
            nonfinite_parameters: Default::default(),
        }
    }

    /// `fmi2Set*` on an input or a parameter: allowed in instantiated, initializationMode and
    /// (inputs, and tunable parameters, which this FMU has none of) stepComplete.
    fn settable(&self, causality: controller_fmu::ports::Causality) -> bool {
        use controller_fmu::ports::Causality::*;
        match causality {
            Output => false,
            Parameter => matches!(self.state, State::Instantiated | State::InitializationMode),
            Input => matches!(self.state, State::Instantiated | State::InitializationMode | State::StepComplete),
        }
    }

    /// `fmi2GetReal` and friends: initializationMode, stepComplete, terminated, error.
    fn gettable(&self) -> bool {
        matches!(self.state, State::InitializationMode | State::StepComplete | State::Terminated | State::Error)
    }
}

/// The calls of [`random_call_sequences_get_the_status_the_state_machine_requires`].
#[derive(Clone, Debug)]
enum Call {
    Setup(f64),
    Enter,
    Exit,
    Step(f64, f64),
    SetInput(u32, f64),
    SetRealParameter(u32, f64, bool),
    SetInteger(u32, i32),
    SetBoolean(u32, bool),
    SetWrongType,
    GetReal(bool),
    GetInteger,
    GetBoolean,
    GetState,
    SetState(usize),
    Serialize(usize),
    Deserialize(usize),
    DeserializeJunk(usize),
    Terminate,
    Reset,
}

/// 4000 calls drawn from a seeded generator, legal and illegal in turn: lifecycle calls in any
/// order, parameters good and bad (Real, Integer, Boolean), inputs that are sometimes NaN,
/// steps at wrong times and sizes, FMU states got, set, serialized and deserialized (also from
/// junk). Each call's status must be the one [`Model`] predicts, and every refusal is logged.
#[test]
fn random_call_sequences_get_the_status_the_state_machine_requires() {
    use controller_fmu::ports::{Causality, variables};
    const NAME: &str = "random-calls";
    let (_fmu, mut i) = instantiate(NAME);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let inputs: Vec<u32> = variables().iter().filter(|v| v.causality() == Causality::Input).map(|v| v.vr).collect();
    let d = controller_fmu::control::Params::default();
    // (parameter, a good value, a value exitInitializationMode refuses)
    let real_parameters = [
        (vr("force_closure.mu"), d.force_closure.mu, -0.5),
        (vr("trajectory.duration"), d.trajectory.duration, 0.0),
        (vr("hybrid.kp[2]"), d.hybrid.kp[1], f64::NAN),
        (vr("hybrid.kfi"), d.hybrid.kfi, -1.0),
    ];
    let (chain, adaptive, coriolis) = (vr("chain"), vr("estimator.adaptive"), vr("coriolis"));
    let output_real = vr("arm1.tau[1]");
    let mut model = Model::new();
    // Each FMU state the instance holds, with the model's state when it was taken.
    let mut states: Vec<(fmi::fmi2::instance::FmuState, Model)> = Vec::new();
    let mut serialized: Vec<(Vec<u8>, Model)> = Vec::new();
    let mut seen = std::collections::BTreeMap::<(String, bool), usize>::new();
    logged(NAME);
    for n in 0..4000 {
        let call = match rng.random_range(0..40) {
            0 => Call::Setup([0.0, 0.0, 1.0][rng.random_range(0..3)]),
            1 | 2 => Call::Enter,
            3 | 4 => Call::Exit,
            5..=14 => {
                let h = [H, H, H, H, 0.5 * H, 0.0, -H, f64::NAN, 2.0][rng.random_range(0..9)];
                let at = if rng.random_bool(0.9) { model.time } else { model.time + 1.0 };
                Call::Step(at, h)
            }
            15..=18 => {
                let x = [0.1, -0.3, 0.5, 1e6, f64::NAN, f64::INFINITY][rng.random_range(0..6)];
                let x = if rng.random_bool(0.7) && !x.is_finite() { 0.2 } else { x };
                Call::SetInput(inputs[rng.random_range(0..inputs.len())], x)
            }
            19 | 20 => {
                let (p, good, bad) = real_parameters[rng.random_range(0..real_parameters.len())];
                let ok = rng.random_bool(0.8);
                Call::SetRealParameter(p, if ok { good } else { bad }, ok)
            }
            21 => Call::SetInteger(chain, [0, 1, 2, -1][rng.random_range(0..4)]),
            22 => Call::SetBoolean(if rng.random_bool(0.5) { adaptive } else { coriolis }, rng.random_bool(0.5)),
            23 => Call::SetWrongType,
            24 | 25 => Call::GetReal(rng.random_bool(0.8)),
            26 => Call::GetInteger,
            27 => Call::GetBoolean,
            28 | 29 => Call::GetState,
            30 | 31 if !states.is_empty() => Call::SetState(rng.random_range(0..states.len())),
            32 if !states.is_empty() => Call::Serialize(rng.random_range(0..states.len())),
            33 if !serialized.is_empty() => Call::Deserialize(rng.random_range(0..serialized.len())),
            34 => Call::DeserializeJunk(rng.random_range(0..4)),
            35 | 36 => Call::Terminate,
            37 => Call::Reset,
            _ => Call::GetReal(true),
        };
        // The expected status, and the model after the call.
        let before = model.clone();
        let expect_ok = match &call {
            Call::Setup(t0) => {
                let ok = model.state == State::Instantiated;
                if ok {
                    model.time = *t0;
                }
                ok
            }
            Call::Enter => {
                let ok = model.state == State::Instantiated;
                if ok {
                    model.state = State::InitializationMode;
                }
                ok
            }
            Call::Exit => match model.state {
                State::InitializationMode if model.bad_parameters.is_empty() => {
                    model.state = State::StepComplete;
                    true
                }
                State::InitializationMode => {
                    model.state = State::Error; // the parameters are refused: the model cannot run
                    false
                }
                _ => false,
            },
            Call::Step(at, h) => {
                let on_time = (at - model.time).abs() <= 1e-9 * at.abs().max(1.0);
                match model.state {
                    State::StepComplete if *h > 0.0 && h.is_finite() && on_time => {
                        if model.nonfinite_inputs.is_empty() {
                            model.time = at + h;
                            true
                        } else {
                            model.state = State::Error; // a NaN input: the step fails
                            false
                        }
                    }
                    _ => false,
                }
            }
            Call::SetInput(v, x) => {
                let ok = model.settable(Causality::Input);
                if ok {
                    if x.is_finite() {
                        model.nonfinite_inputs.remove(v);
                    } else {
                        model.nonfinite_inputs.insert(*v);
                    }
                }
                ok
            }
            Call::SetRealParameter(p, x, good) => {
                let ok = model.settable(Causality::Parameter);
                if ok {
                    if *good {
                        model.bad_parameters.remove(p);
                    } else {
                        model.bad_parameters.insert(*p);
                    }
                    if x.is_finite() {
                        model.nonfinite_parameters.remove(p);
                    } else {
                        model.nonfinite_parameters.insert(*p);
                    }
                }
                ok
            }
            Call::SetInteger(_, x) => model.settable(Causality::Parameter) && (0..=1).contains(x),
            Call::SetBoolean(..) => model.settable(Causality::Parameter),
            Call::SetWrongType => false,
            Call::GetReal(known) => model.gettable() && *known,
            Call::GetInteger | Call::GetBoolean => model.gettable(),
            Call::GetState | Call::Deserialize(_) => true,
            Call::Serialize(k) => states[*k].1.nonfinite_parameters.is_empty(),
            Call::SetState(k) => {
                model = states[*k].1.clone();
                true
            }
            Call::DeserializeJunk(_) => false,
            Call::Terminate => {
                let ok = model.state == State::StepComplete;
                if ok {
                    model.state = State::Terminated;
                }
                ok
            }
            Call::Reset => {
                model = Model::new();
                true
            }
        };
        let result: Result<(), Fmi2Error> = match &call {
            Call::Setup(t0) => Common::setup_experiment(&mut i, None, *t0, None).map(drop),
            Call::Enter => Common::enter_initialization_mode(&mut i).map(drop),
            Call::Exit => Common::exit_initialization_mode(&mut i).map(drop),
            Call::Step(at, h) => i.do_step(*at, *h, true).map(drop),
            Call::SetInput(v, x) | Call::SetRealParameter(v, x, _) => Common::set_real(&mut i, &[*v], &[*x]).map(drop),
            Call::SetInteger(v, x) => Common::set_integer(&mut i, &[*v], &[*x]).map(drop),
            Call::SetBoolean(v, x) => Common::set_boolean(&mut i, &[*v], &[i32::from(*x)]).map(drop),
            Call::SetWrongType => Common::set_integer(&mut i, &[vr("force_closure.mu")], &[1]).map(drop),
            Call::GetReal(known) => {
                let mut out = [0.0; 3];
                let unknown = if *known { vr("mass_estimate") } else { 99_999 };
                Common::get_real(&mut i, &[output_real, vr("parcel.quat[1]"), unknown], &mut out).map(drop)
            }
            Call::GetInteger => Common::get_integer(&mut i, &[vr("phase"), chain], &mut [0, 0]).map(drop),
            Call::GetBoolean => Common::get_boolean(&mut i, &[adaptive], &mut [0]).map(drop),
            Call::GetState => i.get_fmu_state().map(|s| states.push((s, before.clone()))),
            Call::SetState(k) => i.set_fmu_state(&states[*k].0).ok().map(drop),
            Call::Serialize(k) => i.serialize_fmu_state(&states[*k].0).map(|b| serialized.push((b, states[*k].1.clone()))),
            Call::Deserialize(k) => {
                let (bytes, m) = serialized[*k].clone();
                i.deserialize_fmu_state(&bytes).map(|s| states.push((s, m)))
            }
            Call::DeserializeJunk(kind) => {
                let junk: Vec<u8> = match kind {
                    0 => Vec::new(),
                    1 => b"{\"format\":\"not this\"}".to_vec(),
                    2 => (0..200).map(|_| rng.random()).collect(),
                    _ => serialized.last().map_or(b"[1, 2".to_vec(), |(b, _)| b[..b.len() / 2].to_vec()),
                };
                i.deserialize_fmu_state(&junk).map(|s| states.push((s, before.clone())))
            }
            Call::Terminate => Common::terminate(&mut i).map(drop),
            Call::Reset => Common::reset(&mut i).map(drop),
        };
        match (&result, expect_ok) {
            (Ok(()), true) => {}
            (Err(Fmi2Error::Error), false) => {
                let log = logged(NAME);
                assert!(!log.is_empty(), "call {n}, {call:?} in {:?}: fmi2Error without a log message", before.state);
            }
            _ => panic!(
                "call {n}, {call:?} in state {:?} (t = {}): expected {}, got {result:?}; the FMU logged: {}",
                before.state,
                before.time,
                if expect_ok { "OK" } else { "fmi2Error" },
                logged(NAME)
            ),
        }
        let kind = format!("{call:?}").split(['(', ' ']).next().unwrap_or("").to_string();
        *seen.entry((kind, expect_ok)).or_default() += 1;
    }
    // Every call was tried both accepted and refused where the state machine allows both.
    for kind in ["Setup", "Enter", "Exit", "Step", "SetInput", "SetRealParameter", "SetInteger", "SetBoolean", "GetReal", "Terminate"] {
        for ok in [true, false] {
            assert!(seen.get(&(kind.to_string(), ok)).copied().unwrap_or(0) >= 3, "{kind} {}: {seen:?}", if ok { "accepted" } else { "refused" });
        }
    }
    let steps = seen.get(&("Step".to_string(), true)).copied().unwrap_or(0);
    assert!(steps > 50, "{steps} steps accepted: {seen:?}");
}
