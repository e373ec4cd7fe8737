//! The FMI 3.0 shell through its exported C functions: the same outputs as the FMI 2.0 shell
//! bit for bit, array getters and setters, call order, bad inputs, resources, the
//! instantiation token, FMU state, and the model description against the port table.

#[path = "support/fmu.rs"]
mod fmu2;

use std::ffi::{CStr, CString, c_void};
use std::sync::Mutex;

use controller_fmu::fmi3::description::{TIME_VR, value_reference};
use controller_fmu::fmi3::*;
use controller_fmu::ports::{Access, Causality, PORTS, Shape, variables};
use fmi3Status::{fmi3Error, fmi3OK};

#[derive(Default)]
struct Log(Mutex<Vec<(fmi3Status, String, String)>>);

impl Log {
    fn text(&self) -> String {
        self.0.lock().unwrap().iter().map(|(s, c, m)| format!("[{s:?} {c}] {m}\n")).collect()
    }
    fn contains(&self, needle: &str) -> bool {
        self.0.lock().unwrap().iter().any(|(_, _, m)| m.contains(needle))
    }
}

unsafe extern "C" fn logger(env: fmi3InstanceEnvironment, status: fmi3Status, category: fmi3String, message: fmi3String) {
    // SAFETY: `env` is the test's `Log`, alive while the instance is; the strings are
    // NUL-terminated (the FMU's contract).
    unsafe {
        let log = &*env.cast::<Log>();
        let category = CStr::from_ptr(category).to_string_lossy().into_owned();
        let message = CStr::from_ptr(message).to_string_lossy().into_owned();
        log.0.lock().unwrap().push((status, category, message));
    }
}

struct Fmu {
    c: fmi3Instance,
    log: Box<Log>,
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: null or our live instance, freed once.
        unsafe { fmi3FreeInstance(self.c) };
    }
}

fn instantiate_with(token: &str, resources: Option<&str>, event_mode: bool) -> Fmu {
    let log: Box<Log> = Box::default();
    let name = CString::new("controller").unwrap();
    let token = CString::new(token).unwrap();
    let resources = resources.map(|r| CString::new(r).unwrap());
    // SAFETY: valid strings and callback; the log outlives the instance (owned by `Fmu`).
    let c = unsafe {
        fmi3InstantiateCoSimulation(
            name.as_ptr(),
            token.as_ptr(),
            resources.as_ref().map_or(std::ptr::null(), |r| r.as_ptr()),
            0,
            1,
            u8::from(event_mode),
            0,
            std::ptr::null(),
            0,
            std::ptr::from_ref(&*log).cast_mut().cast::<c_void>(),
            Some(logger),
            None,
        )
    };
    Fmu { c, log }
}

/// An instance whose resource directory holds the URDF (FMI 3.0: a native path, trailing `/`).
fn instantiate() -> Fmu {
    let (dir, _) = fmu2::resources(Some(&fmu2::iiwa_urdf()));
    let f = instantiate_with(instantiation_token(), Some(&format!("{}/", dir.display())), false);
    assert!(!f.c.is_null(), "instantiate: {}", f.log.text());
    f
}

fn vr(port: &str) -> u32 {
    value_reference(port).unwrap_or_else(|| panic!("no port {port}"))
}

