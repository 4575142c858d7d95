//! `--set KEY=VALUE`: dotted keys into a TOML table (`controller.kp`, `reference.steps[0].size`,
//! `scenarios.vary."plant.mass"`).

/// Applies one `KEY=VALUE` override to a TOML table. The value is read as TOML (number, bool,
/// array, inline table) and otherwise taken as a string. Keys are dotted; `steps[0]` indexes
/// an array.
pub fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), (String, String)> {
    let Some((key, raw)) = set.split_once('=') else {
        return Err((
            set.to_owned(),
            "an override takes KEY=VALUE, e.g. controller.kp=3585".into(),
        ));
    };
    let key = key.trim();
    let raw = raw.trim();
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) if looks_numeric(raw) => {
            return Err((
                key.to_owned(),
                format!(
                    "{} is a number out of range (integers to ±9.2e18, floats to ±1.8e308)",
                    ehatune_sim::error::cut(raw.to_owned())
                ),
            ))
        }
        Err(_) => toml::Value::String(raw.to_owned()),
    };
    apply_value(table, key, value)
}

/// Digits with an optional sign, point and exponent: what TOML would read as a number.
fn looks_numeric(raw: &str) -> bool {
    let t = raw.trim_start_matches(['+', '-']);
    !t.is_empty()
        && t.starts_with(|c: char| c.is_ascii_digit())
        && t.chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '+' | '-' | '_'))
}

/// The most segments a dotted key has (`scenarios.vary."friction.coulomb"` has three).
pub const MAX_KEY_SEGMENTS: usize = 16;

/// Sets the value at a dotted key (`a.b[2].c`), creating tables on the way.
pub fn apply_value(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), (String, String)> {
    let bad = |m: &str| (ehatune_sim::error::cut(key.to_owned()), m.to_owned());
    let parts = split_key(key).ok_or_else(|| bad("unbalanced quotes in key"))?;
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key segment"));
    }
    if parts.len() > MAX_KEY_SEGMENTS {
        return Err(bad(&format!(
            "{} segments: an experiment's keys are at most {MAX_KEY_SEGMENTS} deep",
            parts.len()
        )));
    }
    let mut cur = table;
    for (i, part) in parts.iter().enumerate() {
        let part = part.as_str();
        let (name, index) = match part.split_once('[').filter(|_| !part.starts_with('"')) {
            Some((n, rest)) => {
                let ix = rest
                    .strip_suffix(']')
                    .and_then(|r| r.parse::<usize>().ok())
                    .ok_or_else(|| bad("bad array index"))?;
                (n, Some(ix))
            }
            None => (part.trim_matches('"'), None),
        };
        let last = i + 1 == parts.len();
        match index {
            None if last => {
                cur.insert(name.to_owned(), value);
                return Ok(());
            }
            None => {
                let entry = cur
                    .entry(name.to_owned())
                    .or_insert_with(|| toml::Value::Table(Default::default()));
                cur = entry
                    .as_table_mut()
                    .ok_or_else(|| bad(&format!("`{name}` is not a table")))?;
            }
            Some(ix) => {
                let arr = cur
                    .get_mut(name)
                    .and_then(|v| v.as_array_mut())
                    .ok_or_else(|| bad(&format!("`{name}` is not an array in the file")))?;
                let len = arr.len();
                let slot = arr
                    .get_mut(ix)
                    .ok_or_else(|| bad(&format!("index {ix} out of range (length {len})")))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                cur = slot
                    .as_table_mut()
                    .ok_or_else(|| bad(&format!("`{name}[{ix}]` is not a table")))?;
            }
        }
    }
    Ok(())
}

/// Splits a dotted key at dots outside double quotes (`scenarios.vary."plant.mass"`).
fn split_key(key: &str) -> Option<Vec<String>> {
    let mut parts = vec![String::new()];
    let mut quoted = false;
    for ch in key.chars() {
        match ch {
            '"' => {
                quoted = !quoted;
                parts.last_mut()?.push(ch);
            }
            '.' if !quoted => parts.push(String::new()),
            _ => parts.last_mut()?.push(ch),
        }
    }
    (!quoted).then_some(parts)
}
