//! How well each fitted parameter is pinned down: a loss **slice** through the optimum.
//!
//! For each parameter the loss is evaluated at the fitted point with that parameter alone
//! moved by ±0.5, 1, 2, 5, 10, 20, 35 and 50 % (within its bounds), the others held at their fitted
//! values. The interval is the range around the optimum over which the loss stays below
//! [`THRESHOLD_FACTOR`] × the best loss + [`THRESHOLD_FLOOR`]: the values the traces cannot
//! tell from the fit. Where even the first move (±0.5 %) leaves it, that side ends at the
//! move and the parameter says "narrower than ±0.5 %": the probe's resolution, not a zero
//! width. It is a conditional (slice) interval, not a profile: holding the others
//! fixed makes it narrower than a profile wherever two parameters trade off, which is why a
//! parameter whose loss hardly moves over ±50 % is flagged as weakly identified. A slice costs
//! 16 replays per parameter and trace, against a profile's re-optimisation at every point.

use serde::{Deserialize, Serialize};

use super::Fit;
use crate::experiment::search::Bound;
use crate::experiment::Experiment;

/// Relative moves of the slice, each side.
pub const STEPS: [f64; 8] = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5];
/// A loss within this factor of the best (plus the floor) is indistinguishable from it.
pub const THRESHOLD_FACTOR: f64 = 1.25;
/// See [`THRESHOLD_FACTOR`].
pub const THRESHOLD_FLOOR: f64 = 0.1;

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedParameter {
    /// Dotted key.
    pub name: String,
    /// Fitted value, SI.
    pub value: f64,
    /// Search bounds.
    pub low: f64,
    /// See `low`.
    pub high: f64,
    /// Lower end of the interval.
    pub interval_low: f64,
    /// Upper end of the interval.
    pub interval_high: f64,
    /// What limits the identification, if anything.
    pub warning: Option<String>,
    /// Where the smallest move probed (±0.5 %) already leaves the interval on a side, the
    /// interval is narrower than that: this many %, and that side of the interval is the
    /// move itself (an upper bound on its width, never a width of zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub narrower_than_pct: Option<f64>,
    /// With a bootstrap (`[fit.intervals]`): the standard error, SI; `interval_low` ..
    /// `interval_high` is then the interval at `confidence`, and the loss slice moves to
    /// `slice_low` .. `slice_high`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std_error: Option<f64>,
    /// See `std_error`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
    /// See `std_error`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slice_low: Option<f64>,
    /// See `std_error`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slice_high: Option<f64>,
    /// A whole-number key (a lag in samples): its slice steps by one, its interval is the
    /// whole numbers that replay the traces as well as the fit, and no bootstrap widens it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub integer: bool,
    /// The slice found the loss flat (within 25 %) over ±50 %, or over 50 % inwards from a
    /// bound the fit sits at: the traces do not show this value. A bootstrap interval then
    /// spans at least the slice, since refits that start near the fit and stop where the loss
    /// stops falling measure the optimiser's reach, not what the traces allow.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unidentified: bool,
}

impl FittedParameter {
    /// `value  (interval lo .. hi): warning`, as the console and fitted.toml show it.
    pub fn describe(&self) -> String {
        let (lo, hi) = (self.interval_low, self.interval_high);
        if self.integer {
            let which = match lo == hi {
                true => "the other whole numbers replay the traces worse".to_owned(),
                false => format!("{lo} .. {hi} replay the traces as well"),
            };
            let warning = self.warning.as_ref().map(|w| format!(": {w}"));
            return format!("{}  ({which}){}", self.value, warning.unwrap_or_default());
        }
        let interval = match (self.confidence, self.std_error, self.narrower_than_pct) {
            (Some(c), Some(se), _) if self.unidentified => format!(
                "{:.0} % interval {lo:.4e} .. {hi:.4e}, s.e. {se:.2e}: at least the loss slice",
                100.0 * c
            ),
            (Some(c), Some(se), narrower) => format!(
                "{:.0} % interval {lo:.4e} .. {hi:.4e}, s.e. {se:.2e}{}",
                100.0 * c,
                narrower.map_or(String::new(), |p| format!(
                    ": the refits moved less than ±{p} %, shown as ±{p} %"
                ))
            ),
            (_, _, Some(p)) => format!(
                "interval {lo:.4e} .. {hi:.4e}: narrower than ±{p} % where it ends there, the finest move probed"
            ),
            _ => format!("interval {lo:.4e} .. {hi:.4e}"),
        };
        format!(
            "{:.6e}  ({interval}){}",
            self.value,
            self.warning
                .as_ref()
                .map(|w| format!(": {w}"))
                .unwrap_or_default()
        )
    }
}

