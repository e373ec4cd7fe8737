//! The FMU through its exported C functions: call order, bad inputs and parameters, resources,
//! GUID, FMU state, threads, and the model description against the port table.

#[path = "support/fmu.rs"]
mod fmu;

use std::collections::{BTreeMap, BTreeSet};

use controller_fmu::control::Params;
use controller_fmu::fmi2::*;
use controller_fmu::ports::{Access, Causality, PortData, UNITS, variables};
use fmu::*;
use fmi2Status::{fmi2Error, fmi2OK};

#[test]
fn calls_out_of_order_are_errors_naming_the_function_and_the_state() {
    let f = instantiate();
    assert_eq!(f.do_step(0.0, H), fmi2Error);
    assert!(f.log.contains("fmi2DoStep: not allowed in state instantiated"), "{}", f.log.text());
    let mut x = 0.0;
    // SAFETY: one value reference, one value.
    assert_eq!(unsafe { fmi2GetReal(f.c, &vr("arm1.tau[1]"), 1, &mut x) }, fmi2Error);
    assert!(f.log.contains("fmi2GetReal: not allowed in state instantiated"), "{}", f.log.text());
    assert_eq!(f.exit(), fmi2Error);
    assert!(f.log.contains("fmi2ExitInitializationMode: not allowed in state instantiated"));

    f.initialize();
    f.log.clear();
    assert_eq!(f.setup(), fmi2Error);
    assert!(f.log.contains("fmi2SetupExperiment: not allowed in state stepComplete"), "{}", f.log.text());
    // Wrong communication point, zero and negative steps: refused, the instance stays usable.
    assert_eq!(f.do_step(0.5, H), fmi2Error);
    assert!(f.log.contains("currentCommunicationPoint = 0.5 does not match"), "{}", f.log.text());
    assert_eq!(f.do_step(0.0, 0.0), fmi2Error);
    assert_eq!(f.do_step(0.0, -H), fmi2Error);
    assert!(f.log.contains("communicationStepSize = -0.004"), "{}", f.log.text());
    assert_eq!(f.do_step(0.0, H), fmi2OK);
    assert_eq!(f.do_step(H, H), fmi2OK);
    // A fixed parameter after initialization, and an output at any time.
    assert_eq!(f.set_real("hybrid.kfi", 1.0), fmi2Error);
    assert!(f.log.contains("hybrid.kfi (value reference"), "{}", f.log.text());
    assert!(f.log.contains("is a fixed parameter: it cannot be set in state stepComplete"));
    assert_eq!(f.set_real("arm1.tau[1]", 1.0), fmi2Error);
    assert!(f.log.contains("arm1.tau[1] (value reference"), "{}", f.log.text());
    // Unknown value references and wrong types.
    let bad = variables().len() as u32;
    let y = 1.0;
    // SAFETY: one value reference, one value.
    assert_eq!(unsafe { fmi2SetReal(f.c, &bad, 1, &y) }, fmi2Error);
    assert!(f.log.contains(&format!("value reference {bad} is not a Real variable")));
    assert_eq!(f.set_integer("arm1.q[1]", 1), fmi2Error);
    // Every error went to logStatusError.
    assert!(f.log.0.lock().unwrap().iter().all(|(s, c, _)| *s == fmi2Error && c == "logStatusError"));
    // Terminate, then no more steps.
    // SAFETY: our instance.
    assert_eq!(unsafe { fmi2Terminate(f.c) }, fmi2OK);
    assert_eq!(f.do_step(2.0 * H, H), fmi2Error);
    assert!(f.log.contains("fmi2DoStep: not allowed in state terminated"));
}

