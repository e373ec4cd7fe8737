//! One FMU instance: the FMI state machine, the logger and the value-reference dispatch, around
//! a [`Model`] that knows nothing of FMI. Safe Rust except the call of the master's logger.

use std::ffi::{CStr, CString};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::description::LOG_CATEGORIES;
use crate::types::*;
use crate::variables::{Access, Causality, Variable};

/// The instance's place in the FMI state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    Instantiated = 1,
    InitializationMode = 2,
    StepComplete = 4,
    Terminated = 8,
    Error = 16,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::Instantiated => "instantiated",
            Mode::InitializationMode => "initializationMode",
            Mode::StepComplete => "stepComplete",
            Mode::Terminated => "terminated",
            Mode::Error => "error",
        }
    }
}

/// Masks of the modes in which each function may be called (FMI 2.0 CS state machine, as in
/// Reference-FMUs' `fmi2Functions.c`).
pub mod mask {
    use super::Mode;
    pub const INSTANTIATED: u32 = Mode::Instantiated as u32;
    pub const INIT: u32 = Mode::InitializationMode as u32;
    pub const STEP_COMPLETE: u32 = Mode::StepComplete as u32;
    pub const TERMINATED: u32 = Mode::Terminated as u32;
    pub const ERROR: u32 = Mode::Error as u32;
    pub const ANY: u32 = INSTANTIATED | INIT | STEP_COMPLETE | TERMINATED | ERROR;
    pub const SET_DEBUG_LOGGING: u32 = ANY;
    pub const SETUP_EXPERIMENT: u32 = INSTANTIATED;
    pub const ENTER_INITIALIZATION_MODE: u32 = INSTANTIATED;
    pub const EXIT_INITIALIZATION_MODE: u32 = INIT;
    pub const TERMINATE: u32 = STEP_COMPLETE;
    pub const RESET: u32 = ANY;
    pub const GET: u32 = INIT | STEP_COMPLETE | TERMINATED | ERROR;
    /// Further restricted per variable: parameters (all `fixed`) only before initialization
    /// ends, inputs also in `stepComplete`, outputs never.
    pub const SET: u32 = INSTANTIATED | INIT | STEP_COMPLETE;
    pub const FMU_STATE: u32 = ANY;
    pub const DIRECTIONAL_DERIVATIVE: u32 = INIT | STEP_COMPLETE | TERMINATED | ERROR;
    pub const SET_REAL_INPUT_DERIVATIVES: u32 = INSTANTIATED | INIT | STEP_COMPLETE;
    pub const GET_REAL_OUTPUT_DERIVATIVES: u32 = STEP_COMPLETE | TERMINATED | ERROR;
    pub const DO_STEP: u32 = STEP_COMPLETE;
    /// `stepInProgress` only, which these FMUs never enter (their steps are synchronous).
    pub const CANCEL_STEP: u32 = 0;
    pub const GET_STATUS: u32 = STEP_COMPLETE | TERMINATED;
}

/// What an FMU computes, behind the shell: its variables' data, initialization, a step, and
/// its saved states. Errors are messages; the shell logs them, prefixed with the function.
pub trait Model: Sized {
    /// What the variables read and write.
    type Data: Default + 'static;
    /// A saved FMU state (`fmi2FMUstate`), including the shell's mode and time.
    type Saved;

