//! [`FmuBackend`]: the controller as its FMI 2.0 Co-Simulation FMU, loaded from the `.fmu`
//! with the `fmi` crate (rust-fmi).
//!
//! `fmi` unpacks the archive into a temporary directory, parses `modelDescription.xml` and opens
//! `binaries/linux64/<modelIdentifier>.so`. The values are found by name through the port table
//! ([`controller_fmu::ports`]): a parameter's value is read from the scenario's [`Params`] by
//! the same getter the FMU itself uses, an input's from [`Inputs`], and the outputs are written
//! back into [`Outputs`] by the table's setters, so nothing is listed here twice.
//!
//! The FMU's log reaches us through `fmi`'s logger, which forwards every message to the `log`
//! crate with the instance name as the record's target; [`LogRouter`] hands each instance's
//! messages to that instance, so an error carries the FMU's own explanation.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

use anyhow::{Context, Result, anyhow, bail};
use controller_fmu::control::{Controller, Inputs, Outputs, Params};
use controller_fmu::ports::{Causality, PortData, RealSlots, Variable, variable_named};
use fmi::fmi2::Fmi2Error;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, FmuState, InstanceCS};
use fmi::schema::fmi2::{Causality as XmlCausality, ScalarVariableElement};
use fmi::traits::{FmiImport, FmiInstance, FmiStatus};

use crate::master::ControllerBackend;

/// The default place of the FMU that `cargo xtask fmu` writes, relative to the workspace.
pub const DEFAULT_FMU: &str = "target/fmu/parcel_lift_controller.fmu";

/// The environment variable that names the FMU when `--fmu` is not given.
pub const FMU_ENV: &str = "PARCEL_LIFT_FMU";

/// Where to look for the FMU without `--fmu` or [`FMU_ENV`], in order: the checkout's
/// [`DEFAULT_FMU`] under the working directory, `<exe dir>/../fmu/` (the binary in
/// `target/release/` beside `target/fmu/`), and beside the binary (an installed copy).
pub fn fmu_candidates(cwd: &Path, exe: Option<&Path>) -> Vec<PathBuf> {
    let file = "parcel_lift_controller.fmu";
    let mut places = vec![cwd.join(DEFAULT_FMU)];
    if let Some(dir) = exe.and_then(Path::parent) {
        places.push(dir.join("..").join("fmu").join(file));
        places.push(dir.join(file));
    }
    places
}

/// The FMU to load: `explicit` (`--fmu`) if given, else [`FMU_ENV`] if set, else the first of
/// [`fmu_candidates`] that is a file.
///
/// # Errors
/// An [`InputError`](crate::error::InputError) naming every place it looked.
pub fn locate_fmu(explicit: Option<&Path>) -> Result<PathBuf> {
    let env = std::env::var_os(FMU_ENV);
    let cwd = std::env::current_dir().unwrap_or_default();
    let exe = std::env::current_exe().ok();
    locate_fmu_in(explicit, env.as_deref().map(Path::new), &cwd, exe.as_deref())
}

/// [`locate_fmu`] with its environment given.
///
/// # Errors
/// As [`locate_fmu`].
pub fn locate_fmu_in(explicit: Option<&Path>, env: Option<&Path>, cwd: &Path, exe: Option<&Path>) -> Result<PathBuf> {
    let missing = |what: String| -> anyhow::Error {
        crate::error::InputError(format!("{what}: build it with `cargo xtask fmu`, or pass --fmu PATH or --controller native")).into()
    };
    if let Some(path) = explicit {
        return if path.is_file() { Ok(path.to_path_buf()) } else { Err(missing(format!("no FMU at {} (--fmu)", path.display()))) };
    }
    if let Some(path) = env.filter(|p| !p.as_os_str().is_empty()) {
        return if path.is_file() { Ok(path.to_path_buf()) } else { Err(missing(format!("no FMU at {} ({FMU_ENV})", path.display()))) };
    }
    let places = fmu_candidates(cwd, exe);
    if let Some(found) = places.iter().find(|p| p.is_file()) {
        return Ok(found.clone());
    }
    let looked: Vec<String> = places.iter().map(|p| p.display().to_string()).collect();
    Err(missing(format!("no FMU found; looked at {} (and {FMU_ENV} is not set)", looked.join(", "))))
}

