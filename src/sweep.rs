//! Parameter sweeps: estimates of J and u over a grid of states for each value of any numeric
//! scenario key, and the slope `du/dx` at `x = 0` whose sign change marks the delayed-choice
//! symmetry breaking (Kappen 2005, Fig. 3: at `nu T = 1`).

use crate::controller::Controller;
use crate::error::{Error, Result};
use crate::exact::SlitProblem;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Half the spacing of the states used for the slope at `x = 0`.
pub const SLOPE_STEP: f64 = 0.1;

/// Returns `source` with the numeric key at the dotted `path` (table keys, array indices:
/// `noise.nu`, `obstacle.1.center.0`) set to `value`.
pub fn set_param(source: &str, path: &str, value: f64) -> Result<String> {
    let mut doc: toml::Table = toml::from_str(source)
        .map_err(|e| Error::Input(format!("the scenario does not parse: {e}")))?;
    let parts: Vec<&str> = path.split('.').collect();
    let missing = || {
        Error::Input(format!(
            "--param {path}: the scenario has no such numeric key"
        ))
    };
    let (last, parents) = parts.split_last().ok_or_else(missing)?;
    let mut node: &mut toml::Value = doc.get_mut(parts[0]).ok_or_else(missing)?;
    for part in &parents[1.min(parents.len())..] {
        node = step(node, part).ok_or_else(missing)?;
    }
    let target = if parents.is_empty() {
        node
    } else {
        step(node, last).ok_or_else(missing)?
    };
    match target {
        toml::Value::Float(_) | toml::Value::Integer(_) => *target = toml::Value::Float(value),
        _ => {
            return Err(Error::Input(format!(
                "--param {path}: the key is not a number"
            )));
        }
    }
    Ok(toml::to_string(&doc).expect("a parsed document serialises"))
}

fn step<'a>(node: &'a mut toml::Value, part: &str) -> Option<&'a mut toml::Value> {
    match node {
        toml::Value::Table(t) => t.get_mut(part),
        toml::Value::Array(a) => part.parse::<usize>().ok().and_then(|i| a.get_mut(i)),
        _ => None,
    }
}

/// One estimate of the sweep.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepRow {
    /// The swept parameter's value.
    pub value: f64,
    /// Position on the (first) actuated axis.
    pub x: f64,
    /// Cost-to-go (`inf` when every rollout died).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub cost_to_go: f64,
    /// Control on the first actuated axis and its standard error.
    pub control: f64,
    /// Standard error of `control`.
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub control_std_error: f64,
    /// Effective sample size.
    pub ess: f64,
    /// Fraction of surviving rollouts.
    pub alive_fraction: f64,
}

/// The slope of the control at `x = 0` for one value.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Slope {
    /// The swept parameter's value.
    pub value: f64,
    /// `(u(h) - u(-h)) / 2h` with `h = SLOPE_STEP`.
    pub slope: f64,
    /// Its standard error (the two estimates taken as independent).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub std_error: f64,
    /// `nu T` for this value, when the scenario has a wall (`T`: time to it).
    pub nu_t: Option<f64>,
    /// The delayed-choice law's slope over the same states, `(tanh(h/(nu T))/h - 1)/T`
    /// (`-> (1/(nu T) - 1)/T` as `h -> 0`), when the scenario has a wall and no end cost.
    pub theory: Option<f64>,
}

/// The whole sweep.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    /// The dotted key swept.
    pub param: String,
    /// Time of the states (s).
    pub time: f64,
    /// One row per value and state.
    pub rows: Vec<SweepRow>,
    /// The slope at `x = 0` per value.
    pub slopes: Vec<Slope>,
    /// The value at which the slope changes sign (linear interpolation), if it does.
    pub sign_change: Option<f64>,
    /// `nu T` at the sign change (the theory says 1), when the scenario has a wall.
    pub sign_change_nu_t: Option<f64>,
}

/// The estimates of one value of the swept parameter: a sweep's unit of work (a sharded
/// sweep's item).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepPoint {
    /// One row per state.
    pub rows: Vec<SweepRow>,
    /// The slope at `x = 0`.
    pub slope: Slope,
}

/// What a sweep estimates at each value: the scenario's source and file (for its relative
/// paths), the dotted key, the states on the first actuated axis at `time`, and the sample
/// count and seed overriding the scenario's.
#[derive(Clone, Debug)]
pub struct SweepSpec<'a> {
    /// The scenario's TOML.
    pub source: &'a str,
    /// Its file.
    pub file: &'a Path,
    /// The dotted key swept.
    pub param: &'a str,
    /// Positions on the first actuated axis.
    pub states: &'a [f64],
    /// Time of the states (s).
    pub time: f64,
    /// Rollouts per estimate, if not the scenario's.
    pub samples: Option<usize>,
    /// Seed, if not the scenario's.
    pub seed: Option<u64>,
}