    /// The GUID `fmi2Instantiate` must be given.
    fn guid() -> &'static str;
    /// The scalar variables, in value-reference order.
    fn variables() -> &'static [Variable<Self::Data>];
    /// The model at `fmi2Instantiate`, reading what it needs from the resources directory
    /// (`None`: `fmuResourceLocation` was NULL); `warn` logs a warning.
    fn instantiate(resource_location: Option<&str>, warn: &mut dyn FnMut(&str)) -> Result<Self, String>;
    fn data(&self) -> &Self::Data;
    fn data_mut(&mut self) -> &mut Self::Data;
    /// Called before each `fmi2Get*`, e.g. to compute outputs that depend on parameters set in
    /// initialization mode. Default: nothing.
    fn prepare_outputs(&mut self, _mode: Mode) -> Result<(), String> {
        Ok(())
    }
    /// Checks the parameters and builds what depends on them; an error puts the instance in
    /// the error state.
    fn exit_initialization_mode(&mut self) -> Result<(), String>;
    /// One communication step `[t, t + h]` (already checked: `h > 0` finite, `t` the FMU's
    /// time); an error puts the instance in the error state.
    fn do_step(&mut self, t: f64, h: f64) -> Result<(), String>;
    /// Back to the state after `fmi2Instantiate`.
    fn reset(&mut self);
    fn save(&self, mode: Mode, time: f64) -> Self::Saved;
    /// Restores `saved`; returns its mode and time.
    fn restore(&mut self, saved: &Self::Saved) -> Result<(Mode, f64), String>;
    fn serialize(saved: &Self::Saved) -> Result<Vec<u8>, String>;
    fn deserialize(bytes: &[u8]) -> Result<Self::Saved, String>;
}

/// Name of each log category, as a C string, in the order of [`LOG_CATEGORIES`].
const CATEGORY_NAMES: [&CStr; 5] = [c"logStatusWarning", c"logStatusDiscard", c"logStatusError", c"logStatusFatal", c"logAll"];
const ALL: usize = 4;

/// The master's logger, as given to `fmi2Instantiate`, and the enabled categories.
pub struct Logger {
    name: CString,
    environment: fmi2ComponentEnvironment,
    logger: fmi2CallbackLogger,
    /// Enabled log categories, in the order of [`LOG_CATEGORIES`].
    categories: [bool; 5],
}

impl Logger {
    /// Log `msg` with `status`, if its category is enabled.
    pub fn log(&self, status: fmi2Status, msg: &str) {
        let category = match status {
            fmi2Status::fmi2Warning => 0,
            fmi2Status::fmi2Discard => 1,
            fmi2Status::fmi2Error => 2,
            fmi2Status::fmi2Fatal => 3,
            fmi2Status::fmi2OK | fmi2Status::fmi2Pending => ALL,
        };
        if !(self.categories[category] || self.categories[ALL]) {
            return;
        }
        let Some(logger) = self.logger else { return };
        let msg = CString::new(msg.replace('\0', " ")).unwrap_or_default();
        // SAFETY: `logger` is the master's fmi2CallbackLogger, given to fmi2Instantiate for the
        // lifetime of the instance; every pointer passed is a valid NUL-terminated string that
        // outlives the call, and the format "%s" consumes exactly the one `char*` argument.
        unsafe {
            logger(self.environment, self.name.as_ptr(), status, CATEGORY_NAMES[category].as_ptr(), c"%s".as_ptr(), msg.as_ptr());
        }
    }
}

/// An FMU instance of model `M`.
pub struct Instance<M: Model> {
    logger: Logger,
    pub(crate) mode: Mode,
    /// A call panicked: only `fmi2Reset` and `fmi2FreeInstance` (and `fmi2FreeFMUstate`) are
    /// accepted until `fmi2Reset`.
    pub(crate) poisoned: bool,
    model: M,
    time: f64,
    start_time: f64,
}

/// Percent-decodes `s` (`%20` → space).
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// The directory of an `fmuResourceLocation` URI: `file:///dir`, `file://localhost/dir` or
/// `file:/dir`, percent-decoded.
pub fn resource_directory(location: &str) -> Option<PathBuf> {
    let rest = ["file://localhost/", "file:///", "file:/"].iter().find_map(|scheme| location.strip_prefix(scheme))?;
    let path = percent_decode(rest)?;
    Some(PathBuf::from(format!("/{path}")))
}

/// The text of resource `name` in the directory of `location`, or why not.
pub fn read_resource(location: &str, name: &str) -> Result<String, String> {
    let Some(dir) = resource_directory(location) else {
        return Err(format!("fmuResourceLocation {location:?} is not a file: URI"));
    };
    let path = dir.join(name);
    std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))
}

