//! [`FmuBackend`]: the controller as its FMI 2.0 Co-Simulation FMU, loaded from the `.fmu`.
//!
//! The archive is unpacked into a fresh temporary directory, `modelDescription.xml` is read
//! for the value references, types and causalities, and the shared library
//! `binaries/linux64/<modelIdentifier>.so` is opened with `dlopen` (the `libloading` crate;
//! the FMI functions are resolved by name). The values are found by name through the port
//! table ([`controller_fmu::ports`]): a parameter's value is read from the scenario's
//! [`Params`] by the same getter the FMU itself uses, an input's from [`Inputs`], so nothing
//! is listed here twice; only the outputs need writing back into [`Outputs`]
//! ([`set_output`]).

use std::ffi::{CStr, CString, c_char, c_void};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use controller_fmu::control::{Failure, Inputs, Outputs, Params, Phase};
use controller_fmu::fmi2::types::*;
use controller_fmu::ports::{Causality, PortData, variable_named};

use crate::master::ControllerBackend;

/// The default place of the FMU that `cargo xtask fmu` writes, relative to the workspace.
pub const DEFAULT_FMU: &str = "target/fmu/parcel_lift_controller.fmu";

/// The messages the FMU logged, oldest first.
#[derive(Default)]
struct Log(Mutex<Vec<String>>);

impl Log {
    /// Every message since the last call, one a line (empty if none).
    fn take(&self) -> String {
        let mut m = self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let text = m.join("\n");
        m.clear();
        text
    }
}

/// The logger, declared with the one argument the FMU passes after `"%s"`.
unsafe extern "C" fn logger(
    env: fmi2ComponentEnvironment,
    _name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    _format: fmi2String,
    message: *const c_char,
) {
    // SAFETY: `env` is the boxed `Log` of the backend, alive as long as the instance; the
    // FMU passes NUL-terminated strings and always the format "%s" with one string argument.
    unsafe {
        let log = &*env.cast::<Log>();
        let text = |p: *const c_char| if p.is_null() { String::new() } else { CStr::from_ptr(p).to_string_lossy().into_owned() };
        let line = format!("[{status:?} {}] {}", text(category), text(message));
        log.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner).push(line);
    }
}

type Instantiate = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
type FreeInstance = unsafe extern "C" fn(fmi2Component);
type SetupExperiment = unsafe extern "C" fn(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) -> fmi2Status;
type Plain = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
type SetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Real) -> fmi2Status;
type GetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Real) -> fmi2Status;
type SetInteger = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Integer) -> fmi2Status;
type GetInteger = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Integer) -> fmi2Status;
type SetBoolean = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Boolean) -> fmi2Status;
type DoStep = unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;

/// The FMI functions the backend calls, resolved from the library.
struct Functions {
    instantiate: Instantiate,
    free_instance: FreeInstance,
    setup_experiment: SetupExperiment,
    enter_initialization_mode: Plain,
    exit_initialization_mode: Plain,
    terminate: Plain,
    set_real: SetReal,
    get_real: GetReal,
    set_integer: SetInteger,
    get_integer: GetInteger,
    set_boolean: SetBoolean,
    do_step: DoStep,
}

impl Functions {
    fn resolve(lib: &libloading::Library) -> Result<Self> {
        fn sym<T: Copy>(lib: &libloading::Library, name: &str) -> Result<T> {
            // SAFETY: the FMI 2.0 standard fixes each function's signature; `T` is that type.
            unsafe { lib.get::<T>(name.as_bytes()).map(|s| *s).with_context(|| format!("the FMU's library has no {name}")) }
        }
        Ok(Self {
            instantiate: sym(lib, "fmi2Instantiate")?,
            free_instance: sym(lib, "fmi2FreeInstance")?,
            setup_experiment: sym(lib, "fmi2SetupExperiment")?,
            enter_initialization_mode: sym(lib, "fmi2EnterInitializationMode")?,
            exit_initialization_mode: sym(lib, "fmi2ExitInitializationMode")?,
            terminate: sym(lib, "fmi2Terminate")?,
            set_real: sym(lib, "fmi2SetReal")?,
            get_real: sym(lib, "fmi2GetReal")?,
            set_integer: sym(lib, "fmi2SetInteger")?,
            get_integer: sym(lib, "fmi2GetInteger")?,
            set_boolean: sym(lib, "fmi2SetBoolean")?,
            do_step: sym(lib, "fmi2DoStep")?,
        })
    }
}

