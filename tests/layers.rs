//! The tuner crate's architecture, checked: its top-level modules form layers that import
//! only downward, only the CLI knows clap or prints, only `runfolder` reads the run folder's
//! JSON, and no source file grows past a few screens.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The tuner's top-level modules from the bottom up; a module may use those of lower layers
/// only.
const LAYERS: &[&[&str]] = &[
    &["files", "words", "distribute", "seeds", "stats"],
    &["context"],
    &["error", "plots"],
    &["experiment"],
    &["analysis", "scenarios"],
    &["eval"],
    &["simulate"],
    &["reference", "fit"],
    &["search"],
    &["runfolder"],
    &["run"],
    &["paper", "export", "bench", "verify"],
    &["report"],
    &["ops"],
];

fn src() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tuner/src")
}

/// Every `.rs` file under `dir`, with its text minus comments and test modules.
fn sources(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .expect("tuner/src is readable")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            let text = std::fs::read_to_string(&p).expect("source is UTF-8");
            let code = text.split("#[cfg(test)]").next().unwrap_or("");
            let code: String = code
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .map(|l| format!("{l}\n"))
                .collect();
            out.push((p, code));
        }
    }
}

/// The top-level module a file belongs to (`None` for lib.rs and main.rs).
fn module_of(path: &Path) -> Option<String> {
    let rel = path.strip_prefix(src()).ok()?;
    let first = rel.components().next()?.as_os_str().to_string_lossy();
    let m = first.trim_end_matches(".rs").to_owned();
    (m != "lib" && m != "main").then_some(m)
}

fn layer(module: &str) -> usize {
    LAYERS
        .iter()
        .position(|l| l.contains(&module))
        .unwrap_or_else(|| panic!("module `{module}` is in no layer: add it to LAYERS"))
}

fn all_sources() -> Vec<(PathBuf, String)> {
    let mut files = vec![];
    sources(&src(), &mut files);
    assert!(files.len() > 20, "found only {} files", files.len());
    files
}

#[test]
fn modules_import_only_lower_layers() {
    let mut uses: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let sources = all_sources();
    // an exported macro (`crate::name!`) belongs to the module that defines it
    let macro_home = |name: &str| -> Option<String> {
        let def = format!("macro_rules! {name}");
        sources
            .iter()
            .find(|(_, code)| code.contains(&def))
            .and_then(|(p, _)| module_of(p))
    };
    for (path, code) in &sources {
        let Some(m) = module_of(path) else { continue };
        for (i, _) in code.match_indices("crate::") {
            let mut name: String = code[i + 7..]
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                .collect();
            if code[i + 7 + name.len()..].starts_with('!') {
                name = macro_home(&name)
                    .unwrap_or_else(|| panic!("macro `{name}` is defined nowhere"));
            }
            if !name.is_empty() && name != m {
                uses.entry(m.clone()).or_default().push(name);
            }
        }
    }
    let mut wrong = vec![];
    for (m, deps) in &uses {
        for d in deps {
            if layer(d) >= layer(m) {
                wrong.push(format!("{m} uses {d}"));
            }
        }
    }
    wrong.sort();
    wrong.dedup();
    assert!(
        wrong.is_empty(),
        "imports that go up or sideways: {wrong:?}"
    );
    assert!(
        uses.contains_key("report") && uses.contains_key("run"),
        "{uses:?}"
    );
}

#[test]
fn the_library_knows_no_terminal() {
    for (path, code) in all_sources() {
        for banned in [
            "clap::",
            "println!",
            "eprintln!",
            "print!(",
            "indicatif",
            "stdout()",
        ] {
            assert!(
                !code.contains(banned),
                "{} uses `{banned}`: only the command line (cli/) talks to the terminal",
                path.display()
            );
        }
    }
}

#[test]
fn only_the_owners_of_a_format_parse_it() {
    for (path, code) in all_sources() {
        // runfolder owns the run folder's files, export the firmware files it writes
        if matches!(module_of(&path).as_deref(), Some("runfolder" | "export")) {
            continue;
        }
        for file in [
            "manifest.json",
            "best.json",
            "export_check.json",
            "history.csv",
        ] {
            assert!(
                !code.contains(&format!("\"{file}\"")),
                "{} names {file}: ask runfolder",
                path.display()
            );
        }
        assert!(
            !code.contains("serde_json::from_"),
            "{} parses JSON: only runfolder reads the run folder",
            path.display()
        );
    }
}

