//! A host for FMI 2.0 Co-Simulation FMUs (any, not only msk's): unpacks the
//! archive, reads modelDescription.xml, loads the library with libloading,
//! resolves all 34 functions and runs instances. Used by `msk run` and the
//! tests.
//!
//! The one module of the `msk` library that calls foreign code: every FMI
//! function is `unsafe extern "C"`, so `unsafe_code` is allowed here, and
//! each block says why its call is sound.
#![allow(unsafe_code)]

use crate::diag::{Error, Result};
use quick_xml::events::Event;
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub type Status = c_int;
pub const OK: Status = 0;
pub const WARNING: Status = 1;
pub const DISCARD: Status = 2;
pub const ERROR: Status = 3;
pub const FATAL: Status = 4;

type Comp = *mut c_void;
type Vr = c_uint;
type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

#[repr(C)]
pub struct Callbacks {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    pub component_environment: *mut c_void,
}

/// The 34 functions of fmi2Functions.h (common + Co-Simulation).
#[allow(clippy::type_complexity)]
pub struct Api {
    pub get_types_platform: unsafe extern "C" fn() -> *const c_char,
    pub get_version: unsafe extern "C" fn() -> *const c_char,
    pub set_debug_logging: unsafe extern "C" fn(Comp, c_int, usize, *const *const c_char) -> Status,
    pub instantiate: unsafe extern "C" fn(
        *const c_char,
        c_int,
        *const c_char,
        *const c_char,
        *const Callbacks,
        c_int,
        c_int,
    ) -> Comp,
    pub free_instance: unsafe extern "C" fn(Comp),
    pub setup_experiment: unsafe extern "C" fn(Comp, c_int, f64, f64, c_int, f64) -> Status,
    pub enter_initialization_mode: unsafe extern "C" fn(Comp) -> Status,
    pub exit_initialization_mode: unsafe extern "C" fn(Comp) -> Status,
    pub terminate: unsafe extern "C" fn(Comp) -> Status,
    pub reset: unsafe extern "C" fn(Comp) -> Status,
    pub get_real: unsafe extern "C" fn(Comp, *const Vr, usize, *mut f64) -> Status,
    pub get_integer: unsafe extern "C" fn(Comp, *const Vr, usize, *mut c_int) -> Status,
    pub get_boolean: unsafe extern "C" fn(Comp, *const Vr, usize, *mut c_int) -> Status,
    pub get_string: unsafe extern "C" fn(Comp, *const Vr, usize, *mut *const c_char) -> Status,
    pub set_real: unsafe extern "C" fn(Comp, *const Vr, usize, *const f64) -> Status,
    pub set_integer: unsafe extern "C" fn(Comp, *const Vr, usize, *const c_int) -> Status,
    pub set_boolean: unsafe extern "C" fn(Comp, *const Vr, usize, *const c_int) -> Status,
    pub set_string: unsafe extern "C" fn(Comp, *const Vr, usize, *const *const c_char) -> Status,
    pub get_fmu_state: unsafe extern "C" fn(Comp, *mut *mut c_void) -> Status,
    pub set_fmu_state: unsafe extern "C" fn(Comp, *mut c_void) -> Status,
    pub free_fmu_state: unsafe extern "C" fn(Comp, *mut *mut c_void) -> Status,
    pub serialized_fmu_state_size: unsafe extern "C" fn(Comp, *mut c_void, *mut usize) -> Status,
    pub serialize_fmu_state: unsafe extern "C" fn(Comp, *mut c_void, *mut c_char, usize) -> Status,
    pub deserialize_fmu_state:
        unsafe extern "C" fn(Comp, *const c_char, usize, *mut *mut c_void) -> Status,
    pub get_directional_derivative: unsafe extern "C" fn(
        Comp,
        *const Vr,
        usize,
        *const Vr,
        usize,
        *const f64,
        *mut f64,
    ) -> Status,
    pub set_real_input_derivatives:
        unsafe extern "C" fn(Comp, *const Vr, usize, *const c_int, *const f64) -> Status,
    pub get_real_output_derivatives:
        unsafe extern "C" fn(Comp, *const Vr, usize, *const c_int, *mut f64) -> Status,
    pub do_step: unsafe extern "C" fn(Comp, f64, f64, c_int) -> Status,
    pub cancel_step: unsafe extern "C" fn(Comp) -> Status,
    pub get_status: unsafe extern "C" fn(Comp, c_int, *mut c_int) -> Status,
    pub get_real_status: unsafe extern "C" fn(Comp, c_int, *mut f64) -> Status,
    pub get_integer_status: unsafe extern "C" fn(Comp, c_int, *mut c_int) -> Status,
    pub get_boolean_status: unsafe extern "C" fn(Comp, c_int, *mut c_int) -> Status,
    pub get_string_status: unsafe extern "C" fn(Comp, c_int, *mut *const c_char) -> Status,
}

