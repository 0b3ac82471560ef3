//! Figures: estimates over a grid of states, as tables and as plots (plotters).

pub mod delayed_choice;
pub mod plot;
pub mod slit;

use crate::error::{Error, Result};
use serde::Serialize;
use std::path::Path;

/// Writes rows as CSV, or as a JSON array when the file name ends in `.json`.
pub fn write_table<T: Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    let text = if path.extension().is_some_and(|e| e == "json") {
        serde_json::to_string_pretty(rows).expect("rows serialise")
    } else {
        let values: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| serde_json::to_value(r).expect("rows serialise"))
            .collect();
        let Some(serde_json::Value::Object(first)) = values.first() else {
            return std::fs::write(path, "").map_err(io);
        };
        let keys: Vec<&String> = first.keys().collect();
        let mut out = keys
            .iter()
            .map(|k| k.as_str())
            .collect::<Vec<_>>()
            .join(",")
            + "\n";
        for v in &values {
            let cells: Vec<String> = keys
                .iter()
                .map(|k| match &v[k.as_str()] {
                    serde_json::Value::Null => String::new(),
                    serde_json::Value::String(s) => s.clone(),
                    other => other.to_string(),
                })
                .collect();
            out += &(cells.join(",") + "\n");
        }
        out
    };
    std::fs::write(path, text).map_err(io)
}