#[test]
fn a_non_finite_input_is_refused_with_its_name_and_reset_recovers() {
    let f = instantiate();
    f.initialize();
    run(&f, 0, 10);
    let t = 10.0 * H;
    set_inputs(&f, t);
    assert_eq!(f.set_real("arm1.qd[3]", f64::NAN), fmi2OK);
    assert_eq!(f.do_step(t, H), fmi2Error);
    assert!(f.log.contains("input arm1.qd[3] = NaN is not finite"), "{}", f.log.text());
    assert_eq!(f.set_real("parcel.position[2]", f64::INFINITY), fmi2Error, "the instance is in the error state");
    assert_eq!(f.do_step(t, H), fmi2Error);
    assert!(f.log.contains("fmi2DoStep: not allowed in state error"));
    // The torques stay those of the last good step: finite.
    for arm in 1..=2 {
        for j in 1..=7 {
            assert!(f.get_real(&format!("arm{arm}.tau[{j}]")).is_finite());
        }
    }
    assert_eq!(f.reset(), fmi2OK);
    f.initialize();
    let again = run(&f, 0, 10);
    assert!(again.iter().flatten().any(|x| *x != 0.0));
}

fn exit_error(set: impl Fn(&Fmu) -> fmi2Status) -> String {
    let f = instantiate();
    assert_eq!(set(&f), fmi2OK, "{}", f.log.text());
    assert_eq!(f.setup(), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    assert_eq!(f.exit(), fmi2Error, "accepted");
    assert_eq!(f.do_step(0.0, H), fmi2Error);
    let text = f.log.text();
    assert_eq!(f.reset(), fmi2OK);
    f.initialize();
    text
}

#[test]
fn bad_parameters_are_refused_at_exit_initialization_naming_the_variable() {
    for (name, value, bound) in [
        ("force_closure.mu", 0.0, "must be finite and > 0"),
        ("trajectory.duration", 0.0, "must be finite and > 0"),
        ("squeeze_mass_kg", -1.0, "must be finite and > 0"),
        ("hybrid.kp[5]", -3.0, "must be finite and >= 0"),
        ("estimator.filter_gain", 1.5, "must be in [0, 1]"),
    ] {
        let log = exit_error(|f| f.set_real(name, value));
        assert!(log.contains(&format!("fmi2ExitInitializationMode: parameter {name} = {value} {bound}")), "{name}: {log}");
    }
    let log = exit_error(|f| f.set_real("trajectory.pick[1]", 3.0));
    assert!(log.contains("trajectory.pick") && log.contains("cannot reach"), "{log}");
    // An enum code out of range is refused at once.
    let f = instantiate();
    assert_eq!(f.set_integer("chain", 2), fmi2Error);
    assert!(f.log.contains("chain = 2 is outside 0..=1"), "{}", f.log.text());
}

#[test]
fn resources_type_and_guid_are_checked_at_instantiation() {
    let (_, empty) = resources(None);
    let f = instantiate_with(guid(), fmi2CoSimulation, Some(&empty), Box::default());
    assert!(f.c.is_null());
    assert!(f.log.contains("iiwa14.urdf") && f.log.contains("cannot read"), "{}", f.log.text());

    let (_, broken) = resources(Some("<robot name=\"x\">"));
    let f = instantiate_with(guid(), fmi2CoSimulation, Some(&broken), Box::default());
    assert!(f.c.is_null());
    assert!(f.log.contains("the URDF is not a usable iiwa model"), "{}", f.log.text());

    let f = instantiate_with(guid(), fmi2CoSimulation, Some("http://example.com/resources"), Box::default());
    assert!(f.c.is_null());
    assert!(f.log.contains("is not a file: URI"));

    let (_, ok) = resources(Some(&iiwa_urdf()));
    let f = instantiate_with("{00000000-0000-0000-0000-000000000000}", fmi2CoSimulation, Some(&ok), Box::default());
    assert!(f.c.is_null());
    assert!(f.log.contains("does not match this FMU's GUID"), "{}", f.log.text());
    let f = instantiate_with(guid(), fmi2ModelExchange, Some(&ok), Box::default());
    assert!(f.c.is_null());
    assert!(f.log.contains("Co-Simulation"), "{}", f.log.text());

    // `file:/` without the authority, and a NULL location (embedded URDF, with a warning).
    let f = instantiate_with(guid(), fmi2CoSimulation, Some(&ok.replacen("file://", "file:", 1)), Box::default());
    assert!(!f.c.is_null(), "{}", f.log.text());
    let f = instantiate_with(guid(), fmi2CoSimulation, None, Box::default());
    assert!(!f.c.is_null());
    let warnings = f.log.0.lock().unwrap().clone();
    assert!(warnings.iter().any(|(s, c, m)| *s == fmi2Status::fmi2Warning && c == "logStatusWarning" && m.contains("embedded")));
    f.initialize();
    assert_eq!(f.do_step(0.0, H), fmi2OK);
}

#[test]
fn fmu_state_get_set_and_serialize_replay_bit_for_bit() {
    let one_second = 240;
    let f = instantiate();
    f.initialize();
    run(&f, 0, one_second);
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: our instance and a null state to fill.
    assert_eq!(unsafe { fmi2GetFMUstate(f.c, &mut state) }, fmi2OK);
    let first = run(&f, one_second, 3 * one_second);
    // The replayed stretch crosses the end of the pre-grasp move (into task-space control).
    assert!(Params::default().schedule.pregrasp_duration < 3.0);
    assert_ne!(f.get_integer("phase"), 0);

    // SAFETY: `state` came from fmi2GetFMUstate.
    assert_eq!(unsafe { fmi2SetFMUstate(f.c, state) }, fmi2OK);
    let replay = run(&f, one_second, 3 * one_second);
    assert!(same_bits(&first, &replay), "set state: the replay differs");

    // Serialized and read back, into a second, freshly initialized instance.
    let mut size = 0;
    // SAFETY: valid state and size pointer.
    assert_eq!(unsafe { fmi2SerializedFMUstateSize(f.c, state, &mut size) }, fmi2OK);
    let mut bytes = vec![0 as fmi2Byte; size];
    // SAFETY: `bytes` has `size` bytes.
    assert_eq!(unsafe { fmi2SerializeFMUstate(f.c, state, bytes.as_mut_ptr(), size) }, fmi2OK);
    // SAFETY: too small a buffer is refused without writing.
    assert_eq!(unsafe { fmi2SerializeFMUstate(f.c, state, bytes.as_mut_ptr(), size - 1) }, fmi2Error);
    let g = instantiate();
    g.initialize();
    let mut copy: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: `bytes` holds `size` bytes; `copy` is a null state to fill.
    assert_eq!(unsafe { fmi2DeSerializeFMUstate(g.c, bytes.as_ptr(), size, &mut copy) }, fmi2OK);
    // SAFETY: `copy` came from fmi2DeSerializeFMUstate.
    assert_eq!(unsafe { fmi2SetFMUstate(g.c, copy) }, fmi2OK);
    let from_bytes = run(&g, one_second, 3 * one_second);
    assert!(same_bits(&first, &from_bytes), "deserialized state: the replay differs");

    // Garbage is refused.
    let junk = b"{\"format\":\"other\"}";
    let mut none: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: `junk` holds its length in bytes.
    assert_eq!(unsafe { fmi2DeSerializeFMUstate(g.c, junk.as_ptr().cast(), junk.len(), &mut none) }, fmi2Error);
    assert!(none.is_null());

    // SAFETY: each state freed once; the pointers are nulled.
    unsafe {
        assert_eq!(fmi2FreeFMUstate(f.c, &mut state), fmi2OK);
        assert_eq!(fmi2FreeFMUstate(g.c, &mut copy), fmi2OK);
    }
    assert!(state.is_null() && copy.is_null());
}

#[test]
fn two_instances_in_two_threads_match_one_alone() {
    let steps = 480;
    let alone = {
        let f = instantiate();
        f.initialize();
        run(&f, 0, steps)
    };
    let threads: Vec<_> = (0..2)
        .map(|_| {
            std::thread::spawn(move || {
                let f = instantiate();
                f.initialize();
                run(&f, 0, steps)
            })
        })
        .collect();
    for t in threads {
        assert!(same_bits(&alone, &t.join().unwrap()));
    }
}

/// `name="…" valueReference="…"` of every ScalarVariable, and the used units.
fn scalar_variables(xml: &str) -> (Vec<(String, u32)>, Vec<String>) {
    let attr = |tag: &str, key: &str| -> Option<String> {
        let start = tag.find(&format!(" {key}=\""))? + key.len() + 3;
        Some(tag[start..start + tag[start..].find('"')?].to_string())
    };
    let mut vars = Vec::new();
    let mut units = Vec::new();
    for chunk in xml.split("<ScalarVariable ").skip(1) {
        let body = format!(" {}", &chunk[..chunk.find("</ScalarVariable>").unwrap()]);
        let body = body.as_str();
        vars.push((attr(body, "name").unwrap(), attr(body, "valueReference").unwrap().parse().unwrap()));
        if let Some(u) = attr(body, "unit") {
            units.push(u);
        }
    }
    (vars, units)
}

#[test]
fn the_model_description_lists_every_port_once() {
    let xml = model_description();
    assert!(xml.contains(&format!("guid=\"{}\"", guid())));
    assert!(xml.contains("modelIdentifier=\"parcel_lift_controller\""));
    assert!(xml.contains("canGetAndSetFMUstate=\"true\"") && xml.contains("canSerializeFMUstate=\"true\""));
    assert!(xml.contains("canHandleVariableCommunicationStepSize=\"true\""));
    assert!(xml.contains("stepSize=\"0.004166666666666667\""));
    let (vars, units) = scalar_variables(xml);
    assert_eq!(vars.len(), variables().len());
    let names: BTreeSet<_> = vars.iter().map(|(n, _)| n.clone()).collect();
    let vrs: BTreeSet<_> = vars.iter().map(|(_, v)| *v).collect();
    assert_eq!(names.len(), vars.len(), "duplicate names");
    assert_eq!(vrs.len(), vars.len(), "duplicate value references");
    for (k, (v, (name, r))) in variables().iter().zip(&vars).enumerate() {
        assert_eq!((&v.name, v.vr, k as u32), (name, *r, *r), "the value reference is the position");
    }
    let declared: BTreeSet<_> = UNITS.iter().map(|(n, _)| n.to_string()).collect();
    for u in &units {
        assert!(declared.contains(u), "unit {u} not declared");
    }
    // Every output once in Outputs and once in InitialUnknowns, by its 1-based index.
    let outputs: Vec<_> = variables().iter().filter(|v| v.causality() == Causality::Output).collect();
    let structure = &xml[xml.find("<ModelStructure>").unwrap()..];
    assert_eq!(structure.matches("<Unknown ").count(), 2 * outputs.len());
    for v in &outputs {
        assert_eq!(structure.matches(&format!("<Unknown index=\"{}\"/>", v.vr + 1)).count(), 2, "{}", v.name);
    }
    // Gain vectors say their order.
    for v in variables().iter().filter(|v| v.name.starts_with("hybrid.k") && v.name.contains('[')) {
        assert!(v.description.contains("[ω; v]"), "{}", v.name);
    }
    let by_causality = |c| variables().iter().filter(|v| v.causality() == c).count();
    assert_eq!(
        (by_causality(Causality::Input), by_causality(Causality::Output), by_causality(Causality::Parameter)),
        (37, 89, 143)
    );
}

/// Leaves of a JSON value, named like the FMU's variables (`a.b[1]`).
fn leaves(prefix: &str, v: &serde_json::Value, out: &mut BTreeMap<String, serde_json::Value>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                let name = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                leaves(&name, x, out);
            }
        }
        serde_json::Value::Array(a) => {
            for (k, x) in a.iter().enumerate() {
                leaves(&format!("{prefix}[{}]", k + 1), x, out);
            }
        }
        x => {
            out.insert(prefix.to_string(), x.clone());
        }
    }
}

