//! The controller gains a search can free, by name.

use ehatune_sim::prelude::ControllerConfig;

/// A parameter of the gain-scheduled controller that a search can free.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Gain {
    /// `kp`: the coarse proportional gain, V/m.
    Kp,
    /// `switched_gain`: the gain added inside the switching threshold, V/m.
    SwitchedGain,
    /// `switch_threshold`: |error| below which the switched gain acts, m.
    SwitchThreshold,
    /// `ki`: the gated integral gain, V/(m·s).
    Ki,
    /// `integral_threshold`: |error| below which the integrator runs, m.
    IntegralThreshold,
    /// `hysteresis`: of the switch, m.
    Hysteresis,
    /// `blend`: width of a smooth switch, m.
    Blend,
    /// `anti_windup`: the integrator's output limit, V.
    AntiWindup,
}

impl Gain {
    /// Every gain, in the order of the documentation.
    pub const ALL: [Gain; 8] = [
        Gain::Kp,
        Gain::SwitchedGain,
        Gain::SwitchThreshold,
        Gain::Ki,
        Gain::IntegralThreshold,
        Gain::Hysteresis,
        Gain::Blend,
        Gain::AntiWindup,
    ];

    /// Its key in `[controller]` and `[search.free]`.
    pub const fn name(self) -> &'static str {
        match self {
            Gain::Kp => "kp",
            Gain::SwitchedGain => "switched_gain",
            Gain::SwitchThreshold => "switch_threshold",
            Gain::Ki => "ki",
            Gain::IntegralThreshold => "integral_threshold",
            Gain::Hysteresis => "hysteresis",
            Gain::Blend => "blend",
            Gain::AntiWindup => "anti_windup",
        }
    }

    /// Its SI unit.
    pub const fn unit(self) -> &'static str {
        match self {
            Gain::Kp | Gain::SwitchedGain => "V/m",
            Gain::Ki => "V/(m·s)",
            Gain::AntiWindup => "V",
            _ => "m",
        }
    }

    /// The gain of this key.
    pub fn from_name(name: &str) -> Option<Gain> {
        Gain::ALL.into_iter().find(|g| g.name() == name)
    }

    /// Sets it on a controller.
    pub fn set(self, c: &mut ControllerConfig, v: f64) {
        match self {
            Gain::Kp => c.kp = v,
            Gain::SwitchedGain => c.switched_gain = v,
            Gain::SwitchThreshold => c.switch_threshold = v,
            Gain::Ki => c.ki = v,
            Gain::IntegralThreshold => c.integral_threshold = v,
            Gain::Hysteresis => c.hysteresis = v,
            Gain::Blend => c.blend = v,
            Gain::AntiWindup => c.anti_windup = Some(v),
        }
    }
}
