//! `keys` and `schema`: the experiment format as users and editors see it.

use super::{ehatune, root};

fn stdout(out: &std::process::Output) -> String {
    assert!(out.status.success(), "{out:?}");
    String::from_utf8(out.stdout.clone()).expect("UTF-8")
}

/// `keys plant` names all eleven plant keys, each with its SI unit where it has one.
#[test]
fn keys_plant_lists_every_plant_key_with_its_unit() {
    let out = ehatune(&["keys", "plant"]);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    for (key, unit) in [
        ("plant.mass", "kg"),
        ("plant.area", "m²"),
        ("plant.volume", "m³"),
        ("plant.bulk_modulus", "Pa"),
        ("plant.displacement", "m³/rad"),
        ("plant.leakage", "m³/(s·Pa)"),
        ("plant.cross_port_leakage", "m³/(s·Pa)"),
        ("plant.u_max", "V"),
        ("plant.relief_pressure", "Pa"),
        ("plant.motor_num", "rad/s/V"),
        ("plant.lag_samples", "samples"),
    ] {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(key))
            .unwrap_or_else(|| panic!("no line for {key} in:\n{text}"));
        assert!(line.contains(unit), "{key} without its unit {unit}: {line}");
    }
    // the denominator of G_V(s) has mixed units (s², s, 1) and is listed without one
    assert!(text.contains("plant.motor_den"), "{text}");
    let count = text.lines().filter(|l| l.starts_with("plant.")).count();
    assert_eq!(count, 14, "{text}");
    // the FMU that may step in place of the model, and its ports
    assert!(
        text.contains("plant.fmu ") && text.contains("plant.fmu_ports.<name>"),
        "{text}"
    );
}

/// An unknown section is a usage error naming the sections there are.
#[test]
fn keys_of_an_unknown_section_is_exit_2_naming_the_sections() {
    let out = ehatune(&["keys", "plnt"]);
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("plnt") && err.contains("plant") && err.contains("friction"),
        "{err}"
    );
}

/// docs/keys.md and docs/experiment.schema.json are what the binary generates today.
#[test]
fn generated_docs_are_in_sync_with_the_parser() {
    let md = stdout(&ehatune(&["keys", "--markdown"]));
    let on_disk = std::fs::read_to_string(root().join("docs/keys.md")).expect("docs/keys.md");
    assert!(
        md.trim_end() == on_disk.trim_end(),
        "docs/keys.md is stale: run `ehatune keys --markdown > docs/keys.md`"
    );
    let schema = stdout(&ehatune(&["schema"]));
    let on_disk = std::fs::read_to_string(root().join("docs/experiment.schema.json"))
        .expect("docs/experiment.schema.json");
    assert!(
        schema.trim_end() == on_disk.trim_end(),
        "docs/experiment.schema.json is stale: run `ehatune schema --out docs/experiment.schema.json`"
    );
}

/// Every TOML file under experiments/ validates against the schema as written (an included
/// fragment too: every section is optional), and the schema refuses what the parser refuses.
#[test]
fn every_experiment_file_validates_against_the_schema() {
    let schema: serde_json::Value =
        serde_json::from_str(&stdout(&ehatune(&["schema"]))).expect("the schema is JSON");
    let validator = jsonschema::validator_for(&schema).expect("the schema is a valid JSON Schema");
    let mut files = Vec::new();
    collect_toml(&root().join("experiments"), &mut files);
    assert!(
        files.len() >= 20,
        "only {} experiment files found",
        files.len()
    );
    for f in &files {
        let text = std::fs::read_to_string(f).expect("readable");
        let value: toml::Value = toml::from_str(&text).expect("valid TOML");
        let json = serde_json::to_value(&value).expect("TOML as JSON");
        let errors: Vec<String> = validator
            .iter_errors(&json)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(errors.is_empty(), "{}: {}", f.display(), errors.join("; "));
    }
    // and it is not a schema that accepts anything
    for bad in [
        "[plant]\nmas = 20.0\n",
        "[plant]\nmass = \"heavy\"\n",
        "[controller]\nkind = \"pid\"\n",
        "[friction]\nmodel = \"coulomb-ish\"\n",
        "seed = -1\n",
    ] {
        let value: toml::Value = toml::from_str(bad).expect("valid TOML");
        let json = serde_json::to_value(&value).expect("TOML as JSON");
        assert!(!validator.is_valid(&json), "the schema accepts {bad:?}");
    }
}

fn collect_toml(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).expect("readable folder").flatten() {
        let p = e.path();
        if p.is_dir() {
            collect_toml(&p, out);
        } else if p.extension().is_some_and(|x| x == "toml") {
            out.push(p);
        }
    }
}

/// `completions bash` is a script bash accepts, offering every command.
#[test]
fn bash_completions_parse_and_offer_the_commands() {
    let script = stdout(&ehatune(&["completions", "bash"]));
    for cmd in ["tune", "verify", "keys", "init", "completions", "export"] {
        assert!(script.contains(cmd), "no `{cmd}` in the script");
    }
    let mut child = std::process::Command::new("bash")
        .arg("-n")
        .stdin(std::process::Stdio::piped())
        .spawn()
        .expect("bash runs");
    use std::io::Write;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(script.as_bytes())
        .expect("write");
    assert!(
        child.wait().expect("bash ends").success(),
        "bash -n refuses the script"
    );
    let bad = ehatune(&["completions", "tcsh"]);
    assert_eq!(bad.status.code(), Some(2));
}
