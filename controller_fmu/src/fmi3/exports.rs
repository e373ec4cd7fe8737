//! The functions of FMI 3.0 (common, Co-Simulation, and the Model Exchange and Scheduled
//! Execution ones, which this Co-Simulation-only FMU refuses), exported with their C names.
//! Each one turns its pointers into references and slices, checks the state mask, and calls
//! [`Instance`] inside `catch_unwind`: a panic becomes `fmi3Error` and a log line, and the
//! instance then accepts only `fmi3Reset` and `fmi3FreeInstance`.

use std::ffi::{CStr, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::instance::{Instance, mask};
use super::state::{Mode, SavedState};
use super::types::*;
use crate::control::Params;

use fmi3Status::{fmi3Error, fmi3OK};

fn panic_message(payload: &(dyn std::any::Any + Send)) -> &str {
    payload.downcast_ref::<&str>().copied().or_else(|| payload.downcast_ref::<String>().map(String::as_str)).unwrap_or("unknown panic")
}

/// Runs `body` on the instance `c` if `function` is allowed in its mode.
fn with_instance(c: fmi3Instance, function: &str, allowed: u32, body: impl FnOnce(&mut Instance) -> fmi3Status) -> fmi3Status {
    if c.is_null() {
        return fmi3Error;
    }
    // SAFETY: a non-null `fmi3Instance` is, by the FMI contract, a pointer this library
    // returned from fmi3InstantiateCoSimulation (Box::into_raw) and not yet passed to
    // fmi3FreeInstance; the standard forbids calling one instance from two threads at once,
    // so this is the only reference to it for the duration of the call.
    let instance = unsafe { &mut *c.cast::<Instance>() };
    let result = catch_unwind(AssertUnwindSafe(|| match instance.check(function, allowed) {
        Ok(()) => body(instance),
        Err(status) => status,
    }));
    match result {
        Ok(status) => status,
        Err(payload) => {
            instance.poisoned = true;
            instance.mode = Mode::Error;
            let msg = panic_message(payload.as_ref());
            let _ = catch_unwind(AssertUnwindSafe(|| {
                instance.error(function, &format!("internal error ({msg}); only fmi3Reset and fmi3FreeInstance are accepted now"))
            }));
            fmi3Error
        }
    }
}

/// `n` elements at `p` as a slice (empty for `n = 0`), or `None` for a null pointer.
///
/// # Safety
/// A non-null `p` must point to `n` initialised `T` valid for the returned lifetime.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: guaranteed by the caller.
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// As [`slice`], mutable.
///
/// # Safety
/// A non-null `p` must point to `n` writable `T`, not aliased, valid for the returned lifetime.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: guaranteed by the caller.
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// A copy of the C string `s` (`None` for NULL).
///
/// # Safety
/// A non-null `s` must be a NUL-terminated string.
unsafe fn copy_string(s: fmi3String) -> Option<String> {
    if s.is_null() {
        return None;
    }
    // SAFETY: guaranteed by the caller.
    Some(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
}

// ---- version, logging ----

#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const std::ffi::c_char {
    c"3.0".as_ptr()
}

/// # Safety
/// `c` an instance; `categories` NULL or `nCategories` NULL-or-NUL-terminated strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: fmi3Instance,
    loggingOn: fmi3Boolean,
    nCategories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    with_instance(c, "fmi3SetDebugLogging", mask::ANY, |i| {
        // SAFETY: `categories` holds `nCategories` strings (FMI contract).
        let Some(list) = (unsafe { slice(categories, nCategories) }) else {
            return i.error("fmi3SetDebugLogging", "categories is NULL");
        };
        // SAFETY: each entry is NULL or NUL-terminated (FMI contract); copied.
        let names: Vec<Option<String>> = list.iter().map(|&s| unsafe { copy_string(s) }).collect();
        i.set_debug_logging(loggingOn != 0, &names)
    })
}

// ---- creation and destruction ----

