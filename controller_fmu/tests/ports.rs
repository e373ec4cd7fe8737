//! The port table reads and writes the fields its names say: every input and output variable,
//! checked against a mapping written out here by hand (parameters: see `fmi2.rs`, which
//! checks them against the serde names of `Params`).

use controller_fmu::control::{Failure, Outputs, Phase};
use controller_fmu::ports::{Causality, PortData, variable_named, variables};

fn expected_inputs(d: &PortData) -> Vec<(String, f64)> {
    let i = &d.inputs;
    let mut e = Vec::new();
    for a in 0..2 {
        for j in 0..7 {
            e.push((format!("arm{}.q[{}]", a + 1, j + 1), i.q[a][j]));
            e.push((format!("arm{}.qd[{}]", a + 1, j + 1), i.qd[a][j]));
        }
        e.push((format!("arm{}.normal_force", a + 1), i.normal_force[a]));
    }
    for k in 0..3 {
        e.push((format!("parcel.position[{}]", k + 1), i.parcel_position[k]));
    }
    for k in 0..4 {
        e.push((format!("parcel.quat[{}]", k + 1), i.parcel_quat[k]));
    }
    e
}

#[test]
fn every_input_variable_writes_its_field() {
    let inputs: Vec<_> = variables().iter().filter(|v| v.causality() == Causality::Input).collect();
    let mut d = PortData::default();
    for v in &inputs {
        let controller_fmu::ports::Access::Real { set: Some(set), .. } = v.port.access else { panic!("{}", v.name) };
        set(&mut d, v.index, 1000.0 + f64::from(v.vr));
    }
    let expected = expected_inputs(&d);
    assert_eq!(expected.len(), inputs.len(), "every input, time excepted");
    for (name, value) in expected {
        let v = variable_named(&name).unwrap_or_else(|| panic!("no input {name}"));
        assert_eq!(v.causality(), Causality::Input, "{name}");
        assert_eq!(value, 1000.0 + f64::from(v.vr), "{name} writes another field");
    }
}

#[test]
fn every_output_variable_reads_its_field() {
    let mut n = 0.0;
    let mut next = || {
        n += 1.0;
        n
    };
    let mut o = Outputs { phase: Phase::Release, failure: Some(Failure::MissedTarget), ..Outputs::default() };
    let mut expected: Vec<(String, f64)> = Vec::new();
    for a in 0..2 {
        for j in 0..7 {
            for (field, name) in [(&mut o.tau, "tau"), (&mut o.tau_feedforward, "tau_feedforward"), (&mut o.tau_feedback, "tau_feedback"), (&mut o.mass_estimate_joint, "mass_estimate_joint")] {
                field[a][j] = next();
                expected.push((format!("arm{}.{name}[{}]", a + 1, j + 1), field[a][j]));
            }
        }
        for k in 0..3 {
            o.fingertip_position[a][k] = next();
            expected.push((format!("arm{}.fingertip_position[{}]", a + 1, k + 1), o.fingertip_position[a][k]));
        }
        for k in 0..6 {
            o.pose_error[a][k] = next();
            expected.push((format!("arm{}.pose_error[{}]", a + 1, k + 1), o.pose_error[a][k]));
        }
        o.mass_estimate_arm[a] = next();
        expected.push((format!("arm{}.mass_estimate", a + 1), o.mass_estimate_arm[a]));
        o.force_desired[a] = next();
        expected.push((format!("arm{}.force_desired", a + 1), o.force_desired[a]));
        o.sigma_min[a] = next();
        expected.push((format!("arm{}.sigma_min", a + 1), o.sigma_min[a]));
    }
    for k in 0..3 {
        o.parcel_desired[k] = next();
        expected.push((format!("parcel.position_desired[{}]", k + 1), o.parcel_desired[k]));
    }
    o.mass_estimate = next();
    expected.push(("mass_estimate".into(), o.mass_estimate));
    o.force_internal = next();
    expected.push(("force_internal".into(), o.force_internal));
    o.force_external = next();
    expected.push(("force_external".into(), o.force_external));
    o.slip = next();
    expected.push(("slip".into(), o.slip));

    let d = PortData { outputs: o, ..PortData::default() };
    let outputs: Vec<_> = variables().iter().filter(|v| v.causality() == Causality::Output).collect();
    assert_eq!(expected.len() + 2, outputs.len(), "every output (and phase, failure_code)");
    for (name, value) in expected {
        let v = variable_named(&name).unwrap_or_else(|| panic!("no output {name}"));
        assert_eq!(v.causality(), Causality::Output);
        assert_eq!(v.get_real(&d), Some(value), "{name}");
    }
    assert_eq!(variable_named("phase").unwrap().get_integer(&d), Some(4));
    assert_eq!(variable_named("failure_code").unwrap().get_integer(&d), Some(3));
    let none = PortData::default();
    assert_eq!(variable_named("failure_code").unwrap().get_integer(&none), Some(0));
}