/// The messages one instance logged, oldest first.
#[derive(Default)]
struct InstanceLog(Mutex<Vec<String>>);

impl InstanceLog {
    /// Every message since the last call, one a line (empty if none).
    fn take(&self) -> String {
        let mut m = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let text = m.join("\n");
        m.clear();
        text
    }
}

/// The process's `log` logger: routes each record whose target is a live instance's name to
/// that instance's [`InstanceLog`] and drops the rest (`fmi`'s own tracing).
#[derive(Default)]
struct LogRouter(Mutex<HashMap<String, Arc<InstanceLog>>>);

impl LogRouter {
    /// The router, installed as the `log` logger on first use. If the program installed another
    /// logger first, the FMU's messages go there instead and errors carry only the status.
    fn get() -> &'static LogRouter {
        static ROUTER: OnceLock<&'static LogRouter> = OnceLock::new();
        ROUTER.get_or_init(|| {
            let router: &'static LogRouter = Box::leak(Box::default());
            if log::set_logger(router).is_ok() {
                log::set_max_level(log::LevelFilter::Trace);
            }
            router
        })
    }

    fn sinks(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<InstanceLog>>> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl log::Log for LogRouter {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        if let Some(sink) = self.sinks().get(record.target()) {
            let line = format!("[{}] {}", record.level(), record.args());
            sink.0.lock().unwrap_or_else(PoisonError::into_inner).push(line);
        }
    }

    fn flush(&self) {}
}

/// The controller FMU, instantiated and initialized with one scenario's parameters.
pub struct FmuBackend {
    /// Declared first so that it is freed (`fmi2FreeInstance`) before the import's directory goes.
    instance: InstanceCS,
    name: String,
    log: Arc<InstanceLog>,
    input_slots: RealSlots,
    input_vrs: Vec<u32>,
    input_values: Vec<f64>,
    real_output_slots: RealSlots,
    real_output_vrs: Vec<u32>,
    real_output_values: Vec<f64>,
    integer_outputs: Vec<&'static Variable>,
    integer_output_vrs: Vec<u32>,
    integer_output_values: Vec<i32>,
    /// Scratch: the inputs to send and the outputs received, in the port table's layout.
    data: PortData,
    _import: Fmi2Import,
}

impl FmuBackend {
    /// Load the FMU at `path`, instantiate it and initialize it with `params`.
    ///
    /// # Errors
    /// If the file cannot be read or unpacked, the description or the library is unusable, the
    /// FMU's variables are not this build's, or the FMU refuses a call (with the messages it
    /// logged).
    pub fn load(path: &Path, params: &Params) -> Result<Self> {
        let import: Fmi2Import =
            fmi::import::from_path(path).with_context(|| format!("cannot load the FMU {}", path.display()))?;
        static N: AtomicUsize = AtomicUsize::new(0);
        let name = format!("parcel_lift_controller#{}", N.fetch_add(1, Ordering::Relaxed));
        let log = Arc::<InstanceLog>::default();
        LogRouter::get().sinks().insert(name.clone(), Arc::clone(&log));
        let instance = match import.instantiate_cs(&name, false, false) {
            Ok(i) => i,
            Err(e) => {
                LogRouter::get().sinks().remove(&name);
                bail!("fmi2Instantiate of {} failed ({e}): {}", path.display(), log.take());
            }
        };
        let mut backend = Self {
            instance,
            name,
            log,
            input_slots: RealSlots::new([]).expect("no variables"),
            input_vrs: Vec::new(),
            input_values: Vec::new(),
            real_output_slots: RealSlots::new([]).expect("no variables"),
            real_output_vrs: Vec::new(),
            real_output_values: Vec::new(),
            integer_outputs: Vec::new(),
            integer_output_vrs: Vec::new(),
            integer_output_values: Vec::new(),
            data: PortData::new(*params),
            _import: import,
        };
        let r = FmiInstance::enter_initialization_mode(&mut backend.instance, None, 0.0, None);
        backend.check(r, || "fmi2SetupExperiment/fmi2EnterInitializationMode".into())?;
        backend.set_parameters_and_map_ports()?;
        let r = Common::exit_initialization_mode(&mut backend.instance);
        backend.check(r, || "fmi2ExitInitializationMode".into())?;
        Ok(backend)
    }

