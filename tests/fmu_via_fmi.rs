//! The packaged FMU driven by the `fmi` crate (rust-fmi), the way a Rust master other than ours
//! would: every bad input of the FMU issue returns the stated status and logs a message naming
//! the problem; the FMU state replays bitwise; and a seeded random sequence of calls, legal and
//! illegal, never brings the host process down.
//!
//! Needs the built FMU (`cargo xtask fmu`; `cargo xtask test` builds it first).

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
fn instantiate(name: &str) -> Option<(Fmi2Import, InstanceCS)> {
    capture();
    let path = support::built_fmu(name)?;
    let import: Fmi2Import = fmi::import::from_path(&path).expect("the FMU unpacks");
    let instance = import.instantiate_cs(name, false, false).expect("fmi2Instantiate");
    Some((import, instance))
}

/// … and through initialization with the default parameters.
fn initialized(name: &str) -> Option<(Fmi2Import, InstanceCS)> {
    let (import, mut i) = instantiate(name)?;
    FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter initialization");
    Common::exit_initialization_mode(&mut i).expect("exit initialization");
    Some((import, i))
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
    let Some((_fmu, i)) = instantiate("step-before-init") else { return };
    assert_error(i.do_step(0.0, H, true), "step-before-init", &["fmi2DoStep"]);
}

#[test]
fn a_nan_input_is_refused_at_do_step_and_the_torques_stay_finite() {
    let Some((_fmu, mut i)) = initialized("nan-input") else { return };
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
        let Some((_fmu, i)) = initialized(name) else { return };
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
        let Some((_fmu, mut i)) = instantiate(name) else { return };
        FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter initialization");
        Common::set_real(&mut i, &[vr(var)], &[x]).expect("set in initialization mode");
        assert_error(Common::exit_initialization_mode(&mut i), name, &[needle]);
    }
}

#[test]
fn setting_an_output_or_a_fixed_parameter_after_initialization_is_refused() {
    let Some((_fmu, mut i)) = initialized("set-output") else { return };
    assert_error(Common::set_real(&mut i, &[vr("arm1.tau[1]")], &[1.0]), "set-output", &["arm1.tau[1]"]);
    let Some((_fmu, mut i)) = initialized("set-fixed") else { return };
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
    let Some((_fmu, mut i)) = initialized("fmu-state") else { return };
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

/// 3000 calls drawn from a seeded generator: lifecycle calls in any order, inputs that are
/// sometimes NaN or huge, steps at wrong times and sizes, state get/set, reset. Every call
/// returns a status (the process survives), and after `fmi2Reset` the instance works again.
#[test]
fn random_call_sequences_never_crash_the_host() {
    let Some((_fmu, mut i)) = instantiate("random-calls") else { return };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let inputs: Vec<u32> = controller_fmu::ports::variables()
        .iter()
        .filter(|v| v.causality() == controller_fmu::ports::Causality::Input)
        .map(|v| v.vr)
        .collect();
    let (mut t, mut ok, mut refused) = (0.0, 0, 0);
    let mut states = Vec::new();
    for _ in 0..3000 {
        let r: Result<(), Fmi2Error> = match rng.random_range(0..12) {
            0 => FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).map(drop),
            1 => Common::exit_initialization_mode(&mut i).map(drop),
            2 | 3 | 4 => {
                let h = [H, H, H, 0.0, -H, f64::NAN, 1e9][rng.random_range(0..7)];
                let at = if rng.random_bool(0.9) { t } else { t + 1.0 };
                let r = i.do_step(at, h, true).map(drop);
                if r.is_ok() {
                    t = at + h;
                }
                r
            }
            5 | 6 => {
                let x = [0.1, -0.3, 1e6, f64::NAN, f64::INFINITY][rng.random_range(0..5)];
                let v = inputs[rng.random_range(0..inputs.len())];
                Common::set_real(&mut i, &[v], &[x]).map(drop)
            }
            7 => {
                let mut out = [0.0; 3];
                Common::get_real(&mut i, &[vr("arm1.tau[1]"), vr("mass_estimate"), 9999], &mut out).map(drop)
            }
            8 => i.get_fmu_state().map(|s| states.push(s)),
            9 => match states.last() {
                Some(s) => i.set_fmu_state(s).ok().map(drop),
                None => Ok(()),
            },
            10 => Common::terminate(&mut i).map(drop),
            _ => {
                t = 0.0;
                Common::reset(&mut i).map(drop)
            }
        };
        if r.is_ok() { ok += 1 } else { refused += 1 }
    }
    logged("random-calls");
    assert!(ok > 300 && refused > 300, "both kinds happened: {ok} accepted, {refused} refused");
    Common::reset(&mut i).expect("fmi2Reset is always accepted");
    FmiInstance::enter_initialization_mode(&mut i, None, 0.0, None).expect("enter after reset");
    Common::exit_initialization_mode(&mut i).expect("exit after reset");
    let (_, tau) = run(&mut i, 0.0, 10);
    assert!(tau.iter().all(|x| x.is_finite()));
}
