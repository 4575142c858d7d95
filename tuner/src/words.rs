//! How the report (and the CLI) say things: enum values as the files spell them, plurals,
//! lengths with a readable unit, and whether a plant is the paper's.

use ehatune_sim::friction::FrictionParams;
use ehatune_sim::params::PlantParams;
use ehatune_sim::prelude::{ControllerConfig, ControllerKind};
use serde::Serialize;

/// An enum value as an experiment file spells it (`dwell-slip`, `nelder-mead`,
/// `feasibility-first`): its serde name, or its debug name if it has none.
pub fn spelled<T: Serialize + std::fmt::Debug>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => format!("{v:?}").to_lowercase(),
    }
}

/// `n word` with the plural `words` unless n is 1.
pub fn count<T: std::fmt::Display + PartialEq + From<u8>>(n: T, word: &str) -> String {
    if n == T::from(1) {
        format!("1 {word}")
    } else {
        format!("{n} {word}s")
    }
}

/// `s` with its first letter in upper case.
pub fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().chain(c).collect())
        .unwrap_or_default()
}

/// A length in m as mm, µm or nm, whichever reads best, with at most 4 significant digits.
pub fn length(m: f64) -> String {
    let a = m.abs();
    let (v, unit) = if a >= 1e-3 {
        (m * 1e3, "mm")
    } else if a >= 1e-7 || a == 0.0 {
        (m * 1e6, "µm")
    } else {
        (m * 1e9, "nm")
    };
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    format!("{s} {unit}")
}

/// True when the plant and friction are the paper's EHA as ehatune calibrated it.
pub fn is_paper_rig(plant: &PlantParams, friction: &FrictionParams) -> bool {
    *plant == PlantParams::default() && *friction == FrictionParams::default()
}

/// A controller in a few words: `P 400 V/m`, `NL-P 585 + 3000 V/m within ±5 µm`.
pub fn controller(c: &ControllerConfig) -> String {
    let g = |x: f64| format!("{}", (x * 10.0).round() / 10.0);
    match c.kind {
        ControllerKind::P => format!("P {} V/m", g(c.kp)),
        ControllerKind::Pi => format!("PI {} V/m, {} V/(m·s)", g(c.kp), g(c.ki)),
        ControllerKind::NlI => format!(
            "NL-I {} V/m, {} V/(m·s) within ±{}",
            g(c.kp),
            g(c.ki),
            length(c.integral_threshold)
        ),
        ControllerKind::NlP => format!(
            "NL-P {} + {} V/m within ±{}",
            g(c.kp),
            g(c.switched_gain),
            length(c.switch_threshold)
        ),
        ControllerKind::Scheduled => format!(
            "scheduled {} + {} V/m within ±{}, {} V/(m·s) within ±{}",
            g(c.kp),
            g(c.switched_gain),
            length(c.switch_threshold),
            g(c.ki),
            length(c.integral_threshold)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ehatune_sim::friction::FrictionModel;

    #[test]
    fn enums_are_spelled_as_in_the_files() {
        assert_eq!(spelled(&FrictionModel::DwellSlip), "dwell-slip");
        assert_eq!(count(1, "thread"), "1 thread");
        assert_eq!(count(2, "start"), "2 starts");
    }

    #[test]
    fn lengths_pick_their_unit() {
        assert_eq!(length(0.01), "10 mm");
        assert_eq!(length(-0.005), "-5 mm");
        assert_eq!(length(1e-6), "1 µm");
        assert_eq!(length(5e-7), "0.5 µm");
        assert_eq!(length(2e-8), "20 nm");
        assert_eq!(length(1.5e-5), "15 µm");
    }
}