impl Api {
    /// Resolves every function; one missing symbol fails the load (as in fmpy).
    pub fn load(lib: &libloading::Library) -> Result<Api> {
        macro_rules! sym {
            ($name:literal) => {{
                // SAFETY: the type is the one of fmi2FunctionTypes.h for this name.
                let s = unsafe { lib.get(concat!($name, "\0").as_bytes()) }
                    .map_err(|e| Error::msg(format!("missing export {}: {e}", $name)))?;
                *s
            }};
        }
        Ok(Api {
            get_types_platform: sym!("fmi2GetTypesPlatform"),
            get_version: sym!("fmi2GetVersion"),
            set_debug_logging: sym!("fmi2SetDebugLogging"),
            instantiate: sym!("fmi2Instantiate"),
            free_instance: sym!("fmi2FreeInstance"),
            setup_experiment: sym!("fmi2SetupExperiment"),
            enter_initialization_mode: sym!("fmi2EnterInitializationMode"),
            exit_initialization_mode: sym!("fmi2ExitInitializationMode"),
            terminate: sym!("fmi2Terminate"),
            reset: sym!("fmi2Reset"),
            get_real: sym!("fmi2GetReal"),
            get_integer: sym!("fmi2GetInteger"),
            get_boolean: sym!("fmi2GetBoolean"),
            get_string: sym!("fmi2GetString"),
            set_real: sym!("fmi2SetReal"),
            set_integer: sym!("fmi2SetInteger"),
            set_boolean: sym!("fmi2SetBoolean"),
            set_string: sym!("fmi2SetString"),
            get_fmu_state: sym!("fmi2GetFMUstate"),
            set_fmu_state: sym!("fmi2SetFMUstate"),
            free_fmu_state: sym!("fmi2FreeFMUstate"),
            serialized_fmu_state_size: sym!("fmi2SerializedFMUstateSize"),
            serialize_fmu_state: sym!("fmi2SerializeFMUstate"),
            deserialize_fmu_state: sym!("fmi2DeSerializeFMUstate"),
            get_directional_derivative: sym!("fmi2GetDirectionalDerivative"),
            set_real_input_derivatives: sym!("fmi2SetRealInputDerivatives"),
            get_real_output_derivatives: sym!("fmi2GetRealOutputDerivatives"),
            do_step: sym!("fmi2DoStep"),
            cancel_step: sym!("fmi2CancelStep"),
            get_status: sym!("fmi2GetStatus"),
            get_real_status: sym!("fmi2GetRealStatus"),
            get_integer_status: sym!("fmi2GetIntegerStatus"),
            get_boolean_status: sym!("fmi2GetBooleanStatus"),
            get_string_status: sym!("fmi2GetStringStatus"),
        })
    }
}

/// A scalar variable of modelDescription.xml.
#[derive(Clone, Debug, PartialEq)]
pub struct Variable {
    pub name: String,
    pub vr: u32,
    pub causality: String,
    pub variability: String,
    pub initial: Option<String>,
    /// Real, Integer, Boolean, String or Enumeration.
    pub kind: String,
    pub start: Option<String>,
    pub unit: Option<String>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub derivative: Option<usize>,
}

impl Variable {
    pub fn start_real(&self) -> Option<f64> {
        self.start.as_ref().and_then(|s| s.trim().parse().ok())
    }
}

