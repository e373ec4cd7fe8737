//! The 34 functions of FMI 2.0 Co-Simulation (25 common + 9 co-simulation), exported with
//! their C names. Each one turns its pointers into references and slices, checks the state
//! mask, and calls [`Instance`] inside `catch_unwind`: a panic becomes `fmi2Error` and a log
//! line, and the instance then accepts only `fmi2Reset` and `fmi2FreeInstance`.

use std::ffi::{CStr, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

use super::instance::{Instance, mask};
use super::state::SavedState;
use super::types::*;
use crate::control::Params;

use fmi2Status::{fmi2Error, fmi2OK};

fn panic_message(payload: &(dyn std::any::Any + Send)) -> &str {
    payload.downcast_ref::<&str>().copied().or_else(|| payload.downcast_ref::<String>().map(String::as_str)).unwrap_or("unknown panic")
}

/// Runs `body` on the instance `c` if `function` is allowed in its mode.
fn with_instance(c: fmi2Component, function: &str, allowed: u32, body: impl FnOnce(&mut Instance) -> fmi2Status) -> fmi2Status {
    if c.is_null() {
        return fmi2Error;
    }
    // SAFETY: a non-null `fmi2Component` is, by the FMI contract, a pointer this library
    // returned from fmi2Instantiate (Box::into_raw) and not yet passed to fmi2FreeInstance; the
    // standard forbids calling one instance from two threads at once, so this is the only
    // reference to it for the duration of the call.
    let instance = unsafe { &mut *c.cast::<Instance>() };
    let result = catch_unwind(AssertUnwindSafe(|| match instance.check(function, allowed) {
        Ok(()) => body(instance),
        Err(status) => status,
    }));
    match result {
        Ok(status) => status,
        Err(payload) => {
            instance.poisoned = true;
            instance.mode = super::state::Mode::Error;
            let msg = panic_message(payload.as_ref());
            let _ = catch_unwind(AssertUnwindSafe(|| {
                instance.error(function, &format!("internal error ({msg}); only fmi2Reset and fmi2FreeInstance are accepted now"))
            }));
            fmi2Error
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
unsafe fn copy_string(s: fmi2String) -> Option<String> {
    if s.is_null() {
        return None;
    }
    // SAFETY: guaranteed by the caller.
    Some(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
}

// ---- inquire platform and version ----

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const std::ffi::c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const std::ffi::c_char {
    c"2.0".as_ptr()
}

// ---- creation and destruction ----

/// # Safety
/// The string arguments must be NULL or NUL-terminated; `functions` must be NULL or point to
/// an `fmi2CallbackFunctions` whose logger, if set, stays callable until fmi2FreeInstance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let result = catch_unwind(|| {
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        // SAFETY: non-null, and by the contract above a valid fmi2CallbackFunctions; copied.
        let f = unsafe { *functions };
        // SAFETY: the strings are NULL or NUL-terminated (contract above); each is copied.
        let (name, guid, location) =
            unsafe { (copy_string(instanceName).unwrap_or_default(), copy_string(fmuGUID), copy_string(fmuResourceLocation)) };
        match Instance::instantiate(name, fmuType, guid, location, f.logger, f.componentEnvironment, loggingOn != fmi2False) {
            Some(instance) => Box::into_raw(instance).cast::<c_void>(),
            None => std::ptr::null_mut(),
        }
    });
    result.unwrap_or(std::ptr::null_mut())
}

/// # Safety
/// `c` must be NULL or an instance from fmi2Instantiate, not used afterwards.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    // SAFETY: `c` came from Box::into_raw in fmi2Instantiate and is freed exactly once (the
    // caller does not use it again).
    let instance = unsafe { Box::from_raw(c.cast::<Instance>()) };
    let _ = catch_unwind(AssertUnwindSafe(|| drop(instance)));
}

/// # Safety
/// `c` an instance; `categories` NULL or `nCategories` NULL-or-NUL-terminated strings.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    with_instance(c, "fmi2SetDebugLogging", mask::SET_DEBUG_LOGGING, |i| {
        // SAFETY: `categories` holds `nCategories` strings (FMI contract).
        let Some(list) = (unsafe { slice(categories, nCategories) }) else {
            return i.error("fmi2SetDebugLogging", "categories is NULL");
        };
        // SAFETY: each entry is NULL or NUL-terminated (FMI contract); copied.
        let names: Vec<Option<String>> = list.iter().map(|&s| unsafe { copy_string(s) }).collect();
        i.set_debug_logging(loggingOn != fmi2False, &names)
    })
}

