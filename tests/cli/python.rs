//! The Python package (`python/`, PyO3 + maturin): built and installed into the Python of
//! `EHATUNE_PYTHON` (a virtual environment with pip, maturin, pytest and numpy; `.ci/run`
//! makes one), then its pytest suite run against this build of the command line, which it
//! must agree with bit for bit. Without `EHATUNE_PYTHON` the test says so and passes, unless
//! `EHATUNE_REQUIRE_PYTHON=1` (set by `.ci/run` when it made the environment).

use std::path::Path;
use std::process::Command;

use super::root;

/// The Python to install into, or why the test cannot run.
fn python() -> Option<String> {
    let why = match std::env::var("EHATUNE_PYTHON") {
        Err(_) => {
            "EHATUNE_PYTHON is not set (a Python with pip, maturin, pytest and numpy)".to_owned()
        }
        Ok(p) if !Path::new(&p).is_file() => format!("EHATUNE_PYTHON={p} is not a file"),
        Ok(p) => match Command::new(&p)
            .args(["-c", "import maturin, pytest, numpy"])
            .output()
        {
            Ok(o) if o.status.success() => return Some(p),
            _ => format!("{p} lacks maturin, pytest or numpy (pip install maturin pytest numpy)"),
        },
    };
    assert!(
        std::env::var("EHATUNE_REQUIRE_PYTHON").as_deref() != Ok("1"),
        "EHATUNE_REQUIRE_PYTHON=1 but {why}"
    );
    eprintln!("skipping the Python package's tests: {why}");
    None
}

#[test]
fn the_python_package_builds_installs_and_passes_its_tests() {
    let Some(py) = python() else {
        return;
    };
    let repo = root();
    // the environment's scripts (maturin) first on the PATH, as an activated one has them
    let bin = Path::new(&py).parent().unwrap_or(Path::new("."));
    let path = std::env::join_paths(
        std::iter::once(bin.to_path_buf()).chain(
            std::env::var_os("PATH")
                .iter()
                .flat_map(std::env::split_paths),
        ),
    )
    .expect("PATH");
    // the package as this clone's sources build it (an incremental build when unchanged)
    let install = Command::new(&py)
        .current_dir(&repo)
        .env("PATH", &path)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "./python",
        ])
        .output()
        .expect("run pip");
    assert!(
        install.status.success(),
        "pip install ./python failed:\n{}",
        String::from_utf8_lossy(&install.stderr)
    );
    let tests = Command::new(&py)
        .current_dir(&repo)
        .args([
            "-m",
            "pytest",
            "python/tests",
            "-q",
            "-p",
            "no:cacheprovider",
        ])
        .env("PATH", &path)
        .env("EHATUNE_BIN", env!("CARGO_BIN_EXE_ehatune"))
        .output()
        .expect("run pytest");
    let stdout = String::from_utf8_lossy(&tests.stdout);
    assert!(
        tests.status.success(),
        "the Python package's tests failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&tests.stderr)
    );
    assert!(stdout.contains(" passed"), "{stdout}");
    eprintln!("{}", stdout.lines().last().unwrap_or_default());
}
