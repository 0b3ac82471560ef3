//! JSON helpers. JSON has no infinity: non-finite numbers are written as the strings
//! `"inf"`, `"-inf"` (and `"nan"`, which the estimator never produces), and read back from
//! them (a sharded study's partial results are read by `pathint merge`).

use serde::{Deserialize, Deserializer, Serializer};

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

/// A number as [`finite_or_string`] wrote it.
#[derive(Deserialize)]
#[serde(untagged)]
enum NumberOrName {
    Number(f64),
    Name(String),
}

impl NumberOrName {
    fn value<E: serde::de::Error>(self) -> Result<f64, E> {
        match self {
            Self::Number(x) => Ok(x),
            Self::Name(name) => match name.as_str() {
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                "nan" => Ok(f64::NAN),
                other => Err(E::custom(format!(
                    "expected a number, \"inf\", \"-inf\" or \"nan\", got \"{other}\""
                ))),
            },
        }
    }
}

/// Reads what [`finite_or_string`] wrote (a `deserialize_with` helper).
pub fn number_or_name<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    NumberOrName::deserialize(d)?.value()
}

/// Reads what [`finite_or_string_vec`] wrote.
pub fn number_or_name_vec<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Vec::<NumberOrName>::deserialize(d)?
        .into_iter()
        .map(NumberOrName::value)
        .collect()
}

/// [`finite_or_string_vec`] for rows of numbers.
pub fn finite_or_string_rows<S: Serializer>(rows: &[Vec<f64>], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeSeq;
    #[derive(serde::Serialize)]
    struct Row<'a>(#[serde(serialize_with = "finite_or_string_vec")] &'a [f64]);
    let mut seq = s.serialize_seq(Some(rows.len()))?;
    for row in rows {
        seq.serialize_element(&Row(row))?;
    }
    seq.end()
}

/// Reads what [`finite_or_string_rows`] wrote.
pub fn number_or_name_rows<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<f64>>, D::Error> {
    #[derive(Deserialize)]
    struct Row(#[serde(deserialize_with = "number_or_name_vec")] Vec<f64>);
    Ok(Vec::<Row>::deserialize(d)?
        .into_iter()
        .map(|r| r.0)
        .collect())
}

/// Reads what [`finite_or_string_option`] wrote.
pub fn number_or_name_option<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    Option::<NumberOrName>::deserialize(d)?
        .map(NumberOrName::value)
        .transpose()
}

/// Reads a field that is absent for `None` and `null` for `Some(None)` (with
/// `#[serde(default)]`: serde alone reads `null` as `None`).
pub fn present_option<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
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
    fn non_finite_numbers_are_read_back_as_written() {
        #[derive(serde::Serialize, serde::Deserialize)]
        struct Row {
            #[serde(
                serialize_with = "super::finite_or_string",
                deserialize_with = "super::number_or_name"
            )]
            x: f64,
            #[serde(
                serialize_with = "super::finite_or_string_vec",
                deserialize_with = "super::number_or_name_vec"
            )]
            xs: Vec<f64>,
        }
        let row = Row {
            x: f64::NEG_INFINITY,
            xs: vec![0.1 + 0.2, f64::INFINITY, 1e-300, f64::NAN],
        };
        let text = serde_json::to_string(&row).unwrap();
        let back: Row = serde_json::from_str(&text).unwrap();
        assert_eq!(back.x, f64::NEG_INFINITY);
        assert_eq!(back.xs[0].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(back.xs[1], f64::INFINITY);
        assert_eq!(back.xs[2].to_bits(), 1e-300f64.to_bits());
        assert!(back.xs[3].is_nan());
        assert!(serde_json::from_str::<Row>(r#"{"x":"many","xs":[]}"#).is_err());
    }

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
