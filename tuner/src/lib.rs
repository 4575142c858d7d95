//! # ehatune-tuner
//!
//! Everything between an experiment file and a tuned, verified, exported controller: reading
//! experiments, drawing scenarios, evaluating candidates on them, searching, the run folder,
//! the outputs (report, paper reproduction, firmware export, benchmark), and [`ops`], the one
//! function per command that every face calls: the `ehatune` command line (the `ehatune-cli`
//! package) and the bindings. It builds on `ehatune-sim` (the plant and controllers) and
//! `ehatune-objectives` (what an episode is worth). It knows no command line, prints nothing
//! and keeps no process-wide state: an operation is handed its [`context::Context`].
//!
//! # Layers
//!
//! Each module uses only the modules of the layers above it in this list (a test,
//! `tests/layers.rs`, keeps it so):
//!
//! | layer | module | what it owns |
//! |---|---|---|
//! | 0 | [`files`] | inputs read with a size cap, outputs written atomically |
//! | 0 | [`seeds`] | every random stream, named, and the seed each is drawn from |
//! | 0 | [`stats`] | the normal quantile, Wilson intervals, bootstrap draws and percentile intervals |
//! | 0 | [`words`] | how reports and the CLI say things: enum spellings, plurals, lengths |
//! | 0 | [`distribute`] | independent work split across MPI ranks (when there are any), exactly |
//! | 1 | [`context`] | the context an operation runs in: cancellation, distribution, progress |
//! | 2 | [`error`], [`plots`] | usage errors and what to do about them; SVG charts |
//! | 3 | [`experiment`] | experiment files, sections, `--set` overrides, input errors |
//! | 4 | [`analysis`], [`scenarios`] | the linearised loop and its margins; scenario draws |
//! | 5 | [`eval`] | the one candidates × scenarios evaluator, baselines |
//! | 6 | [`simulate`] | one nominal episode, or one controller on N scenarios |
//! | 7 | [`reference`], [`fit`] | the paper's table and the calibration objective; measured traces and the fit's loss |
//! | 8 | [`search`] | search space, designs, the problem, optimizers (and their contract) |
//! | 9 | [`runfolder`] | the on-disk format of a run, typed |
//! | 10 | [`run`] | `sweep`/`tune` orchestration, interruption, resume, shards and their merge |
//! | 11 | [`paper`], [`export`], [`bench`], [`verify`] | the paper report, firmware export, benchmark, the sign-off before flashing |
//! | 12 | [`report`] | a run's report |
//! | 13 | [`ops`] | one function per command with typed options: what the command line and the bindings call |
//!
//! Where a change goes (a metric, a friction model, an optimizer, a command) is listed in
//! CONTRIBUTING.md at the repository root.

pub mod analysis;
pub mod bench;
pub mod context;
pub mod distribute;
pub mod error;
mod eval;
pub mod experiment;
pub mod export;
mod files;
mod fit;
pub mod ops;
mod paper;
mod plots;
mod reference;
pub mod report;
mod run;
pub mod runfolder;
mod scenarios;
mod search;
mod seeds;
pub mod simulate;
mod stats;
pub mod verify;
mod words;

pub use experiment::{Experiment, ExperimentConfig, InputError};

// What the faces (the command line, the bindings, benches and tests) need of the internal
// modules, and nothing more: the rest is the library's own.
pub use eval::constraint_margins;
pub use files::write_atomic;
pub use reference::measure_blows;
pub use run::scenario_shards::{PER_SCENARIO, SCENARIOS_JSON};
pub use run::{Outcome, ShardOutcome};
pub use search::{Scoring, Stage};
pub use words::count;
