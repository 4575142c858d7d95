//! Measured traces: a CSV with a header, sampled at the controller's sample time.
//!
//! Columns `t_s`, `x_ref_m`, `x_meas_m` are required; `u_v`, `f_dis_n`, `q_dis_m3_s` and
//! `dp_pa` (the chamber pressure difference) are optional; any other column is ignored. A trace's `columns` table maps these names to the
//! file's own (`{ x_meas_m = "pos" }`). Times must be uniformly spaced by the sample time
//! (within `fit.time_tolerance` of it) and are shifted to start at 0.

use std::path::{Path, PathBuf};

use crate::experiment::fit::TraceSpec;
use crate::experiment::InputError;

/// The standard columns: (name, required).
pub const COLUMNS: [(&str, bool); 7] = [
    ("t_s", true),
    ("x_ref_m", true),
    ("x_meas_m", true),
    ("u_v", false),
    ("f_dis_n", false),
    ("q_dis_m3_s", false),
    ("dp_pa", false),
];

/// The largest magnitude each standard column takes (after `t_s`, whose times are checked
/// against the sample time): no rig travels 100 m, drives 100 kV, sees 1 GN, 10 m³/s or
/// 10 GPa, so a value past these is a unit mistake or a corrupt file, not a measurement.
pub const BOUNDS: [(&str, f64); 6] = [
    ("x_ref_m", 100.0),
    ("x_meas_m", 100.0),
    ("u_v", 1e5),
    ("f_dis_n", 1e9),
    ("q_dis_m3_s", 10.0),
    ("dp_pa", 1e10),
];

/// A measured trace, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    /// The file.
    pub path: PathBuf,
    /// How it is replayed.
    pub spec: TraceSpec,
    /// Sample times from 0, s.
    pub t_s: Vec<f64>,
    /// Reference, m.
    pub x_ref_m: Vec<f64>,
    /// Encoder reading, m.
    pub x_meas_m: Vec<f64>,
    /// Motor voltage, V, if recorded.
    pub u_v: Option<Vec<f64>>,
    /// Force disturbance, N, if recorded.
    pub f_dis_n: Option<Vec<f64>>,
    /// Flow disturbance, m³/s, if recorded.
    pub q_dis_m3_s: Option<Vec<f64>>,
    /// Chamber pressure difference, Pa, if recorded (a pressure transducer makes the
    /// friction force visible: see `crate::fit::loss`).
    pub dp_pa: Option<Vec<f64>>,
}

impl Trace {
    /// Samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Its length, s.
    pub fn duration_s(&self) -> f64 {
        self.t_s.last().copied().unwrap_or(0.0)
    }

    /// (t, value) pairs of a column, for a signal table.
    pub fn table(&self, values: &[f64]) -> Vec<(f64, f64)> {
        self.t_s
            .iter()
            .copied()
            .zip(values.iter().copied())
            .collect()
    }
}

