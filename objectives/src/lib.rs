//! # ehatune-objectives
//!
//! What an EHA episode is worth: step metrics (rise, settling into a micrometre band,
//! overshoot), steady-state error, limit-cycle detection on the encoder reading, disturbance
//! recovery, effort and peaks, all computed online while the episode runs, plus the
//! aggregation of metrics over a scenario set and the margin constraints a tuned controller
//! must meet.
//!
//! # Modules
//!
//! - [`metrics`]: the online accumulator of one episode's metrics (an episode observer);
//! - [`metric`]: the aggregated metrics as a type, with names and penalised values;
//! - [`aggregate`]: statistics over scenarios, the weighted objective and its constraints.

pub mod aggregate;
pub mod metric;
pub mod metrics;

pub use aggregate::{
    Aggregate, Constraints, ObjectiveConfig, Quantity, Rate, RegionMargins, Score, Stat, Stats,
};
pub use metric::Metric;
pub use metrics::{EpisodeMetrics, MetricsAccumulator, MetricsConfig};