    /// Set every parameter of the description from `self.data.params`, and record the value
    /// references of the inputs and outputs in the description's order.
    fn set_parameters_and_map_ports(&mut self) -> Result<()> {
        let description = self._import.model_description();
        let (mut parameters, mut inputs, mut real_outputs) = (Vec::new(), Vec::new(), Vec::new());
        for v in description.get_model_variables() {
            let known = variable_named(&v.name)
                .ok_or_else(|| anyhow!("the FMU's variable {} is not in this build's port table", v.name))?;
            let vr = v.value_reference;
            if known.vr != vr || known.causality().as_str() != xml_causality(&v.causality) {
                bail!("the FMU's variable {} (valueReference {vr}) is not this build's: rebuild it with `cargo xtask fmu`", v.name);
            }
            match (&v.causality, &v.elem) {
                (XmlCausality::Parameter, _) => parameters.push(known),
                (XmlCausality::Input, ScalarVariableElement::Real(_)) => inputs.push(known),
                (XmlCausality::Output, ScalarVariableElement::Real(_)) => real_outputs.push(known),
                (XmlCausality::Output, ScalarVariableElement::Integer(_)) => self.integer_outputs.push(known),
                (c, _) => bail!("the FMU's variable {} ({c:?}) is not one the backend knows", v.name),
            }
        }
        for v in parameters {
            let (vr, d) = ([v.vr], &self.data);
            let r = if let Some(x) = v.get_real(d) {
                self.instance.set_real(&vr, &[x])
            } else if let Some(x) = v.get_integer(d) {
                self.instance.set_integer(&vr, &[x])
            } else if let Some(b) = v.get_boolean(d) {
                self.instance.set_boolean(&vr, &[i32::from(b)])
            } else {
                bail!("parameter {} has a type the backend cannot set", v.name)
            };
            self.check(r, || format!("fmi2Set*({})", v.name))?;
        }
        let slots = |vs: &[&'static Variable]| RealSlots::new(vs.iter().copied()).ok_or_else(|| anyhow!("an input or Real output of the port table has no place"));
        self.input_slots = slots(&inputs)?;
        self.real_output_slots = slots(&real_outputs)?;
        self.input_vrs = inputs.iter().map(|v| v.vr).collect();
        self.input_values = vec![0.0; inputs.len()];
        self.real_output_vrs = real_outputs.iter().map(|v| v.vr).collect();
        self.real_output_values = vec![0.0; real_outputs.len()];
        self.integer_output_vrs = self.integer_outputs.iter().map(|v| v.vr).collect();
        self.integer_output_values = vec![0; self.integer_outputs.len()];
        Ok(())
    }

    /// The FMU's whole state now (`fmi2GetFMUstate`), to go back to with [`Self::restore_state`].
    ///
    /// # Errors
    /// If the FMU refuses (with its log).
    pub fn save_state(&mut self) -> Result<FmuState> {
        let r = self.instance.get_fmu_state();
        self.check(r, || "fmi2GetFMUstate".into())
    }

    /// Go back to a state saved by [`Self::save_state`] (`fmi2SetFMUstate`).
    ///
    /// # Errors
    /// If the FMU refuses (with its log).
    pub fn restore_state(&mut self, state: &FmuState) -> Result<()> {
        let r = self.instance.set_fmu_state(state).ok().map(drop);
        self.check(r, || "fmi2SetFMUstate".into())
    }

    /// `r`, or an error naming the call (`what`, formatted only on failure) with the FMU's log.
    fn check<T>(&self, r: Result<T, Fmi2Error>, what: impl FnOnce() -> String) -> Result<T> {
        r.map_err(|e| {
            let log = self.log.take();
            if log.is_empty() { anyhow!("{} returned {e}", what()) } else { anyhow!("{} returned {e}: {log}", what()) }
        })
    }
}

/// The port table's spelling of an FMI causality.
fn xml_causality(c: &XmlCausality) -> &'static str {
    match c {
        XmlCausality::Parameter => Causality::Parameter.as_str(),
        XmlCausality::Input => Causality::Input.as_str(),
        XmlCausality::Output => Causality::Output.as_str(),
        _ => "other",
    }
}