impl<M: Model> Instance<M> {
    /// A new instance, or `None` (after a log line) if the arguments are refused.
    pub fn instantiate(
        name: String,
        fmu_type: fmi2Type,
        fmu_guid: Option<String>,
        resource_location: Option<String>,
        logger: fmi2CallbackLogger,
        environment: fmi2ComponentEnvironment,
        logging_on: bool,
    ) -> Option<Box<Self>> {
        let name = CString::new(name.replace('\0', " ")).unwrap_or_default();
        let mut categories = [logging_on; 5];
        categories[2] = true; // logStatusError: an fmi2Error is always explained
        categories[3] = true; // logStatusFatal
        let logger = Logger { name, environment, logger, categories };
        let fail = |logger: &Logger, msg: String| {
            logger.log(fmi2Status::fmi2Error, &format!("fmi2Instantiate: {msg}"));
            None
        };
        if fmu_type != fmi2CoSimulation {
            return fail(&logger, format!("fmuType = {fmu_type}: this FMU supports Co-Simulation (fmi2CoSimulation = 1) only"));
        }
        match fmu_guid {
            Some(g) if g == M::guid() => {}
            Some(g) => return fail(&logger, format!("fmuGUID {g} does not match this FMU's GUID {}", M::guid())),
            None => return fail(&logger, "fmuGUID is NULL".into()),
        }
        let mut warn = |msg: &str| logger.log(fmi2Status::fmi2Warning, &format!("fmi2Instantiate: {msg}"));
        let model = match M::instantiate(resource_location.as_deref(), &mut warn) {
            Ok(m) => m,
            Err(msg) => return fail(&logger, msg),
        };
        Some(Box::new(Self { logger, mode: Mode::Instantiated, poisoned: false, model, time: 0.0, start_time: 0.0 }))
    }

    /// The model (read-only).
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The instance's mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Log `msg` with `status`, if its category is enabled.
    pub fn log(&self, status: fmi2Status, msg: &str) {
        self.logger.log(status, msg);
    }

    /// `fmi2Error` after a log line naming the function.
    pub fn error(&self, function: &str, msg: &str) -> fmi2Status {
        self.log(fmi2Status::fmi2Error, &format!("{function}: {msg}"));
        fmi2Status::fmi2Error
    }

    /// `Ok` if `function` may be called in the current mode, else a logged `fmi2Error`.
    pub fn check(&self, function: &str, allowed: u32) -> Result<(), fmi2Status> {
        if self.poisoned && !matches!(function, "fmi2Reset" | "fmi2FreeInstance" | "fmi2FreeFMUstate") {
            return Err(self.error(function, "refused: an earlier call failed internally; call fmi2Reset or fmi2FreeInstance"));
        }
        if allowed & self.mode as u32 == 0 {
            return Err(self.error(function, &format!("not allowed in state {}", self.mode.name())));
        }
        Ok(())
    }

    /// Moves to the error state and logs: for a failure of the model, not of the call order.
    pub fn fail(&mut self, function: &str, msg: &str) -> fmi2Status {
        self.mode = Mode::Error;
        self.error(function, msg)
    }

    /// After a panic: the error state, and only `fmi2Reset` and `fmi2FreeInstance` from now on.
    pub fn poison(&mut self) {
        self.poisoned = true;
        self.mode = Mode::Error;
    }

    pub fn set_debug_logging(&mut self, on: bool, categories: &[Option<String>]) -> fmi2Status {
        if categories.is_empty() {
            self.logger.categories = [on; 5];
            return fmi2Status::fmi2OK;
        }
        for c in categories {
            let Some(k) = c.as_deref().and_then(|c| LOG_CATEGORIES.iter().position(|(n, _)| *n == c)) else {
                return self.error("fmi2SetDebugLogging", &format!("unknown log category {c:?}"));
            };
            self.logger.categories[k] = on;
        }
        fmi2Status::fmi2OK
    }

