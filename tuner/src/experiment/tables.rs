//! Signal tables (`t_s,value` CSV files that `reference.csv` and the disturbances name):
//! parsed here, once per experiment; the simulator only evaluates them.

use ehatune_sim::error::SimError;

/// Parses a two-column CSV (`t_s,value`, header required) into a sorted table.
pub fn parse_table(text: &str, origin: &str) -> Result<Vec<(f64, f64)>, SimError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| SimError::invalid(origin, "line 1", e.to_string()))?
        .iter()
        .map(str::to_owned)
        .collect();
    if header != ["t_s", "value"] {
        return Err(SimError::invalid(
            origin,
            format!("line 1: header `{}`", header.join(",")),
            "must be `t_s,value` (time in s, then the signal in its SI unit)",
        ));
    }
    let mut out = Vec::new();
    for (i, rec) in rdr.records().enumerate() {
        let line = i + 2;
        let rec =
            rec.map_err(|e| SimError::invalid(origin, format!("line {line}"), e.to_string()))?;
        if rec.len() != 2 {
            return Err(SimError::invalid(
                origin,
                format!("line {line}"),
                format!("has {} fields; needs two columns t_s,value", rec.len()),
            ));
        }
        let parse = |s: &str, column: &str| -> Result<f64, SimError> {
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    SimError::invalid(
                        origin,
                        format!("line {line}, column {column}: `{s}`"),
                        "must be a finite number",
                    )
                })
        };
        let t = parse(&rec[0], "t_s")?;
        let v = parse(&rec[1], "value")?;
        if let Some(&(tp, _)) = out.last() {
            if t <= tp {
                return Err(SimError::invalid(
                    origin,
                    format!("line {line}, column t_s: {t}"),
                    format!("times must increase (the row before has {tp})"),
                ));
            }
        }
        out.push((t, v));
    }
    if out.is_empty() {
        return Err(SimError::invalid(
            origin,
            "no rows",
            "needs at least one data row",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehatune_sim::signal::{Signal, SignalConfig};

    #[test]
    fn table_interpolates_and_holds() {
        let t = parse_table("t_s,value\n0,0\n1,10\n", "f.csv").unwrap();
        let s = Signal::new(&SignalConfig::default(), t);
        assert_eq!(s.value(-1.0), 0.0);
        assert!((s.value(0.25) - 2.5).abs() < 1e-12);
        assert_eq!(s.value(5.0), 10.0);
    }

    #[test]
    fn bad_table_names_line() {
        let e = parse_table("t_s,value\n0,0\nx,1\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3, column t_s"), "{e}");
        let e = parse_table("t_s,value\n0,0\n1,inf\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3, column value"), "{e}");
        let e = parse_table("time,force\n0,0\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("t_s,value"), "{e}");
        let e = parse_table("t_s,value\n0,0,3\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("3 fields"), "{e}");
        let e = parse_table("t_s,value\n1,0\n0,1\n", "f.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("increase"), "{e}");
    }
}