impl ControllerBackend for FmuBackend {
    fn step(&mut self, inputs: &Inputs, h: f64, outputs: &mut Outputs) -> Result<()> {
        self.data.inputs = *inputs;
        self.input_slots.read(&self.data, &mut self.input_values);
        let r = self.instance.set_real(&self.input_vrs, &self.input_values);
        self.check(r, || "fmi2SetReal(inputs)".into())?;
        let t = inputs.time;
        let r = self.instance.do_step(t, h, true);
        self.check(r, || format!("fmi2DoStep(t = {t}, h = {h})"))?;
        let r = self.instance.get_real(&self.real_output_vrs, &mut self.real_output_values);
        self.check(r, || "fmi2GetReal(outputs)".into())?;
        let r = self.instance.get_integer(&self.integer_output_vrs, &mut self.integer_output_values);
        self.check(r, || "fmi2GetInteger(outputs)".into())?;
        self.data.outputs = *outputs;
        if !self.real_output_slots.write(&mut self.data, &self.real_output_values) {
            bail!("an output of the port table has no setter");
        }
        for (v, x) in self.integer_outputs.iter().zip(&self.integer_output_values) {
            if !v.set_integer(&mut self.data, *x) {
                bail!("the FMU's output {} = {x} is out of its range", v.name);
            }
        }
        *outputs = self.data.outputs;
        Ok(())
    }
}

impl Drop for FmuBackend {
    fn drop(&mut self) {
        // fmi2Terminate here; `fmi` calls fmi2FreeInstance when the instance field drops.
        let _ = Common::terminate(&mut self.instance);
        LogRouter::get().sinks().remove(&self.name);
    }
}

/// Which controller a run or an experiment steps against the plant.
#[derive(Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ControllerKind {
    /// The controller FMU (FMI 2.0 Co-Simulation), loaded with the `fmi` crate.
    Fmu,
    /// The controller linked into this program (the same step function, in-process).
    Native,
}

/// The backend of `kind` for `controller` (checked parameters: its construction is where a
/// bad parameter or an unreachable pose is refused); `fmu` is the `.fmu` file for
/// [`ControllerKind::Fmu`], which is instantiated with the same parameters.
///
/// # Errors
/// A missing FMU (an [`InputError`](crate::error::InputError) that says how to build it), or an
/// FMU that does not load.
pub fn controller_backend(kind: &ControllerKind, fmu: &Path, controller: Controller) -> Result<Box<dyn ControllerBackend>> {
    Ok(match kind {
        ControllerKind::Native => Box::new(crate::master::NativeBackend(controller)),
        ControllerKind::Fmu => {
            if !fmu.is_file() {
                bail!(crate::error::InputError(format!(
                    "no FMU at {}: build it with `cargo xtask fmu` (or pass --fmu PATH)",
                    fmu.display()
                )));
            }
            Box::new(FmuBackend::load(fmu, controller.params())?)
        }
    })
}