/// The master writes the FMU's outputs back into [`Outputs`] through the same table: setting
/// every output variable to the value read from one `Outputs` rebuilds that `Outputs` exactly.
#[test]
fn setting_every_output_variable_rebuilds_the_outputs() {
    use controller_fmu::ports::Access;
    let mut src = PortData::default();
    src.outputs.phase = Phase::Release;
    src.outputs.failure = Some(Failure::Unstable);
    for (k, v) in variables().iter().filter(|v| v.causality() == Causality::Output).enumerate() {
        if let Access::Real { set: Some(set), .. } = v.port.access {
            set(&mut src, v.index, 0.5 + k as f64);
        }
    }
    let mut dst = PortData::default();
    for v in variables().iter().filter(|v| v.causality() == Causality::Output) {
        match v.port.access {
            Access::Real { get, set: Some(set), .. } => set(&mut dst, v.index, get(&src, v.index)),
            Access::Integer { get, set: Some(set), .. } => assert!(set(&mut dst, v.index, get(&src, v.index)), "{}", v.name),
            _ => panic!("output {} has no setter", v.name),
        }
    }
    assert_eq!(dst.outputs, src.outputs);
    let phase = variable_named("phase").unwrap();
    let Access::Integer { set: Some(set_phase), .. } = phase.port.access else { panic!() };
    assert!(set_phase(&mut dst, 0, 8) && dst.outputs.phase == Phase::Regrasp);
    assert!(!set_phase(&mut dst, 0, 9), "phase 9 does not exist");
    let failure = variable_named("failure_code").unwrap();
    let Access::Integer { set: Some(set_failure), .. } = failure.port.access else { panic!() };
    assert!(set_failure(&mut dst, 0, 0));
    assert_eq!(dst.outputs.failure, None);
    assert!(!set_failure(&mut dst, 0, 5), "failure 5 does not exist");
    assert!(!set_failure(&mut dst, 0, -1));
}

/// The master's per-step copies ([`RealSlots`], at the variables' offsets) read and write what
/// the table's getters and setters do: the inputs read from one `PortData` and the Real outputs
/// written into another, every value distinct.
#[test]
fn real_slots_copy_what_the_getters_and_setters_do() {
    use controller_fmu::ports::{Access, RealSlots};
    let reals = |c: Causality| -> Vec<_> { variables().iter().filter(|v| v.causality() == c && matches!(v.port.access, Access::Real { .. })).collect() };
    let (inputs, outputs) = (reals(Causality::Input), reals(Causality::Output));
    let mut src = PortData::default();
    for v in inputs.iter().chain(&outputs) {
        let Access::Real { set: Some(set), .. } = v.port.access else { panic!("{} has no setter", v.name) };
        set(&mut src, v.index, 0.25 + f64::from(v.vr));
    }
    let slots = RealSlots::new(inputs.iter().copied()).expect("every input has a place");
    let mut values = vec![f64::NAN; inputs.len()];
    slots.read(&src, &mut values);
    let by_getter: Vec<f64> = inputs.iter().map(|v| v.get_real(&src).unwrap()).collect();
    assert_eq!(values, by_getter);
    assert_eq!(values, inputs.iter().map(|v| 0.25 + f64::from(v.vr)).collect::<Vec<_>>());

    let slots = RealSlots::new(outputs.iter().copied()).expect("every Real output has a place");
    let values: Vec<f64> = outputs.iter().map(|v| v.get_real(&src).unwrap()).collect();
    let mut dst = PortData::default();
    assert!(slots.write(&mut dst, &values));
    dst.outputs.phase = src.outputs.phase;
    dst.outputs.failure = src.outputs.failure;
    assert_eq!(dst.outputs, src.outputs);
    assert!(RealSlots::new([variable_named("phase").unwrap()]).is_none(), "an Integer has no place");
}
