//! Library-level tests: the paper's numbers, physical invariants and numerical convergence.

mod convergence;
mod experiments;
mod layers;
mod paper;
mod physics;