#[test]
fn every_params_field_is_a_parameter_wired_to_it() {
    let mut fields = BTreeMap::new();
    leaves("", &serde_json::to_value(Params::default()).unwrap(), &mut fields);
    let params: Vec<_> = variables().iter().filter(|v| v.causality() == Causality::Parameter).collect();
    let names: BTreeSet<_> = params.iter().map(|v| v.name.clone()).collect();
    assert_eq!(names, fields.keys().cloned().collect::<BTreeSet<_>>(), "parameters vs Params fields");
    // Set each through its setter to a distinct value: it lands in the field of its name.
    for v in &params {
        let mut d = PortData::default();
        let mut fields = BTreeMap::new();
        match v.port.access {
            Access::Real { set, .. } => {
                let x = 1000.0 + f64::from(v.vr);
                set.unwrap()(&mut d, v.index, x);
                leaves("", &serde_json::to_value(d.params).unwrap(), &mut fields);
                assert_eq!(fields[&v.name], serde_json::json!(x), "{}", v.name);
            }
            Access::Boolean { get, set } => {
                let x = !get(&d, v.index);
                set.unwrap()(&mut d, v.index, x);
                leaves("", &serde_json::to_value(d.params).unwrap(), &mut fields);
                assert_eq!(fields[&v.name], serde_json::json!(x), "{}", v.name);
            }
            Access::Integer { get, set, max, .. } => {
                let before = serde_json::to_value(d.params).unwrap();
                let default = get(&d, v.index);
                assert!((0..=max).contains(&default), "{}: the default's code {default} is in range", v.name);
                let other = if default == max { 0 } else { max };
                assert!(set.unwrap()(&mut d, v.index, other));
                leaves("", &serde_json::to_value(d.params).unwrap(), &mut fields);
                let mut old = BTreeMap::new();
                leaves("", &before, &mut old);
                assert_ne!(fields[&v.name], old[&v.name], "{}", v.name);
                assert_eq!(get(&d, v.index), other);
            }
        }
    }
}