/// Reads and checks the trace of `spec` (relative to `dir`) for sample time `ts`.
pub fn read(dir: &Path, spec: &TraceSpec, ts: f64, tol: f64) -> Result<Trace, InputError> {
    let path = dir.join(&spec.csv);
    let bad = |line: u64, column: &str, message: String| InputError::Trace {
        path: path.clone(),
        line,
        column: column.to_owned(),
        message,
    };
    let text = crate::files::read_text(&path, crate::files::MAX_CSV_BYTES).map_err(|error| {
        InputError::Read {
            what: "trace",
            path: path.clone(),
            error,
        }
    })?;
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = r
        .headers()
        .map_err(|e| bad(1, "", format!("no header: {e}")))?
        .iter()
        .map(String::from)
        .collect();
    if header.iter().all(|h| h.is_empty()) {
        return Err(bad(1, "", "empty file: needs a header and rows".into()));
    }
    if let Some(k) = (spec.columns.keys()).find(|k| !COLUMNS.iter().any(|(c, _)| c == k)) {
        let names: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
        return Err(bad(
            1,
            k,
            format!(
                "`columns` maps `{k}`, which is not a standard column (those are {})",
                names.join(", ")
            ),
        ));
    }
    let mut pos: Vec<Option<usize>> = vec![];
    for (name, required) in COLUMNS {
        let file_name = spec.columns.get(name).map(String::as_str).unwrap_or(name);
        let p = header.iter().position(|h| h == file_name);
        if p.is_none() && required {
            return Err(bad(
                1,
                file_name,
                format!("missing (the header has: {})", header.join(", ")),
            ));
        }
        pos.push(p);
    }
    let mut cols: Vec<Vec<f64>> = vec![vec![]; COLUMNS.len()];
    for rec in r.records() {
        let rec = rec.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            bad(line, "", e.to_string())
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        for (j, p) in pos.iter().enumerate() {
            let Some(i) = *p else { continue };
            let name = &header[i];
            let field = rec.get(i).unwrap_or("");
            let v: f64 = field
                .parse()
                .map_err(|_| bad(line, name, format!("`{field}` is not a number")))?;
            if !v.is_finite() {
                return Err(bad(line, name, format!("{field} is not a finite number")));
            }
            if let Some((_, max)) = BOUNDS.iter().find(|(c, _)| *c == COLUMNS[j].0) {
                if v.abs() > *max {
                    return Err(bad(
                        line,
                        name,
                        format!(
                            "{field} is beyond any rig's (|{}| at most {max:e} in SI units): a unit mistake or a corrupt file?",
                            COLUMNS[j].0
                        ),
                    ));
                }
            }
            cols[j].push(v);
        }
    }
    if spec.mode == crate::experiment::fit::TraceMode::OpenLoop && pos[3].is_none() {
        let name = spec.columns.get("u_v").map_or("u_v", String::as_str);
        return Err(bad(
            1,
            name,
            "missing: an open-loop trace (`mode = \"open-loop\"`) is replayed by driving the plant with its recorded command, volts".into(),
        ));
    }
    if cols[0].len() < 2 {
        return Err(bad(
            2,
            &header[pos[0].unwrap_or(0)],
            format!("{} rows: needs at least 2 samples", cols[0].len()),
        ));
    }
    check_times(&cols[0], ts, tol, |row, m| {
        bad(row as u64 + 2, &header[pos[0].unwrap_or(0)], m)
    })?;
    let t0 = cols[0][0];
    let t_s = cols[0].iter().map(|t| t - t0).collect();
    let mut it = cols.into_iter().skip(1);
    let mut next = || it.next().unwrap_or_default();
    let (x_ref_m, x_meas_m) = (next(), next());
    let opt = |v: Vec<f64>, j: usize| pos[j].map(|_| v);
    let (u, f, q, dp) = (next(), next(), next(), next());
    Ok(Trace {
        path: path.clone(),
        spec: spec.clone(),
        t_s,
        x_ref_m,
        x_meas_m,
        u_v: opt(u, 3),
        f_dis_n: opt(f, 4),
        q_dis_m3_s: opt(q, 5),
        dp_pa: opt(dp, 6),
    })
}

/// Reads an open-loop command to play (`t_s` and `u_v`, as `ehatune plan` writes for an
/// open-loop recording, or any trace with those columns) for sample time `ts`: the volts,
/// one per sample.
pub fn read_command(path: &Path, ts: f64, tol: f64) -> Result<Vec<f64>, InputError> {
    let bad = |line: u64, column: &str, message: String| InputError::Trace {
        path: path.to_path_buf(),
        line,
        column: column.to_owned(),
        message,
    };
    let text = crate::files::read_text(path, crate::files::MAX_CSV_BYTES).map_err(|error| {
        InputError::Read {
            what: "command",
            path: path.to_path_buf(),
            error,
        }
    })?;
    let mut r = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header = r
        .headers()
        .map_err(|e| bad(1, "", format!("no header: {e}")))?
        .clone();
    let at = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            let has: Vec<&str> = header.iter().collect();
            bad(
                1,
                name,
                format!("missing (the header has: {})", has.join(", ")),
            )
        })
    };
    let (it, iu) = (at("t_s")?, at("u_v")?);
    let (mut t, mut u) = (vec![], vec![]);
    for rec in r.records() {
        let rec = rec.map_err(|e| bad(e.position().map_or(0, |p| p.line()), "", e.to_string()))?;
        let line = rec.position().map_or(0, |p| p.line());
        for (i, out) in [(it, &mut t), (iu, &mut u)] {
            let field = rec.get(i).unwrap_or("");
            let v: f64 = field
                .parse()
                .map_err(|_| bad(line, &header[i], format!("`{field}` is not a number")))?;
            if !v.is_finite() || (i == iu && v.abs() > 1e5) {
                return Err(bad(
                    line,
                    &header[i],
                    format!("{field} is not a command in volts"),
                ));
            }
            out.push(v);
        }
    }
    if t.len() < 2 {
        return Err(bad(
            2,
            "t_s",
            format!("{} rows: needs at least 2 samples", t.len()),
        ));
    }
    check_times(&t, ts, tol, |row, m| bad(row as u64 + 2, "t_s", m))?;
    Ok(u)
}