/// Runs the sweep. The states lie on the first actuated axis; the other axes sit where the
/// drift carries the start by `time`. `progress(done, total)` is called after each value.
pub fn sweep(
    spec: &SweepSpec,
    values: &[f64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Sweep> {
    let mut points = Vec::with_capacity(values.len());
    for (i, &value) in values.iter().enumerate() {
        points.push(sweep_point(spec, value)?);
        progress(i + 1, values.len());
    }
    Ok(assemble(spec.param, spec.time, points))
}

/// The estimates at one value (each value's estimates use the same streams whatever other
/// values are swept, so a sweep can be split by value exactly).
pub fn sweep_point(spec: &SweepSpec, value: f64) -> Result<SweepPoint> {
    let scenario = Scenario::parse(&set_param(spec.source, spec.param, value)?, spec.file)?;
    let time = spec.time;
    let (plant, start) = scenario.point_mass()?;
    let axis = plant.actuated()[0];
    let mut settings = scenario.settings.clone();
    if let Some(n) = spec.samples {
        settings.samples = n;
    }
    if let Some(s) = spec.seed {
        settings.seed = s;
    }
    let controller = Controller::new(scenario.point_mass_problem()?, settings)?;
    let drift = plant.drift();
    let at = |x: f64| {
        let mut p = [0.0; 3];
        for (k, v) in p.iter_mut().enumerate() {
            *v = if k == axis {
                x
            } else {
                start[k] + drift[k] * time
            };
        }
        plant.state_at(p)
    };
    let estimate = |x: f64| controller.estimate(&at(x), time).map(|o| o.estimate);
    let mut rows = Vec::with_capacity(spec.states.len());
    for &x in spec.states {
        let e = estimate(x)?;
        rows.push(SweepRow {
            value,
            x,
            cost_to_go: e.cost_to_go,
            control: e.control[0],
            control_std_error: e.control_std_error[0],
            ess: e.ess,
            alive_fraction: e.alive_fraction,
        });
    }
    let (up, down) = (estimate(SLOPE_STEP)?, estimate(-SLOPE_STEP)?);
    let slope = (up.control[0] - down.control[0]) / (2.0 * SLOPE_STEP);
    let std_error = up.control_std_error[0].hypot(down.control_std_error[0]) / (2.0 * SLOPE_STEP);
    let slit = SlitProblem::of(&scenario);
    let to_wall = slit.as_ref().and_then(|s| {
        let (at_wall, _) = s.wall.as_ref()?;
        let t = (at_wall - (start[s.forward] + drift[s.forward] * time)) / s.speed;
        (t > 0.0).then_some((t, s))
    });
    let nu_t = to_wall.map(|(t, s)| s.nu * t);
    // The law's own difference quotient over the same states, so that the comparison
    // carries no finite-difference error.
    let h = SLOPE_STEP;
    let theory = to_wall
        .filter(|(_, s)| s.weight == 0.0)
        .map(|(t, s)| ((h / (s.nu * t)).tanh() / h - 1.0) / t);
    Ok(SweepPoint {
        rows,
        slope: Slope {
            value,
            slope,
            std_error,
            nu_t,
            theory,
        },
    })
}

/// The sweep of its points, in the order of the values: the rows, the slopes and where the
/// slope changes sign.
pub fn assemble(param: &str, time: f64, points: Vec<SweepPoint>) -> Sweep {
    let mut rows = Vec::new();
    let mut slopes = Vec::with_capacity(points.len());
    for p in points {
        rows.extend(p.rows);
        slopes.push(p.slope);
    }
    let crossing = slopes
        .windows(2)
        .find(|w| w[0].slope.signum() != w[1].slope.signum());
    let interpolate = |a: f64, b: f64, w: &[Slope]| {
        let f = w[0].slope / (w[0].slope - w[1].slope);
        a + f * (b - a)
    };
    let sign_change = crossing.map(|w| interpolate(w[0].value, w[1].value, w));
    let sign_change_nu_t = crossing.and_then(|w| Some(interpolate(w[0].nu_t?, w[1].nu_t?, w)));
    Sweep {
        param: param.to_string(),
        time,
        rows,
        slopes,
        sign_change,
        sign_change_nu_t,
    }
}
