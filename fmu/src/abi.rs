//! The C ABI: every one of the 34 common and Co-Simulation functions of
//! `fmi2Functions.h`, exported with its exact C signature (checked by a test
//! that compiles the cbindgen header together with the official headers).
//! Every call is checked (instance pointer, state, arguments) and runs
//! inside `catch_unwind`: misuse gets a status and a message through the
//! logger callback, never a crash. What a failure returns:
//!
//! - fmi2Discard for a value outside its range or domain (min/max, not
//!   finite) and for a step that cannot reach its end (the instance then
//!   holds the state at fmi2LastSuccessfulTime);
//! - fmi2Error for a call that is wrong (state, value reference, null
//!   pointer): refused before anything changed, so the instance stays
//!   usable; and for the rare failure that may leave it inconsistent, after
//!   which only reset, free and FMU state restore are allowed.

use crate::instance::{Fail, Instance, Phase, Snapshot};
use crate::shared;
use std::collections::HashSet;
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Mutex, OnceLock};

pub type fmi2Component = *mut c_void;
pub type fmi2ComponentEnvironment = *mut c_void;
pub type fmi2FMUstate = *mut c_void;
pub type fmi2ValueReference = c_uint;
pub type fmi2Real = f64;
pub type fmi2Integer = c_int;
pub type fmi2Boolean = c_int;
pub type fmi2Char = c_char;
pub type fmi2String = *const fmi2Char;
pub type fmi2Byte = c_char;
/// A C enum in fmi2FunctionTypes.h (int-sized).
pub type fmi2Status = c_int;
pub type fmi2Type = c_int;
pub type fmi2StatusKind = c_int;

pub const fmi2OK: fmi2Status = 0;
pub const fmi2Warning: fmi2Status = 1;
pub const fmi2Discard: fmi2Status = 2;
pub const fmi2Error: fmi2Status = 3;
pub const fmi2Fatal: fmi2Status = 4;
pub const fmi2Pending: fmi2Status = 5;
pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;
pub const fmi2DoStepStatus: fmi2StatusKind = 0;
pub const fmi2PendingStatus: fmi2StatusKind = 1;
pub const fmi2LastSuccessfulTime: fmi2StatusKind = 2;
pub const fmi2Terminated: fmi2StatusKind = 3;
const TRUE: fmi2Boolean = 1;
const FALSE: fmi2Boolean = 0;

pub type fmi2CallbackLogger = Option<
    unsafe extern "C" fn(
        fmi2ComponentEnvironment,
        fmi2String,
        fmi2Status,
        fmi2String,
        fmi2String,
        ...
    ),
>;
pub type fmi2CallbackAllocateMemory = Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>;
pub type fmi2CallbackFreeMemory = Option<unsafe extern "C" fn(*mut c_void)>;
pub type fmi2StepFinished = Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>;

#[repr(C)]
pub struct fmi2CallbackFunctions {
    pub logger: fmi2CallbackLogger,
    pub allocateMemory: fmi2CallbackAllocateMemory,
    pub freeMemory: fmi2CallbackFreeMemory,
    pub stepFinished: fmi2StepFinished,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

const CATEGORIES: [&str; 5] = [
    "logStatusError",
    "logStatusWarning",
    "logStatusDiscard",
    "logEvents",
    "logCalls",
];
const LOG_CALLS: usize = 4;

/// What a component pointer points to.
struct Component {
    inst: Instance,
    name: CString,
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
    logging_on: bool,
    enabled: [bool; 5],
    /// FMU states handed out by this instance (so foreign ones are refused).
    states: HashSet<usize>,
}

fn status_name(s: fmi2Status) -> &'static str {
    [
        "fmi2OK",
        "fmi2Warning",
        "fmi2Discard",
        "fmi2Error",
        "fmi2Fatal",
        "fmi2Pending",
    ]
    .get(s as usize)
    .copied()
    .unwrap_or("unknown status")
}

