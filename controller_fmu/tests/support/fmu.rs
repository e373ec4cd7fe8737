//! Drives the FMU through its exported C functions, from Rust: an instance with a logger that
//! collects the messages, a resource directory holding the URDF, and helpers by variable name.
//! Include with `#[path = "support/fmu.rs"] mod fmu;`.
#![allow(dead_code)]

use std::ffi::{CStr, CString, c_char, c_void};
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use controller_fmu::fmi2::*;
use controller_fmu::ports::{Causality, variable_named, variables};

/// The messages an instance logged: status, category, text.
#[derive(Default)]
pub struct Log(pub Mutex<Vec<(fmi2Status, String, String)>>);

impl Log {
    pub fn text(&self) -> String {
        self.0.lock().unwrap().iter().map(|(s, c, m)| format!("[{s:?} {c}] {m}\n")).collect()
    }
    pub fn clear(&self) {
        self.0.lock().unwrap().clear();
    }
    pub fn contains(&self, needle: &str) -> bool {
        self.0.lock().unwrap().iter().any(|(_, _, m)| m.contains(needle))
    }
}

/// The logger, declared with the one argument the FMU passes after "%s".
unsafe extern "C" fn logger(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    message: *const c_char,
) {
    // SAFETY: `env` is the `Log` the test passed as componentEnvironment, alive while the
    // instance is; the strings are NUL-terminated (the FMU's contract).
    unsafe {
        assert_eq!(CStr::from_ptr(format).to_str().unwrap(), "%s");
        let log = &*env.cast::<Log>();
        let category = CStr::from_ptr(category).to_string_lossy().into_owned();
        let message = CStr::from_ptr(message).to_string_lossy().into_owned();
        log.0.lock().unwrap().push((status, category, message));
    }
}

pub fn callbacks(log: &Log) -> fmi2CallbackFunctions {
    type Fixed = unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, *const c_char);
    // SAFETY: on x86-64 System V (and AArch64 Linux) a variadic call passes the fixed and the
    // variadic pointer arguments in the same registers as this six-argument function takes
    // them, which is how C masters (and fmpy's ctypes logger) implement the logger too.
    let variadic = unsafe { std::mem::transmute::<Fixed, unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...)>(logger) };
    fmi2CallbackFunctions {
        logger: Some(variadic),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::from_ref(log).cast_mut().cast::<c_void>(),
    }
}

static DIRS: AtomicUsize = AtomicUsize::new(0);

/// A fresh directory with a space in its name (to exercise percent-decoding), holding
/// `resources/` with `urdf` as `iiwa14.urdf` if given. Returns (resources dir, file URI).
pub fn resources(urdf: Option<&str>) -> (PathBuf, String) {
    let n = DIRS.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("fmi2 test {}-{n}", std::process::id())).join("resources");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    if let Some(text) = urdf {
        std::fs::write(dir.join("iiwa14.urdf"), text).unwrap();
    }
    let uri = format!("file://{}", dir.display()).replace(' ', "%20");
    (dir, uri)
}

pub fn iiwa_urdf() -> String {
    std::fs::read_to_string(controller_fmu::model::iiwa14_urdf_path()).unwrap()
}

/// One instance and its log (boxed: the instance keeps a pointer to it).
pub struct Fmu {
    pub c: fmi2Component,
    pub log: Box<Log>,
}

impl Drop for Fmu {
    fn drop(&mut self) {
        // SAFETY: `c` is null or our live instance, freed once.
        unsafe { fmi2FreeInstance(self.c) };
    }
}

/// `fmi2Instantiate` with the given GUID, type and resource location.
pub fn instantiate_with(guid: &str, fmu_type: fmi2Type, location: Option<&str>, log: Box<Log>) -> Fmu {
    let name = CString::new("controller").unwrap();
    let guid = CString::new(guid).unwrap();
    let location = location.map(|l| CString::new(l).unwrap());
    let functions = callbacks(&log);
    // SAFETY: valid strings and callbacks; the log outlives the instance (owned by `Fmu`).
    let c = unsafe {
        fmi2Instantiate(
            name.as_ptr(),
            fmu_type,
            guid.as_ptr(),
            location.as_ref().map_or(std::ptr::null(), |l| l.as_ptr()),
            &functions,
            fmi2False,
            fmi2True,
        )
    };
    Fmu { c, log }
}

/// A Co-Simulation instance with the right GUID and a resource directory holding the URDF.
pub fn instantiate() -> Fmu {
    let (_, uri) = resources(Some(&iiwa_urdf()));
    let fmu = instantiate_with(guid(), fmi2CoSimulation, Some(&uri), Box::default());
    assert!(!fmu.c.is_null(), "instantiate: {}", fmu.log.text());
    fmu
}

pub fn vr(name: &str) -> fmi2ValueReference {
    variable_named(name).unwrap_or_else(|| panic!("no variable {name}")).vr
}

/// Value references of every Real output, in order.
pub fn real_outputs() -> Vec<fmi2ValueReference> {
    variables().iter().filter(|v| v.causality() == Causality::Output && v.port.access.type_name() == "Real").map(|v| v.vr).collect()
}