#[test]
fn parameters_set_through_the_fmu_reach_the_controller() {
    let f = instantiate();
    assert_eq!(f.set_real("hybrid.kfi", 42.5), fmi2OK);
    assert_eq!(f.setup(), fmi2OK);
    assert_eq!(f.enter(), fmi2OK);
    // Also settable in initialization mode.
    assert_eq!(f.set_real("hybrid.kp[4]", 1234.0), fmi2OK);
    assert_eq!(f.set_boolean("estimator.joints[3]", true), fmi2OK);
    assert_eq!(f.set_integer("chain", 1), fmi2OK);
    assert_eq!(f.set_boolean("coriolis", false), fmi2OK);
    assert_eq!(f.exit(), fmi2OK, "{}", f.log.text());
    assert_eq!(f.get_real("hybrid.kfi"), 42.5);
    assert_eq!(f.get_integer("chain"), 1);
    // SAFETY: our instance, not used concurrently.
    let p = unsafe { controller_params(f.c) }.expect("initialized");
    assert_eq!(p.hybrid.kfi, 42.5);
    assert_eq!(p.hybrid.kp[3], 1234.0);
    assert!(p.estimator.joints[2]);
    assert_eq!(p.chain, controller_fmu::control::ChainMode::Full7);
    assert!(!p.coriolis);
    // Every other parameter kept its default (start value).
    let d = Params::default();
    assert_eq!(Params { hybrid: d.hybrid, estimator: d.estimator, chain: d.chain, coriolis: d.coriolis, ..p }, d);
}