/// One scalar variable of the model description.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarVariable {
    pub name: String,
    pub value_reference: u32,
    /// `parameter`, `input`, `output`, … as written.
    pub causality: String,
    /// `Real`, `Integer`, `Boolean`, `String` or `Enumeration`.
    pub type_name: String,
}

/// What the backend needs of `modelDescription.xml`.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelDescription {
    pub guid: String,
    pub model_identifier: String,
    pub variables: Vec<ScalarVariable>,
}

impl ModelDescription {
    /// Parse the parts of the description the backend uses.
    ///
    /// # Errors
    /// Malformed XML, no Co-Simulation element, a variable without name, value reference or type.
    pub fn parse(xml: &str) -> Result<Self> {
        let doc = roxmltree::Document::parse(xml).context("modelDescription.xml is not well-formed XML")?;
        let root = doc.root_element();
        let guid = root.attribute("guid").context("modelDescription.xml has no guid")?.to_string();
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .context("the FMU does not support Co-Simulation (no <CoSimulation> element)")?;
        let model_identifier = cs.attribute("modelIdentifier").context("<CoSimulation> has no modelIdentifier")?.to_string();
        let mut variables = Vec::new();
        if let Some(mv) = root.children().find(|n| n.has_tag_name("ModelVariables")) {
            for sv in mv.children().filter(|n| n.has_tag_name("ScalarVariable")) {
                let name = sv.attribute("name").context("a ScalarVariable has no name")?.to_string();
                let value_reference = sv
                    .attribute("valueReference")
                    .and_then(|v| v.parse().ok())
                    .with_context(|| format!("variable {name} has no valid valueReference"))?;
                let causality = sv.attribute("causality").unwrap_or("local").to_string();
                let type_name = sv
                    .children()
                    .find(|n| n.is_element())
                    .map(|n| n.tag_name().name().to_string())
                    .with_context(|| format!("variable {name} has no type element"))?;
                variables.push(ScalarVariable { name, value_reference, causality, type_name });
            }
        }
        Ok(Self { guid, model_identifier, variables })
    }
}

