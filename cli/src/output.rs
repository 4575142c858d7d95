//! Output helpers of the commands: [`say!`] and number formatting.

/// `println!` that ignores a closed stdout (`ehatune tune | head` must not lose the run's
/// report and export to a broken-pipe panic) and remembers any other failure (a full disk)
/// for [`check_stdout`], so the command still finishes its files and then exits 1.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout().lock(), $($t)*) {
            $crate::output::stdout_failed(e);
        }
    }};
}

/// The first failure to write stdout other than a closed pipe.
static STDOUT_FAILURE: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Records a failed write to stdout (a closed pipe is the reader's choice, not a failure).
pub fn stdout_failed(e: std::io::Error) {
    if e.kind() != std::io::ErrorKind::BrokenPipe {
        let _ = STDOUT_FAILURE.set(e.to_string());
    }
}

/// Flushes stdout; an error if anything printed was lost (`--json > /dev/full`).
pub fn check_stdout() -> anyhow::Result<()> {
    use std::io::Write as _;
    if let Err(e) = std::io::stdout().lock().flush() {
        stdout_failed(e);
    }
    match STDOUT_FAILURE.get() {
        Some(e) => anyhow::bail!("cannot write to stdout: {e}; the output printed was lost"),
        None => Ok(()),
    }
}

/// `v × scale` with `digits` decimals and its unit, or "—" when undefined.
pub fn opt(v: Option<f64>, scale: f64, unit: &str, digits: usize) -> String {
    match v {
        Some(x) => format!("{:.*} {unit}", digits, x * scale),
        None => "—".to_owned(),
    }
}
