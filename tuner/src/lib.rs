//! # ehatune-tuner
//!
//! Experiments (TOML files with `--set` overrides), the linear analysis and single-episode
//! simulation behind `ehatune analyze` and `ehatune simulate`, and the command-line front end.

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod error;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod paper;
pub mod plots;
pub mod reference;
pub mod report;
pub mod run;
pub mod runfolder;
pub mod scenarios;
pub mod search;
pub mod simulate;

pub use experiment::{Experiment, ExperimentConfig, InputError};