// ---- initialization, termination, reset ----

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _toleranceDefined: fmi2Boolean,
    _tolerance: fmi2Real,
    startTime: fmi2Real,
    _stopTimeDefined: fmi2Boolean,
    _stopTime: fmi2Real,
) -> fmi2Status {
    with_instance(c, "fmi2SetupExperiment", mask::SETUP_EXPERIMENT, |i| i.setup_experiment(startTime))
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2EnterInitializationMode", mask::ENTER_INITIALIZATION_MODE, Instance::enter_initialization_mode)
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2ExitInitializationMode", mask::EXIT_INITIALIZATION_MODE, Instance::exit_initialization_mode)
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2Terminate", mask::TERMINATE, Instance::terminate)
}

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2Reset", mask::RESET, Instance::reset)
}

// ---- getters and setters ----

macro_rules! getter {
    ($fname:ident, $t:ty, $method:ident) => {
        /// # Safety
        /// `c` an instance; `vr` and `value` arrays of `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut $t) -> fmi2Status {
            const F: &str = stringify!($fname);
            with_instance(c, F, mask::GET, |i| {
                // SAFETY: `vr` holds `nvr` value references and `value` room for `nvr` values,
                // distinct arrays (FMI contract).
                match unsafe { (slice(vr, nvr), slice_mut(value, nvr)) } {
                    (Some(vr), Some(value)) => i.$method(vr, value),
                    _ => i.error(F, "vr or value is NULL"),
                }
            })
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty, $method:ident) => {
        /// # Safety
        /// `c` an instance; `vr` and `value` arrays of `nvr` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const $t) -> fmi2Status {
            const F: &str = stringify!($fname);
            with_instance(c, F, mask::SET, |i| {
                // SAFETY: `vr` and `value` hold `nvr` elements each (FMI contract).
                match unsafe { (slice(vr, nvr), slice(value, nvr)) } {
                    (Some(vr), Some(value)) => i.$method(vr, value),
                    _ => i.error(F, "vr or value is NULL"),
                }
            })
        }
    };
}

getter!(fmi2GetReal, fmi2Real, get_real);
getter!(fmi2GetInteger, fmi2Integer, get_integer);
getter!(fmi2GetBoolean, fmi2Boolean, get_boolean);
setter!(fmi2SetReal, fmi2Real, set_real);
setter!(fmi2SetInteger, fmi2Integer, set_integer);
setter!(fmi2SetBoolean, fmi2Boolean, set_boolean);

/// # Safety
/// `c` an instance; `vr` and `value` arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, _value: *mut fmi2String) -> fmi2Status {
    with_instance(c, "fmi2GetString", mask::GET, |i| {
        // SAFETY: `vr` holds `nvr` value references (FMI contract).
        match unsafe { slice(vr, nvr) } {
            Some([]) => fmi2OK,
            Some([first, ..]) => i.error("fmi2GetString", &format!("value reference {first} is not a String variable (this FMU has none)")),
            None => i.error("fmi2GetString", "vr is NULL"),
        }
    })
}

/// # Safety
/// `c` an instance; `vr` and `value` arrays of `nvr` elements.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, _value: *const fmi2String) -> fmi2Status {
    with_instance(c, "fmi2SetString", mask::SET, |i| {
        // SAFETY: `vr` holds `nvr` value references (FMI contract).
        match unsafe { slice(vr, nvr) } {
            Some([]) => fmi2OK,
            Some([first, ..]) => i.error("fmi2SetString", &format!("value reference {first} is not a String variable (this FMU has none)")),
            None => i.error("fmi2SetString", "vr is NULL"),
        }
    })
}

// ---- FMU state ----

/// # Safety
/// `c` an instance; `FMUstate` points to NULL or to a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    with_instance(c, "fmi2GetFMUstate", mask::FMU_STATE, |i| {
        if FMUstate.is_null() {
            return i.error("fmi2GetFMUstate", "FMUstate is NULL");
        }
        let saved = i.save();
        // SAFETY: `FMUstate` is a valid pointer to an fmi2FMUstate (FMI contract); a non-null
        // one came from Box::into_raw of a SavedState here and is not used concurrently.
        unsafe {
            if (*FMUstate).is_null() {
                *FMUstate = Box::into_raw(Box::new(saved)).cast::<c_void>();
            } else {
                *(*FMUstate).cast::<SavedState>() = saved;
            }
        }
        fmi2OK
    })
}

