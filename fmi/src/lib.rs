//! # ehatune-fmi: a user's FMU as the plant
//!
//! An FMI 2.0 Co-Simulation FMU (a Modelica, Hopsan or Simulink model of an EHA, or the plant
//! FMU `ehatune export --format fmu --plant` writes) stepped by ehatune's episodes in place of
//! its own plant: [`FmuPlant::open`] unpacks the archive into a temporary folder (removed when
//! the plant is dropped), reads `modelDescription.xml`, loads `binaries/linux64/<id>.so` and
//! checks that an instance can be made; [`FmuPlant`] is then an
//! [`ExternalPlant`](ehatune_sim::episode::ExternalPlant): every episode takes an instance of
//! its own (kept and reset between episodes, so making one is paid once per thread), holds
//! the inputs over each controller sample and reads the outputs at its end.
//!
//! The variables it connects, by the names of ehatune's own plant FMU unless
//! [`FmuPlant::open`] is given others: inputs `u_v` (V, required), `f_dis_n` (N) and
//! `q_dis_m3_s` (m³/s); outputs `x_m` (m, required), `v_m_s` (m/s) and `dp_pa` (Pa); the
//! parameter `x0_m` (m), the position the plant starts at rest at. Each must be a Real of the
//! causality above; a declared unit must be the SI unit ehatune connects.

mod api;
pub mod description;
mod zip;

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use ehatune_sim::episode::{ExternalPlant, ExternalStep, Reading};

pub use description::Description;

/// The roles a variable of the FMU can play: name, causality, the units accepted, required.
const ROLES: [(&str, &str, &[&str], bool); 7] = [
    ("u_v", "input", &["V"], true),
    ("f_dis_n", "input", &["N"], false),
    ("q_dis_m3_s", "input", &["m3/s", "m3.s-1", "m³/s"], false),
    ("x_m", "output", &["m"], true),
    ("v_m_s", "output", &["m/s", "m.s-1"], false),
    ("dp_pa", "output", &["Pa"], false),
    ("x0_m", "parameter", &["m"], false),
];

/// The most bytes an FMU file may have.
pub const MAX_FMU_BYTES: u64 = 1 << 30;

/// The role names, for messages.
pub fn roles() -> impl Iterator<Item = &'static str> {
    ROLES.iter().map(|r| r.0)
}

/// A temporary folder, removed on drop.
#[derive(Debug)]
struct Unpacked(PathBuf);

impl Unpacked {
    fn new() -> Result<Self, String> {
        let base = std::env::temp_dir();
        for n in 0..10_000u32 {
            let p = base.join(format!("ehatune-fmu-{}-{n}", std::process::id()));
            match std::fs::create_dir(&p) {
                Ok(()) => return Ok(Self(p)),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(format!("cannot create a folder in {}: {e}", base.display())),
            }
        }
        Err(format!("no free folder name in {}", base.display()))
    }
}

impl Drop for Unpacked {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `p` as a `file://` URI (bytes outside the unreserved set percent-encoded).
fn file_uri(p: &Path) -> String {
    let mut s = String::from("file://");
    for b in p.to_string_lossy().bytes() {
        match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' | b'/' => {
                s.push(b as char)
            }
            _ => s.push_str(&format!("%{b:02X}")),
        }
    }
    s
}

/// The FMI platform folder of this build's binaries.
fn platform() -> Result<&'static str, String> {
    match (std::env::consts::OS, std::env::consts::ARCH) {
        ("linux", "x86_64") => Ok("linux64"),
        (os, arch) => Err(format!(
            "FMU plants are loaded on x86-64 Linux only (this is {arch} {os})"
        )),
    }
}