/// A directory removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<Self> {
        static N: AtomicUsize = AtomicUsize::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("parcel-lift-fmu-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Unzip `fmu` into `dir`.
fn unzip(fmu: &Path, dir: &Path) -> Result<()> {
    let file = std::fs::File::open(fmu).with_context(|| format!("cannot open {}", fmu.display()))?;
    let mut archive = zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip archive", fmu.display()))?;
    archive.extract(dir).with_context(|| format!("cannot unpack {} into {}", fmu.display(), dir.display()))
}

/// `file://` URI of `path`, percent-encoding what a URI path may not hold.
fn file_uri(path: &Path) -> String {
    let mut out = String::from("file://");
    for b in path.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Write output variable `name` (an FMU output of the port table) into `o`.
/// Returns `false` for a name that is not an output the backend knows.
fn set_output(o: &mut Outputs, name: &str, x: f64) -> bool {
    let (port, index) = match name.split_once('[') {
        Some((p, rest)) => match rest.strip_suffix(']').and_then(|i| i.parse::<usize>().ok()) {
            Some(i) if i >= 1 => (p, i - 1),
            _ => return false,
        },
        None => (name, 0),
    };
    let arm = |p: &str| match p.split_once('.') {
        Some(("arm1", rest)) => Some((0, rest.to_string())),
        Some(("arm2", rest)) => Some((1, rest.to_string())),
        _ => None,
    };
    let slot: Option<&mut f64> = match (port, arm(port)) {
        ("mass_estimate", _) => Some(&mut o.mass_estimate),
        ("force_internal", _) => Some(&mut o.force_internal),
        ("force_external", _) => Some(&mut o.force_external),
        ("slip", _) => Some(&mut o.slip),
        ("parcel.position_desired", _) => o.parcel_desired.get_mut(index),
        (_, Some((a, rest))) => match rest.as_str() {
            "tau" => o.tau[a].get_mut(index),
            "tau_feedforward" => o.tau_feedforward[a].get_mut(index),
            "tau_feedback" => o.tau_feedback[a].get_mut(index),
            "mass_estimate" => Some(&mut o.mass_estimate_arm[a]),
            "mass_estimate_joint" => o.mass_estimate_joint[a].get_mut(index),
            "force_desired" => Some(&mut o.force_desired[a]),
            "fingertip_position" => o.fingertip_position[a].get_mut(index),
            "pose_error" => o.pose_error[a].get_mut(index),
            "sigma_min" => Some(&mut o.sigma_min[a]),
            _ => None,
        },
        _ => None,
    };
    match slot {
        Some(s) => {
            *s = x;
            true
        }
        None => false,
    }
}

fn phase_from(code: i32) -> Result<Phase> {
    Phase::ALL.into_iter().find(|p| i32::from(p.code()) == code).ok_or_else(|| anyhow!("the FMU's phase {code} is not a phase"))
}

fn failure_from(code: i32) -> Result<Option<Failure>> {
    Ok(match code {
        0 => None,
        1 => Some(Failure::Dropped),
        2 => Some(Failure::Slipped),
        3 => Some(Failure::MissedTarget),
        4 => Some(Failure::Unstable),
        _ => bail!("the FMU's failure_code {code} is not a failure"),
    })
}

/// The controller FMU, instantiated and initialized with one scenario's parameters.
pub struct FmuBackend {
    f: Functions,
    c: fmi2Component,
    /// Boxed: the instance holds a pointer to it.
    log: Box<Log>,
    /// Input value references and, in the same order, the port-table names to read them by.
    input_vrs: Vec<fmi2ValueReference>,
    input_names: Vec<&'static controller_fmu::ports::Variable>,
    input_values: Vec<f64>,
    real_output_vrs: Vec<fmi2ValueReference>,
    real_output_names: Vec<String>,
    real_output_values: Vec<f64>,
    phase_vr: fmi2ValueReference,
    failure_vr: fmi2ValueReference,
    /// Dropped after the instance is freed (field order): the library, then the directory.
    _lib: libloading::Library,
    _dir: TempDir,
}

impl FmuBackend {
    /// Load the FMU at `path`, instantiate it and initialize it with `params`.
    ///
    /// # Errors
    /// If the file cannot be read or unpacked, the description or the library is unusable, or
    /// the FMU refuses a call (with the messages it logged).
    pub fn load(path: &Path, params: &Params) -> Result<Self> {
        let dir = TempDir::new()?;
        unzip(path, &dir.0)?;
        let xml_path = dir.0.join("modelDescription.xml");
        let xml = std::fs::read_to_string(&xml_path).with_context(|| format!("{} has no modelDescription.xml", path.display()))?;
        let md = ModelDescription::parse(&xml)?;
        let so = dir.0.join("binaries/linux64").join(format!("{}.so", md.model_identifier));
        // SAFETY: loading the FMU's library runs its initializers; an FMU is trusted code.
        let lib = unsafe { libloading::Library::new(&so) }.with_context(|| format!("cannot load {}", so.display()))?;
        let f = Functions::resolve(&lib)?;

        let log = Box::<Log>::default();
        type Fixed =
            unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, *const c_char);
        // SAFETY: on x86-64 System V a variadic call passes the fixed and the variadic pointer
        // arguments in the same registers as this six-argument function takes them (the FMU
        // always logs with "%s" and one string), which is how C masters and fmpy do it too.
        let variadic = unsafe {
            std::mem::transmute::<
                Fixed,
                unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...),
            >(logger)
        };
        let callbacks = fmi2CallbackFunctions {
            logger: Some(variadic),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            componentEnvironment: std::ptr::from_ref::<Log>(&log).cast_mut().cast::<c_void>(),
        };
        let name = CString::new("parcel_lift_controller")?;
        let guid = CString::new(md.guid.as_str())?;
        let location = CString::new(file_uri(&dir.0.join("resources")))?;
        // SAFETY: valid NUL-terminated strings and callbacks; the log outlives the instance.
        let c = unsafe {
            (f.instantiate)(name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), location.as_ptr(), &callbacks, fmi2False, fmi2False)
        };
        if c.is_null() {
            bail!("fmi2Instantiate failed: {}", log.take());
        }

        let mut backend = Self {
            f,
            c,
            log,
            input_vrs: Vec::new(),
            input_names: Vec::new(),
            input_values: Vec::new(),
            real_output_vrs: Vec::new(),
            real_output_names: Vec::new(),
            real_output_values: Vec::new(),
            phase_vr: u32::MAX,
            failure_vr: u32::MAX,
            _lib: lib,
            _dir: dir,
        };
        backend.check("fmi2SetupExperiment", |f, c| unsafe { (f.setup_experiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) })?;
        backend.check("fmi2EnterInitializationMode", |f, c| unsafe { (f.enter_initialization_mode)(c) })?;

        let data = PortData::new(*params);
        for v in &md.variables {
            let known = || {
                variable_named(&v.name).ok_or_else(|| anyhow!("the FMU's variable {} is not in this build's port table", v.name))
            };
            let vr = v.value_reference;
            match (v.causality.as_str(), v.type_name.as_str()) {
                ("parameter", "Real") => {
                    let x = known()?.get_real(&data).with_context(|| format!("{} is not a Real here", v.name))?;
                    backend.check(&format!("fmi2SetReal({})", v.name), |f, c| unsafe { (f.set_real)(c, &vr, 1, &x) })?;
                }
                ("parameter", "Integer") => {
                    let x = known()?.get_integer(&data).with_context(|| format!("{} is not an Integer here", v.name))?;
                    backend.check(&format!("fmi2SetInteger({})", v.name), |f, c| unsafe { (f.set_integer)(c, &vr, 1, &x) })?;
                }
                ("parameter", "Boolean") => {
                    let b = known()?.get_boolean(&data).with_context(|| format!("{} is not a Boolean here", v.name))?;
                    let x = if b { fmi2True } else { fmi2False };
                    backend.check(&format!("fmi2SetBoolean({})", v.name), |f, c| unsafe { (f.set_boolean)(c, &vr, 1, &x) })?;
                }
                ("input", "Real") => {
                    let var = known()?;
                    if var.causality() != Causality::Input {
                        bail!("the FMU's input {} is not an input here", v.name);
                    }
                    backend.input_vrs.push(vr);
                    backend.input_names.push(var);
                }
                ("output", "Real") => {
                    if !set_output(&mut Outputs::default(), &v.name, 0.0) {
                        bail!("the FMU's output {} has no place in Outputs", v.name);
                    }
                    backend.real_output_vrs.push(vr);
                    backend.real_output_names.push(v.name.clone());
                }
                ("output", "Integer") if v.name == "phase" => backend.phase_vr = vr,
                ("output", "Integer") if v.name == "failure_code" => backend.failure_vr = vr,
                (causality, ty) => bail!("the FMU's variable {} ({causality} {ty}) is not one the backend knows", v.name),
            }
        }
        if backend.phase_vr == u32::MAX || backend.failure_vr == u32::MAX {
            bail!("the FMU has no Integer outputs phase and failure_code");
        }
        backend.input_values = vec![0.0; backend.input_vrs.len()];
        backend.real_output_values = vec![0.0; backend.real_output_vrs.len()];
        backend.check("fmi2ExitInitializationMode", |f, c| unsafe { (f.exit_initialization_mode)(c) })?;
        Ok(backend)
    }

    /// Call `call`; anything but fmi2OK (or a warning) is an error with the FMU's log.
    fn check(&self, what: &str, call: impl FnOnce(&Functions, fmi2Component) -> fmi2Status) -> Result<()> {
        let status = call(&self.f, self.c);
        match status {
            fmi2Status::fmi2OK | fmi2Status::fmi2Warning => Ok(()),
            s => {
                let log = self.log.take();
                if log.is_empty() { bail!("{what} returned {s:?}") } else { bail!("{what} returned {s:?}: {log}") }
            }
        }
    }
}

