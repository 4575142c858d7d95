//! The experiment format described from the structs the parser uses: a JSON Schema
//! (`ehatune schema`, for TOML editors: taplo / Even Better TOML) and a table of every key with
//! its type, unit, default, allowed values and meaning (`ehatune keys`, docs/keys.md). Both
//! come from the same derive, so they cannot drift from what the parser accepts.

use serde::Serialize;
use serde_json::{Map, Value};

use super::config::ExperimentConfig;

/// The `$id` the schema names itself by (also what `#:schema` lines may point at).
pub const SCHEMA_ID: &str = "https://ehatune.dev/schema/experiment.json";

/// The JSON Schema of an experiment file (after defaults: every key optional). The top-level
/// `include` list, resolved before parsing, is part of it.
pub fn schema() -> Value {
    let mut s = serde_json::to_value(schemars::schema_for!(ExperimentConfig))
        .unwrap_or_else(|_| Value::Object(Map::new()));
    if let Some(o) = s.as_object_mut() {
        o.insert("$id".into(), Value::String(SCHEMA_ID.into()));
        o.insert(
            "title".into(),
            Value::String("ehatune experiment (TOML)".into()),
        );
        if let Some(Value::Object(p)) = o.get_mut("properties") {
            p.insert(
                "include".into(),
                serde_json::json!({
                    "description": "Files (relative to this one) merged in first, in order; this file's keys win.",
                    "type": "array",
                    "items": { "type": "string" }
                }),
            );
        }
    }
    s
}

/// One key of the experiment format.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyDoc {
    /// Dotted path (`plant.mass`); `<name>` stands for a name the user chooses.
    pub key: String,
    /// number, integer, string, boolean, array, table, or one of the allowed values.
    pub kind: String,
    /// SI unit, when the key has one.
    pub unit: Option<String>,
    /// The default, as TOML would write it (none: required or absent by default).
    pub default: Option<String>,
    /// Allowed values or range.
    pub allowed: Option<String>,
    /// What it means (the first sentence of its documentation).
    pub meaning: String,
}

/// Every key of the format, in alphabetical order, or those under `section` (`plant`,
/// `scenarios.vary`); `None` when no key is under it.
pub fn keys(section: Option<&str>) -> Option<Vec<KeyDoc>> {
    let s = schema();
    let defs = s
        .get("$defs")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    let mut out = vec![];
    walk(&s, "", None, &defs, &mut out);
    let out: Vec<KeyDoc> = match section {
        None => out,
        Some(sec) => out
            .into_iter()
            .filter(|k| k.key == sec || k.key.starts_with(&format!("{sec}.")))
            .collect(),
    };
    (!out.is_empty()).then_some(out)
}

/// The sections (top-level tables) of the format.
pub fn sections() -> Vec<String> {
    let s = schema();
    s.get("properties")
        .and_then(Value::as_object)
        .map(|p| {
            p.iter()
                .filter(|(_, v)| is_table(v, s.get("$defs")))
                .map(|(k, _)| k.clone())
                .collect()
        })
        .unwrap_or_default()
}

fn is_table(v: &Value, defs: Option<&Value>) -> bool {
    let defs = defs.and_then(Value::as_object).cloned().unwrap_or_default();
    let r = resolve(v, &defs);
    r.get("properties").is_some()
}

/// `v` with a `$ref` (or a single-element `allOf`/`anyOf` with null) followed.
fn resolve(v: &Value, defs: &Map<String, Value>) -> Value {
    if let Some(r) = v.get("$ref").and_then(Value::as_str) {
        let name = r.rsplit('/').next().unwrap_or("");
        let mut t = defs.get(name).cloned().unwrap_or(Value::Null);
        // keep the field's own description and default over the type's
        if let (Some(o), Some(src)) = (t.as_object_mut(), v.as_object()) {
            for k in ["description", "default"] {
                if let Some(x) = src.get(k) {
                    o.insert(k.into(), x.clone());
                }
            }
        }
        return resolve(&t, defs);
    }
    for key in ["anyOf", "oneOf", "allOf"] {
        if let Some(alts) = v.get(key).and_then(Value::as_array) {
            let non_null: Vec<&Value> = alts
                .iter()
                .filter(|a| a.get("type").and_then(Value::as_str) != Some("null"))
                .collect();
            if non_null.len() == 1 {
                let mut t = resolve(non_null[0], defs);
                if let (Some(o), Some(src)) = (t.as_object_mut(), v.as_object()) {
                    for k in ["description", "default"] {
                        if let Some(x) = src.get(k) {
                            o.insert(k.into(), x.clone());
                        }
                    }
                }
                return t;
            }
        }
    }
    v.clone()
}