    pub fn setup_experiment(&mut self, start_time: f64) -> fmi2Status {
        if !start_time.is_finite() {
            return self.error("fmi2SetupExperiment", &format!("startTime = {start_time} is not finite"));
        }
        self.start_time = start_time;
        self.time = start_time;
        fmi2Status::fmi2OK
    }

    pub fn enter_initialization_mode(&mut self) -> fmi2Status {
        self.mode = Mode::InitializationMode;
        fmi2Status::fmi2OK
    }

    pub fn exit_initialization_mode(&mut self) -> fmi2Status {
        match self.model.exit_initialization_mode() {
            Ok(()) => {
                self.mode = Mode::StepComplete;
                fmi2Status::fmi2OK
            }
            Err(msg) => self.fail("fmi2ExitInitializationMode", &msg),
        }
    }

    pub fn terminate(&mut self) -> fmi2Status {
        self.mode = Mode::Terminated;
        fmi2Status::fmi2OK
    }

    /// Back to the state after fmi2Instantiate (logging settings kept).
    pub fn reset(&mut self) -> fmi2Status {
        self.mode = Mode::Instantiated;
        self.poisoned = false;
        self.model.reset();
        self.time = 0.0;
        self.start_time = 0.0;
        fmi2Status::fmi2OK
    }

    fn unknown(&self, function: &str, vr: fmi2ValueReference, what: &str) -> fmi2Status {
        self.error(function, &format!("value reference {vr} is not {what}"))
    }