/// The interval and identifiability of every parameter at `best` (loss `best_loss`).
pub fn slices(
    dist: crate::distribute::Dist<'_>,
    fit: &Fit,
    exp: &Experiment,
    best: &[f64],
    bounds: &[&Bound],
    best_loss: f64,
) -> Vec<FittedParameter> {
    let threshold = THRESHOLD_FACTOR * best_loss + THRESHOLD_FLOOR;
    let mut candidates = vec![];
    for (j, b) in bounds.iter().enumerate() {
        for sign in [-1.0, 1.0] {
            for (i, s) in STEPS.iter().enumerate() {
                let mut v = best.to_vec();
                v[j] = match b.integer {
                    // a whole number steps by one: best ± 1, ± 2, …
                    true => best[j] + sign * (i + 1) as f64,
                    false => best[j] * (1.0 + sign * s),
                }
                .clamp(b.low, b.high);
                candidates.push(v);
            }
        }
    }
    let losses = fit.objectives(dist, exp, &candidates);
    let n = STEPS.len();
    bounds
        .iter()
        .enumerate()
        .map(|(j, b)| {
            let side = |k: usize| {
                // walk outward while the loss stays below the threshold
                let mut edge = best[j];
                let mut open = true;
                let mut first_out = false;
                for i in 0..n {
                    let idx = j * 2 * n + k * n + i;
                    let (l, ok) = losses[idx];
                    if ok && l <= threshold {
                        edge = candidates[idx][j];
                    } else {
                        open = false;
                        first_out = i == 0 && !b.integer;
                        if first_out {
                            // not zero wide: at most the finest move (its loss was over)
                            edge = candidates[idx][j];
                        }
                        break;
                    }
                }
                (edge, open, first_out)
            };
            let ((lo, lo_open, lo_first), (hi, hi_open, hi_first)) = (side(0), side(1));
            // a side whose first move already left the interval: narrower than that move
            let narrower_than_pct = (lo_first || hi_first).then_some(100.0 * STEPS[0]);
            let span = b.high - b.low;
            // (no lag at a low bound of 0 is at no limit)
            let no_lag = b.integer && b.low == 0.0 && best[j] == 0.0;
            let at_low = (best[j] - b.low).abs() <= 0.01 * span;
            let at_high = (b.high - best[j]).abs() <= 0.01 * span;
            // at a bound with the loss flat inwards: the bound holds nothing back
            let flat_inwards = (at_low && hi_open) || (at_high && lo_open);
            let bounded = !no_lag && (at_low || at_high);
            let unidentified = !b.integer && (bounded && flat_inwards || lo_open && hi_open);
            let warning = if bounded && flat_inwards && !b.integer {
                Some(format!(
                    "at a bound of its search range, but the loss changes less than {:.0} % over 50 % inwards: the traces do not show it (wider bounds will not pin it down; record what excites it)",
                    (THRESHOLD_FACTOR - 1.0) * 100.0
                ))
            } else if bounded {
                Some("at a bound of its search range: widen the bounds".to_owned())
            } else if lo_open && hi_open && b.integer {
                Some(format!(
                    "not identified: every whole number within ±{} replays the traces as well",
                    n
                ))
            } else if lo_open && hi_open {
                Some(format!(
                    "weakly identified: the loss changes less than {:.0} % over ±50 %",
                    (THRESHOLD_FACTOR - 1.0) * 100.0
                ))
            } else {
                None
            };
            FittedParameter {
                name: fit.names[j].clone(),
                value: best[j],
                low: b.low,
                high: b.high,
                interval_low: lo,
                interval_high: hi,
                warning,
                narrower_than_pct,
                std_error: None,
                confidence: None,
                slice_low: None,
                slice_high: None,
                integer: b.integer,
                unidentified,
            }
        })
        .collect()
}

/// Replaces each parameter's slice interval by the bootstrap's at its confidence (the slice
/// kept as `slice_low` .. `slice_high`): the fit ± t × standard error, within the bounds, at
/// least ±[`STEPS`]`[0]` wide (then `narrower_than_pct` says so), and at least the slice for
/// a value the traces do not show ([`FittedParameter::unidentified`]).
pub fn with_bootstrap(parameters: &mut [FittedParameter], b: &super::bootstrap::Bootstrap) {
    for (p, &se) in parameters.iter_mut().zip(&b.std_error) {
        if p.integer {
            continue;
        }
        let floor = STEPS[0] * p.value.abs();
        let half = b.t_quantile * se;
        p.narrower_than_pct = (half < floor).then_some(100.0 * STEPS[0]);
        let half = half.max(floor);
        let (slice_lo, slice_hi) = (p.interval_low, p.interval_high);
        p.slice_low = Some(slice_lo);
        p.slice_high = Some(slice_hi);
        p.interval_low = (p.value - half).max(p.low);
        p.interval_high = (p.value + half).min(p.high);
        if p.unidentified {
            p.narrower_than_pct = None;
            p.interval_low = p.interval_low.min(slice_lo);
            p.interval_high = p.interval_high.max(slice_hi);
        }
        p.std_error = Some(se);
        p.confidence = Some(b.confidence);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::bootstrap::Bootstrap;

    fn parameter(unidentified: bool) -> FittedParameter {
        FittedParameter {
            name: "plant.relief_pressure".into(),
            value: 1.01e6,
            low: 1e6,
            high: 2e7,
            interval_low: 1e6,
            interval_high: 1.515e6,
            warning: None,
            narrower_than_pct: None,
            std_error: None,
            confidence: None,
            slice_low: None,
            slice_high: None,
            integer: false,
            unidentified,
        }
    }

    #[test]
    fn a_value_the_traces_do_not_show_keeps_at_least_its_slice() {
        let b = Bootstrap {
            replicates: 16,
            confidence: 0.95,
            t_quantile: 2.131,
            refits: vec![],
            std_error: vec![2e4],
            bias: vec![0.0],
            correlation: vec![vec![1.0]],
            replays: 0,
        };
        // identified: the bootstrap's fit ± t·s.e.
        let mut p = [parameter(false)];
        with_bootstrap(&mut p, &b);
        assert_eq!(p[0].interval_low, 1e6);
        assert!((p[0].interval_high - (1.01e6 + 2.131 * 2e4)).abs() < 1e-6);
        assert_eq!(
            (p[0].slice_low, p[0].slice_high),
            (Some(1e6), Some(1.515e6))
        );
        // flat over the slice: the interval spans it, and says so
        let mut p = [parameter(true)];
        with_bootstrap(&mut p, &b);
        assert_eq!((p[0].interval_low, p[0].interval_high), (1e6, 1.515e6));
        assert!(
            p[0].describe().contains("at least the loss slice"),
            "{}",
            p[0].describe()
        );
    }
}