/// A user's FMU, loaded, as the plant of ehatune's episodes.
pub struct FmuPlant {
    /// The instances waiting for an episode (freed before the library).
    pool: Mutex<Vec<api::Instance>>,
    /// Held over an episode when the FMU allows only one instance per process.
    serial: Option<Mutex<()>>,
    lib: Arc<api::Library>,
    /// Value references of the inputs set each step (u_v, then those present of f, q) and
    /// which of (u, f, q) each is.
    inputs: ([u32; 3], [usize; 3], usize),
    /// Value references of the outputs read each step (x_m, then those present of v, dp) and
    /// which of (x, v, dp) each is.
    outputs: ([u32; 3], [usize; 3], usize),
    x0: Option<u32>,
    description: Description,
    path: PathBuf,
    first_error: Mutex<Option<String>>,
    // last: the library's file is in it
    _folder: Unpacked,
}

impl fmt::Debug for FmuPlant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FmuPlant")
            .field("path", &self.path)
            .field("model", &self.description.model_name)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl FmuPlant {
    /// Unpacks, reads and loads the FMU at `path`, connecting the variables `ports` names
    /// (role → the FMU's variable name; a role not given connects the variable of its own
    /// name if the FMU has one), and makes one instance to check it can. An error says what
    /// is wrong with the file (not a ZIP, no Co-Simulation, no binary for this platform, a
    /// variable missing or of the wrong causality or unit, an instance refused).
    pub fn open(path: &Path, ports: &BTreeMap<String, String>) -> Result<Self, String> {
        if let Some(bad) = ports.keys().find(|k| !roles().any(|r| r == k.as_str())) {
            return Err(format!(
                "no port {bad:?}: the ports are {}",
                roles().collect::<Vec<_>>().join(", ")
            ));
        }
        let size = std::fs::metadata(path)
            .map_err(|e| format!("cannot read: {e}"))?
            .len();
        if size > MAX_FMU_BYTES {
            return Err(format!(
                "{size} bytes: larger than an FMU may be ({MAX_FMU_BYTES})"
            ));
        }
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {e}"))?;
        let folder = Unpacked::new()?;
        zip::unpack(&bytes, &folder.0)?;
        let xml = std::fs::read_to_string(folder.0.join("modelDescription.xml"))
            .map_err(|_| "it holds no modelDescription.xml (is it an FMU?)".to_string())?;
        let description =
            description::parse(&xml).map_err(|e| format!("modelDescription.xml: {e}"))?;
        let so = Self::binary(&folder.0, &description)?;
        let vr = Self::connect(&description, ports)?;
        let pick = |roles: &[usize]| {
            let (mut vrs, mut which, mut n) = ([0u32; 3], [0usize; 3], 0);
            for (i, &r) in roles.iter().enumerate() {
                if let Some(v) = vr[r] {
                    (vrs[n], which[n], n) = (v, i, n + 1);
                }
            }
            (vrs, which, n)
        };
        let resources = folder.0.join("resources");
        let lib = api::Library::load(
            &so,
            &description.guid,
            &file_uri(&resources),
            &description.model_identifier,
        )?;
        let plant = Self {
            pool: Mutex::new(vec![]),
            serial: description.once_per_process.then(|| Mutex::new(())),
            lib: Arc::new(lib),
            inputs: pick(&[0, 1, 2]),
            outputs: pick(&[3, 4, 5]),
            x0: vr[6],
            description,
            path: path.to_owned(),
            first_error: Mutex::new(None),
            _folder: folder,
        };
        // one instance made and initialised now: an FMU that cannot is refused here
        let mut first = plant.lib.instantiate()?;
        first.initialise(0.0, &[])?;
        lock(&plant.pool).push(first);
        Ok(plant)
    }

    /// The shared library of this platform inside the unpacked FMU.
    fn binary(dir: &Path, d: &Description) -> Result<PathBuf, String> {
        let platform = platform()?;
        let so = dir
            .join("binaries")
            .join(platform)
            .join(format!("{}.so", d.model_identifier));
        if so.is_file() {
            return Ok(so);
        }
        let carried: Vec<String> = std::fs::read_dir(dir.join("binaries"))
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        Err(match carried.is_empty() {
            true if dir.join("sources").is_dir() => format!(
                "it carries sources but no binaries: compile it for {platform} in the tool that made it"
            ),
            true => format!("it carries no binaries/{platform}/{}.so", d.model_identifier),
            false => format!(
                "it carries no binaries/{platform}/{}.so (binaries for: {}); export it for {platform}",
                d.model_identifier,
                carried.join(", ")
            ),
        })
    }

    /// The value reference of each role (in [`ROLES`] order), checked against the description.
    fn connect(
        d: &Description,
        ports: &BTreeMap<String, String>,
    ) -> Result<[Option<u32>; 7], String> {
        let mut out = [None; 7];
        for (i, (role, causality, units, required)) in ROLES.iter().enumerate() {
            let given = ports.get(*role);
            let name = given.map_or(*role, String::as_str);
            let Some(v) = d.variables.get(name) else {
                if *required || given.is_some() {
                    return Err(format!(
                        "it has no variable {name:?} for the {causality} {role}{}",
                        match given {
                            Some(_) => String::new(),
                            None => format!(
                                " (name the FMU's variable with `plant.fmu_ports.{role} = \"…\"`)"
                            ),
                        }
                    ));
                }
                continue;
            };
            let fits = v.causality == *causality || (*role == "x0_m" && v.causality == "input");
            if !fits || v.kind != "Real" {
                return Err(format!(
                    "its variable {name:?} is a {} {} where {role} must be a Real {causality}",
                    v.causality, v.kind
                ));
            }
            if let Some(u) = &v.unit {
                if !units.contains(&u.as_str()) {
                    return Err(format!(
                        "its variable {name:?} is in {u}, where {role} is in {}",
                        units[0]
                    ));
                }
            }
            out[i] = Some(v.vr);
        }
        Ok(out)
    }

    /// What the FMU's modelDescription.xml says of it.
    pub fn description(&self) -> &Description {
        &self.description
    }

    /// Whether the FMU takes the role's input or gives its output (`f_dis_n`, `dp_pa`, …).
    pub fn has(&self, role: &str) -> bool {
        let pos = roles().position(|r| r == role);
        let (ins, outs) = (&self.inputs, &self.outputs);
        match pos {
            Some(i @ 0..=2) => ins.1[..ins.2].contains(&i),
            Some(i @ 3..=5) => outs.1[..outs.2].contains(&(i - 3)),
            Some(6) => self.x0.is_some(),
            _ => false,
        }
    }

    fn fail(&self, e: &str) {
        lock(&self.first_error).get_or_insert_with(|| e.to_owned());
    }
}

