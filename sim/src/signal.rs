//! Time signals: references, force and flow disturbances.
//!
//! A [`Signal`] is a sum of components: an initial value, steps, ramps, half-sine impulses and
//! a piecewise-linear table (from CSV). Units are those of the quantity it drives: m for a
//! reference, N for a force disturbance, m³/s for a flow disturbance.

use serde::{Deserialize, Serialize};

use crate::error::{finite, positive, SimError};

/// Times within this of a step's time count as at the step (guards `k·T_s` rounding).
const TIME_EPS_S: f64 = 1e-12;

/// How far a change must lie from a quiet stretch ([`Signal::quiet_until`]), s: far more than
/// [`TIME_EPS_S`] and the rounding of `k·T_s`, far less than any sample time.
pub const QUIET_GUARD_S: f64 = 1e-9;

/// A step of `size` added from `time_s` on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// When the step happens, s.
    pub time_s: f64,
    /// How much the signal changes, in the signal's unit.
    pub size: f64,
}

/// A ramp of slope `rate` between `start_s` and `end_s` (held afterwards).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Ramp {
    /// When the ramp starts, s.
    pub start_s: f64,
    /// When it stops rising, s. Absent = never.
    #[serde(default)]
    pub end_s: Option<f64>,
    /// Slope, signal unit per second.
    pub rate: f64,
}

/// A half-sine pulse `peak·sin(π(t − time_s)/duration_s)` on `[time_s, time_s + duration_s]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Impulse {
    /// Start of the pulse, s.
    pub time_s: f64,
    /// Peak value, signal unit (a hammer blow: ≈ 40 N).
    pub peak: f64,
    /// Length of the pulse, s.
    pub duration_s: f64,
}

/// A signal as written in an experiment file. All parts add up.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SignalConfig {
    /// Value at t = 0 before any step.
    pub initial: f64,
    /// Steps (a sequence of steps is a list of them).
    pub steps: Vec<Step>,
    /// Ramps.
    pub ramps: Vec<Ramp>,
    /// Half-sine impulses.
    pub impulses: Vec<Impulse>,
    /// CSV file with columns `t_s,value` (header line required), interpolated linearly and held
    /// outside its range; relative to the experiment file.
    pub csv: Option<String>,
}

impl SignalConfig {
    /// Checks every value; `key` is the table's dotted name (`reference`, `disturbance.force`).
    pub fn validate(&self, key: &str) -> Result<(), SimError> {
        finite(&format!("{key}.initial"), self.initial)?;
        for (i, s) in self.steps.iter().enumerate() {
            finite(&format!("{key}.steps[{i}].time_s"), s.time_s)?;
            finite(&format!("{key}.steps[{i}].size"), s.size)?;
        }
        for (i, r) in self.ramps.iter().enumerate() {
            finite(&format!("{key}.ramps[{i}].start_s"), r.start_s)?;
            finite(&format!("{key}.ramps[{i}].rate"), r.rate)?;
            if let Some(e) = r.end_s {
                if !(e.is_finite() && e > r.start_s) {
                    return Err(SimError::invalid(
                        format!("{key}.ramps[{i}].end_s"),
                        e,
                        format!("must be finite and > start_s ({})", r.start_s),
                    ));
                }
            }
        }
        for (i, p) in self.impulses.iter().enumerate() {
            finite(&format!("{key}.impulses[{i}].time_s"), p.time_s)?;
            finite(&format!("{key}.impulses[{i}].peak"), p.peak)?;
            positive(&format!("{key}.impulses[{i}].duration_s"), p.duration_s)?;
        }
        Ok(())
    }
}

/// A validated signal, ready to evaluate (no allocation when evaluated).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Signal {
    initial: f64,
    steps: Vec<Step>,
    ramps: Vec<(f64, f64, f64)>,
    impulses: Vec<Impulse>,
    /// Shared: the scenarios of an experiment hold one table, not a copy each.
    table: std::sync::Arc<[(f64, f64)]>,
}

