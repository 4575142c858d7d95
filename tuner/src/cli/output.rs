//! Output helpers of the commands: [`say!`] and number formatting.

/// `println!` that ignores a closed stdout (`ehatune tune | head` must not lose the run's
/// report and export to a broken-pipe panic).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($t)*);
    }};
}

/// `v × scale` with `digits` decimals and its unit, or "—" when undefined.
pub fn opt(v: Option<f64>, scale: f64, unit: &str, digits: usize) -> String {
    match v {
        Some(x) => format!("{:.*} {unit}", digits, x * scale),
        None => "—".to_owned(),
    }
}