/// One episode's instance.
struct Step<'a> {
    inst: &'a mut api::Instance,
    plant: &'a FmuPlant,
    ts_s: f64,
    reading: Reading,
    failed: Option<String>,
}

impl Step<'_> {
    fn read(&mut self) -> Result<(), String> {
        let (vrs, which, n) = &self.plant.outputs;
        let mut got = [0.0f64; 3];
        self.inst.get(&vrs[..*n], &mut got[..*n])?;
        let mut r = [f64::NAN; 3];
        for k in 0..*n {
            r[which[k]] = got[k];
        }
        self.reading = Reading {
            x_m: r[0],
            v_m_s: r[1],
            dp_pa: r[2],
        };
        Ok(())
    }
}

impl ExternalStep for Step<'_> {
    fn reading(&self) -> Reading {
        self.reading
    }

    fn step(&mut self, t_s: f64, u_v: f64, f_dis_n: f64, q_dis_m3_s: f64) -> Result<(), String> {
        let (vrs, which, n) = &self.plant.inputs;
        let all = [u_v, f_dis_n, q_dis_m3_s];
        let mut values = [0.0f64; 3];
        for k in 0..*n {
            values[k] = all[which[k]];
        }
        let done = (self.inst.set(&vrs[..*n], &values[..*n]))
            .and_then(|()| self.inst.step(t_s, self.ts_s))
            .and_then(|()| self.read());
        if let Err(e) = &done {
            self.failed
                .get_or_insert_with(|| format!("at t = {t_s} s: {e}"));
        }
        done
    }
}