/// The parts of modelDescription.xml a host needs.
#[derive(Clone, Debug, Default)]
pub struct ModelDescription {
    pub fmi_version: String,
    pub model_name: String,
    pub guid: String,
    /// CoSimulation@modelIdentifier (None for a Model Exchange-only FMU).
    pub model_identifier: Option<String>,
    pub cs_flags: Vec<(String, String)>,
    pub variables: Vec<Variable>,
    pub start_time: Option<f64>,
    pub stop_time: Option<f64>,
    pub tolerance: Option<f64>,
    pub step_size: Option<f64>,
    /// (section, index 1-based, dependencies) of ModelStructure.
    pub structure: Vec<(String, usize, Option<Vec<usize>>)>,
    pub units: Vec<String>,
}

impl ModelDescription {
    pub fn parse(text: &str) -> Result<ModelDescription> {
        let mut md = ModelDescription::default();
        let mut r = quick_xml::Reader::from_str(text);
        let mut section = String::new();
        let mut in_var = false;
        // Open elements: at the end of the text none may be left, or the
        // file was cut short (a truncated description must not run).
        let mut open: Vec<String> = Vec::new();
        loop {
            let ev = r
                .read_event()
                .map_err(|e| Error::msg(format!("modelDescription.xml: {e}")))?;
            let (e, empty) = match &ev {
                Event::Start(e) => {
                    open.push(AsRef::<str>::as_ref(&e.name()).to_string());
                    (e.clone(), false)
                }
                Event::Empty(e) => (e.clone(), true),
                Event::End(e) => {
                    open.pop();
                    let n = e.name();
                    let name: String = AsRef::<str>::as_ref(&n).to_string();
                    if name == "ScalarVariable" {
                        in_var = false;
                    }
                    if name == section {
                        section.clear();
                    }
                    continue;
                }
                Event::Eof => match open.last() {
                    Some(inner) => {
                        return Err(Error::msg(format!(
                            "modelDescription.xml: truncated: the text ends inside <{inner}> ({} element(s) left open)",
                            open.len()
                        )));
                    }
                    None => break,
                },
                _ => continue,
            };
            let name: String = AsRef::<str>::as_ref(&e.name()).to_string();
            let mut attrs: Vec<(String, String)> = Vec::new();
            for a in e.attributes() {
                let a = a.map_err(|x| Error::msg(format!("modelDescription.xml: {x}")))?;
                let v = a
                    .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                    .map_err(|x| Error::msg(format!("modelDescription.xml: {x}")))?
                    .to_string();
                attrs.push((AsRef::<str>::as_ref(&a.key).to_string(), v));
            }
            let get = |k: &str| attrs.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
            let num = |k: &str| get(k).and_then(|v| v.trim().parse::<f64>().ok());
            match name.as_str() {
                "fmiModelDescription" => {
                    md.fmi_version = get("fmiVersion").unwrap_or_default();
                    md.model_name = get("modelName").unwrap_or_default();
                    md.guid = get("guid").unwrap_or_default();
                }
                "CoSimulation" => {
                    md.model_identifier = get("modelIdentifier");
                    md.cs_flags = attrs.clone();
                }
                "DefaultExperiment" => {
                    md.start_time = num("startTime");
                    md.stop_time = num("stopTime");
                    md.tolerance = num("tolerance");
                    md.step_size = num("stepSize");
                }
                "Unit" => md.units.extend(get("name")),
                "ScalarVariable" => {
                    md.variables.push(Variable {
                        name: get("name").unwrap_or_default(),
                        vr: get("valueReference")
                            .and_then(|v| v.parse().ok())
                            .unwrap_or(u32::MAX),
                        causality: get("causality").unwrap_or_else(|| "local".into()),
                        variability: get("variability").unwrap_or_else(|| "continuous".into()),
                        initial: get("initial"),
                        kind: String::new(),
                        start: None,
                        unit: None,
                        min: None,
                        max: None,
                        derivative: None,
                    });
                    in_var = !empty;
                }
                "Real" | "Integer" | "Boolean" | "String" | "Enumeration" if in_var => {
                    if let Some(v) = md.variables.last_mut() {
                        v.kind = name.clone();
                        v.start = get("start");
                        v.unit = get("unit");
                        v.min = num("min");
                        v.max = num("max");
                        v.derivative = get("derivative").and_then(|d| d.parse().ok());
                    }
                }
                "Outputs" | "Derivatives" | "InitialUnknowns" if !empty => section = name.clone(),
                "Unknown" if !section.is_empty() => {
                    let idx = get("index").and_then(|i| i.parse().ok()).unwrap_or(0);
                    let deps = get("dependencies").map(|d| {
                        d.split_whitespace()
                            .filter_map(|x| x.parse().ok())
                            .collect()
                    });
                    md.structure.push((section.clone(), idx, deps));
                }
                _ => {}
            }
        }
        if md.fmi_version != "2.0" {
            return Err(Error::msg(format!(
                "fmiVersion `{}`: this host runs FMI 2.0 FMUs",
                md.fmi_version
            )));
        }
        Ok(md)
    }

    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

/// A removable directory for the unpacked archive.
struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn unpack(fmu: &Path) -> Result<TempDir> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let dir = std::env::temp_dir().join(format!(
        "msk-fmu-{}-{}-{nanos}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).map_err(|e| Error::msg(format!("{}: {e}", dir.display())))?;
    let td = TempDir(dir);
    let f = std::fs::File::open(fmu)
        .map_err(|e| Error::msg(format!("{}: cannot open: {e}", fmu.display())))?;
    let mut z = zip::ZipArchive::new(f)
        .map_err(|e| Error::msg(format!("{}: not a zip archive: {e}", fmu.display())))?;
    z.extract(&td.0)
        .map_err(|e| Error::msg(format!("{}: cannot unpack: {e}", fmu.display())))?;
    Ok(td)
}

/// A loaded FMU. Instances keep the library alive.
pub struct Fmu {
    pub md: ModelDescription,
    pub api: Arc<Api>,
    pub resources: PathBuf,
    pub library_path: PathBuf,
    // Dropped last: the unpacked files and the library.
    lib: Arc<libloading::Library>,
    _dir: Arc<TempDir>,
}

/// The message the logger received, per instance.
#[derive(Default, Debug)]
pub struct Log {
    pub messages: Vec<(Status, String, String)>,
}

unsafe extern "C" fn log_message(
    env: *mut c_void,
    _name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    if env.is_null() {
        return;
    }
    // SAFETY: env is the Box<Mutex<Log>> of the instance (set by `instantiate`).
    let log = unsafe { &*(env as *const Mutex<Log>) };
    let s = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: a non-null string from the FMU is NUL-terminated (FMI 2.0 2.1.5).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    // The message is a printf format; an FMU passing plain text escapes '%'.
    let msg = s(message).replace("%%", "%");
    if let Ok(mut l) = log.lock() {
        l.messages.push((status, s(category), msg));
    }
}

impl Fmu {
    pub fn open(path: &Path) -> Result<Fmu> {
        let dir = unpack(path)?;
        let md_path = dir.0.join("modelDescription.xml");
        let text = std::fs::read_to_string(&md_path)
            .map_err(|e| Error::msg(format!("{}: no modelDescription.xml: {e}", path.display())))?;
        let md = ModelDescription::parse(&text)?;
        let id = md
            .model_identifier
            .clone()
            .ok_or_else(|| Error::msg(format!("{}: not a Co-Simulation FMU", path.display())))?;
        let library_path = dir
            .0
            .join("binaries")
            .join("linux64")
            .join(format!("{id}.so"));
        if !library_path.is_file() {
            return Err(Error::msg(format!(
                "{}: binaries/linux64/{id}.so is missing",
                path.display()
            )));
        }
        // SAFETY: loading a shared library runs its initialisers; an FMU is
        // trusted code by the nature of FMI.
        let lib = unsafe { libloading::Library::new(&library_path) }
            .map_err(|e| Error::msg(format!("{}: {e}", library_path.display())))?;
        let api = Api::load(&lib)?;
        Ok(Fmu {
            md,
            api: Arc::new(api),
            resources: dir.0.join("resources"),
            library_path,
            lib: Arc::new(lib),
            _dir: Arc::new(dir),
        })
    }

    /// `file:///...` URI of the resources folder.
    pub fn resource_uri(&self) -> String {
        let mut s = String::from("file://");
        for b in self.resources.to_string_lossy().bytes() {
            if b.is_ascii_alphanumeric() || b"/-_.~".contains(&b) {
                s.push(b as char);
            } else {
                s.push_str(&format!("%{b:02X}"));
            }
        }
        s
    }

    pub fn vr(&self, name: &str) -> Result<u32> {
        self.md
            .variable(name)
            .map(|v| v.vr)
            .ok_or_else(|| Error::msg(format!("the FMU has no variable `{name}`")))
    }

    /// A new Co-Simulation instance (logging on, all categories).
    pub fn instantiate(&self, name: &str) -> Result<Instance> {
        self.instantiate_with(name, &self.md.guid, &self.resource_uri())
    }

    pub fn instantiate_with(&self, name: &str, guid: &str, resources: &str) -> Result<Instance> {
        let log: Box<Mutex<Log>> = Box::default();
        // SAFETY: `log_message` has the fixed arguments of fmi2CallbackLogger
        // and ignores the variadic ones; on the C ABI of this platform a
        // variadic call to it is sound (the FMU passes plain text).
        let logger: Logger = unsafe {
            std::mem::transmute::<
                unsafe extern "C" fn(
                    *mut c_void,
                    *const c_char,
                    c_int,
                    *const c_char,
                    *const c_char,
                ),
                Logger,
            >(log_message)
        };
        let cb = Box::new(Callbacks {
            logger: Some(logger),
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: &*log as *const Mutex<Log> as *mut c_void,
        });
        let cname = CString::new(name).map_err(|_| Error::msg("instance name contains NUL"))?;
        let cguid = CString::new(guid).map_err(|_| Error::msg("GUID contains NUL"))?;
        let cres = CString::new(resources).map_err(|_| Error::msg("resource URI contains NUL"))?;
        // SAFETY: all pointers valid for the call; callbacks outlive the instance.
        let c = unsafe {
            (self.api.instantiate)(cname.as_ptr(), 1, cguid.as_ptr(), cres.as_ptr(), &*cb, 0, 0)
        };
        if c.is_null() {
            let msgs = log
                .lock()
                .map(|l| {
                    l.messages
                        .iter()
                        .map(|m| m.2.clone())
                        .collect::<Vec<_>>()
                        .join("; ")
                })
                .unwrap_or_default();
            return Err(Error::msg(format!("fmi2Instantiate failed: {msgs}")));
        }
        Ok(Instance {
            c,
            api: self.api.clone(),
            log,
            _cb: cb,
            _lib: self.lib.clone(),
            _dir: self._dir.clone(),
        })
    }
}

/// One instance; freed on drop.
pub struct Instance {
    pub c: *mut c_void,
    pub api: Arc<Api>,
    pub log: Box<Mutex<Log>>,
    _cb: Box<Callbacks>,
    _lib: Arc<libloading::Library>,
    _dir: Arc<TempDir>,
}

// SAFETY: FMI 2.0 allows an instance to be used from any one thread at a time.
unsafe impl Send for Instance {}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: created by fmi2Instantiate, freed once.
        unsafe { (self.api.free_instance)(self.c) };
    }
}