fn walk(
    v: &Value,
    path: &str,
    default: Option<&Value>,
    defs: &Map<String, Value>,
    out: &mut Vec<KeyDoc>,
) {
    let r = resolve(v, defs);
    let own_default = r.get("default").or(default);
    if let Some(props) = r.get("properties").and_then(Value::as_object) {
        for (k, sub) in props {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            let d = own_default.and_then(|d| d.get(k));
            walk(sub, &p, d, defs, out);
        }
        return;
    }
    if let Some(extra) = r.get("additionalProperties").filter(|x| x.is_object()) {
        let sub = resolve(extra, defs);
        if sub.get("properties").is_some() {
            walk(&sub, &format!("{path}.<name>"), None, defs, out);
            return;
        }
        out.push(leaf(&format!("{path}.<name>"), &sub, None, &r, defs));
        tagged_fields(&format!("{path}.<name>"), &sub, defs, out);
        return;
    }
    if let Some(items) = r.get("items") {
        let it = resolve(items, defs);
        if it.get("properties").is_some() {
            out.push(leaf(path, &r, own_default, &r, defs));
            walk(&it, &format!("{path}[]"), None, defs, out);
            return;
        }
    }
    out.push(leaf(path, &r, own_default, &r, defs));
}

/// The fields of an internally tagged table (a `[scenarios.vary]` distribution): one row per
/// field with the variants that have it (`uniform: Lower bound; normal: …`).
fn tagged_fields(path: &str, r: &Value, defs: &Map<String, Value>, out: &mut Vec<KeyDoc>) {
    let Some(alts) = r.get("oneOf").and_then(Value::as_array) else {
        return;
    };
    let mut fields: std::collections::BTreeMap<String, (Value, Vec<String>)> = Default::default();
    for a in alts {
        let a = resolve(a, defs);
        let Some(props) = a.get("properties").and_then(Value::as_object) else {
            continue;
        };
        let tag = props
            .values()
            .find_map(|t| t.get("const").and_then(Value::as_str))
            .unwrap_or("")
            .to_owned();
        for (k, v) in props {
            if v.get("const").is_some() {
                continue;
            }
            let d = v.get("description").and_then(Value::as_str).unwrap_or("");
            let e = fields
                .entry(k.clone())
                .or_insert_with(|| (v.clone(), vec![]));
            e.1.push(format!("{tag}: {}", d.trim_end_matches('.')));
        }
    }
    for (k, (v, uses)) in fields {
        let mut row = leaf(&format!("{path}.{k}"), &v, None, &v, defs);
        row.meaning = uses.join("; ");
        out.push(row);
    }
}

/// The row of a leaf key.
fn leaf(
    path: &str,
    r: &Value,
    default: Option<&Value>,
    doc: &Value,
    defs: &Map<String, Value>,
) -> KeyDoc {
    let description = doc
        .get("description")
        .or_else(|| r.get("description"))
        .and_then(Value::as_str)
        .unwrap_or("")
        .replace('\n', " ");
    let (meaning, unit) = meaning_and_unit(&description);
    let (kind, allowed) = kind_and_allowed(r, defs);
    KeyDoc {
        key: path.to_owned(),
        kind,
        unit,
        default: default.filter(|d| !d.is_null()).map(toml_text),
        allowed,
        meaning,
    }
}

/// A JSON value as TOML writes it.
fn toml_text(v: &Value) -> String {
    match v {
        Value::String(s) => format!("{s:?}"),
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(toml_text).collect::<Vec<_>>().join(", ")
        ),
        Value::Object(o) if o.is_empty() => "{}".into(),
        Value::Object(o) => format!(
            "{{ {} }}",
            o.iter()
                .map(|(k, x)| format!("{k} = {}", toml_text(x)))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Value::Number(n) => match (n.as_i64(), n.as_f64()) {
            (Some(i), _) => i.to_string(),
            (None, Some(x)) => number(x),
            _ => n.to_string(),
        },
        other => other.to_string(),
    }
}