/// # Safety
/// The strings must be NULL or NUL-terminated; `logMessage`, if set, must stay callable with
/// `instanceEnvironment` until fmi3FreeInstance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    _instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    eventModeUsed: fmi3Boolean,
    _earlyReturnAllowed: fmi3Boolean,
    _requiredIntermediateVariables: *const fmi3ValueReference,
    _nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    let result = catch_unwind(|| {
        // SAFETY: the strings are NULL or NUL-terminated (contract above); each is copied.
        let (token, resources) = unsafe { (copy_string(instantiationToken), copy_string(resourcePath)) };
        match Instance::instantiate(token, resources, loggingOn != 0, eventModeUsed != 0, logMessage, instanceEnvironment) {
            Some(instance) => Box::into_raw(instance).cast::<c_void>(),
            None => std::ptr::null_mut(),
        }
    });
    result.unwrap_or(std::ptr::null_mut())
}

/// Model Exchange is not supported: NULL, with a log line.
///
/// # Safety
/// `logMessage`, if set, must be callable with `instanceEnvironment`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _instanceName: fmi3String,
    _instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    _loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
) -> fmi3Instance {
    refuse_interface(instanceEnvironment, logMessage, c"fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    std::ptr::null_mut()
}

/// Scheduled Execution is not supported: NULL, with a log line.
///
/// # Safety
/// `logMessage`, if set, must be callable with `instanceEnvironment`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _instanceName: fmi3String,
    _instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    _loggingOn: fmi3Boolean,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _clockUpdate: fmi3ClockUpdateCallback,
    _lockPreemption: fmi3PreemptionCallback,
    _unlockPreemption: fmi3PreemptionCallback,
) -> fmi3Instance {
    refuse_interface(instanceEnvironment, logMessage, c"fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    std::ptr::null_mut()
}

fn refuse_interface(env: fmi3InstanceEnvironment, log: fmi3LogMessageCallback, msg: &CStr) {
    if let Some(log) = log {
        // SAFETY: the master's callback (contract of the callers); both strings are static.
        let _ = catch_unwind(|| unsafe { log(env, fmi3Error, c"logStatusError".as_ptr(), msg.as_ptr()) });
    }
}

/// # Safety
/// `c` must be NULL or an instance from fmi3InstantiateCoSimulation, not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
    if c.is_null() {
        return;
    }
    // SAFETY: `c` came from Box::into_raw in fmi3InstantiateCoSimulation and is freed exactly
    // once (the caller does not use it again).
    let instance = unsafe { Box::from_raw(c.cast::<Instance>()) };
    let _ = catch_unwind(AssertUnwindSafe(|| drop(instance)));
}

// ---- initialization, termination, reset ----

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: fmi3Instance,
    _toleranceDefined: fmi3Boolean,
    _tolerance: fmi3Float64,
    startTime: fmi3Float64,
    _stopTimeDefined: fmi3Boolean,
    _stopTime: fmi3Float64,
) -> fmi3Status {
    with_instance(c, "fmi3EnterInitializationMode", mask::ENTER_INITIALIZATION_MODE, |i| i.enter_initialization_mode(startTime))
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
    with_instance(c, "fmi3ExitInitializationMode", mask::EXIT_INITIALIZATION_MODE, Instance::exit_initialization_mode)
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
    with_instance(c, "fmi3Terminate", mask::TERMINATE, Instance::terminate)
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
    with_instance(c, "fmi3Reset", mask::ANY, Instance::reset)
}

// ---- getters and setters of the types this FMU has ----

macro_rules! getter {
    ($fname:ident, $t:ty) => {
        /// # Safety
        /// `c` an instance; `vr` `nvr` value references; `value` room for `nValues` values.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            value: *mut $t,
            nValues: usize,
        ) -> fmi3Status {
            const F: &str = stringify!($fname);
            with_instance(c, F, mask::GET, |i| {
                // SAFETY: `vr` holds `nvr` value references and `value` room for `nValues`
                // values, distinct arrays (FMI contract).
                match unsafe { (slice(vr, nvr), slice_mut(value, nValues)) } {
                    (Some(vr), Some(value)) => i.get::<$t>(F, vr, value),
                    _ => i.error(F, "valueReferences or values is NULL"),
                }
            })
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty) => {
        /// # Safety
        /// `c` an instance; `vr` `nvr` value references; `value` `nValues` values.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            nvr: usize,
            value: *const $t,
            nValues: usize,
        ) -> fmi3Status {
            const F: &str = stringify!($fname);
            with_instance(c, F, mask::SET, |i| {
                // SAFETY: `vr` holds `nvr` value references and `value` `nValues` values (FMI
                // contract).
                match unsafe { (slice(vr, nvr), slice(value, nValues)) } {
                    (Some(vr), Some(value)) => i.set::<$t>(F, vr, value),
                    _ => i.error(F, "valueReferences or values is NULL"),
                }
            })
        }
    };
}

