//! Physical parameters of the EHA plant (paper sections 3-6, Nomenclature).

use serde::{Deserialize, Serialize};

use crate::error::{finite, non_negative, positive, SimError};

/// Physical constants of the motor/pump, oil column and load.
///
/// Every default is the paper's Nomenclature value. Units are SI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Load mass M, kg. Default 20.
    pub mass: f64,
    /// Actuator pressure area A = A1 = A2, m². Default 5.05e-4.
    pub area: f64,
    /// Pump volumetric displacement D_p, m³/rad. Default 1.6925e-7.
    pub displacement: f64,
    /// Pipe plus mean actuator chamber volume V_0, m³. Default 6.1e-5.
    pub volume: f64,
    /// Effective bulk modulus of the oil β_e, Pa. Default 2.1e8.
    pub bulk_modulus: f64,
    /// Pump cross-port leakage coefficient ξ, m³/(s·Pa). Default 1.5e-13.
    pub cross_port_leakage: f64,
    /// Actuator leakage coefficient L, m³/(s·Pa). Default 2e-15.
    pub leakage: f64,
    /// Numerator of the identified motor/pump transfer function G_V(s) (Eq. 2), highest power
    /// first: [b1, b0] in rad/s/V. Default [0.2779, 40.55].
    pub motor_num: [f64; 2],
    /// Denominator of G_V(s), highest power first: [a2, a1, a0]. Default [5.780e-5, 1.016e-2, 1].
    pub motor_den: [f64; 3],
    /// Motor voltage saturation ±u_max, V. Default 10.
    pub u_max: f64,
    /// Crossover relief valve: |ΔP| is limited to this, Pa. Absent = no relief valve.
    pub relief_pressure: Option<f64>,
    /// Transport lag from the controller's output to the motor, samples: the whole controller
    /// samples a drive or a fieldbus delays the command by, which a nameplate rarely gives and
    /// `ehatune fit` can identify. It adds to `controller.delay_samples`, the firmware's own.
    /// Default 0.
    pub lag_samples: u32,
    /// An FMI 2.0 Co-Simulation FMU (path relative to the experiment file) that every episode
    /// steps in place of this model: a plant ehatune did not write (a Modelica, Hopsan or
    /// Simulink EHA), or the one `ehatune export --format fmu --plant` wrote. The other
    /// `plant.*` values still give the linear model the margins are computed on; the FMU
    /// models its own friction and lags (`[friction]` and `lag_samples` do not reach it).
    /// Absent: ehatune's own plant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fmu: Option<String>,
    /// The FMU's variables by the role they play, where its names are not ehatune's: e.g.
    /// `{ u_v = "motor.u", x_m = "load.s" }`. Roles: inputs `u_v` (V, required), `f_dis_n`
    /// (N), `q_dis_m3_s` (m³/s); outputs `x_m` (m, required), `v_m_s` (m/s), `dp_pa` (Pa);
    /// parameter `x0_m` (m, the position it starts at rest at). A role not named connects
    /// the variable of its own name, if the FMU has one.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub fmu_ports: std::collections::BTreeMap<String, String>,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            mass: 20.0,
            area: 5.05e-4,
            displacement: 1.6925e-7,
            volume: 6.1e-5,
            bulk_modulus: 2.1e8,
            cross_port_leakage: 1.5e-13,
            leakage: 2e-15,
            motor_num: [0.2779, 40.55],
            motor_den: [5.780e-5, 1.016e-2, 1.0],
            u_max: 10.0,
            relief_pressure: None,
            lag_samples: 0,
            fmu: None,
            fmu_ports: Default::default(),
        }
    }
}

impl PlantParams {
    /// Checks every value; the error names the key (`plant.<field>`).
    pub fn validate(&self) -> Result<(), SimError> {
        positive("plant.mass", self.mass)?;
        positive("plant.area", self.area)?;
        positive("plant.displacement", self.displacement)?;
        positive("plant.volume", self.volume)?;
        positive("plant.bulk_modulus", self.bulk_modulus)?;
        non_negative("plant.cross_port_leakage", self.cross_port_leakage)?;
        non_negative("plant.leakage", self.leakage)?;
        for (i, v) in self.motor_num.iter().enumerate() {
            finite(&format!("plant.motor_num[{i}]"), *v)?;
        }
        for (i, v) in self.motor_den.iter().enumerate() {
            finite(&format!("plant.motor_den[{i}]"), *v)?;
        }
        positive("plant.motor_den[0]", self.motor_den[0])?;
        positive("plant.motor_den[2]", self.motor_den[2])?;
        positive("plant.u_max", self.u_max)?;
        if let Some(p) = self.relief_pressure {
            positive("plant.relief_pressure", p)?;
        }
        let most = crate::controller::MAX_DELAY_SAMPLES;
        if self.lag_samples > most {
            return Err(SimError::invalid(
                "plant.lag_samples",
                self.lag_samples,
                format!("must be 0 to {most} samples"),
            ));
        }
        Ok(())
    }

    /// Total leakage conductance ξ + L/2 seen by ΔP in Eq. 3, m³/(s·Pa).
    pub fn leakage_total(&self) -> f64 {
        self.cross_port_leakage + 0.5 * self.leakage
    }

    /// Motor gain κ_v = G_V(0), rad/s/V (paper: 40.55).
    pub fn motor_gain(&self) -> f64 {
        self.motor_num[1] / self.motor_den[2]
    }

    /// Hydraulic stiffness of the oil column 2β_e A²/V_0, N/m (≈ 1.76 N/µm by default).
    pub fn hydraulic_stiffness(&self) -> f64 {
        2.0 * self.bulk_modulus * self.area * self.area / self.volume
    }
}