impl Component {
    fn log(&self, status: fmi2Status, category: &str, msg: &str) {
        let Some(logger) = self.logger else { return };
        let k = CATEGORIES.iter().position(|c| *c == category).unwrap_or(0);
        // Problems are always reported; the rest when the host asked for it.
        let always = status >= fmi2Warning && k < 3;
        if !(always || self.logging_on && self.enabled[k]) {
            return;
        }
        // The logger formats like printf: escape '%'.
        let text = CString::new(msg.replace('%', "%%").replace('\0', " ")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        // SAFETY: the master gave this callback for this purpose; both
        // strings are NUL-terminated and live across the call.
        unsafe {
            logger(
                self.env,
                self.name.as_ptr(),
                status,
                cat.as_ptr(),
                text.as_ptr(),
            )
        };
    }

    /// The status of a failure; logs it and moves the instance to the
    /// state the failure leaves it in.
    fn fail(&mut self, func: &str, f: &Fail) -> fmi2Status {
        let (status, category) = match f {
            Fail::Refused(_) => (fmi2Error, "logStatusError"),
            Fail::Discard(_) => (fmi2Discard, "logStatusDiscard"),
            Fail::StepFailed(_) => {
                self.inst.phase = Phase::StepFailed;
                (fmi2Discard, "logStatusDiscard")
            }
            Fail::Broken(_) => {
                self.inst.phase = Phase::Error;
                (fmi2Error, "logStatusError")
            }
        };
        self.log(status, category, &format!("{func}: {}", f.message()));
        status
    }
}

static LIVE: OnceLock<Mutex<HashSet<usize>>> = OnceLock::new();

fn live() -> &'static Mutex<HashSet<usize>> {
    LIVE.get_or_init(|| Mutex::new(HashSet::new()))
}

/// Runs when the library is unloaded (dlclose) or the process exits: frees
/// the registry of instances and the model cache, which would otherwise be
/// lost with the library's memory.
extern "C" fn release_on_unload() {
    if let Some(l) = LIVE.get()
        && let Ok(mut l) = l.lock()
    {
        *l = HashSet::new();
    }
    shared::clear_cache();
}

#[used]
#[unsafe(link_section = ".fini_array")]
static RELEASE_ON_UNLOAD: extern "C" fn() = release_on_unload;

fn is_live(c: fmi2Component) -> bool {
    !c.is_null()
        && live()
            .lock()
            .map(|l| l.contains(&(c as usize)))
            .unwrap_or(false)
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic".into()
    }
}

/// Runs `f` on a live component in one of the `allowed` phases; failures
/// and panics become a status with a logged message. With logCalls on,
/// each call is logged once it has returned, with its status.
fn call(
    c: fmi2Component,
    func: &str,
    allowed: &[Phase],
    f: impl FnOnce(&mut Component) -> Result<fmi2Status, Fail>,
) -> fmi2Status {
    if !is_live(c) {
        eprintln!(
            "msk-fmu: {func}: {} instance pointer",
            if c.is_null() {
                "null"
            } else {
                "unknown (freed or foreign)"
            }
        );
        return fmi2Error;
    }
    // SAFETY: `c` is a live Box<Component> from fmi2Instantiate; FMI
    // forbids concurrent calls on one instance.
    let comp = unsafe { &mut *(c as *mut Component) };
    let status = if !allowed.contains(&comp.inst.phase) {
        let phase = comp.inst.phase;
        comp.fail(
            func,
            &Fail::Refused(format!("not allowed in state {phase:?}")),
        )
    } else {
        let r = catch_unwind(AssertUnwindSafe(|| f(&mut *comp)));
        // SAFETY: as above; the closure's borrow has ended.
        let comp = unsafe { &mut *(c as *mut Component) };
        match r {
            Ok(Ok(s)) => s,
            Ok(Err(e)) => comp.fail(func, &e),
            Err(p) => comp.fail(
                func,
                &Fail::Broken(format!("internal error: {}", panic_text(&*p))),
            ),
        }
    };
    // SAFETY: as above.
    let comp = unsafe { &mut *(c as *mut Component) };
    if comp.logging_on && comp.enabled[LOG_CALLS] {
        comp.log(
            status,
            "logCalls",
            &format!("{func} -> {}", status_name(status)),
        );
    }
    status
}

const ANY: &[Phase] = &[
    Phase::Instantiated,
    Phase::InitializationMode,
    Phase::StepComplete,
    Phase::StepFailed,
    Phase::Terminated,
    Phase::Error,
];
const SETTABLE: &[Phase] = &[
    Phase::Instantiated,
    Phase::InitializationMode,
    Phase::StepComplete,
];
const READABLE: &[Phase] = &[
    Phase::InitializationMode,
    Phase::StepComplete,
    Phase::StepFailed,
    Phase::Terminated,
    Phase::Error,
];