impl Signal {
    /// A signal that is `value` forever.
    pub fn constant(value: f64) -> Self {
        Self {
            initial: value,
            ..Default::default()
        }
    }

    /// A signal that is 0 until `time_s` and `size` from then on.
    pub fn step(time_s: f64, size: f64) -> Self {
        Self {
            steps: vec![Step { time_s, size }],
            ..Default::default()
        }
    }

    /// Builds a signal from its configuration and an already loaded table (`t_s`, value),
    /// sorted by time.
    pub fn new(cfg: &SignalConfig, table: impl Into<std::sync::Arc<[(f64, f64)]>>) -> Self {
        Self {
            initial: cfg.initial,
            steps: cfg.steps.clone(),
            ramps: cfg
                .ramps
                .iter()
                .map(|r| (r.start_s, r.end_s.unwrap_or(f64::INFINITY), r.rate))
                .collect(),
            impulses: cfg.impulses.clone(),
            table: table.into(),
        }
    }

    /// The value before any step, ramp or impulse (the table excluded).
    pub fn initial(&self) -> f64 {
        self.initial
    }

    /// The value at time `t`.
    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        let mut v = self.initial;
        for s in &self.steps {
            if t >= s.time_s - TIME_EPS_S {
                v += s.size;
            }
        }
        for &(t0, t1, rate) in &self.ramps {
            if t > t0 {
                v += rate * (t.min(t1) - t0);
            }
        }
        for p in &self.impulses {
            let tau = t - p.time_s;
            if tau > 0.0 && tau < p.duration_s {
                v += p.peak * (std::f64::consts::PI * tau / p.duration_s).sin();
            }
        }
        if !self.table.is_empty() {
            v += interpolate(&self.table, t);
        }
        v
    }

    /// Whether the signal is constant on `[t0, t1)` (so a step over it may hold it exactly).
    #[inline]
    pub fn constant_on(&self, t0: f64, t1: f64) -> bool {
        self.steps
            .iter()
            .all(|s| s.size == 0.0 || s.time_s <= t0 + TIME_EPS_S || s.time_s >= t1 - TIME_EPS_S)
            && self
                .ramps
                .iter()
                .all(|&(a, b, r)| r == 0.0 || b <= t0 || a >= t1)
            && self
                .impulses
                .iter()
                .all(|p| p.peak == 0.0 || p.time_s + p.duration_s <= t0 || p.time_s >= t1)
            && table_constant_on(&self.table, t0, t1)
    }

    /// A time up to which the signal is quiet from `t` on: every change it makes (a step, a
    /// ramp's or an impulse's start or end) lies at or before `t − QUIET_GUARD_S` or at or
    /// after the returned time. Then for every `t' ≥ t` with `t' + h + QUIET_GUARD_S` below
    /// it, `value(t')` is bit-for-bit `value(t)` and `constant_on(t', t' + h)` holds. While a
    /// ramp or an impulse acts, or the signal has a table, `−∞` (never quiet).
    pub fn quiet_until(&self, t: f64) -> f64 {
        if self.table.len() >= 2 {
            return f64::NEG_INFINITY;
        }
        let behind = t - QUIET_GUARD_S;
        let mut end = f64::INFINITY;
        for s in &self.steps {
            if s.time_s > behind {
                end = end.min(s.time_s);
            }
        }
        // components of size 0 count too: adding 0 can turn a −0 into +0
        for &(a, b, _) in &self.ramps {
            if a > behind {
                end = end.min(a);
            } else if b > behind {
                return f64::NEG_INFINITY;
            }
        }
        for p in &self.impulses {
            if p.time_s > behind {
                end = end.min(p.time_s);
            } else if p.time_s + p.duration_s > behind {
                return f64::NEG_INFINITY;
            }
        }
        end
    }

    /// Whether a half-sine impulse acts somewhere on `[t0, t1)`.
    #[inline]
    pub fn impulse_on(&self, t0: f64, t1: f64) -> bool {
        self.impulses
            .iter()
            .any(|p| p.peak != 0.0 && p.time_s < t1 && p.time_s + p.duration_s > t0)
    }

    /// Times at which the signal changes abruptly (steps, impulse starts), sorted.
    pub fn event_times(&self) -> Vec<f64> {
        let mut t: Vec<f64> = self
            .steps
            .iter()
            .filter(|s| s.size != 0.0)
            .map(|s| s.time_s)
            .chain(
                self.impulses
                    .iter()
                    .filter(|p| p.peak != 0.0)
                    .map(|p| p.time_s),
            )
            .chain(self.ramps.iter().filter(|r| r.2 != 0.0).map(|r| r.0))
            .collect();
        t.sort_by(f64::total_cmp);
        t
    }
}