impl Fmu {
    fn initialize(&self) {
        // SAFETY: our instance.
        unsafe {
            assert_eq!(fmi3EnterInitializationMode(self.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK, "{}", self.log.text());
            assert_eq!(fmi3ExitInitializationMode(self.c), fmi3OK, "{}", self.log.text());
        }
    }
    fn set_f64(&self, vrs: &[u32], values: &[f64]) -> fmi3Status {
        // SAFETY: arrays of the given lengths.
        unsafe { fmi3SetFloat64(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr(), values.len()) }
    }
    fn get_f64(&self, vrs: &[u32], n: usize) -> (fmi3Status, Vec<f64>) {
        let mut out = vec![f64::NAN; n];
        // SAFETY: arrays of the given lengths.
        let s = unsafe { fmi3GetFloat64(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr(), n) };
        (s, out)
    }
    fn do_step(&self, t: f64, h: f64) -> fmi3Status {
        let (mut event, mut terminate, mut early, mut last) = (1u8, 1u8, 1u8, f64::NAN);
        // SAFETY: our instance, writable out-values.
        let s = unsafe { fmi3DoStep(self.c, t, h, 1, &mut event, &mut terminate, &mut early, &mut last) };
        if s == fmi3OK {
            assert_eq!((event, terminate, early), (0, 0, 0));
            assert_eq!(last, t + h);
        }
        s
    }
    /// The inputs of `fmu2::set_inputs` at `t`, through the array setters (one call for all).
    fn set_inputs(&self, t: f64) {
        let base = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0];
        let mut vrs = Vec::new();
        let mut xs = Vec::new();
        for arm in 1..=2 {
            vrs.push(vr(&format!("arm{arm}.q")));
            xs.extend(base.iter().enumerate().map(|(j, q)| q + 0.05 * (2.0 * t + (arm * 7 + j) as f64).sin()));
            vrs.push(vr(&format!("arm{arm}.qd")));
            xs.extend((0..7).map(|j| 0.1 * (2.0 * t + (arm * 7 + j) as f64).cos()));
        }
        for arm in 1..=2 {
            vrs.push(vr(&format!("arm{arm}.normal_force")));
            xs.push(if t > 3.0 { 40.0 } else { 0.0 });
        }
        assert_eq!(self.set_f64(&vrs, &xs), fmi3OK, "{}", self.log.text());
    }
    /// Every Float64 output, flattened in port order.
    fn real_outputs(&self) -> Vec<f64> {
        let (vrs, n) = real_output_ports();
        let (s, out) = self.get_f64(&vrs, n);
        assert_eq!(s, fmi3OK, "{}", self.log.text());
        out
    }
}

fn real_output_ports() -> (Vec<u32>, usize) {
    let ports: Vec<_> = PORTS.iter().filter(|p| p.causality == Causality::Output && matches!(p.access, Access::Real { .. })).collect();
    (ports.iter().map(|p| vr(p.name)).collect(), ports.iter().map(|p| p.shape.count()).sum())
}

fn run3(f: &Fmu, from: usize, to: usize) -> Vec<Vec<f64>> {
    (from..to)
        .map(|k| {
            let t = k as f64 * fmu2::H;
            f.set_inputs(t);
            assert_eq!(f.do_step(t, fmu2::H), fmi3OK, "step at {t}: {}", f.log.text());
            f.real_outputs()
        })
        .collect()
}

#[test]
fn the_fmi3_shell_computes_what_the_fmi2_shell_computes_bit_for_bit() {
    let f2 = fmu2::instantiate();
    f2.initialize();
    let two = fmu2::run(&f2, 0, 300);
    let f3 = instantiate();
    f3.initialize();
    let three = run3(&f3, 0, 300);
    // FMI 2.0 lists the Real outputs in value-reference order, which is port order flattened.
    assert!(fmu2::same_bits(&two, &three));
    assert!(two.last().unwrap().iter().any(|x| *x != 0.0 && x.is_finite()), "the controller produced torques");
}

