//! # ehatune-fmu: the plant as an FMI 2.0 Co-Simulation FMU
//!
//! The shared library inside the FMU that `ehatune export RUN --format fmu --plant` writes:
//! the experiment's plant (its resolved experiment, fitted values included, is the FMU's
//! `resources/experiment.toml`), advanced by the simulator exactly as an episode advances it,
//! one controller sample at a time with the inputs held over the sample.
//!
//! Inputs `u_v` (vr 0), `f_dis_n` (vr 1), `q_dis_m3_s` (vr 2); outputs `x_m` (vr 3),
//! `x_meas_m` (vr 4, the encoder's reading), `dp_pa` (vr 5), `v_m_s` (vr 6); parameter
//! `x0_m` (vr 7, the initial position, settable before initialisation). A communication step
//! must be a whole number of sample times.

pub mod plant;

mod fmi;

pub use plant::{PlantInstance, VR};