#[test]
fn debug_logging_categories_are_honoured() {
    let f = instantiate();
    // SAFETY: zero categories: all off.
    assert_eq!(unsafe { fmi2SetDebugLogging(f.c, fmi2False, 0, std::ptr::null()) }, fmi2OK);
    assert_eq!(f.do_step(0.0, H), fmi2Error);
    assert!(f.log.0.lock().unwrap().is_empty(), "logging is off: {}", f.log.text());
    let cats = [c"logStatusError".as_ptr()];
    // SAFETY: one valid category string.
    assert_eq!(unsafe { fmi2SetDebugLogging(f.c, fmi2True, 1, cats.as_ptr()) }, fmi2OK);
    assert_eq!(f.do_step(0.0, H), fmi2Error);
    assert!(f.log.contains("fmi2DoStep: not allowed"));
    let unknown = [c"logNonsense".as_ptr()];
    // SAFETY: one valid category string.
    assert_eq!(unsafe { fmi2SetDebugLogging(f.c, fmi2True, 1, unknown.as_ptr()) }, fmi2Error);
    assert!(f.log.contains("unknown log category"));
}

#[test]
fn platform_version_and_unsupported_functions() {
    // SAFETY: static strings.
    unsafe {
        assert_eq!(std::ffi::CStr::from_ptr(fmi2GetVersion()).to_str().unwrap(), "2.0");
        assert_eq!(std::ffi::CStr::from_ptr(fmi2GetTypesPlatform()).to_str().unwrap(), "default");
    }
    let f = instantiate();
    f.initialize();
    assert_eq!(f.do_step(0.0, H), fmi2OK);
    let mut t = 0.0;
    // SAFETY: valid out pointers; unused array arguments are never read.
    unsafe {
        assert_eq!(fmi2GetRealStatus(f.c, fmi2LastSuccessfulTime, &mut t), fmi2OK);
        assert_eq!(t, H);
        assert_eq!(fmi2CancelStep(f.c), fmi2Error);
        assert_eq!(fmi2GetDirectionalDerivative(f.c, std::ptr::null(), 0, std::ptr::null(), 0, std::ptr::null(), std::ptr::null_mut()), fmi2Error);
        assert_eq!(fmi2SetRealInputDerivatives(f.c, std::ptr::null(), 0, std::ptr::null(), std::ptr::null()), fmi2Error);
        assert_eq!(fmi2GetRealOutputDerivatives(f.c, std::ptr::null(), 0, std::ptr::null(), std::ptr::null_mut()), fmi2Error);
        let mut s = fmi2OK;
        assert_eq!(fmi2GetStatus(f.c, fmi2DoStepStatus, &mut s), fmi2Error);
    }
    assert!(f.log.contains("fmi2GetDirectionalDerivative: not supported"));
    assert!(f.log.contains("fmi2CancelStep: not allowed in state stepComplete"));
    // The errors above were about the calls: stepping goes on.
    assert_eq!(f.do_step(H, H), fmi2OK);
}

