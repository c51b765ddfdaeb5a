//! Non-finite numbers in JSON, which has none: written as the strings `"inf"`, `"-inf"` and
//! `"NaN"` (the way the text output prints them) instead of serde_json's `null`, and read back
//! from those strings, from numbers, and from `null` (as NaN). Use [`value`] for a number in a
//! `serde_json::Value`, or `#[serde(with = "mmnarx::json_float")]` on an `f64` field.
//!
//! ```
//! #[derive(serde::Serialize, serde::Deserialize)]
//! struct Score {
//!     #[serde(with = "mmnarx::json_float")]
//!     kappa: f64,
//! }
//! let text = serde_json::to_string(&Score { kappa: f64::NEG_INFINITY })?;
//! assert_eq!(text, r#"{"kappa":"-inf"}"#);
//! let back: Score = serde_json::from_str(&text)?;
//! assert_eq!(back.kappa, f64::NEG_INFINITY);
//! let old: Score = serde_json::from_str(r#"{"kappa":null}"#)?;
//! assert!(old.kappa.is_nan());
//! # Ok::<(), serde_json::Error>(())
//! ```

use serde::{Deserialize, Deserializer, Serializer};

/// The string standing for a non-finite `v` (`None` for a finite one).
fn name(v: f64) -> Option<&'static str> {
    match v {
        f64::INFINITY => Some("inf"),
        f64::NEG_INFINITY => Some("-inf"),
        _ if v.is_nan() => Some("NaN"),
        _ => None,
    }
}

/// `v` as a JSON value: a number, or its string when it is not finite.
///
/// ```
/// use mmnarx::json_float::value;
/// assert_eq!(value(0.5), serde_json::json!(0.5));
/// assert_eq!(value(f64::INFINITY), serde_json::json!("inf"));
/// ```
pub fn value(v: f64) -> serde_json::Value {
    match name(v) {
        Some(text) => text.into(),
        None => v.into(),
    }
}

/// Serializes `v` as a number, or its string when it is not finite.
pub fn serialize<S: Serializer>(v: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    match name(*v) {
        Some(text) => serializer.serialize_str(text),
        None => serializer.serialize_f64(*v),
    }
}

/// Serializes every element of `v` as [`serialize`] does (for
/// `#[serde(serialize_with = "mmnarx::json_float::serialize_all")]` on a `Vec<f64>`).
///
/// ```
/// #[derive(serde::Serialize)]
/// struct R {
///     #[serde(serialize_with = "mmnarx::json_float::serialize_all")]
///     r: Vec<f64>,
/// }
/// let text = serde_json::to_string(&R { r: vec![1.0, f64::NAN] })?;
/// assert_eq!(text, r#"{"r":[1.0,"NaN"]}"#);
/// # Ok::<(), serde_json::Error>(())
/// ```
pub fn serialize_all<S: Serializer>(v: &[f64], serializer: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = serializer.serialize_seq(Some(v.len()))?;
    for x in v {
        seq.serialize_element(&value(*x))?;
    }
    seq.end()
}

/// Reads a number, `"inf"`, `"-inf"`, `"NaN"`, or `null` (NaN).
pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Written {
        Number(f64),
        Text(String),
        Null(()),
    }
    match Written::deserialize(deserializer)? {
        Written::Number(v) => Ok(v),
        Written::Null(()) => Ok(f64::NAN),
        Written::Text(text) => match text.as_str() {
            "inf" => Ok(f64::INFINITY),
            "-inf" => Ok(f64::NEG_INFINITY),
            "NaN" => Ok(f64::NAN),
            _ => Err(serde::de::Error::custom(format!(
                "'{}' is not a number (non-finite ones are \"inf\", \"-inf\", \"NaN\")",
                crate::text::excerpt(&text)
            ))),
        },
    }
}