#[test]
fn no_file_is_over_six_hundred_lines() {
    for (path, _) in all_sources() {
        let n = std::fs::read_to_string(&path)
            .map(|t| t.lines().count())
            .unwrap_or(0);
        assert!(n <= 620, "{} has {n} lines: split it", path.display());
    }
}

/// CONTRIBUTING.md tells a newcomer which files to touch; every file it names exists.
#[test]
fn the_files_contributing_names_exist() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("CONTRIBUTING.md")).expect("CONTRIBUTING.md");
    let mut named = 0;
    for (i, part) in text.split('`').enumerate() {
        let looks_like_path = part.contains('/')
            && !part.contains(' ')
            && (part.ends_with(".rs") || part.ends_with(".md") || part.ends_with(".sh"));
        if i % 2 == 1 && looks_like_path && !part.contains("NAME") {
            named += 1;
            assert!(
                root.join(part).exists(),
                "CONTRIBUTING.md names {part}, which is gone"
            );
        }
    }
    assert!(named >= 12, "only {named} files named");
}

/// The library knows no command line: none of the command line's crates is a dependency of
/// `ehatune-tuner` (they belong to the `ehatune-cli` package).
#[test]
fn the_library_depends_on_no_command_line_crate() {
    let manifest = std::fs::read_to_string(src().join("../Cargo.toml")).expect("tuner/Cargo.toml");
    let deps = manifest
        .split("[dependencies]")
        .nth(1)
        .and_then(|s| s.split("\n[").next())
        .expect("a [dependencies] table");
    for banned in ["clap", "clap_complete", "indicatif", "ctrlc", "mpi"] {
        assert!(
            !deps
                .lines()
                .any(|l| l.trim_start().starts_with(&format!("{banned} "))
                    || l.trim_start().starts_with(&format!("{banned}."))
                    || l.trim_start().starts_with(&format!("{banned}="))),
            "ehatune-tuner depends on `{banned}`: that belongs to the command line (cli/)"
        );
    }
    assert!(deps.contains("rayon"), "the parser found the table: {deps}");
}

/// No process-wide state: no `static` flag, lock or cell in the library. An operation is
/// handed its cancellation, distribution and progress (`context::Context`).
#[test]
fn the_library_keeps_no_process_wide_state() {
    for (path, code) in all_sources() {
        for line in code.lines() {
            let l = line.trim_start();
            let is_static = l.starts_with("static ") || l.starts_with("pub static ");
            let stateful = [
                "Atomic", "Mutex", "RwLock", "OnceLock", "OnceCell", "Cell<", "LazyLock",
            ]
            .iter()
            .any(|t| l.contains(t));
            assert!(
                !(is_static && stateful),
                "{}: `{}` is process-wide state; pass it in the context",
                path.display(),
                l
            );
        }
    }
}

/// The library's messages name no flag of any face (`--out`, `--set`, ...): what the user can
/// do travels as an `error::Remedy`, which each face says in its own terms.
#[test]
fn no_library_message_names_a_flag() {
    let mut found = vec![];
    for (path, code) in all_sources() {
        // string literals only: a flag in a message reads `--word`
        for (i, part) in code.split('"').enumerate() {
            if i % 2 == 0 {
                continue;
            }
            let bytes = part.as_bytes();
            let flag = (0..bytes.len().saturating_sub(2)).any(|k| {
                bytes[k] == b'-'
                    && bytes[k + 1] == b'-'
                    && bytes[k + 2].is_ascii_lowercase()
                    && (k == 0 || !bytes[k - 1].is_ascii_alphanumeric())
            });
            if flag {
                found.push(format!("{}: \"{part}\"", path.display()));
            }
        }
    }
    assert!(
        found.is_empty(),
        "library messages that name a flag: {found:#?}"
    );
}