#[test]
fn a_panic_is_an_error_and_only_reset_or_free_are_accepted_after() {
    let f = instantiate();
    f.initialize();
    assert_eq!(f.do_step(0.0, H), fmi2OK);
    // SAFETY: our instance.
    assert_eq!(unsafe { controller_fmu::fmi2::exports::panic_inside_guard_for_tests(f.c) }, fmi2Error);
    assert!(f.log.contains("fmi2DoStep: internal error (deliberate test panic)"), "{}", f.log.text());
    assert_eq!(f.do_step(H, H), fmi2Error);
    assert!(f.log.contains("fmi2DoStep: refused: an earlier call failed internally"), "{}", f.log.text());
    let mut x = 0.0;
    // SAFETY: one value reference, one value.
    assert_eq!(unsafe { fmi2GetReal(f.c, &vr("arm1.tau[1]"), 1, &mut x) }, fmi2Error);
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: our instance and a null state.
    assert_eq!(unsafe { fmi2GetFMUstate(f.c, &mut state) }, fmi2Error);
    assert_eq!(f.reset(), fmi2OK);
    f.initialize();
    assert_eq!(f.do_step(0.0, H), fmi2OK);
}

#[path = "support/carry_inputs.rs"]
mod carry_inputs;

/// Steps `f` from step `from` to `to` on the synthetic carry ([`carry_inputs`]), every Real
/// output after each step.
fn run_carry(f: &Fmu, from: usize, to: usize) -> Vec<Vec<f64>> {
    let params = carry_inputs::params();
    let c = controller_fmu::control::Controller::new(params).unwrap();
    let pregrasp = [c.pregrasp_configuration(0), c.pregrasp_configuration(1)];
    let mut vrs: Vec<fmi2ValueReference> = Vec::new();
    for what in ["q", "qd"] {
        for arm in 1..=2 {
            vrs.extend((1..=7).map(|k| vr(&format!("arm{arm}.{what}[{k}]"))));
        }
    }
    vrs.extend(["arm1.normal_force", "arm2.normal_force"].map(vr));
    vrs.extend((1..=3).map(|k| vr(&format!("parcel.position[{k}]"))));
    vrs.extend((1..=4).map(|k| vr(&format!("parcel.quat[{k}]"))));
    let outputs = real_outputs();
    (from..to)
        .map(|k| {
            let t = k as f64 * H;
            let phase = controller_fmu::control::Phase::ALL[f.get_integer("phase") as usize];
            let desired = [1, 2, 3].map(|i| f.get_real(&format!("parcel.position_desired[{i}]")));
            let u = carry_inputs::inputs(&pregrasp, params.trajectory.pick, t, phase, desired, true);
            let mut xs: Vec<f64> = u.q.iter().chain(&u.qd).flatten().copied().collect();
            xs.extend(u.normal_force);
            xs.extend(u.parcel_position);
            xs.extend(u.parcel_quat);
            // SAFETY: arrays of equal length.
            assert_eq!(unsafe { fmi2SetReal(f.c, vrs.as_ptr(), vrs.len(), xs.as_ptr()) }, fmi2OK);
            assert_eq!(f.do_step(t, H), fmi2OK, "step at {t}: {}", f.log.text());
            f.reals(&outputs)
        })
        .collect()
}