getter!(fmi3GetFloat64, fmi3Float64);
getter!(fmi3GetInt32, fmi3Int32);
setter!(fmi3SetFloat64, fmi3Float64);
setter!(fmi3SetInt32, fmi3Int32);

getter!(fmi3GetBoolean, fmi3Boolean);
setter!(fmi3SetBoolean, fmi3Boolean);

// ---- getters and setters of types this FMU has no variable of ----

macro_rules! no_variables_of_type {
    ($fname:ident, $mask:expr, $type_name:literal, $($arg:ident: $t:ty),*) => {
        /// This FMU has no variable of this type: OK for no value references, else fmi3Error.
        ///
        /// # Safety
        /// `c` an instance; `vr` `nvr` value references.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: fmi3Instance, vr: *const fmi3ValueReference, nvr: usize, $($arg: $t),*) -> fmi3Status {
            $(let _ = $arg;)*
            const F: &str = stringify!($fname);
            with_instance(c, F, $mask, |i| {
                // SAFETY: `vr` holds `nvr` value references (FMI contract).
                match unsafe { slice(vr, nvr) } {
                    Some([]) => fmi3OK,
                    Some([first, ..]) => i.error(F, &format!("value reference {first} is not a {} variable (this FMU has none)", $type_name)),
                    None => i.error(F, "valueReferences is NULL"),
                }
            })
        }
    };
}

no_variables_of_type!(fmi3GetFloat32, mask::GET, "Float32", _v: *mut fmi3Float32, _n: usize);
no_variables_of_type!(fmi3GetInt8, mask::GET, "Int8", _v: *mut fmi3Int8, _n: usize);
no_variables_of_type!(fmi3GetUInt8, mask::GET, "UInt8", _v: *mut fmi3UInt8, _n: usize);
no_variables_of_type!(fmi3GetInt16, mask::GET, "Int16", _v: *mut fmi3Int16, _n: usize);
no_variables_of_type!(fmi3GetUInt16, mask::GET, "UInt16", _v: *mut fmi3UInt16, _n: usize);
no_variables_of_type!(fmi3GetUInt32, mask::GET, "UInt32", _v: *mut fmi3UInt32, _n: usize);
no_variables_of_type!(fmi3GetInt64, mask::GET, "Int64", _v: *mut fmi3Int64, _n: usize);
no_variables_of_type!(fmi3GetUInt64, mask::GET, "UInt64", _v: *mut fmi3UInt64, _n: usize);
no_variables_of_type!(fmi3GetString, mask::GET, "String", _v: *mut fmi3String, _n: usize);
no_variables_of_type!(fmi3GetBinary, mask::GET, "Binary", _s: *mut usize, _v: *mut fmi3Binary, _n: usize);
no_variables_of_type!(fmi3GetClock, mask::GET, "Clock", _v: *mut fmi3Clock);
no_variables_of_type!(fmi3SetFloat32, mask::SET, "Float32", _v: *const fmi3Float32, _n: usize);
no_variables_of_type!(fmi3SetInt8, mask::SET, "Int8", _v: *const fmi3Int8, _n: usize);
no_variables_of_type!(fmi3SetUInt8, mask::SET, "UInt8", _v: *const fmi3UInt8, _n: usize);
no_variables_of_type!(fmi3SetInt16, mask::SET, "Int16", _v: *const fmi3Int16, _n: usize);
no_variables_of_type!(fmi3SetUInt16, mask::SET, "UInt16", _v: *const fmi3UInt16, _n: usize);
no_variables_of_type!(fmi3SetUInt32, mask::SET, "UInt32", _v: *const fmi3UInt32, _n: usize);
no_variables_of_type!(fmi3SetInt64, mask::SET, "Int64", _v: *const fmi3Int64, _n: usize);
no_variables_of_type!(fmi3SetUInt64, mask::SET, "UInt64", _v: *const fmi3UInt64, _n: usize);
no_variables_of_type!(fmi3SetString, mask::SET, "String", _v: *const fmi3String, _n: usize);
no_variables_of_type!(fmi3SetBinary, mask::SET, "Binary", _s: *const usize, _v: *const fmi3Binary, _n: usize);
no_variables_of_type!(fmi3SetClock, mask::SET, "Clock", _v: *const fmi3Clock);

