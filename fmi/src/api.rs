//! The FMI 2.0 Co-Simulation functions of a loaded shared library, and the instance they
//! make. Everything unsafe in this crate is here.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::path::Path;
use std::sync::Arc;

type Component = *mut c_void;
type Status = c_int;

/// fmi2OK, fmi2Warning: a call that went through.
fn ok(s: Status) -> bool {
    s == 0 || s == 1
}

fn status_name(s: Status) -> &'static str {
    match s {
        0 => "fmi2OK",
        1 => "fmi2Warning",
        2 => "fmi2Discard",
        3 => "fmi2Error",
        4 => "fmi2Fatal",
        5 => "fmi2Pending",
        _ => "an unknown status",
    }
}

/// `fmi2CallbackFunctions`. The logger is variadic in C; it is declared here with its fixed
/// arguments only and prints the message unformatted (the calling convention passes the
/// fixed arguments the same way).
#[repr(C)]
struct Callbacks {
    logger: unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char),
    allocate: unsafe extern "C" fn(usize, usize) -> *mut c_void,
    free: unsafe extern "C" fn(*mut c_void),
    step_finished: Option<unsafe extern "C" fn(*mut c_void, Status)>,
    environment: *mut c_void,
}

unsafe extern "C" {
    fn calloc(n: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

unsafe extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: the C library's calloc, as FMI's allocateMemory is specified
    unsafe { calloc(n, size) }
}

unsafe extern "C" fn release(p: *mut c_void) {
    // SAFETY: memory `allocate` gave (or null)
    unsafe { free(p) }
}

/// Prints the FMU's errors (its warnings and information stay quiet).
unsafe extern "C" fn logger(
    _: *mut c_void,
    instance: *const c_char,
    status: Status,
    _category: *const c_char,
    message: *const c_char,
) {
    if status < 3 {
        return;
    }
    let text = |p: *const c_char| match p.is_null() {
        true => String::new(),
        // SAFETY: FMI strings are NUL-terminated
        false => unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned(),
    };
    eprintln!(
        "FMU {}: {}: {}",
        text(instance),
        status_name(status),
        text(message)
    );
}

type Instantiate = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const Callbacks,
    c_int,
    c_int,
) -> Component;
type Free = unsafe extern "C" fn(Component);
type Setup = unsafe extern "C" fn(Component, c_int, f64, f64, c_int, f64) -> Status;
type Mode = unsafe extern "C" fn(Component) -> Status;
type Reals = unsafe extern "C" fn(Component, *const c_uint, usize, *mut f64) -> Status;
type SetReals = unsafe extern "C" fn(Component, *const c_uint, usize, *const f64) -> Status;
type DoStep = unsafe extern "C" fn(Component, f64, f64, c_int) -> Status;

/// The FMI functions of one loaded library (kept loaded as long as this lives).
pub struct Library {
    instantiate: Instantiate,
    free_instance: Free,
    setup: Setup,
    enter_init: Mode,
    exit_init: Mode,
    reset: Mode,
    get_real: Reals,
    set_real: SetReals,
    do_step: DoStep,
    callbacks: Box<Callbacks>,
    guid: CString,
    resources: CString,
    name: CString,
    // last: the functions above point into it
    _lib: libloading::Library,
}

// SAFETY: the library's functions are called on one instance from one thread at a time (an
// instance is owned by one episode); the callbacks hold no data (a null environment)
unsafe impl Send for Library {}
// SAFETY: as above; `Library` itself holds only function pointers and C strings
unsafe impl Sync for Library {}