#[test]
fn array_getters_and_setters_check_types_counts_and_causality() {
    let f = instantiate();
    // Parameters may be set before initialization: an array parameter in one call.
    let kp = [1.0, 2.0, 3.0, 400.0, 500.0, 600.0];
    assert_eq!(f.set_f64(&[vr("hybrid.kp")], &kp), fmi3OK, "{}", f.log.text());
    // A wrong count is refused and names both counts.
    assert_eq!(f.set_f64(&[vr("hybrid.kp")], &kp[..5]), fmi3Error);
    assert!(f.log.contains("nValues = 5, but the 1 value references hold 6 values"), "{}", f.log.text());
    // Getting before initialization is out of order.
    assert_eq!(f.get_f64(&[vr("hybrid.kp")], 6).0, fmi3Error);
    assert!(f.log.contains("fmi3GetFloat64: not allowed in state Instantiated"), "{}", f.log.text());
    f.initialize();
    let (s, back) = f.get_f64(&[vr("hybrid.kp"), TIME_VR], 7);
    assert_eq!(s, fmi3OK);
    assert_eq!(back, [&kp[..], &[0.0]].concat());
    // SAFETY: our instance.
    assert_eq!(unsafe { controller_fmu::fmi3::controller_params(f.c) }.unwrap().hybrid.kp, kp);
    // Fixed parameter after initialization, an output, time, a wrong type.
    assert_eq!(f.set_f64(&[vr("hybrid.kp")], &kp), fmi3Error);
    assert!(f.log.contains("hybrid.kp (value reference"), "{}", f.log.text());
    assert!(f.log.contains("is a fixed parameter: it cannot be set in state Step Mode"));
    assert_eq!(f.set_f64(&[vr("arm1.tau")], &[0.0; 7]), fmi3Error);
    assert!(f.log.contains("arm1.tau (value reference"));
    assert_eq!(f.set_f64(&[TIME_VR], &[1.0]), fmi3Error);
    assert!(f.log.contains("time (value reference 0) is the independent variable"));
    assert_eq!(f.get_f64(&[vr("phase")], 1).0, fmi3Error);
    assert!(f.log.contains(&format!("value reference {} is not a Float64 variable", vr("phase"))));
    // Int32 and Boolean.
    let mut phase = -1;
    // SAFETY: one value reference, one value.
    assert_eq!(unsafe { fmi3GetInt32(f.c, &vr("phase"), 1, &mut phase, 1) }, fmi3OK);
    assert_eq!(phase, 0);
    let mut joints = [9u8; 7];
    // SAFETY: one value reference, seven values.
    assert_eq!(unsafe { fmi3GetBoolean(f.c, &vr("estimator.joints"), 1, joints.as_mut_ptr(), 7) }, fmi3OK);
    assert!(joints.iter().all(|&b| b <= 1), "{joints:?}");
    // A type this FMU has none of: OK for nothing, an error for a value reference.
    let mut x = 0.0f32;
    // SAFETY: as above.
    unsafe {
        assert_eq!(fmi3GetFloat32(f.c, std::ptr::null(), 0, &mut x, 0), fmi3OK);
        assert_eq!(fmi3GetFloat32(f.c, &vr("arm1.q"), 1, &mut x, 1), fmi3Error);
    }
    assert!(f.log.contains("is not a Float32 variable (this FMU has none)"));
    // Every error went to logStatusError.
    assert!(f.log.0.lock().unwrap().iter().all(|(s, c, _)| *s == fmi3Error && c == "logStatusError"));
}