/// What a co-simulation master outside this program (`examples/python/cosim_mujoco.py`) needs
/// to run `scenario` as `run_episode` does, as JSON: every FMU parameter's value by variable name
/// (from the port table, so a Real round-trips exactly), the communication step, the number of
/// steps after the first (`run_episode` takes `steps + 1` samples), the physics timestep and the
/// scene (`[scene]`, the plant's parameters).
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
        "timestep": scenario.scene.effective_timestep(),
        "parameters": parameters,
        // The plant FMU's parameters come from here (`cargo xtask ssp`).
        "scene": serde_json::to_value(&scenario.scene).expect("a scene is JSON"),
    });
    serde_json::to_string_pretty(&doc).expect("JSON of numbers") + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fmu_is_found_beside_the_binary_and_a_miss_names_every_place() {
        let root = std::env::temp_dir().join(format!("parcel-lift-locate-{}", std::process::id()));
        let (cwd, exe) = (root.join("elsewhere"), root.join("target/release/parcel-lift"));
        std::fs::create_dir_all(&cwd).unwrap();
        std::fs::create_dir_all(root.join("target/fmu")).unwrap();
        std::fs::create_dir_all(root.join("target/release")).unwrap();
        let err = format!("{:#}", locate_fmu_in(None, None, &cwd, Some(&exe)).unwrap_err());
        for place in fmu_candidates(&cwd, Some(&exe)) {
            assert!(err.contains(&place.display().to_string()), "{err}");
        }
        assert!(err.contains(FMU_ENV), "{err}");
        let fmu = root.join("target/fmu/parcel_lift_controller.fmu");
        std::fs::write(&fmu, b"x").unwrap();
        let found = locate_fmu_in(None, None, &cwd, Some(&exe)).unwrap();
        assert_eq!(found.canonicalize().unwrap(), fmu.canonicalize().unwrap());
        // The variable and the flag win, and a wrong one is an error, not a fallback.
        assert_eq!(locate_fmu_in(None, Some(&fmu), Path::new("/"), None).unwrap(), fmu);
        let err = format!("{:#}", locate_fmu_in(None, Some(Path::new("/no/such.fmu")), &cwd, Some(&exe)).unwrap_err());
        assert!(err.contains("/no/such.fmu") && err.contains(FMU_ENV), "{err}");
        let err = format!("{:#}", locate_fmu_in(Some(Path::new("/no/x.fmu")), Some(&fmu), &cwd, Some(&exe)).unwrap_err());
        assert!(err.contains("/no/x.fmu (--fmu)"), "{err}");
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn a_missing_fmu_file_is_an_error_naming_it() {
        let err = FmuBackend::load(Path::new("/nonexistent/x.fmu"), &Params::default()).err().expect("no such file");
        assert!(format!("{err:#}").contains("/nonexistent/x.fmu"), "{err:#}");
    }

    #[test]
    fn a_file_that_is_not_a_zip_is_an_error() {
        let path = std::env::temp_dir().join(format!("parcel-lift-not-a-zip-{}.fmu", std::process::id()));
        std::fs::write(&path, b"not a zip").unwrap();
        let err = FmuBackend::load(&path, &Params::default()).err().expect("not an FMU");
        std::fs::remove_file(&path).ok();
        assert!(format!("{err:#}").contains("cannot load the FMU"), "{err:#}");
    }

    #[test]
    fn the_router_delivers_a_record_only_to_the_instance_it_names() {
        let router = LogRouter::get();
        let (a, b) = (Arc::<InstanceLog>::default(), Arc::<InstanceLog>::default());
        router.sinks().insert("router-test-a".into(), Arc::clone(&a));
        router.sinks().insert("router-test-b".into(), Arc::clone(&b));
        log::logger().log(&log::Record::builder().args(format_args!("hello")).level(log::Level::Error).target("router-test-a").build());
        router.sinks().remove("router-test-a");
        router.sinks().remove("router-test-b");
        assert_eq!(a.take(), "[ERROR] hello");
        assert_eq!(b.take(), "");
    }
}
