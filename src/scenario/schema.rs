//! The TOML schema of a scenario file, as written (see `SCENARIO_FORMAT.md` in the docs).
//! Every table rejects unknown keys; values keep their spans so that range errors can name
//! their line.

use serde::Deserialize;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: Spanned<String>,
    #[serde(default)]
    pub description: Option<String>,
    pub plant: Spanned<RawPlant>,
    pub noise: Spanned<RawNoise>,
    pub task: Spanned<RawTask>,
    #[serde(default)]
    pub obstacle: Vec<Spanned<RawShape>>,
    #[serde(default)]
    pub potential: Vec<Spanned<RawShape>>,
    #[serde(default)]
    pub object: Vec<Spanned<RawObject>>,
    #[serde(default)]
    pub controller: Option<Spanned<RawController>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlant {
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    pub radius: Option<Spanned<f64>>,
    pub mass: Option<Spanned<f64>>,
    pub control: Option<Spanned<String>>,
    pub actuated: Option<Spanned<Vec<String>>>,
    pub drift: Option<Spanned<Vec<f64>>>,
    pub start: Option<Spanned<toml::Value>>,
    // Keys of a point mass that pushes objects.
    pub half_height: Option<Spanned<f64>>,
    pub friction: Option<Spanned<f64>>,
    pub restitution: Option<Spanned<f64>>,
    pub damping: Option<Spanned<f64>>,
    // A point mass's drive limits: per actuated axis, for its control mode.
    pub max_force: Option<Spanned<toml::Value>>,
    pub max_speed: Option<Spanned<toml::Value>>,
    // Keys of `type = "urdf"`.
    pub urdf: Option<Spanned<String>>,
    pub package_paths: Option<Spanned<Vec<String>>>,
    pub fixed_base: Option<Spanned<bool>>,
    pub gravity: Option<Spanned<Vec<f64>>>,
    pub gravity_compensation: Option<Spanned<bool>>,
    pub dynamics: Option<Spanned<String>>,
    pub simulator: Option<Spanned<String>>,
    pub self_collision: Option<Spanned<String>>,
    pub self_collision_ignore: Option<Spanned<Vec<Vec<String>>>>,
    pub srdf: Option<Spanned<toml::Value>>,
    pub locked: Option<Spanned<Vec<String>>>,
    pub joint_limits: Option<Spanned<toml::Value>>,
    pub hull_vertices: Option<Spanned<toml::Value>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    pub nu: Spanned<toml::Value>,
    pub lambda: Option<Spanned<f64>>,
    #[serde(rename = "R")]
    pub r: Option<Spanned<toml::Value>>,
    /// The true plant's noise as a share of `nu` (1: the paper's plant; 0: deterministic).
    pub plant: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTask {
    pub duration: Spanned<f64>,
    pub dt: Spanned<f64>,
    pub terminal_cost: Option<Spanned<RawCost>>,
    #[serde(default)]
    pub running_cost: Vec<Spanned<RawCost>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCost {
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    pub axes: Option<Spanned<Vec<String>>>,
    pub target: Option<Spanned<Vec<f64>>>,
    pub weight: Option<Spanned<f64>>,
    pub link: Option<Spanned<String>>,
    pub orientation: Option<Spanned<Vec<f64>>>,
    pub orientation_weight: Option<Spanned<f64>>,
    /// `object` and `behind` costs: the object's name.
    pub object: Option<Spanned<String>>,
    /// `behind` costs: the spot's distance behind the object's centre.
    pub offset: Option<Spanned<f64>>,
}

/// A free body (`[[object]]`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawObject {
    pub name: Spanned<String>,
    pub shape: Spanned<String>,
    pub radius: Option<Spanned<f64>>,
    pub half_height: Option<Spanned<f64>>,
    pub half_extents: Option<Spanned<Vec<f64>>>,
    pub mesh: Option<Spanned<String>>,
    pub scale: Option<Spanned<Vec<f64>>>,
    pub mass: Option<Spanned<f64>>,
    pub friction: Option<Spanned<f64>>,
    pub restitution: Option<Spanned<f64>>,
    pub damping: Option<Spanned<f64>>,
    pub angular_damping: Option<Spanned<f64>>,
    pub height: Option<Spanned<f64>>,
    pub motion: Option<Spanned<String>>,
    pub start: Option<Spanned<toml::Value>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawShape {
    pub shape: Spanned<String>,
    pub center: Spanned<Vec<f64>>,
    pub half_extents: Option<Spanned<Vec<f64>>>,
    pub radius: Option<Spanned<f64>>,
    pub half_height: Option<Spanned<f64>>,
    pub axis: Option<Spanned<String>>,
    /// Only for `[[potential]]`: cost per second inside.
    pub rate: Option<Spanned<f64>>,
    /// Only for `[[obstacle]]`: the distance (m) rollouts keep from it; the plant itself dies
    /// on contact.
    pub clearance: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawController {
    pub samples: Option<Spanned<i64>>,
    pub sampler: Option<Spanned<String>>,
    pub horizon: Option<Spanned<f64>>,
    pub control_window: Option<Spanned<f64>>,
    pub target_ess: Option<Spanned<f64>>,
    pub iterations: Option<Spanned<i64>>,
    pub deadline_ms: Option<Spanned<f64>>,
    pub warmup_ms: Option<Spanned<f64>>,
    pub seed: Option<Spanned<i64>>,
}