/// # Safety
/// `c` an instance; `FMUstate` a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    with_instance(c, "fmi2SetFMUstate", mask::FMU_STATE, |i| {
        if FMUstate.is_null() {
            return i.error("fmi2SetFMUstate", "FMUstate is NULL");
        }
        // SAFETY: a non-null fmi2FMUstate is a SavedState from fmi2GetFMUstate or
        // fmi2DeSerializeFMUstate, not yet freed (FMI contract).
        let saved = unsafe { &*FMUstate.cast::<SavedState>() };
        i.restore(saved)
    })
}

/// # Safety
/// `c` an instance; `FMUstate` points to NULL or to a state from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    with_instance(c, "fmi2FreeFMUstate", mask::FMU_STATE, |_| {
        // SAFETY: `FMUstate` is NULL or points to NULL or to a SavedState from Box::into_raw
        // here, freed once: the pointer is set to NULL after.
        unsafe {
            if !FMUstate.is_null() && !(*FMUstate).is_null() {
                drop(Box::from_raw((*FMUstate).cast::<SavedState>()));
                *FMUstate = std::ptr::null_mut();
            }
        }
        fmi2OK
    })
}

/// # Safety
/// `c` an instance; `FMUstate` a state from this library; `size` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: fmi2Component, FMUstate: fmi2FMUstate, size: *mut usize) -> fmi2Status {
    const F: &str = "fmi2SerializedFMUstateSize";
    with_instance(c, F, mask::FMU_STATE, |i| {
        if FMUstate.is_null() || size.is_null() {
            return i.error(F, "FMUstate or size is NULL");
        }
        // SAFETY: as in fmi2SetFMUstate.
        let saved = unsafe { &*FMUstate.cast::<SavedState>() };
        match saved.to_bytes() {
            Ok(bytes) => {
                // SAFETY: `size` is non-null and writable (FMI contract).
                unsafe { *size = bytes.len() };
                fmi2OK
            }
            Err(e) => i.error(F, &e),
        }
    })
}

/// # Safety
/// `c` an instance; `FMUstate` a state from this library; `serializedState` `size` bytes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    const F: &str = "fmi2SerializeFMUstate";
    with_instance(c, F, mask::FMU_STATE, |i| {
        if FMUstate.is_null() {
            return i.error(F, "FMUstate is NULL");
        }
        // SAFETY: as in fmi2SetFMUstate.
        let saved = unsafe { &*FMUstate.cast::<SavedState>() };
        let bytes = match saved.to_bytes() {
            Ok(b) => b,
            Err(e) => return i.error(F, &e),
        };
        if size < bytes.len() {
            return i.error(F, &format!("size = {size} is less than fmi2SerializedFMUstateSize = {}", bytes.len()));
        }
        // SAFETY: `serializedState` has room for `size` ≥ bytes.len() bytes (FMI contract).
        match unsafe { slice_mut(serializedState.cast::<u8>(), bytes.len()) } {
            Some(out) => {
                out.copy_from_slice(&bytes);
                fmi2OK
            }
            None => i.error(F, "serializedState is NULL"),
        }
    })
}

/// # Safety
/// `c` an instance; `serializedState` `size` bytes; `FMUstate` points to NULL or to a state
/// from this library.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    const F: &str = "fmi2DeSerializeFMUstate";
    with_instance(c, F, mask::FMU_STATE, |i| {
        if FMUstate.is_null() {
            return i.error(F, "FMUstate is NULL");
        }
        // SAFETY: `serializedState` holds `size` bytes (FMI contract).
        let Some(bytes) = (unsafe { slice(serializedState.cast::<u8>(), size) }) else {
            return i.error(F, "serializedState is NULL");
        };
        let saved = match SavedState::from_bytes(bytes) {
            Ok(s) => s,
            Err(e) => return i.error(F, &e),
        };
        // SAFETY: as in fmi2GetFMUstate.
        unsafe {
            if (*FMUstate).is_null() {
                *FMUstate = Box::into_raw(Box::new(saved)).cast::<c_void>();
            } else {
                *(*FMUstate).cast::<SavedState>() = saved;
            }
        }
        fmi2OK
    })
}

// ---- not supported: derivatives ----

/// Not supported (`providesDirectionalDerivative = false`): fmi2Error.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _vUnknown_ref: *const fmi2ValueReference,
    _nUnknown: usize,
    _vKnown_ref: *const fmi2ValueReference,
    _nKnown: usize,
    _dvKnown: *const fmi2Real,
    _dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    with_instance(c, "fmi2GetDirectionalDerivative", mask::DIRECTIONAL_DERIVATIVE, |i| {
        i.error("fmi2GetDirectionalDerivative", "not supported (providesDirectionalDerivative = false)")
    })
}

