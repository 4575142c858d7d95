//! # ehatune-sim
//!
//! The Electro-Hydraulic Actuator of Habibi et al. (the paper in `shared/paper/`) as a fast,
//! deterministic closed-loop simulator: the identified motor/pump G_V(s) (Eq. 2), the oil
//! column (Eq. 3), the load on its rails (Eq. 5) with stick-slip, dwell-time and LuGre friction,
//! flow and force disturbances, the 1 µm encoder and the paper's discrete controllers. The
//! [`linear`] module gives the paper's transfer functions, frequency responses, margins and
//! static errors.
//!
//! Units are SI throughout (m, s, N, Pa, V, rad/s).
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
    };
    pub use crate::episode::{run, EpisodeSetup, Observer, Outcome, Recorder, Sample};
    pub use crate::error::SimError;
    pub use crate::friction::{FrictionModel, FrictionParams, RailSegment};
    pub use crate::params::PlantParams;
    pub use crate::plant::{Numerics, Plant, PlantState};
    pub use crate::signal::{Impulse, Ramp, Signal, SignalConfig, Step};
}