impl Library {
    /// Loads the shared library `so`; `guid`, the resources folder's URI and the instance
    /// name are handed to every instantiation.
    pub fn load(so: &Path, guid: &str, resources_uri: &str, name: &str) -> Result<Self, String> {
        let c = |s: &str, what: &str| {
            CString::new(s).map_err(|_| format!("{what} contains a NUL byte"))
        };
        // SAFETY: loading runs the library's initialisers; an FMU's binary is trusted as the
        // experiment that names it is (ehatune runs it as it would run its own plant)
        let lib = unsafe { libloading::Library::new(so) }.map_err(|e| {
            // the loader's own words (a missing library, an undefined symbol) are the source
            let why = std::error::Error::source(&e).map_or(e.to_string(), |s| s.to_string());
            format!("cannot load {}: {why}", so.display())
        })?;
        macro_rules! get {
            ($name:literal) => {{
                // SAFETY: the FMI 2.0 signature of this function, per the standard's headers
                let f = unsafe { lib.get(concat!($name, "\0").as_bytes()) }
                    .map_err(|_| format!("{} does not export {}", so.display(), $name))?;
                *f
            }};
        }
        Ok(Self {
            instantiate: get!("fmi2Instantiate"),
            free_instance: get!("fmi2FreeInstance"),
            setup: get!("fmi2SetupExperiment"),
            enter_init: get!("fmi2EnterInitializationMode"),
            exit_init: get!("fmi2ExitInitializationMode"),
            reset: get!("fmi2Reset"),
            get_real: get!("fmi2GetReal"),
            set_real: get!("fmi2SetReal"),
            do_step: get!("fmi2DoStep"),
            callbacks: Box::new(Callbacks {
                logger,
                allocate,
                free: release,
                step_finished: None,
                environment: std::ptr::null_mut(),
            }),
            guid: c(guid, "the guid")?,
            resources: c(resources_uri, "the resources path")?,
            name: c(name, "the model name")?,
            _lib: lib,
        })
    }

    /// A new Co-Simulation instance.
    pub fn instantiate(self: &Arc<Self>) -> Result<Instance, String> {
        // SAFETY: NUL-terminated strings and callbacks that outlive the instance (both live
        // in `self`, which the instance holds)
        let c = unsafe {
            (self.instantiate)(
                self.name.as_ptr(),
                1, // fmi2CoSimulation
                self.guid.as_ptr(),
                self.resources.as_ptr(),
                &*self.callbacks,
                0,
                0,
            )
        };
        match c.is_null() {
            true => Err("fmi2Instantiate returned no instance".into()),
            false => Ok(Instance {
                lib: self.clone(),
                c,
            }),
        }
    }
}

/// One instance of the FMU (freed on drop).
pub struct Instance {
    lib: Arc<Library>,
    c: Component,
}

// SAFETY: an instance is used by one thread at a time (it moves between episodes, never
// shared); FMI 2.0 lets an instance be called from any thread so long as calls do not overlap
unsafe impl Send for Instance {}

impl Instance {
    fn check(&self, what: &str, s: Status) -> Result<(), String> {
        match ok(s) {
            true => Ok(()),
            false => Err(format!("{what} returned {}", status_name(s))),
        }
    }

    /// Back to the state after instantiation.
    pub fn reset(&mut self) -> Result<(), String> {
        // SAFETY: a live instance
        self.check("fmi2Reset", unsafe { (self.lib.reset)(self.c) })
    }

    /// fmi2SetupExperiment at `start_s`, then `set` (value reference, value) and through
    /// initialisation mode.
    pub fn initialise(&mut self, start_s: f64, set: &[(u32, f64)]) -> Result<(), String> {
        // SAFETY: a live instance; arrays of the lengths given
        unsafe {
            self.check(
                "fmi2SetupExperiment",
                (self.lib.setup)(self.c, 0, 0.0, start_s, 0, 0.0),
            )?;
            for &(vr, v) in set {
                self.check("fmi2SetReal", (self.lib.set_real)(self.c, &vr, 1, &v))?;
            }
            self.check("fmi2EnterInitializationMode", (self.lib.enter_init)(self.c))?;
            self.check("fmi2ExitInitializationMode", (self.lib.exit_init)(self.c))
        }
    }

    /// Reads the Real variables `vrs` into `out` (the same length).
    pub fn get(&self, vrs: &[u32], out: &mut [f64]) -> Result<(), String> {
        debug_assert_eq!(vrs.len(), out.len());
        // SAFETY: a live instance; both arrays hold `vrs.len()` values
        let s = unsafe { (self.lib.get_real)(self.c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()) };
        self.check("fmi2GetReal", s)
    }

    /// Sets the Real variables `vrs` to `values` (the same length).
    pub fn set(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), String> {
        debug_assert_eq!(vrs.len(), values.len());
        // SAFETY: a live instance; both arrays hold `vrs.len()` values
        let s = unsafe { (self.lib.set_real)(self.c, vrs.as_ptr(), vrs.len(), values.as_ptr()) };
        self.check("fmi2SetReal", s)
    }

    /// One communication step from `t_s` of `h_s`.
    pub fn step(&mut self, t_s: f64, h_s: f64) -> Result<(), String> {
        // SAFETY: a live instance
        let s = unsafe { (self.lib.do_step)(self.c, t_s, h_s, 1) };
        self.check("fmi2DoStep", s)
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: a live instance, freed once
        unsafe { (self.lib.free_instance)(self.c) }
    }
}
