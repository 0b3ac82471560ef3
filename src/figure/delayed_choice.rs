//! Fig. 3 of the paper: the delayed choice. Trajectories (top) and controls (bottom) of the
//! path-integral controller (left) and the deterministic controller (right) on the same plant
//! noise; and `J(x)` for several times to the wall, whose single minimum splits in two at
//! `nu T = 1`.

use super::plot::{Mark, PALETTE, Panel, Series};
use crate::controller::Controller;
use crate::episode::{EpisodeReport, run_episode};
use crate::error::{Error, Result};
use crate::exact::SlitProblem;
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// Runs `episodes` episodes of both controllers on the same noise; returns
/// `(stochastic, deterministic)` reports.
pub fn paired_episodes(
    scenario: &Scenario,
    episodes: usize,
    samples: usize,
) -> Result<(Vec<EpisodeReport>, Vec<EpisodeReport>)> {
    let start = scenario.start_state(None);
    let run = |deterministic: bool| -> Result<Vec<EpisodeReport>> {
        let mut settings = scenario.settings.clone();
        settings.samples = samples;
        if deterministic {
            settings.sampler = crate::sampler::SamplerKind::Deterministic;
        }
        let mut c = Controller::new(scenario.point_mass_problem()?, settings)?;
        (0..episodes)
            .map(|e| run_episode(&mut c, &start, e as u64, None))
            .collect()
    };
    Ok((run(false)?, run(true)?))
}

/// The four panels of Fig. 3 from paired episodes.
pub fn trajectory_panels(
    scenario: &Scenario,
    stochastic: &[EpisodeReport],
    deterministic: &[EpisodeReport],
) -> Vec<Panel> {
    let Ok((plant, _)) = scenario.point_mass() else {
        return Vec::new();
    };
    let axis = plant.actuated()[0];
    let dt = scenario.dt;
    let openings = SlitProblem::of(scenario).and_then(|s| {
        let (at, openings) = s.wall?;
        let t1 = (at - scenario.start_state(None).q[s.forward]) / s.speed;
        Some(
            openings
                .iter()
                .flat_map(|(a, b)| [(t1, *a), (t1, *b)])
                .collect::<Vec<_>>(),
        )
    });
    let paths = |reports: &[EpisodeReport], control: bool| -> Vec<Series> {
        let mut series: Vec<Series> = reports
            .iter()
            .enumerate()
            .map(|(i, e)| Series {
                name: format!("episode {i}{}", if e.survived { "" } else { " (killed)" }),
                points: if control {
                    e.controls
                        .iter()
                        .enumerate()
                        .map(|(k, u)| (k as f64 * dt, u[0]))
                        .collect()
                } else {
                    e.states
                        .iter()
                        .enumerate()
                        .map(|(k, s)| (k as f64 * dt, s.q[axis]))
                        .collect()
                },
                mark: Mark::Line,
                color: PALETTE[1 + i % (PALETTE.len() - 1)],
            })
            .collect();
        if let (false, Some(edges)) = (control, &openings) {
            series.push(Series {
                name: "opening edges".into(),
                points: edges.clone(),
                mark: Mark::Dots,
                color: PALETTE[0],
            });
        }
        series
    };
    let panel = |title: &str, y: &str, series| Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y.into(),
        series,
        y_range: None,
    };
    vec![
        panel(
            "path-integral control: trajectories",
            "x",
            paths(stochastic, false),
        ),
        panel(
            "deterministic control: trajectories",
            "x",
            paths(deterministic, false),
        ),
        panel("path-integral control: u", "u", paths(stochastic, true)),
        panel("deterministic control: u", "u", paths(deterministic, true)),
    ]
}

/// One time to the wall's curves of the symmetry figure, over the figure's x grid: a sharded
/// figure's item.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SymmetryCurve {
    /// `nu T`.
    pub nu_t: f64,
    /// The closed form's `J(x, T) - J(0, T)` at each x.
    pub closed_form: Vec<f64>,
    /// Monte Carlo's, `N` rollouts per estimate (`inf` where every rollout died).
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    pub monte_carlo: Vec<f64>,
}

/// The curves of `J(x, T) - J(0, T)` for each time to the wall `T` (each checked before any
/// sampling): the closed form and Monte Carlo with `samples` rollouts. Each `T`'s estimates
/// use the same streams whatever other times are drawn, so the figure can be split by `T`.
pub fn symmetry_curves(
    scenario: &Scenario,
    times_to_wall: &[f64],
    xs: &[f64],
    samples: usize,
) -> Result<Vec<SymmetryCurve>> {
    let slit = SlitProblem::of(scenario).ok_or_else(|| {
        Error::Input("figure symmetry needs a slit scenario (one actuated axis, constant forward speed, one wall)".into())
    })?;
    let (at, _) = slit
        .wall
        .clone()
        .ok_or_else(|| Error::Input("the scenario has no wall".into()))?;
    let (plant, start) = scenario.point_mass()?;
    let mut settings = scenario.settings.clone();
    settings.samples = samples;
    let controller = Controller::new(scenario.point_mass_problem()?, settings)?;
    let place = |big_t: f64| -> Result<(f64, f64)> {
        let forward = at - slit.speed * big_t;
        let time = (forward - start[slit.forward]) / slit.speed;
        controller
            .problem()
            .rollout_steps(time, None)
            .map_err(|e| Error::Input(format!("T = {big_t}: {e}")))?;
        Ok((forward, time))
    };
    for &big_t in times_to_wall {
        place(big_t)?;
    }
    let mut curves = Vec::with_capacity(times_to_wall.len());
    for &big_t in times_to_wall {
        let (forward, time) = place(big_t)?;
        let exact0 = slit.cost_to_go(0.0, forward, time);
        let at_x = |x: f64| -> Result<f64> {
            let mut p = start;
            p[slit.axis] = x;
            p[slit.forward] = forward;
            Ok(controller
                .estimate(&plant.state_at(p), time)?
                .estimate
                .cost_to_go)
        };
        let mc0 = at_x(0.0)?;
        curves.push(SymmetryCurve {
            nu_t: slit.nu * big_t,
            closed_form: xs
                .iter()
                .map(|&x| slit.cost_to_go(x, forward, time) - exact0)
                .collect(),
            monte_carlo: xs
                .iter()
                .map(|&x| Ok(at_x(x)? - mc0))
                .collect::<Result<_>>()?,
        });
    }
    Ok(curves)
}

/// The symmetry figure of its curves, in the order of the times.
pub fn symmetry_panel(
    scenario_name: &str,
    xs: &[f64],
    samples: usize,
    curves: &[SymmetryCurve],
) -> Panel {
    let mut series = Vec::new();
    for (i, c) in curves.iter().enumerate() {
        let color = PALETTE[1 + i % (PALETTE.len() - 1)];
        series.push(Series {
            name: format!("nu T = {:.2}: closed form", c.nu_t),
            points: xs
                .iter()
                .copied()
                .zip(c.closed_form.iter().copied())
                .collect(),
            mark: Mark::Line,
            color,
        });
        series.push(Series {
            name: format!("nu T = {:.2}: Monte Carlo, N = {samples}", c.nu_t),
            points: xs
                .iter()
                .copied()
                .zip(c.monte_carlo.iter().copied())
                .collect(),
            mark: Mark::Dots,
            color,
        });
    }
    Panel {
        title: format!("{scenario_name}: J(x, T) - J(0, T)"),
        x_label: "x".into(),
        y_label: "J - J(0)".into(),
        series,
        y_range: None,
    }
}
