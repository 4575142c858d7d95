//! Typed errors of the simulator crate.

use thiserror::Error;

/// A configuration value the simulator cannot accept.
///
/// Carries the dotted key (as written in an experiment file), the offending value and what is
/// allowed, so a user can fix the file without reading code.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum SimError {
    /// A value outside its physical or numerical range.
    #[error("invalid value for `{key}`: {value} ({allowed})")]
    Invalid {
        /// Dotted key of the offending value, e.g. `plant.mass`.
        key: String,
        /// The value as given.
        value: String,
        /// What would have been accepted.
        allowed: String,
    },
}

impl SimError {
    /// Builds an [`SimError::Invalid`] from displayable parts.
    pub fn invalid(
        key: impl Into<String>,
        value: impl ToString,
        allowed: impl Into<String>,
    ) -> Self {
        SimError::Invalid {
            key: key.into(),
            value: cut(value.to_string()),
            allowed: allowed.into(),
        }
    }
}

/// A value as errors quote it: at most 80 characters (a 309-digit number or a 200 KB line is
/// cut, with the length it had).
pub fn cut(text: String) -> String {
    if text.chars().count() <= 80 {
        return text;
    }
    let head: String = text.chars().take(60).collect();
    format!("{head}… ({} characters)", text.chars().count())
}

/// Checks that `value` is finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SimError::invalid(key, value, "must be a finite number > 0"))
    }
}

/// Checks that `value` is finite and not negative.
pub fn non_negative(key: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SimError::invalid(
            key,
            value,
            "must be a finite number >= 0",
        ))
    }
}

/// Checks that `value` is finite.
pub fn finite(key: &str, value: f64) -> Result<(), SimError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SimError::invalid(key, value, "must be a finite number"))
    }
}

#[cfg(test)]
mod cut_tests {
    #[test]
    fn long_values_are_cut_short_ones_kept() {
        assert_eq!(super::cut("1e-19".into()), "1e-19");
        let long = "9".repeat(309);
        let c = super::cut(long);
        assert!(
            c.chars().count() < 90 && c.ends_with("(309 characters)"),
            "{c}"
        );
    }
}
