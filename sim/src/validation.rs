//! Validation errors shared by every section of a scenario and every truth model: a leaf
//! module (it imports nothing of this crate), so that the scenario parser, the error models,
//! the constellation and the receivers can all use it without importing each other.

/// An invalid model parameter (configuration error), naming the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {field} = {value}: must be {requirement}")]
pub struct ParamError {
    /// Field name as it appears in the scenario file.
    pub field: &'static str,
    /// The offending value.
    pub value: f64,
    /// What the value must satisfy.
    pub requirement: &'static str,
}

/// Check `value > 0` and finite.
pub fn positive(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError { field, value, requirement: "finite and > 0" })
    }
}

/// Check `value >= 0` and finite.
pub fn non_negative(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ParamError { field, value, requirement: "finite and >= 0" })
    }
}

/// Check `value` finite.
pub fn finite(field: &'static str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ParamError { field, value, requirement: "finite" })
    }
}

/// A validation failure inside one section, before the file and line are known.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldError {
    /// Field path relative to the section, e.g. `tau_s`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl FieldError {
    /// New error for `field`.
    pub fn new(field: impl Into<String>, message: String) -> Self {
        Self { field: field.into(), message }
    }

    /// The same error with `prefix.` in front of the field path.
    pub fn prefixed(mut self, prefix: &str) -> Self {
        if !prefix.is_empty() {
            self.field = format!("{prefix}.{}", self.field);
        }
        self
    }
}

impl From<ParamError> for FieldError {
    fn from(e: ParamError) -> Self {
        Self { field: e.field.to_string(), message: format!("{} must be {}", e.value, e.requirement) }
    }
}
