//! # ehatune-sim
//!
//! The Electro-Hydraulic Actuator of the paper *Effect of controller in reducing steady-state
//! error due to flow and force disturbances in the electrohydraulic actuator system*
//! (summarised in the repository's `docs/paper.md`) as a fast, deterministic closed-loop
//! simulator: the identified motor/pump G_V(s) (Eq. 2), the oil
//! column (Eq. 3), the load on its rails (Eq. 5) with stick-slip, dwell-time and LuGre friction,
//! flow and force disturbances, the 1 µm encoder and the paper's discrete controllers. The
//! [`linear`] module gives the paper's transfer functions, frequency responses, margins and
//! static errors.
//!
//! Units are SI throughout (m, s, N, Pa, V, rad/s).
//!
//! # Modules
//!
//! - [`params`]: the plant's physical parameters (defaults: the paper's Nomenclature);
//! - [`friction`]: the friction models and what the integrator needs to know of each;
//! - [`plant`]: the plant's state and its exact step over one controller sample;
//! - [`discretize`]: zero-order-hold discretisation (matrix exponential);
//! - [`signal`]: references and disturbances (steps, ramps, half-sine impulses, tables);
//! - [`controller`]: the encoder and the discrete controllers (P, PI, NL-I, NL-P, scheduled);
//! - [`episode`]: the closed-loop episode (allocation-free, observed sample by sample);
//! - [`linear`]: transfer functions, frequency responses, margins, static errors;
//! - [`error`]: validation errors naming the key and the value.
//!
//! ```
//! use ehatune_sim::prelude::*;
//! let plant = Plant::new(&PlantParams::default(), &FrictionParams::default(), &Numerics::default(), 1e-3);
//! let setup = EpisodeSetup {
//!     plant,
//!     encoder: EncoderParams::default(),
//!     reference: Signal::step(0.0, 0.01), // a 10 mm step at t = 0
//!     force: Signal::default(),
//!     flow: Signal::default(),
//!     duration_s: 1.0,
//!     noise_seed: 0,
//!     external: None,
//! };
//! let out = run(&setup, &ControllerConfig::default(), &mut ());
//! assert!((out.state.s[4] - 0.01).abs() < 5e-6); // P 585 ends within a few µm
//! ```

pub mod controller;
pub mod discretize;
pub mod episode;
pub mod error;
pub mod friction;
pub mod linear;
pub mod params;
pub mod plant;
pub mod signal;

/// The types most users need.
pub mod prelude {
    pub use crate::controller::{
        Controller, ControllerConfig, ControllerKind, EncoderParams, ErrorSample, Threshold,
        MAX_DELAY_SAMPLES,
    };
    pub use crate::episode::{run, EpisodeSetup, Observer, Outcome, Recorder, Sample};
    pub use crate::error::SimError;
    pub use crate::friction::{FrictionModel, FrictionParams, RailSegment};
    pub use crate::params::PlantParams;
    pub use crate::plant::{Numerics, Plant, PlantState};
    pub use crate::signal::{Impulse, Ramp, Signal, SignalConfig, Step};
}
