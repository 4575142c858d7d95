//! The plant instance behind the FMI calls (safe Rust; `fmi` holds the C entry points).

use std::path::Path;

use ehatune_sim::episode::EpisodeSetup;
use ehatune_sim::plant::{idx, PlantState};
use ehatune_sim::signal::Signal;
use ehatune_tuner::experiment::Experiment;

/// Value references of the FMU's variables.
pub struct VR;

impl VR {
    /// Motor voltage, V (input).
    pub const U_V: u32 = 0;
    /// Force disturbance, N (input).
    pub const F_DIS_N: u32 = 1;
    /// Flow disturbance, m³/s (input).
    pub const Q_DIS_M3_S: u32 = 2;
    /// Load position, m (output).
    pub const X_M: u32 = 3;
    /// Encoder reading, m (output).
    pub const X_MEAS_M: u32 = 4;
    /// Pressure differential, Pa (output).
    pub const DP_PA: u32 = 5;
    /// Load velocity, m/s (output).
    pub const V_M_S: u32 = 6;
    /// Initial position, m (parameter).
    pub const X0_M: u32 = 7;
}

/// One instance of the plant FMU.
pub struct PlantInstance {
    setup: EpisodeSetup,
    state: PlantState,
    x0_m: f64,
    u_v: f64,
    force: (f64, Signal),
    flow: (f64, Signal),
    /// The inputs waiting out the plant's `lag_samples`, oldest first (empty without one).
    lagged: std::collections::VecDeque<f64>,
    /// Samples advanced since the start.
    k: u64,
    /// The sample time, s.
    pub ts: f64,
}

impl PlantInstance {
    /// The plant of the experiment in `resources` (its `experiment.toml`).
    pub fn load(resources: &Path) -> Result<Self, String> {
        let path = resources.join("experiment.toml");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let e = Experiment::from_str(&text, &path, &[]).map_err(|e| e.to_string())?;
        let setup = e.nominal_setup();
        let x0_m = setup.reference.initial();
        let lag = e.config.plant.lag_samples as usize;
        Ok(Self {
            lagged: std::iter::repeat_n(0.0, lag).collect(),
            state: setup.plant.rest_state(x0_m),
            ts: e.config.controller.sample_time,
            setup,
            x0_m,
            u_v: 0.0,
            force: (0.0, Signal::constant(0.0)),
            flow: (0.0, Signal::constant(0.0)),
            k: 0,
        })
    }

    /// Back to rest at `x0_m`, inputs zero.
    pub fn reset(&mut self) {
        self.state = self.setup.plant.rest_state(self.x0_m);
        self.u_v = 0.0;
        self.force = (0.0, Signal::constant(0.0));
        self.flow = (0.0, Signal::constant(0.0));
        self.lagged.iter_mut().for_each(|u| *u = 0.0);
        self.k = 0;
    }

    /// The value of `vr`.
    pub fn get(&self, vr: u32) -> Option<f64> {
        let s = &self.state.s;
        Some(match vr {
            VR::U_V => self.u_v,
            VR::F_DIS_N => self.force.0,
            VR::Q_DIS_M3_S => self.flow.0,
            VR::X_M => s[idx::X],
            VR::X_MEAS_M => self.setup.encoder.measure(s[idx::X]),
            VR::DP_PA => s[idx::DP],
            VR::V_M_S => s[idx::V],
            VR::X0_M => self.x0_m,
            _ => return None,
        })
    }

    /// Sets input or parameter `vr` (`initialising`: before the first step, when the
    /// parameter may change); an error names what cannot be set.
    pub fn set(&mut self, vr: u32, v: f64, initialising: bool) -> Result<(), String> {
        match vr {
            VR::U_V => self.u_v = v,
            VR::F_DIS_N if v != self.force.0 => self.force = (v, Signal::constant(v)),
            VR::Q_DIS_M3_S if v != self.flow.0 => self.flow = (v, Signal::constant(v)),
            VR::F_DIS_N | VR::Q_DIS_M3_S => {}
            VR::X0_M if initialising => {
                self.x0_m = v;
                self.state = self.setup.plant.rest_state(v);
            }
            VR::X0_M => return Err("x0_m can be set only before initialisation ends".into()),
            _ => return Err(format!("value reference {vr} is not an input or parameter")),
        }
        Ok(())
    }

    /// Advances the plant by `h` seconds (a whole number of sample times) with the inputs
    /// held, sample by sample as an episode advances it.
    pub fn step(&mut self, h: f64) -> Result<(), String> {
        let n = (h / self.ts).round();
        if !(n >= 1.0 && (n * self.ts - h).abs() <= 1e-9 * self.ts.max(h)) {
            return Err(format!(
                "a communication step of {h} s: the plant steps in whole samples of {} s",
                self.ts
            ));
        }
        let plant = &self.setup.plant;
        for _ in 0..n as u64 {
            let t0 = self.k as f64 * self.ts;
            // the input reaches the motor `lag_samples` later
            let u = match self.lagged.pop_front() {
                Some(u) => {
                    self.lagged.push_back(self.u_v);
                    u
                }
                None => self.u_v,
            };
            plant.advance(&mut self.state, u, t0, &self.force.1, &self.flow.1);
            self.k += 1;
        }
        let x = self.state.s[idx::X];
        match x.is_finite() && self.state.s[idx::DP].is_finite() {
            true => Ok(()),
            false => Err("the plant's state diverged".into()),
        }
    }
}
