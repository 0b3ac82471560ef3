//! `--set KEY=VALUE`: a scenario key overridden from the command line, as if the file said it.

use crate::error::{Error, Result};

/// `source` with each `(key, value)` set: `key` is a dotted path of tables (`noise.lambda`,
/// `controller.samples`, `task.terminal_cost.weight`), created where the file has none;
/// `value` is TOML (`0.5`, `true`, `[1, 2]`, `{ x = 1 }`, `"torque"`), or a bare word taken as
/// a string (`plant.control=torque`). An array of tables (`[[obstacle]]`) is not reachable
/// by a dotted key, and a key that runs into a value that is not a table is refused, naming
/// it.
pub fn apply(source: &str, sets: &[(String, String)]) -> Result<String> {
    if sets.is_empty() {
        return Ok(source.to_string());
    }
    let mut table: toml::Table = source
        .parse()
        .map_err(|e: toml::de::Error| Error::input(e.to_string().trim_end().to_string()))?;
    for (key, value) in sets {
        let parts: Vec<&str> = key.split('.').map(str::trim).collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(Error::input(format!(
                "--set {key}: a key is names joined by dots, e.g. noise.lambda"
            )));
        }
        let value = parse_value(value);
        let (last, path) = parts.split_last().expect("at least one part");
        let mut at = &mut table;
        let mut walked = String::new();
        for part in path {
            if !walked.is_empty() {
                walked.push('.');
            }
            walked.push_str(part);
            let entry = at
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            at = match entry {
                toml::Value::Table(t) => t,
                other => {
                    return Err(Error::input(format!(
                        "--set {key}: `{walked}` is {}, not a table",
                        kind(other)
                    )));
                }
            };
        }
        at.insert(last.to_string(), value);
    }
    toml::to_string(&table).map_err(|e| Error::input(format!("--set: {e}")))
}

/// A TOML value, or the text itself as a string when it is not one.
fn parse_value(text: &str) -> toml::Value {
    let text = text.trim();
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

fn kind(value: &toml::Value) -> &'static str {
    match value {
        toml::Value::Array(_) => "an array (of tables, e.g. [[obstacle]]: edit the file)",
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) | toml::Value::Float(_) => "a number",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a date",
        toml::Value::Table(_) => "a table",
    }
}

#[cfg(test)]
mod tests {
    use super::apply;

    fn set(source: &str, sets: &[(&str, &str)]) -> crate::error::Result<toml::Table> {
        let sets: Vec<(String, String)> = sets
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Ok(apply(source, &sets)?.parse().unwrap())
    }

    #[test]
    fn a_set_key_replaces_or_adds_what_the_file_says() {
        let source = "name = \"a\"\n[noise]\nnu = 1.0\nlambda = 0.1\n";
        let t = set(
            source,
            &[
                ("noise.lambda", "0.5"),
                ("controller.samples", "64"),
                ("plant.control", "torque"),
                (
                    "task.terminal_cost",
                    "{ type = \"quadratic\", weight = 2.0 }",
                ),
            ],
        )
        .unwrap();
        assert_eq!(t["noise"]["lambda"].as_float(), Some(0.5));
        assert_eq!(t["noise"]["nu"].as_float(), Some(1.0));
        assert_eq!(t["controller"]["samples"].as_integer(), Some(64));
        assert_eq!(t["plant"]["control"].as_str(), Some("torque"));
        assert_eq!(t["task"]["terminal_cost"]["weight"].as_float(), Some(2.0));
    }

    #[test]
    fn a_key_through_a_value_or_an_array_of_tables_is_refused_by_name() {
        let source = "name = \"a\"\n[[obstacle]]\nshape = \"ball\"\n";
        let e = set(source, &[("obstacle.radius", "1")]).unwrap_err();
        assert!(e.to_string().contains("`obstacle` is an array"), "{e}");
        let e = set(source, &[("name.first", "1")]).unwrap_err();
        assert!(e.to_string().contains("`name` is a string"), "{e}");
        let e = set(source, &[("noise..nu", "1")]).unwrap_err();
        assert!(e.to_string().contains("names joined by dots"), "{e}");
    }
}