fn check(what: &str, s: Status, log: &Mutex<Log>) -> Result<()> {
    if s == OK {
        return Ok(());
    }
    let msgs = log
        .lock()
        .map(|l| {
            l.messages
                .iter()
                .filter(|m| m.0 != OK)
                .map(|m| m.2.clone())
                .collect::<Vec<_>>()
                .join("; ")
        })
        .unwrap_or_default();
    Err(Error::msg(format!("{what} returned status {s}: {msgs}")))
}

impl Instance {
    pub fn messages(&self) -> Vec<(Status, String, String)> {
        self.log
            .lock()
            .map(|l| l.messages.clone())
            .unwrap_or_default()
    }
    pub fn last_message(&self) -> String {
        self.log
            .lock()
            .ok()
            .and_then(|l| l.messages.last().map(|m| m.2.clone()))
            .unwrap_or_default()
    }
    pub fn setup_experiment(&self, tol: Option<f64>, t0: f64, stop: Option<f64>) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe {
            (self.api.setup_experiment)(
                self.c,
                tol.is_some() as c_int,
                tol.unwrap_or(0.0),
                t0,
                stop.is_some() as c_int,
                stop.unwrap_or(0.0),
            )
        }
    }
    pub fn enter_initialization_mode(&self) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe { (self.api.enter_initialization_mode)(self.c) }
    }
    pub fn exit_initialization_mode(&self) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe { (self.api.exit_initialization_mode)(self.c) }
    }
    pub fn terminate(&self) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe { (self.api.terminate)(self.c) }
    }
    pub fn reset(&self) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe { (self.api.reset)(self.c) }
    }
    pub fn do_step(&self, t: f64, h: f64) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded.
        unsafe { (self.api.do_step)(self.c, t, h, 1) }
    }
    pub fn get_real(&self, vr: &[u32]) -> std::result::Result<Vec<f64>, Status> {
        let mut v = vec![0.0; vr.len()];
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; each
        // pointer and length describe one live buffer for the call.
        let s = unsafe { (self.api.get_real)(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        if s == OK { Ok(v) } else { Err(s) }
    }
    pub fn set_real(&self, vr: &[u32], v: &[f64]) -> Status {
        assert_eq!(vr.len(), v.len());
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; each
        // pointer and length describe one live buffer for the call.
        unsafe { (self.api.set_real)(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    /// # Safety
    /// `state` must be null or an FMU state of this instance (the FMU may not check).
    pub unsafe fn get_state(&self, state: &mut *mut c_void) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; the
        // caller vouches for `state` (see # Safety).
        unsafe { (self.api.get_fmu_state)(self.c, state) }
    }
    /// # Safety
    /// `state` must be null or an FMU state of this instance (the FMU may not check).
    pub unsafe fn set_state(&self, state: *mut c_void) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; the
        // caller vouches for `state` (see # Safety).
        unsafe { (self.api.set_fmu_state)(self.c, state) }
    }
    /// # Safety
    /// `state` must be null or an FMU state of this instance (the FMU may not check).
    pub unsafe fn free_state(&self, state: &mut *mut c_void) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; the
        // caller vouches for `state` (see # Safety).
        unsafe { (self.api.free_fmu_state)(self.c, state) }
    }
    /// # Safety
    /// `state` must be null or an FMU state of this instance (the FMU may not check).
    pub unsafe fn serialize_state(
        &self,
        state: *mut c_void,
    ) -> std::result::Result<Vec<u8>, Status> {
        let mut n = 0usize;
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; the
        // caller vouches for `state` (see # Safety).
        let s = unsafe { (self.api.serialized_fmu_state_size)(self.c, state, &mut n) };
        if s != OK {
            return Err(s);
        }
        let mut buf = vec![0u8; n];
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; each
        // pointer and length describe one live buffer for the call.
        let s = unsafe {
            (self.api.serialize_fmu_state)(self.c, state, buf.as_mut_ptr() as *mut c_char, n)
        };
        if s == OK { Ok(buf) } else { Err(s) }
    }
    pub fn deserialize_state(&self, bytes: &[u8], state: &mut *mut c_void) -> Status {
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; each
        // pointer and length describe one live buffer for the call.
        unsafe {
            (self.api.deserialize_fmu_state)(
                self.c,
                bytes.as_ptr() as *const c_char,
                bytes.len(),
                state,
            )
        }
    }
    pub fn directional_derivative(
        &self,
        unknown: &[u32],
        known: &[u32],
        dv: &[f64],
    ) -> std::result::Result<Vec<f64>, Status> {
        let mut out = vec![0.0; unknown.len()];
        // SAFETY: `self.c` is live (freed only in Drop) and `_lib` keeps its code loaded; each
        // pointer and length describe one live buffer for the call.
        let s = unsafe {
            (self.api.get_directional_derivative)(
                self.c,
                unknown.as_ptr(),
                unknown.len(),
                known.as_ptr(),
                known.len(),
                dv.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        if s == OK { Ok(out) } else { Err(s) }
    }
}

/// A run of an FMU on a fixed communication grid.
pub struct RunResult {
    pub names: Vec<String>,
    pub times: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
}

/// Inputs over time for `run`: held from each row to the next.
pub struct InputTable {
    pub names: Vec<String>,
    pub times: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
}

/// Runs an FMU from 0 to `t_end` with communication step `dt`, starting
/// values `sets` (SI), inputs from `table` (values at or before each
/// communication point), recording every output at every point.
pub fn run(
    fmu: &Fmu,
    sets: &[(String, f64)],
    t_end: Option<f64>,
    dt: Option<f64>,
    table: Option<&InputTable>,
) -> Result<RunResult> {
    let md = &fmu.md;
    let t0 = md.start_time.unwrap_or(0.0);
    let t_end = t_end.or(md.stop_time).unwrap_or(t0 + 1.0);
    let dt = dt.or(md.step_size).unwrap_or((t_end - t0) / 500.0);
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(Error::msg(format!(
            "communication step {dt} must be positive"
        )));
    }
    let inst = fmu.instantiate("msk-run")?;
    check(
        "fmi2SetupExperiment",
        inst.setup_experiment(md.tolerance, t0, Some(t_end)),
        &inst.log,
    )?;
    check(
        "fmi2EnterInitializationMode",
        inst.enter_initialization_mode(),
        &inst.log,
    )?;
    for (name, v) in sets {
        let var = md.variable(name).ok_or_else(|| {
            let settable: Vec<&str> = md
                .variables
                .iter()
                .filter(|v| v.causality == "parameter" || v.causality == "input")
                .map(|v| v.name.as_str())
                .collect();
            Error::msg(format!(
                "--set {name}: the FMU has no such variable (parameters and inputs: {})",
                settable.join(", ")
            ))
        })?;
        check(
            &format!("fmi2SetReal({name})"),
            inst.set_real(&[var.vr], &[*v]),
            &inst.log,
        )?;
    }
    let input_vrs: Vec<u32> = match table {
        Some(t) => t.names.iter().map(|n| fmu.vr(n)).collect::<Result<_>>()?,
        None => Vec::new(),
    };
    let apply_inputs = |t: f64| -> Result<()> {
        if let Some(tab) = table {
            let k = tab
                .times
                .partition_point(|&x| x <= t + 1e-12 * t.abs().max(1.0));
            let row = &tab.rows[k.saturating_sub(1)];
            check(
                "fmi2SetReal(inputs)",
                inst.set_real(&input_vrs, row),
                &inst.log,
            )?;
        }
        Ok(())
    };
    apply_inputs(t0)?;
    check(
        "fmi2ExitInitializationMode",
        inst.exit_initialization_mode(),
        &inst.log,
    )?;
    let outs: Vec<&Variable> = md
        .variables
        .iter()
        .filter(|v| v.causality == "output" && v.kind == "Real")
        .collect();
    let names: Vec<String> = outs.iter().map(|v| v.name.clone()).collect();
    let vrs: Vec<u32> = outs.iter().map(|v| v.vr).collect();
    let times = crate::sim::grid(t0, t_end, dt);
    let mut rows = Vec::with_capacity(times.len());
    rows.push(
        inst.get_real(&vrs).map_err(|s| {
            Error::msg(format!("fmi2GetReal returned {s}: {}", inst.last_message()))
        })?,
    );
    for w in times.windows(2) {
        apply_inputs(w[0])?;
        check(
            &format!("fmi2DoStep at t = {}", w[0]),
            inst.do_step(w[0], w[1] - w[0]),
            &inst.log,
        )?;
        rows.push(inst.get_real(&vrs).map_err(|s| {
            Error::msg(format!("fmi2GetReal returned {s}: {}", inst.last_message()))
        })?);
    }
    check("fmi2Terminate", inst.terminate(), &inst.log)?;
    Ok(RunResult { names, times, rows })
}
