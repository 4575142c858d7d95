//! The FMI 2.0 Co-Simulation entry points: C calls in, [`PlantInstance`] behind them.
#![allow(unsafe_code, non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr};
use std::path::PathBuf;

use crate::plant::PlantInstance;

type Status = c_int;
const OK: Status = 0;
const DISCARD: Status = 2;
const ERROR: Status = 3;

/// The GUID of the FMU the export writes around this library (checked at instantiation
/// against the one in modelDescription.xml).
pub use ehatune_tuner::export::fmu_plant::GUID;

struct Instance {
    plant: PlantInstance,
    initialising: bool,
    time_s: f64,
}

/// The instance behind a component pointer (null for none).
unsafe fn instance<'a>(c: *mut c_void) -> Option<&'a mut Instance> {
    // SAFETY: the pointer is one fmi2Instantiate returned (or null), per the FMI contract
    unsafe { (c as *mut Instance).as_mut() }
}

unsafe fn text<'a>(p: *const c_char) -> Option<&'a str> {
    match p.is_null() {
        true => None,
        // SAFETY: FMI strings are NUL-terminated
        false => unsafe { CStr::from_ptr(p) }.to_str().ok(),
    }
}

/// `file:///path` (or a plain path) as a path.
fn path_of(uri: &str) -> PathBuf {
    let p = uri.strip_prefix("file://").unwrap_or(uri);
    let p = p.strip_prefix("localhost").unwrap_or(p);
    let mut out = String::new();
    let b = p.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Ok(v) = u8::from_str_radix(&p[i + 1..i + 3], 16) {
                out.push(v as char);
                i += 3;
                continue;
            }
        }
        out.push(b[i] as char);
        i += 1;
    }
    PathBuf::from(out)
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2SetDebugLogging(
    _: *mut c_void,
    _: c_int,
    _: usize,
    _: *const *const c_char,
) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    _name: *const c_char,
    kind: c_int,
    guid: *const c_char,
    resources: *const c_char,
    _callbacks: *const c_void,
    _visible: c_int,
    _logging: c_int,
) -> *mut c_void {
    // SAFETY: NUL-terminated strings from the importer
    let (guid, resources) = unsafe { (text(guid), text(resources)) };
    if kind != 1 || guid != Some(GUID) {
        return std::ptr::null_mut();
    }
    let Some(res) = resources else {
        return std::ptr::null_mut();
    };
    match PlantInstance::load(&path_of(res)) {
        Ok(plant) => Box::into_raw(Box::new(Instance {
            plant,
            initialising: true,
            time_s: 0.0,
        })) as *mut c_void,
        Err(e) => {
            eprintln!("ehatune plant FMU: {e}");
            std::ptr::null_mut()
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: a pointer fmi2Instantiate made with Box::into_raw, freed once
        drop(unsafe { Box::from_raw(c as *mut Instance) });
    }
}

/// `f` on the instance behind `c`: OK, or an error for a null component.
unsafe fn on(c: *mut c_void, f: impl FnOnce(&mut Instance)) -> Status {
    match unsafe { instance(c) } {
        Some(i) => {
            f(i);
            OK
        }
        None => ERROR,
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _: c_int,
    _: f64,
    start: f64,
    _: c_int,
    _: f64,
) -> Status {
    unsafe { on(c, |i| i.time_s = start) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    unsafe { on(c, |i| i.initialising = true) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    unsafe { on(c, |i| i.initialising = false) }
}

#[no_mangle]
pub extern "C" fn fmi2Terminate(_: *mut c_void) -> Status {
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    unsafe {
        on(c, |i| {
            i.plant.reset();
            i.initialising = true;
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    out: *mut f64,
) -> Status {
    let Some(i) = (unsafe { instance(c) }) else {
        return ERROR;
    };
    for k in 0..n {
        // SAFETY: arrays of n elements, per the FMI contract
        let (r, o) = unsafe { (*vr.add(k), out.add(k)) };
        match i.plant.get(r) {
            Some(v) => unsafe { *o = v },
            None => return ERROR,
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    v: *const f64,
) -> Status {
    let Some(i) = (unsafe { instance(c) }) else {
        return ERROR;
    };
    for k in 0..n {
        // SAFETY: arrays of n elements, per the FMI contract
        let (r, x) = unsafe { (*vr.add(k), *v.add(k)) };
        if let Err(e) = i.plant.set(r, x, i.initialising) {
            eprintln!("ehatune plant FMU: {e}");
            return ERROR;
        }
    }
    OK
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _: c_int) -> Status {
    let Some(i) = (unsafe { instance(c) }) else {
        return ERROR;
    };
    match i.plant.step(h) {
        Ok(()) => {
            i.time_s = t + h;
            OK
        }
        Err(e) => {
            eprintln!("ehatune plant FMU: {e}");
            ERROR
        }
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, v: *mut f64) -> Status {
    match (unsafe { instance(c) }, kind) {
        (Some(i), 2) => {
            // SAFETY: a pointer to one value
            unsafe { *v = i.time_s };
            OK
        }
        _ => DISCARD,
    }
}

macro_rules! unsupported {
    ($($name:ident($($arg:ty),*) -> $ret:expr;)*) => {$(
        #[no_mangle]
        pub extern "C" fn $name($(_: $arg),*) -> Status {
            $ret
        }
    )*};
}

unsupported! {
    fmi2GetInteger(*mut c_void, *const c_uint, usize, *mut c_int) -> ERROR;
    fmi2GetBoolean(*mut c_void, *const c_uint, usize, *mut c_int) -> ERROR;
    fmi2GetString(*mut c_void, *const c_uint, usize, *mut *const c_char) -> ERROR;
    fmi2SetInteger(*mut c_void, *const c_uint, usize, *const c_int) -> ERROR;
    fmi2SetBoolean(*mut c_void, *const c_uint, usize, *const c_int) -> ERROR;
    fmi2SetString(*mut c_void, *const c_uint, usize, *const *const c_char) -> ERROR;
    fmi2GetFMUstate(*mut c_void, *mut *mut c_void) -> ERROR;
    fmi2SetFMUstate(*mut c_void, *mut c_void) -> ERROR;
    fmi2FreeFMUstate(*mut c_void, *mut *mut c_void) -> ERROR;
    fmi2SerializedFMUstateSize(*mut c_void, *mut c_void, *mut usize) -> ERROR;
    fmi2SerializeFMUstate(*mut c_void, *mut c_void, *mut c_char, usize) -> ERROR;
    fmi2DeSerializeFMUstate(*mut c_void, *const c_char, usize, *mut *mut c_void) -> ERROR;
    fmi2GetDirectionalDerivative(*mut c_void, *const c_uint, usize, *const c_uint, usize, *const f64, *mut f64) -> ERROR;
    fmi2SetRealInputDerivatives(*mut c_void, *const c_uint, usize, *const c_int, *const f64) -> ERROR;
    fmi2GetRealOutputDerivatives(*mut c_void, *const c_uint, usize, *const c_int, *mut f64) -> ERROR;
    fmi2CancelStep(*mut c_void) -> ERROR;
    fmi2GetStatus(*mut c_void, c_int, *mut c_int) -> DISCARD;
    fmi2GetIntegerStatus(*mut c_void, c_int, *mut c_int) -> DISCARD;
    fmi2GetBooleanStatus(*mut c_void, c_int, *mut c_int) -> DISCARD;
    fmi2GetStringStatus(*mut c_void, c_int, *mut *const c_char) -> DISCARD;
}

#[cfg(test)]
mod tests {
    use super::path_of;

    #[test]
    fn resource_uris_become_paths() {
        assert_eq!(
            path_of("file:///tmp/a%20b/resources").to_str(),
            Some("/tmp/a b/resources")
        );
        assert_eq!(path_of("/tmp/r").to_str(), Some("/tmp/r"));
    }
}