/// A float as a person writes it: 20.0, 0.001, 2.1e8, 5.78e-5.
fn number(x: f64) -> String {
    if x == 0.0 || (1e-3..1e5).contains(&x.abs()) {
        let s = x.to_string();
        if s.contains('.') {
            s
        } else {
            format!("{s}.0")
        }
    } else {
        format!("{x:e}")
    }
}

/// The kind of a leaf and its allowed values or range.
fn kind_and_allowed(r: &Value, defs: &Map<String, Value>) -> (String, Option<String>) {
    let strings = |a: &Vec<Value>| -> Vec<String> {
        a.iter()
            .filter_map(|x| x.as_str().map(|s| format!("\"{s}\"")))
            .collect()
    };
    if let Some(e) = r.get("enum").and_then(Value::as_array) {
        return ("choice".into(), Some(strings(e).join(", ")));
    }
    if let Some(alts) = r
        .get("oneOf")
        .or_else(|| r.get("anyOf"))
        .and_then(Value::as_array)
    {
        let mut names = vec![];
        for a in alts {
            if let Some(c) = a.get("const").and_then(Value::as_str) {
                names.push(format!("\"{c}\""));
            } else if let Some(e) = a.get("enum").and_then(Value::as_array) {
                names.extend(strings(e));
            } else if let Some(p) = a.get("properties").and_then(Value::as_object) {
                // an internally tagged table: its tag's values
                for (_, t) in p {
                    if let Some(c) = t.get("const").and_then(Value::as_str) {
                        names.push(format!("\"{c}\""));
                    } else if let Some(e) = t.get("enum").and_then(Value::as_array) {
                        names.extend(strings(e));
                    }
                }
            }
        }
        if !names.is_empty() {
            return ("choice".into(), Some(names.join(", ")));
        }
        return ("table".into(), None);
    }
    let ty = match r.get("type") {
        Some(Value::String(t)) => t.clone(),
        Some(Value::Array(a)) => a
            .iter()
            .filter_map(Value::as_str)
            .filter(|t| *t != "null")
            .collect::<Vec<_>>()
            .join(" or "),
        _ => "any".into(),
    };
    let mut range = vec![];
    // unsigned integers say "≥ 0": that goes without saying
    if let Some(m) = r.get("minimum").filter(|m| m.as_f64() != Some(0.0)) {
        range.push(format!("≥ {m}"));
    }
    if let Some(m) = r.get("maximum") {
        range.push(format!("≤ {m}"));
    }
    let kind = match ty.as_str() {
        "object" => "table".to_owned(),
        "array" => {
            let items = r.get("items").map(|i| resolve(i, defs));
            // an array of a choice (a `$ref` to string constants, or strings with an `enum`):
            // its values
            if let Some((_, values)) = (items.as_ref())
                .map(|i| kind_and_allowed(i, defs))
                .filter(|(k, _)| k == "choice")
            {
                return ("array of choice".into(), values);
            }
            match items
                .as_ref()
                .and_then(|i| i.get("type"))
                .and_then(Value::as_str)
            {
                Some("object") | None => "array of tables".into(),
                Some(t) => format!("array of {t}"),
            }
        }
        _ => ty,
    };
    (kind, (!range.is_empty()).then(|| range.join(", ")))
}

/// The SI units (and a few counts) the documentation writes after a comma: `Load mass M, kg.`
const UNITS: &[&str] = &[
    "kg",
    "m",
    "m²",
    "m³",
    "m³/rad",
    "m³/s",
    "m³/(s·Pa)",
    "m/s",
    "s",
    "Pa",
    "N",
    "N/m",
    "N·s/m",
    "V",
    "V/m",
    "V/(m·s)",
    "rad/s",
    "rad/s/V",
    "dB",
    "degrees",
    "Hz",
    "samples",
];

