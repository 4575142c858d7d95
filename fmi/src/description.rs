//! What an FMU's `modelDescription.xml` tells an importer: its identity and the value
//! references of the variables ehatune connects.

use std::collections::BTreeMap;

/// A scalar variable of the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Its value reference.
    pub vr: u32,
    /// `input`, `output`, `parameter`, `local`, … (FMI 2.0's `causality`, `local` if absent).
    pub causality: String,
    /// `Real`, `Integer`, `Boolean`, `String` or `Enumeration`.
    pub kind: String,
    /// Its unit, if it declares one.
    pub unit: Option<String>,
}

/// The parts of `modelDescription.xml` an importer needs.
#[derive(Debug, Clone)]
pub struct Description {
    /// `fmiVersion`.
    pub fmi_version: String,
    /// `modelName`.
    pub model_name: String,
    /// `guid`, handed back at instantiation.
    pub guid: String,
    /// The Co-Simulation `modelIdentifier`: the shared library's name.
    pub model_identifier: String,
    /// Whether only one instance may exist in a process at a time.
    pub once_per_process: bool,
    /// The variables by name.
    pub variables: BTreeMap<String, Variable>,
}

fn yes(v: Option<&str>) -> bool {
    v == Some("true")
}

/// Reads `text` (the file's contents).
pub fn parse(text: &str) -> Result<Description, String> {
    let doc = roxmltree::Document::parse(text).map_err(|e| format!("not XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "fmiModelDescription" {
        return Err(format!(
            "its root element is <{}>, not <fmiModelDescription>",
            root.tag_name().name()
        ));
    }
    let attr = |name: &str| root.attribute(name).map(str::to_owned);
    let fmi_version = attr("fmiVersion").unwrap_or_default();
    if !fmi_version.starts_with("2.") {
        return Err(format!(
            "fmiVersion {fmi_version:?}: ehatune imports FMI 2.0 Co-Simulation FMUs"
        ));
    }
    let guid = attr("guid").ok_or("no guid attribute")?;
    let cs = root
        .children()
        .find(|n| n.has_tag_name("CoSimulation"))
        .ok_or("no <CoSimulation> element: a Model Exchange FMU cannot be stepped as a plant")?;
    let model_identifier = cs
        .attribute("modelIdentifier")
        .ok_or("<CoSimulation> has no modelIdentifier")?
        .to_owned();
    let mut variables = BTreeMap::new();
    let vars = root.children().find(|n| n.has_tag_name("ModelVariables"));
    for v in vars
        .iter()
        .flat_map(|n| n.children())
        .filter(|n| n.has_tag_name("ScalarVariable"))
    {
        let name = v
            .attribute("name")
            .ok_or("a <ScalarVariable> without a name")?;
        let vr = v
            .attribute("valueReference")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| format!("variable {name:?}: no valueReference"))?;
        let ty = v.children().find(|n| n.is_element());
        variables.insert(
            name.to_owned(),
            Variable {
                vr,
                causality: v.attribute("causality").unwrap_or("local").to_owned(),
                kind: ty.map_or("", |t| t.tag_name().name()).to_owned(),
                unit: ty.and_then(|t| t.attribute("unit")).map(str::to_owned),
            },
        );
    }
    Ok(Description {
        fmi_version,
        model_name: attr("modelName").unwrap_or_default(),
        guid,
        model_identifier,
        once_per_process: yes(cs.attribute("canBeInstantiatedOnlyOncePerProcess")),
        variables,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="eha" guid="{abc}">
  <CoSimulation modelIdentifier="eha_plant" canBeInstantiatedOnlyOncePerProcess="false"/>
  <ModelVariables>
    <ScalarVariable name="u_v" valueReference="0" causality="input"><Real unit="V" start="0"/></ScalarVariable>
    <ScalarVariable name="x_m" valueReference="3" causality="output"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="9"><Integer/></ScalarVariable>
  </ModelVariables>
</fmiModelDescription>"#;

    #[test]
    fn a_co_simulation_description_gives_its_variables() {
        let d = parse(XML).unwrap();
        assert_eq!(
            (d.guid.as_str(), d.model_identifier.as_str()),
            ("{abc}", "eha_plant")
        );
        assert!(!d.once_per_process);
        let u = &d.variables["u_v"];
        assert_eq!(
            (u.vr, u.causality.as_str(), u.kind.as_str()),
            (0, "input", "Real")
        );
        assert_eq!(u.unit.as_deref(), Some("V"));
        assert_eq!(d.variables["n"].causality, "local");
        assert_eq!(d.variables["n"].kind, "Integer");
    }

    #[test]
    fn descriptions_it_cannot_import_say_why() {
        assert!(parse("<x/>")
            .unwrap_err()
            .contains("not <fmiModelDescription>"));
        let me = XML.replace("CoSimulation", "ModelExchange");
        assert!(parse(&me).unwrap_err().contains("Model Exchange"));
        let v3 = XML.replace("fmiVersion=\"2.0\"", "fmiVersion=\"3.0\"");
        assert!(parse(&v3).unwrap_err().contains("FMI 2.0"));
        assert!(parse("<fmiModelDescription")
            .unwrap_err()
            .contains("not XML"));
    }
}