// ---- FMU state ----

/// # Safety
/// `c` an instance; `FMUState` points to NULL or to a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    with_instance(c, "fmi3GetFMUState", mask::ANY, |i| {
        if FMUState.is_null() {
            return i.error("fmi3GetFMUState", "FMUState is NULL");
        }
        let saved = i.save();
        // SAFETY: `FMUState` is a valid pointer to an fmi3FMUState (FMI contract); a non-null
        // one came from Box::into_raw of a SavedState here and is not used concurrently.
        unsafe {
            if (*FMUState).is_null() {
                *FMUState = Box::into_raw(Box::new(saved)).cast::<c_void>();
            } else {
                *(*FMUState).cast::<SavedState>() = saved;
            }
        }
        fmi3OK
    })
}

/// # Safety
/// `c` an instance; `FMUState` a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, FMUState: fmi3FMUState) -> fmi3Status {
    with_instance(c, "fmi3SetFMUState", mask::ANY, |i| {
        if FMUState.is_null() {
            return i.error("fmi3SetFMUState", "FMUState is NULL");
        }
        // SAFETY: a non-null fmi3FMUState is a SavedState from fmi3GetFMUState or
        // fmi3DeserializeFMUState, not yet freed (FMI contract).
        let saved = unsafe { &*FMUState.cast::<SavedState>() };
        i.restore(saved)
    })
}

/// # Safety
/// `c` an instance; `FMUState` points to NULL or to a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    with_instance(c, "fmi3FreeFMUState", mask::ANY, |_| {
        // SAFETY: `FMUState` is NULL or points to NULL or to a SavedState from Box::into_raw
        // here, freed once: the pointer is set to NULL after.
        unsafe {
            if !FMUState.is_null() && !(*FMUState).is_null() {
                drop(Box::from_raw((*FMUState).cast::<SavedState>()));
                *FMUState = std::ptr::null_mut();
            }
        }
        fmi3OK
    })
}

/// # Safety
/// `c` an instance; `FMUState` a state from this library; `size` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(c: fmi3Instance, FMUState: fmi3FMUState, size: *mut usize) -> fmi3Status {
    const F: &str = "fmi3SerializedFMUStateSize";
    with_instance(c, F, mask::ANY, |i| {
        if FMUState.is_null() || size.is_null() {
            return i.error(F, "FMUState or size is NULL");
        }
        // SAFETY: as in fmi3SetFMUState.
        let saved = unsafe { &*FMUState.cast::<SavedState>() };
        match saved.to_bytes() {
            Ok(bytes) => {
                // SAFETY: `size` is non-null and writable (FMI contract).
                unsafe { *size = bytes.len() };
                fmi3OK
            }
            Err(e) => i.error(F, &e),
        }
    })
}

