//! Searching the gain-scheduled controller family (or, for a calibration, experiment keys).
//!
//! - [`space`]: the free parameters, the unit cube ↔ controller mapping, the sweep designs
//!   (grid, random, Latin hypercube, Sobol);
//! - [`problem`]: [`Problem`], the one evaluation context every stage drives: a batch of cube
//!   points in, objectives out, rows reported to an [`Observer`];
//! - [`optimizers`]: Nelder-Mead (multi-start), particle swarm, simulated annealing, through
//!   argmin;
//! - [`scan`]: a fit's scan along each key's range and fresh simplex after the optimizer,
//!   out of the minima a loss with thresholds has;
//! - [`front`]: the front of the objective against a margin (`[search] pareto`), a
//!   constraint sweep after the search;
//! - [`scorer`]: what scores a candidate, chosen once per run: the scenarios (raced or not),
//!   the paper table, or measured traces;
//! - [`calibration`]: candidates scored by the paper table instead of scenarios;
//! - [`race`]: racing a batch over the scenarios in stages, and the bootstrap intervals of
//!   the final choice.
//!
//! # The contract of an optimizer
//!
//! A new optimizer is one function in [`optimizers`] (and a variant of
//! [`crate::experiment::search::Optimizer`]). It must
//! 1. be **deterministic given its costs**: any randomness comes from a generator seeded from
//!    the experiment's seed, never from time or thread ids, so `--threads` and `--resume`
//!    never change a row;
//! 2. **evaluate only through [`Problem::batch`]** (argmin solvers through [`ProblemRef`]'s
//!    `cost`/`bulk_cost`), so rows reach evaluations.csv in order, resumed runs replay the
//!    rows on disk, and a population is evaluated in parallel as one batch;
//! 3. **stop on the budget and on a cancellation**: `batch` returns [`BudgetReached`] when
//!    `search.max_evaluations` is spent (a normal end) and
//!    [`Cancelled`](crate::context::Cancelled) once the context's token is set. Through
//!    [`ProblemRef`] both are the error of the solver's cost function, which ends its run;
//!    the optimizer passes a stop up (the run is marked interrupted) and ends normally on the
//!    budget. No solver is ever handed a made-up cost;
//! 4. name its [`Stage`] with [`Problem::set_stage`] (it is the `stage` column).

mod ahead;
mod audit;
pub mod calibration;
pub mod front;
pub mod optimizers;
pub mod problem;
pub mod race;
pub mod scan;
pub mod scorer;
pub mod space;

pub use optimizers::optimize;
pub use problem::{BudgetReached, CachedRow, Observer, Problem, Row, Sketch, Stage};
pub use scorer::{Scorer, Scoring};
pub use space::SearchSpace;
