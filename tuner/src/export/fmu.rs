//! `export --format fmu`: the tuned controller as an FMI 2.0 Co-Simulation FMU, for the
//! simulation tools that import FMI (Simulink, Dymola, OpenModelica, Hopsan, FMPy).
//!
//! The FMU holds the same generated C as the firmware export (`ehatune_controller.[ch]`) behind
//! the FMI calls (`fmu_controller.c`), its sources, a linux64 binary built here with the
//! system's C compiler (`$CC`, else `cc`), and a `modelDescription.xml` declaring the inputs
//! `x_ref_m` and `x_meas_m` (m), the output `u_v` (V, direct feedthrough), the sample time as
//! the default step, and every gain as a fixed parameter with its unit. The GUID is derived
//! from the values' checksum, so an FMU names the controller it holds.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context as _;

use super::{c, ExportValues, Fixed};
use crate::error::UsageError;

/// The FMU's model identifier (the binary's and the C sources' name).
pub const MODEL_IDENTIFIER: &str = "ehatune_controller";

const WRAPPER: &str = include_str!("fmu_controller.c.in");

/// A fixed parameter of the FMU: name, value, unit, description.
type Parameter = (&'static str, f64, &'static str, &'static str);

fn parameters(v: &ExportValues) -> Vec<Parameter> {
    let s = &v.si;
    let mut p: Vec<Parameter> = vec![
        (
            "kp_v_per_m",
            s.kp_v_per_m,
            "V/m",
            "coarse proportional gain",
        ),
        (
            "switched_gain_v_per_m",
            s.switched_gain_v_per_m,
            "V/m",
            "gain added inside the switching threshold",
        ),
        (
            "switch_threshold_m",
            s.switch_threshold_m,
            "m",
            "|error| below which the switched gain acts",
        ),
        (
            "hysteresis_m",
            s.hysteresis_m,
            "m",
            "hysteresis of the switch",
        ),
        (
            "blend_m",
            s.blend_m,
            "m",
            "linear blend width of the switch",
        ),
        (
            "ki_v_per_m_s",
            s.ki_v_per_m_s,
            "V/(m.s)",
            "gated integral gain",
        ),
        (
            "integral_threshold_m",
            s.integral_threshold_m,
            "m",
            "|error| below which the integrator runs",
        ),
        ("u_max_v", s.u_max_v, "V", "command saturation"),
        (
            "sample_time_s",
            s.sample_time_s,
            "s",
            "controller sample time",
        ),
        (
            "encoder_resolution_m",
            s.encoder_resolution_m,
            "m",
            "encoder count",
        ),
        (
            "delay_samples",
            f64::from(s.delay_samples),
            "",
            "computation delay, samples",
        ),
    ];
    if let Some(aw) = s.anti_windup_v {
        p.push(("anti_windup_v", aw, "V", "limit of the integral term"));
    }
    p
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `x` as an xs:double that reads back to the same value (`INF` for an unbounded threshold,
/// where C says `HUGE_VAL`).
fn xml_number(x: f64) -> String {
    match x {
        x if x == f64::INFINITY => "INF".into(),
        x if x == f64::NEG_INFINITY => "-INF".into(),
        x => format!("{x:?}"),
    }
}

/// The FMU's GUID: the values' checksum and the experiment's SHA-256.
pub fn guid(v: &ExportValues) -> String {
    let e = &v.experiment_sha256;
    let e = e.get(..16).unwrap_or(e);
    format!("{{ehatune-{}-{e}}}", v.checksum)
}

/// modelDescription.xml.
pub fn model_description(v: &ExportValues) -> String {
    let units = [
        ("m", "m=\"1\""),
        ("V", "kg=\"1\" m=\"2\" s=\"-3\" A=\"-1\""),
        ("s", "s=\"1\""),
        ("V/m", "kg=\"1\" m=\"1\" s=\"-3\" A=\"-1\""),
        ("V/(m.s)", "kg=\"1\" m=\"1\" s=\"-4\" A=\"-1\""),
    ];
    let mut x = String::new();
    x.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x.push_str(&format!(
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{id}\" guid=\"{guid}\" \
         description=\"ehatune gain-scheduled EHA position controller: experiment {exp}, run {run}, candidate {cand}, checksum {sum}\" \
         generationTool=\"ehatune {ver}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        id = MODEL_IDENTIFIER,
        guid = guid(v),
        exp = xml_escape(&v.experiment),
        run = xml_escape(&v.run_id),
        cand = v.candidate,
        sum = v.checksum,
        ver = env!("CARGO_PKG_VERSION"),
    ));
    x.push_str(&format!(
        "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"true\" \
         canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" \
         canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\"/>\n"
    ));
    x.push_str("  <UnitDefinitions>\n");
    for (name, base) in units {
        x.push_str(&format!(
            "    <Unit name=\"{}\"><BaseUnit {base}/></Unit>\n",
            xml_escape(name)
        ));
    }
    x.push_str("  </UnitDefinitions>\n");
    x.push_str(&format!(
        "  <DefaultExperiment startTime=\"0\" stepSize=\"{}\"/>\n",
        c::lit(v.si.sample_time_s)
    ));
    x.push_str("  <ModelVariables>\n");
    let var = |x: &mut String, name: &str, vr: usize, attrs: &str, real: &str, desc: &str| {
        x.push_str(&format!(
            "    <ScalarVariable name=\"{name}\" valueReference=\"{vr}\" description=\"{}\" {attrs}><Real {real}/></ScalarVariable>\n",
            xml_escape(desc)
        ));
    };
    var(
        &mut x,
        "x_ref_m",
        0,
        "causality=\"input\" variability=\"continuous\"",
        "unit=\"m\" start=\"0\"",
        "target position",
    );
    var(
        &mut x,
        "x_meas_m",
        1,
        "causality=\"input\" variability=\"continuous\"",
        "unit=\"m\" start=\"0\"",
        "encoder reading",
    );
    var(
        &mut x,
        "u_v",
        2,
        "causality=\"output\" variability=\"discrete\" initial=\"calculated\"",
        "unit=\"V\"",
        "motor voltage command",
    );
    for (i, (name, value, unit, desc)) in parameters(v).iter().enumerate() {
        let unit = match unit.is_empty() {
            true => String::new(),
            false => format!("unit=\"{}\" ", xml_escape(unit)),
        };
        let start = format!("{unit}start=\"{}\"", xml_number(*value));
        var(
            &mut x,
            name,
            10 + i,
            "causality=\"parameter\" variability=\"fixed\" initial=\"exact\"",
            &start,
            desc,
        );
    }
    x.push_str("  </ModelVariables>\n");
    x.push_str(
        "  <ModelStructure>\n    <Outputs><Unknown index=\"3\" dependencies=\"1 2\"/></Outputs>\n",
    );
    x.push_str("    <InitialUnknowns><Unknown index=\"3\" dependencies=\"1 2\"/></InitialUnknowns>\n  </ModelStructure>\n");
    x.push_str("</fmiModelDescription>\n");
    x
}

/// The FMI wrapper's C source for these values.
pub fn wrapper(v: &ExportValues) -> String {
    let p = parameters(v);
    let values: Vec<String> = p.iter().map(|(_, x, _, _)| c::lit(*x)).collect();
    WRAPPER
        .replace("@GUID@", &guid(v))
        .replace("@NPARAMS@", &p.len().to_string())
        .replace("@PARAMS@", &values.join(", "))
}

/// The C compiler: `$CC`, else `cc`.
fn compiler() -> String {
    std::env::var("CC")
        .ok()
        .filter(|c| !c.trim().is_empty())
        .unwrap_or_else(|| "cc".into())
}

/// Builds the FMU for `v` and returns its bytes.
pub fn build(v: &ExportValues, fixed: Option<&Fixed>) -> anyhow::Result<Vec<u8>> {
    let h = c::header(v, fixed);
    let s = c::source(v, fixed);
    let w = wrapper(v);
    let dir =
        std::env::temp_dir().join(format!("ehatune-fmu-{}-{}", std::process::id(), v.checksum));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let built = compile(&dir, &h, &s, &w);
    let so = built
        .and_then(|p| std::fs::read(&p).with_context(|| format!("cannot read {}", p.display())));
    std::fs::remove_dir_all(&dir).ok();
    let so = so?;
    super::zip::archive(&[
        (
            "modelDescription.xml".into(),
            model_description(v).into_bytes(),
        ),
        (format!("binaries/linux64/{MODEL_IDENTIFIER}.so"), so),
        ("sources/ehatune_controller.h".into(), h.into_bytes()),
        ("sources/ehatune_controller.c".into(), s.into_bytes()),
        ("sources/fmu_controller.c".into(), w.into_bytes()),
    ])
}

fn compile(dir: &Path, h: &str, s: &str, w: &str) -> anyhow::Result<PathBuf> {
    for (name, text) in [
        ("ehatune_controller.h", h),
        ("ehatune_controller.c", s),
        ("fmu_controller.c", w),
    ] {
        std::fs::write(dir.join(name), text).with_context(|| format!("cannot write {name}"))?;
    }
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        return Err(UsageError::new(
            "an FMU's binary is built for linux64 only (this is not x86_64 Linux)",
        )
        .into());
    }
    let cc = compiler();
    let out = dir.join(format!("{MODEL_IDENTIFIER}.so"));
    let run = Command::new(&cc)
        .current_dir(dir)
        .args([
            "-std=gnu99",
            "-O2",
            "-fPIC",
            "-shared",
            "-fvisibility=hidden",
            "-o",
        ])
        .arg(&out)
        .args(["fmu_controller.c", "ehatune_controller.c", "-lm"])
        .output();
    match run {
        Err(e) => Err(UsageError::new(format!(
            "cannot run the C compiler `{cc}` ({e}): the FMU's binary is built at export with the system's C compiler; install one (gcc or clang) or name it in CC"
        ))
        .into()),
        Ok(o) if !o.status.success() => Err(UsageError::new(format!(
            "the C compiler `{cc}` failed on the FMU's sources:\n{}",
            String::from_utf8_lossy(&o.stderr)
        ))
        .into()),
        Ok(_) => Ok(out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehatune_sim::prelude::{ControllerConfig, ControllerKind};

    #[test]
    fn the_description_declares_the_ports_the_gains_and_the_step() {
        let c = ControllerConfig {
            kind: ControllerKind::Scheduled,
            kp: 1234.5,
            ..Default::default()
        };
        let v = ExportValues::new(&c, 10.0, 1e-6, 10.0 / 32767.0);
        let x = model_description(&v);
        for want in [
            "name=\"x_ref_m\" valueReference=\"0\"",
            "name=\"x_meas_m\" valueReference=\"1\"",
            "name=\"u_v\" valueReference=\"2\"",
            "name=\"kp_v_per_m\" valueReference=\"10\"",
            "unit=\"V/m\" start=\"1234.5\"",
            "stepSize=\"0.001\"",
            &guid(&v),
        ] {
            assert!(x.contains(want), "{want} not in\n{x}");
        }
        assert!(wrapper(&v).contains(&format!("#define GUID \"{}\"", guid(&v))));
        // a PI controller integrates at every error: its threshold is unbounded
        let pi = ControllerConfig {
            kind: ControllerKind::Pi,
            ..Default::default()
        };
        let x = model_description(&ExportValues::new(&pi, 10.0, 1e-6, 10.0 / 32767.0));
        assert!(x.contains("name=\"integral_threshold_m\""), "{x}");
        assert!(
            x.contains("start=\"INF\"") && !x.contains("HUGE_VAL"),
            "{x}"
        );
    }
}