/// # Safety
/// `c` an instance; `FMUState` a state from this library; `serializedState` `size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(c: fmi3Instance, FMUState: fmi3FMUState, serializedState: *mut fmi3Byte, size: usize) -> fmi3Status {
    const F: &str = "fmi3SerializeFMUState";
    with_instance(c, F, mask::ANY, |i| {
        if FMUState.is_null() {
            return i.error(F, "FMUState is NULL");
        }
        // SAFETY: as in fmi3SetFMUState.
        let saved = unsafe { &*FMUState.cast::<SavedState>() };
        let bytes = match saved.to_bytes() {
            Ok(b) => b,
            Err(e) => return i.error(F, &e),
        };
        if size < bytes.len() {
            return i.error(F, &format!("size = {size} is less than fmi3SerializedFMUStateSize = {}", bytes.len()));
        }
        // SAFETY: `serializedState` has room for `size` >= bytes.len() bytes (FMI contract).
        match unsafe { slice_mut(serializedState, bytes.len()) } {
            Some(out) => {
                out.copy_from_slice(&bytes);
                fmi3OK
            }
            None => i.error(F, "serializedState is NULL"),
        }
    })
}

/// # Safety
/// `c` an instance; `serializedState` `size` bytes; `FMUState` points to NULL or to a state
/// from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    c: fmi3Instance,
    serializedState: *const fmi3Byte,
    size: usize,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    const F: &str = "fmi3DeserializeFMUState";
    with_instance(c, F, mask::ANY, |i| {
        if FMUState.is_null() {
            return i.error(F, "FMUState is NULL");
        }
        // SAFETY: `serializedState` holds `size` bytes (FMI contract).
        let Some(bytes) = (unsafe { slice(serializedState, size) }) else {
            return i.error(F, "serializedState is NULL");
        };
        let saved = match SavedState::from_bytes(bytes) {
            Ok(s) => s,
            Err(e) => return i.error(F, &e),
        };
        // SAFETY: as in fmi3GetFMUState.
        unsafe {
            if (*FMUState).is_null() {
                *FMUState = Box::into_raw(Box::new(saved)).cast::<c_void>();
            } else {
                *(*FMUState).cast::<SavedState>() = saved;
            }
        }
        fmi3OK
    })
}

// ---- stepping ----

/// # Safety
/// `c` an instance; the four out-pointers writable (NULL ones are skipped).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    c: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    with_instance(c, "fmi3DoStep", mask::DO_STEP, |i| {
        let status = i.do_step(currentCommunicationPoint, communicationStepSize);
        // SAFETY: each pointer is NULL or writable (FMI contract).
        unsafe {
            for p in [eventHandlingNeeded, terminateSimulation, earlyReturn] {
                if !p.is_null() {
                    *p = 0;
                }
            }
            if !lastSuccessfulTime.is_null() {
                *lastSuccessfulTime = i.time();
            }
        }
        status
    })
}

// ---- functions of features this FMU does not have: fmi3Error with a log line ----

macro_rules! unsupported {
    ($fname:ident, $($arg:ident: $t:ty),*) => {
        /// Not supported by this FMU: fmi3Error, with a log line.
        ///
        /// # Safety
        /// `c` an instance.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: fmi3Instance, $($arg: $t),*) -> fmi3Status {
            $(let _ = $arg;)*
            with_instance(c, stringify!($fname), mask::NONE, |_| fmi3Error)
        }
    };
}

