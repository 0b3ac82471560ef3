//! Scenario files: parsing, validation and building the control problem.
//!
//! The format is the project's contract (`SCENARIO_FORMAT.md`). Unknown keys and values out of
//! range are errors that name the key and its line.

mod arm;
mod objects;
pub mod overrides;
mod schema;
mod start;
mod validate;

pub use start::{Ring, StartDraw};
pub use validate::{PlantSpec, ProblemTask, Scenario};

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::load_with(path, &[])
    }

    /// Reads and validates a scenario file; `package_paths` are searched for a URDF's
    /// `package://` meshes before the scenario's own `plant.package_paths`.
    pub fn load_with(path: impl AsRef<Path>, package_paths: &[PathBuf]) -> Result<Self> {
        Self::load_overridden(path, package_paths, &[])
    }

    /// [`Scenario::load_with`] with scenario keys set as [`overrides::apply`] sets them
    /// (`pathint run --set KEY=VALUE`).
    pub fn load_overridden(
        path: impl AsRef<Path>,
        package_paths: &[PathBuf],
        sets: &[(String, String)],
    ) -> Result<Self> {
        let path = path.as_ref();
        let source = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let source = overrides::apply(&source, sets)
            .map_err(|e| Error::input(format!("{}: {e}", path.display())))?;
        Self::parse_with(&source, path, package_paths).map_err(|e| match e {
            Error::Input(msg) if !sets.is_empty() => Error::Input(format!(
                "{msg}\n(with --set: the lines are those of the file as --set rewrote it)"
            )),
            e => e,
        })
    }

    /// Validates scenario text; `path` names it in errors and anchors relative paths.
    pub fn parse(source: &str, path: &Path) -> Result<Self> {
        Self::parse_with(source, path, &[])
    }

    /// [`Scenario::parse`] with extra package folders (see [`Scenario::load_with`]).
    pub fn parse_with(source: &str, path: &Path, package_paths: &[PathBuf]) -> Result<Self> {
        let raw: schema::RawScenario = toml::from_str(source).map_err(|e| {
            Error::input(format!("{}: {}", path.display(), e.to_string().trim_end()))
        })?;
        validate::Context {
            source,
            path,
            package_paths,
            inputs: Default::default(),
        }
        .scenario(raw)
    }
}
