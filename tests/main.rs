//! Library-level tests: the paper's numbers, physical invariants and numerical convergence.

mod convergence;
mod experiments;
mod paper;
mod physics;
