//! `include = ["../rig/fitted.toml", ...]`: experiment fragments merged under a file.
//!
//! Paths are relative to the including file (and so is an included file's `plant.fmu`); later
//! includes override earlier ones, the file's
//! own keys override its includes (tables merge key by key, anything else is replaced), and
//! `--set` overrides all. An include that comes back to a file on its chain is an error that
//! names the chain.

use std::path::{Path, PathBuf};

use super::{parse_toml, InputError};

/// The most files on one include chain (a file, what it includes, what that includes, ...).
pub const MAX_INCLUDE_DEPTH: usize = 32;
/// The most `include` entries one experiment resolves (each file is read once however often
/// it is included).
pub const MAX_INCLUDES: usize = 1000;

/// The state of resolving one experiment's includes: the chain being followed (for cycles),
/// each file's resolved table by canonical path (read once), and the entries seen.
#[derive(Debug, Default)]
pub struct Includes {
    chain: Vec<PathBuf>,
    resolved: std::collections::BTreeMap<PathBuf, toml::Table>,
    entries: usize,
}

impl Includes {
    /// The state for the experiment file `path`.
    pub fn new(path: &Path) -> Self {
        Self {
            chain: vec![path.canonicalize().unwrap_or_else(|_| path.to_owned())],
            ..Self::default()
        }
    }

    /// Every file included, by canonical path.
    pub fn files(&self) -> impl Iterator<Item = &PathBuf> {
        self.resolved.keys()
    }
}

/// `table` with its `include` files merged under it.
pub fn resolve(
    mut table: toml::Table,
    path: &Path,
    inc: &mut Includes,
) -> Result<toml::Table, InputError> {
    let Some(list) = table.remove("include") else {
        return Ok(table);
    };
    let bad = |message: String| InputError::Key {
        path: path.to_owned(),
        key: "include".into(),
        message,
    };
    let files: Vec<String> = match list {
        toml::Value::Array(a) => a
            .into_iter()
            .map(|v| match v {
                toml::Value::String(s) => Ok(s),
                other => Err(bad(format!("{other} is not a file path (a string)"))),
            })
            .collect::<Result<_, _>>()?,
        other => return Err(bad(format!("{other}: must be an array of file paths"))),
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut merged = toml::Table::new();
    for f in files {
        inc.entries += 1;
        if inc.entries > MAX_INCLUDES {
            return Err(bad(format!(
                "more than {MAX_INCLUDES} includes in all: an experiment is a few fragments, not a tree of them"
            )));
        }
        let p = dir.join(&f);
        let canon = p.canonicalize().unwrap_or_else(|_| p.clone());
        if inc.chain.contains(&canon) {
            let names: Vec<String> = (inc.chain.iter())
                .chain(std::iter::once(&canon))
                .map(|c| c.display().to_string())
                .collect();
            return Err(bad(format!("circular include: {}", names.join(" → "))));
        }
        if inc.chain.len() >= MAX_INCLUDE_DEPTH {
            return Err(bad(format!(
                "{f}: includes nested deeper than {MAX_INCLUDE_DEPTH} files"
            )));
        }
        let t = match inc.resolved.get(&canon) {
            Some(t) => t.clone(),
            None => {
                let text =
                    crate::files::read_text(&p, crate::files::MAX_TOML_BYTES).map_err(|error| {
                        InputError::Read {
                            what: "included experiment file",
                            path: p.clone(),
                            error,
                        }
                    })?;
                let mut t = parse_toml(&text, &p)?;
                rebase_fmu(&mut t, &p);
                inc.chain.push(canon.clone());
                let t = resolve(t, &p, inc)?;
                inc.chain.pop();
                inc.resolved.insert(canon, t.clone());
                t
            }
        };
        merge(&mut merged, t);
    }
    merge(&mut merged, table);
    Ok(merged)
}

/// An included file's `plant.fmu` (a file beside it, as a user writes it) as an absolute
/// path: the experiment that includes it may be in another folder.
fn rebase_fmu(t: &mut toml::Table, path: &Path) {
    let Some(toml::Value::Table(plant)) = t.get_mut("plant") else {
        return;
    };
    if let Some(toml::Value::String(f)) = plant.get_mut("fmu") {
        if Path::new(f.as_str()).is_relative() {
            let dir = path.parent().unwrap_or(Path::new("."));
            *f = super::inputs::absolute(&dir.join(&*f))
                .display()
                .to_string();
        }
    }
}

/// Merges `over` into `base`: tables key by key, anything else replaced.
fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::Experiment;

    fn dir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ehatune-inc-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("rig")).expect("dir");
        d
    }

    #[test]
    fn includes_merge_in_order_and_the_file_and_sets_win() {
        let d = dir("order");
        std::fs::write(d.join("rig/a.toml"), "[plant]\nmass = 30.0\narea = 6e-4\n").expect("w");
        std::fs::write(d.join("rig/b.toml"), "[plant]\nmass = 40.0\n").expect("w");
        std::fs::write(
            d.join("x.toml"),
            "include = [\"rig/a.toml\", \"rig/b.toml\"]\n[plant]\nvolume = 7e-5\n",
        )
        .expect("w");
        let e = Experiment::load(&d.join("x.toml"), &[]).expect("loads");
        let p = &e.config.plant;
        assert_eq!((p.mass, p.area, p.volume), (40.0, 6e-4, 7e-5));
        let e = Experiment::load(&d.join("x.toml"), &["plant.mass=50".into()]).expect("loads");
        assert_eq!(e.config.plant.mass, 50.0);
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_circular_include_names_the_chain() {
        let d = dir("circle");
        std::fs::write(d.join("a.toml"), "include = [\"b.toml\"]\n").expect("w");
        std::fs::write(d.join("b.toml"), "include = [\"a.toml\"]\n").expect("w");
        let e = Experiment::load(&d.join("a.toml"), &[])
            .expect_err("circular")
            .to_string();
        assert!(
            e.contains("circular include") && e.contains("b.toml"),
            "{e}"
        );
        let e = Experiment::load(&d.join("missing.toml"), &[]).expect_err("missing");
        assert!(e.to_string().contains("missing.toml"), "{e}");
        std::fs::write(d.join("c.toml"), "include = [\"nope.toml\"]\n").expect("w");
        let e = Experiment::load(&d.join("c.toml"), &[]).expect_err("missing include");
        assert!(e.to_string().contains("nope.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
