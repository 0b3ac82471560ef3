//! Fig. 2 of the paper: the cost-to-go `J(x, 0)` of a slit scenario against the lateral
//! position, exact (where a closed form exists), Laplace, Laplace-guided and naive Monte Carlo.

use super::plot::{Mark, PALETTE, Panel, Series};
use crate::controller::Controller;
use crate::error::{Error, Result};
use crate::exact::SlitProblem;
use crate::sampler::SamplerKind;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// One row of the table: one start position.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SlitRow {
    /// Lateral start position (the actuated axis).
    pub x: f64,
    /// The closed form, if the scenario has one.
    pub exact: Option<f64>,
    /// The Laplace approximation `-lambda log sum exp(-S/lambda)` (`inf`: no mode found).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub laplace: f64,
    /// Laplace-guided Monte Carlo estimate of J and its standard error.
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub laplace_mc: f64,
    /// Standard error of `laplace_mc`.
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub laplace_mc_std_error: f64,
    /// Naive (uncontrolled-diffusion) Monte Carlo estimate (`inf` when every rollout died).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub naive_mc: f64,
    /// Fraction of the naive rollouts that survived.
    pub naive_alive_fraction: f64,
}

/// Estimates at `xs` along the scenario's (first) actuated axis, the other coordinates at the
/// scenario's start, at time 0. `progress(done, total)` is called after each point.
pub fn table(
    scenario: &Scenario,
    samples: usize,
    xs: &[f64],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<SlitRow>> {
    let (plant, start) = scenario.point_mass()?;
    let axis = plant.actuated()[0];
    let exact = SlitProblem::of(scenario);
    let controller = |sampler| -> Result<Controller<_>> {
        let mut settings = scenario.settings.clone();
        settings.samples = samples;
        settings.sampler = sampler;
        Controller::new(scenario.point_mass_problem()?, settings)
    };
    let guided = controller(SamplerKind::Laplace)?;
    let naive = controller(SamplerKind::Naive)?;
    let mut rows = Vec::with_capacity(xs.len());
    for (i, &x) in xs.iter().enumerate() {
        let mut position = start;
        position[axis] = x;
        let state = plant.state_at(position);
        let g = guided.estimate(&state, 0.0)?;
        let n = naive.estimate(&state, 0.0)?.estimate;
        let laplace = g
            .laplace
            .as_ref()
            .ok_or_else(|| Error::Input("the laplace sampler reported no modes".into()))?;
        rows.push(SlitRow {
            x,
            exact: exact
                .as_ref()
                .map(|e| e.cost_to_go(x, position[e.forward], 0.0)),
            laplace: laplace.cost_to_go,
            laplace_mc: g.estimate.cost_to_go,
            laplace_mc_std_error: g.estimate.std_error,
            naive_mc: n.cost_to_go,
            naive_alive_fraction: n.alive_fraction,
        });
        progress(i + 1, xs.len());
    }
    Ok(rows)
}

/// The figure of a scenario's table.
pub fn panel(scenario_name: &str, samples: usize, rows: &[SlitRow]) -> Panel {
    let line = |name: &str, points: Vec<(f64, f64)>, mark, color| Series {
        name: name.into(),
        points,
        mark,
        color,
    };
    let mut series = Vec::new();
    if rows.iter().all(|r| r.exact.is_some()) {
        series.push(line(
            "exact",
            rows.iter().map(|r| (r.x, r.exact.unwrap())).collect(),
            Mark::Line,
            PALETTE[0],
        ));
    }
    series.push(line(
        "Laplace",
        rows.iter().map(|r| (r.x, r.laplace)).collect(),
        Mark::Line,
        PALETTE[1],
    ));
    series.push(line(
        &format!("Laplace-guided MC, N = {samples}"),
        rows.iter().map(|r| (r.x, r.laplace_mc)).collect(),
        Mark::Dots,
        PALETTE[2],
    ));
    // Frame the exact and Laplace curves; naive estimates far above are counted, not drawn.
    let framed = rows
        .iter()
        .flat_map(|r| [r.exact.unwrap_or(r.laplace), r.laplace])
        .filter(|v| v.is_finite());
    let (lo, hi) = framed.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let y_range = lo
        .is_finite()
        .then_some((lo - 0.2 * (hi - lo), hi + 1.2 * (hi - lo)));
    let top = y_range.map_or(f64::INFINITY, |r| r.1);
    let dead = rows.iter().filter(|r| !r.naive_mc.is_finite()).count();
    let above = rows
        .iter()
        .filter(|r| r.naive_mc.is_finite() && r.naive_mc > top)
        .count();
    series.push(line(
        &format!("naive MC, N = {samples}: {dead} of {} points all rollouts died, {above} above the frame", rows.len()),
        rows.iter().filter(|r| r.naive_mc <= top).map(|r| (r.x, r.naive_mc)).collect(),
        Mark::Dots,
        PALETTE[3],
    ));
    Panel {
        y_range,
        title: format!("{scenario_name}: J(x, 0)"),
        x_label: "x (start position on the actuated axis)".into(),
        y_label: "J = -lambda log psi".into(),
        series,
    }
}