/// Not supported (`canInterpolateInputs = false`): fmi2Error.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    with_instance(c, "fmi2SetRealInputDerivatives", mask::SET_REAL_INPUT_DERIVATIVES, |i| {
        i.error("fmi2SetRealInputDerivatives", "not supported (canInterpolateInputs = false)")
    })
}

/// Not supported (`maxOutputDerivativeOrder = 0`): fmi2Error.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    with_instance(c, "fmi2GetRealOutputDerivatives", mask::GET_REAL_OUTPUT_DERIVATIVES, |i| {
        i.error("fmi2GetRealOutputDerivatives", "not supported (maxOutputDerivativeOrder = 0)")
    })
}

// ---- stepping ----

/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    with_instance(c, "fmi2DoStep", mask::DO_STEP, |i| i.do_step(currentCommunicationPoint, communicationStepSize))
}

/// Steps are synchronous, so there is never one to cancel: the mask refuses every call.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2CancelStep", mask::CANCEL_STEP, |_| fmi2Error)
}

/// # Safety
/// `c` an instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2Status) -> fmi2Status {
    with_instance(c, "fmi2GetStatus", mask::GET_STATUS, |i| {
        i.error("fmi2GetStatus", &format!("status kind {s} not available: fmi2DoStep never returns fmi2Pending"))
    })
}

/// `fmi2LastSuccessfulTime`: the FMU's time (the end of the last step).
///
/// # Safety
/// `c` an instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Real) -> fmi2Status {
    with_instance(c, "fmi2GetRealStatus", mask::GET_STATUS, |i| {
        if s != fmi2LastSuccessfulTime || value.is_null() {
            return i.error("fmi2GetRealStatus", &format!("status kind {s} is not available as a Real (only fmi2LastSuccessfulTime = 2)"));
        }
        // SAFETY: `value` is non-null and writable (FMI contract).
        unsafe { *value = i.time() };
        fmi2OK
    })
}

/// Not available: fmi2Error.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2Integer) -> fmi2Status {
    with_instance(c, "fmi2GetIntegerStatus", mask::GET_STATUS, |i| {
        i.error("fmi2GetIntegerStatus", &format!("status kind {s} is not available as an Integer"))
    })
}

/// `fmi2Terminated`: always false (the controller never asks to end the simulation).
///
/// # Safety
/// `c` an instance; `value` writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Boolean) -> fmi2Status {
    with_instance(c, "fmi2GetBooleanStatus", mask::GET_STATUS, |i| {
        if s != fmi2Terminated || value.is_null() {
            return i.error("fmi2GetBooleanStatus", &format!("status kind {s} is not available as a Boolean (only fmi2Terminated = 3)"));
        }
        // SAFETY: `value` is non-null and writable (FMI contract).
        unsafe { *value = fmi2False };
        fmi2OK
    })
}

/// Not available: fmi2Error.
///
/// # Safety
/// `c` an instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(c: fmi2Component, s: fmi2StatusKind, _value: *mut fmi2String) -> fmi2Status {
    with_instance(c, "fmi2GetStringStatus", mask::GET_STATUS, |i| {
        i.error("fmi2GetStringStatus", &format!("status kind {s} is not available as a String"))
    })
}

// ---- Rust-side inspection (not part of FMI) ----

/// The parameters the instance's controller was built with (`None` before
/// fmi2ExitInitializationMode): lets tests check that a value set through fmi2Set* reached
/// the controller.
///
/// # Safety
/// `c` must be an instance from fmi2Instantiate, not used concurrently.
pub unsafe fn controller_params(c: fmi2Component) -> Option<Params> {
    if c.is_null() {
        return None;
    }
    // SAFETY: as in `with_instance`.
    let instance = unsafe { &*c.cast::<Instance>() };
    instance.controller_params()
}

/// Runs a panicking body through the guard every export uses, named as `fmi2DoStep` (lets
/// tests check that a panic becomes fmi2Error and poisons the instance).
///
/// # Safety
/// As [`controller_params`].
#[doc(hidden)]
pub unsafe fn panic_inside_guard_for_tests(c: fmi2Component) -> fmi2Status {
    with_instance(c, "fmi2DoStep", mask::ANY, |_| panic!("deliberate test panic"))
}
