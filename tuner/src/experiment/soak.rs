//! The soak: the episodes that judge a result run on after the experiment's `duration_s`, so
//! that slow stick-slip hunting (periods of seconds) and a creep out of the band after
//! "settling" are seen (`metrics.soak_s`).

use ehatune_sim::prelude::ControllerConfig;

use super::{Experiment, InputError};

/// The shortest default soak, s.
pub const MIN_SOAK_S: f64 = 20.0;
/// The longest default soak, s.
pub const MAX_SOAK_S: f64 = 60.0;

impl Experiment {
    /// The slowest stick-slip hunting period `ctrl` can produce on this plant, s (0 without
    /// integral action or static friction): the integrator, fed one encoder count of error,
    /// must swing the held load's force across twice the static level, and back,
    /// 4·F_s/(k_i·q·dF/du), with dF/du the force per volt on a held load
    /// (A·D_p·G_V(0)/(ξ + L/2)).
    pub fn hunting_period_s(&self, ctrl: &ControllerConfig) -> f64 {
        let c = &self.config;
        let p = &c.plant;
        let ki = ctrl.as_scheduled().ki;
        let fs = c.friction.static_level.max(c.friction.coulomb);
        let q = match c.encoder.resolution {
            r if r > 0.0 => r,
            _ => c.metrics.band_m.max(1e-9),
        };
        let leak = p.cross_port_leakage + 0.5 * p.leakage;
        let df_du = match leak > 0.0 {
            true => p.area * p.displacement * p.motor_gain() / leak,
            false => f64::INFINITY,
        };
        let t = 4.0 * fs / (ki * q * df_du);
        if t.is_finite() && t > 0.0 {
            t
        } else {
            0.0
        }
    }

    /// The soak of episodes that judge `ctrls` together: `metrics.soak_s` if set, else three
    /// times the slowest hunting period any of them can produce, within
    /// [[`MIN_SOAK_S`], [`MAX_SOAK_S`]].
    pub fn soak_for(&self, ctrls: &[ControllerConfig]) -> f64 {
        if let Some(s) = self.config.metrics.soak_s {
            return s;
        }
        let slowest = ctrls
            .iter()
            .map(|c| self.hunting_period_s(c))
            .fold(0.0, f64::max);
        // (in whole seconds: a soak is a length, not a measurement)
        (3.0 * slowest).ceil().clamp(MIN_SOAK_S, MAX_SOAK_S)
    }

    /// The experiment with its episodes `soak_s` longer, the limit-cycle search watching the
    /// soak (unless `metrics.cycle_window_s` says otherwise); itself for a soak of 0.
    pub fn soaked(&self, soak_s: f64) -> Result<Experiment, InputError> {
        if soak_s <= 0.0 {
            return Ok(self.clone());
        }
        let mut e = self.clone();
        e.config.duration_s += soak_s;
        let window = *e.config.metrics.cycle_window_s.get_or_insert(soak_s);
        e.table
            .insert("duration_s".into(), toml::Value::Float(e.config.duration_s));
        let metrics = e
            .table
            .entry("metrics")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let toml::Value::Table(m) = metrics {
            m.insert("cycle_window_s".into(), toml::Value::Float(window));
        }
        super::limits::check_substep(&e)?;
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    fn exp(text: &str) -> Experiment {
        Experiment::from_str(text, Path::new("x.toml"), &[]).expect("valid")
    }

    /// The paper's NL-I gains: the estimate is of the order of the hunting periods the paper's
    /// plant shows (≈ 5-7 s for K_i 1000-1500), and longer for a slower integrator.
    #[test]
    fn the_hunting_period_scales_with_the_integrator() {
        let e = exp("[controller]\nkind = \"nl-i\"\nki = 1000.0\n");
        let t = e.hunting_period_s(&e.config.controller);
        assert!((3.0..8.0).contains(&t), "{t}");
        let slow = exp("[controller]\nkind = \"nl-i\"\nki = 500.0\n");
        let t2 = slow.hunting_period_s(&slow.config.controller);
        assert!((t2 / t - 2.0).abs() < 1e-9, "{t} {t2}");
        let p = exp("[controller]\nkind = \"p\"\n");
        assert_eq!(p.hunting_period_s(&p.config.controller), 0.0);
        assert_eq!(
            p.soak_for(std::slice::from_ref(&p.config.controller)),
            MIN_SOAK_S
        );
        assert_eq!(
            slow.soak_for(std::slice::from_ref(&slow.config.controller)),
            (3.0 * t2).ceil().clamp(20.0, 60.0)
        );
        let set = exp("[metrics]\nsoak_s = 7.5\n");
        assert_eq!(set.soak_for(&[]), 7.5);
    }

    /// A soaked experiment runs longer, watches the soak for cycles, and its scenarios (drawn
    /// from its table) are as long.
    #[test]
    fn soaking_lengthens_the_episodes_and_their_scenarios() {
        let e = exp("duration_s = 2.0\n[scenarios]\ncount = 2\n[scenarios.vary]\n\"plant.mass\" = { dist = \"uniform\", low = 18.0, high = 22.0 }\n");
        let s = e.soaked(20.0).expect("soaked");
        assert_eq!(s.config.duration_s, 22.0);
        assert_eq!(s.config.metrics.cycle_window_s, Some(20.0));
        let sc = crate::scenarios::draw(&s, 1, 0).expect("a scenario");
        assert_eq!(sc.setup.duration_s, 22.0);
        let plain = crate::scenarios::draw(&e, 1, 0).expect("a scenario");
        assert_eq!(plain.draws, sc.draws, "the same draws");
        assert_eq!(e.soaked(0.0).expect("same").config.duration_s, 2.0);
    }
}
