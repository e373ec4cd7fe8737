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
