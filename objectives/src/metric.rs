//! The aggregated metrics as a type: one [`Metric`] per quantity, with its name (used in
//! objective terms, evaluations.csv columns, JSON and reports) and its penalised value.
//!
//! Adding a metric: a field of [`crate::EpisodeMetrics`] (computed in `metrics.rs`), a
//! variant here with its name in [`Metric::name`], its penalised value in [`Metric::value`],
//! and its place in [`Metric::ALL`]; aggregation, objective terms and `simulate --scenarios`
//! pick it up from there.

use crate::metrics::EpisodeMetrics;

/// One aggregated metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// `settling_time_s`: into the band and staying, s (unsettled = the episode's duration).
    SettlingTime,
    /// `rise_time_s`: 10-90 %, s.
    RiseTime,
    /// `overshoot_pct`: % of the step.
    Overshoot,
    /// `max_abs_error_tail_m`: largest |error| over the tail, m.
    MaxAbsErrorTail,
    /// `mean_abs_error_tail_m`: mean |error| over the tail, m.
    MeanAbsErrorTail,
    /// `iae_m_s`: integral of |error|, m·s.
    Iae,
    /// `itae_m_s2`: integral of t·|error|, m·s².
    Itae,
    /// `control_effort_v2_s`: integral of u², V²·s.
    ControlEffort,
    /// `peak_u_v`: largest |u|, V.
    PeakU,
    /// `saturation_fraction`: fraction of samples at ±u_max.
    SaturationFraction,
    /// `peak_dp_pa`: largest |ΔP|, Pa.
    PeakDp,
    /// `recovery_time_s`: back in the band after a disturbance event, s.
    RecoveryTime,
    /// `limit_cycle_amplitude_m`: peak-to-peak of a detected limit cycle, m.
    LimitCycleAmplitude,
}

impl Metric {
    /// Every metric, in output order.
    pub const ALL: [Metric; 13] = [
        Metric::SettlingTime,
        Metric::RiseTime,
        Metric::Overshoot,
        Metric::MaxAbsErrorTail,
        Metric::MeanAbsErrorTail,
        Metric::Iae,
        Metric::Itae,
        Metric::ControlEffort,
        Metric::PeakU,
        Metric::SaturationFraction,
        Metric::PeakDp,
        Metric::RecoveryTime,
        Metric::LimitCycleAmplitude,
    ];

    /// Every metric, in alphabetical order of its name (the order of JSON outputs).
    pub const BY_NAME: [Metric; 13] = [
        Metric::ControlEffort,
        Metric::Iae,
        Metric::Itae,
        Metric::LimitCycleAmplitude,
        Metric::MaxAbsErrorTail,
        Metric::MeanAbsErrorTail,
        Metric::Overshoot,
        Metric::PeakDp,
        Metric::PeakU,
        Metric::RecoveryTime,
        Metric::RiseTime,
        Metric::SaturationFraction,
        Metric::SettlingTime,
    ];

    /// Its place in [`Metric::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The name (with its unit) in files, terms and outputs.
    pub const fn name(self) -> &'static str {
        match self {
            Metric::SettlingTime => "settling_time_s",
            Metric::RiseTime => "rise_time_s",
            Metric::Overshoot => "overshoot_pct",
            Metric::MaxAbsErrorTail => "max_abs_error_tail_m",
            Metric::MeanAbsErrorTail => "mean_abs_error_tail_m",
            Metric::Iae => "iae_m_s",
            Metric::Itae => "itae_m_s2",
            Metric::ControlEffort => "control_effort_v2_s",
            Metric::PeakU => "peak_u_v",
            Metric::SaturationFraction => "saturation_fraction",
            Metric::PeakDp => "peak_dp_pa",
            Metric::RecoveryTime => "recovery_time_s",
            Metric::LimitCycleAmplitude => "limit_cycle_amplitude_m",
        }
    }

    /// The metric of this name.
    pub fn from_name(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Its value in one episode before penalties (a diverged episode takes the worst value
    /// the metric can have: the duration, the travel limit, full saturation).
    pub(crate) fn raw_value(self, m: &EpisodeMetrics, duration_s: f64, travel_m: f64) -> f64 {
        let dur = |o: Option<f64>| o.unwrap_or(duration_s);
        if m.diverged {
            return match self {
                Metric::SettlingTime | Metric::RiseTime | Metric::RecoveryTime => duration_s,
                Metric::MaxAbsErrorTail
                | Metric::MeanAbsErrorTail
                | Metric::LimitCycleAmplitude => travel_m,
                Metric::Overshoot => 100.0 * travel_m / 1e-6,
                Metric::SaturationFraction => 1.0,
                Metric::Iae => finite_or(m.iae_m_s),
                Metric::Itae => finite_or(m.itae_m_s2),
                Metric::ControlEffort => finite_or(m.control_effort_v2_s),
                Metric::PeakU => finite_or(m.peak_u_v),
                Metric::PeakDp => finite_or(m.peak_dp_pa),
            };
        }
        match self {
            Metric::SettlingTime => dur(m.settling_time_s),
            Metric::RiseTime => dur(m.rise_time_s),
            Metric::Overshoot => m.overshoot_pct,
            Metric::MaxAbsErrorTail => m.max_abs_error_tail_m,
            Metric::MeanAbsErrorTail => m.mean_abs_error_tail_m,
            Metric::Iae => m.iae_m_s,
            Metric::Itae => m.itae_m_s2,
            Metric::ControlEffort => m.control_effort_v2_s,
            Metric::PeakU => m.peak_u_v,
            Metric::SaturationFraction => m.saturation_fraction,
            Metric::PeakDp => m.peak_dp_pa,
            Metric::RecoveryTime => {
                if m.recovery_times_s.is_empty() {
                    0.0
                } else {
                    dur(m.recovery_time_s)
                }
            }
            Metric::LimitCycleAmplitude => m.limit_cycle_amplitude_m,
        }
    }

    /// Its penalised value in one episode: finite, at most 1e12.
    pub fn value(self, m: &EpisodeMetrics, duration_s: f64, travel_m: f64) -> f64 {
        finite_or(self.raw_value(m, duration_s, travel_m))
    }
}

/// `x` if finite (capped at 1e12), else 1e12.
pub(crate) fn finite_or(x: f64) -> f64 {
    if x.is_finite() {
        x.min(1e12)
    } else {
        1e12
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_round_trip() {
        for m in Metric::ALL {
            assert_eq!(Metric::from_name(m.name()), Some(m));
        }
        let mut names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Metric::ALL.len());
        assert_eq!(Metric::from_name("nope"), None);
        for (i, m) in Metric::ALL.into_iter().enumerate() {
            assert_eq!(m.index(), i);
        }
        let mut by_name = Metric::BY_NAME.map(Metric::name);
        by_name.sort_unstable();
        assert_eq!(by_name, Metric::BY_NAME.map(Metric::name));
        assert_eq!(by_name.len(), names.len());
    }
}