/// The first sentence of a key's documentation without its "Default …" part, and the unit it
/// gives as ", UNIT" (`Load mass M, kg.`, `Static level, N: …`) or " in UNIT".
fn meaning_and_unit(description: &str) -> (String, Option<String>) {
    let first = first_sentence(description.trim());
    let meaning = first.trim_end_matches('.').trim().to_owned();
    let token = |t: &str| -> Option<String> {
        let w = t.split_whitespace().next()?;
        let w = w.trim_end_matches([',', '.', ':', ';']);
        UNITS.contains(&w).then(|| w.to_owned())
    };
    let unit = meaning
        .match_indices(", ")
        .find_map(|(i, _)| token(&meaning[i + 2..]))
        .or_else(|| {
            meaning
                .match_indices(" in ")
                .find_map(|(i, _)| token(&meaning[i + 4..]))
        });
    (meaning, unit)
}

/// Up to the first ". " that ends a sentence (not "Eq. 2", "e.g. ", "i.e. ").
fn first_sentence(text: &str) -> &str {
    let b = text.as_bytes();
    let mut i = 0;
    while let Some(j) = text[i..].find(". ") {
        let at = i + j;
        let before = &text[..at];
        let word = before
            .rsplit(|c: char| c.is_whitespace() || c == '(')
            .next()
            .unwrap_or("");
        let abbrev = matches!(word, "Eq" | "e.g" | "i.e" | "Fig" | "vs" | "approx" | "cf");
        if !abbrev
            && b.get(at + 2)
                .is_some_and(|c| c.is_ascii_uppercase() || !c.is_ascii())
        {
            return &text[..at + 1];
        }
        i = at + 2;
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_and_meanings_are_read_from_the_documentation() {
        assert_eq!(
            meaning_and_unit("Load mass M, kg. Default 20."),
            ("Load mass M, kg".into(), Some("kg".into()))
        );
        let (m, u) = meaning_and_unit(
            "Numerator of G_V(s) (Eq. 2), highest power first: [b1, b0] in rad/s/V. Default [0.2779, 40.55].",
        );
        assert_eq!(u.as_deref(), Some("rad/s/V"));
        assert!(m.starts_with("Numerator of G_V(s) (Eq. 2)"), "{m}");
        assert_eq!(
            meaning_and_unit("Seed of everything random. Default 0.").1,
            None
        );
    }

    #[test]
    fn every_plant_key_is_listed_with_its_unit_and_default() {
        let k = keys(Some("plant")).expect("plant keys");
        let names: Vec<&str> = k.iter().map(|x| x.key.as_str()).collect();
        assert_eq!(names.len(), 14, "{names:?}");
        assert!(names.contains(&"plant.fmu") && names.contains(&"plant.fmu_ports.<name>"));
        let mass = k.iter().find(|x| x.key == "plant.mass").expect("mass");
        assert_eq!(mass.unit.as_deref(), Some("kg"));
        assert_eq!(mass.default.as_deref(), Some("20.0"));
        assert!(keys(Some("no-such-section")).is_none());
    }

    #[test]
    fn a_distributions_fields_are_listed_with_the_variants_that_have_them() {
        let rows = keys(Some("scenarios.vary")).expect("rows");
        let low = rows
            .iter()
            .find(|r| r.key == "scenarios.vary.<name>.low")
            .expect("low listed");
        assert!(
            low.meaning.contains("uniform:") && low.meaning.contains("normal:"),
            "{low:?}"
        );
        for k in ["mean", "std", "median", "sigma", "values"] {
            assert!(
                rows.iter()
                    .any(|r| r.key == format!("scenarios.vary.<name>.{k}")),
                "{k}"
            );
        }
    }

    #[test]
    fn an_array_of_names_is_typed_as_a_choice_with_its_values() {
        let rows = keys(Some("search")).expect("rows");
        let pareto = rows
            .iter()
            .find(|r| r.key == "search.pareto")
            .expect("pareto listed");
        assert_eq!(pareto.kind, "array of choice");
        let allowed = pareto.allowed.as_deref().unwrap_or("");
        for name in ["\"objective\"", "\"gain_margin_db\"", "\"peak_dp\""] {
            assert!(allowed.contains(name), "{allowed}");
        }
        let levels = rows
            .iter()
            .find(|r| r.key == "search.pareto_levels")
            .expect("levels listed");
        assert_eq!(levels.kind, "array of number");
    }
}
