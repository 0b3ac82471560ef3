//! JSON helpers. JSON has no infinity: non-finite numbers are written as the strings
//! `"inf"`, `"-inf"` (and `"nan"`, which the estimator never produces).

use serde::Serializer;

/// Serialises a number, or its name if it is not finite (a `serialize_with` helper).
pub fn finite_or_string<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.serialize_f64(*x)
    } else {
        s.serialize_str(non_finite_name(*x))
    }
}

/// [`finite_or_string`] for every element of a slice.
pub fn finite_or_string_vec<S: Serializer>(xs: &[f64], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    let mut seq = s.serialize_seq(Some(xs.len()))?;
    for x in xs {
        if x.is_finite() {
            seq.serialize_element(x)?;
        } else {
            seq.serialize_element(non_finite_name(*x))?;
        }
    }
    seq.end()
}

fn non_finite_name(x: f64) -> &'static str {
    if x.is_nan() {
        "nan"
    } else if x > 0.0 {
        "inf"
    } else {
        "-inf"
    }
}

/// An optional number, non-finite values as strings (see [`finite_or_string`]).
pub fn finite_or_string_option<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(v) => finite_or_string(v, s),
        None => s.serialize_none(),
    }
}
