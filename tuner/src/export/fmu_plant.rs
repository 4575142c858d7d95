//! `export --format fmu --plant`: a run's plant as an FMI 2.0 Co-Simulation FMU.
//!
//! The FMU holds the run's resolved experiment (`resources/experiment.toml`: the plant,
//! friction, encoder and numerics the run simulated, fitted values included when the
//! experiment included them) and the library that steps it (`ehatune-fmu`, built with the
//! command line), so an importer advances the very plant an episode advances, one sample
//! time per communication step at a time, the inputs held over each.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::error::UsageError;
use crate::runfolder as folder;

/// The plant FMU's model identifier (its library's name inside the FMU).
pub const MODEL_IDENTIFIER: &str = "ehatune_plant";

/// The GUID the plant library checks at instantiation (one per ehatune version: the library
/// and the description are written together).
pub const GUID: &str = concat!("{ehatune-plant-", env!("CARGO_PKG_VERSION"), "}");

/// A variable of the plant FMU: name, value reference, causality, unit, description.
const PORTS: [(&str, u32, &str, &str, &str); 8] = [
    ("u_v", 0, "input", "V", "motor voltage"),
    ("f_dis_n", 1, "input", "N", "force disturbance on the load"),
    (
        "q_dis_m3_s",
        2,
        "input",
        "m3/s",
        "flow disturbance (leak) into the cylinder",
    ),
    ("x_m", 3, "output", "m", "load position"),
    ("x_meas_m", 4, "output", "m", "encoder reading"),
    ("dp_pa", 5, "output", "Pa", "pressure differential"),
    ("v_m_s", 6, "output", "m/s", "load velocity"),
    ("x0_m", 7, "parameter", "m", "initial position (at rest)"),
];

/// modelDescription.xml of the plant of experiment `name` (sample time `ts`, initial
/// position `x0_m`).
pub fn model_description(name: &str, sha256: &str, ts: f64, x0_m: f64) -> String {
    let esc = |s: &str| {
        s.replace('&', "&amp;")
            .replace('<', "&lt;")
            .replace('"', "&quot;")
    };
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{MODEL_IDENTIFIER}\" guid=\"{GUID}\" \
         description=\"ehatune EHA plant of experiment {} (resolved experiment sha256 {sha256})\" \
         generationTool=\"ehatune {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        esc(name),
        env!("CARGO_PKG_VERSION")
    ));
    x.push_str(&format!(
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
         canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\"/>\n"
    ));
    x.push_str("  <UnitDefinitions>\n");
    for (u, base) in [
        ("V", "kg=\"1\" m=\"2\" s=\"-3\" A=\"-1\""),
        ("N", "kg=\"1\" m=\"1\" s=\"-2\""),
        ("m3/s", "m=\"3\" s=\"-1\""),
        ("m", "m=\"1\""),
        ("Pa", "kg=\"1\" m=\"-1\" s=\"-2\""),
        ("m/s", "m=\"1\" s=\"-1\""),
    ] {
        x.push_str(&format!(
            "    <Unit name=\"{u}\"><BaseUnit {base}/></Unit>\n"
        ));
    }
    x.push_str("  </UnitDefinitions>\n");
    x.push_str(&format!(
        "  <DefaultExperiment startTime=\"0\" stepSize=\"{}\"/>\n  <ModelVariables>\n",
        super::c::lit(ts)
    ));
    for (name, vr, causality, unit, desc) in PORTS {
        let (attrs, start) = match causality {
            "input" => ("variability=\"continuous\"", " start=\"0\"".to_owned()),
            "output" => (
                "variability=\"continuous\" initial=\"calculated\"",
                String::new(),
            ),
            _ => (
                "variability=\"fixed\" initial=\"exact\"",
                format!(" start=\"{}\"", super::c::lit(x0_m)),
            ),
        };
        x.push_str(&format!(
            "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" description=\"{desc}\" causality=\"{causality}\" {attrs}><Real unit=\"{unit}\"{start}/></ScalarVariable>\n"
        ));
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n    <Outputs>\n");
    for i in 4..=7 {
        x.push_str(&format!(
            "      <Unknown index=\"{i}\" dependencies=\"\"/>\n"
        ));
    }
    x.push_str("    </Outputs>\n    <InitialUnknowns>\n");
    for i in 4..=7 {
        x.push_str(&format!(
            "      <Unknown index=\"{i}\" dependencies=\"8\"/>\n"
        ));
    }
    x.push_str("    </InitialUnknowns>\n  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

/// Writes the plant FMU of the run in `dir` to `out` (default `RUN/firmware/ehatune_plant.fmu`),
/// packing `library` (the `ehatune-fmu` shared library); returns the FMU's path.
pub fn export_plant(dir: &Path, out: Option<PathBuf>, library: &Path) -> anyhow::Result<PathBuf> {
    let _lock = folder::lock_run_for(dir, out.as_deref(), "an export")?;
    let data = folder::load(dir)?;
    let so = self::library(library)?;
    let out = out.unwrap_or_else(|| dir.join("firmware").join(format!("{MODEL_IDENTIFIER}.fmu")));
    write_plant(&data.exp, &out, &so)?;
    Ok(out)
}

/// Writes the plant FMU of experiment `e` (its resolved TOML as the resource) to `out`, with
/// the plant library's bytes `so`.
pub fn write_plant(e: &crate::experiment::Experiment, out: &Path, so: &[u8]) -> anyhow::Result<()> {
    if let Some(fmu) = &e.config.plant.fmu {
        return Err(crate::error::UsageError::new(format!(
            "the plant of {} is the FMU {fmu} (plant.fmu) already: use that FMU as the plant",
            e.path.display()
        ))
        .into());
    }
    let so = stripped(so).unwrap_or_else(|| so.to_vec());
    let (text, sha) = folder::resolved(e);
    let x0 = e.nominal_setup().reference.initial();
    let md = model_description(&e.name, &sha, e.config.controller.sample_time, x0);
    let zip = super::zip::archive(&[
        ("modelDescription.xml".into(), md.into_bytes()),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), so),
        ("resources/experiment.toml".into(), text.into_bytes()),
    ])?;
    if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
    }
    crate::files::write_atomic(out, &zip)
}

/// The plant library's bytes (an error saying where it comes from when it cannot be read).
pub fn library(path: &Path) -> anyhow::Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| {
        UsageError::new(format!(
            "cannot read the plant FMU's library {}: {e} (the ehatune-fmu crate builds it, with the command line)",
            path.display()
        ))
        .into()
    })
}

/// The library without its debug information (`strip`, when the system has it): a tenth of
/// the size.
fn stripped(so: &[u8]) -> Option<Vec<u8>> {
    let p = std::env::temp_dir().join(format!("ehatune-plant-{}.so", std::process::id()));
    std::fs::write(&p, so).ok()?;
    let ok = std::process::Command::new("strip")
        .arg("--strip-debug")
        .arg(&p)
        .output()
        .is_ok_and(|o| o.status.success());
    let out = if ok { std::fs::read(&p).ok() } else { None };
    std::fs::remove_file(&p).ok();
    out
}