impl Fmu {
    pub fn set_real(&self, name: &str, x: f64) -> fmi2Status {
        // SAFETY: one value reference and one value.
        unsafe { fmi2SetReal(self.c, &vr(name), 1, &x) }
    }
    pub fn set_integer(&self, name: &str, x: i32) -> fmi2Status {
        // SAFETY: as above.
        unsafe { fmi2SetInteger(self.c, &vr(name), 1, &x) }
    }
    pub fn set_boolean(&self, name: &str, x: bool) -> fmi2Status {
        let x = if x { fmi2True } else { fmi2False };
        // SAFETY: as above.
        unsafe { fmi2SetBoolean(self.c, &vr(name), 1, &x) }
    }
    pub fn get_real(&self, name: &str) -> f64 {
        let mut x = f64::NAN;
        // SAFETY: as above.
        let s = unsafe { fmi2GetReal(self.c, &vr(name), 1, &mut x) };
        assert_eq!(s, fmi2Status::fmi2OK, "GetReal {name}: {}", self.log.text());
        x
    }
    pub fn get_integer(&self, name: &str) -> i32 {
        let mut x = -1;
        // SAFETY: as above.
        let s = unsafe { fmi2GetInteger(self.c, &vr(name), 1, &mut x) };
        assert_eq!(s, fmi2Status::fmi2OK, "GetInteger {name}: {}", self.log.text());
        x
    }
    pub fn reals(&self, vrs: &[fmi2ValueReference]) -> Vec<f64> {
        let mut out = vec![f64::NAN; vrs.len()];
        // SAFETY: arrays of vrs.len() elements.
        let s = unsafe { fmi2GetReal(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        assert_eq!(s, fmi2Status::fmi2OK, "{}", self.log.text());
        out
    }
    pub fn setup(&self) -> fmi2Status {
        // SAFETY: plain values.
        unsafe { fmi2SetupExperiment(self.c, fmi2False, 0.0, 0.0, fmi2False, 0.0) }
    }
    pub fn enter(&self) -> fmi2Status {
        // SAFETY: our instance.
        unsafe { fmi2EnterInitializationMode(self.c) }
    }
    pub fn exit(&self) -> fmi2Status {
        // SAFETY: our instance.
        unsafe { fmi2ExitInitializationMode(self.c) }
    }
    /// Setup, enter and exit initialization, asserting success.
    pub fn initialize(&self) {
        assert_eq!(self.setup(), fmi2Status::fmi2OK, "{}", self.log.text());
        assert_eq!(self.enter(), fmi2Status::fmi2OK, "{}", self.log.text());
        assert_eq!(self.exit(), fmi2Status::fmi2OK, "{}", self.log.text());
    }
    pub fn do_step(&self, t: f64, h: f64) -> fmi2Status {
        // SAFETY: our instance.
        unsafe { fmi2DoStep(self.c, t, h, fmi2True) }
    }
    pub fn reset(&self) -> fmi2Status {
        // SAFETY: our instance.
        unsafe { fmi2Reset(self.c) }
    }
}

pub const H: f64 = 1.0 / 240.0;

/// Deterministic, time-varying plant measurements: the arms near an elbow-up pose, swaying.
pub fn set_inputs(fmu: &Fmu, t: f64) {
    let base = [0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0];
    let mut vrs = Vec::new();
    let mut xs = Vec::new();
    for arm in 1..=2 {
        for (j, q) in base.iter().enumerate() {
            let phase = (arm * 7 + j) as f64;
            vrs.push(vr(&format!("arm{arm}.q[{}]", j + 1)));
            xs.push(q + 0.05 * (2.0 * t + phase).sin());
            vrs.push(vr(&format!("arm{arm}.qd[{}]", j + 1)));
            xs.push(0.1 * (2.0 * t + phase).cos());
        }
        vrs.push(vr(&format!("arm{arm}.normal_force")));
        xs.push(if t > 3.0 { 40.0 } else { 0.0 });
    }
    // SAFETY: arrays of equal length.
    let s = unsafe { fmi2SetReal(fmu.c, vrs.as_ptr(), vrs.len(), xs.as_ptr()) };
    assert_eq!(s, fmi2Status::fmi2OK, "{}", fmu.log.text());
}

/// Steps from `from` to `to` (step counts), returning every Real output after each step.
pub fn run(fmu: &Fmu, from: usize, to: usize) -> Vec<Vec<f64>> {
    let outputs = real_outputs();
    (from..to)
        .map(|k| {
            let t = k as f64 * H;
            set_inputs(fmu, t);
            assert_eq!(fmu.do_step(t, H), fmi2Status::fmi2OK, "step at {t}: {}", fmu.log.text());
            fmu.reals(&outputs)
        })
        .collect()
}

/// Bitwise equality of two runs (NaN included).
pub fn same_bits(a: &[Vec<f64>], b: &[Vec<f64>]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()))
}
