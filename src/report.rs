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

/// A number for a text report: `decimals` places while it reads well (from 1e-3 to 1e6 in
/// magnitude, and zero), scientific notation beyond (a cost of 1e60 is not sixty digits),
/// `inf` and `nan` by name.
#[derive(Clone, Copy, Debug)]
pub struct Readable(pub f64, pub usize);

impl std::fmt::Display for Readable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let Readable(x, decimals) = *self;
        // Padded as a whole, so that table columns (`{:>10}`) line up.
        let text = if !x.is_finite() {
            non_finite_name(x).to_string()
        } else if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
            format!("{x:.decimals$}")
        } else {
            format!("{x:.decimals$e}")
        };
        f.pad(&text)
    }
}

#[cfg(test)]
mod tests {
    use super::Readable;

    #[test]
    fn readable_numbers() {
        assert_eq!(Readable(1.94536, 4).to_string(), "1.9454");
        assert_eq!(Readable(0.0, 4).to_string(), "0.0000");
        assert_eq!(Readable(2.5e60, 4).to_string(), "2.5000e60");
        assert_eq!(Readable(-3.0e-7, 3).to_string(), "-3.000e-7");
        assert_eq!(Readable(f64::INFINITY, 4).to_string(), "inf");
        assert_eq!(format!("{:>8}", Readable(1.5, 2)), "    1.50");
    }
}
