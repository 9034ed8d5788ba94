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

/// Check `lo <= value <= hi` (finite): a parameter's physical range, `requirement` written
/// as it should read in the error (e.g. `"in [0, 100] m"`).
pub fn in_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    requirement: &'static str,
) -> Result<f64, ParamError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(ParamError { field, value, requirement })
    }
}

/// Deserialize exactly `N` numbers (`#[serde(deserialize_with = ...)]`): toml fills a
/// fixed-size array from the first `N` elements and silently drops the rest, so a 5-element
/// `klobuchar_alpha` or a 4-element lever arm would pass.
pub fn exact_array<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v: Vec<f64> = serde::Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| serde::de::Error::custom(format!("expected exactly {N} numbers, found {n}")))
}

/// [`exact_array`] for an optional key (with `#[serde(default)]`).
pub fn exact_array_opt<'de, D: serde::Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[f64; N]>, D::Error> {
    exact_array(d).map(Some)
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
        Self { field: e.field.to_string(), message: format!("{} must be {}", short(e.value), e.requirement) }
    }
}

/// A value as a user reads it in a one-line error: `1e-300`, not 300 digits.
pub(crate) fn short(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_print_extreme_values_short() {
        let e = FieldError::from(in_range("grid_step_s", 1e-300, 1.0, 600.0, "in [1, 600] s").unwrap_err());
        assert_eq!(e.message, "1e-300 must be in [1, 600] s");
        let e = FieldError::from(in_range("tau_s", 1e300, 60.0, 604_800.0, "in [60, 604800] s").unwrap_err());
        assert_eq!(e.message, "1e300 must be in [60, 604800] s");
        let e = FieldError::from(in_range("tau_s", -5.0, 60.0, 604_800.0, "in [60, 604800] s").unwrap_err());
        assert_eq!(e.message, "-5 must be in [60, 604800] s");
    }
}