fn interpolate(table: &[(f64, f64)], t: f64) -> f64 {
    let i = table.partition_point(|p| p.0 <= t);
    if i == 0 {
        return table[0].1;
    }
    if i == table.len() {
        return table[i - 1].1;
    }
    let (ta, va) = table[i - 1];
    let (tb, vb) = table[i];
    va + (vb - va) * (t - ta) / (tb - ta)
}

fn table_constant_on(table: &[(f64, f64)], t0: f64, t1: f64) -> bool {
    if table.len() < 2 {
        return true;
    }
    // constant if every breakpoint touching [t0, t1) has the same value as its neighbours
    let i0 = table.partition_point(|p| p.0 <= t0).saturating_sub(1);
    let i1 = table.partition_point(|p| p.0 < t1).min(table.len() - 1);
    let v = table[i0].1;
    table[i0..=i1].iter().all(|p| p.1 == v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SignalConfig {
        SignalConfig {
            initial: 1.0,
            steps: vec![Step {
                time_s: 0.5,
                size: 2.0,
            }],
            ramps: vec![Ramp {
                start_s: 1.0,
                end_s: Some(2.0),
                rate: 3.0,
            }],
            impulses: vec![Impulse {
                time_s: 3.0,
                peak: 40.0,
                duration_s: 0.01,
            }],
            csv: None,
        }
    }

    #[test]
    fn step_constructor_is_the_one_step_configuration() {
        let a = Signal::step(0.5, 2.0);
        let b = Signal::new(
            &SignalConfig {
                steps: vec![Step {
                    time_s: 0.5,
                    size: 2.0,
                }],
                ..Default::default()
            },
            vec![],
        );
        for t in [0.0, 0.4999, 0.5, 0.7, 10.0] {
            assert_eq!(a.value(t), b.value(t), "t = {t}");
        }
        assert_eq!(a.value(0.0), 0.0);
        assert_eq!(a.value(1.0), 2.0);
        assert_eq!(a.event_times(), vec![0.5]);
    }

    #[test]
    fn components_add_up() {
        let s = Signal::new(&cfg(), vec![]);
        assert_eq!(s.value(0.0), 1.0);
        assert_eq!(s.value(0.5), 3.0);
        assert!((s.value(1.5) - 4.5).abs() < 1e-12);
        assert!((s.value(2.5) - 6.0).abs() < 1e-12);
        assert!((s.value(3.005) - 46.0).abs() < 1e-9);
        assert!((s.value(3.02) - 6.0).abs() < 1e-12);
    }

    #[test]
    fn constancy_is_detected() {
        let s = Signal::new(&cfg(), vec![]);
        assert!(s.constant_on(0.0, 0.4));
        assert!(!s.constant_on(0.4, 0.6));
        assert!(s.constant_on(0.5, 0.6));
        assert!(!s.constant_on(1.2, 1.3));
        assert!(!s.constant_on(3.0, 3.001));
    }
}
