//! Records the compiler version and the git commit the binary was built from.

use std::process::Command;

fn out(cmd: &str, args: &[&str]) -> Option<String> {
    let o = Command::new(cmd).args(args).output().ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_owned())
}

fn main() {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let v = out(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=EHATUNE_RUSTC_VERSION={v}");
    let commit = out("git", &["rev-parse", "HEAD"]).unwrap_or_default();
    let dirty = out("git", &["status", "--porcelain", "--untracked-files=no"])
        .is_some_and(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=EHATUNE_GIT_COMMIT={commit}{}",
        if dirty && !commit.is_empty() {
            "-dirty"
        } else {
            ""
        }
    );
    println!("cargo:rerun-if-changed=../.git/HEAD");
    println!("cargo:rerun-if-changed=../.git/index");
}
