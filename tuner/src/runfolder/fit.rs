//! What a fit adds to its run folder: `fitted.toml` (the fitted keys as an experiment fragment
//! to `include`) and `fit.json` (the intervals, and the loss of every trace and held-out trace).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::experiment::apply_value;
use crate::fit::loss::TraceLoss;
use crate::fit::sensitivity::FittedParameter;

/// One trace's result at the fitted values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceResult {
    /// The trace's file, as the experiment names it.
    pub csv: String,
    /// Its loss and features (`None`: the fitted values are invalid with its overrides).
    pub loss: Option<TraceLoss>,
}

/// `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// The loss at the fitted values (sum over the traces).
    pub loss: f64,
    /// Every fitted parameter with its interval and identifiability.
    pub parameters: Vec<FittedParameter>,
    /// The fit's traces.
    pub traces: Vec<TraceResult>,
    /// The held-out traces (the fit's prediction check).
    pub holdout: Vec<TraceResult>,
    /// What says the model class cannot reproduce the recordings ([`mismatch`]): each a
    /// sentence for the console, fitted.toml and the report. Empty: no alarm.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mismatch: Vec<String>,
    /// The parametric bootstrap the intervals come from (`[fit.intervals]`), with the
    /// refits and the correlation matrix; absent when it is off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bootstrap: Option<crate::fit::bootstrap::Bootstrap>,
}

/// A trace's residual above this many counts rms, with successive residuals correlated
/// above [`MISMATCH_CORRELATION`], is a miss the model makes systematically, not encoder
/// noise (matched rigs fit to about 0.6 counts with a correlation under 0.5; LuGre friction
/// or a 4-sample delay the model lacks, to 3-60 counts at 0.94-1.00).
pub const MISMATCH_RMS_COUNTS: f64 = 3.0;
/// See [`MISMATCH_RMS_COUNTS`].
pub const MISMATCH_CORRELATION: f64 = 0.8;
/// Held-out traces missed by more than this many times the fitted traces' rms (plus
/// [`MISMATCH_RMS_COUNTS`]) are predicted far worse than the model fits.
pub const MISMATCH_HOLDOUT_RATIO: f64 = 3.0;

/// The model-mismatch alarm: sentences for each sign that the fitted model cannot produce
/// what was recorded (residuals with structure, held-out traces far worse than the fit's
/// own), or none.
pub fn mismatch(traces: &[TraceResult], holdout: &[TraceResult]) -> Vec<String> {
    let mut out = vec![];
    for t in traces.iter().chain(holdout) {
        let Some(l) = &t.loss else { continue };
        if l.rms_counts > MISMATCH_RMS_COUNTS && l.residual_lag_correlation > MISMATCH_CORRELATION {
            out.push(format!(
                "{}: the best fit still misses by {:.1} counts rms, and its residual is smooth (successive residuals correlate {:.2}), not encoder noise: the recording has structure the model class cannot produce (a friction law, a lag or a leak the fit holds fixed, a stretch of rail with other friction (`friction.segment.*`), a relief valve (`plant.relief_pressure`), or what ehatune does not model?)",
                t.csv,
                l.rms_counts,
                l.residual_lag_correlation
            ));
        }
    }
    let mean = |v: &[TraceResult]| {
        let r: Vec<f64> = v
            .iter()
            .filter_map(|t| t.loss.as_ref())
            .map(|l| l.rms_counts)
            .collect();
        (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64)
    };
    if let (Some(f), Some(h)) = (mean(traces), mean(holdout)) {
        if h > MISMATCH_HOLDOUT_RATIO * f + MISMATCH_RMS_COUNTS {
            out.push(format!(
                "the held-out traces are missed by {h:.1} counts rms, the fitted ones by {f:.1}: the model predicts recordings it was not fitted on far worse than it fits them (over-fitted to a plant it does not describe)"
            ));
        }
    }
    out
}

/// A recorded reading that moves a count and comes back at the next sample in more than
/// this fraction of its samples flickers: encoder noise. (Our noiseless rigs' recordings do
/// so in none of their samples; with 0.3-0.4 µm of noise on a 1 µm encoder, in 5-21 %.)
pub const FLICKER_FRACTION: f64 = 0.01;

/// The fraction of the samples of a reading that differ from the sample before and equal
/// the one before that: a count's flicker.
pub fn flicker_fraction(x: &[f64]) -> f64 {
    if x.len() < 3 {
        return 0.0;
    }
    let n = x
        .windows(3)
        .filter(|w| w[1] != w[0] && w[2] == w[0])
        .count();
    n as f64 / (x.len() - 2) as f64
}