/// Times must increase by `ts` (± `tol`·ts) from row to row; `err(row, message)` names the
/// offending data row (0-based).
fn check_times(
    t: &[f64],
    ts: f64,
    tol: f64,
    err: impl Fn(usize, String) -> InputError,
) -> Result<(), InputError> {
    for (i, w) in t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if dt <= 0.0 {
            let what = if dt == 0.0 { "duplicate" } else { "earlier" };
            return Err(err(
                i + 1,
                format!("time {} is {what} than the row before ({})", w[1], w[0]),
            ));
        }
        if (dt - ts).abs() > tol * ts {
            return Err(err(
                i + 1,
                format!(
                    "samples {dt:.6e} s apart: traces must be sampled at the controller's sample time {ts} s (± {:.1e} s)",
                    tol * ts
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(csv: &str) -> TraceSpec {
        TraceSpec {
            csv: csv.into(),
            set: Default::default(),
            columns: Default::default(),
            mode: Default::default(),
        }
    }

    /// A folder of one test's trace, removed on drop. One per file name: the tests run in
    /// parallel in one process, and a folder they shared was removed under another's feet.
    struct Folder(PathBuf);

    impl Drop for Folder {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn write(name: &str, text: &str) -> Folder {
        let d = std::env::temp_dir().join(format!(
            "ehatune-trace-{}-{}",
            std::process::id(),
            name.replace('.', "-")
        ));
        std::fs::create_dir_all(&d).expect("dir");
        std::fs::write(d.join(name), text).expect("write");
        Folder(d)
    }

    fn err(name: &str, text: &str) -> String {
        let d = write(name, text);
        read(&d.0, &spec(name), 1e-3, 1e-3)
            .expect_err("bad")
            .to_string()
    }

    #[test]
    fn a_good_trace_reads_shifted_with_optional_columns() {
        let d = write("good.csv", "t_s,x_ref_m,x_meas_m,u_v,note\n1.000,0,0,0.5,a\n1.001,1e-3,0,1.0,b\n1.002,1e-3,1e-6,1.5,c\n");
        let t = read(&d.0, &spec("good.csv"), 1e-3, 1e-3).expect("reads");
        assert_eq!(t.len(), 3);
        assert!((t.t_s[2] - 2e-3).abs() < 1e-12);
        assert_eq!(t.u_v.as_deref(), Some(&[0.5, 1.0, 1.5][..]));
        assert!(t.f_dis_n.is_none());
    }

    #[test]
    fn bad_traces_name_the_line_and_the_column() {
        let e = err("nan.csv", "t_s,x_ref_m,x_meas_m\n0,0,0\n0.001,NaN,0\n");
        assert!(
            e.contains("line 3") && e.contains("`x_ref_m`") && e.contains("finite"),
            "{e}"
        );
        let e = err("dup.csv", "t_s,x_ref_m,x_meas_m\n0,0,0\n0,0,0\n");
        assert!(e.contains("line 3") && e.contains("duplicate"), "{e}");
        let e = err(
            "unsorted.csv",
            "t_s,x_ref_m,x_meas_m\n0,0,0\n0.001,0,0\n0.0,0,0\n",
        );
        assert!(e.contains("line 4") && e.contains("earlier"), "{e}");
        let e = err("rate.csv", "t_s,x_ref_m,x_meas_m\n0,0,0\n0.002,0,0\n");
        assert!(e.contains("line 3") && e.contains("sample time"), "{e}");
        let e = err("missing.csv", "t_s,x_ref_m\n0,0\n0.001,0\n");
        assert!(
            e.contains("line 1") && e.contains("`x_meas_m`") && e.contains("missing"),
            "{e}"
        );
        let e = err("empty.csv", "");
        assert!(e.contains("empty") || e.contains("missing"), "{e}");
        let e = err("text.csv", "t_s,x_ref_m,x_meas_m\n0,0,zero\n0.001,0,0\n");
        assert!(
            e.contains("line 2") && e.contains("`zero` is not a number"),
            "{e}"
        );
    }

    #[test]
    fn columns_can_be_renamed() {
        let d = write("renamed.csv", "time,target,pos\n0,0,0\n0.001,0,1e-6\n");
        let mut s = spec("renamed.csv");
        for (a, b) in [("t_s", "time"), ("x_ref_m", "target"), ("x_meas_m", "pos")] {
            s.columns.insert(a.into(), b.into());
        }
        let t = read(&d.0, &s, 1e-3, 1e-3).expect("reads");
        assert_eq!(t.x_meas_m, vec![0.0, 1e-6]);
        // a key that is no standard column is a mistake, not ignored
        s.columns.insert("x_mes_m".into(), "pos".into());
        let e = read(&d.0, &s, 1e-3, 1e-3).expect_err("unknown").to_string();
        assert!(
            e.contains("x_mes_m") && e.contains("not a standard column"),
            "{e}"
        );
    }

    #[test]
    fn values_past_any_rig_are_refused() {
        for (csv, column) in [
            ("t_s,x_ref_m,x_meas_m\n0,0,0\n0.001,0,1e200\n", "x_meas_m"),
            (
                "t_s,x_ref_m,x_meas_m,dp_pa\n0,0,0,0\n0.001,0,0,1e300\n",
                "dp_pa",
            ),
            ("t_s,x_ref_m,x_meas_m,u_v\n0,0,0,-2e5\n0.001,0,0,0\n", "u_v"),
        ] {
            let e = err("huge.csv", csv);
            assert!(e.contains(column) && e.contains("beyond any rig"), "{e}");
        }
    }
}