#[test]
fn fmu_state_replays_bitwise_from_the_middle_of_a_turning_sliding_carry() {
    // From 5.4 s (1 s into the carry: spin loop, slip loop and estimator all under way), by
    // fmi2SetFMUstate on the same instance and through the serialized bytes into another.
    let carry_instance = || {
        let f = instantiate();
        let p = carry_inputs::params();
        assert_eq!(f.set_real("failure.max_slip", p.failure.max_slip), fmi2OK);
        assert_eq!(f.set_real("failure.drop_distance", p.failure.drop_distance), fmi2OK);
        assert_eq!(f.set_real("schedule.regrasp_turn", p.schedule.regrasp_turn), fmi2OK);
        f.initialize();
        f
    };
    let f = carry_instance();
    let mid = (5.4 / H) as usize;
    run_carry(&f, 0, mid);
    assert_eq!(f.get_integer("phase"), controller_fmu::control::Phase::Carry.code() as i32);
    assert!(f.get_real("mass_estimate").abs() > 0.1);
    let mut state: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: our instance; `state` is NULL, so the FMU allocates it.
    assert_eq!(unsafe { fmi2GetFMUstate(f.c, &mut state) }, fmi2OK);
    let mut size = 0;
    // SAFETY: `state` came from fmi2GetFMUstate; `bytes` holds `size` bytes.
    let bytes = unsafe {
        assert_eq!(fmi2SerializedFMUstateSize(f.c, state, &mut size), fmi2OK);
        let mut bytes = vec![0 as fmi2Byte; size];
        assert_eq!(fmi2SerializeFMUstate(f.c, state, bytes.as_mut_ptr(), size), fmi2OK);
        bytes
    };
    let first = run_carry(&f, mid, mid + 240);
    // SAFETY: `state` came from fmi2GetFMUstate.
    assert_eq!(unsafe { fmi2SetFMUstate(f.c, state) }, fmi2OK);
    let again = run_carry(&f, mid, mid + 240);
    assert!(same_bits(&first, &again), "fmi2SetFMUstate: the continuation differs");
    let g = carry_instance();
    let mut copy: fmi2FMUstate = std::ptr::null_mut();
    // SAFETY: `bytes` holds `size` bytes; `copy` is NULL, so the FMU allocates it.
    unsafe {
        assert_eq!(fmi2DeSerializeFMUstate(g.c, bytes.as_ptr(), size, &mut copy), fmi2OK);
        assert_eq!(fmi2SetFMUstate(g.c, copy), fmi2OK);
    }
    let third = run_carry(&g, mid, mid + 240);
    assert!(same_bits(&first, &third), "fmi2DeSerializeFMUstate: the continuation differs");
    // SAFETY: states of these instances, freed once.
    unsafe {
        assert_eq!(fmi2FreeFMUstate(f.c, &mut state), fmi2OK);
        assert_eq!(fmi2FreeFMUstate(g.c, &mut copy), fmi2OK);
    }
}