impl ExternalPlant for FmuPlant {
    fn episode(
        &self,
        x0_m: f64,
        ts_s: f64,
        body: &mut dyn FnMut(&mut dyn ExternalStep),
    ) -> Result<(), String> {
        let _serial = self.serial.as_ref().map(lock);
        let taken = lock(&self.pool).pop();
        let made = match taken {
            Some(mut i) => i.reset().map(|()| i),
            None => self.lib.instantiate(),
        };
        let x0 = self.x0.map(|vr| [(vr, x0_m)]);
        let set: &[(u32, f64)] = x0.as_ref().map_or(&[], |s| s);
        let mut inst = match made.and_then(|mut i| i.initialise(0.0, set).map(|()| i)) {
            Ok(i) => i,
            Err(e) => {
                self.fail(&e);
                return Err(e);
            }
        };
        let mut step = Step {
            inst: &mut inst,
            plant: self,
            ts_s,
            reading: Reading {
                x_m: f64::NAN,
                v_m_s: f64::NAN,
                dp_pa: f64::NAN,
            },
            failed: None,
        };
        if let Err(e) = step.read() {
            self.fail(&e);
            return Err(e);
        }
        body(&mut step);
        match step.failed.take() {
            None => {
                lock(&self.pool).push(inst);
                Ok(())
            }
            // an instance whose step failed is not used again
            Some(e) => {
                self.fail(&e);
                Err(e)
            }
        }
    }

    fn first_error(&self) -> Option<String> {
        lock(&self.first_error).clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn described(unit: &str, causality: &str) -> Description {
        let xml = format!(
            r#"<fmiModelDescription fmiVersion="2.0" guid="g"><CoSimulation modelIdentifier="m"/>
<ModelVariables>
<ScalarVariable name="u_v" valueReference="1" causality="input"><Real unit="V"/></ScalarVariable>
<ScalarVariable name="s" valueReference="2" causality="{causality}"><Real unit="{unit}"/></ScalarVariable>
<ScalarVariable name="dp_pa" valueReference="3" causality="output"><Real/></ScalarVariable>
</ModelVariables></fmiModelDescription>"#
        );
        description::parse(&xml).unwrap()
    }

    #[test]
    fn ports_connect_by_role_and_refuse_units_causalities_and_names_that_do_not_fit() {
        let ports: BTreeMap<String, String> = [("x_m".to_string(), "s".to_string())].into();
        let vr = FmuPlant::connect(&described("m", "output"), &ports).unwrap();
        // u_v and dp_pa by their own names, x_m by the one given, the rest absent
        assert_eq!(vr, [Some(1), None, None, Some(2), None, Some(3), None]);
        let e = FmuPlant::connect(&described("mm", "output"), &ports).unwrap_err();
        assert!(e.contains("\"s\" is in mm, where x_m is in m"), "{e}");
        let e = FmuPlant::connect(&described("m", "input"), &ports).unwrap_err();
        assert!(e.contains("must be a Real output"), "{e}");
        let e = FmuPlant::connect(&described("m", "output"), &BTreeMap::new()).unwrap_err();
        assert!(
            e.contains("no variable \"x_m\"") && e.contains("plant.fmu_ports.x_m"),
            "{e}"
        );
        let mut wrong = ports.clone();
        wrong.insert("v_m_s".into(), "w".into());
        let e = FmuPlant::connect(&described("m", "output"), &wrong).unwrap_err();
        assert!(e.contains("no variable \"w\""), "{e}");
    }

    #[test]
    fn paths_become_file_uris() {
        assert_eq!(file_uri(Path::new("/tmp/a b/r%")), "file:///tmp/a%20b/r%25");
    }
}