unsupported!(fmi3EnterEventMode,);
unsupported!(fmi3EnterStepMode,);
unsupported!(fmi3EnterConfigurationMode,);
unsupported!(fmi3ExitConfigurationMode,);
unsupported!(fmi3EvaluateDiscreteStates,);
unsupported!(fmi3EnterContinuousTimeMode,);
unsupported!(fmi3GetNumberOfVariableDependencies, _vr: fmi3ValueReference, _n: *mut usize);
unsupported!(fmi3GetVariableDependencies, _vr: fmi3ValueReference, _ed: *mut usize, _vi: *mut fmi3ValueReference, _ei: *mut usize, _k: *mut fmi3DependencyKind, _n: usize);
unsupported!(fmi3GetDirectionalDerivative, _u: *const fmi3ValueReference, _nu: usize, _k: *const fmi3ValueReference, _nk: usize, _s: *const fmi3Float64, _ns: usize, _o: *mut fmi3Float64, _no: usize);
unsupported!(fmi3GetAdjointDerivative, _u: *const fmi3ValueReference, _nu: usize, _k: *const fmi3ValueReference, _nk: usize, _s: *const fmi3Float64, _ns: usize, _o: *mut fmi3Float64, _no: usize);
unsupported!(fmi3GetOutputDerivatives, _vr: *const fmi3ValueReference, _nvr: usize, _o: *const fmi3Int32, _v: *mut fmi3Float64, _n: usize);
unsupported!(fmi3GetIntervalDecimal, _vr: *const fmi3ValueReference, _nvr: usize, _i: *mut fmi3Float64, _q: *mut fmi3IntervalQualifier);
unsupported!(fmi3GetIntervalFraction, _vr: *const fmi3ValueReference, _nvr: usize, _counters: *mut fmi3UInt64, _r: *mut fmi3UInt64, _q: *mut fmi3IntervalQualifier);
unsupported!(fmi3GetShiftDecimal, _vr: *const fmi3ValueReference, _nvr: usize, _s: *mut fmi3Float64);
unsupported!(fmi3GetShiftFraction, _vr: *const fmi3ValueReference, _nvr: usize, _counters: *mut fmi3UInt64, _r: *mut fmi3UInt64);
unsupported!(fmi3SetIntervalDecimal, _vr: *const fmi3ValueReference, _nvr: usize, _i: *const fmi3Float64);
unsupported!(fmi3SetIntervalFraction, _vr: *const fmi3ValueReference, _nvr: usize, _counters: *const fmi3UInt64, _r: *const fmi3UInt64);
unsupported!(fmi3SetShiftDecimal, _vr: *const fmi3ValueReference, _nvr: usize, _s: *const fmi3Float64);
unsupported!(fmi3SetShiftFraction, _vr: *const fmi3ValueReference, _nvr: usize, _counters: *const fmi3UInt64, _r: *const fmi3UInt64);
unsupported!(fmi3UpdateDiscreteStates, _a: *mut fmi3Boolean, _b: *mut fmi3Boolean, _counters: *mut fmi3Boolean, _d: *mut fmi3Boolean, _e: *mut fmi3Boolean, _t: *mut fmi3Float64);
unsupported!(fmi3CompletedIntegratorStep, _n: fmi3Boolean, _e: *mut fmi3Boolean, _t: *mut fmi3Boolean);
unsupported!(fmi3SetTime, _t: fmi3Float64);
unsupported!(fmi3SetContinuousStates, _x: *const fmi3Float64, _n: usize);
unsupported!(fmi3GetContinuousStateDerivatives, _x: *mut fmi3Float64, _n: usize);
unsupported!(fmi3GetEventIndicators, _x: *mut fmi3Float64, _n: usize);
unsupported!(fmi3GetContinuousStates, _x: *mut fmi3Float64, _n: usize);
unsupported!(fmi3GetNominalsOfContinuousStates, _x: *mut fmi3Float64, _n: usize);
unsupported!(fmi3GetNumberOfEventIndicators, _n: *mut usize);
unsupported!(fmi3GetNumberOfContinuousStates, _n: *mut usize);
unsupported!(fmi3ActivateModelPartition, _clock: fmi3ValueReference, _t: fmi3Float64);

// ---- Rust-side inspection (not part of FMI) ----

/// The parameters the instance's controller was built with (`None` before
/// fmi3ExitInitializationMode).
///
/// # Safety
/// `c` must be an instance from fmi3InstantiateCoSimulation, not used concurrently.
pub unsafe fn controller_params(c: fmi3Instance) -> Option<Params> {
    if c.is_null() {
        return None;
    }
    // SAFETY: as in `with_instance`.
    let instance = unsafe { &*c.cast::<Instance>() };
    instance.controller_params()
}

/// Runs a panicking body through the guard every export uses, named as `fmi3DoStep` (lets
/// tests check that a panic becomes fmi3Error and poisons the instance).
///
/// # Safety
/// As [`controller_params`].
#[doc(hidden)]
pub unsafe fn panic_inside_guard_for_tests(c: fmi3Instance) -> fmi3Status {
    with_instance(c, "fmi3DoStep", mask::ANY, |_| panic!("deliberate test panic"))
}