    fn variable(vr: fmi2ValueReference) -> Option<&'static Variable<M::Data>> {
        M::variables().get(vr as usize)
    }

    fn prepare(&mut self, function: &str) -> Result<(), fmi2Status> {
        self.model.prepare_outputs(self.mode).map_err(|msg| self.error(function, &msg))
    }

    pub fn get_real(&mut self, vrs: &[fmi2ValueReference], values: &mut [f64]) -> fmi2Status {
        if let Err(s) = self.prepare("fmi2GetReal") {
            return s;
        }
        let (variables, data) = (M::variables(), self.model.data());
        for (&vr, out) in vrs.iter().zip(values) {
            match variables.get(vr as usize).and_then(|v| v.get_real(data)) {
                Some(x) => *out = x,
                None => return self.unknown("fmi2GetReal", vr, "a Real variable"),
            }
        }
        fmi2Status::fmi2OK
    }

    pub fn get_integer(&mut self, vrs: &[fmi2ValueReference], values: &mut [fmi2Integer]) -> fmi2Status {
        if let Err(s) = self.prepare("fmi2GetInteger") {
            return s;
        }
        let (variables, data) = (M::variables(), self.model.data());
        for (&vr, out) in vrs.iter().zip(values) {
            match variables.get(vr as usize).and_then(|v| v.get_integer(data)) {
                Some(x) => *out = x,
                None => return self.unknown("fmi2GetInteger", vr, "an Integer variable"),
            }
        }
        fmi2Status::fmi2OK
    }

    pub fn get_boolean(&mut self, vrs: &[fmi2ValueReference], values: &mut [fmi2Boolean]) -> fmi2Status {
        if let Err(s) = self.prepare("fmi2GetBoolean") {
            return s;
        }
        for (&vr, out) in vrs.iter().zip(values) {
            match Self::variable(vr).and_then(|v| v.get_boolean(self.model.data())) {
                Some(x) => *out = if x { fmi2True } else { fmi2False },
                None => return self.unknown("fmi2GetBoolean", vr, "a Boolean variable"),
            }
        }
        fmi2Status::fmi2OK
    }

    /// Whether the variable of `vr` may be set now; else the logged error.
    fn settable(&self, function: &str, vr: fmi2ValueReference, causality: Causality, name: &str) -> Result<(), fmi2Status> {
        let ok = match causality {
            Causality::Output => false,
            Causality::Parameter => matches!(self.mode, Mode::Instantiated | Mode::InitializationMode),
            Causality::Input => true,
        };
        if ok {
            return Ok(());
        }
        let why = match causality {
            Causality::Output => "is an output".to_string(),
            _ => format!("is a fixed parameter: it cannot be set in state {}", self.mode.name()),
        };
        Err(self.error(function, &format!("{name} (value reference {vr}) {why}")))
    }

    pub fn set_real(&mut self, vrs: &[fmi2ValueReference], values: &[f64]) -> fmi2Status {
        const F: &str = "fmi2SetReal";
        let variables = M::variables();
        for (&vr, &x) in vrs.iter().zip(values) {
            let Some(v) = variables.get(vr as usize) else { return self.unknown(F, vr, "a Real variable") };
            // An input is settable in every mode SET allows: the checks are for the others only
            // (the master sets the inputs every step).
            if v.causality() == Causality::Input && v.set_real(self.model.data_mut(), x) {
                continue;
            }
            let Access::Real { .. } = v.port.access else { return self.unknown(F, vr, "a Real variable") };
            if let Err(s) = self.settable(F, vr, v.causality(), &v.name) {
                return s;
            }
            // A Real without a setter ignores the value.
            v.set_real(self.model.data_mut(), x);
        }
        fmi2Status::fmi2OK
    }

    pub fn set_integer(&mut self, vrs: &[fmi2ValueReference], values: &[fmi2Integer]) -> fmi2Status {
        const F: &str = "fmi2SetInteger";
        for (&vr, &x) in vrs.iter().zip(values) {
            let Some(v) = Self::variable(vr) else { return self.unknown(F, vr, "an Integer variable") };
            let Access::Integer { set, min, max, .. } = v.port.access else { return self.unknown(F, vr, "an Integer variable") };
            if let Err(s) = self.settable(F, vr, v.causality(), &v.name) {
                return s;
            }
            if let Some(set) = set
                && !set(self.model.data_mut(), v.index, x)
            {
                return self.error(F, &format!("{} = {x} is outside {min}..={max}", v.name));
            }
        }
        fmi2Status::fmi2OK
    }

    pub fn set_boolean(&mut self, vrs: &[fmi2ValueReference], values: &[fmi2Boolean]) -> fmi2Status {
        const F: &str = "fmi2SetBoolean";
        for (&vr, &x) in vrs.iter().zip(values) {
            let Some(v) = Self::variable(vr) else { return self.unknown(F, vr, "a Boolean variable") };
            let Access::Boolean { set, .. } = v.port.access else { return self.unknown(F, vr, "a Boolean variable") };
            if let Err(s) = self.settable(F, vr, v.causality(), &v.name) {
                return s;
            }
            if let Some(set) = set {
                set(self.model.data_mut(), v.index, x != fmi2False);
            }
        }
        fmi2Status::fmi2OK
    }

    /// One communication step `[t, t + h]`: checks the step, then the model's step.
    pub fn do_step(&mut self, t: f64, h: f64) -> fmi2Status {
        const F: &str = "fmi2DoStep";
        if !(h > 0.0 && h.is_finite()) {
            return self.error(F, &format!("communicationStepSize = {h} must be finite and > 0"));
        }
        // Negated so that a NaN communication point is refused too.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !((t - self.time).abs() <= 1e-9 * t.abs().max(1.0)) {
            return self.error(F, &format!("currentCommunicationPoint = {t} does not match the FMU's time {}", self.time));
        }
        if let Err(msg) = self.model.do_step(t, h) {
            return self.fail(F, &msg);
        }
        self.time = t + h;
        fmi2Status::fmi2OK
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn save(&self) -> M::Saved {
        self.model.save(self.mode, self.time)
    }

    pub fn restore(&mut self, saved: &M::Saved) -> fmi2Status {
        match self.model.restore(saved) {
            Ok((mode, time)) => {
                self.mode = mode;
                self.time = time;
                fmi2Status::fmi2OK
            }
            Err(msg) => self.fail("fmi2SetFMUstate", &msg),
        }
    }
}