impl ControllerBackend for FmuBackend {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        let data = PortData { params: Params::default(), inputs: *inputs, outputs: Outputs::default() };
        for (x, v) in self.input_values.iter_mut().zip(&self.input_names) {
            *x = v.get_real(&data).expect("inputs are Reals");
        }
        let (vrs, xs) = (&self.input_vrs, &self.input_values);
        // SAFETY: arrays of equal length; our live instance.
        self.check("fmi2SetReal(inputs)", |f, c| unsafe { (f.set_real)(c, vrs.as_ptr(), vrs.len(), xs.as_ptr()) })?;
        let t = inputs.time;
        self.check(&format!("fmi2DoStep(t = {t}, h = {h})"), |f, c| unsafe { (f.do_step)(c, t, h, fmi2True) })?;
        let vrs = &self.real_output_vrs;
        let mut values = std::mem::take(&mut self.real_output_values);
        // SAFETY: as above.
        let got = self.check("fmi2GetReal(outputs)", |f, c| unsafe { (f.get_real)(c, vrs.as_ptr(), vrs.len(), values.as_mut_ptr()) });
        for (name, x) in self.real_output_names.iter().zip(&values) {
            set_output(outputs, name, *x);
        }
        self.real_output_values = values;
        got?;
        let (mut phase, mut failure) = (0, 0);
        let (pv, fv) = (self.phase_vr, self.failure_vr);
        self.check("fmi2GetInteger(phase)", |f, c| unsafe { (f.get_integer)(c, &pv, 1, &mut phase) })?;
        self.check("fmi2GetInteger(failure_code)", |f, c| unsafe { (f.get_integer)(c, &fv, 1, &mut failure) })?;
        outputs.phase = phase_from(phase)?;
        outputs.failure = failure_from(failure)?;
        Ok(())
    }
}