/// A slice from a C array, refusing null with n > 0.
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], String> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() {
        return Err(format!("{what} is null with {n} elements"));
    }
    // SAFETY: the caller passes an array of n elements (FMI contract).
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], String> {
    if n == 0 {
        return Ok(&mut []);
    }
    if p.is_null() {
        return Err(format!("{what} is null with {n} elements"));
    }
    // SAFETY: as in `slice`.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

unsafe fn text(s: fmi2String) -> Option<String> {
    if s.is_null() {
        None
    } else {
        // SAFETY: a NUL-terminated C string from the master.
        Some(unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned())
    }
}

// ---------------------------------------------------------------------------
// Common functions
// ---------------------------------------------------------------------------

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    call(c, "fmi2SetDebugLogging", ANY, |comp| {
        let cats = unsafe { slice(categories, nCategories, "categories")? };
        let mut enabled = [nCategories == 0; 5];
        for &p in cats {
            let name = unsafe { text(p) }.ok_or("null category name")?;
            let k = CATEGORIES.iter().position(|c| *c == name).ok_or_else(|| {
                format!(
                    "unknown log category `{name}` (known: {})",
                    CATEGORIES.join(", ")
                )
            })?;
            enabled[k] = true;
        }
        comp.logging_on = loggingOn != FALSE;
        comp.enabled = enabled;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let _ = visible;
    let r = catch_unwind(AssertUnwindSafe(|| {
        let name = unsafe { text(instanceName) }.unwrap_or_default();
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            // SAFETY: a struct the master owns for the duration of the call; we copy it.
            let f = unsafe { &*functions };
            (f.logger, f.componentEnvironment)
        };
        let report = |msg: &str| {
            if let Some(l) = logger {
                let n = CString::new(name.clone()).unwrap_or_default();
                let m = CString::new(format!("fmi2Instantiate: {msg}").replace('%', "%%"))
                    .unwrap_or_default();
                unsafe {
                    l(
                        env,
                        n.as_ptr(),
                        fmi2Error,
                        c"logStatusError".as_ptr(),
                        m.as_ptr(),
                    )
                };
            } else {
                eprintln!("msk-fmu: fmi2Instantiate: {msg}");
            }
        };
        if fmuType != fmi2CoSimulation {
            report(&format!(
                "fmuType {fmuType}: this FMU supports Co-Simulation (fmi2CoSimulation = 1) only"
            ));
            return std::ptr::null_mut();
        }
        let Some(guid) = (unsafe { text(fmuGUID) }) else {
            report("fmuGUID is null");
            return std::ptr::null_mut();
        };
        let Some(loc) = (unsafe { text(fmuResourceLocation) }) else {
            report("fmuResourceLocation is null");
            return std::ptr::null_mut();
        };
        let shared = match shared::resource_path(&loc).and_then(|p| shared::load_shared(&p, &guid))
        {
            Ok(s) => s,
            Err(e) => {
                report(&e);
                return std::ptr::null_mut();
            }
        };
        let comp = Box::new(Component {
            inst: Instance::new(shared),
            name: CString::new(name.replace('\0', " ")).unwrap_or_default(),
            logger,
            env,
            logging_on: loggingOn != FALSE,
            enabled: [true; 5],
            states: HashSet::new(),
        });
        let p = Box::into_raw(comp) as fmi2Component;
        match live().lock() {
            Ok(mut l) => {
                l.insert(p as usize);
            }
            Err(_) => {
                // SAFETY: just created above, not yet shared.
                drop(unsafe { Box::from_raw(p as *mut Component) });
                return std::ptr::null_mut();
            }
        }
        p
    }));
    r.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let removed = live()
        .lock()
        .map(|mut l| l.remove(&(c as usize)))
        .unwrap_or(false);
    if !removed {
        eprintln!("msk-fmu: fmi2FreeInstance: unknown (freed or foreign) instance pointer");
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: removed from the live set, so this is the only owner.
        let comp = unsafe { Box::from_raw(c as *mut Component) };
        for s in &comp.states {
            // SAFETY: every entry is a Box<Snapshot> this instance created.
            drop(unsafe { Box::from_raw(*s as *mut Snapshot) });
        }
        drop(comp);
    }));
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetupExperiment", &[Phase::Instantiated], |comp| {
        let tol = if toleranceDefined != FALSE {
            Some(tolerance)
        } else {
            None
        };
        let stop = if stopTimeDefined != FALSE {
            Some(stopTime)
        } else {
            None
        };
        comp.inst.setup(tol, startTime, stop)?;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    call(
        c,
        "fmi2EnterInitializationMode",
        &[Phase::Instantiated],
        |comp| {
            comp.inst.phase = Phase::InitializationMode;
            Ok(fmi2OK)
        },
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    call(
        c,
        "fmi2ExitInitializationMode",
        &[Phase::InitializationMode],
        |comp| {
            comp.inst.exit_init()?;
            comp.inst.phase = Phase::StepComplete;
            Ok(fmi2OK)
        },
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    call(
        c,
        "fmi2Terminate",
        &[Phase::StepComplete, Phase::StepFailed],
        |comp| {
            comp.inst.phase = Phase::Terminated;
            Ok(fmi2OK)
        },
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2Reset", ANY, |comp| {
        comp.inst.reset();
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetReal", READABLE, |comp| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let out = unsafe { slice_mut(value, nvr, "value")? };
        for (k, &r) in vr.iter().enumerate() {
            out[k] = comp.inst.get_real(r)?;
        }
        Ok(fmi2OK)
    })
}

