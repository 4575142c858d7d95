//! Errors shared by every layer that are not about an experiment file: [`UsageError`] (a bad
//! argument or run folder, exit code 2). Experiment errors are
//! [`crate::experiment::InputError`]; an interrupted run is [`crate::run::Interrupted`].

/// A usage error (exit code 2): an argument out of range, a run folder that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(String);

impl UsageError {
    /// A usage error with this message.
    pub fn new(m: impl Into<String>) -> Self {
        Self(m.into())
    }
}