impl Drop for FmuBackend {
    fn drop(&mut self) {
        // SAFETY: our live instance, terminated and freed once; the library is still loaded.
        unsafe {
            (self.f.terminate)(self.c);
            (self.f.free_instance)(self.c);
        }
    }
}

/// What a co-simulation master outside this program (`examples/python/cosim_mujoco.py`) needs
/// to run `scenario` as `run_episode` does, as JSON: every FMU parameter's value by variable name
/// (from the port table, so a Real round-trips exactly), the communication step, the number of
/// steps after the first (`run_episode` takes `steps + 1` samples) and the physics timestep.
pub fn cosim_json(scenario: &crate::master::Scenario) -> String {
    use controller_fmu::ports::{Access, variables};
    let d = PortData::new(scenario.controller);
    let mut parameters = serde_json::Map::new();
    for v in variables().iter().filter(|v| v.causality() == Causality::Parameter) {
        let value = match v.port.access {
            Access::Real { get, .. } => serde_json::json!(get(&d, v.index)),
            Access::Integer { get, .. } => serde_json::json!(get(&d, v.index)),
            Access::Boolean { get, .. } => serde_json::json!(get(&d, v.index)),
        };
        parameters.insert(v.name.clone(), value);
    }
    let h = scenario.controller.control_step;
    let doc = serde_json::json!({
        "control_step": h,
        "steps": (scenario.duration() / h).ceil() as usize,
        "timestep": scenario.scene.timestep,
        "parameters": parameters,
    });
    serde_json::to_string_pretty(&doc).expect("JSON of numbers") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller_fmu::ports::variables;

    #[test]
    fn every_output_of_the_port_table_has_a_place_in_outputs() {
        for v in variables().iter().filter(|v| v.causality() == Causality::Output) {
            if v.port.access.type_name() == "Real" {
                let mut o = Outputs::default();
                assert!(set_output(&mut o, &v.name, 1.5), "{}", v.name);
                // The port table's getter reads back what was written: the same field.
                let d = PortData { params: Params::default(), inputs: Inputs::default(), outputs: o };
                assert_eq!(v.get_real(&d), Some(1.5), "{}", v.name);
            }
        }
        assert!(!set_output(&mut Outputs::default(), "arm3.tau[1]", 0.0));
        assert!(!set_output(&mut Outputs::default(), "arm1.tau[8]", 0.0));
    }

    #[test]
    fn file_uri_percent_encodes() {
        assert_eq!(file_uri(Path::new("/tmp/a b/resources")), "file:///tmp/a%20b/resources");
    }
}