fn no_variables(kind: &str, vr: &[fmi2ValueReference]) -> Result<fmi2Status, Fail> {
    match vr.first() {
        None => Ok(fmi2OK),
        Some(r) => {
            Err(format!("unknown value reference {r}: this FMU has no {kind} variables").into())
        }
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    call(c, "fmi2GetInteger", READABLE, |_| {
        let _ = unsafe { slice_mut(value, nvr, "value")? };
        no_variables("Integer", unsafe { slice(vr, nvr, "vr")? })
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2GetBoolean", READABLE, |_| {
        let _ = unsafe { slice_mut(value, nvr, "value")? };
        no_variables("Boolean", unsafe { slice(vr, nvr, "vr")? })
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    call(c, "fmi2GetString", READABLE, |_| {
        let _ = unsafe { slice_mut(value, nvr, "value")? };
        no_variables("String", unsafe { slice(vr, nvr, "vr")? })
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetReal", SETTABLE, |comp| {
        let vr = unsafe { slice(vr, nvr, "vr")? };
        let vals = unsafe { slice(value, nvr, "value")? };
        // All or nothing: a refused value leaves every variable as it was.
        for (&r, &v) in vr.iter().zip(vals) {
            comp.inst.check_set(r, v)?;
        }
        for (&r, &v) in vr.iter().zip(vals) {
            comp.inst.set_real(r, v)?;
        }
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    call(c, "fmi2SetInteger", SETTABLE, |_| {
        let _ = unsafe { slice(value, nvr, "value")? };
        no_variables("Integer", unsafe { slice(vr, nvr, "vr")? })
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2SetBoolean", SETTABLE, |_| {
        let _ = unsafe { slice(value, nvr, "value")? };
        no_variables("Boolean", unsafe { slice(vr, nvr, "vr")? })
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    call(c, "fmi2SetString", SETTABLE, |_| {
        let _ = unsafe { slice(value, nvr, "value")? };
        no_variables("String", unsafe { slice(vr, nvr, "vr")? })
    })
}

// ---------------------------------------------------------------------------
// FMU state
// ---------------------------------------------------------------------------

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    call(c, "fmi2GetFMUstate", ANY, |comp| {
        if FMUstate.is_null() {
            return Err("FMUstate is null".into());
        }
        let snap = comp.inst.snapshot();
        // SAFETY: non-null pointer to the master's fmi2FMUstate variable.
        let cur = unsafe { *FMUstate };
        if !cur.is_null() && comp.states.contains(&(cur as usize)) {
            // Update in place, as the standard allows.
            unsafe { *(cur as *mut Snapshot) = snap };
        } else {
            let p = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
            comp.states.insert(p as usize);
            unsafe { *FMUstate = p };
        }
        Ok(fmi2OK)
    })
}

fn owned_state(comp: &Component, s: fmi2FMUstate) -> Result<&Snapshot, String> {
    if s.is_null() {
        return Err("FMUstate is null".into());
    }
    if !comp.states.contains(&(s as usize)) {
        return Err("FMUstate was not created by this instance (or was freed)".into());
    }
    // SAFETY: a live Box<Snapshot> this instance created; it is freed only
    // through `comp` (fmi2FreeFMUstate, fmi2FreeInstance), so it outlives
    // the borrow of `comp` the result is tied to.
    Ok(unsafe { &*(s as *const Snapshot) })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    call(c, "fmi2SetFMUstate", ANY, |comp| {
        let snap = owned_state(comp, FMUstate)?.clone();
        comp.inst.restore(&snap)?;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: fmi2Component,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    call(c, "fmi2FreeFMUstate", ANY, |comp| {
        if FMUstate.is_null() {
            return Err("FMUstate is null".into());
        }
        let s = unsafe { *FMUstate };
        if s.is_null() {
            return Ok(fmi2OK);
        }
        owned_state(comp, s)?;
        comp.states.remove(&(s as usize));
        // SAFETY: owned by this instance, removed from its set.
        drop(unsafe { Box::from_raw(s as *mut Snapshot) });
        unsafe { *FMUstate = std::ptr::null_mut() };
        Ok(fmi2OK)
    })
}

const MAGIC: &[u8; 8] = b"MSKFMUS1";

fn serialize(s: &Snapshot) -> Result<Vec<u8>, String> {
    let mut v = MAGIC.to_vec();
    serde_json::to_writer(&mut v, s).map_err(|e| format!("cannot serialise the FMU state: {e}"))?;
    Ok(v)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    call(c, "fmi2SerializedFMUstateSize", ANY, |comp| {
        if size.is_null() {
            return Err("size is null".into());
        }
        let n = serialize(owned_state(comp, FMUstate)?)?.len();
        unsafe { *size = n };
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    call(c, "fmi2SerializeFMUstate", ANY, |comp| {
        let bytes = serialize(owned_state(comp, FMUstate)?)?;
        if size < bytes.len() {
            return Err(format!(
                "buffer of {size} bytes is too small: {} needed (fmi2SerializedFMUstateSize)",
                bytes.len()
            )
            .into());
        }
        let out = unsafe { slice_mut(serializedState as *mut u8, bytes.len(), "serializedState")? };
        out.copy_from_slice(&bytes);
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    call(c, "fmi2DeSerializeFMUstate", ANY, |comp| {
        if FMUstate.is_null() {
            return Err("FMUstate is null".into());
        }
        let bytes = unsafe { slice(serializedState as *const u8, size, "serializedState")? };
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return Err("not a serialised msk FMU state".into());
        }
        let snap: Snapshot = serde_json::from_slice(&bytes[MAGIC.len()..])
            .map_err(|e| format!("corrupt FMU state: {e}"))?;
        if snap.guid != comp.inst.shared().res.guid {
            return Err("the serialised FMU state belongs to another model (GUID differs)".into());
        }
        let p = Box::into_raw(Box::new(snap)) as fmi2FMUstate;
        comp.states.insert(p as usize);
        unsafe { *FMUstate = p };
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    call(
        c,
        "fmi2GetDirectionalDerivative",
        &[
            Phase::InitializationMode,
            Phase::StepComplete,
            Phase::StepFailed,
            Phase::Terminated,
        ],
        |comp| {
            let unknown = unsafe { slice(vUnknown_ref, nUnknown, "vUnknown_ref")? };
            let known = unsafe { slice(vKnown_ref, nKnown, "vKnown_ref")? };
            let dv = unsafe { slice(dvKnown, nKnown, "dvKnown")? };
            let out = unsafe { slice_mut(dvUnknown, nUnknown, "dvUnknown")? };
            if let Some(v) = dv.iter().find(|v| !v.is_finite()) {
                return Err(Fail::Discard(format!("dvKnown contains {v}")));
            }
            let r = comp.inst.directional(unknown, known, dv)?;
            out.copy_from_slice(&r);
            Ok(fmi2OK)
        },
    )
}

// ---------------------------------------------------------------------------
// Co-Simulation
// ---------------------------------------------------------------------------

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    call(c, "fmi2SetRealInputDerivatives", SETTABLE, |_| {
        let _ = unsafe { (slice(order, nvr, "order")?, slice(value, nvr, "value")?) };
        if unsafe { slice(vr, nvr, "vr")? }.is_empty() {
            return Ok(fmi2OK);
        }
        Err("inputs are held over a step (canInterpolateInputs = false); input derivatives are not used".into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetRealOutputDerivatives", READABLE, |_| {
        let _ = unsafe { (slice(order, nvr, "order")?, slice_mut(value, nvr, "value")?) };
        if unsafe { slice(vr, nvr, "vr")? }.is_empty() {
            return Ok(fmi2OK);
        }
        Err("maxOutputDerivativeOrder is 0: output derivatives are not provided".into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    let _ = noSetFMUStatePriorToCurrentPoint;
    call(c, "fmi2DoStep", &[Phase::StepComplete], |comp| {
        let r = comp
            .inst
            .do_step(currentCommunicationPoint, communicationStepSize);
        for e in comp.inst.take_events() {
            comp.log(fmi2OK, "logEvents", &e);
        }
        r?;
        Ok(fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    call(c, "fmi2CancelStep", ANY, |_| {
        Err(
            "no step is pending: fmi2DoStep runs synchronously (canRunAsynchronuously = false)"
                .into(),
        )
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    call(c, "fmi2GetStatus", ANY, |comp| {
        if value.is_null() {
            return Err("value is null".into());
        }
        match s {
            fmi2DoStepStatus => {
                // Steps are synchronous: the last one has completed (or failed).
                unsafe {
                    *value = match comp.inst.phase {
                        Phase::Error => fmi2Error,
                        Phase::StepFailed => fmi2Discard,
                        _ => fmi2OK,
                    }
                };
                Ok(fmi2OK)
            }
            _ => Err(
                format!("status kind {s} is not an fmi2Status (use fmi2DoStepStatus = 0)").into(),
            ),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    call(c, "fmi2GetRealStatus", ANY, |comp| {
        if value.is_null() {
            return Err("value is null".into());
        }
        match s {
            fmi2LastSuccessfulTime => {
                unsafe { *value = comp.inst.time() };
                Ok(fmi2OK)
            }
            _ => Err(format!(
                "status kind {s} is not a real status (use fmi2LastSuccessfulTime = 2)"
            )
            .into()),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    call(c, "fmi2GetIntegerStatus", ANY, |_| {
        let _ = value;
        Err(format!("status kind {s}: FMI 2.0 defines no integer status").into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    call(c, "fmi2GetBooleanStatus", ANY, |comp| {
        if value.is_null() {
            return Err("value is null".into());
        }
        match s {
            fmi2Terminated => {
                // True once terminated, and after a step that could not
                // reach its end (FMI 2.0: asked after fmi2Discard).
                unsafe {
                    *value = if matches!(comp.inst.phase, Phase::Terminated | Phase::StepFailed) {
                        TRUE
                    } else {
                        FALSE
                    }
                };
                Ok(fmi2OK)
            }
            _ => Err(
                format!("status kind {s} is not a boolean status (use fmi2Terminated = 3)").into(),
            ),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    call(c, "fmi2GetStringStatus", ANY, |_| {
        let _ = value;
        match s {
            fmi2PendingStatus => Err("no step is pending (steps are synchronous)".into()),
            _ => Err(format!("status kind {s} is not a string status").into()),
        }
    })
}

/// Names of every exported FMI function (for tests and the host).
pub const EXPORTS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris() {
        for (uri, path) in [
            ("file:///tmp/a%20b/resources", "/tmp/a b/resources"),
            ("file:////tmp/x/resources", "/tmp/x/resources"),
            ("file:/tmp/x", "/tmp/x"),
            ("file://localhost/tmp/x", "/tmp/x"),
        ] {
            assert_eq!(
                shared::resource_path(uri).unwrap(),
                std::path::PathBuf::from(path),
                "{uri}"
            );
        }
        assert!(shared::resource_path("http://x/y").is_err());
    }

    #[test]
    fn null_and_foreign_instances_are_refused() {
        let mut dummy = 0u64;
        let foreign = &mut dummy as *mut u64 as fmi2Component;
        for c in [std::ptr::null_mut(), foreign] {
            unsafe {
                assert_eq!(fmi2DoStep(c, 0.0, 0.1, 0), fmi2Error);
                assert_eq!(fmi2Terminate(c), fmi2Error);
                fmi2FreeInstance(c);
            }
        }
        assert_eq!(fmi2Discard, 2);
        assert_eq!(fmi2Pending, 5);
        assert_eq!(fmi2Fatal, 4);
        assert_eq!(fmi2ModelExchange, 0);
    }
}