#[test]
fn calls_out_of_order_bad_steps_and_nan_inputs_are_errors() {
    let f = instantiate();
    assert_eq!(f.do_step(0.0, fmu2::H), fmi3Error);
    assert!(f.log.contains("fmi3DoStep: not allowed in state Instantiated"), "{}", f.log.text());
    f.initialize();
    assert_eq!(f.do_step(0.5, fmu2::H), fmi3Error);
    assert!(f.log.contains("currentCommunicationPoint = 0.5 does not match"));
    assert_eq!(f.do_step(0.0, -1.0), fmi3Error);
    assert!(f.log.contains("communicationStepSize = -1 must be finite and > 0"));
    run3(&f, 0, 5);
    let t = 5.0 * fmu2::H;
    assert_eq!(f.set_f64(&[vr("arm2.qd")], &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0]), fmi3OK);
    assert_eq!(f.do_step(t, fmu2::H), fmi3Error);
    assert!(f.log.contains(&format!("input arm2.qd[3] = NaN is not finite at t = {t}")), "{}", f.log.text());
    assert_eq!(f.do_step(t, fmu2::H), fmi3Error);
    assert!(f.log.contains("fmi3DoStep: not allowed in state Error"));
    // SAFETY: our instance.
    unsafe {
        assert_eq!(fmi3Reset(f.c), fmi3OK);
    }
    f.initialize();
    assert_eq!(run3(&f, 0, 3).len(), 3);
    // Features this FMU does not have.
    // SAFETY: our instance.
    unsafe {
        assert_eq!(fmi3EnterEventMode(f.c), fmi3Error);
        assert_eq!(fmi3Terminate(f.c), fmi3OK);
    }
    assert!(f.log.contains("fmi3EnterEventMode: not supported by this FMU"));
    assert_eq!(f.do_step(3.0 * fmu2::H, fmu2::H), fmi3Error);
}

#[test]
fn a_bad_parameter_is_refused_at_exit_initialization_naming_the_variable() {
    let f = instantiate();
    assert_eq!(f.set_f64(&[vr("trajectory.duration")], &[-1.0]), fmi3OK);
    // SAFETY: our instance.
    unsafe {
        assert_eq!(fmi3EnterInitializationMode(f.c, 0, 0.0, 0.0, 0, 0.0), fmi3OK);
        assert_eq!(fmi3ExitInitializationMode(f.c), fmi3Error);
    }
    assert!(f.log.contains("fmi3ExitInitializationMode: parameter trajectory.duration = -1"), "{}", f.log.text());
    let code = 7;
    // SAFETY: one value reference, one value; an enum code out of range.
    assert_eq!(unsafe { fmi3SetInt32(f.c, &vr("chain"), 1, &code, 1) }, fmi3Error);
}

#[test]
fn token_resources_and_event_mode_are_checked_at_instantiation() {
    let (dir, _) = fmu2::resources(Some(&fmu2::iiwa_urdf()));
    let path = format!("{}/", dir.display());
    let f = instantiate_with("{00000000-0000-0000-0000-000000000000}", Some(&path), false);
    assert!(f.c.is_null());
    assert!(f.log.contains("instantiationToken {00000000-0000-0000-0000-000000000000} does not match"), "{}", f.log.text());
    let (empty, _) = fmu2::resources(None);
    let f = instantiate_with(instantiation_token(), Some(&format!("{}/", empty.display())), false);
    assert!(f.c.is_null());
    assert!(f.log.contains("cannot read") && f.log.contains("iiwa14.urdf"), "{}", f.log.text());
    let f = instantiate_with(instantiation_token(), Some(&path), true);
    assert!(f.c.is_null());
    assert!(f.log.contains("eventModeUsed = true, but this FMU has no event mode"));
    let f = instantiate_with(instantiation_token(), None, false);
    assert!(!f.c.is_null());
    assert!(f.log.contains("resourcePath is NULL: using the embedded iiwa14.urdf"));
}