/// The alarm for recordings whose reading flickers (`readings`: each trace's file and encoder
/// reading) when the model's encoder has no noise (`noise_m` = 0): its reading cannot, and
/// the fit takes the rig's noise for friction (0.4 µm of it, left out, fitted a static level
/// 47 % too high with an interval of ±1 %).
pub fn noise_alarm<'a>(
    readings: impl IntoIterator<Item = (&'a str, &'a [f64])>,
    noise_m: f64,
) -> Option<String> {
    if noise_m > 0.0 {
        return None;
    }
    let (mut worst, mut flickering, mut n) = (None::<(&str, f64)>, 0, 0);
    for (csv, x) in readings {
        let f = flicker_fraction(x);
        n += 1;
        if f > FLICKER_FRACTION {
            flickering += 1;
            if worst.is_none_or(|(_, w)| f > w) {
                worst = Some((csv, f));
            }
        }
    }
    let (csv, f) = worst?;
    Some(format!(
        "{csv}: the encoder reading flickers (a count away and back at the next sample in {:.1} % of its samples; {flickering} of the {n} recordings flicker), but `encoder.noise` is 0, so the model's reading cannot: the fit takes the rig's noise for friction. Measure the reading at standstill (its standard deviation about the mean, m), set `encoder.noise` to it in rig.toml and fit again",
        100.0 * f
    ))
}

/// Writes `fitted.toml`: the fitted keys as an experiment fragment, with a comment saying
/// where they come from.
///
/// `friction_model` is the friction law the values were fitted as: written too, so that an
/// experiment including the file runs that law whatever its other files say.
pub fn write_fitted(
    path: &Path,
    summary: &FitSummary,
    source: &str,
    friction_model: toml::Value,
) -> anyhow::Result<()> {
    let mut table = toml::Table::new();
    apply_value(&mut table, "friction.model", friction_model)
        .map_err(|(k, m)| anyhow::anyhow!("fitted key {k}: {m}"))?;
    let mut intervals = toml::Table::new();
    for p in &summary.parameters {
        // a whole-number key (a lag) is written as one
        let value = |v: f64| match p.integer {
            true => toml::Value::Integer(v.round() as i64),
            false => toml::Value::Float(v),
        };
        apply_value(&mut table, &p.name, value(p.value))
            .map_err(|(k, m)| anyhow::anyhow!("fitted key {k}: {m}"))?;
        let mut i = toml::Table::new();
        i.insert("low".into(), value(p.interval_low));
        i.insert("high".into(), value(p.interval_high));
        intervals.insert(p.name.clone(), toml::Value::Table(i));
    }
    // the intervals, for ranges that widen them (`{ dist = "uniform", widen = 3.0 }`)
    table.insert("fitted".into(), toml::Value::Table(intervals));
    // and the alarms, for the tune's set-up check
    if !summary.mismatch.is_empty() {
        let alarms = summary.mismatch.iter().cloned().map(toml::Value::String);
        table.insert(
            "fitted_mismatch".into(),
            toml::Value::Array(alarms.collect()),
        );
    }
    let mut text = format!(
        "# Fitted by `ehatune fit {source}` (loss {:.4}).\n# Use it from an experiment file: include = [\"<path to this file>\"]\n",
        summary.loss
    );
    for p in &summary.parameters {
        text.push_str(&format!("# {} = {}\n", p.name, p.describe()));
    }
    for m in &summary.mismatch {
        text.push_str(&format!("# MODEL MISMATCH: {m}\n"));
    }
    text.push('\n');
    text.push_str(&toml::to_string(&table)?);
    crate::files::write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_count_away_and_back_at_the_next_sample_is_a_flicker() {
        // 0 1 0 | 0 0 | 1 2 (a move, not back) | 2 1 2
        let x = [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 2.0, 2.0, 1.0, 2.0];
        // windows: (0,1,0) yes, (1,0,0), (0,0,0), (0,0,1), (0,1,2), (1,2,2), (2,2,1), (2,1,2) yes
        assert_eq!(flicker_fraction(&x), 2.0 / 8.0);
        assert_eq!(flicker_fraction(&[0.0, 1.0]), 0.0);
    }

    #[test]
    fn the_noise_alarm_names_the_worst_trace_and_only_without_noise() {
        let quiet = [0.0; 100];
        let mut noisy = [0.0; 100];
        for k in (1..100).step_by(10) {
            noisy[k] = 1e-6;
        }
        let readings = [("a.csv", &quiet[..]), ("b.csv", &noisy[..])];
        let said = noise_alarm(readings, 0.0).expect("an alarm");
        assert!(said.starts_with("b.csv:"), "{said}");
        assert!(said.contains("1 of the 2 recordings"), "{said}");
        assert!(noise_alarm(readings, 3e-7).is_none());
        assert!(noise_alarm([("a.csv", &quiet[..])], 0.0).is_none());
    }
}