#[test]
fn fmu_state_get_set_and_serialize_replay_bit_for_bit() {
    let f = instantiate();
    f.initialize();
    run3(&f, 0, 200);
    let mut state: fmi3FMUState = std::ptr::null_mut();
    // SAFETY: our instance and a state pointer we own.
    unsafe { assert_eq!(fmi3GetFMUState(f.c, &mut state), fmi3OK) };
    let first = run3(&f, 200, 300);
    // SAFETY: as above.
    unsafe { assert_eq!(fmi3SetFMUState(f.c, state), fmi3OK) };
    assert!(fmu2::same_bits(&first, &run3(&f, 200, 300)));
    let mut size = 0;
    // SAFETY: as above.
    unsafe { assert_eq!(fmi3SerializedFMUStateSize(f.c, state, &mut size), fmi3OK) };
    let mut bytes = vec![0u8; size];
    // SAFETY: `bytes` holds `size` bytes.
    unsafe { assert_eq!(fmi3SerializeFMUState(f.c, state, bytes.as_mut_ptr(), size), fmi3OK) };
    // A fresh instance, restored from the bytes, continues identically.
    let g = instantiate();
    let mut restored: fmi3FMUState = std::ptr::null_mut();
    // SAFETY: `bytes` holds `size` bytes; the states are ours.
    unsafe {
        assert_eq!(fmi3DeserializeFMUState(g.c, bytes.as_ptr(), size, &mut restored), fmi3OK);
        assert_eq!(fmi3SetFMUState(g.c, restored), fmi3OK);
    }
    assert!(fmu2::same_bits(&first, &run3(&g, 200, 300)));
    // Garbage is refused with a message.
    let mut junk: fmi3FMUState = std::ptr::null_mut();
    // SAFETY: three bytes.
    unsafe { assert_eq!(fmi3DeserializeFMUState(g.c, b"{x}".as_ptr(), 3, &mut junk), fmi3Error) };
    assert!(g.log.contains("not a serialized parcel_lift_controller.fmi3.fmustate"), "{}", g.log.text());
    // SAFETY: the states are ours, freed once.
    unsafe {
        assert_eq!(fmi3FreeFMUState(f.c, &mut state), fmi3OK);
        assert_eq!(fmi3FreeFMUState(g.c, &mut restored), fmi3OK);
    }
    assert!(state.is_null() && restored.is_null());
}

#[test]
fn a_panic_is_an_error_and_only_reset_is_accepted_after() {
    let f = instantiate();
    f.initialize();
    // SAFETY: our instance.
    assert_eq!(unsafe { controller_fmu::fmi3::exports::panic_inside_guard_for_tests(f.c) }, fmi3Error);
    assert!(f.log.contains("internal error (deliberate test panic)"), "{}", f.log.text());
    assert_eq!(f.do_step(0.0, fmu2::H), fmi3Error);
    // SAFETY: our instance.
    assert_eq!(unsafe { fmi3Reset(f.c) }, fmi3OK);
    f.initialize();
    assert_eq!(f.do_step(0.0, fmu2::H), fmi3OK);
}

#[test]
fn the_model_description_has_one_variable_per_port_with_its_dimension() {
    let xml = model_description();
    assert!(xml.contains(r#"fmiVersion="3.0""#));
    assert!(xml.contains(&format!(r#"instantiationToken="{}""#, instantiation_token())));
    assert!(xml.contains(r#"canGetAndSetFMUState="true" canSerializeFMUState="true""#));
    assert!(xml.contains(r#"<Float64 name="time" valueReference="0" causality="independent""#));
    for (k, port) in PORTS.iter().enumerate() {
        let needle = format!(r#"name="{}" valueReference="{}""#, port.name, k + 1);
        let at = xml.find(&needle).unwrap_or_else(|| panic!("{needle} missing"));
        assert_eq!(xml.matches(&format!(r#"name="{}""#, port.name)).count(), 1, "{}", port.name);
        let element = &xml[at..at + xml[at..].find("\n    <").unwrap_or(xml.len() - at)];
        match port.shape {
            Shape::Scalar => assert!(!element.contains("<Dimension"), "{element}"),
            Shape::Array(e) => assert!(element.contains(&format!(r#"<Dimension start="{}"/>"#, e.len())), "{element}"),
        }
    }
    // The FMI 2.0 scalars are exactly the FMI 3.0 arrays' elements.
    let n: usize = PORTS.iter().map(|p| p.shape.count()).sum();
    assert_eq!(n, variables().len());
    let outputs = PORTS.iter().filter(|p| p.causality == Causality::Output).count();
    assert_eq!(xml.matches("<Output valueReference=").count(), outputs);
}
